"""A surface-uniform proxy of a large mesh, and the carry of the proxy rig's results back to it.

Above ``PROXY_ABOVE`` input vertices the rig's decisions (frame, parts, grouping, k-means,
weights) are made on a proxy of about ``PROXY_VERTICES`` vertices, then every input vertex takes
the weights of its closest point on the proxy surface (barycentric on the proxy triangle, the 12
influences of the three corners merged, the ``MAX_INFLUENCES`` largest kept and renormalised).
The input's vertices are never reordered or merged: the proxy and the mapping are returned.

The proxy is vertex clustering (Rossignac-Borrel) on octree cells refined until each holds at most
m welded input vertices, so the proxy keeps the input's vertex density (the paper's average
linkage and k-means count vertices: a surface-uniform resampling moved ICT's neck split by 20 % of
the head), split by surface connectivity: a cluster is a piece of the welded input surface lying in
one cell and connected by edges inside that cell. So separate parts (teeth, eyeballs, lashes) and
the two lips of a mouth slit never share a proxy vertex even when they share a cell; a thin part (a
lash card) may collapse to no triangle, and then its input vertices follow the weights of the proxy
vertex they cluster to. m is set from the count of clusters so the proxy has about ``PROXY_VERTICES``
vertices (within 5 %; clustered again, at most three times, while it is off by more).
The octree lives in the principal axes of the input, centred on its box there: a rotated input
gives the same cells, a mirror image the mirrored cells (vertices on a mid-plane get cells of their
own); clusters are numbered by their first input vertex. Everything is a fixed number of passes
over the arrays: cost linear in the input's size.

Speed (issue 19, the 2.12M-vertex head of ``bench/bench_scale.py --read``): the carry's two sorts
of 12 entries per vertex (by joint, then the 5 largest) are a sorting network on the block's rows
(:func:`_sort_columns`, keys unique per row so the same result as np.sort: 1.4 -> 1.0 s CPU), and
the closest-point blocks are 8192 vertices (2048: ~1.5x the time, NumPy's per-call overhead; the
results do not depend on the block). Left: build_proxy's connected pieces (scipy transposes the
graph, ~1 s) and the 15M point-triangle pairs of :func:`locate` (~2 s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .constants import MAX_INFLUENCES, WEIGHT_CLIP, WELD_TOL
from .topology import weld
from .weights import fade_to_cut

#: Input vertices above which the rig is solved on a proxy (at or below: on the input itself).
PROXY_ABOVE = 60_000
#: Target vertex count of the proxy, ±5 % (the ICT head, 26.7k vertices, rigs in about a second).
#: The neck split is a fragile decision: on ICT subdivided once, proxies of 28.6k, 32.3k, 34.6k,
#: 37.1k and 39.9k vertices put the neck joint within 2.3 % of the head size of the plain rig's,
#: one of 30.4k 9.8 % away (tests/test_scale.py allows 8 %); ICT subdivided twice: 30.1k, 31.5k and
#: 33.2k all within 2.2 %.
PROXY_VERTICES = 28_000
CHUNK = 1 << 14  # input vertices per block of the influence merge (its columns stay in cache)
LOCATE_CHUNK = 8192  # input vertices per block of closest-point tests (~60k pairs; 2048: 1.5x the time)


@dataclass(frozen=True, eq=False)
class Proxy:
    """A proxy mesh and the map from the input's vertices onto it.

    Attributes
    ----------
    V : (p, 3) float
        Proxy positions, input coordinates (the mean of each cluster's welded input positions).
    parts : list of (str, (m_i, 3) int)
        The input's parts (same names, same order), on the proxy's vertices.
    cluster : (n,) int
        Proxy vertex of each input vertex.
    spacing : float
        The most input vertices a cell may hold (the octree's refinement bound m).
    tri : (n, 3) int or None
        Proxy triangle (its three corners) holding each input vertex's closest point; set by
        :func:`carry` (a vertex whose cluster lost every triangle: its cluster three times).
    bary : (n, 3) float or None
        Barycentric coordinates of that closest point on ``tri``.
    """

    V: np.ndarray
    parts: list
    cluster: np.ndarray
    spacing: float
    tri: np.ndarray | None = None
    bary: np.ndarray | None = None

    @property
    def F(self) -> np.ndarray:
        return np.concatenate([f for _, f in self.parts]) if self.parts else np.zeros((0, 3), np.int64)


def _face_area(U: np.ndarray, F: np.ndarray) -> float:
    """Total area of the triangles F, from at most ~200k of them (evenly strided) scaled up."""
    step = max(1, len(F) // 200_000)
    t = U[F[::step]]
    return step * 0.5 * float(np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def _unique_first(code: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(code, return_index=True, return_inverse=True)[1:]`` (groups in code order, each
    group's lowest index) from one unstable argsort: the lowest index comes from a reduction."""
    o = np.argsort(code)
    cs = code[o]
    new = np.empty(len(cs), bool)
    new[:1] = True
    np.not_equal(cs[1:], cs[:-1], out=new[1:])
    first = np.minimum.reduceat(o, np.flatnonzero(new))
    inv = np.empty(len(code), np.intp)
    inv[o] = np.cumsum(new) - 1
    return first, inv


def _weld_packed(V: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`facebones.topology.weld` (same rounding, same groups, same first vertices) through one
    packed int64 key: a 1-D sort instead of a 3-column lexsort. Falls back to ``weld`` when the
    grid has more than 2²¹ steps along an axis."""
    key = np.round(V / max(tol, 1e-300)).astype(np.int64)
    key -= key.min(0)
    span = key.max(0) + 1
    if (span >= 1 << 21).any():
        return weld(V, tol)
    code = (key[:, 0] << 42) | (key[:, 1] << 21) | key[:, 2]
    del key
    first, rep = _unique_first(code)
    return rep, V[first]


MORTON_BITS = 20  # finest octree level (cells of a millionth of the box)


def _spread(x: np.ndarray) -> np.ndarray:
    """Bits of x (< 2**21) moved to every third position (the usual magic-number steps)."""
    x = x & 0x1FFFFF
    x = (x | (x << 32)) & 0x1F00000000FFFF
    x = (x | (x << 16)) & 0x1F0000FF0000FF
    x = (x | (x << 8)) & 0x100F00F00F00F00F
    x = (x | (x << 4)) & 0x10C30C30C30C30C3
    return (x | (x << 2)) & 0x1249249249249249


def _morton(q: np.ndarray) -> np.ndarray:
    """Interleave the bits of (n, 3) non-negative ints below 2**MORTON_BITS → (n,) int64 (x highest)."""
    return (_spread(q[:, 0]) << 2) | (_spread(q[:, 1]) << 1) | _spread(q[:, 2])


def _octree_cells(code_sorted: np.ndarray, m: float) -> np.ndarray:
    """Cells of an octree refined until each holds at most m vertices → the sorted position of
    every cell's first vertex, ascending (a cell is the run of sorted codes up to the next start).

    Morton-sorted codes keep every cell at every level contiguous: a cell's eight children are
    found by binary search for their smallest codes, so a level costs O(cells · log n), not a pass
    over the vertices. Level 1 splits by the top 3 bits of the code and any bits above them.
    """
    n = len(code_sorted)
    key = code_sorted >> (3 * (MORTON_BITS - 1))
    cut = np.flatnonzero(key[1:] != key[:-1]) + 1
    lo, hi = np.concatenate([[0], cut]), np.concatenate([cut, [n]])
    pre = key[lo]
    done = []
    eight = np.arange(8, dtype=np.int64)
    for level in range(1, MORTON_BITS + 1):
        fin = (hi - lo <= m) if level < MORTON_BITS else np.ones(len(lo), bool)
        done.append(lo[fin])
        lo, hi, pre = lo[~fin], hi[~fin], pre[~fin]
        if len(lo) == 0:
            break
        child = ((pre[:, None] << 3) | eight).ravel()  # the children's prefixes at level + 1
        inner = np.searchsorted(code_sorted, child.reshape(-1, 8)[:, 1:] << (3 * (MORTON_BITS - level - 1)))
        bounds = np.concatenate([lo[:, None], inner, hi[:, None]], axis=1)
        lo, hi = bounds[:, :-1].ravel(), bounds[:, 1:].ravel()
        ne = hi > lo
        lo, hi, pre = lo[ne], hi[ne], child[ne]
    return np.sort(np.concatenate(done))


def _pieces(Fw: np.ndarray, cell: np.ndarray, n: int) -> tuple[int, np.ndarray]:
    """Connected pieces of the surface inside each cell → (count, (n,) label).

    The graph joins the corners of every face that lie in one cell, through a node per face
    (a face's row lists those corners: no edge list to sort); the face nodes come after the n
    vertices, so the vertices' labels are those of the vertex graph (numbered by first vertex).
    """
    KF = cell[Fw]
    e01, e12, e20 = KF[:, 0] == KF[:, 1], KF[:, 1] == KF[:, 2], KF[:, 2] == KF[:, 0]
    del KF
    full = e01 & e12
    groups = [Fw[full]]
    for mk, cols in ((e01, [0, 1]), (e12, [1, 2]), (e20, [2, 0])):
        groups.append(Fw[mk & ~full][:, cols])
    del e01, e12, e20, full
    counts = [len(g) for g in groups]
    indices = np.concatenate([g.ravel() for g in groups]).astype(np.int32, copy=False)
    del groups
    nodes = sum(counts)
    indptr = np.empty(n + nodes + 1, np.int64 if len(indices) >= 1 << 31 else np.int32)
    indptr[: n + 1] = 0
    np.cumsum(np.repeat(np.array([3, 2, 2, 2]), counts), out=indptr[n + 1 :])
    A = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n + nodes, n + nodes))
    k, label = connected_components(A, directed=False)
    return int(k), label[:n]


def _coarsen(Fw: np.ndarray, cell: np.ndarray, label: np.ndarray, k: int) -> tuple[int, np.ndarray]:
    """:func:`_pieces` for cells that are unions of the cells ``label``'s k pieces were split by
    (an octree with a larger bound m: every finer cell lies in one of its cells): the finer pieces
    joined by the faces' edges inside a cell → (count, (n,) label). The same partition as a new
    split, from a graph on k nodes."""
    L, KF = label[Fw], cell[Fw]
    rows, cols = [], []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        mk = (KF[:, i] == KF[:, j]) & (L[:, i] != L[:, j])
        rows.append(L[mk, i])
        cols.append(L[mk, j])
    del L, KF
    r, c = np.concatenate(rows), np.concatenate(cols)
    A = sp.coo_matrix((np.ones(len(r)), (r, c)), shape=(k, k)).tocsr()
    k2, merged = connected_components(A, directed=False)
    return int(k2), merged[label]


def build_proxy(V: np.ndarray, parts: list, target: int = PROXY_VERTICES) -> Proxy:
    """Cluster the input to about ``target`` vertices (see the module notes).

    Parameters
    ----------
    V : (n, 3) float
    parts : list of (str, (m_i, 3) int)
    target : int
    """
    V = np.asarray(V, float)
    lo, hi = V.min(0), V.max(0)
    size = float(np.linalg.norm(hi - lo))
    rep, U = _weld_packed(V, WELD_TOL * size)
    rep = rep.astype(np.int32 if len(U) < 1 << 31 else np.int64, copy=False)
    faces = [np.asarray(f).reshape(-1, 3) for _, f in parts]
    Fw = np.concatenate([rep[f] for f in faces])
    part_of = np.repeat(np.arange(len(parts), dtype=np.int32), [len(f) for f in faces])
    del faces
    keep = (Fw[:, 0] != Fw[:, 1]) & (Fw[:, 1] != Fw[:, 2]) & (Fw[:, 2] != Fw[:, 0])
    if not keep.all():
        Fw, part_of = Fw[keep], part_of[keep]
    del keep
    # octree cells in the principal axes of the welded points (a rotated input gives the same
    # cells), centred on the box there (mirror-symmetric about its mid-planes), finest 2**-20 of it
    # (einsum, not BLAS: a tall (n, 3) product through a threaded BLAS costs seconds on a busy machine)
    X = U - U.mean(0)
    S = X[:: max(1, len(X) // 200_000)]
    X = np.einsum("ij,jk->ik", X, np.linalg.eigh(np.einsum("ij,ik->jk", S, S))[1])
    del S
    xlo, xhi = X.min(0), X.max(0)
    half = 0.5 * float((xhi - xlo).max()) * (1 + 1e-9) or 1.0
    t = (X - 0.5 * (xlo + xhi)) / (2 * half)
    del X
    q = np.floor(t * (1 << MORTON_BITS)).astype(np.int64) + (1 << (MORTON_BITS - 1))
    q = np.clip(q, 0, (1 << MORTON_BITS) - 1)
    code = _morton(q)
    del q
    # vertices on a mid-plane (common: a modelled head's centre line) would fall on one side of it,
    # and their mirror images on the same side: they get cells of their own instead
    mid = np.abs(t) < 1e-9
    for ax in range(3):
        code |= mid[:, ax].astype(np.int64) << (3 * MORTON_BITS + ax)
    del t, mid
    order = np.argsort(code)  # equal codes share every cell: their order does not matter
    cs = code[order]
    del code
    # cells of at most m vertices keep the input's vertex density (what the vertex-counting
    # decisions see: average linkage, k-means). m from the count of clusters: cells aimed at
    # target / (clusters per cell), that ratio measured by the split itself (1 at first): a
    # split again (at most three in all) while the count is off by more than 5 %
    m = 2.5 * len(U) / max(target, 1)
    ratio, fine = 1.0, None
    cell = np.empty(len(U), np.int32 if len(U) < 1 << 31 else np.int64)
    for _ in range(3):
        goal = target / ratio
        for _ in range(3):
            starts = _octree_cells(cs, m)
            n_cells = len(starts)
            if abs(n_cells - goal) < 0.05 * goal or m <= 1:
                break
            m = max(1.0, m * n_cells / goal)
        cell[order] = np.repeat(starts, np.diff(np.append(starts, len(cs))))
        del starts
        # clusters: the connected pieces of the surface inside each cell (coarser cells than a
        # split already made: its pieces merged, not a new split)
        if fine is not None and m >= fine[0]:
            n_p, label = _coarsen(Fw, cell, fine[2], fine[1])
        else:
            n_p, label = _pieces(Fw, cell, len(U))
            fine = (m, n_p, label)
        if abs(n_p - target) < 0.05 * target or m <= 1:
            break
        ratio = n_p / n_cells
        m = max(1.0, m * n_p / target)
    del order, cs, cell, fine
    # number the clusters in the order of their first input vertex (not the weld's sorted order):
    # the proxy then depends on the input's vertex order only, which mirroring or moving keeps
    cluster = label[rep]
    first_in = np.full(n_p, len(V), np.int64)
    np.minimum.at(first_in, cluster, np.arange(len(V)))
    rank = np.empty(n_p, np.int64)
    rank[np.argsort(first_in)] = np.arange(n_p)  # first_in: distinct
    label = rank[label]
    cluster = rank[cluster]
    counts = np.bincount(label, minlength=n_p).astype(float)
    P = np.stack([np.bincount(label, weights=U[:, k], minlength=n_p) for k in range(3)], axis=1)
    P /= counts[:, None]
    Fp = label[Fw]
    del Fw
    ok = (Fp[:, 0] != Fp[:, 1]) & (Fp[:, 1] != Fp[:, 2]) & (Fp[:, 2] != Fp[:, 0])
    Fp, part_of = Fp[ok], part_of[ok]
    lo_, hi_ = Fp.min(1), Fp.max(1)
    code = (lo_ * n_p + (Fp.sum(1) - lo_ - hi_)) * n_p + hi_  # the sorted corners; n_p < 2**21
    first, _ = _unique_first(code)
    first.sort()  # the first input face of each proxy triangle, in input order
    Fp, part_of = Fp[first], part_of[first]  # part_of stays ascending: the parts in input order
    bounds = np.searchsorted(part_of, np.arange(len(parts) + 1))
    pparts = [(name, Fp[bounds[i] : bounds[i + 1]]) for i, (name, _) in enumerate(parts)]
    return Proxy(V=P, parts=pparts, cluster=cluster, spacing=float(m))


# ----------------------------------------------------------------------------- closest points


class _Triangles:
    """Per-triangle constants of the closest-point test, as 1-D arrays (fast gathers): corner A,
    edges e0 = B − A and e1 = C − A (each ``(3, m)``), their Gram matrix and |C − B|²."""

    def __init__(self, P: np.ndarray, F: np.ndarray):
        A, B, C = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
        e0, e1 = B - A, C - A
        self.A, self.e0, self.e1 = A.T.copy(), e0.T.copy(), e1.T.copy()
        self.g00 = np.einsum("ij,ij->i", e0, e0)
        self.g01 = np.einsum("ij,ij->i", e0, e1)
        self.g11 = np.einsum("ij,ij->i", e1, e1)
        self.g22 = self.g00 - 2 * self.g01 + self.g11
        det = self.g00 * self.g11 - self.g01**2
        self.ok = det > 1e-12 * np.maximum(self.g00 * self.g11, 1e-300)  # not degenerate
        self.idet = np.where(self.ok, 1.0 / np.where(self.ok, det, 1.0), 0.0)


def _safe_div(a, b):
    return np.where(b > 0, a / np.where(b > 0, b, 1.0), 0.0)


def closest_on_triangles(X: np.ndarray, T: _Triangles, f: np.ndarray):
    """Closest point of each X (k, 3) on triangle f (k,) of T → (k, 3) barycentrics, (k,) d².

    The nearest of four candidates: the projection onto the triangle's plane when it falls
    inside, and the clamped projections onto the three edges (every distance from dot products
    with the precomputed edges, so a pair costs a few dozen flops). Degenerate triangles: edges only.
    """
    d1, d2, pp, u, v, best = _plane(X, None, T, f)
    g00, g11, g22 = T.g00[f], T.g11[f], T.g22[f]
    bary = np.stack([1.0 - u - v, u, v], axis=1)
    # the edges AB, AC and BC: |ap − t e|² = |ap|² − 2 t (ap·e) + t² |e|²
    d3 = d2 - d1 - T.g01[f] + g00  # (X − B)·(C − B)
    edges = ((d1, g00, pp, (0, 1)), (d2, g11, pp, (0, 2)), (d3, g22, pp - 2 * d1 + g00, (1, 2)))
    for dot, ee, base, (i, j) in edges:
        t = np.clip(_safe_div(dot, ee), 0.0, 1.0)
        dist = base - 2 * t * dot + t * t * ee
        better = dist < best
        best = np.where(better, dist, best)
        row = np.zeros((int(better.sum()), 3))
        row[:, i], row[:, j] = 1.0 - t[better], t[better]
        bary[better] = row
    return bary, np.maximum(best, 0.0)


def _plane(X: np.ndarray, q: np.ndarray | None, T: _Triangles, f: np.ndarray):
    """The shared first half of the point-triangle distance, for the points ``X[q]`` (``X`` with
    ``q`` None) against triangles ``f``: the dot products d1 = ap·e0, d2 = ap·e1, pp = |ap|², the
    plane coordinates (u, v) from the 2 × 2 Gram system, and the squared distance to the plane
    where the foot lies inside the triangle (inf elsewhere)."""
    ap = X[:, 0] if q is None else X[:, 0][q]
    ap = ap - T.A[0][f]
    d1 = ap * T.e0[0][f]
    d2 = ap * T.e1[0][f]
    pp = ap * ap
    for ax in (1, 2):
        ap = (X[:, ax] if q is None else X[:, ax][q]) - T.A[ax][f]
        d1 += ap * T.e0[ax][f]
        d2 += ap * T.e1[ax][f]
        pp += ap * ap
    g00, g01, g11 = T.g00[f], T.g01[f], T.g11[f]
    idet = T.idet[f]
    u = (g11 * d1 - g01 * d2) * idet
    v = (g00 * d2 - g01 * d1) * idet
    inside = T.ok[f] & (u >= 0) & (v >= 0) & (u + v <= 1)
    plane = pp - 2 * (u * d1 + v * d2) + (u * u * g00 + 2 * u * v * g01 + v * v * g11)
    return d1, d2, pp, u, v, np.where(inside, plane, np.inf)


def _pair_d2(X: np.ndarray, q: np.ndarray, T: _Triangles, f: np.ndarray) -> np.ndarray:
    """Squared distance of each X[q] to triangle f → (k,): the arithmetic of
    :func:`closest_on_triangles` (the same numbers, bit for bit) without the barycentrics."""
    d1, d2, pp, _, _, best = _plane(X, q, T, f)
    g00, g11, g22 = T.g00[f], T.g11[f], T.g22[f]
    d3 = d2 - d1 - T.g01[f] + g00
    for dot, ee, base in ((d1, g00, pp), (d2, g11, pp), (d3, g22, pp - 2 * d1 + g00)):
        t = np.clip(_safe_div(dot, ee), 0.0, 1.0)
        np.minimum(best, base - 2 * t * dot + t * t * ee, out=best)
    return np.maximum(best, 0.0)


def surface_distance(X: np.ndarray, P: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Distance (k,) of each point X (k, 3) to the surface (P, F), by testing every triangle
    (for small sets: k · m pairs, in blocks of ``LOCATE_CHUNK`` points)."""
    T = _Triangles(P, F)
    out = np.full(len(X), np.inf)
    if len(F) == 0:
        return out
    step = max(1, LOCATE_CHUNK * 8 // max(len(F), 1))
    for a in range(0, len(X), step):
        Xa = X[a : a + step]
        q = np.repeat(np.arange(len(Xa)), len(F))
        f = np.tile(np.arange(len(F)), len(Xa))
        out[a : a + step] = np.sqrt(_pair_d2(Xa, q, T, f).reshape(len(Xa), len(F)).min(1))
    return out


def locate(V: np.ndarray, proxy: Proxy) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of every input vertex on the proxy triangles around its own cluster.

    Returns
    -------
    tri : (n, 3) int
        Corners of the chosen proxy triangle; a vertex whose cluster has no triangle gets
        ``(c, c, c)``.
    bary : (n, 3) float
        Its barycentric coordinates (≥ 0, sum 1).
    """
    n = len(V)
    Fp = proxy.F
    T = _Triangles(proxy.V, Fp)
    deg = np.bincount(Fp.ravel(), minlength=len(proxy.V))
    start = np.concatenate([[0], np.cumsum(deg)])
    ring = np.argsort(Fp.ravel(), kind="stable") // 3  # faces around each proxy vertex, CSR
    tri = np.repeat(proxy.cluster[:, None], 3, axis=1)
    bary = np.zeros((n, 3))
    bary[:, 0] = 1.0
    for a in range(0, n, LOCATE_CHUNK):
        rows = np.arange(a, min(a + LOCATE_CHUNK, n))
        c = proxy.cluster[rows]
        k = deg[c]
        has = k > 0
        rows, c, k = rows[has], c[has], k[has]
        if len(rows) == 0:
            continue
        q = np.repeat(np.arange(len(rows)), k)
        seg = np.cumsum(k) - k
        f = ring[np.repeat(start[c] - seg, k) + np.arange(k.sum())]
        # the distances of every pair first, the barycentrics of each vertex's nearest only
        X = V[rows]
        d2 = _pair_d2(X, q, T, f)
        # the nearest candidate of each vertex (ties: the first, the lowest face number)
        hit = np.flatnonzero(d2 == np.minimum.reduceat(d2, seg)[q])
        f = f[hit[np.r_[True, q[hit][1:] != q[hit][:-1]]]]
        b, _ = closest_on_triangles(X, T, f)
        tri[rows] = Fp[f]
        bary[rows] = np.clip(b, 0.0, 1.0)
    bary /= bary.sum(1, keepdims=True)
    return tri, bary


def carry_influences(
    tri: np.ndarray, bary: np.ndarray, joints: np.ndarray, weights: np.ndarray, k: int = MAX_INFLUENCES
) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric blend of the corners' influences → (n, k) joints and weights.

    The three corners' rows (each up to k influences) scaled by the barycentrics are merged per
    joint; the k largest are kept, faded continuously (w → w (1 − (c / w)²), c the (k+1)-th largest:
    :func:`facebones.weights.taper_to_top`), weights below ``WEIGHT_CLIP`` dropped, the row renormalised
    (largest first, unused slots joint 0 weight 0, as :func:`facebones.weights.top_influences`).

    Packed-key sorts on a block's columns: each row's 3k entries are ordered by one small-integer
    key (joint, then slot) and merged run by run; the k largest merged weights come from one sort of
    the weights' bit patterns with the slot in their 4 lowest bits (ties, and weights equal to
    2⁻⁴⁸ relative: the lower joint first).
    """
    n = len(tri)
    m = 3 * joints.shape[1]  # entries per row
    JT = np.ascontiguousarray(joints.T)
    WT = np.ascontiguousarray(weights.T, dtype=float)
    nb = int(joints.max()) + 1 if joints.size else 1
    sb = max(1, (m - 1).bit_length())  # bits of a slot
    low = (1 << sb) - 1
    kdt = np.int16 if nb << sb < 1 << 15 else np.int32 if nb << sb < 1 << 31 else np.int64
    slots = np.arange(m, dtype=kdt)[:, None]
    rank = (low - np.arange(m, dtype=np.int64))[:, None]  # larger for a lower slot
    out_j = np.zeros((n, k), np.int64)
    out_w = np.zeros((n, k))
    for a in range(0, n, CHUNK):
        tT = np.ascontiguousarray(tri[a : a + CHUNK].T)
        r = tT.shape[1]
        cols = np.arange(r)
        J = np.take(JT, tT, axis=1).reshape(m, r)  # (m, r): entry i·3 + corner
        W = (np.take(WT, tT, axis=1) * bary[a : a + CHUNK].T).reshape(m, r)
        key = _sort_columns((J.astype(kdt) << sb) | slots)  # by joint, then slot
        Ws = W.ravel()[(key & low).astype(np.intp) * r + cols]
        Js = key >> sb
        # merge equal joints: each run's total on its last slot, 0 on the others
        Wm = np.empty((m, r))
        acc = Ws[0]
        for s in range(1, m):
            same = Js[s] == Js[s - 1]
            Wm[s - 1] = np.where(same, 0.0, acc)
            acc = np.where(same, acc + Ws[s], Ws[s])
        Wm[m - 1] = acc
        # the k + 1 largest (Wm ≥ 0: its bit pattern orders like the number)
        top = _sort_columns((Wm.view(np.int64) & ~low) | rank)[: -k - 2 : -1]
        pos = (low - (top & low)) * r + cols  # (k + 1, r) flat positions in Wm / Js
        w = Wm.ravel()[pos[:k]]
        j = Js.ravel()[pos[:k]].astype(np.int64)
        # faded to the k largest continuously, as weights.taper_to_top does on the proxy
        t = fade_to_cut(w, Wm.ravel()[pos[k]])
        w = np.where(t.sum(0) > 0, t, w)
        w = np.where(w >= WEIGHT_CLIP, w, 0.0)
        w[0] = np.where(w.sum(0) > 0, w[0], 1.0)
        w = w / w.sum(0)
        out_w[a : a + CHUNK] = w.T
        out_j[a : a + CHUNK] = np.where(w > 0, j, 0).T
    return out_j, out_w


def _merge_network(n: int) -> list[tuple[int, int]]:
    """Batcher's odd-even merge sort on n slots: compare-exchange pairs (i < j), in order.

    Built for the next power of two; pairs touching a slot ``>= n`` are dropped (those slots would
    hold +inf, which a compare-exchange never moves), so it sorts any n values.
    """
    size = 1 << max(0, (n - 1).bit_length())
    pairs = []
    p = 1
    while p < size:
        k = p
        while k >= 1:
            for j in range(k % p, size - k, 2 * k):
                for i in range(min(k, size - j - k)):
                    a, b = i + j, i + j + k
                    if a // (2 * p) == b // (2 * p) and b < n:
                        pairs.append((a, b))
            k //= 2
        p *= 2
    return pairs


_NETWORKS: dict[int, list] = {}


def _sort_columns(a: np.ndarray) -> np.ndarray:
    """``np.sort(a, axis=0)`` of a short (m, r) array by a sorting network on its rows: a minimum
    and a maximum per compare-exchange over r values, instead of r sorts of m values (4x faster
    for m = 12). Returns a new array."""
    net = _NETWORKS.get(len(a))
    if net is None:
        net = _NETWORKS[len(a)] = _merge_network(len(a))
    out = a.copy()
    for i, j in net:
        lo = np.minimum(out[i], out[j])
        np.maximum(out[i], out[j], out=out[j])
        out[i] = lo
    return out


def nearest_corner(tri: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """(n,) the corner of ``tri`` with the largest barycentric (the proxy vertex an input vertex
    takes its group labels from)."""
    return tri[np.arange(len(tri)), np.argmax(bary, axis=1)]
