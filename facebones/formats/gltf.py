"""glTF 2.0 and GLB in and out as a :class:`facebones.scene.Scene`, nothing of the file dropped.

:func:`read_scene` takes a ``.glb`` (BIN chunk), or a ``.gltf`` / ``.vrm`` with external or data-URI
buffers and images; :func:`scene_glb` writes one GLB: every buffer packed into the BIN chunk (buffer
views re-pointed), images that were external files embedded as buffer views, everything else of the
JSON as it was (extensions such as VRM's, ``extras``, names, order).
"""

from __future__ import annotations

import base64
import json
import os
import struct
from pathlib import Path
from urllib.parse import unquote

from ..errors import FacebonesError
from ..scene import Scene

#: glTF 2.0's axes (the specification, "Coordinate System and Units": +Y is up and the front of an
#: asset faces +Z), as ``(up, forward)``. The face stage uses them only where no face is detected.
GLTF_AXES = ("y", "z")

__all__ = ["read_scene", "scene_glb", "parse_glb"]

_MIME = {
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".webp": "image/webp",
    ".ktx2": "image/ktx2",
}


def parse_glb(data: bytes, where: str | None = None) -> tuple[dict, bytes]:
    """A GLB 2.0 container's JSON document and BIN chunk (``b""`` when it has none).

    Parameters
    ----------
    data : bytes
    where : str, optional
        The file's name, to begin the messages with.

    Raises
    ------
    FacebonesError
        When ``data`` is not a GLB 2.0 container or its chunks are cut short.
    """
    at = f"{where}: " if where else ""
    if len(data) < 20 or data[:4] != b"glTF" or struct.unpack_from("<I", data, 4)[0] != 2:
        raise FacebonesError(f"{at}not a GLB 2.0 file (no glTF header)")
    n_js, kind = struct.unpack_from("<I4s", data, 12)
    if kind != b"JSON" or 20 + n_js > len(data):
        raise FacebonesError(f"{at}not a GLB 2.0 file (no whole JSON chunk); the file is broken")
    try:
        doc = json.loads(data[20 : 20 + n_js])
    except (ValueError, UnicodeDecodeError) as exc:
        raise FacebonesError(
            f"{at}the GLB's JSON chunk is not valid JSON ({exc}); the file is broken"
        ) from None
    if not isinstance(doc, dict):
        raise FacebonesError(f"{at}the GLB's JSON chunk is not a glTF document")
    rest = 20 + n_js
    blob = b""
    if rest + 8 <= len(data):
        n_bin, kind = struct.unpack_from("<I4s", data, rest)
        if kind == b"BIN\0":
            blob = data[rest + 8 : rest + 8 + n_bin]
    return doc, blob


def _data_uri(uri: str) -> bytes | None:
    if not uri.startswith("data:"):
        return None
    head, _, body = uri.partition(",")
    return base64.b64decode(body) if head.endswith(";base64") else unquote(body).encode("latin-1")


def read_scene(path: str | os.PathLike) -> Scene:
    """Read a glTF 2.0 file (GLB, or JSON glTF / VRM with its buffers and images) into a Scene.

    Raises
    ------
    FacebonesError
        Missing or unreadable files, a broken container, a buffer that is not there.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise FacebonesError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise FacebonesError(f"{p}: is a folder, not a glTF file") from None
    if data[:4] == b"glTF":
        doc, blob = parse_glb(data, str(p))
    else:
        try:
            doc = json.loads(data)
        except (ValueError, UnicodeDecodeError):
            raise FacebonesError(f"{p}: neither a GLB nor a glTF JSON file; check the file") from None
        blob = b""
    if not isinstance(doc, dict) or "asset" not in doc:
        raise FacebonesError(f"{p}: not a glTF document (no 'asset'); check the file")
    buffers = []
    for i, b in enumerate(doc.get("buffers") or []):
        uri = b.get("uri")
        if uri is None:
            if i != 0:
                raise FacebonesError(
                    f"{p}: buffer {i} has no uri (only a GLB's first buffer may be its BIN chunk)"
                )
            buffers.append(bytearray(blob))
            continue
        raw = _data_uri(uri)
        if raw is None:
            try:
                raw = (p.parent / unquote(uri)).read_bytes()
            except OSError as exc:
                raise FacebonesError(
                    f"{p}: buffer {i} file {uri!r} cannot be read ({exc.strerror})"
                ) from None
        buffers.append(bytearray(raw))
    images = {}
    for i, im in enumerate(doc.get("images") or []):
        uri = im.get("uri")
        if uri is None or uri.startswith("data:"):
            continue
        f = p.parent / unquote(uri)
        try:
            images[i] = (f.read_bytes(), im.get("mimeType") or _MIME.get(f.suffix.lower(), "image/png"))
        except OSError:
            pass  # a missing texture: the image keeps its uri, the writer notes nothing it cannot embed
    return Scene(doc, buffers, str(p), images)


def scene_glb(scene: Scene) -> bytes:
    """The scene as one GLB 2.0 file (buffers packed into the BIN chunk, file images embedded)."""
    doc = json.loads(json.dumps(scene.doc))  # a copy: the scene stays as the stages left it
    body = bytearray()
    starts = []
    for buf in scene.buffers:
        body.extend(b"\0" * (-len(body) % 8))
        starts.append(len(body))
        body.extend(buf)
    for v in doc.get("bufferViews") or []:
        v["byteOffset"] = v.get("byteOffset", 0) + starts[v.get("buffer", 0)]
        v["buffer"] = 0
    views = doc.setdefault("bufferViews", [])
    for i, (data, mime) in sorted(scene.images.items()):
        body.extend(b"\0" * (-len(body) % 8))
        views.append({"buffer": 0, "byteOffset": len(body), "byteLength": len(data)})
        body.extend(data)
        im = doc["images"][i]
        im.pop("uri", None)
        im["bufferView"] = len(views) - 1
        im["mimeType"] = mime
    if not views:
        doc.pop("bufferViews")
    body.extend(b"\0" * (-len(body) % 4))
    if body:
        doc["buffers"] = [{"byteLength": len(body)}]
    else:
        doc.pop("buffers", None)
    js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    js += b" " * (-len(js) % 4)
    chunks = [struct.pack("<I4s", len(js), b"JSON"), js]
    if body:
        chunks += [struct.pack("<I4s", len(body), b"BIN\0"), bytes(body)]
    total = 12 + sum(len(c) for c in chunks)
    return struct.pack("<4sII", b"glTF", 2, total) + b"".join(chunks)
