"""Loaders of meshes (and, re-exported from :mod:`facebones.files`, the atomic writers).

``load_mesh`` returns the input's vertex positions in file order (never reordered or
merged) and its faces grouped into named parts. OBJ files are parsed here directly,
because trimesh splits vertices at UV seams even with ``process=False``; the other
formats go through trimesh with ``process=False``.

Every writer writes to a temporary file in the destination folder and renames it, so a
failed run never leaves a partial output.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import FacebonesError
from .files import (  # noqa: F401  (the writers, also from facebones.io)
    OS_FAULTS,
    atomic_path,
    check_writable,
    os_fault,
    refuse_overwrite,
    same_file,
    write_bytes,
    write_text,
)
from .formats.gltf import GLTF_AXES

SUPPORTED = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf", ".fbx", ".npz")


@dataclass(frozen=True, eq=False)
class Image:
    """An image file's bytes, as found in (or next to) the input.

    Attributes
    ----------
    data : bytes
        The encoded image (PNG or JPEG; other formats are converted to PNG with Pillow on load).
    mime_type : str
        ``"image/png"`` or ``"image/jpeg"``.
    name : str
        File name or glTF image name.
    """

    data: bytes
    mime_type: str
    name: str = ""


@dataclass(frozen=True, eq=False)
class Material:
    """A part's surface, in glTF PBR terms.

    Attributes
    ----------
    name : str
        Material name (OBJ ``usemtl`` / glTF material name).
    base_color : tuple of 4 float or None
        Linear RGBA ``baseColorFactor``. OBJ: ``Kd`` (read as sRGB, converted to linear) with
        alpha ``d`` (or ``1 - Tr``); white when ``map_Kd`` is given, as Blender's importer does.
        None: the input gave no colour (the writer then picks one by part name).
    image : int or None
        Base-colour texture: index into :attr:`MeshAssets.images`.
    texcoord : int
        Which UV set (0 or 1) the texture uses.
    metallic, roughness : float or None
        PBR factors if the input gave them.
    alpha_mode : str or None
        ``"OPAQUE"``, ``"MASK"`` or ``"BLEND"``.
    alpha_cutoff : float or None
    double_sided : bool
    sampler : dict or None
        glTF sampler fields (``magFilter``, ``minFilter``, ``wrapS``, ``wrapT``) of the texture.
    """

    name: str
    base_color: tuple | None = None
    image: int | None = None
    texcoord: int = 0
    metallic: float | None = None
    roughness: float | None = None
    alpha_mode: str | None = None
    alpha_cutoff: float | None = None
    double_sided: bool = False
    sampler: dict | None = None


@dataclass(frozen=True, eq=False)
class MeshAssets:
    """Surface data of an input mesh, on *split* vertices (one per distinct corner).

    The rig works on :attr:`Mesh.V`; these arrays describe the *k* split vertices, each a
    combination (position, UV, normal) used by some face corner. A position with several UVs
    (a UV seam) or normals (a hard edge) gives several split vertices; every input vertex,
    also one used by no face, has at least one. For glTF input the file's vertices already are
    split vertices, so ``vertex`` is ``arange(n)``.

    Attributes
    ----------
    vertex : (k,) int64
        Row of :attr:`Mesh.V` of each split vertex (sorted, non-decreasing for OBJ).
    faces : tuple of (m_i, 3) int64
        One per entry of :attr:`Mesh.parts`, same triangles in the same order, indexing the split
        vertices: ``vertex[faces[i]] == parts[i][1]``.
    uv0, uv1 : (k, 2) float64 or None
        TEXCOORD_0 / TEXCOORD_1 in glTF's convention (origin top-left; OBJ's ``vt`` v is flipped:
        ``v_gltf = 1 - v_obj``). Corners without a ``vt`` get (0, 0).
    normals : (k, 3) float64 or None
        Unit normals from the file (``vn`` / NORMAL, rotated like the positions); rows of zeros where
        a corner had none (the writer fills them with computed normals).
    colors : (k, 4) float64 or None
        Linear RGBA vertex colours in [0, 1] (OBJ ``v x y z r g b``; glTF COLOR_0).
    materials : tuple of (Material or None)
        One per part.
    images : tuple of Image
    node_names : tuple of str
        Per part: OBJ object/group name, or the glTF node name.
    node_matrices : tuple of (4, 4) float64 or None
        Per part, glTF only: the node's global transform that load_mesh applied to the positions.
    notes : tuple of str
        What could not be kept (missing MTL or texture files, unsupported image formats).
    """

    vertex: np.ndarray
    faces: tuple
    uv0: np.ndarray | None = None
    uv1: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    materials: tuple = ()
    images: tuple = ()
    node_names: tuple = ()
    node_matrices: tuple | None = None
    notes: tuple = ()

    @property
    def has_surface(self) -> bool:
        """True if there is anything to write beyond positions (UVs, normals, colours, materials)."""
        return (
            self.uv0 is not None
            or self.uv1 is not None
            or self.normals is not None
            or self.colors is not None
            or any(m is not None for m in self.materials)
        )


def _srgb_to_linear(c):
    """sRGB-encoded value(s) in [0, 1] → linear (scalar or array)."""
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    out = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(out) if out.ndim == 0 else out


def _image_mime(data: bytes) -> str | None:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    if data[:3] == b"\xff\xd8\xff":
        return "image/jpeg"
    return None


def _as_web_image(data: bytes, name: str, notes: list) -> Image | None:
    """PNG/JPEG bytes unchanged; anything Pillow reads converted to PNG; else None (with a note)."""
    mime = _image_mime(data)
    if mime:
        return Image(data=data, mime_type=mime, name=name)
    try:
        import io as _io

        from PIL import Image as PILImage

        with PILImage.open(_io.BytesIO(data)) as im:
            buf = _io.BytesIO()
            im.save(buf, format="PNG")
        notes.append(f"texture {name}: converted to PNG (glTF needs PNG or JPEG)")
        return Image(data=buf.getvalue(), mime_type="image/png", name=name)
    except Exception:
        notes.append(f"texture {name}: not an image format that can be read; texture dropped")
        return None


_MTL_OPTION_ARGS = {
    "-blendu": 1,
    "-blendv": 1,
    "-bm": 1,
    "-boost": 1,
    "-cc": 1,
    "-clamp": 1,
    "-imfchan": 1,
    "-mm": 2,
    "-o": 3,
    "-s": 3,
    "-t": 3,
    "-texres": 1,
    "-type": 1,
}


def _map_file(rest: str) -> str:
    """The file name of an MTL ``map_*`` statement (options such as ``-s 1 1 1`` skipped)."""
    toks = rest.split()
    i = 0
    while i < len(toks) and toks[i].startswith("-") and toks[i] in _MTL_OPTION_ARGS:
        i += 1
        for _ in range(_MTL_OPTION_ARGS[toks[i - 1]]):
            if i < len(toks) - 1 and _is_float_or_switch(toks[i]):
                i += 1
    return " ".join(toks[i:])


def _is_float_or_switch(tok: str) -> bool:
    if tok in ("on", "off"):
        return True
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _resolve(name: str, folder: Path) -> Path | None:
    name = name.strip().strip('"').replace("\\", "/")
    if not name:
        return None
    for cand in (Path(name), folder / name, folder / Path(name).name):
        if (cand if cand.is_absolute() else folder / cand).is_file():
            return cand if cand.is_absolute() else folder / cand
    return None


def _parse_mtl(
    path: Path, images: list, image_index: dict, notes: list, files: list | None = None
) -> dict[str, Material]:
    """Materials of an MTL file; ``files`` (if given) gains the MTL and every texture file read."""
    try:
        text = path.read_bytes().decode("utf-8", errors="replace")
    except OSError as exc:
        notes.append(f"{path}: could not be read ({exc.strerror}); materials get default colours")
        return {}
    if files is not None:
        files.append(str(path))
    out: dict[str, dict] = {}
    cur: dict | None = None
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line[0] == "#":
            continue
        tag, _, rest = line.partition(" ")
        rest = rest.strip()
        low = tag.lower()
        if low == "newmtl":
            cur = out.setdefault(rest, {"name": rest})
        elif cur is None:
            continue
        elif low == "kd":
            try:
                vals = [float(x) for x in rest.split()[:3]]
            except ValueError:
                continue
            if len(vals) == 3:
                cur["kd"] = vals
        elif low in ("d", "tr"):
            try:
                a = float(rest.split()[-1])
            except (ValueError, IndexError):
                continue
            cur["alpha"] = a if low == "d" else 1.0 - a
        elif low == "map_kd":
            fname = _map_file(rest)
            found = _resolve(fname, path.parent)
            if found is None:
                notes.append(f"{path}: texture {fname!r} of material {cur['name']!r} not found; dropped")
                continue
            key = str(found.resolve())
            if files is not None and str(found) not in files:
                files.append(str(found))
            if key not in image_index:
                img = _as_web_image(found.read_bytes(), found.name, notes)
                if img is None:
                    continue
                image_index[key] = len(images)
                images.append(img)
            cur["image"] = image_index[key]
    mats = {}
    for name, d in out.items():
        alpha = min(max(float(d.get("alpha", 1.0)), 0.0), 1.0)
        if "image" in d:
            colour = (1.0, 1.0, 1.0, alpha)
        elif "kd" in d:
            colour = tuple(_srgb_to_linear(c) for c in d["kd"]) + (alpha,)
        else:
            colour = None
        mats[name] = Material(
            name=name,
            base_color=colour,
            image=d.get("image"),
            alpha_mode="BLEND" if alpha < 1.0 else None,
        )
    return mats


@dataclass(eq=False)
class _ObjScan:
    """What the lines of an OBJ file say, before the mesh is assembled.

    Both scanners (:func:`_scan_obj_fast` and :func:`_scan_obj_general`) produce it; they agree on
    every field, bit for bit, whenever the fast one accepts a file.

    Attributes
    ----------
    V : (n, 3) float64
        The ``v`` lines in file order.
    colours : (n, 3) float64 or None
        sRGB ``v x y z r g b`` colours; None unless every ``v`` line has them.
    uv : (t, 2) float64
        The ``vt`` lines (u, v as written; v is flipped later).
    normals : (q, 3) float64
        The ``vn`` lines.
    order : list of str
        Part names in order of their first face.
    tris : dict of str to (m, 3) int64
        Per part, the fan-triangulated faces as rows of ``V``.
    corners : dict of str to (3 m, 3) int64
        Per part, the (v, vt, vn) of every triangle corner; -1 where a corner has no (valid) vt / vn.
    part_mtl, part_node : dict of str to str
        Per part, its ``usemtl`` name (if any) and its object/group name.
    mtllibs : list of str
        The ``mtllib`` statements.
    """

    V: np.ndarray
    colours: np.ndarray | None
    uv: np.ndarray
    normals: np.ndarray
    order: list
    tris: dict
    corners: dict
    part_mtl: dict
    part_node: dict
    mtllibs: list


_COUNTING_SPAN = 4  # codes spanning at most this many times their number: counted, not sorted


def _unique_codes(code: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(code, return_inverse=True)`` for non-negative int64 codes.

    Codes within a span of a few times their number (a mesh without UVs or normals: the vertex
    numbers) are found with a table of the span in O(n) instead of a sort.
    """
    span = int(code.max()) + 1 if len(code) else 0
    if span > _COUNTING_SPAN * len(code):
        ucode, inv = np.unique(code, return_inverse=True)
        return ucode, inv.reshape(-1)
    seen = np.zeros(span, bool)
    seen[code] = True
    rank = np.cumsum(seen) - 1
    return np.flatnonzero(seen), rank[code]


def _unique_corner_rows(keys: np.ndarray, n_uv: int, n_nrm: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(keys, axis=0, return_inverse=True)`` for (v, vt, vn) rows, several times faster.

    Parameters
    ----------
    keys : (k, 3) int64
        Rows with ``v >= 0``, ``-1 <= vt < n_uv`` and ``-1 <= vn < n_nrm``.
    n_uv, n_nrm : int
        Number of ``vt`` / ``vn`` entries.

    Returns
    -------
    unique : (u, 3) int64
        The distinct rows in lexicographic order.
    inverse : (k,) int64
        Row of ``unique`` of each input row.

    Notes
    -----
    Each row is packed into one int64 in mixed radix (``vt + 1`` and ``vn + 1`` as digits), which
    keeps the lexicographic order, so the result is the one of ``np.unique(..., axis=0)``. Rows
    that do not fit in 63 bits are packed in two steps (``(v, vt)`` first, then its rank with
    ``vn``), and only beyond that take ``np.unique(..., axis=0)`` itself (tens of times slower).
    """
    t1, q1 = n_uv + 1, n_nrm + 1
    top = int(keys[:, 0].max()) + 1 if len(keys) else 1
    if top * t1 * q1 >= 2**63:
        if top * t1 < 2**63 and len(keys) * q1 < 2**63:  # (v, vt) ranked first: ranks keep the order
            first, rank = _unique_codes(keys[:, 0] * t1 + (keys[:, 1] + 1))
            both, inv = _unique_codes(rank * q1 + (keys[:, 2] + 1))
            out = np.empty((len(both), 3), np.int64)
            out[:, 0], out[:, 1] = np.divmod(first[both // q1], t1)
            out[:, 1] -= 1
            out[:, 2] = both % q1 - 1
            return out, inv
        u, inv = np.unique(keys, axis=0, return_inverse=True)
        return u, inv.reshape(-1)
    code = (keys[:, 0] * t1 + (keys[:, 1] + 1)) * q1 + (keys[:, 2] + 1)
    ucode, inv = _unique_codes(code)
    out = np.empty((len(ucode), 3), np.int64)
    rest, out[:, 2] = np.divmod(ucode, q1)
    out[:, 0], out[:, 1] = np.divmod(rest, t1)
    out[:, 1:] -= 1
    return out, inv.reshape(-1)


def _obj_assets(
    scan: _ObjScan, base: Path | None, where: str, files: list | None = None
) -> MeshAssets | None:
    """The :class:`MeshAssets` of a scanned OBJ (None if it carries nothing beyond positions);
    ``files`` (if given) gains the MTL and texture files read."""
    notes: list[str] = []
    images: list[Image] = []
    mats: dict[str, Material] = {}
    if scan.mtllibs and base is not None:
        index: dict[str, int] = {}
        for lib in scan.mtllibs:
            found = _resolve(lib, base)
            if found is None and len(lib.split()) > 1:  # "mtllib a.mtl b.mtl"
                for one in lib.split():
                    hit = _resolve(one, base)
                    if hit is not None:
                        mats.update(_parse_mtl(hit, images, index, notes, files))
                continue
            if found is None:
                notes.append(
                    f"{where}: material library {lib!r} not found next to the OBJ; its materials get "
                    "default colours"
                )
                continue
            mats.update(_parse_mtl(found, images, index, notes, files))
    n = len(scan.V)
    order = scan.order
    has_uv = len(scan.uv) > 0
    has_nrm = len(scan.normals) > 0
    has_col = scan.colours is not None and n > 0
    materials = []
    for nm in order:
        mname = scan.part_mtl.get(nm)
        if mname is None:
            materials.append(None)
        else:
            materials.append(mats.get(mname) or Material(name=mname))
    if not (has_uv or has_nrm or has_col or any(m is not None for m in materials)):
        return None
    if not (has_uv or has_nrm):  # every corner is (v, -1, -1): the split vertices are the vertices
        return _obj_assets_unsplit(scan, materials, images, notes)
    # corners: per part the (v, vt, vn) triples, three per triangle
    tables = [scan.corners[nm] for nm in order]
    allc = np.concatenate(tables + [np.zeros((0, 3), np.int64)], axis=0)
    if not has_uv:
        allc[:, 1] = -1
    if not has_nrm:
        allc[:, 2] = -1
    used = np.zeros(n, dtype=bool)
    used[allc[:, 0]] = True
    unused = np.flatnonzero(~used).astype(np.int64)  # = np.setdiff1d(np.arange(n), allc[:, 0])
    extra = np.column_stack([unused, -np.ones_like(unused), -np.ones_like(unused)])
    keys, inverse = _unique_corner_rows(
        np.concatenate([allc, extra], axis=0), len(scan.uv), len(scan.normals)
    )
    faces, off = [], 0
    for t in tables:
        faces.append(inverse[off : off + len(t)].reshape(-1, 3))
        off += len(t)
    vertex = keys[:, 0].copy()
    uv0 = None
    if has_uv:
        uv0 = np.zeros((len(keys), 2))
        ok = keys[:, 1] >= 0
        uv0[ok] = scan.uv[keys[ok, 1]]
        uv0[ok, 1] = 1.0 - uv0[ok, 1]
    nrm = None
    if has_nrm:
        nrm = np.zeros((len(keys), 3))
        ok = keys[:, 2] >= 0
        nrm[ok] = scan.normals[keys[ok, 2]]
        length = np.linalg.norm(nrm, axis=1)
        good = length > 1e-12
        nrm[good] /= length[good, None]
        nrm[~good] = 0.0
    col = None
    if has_col:
        C = _srgb_to_linear(scan.colours)
        col = np.column_stack([C[vertex], np.ones(len(vertex))])
    return MeshAssets(
        vertex=vertex,
        faces=tuple(faces),
        uv0=uv0,
        normals=nrm,
        colors=col,
        materials=tuple(materials),
        images=tuple(images),
        node_names=tuple(scan.part_node.get(nm, nm) for nm in order),
        notes=tuple(notes),
    )


def _obj_assets_unsplit(scan: _ObjScan, materials: list, images: list, notes: list) -> MeshAssets:
    """:func:`_obj_assets` of an OBJ without ``vt`` and ``vn``: its unique corners are (v, -1, -1)
    for every vertex, in order, so ``vertex`` is ``arange(n)`` and the faces are the parts' own
    triangles (copied) -- the same arrays as the general path's, without its sort of the corners
    (1.1 s of the 2.1M-vertex head's read)."""
    n = len(scan.V)
    vertex = np.arange(n, dtype=np.int64)
    faces = tuple(np.array(scan.tris[nm], dtype=np.int64).reshape(-1, 3) for nm in scan.order)
    col = None
    if scan.colours is not None and n > 0:
        col = np.column_stack([_srgb_to_linear(scan.colours), np.ones(n)])
    return MeshAssets(
        vertex=vertex,
        faces=faces,
        colors=col,
        materials=tuple(materials),
        images=tuple(images),
        node_names=tuple(scan.part_node.get(nm, nm) for nm in scan.order),
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class Mesh:
    """A head mesh as plain arrays.

    Attributes
    ----------
    V : (n, 3) float64
        Vertex positions in file order.
    parts : list of (str, (m_i, 3) int64)
        Named triangle sets (OBJ objects/groups/materials, glTF primitives).
    source : str
        Where it came from (for messages).
    assets : MeshAssets or None
        What the input carries beyond positions (UVs, normals, colours, materials, textures),
        or None if it carries none of it (PLY, STL, OFF, NPZ and bare OBJ/glTF files).
    files : tuple of str
        Every file the mesh was read from, as :func:`load_mesh` found them (the path as given, the
        others joined to its folder): the mesh file itself; for OBJ also its ``.mtl`` files and
        the texture images they name; for glTF (``.gltf`` / ``.glb``) also its external ``.bin``
        buffers and image files. Empty for a mesh not read from a file. The CLI refuses to write
        onto any of them.
    axes : (str, str) or None
        The format's up and forward axes where its specification fixes them (glTF:
        :data:`facebones.formats.gltf.GLTF_AXES`), else None. The face stage uses them only where it
        detects no face.
    """

    V: np.ndarray
    parts: list = field(default_factory=list)
    source: str = ""
    assets: MeshAssets | None = None
    files: tuple = ()
    axes: tuple | None = None

    @property
    def F(self) -> np.ndarray:
        """All triangles, (m, 3) int64."""
        if not self.parts:
            return np.zeros((0, 3), np.int64)
        return np.concatenate([f for _, f in self.parts], axis=0)


def _obj_state(tag: str, rest: str, state: tuple) -> tuple | None:
    """The OBJ reader's (object, group, material) after an ``o``, ``g`` or ``usemtl`` line (a new
    object clears the group and material, a new group the material); None for any other tag."""
    obj, grp, mtl = state
    if tag == "o":
        return rest.strip(), "", ""
    if tag == "g":
        return obj, rest.strip(), ""
    if tag == "usemtl":
        return obj, grp, rest.strip()
    return None


def _fan(poly: list[int]) -> list[tuple[int, int, int]]:
    return [(poly[0], poly[i], poly[i + 1]) for i in range(1, len(poly) - 1)]


def _obj_ref(tok: str, count: int, what: str, where: str, lineno: int, raw: str) -> int:
    try:
        idx = int(tok)
    except ValueError:
        raise FacebonesError(f"{where}:{lineno}: bad face index {raw!r}") from None
    idx = idx - 1 if idx > 0 else count + idx
    if not 0 <= idx < count:
        raise FacebonesError(
            f"{where}:{lineno}: face index {raw!r} refers to a {what} that does not exist "
            f"({count} {'vertices' if what == 'vertex' else what + 's'} so far)"
        )
    return idx


def _obj_soft_ref(tok: str, count: int) -> int:
    try:
        idx = int(tok)
    except ValueError:
        return -1
    idx = idx - 1 if idx > 0 else count + idx
    return idx if 0 <= idx < count else -1


def _scan_obj_general(lines: list[str], where: str) -> _ObjScan:
    """Read OBJ lines one by one (any file; the messages of malformed files come from here).

    Parameters
    ----------
    lines : list of str
        The file's lines, stripped.
    where : str
        Source for messages.

    Returns
    -------
    _ObjScan

    Raises
    ------
    FacebonesError
        A ``v``/``vt``/``vn`` line without its numbers, or a face index that is not a number or
        refers to a vertex not defined so far (with the line number).
    """
    verts: list[list[float]] = []
    colours: list[list[float]] = []
    uvs: list[list[float]] = []
    normals: list[list[float]] = []
    mtllibs: list[str] = []
    parts: dict[str, list] = {}
    corners: dict[str, list] = {}
    part_mtl: dict[str, str] = {}
    part_node: dict[str, str] = {}
    order: list[str] = []
    obj_name, grp_name, mtl_name = "", "", ""

    def current() -> str:
        return mtl_name or grp_name or obj_name or "mesh"

    for lineno, line in enumerate(lines, 1):
        if not line or line[0] == "#":
            continue
        tag, _, rest = line.partition(" ")
        if tag == "v":
            vals = rest.split()
            if len(vals) < 3:
                raise FacebonesError(f"{where}:{lineno}: a 'v' line needs 3 coordinates, got {rest!r}")
            try:
                verts.append([float(vals[0]), float(vals[1]), float(vals[2])])
            except ValueError:
                raise FacebonesError(
                    f"{where}:{lineno}: vertex coordinates must be numbers, got {rest!r}"
                ) from None
            if len(vals) in (6, 7):
                try:
                    colours.append([float(vals[3]), float(vals[4]), float(vals[5])])
                except ValueError:
                    pass
        elif tag == "vt":
            vals = rest.split()
            try:
                uvs.append([float(vals[0]), float(vals[1]) if len(vals) > 1 else 0.0])
            except (ValueError, IndexError):
                raise FacebonesError(f"{where}:{lineno}: a 'vt' line needs numbers, got {rest!r}") from None
        elif tag == "vn":
            vals = rest.split()
            try:
                normals.append([float(vals[0]), float(vals[1]), float(vals[2])])
            except (ValueError, IndexError):
                raise FacebonesError(f"{where}:{lineno}: a 'vn' line needs 3 numbers, got {rest!r}") from None
        elif tag == "f":
            n = len(verts)
            poly = []
            wedge = []
            for tok in rest.split():
                fields = tok.split("/")
                poly.append(_obj_ref(fields[0], n, "vertex", where, lineno, tok))
                # vt / vn references are optional extras: a bad one is dropped, not an error
                t = _obj_soft_ref(fields[1], len(uvs)) if len(fields) > 1 else -1
                nn = _obj_soft_ref(fields[2], len(normals)) if len(fields) > 2 else -1
                wedge.append((poly[-1], t, nn))
            if len(poly) < 3:
                continue
            name = current()
            if name not in parts:
                parts[name] = []
                corners[name] = []
                order.append(name)
                if mtl_name:
                    part_mtl[name] = mtl_name
                part_node[name] = grp_name or obj_name or name
            parts[name].extend(_fan(poly))
            for tri in _fan(list(range(len(poly)))):
                corners[name].extend(wedge[c] for c in tri)
        elif tag == "mtllib":
            mtllibs.append(rest.strip())
        else:
            state = _obj_state(tag, rest, (obj_name, grp_name, mtl_name))
            if state is not None:
                obj_name, grp_name, mtl_name = state
    n = len(verts)
    return _ObjScan(
        V=np.asarray(verts, dtype=np.float64).reshape(-1, 3),
        colours=np.asarray(colours, dtype=np.float64).reshape(-1, 3) if len(colours) == n > 0 else None,
        uv=np.asarray(uvs, dtype=np.float64).reshape(-1, 2),
        normals=np.asarray(normals, dtype=np.float64).reshape(-1, 3),
        order=order,
        tris={nm: np.asarray(parts[nm], dtype=np.int64).reshape(-1, 3) for nm in order},
        corners={nm: np.asarray(corners[nm], dtype=np.int64).reshape(-1, 3) for nm in order},
        part_mtl=part_mtl,
        part_node=part_node,
        mtllibs=mtllibs,
    )


_FLOAT_CHARS = b"0123456789.+-eE"
_INT_CHARS = b"0123456789-"


def _fast_numbers(lines: list[str], tag: str, k_min: int, cols: int) -> tuple[np.ndarray, int] | None:
    """The numbers of ``tag`` lines (``v``, ``vt``, ``vn``) when every line has the same count.

    Parameters
    ----------
    lines : list of str
        Stripped lines, each starting with ``tag + " "``.
    tag : str
    k_min : int
        Fewest numbers a line must have (the general reader raises below it).
    cols : int
        Leading numbers to convert (further ones are not read, as in the general reader).

    Returns
    -------
    (values, k) or None
        ``values`` (m, min(cols, k)) float64 and ``k`` numbers per line; None when the lines differ
        in count or hold anything but plain numbers separated by single spaces, or a number does not
        convert (the general reader decides then).
    """
    if not lines:
        return np.zeros((0, cols)), cols
    joined = "\n".join(lines)
    try:
        sigs = set(joined.encode("ascii").translate(None, _FLOAT_CHARS).split(b"\n"))
    except UnicodeEncodeError:
        return None
    if len(sigs) != 1:
        return None
    sig = sigs.pop()
    head = tag.encode("ascii") + b" "
    if not sig.startswith(head) or sig.strip(b" ") != tag.encode("ascii"):
        return None
    k = len(sig) - len(head) + 1  # at most k numbers per line; exactly k iff the total is k per line
    if k < k_min:
        return None
    toks = ("\n" + joined).replace("\n" + tag + " ", "\n").split()
    if len(toks) != k * len(lines):
        return None
    table = np.array(toks, dtype=object).reshape(len(lines), k)
    try:
        return np.array(table[:, : min(cols, k)].ravel().tolist(), dtype=np.float64).reshape(
            len(lines), min(cols, k)
        ), k
    except (ValueError, OverflowError):
        return None


def _fast_faces(lines: list[str]) -> tuple[np.ndarray, np.ndarray, int] | None:
    """The indices of ``f`` lines as written, when every corner has the same form.

    Parameters
    ----------
    lines : list of str
        Stripped lines, each starting with ``"f "``.

    Returns
    -------
    (refs, arity, form) or None
        ``refs`` (c, 3) int64: per corner the v, vt, vn numbers as written (0 for a field the form
        does not have); ``arity`` (m,) corners per line; ``form`` 1 (``v``), 2 (``v/vt``),
        3 (``v//vn``) or 4 (``v/vt/vn``). None when the forms are mixed, a line has fewer than
        3 corners, or anything but digits, ``-``, ``/`` and single spaces appears.
    """
    joined = "\n".join(lines)
    try:
        sig_lines = joined.encode("ascii").translate(None, _INT_CHARS).split(b"\n")
    except UnicodeEncodeError:
        return None
    arity_of: dict[bytes, int] = {}
    group = None
    for sig in set(sig_lines):
        if not sig.startswith(b"f "):
            return None
        groups = sig[2:].split(b" ")
        g0 = groups[0]
        if g0 not in (b"", b"/", b"//") or groups.count(g0) != len(groups) or len(groups) < 3:
            return None
        if group is None:
            group = g0
        elif g0 != group:
            return None
        arity_of[sig] = len(groups)
    if len(arity_of) == 1:
        arity = np.full(len(lines), next(iter(arity_of.values())), np.int64)
    else:
        arity = np.fromiter(map(arity_of.__getitem__, sig_lines), np.int64, count=len(lines))
    n_corners = int(arity.sum())
    if group == b"":
        form, nfield = 1, 1
    elif group == b"/":
        form, nfield = 2, 2
    else:
        pairs = joined.count("//")
        if pairs == n_corners:
            form, nfield = 3, 2
        elif pairs == 0:
            form, nfield = 4, 3
        else:
            return None
    body = ("\n" + joined).replace("\nf ", "\n").replace("/", " ")
    want = n_corners * nfield  # at most this many numbers; exactly this many iff no field is empty
    if "-" in body:
        toks = body.split()
        if len(toks) != want:
            return None
        try:
            nums = np.array(toks, dtype=np.int64)
        except (ValueError, OverflowError):
            return None
    else:  # digits and white space only: one C call reads them
        nums = np.fromstring(body, dtype=np.int64, sep=" ")
        if len(nums) != want or (len(nums) and int(nums.max()) >= 10**18):
            return None
    nums = nums.reshape(n_corners, nfield)
    refs = np.zeros((n_corners, 3), np.int64)
    if form == 3:
        refs[:, 0], refs[:, 2] = nums[:, 0], nums[:, 1]
    else:
        refs[:, :nfield] = nums
    return refs, arity, form


def _resolve_refs(ref: np.ndarray, count: np.ndarray) -> np.ndarray:
    """OBJ indices as written (1-based, or negative: relative) → 0-based; -1 where out of range."""
    idx = np.where(ref > 0, ref - 1, count + ref)
    return np.where((idx >= 0) & (idx < count), idx, -1)


# --- the whole-buffer OBJ reader (issue 19) ------------------------------------------------------
#
# Approaches tried on a 2.12M-vertex, 161 MB OBJ (v + f) and its 448 MB v/vt/vn twin, timings from
# bench/bench_scale.py --read on a shared 2-core machine (load average in RESULTS_scale.md):
# - lines as Python strings (splitlines, strip, a "U3" array of their heads, object arrays per tag,
#   str.join / split / replace per tag; the reader before issue 19): 18-25 s and 3.0 GB for the
#   161 MB file, 68 s and 4.4 GB for the 448 MB one. The 6.3M line objects and their copies are
#   most of both.
# - np.fromstring(sep=" ") / np.array(bytes.split(), float) / np.loadtxt of the v numbers: all
#   three spend ~0.2-0.6 us a number (NumPy's strtod wrapper asks for the locale on every call), so
#   float parsing alone is seconds; np.fromstring of integers is ~7x faster a number.
# - kept: lines stay in the file's bytes; one chunked pass finds the newlines and control
#   characters, the first bytes of each line classify it, consecutive lines of one kind form runs
#   (a few dozen in real files) that are checked by their "signature" (the bytes left once the
#   number characters are deleted: every line of a run must read the same) and parsed by one C
#   call each. Decimals (no exponent, at most 15-16 digits) are read as integers with the dot
#   removed and divided by an exact power of ten, which is correctly rounded (Clinger's fast
#   path), so bit for bit what float() gives; anything else is read by np.fromstring, and any file
#   the checks do not accept goes to the line readers below, as before. 161 MB file: 7.1 s against
#   a NumPy floor of 2.9 s (np.fromstring of its numbers, already split out) and 14.0 s for the line
#   reader at the same load; 1.5 GB peak. Left: the copies of each run (bytes.join, translate), the
#   (c, 3) corner table and _obj_assets' unique corners (~1.4 s) are most of the gap to the floor.
# - kept since: a file without vt and vn (a scan) skips the unique corners (_obj_assets_unsplit:
#   its split vertices are the vertices, in order), ~1.1 s of the 161 MB file's read; same arrays.

_LINE_CHUNK = 1 << 24  # bytes per step of the newline scan (bounds its boolean temporaries)
_MAX_RUNS = 20_000  # more alternations of line kinds than this: the line readers are as fast
_MAX_EXACT_INT = 2**53  # integers up to this are exact in float64
_EXACT_POW10 = np.array([float(10**k) for k in range(23)])  # 10^0 .. 10^22, exact in float64
_MAX_INDEX = 10**18  # np.fromstring saturates at the int64 bounds; bigger indices are not read here
_FACE_BLANKS = bytes.maketrans(b"f/", b"  ")
_SKIP, _V, _VT, _VN, _F, _OTHER = range(6)  # line kinds
_BLANK_OR_COMMENT = (0, ord("#"))


def _fromstring(data: bytes, dtype) -> np.ndarray | None:
    """``np.fromstring(data, dtype, sep=" ")``, or None when it stops before the end."""
    import warnings

    with warnings.catch_warnings():  # NumPy < 2.3 warns where 2.3+ raises
        warnings.simplefilter("error", DeprecationWarning)
        try:
            return np.fromstring(data, dtype=dtype, sep=" ")
        except (ValueError, DeprecationWarning):
            return None


def _signs_ok(b: np.ndarray, sign: int, after: tuple[int, ...]) -> bool:
    """Every byte ``sign`` of ``b`` follows one of ``after`` and precedes a digit (or a dot and a digit)."""
    at = np.flatnonzero(b == sign)
    if not len(at):
        return True
    if at[0] == 0 or at[-1] >= len(b) - 1 or not np.isin(b[at - 1], after).all():
        return False
    nxt = b[at + 1]
    dot = nxt == 46
    if dot.any():
        far = at[dot] + 2
        if far[-1] >= len(b) or not np.all((b[far] >= 48) & (b[far] <= 57)):
            return False
    return bool(np.all(((nxt >= 48) & (nxt <= 57)) | dot))


_SPACE, _NEWLINE, _DOT, _MINUS, _PLUS, _LOWER_E, _UPPER_E = (ord(c) for c in " \n.-+eE")


def _parse_decimals(blk: bytes, tag: bytes, n_lines: int, k: int) -> np.ndarray | None:
    """The numbers of ``n_lines`` lines ``tag x1 ... xk`` (single spaces), as float() reads them.

    Parameters
    ----------
    blk : bytes
        The lines joined by newlines; besides the tags only ``0-9 . + - e E`` (checked by the caller).
    tag : bytes
        ``v``, ``vt`` or ``vn``.
    n_lines, k : int
        Lines, and numbers per line.

    Returns
    -------
    (n_lines, k) float64 or None
        None when a number is one float() would not read (the general reader then reports it).

    Notes
    -----
    A number is read as the integer of its sign and digits (the dot deleted; an exponent an integer
    of its own, its ``e`` turned into a space) by one np.fromstring call on integers, then divided
    or multiplied by an exact power of ten: both operands are exact in float64, so the result is
    the correctly rounded value float() gives (Clinger's fast path). Blocks with a number of more
    than 15 digits, or a power of ten beyond 10^22, are read by np.fromstring on floats.
    """
    count = n_lines * (k + 1)  # the tag is a token too
    b = np.frombuffer(blk, np.uint8)
    bounds = np.concatenate(([-1], np.flatnonzero((b == _SPACE) | (b == _NEWLINE)), [len(b)]))
    if len(bounds) - 1 != count or int(np.diff(bounds).min()) < 2:
        return None
    end = bounds[1:].copy()  # where each token's digits end: its end, or its exponent
    marks = np.flatnonzero((b == _LOWER_E) | (b == _UPPER_E))
    tok_e = np.searchsorted(bounds, marks) - 1
    if len(tok_e) > 1 and np.any(tok_e[1:] == tok_e[:-1]):
        return None  # two exponents in one number
    end[tok_e] = marks
    dots = np.flatnonzero(b == _DOT)
    tok = np.searchsorted(bounds, dots) - 1  # token holding each dot
    if len(tok) > 1 and np.any(tok[1:] == tok[:-1]):
        return None  # two dots in one number
    frac = end[tok] - dots - 1  # digits after the dot
    del end
    if len(frac) and int(frac.min()) < 0:
        return None  # a dot in an exponent
    lead = (_SPACE, _NEWLINE, _LOWER_E, _UPPER_E)
    if not (_signs_ok(b, _MINUS, lead) and _signs_ok(b, _PLUS, lead)):
        return None
    blank = bytes.maketrans(tag + b"eE", b" " * (len(tag) + 2))
    ints = _fromstring(blk.translate(blank, b"."), np.int64)  # per number: its digits (+ exponent)
    if ints is None or len(ints) != n_lines * k + len(marks):
        return None
    scale = np.zeros(count, np.int64)  # the power of ten of each token
    scale[tok] = -frac
    del frac
    if len(marks):  # the exponents follow their numbers in ints
        has_e = np.bincount(tok_e, minlength=count)
        at = np.arange(count) - np.arange(count) // (k + 1) - 1 + np.cumsum(has_e) - has_e
        scale[tok_e] += ints[at[tok_e] + 1]
        keep = np.ones(len(ints), bool)
        keep[at[tok_e] + 1] = False
        ints = ints[keep]
        del has_e, at, keep
    scale = scale.reshape(n_lines, k + 1)[:, 1:].reshape(-1)
    top = len(_EXACT_POW10) - 1
    if int(np.abs(scale).max(initial=0)) > top or int(np.abs(ints).max(initial=0)) > _MAX_EXACT_INT:
        vals = _fromstring(blk.translate(bytes.maketrans(tag, b" " * len(tag))), np.float64)
        if vals is None or len(vals) != n_lines * k:
            return None  # long, huge or tiny numbers: NumPy's strtod
        return vals.reshape(n_lines, k)
    if int(scale.max(initial=0)) > 0:
        vals = ints.astype(np.float64)
        down, up = scale < 0, scale > 0
        vals[down] /= _EXACT_POW10[-scale[down]]  # both exact, so correctly rounded
        vals[up] *= _EXACT_POW10[scale[up]]
    else:
        vals = ints / _EXACT_POW10[-scale]
    zero = np.flatnonzero(ints == 0)
    if len(zero):  # "-0" and "-0.0" are -0.0
        first = bounds[:-1].reshape(n_lines, k + 1)[:, 1:].reshape(-1)[zero] + 1
        vals[zero[b[first] == _MINUS]] = -0.0
    return vals.reshape(n_lines, k)


def _bytes_numbers(
    blk: bytes, tag: bytes, n_lines: int, k_min: int, cols: int
) -> tuple[np.ndarray, int] | None:
    """:func:`_fast_numbers` on the bytes of ``n_lines`` lines ``tag n n ...`` joined by newlines."""
    if not n_lines:
        return np.zeros((0, cols)), cols
    sig = blk.translate(None, _FLOAT_CHARS)
    cut = sig.find(b"\n")
    first = sig if cut < 0 else sig[:cut]
    head = tag + b" "
    if not first.startswith(head) or first.strip(b" ") != tag:
        return None
    k = len(first) - len(tag)  # spaces = numbers per line
    if k < k_min or sig != b"\n".join([first] * n_lines):
        return None
    del sig
    vals = _parse_decimals(blk, tag, n_lines, k)
    if vals is None:
        return None
    return np.ascontiguousarray(vals[:, : min(cols, k)]), k


def _bytes_faces(blk: bytes, n_lines: int) -> tuple[np.ndarray, np.ndarray, int, int] | None:
    """:func:`_fast_faces` on the bytes of ``n_lines`` ``f`` lines joined by newlines.

    Returns
    -------
    (nums, arity, form, nfield) or None
        ``nums`` (c, nfield) int64 as written (v; v, vt; v, vn; or v, vt, vn per corner).
    """
    sig = blk.translate(None, _INT_CHARS)
    cut = sig.find(b"\n")
    first = sig if cut < 0 else sig[:cut]
    if not first.startswith(b"f "):
        return None
    groups = first[2:].split(b" ")
    g0 = groups[0]
    if g0 not in (b"", b"/", b"//") or groups.count(g0) != len(groups) or len(groups) < 3:
        return None
    if sig == b"\n".join([first] * n_lines):
        arity = np.full(n_lines, len(groups), np.int64)
    else:
        unit = b" " + g0
        if sig.replace(unit, b"") != b"\n".join([b"f"] * n_lines):
            return None
        s = np.frombuffer(sig, np.uint8)
        ends = np.concatenate(([-1], np.flatnonzero(s == 10), [len(s)]))
        arity = (np.diff(ends) - 2) // len(unit)
        if int(arity.min()) < 3:
            return None
    del sig
    n_corners = int(arity.sum())
    if g0 == b"":
        form, nfield = 1, 1
    elif g0 == b"/":
        form, nfield = 2, 2
    else:
        pairs = blk.count(b"//")
        if pairs == n_corners:
            form, nfield = 3, 2
        elif pairs == 0:
            form, nfield = 4, 3
        else:
            return None
    if b"-" in blk and not _signs_ok(np.frombuffer(blk, np.uint8), _MINUS, (_SPACE, ord("/"))):
        return None
    nums = _fromstring(blk.translate(_FACE_BLANKS), np.int64)
    if nums is None or len(nums) != n_corners * nfield:
        return None
    if len(nums) and max(int(nums.max()), -int(nums.min())) >= _MAX_INDEX:
        return None
    return nums.reshape(n_corners, nfield), arity, form, nfield


def _resolve_all(ref: np.ndarray, count) -> np.ndarray:
    """:func:`_resolve_refs`, without its temporaries when every index is positive and in range."""
    if np.ndim(count) == 0 and len(ref) and int(ref.min()) > 0 and int(ref.max()) <= count:
        return ref - 1
    return _resolve_refs(ref, count)


def _obj_groups(v_idx, t_idx, n_idx, arity, seg, states) -> tuple:
    """Fan-triangulate the faces and sort them into parts (both vectorised readers).

    Parameters
    ----------
    v_idx, t_idx, n_idx : (c,) int64
        Per corner, 0-based; -1 for a missing vt / vn.
    arity : (m,) int64
        Corners per face line.
    seg : (m,) int64
        Per face line, its (object, group, material) state: an index into ``states``.
    states : list of (str, str, str)

    Returns
    -------
    order, tris, corners, part_mtl, part_node
        The :class:`_ObjScan` fields of that name.
    """
    order: list[str] = []
    tris: dict[str, np.ndarray] = {}
    corners: dict[str, np.ndarray] = {}
    part_mtl: dict[str, str] = {}
    part_node: dict[str, str] = {}
    if int(arity.min()) == int(arity.max()) == 3:  # triangles only: the corners already are the fan
        line_of_tri = np.arange(len(arity))
        tri_v = v_idx.reshape(-1, 3)
        tri_w = np.stack([v_idx, t_idx, n_idx], axis=1).reshape(-1, 3, 3)
    else:  # fan triangulation (c0, ci, ci+1) of every polygon, in line order
        first = np.cumsum(arity) - arity
        n_tri = arity - 2
        line_of_tri = np.repeat(np.arange(len(arity)), n_tri)
        step = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
        c_first = first[line_of_tri]
        tri_c = np.column_stack([c_first, c_first + step, c_first + step + 1])
        tri_v = v_idx[tri_c]
        tri_w = np.stack([v_idx, t_idx, n_idx], axis=1)[tri_c]  # (T, 3 corners, 3 fields)
    used, first_line = np.unique(seg, return_index=True)
    name_of_state = {}
    for s in used[np.argsort(first_line, kind="stable")].tolist():
        o_nm, g_nm, m_nm = states[s]
        name = m_nm or g_nm or o_nm or "mesh"
        name_of_state[s] = name
        if name not in part_node:
            order.append(name)
            if m_nm:
                part_mtl[name] = m_nm
            part_node[name] = g_nm or o_nm or name
    part_of_state = np.full(len(states), -1, np.int64)
    for s, name in name_of_state.items():
        part_of_state[s] = order.index(name)
    part_of_tri = part_of_state[seg][line_of_tri]
    if len(part_of_tri) < 2 or np.all(part_of_tri[1:] >= part_of_tri[:-1]):  # parts in blocks: views
        cuts = np.searchsorted(part_of_tri, np.arange(len(order) + 1))
        for p, name in enumerate(order):
            tris[name] = np.ascontiguousarray(tri_v[cuts[p] : cuts[p + 1]])
            corners[name] = tri_w[cuts[p] : cuts[p + 1]].reshape(-1, 3)
        return order, tris, corners, part_mtl, part_node
    for p, name in enumerate(order):
        sel = part_of_tri == p
        tris[name] = np.ascontiguousarray(tri_v[sel])
        corners[name] = tri_w[sel].reshape(-1, 3)
    return order, tris, corners, part_mtl, part_node


def _scan_obj_bytes(raw: bytes) -> _ObjScan | None:
    """Read an OBJ file's bytes with a few passes over the whole buffer, or say None.

    The approach (and the ones tried before it) is described above. Lines are classified by
    their first bytes; runs of ``v``, ``vt``, ``vn`` and ``f`` lines are joined per kind and
    parsed in one call each, with the number of positions (UVs, normals) defined before each run
    of faces taken from the runs before it, so relative indices and interleaved files read as in
    :func:`_scan_obj_general`. The other lines (``o``, ``g``, ``usemtl``, ``mtllib``, ...) go
    through the same state machine as there.

    Parameters
    ----------
    raw : bytes
        The file's bytes.

    Returns
    -------
    _ObjScan or None
        Field for field what :func:`_scan_obj_general` returns; None for anything these passes
        do not cover (non-ASCII bytes, control characters other than tab and CRLF, anything
        :func:`_scan_obj_fast` would not take, many alternations of line kinds), which the line
        readers then read or report.
    """
    if not raw or not raw.isascii():
        return None
    buf = np.frombuffer(raw, np.uint8)
    pieces, n_ctrl, n_tab = [], 0, 0
    for s in range(0, len(buf), _LINE_CHUNK):
        c = buf[s : s + _LINE_CHUNK]
        pieces.append(np.flatnonzero(c == 10) + s)
        n_ctrl += int(np.count_nonzero(c < 32))
        n_tab += int(np.count_nonzero(c == 9))
    nl = np.concatenate(pieces)
    del pieces
    if n_ctrl != len(nl) + n_tab:
        n_cr = raw.count(b"\r")
        if n_cr and n_ctrl == len(nl) + n_tab + n_cr and raw.count(b"\r\n") == n_cr:
            return _scan_obj_bytes(raw.replace(b"\r\n", b"\n"))  # CRLF: the CR is trailing space
        return None  # lone CR, vertical tab, form feed, ...: str.splitlines ends lines there
    if raw.endswith(b"\n"):
        ends = nl
        starts = np.concatenate(([0], nl[:-1] + 1))
    else:
        ends = np.concatenate((nl, [len(buf)]))
        starts = np.concatenate(([0], nl + 1))
    del nl
    last = len(buf) - 1

    def byte_at(k: int) -> np.ndarray:
        at = starts + k
        return np.where(at < ends, buf[np.minimum(at, last)], 0)

    c0, c1 = byte_at(0), byte_at(1)
    kind = np.full(len(starts), _OTHER, np.int8)
    kind[np.isin(c0, _BLANK_OR_COMMENT)] = _SKIP
    is_v = c0 == ord("v")
    kind[is_v & (c1 == 32)] = _V
    c2 = byte_at(2)
    kind[is_v & (c1 == ord("t")) & (c2 == 32)] = _VT
    kind[is_v & (c1 == ord("n")) & (c2 == 32)] = _VN
    kind[(c0 == ord("f")) & (c1 == 32)] = _F
    del c0, c1, c2, is_v
    cut = np.flatnonzero(kind[1:] != kind[:-1]) + 1
    if len(cut) >= _MAX_RUNS:
        return None
    run_a = np.concatenate(([0], cut))
    run_b = np.concatenate((cut, [len(kind)]))
    run_kind = kind[run_a]
    run_len = run_b - run_a

    # o / g / usemtl / mtllib: the general reader's state machine on the few other lines
    obj_name, grp_name, mtl_name = "", "", ""
    change_at, states, mtllibs = [-1], [("", "", "")], []
    for i in np.flatnonzero(kind == _OTHER).tolist():
        tag, _, rest = raw[starts[i] : ends[i]].decode("ascii").strip().partition(" ")
        if tag in ("v", "vt", "vn", "f"):
            return None
        if tag == "mtllib":
            mtllibs.append(rest.strip())
            continue
        state = _obj_state(tag, rest, (obj_name, grp_name, mtl_name))
        if state is None:
            continue
        obj_name, grp_name, mtl_name = state
        change_at.append(i)
        states.append((obj_name, grp_name, mtl_name))
    del kind

    def block(k: int) -> tuple[bytes, int]:
        sel = np.flatnonzero(run_kind == k)
        view = memoryview(raw)
        pieces = [view[starts[run_a[r]] : ends[run_b[r] - 1]] for r in sel.tolist()]
        return b"\n".join(pieces), int(run_len[sel].sum())  # one copy

    got = []
    for k, tag, k_min, cols in ((_V, b"v", 3, 6), (_VT, b"vt", 1, 2), (_VN, b"vn", 3, 3)):
        blk, n = block(k)
        got.append(_bytes_numbers(blk, tag, n, k_min, cols))
        del blk
        if got[-1] is None:
            return None
    (vals, k), (tv, kt), (nv, _) = got
    del got
    V = np.ascontiguousarray(vals[:, :3])
    colours = None
    if k in (6, 7) and len(V):
        colours = np.ascontiguousarray(vals[:, 3:6])
    del vals
    uv = np.zeros((len(tv), 2))
    uv[:, : min(kt, 2)] = tv[:, :2]
    normals = np.ascontiguousarray(nv[:, :3])

    order: list[str] = []
    tris: dict[str, np.ndarray] = {}
    corners: dict[str, np.ndarray] = {}
    part_mtl: dict[str, str] = {}
    part_node: dict[str, str] = {}
    f_runs = np.flatnonzero(run_kind == _F)
    if len(f_runs):
        blk, n = block(_F)
        got_f = _bytes_faces(blk, n)
        del blk
        if got_f is None:
            return None
        nums, arity, form, nfield = got_f
        # per run of faces: positions (UVs, normals) defined before it, and its corners
        before = {}
        for t in (_V, _VT, _VN):
            own = np.where(run_kind == t, run_len, 0)
            before[t] = np.cumsum(own) - own
        line_end = np.cumsum(run_len[f_runs])
        corner_end = np.cumsum(arity)[line_end - 1]
        per_run = np.diff(np.concatenate(([0], corner_end)))

        def counts(t: int):
            c = before[t][f_runs]
            return int(c[0]) if np.all(c == c[0]) else np.repeat(c, per_run)

        v_idx = _resolve_all(nums[:, 0], counts(_V))
        if np.any(v_idx < 0):
            return None  # the general reader names the line
        t_idx = n_idx = np.full(len(nums), -1, np.int64)
        if form in (2, 4):
            t_idx = _resolve_all(nums[:, 1], counts(_VT))
        if form in (3, 4):
            n_idx = _resolve_all(nums[:, nfield - 1], counts(_VN))
        del nums
        first_line = run_a[f_runs]
        seg = np.repeat(np.searchsorted(np.asarray(change_at), first_line, side="right") - 1, run_len[f_runs])
        order, tris, corners, part_mtl, part_node = _obj_groups(v_idx, t_idx, n_idx, arity, seg, states)
    return _ObjScan(
        V=V,
        colours=colours,
        uv=uv,
        normals=normals,
        order=order,
        tris=tris,
        corners=corners,
        part_mtl=part_mtl,
        part_node=part_node,
        mtllibs=mtllibs,
    )


def _scan_obj_fast(lines: list[str]) -> _ObjScan | None:
    """Read OBJ lines with a few vectorised passes, or say None for the general reader.

    Lines are sorted by their first characters; all ``v``, ``vt`` and ``vn`` lines are converted
    in one call each and all ``f`` lines in one more, with the number of positions (UVs, normals)
    defined before each face line taken from the line numbers, so relative indices and
    interleaved files read as in :func:`_scan_obj_general`. The few other lines (``o``, ``g``,
    ``usemtl``, ``mtllib``, ...) go through the same state machine as there.

    Parameters
    ----------
    lines : list of str
        The file's lines, stripped.

    Returns
    -------
    _ObjScan or None
        Field for field what :func:`_scan_obj_general` returns; None for anything the vectorised
        passes do not cover (mixed corner forms, polygons under 3 corners, tabs, comments after
        numbers, malformed lines, bad vertex indices), which the general reader then reads or
        reports.
    """
    if not lines or "\x00" in "".join(lines):  # a leading NUL would read as an empty line below
        return None
    head = np.array(lines, dtype="U3").view(np.uint32).reshape(len(lines), 3)
    c0, c1, c2 = head[:, 0], head[:, 1], head[:, 2]
    v_, t_, n_, f_, sp, hash_ = (ord(c) for c in "vtnf #")
    is_v = (c0 == v_) & (c1 == sp)
    is_vt = (c0 == v_) & (c1 == t_) & (c2 == sp)
    is_vn = (c0 == v_) & (c1 == n_) & (c2 == sp)
    is_f = (c0 == f_) & (c1 == sp)
    is_other = (c0 != 0) & (c0 != hash_) & ~(is_v | is_vt | is_vn | is_f)
    rows = np.array(lines, dtype=object)
    iv, it, inn, i_f = (np.flatnonzero(m) for m in (is_v, is_vt, is_vn, is_f))

    got_v = _fast_numbers(rows[iv].tolist(), "v", 3, 6)
    got_t = _fast_numbers(rows[it].tolist(), "vt", 1, 2)
    got_n = _fast_numbers(rows[inn].tolist(), "vn", 3, 3)
    if got_v is None or got_t is None or got_n is None:
        return None
    (vals, k), (tv, kt), (nv, _) = got_v, got_t, got_n
    V = np.ascontiguousarray(vals[:, :3])
    colours = None
    if k in (6, 7) and len(V):
        colours = np.ascontiguousarray(vals[:, 3:6])
    uv = np.zeros((len(tv), 2))
    uv[:, : min(kt, 2)] = tv[:, :2]
    normals = np.ascontiguousarray(nv[:, :3])

    # o / g / usemtl / mtllib: the general reader's state machine on the few other lines
    obj_name, grp_name, mtl_name = "", "", ""
    change_at, states, mtllibs = [-1], [("", "", "")], []
    for i in np.flatnonzero(is_other).tolist():
        tag, _, rest = lines[i].partition(" ")
        if tag in ("v", "vt", "vn", "f"):
            return None
        if tag == "mtllib":
            mtllibs.append(rest.strip())
            continue
        state = _obj_state(tag, rest, (obj_name, grp_name, mtl_name))
        if state is None:
            continue
        obj_name, grp_name, mtl_name = state
        change_at.append(i)
        states.append((obj_name, grp_name, mtl_name))

    order: list[str] = []
    tris: dict[str, np.ndarray] = {}
    corners: dict[str, np.ndarray] = {}
    part_mtl: dict[str, str] = {}
    part_node: dict[str, str] = {}
    if len(i_f):
        got_f = _fast_faces(rows[i_f].tolist())
        if got_f is None:
            return None
        refs, arity, form = got_f
        n_before = np.repeat(np.searchsorted(iv, i_f), arity)  # positions defined before each corner
        v_idx = _resolve_refs(refs[:, 0], n_before)
        if np.any(v_idx < 0):
            return None  # the general reader names the line
        t_idx = np.full(len(refs), -1, np.int64)
        n_idx = np.full(len(refs), -1, np.int64)
        if form in (2, 4):
            t_idx = _resolve_refs(refs[:, 1], np.repeat(np.searchsorted(it, i_f), arity))
        if form in (3, 4):
            n_idx = _resolve_refs(refs[:, 2], np.repeat(np.searchsorted(inn, i_f), arity))
        seg = np.searchsorted(np.asarray(change_at), i_f, side="right") - 1  # the state at each line
        order, tris, corners, part_mtl, part_node = _obj_groups(v_idx, t_idx, n_idx, arity, seg, states)
    return _ObjScan(
        V=V,
        colours=colours,
        uv=uv,
        normals=normals,
        order=order,
        tris=tris,
        corners=corners,
        part_mtl=part_mtl,
        part_node=part_node,
        mtllibs=mtllibs,
    )


def _parse_obj(
    text: str | bytes, where: str, base: Path | None = None, *, fast: bool = True, files: list | None = None
) -> Mesh:
    """Parse OBJ text. Positions are the ``v`` lines in order; ``vt``/``vn``/``usemtl``/``mtllib``
    (MTL files looked up in ``base``) and ``v x y z r g b`` colours go into :class:`MeshAssets`.

    Parameters
    ----------
    text : str or bytes
        The file's text, or its bytes (decoded as UTF-8, else Latin-1, where the line readers
        need text).
    where : str
        Source for messages.
    base : Path or None
        Folder of the OBJ (MTL and texture files are looked up there).
    fast : bool, default True
        Try the vectorised readers first (:func:`_scan_obj_bytes`, then :func:`_scan_obj_fast`;
        same result); False reads line by line.
    files : list, optional
        Gains the MTL and texture files read.

    Returns
    -------
    Mesh
    """
    scan = None
    if fast:  # the whole-buffer reader on ASCII files; the line readers on the rest
        raw = text if isinstance(text, bytes) else text.encode("ascii") if text.isascii() else b""
        scan = _scan_obj_bytes(raw)
        del raw
    if scan is None:
        if isinstance(text, bytes):
            try:
                text = text.decode("utf-8")
            except UnicodeDecodeError:
                text = text.decode("latin-1")
        lines = list(map(str.strip, text.splitlines()))
        scan = _scan_obj_fast(lines) if fast else None
        if scan is None:
            scan = _scan_obj_general(lines, where)
        del lines
    plist = [(nm, scan.tris[nm]) for nm in scan.order]
    return Mesh(V=scan.V, parts=plist, source=where, assets=_obj_assets(scan, base, where, files))


def _gltf_buffers(gltf, path: Path) -> list[bytes]:
    import base64

    out = []
    for i, buf in enumerate(gltf.buffers):
        uri = buf.uri
        if uri is None:
            out.append(gltf.binary_blob() or b"" if i == 0 else b"")
        elif uri.startswith("data:"):
            out.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            from urllib.parse import unquote

            f = path.parent / unquote(uri)
            out.append(f.read_bytes() if f.is_file() else b"")
    return out


def _gltf_image(gltf, buffers: list[bytes], path: Path, index: int, notes: list) -> Image | None:
    import base64
    from urllib.parse import unquote

    im = gltf.images[index]
    name = im.name or (im.uri if im.uri and not im.uri.startswith("data:") else f"image{index}")
    if im.bufferView is not None:
        bv = gltf.bufferViews[im.bufferView]
        start = bv.byteOffset or 0
        data = buffers[bv.buffer][start : start + bv.byteLength]
    elif im.uri and im.uri.startswith("data:"):
        data = base64.b64decode(im.uri.split(",", 1)[1])
    elif im.uri:
        f = path.parent / unquote(im.uri)
        if not f.is_file():
            notes.append(f"{path}: texture image {im.uri!r} not found; dropped")
            return None
        data = f.read_bytes()
    else:
        return None
    return _as_web_image(bytes(data), name, notes)


def _gltf_assets(path: Path, entries: list, gltf) -> MeshAssets | None:
    """Surface data of the primitives trimesh loaded: ``entries`` are (node name, 4x4 transform,
    untransformed vertices, faces) per trimesh geometry, matched to glTF primitives by positions;
    ``gltf`` is the file read by pygltflib (None if it could not be)."""
    from .gltf_read import _accessor

    if gltf is None:
        return None
    try:
        buffers = _gltf_buffers(gltf, path)
    except Exception:
        return None
    blob_of = {}

    def acc(i):
        if i is None:
            return None
        if i not in blob_of:
            a = gltf.accessors[i]
            bv = gltf.bufferViews[a.bufferView] if a.bufferView is not None else None
            blob_of[i] = _accessor(gltf, buffers[bv.buffer] if bv else b"", i)
        return blob_of[i]

    prims = [p for m in gltf.meshes for p in m.primitives if p.mode in (None, 4)]
    notes: list[str] = []
    images: list[Image] = []
    image_map: dict[int, int | None] = {}
    mat_cache: dict[int, Material] = {}

    def material(mi):
        if mi is None:
            return None
        if mi in mat_cache:
            return mat_cache[mi]
        m = gltf.materials[mi]
        pbr = m.pbrMetallicRoughness
        img, tc, sampler = None, 0, None
        if pbr is not None and pbr.baseColorTexture is not None:
            tex = gltf.textures[pbr.baseColorTexture.index]
            tc = int(pbr.baseColorTexture.texCoord or 0)
            if tex.source is not None:
                if tex.source not in image_map:
                    got = _gltf_image(gltf, buffers, path, tex.source, notes)
                    image_map[tex.source] = None if got is None else len(images)
                    if got is not None:
                        images.append(got)
                img = image_map[tex.source]
            if tex.sampler is not None:
                s = gltf.samplers[tex.sampler]
                sampler = {k: getattr(s, k) for k in ("magFilter", "minFilter", "wrapS", "wrapT")}
                sampler = {k: int(v) for k, v in sampler.items() if v is not None}
        colour = None
        if pbr is not None and pbr.baseColorFactor is not None:
            colour = tuple(float(c) for c in pbr.baseColorFactor)
        mat_cache[mi] = Material(
            name=m.name or f"material{mi}",
            base_color=colour if colour is not None else (1.0, 1.0, 1.0, 1.0),
            image=img,
            texcoord=tc,
            metallic=None if pbr is None or pbr.metallicFactor is None else float(pbr.metallicFactor),
            roughness=None if pbr is None or pbr.roughnessFactor is None else float(pbr.roughnessFactor),
            alpha_mode=m.alphaMode,
            alpha_cutoff=None if m.alphaCutoff is None else float(m.alphaCutoff),
            double_sided=bool(m.doubleSided),
            sampler=sampler,
        )
        return mat_cache[mi]

    k = sum(len(v) for _, _, v, _ in entries)
    uv = [np.zeros((k, 2)), np.zeros((k, 2))]
    has = {"uv0": False, "uv1": False, "nrm": False, "col": False}
    nrm = np.zeros((k, 3))
    col = np.ones((k, 4))
    materials, names, mats4 = [], [], []
    off = 0
    for node, T, v, _f in entries:
        match = None
        for p in prims:
            pos = acc(p.attributes.POSITION)
            if pos is not None and pos.shape == v.shape and np.array_equal(pos.astype(np.float64), v):
                match = p
                break
        sl = slice(off, off + len(v))
        off += len(v)
        names.append(str(node))
        mats4.append(np.asarray(T, dtype=np.float64))
        if match is None:
            materials.append(None)
            notes.append(f"{path}: node {node!r}: primitive not identified; its surface data is dropped")
            continue
        a = match.attributes
        for j, key in ((0, "TEXCOORD_0"), (1, "TEXCOORD_1")):
            t = acc(getattr(a, key))
            if t is not None:
                uv[j][sl] = t[:, :2]
                has[f"uv{j}"] = True
        if a.NORMAL is not None:
            N = acc(a.NORMAL).astype(np.float64) @ np.linalg.inv(np.asarray(T)[:3, :3])  # inverse transpose
            L = np.linalg.norm(N, axis=1)
            N[L > 1e-12] /= L[L > 1e-12, None]
            N[L <= 1e-12] = 0.0
            nrm[sl] = N
            has["nrm"] = True
        if a.COLOR_0 is not None:
            c = acc(a.COLOR_0).astype(np.float64)
            col[sl, : c.shape[1]] = np.clip(c, 0.0, 1.0)
            has["col"] = True
        materials.append(material(match.material))
    assets = MeshAssets(
        vertex=np.arange(k, dtype=np.int64),
        faces=tuple(f for _, _, _, f in entries),  # replaced by the caller (offsets)
        uv0=uv[0] if has["uv0"] else None,
        uv1=uv[1] if has["uv1"] else None,
        normals=nrm if has["nrm"] else None,
        colors=col if has["col"] else None,
        materials=tuple(materials),
        images=tuple(images),
        node_names=tuple(names),
        node_matrices=tuple(mats4),
        notes=tuple(notes),
    )
    return assets if assets.has_surface else None


def _world_matrices(graph) -> dict:
    """Global transform of every geometry node of a trimesh scene graph, as the file gives it.

    Parameters
    ----------
    graph : trimesh.scene.transforms.SceneGraph

    Returns
    -------
    dict of node name to (4, 4) float64
        The product of the node matrices (glTF: ``matrix`` or T * R * S) from the root down.

    Notes
    -----
    ``graph[node]`` is not used because trimesh "repairs" a matrix within 1e-5 of a rigid one to that
    rigid one, so a node scale of 1.0000001 (LeePerrySmith.glb) would be dropped.
    """
    parent = {}
    for a, b, data in graph.to_edgelist():
        parent[b] = (a, np.asarray(data.get("matrix", np.eye(4)), dtype=np.float64))
    done = {graph.base_frame: np.eye(4)}

    def world(node):
        chain = []
        while node not in done:
            up, M = parent[node]
            chain.append((node, M))
            node = up
        T = done[node]
        for nd, M in reversed(chain):
            T = done[nd] = T @ M
        return T

    return {n: world(n) for n in graph.nodes_geometry}


def _gltf_part_names(gltf, graph, frames: list[str]) -> list[tuple[str, str]] | None:
    """Part and node names of trimesh's geometry frames of a glTF scene, from the file's own names.

    trimesh names a frame after its node, made unique (``Head``, ``Head_1``, ...), and gives each
    primitive of a mesh with several primitives a frame of its own (``Head_2``, ``Head_1_3``); those
    names say nothing to the user. Here a part is named after its glTF node (else its mesh, else
    ``node<i>``), with ``.<material name>`` (else ``.<primitive index>``) when the node's mesh has
    several primitives, and ``_2``, ``_3``, ... for repeats (instanced meshes).

    Parameters
    ----------
    gltf : pygltflib.GLTF2
    graph : trimesh.scene.transforms.SceneGraph
        The scene trimesh loaded from the same file.
    frames : list of str
        trimesh's geometry frames, in the order of the parts.

    Returns
    -------
    list of (part name, node name) or None
        None when a frame cannot be traced to a glTF node (trimesh's names are kept then).
    """
    from trimesh.util import unique_name

    index: dict[str, int] = {}
    counts: dict = {}
    for i, node in enumerate(gltf.nodes):  # trimesh's frame name of every node, as trimesh makes it
        index[unique_name(node.name if node.name is not None else str(i), index, counts=counts)] = i
    parent = {b: a for a, b, _ in graph.to_edgelist()}
    out, seen_in_node, used = [], {}, {}
    for frame in frames:
        i = index.get(frame)
        own = (
            i is not None
            and gltf.nodes[i].mesh is not None
            and len(gltf.meshes[gltf.nodes[i].mesh].primitives) == 1
        )
        if not own:  # a primitive's frame under its node's frame
            i = index.get(parent.get(frame))
        if i is None or gltf.nodes[i].mesh is None or gltf.nodes[i].mesh >= len(gltf.meshes):
            return None
        node, mesh = gltf.nodes[i], gltf.meshes[gltf.nodes[i].mesh]
        node_name = node.name or mesh.name or f"node{i}"
        prims = [p for p in mesh.primitives if p.mode in (None, 4)]
        part = node_name
        if len(mesh.primitives) > 1:
            j = seen_in_node[i] = seen_in_node.get(i, -1) + 1
            mi = prims[j].material if j < len(prims) else None
            mat = gltf.materials[mi].name if mi is not None and mi < len(gltf.materials) else None
            part = f"{node_name}.{mat or j}"
        n = used[part] = used.get(part, 0) + 1
        out.append((part if n == 1 else f"{part}_{n}", node_name))
    return out


def _load_trimesh(path: Path) -> Mesh:
    import trimesh

    try:
        loaded = trimesh.load(str(path), process=False, force=None)
    except Exception as exc:  # trimesh raises many types on junk input
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise FacebonesError(
            f"{path}: could not be read as a {path.suffix[1:].upper()} mesh ({msg}); check the file"
        ) from None
    geoms = []
    colours = None  # per-vertex colours of a single mesh (PLY, OFF)
    entries = []  # (node, transform, untransformed vertices, faces) for glTF surface data
    if isinstance(loaded, trimesh.Scene):
        world = _world_matrices(loaded.graph)
        for node in loaded.graph.nodes_geometry:
            _, gname = loaded.graph[node]
            T = world[node]
            g = loaded.geometry[gname]
            if isinstance(g, trimesh.Trimesh):
                v = trimesh.transform_points(np.asarray(g.vertices, np.float64), T)
                geoms.append((str(node), v, np.asarray(g.faces, np.int64)))
                entries.append((str(node), T, np.asarray(g.vertices, np.float64), geoms[-1][2]))
    elif isinstance(loaded, trimesh.Trimesh):
        geoms.append((path.stem, np.asarray(loaded.vertices, np.float64), np.asarray(loaded.faces, np.int64)))
        colours = _vertex_colours(loaded)
    elif hasattr(loaded, "vertices"):
        geoms.append((path.stem, np.asarray(loaded.vertices, np.float64), np.zeros((0, 3), np.int64)))
    gltf = None
    if path.suffix.lower() in (".glb", ".gltf") and entries and len(entries) == len(geoms):
        import pygltflib

        try:
            gltf = pygltflib.GLTF2.load(str(path))
        except Exception:
            gltf = None
        named = None if gltf is None else _gltf_part_names(gltf, loaded.graph, [e[0] for e in entries])
        if named is not None:
            geoms = [(part, v, f) for (part, _), (_, v, f) in zip(named, geoms, strict=True)]
            entries = [(node, *rest) for (_, node), (_, *rest) in zip(named, entries, strict=True)]
    Vs, parts, off = [], [], 0
    for name, v, f in geoms:
        Vs.append(v.reshape(-1, 3))
        parts.append((name, f.reshape(-1, 3) + off))
        off += len(v)
    V = np.concatenate(Vs, axis=0) if Vs else np.zeros((0, 3))
    assets = None
    if path.suffix.lower() in (".glb", ".gltf") and entries and len(entries) == len(geoms):
        assets = _gltf_assets(path, entries, gltf)
        if assets is not None:
            assets = dataclasses.replace(assets, faces=tuple(f for _, f in parts))
    elif colours is not None and len(colours) == len(V):
        assets = MeshAssets(vertex=np.arange(len(V)), faces=tuple(f for _, f in parts), colors=colours)
    axes = GLTF_AXES if path.suffix.lower() in (".glb", ".gltf") else None
    return Mesh(V=V, parts=parts, source=str(path), assets=assets, axes=axes)


def _vertex_colours(m) -> np.ndarray | None:
    """Linear RGBA (n, 4) in [0, 1] of a trimesh with vertex colours in the file (PLY, OFF), else None."""
    vis = getattr(m, "visual", None)
    if vis is None or getattr(vis, "kind", None) != "vertex":
        return None
    c = np.asarray(vis.vertex_colors, np.float64)
    if c.ndim != 2 or c.shape[1] < 3 or len(c) != len(m.vertices):
        return None
    c = c / 255.0
    rgb = _srgb_to_linear(c[:, :3])
    alpha = c[:, 3:4] if c.shape[1] > 3 else np.ones((len(c), 1))
    return np.hstack([rgb, alpha])


def load_mesh(path: str | os.PathLike) -> Mesh:
    """Read a head mesh from OBJ, PLY, STL, OFF, glTF/GLB (static), FBX (through Blender) or our NPZ.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Mesh
        Positions in file order and faces grouped by part; ``files`` lists every file read (the
        mesh, and its MTL / texture / buffer / image files). The file is only read.

    Raises
    ------
    FacebonesError
        Missing, unreadable, empty or malformed files, with the path in the message.
    """
    p = Path(path)
    if not p.exists():
        raise FacebonesError(f"{p}: no such file; give the path of a head mesh ({', '.join(SUPPORTED)})")
    if p.is_dir():
        raise FacebonesError(f"{p}: is a folder, not a mesh file")
    ext = "".join(p.suffixes[-2:]) if p.name.endswith(".obj.gz") else p.suffix.lower()
    if ext not in SUPPORTED and ext != ".obj.gz":
        raise FacebonesError(
            f"{p}: unknown mesh format {p.suffix or '(no extension)'!r}; use one of {', '.join(SUPPORTED)}"
        )
    if p.stat().st_size == 0:
        raise FacebonesError(f"{p}: the file is empty")
    if ext == ".npz":
        try:
            with np.load(p) as z:
                V = np.asarray(z["V"], np.float64)
                names = [str(s) for s in z["part_names"]]
                parts = [(nm, np.asarray(z[f"F{i}"], np.int64)) for i, nm in enumerate(names)]
        except Exception:
            raise FacebonesError(f"{p}: not a facebones mesh archive (needs V, part_names, F0...)") from None
        return Mesh(V=V, parts=parts, source=str(p), files=(str(p),))
    if ext in (".obj", ".obj.gz"):
        raw = p.read_bytes()
        if ext == ".obj.gz":
            import gzip

            raw = gzip.decompress(raw)
        if b"\x00" in raw[:4096]:
            raise FacebonesError(f"{p}: binary data in an OBJ file (OBJ is text); check the file")
        found: list[str] = []
        mesh = _parse_obj(raw, str(p), p.parent, files=found)  # decoded there, if the bytes reader declines
        return dataclasses.replace(mesh, files=(str(p), *dict.fromkeys(found)))
    if ext == ".fbx":
        return dataclasses.replace(_load_fbx(p), files=(str(p),))
    mesh = _load_trimesh(p)
    extra = _gltf_files(p) if ext in (".gltf", ".glb") else []
    return dataclasses.replace(mesh, files=(str(p), *dict.fromkeys(extra)))


def _gltf_files(path: Path) -> list[str]:
    """The external files a glTF names that exist next to it: buffers (``.bin``) and images."""
    import json
    import struct
    from urllib.parse import unquote

    try:
        with open(path, "rb") as fh:  # a GLB's JSON chunk only, not its binary one
            head = fh.read(20)
            if head[:4] == b"glTF":
                (n_js,) = struct.unpack_from("<I", head, 12)
                doc = json.loads(fh.read(n_js))
            else:
                doc = json.loads(head + fh.read())
    except (OSError, ValueError, struct.error, UnicodeDecodeError):
        return []
    out = []
    for key in ("buffers", "images"):
        entries = doc.get(key) if isinstance(doc, dict) else None
        for entry in entries if isinstance(entries, list) else []:
            uri = entry.get("uri") if isinstance(entry, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:"):
                f = path.parent / unquote(uri)
                if f.is_file():
                    out.append(str(f))
    return out


def _load_fbx(path: Path) -> Mesh:
    """FBX through Blender (``scripts/setup_blender.sh``): converted to a static GLB, then read as one."""

    from .blender.fbx import fbx_to_glb

    with tempfile.TemporaryDirectory() as tmp:
        glb = Path(tmp) / (path.stem + ".glb")
        fbx_to_glb(path, glb)
        mesh = _load_trimesh(glb)
    return dataclasses.replace(mesh, source=str(path))


def save_mesh_npz(mesh: Mesh, path: str | os.PathLike, *, dtype=np.float32) -> None:
    """Store a mesh compactly (used for the built-in demo head)."""
    arrays = {"V": mesh.V.astype(dtype), "part_names": np.array([n for n, _ in mesh.parts])}
    for i, (_, f) in enumerate(mesh.parts):
        arrays[f"F{i}"] = f.astype(np.int32)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)


