"""Stage 5: smooth skinning weights by diffusion along the surface.

Every bone owns a seed patch of surface vertices (its k-means group, restricted to the
surface-connected piece around its centroid; the head bone the back of the head, the neck
bone the neck). Its weight field is one implicit heat step from the patch's indicator s_b:

    (M + t L) u_b = M s_b,

with L the cotangent Laplacian (clamped to non-negative weights, see ``cotan_laplacian``)
and M the lumped mass matrix; it works on non-manifold meshes, holes, islands and
zero-area faces. Because heat flows along the
surface, the upper lip does not take weight from a bone on the lower lip across the mouth
slit, and the lids stay apart. Weights are u normalised per vertex, faded to the 4 largest
continuously across the surface (a weight at the 5th largest is 0, ``taper_to_top``: no bone
steps its weight, nor the jaw side its share, between neighbours) and renormalised (w ≥ 0, Σ w = 1).
Islands that no seed reaches take the weights of the nearest reached vertex.

Notes (ICT skin, 15.8k welded vertices, 22 seeded bones, this 2-core machine):
robust_laplacian.mesh_laplacian 0.15 s, its matrix factorised by SuperLU 0.14-0.25 s and
solved for 25 right-hand sides in one call 0.24 s (0.12 s column by column) — 0.5 s in all.
Our clamped cotangent Laplacian: 0.04 s to build, 0.09 s to factorise (symmetric mode,
MMD on A+Aᵀ; COLAMD fills 40% more), 0.05 s for 22 column solves. float32 saves nothing.
The lip-side heat step (``lip_sides``) factorised the whole skin a second time (0.07 s); on the skin
within ``SIDE_REACH`` lip heights of the lips it costs 0.02 s, with the same sides (and rigs, bit for
bit) on every public head (ICT weights stage 0.280 → 0.24 s, `bench/bench_stages.py`).
Rejected: Euclidean Gaussian falloff (paper-literal; lips and lids bleed).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from .constants import MAX_INFLUENCES, WEIGHT_CLIP
from .face.landmarks import SLIT_AT_LIPS, SLIT_SAMPLES, local_faces, mouth_corner, mouth_slit_curve
from .topology import vertex_areas

REGULARISE = 1e-8  # relative diagonal shift keeping unreferenced vertices non-singular
MAX_COT = 1e3  # cap on a half-cotangent weight (sliver and zero-area triangles)


def cotan_laplacian(V: np.ndarray, F: np.ndarray) -> tuple[sp.csc_matrix, sp.csc_matrix]:
    """Cotangent Laplacian with clamped (non-negative) edge weights, and the lumped mass matrix.

    L_ij = −½ Σ max(cot α, 0) over the angles α opposite edge ij, L_ii = −Σ_j L_ij;
    M_ii = one third of the area of the faces around i. Clamping makes L an M-matrix, so the
    diffusion obeys the maximum principle (weights stay ≥ 0) on obtuse, sliver and zero-area
    triangles; non-manifold edges simply add up, holes and islands need nothing special.

    Returns
    -------
    L : (n, n) sparse, M : (n, n) sparse diagonal
    """
    n = len(V)
    rows, cols, vals = [], [], []
    for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        u = V[F[:, b]] - V[F[:, a]]
        v = V[F[:, c]] - V[F[:, a]]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        cot = (u * v).sum(1) / np.maximum(cross, 1e-300)
        w = np.clip(0.5 * cot, 0.0, MAX_COT)
        rows += [F[:, b], F[:, c]]
        cols += [F[:, c], F[:, b]]
        vals += [w, w]
    Wm = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    L = sp.diags(np.asarray(Wm.sum(1)).ravel()) - Wm
    M = sp.diags(vertex_areas(V, F))
    return L.tocsc(), M.tocsc()


class SurfaceDiffusion:
    """Prefactored screened-Poisson diffusion ``(M + t L) u = M s`` on a triangle mesh.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    t : float
        Diffusion time (squared length of the falloff).

    The Laplacian is :func:`cotan_laplacian` (clamped cotangent weights: fast, maximum
    principle); robust-laplacian's intrinsic-Delaunay one was 3× slower to build and to solve
    here and is only a test reference now (``tests/test_invariants.py``).
    """

    def __init__(self, V: np.ndarray, F: np.ndarray, t: float):
        V = np.asarray(V, float)
        F = np.asarray(F, np.int64)
        L, M = cotan_laplacian(V, F)
        self.L = L.tocsc()
        self.M = M.tocsc()
        diag = self.M.diagonal()
        eps = REGULARISE * (diag.mean() if diag.size else 1.0)
        A = (self.M + t * self.L + eps * sp.identity(len(V), format="csc")).tocsc()
        # symmetric mode: SuperLU keeps the minimum-degree ordering of A + Aᵀ and pivots on the diagonal
        self._lu = spla.splu(
            A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        )

    def solve(self, S: np.ndarray) -> np.ndarray:
        """Diffuse source columns S (n, b) → (n, b); all-zero columns are skipped."""
        S = np.asarray(S, float)
        out = np.zeros_like(S)
        rhs = self.M @ S
        for j in range(S.shape[1]):  # one column at a time: SuperLU's multi-RHS path is 2× slower here
            if S[:, j].any():
                out[:, j] = self._lu.solve(np.ascontiguousarray(rhs[:, j]))
        return out


def diffusion_weights(V: np.ndarray, F: np.ndarray, seeds: list[np.ndarray], t: float) -> np.ndarray:
    """One-shot: dense per-bone weights W (n, b), rows normalised, rows unreached left 0.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    seeds : list of b index arrays
        Seed vertices of each bone (may be empty).
    t : float
        Diffusion time.
    """
    n, b = len(V), len(seeds)
    S = np.zeros((n, b))
    for j, idx in enumerate(seeds):
        S[np.asarray(idx, np.int64), j] = 1.0
    U = SurfaceDiffusion(V, F, t).solve(S)
    U = np.clip(U, 0.0, None)
    # Seeds are sources, not constraints: forcing seed vertices to weight 1 (tried first) left a
    # one-edge step wherever two seed patches touch (face mask against the back of the head),
    # which shows as a crease across the forehead when the brows move.
    tot = U.sum(1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        W = np.where(tot > 1e-300, U / tot, 0.0)
    return W


def fill_unreached(
    V: np.ndarray, W: np.ndarray, reached: np.ndarray, rows: np.ndarray | None = None
) -> np.ndarray:
    """Rows of W (n, b) with ``~reached`` (or the boolean ``rows`` given) take the row of the
    nearest reached vertex."""
    W = W.copy()
    rows = ~reached if rows is None else rows & ~reached
    if not rows.any() or not reached.any():
        return W
    tree = cKDTree(V[reached])
    _, nn = tree.query(V[rows], k=1)
    W[rows] = W[np.flatnonzero(reached)[nn]]
    return W


def fade_to_cut(w: np.ndarray, cut: np.ndarray) -> np.ndarray:
    """The fade of :func:`taper_to_top`: w (1 − (cut / w)²) where w > cut, else 0 (broadcasting)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(w > cut, w - cut * cut / w, 0.0)


def taper_to_top(W: np.ndarray, k: int = MAX_INFLUENCES) -> np.ndarray:
    """Rows of W faded to their k largest weights continuously: w → w (1 − (c / w)²), c the row's
    (k+1)-th largest weight, clipped at 0 and renormalised.

    A hard cut to the k largest weights is discontinuous: where a bone's weight passes another's
    at rank k between two neighbouring vertices, one keeps it and the other drops it, a step of
    that whole weight across one edge (on Lee Perry-Smith's ala, 6-8 % of the lip-corner bone, the
    4th and 5th influences there within 0.001: the lip corner puller turned those triangles over).
    Here a weight at the cut is 0, so a bone enters or leaves the top k at weight 0 and the result
    is continuous in W; a weight twice the cut keeps 3/4 of itself, ten times 99 %, so the dominant
    influences keep their share (subtracting c itself, the other continuous choice, sharpened the
    rows and cost the mouth shapes of ICT 0.2-0.7 % of rigid capacity). It takes values only, so it
    commutes with any permutation of the bones (mirrored weights stay mirrored). Rows with at most k
    non-zero weights come back unchanged; a row the fade empties (k+1 equal largest weights) is
    kept as it is.

    Parameters
    ----------
    W : (n, b) float
        ≥ 0.
    k : int

    Returns
    -------
    (n, b) float
        ≥ 0, at most k non-zero weights per row but for tied rows, rows summing to 1 (rows of W
        summing to 0 stay 0).
    """
    W = np.asarray(W, float)
    if W.shape[1] <= k:
        return W.copy()
    cut = -np.partition(-W, k, axis=1)[:, k : k + 1]
    T = fade_to_cut(W, cut)
    tot = T.sum(1, keepdims=True)
    T = np.where(tot > 0, T, W)
    tot = T.sum(1, keepdims=True)
    return np.where(tot > 0, T / np.where(tot > 0, tot, 1.0), T)


def top_influences(W: np.ndarray, k: int = MAX_INFLUENCES) -> tuple[np.ndarray, np.ndarray]:
    """Keep the k largest weights per row and renormalise.

    Parameters
    ----------
    W : (n, b) float, rows summing to 1
    k : int

    Returns
    -------
    joints : (n, k) int
        Bone indices, largest weight first; unused slots are 0.
    weights : (n, k) float
        ≥ 0, rows sum to 1; unused slots are 0.
    """
    n, b = W.shape
    kk = min(k, b)
    idx = np.argsort(-W, axis=1)[:, :kk]
    w = np.take_along_axis(W, idx, axis=1)
    w = np.where(w >= WEIGHT_CLIP, w, 0.0)
    w[:, 0] = np.where(w.sum(1) > 0, w[:, 0], 1.0)
    w = w / w.sum(1, keepdims=True)
    idx = np.where(w > 0, idx, 0)
    joints = np.zeros((n, k), np.int64)
    weights = np.zeros((n, k))
    joints[:, :kk] = idx
    weights[:, :kk] = w
    return joints, weights


def dense_from_top(joints: np.ndarray, weights: np.ndarray, b: int) -> np.ndarray:
    """(n, k) influences → dense W (n, b)."""
    n = len(joints)
    W = np.zeros((n, b))
    np.add.at(W, (np.repeat(np.arange(n), joints.shape[1]), joints.ravel()), weights.ravel())
    return W


# ----------------------------------------------------------------------------- the rig's skin

TIE_TOL = 1e-12  # squared-distance difference (share of the face extent²) that counts as a tie
DIFFUSION_SPREAD = 0.6  # falloff length of a facial bone's weights, share of the bone spacing
MOUTH_SEED_DIST = 0.03  # skin this close (share of the face height) to teeth/gums follows them


def skin_weights(pa, groups, feats, sk, facial_order: np.ndarray, C: np.ndarray, kind: str):
    """Weights of every welded vertex: diffusion from the bones' seed patches, rigid inner parts.

    Seeds: the back and upper-middle groups → head; the lower-middle group and the front below
    the chin line → neck; a bust's body → root; the surface-connected core of each k-means
    group → its facial bone; skin next to the lower/upper teeth and gums → jaw/head. Then
    :func:`diffusion_weights` on the skin, eyeballs rigid to their eye bones (a bare eyeball
    split between its two lid bones, children of the eye bone), lower teeth and
    tongue to the jaw, upper teeth to the head, lid weights around each eye with lids, and the
    ``MAX_INFLUENCES`` largest kept, continuously (:func:`taper_to_top`, :func:`top_influences`).

    Returns
    -------
    joints, weights : (u, MAX_INFLUENCES) int, float
        Per welded vertex.
    facial_group : (u,) int
        k-means group of each face-mask vertex, −1 elsewhere.
    """
    from . import topology as tp
    from .face.eyes import aperture_weights, lid_weights

    U, Fw, role = pa.U, pa.Fw, pa.role
    skin_mask = role == tp.SKIN
    skin, Fs = pa.skin, pa.skin_faces
    face_idx = feats.face_idx
    b = len(sk.names)
    seeds = [np.zeros(0, np.int64) for _ in range(b)]
    if "root" in sk.names:
        seeds[sk.index("root")] = np.flatnonzero(groups.body)
    neck_seed = np.flatnonzero(groups.middle == 0)
    if kind != "mask":
        front = groups.head_idx[groups.depth[groups.head_idx] == 2]
        neck_seed = np.union1d(neck_seed, front[U[front, 1] < feats.y_chin])
    seeds[sk.index("neck")] = neck_seed
    seeds[sk.index("head")] = np.union1d(
        np.flatnonzero(groups.depth == 0), np.flatnonzero(groups.middle == 1)
    )
    mouth_parts, mouth_upper = feats.mouth_parts, feats.mouth_upper
    if len(mouth_parts):
        near_lo, near_up = _skin_near(U, skin, mouth_parts, mouth_upper, MOUTH_SEED_DIST * feats.h_face)
        seeds[sk.index("jaw")] = near_lo
        seeds[sk.index("head")] = np.union1d(seeds[sk.index("head")], near_up)
    labels_face = _nearest_centre(U[face_idx], C)
    tied = _tied_centre(U[face_idx], C, labels_face)
    outer = np.zeros(len(U), bool)
    outer[feats.fit_idx] = True
    for j in range(len(C)):
        lab = np.where(tied == j, j, labels_face)
        seeds[facial_order[j]] = _seed_patch(lab, face_idx, C[j], U, Fw, j, outer)
    lips = lip_regions(U, Fs, skin, feats)
    if lips is not None:  # no bone seeds on the far lip: heat starts on its own side of the slit
        low = lower_bones(sk)
        ls, lrows, lside = lips
        far = [lrows[(ls > 0.5) & (lside > 0)], lrows[(ls > 0.5) & (lside < 0)]]  # upper lip, lower lip
        seeds = [np.setdiff1d(sd, far[0] if low[j] else far[1]) for j, sd in enumerate(seeds)]
    W = diffusion_weights(U, Fs, seeds, (DIFFUSION_SPREAD * _bone_spacing(C)) ** 2)
    reached = skin_mask & (W.sum(1) > 0)
    other = ~(skin_mask | (role == tp.EYE_L) | (role == tp.EYE_R) | (role == tp.MOUTH))
    W = fill_unreached(U, W, reached | ~(other | skin_mask))
    W = seal_lips(W, lips, sk)
    for rl, name in ((tp.EYE_L, "eye_L"), (tp.EYE_R, "eye_R"), (tp.BROW_L, "brow_L"), (tp.BROW_R, "brow_R")):
        m = role == rl
        if m.any() and name in sk.names:  # eyeballs and separate brow parts: rigid to their bones
            W[m] = 0.0
            W[m, sk.index(name)] = 1.0
    if len(mouth_parts):
        W[mouth_parts] = 0.0
        W[mouth_parts, sk.index("head")] = mouth_upper[mouth_parts]
        W[mouth_parts, sk.index("jaw")] = ~mouth_upper[mouth_parts]
    lid_w = {}  # both eyes' lids at once, so the result does not depend on which side comes first
    for side, (phi_u, phi_l) in feats.lids.items():
        c, rad = feats.lid_eyes[side]
        wu, wl = lid_weights(U[skin], c, rad, 0.5 * (phi_u + phi_l))
        lid_w[f"lid_upper_{side}"], lid_w[f"lid_lower_{side}"] = wu, wl
    for side, (y_lo, y_hi) in feats.apertures.items():  # a bare eyeball: its two halves are its lids
        ball = np.flatnonzero(role == (tp.EYE_L if side == "L" else tp.EYE_R))
        wu = aperture_weights(U[ball, 1], y_lo, y_hi)
        W[ball] = 0.0
        W[ball, sk.index(f"lid_upper_{side}")] = wu
        W[ball, sk.index(f"lid_lower_{side}")] = 1.0 - wu
    if lid_w:
        total = sum(lid_w.values())
        scale = 1.0 / np.maximum(total, 1.0)  # overlapping falloffs share at most the whole vertex
        W[skin] *= (1.0 - total * scale)[:, None]
        for name, w in lid_w.items():
            W[skin, sk.index(name)] += w * scale
    if other.any() and lid_w:
        # parts that sit on the skin (separate lash, tear-line and occlusion meshes) follow the skin
        # under them, lids included: the lid weights come after the first fill
        W = fill_unreached(U, W, skin_mask, rows=other)
    empty = W.sum(1) <= 0
    if empty.any():
        W[empty, sk.index("head")] = 1.0
    joints, weights = top_influences(taper_to_top(W, MAX_INFLUENCES), MAX_INFLUENCES)
    facial_group = np.full(len(U), -1, np.int64)
    facial_group[face_idx] = labels_face
    return joints, weights, facial_group


def _seed_patch(
    labels_face: np.ndarray, face_idx: np.ndarray, centre: np.ndarray, U: np.ndarray, Fw, j: int, outer=None
):
    """Vertices of k-means group j that are surface-connected to the one nearest its centroid (and, for
    a mid-line bone, to that vertex's mirror twin)."""
    from .topology import components

    members = face_idx[labels_face == j]
    if len(members) <= 1:
        return members
    inside = np.zeros(len(U), bool)
    inside[members] = True
    sub = Fw[inside[Fw].all(1)]
    if len(sub) == 0:
        return members[[int(np.argmin(((U[members] - centre) ** 2).sum(1)))]]
    comp = components(len(U), sub)
    # the patch around the group's outer-skin vertex nearest the centroid (a centroid between the
    # chin and the mouth socket may be nearer a vertex inside the mouth)
    pool = members[outer[members]] if outer is not None and outer[members].any() else members
    nearest = pool[int(np.argmin(((U[pool] - centre) ** 2).sum(1)))]
    keep = [comp[nearest]]
    if centre[0] == 0.0:
        # a mid-line bone (its centre on the symmetry plane) whose group falls apart in a left and a
        # right piece: both pieces, as the mirror-symmetric k-means made them (the nearest of two
        # mirror twins is decided by the vertex order or by the frame's rounding, not by the face)
        twin = pool[int(np.argmin(((U[pool] - U[nearest] * [-1.0, 1.0, 1.0]) ** 2).sum(1)))]
        keep.append(comp[twin])
    return members[np.isin(comp[members], keep)]


def _skin_near(U: np.ndarray, skin: np.ndarray, mouth: np.ndarray, upper: np.ndarray, dist: float):
    """Skin vertices within ``dist`` of the lower and of the upper mouth parts (neither if both)."""
    out = []
    for sel in (~upper[mouth], upper[mouth]):
        pts = U[mouth[sel]]
        if len(pts) == 0:
            out.append(np.zeros(0, np.int64))
            continue
        d, _ = cKDTree(pts).query(U[skin], distance_upper_bound=dist)
        out.append(skin[np.isfinite(d)])
    lo, up = out
    both = np.intersect1d(lo, up)
    return np.setdiff1d(lo, both), np.setdiff1d(up, both)


def _tied_centre(X: np.ndarray, C: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """For each point, a second centre exactly as near as its nearest one (a mirror pair seen from
    the mid-plane), else −1: such points seed both bones, so the seeds stay mirror-symmetric."""
    d2 = ((X[:, None, :] - C[None]) ** 2).sum(2)
    best = d2[np.arange(len(X)), labels]
    d2[np.arange(len(X)), labels] = np.inf
    second = np.argmin(d2, axis=1)
    tol = TIE_TOL * float(np.ptp(X, axis=0).max()) ** 2
    return np.where(d2[np.arange(len(X)), second] - best <= tol, second, -1)


def _nearest_centre(X: np.ndarray, C: np.ndarray) -> np.ndarray:
    from scipy.cluster.vq import vq

    return vq(X, C, check_finite=False)[0].astype(np.int64)


def _bone_spacing(C: np.ndarray) -> float:
    """Median distance from each facial bone to its nearest neighbour."""
    if len(C) < 2:
        return float(np.ptp(C, axis=0).max()) or 1.0
    D = np.linalg.norm(C[:, None] - C[None], axis=2)
    np.fill_diagonal(D, np.inf)
    return float(np.median(D.min(1)))


# ----------------------------------------------------------------------------- lip seal

SEAL_FULL, SEAL_END = 0.7, 1.0  # the seal is whole up to this share of the corner's |x|, gone at that
SEAL_DEPTH = 0.35  # vertices deeper than this share of the mouth width behind the lips' front: no seal


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def lip_seal_strength(U: np.ndarray, idx: np.ndarray, feats, F: np.ndarray | None = None):
    """Per vertex of ``idx``: seal strength in [0, 1], height above the slit curve, lip height there.

    Strength is 1 between the corners and fades smoothly to 0 toward the corners (where the lips
    meet and a vertex may blend both) and behind the lips' front (mouth interior). It does not fade
    with the height above or below the slit: skin below the lower lip lies on the mandible, skin
    above the upper lip on the maxilla. A seal that faded one lip height past the vermilion let the
    heat that crossed a closed mouth come back below the lower lip (the low-poly Suzanne: 23-29 %
    of the upper-lip bone on the chin, none on the lower lip above it), so the jaw-side share grew
    upward there and the jaw drop folded the skin between (a jaw drop moves a vertex by its jaw-side
    share times the jaw's motion, so a share that grows upward folds the skin). Depends on
    |x| only. With ``F`` (triangles of ``U``) the slit curve follows the outer skin's surface
    (:func:`.face.landmarks.mouth_slit_curve`), not only its vertices.
    """
    corner = mouth_corner(feats)
    X = U[feats.fit_idx]
    xs, ys = mouth_slit_curve(X, feats, None if F is None else local_faces(F, feats.fit_idx, len(U)))
    P = U[idx]
    ax = np.abs(P[:, 0])
    y_s = np.interp(ax, xs, ys)
    dy = P[:, 1] - y_s
    side = np.where(dy >= 0, 1.0, -1.0)
    a = feats.anchors or {}
    D = float(feats.nose[1] - feats.y_chin)
    h_up = max(float(a["lip_upper"][1]) - float(feats.y_mouth), 0.05 * D) if "lip_upper" in a else 0.12 * D
    h_lo = max(float(feats.y_mouth) - float(a["lip_lower"][1]), 0.05 * D) if "lip_lower" in a else 0.12 * D
    h = np.where(side > 0, h_up, h_lo)
    fx = 1.0 - _smoothstep((ax / corner - SEAL_FULL) / (SEAL_END - SEAL_FULL))
    # depth: the lips' front at this |x| (largest z of the outer skin near the slit there)
    near = np.abs(X[:, 1] - np.interp(np.abs(X[:, 0]), xs, ys)) < max(h_up, h_lo)
    xb = np.linspace(0.0, SEAL_END * corner, SLIT_SAMPLES + 1)
    zf = np.full(len(xb) - 1, -np.inf)
    sel = near & (np.abs(X[:, 0]) < xb[-1])
    np.maximum.at(zf, np.clip(np.searchsorted(xb, np.abs(X[sel, 0])) - 1, 0, len(zf) - 1), X[sel, 2])
    if np.isfinite(zf).any():
        ok = np.isfinite(zf)
        zf = np.interp(np.arange(len(zf)), np.flatnonzero(ok), zf[ok])
        z_front = np.interp(ax, 0.5 * (xb[1:] + xb[:-1]), zf)
        depth = SEAL_DEPTH * 2 * corner
        fz = 1.0 - _smoothstep((z_front - P[:, 2]) / depth - 1.0)
    else:
        fz = np.zeros(len(idx))
    return fx * fz, dy, h


def lower_bones(sk) -> np.ndarray:
    """(b,) bool: the jaw and the bones parented to it (the lower lip's side of the mouth)."""
    b = len(sk.names)
    if "jaw" not in sk.names:
        return np.zeros(b, bool)
    jaw = sk.index("jaw")
    return np.array([j == jaw or sk.parents[j] == jaw for j in range(b)])


SIDE_SEED = 0.35  # side seeds: lip vertices more than this share of the lip height off the slit curve
#: The side step runs on the skin within this many lip heights of the lips: its heat (time h², one
#: lip height h) is down to e^(−3²/4) ≈ 0.1 there, and the sides compare the two fields near the slit,
#: a lip height from their seeds (the same sides on every public head as on the whole skin).
SIDE_REACH = 3.0


def lip_sides(U: np.ndarray, F: np.ndarray, idx: np.ndarray, s: np.ndarray, dy: np.ndarray, h: np.ndarray):
    """Side of each lip vertex ``idx``: +1 upper lip, −1 lower lip, by heat along the surface.

    The slit curve's height is only good to a bin, and the lips' inner surfaces curl into the mouth
    past it, so height alone misplaces vertices near the slit. Seeds are the sealed vertices clearly
    above / below the curve (``SIDE_SEED`` lip heights); one short heat step from each over the
    skin (``F``), and a vertex is on the side whose heat is larger. Where the mouth slit is open
    heat cannot cross it, so the curled inner lips stay with their own lip; on a closed mouth the
    two fields meet about half way between the seeds, near the curve. No heat: height decides.
    """
    up = (s > 0) & (dy > SIDE_SEED * h)
    lo = (s > 0) & (dy < -SIDE_SEED * h)
    side = np.where(dy >= 0, 1.0, -1.0)
    if not up.any() or not lo.any():
        return side
    # the step is short (one lip height): it runs on the skin within SIDE_REACH lip heights of the
    # lips only (the whole skin's factorisation cost ICT 70 ms of its 280 ms weights stage)
    P = U[idx]
    reach = SIDE_REACH * float(np.max(h))
    near = np.all((U >= P.min(0) - reach) & (U <= P.max(0) + reach), axis=1)
    Fs = F[near[F].all(1)]
    sub = np.unique(Fs)
    local = np.full(len(U), -1, np.int64)
    local[sub] = np.arange(len(sub))
    S = np.zeros((len(sub), 2))
    S[local[idx[up]], 0] = 1.0
    S[local[idx[lo]], 1] = 1.0
    t = float(np.mean(h)) ** 2
    Ux = np.zeros((len(idx), 2))
    ok = local[idx] >= 0
    Ux[ok] = SurfaceDiffusion(U[sub], local[Fs], t).solve(S)[local[idx[ok]]]
    heat = Ux.sum(1) > 1e-12
    side[heat] = np.where(Ux[heat, 0] >= Ux[heat, 1], 1.0, -1.0)
    return side


def lip_regions(U: np.ndarray, F: np.ndarray, skin: np.ndarray, feats):
    """The skin vertices the lip seal acts on: ``(strength (r,), rows (r,), side (r,))``, or None.

    Strength in (0, 1] from :func:`lip_seal_strength`, side +1 upper / −1 lower lip from
    :func:`lip_sides`; None when no vertex is sealed (no skin, no outer skin, no lips found).
    """
    if len(skin) == 0 or not len(feats.fit_idx):
        return None
    # the slit curve follows the outer skin's surface where the detector's inner lips confirmed the
    # mouth line at the surface's profile; else (no detector face) its vertices, as the mouth line
    confirmed = (getattr(feats, "info", None) or {}).get("mouth_from") == SLIT_AT_LIPS
    s, dy, h = lip_seal_strength(U, skin, feats, F if confirmed else None)
    on = s > 0
    if not on.any():
        return None
    rows, s = skin[on], s[on]
    side = lip_sides(U, F, rows, s, dy[on], h[on])
    return s, rows, side


def seal_lips(W: np.ndarray, lips, sk) -> np.ndarray:
    """Lip seal: lip vertices lose the weights of the bones on the other side of the mouth slit.

    On the lip vertices of ``lips`` (:func:`lip_regions`: strength s, side), the weights of the
    lower bones (:func:`lower_bones`) are scaled by 1 − s on the upper lip and those of every other
    bone on the lower lip, and the row renormalised; a row left empty goes to the head (upper) or
    the jaw (lower). Rows with s = 0 — everything away from the mouth — are untouched.
    """
    if lips is None or "jaw" not in sk.names or "head" not in sk.names:
        return W
    s, rows, side = lips
    low = lower_bones(sk)
    Wr = W[rows].copy()
    tot0 = Wr.sum(1)
    other = np.where(side[:, None] > 0, low[None, :], ~low[None, :])
    Wr = np.where(other, Wr * (1.0 - s)[:, None], Wr)
    tot = Wr.sum(1)
    empty = (tot <= 1e-12) & (tot0 > 0)
    Wr[empty] = 0.0
    Wr[empty & (side > 0), sk.index("head")] = 1.0
    Wr[empty & (side < 0), sk.index("jaw")] = 1.0
    tot = Wr.sum(1, keepdims=True)
    W = W.copy()
    W[rows] = np.where(tot > 0, Wr / np.where(tot > 0, tot, 1.0), Wr)
    return W
