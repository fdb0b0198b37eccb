"""``facebones batch``: a folder of good and bad heads, resume, manifests with per-asset options, the
local pool and Ray (real Ray, started with ``ray.init(num_cpus=2)``) writing the same bytes."""

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, corpus_file, require

FACEBONES = [sys.executable, "-m", "facebones.cli"]
GOOD = {
    "suzanne.obj": "suzanne/suzanne.obj",
    "canonical_face_model.obj": "mediapipe-canonical/canonical_face_model.obj",
    "robot_head_neutral.obj": "robot-expressive-head/robot_head_neutral.obj",
}


def _cli(*args, timeout=600):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [*FACEBONES, *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)


def _require_ray():
    require(importlib.util.find_spec("ray") is not None, "ray is not installed: pip install -e '.[dev]'")


def _rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def heads(tmp_path_factory) -> Path:
    """3 small corpus heads (two in a sub-folder) and 2 bad files: an empty OBJ, a garbage PLY."""
    d = tmp_path_factory.mktemp("heads")
    (d / "sub").mkdir()
    for i, (name, rel) in enumerate(GOOD.items()):
        shutil.copyfile(corpus_file(rel), d / ("sub" if i else "") / name)
    (d / "empty.obj").write_bytes(b"")
    (d / "garbage.ply").write_bytes(np.random.default_rng(0).bytes(3000))
    (d / "notes.txt").write_text("not a mesh: not an input")
    return d


@pytest.fixture(scope="module")
def local_run(heads, tmp_path_factory):
    """``facebones batch HEADS -o OUT --workers 2`` once: (out, completed process, wall s)."""
    out = tmp_path_factory.mktemp("local") / "rigs"
    t = time.perf_counter()
    proc = _cli("batch", heads, "-o", out, "--workers", "2")
    return out, proc, time.perf_counter() - t


@pytest.fixture(scope="module")
def ray_session():
    _require_ray()
    import ray

    kw = dict(object_store_memory=200 * 1024**2, include_dashboard=False, log_to_driver=False)
    ray.init("local", num_cpus=2, **kw)  # our own, whatever RAY_ADDRESS says
    yield ray
    ray.shutdown()


def test_folder_good_and_bad(local_run, heads):
    from facebones import read_rig

    out, proc, _ = local_run
    assert proc.returncode == 1, proc.stderr
    rows = _rows(out)
    assert len(rows) == 5  # notes.txt is not a mesh: not listed
    by = {Path(r["input"]).name: r for r in rows}
    assert set(by) == set(GOOD) | {"empty.obj", "garbage.ply"}
    for name in GOOD:
        r = by[name]
        assert r["status"] == "done" and r["error"] is None, r
        p = Path(r["output"])
        assert p == out.resolve() / (Path(name).stem + ".glb")
        assert r["sha256"] == _sha(Path(r["input"]))
        rf = read_rig(p)
        assert len(rf.joint_names) == r["bones"] and r["bones"] >= 20
        assert np.allclose(rf.weights.sum(1), 1, atol=1e-5) and len(rf.V) == r["vertices"]
        assert 0 < r["face_confidence"] <= 1 and r["face_found"] is True
        assert r["wall_s"] > 0 and r["options"]["density"] == "sparse" and r["options"]["seed"] == 0
    for name in ("empty.obj", "garbage.ply"):
        r = by[name]
        assert r["status"] == "failed" and r["error_kind"] == "input" and r["bones"] is None
        assert not Path(r["output"]).exists()
        one = _cli("rig", r["input"], "-o", out.parent / "x.glb")  # the line facebones rig prints
        assert one.returncode == 2 and r["error"] == one.stderr.strip(), (r["error"], one.stderr)
        assert r["error"] in proc.stderr
    assert "empty.obj: the file is empty" in by["empty.obj"]["error"]
    assert "3 done, 0 skipped, 2 failed" in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["manifest.jsonl", *(Path(n).stem + ".glb" for n in GOOD)]
    )


def test_batch_glb_is_rig_glb(local_run, heads):
    """A head of a batch is byte for byte what facebones.rig(...).save() writes."""
    import facebones

    out, _, _ = local_run
    mine = facebones.rig(heads / "suzanne.obj").save(out.parent / "suzanne_api.glb")
    assert mine.read_bytes() == (out / "suzanne.glb").read_bytes()


def test_rerun_skips_all(local_run, heads):
    out, _, _ = local_run
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.glob("*.glb")}
    t = time.perf_counter()
    proc = _cli("batch", heads, "-o", out, "--workers", "2")
    wall = time.perf_counter() - t
    assert proc.returncode == 1, proc.stderr  # the two bad files still have no rig
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["skipped"] * 5
    assert all(r["wall_s"] < 1.0 for r in rows), [r["wall_s"] for r in rows]
    assert wall < 5 * 1.0 + 5, wall  # under a second each, process start included
    assert sum(r["error"] is not None for r in rows) == 2
    assert "2 of the skipped failed before" in proc.stderr
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.glob("*.glb")}
    assert after == before  # nothing rewritten


def test_retry_failed(local_run, heads):
    """--retry-failed reruns the assets that failed on their input; the others stay skipped."""
    out, _, _ = local_run
    proc = _cli("batch", heads, "-o", out, "--workers", "2", "--retry-failed")
    assert proc.returncode == 1
    by = {Path(r["input"]).name: r["status"] for r in _rows(out)}
    assert by == {**{n: "skipped" for n in GOOD}, "empty.obj": "failed", "garbage.ply": "failed"}
    assert "3 skipped, 2 failed in" in proc.stderr


def test_ray_engine_same_bytes(local_run, heads, ray_session, tmp_path):
    """The same inputs through --engine ray: identical files, identical rows but for wall times."""
    import facebones

    out, _, _ = local_run
    assert ray_session.is_initialized()
    rows = facebones.batch(heads, tmp_path / "ray", engine="ray", progress=False)
    assert ray_session.is_initialized()  # a Ray this process started is left running
    assert [r["status"] for r in rows].count("done") == 3
    local = {Path(r["output"]).name: r for r in _rows(out)}
    ray_rows = {Path(r["output"]).name: r for r in _rows(tmp_path / "ray")}
    assert ray_rows.keys() == local.keys()
    for name, r in ray_rows.items():
        a, b = dict(local[name]), dict(r)
        for row in (a, b):
            row.pop("wall_s")
            row["output"] = Path(row["output"]).name
            row["status"] = "failed" if row["error"] else "done"  # the local run's rows are skipped now
        assert a == b, name
        if r["status"] == "done":
            assert (tmp_path / "ray" / name).read_bytes() == (out / name).read_bytes(), name


def test_manifest_per_asset_options(heads, tmp_path):
    """CSV and JSON-lines manifests: per-asset bones / density / clips honoured, a bad value fails
    that asset only; a changed option reruns only its asset."""
    import facebones
    from facebones import read_rig

    csv = tmp_path / "list.csv"
    csv.write_text(
        "path,bones,clips\n"
        f"{heads / 'suzanne.obj'},8,false\n"
        f"{os.path.relpath(heads / 'sub' / 'canonical_face_model.obj', tmp_path)},,no\n"
        f"{heads / 'sub' / 'robot_head_neutral.obj'},abc,\n"
    )
    jl = tmp_path / "more.jsonl"
    jl.write_text(json.dumps({"path": str(heads / "suzanne.obj"), "density": "dense", "clips": False}) + "\n")
    out = tmp_path / "rigs"
    rows = facebones.batch([csv, jl], out, workers=2, bones=12, progress=False)
    assert [r["status"] for r in rows] == ["done", "done", "failed", "done"]
    suz8, mp, robot, suz_dense = rows
    assert suz8["options"]["bones"] == 8 and suz8["options"]["clips"] is False
    assert read_rig(suz8["output"]).settings["facial_bones"] == 8 and not read_rig(suz8["output"]).clips
    assert mp["options"]["bones"] == 12 and read_rig(mp["output"]).settings["facial_bones"] == 12
    where = f"{csv}:4: {heads / 'sub' / 'robot_head_neutral.obj'}"  # the manifest's line, the asset
    assert robot["error"] == f"facebones: error: {where}: column bones must be a positive integer, got 'abc'"
    assert suz_dense["options"]["bones"] is None and suz_dense["options"]["density"] == "dense"
    assert read_rig(suz_dense["output"]).settings["facial_bones"] == 40
    # one path listed twice with other options: two assets, two names (a hash of path and options)
    assert Path(suz8["output"]).name != Path(suz_dense["output"]).name
    assert all(Path(r["output"]).name.startswith("suzanne-") for r in (suz8, suz_dense))
    csv.write_text(csv.read_text().replace(",8,false", ",9,false"))
    again = facebones.batch([csv, jl], out, workers=2, bones=12, progress=False)
    assert [r["status"] for r in again] == ["done", "skipped", "skipped", "skipped"]
    assert read_rig(again[0]["output"]).settings["facial_bones"] == 9


def test_discover_and_names(tmp_path):
    from facebones.batching import _output_names, discover

    for rel in ("a/head.obj", "b/head.OBJ", "b/.hidden.obj", "c.ply", "rigs/old.glb", "x.txt"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("v 0 0 0\n")
    assets = discover([tmp_path], out_dir=tmp_path / "rigs")  # the output folder is never an input
    rel = [a.input.relative_to(tmp_path.resolve()).as_posix() for a in assets]
    assert rel == ["a/head.obj", "b/head.OBJ", "c.ply"]
    names = _output_names(assets, [{}] * 3, ".glb")
    assert names[2] == "c.glb" and names[0] != names[1] and all(n.startswith("head-") for n in names[:2])
    assert names == _output_names(assets[::-1], [{}] * 3, ".glb")[::-1]  # not order-dependent
    assert discover([tmp_path / "c.ply", tmp_path / "c.ply"])[0].input == (tmp_path / "c.ply").resolve()
    assert len(discover([tmp_path / "c.ply", tmp_path / "c.ply"])) == 1


def test_rigs_in_an_output_folder_that_is_the_input_folder_are_no_inputs(tmp_path):
    """``batch heads/ -o heads/`` twice: the second run finds the first run's rigs in the manifest and
    leaves them out of the inputs, so it skips the heads instead of rigging the rigs."""
    from facebones.batching import MANIFEST_NAME, discover

    d = tmp_path / "heads"
    d.mkdir()
    shutil.copyfile(corpus_file("suzanne/suzanne.obj"), d / "s.obj")
    first = _cli("batch", d, "-o", d, "--bones", "6", "--runs", "1", "--no-clips", "--quiet")
    assert first.returncode == 0, first.stderr
    assert (d / "s.glb").is_file()
    assert [a.input.name for a in discover([d], out_dir=d)] == ["s.obj"]
    second = _cli("batch", d, "-o", d, "--bones", "6", "--runs", "1", "--no-clips", "--quiet")
    assert second.returncode == 0, second.stderr
    rows = [json.loads(x) for x in (d / MANIFEST_NAME).read_text().splitlines()]
    assert [Path(r["input"]).name for r in rows] == ["s.obj"] and rows[0]["status"] == "skipped"
    assert sorted(p.name for p in d.iterdir()) == ["manifest.jsonl", "s.glb", "s.obj"]


def test_output_onto_an_input_refused(local_run, tmp_path):
    """Input is sacred: a rig that would be written onto an input head, or the manifest onto an input
    manifest, is one line naming both, exit 2, before any work (nothing written)."""
    out, _, _ = local_run
    d = tmp_path / "in"
    d.mkdir()
    shutil.copyfile(out / "suzanne.glb", d / "a.glb")  # a rig is a head too (glTF input)
    (d / "b.obj").write_bytes(b"")
    before = sorted(p.name for p in d.iterdir())
    p = _cli("batch", d, "-o", d)  # a.glb would be rigged onto a.glb
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.startswith(f"facebones: error: {(d / 'a.glb').resolve()}: the rig of ")
    assert f"would be written onto the input {(d / 'a.glb').resolve()} (a head)" in p.stderr
    assert sorted(p.name for p in d.iterdir()) == before  # no manifest, no temporary folder
    listing = d / "manifest.jsonl"
    listing.write_text(json.dumps({"path": "b.obj"}) + "\n")
    p = _cli("batch", listing, "-o", tmp_path / "in")
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert "the batch manifest would be written onto the input" in p.stderr
    assert "(an input manifest)" in p.stderr
    assert listing.read_text() == json.dumps({"path": "b.obj"}) + "\n"
    ok = _cli("batch", d / "b.obj", "-o", d / "rigs")  # an output folder inside the inputs' is fine
    assert ok.returncode == 1 and "b.obj: the file is empty" in ok.stderr, ok.stderr


def test_manifest_journal(tmp_path):
    """Rows are appended as assets finish (a line cut by a killed writer is left alone, the new row on a
    line of its own); the last row of an output stands; the end rewrites one row per output."""
    from facebones.batching import _Manifest, _read_previous

    path = tmp_path / "manifest.jsonl"
    old = {"input": "/x/a.obj", "output": str(tmp_path / "a.glb"), "status": "done"}
    path.write_text(json.dumps(old) + "\n" + '{"input": "/x/b.obj", "outp')  # killed mid-line
    m = _Manifest(path, 2, _read_previous(path), ["a.glb", "b.glb"])
    new = {**old, "status": "failed"}
    m.record(0, new)
    lines = path.read_text().splitlines()
    assert json.loads(lines[-1]) == new and len(lines) == 3
    assert [r["status"] for r in _read_previous(path)] == ["done", "failed"]  # the cut line ignored
    again = _Manifest(path, 1, _read_previous(path), ["a.glb"])
    assert again.previous == [new]  # the last row of an output stands
    m.write()
    assert [json.loads(x) for x in path.read_text().splitlines()] == [new]


def nap(job: dict) -> dict:
    """A stand-in for run_asset that takes a while."""
    time.sleep(job["s"])
    return {"status": "done"}


def test_local_engine_stop(tmp_path):
    """A stop request: no job starts after it, the running ones are yielded, then the engine returns."""
    from facebones.engines import Stop
    from facebones.engines.local import LocalEngine

    stop = Stop()
    jobs = [{"input": str(tmp_path / str(i)), "output": "", "s": 0.5} for i in range(12)]
    got = []
    for job, res in LocalEngine(workers=2).run(jobs, fn=nap, stop=stop):
        assert res["status"] == "done"
        got.append(job["input"])
        stop.request()
    assert 1 < len(got) <= 4, got  # the first, and those already running or handed to a worker
    stop = Stop()
    stop.request()
    stop.request()  # twice: abort, nothing is waited for
    assert stop.abort and list(LocalEngine(workers=2).run(jobs, fn=nap, stop=stop)) == []


def test_cli_usage_errors(tmp_path, heads):
    cases = [
        (("batch", tmp_path / "nope", "-o", tmp_path / "o"), "no such file or folder"),
        (("batch", heads, "-o", tmp_path / "o", "--address", "auto"), "--address joins a Ray cluster"),
        (("batch", heads, "-o", tmp_path / "o", "--workers", "0"), "--workers must be a positive integer"),
        (("batch", heads, "-o", tmp_path / "o", "--bones", "0"), "--bones must be a positive integer"),
        (("batch", heads, "-o", tmp_path / "o", "--report", "r.json"), "--report is for facebones rig"),
    ]
    bad_manifest = tmp_path / "m.csv"
    bad_manifest.write_text("path,colour\nx.obj,red\n")
    cases.append((("batch", bad_manifest, "-o", tmp_path / "o"), "unknown column 'colour'"))
    for args, msg in cases:
        p = _cli(*args)
        assert p.returncode == 2 and msg in p.stderr and p.stderr.count("\n") == 1, (args, p.stderr)
        assert p.stderr.startswith("facebones: error: ")


def test_ray_missing_names_the_extra(tmp_path, heads):
    """Without Ray, --engine ray is one line naming the extra (ray hidden from the import system)."""
    code = (
        "import sys; sys.modules['ray'] = None; from facebones.cli import main; "
        f"sys.exit(main(['batch', {str(heads)!r}, '-o', {str(tmp_path / 'o')!r}, '--engine', 'ray']))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 2
    extra = "pip install 'facebones[ray]'"
    assert p.stderr == f"facebones: error: --engine ray needs Ray, an optional extra: {extra}\n"


def crash_on(job: dict) -> dict:
    """A stand-in for run_asset whose worker dies on inputs named crash*: the engines' loss handling."""
    if Path(job["input"]).name.startswith("crash"):
        os._exit(3)
    return {"status": "done", "pid": os.getpid()}


def test_local_worker_death_isolated(tmp_path):
    from facebones.engines.local import LocalEngine

    names = ("a", "crash", "b", "c")
    jobs = [{"input": str(tmp_path / n), "output": str(tmp_path / f"{n}.glb")} for n in names]
    got = {Path(j["input"]).name: r for j, r in LocalEngine(workers=2, max_retries=1).run(jobs, fn=crash_on)}
    assert set(got) == {"a", "crash", "b", "c"}
    assert all(got[n]["status"] == "done" for n in "abc")
    assert got["crash"]["status"] == "failed" and got["crash"]["error_kind"] == "lost"
    assert "the worker process died" in got["crash"]["error"]


def test_ray_worker_death_retried(ray_session, tmp_path):
    from ray import cloudpickle

    from facebones.engines.ray_engine import RayEngine

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray's workers do not import tests/
    try:
        jobs = [{"input": str(tmp_path / n), "output": str(tmp_path / f"{n}.glb")} for n in ("a", "crash")]
        got = {Path(j["input"]).name: r for j, r in RayEngine(max_retries=1).run(jobs, fn=crash_on)}
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert got["a"]["status"] == "done"
    assert got["crash"]["error_kind"] == "lost" and "after 1 retries" in got["crash"]["error"]


def test_doctests():
    import importlib

    import facebones

    mod = importlib.import_module("facebones.batching")  # the module is not named like the function
    assert callable(facebones.batch) and facebones.batch is mod.batch
    # in a fresh process: a Ray session of an earlier test may still print a raylet message (a worker
    # killed on purpose) on this process's stdout, in the middle of an example's output
    code = (
        "import doctest, facebones.batching as m; "
        "r = doctest.testmod(m, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE); "
        "print(r.attempted, r.failed)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    attempted, failed = map(int, p.stdout.split()[-2:])
    assert attempted >= 8 and failed == 0, p.stdout


def test_killed_batch_resumes(heads, tmp_path):
    """The driver and its workers killed (SIGKILL, as a lost machine) after the first head: the rerun
    keeps that head (skipped) and rigs the rest."""
    import signal

    out = tmp_path / "rigs"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    inputs = [str(heads / "sub"), str(heads / "suzanne.obj")]
    cmd = [*FACEBONES, "batch", *inputs, "-o", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "manifest.jsonl").exists() and any(r["status"] == "done" for r in _rows(out)):
            break
        time.sleep(0.05)
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:  # it had finished already
        pass
    proc.wait()
    first = [r for r in _rows(out) if r["status"] == "done"]
    assert len(first) >= 1
    again = _cli("batch", heads / "sub", heads / "suzanne.obj", "-o", out, "--workers", "1")
    assert again.returncode == 0, again.stderr
    rows = _rows(out)
    assert len(rows) == 3 and all(Path(r["output"]).is_file() for r in rows)
    status = {r["input"]: r["status"] for r in rows}
    assert all(status[r["input"]] == "skipped" for r in first)
    assert [r["status"] for r in rows].count("done") == 3 - len(first)


def thread_env(job: dict) -> dict:
    """A stand-in for run_asset: the thread limits its worker runs with."""
    from facebones.engines.task import THREAD_ENV

    return {"status": "done", "env": {k: os.environ.get(k) for k in THREAD_ENV}}


def test_workers_one_blas_thread(ray_session, tmp_path):
    from ray import cloudpickle

    from facebones.engines.local import LocalEngine
    from facebones.engines.ray_engine import RayEngine
    from facebones.engines.task import THREAD_ENV

    jobs = [{"input": str(tmp_path / "a"), "output": str(tmp_path / "a.glb")}]
    (_, local), = LocalEngine(workers=1).run(jobs, fn=thread_env)
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        (_, ray_res), = RayEngine().run(jobs, fn=thread_env)
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert local["env"] == ray_res["env"] == THREAD_ENV


def test_usd_format(heads, tmp_path):
    require(importlib.util.find_spec("pxr") is not None, "usd-core is not installed: pip install -e '.[dev]'")
    import facebones

    rows = facebones.batch([heads / "suzanne.obj"], tmp_path, format="usda", clips=False, progress=False)
    assert rows[0]["status"] == "done" and rows[0]["output"].endswith("suzanne.usda")
    back = facebones.read_rig(rows[0]["output"])
    assert len(back.joint_names) == rows[0]["bones"]


SPEECH_AUDIO = REPO / "tests" / "data" / "speech" / "goforward.wav"
SPEECH_TEXT = "go forward ten meters"


def test_manifest_audio_lip_syncs_the_rig(tmp_path):
    """A CSV row with ``audio`` and ``text`` rigs the head with visemes and appends the ``speech`` clip
    (PocketSphinx's alignment of the recording) to its rig, recorded in the row; a row whose audio is
    not a recording fails alone, naming the manifest line, the asset and the column; a rerun skips both."""
    import soundfile as sf

    import facebones
    from facebones.formats.gltf import read_scene

    head = tmp_path / "mask.obj"
    shutil.copyfile(corpus_file("mediapipe-canonical/canonical_face_model.obj"), head)
    shutil.copyfile(SPEECH_AUDIO, tmp_path / "line.wav")
    (tmp_path / "noise.wav").write_bytes(np.random.default_rng(1).bytes(4000))
    csv = tmp_path / "list.csv"
    csv.write_text(
        f"path,audio,text,clips\nmask.obj,line.wav,{SPEECH_TEXT},false\nmask.obj,noise.wav,,false\n"
    )
    out = tmp_path / "rigs"
    rows = facebones.batch([csv], out, workers=2, runs=1, progress=False)
    assert [r["status"] for r in rows] == ["done", "failed"], [r["error"] for r in rows]
    ok, bad = rows
    line, noise = (tmp_path / "line.wav").resolve(), (tmp_path / "noise.wav").resolve()
    assert ok["options"]["visemes"] is True and ok["options"]["audio"] == str(line)
    assert ok["option_files"]["audio"] == _sha(tmp_path / "line.wav")
    sp = ok["speech"]
    assert sp["clip"] == "speech" and sp["source"] == "aligned" and sp["words"] == SPEECH_TEXT.split()
    doc = read_scene(ok["output"]).doc
    assert [a["name"] for a in doc["animations"]] == ["speech"]  # clips=false: the lip-sync clip only
    assert "visemes" in doc["scenes"][0]["extras"]["facebones"]
    seconds = sf.info(str(SPEECH_AUDIO)).duration
    assert abs(sp["duration_s"] - seconds) <= 1.0 / sp["fps"] + 1e-6, (sp["duration_s"], seconds)
    assert sp["frames"] == round(sp["duration_s"] * sp["fps"]) + 1
    where = f"{csv}:3: {head.resolve()}"
    assert bad["error"].startswith(f"facebones: error: {where}: column audio: {noise}: "), bad["error"]
    assert "not a readable audio file" in bad["error"] and bad["error_kind"] == "input"
    assert bad["speech"] is None and not Path(bad["output"]).exists()
    assert sorted(p.name for p in out.iterdir()) == sorted(["manifest.jsonl", Path(ok["output"]).name])
    again = facebones.batch([csv], out, workers=2, runs=1, progress=False)
    assert [r["status"] for r in again] == ["skipped", "skipped"] and again[0]["speech"] == sp
