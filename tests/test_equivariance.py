"""Equivariance: a turned head gets the turned rig (bench/bench_equivariance.py measures the corpus)."""

import numpy as np
import pytest
from conftest import corpus_file
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

import facebones
from facebones.placement import SymmetricFaceKMeans

#: A bone within this share of the face height of its partner is the same bone (the bench's "same
#: layout"): a hundredth of the face, well under a bone's spacing (about a fifth of the face at 20 bones).
SAME_LAYOUT = 0.01
#: The same rig turned exactly: joints agree to float rounding of the turn (1e-16 relative), magnified by
#: the stages' least-squares fits; a millionth of the face height is far above that and far below any
#: change of layout.
ROUNDING = 1e-6
TILT_DEG = 0.01  # a frame error of a hundredth of a degree (the detector's is 0.1°-0.7°, see the bench)


def _partner_distances(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Distance of each point of A to its partner in B (the one-to-one assignment of least total distance)."""
    D = np.linalg.norm(A[:, None] - B[None], axis=2)
    i, j = linear_sum_assignment(D)
    return D[i, j]


def test_turned_mask_with_its_frame_gets_the_turned_bones():
    """The MediaPipe mask, turned at random with its frame turned alike: the same bones turned, and still
    the same layout when the frame handed over is a hundredth of a degree off."""
    m = facebones.load_mesh(corpus_file("mediapipe-canonical/canonical_face_model.obj"))
    R0 = facebones.rig(m, clips=False).frame.R
    a = facebones.rig(m, clips=False, up=R0[1], forward=R0[2])
    h = float(a.face.features.h_face)
    facial = np.array([n.startswith("face_") for n in a.joint_names])
    Q = Rotation.random(random_state=4)
    axis = np.random.default_rng(5).normal(size=3)
    tilt = Rotation.from_rotvec(np.radians(TILT_DEG) * axis / np.linalg.norm(axis))
    for T, tol in ((Rotation.identity(), ROUNDING), (tilt, SAME_LAYOUT)):
        R = (Q * T).apply(a.frame.R)
        b = facebones.rig((Q.apply(m.V), m.parts), clips=False, up=R[1], forward=R[2])
        assert b.joint_names == a.joint_names
        back = Q.inv().apply(b.joint_positions)
        d = _partner_distances(a.joint_positions[facial], back[facial]) / h
        assert d.max() <= tol, (T.magnitude(), d.max())
        if tol == ROUNDING:  # turned exactly: every joint, by name
            assert np.abs(back - a.joint_positions).max() <= ROUNDING * h


def test_symmetric_kmeans_turns_with_points_about_the_mirror_normal():
    """A turn about x (the mirror-plane normal) keeps the fold: with no mouth line the centres turn with
    the points, to rounding (the seeds' order and draws do not change under a motion)."""
    rng = np.random.default_rng(0)
    half = rng.normal(size=(300, 3)) * [1.0, 1.5, 0.4] + [1.2, 0, 0]
    X = np.concatenate([half, half * [-1, 1, 1], rng.normal(size=(80, 3)) * [0.0, 2.0, 0.4]])
    w = 1.0 + rng.random(len(X))
    km = SymmetricFaceKMeans(n_clusters=9, n_init=4, random_state=1).fit(X, sample_weight=w)
    Q = Rotation.from_rotvec([np.radians(37.0), 0, 0])
    kr = SymmetricFaceKMeans(n_clusters=9, n_init=4, random_state=1).fit(Q.apply(X), sample_weight=w)
    assert kr.n_mid_ == km.n_mid_
    d = _partner_distances(km.cluster_centers_, Q.inv().apply(kr.cluster_centers_))
    assert d.max() <= 1e-9 * np.ptp(X, axis=0).max()
    assert kr.inertia_ == pytest.approx(km.inertia_, rel=1e-9)
