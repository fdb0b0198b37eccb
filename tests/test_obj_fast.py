"""The vectorised OBJ reader gives what the line-by-line reader gives, bit for bit (issue 10)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import corpus_file

from facebones.errors import FacebonesError
from facebones.io import _parse_obj, _scan_obj_fast, _unique_corner_rows, load_mesh

CORPUS_OBJS = [
    "ict-facekit/generic_neutral_mesh.obj",
    "lee-perry-smith/LeePerrySmith.obj",
    "mediapipe-canonical/canonical_face_model.obj",
    "robot-expressive-head/robot_head_neutral.obj",
    "suzanne/suzanne.obj",
    "suzanne/suzanneHi.obj",
]


def assert_identical(a, b, where="mesh") -> None:
    """Same type, same fields; arrays with the same dtype, shape and bytes."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray), where
        assert (a.dtype, a.shape) == (b.dtype, b.shape), (where, a.dtype, b.dtype, a.shape, b.shape)
        assert a.tobytes() == b.tobytes(), where
    elif dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_identical(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), (where, a, b)
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_identical(x, y, f"{where}[{i}]")
    else:
        assert type(a) is type(b) and a == b, (where, a, b)


def both(text: str, base=None, *, fast_expected: bool):
    """Parse ``text`` with and without the fast path; check whether the fast path took the file."""
    lines = list(map(str.strip, text.splitlines()))
    assert (_scan_obj_fast(lines) is not None) == fast_expected
    fast = _parse_obj(text, "t.obj", base, fast=True)
    slow = _parse_obj(text, "t.obj", base, fast=False)
    assert_identical(fast, slow)
    return fast


@pytest.mark.parametrize("rel", CORPUS_OBJS)
def test_corpus_obj_fast_equals_general(rel):
    path = corpus_file(rel)
    text = path.read_text()
    assert _scan_obj_fast(list(map(str.strip, text.splitlines()))) is not None  # the fast path is taken
    fast = load_mesh(path)
    found = []
    slow = _parse_obj(text, str(path), path.parent, fast=False, files=found)
    assert fast.files == (str(path), *found)  # the mesh file, then its MTL and texture files
    assert_identical(fast, dataclasses.replace(slow, files=fast.files))


# Mixed polygons (3, 4, 5 corners), o / g / usemtl, comments, blank lines, CRLF, vertices defined
# between faces (relative indices count only what came before), a vt index out of range and a 0.
MIXED = (
    "# made by hand\r\n"
    "mtllib m.mtl\r\n"
    "o head\r\n"
    "v 0 0 0\r\nv 1 0 0\r\nv 1 1 0\r\nv 0 1 0\r\n"
    "vt 0 0\r\nvt 1 0\r\nvt 1 1\r\nvt 0 1\r\n"
    "vn 0 0 1\r\nvn 0 0 2\r\n"
    "\r\n"
    "g skin\r\n"
    "usemtl red\r\n"
    "f 1/1/1 2/2/1 3/3/2 4/4/2\r\n"
    "f -4/-4/-2 -3/-3/-1 -1/-1/-1\r\n"
    "   # an indented comment\r\n"
    "v 2 0 0\r\nv 2 1 0\r\nv 3 0.5 0\r\n"
    "vt 0.5 0.5\r\n"
    "usemtl blue\r\n"
    "f 2/2/1 -3/9/1 -2/0/2 3/5/1 -1/-1/-1\r\n"
    "g eyes\r\n"
    "f 5/5/1 6/5/1 7/5/1\r\n"
    "usemtl red\r\n"
    "s off\r\n"
    "f 1/1/1 3/3/1 4/4/1\r\n"
)


def test_mixed_polygons_relative_indices_and_groups(tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n")
    m = both(MIXED, tmp_path, fast_expected=True)
    assert [n for n, _ in m.parts] == ["red", "blue", "eyes"]
    red, blue, eyes = (f for _, f in m.parts)
    np.testing.assert_array_equal(red, [[0, 1, 2], [0, 2, 3], [0, 1, 3], [0, 2, 3]])
    # the fifth vertex line comes after the first faces: -3 there is vertex 4 (0-based), not 1
    np.testing.assert_array_equal(blue, [[1, 4, 5], [1, 5, 2], [1, 2, 6]])
    np.testing.assert_array_equal(eyes, [[4, 5, 6]])
    a = m.assets
    assert a.node_names == ("skin", "skin", "eyes")
    assert (a.materials[0].name, a.materials[1].name, a.materials[2]) == ("red", "blue", None)
    np.testing.assert_allclose(a.materials[1].base_color, (0.0, 0.0, 1.0, 1.0))
    # vt 9 and vt 0 do not exist: those corners have no UV (0, 0), the rest keep theirs
    blue_uv = a.uv0[a.faces[1]]
    np.testing.assert_array_equal(blue_uv[0], [[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])


@pytest.mark.parametrize(
    "faces",
    [
        "f 1 2 3\nf 1 3 4 5\nf -5 -4 -3\n",  # v
        "f 1/1 2/2 3/3\nf 1/1 3/3 4/4 5/1\n",  # v/vt
        "f 1//1 2//1 3//2\nf 1//2 3//2 4//1 5//1\n",  # v//vn
        "f 1/1/1 2/2/1 3/3/2\nf 1/4/2 3/3/2 4/2/1 5/1/1\n",  # v/vt/vn
    ],
)
def test_each_corner_form(faces):
    head = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 2 0\n"
    head += "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nvn 0 1 0\n"
    m = both(head + faces, fast_expected=True)
    np.testing.assert_array_equal(m.parts[0][1][:3], [[0, 1, 2], [0, 2, 3], [0, 3, 4]])


@pytest.mark.parametrize(
    "text",
    [
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n",  # sRGB colours
        "v 0 0 0 1 0 0 1\nv 1 0 0 0 1 0 1\nv 0 1 0 0 0 1 1\nf 1 2 3\n",  # colours and a w
        "v 0 0 0 1\nv 1 0 0 1\nv 0 1 0 1\nf 1 2 3\n",  # w only
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25\nvt 0.5\nvt 1\nf 1/1 2/2 3/3\n",  # 1-D vt
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.25 1 0\nvt 0.5 1 0\nvt 1 1 0\nf 1/1 2/2 3/3\n",  # 3-D vt
        "v -1.5e-3 +2. .5\nv 1E2 0 0\nv 0 1 -0\nf 1 2 3\n",  # number spellings
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 9 9 9\n",  # no faces at all
        "o only\ng named\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\ng\nf 3 2 1\n",  # empty g
        "g tête\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",  # a non-ASCII group name
        "v\t9 9 9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",  # a tab after the tag: not a 'v' line (as before)
        "v 0 0 0\r\nv 1 0 0\nv 0 1 0\x0bf 1 2 3\n",  # line ends: CRLF, and a vertical tab ends a line
    ],
)
def test_vertex_forms_taken_fast(text):
    both(text, fast_expected=True)


@pytest.mark.parametrize(
    "text",
    [
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\nf 1/1 2/1 3/1\nf 1//1 2//1 3//1\n",  # mixed forms
        "v 0 0 0\nv 1 0 0\nv nan 1 0\nv inf 1 0\nf 1 2 3\nf 1 2 4\n",  # words: NaN and inf are numbers too
        "v 0 0 0 # origin\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",  # a comment after the numbers
        "v 0 0 0\nv 1  0 0\nv 0 1 0\nf 1 2 3\n",  # double space
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\nf 1 2 3\n",  # a two-corner face is skipped
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/1/1 2/1/1/1 3/1/1/1\n",  # four fields
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\nf 1 2 3\n",  # fine: mixed arity, not here
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0\nf 1 2 3\n",  # colours on some lines only
        "v 0 0 0 1 0 x\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n",  # a colour that is no number
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0 0\nf 1/1 2/2 3/1\n",  # vt lines of 2 and 3 numbers
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/ 2/ 3/\n",  # empty vt fields
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1/ 2/1/ 3/1/\nvt 0 0\n",  # empty vn fields, vt after use
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//\n",  # one empty vn field
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0.5 0.5\nf 1/1 2/1-1 3/1\n",  # a vt field that is no number
    ],
)
def test_odd_files_fall_back_with_the_same_result(text):
    fast_expected = text.startswith("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4")
    both(text, fast_expected=fast_expected)


@pytest.mark.parametrize(
    "text, message",
    [
        ("v 0 0 0\nv 1 0 0\nf 1 2 3\n", "refers to a vertex that does not exist"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 0 1 2\n", "refers to a vertex"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "refers to a vertex"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3-\n", "bad face index"),
        ("v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n", "needs 3 coordinates"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0e\nf 1 2 3\n", "must be numbers"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0\nf 1 2 3\n", "needs 3 numbers"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 \\\n3\n", "bad face index"),  # no line continuations
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 # comment\n", "bad face index '#'"),
        ("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", "0 vertices so far"),
    ],
)
def test_malformed_files_give_the_general_readers_message(text, message):
    assert _scan_obj_fast(list(map(str.strip, text.splitlines()))) is None
    with pytest.raises(FacebonesError, match=message) as fast:
        _parse_obj(text, "t.obj", fast=True)
    with pytest.raises(FacebonesError) as slow:
        _parse_obj(text, "t.obj", fast=False)
    assert str(fast.value) == str(slow.value)


def test_unique_corner_rows_is_numpys_unique_by_rows():
    rng = np.random.default_rng(7)
    for n_uv, n_nrm in ((0, 0), (5, 0), (0, 4), (30, 9)):
        keys = np.column_stack(
            [rng.integers(0, 50, 4000), rng.integers(-1, n_uv, 4000), rng.integers(-1, n_nrm, 4000)]
        )
        want, want_inv = np.unique(keys, axis=0, return_inverse=True)
        got, got_inv = _unique_corner_rows(keys, n_uv, n_nrm)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(got_inv, want_inv.reshape(-1))
    big = np.array([[2**40, 2**30 - 2, 3], [2**40, -1, 3], [1, 5, -1]], np.int64)  # > 63 bits packed
    got, inv = _unique_corner_rows(big, 2**30, 2**10)
    np.testing.assert_array_equal(got, np.unique(big, axis=0))
    np.testing.assert_array_equal(got[inv], big)
