"""Mirror-symmetric rigs: facial bones in L/R pairs with one stem, mirrored input ⇒ mirrored rig."""


import numpy as np
import pytest
from conftest import corpus_file

from facebones import topology as tp
from facebones.constants import KMEANS_RUNS, MOBILITY_GAIN, WELD_TOL
from facebones.io import load_mesh
from facebones.pipeline import rig
from facebones.placement import FaceKMeans, SymmetricFaceKMeans, mid_line_count, place_bones
from facebones.skeleton import build_skeleton
from facebones.weights import dense_from_top

HEADS = {
    "ict": "ict-facekit/generic_neutral_mesh.obj",
    "mediapipe": "mediapipe-canonical/canonical_face_model.obj",
    "lps": "lee-perry-smith/LeePerrySmith.obj",
    "robot": "robot-expressive-head/robot_head_neutral.obj",
    "suzanne": "suzanne/suzanne.obj",
    "suzanneHi": "suzanne/suzanneHi.obj",
}
MIRROR = np.array([-1.0, 1.0, 1.0])
_meshes: dict = {}


def _mesh(name):
    if name not in _meshes:
        _meshes[name] = load_mesh(corpus_file(HEADS[name]))
    return _meshes[name]


def partner(name: str) -> str:
    """The mirror joint's name: ``_L`` ↔ ``_R``, anything else itself."""
    if name.endswith("_L"):
        return name[:-1] + "R"
    if name.endswith("_R"):
        return name[:-1] + "L"
    return name


# ----------------------------------------------------------------------------- public heads


@pytest.mark.parametrize("k", [10, 20, 40])
@pytest.mark.parametrize("head", list(HEADS))
def test_facial_bones_come_in_mirrored_pairs(head, k):
    m = _mesh(head)
    r = rig(m.V, m.parts, n_bones=k)
    names, sk = r.joint_names, r.skeleton
    size = r.frame.size
    P = r.frame.to_frame(r.joint_positions)
    facial = [n for n, f in zip(names, sk.facial, strict=True) if f]
    assert len(facial) == k == len(r.kmeans.cluster_centers_)
    assert len(set(names)) == len(names)
    sided = [n for n in names if n.endswith(("_L", "_R"))]
    for n in sided:
        assert partner(n) in names, f"{head} k={k}: {n} has no {partner(n)}"
        # every sided joint (eyes, lids, brows too) at its partner's mirrored position
        i, j = names.index(n), names.index(partner(n))
        assert np.linalg.norm(P[j] - P[i] * MIRROR) <= 1e-6 * size, (head, k, n)
    for n in facial:
        i = names.index(n)
        if n.endswith("_M"):
            assert sk.positions[i, 0] == 0.0
            assert abs(P[i, 0]) <= 1e-9 * size
            continue
        j = names.index(partner(n))
        assert np.linalg.norm(P[j] - P[i] * MIRROR) <= 1e-6 * size, (head, k, n)
        assert (P[i, 0] > 0) == n.endswith("_L")
        assert sk.parents[i] == sk.parents[j]  # both under the jaw or both under the head
    # ranks: top to bottom; a pair's two bones share one
    stems = [n[:-2] for n in facial]
    for s in set(stems):
        assert stems.count(s) in (1, 2)
    y = {s: P[names.index(n), 1] for s, n in zip(stems, facial, strict=True)}
    ordered = sorted(y, key=lambda s: int(s.split("_")[1]))
    assert all(y[a] >= y[b] for a, b in zip(ordered, ordered[1:], strict=False))
    # the k-means reports the whole-face E of its runs
    assert r.kmeans.inertia_ == pytest.approx(min(r.kmeans.run_inertias_), rel=1e-9) or r.kmeans.subsample_
    assert len(r.kmeans.run_inertias_) == 8


def _fit_points(r, m):
    """(X, sample weights, U, features) of the rig's k-means, as the pipeline computed them."""
    from facebones.face.landmarks import ANCHOR_SIGMA, anchor_points, mobility

    F = np.concatenate([f for _, f in m.parts])
    pa = tp.classify_parts(r.frame.to_frame(r.V), F, r.frame.size, WELD_TOL * r.frame.size)
    f = r.face.features
    X = pa.U[f.fit_idx]
    anchors = anchor_points(f.ex, f.y_eye, f.y_mouth, float(f.nose[1]), f.h_face)
    return X, 1.0 + MOBILITY_GAIN * mobility(X, anchors, ANCHOR_SIGMA * f.ex), pa.U, f


def test_symmetric_error_close_to_unconstrained_on_ict():
    m = _mesh("ict")
    r = rig(m.V, m.parts, n_bones=20)
    X, w, U, f = _fit_points(r, m)
    C = r.kmeans.cluster_centers_
    d2 = ((X[:, None] - C[None]) ** 2).sum(2)
    # no group straddles the mouth line: a point joins the nearest centre on its side of it
    d2[(X[:, 1] < f.y_mouth)[:, None] != (C[:, 1] < f.y_mouth)[None]] = np.inf
    lab = np.argmin(d2, 1)
    E_sym = float((w * ((X - C[lab]) ** 2).sum(1)).sum())
    assert r.kmeans.inertia_ == pytest.approx(E_sym, rel=1e-9)  # E over the whole unfolded face
    assert ((C[lab, 1] < f.y_mouth) == (X[:, 1] < f.y_mouth)).all()
    plain, _ = place_bones(U, f, 20, KMEANS_RUNS, 0, MOBILITY_GAIN, "ict", symmetric=False)
    ratio = E_sym / plain.inertia_
    # the constraint costs little: 0.999 today (the symmetric runs found a lower E than the free ones)
    assert ratio < 1.05, ratio


# ----------------------------------------------------------------------------- mirrored input


def _mirrored_pair(head, k, **kw):
    m = _mesh(head)
    a = rig(m.V, m.parts, n_bones=k, detector=False, **kw)
    b = rig(m.V * MIRROR, [(n, f[:, ::-1]) for n, f in m.parts], n_bones=k, detector=False, **kw)
    return a, b


def _check_mirrored_joints(a, b):
    size = a.frame.size
    np.testing.assert_allclose(a.frame.R[1:] * MIRROR, b.frame.R[1:], atol=1e-9)  # up, forward agree
    assert b.frame.size == pytest.approx(size, rel=1e-9)
    na, nb = a.joint_names, b.joint_names
    assert sorted(partner(n) for n in na) == sorted(nb)
    perm = [nb.index(partner(n)) for n in na]
    d = np.linalg.norm(a.joint_positions * MIRROR - b.joint_positions[perm], axis=1)
    assert d.max() <= 1e-6 * size, [na[i] for i in np.flatnonzero(d > 1e-6 * size)]
    np.testing.assert_array_equal(
        [partner(na[p]) if p >= 0 else None for p in a.joint_parents],
        [nb[p] if p >= 0 else None for p in b.joint_parents[perm]],
    )
    return perm


def _check_mirrored_weights(a, b, perm):
    Wa = dense_from_top(a.joints, a.weights, len(a.joint_names))
    Wb = dense_from_top(b.joints, b.weights, len(b.joint_names))[:, perm]
    bad = np.abs(Wa - Wb).max(1) > 1e-6
    assert not bad.any(), f"{bad.sum()} vertices, worst {np.abs(Wa - Wb).max():.3g}"


@pytest.mark.parametrize("head", ["ict", "suzanneHi"])
def test_mirrored_input_gives_mirrored_rig(head):
    """Mirrored input ⇒ mirrored joints (1e-6 of the size), the same E, and mirrored weights."""
    a, b = _mirrored_pair(head, 20)
    perm = _check_mirrored_joints(a, b)
    assert a.kmeans.inertia_ == pytest.approx(b.kmeans.inertia_, rel=1e-9)
    _check_mirrored_weights(a, b, perm)


# ----------------------------------------------------------------------------- the estimator


def _mirrored_cloud(seed=0, n=400):
    rng = np.random.default_rng(seed)
    half = rng.normal(size=(n, 3)) * [1.0, 1.5, 0.3] + [1.2, 0, 0]
    mid = rng.normal(size=(n // 4, 3)) * [0.0, 2.0, 0.3]
    X = np.concatenate([half, half * MIRROR, mid])
    w = np.concatenate([np.linspace(1, 3, n)] * 2 + [np.ones(n // 4)])
    return X, w


def test_symmetric_kmeans_mirrors_and_ignores_point_order():
    X, w = _mirrored_cloud()
    km = SymmetricFaceKMeans(n_clusters=9, n_init=4, random_state=3).fit(X, sample_weight=w)
    C = km.cluster_centers_
    assert C.shape == (9, 3) and (9 - km.n_mid_) % 2 == 0 and km.n_mid_ >= 1
    assert (C[: km.n_mid_, 0] == 0).all()
    L, R = km.pairs_.T
    np.testing.assert_array_equal(C[R], C[L] * MIRROR)
    assert (C[L, 0] > 0).all()
    err = ((X[:, None] - C[None]) ** 2).sum(2)
    np.testing.assert_array_equal(km.labels_, err.argmin(1))
    assert km.inertia_ == pytest.approx(float((w * err.min(1)).sum()), rel=1e-12)
    assert km.inertia_ == pytest.approx(km.run_inertias_.min(), rel=1e-12)
    # the mirrored cloud in another order: the same centres, labels permuted
    p = np.random.default_rng(1).permutation(len(X))
    km2 = SymmetricFaceKMeans(n_clusters=9, n_init=4, random_state=3).fit(X[p] * MIRROR, sample_weight=w[p])
    np.testing.assert_allclose(np.sort(km2.cluster_centers_, 0), np.sort(C, 0), atol=1e-12)
    # an unconstrained fit is no worse in E (more freedom), the symmetric one not much worse
    plain = FaceKMeans(n_clusters=9, n_init=4, random_state=3).fit(X, sample_weight=w)
    assert km.inertia_ < 1.2 * plain.inertia_


def test_no_group_straddles_the_split_line():
    from facebones.placement import assign, lloyd

    X, w = _mirrored_cloud()
    y0 = float(np.median(X[:, 1]))
    for est in (SymmetricFaceKMeans, FaceKMeans):
        km = est(n_clusters=9, n_init=4, random_state=3, split_y=y0).fit(X, sample_weight=w)
        C = km.cluster_centers_
        below = X[:, 1] < y0
        assert ((C[km.labels_, 1] < y0) == below).all()  # every group on one side of the line
        assert 0 < (C[:, 1] < y0).sum() < len(C)
        err = ((X - C[km.labels_]) ** 2).sum(1)
        assert km.inertia_ == pytest.approx(float((w * err).sum()), rel=1e-12)
        # each point is at the nearest centre on its side
        d2 = ((X[:, None] - C[None]) ** 2).sum(2)
        d2[below[:, None] != (C[:, 1] < y0)[None]] = np.inf
        np.testing.assert_allclose(err, d2.min(1), rtol=1e-12)
    # the mirrored cloud in another order: the same centres
    p = np.random.default_rng(1).permutation(len(X))
    km2 = SymmetricFaceKMeans(n_clusters=9, n_init=4, random_state=3, split_y=y0)
    km2.fit(X[p] * MIRROR, sample_weight=w[p])
    km = SymmetricFaceKMeans(n_clusters=9, n_init=4, random_state=3, split_y=y0).fit(X, sample_weight=w)
    np.testing.assert_allclose(np.sort(km2.cluster_centers_, 0), np.sort(km.cluster_centers_, 0), atol=1e-12)
    # a centre's side never changes in Lloyd's iterations (a group's mean lies on its points' side)
    init = X[np.random.default_rng(0).choice(len(X), 6, replace=False)]
    C, lab, _ = lloyd(X, init, sample_weight=w, split_y=y0)
    np.testing.assert_array_equal(C[:, 1] < y0, init[:, 1] < y0)
    # without the line, assign is the plain nearest centre
    np.testing.assert_array_equal(assign(X, C)[0], ((X[:, None] - C[None]) ** 2).sum(2).argmin(1))


def test_symmetric_kmeans_subsample_and_arguments():
    X, w = _mirrored_cloud(2)
    km = SymmetricFaceKMeans(n_clusters=8, n_init=3, random_state=0, max_points=300).fit(X, sample_weight=w)
    assert km.subsample_ == 300 and km.labels_.shape == (len(X),)
    err = ((X - km.cluster_centers_[km.labels_]) ** 2).sum(1)
    assert km.inertia_ == pytest.approx(float((w * err).sum()), rel=1e-12)
    assert SymmetricFaceKMeans(n_clusters=8, n_mid=2).fit(X).n_mid_ == 2
    from facebones.errors import FacebonesError

    with pytest.raises(FacebonesError, match="parity"):
        SymmetricFaceKMeans(n_clusters=8, n_mid=3).fit(X)


def test_mid_line_count_follows_the_data():
    X, w = _mirrored_cloud()
    assert mid_line_count(X, 9) % 2 == 1 and mid_line_count(X, 10) % 2 == 0
    wide = np.concatenate([X, np.c_[np.zeros(2000), np.random.default_rng(0).normal(size=(2000, 2))]])
    assert mid_line_count(wide, 10) > mid_line_count(X, 10)  # more mass on the mid-line: more mid bones
    assert mid_line_count(X[np.abs(X[:, 0]) > 1.5], 10) == 0  # none on it: none


def test_asymmetric_bones_still_named():
    facial = np.array([[0.5, 1.0, 0.0], [-0.5, 1.0, 0.0], [0.3, 0.0, 0.0], [0.0, -1.0, 0.0], [-0.01, 0.5, 0]])
    sk, order = build_skeleton(
        np.zeros(3), np.zeros(3), np.zeros(3), {}, facial, np.zeros(5, bool), width=2.0
    )
    names = [sk.names[i] for i in order]
    assert names == ["face_00_L", "face_00_R", "face_02_L", "face_03_M", "face_01_M"]
