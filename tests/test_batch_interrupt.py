"""``facebones batch`` stopped by a signal or killed: every rig in OUT is in the manifest, a resume
gives the bytes of an uninterrupted run, and no worker outlives a batch killed with SIGKILL.

Each batch runs as ``python -m facebones.cli batch`` in its own session (process group) on six small
heads (Suzanne, each moved a little: six different rigs). The moments of the signals are fractions
of an uninterrupted run's wall time, drawn per seed, so they land before the first rig, between rigs
and near the end whatever the machine's load.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, corpus_file, require

FACEBONES = [sys.executable, "-m", "facebones.cli"]
#: Heads of the batch, and the options that keep each rig under a second or so on an idle CPU.
N_HEADS = 6
OPTIONS = ("--workers", "2", "--no-clips", "--runs", "1")
#: The x shift (Suzanne's units) between two heads: distinct inputs, distinct rig bytes.
SHIFT = 0.013
#: (seed, signal, to the group?) of the interrupted chains; each chain is interrupted
#: INTERRUPTS_PER_CHAIN times (its first moment forced early or late), then resumed to the end.
CHAINS = ((0, signal.SIGINT, True), (1, signal.SIGINT, False), (2, signal.SIGTERM, True))
INTERRUPTS_PER_CHAIN = 2
#: A worker of a batch killed with SIGKILL must be gone within this many seconds.
ORPHAN_DEADLINE_S = 5.0
RIG_SUFFIXES = (".glb", ".usda", ".usdc", ".usd", ".fbx")
PARTIAL = ".facebones-partial"


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(REPO)}


def _start(heads: Path, out: Path) -> subprocess.Popen:
    cmd = [*FACEBONES, "batch", str(heads), "-o", str(out), *OPTIONS]
    return subprocess.Popen(
        cmd, env=_env(), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, start_new_session=True
    )


def _finish(heads: Path, out: Path) -> subprocess.CompletedProcess:
    """The batch run to its end (a resume)."""
    cmd = [*FACEBONES, "batch", str(heads), "-o", str(out), *OPTIONS]
    return subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=600)


def _rows(out: Path) -> list[dict]:
    """The manifest's rows; every line must be one JSON object."""
    p = out / "manifest.jsonl"
    if not p.exists():
        return []
    rows = []
    for n, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1):
        row = json.loads(line)  # not valid JSON: the test fails here
        assert isinstance(row, dict), (n, line)
        rows.append(row)
    return rows


def _standing(out: Path) -> dict[str, dict]:
    """Output name → the row that stands for it (the last one)."""
    return {Path(r["output"]).name: r for r in _rows(out)}


def _rigs(out: Path) -> list[str]:
    """The rigs in OUT (none when the batch was stopped before it made the folder)."""
    if not out.is_dir():
        return []
    return sorted(p.name for p in out.iterdir() if p.is_file() and p.name.endswith(RIG_SUFFIXES))


def _assert_all_recorded(out: Path, ref: dict[str, bytes], where: str) -> None:
    """Every rig in OUT has a standing done/skipped row, and is the uninterrupted run's bytes."""
    standing = _standing(out)
    for name in _rigs(out):
        row = standing.get(name)
        assert row is not None and row["status"] in ("done", "skipped"), (where, name, row)
        assert row["error"] is None, (where, row)
        assert (out / name).read_bytes() == ref[name], (where, name)


def _children(pid: int) -> list[int]:
    kids = []
    for f in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            kids += [int(x) for x in f.read_text().split()]
        except OSError:
            pass
    return kids


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        found += kids
        todo += kids
    return found


def _start_time(pid: int) -> str | None:
    """Field 22 of /proc/PID/stat (a reused pid has another), None when gone or a zombie."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()
    return None if fields[0] in ("Z", "X") else fields[19]


@pytest.fixture(scope="module")
def heads(tmp_path_factory) -> Path:
    src = corpus_file("suzanne/suzanne.obj").read_text().splitlines()
    d = tmp_path_factory.mktemp("heads6")
    for i in range(N_HEADS):
        lines = []
        for line in src:
            if line.startswith("v "):
                x, y, z = map(float, line.split()[1:4])
                line = f"v {x + i * SHIFT:.6f} {y:.6f} {z:.6f}"
            lines.append(line)
        (d / f"h{i}.obj").write_text("\n".join(lines) + "\n")
    return d


@pytest.fixture(scope="module")
def reference(heads, tmp_path_factory):
    """One uninterrupted run: (rig bytes by name, its wall time)."""
    require(Path("/proc/self/stat").exists(), "these tests read /proc (Linux)")
    out = tmp_path_factory.mktemp("ref") / "rigs"
    t = time.perf_counter()
    p = _start(heads, out)
    _, err = p.communicate(timeout=600)
    wall = time.perf_counter() - t
    assert p.returncode == 0, err
    ref = {name: (out / name).read_bytes() for name in _rigs(out)}
    assert len(ref) == N_HEADS and len(set(ref.values())) == N_HEADS  # six different rigs
    return ref, wall


@pytest.mark.parametrize("seed,sig,group", CHAINS, ids=[f"seed{s}-{g.name}" for s, g, _ in CHAINS])
def test_interrupted_batch_records_every_rig(heads, reference, tmp_path, seed, sig, group):
    """A chain: the batch interrupted, resumed and interrupted again at random moments, then resumed to
    the end; after each interruption every rig in OUT is recorded (and complete), at the end all six
    are the uninterrupted run's bytes."""
    ref, wall = reference
    rng = np.random.default_rng(seed)
    out = tmp_path / "rigs"
    fractions = list(rng.uniform(0.05, 0.95, INTERRUPTS_PER_CHAIN))
    fractions[0] = 0.1 if seed % 2 == 0 else 0.9  # before the first rig / near the end
    for k, frac in enumerate(fractions):
        where = f"seed {seed}, interruption {k} at {frac:.2f} of {wall:.1f} s"
        p = _start(heads, out)
        time.sleep(frac * wall)
        finished = p.poll() is not None
        if not finished:
            (os.killpg if group else os.kill)(p.pid, sig)
        _, err = p.communicate(timeout=600)
        if finished or p.returncode == 0:  # it ended before the signal: nothing to interrupt
            assert p.returncode == 0, (where, err)
            assert len(_rigs(out)) == N_HEADS, where
        else:
            assert p.returncode == 130, (where, p.returncode, err)
            assert "facebones: interrupted" in err, (where, err)
        assert not (out / PARTIAL).exists(), where  # temporary rigs cleaned up
        _assert_all_recorded(out, ref, where)
        standing = _standing(out)
        assert all(r["status"] != "failed" for r in standing.values()), (where, standing)
        assert sorted(n for n, r in standing.items() if r["status"] in ("done", "skipped")) == _rigs(out)
    p = _finish(heads, out)
    assert p.returncode == 0, p.stderr
    rows = _rows(out)  # the final rewrite: one row per head
    assert len(rows) == N_HEADS and all(r["status"] in ("done", "skipped") for r in rows)
    assert {name: (out / name).read_bytes() for name in _rigs(out)} == ref


def test_killed_batch_leaves_no_worker(heads, reference, tmp_path):
    """SIGKILL of the batch process alone (not its group): its workers and the pool's resource tracker
    are gone within ORPHAN_DEADLINE_S, and no rig appears in OUT after it that is not recorded."""
    ref, wall = reference
    out = tmp_path / "rigs"
    p = _start(heads, out)
    deadline = time.monotonic() + 10 * wall
    kids: list[int] = []
    while time.monotonic() < deadline and p.poll() is None:  # until the workers run and one rig is done
        kids = _descendants(p.pid)
        if len(kids) >= 2 and any(r["status"] == "done" for r in _rows(out)):
            break
        time.sleep(0.05)
    assert p.poll() is None, "the batch ended before it could be killed"
    kids = _descendants(p.pid)
    started = {pid: _start_time(pid) for pid in kids}
    assert len(started) >= 2, kids  # two workers at least (and the resource tracker)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    t = time.monotonic()
    while time.monotonic() - t < ORPHAN_DEADLINE_S:
        alive = [pid for pid, st in started.items() if st is not None and _start_time(pid) == st]
        if not alive:
            break
        time.sleep(0.05)
    cmdlines = {pid: Path(f"/proc/{pid}/cmdline").read_bytes()[:120] for pid in alive}
    assert not alive, f"alive {ORPHAN_DEADLINE_S} s after the batch was killed: {cmdlines}"
    time.sleep(2 * wall / N_HEADS)  # a worker that survived would finish a rig about now
    _assert_all_recorded(out, ref, "after SIGKILL")
    p = _finish(heads, out)
    assert p.returncode == 0, p.stderr
    assert not (out / PARTIAL).exists()  # the killed batch's temporary rigs removed by the resume
    assert {name: (out / name).read_bytes() for name in _rigs(out)} == ref


WATCH_SCRIPT = """
import os, signal, sys, time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from facebones.engines import task

def nap(s):
    time.sleep(s)
    return os.getpid()

if __name__ == "__main__":
    pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                               initializer=task.watch_parent, initargs=(os.getpid(), False))
    pid = pool.submit(nap, 0).result()
    pool.submit(nap, 120)
    stat = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    print(pid, stat[19], flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
"""


def test_portable_parent_watch(tmp_path):
    """Without prctl (the watch thread alone, as on macOS): a worker dies with its killed parent."""
    script = tmp_path / "watch.py"
    script.write_text(WATCH_SCRIPT)
    p = subprocess.run([sys.executable, str(script)], env=_env(), capture_output=True, text=True, timeout=120)
    assert p.returncode == -signal.SIGKILL, p.stderr
    pid, started = int(p.stdout.split()[0]), p.stdout.split()[1]  # its start time: a reused pid differs
    t = time.monotonic()
    while time.monotonic() - t < ORPHAN_DEADLINE_S and _start_time(pid) == started:
        time.sleep(0.05)
    assert _start_time(pid) != started, f"worker {pid} alive {ORPHAN_DEADLINE_S} s after its parent died"
