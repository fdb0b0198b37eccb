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

``--up`` / ``--forward`` override any of it. Timings (ICT head, 26.7k vertices): 4k surface
samples, 3 axis candidates + 24 refinements, ≈ 40 ms.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .errors import FacebonesError
from .topology import boundary_edges

AXES = {"x": 0, "y": 1, "z": 2}
N_SAMPLES = 4000
N_ROUGH_SAMPLES = 20000
DEPTH_MAP_RES = 40
DOME_NEAR, DOME_FAR = 0.02, 0.12  # slabs (share of the height) for the crown test
DOME_MARGIN = 0.2  # the two ends' width ratios must differ this much to decide up by the crown
BRIDGE_SPAN = 0.12  # profile window either side of the nose tip, share of the height
BRIDGE_MARGIN = 0.02  # share of the depth by which the bridge side must stay more forward
OPEN_SHELL = 0.25  # |mean normal| along the depth axis above which the mesh is a one-sided shell (mask)
BUST_RATIO = 1.6  # shoulders at least this much wider than the head
SYMMETRY_REFINE_DEG = (8.0, 4.0, 2.0, 1.0)
AXIS_PRIOR = 1.1  # x stays the width axis unless another axis is >10% more symmetric
MAX_TILT_DEG = 35.0  # the symmetry normal is searched within this cone of the chosen axis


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
    """

    R: np.ndarray
    origin: np.ndarray
    size: float
    kind: str = "head"
    info: dict = field(default_factory=dict)

    def to_frame(self, V: np.ndarray) -> np.ndarray:
        """Input coordinates (n, 3) → head-frame coordinates (n, 3)."""
        return (np.asarray(V, float) - self.origin) @ self.R.T

    def from_frame(self, P: np.ndarray) -> np.ndarray:
        """Head-frame coordinates (n, 3) → input coordinates (n, 3)."""
        return np.asarray(P, float) @ self.R + self.origin

    def dir_from_frame(self, D: np.ndarray) -> np.ndarray:
        """Directions (n, 3) in the head frame → input coordinates."""
        return np.asarray(D, float) @ self.R


def parse_axis(text: str, param: str) -> np.ndarray:
    """Parse an axis like ``y``, ``+z`` or ``-y`` into a unit vector (3,)."""
    t = str(text).strip().lower()
    sign = -1.0 if t.startswith("-") else 1.0
    t = t.lstrip("+-")
    if t not in AXES:
        raise FacebonesError(f"{param} must be one of x, y, z, -x, -y, -z, got {text!r}")
    v = np.zeros(3)
    v[AXES[t]] = sign
    return v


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


def _symmetry_normal(P: np.ndarray, scale: float) -> tuple[np.ndarray, float, list[float]]:
    tree = cKDTree(P)
    scores = [_asymmetry(P, tree, np.eye(3)[a], scale) for a in range(3)]
    a = int(np.argmin(scores))
    if scores[0] <= AXIS_PRIOR * scores[a]:
        a = 0  # ambiguous: x is the width axis by the usual convention
    best = np.eye(3)[a]
    start = best.copy()
    best_s = scores[a]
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
                if cand @ start < np.cos(np.radians(MAX_TILT_DEG)):
                    continue
                s = _asymmetry(P, tree, cand, scale)
                if s < best_s - 1e-12:
                    best, best_s, improved = cand, s, True
    return best, best_s, scores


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


def detect_frame(
    V: np.ndarray,
    F: np.ndarray,
    up: str | None = None,
    forward: str | None = None,
    seed: int = 0,
) -> Frame:
    """Detect the head frame of a mesh.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (m, 3) int
        Triangles.
    up, forward : str, optional
        Overrides such as ``"y"`` or ``"-z"``; each fixes that axis instead of detecting it.
    seed : int
        Seed of the surface sampling.

    Returns
    -------
    Frame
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
        x = np.cross(up_v, fw_v)
        info["symmetry"] = "given by --up/--forward"
    else:
        x, asym, axis_scores = _symmetry_normal(P, scale)
        if up_v is not None:
            x = x - (x @ up_v) * up_v
        if fw_v is not None:
            x = x - (x @ fw_v) * fw_v
        x /= np.linalg.norm(x)
        info["asymmetry"] = round(asym, 5)
        info["axis_asymmetry"] = [round(s, 5) for s in axis_scores]
    # In-plane candidate directions from the coordinate axes, least aligned with x first.
    order = np.argsort(np.abs(x))[:2]
    cands = []
    for a in order:
        e = np.eye(3)[a]
        e = e - (e @ x) * x
        if np.linalg.norm(e) > 1e-6:
            cands.append((int(a), e / np.linalg.norm(e)))
    if fw_v is None:
        options = [(a, sgn * e) for a, e in cands for sgn in (1.0, -1.0)]
        if up_v is not None:
            options = [(a, d) for a, d in options if abs(d @ up_v) < 0.5]
        mean_n = _mean_normal(V, F)
        along = [float(mean_n @ d) for _, d in options]
        if max(along) > OPEN_SHELL:
            fw_v = options[int(np.argmax(along))][1]
            info["forward_from"] = "normals of an open shell"
        else:
            Ps, _ = sample_surface(V, F, N_ROUGH_SAMPLES, seed + 1)
            rough = [_roughness(Ps, d, x) for _, d in options]
            fw_v = options[int(np.argmax(rough))][1]
            info["roughness"] = [round(r, 5) for r in rough]
            info["forward_from"] = "surface detail (depth-map roughness)"
    fw_v = fw_v - (fw_v @ x) * x
    fw_v /= np.linalg.norm(fw_v)
    if up_v is None:
        up_v = np.cross(fw_v, x)
        # prefer the positive input axis; an open neck at one end overrides the prior
        a = int(np.argmax(np.abs(up_v)))
        if up_v[a] < 0:
            up_v = -up_v
        dome = _dome_end(P, up_v, x)
        shell = info.get("forward_from", "").startswith("normals")  # a face mask: no crown, use the nose
        bc = _boundary_centroid(V, F)
        if dome is not None and not shell:
            if dome < 0:
                up_v = -up_v
            info["up_from"] = "crown (dome) against neck or shoulders"
        elif shell and (nose := _nose_bridge_side(P, up_v, fw_v, x)) is not None:
            if nose < 0:
                up_v = -up_v
            info["up_from"] = "nose bridge above the tip"
        elif bc is not None:
            c = 0.5 * (lo + hi)
            off_up = (bc - c) @ up_v
            off_fw = (bc - c) @ fw_v
            ext_up = np.ptp(P @ up_v)
            if abs(off_up) > 0.3 * ext_up and abs(off_up) > abs(off_fw) and off_up > 0:
                up_v = -up_v
                info["up_from"] = "open neck boundary"
    up_v = up_v - (up_v @ fw_v) * fw_v
    up_v /= np.linalg.norm(up_v)
    x = np.cross(up_v, fw_v)
    R = np.stack([x, up_v, fw_v])
    Pf = P @ R.T
    lo_f, hi_f = Pf.min(0), Pf.max(0)
    origin = 0.5 * (lo_f + hi_f) @ R
    size = float(np.linalg.norm(hi_f - lo_f))
    kind = _kind(Pf - 0.5 * (lo_f + hi_f))
    height = float(hi_f[1] - lo_f[1])
    info["units_guess"] = _units(height)
    info["up"] = np.round(up_v, 4).tolist()
    info["forward"] = np.round(fw_v, 4).tolist()
    return Frame(R=R, origin=origin, size=size, kind=kind, info=info)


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
