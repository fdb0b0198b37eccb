"""ARKit shapes and capture replay on the ICT head (issue 11).

Run: .venv/bin/python bench/bench_arkit.py   (writes bench/RESULTS_arkit.md; about a minute)

1. Morphs: each baked ARKit morph (``facebones rig --arkit``) against ICT's shape of the same
   name: cosine of the displacement fields over all 26,719 vertices after removing whole-head
   rigid motion (Kabsch), and the amplitude ratio ‖ours‖ / ‖ICT‖. Also on ICT turned by random
   rotations and scaled to metres, and on ICT decimated by vertex clustering (a new topology: the
   reference deltas are averaged over each cluster).
2. Replay: a synthetic 10 s capture at 60 fps (smooth random bumps, a few shapes at a time) whose
   truth at frame i is Σ_s w_s(i) δ_s over ICT's own shapes; retargeted onto the rig
   (ArkitPoses.compose, what ``facebones retarget`` writes) and skinned. Mean per-frame cosine
   (rigid motion removed) and the share of motion reproduced 1 − Σ‖D − D̂‖² / Σ‖D‖².
3. Speed: ``facebones retarget`` of a 60 s Live Link CSV at 60 fps onto the ICT rig (whole process,
   best of 3).

Not blind: the ARKit template IS ICT-FaceKit (facebones/data/arkit_template.npz), so on ICT the
transfer step is near exact and these figures measure the register-and-fit pipeline and the
rig's capacity, not generalisation to other faces. The eye-look shapes of ICT move only the lids
(its eyeballs stay still) while ours turn the eyeballs, and ICT has no tongueOut: both are left
out of the morph mean, as the issue asks.
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from facebones.arkit import ARKIT_NAMES, arkit_morphs, arkit_name, arkit_poses
from facebones.expressions import pose_displacement
from facebones.io import load_mesh
from facebones.kinematics import rest_offsets
from facebones.pipeline import rig

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_emotions import cos, remove_rigid  # noqa: E402

CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
EXCLUDED = tuple(n for n in ARKIT_NAMES if n.startswith("eyeLook")) + ("tongueOut",)


def ict_shapes(n: int) -> dict:
    z = np.load(CORPUS / "ict-facekit" / "blendshapes.npz")
    out: dict = {}
    for name, d in zip(z["names"], z["deltas"], strict=True):
        a = arkit_name(str(name)) or arkit_name(str(name)[:-2])
        out[a] = out.get(a, 0) + d[:n]
    return out


def decimate(V, parts, cell):
    """Vertex clustering on a grid of ``cell`` within each part (a new topology that keeps the parts):
    new vertices, parts, and the cluster of each old vertex."""
    part_of = np.zeros(len(V), np.int64)
    for i, (_, F) in enumerate(parts):
        part_of[np.unique(F)] = i
    key = np.column_stack([part_of, np.floor(V / cell).astype(np.int64)])
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.ravel()
    W = np.zeros((inv.max() + 1, 3))
    np.add.at(W, inv, V)
    W /= np.bincount(inv)[:, None]
    out = []
    for name, F in parts:
        G = inv[F]
        keep = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
        if keep.any():
            out.append((name, G[keep]))
    return W, out, inv


def morph_scores(r, refs: dict) -> dict:
    poses = arkit_poses(r)
    morphs = dict(arkit_morphs(r, poses))
    out = {}
    for n in ARKIT_NAMES:
        if n not in refs:
            continue
        a, b = remove_rigid(r.V, morphs[n]), remove_rigid(r.V, refs[n])
        out[n] = (cos(a, b), float(np.linalg.norm(a) / max(np.linalg.norm(b), 1e-30)))
    return out


def mean_kept(scores: dict) -> float:
    return float(np.mean([c for n, (c, _) in scores.items() if n not in EXCLUDED]))


def stream(T: int, fps: float, seed: int = 0) -> np.ndarray:
    """(T, 52) smooth random weights: each shape gets a few raised-cosine bumps of 0.3-1.2 s."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / fps
    W = np.zeros((T, len(ARKIT_NAMES)))
    for k in range(len(ARKIT_NAMES)):
        for _ in range(rng.integers(1, 4)):
            c, half, a = rng.uniform(0, t[-1]), rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.0)
            u = np.clip((t - c) / half, -1, 1)
            W[:, k] += a * 0.5 * (1 + np.cos(np.pi * u))
    return np.clip(W, 0, 1)


EYEBALLS = slice(21451, 24591)  # ICT's eyeballs (corpus README): they never move in ICT's shapes


def replay(r, refs: dict, W: np.ndarray, names=ARKIT_NAMES, rows=None):
    poses = arkit_poses(r)
    rest = rest_offsets(r.joint_positions, r.skeleton.parents)
    keep = np.array([n in names for n in ARKIT_NAMES], float)
    rot, tr = poses.compose(W * keep, rest)
    rows = np.arange(len(r.V)) if rows is None else rows
    R = np.stack([refs[n][rows] if n in refs else np.zeros((len(rows), 3)) for n in ARKIT_NAMES])
    V = r.V[rows]
    cs, num, den = [], 0.0, 0.0
    for i in range(len(W)):
        D = remove_rigid(V, np.einsum("k,knc->nc", W[i] * keep, R))
        if np.linalg.norm(D) < 1e-9:
            continue
        Dh = remove_rigid(V, pose_displacement(r, rot[i], tr[i], rows))
        cs.append(cos(Dh, D))
        num += ((D - Dh) ** 2).sum()
        den += (D**2).sum()
    return float(np.mean(cs)), 1.0 - num / den


def retarget_speed(r_path: Path, tmp: Path) -> float:
    from facebones.arkit import ARKIT_NAMES as N

    T = 3600
    W = stream(T, 60.0, seed=1)
    cols = [n[0].upper() + n[1:] for n in N]
    lines = ["Timecode,BlendShapeCount," + ",".join(cols)]
    for i in range(T):
        s, f = divmod(i, 60)
        lines.append(f"10:{s // 60:02d}:{s % 60:02d}:{f:02d}.000,61," + ",".join(f"{x:.4f}" for x in W[i]))
    cap = tmp / "take.csv"
    cap.write_text("\n".join(lines) + "\n")
    exe = Path(sys.executable).parent / "facebones"
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run(
            [str(exe), "retarget", str(r_path), str(cap), "-o", str(tmp / "o.glb"), "--quiet"], check=True
        )
        best = min(best, time.perf_counter() - t)
    return best


def main():
    m = load_mesh(CORPUS / "ict-facekit" / "generic_neutral_mesh.obj")
    refs = ict_shapes(len(m.V))
    r = rig(m.V, m.parts)
    base = morph_scores(r, refs)
    lines = [
        "# ARKit shapes and capture replay (ICT head, 20 facial bones) — not blind",
        "",
        "`.venv/bin/python bench/bench_arkit.py`. The ARKit template is ICT-FaceKit itself, so these "
        "figures are not blind: they measure registration, transfer and the bone fit on the head the "
        "template came from. Eye looks (ICT's move only the lids, ours turn the eyeballs) and tongueOut "
        "(absent from ICT; no tongue bone) are out of the mean.",
        "",
        "## Morphs against ICT's shape of the same name",
        "",
        "| shape | cosine | amplitude ratio |",
        "|---|---|---|",
    ]
    for n, (c, a) in base.items():
        mark = " (out of the mean)" if n in EXCLUDED else ""
        lines.append(f"| {n}{mark} | {c:.3f} | {a:.2f} |")
    lines += [
        "",
        f"mean cosine over {sum(n not in EXCLUDED for n in base)} shapes: **{mean_kept(base):.3f}** "
        "(target ≥ 0.7)",
        "",
    ]
    # robustness: rotation + metres, and a decimated head
    rows = []
    for i in range(3):
        rot = Rotation.random(random_state=100 + i)
        scale = 0.01
        V = rot.apply(m.V) * scale
        rr = rig(V, m.parts)
        rf = {n: rot.apply(d) * scale for n, d in refs.items()}
        rows.append((f"ICT turned by random rotation {i + 1}, in metres", mean_kept(morph_scores(rr, rf))))
    size = float(np.linalg.norm(np.ptp(m.V, 0)))
    for share in (0.006, 0.01):
        Vd, Pd, inv = decimate(m.V, m.parts, share * size)
        cnt = np.bincount(inv)[:, None]
        rd = rig(Vd, Pd)
        rf = {}
        for n, d in refs.items():
            acc = np.zeros((len(Vd), 3))
            np.add.at(acc, inv, d)
            rf[n] = acc / cnt
        rows.append(
            (
                f"ICT decimated by vertex clustering ({len(Vd)} vertices, parts kept)",
                mean_kept(morph_scores(rd, rf)),
            )
        )
    lines += [
        "## The same under rotation, units and topology",
        "",
        "| head | mean morph cosine |",
        "|---|---|",
    ]
    lines += [f"| {h} | {c:.3f} |" for h, c in rows]
    # replay
    fps, T = 60.0, 600
    W = stream(T, fps)
    c_all, s_all = replay(r, refs, W)
    kept = tuple(n for n in ARKIT_NAMES if n not in EXCLUDED)
    c_k, s_k = replay(r, refs, W, kept)
    c_e, s_e = replay(r, refs, W, rows=np.delete(np.arange(len(m.V)), np.arange(len(m.V))[EYEBALLS]))
    lines += [
        "",
        "## Replay of a synthetic capture (10 s at 60 fps, truth Σ w·δ over ICT's shapes)",
        "",
        "| stream | mean frame cosine | share of motion reproduced |",
        "|---|---|---|",
        f"| all 52 weights (eye looks: ours turn the eyeballs, ICT's do not) | {c_all:.3f} | {s_all:.3f} |",
        f"| all 52 weights, scored without the eyeball vertices | {c_e:.3f} | {s_e:.3f} |",
        f"| without eye looks and tongueOut | {c_k:.3f} | {s_k:.3f} |",
        "",
        "Targets: ≥ 0.75 mean frame cosine and ≥ 0.5 of the motion.",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        exe = Path(sys.executable).parent / "facebones"
        rp = tmp / "ict.glb"
        subprocess.run(
            [
                str(exe),
                "rig",
                str(CORPUS / "ict-facekit" / "generic_neutral_mesh.obj"),
                "-o",
                str(rp),
                "--arkit",
                "--quiet",
            ],
            check=True,
        )
        sec = retarget_speed(rp, tmp)
    load = os.getloadavg()[0]
    lines += [
        "",
        "## Speed",
        "",
        f"`facebones retarget` of a 60 s Live Link CSV at 60 fps (3,600 frames, 52 shapes) onto the ICT "
        f"rig (26,719 vertices), whole process, best of 3: **{sec:.2f} s** (target ≤ 2 s; load average "
        f"{load:.1f} on 2 cores).",
        "",
    ]
    text = "\n".join(lines)
    (HERE / "RESULTS_arkit.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
