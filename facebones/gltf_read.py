"""Read facebones GLB files back into arrays, and pose / skin a rig with numpy.

:func:`read_glb` understands the layout written by :func:`facebones.export.build_glb`
(one skinned mesh, one skin); it reads accessors generically (byte stride, normalised
integers, sparse storage), so it also copes with files re-saved by other tools as long as they keep one
skin. :func:`pose_globals` and :func:`skin_vertices` are the forward kinematics and linear
blend skinning used by tests and later stages. Quaternions are ``(x, y, z, w)`` as in glTF.

:func:`read_character` reads any rigged glTF scene (the output of ``facebones rig CHARACTER.glb``:
several skinned and rigid meshes, a body skeleton, body and face animations) into what
:mod:`facebones.render` draws, with its head region and a head frame; :func:`character_pose` poses
it by any of its animations. :func:`read_for_render` picks :func:`read_glb` for facebones' head rigs
and :func:`read_character` for everything else.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pygltflib as gl

from facebones.errors import FacebonesError
from facebones.kinematics import (  # noqa: F401  (pose_globals … trs_matrix: re-exported here)
    chain,
    pose_globals,
    quat_to_matrix,
    rest_offsets,
    rotations,
    skin_vertices,
    trs_matrix,
)

__all__ = [
    "read_glb",
    "pose_globals",
    "skin_vertices",
    "quat_to_matrix",
    "trs_matrix",
    "read_for_render",
    "read_character",
    "character_pose",
]

_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])
_NORM_DIV = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}


# ----------------------------------------------------------------------------- reading


def _rows(gltf: gl.GLTF2, blob: bytes, view: int, offset: int, count: int, dtype, width: int) -> np.ndarray:
    """``count`` rows of ``width`` values of ``dtype`` from a buffer view (honouring its byteStride)."""
    bv = gltf.bufferViews[view]
    start = (bv.byteOffset or 0) + (offset or 0)
    elem = dtype.itemsize * width
    stride = bv.byteStride or elem
    if count == 0:
        return np.zeros((0, width), dtype=dtype)
    raw = np.frombuffer(blob, dtype=np.uint8, count=stride * (count - 1) + elem, offset=start)
    rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def _accessor(gltf: gl.GLTF2, blob: bytes, index: int) -> np.ndarray:
    acc = gltf.accessors[index]
    width = _WIDTH[acc.type]
    dtype = np.dtype(_DTYPES[acc.componentType])
    if acc.type in ("MAT2", "MAT3") and dtype.itemsize < 4:
        raise FacebonesError(f"accessor {index}: padded small-int matrices are not supported")
    if acc.bufferView is None:  # zeros, unless sparse values override them
        out = np.zeros((acc.count, width), dtype=dtype)
    else:
        out = _rows(gltf, blob, acc.bufferView, acc.byteOffset, acc.count, dtype, width)
    sp = acc.sparse
    if sp is not None and sp.count:
        idx_dtype = np.dtype(_DTYPES[sp.indices.componentType])
        idx = _rows(gltf, blob, sp.indices.bufferView, sp.indices.byteOffset, sp.count, idx_dtype, 1)[:, 0]
        if idx.size and int(idx.max()) >= acc.count:
            raise FacebonesError(f"accessor {index}: sparse indices exceed its {acc.count} elements")
        out = out.copy()
        out[idx.astype(np.int64)] = _rows(
            gltf, blob, sp.values.bufferView, sp.values.byteOffset, sp.count, dtype, width
        )
    if acc.normalized:
        out = np.maximum(out.astype(np.float64) / _NORM_DIV[acc.componentType], -1.0)
    return out[:, 0] if width == 1 else out


def _node_local(node: gl.Node) -> np.ndarray:
    if node.matrix is not None:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T
    return trs_matrix(
        None if node.translation is None else np.asarray(node.translation, dtype=np.float64),
        None if node.rotation is None else np.asarray(node.rotation, dtype=np.float64),
        None if node.scale is None else np.asarray(node.scale, dtype=np.float64),
    )


def _load(data: bytes) -> tuple[gl.GLTF2, bytes, dict]:
    if len(data) < 20 or data[:4] != b"glTF":
        raise FacebonesError("not a GLB file (missing 'glTF' magic)")
    gltf = gl.GLTF2.load_from_bytes(bytes(data))
    blob = gltf.binary_blob() or b""
    # The raw JSON too: pygltflib drops empty values inside extras.
    (json_len,) = np.frombuffer(data, dtype="<u4", count=1, offset=12)
    raw = json.loads(bytes(data[20 : 20 + int(json_len)]).decode("utf-8"))
    return gltf, blob, raw


def read_glb(data: bytes) -> dict:
    """Parse a skinned GLB (as written by :func:`facebones.export.build_glb`) into arrays.

    Parameters
    ----------
    data : bytes
        The GLB file contents.

    Returns
    -------
    dict
        ``V`` (n, 3) float32 positions; ``normals`` (n, 3) float32 or None;
        ``parts`` list of ``(name, F (m, 3) int64)`` in primitive order;
        ``joint_names`` list of b str (skin order); ``joint_parents`` (b,) int64 (index
        into the skin's joints, ``-1`` for a root); ``joint_positions`` (b, 3) float64
        GLOBAL rest positions from the node transforms; ``rest_local_translations``
        (b, 3) float64; ``joints`` (n, 4) int64; ``weights`` (n, 4) float32;
        ``inverse_bind_matrices`` (b, 4, 4) float64; ``clips`` mapping each animation name
        to ``{"times" (t,), "joints" (j,), "rotations" (t, j, 4) | None,
        "translations" (t, j, 3) | None, "scales" (t, j, 3) | None}`` (``joints`` lists
        every joint with any channel; paths a joint lacks are filled with its rest value);
        ``extras`` the scene's (or else the asset's) extras dict; ``generator`` str;
        ``texcoord_0`` / ``texcoord_1`` (n, 2) float32 or None; ``colors`` (n, 3|4) or None;
        ``materials`` list of dicts (``name``, ``base_color`` (4,), ``metallic``, ``roughness``,
        ``image`` index into ``images`` or None, ``texcoord``, ``alpha_mode``, ``double_sided``);
        ``part_materials`` material index per part; ``images`` list of dicts (``name``,
        ``mime_type``, ``data`` bytes of an embedded image or None, ``uri``); ``vertex_map``
        (n,) int64 input vertex of each vertex (``mesh.extras.facebones_vertex_map``) or None;
        ``mesh_extras`` dict; ``morphs`` list of ``(name, D (n_in, 3) float32)``, the morph targets'
        ``POSITION`` displacements in *input-vertex* order (through ``vertex_map`` when present, so
        ``n_in = vertex_map.max() + 1``, the first written copy of each input vertex; else the
        ``n`` written vertices), named by ``mesh.extras.targetNames`` (else ``target<i>``), in
        target order; ``[]`` without targets. This is the ``morphs=`` input of
        :func:`facebones.export.build_glb`; ``limits`` ``{joint name: entry}`` from the joint
        nodes' ``extras.limits`` (:mod:`facebones.limits`), None when the file has none.

    Raises
    ------
    FacebonesError
        If the file is not GLB, lacks exactly one skinned mesh, or its primitives do not share
        their vertex attributes and morph targets.
    """
    gltf, blob, raw = _load(data)
    mesh_nodes = [i for i, nd in enumerate(gltf.nodes) if nd.mesh is not None and nd.skin is not None]
    if len(mesh_nodes) != 1 or len(gltf.skins) != 1:
        raise FacebonesError(
            f"expected one skinned mesh node and one skin, found {len(mesh_nodes)} and {len(gltf.skins)}"
        )
    mesh = gltf.meshes[gltf.nodes[mesh_nodes[0]].mesh]
    skin = gltf.skins[gltf.nodes[mesh_nodes[0]].skin]

    # --- mesh: all primitives must share the vertex attributes
    first = mesh.primitives[0].attributes
    _keys = ("POSITION", "NORMAL", "JOINTS_0", "WEIGHTS_0", "TEXCOORD_0", "TEXCOORD_1", "COLOR_0")
    key = tuple(getattr(first, s) for s in _keys)
    targets = _target_positions(mesh.primitives[0])
    parts = []
    part_materials = []
    for k, prim in enumerate(mesh.primitives):
        a = prim.attributes
        part_materials.append(prim.material)
        if tuple(getattr(a, s) for s in _keys) != key:
            raise FacebonesError("primitives do not share their vertex attributes; not a facebones file")
        if _target_positions(prim) != targets:
            raise FacebonesError("primitives do not share their morph targets; not a facebones file")
        if prim.mode not in (None, gl.TRIANGLES):
            raise FacebonesError(f"primitive {k} is not a triangle list")
        F = _accessor(gltf, blob, prim.indices).astype(np.int64).reshape(-1, 3)
        pname = (prim.extras or {}).get("name")
        if pname is None and prim.material is not None:
            pname = gltf.materials[prim.material].name
        parts.append((pname if pname is not None else f"part{k}", F))
    V = _accessor(gltf, blob, first.POSITION).astype(np.float32)
    normals = None if first.NORMAL is None else _accessor(gltf, blob, first.NORMAL).astype(np.float32)
    joints = _accessor(gltf, blob, first.JOINTS_0).astype(np.int64)
    weights = _accessor(gltf, blob, first.WEIGHTS_0).astype(np.float32)
    uvs = [None if i is None else _accessor(gltf, blob, i).astype(np.float32) for i in key[4:6]]
    colors = None if first.COLOR_0 is None else _accessor(gltf, blob, first.COLOR_0).astype(np.float32)
    materials, images = _materials(gltf, blob)
    mesh_extras = (raw.get("meshes") or [{}])[gltf.nodes[mesh_nodes[0]].mesh].get("extras") or {}
    vmap = mesh_extras.get("facebones_vertex_map")
    vmap = None if vmap is None else np.asarray(vmap, dtype=np.int64)
    morphs = _morphs(gltf, blob, targets, mesh_extras.get("targetNames"), vmap, len(V))

    # --- skeleton
    joint_nodes = list(skin.joints)
    b = len(joint_nodes)
    node_to_joint = {nd: j for j, nd in enumerate(joint_nodes)}
    node_parent = {c: p for p, nd in enumerate(gltf.nodes) for c in (nd.children or [])}
    local = np.stack([_node_local(gltf.nodes[nd]) for nd in joint_nodes])
    glob = {}

    def global_of(nd: int) -> np.ndarray:
        if nd not in glob:
            p = node_parent.get(nd)
            L = _node_local(gltf.nodes[nd])
            glob[nd] = L if p is None else global_of(p) @ L
        return glob[nd]

    G = np.stack([global_of(nd) for nd in joint_nodes])
    parents = np.full(b, -1, dtype=np.int64)
    for j, nd in enumerate(joint_nodes):
        p = node_parent.get(nd)
        while p is not None and p not in node_to_joint:  # skip non-joint ancestors
            p = node_parent.get(p)
        if p is not None:
            parents[j] = node_to_joint[p]
    if skin.inverseBindMatrices is not None:
        ibm = _accessor(gltf, blob, skin.inverseBindMatrices).astype(np.float64).reshape(b, 4, 4)
        ibm = ibm.transpose(0, 2, 1)  # column-major storage
    else:
        ibm = np.tile(np.eye(4), (b, 1, 1))

    # --- animations
    clips: dict[str, dict] = {}
    for a, anim in enumerate(gltf.animations):
        cname = anim.name if anim.name is not None else f"animation{a}"
        times = None
        tracks: dict[str, dict[int, np.ndarray]] = {"rotation": {}, "translation": {}, "scale": {}}
        for ch in anim.channels:
            smp = anim.samplers[ch.sampler]
            t = _accessor(gltf, blob, smp.input).astype(np.float64)
            if times is None:
                times = t
            elif t.shape != times.shape or not np.array_equal(t, times):
                raise FacebonesError(f"animation {cname!r}: channels use different key times")
            if ch.target.node not in node_to_joint or ch.target.path not in tracks:
                continue
            tracks[ch.target.path][node_to_joint[ch.target.node]] = _accessor(gltf, blob, smp.output).astype(
                np.float64
            )
        animated = sorted(set().union(*(d.keys() for d in tracks.values())))
        if times is None or not animated:
            continue
        clip = {"times": times, "joints": np.asarray(animated, dtype=np.int64)}
        for path, out_key in (
            ("rotation", "rotations"),
            ("translation", "translations"),
            ("scale", "scales"),
        ):
            if not tracks[path]:
                clip[out_key] = None
                continue
            cols = []
            for j in animated:
                if j in tracks[path]:
                    cols.append(tracks[path][j])
                else:  # joint animated on another path: hold this one at rest
                    rest = {"rotation": _IDENTITY_Q, "translation": local[j, :3, 3], "scale": np.ones(3)}[
                        path
                    ]
                    cols.append(np.broadcast_to(rest, (len(times), rest.shape[0])))
            clip[out_key] = np.stack(cols, axis=1)
        clips[cname] = clip

    scene = raw.get("scenes", [{}])[raw.get("scene", 0)] if raw.get("scenes") else {}
    extras = scene.get("extras") or raw.get("asset", {}).get("extras") or {}
    return {
        "V": V,
        "normals": normals,
        "parts": parts,
        "joint_names": [gltf.nodes[nd].name for nd in joint_nodes],
        "joint_parents": parents,
        "joint_positions": G[:, :3, 3].copy(),
        "rest_local_translations": local[:, :3, 3].copy(),
        "joints": joints,
        "weights": weights,
        "inverse_bind_matrices": ibm,
        "clips": clips,
        "extras": extras,
        "generator": gltf.asset.generator,
        "texcoord_0": uvs[0],
        "texcoord_1": uvs[1],
        "colors": colors,
        "materials": materials,
        "part_materials": part_materials,
        "images": images,
        "vertex_map": vmap,
        "mesh_extras": mesh_extras,
        "morphs": morphs,
        "limits": _limits(raw, joint_nodes),
    }


def _limits(raw: dict, joint_nodes: list) -> dict | None:
    """``{joint name: entry}`` from the joint nodes' ``extras.limits`` (:mod:`facebones.limits`),
    None when no joint node has any; a joint without an entry maps to None."""
    nodes = raw.get("nodes") or []
    entries = [((nodes[nd].get("extras") or {}).get("limits")) for nd in joint_nodes]
    if all(e is None for e in entries):
        return None
    return {nodes[nd].get("name", f"joint{nd}"): e for nd, e in zip(joint_nodes, entries, strict=True)}


def _target_positions(prim: gl.Primitive) -> list:
    """The POSITION accessor (or None) of each morph target (pygltflib loads targets as dicts)."""
    return [t.get("POSITION") if isinstance(t, dict) else t.POSITION for t in (prim.targets or [])]


def _morphs(gltf: gl.GLTF2, blob: bytes, targets: list, names, vmap: np.ndarray | None, n: int) -> list:
    """Morph targets as ``(name, D (n_in, 3) float32)`` in input-vertex order (see read_glb)."""
    if not targets:
        return []
    if (
        not isinstance(names, list)
        or len(names) != len(targets)
        or not all(isinstance(x, str) for x in names)
    ):
        names = [f"target{i}" for i in range(len(targets))]
    mapped = vmap is not None and len(vmap) == n and n > 0
    if mapped:
        first = np.unique(vmap, return_index=True)[1]  # first written copy of each input vertex
    out = []
    for name, acc in zip(names, targets, strict=True):
        if acc is None:  # a target without POSITION (e.g. NORMAL only): no displacement
            D = np.zeros((n, 3), np.float32)
        else:
            D = _accessor(gltf, blob, acc).astype(np.float32)
        if mapped and len(D) == n:
            full = np.zeros((int(vmap.max()) + 1, 3), np.float32)
            full[vmap[first]] = D[first]
            D = full
        out.append((name, D))
    return out


def _materials(gltf: gl.GLTF2, blob: bytes) -> tuple[list[dict], list[dict]]:
    """The file's materials (PBR base colour and texture) and its images (bytes, MIME type)."""
    images = []
    for im in gltf.images:
        data = None
        if im.bufferView is not None:
            bv = gltf.bufferViews[im.bufferView]
            data = bytes(blob[(bv.byteOffset or 0) : (bv.byteOffset or 0) + bv.byteLength])
        images.append({"name": im.name, "mime_type": im.mimeType, "data": data, "uri": im.uri})
    materials = []
    for m in gltf.materials:
        pbr = m.pbrMetallicRoughness or gl.PbrMetallicRoughness()
        tex = pbr.baseColorTexture
        source = None if tex is None else gltf.textures[tex.index].source
        materials.append(
            {
                "name": m.name,
                "base_color": np.asarray(pbr.baseColorFactor or [1.0, 1.0, 1.0, 1.0], dtype=np.float64),
                "metallic": 1.0 if pbr.metallicFactor is None else float(pbr.metallicFactor),
                "roughness": 1.0 if pbr.roughnessFactor is None else float(pbr.roughnessFactor),
                "image": source,
                "texcoord": None if tex is None else int(tex.texCoord or 0),
                "alpha_mode": m.alphaMode or "OPAQUE",
                "double_sided": bool(m.doubleSided),
            }
        )
    return materials, images


# ----------------------------------------------------------------------------- characters

#: Colour of a primitive without a material (sRGB, a light grey).
DEFAULT_COLOUR = (0.8, 0.8, 0.8)
#: Faces of a MASK / BLEND material whose sampled alpha is below this are not drawn (glTF's default
#: ``alphaCutoff``; a BLEND glass lens is then see-through).
ALPHA_CUTOFF = 0.5
#: Display gamma of the sRGB conversion of linear colour factors (as :mod:`facebones.render` uses).
DISPLAY_GAMMA = 2.2
#: Prefix of the face bones :func:`facebones.character.add_face_rig` adds (their names without it are
#: a head rig's: ``face_03_L``, ``lid_upper_L``, ``brow_L`` ...).
_FACE_PREFIX = "facebones_"
#: Shortest axis (share of the head region's size) a head frame is built from.
FRAME_EPS = 1e-6


def read_for_render(path: str | os.PathLike) -> dict:
    """Read a rig for :mod:`facebones.render`: a facebones head rig, or any rigged glTF character.

    A GLB with one skinned mesh and one skin whose joints rest unrotated and unscaled (what
    :func:`facebones.export.build_glb` writes, and the model :func:`facebones.render.pose_at` poses)
    is read by :func:`read_glb`, as before. Anything else with a skin (several skinned or rigid
    meshes, a body skeleton with rest rotations: the output of ``facebones rig CHARACTER.glb``, a
    ``.gltf`` / ``.vrm``) is read by :func:`read_character`.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.glb``, ``.gltf`` or ``.vrm`` file.

    Returns
    -------
    dict
        :func:`read_glb`'s dict, or :func:`read_character`'s (``kind == "character"``).

    Raises
    ------
    FacebonesError
        An unreadable or broken file, a file without a skin (not a rig), errors of :func:`read_glb`
        on a head rig. Messages start with the path.
    """
    from facebones.formats.gltf import parse_glb, read_scene

    p = Path(path)
    data = p.read_bytes()
    if data[:4] == b"glTF":
        doc, _ = parse_glb(data, str(p))
        if _is_head_rig(doc):
            return read_glb(data)
    scene = read_scene(p)
    if not scene.doc.get("skins"):
        raise FacebonesError(
            f"{p}: the file has no skin, so it is no rig; rig it first: facebones rig {p.name} -o rig.glb"
        )
    return read_character(scene)


def _is_head_rig(doc: dict) -> bool:
    """One skinned mesh node, one skin, joints at rest without rotation, scale or matrix."""
    nodes = doc.get("nodes") or []
    skinned = [n for n in nodes if "mesh" in n and "skin" in n]
    skins = doc.get("skins") or []
    if len(skinned) != 1 or len(skins) != 1:
        return False
    for j in skins[0].get("joints") or []:
        n = nodes[j] if 0 <= j < len(nodes) else {}
        if "matrix" in n:
            return False
        if np.abs(np.asarray(n.get("rotation", _IDENTITY_Q), np.float64) - _IDENTITY_Q).max() > 1e-9:
            return False
        if np.abs(np.asarray(n.get("scale", [1.0, 1.0, 1.0]), np.float64) - 1.0).max() > 1e-9:
            return False
    return True


def read_character(scene) -> dict:
    """A rigged glTF character (any scene with a skin) as :mod:`facebones.render` draws and poses it.

    Every triangle primitive of the scene's mesh nodes is drawn: skinned ones by linear blend
    skinning, rigid ones by their node's world transform (:meth:`facebones.scene.Scene.skinned_positions`).
    Colours are the materials' base colour factors times their base colour texture sampled at each
    triangle's centre; MASK / BLEND triangles whose alpha is below the cutoff are left out. The head
    is :func:`facebones.character.find_head`'s region (the vertices the head bone and its children
    carry, and rigid meshes below it); the head frame faces from the head region's centre toward its
    face bones (world +Y up, glTF's convention).

    Parameters
    ----------
    scene : facebones.scene.Scene or str or os.PathLike
        The character (read with :func:`facebones.formats.gltf.read_scene` when a path).

    Returns
    -------
    dict
        ``kind`` ``"character"``; ``scene`` the Scene; ``source`` str; ``V`` (n, 3) float64 rest
        positions of every drawn vertex (world coordinates, as an engine shows the rest pose);
        ``parts`` list of ``(F (m, 3) int64, colours (m, 3))`` per drawn primitive, indices into ``V``,
        sRGB colours in 0..1 (the ``parts`` :func:`facebones.render.render_view` takes); ``draw``
        list of ``(node, primitive, first row, rows)`` saying which rows of ``V`` each primitive
        fills; ``clips`` ``{name: {"animation": index, "times": (t,) float64 (every key time of its
        node channels, sorted), "nodes": list of animated node indices, "face": bool (every animated
        node is below the head bone: a face clip)}}``; ``head`` the head bone's node or None (no head
        found); ``head_subtree`` its nodes; ``head_vertices`` (k,) int64 rows of ``V`` in the head
        region (empty without a head); ``joint_names`` / ``joint_positions`` (b, 3) the nodes below
        the head bone that face framing uses, named as in a head rig (``face_03_L``, ``eye_L``,
        ``jaw`` ...); ``extras`` ``{"facebones": {"frame": {"x_width", "y_up", "z_forward"}}}`` the
        head frame; ``morphs`` ``[]``.

    Raises
    ------
    FacebonesError
        A path that cannot be read as glTF.
    """
    from facebones.character import find_head
    from facebones.formats.gltf import read_scene
    from facebones.scene import Scene

    if not isinstance(scene, Scene):
        scene = read_scene(scene)
    doc = scene.doc
    nodes = scene.nodes
    W = scene.world_matrices()
    V_list, parts, draw, rows = [], [], [], {}
    textures: dict = {}
    off = 0
    for node in _drawn_mesh_nodes(doc):
        mesh = doc["meshes"][nodes[node]["mesh"]]
        rests = scene.skinned_positions(node, W)
        for k, (prim, V) in enumerate(zip(mesh["primitives"], rests, strict=True)):
            if prim.get("mode", gl.TRIANGLES) != gl.TRIANGLES:
                continue
            if "indices" in prim:
                F = scene.accessor(prim["indices"], normalize=False).astype(np.int64).reshape(-1, 3)
            else:
                F = np.arange(len(V) - len(V) % 3, dtype=np.int64).reshape(-1, 3)
            F, C = _face_colours(scene, prim, F, textures)
            draw.append((node, k, off, len(V)))
            rows[(node, k)] = off
            V_list.append(np.asarray(V, np.float64))
            parts.append((F + off, C))
            off += len(V)
    V = np.concatenate(V_list) if V_list else np.zeros((0, 3))
    try:
        info = find_head(scene)
    except FacebonesError:  # no head to frame: sheets frame the top of the figure
        info = None
    head_rows = []
    names, positions = [], []
    if info is not None:
        for p in info.pieces:
            if (p["node"], p["prim"]) in rows:
                head_rows.append(rows[(p["node"], p["prim"])] + np.asarray(p["verts"], np.int64))
        own = {info.jaw: "jaw", info.eye_L: "eye_L", info.eye_R: "eye_R"}
        for j in info.subtree[1:]:
            nm = str(nodes[j].get("name", ""))
            nm = own.get(j) or (nm[len(_FACE_PREFIX) :] if nm.startswith(_FACE_PREFIX) else None)
            if nm is None and j in info.facial:  # the character's own facial bones frame its face too
                nm = f"face_{nodes[j].get('name', j)}"
            if nm:
                names.append(nm)
                positions.append(W[j][:3, 3])
    head_vertices = np.unique(np.concatenate(head_rows)) if head_rows else np.zeros(0, np.int64)
    return {
        "kind": "character",
        "scene": scene,
        "source": scene.source,
        "V": V,
        "parts": parts,
        "draw": draw,
        "clips": _character_clips(scene, set(info.subtree[1:]) if info else set()),
        "head": None if info is None else info.head,
        "head_subtree": [] if info is None else list(info.subtree),
        "head_vertices": head_vertices,
        "joint_names": names,
        "joint_positions": np.asarray(positions, np.float64).reshape(-1, 3),
        "extras": {"facebones": {"frame": _character_frame(V[head_vertices], names, positions)}},
        "morphs": [],
    }


def character_pose(character: dict, clip: str | None, t: float) -> np.ndarray:
    """Positions of a character's drawn vertices posed by animation ``clip`` at time ``t``.

    Parameters
    ----------
    character : dict
        From :func:`read_character`.
    clip : str or None
        Animation name (a key of ``character["clips"]``); ``None`` is the rest pose.
    t : float
        Seconds, clamped to the clip's key range (:meth:`facebones.scene.Scene.animation_pose`:
        linear, slerp, step).

    Returns
    -------
    (n, 3) float64
        Rows as ``character["V"]``.
    """
    scene = character["scene"]
    local = {}
    if clip is not None:
        c = character["clips"][clip]
        t = float(np.clip(t, c["times"][0], c["times"][-1]))
        local = scene.animation_pose(c["animation"], t)
    W = scene.world_matrices(local)
    out = np.empty_like(np.asarray(character["V"], np.float64))
    posed: dict[int, list] = {}
    for node, k, first, count in character["draw"]:
        if node not in posed:
            posed[node] = scene.skinned_positions(node, W)
        out[first : first + count] = posed[node][k]
    return out


def _drawn_mesh_nodes(doc: dict) -> list[int]:
    """Mesh nodes of the document's scene (every node when it names no scene), depth first."""
    nodes = doc.get("nodes") or []
    scenes = doc.get("scenes") or []
    if scenes:
        roots = list(scenes[doc.get("scene", 0)].get("nodes") or [])
    else:
        child = {c for n in nodes for c in n.get("children") or []}
        roots = [i for i in range(len(nodes)) if i not in child]
    out, stack, seen = [], roots[::-1], set()
    while stack:
        i = stack.pop()
        if i in seen:
            continue
        seen.add(i)
        if "mesh" in nodes[i]:
            out.append(i)
        stack.extend(reversed(nodes[i].get("children") or []))
    return out


def _texture_image(scene, index: int, cache: dict) -> np.ndarray | None:
    """Texture ``index``'s image as (h, w, 4) uint8 RGBA, None when it cannot be decoded."""
    if index in cache:
        return cache[index]
    import io

    from PIL import Image, UnidentifiedImageError

    doc = scene.doc
    img = None
    try:
        src = doc["textures"][index].get("source")
        im = doc["images"][src]
        data = None
        if "bufferView" in im:
            bv = doc["bufferViews"][im["bufferView"]]
            start = bv.get("byteOffset", 0)
            data = bytes(scene.buffers[bv.get("buffer", 0)][start : start + bv["byteLength"]])
        elif src in scene.images:
            data = scene.images[src][0]
        elif str(im.get("uri", "")).startswith("data:"):
            import base64

            data = base64.b64decode(im["uri"].partition(",")[2])
        if data is not None:
            with Image.open(io.BytesIO(data)) as pil:
                img = np.asarray(pil.convert("RGBA"))
    except (KeyError, IndexError, TypeError, ValueError, OSError, UnidentifiedImageError):
        img = None
    cache[index] = img
    return img


def _face_colours(scene, prim: dict, F: np.ndarray, textures: dict) -> tuple[np.ndarray, np.ndarray]:
    """A primitive's drawn triangles and their sRGB colours (m, 3): base colour factor times the base
    colour texture at each triangle's centre; MASK / BLEND triangles below the alpha cutoff dropped."""
    doc = scene.doc
    mats = doc.get("materials") or []
    if prim.get("material") is None or prim["material"] >= len(mats):
        return F, np.broadcast_to(np.asarray(DEFAULT_COLOUR), (len(F), 3))
    mat = mats[prim["material"]]
    pbr = mat.get("pbrMetallicRoughness") or {}
    factor = np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]), np.float64)
    C = np.tile(np.clip(factor[:3], 0, 1) ** (1 / DISPLAY_GAMMA), (len(F), 1))
    A = np.full(len(F), float(factor[3]))
    tex = pbr.get("baseColorTexture")
    key = f"TEXCOORD_{(tex or {}).get('texCoord', 0)}"
    if tex is not None and key in prim["attributes"] and len(F):
        img = _texture_image(scene, tex.get("index", -1), textures)
        if img is not None:
            uv = scene.accessor(prim["attributes"][key]).astype(np.float64)[F].mean(axis=1)
            h, w = img.shape[:2]
            x = np.clip((np.mod(uv[:, 0], 1.0) * w).astype(np.int64), 0, w - 1)
            y = np.clip((np.mod(uv[:, 1], 1.0) * h).astype(np.int64), 0, h - 1)  # glTF: v = 0 at the top
            texel = img[y, x].astype(np.float64) / 255.0
            C = C * texel[:, :3]
            A = A * texel[:, 3]
    mode = mat.get("alphaMode", "OPAQUE")
    if mode in ("MASK", "BLEND"):
        keep = A >= (float(mat.get("alphaCutoff", ALPHA_CUTOFF)) if mode == "MASK" else ALPHA_CUTOFF)
        F, C = F[keep], C[keep]
    return F, C


def _character_clips(scene, face_nodes: set) -> dict:
    """``{name: {"animation", "times", "nodes", "face"}}`` of the scene's animations with node channels."""
    out: dict[str, dict] = {}
    for a, anim in enumerate(scene.doc.get("animations") or []):
        times, animated = [], set()
        for ch in anim.get("channels") or []:
            node = ch.get("target", {}).get("node")
            if node is None or ch["target"].get("path") == "weights":
                continue
            animated.add(int(node))
            times.append(scene.accessor(anim["samplers"][ch["sampler"]]["input"]).astype(np.float64).ravel())
        if not animated:
            continue
        name = anim.get("name") or f"animation{a}"
        while name in out:
            name = f"{name}_{a}"
        out[name] = {
            "animation": a,
            "times": np.unique(np.concatenate(times)),
            "nodes": sorted(animated),
            "face": bool(face_nodes) and animated <= face_nodes,
        }
    return out


def _character_frame(head_V: np.ndarray, names: list, positions: list) -> dict:
    """The head frame: world +Y up (glTF's), the width axis from the face rig's right bones to their
    left twins (``eye_R`` → ``eye_L``, ``face_04_R`` → ``face_04_L`` ...: the face is symmetric even
    where the head turns at rest), forward across it toward the face; without twins, forward from the
    head region's centre toward its face bones; glTF's +Z without either."""
    up = np.array([0.0, 1.0, 0.0])
    fwd = np.array([0.0, 0.0, 1.0])
    scale = max(float(np.ptp(head_V, axis=0).max()), 1e-30) if len(head_V) else 1.0
    at = dict(zip(names, np.asarray(positions, np.float64).reshape(-1, 3), strict=True))
    twins = [at[nm[:-2] + "_L"] - at[nm] for nm in at if nm.endswith("_R") and nm[:-2] + "_L" in at]
    face = [p for nm, p in at.items() if nm.startswith(("face_", "eye_"))]
    width = np.sum(twins, axis=0) if twins else np.zeros(3)
    width[1] = 0.0
    if np.linalg.norm(width) > FRAME_EPS * scale:
        fwd = np.cross(width / np.linalg.norm(width), up)
    elif face and len(head_V):
        d = np.mean(face, axis=0) - (head_V.min(axis=0) + head_V.max(axis=0)) / 2
        d[1] = 0.0
        if np.linalg.norm(d) > FRAME_EPS * scale:
            fwd = d / np.linalg.norm(d)
    return {"x_width": np.cross(up, fwd).tolist(), "y_up": up.tolist(), "z_forward": fwd.tolist()}
