"""The library API: ``facebones.rig`` / ``Rig.save`` / ``facebones.read_rig``, as a script uses them."""

import dataclasses
import doctest
import json
import logging
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import REPO, corpus_file, require

import facebones
from facebones import api
from facebones.errors import FacebonesError
from facebones.export import Clip

HEAVY = ("sklearn", "scipy.stats", "pygltflib", "trimesh", "tqdm", "facebones.face.detect", "ai_edge_litert")


def strict_json(text: str):
    """``json.loads`` that refuses NaN / Infinity (as JavaScript's ``JSON.parse`` does)."""

    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "facebones.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


# ----------------------------------------------------------------------------- public surface


def test_all_names_resolve_and_are_typed():
    assert sorted(facebones.__all__) == sorted(
        ["rig", "batch", "load_mesh", "read_rig", "retarget", "speak", "Rig", "Mesh", "RigFile",
         "FacebonesError", "__version__"]
    )  # fmt: skip
    for name in facebones.__all__:
        assert getattr(facebones, name) is not None
    assert facebones.Rig is api.Rig and facebones.RigFile is api.RigFile
    assert facebones.load_mesh is facebones.io.load_mesh and facebones.Mesh is facebones.io.Mesh
    assert issubclass(api.ParameterError, facebones.FacebonesError)
    ns: dict = {}
    exec("from facebones import *", ns)
    assert set(facebones.__all__) <= set(ns)
    fns = (facebones.rig, facebones.read_rig, facebones.load_mesh, facebones.retarget, facebones.speak)
    fns += (facebones.batch,)
    for fn in (*fns, api.Rig.save, api.Rig.report, api.Rig.pose):
        hints = fn.__annotations__
        assert "return" in hints, fn
    assert (REPO / "facebones" / "py.typed").exists()


def test_docstring_examples_run():
    res = doctest.testmod(api, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted >= 20 and res.failed == 0, res


def _readme_python_api() -> str:
    text = (REPO / "README.md").read_text()
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_readme_python_api_snippet_runs(tmp_path):
    code = _readme_python_api()
    assert 8 <= len(code.strip().splitlines()) <= 14
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    back = facebones.read_rig(tmp_path / "head.glb")
    assert "happiness" in back.clips and back.frame is not None
    assert "nose_tip" in back.landmarks


def test_import_is_light():
    code = (
        "import sys, facebones, facebones.cli; facebones.cli.build_parser(); "
        "print(' '.join(sorted(sys.modules)))"
    )
    mods = set(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.split())
    assert "facebones" in mods
    loaded = sorted(m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY))
    assert not loaded, loaded
    assert "numpy" not in mods  # facebones alone imports nothing but its error type


def test_help_is_fast_and_imports_nothing_heavy():
    res = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "facebones.cli", "--help"], capture_output=True, text=True
    )
    assert res.returncode == 0 and "rig" in res.stdout
    mods = {ln.split("|")[-1].strip() for ln in res.stderr.splitlines() if ln.startswith("import time:")}
    loaded = sorted(m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY))
    assert not loaded, loaded
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "facebones.cli", "--help"], capture_output=True, check=True)
        best = min(best, time.perf_counter() - t)
    assert best < 0.5, best  # ~0.1 s measured; generous for loaded CI machines


# ----------------------------------------------------------------------------- rig()


@pytest.fixture(scope="module")
def suz_path():
    return corpus_file("suzanne/suzanne.obj")


@pytest.fixture(scope="module")
def suz_rig(suz_path):
    return facebones.rig(suz_path, bones=9, seed=4, up="y", runs=3)


def test_rig_has_the_documented_fields(suz_rig):
    r = suz_rig
    assert isinstance(r, facebones.Rig)
    n = len(r.V)
    assert r.joints.shape == (n, 4) and r.weights.shape == (n, 4)
    np.testing.assert_allclose(r.weights.sum(1), 1.0, atol=1e-6)
    assert r.skeleton.names[:2] == ["neck", "head"] and int(r.skeleton.facial.sum()) == 9
    assert r.clips and all(isinstance(c, Clip) for c in r.clips)
    assert {"happiness", "blink", "jaw_open", "showcase", "AU12"} <= {c.name for c in r.clips}
    assert r.face.frame is r.frame and set(r.face.points) >= {"nose_tip", "chin"}
    assert r.settings == {"facial_bones": 9, "seed": 4, "runs": 3, "up": "y", "forward": None}
    assert r.source == str(r.source) and r.source.endswith("suzanne.obj")
    rep = r.report()
    strict_json(json.dumps(rep, allow_nan=False))
    assert rep["clips"] == [c.name for c in r.clips] and rep["settings"] == r.settings
    assert "load" in rep["timings_s"] and "clips" in rep["timings_s"]


def test_save_is_byte_for_byte_the_cli(suz_rig, suz_path, tmp_path):
    for ext in (".glb", ".usda"):
        a, b = tmp_path / f"api{ext}", tmp_path / f"cli{ext}"
        assert suz_rig.save(a) == a
        res = _cli("rig", suz_path, "-o", b, "--bones", 9, "--seed", 4, "--up", "y", "--runs", 3, "--quiet")
        assert res.returncode == 0, res.stderr
        assert a.read_bytes() == b.read_bytes(), ext
    assert not list(tmp_path.glob(".*.tmp"))
    with pytest.raises(FacebonesError, match="must end in .glb"):
        suz_rig.save(tmp_path / "x.obj")
    with pytest.raises(FacebonesError, match="does not exist"):
        suz_rig.save(tmp_path / "no" / "x.glb")


def test_every_kind_of_mesh_input_gives_the_same_rig(suz_rig, suz_path):
    m = facebones.load_mesh(suz_path)
    kw = dict(bones=9, seed=4, up="y", runs=3, clips=False)
    for src in (m, (m.V, m.parts), (m.V, m.F), os.fspath(suz_path)):
        r = facebones.rig(src, **kw)
        np.testing.assert_array_equal(r.joints, suz_rig.joints)
        np.testing.assert_array_equal(r.weights, suz_rig.weights)
        np.testing.assert_array_equal(r.joint_positions, suz_rig.joint_positions)
        assert r.clips == ()
    with pytest.raises(api.ParameterError, match="mesh_or_path"):
        facebones.rig(42)
    with pytest.raises(api.ParameterError, match=r"\(V, F\)"):
        facebones.rig((m.V, np.zeros((3, 2), int)))


@pytest.mark.parametrize(
    "kw,param",
    [
        ({"bones": 0}, "bones"),
        ({"bones": 2.5}, "bones"),
        ({"bones": True}, "bones"),
        ({"density": "x"}, "density"),
        ({"seed": -1}, "seed"),
        ({"seed": 2**32}, "seed"),
        ({"seed": "1"}, "seed"),
        ({"runs": 0}, "runs"),
        ({"up": "w"}, "up"),
        ({"forward": [1, 2]}, "forward"),
        ({"up": [0, 0, 0]}, "up"),
        ({"progress": 3}, "progress"),
        ({"clips": "yes"}, "clips"),
    ],
)
def test_bad_arguments_name_the_parameter(kw, param, tmp_path):
    with pytest.raises(api.ParameterError) as ei:
        facebones.rig(tmp_path / "never_read.obj", **kw)  # checked before anything is read
    assert ei.value.param == param
    assert str(ei.value).startswith(f"{param} ") and "n_init" not in str(ei.value)
    assert len(str(ei.value).splitlines()) == 1


def test_landmark_and_expression_files_or_dicts(suz_path, tmp_path):
    lm = {"nose_tip": [0.0, 0.2, 0.9], "mouth": 10}
    ex = {"clips": {"smirk": {"aus": {"12": 0.8}}}}
    (tmp_path / "lm.json").write_text(json.dumps(lm))
    (tmp_path / "ex.json").write_text(json.dumps(ex))
    kw = dict(bones=6, runs=1)
    a = facebones.rig(suz_path, landmarks=lm, expressions=ex, **kw)
    b = facebones.rig(suz_path, landmarks=tmp_path / "lm.json", expressions=str(tmp_path / "ex.json"), **kw)
    assert a.landmarks["landmarks_given"] == ["mouth", "nose_tip"] == b.landmarks["landmarks_given"]
    assert a.clips[-1].name == "smirk" == b.clips[-1].name
    np.testing.assert_array_equal(a.weights, b.weights)
    with pytest.raises(FacebonesError, match="no such landmarks file"):
        facebones.rig(suz_path, landmarks=tmp_path / "nope.json")
    (tmp_path / "bad.json").write_text("{nope")
    with pytest.raises(FacebonesError, match="not valid JSON"):
        facebones.rig(suz_path, expressions=tmp_path / "bad.json")
    with pytest.raises(FacebonesError, match="unknown landmark 'nose'"):
        facebones.rig(suz_path, landmarks={"nose": 3})
    with pytest.raises(FacebonesError, match="unknown action unit"):
        facebones.rig(suz_path, expressions={"clips": {"x": {"aus": {"99": 1}}}})


def test_progress_callable_sees_every_stage(suz_path):
    from facebones.pipeline import STAGES

    seen = []
    facebones.rig(suz_path, bones=6, runs=1, clips=False, progress=seen.append)
    assert tuple(seen) == STAGES


def test_no_face_warns_through_logging_and_has_no_clips(tmp_path, caplog):
    import trimesh

    ball = trimesh.creation.icosphere(4, radius=10.0)
    with caplog.at_level(logging.WARNING, logger="facebones"):
        r = facebones.rig((np.asarray(ball.vertices), np.asarray(ball.faces)), bones=8)
    warnings = [rec.getMessage() for rec in caplog.records if "no face found" in rec.getMessage()]
    assert len(warnings) == 1 and warnings[0].startswith("warning: mesh: ") and "landmarks" in warnings[0]
    assert r.clips == () and r.landmarks["face_found"] is False
    rep = r.report()
    strict_json(json.dumps(rep, allow_nan=False))
    assert rep["clips"] == []
    back = facebones.read_rig(r.save(tmp_path / "ball.glb"))
    assert back.clips == {}


def test_report_has_no_nan_or_infinity_anywhere(suz_rig):
    r = dataclasses.replace(suz_rig)
    r.frame.info["debug_inf"] = float("inf")  # what a stage might put there
    try:
        rep = r.report()
        assert rep["frame"]["debug_inf"] is None
        strict_json(json.dumps(rep, allow_nan=False))
    finally:
        del r.frame.info["debug_inf"]


# ----------------------------------------------------------------------------- read_rig()


def test_read_rig_is_typed_and_frozen(suz_rig, tmp_path):
    path = suz_rig.save(tmp_path / "s.glb")
    rf = facebones.read_rig(path)
    assert isinstance(rf, facebones.RigFile)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rf.joints = None
    assert rf.joint_names == tuple(suz_rig.joint_names)
    np.testing.assert_array_equal(rf.joint_parents, suz_rig.joint_parents)
    np.testing.assert_allclose(rf.joint_positions, suz_rig.joint_positions, atol=1e-5)
    np.testing.assert_array_equal(rf.V, suz_rig.V.astype(np.float32))
    assert [n for n, _ in rf.parts] == [n for n, _ in suz_rig.parts]
    assert list(rf.clips) == [c.name for c in suz_rig.clips]
    assert all(isinstance(c, Clip) for c in rf.clips.values())
    np.testing.assert_allclose(rf.frame, suz_rig.frame.R, atol=1e-5)
    assert rf.settings == suz_rig.settings
    assert rf.source == str(path) and rf.extras["facebones"]["version"] == facebones.__version__
    pts = suz_rig.report()["landmarks"]["points"]
    for k, p in rf.landmarks.items():
        assert (p is None) == (pts[k] is None)
    with pytest.raises(FacebonesError, match="no such file"):
        facebones.read_rig(tmp_path / "none.glb")
    (tmp_path / "junk.glb").write_bytes(b"not a glb at all, really not")
    with pytest.raises(FacebonesError, match="junk.glb"):
        facebones.read_rig(tmp_path / "junk.glb")


def test_read_rig_reads_usd(suz_rig, tmp_path):
    import importlib.util

    require(
        importlib.util.find_spec("pxr") is not None, "usd-core (pxr) is not installed: run scripts/setup.sh"
    )
    rf = facebones.read_rig(suz_rig.save(tmp_path / "s.usda"))
    assert rf.joint_names == tuple(suz_rig.joint_names)
    np.testing.assert_allclose(rf.joint_positions, suz_rig.joint_positions, atol=1e-5)
    assert list(rf.clips) == [c.name for c in suz_rig.clips] and rf.frame is None
