"""Joint-hierarchy arithmetic shared by export, reading, rendering, USD and the expressions.

One function per idea: :func:`rest_offsets` (a joint's rest translation relative to its parent),
:func:`parents_first` (an order with every parent before its children), :func:`chain` (global
matrices from local ones: the forward kinematics behind :func:`pose_globals`), :func:`skin_vertices`
(linear blend skinning) and quaternion helpers on :class:`scipy.spatial.transform.Rotation`. Quaternions are
``(x, y, z, w)``, the order of glTF and of ``Rotation.from_quat``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from facebones.errors import FacebonesError

__all__ = [
    "rest_offsets",
    "parents_first",
    "chain",
    "rotations",
    "axis_angle_quat",
    "slerp",
    "quat_to_matrix",
    "trs_matrix",
    "pose_globals",
    "skin_vertices",
]


def rest_offsets(positions: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """Rest translation of each joint in its parent's frame (rest rotations are the identity).

    Parameters
    ----------
    positions : numpy.ndarray, shape (b, 3)
        GLOBAL rest positions.
    parents : numpy.ndarray, shape (b,)
        Parent index per joint, ``-1`` for roots.

    Returns
    -------
    numpy.ndarray, shape (b, 3), float64
        ``positions[i] - positions[parents[i]]``; a root keeps its position.

    Examples
    --------
    >>> rest_offsets(np.array([[0.0, 1, 0], [0, 3, 1]]), np.array([-1, 0])).tolist()
    [[0.0, 1.0, 0.0], [0.0, 2.0, 1.0]]
    """
    P = np.asarray(positions, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    t = P.copy()
    has = par >= 0
    t[has] = P[has] - P[par[has]]
    return t


def parents_first(parents: np.ndarray) -> np.ndarray:
    """Joint order with every parent before its children (stable: repeated passes in index order).

    Raises
    ------
    FacebonesError
        If a parent index is out of range or the hierarchy has a cycle.
    """
    par = np.asarray(parents, dtype=np.int64)
    b = len(par)
    if b and (par.min() < -1 or par.max() >= b):
        raise FacebonesError(f"joint_parents must lie in -1..{b - 1}, got {par.min()}..{par.max()}")
    done = np.zeros(b, bool)
    order: list[int] = []
    while len(order) < b:
        progressed = False
        for i in range(b):
            if not done[i] and (par[i] < 0 or done[par[i]]):
                done[i] = True
                order.append(i)
                progressed = True
        if not progressed:
            raise FacebonesError("joint_parents contain a cycle")
    return np.asarray(order, dtype=np.int64)


def chain(parents: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Global matrices ``G[i] = G[parent] @ local[i]`` (roots: ``local[i]``), whatever the joint order.

    Parameters
    ----------
    parents : numpy.ndarray, shape (b,)
    local : numpy.ndarray, shape (b, 4, 4)

    Returns
    -------
    numpy.ndarray, shape (b, 4, 4)
    """
    par = np.asarray(parents, dtype=np.int64)
    L = np.asarray(local, dtype=np.float64)
    G = np.empty_like(L)
    for i in parents_first(par):
        G[i] = L[i] if par[i] < 0 else G[par[i]] @ L[i]
    return G


def rotations(q: np.ndarray) -> Rotation:
    """``Rotation.from_quat`` (normalising) with a :class:`FacebonesError` for zero-length quaternions."""
    q = np.asarray(q, dtype=np.float64)
    if np.any(np.linalg.norm(q, axis=-1) == 0):
        raise FacebonesError("a rotation quaternion has zero length")
    return Rotation.from_quat(q)


def axis_angle_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    """Quaternion ``(x, y, z, w)`` of a turn by ``angle`` radians about ``axis`` (any length)."""
    axis = np.asarray(axis, dtype=np.float64)
    return Rotation.from_rotvec(float(angle) * axis / np.linalg.norm(axis)).as_quat()


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Shortest-path spherical interpolation of quaternion rows ``(..., 4)`` at ``u`` in [0, 1].

    The formula of :class:`scipy.spatial.transform.Slerp` (``r0 · exp(u · log(r0⁻¹ r1))``),
    vectorised over the rows; returns unit quaternions (sign as scipy gives it).
    """
    q0 = np.asarray(q0, dtype=np.float64)
    r0, r1 = rotations(q0.reshape(-1, 4)), rotations(np.asarray(q1, dtype=np.float64).reshape(-1, 4))
    step = Rotation.from_rotvec(float(u) * (r0.inv() * r1).as_rotvec())
    return (r0 * step).as_quat().reshape(q0.shape)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions (:meth:`scipy.spatial.transform.Rotation.as_matrix`).

    Parameters
    ----------
    q : numpy.ndarray, shape (..., 4)
        Quaternions ``(x, y, z, w)``; normalised first.

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)

    Raises
    ------
    FacebonesError
        If a quaternion has zero length.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.shape[-1:] != (4,):
        raise FacebonesError(f"quaternions must have shape (..., 4), got {q.shape}")
    if q.size == 0:
        return np.zeros(q.shape[:-1] + (3, 3))
    return rotations(q.reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))


def trs_matrix(
    translation: np.ndarray | None = None,
    rotation: np.ndarray | None = None,
    scale: np.ndarray | None = None,
) -> np.ndarray:
    """4x4 matrices ``T @ R @ S`` (glTF's node transform order).

    Parameters
    ----------
    translation : numpy.ndarray, shape (..., 3), optional
    rotation : numpy.ndarray, shape (..., 4), optional
        Quaternions ``(x, y, z, w)``.
    scale : numpy.ndarray, shape (..., 3), optional

    Returns
    -------
    numpy.ndarray, shape (..., 4, 4)
        Batch shape broadcast from the given arguments (``()`` if none given).
    """
    shapes = [np.shape(a)[:-1] for a in (translation, rotation, scale) if a is not None]
    batch = np.broadcast_shapes(*shapes) if shapes else ()
    M = np.zeros(batch + (4, 4))
    M[..., 3, 3] = 1.0
    R = np.broadcast_to(np.eye(3), batch + (3, 3)) if rotation is None else quat_to_matrix(rotation)
    if scale is not None:
        R = R * np.asarray(scale, dtype=np.float64)[..., None, :]
    M[..., :3, :3] = R
    if translation is not None:
        M[..., :3, 3] = translation
    return M


def pose_globals(
    joint_parents: np.ndarray,
    joint_positions: np.ndarray,
    local_rotations: np.ndarray,
    local_translations: np.ndarray | None = None,
    local_scales: np.ndarray | None = None,
) -> np.ndarray:
    """Forward kinematics: global joint matrices of a posed skeleton.

    Parameters
    ----------
    joint_parents : numpy.ndarray, shape (b,)
        Parent index per joint, ``-1`` for roots (any order; a cycle is an error).
    joint_positions : numpy.ndarray, shape (b, 3)
        GLOBAL rest positions (rest rotations are the identity).
    local_rotations : numpy.ndarray, shape (b, 4)
        LOCAL rotation of each joint relative to its parent, quaternions ``(x, y, z, w)``.
    local_translations : numpy.ndarray, shape (b, 3), optional
        LOCAL translation of each joint (absolute, as a glTF node stores it). ``None``
        uses the rest offsets ``position - parent position``
        (:func:`facebones.kinematics.rest_offsets`).
    local_scales : numpy.ndarray, shape (b, 3), optional
        LOCAL scale of each joint; ``None`` is unit scale.

    Returns
    -------
    numpy.ndarray, shape (b, 4, 4)
        Global transform of each joint; at rest this is ``translation(position)``.
    """
    parents = np.asarray(joint_parents, dtype=np.int64)
    P = np.asarray(joint_positions, dtype=np.float64)
    b = parents.shape[0]
    if P.shape != (b, 3):
        raise FacebonesError(f"joint_positions must have shape ({b}, 3), got {P.shape}")
    q = np.asarray(local_rotations, dtype=np.float64)
    if q.shape != (b, 4):
        raise FacebonesError(f"local_rotations must have shape ({b}, 4), got {q.shape}")
    if local_translations is None:
        t = rest_offsets(P, parents)
    else:
        t = np.asarray(local_translations, dtype=np.float64)
        if t.shape != (b, 3):
            raise FacebonesError(f"local_translations must have shape ({b}, 3), got {t.shape}")
    if local_scales is not None:
        local_scales = np.asarray(local_scales, dtype=np.float64)
        if local_scales.shape != (b, 3):
            raise FacebonesError(f"local_scales must have shape ({b}, 3), got {local_scales.shape}")
    return chain(parents, trs_matrix(t, q, local_scales))


def skin_vertices(
    rest_V: np.ndarray,
    joints: np.ndarray,
    weights: np.ndarray,
    global_joint_matrices: np.ndarray,
    inverse_bind: np.ndarray,
) -> np.ndarray:
    """Linear blend skinning.

    ``v' = sum_k w_k  G[j_k] @ IBM[j_k] @ v`` (the glTF skinning equation).

    Parameters
    ----------
    rest_V : numpy.ndarray, shape (n, 3)
        Rest (bind) vertex positions.
    joints : numpy.ndarray, shape (n, k)
        Joint indices per vertex.
    weights : numpy.ndarray, shape (n, k)
        Weights per vertex (used as given, not renormalised).
    global_joint_matrices : numpy.ndarray, shape (b, 4, 4)
        Posed global joint transforms.
    inverse_bind : numpy.ndarray, shape (b, 4, 4)
        Inverse bind matrices.

    Returns
    -------
    numpy.ndarray, shape (n, 3), float64
        Skinned positions.
    """
    V = np.asarray(rest_V, dtype=np.float64)
    J = np.asarray(joints, dtype=np.int64)
    W = np.asarray(weights, dtype=np.float64)
    S = np.asarray(global_joint_matrices, dtype=np.float64) @ np.asarray(inverse_bind, dtype=np.float64)
    out = np.zeros_like(V)
    for k in range(J.shape[1]):
        Sk = S[J[:, k]]  # (n, 4, 4)
        out += W[:, k, None] * (np.einsum("nij,nj->ni", Sk[:, :3, :3], V) + Sk[:, :3, 3])
    return out
