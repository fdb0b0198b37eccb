"""The command line as a user meets it: real files in, real files out, one-line errors."""

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import corpus_file, require

from facebones.gltf_read import read_glb
from facebones.validate import validate_glb

CLI = [sys.executable, "-m", "facebones.cli"]


def run(*args, cwd=None):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def strict_json(text: str):
    """``json.loads`` refusing NaN / Infinity, as JavaScript's ``JSON.parse`` does."""

    def refuse(name):
        raise ValueError(f"the report holds {name}, which is not JSON")

    return json.loads(text, parse_constant=refuse)


@pytest.fixture(autouse=True)
def _every_json_written_is_strict(tmp_path):
    """After each test: every .json under its tmp_path (reports above all) parses strictly."""
    yield
    for p in tmp_path.rglob("*.json"):
        strict_json(p.read_text())


def one_error_line(res, *words):
    assert res.returncode == 2, (res.returncode, res.stderr)
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("facebones: error: ")
    assert "Traceback" not in res.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]


def test_rig_writes_valid_glb_and_report(tmp_path):
    src = corpus_file("suzanne/suzanneHi.obj")
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    out, rep = tmp_path / "s.glb", tmp_path / "s.json"
    res = run("rig", src, "-o", out, "--bones", "14", "--report", rep, "--quiet")
    assert res.returncode == 0, res.stderr
    assert hashlib.sha256(src.read_bytes()).hexdigest() == digest  # input untouched
    report = strict_json(rep.read_text())
    assert report["bones"]["facial"] == 14
    assert report["kmeans"]["squared_error"] == min(report["kmeans"]["run_squared_errors"])
    g = read_glb(out.read_bytes())
    from facebones.io import load_mesh

    V = load_mesh(src).V
    np.testing.assert_array_equal(g["V"], V.astype(np.float32))
    assert g["joint_names"][:2] == ["neck", "head"]
    v = validate_glb(out)
    assert v["issues"]["numErrors"] == 0, v["issues"]["messages"]
    assert os.stat(out).st_mode & 0o044  # readable by others like any normal output
    assert not list(tmp_path.glob(".*.tmp"))


def test_summary_and_progress_on_stderr(tmp_path):
    res = run("rig", corpus_file("suzanne/suzanne.obj"), "-o", tmp_path / "a.glb", "--density", "sparse")
    assert res.returncode == 0
    assert "squared error" in res.stderr and "bones:" in res.stderr and "weights" in res.stderr


def test_axis_overrides(tmp_path):
    rep = tmp_path / "r.json"
    res = run(
        "rig",
        corpus_file("suzanne/suzanne.obj"),
        "-o",
        tmp_path / "a.glb",
        "--up",
        "y",
        "--forward",
        "z",
        "--report",
        rep,
        "--quiet",
    )
    assert res.returncode == 0, res.stderr
    fr = strict_json(rep.read_text())["frame"]
    assert fr["y_up"] == [0, 1, 0] and fr["z_forward"] == [0, 0, 1]


def test_groups_command(tmp_path):
    png = tmp_path / "d.png"
    res = run("groups", corpus_file("suzanne/suzanneHi.obj"), "-k", "3", "--plot", png)
    assert res.returncode == 0, res.stderr
    assert "merge heights" in res.stdout and "3 groups" in res.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _bad(tmp_path: Path, name: str, content: bytes | str) -> Path:
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return p


@pytest.mark.parametrize(
    "name,content,words",
    [
        ("empty.obj", b"", ["empty"]),
        ("junk.obj", bytes(range(256)) * 8, ["binary"]),
        ("junk.ply", bytes(range(256)) * 8, ["could not be read"]),
        ("head.xyz", "1 2 3\n", ["unknown mesh format"]),
        ("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", ["NaN"]),
        ("inf.obj", "v 0 0 0\nv 1 0 0\nv inf 1 0\nf 1 2 3\n", ["infinite"]),
        ("nofaces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n", ["no faces"]),
        ("line.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nv 3 0 0\nf 1 2 3\nf 2 3 4\n", ["line"]),
        ("badidx.obj", "v 0 0 0\nv 1 0 0\nf 1 2 9\n", ["does not exist"]),
    ],
)
def test_bad_input_one_line_exit_2_no_output(tmp_path, name, content, words):
    src = _bad(tmp_path, name, content)
    out = tmp_path / "out.glb"
    res = run("rig", src, "-o", out, "--quiet")
    one_error_line(res, *words)
    assert not out.exists()
    assert not list(tmp_path.glob(".*.tmp"))


def test_missing_file(tmp_path):
    one_error_line(run("rig", tmp_path / "nope.obj", "-o", tmp_path / "o.glb"), "no such file")


def test_fewer_face_vertices_than_bones(tmp_path):
    out = tmp_path / "o.glb"
    res = run("rig", corpus_file("suzanne/suzanne.obj"), "-o", out, "--bones", "5000", "--quiet")
    one_error_line(res, "fewer", "bones")
    assert not out.exists()


def test_unwritable_output(tmp_path):
    res = run(
        "rig", corpus_file("suzanne/suzanne.obj"), "-o", tmp_path / "no" / "such" / "dir.glb", "--quiet"
    )
    one_error_line(res, "does not exist")
    # A "folder" that is a regular file: unwritable for everyone, root included.
    blocker = tmp_path / "file.txt"
    blocker.write_text("keep me\n")
    res = run("rig", corpus_file("suzanne/suzanne.obj"), "-o", blocker / "out.glb", "--quiet")
    one_error_line(res, str(blocker))
    assert blocker.read_text() == "keep me\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]  # nothing written, no temp file


def test_output_folder_not_writable(tmp_path, monkeypatch):
    """The "permission denied" branch, made to happen even as root (which ignores a folder's mode bits)."""
    import errno
    import tempfile

    from facebones.errors import FacebonesError
    from facebones.io import write_bytes

    ro = tmp_path / "ro"
    ro.mkdir()

    def refuse(*a, **kw):
        raise PermissionError(errno.EACCES, "Permission denied", str(ro))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(FacebonesError, match=r"x\.glb: cannot write \(Permission denied\): permission"):
        write_bytes(ro / "x.glb", b"data")
    assert list(ro.iterdir()) == []


def test_output_on_a_read_only_file_system(tmp_path):
    """A real read-only mount (root mounts a tmpfs ro): one line naming the path, exit 2, before rigging."""
    mnt = tmp_path / "ro"
    mnt.mkdir()
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(mnt)], capture_output=True)
    require(ok.returncode == 0, "mounting a tmpfs needs root (CI runs as root)")
    try:
        res = run("rig", corpus_file("ict-facekit/generic_neutral_mesh.obj"), "-o", mnt / "x.glb")
        one_error_line(res, str(mnt / "x.glb"), "read-only")
        assert "k-means" not in res.stderr  # refused before the work, no summary
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def test_output_must_be_glb(tmp_path):
    one_error_line(
        run("rig", corpus_file("suzanne/suzanne.obj"), "-o", tmp_path / "x.obj", "--quiet"), ".glb"
    )


def test_demo(tmp_path):
    res = run("demo", "-o", tmp_path / "demo", "--quiet")
    assert res.returncode == 0, res.stderr
    glb = tmp_path / "demo" / "demo_head.glb"
    rep = strict_json((tmp_path / "demo" / "demo_head.json").read_text())
    assert rep["vertices"] == 26719 and rep["kind"] == "head"
    assert {"neck", "head", "jaw", "eye_L", "eye_R"} <= set(rep["bones"]["names"])
    v = validate_glb(glb)
    assert v["issues"]["numErrors"] == 0 and v["issues"]["numWarnings"] == 0, v["issues"]["messages"]


def test_no_face_warns_and_writes_rig_without_expressions(tmp_path):
    import trimesh

    from facebones.gltf_read import read_glb

    ball = tmp_path / "ball.ply"
    trimesh.creation.icosphere(4, radius=10.0).export(ball)
    out = tmp_path / "ball.glb"
    res = run("rig", ball, "-o", out, "--bones", "8", "--quiet")
    assert res.returncode == 0, res.stderr
    assert "no face found" in res.stderr and "--landmarks" in res.stderr
    assert read_glb(out.read_bytes())["clips"] == {}


def test_landmarks_file_overrides_and_is_checked(tmp_path):
    src = corpus_file("suzanne/suzanne.obj")
    lm = tmp_path / "lm.json"
    lm.write_text(json.dumps({"nose_tip": [0.0, 0.2, 0.9], "mouth": 10}))
    rep = tmp_path / "r.json"
    res = run("rig", src, "-o", tmp_path / "a.glb", "--landmarks", lm, "--report", rep, "--quiet")
    assert res.returncode == 0, res.stderr
    report = strict_json(rep.read_text())
    assert report["landmarks"]["landmarks_given"] == ["mouth", "nose_tip"]
    np.testing.assert_allclose(report["landmarks"]["nose_tip"], [0.0, 0.2, 0.9], atol=1e-9)
    lm.write_text(json.dumps({"nose": 3}))
    one_error_line(
        run("rig", src, "-o", tmp_path / "b.glb", "--landmarks", lm, "--quiet"), "unknown landmark"
    )
    lm.write_text(json.dumps({"chin": 10**9}))
    one_error_line(run("rig", src, "-o", tmp_path / "b.glb", "--landmarks", lm, "--quiet"), "vertex")
    assert not (tmp_path / "b.glb").exists()


def test_render_command(tmp_path):
    from PIL import Image

    glb = tmp_path / "s.glb"
    assert run("rig", corpus_file("suzanne/suzanneHi.obj"), "-o", glb, "--quiet").returncode == 0
    sheet, gif, bones = tmp_path / "sheet.png", tmp_path / "a.gif", tmp_path / "bones.png"
    res = run(
        "render", glb, "--sheet", sheet, "--gif", gif, "--clip", "jaw_open", "--bones", bones, "--compare"
    )
    assert res.returncode == 0, res.stderr
    im = Image.open(sheet)
    assert im.size[0] > 4 * im.size[1] / 2  # 7 columns x 2 rows
    assert Image.open(gif).n_frames > 3
    b = np.asarray(Image.open(bones).convert("RGB"))
    assert b.shape[1] == 4 * b.shape[0]  # sparse and dense, front and side each
    assert (b < 250).any(axis=2).mean() > 0.1  # not blank
    one_error_line(run("render", glb, "--gif", tmp_path / "x.gif", "--clip", "nope"), "nope")


def test_fbx_output(tmp_path):
    from facebones.blender import blender_python
    from facebones.errors import FacebonesError

    out = tmp_path / "t.fbx"
    try:
        blender_python()
    except FacebonesError:
        one_error_line(run("rig", corpus_file("suzanne/suzanne.obj"), "-o", out, "--quiet"), "setup_blender")
        assert not out.exists()
        return
    res = run("rig", corpus_file("suzanne/suzanne.obj"), "-o", out, "--quiet")
    assert res.returncode == 0, res.stderr
    assert out.stat().st_size > 10_000 and out.read_bytes()[:18] == b"Kaydara FBX Binary"


# ----------------------------------------------------------------------------- papercuts (issue 10)


def _tetra(tmp_path: Path) -> Path:
    return _bad(tmp_path, "t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")


@pytest.mark.parametrize(
    "opts,option",
    [
        (["--bones", "0"], "--bones"),
        (["--bones", "abc"], "--bones"),
        (["--density", "x"], "--density"),
        (["--up", "w"], "--up"),
        (["--forward", "1,2"], "--forward"),
        (["--seed", "-1"], "--seed"),
        (["--seed", "x"], "--seed"),
        (["--runs", "0"], "--runs"),
        (["--bones", "4", "--density", "dense"], "--density"),
    ],
)
def test_bad_option_value_one_line_naming_the_option(tmp_path, opts, option):
    out = tmp_path / "o.glb"
    res = run("rig", _tetra(tmp_path), "-o", out, *opts)
    one_error_line(res, option)
    assert "internal error" not in res.stderr and "n_init" not in res.stderr and "usage:" not in res.stderr
    assert not out.exists()


def test_bad_demo_option_too(tmp_path):
    one_error_line(run("demo", "-o", tmp_path / "d", "--seed", "-1"), "--seed")


def test_report_is_strict_json_for_a_head_without_a_face(tmp_path):
    import trimesh

    ball = tmp_path / "ball.ply"
    trimesh.creation.icosphere(3, radius=10.0).export(ball)
    rep = tmp_path / "ball.json"
    res = run("rig", ball, "-o", tmp_path / "ball.glb", "--bones", "6", "--report", rep, "--quiet")
    assert res.returncode == 0, res.stderr
    report = strict_json(rep.read_text())
    assert report["landmarks"]["face_found"] is False and report["clips"] == []
    assert "Infinity" not in rep.read_text() and "NaN" not in rep.read_text()


def test_no_progress_bar_when_stderr_is_not_a_terminal(tmp_path):
    res = run("rig", corpus_file("suzanne/suzanne.obj"), "-o", tmp_path / "a.glb")  # stderr is a pipe
    assert res.returncode == 0, res.stderr
    assert "wrote" in res.stderr  # the summary still comes
    assert "\r" not in res.stderr
    assert not re.search(r"\d+/7|stage/s|s/stage|it/s|█", res.stderr), res.stderr


def test_progress_bar_on_a_terminal(tmp_path):
    """The same run with stderr on a pseudo-terminal shows tqdm's bar."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a fresh pty is 0 wide
    try:
        proc = subprocess.Popen(
            [*CLI, "rig", str(corpus_file("suzanne/suzanne.obj")), "-o", str(tmp_path / "a.glb")],
            stdout=subprocess.DEVNULL,
            stderr=slave,
        )
        os.close(slave)
        chunks = []
        while True:
            try:
                b = os.read(master, 4096)
            except OSError:  # EIO: the child closed the terminal
                break
            if not b:
                break
            chunks.append(b)
        assert proc.wait(timeout=300) == 0
    finally:
        os.close(master)
    text = b"".join(chunks).decode("utf-8", "replace")
    assert "\r" in text and "/7" in text, text


def _ict_landmarks(tmp_path, lm: dict):
    src = corpus_file("ict-facekit/generic_neutral_mesh.obj")
    f = tmp_path / "lm.json"
    f.write_text(json.dumps(lm))
    rep = tmp_path / "r.json"
    res = run("rig", src, "-o", tmp_path / "a.glb", "--landmarks", f, "--report", rep, "--quiet")
    assert res.returncode == 0, res.stderr
    return res, strict_json(rep.read_text())


def _landmark_warnings(stderr: str) -> list[str]:
    """The warning lines about landmarks (not ICT's missing material library, not the tracker's read)."""
    lines = stderr.splitlines()
    return [ln for ln in lines if ln.startswith("facebones: warning:") and "landmark" in ln]


def test_far_landmark_warns_once(tmp_path):
    from facebones.api import LANDMARK_FAR_SHARE
    from facebones.io import load_mesh

    V = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj")).V
    side = int(np.argmax(V[:, 0]))  # a vertex on the side of the head, not the nose tip
    res, report = _ict_landmarks(tmp_path, {"nose_tip": side})
    warnings = _landmark_warnings(res.stderr)
    assert len(warnings) == 1, res.stderr
    assert "nose_tip" in warnings[0] and "LANDMARK_FAR_SHARE" in warnings[0], warnings[0]
    assert LANDMARK_FAR_SHARE == 0.15
    assert report["landmarks"]["sources"]["nose_tip"] == "given"  # the user's point is still used


def test_correct_landmarks_give_no_warning(tmp_path):
    res, report = _ict_landmarks(tmp_path, {"nose_tip": 4857, "chin": [0.0, -7.98, 9.57]})  # README example
    assert not _landmark_warnings(res.stderr), res.stderr
    assert report["landmarks"]["landmarks_given"] == ["chin", "nose_tip"]
