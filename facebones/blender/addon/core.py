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
import re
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


def _run_cli(cmd: list[str], args: list[str], what: str) -> None:
    """Run ``cmd + args`` (a facebones command) in a clean environment; raise :class:`RigError` with
    facebones' own one-line error when it fails. ``what`` names the step in time-out messages."""
    try:
        proc = subprocess.run(
            [*cmd, *args],
            capture_output=True,
            text=True,
            timeout=RIG_TIMEOUT_S,
            env=_clean_env(),
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise RigError(f"facebones: error: {what} did not finish within {RIG_TIMEOUT_S} s") from None
    except OSError as exc:
        raise RigError(f"facebones: error: cannot run {cmd[0]} ({exc.strerror}); {NEEDS_FACEBONES}") from None
    if proc.returncode != 0:
        if "No module named facebones" in proc.stderr:
            raise RigError(f"facebones: error: {cmd[0]} has no facebones package; {NEEDS_FACEBONES}")
        raise RigError(error_line(proc.stderr, proc.stdout))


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
    """Run ``facebones rig OBJ -o GLB --visemes``; raise :class:`RigError` with facebones' own error line.

    ``axes`` = (up, forward) such as ("y", "z") overrides facebones' orientation detection;
    ``bones`` > 0 asks for that many facial bones instead of ``density``; ``where`` (the object's
    name) replaces the temporary OBJ's path in messages. The rig carries the 15 viseme poses
    (``--visemes``), which :func:`run_speak` needs.
    """
    size = ["--bones", str(int(bones))] if bones and bones > 0 else ["--density", density]
    args = ["rig", obj_path, "-o", glb_path, "--quiet", "--visemes", *size, "--seed", str(int(seed))]
    if axes:
        args += ["--up", axes[0], "--forward", axes[1]]
    try:
        _run_cli(cmd, args, "the rig")
    except RigError as exc:
        msg = str(exc)
        if where:
            msg = msg.replace(obj_path, where).replace("use --bones", "set Bones")
        raise RigError(msg) from None
    if not os.path.isfile(glb_path):
        raise RigError("facebones: error: the rig wrote no GLB")


def run_speak(
    cmd: list[str], glb_path: str, audio_path: str, out_path: str, text: str | None = None, fps=None
) -> None:
    """Run ``facebones speak GLB AUDIO -o OUT [--text TEXT] [--fps FPS]``: the rig with a lip-sync
    clip (``speech``) appended. Raises :class:`RigError` with facebones' own error line (a missing
    or unreadable recording, a rig without visemes).

    ``fps`` samples the clip at the scene's frame rate, so every key lands on a frame.
    """
    args = ["speak", glb_path, audio_path, "-o", out_path, "--quiet"]
    if text and text.strip():
        args += ["--text", text.strip()]
    if fps:
        args += ["--fps", f"{float(fps):.9g}"]
    _run_cli(cmd, args, "the lip-sync")
    if not os.path.isfile(out_path):
        raise RigError("facebones: error: the lip-sync wrote no GLB")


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


def clip_start(glb_path: str, name: str) -> float:
    """Time (s) of the first key of animation ``name`` in a GLB (0 for facebones' clips)."""
    doc, blob = _read_glb(glb_path)
    for anim in doc.get("animations") or []:
        if anim.get("name") == name and anim.get("samplers"):
            return float(min(_accessor(doc, blob, smp["input"]).min() for smp in anim["samplers"]))
    raise RigError(f"facebones: error: {glb_path} has no clip {name!r}")


# ----------------------------------------------------------------------------- controls and limits
# (issue 13) What the add-on puts on the armature besides bones and clips, read from the GLB alone:
# the joint limits (joint nodes' extras.limits, schema in facebones.limits) and one control per
# single-peak clip (rest → apex → hold → rest: the emotions, blink, jaw_open, AU01 … AU45, custom
# clips), per bilateral AU side (AU12_L / AU12_R, mirror images that add up to AU12) and per ARKit
# shape and per viseme when the extras have the poses (facebones.arkit, facebones.visemes). A
# control's pose is the clip's apex, the very key the clip plays, so a control at 1 is the clip's apex.

CONTROL_EPS = 1e-9
_AU_CLIP = re.compile(r"^AU\d\d$")


def _quat_xyzw_from_rotvec(rv: np.ndarray) -> np.ndarray:
    rv = np.asarray(rv, np.float64).reshape(-1, 3)
    ang = np.linalg.norm(rv, axis=1)
    half = 0.5 * ang
    s = np.where(ang > 1e-12, np.sin(half) / np.maximum(ang, 1e-300), 0.5)
    return np.concatenate([rv * s[:, None], np.cos(half)[:, None]], axis=1)


def read_rig_controls(glb_path: str) -> dict:
    """Limits, rest translations and controls of a facebones GLB (no bpy needed).

    Returns ``{"joints": [names], "rest": {joint: (3,) local rest translation}, "limits": {joint: entry}
    (empty without), "controls": [(name, {joint: (quat xyzw (4,), translation offset (3,))}), ...]}``,
    the offsets from the rest translation, every joint that moves.
    """
    doc, blob = _read_glb(glb_path)
    nodes = doc.get("nodes") or []
    skin = (doc.get("skins") or [{}])[0]
    jnodes = list(skin.get("joints") or [])
    names = [nodes[n].get("name", f"joint{n}") for n in jnodes]
    rest = {
        names[i]: np.asarray(nodes[n].get("translation", [0.0, 0.0, 0.0]), np.float64)
        for i, n in enumerate(jnodes)
    }
    limits = {}
    for i, n in enumerate(jnodes):
        e = (nodes[n].get("extras") or {}).get("limits")
        if e is not None:
            limits[names[i]] = e
    node_joint = {n: names[i] for i, n in enumerate(jnodes)}
    controls = []
    for anim in doc.get("animations") or []:
        pose: dict = {}
        single = True
        for ch in anim.get("channels", []):
            joint = node_joint.get(ch["target"].get("node"))
            path = ch["target"].get("path")
            if joint is None or path not in ("rotation", "translation"):
                continue
            smp = anim["samplers"][ch["sampler"]]
            t = _accessor(doc, blob, smp["input"]).reshape(-1)
            v = _accessor(doc, blob, smp["output"]).astype(np.float64)
            if len(t) != 4 or not (np.allclose(v[0], v[3], atol=1e-7) and np.allclose(v[1], v[2], atol=1e-7)):
                single = False
                break
            q, d = pose.get(joint, (np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3)))
            if path == "rotation":
                q = v[1] / np.linalg.norm(v[1])
                if q[3] < 0:
                    q = -q
            else:
                d = v[1] - v[0]
            pose[joint] = (q, d)
        if not single:
            continue
        pose = {
            j: (q, d)
            for j, (q, d) in pose.items()
            if np.abs(q[:3]).max() > CONTROL_EPS or np.abs(d).max() > CONTROL_EPS
        }
        if not pose:
            continue
        name = anim.get("name", f"animation{len(controls)}")
        controls.append((name, pose))
        if _AU_CLIP.match(name) and any(j.endswith("_L") for j in pose):
            for side, other in (("L", "R"), ("R", "L")):
                half = {}
                for j, (q, d) in pose.items():
                    if j.endswith("_" + other):
                        continue
                    if j.endswith("_" + side):
                        half[j] = (q, d)
                    else:  # a mid-line joint: half the turn and half the offset from each side
                        half[j] = (_quat_xyzw_from_rotvec(0.5 * _rotvec(q))[0], 0.5 * d)
                controls.append((f"{name}_{side}", half))
    meta = ((doc.get("scenes") or [{}])[doc.get("scene", 0)].get("extras") or {}).get("facebones") or {}
    for ark in (meta.get("arkit"), meta.get("visemes")):  # the same schema (facebones.arkit.ArkitPoses)
        if not ark:
            continue
        idx = list(ark.get("joints") or [])
        rv = np.asarray(ark.get("rotvec") or np.zeros((len(ark["names"]), 0, 3)), np.float64)
        off = np.asarray(ark.get("offset") or np.zeros((len(ark["names"]), 0, 3)), np.float64)
        for k, shape in enumerate(ark["names"]):
            pose = {}
            for c, joint in enumerate(idx):
                if np.abs(rv[k, c]).max() > CONTROL_EPS or np.abs(off[k, c]).max() > CONTROL_EPS:
                    pose[joint] = (_quat_xyzw_from_rotvec(rv[k, c])[0], off[k, c].copy())
            if pose:
                controls.append((shape, pose))
    return {"joints": names, "rest": rest, "limits": limits, "controls": controls}


def _rotvec(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    s = np.linalg.norm(q[:3])
    if s < 1e-15:
        return np.zeros(3)
    return q[:3] / s * 2.0 * np.arctan2(s, q[3])


def control_keys(q: np.ndarray, d: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` + 1 keys of a control from rest (0) to its pose (1): rotations along the rotation
    vector (``exp(u · log q)``, so the half-way key is the half turn), offsets linear. Returns quats
    (n + 1, 4) in Blender's (w, x, y, z) order and offsets (n + 1, 3)."""
    u = np.linspace(0.0, 1.0, n + 1)
    Q = _quat_xyzw_from_rotvec(u[:, None] * _rotvec(q)[None])
    return Q[:, [3, 0, 1, 2]], u[:, None] * np.asarray(d, np.float64)[None]
