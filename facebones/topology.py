"""Surface bookkeeping shared by the stages: welding for computation, components, part roles.

The input's vertices are never reordered or merged in the output. For computations that
must see one surface (diffusion of weights across a UV seam, connected parts) coincident
positions are welded here, and the mapping ``rep`` (input vertex → welded vertex) is
returned so every result can be carried back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

EYE_RADIUS = (0.012, 0.12)  # eyeball radius as a share of the head size (bbox diagonal)
EYE_FIT_RMS = 0.06  # sphere-fit RMS residual over radius below which a part is a ball
#: A vertex lies on a ball's sphere when its distance to it is within this share of the radius (two
#: RMS limits: the tessellation of a low-poly eyeball, 8-16 segments, leaves about that much).
EYE_ON_SPHERE = 2 * EYE_FIT_RMS
#: The cornea's apex stands about 0.25 of the globe's radius proud of the sclera's sphere (Gullstrand's
#: schematic eye: 7.8 mm corneal radius on a 12 mm globe, apex 2.5-3 mm forward): an eyeball part's
#: vertices off its sphere lie inside it (an iris recess, a disc closing a hemisphere) or at most this
#: far outside.
CORNEA_BULGE = 0.25
#: The vertices on the sphere span at least about a hemisphere: a cap whose rim lies this far (degrees)
#: from its axis (a hemisphere's at 90°; 15° spare for a coarse rim). A hair card or a lip bent on a
#: circle is a narrower cap.
EYE_CAP_DEG = 75.0
#: Parts drawn as see-through overlays by their authors (ICT's eye occlusion and tear line, corneas).
OVERLAY_HINTS = ("occlusion", "lacrimal", "tearline", "tear_line", "cornea", "eyeblend", "eye_blend")
#: Parts a face detector should not see either: hair-like cards in front of the eyes.
HIDDEN_FROM_DETECTOR = OVERLAY_HINTS + ("lash", "brow_card", "hair")
BROW_ABOVE = (1.0, 3.0)  # a brow part's centre sits this many eyeball radii above the eye centre
BROW_ELONGATION = 2.0  # ... and is this many times longer (along x) than wide
SKIN_AREA_SHARE = 0.08  # a component with at least this share of the largest one's area is skin
#: Teeth, gums and tongue lie inside the head: most of their vertices are enclosed by the skin
#: (:func:`_inside_skin`). A part lying on the skin's outside (a beard, a moustache: a skin accessory
#: that follows the skin beneath it) has most of its vertices outside; the majority decides.
MOUTH_ENCLOSED = 0.5
ENCLOSED_SAMPLES = 200  # vertices of a part tested for enclosure (a stride through denser parts)
#: Parts named as a tongue by their authors. Artists often model the tongue attached to the mouth's
#: floor (Rocketbox's shares 6 vertices with the skin), so no geometric test parts it from the skin;
#: its name does. It rests on the mandible's floor: it follows the jaw.
TONGUE_HINTS = ("tongue",)


def detector_faces(parts: list) -> np.ndarray:
    """(m,) bool over the concatenated faces of ``parts``: False for overlay and lash parts (by name)."""
    keep = [
        np.full(len(np.asarray(f).reshape(-1, 3)), not any(h in str(n).lower() for h in HIDDEN_FROM_DETECTOR))
        for n, f in parts
    ]
    return np.concatenate(keep) if keep else np.zeros(0, bool)


def named_tongue(parts: list, n: int) -> np.ndarray:
    """(n,) bool over the input vertices: used only by the faces of parts named as a tongue
    (:data:`TONGUE_HINTS`); a vertex the tongue shares with another part (its seam to the mouth's
    floor) stays with that part."""
    ton, rest = np.zeros(n, bool), np.zeros(n, bool)
    for name, f in parts:
        f = np.asarray(f, np.int64).ravel()
        (ton if any(h in str(name).lower() for h in TONGUE_HINTS) else rest)[f] = True
    return ton & ~rest


def boundary_edges(F: np.ndarray) -> np.ndarray:
    """Edges (k, 2) used by exactly one face (the open boundary), vertex pairs sorted.

    Edges are encoded as one int64 (i · n + j) so a 1-D ``np.unique`` does the counting
    (``np.unique(axis=0)`` on pairs took 0.4 s for a 106k-vertex head; this 0.05 s).
    """
    if len(F) == 0:
        return np.zeros((0, 2), np.int64)
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).astype(np.int64), axis=1)
    n = int(E.max()) + 1
    code, counts = np.unique(E[:, 0] * n + E[:, 1], return_counts=True)
    one = code[counts == 1]
    return np.stack([one // n, one % n], axis=1)


def weld(V: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge positions closer than ``tol`` (grid rounding) for computation only.

    Parameters
    ----------
    V : (n, 3) float
    tol : float

    Returns
    -------
    rep : (n,) int
        Welded index of every input vertex.
    U : (u, 3) float
        One position per welded vertex (the first input vertex's).
    """
    key = np.round(np.asarray(V) / max(tol, 1e-300)).astype(np.int64)
    order = np.lexsort(key.T[::-1])  # sort rows (x, then y, then z): 1-D work, no unique(axis=0)
    ks = key[order]
    new = np.ones(len(ks), bool)
    new[1:] = (ks[1:] != ks[:-1]).any(1)
    group = np.cumsum(new) - 1
    rep = np.empty(len(V), np.int64)
    rep[order] = group
    first = order[new]  # lexsort is stable: the lowest input index of each welded vertex
    return rep, np.asarray(V)[first]


def welded_faces(F: np.ndarray, rep: np.ndarray) -> np.ndarray:
    """Faces on welded vertices, without faces that collapsed to an edge or a point."""
    Fw = rep[F]
    ok = (Fw[:, 0] != Fw[:, 1]) & (Fw[:, 1] != Fw[:, 2]) & (Fw[:, 2] != Fw[:, 0])
    return Fw[ok]


def components(n: int, F: np.ndarray) -> np.ndarray:
    """Connected-component label (n,) of each vertex through the faces (isolated vertices alone)."""
    if len(F) == 0:
        return np.arange(n)
    i = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    j = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    A = sp.coo_matrix((np.ones(len(i), np.int8), (i, j)), shape=(n, n))
    return connected_components(A, directed=False)[1]


def vertex_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Barycentric vertex areas (n,)."""
    tri = V[F]
    A = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    out = np.zeros(len(V))
    for k in range(3):
        np.add.at(out, F[:, k], A / 3.0)
    return out


def fit_sphere(P: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Least-squares sphere |p − c|² = r² (algebraic fit).

    Returns
    -------
    c : (3,) centre, r : radius, rms : RMS of |p − c| − r.
    """
    A = np.c_[2 * P, np.ones(len(P))]
    b = (P**2).sum(1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    r2 = sol[3] + c @ c
    r = float(np.sqrt(max(r2, 0.0)))
    rms = float(np.sqrt(np.mean((np.linalg.norm(P - c, axis=1) - r) ** 2)))
    return c, r, rms


def fit_ball(P: np.ndarray, N: np.ndarray) -> tuple[np.ndarray, float, bool]:
    """Sphere of an eyeball that is not a whole sphere: a globe with a cornea bulge, or a front
    hemisphere closed by a flat disc (as low-poly game eyes are).

    The centre and radius come from the vertex normals, which on a sphere point along
    p − c: least squares over p_i = c + s n_i (linear in c and s, r = |s|), repeated on the vertices
    within ``EYE_ON_SPHERE`` · r of the sphere (the disc's and the cornea's vertices drop out), then
    an algebraic :func:`fit_sphere` on those. A ball when these vertices fit within ``EYE_FIT_RMS``,
    are at least half of the part, span a cap of ``EYE_CAP_DEG`` (about a hemisphere), and every other
    vertex lies inside the sphere or at most ``CORNEA_BULGE`` · r outside it.

    Parameters
    ----------
    P : (k, 3) float
        The part's vertices.
    N : (k, 3) float
        Their unit normals (either orientation, the same over the part).

    Returns
    -------
    c : (3,) centre, r : radius, ok : is it an eyeball's shape.

    Examples
    --------
    >>> import numpy as np
    >>> t, p = np.meshgrid(np.linspace(0, np.pi / 2, 8), np.linspace(0, 2 * np.pi, 16, endpoint=False))
    >>> d = np.c_[(np.sin(t) * np.cos(p)).ravel(), (np.sin(t) * np.sin(p)).ravel(), np.cos(t).ravel()]
    >>> disc = np.c_[0.5 * np.cos(p[:, 0]), 0.5 * np.sin(p[:, 0]), np.zeros(16)]
    >>> P = np.r_[d, disc, [[0.0, 0.0, 0.0]]]
    >>> N = np.r_[d, np.tile([0.0, 0.0, -1.0], (17, 1))]
    >>> c, r, ok = fit_ball(P, N)
    >>> bool(np.allclose(c, 0.0, atol=1e-9)), round(r, 6), ok
    (True, 1.0, True)
    """
    P, N = np.asarray(P, float), np.asarray(N, float)
    keep = np.linalg.norm(N, axis=1) > 0.5
    c, r = P.mean(0), 0.0
    for _ in range(4):
        if keep.sum() < 4:
            return c, r, False
        A = np.zeros((3 * int(keep.sum()), 4))
        A[:, :3] = np.tile(np.eye(3), (int(keep.sum()), 1))
        A[:, 3] = N[keep].ravel()
        sol, *_ = np.linalg.lstsq(A, P[keep].ravel(), rcond=None)
        c, r = sol[:3], abs(float(sol[3]))
        if r <= 0:
            return c, r, False
        new = (np.linalg.norm(P - c[None] - sol[3] * N, axis=1) <= EYE_ON_SPHERE * r) & keep
        if (new == keep).all():
            break
        keep = new
    if keep.sum() < 4:
        return c, r, False
    c, r, rms = fit_sphere(P[keep])
    if r <= 0:
        return c, r, False
    d = np.linalg.norm(P - c, axis=1)
    on = np.abs(d - r) <= EYE_ON_SPHERE * r
    u = (P[on] - c) / np.maximum(d[on, None], 1e-300)
    m = u.mean(0)
    axis = m / max(float(np.linalg.norm(m)), 1e-300)
    ok = (
        rms <= EYE_FIT_RMS * r
        and on.mean() >= 0.5
        and float((u @ axis).min()) <= np.cos(np.radians(EYE_CAP_DEG))
        and bool((d[~on] <= (1 + CORNEA_BULGE) * r).all())
    )
    return c, r, bool(ok)


@dataclass(frozen=True)
class Parts:
    """Roles of the welded components of a head.

    Attributes
    ----------
    rep : (n,) int
        Input vertex → welded vertex.
    U : (u, 3) float
        Welded positions in the head frame.
    Fw : (m, 3) int
        Welded faces.
    comp : (u,) int
        Component of each welded vertex.
    role : (u,) int
        ``SKIN``, ``EYE_L``, ``EYE_R``, ``MOUTH`` (teeth, gums, tongue) or ``OTHER`` (follows the skin:
        also a part lying on the outside of the skin around the mouth, a beard or moustache).
    eye_centres : dict
        ``{"L": (3,), "R": (3,)}`` sphere centres (frame coordinates) of the eyeballs found.
    eye_radii : dict
        ``{"L": r, "R": r}`` their radii.
    brows : dict
        ``{"L": (inner end (3,), outer end (3,)), ...}`` of separate brow parts (cards or bars floating
        above the eyes, as on game and cartoon heads), found only on heads with eyeballs.
    tongue : (u,) bool or None
        Vertices of a part named as a tongue that only the name parts from the skin: mouth parts
        that follow the jaw.
    """

    rep: np.ndarray
    U: np.ndarray
    Fw: np.ndarray
    comp: np.ndarray
    role: np.ndarray
    eye_centres: dict
    eye_radii: dict
    brows: dict = field(default_factory=dict)
    tongue: np.ndarray | None = None

    @cached_property
    def skin(self) -> np.ndarray:
        """Indices (s,) of the welded skin vertices."""
        return np.flatnonzero(self.role == SKIN)

    @cached_property
    def skin_faces(self) -> np.ndarray:
        """Welded faces (f, 3) with every corner on the skin (eye openings, the weight diffusion)."""
        return self.Fw[(self.role == SKIN)[self.Fw].all(1)]


SKIN, EYE_L, EYE_R, MOUTH, OTHER, BROW_L, BROW_R = 0, 1, 2, 3, 4, 5, 6


def classify_parts(
    P: np.ndarray, F: np.ndarray, size: float, tol: float, tongue: np.ndarray | None = None
) -> Parts:
    """Weld, split into components and give each a role.

    Parameters
    ----------
    P : (n, 3) float
        Positions in the head frame (x left, y up, z forward).
    F : (m, 3) int
    size : float
        Head size (bbox diagonal).
    tol : float
        Weld tolerance (absolute).
    tongue : (n,) bool, optional
        Input vertices of a part named as a tongue (:func:`named_tongue`): mouth parts whatever
        their connectivity, when every copy of a welded vertex is one and the geometry put it on
        the skin or with the skin's accessories (not an eye, not a mouth part already).
    """
    rep, U = weld(P, tol)
    Fw = welded_faces(F, rep)
    comp = components(len(U), Fw)
    ncomp = int(comp.max()) + 1 if len(comp) else 0
    area = vertex_areas(U, Fw)
    comp_area = np.bincount(comp, weights=area, minlength=ncomp)
    comp_n = np.bincount(comp, minlength=ncomp)
    members = _members(comp, comp_n)
    role = np.full(len(U), OTHER, np.int64)
    big = int(np.argmax(comp_area)) if ncomp else 0
    skin = comp_area >= SKIN_AREA_SHARE * comp_area[big]
    centre = 0.5 * (U.min(0) + U.max(0))
    normals = None
    # eyeballs: near-spheres (or globes with a cornea, hemispheres) of eye size in the upper front
    # half, on either side
    balls = []
    for c in np.flatnonzero(comp_n >= 12):
        if c == big:
            continue
        pts = U[members(c)]
        cc, r, rms = fit_sphere(pts)
        ok = rms <= EYE_FIT_RMS * r
        if not ok:
            if normals is None:
                from .raster import vertex_normals_area

                normals = vertex_normals_area(U, Fw)
            cc, r, ok = fit_ball(pts, normals[members(c)])
        if (
            EYE_RADIUS[0] * size <= r <= EYE_RADIUS[1] * size
            and ok
            and abs(cc[0] - centre[0]) > 0.5 * r
            and cc[2] > centre[2]
            and np.linalg.norm(pts.mean(0) - cc) < 1.2 * r
        ):
            balls.append((c, cc, r))
    eyes: dict = {}
    radii: dict = {}
    for side, sgn, rl in (("L", 1.0, EYE_L), ("R", -1.0, EYE_R)):
        mine = [(c, cc, r) for c, cc, r in balls if sgn * (cc[0] - centre[0]) > 0]
        if not mine:
            continue
        # the largest ball on this side is the eye; balls centred within its radius belong to it
        c0, cc0, r0 = max(mine, key=lambda t: t[2])
        eyes[side] = cc0
        radii[side] = r0
        for c, cc, _ in mine:
            if np.linalg.norm(cc - cc0) < 0.6 * r0:
                role[members(c)] = rl
                skin[c] = False
    if len(eyes) == 1:  # one eye only (cyclops or a failed fit): treat as a generic part
        role[(role == EYE_L) | (role == EYE_R)] = OTHER
        eyes, radii = {}, {}
    # mouth parts: inner components below the eyes, near the mid-plane, in front of the centre
    eye_y = min((e[1] for e in eyes.values()), default=centre[1] + 0.1 * size)
    comp_role = np.full(ncomp, OTHER, np.int64)  # a component's role (all its vertices share it)
    if ncomp:
        comp_role[comp] = role  # eyes only so far
    cand, means = [], []
    for c in np.flatnonzero(comp_role == OTHER):
        m = U[members(c)].mean(0)
        if c != big and _mouth_place(m, eye_y, centre, size):
            cand.append(c)
            means.append(m)
    S_big = U[members(big)]
    inside = _inside_skin(np.reshape(means, (-1, 3)), S_big)
    for c, ok in zip(cand, inside, strict=True):
        if not ok:
            continue
        skin[c] = False
        # inside the head: teeth, gums, tongue; on the skin's outside: a skin accessory (OTHER)
        if _enclosed_share(U[members(c)], S_big) >= MOUTH_ENCLOSED:
            role[members(c)] = MOUTH
    for c in np.flatnonzero(skin):
        role[members(c)] = SKIN
    named = np.zeros(len(U), bool)
    if tongue is not None and np.any(tongue):
        named[:] = True
        np.logical_and.at(named, rep, np.asarray(tongue, bool))
        # what the geometry already parts from the skin keeps its role (ICT's "GumsTongue": gums and
        # tongue in one mesh, split between the jaws by the face stage)
        named &= (role == SKIN) | (role == OTHER)
        role[named] = MOUTH
    brows = _brow_parts(U, comp, role, eyes, radii, centre, members)
    return Parts(rep, U, Fw, comp, role, eyes, radii, brows=brows, tongue=named)


def _members(comp: np.ndarray, comp_n: np.ndarray):
    """``members(c)``: the vertices of component c in increasing order (``flatnonzero(comp == c)``),
    from one stable sort, so a loop over components costs O(vertices + components)."""
    order = np.argsort(comp, kind="stable")
    start = np.concatenate([[0], np.cumsum(comp_n)])
    return lambda c: order[start[c] : start[c + 1]]


def _enclosed_share(X: np.ndarray, S: np.ndarray) -> float:
    """Share of a part's vertices X (k, 3) enclosed by the skin S (:func:`_inside_skin`), on at most
    ``ENCLOSED_SAMPLES`` of them."""
    X = X[:: max(1, len(X) // ENCLOSED_SAMPLES)]
    return float(_inside_skin(X, S).mean()) if len(X) else 0.0


def _mouth_place(m: np.ndarray, eye_y: float, centre: np.ndarray, size: float) -> bool:
    """Is a component's centre ``m`` where teeth, gums and tongue sit (below the eyes, near the
    mid-plane, in front of the head's centre)?"""
    return bool(m[1] < eye_y - 0.02 * size and abs(m[0] - centre[0]) < 0.12 * size and m[2] > centre[2])


def _brow_parts(U, comp, role, eyes, radii, centre, members) -> dict:
    """Separate brow parts: an elongated, side-to-side component above each eyeball (sets its role).

    Above the eye by ``BROW_ABOVE`` eyeball radii (lashes and lids hug the ball closer), over it
    sideways, in front of the head's centre, at least ``BROW_ELONGATION`` times longer than wide,
    its long axis mostly along x. Returns ``{side: (inner end, outer end)}``.
    """
    out = {}
    for side, sgn, rl in (("L", 1.0, BROW_L), ("R", -1.0, BROW_R)):
        if side not in eyes:
            continue
        e, r = eyes[side], radii[side]
        best = None
        for c in np.unique(comp[role == OTHER]):
            P = U[members(c)]
            if len(P) < 4:
                continue
            m = P.mean(0)
            if not (BROW_ABOVE[0] * r < m[1] - e[1] < BROW_ABOVE[1] * r and abs(m[0] - e[0]) < 1.5 * r):
                continue
            if m[2] < centre[2] or sgn * (m[0] - centre[0]) <= 0:
                continue
            _, sv, Vt = np.linalg.svd(P - m, full_matrices=False)
            if sv[0] < BROW_ELONGATION * max(sv[1], 1e-12) or abs(Vt[0, 0]) < 0.7:
                continue
            if best is None or len(P) > best[1]:
                best = (c, len(P))
        if best is not None:
            P = U[members(best[0])]
            role[members(best[0])] = rl
            ends = P[[int(np.argmin(sgn * P[:, 0])), int(np.argmax(sgn * P[:, 0]))]]
            out[side] = (ends[0], ends[1])
    return out


INSIDE_DIRS = ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0), (2, 1.0))  # left, right, up, down, front
INSIDE_COS = 0.7  # a skin point counts for a direction when d / |d| has a component above this on it
INSIDE_CELLS = 8  # cells per half skin extent in the pruning grid of ``_inside_skin``


def _inside_skin(Q: np.ndarray, S: np.ndarray, chunk: int = 1 << 20) -> np.ndarray:
    """Is each point of ``Q`` (k, 3) enclosed by the skin ``S``? Skin points within half the skin's
    extent exist above, below, left, right and in front of it (``INSIDE_DIRS``, ``INSIDE_COS``).

    Exact (each point pair is decided by the same arithmetic as a brute-force scan), without
    scanning all k · |S| pairs: the skin points are binned in a grid, and for each query and
    direction a cell whose box lies wholly in the query's cone settles it at once, a cell whose box
    misses the cone is skipped; only points of cells on the cone's boundary are tested one by one.
    The bounds carry a relative margin of 1e-9, far above rounding.
    """
    Q = np.asarray(Q, float).reshape(-1, 3)
    out = np.zeros(len(Q), bool)
    if len(S) == 0 or len(Q) == 0:
        return out
    R = 0.5 * np.ptp(S, axis=0).max()
    g = max(R / INSIDE_CELLS, 1e-300)
    cell = np.floor((S - S.min(0)) / g).astype(np.int64)
    key = (cell[:, 0] * (cell[:, 1].max() + 1) + cell[:, 1]) * (cell[:, 2].max() + 1) + cell[:, 2]
    order = np.argsort(key, kind="stable")
    S = S[order]
    first = np.flatnonzero(np.r_[True, key[order][1:] != key[order][:-1]])
    count = np.diff(np.r_[first, len(S)])
    lo, hi = np.minimum.reduceat(S, first), np.maximum.reduceat(S, first)
    eps = 1e-9
    step = max(1, chunk // len(first))
    for a0 in range(0, len(Q), step):
        P = Q[a0 : a0 + step]
        below, above = lo[None] - P[:, None], P[:, None] - hi[None]  # (q, cells, 3)
        near_d = np.linalg.norm(np.maximum(np.maximum(below, above), 0.0), axis=2)  # |p − box|
        far_d = np.linalg.norm(np.maximum(np.abs(below), np.abs(above)), axis=2)  # farthest corner
        ok = np.ones(len(P), bool)
        for axis, sgn in INSIDE_DIRS:
            if not ok.any():
                break
            # the range of sgn · d_axis over the box: [bot, top]
            top = -above[:, :, axis] if sgn > 0 else -below[:, :, axis]
            bot = below[:, :, axis] if sgn > 0 else above[:, :, axis]
            maybe = (near_d < R * (1 + eps)) & (top > INSIDE_COS * near_d * (1 - eps)) & ok[:, None]
            sure = (far_d < R * (1 - eps)) & (bot > INSIDE_COS * far_d * (1 + eps)) & maybe
            found = sure.any(1)
            q, c = np.nonzero(maybe & ~found[:, None])
            if len(q):  # boundary cells: every point of them, exactly
                n = count[c]
                qq = np.repeat(q, n)
                rows = np.repeat(first[c] - np.cumsum(n) + n, n) + np.arange(n.sum())
                d = S[rows] - P[qq]
                r = np.linalg.norm(d, axis=1) + 1e-30
                hit = (r < R) & (sgn * d[:, axis] / r > INSIDE_COS)
                found |= np.bincount(qq[hit], minlength=len(P)) > 0
            ok &= found
        out[a0 : a0 + step] = ok
    return out
