"""Build facebones/data/arkit_template.npz: ICT-FaceKit's ARKit shapes as a registration template.

Run: .venv/bin/python scripts/build_arkit_template.py [CORPUS]   (CORPUS defaults to ../shared/corpus)

ICT-FaceKit (USC ICT, MIT licence: facebones/data/LICENSE-ICT-FaceKit.txt) ships a neutral head
and 53 ARKit-named expression shapes. The template keeps its skin (face and head/neck, vertices
0-11247 of the OBJ), expressed in the head frame facebones finds on it, with:

- ``P`` (t, 3) float32: template skin positions, head frame, in units of half the eye spacing,
  origin at the nose tip;
- ``D`` (52, t, 3) float16: the displacement of every ARKit shape (ARKIT_NAMES order) in the same
  units; ICT's ``_L``/``_R`` halves of browInnerUp and cheekPuff are summed; tongueOut is zero
  (ICT has no tongue shape);
- ``lower`` (t,) bool: the vertex follows the jaw on facebones' own rig of the template (share of
  jaw-subtree weight > 0.5), so lip vertices are matched to lips of the same side;
- ``named`` (12, 3): the face stage's named landmarks (LANDMARK_KEYS order), same units;
- ``detector`` (468, 3): the face detector's landmarks, same units (NaN where missing);
- ``hinge`` (3,): the jaw joint of facebones' rig of the template, same units;
- ``jaw`` (52, 6): the jaw's rigid motion in each shape, fitted (Kabsch) to the lower teeth — the
  part rigidly fixed to the mandible: rotation vector (radians, head frame) about ``hinge``, then
  the hinge's shift (template units). Only the jaw shapes move the lower teeth.

This file is the only place that reads ICT's shapes for the library; every figure of ICT's ARKit
poses is therefore not blind (bench/RESULTS.md says so).
"""

import sys
from pathlib import Path

import numpy as np

from facebones.arkit import ARKIT_NAMES, arkit_name
from facebones.face.landmarks import LANDMARK_KEYS
from facebones.io import load_mesh
from facebones.pipeline import rig
from facebones.weights import dense_from_top, lower_bones

REPO = Path(__file__).resolve().parents[1]
SKIN = slice(0, 11248)  # face 0-9408 and head/neck 9409-11247 (corpus README)


def main(corpus: Path) -> None:
    ict = corpus / "ict-facekit"
    m = load_mesh(ict / "generic_neutral_mesh.obj")
    r = rig(m.V, m.parts)
    bs = np.load(ict / "blendshapes.npz")
    fr, ex = r.frame, float(r.face.features.ex)
    nose = fr.to_frame(r.face.points["nose_tip"].point[None])[0]

    def norm(X):
        return (fr.to_frame(X) - nose) / ex

    D_all = np.zeros((len(ARKIT_NAMES), len(m.V), 3))
    for name, d in zip(bs["names"], bs["deltas"], strict=True):
        base = str(name)
        if base.endswith(("_L", "_R")) and arkit_name(base) is None:
            base = base[:-2]  # browInnerUp_L, cheekPuff_R: halves of one ARKit shape
        k = ARKIT_NAMES.index(arkit_name(base))
        D_all[k] += (d @ fr.R.T) / ex
    D = D_all[:, SKIN]
    low = lower_bones(r.skeleton)
    lower = dense_from_top(r.joints, r.weights, len(low))[SKIN][:, low].sum(1) > 0.5
    named = np.array([norm(r.face.points[k].point[None])[0] for k in LANDMARK_KEYS])
    det = norm(r.face.detection.points)
    lower_teeth = _lower_teeth(m.V, bs)
    hinge = norm(r.joint_positions[r.skeleton.index("jaw")][None])[0]
    X = norm(m.V[lower_teeth])
    jaw = np.zeros((len(ARKIT_NAMES), 6))
    for k in range(len(ARKIT_NAMES)):
        Y = X + D_all[k][lower_teeth]
        if np.abs(Y - X).max() < 1e-4:
            continue
        rot, t = _kabsch(X - hinge, Y - hinge)
        jaw[k] = np.concatenate([rot.as_rotvec(), t])
    out = REPO / "facebones" / "data" / "arkit_template.npz"
    np.savez_compressed(
        out,
        P=norm(m.V[SKIN]).astype(np.float32),
        D=D.astype(np.float16),
        lower=lower,
        named=named.astype(np.float32),
        detector=det.astype(np.float32),
        hinge=hinge,
        jaw=jaw,
    )
    print(out, out.stat().st_size, "bytes")  # noqa: T201 (a build script)


TEETH = slice(17039, 21451)  # corpus README


def _lower_teeth(V, bs) -> np.ndarray:
    """ICT's lower teeth: the teeth vertices that move in jawOpen."""
    k = list(bs["names"]).index("jawOpen")
    idx = np.arange(len(V))[TEETH]
    return idx[np.linalg.norm(bs["deltas"][k][TEETH], axis=1) > 0.05]


def _kabsch(X, Y):
    """Rotation and translation with Y ≈ R X + t (rows), as (scipy Rotation, t)."""
    from scipy.spatial.transform import Rotation

    mx, my = X.mean(0), Y.mean(0)
    rot, _ = Rotation.align_vectors(Y - my, X - mx)
    return rot, my - rot.apply(mx)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else REPO.parent / "shared" / "corpus")
