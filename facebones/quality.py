"""Rig quality: how much of a set of target deformations a rig's weights can reproduce, and weight metrics.

No file I/O here; the benchmark (``bench/quality/run.py``) loads the ground truth and calls these.

Expression capacity
-------------------
With the weights W (n, b) fixed, linear blend skinning moves vertex i to

    v'_i = Σ_j w_ij (R_j (v_i − c_j) + c_j + t_j),

c_j being bone j's rest position. For a target displacement D (n, 3) the per-bone transforms are
fitted by linear least squares and the *capacity* is the share of the motion energy reproduced,

    capacity = 1 − ‖D − D̂‖² / ‖D‖².

Three transform models (``mode``), from tightest to loosest:

* ``"rigid"``: linearised rotation R ≈ I + [ω]× (small angles) and translation: 6 unknowns a bone;
* ``"similarity"``: also a uniform scale, R ≈ (1 + s) I + [ω]×: 7 unknowns;
* ``"affine"``: a full 3 × 4 transform (12 unknowns), an upper bound for any bone transform.

All three are linear in the unknowns, so one sparse design matrix A (3n × u·b, nonzero only where
w_ij > 0) and one small dense normal-equation solve (AᵀA is (u·b)², e.g. 396² for 66 bones) serve
every target shape at once. Because ω × (v − c) + t = ω × v + (t − ω × c), the fitted displacement
does not depend on the bone centres in these linear models (only the parametrisation, and hence the
tiny Tikhonov term, does); the centres make the returned transforms meaningful as bone motions.
Bones with no weight get the identity.

Notes: ICT head (26,719 vertices, 19–69 bones, 4 influences, 53 shapes), this shared 2-core
machine: 0.2–1.1 s (rigid) to 0.3–2.4 s (affine) for all 53 shapes.

Weight metrics
--------------
``lip_bleed`` (the weight that upper-lip vertices take from lower-lip bones and vice versa),
``eyelid_separation`` (how different the bones driving the two lids are), ``dirichlet_energy``
(smoothness, trace(Wᵀ L W) with the cotangent Laplacian), ``partition_of_unity_error`` and
``influence_histogram``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .weights import cotan_laplacian

MODES = {"rigid": 6, "similarity": 7, "affine": 12}
TIKHONOV = 1e-9  # relative ridge on the Jacobi-scaled normal equations
WEIGHT_EPS = 0.0  # weights at or below this are structural zeros of the design matrix


@dataclass
class BoneFit:
    """Result of :func:`fit_bone_transforms`.

    Unpacks as ``transforms, residual = fit``.

    Attributes
    ----------
    transforms : (b, 4, 4) or (s, b, 4, 4) float
        Per-bone matrices M_j (column-vector convention) with v' = Σ_j w_ij M_j [v_i; 1]; for the
        linearised modes M_j = [I + K_j | c_j + t_j − (I + K_j) c_j] is exactly the fitted linear
        model (K_j = [ω_j]×, + s_j I for ``"similarity"``), not re-orthonormalised.
    residual : (n, 3) or (s, n, 3) float
        D − D̂.
    fitted : (n, 3) or (s, n, 3) float
        D̂, the reproduced displacement.
    capacity : float or (s,) float
        1 − ‖D − D̂‖² / ‖D‖² (per shape when D is a stack); NaN where ‖D‖ = 0.
    """

    transforms: np.ndarray
    residual: np.ndarray
    fitted: np.ndarray
    capacity: float | np.ndarray

    def __iter__(self):
        yield self.transforms
        yield self.residual


class Capacity(NamedTuple):
    """Overall capacity (1 − Σ residual energy / Σ motion energy) and per-shape values."""

    overall: float
    per_shape: np.ndarray


def _check(V, W, joint_positions, mode):
    V = np.asarray(V, float)
    W = np.asarray(W, float)
    C = np.asarray(joint_positions, float)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"V must be (n, 3), got {V.shape}")
    if W.ndim != 2 or W.shape[0] != len(V):
        raise ValueError(f"W must be (n, b) with n = {len(V)}, got {W.shape}")
    if C.shape != (W.shape[1], 3):
        raise ValueError(f"joint_positions must be ({W.shape[1]}, 3), got {C.shape}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    return V, W, C


def design_matrix(
    V: np.ndarray, W: np.ndarray, joint_positions: np.ndarray, mode: str = "rigid"
) -> sp.csr_matrix:
    """Sparse LBS design matrix A with vec(D̂) = A x (rows 3i + axis, columns u·j + unknown).

    Unknowns per bone: ``"rigid"`` (ω_x, ω_y, ω_z, t_x, t_y, t_z); ``"similarity"`` those and s;
    ``"affine"`` the 9 entries of K (row-major, M = I + K) and t.

    Parameters
    ----------
    V : (n, 3) float
    W : (n, b) float
    joint_positions : (b, 3) float
    mode : {"rigid", "similarity", "affine"}

    Returns
    -------
    (3n, u b) scipy.sparse.csr_matrix
    """
    V, W, C = _check(V, W, joint_positions, mode)
    u = MODES[mode]
    ii, jj = np.nonzero(W > WEIGHT_EPS)
    w = W[ii, jj]
    p = V[ii] - C[jj]  # (m, 3)
    px, py, pz = p.T
    base = u * jj
    rows, cols, vals = [], [], []

    def put(axis, k, val):
        rows.append(3 * ii + axis)
        cols.append(base + k)
        vals.append(w * val)

    one = np.ones_like(w)
    if mode == "affine":
        for r in range(3):
            for c in range(3):
                put(r, 3 * r + c, p[:, c])
            put(r, 9 + r, one)
    else:
        # ω × p = (ω_y p_z − ω_z p_y, ω_z p_x − ω_x p_z, ω_x p_y − ω_y p_x)
        put(0, 1, pz)
        put(0, 2, -py)
        put(1, 2, px)
        put(1, 0, -pz)
        put(2, 0, py)
        put(2, 1, -px)
        for r in range(3):
            put(r, 3 + r, one)
        if mode == "similarity":
            for r in range(3):
                put(r, 6, p[:, r])
    A = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(3 * len(V), u * W.shape[1]),
    )
    return A


def _solve_normal(A: sp.csr_matrix, B: np.ndarray) -> np.ndarray:
    """Least squares min ‖A x − b‖ for every column of B, Jacobi-scaled ridge-regularised normal equations."""
    N = (A.T @ A).toarray()
    rhs = A.T @ B
    d = np.diag(N).copy()
    live = d > 0
    x = np.zeros((N.shape[0], B.shape[1]))
    if not live.any():
        return x
    s = 1.0 / np.sqrt(d[live])
    Ns = N[np.ix_(live, live)] * s[:, None] * s[None, :]
    Ns[np.diag_indices_from(Ns)] += TIKHONOV
    rs = rhs[live] * s[:, None]
    try:
        y = sla.cho_solve(sla.cho_factor(Ns, lower=False, check_finite=False), rs, check_finite=False)
    except np.linalg.LinAlgError:
        y = sla.lstsq(Ns, rs, check_finite=False)[0]
    x[live] = y * s[:, None]
    return x


def _transforms(x: np.ndarray, C: np.ndarray, mode: str) -> np.ndarray:
    """Unknowns (u b,) → (b, 4, 4) matrices about the bone centres C."""
    b = len(C)
    u = MODES[mode]
    X = x.reshape(b, u)
    K = np.zeros((b, 3, 3))
    if mode == "affine":
        K = X[:, :9].reshape(b, 3, 3)
        t = X[:, 9:12]
    else:
        wx, wy, wz = X[:, 0], X[:, 1], X[:, 2]
        K[:, 0, 1], K[:, 0, 2] = -wz, wy
        K[:, 1, 0], K[:, 1, 2] = wz, -wx
        K[:, 2, 0], K[:, 2, 1] = -wy, wx
        t = X[:, 3:6]
        if mode == "similarity":
            K = K + X[:, 6, None, None] * np.eye(3)
    M = np.tile(np.eye(4), (b, 1, 1))
    R = np.eye(3) + K
    M[:, :3, :3] = R
    M[:, :3, 3] = C + t - np.einsum("bij,bj->bi", R, C)
    return M


def _capacity(D: np.ndarray, R: np.ndarray) -> np.ndarray:
    m = (D**2).sum(axis=(-2, -1))
    r = (R**2).sum(axis=(-2, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(m > 0, 1.0 - r / np.where(m > 0, m, 1.0), np.nan)


def fit_bone_transforms(
    V: np.ndarray, W: np.ndarray, joint_positions: np.ndarray, D: np.ndarray, mode: str = "rigid"
) -> BoneFit:
    """Fit per-bone transforms so that linear blend skinning with fixed weights reproduces D.

    Parameters
    ----------
    V : (n, 3) float
        Rest vertices.
    W : (n, b) float
        Dense skinning weights (rows summing to 1).
    joint_positions : (b, 3) float
        Rest positions c_j of the bones (the centres of their rotations).
    D : (n, 3) or (s, n, 3) float
        Target displacement(s); a stack is fitted shape by shape, sharing one factorisation.
    mode : {"rigid", "similarity", "affine"}
        Transform model (see the module notes).

    Returns
    -------
    BoneFit
        ``transforms``, ``residual`` (D − D̂), ``fitted`` (D̂) and ``capacity``; unpacks as
        ``transforms, residual``.
    """
    V, W, C = _check(V, W, joint_positions, mode)
    D = np.asarray(D, float)
    single = D.ndim == 2
    Ds = D[None] if single else D
    if Ds.ndim != 3 or Ds.shape[1:] != V.shape:
        raise ValueError(f"D must be {V.shape} or (s, {len(V)}, 3), got {D.shape}")
    A = design_matrix(V, W, C, mode)
    B = Ds.reshape(len(Ds), -1).T  # (3n, s), row 3i + axis
    X = _solve_normal(A, B)
    fitted = np.asarray(A @ X).T.reshape(Ds.shape)
    residual = Ds - fitted
    cap = _capacity(Ds, residual)
    T = np.stack([_transforms(X[:, k], C, mode) for k in range(len(Ds))])
    if single:
        return BoneFit(T[0], residual[0], fitted[0], float(cap[0]))
    return BoneFit(T, residual, fitted, cap)


def capacity(
    V: np.ndarray, W: np.ndarray, joint_positions: np.ndarray, deltas: np.ndarray, mode: str = "rigid"
) -> Capacity:
    """Share of a set of shapes' motion that the weights can reproduce.

    Parameters
    ----------
    V : (n, 3) float
    W : (n, b) float
    joint_positions : (b, 3) float
    deltas : (s, n, 3) float
        Target displacements (one per shape).
    mode : {"rigid", "similarity", "affine"}

    Returns
    -------
    Capacity
        ``overall`` = 1 − Σ_s ‖D_s − D̂_s‖² / Σ_s ‖D_s‖² (motion-weighted, so big shapes count
        more) and ``per_shape`` (s,) (NaN for a shape that does not move).
    """
    deltas = np.asarray(deltas, float)
    if deltas.ndim != 3:
        raise ValueError(f"deltas must be (s, n, 3), got {deltas.shape}")
    fit = fit_bone_transforms(V, W, joint_positions, deltas, mode)
    return Capacity(reconstruction_capacity(deltas, fit.fitted), np.asarray(fit.capacity))


def reconstruction_capacity(deltas: np.ndarray, fitted: np.ndarray) -> float:
    """Overall 1 − Σ ‖D − D̂‖² / Σ ‖D‖² of any reconstruction D̂ (e.g. another solver's own)."""
    deltas = np.asarray(deltas, float)
    m = float((deltas**2).sum())
    if m <= 0:
        return float("nan")
    return 1.0 - float(((deltas - np.asarray(fitted, float)) ** 2).sum()) / m


def lbs_displacement(V: np.ndarray, W: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """Displacement of linear blend skinning: Σ_j w_ij M_j [v_i; 1] − v_i.

    Parameters
    ----------
    V : (n, 3) float
    W : (n, b) float
    transforms : (b, 4, 4) or (s, b, 4, 4) float
        Column-vector matrices (rest to posed, global).

    Returns
    -------
    (n, 3) or (s, n, 3) float
    """
    V = np.asarray(V, float)
    W = np.asarray(W, float)
    T = np.asarray(transforms, float)
    single = T.ndim == 3
    Ts = T[None] if single else T
    out = np.empty((len(Ts), len(V), 3))
    for k, M in enumerate(Ts):
        # Σ_j w_ij (R_j v_i + t_j) = (W R_flat) v_i + W t
        Rw = (W @ M[:, :3, :3].reshape(len(M), 9)).reshape(-1, 3, 3)
        out[k] = np.einsum("nij,nj->ni", Rw, V) + W @ M[:, :3, 3] - V
    return out[0] if single else out


# ---------------------------------------------------------------- weight metrics


def side_bones(
    W: np.ndarray, a_idx: np.ndarray, b_idx: np.ndarray, min_mass: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Bones that drive region a and bones that drive region b.

    A bone drives region a when its weight mass on a's vertices is larger than on b's (and
    its mass on a ∪ b exceeds ``min_mass``); ties (equal non-zero mass) go to a.

    Parameters
    ----------
    W : (n, b) float
    a_idx, b_idx : int arrays
        Vertex indices of the two regions (e.g. upper and lower lip).
    min_mass : float
        Bones with at most this much weight on the two regions are neither.

    Returns
    -------
    bones_a, bones_b : int arrays
    """
    W = np.asarray(W, float)
    ma = W[np.asarray(a_idx, np.int64)].sum(0)
    mb = W[np.asarray(b_idx, np.int64)].sum(0)
    used = (ma + mb) > min_mass
    return np.flatnonzero(used & (ma >= mb)), np.flatnonzero(used & (mb > ma))


def _two_regions(W, upper_idx, lower_idx, what: str):
    """Weights as float and two non-empty vertex index sets as int arrays."""
    upper_idx = np.asarray(upper_idx, np.int64)
    lower_idx = np.asarray(lower_idx, np.int64)
    if len(upper_idx) == 0 or len(lower_idx) == 0:
        raise ValueError(f"{what} need at least one vertex")
    return np.asarray(W, float), upper_idx, lower_idx


def lip_bleed(
    W: np.ndarray,
    upper_idx: np.ndarray,
    lower_idx: np.ndarray,
    bones_upper: np.ndarray | None = None,
    bones_lower: np.ndarray | None = None,
) -> float:
    """Weight that each lip takes from the other lip's bones.

    The mean, over upper-lip vertices, of their total weight on ``bones_lower``, and the same for
    the lower lip on ``bones_upper``, averaged: 0 when no vertex of one lip moves with the other
    lip's bones (the mouth can open), 0.5 when every vertex is an even blend of both sides.

    Parameters
    ----------
    W : (n, b) float
        Rows summing to 1.
    upper_idx, lower_idx : int arrays
        Vertex indices of the two regions (works for any pair, e.g. the eyelids).
    bones_upper, bones_lower : int arrays, optional
        Bones that drive each lip; by default from :func:`side_bones` (bones whose weight mass on
        the two lips is mostly on that lip).

    Returns
    -------
    float in [0, 1]
    """
    W, upper_idx, lower_idx = _two_regions(W, upper_idx, lower_idx, "both regions")
    if bones_upper is None or bones_lower is None:
        bu, bl = side_bones(W, upper_idx, lower_idx)
        bones_upper = bu if bones_upper is None else bones_upper
        bones_lower = bl if bones_lower is None else bones_lower
    bu = np.asarray(bones_upper, np.int64)
    bl = np.asarray(bones_lower, np.int64)
    up = W[np.ix_(upper_idx, bl)].sum(1).mean() if len(bl) else 0.0
    lo = W[np.ix_(lower_idx, bu)].sum(1).mean() if len(bu) else 0.0
    return float(0.5 * (up + lo))


def eyelid_separation(W: np.ndarray, upper_idx: np.ndarray, lower_idx: np.ndarray) -> float:
    """How differently the two lids are driven: total-variation distance of their mean weight rows.

    ½ Σ_j |mean_{i∈upper} w_ij − mean_{i∈lower} w_ij|: 1 when no bone drives both lids (a blink
    can close one lid without the other following), 0 when both lids have the same bone blend.

    Parameters
    ----------
    W : (n, b) float
        Rows summing to 1.
    upper_idx, lower_idx : int arrays
        Vertex indices of the upper and lower lid of one eye.

    Returns
    -------
    float in [0, 1]
    """
    W, upper_idx, lower_idx = _two_regions(W, upper_idx, lower_idx, "both lids")
    return float(0.5 * np.abs(W[upper_idx].mean(0) - W[lower_idx].mean(0)).sum())


def dirichlet_energy(V: np.ndarray, F: np.ndarray, W: np.ndarray) -> float:
    """Smoothness of the weights: trace(Wᵀ L W) = Σ_j Σ_edges c_e (w_aj − w_bj)².

    L is :func:`facebones.weights.cotan_laplacian` (clamped cotangent weights), which does not
    change with the mesh's scale, so the energy is dimensionless; 0 for weights constant on
    each connected piece.

    Parameters
    ----------
    V : (n, 3) float
    F : (m, 3) int
    W : (n, b) float

    Returns
    -------
    float
    """
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    W = np.asarray(W, float)
    L, _ = cotan_laplacian(V, F)
    return float(np.einsum("ij,ij->", W, np.asarray(L @ W)))


def partition_of_unity_error(W: np.ndarray) -> float:
    """max_i |Σ_j w_ij − 1|."""
    W = np.asarray(W, float)
    return float(np.abs(W.sum(1) - 1.0).max()) if len(W) else 0.0


def influence_histogram(W: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Number of vertices with 0, 1, 2, … influences (weights > ``tol``); length max count + 1."""
    W = np.asarray(W, float)
    return np.bincount((W > tol).sum(1))
