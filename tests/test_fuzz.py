"""Corrupted files, as many as a fuzzer makes: each one gives exactly one ``facebones: error:`` line
(exit 2, no output file) or a valid rig (exit 0, at most warning lines) — never a Python warning, never
a traceback, never an internal error.

FUZZ_PER_FORMAT corrupted copies of one real head per format (Suzanne, Blender's, written by trimesh as
binary and ASCII PLY, STL and GLB; the OBJ as shipped), seeded, so a failure names a reproducible file.
Most runs give the frame (``--up y --forward -z``, Suzanne's own) and so skip the face detector's
renders; every FULL_EVERY-th run detects the frame too. Runs go through ``tests/fuzzing.run_many``:
forked children of this process, two at a time.
"""

import os
import warnings

import numpy as np
import pytest
from conftest import corpus_file
from fuzzing import corrupt, run_many

from facebones.gltf_read import read_glb

FUZZ_PER_FORMAT = 200
FULL_EVERY = 5
FORMATS = ("obj", "ply", "stl", "glb")
FAST = ["--quiet", "--no-clips", "--bones", "8", "--runs", "2"]


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict:
    import trimesh

    import facebones.api  # noqa: F401  (imported once here, not in each forked child)
    import facebones.pipeline  # noqa: F401
    from facebones.io import load_mesh

    d = tmp_path_factory.mktemp("src")
    src = corpus_file("suzanne/suzanne.obj")
    m = load_mesh(src)
    t = trimesh.Trimesh(m.V, m.F, process=False)
    out = {"obj": src.read_bytes()}
    for ext in ("stl", "glb"):
        t.export(d / f"s.{ext}")
        out[ext] = (d / f"s.{ext}").read_bytes()
    t.export(d / "s.ply")
    t.export(d / "a.ply", encoding="ascii")
    out["ply"] = (d / "s.ply").read_bytes()
    out["ply_ascii"] = (d / "a.ply").read_bytes()
    return out


def _check(rc: int, text: str, path: str, out: str) -> str | None:
    """What is wrong with one run, or None."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if "Traceback" in text or "Warning:" in text or "warnings.warn" in text:
        return "a traceback or a Python warning"
    if rc == 2:
        if len(lines) != 1 or not lines[0].startswith("facebones: error: "):
            return f"{len(lines)} lines, not one error line"
        if path not in lines[0]:
            return "the error does not name the file"
        if "internal error" in lines[0]:
            return "an internal error"
        if os.path.exists(out):
            return "an output after an error"
        return None
    if rc == 0:
        if not all(ln.startswith("facebones: warning: ") for ln in lines):
            return "a line that is not a warning"
        try:
            glb = read_glb(open(out, "rb").read())
        except Exception as exc:  # noqa: BLE001
            return f"an unreadable output ({exc})"
        W = np.asarray(glb["weights"])
        if not (np.isfinite(W).all() and np.allclose(W.sum(1), 1, atol=1e-3) and (W >= 0).all()):
            return "an output whose weights are not a partition of unity"
        return None
    return f"exit status {rc}"


@pytest.mark.parametrize("fmt", FORMATS)
def test_corrupted_files_get_one_line_or_a_rig(tmp_path, sources, fmt):
    argvs, paths = [], []
    for seed in range(FUZZ_PER_FORMAT):
        rng = np.random.default_rng([FORMATS.index(fmt), seed])
        base = sources["ply_ascii"] if fmt == "ply" and seed % 2 else sources[fmt]
        data = corrupt(base, rng, text=fmt == "obj" or (fmt == "ply" and seed % 2 == 1))
        p = tmp_path / f"c{seed}.{fmt}"
        p.write_bytes(data)
        out = tmp_path / f"c{seed}_rig.glb"
        frame = [] if seed % FULL_EVERY == 0 else ["--up", "y", "--forward=-z"]
        argvs.append(["rig", str(p), "-o", str(out), *FAST, *frame])
        paths.append((str(p), str(out)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        results = run_many(argvs, jobs=2)
    bad = []
    outcomes = {0: 0, 2: 0}
    for (rc, text), (p, out) in zip(results, paths, strict=True):
        outcomes[rc] = outcomes.get(rc, 0) + 1
        why = _check(rc, text, p, out)
        if why:
            bad.append(f"{os.path.basename(p)}: {why}: {text.strip()[-300:]!r}")
    assert not bad, f"{len(bad)} of {FUZZ_PER_FORMAT}:\n" + "\n".join(bad[:10])
    # the corruptions reach both outcomes: files the reader refuses and files that still rig
    assert outcomes[2] >= FUZZ_PER_FORMAT // 10, outcomes
