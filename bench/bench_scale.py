"""Scale (issue 12): wall and peak RSS per stage for ICT subdivided to 27k, 106k, 429k and 1.69M vertices.

Run: nice -n 5 .venv/bin/python bench/bench_scale.py [--sizes 0,1,2,3] [--fragments] [--skin-only]
(writes bench/RESULTS_scale.md). --read [--sections 9] (issue 19) instead writes ICT split 9 x 9
(2.12M vertices) as OBJs (and the v + f one as binary PLY and STL), times load_mesh against NumPy's
parse of the same numbers (np.frombuffer of the binary payloads) and `facebones rig` end to end (wall,
peak RSS, per stage), and puts that section at the end of RESULTS_scale.md (the rows above kept).
ICT is midpoint-subdivided (trimesh.remesh.subdivide, each face's 4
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


def nsect(X, T, n):
    """Split every triangle of T into n*n (edges cut into n equal pieces); X linear on the lattice."""
    import numpy as np

    m = len(T)
    e = np.stack([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]], axis=1)  # (m, 3, 2)
    lo, hi = e.min(2), e.max(2)
    ue, einv = np.unique((lo * len(X) + hi).ravel(), return_inverse=True)
    einv = einv.reshape(m, 3)
    elo, ehi = ue // len(X), ue % len(X)
    w = np.arange(1, n) / n
    edge_pts = X[elo][:, None] + (X[ehi] - X[elo])[:, None] * w[None, :, None]  # (E, n-1, d)
    lat = [(i, j) for j in range(n + 1) for i in range(n + 1 - j)]
    pos = {p: k for k, p in enumerate(lat)}
    L = len(lat)
    interior = [(i, j) for (i, j) in lat if i > 0 and j > 0 and i + j < n]
    nE, nI = len(ue), len(interior)
    base_e, base_i = len(X), len(X) + nE * (n - 1)
    table = np.empty((m, L), np.int64)
    A, B, C = T[:, 0], T[:, 1], T[:, 2]
    ii = 0
    for k, (i, j) in enumerate(lat):
        if (i, j) == (0, 0):
            table[:, k] = A
        elif (i, j) == (n, 0):
            table[:, k] = B
        elif (i, j) == (0, n):
            table[:, k] = C
        elif j == 0:  # A -> B, step i
            fwd = A < B
            s = np.where(fwd, i, n - i) - 1
            table[:, k] = base_e + einv[:, 0] * (n - 1) + s
        elif i + j == n:  # B -> C, step j
            fwd = B < C
            s = np.where(fwd, j, n - j) - 1
            table[:, k] = base_e + einv[:, 1] * (n - 1) + s
        elif i == 0:  # C -> A, step n - j
            fwd = C < A
            s = np.where(fwd, n - j, j) - 1
            table[:, k] = base_e + einv[:, 2] * (n - 1) + s
        else:
            table[:, k] = base_i + np.arange(m) * nI + ii
            ii += 1
    bary = np.array([[(n - i - j) / n, i / n, j / n] for (i, j) in interior]).reshape(
        -1, 3
    )  # weights of A, B, C
    int_pts = np.einsum("kc,mcd->mkd", bary, X[T]).reshape(-1, X.shape[1])
    Xn = np.concatenate([X, edge_pts.reshape(-1, X.shape[1]), int_pts])
    sub = []
    for j in range(n):
        for i in range(n - j):
            sub.append((pos[i, j], pos[i + 1, j], pos[i, j + 1]))
            if i + j <= n - 2:
                sub.append((pos[i + 1, j], pos[i + 1, j + 1], pos[i, j + 1]))
    Tn = table[:, np.array(sub)].reshape(-1, 3)
    return Xn, Tn


def vertex_normals(V, F):
    import numpy as np

    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V)
    for c in range(3):
        for k in range(3):
            N[:, k] += np.bincount(F[:, c], fn[:, k], minlength=len(V))
    L = np.linalg.norm(N, axis=1)
    N[L > 0] /= L[L > 0, None]
    return N


def write_rows(fh, fmt, arr, chunk=200_000):
    for s in range(0, len(arr), chunk):
        a = arr[s : s + chunk]
        fh.write(((fmt + "\n") * len(a) % tuple(a.ravel().tolist())).encode())


def big_obj(path: Path, n: int, full: bool) -> int:
    """ICT with every triangle split into n x n, written as an OBJ; returns its vertex count.

    ``full``: v, vt (ICT's UVs, split the same way, seams kept), vn (area-weighted vertex normals)
    and ``f v/vt/vn`` lines; else v and ``f v v v`` lines only (a scan as the issue's 174 MB file).
    n = 9 gives 2,119,679 vertices (161 MB / 448 MB); n = 8 the 1,675,289 of three midpoint steps.
    """
    import numpy as np

    from facebones.io import load_mesh

    m = load_mesh(ICT)
    a = m.assets
    sizes = [len(f) for _, f in m.parts]
    F = np.concatenate([f for _, f in m.parts])
    Fuv = np.concatenate(a.faces)
    V, Fn = nsect(m.V, F, n)
    uv = a.uv0.copy()
    uv[:, 1] = 1.0 - uv[:, 1]
    UV, Fuvn = nsect(uv, Fuv, n)
    N = vertex_normals(V, Fn)
    with open(path, "wb") as fh:
        fh.write(b"# ICT-FaceKit neutral head, every triangle split into %d x %d (bench_scale.py)\n" % (n, n))
        if full:
            fh.write(b"mtllib ICTFaceModelMaterial.mtl\n")
        write_rows(fh, "v %.6g %.6g %.6g", V)
        if full:
            write_rows(fh, "vt %.6g %.6g", UV)
            write_rows(fh, "vn %.4f %.4f %.4f", N)
        off = 0
        for (name, _), k in zip(m.parts, sizes, strict=True):
            sl = slice(off * n * n, (off + k) * n * n)
            off += k
            fh.write(f"g {name}\nusemtl {name}\n".encode())
            if full:
                c = np.stack([Fn[sl] + 1, Fuvn[sl] + 1, Fn[sl] + 1], axis=2).reshape(-1, 9)
                write_rows(fh, "f %d/%d/%d %d/%d/%d %d/%d/%d", c)
            else:
                write_rows(fh, "f %d %d %d", Fn[sl] + 1)
    return len(V)


#: Figures of the reader before issue 19 (no longer in the tree), kept next to the new ones.
BEFORE_19 = (
    "Before issue 19 (io.py of 0a6a647, the same v + f file, /usr/bin/time -v by hand, load average"
    " 3-6): load_mesh 25.4 s and 3.01 GB peak (v/vt/vn: 68.0 s, 4.39 GB); `facebones rig` 40.7 s, 3.06 GB."
)


def read_case(path: str) -> dict:
    """load_mesh on one file (own process: its peak RSS), and the line reader on the same bytes."""
    import numpy as np

    from facebones import io

    t0 = time.perf_counter()
    m = io.load_mesh(path)
    t1 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    del m
    raw = Path(path).read_bytes()
    t2 = time.perf_counter()
    text = raw.decode("utf-8")
    lines = list(map(str.strip, text.splitlines()))
    del text
    scan = io._scan_obj_fast(lines)  # issue 10's reader (the fallback now)
    io._obj_assets(scan, Path(path).parent, path)
    t3 = time.perf_counter()
    del lines, scan
    # the floor: NumPy parsing the file's numbers, given them already split out of the lines
    floats, ints = [], []
    for line in raw.split(b"\n"):
        if line[:2] in (b"v ", b"vt", b"vn"):
            floats.append(line.split(b" ", 1)[1])
        elif line[:2] == b"f ":
            ints.append(line[2:].replace(b"/", b" "))
    del raw
    ftext, itext = b" ".join(floats), b" ".join(ints)
    del floats, ints
    best = {}
    for name, fn in (
        ("fromstring", lambda: (np.fromstring(ftext, sep=" "), np.fromstring(itext, np.int64, sep=" "))),
        ("split+array", lambda: (np.array(ftext.split(), float), np.array(itext.split(), np.int64))),
    ):
        t = time.perf_counter()
        fn()
        best[name] = time.perf_counter() - t
    return {
        "read_s": t1 - t0,
        "read_peak_mb": peak,
        "line_reader_s": t3 - t2,
        "floor_s": min(best.values()),
        "floor_how": min(best, key=best.get),
        "floor_all": best,
        "numbers": len(ftext.split()) + len(itext.split()),
    }


def binary_case(path: str) -> dict:
    """load_mesh on a binary PLY / STL (own process; trimesh imported first, its import timed apart),
    against the NumPy floor: np.frombuffer of the payload, converted to the Mesh's float64 / int64."""
    import numpy as np

    t = time.perf_counter()
    import trimesh  # noqa: F401

    from facebones import io

    t0 = time.perf_counter()
    m = io.load_mesh(path)
    t1 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    n_v, n_f = len(m.V), len(m.F)
    del m
    raw = Path(path).read_bytes()
    t2 = time.perf_counter()
    if path.endswith(".ply"):  # trimesh's writer: float x y z, then "list uchar int" faces
        end = raw.index(b"end_header\n") + len(b"end_header\n")
        head = raw[:end].decode("ascii").split()
        nv, nf = (int(head[i + 2]) for i, w in enumerate(head) if w == "element")
        V = np.frombuffer(raw, "<f4", 3 * nv, end).reshape(-1, 3).astype(np.float64)
        F = np.frombuffer(raw, np.dtype([("k", "u1"), ("i", "<i4", 3)]), nf, end + 12 * nv)["i"].astype(
            np.int64
        )
    else:  # binary STL: 50-byte records, three corners each (trimesh with process=False merges none)
        nf = int(np.frombuffer(raw, "<u4", 1, 80)[0])
        rec = np.frombuffer(raw, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), nf, 84)
        V = rec["v"].reshape(-1, 3).astype(np.float64)
        F = np.arange(len(V), dtype=np.int64).reshape(-1, 3)
    t3 = time.perf_counter()
    assert (len(V), len(F)) == (n_v, n_f)
    return {
        "read_s": t1 - t0,
        "import_s": t0 - t,
        "floor_s": t3 - t2,
        "read_peak_mb": peak,
        "vertices_read": n_v,
    }


def _sub(args: list) -> dict:
    out = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True)
    if out.returncode:
        sys.exit(out.stderr)
    return json.loads(out.stdout.strip().splitlines()[-1])


def read_mode():
    """Issue 19: read time of big OBJs against NumPy's parse of their numbers, and the CLI end to end."""
    n = int(sys.argv[sys.argv.index("--sections") + 1]) if "--sections" in sys.argv else 9
    rows, binary = [], []
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="fb_read_") as tmp:
        for full in (False, True):
            path = Path(tmp) / f"ict_x{n}{'_full' if full else ''}.obj"
            verts = big_obj(path, n, full)
            out = subprocess.run(
                [sys.executable, __file__, "--read-case", str(path)], capture_output=True, text=True
            )
            if out.returncode:
                sys.exit(out.stderr)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            row |= {"vertices": verts, "mb": path.stat().st_size / 1e6, "full": full}
            rep = Path(tmp) / "rep.json"
            t = time.perf_counter()
            cli = subprocess.run(
                [
                    "/usr/bin/time",
                    "-v",
                    str(Path(sys.executable).parent / "facebones"),
                    "rig",
                    str(path),
                    "-o",
                    str(Path(tmp) / "out.glb"),
                    "--quiet",
                    "--report",
                    str(rep),
                ],
                capture_output=True,
                text=True,
            )
            row["e2e_s"] = time.perf_counter() - t
            if cli.returncode:
                sys.exit(cli.stderr)
            rss = [ln for ln in cli.stderr.splitlines() if "Maximum resident set size" in ln]
            row["e2e_peak_mb"] = int(rss[0].split(":")[1]) / 1024.0
            row["stages"] = json.loads(rep.read_text())["timings_s"]
            rows.append(row)
            print(row, flush=True)
            if not full:  # the same head as binary PLY and STL, written by trimesh
                import trimesh

                from facebones.io import load_mesh

                m = load_mesh(path)
                tm = trimesh.Trimesh(m.V, m.F, process=False)
                del m
                for ext in (".ply", ".stl"):
                    bpath = Path(tmp) / f"ict_x{n}{ext}"
                    tm.export(bpath)
                    brow = _sub(["--binary-case", str(bpath)])
                    brow |= {"vertices": verts, "mb": bpath.stat().st_size / 1e6, "ext": ext}
                    binary.append(brow)
                    print(brow, flush=True)
                    bpath.unlink()
                del tm
            path.unlink()
    load_after = os.getloadavg()
    sec = [
        "## Reading at disk speed (issue 19): `bench/bench_scale.py --read`",
        "",
        f"ICT with every triangle split into {n} x {n} (`big_obj`), written as OBJ: v + `f v v v` (a scan,",
        "as the issue's 174 MB file) and the same head with vt, vn and `f v/vt/vn`. Load average (1 min)",
        f"before {load_before[0]:.2f}, after {load_after[0]:.2f} (2 cores, shared with other jobs: one run"
        " each, not best of).",
        "read = `facebones.io.load_mesh` (file to Mesh with assets, own process); floor = the fastest NumPy",
        "parse of the file's numbers already split out of their lines (np.fromstring on the floats and on",
        "the indices, or np.array of bytes.split()); line reader = issue 10's reader on the same bytes (the",
        "fallback now). End to end = `facebones rig X.obj -o out.glb --quiet` under /usr/bin/time -v.",
        "",
        "| file | vertices | MB | read | floor | read / floor | line reader | read peak | end to end"
        " | e2e peak |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        sec.append(
            f"| {'v/vt/vn' if r['full'] else 'v + f'} | {r['vertices']:,} | {r['mb']:.0f} | "
            f"{r['read_s']:.2f} s | "
            f"{r['floor_s']:.2f} s ({r['floor_how']}) | {r['read_s'] / r['floor_s']:.2f} | "
            f"{r['line_reader_s']:.2f} s | {r['read_peak_mb'] / 1024:.2f} GB | {r['e2e_s']:.2f} s | "
            f"{r['e2e_peak_mb'] / 1024:.2f} GB |"
        )
    sec += [
        "",
        "Binary PLY and STL of the v + f head (written by trimesh; load_mesh reads them through trimesh,"
        " `_load_trimesh`). read = load_mesh with trimesh already imported (its import, paid once per"
        " process, apart); floor = np.frombuffer of the payload converted to the Mesh's float64 / int64."
        " STL stores three corners per triangle and trimesh merges none (process=False), so its Mesh has"
        " 3 x triangles vertices.",
        "",
        "| file | head vertices | MB | vertices read | read | floor | read / floor | trimesh import"
        " | read peak |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for b in binary:
        sec.append(
            f"| {b['ext'][1:].upper()} binary | {b['vertices']:,} | {b['mb']:.0f} | {b['vertices_read']:,} | "
            f"{b['read_s']:.2f} s | {b['floor_s']:.2f} s | {b['read_s'] / b['floor_s']:.2f} | "
            f"{b['import_s']:.2f} s | {b['read_peak_mb'] / 1024:.2f} GB |"
        )
    sec += [
        "",
        BEFORE_19,
        "",
        "Stages of the end-to-end runs (s, the rig report's `timings_s`; other = wall"
        " minus the stages: imports, the GLB bytes and their write, the report):",
        "",
    ]
    names = list(rows[0]["stages"])
    sec += ["| file | " + " | ".join(names) + " | other |", "|---|" + "---|" * (len(names) + 1)]
    for r in rows:
        other = r["e2e_s"] - sum(r["stages"].values())
        sec.append(
            f"| {'v/vt/vn' if r['full'] else 'v + f'} | "
            + " | ".join(f"{r['stages'][k]:.2f}" for k in names)
            + f" | {other:.2f} |"
        )
    scan = rows[0]
    ratio = scan["read_s"] / scan["floor_s"]
    verdict = [
        f"read within 2x of the floor: {'met' if ratio <= 2 else 'NOT met'} ({ratio:.2f}x"
        + ("" if ratio <= 2 else f", {scan['read_s'] - 2 * scan['floor_s']:.2f} s over 2x")
        + ")",
        f"`facebones rig` <= 15 s: {'met' if scan['e2e_s'] <= 15 else 'NOT met'} ({scan['e2e_s']:.1f} s"
        + ("" if scan["e2e_s"] <= 15 else f", {scan['e2e_s'] - 15:.1f} s over")
        + ")",
        f"peak <= 2.5 GB: {'met' if scan['e2e_peak_mb'] <= 2.5 * 1024 else 'NOT met'}"
        f" ({scan['e2e_peak_mb'] / 1024:.2f} GB)",
    ]
    sec += [
        "",
        f"Targets of issue 19 on the v + f head ({scan['vertices']:,} vertices, {scan['mb']:.0f} MB;"
        f" load average before {load_before[0]:.2f}, after {load_after[0]:.2f}): " + "; ".join(verdict) + ".",
    ]
    res = HERE / "RESULTS_scale.md"
    old = res.read_text() if res.exists() else ""
    keep = old.split("## Reading at disk speed")[0].rstrip()
    res.write_text(keep + "\n\n" + "\n".join(sec) + "\n")
    print("\n".join(sec))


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
    if len(sys.argv) > 2 and sys.argv[1] == "--binary-case":
        print(json.dumps(binary_case(sys.argv[2])))
        return
    if len(sys.argv) > 2 and sys.argv[1] == "--read-case":
        print(json.dumps(read_case(sys.argv[2])))
        return
    if "--read" in sys.argv:
        read_mode()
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
    res = HERE / "RESULTS_scale.md"
    tail = res.read_text().split("## Reading at disk speed", 1) if res.exists() else [""]
    keep = "\n\n## Reading at disk speed" + tail[1] if len(tail) > 1 else ""
    res.write_text("\n".join(lines) + "\n" + keep)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
