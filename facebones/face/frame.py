"""Stage 1: put the head in a frame — x width (toward the head's left), y height, z depth (toward the face).

Paper (Lin & Cheng, Sec. 3.1): "We set the head width as the x direction, height as the y
direction and depth as the z direction." Real files come in any orientation and unit, so
the frame is detected:

1. **Width axis = the normal of the bilateral symmetry plane.** Points are sampled
   uniformly on the surface (area-weighted, so the tessellation does not bias it); for
   candidate normals n the samples are mirrored through the plane n·p = n·c and the mean
   nearest-neighbour distance to the unmirrored samples is the asymmetry. The coordinate
   axes are tried first (models are almost always authored axis-aligned); a local search
   around the best refines it for tilted heads.
2. **Forward.** Of the four in-plane directions from the remaining coordinate axes: for an
   open shell (a face mask, whose area-weighted mean normal is large) the one its normals
   face; otherwise the one whose orthographic depth map is roughest (eyes, nose and mouth
   against a smooth skull, crown or neck). Tried and dropped: the area of a thin cap at
   each extreme ("the nose is pointy") picked the back of Suzanne's head; "faces are
   taller than deep" fails on the robot head.
3. **Up** is the remaining in-plane axis. Its sign: the crown is a dome (width grows like a
   square root from the apex) while a neck cut or shoulders are wide at once; when the two
   ends differ clearly the dome is up. A face mask has no crown: there the side of the nose
   tip where the profile stays forward (the bridge) is up. Otherwise the positive input axis
   (files are rarely upside down) unless an open neck boundary says otherwise. (The nose cue
   misreads Suzanne's brow as a nose, so closed heads do not use it.)
4. **A creature's head cut from its body** (an open neck loop across the symmetry plane) whose far
   end from the neck is narrow is read by anatomy instead (:func:`_muzzle_frame`): forward = neck →
   muzzle tip, up = the side of that line holding the brain case and ears. A human head's far end
   from the neck is its cranium, a dome, and keeps the rules above. A fox's head read by 2-3 is
   backwards (its neck cut is behind, not below, and its snout is the roughest view from behind).

``--up`` / ``--forward`` override any of it. Timings (ICT head, 26.7k vertices): 4k surface
samples, 3 axis candidates + 24 refinements, ≈ 40 ms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..errors import FacebonesError
from ..topology import boundary_edges, weld, welded_faces

AXES = {"x": 0, "y": 1, "z": 2}
N_SAMPLES = 4000
N_ROUGH_SAMPLES = 20000
DEPTH_MAP_RES = 40
DOME_NEAR, DOME_FAR = 0.02, 0.12  # slabs (share of the height) for the crown test
DOME_MARGIN = 0.2  # the two ends' width ratios must differ this much to decide up by the crown
BRIDGE_SPAN = 0.12  # profile window either side of the nose tip, share of the height
BRIDGE_MARGIN = 0.02  # share of the depth by which the bridge side must stay more forward
GEOMETRY_CONFIDENCE = 0.6  # confidence of a frame decided by a clear geometric cue
PRIOR_CONFIDENCE = 0.3  # confidence of an up taken from the file's positive axis
ROUGH_CONTRAST_FULL = 0.5  # roughest view this much rougher than the next: full geometric confidence
FRAME_WARN = 0.5  # below this confidence the rig warns and names --up/--forward
#: Confidence of a frame taken from the file format's axes (glTF: +Y up, +Z forward) where no face was
#: detected: a format's rule that files may break, so the rig warns and names --up/--forward.
CONVENTION_CONFIDENCE = 0.45
#: The format's axis must keep this much length in the symmetry plane (else its head lies on its side:
#: the convention says nothing and the geometric frame stays).
CONVENTION_MIN = 0.5
#: A confident muzzle cue confirms the format's axes when they are the nearest of the four in-plane
#: directions to it (within 45°); the file's exact axes are then kept.
CONFIRM_DEG = 45.0
OPEN_SHELL = 0.25  # |mean normal| along the depth axis above which the mesh is a one-sided shell (mask)
BUST_RATIO = 1.6  # shoulders at least this much wider than the head
#: A neck cut (the open loop where a head region was cut from its body) is at least this long, as a share
#: of the head's bounding-box diagonal: a neck's girth is about two thirds of the head's (anthropometry:
#: ~37 cm against ~57 cm), and a head's girth is about 1.6 diagonals, so a neck is ≈ 1 diagonal; 0.4
#: leaves room for thin necks and for heads cut with their shoulders (a larger diagonal).
NECK_LOOP_MIN = 0.4
#: ... and is cut across the symmetry plane: its centroid lies within this share of the width of it
#: (eye holes and nostrils come in mirrored pairs off the plane).
NECK_ON_PLANE = 0.1
MID_BAND = 0.05  # samples within this share of the width of the symmetry plane are the mid-plane profile
#: The far end from the neck is a muzzle (snout) when the head, this share of the neck–tip length behind
#: the tip, is narrower than ``MUZZLE_NARROW`` of its greatest width. Geometry: a dome (a cranium) of
#: radius r is 2·sqrt(2h·r − h²) wide at depth h, so 15% of a head length (≈ 2r) behind its apex it is
#: ≈ 0.7 of its width; a snout is a protrusion narrower than half the skull.
MUZZLE_BACK = 0.15
MUZZLE_NARROW = 0.45
#: Up from the brain case: the surface's mean offset from the neck–muzzle line, as a share of that
#: line's length, at which the up cue has full confidence (sampling noise of the mean is ≈ 0.1% of the
#: size at ``N_ROUGH_SAMPLES``; a tenth of the length is far above it).
CRANIUM_FULL = 0.1
SYMMETRY_REFINE_DEG = (8.0, 4.0, 2.0, 1.0, 0.5)
SYMMETRY_COARSE = 90  # coarse candidate normals over the half sphere (~12° apart)
SYMMETRY_COARSE_SAMPLES = 800  # samples scoring the coarse candidates
SYMMETRY_KEEP = 3  # best distinct coarse candidates refined
SYMMETRY_DISTINCT_DEG = 15.0  # coarse candidates closer than this are one
AXIS_PRIOR = 1.1  # ... and no more than 10% less symmetric than the best plane: the axis is kept
AXIS_SNAP_DEG = 5.0  # a symmetry normal this close to an input axis ...
FRONTAL_DEG = 3.0  # landmarks are cast again from the frame's front view when seen further off it
DETECT_SNAP_DEG = 10.0  # on an axis-aligned file a detected frame this close to the axes confirms them
GRID_SNAP_DEG = 12.0  # ... with a modelling grid this close to the other input axes: an axis-aligned file


@dataclass(frozen=True)
class Frame:
    """A head frame.

    Attributes
    ----------
    R : (3, 3) float
        Rows are the head's x (width, toward the head's left), y (up) and z (forward) axes in
        input coordinates; right-handed, so ``to_frame(V) = (V - origin) @ R.T``.
    origin : (3,) float
        Centre of the head's bounding box, in input coordinates.
    size : float
        Length of the bounding-box diagonal in the frame (the unit of every relative length).
    kind : str
        ``"head"`` (whole head), ``"bust"`` (head with shoulders) or ``"mask"`` (face only).
    info : dict
        How it was decided (asymmetry, unit guess, overrides).
    confidence : float
        In [0, 1]: the detector's score, the geometric cues' margin, or 1 for given axes.
    """

    R: np.ndarray
    origin: np.ndarray
    size: float
    kind: str = "head"
    info: dict = field(default_factory=dict)
    confidence: float = 1.0

    def to_frame(self, V: np.ndarray) -> np.ndarray:
        """Input coordinates (n, 3) → head-frame coordinates (n, 3)."""
        return (np.asarray(V, float) - self.origin) @ self.R.T

    def from_frame(self, P: np.ndarray) -> np.ndarray:
        """Head-frame coordinates (n, 3) → input coordinates (n, 3)."""
        return np.asarray(P, float) @ self.R + self.origin

    def dir_from_frame(self, D: np.ndarray) -> np.ndarray:
        """Directions (n, 3) in the head frame → input coordinates."""
        return np.asarray(D, float) @ self.R


def parse_axis(text, param: str) -> np.ndarray:
    """Parse an axis (``y``, ``+z``, ``-y``, ``0,0.94,0.34`` or a 3-vector) into a unit vector (3,)."""
    if not isinstance(text, str):
        v = np.asarray(text, float).ravel()
    else:
        t = text.strip().lower()
        if t.lstrip("+-") in AXES:
            v = np.zeros(3)
            v[AXES[t.lstrip("+-")]] = -1.0 if t.startswith("-") else 1.0
            return v
        try:
            v = np.array([float(c) for c in t.replace(" ", ",").split(",") if c], float)
        except ValueError:
            v = np.zeros(0)
    if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) < 1e-9:
        raise FacebonesError(
            f"{param} must be one of x, y, z, -x, -y, -z or a vector like 0,0.94,0.34, got {text!r}"
        )
    return v / np.linalg.norm(v)


def sample_surface(V: np.ndarray, F: np.ndarray, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted uniform surface samples.

    Returns
    -------
    P : (n, 3) float
        Sample points.
    area : float
        Total surface area.
    """
    tri = V[F]
    A = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    total = float(A.sum())
    rng = np.random.default_rng(seed)
    if total <= 0 or not np.isfinite(total):
        idx = rng.integers(0, len(V), n)
        return V[idx], 0.0
    face = rng.choice(len(F), size=n, p=A / total)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    b = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("nk,nkd->nd", b, tri[face]), total


def _asymmetry(P: np.ndarray, tree: cKDTree, n: np.ndarray, scale: float) -> float:
    c = P.mean(axis=0)
    d = (P - c) @ n
    Q = P - 2.0 * d[:, None] * n[None, :]
    dist, _ = tree.query(Q, k=1)
    return float(np.mean(dist) / scale)


def _fibonacci_hemisphere(n: int) -> np.ndarray:
    """``n`` near-uniform unit directions (n, 3) on the half sphere z ≥ 0."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1.0 - i / n)
    th = np.pi * (1.0 + 5**0.5) * i
    return np.c_[np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)]


def _refine(P: np.ndarray, tree: cKDTree, n: np.ndarray, scale: float) -> tuple[np.ndarray, float]:
    """Pattern search of the asymmetry around ``n`` with shrinking steps."""
    best, best_s = n, _asymmetry(P, tree, n, scale)
    for step in SYMMETRY_REFINE_DEG:
        improved = True
        while improved:
            improved = False
            u = np.cross(best, [1.0, 0, 0] if abs(best[0]) < 0.9 else [0, 1.0, 0])
            u /= np.linalg.norm(u)
            w = np.cross(best, u)
            t = np.radians(step)
            for a, b in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                cand = best * np.cos(t) + np.sin(t) * (a * u + b * w)
                cand /= np.linalg.norm(cand)
                s = _asymmetry(P, tree, cand, scale)
                if s < best_s - 1e-12:
                    best, best_s, improved = cand, s, True
    return best, best_s


def symmetry_normal(P: np.ndarray, scale: float) -> tuple[np.ndarray, float]:
    """Normal of the bilateral symmetry plane of surface samples, searched over all directions.

    The asymmetry of a plane with normal n through the centroid c is the mean distance from
    each mirrored sample p − 2((p − c)·n)n to its nearest unmirrored sample, over ``scale``.
    Candidates: the eigenvectors of the samples' covariance (a mirror-symmetric distribution
    has its plane normal as an eigenvector), the coordinate axes and ``SYMMETRY_COARSE``
    directions spread over the half sphere (a normal and its negative are one plane), scored
    on a subsample; the ``SYMMETRY_KEEP`` best distinct ones are refined by pattern search on
    all samples. No axis is preferred, so the answer rotates with the input.

    Parameters
    ----------
    P : (n, 3) float
        Area-uniform surface samples.
    scale : float
        Length that makes the asymmetry relative (the bounding-box diagonal).

    Returns
    -------
    normal : (3,) float
        Unit normal (either sign).
    asymmetry : float
        Mean mirrored-sample distance over ``scale`` (0 for a perfect mirror image).
    """
    Pc = P[:SYMMETRY_COARSE_SAMPLES]
    coarse = cKDTree(Pc)
    _, E = np.linalg.eigh(np.cov((P - P.mean(0)).T))
    cands = np.vstack([E.T, np.eye(3), _fibonacci_hemisphere(SYMMETRY_COARSE)])
    scores = np.array([_asymmetry(Pc, coarse, c, scale) for c in cands])
    picked: list[np.ndarray] = []
    for i in np.argsort(scores):
        if all(abs(cands[i] @ q) < np.cos(np.radians(SYMMETRY_DISTINCT_DEG)) for q in picked):
            picked.append(cands[i])
        if len(picked) == SYMMETRY_KEEP:
            break
    tree = cKDTree(P)
    return min((_refine(P, tree, c, scale) for c in picked), key=lambda r: r[1])


def modelling_grid(V: np.ndarray, F: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Two perpendicular in-plane axes along which the surface was modelled.

    Authored heads are built on a grid (edge loops, boxes, flat cuts), so their face normals,
    projected onto the symmetry plane, gather along two perpendicular directions. The 4-fold
    circular mean ``z = Σ a_i e^{4iφ_i} / Σ a_i`` (φ_i the in-plane angle of face i's normal,
    a_i the length of its in-plane part) gives that grid's angle, ``arg(z)/4``, and |z| its
    strength. This replaces "the coordinate axes" of an axis-aligned file by something that
    rotates with the mesh.

    Returns
    -------
    e1, e2 : (3,) float
        In-plane unit axes, e1 × e2 = x.
    strength : float
        |z| in [0, 1].
    """
    a = np.eye(3)[int(np.argmin(np.abs(x)))]
    b1 = np.cross(x, a)
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(x, b1)
    tri = V[F]
    N = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    u, v = N @ b1, N @ b2
    w = np.hypot(u, v)
    if w.sum() <= 0:
        return b1, b2, 0.0
    z = (w * np.exp(4j * np.arctan2(v, u))).sum() / w.sum()
    t = float(np.angle(z)) / 4.0
    e1 = np.cos(t) * b1 + np.sin(t) * b2
    return e1, np.cross(x, e1), float(abs(z))


def _roughness(P: np.ndarray, d: np.ndarray, x: np.ndarray) -> float:
    """Median |Laplacian| of the orthographic depth map seen from direction ``d``, relative to the depth."""
    up = np.cross(d, x)
    u, v, h = P @ x, P @ up, P @ d
    ext = max(np.ptp(u), np.ptp(v), 1e-30)
    G = DEPTH_MAP_RES
    iu = np.clip(((u - u.min()) / ext * G).astype(int), 0, G - 1)
    iv = np.clip(((v - v.min()) / ext * G).astype(int), 0, G - 1)
    D = np.full((G, G), -np.inf)
    np.maximum.at(D, (iu, iv), h)
    ok = np.isfinite(D)
    inner = ok[1:-1, 1:-1] & ok[:-2, 1:-1] & ok[2:, 1:-1] & ok[1:-1, :-2] & ok[1:-1, 2:]
    if not inner.any():
        return 0.0
    Dz = np.where(ok, D, 0.0)
    lap = np.abs(4 * Dz[1:-1, 1:-1] - Dz[:-2, 1:-1] - Dz[2:, 1:-1] - Dz[1:-1, :-2] - Dz[1:-1, 2:])
    return float(np.median(lap[inner]) / max(np.ptp(h), 1e-30))


def _mean_normal(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted mean face normal over the total area (0 for a closed surface, large for a shell)."""
    tri = V[F]
    n = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1).sum()
    return n.sum(0) / area if area > 0 else np.zeros(3)


def _boundary_centroid(V: np.ndarray, F: np.ndarray) -> np.ndarray | None:
    """Length-weighted centroid of the open boundary (edges used by one face), None if closed."""
    if len(F) == 0:
        return None
    b = boundary_edges(F)
    if len(b) == 0:
        return None
    L = np.linalg.norm(V[b[:, 0]] - V[b[:, 1]], axis=1)
    mid = 0.5 * (V[b[:, 0]] + V[b[:, 1]])
    if L.sum() <= 0:
        return None
    return (mid * L[:, None]).sum(0) / L.sum()


def _dome_end(P: np.ndarray, up: np.ndarray, x: np.ndarray) -> int | None:
    """+1 if the crown (a dome) is at the +up end, −1 if at the −up end, None if unclear.

    Near a dome the width grows like a square root from the apex, so the width ``DOME_NEAR``
    from the end over the width ``DOME_FAR`` from it is small (a sphere: 0.41); at a neck cut
    or shoulders the width is already there (ratio near 1).
    """
    h = P @ up
    w = P @ x
    lo, hi = h.min(), h.max()
    H = hi - lo
    if H <= 0:
        return None

    def ratio(end, sign):
        near = sign * (end - h) <= DOME_NEAR * H
        far = sign * (end - h) <= DOME_FAR * H
        if near.sum() < 5 or far.sum() < 5:
            return None
        return np.ptp(w[near]) / max(np.ptp(w[far]), 1e-30)

    top, bottom = ratio(hi, 1.0), ratio(lo, -1.0)
    if top is None or bottom is None or abs(top - bottom) < DOME_MARGIN:
        return None
    return 1 if top < bottom else -1


def _nose_bridge_side(P: np.ndarray, up: np.ndarray, fw: np.ndarray, x: np.ndarray) -> int | None:
    """+1 if the nose bridge (the profile staying forward) is on the +up side of the nose tip.

    On the mid-plane the profile falls away steeply below the nose tip (to the upper lip) and
    slowly above it (bridge, brow): the side whose profile stays nearer the tip is up. None
    when the two sides differ by less than ``BRIDGE_MARGIN`` of the depth.
    """
    u, f, w = P @ up, P @ fw, P @ x
    mid = np.abs(w - np.median(w)) < 0.05 * np.ptp(w)
    if mid.sum() < 20:
        return None
    u, f = u[mid], f[mid]
    tip = int(np.argmax(f))
    H, D = np.ptp(u), np.ptp(f)
    if H <= 0 or D <= 0:
        return None
    edges = np.linspace(-BRIDGE_SPAN * H, BRIDGE_SPAN * H, 9)
    prof = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        m = (u - u[tip] >= a) & (u - u[tip] < b)
        prof.append(f[m].max() if m.any() else np.nan)
    prof = np.asarray(prof)
    below, above = np.nanmean(prof[:4]), np.nanmean(prof[4:])
    if not np.isfinite(below) or not np.isfinite(above) or abs(above - below) < BRIDGE_MARGIN * D:
        return None
    return 1 if above > below else -1


def _neck_cut(V: np.ndarray, F: np.ndarray, x: np.ndarray, centre: np.ndarray, scale: float):
    """Centroid (3,) of the neck cut: the open boundary loop where a head region meets its body.

    The boundary loops of the welded surface that are at least ``NECK_LOOP_MIN`` · ``scale`` long and
    cross the symmetry plane (centroid within ``NECK_ON_PLANE`` of the width from it) are candidates; a
    mouth bag or an eye-socket rim lies inside the head, a neck cut at its end, so the candidate
    farthest from ``centre`` (the surface centroid) is the neck. None when there is no such loop
    (closed heads, masks cut around the face).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rep, U = weld(V, 1e-5 * scale)
    b = boundary_edges(welded_faces(F, rep))
    if len(b) == 0:
        return None
    n = len(U)
    _, lab = connected_components(coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n)), False)
    width = np.ptp(U @ x)
    best, best_d = None, -1.0
    for loop in np.unique(lab[b[:, 0]]):
        e = b[lab[b[:, 0]] == loop]
        L = np.linalg.norm(U[e[:, 0]] - U[e[:, 1]], axis=1)
        if L.sum() < NECK_LOOP_MIN * scale:
            continue
        c = (0.5 * (U[e[:, 0]] + U[e[:, 1]]) * L[:, None]).sum(0) / L.sum()
        if abs((c - centre) @ x) > NECK_ON_PLANE * width:
            continue
        d = float(np.linalg.norm(c - centre))
        if d > best_d:
            best, best_d = c, d
    return best


def _muzzle_frame(V, F, Ps, x, scale, info) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Forward and up of a creature's head from its neck cut and muzzle; None when they do not apply.

    Anatomy of a head cut from a body: the neck is where it joins the body; the point of the
    mid-plane profile farthest from the neck is the end of the head, which is either a cranium (a
    dome: a human-like head, whose cues are read elsewhere) or a muzzle (a snout, narrow: see
    ``MUZZLE_NARROW``). For a muzzle, forward = the direction neck → muzzle tip (the muzzle points
    where the head looks); up = the side of that line holding more of the surface (the brain case,
    eyes and ears sit above the muzzle line, the lower jaw below is slight).

    Returns
    -------
    forward, up : (3,) float
        Unit, in the symmetry plane.
    confidence : float
        The lesser of the muzzle's narrowness margin (full when ``DOME_MARGIN`` under
        ``MUZZLE_NARROW``) and the brain case's offset (full at ``CRANIUM_FULL``), times
        ``GEOMETRY_CONFIDENCE``.
    """
    centre = Ps.mean(0)
    neck = _neck_cut(V, F, x, centre, scale)
    if neck is None:
        return None
    w = (Ps - centre) @ x
    mid = np.abs(w) < MID_BAND * np.ptp(w)
    if mid.sum() < 20:
        return None
    far = np.linalg.norm(Ps - neck, axis=1)
    far[~mid] = -1.0
    tip = Ps[int(np.argmax(far))]
    d = tip - neck
    d -= (d @ x) * x
    length = float(np.linalg.norm(d))
    if length <= 0:
        return None
    d /= length
    along = (tip - Ps) @ d
    near_tip = (along >= 0) & (along <= MUZZLE_BACK * length)
    ratio = float(np.ptp(w[near_tip]) / max(np.ptp(w), 1e-30)) if near_tip.sum() > 5 else 1.0
    info["muzzle_width_ratio"] = round(ratio, 4)
    if ratio >= MUZZLE_NARROW:
        return None  # a dome at the far end: a cranium, not a muzzle
    perp = np.cross(x, d)  # in-plane, perpendicular to the muzzle line
    offset = float(((Ps - neck) @ perp).mean())
    up = perp if offset > 0 else -perp
    info["cranium_offset"] = round(abs(offset) / length, 4)
    conf_f = float(np.clip((MUZZLE_NARROW - ratio) / DOME_MARGIN, 0.0, 1.0))  # the crown test's margin
    conf_u = float(np.clip(abs(offset) / (CRANIUM_FULL * length), 0.0, 1.0))
    return d, up, GEOMETRY_CONFIDENCE * min(conf_f, conf_u)


def _in_plane_options(x: np.ndarray, V: np.ndarray, F: np.ndarray) -> tuple[list, dict]:
    """The four in-plane candidate directions (±e1, ±e2) and how they were chosen.

    The surface's :func:`modelling_grid` rotates with the mesh; when it lies on the input axes
    (the symmetry normal within ``AXIS_SNAP_DEG`` and the grid within ``GRID_SNAP_DEG`` of
    input axes: an authored, axis-aligned file) the input axes themselves are used.
    """
    e1, e2, strength = modelling_grid(V, F, x)
    info = {"grid_strength": round(strength, 4)}
    axis = int(np.argmax(np.abs(x)))
    aligned = abs(x[axis]) >= np.cos(np.radians(AXIS_SNAP_DEG)) and max(
        abs(e1[k]) for k in range(3) if k != axis
    ) >= np.cos(np.radians(GRID_SNAP_DEG))
    if aligned:
        es = []
        for k in range(3):
            if k != axis:
                e = np.eye(3)[k] - x[k] * x
                es.append(e / np.linalg.norm(e))
        info["in_plane_axes"] = "input axes (the mesh is axis-aligned)"
    else:
        es = [e1, e2]
        info["in_plane_axes"] = "modelling grid of the surface normals"
    return [sgn * e for e in es for sgn in (1.0, -1.0)], {**info, "axis_aligned": bool(aligned)}


def _geometric_frame(
    V, F, P, Ps, x, options, up_v, fw_v, aligned, info
) -> tuple[np.ndarray, np.ndarray, float]:
    """Forward and up among the in-plane options from geometric cues, and a confidence in [0, 1]."""
    if up_v is None and fw_v is None and np.linalg.norm(_mean_normal(V, F)) <= OPEN_SHELL:  # not a mask
        scale = float(np.linalg.norm(np.ptp(V, 0)))
        creature = _muzzle_frame(V, F, Ps, x, scale, info)
        if creature is not None:
            fw_v, up_v, conf = creature
            if aligned:  # an authored file: its axes, when the muzzle line lies near them
                near = max(options, key=lambda o: float(o @ fw_v))
                if near @ fw_v > np.cos(np.radians(GRID_SNAP_DEG)):
                    fw_v = near
                    up_v = up_v - (up_v @ fw_v) * fw_v
                    up_v /= np.linalg.norm(up_v)
            info["forward_from"] = "muzzle (the mid-plane's far end from the neck cut)"
            info["up_from"] = "brain case above the neck–muzzle line"
            return fw_v, up_v, conf
    if up_v is not None:
        options = [d for d in options if abs(d @ up_v) < 0.5] or options
    conf_f = 1.0
    if fw_v is None:
        mean_n = _mean_normal(V, F)
        along = [float(mean_n @ d) for d in options]
        if max(along) > OPEN_SHELL:
            fw_v = options[int(np.argmax(along))]
            info["forward_from"] = "normals of an open shell"
            conf_f = GEOMETRY_CONFIDENCE
        else:
            rough = [_roughness(Ps, d, x) for d in options]
            fw_v = options[int(np.argmax(rough))]
            info["roughness"] = [round(r, 5) for r in rough]
            info["forward_from"] = "surface detail (depth-map roughness)"
            srt = sorted(rough)
            contrast = srt[-1] / srt[-2] if srt[-2] > 0 else 2.0
            conf_f = float(np.clip((contrast - 1.0) / ROUGH_CONTRAST_FULL, 0.0, 1.0)) * GEOMETRY_CONFIDENCE
    fw_v = fw_v - (fw_v @ x) * x
    fw_v /= np.linalg.norm(fw_v)
    conf_u = 1.0
    if up_v is None:
        up_v = np.cross(fw_v, x)
        conf_u = PRIOR_CONFIDENCE
        if aligned:  # files are rarely upside down: prefer the positive input axis
            a = int(np.argmax(np.abs(up_v)))
            if up_v[a] < 0:
                up_v = -up_v
            info["up_from"] = "positive input axis (prior)"
        else:
            info["up_from"] = "none (no cue)"
            conf_u = 0.0
        dome = _dome_end(Ps, up_v, x)
        shell = info.get("forward_from", "").startswith("normals")  # a face mask: no crown, use the nose
        bc = _boundary_centroid(V, F)
        if dome is not None and not shell:
            if dome < 0:
                up_v = -up_v
            info["up_from"] = "crown (dome) against neck or shoulders"
            conf_u = GEOMETRY_CONFIDENCE
        elif shell and (nose := _nose_bridge_side(P, up_v, fw_v, x)) is not None:
            if nose < 0:
                up_v = -up_v
            info["up_from"] = "nose bridge above the tip"
            conf_u = GEOMETRY_CONFIDENCE
        elif bc is not None:
            c = 0.5 * (V.min(0) + V.max(0))
            off_up = (bc - c) @ up_v
            off_fw = (bc - c) @ fw_v
            ext_up = np.ptp(P @ up_v)
            if abs(off_up) > 0.3 * ext_up and abs(off_up) > abs(off_fw):
                if off_up > 0:
                    up_v = -up_v
                info["up_from"] = "open neck boundary"
                conf_u = 0.5 * GEOMETRY_CONFIDENCE
    return fw_v, up_v, min(conf_f, conf_u)


def _views(x: np.ndarray, options: list, first: tuple) -> list:
    """Camera bases (rows right, up, toward the camera) for every (forward, up) pair, ``first`` first."""
    out = []
    pairs = [first] + [(f, u) for f in options for u in options if abs(f @ u) < 0.5]
    for f, u in pairs:
        u = u - (u @ f) * f
        u /= np.linalg.norm(u)
        out.append(np.stack([np.cross(u, f), u, f]))
    return out


def detect_frame(V: np.ndarray, F: np.ndarray, up=None, forward=None, seed: int = 0, detector: bool = True):
    """The head frame alone (see :func:`frame_and_detection`)."""
    return frame_and_detection(V, F, up, forward, seed, detector)[0]


def frame_and_detection(
    V: np.ndarray,
    F: np.ndarray,
    up=None,
    forward=None,
    seed: int = 0,
    detector: bool = True,
    draw: np.ndarray | None = None,
    convention: tuple | None = None,
) -> tuple:
    """Detect the head frame of a mesh, in any orientation and units.

    1. x = the normal of the bilateral symmetry plane, searched over all directions
       (:func:`symmetry_normal`).
    2. Four in-plane candidates: the input axes when the plane lies on one (authored files),
       else the surface's :func:`modelling_grid`. Geometric cues pick forward and up among them
       (open-shell normals or depth-map roughness; crown, nose bridge or neck boundary); a head cut
       at the neck whose far end is a muzzle takes the creature frame of :func:`_muzzle_frame`.
    3. Where the head is human-like, a face detector on rendered views (:mod:`facebones.face.detect`)
       overrides them: up and forward of the canonical face fitted to the detected landmarks,
       made perpendicular to x. Views are tried from the geometric guess on.
    4. Where no face is detected and the file format fixes its axes (``convention``: glTF's +Y up,
       +Z forward), up and forward are the format's, made perpendicular to x. Where the muzzle cue
       decided the frame with confidence ``FRAME_WARN`` or more, the format's axes are kept only when
       they agree with it (``CONFIRM_DEG``): a cue measured on this mesh turns with it, a format's
       axes do not.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (m, 3) int
        Triangles.
    up, forward : str or (3,) float, optional
        Overrides (``"y"``, ``"-z"``, ``"0,0.94,0.34"`` or a vector); each fixes that axis.
    seed : int
        Seed of the surface sampling.
    detector : bool
        Try the face detector (False: geometry only).
    draw : (m,) bool, optional
        Triangles the detector sees (e.g. without eyelashes: :func:`..topology.detector_faces`).
    convention : (up, forward), optional
        The file format's axes (:data:`facebones.formats.gltf.GLTF_AXES`), used only when no face is
        detected and neither ``up`` nor ``forward`` is given.

    Returns
    -------
    frame : Frame
    detection : FaceDetection or None
        The face the detector found (its 468 landmarks cast onto the mesh), if any.

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face.frame import detect_frame
    >>> t = np.linspace(0, np.pi, 20); p = np.linspace(0, 2 * np.pi, 40)
    >>> V = np.c_[(np.sin(t)[:, None] * np.cos(p)).ravel(), (np.cos(t)[:, None] + 0 * p).ravel(),
    ...           (1.3 * np.sin(t)[:, None] * np.sin(p)).ravel()]
    >>> F = np.array([[i * 40 + j, i * 40 + (j + 1) % 40, (i + 1) * 40 + j]
    ...               for i in range(19) for j in range(40)])
    >>> fr = detect_frame(V, F, up="y", forward="z")
    >>> fr.R.round(3).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    V = np.asarray(V, float)
    lo, hi = V.min(0), V.max(0)
    scale = float(np.linalg.norm(hi - lo))
    P, area = sample_surface(V, F, N_SAMPLES, seed)
    info: dict = {}
    up_v = parse_axis(up, "up") if up is not None else None
    fw_v = parse_axis(forward, "forward") if forward is not None else None
    if up_v is not None and fw_v is not None and abs(up_v @ fw_v) > 0.5:
        raise FacebonesError(f"up and forward must be different axes, got up={up!r}, forward={forward!r}")

    if up_v is not None and fw_v is not None:
        fw_v = fw_v - (fw_v @ up_v) * up_v
        fw_v /= np.linalg.norm(fw_v)
        x = np.cross(up_v, fw_v)
        info["symmetry"] = "given by --up/--forward"
        info["frame_from"] = "given"
        confidence = 1.0
        det = _detect(V, F, [np.stack([x, up_v, fw_v])], up, forward, fw_v, up_v, draw) if detector else None
    else:
        x, asym = symmetry_normal(P, scale)
        a = int(np.argmax(np.abs(x)))
        if abs(x[a]) >= np.cos(np.radians(AXIS_SNAP_DEG)):
            # an authored file: its axis, unless the plane is clearly off it
            ax = np.eye(3)[a] * np.sign(x[a])
            ax_asym = _asymmetry(P, cKDTree(P), ax, scale)
            if ax_asym <= AXIS_PRIOR * asym:
                x, asym = ax, ax_asym
        for g in (up_v, fw_v):
            if g is not None:
                x = x - (x @ g) * g
        x /= np.linalg.norm(x)
        info["asymmetry"] = round(asym, 5)
        options, oinfo = _in_plane_options(x, V, F)
        info.update(oinfo)
        Ps, _ = sample_surface(V, F, N_ROUGH_SAMPLES, seed + 1)
        fw_g, up_g, confidence = _geometric_frame(
            V, F, P, Ps, x, options, up_v, fw_v, oinfo["axis_aligned"], info
        )
        fw_v, up_v = fw_g, up_g
        info["frame_from"] = "geometry"
        det = None
        if detector:
            det = _detect(V, F, _views(x, options, (fw_g, up_g)), up, forward, fw_g, up_g, draw)
        if (
            det is not None
            and oinfo["axis_aligned"]
            and min(det.forward @ fw_g, det.up @ up_g) > np.cos(np.radians(DETECT_SNAP_DEG))
        ):
            info["frame_from"] = "geometry, confirmed by the detector"
            info["detector_score"] = round(float(det.score), 4)
            confidence = float(det.score)
        elif det is not None:
            f = det.forward - (det.forward @ x) * x
            f /= np.linalg.norm(f)
            u = det.up - (det.up @ x) * x - (det.up @ f) * f
            fw_v, up_v = f, u / np.linalg.norm(u)
            info["frame_from"] = "detector"
            info["detector_score"] = round(float(det.score), 4)
            confidence = float(det.score)
        elif convention is not None and up is None and forward is None:
            u, f = (parse_axis(a, n) for a, n in zip(convention, ("up", "forward"), strict=True))
            f = f - (f @ x) * x
            u = u - (u @ x) * x
            if min(np.linalg.norm(f), np.linalg.norm(u)) > CONVENTION_MIN:
                f, u = f / np.linalg.norm(f), u / np.linalg.norm(u)
                axes = f"the file's axes (up {convention[0]}, forward {convention[1]})"
                muzzle = info.get("forward_from", "").startswith("muzzle") and confidence >= FRAME_WARN
                if muzzle and min(f @ fw_v, u @ up_v) > np.cos(np.radians(CONFIRM_DEG)):
                    # the mesh's own cue picks the format's axes among the four in-plane directions
                    fw_v, up_v = f, u
                    info["frame_from"] = f"{axes}, confirmed by the muzzle cue"
                elif not muzzle:  # a confident muzzle cue of this mesh beats a format's rule
                    fw_v, up_v = f, u
                    info["frame_from"] = axes
                    info["up_from"] = info["forward_from"] = "the file format's convention"
                    confidence = max(CONVENTION_CONFIDENCE, min(confidence, FRAME_WARN))
    up_v = up_v - (up_v @ fw_v) * fw_v
    up_v /= np.linalg.norm(up_v)
    x = np.cross(up_v, fw_v)
    R = np.stack([x, up_v, fw_v])
    if det is not None and det.view[2] @ fw_v < np.cos(np.radians(FRONTAL_DEG)):
        # the landmarks of a view seen at an angle are less exact: look again from the front
        again = _detect(V, F, [R], None, None, fw_v, up_v, draw)
        if again is not None:
            det = again
    # the box of the vertices the faces use (not of the random samples: a mirrored input must give
    # the mirrored box exactly; stray unreferenced vertices do not count)
    Vf = V[np.unique(F)] @ R.T
    lo_f, hi_f = Vf.min(0), Vf.max(0)
    origin = 0.5 * (lo_f + hi_f) @ R
    size = float(np.linalg.norm(hi_f - lo_f))
    Pf = P @ R.T
    kind = _kind(Pf - 0.5 * (lo_f + hi_f))
    height = float(hi_f[1] - lo_f[1])
    info["units_guess"] = _units(height)
    info["up"] = np.round(up_v, 4).tolist()
    info["forward"] = np.round(fw_v, 4).tolist()
    info["confidence"] = round(float(confidence), 4)
    frame = Frame(R=R, origin=origin, size=size, kind=kind, info=info, confidence=float(confidence))
    return frame, det


def _detect(V, F, views, up, forward, fw_g, up_g, draw=None):
    """The face detector on ``views``, keeping the user's axes; None when no face (or no detector)."""
    try:
        from .detect import detect_face
    except ImportError:  # pragma: no cover - the runtime is a dependency; a broken install still rigs
        return None
    det = detect_face(V, F, views, faces_mask=draw)
    if det is None:
        return None
    if forward is not None and det.forward @ fw_g < 0.5:
        return None
    if up is not None and det.up @ up_g < 0.5:
        return None
    return det


def _units(height: float) -> str:
    for lo, hi, name in ((0.1, 0.6, "m"), (10, 60, "cm"), (100, 600, "mm")):
        if lo <= height <= hi:
            return name
    return "arbitrary"


def _kind(Pf: np.ndarray) -> str:
    """Whole head, bust or face mask, from surface samples in the frame (centred)."""
    x, y, z = Pf.T
    w = np.ptp(x)
    h0, h1 = y.min(), y.max()
    H = h1 - h0
    bins = np.linspace(h0, h1, 13)
    widths = []
    spreads = []
    for a, b in zip(bins[:-1], bins[1:], strict=True):
        m = (y >= a) & (y < b)
        widths.append(np.ptp(x[m]) if m.sum() > 5 else 0.0)
        mid = m & (np.abs(x) < 0.08 * w)
        if mid.sum() > 5:
            spreads.append(np.ptp(z[mid]))
    depth = np.ptp(z)
    spread = float(np.median(spreads)) / depth if spreads and depth > 0 else 1.0
    if spread < 0.35:
        return "mask"
    widths = np.asarray(widths)
    upper = widths[len(widths) // 2 :].max()
    lower = widths[: len(widths) // 4].max()
    if lower > BUST_RATIO * upper and H > 0:
        return "bust"
    return "head"
