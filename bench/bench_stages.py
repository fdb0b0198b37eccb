"""Time each stage and peak memory: ICT head (26.7k vertices) and ICT subdivided once (~106k).

Run: .venv/bin/python bench/bench_stages.py [--runs N]  (writes bench/RESULTS_stages.md)
Each case runs in its own process so that peak RSS belongs to that case alone; every figure is the
best of N runs (default 3). The load average before and after is written next to the figures: the
machine is shared, and a busy one makes every figure slower.
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
ICT = CORPUS / "ict-facekit" / "generic_neutral_mesh.obj"


def case(name: str, subdivide: bool, bones: int) -> dict:
    import numpy as np

    from facebones.export import build_glb
    from facebones.io import load_mesh
    from facebones.pipeline import rig

    t = time.perf_counter()
    m = load_mesh(ICT)
    load_s = time.perf_counter() - t
    V, parts = m.V, m.parts
    if subdivide:
        import trimesh

        V, F = trimesh.remesh.subdivide(V, m.F)
        parts = [("mesh", np.asarray(F))]
    t0 = time.perf_counter()
    r = rig(V, parts, n_bones=bones)
    t1 = time.perf_counter()
    data = build_glb(r.V, r.parts, r.joint_names, r.joint_parents, r.joint_positions, r.joints, r.weights)
    t2 = time.perf_counter()
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {
        "case": name,
        "vertices": len(V),
        "bones": bones,
        "load_s": load_s,
        **{f"{k}_s": v for k, v in r.timings.items()},
        "face_stage_s": r.timings["frame"] + r.timings["features"],
        "rig_s": t1 - t0,
        "export_s": t2 - t1,
        "end_to_end_s": (t2 - t1) + (t1 - t0) + (0.0 if subdivide else load_s),
        "glb_mb": len(data) / 2**20,
        "peak_rss_mb": peak_mb,
    }


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--case":
        name, sub, bones = sys.argv[2], sys.argv[3] == "1", int(sys.argv[4])
        print(json.dumps(case(name, sub, bones)))
        return
    runs = int(sys.argv[sys.argv.index("--runs") + 1]) if "--runs" in sys.argv else 3
    load_before = os.getloadavg()
    rows = []
    for name, sub, bones in [("ICT", False, 20), ("ICT", False, 40), ("ICT subdivided", True, 20)]:
        best = None
        for _ in range(runs):  # best of N (a shared 2-core machine is noisy)
            out = subprocess.run(
                [sys.executable, __file__, "--case", name, "1" if sub else "0", str(bones)],
                capture_output=True,
                text=True,
                check=True,
            )
            row = json.loads(out.stdout.strip().splitlines()[-1])
            if best is None or row["end_to_end_s"] < best["end_to_end_s"]:
                best = row
        rows.append(best)
        print(json.dumps(best))
    walls, helps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(sys.executable).with_name("facebones")
        for _ in range(runs):  # the whole process, as `time facebones rig` sees it (imports included)
            t = time.perf_counter()
            subprocess.run([str(exe), "rig", str(ICT), "-o", f"{tmp}/ict.glb", "--quiet"], check=True)
            walls.append(time.perf_counter() - t)
        for _ in range(runs):
            t = time.perf_counter()
            subprocess.run([str(exe), "--help"], check=True, capture_output=True)
            helps.append(time.perf_counter() - t)
    load_after = os.getloadavg()
    cols = [
        "case",
        "vertices",
        "bones",
        "load_s",
        "frame_s",
        "features_s",
        "face_stage_s",
        "parts_s",
        "grouping_s",
        "placement_s",
        "skeleton_s",
        "weights_s",
        "export_s",
        "end_to_end_s",
        "peak_rss_mb",
    ]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        lines.append(
            "| " + " | ".join(f"{r[c]:.3f}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |"
        )
    text = (
        "# Stage timings and peak memory\n\n"
        f"`.venv/bin/python bench/bench_stages.py --runs {runs}` on {os.cpu_count()} cores, best of {runs} "
        "runs, each in "
        "a fresh process (peak RSS = the whole process: Python, NumPy, SciPy included). end_to_end = "
        "load (OBJ parse; not for the subdivided mesh, which is made in memory) + rig + GLB export.\n\n"
        + "\n".join(lines)
        + "\n\nWhole process `facebones rig` on ICT (20 bones, clips, GLB written; imports and model "
        f"loading included), best of {runs}: {min(walls):.2f} s wall (all runs: "
        + ", ".join(f"{w:.2f}" for w in walls)
        + f"); `facebones --help`: {min(helps):.2f} s. face_stage = frame + features (the face stage).\n"
        f"\nLoad average (1, 5, 15 min) before: {', '.join(f'{x:.2f}' for x in load_before)}; after: "
        f"{', '.join(f'{x:.2f}' for x in load_after)} (other jobs on the machine slow every figure)."
        + (
            " PYTHONDONTWRITEBYTECODE was set: every process compiled facebones' own modules from source"
            " (about 0.06 s of the whole-process figure, which an installed package does not pay).\n"
            if os.environ.get("PYTHONDONTWRITEBYTECODE")
            else "\n"
        )
        + "\nTargets: ICT end to end ≤ 2 s; face stage ≤ 1 s; 106k ≤ 5 s and ≤ 1.5 GB peak; weights on ICT "
        "with 20 facial bones ≤ 0.25 s.\n"
    )
    (HERE / "RESULTS_stages.md").write_text(text)


if __name__ == "__main__":
    main()
