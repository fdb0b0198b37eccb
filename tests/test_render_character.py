"""Rendering whole rigged characters (``facebones rig CHARACTER.glb``): sheets framed on the face, the
AU sheet, a body clip's animation, the turntable; head rigs still read as before."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import corpus_file
from PIL import Image, ImageSequence

import facebones
from facebones import render as rd
from facebones.errors import FacebonesError
from facebones.export import Clip, build_glb
from facebones.gltf_read import read_for_render, read_glb

#: The characters rigged once for the module: corpus path of the input.
CHARACTERS = {
    "robot": "robot-expressive/RobotExpressive.glb",
    "rpm": "rpm-template-xr/rpm_core_Template_Mesh_XR.glb",
}
CELL = 128  # sheet cell size in pixels (small: the tests look at differences, not detail)
DIFF_LEVEL = 24  # a pixel counts as changed when a channel differs by more than this (of 255)
MIN_CHANGED = 0.005  # an emotion's cell differs from neutral's in at least this share of its render
BODY_STILL = 1e-4  # a face clip moves no vertex outside the head region by more than this (share of height)


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    """``{name: path}`` of the characters rigged with the defaults."""
    out = tmp_path_factory.mktemp("characters")
    paths = {}
    for name, rel in CHARACTERS.items():
        paths[name] = facebones.rig(corpus_file(rel)).save(out / f"{name}.glb")
    return paths


@pytest.fixture(scope="module")
def read(rigged):
    return {name: read_for_render(p) for name, p in rigged.items()}


def _band(cell: int) -> int:
    """Height of a labelled cell's title band (as :func:`facebones.render.contact_sheet` draws it)."""
    return max(10, cell // 16) + max(9, cell // 22) + 10


def _changed(a: np.ndarray, b: np.ndarray) -> float:
    """Share of pixels where two images differ by more than DIFF_LEVEL in some channel."""
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > DIFF_LEVEL).mean())


@pytest.mark.parametrize("name", list(CHARACTERS))
def test_character_reads_with_its_head_and_face_clips(read, name):
    g = read[name]
    assert g["kind"] == "character"
    assert len(g["head_vertices"]) > 100 and len(g["head_vertices"]) < len(g["V"])
    for c in rd.EMOTIONS[1:]:
        assert g["clips"][c]["face"], c  # facebones' face clips animate face bones only
    fr = g["extras"]["facebones"]["frame"]
    R = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]])
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9)
    assert R[2] @ [0.0, 0.0, 1.0] > 0.9  # both face glTF's +Z, give or take a turned head
    assert np.allclose(rd.pose_at(g, None, 0.0), g["V"])


@pytest.mark.parametrize("name", list(CHARACTERS))
def test_face_clip_moves_the_face_and_not_the_body(read, name):
    g = read[name]
    rest = g["V"]
    height = float(np.ptp(rest[:, 1]))
    body = np.setdiff1d(np.arange(len(rest)), g["head_vertices"])
    t = rd.clip_apex(g, "surprise")
    times = g["clips"]["surprise"]["times"]
    assert times[0] < t < times[-1]
    d = np.linalg.norm(rd.pose_at(g, "surprise", t) - rest, axis=1) / height
    assert d[g["head_vertices"]].max() > 0.005
    assert d[body].max() < BODY_STILL


@pytest.mark.parametrize("name", list(CHARACTERS))
def test_expression_sheet_of_a_character(read, tmp_path, name):
    g = read[name]
    sheet, missing = rd.expression_sheet(g, cell=(CELL, CELL))
    assert missing == []
    out = tmp_path / "sheet.png"
    rd.save_png(sheet, out)
    with Image.open(out) as im:
        assert im.size == (len(rd.EMOTIONS) * CELL, 2 * CELL)
        a = np.asarray(im.convert("RGB"))
    band = _band(CELL)
    for row in range(2):  # front, three-quarter
        cells = [a[row * CELL + band : (row + 1) * CELL, i * CELL : (i + 1) * CELL] for i in range(7)]
        # the cell is framed on the face: it is mostly drawn, not background
        assert (cells[0] != 255).any(axis=-1).mean() > 0.5
        for c, cell in zip(rd.EMOTIONS[1:], cells[1:], strict=True):
            assert _changed(cell, cells[0]) > MIN_CHANGED, (name, row, c)


def test_au_sheet_of_a_character(read):
    sheet, missing = rd.au_sheet(read["robot"], cell=(96, 96))
    assert missing == []
    cells, ncol, _, _ = rd.au_layout(read["robot"])
    assert sheet.size == (ncol * 96, -(-len(cells) // ncol) * 96)


def test_body_clip_gif_frames_the_figure_and_moves(read, tmp_path):
    g = read["robot"]
    frames = rd.animation_frames(g, "Dance", fps=4, size=(120, 120))
    out = tmp_path / "dance.gif"
    stored = rd.save_animation(frames, out, fps=4)
    with Image.open(out) as im:
        assert im.size == (120, 120)
        back = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
    assert stored == len(back) > 3
    for a, b in zip(back, back[1:], strict=False):
        assert _changed(a, b) > 0.002  # a dance: every frame differs from the next
    # the whole figure, every frame in the picture: no drawn pixel on the border
    for f in frames:
        edge = np.concatenate([f[0], f[-1], f[:, 0], f[:, -1]])
        assert (edge == 255).all()


def test_face_clip_gif_frames_the_head(read):
    g = read["rpm"]
    frames = rd.animation_frames(g, "surprise", fps=5, size=(96, 96))
    drawn = (frames[0] != 255).any(axis=-1).mean()
    assert drawn > 0.3  # the head fills the frame (the whole RPM figure would be a thin sliver)
    assert max(_changed(f, frames[0]) for f in frames) > MIN_CHANGED


def test_turntable_of_a_character(read):
    frames = rd.turntable_frames(read["robot"], fps=2, size=(80, 80), duration=2.0)
    assert len(frames) == 5 and frames[0].shape == (80, 80, 3)
    assert _changed(frames[0], frames[2]) > 0.02  # front and side differ
    assert _changed(frames[0], frames[-1]) == 0.0  # back to the front


def test_a_head_rig_still_reads_as_read_glb_gives_it(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    J = np.zeros((4, 1), np.int64)
    clips = [
        Clip("happiness", np.array([0.0, 1.0]), np.array([0]), rotations=np.tile([0, 0, 0, 1.0], (2, 1, 1)))
    ]
    data = build_glb(V, [("skin", F)], ["root"], [-1], np.zeros((1, 3)), J, np.ones((4, 1)), clips)
    p = tmp_path / "head.glb"
    p.write_bytes(data)
    g, ref = read_for_render(p), read_glb(data)
    assert "kind" not in g and g.keys() == ref.keys()
    assert np.array_equal(g["V"], ref["V"]) and list(g["clips"]) == ["happiness"]


def test_a_file_without_a_skin_is_no_rig():
    p = corpus_file("lee-perry-smith/LeePerrySmith.glb")
    with pytest.raises(FacebonesError, match="no skin"):
        read_for_render(p)
