"""A character's head: which bone carries it, which vertices it moves, where the face rig attaches.

A whole character (a skinned body with a skeleton, animations, morphs, accessories) is rigged by
finding its head (:func:`find_head`), rigging the head's vertices as any head is rigged (the face stage
and the paper's stages on plain arrays), and adding the result to the character's own scene
(:func:`add_face_rig`): new face bones as children of the existing head bone, the input's jaw and eye
bones reused, the head bone's share of the head region's weights handed to the face bones, the face
clips as new animations on the face bones only. Everything else of the scene is left as it was.

Finding the head bone, in order: ``head_bone`` given by the user; the VRM humanoid's ``head``; a joint
named like a head by the usual humanoid conventions (:data:`HEAD_NAMES`: Mixamo, Unity/Unreal
humanoids, 3ds Max Biped, VRoid, Rigify, Character Creator); else the skeleton's shape (the parent of
the highest leaf joint, a head-top end bone). The head region is what that bone and its children carry
(any weight on them, so the neck blend is in it) plus meshes parented below it.

Rest transforms: the face rig works on the skinned rest positions (``Σ w_k J_k B_k v``, what an engine
shows at rest; J the joints' world rest transforms, B their inverse binds). A new face bone f gets
``B_f = J_f⁻¹ · J_head · B_head``, so a vertex whose head share moves to face bones keeps its rest
position exactly. A face-rig joint j (world-aligned rest, local pose ``(r_j, t_j)``) drives character
node c with rest world linear part C_j through the local transform
``L_c = W'_{parent(c)}⁻¹ · T(p_{parent(j)}) · [r_j, t_j] · C_j``: new bones have C = I, reused ones
keep their own rest orientation.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import FacebonesError
from .figure import principal_thinness
from .scene import Scene

log = logging.getLogger(__name__)

__all__ = ["HeadInfo", "find_head", "add_face_rig", "HEAD_NAMES", "is_character"]

#: Normalised names (:func:`_norm`: lower case, a ``mixamorig:``-style prefix and separators removed)
#: of a head joint, by convention: Mixamo / Unity / Unreal / Daz ``Head``, 3ds Max Biped ``Bip01 Head``,
#: VRoid ``J_Bip_C_Head``, Rigify ``DEF-head`` / ``ORG-head``, Character Creator ``CC_Base_Head``,
#: Advanced Skeleton ``Head_M``, Maya-style ``head_jnt``.
HEAD_NAMES = (
    "head",
    "bip01head",
    "bip001head",
    "jbipchead",
    "defhead",
    "orghead",
    "headjnt",
    "ccbasehead",
    "headm",
    "headx",
)
#: ... of a jaw joint (MetaHuman ``FACIAL_C_Jaw``, Daz ``lowerJaw``, Advanced Skeleton ``Jaw_M``).
JAW_NAMES = (
    "jaw",
    "bip01mjaw",
    "bip001mjaw",
    "jbipcjaw",
    "defjaw",
    "jawjnt",
    "ccbasejawroot",
    "lowerjaw",
    "jawbone",
    "jawm",
    "facialcjaw",
)
#: ... of the eye joints, by the character's side.
EYE_NAMES = {
    "L": (
        "lefteye",
        "eyel",
        "eyeleft",
        "leye",
        "bip01leye",
        "bip001leye",
        "jadjlfaceeye",
        "defeyel",
        "ccbaseleye",
        "facialleye",
    ),
    "R": (
        "righteye",
        "eyer",
        "eyeright",
        "reye",
        "bip01reye",
        "bip001reye",
        "jadjrfaceeye",
        "defeyer",
        "ccbasereye",
        "facialreye",
    ),
}
#: Names the reused / added bones get where the character has none (Unity Humanoid's optional bones).
NEW_NAMES = {"jaw": "Jaw", "eye_L": "LeftEye", "eye_R": "RightEye"}
#: Prefix of every other added bone (lids, facial bones), so no name can clash with the input's.
BONE_PREFIX = "facebones_"
#: A vertex is in the head region when the head bone and its children carry more than this share.
HEAD_SHARE_MIN = 1e-3
#: A skinned piece is part of the head only where the head bone carries at least this share of some
#: vertex (a collar or a shirt that only takes the neck blend keeps its weights and is not rigged).
HEAD_CORE_SHARE = 0.5
#: The head region is no head when it spans more than this share of the figure's height and is as
#: thin as a figure (:data:`FIGURE_THINNESS`); a skinned head alone spans the whole of its "figure".
HEAD_MAX_SHARE = 0.45
#: Thinnest over longest extent (:func:`facebones.figure.principal_thinness`) below which a region
#: is a figure, not a head: a head is about 0.8 deep for its height, 0.5 with neck and shoulders
#: (the public heads 0.49-0.63, the characters' head regions 0.48-0.97), a standing body 0.15 (the
#: public figures 0.18-0.19).
FIGURE_THINNESS = 0.3
#: Joints under the head bone, besides jaw, eyes and their ends, that make a character "already rigged".
FACIAL_BONES_MIN = 4
#: Piece names (lower-case substrings) that make it an accessory: on the skin, or standing off it.
ON_SKIN_HINTS = ("beard", "moustache", "mustache", "stubble", "brow", "lash", "goatee", "sideburn")
RIGID_HINTS = (
    "glass",
    "spectacle",
    "eyewear",
    "goggle",
    "hat",
    "cap",
    "helmet",
    "headwear",
    "facewear",
    "earring",
    "piercing",
    "hair",
    "crown",
    "horn",
    "headphone",
    "headset",
    "hood",
    "mask",
)
#: Influences below this weight are dropped when a head vertex's weights are recombined.
WEIGHT_MIN = 1e-6
#: Face-rig joints whose channels a character's face clips leave out (the body's animations own them).
BODY_JOINTS = ("root", "neck", "head")


def _norm(name: str) -> str:
    n = name.lower()
    n = re.sub(r"^(mixamorig\d*|armature|rig|bip0?0?1)?[:|]", "", n)
    return re.sub(r"[\s_.\-:|]", "", n)


def _triangles(scene: Scene, prim: dict, n: int) -> np.ndarray:
    if prim.get("mode", 4) != 4:
        return np.zeros((0, 3), np.int64)
    if "indices" in prim:
        return scene.accessor(prim["indices"], normalize=False).astype(np.int64).reshape(-1, 3)
    return np.arange(n - n % 3, dtype=np.int64).reshape(-1, 3)


@dataclass
class HeadInfo:
    """Where a character's head is.

    Attributes
    ----------
    head : int
        Node index of the head bone.
    found_by : str
        ``"given"``, ``"vrm"``, ``"name"`` or ``"shape"``.
    skin : int or None
        The skin the head region's skinned meshes use (one; two skins on the head are refused).
    subtree : list of int
        The head bone and every node below it.
    pieces : list of dict
        One per primitive with head-region vertices: ``node``, ``mesh``, ``prim`` (indices), ``kind``
        (``"skinned"`` or ``"rigid"``), ``name``, ``verts`` (its vertex indices in the region), ``V``
        (rest world positions of those), ``F`` (triangles among them, region-local), ``share`` (the
        head subtree's share per region vertex).
    jaw, eye_L, eye_R : int or None
        The input's own jaw and eye nodes under the head, when it has them.
    facial : list of int
        Other joints under the head that skin vertices (the input's own facial bones).
    """

    head: int
    found_by: str
    skin: int | None
    subtree: list
    pieces: list = field(default_factory=list)
    jaw: int | None = None
    eye_L: int | None = None
    eye_R: int | None = None
    facial: list = field(default_factory=list)

    @property
    def n_vertices(self) -> int:
        return int(sum(len(p["verts"]) for p in self.pieces))

    @property
    def rigged(self) -> list:
        """The pieces the face rig is built on and moves: all but the rigid accessories."""
        return [p for p in self.pieces if p["role"] != "rigid accessory"]


def is_character(scene: Scene) -> bool:
    """True when the scene has a skeleton (a skin) to find a head bone in."""
    return bool(scene.doc.get("skins"))


def _vrm_head(doc: dict) -> int | None:
    ext = doc.get("extensions") or {}
    vrm0 = ((ext.get("VRM") or {}).get("humanoid") or {}).get("humanBones")
    if isinstance(vrm0, list):
        for b in vrm0:
            if b.get("bone") == "head" and isinstance(b.get("node"), int):
                return b["node"]
    vrm1 = ((ext.get("VRMC_vrm") or {}).get("humanoid") or {}).get("humanBones") or {}
    node = (vrm1.get("head") or {}).get("node")
    return node if isinstance(node, int) else None


def _head_bone(scene: Scene, head_bone: str | None, where: str) -> tuple[int, str]:
    nodes = scene.nodes
    joints = sorted({j for s in scene.doc.get("skins") or [] for j in s["joints"]})
    if head_bone is not None:
        hits = [i for i, n in enumerate(nodes) if n.get("name") == head_bone]
        if not hits:
            near = [n.get("name") for n in nodes if "head" in str(n.get("name", "")).lower()][:5]
            raise FacebonesError(
                f"{where}: --head-bone {head_bone!r}: no node has that name"
                + (f" (nodes named like a head: {', '.join(map(str, near))})" if near else "")
            )
        return hits[0], "given"
    vrm = _vrm_head(scene.doc)
    if vrm is not None and 0 <= vrm < len(nodes):
        return vrm, "vrm"
    named = [j for j in joints if _norm(str(nodes[j].get("name", ""))) in HEAD_NAMES]
    if named:
        return named[0], "name"
    if not joints:
        raise FacebonesError(
            f"{where}: the character has no skeleton joints to find a head in; give --head-bone NAME"
        )
    par = scene.parents()
    W = scene.world_matrices()
    js = set(joints)
    leaves = [j for j in joints if not any(c in js for c in nodes[j].get("children") or [])]
    top = max(leaves, key=lambda j: W[j][1, 3])
    return (int(par[top]) if par[top] in js else top), "shape"


def find_head(scene: Scene, head_bone: str | None = None) -> HeadInfo:
    """The head of a character scene: its bone, its region, its jaw and eyes.

    Parameters
    ----------
    scene : Scene
    head_bone : str, optional
        The head bone's node name (``--head-bone``), overriding the search.

    Raises
    ------
    FacebonesError
        No head bone to be found, a head region that is a whole body or empty, two skins on the head.
    """
    where = scene.source or "scene"
    head, found_by = _head_bone(scene, head_bone, where)
    sub = scene.descendants(head)
    subset = set(sub)
    W = scene.world_matrices()
    info = HeadInfo(head=head, found_by=found_by, skin=None, subtree=sub)
    skins_used = set()
    all_y = []
    for i, n in enumerate(scene.nodes):
        if "mesh" not in n:
            continue
        mesh = scene.doc["meshes"][n["mesh"]]
        if "skin" in n:
            joints = np.asarray(scene.doc["skins"][n["skin"]]["joints"])
            in_head = np.isin(joints, list(subset))
            rests = scene.skinned_positions(i, W)  # what an engine shows at rest
            for k, (prim, V) in enumerate(zip(mesh["primitives"], rests, strict=True)):
                J, Wt = scene.influences(prim)
                all_y.append(V[:, 1])
                share = (Wt * in_head[J]).sum(1)
                verts = np.flatnonzero(share > HEAD_SHARE_MIN)
                if (
                    len(verts) and share.max() >= HEAD_CORE_SHARE
                ):  # a collar in the neck blend is no head part
                    skins_used.add(n["skin"])
                    piece = _piece(scene, i, n, k, prim, "skinned", V, verts, share)
                    piece["skin_joints"] = {joints[j] for j in np.unique(J[Wt > HEAD_SHARE_MIN])}
                    info.pieces.append(piece)
        else:
            Mw = W[i]
            rigid = i in subset
            for k, prim in enumerate(mesh["primitives"]):
                V = (
                    scene.accessor(prim["attributes"]["POSITION"]).astype(np.float64) @ Mw[:3, :3].T
                    + Mw[:3, 3]
                )
                all_y.append(V[:, 1])
                if rigid:
                    info.pieces.append(
                        _piece(scene, i, n, k, prim, "rigid", V, np.arange(len(V)), np.ones(len(V)))
                    )
    if len(skins_used) > 1:
        raise FacebonesError(
            f"{where}: the head is skinned by {len(skins_used)} skins "
            f"({', '.join(map(str, sorted(skins_used)))}); facebones rigs a head on one skin: merge them in "
            "your DCC tool, or give --head-bone of the one to rig"
        )
    info.skin = next(iter(skins_used), None)
    name = scene.nodes[head].get("name", f"node {head}")
    if not info.pieces:
        raise FacebonesError(
            f"{where}: the head bone {name!r} ({found_by}) moves no vertex; give --head-bone NAME of the "
            "bone that carries the head"
        )
    ys = np.concatenate(all_y)
    V_all = np.concatenate([p["V"] for p in info.pieces])
    span, fig = float(np.ptp(V_all[:, 1])), float(np.ptp(ys))
    if fig > 0 and span > HEAD_MAX_SHARE * fig and principal_thinness(V_all)[0] < FIGURE_THINNESS:
        raise FacebonesError(
            f"{where}: the head bone {name!r} ({found_by}) carries {span / fig:.0%} of the figure's height: "
            "that is not a head; give --head-bone NAME of the bone that carries the head"
        )
    _classify(info)
    _face_joints(scene, info)
    return info


def _hint(name: str, words: tuple) -> bool:
    low = name.lower()
    return any(w in low for w in words)


def _classify(info: HeadInfo) -> None:
    """Each piece's role: ``skin`` (the largest), ``skin accessory`` (lies on the skin and follows it:
    beards, brow and lash cards), ``rigid accessory`` (stands off the skin and keeps the input's
    weights or parent, so it moves rigidly with the head: glasses, hats, helmets, earrings, hair) or
    ``part`` (everything else: the face rig's own classes decide, as on a head alone: eyes, teeth,
    tongue, floating brows, face plates).

    The name decides (:data:`ON_SKIN_HINTS`, then :data:`RIGID_HINTS`). Geometry alone cannot: a
    stylised character's floating eyes and brows stand off its skin as far as glasses do (the CC0
    robot's, 3-6 % of the head's height), so an unnamed piece is a part. Each piece's median distance
    to the skin's surface (share of the head's height) is reported.
    """
    from .proxy import surface_distance

    skin = max(info.pieces, key=lambda p: (len(p["verts"]), len(p["F"])))
    height = float(np.ptp(skin["V"][:, 1])) or 1.0
    for p in info.pieces:
        if p is skin:
            p["role"] = "skin"
        elif _hint(p["name"], ON_SKIN_HINTS):
            p["role"] = "skin accessory"
        elif _hint(p["name"], RIGID_HINTS):
            p["role"] = "rigid accessory"
        else:
            p["role"] = "part"
        if p is not skin and len(skin["F"]):
            p["skin_distance"] = round(
                float(np.median(surface_distance(p["V"], skin["V"], skin["F"]))) / height, 4
            )


def _piece(scene, i, n, k, prim, kind, V, verts, share) -> dict:
    F = _triangles(scene, prim, len(V))
    keep = np.zeros(len(V), bool)
    keep[verts] = True
    F = F[keep[F].all(1)]
    local = np.full(len(V), -1, np.int64)
    local[verts] = np.arange(len(verts))
    mesh = scene.doc["meshes"][n["mesh"]]
    name = n.get("name") or mesh.get("name") or f"mesh{n['mesh']}"
    if len(mesh["primitives"]) > 1:
        name = f"{name}_{k}"
    return {
        "node": i,
        "mesh": n["mesh"],
        "prim": k,
        "kind": kind,
        "name": name,
        "verts": verts,
        "V": V[verts],
        "F": local[F],
        "share": share[verts],
    }


def _face_joints(scene: Scene, info: HeadInfo) -> None:
    """The input's jaw, eyes and other facial joints under the head bone."""
    nodes = scene.nodes
    for j in info.subtree[1:]:
        nm = _norm(str(nodes[j].get("name", "")))
        if info.jaw is None and nm in JAW_NAMES:
            info.jaw = j
        for side in ("L", "R"):
            if getattr(info, f"eye_{side}") is None and nm in EYE_NAMES[side]:
                setattr(info, f"eye_{side}", j)
    skinned = set().union(*[p.get("skin_joints", set()) for p in info.pieces])
    own = {info.head, info.jaw, info.eye_L, info.eye_R}
    info.facial = [j for j in info.subtree if j in skinned and j not in own]


# ------------------------------------------------------------------ adding the face rig


def _trs(M: np.ndarray) -> dict:
    """A node's ``translation`` / ``rotation`` / ``scale`` from a 4×4 (no shear)."""
    t = M[:3, 3]
    L = M[:3, :3]
    s = np.linalg.norm(L, axis=0)
    R = L / np.where(s > 0, s, 1)
    if np.linalg.det(R) < 0:
        s[0], R[:, 0] = -s[0], -R[:, 0]
    q = Rotation.from_matrix(R).as_quat()
    out = {}
    if np.abs(t).max() > 0:
        out["translation"] = [float(v) for v in t]
    if np.abs(q - [0, 0, 0, 1]).max() > 1e-12:
        out["rotation"] = [float(v) for v in q]
    if np.abs(s - 1).max() > 1e-9:
        out["scale"] = [float(v) for v in s]
    return out


def _unique_name(names: set, want: str) -> str:
    name, k = want, 1
    while name in names:
        k += 1
        name = f"{want}_{k}"
    names.add(name)
    return name


def add_face_rig(scene: Scene, info: HeadInfo, face_rig) -> dict:
    """Add a face rig of the head region to the character scene (in place); returns the report section.

    Parameters
    ----------
    scene : Scene
        The character, as read; gains nodes, skin joints, weights accessors and animations.
    info : HeadInfo
        From :func:`find_head` on the same scene.
    face_rig : facebones.api.Rig
        The rig of the head region's vertices (the pieces' ``V`` concatenated, in order).

    Returns
    -------
    dict
        The report's ``character`` section: ``face_rig`` (``"added"`` or ``"kept"``), ``reused_bones``,
        ``added_bones``, ``clips``, ``skinned_rigid_meshes``.

    Notes
    -----
    A rigid head mesh (a node with a mesh below the head bone, no skin: the CC0 robot's) becomes a
    skinned mesh: it gets a skin of its own over the head and face bones whose inverse binds carry its
    former world transform, JOINTS_0 / WEIGHTS_0 from the face rig, and its node moves to the scene's
    root with the identity transform (a skinned mesh's own transform is ignored by glTF and misread by
    some engines below an animated bone). The node keeps its index, name, mesh and morph animations.
    """
    if info.facial and len(info.facial) >= FACIAL_BONES_MIN:
        return drive_own_bones(scene, info, face_rig)
    names = {str(n.get("name")) for n in scene.nodes if n.get("name")}
    fj = list(face_rig.joint_names)
    fpar = np.asarray(face_rig.joint_parents)
    fpos = np.asarray(face_rig.joint_positions, np.float64)
    W0 = scene.world_matrices()
    cmap: dict[int, int] = {}
    reused, added = [], []
    for j, nm in enumerate(fj):
        if nm in ("root", "neck"):
            continue
        if nm == "head":
            cmap[j] = info.head
            continue
        own = {"jaw": info.jaw, "eye_L": info.eye_L, "eye_R": info.eye_R}.get(nm)
        if own is not None:
            cmap[j] = own
            reused.append(scene.nodes[own].get("name"))
            continue
        parent = cmap[int(fpar[j])]
        T = np.eye(4)
        T[:3, 3] = fpos[j]
        node = {"name": _unique_name(names, NEW_NAMES.get(nm, BONE_PREFIX + nm))}
        node |= _trs(np.linalg.inv(scene.world_matrices()[parent]) @ T)
        cmap[j] = scene.add_node(node, parent=parent)
        added.append(node["name"])
    W1 = scene.world_matrices()
    face_nodes = list(dict.fromkeys(cmap.values()))
    slots = {}
    if info.skin is not None:
        slots[info.skin] = _extend_skin(scene, info.skin, face_nodes, info.head, W0, W1)
    offsets = np.cumsum([0] + [len(p["verts"]) for p in info.rigged])
    to_face = np.array([cmap.get(j, -1) for j in range(len(fj))])  # face joint → node (−1: neck, root)
    FJ, FW = np.asarray(face_rig.joints), np.asarray(face_rig.weights, np.float64)
    rigid_nodes = []
    done = set()
    for p, o in zip(info.rigged, offsets[:-1], strict=True):
        key = (p["mesh"], p["prim"])
        if key in done:  # one mesh drawn by two nodes: weighted once
            continue
        done.add(key)
        rows = slice(o, o + len(p["verts"]))
        prim = scene.doc["meshes"][p["mesh"]]["primitives"][p["prim"]]
        if p["kind"] == "rigid":
            skin = _rigid_skin(scene, p["node"], face_nodes, W0, W1, slots)
            nv = len(p["verts"])
            J0, Wt0, in_head = np.zeros((nv, 4), np.int64), np.zeros((nv, 4)), np.zeros(0, bool)
            if p["node"] not in rigid_nodes:
                rigid_nodes.append(p["node"])
        else:
            skin = info.skin
            J0, Wt0 = scene.influences(prim)
            in_head = np.asarray(scene.doc["skins"][skin]["joints"]) == info.head  # its own share only
        slot_of = np.array([slots[skin].get(int(n), -1) if n >= 0 else -1 for n in to_face])
        J, Wt = _head_weights(
            J0, Wt0, in_head, p["verts"], FJ[rows], FW[rows], slot_of, slots[skin][info.head]
        )
        _set_influences(scene, prim, J, Wt)
    for node in rigid_nodes:  # a skinned node's every primitive needs influences: the rest ride the head
        skin = scene.nodes[node]["skin"]
        for prim in scene.doc["meshes"][scene.nodes[node]["mesh"]]["primitives"]:
            if "JOINTS_0" not in prim["attributes"]:
                n = scene.doc["accessors"][prim["attributes"]["POSITION"]]["count"]
                J, Wt = np.zeros((n, 4), np.int64), np.zeros((n, 4))
                J[:, 0], Wt[:, 0] = slots[skin][info.head], 1.0
                _set_influences(scene, prim, J, Wt)
        _to_root(scene, node)
    return {
        "face_rig": "added",
        "reused_bones": reused,
        "added_bones": added,
        "clips": _face_clips(scene, face_rig, cmap, fj, fpar, fpos, W1),
        "skinned_rigid_meshes": [scene.nodes[n].get("name") for n in rigid_nodes],
    }


def drive_own_bones(scene: Scene, info: HeadInfo, face_rig) -> dict:
    """The face rig's clips played by a character's own facial bones (in place); the report section.

    A character that is rigged already (its head carries :data:`FACIAL_BONES_MIN` or more facial
    bones: the Rocketbox Biped's brows, lids, lips, cheeks) keeps its skeleton and weights exactly; no
    bone is added. The face rig of its head region only says how the face should move: at every key
    of every clip its skinned displacement ``D`` (the face bones only; head and neck still) is fitted
    by one rigid transform per own bone (facial, jaw, eyes) with the character's weights fixed,

        min Σ_i ‖ Σ_j w_ij (R_j (v_i − c_j) + c_j + t_j − v_i) − d_i ‖²,

    linearised in the rotations (:func:`facebones.quality.fit_bone_transforms`, rotation vectors
    turned back into rotations), and written as the bones' local transforms of a new animation of
    the clip's name. ``fit`` reports, per clip, the share of the face rig's motion the character's
    own bones reproduce at the clip's apex (``1 − ‖D − D̂‖² / ‖D‖²``).

    Returns
    -------
    dict
        ``face_rig: "driven"``, ``reason``, ``driven_bones``, ``clips``, ``fit`` and the empty
        ``reused_bones`` / ``added_bones`` / ``skinned_rigid_meshes``.
    """
    from .kinematics import parents_first, rest_offsets
    from .quality import fit_bone_transforms
    from .units import pose_displacement

    own = [j for j in dict.fromkeys((*info.facial, info.jaw, info.eye_L, info.eye_R)) if j is not None]
    col = {n: k for k, n in enumerate(own)}
    skin_joints = np.asarray(scene.doc["skins"][info.skin]["joints"]) if info.skin is not None else None
    offsets = np.cumsum([0] + [len(p["verts"]) for p in info.rigged])
    rows, Ws, done = [], [], set()
    for p, o in zip(info.rigged, offsets[:-1], strict=True):
        if p["kind"] != "skinned" or (p["mesh"], p["prim"]) in done:
            continue
        done.add((p["mesh"], p["prim"]))
        J0, W0 = scene.influences(scene.doc["meshes"][p["mesh"]]["primitives"][p["prim"]])
        nodes, w = skin_joints[J0[p["verts"]]], W0[p["verts"]]
        Wp = np.zeros((len(nodes), len(own)))
        for k in range(nodes.shape[1]):
            c = np.array([col.get(int(n), -1) for n in nodes[:, k]])
            m = np.flatnonzero(c >= 0)
            np.add.at(Wp, (m, c[m]), w[m, k])
        rows.append(np.arange(o, o + len(nodes)))
        Ws.append(Wp)
    rows, Wd = np.concatenate(rows), np.concatenate(Ws)
    W1 = scene.world_matrices()
    C = np.stack([W1[n][:3, 3] for n in own])
    names, fpar = list(face_rig.joint_names), np.asarray(face_rig.joint_parents)
    rest_tr = rest_offsets(np.asarray(face_rig.joint_positions, np.float64), fpar)
    keys, spans = [], []
    for clip in face_rig.clips:
        for t in range(len(clip.times)):
            rot, tr = _face_pose(clip, t, names, rest_tr)
            keys.append(pose_displacement(face_rig, rot, tr, rows))
        spans.append(len(keys))
    out = {
        "face_rig": "driven",
        "reason": f"the character has {len(info.facial)} facial bones of its own: they play the face clips",
        "driven_bones": [scene.nodes[n].get("name") for n in own],
        "reused_bones": [],
        "added_bones": [],
        "clips": [],
        "fit": {},
        "skinned_rigid_meshes": [],
    }
    if not keys:
        return out
    fit = fit_bone_transforms(face_rig.V[rows], Wd, C, np.stack(keys), "rigid")
    T = np.asarray(fit.transforms)  # (keys, bones, 4, 4), R = I + [ω]×
    L = T[..., :3, :3]
    omega = np.stack([L[..., 2, 1], L[..., 0, 2], L[..., 1, 0]], -1)
    t_lin = T[..., :3, 3] - C + np.einsum("sbij,bj->sbi", L, C)
    R = Rotation.from_rotvec(omega.reshape(-1, 3)).as_matrix().reshape(L.shape)
    M = np.tile(np.eye(4), (*L.shape[:2], 1, 1))
    M[..., :3, :3] = R
    M[..., :3, 3] = C + t_lin - np.einsum("sbij,bj->sbi", R, C)
    par = scene.parents()
    order = [int(n) for n in parents_first(par) if int(n) in set(info.subtree)]
    local_rest = {n: np.linalg.inv(W1[par[n]]) @ W1[n] if par[n] >= 0 else W1[n] for n in order}
    taken = {a.get("name") for a in scene.doc.get("animations") or []}
    start = 0
    for clip, end in zip(face_rig.clips, spans, strict=True):
        tracks = {n: np.zeros((end - start, 4, 4)) for n in own}
        for s in range(start, end):
            world = {}
            for n in order:
                up = world.get(par[n], W1[par[n]] if par[n] >= 0 else np.eye(4))
                world[n] = M[s, col[n]] @ W1[n] if n in col else up @ local_rest[n]
                if n in col:
                    tracks[n][s - start] = np.linalg.inv(up) @ world[n]
        name = _add_animation(scene, _free_name(taken, clip.name), clip.times, tracks)
        if name is not None:
            out["clips"].append(name)
            apex = start + int(np.argmax([np.abs(k).max() for k in keys[start:end]]))
            out["fit"][name] = round(float(np.asarray(fit.capacity)[apex]), 3)
        start = end
    return out


def _extend_skin(scene: Scene, skin_i: int, face_nodes: list, head: int, W0, W1) -> dict:
    """Append the face bones to a skin; their inverse binds keep the head's bind (``B_f = J_f⁻¹ J_h B_h``).

    Returns node → slot in the skin's joints.
    """
    skin = scene.doc["skins"][skin_i]
    joints = list(skin["joints"])
    B_old = _inverse_binds(scene, skin)
    S_head = W0[head] @ (B_old[joints.index(head)] if head in joints else np.linalg.inv(W0[head]))
    new_B = []
    for node in face_nodes:
        if node not in joints:
            joints.append(node)
            new_B.append(np.linalg.inv(W1[node]) @ S_head)
    if new_B:
        B = np.concatenate([np.asarray(B_old), np.stack(new_B)])
        skin["joints"] = joints
        skin["inverseBindMatrices"] = scene.add_accessor(_mat4(B), type="MAT4")
    return {node: joints.index(node) for node in joints}


def _rigid_skin(scene: Scene, node: int, face_nodes: list, W0, W1, slots: dict) -> int:
    """A new skin over the head and face bones for a rigid mesh node (``B_j = J_j⁻¹ N``); its index."""
    n = scene.nodes[node]
    if "skin" in n:
        return n["skin"]
    N = W0[node]
    B = np.stack([np.linalg.inv(W1[j]) @ N for j in face_nodes])
    skins = scene.doc.setdefault("skins", [])
    skins.append(
        {
            "name": f"{BONE_PREFIX}{n.get('name', node)}",
            "joints": list(face_nodes),
            "inverseBindMatrices": scene.add_accessor(_mat4(B), type="MAT4"),
            "skeleton": face_nodes[0],
        }
    )
    n["skin"] = len(skins) - 1
    slots[n["skin"]] = {j: k for k, j in enumerate(face_nodes)}
    return n["skin"]


def _to_root(scene: Scene, node: int) -> None:
    """Move a node to the root of the scenes that held it, with the identity transform (it is skinned)."""
    par = scene.parents()
    root = node
    while par[root] >= 0:
        root = int(par[root])
    if par[node] >= 0:
        parent = scene.nodes[int(par[node])]
        parent["children"] = [c for c in parent["children"] if c != node]
        if not parent["children"]:
            del parent["children"]
    for key in ("translation", "rotation", "scale", "matrix"):
        scene.nodes[node].pop(key, None)
    for sc in scene.doc.get("scenes") or []:
        if root in sc.get("nodes", []) and node not in sc["nodes"]:
            sc["nodes"].append(node)


def _inverse_binds(scene: Scene, skin: dict) -> np.ndarray:
    if "inverseBindMatrices" in skin:
        return (
            scene.accessor(skin["inverseBindMatrices"])
            .reshape(-1, 4, 4)
            .transpose(0, 2, 1)
            .astype(np.float64)
        )
    return np.tile(np.eye(4), (len(skin["joints"]), 1, 1))


def _mat4(M: np.ndarray) -> np.ndarray:
    """(b, 4, 4) matrices as glTF's column-major MAT4 rows, float32."""
    return np.asarray(M).transpose(0, 2, 1).reshape(-1, 16).astype(np.float32)


def _head_weights(J0, W0, in_head, verts, fj, fw, slot_of, head_slot) -> tuple[np.ndarray, np.ndarray]:
    """New influences of a primitive: at ``verts`` the head bone's own share goes to the face bones.

    Parameters
    ----------
    J0, W0 : (n, k) int, float
        The primitive's influences (k = 4 per JOINTS set; zeros for a rigid mesh).
    in_head : (b,) bool
        Per skin joint slot: the head bone (empty for a rigid mesh: all head). Its share alone is
        handed on; the input's own eye, jaw and other bones under the head keep theirs.
    verts : (r,) int
        The head-region vertices of the primitive.
    fj, fw : (r, 4) int, float
        The face rig's influences of those vertices (face joints).
    slot_of : (face joints,) int
        Skin slot of each face joint, −1 for the face rig's neck and root (their share stays the body's).
    head_slot : int
        The head bone's slot (takes the share where the face rig gave everything to the neck).
    """
    J, W = J0.copy(), W0.astype(np.float64).copy()
    Jr, Wr = J[verts], W[verts]
    if len(in_head):
        share = (Wr * in_head[Jr]).sum(1)
        body = np.where(in_head[Jr], 0.0, Wr)
    else:
        share, body = np.ones(len(verts)), np.zeros_like(Wr)
    fs = slot_of[fj]
    fw = np.where(fs >= 0, fw, 0.0)
    tot = fw.sum(1)
    lost = tot <= 0
    f = fw / np.where(lost, 1, tot)[:, None]
    f[lost] = 0.0
    f[lost, 0] = 1.0
    fs = np.where(lost[:, None], head_slot, fs)
    cand_j = np.concatenate([Jr, np.maximum(fs, 0)], 1)
    cand_w = np.concatenate([body, share[:, None] * f], 1)
    J[verts], W[verts] = _top(cand_j, cand_w, J.shape[1])
    return J, W


def _set_influences(scene: Scene, prim: dict, J: np.ndarray, W: np.ndarray) -> None:
    """Point a primitive's JOINTS_n / WEIGHTS_n at new accessors holding ``J``, ``W`` (4 per set)."""
    a = prim["attributes"]
    wide = J.max(initial=0) > 255
    for s in range(J.shape[1] // 4):
        a[f"JOINTS_{s}"] = scene.add_accessor(
            J[:, 4 * s : 4 * s + 4].astype(np.uint16 if wide else np.uint8), target=34962
        )
        a[f"WEIGHTS_{s}"] = scene.add_accessor(W[:, 4 * s : 4 * s + 4].astype(np.float32), target=34962)


def _top(J: np.ndarray, W: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row: slots naming one joint merged, the K largest kept, renormalised; unused slots (0, 0)."""
    order = np.argsort(J, 1, kind="stable")
    Js, Ws = np.take_along_axis(J, order, 1), np.take_along_axis(W, order, 1)
    for c in range(1, Js.shape[1]):  # a run of one joint: its weight summed into the run's last slot
        m = Js[:, c] == Js[:, c - 1]
        Ws[m, c] += Ws[m, c - 1]
        Ws[m, c - 1] = 0.0
    keep = np.argsort(-Ws, 1, kind="stable")[:, :K]
    Jk, Wk = np.take_along_axis(Js, keep, 1), np.take_along_axis(Ws, keep, 1)
    Wk = np.where(Wk > WEIGHT_MIN, Wk, 0.0)
    Wk = (Wk / np.where(Wk.sum(1) > 0, Wk.sum(1), 1)[:, None]).astype(np.float32)
    # the float32 sum is 1 to float32 rounding: the largest weight takes the residual (validators check)
    big = np.argmax(Wk, 1)
    rows = np.arange(len(Wk))
    Wk[rows, big] += np.float32(1) - Wk.sum(1, dtype=np.float32)
    return np.where(Wk > 0, Jk, 0), Wk.astype(np.float64)


def _face_clips(scene: Scene, face_rig, cmap: dict, fj: list, fpar, fpos, W1) -> list:
    """The face rig's clips as the character's animations, on the face bones only.

    Each key's motion of face joint j is its world change ``Δ_j = G_j · G⁰_j⁻¹`` (forward kinematics
    of the face rig, its body joints held at rest); character node c = cmap(j) gets the world
    ``W'_c = Δ_j · W_c`` and the local ``W'_parent(c)⁻¹ · W'_c``. A new bone (placed at the joint)
    so plays the joint exactly, and a reused bone (the character's own jaw or eyes, wherever they
    sit) moves by the joint's motion from its own rest, never to the joint's place.
    """
    from .kinematics import pose_globals, rest_offsets

    par = scene.parents()
    taken = {a.get("name") for a in scene.doc.get("animations") or []}
    out = []
    b = len(fj)
    fpar = np.asarray(fpar)
    rest_tr = rest_offsets(np.asarray(fpos, np.float64), fpar)
    G0_inv = np.linalg.inv(pose_globals(fpar, fpos, np.tile([0.0, 0, 0, 1], (b, 1)), rest_tr))
    face_of = {c: j for j, c in cmap.items() if fj[j] not in BODY_JOINTS}
    for clip in face_rig.clips:
        T = len(clip.times)
        moving = [int(j) for j in clip.joints if fj[int(j)] not in BODY_JOINTS and int(j) in cmap]
        tracks = {cmap[j]: np.zeros((T, 4, 4)) for j in moving}
        for t in range(T):
            rot, tr = _face_pose(clip, t, fj, rest_tr)
            delta = pose_globals(fpar, fpos, rot, tr) @ G0_inv
            for j in moving:
                c = cmap[j]
                up = par[c]
                Wp = delta[face_of[up]] @ W1[up] if up in face_of else W1[up]
                tracks[c][t] = np.linalg.inv(Wp) @ delta[j] @ W1[c]
        name = _add_animation(scene, _free_name(taken, clip.name), clip.times, tracks)
        if name is not None:
            out.append(name)
    return out


def _face_pose(clip, t: int, names: list, rest_tr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The face rig's full local pose (rotations (b, 4), translations (b, 3)) at key ``t`` of ``clip``,
    its body joints (:data:`BODY_JOINTS`) held at rest: the body's own animations move those."""
    rot, tr = np.tile([0.0, 0, 0, 1], (len(names), 1)), rest_tr.copy()
    for k, j in enumerate(clip.joints):
        if names[j] in BODY_JOINTS:
            continue
        if clip.rotations is not None:
            rot[j] = clip.rotations[t, k]
        if clip.translations is not None:
            tr[j] = clip.translations[t, k]
    return rot, tr


def _free_name(taken: set, name: str) -> str:
    """``name``, or ``face_<name>`` when the character has an animation of that name already."""
    name = name if name not in taken else f"face_{name}"
    taken.add(name)
    return name


def _add_animation(scene: Scene, name: str, times: np.ndarray, tracks: dict) -> str | None:
    """One animation of local transforms: ``tracks`` maps node → (T, 4, 4) local matrices at ``times``
    (rotation and translation channels, linear); None when there is no track."""
    if not tracks:
        return None
    t_acc = scene.add_accessor(np.asarray(times, np.float32), min_max=True)
    samplers, channels = [], []
    for node, L in tracks.items():
        Lq = np.stack([_quat(Li) for Li in L])
        for path, vals in (("rotation", Lq), ("translation", L[:, :3, 3])):
            out_acc = scene.add_accessor(vals.astype(np.float32))
            samplers.append({"input": t_acc, "output": out_acc, "interpolation": "LINEAR"})
            channels.append({"sampler": len(samplers) - 1, "target": {"node": int(node), "path": path}})
    scene.doc.setdefault("animations", []).append({"name": name, "samplers": samplers, "channels": channels})
    return name


def _quat(M: np.ndarray) -> np.ndarray:
    L = M[:3, :3]
    s = np.linalg.norm(L, axis=0)
    return Rotation.from_matrix(L / np.where(s > 0, s, 1)).as_quat()


def add_morphs(scene: Scene, info: HeadInfo, morphs: list) -> dict:
    """Bake face-rig shapes (``[(name, D (r, 3))]`` over ``info.rigged``'s vertices, world space) as
    morph targets of the meshes that hold them, never over a name the character already has.

    A mesh that has a shape of that name (the artist's) keeps it and gets none. New targets are
    appended to every primitive of the mesh (zero outside the head region), ``extras.targetNames`` and
    ``weights`` grow with them, and an animation's morph-weight channels on the mesh's nodes are
    padded with zeros for the new targets (their keys and the artist's weights unchanged). Deltas are
    brought into the mesh's own space through each vertex's rest skinning (``(Σ w S)⁻¹ D``).

    Returns
    -------
    dict
        ``added`` (names), ``kept`` (names the character already had).
    """
    meshes: dict[int, list] = {}
    offsets = np.cumsum([0] + [len(p["verts"]) for p in info.rigged])
    for p, o in zip(info.rigged, offsets[:-1], strict=True):
        meshes.setdefault(p["mesh"], []).append((p, int(o)))
    W0 = scene.world_matrices()
    have = set()
    for m in meshes:
        have |= set((scene.doc["meshes"][m].get("extras") or {}).get("targetNames") or [])
    new = [(name, D) for name, D in morphs if name not in have]
    kept = [name for name, _ in morphs if name in have]
    if not new:
        return {"added": [], "kept": kept}
    for m, plist in meshes.items():
        mesh = scene.doc["meshes"][m]
        n_old = len(mesh["primitives"][0].get("targets") or [])
        lin = {}
        for p, o in plist:  # per region vertex: the inverse of its rest skinning's linear part
            prim = mesh["primitives"][p["prim"]]
            node = scene.nodes[p["node"]]
            if "skin" in node:
                skin = scene.doc["skins"][node["skin"]]
                S = W0[skin["joints"]] @ _inverse_binds(scene, skin)
                J, Wt = scene.influences(prim)
                M = np.einsum("nk,nkij->nij", Wt[p["verts"]], S[J[p["verts"]]][..., :3, :3])
            else:
                M = np.broadcast_to(W0[p["node"]][:3, :3], (len(p["verts"]), 3, 3))
            lin[p["prim"]] = (p["verts"], np.linalg.inv(M), o)
        for k, prim in enumerate(mesh["primitives"]):
            n = scene.doc["accessors"][prim["attributes"]["POSITION"]]["count"]
            targets = prim.setdefault("targets", [])
            for _, D in new:
                delta = np.zeros((n, 3), np.float32)
                if k in lin:
                    verts, Minv, o = lin[k]
                    delta[verts] = np.einsum("nij,nj->ni", Minv, D[o : o + len(verts)])
                targets.append({"POSITION": scene.add_accessor(delta, min_max=True)})
        extras = mesh.setdefault("extras", {})
        extras["targetNames"] = list(extras.get("targetNames") or [f"target_{i}" for i in range(n_old)]) + [
            name for name, _ in new
        ]
        if "weights" in mesh:
            mesh["weights"] = list(mesh["weights"]) + [0.0] * len(new)
        _pad_weight_channels(scene, m, n_old, len(new))
    return {"added": [name for name, _ in new], "kept": kept}


def _pad_weight_channels(scene: Scene, mesh: int, n_old: int, n_new: int) -> None:
    """Morph-weight animation channels of the nodes drawing ``mesh``: zeros for ``n_new`` new targets."""
    nodes = {i for i, n in enumerate(scene.nodes) if n.get("mesh") == mesh}
    for anim in scene.doc.get("animations") or []:
        for ch in anim["channels"]:
            if ch["target"].get("node") in nodes and ch["target"]["path"] == "weights":
                smp = anim["samplers"][ch["sampler"]]
                vals = scene.accessor(smp["output"]).astype(np.float32).reshape(-1, max(n_old, 1))
                pad = np.concatenate([vals, np.zeros((len(vals), n_new), np.float32)], 1)
                smp["output"] = scene.add_accessor(pad.reshape(-1))


def weights_kept(before: Scene, after: Scene, info: HeadInfo, tol: float = 0.01) -> tuple[int, int]:
    """How many skinned vertices outside the head region kept their weights: (kept, total).

    A vertex keeps them when every joint's weight (slots naming one joint summed) moved by at most
    ``tol``. ``after`` is ``before`` with a face rig added (its skins' joint lists only grew).
    """
    region = {(p["node"], p["prim"]): p["verts"] for p in info.pieces}
    kept = total = 0
    for i, n in enumerate(before.nodes):
        if "skin" not in n or "mesh" not in n:
            continue
        nj = len(after.doc["skins"][after.nodes[i]["skin"]]["joints"])
        prims = zip(
            before.doc["meshes"][n["mesh"]]["primitives"],
            after.doc["meshes"][n["mesh"]]["primitives"],
            strict=True,
        )
        for k, (qa, qb) in enumerate(prims):
            (Ja, Wa), (Jb, Wb) = before.influences(qa), after.influences(qb)
            out = np.ones(len(Ja), bool)
            out[region.get((i, k), [])] = False
            rows = np.arange(out.sum())[:, None]
            Da, Db = np.zeros((out.sum(), nj)), np.zeros((out.sum(), nj))
            np.add.at(Da, (np.broadcast_to(rows, Ja[out].shape), Ja[out]), Wa[out])
            np.add.at(Db, (np.broadcast_to(rows, Jb[out].shape), Jb[out]), Wb[out])
            kept += int((np.abs(Da - Db).max(1, initial=0) <= tol).sum())
            total += int(out.sum())
    return kept, total
