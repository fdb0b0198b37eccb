"""One mesh check: every door that takes a mesh refuses a broken one with the same words."""

import numpy as np
import pytest

from facebones import meshcheck as mc
from facebones.errors import FacebonesError
from facebones.export import build_glb
from facebones.face.detect import render_depth_view
from facebones.pipeline import rig
from facebones.render import render_view

V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
F = np.array([[0, 1, 2], [0, 2, 3]])
BAD = np.array([[0, 1, 2], [0, 2, 9]])  # vertex 9 of 4


def _doors(faces):
    one = np.zeros((len(V), 4), np.int64)
    w = np.zeros((len(V), 4))
    w[:, 0] = 1
    return {
        "pipeline": lambda: rig(V, [("skin", faces)], n_bones=2),
        "export": lambda: build_glb(V, [("skin", faces)], ["root"], np.array([-1]), np.zeros((1, 3)), one, w),
        "render": lambda: render_view(V, [("skin", faces)], size=(16, 16)),
        "detect": lambda: render_depth_view(V, faces, np.eye(3), size=16),
    }


@pytest.mark.parametrize("door", ["pipeline", "export", "render", "detect"])
def test_a_face_past_the_vertices_is_one_message_at_every_door(door):
    with pytest.raises(FacebonesError, match=r"a face refers to vertex 9, but there are 4 vertices"):
        _doors(BAD)[door]()


@pytest.mark.parametrize("door", ["pipeline", "export", "render", "detect"])
def test_non_integer_faces_are_refused_at_every_door(door):
    with pytest.raises(FacebonesError, match=r"triangles must be an \(m, 3\) integer array"):
        _doors(F.astype(float))[door]()


def test_nan_vertex_named():
    W = V.copy()
    W[2, 1] = np.nan
    with pytest.raises(FacebonesError, match="vertex 2 has a NaN"):
        mc.check_mesh(W, [("skin", F)], "head.obj")


def test_outlier_named_and_optional():
    W = np.vstack([V, np.random.default_rng(0).random((50, 3)), [[1e7, 0, 0]]])
    with pytest.raises(FacebonesError, match=r"head.obj: vertex 54 .* mesh sizes away"):
        mc.check_vertices(W, "head.obj")
    assert mc.check_vertices(W, outliers=False).shape == W.shape


def test_flat_and_faceless_meshes():
    with pytest.raises(FacebonesError, match="line or a point"):
        mc.check_mesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [("a", [[0, 1, 2]])])
    with pytest.raises(FacebonesError, match="no faces"):
        mc.check_mesh(V, [("a", np.zeros((0, 3), int))])


def test_parts_kept_in_order_without_empty_ones_and_input_untouched():
    V0, F0 = V.copy(), F.copy()
    W, parts = mc.check_mesh(V, [("a", F[:1]), ("empty", []), ("b", F[1:])])
    assert [n for n, _ in parts] == ["a", "b"]
    assert W is not V and np.array_equal(V, V0) and np.array_equal(F, F0)
    assert all(f.dtype == np.int64 for _, f in parts)


def test_parts_must_be_pairs():
    with pytest.raises(FacebonesError, match=r"\(name, faces\) pairs"):
        mc.check_parts(F, 4)
    with pytest.raises(FacebonesError, match=r"\(name, faces\) pairs"):
        mc.check_parts([F], 4)
