"""facebones.quality: capacity fits on synthetic meshes whose answer is known, and weight-metric sanity."""

import numpy as np
import pytest

from facebones import quality as q


def grid(n=24, seed=0):
    """A bumpy open sheet of n × n vertices, triangulated."""
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    z = 0.3 * np.sin(2 * x) * np.cos(3 * y)
    V = np.c_[x.ravel(), y.ravel(), z.ravel()]
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    F = np.r_[np.c_[a, b, d], np.c_[a, d, c]]
    return V, F


BONES = np.array([[-0.6, -0.6, 0.0], [0.6, -0.6, 0.1], [-0.6, 0.6, -0.1], [0.6, 0.6, 0.0], [0.0, 0.0, 0.2]])


def smooth_weights(V, C, sigma=0.5):
    E = np.exp(-((V[:, None] - C[None]) ** 2).sum(2) / (2 * sigma**2))
    return E / E.sum(1, keepdims=True)


def rotation(axis, angle):
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def bone_matrices(C, rng, angle, shift, scale=0.0):
    """Per-bone global matrices: rotate (and scale) about the bone's rest position, then translate."""
    T = np.tile(np.eye(4), (len(C), 1, 1))
    for j, c in enumerate(C):
        R = (1 + scale * rng.standard_normal()) * rotation(
            rng.standard_normal(3), angle * rng.uniform(0.5, 1)
        )
        t = shift * rng.standard_normal(3)
        T[j, :3, :3] = R
        T[j, :3, 3] = c + t - R @ c
    return T


@pytest.fixture(scope="module")
def sheet():
    V, F = grid()
    W = smooth_weights(V, BONES)
    return V, F, W


def test_reachable_rigid_small_angles(sheet):
    V, F, W = sheet
    rng = np.random.default_rng(1)
    deltas = np.stack([q.lbs_displacement(V, W, bone_matrices(BONES, rng, 0.01, 0.02)) for _ in range(4)])
    cap = q.capacity(V, W, BONES, deltas, "rigid")
    assert cap.overall > 0.999
    assert np.all(cap.per_shape > 0.999)


def test_linearised_rigid_is_exact_and_transforms_reproduce_fit(sheet):
    V, F, W = sheet
    rng = np.random.default_rng(2)
    T = np.tile(np.eye(4), (len(BONES), 1, 1))
    for j, c in enumerate(BONES):
        w = 0.05 * rng.standard_normal(3)
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
        T[j, :3, :3] += K
        T[j, :3, 3] = 0.03 * rng.standard_normal(3) - K @ c
    D = q.lbs_displacement(V, W, T)
    fit = q.fit_bone_transforms(V, W, BONES, D, "rigid")
    assert fit.capacity > 1 - 1e-8
    transforms, residual = fit  # unpacks as (transforms, residual)
    assert transforms.shape == (len(BONES), 4, 4)
    assert np.abs(residual).max() < 1e-5 * np.abs(D).max()
    np.testing.assert_allclose(q.lbs_displacement(V, W, transforms), fit.fitted, atol=1e-10)


def test_noise_is_not_reachable(sheet):
    V, F, W = sheet
    rng = np.random.default_rng(3)
    deltas = 0.01 * rng.standard_normal((3, len(V), 3))
    for mode in q.MODES:
        cap = q.capacity(V, W, BONES, deltas, mode)
        assert cap.overall < 0.2, mode  # 5 bones × ≤ 12 unknowns against 3 × 576 noise values
        assert np.all(cap.per_shape < 0.2)


def test_modes_are_nested_and_reach_their_own_motions(sheet):
    V, F, W = sheet
    rng = np.random.default_rng(4)
    sim = q.lbs_displacement(V, W, bone_matrices(BONES, rng, 0.01, 0.01, scale=0.02))
    aff = np.tile(np.eye(4), (len(BONES), 1, 1))
    aff[:, :3, :] += 0.02 * rng.standard_normal((len(BONES), 3, 4))
    aff = q.lbs_displacement(V, W, aff)
    noise = 0.01 * rng.standard_normal(V.shape)
    for D in (sim, aff, noise):
        c = [q.fit_bone_transforms(V, W, BONES, D, m).capacity for m in ("rigid", "similarity", "affine")]
        assert c[0] <= c[1] + 1e-9 <= c[2] + 2e-9
    assert q.fit_bone_transforms(V, W, BONES, sim, "similarity").capacity > 0.999
    assert q.fit_bone_transforms(V, W, BONES, sim, "rigid").capacity < 0.99  # scale is not a rotation
    assert q.fit_bone_transforms(V, W, BONES, aff, "affine").capacity > 1 - 1e-8


def test_per_shape_and_overall_agree(sheet):
    V, F, W = sheet
    rng = np.random.default_rng(5)
    good = q.lbs_displacement(V, W, bone_matrices(BONES, rng, 0.02, 0.02))
    deltas = np.stack(
        [good, 0.01 * rng.standard_normal(V.shape), 3 * good + 0.002 * rng.standard_normal(V.shape)]
    )
    cap = q.capacity(V, W, BONES, deltas, "rigid")
    m = (deltas**2).sum((1, 2))
    np.testing.assert_allclose(cap.overall, (m * cap.per_shape).sum() / m.sum(), rtol=1e-10)
    for s in range(len(deltas)):  # the stacked fit is the shape-by-shape fit
        np.testing.assert_allclose(
            cap.per_shape[s], q.fit_bone_transforms(V, W, BONES, deltas[s], "rigid").capacity, rtol=1e-9
        )
    assert cap.per_shape[1] < cap.overall < cap.per_shape[0]


def test_still_shape_and_unused_bone(sheet):
    V, F, W = sheet
    W6 = np.c_[W, np.zeros(len(V))]  # a sixth bone with no weight anywhere
    C6 = np.r_[BONES, [[5.0, 5.0, 5.0]]]
    rng = np.random.default_rng(6)
    D = q.lbs_displacement(V, W, bone_matrices(BONES, rng, 0.01, 0.02))
    cap = q.capacity(V, W6, C6, np.stack([D, np.zeros_like(D)]), "rigid")
    assert np.isnan(cap.per_shape[1])
    assert cap.overall == pytest.approx(cap.per_shape[0])
    T = q.fit_bone_transforms(V, W6, C6, D, "affine").transforms
    np.testing.assert_array_equal(T[5], np.eye(4))


def test_fit_rejects_bad_shapes(sheet):
    V, F, W = sheet
    with pytest.raises(ValueError):
        q.fit_bone_transforms(V, W, BONES, np.zeros((len(V) + 1, 3)))
    with pytest.raises(ValueError):
        q.fit_bone_transforms(V, W, BONES[:3], np.zeros_like(V))
    with pytest.raises(ValueError):
        q.fit_bone_transforms(V, W, BONES, np.zeros_like(V), mode="projective")


def test_dirichlet_energy(sheet):
    V, F, W = sheet
    const = np.tile([0.2, 0.3, 0.5], (len(V), 1))
    assert abs(q.dirichlet_energy(V, F, const)) < 1e-9
    smooth = q.dirichlet_energy(V, F, W)
    hard = np.eye(len(BONES))[np.argmax(W, 1)]
    assert 0 < smooth < q.dirichlet_energy(V, F, hard)
    assert q.dirichlet_energy(10 * V, F, W) == pytest.approx(smooth)  # scale-free


def test_lip_bleed_and_eyelid_separation():
    # 6 vertices: 0-2 upper lip, 3-5 lower lip; 3 bones: 0 upper, 1 lower, 2 elsewhere
    upper, lower = np.arange(3), np.arange(3, 6)
    hard = np.zeros((6, 3))
    hard[upper, 0] = 1
    hard[lower, 1] = 1
    assert q.lip_bleed(hard, upper, lower) == 0.0
    assert q.eyelid_separation(hard, upper, lower) == pytest.approx(1.0)
    bu, bl = q.side_bones(hard, upper, lower)
    assert bu.tolist() == [0] and bl.tolist() == [1]
    blend = 0.8 * hard + 0.2 * hard[:, [1, 0, 2]]
    assert q.lip_bleed(blend, upper, lower) == pytest.approx(0.2)
    assert 0 < q.eyelid_separation(blend, upper, lower) < 1
    even = np.tile([0.5, 0.5, 0.0], (6, 1))
    assert q.lip_bleed(even, upper, lower) == pytest.approx(0.5)  # ties go to the upper lip: all bleed
    assert q.eyelid_separation(even, upper, lower) == pytest.approx(0.0)
    # explicit bone sets override the classification
    assert q.lip_bleed(hard, upper, lower, bones_upper=[1], bones_lower=[0]) == pytest.approx(1.0)


def test_partition_and_influences():
    W = np.array([[1.0, 0, 0], [0.5, 0.5, 0], [0.2, 0.3, 0.4], [0, 0, 0]])
    assert q.partition_of_unity_error(W) == pytest.approx(1.0)
    assert q.partition_of_unity_error(W[:2]) == 0.0
    assert q.influence_histogram(W).tolist() == [1, 1, 1, 1]
