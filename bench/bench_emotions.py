"""Emotion fidelity on the ICT head: cosine between our clip apex and the reference displacement.

Run: .venv/bin/python bench/bench_emotions.py  (writes bench/RESULTS_emotions.md;
FACEBONES_BENCH_BONES=40 for another bone count: 0.787 at 40 against 0.785 at 20)
The rig is built from the neutral mesh alone; the reference (emotions_reference.npz, built from
ICT's own blendshapes with the EMFACS recipes) is read only here, for scoring.
"""

import os
from pathlib import Path

import numpy as np

from facebones.expressions import EMOTIONS, load_recipes, pose_arrays
from facebones.gltf_read import pose_globals, skin_vertices
from facebones.io import load_mesh
from facebones.pipeline import rig

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))


def remove_rigid(V: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Displacement D (n,3) less the best rigid motion of V (Kabsch)."""
    X, Y = V - V.mean(0), (V + D) - (V + D).mean(0)
    U, _, Wt = np.linalg.svd(X.T @ Y)
    S = np.eye(3)
    S[2, 2] = np.sign(np.linalg.det(U @ Wt))
    R = U @ S @ Wt
    fitted = X @ R + (V + D).mean(0)
    return (V + D) - fitted


def cos(a, b):
    a, b = a.ravel(), b.ravel()
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-30))


def main():
    m = load_mesh(CORPUS / "ict-facekit" / "generic_neutral_mesh.obj")
    r = rig(m.V, m.parts, n_bones=int(os.environ.get("FACEBONES_BENCH_BONES", "20")))
    ref = np.load(CORPUS / "ict-facekit" / "emotions_reference.npz")
    names = [str(n) for n in ref["names"]]
    b = len(r.joint_names)
    ibm = np.tile(np.eye(4), (b, 1, 1))
    ibm[:, :3, 3] = -r.joint_positions
    recipes = load_recipes()["emotions"]
    ours = {}
    for e in EMOTIONS:
        rot, tr = pose_arrays(r, recipes[e]["aus"])
        G = pose_globals(r.joint_parents, r.joint_positions, rot, tr)
        ours[e] = remove_rigid(r.V, skin_vertices(r.V, r.joints, r.weights, G, ibm) - r.V)
    refs = {n: remove_rigid(r.V, ref["deltas"][i]) for i, n in enumerate(names)}
    M = np.array([[cos(ours[e], refs[f]) for f in EMOTIONS] for e in EMOTIONS])
    diag = np.diag(M)
    own = sum(int(np.argmax(M[i]) == i) for i in range(len(EMOTIONS)))
    lines = ["| clip \\ reference | " + " | ".join(EMOTIONS) + " |", "|---" * (len(EMOTIONS) + 1) + "|"]
    for i, e in enumerate(EMOTIONS):
        lines.append(
            f"| {e} | "
            + " | ".join(f"**{v:.2f}**" if j == i else f"{v:.2f}" for j, v in enumerate(M[i]))
            + " |"
        )
    text = (
        "# Emotion fidelity (ICT head)\n\n`.venv/bin/python bench/bench_emotions.py`: cosine between "
        "the apex "
        "displacement of our clip and the reference displacement, whole-head rigid motion removed from both "
        f"(Kabsch). Rig: default density ({int(r.skeleton.facial.sum())} facial bones).\n\n"
        + "\n".join(lines)
        + f"\n\nmean own cosine {diag.mean():.3f}; clips most similar to their own reference: {own} of 6. "
        "Target: mean ≥ 0.8 and 6 of 6.\n\n"
        "Honesty note: the rig never reads the shapes, but the AU definitions (anchor places, directions, "
        "amplitudes in `facebones/expressions.py` and `facebones/landmarks.py`) were revised by FACS "
        "reasoning after per-AU diagnostics against ICT's single ARKit shapes (AU4, AU6, AU9, AU15, "
        "AU16, AU23, AU24). So this ICT figure is not blind to those choices; the other corpus heads "
        "have no emotion references to check against.\n"
    )
    (HERE / "RESULTS_emotions.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
