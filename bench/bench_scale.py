"""Scale (issue 12): wall and peak RSS per stage for ICT subdivided to 27k, 106k, 429k and 1.69M vertices.

Run: nice -n 5 .venv/bin/python bench/bench_scale.py [--sizes 0,1,2,3] [--fragments] [--skin-only]
(writes bench/RESULTS_scale.md). ICT is midpoint-subdivided (trimesh.remesh.subdivide, each face's 4
children kept together, so the 17 parts carry over); each case runs in its own process (peak RSS from
getrusage belongs to it alone): rig with clips (facebones.rig, what `facebones rig` does), then the GLB
bytes. The load average before and after is written next to the figures (a shared 2-core machine).
--fragments also times classify_parts on ICT with 2,000 / 8,000 loose tiny triangles; --skin-only adds
a row per size rigged with clips=False (skeleton and skin: the GLB then has no clips and no limits).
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


def make(level: int, path: Path) -> int:
    import numpy as np
    import trimesh

    from facebones.io import load_mesh

    m = load_mesh(ICT)
    V, parts = m.V, m.parts
    for _ in range(level):
        F = np.concatenate([f for _, f in parts])
        V, F2 = trimesh.remesh.subdivide(V, F)
        out, off = [], 0
        for name, f in parts:
            out.append((name, F2[4 * off : 4 * (off + len(f))]))
            off += len(f)
        parts = out
    np.savez(
        path, V=V, names=np.array([n for n, _ in parts]), **{f"f{i}": f for i, (_, f) in enumerate(parts)}
    )
    return len(V)


def case(path: str, clips: bool = True) -> dict:
    import numpy as np

    import facebones

    d = np.load(path)
    parts = [(str(n), d[f"f{i}"]) for i, n in enumerate(d["names"])]
    V = d["V"]
    del d
    # the API's modules (facebones.rig is imported lazily, to_glb imports the exporter): paid once
    # per process, timed apart from the head's own cost
    ti = time.perf_counter()
    rig = facebones.rig
    import facebones.export  # noqa: F401

    t0 = time.perf_counter()
    r = rig((V, parts), clips=clips)
    t1 = time.perf_counter()
    data = r.to_glb()
    t2 = time.perf_counter()
    return {
        "vertices": len(V),
        "proxy": None if r.proxy is None else len(r.proxy.V),
        **{f"{k}_s": v for k, v in r.timings.items()},
        "import_s": t0 - ti,
        "rig_s": t1 - t0,
        "write_s": t2 - t1,
        "total_s": t2 - t0,
        "glb_mb": len(data) / 2**20,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def fragments(n: int) -> float:
    import numpy as np

    from facebones import topology as tp
    from facebones.io import load_mesh

    m = load_mesh(ICT)
    rng = np.random.default_rng(0)
    c = rng.uniform(m.V.min(0), m.V.max(0), (n, 3))
    tri = (c[:, None] + rng.normal(0, 0.05, (n, 3, 3))).reshape(-1, 3)
    V = np.vstack([m.V, tri])
    F = np.vstack([m.F, len(m.V) + np.arange(3 * n).reshape(-1, 3)])
    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    t = time.perf_counter()
    tp.classify_parts(V, F, size, 1e-6 * size)
    return time.perf_counter() - t


def main():
    if len(sys.argv) > 2 and sys.argv[1] == "--case":
        print(json.dumps(case(sys.argv[2], clips="--skin-only" not in sys.argv)))
        return
    if len(sys.argv) > 2 and sys.argv[1] == "--fragments-case":
        print(json.dumps({"fragments": int(sys.argv[2]), "classify_s": fragments(int(sys.argv[2]))}))
        return
    sizes = [0, 1, 2, 3]
    if "--sizes" in sys.argv:
        sizes = [int(s) for s in sys.argv[sys.argv.index("--sizes") + 1].split(",")]
    load_before = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="fb_scale_") as tmp:
        for level in sizes:
            path = Path(tmp) / f"ict_{level}.npz"
            make(level, path)
            for extra in [[]] + ([["--skin-only"]] if "--skin-only" in sys.argv else []):
                out = subprocess.run(
                    [sys.executable, __file__, "--case", str(path), *extra], capture_output=True, text=True
                )
                if out.returncode:
                    sys.exit(out.stderr)
                rows.append(json.loads(out.stdout.strip().splitlines()[-1]) | {"skin_only": bool(extra)})
                print(rows[-1], flush=True)
    frag = []
    if "--fragments" in sys.argv:
        for n in (2000, 8000):
            out = subprocess.run(
                [sys.executable, __file__, "--fragments-case", str(n)], capture_output=True, text=True
            )
            frag.append(json.loads(out.stdout.strip().splitlines()[-1]))
    load_after = os.getloadavg()
    stages = ["proxy", "frame", "parts", "grouping", "features", "placement", "weights", "carry", "clips"]
    lines = [
        "# Scale: ICT subdivided (bench/bench_scale.py)",
        "",
        f"Load average before {load_before[0]:.2f}, after {load_after[0]:.2f} (2 cores, shared); one run"
        " each"
        + (
            "; a second row per size is the same head with `clips=False` (skeleton and skin; the GLB then"
            " has no clips and no joint limits)."
            if "--skin-only" in sys.argv
            else "."
        ),
        "Rig with clips (`facebones.rig`), then the GLB bytes (`Rig.to_glb`, export.py). Below 60k vertices",
        "the rig is the input's own (bit-identical to before); above, it is solved on a ~28k-vertex proxy.",
        "total = rig + write per head; the API's import (once per process) is its own column, not in total.",
        "",
        "| vertices | proxy | total | peak | import | " + " | ".join(stages) + " | write |",
        "|---|---|---|---|---|" + "---|" * (len(stages) + 1),
    ]
    for r in rows:
        cells = [f"{r.get(s + '_s', 0.0):.2f}" for s in stages]
        if r["skin_only"]:
            cells[stages.index("clips")] = "off"
        lines.append(
            f"| {r['vertices']:,} | {r['proxy'] or '-'} | {r['total_s']:.2f} s | "
            f"{r['peak_mb'] / 1024:.2f} GB | {r.get('import_s', 0.0):.2f} | "
            + " | ".join(cells)
            + f" | {r['write_s']:.2f} |"
        )
    if frag:
        lines += [
            "",
            "classify_parts, ICT + loose tiny triangles: "
            + ", ".join(f"{f['fragments']:,} fragments {f['classify_s']:.2f} s" for f in frag),
        ]
    (HERE / "RESULTS_scale.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
