"""Lip seal: skin weights do not cross the mouth slit (facebones.weights.seal_lips)."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from conftest import REPO, corpus_file

import facebones.weights as wt
from facebones import topology as tp
from facebones.constants import WELD_TOL
from facebones.expressions import pose_arrays
from facebones.face.landmarks import mouth_corner, mouth_slit_curve
from facebones.gltf_read import pose_globals, skin_vertices
from facebones.pipeline import rig as rig_head
from facebones.weights import dense_from_top, lower_bones

sys.path.insert(0, str(REPO / "bench" / "quality"))
from regions import ict_regions  # noqa: E402


@pytest.fixture(scope="module")
def ict():
    from facebones.io import load_mesh

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    lm = json.loads(corpus_file("ict-facekit/vertex_indices.json").read_text())["idx_to_landmark_verts"]
    reg = ict_regions(m.V, m.F, np.asarray(lm))  # from the mesh and its landmarks, not the shapes
    r = rig_head(m.V, m.parts)
    return m, r, reg


def test_lips_take_no_weight_from_the_other_side(ict):
    _, r, reg = ict
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    low = lower_bones(r.skeleton)
    assert W[reg["lip_upper"]][:, low].sum(1).mean() <= 0.10
    assert W[reg["lip_lower"]][:, ~low].sum(1).mean() <= 0.10


def test_weights_stay_a_partition_of_unity(ict):
    _, r, _ = ict
    assert (r.weights >= 0).all()
    np.testing.assert_allclose(r.weights.sum(1), 1.0, atol=1e-9)
    assert r.joints.shape[1] == 4


def _welded(r, m):
    pa = tp.classify_parts(r.frame.to_frame(m.V), m.F, r.frame.size, WELD_TOL * r.frame.size)
    sm = pa.role == tp.SKIN
    return pa, np.flatnonzero(sm), pa.Fw[sm[pa.Fw].all(1)]


def test_the_seal_is_mirror_symmetric(ict):
    m, r, _ = ict
    pa, skin, Fs = _welded(r, m)
    f = r.face.features
    s, rows, side = wt.lip_regions(pa.U, Fs, skin, f)
    s2, rows2, side2 = wt.lip_regions(pa.U * [-1.0, 1.0, 1.0], Fs[:, ::-1], skin, f)
    np.testing.assert_array_equal(rows, rows2)
    np.testing.assert_allclose(s, s2, atol=1e-12)
    np.testing.assert_array_equal(side, side2)
    # the slit curve and the strength depend on |x| only
    xs, ys = mouth_slit_curve(pa.U[f.fit_idx], f)
    xs2, ys2 = mouth_slit_curve(pa.U[f.fit_idx] * [-1.0, 1.0, 1.0], f)
    np.testing.assert_allclose(ys, ys2)


SEAL_FAR_P99 = 0.01  # far from the mouth, 99% of the vertices change by less than this
SEAL_FAR_MEAN = 0.002  # ... and the mean change is below this


def _far_change(V, parts, monkeypatch, **kw):
    sealed = rig_head(V, parts, **kw)
    with monkeypatch.context() as mp:
        mp.setattr(wt, "lip_regions", lambda *a: None)
        plain = rig_head(V, parts, **kw)
    b = len(sealed.joint_names)
    Ws, Wp = dense_from_top(sealed.joints, sealed.weights, b), dense_from_top(plain.joints, plain.weights, b)
    f = sealed.face.features
    H = sealed.frame.to_frame(V)
    D = float(f.nose[1] - f.y_chin)
    far = (np.abs(H[:, 1] - f.y_mouth) > 0.6 * D) | (np.abs(H[:, 0]) > 1.5 * mouth_corner(f))
    assert far.sum() > 0.5 * len(V)
    return np.abs(Ws[far] - Wp[far]).max(1)


def test_the_seal_is_local(monkeypatch):
    """The seal takes lip vertices out of the other side's seeds, so a bone that sat on the lips
    diffuses a little less everywhere: a few far vertices shift (ICT: at most 0.07), almost all
    stay put. (On an 8-bone synthetic head, where one bone is mostly lip, the 99th percentile
    is 0.015: the fewer the bones, the less local the seal.)"""
    from facebones.io import load_mesh

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    d = _far_change(m.V, m.parts, monkeypatch)
    assert np.percentile(d, 99) < SEAL_FAR_P99 and d.mean() < SEAL_FAR_MEAN


def test_jaw_open_leaves_the_upper_lip_still(ict):
    _, r, reg = ict
    b = len(r.joint_names)
    ibm = np.tile(np.eye(4), (b, 1, 1))
    ibm[:, :3, 3] = -r.joint_positions
    rot, tr = pose_arrays(r, {"26": 1.0})
    G = pose_globals(r.joint_parents, r.joint_positions, rot, tr)
    d = np.linalg.norm(skin_vertices(r.V, r.joints, r.weights, G, ibm) - r.V, axis=1)
    up, lo = d[reg["lip_upper"]].mean(), d[reg["lip_lower"]].mean()
    assert lo > 0
    assert up < 0.10 * lo


def test_jaw_drop_folds_no_skin_beside_the_mouth_corners(ict):
    """The four-influence truncation keeps each vertex's jaw-side share (weights.top_influences with
    the jaw's bones): before, a head-side cheek bone kept on one vertex of ICT's modiolus and a
    jaw-side lip bone on its neighbour stepped the share by 6 %, and the jaw turned a triangle 9 mm
    lateral of the right corner over from 12°. The jaw alone at 14° (AU26 at 1 plus 40 %) folds no
    triangle outside the fold zones."""
    from facebones.kinematics import axis_angle_quat
    from facebones.limits import fold_zone

    _, r, _ = ict
    F, zone = fold_zone(r)
    F = F[~zone]
    rot, tr = pose_arrays(r, {})
    rot[r.skeleton.index("jaw")] = axis_angle_quat(r.frame.R[0], np.radians(14.0))
    b = len(r.joint_names)
    ibm = np.tile(np.eye(4), (b, 1, 1))
    ibm[:, :3, 3] = -r.joint_positions
    G = pose_globals(r.joint_parents, r.joint_positions, rot, tr)
    V = skin_vertices(r.V, r.joints, r.weights, G, ibm)
    n0 = np.cross(r.V[F[:, 1]] - r.V[F[:, 0]], r.V[F[:, 2]] - r.V[F[:, 0]])
    n1 = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert int((np.einsum("ij,ij->i", n0, n1) < 0).sum()) == 0


@pytest.fixture(scope="module")
def lps():
    from facebones.io import load_mesh

    m = load_mesh(corpus_file("lee-perry-smith/LeePerrySmith.obj"))
    return m, rig_head(m.V, m.parts)


def test_jaw_open_flips_no_lip_of_a_closed_mouth_scan(lps):
    """AU26 at 1 on Lee Perry-Smith (no teeth, closed lips): no skin triangle outside the fold zones,
    the mouth interior judged too, turns over (a slit curve from the vertices' profile ran 0.05-0.15
    below the lips' edge loop beside the mid-line, the lower lip's top seeded the upper side, and the
    inner lips near the right corner folded)."""
    from facebones.limits import fold_zone

    _, r = lps
    F, zone = fold_zone(r, interior=False)
    F = F[~zone]
    b = len(r.joint_names)
    ibm = np.tile(np.eye(4), (b, 1, 1))
    ibm[:, :3, 3] = -r.joint_positions
    rot, tr = pose_arrays(r, {"26": 1.0})
    V = skin_vertices(
        r.V, r.joints, r.weights, pose_globals(r.joint_parents, r.joint_positions, rot, tr), ibm
    )
    n0 = np.cross(r.V[F[:, 1]] - r.V[F[:, 0]], r.V[F[:, 2]] - r.V[F[:, 0]])
    n1 = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert int((np.einsum("ij,ij->i", n0, n1) < 0).sum()) == 0
