"""Batch throughput: heads per minute for 1 local worker, 2 local workers and Ray with 2 CPUs.

Run: nice -n 5 .venv/bin/python bench/bench_batch.py [--heads 50]  (writes bench/RESULTS_batch.md)

The public corpus heads (Suzanne, Suzanne Hi, the MediaPipe canonical mask, the robot head, the
ICT-FaceKit neutral, Lee Perry-Smith) repeated to ``--heads`` assets through a JSON-lines manifest,
each repeat with its own k-means seed (distinct assets, the same work). Every run starts from an
empty output folder, so its wall time includes starting its workers (and Ray). Also measured: the
per-process cost a worker pays once (Python start plus the rig's imports, in a fresh process), and
the CPU time of the children, so a run on a shared, loaded machine can be told apart from a slow
engine. All three runs must write the same bytes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", REPO.parent / "shared" / "corpus"))
HEADS = [
    "suzanne/suzanne.obj",
    "suzanne/suzanneHi.obj",
    "mediapipe-canonical/canonical_face_model.obj",
    "robot-expressive-head/robot_head_neutral.obj",
    "ict-facekit/generic_neutral_mesh.obj",
    "lee-perry-smith/LeePerrySmith.glb",
]


def import_cost(runs: int = 3) -> dict:
    """Best of ``runs`` fresh processes: interpreter start, and init_worker's imports."""
    code = (
        "import time; t = time.perf_counter(); from facebones.engines.task import init_worker; "
        "imp = init_worker(); print(imp, time.perf_counter() - t)"
    )
    best = None
    for _ in range(runs):
        t = time.perf_counter()
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        total = time.perf_counter() - t
        imp, inside = map(float, out.split())
        if best is None or total < best["process_s"]:
            best = {"process_s": total, "imports_s": imp, "python_start_s": total - inside}
    return best


def first_use(runs: int = 2) -> dict:
    """In a fresh worker: the first head (the face models loaded) against the same head again."""
    code = (
        "import time, tempfile, pathlib; from facebones.engines.task import init_worker, run_asset; "
        "init_worker(); d = pathlib.Path(tempfile.mkdtemp()); "
        f"job = {{'input': {str(CORPUS / HEADS[0])!r}, 'output': str(d / 'a.glb'), 'options': {{}}}}; "
        "t = time.perf_counter(); run_asset(job); a = time.perf_counter() - t; "
        "t = time.perf_counter(); run_asset(job); print(a, time.perf_counter() - t)"
    )
    best = None
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        first, again = map(float, out.split())
        if best is None or first - again < best["first_s"] - best["again_s"]:
            best = {"first_s": first, "again_s": again}
    return best


_SPIN = "import time\nt = time.process_time()\nwhile time.process_time() - t < {s}: pass\n"


def ceiling(seconds: float = 4.0) -> float:
    """What two CPU-bound processes get on this machine right now: (1 spin's wall × 2) / (2 spins' wall).

    2.0 on an idle 2-CPU machine; less when other work holds a CPU (the shared machine's load)."""
    code = _SPIN.format(s=seconds)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True)
    one = time.perf_counter() - t
    t = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(2)]
    for p in procs:
        p.wait()
    two = time.perf_counter() - t
    return 2 * one / two


def snapshot(tmp: Path) -> Path:
    """A copy of the package for every process of the bench (parent, spawn workers, Ray's workers through
    PYTHONPATH): the working tree may change while the bench runs, and other source writes other bytes."""
    import shutil

    snap = tmp / "src"
    shutil.copytree(REPO / "facebones", snap / "facebones", ignore=shutil.ignore_patterns("__pycache__"))
    os.environ["PYTHONPATH"] = os.pathsep.join([str(snap), *filter(None, [os.environ.get("PYTHONPATH")])])
    sys.path.insert(0, str(snap))
    return snap


def source_hash() -> str:
    """The package source in use (the snapshot's), to check it stays the same."""
    import facebones

    h = hashlib.sha256()
    for f in sorted(Path(facebones.__file__).parent.rglob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(name: str, manifest: Path, out: Path, **kw) -> dict:
    import facebones

    src = source_hash()
    cpu0 = children_cpu()
    la0 = os.getloadavg()[0]
    t = time.perf_counter()
    rows = facebones.batch(manifest, out, progress=False, **kw)
    wall = time.perf_counter() - t
    la1 = os.getloadavg()[0]
    bad = [r for r in rows if r["status"] != "done"]
    assert not bad, bad[:2]
    digest = hashlib.sha256()
    for r in rows:
        digest.update(Path(r["output"]).read_bytes())
    print(f"{name}: {wall:.1f} s", file=sys.stderr, flush=True)
    return {
        "run": name,
        "heads": len(rows),
        "wall_s": wall,
        "heads_per_min": 60 * len(rows) / wall,
        "sum_asset_s": sum(r["wall_s"] for r in rows),
        "children_cpu_s": children_cpu() - cpu0,  # local pools only (Ray's workers are not our children)
        "load_before": la0,
        "load_after": la1,
        "outputs_sha256": digest.hexdigest(),
        "source": src if src == source_hash() else f"{src} (changed during the run)",
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--heads", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=2, help="1-worker / 2-worker pairs (interleaved)")
    ap.add_argument("--out", default=str(HERE / "RESULTS_batch.md"))
    args = ap.parse_args()
    paths = [CORPUS / h for h in HEADS]
    missing = [p for p in paths if not p.exists()]
    if missing:
        sys.exit(f"corpus files missing: {missing} (set FACEBONES_CORPUS)")
    rounds = []
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        tmp = Path(tmp)
        snap = snapshot(tmp)
        import facebones
        from facebones.io import load_mesh

        assert Path(facebones.__file__).is_relative_to(snap), facebones.__file__
        commit = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()
        sizes = {p.name: len(load_mesh(p).V) for p in paths}
        cost = import_cost()
        warm = first_use()
        manifest = tmp / "heads.jsonl"
        manifest.write_text(
            "".join(
                json.dumps({"path": str(paths[i % len(paths)]), "seed": i // len(paths)}) + "\n"
                for i in range(args.heads)
            )
        )
        for k in range(args.rounds):
            c = ceiling(3.0)
            w1 = run(f"local, 1 worker (round {k + 1})", manifest, tmp / f"w1_{k}", workers=1)
            w2 = run(f"local, 2 workers (round {k + 1})", manifest, tmp / f"w2_{k}", workers=2)
            rounds.append((c, w1, w2))
        import ray

        c_ray = ceiling(3.0)
        t = time.perf_counter()
        kw = dict(object_store_memory=200 * 1024**2, include_dashboard=False, log_to_driver=False)
        ray.init("local", num_cpus=2, **kw)  # our own, whatever RAY_ADDRESS says
        ray_start = time.perf_counter() - t
        try:
            ray1 = run("ray, 2 CPUs (Ray started before)", manifest, tmp / "ray", engine="ray")
        finally:
            ray.shutdown()
        name = "ray, 2 CPUs (ray.init inside, as the CLI)"
        ray2 = run(name, manifest, tmp / "ray2", engine="ray", workers=2)
    results = [r for _, a, b in rounds for r in (a, b)] + [ray1, ray2]
    same = len({r["outputs_sha256"] for r in results}) == 1 and len({r["source"] for r in results}) == 1
    best1 = min(a["wall_s"] for _, a, _ in rounds)
    best2 = min(b["wall_s"] for _, _, b in rounds)
    lines = [
        "# Batch throughput",
        "",
        f"`nice -n 5 .venv/bin/python bench/bench_batch.py --heads {args.heads} --rounds {args.rounds}`: "
        f"the {len(paths)} public corpus heads repeated to {args.heads} assets (a JSON-lines manifest, "
        f"seed = repeat number), on {os.cpu_count()} CPUs, each run into an empty output folder (starting "
        "the workers, and Ray, included).",
        "",
        "Heads: " + ", ".join(f"{k} ({v} vertices)" for k, v in sizes.items()) + ".",
        "",
        "*CPUs free*: what two CPU-bound processes got just before the run pair (two spins against one: "
        "2.00× on an idle 2-CPU machine, 1.00× when other work holds a CPU). *children CPU*: CPU time of "
        "the worker processes (local pools; Ray's workers are not our children).",
        "",
        "| run | CPUs free | wall | heads/min | speed-up vs 1 worker (same round) | Σ per-asset wall | "
        "children CPU | load avg before → after |",
        "|---|---|---|---|---|---|---|---|",
    ]

    def line(r, ceil, base):
        cpu = f"{r['children_cpu_s']:.1f} s" if r["children_cpu_s"] > 5 else "n/a"
        return (
            f"| {r['run']} | {ceil:.2f}× | {r['wall_s']:.1f} s | {r['heads_per_min']:.1f} | "
            f"{base / r['wall_s']:.2f}× | {r['sum_asset_s']:.1f} s | {cpu} | "
            f"{r['load_before']:.2f} → {r['load_after']:.2f} |"
        )

    for c, w1, w2 in rounds:
        lines += [line(w1, c, w1["wall_s"]), line(w2, c, w1["wall_s"])]
    lines += [line(ray1, c_ray, best1), line(ray2, c_ray, best1)]
    extra = [b["children_cpu_s"] / a["children_cpu_s"] - 1 for _, a, b in rounds]
    lines += [
        "",
        f"Best 1 worker {best1:.1f} s, best 2 workers {best2:.1f} s: {best1 / best2:.2f}× "
        f"(target ≥ 1.8× on two free CPUs). CPU work of 2 workers against 1 for the same heads: "
        + ", ".join(f"{e:+.0%}" for e in extra)
        + " by round (the pool's own cost; the rest of a shortfall is CPU time other work took).",
        "",
        f"Per-process cost, paid once per worker (best of 3 fresh processes): {cost['process_s']:.2f} s "
        f"in all, of which Python start {cost['python_start_s']:.2f} s and the rig's imports "
        f"(`engines.task.init_worker`: numpy, scipy, trimesh, the face detector's runtime) "
        f"{cost['imports_s']:.2f} s. A `facebones rig` process per head would pay it {args.heads} times "
        f"(≈ {args.heads * cost['process_s']:.0f} s for this batch). A worker's first head also loads "
        f"the face detector's models: {HEADS[0].split('/')[-1]} takes {warm['first_s']:.2f} s first and "
        f"{warm['again_s']:.2f} s again in the same process ({warm['first_s'] - warm['again_s']:+.2f} s, "
        f"once per worker). Ray start-up (`ray.init(num_cpus=2)`): {ray_start:.1f} s.",
        "",
        f"Outputs of all {len(results)} runs byte-identical: {'yes' if same else 'NO'} (every process ran "
        f"one snapshot of the package, source {results[0]['source']}, working tree at {commit}).",
        "",
    ]
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
