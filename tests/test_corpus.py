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
