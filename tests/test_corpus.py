"""Every head of the corpus rigs into a validator-clean GLB that keeps every input vertex."""

import numpy as np
import pytest
from conftest import corpus_file

from facebones.export import build_glb
from facebones.gltf_read import read_glb
from facebones.io import load_mesh
from facebones.pipeline import rig
from facebones.validate import validate_bytes

HEADS = [
    "ict-facekit/generic_neutral_mesh.obj",
    "mediapipe-canonical/canonical_face_model.obj",
    "lee-perry-smith/LeePerrySmith.obj",
    "robot-expressive-head/robot_head_neutral.obj",
    "suzanne/suzanne.obj",
    "suzanne/suzanneHi.obj",
]


@pytest.mark.parametrize("rel", HEADS)
@pytest.mark.parametrize("density", ["sparse", "dense"])
def test_corpus_head_rigs_clean(rel, density):
    m = load_mesh(corpus_file(rel))
    r = rig(m.V, m.parts, density=density)
    assert (r.weights >= 0).all()
    np.testing.assert_allclose(r.weights.sum(1), 1.0, atol=1e-9)
    data = build_glb(r.V, r.parts, r.joint_names, r.joint_parents, r.joint_positions, r.joints, r.weights)
    rep = validate_bytes(data)
    assert rep["issues"]["numErrors"] == 0, rep["issues"]["messages"][:5]
    assert rep["issues"]["numWarnings"] == 0, rep["issues"]["messages"][:5]
    g = read_glb(data)
    np.testing.assert_array_equal(g["V"], m.V.astype(np.float32))
    assert sum(len(f) for _, f in g["parts"]) == sum(len(f) for _, f in m.parts)
    assert len(g["joint_names"]) == len(r.joint_names)


@pytest.mark.parametrize("ext", [".ply", ".stl", ".off", ".glb"])
def test_other_formats_load_and_rig(tmp_path, ext):
    import trimesh

    m = load_mesh(corpus_file("suzanne/suzanneHi.obj"))
    path = tmp_path / f"head{ext}"
    trimesh.Trimesh(m.V, m.F, process=False).export(path)
    back = load_mesh(path)
    if ext != ".stl":  # STL stores triangle soup: vertices are per face
        np.testing.assert_allclose(back.V, m.V, rtol=1e-6, atol=1e-4)
    r = rig(back.V, back.parts, n_bones=12)
    assert r.skeleton.facial.sum() == 12
    data = build_glb(r.V, r.parts, r.joint_names, r.joint_parents, r.joint_positions, r.joints, r.weights)
    assert validate_bytes(data)["issues"]["numErrors"] == 0


def test_nasty_topology_never_fails():
    """Holes, islands, a non-manifold fin, zero-area and duplicate faces, stray vertices."""
    m = load_mesh(corpus_file("suzanne/suzanneHi.obj"))
    V, F = m.V.copy(), m.F.copy()
    F = F[np.random.default_rng(0).random(len(F)) > 0.03]  # holes
    n = len(V)
    e = F[0]
    fin = np.array([[e[0], e[1], n]])  # third face on an edge: non-manifold
    V = np.vstack([V, V[e[0]] + [0, 0, 5.0], V[:3] * 0.0 + [500, 500, 500]])  # + island far away
    island = np.array([[n + 1, n + 2, n + 3]])
    zero = np.array([[e[0], e[0], e[1]], [e[0], e[1], e[1]], [e[0], e[1], e[2]]])  # degenerate + duplicate
    V = np.vstack([V, [[1e3, 0, 0]]])  # unreferenced vertex
    parts = [("skin", np.vstack([F, fin, zero])), ("island", island)]
    r = rig(V, parts, n_bones=10)
    assert (r.weights >= 0).all()
    np.testing.assert_allclose(r.weights.sum(1), 1.0, atol=1e-9)
    assert np.isfinite(r.joint_positions).all()
    data = build_glb(r.V, r.parts, r.joint_names, r.joint_parents, r.joint_positions, r.joints, r.weights)
    assert validate_bytes(data)["issues"]["numErrors"] == 0
