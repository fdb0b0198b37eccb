"""Static whole figures (issue 20, item 2): heads are not figures; a figure's head is found."""

import time

import numpy as np
import pytest
from conftest import corpus_file
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from facebones.figure import figure_head

#: Measured (see facebones/figure.py): RPM 1.00 / 0.95, Rocketbox 0.81-0.96 / 0.92-1.00 over rotations.
HUMAN_RECALL = 0.80
HUMAN_PRECISION = 0.90
#: The fox: 1.00 / 0.90-0.91.
FOX_RECALL = 0.95
FOX_PRECISION = 0.85
#: The robot with its up given (without it, see the module's limits): 0.98 / 0.81.
ROBOT_RECALL = 0.95
ROBOT_PRECISION = 0.75
#: A 30k-vertex head must be answered in well under 0.1 s.
HEAD_SECONDS = 0.1

HEADS = [
    "ict-facekit/generic_neutral_mesh.obj",
    "mediapipe-canonical/canonical_face_model.obj",
    "lee-perry-smith/LeePerrySmith.obj",
    "robot-expressive-head/robot_head_neutral.obj",
    "suzanne/suzanne.obj",
    "suzanne/suzanneHi.obj",
    "rpm-template-xr/head.obj",
    "rocketbox-female-adult-01/head.obj",
]
HUMANS = [
    "rpm-template-xr/rpm_core_Template_Mesh_XR.glb",
    "rocketbox-female-adult-01/rocketbox-female-adult-01.glb",
]
FOX = "quaternius-fox/Fox.glb"
ROBOT = "robot-expressive/RobotExpressive.glb"


def _load(rel):
    from facebones.io import load_mesh

    m = load_mesh(corpus_file(rel))
    return m.V, np.concatenate([p[1] for p in m.parts])


_TRUTH = {}


def _truth(rel, V):
    """The rigged scene's head region (find_head), as a mask over load_mesh's vertices (matched by
    the pieces' stored positions, which load_mesh reads)."""
    if rel not in _TRUTH:
        from facebones.character import find_head
        from facebones.formats.gltf import read_scene

        s = read_scene(corpus_file(rel))
        info = find_head(s)
        W = s.world_matrices()
        P = []
        for p in info.pieces:
            prim = s.doc["meshes"][p["mesh"]]["primitives"][p["prim"]]
            X = s.accessor(prim["attributes"]["POSITION"]).astype(float)[p["verts"]]
            M = W[p["node"]]
            P.append(X @ M[:3, :3].T + M[:3, 3])
        P = np.concatenate(P)
        d, _ = cKDTree(P).query(V)
        _TRUTH[rel] = d < 1e-6 * np.ptp(V, 0).max()
    return _TRUTH[rel]


def _scores(mask, truth):
    hit = (mask & truth).sum()
    return hit / truth.sum(), hit / max(mask.sum(), 1)


@pytest.mark.parametrize("rel", HEADS)
def test_heads_are_not_figures(rel):
    V, F = _load(rel)
    t = time.perf_counter()
    assert figure_head(V, F) is None
    assert time.perf_counter() - t < HEAD_SECONDS


def test_front_half_face_mask_is_not_a_figure():
    V, F = _load(HEADS[0])
    keep = np.zeros(len(V), bool)
    keep[:9409] = True
    keep &= V[:, 2] >= np.median(V[:9409, 2])
    idx = np.cumsum(keep) - 1
    assert figure_head(V[keep], idx[F[keep[F].all(1)]]) is None


THRESH = {
    HUMANS[0]: (HUMAN_RECALL, HUMAN_PRECISION),
    HUMANS[1]: (HUMAN_RECALL, HUMAN_PRECISION),
    FOX: (FOX_RECALL, FOX_PRECISION),
}


@pytest.mark.parametrize("rel", [*HUMANS, FOX])
def test_figures_found_upright_rotated_scaled(rel):
    V, F = _load(rel)
    truth = _truth(rel, V)
    rec_min, prec_min = THRESH[rel]
    h = figure_head(V, F)
    assert h is not None
    assert h.up @ [0, 1, 0] > 0.95, h.up
    rec, prec = _scores(h.mask, truth)
    assert rec >= rec_min and prec >= prec_min, (rec, prec, h.why)
    for seed in range(5):
        R = Rotation.random(random_state=seed).as_matrix()
        for scale in (0.01, 100.0):
            g = figure_head(V @ R.T * scale, F)
            assert g is not None, (seed, scale)
            assert (R.T @ g.up) @ [0, 1, 0] > 0.95, (seed, scale, g.why)
            rec, prec = _scores(g.mask, truth)
            assert rec >= rec_min and prec >= prec_min, (seed, scale, rec, prec, g.why)


def test_fox_head_is_at_its_front():
    V, F = _load(FOX)
    h = figure_head(V, F)
    assert h.head_axis @ [0, 0, 1] > 0.9 and "quadruped" in h.why


def test_robot_with_up_given():
    V, F = _load(ROBOT)
    truth = _truth(ROBOT, V)
    for seed in (None, 3):
        R = np.eye(3) if seed is None else Rotation.random(random_state=seed).as_matrix()
        h = figure_head(V @ R.T, F, up=R @ [0.0, 1.0, 0.0])
        assert h is not None
        rec, prec = _scores(h.mask, truth)
        assert rec >= ROBOT_RECALL and prec >= ROBOT_PRECISION, (rec, prec, h.why)


def _box(lo, hi):
    c = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    f = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return np.asarray(lo, float) + c * (np.asarray(hi, float) - lo), f


def _ball(c, r, n=12):
    """A UV sphere (closed, welded) of radius r at c."""
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1)[1:-1], np.linspace(0, 2 * np.pi, 2 * n, endpoint=False))
    P = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], -1).reshape(-1, 3)
    V = np.concatenate([P, [[0, 1, 0], [0, -1, 0]]]) * r + c
    idx = np.arange(len(P)).reshape(2 * n, n - 1)
    F = []
    for i in range(2 * n):
        j = (i + 1) % (2 * n)
        for k in range(n - 2):
            F += [[idx[i, k], idx[j, k], idx[j, k + 1]], [idx[i, k], idx[j, k + 1], idx[i, k + 1]]]
        F += [[len(P), idx[j, 0], idx[i, 0]], [len(P) + 1, idx[i, -1], idx[j, -1]]]
    return V, np.array(F)


def _stick_figure():
    """7.5 heads tall: legs, a body, asymmetric arms (one raised beside the head at shoulder
    width, thinner than the neck: the profile follows the largest section per plane), a neck, a head."""
    parts = [
        _box([-0.3, 0, -0.1], [-0.1, 3.5, 0.1]),
        _box([0.15, 0, -0.1], [0.35, 3.5, 0.1]),
        _box([-0.4, 3.5, -0.2], [0.4, 6.3, 0.2]),
        _box([-1.6, 5.8, -0.1], [-0.4, 6.1, 0.1]),
        _box([0.8, 5.9, -0.08], [0.98, 7.4, 0.08]),
        _box([-0.12, 6.3, -0.12], [0.12, 6.65, 0.12]),
        _ball([0, 7.05, 0], 0.4),
    ]
    V, F, o = [], [], 0
    for v, f in parts:
        V.append(v)
        F.append(f + o)
        o += len(v)
    head = np.zeros(o, bool)
    head[o - len(parts[-1][0]) :] = True
    return np.concatenate(V), np.concatenate(F), head


def test_stick_figure_head_not_the_raised_arm():
    V, F, head = _stick_figure()
    h = figure_head(V, F)
    assert h is not None and h.mask[head].all()
    arm = np.zeros(len(V), bool)
    arm[32:40] = True
    assert not h.mask[arm].any()


def test_stick_figure_mirror_and_rotation_invariant():
    V, F, _ = _stick_figure()
    base = figure_head(V, F).mask
    mirrored = figure_head(V * [-1, 1, 1], F[:, ::-1])
    assert np.array_equal(mirrored.mask, base)  # vertex i mirrored is vertex i
    for seed in range(3):
        R = Rotation.random(random_state=seed).as_matrix()
        assert np.array_equal(figure_head(V @ R.T, F).mask, base)
