"""Stage 3: multi-density facial bones by k-means on the face mask (Lin & Cheng, Sec. 3.2).

Each face-mask vertex v joins the group with the nearest centroid; centroids move to the
group means; this repeats until no vertex changes group. The objective is the squared
error

    E = Σ_i Σ_{v ∈ C_i} ‖v − μ_i‖²,

whose minimiser for a fixed partition is the mean (∂E/∂μ_p = −2 Σ_{v∈C_p} (v − μ_p) = 0).
"The initial centroids are chosen from dense regions so that they are well separated":
each run seeds with a density-weighted farthest-point draw (a vertex's density is
1 / r₈³, r₈ the distance to its 8th nearest neighbour; the next seed is drawn ∝ density × squared distance to
the seeds so far, k-means++ with a density prior). Several runs; the lowest E is kept.

Notes (ICT face mask, 11k vertices, k = 20, 8 runs): scikit-learn's
``KMeans(init=array, n_init=1, algorithm="lloyd", tol=0)`` took 6.7 s for the 8 runs here
(per-fit thread-pool overhead dominates); NumPy Lloyd iterations with a BLAS distance
product 4.2 s (a skinny (n,3)@(3,k) product is slow here), with explicit differences 1.3 s;
scipy's C nearest-centroid ``vq`` for the assignment step is used now. All give the same
centroids and labels as scikit-learn from the same seeds (a test checks it).
"""

from __future__ import annotations

import numpy as np
from scipy.cluster.vq import vq
from scipy.spatial import cKDTree

from .constants import DEFAULT_SEED, KMEANS_MAX_ITER, KMEANS_MAX_POINTS, KMEANS_RUNS, KMEANS_TOL
from .errors import FacebonesError, count
from .grouping import EstimatorMixin

#: Fewer distinct face-mask points than a face's basic landmarks (four eye corners, two brows, nose tip,
#: two alar points, two mouth corners, chin) is no face: a broken or degenerate mesh, not a bone count.
MIN_FACE_MASK = 12
DENSITY_NEIGHBOURS = 8  # density ∝ 1 / r_8^d, r_8 = distance to the 8th nearest neighbour


def _subsample(X: np.ndarray, w, rng: np.random.Generator, max_points: int):
    """A random subset of at most ``max_points`` points (kept in order) for the k-means runs; the best
    run is refined on every point afterwards. Returns (X, w, subsample size or None)."""
    if len(X) <= max_points:
        return X, w, None
    sub = np.sort(rng.choice(len(X), size=max_points, replace=False))
    return X[sub], (None if w is None else w[sub]), len(sub)


def lloyd(
    X: np.ndarray,
    init: np.ndarray,
    max_iter: int = KMEANS_MAX_ITER,
    sample_weight: np.ndarray | None = None,
    tol: float = 0.0,
    n_mid: int = 0,
    split_y: float | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Lloyd's iterations from ``init`` until no vertex changes group (or at most ``tol`` of them).

    With ``n_mid`` > 0 (the mirror-symmetric k-means on points folded onto x ≥ 0) the first
    ``n_mid`` centres are held on x = 0. On the folded half the nearest of the whole mirrored centre
    set is the nearest of these centres (a pair centre has x ≥ 0, so it is nearer than its mirror),
    and the mean of a pair centre's folded points minimises E over the whole face for that pair; a
    mid-line centre moves to its points' mean with x set to 0 (the constrained minimiser). So every
    iteration lowers the whole-face E.

    Parameters
    ----------
    X : (n, d) float
    init : (k, d) float
    max_iter : int
    sample_weight : (n,) float, optional
        Weights of the points (the centroid is the weighted mean).
    tol : float
        Stop when at most this share of the points changed group in an iteration (0: the paper's
        "no point is moving to another group anymore"). The centroids returned are always the
        means of the groups returned.
    n_mid : int
        Leading centres held on the plane x = 0.
    split_y : float, optional
        A line no group straddles: a point below y = ``split_y`` joins the nearest centre below it,
        a point above the nearest centre above it (:func:`assign`). A group's mean lies on its
        points' side, so a centre keeps its side and every iteration still lowers E.

    Returns
    -------
    centres : (k, d) float
    labels : (n,) int
    n_iter : int
    """
    C = np.array(init, dtype=float)
    C[:n_mid, 0] = 0.0
    k = len(C)
    labels = None
    n_iter = 0
    wts = np.ones(len(X)) if sample_weight is None else sample_weight
    for n_iter in range(1, max_iter + 1):  # noqa: B007 (the count is returned)
        new, dist = assign(X, C, split_y)
        if labels is not None:
            changed = int(np.count_nonzero(new != labels))
            if changed == 0:
                break
            last = changed <= tol * len(X)
        else:
            last = False
        labels = new
        counts = np.bincount(labels, weights=wts, minlength=k)
        sums = np.stack(
            [np.bincount(labels, weights=wts * X[:, j], minlength=k) for j in range(X.shape[1])], 1
        )
        empty = counts == 0
        C[~empty] = sums[~empty] / counts[~empty, None]
        if empty.any():  # re-seed an empty group at the vertex farthest from its centroid
            far = np.argsort(-dist)[: int(empty.sum())]
            C[empty] = X[far]
        C[:n_mid, 0] = 0.0
        if not empty.any() and last:
            break
    return C, labels, n_iter


def assign(X: np.ndarray, C: np.ndarray, split_y: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Nearest centre of each point and the distance to it; with ``split_y``, among the centres on the
    point's side of the line y = ``split_y`` (all centres when that side has none)."""
    if split_y is None:
        return vq(X, C, check_finite=False)
    labels = np.empty(len(X), np.int64)
    dist = np.empty(len(X))
    lo_c = C[:, 1] < split_y
    lo_p = X[:, 1] < split_y
    for side in (True, False):
        pts = np.flatnonzero(lo_p == side)
        if len(pts) == 0:
            continue
        cs = np.flatnonzero(lo_c == side)
        if len(cs) == 0:
            cs = np.arange(len(C))
        lab, d = vq(X[pts], C[cs], check_finite=False)
        labels[pts] = cs[lab]
        dist[pts] = d
    return labels, dist


def dense_seeds(X: np.ndarray, k: int, rng: np.random.Generator, density: np.ndarray) -> np.ndarray:
    """Initial centroids from dense, well-separated regions.

    Parameters
    ----------
    X : (n, d) float
    k : int
    rng : numpy Generator
    density : (n,) float
        Non-negative density of each point.

    Returns
    -------
    (k, d) float
    """
    first = race_draw(density, rng.exponential(size=len(X)))
    first = first if first >= 0 else int(rng.integers(len(X)))
    idx = [first]
    d2 = ((X - X[first]) ** 2).sum(1)
    for _ in range(1, k):
        nxt = race_draw(density * d2, rng.exponential(size=len(X)))
        nxt = nxt if nxt >= 0 else int(rng.integers(len(X)))
        idx.append(nxt)
        d2 = np.minimum(d2, ((X - X[nxt]) ** 2).sum(1))
    return X[np.asarray(idx)].copy()


class FaceKMeans(EstimatorMixin):
    """k-means with dense, well-separated seeds, best of several runs (scikit-learn conventions).

    Parameters
    ----------
    n_clusters : int
        Number of facial bones.
    n_init : int
        Number of runs; the one with the lowest squared error E is kept.
    max_iter : int
    random_state : int
        Seed; the result is deterministic for a given seed.
    tol : float
        Share of points allowed to change group in the last iteration (0 = exact convergence).
    max_points : int
        With more points than this, the runs use a random subsample of this size (their E scaled
        to all points) and the best run is refined by Lloyd iterations on every point.

    Attributes
    ----------
    cluster_centers_ : (k, 3) float
    labels_ : (n,) int
    inertia_ : float
        E of the kept run.
    run_inertias_ : (n_init,) float
        E of every run.
    n_iter_ : int
    subsample_ : int or None
        Size of the subsample the runs used (None: all points).
    init_ : (k, 3) float
        Initial centroids of the kept run (``lloyd(X, init_)`` reproduces it; so does scikit-learn's
        ``KMeans(init=init_, n_init=1, algorithm="lloyd", tol=0)``).
    """

    def __init__(
        self,
        n_clusters: int = 20,
        n_init: int = KMEANS_RUNS,
        max_iter: int = KMEANS_MAX_ITER,
        random_state: int = DEFAULT_SEED,
        tol: float = KMEANS_TOL,
        max_points: int = KMEANS_MAX_POINTS,
        split_y: float | None = None,
    ):
        self.split_y = split_y
        self.tol = tol
        self.max_points = max_points
        self.n_clusters = n_clusters
        self.n_init = n_init
        self.max_iter = max_iter
        self.random_state = random_state

    def _check(self, X, sample_weight) -> tuple[np.ndarray, np.ndarray | None]:
        """Validated (X, sample_weight) for :meth:`fit`."""
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or not np.isfinite(X).all():
            raise FacebonesError(f"X must be a finite (n, d) array, got shape {X.shape}")
        k = self.n_clusters
        if not isinstance(k, (int, np.integer)) or k < 1:
            raise FacebonesError(f"n_clusters must be a positive int, got {k!r}")
        n_distinct = len(np.unique(X, axis=0))
        if k > n_distinct:
            raise FacebonesError(
                f"n_clusters must be at most the number of distinct face vertices ({n_distinct}), got {k}; "
                "ask for fewer bones"
            )
        if not isinstance(self.n_init, (int, np.integer)) or self.n_init < 1:
            raise FacebonesError(f"n_init must be a positive int, got {self.n_init!r}")
        if sample_weight is not None:
            sample_weight = np.asarray(sample_weight, float)
            if (
                sample_weight.shape != (len(X),)
                or not np.isfinite(sample_weight).all()
                or (sample_weight < 0).any()
            ):
                raise FacebonesError(
                    f"sample_weight must be {len(X)} finite non-negative numbers, "
                    f"got shape {sample_weight.shape}"
                )
        return X, sample_weight

    def fit(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> FaceKMeans:
        """Fit on points X (n, d); ``sample_weight`` (n,) ≥ 0 weights E = Σ w ‖v − μ‖² (default 1)."""
        X, sample_weight = self._check(X, sample_weight)
        k = self.n_clusters
        rng = np.random.default_rng(self.random_state)
        full_X, full_w = X, sample_weight
        X, sample_weight, self.subsample_ = _subsample(X, sample_weight, rng, self.max_points)
        scale = len(full_X) / len(X)
        ext = float(np.ptp(X, axis=0).max()) or 1.0
        dist, _ = cKDTree(X).query(X, k=min(DENSITY_NEIGHBOURS + 1, len(X)))
        density = 1.0 / (dist[:, -1] + 1e-12 * ext) ** X.shape[1]
        best = None
        inertias = []
        for _ in range(self.n_init):
            init = dense_seeds(X, k, rng, density if sample_weight is None else density * sample_weight)
            C, labels, n_iter = lloyd(X, init, self.max_iter, sample_weight, self.tol, split_y=self.split_y)
            err = ((X - C[labels]) ** 2).sum(1)
            E = scale * float(err.sum() if sample_weight is None else (sample_weight * err).sum())
            inertias.append(E)
            if best is None or E < best[0]:
                best = (E, C, labels, n_iter, init)
        E, C, labels, n_iter, init = best
        if self.subsample_ is not None:
            C, labels, more = lloyd(full_X, C, self.max_iter, full_w, self.tol, split_y=self.split_y)
            err = ((full_X - C[labels]) ** 2).sum(1)
            E = float(err.sum() if full_w is None else (full_w * err).sum())
            n_iter += more
        self.cluster_centers_ = C
        self.labels_ = labels.astype(np.int64)
        self.inertia_ = E
        self.run_inertias_ = np.asarray(inertias)
        self.n_iter_ = int(n_iter)
        self.init_ = init
        return self


# ----------------------------------------------------------------------------- mirror-symmetric k-means


def mid_line_count(X: np.ndarray, k: int, sample_weight: np.ndarray | None = None) -> int:
    """How many of k bones sit on the mid-line x = 0: the rule of :class:`SymmetricFaceKMeans`.

    A bone's cell is about s = √(A / k) across, A the area of the face's front view (convex hull of
    the points' (x, y)); a centre is on the mid-line when its cell straddles it, so the expected
    number is k times the (weighted) share of the points in the strip |x| < s / 2. That number is
    rounded to the nearest count with the parity of k (k − n_mid bones come in pairs) and clipped to
    [k mod 2, k]: at least 1 for odd k, possibly 0 for even k when the face has no mid-line mass.

    Parameters
    ----------
    X : (n, 3) float
        Points in the head frame (x = 0 is the symmetry plane).
    k : int
    sample_weight : (n,) float, optional

    Returns
    -------
    int
    """
    X = np.asarray(X, float)
    w = np.ones(len(X)) if sample_weight is None else np.asarray(sample_weight, float)
    half = 0.5 * np.sqrt(_front_area(X) / k)
    tot = float(w.sum())
    share = float(w[np.abs(X[:, 0]) < half].sum()) / tot if tot > 0 else 0.0
    par = k % 2
    n_mid = par + 2 * int(np.floor(0.5 * (k * share - par) + 0.5))
    return int(min(max(n_mid, par), k))


def mirror_seeds(
    Xf: np.ndarray, n_mid: int, n_pair: int, rng: np.random.Generator, density: np.ndarray, half: float
) -> np.ndarray:
    """Initial centres of :class:`SymmetricFaceKMeans` on the folded points Xf (x ≥ 0).

    The same draw as :func:`dense_seeds` (first ∝ density, then ∝ density × squared distance to the
    seeds so far), each by an exponential race (:func:`race_draw`) over the points in the order given:
    first the ``n_mid`` mid-line seeds among the points of the strip x < ``half`` (all points when the
    strip is empty), projected to x = 0, then the ``n_pair`` pair seeds among all folded points.

    Returns
    -------
    (n_mid + n_pair, d) float
        Mid-line seeds first.
    """
    seeds = []
    d2 = np.full(len(Xf), np.inf)
    strip = Xf[:, 0] < half
    if not strip.any():
        strip = np.ones(len(Xf), bool)
    for j in range(n_mid + n_pair):
        pool = strip if j < n_mid else np.ones(len(Xf), bool)
        score = np.where(pool, density * (d2 if seeds else 1.0), 0.0)
        e = rng.exponential(size=len(Xf))  # one per point, so that the pool's edge moves no other's
        i = race_draw(score, e) if np.isfinite(score).all() else -1
        if i < 0:
            i = int(np.flatnonzero(pool)[rng.integers(int(pool.sum()))])
        c = Xf[i].copy()
        if j < n_mid:
            c[0] = 0.0
        seeds.append(c)
        d2 = np.minimum(d2, ((Xf - c) ** 2).sum(1))
    return np.asarray(seeds).reshape(n_mid + n_pair, Xf.shape[1])


def unfold_centres(C: np.ndarray, n_mid: int) -> tuple[np.ndarray, np.ndarray]:
    """Folded centres (mid-line first) → the whole set: mid-line, then each pair as (L at +x, R at −x).

    Returns
    -------
    centres : (n_mid + 2 n_pair, d) float
    pairs : (n_pair, 2) int
        Indices (L, R) of each mirrored pair in ``centres``; R is L with x negated exactly.
    """
    P = C[n_mid:]
    R = P.copy()
    R[:, 0] = -R[:, 0]
    n_pair = len(P)
    full = np.empty((n_mid + 2 * n_pair, C.shape[1]))
    full[:n_mid] = C[:n_mid]
    full[n_mid::2] = P
    full[n_mid + 1 :: 2] = R
    pairs = n_mid + 2 * np.arange(n_pair)
    return full, np.stack([pairs, pairs + 1], 1).reshape(n_pair, 2)


class SymmetricFaceKMeans(FaceKMeans):
    """Mirror-symmetric k-means: ``n_mid`` centres on the plane x = 0 and ``(k − n_mid) / 2`` pairs.

    The points (head frame, x = 0 the symmetry plane) are folded onto one half (x → |x|); Lloyd's
    iterations run there with the mid-line centres held on x = 0 (:func:`lloyd` with ``n_mid``), and the
    bones are the mid-line centres plus every pair centre and its exact mirror (x negated): k in
    all. Seeds, runs and the kept run follow :class:`FaceKMeans` (dense, well-separated seeds;
    ``n_init`` runs; subsampled runs refined on every point); E = Σ w ‖v − μ‖² is measured over the
    whole unfolded face, each point to the nearest of the whole mirrored centre set.

    Parameters
    ----------
    n_mid : int, optional
        Number of mid-line centres (same parity as ``n_clusters``); default :func:`mid_line_count`.
    Other parameters as :class:`FaceKMeans`.

    Attributes
    ----------
    cluster_centers_ : (k, 3) float
        Mid-line centres first (x = 0 exactly), then each pair as (L, R).
    labels_ : (n,) int
        Nearest centre of each (unfolded) point.
    inertia_, run_inertias_ : float, (n_init,) float
        Whole-face E of the kept run and of every run.
    n_mid_ : int
    pairs_ : (n_pair, 2) int
        Indices (L at +x, R at −x) of each pair in ``cluster_centers_``.
    init_ : (n_mid + n_pair, 3) float
        Folded seeds of the kept run (mid-line first).
    """

    def __init__(
        self,
        n_clusters: int = 20,
        n_init: int = KMEANS_RUNS,
        max_iter: int = KMEANS_MAX_ITER,
        random_state: int = DEFAULT_SEED,
        tol: float = KMEANS_TOL,
        max_points: int = KMEANS_MAX_POINTS,
        n_mid: int | None = None,
        split_y: float | None = None,
    ):
        super().__init__(n_clusters, n_init, max_iter, random_state, tol, max_points, split_y)
        self.n_mid = n_mid

    def fit(self, X: np.ndarray, sample_weight: np.ndarray | None = None) -> SymmetricFaceKMeans:
        """Fit on head-frame points X (n, 3); ``sample_weight`` (n,) ≥ 0 as in :meth:`FaceKMeans.fit`."""
        X, sample_weight = self._check(X, sample_weight)
        # a canonical point order (:func:`canonical_order`): the runs' draws (:func:`mirror_seeds`) do
        # not depend on the input's order, so a mirrored input (its points in another order) gets the
        # same folded centres and the rig comes out mirrored; nor on the frame's small errors, so a
        # head turned and scaled (its frame a tenth of a degree off the original's) gets the same seeds
        k = self.n_clusters
        perm = canonical_order(X, sample_weight)
        X = X[perm]
        sample_weight = None if sample_weight is None else sample_weight[perm]
        n_mid = mid_line_count(X, k, sample_weight) if self.n_mid is None else self.n_mid
        if not isinstance(n_mid, (int, np.integer)) or not 0 <= n_mid <= k or (k - n_mid) % 2:
            raise FacebonesError(
                f"n_mid must be in [0, {k}] with the parity of n_clusters ({k}), got {n_mid!r}"
            )
        n_pair = (k - n_mid) // 2
        rng = np.random.default_rng(self.random_state)
        full_X, full_w = X, sample_weight
        X, sample_weight, self.subsample_ = _subsample(X, sample_weight, rng, self.max_points)
        scale = len(full_X) / len(X)
        ext = float(np.ptp(X, axis=0).max()) or 1.0
        # density of the unfolded surface (folding would double it off the mid-line)
        dist, _ = cKDTree(X).query(X, k=min(DENSITY_NEIGHBOURS + 1, len(X)))
        density = 1.0 / (dist[:, -1] + 1e-12 * ext) ** X.shape[1]
        if sample_weight is not None:
            density = density * sample_weight
        half = 0.5 * np.sqrt(_front_area(X) / k)
        Xf = _fold(X)
        best = None
        inertias = []
        for _ in range(self.n_init):
            init = mirror_seeds(Xf, n_mid, n_pair, rng, density, half)
            C, _, n_iter = lloyd(Xf, init, self.max_iter, sample_weight, self.tol, n_mid, self.split_y)
            full, _ = unfold_centres(C, n_mid)
            E = scale * _whole_face_error(X, full, sample_weight, self.split_y)[0]
            inertias.append(E)
            if best is None or E < best[0]:
                best = (E, C, n_iter, init)
        E, C, n_iter, init = best
        if self.subsample_ is not None:
            C, _, more = lloyd(_fold(full_X), C, self.max_iter, full_w, self.tol, n_mid, self.split_y)
            n_iter += more
        full, pairs = unfold_centres(C, n_mid)
        E, labels = _whole_face_error(full_X, full, full_w, self.split_y)
        self.cluster_centers_ = full
        self.labels_ = np.empty_like(labels)
        self.labels_[perm] = labels
        self.inertia_ = E
        self.run_inertias_ = np.asarray(inertias)
        self.n_iter_ = int(n_iter)
        self.init_ = init
        self.n_mid_ = int(n_mid)
        self.pairs_ = pairs
        return self


#: Radii of :func:`canonical_order` are compared at this share of the points' extent: a point's rank
#: does not turn on float rounding (1e-16 relative) of a turned or scaled copy, while two surface points
#: this close in radius are, short of mirror twins (the same folded point), the same point.
ORDER_QUANTUM = 1e-9


def canonical_order(X: np.ndarray, sample_weight: np.ndarray | None = None) -> np.ndarray:
    """An order of points that a rigid motion, a scaling, a mirroring or a reordering leaves alone.

    By the distance to the points' centroid (at ``ORDER_QUANTUM`` of the extent), ties (mirror twins,
    points on a sphere) by the folded coordinates (x → |x|), then the weight. A sort by coordinates
    changes under any turn of the frame: a tenth of a degree reorders points of nearly equal x from
    the chin to the brow; a radius does not change under a motion.

    Parameters
    ----------
    X : (n, 3) float
        Points (head frame).
    sample_weight : (n,) float, optional

    Returns
    -------
    (n,) int
        A permutation of ``range(n)``.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.array([[0.0, 0, 0], [3, 0, 0], [-1, 0, 0], [0, 0.5, 0]])
    >>> Y = X[::-1] * [-1, 1, 1]  # mirrored, in another order: the same points in the same order
    >>> o, o2 = canonical_order(X), canonical_order(Y)
    >>> o.tolist(), bool((X[o] == Y[o2] * [-1, 1, 1]).all())
    ([0, 3, 2, 1], True)
    """
    X = np.asarray(X, float)
    if len(X) == 0:
        return np.zeros(0, np.int64)
    r = np.linalg.norm(X - X.mean(0), axis=1)
    ext = float(np.ptp(X, axis=0).max()) or 1.0
    q = np.round(r / (ORDER_QUANTUM * ext))
    Xf = _fold(X)
    w = np.zeros(len(X)) if sample_weight is None else sample_weight
    return np.lexsort((w, Xf[:, 2], Xf[:, 1], Xf[:, 0], q))


def race_draw(score: np.ndarray, e: np.ndarray) -> int:
    """One index drawn with probability ∝ ``score``, by an exponential race.

    Point i's time is e_i / s_i with e_i ~ Exp(1), one per point; the first to finish wins. The
    minimum of independent Exp(s_i) is the i-th with probability s_i / Σ s (Efraimidis & Spirakis
    2006, weighted random sampling), the distribution ``Generator.choice(p=score / Σ score)`` draws
    from by inverting the cumulative score. The inverse's pick moves whenever any score before it in
    the order changes, a little change of every score moving most draws; the race's winner changes
    only when its margin over the next finisher is smaller than the change (the log-time gap of the
    first two of many is about Exp(1): a one per cent change of the scores moves about one draw in a
    hundred).

    Parameters
    ----------
    score : (n,) float
        Non-negative scores (0: never drawn).
    e : (n,) float
        Exp(1) draws, one per point (``rng.exponential(size=n)``).

    Returns
    -------
    int
        The index drawn; −1 when no score is positive.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> s = np.array([1.0, 0.0, 3.0])
    >>> draws = [race_draw(s, rng.exponential(size=3)) for _ in range(4000)]
    >>> abs(draws.count(2) / 4000 - 0.75) < 0.03, draws.count(1)  # 3 / (1 + 0 + 3); never the 0
    (True, 0)
    """
    ok = score > 0
    if not ok.any():
        return -1
    t = np.full(len(score), np.inf)
    t[ok] = e[ok] / score[ok]
    return int(np.argmin(t))


def _fold(X: np.ndarray) -> np.ndarray:
    Xf = np.array(X, float)
    Xf[:, 0] = np.abs(Xf[:, 0])
    return Xf


def _front_area(X: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(X[:, :2]).volume)  # a 2-D hull's "volume" is its area
    except (QhullError, ValueError):
        return float(np.ptp(X[:, 0]) * np.ptp(X[:, 1]))


def _whole_face_error(
    X: np.ndarray, C: np.ndarray, w: np.ndarray | None, split_y: float | None = None
) -> tuple[float, np.ndarray]:
    """E = Σ w ‖v − μ‖² with every point of X to the nearest centre of C (on its side of ``split_y``,
    :func:`assign`); and the labels."""
    labels, _ = assign(X, C, split_y)
    err = ((X - C[labels]) ** 2).sum(1)
    return float(err.sum() if w is None else (w * err).sum()), labels.astype(np.int64)


def place_facial_bones(
    X: np.ndarray, n_bones: int, seed: int = DEFAULT_SEED, n_init: int = KMEANS_RUNS
) -> FaceKMeans:
    """One-shot wrapper: fit :class:`FaceKMeans` on face-mask positions X (n, 3)."""
    return FaceKMeans(n_clusters=n_bones, n_init=n_init, random_state=seed).fit(X)


def place_bones(
    U: np.ndarray,
    feats,
    k: int,
    n_init: int,
    seed: int,
    mobility_gain: float,
    where: str,
    symmetric: bool = True,
):
    """Paper step 4: k-means of the face mask's outer skin, weighted toward the mobile features.

    Each vertex of ``feats.fit_idx`` weighs 1 + gain · mobility(v) (mobility in [0, 1]: how close
    it is to an anchor of :func:`facebones.face.landmarks.anchor_points`: brows, lids, cheeks, nose
    wings, mouth corners, lips, chin); gain 0 is the paper's unweighted k-means. No group straddles
    the mouth line y = ``feats.y_mouth`` (``split_y``: a vertex joins the nearest bone on its own side),
    the line that sends a bone to the jaw (:func:`facebones.skeleton.assemble_skeleton`) and that the
    lip seal keeps weights from crossing. The best of ``n_init`` runs by E = Σ w‖v − μ‖² is kept.
    ``symmetric`` (default): mirror-symmetric bones, :class:`SymmetricFaceKMeans` about the head
    frame's x = 0 plane (U is in the head frame); False: the unconstrained :class:`FaceKMeans`.

    Returns
    -------
    km : SymmetricFaceKMeans or FaceKMeans
    fit_idx : (g,) int
        The vertices clustered (the outer skin, or the whole mask when it is too small).
    """
    from facebones.face.landmarks import ANCHOR_SIGMA, anchor_points, mobility

    # the outer skin of the face mask, else the whole mask, else the front group with the neck
    candidates = [feats.fit_idx, feats.face_idx, feats.front_idx]
    fit_idx = next((c for c in candidates if len(np.unique(U[c], axis=0)) >= k), None)
    if fit_idx is None:
        n_distinct = len(np.unique(U[feats.front_idx], axis=0))
        if n_distinct < MIN_FACE_MASK:  # no face to speak of: the geometry, not the bone count
            raise FacebonesError(
                f"{where}: the face mask found has only "
                f"{count(n_distinct, 'distinct vertex', 'distinct vertices')} of the mesh's {len(U)}: the "
                "mesh is broken or degenerate, or not a head; check it in a viewer"
            )
        raise FacebonesError(
            f"{where}: the face mask has {n_distinct} distinct vertices, fewer than "
            f"the {k} facial bones asked for; use --bones {n_distinct} or fewer"
        )
    # mobility around the proportional anchors (not the measured AU anchors: on ICT those gave a
    # mean rigid capacity of 0.907 against 0.929 over seeds 0-4 at 20 bones; development-set figure)
    anchors = anchor_points(feats.ex, feats.y_eye, feats.y_mouth, float(feats.nose[1]), feats.h_face)
    X = U[fit_idx]
    sw = None
    if mobility_gain > 0:
        sw = 1.0 + mobility_gain * mobility(X, anchors, ANCHOR_SIGMA * feats.ex)
    est = SymmetricFaceKMeans if symmetric else FaceKMeans
    # no group straddles the mouth slit: the skeleton parents the bones below it to the jaw and the
    # lip seal keeps each lip to its own side's bones, so a group across the slit would give one lip
    # a bone that cannot serve it
    km = est(n_clusters=k, n_init=n_init, random_state=seed, split_y=float(feats.y_mouth)).fit(
        X, sample_weight=sw
    )
    return km, fit_idx
