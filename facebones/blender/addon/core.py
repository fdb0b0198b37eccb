"""The add-on's Blender-free half: find facebones, write the OBJ, run the rig, read the GLB skin.

Nothing here imports ``bpy``; it needs only the standard library and numpy (which Blender ships).
facebones itself runs in a subprocess, in whichever Python has it installed (see
:func:`facebones_command`), so its dependencies (scipy, scikit-learn, trimesh, …) never have to
be installed into Blender's own Python.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import struct
import subprocess
import sys

import numpy as np

RIG_TIMEOUT_S = 900
NEEDS_FACEBONES = (
    "Rig face needs facebones: install it in a Python (pip install facebones, or scripts/setup.sh in the "
    "facebones repo) and set that Python in Preferences > Add-ons > facebones rig, or set FACEBONES_PYTHON"
)


class RigError(Exception):
    """A one-line message for the user (shown by the operator with ``report({'ERROR'}, ...)``)."""


def facebones_command(python: str = "") -> list[str]:
    """The command that runs the facebones CLI.

    In order: ``python`` (the add-on preference), ``$FACEBONES_PYTHON``, Blender's own Python if
    facebones is importable there, a ``facebones`` executable on PATH.
    """
    env = os.environ.get("FACEBONES_PYTHON", "")
    for cand, what in ((python, "the add-on's facebones Python"), (env, "FACEBONES_PYTHON")):
        if cand:
            cand = os.path.expanduser(cand)
            if not (os.path.isfile(cand) and os.access(cand, os.X_OK)):
                raise RigError(
                    f"facebones: error: {what} {cand} is not an executable file; {NEEDS_FACEBONES}"
                )
            return [cand, "-m", "facebones.cli"]
    if importlib.util.find_spec("facebones") is not None and os.path.isfile(sys.executable):
        return [sys.executable, "-m", "facebones.cli"]
    exe = shutil.which("facebones")
    if exe:
        return [exe]
    raise RigError(f"facebones: error: {NEEDS_FACEBONES}")


def write_obj(path: str, V: np.ndarray, loop_totals, loop_verts, part_of_face=None, part_names=()) -> None:
    """Write vertices (all of them, in order) and polygons as OBJ; ``g`` lines per part if several.

    ``loop_totals`` (f,) and ``loop_verts`` (sum of loop_totals,) describe the polygons as
    Blender stores them; ``part_of_face`` (f,) indexes ``part_names``.
    """
    V = np.asarray(V, np.float64).reshape(-1, 3)
    totals = np.asarray(loop_totals, np.int64)
    verts = np.asarray(loop_verts, np.int64) + 1
    starts = np.concatenate([[0], np.cumsum(totals)[:-1]]) if len(totals) else np.zeros(0, np.int64)
    lines = ["# written by the facebones Blender add-on"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in V]
    if part_of_face is None or len(set(part_names)) <= 1:
        groups = [(None, np.arange(len(totals)))]
    else:
        pf = np.asarray(part_of_face, np.int64)
        groups = [(part_names[k], np.flatnonzero(pf == k)) for k in range(len(part_names))]
    for name, faces in groups:
        if len(faces) == 0:
            continue
        if name is not None:
            lines.append(f"g {name}")
        for f in faces:
            s = starts[f]
            lines.append("f " + " ".join(map(str, verts[s : s + totals[f]])))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


def _clean_env() -> dict:
    env = dict(os.environ)
    for k in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV"):
        env.pop(k, None)
    return env


def error_line(stderr: str, stdout: str = "") -> str:
    """The facebones one-line error out of a failed run's output."""
    lines = [ln.strip() for ln in (stderr + "\n" + stdout).splitlines() if ln.strip()]
    for ln in reversed(lines):
        if ln.startswith("facebones: "):
            return ln
    return ("facebones: error: " + lines[-1]) if lines else "facebones: error: the rig failed with no message"


def run_rig(
    cmd: list[str],
    obj_path: str,
    glb_path: str,
    density: str,
    seed: int,
    axes=None,
    bones: int = 0,
    where: str | None = None,
) -> None:
    """Run ``facebones rig OBJ -o GLB``; raise :class:`RigError` with facebones' own error line.

    ``axes`` = (up, forward) such as ("y", "z") overrides facebones' orientation detection;
    ``bones`` > 0 asks for that many facial bones instead of ``density``; ``where`` (the object's
    name) replaces the temporary OBJ's path in messages.
    """
    size = ["--bones", str(int(bones))] if bones and bones > 0 else ["--density", density]
    args = [*cmd, "rig", obj_path, "-o", glb_path, "--quiet", *size, "--seed", str(int(seed))]
    if axes:
        args += ["--up", axes[0], "--forward", axes[1]]
    try:
        proc = subprocess.run(
            args,
            capture_output=True,
            text=True,
            timeout=RIG_TIMEOUT_S,
            env=_clean_env(),
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise RigError(f"facebones: error: the rig did not finish within {RIG_TIMEOUT_S} s") from None
    except OSError as exc:
        raise RigError(f"facebones: error: cannot run {cmd[0]} ({exc.strerror}); {NEEDS_FACEBONES}") from None
    if proc.returncode != 0:
        msg = error_line(proc.stderr, proc.stdout)
        if "No module named facebones" in proc.stderr:
            msg = f"facebones: error: {cmd[0]} has no facebones package; {NEEDS_FACEBONES}"
        if where:
            msg = msg.replace(obj_path, where).replace("use --bones", "set Bones")
        raise RigError(msg)
    if not os.path.isfile(glb_path):
        raise RigError("facebones: error: the rig wrote no GLB")


_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _read_glb(path: str) -> tuple[dict, bytes]:
    with open(path, "rb") as fh:
        data = fh.read()
    if len(data) < 20 or data[:4] != b"glTF":
        raise RigError(f"facebones: error: {path} is not a GLB file")
    off, doc, blob = 12, None, b""
    while off + 8 <= len(data):
        n, kind = struct.unpack_from("<I4s", data, off)
        chunk = data[off + 8 : off + 8 + n]
        if kind == b"JSON":
            doc = json.loads(chunk.decode("utf-8"))
        elif kind == b"BIN\x00":
            blob = chunk
        off += 8 + n
    if doc is None:
        raise RigError(f"facebones: error: {path} has no JSON chunk")
    return doc, blob


def _accessor(doc: dict, blob: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    dt = np.dtype(_DTYPES[acc["componentType"]])
    nc = _NCOMP[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride") or dt.itemsize * nc
    count = acc["count"]
    out = np.ndarray(
        shape=(count, nc), dtype=dt, buffer=blob, offset=start, strides=(stride, dt.itemsize)
    ).copy()
    if acc.get("normalized") and dt.kind == "u":
        out = out.astype(np.float32) / np.iinfo(dt).max
    return out


def read_skin(glb_path: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Joint names (skin order), joints (n, 4) and weights (n, 4) of a facebones GLB, in input vertex order.

    facebones writes one vertex array shared by every primitive, in the input's order, so row i
    is vertex i of the OBJ the add-on wrote.
    """
    doc, blob = _read_glb(glb_path)
    skins = doc.get("skins") or []
    if len(skins) != 1:
        raise RigError(f"facebones: error: {glb_path} has {len(skins)} skins, expected 1")
    names = [doc["nodes"][j].get("name", f"joint{j}") for j in skins[0]["joints"]]
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    joints = _accessor(doc, blob, attrs["JOINTS_0"]).astype(np.int64)
    weights = _accessor(doc, blob, attrs["WEIGHTS_0"]).astype(np.float64)
    return names, joints, weights


def read_clip_names(glb_path: str) -> list[str]:
    """Names of the GLB's animations (the clips)."""
    doc, _ = _read_glb(glb_path)
    return [a.get("name", f"animation{i}") for i, a in enumerate(doc.get("animations") or [])]
