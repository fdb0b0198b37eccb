"""Controls and limits on a facebones armature in Blender (issue 13); needs ``bpy``.

:func:`setup` puts on an armature imported from a facebones GLB (by Blender's glTF importer, whose
bones keep the glTF joints' local axes: a bone's local x, y, z are the file's x, y, z, since every
rest rotation is the identity):

- **limits**: a Limit Rotation constraint (owner space LOCAL, Euler XYZ) and a Limit Location
  constraint (owner space LOCAL, the box less the bone's rest offset) per joint with limits in
  ``extras.limits``, last in the bone's stack, so whatever the clips, the controls and the animator
  do, the bone ends inside them. The eyes' cone is not a Blender constraint (their box is).
- **controls**: one custom property (0..1) on the armature object per control of
  :func:`core.read_rig_controls` (every single-peak clip: the six emotions, ``blink``, ``jaw_open``,
  ``AU01`` … ``AU45`` and custom clips; ``AU12_L`` / ``AU12_R`` mirrored halves of every bilateral
  AU; the 52 ARKit shapes when the GLB has their poses). Each control has an action
  ``fbc.<control>`` with its pose baked from the clip's apex key (rest at frame 0, the pose at
  frame ``KEYS``, rotations along the rotation vector) and an Action constraint on every bone it
  moves (evaluation time driven by the property, mix "before original, split channels": offsets
  add, rotations compose), so the clips keep playing underneath and several controls combine (a
  smile plus a blink). A control at 1 gives the clip's apex exactly.
"""

from __future__ import annotations

import bpy

from . import core

KEYS = 4  # keys per control action beyond rest (rotations keyed along the rotation vector)
CONTROLS_KEY = "facebones_controls"  # armature property: the control names
PREFIX = "fbc."  # control actions and constraints


def add_limits(arm, limits: dict, rest: dict) -> int:
    """Limit Rotation / Limit Location constraints (owner space LOCAL) per limited bone; returns the
    number of constraints added."""
    n = 0
    for name, e in limits.items():
        pb = arm.pose.bones.get(name)
        if pb is None or not e:
            continue
        rot, tr = e.get("rotation"), e.get("translation")
        if rot:
            c = pb.constraints.new("LIMIT_ROTATION")
            c.name = PREFIX + "limit rotation"
            c.owner_space = "LOCAL"
            c.euler_order = "XYZ"
            for k, ax in enumerate("xyz"):
                setattr(c, f"use_limit_{ax}", True)
                setattr(c, f"min_{ax}", float(rot["min"][k]))
                setattr(c, f"max_{ax}", float(rot["max"][k]))
            n += 1
        if tr:
            c = pb.constraints.new("LIMIT_LOCATION")
            c.name = PREFIX + "limit location"
            c.owner_space = "LOCAL"
            r = rest.get(name, (0.0, 0.0, 0.0))
            for k, ax in enumerate("xyz"):
                setattr(c, f"use_min_{ax}", True)
                setattr(c, f"use_max_{ax}", True)
                setattr(c, f"min_{ax}", float(tr["min"][k] - r[k]))
                setattr(c, f"max_{ax}", float(tr["max"][k] - r[k]))
            n += 1
    return n


def _control_action(arm, name: str, pose: dict):
    act = bpy.data.actions.new(PREFIX + name)
    slot = act.slots.new(id_type="OBJECT", name=arm.name)
    strip = act.layers.new("control").strips.new(type="KEYFRAME")
    bag = strip.channelbag(slot, ensure=True)
    frames = [float(f) for f in range(KEYS + 1)]
    for bone, (q, d) in pose.items():
        Q, D = core.control_keys(q, d, KEYS)
        for path, vals in (("rotation_quaternion", Q), ("location", D)):
            for k in range(vals.shape[1]):
                fc = bag.fcurves.new(f'pose.bones["{bone}"].{path}', index=k, group_name=bone)
                fc.keyframe_points.add(len(frames))
                co = [x for f, v in zip(frames, vals[:, k], strict=True) for x in (f, float(v))]
                fc.keyframe_points.foreach_set("co", co)
                for kp in fc.keyframe_points:
                    kp.interpolation = "LINEAR"
                fc.update()
    return act, slot


def add_controls(arm, controls: list) -> list[str]:
    """One property, one action and the Action constraints per control; returns the action names."""
    actions = []
    names = []
    for name, pose in controls:
        pose = {b: v for b, v in pose.items() if b in arm.pose.bones}
        if not pose or name in names:
            continue
        arm[name] = 0.0
        arm.id_properties_ui(name).update(min=0.0, max=1.0, soft_min=0.0, soft_max=1.0, default=0.0)
        act, slot = _control_action(arm, name, pose)
        actions.append(act.name)
        names.append(name)
        for bone in pose:
            pb = arm.pose.bones[bone]
            c = pb.constraints.new("ACTION")
            c.name = PREFIX + name
            c.action = act
            try:
                c.action_slot = slot
            except (AttributeError, TypeError):  # older Blender: no slots
                pass
            c.use_eval_time = True
            c.frame_start, c.frame_end = 0, KEYS
            c.mix_mode = "BEFORE_SPLIT"
            drv = c.driver_add("eval_time").driver
            drv.type = "AVERAGE"
            var = drv.variables.new()
            var.name = "w"
            var.type = "SINGLE_PROP"
            var.targets[0].id_type = "OBJECT"
            var.targets[0].id = arm
            var.targets[0].data_path = f'["{name}"]'
    arm[CONTROLS_KEY] = names
    return actions


def setup(arm, glb_path: str) -> dict:
    """Controls first, then the limits (last in every bone's stack). Returns what was added:
    ``{"controls": [names], "actions": [names], "limits": number of limit constraints}``."""
    data = core.read_rig_controls(glb_path)
    actions = add_controls(arm, data["controls"])
    n = add_limits(arm, data["limits"], data["rest"])
    return {"controls": list(arm.get(CONTROLS_KEY, [])), "actions": actions, "limits": n}


def reset_pose(arm) -> None:
    """Every pose bone back to rest (the glTF importer leaves the last clip it evaluated in the
    pose, and the controls compose on top of the pose)."""
    for pb in arm.pose.bones:
        pb.location, pb.rotation_quaternion = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
        pb.rotation_euler, pb.scale = (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)


def import_glb(path: str):
    """Blender's glTF import of a facebones GLB plus :func:`setup`; returns (armature, summary)."""
    before = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=path, disable_bone_shape=True)
    arms = [o for o in bpy.data.objects if o not in before and o.type == "ARMATURE"]
    if len(arms) != 1:
        raise core.RigError(f"facebones: error: {path} imported {len(arms)} armatures, expected 1")
    arm = arms[0]
    if arm.animation_data is not None:
        arm.animation_data.action = None
    reset_pose(arm)
    return arm, setup(arm, path)
