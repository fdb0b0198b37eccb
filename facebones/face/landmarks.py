"""Where the face's mobile features are: anchor points from eye centres, nose tip and mouth line.

All in the head frame (x left, y up, z forward), as (|x|, y) pairs: a pair with x > 0 stands
for both sides. The proportions are anthropometric averages (brows about an eighth of the face
height above the eyes, mouth width about 0.8 of the distance between the pupils, lips a few
per cent of the face height either side of the slit); eye centres come from the eyeballs when
the head has them, else from the nose tip and the top of the face.
"""

from __future__ import annotations

import numpy as np

EYE_SPACING_SHARE = 0.19  # without eyeballs: half the eye spacing as a share of the face width
EYE_FROM_NOSE = 0.3  # without eyeballs: eyes this share of the way from the nose tip to the face top
ANCHOR_SIGMA = 0.55  # falloff of an anchor, share of half the eye spacing
# every anchor of anchor_points: each is where facial muscles move the skin (brows: frontalis and
# corrugator; lids: orbicularis oculi; cheek: zygomatic and orbicularis, AU6; nose wing: levator labii,
# AU9; corners: zygomaticus, risorius, depressor anguli; lips: orbicularis oris; lower lip sides:
# depressor labii, AU16; chin: mentalis, AU17). Until issue 9 the cheek, nose, lower lip sides and chin
# were left out, so the lower face had only its mid-line lip anchor and drew few bones
MOBILE = (
    "brow_inner",
    "brow_outer",
    "lid_upper",
    "lid_lower",
    "cheek",
    "nose",
    "corner",
    "lip_upper",
    "lip_lower",
    "lip_lower_side",
    "chin",
)


def anchor_points(ex: float, ey: float, ym: float, nose_y: float, h: float) -> dict:
    """Anchors of the face regions.

    Parameters
    ----------
    ex : float
        Half the distance between the eye centres.
    ey, ym, nose_y : float
        Heights of the eyes, the mouth slit and the nose tip.
    h : float
        Face height.

    Returns
    -------
    dict
        name → (|x|, y).
    """
    return {
        "brow_inner": (0.45 * ex, ey + 0.12 * h),
        "brow_outer": (1.25 * ex, ey + 0.10 * h),
        "lid_upper": (ex, ey + 0.025 * h),
        "lid_lower": (ex, ey - 0.03 * h),
        "cheek": (1.45 * ex, nose_y),  # the malar eminence: lateral to the pupil, level with the nose
        "nose": (0.6 * ex, nose_y - 0.05 * h),  # the nose wing (ala), where AU9 lifts the skin
        "corner": (0.8 * ex, ym),  # mouth width ≈ 0.8 × the distance between the pupils
        "lip_upper": (0.0, ym + 0.035 * h),
        "lip_lower": (0.0, ym - 0.045 * h),
        "lip_lower_side": (0.4 * ex, ym - 0.045 * h),
        "chin": (0.0, ym - 0.16 * h),
    }


def mobility(X: np.ndarray, anchors: dict, sigma: float, names=MOBILE) -> np.ndarray:
    """How close each point (n, 3) is to a mobile feature: max over the anchors ``names`` (default every
    anchor of :func:`anchor_points`) of a Gaussian of width ``sigma`` in the front view, in [0, 1]."""
    out = np.zeros(len(X))
    for name in names:
        ax, ay = anchors[name]
        for sx in (ax, -ax) if ax else (0.0,):
            r2 = (X[:, 0] - sx) ** 2 + (X[:, 1] - ay) ** 2
            out = np.maximum(out, np.exp(-r2 / (2 * sigma**2)))
    return out


# ----------------------------------------------------------------------------- features of the face
# Moved from the pipeline: every geometric answer to "where is this feature" lives here.

OUTER_RES = 64  # front depth-map resolution for telling outer skin from mouth and eye sockets
OUTER_TOL = 0.04  # share of the face depth behind the front surface still counted as outer
PROFILE_BINS = 60  # height bins of the mid-plane profile
MOUTH_RANGE = (0.2, 0.6)  # the mouth slit lies this share of the way from the nose tip to the chin
MOUTH_BINS = 30
CHIN_DROP = 0.3  # the neck starts where the profile is this share of the head depth behind the nose
MOUTH_FROM_NOSE = 0.4  # without a slit, the mouth line sits this share from nose tip to chin
MID_STRIP = 0.06  # |x| below this share of the face width: the mid-line strip (nose tip, lips)
BROW_ABOVE_EYE = 0.12  # brow middle this share of the face height above the eye centre (anchor_points)
MOUTH_HALF_WIDTH = 0.8  # mouth corner at this share of half the eye spacing (anchor_points "corner")
DETECTOR_TRUST = 0.1  # a detector landmark this far (share of the face height) from the surface is dropped

#: The named points of the report (``L`` = the character's own left), in this order.
LANDMARK_KEYS = (
    "eye_outer_L", "eye_inner_L", "eye_outer_R", "eye_inner_R", "brow_L", "brow_R",
    "nose_tip", "mouth_L", "mouth_R", "lip_upper", "lip_lower", "chin",
)  # fmt: skip


def bust_cut(P: np.ndarray) -> float | None:
    """Height of the neck's narrowest level between the shoulders and the head (head frame)."""
    y = P[:, 1]
    edges = np.linspace(y.min(), y.max(), 25)
    w = np.array(
        [
            np.ptp(P[(y >= a) & (y < b), 0]) if ((y >= a) & (y < b)).sum() > 3 else 0.0
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
    )
    lo = int(np.argmax(w[:10]))
    hi = 12 + int(np.argmax(w[12:]))
    if hi <= lo + 1:
        return None
    k = lo + 1 + int(np.argmin(w[lo + 1 : hi]))
    return float(edges[k])


def outer_skin(X: np.ndarray, res: int = OUTER_RES) -> np.ndarray:
    """Vertices on the visible front surface (not inside the mouth or eye sockets), (n,) bool.

    An orthographic depth map seen from the front (+z), of the face folded onto one half (x → |x|,
    so a mirrored face gives the mirrored answer), holds the largest z per cell; a vertex is outer
    when it is within ``OUTER_TOL`` of its cell's front (or of a neighbour cell's).
    """
    x, y, z = X.T
    x = np.abs(x)  # folded onto one half: the same answer for a mirrored face
    ext = max(np.ptp(x), np.ptp(y), 1e-30)
    i = np.clip(((x - x.min()) / ext * res).astype(int), 0, res - 1)
    j = np.clip(((y - y.min()) / ext * res).astype(int), 0, res - 1)
    D = np.full((res + 2, res + 2), -np.inf)
    np.maximum.at(D, (i + 1, j + 1), z)
    Dm = D.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            nb = D[1 + di : res + 1 + di, 1 + dj : res + 1 + dj]
            Dm[1:-1, 1:-1] = np.minimum(Dm[1:-1, 1:-1], np.where(np.isfinite(nb), nb, np.inf))
    front = np.where(np.isfinite(Dm), Dm, D)[i + 1, j + 1]
    return z >= front - OUTER_TOL * np.ptp(z)


#: The lips meet within this share of nose-to-chin of where the teeth meet (the stomion lies a few
#: mm from the incisal edges: about 70 mm nose to chin, 1-3 mm of incisor showing at rest); a
#: profile dip farther away is taken for the groove under the lower lip.
SLIT_TEETH_TOL = 0.1


def local_faces(F: np.ndarray, idx: np.ndarray, n: int) -> np.ndarray:
    """The triangles of ``F`` (over ``n`` vertices) with all three corners in ``idx``, numbered as
    positions in ``idx``, (k, 3) int.

    Examples
    --------
    >>> import numpy as np
    >>> local_faces(np.array([[0, 1, 2], [1, 2, 3]]), np.array([1, 2, 3]), 4).tolist()
    [[0, 1, 2]]
    """
    loc = np.full(n, -1, np.int64)
    loc[idx] = np.arange(len(idx))
    G = loc[F]
    return G[(G >= 0).all(1)]


def profile_points(X: np.ndarray, F: np.ndarray | None, edges: np.ndarray) -> np.ndarray:
    """Points of the surface ``(X, F)`` that hold its front profile per height bin, (n, 3).

    A planar triangle's largest z over a height band lies on its boundary, at a vertex or where an
    edge crosses the band's bounds; so the vertices plus every edge's crossings of the bin bounds
    ``edges`` (a crossing falls in the bin above its bound) give about each bin's largest z of the
    piecewise-linear surface, not only of its vertices (a sparse bin holding one crease vertex is not
    a dip). ``F`` None: the vertices.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 1]])
    >>> profile_points(X, np.array([[0, 1, 2]]), np.array([0.0, 0.5, 1.0]))[3:].tolist()
    [[0.0, 0.5, 0.5], [0.5, 0.5, 0.5]]
    """
    if F is None or len(F) == 0:
        return X
    E = np.unique(np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1), axis=0)
    a, b = X[E[:, 0]], X[E[:, 1]]
    lo, hi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    k0 = np.searchsorted(edges, lo, side="right")
    n = np.maximum(np.searchsorted(edges, hi, side="left") - k0, 0)  # bounds strictly inside the edge
    e = np.repeat(np.arange(len(E)), n)
    k = k0[e] + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    t = (edges[k] - a[e, 1]) / (b[e, 1] - a[e, 1])
    return np.r_[X, a[e] + t[:, None] * (b[e] - a[e])]


def mouth_slit(
    X: np.ndarray,
    nose: np.ndarray,
    y_chin: float,
    width: float,
    near: float | None = None,
    F: np.ndarray | None = None,
) -> float | None:
    """Height of the mouth slit: the deepest dip of the mid-plane profile between the lips.

    Between 20% and 60% of the way from the nose tip down to the chin, the front profile
    z_f(y) has the upper and the lower lip as bumps and the slit between them as its deepest
    dip (depth measured against the lower of the highest points above and below it). With
    ``near`` (the height where the teeth meet, from the mouth parts), the dip nearest to it of
    those at least half as deep as the deepest: on a coarse mesh the groove under the lower lip
    (the mentolabial sulcus) can dip deeper than the slit; and None when that dip lies farther
    than ``SLIT_TEETH_TOL`` of nose-to-chin from ``near``. None when the profile is too sparse
    or has no dip (then the caller keeps its estimate). With ``F`` (triangles of ``X``) the profile
    is the surface's (:func:`profile_points`), else the vertices'.
    """
    D = float(nose[1] - y_chin)
    if D <= 0:
        return None
    lo, hi = nose[1] - MOUTH_RANGE[1] * D, nose[1] - MOUTH_RANGE[0] * D
    edges = np.linspace(lo, hi, MOUTH_BINS + 1)
    X = profile_points(X, F, edges)
    strip = (np.abs(X[:, 0]) < 0.05 * width) & (X[:, 1] > lo) & (X[:, 1] < hi)
    if strip.sum() < 8:
        return None
    b = np.clip(np.searchsorted(edges, X[strip, 1], side="right") - 1, 0, MOUTH_BINS - 1)
    zf = np.full(MOUTH_BINS, -np.inf)
    np.maximum.at(zf, b, X[strip, 2])
    ok = np.isfinite(zf)
    if ok.sum() < 5:
        return None
    zf = np.interp(np.arange(MOUTH_BINS), np.flatnonzero(ok), zf[ok])
    depth = np.array([min(zf[:i].max(), zf[i + 1 :].max()) - zf[i] for i in range(1, MOUTH_BINS - 1)])
    best = float(depth.max()) if depth.size else 0.0
    if best < 0.01 * D:
        return None
    centres = 0.5 * (edges[1:-2] + edges[2:-1])  # bins 1 .. MOUTH_BINS - 2
    deepest = float(centres[int(np.argmax(depth))])
    if near is None:
        return deepest
    # distinct dips: bins deeper than both neighbours (a dip's own flanks are not other dips)
    pad = np.r_[-np.inf, depth, -np.inf]
    peak = (depth > pad[:-2]) & (depth >= pad[2:])
    cand = np.flatnonzero(peak & (depth >= 0.5 * best))
    # one flat-bottomed dip: the deepest bin
    y = float(centres[cand[np.argmin(np.abs(centres[cand] - near))]]) if cand.size else deepest
    return y if abs(y - near) <= SLIT_TEETH_TOL * D else None  # farther: not the slit


#: ``info["mouth_from"]`` of a mouth line at the lip profile's dip the detector's inner lips confirm.
SLIT_AT_LIPS = "lip profile at the detector's lips"

#: MediaPipe face-mesh indices on the mid-line: 13 and 14, the inner edges of the upper and the lower
#: lip (where the lips meet).
INNER_LIPS = (13, 14)


def slit_from_lips(
    P468: np.ndarray,
    X: np.ndarray,
    nose: np.ndarray,
    y_chin: float,
    width: float,
    F: np.ndarray | None = None,
):
    """Mouth slit height from the lip profile, the dip the detector's inner lips point at; None without
    them.

    The slit (stomion) is where the mid-plane profile dips between the lips: the geometry says how
    high. The detector's inner lip edges (``INNER_LIPS``) say which dip: the one nearest their mean
    (:func:`mouth_slit` with ``near``, within ``SLIT_TEETH_TOL`` of nose-to-chin), not a deeper groove
    under the lower lip. Without such a dip, their mean. The landmarks' own heights are not used
    further: they move with the rendered view (on the MediaPipe mask, 13 and 14 each moved by 0.36%
    of nose-to-chin between the mask and a turned copy, whose frame came out 0.13° off), and on ICT
    they sit 1-2 mm above its slit; the profile's dip is a property of the mesh.

    Parameters
    ----------
    P468 : (468, 3) float or None
        The detector's landmarks in the head frame (NaN rows where a ray missed the surface).
    X, nose, y_chin, width, F
        As for :func:`mouth_slit` (``F``: the profile of the surface, not of its vertices).

    Returns
    -------
    (y, source) or None
        The slit height and ``"lip profile at the detector's lips"`` or ``"detector (inner lips)"``.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.full((468, 3), np.nan)
    >>> P[[13, 14]] = [[0, 0.1, 1], [0, -0.1, 1]]
    >>> slit_from_lips(P, np.zeros((0, 3)), np.array([0.0, 1.0, 1.0]), -1.0, 1.0)
    (0.0, 'detector (inner lips)')
    """
    if P468 is None or not np.isfinite(P468[list(INNER_LIPS)]).all():
        return None
    y_a, y_b = (float(P468[i, 1]) for i in INNER_LIPS)
    y_det = 0.5 * (y_a + y_b)
    y = mouth_slit(X, nose, y_chin, width, near=y_det, F=F) if len(X) else None
    if y is None:
        return float(y_det), "detector (inner lips)"
    return float(y), SLIT_AT_LIPS


SLIT_SAMPLES = 12  # strips of the slit estimate from the mid-line out to a mouth corner
SLIT_WINDOW = 0.1  # the slit is searched this share of nose-to-chin around its inner neighbour
SLIT_BIN = 0.02  # profile bin height, share of nose to chin


def mouth_slit_curve(X: np.ndarray, feats, F: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Height of the mouth slit across the mouth: samples ``(|x|, y)`` from the mid-line to the corner.

    For strips of the outer skin ``X`` (head frame) at growing ``|x|`` (both sides pooled, so the
    curve is mirror-symmetric by construction), the front profile z_f(y) (largest z per height bin,
    empty bins interpolated) is searched for dips within a window around the height found one strip
    further in (the mid-line starts at ``feats.y_mouth``), the same idea as
    :func:`mouth_slit`; of the dips at least half as deep as the deepest,
    the nearest to that height wins. A strip with no dip keeps its neighbour's height. Where the
    detector measured the mouth corners (the commissures, ``feats.anchors["corner"]``), the slit ends
    there: the walk keeps to a band about the chord from the mid-line's slit to the corner, as wide
    as the search window at the mid-line and narrowing to two bins at the corner, so it cannot drift
    down the groove under the lower lip (on Rocketbox's head it ended 16 mm below the commissure it
    had to reach, and the lower lip's outer half took the upper lip's bones). Good to a bin (2% of
    nose to chin): :func:`facebones.weights.lip_sides` only needs it to tell the lips' bulk apart.
    With ``F`` (triangles of ``X``) the profiles are the surface's (:func:`profile_points`), else the
    vertices'.
    """
    corner = mouth_corner(feats)
    D = max(float(feats.nose[1] - feats.y_chin), 1e-9)
    ax, y, z = np.abs(X[:, 0]), X[:, 1], X[:, 2]
    xs = np.linspace(0.0, corner, SLIT_SAMPLES)
    half = 0.75 * (xs[1] - xs[0]) if len(xs) > 1 else 0.1 * corner
    ys = np.zeros(len(xs))
    y_prev = float(feats.y_mouth)
    y_end = _measured_corner_height(feats)
    for i, xi in enumerate(xs):
        chord, band = y_prev, np.inf  # no measured corner: no band
        if y_end is not None:
            chord = float(feats.y_mouth) + (y_end - float(feats.y_mouth)) * xi / corner
            band = max(SLIT_WINDOW * D * (1.0 - xi / corner), 2 * SLIT_BIN * D)
        lo, hi = y_prev - SLIT_WINDOW * D, y_prev + SLIT_WINDOW * D
        nb = max(int(round((hi - lo) / (SLIT_BIN * D))), 5)
        if F is not None:
            ax, y, z = profile_points(X, F, np.linspace(lo, hi, nb + 1)).T
            ax = np.abs(ax)
        strip = (np.abs(ax - xi) < half) & (y > lo) & (y < hi)
        if strip.sum() >= 8:
            b = np.clip(((y[strip] - lo) / (hi - lo) * nb).astype(int), 0, nb - 1)
            zf = np.full(nb, -np.inf)
            np.maximum.at(zf, b, z[strip])
            ok = np.isfinite(zf)
            if ok.sum() >= 5:
                zf = np.interp(np.arange(nb), np.flatnonzero(ok), zf[ok])
                depth = np.array([min(zf[:k].max(), zf[k + 1 :].max()) - zf[k] for k in range(1, nb - 1)])
                if depth.size and depth.max() >= 0.005 * D:
                    cand = np.flatnonzero(depth >= 0.5 * depth.max()) + 1
                    yc = lo + (cand + 0.5) * (hi - lo) / nb
                    yc = yc[np.abs(yc - chord) <= band]
                    if len(yc):
                        y_prev = float(yc[np.argmin(np.abs(yc - y_prev))])
        y_prev = float(np.clip(y_prev, chord - band, chord + band))
        ys[i] = y_prev
    if len(ys) >= 3:  # a 1-2-1 running mean takes out the bin jitter
        ys = np.convolve(np.r_[ys[1], ys, ys[-2]], [0.25, 0.5, 0.25], "valid")
    return xs, ys


def _measured_corner_height(feats) -> float | None:
    """Height of the mouth corners where the detector measured them (``info["anchors_from"]``
    says ``"detector"``), else None."""
    a = getattr(feats, "anchors", None) or {}
    src = ((getattr(feats, "info", None) or {}).get("anchors_from") or {}).get("corner")
    if src != "detector" or "corner" not in a or not np.isfinite(a["corner"][1]):
        return None
    return float(a["corner"][1])


def mouth_corner(feats) -> float:
    """|x| of the mouth corners: the "corner" AU anchor, else ``MOUTH_HALF_WIDTH`` × half the eye spacing."""
    a = getattr(feats, "anchors", None) or {}
    if "corner" in a and np.isfinite(a["corner"][0]) and a["corner"][0] > 0:
        return float(a["corner"][0])
    return MOUTH_HALF_WIDTH * float(feats.ex)


def chin_height(H: np.ndarray, width: float) -> float:
    """Height below which the front of the head is neck: the profile recedes past the chin.

    The front profile z_f(y) (largest z near the mid-plane per height bin) peaks at the nose
    tip; the chin is the lowest bin still within ``CHIN_DROP`` of the head's depth behind the
    nose, and everything below it (receded all the way down) is neck. A snout or muzzle that
    comes forward again below a recess stays face; a head with no neck gives its bottom.
    """
    y, z = H[:, 1], H[:, 2]
    strip = np.abs(H[:, 0]) < 0.1 * width
    if strip.sum() < 10:
        return float(y.min())
    ys, zs = y[strip], z[strip]
    edges = np.linspace(ys.min(), ys.max(), PROFILE_BINS + 1)
    b = np.clip(np.searchsorted(edges, ys, side="right") - 1, 0, PROFILE_BINS - 1)
    zf = np.full(PROFILE_BINS, -np.inf)
    np.maximum.at(zf, b, zs)
    top = int(0.85 * PROFILE_BINS)
    nose = int(np.argmax(np.where(np.isfinite(zf[:top]), zf[:top], -np.inf)))
    drop = zf[nose] - CHIN_DROP * float(np.ptp(z))
    forward = np.flatnonzero(np.isfinite(zf[: nose + 1]) & (zf[: nose + 1] >= drop))
    return float(edges[forward[0]]) if len(forward) else float(y.min())


def nose_tip(X: np.ndarray, width: float) -> np.ndarray:
    """The most forward point (3,) of the mid-line strip of face points X (head frame)."""
    strip = X[np.abs(X[:, 0]) < MID_STRIP * width]
    if len(strip) == 0:
        strip = X
    return strip[int(np.argmax(strip[:, 2]))]


def _front_point(S: np.ndarray, x: float, y: float, radius: float) -> np.ndarray | None:
    """The most forward skin point within ``radius`` of (x, y) in the x-y plane, None if none."""
    near = np.hypot(S[:, 0] - x, S[:, 1] - y) < radius
    if not near.any():
        return None
    P = S[near]
    return P[int(np.argmax(P[:, 2]))]


def geometric_points(S: np.ndarray, eyes: dict, eye_radii: dict, f) -> dict:
    """The named points from geometry (head frame), where a geometric cue exists.

    Parameters
    ----------
    S : (n, 3) float
        Outer face skin (head frame).
    eyes, eye_radii : dict
        Eyeball (or eye opening) centres and radii by side ``"L"``/``"R"``.
    f : FaceFeatures
        Nose tip, mouth slit, chin and eye heights already found.

    Returns
    -------
    dict
        key → (3,) point or None; the eye corners come from the eyeballs (centre ± radius along
        x, on the skin), brows and mouth corners from anatomical proportions of the eye spacing
        and face height (``BROW_ABOVE_EYE``, ``MOUTH_HALF_WIDTH``), lips from the profile at the slit.
    """
    r = 0.25 * f.h_face
    out: dict = dict.fromkeys(LANDMARK_KEYS)
    out["nose_tip"] = f.nose
    out["chin"] = _front_point(S, 0.0, f.y_chin, MID_STRIP * f.width + 0.02 * f.h_face)
    for key, dy in (("lip_upper", 1.0), ("lip_lower", -1.0)):
        mid = S[(np.abs(S[:, 0]) < MID_STRIP * f.width) & (dy * (S[:, 1] - f.y_mouth) > 0)]
        mid = mid[np.abs(mid[:, 1] - f.y_mouth) < 0.08 * f.h_face]
        out[key] = mid[int(np.argmax(mid[:, 2]))] if len(mid) else None
    for side, sgn in (("L", 1.0), ("R", -1.0)):
        out[f"mouth_{side}"] = _front_point(S, sgn * MOUTH_HALF_WIDTH * f.ex, f.y_mouth, 0.05 * f.h_face)
        y_brow = f.y_eye + BROW_ABOVE_EYE * f.h_face
        out[f"brow_{side}"] = _front_point(S, sgn * f.ex, y_brow, 0.05 * f.h_face)
        if side in eyes:
            c, rad = np.asarray(eyes[side]), float(eye_radii.get(side, 0.3 * f.ex))
            out[f"eye_outer_{side}"] = _front_point(S, c[0] + sgn * rad, c[1], 0.5 * rad)
            out[f"eye_inner_{side}"] = _front_point(S, c[0] - sgn * rad, c[1], 0.5 * rad)
    return {k: (None if v is None else np.asarray(v, float)) for k, v in out.items() if r > 0}


# ----------------------------------------------------------------------------- AU anchors

#: Where each AU anchor sits on MediaPipe's face mesh (index of the character's right side for a
#: pair; the left one is its mirror on the canonical face). Anatomy: brow_inner = medial brow head
#: (frontalis, pars medialis: AU1), brow_outer = the brow above the outer canthus (pars lateralis: AU2),
#: lid_upper / lid_lower = the middle of each lid margin (levator: AU5; orbicularis, palpebral part:
#: AU7), cheek = the infraorbital skin over the malar eminence, level with the nose (orbicularis,
#: orbital part: AU6), nose = the alar crease (levator labii alaeque nasi: AU9), corner = the lip
#: commissure (zygomaticus major AU12, depressor anguli AU15, risorius AU20), lip_upper / lip_lower =
#: the mid-line vermilion edges (AU10, AU23/24), lip_lower_side = the lower lip half way to the corner
#: (depressor labii: AU16), chin = the chin boss above the menton (mentalis: AU17).
ANCHOR_INDEX = {
    "brow_inner": 107, "brow_outer": 63, "lid_upper": 159, "lid_lower": 145, "cheek": 50, "nose": 64,
    "corner": 61, "lip_upper": 0, "lip_lower": 17, "lip_lower_side": 181, "chin": 199,
}  # fmt: skip
#: Physiognomic face height (trichion–gnathion) over the pupil-to-chin height: 187/111 mm in adult
#: men, 174/103 mm in women (Farkas, Anthropometry of the Head and Face): both 1.7.
FACE_HEIGHT_PER_EYE_CHIN = 1.7


def _mirror_index() -> np.ndarray:
    """Index of each canonical face point's mirror image (itself on the mid-line)."""
    from scipy.spatial import cKDTree

    from .detect import canonical_face

    C = canonical_face()
    return cKDTree(C).query(C * np.array([-1.0, 1.0, 1.0]))[1]


def measured_anchors(P468: np.ndarray | None, fallback: dict) -> tuple[dict, dict]:
    """AU anchors ``name → (|x|, y)`` (head frame) from the detector's 468 points, else ``fallback``.

    Parameters
    ----------
    P468 : (468, 3) float or None
        The detector's landmarks in the head frame (NaN rows where a ray missed the surface).
    fallback : dict
        Anchors from proportions (:func:`anchor_points`), used where no point was measured.

    Returns
    -------
    anchors : dict
    sources : dict
        name → ``"detector"`` or ``"proportion"``.
    """
    out, src = dict(fallback), dict.fromkeys(fallback, "proportion")
    if P468 is None:
        return out, src
    mirror = _mirror_index()
    for name, i in ANCHOR_INDEX.items():
        pts = P468[[i, mirror[i]]] if mirror[i] != i else P468[[i]]
        pts = pts[np.isfinite(pts).all(1)]
        if len(pts) == 0:
            continue
        ax = 0.0 if mirror[i] == i else float(np.mean(np.abs(pts[:, 0])))
        out[name] = (ax, float(np.mean(pts[:, 1])))
        src[name] = "detector"
    return out, src
