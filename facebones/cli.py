"""Command line: ``facebones rig | batch | demo | groups | render | retarget | view``.

Defaults come from :mod:`facebones.constants`.

Bad input prints one line ``facebones: error: …`` and exits with status 2; outputs are
written to a temporary file and renamed, so a failed run leaves nothing behind.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from . import __version__
from .batching import FORMATS
from .constants import DEFAULT_DENSITY, DEFAULT_SEED, DEFAULT_SMOOTH, DENSITIES, DEPTH_GROUPS, KMEANS_RUNS
from .engines import ENGINES
from .errors import FacebonesError

log = logging.getLogger("facebones")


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
        "--landmarks",
        default=None,
        metavar="LM.json",
        help='override face landmarks: {"nose_tip": 123, "chin": [x, y, z], ...} (vertex index or point); '
        "keys: the report's landmarks.points keys and mouth, eye_L, eye_R",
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
    rp.add_argument("--clip", help="clip for --gif (default showcase)")
    rp.add_argument("--fps", type=float, default=15.0)
    rp.add_argument(
        "--size",
        type=int,
        default=320,
        help="pixels per view for --gif, per cell for --sheet and --aus (default 320)",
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
    rt.add_argument("-o", "--output", required=True, help="output .glb: the rig with the new clip")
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
    rt.add_argument("--report", default=None, metavar="OUT.json", help="write what was replayed as JSON")
    rt.add_argument("--quiet", action="store_true", help="no summary")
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
        "clips, arkit)",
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


def _summary(rep: dict, out: str, write_s: float) -> str:
    b = rep["bones"]
    lines = [
        f"facebones {__version__}: {rep['vertices']} vertices, {rep['faces']} faces, "
        f"{len(rep['parts'])} parts "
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
        "  time: " + ", ".join(f"{k} {v:.3f}s" for k, v in {**rep["timings_s"], "write": write_s}.items()),
        f"  wrote {out}",
    ]
    return "\n".join(lines)


#: API parameter → CLI option, for the messages of :class:`facebones.api.ParameterError`.
OPTION_OF = {
    "bones": "--bones",
    "density": "--density",
    "seed": "--seed",
    "runs": "--runs",
    "up": "--up",
    "forward": "--forward",
    "landmarks": "--landmarks",
    "expressions": "--expressions",
    "clips": "--no-clips",
    "mesh_or_path": "input",
    "workers": "--workers",
    "format": "--format",
}


def error_line(exc: BaseException) -> str:
    """The one line ``facebones`` prints for an error (also a failed asset's ``error`` in a batch manifest).

    A :class:`~facebones.errors.FacebonesError` gives ``facebones: error: <message>`` (a
    :class:`~facebones.api.ParameterError` named by its option); anything else is an internal error.
    """
    if isinstance(exc, FacebonesError):
        param = getattr(exc, "param", None)  # facebones.api.ParameterError: name the option
        msg = f"{OPTION_OF.get(param, param)} {exc.detail}" if param else str(exc)
        return f"facebones: error: {msg}"
    return (
        f"facebones: error: internal error ({type(exc).__name__}: {exc}); rerun with --debug and report it"
    )


def _run_rig(args, source, out_path: Path, report_path: str | None) -> int:
    """``facebones.rig(...)`` → ``.save()``, the report and the summary."""
    from . import api
    from .io import write_text

    api.check_output(out_path)  # an unknown extension or a missing Blender fails before rigging
    r = api.rig(
        source,
        bones=args.bones,
        density=args.density,
        progress=not args.quiet and sys.stderr.isatty(),  # a bar on a terminal, never in a log
        **_rig_options(args),
    )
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
    import numpy as np

    from .face.frame import detect_frame
    from .grouping import DepthGrouping
    from .io import load_mesh
    from .pipeline import validate_mesh

    mesh = load_mesh(args.input)
    V, F = validate_mesh(mesh.V, mesh.parts, mesh.source)
    fr = detect_frame(V, F, up=args.up, forward=args.forward)
    z = fr.to_frame(V)[:, 2]
    k = args.groups
    if k < 1 or k > len(z):
        raise FacebonesError(f"--groups must be between 1 and {len(z)}, got {k}")
    g = DepthGrouping(n_clusters=k).fit(z)
    h = g.heights_[-args.last :]
    print(
        f"{len(z)} vertices; depth axis {np.round(fr.R[2], 3).tolist()}; last {len(h)} merge heights "
        "(largest last; a big jump means a natural group count):"
    )
    for i, hh in enumerate(h):
        print(f"  {len(h) - i + 1:>4} -> {len(h) - i:<4} groups at {hh:.6g}")
    sizes = np.bincount(g.labels_, minlength=k)
    print(f"{k} groups (back → front): sizes {sizes.tolist()}, mean depth {np.round(g.means_, 4).tolist()}")
    if args.plot:
        from .plots import dendrogram_figure, save_png

        fig = dendrogram_figure(g.linkage_, n_clusters=k, title=f"{Path(args.input).name}: depth grouping")
        save_png(fig, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _cmd_render(args) -> int:
    import numpy as np

    from . import render as rd
    from .gltf_read import read_glb

    if not (args.sheet or args.aus or args.arkit or args.gif or args.bones):
        raise FacebonesError("render needs at least one of --sheet, --aus, --arkit, --gif, --bones")
    src = Path(args.rig)
    if not src.exists():
        raise FacebonesError(f"{src}: no such file")
    try:
        glb = read_glb(src.read_bytes())
    except FacebonesError:
        raise
    except Exception as exc:
        raise FacebonesError(
            f"{src}: not a readable GLB ({type(exc).__name__}); give a file from facebones rig"
        ) from None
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
    if args.gif:
        if turn:
            frames = rd.turntable_frames(glb, fps=args.fps, size=size, R=R)
        else:
            frames = rd.animation_frames(glb, clip, fps=args.fps, size=size, R=R)
        rd.save_animation(frames, args.gif, fps=args.fps)
        print(f"wrote {args.gif} ({len(frames)} frames)", file=sys.stderr)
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
    from .io import write_text
    from .replay import retarget

    res = retarget(
        args.rig,
        args.capture,
        args.output,
        clip=args.clip,
        fps=args.fps,
        smooth=args.smooth,
        head=not args.no_head,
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


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(_glue_axis_values(list(sys.argv[1:] if argv is None else argv)))
    logging.basicConfig(level=logging.WARNING, format="facebones: %(message)s")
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
    except FacebonesError as exc:
        print(error_line(exc), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("facebones: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # never a traceback for users; --debug shows it
        if args.debug:
            raise
        print(error_line(exc), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
