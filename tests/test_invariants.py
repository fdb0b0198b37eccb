"""Invariants of the stages on small synthetic geometry (no corpus, a few seconds in all).

Each test states a property the maths guarantees — a Laplacian's rows sum to 0, heat diffusion
obeys the maximum principle, welding loses exactly the duplicates, an isometry of the input
leaves the weights alone, k-means follows scikit-learn's conventions — and checks it on
meshes built here: icospheres, a seam-split sphere, a planar grid, a mesh with a sliver, a
zero-area face and an unreferenced vertex.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from facebones.constants import WEIGHT_CLIP
from facebones.grouping import DepthGrouping, group_along
from facebones.placement import FaceKMeans, lloyd
from facebones.topology import (
    EYE_L,
    EYE_R,
    MOUTH,
    SKIN,
    boundary_edges,
    classify_parts,
    components,
    fit_sphere,
    vertex_areas,
    weld,
    welded_faces,
)
from facebones.weights import (
    MAX_COT,
    SurfaceDiffusion,
    cotan_laplacian,
    dense_from_top,
    diffusion_weights,
    fill_unreached,
    taper_to_top,
    top_influences,
)

# ----------------------------------------------------------------------------- meshes


def icosphere(subdivisions=3, radius=1.0):
    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(s.vertices, float), np.asarray(s.faces, np.int64)


def bumpy_sphere(seed=0, subdivisions=3):
    """An icosphere with its vertices moved at random: obtuse triangles, no symmetry."""
    V, F = icosphere(subdivisions)
    rng = np.random.default_rng(seed)
    edge = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean()
    return V + rng.normal(scale=0.3 * edge, size=V.shape), F


def awkward_mesh():
    """A 5×5 vertex grid plus a sliver, a zero-area face (collinear corners) and an unreferenced vertex."""
    xs, ys = np.meshgrid(np.arange(5.0), np.arange(5.0))
    V = np.c_[xs.ravel(), ys.ravel(), np.zeros(25)]
    F = []
    for i in range(4):
        for j in range(4):
            a, b, c, d = 5 * i + j, 5 * i + j + 1, 5 * (i + 1) + j, 5 * (i + 1) + j + 1
            F += [[a, b, d], [a, d, c]]
    # 25: sliver apex, 26: collinear with 0 and 4 (a zero-area face), 27: used by no face
    V = np.vstack([V, [[2.0, 4.0 + 1e-7, 0.0], [6.0, 0.0, 0.0], [9.0, 9.0, 9.0]]])
    F += [[22, 24, 25], [4, 26, 9], [0, 26, 4]]  # sliver on the top edge; 0, 4, 26 are collinear (area 0)
    return V, np.array(F, np.int64)


def mirror_permutation(V, axis=0):
    """π with V[π[i]] = mirror(V[i]) for a mirror-symmetric vertex set."""
    m = V.copy()
    m[:, axis] *= -1
    d, perm = cKDTree(V).query(m)
    assert d.max() < 1e-9, "the vertex set is not mirror symmetric"
    return perm


def axis_seeds(V, radius=0.35):
    """Six seed patches on a unit sphere: the vertices within ``radius`` of ±x, ±y, ±z."""
    poles = np.vstack([np.eye(3), -np.eye(3)])
    return [np.flatnonzero(np.linalg.norm(V - p, axis=1) < radius) for p in poles]


# ----------------------------------------------------------------------------- Laplacian


@pytest.mark.parametrize("mesh", ["icosphere", "bumpy", "awkward"])
def test_cotan_laplacian_rows_sum_to_zero_and_symmetric(mesh):
    V, F = {"icosphere": icosphere, "bumpy": bumpy_sphere, "awkward": awkward_mesh}[mesh]()
    L, M = cotan_laplacian(V, F)
    n = len(V)
    assert L.shape == M.shape == (n, n)
    Ld = L.toarray()
    scale = np.abs(Ld).max()
    np.testing.assert_allclose(Ld.sum(1), 0.0, atol=1e-12 * scale)
    np.testing.assert_allclose(Ld, Ld.T, rtol=0, atol=1e-14 * scale)
    off = Ld - np.diag(np.diag(Ld))
    assert off.max() <= 0.0  # clamped cotangents: an M-matrix
    assert -off.min() <= 2 * MAX_COT  # each half-cotangent capped (an edge has at most two here)
    assert np.linalg.eigvalsh(Ld).min() > -1e-9 * scale  # positive semi-definite
    m = M.diagonal()
    assert (M - sp.diags(m)).count_nonzero() == 0  # lumped: diagonal
    assert np.all(m >= 0)
    np.testing.assert_allclose(m.sum(), trimesh.Trimesh(V, F, process=False).area, rtol=1e-12)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    if mesh == "awkward":
        assert m[27] == 0 and not used[27] and np.all(Ld[27] == 0)  # the lone vertex: no row, no mass
        assert np.all(m[used] > 0)
    else:
        assert np.all(m > 0)


def test_cotan_laplacian_linear_precision_on_a_right_triangle_grid():
    """No obtuse angles ⇒ no clamping ⇒ L reproduces linear functions at interior vertices."""
    V, F = awkward_mesh()
    V, F = V[:25], F[:32]
    L, _ = cotan_laplacian(V, F)
    interior = [5 * i + j for i in range(1, 4) for j in range(1, 4)]
    rng = np.random.default_rng(1)
    f = V @ rng.normal(size=3) + 0.7
    assert np.abs((L @ f)[interior]).max() < 1e-12
    assert np.abs(L @ f).max() > 1e-3  # on the boundary it does not vanish: the test can fail


def test_cotan_matches_robust_laplacian_on_a_delaunay_mesh():
    import robust_laplacian

    V, F = icosphere(2)
    L, M = cotan_laplacian(V, F)
    Lr, Mr = robust_laplacian.mesh_laplacian(V, F, mollify_factor=0.0)
    np.testing.assert_allclose(L.toarray(), Lr.toarray(), atol=1e-9)
    np.testing.assert_allclose(M.diagonal(), Mr.diagonal(), rtol=1e-9)


# ----------------------------------------------------------------------------- diffusion


@pytest.mark.parametrize("seed", [0, 2])
def test_diffusion_obeys_the_maximum_principle_on_obtuse_triangles(seed):
    """Clamped weights keep 0 ≤ u ≤ 1; the plain cotangent Laplacian gives u ≈ −0.08 and 1.07 here."""
    V, F = bumpy_sphere(seed=seed)
    seeds = axis_seeds(V / np.linalg.norm(V, axis=1, keepdims=True))
    S = np.zeros((len(V), len(seeds)))
    for j, s in enumerate(seeds):
        S[s, j] = 1.0
    for t in (0.002, 0.02):  # short times (≈ edge²) are where obtuse angles bite
        U = SurfaceDiffusion(V, F, t=t).solve(S)
        assert U.min() >= -1e-12 and U.max() <= 1 + 1e-12, t
        assert U.max() > 0.5  # something was diffused at all
    # sources covering every vertex diffuse to 1 everywhere (A·1 = M·1 up to the tiny regulariser)
    part = np.argmin(np.linalg.norm(V[:, None] - np.vstack([np.eye(3), -np.eye(3)])[None], axis=2), axis=1)
    full = np.eye(6)[part]
    np.testing.assert_allclose(SurfaceDiffusion(V, F, t=0.02).solve(full).sum(1), 1.0, atol=1e-6)


def test_weights_sum_to_one_where_reached_and_seeds_own_themselves():
    V, F = icosphere(3)
    # a second sphere far away that no seed reaches
    V2, F2 = icosphere(1)
    V = np.vstack([V, V2 @ Rotation.random(random_state=1).as_matrix().T + [5.0, 0.37, -0.21]])
    F = np.vstack([F, F2 + 642])
    seeds = axis_seeds(V[:642])
    W = diffusion_weights(V, F, seeds, t=0.01)
    assert W.shape == (len(V), 6)
    assert W.min() >= 0 and W.max() <= 1
    np.testing.assert_allclose(W[:642].sum(1), 1.0, atol=1e-12)
    assert np.all(W[642:] == 0)  # unreached: left 0 for fill_unreached
    for b, s in enumerate(seeds):
        assert len(s) > 3 and np.all(np.argmax(W[s], axis=1) == b), b
    reached = W.sum(1) > 0
    Wf = fill_unreached(V, W, reached)
    assert np.all(W[642:] == 0)  # input untouched
    np.testing.assert_array_equal(Wf[reached], W[reached])
    nearest = np.argmin(np.linalg.norm(V[642:, None] - V[None, :642], axis=2), axis=1)
    np.testing.assert_array_equal(Wf[642:], W[nearest])
    np.testing.assert_allclose(Wf.sum(1), 1.0, atol=1e-12)


def test_mirrored_seeds_swap_the_weight_columns():
    V, F = icosphere(3)
    perm = mirror_permutation(V, axis=0)
    # the faces map onto faces too: the mesh, not only its vertices, is symmetric
    assert {tuple(sorted(f)) for f in perm[F]} == {tuple(sorted(f)) for f in F}
    rng = np.random.default_rng(4)
    right = np.flatnonzero(V[:, 0] > 0.3)
    a = rng.choice(right, 5, replace=False)  # an irregular patch, so the check is not trivial
    b = perm[a]
    c = np.flatnonzero(np.abs(V[:, 0]) < 1e-9)[:3]  # a patch on the mirror plane maps to itself
    W = diffusion_weights(V, F, [a, b, c], t=0.05)
    np.testing.assert_allclose(W[perm][:, [1, 0, 2]], W, atol=1e-10)
    assert np.abs(W[:, 0] - W[:, 1]).max() > 0.1  # the two columns differ


def test_isometries_and_scaling_leave_the_weights_alone():
    V, F = bumpy_sphere(seed=7)
    seeds = axis_seeds(V / np.linalg.norm(V, axis=1, keepdims=True))
    t = 0.03
    W = diffusion_weights(V, F, seeds, t)
    R = Rotation.random(random_state=2).as_matrix()
    moved = V @ R.T + [3.0, -1.0, 0.5]
    np.testing.assert_allclose(diffusion_weights(moved, F, seeds, t), W, atol=1e-9)
    mirrored = V * [-1.0, 1.0, 1.0]
    np.testing.assert_allclose(diffusion_weights(mirrored, F, seeds, t), W, atol=1e-9)
    s = 37.0  # t is a squared length: scale it with the mesh
    np.testing.assert_allclose(diffusion_weights(V * s, F, seeds, t * s * s), W, atol=1e-9)
    assert np.abs(diffusion_weights(V, F, seeds, 4 * t) - W).max() > 1e-2  # t matters


def test_weights_do_not_depend_on_vertex_order():
    V, F = bumpy_sphere(seed=5, subdivisions=2)
    seeds = axis_seeds(V / np.linalg.norm(V, axis=1, keepdims=True), radius=0.5)
    W = diffusion_weights(V, F, seeds, 0.03)
    p = np.random.default_rng(0).permutation(len(V))  # new index i holds old vertex p[i]
    inv = np.argsort(p)
    Wp = diffusion_weights(V[p], inv[F], [inv[s] for s in seeds], 0.03)
    np.testing.assert_allclose(Wp, W[p], atol=1e-10)


# ----------------------------------------------------------------------------- influences


def test_top_influences_keeps_the_k_largest_and_renormalises():
    rng = np.random.default_rng(0)
    W = rng.dirichlet(np.full(12, 0.5), size=300)
    k = 4
    joints, weights = top_influences(W, k)
    assert joints.shape == weights.shape == (300, k) and joints.dtype.kind == "i"
    want = np.argsort(-W, axis=1, kind="stable")[:, :k]
    np.testing.assert_array_equal(joints, want)  # largest first
    top = np.take_along_axis(W, want, axis=1)
    np.testing.assert_allclose(weights, top / top.sum(1, keepdims=True), rtol=1e-12)
    assert weights.min() >= 0
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-12)
    assert np.all(np.diff(weights, axis=1) <= 0)


def test_top_influences_unused_slots_are_zero_with_joint_zero():
    rng = np.random.default_rng(1)
    # fewer bones than slots, rows with one or two non-zero weights, a row below the clip, an empty row
    W = np.zeros((6, 3))
    W[0] = [0.2, 0.3, 0.5]
    W[1] = [0.0, 1.0, 0.0]
    W[2] = [0.0, 0.4, 0.6]
    W[3] = [WEIGHT_CLIP / 10, 1 - WEIGHT_CLIP / 10, 0.0]
    W[4] = rng.dirichlet(np.ones(3))
    joints, weights = top_influences(W, 4)
    assert joints.shape == (6, 4)
    unused = weights == 0
    assert np.all(joints[unused] == 0)
    assert np.all(unused[:, 3])  # only three bones: the fourth slot is never used
    assert unused[1].tolist() == [False, True, True, True] and joints[1, 0] == 1
    assert joints[2, :2].tolist() == [2, 1] and unused[2, 2:].all()
    assert joints[3, 0] == 1 and weights[3, 0] == 1.0 and unused[3, 1:].all()  # below the clip: dropped
    assert weights[5].tolist() == [1.0, 0, 0, 0]  # an empty row still sums to 1 (on joint 0)
    np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-12)
    assert weights.min() >= 0
    # influences of rows with at most k non-zero weights come back unchanged
    kept = [0, 1, 2, 4]
    dense = dense_from_top(joints, weights, 3)
    np.testing.assert_allclose(dense[kept], W[kept] / W[kept].sum(1, keepdims=True))


def test_dense_from_top_round_trip():
    rng = np.random.default_rng(2)
    n, b, k = 50, 9, 4
    W = np.zeros((n, b))
    for i in range(n):
        W[i, rng.choice(b, rng.integers(1, k + 1), replace=False)] = rng.random() + 0.1
    W /= W.sum(1, keepdims=True)
    j, w = top_influences(W, k)
    np.testing.assert_allclose(dense_from_top(j, w, b), W, atol=1e-15)


def test_taper_to_top_keeps_k_sums_to_one_and_commutes_with_bone_order():
    rng = np.random.default_rng(3)
    W = rng.dirichlet(np.full(12, 0.5), size=300)
    W[:20, 4:] = 0.0  # rows with at most k = 4 non-zero weights
    W[:20] /= W[:20].sum(1, keepdims=True)
    T = taper_to_top(W, 4)
    assert T.min() >= 0 and ((T > 0).sum(1) <= 4).all()
    np.testing.assert_allclose(T.sum(1), 1.0, atol=1e-12)
    np.testing.assert_allclose(T[:20], W[:20], atol=1e-15)  # nothing to drop: unchanged
    keep = np.argsort(-W, axis=1)[:, :4]  # the k largest keep their order
    assert np.all(np.diff(np.take_along_axis(T, keep, axis=1), axis=1) <= 1e-15)
    perm = rng.permutation(12)  # values only: a permutation of the bones (a mirror) commutes
    np.testing.assert_allclose(taper_to_top(W[:, perm], 4), T[:, perm], rtol=0, atol=1e-15)
    assert taper_to_top(np.zeros((2, 6)), 4).sum() == 0  # empty rows stay empty


def test_taper_to_top_is_continuous_where_the_4th_and_5th_weights_swap():
    # bone 3 falls below bone 4 along the path: the hard cut drops it with its whole weight
    a = np.array([0.5, 0.2, 0.12, 0.1, 0.08])
    b = np.array([0.5, 0.2, 0.12, 0.08, 0.1])
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    W = (1 - t) * a + t * b
    T = taper_to_top(W, 4)
    hard = dense_from_top(*top_influences(W, 4), 5)
    assert np.abs(np.diff(hard, axis=0)).max() > 0.08  # the step this removes
    assert np.abs(np.diff(T, axis=0)).max() < 1e-3
    assert T[1000, 3] == T[1000, 4] == 0.0  # at the swap both are out


# ----------------------------------------------------------------------------- welding and topology


def test_weld_returns_its_mapping_and_drops_exactly_the_duplicates():
    rng = np.random.default_rng(0)
    tol = 1e-3
    cells = rng.choice(40**3, 200, replace=False)  # distinct cells, 3 cells apart at least
    base = 3 * tol * np.stack(np.unravel_index(cells, (40, 40, 40)), 1).astype(float)
    dup_of = rng.choice(200, 37)  # 37 duplicates (some vertices duplicated several times)
    jitter = rng.uniform(-0.2 * tol, 0.2 * tol, (37, 3))
    V = np.vstack([base, base[dup_of] + jitter])[rng.permutation(237)]
    V0 = V.copy()
    rep, U = weld(V, tol)
    np.testing.assert_array_equal(V, V0)  # the input is not modified
    assert rep.shape == (237,) and len(U) == 237 - 37
    assert set(rep.tolist()) == set(range(len(U)))  # every welded vertex is used
    assert np.abs(U[rep] - V).max() < tol  # same position within tol (per coordinate: one grid cell)
    for u in range(len(U)):  # each welded vertex sits at its lowest input vertex
        np.testing.assert_array_equal(U[u], V[np.flatnonzero(rep == u).min()])
    rep2, U2 = weld(V + 1e-2, tol)
    assert len(U2) == len(U)  # does not depend on where the grid falls (cells are far apart)


def test_weld_of_a_seam_split_sphere_gives_back_the_closed_sphere():
    V, F = icosphere(2)
    Vs, Fs = V[F].reshape(-1, 3), np.arange(3 * len(F)).reshape(-1, 3)  # every face on its own vertices
    assert len(boundary_edges(Fs)) == 3 * len(F) and components(len(Vs), Fs).max() == len(F) - 1
    rep, U = weld(Vs, 1e-9)
    Fw = welded_faces(Fs, rep)
    assert len(U) == len(V) and len(Fw) == len(F)
    assert len(boundary_edges(Fw)) == 0 and np.all(components(len(U), Fw) == 0)
    # weights on the welded copy equal the weights on the original sphere (matched by position)
    seeds = axis_seeds(V)
    match = cKDTree(U).query(V)[1]
    W = diffusion_weights(V, F, seeds, 0.03)
    Ww = diffusion_weights(U, Fw, [match[s] for s in seeds], 0.03)
    np.testing.assert_allclose(Ww[match], W, atol=1e-10)


def test_welded_faces_drop_collapsed_faces():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1e-6, 0, 0], [0, 0, 1.0]])
    F = np.array([[0, 1, 2], [0, 3, 2], [0, 3, 3], [1, 2, 4]])  # 3 welds onto 0
    rep, U = weld(V, 1e-3)
    assert rep[3] == rep[0] and len(U) == 4
    Fw = welded_faces(F, rep)
    np.testing.assert_array_equal(Fw, rep[F[[0, 3]]])


def test_components_boundary_and_areas():
    V, F = icosphere(2)
    V2 = V[:, :] * 0.5 + [3, 0, 0]
    Va = np.vstack([V, V2, [[10, 10, 10]]])
    Fa = np.vstack([F, F + len(V)])
    comp = components(len(Va), Fa)
    assert len(np.unique(comp)) == 3 and comp[-1] not in comp[:-1]
    assert len(np.unique(comp[: len(V)])) == 1
    # an open cap: its boundary is one closed loop, every loop vertex twice
    cap = F[V[F].mean(1)[:, 1] > 0.2]
    E = boundary_edges(cap)
    assert len(E) > 0 and np.all(np.bincount(E.ravel())[np.unique(E)] == 2)
    assert np.all(E[:, 0] < E[:, 1])
    A = vertex_areas(Va, Fa)
    mesh_area = trimesh.Trimesh(V, F, process=False).area
    np.testing.assert_allclose(A[: len(V)].sum(), mesh_area, rtol=1e-12)
    np.testing.assert_allclose(A[len(V) : -1].sum(), 0.25 * mesh_area, rtol=1e-12)  # area scales as s²
    assert A[-1] == 0


def test_fit_sphere_recovers_centre_and_radius():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(80, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    c0, r0 = np.array([0.3, -2.0, 5.0]), 0.7
    c, r, rms = fit_sphere(c0 + r0 * d[:40])  # half the sphere is enough
    np.testing.assert_allclose(c, c0, atol=1e-9)
    assert abs(r - r0) < 1e-9 and rms < 1e-9
    _, _, rms_box = fit_sphere(rng.uniform(-1, 1, (200, 3)))
    assert rms_box > 0.1  # a filled box is not a sphere


def _toy_head(mirror=False):
    """A unit-sphere "skin", two eyeballs in the upper front, a teeth blob inside the lower front."""
    Vh, Fh = icosphere(3)
    Ve, Fe = icosphere(2, radius=0.15)
    Vm, Fm = icosphere(1, radius=0.1)
    parts = [(Vh, Fh), (Ve + [0.35, 0.3, 0.9], Fe), (Ve + [-0.35, 0.3, 0.9], Fe), (Vm + [0, -0.4, 0.6], Fm)]
    V, F, off = [], [], 0
    for v, f in parts:
        V.append(v)
        F.append(f + off)
        off += len(v)
    V = np.vstack(V)
    if mirror:
        V = V * [-1.0, 1.0, 1.0]
    return V, np.vstack(F), np.cumsum([0] + [len(v) for v, _ in parts])


@pytest.mark.parametrize("mirror", [False, True])
def test_classify_parts_finds_eyes_and_mouth_and_mirrors(mirror):
    V, F, starts = _toy_head(mirror)
    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    p = classify_parts(V, F, size, tol=1e-6 * size)
    np.testing.assert_array_equal(p.U[p.rep], V)  # nothing to weld: positions kept
    role = p.role[p.rep]
    left, right = (EYE_R, EYE_L) if mirror else (EYE_L, EYE_R)  # the eye at +x is L
    want = np.repeat([SKIN, left, right, MOUTH], np.diff(starts))
    np.testing.assert_array_equal(role, want)
    np.testing.assert_allclose(p.eye_centres["L"], [0.35, 0.3, 0.9], atol=1e-9)  # L is always at +x
    np.testing.assert_allclose(p.eye_centres["R"], [-0.35, 0.3, 0.9], atol=1e-9)
    assert p.eye_radii == {"L": pytest.approx(0.15, rel=1e-9), "R": pytest.approx(0.15, rel=1e-9)}


# ----------------------------------------------------------------------------- k-means and grouping


def blobs(seed=0, n=600):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, (6, 3))
    return centres[rng.integers(6, size=n)] + rng.normal(scale=0.08, size=(n, 3))


def test_face_kmeans_follows_scikit_learn_conventions():
    X = blobs()
    km = FaceKMeans(n_clusters=6, n_init=4, random_state=5, tol=0.0)
    assert km.fit(X) is km
    assert km.labels_.shape == (len(X),) and km.labels_.dtype == np.int64
    assert km.cluster_centers_.shape == (6, 3)
    assert set(km.labels_.tolist()) == set(range(6))
    by_hand = float(((X - km.cluster_centers_[km.labels_]) ** 2).sum())
    assert km.inertia_ == pytest.approx(by_hand, rel=1e-12)
    assert km.inertia_ == pytest.approx(km.run_inertias_.min(), rel=1e-12) and len(km.run_inertias_) == 4
    # converged Lloyd: centres are the means of their groups, every point is in its nearest group
    for c in range(6):
        np.testing.assert_allclose(km.cluster_centers_[c], X[km.labels_ == c].mean(0), atol=1e-12)
    d = np.linalg.norm(X[:, None] - km.cluster_centers_[None], axis=2)
    np.testing.assert_array_equal(km.labels_, d.argmin(1))
    # the stored init reproduces the run, with ours and with scikit-learn's Lloyd
    C, labels, _ = lloyd(X, km.init_, tol=0.0)
    np.testing.assert_array_equal(labels, km.labels_)
    from sklearn.cluster import KMeans

    sk = KMeans(6, init=km.init_, n_init=1, algorithm="lloyd", tol=0).fit(X)
    np.testing.assert_array_equal(sk.labels_, km.labels_)
    np.testing.assert_allclose(sk.cluster_centers_, km.cluster_centers_, atol=1e-10)
    assert sk.inertia_ == pytest.approx(km.inertia_, rel=1e-9)


def test_face_kmeans_is_deterministic_and_weights_count():
    X = blobs(1)
    a = FaceKMeans(n_clusters=5, n_init=3, random_state=11).fit(X)
    b = FaceKMeans(n_clusters=5, n_init=3, random_state=11).fit(X.copy())
    np.testing.assert_array_equal(a.labels_, b.labels_)
    np.testing.assert_array_equal(a.cluster_centers_, b.cluster_centers_)
    assert a.inertia_ == b.inertia_
    w = np.random.default_rng(0).uniform(0.5, 2.0, len(X))
    kw = FaceKMeans(n_clusters=5, n_init=3, random_state=11).fit(X, sample_weight=w)
    err = ((X - kw.cluster_centers_[kw.labels_]) ** 2).sum(1)
    assert kw.inertia_ == pytest.approx(float((w * err).sum()), rel=1e-12)
    # subsampled runs: E is still the squared error over every point
    ks = FaceKMeans(n_clusters=5, n_init=3, random_state=11, max_points=200).fit(X)
    assert ks.subsample_ == 200 and ks.labels_.shape == (len(X),)
    by_hand = float(((X - ks.cluster_centers_[ks.labels_]) ** 2).sum())
    assert ks.inertia_ == pytest.approx(by_hand, rel=1e-12)


def test_depth_groups_ordered_and_invariant_to_order_and_shift():
    rng = np.random.default_rng(0)
    depth = np.r_[rng.normal(0, 0.1, 100), rng.normal(2, 0.1, 120), rng.normal(5, 0.2, 80)]
    V = np.c_[rng.normal(size=(300, 2)), depth]
    g = group_along(V, 2, 3)
    assert np.bincount(g).tolist() == [100, 120, 80]
    order = np.argsort(V[:, 2])
    assert np.all(np.diff(g[order]) >= 0)  # groups are intervals, 0 = lowest
    p = rng.permutation(len(V))
    np.testing.assert_array_equal(group_along(V[p], 2, 3), g[p])
    np.testing.assert_array_equal(group_along(V + [0, 0, 7.5], 2, 3), g)
    np.testing.assert_array_equal(group_along(V * [1, 1, -1], 2, 3), 2 - g)  # flipped axis: reversed
    d = DepthGrouping(n_clusters=3).fit(V[:, 2])
    np.testing.assert_array_equal(d.labels_, g)
    assert np.all(np.diff(d.heights_) >= 0)
