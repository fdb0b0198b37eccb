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

Whole characters (``python _bpy_fbx.py COMMAND IN OUT``, COMMAND one of :data:`COMMANDS`):

- ``fbx-scene-to-glb``: imports the FBX with the importer's defaults (cm → m, Y up, animations on)
  and exports one GLB with the skin, the shape keys as morph targets (``extras.targetNames``) and
  every take as an animation. Each skinned mesh is unparented keeping its world transform and the
  transform is applied to its vertices and shape keys (the Armature modifier stays), so its glTF node
  has no transform: what ``rocketbox-female-adult-01.glb`` of the corpus was made with. JSON:
  armatures, bones, meshes, shape_keys, actions, vertices.
- ``glb-scene-to-fbx``: imports a character GLB (as facebones writes it) and exports FBX with no
  leaf bones, every action baked as a take (``bake_anim_use_all_actions``), shape keys as blend
  shapes and the textures embedded. Nothing of the add-on is added (no control shapes: a character's
  face clips are takes like its body's). JSON: armatures, bones, meshes, shape_keys, actions.
"""

import json
import sys


def main(argv: list[str]) -> int:
    if len(argv) == 3 and argv[0] in COMMANDS:
        return COMMANDS[argv[0]](argv[1], argv[2])
    if len(argv) == 2:
        src, dst = argv
        return fbx_to_glb(src, dst) if src.lower().endswith(".fbx") else glb_to_fbx(src, dst)
    return _fail(f"usage: _bpy_fbx.py [{'|'.join(COMMANDS)}] IN OUT (got {len(argv)} arguments)")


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


def _import_fbx(src: str) -> str | None:
    """Import ``src`` with the FBX importer's defaults into an empty scene; an error message or None."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        res = bpy.ops.import_scene.fbx(filepath=src)
    except (RuntimeError, ValueError, TypeError, IndexError, KeyError, AttributeError, EOFError) as exc:
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[-1].removeprefix("Error: ")
        return f"{src}: Blender could not import the FBX ({first.replace(repr(src), 'file')}); check the file"
    if "FINISHED" not in res:
        return f"{src}: Blender could not import the FBX (the importer returned {sorted(res)})"
    return None


def _scene_info() -> dict:
    """What the current scene holds: armatures and their bones, meshes, shape keys, actions."""
    import bpy

    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    return {
        "armatures": [a.name for a in arms],
        "bones": [b.name for a in arms for b in a.data.bones],
        "meshes": [m.name for m in meshes],
        "shape_keys": {
            m.name: [k.name for k in m.data.shape_keys.key_blocks[1:]]
            for m in meshes
            if m.data.shape_keys is not None
        },
        "actions": sorted(a.name for a in bpy.data.actions),
        "vertices": sum(len(m.data.vertices) for m in meshes),
    }


def _unparent_skinned(meshes) -> None:
    """Unparent each mesh an Armature modifier deforms, keeping its world placement, and apply its
    transform to the vertices and shape keys, so its glTF node has no transform."""
    import bpy
    from mathutils import Matrix

    for obj in meshes:
        if not any(m.type == "ARMATURE" and m.object is not None for m in obj.modifiers):
            continue
        world = obj.matrix_world.copy()
        if obj.data.users > 1:
            obj.data = obj.data.copy()  # shared data: apply the transform to this object's copy only
        obj.parent = None
        obj.data.transform(world, shape_keys=True)
        obj.matrix_world = Matrix.Identity(4)
        if world.determinant() < 0:
            obj.data.flip_normals()
    bpy.context.view_layer.update()


def _name_takes() -> list[str]:
    """Name every imported take's actions after the take and make the glTF exporter write each take
    as one animation, every take (not only the one the FBX importer assigned). Returns the take
    names, in file order.

    The FBX importer makes one action per take and animated datablock, named ``<owner>|<take>``
    (``<owner>|<stack>|<layer>`` when the layer has its own name), every one with the same slot name;
    the owner is found by that prefix (the longest name that matches). A take written by Blender's own
    FBX exporter is named ``<armature>|<action>``: that prefix goes too, so a clip keeps its name through
    GLB → FBX → GLB. A take of the armature alone is its action renamed to the take: with one armature
    the exporter writes every action that moves its bones (``export_anim_single_armature``), which is
    fast. A take that also moves shape keys or other objects (or any take with several armatures) goes
    on NLA tracks named after it, one strip each, merged into one animation by track name (slower:
    the exporter evaluates the tracks frame by frame). Shape-key takes that hold every key at 0 (what
    Blender's FBX exporter writes for a take of bones only) are no animation and are left out. Actions
    of no known owner are left alone.
    """
    import bpy

    owners = [o for o in bpy.data.objects]
    owners += [o.data.shape_keys for o in bpy.data.objects if o.type == "MESH" and o.data.shape_keys]
    by_name = sorted(owners, key=lambda o: -len(o.name))
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    takes: list[str] = []
    placed = []
    for act in bpy.data.actions:
        owner = next((o for o in by_name if act.name.startswith(o.name + "|")), None)
        if owner is None:
            continue
        kind = "KEY" if isinstance(owner, bpy.types.Key) else "OBJECT"
        slot = next((s for s in act.slots if s.target_id_type == kind), None)
        if slot is None:
            continue
        if kind == "KEY" and owner.animation_data is not None and owner.animation_data.action == act:
            owner.animation_data.action = None  # each take's shape keys are exported with the take
        if kind == "KEY" and _still_at_zero(act):
            continue
        take = act.name[len(owner.name) + 1 :]
        for arm in arms:  # Blender's FBX exporter names a take "<armature>|<action>": the action's name
            if take.startswith(arm.name + "|") and len(take) > len(arm.name) + 1:
                take = take[len(arm.name) + 1 :]
                break
        placed.append((owner, act, slot, take))
        if take not in takes:
            takes.append(take)
    on_nla = {t for o, _, _, t in placed if len(arms) != 1 or o not in arms}
    for owner, act, slot, take in placed:
        ad = owner.animation_data or owner.animation_data_create()
        if take not in on_nla and bpy.data.actions.get(take) in (None, act):
            act.name = take  # the glTF animation's name (the importer's active take stays active)
            continue
        if ad.action == act:
            ad.action = None  # played from its track only
        track = ad.nla_tracks.new()
        track.name = take
        strip = track.strips.new(take, int(act.frame_range[0]), act)
        strip.action_slot = slot
    return takes


def _still_at_zero(act) -> bool:
    """True when every F-curve of ``act`` stays at 0 (within :data:`STILL_TOL`)."""
    for layer in act.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                for fc in bag.fcurves:
                    if any(abs(k.co[1]) > STILL_TOL for k in fc.keyframe_points):
                        return False
    return True


#: Largest shape-key value of a take that still counts as no animation.
STILL_TOL = 1e-6



def fbx_scene_to_glb(src: str, dst: str) -> int:
    import bpy

    err = _import_fbx(src)
    if err:
        return _fail(err)
    meshes = [o for o in bpy.data.objects if o.type == "MESH"]
    if not meshes:
        return _fail(f"{src}: the FBX holds no mesh")
    _unparent_skinned(meshes)
    takes = _name_takes()
    res = bpy.ops.export_scene.gltf(
        filepath=dst,
        export_format="GLB",
        export_yup=True,
        export_apply=False,  # the Armature modifier stays a skin
        export_skins=True,
        export_morph=True,
        export_morph_normal=False,
        export_animations=True,
        export_animation_mode="ACTIONS",  # the actions of every NLA track, one glTF animation each
        export_merge_animation="NLA_TRACK",  # ... merged by track: one animation per take
        export_anim_single_armature=True,  # ... and an armature's actions on no track
    )
    if "FINISHED" not in res:
        return _fail(f"glTF export returned {sorted(res)}")
    sys.stdout.write(json.dumps({**_scene_info(), "takes": takes}) + "\n")
    return 0


def glb_scene_to_fbx(src: str, dst: str) -> int:
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    try:
        res = bpy.ops.import_scene.gltf(filepath=src, disable_bone_shape=True)
    except RuntimeError as exc:
        first = (str(exc).strip().splitlines() or ["RuntimeError"])[-1]
        return _fail(f"{src}: Blender could not import the GLB ({first})")
    if "FINISHED" not in res:
        return _fail(f"{src}: Blender could not import the GLB (the importer returned {sorted(res)})")
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    if not arms:
        return _fail(f"{src}: no armature in the GLB (not a character)")
    for a in arms:  # the takes are baked one by one; no clip is the rest pose's
        if a.animation_data is not None:
            a.animation_data.action = None
    res = bpy.ops.export_scene.fbx(
        filepath=dst,
        object_types={"ARMATURE", "MESH", "EMPTY"},
        add_leaf_bones=False,
        mesh_smooth_type="FACE",
        bake_anim=True,
        bake_anim_use_all_actions=True,
        bake_anim_use_nla_strips=False,
        bake_anim_force_startend_keying=True,
        bake_anim_simplify_factor=0.0,  # every frame kept: the takes are the clips (no curve fitting)
        path_mode="COPY",
        embed_textures=True,
    )
    if "FINISHED" not in res:
        return _fail(f"FBX export returned {sorted(res)}")
    sys.stdout.write(json.dumps(_scene_info()) + "\n")
    return 0


#: Commands of the three-argument form.
COMMANDS = {
    "fbx-scene-to-glb": fbx_scene_to_glb,
    "glb-scene-to-fbx": glb_scene_to_fbx,
    "fbx-to-glb": fbx_to_glb,
    "glb-to-fbx": glb_to_fbx,
}


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
