"""UVs, normals, materials and textures survive load_mesh -> rig -> build_glb -> read_glb (issue 10)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pygltflib
import pytest
from conftest import corpus_file, require
from textured import random_png, textured_ict, textured_lee

from facebones.errors import FacebonesError
from facebones.export import build_glb
from facebones.expressions import build_clips
from facebones.gltf_read import read_glb
from facebones.io import load_mesh
from facebones.pipeline import rig
from facebones.validate import validate_bytes


def _glb(r, assets=None):
    return build_glb(
        r.V,
        r.parts,
        r.joint_names,
        r.joint_parents,
        r.joint_positions,
        r.joints,
        r.weights,
        build_clips(r),
        assets=assets,
    )


def _assert_clean(data: bytes) -> None:
    require(shutil.which("node") is not None, "Node.js (node) is not installed: run scripts/setup.sh")
    issues = validate_bytes(data)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, json.dumps(issues["messages"], indent=1)


def _assert_skin_ok(back: dict, plain: dict) -> None:
    """Weights >= 0 summing to 1 on every output vertex, and each split vertex skinned as its input vertex."""
    W = back["weights"].astype(np.float64)
    assert np.all(W >= 0)
    np.testing.assert_allclose(W.sum(axis=1), 1.0, atol=1e-6)
    vmap = back["vertex_map"]
    np.testing.assert_array_equal(back["weights"], plain["weights"][vmap])
    np.testing.assert_array_equal(back["joints"], plain["joints"][vmap])
    assert back["joint_names"] == plain["joint_names"]
    assert back["clips"].keys() == plain["clips"].keys()


# ----------------------------------------------------------------------------- ICT OBJ + MTL + PNG


def _obj_corner_uvs(path) -> dict[str, np.ndarray]:
    """Independent reading of an OBJ: per usemtl group, the (v, u, v_gltf) of every triangle corner."""
    vt, out, cur = [], {}, None
    for line in open(path, encoding="utf-8"):
        tok = line.split()
        if not tok:
            continue
        if tok[0] == "vt":
            vt.append((float(tok[1]), float(tok[2])))
        elif tok[0] == "usemtl":
            cur = tok[1]
        elif tok[0] == "f":
            c = [(int(t.split("/")[0]) - 1, int(t.split("/")[1]) - 1) for t in tok[1:]]
            for i in range(1, len(c) - 1):
                for v, t in (c[0], c[i], c[i + 1]):
                    out.setdefault(cur, []).append((v, vt[t][0], 1.0 - vt[t][1]))
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def ict_textured(tmp_path_factory):
    src = corpus_file("ict-facekit/generic_neutral_mesh.obj")
    assert "mtllib ICTFaceModelMaterial.mtl" in src.read_text()  # referenced, but not shipped in the corpus
    png = random_png(1)
    return textured_ict(tmp_path_factory.mktemp("ict"), png), png


@pytest.fixture(scope="module")
def ict_glb(ict_textured, ict_rig):
    path, _ = ict_textured
    m = load_mesh(path)
    plain = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    np.testing.assert_array_equal(m.V, ict_rig.V)
    assert [n for n, _ in m.parts] == [n for n, _ in ict_rig.parts]
    assert plain.assets is not None and plain.assets.notes  # UVs kept, the MTL reported missing
    return m, _glb(ict_rig, m.assets), _glb(ict_rig)


def test_ict_obj_assets_on_load(ict_glb, ict_textured):
    m, _, _ = ict_glb
    a = m.assets
    assert m.V.shape == (26719, 3)  # positions unchanged: exactly the v lines
    assert a.uv0.shape == (28911, 2) and len(a.vertex) == 28911  # split at the 28,911 vt
    assert np.all(np.diff(a.vertex) >= 0) and np.unique(a.vertex).size == 26719
    for (_, F), G in zip(m.parts, a.faces, strict=True):
        np.testing.assert_array_equal(a.vertex[G], F)
    face = a.materials[0]
    assert face.name == "M_Face" and face.image is not None and face.base_color == (1.0, 1.0, 1.0, 1.0)
    assert a.images[face.image].data == ict_textured[1]
    assert a.images[face.image].mime_type == "image/png"
    assert a.materials[2].image is None and a.materials[2].base_color is not None
    assert a.notes == ()


def test_ict_rig_keeps_uvs_texture_material(ict_glb, ict_textured):
    m, data, plain_data = ict_glb
    path, png = ict_textured
    _assert_clean(data)
    back, plain = read_glb(data), read_glb(plain_data)
    vmap = back["vertex_map"]
    np.testing.assert_array_equal(back["V"], m.V.astype(np.float32)[vmap])
    truth = _obj_corner_uvs(path)
    assert [n for n, _ in back["parts"]] == [n for n, _ in m.parts]
    for (pname, F), (_, Fin) in zip(back["parts"], m.parts, strict=True):
        t = truth[pname]
        np.testing.assert_array_equal(vmap[F.reshape(-1)], t[:, 0].astype(np.int64))
        np.testing.assert_array_equal(vmap[F], Fin)
        np.testing.assert_allclose(back["texcoord_0"][F.reshape(-1)], t[:, 1:], atol=1e-6)
    face_mat = back["materials"][back["part_materials"][0]]
    assert face_mat["name"] == "M_Face" and face_mat["texcoord"] == 0
    img = back["images"][face_mat["image"]]
    assert img["data"] == png and img["mime_type"] == "image/png"
    assert len(back["images"]) == 1  # M_Face and M_BackHead share the file
    assert back["materials"][back["part_materials"][1]]["image"] == face_mat["image"]
    teeth = back["materials"][back["part_materials"][3]]
    assert teeth["image"] is None and teeth["name"] == "M_Teeth"
    _assert_skin_ok(back, plain)


def test_ict_without_assets_is_todays_file(ict_rig):
    """assets=None (and an input without UVs, below) writes exactly the file of the old writer."""
    assert _glb(ict_rig, None) == build_glb(
        ict_rig.V,
        ict_rig.parts,
        ict_rig.joint_names,
        ict_rig.joint_parents,
        ict_rig.joint_positions,
        ict_rig.joints,
        ict_rig.weights,
        build_clips(ict_rig),
    )


# ----------------------------------------------------------------------------- textured LeePerrySmith GLB


@pytest.fixture(scope="module")
def lee_textured(tmp_path_factory):
    png = random_png(2, 128)
    return textured_lee(tmp_path_factory.mktemp("lee"), png, factor=(0.9, 0.8, 0.7, 1.0)), png


@pytest.fixture(scope="module")
def lee_glb(lee_textured):
    m = load_mesh(lee_textured[0])
    r = rig(m.V, m.parts)
    return m, r, _glb(r, m.assets), _glb(r)


def test_lee_glb_rig_keeps_uvs_texture_material(lee_glb, lee_textured):
    m, r, data, plain_data = lee_glb
    path, png = lee_textured
    _assert_clean(data)
    back, plain = read_glb(data), read_glb(plain_data)
    g = pygltflib.GLTF2.load(str(path))  # ground truth straight from the input file
    from facebones.gltf_read import _accessor

    blob = g.binary_blob()
    prim = g.meshes[0].primitives[0]
    pos_in = _accessor(g, blob, prim.attributes.POSITION)
    uv_in = _accessor(g, blob, prim.attributes.TEXCOORD_0)
    idx_in = _accessor(g, blob, prim.indices).astype(np.int64)
    vmap = back["vertex_map"]
    np.testing.assert_array_equal(vmap, np.arange(len(pos_in)))  # a glTF input is already split
    # rest pose = input positions, per the vertex map (the node transform is the identity here)
    np.testing.assert_allclose(back["V"][back["parts"][0][1].reshape(-1)], pos_in[idx_in], atol=1e-6)
    np.testing.assert_allclose(back["V"], m.V[vmap], atol=1e-6)
    (F,) = [f for _, f in back["parts"]]
    np.testing.assert_allclose(back["texcoord_0"][F.reshape(-1)], uv_in[idx_in], atol=1e-6)
    nrm_in = _accessor(g, blob, prim.attributes.NORMAL)
    np.testing.assert_allclose(back["normals"], nrm_in / np.linalg.norm(nrm_in, axis=1)[:, None], atol=1e-6)
    mat = back["materials"][back["part_materials"][0]]
    assert mat["name"] == "Material.002"
    np.testing.assert_allclose(mat["base_color"], [0.9, 0.8, 0.7, 1.0], atol=1e-7)
    assert mat["metallic"] == 0.0 and mat["roughness"] == 1.0
    assert back["images"][mat["image"]]["data"] == png
    assert back["images"][mat["image"]]["mime_type"] == "image/png"
    out = pygltflib.GLTF2.load_from_bytes(data)
    smp = out.samplers[out.textures[0].sampler]
    assert (smp.wrapS, smp.wrapT, smp.minFilter) == (33071, 33071, 9729)  # the input's sampler
    _assert_skin_ok(back, plain)


# ----------------------------------------------------------------------------- no surface data, small cases


def test_input_without_uvs_gives_todays_bytes():
    m = load_mesh(corpus_file("lee-perry-smith/LeePerrySmith.obj"))
    assert m.assets is None
    r = rig(m.V, m.parts)
    assert _glb(r, m.assets) == _glb(r)


def test_obj_seams_normals_colours_and_missing_texture(tmp_path):
    obj = tmp_path / "quad.obj"
    obj.write_text(
        "mtllib quad.mtl\n"
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\nv 5 5 5 0 0 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\n"
        "vn 0 0 1\n"
        "usemtl red\n"
        "f 1/1/1 2/2/1 3/3/1\n"
        "usemtl gone\n"
        "f 1/5/1 3/3/1 4/4/1\n"
    )
    (tmp_path / "quad.mtl").write_text("newmtl red\nKd 1 0 0\nd 0.5\nnewmtl gone\nmap_Kd nowhere.png\n")
    m = load_mesh(obj)
    a = m.assets
    assert [n for n, _ in m.parts] == ["red", "gone"]
    # vertex 0 has two UVs (seam): 4 corners + 1 split + the unused vertex 4
    np.testing.assert_array_equal(a.vertex, [0, 0, 1, 2, 3, 4])
    np.testing.assert_allclose(a.uv0[a.faces[1][0]], [[0.5, 0.5], [1.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(a.normals[:5], np.tile([0.0, 0.0, 1.0], (5, 1)))
    np.testing.assert_allclose(a.colors[a.vertex == 1], [[0.0, 1.0, 0.0, 1.0]])
    red, gone = a.materials
    assert red.base_color == (1.0, 0.0, 0.0, 0.5) and red.alpha_mode == "BLEND"
    assert gone.image is None and gone.base_color is None
    assert any("nowhere.png" in s for s in a.notes)
    J = np.zeros((5, 1), np.int64)
    W = np.ones((5, 1))
    data = build_glb(m.V, m.parts, ["root"], np.array([-1]), np.zeros((1, 3)), J, W, assets=a)
    _assert_clean(data)
    back = read_glb(data)
    assert back["colors"].shape == (6, 4) and back["texcoord_0"].shape == (6, 2)
    assert back["materials"][0]["alpha_mode"] == "BLEND"
    np.testing.assert_array_equal(back["vertex_map"], a.vertex)
    with pytest.raises(FacebonesError, match="do not match"):
        build_glb(m.V, m.parts[::-1], ["root"], np.array([-1]), np.zeros((1, 3)), J, W, assets=a)


# ----------------------------------------------------------------------------- glTF node transforms and names

#: float64 arithmetic on float32 inputs: positions and normals agree to this (absolute, unit-sized values)
TRANSFORM_ATOL = 1e-12


def _trs(t, q_xyzw, s) -> np.ndarray:
    """glTF node matrix T * R * S, written out independently of trimesh."""
    x, y, z, w = q_xyzw
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    M = np.eye(4)
    M[:3, :3] = R * np.asarray(s, np.float64)[None, :]
    M[:3, 3] = t
    return M


def _transformed_glb(path) -> dict:
    """A GLB whose head mesh sits under a parent node: Root (translate, scale 0.01) > HeadNode
    (translate, rotate, scale 2, mesh "HeadMesh" with normals) > EyeNode (translate, mesh "EyeMesh")."""
    import trimesh

    head = trimesh.creation.icosphere(subdivisions=2)
    eye = trimesh.creation.icosphere(subdivisions=1, radius=0.2)
    V1 = np.asarray(head.vertices, np.float32)
    N1 = (V1 / np.linalg.norm(V1, axis=1, keepdims=True)).astype(np.float32)
    V2 = (np.asarray(eye.vertices) + [0.4, 0.3, 0.8]).astype(np.float32)
    F1, F2 = np.asarray(head.faces, np.uint32), np.asarray(eye.faces, np.uint32)
    blob, views, accs = bytearray(), [], []

    def add(arr, target, kind):
        off = len(blob)
        blob.extend(arr.tobytes())
        views.append(pygltflib.BufferView(buffer=0, byteOffset=off, byteLength=arr.nbytes, target=target))
        flt = arr.dtype == np.float32
        acc = pygltflib.Accessor(
            bufferView=len(views) - 1,
            componentType=pygltflib.FLOAT if flt else pygltflib.UNSIGNED_INT,
            count=len(arr) if flt else arr.size,
            type=kind,
        )
        if kind == pygltflib.VEC3 and arr is not N1:
            acc.min, acc.max = arr.min(axis=0).tolist(), arr.max(axis=0).tolist()
        accs.append(acc)
        return len(accs) - 1

    vec, arr_t, idx_t = pygltflib.VEC3, pygltflib.ARRAY_BUFFER, pygltflib.ELEMENT_ARRAY_BUFFER
    p1, n1, i1 = add(V1, arr_t, vec), add(N1, arr_t, vec), add(F1.reshape(-1), idx_t, pygltflib.SCALAR)
    p2, i2 = add(V2, arr_t, vec), add(F2.reshape(-1), idx_t, pygltflib.SCALAR)
    q = np.array([0.2, 0.3, -0.1, 0.9])
    q /= np.linalg.norm(q)
    trs = {
        "Root": ([0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0], [0.01, 0.01, 0.01]),
        "HeadNode": ([0.5, 1.5, -2.0], q.tolist(), [2.0, 2.0, 2.0]),
        "EyeNode": ([0.0, 0.1, 0.0], [0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0]),
    }
    node = {k: dict(translation=t, rotation=r, scale=s) for k, (t, r, s) in trs.items()}
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[2])],
        nodes=[
            pygltflib.Node(name="HeadNode", mesh=0, children=[1], **node["HeadNode"]),
            pygltflib.Node(name="EyeNode", mesh=1, **node["EyeNode"]),
            pygltflib.Node(name="Root", children=[0], **node["Root"]),
        ],
        meshes=[
            pygltflib.Mesh(
                name="HeadMesh",
                primitives=[
                    pygltflib.Primitive(
                        attributes=pygltflib.Attributes(POSITION=p1, NORMAL=n1), indices=i1, material=0
                    )
                ],
            ),
            pygltflib.Mesh(
                name="EyeMesh",
                primitives=[pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=p2), indices=i2)],
            ),
        ],
        materials=[
            pygltflib.Material(
                name="Skin",
                pbrMetallicRoughness=pygltflib.PbrMetallicRoughness(baseColorFactor=[0.8, 0.6, 0.5, 1]),
            )
        ],
        accessors=accs,
        bufferViews=views,
        buffers=[pygltflib.Buffer(byteLength=len(blob))],
    )
    gltf.set_binary_blob(bytes(blob))
    gltf.save_binary(str(path))
    M_head = _trs(*trs["Root"]) @ _trs(*trs["HeadNode"])
    M_eye = M_head @ _trs(*trs["EyeNode"])
    return {"V1": V1, "N1": N1, "V2": V2, "F1": F1, "F2": F2, "M_head": M_head, "M_eye": M_eye}


def test_glb_node_transform_applied_and_node_names_kept(tmp_path):
    src = _transformed_glb(tmp_path / "moved.glb")
    m = load_mesh(tmp_path / "moved.glb")
    Mh, Me = src["M_head"], src["M_eye"]
    want = np.vstack(
        [
            src["V1"].astype(np.float64) @ Mh[:3, :3].T + Mh[:3, 3],
            src["V2"].astype(np.float64) @ Me[:3, :3].T + Me[:3, 3],
        ]
    )
    np.testing.assert_allclose(m.V, want, rtol=0, atol=TRANSFORM_ATOL)
    assert [n for n, _ in m.parts] == ["HeadNode", "EyeNode"]
    np.testing.assert_array_equal(m.parts[1][1], src["F2"].astype(np.int64) + len(src["V1"]))
    a = m.assets
    assert a.node_names == ("HeadNode", "EyeNode")
    np.testing.assert_allclose(a.node_matrices[0], Mh, rtol=0, atol=TRANSFORM_ATOL)
    np.testing.assert_allclose(a.node_matrices[1], Me, rtol=0, atol=TRANSFORM_ATOL)
    # normals: inverse transpose of the node's linear part, unit length; the eye had none
    N = src["N1"].astype(np.float64) @ np.linalg.inv(Mh[:3, :3])
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    np.testing.assert_allclose(a.normals[: len(N)], N, rtol=0, atol=TRANSFORM_ATOL)
    assert not a.normals[len(N) :].any()
    assert a.materials[0].name == "Skin" and a.materials[1] is None
    # the rig's GLB: one primitive per part, named after it; the source transforms in the mesh extras
    J, W = np.zeros((len(m.V), 1), np.int64), np.ones((len(m.V), 1))
    data = build_glb(m.V, m.parts, ["root"], np.array([-1]), np.zeros((1, 3)), J, W, assets=a)
    _assert_clean(data)
    back = read_glb(data)
    assert [n for n, _ in back["parts"]] == ["HeadNode", "EyeNode"]
    np.testing.assert_allclose(back["V"], m.V.astype(np.float32), rtol=0, atol=0)
    got = [
        np.asarray(c, np.float64).reshape(4, 4).T for c in back["mesh_extras"]["facebones_source_transforms"]
    ]
    np.testing.assert_allclose(got[0], Mh, rtol=0, atol=TRANSFORM_ATOL)
    np.testing.assert_allclose(got[1], Me, rtol=0, atol=TRANSFORM_ATOL)


def test_lee_glb_node_scale_is_applied_exactly():
    """LeePerrySmith.glb's mesh node has scale (1, 1.0000001192092896, 1.0000001192092896): within
    trimesh's 1e-5 "rigid repair" of the identity, which must not swallow it."""
    path = corpus_file("lee-perry-smith/LeePerrySmith.glb")
    gltf = pygltflib.GLTF2.load(str(path))
    node = next(n for n in gltf.nodes if n.mesh is not None)
    scale = np.asarray(node.scale, np.float64)
    assert node.name == "LeePerrySmith" and scale[1] != 1.0
    from facebones.gltf_read import _accessor

    prim = gltf.meshes[node.mesh].primitives[0]
    P = _accessor(gltf, gltf.binary_blob(), prim.attributes.POSITION).astype(np.float64)
    m = load_mesh(path)
    np.testing.assert_array_equal(m.V, P * scale)
    assert [n for n, _ in m.parts] == ["LeePerrySmith"] and m.assets.node_names == ("LeePerrySmith",)
    np.testing.assert_array_equal(m.assets.node_matrices[0], np.diag([*scale, 1.0]))


def test_glb_multi_primitive_and_instanced_meshes_get_readable_part_names(tmp_path):
    """Two nodes named "Head" share a mesh of two primitives (materials Skin, Teeth): trimesh calls
    the four parts Head_2, Head_1_3, Head_3, Head_4; the parts are named after node and material."""
    import trimesh

    ball, box = trimesh.creation.icosphere(subdivisions=1), trimesh.creation.box()
    blob, views, accs = bytearray(), [], []

    def add(arr, kind):
        views.append(pygltflib.BufferView(buffer=0, byteOffset=len(blob), byteLength=arr.nbytes))
        blob.extend(arr.tobytes())
        flt = arr.dtype == np.float32
        acc = pygltflib.Accessor(
            bufferView=len(views) - 1,
            componentType=pygltflib.FLOAT if flt else pygltflib.UNSIGNED_INT,
            count=len(arr) if flt else arr.size,
            type=kind,
        )
        if flt:
            acc.min, acc.max = arr.min(axis=0).tolist(), arr.max(axis=0).tolist()
        accs.append(acc)
        return len(accs) - 1

    prims = []
    for mesh, mat in ((ball, 0), (box, 1)):
        p = add(np.asarray(mesh.vertices, np.float32) + 3 * mat, pygltflib.VEC3)
        i = add(np.asarray(mesh.faces, np.uint32).reshape(-1), pygltflib.SCALAR)
        prims.append(
            pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=p), indices=i, material=mat)
        )
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(version="2.0"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[0, 1])],
        nodes=[
            pygltflib.Node(name="Head", mesh=0, translation=[1.0, 0.0, 0.0]),
            pygltflib.Node(name="Head", mesh=0),
        ],
        meshes=[pygltflib.Mesh(name="HeadMesh", primitives=prims)],
        materials=[pygltflib.Material(name="Skin"), pygltflib.Material(name="Teeth")],
        accessors=accs,
        bufferViews=views,
        buffers=[pygltflib.Buffer(byteLength=len(blob))],
    )
    gltf.set_binary_blob(bytes(blob))
    gltf.save_binary(str(tmp_path / "two.glb"))
    m = load_mesh(tmp_path / "two.glb")
    names = [n for n, _ in m.parts]
    assert sorted(names) == ["Head.Skin", "Head.Skin_2", "Head.Teeth", "Head.Teeth_2"]
    a = m.assets
    assert a.node_names == ("Head",) * 4
    for (name, F), mat, M in zip(m.parts, a.materials, a.node_matrices, strict=True):
        assert mat.name == name.split(".")[1].split("_")[0]
        n_src = len(ball.faces) if mat.name == "Skin" else len(box.faces)
        assert len(F) == n_src
        # the instance at x = 1 is the one whose matrix translates by 1
        shift = M[0, 3]
        src = ball if mat.name == "Skin" else box
        want = (
            np.asarray(src.vertices, np.float32).astype(np.float64)
            + 3 * (mat.name == "Teeth")
            + [shift, 0, 0]
        )
        np.testing.assert_allclose(
            m.V[np.unique(F)], want[np.unique(F - F.min())], rtol=0, atol=TRANSFORM_ATOL
        )
    assert {M[0, 3] for M in a.node_matrices} == {0.0, 1.0}
    J, W = np.zeros((len(m.V), 1), np.int64), np.ones((len(m.V), 1))
    data = build_glb(m.V, m.parts, ["root"], np.array([-1]), np.zeros((1, 3)), J, W, assets=a)
    back = read_glb(data)
    assert [n for n, _ in back["parts"]] == names
    prim_extras = [p.extras for p in pygltflib.GLTF2.load_from_bytes(data).meshes[0].primitives]
    assert [e.get("node") for e in prim_extras] == ["Head"] * 4


def test_rig_of_a_moved_lee_glb_keeps_part_name_and_source_transform(tmp_path):
    """`facebones.rig(path).save()` (what `facebones rig` runs) on LeePerrySmith.glb under a parent node
    that moves, turns and scales it: the rig is in the scene's space, the part keeps the node's name."""
    import facebones

    src = corpus_file("lee-perry-smith/LeePerrySmith.glb")
    gltf = pygltflib.GLTF2.load(str(src))
    head = next(i for i, n in enumerate(gltf.nodes) if n.mesh is not None)
    q = np.array([0.1, -0.2, 0.05, 0.97])
    q /= np.linalg.norm(q)
    trs = ([10.0, -3.0, 2.5], q.tolist(), [0.5, 0.5, 0.5])
    gltf.nodes.append(
        pygltflib.Node(name="Scan", children=[head], translation=trs[0], rotation=trs[1], scale=trs[2])
    )
    gltf.scenes[gltf.scene or 0].nodes = [len(gltf.nodes) - 1]
    gltf.save_binary(str(tmp_path / "moved_lee.glb"))
    M = _trs(*trs) @ _trs([0, 0, 0], [0, 0, 0, 1], gltf.nodes[head].scale)
    m = load_mesh(tmp_path / "moved_lee.glb")
    plain = load_mesh(src)
    np.testing.assert_allclose(
        m.V, (plain.V / gltf.nodes[head].scale) @ M[:3, :3].T + M[:3, 3], atol=TRANSFORM_ATOL * 10
    )
    out = facebones.rig(m, clips=False).save(tmp_path / "rig.glb")
    back = read_glb(out.read_bytes())
    assert [n for n, _ in back["parts"]] == ["LeePerrySmith"]
    np.testing.assert_array_equal(back["V"], m.V.astype(np.float32))
    (T,) = back["mesh_extras"]["facebones_source_transforms"]
    np.testing.assert_allclose(np.asarray(T).reshape(4, 4).T, M, rtol=0, atol=TRANSFORM_ATOL)
    _assert_clean(out.read_bytes())


def _png_bytes() -> bytes:
    import io as _io

    from PIL import Image

    buf = _io.BytesIO()
    Image.new("RGB", (2, 2), (200, 30, 30)).save(buf, format="PNG")
    return buf.getvalue()


def test_mesh_files_lists_the_obj_its_mtl_and_texture(tmp_path):
    """Mesh.files: every file an OBJ was read from (itself, its mtllib, the map_Kd image)."""
    (tmp_path / "skin.png").write_bytes(_png_bytes())
    (tmp_path / "head.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd skin.png\n")
    obj = tmp_path / "head.obj"
    obj.write_text(
        "mtllib head.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl skin\nf 1/1 2/2 3/3\n"
    )
    m = load_mesh(obj)
    assert m.files[0] == str(obj)
    assert set(m.files) == {str(obj), str(tmp_path / "head.mtl"), str(tmp_path / "skin.png")}
    assert len(m.files) == len(set(m.files))
    assert m.assets is not None and len(m.assets.images) == 1


def test_mesh_files_of_other_inputs(tmp_path):
    """A missing mtllib is not listed; a .gltf lists its .bin buffer and image files; PLY itself only."""
    obj = tmp_path / "bare.obj"
    obj.write_text("mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert load_mesh(obj).files == (str(obj),)
    import trimesh

    tri = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False)
    ply = tmp_path / "t.ply"
    tri.export(ply)
    assert load_mesh(ply).files == (str(ply),)
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    F = np.array([0, 1, 2], np.uint16)
    blob = V.tobytes() + F.tobytes() + b"\0\0"
    (tmp_path / "t.bin").write_bytes(blob)
    (tmp_path / "tex.png").write_bytes(_png_bytes())
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "t.bin", "byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 6},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 0],
            },
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
        "images": [{"uri": "tex.png"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    gltf = tmp_path / "t.gltf"
    gltf.write_text(json.dumps(doc))
    m = load_mesh(gltf)
    assert m.files == (str(gltf), str(tmp_path / "t.bin"), str(tmp_path / "tex.png"))
    assert len(m.V) == 3
