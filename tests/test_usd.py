"""UsdSkel export (:mod:`facebones.usd`): round trip, UsdSkel's own skinning, validators, atomic writes."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import corpus_file, require

from facebones.errors import FacebonesError
from facebones.export import build_glb
from facebones.gltf_read import pose_globals, read_glb, skin_vertices
from facebones.usd import TIME_CODES_PER_SECOND, read_usd, write_usd

try:
    from pxr import Usd, UsdSkel
except ImportError:  # the optional extra facebones[usd]; .[dev] (scripts/setup.sh) installs it
    Usd = UsdSkel = None


@pytest.fixture(autouse=True, scope="module")
def _needs_usd_core():
    require(Usd is not None, "usd-core (pxr) is not installed: run scripts/setup.sh (facebones[usd])")


@pytest.fixture(scope="module")
def rig_and_clips(suzanne):
    from facebones.expressions import build_clips
    from facebones.pipeline import rig

    r = rig(suzanne.V, suzanne.parts)
    return suzanne, r, build_clips(r)


@pytest.fixture(scope="module")
def glb_dict(rig_and_clips):
    _, r, clips = rig_and_clips
    skel = (r.joint_names, r.joint_parents, r.joint_positions)
    return read_glb(build_glb(r.V, r.parts, *skel, r.joints, r.weights, clips))


def _usd_skin(path, time=None):
    """Points skinned by UsdSkel itself (UsdSkel.Cache → skeleton + skinning queries)."""
    time = Usd.TimeCode.Default() if time is None else time
    stage = Usd.Stage.Open(str(path))
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache = UsdSkel.Cache()
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    skel_query = cache.GetSkelQuery(binding.GetSkeleton())
    xforms = skel_query.ComputeSkinningTransforms(time)
    (target,) = binding.GetSkinningTargets()
    points = target.GetPrim().GetAttribute("points").Get()
    assert target.ComputeSkinnedPoints(xforms, points, time)  # in place
    return np.asarray(points, dtype=np.float64)


def _validation_errors(path):
    """Errors of every validator usd-core registers (UsdSkel, UsdGeom, stage metadata, …)."""
    try:
        from pxr import UsdValidation
    except ImportError:  # older usd-core: no validation framework
        return []
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    return [f"{e.GetName()}: {e.GetMessage()}" for e in ctx.Validate(Usd.Stage.Open(str(path)))]


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_round_trip_of_a_rig(tmp_path, rig_and_clips, ext):
    mesh, r, clips = rig_and_clips
    out = write_usd(r, tmp_path / f"suzanne{ext}", clips)
    head = out.read_bytes()[:9]
    assert head.startswith(b"#usda 1.0") if ext == ".usda" else head[:8] == b"PXR-USDC"
    d = read_usd(out)
    assert [p.rsplit("/", 1)[-1] for p in d["joint_paths"]] == list(r.joint_names)
    assert d["joint_names"] == list(r.joint_names)
    assert d["joint_parents"].tolist() == np.asarray(r.joint_parents).tolist()
    assert d["V"].dtype == np.float32
    np.testing.assert_array_equal(d["V"], np.asarray(mesh.V, dtype=np.float32))  # every vertex, in order
    np.testing.assert_array_equal(d["joints"], r.joints)
    np.testing.assert_array_equal(d["weights"], r.weights.astype(np.float32))
    np.testing.assert_allclose(d["joint_positions"], r.joint_positions, rtol=0, atol=1e-12)
    assert [n for n, _ in d["parts"]] == [n for n, f in mesh.parts if len(f)]
    for (_, F), (_, F0) in zip(d["parts"], [p for p in mesh.parts if len(p[1])], strict=True):
        np.testing.assert_array_equal(F, F0)
    assert list(d["clips"]) == [c.name for c in clips]
    assert d["bound_clip"] == "showcase"
    hap = next(c for c in clips if c.name == "happiness")
    got = d["clips"]["happiness"]
    np.testing.assert_allclose(got["times"], hap.times, atol=1e-9)
    np.testing.assert_array_equal(got["joints"], hap.joints)
    np.testing.assert_allclose(got["translations"], hap.translations, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(got["rotations"], hap.rotations, atol=1e-6)
    assert _validation_errors(out) == []


def test_usdskel_rest_pose_reproduces_the_points(tmp_path, rig_and_clips):
    mesh, r, _ = rig_and_clips
    out = write_usd(r, tmp_path / "rest.usdc", clips=[])  # no animation: the skeleton's restTransforms
    skinned = _usd_skin(out)
    scale = float(np.ptp(mesh.V, axis=0).max())
    assert np.abs(skinned - mesh.V).max() < 1e-6 * scale


def test_usdskel_apex_matches_facebones_skinning(tmp_path, glb_dict):
    g = glb_dict
    out = write_usd(g, tmp_path / "apex.usda", bind_clip="happiness")
    c = g["clips"]["happiness"]
    k = int(np.argmax(np.abs(c["translations"] - c["translations"][0]).sum((1, 2))))  # the apex key
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (len(g["joint_names"]), 1))
    tr = g["rest_local_translations"].copy()
    rot[c["joints"]] = c["rotations"][k]
    tr[c["joints"]] = c["translations"][k]
    G = pose_globals(g["joint_parents"], g["joint_positions"], rot, tr)
    want = skin_vertices(g["V"], g["joints"], g["weights"], G, g["inverse_bind_matrices"])
    got = _usd_skin(out, Usd.TimeCode(float(c["times"][k]) * TIME_CODES_PER_SECOND))
    scale = float(np.ptp(g["V"], axis=0).max())
    assert np.abs(want - g["V"]).max() > 1e-3 * scale  # the apex really moves the face
    assert np.abs(got - want).max() < 1e-5 * scale


def test_glb_dict_input_keeps_everything(tmp_path, glb_dict):
    g = glb_dict
    d = read_usd(write_usd(g, tmp_path / "g.usd"))  # .usd: binary crate
    assert (tmp_path / "g.usd").read_bytes()[:8] == b"PXR-USDC"
    assert d["joint_names"] == g["joint_names"]
    np.testing.assert_array_equal(d["V"], g["V"])
    np.testing.assert_array_equal(d["normals"], g["normals"])
    np.testing.assert_array_equal(d["joints"], g["joints"])
    np.testing.assert_array_equal(d["weights"], g["weights"])
    np.testing.assert_allclose(np.linalg.inv(d["bind_transforms"]), g["inverse_bind_matrices"], atol=1e-9)
    assert list(d["clips"]) == list(g["clips"])
    assert d["up_axis"] == "Y" and d["meters_per_unit"] == 0.01


def test_joints_out_of_order_and_odd_names(tmp_path):
    # children listed before their parent, names that are not USD identifiers
    names = ["tip.L", "root joint", "mid-1"]
    parents = np.array([2, -1, 1])
    P = np.array([[0.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0], [1, 2, 0]], dtype=np.float32)
    F = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]])
    J = np.array([[1, 0, 0, 0], [1, 2, 0, 0], [2, 0, 0, 0], [2, 0, 0, 0], [0, 0, 0, 0], [0, 2, 0, 0]])
    W = np.array([[1, 0, 0, 0], [0.5, 0.5, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0.7, 0.3, 0, 0]])
    rig = {"V": V, "parts": [("sheet", F)], "joint_names": names, "joint_parents": parents,
           "joint_positions": P, "joints": J, "weights": W}  # fmt: skip
    out = write_usd(rig, tmp_path / "odd.usda")
    d = read_usd(out)
    assert d["joint_paths"] == ["root_joint", "root_joint/mid_1", "root_joint/mid_1/tip_L"]
    assert d["joint_names"] == ["root joint", "mid-1", "tip.L"]
    # influences still name the same joints
    named = [[d["joint_names"][j] for j in row] for row in d["joints"]]
    assert named == [[names[j] for j in row] for row in J]
    np.testing.assert_allclose(d["joint_positions"], P[[1, 2, 0]])
    assert np.abs(_usd_skin(out) - V).max() < 1e-6
    assert _validation_errors(out) == []


def test_atomic_write_and_errors(tmp_path, rig_and_clips):
    _, r, clips = rig_and_clips
    target = tmp_path / "r.usda"
    target.write_text("old")
    write_usd(r, target, clips[:1])
    assert target.read_text().startswith("#usda 1.0")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.usda"]  # no temporary files left
    with pytest.raises(FacebonesError, match=r"\.usda"):
        write_usd(r, tmp_path / "r.glb")
    with pytest.raises(FacebonesError, match="does not exist"):
        write_usd(r, tmp_path / "missing" / "r.usdc")
    with pytest.raises(FacebonesError, match="bind_clip"):
        write_usd(r, tmp_path / "x.usdc", clips, bind_clip="nope")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.usda"]
    with pytest.raises(FacebonesError, match="no such file"):
        read_usd(tmp_path / "nothing.usda")


@pytest.mark.parametrize("ext", [".usdc", ".usda"])
def test_cli_rig_writes_usd(tmp_path, ext, rig_and_clips):
    out = tmp_path / f"s{ext}"
    src = corpus_file("suzanne/suzanne.obj")
    res = subprocess.run(
        [sys.executable, "-m", "facebones.cli", "rig", str(src), "-o", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temporary files left
    head = out.read_bytes()[:9]
    assert head.startswith(b"#usda 1.0") if ext == ".usda" else head[:8] == b"PXR-USDC"
    d = read_usd(out)
    assert d["joint_names"][:2] == ["neck", "head"] and len(d["clips"]) >= 1
    _, r, clips = rig_and_clips  # the CLI's defaults are the library's: the same rig
    assert d["joint_names"] == list(r.joint_names) and list(d["clips"]) == [c.name for c in clips]
    np.testing.assert_array_equal(d["joints"], r.joints)
    np.testing.assert_allclose(d["weights"], r.weights, atol=1e-6)
    assert _validation_errors(out) == []


def test_missing_usd_core_names_the_extra(tmp_path, monkeypatch, rig_and_clips):
    """Without usd-core (the optional extra facebones[usd]): one FacebonesError naming the extra."""
    _, r, clips = rig_and_clips
    monkeypatch.setitem(sys.modules, "pxr", None)  # as if not installed
    with pytest.raises(FacebonesError, match=r"pip install 'facebones\[usd\]'"):
        write_usd(r, tmp_path / "r.usda", clips)
    with pytest.raises(FacebonesError, match=r"pip install 'facebones\[usd\]'"):
        read_usd(tmp_path / "r.usda")
    assert list(tmp_path.iterdir()) == []


def test_cli_without_usd_core_one_line_exit_2(tmp_path):
    src = corpus_file("suzanne/suzanne.obj")
    out = tmp_path / "s.usda"
    code = (
        "import sys; sys.modules['pxr'] = None; from facebones.cli import main; "
        f"sys.exit(main(['rig', {str(src)!r}, '-o', {str(out)!r}, '--quiet']))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'facebones[usd]'" in lines[0], res.stderr
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- UVs, materials, textures


@pytest.fixture(scope="module")
def ict_textured_rig(tmp_path_factory):
    from textured import random_png, textured_ict

    import facebones

    png = random_png(3)
    return facebones.rig(textured_ict(tmp_path_factory.mktemp("ict_tex"), png)), png


def _corners(parts):
    return np.concatenate([np.asarray(F).reshape(-1) for _, F in parts])


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_textured_rig_writes_uvs_material_and_texture(tmp_path, ict_textured_rig, ext):
    from pxr import UsdShade

    r, png = ict_textured_rig
    out = r.save(tmp_path / f"ict{ext}")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([out.name, "ict_0.png"])  # no temporaries
    assert (tmp_path / "ict_0.png").read_bytes() == png  # the input's image, next to the stage
    glb = read_glb(r.to_glb())
    d = read_usd(out)
    assert d["uv_interpolation"] == "faceVarying"  # ICT's UV seams: several UVs on one point
    np.testing.assert_allclose(d["uv"], glb["texcoord_0"][_corners(glb["parts"])], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(d["V"], r.V.astype(np.float32))  # points stay the input's
    for (_, F), (_, F0) in zip(d["parts"], r.parts, strict=True):
        np.testing.assert_array_equal(F, F0)
    # one material per part here (ICT's materials are distinct), bound to exactly its faces
    want = [glb["materials"][i] for i in glb["part_materials"]]
    assert [m["name"] for m in d["materials"]] == [m["name"] for m in want]
    start = 0
    for (_, F), m, g in zip(d["parts"], d["materials"], want, strict=True):
        np.testing.assert_array_equal(m["faces"], np.arange(start, start + len(F)))
        start += len(F)
        np.testing.assert_allclose(m["base_color"], g["base_color"], atol=1e-6)
        assert (m["texture"] is None) == (g["image"] is None), m["name"]
        if m["texture"] is not None:
            assert Path(m["texture"]).resolve() == (tmp_path / "ict_0.png").resolve()
    assert sum(m["texture"] is not None for m in d["materials"]) == 2  # M_Face, M_BackHead
    # UsdShade's own resolution of the bindings and the shading network
    stage = Usd.Stage.Open(str(out))
    mesh = stage.GetPrimAtPath(d["mesh_path"])
    subsets = UsdShade.MaterialBindingAPI(mesh).GetMaterialBindSubsets()
    assert len(subsets) == len(d["parts"])
    for sub in subsets:
        mat, _ = UsdShade.MaterialBindingAPI(sub.GetPrim()).ComputeBoundMaterial()
        assert mat, sub.GetPath()
        shader = mat.ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
    face_mat = UsdShade.MaterialBindingAPI(subsets[0].GetPrim()).ComputeBoundMaterial()[0]
    src = face_mat.ComputeSurfaceSource()[0].GetInput("diffuseColor").GetConnectedSources()[0][0]
    tex = UsdShade.Shader(src.source.GetPrim())
    assert tex.GetIdAttr().Get() == "UsdUVTexture" and src.sourceName == "rgb"
    assert tex.GetInput("file").Get().path == "./ict_0.png"
    reader = UsdShade.Shader(tex.GetInput("st").GetConnectedSources()[0][0].source.GetPrim())
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2" and reader.GetInput("varname").Get() == "st"
    assert _validation_errors(out) == []


def test_textured_glb_dict_gives_vertex_uvs_and_one_bound_material(tmp_path):
    from pxr import UsdShade
    from textured import random_png, textured_lee

    import facebones

    png = random_png(4, 32)
    r = facebones.rig(textured_lee(tmp_path, png, (0.9, 0.8, 0.7, 1.0)))
    (tmp_path / "out").mkdir()
    g = read_glb(r.to_glb())
    out = write_usd(g, tmp_path / "out" / "lee.usdc")
    assert sorted(p.name for p in out.parent.iterdir()) == ["lee.usdc", "lee_0.png"]
    assert (out.parent / "lee_0.png").read_bytes() == png
    d = read_usd(out)
    assert d["uv_interpolation"] == "vertex"  # a glTF input: one UV per point
    np.testing.assert_allclose(d["uv"], g["texcoord_0"][_corners(g["parts"])], rtol=0, atol=1e-6)
    (m,) = d["materials"]
    assert m["name"] == "Material.002" and Path(m["texture"]).name == "lee_0.png"
    np.testing.assert_allclose(m["base_color"], [0.9, 0.8, 0.7, 1.0], atol=1e-6)
    stage = Usd.Stage.Open(str(out))
    mesh = stage.GetPrimAtPath(d["mesh_path"])
    assert UsdShade.MaterialBindingAPI(mesh).ComputeBoundMaterial()[0].GetPath() == m["path"]
    assert _validation_errors(out) == []
    # through Rig.save (the loader's assets): also the input's sampler (read_glb dicts carry none)
    d2 = read_usd(r.save(tmp_path / "out" / "lee2.usda"))
    np.testing.assert_allclose(d2["uv"], d["uv"], rtol=0, atol=0)
    stage = Usd.Stage.Open(str(tmp_path / "out" / "lee2.usda"))
    tex_prim = stage.GetPrimAtPath(d2["materials"][0]["path"] + "/BaseColorTexture")
    assert tex_prim.GetAttribute("inputs:wrapS").Get() == "clamp"


def test_without_assets_nothing_changes(tmp_path, ict_textured_rig, glb_dict):
    """No assets (a pipeline rig, a GLB without UVs or textures, a Rig whose mesh has none): no UVs,
    no materials, no extra files, and the same bytes as a rig that never had assets."""
    import dataclasses

    r, _ = ict_textured_rig
    plain = dataclasses.replace(r, mesh=None)
    a = write_usd(plain, tmp_path / "a.usda", list(r.clips))
    b = write_usd(r, tmp_path / "b.usda", list(r.clips), assets=dataclasses.replace(r.mesh.assets, uv0=None,
                  materials=(None,) * len(r.parts)))  # fmt: skip
    assert a.read_bytes() == b.read_bytes()  # ICT's OBJ has no normals: nothing else USD would show
    text = a.read_text()
    assert "primvars:st" not in text and "Material" not in text
    write_usd(glb_dict, tmp_path / "g.usda")
    assert "primvars:st" not in (tmp_path / "g.usda").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.usda", "b.usda", "g.usda"]


def test_texture_files_are_removed_when_the_stage_cannot_be_written(tmp_path, ict_textured_rig, monkeypatch):
    import facebones.usd as fu

    r, _ = ict_textured_rig

    def fail(stage, path):
        raise FacebonesError("cannot write")

    monkeypatch.setattr(fu, "_export_atomic", fail)
    with pytest.raises(FacebonesError, match="cannot write"):
        r.save(tmp_path / "x.usda")
    assert list(tmp_path.iterdir()) == []
