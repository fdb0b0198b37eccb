"""Helpers for the tests that play a character's body clip and face clip together.

``tests/test_viewer.py`` (three.js in Chromium) and ``tests/test_blender.py`` (Blender's NLA) rig the
CC0 robot of the corpus (``robot-expressive/RobotExpressive.glb``: rigid body parts under their
bones, 14 body animations) with :func:`facebones.rig` and check that its ``Dance`` and the face clip
``surprise`` play at the same time. The expected local transforms come from the GLB itself, read
and interpolated here (glTF ``LINEAR``: lerp, quaternions by slerp; ``STEP``), independently of
three.js and Blender. This module holds no tests.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
from conftest import corpus_file

import facebones

#: The character, the body clip and the face clip played together.
ROBOT = "robot-expressive/RobotExpressive.glb"
BODY_CLIP = "Dance"
FACE_CLIP = "surprise"
#: A body bone that Dance turns (an arm: Dance swings it far from rest).
BODY_BONE = "UpperArm.L"
#: Prefix of every bone facebones adds to a character (facebones/character.py BONE_PREFIX).
FACE_PREFIX = "facebones_"

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_FLOAT = 5126
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_PATHS = {"rotation": 4, "translation": 3, "scale": 3}


def rig_robot(folder: Path) -> Path:
    """The corpus robot rigged by :func:`facebones.rig`, saved as ``folder/robot.glb``."""
    out = Path(folder) / "robot.glb"
    facebones.rig(corpus_file(ROBOT)).save(out)
    return out


def read_glb(path: Path) -> tuple[dict, bytes]:
    """A GLB's JSON and its binary chunk."""
    data = Path(path).read_bytes()
    assert data[:4] == _GLB_MAGIC, path
    doc, binary, at = None, b"", 12
    while at < len(data):
        length, kind = struct.unpack_from("<II", data, at)
        chunk = data[at + 8 : at + 8 + length]
        if kind == _CHUNK_JSON:
            doc = json.loads(chunk)
        elif kind == _CHUNK_BIN:
            binary = chunk
        at += 8 + length
    return doc, binary


def _accessor(doc: dict, binary: bytes, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    assert acc["componentType"] == _FLOAT and "sparse" not in acc, acc  # animation data of these GLBs
    view = doc["bufferViews"][acc["bufferView"]]
    width = _WIDTH[acc["type"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride", 4 * width)
    rows = np.frombuffer(binary, np.uint8, count=stride * (acc["count"] - 1) + 4 * width, offset=start)
    idx = np.arange(acc["count"])[:, None] * stride + np.arange(4 * width)[None]
    return rows[idx].copy().view("<f4").astype(np.float64).reshape(acc["count"], width)


def node_index(doc: dict, name: str) -> int:
    """The one node of that name (the robot has two ``Head`` nodes: use unique names)."""
    hits = [i for i, n in enumerate(doc["nodes"]) if n.get("name") == name]
    assert len(hits) == 1, (name, hits)
    return hits[0]


def rest(doc: dict, name: str) -> dict:
    """A node's rest TRS: ``{"rotation": [x, y, z, w], "translation": [...], "scale": [...]}``."""
    n = doc["nodes"][node_index(doc, name)]
    assert "matrix" not in n, name
    return {
        "rotation": n.get("rotation", [0.0, 0.0, 0.0, 1.0]),
        "translation": n.get("translation", [0.0, 0.0, 0.0]),
        "scale": n.get("scale", [1.0, 1.0, 1.0]),
    }


def animated_nodes(doc: dict, clip: str) -> set[str]:
    """Names of the nodes an animation has channels on."""
    (anim,) = [a for a in doc["animations"] if a.get("name") == clip]
    return {doc["nodes"][c["target"]["node"]].get("name") for c in anim["channels"] if "node" in c["target"]}


def _slerp(a: np.ndarray, b: np.ndarray, u: float) -> np.ndarray:
    if np.dot(a, b) < 0:
        b = -b
    d = float(np.clip(np.dot(a, b), -1.0, 1.0))
    angle = np.arccos(d)
    if angle < 1e-9:
        q = a + u * (b - a)
    else:
        q = (np.sin((1 - u) * angle) * a + np.sin(u * angle) * b) / np.sin(angle)
    return q / np.linalg.norm(q)


def sample(doc: dict, binary: bytes, clip: str, node: str, path: str, t: float) -> np.ndarray | None:
    """The value an animation gives a node's ``rotation`` / ``translation`` / ``scale`` at time t
    (held before the first and after the last key), or None when it has no such channel."""
    (anim,) = [a for a in doc["animations"] if a.get("name") == clip]
    target = node_index(doc, node)
    for ch in anim["channels"]:
        if ch["target"].get("node") != target or ch["target"]["path"] != path:
            continue
        smp = anim["samplers"][ch["sampler"]]
        times = _accessor(doc, binary, smp["input"])[:, 0]
        values = _accessor(doc, binary, smp["output"]).reshape(len(times), _PATHS[path])
        mode = smp.get("interpolation", "LINEAR")
        assert mode in ("LINEAR", "STEP"), mode
        k = int(np.searchsorted(times, t, side="right")) - 1
        if k < 0:
            return values[0]
        if k >= len(times) - 1 or mode == "STEP":
            return values[min(k, len(times) - 1)]
        u = (t - times[k]) / (times[k + 1] - times[k])
        if path == "rotation":
            return _slerp(values[k], values[k + 1], u)
        return values[k] + u * (values[k + 1] - values[k])
    return None


def key_times(doc: dict, binary: bytes, clip: str) -> np.ndarray:
    """Every key time of an animation, sorted, once each."""
    (anim,) = [a for a in doc["animations"] if a.get("name") == clip]
    return np.unique(np.concatenate([_accessor(doc, binary, s["input"])[:, 0] for s in anim["samplers"]]))


def rotation_angle(q: np.ndarray, r: np.ndarray) -> float:
    """Angle (radians) between two quaternions ``[x, y, z, w]`` (normalised, sign-free; from the
    chord ``|q ∓ r|``, which stays exact for near-equal rotations where ``arccos`` of the dot does not)."""
    a = np.asarray(q, float) / np.linalg.norm(q)
    b = np.asarray(r, float) / np.linalg.norm(r)
    chord = min(np.linalg.norm(a - b), np.linalg.norm(a + b))
    return 4.0 * float(np.arcsin(min(1.0, chord / 2.0)))


def apex_face_bone(doc: dict, binary: bytes, clip: str = FACE_CLIP) -> tuple[float, str]:
    """The key time at which the face clip turns its ``facebones_`` bones farthest from rest, and
    the bone turned most then."""
    best = (-1.0, 0.0, "")
    for t in key_times(doc, binary, clip):
        for name in sorted(animated_nodes(doc, clip)):
            if not name.startswith(FACE_PREFIX):
                continue
            q = sample(doc, binary, clip, name, "rotation", float(t))
            if q is not None:
                a = rotation_angle(q, rest(doc, name)["rotation"])
                if a > best[0]:
                    best = (a, float(t), name)
    return best[1], best[2]


def together_time(doc: dict, binary: bytes) -> tuple[float, str]:
    """A time at which both clips are far from rest, and the face bone to watch.

    Among the body clip's key times while the face clip holds at least half its apex turn, the one
    at which :data:`BODY_BONE` is turned farthest from rest.
    """
    t_apex, face = apex_face_bone(doc, binary)
    face_rest = rest(doc, face)["rotation"]
    apex = rotation_angle(sample(doc, binary, FACE_CLIP, face, "rotation", t_apex), face_rest)
    body_rest = rest(doc, BODY_BONE)["rotation"]
    best = (-1.0, t_apex)
    for t in key_times(doc, binary, BODY_CLIP):
        q_face = sample(doc, binary, FACE_CLIP, face, "rotation", float(t))
        if rotation_angle(q_face, face_rest) < 0.5 * apex:
            continue
        a = rotation_angle(sample(doc, binary, BODY_CLIP, BODY_BONE, "rotation", float(t)), body_rest)
        if a > best[0]:
            best = (a, float(t))
    return best[1], face
