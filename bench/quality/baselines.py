"""Baseline skinning methods for the quality benchmark (bench/quality/run.py).

* ``gaussian_weights``: the paper-literal weights, a Euclidean Gaussian falloff from each joint.
* ``dem_bones``: Dem Bones (PyPI py-dem-bones) given every ground-truth shape (it learns its own bones).
* ``blender_heat``: Blender's automatic weights (bone heat) on our bones, through .venv-blender.
"""

from __future__ import annotations

import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from facebones.weights import dense_from_top, top_influences

ROOT = Path(__file__).resolve().parents[2]
BLENDER_PY = ROOT / ".venv-blender" / "bin" / "python"
HEAT_SCRIPT = Path(__file__).resolve().parent / "blender_heat.py"
HEAT_FAILURE = "Bone Heat Weighting: failed to find solution"


def median_spacing(C: np.ndarray) -> float:
    """Median distance from each joint to its nearest other joint."""
    D = np.linalg.norm(C[:, None] - C[None], axis=2)
    np.fill_diagonal(D, np.inf)
    return float(np.median(D.min(1)))


def gaussian_weights(V: np.ndarray, C: np.ndarray, sigma: float | None = None, k: int = 4) -> np.ndarray:
    """Dense (n, b) w_ij ∝ exp(−‖v_i − c_j‖² / 2σ²), σ = median nearest-joint spacing; top k, renormalised."""
    sigma = median_spacing(C) if sigma is None else sigma
    d2 = ((V[:, None, :] - C[None]) ** 2).sum(2) / (2.0 * sigma**2)
    E = np.exp(-(d2 - d2.min(1, keepdims=True)))  # row-shifted: far vertices keep their nearest joints
    E /= E.sum(1, keepdims=True)
    j, w = top_influences(E, k)
    return dense_from_top(j, w, len(C))


def clean_faces(F: np.ndarray) -> np.ndarray:
    F = np.asarray(F, np.int64)
    return F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]


def dem_bones(V: np.ndarray, F: np.ndarray, deltas: np.ndarray, n_bones: int, iterations: int = 30) -> dict:
    """Dem Bones on rest + every shape as a frame.

    Returns
    -------
    dict: ``W`` (n, B) dense weights, ``transforms`` (s, B, 4, 4) (frame 0, the rest, dropped),
    ``fitted`` (s, n, 3) its own reconstruction of the deltas, ``seconds``, ``bones`` (B, may be
    fewer than asked), ``centres`` (B, 3) weight-mass centroids (for refitting with our fit).
    """
    from py_dem_bones import solve_skinning

    poses = np.concatenate([V[None], V[None] + deltas])
    t0 = time.perf_counter()
    res = solve_skinning(
        V, poses, int(n_bones), faces=clean_faces(F), max_influences=4, iterations=iterations
    )
    seconds = time.perf_counter() - t0
    W = np.asarray(res.weights, float).T
    T = np.asarray(res.transforms, float)
    from facebones.quality import lbs_displacement

    fitted = lbs_displacement(V, W, T[1:])
    mass = W.sum(0)
    centres = (W.T @ V) / np.maximum(mass, 1e-12)[:, None]
    return {
        "W": W,
        "transforms": T[1:],
        "fitted": fitted,
        "seconds": seconds,
        "bones": W.shape[1],
        "centres": centres,
        "rest_error": float(np.abs(lbs_displacement(V, W, T[0])).max()),
    }


def blender_available() -> str | None:
    """None when .venv-blender's bpy imports, else the reason."""
    if not BLENDER_PY.exists():
        return f"{BLENDER_PY.relative_to(ROOT)} missing (run scripts/setup_bench.sh)"
    p = subprocess.run([str(BLENDER_PY), "-c", "import bpy"], capture_output=True, text=True)
    if p.returncode != 0:
        return "bpy does not import: " + (p.stderr.strip().splitlines() or ["?"])[-1]
    return None


def blender_heat(
    V: np.ndarray, F: np.ndarray, C: np.ndarray, parents: np.ndarray, tail_dir: np.ndarray, tail_len: float
) -> dict:
    """Blender's ARMATURE_AUTO on bones from each joint to joint + tail_len · tail_dir.

    Returns
    -------
    dict: ``W_raw`` (n, b) Blender's vertex-group weights, ``W`` (n, b) the same renormalised and cut
    to the 4 largest (what an engine plays; Blender's armature modifier also normalises), rows of
    unweighted vertices left 0 (they do not move), ``unweighted`` count, ``failed`` (Blender's bone
    heat warning printed), ``seconds`` (the operator), ``wall`` (the subprocess, with bpy's import),
    ``max_influences`` (before the cut).
    """
    with tempfile.TemporaryDirectory(prefix="fb_heat_") as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        tails = C + tail_len * np.asarray(tail_dir, float)[None]
        np.savez(src, V=V, F=clean_faces(F), heads=C, tails=tails, parents=np.asarray(parents, np.int64))
        t0 = time.perf_counter()
        p = subprocess.run(
            [str(BLENDER_PY), str(HEAT_SCRIPT), str(src), str(dst)],
            capture_output=True,
            text=True,
            timeout=900,
        )
        wall = time.perf_counter() - t0
        log = p.stdout + p.stderr
        if p.returncode != 0 or not dst.exists():
            raise RuntimeError(f"blender_heat.py failed ({p.returncode}): {log.strip()[-500:]}")
        out = np.load(dst)
        W_raw = out["W"]
        seconds = float(out["seconds"])
    tot = W_raw.sum(1)
    weighted = tot > 0
    W = np.zeros_like(W_raw)
    if weighted.any():
        j, w = top_influences(W_raw[weighted] / tot[weighted, None], 4)
        W[weighted] = dense_from_top(j, w, W_raw.shape[1])
    return {
        "W_raw": W_raw,
        "W": W,
        "unweighted": int((~weighted).sum()),
        "failed": HEAT_FAILURE in log,
        "seconds": seconds,
        "wall": wall,
        "max_influences": int((W_raw > 0).sum(1).max()),
    }
