"""The lips of a rig: their mid-line rows and the gap between them.

One lip line for every stage that asks where the lips are and whether they meet or cross: the
visemes' closure (:mod:`facebones.visemes`), the limits' lip guard (:func:`facebones.limits.lips_cross`)
and the stress bench. Plain functions of a rig's arrays; no file I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The mid-line of the lips: vertices within this share of the half mouth width of the mid-plane ...
MIDLINE_SHARE = 0.15
#: ... and less than this share of the mouth width behind the lips' front there: the red lips (about
#: 10 mm deep on an adult mouth 50 mm wide), not the teeth or the mouth's lining behind them.
LIP_DEPTH_SHARE = 0.2


@dataclass(frozen=True)
class LipLine:
    """The mid-line of the lips (:func:`lip_midline`).

    Attributes
    ----------
    upper, lower : (u,) int, (l,) int
        Vertex rows of the upper and the lower lip at the mid-line; empty when the head has no lips.
    width : float
        The mouth width, ``‖mouth_L − mouth_R‖`` (input units).
    bridged : bool
        A triangle joins an upper and a lower mid-line vertex: the lips are one surface there (a
        closed-mouth mesh), so they meet at rest whatever the distance between those vertices.
    rest : float
        The gap at rest (share of the width; see :func:`lip_gap`).
    split : str
        How the two lips were told apart: ``"seal"`` (the rig's lip seal) or ``"corners"`` (the
        mouth corners' height, where the seal puts every mid-line vertex on one side: the rig's
        lip line misses the lips, and its jaw does not part them).
    """

    upper: np.ndarray
    lower: np.ndarray
    width: float
    bridged: bool = False
    rest: float = float("nan")
    split: str = "seal"


def lip_midline(rig, at: float = 0.0) -> LipLine:
    """The mid-line vertices of the upper and the lower lip, and the mouth width.

    Face-mask vertices (``rig.facial_group >= 0``) within ``MIDLINE_SHARE`` of the half mouth
    width of the mid-plane (with ``at`` > 0: of the planes ``|x| = at`` · the half mouth width, both
    sides: the lips off the mid-line, where a rounded vowel's lips meet), between the vermilion
    edges (the ``lip_lower`` and ``lip_upper`` landmarks, with 5 % of the width to spare), and
    less than ``LIP_DEPTH_SHARE`` of the mouth width behind the lips' front. The rig's own lip line
    splits them: a vertex mostly skinned to the jaw and its children (the lip seal,
    :func:`facebones.weights.seal_lips`) is on the lower lip, any other on the upper lip; where
    that puts them all on one side, the mouth corners' height does (``LipLine.split``).
    """
    from .weights import dense_from_top, lower_bones

    empty = np.zeros(0, np.int64)
    pts = rig.face.points if getattr(rig, "face", None) is not None else {}
    need = ("mouth_L", "mouth_R", "lip_upper", "lip_lower")
    if any(pts.get(k) is None or pts[k].point is None for k in need) or "jaw" not in rig.skeleton.names:
        return LipLine(empty, empty, 0.0)
    fr = rig.frame
    P = {k: fr.to_frame(pts[k].point[None])[0] for k in need}
    width = float(np.linalg.norm(P["mouth_L"] - P["mouth_R"]))
    U = fr.to_frame(rig.V)
    y_lo, y_hi = float(P["lip_lower"][1]), float(P["lip_upper"][1])
    band = (
        (np.asarray(rig.facial_group) >= 0)
        & (np.abs(np.abs(U[:, 0]) - at * 0.5 * width) < MIDLINE_SHARE * 0.5 * width)
        & (U[:, 1] > y_lo - 0.05 * width)
        & (U[:, 1] < y_hi + 0.05 * width)
    )
    if not band.any():
        return LipLine(empty, empty, width)
    front = float(U[band, 2].max())
    band &= U[:, 2] > front - LIP_DEPTH_SHARE * width
    rows = np.flatnonzero(band)
    W = dense_from_top(rig.joints[rows], rig.weights[rows], len(rig.skeleton.names))
    low = W[:, lower_bones(rig.skeleton)].sum(1) >= 0.5
    split = "seal"
    if low.all() or not low.any():  # the rig's lip line misses these lips: split at the corners' height
        low = U[rows, 1] < 0.5 * (P["mouth_L"][1] + P["mouth_R"][1])
        split = "corners"
    upper, lower = rows[~low], rows[low]
    F = np.concatenate([np.asarray(F, np.int64).reshape(-1, 3) for _, F in rig.parts])
    up_v, lo_v = np.zeros(len(rig.V), bool), np.zeros(len(rig.V), bool)
    up_v[upper], lo_v[lower] = True, True
    bridged = bool((up_v[F].any(1) & lo_v[F].any(1)).any())
    line = LipLine(upper, lower, width, bridged)
    return LipLine(upper, lower, width, bridged, _gap(rig, line, None), split)


def _gap(rig, line: LipLine, D) -> float:
    if not len(line.upper) or not len(line.lower) or line.width <= 0:
        return float("nan")
    idx = np.concatenate([line.upper, line.lower])
    V = np.asarray(rig.V, float)[idx]
    if D is not None:
        D = np.asarray(D, float)
        V = V + (D[idx] if len(D) == len(rig.V) else D)
    y = rig.frame.to_frame(V)[:, 1]
    return float((y[: len(line.upper)].min() - y[len(line.upper) :].max()) / line.width)


def lip_gap(rig, D: np.ndarray | None = None, line: LipLine | None = None) -> float:
    """The vertical gap between the lips at the mid-line, as a share of the mouth width.

    The lowest upper-lip vertex less the highest lower-lip vertex (:func:`lip_midline`), head-frame
    heights, at rest or displaced by ``D`` (n, 3) (input coordinates; or (r, 3) at the upper then
    the lower mid-line rows); on bridged lips (one surface: they meet at rest) less the same at
    rest. 0 or less where the lips meet (below 0: pressed into each other); NaN without lips.

    Examples
    --------
    >>> import facebones
    >>> from facebones.api import DEMO_MESH
    >>> r = facebones.rig(DEMO_MESH, clips=False)
    >>> bool(abs(lip_gap(r)) < 0.05)  # the demo head's mouth is closed at rest
    True
    """
    line = lip_midline(rig) if line is None else line
    g = _gap(rig, line, D)
    return g - line.rest if line.bridged else g
