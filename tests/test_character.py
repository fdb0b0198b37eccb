"""Whole characters in, whole characters out: the face rig is added, nothing of the input is lost.

On the public characters (Ready Player Me's template, the CC0 robot, Quaternius' fox, a Rocketbox
woman with facial bones of her own): every input joint keeps its parent, the weights outside the head
region stay, every input animation and morph target is kept, the face clips move the face and no body
vertex, and the validator finds no error the input did not have.
"""

import json
from collections import Counter

import numpy as np
import pytest
from conftest import corpus_file, require
from fuzzing import run_forked

import facebones
from facebones.character import _top, find_head, weights_kept
from facebones.errors import FacebonesError
from facebones.formats.gltf import parse_glb, read_scene, scene_glb
from facebones.scene import Scene

#: The face clips may move a vertex outside the head region this share of the figure's size at most.
BODY_STILL = 0.002
#: Outside the head region, a vertex keeps its weights when every joint's weight moved less than this.
WEIGHT_KEPT = 0.01
#: A rigged character's own facial bones reproduce at least this median share of the clips' motion
#: (half: the Biped's 25 bones against the face rig's 20 facial bones, lids and jaw).
FIT_MIN = 0.5

CHARACTERS = {
    "rpm": "rpm-template-xr/rpm_core_Template_Mesh_XR.glb",
    "robot": "robot-expressive/RobotExpressive.glb",
    "fox": "quaternius-fox/Fox.glb",
    "rocketbox": "rocketbox-female-adult-01/rocketbox-female-adult-01.glb",
}
EMOTIONS = ("happiness", "anger", "sadness", "fear", "disgust", "surprise")


@pytest.fixture(scope="module")
def rigged(tmp_path_factory):
    """Each public character rigged once (CLI defaults): (input scene, output scene, rig, path)."""
    d = tmp_path_factory.mktemp("chars")
    cache = {}

    def get(key):
        if key not in cache:
            src = corpus_file(CHARACTERS[key])
            r = facebones.rig(src)
            out = r.save(d / f"{key}.glb")
            cache[key] = (read_scene(src), read_scene(out), r, out)
        return cache[key]

    return get


def test_scene_round_trip_keeps_everything(tmp_path):
    """read → write, nothing else: the JSON is the same but for buffer layout, every accessor equal."""
    for rel in [*CHARACTERS.values(), "lee-perry-smith/LeePerrySmith.glb"]:
        s = read_scene(corpus_file(rel))
        doc, blob = parse_glb(scene_glb(s))
        s2 = Scene(doc, [bytearray(blob)])
        strip = ("buffers", "bufferViews")
        assert {k: v for k, v in s.doc.items() if k not in strip} == {
            k: v for k, v in doc.items() if k not in strip
        }
        for i in range(len(s.doc.get("accessors") or [])):
            assert np.array_equal(s.accessor(i), s2.accessor(i)), (rel, i)


def test_head_bones_found_by_name():
    expect = {"rpm": ("Head", "name"), "robot": ("Head", "name"), "fox": ("Head", "name")}
    expect["rocketbox"] = ("Bip01 Head", "name")
    for key, (bone, how) in expect.items():
        s = read_scene(corpus_file(CHARACTERS[key]))
        info = find_head(s)
        assert (s.nodes[info.head]["name"], info.found_by) == (bone, how)
    rpm = read_scene(corpus_file(CHARACTERS["rpm"]))
    info = find_head(rpm)
    assert (rpm.nodes[info.eye_L]["name"], rpm.nodes[info.eye_R]["name"]) == ("LeftEye", "RightEye")
    assert info.jaw is None and not info.facial
    assert {p["name"] for p in info.pieces} >= {"Wolf3D_Head", "EyeLeft", "EyeRight", "Wolf3D_Teeth"}
    assert "Wolf3D_Body" not in {p["name"] for p in info.pieces}  # the collar's neck blend is no head part


def test_head_found_by_the_skeletons_shape_without_names():
    s = read_scene(corpus_file(CHARACTERS["rpm"]))
    for n in s.nodes:
        if "name" in n:
            n["name"] = f"n{hash(n['name']) % 10**6}"
    info = find_head(s)
    assert info.found_by == "shape"
    head = read_scene(corpus_file(CHARACTERS["rpm"]))
    assert head.nodes[info.head]["name"] == "Head"


@pytest.mark.parametrize("key", ["rpm", "robot", "fox", "rocketbox"])
def test_nothing_of_the_input_is_lost(rigged, key):
    a, b, r, _ = rigged(key)
    pa, pb = a.parents(), b.parents()
    joints = sorted({j for sk in a.doc["skins"] for j in sk["joints"]})
    assert all(pa[j] == pb[j] for j in joints)  # every joint under the same parent
    assert [n.get("name") for n in b.nodes[: len(a.nodes)]] == [n.get("name") for n in a.nodes]
    # animations: every input animation, its channels and keys as they were
    assert [x.get("name") for x in b.doc.get("animations", [])[: len(a.doc.get("animations", []))]] == [
        x.get("name") for x in a.doc.get("animations", [])
    ]
    for an_a, an_b in zip(a.doc.get("animations", []), b.doc.get("animations", []), strict=False):
        assert [c["target"] for c in an_a["channels"]] == [c["target"] for c in an_b["channels"]]
        for sa, sb in zip(an_a["samplers"], an_b["samplers"], strict=True):
            assert np.array_equal(a.accessor(sa["output"]), b.accessor(sb["output"]))
    # morph targets and their names
    for ma, mb in zip(a.doc["meshes"], b.doc["meshes"], strict=True):
        assert ma.get("extras") == mb.get("extras") and ma.get("weights") == mb.get("weights")
        for qa, qb in zip(ma["primitives"], mb["primitives"], strict=True):
            assert qa.get("targets") == qb.get("targets") and qa.get("material") == qb.get("material")
    assert a.doc.get("materials") == b.doc.get("materials") and a.doc.get("extensions") == b.doc.get(
        "extensions"
    )
    # weights outside the head region
    kept, total = weights_kept(a, b, r.head, WEIGHT_KEPT)
    assert kept >= 0.999 * total, (kept, total)


def _rest_and_pose(s: Scene, anim: int | None, t: float):
    W = s.world_matrices() if anim is None else s.world_matrices(s.animation_pose(anim, t))
    return {i: s.skinned_positions(i, W) for i, n in enumerate(s.nodes) if "mesh" in n}


@pytest.mark.parametrize("key", ["rpm", "robot", "fox", "rocketbox"])
def test_face_clips_move_the_face_and_no_body_vertex(rigged, key):
    a, b, r, _ = rigged(key)
    region = {(p["node"], p["prim"]): p["verts"] for p in r.head.pieces}
    rest_a, rest_b = _rest_and_pose(a, None, 0), _rest_and_pose(b, None, 0)
    allv = np.concatenate([v for vs in rest_a.values() for v in vs])
    size = float(np.ptp(allv, 0).max())
    for i in rest_a:  # the rest pose is the input's
        for x, y in zip(rest_a[i], rest_b[i], strict=True):
            assert np.abs(x - y).max() <= 1e-3 * size
    names = [an["name"] for an in b.doc["animations"]]
    moved = 0
    for emo in EMOTIONS:
        pose = _rest_and_pose(b, names.index(emo), 0.4)  # the apex (rest → apex 0.4 s)
        face = body = 0.0
        for i, vs in pose.items():
            for k, (x, y) in enumerate(zip(vs, rest_b[i], strict=True)):
                d = np.linalg.norm(x - y, axis=1)
                m = np.zeros(len(d), bool)
                m[region.get((i, k), [])] = True
                face = max(face, d[m].max(initial=0))
                body = max(body, d[~m].max(initial=0))
        assert body <= BODY_STILL * size, (emo, body / size)
        moved += face > 1e-3 * size
    assert moved >= 5, moved  # the emotions move the face


@pytest.mark.parametrize("key", ["rpm", "robot", "fox", "rocketbox"])
def test_no_validator_error_the_input_did_not_have(rigged, key):
    from facebones.validate import tools_dir, validate_glb

    require(
        (tools_dir() / "node_modules" / "gltf-validator").is_dir(), "gltf-validator: run scripts/setup.sh"
    )
    a, b, r, out = rigged(key)
    before = validate_glb(corpus_file(CHARACTERS[key]))["issues"]["messages"]
    after = validate_glb(out)["issues"]["messages"]
    errors = lambda ms: Counter((m["code"], m["pointer"]) for m in ms if m["severity"] == 0)  # noqa: E731
    assert not (errors(after) - errors(before)), errors(after) - errors(before)


def test_rigid_head_becomes_skinned_keeping_its_morph_animations(rigged):
    a, b, r, _ = rigged("robot")
    assert r.character["skinned_rigid_meshes"] == ["Head"]
    head_mesh = next(i for i, n in enumerate(a.nodes) if n.get("name") == "Head" and "mesh" in n)
    assert "skin" in b.nodes[head_mesh] and b.nodes[head_mesh]["mesh"] == a.nodes[head_mesh]["mesh"]
    weights_channels = [
        c for an in b.doc["animations"] for c in an["channels"] if c["target"]["path"] == "weights"
    ]
    assert weights_channels and all(c["target"]["node"] == head_mesh for c in weights_channels)


def test_a_character_with_facial_bones_plays_the_clips_on_its_own_bones(rigged):
    """The Rocketbox Biped (25 facial bones): no bone added, every weight as it was, the face clips are
    new animations on its own facial bones, each fitted to the face rig's motion."""
    a, b, r, _ = rigged("rocketbox")
    ch = r.report()["character"]
    assert ch["face_rig"] == "driven" and len(ch["own_facial_bones"]) >= 20 and ch["added_bones"] == []
    assert len(b.nodes) == len(a.nodes) and b.doc["skins"] == a.doc["skins"]
    for ma, mb in zip(a.doc["meshes"], b.doc["meshes"], strict=True):
        assert ma["primitives"] == mb["primitives"]  # the same accessors: weights untouched
    own = {j for j, n in enumerate(a.nodes) if n.get("name") in set(ch["driven_bones"])}
    added = b.doc["animations"][len(a.doc["animations"]) :]
    assert [x["name"] for x in added] == ch["clips"] and set(EMOTIONS) <= set(ch["clips"])
    assert all(c["target"]["node"] in own for x in added for c in x["channels"])
    assert all(0 < f <= 1 for f in ch["fit"].values())
    assert np.median(list(ch["fit"].values())) >= FIT_MIN, ch["fit"]


def test_report_is_json_with_a_character_section(rigged):
    _, _, r, _ = rigged("rpm")
    rep = json.loads(json.dumps(r.report(), allow_nan=False))
    ch = rep["character"]
    assert ch["head_bone"] == "Head" and ch["found_by"] == "name" and ch["face_rig"] == "added"
    assert "Jaw" in ch["added_bones"]  # Unity Humanoid's optional jaw, where engines look for it
    assert ch["kept"]["morph_targets"] == 240 and set(EMOTIONS) <= set(ch["clips"])


def test_bad_characters_are_one_line(tmp_path):
    src = corpus_file(CHARACTERS["rpm"])
    rc, text = run_forked(["rig", str(src), "-o", str(tmp_path / "o.glb"), "--head-bone", "Nope"])
    assert rc == 2 and text.count("\n") == 1 and "--head-bone 'Nope'" in text, text
    rc, text = run_forked(["rig", str(src), "-o", str(tmp_path / "o.glb"), "--head-bone", "Hips"])
    assert rc == 2 and text.count("\n") == 1 and "not a head" in text and "--head-bone" in text, text
    assert not (tmp_path / "o.glb").exists()
    with pytest.raises(FacebonesError, match="is for characters"):
        facebones.rig(corpus_file("suzanne/suzanne.obj"), head_bone="Head")


def test_recombined_weights_are_a_partition_of_unity():
    rng = np.random.default_rng(0)
    J = rng.integers(0, 6, (500, 8))
    W = rng.random((500, 8)) * (rng.random((500, 8)) > 0.3)
    W[:, 0] += 1e-3
    Jk, Wk = _top(J, W, 4)
    assert Wk.shape == (500, 4) and (Wk >= 0).all()
    assert np.abs(Wk.astype(np.float32).sum(1, dtype=np.float32) - 1).max() <= 2e-7
    for row in range(50):  # the kept joints are the largest merged ones
        merged = Counter()
        for j, w in zip(J[row], W[row], strict=True):
            merged[j] += w
        top = sorted(merged.values(), reverse=True)[:4]
        assert np.allclose(
            sorted(Wk[row][Wk[row] > 0] * sum(top), reverse=True), [t for t in top if t > 1e-6]
        )


def _torus(center, R=0.022, r=0.002, n=16, m=4):
    """A thin ring (glasses rim) facing +Z around ``center``: (V, F)."""
    u, v = np.meshgrid(
        np.linspace(0, 2 * np.pi, n, endpoint=False), np.linspace(0, 2 * np.pi, m, endpoint=False)
    )
    x = (R + r * np.cos(v)) * np.cos(u)
    y = (R + r * np.cos(v)) * np.sin(u)
    z = r * np.sin(v)
    V = np.c_[x.ravel(), y.ravel(), z.ravel()] + center
    idx = np.arange(n * m).reshape(m, n)
    F = []
    for a in range(m):
        for b in range(n):
            p, q, s_, t = idx[a, b], idx[a, (b + 1) % n], idx[(a + 1) % m, b], idx[(a + 1) % m, (b + 1) % n]
            F += [[p, q, t], [p, t, s_]]
    return V, np.array(F)


def _add_glasses(s: Scene, name: str, parented: bool) -> int:
    """Glasses 2 cm in front of RPM's eyes: skinned wholly to Head, or a node below the Head bone."""
    W = s.world_matrices()
    idx = {n.get("name"): i for i, n in enumerate(s.nodes)}
    parts = [_torus(W[idx[e]][:3, 3] + [0, 0, 0.02]) for e in ("LeftEye", "RightEye")]
    V = np.concatenate([parts[0][0], parts[1][0]]).astype(np.float32)
    F = np.concatenate([parts[0][1], parts[1][1] + len(parts[0][0])]).astype(np.uint16)
    attrs = {}
    node = {"name": name}
    head = idx["Head"]
    if parented:
        V = (np.c_[V, np.ones(len(V))] @ np.linalg.inv(W[head]).T)[:, :3].astype(np.float32)
    else:
        skin = s.doc["skins"][0]
        slot = skin["joints"].index(head)
        B = s.accessor(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)[slot]
        S = W[head] @ B
        V = (np.c_[V, np.ones(len(V))] @ np.linalg.inv(S).T)[:, :3].astype(np.float32)
        J = np.zeros((len(V), 4), np.uint8)
        J[:, 0] = slot
        Wt = np.zeros((len(V), 4), np.float32)
        Wt[:, 0] = 1
        attrs = {"JOINTS_0": s.add_accessor(J), "WEIGHTS_0": s.add_accessor(Wt)}
        node["skin"] = 0
    attrs["POSITION"] = s.add_accessor(V, min_max=True)
    s.doc["meshes"].append(
        {"name": name, "primitives": [{"attributes": attrs, "indices": s.add_accessor(F.ravel())}]}
    )
    node["mesh"] = len(s.doc["meshes"]) - 1
    return s.add_node(node, parent=head if parented else None)


@pytest.mark.parametrize("parented", [False, True])
def test_glasses_stay_rigid_and_the_beard_follows_the_skin(tmp_path, parented):
    from facebones.formats.gltf import scene_glb

    s = read_scene(corpus_file(CHARACTERS["rpm"]))
    g = _add_glasses(s, "Glasses", parented)
    src = tmp_path / "with_glasses.glb"
    src.write_bytes(scene_glb(s))
    r = facebones.rig(src)
    roles = {p["name"]: p["role"] for p in r.report()["character"]["parts"]}
    assert roles.get("Wolf3D_Beard") == "skin accessory" and roles.get("Wolf3D_Hair") == "rigid accessory"
    if not parented:
        assert roles["Glasses"] == "rigid accessory"
    b = r.scene
    rest = b.skinned_positions(g, b.world_matrices())[0]
    beard = next(i for i, n in enumerate(b.nodes) if n.get("name") == "Wolf3D_Beard")
    beard_rest = b.skinned_positions(beard, b.world_matrices())[0]
    head_size = float(np.ptp(np.concatenate([p["V"] for p in r.head.pieces]), 0).max())
    names = [an["name"] for an in b.doc["animations"]]
    beard_moved = 0.0
    for clip in (*EMOTIONS, "jaw_open", "blink", "showcase"):
        ai = names.index(clip)
        times = np.unique(
            np.concatenate([b.accessor(sm["input"]) for sm in b.doc["animations"][ai]["samplers"]])
        )
        for t in times[:: max(1, len(times) // 6)]:
            W = b.world_matrices(b.animation_pose(ai, float(t)))
            X = b.skinned_positions(g, W)[0]
            # the best rigid fit of the glasses' pose (Kabsch): no vertex farther than 1 % of the head
            A, Bc = rest - rest.mean(0), X - X.mean(0)
            U, _, Vt = np.linalg.svd(A.T @ Bc)
            D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
            fit = A @ (U @ D @ Vt) + X.mean(0)
            assert np.linalg.norm(fit - X, axis=1).max() <= 0.01 * head_size, (clip, t)
            beard_moved = max(
                beard_moved, np.linalg.norm(b.skinned_positions(beard, W)[0] - beard_rest, axis=1).max()
            )
    assert beard_moved > 0.01 * head_size  # the beard moves with the jaw and lips


def test_arkit_on_characters_never_overwrites_the_artists_shapes(tmp_path):
    from facebones.arkit import ARKIT_NAMES

    rpm = facebones.rig(corpus_file(CHARACTERS["rpm"]), arkit=True)
    ark = rpm.report()["character"]["arkit"]
    assert sorted(ark["kept"]) == sorted(ARKIT_NAMES) and ark["added"] == []  # RPM has all 52: kept
    a = read_scene(corpus_file(CHARACTERS["rpm"]))
    for ma, mb in zip(a.doc["meshes"], rpm.scene.doc["meshes"], strict=True):  # no target added or changed
        assert ma.get("extras") == mb.get("extras") and ma.get("weights") == mb.get("weights")
        assert [p.get("targets") for p in ma["primitives"]] == [p.get("targets") for p in mb["primitives"]]
    robot = facebones.rig(corpus_file(CHARACTERS["robot"]), arkit=True)
    out = robot.save(tmp_path / "robot.glb")
    b = read_scene(out)
    head = next(m for m in b.doc["meshes"] if m.get("name") == "Head")
    names = head["extras"]["targetNames"]
    assert names[:3] == ["Angry", "Surprised", "Sad"] and sorted(names[3:]) == sorted(ARKIT_NAMES)
    assert all(len(p["targets"]) == len(names) for p in head["primitives"])
    jaw = b.accessor(head["primitives"][0]["targets"][names.index("jawOpen")]["POSITION"])
    blink = np.abs(
        b.accessor(head["primitives"][1]["targets"][names.index("eyeBlinkLeft")]["POSITION"])
    ).max()
    assert np.abs(jaw).max() > 0 or blink > 0  # the baked shapes move the head
    # the artist's morph animations: same keys, the first three weights as they were, zeros after
    src = read_scene(corpus_file(CHARACTERS["robot"]))
    for an_a, an_b in zip(src.doc["animations"], b.doc["animations"], strict=False):
        for ch_a, ch_b in zip(an_a["channels"], an_b["channels"], strict=True):
            if ch_a["target"]["path"] != "weights":
                continue
            va = src.accessor(an_a["samplers"][ch_a["sampler"]]["output"]).reshape(-1, 3)
            vb = b.accessor(an_b["samplers"][ch_b["sampler"]]["output"]).reshape(-1, len(names))
            assert np.array_equal(vb[:, :3], va) and not vb[:, 3:].any()


@pytest.mark.parametrize(
    "name",
    [
        "Head",
        "mixamorig:Head",
        "mixamorig1:Head",
        "Bip01 Head",
        "Bip001 Head",
        "J_Bip_C_Head",
        "DEF-head",
        "CC_Base_Head",
        "Head_M",
        "head_jnt",
    ],
)
def test_head_bone_names_of_the_usual_conventions(name):
    from facebones.character import HEAD_NAMES, _norm

    assert _norm(name) in HEAD_NAMES


def test_mixamo_and_vrm_heads(tmp_path):
    """RPM renamed the Mixamo way (every joint ``mixamorig:…``) and with its head named nothing useful
    but given by a VRM humanoid extension: found either way, rigged, names kept."""
    from facebones.formats.gltf import scene_glb

    s = read_scene(corpus_file(CHARACTERS["rpm"]))
    joints = set(s.doc["skins"][0]["joints"])
    for j in joints:
        s.nodes[j]["name"] = "mixamorig:" + s.nodes[j]["name"]
    mix = tmp_path / "mixamo.glb"
    mix.write_bytes(scene_glb(s))
    r = facebones.rig(mix, clips=False)
    assert r.report()["character"]["head_bone"] == "mixamorig:Head"
    assert set(r.report()["character"]["reused_bones"]) <= {"mixamorig:LeftEye", "mixamorig:RightEye"}
    head = next(i for i, n in enumerate(s.nodes) if n.get("name") == "mixamorig:Head")
    s.nodes[head]["name"] = "bone_17"
    s.doc["extensions"] = {"VRM": {"humanoid": {"humanBones": [{"bone": "head", "node": head}]}}}
    s.doc["extensionsUsed"] = ["VRM"]
    vrm = tmp_path / "avatar.vrm"
    vrm.write_bytes(scene_glb(s))
    r = facebones.rig(vrm, clips=False)
    ch = r.report()["character"]
    assert ch["found_by"] == "vrm" and ch["head_bone"] == "bone_17"
    out = r.save(tmp_path / "avatar_rig.glb")
    assert read_scene(out).doc["extensions"] == s.doc["extensions"]  # VRM's extension kept verbatim


def test_a_skeleton_without_a_head_is_one_line(tmp_path):
    """A prop skinned to one joint: the 'head' found by shape carries the whole figure: refused."""
    from facebones.formats.gltf import scene_glb

    s = read_scene(corpus_file(CHARACTERS["rpm"]))
    for n in s.nodes:
        n["name"] = "bone"
    src = tmp_path / "anon.glb"
    src.write_bytes(scene_glb(s))
    rc, text = run_forked(["rig", str(src), "-o", str(tmp_path / "o.glb"), "--head-bone", "bone"])
    assert rc == 2 and text.count("\n") == 1 and "--head-bone" in text, text


def test_fbx_character_in(tmp_path):
    """An FBX character through Blender: its armature found, the Rocketbox's own facial bones kept."""
    from conftest import REPO

    require((REPO / ".venv-blender" / "bin" / "python").exists(), "Blender: run scripts/setup_blender.sh")
    src = corpus_file("rocketbox-female-adult-01/rocketbox_Female_Adult_01_facial.fbx")
    rep = tmp_path / "r.json"
    rc, text = run_forked(["rig", str(src), "-o", str(tmp_path / "o.glb"), "--report", str(rep), "--quiet"])
    assert rc == 0, text
    ch = json.loads(rep.read_text())["character"]
    assert ch["head_bone"] == "Bip01 Head" and ch["face_rig"] == "driven"
    assert ch["kept"]["morph_targets"] == 175
    out = read_scene(tmp_path / "o.glb")
    names = {n.get("name") for n in out.nodes}
    assert {"Bip01 Head", "Bip01 MJaw", "Bip01 LEye"} <= names and out.doc["animations"]


def test_a_static_whole_figure_gets_its_head_rigged_and_its_body_on_one_bone(tmp_path):
    """RPM as a plain OBJ (no skeleton): the head is found on the figure and rigged; every other vertex
    rides the body bone; the emotions move the head and no body vertex."""
    import trimesh

    from facebones.gltf_read import read_glb
    from facebones.io import load_mesh
    from facebones.render import pose_at

    m = load_mesh(corpus_file(CHARACTERS["rpm"]))
    obj = tmp_path / "figure.obj"
    trimesh.Trimesh(m.V, m.F, process=False).export(obj)
    r = facebones.rig(obj)
    fig = r.report()["figure"]
    assert fig["vertices"] == len(m.V) and 0.1 * len(m.V) < fig["head_vertices"] < 0.5 * len(m.V)
    assert np.asarray(fig["up"]) @ [0, 1, 0] > 0.95
    glb = read_glb(r.save(tmp_path / "figure.glb").read_bytes())
    assert glb["joint_names"][0] == "body" and len(glb["V"]) == len(m.V)
    head = np.zeros(len(m.V), bool)
    head[r.head_rows] = True
    assert (m.V[head, 1].min() > 1.4) and (m.V[~head, 1].min() < 0.1)  # the head up top, the feet below
    rest = pose_at(glb, None, 0.0)
    size = float(np.ptp(rest, 0).max())
    for emo in EMOTIONS:
        d = np.linalg.norm(pose_at(glb, emo, 0.4) - rest, axis=1)
        assert d[~head].max() <= BODY_STILL * size and d[head].max() > 1e-3 * size, emo


def test_two_skins_on_the_head_are_one_line():
    """The head skinned by two skins (EyeLeft on a copy of the skin): refused, naming --head-bone."""
    s = read_scene(corpus_file(CHARACTERS["rpm"]))
    s.doc["skins"].append(dict(s.doc["skins"][0]))
    eye = next(i for i, n in enumerate(s.nodes) if n.get("name") == "EyeLeft")
    s.nodes[eye]["skin"] = 1
    with pytest.raises(FacebonesError, match="2 skins") as ei:
        find_head(s)
    assert "--head-bone" in str(ei.value) and "\n" not in str(ei.value)
