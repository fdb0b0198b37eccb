"""facebones rig: a Blender add-on that rigs the selected head mesh in place.

View3D > Sidebar (N) > facebones > "Rig face". The selected mesh object is written to a temporary
OBJ (every vertex in order, with the object's rotation and scale applied) and rigged by the
facebones CLI in a subprocess (in the Python set in the add-on preferences, ``$FACEBONES_PYTHON``,
Blender's own Python if it has facebones, or a ``facebones`` on PATH). The resulting GLB is brought
back: Blender's glTF importer builds the armature and one action per clip (happiness, anger,
sadness, fear, disgust, surprise, blink, jaw_open, showcase), the imported mesh is discarded, and
the selected object gets one vertex group per joint (weights read straight from the GLB, vertex i
is vertex i), an Armature modifier and the armature as parent. Its world placement does not change.
The armature also gets the rig's controls and limits (``controls.py``): one custom property per
single-peak clip (emotions, blink, jaw_open, AU01 … AU45, mirrored AU…_L / AU…_R halves) and per ARKit
shape, each driving Action constraints baked from the clip's apex, and Limit Rotation / Limit Location
constraints from the joints' ``extras.limits``. The rig is made with ``--visemes`` and its GLB kept
for the session (a copy in ``bpy.app.tempdir``, its path in ``arm["facebones_rig_glb"]``).

"Lip-sync from audio" (with a rigged head or its armature active): ``facebones speak`` on the kept GLB
with a recording (WAV, FLAC, OGG) and an optional transcript; the ``speech`` clip comes back through
the glTF importer as a new action, made the armature's active action, with a sound strip of the
recording in the sequencer, both from the scene's first frame.

Installs as a Blender 4.2+ extension (``blender_manifest.toml``) or as a legacy add-on (``bl_info``).
"""

bl_info = {
    "name": "facebones rig",
    "author": "facebones",
    "version": (0, 1, 0),
    "blender": (4, 2, 0),
    "location": "View3D > Sidebar > facebones",
    "description": "Automatic face rig (bones, weights, expression clips) for the selected head mesh",
    "category": "Rigging",
}

import os  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Matrix  # noqa: E402

from . import controls, core  # noqa: E402

DENSITY_ITEMS = (
    ("sparse", "Sparse", "20 facial bones"),
    ("dense", "Dense", "40 facial bones"),
)
ORIENTATION_ITEMS = (
    ("AUTO", "Detect", "facebones finds up and the face direction itself"),
    ("SCENE", "Scene axes", "The head stands in the scene the Blender way: Z up, facing -Y"),
)
RIG_TAG = "facebones_rig"  # custom property on the armatures this add-on made
GLB_KEY = RIG_TAG + "_glb"  # armature property: path of the rig's GLB, kept for lip-sync
AUDIO_GLOB = "*.wav;*.flac;*.ogg"  # what facebones speak reads (soundfile)


def _prefs(context):
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None


class FacebonesPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    python: bpy.props.StringProperty(
        name="facebones Python",
        description="A Python interpreter that has the facebones package (e.g. <repo>/.venv/bin/python); "
        "empty: $FACEBONES_PYTHON, then Blender's own Python, then 'facebones' on PATH",
        subtype="FILE_PATH",
        default="",
    )

    def draw(self, context):
        col = self.layout.column()
        col.prop(self, "python")
        col.label(text="The rig runs in that Python (facebones needs scipy and scikit-learn).")


class FacebonesSettings(bpy.types.PropertyGroup):
    density: bpy.props.EnumProperty(name="Density", items=DENSITY_ITEMS, default="sparse")
    seed: bpy.props.IntProperty(name="Seed", description="k-means seed", default=0, min=0)
    orientation: bpy.props.EnumProperty(name="Orientation", items=ORIENTATION_ITEMS, default="AUTO")
    bones: bpy.props.IntProperty(
        name="Bones", description="Number of facial bones; 0: from the density", default=0, min=0, max=200
    )
    audio: bpy.props.StringProperty(
        name="Audio",
        description="The recording to lip-sync (WAV, FLAC or OGG)",
        subtype="FILE_PATH",
        default="",
    )
    text: bpy.props.StringProperty(
        name="Transcript",
        description="What is said (English), aligned to the audio; empty: phones recognised from the audio",
        default="",
    )


_KEPT_DIR: list[str] = []


def _kept_dir() -> str:
    """This session's folder for the rig GLBs (inside Blender's session temp folder, removed when
    Blender quits)."""
    if not _KEPT_DIR or not os.path.isdir(_KEPT_DIR[0]):
        _KEPT_DIR[:] = [tempfile.mkdtemp(prefix="facebones_rigs_", dir=bpy.app.tempdir or None)]
    return _KEPT_DIR[0]


def _keep_glb(glb: str) -> str:
    """Copy the rig's GLB to :func:`_kept_dir` (lip-sync runs ``facebones speak`` on it); its path."""
    fd, path = tempfile.mkstemp(suffix=".glb", prefix="rig_", dir=_kept_dir())
    os.close(fd)
    shutil.copyfile(glb, path)
    return path


def _mesh_arrays(me):
    """Vertices (n, 3), polygon sizes, polygon vertex indices (flat) and material indices of a mesh."""

    def get(coll, attr, size, dtype):
        out = np.empty(size, dtype)  # Blender's own item types, so foreach_get copies in one go
        coll.foreach_get(attr, out)
        return out.astype(np.float64 if dtype == np.float32 else np.int64)

    V = get(me.vertices, "co", len(me.vertices) * 3, np.float32).reshape(-1, 3)
    totals = get(me.polygons, "loop_total", len(me.polygons), np.int32)
    starts = get(me.polygons, "loop_start", len(me.polygons), np.int32)
    loops = get(me.loops, "vertex_index", len(me.loops), np.int32)
    if len(starts) and not np.array_equal(starts, np.concatenate([[0], np.cumsum(totals)[:-1]])):
        loops = np.concatenate([loops[s : s + t] for s, t in zip(starts, totals, strict=True)])
    mats = get(me.polygons, "material_index", len(me.polygons), np.int32)
    return V, totals, loops, mats


def _remove_new(before_objects, before_data):
    """Delete the objects and data-blocks an import added (on failure, and the imported mesh)."""
    for ob in [o for o in bpy.data.objects if o not in before_objects]:
        bpy.data.objects.remove(ob, do_unlink=True)
    for coll_name, before in before_data.items():
        coll = getattr(bpy.data, coll_name)
        for block in [b for b in coll if b not in before and b.users == 0]:
            coll.remove(block)


def _unrig(obj):
    """Take an earlier facebones rig off ``obj``: its Armature modifier, its vertex groups, and the
    parenting to its armature (the object's world placement is kept). Returns the old armature."""
    old = None
    for mod in list(obj.modifiers):
        if mod.type == "ARMATURE" and mod.object is not None and mod.object.get(RIG_TAG):
            old = mod.object
            obj.modifiers.remove(mod)
    if old is None:
        return None
    for name in old.get(RIG_TAG + "_joints", []):
        vg = obj.vertex_groups.get(name)
        if vg is not None:
            obj.vertex_groups.remove(vg)
    if obj.parent == old:
        world = obj.matrix_world.copy()
        obj.parent = old.parent
        obj.matrix_parent_inverse = old.matrix_parent_inverse.copy()
        P = old.parent.matrix_world if old.parent is not None else Matrix.Identity(4)
        obj.matrix_basis = (P @ obj.matrix_parent_inverse).inverted_safe() @ world
    return old


def _character_armature(obj):
    """The armature (not a facebones one) that already deforms or carries ``obj``, else None.

    A mesh skinned to a character's skeleton (an Armature modifier) or hung under one of its bones
    (parent type Bone, like the CC0 robot's head) is part of a character: rigging it alone as a head
    would give it a second skeleton, so the operator refuses it (characters are rigged whole by the
    command line, which adds the face bones to the character's own skeleton).
    """
    for mod in obj.modifiers:
        if mod.type == "ARMATURE" and mod.object is not None and not mod.object.get(RIG_TAG):
            return mod.object
    par = obj.parent
    if par is not None and par.type == "ARMATURE" and obj.parent_type == "BONE" and not par.get(RIG_TAG):
        return par
    return None


#: What the operator says about a character (an armature or a mesh of one).
CHARACTER_HINT = (
    "the add-on rigs a head mesh on its own; rig a whole character from the command line: "
    "File > Export > glTF 2.0 (.glb), `facebones rig character.glb -o rig.glb`, then import rig.glb "
    "(its body actions and the face clips play together on NLA tracks)"
)


def _drop_armature(old):
    """Delete an old facebones armature with its data and clips, unless something else still uses it."""
    if old.children:
        return
    actions = [bpy.data.actions.get(n) for n in old.get(RIG_TAG + "_actions", [])]
    kept = old.get(GLB_KEY)
    if kept and os.path.dirname(kept) == _kept_dir() and os.path.isfile(kept):
        os.remove(kept)
    data = old.data
    bpy.data.objects.remove(old, do_unlink=True)
    if data.users == 0:
        bpy.data.armatures.remove(data)
    for a in actions:
        if a is not None and a.users == 0:
            bpy.data.actions.remove(a)


def rig_object(
    context, obj, density: str, seed: int, python: str = "", orientation: str = "AUTO", bones: int = 0
):
    """Rig ``obj`` (a mesh object) in place; returns the new armature object. Raises core.RigError.

    The head goes to facebones as the scene shows it: local vertices times the rotation and scale
    of ``obj.matrix_world`` (not its translation), turned from Blender's Z-up to glTF's Y-up as
    (x, z, -y), which the glTF importer's (x, -z, y) undoes. ``orientation="SCENE"`` tells facebones
    the head stands in the scene the Blender way (Z up, facing -Y) instead of detecting it.
    """
    me = obj.data
    if len(me.polygons) == 0:
        raise core.RigError(f"facebones: error: {obj.name} has no faces; select a head mesh")
    L3 = obj.matrix_world.to_3x3()
    if abs(L3.determinant()) < 1e-12:
        raise core.RigError(f"facebones: error: {obj.name} has zero scale; apply or fix its scale")
    cmd = core.facebones_command(python)
    V, totals, loop_verts, mats = _mesh_arrays(me)
    names = [s.material.name if s.material else f"part{i}" for i, s in enumerate(obj.material_slots)]
    Vw = V @ np.array(L3).T
    Vy = np.stack([Vw[:, 0], Vw[:, 2], -Vw[:, 1]], axis=1)
    axes = ("y", "z") if orientation == "SCENE" else None
    with tempfile.TemporaryDirectory(prefix="facebones_") as tmp:
        src = os.path.join(tmp, "head.obj")
        glb = os.path.join(tmp, "rig.glb")
        core.write_obj(src, Vy, totals, loop_verts, mats if len(names) > 1 else None, names)
        core.run_rig(cmd, src, glb, density, seed, axes, bones, where=obj.name)
        joint_names, joints, weights = core.read_skin(glb)
        clip_names = core.read_clip_names(glb)
        if len(joints) != len(me.vertices):
            raise core.RigError(
                f"facebones: error: the rig has {len(joints)} vertices, the mesh {len(me.vertices)}"
            )
        before_objects = set(bpy.data.objects)
        kinds = ("meshes", "materials", "armatures", "actions", "images", "textures")
        before_data = {k: set(getattr(bpy.data, k)) for k in kinds}
        try:
            res = bpy.ops.import_scene.gltf(filepath=glb, disable_bone_shape=True)
            if "FINISHED" not in res:
                raise core.RigError("facebones: error: Blender's glTF importer could not read the rig")
            new = [o for o in bpy.data.objects if o not in before_objects]
            arms = [o for o in new if o.type == "ARMATURE"]
            if len(arms) != 1:
                raise core.RigError(f"facebones: error: the rig imported {len(arms)} armatures, expected 1")
            arm = arms[0]
            missing = [n for n in joint_names if n not in arm.data.bones]
            if missing:
                raise core.RigError(f"facebones: error: imported armature lacks bones {missing[:5]}")
            # controls (a property per AU / emotion / ARKit shape driving Action constraints) and the
            # joint limits (Limit Rotation / Location constraints), from the GLB (controls.py)
            controls.setup(arm, glb)
            kept = _keep_glb(glb)
        except Exception:
            _remove_new(before_objects, before_data)
            raise
    # the imported skinned mesh is not needed: the selected object takes its place
    for ob in [o for o in bpy.data.objects if o not in before_objects and o is not arm]:
        bpy.data.objects.remove(ob, do_unlink=True)
    _remove_new(
        set(bpy.data.objects), {k: before_data[k] for k in ("meshes", "materials", "images", "textures")}
    )
    old = _unrig(obj)
    arm[RIG_TAG] = True
    arm[RIG_TAG + "_joints"] = list(joint_names)
    arm[RIG_TAG + "_density"] = density
    arm[RIG_TAG + "_seed"] = int(seed)
    arm[RIG_TAG + "_orientation"] = orientation
    arm[RIG_TAG + "_bones"] = int(bones)
    arm[GLB_KEY] = kept
    new_actions = [a for a in bpy.data.actions if a not in before_data["actions"]]
    arm[RIG_TAG + "_actions"] = [a.name for a in new_actions]
    # The importer leaves the first clip active (and every clip in a muted NLA track): clear it and
    # reset the pose so the head keeps its rest shape until a clip is chosen.
    if arm.animation_data is not None:
        arm.animation_data.action = None
    controls.reset_pose(arm)

    # collections: where the mesh is
    for c in list(arm.users_collection):
        c.objects.unlink(arm)
    for c in obj.users_collection:
        c.objects.link(arm)
    if not arm.users_collection:
        context.scene.collection.objects.link(arm)

    # Placement. The imported armature (matrix A) has its bones at L3 @ p for the object's local
    # vertices p, and the object's world matrix is L = (parent chain) @ B. The armature goes to
    # L @ L3⁻¹ @ A (same parent as the object) so that its bones sit on the vertices as the scene
    # shows them; the object becomes its child with B unchanged and the parent inverse that keeps
    # its world matrix L. Nothing moves.
    A = arm.matrix_world.copy()
    B = obj.matrix_basis.copy()
    L3i = L3.to_4x4().inverted()
    arm.parent = obj.parent
    arm.parent_type = "OBJECT"
    arm.matrix_parent_inverse = obj.matrix_parent_inverse.copy()
    arm.matrix_basis = B @ L3i @ A
    obj.parent = arm
    obj.parent_type = "OBJECT"
    obj.matrix_parent_inverse = A.inverted() @ L3.to_4x4() @ B.inverted_safe()
    obj.matrix_basis = B

    # one vertex group per joint, weights straight from the GLB (same vertex order)
    groups = [obj.vertex_groups.new(name=n) for n in joint_names]
    for s in range(joints.shape[1]):
        j, w = joints[:, s], weights[:, s]
        for b, vg in enumerate(groups):
            idx = np.flatnonzero((j == b) & (w > 0))
            if len(idx) == 0:
                continue
            ones = idx[w[idx] >= 1.0]
            if len(ones):
                vg.add(ones.tolist(), 1.0, "REPLACE")
            for i in idx[w[idx] < 1.0].tolist():
                vg.add([i], float(w[i]), "REPLACE")
    mod = obj.modifiers.new(name="facebones", type="ARMATURE")
    mod.object = arm
    mod.use_vertex_groups = True
    mod.use_bone_envelopes = False
    if len(obj.modifiers) > 1:
        obj.modifiers.move(len(obj.modifiers) - 1, 0)
    if old is not None:
        _drop_armature(old)
        for a in new_actions:  # "happiness.001" → "happiness" once the old clip is gone
            base = re.sub(r"\.\d{3}$", "", a.name)
            known = base in clip_names or base.startswith(controls.PREFIX)
            if base != a.name and known and bpy.data.actions.get(base) is None:
                a.name = base
        arm[RIG_TAG + "_actions"] = [a.name for a in new_actions]
    arm.name = f"{obj.name}_rig"
    arm.data.name = f"{obj.name}_rig"

    for o in context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    arm.select_set(True)
    context.view_layer.objects.active = arm
    return arm


class FACEBONES_OT_rig_face(bpy.types.Operator):
    """Rig the selected head mesh: bones, weights and expression clips (facebones)"""

    bl_idname = "facebones.rig_face"
    bl_label = "Rig face"
    bl_options = {"REGISTER", "UNDO"}

    density: bpy.props.EnumProperty(name="Density", items=DENSITY_ITEMS, default="sparse")
    seed: bpy.props.IntProperty(name="Seed", default=0, min=0)
    orientation: bpy.props.EnumProperty(name="Orientation", items=ORIENTATION_ITEMS, default="AUTO")
    bones: bpy.props.IntProperty(
        name="Bones", description="Number of facial bones; 0: from the density", default=0, min=0, max=200
    )

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def execute(self, context):
        settings = getattr(context.scene, "facebones", None)
        if settings is not None:  # the panel's settings unless the caller gave its own
            if not self.properties.is_property_set("density"):
                self.density = settings.density
            if not self.properties.is_property_set("seed"):
                self.seed = settings.seed
            if not self.properties.is_property_set("orientation"):
                self.orientation = settings.orientation
            if not self.properties.is_property_set("bones"):
                self.bones = settings.bones
        obj = context.active_object
        if obj is not None and obj.type == "ARMATURE" and not obj.get(RIG_TAG):
            msg = f"facebones: error: {obj.name} is an armature (a character?); {CHARACTER_HINT}"
            self.report({"ERROR"}, msg)
            return {"CANCELLED"}
        if obj is None or obj.type != "MESH":
            self.report({"ERROR"}, "facebones: error: select a mesh object (the head) first")
            return {"CANCELLED"}
        owner = _character_armature(obj)
        if owner is not None:
            msg = f"facebones: error: {obj.name} is part of the character {owner.name}; {CHARACTER_HINT}"
            self.report({"ERROR"}, msg)
            return {"CANCELLED"}
        prefs = _prefs(context)
        try:
            arm = rig_object(
                context,
                obj,
                self.density,
                self.seed,
                prefs.python if prefs else "",
                self.orientation,
                self.bones,
            )
        except core.RigError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except Exception as exc:  # never leave the user with a traceback only
            self.report({"ERROR"}, f"facebones: error: internal error ({type(exc).__name__}: {exc})")
            return {"CANCELLED"}
        n_act = len(arm.get(RIG_TAG + "_actions", []))
        self.report({"INFO"}, f"facebones: rigged {obj.name}: {len(arm.data.bones)} bones, {n_act} clips")
        return {"FINISHED"}


def _strips(scene):
    """The sequencer's top-level strips (``strips`` since Blender 5.0, ``sequences`` before)."""
    se = scene.sequence_editor or scene.sequence_editor_create()
    return se.strips if hasattr(se, "strips") else se.sequences


def lip_sync(context, arm, audio: str, text: str = "", python: str = ""):
    """A lip-sync clip from ``audio`` on ``arm`` (a facebones armature); returns (action, sound strip).

    ``facebones speak`` appends the clip (sampled at the scene's frame rate) to the rig's kept GLB;
    Blender's glTF importer reads it back as Rig face reads the clips (its bones are the rig's, same
    names, same rest), the clip's action moves to ``arm`` and becomes its active action, and everything
    else the import made is deleted. The recording goes in the sequencer as a sound strip starting
    where the clip does (the scene's first frame), and the scene ends with the clip. Raises
    core.RigError (and adds nothing) on bad input.
    """
    glb = arm.get(GLB_KEY)
    if not glb or not os.path.isfile(glb):
        raise core.RigError(
            f"facebones: error: {arm.name} has no rig file for lip-sync (it is kept for the Blender session "
            "only); select the head and press Rig face again (the same seed gives the same rig)"
        )
    audio = os.path.abspath(bpy.path.abspath(audio)) if audio else ""
    if not audio:
        raise core.RigError("facebones: error: no recording given; choose a WAV, FLAC or OGG file")
    cmd = core.facebones_command(python)
    scene = context.scene
    fps = scene.render.fps / scene.render.fps_base
    active, selected = context.view_layer.objects.active, list(context.selected_objects)

    def restore_selection():  # the importer selects what it adds, and makes it active
        for o in context.selected_objects:
            o.select_set(False)
        for o in selected:
            o.select_set(True)
        context.view_layer.objects.active = active

    with tempfile.TemporaryDirectory(prefix="facebones_") as tmp:
        out = os.path.join(tmp, "speech.glb")
        core.run_speak(cmd, glb, audio, out, text, fps=fps)
        clip = core.read_clip_names(out)[-1]  # speak appends its clip last
        t0 = core.clip_start(out, clip)
        before_objects = set(bpy.data.objects)
        kinds = ("meshes", "materials", "armatures", "actions", "images", "textures")
        before_data = {k: set(getattr(bpy.data, k)) for k in kinds}
        act = None
        try:
            res = bpy.ops.import_scene.gltf(filepath=out, disable_bone_shape=True)
            if "FINISHED" not in res:
                raise core.RigError("facebones: error: Blender's glTF importer could not read the lip-sync")
            hits = [
                a
                for a in bpy.data.actions
                if a not in before_data["actions"] and re.sub(r"\.\d{3}$", "", a.name) == clip
            ]
            if len(hits) != 1:
                raise core.RigError(f"facebones: error: the lip-sync imported {len(hits)} {clip!r} actions")
            act = hits[0]
            ad = arm.animation_data or arm.animation_data_create()
            ad.action = act
            if hasattr(ad, "action_slot") and len(act.slots):
                ad.action_slot = act.slots[0]  # the importer's slot, named after its own armature
        except Exception:
            if act is not None and arm.animation_data is not None and arm.animation_data.action == act:
                arm.animation_data.action = None
            _remove_new(before_objects, before_data)
            restore_selection()
            raise
    _remove_new(before_objects, before_data)  # the imported armature, mesh and the other clips
    restore_selection()

    # the recording's time 0 (the importer's frame 0: frame = t · fps) on the scene's first frame,
    # where the sound starts
    start = scene.frame_start
    lo, hi = act.frame_range
    shift = start - (lo - t0 * fps)
    if abs(shift) > 1e-6:
        for fc in _fcurves(act):
            for kp in fc.keyframe_points:
                kp.co.x += shift
                kp.handle_left.x += shift
                kp.handle_right.x += shift
            fc.update()
    strips = _strips(scene)
    channel = max((s.channel for s in strips), default=0) + 1
    strip = strips.new_sound(name=os.path.basename(audio), filepath=audio, channel=channel, frame_start=start)
    end = max(hi + shift, strip.frame_final_end - 1)
    scene.frame_end = max(int(np.ceil(end - 1e-6)), start)
    arm[RIG_TAG + "_actions"] = [*arm.get(RIG_TAG + "_actions", []), act.name]
    return act, strip


def _fcurves(act):
    """Every F-curve of an action (layered actions since Blender 4.4: the channelbags of its strips)."""
    layers = getattr(act, "layers", None)
    if layers is None or not len(layers):
        return list(act.fcurves)
    return [fc for ly in layers for st in ly.strips for bag in st.channelbags for fc in bag.fcurves]


class FACEBONES_OT_lip_sync(bpy.types.Operator):
    """Lip-sync the rig to a recording: a new action on the armature and a sound strip (facebones speak)"""

    bl_idname = "facebones.lip_sync"
    bl_label = "Lip-sync from audio"
    bl_options = {"REGISTER", "UNDO"}

    filepath: bpy.props.StringProperty(
        name="Audio", description="The recording (WAV, FLAC or OGG)", subtype="FILE_PATH", default=""
    )
    filter_glob: bpy.props.StringProperty(default=AUDIO_GLOB, options={"HIDDEN"})
    text: bpy.props.StringProperty(
        name="Transcript",
        description="What is said (English), aligned to the audio; empty: phones recognised from the audio",
        default="",
    )

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT"

    def invoke(self, context, event):
        settings = getattr(context.scene, "facebones", None)
        if not self.filepath and settings is not None and settings.audio:
            self.filepath = settings.audio
        if not self.filepath:
            context.window_manager.fileselect_add(self)
            return {"RUNNING_MODAL"}
        return self.execute(context)

    def execute(self, context):
        settings = getattr(context.scene, "facebones", None)
        if settings is not None:  # the panel's fields unless the caller gave its own
            if not self.properties.is_property_set("filepath") and not self.filepath:
                self.filepath = settings.audio
            if not self.properties.is_property_set("text"):
                self.text = settings.text
        arm = _rig_armature(context.active_object)
        if arm is None:
            msg = "facebones: error: select a head rigged by Rig face (or its armature) first"
            self.report({"ERROR"}, msg)
            return {"CANCELLED"}
        prefs = _prefs(context)
        try:
            act, strip = lip_sync(context, arm, self.filepath, self.text, prefs.python if prefs else "")
        except core.RigError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except Exception as exc:  # never leave the user with a traceback only
            self.report({"ERROR"}, f"facebones: error: internal error ({type(exc).__name__}: {exc})")
            return {"CANCELLED"}
        lo, hi = act.frame_range
        msg = f"facebones: {act.name} on {arm.name}, frames {lo:g}-{hi:g}, sound {strip.name}"
        self.report({"INFO"}, msg)
        return {"FINISHED"}


def _rig_armature(obj):
    """The facebones armature of ``obj`` (itself, or the armature a rigged mesh follows), else None."""
    if obj is None:
        return None
    for cand in (obj, obj.parent):
        if cand is not None and cand.type == "ARMATURE" and cand.get(RIG_TAG):
            return cand
    return None


class FACEBONES_PT_panel(bpy.types.Panel):
    bl_label = "facebones"
    bl_idname = "FACEBONES_PT_panel"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "facebones"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.facebones
        layout.prop(settings, "density")
        layout.prop(settings, "seed")
        layout.prop(settings, "bones")
        layout.prop(settings, "orientation")
        obj = context.active_object
        row = layout.row()
        row.enabled = obj is not None and obj.type == "MESH"
        op = row.operator(FACEBONES_OT_rig_face.bl_idname, icon="ARMATURE_DATA")
        op.density = settings.density
        op.seed = settings.seed
        op.orientation = settings.orientation
        op.bones = settings.bones
        if obj is not None and obj.type != "MESH":
            layout.label(text="Select the head mesh", icon="INFO")
        if obj is not None and (obj.type == "ARMATURE" or _character_armature(obj) is not None):
            layout.label(text="Characters: rig the .glb with the CLI", icon="INFO")
        if _rig_armature(obj) is not None:
            box = layout.box()
            box.prop(settings, "audio")
            box.prop(settings, "text")
            row = box.row()
            row.enabled = bool(settings.audio)
            op = row.operator(FACEBONES_OT_lip_sync.bl_idname, icon="SPEAKER")
            op.filepath = settings.audio
            op.text = settings.text


def _controls_armature(obj):
    """The facebones armature of the active object (itself, or the armature a rigged mesh follows)."""
    if obj is None:
        return None
    if obj.type == "ARMATURE" and obj.get(controls.CONTROLS_KEY):
        return obj
    parent = obj.parent
    if parent is not None and parent.type == "ARMATURE" and parent.get(controls.CONTROLS_KEY):
        return parent
    return None


class FACEBONES_PT_controls(bpy.types.Panel):
    """One slider per control of the rig (issue 13): emotions, action units and their sides, ARKit shapes."""

    bl_label = "Controls"
    bl_idname = "FACEBONES_PT_controls"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "facebones"
    bl_parent_id = "FACEBONES_PT_panel"

    @classmethod
    def poll(cls, context):
        return _controls_armature(context.active_object) is not None

    def draw(self, context):
        arm = _controls_armature(context.active_object)
        col = self.layout.column(align=True)
        for name in arm.get(controls.CONTROLS_KEY, []):
            if name in arm:
                col.prop(arm, f'["{name}"]', text=name, slider=True)


CLASSES = (
    FacebonesPreferences,
    FacebonesSettings,
    FACEBONES_OT_rig_face,
    FACEBONES_OT_lip_sync,
    FACEBONES_PT_panel,
    FACEBONES_PT_controls,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.facebones = bpy.props.PointerProperty(type=FacebonesSettings)


def unregister():
    del bpy.types.Scene.facebones
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
