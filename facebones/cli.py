"""Command line: ``facebones rig | batch | demo | groups | render | retarget | speak | view``.

Defaults come from :mod:`facebones.constants`.

Bad input prints one line ``facebones: error: …`` and exits with status 2; outputs are
written to a temporary file and renamed, so a failed run leaves nothing behind.
"""

from __future__ import annotations

import signal
import sys

if __name__ == "__main__":  # python -m facebones.cli: Ctrl-C while the modules load is a clean stop too

    def _interrupted_early(signum, frame):
        sys.stderr.write("facebones: interrupted\n")
        raise SystemExit(130)

    signal.signal(signal.SIGINT, _interrupted_early)

import argparse
import json
import logging
import math
import time
import warnings
from pathlib import Path

from . import __version__
from .batching import FORMATS
from .constants import (
    DEFAULT_DENSITY,
    DEFAULT_SEED,
    DEFAULT_SMOOTH,
    DEFAULT_SPEECH_CLIP,
    DEFAULT_SPEECH_FPS,
    DEFAULT_VISEMES,
    DENSITIES,
    DEPTH_GROUPS,
    KMEANS_RUNS,
    READ_EXPRESSIONS,
)
from .engines import ENGINES
from .errors import FacebonesError, count, error_line

log = logging.getLogger("facebones")

#: ``render --size`` bounds: below 32 px a face is a few pixels; above 4096 a sheet of 60 cells is GBs.
MIN_RENDER_SIZE, MAX_RENDER_SIZE = 32, 4096
#: ``render --size`` when not given: pixels per view and per sheet cell; a speech sheet's cell width
#: (a line of 16 phones is two rows of 8 cells, 1600 px wide).
DEFAULT_RENDER_SIZE, SPEECH_SHEET_CELL = 320, 200


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``facebones: error: argument --bones: invalid int value: 'abc'``."""

    def error(self, message: str):
        self.exit(2, f"facebones: error: {message} (see {self.prog} --help)\n")


def _add_rig_options(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--bones", type=int, default=None, metavar="N", help="number of facial bones")
    g.add_argument(
        "--density",
        choices=sorted(DENSITIES),
        default=None,
        help=f"bone density ({', '.join(f'{k}={v}' for k, v in DENSITIES.items())}; "
        f"default {DEFAULT_DENSITY})",
    )
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"k-means seed (default {DEFAULT_SEED})")
    p.add_argument("--runs", type=int, default=KMEANS_RUNS, help=f"k-means runs (default {KMEANS_RUNS})")
    p.add_argument(
        "--up", default=None, help="override the detected up axis: x, y, z, -x, -y, -z or a vector 0,0.9,0.3"
    )
    p.add_argument(
        "--forward", default=None, help="override the direction the face looks: x, -z, ... or a vector"
    )
    p.add_argument("--report", default=None, metavar="OUT.json", help="write the rig report as JSON")
    p.add_argument(
        "--expressions",
        default=None,
        metavar="MY.json",
        help='extra clips: {"clips": {"name": {"aus": {"12": 1.0}, "arkit": {"mouthSmile_L": 0.5}}}}',
    )
    p.add_argument("--no-clips", action="store_true", help="skeleton and skin only, no animation clips")
    p.add_argument(
        "--arkit",
        action="store_true",
        help="also pose ARKit's 52 face shapes: baked as morph targets named after them, and kept as "
        "bone poses for facebones retarget",
    )
    p.add_argument(
        "--visemes",
        action=argparse.BooleanOptionalAction,
        default=DEFAULT_VISEMES,
        help="also pose the 15 Oculus visemes (viseme_sil … viseme_U: jaw opening and lip shape per "
        "phoneme group): baked as morph targets named after them, and kept as bone poses",
    )
    p.add_argument(
        "--landmarks",
        default=None,
        metavar="LM.json",
        help='override face landmarks: {"nose_tip": 123, "chin": [x, y, z], ...} (vertex index or point); '
        "keys: the report's landmarks.points keys and mouth, eye_L, eye_R",
    )
    p.add_argument(
        "--head-bone",
        default=None,
        metavar="NAME",
        help="a character's head bone by node name (default: found by the usual humanoid names, then by "
        "the skeleton's shape)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="facebones", description="Automatic face rigs from a static head mesh.")
    ap.add_argument("--version", action="version", version=f"facebones {__version__}")
    ap.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rig", help="rig a head mesh into a skinned GLB")
    p.add_argument("input", help="head mesh: OBJ, PLY, STL, OFF, GLB/glTF")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        help="output .glb; .usda/.usdc/.usd (UsdSkel); .fbx (needs Blender: scripts/setup_blender.sh)",
    )
    _add_rig_options(p)
    d = sub.add_parser("demo", help="rig the built-in demo head (ICT-FaceKit neutral, MIT)")
    d.add_argument("-o", "--output-dir", default="demo_out", help="output folder (default demo_out)")
    _add_rig_options(d)
    for q in (p, d):
        q.add_argument(
            "--read",
            action=argparse.BooleanOptionalAction,
            default=READ_EXPRESSIONS,
            help="let MediaPipe's face tracker read each emotion clip's apex (report expressions.read; a "
            "warning for each emotion it does not read; about 1-3 s)",
        )
    rp = sub.add_parser("render", help="previews of a rig: contact sheet, animation, bones")
    rp.add_argument("rig", help="a GLB written by facebones rig")
    rp.add_argument(
        "--sheet",
        metavar="OUT.png",
        help="neutral + six emotions, front and three-quarter, framed on the face (a rig without clips: "
        "the neutral views)",
    )
    rp.add_argument(
        "--aus",
        metavar="OUT.png",
        help="review sheet: neutral, six emotions and every action unit at its apex, framed on the face, "
        "labelled with its FACS name, heat-tinted by displacement",
    )
    rp.add_argument(
        "--arkit",
        metavar="OUT.png",
        help="review sheet of the 52 ARKit morph targets (a rig from facebones rig --arkit), labelled, "
        "heat-tinted by displacement",
    )
    rp.add_argument(
        "--no-heat", action="store_true", help="with --aus / --arkit: plain skin, no displacement tint"
    )
    rp.add_argument(
        "--gif",
        metavar="OUT.gif",
        help="an animation (.gif, or .mp4 with imageio-ffmpeg); a rig without the clip: the rest pose "
        "turning",
    )
    rp.add_argument(
        "--speech-sheet",
        metavar="OUT.png",
        help="a speech clip (facebones speak) at the middle of each phone, labelled with the word and the "
        "phone, framed on the mouth (--clip, default speech)",
    )
    rp.add_argument("--clip", help="clip for --gif (default showcase) and --speech-sheet (default speech)")
    rp.add_argument("--fps", type=float, default=15.0)
    rp.add_argument(
        "--size",
        type=int,
        default=None,
        help="pixels per view for --gif, per cell for --sheet and --aus (default 320), per cell width for "
        "--speech-sheet (default 200)",
    )
    rp.add_argument(
        "--bones", metavar="OUT.png", help="depth groups coloured and bones drawn, front and side"
    )
    rp.add_argument("--compare", action="store_true", help="with --bones: sparse and dense side by side")
    rt = sub.add_parser("retarget", help="replay a face capture (ARKit weights) on a rig as a bone clip")
    rt.add_argument("rig", help="a GLB written by facebones rig --arkit")
    rt.add_argument(
        "capture", help="Live Link Face CSV, JSON frames ({time, weights}) or a GLB with ARKit morph weights"
    )
    rt.add_argument(
        "-o",
        "--output",
        required=True,
        help="output .glb: the rig with the new clip (may be RIG itself: an in-place edit, written "
        "atomically)",
    )
    rt.add_argument("--clip", default=None, help="clip name (default: the capture file's stem)")
    rt.add_argument("--fps", type=float, default=None, help="resample the capture to this rate")
    rt.add_argument(
        "--smooth",
        type=float,
        default=DEFAULT_SMOOTH,
        metavar="S",
        help=f"Gaussian smoothing of the weights, seconds (default {DEFAULT_SMOOTH:g}: none)",
    )
    rt.add_argument("--no-head", action="store_true", help="ignore the capture's head rotation")
    rt.add_argument(
        "--force",
        action="store_true",
        help="replace a clip of the same name (a built-in one or an earlier take)",
    )
    rt.add_argument("--report", default=None, metavar="OUT.json", help="write what was replayed as JSON")
    rt.add_argument("--quiet", action="store_true", help="no summary")
    sp = sub.add_parser(
        "speak",
        help="lip-sync: a recording (or a line of text) as a viseme clip on a rig made with --visemes",
        description="Phones from the recording (forced alignment to --text / --text-file, phone "
        "recognition without), blended into the 15 Oculus visemes (Cohen-Massaro dominance, lips always "
        "closing on p b m f v), posed on the rig's viseme bones and appended as one clip.",
    )
    sp.add_argument("rig", help="a GLB written by facebones rig --visemes")
    sp.add_argument("audio", nargs="?", default=None, help="WAV, FLAC or OGG, any rate (omit with --text)")
    sp.add_argument("-o", "--output", required=True, help="output .glb: the rig with the clip (may be RIG)")
    said = sp.add_mutually_exclusive_group()
    said.add_argument("--text", default=None, help="the transcript (English): aligned to the audio")
    said.add_argument("--text-file", default=None, metavar="F", help="the transcript from a UTF-8 file")
    sp.add_argument("--clip", default=DEFAULT_SPEECH_CLIP, help=f"clip name (default {DEFAULT_SPEECH_CLIP})")
    sp.add_argument(
        "--fps", type=float, default=DEFAULT_SPEECH_FPS, help=f"frames per second ({DEFAULT_SPEECH_FPS:g})"
    )
    sp.add_argument("--idle", action="store_true", help="blinks (a rig made with --arkit) and head motion")
    sp.add_argument(
        "--weights-out", default=None, metavar="F", help="also the curves as Live Link Face .csv or .json"
    )
    sp.add_argument("--force", action="store_true", help="replace a clip of the same name")
    sp.add_argument("--report", default=None, metavar="OUT.json", help="write phones and clip as JSON")
    sp.add_argument("--quiet", action="store_true", help="no summary")
    v = sub.add_parser("view", help="show a rig in a local three.js page (loopback only, offline)")
    from .view import add_view_arguments

    add_view_arguments(v)
    b = sub.add_parser(
        "batch",
        help="rig many heads (files, folders, manifests) on a local process pool or a Ray cluster",
        description="Rig every head of the inputs into OUT_DIR/<stem>.<format>, with OUT_DIR/manifest.jsonl "
        "(one row per asset: input hash, options, output, status, error, wall time, bones, face confidence). "
        "A rerun skips the assets whose input and options are unchanged. Exit status 0 when all succeeded, "
        "1 when some failed, 2 for bad arguments.",
    )
    b.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="mesh files, folders (searched recursively) or manifests (.csv / .jsonl with a path column and "
        "optional per-asset rig options: bones, density, seed, runs, up, forward, landmarks, expressions, "
        "clips, arkit, visemes; audio and text: a lip-sync clip from the recording)",
    )
    b.add_argument("-o", "--output-dir", required=True, metavar="OUT_DIR", help="output folder (created)")
    b.add_argument("--engine", choices=ENGINES, default="local", help="local process pool (default) or Ray")
    b.add_argument(
        "--workers", type=int, default=None, metavar="N", help="worker processes / Ray CPUs (default: CPUs)"
    )
    b.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --engine ray: join a running cluster (auto, HOST:6379, ray://HOST:10001); "
        "default: a local Ray",
    )
    b.add_argument("--format", choices=FORMATS, default="glb", help="output format (default glb)")
    b.add_argument("--force", action="store_true", help="rig every asset again (no resume)")
    b.add_argument(
        "--retry-failed", action="store_true", help="also rerun the assets that failed on their input"
    )
    _add_rig_options(b)
    gp = sub.add_parser("groups", help="depth grouping: merge heights and group sizes")
    gp.add_argument("input")
    gp.add_argument("-k", "--groups", type=int, default=DEPTH_GROUPS, help="number of groups to show")
    gp.add_argument("--last", type=int, default=20, help="how many of the last merges to print")
    gp.add_argument("--plot", default=None, metavar="OUT.png", help="draw the dendrogram")
    gp.add_argument("--up", default=None)
    gp.add_argument("--forward", default=None)
    return ap


def _fit_range(ch: dict) -> str:
    fit = list(ch.get("fit", {}).values())
    return f"{min(fit):.2f}-{max(fit):.2f} of the motion" if fit else "no clip"


def _character_line(ch: dict) -> str:
    """The summary's line about a character: its head bone, what was reused, added and kept."""
    kept = ch["kept"]
    what = (
        f"face rig added ({len(ch['added_bones'])} bones"
        + (f"; reused {', '.join(ch['reused_bones'])}" if ch.get("reused_bones") else "")
        + ")"
        if ch["face_rig"] == "added"
        else f"its own {len(ch['driven_bones'])} facial bones play the face clips (fit {_fit_range(ch)})"
        if ch["face_rig"] == "driven"
        else f"face rig not added: {ch['reason']}"
    )
    return (
        f"  character: head bone {ch['head_bone']!r} (by {ch['found_by']}), "
        f"{ch['head_region_vertices']} head-region vertices; {what}; kept {kept['nodes']} nodes, "
        f"{kept['animations']} animations, {kept['morph_targets']} morph targets"
    )


def _summary(rep: dict, out: str, write_s: float) -> str:
    b = rep["bones"]
    region = "head region: " if "character" in rep or "figure" in rep else ""
    lines = [
        f"facebones {__version__}: {region}{rep['vertices']} vertices, {rep['faces']} faces, "
        f"{count(len(rep['parts']), 'part')} "
        f"({rep['kind']}, units ≈ {rep['frame'].get('units_guess')})",
        f"  bones: {b['total']} ({b['facial']} facial; "
        + ", ".join(n for n in b["names"] if not n.startswith("face_"))
        + ")",
        "  depth groups: "
        + ", ".join(f"{k} {v}" for k, v in rep["groups"]["depth_sizes"].items())
        + "; middle: "
        + ", ".join(f"{k} {v}" for k, v in rep["groups"]["middle_sizes"].items()),
        f"  k-means squared error E = {rep['kmeans']['squared_error']:.6g} (best of "
        f"{len(rep['kmeans']['run_squared_errors'])} runs)",
        f"  clips: {len(rep['clips'])}",
        *([_character_line(rep["character"])] if "character" in rep else []),
        "  time: " + ", ".join(f"{k} {v:.3f}s" for k, v in {**rep["timings_s"], "write": write_s}.items()),
        f"  wrote {out}",
    ]
    return "\n".join(lines)


def _run_rig(args, source, out_path: Path, report_path: str | None) -> int:
    """``facebones.rig(...)`` → ``.save()``, the report and the summary."""
    from . import api
    from .io import check_writable, refuse_overwrite, write_text

    api.check_output(out_path)  # an unknown extension or a missing Blender fails before rigging
    refuse_overwrite(
        {"-o": out_path, "--report": report_path},
        {"input": source, "--landmarks": args.landmarks, "--expressions": args.expressions},
    )
    for path in (out_path, report_path):
        if path is not None:
            check_writable(path)  # a missing, read-only or full folder fails before the work
    r = api.rig(
        source,
        bones=args.bones,
        density=args.density,
        progress=not args.quiet and sys.stderr.isatty(),  # a bar on a terminal, never in a log
        **_rig_options(args),
    )
    files = getattr(getattr(r, "mesh", None), "files", ())  # the .mtl and textures, known once read
    refuse_overwrite({"-o": out_path, "--report": report_path}, api.input_files(files) if files else {})
    head = r if isinstance(r, api.Rig) else getattr(r, "face", None)  # a character's or figure's face rig
    if args.read and isinstance(head, api.Rig) and head.clips:
        for w in head.read_expressions()["warnings"]:
            log.warning("warning: %s: %s", head.source, w)
    t = time.perf_counter()
    r.save(out_path)
    rep = r.report()
    if report_path:
        write_text(report_path, json.dumps(rep, indent=2, allow_nan=False))
    write_s = time.perf_counter() - t
    if not args.quiet:
        print(_summary(rep, str(out_path), write_s), file=sys.stderr)
    return 0


def _rig_options(args) -> dict:
    """The rig options of ``_add_rig_options`` other than the density, as ``facebones.rig`` takes them."""
    return {
        "seed": args.seed,
        "runs": args.runs,
        "up": args.up,
        "forward": args.forward,
        "landmarks": args.landmarks,
        "expressions": args.expressions,
        "clips": not args.no_clips,
        "arkit": args.arkit,
        "visemes": args.visemes,
        **({"head_bone": args.head_bone} if args.head_bone is not None else {}),
    }


def _cmd_batch(args) -> int:
    """``facebones.batch(...)``: a summary line on stderr; 1 when some asset failed."""
    from .batching import batch

    if args.report:
        raise FacebonesError(
            "--report is for facebones rig; facebones batch writes each head's figures to "
            "OUT_DIR/manifest.jsonl"
        )
    t = time.perf_counter()
    rows = batch(
        args.inputs,
        args.output_dir,
        engine=args.engine,
        workers=args.workers,
        address=args.address,
        format=args.format,
        force=args.force,
        retry_failed=args.retry_failed,
        progress=not args.quiet and sys.stderr.isatty(),
        **({"bones": args.bones} if args.bones is not None else {}),
        **({"density": args.density} if args.density is not None else {}),
        **_rig_options(args),
    )
    failed = [r for r in rows if r["error"]]
    if not args.quiet:
        wall = time.perf_counter() - t
        n = {s: sum(r["status"] == s for r in rows) for s in ("done", "skipped", "failed")}
        ran = n["done"] + n["failed"]
        rate = f", {60 * ran / wall:.1f} heads/min" if ran and wall > 0 else ""
        before = len(failed) - n["failed"]  # skipped: failed before on the same bytes and options
        again = f" ({before} of the skipped failed before; --retry-failed reruns them)" if before else ""
        print(
            f"facebones batch: {len(rows)} heads: {n['done']} done, {n['skipped']} skipped, {n['failed']} "
            f"failed{again} in {wall:.1f} s{rate}; manifest {Path(args.output_dir) / 'manifest.jsonl'}",
            file=sys.stderr,
        )
    return 1 if failed else 0


def _cmd_groups(args) -> int:
    """The rig's own depth grouping (paper step 2) of the head's skin, cut into ``-k`` groups."""
    import numpy as np

    from .api import rig
    from .io import check_writable, refuse_overwrite

    if args.plot:
        refuse_overwrite({"--plot": args.plot}, {"input": args.input})
        check_writable(args.plot)
    r = rig(args.input, bones=1, runs=1, up=args.up, forward=args.forward, clips=False)
    g = r.grouping
    k = args.groups
    if not 1 <= k <= g.n_samples_:
        raise FacebonesError(f"--groups must be between 1 and {g.n_samples_}, got {k}")
    grouped = r.depth_group >= 0  # the head's skin; inner parts (eyes, teeth) and a bust's body are not
    z = r.frame.to_frame(r.V)[grouped, 2]
    labels = g.predict(z, k)
    h = g.heights_[-args.last :]
    print(
        f"{count(int(grouped.sum()), 'vertex', 'vertices')} of the head's skin grouped (of {len(r.V)}; "
        f"inner parts and body are not); depth axis {np.round(r.frame.R[2], 3).tolist()}; last "
        f"{len(h)} merge heights (largest last; a big jump means a natural group count):"
    )
    for i, hh in enumerate(h):
        print(f"  {len(h) - i + 1:>4} -> {len(h) - i:<4} groups at {hh:.6g}")
    sizes = np.bincount(labels, minlength=k)
    means = np.bincount(labels, weights=z, minlength=k) / np.maximum(sizes, 1)
    print(f"{k} groups (back → front): sizes {sizes.tolist()}, mean depth {np.round(means, 4).tolist()}")
    if args.plot:
        from .plots import dendrogram_figure, save_png

        fig = dendrogram_figure(g.linkage_, n_clusters=k, title=f"{Path(args.input).name}: depth grouping")
        save_png(fig, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _cmd_render(args) -> int:
    import numpy as np

    from . import render as rd
    from .gltf_read import read_for_render
    from .io import check_writable, os_fault, refuse_overwrite

    outputs = {"--sheet": args.sheet, "--aus": args.aus, "--arkit": args.arkit, "--gif": args.gif}
    outputs["--bones"] = args.bones
    outputs["--speech-sheet"] = args.speech_sheet
    if not any(outputs.values()):
        raise FacebonesError(
            "render needs at least one of --sheet, --aus, --arkit, --gif, --bones, --speech-sheet"
        )
    speech_cell = SPEECH_SHEET_CELL if args.size is None else args.size
    args.size = DEFAULT_RENDER_SIZE if args.size is None else args.size
    if not MIN_RENDER_SIZE <= args.size <= MAX_RENDER_SIZE:
        raise FacebonesError(
            f"--size must be from {MIN_RENDER_SIZE} to {MAX_RENDER_SIZE} pixels, got {args.size}"
        )
    if not (math.isfinite(args.fps) and 0 < args.fps <= rd.MAX_FPS):
        raise FacebonesError(
            f"--fps must be a number of frames per second in (0, {rd.MAX_FPS:g}], got {args.fps}"
        )
    src = Path(args.rig)
    if not src.exists():
        raise FacebonesError(f"{src}: no such file; give a GLB written by facebones rig")
    refuse_overwrite(outputs, {"RIG": src})
    for path in outputs.values():
        if path:
            check_writable(path)
    try:
        glb = read_for_render(src)
    except FacebonesError as exc:
        msg = str(exc)
        raise (exc if msg.startswith(str(src)) else FacebonesError(f"{src}: {msg}")) from None
    except OSError as exc:
        raise os_fault(exc, src, "cannot read") or FacebonesError(f"{src}: cannot read ({exc})") from None
    except Exception as exc:
        raise FacebonesError(
            f"{src}: not a readable GLB ({type(exc).__name__}); give a file from facebones rig"
        ) from None
    if args.bones and glb.get("kind") == "character":
        raise FacebonesError(
            f"{src}: --bones draws a head rig's depth groups and bones (facebones rig head.obj); "
            "for a whole character use --sheet, --aus or --gif"
        )
    meta = (glb.get("extras") or {}).get("facebones", {})
    fr = meta.get("frame")
    R = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]]) if fr else None
    size = (args.size, args.size)
    clip = args.clip or "showcase"
    turn = bool(args.gif) and clip not in (glb.get("clips") or {})
    if turn and args.clip:  # asked for by name: an error listing the clips the file has, before any work
        rd.clip_apex(glb, clip)
    missing = [clip] if turn else []  # clips the pictures need and the file lacks: one warning line
    sheet = aus = None
    if args.sheet:
        sheet, lack = rd.expression_sheet(glb, cell=size, R=R)
        missing += [c for c in lack if c not in missing]
    if args.aus:
        aus, lack = rd.au_sheet(glb, cell=size, R=R, heat=not args.no_heat)
        missing += [c for c in lack if c not in missing]
    if args.arkit:
        ark, lack = rd.arkit_sheet(glb, cell=size, R=R, heat=not args.no_heat)
        if lack:
            print(f"facebones: warning: {src}: no ARKit morph {', '.join(lack)}", file=sys.stderr)
        rd.save_png(ark, args.arkit)
        print(f"wrote {args.arkit}", file=sys.stderr)
    if missing:
        none = not glb.get("clips")
        has = "the neutral views" if none else "the clips it has"
        shown = [
            *([f"--sheet shows {has}"] if args.sheet else []),
            *([f"--aus shows {has}"] if args.aus else []),
            *(["--gif shows the rest pose turning"] if turn else []),
        ]
        why = (
            "the file has no clips: rigged with --no-clips? rig it again without it for expressions"
            if none
            else "a character without a face rig? rig it with facebones rig for them"
            if glb.get("kind") == "character"
            else "rigged by an older facebones? rig it again for them"
        )
        print(
            f"facebones: warning: {src}: no clip {', '.join(missing)} ({why}); {', '.join(shown)}",
            file=sys.stderr,
        )
    if sheet is not None:
        rd.save_png(sheet, args.sheet)
        print(f"wrote {args.sheet}", file=sys.stderr)
    if aus is not None:
        rd.save_png(aus, args.aus)
        print(f"wrote {args.aus}", file=sys.stderr)
    if args.speech_sheet:
        from .lipsync import clip_phones

        sclip = args.clip or DEFAULT_SPEECH_CLIP
        rd.clip_apex(glb, sclip)  # a missing clip: the error lists the clips the file has
        phones = clip_phones(src, sclip)
        if phones is None:
            raise FacebonesError(
                f"{src}: clip {sclip!r} carries no phone timing (not made by facebones speak, or by an "
                "older one); run facebones speak again"
            )
        cell = (speech_cell, speech_cell * 11 // 10)
        speech, _ = rd.speech_sheet(glb, sclip, phones, cell=cell, R=R)
        rd.save_png(speech, args.speech_sheet)
        print(f"wrote {args.speech_sheet}", file=sys.stderr)
    if args.gif:
        if turn:
            frames = rd.turntable_frames(glb, fps=args.fps, size=size, R=R)
        else:
            from .lipsync import clip_phones

            framing = "face" if clip_phones(src, clip) is not None else "mesh"  # a speech clip: its mouth
            frames = rd.animation_frames(glb, clip, fps=args.fps, size=size, R=R, frame=framing)
        stored = rd.save_animation(frames, args.gif, fps=args.fps)
        held = f"; the file stores {stored}: held poses are merged" if stored != len(frames) else ""
        print(
            f"wrote {args.gif} ({len(frames)} frames at {args.fps:g} fps, "
            f"{len(frames) / args.fps:.2f} s{held})",
            file=sys.stderr,
        )
    if args.bones:
        from .api import rig

        st = meta.get("settings", {})
        if args.compare:
            counts = [(f"{d}: {DENSITIES[d]} facial bones", DENSITIES[d]) for d in ("sparse", "dense")]
        else:
            counts = [(None, st.get("facial_bones"))]
        panels = []
        for title, k in counts:
            r = rig(
                (glb["V"], glb["parts"]),
                bones=k,
                seed=st.get("seed", DEFAULT_SEED),
                runs=st.get("runs", KMEANS_RUNS),
                up=st.get("up"),
                forward=st.get("forward"),
                clips=False,
            )
            groups = np.where(r.facial_group >= 0, 3 + r.facial_group, r.depth_group)
            panels.append(
                rd.bones_figure(
                    r.V,
                    r.parts,
                    groups,
                    r.joint_positions,
                    r.joint_parents,
                    r.joint_names,
                    R=r.frame.R,
                    title=title,
                )
            )
        rd.save_png(np.concatenate(panels, axis=1), args.bones)
        print(f"wrote {args.bones}", file=sys.stderr)
    return 0


def _cmd_retarget(args) -> int:
    from .io import check_writable, refuse_overwrite, write_text
    from .replay import retarget

    refuse_overwrite(
        {"-o": args.output, "--report": args.report}, {"RIG": args.rig, "CAPTURE": args.capture},
        allow=(("-o", "RIG"),),
    )
    if args.report:
        check_writable(args.report)
    res = retarget(
        args.rig,
        args.capture,
        args.output,
        clip=args.clip,
        fps=args.fps,
        smooth=args.smooth,
        head=not args.no_head,
        force=args.force,
    )
    if args.report:
        write_text(args.report, json.dumps(res.report, indent=2, allow_nan=False))
    if not args.quiet:
        rep = res.report
        print(
            f"{args.output}: clip {rep['clip']!r}, {rep['frames']} frames, {rep['duration_s']:.2f} s, "
            f"{len(rep['shapes'])} ARKit shapes" + (", head rotation" if rep["head"] else ""),
            file=sys.stderr,
        )
    return 0


def _cmd_speak(args) -> int:
    from .files import check_writable, refuse_overwrite, write_text
    from .lipsync import speak
    from .speech.phones import read_text

    inputs = {"RIG": args.rig} | ({"AUDIO": args.audio} if args.audio else {})
    inputs |= {"--text-file": args.text_file} if args.text_file else {}
    refuse_overwrite(
        {"-o": args.output, "--report": args.report, "--weights-out": args.weights_out}, inputs,
        allow=(("-o", "RIG"),),
    )
    if args.report:
        check_writable(args.report)
    text = read_text(args.text_file) if args.text_file else args.text
    res = speak(
        args.rig,
        args.audio,
        text,
        out=args.output,
        clip=args.clip,
        fps=args.fps,
        idle=args.idle,
        force=args.force,
        weights_out=args.weights_out,
        text_source=args.text_file or "--text",
    )
    if args.report:
        write_text(args.report, json.dumps(res.report, indent=2, allow_nan=False))
    if not args.quiet:
        rep = res.report
        print(
            f"{args.output}: clip {rep['clip']!r}, {rep['frames']} frames, {rep['duration_s']:.2f} s, "
            f"{len(rep['phones'])} phones ({rep['source']})" + (", idle" if args.idle else ""),
            file=sys.stderr,
        )
    return 0


def _glue_axis_values(argv: list) -> list:
    """``--up -z`` → ``--up=-z``: argparse would read a leading minus as an option."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in ("--up", "--forward") and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


class _Deferred(logging.Handler):
    """Holds facebones' warnings until the command ends: shown when it succeeds, dropped when it fails
    (a failed run prints one line, the error, not the warnings met on the way to it)."""

    def __init__(self):
        super().__init__()
        self.lines: list[str] = []
        self.setFormatter(logging.Formatter("facebones: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(self.format(record))


#: Commands whose warnings are shown as they happen (long runs: a batch's per-head lines, a server).
LIVE_LOG_COMMANDS = ("batch", "view")


def _configure_logging(debug: bool, live: bool) -> _Deferred | None:
    """facebones' own log lines on stderr as ``facebones: …``; other libraries' only with --debug.

    Returns the handler holding the warnings of a command that shows them at its end (None: live).
    """
    root = logging.getLogger()
    if root.handlers:  # configured by the host program (or a test's log capture): leave it
        return None
    h: logging.Handler = logging.StreamHandler() if live or debug else _Deferred()
    if not isinstance(h, _Deferred):
        h.setFormatter(logging.Formatter("facebones: %(message)s"))
    if not debug:
        h.addFilter(lambda r: r.name == "facebones" or r.name.startswith("facebones."))
    root.addHandler(h)
    root.setLevel(logging.DEBUG if debug else logging.WARNING)
    return h if isinstance(h, _Deferred) else None


def _stop_on_sigterm():
    """SIGTERM stops a command as Ctrl-C does (KeyboardInterrupt: temporary files removed, exit 130),
    unless the process was started with it ignored; a batch installs its own handler while it runs.
    Returns the handler to restore (None: unchanged)."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    try:
        if signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
            return signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread (an embedding host): leave it to the host
        pass
    return None


def main(argv=None) -> int:
    if signal.getsignal(signal.SIGINT) is globals().get("_interrupted_early"):
        signal.signal(signal.SIGINT, signal.default_int_handler)
    previous = _stop_on_sigterm()
    try:
        return _main(argv)
    except KeyboardInterrupt:  # before the command started (building the parser): nothing to clean
        print("facebones: interrupted", file=sys.stderr)
        return 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv) -> int:
    ap = build_parser()
    args = ap.parse_args(_glue_axis_values(list(sys.argv[1:] if argv is None else argv)))
    held = _configure_logging(args.debug, live=args.command in LIVE_LOG_COMMANDS)
    try:
        with warnings.catch_warnings():
            if not args.debug:  # numpy's and the libraries' warnings: ours to put in words, not theirs
                warnings.simplefilter("ignore")
            rc = _dispatch(args)
    finally:
        if held is not None:
            logging.getLogger().removeHandler(held)
    if held is not None and rc == 0:
        for line in held.lines:
            print(line, file=sys.stderr)
    return rc


def _dispatch(args) -> int:
    """Run the command: 0 done, 2 the user's input or system (one line), 1 our bug, 130 interrupted."""
    from .files import os_fault

    try:
        if args.command == "rig":
            return _run_rig(args, args.input, Path(args.output), args.report)
        if args.command == "demo":
            from .api import DEMO_MESH

            out = Path(args.output_dir)
            try:
                out.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise FacebonesError(f"{out}: cannot create the output folder ({exc.strerror})") from None
            return _run_rig(
                args, DEMO_MESH, out / "demo_head.glb", args.report or str(out / "demo_head.json")
            )
        if args.command == "batch":
            return _cmd_batch(args)
        if args.command == "groups":
            return _cmd_groups(args)
        if args.command == "view":
            from .view import main_view

            return main_view(args)
        if args.command == "render":
            return _cmd_render(args)
        if args.command == "retarget":
            return _cmd_retarget(args)
        if args.command == "speak":
            return _cmd_speak(args)
    except FacebonesError as exc:
        print(error_line(exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("facebones: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback for users; --debug shows it
        fault = os_fault(exc) if isinstance(exc, OSError) else None
        if fault is not None:  # a full disk, a quota, a read-only folder: the user's system, in words
            print(error_line(fault), file=sys.stderr)
            return 2
        if args.debug:
            raise
        print(error_line(exc), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
