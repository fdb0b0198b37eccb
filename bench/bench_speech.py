"""Speech timing: how fast recordings become viseme curves, and what can be measured of their timing.

Run: .venv/bin/python bench/bench_speech.py  (writes the "## Speech timing" section of
bench/RESULTS_speech.md, keeping any other section of that file);
.venv/bin/python bench/bench_speech.py --sheets  (the speech contact sheets bench/speech_sheet_*.png and
the "## Speech sheets" section)

The recordings are tests/data/speech (copies of ../shared/speech: CMU PocketSphinx test data,
16 kHz, with transcripts, no phone alignments made by people). Every figure here is on that
development set; there is no human alignment to score the phone timing against, so the timing
figures are proxies (agreement of two methods, stability under resampling and noise).
"""

from __future__ import annotations

import os
import re
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
DATA = REPO / "tests" / "data" / "speech"
OUT = HERE / "RESULTS_speech.md"
PY = sys.executable
LONG_S = 60.0
REPEATS = 5

sys.path.insert(0, str(REPO))
from facebones.speech import speech_curves  # noqa: E402
from facebones.speech.audio import as_audio, energy_envelope, read_audio  # noqa: E402
from facebones.speech.chunks import CHUNK_MAX_S, cut_times  # noqa: E402
from facebones.speech.phones import _align_words, align, recognise, words_of  # noqa: E402
from facebones.speech.timeline import (  # noqa: E402
    OPEN_VOWELS,
    PHONE_JAW,
    PHONE_VISEMES,
    blend,
    blink_curve,
    frame_times,
    head_curve,
    jaw_curve,
)

TRANSCRIPTS = dict(line.split("\t") for line in (DATA / "transcripts.tsv").read_text().splitlines() if line)


def wall(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of a child process."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def peak_mb(code: str) -> tuple[float, float, float]:
    """Wall s, CPU s (the process and its workers) and peak memory (MB: the largest resident set of
    the process and of its worker processes) of ``code`` in a fresh process."""
    probe = (
        "; import resource as _r, sys as _s; "
        "_s.stderr.write('PEAK %f\\n' % max(_r.getrusage(_r.RUSAGE_SELF).ru_maxrss, "
        "_r.getrusage(_r.RUSAGE_CHILDREN).ru_maxrss))"
    )
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run([PY, "-c", code + probe], check=True, capture_output=True, text=True)
    dt = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    peak = float(re.findall(r"PEAK ([0-9.]+)", out.stderr)[-1]) / 1024.0
    return dt, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), peak


def median_wall(code: str, repeats: int = REPEATS) -> tuple[float, float]:
    runs = [wall([PY, "-c", code]) for _ in range(repeats)]
    return statistics.median(w for w, _ in runs), statistics.median(c for _, c in runs)


def timed(fn, *args, **kwargs) -> tuple[float, float]:
    """Wall and CPU seconds of one call in this process."""
    t, c = time.perf_counter(), time.process_time()
    fn(*args, **kwargs)
    return time.perf_counter() - t, time.process_time() - c


def best_timed(fn, *args, repeats: int = 3, **kwargs) -> tuple[float, float]:
    """The fastest of ``repeats`` calls in this process: wall seconds, and CPU seconds of this process
    and of the worker processes it started and ended during the call."""
    runs = []
    for _ in range(repeats):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        w, c = timed(fn, *args, **kwargs)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        runs.append((w, c + (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)))
    return min(runs)


def fmt(wc: tuple[float, float]) -> str:
    return f"{wc[0]:.2f} | {wc[1]:.2f}"


#: The small rig `facebones speak` is timed on: MediaPipe's canonical face (468 vertices), rigged with
#: its visemes (``facebones rig ... --visemes``).
SMALL_HEAD = ("mediapipe-canonical", "canonical_face_model.obj")

#: Where a fresh ``facebones speak`` spends its time, phase by phase in one process (CPU seconds of
#: each, printed as JSON): the CLI's own start-up, then what the speak path imports, then the work.
PHASES = """
import json, time, sys
c0 = time.process_time(); out = {}
def mark(name):
    global c0
    c = time.process_time(); out[name] = c - c0; c0 = c
import numpy; mark("numpy")
import facebones.cli; mark("facebones.cli")
import facebones.lipsync; mark("lipsync: arkit, export (pygltflib), kinematics (scipy.spatial)")
import facebones.speech, facebones.speech.chunks, soundfile, pocketsphinx
mark("speech: soundfile, pocketsphinx")
from facebones.speech.phones import _dictionary; _dictionary(); mark("dictionary index")
import facebones.limits, facebones.replay; mark("replay, limits")
from facebones.speech import speech_curves
speech_curves(sys.argv[2], text=sys.argv[3]); mark("align the 2.8 s recording (decoders, 2 passes)")
from facebones.lipsync import speak
speak(sys.argv[1], sys.argv[2], sys.argv[3], out=sys.argv[4], force=True); mark("speak() after all that")
print(json.dumps(out))
"""


def small_rig(tmp: Path) -> Path | None:
    """``facebones rig`` of :data:`SMALL_HEAD` with its visemes, or None when the corpus is missing."""
    corpus = Path(os.environ.get("FACEBONES_CORPUS", REPO.parent / "shared" / "corpus"))
    head = corpus.joinpath(*SMALL_HEAD)
    if not head.is_file():
        return None
    rig = tmp / "small_rig.glb"
    fb = str(Path(PY).parent / "facebones")
    subprocess.run(
        [fb, "rig", str(head), "-o", str(rig), "--visemes", "--quiet"], check=True, capture_output=True
    )
    return rig


def long_recording() -> tuple[np.ndarray, str]:
    """The recordings one after another, repeated, whole ones only, padded with silence to 60 s."""
    parts, words, n = [], [], 0
    names = list(TRANSCRIPTS)
    i = 0
    while True:
        a = read_audio(DATA / names[i % len(names)])
        if n + len(a.samples) > LONG_S * 16000:
            break
        parts.append(a.samples)
        words.append(TRANSCRIPTS[names[i % len(names)]])
        n += len(a.samples)
        i += 1
    parts.append(np.zeros(int(LONG_S * 16000) - n, dtype=np.float32))
    return np.concatenate(parts), " ".join(words)


def serial_parts(audio, words, entries, cuts) -> dict[str, float]:
    """CPU seconds of what a chunked alignment does before or after its workers can share the work:
    finding the cuts, the word passes that share the words out (one after another, as
    ``phones._align_chunked`` runs them), and the last chunk's alignment."""
    from facebones.speech.audio import RATE
    from facebones.speech.phones import (
        MAX_WORDS_PER_S,
        PREFIX_DOWNSAMPLE,
        _decoder_with,
        _entry_lines,
        _prefix_words,
    )

    out = {"cuts": timed(cut_times, audio)[1]}
    x = audio.samples
    edges = [0, *(int(round(c * RATE)) for c in cuts), len(x)]
    c0 = time.process_time()
    decoder = _decoder_with(_entry_lines(words, entries), lm=None, ds=PREFIX_DOWNSAMPLE)
    i = 0
    for s, e in zip(edges[:-2], edges[1:-1], strict=True):
        look = int(np.ceil((e - s) / RATE * MAX_WORDS_PER_S)) + 2
        i += _prefix_words(decoder, x[s:e], words[i : i + look], entries) or 0
    out["passes"] = time.process_time() - c0
    rest = words[i:]
    out["last"] = timed(_align_words, x[edges[-2] :], rest, {w: entries[w] for w in rest})[1]
    return out


def boundaries(phones) -> np.ndarray:
    return np.array([p.start for p in phones[1:]])


def nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """For each time of a, the distance to the nearest time of b."""
    return np.abs(a[:, None] - b[None, :]).min(axis=1)


def closure_figures(curves, ref_phones, window=0.04):
    """Share of the reference p b m near which the lips close: within ±window of the phone's centre some
    frame has PP ≥ 0.9 and the jaw at most 10 % of the median open-vowel jaw peak."""
    open_peaks = [
        curves.jaw[int(p.start * curves.fps) : int(p.end * curves.fps) + 1].max()
        for p in ref_phones
        if p.phone in OPEN_VOWELS
    ]
    ref_open = float(np.median(open_peaks)) if open_peaks else float(curves.jaw.max())
    pp = curves.column("PP")
    hits = n = 0
    for p in ref_phones:
        if p.phone in ("P", "B", "M"):
            n += 1
            sel = np.abs(curves.times - p.centre) <= window
            hits += bool(np.any((pp[sel] >= 0.9) & (curves.jaw[sel] <= 0.1 * ref_open)))
    return hits, n


def main() -> None:
    lines = ["## Speech timing", ""]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0]
    lines.append(
        f"`.venv/bin/python bench/bench_speech.py` on {cores} cores (load average {load:.1f} at the start: "
        "the machine is shared), PocketSphinx 5 with the wheel's US English model. **Development set**: "
        "the 6 recordings of tests/data/speech (PocketSphinx test data, one or two US English speakers, "
        "1.1-3.5 s each). There are **no phone alignments made by people** here, so the criteria on "
        "phone timing are measured by proxies, said so in each row."
    )
    lines.append("")

    # ---- start-up
    import json
    import tempfile

    base = median_wall("import facebones")
    cli = median_wall("import facebones.cli")
    imp = median_wall("import facebones.speech")
    go = f"speech_curves({str(DATA / 'goforward.wav')!r}, text='go forward ten meters')"
    first = median_wall(f"from facebones.speech import speech_curves; {go}")
    both = median_wall(f"import facebones.cli; from facebones.speech import speech_curves; {go}")
    tmpdir = Path(tempfile.mkdtemp(prefix="bench-speech-"))
    rig = small_rig(tmpdir)
    fb = str(Path(PY).parent / "facebones")
    lines += [
        "### Start-up (median of 5 fresh processes)",
        "",
        "| what | wall s | CPU s |",
        "|---|---|---|",
        f"| `import facebones` | {fmt(base)} |",
        f"| `import facebones.cli` (every command's start-up) | {fmt(cli)} |",
        f"| `import facebones.speech` | {fmt(imp)} |",
        f"| that + aligning goforward.wav (2.8 s: pocketsphinx, model, words, decoding) | {fmt(first)} |",
        f"| `import facebones.cli` + the same | {fmt(both)} |",
    ]
    if rig is not None:
        spoken = str(tmpdir / "spoken.glb")
        help_runs = [wall([fb, "speak", "--help"]) for _ in range(REPEATS)]
        cmd = [fb, "speak", str(rig), str(DATA / "goforward.wav"), "--text", "go forward ten meters"]
        cmd += ["-o", spoken, "--force"]
        speak_runs = [wall(cmd) for _ in range(REPEATS)]
        bytecode = (
            "compiled at every start here: PYTHONDONTWRITEBYTECODE is set"
            if os.environ.get("PYTHONDONTWRITEBYTECODE")
            else "cached"
        )
        med = lambda runs, k: statistics.median(r[k] for r in runs)  # noqa: E731
        h, sp = (med(help_runs, 0), med(help_runs, 1)), (med(speak_runs, 0), med(speak_runs, 1))
        phase_runs = []
        for _ in range(REPEATS):
            out = subprocess.run(
                [PY, "-c", PHASES, str(rig), str(DATA / "goforward.wav"), "go forward ten meters", spoken],
                check=True,
                capture_output=True,
                text=True,
            )
            phase_runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        lines += [
            "| `facebones speak --help` (the CLI's start-up: interpreter, argparse, facebones.cli) "
            f"| {fmt(h)} |",
            f'| `facebones speak RIG.glb goforward.wav --text "go forward ten meters" -o OUT.glb` (RIG: '
            f"`facebones rig {'/'.join(SMALL_HEAD)} --visemes`) | {fmt(sp)} |",
            "",
            f"What the whole `speak` command adds to the CLI's start-up, the 2.8 s recording decoded and the "
            f"clip written: **{sp[0] - h[0]:.2f} s** wall, **{sp[1] - h[1]:.2f} s** CPU (target ≤ 0.5 s). "
            f"Where a fresh `speak` spends its CPU, phase by phase in one process (median of {REPEATS}; "
            f"the python interpreter itself, about 0.03 s, before these; the bytecode of facebones is "
            f"{bytecode}):",
            "",
            "| phase | CPU s |",
            "|---|---|",
            *(f"| {k} | {statistics.median(r[k] for r in phase_runs):.3f} |" for k in phase_runs[0]),
        ]
    lines += [
        "",
        f"What `speech_curves` adds to the CLI's start-up, decoding a 2.8 s recording included: "
        f"**{both[0] - cli[0]:.2f} s** wall, {both[1] - cli[1]:.2f} s CPU: numpy, "
        "PocketSphinx's import, its acoustic model, and the dictionary lines of the transcript's words "
        "(the 134 860-word dictionary is searched in its file, not loaded: loading it costs 0.12 s CPU).",
        "",
    ]

    # ---- 60 s
    x, text = long_recording()
    audio = as_audio(x, 16000, source="60 s")
    speech_curves(text="warm up")
    cuts = cut_times(audio)
    t_align = best_timed(align, audio, text)
    phones = align(audio, text)
    t_align1 = best_timed(align, audio, text, workers=1)
    ws = words_of(text)
    from facebones.speech.phones import _dictionary

    entries = {w: _dictionary().lines(w) for w in ws}
    t_whole = best_timed(_align_words, audio.samples, ws, entries)
    whole = _align_words(audio.samples, ws, entries)
    serial = serial_parts(audio, ws, entries, cuts)

    def curves_only():
        times = frame_times(audio.duration, 30)
        level = energy_envelope(audio, times)
        _, targets = blend(phones, times)
        jaw_curve(targets, level, 30)
        blink_curve(times)
        head_curve(times, level, 30)

    t_curves = timed(curves_only)
    t_aligned = best_timed(speech_curves, audio, text=text, fps=30, idle=True)
    t_rec = best_timed(recognise, audio)
    t_recognised = best_timed(speech_curves, audio, fps=30, idle=True)
    t_text = timed(speech_curves, text=text, fps=30, idle=True)
    # the chunked alignment against the same recording aligned as one utterance: each spoken phone
    # matched to the uncut phone of the same name and word that overlaps it most
    same_seq = [(p.phone, p.word) for p in phones] == [(p.phone, p.word) for p in whole]
    moved, n_spoken = [], 0
    for pa in phones:
        if pa.phone == "SIL":
            continue
        n_spoken += 1
        best = max(
            (pb for pb in whole if pb.phone == pa.phone and pb.word == pa.word),
            key=lambda pb: min(pa.end, pb.end) - max(pa.start, pb.start),
            default=None,
        )
        if best is not None and min(pa.end, best.end) > max(pa.start, best.start):
            moved += [abs(pa.start - best.start), abs(pa.end - best.end)]
    matched = len(moved) / 2 / max(n_spoken, 1)
    moved = np.array(moved)
    import soundfile as sf

    tmp = HERE / ".bench_speech_60s.wav"
    sf.write(tmp, x, 16000)
    call = f"from facebones.speech import speech_curves; speech_curves({str(tmp)!r}"
    try:
        runs_a = [wall([PY, "-c", call + f", text={text!r})"]) for _ in range(REPEATS)]
        cold_a = statistics.median(w for w, _ in runs_a), statistics.median(c for _, c in runs_a)
        best_a = min(w for w, _ in runs_a)
        cold_r = median_wall(call + ")", 3)
        load_60 = os.getloadavg()[0]
        speak_60 = None
        if rig is not None:
            cmd = [
                fb,
                "speak",
                str(rig),
                str(tmp),
                "--text",
                text,
                "-o",
                str(tmpdir / "spoken60.glb"),
                "--force",
            ]
            runs_s = [wall(cmd) for _ in range(3)]
            speak_60 = statistics.median(w for w, _ in runs_s), statistics.median(c for _, c in runs_s)
        mem1 = peak_mb(call + f", text={text!r})")
        # three times as long: how the alignment's cost grows
        sf.write(tmp, np.concatenate([x] * 3), 16000)
        long3 = peak_mb(call + f", text={' '.join([text] * 3)!r})")
    finally:
        tmp.unlink()
    n_words = len(text.split())
    edges = [0.0, *cuts, audio.duration]
    lens = np.diff(edges)
    lines += [
        f"### A 60 s recording ({n_words} words: the recordings one after another, whole, then silence)",
        "",
        f"Cut at pauses into {len(lens)} chunks of {lens.min():.1f}-{lens.max():.1f} s (at most "
        f"{CHUNK_MAX_S:g} s; cuts at {', '.join(f'{c:.2f}' for c in cuts)} s), aligned in "
        f"{min(len(lens), cores)} worker processes (load average {os.getloadavg()[0]:.1f} after these "
        "measurements).",
        "",
        "| what | wall s | CPU s |",
        "|---|---|---|",
        f"| forced alignment, chunks on {cores} cores (fastest of 3; CPU with the workers') "
        f"| {fmt(t_align)} |",
        f"| forced alignment, chunks one after another in this process (fastest of 3) | {fmt(t_align1)} |",
        f"| forced alignment as one utterance (no cuts: what it was before; fastest of 3) | {fmt(t_whole)} |",
        f"| `speech_curves(audio, text, fps=30, idle=True)`, warm (fastest of 3) | {fmt(t_aligned)} |",
        f"| phone recognition alone (allphone, chunks on {cores} cores; fastest of 3, CPU with the workers') "
        f"| {fmt(t_rec)} |",
        f"| `speech_curves(audio, fps=30, idle=True)`, warm (fastest of 3) | {fmt(t_recognised)} |",
        f"| `speech_curves(text=..., fps=30, idle=True)` (Klatt timing, no audio) | {fmt(t_text)} |",
        f"| **fresh process: read the WAV, align, curves** (median of {REPEATS}; CPU with the workers'; "
        f"the fastest run: {best_a:.2f} s wall) | **{cold_a[0]:.2f}** | {cold_a[1]:.2f} |",
        f"| fresh process: read the WAV, recognise, curves (median of 3) | {fmt(cold_r)} |",
        *(
            [
                "| **`facebones speak RIG.glb` the 60 s recording `--text ... -o OUT.glb`** (whole command, "
                f"clip written; median of 3; load average {load_60:.1f} before) | **{speak_60[0]:.2f}** "
                f"| {speak_60[1]:.2f} |"
            ]
            if speak_60
            else []
        ),
        "",
        "Length and memory (fresh process; CPU and peak resident memory include the worker processes):",
        "",
        "| recording | wall s | CPU s | peak MB |",
        "|---|---|---|---|",
        f"| 60 s: read, align, curves | {mem1[0]:.2f} | {mem1[1]:.2f} | {mem1[2]:.0f} |",
        f"| 180 s (the same three times) | {long3[0]:.2f} | {long3[1]:.2f} | {long3[2]:.0f} |",
        "",
        f"180 s take {long3[1] / max(mem1[1], 1e-9):.1f}× the CPU of 60 s and "
        f"{long3[2] / max(mem1[2], 1e-9):.2f}× the peak memory (before the cuts, one utterance: 3.4× and "
        "635 MB). Beyond PocketSphinx the curves (levels, visemes, jaw, blinks, head at 30 fps) take "
        f"{t_curves[1]:.2f} s CPU ({t_curves[0]:.2f} s wall). Target: a 60 s recording becomes a clip in "
        "≤ 5 s on 2 cores (the rig clip is built by the caller and is not in these figures). The words are "
        "shared out chunk by chunk with a word pass that may stop after any word (frame-downsampled ×2), "
        "then each chunk is aligned as a recording of its own; so the CPU is about "
        f"{t_align1[1] / max(t_whole[1], 1e-9):.2f}× that of one utterance, spread over the cores. The "
        "word passes run one after another in the main process while the workers align the chunks already "
        "placed; what cannot overlap is the reading, those word passes and the last chunk's alignment "
        f"(CPU, in this process: the cuts {serial['cuts']:.2f} s, the {len(cuts)} word passes "
        f"{serial['passes']:.2f} s one after another, the last chunk's alignment {serial['last']:.2f} s; "
        "a fresh process first imports facebones.speech and reads the file). On "
        "this shared machine (the load averages above, with 2 cores) each process gets well under a core, "
        "so the walls are above CPU / 2 and the parallel run is no faster than the serial one when the "
        "other jobs hold the cores; the CPU columns are the figures that do not depend on the load.",
        "",
        "Cut against uncut, this recording: the phone and word sequence is "
        + ("the same" if same_seq else "not the same")
        + f"; {100 * matched:.1f} % of the spoken phones overlap an uncut phone of the same name and word, "
        f"and over those the boundaries move by a median {1000 * float(np.median(moved)):.0f} ms (mean "
        f"{1000 * float(np.mean(moved)):.1f}, {100 * float(np.mean(moved > 5e-4)):.0f} % move at all, 95th "
        f"percentile {1000 * float(np.percentile(moved, 95)):.0f} ms): each chunk's cepstral mean and noise "
        "estimate are its own. Recordings of at most 15 s (all the test recordings) are not cut and align "
        "exactly as before.",
        "",
    ]

    # ---- timing proxies per recording
    rows = []
    closure_a = [0, 0]
    closure_r = [0, 0]
    J_a, J_r, O, L_a, H_a = [], [], [], [], []
    reach_short, reach_long = [], []
    agree, shifts_rate, shifts_noise, rec_dist, word_onset = [], [], [], [], []
    text_ratio = []
    rng = np.random.default_rng(0)
    for name, tx in TRANSCRIPTS.items():
        a = read_audio(DATA / name)
        c_a = speech_curves(a, text=tx, fps=100)
        c_r = speech_curves(a, fps=100)
        ref = c_a.phones
        h, n = closure_figures(c_a, ref)
        closure_a[0] += h
        closure_a[1] += n
        h, n = closure_figures(c_r, ref)
        closure_r[0] += h
        closure_r[1] += n
        o = np.zeros(len(c_a.times))
        for p in ref:
            if p.phone in OPEN_VOWELS:
                o[int(round(p.start * 100)) : int(round(p.end * 100))] = 1
        O.append(o)
        # the jaw table held over each aligned phone, unblended, times the level: what blending changes
        held = np.zeros(len(c_a.times))
        for p in ref:
            held[int(round(p.start * 100)) : int(round(p.end * 100))] = np.mean(
                PHONE_JAW.get(p.phone) or (0.0,)
            )
        level = energy_envelope(a, c_a.times)
        L_a.append(level)
        H_a.append(held * level)
        # how far each aligned vowel reaches its own viseme (its weight's peak within the vowel)
        for p in ref:
            vis = PHONE_VISEMES.get(p.phone, ())
            if p.phone in PHONE_JAW and len(vis) == 1 and vis[0] in ("aa", "E", "I", "O", "U"):
                inside = (c_a.times >= p.start - 1e-9) & (c_a.times <= p.end + 1e-9)
                peak = float(c_a.column(vis[0])[inside].max())
                (reach_short if p.end - p.start < 0.1 else reach_long).append(peak)
        J_a.append(c_a.jaw)
        J_r.append(c_r.jaw)
        speaking = c_a.visemes.argmax(axis=1) != 0
        agree.append(float((c_a.visemes.argmax(axis=1) == c_r.visemes.argmax(axis=1))[speaking].mean()))
        b_ref = boundaries(ref)
        rec_dist.extend(nearest(b_ref, boundaries(c_r.phones)))
        # the same recording at 44.1 kHz (and back to 16 kHz inside read): boundaries should not move
        from scipy.signal import resample_poly

        up = as_audio(resample_poly(a.samples.astype(np.float64), 441, 160), 44100)
        b_up = boundaries(align(up, tx))
        if len(b_up) == len(b_ref):
            shifts_rate.extend(np.abs(b_up - b_ref))
        # white noise at 20 dB SNR (of the speech frames' power)
        s = a.samples.astype(np.float64)
        power = np.mean(s[np.abs(s) > 0.01 * np.abs(s).max()] ** 2)
        noisy = as_audio(s + rng.normal(0, np.sqrt(power / 100.0), len(s)), 16000)
        b_noise = boundaries(align(noisy, tx))
        if len(b_noise) == len(b_ref):
            shifts_noise.extend(np.abs(b_noise - b_ref))
        # first word onset vs the energy onset (first 10 ms frame within 30 dB of the peak)
        from facebones.speech.audio import frame_levels

        ft, db = frame_levels(a)
        onset = ft[np.argmax(db > db.max() - 30.0)] - 0.0125
        first = next(p for p in ref if p.phone != "SIL")
        word_onset.append(first.start - onset)
        tp = [p for p in speech_curves(text=tx).phones if p.phone != "SIL"]
        sp = [p for p in ref if p.phone != "SIL"]
        text_ratio.append((tp[-1].end - tp[0].start) / (sp[-1].end - sp[0].start))
        rows.append(
            f"| {name} | {tx} | {sum(p.phone != 'SIL' for p in ref)} | "
            f"{' '.join(p.phone for p in c_r.phones if p.phone != 'SIL')} | {agree[-1]:.2f} |"
        )
    O_all = np.concatenate(O)
    r_a = float(np.corrcoef(O_all, np.concatenate(J_a))[0, 1])
    r_r = float(np.corrcoef(O_all, np.concatenate(J_r))[0, 1])
    r_level = float(np.corrcoef(O_all, np.concatenate(L_a))[0, 1])
    r_held = float(np.corrcoef(O_all, np.concatenate(H_a))[0, 1])
    ms = lambda v: 1000 * float(np.median(v))  # noqa: E731

    lines += [
        "### Criteria (development set; proxies where no human alignment exists)",
        "",
        "| criterion | target | measured | how |",
        "|---|---|---|---|",
        f"| lips closed within 40 ms of the p b m | ≥ 90 % | {closure_a[0]}/{closure_a[1]} with the "
        f"transcript; {closure_r[0]}/{closure_r[1]} without (recognised phones, judged at the aligned p b m) "
        "| PP ≥ 0.9 and jaw ≤ 10 % of the median open-vowel jaw peak at some frame within ±40 ms of the "
        "phone's centre, 100 fps; the p b m are PocketSphinx's alignment, not a person's |",
        f"| mouth opening vs open vowels | r ≥ 0.6 | r = {r_a:.2f} with the transcript, {r_r:.2f} without "
        "| Pearson r between the jaw curve and the indicator of the aligned AA AE AH AO AW AY, 100 fps, "
        f"the 6 recordings pooled; for reading it: the speech level alone gives r = {r_level:.2f}, and the "
        f"jaw table (`PHONE_JAW`) held over each aligned phone, unblended, times the level {r_held:.2f} |",
        "| phone timing error with the transcript | median ≤ 30 ms | not measurable here (no human "
        f"alignment) | proxies: boundaries after resampling to 44.1 kHz move by a median "
        f"{ms(shifts_rate):.0f} ms (mean {1000 * float(np.mean(shifts_rate)):.1f}); under white noise at "
        "20 dB SNR by "
        f"{ms(shifts_noise):.0f} ms (mean {1000 * float(np.mean(shifts_noise)):.1f}); the nearest recognised "
        f"boundary (allphone, no transcript) is a median {ms(rec_dist):.0f} ms from each aligned one |",
        f"| first word vs energy onset | — | median {ms(word_onset):+.0f} ms (aligned start minus the first "
        "frame within 30 dB of the peak) | a check that alignment does not start in the leading silence |",
        f"| text-only timing (Klatt) | — | speech duration {min(text_ratio):.2f}-{max(text_ratio):.2f} × "
        "the speaker's | Klatt durations over the aligned speech span, per recording (these speakers read "
        "isolated card names slowly) |",
        "",
        "Vowels reaching their viseme (the peak weight of a vowel's own viseme within its aligned interval, "
        f"100 fps, with the transcript): median {np.median(reach_short):.2f} over the {len(reach_short)} "
        f"vowels shorter than 100 ms, {np.median(reach_long):.2f} over the {len(reach_long)} of 100 ms or "
        "more.",
        "",
        "Recognised phones (allphone, no transcript) against the aligned ones; agreement = share of speaking "
        "frames (100 fps) where both give the same strongest viseme:",
        "",
        "| recording | transcript | aligned phones (n) | recognised phones | viseme agreement |",
        "|---|---|---|---|---|",
        *rows,
        "",
        "What the figures show and do not: with a transcript the lips close at every aligned p b m by "
        "construction (JALI's closure rule on the aligned intervals), so that row checks the model, not the "
        "aligner; its real error is the aligner's timing, which needs human alignments to measure. The "
        "jaw curve is each phone's opening (`PHONE_JAW`: vowels by their IPA height, consonants by their "
        "speaking positions, on the visemes' jaw_mm scale) blended with the lips' dominances, times the "
        f"level; held per aligned phone without blending the same table gives r = {r_held:.2f}, blended "
        f"{r_a:.2f}: the open vowels here are mostly short AH ('of', 'clubs', 30-60 ms) next to f v, b and "
        "l, whose dominance and the bilabials' closure take most of such a vowel, and the mid vowels of "
        "'ten', 'seven', 'eight' (EH, open-mid like AH) open as wide but are not in the indicator. "
        "Without a transcript, allphone recognition misses the word-final bilabials here (clubs → K OW D S), "
        f"hence {closure_r[0]} of {closure_r[1]} closures: give the transcript when there is one. Each "
        "recording is recognised by a new decoder (a reused one carries its noise estimate from one "
        "utterance to the next, so the same audio was recognised differently after other recordings).",
        "",
        "Choices (also at the top of `facebones/speech/__init__.py`): PocketSphinx 5 (BSD-2-Clause) and the "
        "US English model in its wheel (acoustic model `en-us`, `cmudict-en-us.dict`, `en-us-phone.lm.bin`); "
        "forced alignment (`set_align_text`, then `set_alignment` / `get_alignment`) with a transcript, "
        "allphone search with the phone trigram without one, Klatt (1979) durations for text alone; Oculus "
        "Lipsync visemes; Cohen–Massaro (1993) dominance blending with JALI's closure rule and its jaw from "
        "loudness.",
        "",
    ]
    write_section("## Speech timing", "\n".join(lines))


def write_section(title: str, section: str) -> None:
    """Replace the section ``title`` of RESULTS_speech.md (up to the next ``## ``) with ``section``,
    or put it before ``## Visemes`` (another bench's section), keeping every other section."""
    old = OUT.read_text() if OUT.exists() else "# Speech\n\n"
    if title + "\n" in old:
        head, _, rest = old.partition(title + "\n")
        nxt = re.search(r"^## ", rest, flags=re.M)
        tail = rest[nxt.start() :] if nxt else ""
        new = head + section + ("\n" + tail if tail else "")
    elif "\n## Visemes" in old:
        head, _, rest = old.partition("\n## Visemes")
        new = head.rstrip() + "\n\n" + section + "\n## Visemes" + rest
    else:
        new = old.rstrip() + "\n\n" + section
    OUT.write_text(new)
    print(section)


#: The spoken line of the sheets: a recording whose words hold the shapes a newcomer should read —
#: M (meters: lips shut), F (forward: lower lip to the upper teeth), O (go: rounded), E (ten: spread).
SHEET_AUDIO = DATA / "goforward.wav"
SHEET_TEXT = "go forward ten meters"
SHEET_SIZE = 160


def mouth_shape(V, R, k) -> tuple[float, float, float]:
    """Mouth width (corner to corner), gap between the lip middles and their mean forward position of
    vertices ``V`` in the head frame ``R``; ``k`` the vertex indices of the mouth landmarks."""
    Q = np.asarray(V) @ R.T
    w = abs(Q[k["mouth_L"], 0] - Q[k["mouth_R"], 0])
    return w, Q[k["lip_upper"], 1] - Q[k["lip_lower"], 1], 0.5 * (Q[k["lip_upper"], 2] + Q[k["lip_lower"], 2])


def sheets() -> None:
    """Speech contact sheets of the spoken line on the demo head (ICT) and Rocketbox's head.obj, and
    the mouth's shape measured at each phone's middle (bench/speech_sheet_*.png)."""
    import tempfile

    from facebones.gltf_read import read_for_render
    from facebones.lipsync import clip_phones
    from facebones.render import pose_at, speech_sheet

    corpus = Path(os.environ.get("FACEBONES_CORPUS", REPO.parent / "shared" / "corpus"))
    fb = [str(Path(PY).parent / "facebones")]
    tmp = Path(tempfile.mkdtemp(prefix="bench-speech-sheets-"))
    heads = {
        "ict": (
            fb + ["demo", "-o", str(tmp / "demo"), "--visemes", "--quiet"],
            tmp / "demo" / "demo_head.glb",
        ),
        "rocketbox": (
            fb
            + ["rig", str(corpus / "rocketbox-female-adult-01" / "head.obj"), "-o", str(tmp / "rb.glb")]
            + ["--visemes", "--quiet"],
            tmp / "rb.glb",
        ),
    }
    lines = [
        "## Speech sheets",
        "",
        f'`.venv/bin/python bench/bench_speech.py --sheets`: the line "{SHEET_TEXT}" '
        f"({SHEET_AUDIO.relative_to(REPO)}, aligned to its transcript) on two rigs, each made with "
        "`--visemes`, then, per head:",
        "",
        "```",
        f'facebones speak RIG.glb {SHEET_AUDIO.relative_to(REPO)} --text "{SHEET_TEXT}" -o SPOKEN.glb',
        f"facebones render SPOKEN.glb --speech-sheet bench/speech_sheet_HEAD.png --size {SHEET_SIZE}",
        "facebones render SPOKEN.glb --gif SPOKEN.gif --clip speech   # framed on the face",
        "```",
        "",
        "One cell per phone, at the time within it where its viseme's weight peaks, labelled with the word, "
        "the phone, its Oculus viseme(s) and that time; front view framed on the mouth (nose tip to below "
        "the chin). The rigs: `facebones demo "
        "--visemes` (the ICT head) and `facebones rig rocketbox-female-adult-01/head.obj --visemes`. The "
        "mouth measured on the posed vertices at each cell (the rest vertices nearest the rig's `mouth_L`, "
        "`mouth_R`, `lip_upper`, `lip_lower` landmarks, head frame): corner-to-corner width against rest, "
        "the gap between the lip middles and their forward protrusion, both against rest in shares of the "
        "rest mouth width. A rounded O narrows the mouth and pushes the lips forward; a spread E widens it; "
        "M shuts the lips; F pulls the lower lip back and up to the upper teeth.",
        "",
    ]
    for head, (cmd, rig) in heads.items():
        subprocess.run(cmd, check=True, capture_output=True)
        spoken = tmp / f"{head}_spoken.glb"
        png = HERE / f"speech_sheet_{head}.png"
        subprocess.run(
            fb + ["speak", str(rig), str(SHEET_AUDIO), "--text", SHEET_TEXT, "-o", str(spoken)],
            check=True,
            capture_output=True,
        )
        subprocess.run(
            fb + ["render", str(spoken), "--speech-sheet", str(png), "--size", str(SHEET_SIZE)],
            check=True,
            capture_output=True,
        )
        g = read_for_render(spoken)
        meta = g["extras"]["facebones"]
        fr = meta["frame"]
        R = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]])
        rest = np.asarray(g["V"])
        pts = meta["landmarks"]["points"]
        k = {
            n: int(np.argmin(np.linalg.norm(rest - pts[n], axis=1)))
            for n in ("mouth_L", "mouth_R", "lip_upper", "lip_lower")
        }

        w0, g0, z0 = mouth_shape(rest, R, k)
        lines += [
            f"### {head}: bench/speech_sheet_{head}.png",
            "",
            "| word | phone | viseme | cell time s | width vs rest | lip gap vs rest | protrusion vs rest |",
            "|---|---|---|---|---|---|---|",
        ]
        from facebones.speech.timeline import PHONE_VISEMES

        phones = clip_phones(spoken, "speech")
        _, cells = speech_sheet(g, "speech", phones, cell=(40, 60))  # the sheet's cell times
        for p, c in zip([p for p in phones if p.phone != "SIL"], cells, strict=True):
            w, gp, z = mouth_shape(pose_at(g, "speech", c["time"]), R, k)
            vis = "+".join(PHONE_VISEMES[p.phone]) or "-"
            lines.append(
                f"| {p.word} | {p.phone} | {vis} | {c['time']:.2f} | {100 * (w / w0 - 1):+.0f} % "
                f"| {100 * (gp - g0) / w0:+.1f} % | {100 * (z - z0) / w0:+.1f} % |"
            )
        lines.append("")
    write_section("## Speech sheets", "\n".join(lines))


if __name__ == "__main__":
    sheets() if "--sheets" in sys.argv[1:] else main()
