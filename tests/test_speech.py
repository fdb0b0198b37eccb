"""facebones.speech: recordings to viseme weight curves (real PocketSphinx on real recordings)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from facebones.errors import FacebonesError

DATA = Path(__file__).parent / "data" / "speech"
TRANSCRIPTS = dict(
    line.rstrip("\n").split("\t") for line in (DATA / "transcripts.tsv").read_text().splitlines() if line
)
# No weight may switch on or off within three 10 ms frames: the fastest lip closing movements take
# about 60 ms or more (the model eases closures over 80 ms), so a change of 1/3 per 10 ms is a snap.
MAX_STEP_AT_100FPS = 1.0 / 3.0


@pytest.fixture(scope="module")
def speech():
    try:
        import pocketsphinx  # noqa: F401
        import soundfile  # noqa: F401
    except ImportError:
        pocketsphinx = None
    require(pocketsphinx is not None, "pocketsphinx/soundfile missing: pip install 'facebones[speech]'")
    import facebones.speech as sp

    return sp


@pytest.fixture(scope="module")
def aligned(speech):
    """Every test recording aligned to its transcript, at 100 fps."""
    return {f: speech.speech_curves(DATA / f, text=t, fps=100) for f, t in TRANSCRIPTS.items()}


def _frame(c, t):
    return int(round(t * c.fps))


def test_goforward_alignment_words_in_order_with_plausible_times(aligned):
    c = aligned["goforward.wav"]
    assert c.source == "aligned"
    words = []
    spans = {}
    for p in c.phones:
        if p.word is not None:
            if not words or words[-1] != p.word:
                words.append(p.word)
            a, b = spans.get(p.word, (p.start, p.end))
            spans[p.word] = (min(a, p.start), max(b, p.end))
    assert words == ["go", "forward", "ten", "meters"]
    # the phones tile the recording: no gap, no overlap, from 0 to its end
    starts = np.array([p.start for p in c.phones])
    ends = np.array([p.end for p in c.phones])
    assert starts[0] == 0 and np.allclose(starts[1:], ends[:-1]) and np.all(ends > starts)
    assert abs(ends[-1] - 44580 / 16000) < 1e-6
    # speech starts after the leading silence and each word lasts like a spoken word (80-800 ms)
    assert 0.1 < spans["go"][0] < 1.0 and spans["meters"][1] < ends[-1] - 0.1
    for w, (a, b) in spans.items():
        assert 0.08 < b - a < 0.8, (w, a, b)
    assert [p.phone for p in c.phones if p.word == "forward"] == ["F", "AO", "R", "W", "ER", "D"]


def test_lips_close_at_every_bilabial_and_labiodental(aligned):
    n = 0
    for name, c in aligned.items():
        for p in c.phones:
            for phones, vis in ((("P", "B", "M"), "PP"), (("F", "V"), "FF")):
                if p.phone in phones:
                    n += 1
                    assert c.column(vis)[_frame(c, p.centre)] >= 0.9, (name, p)
                    if vis == "PP":  # and the jaw is shut: at most a tenth of the clip's widest opening
                        assert c.jaw[_frame(c, p.centre)] <= 0.1 * c.jaw.max(), (name, p)
    assert n >= 15  # clubs, spades, of, five, four, seven, forward, meters


def test_curves_are_weights_and_continuous(aligned, speech):
    rested = 0
    for name, c in aligned.items():
        T = len(c.times)
        assert c.visemes.shape == (T, 15) and c.jaw.shape == (T,)
        assert c.names == speech.VISEMES
        assert c.visemes.min() >= 0 and c.visemes.max() <= 1 + 1e-12
        assert np.allclose(c.visemes.sum(axis=1), 1.0)
        assert 0 <= c.jaw.min() and c.jaw.max() <= 1 and c.jaw.max() > 0.2
        assert np.abs(np.diff(c.visemes, axis=0)).max() <= MAX_STEP_AT_100FPS, name
        assert np.abs(np.diff(c.jaw)).max() <= MAX_STEP_AT_100FPS, name
        # at rest more than 250 ms before the first spoken phone and after the last
        spoken = [p for p in c.phones if p.phone != "SIL"]
        far = (c.times < spoken[0].start - 0.25) | (c.times > spoken[-1].end + 0.25)
        assert not far.any() or c.visemes[far, 0].min() > 0.99, name
        rested += bool(far.any())
    assert rested >= 2


def test_jaw_opens_wider_on_open_vowels(aligned):
    from facebones.speech.phones import VOWELS
    from facebones.speech.timeline import OPEN_VOWELS

    open_jaw, close_jaw = [], []
    for c in aligned.values():
        for p in c.phones:
            if p.phone in VOWELS and p.phone not in ("AY", "AW", "OY", "EY"):
                jaw = c.jaw[_frame(c, p.start) : _frame(c, p.end) + 1].max()
                if p.phone in OPEN_VOWELS:
                    open_jaw.append(jaw)
                elif p.phone in ("IY", "UW"):
                    close_jaw.append(jaw)
    # over all recordings (each has few vowels): open vowels open the jaw more than close ones
    assert len(open_jaw) >= 8 and len(close_jaw) >= 2
    assert np.median(open_jaw) > 1.5 * np.median(close_jaw)


def test_jaw_table_is_on_the_visemes_scale():
    """The jaw curve's per-phone openings and the rig's viseme poses open on one scale (jaw_mm of
    data/visemes.json), and vowels open with their height on the IPA chart."""
    import json

    import facebones
    from facebones.speech import timeline as tl

    recipes = json.loads((Path(facebones.__file__).parent / "data" / "visemes.json").read_text())["visemes"]
    mm = {v: r["jaw_mm"] for v, r in recipes.items()}
    assert tl.CLOSE_VOWEL_JAW_MM == mm["viseme_I"] == mm["viseme_U"]
    assert tl.OPEN_VOWEL_JAW_MM == mm["viseme_aa"]
    for phone, opening in tl.CONSONANT_JAW_MM.items():
        if phone not in ("P", "B", "M"):  # sealed lips: no opening shows
            assert opening == mm["viseme_" + tl.PHONE_VISEMES[phone][0]], phone
    j = {p: v[0] for p, v in tl.PHONE_JAW.items() if v}
    assert j["AA"] == 1.0 and j["P"] == j["B"] == j["M"] == 0.0
    assert (
        j["AA"] > j["AE"] > j["EH"] == j["AH"] == j["AO"] > j["ER"] > j["OW"] > j["IH"] > j["IY"] == j["UW"]
    )
    # the sibilants' jaw is the highest of all speaking positions but the sealed bilabials'
    assert j["S"] == min(v for p, v in j.items() if p not in ("P", "B", "M", "SIL"))


def test_jaw_shut_at_bilabials_not_at_labiodentals():
    """JALI's closure holds the lips at p b m and f v, but only a bilabial seals the mouth: around an f
    the jaw keeps its blended targets, the vowels' included."""
    from facebones.speech.phones import Phone
    from facebones.speech.timeline import PHONE_JAW, VISEMES, blend

    def at_centre(c):
        spans = [("SIL", 0, 0.2), ("AA", 0.2, 0.4), (c, 0.4, 0.48), ("AA", 0.48, 0.7), ("SIL", 0.7, 1.0)]
        ph = [Phone(*s) for s in spans]
        W, J = blend(ph, np.array([0.44]))
        return W[0], J[0]

    w_m, j_m = at_centre("M")
    w_f, j_f = at_centre("F")
    assert w_m[VISEMES.index("viseme_PP")] == 1.0 and j_m == 0.0
    assert w_f[VISEMES.index("viseme_FF")] == 1.0
    assert PHONE_JAW["F"][0] < j_f < PHONE_JAW["AA"][0]


def test_recognition_without_transcript(speech, aligned):
    c = speech.speech_curves(DATA / "goforward.wav", fps=100)
    assert c.source == "recognised" and all(p.word is None for p in c.phones)
    spoken = [p for p in c.phones if p.phone != "SIL"]
    assert len(spoken) >= 8
    ref = aligned["goforward.wav"]
    # speech is found where the aligner found it (within 100 ms at both ends)
    ref_spoken = [p for p in ref.phones if p.phone != "SIL"]
    assert abs(spoken[0].start - ref_spoken[0].start) < 0.1
    assert abs(spoken[-1].end - ref_spoken[-1].end) < 0.1
    # and the lips agree with the aligned ones on most speech frames
    speaking = ref.visemes.argmax(axis=1) != 0
    agree = (c.visemes.argmax(axis=1) == ref.visemes.argmax(axis=1))[speaking].mean()
    assert agree > 0.5


def test_text_only_timing(speech, aligned):
    from facebones.speech.phones import KLATT_DURATIONS, KLATT_FINAL_LENGTHENING

    c = speech.speech_curves(text="Bob, bob.", fps=100)
    assert c.source == "text" and c.jaw.max() > 0.5
    aa = [p for p in c.phones if p.phone == "AA"]
    assert len(aa) == 2
    for p in c.phones:
        if p.phone != "SIL":
            inh, mn = KLATT_DURATIONS[p.phone]
            assert mn / 1000 - 1e-9 <= p.end - p.start <= KLATT_FINAL_LENGTHENING * inh / 1000 + 1e-9
    # each "bob" ends a phrase (a comma, a full stop): its vowel is lengthened, and a pause separates them
    assert any(p.phone == "SIL" and p.end - p.start >= 0.2 - 1e-9 for p in c.phones[1:-1])
    for name, ref in aligned.items():
        ours = speech.speech_curves(text=TRANSCRIPTS[name], fps=100)
        a = [p for p in ref.phones if p.phone != "SIL"]
        b = [p for p in ours.phones if p.phone != "SIL"]
        assert [p.phone for p in a] == [p.phone for p in b]  # the same dictionary pronunciations
        ratio = (b[-1].end - b[0].start) / (a[-1].end - a[0].start)
        assert 0.6 < ratio < 1.5, (name, ratio)  # a speaking rate like the speaker's
    for p in c.phones:
        if p.phone in ("B",):
            assert c.column("PP")[_frame(c, p.centre)] >= 0.9


def test_flac_ogg_and_other_rates_align_alike(speech, aligned, tmp_path):
    import soundfile as sf
    from scipy.signal import resample_poly

    x, rate = sf.read(DATA / "goforward.wav", dtype="float64")
    ref = [p for p in aligned["goforward.wav"].phones if p.word]
    for fmt, new_rate, channels in (("FLAC", 44100, 2), ("OGG", 22050, 1), ("WAV", 8000, 1)):
        y = resample_poly(x, new_rate // 100, rate // 100)
        if channels == 2:
            y = np.stack([y, y], axis=1)
        p = tmp_path / f"go.{fmt.lower()}"
        sf.write(p, y, new_rate, format=fmt)
        c = speech.speech_curves(p, text=TRANSCRIPTS["goforward.wav"], fps=100)
        got = [q for q in c.phones if q.word]
        assert [q.phone for q in got] == [q.phone for q in ref], fmt
        shift = np.median([abs(q.start - r.start) for q, r in zip(got, ref, strict=True)])
        limit = 0.03 if new_rate >= 16000 else 0.05  # 8 kHz loses the band above 4 kHz
        assert shift <= limit, (fmt, shift)


def test_silence_is_a_warning_and_a_rest_clip(speech, tmp_path, caplog):
    import soundfile as sf

    p = tmp_path / "quiet.wav"
    sf.write(p, np.zeros(24000), 48000)
    for text in (None, "go forward"):
        with caplog.at_level(logging.WARNING, logger="facebones.speech"):
            c = speech.speech_curves(p, text=text, fps=30)
        assert c.source == "silence" and len(c.warnings) == 1 and "silent" in c.warnings[0]
        assert "silent" in caplog.text
        assert np.allclose(c.visemes[:, 0], 1.0) and not c.jaw.any()
        assert abs(c.duration - 0.5) < 1 / 30


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({}, "recording, a transcript"),
        ({"audio": DATA / "nope.wav"}, "no such audio file"),
        ({"audio": DATA / "SOURCES.md"}, "not a readable audio file"),
        ({"audio": DATA / "goforward.wav", "text": "... !!!"}, "no pronounceable word"),
        ({"text": "   "}, "no pronounceable word"),
        ({"text": "你好，世界"}, "not in the Latin alphabet"),
        ({"text": "Der schnelle braune Fuchs springt über den faulen Hund"}, "does not look like English"),
        ({"audio": DATA / "goforward.wav", "text": "Le chien est dans la maison"}, "not look like English"),
        ({"text": "xyzzy plugh"}, "not in the English dictionary"),
        ({"text": "go", "fps": 0}, "fps 0 is out of range"),
        ({"text": "go", "fps": "fast"}, "not a number"),
    ],
)
def test_bad_input_is_one_line(speech, kwargs, words):
    with pytest.raises(FacebonesError) as e:
        speech.speech_curves(**kwargs)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_empty_and_unalignable_audio(speech, tmp_path):
    import soundfile as sf

    empty = tmp_path / "empty.wav"
    sf.write(empty, np.zeros(0), 16000)
    with pytest.raises(FacebonesError, match="no samples"):
        speech.speech_curves(empty)
    long_text = " ".join(["the quick brown fox jumps over the lazy dog"] * 3)
    with pytest.raises(FacebonesError, match="cannot be aligned|no word of the transcript"):
        speech.speech_curves(DATA / "goforward.wav", text=long_text)


def test_idle_blinks_and_head(speech):
    c = speech.speech_curves(DATA / "cards_005.wav", fps=30, idle=True, seed=3)
    assert c.blink is not None and c.head is not None
    assert c.blink.min() >= 0 and c.blink.max() <= 1
    assert np.degrees(np.abs(c.head)).max() < 6
    again = speech.speech_curves(text="five five " * 10, fps=30, idle=True, seed=3)
    closed = again.blink > 0.5
    blinks = int(np.sum(closed[1:] & ~closed[:-1]))
    minutes = again.duration / 60
    assert 5 <= blinks / minutes <= 40  # spontaneous blink rates of people talking
    assert speech.speech_curves(text="go", idle=False).blink is None


def test_live_link_csv_and_json_read_back(speech, aligned, tmp_path):
    from facebones.capture import read_capture
    from facebones.speech.livelink import arkit_weights, write_weights

    c = speech.speech_curves(DATA / "goforward.wav", text=TRANSCRIPTS["goforward.wav"], fps=30, idle=True)
    write_weights(c, tmp_path / "take.csv")
    write_weights(c, tmp_path / "take.json")
    with pytest.raises(FacebonesError, match="as .csv"):
        write_weights(c, tmp_path / "take.txt")
    assert not (tmp_path / "take.txt").exists()
    header = (tmp_path / "take.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["Timecode", "BlendShapeCount", "EyeBlinkLeft"] and len(header) == 63
    for name in ("take.csv", "take.json"):
        cap = read_capture(tmp_path / name)
        assert cap.unknown == ()
        assert np.abs(cap.times - c.times).max() < 1e-3
        assert np.abs(cap.weights - arkit_weights(c)).max() < 1e-5
        assert np.abs(cap.column("jawOpen") - c.jaw).max() < 1e-5
        assert np.abs(cap.head - c.head).max() < 1e-5
    import json

    doc = json.loads((tmp_path / "take.json").read_text())
    assert doc["visemes"] == list(c.names) and len(doc["frames"][0]["visemes"]) == 15
    assert [p["phone"] for p in doc["phones"]] == [p.phone for p in c.phones]


def test_docstring_examples(speech):
    import doctest
    import importlib

    for name in ("", ".audio", ".phones", ".timeline", ".livelink", ".chunks"):
        mod = importlib.import_module("facebones.speech" + name)
        res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        assert res.failed == 0 and res.attempted > 0, name


def test_transcript_file(speech, tmp_path):
    from facebones.speech.phones import read_text

    p = tmp_path / "t.txt"
    p.write_bytes("\ufeffGo forward,\r\nten meters.\n".encode())
    c = speech.speech_curves(DATA / "goforward.wav", text=read_text(p), fps=30)
    words = [q.word for q in c.phones if q.word]
    assert words[0] == "go" and words[-1] == "meters" and c.source == "aligned"
    (tmp_path / "bad.txt").write_bytes(b"\xff\xfe\x00go")
    with pytest.raises(FacebonesError, match="not UTF-8"):
        read_text(tmp_path / "bad.txt")
    with pytest.raises(FacebonesError, match="no such transcript file"):
        read_text(tmp_path / "none.txt")


def test_lips_anticipate_the_next_vowel(speech):
    def at(c, phone, vis):
        p = next(p for p in c.phones if p.phone == phone)
        return float(c.column(vis)[_frame(c, p.centre)])

    stoop, steep = speech.speech_curves(text="stoop", fps=100), speech.speech_curves(text="steep", fps=100)
    # the tongue consonants take the coming vowel's lips: rounded in "stoop", spread in "steep"
    assert at(stoop, "T", "U") > 0.5 and at(steep, "T", "I") > 0.5
    assert at(stoop, "T", "I") < 0.05 and at(steep, "T", "U") < 0.05
    # rounding starts two consonants ahead (during the s of "stoop"), more than spreading does
    assert at(stoop, "S", "U") > 0.3 and at(stoop, "S", "U") > 2 * at(steep, "S", "I")


def test_messages_name_the_transcript_source(speech):
    with pytest.raises(FacebonesError, match=r"^notes\.txt: no pronounceable word"):
        speech.speech_curves(text="?!", text_source="notes.txt")


# ------------------------------------------------------------------------ long recordings in chunks

#: Silence put between the recordings of the made long recording: a pause (over MIN_PAUSE_S).
GAP_S = 0.6
#: Its floor noise, -60 dBFS: a quiet room at speech gain, not digital silence.
FLOOR = 1e-3


@pytest.fixture(scope="module")
def long_recording(speech):
    """The test recordings twice over with pauses between them, over CHUNK_MAX_S: (audio, text, where
    each recording starts and ends)."""
    from facebones.speech.audio import as_audio, read_audio

    parts, text, spans, t = [], [], [], GAP_S
    parts.append(np.zeros(int(GAP_S * 16000), np.float32))
    for _ in range(2):
        for name, tx in TRANSCRIPTS.items():
            a = read_audio(DATA / name)
            parts += [a.samples, np.zeros(int(GAP_S * 16000), np.float32)]
            spans.append((t, t + a.duration, tx))
            t += a.duration + GAP_S
            text.append(tx)
    x = np.concatenate(parts)
    x = x + np.random.default_rng(0).normal(0, FLOOR, len(x)).astype(np.float32)
    return as_audio(x, 16000, source="long"), " ".join(text), spans


def _merged(phones):
    """(phone, start, end, word) rows, neighbouring silences merged."""
    out = []
    for p in phones:
        if out and p.phone == "SIL" and out[-1][0] == "SIL":
            out[-1] = ("SIL", out[-1][1], p.end, None)
        else:
            out.append((p.phone, p.start, p.end, p.word))
    return out


def test_long_recordings_are_cut_in_pauses_only(speech, long_recording):
    from facebones.speech.audio import read_audio
    from facebones.speech.chunks import CHUNK_MAX_S, cut_times

    audio, _, spans = long_recording
    assert audio.duration > 2 * CHUNK_MAX_S
    cuts = cut_times(audio)
    assert len(cuts) >= 2
    edges = [0.0, *cuts, audio.duration]
    assert all(b - a <= CHUNK_MAX_S for a, b in zip(edges[:-1], edges[1:], strict=True))
    for c in cuts:  # in a pause between two recordings, never inside one
        assert any(e1 < c < s2 for (_, e1, _), (s2, _, _) in zip(spans[:-1], spans[1:], strict=True)), c
    for name in TRANSCRIPTS:  # a short recording is never cut
        assert cut_times(read_audio(DATA / name)) == []


def test_noisy_recordings_are_cut_in_silence_or_not_at_all(speech, long_recording):
    from facebones.speech.audio import as_audio, frame_levels
    from facebones.speech.chunks import cut_times

    audio, _, _ = long_recording
    x = audio.samples.astype(np.float64)
    ft, db = frame_levels(audio)
    loud = np.percentile(db[db > -50], 95)
    frame = np.minimum(np.arange(len(x)) // 160, len(db) - 1)  # each sample's 10 ms frame
    power = np.mean(x[db[frame] > loud - 30] ** 2)  # the speech's power, for the SNR
    rng = np.random.default_rng(1)
    for snr_db, cut in ((20, True), (10, False)):
        noisy = as_audio(x + rng.normal(0, np.sqrt(power / 10 ** (snr_db / 10)), len(x)), 16000)
        cuts = cut_times(noisy)
        assert bool(cuts) == cut, (snr_db, cuts)
        for c in cuts:  # in silence of the clean recording: within 50 ms, 25 dB below its peaks
            assert db[np.abs(ft - c) <= 0.05].max() < loud - 25, (snr_db, c)


def test_alignment_of_chunks_is_the_alignment_of_the_pieces(speech, long_recording, caplog):
    from facebones.speech.audio import as_audio
    from facebones.speech.chunks import cut_times
    from facebones.speech.phones import align

    audio, text, spans = long_recording
    cuts = cut_times(audio)
    with caplog.at_level(logging.INFO, logger="facebones.speech.phones"):
        got = align(audio, text, workers=2)
    assert "one utterance" not in caplog.text  # the chunks aligned: no fall-back to the whole
    # each piece between two cuts, aligned on its own to the transcripts of the recordings inside it
    edges = [0, *(int(round(c * 16000)) for c in cuts), len(audio.samples)]
    expected = []
    for s, e in zip(edges[:-1], edges[1:], strict=True):
        words = " ".join(tx for a, b, tx in spans if s / 16000 < a and b < e / 16000)
        piece = as_audio(audio.samples[s:e], 16000)
        expected += [
            type(p)(p.phone, p.start + s / 16000, p.end + s / 16000, p.word) for p in align(piece, words)
        ]
    g, x = _merged(got), _merged(expected)
    assert [r[0] for r in g] == [r[0] for r in x] and [r[3] for r in g] == [r[3] for r in x]
    assert np.allclose([r[1:3] for r in g], [r[1:3] for r in x], atol=1e-9)
    # in this process (one worker) the same
    assert _merged(align(audio, text, workers=1)) == g
    # the words are all there, in order, each recording's inside its own span
    words = [p.word for p in got if p.word is not None]
    assert list(dict.fromkeys(words))[:3] == ["go", "forward", "ten"]
    for a, b, _ in spans:
        inside = [p for p in got if p.word is not None and a - 0.05 < p.centre < b + 0.05]
        assert inside


def test_recognition_of_chunks_is_the_recognition_of_the_pieces(speech, long_recording):
    from facebones.speech.audio import as_audio
    from facebones.speech.chunks import cut_times
    from facebones.speech.phones import recognise

    audio, _, _ = long_recording
    edges = [0, *(int(round(c * 16000)) for c in cut_times(audio)), len(audio.samples)]
    expected = []
    for s, e in zip(edges[:-1], edges[1:], strict=True):
        piece = recognise(as_audio(audio.samples[s:e], 16000))
        expected += [type(p)(p.phone, p.start + s / 16000, p.end + s / 16000, p.word) for p in piece]
    g, x = _merged(recognise(audio, workers=2)), _merged(expected)
    assert [r[0] for r in g] == [r[0] for r in x]
    assert np.allclose([r[1:3] for r in g], [r[1:3] for r in x], atol=1e-9)
