"""Static whole figures: is a mesh a body rather than a head, and where is its head.

A static mesh (OBJ, PLY, STL, a glTF read without its skeleton) of a whole standing figure must not be
rigged as if it were a head. :func:`figure_head` answers on plain arrays (no file I/O):

1. **Is it a figure?** A head, a bust or a face mask is compact: its thinnest principal extent is at
   least :data:`HEAD_THINNESS_MIN` of its longest on every head we know (the public heads: 0.49-0.63),
   so those return None after one small SVD (the fast path). Thinner meshes (whole figures 0.18-0.39,
   but also shallow face masks, 0.23) need a second cue from their cross-sections: a figure *stands*,
   so one end of an axis is two or more separate, similar cross-sections (feet, legs) and the other
   end is not (the arm axis of a T-pose has the same at both ends, mirror images); and there is a
   neck, a narrow section below a wider head above a wider body.
2. **Up.** The axis (a principal axis, or ``up`` when given) whose bottom end carries the feet; up
   points away from them. Four or more feet make a quadruped, whose head is at the front end of its
   longest horizontal axis; the front is the end nearer the highest point (a standing animal holds its
   head above its back).
3. **The neck.** Cross-sections perpendicular to the head axis (up for bipeds, forward for quadrupeds)
   are cut exactly (triangle-plane segments, chained into loops through shared edges after welding
   coincident vertices, so flat-shaded and split meshes work). The profile is the perimeter of each
   plane's largest loop; the neck is the plane, between :data:`NECK_MIN_FRAC` and
   :data:`NECK_MAX_FRAC` of the figure's extent from the head end, that is narrowest relative to the
   head above it and the body below it.
4. **The mask.** Everything beyond the neck plus a short neck (:data:`NECK_EXTRA` of the head's length),
   restricted to the surface connected to the head through the neck (components near the head's axis,
   so hands raised beside the head are not taken); separate pieces (eyes, hair cards) that lie mostly
   beyond the cut and near the axis come whole.

Constants come from proportions, not from one file: a person is about 7.5 heads tall (the neck at
0.13 of the height from the top), a stylised or chibi figure's head up to about 0.4 of it; the neck is
about a third of a head long; feet and ankles lie in the lowest 3-4 % of a standing figure.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

__all__ = ["FigureHead", "figure_head", "principal_thinness"]

#: A head's thinnest / longest principal extent (1-99 % quantile spans) is at least this: 0.49-0.63
#: on the public heads (Rocketbox's head with its ponytail cards is the lowest); whole figures are
#: thinner (0.18-0.19 for people and a fox, 0.39 for a chibi robot with a head as wide as its body).
#: At or above it a mesh is a head without looking further.
HEAD_THINNESS_MIN = 0.44
#: Vertices used for the principal extents (a uniform subsample: the fast path stays ~ms).
THIN_SAMPLE = 6000
#: Cross-section planes over a figure's extent (a head of 1/7.5 of the height gets ~8 planes).
N_PLANES = 60
#: Where the feet are cut, as shares of the extent from the bottom end: at the ankle (~4 % of a
#: person's height) and at the shin; the median count of the three decides (a toe, a hair card or a
#: hand at one of them does not).
FOOT_FRACS = (0.03, 0.05, 0.08)
#: A foot section's perimeter relative to the largest at that plane (feet are alike; hair cards,
#: eyes and fingers of one hand are not counted unless alike).
FOOT_SIMILAR = 0.6
#: The neck lies between these shares of the figure's extent from the head end: a realistic person's
#: at ~0.13-0.17 (7.5 heads), a chibi's up to ~0.4; above 0.06 is the crown.
NECK_MIN_FRAC = 0.06
NECK_MAX_FRAC = 0.45
#: The neck is narrower than this share of both the head above and the body below it (a person's
#: neck girth is ~0.6 of the head's, ~0.3 of the chest's).
NECK_RATIO_MAX = 0.85
#: The mask extends this share of the head's length below the narrowest section (a neck is about a
#: third of a head long; the narrowest section is near its top, under the jaw).
NECK_EXTRA = 1.0 / 3.0
#: A realistic person's height in heads: the short neck is measured on a head of at most H / this
#: (a chibi's big head has no longer a neck).
HEADS_TALL = 7.5
#: Components kept in the mask lie within this many head radii of the head's axis.
AXIS_RADII = 1.5
#: Without feet (a statue on a plinth, a figure in a long robe) the body beyond the neck must be at
#: least this many head lengths (a person has ~6.5, a stylised one ~5; a bust ~1; a face mask has none).
FIGURE_MIN_HEADS = 4.5
#: Tilts (degrees) of the up axis tried for more feet (a long body's principal axes lean).
TILTS = (6.0, 12.0, 18.0)
#: A quadruped is longer than tall: its height is at most this share of its length (a fox's 0.46;
#: a person's T-pose span is about the height, 1.0).
QUAD_LONG = 0.8
#: Feet at four or more points make a quadruped (a tilt must find that many to be taken).
QUAD_FEET = 4


@dataclass(frozen=True)
class FigureHead:
    """The head of a static whole figure.

    Attributes
    ----------
    mask : (n,) bool
        The head and a short neck: the vertices to rig as a head (the rest rides a body bone).
    up : (3,) float
        The figure's up direction (unit).
    head_axis : (3,) float
        From the neck toward the head (unit): ``up`` for a biped, the figure's forward for a quadruped.
    neck_height : float
        Where the mask is cut, along ``head_axis`` (``V @ head_axis >= neck_height`` is the head side).
    confidence : float
        In [0, 1]: how clearly the neck narrows (and half of it without feet).
    why : str
        A short account: ``"biped: feet at ..., neck ..."``.
    """

    mask: np.ndarray
    up: np.ndarray
    head_axis: np.ndarray
    neck_height: float
    confidence: float
    why: str


def principal_thinness(V: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Thinnest / longest principal extent, the principal axes (rows) and the extents."""
    X = V[:: max(1, len(V) // THIN_SAMPLE)]
    X = X - X.mean(0)
    _, _, Vt = np.linalg.svd(X, full_matrices=False)
    P = X @ Vt.T
    e = np.percentile(P, 99, 0) - np.percentile(P, 1, 0)
    return (float(e.min() / e.max()) if e.max() > 0 else 1.0), Vt, e


def _weld(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge coincident vertices (1e-6 of the extent): welded positions, faces, old → new."""
    ext = float(np.ptp(V, 0).max()) or 1.0
    q = np.round((V - V.min(0)) / (ext * 1e-6)).astype(np.int64)
    _, first, inv = np.unique(q, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    return V[first], inv[F], inv


class _Sections:
    """Exact plane sections of a welded triangle mesh, chained into loops."""

    def __init__(self, V: np.ndarray, F: np.ndarray):
        self.V = V
        F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
        E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        E.sort(1)
        self.E, inv = np.unique(E, axis=0, return_inverse=True)
        self.TE = inv.ravel().reshape(3, -1).T

    def loops(self, t: np.ndarray, h: float, basis: np.ndarray):
        """Loops of the section ``t == h``: perimeters (k,), centroids (k, 2), radii (k,)."""
        a, b = self.E[:, 0], self.E[:, 1]
        da, db = t[a] - h, t[b] - h
        ci = np.flatnonzero(da * db < 0)
        if len(ci) == 0:
            return np.zeros(0), np.zeros((0, 2)), np.zeros(0)
        s = da[ci] / (da[ci] - db[ci])
        P = (self.V[a[ci]] + (self.V[b[ci]] - self.V[a[ci]]) * s[:, None]) @ basis.T
        lid = np.full(len(self.E), -1)
        lid[ci] = np.arange(len(ci))
        L = lid[self.TE]
        L = np.sort(L[(L >= 0).sum(1) == 2], 1)[:, 1:]
        n = len(ci)
        g = coo_matrix((np.ones(len(L)), (L[:, 0], L[:, 1])), shape=(n, n))
        nc, lab = connected_components(g, directed=False)
        seg = np.linalg.norm(P[L[:, 0]] - P[L[:, 1]], axis=1)
        per = np.bincount(lab[L[:, 0]], seg, nc)
        cnt = np.bincount(lab, minlength=nc)
        cen = np.stack([np.bincount(lab, P[:, k], nc) / cnt for k in range(2)], 1)
        rad = np.zeros(nc)
        np.maximum.at(rad, lab, np.linalg.norm(P - cen[lab], axis=1))
        return per, cen, rad


def _basis(u: np.ndarray) -> np.ndarray:
    """Two unit rows spanning the plane perpendicular to u."""
    a = np.eye(3)[np.argmin(np.abs(u))]
    b1 = np.cross(u, a)
    b1 /= np.linalg.norm(b1)
    return np.stack([b1, np.cross(u, b1)])


def _feet(S: _Sections, V: np.ndarray, d: np.ndarray) -> tuple[int, np.ndarray]:
    """Separate, alike sections near the -d end of the mesh (the bottom if d is up), the median
    count over :data:`FOOT_FRACS`: the count and the centroids (3-D) of the lowest such section."""
    res = [_feet_at(S, V, d, f) for f in FOOT_FRACS]
    c = sorted(r[0] for r in res)[len(res) // 2]
    return c, next(r[1] for r in res if r[0] == c)


def _feet_at(S: _Sections, V: np.ndarray, d: np.ndarray, frac: float) -> tuple[int, np.ndarray]:
    t = V @ d
    lo, hi = float(t.min()), float(t.max())
    h = lo + frac * (hi - lo)
    B = _basis(d)
    per, cen, rad = S.loops(t, h, B)
    if len(per) < 2:
        return len(per), (cen @ B + h * d if len(per) else np.zeros((0, 3)))
    keep = np.flatnonzero(per >= FOOT_SIMILAR * per.max())
    kept: list[int] = []
    for i in keep[np.argsort(-per[keep])]:  # drop loops inside or overlapping a bigger one
        if all(np.linalg.norm(cen[i] - cen[j]) > max(rad[i], rad[j]) for j in kept):
            kept.append(int(i))
    return len(kept), cen[kept] @ B + h * d


def _tilt(
    S: _Sections,
    V: np.ndarray,
    u: np.ndarray,
    side: np.ndarray,
    ext_up: float,
    ext_long: float,
    nfeet: int,
    pts: np.ndarray,
):
    """A long body's principal axes lean from its up (a fox's by ~11 degrees), so its lowest sections
    cut two of four legs. For a body longer than tall (:data:`QUAD_LONG`), tilt up by :data:`TILTS`
    within its mirror plane (``side`` is its thinnest principal axis, the left-right one) and take a
    direction that finds :data:`QUAD_FEET` feet or more."""
    if ext_up > QUAD_LONG * ext_long:
        return u, nfeet, pts
    f = np.cross(side, u)
    f /= np.linalg.norm(f)
    best = (nfeet, u, pts)
    for deg in TILTS:
        for sgn in (1.0, -1.0):
            d = np.cos(np.radians(deg)) * u + sgn * np.sin(np.radians(deg)) * f
            c, p = _feet(S, V, d)
            if c > best[0] and c >= QUAD_FEET:
                best = (c, d, p)
    return best[1], best[0], best[2]


def _profile(S: _Sections, V: np.ndarray, a: np.ndarray, upto: float):
    """Largest-loop perimeter per plane from the end of a down to share ``upto`` of the extent."""
    t = V @ a
    lo, hi = float(t.min()), float(t.max())
    H = hi - lo
    B = _basis(a)
    ks = np.arange(1, int(np.ceil(upto * N_PLANES)) + 1)
    hs = hi - H * ks / N_PLANES
    per, cen, rad = np.zeros(len(ks)), np.zeros((len(ks), 2)), np.zeros(len(ks))
    for i, h in enumerate(hs):
        p, c, r = S.loops(t, h, B)
        if len(p):
            j = int(np.argmax(p))
            per[i], cen[i], rad[i] = p[j], c[j], r[j]
    return t, hi, H, hs, per, cen, rad, B


def _neck(per: np.ndarray, k_lo: int, k_hi: int) -> tuple[int, float]:
    """The neck plane (index into per): the narrowest section in the window that is narrower than
    :data:`NECK_RATIO_MAX` of the head above and of the body within a head's length below (a waist
    is wider than a neck; a snout tip is no narrowing). Its ratio, inf if none."""
    best, score = -1, np.inf
    for k in range(max(k_lo, 1), min(k_hi, len(per) - 2) + 1):
        head = per[:k].max()
        body = per[k + 1 : min(len(per), 2 * k + 2)].max()
        if per[k] <= 0 or head <= 0 or body <= 0:
            continue
        r = per[k] / min(head, body)
        if r <= NECK_RATIO_MAX and (best < 0 or per[k] < per[best]):
            best, score = k, r
    return best, score


def _mask(V, F, inv, t, cut, axis_pt, B, radius) -> np.ndarray:
    """Welded vertices beyond ``cut`` on components near the head's axis, mapped to the input."""
    n = len(V)
    above = t >= cut
    g = coo_matrix((np.ones(2 * len(F)), (F[:, [0, 1]].ravel(), F[:, [1, 2]].ravel())), shape=(n, n))
    _, full = connected_components(g, directed=False)
    Fa = F[above[F].all(1)]
    ga = coo_matrix((np.ones(2 * len(Fa)), (Fa[:, [0, 1]].ravel(), Fa[:, [1, 2]].ravel())), shape=(n, n))
    _, part = connected_components(ga, directed=False)
    P2 = V @ B.T

    def near(lab, sel):
        cnt = np.bincount(lab[sel], minlength=lab.max() + 1)
        c = np.stack([np.bincount(lab[sel], P2[sel, k], lab.max() + 1) for k in range(2)], 1)
        c = c / np.maximum(cnt, 1)[:, None]
        return (cnt > 0) & (np.linalg.norm(c - axis_pt, axis=1) <= radius)

    m = above & near(part, above)[part]
    cnt_all = np.bincount(full, minlength=full.max() + 1)
    frac = np.bincount(full[above], minlength=full.max() + 1) / np.maximum(cnt_all, 1)
    whole = (frac >= 0.5) & near(full, np.ones(n, bool))
    m |= whole[full]
    return m[inv]


def figure_head(V: np.ndarray, F: np.ndarray, up=None) -> FigureHead | None:
    """The head of a static whole figure, or None when the mesh is a head, a bust or a face mask.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions, any units and orientation.
    F : (m, 3) int
        Triangles (all parts together).
    up : (3,) float, optional
        The figure's up direction, when known; else found from the feet.

    Returns
    -------
    FigureHead or None
        None for a head, bust or face mask (compact meshes return after one small SVD), and for thin
        meshes without a figure's cues (feet at one end, a neck below a wider head).

    Examples
    --------
    A stick figure, 7.5 heads tall: two legs, a body, arms, a neck and a head.

    >>> import numpy as np
    >>> def box(lo, hi):
    ...     c = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    ...     f = np.array([[0,1,3],[0,3,2],[4,6,7],[4,7,5],[0,4,5],[0,5,1],
    ...                   [2,3,7],[2,7,6],[0,2,6],[0,6,4],[1,5,7],[1,7,3]])
    ...     return np.asarray(lo) + c * (np.asarray(hi) - lo), f
    >>> parts = [box([-.3, 0, -.1], [-.1, 3.5, .1]), box([.1, 0, -.1], [.3, 3.5, .1]),
    ...          box([-.4, 3.5, -.2], [.4, 6.3, .2]), box([-1.6, 5.8, -.1], [1.6, 6.2, .1]),
    ...          box([-.15, 6.3, -.15], [.15, 6.6, .15]), box([-.35, 6.6, -.4], [.35, 7.5, .4])]
    >>> V = np.concatenate([p[0] for p in parts])
    >>> F = np.concatenate([p[1] + 8 * i for i, p in enumerate(parts)])
    >>> h = figure_head(V, F)
    >>> h.up.round(3).tolist(), bool(h.mask[-8:].all()), bool(h.mask[:16].any())   # head, not legs
    ([0.0, 1.0, 0.0], True, False)
    >>> figure_head(V[-8:], F[-12:] - 40) is None     # the head alone
    True
    """
    V = np.asarray(V, np.float64)
    F = np.asarray(F, np.int64).reshape(-1, 3)
    n = len(V)
    if n < 8 or len(F) < 4 or not np.isfinite(V).all():
        return None
    thin, axes, ext = principal_thinness(V)
    if thin >= HEAD_THINNESS_MIN:
        return None
    W, Fw, inv = _weld(V, F)
    S = _Sections(W, Fw)
    if not len(S.E):
        return None

    # up: the axis with feet at one end and not (as many) at the other
    feet_pts = np.zeros((0, 3))
    nfeet = 0
    if up is not None:
        u = np.asarray(up, np.float64).reshape(3)
        u = u / np.linalg.norm(u)
        nfeet, feet_pts = _feet(S, W, u)
    else:
        best = None
        for i in range(3):
            a = axes[i]
            cp, pp = _feet(S, W, a)  # sections at the -a end (the bottom if a is up)
            cm, pm = _feet(S, W, -a)
            if max(cp, cm) >= 2 and cp != cm:
                key = (abs(cp - cm) if max(cp, cm) < QUAD_FEET + 1 else 1, ext[i])
                d = a if cp > cm else -a  # up: away from the feet
                cand = (key, d, max(cp, cm), pp if cp > cm else pm)
                if best is None or cand[0] > best[0]:
                    best = cand
        if best is not None:
            _, u, nfeet, feet_pts = best
        else:
            u = axes[int(np.argmax(ext))]
    if up is None and nfeet >= 2:
        side = axes[int(np.argmin(ext))]
        if abs(side @ u) < 0.5:
            e_up = float(np.ptp(W @ u))
            e_long = max(float(np.ptp(W @ ax)) for ax in axes if abs(ax @ u) < 0.5)
            u, nfeet, feet_pts = _tilt(S, W, u, side, e_up, e_long, nfeet, feet_pts)
    have_feet = nfeet >= 2

    # the head axis: up for a biped; forward (toward the higher end) for a quadruped
    quad = have_feet and nfeet >= QUAD_FEET
    tu = W @ u
    cands = []
    if quad:
        Bu = _basis(u)
        X = W @ Bu.T
        X = X - X.mean(0)
        w, vec = np.linalg.eigh(X.T @ X)
        fwd = vec[:, -1] @ Bu
        top = W[np.argmax(tu)]
        if (top - W.mean(0)) @ fwd < 0:
            fwd = -fwd
        front = float((feet_pts @ fwd).max()) if len(feet_pts) else None
        cands.append((fwd, front))
    elif have_feet:
        cands.append((u, None))
    else:
        cands += [(u, None), (-u, None)]

    best = None
    for a, front in cands:
        t, hi, H, hs, per, cen, rad, B = _profile(S, W, a, min(1.0, 2 * NECK_MAX_FRAC + 0.05))
        k_lo = int(np.ceil(NECK_MIN_FRAC * N_PLANES)) - 1
        k_hi = int(NECK_MAX_FRAC * N_PLANES) - 1
        if front is not None:  # a quadruped's neck is ahead of its front legs
            k_hi = min(k_hi, int((hi - front) / H * N_PLANES) - 1)
        k, r = _neck(per, k_lo, k_hi)
        if k < 0 or r > NECK_RATIO_MAX:
            continue
        head_len = hi - hs[k]
        if not have_feet and (H - head_len) < FIGURE_MIN_HEADS * head_len:
            continue
        if best is None or r < best[1]:
            best = (a, r, k, t, hi, H, hs, cen, rad, B)
    if best is None:
        return None
    a, r, k, t, hi, H, hs, cen, rad, B = best
    head_len = hi - hs[k]
    cut = float(hs[k] - NECK_EXTRA * min(head_len, H / HEADS_TALL))
    radius = AXIS_RADII * float(rad[: k + 1].max())
    m = _mask(W, Fw, inv, t, cut, cen[k], B, radius)
    if not m.any() or m.all():
        return None
    conf = float(np.clip(1.0 - r, 0.0, 1.0)) * (1.0 if have_feet else 0.5)
    kind = "quadruped" if quad else "biped" if have_feet else "figure without feet"
    why = (
        f"{kind}: {nfeet} feet, neck at {(hi - hs[k]) / H:.0%} of the extent from the head end, "
        f"{r:.2f} of the head's and body's girth"
    )
    return FigureHead(
        mask=m,
        up=u.copy(),
        head_axis=np.asarray(a, np.float64).copy(),
        neck_height=cut,
        confidence=round(conf, 3),
        why=why,
    )
