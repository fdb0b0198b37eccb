"""Whole characters through FBX (Blender): armature, skin, shape keys and takes kept both ways.

``fbx_scene_to_glb`` on the corpus's Rocketbox FBX gives what the corpus's own GLB was converted to;
``glb_scene_to_fbx`` on the rigged CC0 robot keeps every joint, the face bones, the body's takes and
the face clips, and the Head's morphs; back to GLB the clips have their names again.
"""

import json
import subprocess
import textwrap

import numpy as np
import pytest
from conftest import REPO, corpus_file, require

import facebones
from facebones.blender import fbx_scene_to_glb, glb_scene_to_fbx
from facebones.character import is_character
from facebones.errors import FacebonesError
from facebones.formats.gltf import read_scene

BLENDER_PY = REPO / ".venv-blender" / "bin" / "python"
ROCKETBOX = "rocketbox-female-adult-01/rocketbox_Female_Adult_01_facial.fbx"
ROCKETBOX_GLB = "rocketbox-female-adult-01/rocketbox-female-adult-01.glb"
ROBOT = "robot-expressive/RobotExpressive.glb"
#: Seconds for the re-import script (Blender's FBX importer on the rigged robot: a few seconds).
REIMPORT_TIMEOUT_S = 300
#: Positions written by the same exporter from the same import: equal up to float32 rounding (m).
POSITION_TOL = 1e-6

REIMPORT = textwrap.dedent(
    """
    import bpy, json, sys
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=sys.argv[1])
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    print("RESULT " + json.dumps({
        "bones": {b.name: b.parent.name if b.parent else None for a in arms for b in a.data.bones},
        "actions": sorted(a.name for a in bpy.data.actions),
        "shape_keys": {m.name: [k.name for k in m.data.shape_keys.key_blocks]
                       for m in meshes if m.data.shape_keys},
    }))
    """
)


def _blender():
    require(BLENDER_PY.exists(), f"Blender venv missing ({BLENDER_PY}): run scripts/setup_blender.sh")


def _skeleton(scene):
    """Joint names of the first skin and each joint's parent name."""
    nodes, parents = scene.nodes, scene.parents()
    joints = scene.doc["skins"][0]["joints"]
    return [nodes[j]["name"] for j in joints], {
        nodes[j]["name"]: nodes[parents[j]].get("name") if parents[j] >= 0 else None for j in joints
    }


def _target_names(scene):
    return [(m.get("extras") or {}).get("targetNames") for m in scene.doc["meshes"]]


@pytest.fixture(scope="module")
def rocketbox_glb(tmp_path_factory):
    _blender()
    src = corpus_file(ROCKETBOX)
    out = tmp_path_factory.mktemp("rb") / "rocketbox.glb"
    info = fbx_scene_to_glb(src, out)
    return info, out


def test_rocketbox_fbx_keeps_skeleton_morphs_and_take(rocketbox_glb):
    info, out = rocketbox_glb
    scene = read_scene(out)
    assert is_character(scene)
    joints, parents = _skeleton(scene)
    assert len(joints) == 80 and "Bip01 Head" in joints and "Bip01 MJaw" in joints
    assert parents["Bip01 Head"] == "Bip01 Neck" and parents["Bip01 LEye"] == "Bip01 Head"
    (names,) = [t for t in _target_names(scene) if t]
    assert len(names) == 175 and "AK_09_EyeBlinkLeft" in names and "AA_VI_00_Sil" in names
    assert len(scene.doc["animations"]) >= 1 and info["takes"] == ["Take 001|BaseLayer"]
    assert [a["name"] for a in scene.doc["animations"]] == info["takes"]
    mesh_nodes = [n for n in scene.nodes if "mesh" in n]
    assert all(not {"translation", "rotation", "scale", "matrix"} & set(n) for n in mesh_nodes)


def test_rocketbox_glb_matches_the_corpus_conversion(rocketbox_glb):
    _, out = rocketbox_glb
    ours, theirs = read_scene(out), read_scene(corpus_file(ROCKETBOX_GLB))
    assert _skeleton(ours) == _skeleton(theirs)
    assert _target_names(ours) == _target_names(theirs)
    prims = [(m, p) for m in ours.doc["meshes"] for p in m["primitives"]]
    ref = [(m, p) for m in theirs.doc["meshes"] for p in m["primitives"]]
    assert len(prims) == len(ref)
    for (_, p), (_, q) in zip(prims, ref, strict=True):
        a, b = ours.accessor(p["attributes"]["POSITION"]), theirs.accessor(q["attributes"]["POSITION"])
        assert a.shape == b.shape
        np.testing.assert_allclose(a, b, atol=POSITION_TOL)
    W0, W1 = ours.world_matrices(), theirs.world_matrices()
    (i,) = [k for k, n in enumerate(ours.nodes) if "skin" in n]
    (j,) = [k for k, n in enumerate(theirs.nodes) if "skin" in n]
    for a, b in zip(ours.skinned_positions(i, W0), theirs.skinned_positions(j, W1), strict=True):
        np.testing.assert_allclose(a, b, atol=POSITION_TOL)


@pytest.fixture(scope="module")
def robot_fbx(tmp_path_factory):
    _blender()
    tmp = tmp_path_factory.mktemp("robot")
    glb = facebones.rig(corpus_file(ROBOT)).save(tmp / "r.glb")
    fbx = tmp / "r.fbx"
    info = glb_scene_to_fbx(glb, fbx)
    proc = subprocess.run(
        [str(BLENDER_PY), "-c", REIMPORT, str(fbx)],
        capture_output=True,
        text=True,
        timeout=REIMPORT_TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (line,) = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    return read_scene(glb), fbx, info, json.loads(line[len("RESULT ") :])


def test_robot_character_to_fbx_keeps_bones_takes_and_shape_keys(robot_fbx):
    scene, fbx, info, back = robot_fbx
    joints = {scene.nodes[j]["name"] for s in scene.doc["skins"] for j in s["joints"]}
    bones = back["bones"]
    assert joints <= set(bones)
    assert "Jaw" in bones and sum(b.startswith("facebones_") for b in bones) >= 10
    assert bones["Head"] == "Neck" and bones["Jaw"] == "Head"
    assert all(bones[b] is not None for b in bones if b.startswith("facebones_"))
    takes = {a.rsplit("|", 1)[-1] for a in back["actions"] if not a.startswith("Key|")}
    clips = {a["name"] for a in scene.doc["animations"]}
    assert clips <= takes and {"Dance", "Idle", "happiness", "surprise"} <= takes
    assert {"Angry", "Surprised", "Sad"} <= set(back["shape_keys"]["Head"])
    assert set(info["bones"]) == set(bones) and fbx.stat().st_size > 0


def test_robot_fbx_back_to_glb_names_the_clips_again(robot_fbx, tmp_path):
    scene, fbx, _, _ = robot_fbx
    info = fbx_scene_to_glb(fbx, tmp_path / "back.glb")
    back = read_scene(tmp_path / "back.glb")
    assert is_character(back)
    names = [a["name"] for a in back.doc["animations"]]
    assert sorted(names) == sorted(a["name"] for a in scene.doc["animations"]) == sorted(info["takes"])
    joints = {back.nodes[j]["name"] for s in back.doc["skins"] for j in s["joints"]}
    assert {scene.nodes[j]["name"] for s in scene.doc["skins"] for j in s["joints"]} <= joints
    assert ["Angry", "Surprised", "Sad"] in _target_names(back)


@pytest.mark.parametrize(
    "content",
    [b"Kaydara FBX Binary  \x00" + b"\x00" * 64, b"; FBX 7.4.0 project file\n", None],
    ids=["zeros", "ascii", "truncated"],
)
def test_broken_fbx_is_one_error_line(content, tmp_path):
    _blender()
    bad = tmp_path / "broken.fbx"
    if content is None:
        content = corpus_file(ROCKETBOX).read_bytes()[:1_000_000]
    bad.write_bytes(content)
    with pytest.raises(FacebonesError) as exc:
        fbx_scene_to_glb(bad, tmp_path / "o.glb")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(str(bad)) and "could not import the FBX" in msg
    assert list(tmp_path.iterdir()) == [bad]  # nothing partial left


def test_glb_without_armature_is_one_error_line(tmp_path):
    _blender()
    with pytest.raises(FacebonesError, match="no armature") as exc:
        glb_scene_to_fbx(corpus_file("lee-perry-smith/LeePerrySmith.glb"), tmp_path / "o.fbx")
    assert "\n" not in str(exc.value)
    assert list(tmp_path.iterdir()) == []


def test_without_blender_both_directions_name_the_setup(tmp_path, monkeypatch):
    fbx, glb = tmp_path / "c.fbx", tmp_path / "c.glb"
    fbx.write_bytes(b"Kaydara FBX Binary  \x00" + b"\x00" * 64)
    glb.write_bytes(b"glTF")
    monkeypatch.setenv("FACEBONES_BLENDER_PYTHON", str(tmp_path / "no-blender"))
    for call, src, dst in ((fbx_scene_to_glb, fbx, "o.glb"), (glb_scene_to_fbx, glb, "o.fbx")):
        with pytest.raises(FacebonesError, match="setup_blender.sh") as exc:
            call(src, tmp_path / dst)
        assert "\n" not in str(exc.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.fbx", "c.glb"]


def test_paths_are_checked_before_blender(tmp_path):
    with pytest.raises(FacebonesError, match="no such FBX file"):
        fbx_scene_to_glb(tmp_path / "missing.fbx", tmp_path / "o.glb")
    src = tmp_path / "c.fbx"
    src.write_bytes(b"x")
    with pytest.raises(FacebonesError, match=r"must end in \.glb"):
        fbx_scene_to_glb(src, tmp_path / "o.fbx")
