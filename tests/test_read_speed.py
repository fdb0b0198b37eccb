"""The whole-buffer OBJ reader (issue 19) gives what the line-by-line reader gives, bit for bit.

Invariants only: timings are in bench/bench_scale.py --read.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_obj_fast import assert_identical

from facebones import io
from facebones.errors import FacebonesError
from facebones.io import _parse_decimals, _parse_obj, _scan_obj_bytes

SEEDS = range(12)


def number(rng: np.random.Generator) -> str:
    """A coordinate as exporters write it: %g, %f, scientific, signs, long digit strings, -0."""
    x = float(rng.normal() * 10.0 ** rng.integers(-8, 6))
    style = int(rng.integers(0, 9))
    if style == 0:
        return f"{x:.6g}"
    if style == 1:
        return f"{x:.6f}"
    if style == 2:
        return f"{x:.4e}"
    if style == 3:
        return repr(x)  # up to 17 digits
    if style == 4:
        return f"{x:+.3f}"
    if style == 5:
        return str(int(rng.integers(-50, 50)))
    if style == 6:
        return rng.choice(["-0", "0", "-0.0", ".5", "-.25", "5.", "1E3", "2.5e+02", "-3e-07"])
    if style == 7:
        return f"{x:.17g}"
    return f"{x:.2f}"


def random_obj(rng: np.random.Generator, *, eol: str = "\n") -> str:
    """A random mesh with v / vt / vn, polygons, groups, materials, comments, relative indices."""
    n, t, q = (int(rng.integers(4, 40)) for _ in range(3))
    form = int(rng.integers(0, 4))  # v, v/vt, v//vn, v/vt/vn
    out = ["# random test mesh", "mtllib m.mtl"]
    defined = [0, 0, 0]

    def emit_vertices(k: int) -> None:
        for _ in range(k):
            out.append("v " + " ".join(number(rng) for _ in range(3)))
            defined[0] += 1
        for _ in range(k):
            out.append("vt " + " ".join(number(rng) for _ in range(2)))
            defined[1] += 1
        for _ in range(k):
            out.append("vn " + " ".join(number(rng) for _ in range(3)))
            defined[2] += 1

    emit_vertices(max(n, t, q))
    for block in range(int(rng.integers(1, 5))):
        out.append(rng.choice([f"o obj{block}", f"g grp{block}", f"usemtl mat{block % 2}", "s 1", ""]))
        if rng.random() < 0.3:
            emit_vertices(int(rng.integers(1, 5)))  # vertices between faces
        for _ in range(int(rng.integers(1, 30))):
            k = int(rng.choice([3, 3, 3, 4, 5]))
            corners = []
            for _ in range(k):
                idx = []
                for count in defined:
                    i = int(rng.integers(1, count + 1))
                    idx.append(str(i - count - 1) if rng.random() < 0.2 else str(i))  # negative: relative
                v, vt, vn = idx
                corners.append([v, f"{v}/{vt}", f"{v}//{vn}", f"{v}/{vt}/{vn}"][form])
            out.append("f " + " ".join(corners))
        if rng.random() < 0.3:
            out.append("# a comment between blocks")
    return eol.join(out) + eol


def parse_both(text: str, base=None):
    """Both readers: the same mesh, or the same error message."""
    try:
        slow = _parse_obj(text, "t.obj", base, fast=False)
    except FacebonesError as exc:
        with pytest.raises(FacebonesError) as fast:
            _parse_obj(text, "t.obj", base, fast=True)
        assert str(fast.value) == str(exc)
        return None
    fast = _parse_obj(text, "t.obj", base, fast=True)
    assert_identical(fast, slow)
    return fast


@pytest.mark.parametrize("seed", SEEDS)
def test_random_meshes_read_the_same_and_take_the_fast_path(seed, tmp_path):
    (tmp_path / "m.mtl").write_text("newmtl mat0\nKd 1 0 0\nnewmtl mat1\nKd 0 0 1\n")
    rng = np.random.default_rng(seed)
    text = random_obj(rng)
    assert _scan_obj_bytes(text.encode()) is not None
    m = parse_both(text, tmp_path)
    assert len(m.V) == text.count("\nv ")
    for as_bytes in (_parse_obj(text.encode(), "t.obj", tmp_path), _parse_obj(text, "t.obj", tmp_path)):
        assert_identical(as_bytes, m)


@pytest.mark.parametrize("seed", SEEDS)
def test_crlf_tabs_and_trailing_space_read_the_same(seed):
    rng = np.random.default_rng(100 + seed)
    text = random_obj(rng, eol="\r\n")
    assert _scan_obj_bytes(text.encode()) is not None  # CRLF: still the fast path
    parse_both(text)
    lines = text.split("\r\n")
    for i in rng.choice(len(lines) - 1, 3, replace=False):
        pick = int(rng.integers(0, 4))
        lines[i] = [lines[i] + " ", lines[i].replace(" ", "\t", 1), "  " + lines[i], lines[i] + "\r"][pick]
    parse_both("\r\n".join(lines))  # a tab, a trailing or leading blank, a lone CR: same result


def test_decimals_are_what_float_reads():
    rng = np.random.default_rng(3)
    toks = [number(rng) for _ in range(30_000)]
    k = 3
    lines = [" ".join(["v"] + toks[i : i + k]) for i in range(0, len(toks), k)]
    got = _parse_decimals("\n".join(lines).encode(), b"v", len(lines), k)
    want = np.array([float(t) for t in toks]).reshape(-1, k)
    assert got.tobytes() == want.tobytes()  # bit for bit, -0.0 included


@pytest.mark.parametrize(
    "tok",
    ["1.2.3", "1e5e5", "1e5.5", "--1", "-", "+", ".", "-.", "e5", "1e", "1e-", "5-3", "1+", ".e1", "1e+-2"],
)
def test_numbers_float_rejects_are_not_read_fast(tok):
    line = f"v 0 {tok} 0"
    assert _parse_decimals(line.encode(), b"v", 1, 3) is None
    text = f"v 0 0 0\n{line}\nv 0 1 0\nf 1 2 3\n"
    with pytest.raises(FacebonesError) as fast:
        _parse_obj(text, "t.obj", fast=True)
    with pytest.raises(FacebonesError) as slow:
        _parse_obj(text, "t.obj", fast=False)
    assert str(fast.value) == str(slow.value)


@pytest.mark.parametrize(
    "text",
    [
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -\n",  # a lone sign
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3-\n",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 --3\n",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n",  # beyond int64
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2/- 3/1\n",
    ],
)
def test_bad_face_fields_read_as_before(text):
    assert _scan_obj_bytes(text.encode()) is None
    parse_both(text)


def test_interleaved_objects_and_many_parts():
    """Per object: its v, vt, vn, then faces with relative indices (as some exporters write)."""
    rng = np.random.default_rng(9)
    out = []
    for o in range(40):
        out.append(f"o piece{o}")
        for _ in range(4):
            out.append("v " + " ".join(number(rng) for _ in range(3)))
            out.append("vt 0.5 0.25")
        out.append(f"usemtl m{o % 3}")
        out.append("f -4/-4 -3/-3 -2/-2 -1/-1")
    text = "\n".join(out)  # no newline at the end
    assert _scan_obj_bytes(text.encode()) is not None
    m = parse_both(text)
    assert len(m.parts) == 3  # parts are named by material
    assert len(m.V) == 160


def test_non_ascii_and_control_characters_take_the_line_readers():
    base = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
    for text in (base + "g tête\nf 1 2 3\n", base + "f 1 2 3\x0cf 3 2 1\n", base + "f 1 2 3\rf 3 2 1\n"):
        assert _scan_obj_bytes(text.encode()) is None
        parse_both(text)
    latin = (base + "g t\xeate\nf 1 2 3\n").encode("latin-1")  # not UTF-8: read as Latin-1, as before
    m = _parse_obj(latin, "t.obj")
    assert [name for name, _ in m.parts] == ["tête"]


def test_unique_corner_rows_two_step_and_counting_paths():
    from facebones.io import _unique_corner_rows

    rng = np.random.default_rng(5)
    for n_uv, n_nrm, top in ((0, 0, 300), (3_000_000_000, 3_000_000_000, 2000), (40, 40, 60)):
        keys = np.column_stack(
            [rng.integers(0, top, 6000), rng.integers(-1, 40, 6000), rng.integers(-1, 40, 6000)]
        )
        if n_uv == 0:
            keys[:, 1:] = -1
        got, inv = _unique_corner_rows(keys, n_uv, n_nrm)
        want, want_inv = np.unique(keys, axis=0, return_inverse=True)
        np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(inv, want_inv.reshape(-1))


def test_assets_without_uvs_or_normals_are_the_unique_corners():
    """The no-vt/vn shortcut of _obj_assets gives what the unique-corner path gives: split vertices
    = the vertices in order (unused ones too), faces = the parts' triangles, colours per vertex."""
    text = (
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nv 5 5 5 1 1 1\nv 1 1 0 .5 .5 .5\n"
        "g a\nusemtl m1\nf 1 2 3\nf 2 5 3\ng b\nf 3 2 1\nusemtl m2\nf -5 -3 -4\n"
    )
    m = io._parse_obj(text, "t.obj")
    a = m.assets
    scan = io._scan_obj_bytes(text.encode())
    allc = np.concatenate([scan.corners[nm] for nm in scan.order])
    allc[:, 1:] = -1
    unused = np.setdiff1d(np.arange(len(scan.V)), allc[:, 0])
    extra = np.column_stack([unused, -np.ones_like(unused), -np.ones_like(unused)])
    keys, inv = io._unique_corner_rows(np.concatenate([allc, extra]), 0, 0)
    np.testing.assert_array_equal(a.vertex, keys[:, 0])
    off = 0
    for (_, tris), faces in zip(m.parts, a.faces, strict=True):
        np.testing.assert_array_equal(faces, inv[off : off + 3 * len(tris)].reshape(-1, 3))
        np.testing.assert_array_equal(a.vertex[faces], tris)
        assert not np.shares_memory(faces, tris)
        off += 3 * len(tris)
    assert a.uv0 is None and a.normals is None and a.colors.shape == (5, 4)
    assert [None if mat is None else mat.name for mat in a.materials] == ["m1", None, "m2"]
