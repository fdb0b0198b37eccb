"""Morph targets (issue 11): GLB writing (dense, sparse, empty accessors; through the vertex map),
reading back, the Khronos validator, UsdSkel BlendShapes; and USD normals from the input.

The morphs here are synthetic (:func:`synthetic_morphs`); the browser and Blender checks of the same
files live in ``test_viewer.py`` and ``test_blender.py`` and import :func:`synthetic_morphs` and
:func:`morph_rig_glb` from here.
"""

from __future__ import annotations

import json
import shutil
import struct

import numpy as np
import pytest
import trimesh
from conftest import corpus_file, require

from facebones.errors import FacebonesError
from facebones.export import MORPH_MOVE_TOLERANCE, MORPH_SPARSE_SHARE, build_glb, check_morphs, vertex_normals
from facebones.gltf_read import _accessor, read_glb

try:
    from pxr import Usd, UsdSkel, Vt
except ImportError:  # the optional extra facebones[usd]; .[dev] (scripts/setup.sh) installs it
    Usd = UsdSkel = Vt = None

_ARRAY_BUFFER = 34962


def synthetic_morphs(V: np.ndarray, up: int = 1) -> list[tuple[str, np.ndarray]]:
    """Four targets with ARKit names on a head whose up axis is ``up``: ``jawOpen`` moves every vertex
    but the topmost down (dense), ``browInnerUp`` the top fifth up and ``cheekPuff`` the side at +x
    outwards (both sparse), ``tongueOut`` nothing (a head without a tongue). Sizes are shares of the
    bounding-box diagonal, so they show at any scale."""
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    y = (V[:, up] - lo[up]) / (hi[up] - lo[up])  # 0 at the bottom, 1 at the top
    x = (V[:, 0] - 0.5 * (lo[0] + hi[0])) / (0.5 * (hi[0] - lo[0]))  # -1 .. 1 across
    jaw = np.zeros_like(V)
    jaw[:, up] = -0.08 * size * (1.0 - y)
    brow = np.zeros_like(V)
    top = y > 0.8
    brow[top, up] = 0.03 * size * (y[top] - 0.8) / 0.2
    cheek = np.zeros_like(V)
    side = x > 0.6
    cheek[side, 0] = 0.04 * size * (x[side] - 0.6) / 0.4
    return [("jawOpen", jaw), ("browInnerUp", brow), ("cheekPuff", cheek), ("tongueOut", np.zeros_like(V))]


def morph_rig_glb(path, mesh=None):
    """Suzanne rigged by facebones (with its clips), her faces split into two parts (two primitives),
    with :func:`synthetic_morphs` (up = +y); written to ``path``. Returns (path, morphs)."""
    import facebones
    from facebones.io import load_mesh

    mesh = mesh or load_mesh(corpus_file("suzanne/suzanne.obj"))
    r = facebones.rig(mesh)
    ((_, F),) = r.parts
    left = r.V[F].mean(axis=1)[:, 0] > 0
    parts = [("skin_left", F[left]), ("skin_right", F[~left])]
    morphs = synthetic_morphs(r.V)
    skel = (r.joint_names, r.joint_parents, r.joint_positions)
    data = build_glb(r.V, parts, *skel, r.joints, r.weights, r.clips, extras=r.glb_extras(), morphs=morphs)
    path.write_bytes(data)
    return path, morphs


def _sphere_rig(subdivisions=2):
    """A head-sized icosphere (radius 0.1, off the origin) in two parts, plus one vertex used by no
    face, skinned to a chain of three joints along y."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.1)
    centre = np.array([0.02, 1.6, -0.03])
    V = np.vstack([sphere.vertices + centre, centre + [0.0, 0.0, 0.15]])
    F = np.asarray(sphere.faces)
    upper = V[F].mean(axis=1)[:, 1] > centre[1]
    P = centre + np.c_[np.zeros(3), np.linspace(-0.1, 0.1, 3), np.zeros(3)]
    d = np.linalg.norm(V[:, None] - P[None], axis=2)
    J = np.argsort(d, axis=1)[:, :2]
    W = 1.0 / (np.take_along_axis(d, J, axis=1) + 1e-2) ** 2
    return {
        "V": V,
        "parts": [("skin", F[upper]), ("left_eye", F[~upper])],
        "joint_names": ["neck", "head", "jaw"],
        "joint_parents": np.array([-1, 0, 1]),
        "joint_positions": P,
        "joints": J,
        "weights": W,
    }


def _args(r):
    return [
        r[k] for k in ("V", "parts", "joint_names", "joint_parents", "joint_positions", "joints", "weights")
    ]


def _doc(data: bytes) -> dict:
    (n,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20 : 20 + n])


def _clean(data: bytes, tmp_path) -> None:
    require(shutil.which("node") is not None, "Node.js (node) is not installed: run scripts/setup.sh")
    from facebones.validate import validate_glb

    path = tmp_path / "m.glb"
    path.write_bytes(data)
    issues = validate_glb(path)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:10]


@pytest.fixture(scope="module")
def sphere():
    return _sphere_rig()


# ----------------------------------------------------------------------------- GLB


def test_targets_on_every_primitive_dense_sparse_and_empty(sphere, tmp_path):
    V = sphere["V"]
    morphs = synthetic_morphs(V)
    data = build_glb(*_args(sphere), morphs=morphs)
    _clean(data, tmp_path)
    doc = _doc(data)
    mesh = doc["meshes"][0]
    names = [nm for nm, _ in morphs]
    assert mesh["extras"]["targetNames"] == names
    assert mesh["weights"] == [0.0] * 4
    first = mesh["primitives"][0]["targets"]
    assert len(mesh["primitives"]) == 2 and all(p["targets"] == first for p in mesh["primitives"])
    assert all(set(t) == {"POSITION"} for t in first)  # positions only
    checked = check_morphs(morphs, V)
    g = read_glb(data)
    assert [nm for nm, _ in g["morphs"]] == names
    for (nm, D, moves), (_, got), t in zip(checked, g["morphs"], first, strict=True):
        np.testing.assert_array_equal(got, D, err_msg=nm)  # exactly the float32 written
        acc = doc["accessors"][t["POSITION"]]
        assert acc["count"] == len(V) and acc["type"] == "VEC3" and acc["componentType"] == 5126
        assert acc["min"] == got.min(axis=0).tolist() and acc["max"] == got.max(axis=0).tolist(), nm
        share = moves.mean()
        if nm == "jawOpen":  # dense: a plain vertex buffer
            assert share > MORPH_SPARSE_SHARE and "sparse" not in acc
            assert doc["bufferViews"][acc["bufferView"]]["target"] == _ARRAY_BUFFER
        elif nm == "tongueOut":  # moves nothing: zeros without any data
            assert not moves.any() and "bufferView" not in acc and "sparse" not in acc
        else:  # sparse: zeros plus the moving vertices, views without a target
            assert 0 < share <= MORPH_SPARSE_SHARE and "bufferView" not in acc, nm
            sp = acc["sparse"]
            assert sp["count"] == moves.sum()
            for view in (sp["indices"]["bufferView"], sp["values"]["bufferView"]):
                assert "target" not in doc["bufferViews"][view]
    # the written displacement really is the intended one (not just what read_glb makes of it)
    jaw = next(D for nm, D in morphs if nm == "jawOpen")
    assert np.abs(g["morphs"][0][1] - jaw).max() < 1e-6 * np.abs(jaw).max()
    assert np.all(g["morphs"][1][1][V[:, 1] < V[:, 1].max() - 0.05] == 0)  # the brow leaves the rest alone


def test_displacements_below_the_tolerance_are_zero(sphere):
    V = sphere["V"]
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    D = np.zeros_like(V)
    D[:, 2] = 0.5 * MORPH_MOVE_TOLERANCE * diag  # float noise everywhere
    D[7, 2] = 2.0 * MORPH_MOVE_TOLERANCE * diag  # one vertex really moves
    g = read_glb(build_glb(*_args(sphere), morphs=[("noise", D)]))
    ((_, got),) = g["morphs"]
    assert np.flatnonzero(np.any(got != 0, axis=1)).tolist() == [7]
    assert got[7, 2] == np.float32(D[7, 2])


def test_no_morphs_no_trace_and_the_same_bytes(sphere):
    base = build_glb(*_args(sphere))
    assert build_glb(*_args(sphere), morphs=()) == base
    assert build_glb(*_args(sphere), morphs=[]) == base
    assert build_glb(*_args(sphere), morphs={}) == base
    mesh = _doc(base)["meshes"][0]
    assert "weights" not in mesh and "extras" not in mesh
    assert all("targets" not in p for p in mesh["primitives"])
    assert read_glb(base)["morphs"] == []


def _seam_obj(folder, sphere):
    """The sphere as an OBJ whose two parts use different UVs on their shared vertices (a UV seam)."""
    V = sphere["V"]
    n = len(V)
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V]
    uv = (V[:, :2] - V[:, :2].min(0)) / np.ptp(V[:, :2], axis=0)
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in uv] + [f"vt {u:.6f} {v:.6f}" for u, v in 1 - uv]
    for k, (name, F) in enumerate(sphere["parts"]):
        lines.append(f"g {name}")
        lines += ["f " + " ".join(f"{a + 1}/{a + 1 + k * n}" for a in f) for f in F]
    path = folder / "seam.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_targets_follow_the_vertex_map_of_split_vertices(sphere, tmp_path):
    from facebones.io import load_mesh

    mesh = load_mesh(_seam_obj(tmp_path, sphere))
    vmap = mesh.assets.vertex
    assert len(vmap) > len(mesh.V) and len(np.unique(vmap)) == len(mesh.V)  # the seam split vertices
    np.testing.assert_allclose(mesh.V, sphere["V"], atol=1e-8)
    r = {**sphere, "V": mesh.V, "parts": mesh.parts}
    morphs = synthetic_morphs(mesh.V)
    data = build_glb(*_args(r), assets=mesh.assets, morphs=morphs)
    _clean(data, tmp_path)
    g = read_glb(data)
    np.testing.assert_array_equal(g["vertex_map"], vmap)
    checked = check_morphs(morphs, mesh.V)
    import pygltflib

    gl = pygltflib.GLTF2.load_from_bytes(data)
    blob = gl.binary_blob()
    for (nm, D, _), (got_name, got), t in zip(
        checked, g["morphs"], gl.meshes[0].primitives[0].targets, strict=True
    ):
        assert got_name == nm and got.shape == (len(mesh.V), 3)
        np.testing.assert_array_equal(got, D, err_msg=nm)  # back in input-vertex order
        written = _accessor(gl, blob, t["POSITION"])
        np.testing.assert_array_equal(written, D[vmap], err_msg=nm)  # each split copy moves with its vertex


@pytest.mark.parametrize(
    ("morphs", "match"),
    [
        ("jawOpen", r"sequence of \(name, displacements\) pairs"),
        ([("jawOpen",)], r"sequence of \(name, displacements\) pairs"),
        ([("", "Z")], r"morph 0: the name must be a non-empty str, got ''"),
        ([(3, "Z")], r"morph 0: the name must be a non-empty str, got 3"),
        ([("a", "Z"), ("a", "Z")], r"morph names must be unique; 'a' repeats"),
        ([("a", "short")], r"morph 'a': displacements must have shape \(163, 3\), got \(162, 3\)"),
        ([("a", "flat")], r"morph 'a': displacements must have shape \(163, 3\), got \(163, 2\)"),
        ([("a", "nan")], r"morph 'a': displacements contain NaN or infinity"),
        ([("a", "huge")], r"morph 'a': displacements contain NaN or infinity \(or exceed float32\)"),
        ([("a", "text")], r"morph 'a': displacements must be a numeric \(163, 3\) array"),
    ],
)
def test_bad_morphs_are_one_clear_error(sphere, morphs, match):
    n = len(sphere["V"])
    arrays = {
        "Z": np.zeros((n, 3)),
        "short": np.zeros((n - 1, 3)),
        "flat": np.zeros((n, 2)),
        "nan": np.where(np.arange(n)[:, None] == 5, np.nan, np.zeros((n, 3))),
        "huge": np.full((n, 3), 1e39),
        "text": [["x", "y", "z"]] * n,
    }
    if isinstance(morphs, list):
        morphs = [tuple(arrays.get(x, x) if i else x for i, x in enumerate(m)) for m in morphs]
    with pytest.raises(FacebonesError, match=match) as err:
        build_glb(*_args(sphere), morphs=morphs)
    assert "\n" not in str(err.value)


# ----------------------------------------------------------------------------- USD


@pytest.fixture()
def _pxr():
    require(Usd is not None, "usd-core (pxr) is not installed: run scripts/setup.sh (facebones[usd])")


def _validation_errors(path):
    try:
        from pxr import UsdValidation
    except ImportError:  # older usd-core: no validation framework
        return []
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    return [f"{e.GetName()}: {e.GetMessage()}" for e in ctx.Validate(Usd.Stage.Open(str(path)))]


def _usd_blended(path, weights):
    """The mesh's points with UsdSkel's own blend-shape evaluation at ``weights`` (skel:blendShapes order)."""
    stage = Usd.Stage.Open(str(path))
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    (target,) = binding.GetSkinningTargets()
    assert target.HasBlendShapes()
    q = UsdSkel.BlendShapeQuery(UsdSkel.BindingAPI(target.GetPrim()))
    sub_w, shape_idx, sub_idx = q.ComputeSubShapeWeights(Vt.FloatArray(list(map(float, weights))))
    points = target.GetPrim().GetAttribute("points").Get()
    ok = q.ComputeDeformedPoints(
        sub_w, shape_idx, sub_idx, q.ComputeBlendShapePointIndices(), q.ComputeSubShapePointOffsets(), points
    )
    assert ok
    return np.asarray(points, dtype=np.float64)


@pytest.mark.usefixtures("_pxr")
@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_usd_blend_shapes_with_the_same_names(sphere, tmp_path, ext):
    from facebones.export import Clip
    from facebones.usd import read_usd, write_usd

    V = sphere["V"]
    morphs = synthetic_morphs(V) + [("cheek puff.L", synthetic_morphs(V)[2][1] * 0.5)]  # not an identifier
    clip = Clip(
        "nod", np.array([0.0, 0.5, 1.0]), np.array([1]), rotations=np.tile([0.0, 0.0, 0.0, 1.0], (3, 1, 1))
    )
    out = write_usd(sphere, tmp_path / f"m{ext}", [clip], morphs=morphs)
    assert _validation_errors(out) == []
    checked = check_morphs(morphs, V)
    stage = Usd.Stage.Open(str(out))
    mesh = stage.GetPrimAtPath("/Rig/Head")
    binding = UsdSkel.BindingAPI(mesh)
    tokens = list(binding.GetBlendShapesAttr().Get())
    assert tokens == ["jawOpen", "browInnerUp", "cheekPuff", "tongueOut", "cheek_puff_L"]
    targets = binding.GetBlendShapeTargetsRel().GetTargets()
    assert [str(t) for t in targets] == [f"/Rig/Head/{t}" for t in tokens]  # BlendShape prims under the mesh
    for (nm, D, moves), t in zip(checked, targets, strict=True):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(t))
        assert shape and shape.GetPrim().GetCustomDataByKey("facebones:name") == nm
        offsets = np.asarray(shape.GetOffsetsAttr().Get(), dtype=np.float32).reshape(-1, 3)
        idx = shape.GetPointIndicesAttr().Get()
        if moves.mean() > MORPH_SPARSE_SHARE:
            assert idx is None and np.array_equal(offsets, D), nm  # one offset per point
        else:
            assert list(idx) == np.flatnonzero(moves).tolist(), nm  # only the moving points
            np.testing.assert_array_equal(offsets, D[moves], err_msg=nm)
    anim = UsdSkel.Animation(stage.GetPrimAtPath("/Rig/Animations/nod"))
    assert list(anim.GetBlendShapesAttr().Get()) == tokens
    assert list(anim.GetBlendShapeWeightsAttr().Get()) == [0.0] * 5
    # UsdSkel's own evaluation: each shape at weight 1 gives points + offsets, and they add up
    for k, (nm, D, _) in enumerate(checked):
        w = np.zeros(len(checked))
        w[k] = 1.0
        np.testing.assert_allclose(_usd_blended(out, w), V.astype(np.float32) + D, atol=1e-6, err_msg=nm)
    w = np.array([0.5, 1.0, 0.25, 1.0, 0.0])
    want = V.astype(np.float32) + sum(wk * D for wk, (_, D, _) in zip(w, checked, strict=True))
    np.testing.assert_allclose(_usd_blended(out, w), want, atol=1e-6)
    d = read_usd(out)
    assert [nm for nm, _ in d["morphs"]] == [nm for nm, _, _ in checked]  # the original names
    for (nm, D, _), (_, got) in zip(checked, d["morphs"], strict=True):
        np.testing.assert_array_equal(got, D, err_msg=nm)


@pytest.mark.usefixtures("_pxr")
def test_usd_without_morphs_has_no_blend_shapes_and_a_glb_dict_brings_its_own(sphere, tmp_path):
    from facebones.usd import read_usd, write_usd

    plain = write_usd(sphere, tmp_path / "plain.usda")
    assert write_usd(sphere, tmp_path / "empty.usda", morphs=()).read_bytes() == plain.read_bytes()
    assert "BlendShape" not in plain.read_text() and "blendShape" not in plain.read_text()
    assert read_usd(plain)["morphs"] == []
    # a rig read back from a GLB carries its targets into USD by default
    morphs = synthetic_morphs(sphere["V"])
    g = read_glb(build_glb(*_args(sphere), morphs=morphs))
    d = read_usd(write_usd(g, tmp_path / "g.usdc"))
    for (nm, D), (got_name, got) in zip(g["morphs"], d["morphs"], strict=True):
        assert got_name == nm
        np.testing.assert_array_equal(got, D)
    with pytest.raises(FacebonesError, match=r"morph names must be unique; 'a' repeats"):
        write_usd(sphere, tmp_path / "bad.usda", morphs=[("a", morphs[0][1]), ("a", morphs[1][1])])
    assert not (tmp_path / "bad.usda").exists()


# ----------------------------------------------------------------------------- USD normals


def _normals_obj(folder, sphere, hard: bool):
    """The sphere's first part as an OBJ with normals: per vertex, tilted off the computed ones
    (``hard=False``), or one flat normal per face, so a vertex has several (``hard=True``)."""
    V = sphere["V"]
    _, F = sphere["parts"][0]
    lines = [f"v {x:.9f} {y:.9f} {z:.9f}" for x, y, z in V]
    if hard:
        fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in fn]
        lines += ["f " + " ".join(f"{a + 1}//{i + 1}" for a in f) for i, f in enumerate(F)]
    else:
        N = V - V[:-1].mean(axis=0) + [0.05, 0.0, 0.0]  # radial, tilted towards +x
        N /= np.linalg.norm(N, axis=1, keepdims=True)
        lines += [f"vn {x:.9f} {y:.9f} {z:.9f}" for x, y, z in N]
        lines += ["f " + " ".join(f"{a + 1}//{a + 1}" for a in f) for f in F]
    path = folder / ("hard.obj" if hard else "smooth.obj")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.usefixtures("_pxr")
@pytest.mark.parametrize("hard", [False, True])
def test_usd_normals_are_the_inputs(sphere, tmp_path, hard):
    from facebones.io import load_mesh
    from facebones.usd import read_usd, write_usd

    mesh = load_mesh(_normals_obj(tmp_path, sphere, hard))
    a = mesh.assets
    assert a.normals is not None
    r = {**sphere, "V": mesh.V, "parts": mesh.parts}
    out = write_usd(r, tmp_path / "n.usda", assets=a)
    d = read_usd(out)
    ((_, F),) = mesh.parts
    (G,) = a.faces
    want = a.normals[G.reshape(-1)]  # per face corner
    want = want / np.linalg.norm(want, axis=1, keepdims=True)
    computed = vertex_normals(mesh.V, F)[F.reshape(-1)]
    if hard:
        assert d["normals_interpolation"] == "faceVarying" and d["normals"].shape == (F.size, 3)
        got = d["normals"]
    else:
        assert d["normals_interpolation"] == "vertex" and d["normals"].shape == (len(mesh.V), 3)
        got = d["normals"][F.reshape(-1)]
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.abs(computed - want).max() > 0.02  # the computed normals would be visibly different
    assert _validation_errors(out) == []


@pytest.mark.usefixtures("_pxr")
def test_rig_save_writes_the_inputs_normals(tmp_path):
    """Through Rig.save (the loader's assets): LeePerrySmith.glb's own NORMALs, not recomputed ones."""
    import facebones
    from facebones.io import load_mesh
    from facebones.usd import read_usd

    src = corpus_file("lee-perry-smith/LeePerrySmith.glb")
    mesh = load_mesh(src)
    r = facebones.rig(mesh, clips=False)
    d = read_usd(r.save(tmp_path / "lee.usdc"))
    a = mesh.assets
    assert d["normals_interpolation"] == "vertex" and np.array_equal(a.vertex, np.arange(len(mesh.V)))
    want = a.normals / np.linalg.norm(a.normals, axis=1, keepdims=True)
    np.testing.assert_allclose(d["normals"], want, atol=1e-6)
    F = np.concatenate([f for _, f in mesh.parts])
    assert np.abs(vertex_normals(mesh.V, F) - want).max() > 0.01
