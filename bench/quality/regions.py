"""Lip and eyelid regions of the ICT head, for the weight-quality metrics (benchmark only).

Defined from the mesh and its 68 iBUG landmarks (``vertex_indices.json``: ``idx_to_landmark_verts``),
not from the blendshapes:

* lips: face-part vertices (0–9408) whose front projection (x, y) lies inside the outer lip contour
  (landmarks 48–59) and that are in front of the teeth (z above the contour's lowest z minus
  ``LIP_DEPTH`` × mouth width, which keeps the inner lip surfaces that curl into the mouth).
  Vertices whose position along the corner-to-corner axis (48 → 54) is within ``LIP_CORNER`` of either
  corner are left out; what remains falls apart along the mouth slit (a hole of the mesh) into
  surface-connected pieces: the upper lip is the piece holding landmark 62 (upper inner lip,
  centre) and the lower lip the one holding 66.
* eyelids, per eye: face-part vertices whose front projection lies inside the eye contour
  (36–41 or 42–47) scaled by ``LID_SCALE`` about its centroid, z above the contour's lowest z less
  ``LID_DEPTH`` × eye width, less the corner zones (``LID_CORNER`` along 36 → 39 / 42 → 45; the
  inner corner's caruncle joins the lids around the eye opening); the upper lid is the piece holding 37 and 38
  (43, 44), the lower lid the piece holding 40 and 41 (46, 47).
"""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path as PolyPath

from facebones.topology import components

FACE_END = 9409  # ICT face part: vertices 0–9408
LIP_CORNER = 0.1  # corner zones, share of the corner-to-corner axis at each end
LID_CORNER = 0.2
LIP_DEPTH = 0.25
LID_SCALE = 1.7
LID_DEPTH = 0.35


def _pieces(V, F, idx, seeds_a, seeds_b):
    """Surface-connected pieces of the vertex set idx holding seeds_a / seeds_b."""
    n = len(V)
    inside = np.zeros(n, bool)
    inside[idx] = True
    sub = F[inside[F].all(1)]
    comp = components(n, sub)
    ca = {int(comp[s]) for s in seeds_a if inside[s]}
    cb = {int(comp[s]) for s in seeds_b if inside[s]}
    if not ca or not cb or ca & cb:
        raise RuntimeError(f"region split failed: pieces {ca} / {cb}")
    a = idx[np.isin(comp[idx], list(ca))]
    b = idx[np.isin(comp[idx], list(cb))]
    return a, b


def _zone(V, contour, corners, scale, depth, corner):
    P = V[contour]
    c = P[:, :2].mean(0)
    poly = PolyPath(c + scale * (P[:, :2] - c))
    width = float(np.ptp(P[:, 0]))
    face = np.arange(FACE_END)
    z_min = float(P[:, 2].min()) - depth * width
    ok = poly.contains_points(V[face, :2]) & (V[face, 2] > z_min)
    a, b = V[corners[0]], V[corners[1]]
    t = (V[face] - a) @ (b - a) / float((b - a) @ (b - a))
    ok &= (t > corner) & (t < 1.0 - corner)
    return face[ok]


def ict_regions(V: np.ndarray, F: np.ndarray, landmarks: np.ndarray) -> dict:
    """Vertex indices of the regions "lip_upper", "lip_lower", "lid_upper_R/L", "lid_lower_R/L"."""
    L = np.asarray(landmarks, np.int64)
    Ff = F[(F < FACE_END).all(1)]
    out = {}
    lips = _zone(V, L[48:60], L[[48, 54]], 1.0, LIP_DEPTH, LIP_CORNER)
    out["lip_upper"], out["lip_lower"] = _pieces(V, Ff, lips, L[[62]], L[[66]])
    for side, (a, b) in {"R": (36, 42), "L": (42, 48)}.items():
        # iBUG "right eye" 36–41 is the subject's right: here at x < 0
        zone = _zone(V, L[a:b], L[[a, a + 3]], LID_SCALE, LID_DEPTH, LID_CORNER)
        out[f"lid_upper_{side}"], out[f"lid_lower_{side}"] = _pieces(
            V, Ff, zone, L[[a + 1, a + 2]], L[[a + 4, a + 5]]
        )
    return out
