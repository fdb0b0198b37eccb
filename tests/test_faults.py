"""The user's input survives every command; a fault is the user's, in one line; nothing partial.

Each test here failed on the code before it: ``rig head.glb -o head.glb`` destroyed the input, a full
disk was an "internal error", numpy warnings reached the terminal, a broken file got ``--bones`` advice.
"""

import errno
import hashlib
import json
import os
import resource
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import corpus_file
from fuzzing import run_forked

from facebones.errors import FacebonesError
from facebones.io import atomic_path, check_writable, os_fault, refuse_overwrite, same_file

CLI = [sys.executable, "-m", "facebones.cli"]


def run(*args, cwd=None, **kw):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300, **kw)


def sha(p: Path) -> str:
    return hashlib.sha256(Path(p).read_bytes()).hexdigest()


def obj_text(V, F) -> str:
    """An OBJ's text: positions at full precision, 1-based triangles."""
    return "".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in V) + "".join(
        f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F
    )


def one_line(rc: int, text: str, *words) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    assert rc == 2, (rc, text)
    assert len(lines) == 1, text
    assert lines[0].startswith("facebones: error: "), text
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def small_glb(tmp_path_factory) -> Path:
    """Suzanne rigged: a skinned GLB with clips, the input of the output = input tests."""
    d = tmp_path_factory.mktemp("rigged")
    out = d / "s.glb"
    rc, text = run_forked(["rig", str(corpus_file("suzanne/suzanne.obj")), "-o", str(out), "--quiet"])
    assert rc == 0, text
    return out


# ------------------------------------------------------------------ the input is sacred


@pytest.mark.parametrize("spelling", ["same", "dotdot", "symlink", "hardlink"])
def test_rig_onto_its_input_is_refused_and_the_input_keeps_its_bytes(tmp_path, small_glb, spelling):
    (tmp_path / "out").mkdir()
    head = tmp_path / "head.glb"
    shutil.copy(small_glb, head)
    before = sha(head)
    src, out = head, head
    if spelling == "dotdot":
        out = Path("out/../head.glb")
    elif spelling == "symlink":  # the input is a link to the -o path
        src = tmp_path / "link.glb"
        src.symlink_to(head)
    elif spelling == "hardlink":
        src = tmp_path / "hard.glb"
        os.link(head, src)
    rc, text = run_forked(["rig", str(src), "-o", str(out) if out.is_absolute() else str(tmp_path / out)])
    one_line(rc, text, "-o", "same file as input", "never overwritten")
    assert sha(head) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"out", "head.glb", src.name}), (
        "no temporary file left"
    )


def test_relative_spelling_through_the_real_command(tmp_path, small_glb):
    """As a user types it: ``cd dir && facebones rig head.glb -o ./../dir/head.glb``."""
    d = tmp_path / "dir"
    d.mkdir()
    shutil.copy(small_glb, d / "head.glb")
    before = sha(d / "head.glb")
    res = run("rig", "head.glb", "-o", "./../dir/head.glb", cwd=d)
    one_line(res.returncode, res.stderr, "same file as input")
    assert "Traceback" not in res.stderr and sha(d / "head.glb") == before


def test_report_onto_an_option_file_is_refused(tmp_path):
    src = corpus_file("suzanne/suzanne.obj")
    lm = tmp_path / "lm.json"
    lm.write_text(json.dumps({"nose_tip": 5}))
    before = sha(lm)
    rc, text = run_forked(
        ["rig", str(src), "-o", str(tmp_path / "a.glb"), "--landmarks", str(lm), "--report", str(lm)]
    )
    one_line(rc, text, "--report", "--landmarks")
    assert sha(lm) == before and not (tmp_path / "a.glb").exists()
    rc, text = run_forked(
        ["rig", str(src), "-o", str(tmp_path / "a.glb"), "--report", str(tmp_path / "a.glb")]
    )
    one_line(rc, text, "-o and --report are one file")


def test_api_save_onto_the_input_is_refused(tmp_path, small_glb):
    import facebones

    head = tmp_path / "head.glb"
    shutil.copy(small_glb, head)
    before = sha(head)
    r = facebones.rig(head, bones=6, runs=1, clips=False)
    with pytest.raises(FacebonesError, match="same file as input"):
        r.save(tmp_path / "." / "head.glb")
    assert sha(head) == before


def test_render_and_groups_outputs_onto_their_input_are_refused(tmp_path, small_glb):
    rigf = tmp_path / "r.glb"
    shutil.copy(small_glb, rigf)
    before = sha(rigf)
    rc, text = run_forked(["render", str(rigf), "--sheet", str(rigf)])
    one_line(rc, text, "--sheet", "RIG")
    rc, text = run_forked(
        ["render", str(rigf), "--sheet", str(tmp_path / "a.png"), "--aus", str(tmp_path / "a.png")]
    )
    one_line(rc, text, "--sheet and --aus are one file")
    obj = tmp_path / "s.obj"
    shutil.copy(corpus_file("suzanne/suzanne.obj"), obj)
    obj_before = sha(obj)
    rc, text = run_forked(["groups", str(obj), "--plot", str(obj)])
    one_line(rc, text, "--plot", "same file as input")
    assert sha(rigf) == before and sha(obj) == obj_before


@pytest.fixture(scope="module")
def arkit_glb(tmp_path_factory) -> Path:
    """Suzanne rigged with --arkit (what retarget replays a capture on)."""
    rig = tmp_path_factory.mktemp("arkit") / "rig.glb"
    rc, text = run_forked(
        ["rig", str(corpus_file("suzanne/suzanne.obj")), "-o", str(rig), "--arkit", "--quiet", "--bones", "8"]
    )
    assert rc == 0, text
    return rig


def _take(folder: Path, shape: str) -> Path:
    cap = folder / "take.json"
    cap.write_text(json.dumps([{"time": t, "weights": {shape: t}} for t in (0.0, 0.5, 1.0)]))
    return cap


def test_retarget_may_edit_the_rig_in_place_never_the_capture(tmp_path, arkit_glb):
    rig = tmp_path / "rig.glb"
    shutil.copy(arkit_glb, rig)
    cap = _take(tmp_path, "jawOpen")
    before = sha(cap)
    rc, text = run_forked(["retarget", str(rig), str(cap), "-o", str(cap)])
    one_line(rc, text, "-o", "CAPTURE")
    rc, text = run_forked(
        ["retarget", str(rig), str(cap), "-o", str(tmp_path / "x.glb"), "--report", str(rig)]
    )
    one_line(rc, text, "--report", "RIG")
    assert sha(cap) == before
    rig_before = sha(rig)
    rc, text = run_forked(["retarget", str(rig), str(cap), "-o", str(rig), "--quiet"])  # in place: allowed
    assert rc == 0, text
    assert sha(rig) != rig_before
    from facebones.gltf_read import read_glb

    assert "take" in read_glb(rig.read_bytes())["clips"]


def test_retarget_never_replaces_a_clip_silently(tmp_path, arkit_glb):
    rig = arkit_glb
    cap = _take(tmp_path, "mouthSmile_L")
    out = tmp_path / "o.glb"
    rc, text = run_forked(["retarget", str(rig), str(cap), "-o", str(out), "--clip", "happiness"])
    one_line(rc, text, "--clip happiness", "already has", "--force")
    assert not out.exists()
    rc, text = run_forked(
        ["retarget", str(rig), str(cap), "-o", str(out), "--clip", "happiness", "--force", "--quiet"]
    )
    assert rc == 0, text
    from facebones.gltf_read import read_glb

    clips = read_glb(out.read_bytes())["clips"]
    assert list(clips).count("happiness") == 1


def test_refuse_overwrite_unit():
    refuse_overwrite({"-o": "a.glb", "--report": None}, {"input": "b.obj", "--landmarks": None})
    with pytest.raises(FacebonesError, match="same file as input"):
        refuse_overwrite({"-o": "x/../b.obj"}, {"input": "b.obj"})
    refuse_overwrite({"-o": "r.glb"}, {"RIG": "./r.glb"}, allow=(("-o", "RIG"),))
    assert same_file("a", "./a") and not same_file("a", "b")


# ------------------------------------------------------------------ the user's system, in words


def _limit_file_size(nbytes: int):
    def apply():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))

    return apply


def test_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    """RLIMIT_FSIZE in the child: its writes past 20 kB fail with EFBIG, as a full disk fails with ENOSPC."""
    out = tmp_path / "out"
    out.mkdir()
    res = run(
        "rig",
        corpus_file("suzanne/suzanne.obj"),
        "-o",
        out / "s.glb",
        "--quiet",
        preexec_fn=_limit_file_size(20_000),
    )
    line = one_line(res.returncode, res.stderr, str(out / "s.glb"), "cannot write")
    assert "internal error" not in line and "Traceback" not in res.stderr
    assert list(out.iterdir()) == []  # no partial output, no temporary file


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EFBIG])
def test_atomic_writer_turns_system_faults_into_one_line(tmp_path, code):
    target = tmp_path / "x.glb"
    with pytest.raises(FacebonesError) as ei:
        with atomic_path(target) as tmp:
            Path(tmp).write_bytes(b"partial")
            raise OSError(code, os.strerror(code))
    assert str(target) in str(ei.value) and os.strerror(code) in str(ei.value)
    assert "\n" not in str(ei.value)
    assert list(tmp_path.iterdir()) == []


def test_vanished_output_folder_is_one_line(tmp_path):
    folder = tmp_path / "gone"
    folder.mkdir()
    with pytest.raises(FacebonesError, match="gone"):
        with atomic_path(folder / "x.glb") as tmp:
            Path(tmp).write_bytes(b"data")
            shutil.rmtree(folder)
    assert not folder.exists()


def test_unwritable_output_fails_before_the_work(tmp_path):
    """``-o /proc/x.glb`` and a device as output: refused at once, before rigging."""
    rc, text = run_forked(
        ["rig", str(corpus_file("ict-facekit/generic_neutral_mesh.obj")), "-o", "/proc/x.glb"]
    )
    one_line(rc, text, "/proc/x.glb", "cannot create a file")
    with pytest.raises(FacebonesError, match="not a regular file"):
        check_writable("/dev/null")
    assert os_fault(OSError(errno.EINVAL, "bad")) is None  # not the user's: stays an internal error


# ------------------------------------------------------------------ broken files: advice that fits


def test_a_vertex_at_3e38_is_named_as_broken(tmp_path, suzanne):
    V = suzanne.V.copy()
    V[17] = [3e38, 0.1, 0.2]
    p = tmp_path / "far.obj"
    p.write_text(obj_text(V, suzanne.F))
    rc, text = run_forked(["rig", str(p), "-o", str(tmp_path / "o.glb")])
    line = one_line(rc, text, str(p), "vertex 17", "broken")
    assert "line or a point" not in line and "--bones" not in line


def test_a_degenerate_face_mask_gets_no_bones_advice(tmp_path):
    """A head squashed to a handful of distinct points: the mesh is at fault, not --bones."""
    rng = np.random.default_rng(3)
    V = np.repeat(rng.normal(size=(5, 3)), 40, axis=0) + 1e-12 * rng.normal(size=(200, 3))
    F = rng.integers(0, 200, (300, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    p = tmp_path / "squashed.obj"
    p.write_text(obj_text(V, F))
    rc, text = run_forked(["rig", str(p), "-o", str(tmp_path / "o.glb")])
    line = one_line(rc, text, str(p))
    assert "--bones" not in line, line


def test_numpy_warnings_never_reach_the_terminal(tmp_path, suzanne):
    """Coordinates that overflow float32 (a GLB's positions are float32) warn inside numpy: not on stderr."""
    import trimesh

    V = suzanne.V.copy()
    V[3] = [1e39, 0, 0]
    p = tmp_path / "over.ply"
    with warnings.catch_warnings():  # the overflow warns here too, in the test's own export
        warnings.simplefilter("ignore", RuntimeWarning)
        trimesh.Trimesh(V, suzanne.F, process=False).export(p)
    res = run("rig", p, "-o", tmp_path / "o.glb")
    one_line(res.returncode, res.stderr, str(p))
    assert "Warning" not in res.stderr


def test_missing_mtl_is_a_warning(tmp_path):
    src = corpus_file("suzanne/suzanne.obj")
    p = tmp_path / "m.obj"
    p.write_bytes(b"mtllib nowhere.mtl\nusemtl skin\n" + src.read_bytes())
    rc, text = run_forked(["rig", str(p), "-o", str(tmp_path / "o.glb"), "--quiet"])
    assert rc == 0, text
    assert any("nowhere.mtl" in ln and ln.startswith("facebones: warning:") for ln in text.splitlines()), text


# ------------------------------------------------------------------ the newcomer's list


def test_render_errors_name_the_file_and_the_option_before_work(tmp_path, small_glb):
    bad = tmp_path / "notes.glb"
    bad.write_text("hello")
    rc, text = run_forked(["render", str(bad), "--sheet", str(tmp_path / "s.png")])
    one_line(rc, text, str(bad))
    rc, text = run_forked(["render", str(small_glb), "--sheet", str(tmp_path / "s.png"), "--size", "0"])
    one_line(rc, text, "--size", "got 0")
    assert not (tmp_path / "s.png").exists()


def test_groups_and_rig_report_the_same_sizes(tmp_path):
    src = corpus_file("suzanne/suzanneHi.obj")
    rep = tmp_path / "r.json"
    rc, text = run_forked(
        ["rig", str(src), "-o", str(tmp_path / "o.glb"), "--report", str(rep), "--quiet", "--no-clips"]
    )
    assert rc == 0, text
    depth = json.loads(rep.read_text())["groups"]["depth_sizes"]
    rc, text = run_forked(["groups", str(src)])
    assert rc == 0, text
    line = next(ln for ln in text.splitlines() if ln.startswith("3 groups"))
    assert f"sizes {[depth['back'], depth['middle'], depth['face']]}" in line, (line, depth)


def test_summary_counts_in_words(tmp_path):
    """A one-part head is "1 part", not "1 parts"."""
    rc, text = run_forked(["rig", str(corpus_file("suzanne/suzanne.obj")), "-o", str(tmp_path / "o.glb")])
    assert rc == 0, text
    assert " 1 part (" in text and "1 parts" not in text, text


@pytest.mark.parametrize("kind", ["fin", "sliver"])
def test_non_manifold_fins_do_not_stop_a_head(tmp_path, kind):
    """1 % extra triangles on existing edges (non-manifold fins standing off the skin, or slivers to a
    far vertex): a real scan still rigs, the fins are no reason to refuse it."""
    import trimesh

    from facebones.io import load_mesh

    m = load_mesh(corpus_file("lee-perry-smith/LeePerrySmith.obj"))
    V, F = m.V, m.F
    rng = np.random.default_rng(7)
    pick = rng.choice(len(F), len(F) // 100, replace=False)
    a, b = F[pick, 0], F[pick, 1]
    if kind == "fin":
        normals = trimesh.Trimesh(V, F, process=False).face_normals[pick]
        tip = 0.5 * (V[a] + V[b]) + normals * np.linalg.norm(V[a] - V[b], axis=1)[:, None]
        c = len(V) + np.arange(len(pick))
        V = np.vstack([V, tip])
    else:
        c = rng.integers(0, len(V), len(pick))
    p = tmp_path / f"{kind}.obj"
    p.write_text(obj_text(V, np.vstack([F, np.column_stack([a, b, c])])))
    out = tmp_path / "o.glb"
    rc, text = run_forked(["rig", str(p), "-o", str(out), "--quiet", "--no-clips"])
    assert rc == 0, text
    assert out.is_file()


def test_the_material_file_of_an_obj_is_an_input_too(tmp_path):
    """``--report head.mtl``: the OBJ's material library is read, so it is never written."""
    obj = tmp_path / "s.obj"
    (tmp_path / "s.mtl").write_text("newmtl skin\nKd 0.8 0.6 0.5\n")
    obj.write_bytes(b"mtllib s.mtl\nusemtl skin\n" + corpus_file("suzanne/suzanne.obj").read_bytes())
    before = sha(tmp_path / "s.mtl")
    rc, text = run_forked(
        ["rig", str(obj), "-o", str(tmp_path / "o.glb"), "--report", str(tmp_path / "s.mtl")]
    )
    one_line(rc, text, "--report", "material file")
    assert sha(tmp_path / "s.mtl") == before and not (tmp_path / "o.glb").exists()
