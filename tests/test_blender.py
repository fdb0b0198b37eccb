"""Blender round trips: corpus rigs import into Blender, FBX export, and the Blender add-on.

Blender (bpy 5.0.1, Python 3.11, numpy < 2) runs from its own venv, ``.venv-blender``
(``scripts/setup_blender.sh``), in subprocesses that print JSON; without that venv the tests that
need it skip locally and fail under ``CI=true``. Rigs are made once per module with the CLI.
"""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import CORPUS, REPO, corpus_file, require

from facebones.errors import FacebonesError
from facebones.gltf_read import read_glb

BLENDER_PY = Path(os.environ.get("FACEBONES_BLENDER_PYTHON") or REPO / ".venv-blender" / "bin" / "python")


@pytest.fixture(scope="session")
def blender_venv():
    """Session scope, so it runs before the (module-scoped, slow) ``rigs``."""
    require(
        BLENDER_PY.exists(),
        f"Blender venv missing ({BLENDER_PY}): run scripts/setup_blender.sh (installs bpy 5.0.1)",
    )


from facebones.expressions import AUS, au_clip_name  # noqa: E402

needs_blender = pytest.mark.usefixtures("blender_venv")
CLIPS = {"happiness", "anger", "sadness", "fear", "disgust", "surprise", "blink", "jaw_open", "showcase"} | {
    au_clip_name(au) for au in AUS
}
HEADS = sorted(CORPUS.glob("*/*.obj"))
ADDON_HEAD = "generic_neutral_mesh"  # ICT-FaceKit: 26k vertices, 12 materials (parts), eyes and teeth

# Blender-side helpers shared by every script (run inside .venv-blender, never imported here).
BL_COMMON = textwrap.dedent(
    '''
    import json
    import sys

    import bpy
    import numpy as np


    def emit(obj):
        sys.stdout.write("FBJSON " + json.dumps(obj) + "\\n")
        sys.stdout.flush()


    def world(obj, P):
        M = np.array(obj.matrix_world)
        return P @ M[:3, :3].T + M[:3, 3]


    def rest_world(obj):
        P = np.empty(len(obj.data.vertices) * 3)
        obj.data.vertices.foreach_get("co", P)
        return world(obj, P.reshape(-1, 3))


    def evaluated_world(obj):
        dg = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(dg)
        m = ev.to_mesh()
        P = np.empty(len(m.vertices) * 3)
        m.vertices.foreach_get("co", P)
        ev.to_mesh_clear()
        return world(obj, P.reshape(-1, 3))


    def reset_pose(arm):
        for pb in arm.pose.bones:
            pb.location = (0, 0, 0)
            pb.rotation_quaternion = (1, 0, 0, 0)
            pb.rotation_euler = (0, 0, 0)
            pb.scale = (1, 1, 1)


    def find_action(clip):
        # an FBX take comes back as "<armature>|<take>" (and "Key|…|<take>" for its shape-key channel)
        hits = [
            a
            for a in bpy.data.actions
            if (a.name == clip or a.name.endswith("|" + clip)) and not a.name.startswith("Key|")
        ]
        return hits[0] if len(hits) == 1 else None


    def play_apex(arm, obj, clip):
        """The mesh (world) at the clip's apex, played as the clip; then back to rest. Returns the
        positions and the apex frame."""
        ad = arm.animation_data or arm.animation_data_create()
        act = find_action(clip)
        ad.action = act
        if ad.action_slot is None and len(act.slots):
            ad.action_slot = act.slots[0]
        apex = int(round(sum(act.frame_range) / 2))
        bpy.context.scene.frame_set(apex)
        P = evaluated_world(obj)
        ad.action = None
        reset_pose(arm)
        return P, apex


    def shape_vs_clip(arm, obj, clip):
        """Largest distance between the mesh at shape key ``clip`` (armature at rest) and at the
        clip's apex (no shape key), as the scene shows them."""
        keys = obj.data.shape_keys
        if keys.animation_data is not None:
            keys.animation_data.action = None
        ad = arm.animation_data or arm.animation_data_create()
        ad.action = None
        reset_pose(arm)
        bpy.context.scene.frame_set(0)
        keys.key_blocks[clip].value = 1.0
        S = evaluated_world(obj)
        keys.key_blocks[clip].value = 0.0
        return float(np.abs(S - play_apex(arm, obj, clip)[0]).max())


    def nearest(R, points, k=5):
        return np.concatenate([np.argsort(((R - p) ** 2).sum(1))[:k] for p in points])


    def jaw_metrics(arm, obj, up):
        """Rest error, and how far chin / forehead vertices move at the jaw_open clip's apex."""
        up = np.asarray(up, float) / np.linalg.norm(up)
        ad = arm.animation_data or arm.animation_data_create()
        for t in ad.nla_tracks:
            t.mute = True
        ad.action = None
        reset_pose(arm)
        bpy.context.scene.frame_set(0)
        R = rest_world(obj)
        size = float(np.linalg.norm(np.ptp(R, 0)))
        rest_err = float(np.abs(evaluated_world(obj) - R).max())
        P, apex = play_apex(arm, obj, "jaw_open")
        D = P - R
        Mw = arm.matrix_world
        bones = arm.data.bones
        parent = lambda b: b.parent.name if b.parent is not None else None  # noqa: E731
        lower = [b for b in bones if parent(b) == "jaw"]
        upper = [b for b in bones if parent(b) == "head" and b.name.startswith("face_")]
        pos = lambda bs: np.array([tuple(Mw @ b.head_local) for b in bs])  # noqa: E731
        top = pos(upper)[np.argsort(pos(upper) @ up)[-3:]]
        chin = nearest(R, pos(lower)) if lower else np.zeros(0, int)  # a head with no mouth may have none
        brow = nearest(R, top)
        return {
            "size": size,
            "rest_err": rest_err,
            "apex": apex,
            "lower_bones": len(lower),
            "max_move": float(np.linalg.norm(D, axis=1).max()),
            "chin_move": float(np.linalg.norm(D[chin], axis=1).mean()) if len(chin) else 0.0,
            "chin_down": float(-(D[chin] @ up).mean()) if len(chin) else 0.0,
            "forehead_move": float(np.linalg.norm(D[brow], axis=1).max()),
        }


    def weighted_groups(obj):
        names = {g.index: g.name for g in obj.vertex_groups}
        used = {g.group for v in obj.data.vertices for g in v.groups if g.weight > 0}
        return sorted(names[i] for i in used)
    '''
)

CHECK_GLB = textwrap.dedent(
    """
    for glb, up in json.loads(sys.argv[1]):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.gltf(filepath=glb, disable_bone_shape=True)
        arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
        meshes = [o for o in bpy.data.objects if o.type == "MESH"]
        arm, obj = arms[0], meshes[0]
        emit({
            "glb": glb,
            "armatures": len(arms),
            "meshes": len(meshes),
            "bones": [b.name for b in arm.data.bones],
            "groups": [g.name for g in obj.vertex_groups],
            "weighted": weighted_groups(obj),
            "modifiers": [(m.type, m.object.name if m.object else None) for m in obj.modifiers],
            "arm_name": arm.name,
            "actions": sorted(a.name for a in bpy.data.actions),
            "jaw": jaw_metrics(arm, obj, up),
        })
    """
)

CHECK_FBX = textwrap.dedent(
    """
    fbx, up = sys.argv[1], json.loads(sys.argv[2])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=fbx)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    arm, obj = arms[0], meshes[0]
    emit({
        "armatures": len(arms),
        "bones": [b.name for b in arm.data.bones],
        "vertices": len(obj.data.vertices),
        "weighted": weighted_groups(obj),
        "actions": sorted(a.name for a in bpy.data.actions if not a.name.startswith("Key|")),
        "jaw": jaw_metrics(arm, obj, up),
        "shapes": [k.name for k in obj.data.shape_keys.key_blocks] if obj.data.shape_keys else [],
        "shape_vs_clip": {c: shape_vs_clip(arm, obj, c) for c in ("jaw_open", "happiness", "AU12")},
    })
    """
)

CHECK_ADDON = textwrap.dedent(
    """
    zip_path, obj_path, fb_python, mode = sys.argv[1:5]
    up = json.loads(sys.argv[5])
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if mode == "legacy":
        bpy.ops.preferences.addon_install(filepath=zip_path)
        bpy.ops.preferences.addon_enable(module="facebones_rig")
        module = "facebones_rig"
    else:
        bpy.ops.extensions.package_install_files(
            filepath=zip_path, repo="user_default", enable_on_install=True
        )
        module = "bl_ext.user_default.facebones_rig"
    out = {
        "enabled": module in bpy.context.preferences.addons,
        "operator": hasattr(bpy.types, "FACEBONES_OT_rig_face"),
        "panel": hasattr(bpy.types, "FACEBONES_PT_panel"),
    }
    if mode == "legacy":
        emit(out)
        raise SystemExit(0)

    def try_rig(**kw):
        try:
            return {"result": sorted(bpy.ops.facebones.rig_face(**kw))}
        except RuntimeError as exc:
            return {"error": str(exc).strip()}

    # facebones is found through the add-on preference (FACEBONES_PYTHON is not set)
    prefs = bpy.context.preferences.addons[module].preferences
    bpy.ops.wm.obj_import(filepath=obj_path)
    obj = bpy.context.active_object
    obj.location = (0.5, -2.0, 3.0)  # placed, scaled: the rig must land on the head as the scene shows it
    obj.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.update()
    W0 = np.array(obj.matrix_world)
    R0 = rest_world(obj)
    prefs.python = "/nonexistent/python"
    out["bad_python"] = try_rig()
    prefs.python = fb_python
    bpy.context.scene.facebones.seed = 3  # the panel's settings reach the operator
    n_objects = len(bpy.data.objects)
    out["rig"] = try_rig()
    arm = obj.parent
    out["arm"] = None
    if arm is not None:
        out["arm"] = {"name": arm.name, "type": arm.type, "tag": bool(arm.get("facebones_rig"))}
    if arm is not None and arm.type == "ARMATURE":
        out["objects_added"] = len(bpy.data.objects) - n_objects
        out["seed"] = arm.get("facebones_rig_seed")
        out["density"] = arm.get("facebones_rig_density")
        out["bones"] = [b.name for b in arm.data.bones]
        out["groups"] = [g.name for g in obj.vertex_groups]
        out["weighted"] = weighted_groups(obj)
        tot = np.zeros(len(obj.data.vertices))
        for v in obj.data.vertices:
            tot[v.index] = sum(g.weight for g in v.groups)
        out["weight_sum"] = [float(tot.min()), float(tot.max())]
        out["modifiers"] = [(m.type, m.object.name if m.object else None) for m in obj.modifiers]
        out["actions"] = sorted(a.name for a in bpy.data.actions if not a.name.startswith("fbc."))
        out["controls"] = list(arm.get("facebones_controls", []))
        out["limit_constraints"] = sum(
            c.type in ("LIMIT_ROTATION", "LIMIT_LOCATION") for pb in arm.pose.bones for c in pb.constraints
        )
        out["world_change"] = float(np.abs(np.array(obj.matrix_world) - W0).max())
        ad = arm.animation_data
        out["active_action"] = ad.action.name if ad and ad.action else None
        out["rest_vs_input"] = float(np.abs(evaluated_world(obj) - R0).max())
        out["jaw"] = jaw_metrics(arm, obj, up)
        out["meshes"] = len(bpy.data.meshes)

        # rig again, telling facebones the scene's axes: the old rig is replaced, not stacked
        bpy.context.view_layer.objects.active = obj
        out["rerig"] = try_rig(orientation="SCENE")
        arm = obj.parent
        out["rerig_info"] = {
            "arm": arm.name,
            "orientation": arm.get("facebones_rig_orientation"),
            "armatures": sum(o.type == "ARMATURE" for o in bpy.data.objects),
            "armature_data": len(bpy.data.armatures),
            "modifiers": [(m.type, m.object.name if m.object else None) for m in obj.modifiers],
            "groups": sorted(g.name for g in obj.vertex_groups),
            "bones": sorted(b.name for b in arm.data.bones),
            "actions": sorted(a.name for a in bpy.data.actions if not a.name.startswith("fbc.")),
            "control_actions": sum(a.name.startswith("fbc.") for a in bpy.data.actions),
            "controls": len(arm.get("facebones_controls", [])),
            "world_change": float(np.abs(np.array(obj.matrix_world) - W0).max()),
            "rest_vs_input": float(np.abs(evaluated_world(obj) - R0).max()),
            "jaw": jaw_metrics(arm, obj, up),
        }

    # failure cases: a single triangle, a mesh without faces, a non-mesh object
    n_objects = len(bpy.data.objects)
    me = bpy.data.meshes.new("tri")
    me.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [(0, 1, 2)])
    tri = bpy.data.objects.new("tri", me)
    bpy.context.scene.collection.objects.link(tri)
    bpy.context.view_layer.objects.active = tri
    out["tri"] = try_rig()
    out["tri_groups"] = len(tri.vertex_groups)
    me2 = bpy.data.meshes.new("pts")
    me2.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])
    pts = bpy.data.objects.new("pts", me2)
    bpy.context.scene.collection.objects.link(pts)
    bpy.context.view_layer.objects.active = pts
    out["no_faces"] = try_rig()
    empty = bpy.data.objects.new("empty", None)
    bpy.context.scene.collection.objects.link(empty)
    bpy.context.view_layer.objects.active = empty
    out["not_mesh"] = try_rig()
    out["objects_after_failures"] = len(bpy.data.objects) - n_objects
    emit(out)
    """
)


def run_blender(script: str, *args: str, env: dict | None = None, timeout: float = 300) -> list:
    """Run a script with Blender's Python; return the JSON objects it emitted."""
    import tempfile

    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
        fh.write(BL_COMMON + "\n" + script)
    try:
        full_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
        full_env.update(env or {})
        proc = subprocess.run(
            [str(BLENDER_PY), fh.name, *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=full_env,
            stdin=subprocess.DEVNULL,
        )
    finally:
        os.unlink(fh.name)
    if proc.returncode != 0:
        pytest.fail(
            f"Blender script failed ({proc.returncode}):\n{proc.stderr[-3000:]}\n{proc.stdout[-2000:]}"
        )
    return [json.loads(ln[7:]) for ln in proc.stdout.splitlines() if ln.startswith("FBJSON ")]


def blender_up(report: dict) -> list:
    """The head's up axis in Blender coordinates (the glTF and OBJ importers map (x, y, z) to (x, -z, y))."""
    x, y, z = report["frame"]["y_up"]
    return [x, -z, y]


@pytest.fixture(scope="module")
def rigs(tmp_path_factory):
    """Every corpus head rigged once by the CLI: name → {obj, glb, report, joints, weighted}."""
    require(HEADS, f"no corpus heads in {CORPUS} (set FACEBONES_CORPUS)")
    out = tmp_path_factory.mktemp("blender_rigs")
    rigs = {}
    for src in HEADS:
        glb, rep = out / f"{src.stem}.glb", out / f"{src.stem}.json"
        cmd = [sys.executable, "-m", "facebones.cli", "rig", str(src), "-o", str(glb), "--quiet"]
        proc = subprocess.run([*cmd, "--report", str(rep)], capture_output=True, text=True, cwd=REPO)
        assert proc.returncode == 0, proc.stderr
        g = read_glb(glb.read_bytes())
        names = g["joint_names"]
        weighted = {names[j] for j, w in zip(g["joints"].ravel(), g["weights"].ravel(), strict=True) if w > 0}
        rigs[src.stem] = {
            "obj": src,
            "glb": glb,
            "report": json.loads(rep.read_text()),
            "joints": names,
            "weighted": weighted,
            "clips": set(g["clips"]),
        }
    return rigs


def assert_jaw(jaw: dict, what: str, mouth: bool = True) -> None:
    s = jaw["size"]
    assert jaw["rest_err"] < 1e-4 * s, (what, jaw)
    if not mouth:  # a head where no mouth was found (the robot): jaw_open leaves it still, and no
        # bone needs to hang under the jaw (the robot's face bones may all sit above its chin line)
        assert jaw["max_move"] < 1e-4 * s, (what, jaw)
        return
    assert jaw["lower_bones"] > 0, what
    assert jaw["chin_move"] > 0.01 * s, (what, jaw)  # the jaw drop moves the chin and lower lip
    assert jaw["chin_down"] > 0.005 * s, (what, jaw)  # ... downwards
    assert jaw["forehead_move"] < 1e-3 * s, (what, jaw)  # ... and leaves the forehead alone


@needs_blender
def test_corpus_rigs_import_into_blender(rigs):
    todo = [[str(r["glb"]), blender_up(r["report"])] for r in rigs.values()]
    res = {Path(d["glb"]).stem: d for d in run_blender(CHECK_GLB, json.dumps(todo))}
    assert set(res) == set(rigs)
    for name, r in rigs.items():
        d = res[name]
        assert (d["armatures"], d["meshes"]) == (1, 1), name
        assert set(d["bones"]) == set(r["joints"]), name  # every joint, names kept
        assert len(d["bones"]) == len(r["joints"]), name
        assert set(d["groups"]) >= r["weighted"], name  # a vertex group for every weighted joint
        assert set(d["weighted"]) == r["weighted"], name
        assert d["modifiers"] == [["ARMATURE", d["arm_name"]]], name
        assert r["clips"] == CLIPS, name
        assert set(d["actions"]) == CLIPS, name  # Blender names each action after its glTF animation
        assert_jaw(d["jaw"], name, r["report"]["landmarks"]["mouth_found"])


@needs_blender
def test_fbx_export_reimports(rigs, tmp_path):
    from facebones.blender import write_fbx

    r = rigs.get("suzanne") or next(iter(rigs.values()))
    dst = tmp_path / "head.fbx"
    info = write_fbx(r["glb"], dst)
    assert dst.stat().st_size > 10_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.fbx"]  # temp file renamed, nothing left
    assert set(info["bones"]) == set(r["joints"]) and set(info["actions"]) == CLIPS
    (d,) = run_blender(CHECK_FBX, str(dst), json.dumps(blender_up(r["report"])))
    assert d["armatures"] == 1
    assert sorted(d["bones"]) == sorted(r["joints"])  # no leaf bones, same names
    assert d["vertices"] == r["report"]["vertices"]
    assert set(d["weighted"]) == r["weighted"]
    # FBX takes come back as "<armature>|<take>" actions, one per clip
    assert sorted(a.rsplit("|", 1)[-1] for a in d["actions"]) == sorted(CLIPS)
    assert_jaw(d["jaw"], "fbx")
    # the controls travel as blend shapes named after them (FBX has no drivers): each emotion, AU,
    # mirrored half, blink and jaw_open; at 1 each is the clip's apex (1e-4 of the size)
    assert set(info["shapes"]) >= CLIPS - {"showcase"} and {"AU12_L", "AU12_R"} <= set(info["shapes"])
    assert set(d["shapes"]) >= set(info["shapes"])
    for clip, err in d["shape_vs_clip"].items():
        assert err < 1e-4 * d["jaw"]["size"], (clip, err)


@needs_blender
def test_fbx_export_errors(rigs, tmp_path):
    from facebones.blender import write_fbx

    r = next(iter(rigs.values()))
    with pytest.raises(FacebonesError, match="must end in .fbx"):
        write_fbx(r["glb"], tmp_path / "x.glb")
    with pytest.raises(FacebonesError, match="does not exist"):
        write_fbx(r["glb"], tmp_path / "no" / "x.fbx")
    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a glb")
    with pytest.raises(FacebonesError, match="FBX export failed in Blender"):
        write_fbx(bad, tmp_path / "bad.fbx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.glb"]


CHECK_TEXTURES = textwrap.dedent(
    """
    import hashlib

    for path in sys.argv[1:]:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        if path.endswith(".fbx"):
            bpy.ops.import_scene.fbx(filepath=path)
        else:
            bpy.ops.import_scene.gltf(filepath=path, disable_bone_shape=True)
        (obj,) = [o for o in bpy.data.objects if o.type == "MESH"]
        me = obj.data
        mats = []
        for slot in obj.material_slots:
            ma = slot.material
            texs = []
            for node in (ma.node_tree.nodes if ma and ma.node_tree else []):
                if node.type != "TEX_IMAGE" or node.image is None:
                    continue
                img = node.image
                data = bytes(img.packed_file.data) if img.packed_file else b""
                to = [(ln.to_node.type, ln.to_socket.name) for ln in node.outputs["Color"].links]
                texs.append({
                    "sha256": hashlib.sha256(data).hexdigest() if data else None,
                    "size": list(img.size),
                    "links": to,
                    "mean_rgb": np.asarray(img.pixels[:]).reshape(-1, 4)[:, :3].mean(0).tolist(),
                })
            mats.append({"name": ma.name if ma else None, "textures": texs})
        uv = np.zeros((len(me.vertices), 2))
        spread = 0.0
        if me.uv_layers:
            lv = np.empty(len(me.loops), dtype=np.int64)
            me.loops.foreach_get("vertex_index", lv)
            luv = np.empty(len(me.loops) * 2)
            me.uv_layers[0].data.foreach_get("uv", luv)
            luv = luv.reshape(-1, 2)
            uv[lv] = luv
            spread = float(np.abs(uv[lv] - luv).max())  # one UV per vertex (no merged seams)
        emit({"path": path, "materials": mats, "uv_layers": len(me.uv_layers), "uv": uv.tolist(),
              "uv_spread": spread, "vertices": len(me.vertices)})
    """
)


def _decode_png(data: bytes):
    import io

    from PIL import Image

    return Image.open(io.BytesIO(data)).convert("RGB")


@needs_blender
def test_textures_survive_gltf_import_and_fbx_export(tmp_path):
    """A rig built from a textured input: Blender's glTF import gets the texture on an Image Texture
    node feeding Base Color, the UVs on the mesh; the FBX (Rig.save → write_fbx) embeds the image,
    so re-importing the FBX alone (the GLB gone) gives the same image and UVs."""
    import hashlib

    from textured import random_png, textured_lee

    import facebones

    png = random_png(5, 32)
    (tmp_path / "in").mkdir()
    r = facebones.rig(textured_lee(tmp_path / "in", png))
    (tmp_path / "out").mkdir()
    glb, fbx_file = r.save(tmp_path / "out" / "lee.glb"), r.save(tmp_path / "out" / "lee.fbx")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["lee.fbx", "lee.glb"]  # one file each
    g = read_glb(glb.read_bytes())
    want_uv = g["texcoord_0"].astype(np.float64) * [1, -1] + [0, 1]  # Blender's v runs up
    sha = hashlib.sha256(png).hexdigest()
    mean = np.asarray(_decode_png(png), dtype=np.float64).reshape(-1, 3).mean(0) / 255
    res = {Path(d["path"]).suffix: d for d in run_blender(CHECK_TEXTURES, str(glb), str(fbx_file))}
    for ext in (".glb", ".fbx"):
        d = res[ext]
        assert d["vertices"] == len(g["V"]), ext
        (m,) = d["materials"]
        assert m["name"].startswith("Material.002"), (ext, m["name"])
        (t,) = m["textures"]
        assert t["sha256"] == sha, ext  # the input's PNG, byte for byte (packed in Blender)
        assert t["size"] == [32, 32] and ["BSDF_PRINCIPLED", "Base Color"] in t["links"], (ext, t)
        np.testing.assert_allclose(t["mean_rgb"], mean, atol=2 / 255)  # pixels read, not just bytes
        assert d["uv_layers"] == 1 and d["uv_spread"] < 1e-6, ext
        np.testing.assert_allclose(np.asarray(d["uv"]), want_uv, atol=1e-5, err_msg=ext)
    # the FBX really carries the bytes: the PNG is inside the file, nothing was written beside it
    assert png in fbx_file.read_bytes()


def test_fbx_without_blender_says_how_to_install(tmp_path, monkeypatch):
    from facebones.blender import fbx

    glb = tmp_path / "a.glb"
    glb.write_bytes(b"glTF")
    monkeypatch.delenv("FACEBONES_BLENDER_PYTHON", raising=False)
    monkeypatch.setattr(fbx, "BLENDER_VENV", tmp_path / "missing-venv")
    msg = "FBX export needs Blender: run scripts/setup_blender.sh (installs bpy 5.0.1 in .venv-blender)"
    with pytest.raises(FacebonesError) as ei:
        fbx.write_fbx(glb, tmp_path / "a.fbx")
    assert str(ei.value) == msg
    monkeypatch.setenv("FACEBONES_BLENDER_PYTHON", str(tmp_path / "nope"))
    with pytest.raises(FacebonesError, match="setup_blender.sh"):
        fbx.write_fbx(glb, tmp_path / "a.fbx")
    assert not (tmp_path / "a.fbx").exists()


def _addon_core():
    spec = importlib.util.spec_from_file_location(
        "facebones_addon_core", REPO / "facebones" / "blender" / "addon" / "core.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_addon_core_obj_and_skin(suzanne, tmp_path, monkeypatch):
    """The add-on's bpy-free half: OBJ writing keeps vertex order, the GLB skin reader matches facebones'."""
    from facebones.export import build_glb
    from facebones.expressions import build_clips
    from facebones.io import load_mesh
    from facebones.pipeline import rig

    core = _addon_core()
    r = rig(suzanne.V, suzanne.parts)
    data = build_glb(
        r.V, r.parts, r.joint_names, r.joint_parents, r.joint_positions, r.joints, r.weights, build_clips(r)
    )
    glb = tmp_path / "s.glb"
    glb.write_bytes(data)
    names, joints, weights = core.read_skin(str(glb))
    assert sorted(core.read_clip_names(str(glb))) == sorted(CLIPS)
    g = read_glb(data)
    assert names == g["joint_names"]
    np.testing.assert_array_equal(joints, g["joints"])
    np.testing.assert_array_equal(weights, g["weights"])
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 5, 5]], float)
    p = tmp_path / "q.obj"
    core.write_obj(str(p), V, [4, 3], [0, 1, 2, 3, 0, 2, 4], [0, 1], ["skin", "eye"])
    m = load_mesh(p)
    np.testing.assert_array_equal(m.V, V)
    assert [n for n, _ in m.parts] == ["skin", "eye"]
    assert m.parts[0][1].tolist() == [[0, 1, 2], [0, 2, 3]]
    assert core.error_line("noise\nfacebones: error: bad mesh\n") == "facebones: error: bad mesh"
    monkeypatch.setenv("FACEBONES_PYTHON", str(tmp_path / "nope"))
    with pytest.raises(core.RigError, match="FACEBONES_PYTHON"):
        core.facebones_command("")
    assert core.facebones_command(sys.executable) == [sys.executable, "-m", "facebones.cli"]


def test_addon_versions_match_the_package():
    import re

    import facebones

    manifest = (REPO / "facebones" / "blender" / "addon" / "blender_manifest.toml").read_text()
    assert re.search(r'^version = "([^"]+)"', manifest, re.M).group(1) == facebones.__version__
    init = (REPO / "facebones" / "blender" / "addon" / "__init__.py").read_text()
    bl = re.search(r'"version": \((\d+), (\d+), (\d+)\)', init).groups()
    assert ".".join(bl) == facebones.__version__


@needs_blender
def test_addon_installs_and_rigs_in_place(rigs, tmp_path):
    zip_path = tmp_path / "facebones_blender_addon.zip"
    subprocess.run(["bash", str(REPO / "scripts" / "build_addon.sh"), str(zip_path)], check=True, cwd=REPO)
    r = rigs.get(ADDON_HEAD) or next(iter(rigs.values()))
    env = {"BLENDER_USER_RESOURCES": str(tmp_path / "blender_user")}  # keep ~/.config/blender untouched
    args = [str(zip_path), str(r["obj"]), sys.executable]
    up = json.dumps(blender_up(r["report"]))
    (leg,) = run_blender(CHECK_ADDON, *args, "legacy", up, env={**env, "FACEBONES_PYTHON": ""})
    assert leg == {"enabled": True, "operator": True, "panel": True}
    env["BLENDER_USER_RESOURCES"] = str(tmp_path / "blender_user_ext")
    (d,) = run_blender(CHECK_ADDON, *args, "extension", up, env={**env, "FACEBONES_PYTHON": ""})
    assert d["enabled"] and d["operator"] and d["panel"]
    assert d["bad_python"]["error"].startswith("Error: facebones: error:"), d["bad_python"]
    assert d["rig"] == {"result": ["FINISHED"]}, d["rig"]
    assert d["arm"]["type"] == "ARMATURE" and d["arm"]["tag"]
    assert d["objects_added"] == 1  # the armature; the imported mesh was discarded
    assert d["meshes"] == 1
    assert (d["seed"], d["density"]) == (3, "sparse")
    assert len(d["bones"]) == len(set(d["bones"])) == len(r["joints"])
    assert set(d["groups"]) == set(d["bones"])  # one vertex group per joint
    assert set(d["weighted"]) >= {"head", "jaw"} and len(d["weighted"]) > 0.8 * len(d["bones"])
    assert abs(d["weight_sum"][0] - 1) < 1e-3 and abs(d["weight_sum"][1] - 1) < 1e-3
    assert d["modifiers"] == [["ARMATURE", d["arm"]["name"]]]
    assert set(d["actions"]) == CLIPS and d["active_action"] is None
    assert {"jaw_open", "blink", "happiness", "AU12", "AU12_L", "AU12_R"} <= set(d["controls"])  # issue 13
    assert d["limit_constraints"] >= len(r["joints"])
    assert d["world_change"] < 1e-6  # rigged in place
    size = d["jaw"]["size"]
    assert d["rest_vs_input"] < 1e-4 * size
    assert_jaw(d["jaw"], "add-on")
    assert d["rerig"] == {"result": ["FINISHED"]}, d["rerig"]
    rr = d["rerig_info"]
    assert rr["arm"] == d["arm"]["name"] and rr["orientation"] == "SCENE"
    assert rr["armatures"] == rr["armature_data"] == 1
    assert rr["modifiers"] == [["ARMATURE", rr["arm"]]]
    assert rr["groups"] == rr["bones"] and set(rr["actions"]) == CLIPS
    assert (
        rr["control_actions"] == rr["controls"] == len(d["controls"])
    )  # the old controls went with the old rig
    assert rr["world_change"] < 1e-6 and rr["rest_vs_input"] < 1e-4 * size
    assert_jaw(rr["jaw"], "add-on, rigged again")
    for case in ("tri", "no_faces", "not_mesh"):
        assert "error" in d[case] and "facebones: error:" in d[case]["error"], (case, d[case])
    assert d["tri"]["error"].startswith("Error: facebones: error: tri: "), d[
        "tri"
    ]  # the object, not a temp path
    assert d["tri_groups"] == 0 and d["objects_after_failures"] == 3  # nothing added on failure


CHECK_MORPHS = textwrap.dedent(
    """
    glb = sys.argv[1]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=glb, disable_bone_shape=True)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    obj = meshes[0]
    ad = arm.animation_data or arm.animation_data_create()
    for t in ad.nla_tracks:
        t.mute = True
    ad.action = None
    reset_pose(arm)
    keys = obj.data.shape_keys
    blocks = list(keys.key_blocks) if keys else []

    def co(block):
        P = np.empty(len(block.data) * 3)
        block.data.foreach_get("co", P)
        return P.reshape(-1, 3)

    basis = co(blocks[0]) if blocks else None
    out = {
        "meshes": len(meshes),
        "names": [b.name for b in blocks],
        "values": [b.value for b in blocks[1:]],
        "relative_to": [b.relative_key.name for b in blocks[1:]],
        "rest": rest_world(obj).tolist(),
        "offsets": {b.name: (co(b) - basis).tolist() for b in blocks[1:]},
    }
    # the shape key deforms the mesh Blender shows (armature at rest): rest + offset
    bpy.context.scene.frame_set(0)
    before = evaluated_world(obj)
    blocks[1].value = 1.0
    out["evaluated_first"] = (evaluated_world(obj) - before).tolist()
    emit(out)
    """
)


@needs_blender
def test_morph_targets_import_as_shape_keys(tmp_path):
    """A GLB with morph targets on two primitives: one Blender mesh whose shape keys are Basis plus the
    target names (mesh.extras.targetNames), at value 0, holding the displacements; setting the first
    key to 1 moves the evaluated mesh by exactly its displacement."""
    from test_morphs import morph_rig_glb

    glb, morphs = morph_rig_glb(tmp_path / "morphs.glb")
    g = read_glb(glb.read_bytes())
    (d,) = run_blender(CHECK_MORPHS, str(glb))
    names = [n for n, _ in morphs]
    assert d["meshes"] == 1
    assert d["names"] == ["Basis", *names]
    assert d["values"] == [0.0] * len(names) and set(d["relative_to"]) == {"Basis"}
    to_blender = lambda P: np.asarray(P, dtype=np.float64)[:, [0, 2, 1]] * [1, -1, 1]  # noqa: E731 (x, -z, y)
    rest = np.asarray(d["rest"])
    want_rest = to_blender(g["V"])
    # Blender's vertices are the GLB's (possibly reordered or duplicated): match by rest position
    nearest = np.argmin(((rest[:, None, :] - want_rest[None]) ** 2).sum(axis=2), axis=1)
    size = float(np.ptp(want_rest, axis=0).max())
    assert np.abs(rest - want_rest[nearest]).max() < 1e-6 * size
    moved = 0
    for (name, D), (_, D0) in zip(g["morphs"], morphs, strict=True):
        got = np.asarray(d["offsets"][name])
        np.testing.assert_allclose(got, to_blender(D)[nearest], atol=1e-6 * size, err_msg=name)
        moved += np.abs(D0).max() > 0
    assert moved == 3  # three of the four synthetic shapes move something; tongueOut is empty
    np.testing.assert_allclose(
        np.asarray(d["evaluated_first"]), to_blender(g["morphs"][0][1])[nearest], atol=1e-5 * size
    )


# ----------------------------------------------------------------------------- controls and limits (issue 13)
CHECK_CONTROLS = textwrap.dedent(
    """
    glb, addon_dir = sys.argv[1], sys.argv[2]
    sys.path.insert(0, addon_dir)
    from addon import controls
    from mathutils import Matrix

    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm, info = controls.import_glb(glb)
    obj = next(o for o in bpy.data.objects if o.type == "MESH")
    ad = arm.animation_data or arm.animation_data_create()
    for t in ad.nla_tracks:
        t.mute = True
    ad.action = None
    reset_pose(arm)

    def update():
        arm.update_tag()
        bpy.context.view_layer.update()
        bpy.context.scene.frame_set(0)

    def set_controls(values):
        for name in info["controls"]:
            arm[name] = float(values.get(name, 0.0))
        update()

    def local_pose():
        out = {}
        for pb in arm.pose.bones:
            M = arm.convert_space(pose_bone=pb, matrix=pb.matrix, from_space="POSE", to_space="LOCAL")
            out[pb.name] = {"euler": list(M.to_euler("XYZ")), "loc": list(M.to_translation())}
        return out

    update()
    R = rest_world(obj)
    out = {"controls": info["controls"], "limits": info["limits"], "constraints": {}}
    for pb in arm.pose.bones:
        cons = []
        for c in pb.constraints:
            if c.type == "LIMIT_ROTATION":
                cons.append({"type": c.type, "space": c.owner_space, "order": c.euler_order,
                             "min": [c.min_x, c.min_y, c.min_z], "max": [c.max_x, c.max_y, c.max_z],
                             "use": [c.use_limit_x, c.use_limit_y, c.use_limit_z]})
            elif c.type == "LIMIT_LOCATION":
                cons.append({"type": c.type, "space": c.owner_space,
                             "min": [c.min_x, c.min_y, c.min_z], "max": [c.max_x, c.max_y, c.max_z]})
            else:
                cons.append({"type": c.type})
        out["constraints"][pb.name] = cons
    # the jaw_open clip's apex, played as the clip
    apex, _ = play_apex(arm, obj, "jaw_open")
    set_controls({"jaw_open": 1.0})
    out["size"] = float(np.linalg.norm(np.ptp(R, 0)))
    out["jaw_control_vs_apex"] = float(np.abs(evaluated_world(obj) - apex).max())
    out["jaw_apex_move"] = float(np.abs(apex - R).max())
    set_controls({"AU12_L": 1.0, "AU12_R": 1.0})
    both = evaluated_world(obj)
    set_controls({"AU12": 1.0})
    out["au12_sides_vs_au12"] = float(np.abs(evaluated_world(obj) - both).max())
    set_controls({"AU12_L": 1.0})
    D = evaluated_world(obj) - R
    t = 0.15 * float(np.ptp(R[:, 0]))  # off the mid-line (mid-line bones take half of each side)
    out["au12_left_moves"] = [float(np.abs(D[R[:, 0] > t]).max()), float(np.abs(D[R[:, 0] < -t]).max())]
    # a smile plus a blink combine (AU12, the smile's lip corners: happiness's AU6 also lifts the
    # lower lid, which the blink closes, and that sum stops at the closed margin)
    set_controls({"AU12": 1.0})
    smile = evaluated_world(obj) - R
    set_controls({"blink": 1.0})
    blink = evaluated_world(obj) - R
    set_controls({"AU12": 1.0, "blink": 1.0})
    combo = evaluated_world(obj) - R
    out["smile_blink_vs_sum"] = float(np.abs(combo - smile - blink).max())
    out["smile_move"] = float(np.abs(smile).max())
    # everything at once, and random mixes: the evaluated local pose of every bone
    rng = np.random.default_rng(5)
    mixes = [{n: 1.0 for n in info["controls"]}]
    mixes += [{n: float(rng.random()) for n in info["controls"]} for _ in range(3)]
    out["poses"] = []
    for m in mixes:
        set_controls(m)
        out["poses"].append(local_pose())
    set_controls({})
    out["rest_after"] = float(np.abs(evaluated_world(obj) - R).max())
    emit(out)
    """
)


@pytest.fixture(scope="module")
def arkit_glb(tmp_path_factory):
    import facebones

    out = tmp_path_factory.mktemp("controls") / "ict_arkit.glb"
    r = facebones.rig(corpus_file("ict-facekit/generic_neutral_mesh.obj"), arkit=True)
    r.save(out)
    return out, r


@needs_blender
def test_blender_import_has_limit_constraints_and_controls(arkit_glb):
    """The bpy import path (addon/controls.py, what the add-on runs too): a Limit Rotation and a Limit
    Location constraint (owner space local, last) per limited joint holding the GLB's limits less the
    rest offset; one 0..1 property per single-peak clip, per mirrored AU side and per ARKit shape;
    jaw_open at 1 gives the jaw_open clip's apex (1e-4 of the size); AU12_L + AU12_R = AU12, AU12_L
    moves the left side only; a smile plus a blink combine; with every control at 1 (and random
    mixes) every bone stays inside its limits."""
    from facebones.arkit import ARKIT_NAMES
    from facebones.expressions import EMOTIONS

    glb, r = arkit_glb
    d = read_glb(glb.read_bytes())
    (out,) = run_blender(CHECK_CONTROLS, str(glb), str(REPO / "facebones" / "blender"), timeout=600)
    ctrl = set(out["controls"])
    assert set(EMOTIONS) | {"blink", "jaw_open"} | {au_clip_name(a) for a in AUS} <= ctrl
    assert {"AU12_L", "AU12_R", "AU45_L", "AU45_R", "AU01_L"} <= ctrl and "AU26_L" not in ctrl
    assert set(ARKIT_NAMES) - set(r.arkit.noop) <= ctrl
    limits, rest = d["limits"], dict(zip(d["joint_names"], d["rest_local_translations"], strict=True))
    assert out["limits"] == sum(
        (e["rotation"] is not None) + (e["translation"] is not None) for e in limits.values()
    )
    for name, e in limits.items():
        cons = out["constraints"][name]
        kinds = [c["type"] for c in cons]
        want = [k for k, key in (("LIMIT_ROTATION", "rotation"), ("LIMIT_LOCATION", "translation")) if e[key]]
        assert kinds[-len(want) :] == want and set(kinds[: -len(want)]) <= {"ACTION"}, (name, kinds)
        for c in cons:
            if c["type"] == "LIMIT_ROTATION":
                assert c["space"] == "LOCAL" and c["order"] == "XYZ" and all(c["use"])
                np.testing.assert_allclose(c["min"], e["rotation"]["min"], atol=1e-6)
                np.testing.assert_allclose(c["max"], e["rotation"]["max"], atol=1e-6)
            if c["type"] == "LIMIT_LOCATION":
                assert c["space"] == "LOCAL"
                np.testing.assert_allclose(
                    c["min"], np.subtract(e["translation"]["min"], rest[name]), atol=1e-6
                )
                np.testing.assert_allclose(
                    c["max"], np.subtract(e["translation"]["max"], rest[name]), atol=1e-6
                )
    size = out["size"]
    assert out["jaw_apex_move"] > 0.01 * size
    assert out["jaw_control_vs_apex"] < 1e-4 * size, out["jaw_control_vs_apex"] / size
    assert out["au12_sides_vs_au12"] < 1e-5 * size
    left, right = out["au12_left_moves"]
    assert left > 0.005 * size and right < 0.1 * left, (left, right)
    assert out["smile_move"] > 0.005 * size and out["smile_blink_vs_sum"] < 0.02 * out["smile_move"]
    assert out["rest_after"] < 1e-5 * size
    for pose in out["poses"]:
        for name, e in limits.items():
            p = pose[name]
            if e["rotation"]:
                lo, hi = np.asarray(e["rotation"]["min"]), np.asarray(e["rotation"]["max"])
                assert np.all(np.asarray(p["euler"]) >= lo - 1e-4) and np.all(
                    np.asarray(p["euler"]) <= hi + 1e-4
                ), (name, p["euler"], lo, hi)
            if e["translation"]:
                t = np.asarray(p["loc"]) + rest[name]
                tol = 1e-5 * size
                lo, hi = np.asarray(e["translation"]["min"]), np.asarray(e["translation"]["max"])
                assert np.all(t >= lo - tol) and np.all(t <= hi + tol), (name, t, lo, hi)


# ------------------------------------------------------------------ a character: body + face clips (issue 20)
CHECK_CHARACTER_NLA = textwrap.dedent(
    """
    from bpy_extras import anim_utils

    glb, body_clip, face_clip, body_bone, face_bone, t = sys.argv[1:7]
    t = float(t)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=glb, disable_bone_shape=True)
    (arm,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base

    def clip_action(clip):
        # one action per animation; older importers name one per object ("Dance_RobotArmature")
        hits = [a for a in bpy.data.actions if a.name == clip] or [
            a for a in bpy.data.actions if a.name.startswith(clip + "_") and arm.name in a.name
        ]
        return hits[0] if len(hits) == 1 else None

    def slot_of(act):
        return next(s for s in act.slots if s.target_id_type == "OBJECT" and s.identifier == "OB" + arm.name)

    def curves(act):
        bag = anim_utils.action_get_channelbag_for_slot(act, slot_of(act))
        return {(fc.data_path, fc.array_index): fc for fc in bag.fcurves}

    def bones_of(act):
        return sorted({p.split('"')[1] for p, _ in curves(act) if p.startswith("pose.bones")})

    def keyed(act, bone, frame):
        # the action's own values of a bone at a frame (its F-curves), None where it has no channel
        fc = curves(act)
        def get(prop, n):
            path = f'pose.bones["{bone}"].{prop}'
            if (path, 0) not in fc:
                return None
            return [fc[(path, i)].evaluate(frame) for i in range(n)]
        return {"rotation": get("rotation_quaternion", 4), "location": get("location", 3)}

    def pose(bone):
        pb = arm.pose.bones[bone]
        return {"rotation": list(pb.rotation_quaternion), "location": list(pb.location)}

    body, face = clip_action(body_clip), clip_action(face_clip)
    out = {"bones": [b.name for b in arm.data.bones], "actions": [a.name for a in bpy.data.actions],
           "body_action": body and body.name, "face_action": face and face.name}
    if body is None or face is None:
        emit(out)
        raise SystemExit(0)
    out["body_bones"], out["face_bones"] = bones_of(body), bones_of(face)
    ad = arm.animation_data or arm.animation_data_create()
    ad.action = None
    for tr in list(ad.nla_tracks):  # the importer's one muted track per clip
        ad.nla_tracks.remove(tr)
    tracks = {}
    for act in (body, face):
        tr = ad.nla_tracks.new()
        tr.name = act.name
        strip = tr.strips.new(act.name, 0, act)
        strip.action_slot = slot_of(act)
        strip.blend_type = "REPLACE"
        strip.influence = 1.0
        tracks[act.name] = tr
    out["strips"] = [
        [s.action.name, s.blend_type, s.influence, tr.mute] for tr in ad.nla_tracks for s in tr.strips
    ]
    frame = t * fps
    out["frame"] = frame
    watch = [body_bone, *out["face_bones"]]

    def evaluate(name):
        # a bone no unmuted strip animates keeps whatever pose it had: start each from rest
        reset_pose(arm)
        scene.frame_set(int(frame), subframe=frame - int(frame))
        bpy.context.view_layer.update()
        out[name] = {b: pose(b) for b in watch}

    evaluate("both")
    out["body_keyed"] = keyed(body, body_bone, frame)
    out["face_keyed"] = {b: keyed(face, b, frame) for b in out["face_bones"]}
    tracks[face.name].mute = True
    evaluate("body_only")
    tracks[face.name].mute = False
    tracks[body.name].mute = True
    evaluate("face_only")
    emit(out)
    """
)
# A bone "moved" when turned more than this from rest (radians); the NLA result equals the action's
# own F-curve values to NLA_TOL; "at rest" within REST_TOL (identity pose, zero offset).
MOVED_RAD = 0.02
NLA_TOL = 1e-5
REST_TOL = 1e-6


@pytest.fixture(scope="module")
def robot_rig(tmp_path_factory):
    """The corpus robot rigged by facebones.rig (body animations kept, face clips added)."""
    import test_char_play_support as cp

    return cp.rig_robot(tmp_path_factory.mktemp("blender_character"))


@needs_blender
def test_blender_plays_a_body_take_and_a_face_clip_together(robot_rig):
    """Blender imports the rigged robot as one armature with the input's bones and the face bones,
    Dance and surprise among its actions; on two NLA tracks (REPLACE, influence 1) at one frame the
    arm is where Dance puts it and the face bones where surprise puts them, both away from rest;
    with one track muted (from the rest pose) its bones stay at rest and the other's move as before."""
    import test_char_play_support as cp

    doc, binary = cp.read_glb(robot_rig)
    source, _ = cp.read_glb(corpus_file(cp.ROBOT))
    t, face_bone = cp.together_time(doc, binary)
    (d,) = run_blender(
        CHECK_CHARACTER_NLA, str(robot_rig), cp.BODY_CLIP, cp.FACE_CLIP, cp.BODY_BONE, face_bone, str(t)
    )
    input_joints = {source["nodes"][j]["name"] for s in source["skins"] for j in s["joints"]}
    face_bones = {n["name"] for n in doc["nodes"] if n.get("name", "").startswith(cp.FACE_PREFIX)}
    assert len(face_bones) > 10
    assert input_joints <= set(d["bones"]) and face_bones <= set(d["bones"])
    assert d["body_action"] is not None and d["face_action"] is not None, d["actions"]
    assert cp.BODY_BONE in d["body_bones"] and face_bone in d["face_bones"]
    assert not set(d["body_bones"]) & set(d["face_bones"])  # the two clips drive different bones
    assert not set(d["face_bones"]) & input_joints - {"Jaw", "LeftEye", "RightEye"}
    assert [s[:2] for s in d["strips"]] == [[d["body_action"], "REPLACE"], [d["face_action"], "REPLACE"]]
    assert all(s[2] == 1.0 and s[3] is False for s in d["strips"])

    rest = [1.0, 0.0, 0.0, 0.0]  # Blender's (w, x, y, z): glTF bones import with identity rest poses

    def turn(q, r=rest):
        return cp.rotation_angle(q[1:] + q[:1], r[1:] + r[:1])

    def as_keyed(state, keyed, what):
        assert turn(state["rotation"], keyed["rotation"]) < NLA_TOL, what
        if keyed["location"] is not None:
            np.testing.assert_allclose(state["location"], keyed["location"], atol=NLA_TOL, err_msg=what)

    both = d["both"]
    assert turn(both[cp.BODY_BONE]["rotation"]) > MOVED_RAD  # Dance moves the arm ...
    assert turn(both[face_bone]["rotation"]) > MOVED_RAD  # ... and surprise the brow, together
    as_keyed(both[cp.BODY_BONE], d["body_keyed"], "Dance on the arm")
    for b in d["face_bones"]:
        as_keyed(both[b], d["face_keyed"][b], f"surprise on {b}")
    body_only, face_only = d["body_only"], d["face_only"]
    as_keyed(body_only[cp.BODY_BONE], d["body_keyed"], "Dance alone")
    assert turn(face_only[cp.BODY_BONE]["rotation"]) < REST_TOL
    for b in d["face_bones"]:
        assert turn(body_only[b]["rotation"]) < REST_TOL, b
        assert np.abs(body_only[b]["location"]).max() < REST_TOL, b
        as_keyed(face_only[b], d["face_keyed"][b], f"surprise alone on {b}")


CHECK_ADDON_CHARACTER = textwrap.dedent(
    """
    zip_path, glb = sys.argv[1:3]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_install(filepath=zip_path)
    bpy.ops.preferences.addon_enable(module="facebones_rig")
    bpy.ops.import_scene.gltf(filepath=glb, disable_bone_shape=True)
    (arm,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    skinned = next(o for o in bpy.data.objects if any(m.type == "ARMATURE" for m in o.modifiers))
    hung = next(o for o in bpy.data.objects if o.type == "MESH" and o.parent_type == "BONE")
    n_objects, n_groups = len(bpy.data.objects), len(skinned.vertex_groups)
    out = {}
    for key, obj in (("armature", arm), ("skinned", skinned), ("under_bone", hung)):
        for o in bpy.context.selected_objects:
            o.select_set(False)
        obj.select_set(True)
        bpy.context.view_layer.objects.active = obj
        try:
            out[key] = {"result": sorted(bpy.ops.facebones.rig_face())}
        except RuntimeError as exc:
            out[key] = {"error": str(exc).strip()}
    out["objects_added"] = len(bpy.data.objects) - n_objects
    out["groups_added"] = len(skinned.vertex_groups) - n_groups
    emit(out)
    """
)


@needs_blender
def test_addon_refuses_a_character_and_says_to_use_the_cli(tmp_path):
    """The Rig face button on a character (the CC0 robot: its armature, a mesh skinned to it, a mesh
    under one of its bones) changes nothing and says, in one line, to rig the .glb from the CLI."""
    import test_char_play_support as cp

    zip_path = tmp_path / "facebones_blender_addon.zip"
    subprocess.run(["bash", str(REPO / "scripts" / "build_addon.sh"), str(zip_path)], check=True, cwd=REPO)
    env = {"BLENDER_USER_RESOURCES": str(tmp_path / "blender_user"), "FACEBONES_PYTHON": sys.executable}
    (d,) = run_blender(CHECK_ADDON_CHARACTER, str(zip_path), str(corpus_file(cp.ROBOT)), env=env)
    for key in ("armature", "skinned", "under_bone"):
        msg = d[key].get("error", "")
        assert msg.startswith("Error: facebones: error:") and "facebones rig character.glb" in msg, (key, d)
        assert "\n" not in msg
    assert "RobotArmature" in d["skinned"]["error"] and "RobotArmature" in d["under_bone"]["error"]
    assert d["objects_added"] == 0 and d["groups_added"] == 0


# ------------------------------------------------------------------ lip-sync from audio (issue 22)
SPEECH_AUDIO = REPO / "tests" / "data" / "speech" / "goforward.wav"
SPEECH_TEXT = "go forward ten meters"
CHECK_ADDON_LIPSYNC = textwrap.dedent(
    """
    from bpy_extras import anim_utils

    zip_path, obj_path, audio, text = sys.argv[1:5]
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_install(filepath=zip_path)
    bpy.ops.preferences.addon_enable(module="facebones_rig")
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0  # not facebones' 30: the clip follows the scene
    bpy.ops.wm.obj_import(filepath=obj_path)
    obj = bpy.context.active_object
    out = {"rig": sorted(bpy.ops.facebones.rig_face()), "fps": scene.render.fps / scene.render.fps_base}
    arm = obj.parent
    glb = arm.get("facebones_rig_glb")
    out["glb"] = glb
    out["glb_exists"] = bool(glb) and __import__("os").path.isfile(glb)
    out["viseme_controls"] = [n for n in arm.get("facebones_controls", []) if n.startswith("viseme_")]

    def state():
        se = scene.sequence_editor
        strips = [] if se is None else list(se.strips)
        return {
            "objects": len(bpy.data.objects),
            "actions": sorted(a.name for a in bpy.data.actions),
            "armatures": len(bpy.data.armatures),
            "meshes": len(bpy.data.meshes),
            "strips": [
                {"type": s.type, "file": bpy.path.abspath(s.sound.filepath), "start": s.frame_start,
                 "channel": s.channel, "end": s.frame_final_end}
                for s in strips
            ],
            "active": getattr(arm.animation_data and arm.animation_data.action, "name", None),
            "frame_end": scene.frame_end,
        }

    def lip_sync(**kw):
        try:
            return {"result": sorted(bpy.ops.facebones.lip_sync(**kw))}
        except RuntimeError as exc:
            return {"error": str(exc).strip()}

    bpy.context.view_layer.objects.active = obj  # the rigged mesh selected: its armature takes the clip
    out["before"] = state()
    R = rest_world(obj)
    out["size"] = float(np.linalg.norm(np.ptp(R, 0)))
    out["lip_sync"] = lip_sync(filepath=audio, text=text)
    out["after"] = state()
    ad = arm.animation_data
    act = ad.action
    if act is not None:
        slot = ad.action_slot
        bag = anim_utils.action_get_channelbag_for_slot(act, slot)
        frames = sorted({kp.co.x for fc in bag.fcurves for kp in fc.keyframe_points})
        out["keys"] = {"first": frames[0], "last": frames[-1], "count": len(frames),
                       "steps": sorted({round(b - a, 6) for a, b in zip(frames, frames[1:])}),
                       "bones": sorted({fc.data_path.split('"')[1] for fc in bag.fcurves})}
        moves = []
        for f in range(int(frames[0]), int(frames[-1]) + 1, 2):
            scene.frame_set(f)
            moves.append(float(np.abs(evaluated_world(obj) - R).max()))
        out["moves"] = moves
        scene.frame_set(int(frames[0]))
    out["armature_bones"] = sorted(b.name for b in arm.data.bones)
    n_before = state()
    out["bad"] = lip_sync(filepath="/nonexistent/speech.wav", text=text)
    out["after_bad"] = state()
    out["unchanged_by_bad"] = out["after_bad"] == n_before
    emit(out)
    """
)


@needs_blender
def test_addon_lip_sync_adds_an_action_and_a_sound_strip(tmp_path):
    """Rig face (the MediaPipe mask) keeps the rig's GLB (with visemes); Lip-sync from audio on the rigged
    mesh, with PocketSphinx's goforward.wav and its transcript, adds one action ``speech`` on the
    armature (active, keyed on the rig's bones at every frame of the scene's 24 fps, from the scene's
    first frame over the recording's 2.79 s, the lips moving), one sound strip of that file at frame 1
    and a scene end at the clip's end, and nothing else (the import's armature, mesh and clips are
    gone). A missing recording is one facebones error line and adds nothing."""
    import soundfile

    from facebones.visemes import VISEMES

    zip_path = tmp_path / "facebones_blender_addon.zip"
    subprocess.run(["bash", str(REPO / "scripts" / "build_addon.sh"), str(zip_path)], check=True, cwd=REPO)
    head = corpus_file("mediapipe-canonical/canonical_face_model.obj")
    env = {"BLENDER_USER_RESOURCES": str(tmp_path / "blender_user"), "FACEBONES_PYTHON": sys.executable}
    (d,) = run_blender(
        CHECK_ADDON_LIPSYNC, str(zip_path), str(head), str(SPEECH_AUDIO), SPEECH_TEXT, env=env, timeout=600
    )
    info = soundfile.info(str(SPEECH_AUDIO))
    duration = info.frames / info.samplerate
    assert abs(duration - 2.79) < 0.01
    assert d["rig"] == ["FINISHED"] and d["glb_exists"]
    assert set(d["viseme_controls"]) == set(VISEMES) - {"viseme_sil"}  # rigged --visemes (sil: the rest)
    assert d["lip_sync"] == {"result": ["FINISHED"]}, d["lip_sync"]
    before, after = d["before"], d["after"]
    assert set(after["actions"]) - set(before["actions"]) == {"speech"}
    assert set(before["actions"]) <= set(after["actions"])
    assert after["active"] == "speech"
    assert (after["objects"], after["armatures"], after["meshes"]) == (
        before["objects"],
        before["armatures"],
        before["meshes"],
    )
    fps = d["fps"]
    keys = d["keys"]
    assert keys["first"] == 1.0  # the scene's first frame, where the sound starts
    assert keys["steps"] == [1.0]  # a key on every frame at the scene's rate
    span_s = (keys["last"] - keys["first"]) / fps
    assert abs(span_s - duration) <= 1.5 / fps, (span_s, duration)
    assert set(keys["bones"]) <= set(d["armature_bones"]) and len(keys["bones"]) > 3
    assert max(d["moves"]) > 0.01 * d["size"]  # the mouth moves ...
    assert min(d["moves"]) < 0.1 * max(d["moves"])  # ... and rests (silence before the first word)
    (strip,) = after["strips"]
    assert strip["type"] == "SOUND" and os.path.samefile(strip["file"], SPEECH_AUDIO)
    assert strip["start"] == 1 and abs((strip["end"] - strip["start"]) / fps - duration) <= 1.0 / fps
    assert after["frame_end"] == int(np.ceil(max(keys["last"], strip["end"] - 1)))
    assert not before["strips"]

    bad = d["bad"].get("error", "")
    assert bad.startswith("Error: facebones: error:") and "/nonexistent/speech.wav" in bad, d["bad"]
    assert "\n" not in bad
    assert d["unchanged_by_bad"], (d["after"], d["after_bad"])
