"""Rigid capacity and lip bleed of our rig on ICT across k-means seeds (the robustness check of a placement).

    .venv/bin/python bench/quality/seeds.py                 # 20 bones, seeds 0-4
    .venv/bin/python bench/quality/seeds.py --bones 20 40 --seeds 0

The rigs are built from the neutral mesh first; the blendshapes are loaded afterwards, for scoring.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from regions import ict_regions  # noqa: E402
from run import CORPUS, HEADS, load_truth  # noqa: E402

from facebones import quality as q  # noqa: E402
from facebones.io import load_mesh  # noqa: E402
from facebones.pipeline import rig  # noqa: E402
from facebones.weights import dense_from_top  # noqa: E402


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--bones", type=int, nargs="+", default=[20])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    a = ap.parse_args(argv)
    folder, fname = HEADS["ict"]
    m = load_mesh(CORPUS / folder / fname)
    V, F = m.V, m.F
    rigs = {}
    for k in a.bones:
        for s in a.seeds:
            t0 = time.perf_counter()
            rigs[k, s] = (rig(V.copy(), m.parts, n_bones=k, seed=s), time.perf_counter() - t0)
    deltas, _ = load_truth("ict", len(V))
    lm = json.loads((CORPUS / folder / "vertex_indices.json").read_text())["idx_to_landmark_verts"]
    reg = ict_regions(V, F, np.asarray(lm))
    for k in a.bones:
        caps = []
        for s in a.seeds:
            r, sec = rigs[k, s]
            b = len(r.joint_names)
            W = dense_from_top(r.joints, r.weights, b)
            c = q.capacity(V, W, r.joint_positions, deltas, "rigid").overall
            bleed = q.lip_bleed(W, reg["lip_upper"], reg["lip_lower"])
            caps.append(c)
            print(
                f"k={k} seed={s} rigid {c:.4f} bleed {bleed:.3f} n_mid {r.kmeans.n_mid_} ({sec:.1f} s)",
                flush=True,
            )
        caps = np.asarray(caps)
        print(
            f"k={k} mean {caps.mean():.4f} min {caps.min():.4f} "
            f"≥0.93: {int((caps >= 0.93).sum())}/{len(caps)}",
            flush=True,
        )


if __name__ == "__main__":
    main()
