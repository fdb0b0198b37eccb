"""The one mesh check: vertices, faces and parts validated once, with messages that name the file.

Every public entry that takes a mesh (the pipeline, the GLB writer, the renderer, the face detector, the
API's ``(V, F)`` form) calls these functions, so a broken mesh gets the same line whichever door it
came in by. Inside, the stages trust the arrays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import FacebonesError, count

#: A vertex farther than OUTLIER_SPANS times the mesh's robust size (the span between the
#: OUTLIER_QUANTILE and 1 − OUTLIER_QUANTILE quantiles) from its median is no part of a head or its
#: parts: a corrupt coordinate (a stray 1e9, a byte-swapped float). Real heads with eyes, teeth and a
#: neck span a few mesh sizes at most; 1000 leaves room for any accessory.
OUTLIER_SPANS = 1000.0
OUTLIER_QUANTILE = 0.1
#: The second singular value below this share of the first: every vertex on one line (or a point).
FLAT_RATIO = 1e-9
#: Vertices sampled for the flatness test (an SVD of this many rows decides it).
FLAT_SAMPLE = 20000


def check_vertices(V, where: str = "mesh", outliers: bool = True) -> np.ndarray:
    """Vertices as float64 (n, 3), finite and (with ``outliers``) none absurdly far from the rest.

    Parameters
    ----------
    V : array_like, shape (n, 3)
    where : str
        The file or argument named in the error line.
    outliers : bool
        Refuse a vertex more than :data:`OUTLIER_SPANS` robust sizes from the median.

    Returns
    -------
    numpy.ndarray, shape (n, 3), float64
        A new array (the input is never changed).

    Examples
    --------
    >>> check_vertices([[0, 0, 0], [1, 0, 0]]).dtype
    dtype('float64')
    """
    V = np.asarray(V)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) == 0:
        raise FacebonesError(
            f"{where}: no vertices found (expected an (n, 3) array of positions, got "
            f"shape {V.shape}); check the file"
        )
    try:
        V = V.astype(np.float64)
    except (TypeError, ValueError):
        raise FacebonesError(f"{where}: vertex positions must be numbers, got {V.dtype}") from None
    bad = ~np.isfinite(V).all(1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FacebonesError(
            f"{where}: vertex {i} has a NaN or infinite coordinate "
            f"({count(int(bad.sum()), 'such vertex', 'such vertices')}); the file is broken: fix or remove "
            "them"
        )
    if outliers and len(V) > 1:
        lo, mid, hi = np.percentile(V, [100 * OUTLIER_QUANTILE, 50, 100 * (1 - OUTLIER_QUANTILE)], axis=0)
        span = float((hi - lo).max())
        if span > 0:
            far = (np.abs(V - mid) > OUTLIER_SPANS * span).any(1)
            if far.any():
                i = int(np.flatnonzero(far)[0])
                ratio = float(np.abs(V[i] - mid).max() / span)
                raise FacebonesError(
                    f"{where}: vertex {i} at ({', '.join(f'{c:.3g}' for c in V[i])}) lies {ratio:.2g} mesh "
                    f"sizes away from the rest ({count(int(far.sum()), 'such vertex', 'such vertices')}); "
                    "the file is broken: fix or remove them"
                )
    return V


def check_faces(F, n: int, what: str = "faces") -> np.ndarray:
    """Triangles as int64 (m, 3) whose indices lie in [0, n).

    Parameters
    ----------
    F : array_like, shape (m, 3), integer
    n : int
        The number of vertices.
    what : str
        What the triangles are, for the error line (``"head.obj: part 'teeth'"``).

    Returns
    -------
    numpy.ndarray, shape (m, 3), int64

    Examples
    --------
    >>> check_faces([[0, 1, 2]], 3).tolist()
    [[0, 1, 2]]
    """
    F = np.asarray(F)
    if F.size == 0:
        return np.zeros((0, 3), np.int64)
    if F.ndim != 2 or F.shape[1] != 3 or not np.issubdtype(F.dtype, np.integer):
        raise FacebonesError(f"{what}: triangles must be an (m, 3) integer array, got {F.dtype} {F.shape}")
    lo, hi = int(F.min()), int(F.max())
    if lo < 0 or hi >= n:
        bad = lo if lo < 0 else hi
        raise FacebonesError(
            f"{what}: a face refers to vertex {bad}, but there are {n} vertices (indices must lie in "
            f"[0, {n})); the file is broken"
        )
    return F.astype(np.int64)


def check_parts(parts, n: int, where: str = "mesh") -> list[tuple[str, np.ndarray]]:
    """The ``[(name, faces (m, 3))]`` parts of a mesh, each checked; empty parts dropped.

    Examples
    --------
    >>> [name for name, _ in check_parts([("skin", [[0, 1, 2]]), ("empty", [])], 3)]
    ['skin']
    """
    if isinstance(parts, np.ndarray) or not isinstance(parts, Sequence):
        got = type(parts).__name__
        raise FacebonesError(f"{where}: parts must be a list of (name, faces) pairs, got {got}")
    kept = []
    for item in parts:
        if not (isinstance(item, Sequence) and len(item) == 2 and isinstance(item[0], str)):
            raise FacebonesError(f"{where}: parts must be a list of (name, faces) pairs, got {item!r:.60}")
        name, F = item
        F = check_faces(F, n, f"{where}: part {name!r}")
        if len(F):
            kept.append((name, F))
    return kept


def check_mesh(V, parts, where: str = "mesh") -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """The whole check of a head: vertices, parts, at least one face, not flat.

    Parameters
    ----------
    V : array_like, shape (n, 3)
    parts : list of (str, array_like (m, 3))
    where : str
        The file named in the error line.

    Returns
    -------
    V : numpy.ndarray, shape (n, 3), float64
    parts : list of (str, numpy.ndarray (m, 3) int64)
        The non-empty parts, in their order.

    Examples
    --------
    >>> V, parts = check_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [("skin", [[0, 1, 2]])])
    >>> V.shape, len(parts)
    ((3, 3), 1)
    """
    V = check_vertices(V, where)
    kept = check_parts(parts, len(V), where)
    if not kept:
        raise FacebonesError(
            f"{where}: the mesh has no faces (a point cloud cannot be skinned); export it with its faces"
        )
    C = V - V.mean(0)
    sv = np.linalg.svd(C[:: max(1, len(C) // FLAT_SAMPLE)], compute_uv=False)
    if sv[0] <= 0 or sv[1] <= FLAT_RATIO * sv[0]:
        raise FacebonesError(f"{where}: all vertices lie on a line or a point; this is not a head")
    return V, kept
