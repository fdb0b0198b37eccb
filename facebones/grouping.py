"""Depth grouping of head vertices (paper Sec. 3.1): exact average linkage in 1-D.

Lin & Cheng group the vertices of a head along the depth axis by agglomerative
clustering with *average linkage*,

    d_avg(Ci, Cj) = 1 / (ni nj) * sum_{v in Ci} sum_{v' in Cj} |v - v'|,

and cut the tree into 3 groups (face mask / middle / back). On one coordinate the
generic O(n^2)-memory algorithm (``scipy.cluster.hierarchy.linkage``) is not needed:
:func:`average_linkage_1d` returns the same dendrogram in O(n log n) time and O(n)
memory (heights equal up to float rounding; with exactly tied distances any of the
equally valid trees may be returned; the proof is in its docstring).

Approaches tried (2-core x86_64, uniform random depths, linkage + cut into 3 groups;
``bench/bench_grouping.py``, full table in ``bench/RESULTS_grouping.md``):

* ``scipy.cluster.hierarchy.linkage(x[:, None], "average")``: O(n^2) time and memory
  (condensed distance matrix): 11.9 s and ~1.7 GB peak at n = 20k;
  ``fastcluster.linkage`` 4.2 s, also O(n^2) memory. Neither is usable at 100k+.
* Greedy merging of the closest adjacent pair with a binary heap of gaps and a linked
  list, in pure Python (``_merge_sequential`` alone): exact and O(n log n), but the
  interpreter loop dominates: 0.16 s at 20k, 1.2 s at 100k, 17 s at 1M.
* Kept: vectorised rounds (numpy) merging every adjacent reciprocal-nearest-neighbour
  pair at once, with the heap as fallback only when a round merges < 1 % of the
  groups (adversarial input, e.g. exponentially spaced values) or < 256 groups are
  left: 0.0065 s at 20k (~1800x scipy), 0.03 s at 100k, 0.5 s and ~130 MB peak at 1M.
  The stable sorts use the default quicksort plus an integer re-sort of tied runs
  (~5x faster than ``kind="stable"`` on floats).

Public API: :func:`average_linkage_1d`, :func:`cut_tree_1d`, :class:`DepthGrouping`,
:func:`group_along`. All functions are pure: inputs are never modified.
"""

from __future__ import annotations

import heapq
import numbers
from dataclasses import dataclass

import numpy as np

from facebones.constants import DEPTH_GROUPS, MIDDLE_GROUPS
from facebones.errors import FacebonesError, count

__all__ = ["average_linkage_1d", "cut_tree_1d", "DepthGrouping", "group_along"]

# A vectorised round must merge at least this fraction of the remaining groups,
# otherwise the rest is finished by the sequential heap algorithm.
_MIN_ROUND_FRACTION = 0.01
# Below this many groups the heap is cheaper than numpy's per-call overhead.
_MIN_VECTOR_GROUPS = 256


# --------------------------------------------------------------------------- checks


def _check_x(x, name: str = "x") -> np.ndarray:
    """Validate a 1-D sample and return it as a new float64 array of shape (n,)."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "biuf":
        raise FacebonesError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.ndim != 1:
        raise FacebonesError(
            f"{name} must be a 1-D array of shape (n_samples,) or (n_samples, 1), got shape {arr.shape}"
        )
    if arr.shape[0] < 1:
        raise FacebonesError(f"{name} must contain at least 1 sample, got 0")
    out = np.array(arr, dtype=np.float64, copy=True)
    bad = ~np.isfinite(out)
    if bad.any():
        raise FacebonesError(
            f"{name} must be finite, got {int(bad.sum())} non-finite value(s) "
            f"(first at index {int(np.flatnonzero(bad)[0])})"
        )
    return out


def _check_n_clusters(k, n: int, name: str = "n_clusters") -> int:
    """Validate a group count ``k`` in [1, n] and return it as a Python int."""
    if isinstance(k, bool | np.bool_) or not isinstance(k, numbers.Integral):
        raise FacebonesError(f"{name} must be an int in [1, n_samples={n}], got {k!r}")
    k = int(k)
    if not 1 <= k <= n:
        raise FacebonesError(f"{name} must be an int in [1, n_samples={n}], got {k}")
    return k


def _check_linkage(Z, name: str = "Z") -> np.ndarray:
    """Light structural check of a linkage matrix; returns it as float64 (m, 4)."""
    arr = np.asarray(Z, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise FacebonesError(f"{name} must be a linkage matrix of shape (n_samples - 1, 4), got {arr.shape}")
    n = arr.shape[0] + 1
    ids = arr[:, :2]
    if arr.shape[0] and (
        not np.all(np.isfinite(ids))
        or np.any(ids != np.floor(ids))
        or ids.min() < 0
        or np.any(ids >= (n + np.arange(n - 1))[:, None])
    ):
        raise FacebonesError(
            f"{name} must hold cluster ids in [0, n + i) at row i (scipy linkage format), got invalid ids"
        )
    return arr


# ----------------------------------------------------------------------- algorithm


def _merge_rounds(m, c, key, n, cnt, merges, min_fraction, min_groups):
    """Vectorised rounds of simultaneous adjacent RNN merges.

    Parameters
    ----------
    m, c, key : ndarray, shape (G,)
        Means (float64, non-decreasing), sizes and node keys of the current groups in
        sorted order. Keys < n are leaves, ``n + j`` is the j-th merge created.
    n : int
        Number of leaves.
    cnt : int
        Number of merges already created.
    merges : list
        Receives one ``(key_a, key_b, height, size)`` tuple of arrays per round.
    min_fraction, min_groups : float, int
        Stop when a round would merge fewer than ``min_fraction * G`` groups or fewer
        than ``min_groups`` groups remain.

    Returns
    -------
    m, c, key : ndarray, shape (G',)
        Remaining groups (the input arrays are used as work space and overwritten).
    cnt : int
        Updated merge count.
    """
    even_all = (np.arange(max(m.size - 2, 0)) & 1) == 0
    while m.size > 1 and m.size >= min_groups:
        G = m.size
        g = m[1:] - m[:-1]  # (G-1,) gaps between adjacent groups, >= 0
        # Total order on gaps: (gap, parity of position). Neighbouring gaps never have
        # equal keys, so the strict local minima are disjoint pairs, and plateaus of
        # equal gaps (duplicates) still merge every other pair.
        even = even_all[: G - 2]
        lt_next = (g[:-1] < g[1:]) | ((g[:-1] == g[1:]) & even)  # key[i] < key[i+1]
        sel = np.ones(G - 1, dtype=bool)
        sel[:-1] &= lt_next
        sel[1:] &= ~lt_next
        idx = np.flatnonzero(sel)  # left group of each merged pair
        p = idx.size
        if p < min_fraction * G:
            break
        h = g[idx]
        ma, mb = m[idx], m[idx + 1]
        ca, cb = c[idx], c[idx + 1]
        cn = ca + cb
        mn = np.clip(ma + h * (cb / cn), ma, mb)  # weighted mean, kept inside [ma, mb]
        merges.append((key[idx], key[idx + 1], h, cn))
        m[idx] = mn  # in place: the working arrays belong to the caller's private state
        c[idx] = cn
        key[idx] = n + cnt + np.arange(p)
        cnt += p
        keep = np.ones(G, dtype=bool)
        keep[idx + 1] = False
        m, c, key = m[keep], c[keep], key[keep]
    return m, c, key, cnt


def _merge_sequential(m, c, key, n, cnt, merges):
    """Greedy merging of the closest adjacent pair with a heap (exact, O(G log G)).

    Parameters
    ----------
    m, c, key : ndarray, shape (G,)
        Means (non-decreasing), sizes and node keys of the groups in sorted order.
    n, cnt : int
        Number of leaves and number of merges already created.
    merges : list
        Receives one ``(key_a, key_b, height, size)`` tuple of arrays.

    Returns
    -------
    cnt : int
        Updated merge count.
    """
    G = int(m.size)
    if G < 2:
        return cnt
    m = m.tolist()
    c = c.tolist()
    key = key.tolist()
    prv = list(range(-1, G - 1))
    nxt = list(range(1, G + 1))
    nxt[-1] = -1
    ver = [0] * G
    heap = [(m[i + 1] - m[i], i, i + 1, 0, 0) for i in range(G - 1)]
    heapq.heapify(heap)
    out_a, out_b, out_h, out_s = [], [], [], []
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        h, i, j, vi, vj = pop(heap)
        if ver[i] != vi or ver[j] != vj:
            continue  # stale: one side was merged since this gap was pushed
        ci, cj = c[i], c[j]
        cn = ci + cj
        mi, mj = m[i], m[j]
        mn = min(max(mi + h * (cj / cn), mi), mj)
        out_a.append(key[i])
        out_b.append(key[j])
        out_h.append(h)
        out_s.append(cn)
        m[i], c[i], key[i] = mn, cn, n + cnt
        cnt += 1
        ver[i] += 1
        ver[j] = -1  # dead
        nj = nxt[j]
        nxt[i] = nj
        if nj != -1:
            prv[nj] = i
            push(heap, (m[nj] - mn, i, nj, ver[i], ver[nj]))
        pi = prv[i]
        if pi != -1:
            push(heap, (mn - m[pi], pi, i, ver[pi], ver[i]))
    merges.append(
        (
            np.asarray(out_a, dtype=np.int64),
            np.asarray(out_b, dtype=np.int64),
            np.asarray(out_h, dtype=np.float64),
            np.asarray(out_s, dtype=np.int64),
        )
    )
    return cnt


def _argsort_stable(v: np.ndarray) -> np.ndarray:
    """Stable argsort of a 1-D array (ties keep index order), faster than ``kind="stable"``.

    Sorts with the default (unstable, ~5x faster) algorithm, then, only if there are
    ties, reorders each run of equal values by index with one integer sort.
    """
    n = v.shape[0]
    order = np.argsort(v)
    if n < 2:
        return order
    sv = v[order]
    new_run = np.empty(n, dtype=bool)
    new_run[0] = True
    np.not_equal(sv[1:], sv[:-1], out=new_run[1:])
    if new_run.all():
        return order
    run = np.cumsum(new_run) - 1  # run id of each sorted position, non-decreasing
    return order[np.argsort(run * n + order)]


def _linkage(x, min_fraction=_MIN_ROUND_FRACTION, min_groups=_MIN_VECTOR_GROUPS) -> np.ndarray:
    """Average linkage of validated float64 values ``x`` (n,); see :func:`average_linkage_1d`."""
    n = x.shape[0]
    if n == 1:
        return np.zeros((0, 4), dtype=np.float64)
    order = _argsort_stable(x)
    m = x[order]
    c = np.ones(n, dtype=np.int64)
    key = order.astype(np.int64)
    merges: list = []
    m, c, key, cnt = _merge_rounds(m, c, key, n, 0, merges, min_fraction, min_groups)
    cnt = _merge_sequential(m, c, key, n, cnt, merges)
    a = np.concatenate([t[0] for t in merges])
    b = np.concatenate([t[1] for t in merges])
    h = np.concatenate([t[2] for t in merges])
    s = np.concatenate([t[3] for t in merges])
    # Index in these arrays = creation order, children always before parents. Parents
    # are never lower than their children (monotonicity, also in floating point), so a
    # stable sort by height keeps every child before its parent.
    perm = _argsort_stable(h)
    rank = np.empty(n - 1, dtype=np.int64)
    rank[perm] = np.arange(n - 1)
    a, b, h, s = a[perm], b[perm], h[perm], s[perm]
    for ids in (a, b):
        inner = ids >= n
        ids[inner] = n + rank[ids[inner] - n]
    Z = np.empty((n - 1, 4), dtype=np.float64)
    Z[:, 0] = np.minimum(a, b)
    Z[:, 1] = np.maximum(a, b)
    Z[:, 2] = h
    Z[:, 3] = s
    return Z


def average_linkage_1d(x) -> np.ndarray:
    """Exact average-linkage dendrogram of 1-D values in O(n log n).

    Parameters
    ----------
    x : array_like, shape (n,) or (n, 1)
        Finite real values (e.g. the depth coordinate of the vertices), n >= 1.

    Returns
    -------
    Z : ndarray, shape (n - 1, 4), float64
        Linkage matrix in ``scipy.cluster.hierarchy.linkage`` format: row i merges the
        clusters ``Z[i, 0] < Z[i, 1]`` (ids < n are the samples, ``n + i`` is the cluster
        formed at row i) at height ``Z[i, 2]`` into a cluster of ``Z[i, 3]`` samples.
        Rows are sorted by non-decreasing height. It equals
        ``linkage(x[:, None], method="average")`` up to rounding of the heights (and the
        order of equal-height merges). For n = 1 the shape is (0, 4).

    Raises
    ------
    FacebonesError
        If ``x`` is not 1-D, empty, not numeric or not finite.

    Notes
    -----
    **Why it is exact.** Write ``A < B`` when every value of A is <= every value of B.

    1. *Mean difference.* If ``A < B`` then ``|v - v'| = v' - v`` for every pair, so
       ``d_avg(A, B) = 1/(nA nB) sum_A sum_B (v' - v) = mean(B) - mean(A)``.
    2. *Additivity.* For ``A < B < C``: ``d_avg(A, C) = mean(C) - mean(A) =
       d_avg(A, B) + d_avg(B, C)``, which is >= each term (> when both gaps are > 0).
    3. *Groups are intervals.* Induction on the merges: singletons are intervals of the
       sorted values. If the current groups are intervals ``C1 < ... < CG`` with gaps
       ``g_t = mean(C_{t+1}) - mean(C_t) >= 0``, then for j >= i + 2,
       ``d_avg(Ci, Cj) = g_i + ... + g_{j-1} >= g_i`` by 2, so the closest pair can
       always be taken adjacent; merging two adjacent intervals gives an interval. (A
       non-adjacent pair can only tie for the minimum delta if ``(j - i) delta <= delta``,
       i.e. delta = 0 and ``Ci..Cj`` are all equal values; swapping equal values makes
       it adjacent, so the heights and the partitions of the values are unchanged.)
    4. *Reducibility, monotone heights.* For average linkage
       ``d(A u B, C) = (nA d(A, C) + nB d(B, C)) / (nA + nB) >= min(d(A, C), d(B, C))``.
       When A, B is the closest pair this is >= d(A, B): a later merge is never lower,
       so the heights are non-decreasing and the rows can be sorted by height.
    5. *Simultaneous merges.* Call the adjacent pair (Ci, C_{i+1}) a local minimum if
       ``g_i <= g_{i-1}`` and ``g_i <= g_{i+1}``: the two groups are reciprocal nearest
       neighbours. While neither is merged, their left neighbour can only grow to the
       left (its mean can only decrease), so its gap to Ci stays >= g_{i-1} >= g_i, and
       likewise on the right. Hence merges below height g_i never involve Ci or
       C_{i+1} and see the same gaps whether or not the pair is merged first, and the
       greedy algorithm merges exactly this pair at height g_i. Merging all such pairs
       of a round at once (they are disjoint: strict local minima of the total order
       (gap, position parity) on gaps) therefore yields the same set of
       (children, height) merges as the greedy algorithm, the classical
       reciprocal-nearest-neighbour property of reducible linkages (Bruynooghe 1977;
       Murtagh 1983). Sorting the recorded merges by height (stable in creation order,
       so a child always precedes a parent of equal height) gives scipy's row order.

    **Algorithm.** Sort once; keep the means, sizes and node keys of the groups in
    sorted order; per round merge every local-minimum pair (vectorised; the merged mean
    is ``mean_a + gap * nb / (na + nb)``, the height is the gap computed in float64).
    When a round merges < 1 % of the groups (e.g. exponentially spaced values) or < 256
    groups remain, finish with a binary heap of adjacent gaps and a linked list.
    Complexity: O(n log n) for the sort, O(n) for the rounds (each removes >= 1 % of
    the groups, random data ~1/3), O(G log G) for the heap on the G groups left;
    memory O(n) (scipy needs the O(n^2) distance matrix).

    Examples
    --------
    >>> average_linkage_1d([0.0, 1.0, 5.0])
    array([[0. , 1. , 1. , 2. ],
           [2. , 3. , 4.5, 3. ]])
    """
    return _linkage(_check_x(x))


def _cut(Z: np.ndarray, x: np.ndarray, k: int) -> np.ndarray:
    """Partition after the first n - k merges of a valid ``Z``; labels ordered by mean."""
    n = x.shape[0]
    if k == n:
        roots = np.arange(n)
    else:
        anc = np.arange(2 * n - 1)
        low = n - k  # rows below the cut; nodes with id >= n + low are above it
        new = n + np.arange(low)
        anc[Z[:low, 0].astype(np.int64)] = new
        anc[Z[:low, 1].astype(np.int64)] = new
        # Pointer doubling: anc[j] -> highest ancestor below the cut, O(n log depth).
        while True:
            nxt = anc[anc]
            if np.array_equal(nxt, anc):
                break
            anc = nxt
        roots = anc[:n]
    uniq, inv = np.unique(roots, return_inverse=True)
    inv = inv.reshape(-1)
    sizes = np.bincount(inv, minlength=uniq.size)
    means = np.bincount(inv, weights=x, minlength=uniq.size) / sizes
    order = np.argsort(means, kind="stable")
    rank = np.empty(uniq.size, dtype=np.int64)
    rank[order] = np.arange(uniq.size)
    return rank[inv]


def cut_tree_1d(Z, x, k: int) -> np.ndarray:
    """Cut a dendrogram into ``k`` groups, numbered by increasing mean of ``x``.

    Parameters
    ----------
    Z : array_like, shape (n - 1, 4)
        Linkage matrix in scipy format with non-decreasing heights (e.g. from
        :func:`average_linkage_1d` or ``scipy.cluster.hierarchy.linkage``).
    x : array_like, shape (n,) or (n, 1)
        The clustered values; only used to order the groups.
    k : int
        Number of groups, 1 <= k <= n.

    Returns
    -------
    labels : ndarray, shape (n,), int64
        The partition after the first ``n - k`` merges (rows) of ``Z``, i.e. the same
        partition as ``fcluster(Z, k, "maxclust")`` whenever the heights at the cut are
        not tied (with a tie fcluster may return fewer than k groups; this returns
        exactly k). Label 0 is the group with the smallest mean of ``x``, 1 the next,
        and so on.

    Raises
    ------
    FacebonesError
        If the shapes disagree, ``x`` is not finite or ``k`` is not in [1, n].

    Notes
    -----
    O(n log n) time and O(n) memory: each sample's cluster is found by pointer doubling
    on the parent array of the merges below the cut.
    """
    xx = _check_x(x)
    ZZ = _check_linkage(Z)
    if ZZ.shape[0] + 1 != xx.shape[0]:
        raise FacebonesError(
            f"Z must have n_samples - 1 = {xx.shape[0] - 1} rows for x of {xx.shape[0]} samples, "
            f"got {ZZ.shape[0]}"
        )
    k = _check_n_clusters(k, xx.shape[0], name="k")
    return _cut(ZZ, xx, k)


# ----------------------------------------------------------------------- estimator


class EstimatorMixin:
    """scikit-learn's estimator conventions without scikit-learn (importing it cost 0.6 s at start-up):
    constructor arguments are the parameters (``get_params`` / ``set_params``), ``fit`` returns
    self, fitted attributes end in ``_``, ``fit_predict`` gives ``labels_``."""

    def get_params(self, deep: bool = True) -> dict:
        import inspect

        names = [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]
        return {n: getattr(self, n) for n in names}

    def set_params(self, **params):
        valid = self.get_params()
        for k, v in params.items():
            if k not in valid:
                raise ValueError(f"invalid parameter {k!r} for {type(self).__name__}; valid: {sorted(valid)}")
            setattr(self, k, v)
        return self

    def fit_predict(self, X, y=None, **kw) -> np.ndarray:
        return self.fit(X, **kw).labels_

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"


class DepthGrouping(EstimatorMixin):
    """Average-linkage grouping of 1-D values (scikit-learn style estimator).

    Parameters
    ----------
    n_clusters : int, default 3
        Number of groups (``facebones.constants.DEPTH_GROUPS``: face mask / middle / back).

    Attributes
    ----------
    linkage_ : ndarray, shape (n - 1, 4)
        The full merge history, scipy linkage format (:func:`average_linkage_1d`).
    heights_ : ndarray, shape (n - 1,)
        Merge heights ``linkage_[:, 2]``, non-decreasing.
    labels_ : ndarray, shape (n,), int64
        Group of each sample; 0 is the group with the lowest mean, then increasing.
    means_ : ndarray, shape (n_clusters,)
        Mean value of each group (increasing).
    sizes_ : ndarray, shape (n_clusters,), int64
        Number of samples in each group.
    n_samples_ : int
        Number of fitted samples.

    Examples
    --------
    >>> g = DepthGrouping(n_clusters=2).fit([0.0, 0.1, 5.0, 5.2, 0.2])
    >>> g.labels_
    array([0, 0, 1, 1, 0])
    >>> g.labels_for(5).tolist()
    [0, 1, 3, 4, 2]
    """

    def __init__(self, n_clusters: int = DEPTH_GROUPS):
        self.n_clusters = n_clusters

    def fit(self, x, y=None):
        """Build the dendrogram of ``x`` and cut it into ``n_clusters`` groups.

        Parameters
        ----------
        x : array_like, shape (n,) or (n, 1)
            Finite real values, n >= n_clusters.
        y : ignored

        Returns
        -------
        self : DepthGrouping
        """
        xx = _check_x(x)
        k = _check_n_clusters(self.n_clusters, xx.shape[0])
        self._x = xx
        self.n_samples_ = xx.shape[0]
        self.linkage_ = _linkage(xx)
        self.heights_ = self.linkage_[:, 2].copy()
        self.labels_ = _cut(self.linkage_, xx, k)
        self.sizes_ = np.bincount(self.labels_, minlength=k)
        self.means_ = np.bincount(self.labels_, weights=xx, minlength=k) / self.sizes_
        return self

    def labels_for(self, k: int) -> np.ndarray:
        """Labels for another group count from the stored merge history (no refit).

        Parameters
        ----------
        k : int
            Number of groups, 1 <= k <= n_samples.

        Returns
        -------
        labels : ndarray, shape (n,), int64
            Same as ``DepthGrouping(n_clusters=k).fit(x).labels_``.
        """
        if not hasattr(self, "linkage_"):
            raise FacebonesError("DepthGrouping is not fitted yet: call fit(x) before labels_for(k)")
        k = _check_n_clusters(k, self.n_samples_, name="k")
        return _cut(self.linkage_, self._x, k)

    def predict(self, x, k: int | None = None) -> np.ndarray:
        """Group of new values: the fitted ``k``-group cut's interval each value falls in.

        In 1-D each group of an average-linkage cut is an interval of the sorted samples; a value
        goes to the group whose interval holds it, and a value in the gap between two groups to
        the nearer group's edge (the gap's midpoint decides).

        Parameters
        ----------
        x : array_like, shape (m,) or (m, 1)
        k : int, optional
            Group count of the cut (default ``n_clusters``).

        Returns
        -------
        labels : ndarray, shape (m,), int64
            For the fitted samples, equal to :meth:`labels_for` (``k``).

        Examples
        --------
        >>> g = DepthGrouping(n_clusters=2).fit([0.0, 0.1, 5.0, 5.2, 0.2])
        >>> g.predict([-1.0, 2.0, 3.0, 9.0]).tolist()
        [0, 0, 1, 1]
        """
        labels = self.labels_for(self.n_clusters if k is None else k)
        n = int(labels.max()) + 1
        lo = np.array([self._x[labels == j].min() for j in range(n)])
        hi = np.array([self._x[labels == j].max() for j in range(n)])
        cuts = 0.5 * (hi[:-1] + lo[1:])  # groups are increasing intervals: 0 lowest mean
        return np.searchsorted(cuts, _check_x(x), side="right").astype(np.int64)


def group_along(V, axis: int, k: int = DEPTH_GROUPS) -> np.ndarray:
    """Group vertices by average linkage on one coordinate.

    Parameters
    ----------
    V : array_like, shape (n, 3)
        Vertex positions.
    axis : int
        Coordinate to group along: 0, 1 or 2 (e.g. 2 = depth in the head frame).
    k : int, default 3
        Number of groups.

    Returns
    -------
    labels : ndarray, shape (n,), int64
        Group of each vertex, 0 = lowest mean coordinate.

    Raises
    ------
    FacebonesError
        If V is not (n, 3), ``axis`` is not 0, 1 or 2, or ``k`` is not in [1, n].
    """
    VV = np.asarray(V)
    if VV.ndim != 2 or VV.shape[1] != 3:
        raise FacebonesError(f"V must be an array of shape (n_vertices, 3), got shape {VV.shape}")
    if isinstance(axis, bool | np.bool_) or not isinstance(axis, numbers.Integral) or not 0 <= axis <= 2:
        raise FacebonesError(f"axis must be an int in [0, 2], got {axis!r}")
    x = _check_x(VV[:, int(axis)], name=f"V[:, {int(axis)}]")
    k = _check_n_clusters(k, x.shape[0], name="k")
    return DepthGrouping(n_clusters=k).fit(x).labels_


# ----------------------------------------------------------------------------- the head's groups


@dataclass(frozen=True)
class HeadGroups:
    """The paper's depth grouping of a head and its middle split (head frame, welded vertices).

    Attributes
    ----------
    depth : (u,) int
        0 back, 1 middle, 2 face mask, −1 not grouped (inner parts, body below a bust cut).
    middle : (u,) int
        0 lower (neck), 1 upper, −1 elsewhere.
    body : (u,) bool
        Skin below the neck of a bust (shoulders).
    head_idx : (h,) int
        Grouped skin vertices.
    head, neck : (3,) float
        Head and neck joint positions through the middle split's upper and lower means
        (the skeleton stage moves them along the bones to the top of the neck).
    lower_mean : (3,) float
        Mean of the lower middle group.
    y_split : float
        Height between the middle split's groups.
    grouping : DepthGrouping
        The fitted depth grouping, with its merge history.
    """

    depth: np.ndarray
    middle: np.ndarray
    body: np.ndarray
    head_idx: np.ndarray
    head: np.ndarray
    neck: np.ndarray
    lower_mean: np.ndarray
    y_split: float
    grouping: DepthGrouping


def two_means_split(y: np.ndarray) -> float:
    """The exact two-means split of 1-D values y (n,), n ≥ 2: the threshold t between sorted
    neighbours minimising E = Σ_{y<t} (y − μ₀)² + Σ_{y>t} (y − μ₁)² (Otsu's threshold: it maximises
    the between-group term k(n − k)(μ₀ − μ₁)²), halfway between the two values it falls between.

    Examples
    --------
    >>> float(two_means_split(np.array([0.0, 0.1, 0.2, 5.0, 5.1])))
    2.6
    """
    ys = np.sort(np.asarray(y, float))
    n = len(ys)
    c = np.cumsum(ys)
    k = np.arange(1, n)
    between = k * (n - k) * (c[:-1] / k - (c[-1] - c[:-1]) / (n - k)) ** 2
    i = int(np.argmax(between))
    return 0.5 * float(ys[i] + ys[i + 1])


def _split_height(y: np.ndarray, labels: np.ndarray) -> float:
    """Height between the lower (label 0) and upper (label 1) groups."""
    return 0.5 * (float(y[labels == 0].max()) + float(y[labels == 1].min()))


def group_head(U: np.ndarray, skin: np.ndarray, kind: str, y_body: float | None) -> HeadGroups:
    """Paper steps 2–3: depth groups of the head skin, the middle group split upper/lower.

    Parameters
    ----------
    U : (u, 3) float
        Welded vertices in the head frame.
    skin : (s,) int
        Skin vertex indices.
    kind : {"head", "bust", "mask"}
    y_body : float or None
        Height below which a bust's skin is body (the face stage's neck cut), None for none.

    Returns
    -------
    HeadGroups
    """
    body = np.zeros(len(U), bool)
    if y_body is not None:
        body[skin[U[skin, 1] < y_body]] = True
    head_idx = skin[~body[skin]]
    H = U[head_idx]
    if len(np.unique(H[:, 1])) < MIDDLE_GROUPS:
        n = count(len(np.unique(H, axis=0)), "distinct vertex", "distinct vertices")
        raise FacebonesError(
            f"the head's skin has {n} at fewer than {MIDDLE_GROUPS} heights: the mesh is broken or "
            "degenerate, or not a head; check it in a viewer"
        )
    n_depth = min(DEPTH_GROUPS, len(np.unique(H[:, 2])))
    grouping = DepthGrouping(n_clusters=n_depth).fit(H[:, 2])
    depth = np.full(len(U), -1, np.int64)
    depth[head_idx] = grouping.labels_ + (DEPTH_GROUPS - n_depth)  # 0 back … 2 face
    middle = np.full(len(U), -1, np.int64)
    y_top, y_bot = float(H[:, 1].max()), float(H[:, 1].min())
    if kind == "mask":  # a face mask is all face; the head and neck sit behind it
        depth[head_idx] = 2
        zc = float(H[:, 2].min()) - 0.25 * float(np.ptp(H[:, 2]))
        head_p = np.array([0.0, float(H[:, 1].mean()), zc])
        neck_p = head_p - np.array([0.0, 0.35 * (y_top - y_bot), 0.0])
        return HeadGroups(depth, middle, body, head_idx, head_p, neck_p, neck_p, y_bot, grouping)
    mid = head_idx[depth[head_idx] == 1]
    if len(np.unique(U[mid, 1])) < MIDDLE_GROUPS:
        mid = head_idx
    mg = DepthGrouping(n_clusters=MIDDLE_GROUPS).fit(U[mid, 1]).labels_
    middle[mid] = mg
    y_split = _split_height(U[mid, 1], mg)
    up_mean = U[mid[mg == 1]].mean(0)
    lo_mean = U[mid[mg == 0]].mean(0)
    head_p = np.array([0.0, y_split, up_mean[2]])
    neck_p = lo_mean + (lo_mean - head_p)
    neck_p[0] = 0.0
    return HeadGroups(depth, middle, body, head_idx, head_p, neck_p, lo_mean, y_split, grouping)
