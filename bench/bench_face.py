"""Face-understanding benchmark: head-frame error over random rotations and scales, landmark error.

Run: .venv/bin/python bench/bench_face.py [--rotations N]   (writes bench/RESULTS_face.md)

For every public head of the corpus (``FACEBONES_CORPUS``, default ``<repo>/../shared/corpus``)
``find_frame`` runs on the head as given and under N seeded random rotations
(``Rotation.random(random_state=i)``, i = 1..N) with scales cycling ×0.01, ×1, ×100. Frame
error = max(angle(R[1], true up), angle(R[2], true forward)) in degrees. Landmark error is
measured with the full rig on the MediaPipe mask (vertex i is landmark i) and on ICT (its
iBUG-68 landmark vertices), as given and under 5 random rotations, in units of the true
outer-eye spacing. Then the whole rig on ICT as given is timed (3 repeats, median).
"""

import argparse
import datetime
import json
import os
import platform
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from facebones.character import find_head
from facebones.face import find_frame
from facebones.face.frame import FRAME_WARN, sample_surface, symmetry_normal
from facebones.formats.gltf import read_scene
from facebones.io import load_mesh
from facebones.pipeline import rig
from facebones.topology import weld, welded_faces

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
OUT = HERE / "RESULTS_face.md"
SCALES = (0.01, 1.0, 100.0)
THRESH_DEG = 10.0
DONE_DEG = 25.0  # "frame right": within this of the truth
N_LANDMARK_ROT = 5
N_RIG_REPEATS = 3

Y, Z, MZ = (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0)
# (label, file[#variant], up, forward) in the file's coordinates; None: computed (the robot, see
# robot_truth). Variants (see load_head): "#head" the head region of a character, "#cluster-N" a low-poly
# stand-in by vertex clustering (cell = bounding-box diagonal / N), "#eyes-closed" the mask with its
# eyelids shut.
HEADS = [
    ("ICT FaceKit", "ict-facekit/generic_neutral_mesh.obj", Y, Z),
    ("MediaPipe mask", "mediapipe-canonical/canonical_face_model.obj", Y, Z),
    ("Lee Perry-Smith (obj)", "lee-perry-smith/LeePerrySmith.obj", Y, Z),
    ("Lee Perry-Smith (glb)", "lee-perry-smith/LeePerrySmith.glb", Y, Z),
    ("robot head", "robot-expressive-head/robot_head_neutral.obj", None, None),
    ("Suzanne", "suzanne/suzanne.obj", Y, Z),  # the low-poly file faces +Z (checked by rendering)
    ("SuzanneHi", "suzanne/suzanneHi.obj", Y, MZ),
    ("fox head region", "quaternius-fox/Fox.glb#head", Y, Z),  # corpus README: +Y up, head toward +Z
    ("Rocketbox head", "rocketbox-female-adult-01/head.obj", Y, Z),
    ("Ready Player Me head", "rpm-template-xr/head.obj", Y, Z),
    ("Lee Perry-Smith, 410 vertices (made)", "lee-perry-smith/LeePerrySmith.obj#cluster-20", Y, Z),
    ("Lee Perry-Smith, 154 vertices (made)", "lee-perry-smith/LeePerrySmith.obj#cluster-12", Y, Z),
    ("MediaPipe mask, eyes closed (made)", "mediapipe-canonical/canonical_face_model.obj#eyes-closed", Y, Z),
]
# MediaPipe canonical mesh eyelids: (upper, lower) landmark pairs across each eye's opening, from the
# published 468-point topology (right eye upper 246 161 160 159 158 157 173 over lower 7 163 144 145 153
# 154 155; left eye likewise, mirrored).
EYELID_PAIRS = (
    (246, 7), (161, 163), (160, 144), (159, 145), (158, 153), (157, 154), (173, 155),
    (466, 249), (388, 390), (387, 373), (386, 374), (385, 380), (384, 381), (398, 382),
)  # fmt: skip

MASK_IDX = {
    "eye_outer_R": 33, "eye_inner_R": 133, "eye_inner_L": 362, "eye_outer_L": 263,
    "brow_R": 105, "brow_L": 334, "nose_tip": 4, "mouth_R": 61, "mouth_L": 291,
    "lip_upper": 0, "lip_lower": 17, "chin": 152,
}  # fmt: skip
# ICT's vertex_indices.json "idx_to_landmark_verts" is the 68-point iBUG/dlib layout (36/39 right
# eye outer/inner, 42/45 left eye inner/outer, 30 nose tip, 48/54 mouth right/left; checked on the
# mesh: 36 lies at -x, the head's right). Only these unambiguous keys are used.
ICT_IBUG = {
    "eye_outer_R": 36, "eye_inner_R": 39, "eye_inner_L": 42, "eye_outer_L": 45,
    "nose_tip": 30, "mouth_R": 48, "mouth_L": 54,
}  # fmt: skip


def unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(unit(a) @ unit(b), -1.0, 1.0))))


def robot_truth(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """README frame (+Y up, +Z forward) turned by the minimal rotation taking +X to the symmetry normal."""
    P, _ = sample_surface(V, F, 4000, 0)
    n, _ = symmetry_normal(P, float(np.linalg.norm(np.ptp(V, 0))))
    n = unit(n) * (1.0 if n[0] > 0 else -1.0)
    rot, _ = Rotation.align_vectors([n], [[1.0, 0.0, 0.0]])
    return rot.apply([0.0, 1.0, 0.0]), rot.apply([0.0, 0.0, 1.0])


def load_head(rel: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) and triangles (m, 3) of a bench head (``file#variant``, see HEADS)."""
    path, _, variant = rel.partition("#")
    if variant == "head":  # the head region find_head returns for a character, its parts concatenated
        info = find_head(read_scene(CORPUS / path))
        Vs = [np.asarray(p["V"], float) for p in info.rigged]
        offs = np.cumsum([0] + [len(v) for v in Vs[:-1]])
        F = np.concatenate([np.asarray(p["F"]) + o for p, o in zip(info.rigged, offs, strict=True)])
        return np.concatenate(Vs), F
    m = load_mesh(CORPUS / path)
    V, F = np.asarray(m.V, float), np.asarray(m.F)
    if variant.startswith("cluster-"):  # vertex clustering (Rossignac & Borrel 1993): a vertex per cell
        rep, U = weld(V, float(np.linalg.norm(np.ptp(V, 0))) / int(variant.split("-")[1]))
        Fw = welded_faces(F, rep)
        used = np.unique(Fw)
        remap = np.full(len(U), -1)
        remap[used] = np.arange(len(used))
        return U[used], remap[Fw]
    if variant == "eyes-closed":
        V = V.copy()
        for a, b in EYELID_PAIRS:
            V[a] = V[b] = 0.5 * (V[a] + V[b])
    return V, F


def cases(n_rot: int):
    """(label, rotation matrix, scale): the head as given, then rot 1..N."""
    yield "given", np.eye(3), 1.0
    for i in range(1, n_rot + 1):
        s = SCALES[(i - 1) % len(SCALES)]
        yield f"rot {i} ×{s:g}", Rotation.random(random_state=i).as_matrix(), s


def frame_bench(n_rot: int):
    tables, summary, over = [], [], []
    for label, rel, up, fw in HEADS:
        V0, F = load_head(rel)
        if up is None:
            up_t, fw_t = robot_truth(V0, F)
            note = (
                f"Truth: +Y/+Z turned onto the symmetry plane: up {np.round(up_t, 3).tolist()}, "
                f"forward {np.round(fw_t, 3).tolist()}."
            )
        else:
            up_t, fw_t = np.array(up), np.array(fw)
            note = f"Truth: up {list(up)}, forward {list(fw)}."
        rows, errs, times, srcs, warned = [], [], [], Counter(), []
        for case, Rm, s in cases(n_rot):
            V = (V0 @ Rm.T) * s
            t = time.perf_counter()
            face = find_frame(V, F)
            dt = time.perf_counter() - t
            R = face.frame.R
            err = max(angle(R[1], Rm @ up_t), angle(R[2], Rm @ fw_t))
            src = face.frame.info.get("frame_from", "?")
            det = "—" if face.detection is None else f"{face.detection.score:.2f}"
            warn = face.frame.confidence < FRAME_WARN
            rows.append(
                f"| {case} | {err:.1f} | {src} | {face.frame.confidence:.2f}{' (warns)' if warn else ''} "
                f"| {det} | {dt:.2f} |"
            )
            errs.append(err)
            warned.append(warn)
            times.append(dt)
            srcs[src] += 1
            if err > THRESH_DEG:
                over.append((label, case, err, src, warn))
            print(f"{label:24s} {case:14s} err {err:6.1f}  {src:38s} conf {face.frame.confidence:.2f}  "
                  f"{dt:.2f} s", flush=True)  # fmt: skip
        tables.append(
            f"### {label} (`{rel}`, {len(V0):,} vertices)\n\n{note}\n\n"
            "| case | frame error (°) | source | confidence | detector score | time (s) |\n"
            "|---|---:|---|---:|---:|---:|\n" + "\n".join(rows) + "\n"
        )
        within = sum(e <= THRESH_DEG for e in errs)
        done = sum(e <= DONE_DEG for e in errs)
        silent = sum(e > DONE_DEG and not w for e, w in zip(errs, warned, strict=True))
        src_txt = ", ".join(f"{k} {v}" for k, v in srcs.most_common())
        summary.append(
            f"| {label} | {len(errs)} | {within}/{len(errs)} | {done}/{len(errs)} | {max(errs):.1f} | "
            f"{sum(warned)} | {silent} | {statistics.median(times):.2f} | {src_txt} |"
        )
    return tables, summary, over


def landmark_error(r, V: np.ndarray, idx: dict) -> tuple[float, float, str, int, Counter, dict]:
    """Mean and max error over found keys (÷ true outer-eye spacing), worst key, keys found, sources."""
    pts, sources = r.landmarks["points"], r.landmarks["sources"]
    spacing = float(np.linalg.norm(V[idx["eye_outer_L"]] - V[idx["eye_outer_R"]]))
    per = {}
    for k, i in idx.items():
        if pts.get(k) is not None:
            per[k] = float(np.linalg.norm(np.asarray(pts[k], float) - V[i])) / spacing
    src = Counter(sources[k] for k in idx if pts.get(k) is not None)
    worst = max(per, key=per.get) if per else "—"
    mean = float(np.mean(list(per.values()))) if per else float("nan")
    return mean, (per[worst] if per else float("nan")), worst, len(per), src, per


def landmark_bench():
    ict_json = json.loads((CORPUS / "ict-facekit/vertex_indices.json").read_text())
    ibug = ict_json["idx_to_landmark_verts"]
    ict_idx = {k: int(ibug[j]) for k, j in ICT_IBUG.items()}
    rows, per_key = [], {}
    for label, rel, idx in (
        ("MediaPipe mask", "mediapipe-canonical/canonical_face_model.obj", MASK_IDX),
        ("ICT FaceKit", "ict-facekit/generic_neutral_mesh.obj", ict_idx),
    ):
        m = load_mesh(CORPUS / rel)
        V0 = np.asarray(m.V, float)
        for i in range(N_LANDMARK_ROT + 1):
            Rm = np.eye(3) if i == 0 else Rotation.random(random_state=i).as_matrix()
            V = V0 @ Rm.T  # the truth rotates with the vertices it is read from
            r = rig(V, m.parts)
            mean, mx, worst, found, src, per = landmark_error(r, V, idx)
            case = "given" if i == 0 else f"rot {i}"
            if i == 0:
                per_key[label] = per
            src_txt = ", ".join(f"{k} {v}" for k, v in src.most_common())
            rows.append(
                f"| {label} | {case} | {found}/{len(idx)} | {mean:.3f} | {mx:.3f} ({worst}) | {src_txt} |"
            )
            print(f"landmarks {label:16s} {case:6s} found {found}/{len(idx)} mean {mean:.3f} "
                  f"max {mx:.3f} ({worst}) {src_txt}", flush=True)  # fmt: skip
    keys = list(MASK_IDX)
    key_rows = [
        f"| {label} | " + " | ".join(f"{per[k]:.3f}" if k in per else "—" for k in keys) + " |"
        for label, per in per_key.items()
    ]
    key_table = (
        "| head (as given) | " + " | ".join(keys) + " |\n|---|" + "---:|" * len(keys) + "\n"
        + "\n".join(key_rows) + "\n"
    )  # fmt: skip
    return rows, key_table


def ict_timing():
    m = load_mesh(CORPUS / "ict-facekit/generic_neutral_mesh.obj")
    frames, totals, walls = [], [], []
    for _ in range(N_RIG_REPEATS):
        t = time.perf_counter()
        r = rig(m.V, m.parts)
        walls.append(time.perf_counter() - t)
        frames.append(r.timings["frame"])
        totals.append(sum(r.timings.values()))
    return statistics.median(frames), statistics.median(totals), statistics.median(walls)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rotations", type=int, default=20, help="random rotations per head (default 20)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    tables, summary, over = frame_bench(args.rotations)
    lm_rows, key_table = landmark_bench()
    frame_s, total_s, wall_s = ict_timing()
    minutes = (time.perf_counter() - t0) / 60

    cmd = ".venv/bin/python bench/bench_face.py" + "".join(f" {a}" for a in sys.argv[1:])
    over_txt = (
        "\n".join(
            f"- {h}, {c}: {e:.1f}° (source: {s}{'; the rig warns' if w else '; NO warning'})"
            for h, c, e, s, w in over
        )
        if over
        else "- none"
    )
    text = "\n".join(
        [
            "# Face understanding: head frame and landmarks",
            "",
            f"Command: `{cmd}` on {platform.machine()} ({os.cpu_count()} cores), Python "
            f"{platform.python_version()}, {datetime.date.today().isoformat()}; total {minutes:.1f} min "
            "(shared machine: times are indicative).",
            "",
            "**Development-set figures: every head here was looked at while building the face stage** "
            "(the creature rules — neck cut, muzzle, brain case — were derived from anatomy and checked on "
            "the fox head region, the robot head and both Suzannes; the neck-cut measurements were also "
            "looked at on ICT, Lee Perry-Smith, Rocketbox and Ready Player Me; the made heads were run while "
            "the rules were written, no constant was set from them). No held-out head by another author "
            "is in the corpus.",
            "",
            "Made heads: *N vertices* = Lee Perry-Smith by vertex clustering (cell = bounding-box diagonal "
            "/ 20 and / 12); *eyes closed* = the MediaPipe mask with each upper-eyelid vertex and its "
            "lower-eyelid partner moved to their midpoint. Fox head region = "
            "`find_head(read_scene('quaternius-fox/Fox.glb')).rigged`, parts concatenated.",
            "",
            f"`find_frame(V, F)` on each corpus head as given and under {args.rotations} seeded random "
            "rotations (`Rotation.random(random_state=i)`, i = 1..N) with scales cycling ×0.01, ×1, ×100. "
            "Frame error = max(angle(y, true up), angle(z, true forward)) in degrees. Time = `find_frame` "
            "wall time (perf_counter, one run; the first case of the first head also loads the detector "
            "models). Source = `frame.info['frame_from']`. A frame with confidence under "
            f"`FRAME_WARN` = {FRAME_WARN:g} makes the rig warn (and name --up/--forward); the done bar of "
            f"the creature frame is {DONE_DEG:g}°, so the summary counts cases over it that do not warn.",
            "",
            "## Summary",
            "",
            f"| head | cases | within {THRESH_DEG:g}° | within {DONE_DEG:g}° | max error (°) | "
            f"warns (confidence < {FRAME_WARN:g}) | over {DONE_DEG:g}° without a warning | "
            "median time (s) | sources |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---|",
            *summary,
            "",
            f"Cases over {THRESH_DEG:g}°:",
            "",
            over_txt,
            "",
            "## Landmarks",
            "",
            "Full `rig(V, parts)`; error of each found key = distance to the truth / true outer-eye "
            "spacing; mean and max over the found keys. Rotations are `Rotation.random(random_state=i)`, "
            "scale ×1; the truth is read from the rotated vertices. MediaPipe mask: vertex i is "
            "landmark i (12 keys). ICT: `vertex_indices.json` → `idx_to_landmark_verts` is the iBUG "
            "68-point layout; used: eye corners (36, 39, 42, 45), nose tip (30), mouth corners "
            "(48, 54) = 7 keys; brows, lips and chin are not scored on ICT (no unambiguous match).",
            "",
            "| head | case | keys found | mean error | max error (key) | sources of found keys |",
            "|---|---|---:|---:|---:|---|",
            *lm_rows,
            "",
            "Per key, as given:",
            "",
            key_table,
            f"Whole rig on ICT as given, in-process ({N_RIG_REPEATS} repeats, median; detector models "
            f"already loaded): frame stage {frame_s:.3f} s, sum of stages {total_s:.3f} s, "
            f"`rig()` wall {wall_s:.3f} s.",
            "",
            "## Per head",
            "",
            *tables,
        ]
    )
    tmp = OUT.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, OUT)
    print(f"wrote {OUT} ({minutes:.1f} min)")


if __name__ == "__main__":
    main()
