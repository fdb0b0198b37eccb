"""Run by Blender's Python (``.venv-blender``), not importable from the main venv: GLB ↔ FBX.

Usage: ``python _bpy_fbx.py IN.glb OUT.fbx`` (a rig to FBX) or ``python _bpy_fbx.py IN.fbx OUT.glb``
(an FBX head to a static GLB); the direction follows IN's suffix. Prints one JSON line on success;
on failure prints ``facebones-blender: error: …`` to stderr and exits with status 2.

- GLB → FBX: imports the GLB with Blender's glTF importer (armature, skinned mesh, one action per
  glTF animation), then exports FBX with every action baked as a take and no leaf bones; textures
  (which the glTF importer packs into the scene) are embedded in the FBX. The rig's controls (the
  add-on's: every emotion, AU and its mirrored halves, ``blink``, ``jaw_open``, the ARKit shapes)
  go in as blend shapes of the same names, each the mesh at the control's full pose, baked through
  the add-on's own Action constraints and limits (:mod:`addon.controls`): FBX has no drivers or
  constraints, and engines drive blend shapes. JSON: bones, actions, shapes.
- FBX → GLB: imports the FBX and exports its meshes as one static glTF binary (Y up, modifiers
  applied, UVs, normals, vertex colours, materials and their textures; no skins, animations or
  shape keys: facebones rigs the rest shape). JSON: meshes, vertices.
"""

import json
import sys


def main(src: str, dst: str) -> int:
    return fbx_to_glb(src, dst) if src.lower().endswith(".fbx") else glb_to_fbx(src, dst)


def glb_to_fbx(src: str, dst: str) -> int:
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=src, disable_bone_shape=True)
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    if len(arms) != 1 or not meshes:
        return _fail(f"{src}: expected one armature and a mesh, found {len(arms)} and {len(meshes)}")
    arm = arms[0]
    for i, m in enumerate(meshes):  # "facebones_rig.001" → "facebones_rig_mesh"
        m.name = f"{arm.name}_mesh" if len(meshes) == 1 else f"{arm.name}_mesh{i}"
    if arm.animation_data is not None:
        arm.animation_data.action = None
    shapes = _control_shapes(arm, meshes, src)
    res = bpy.ops.export_scene.fbx(
        filepath=dst,
        object_types={"ARMATURE", "MESH"},
        add_leaf_bones=False,
        mesh_smooth_type="FACE",
        bake_anim=True,
        bake_anim_use_all_actions=True,
        bake_anim_use_nla_strips=False,
        bake_anim_force_startend_keying=True,
        bake_anim_simplify_factor=0.0,  # every frame kept: the takes are the clips (no curve fitting)
        path_mode="COPY",  # with embed_textures: the images' bytes go into the FBX (Video "Content")
        embed_textures=True,
    )
    if "FINISHED" not in res:
        return _fail(f"FBX export returned {sorted(res)}")
    info = {
        "bones": [b.name for b in arm.data.bones],
        "actions": sorted(a.name for a in bpy.data.actions),
        "shapes": shapes,
    }
    sys.stdout.write(json.dumps(info) + "\n")
    return 0


def _control_shapes(arm, meshes, src: str) -> list[str]:
    """Bake each control of the rig as a shape key (the mesh at the control's full pose, from the
    add-on's Action constraints and limits), then take the add-on's Blender-only machinery off
    again (constraints, control actions, properties), so the takes are the GLB's clips exactly."""
    from pathlib import Path

    import bpy
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from addon import controls as fbc

    names = fbc.setup(arm, src)["controls"]
    for obj in meshes:
        if obj.data.shape_keys is None:
            obj.shape_key_add(name="Basis", from_mix=False)
    ad = arm.animation_data or arm.animation_data_create()
    muted = [(t, t.mute) for t in ad.nla_tracks]
    for t, _ in muted:  # the clips' NLA strips must not pose the armature while the controls bake
        t.mute = True
    fbc.reset_pose(arm)  # nor what the importer's last evaluated clip left in the pose
    for name in names:
        arm[name] = 1.0
        arm.update_tag()
        bpy.context.view_layer.update()
        bpy.context.scene.frame_set(0)
        dg = bpy.context.evaluated_depsgraph_get()
        for obj in meshes:
            if name in obj.data.shape_keys.key_blocks:
                continue  # an ARKit morph target of the GLB: already a shape key
            ev = obj.evaluated_get(dg)
            m = ev.to_mesh()
            co = np.empty(len(m.vertices) * 3)
            m.vertices.foreach_get("co", co)
            ev.to_mesh_clear()
            key = obj.shape_key_add(name=name, from_mix=False)
            key.data.foreach_set("co", co)
            key.value = 0.0  # a new key starts at 1 here: the next control must not see it
        arm[name] = 0.0
    for t, m in muted:
        t.mute = m
    for pb in arm.pose.bones:
        for c in [c for c in pb.constraints if c.name.startswith(fbc.PREFIX)]:
            pb.constraints.remove(c)
    for act in [a for a in bpy.data.actions if a.name.startswith(fbc.PREFIX)]:
        bpy.data.actions.remove(act)
    for name in [*names, fbc.CONTROLS_KEY]:
        if name in arm.keys():
            del arm[name]
    bpy.context.view_layer.update()
    return list(names)


def fbx_to_glb(src: str, dst: str) -> int:
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        bpy.ops.import_scene.fbx(filepath=src)
    except RuntimeError as exc:
        return _fail(f"{src}: Blender could not import the FBX ({str(exc).splitlines()[0]})")
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    if not meshes:
        return _fail(f"{src}: the FBX holds no mesh")
    res = bpy.ops.export_scene.gltf(
        filepath=dst,
        export_format="GLB",
        export_yup=True,
        export_apply=True,
        export_animations=False,
        export_skins=False,
        export_morph=False,
    )
    if "FINISHED" not in res:
        return _fail(f"glTF export returned {sorted(res)}")
    info = {"meshes": [o.name for o in meshes], "vertices": sum(len(o.data.vertices) for o in meshes)}
    sys.stdout.write(json.dumps(info) + "\n")
    return 0


def _fail(msg: str) -> int:
    sys.stderr.write(f"facebones-blender: error: {msg}\n")
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
