"""ARKit shapes (issue 11): poses from the registered template, morph targets, retarget."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import corpus_file

from facebones.arkit import ARKIT_NAMES, ArkitPoses, arkit_morphs, arkit_name, arkit_poses, load_template
from facebones.expressions import pose_displacement
from facebones.kinematics import rest_offsets

CLI = [sys.executable, "-m", "facebones.cli"]
MOVE = 1e-3  # a shape "moves" a vertex by more than this share of the head size
STILL_SHARE = 0.02  # a far region moves less than this share of the shape's largest motion (as the AUs)


def _cli(*args, cwd=None):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def mask_rig():
    import facebones

    return facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), arkit=True)


@pytest.fixture(scope="module")
def ict_arkit(ict_rig):
    return ict_rig, arkit_poses(ict_rig)


@pytest.fixture(scope="module")
def ict_glb(tmp_path_factory):
    d = tmp_path_factory.mktemp("arkit")
    out = d / "ict.glb"
    p = _cli("rig", corpus_file("ict-facekit/generic_neutral_mesh.obj"), "-o", out, "--arkit", "--quiet")
    assert p.returncode == 0, p.stderr
    return out


def test_names_are_apples_52():
    assert len(ARKIT_NAMES) == 52 and len(set(ARKIT_NAMES)) == 52
    assert arkit_name("EyeBlinkLeft") == "eyeBlinkLeft" and arkit_name("mouthSmile_R") == "mouthSmileRight"
    assert arkit_name("HeadYaw") is None and arkit_name("browInnerUp_L") is None


def test_template_is_consistent():
    t = load_template()
    n = len(t["P"])
    assert t["D"].shape == (52, n, 3) and t["lower"].shape == (n,) and t["named"].shape == (12, 3)
    assert np.abs(t["D"][ARKIT_NAMES.index("tongueOut")]).max() == 0  # ICT has no tongue shape
    jaw = t["jaw"]
    moving = {ARKIT_NAMES[k] for k in np.flatnonzero(np.abs(jaw).sum(1) > 0)}
    assert moving == {"jawOpen", "jawForward", "jawLeft", "jawRight"}  # only these move the lower teeth
    assert jaw[ARKIT_NAMES.index("jawOpen"), 0] > 0.2  # opens (about the width axis, + turns the front down)


def test_zero_weights_are_the_rest_pose(ict_arkit):
    r, poses = ict_arkit
    rest = rest_offsets(r.joint_positions, r.skeleton.parents)
    q, t = poses.compose(np.zeros((3, 52)), rest)
    assert np.array_equal(t, np.broadcast_to(rest, t.shape))
    np.testing.assert_allclose(q, np.tile([0, 0, 0, 1.0], q.shape[:-1] + (1,)), atol=0)


def test_each_shape_moves_its_region_only(ict_arkit):
    r, poses = ict_arkit
    M = dict(arkit_morphs(r, poses))
    P = r.frame.to_frame(r.V)
    f = r.face.features
    size = r.frame.size
    lower = P[:, 1] < f.y_mouth - 0.5 * (f.y_eye - f.y_mouth)  # well below the mouth: chin
    upper = P[:, 1] > f.y_eye + 1.2 * f.ex  # the forehead, above the brows
    d = {n: np.linalg.norm(D, axis=1) / size for n, D in M.items()}
    for brow in ("browInnerUp", "browDownLeft", "browOuterUpRight"):
        assert d[brow][upper].max() > MOVE and d[brow][lower].max() < STILL_SHARE * d[brow].max(), brow
    for mouth in ("jawOpen", "mouthSmileLeft", "mouthFunnel", "mouthRollLower"):
        assert d[mouth][lower].max() > MOVE and d[mouth][upper].max() < STILL_SHARE * d[mouth].max(), mouth
    # a sided shape moves its own side most
    for name, sgn in (
        ("mouthSmileLeft", 1),
        ("mouthSmileRight", -1),
        ("browDownLeft", 1),
        ("eyeBlinkRight", -1),
    ):
        own = (np.sign(P[:, 0]) == sgn) & (np.abs(P[:, 0]) > 0.2 * f.ex)
        other = (np.sign(P[:, 0]) == -sgn) & (np.abs(P[:, 0]) > 0.2 * f.ex)
        assert (d[name][own] ** 2).sum() > 20 * (d[name][other] ** 2).sum(), name
    assert d["tongueOut"].max() == 0 and "tongueOut" in poses.noop


def test_blink_closes_only_its_own_lids(ict_arkit):
    r, poses = ict_arkit
    names = r.skeleton.names
    k = ARKIT_NAMES.index("eyeBlinkLeft")
    turned = {names[j] for j in np.flatnonzero(np.linalg.norm(poses.rotvec[k], axis=1) > 1e-6)}
    assert {"lid_upper_L", "lid_lower_L"} <= turned and not any(n.endswith("_R") for n in turned)
    # the upper lid turns the way blink (AU45) closes it: about the head's x axis, front downward
    rv = poses.rotvec[k, names.index("lid_upper_L")]
    assert rv @ r.frame.R[0] > 0.1


def test_eye_looks_turn_the_eye_bones(ict_arkit):
    r, poses = ict_arkit
    names, R = r.skeleton.names, r.frame.R
    up = poses.rotvec[ARKIT_NAMES.index("eyeLookUpLeft"), names.index("eye_L")]
    assert up @ R[0] < -0.3  # the front turns up
    out_l = poses.rotvec[ARKIT_NAMES.index("eyeLookOutLeft"), names.index("eye_L")]
    out_r = poses.rotvec[ARKIT_NAMES.index("eyeLookOutRight"), names.index("eye_R")]
    assert out_l @ R[1] > 0.3 and out_r @ R[1] < -0.3  # outward: toward each eye's own side


def test_left_and_right_shapes_mirror_on_a_symmetric_head(ict_arkit):
    """ICT is nearly mirror-symmetric: a Left shape mirrored is close to its Right shape."""
    r, poses = ict_arkit
    from scipy.spatial import cKDTree

    M = dict(arkit_morphs(r, poses))
    P = r.frame.to_frame(r.V)
    S = np.array([-1.0, 1.0, 1.0])
    mirror = cKDTree(P).query(P * S)[1]
    for stem in ("mouthSmile", "browDown", "cheekSquint", "noseSneer", "eyeBlink"):
        L = (M[stem + "Left"] @ r.frame.R.T)[mirror] * S
        Rt = M[stem + "Right"] @ r.frame.R.T
        c = float((L * Rt).sum() / (np.linalg.norm(L) * np.linalg.norm(Rt)))
        assert c > 0.9, (stem, c)


def test_rotated_and_scaled_head_gives_rotated_morphs(mask_rig):
    """The mask turned and scaled to metres: each shape's morph turns and scales with it."""
    from scipy.spatial.transform import Rotation

    import facebones

    m = facebones.load_mesh(corpus_file("mediapipe-canonical/canonical_face_model.obj"))
    rot = Rotation.from_euler("xyz", [35, -60, 20], degrees=True)
    r2 = facebones.rig((rot.apply(m.V) * 0.01, m.parts), arkit=True)
    # the poses themselves (the limits' boxes lie along the joints' local axes, which turn with the
    # input, so clamped mixes are not compared here)
    A, B = dict(arkit_morphs(mask_rig, mask_rig.arkit)), dict(arkit_morphs(r2, r2.arkit))
    cs = []
    for n in ARKIT_NAMES:
        a, b = rot.apply(A[n]) * 0.01, B[n]
        if np.linalg.norm(a) == 0:
            assert np.linalg.norm(b) == 0, n
            continue
        cs.append(float((a * b).sum() / (np.linalg.norm(a) * np.linalg.norm(b))))
    assert np.mean(cs) > 0.95 and min(cs) > 0.8, (np.mean(cs), min(cs))


def test_poses_json_round_trip(ict_arkit):
    r, poses = ict_arkit
    back = ArkitPoses.from_json(json.loads(json.dumps(poses.to_json(r.joint_names))), r.joint_names)
    np.testing.assert_allclose(back.rotvec, poses.rotvec, atol=1e-7)
    np.testing.assert_allclose(back.offset, poses.offset, atol=1e-7)
    assert back.noop == poses.noop


def test_arkit_glb_has_named_morphs_and_poses(ict_glb, ict_rig):
    import facebones
    from facebones.export import split_glb
    from facebones.validate import validate_glb

    doc, _ = split_glb(ict_glb.read_bytes())
    assert doc["meshes"][0]["extras"]["targetNames"] == list(ARKIT_NAMES)
    assert all(len(p["targets"]) == 52 for p in doc["meshes"][0]["primitives"])
    rep = validate_glb(ict_glb)["issues"]
    assert rep["numErrors"] == 0 and rep["numWarnings"] == 0
    rf = facebones.read_rig(ict_glb)
    assert [n for n, _ in rf.morphs] == list(ARKIT_NAMES) and rf.arkit is not None
    # the baked jawOpen morph is the skinned jawOpen pose of the stored bone poses
    from facebones.gltf_read import read_glb
    from facebones.limits import clamp

    rest = rest_offsets(rf.joint_positions, rf.joint_parents)
    q, t = rf.arkit.compose(np.eye(52)[ARKIT_NAMES.index("jawOpen")], rest)
    lim = read_glb(ict_glb.read_bytes())["limits"]
    q, t = clamp(q, t, [lim.get(n) for n in rf.joint_names])  # as a replayed capture is
    D = dict(rf.morphs)["jawOpen"]
    vm = np.asarray(doc["meshes"][0]["extras"]["facebones_vertex_map"])
    Dp = pose_displacement(ict_rig, q, t)[vm]
    assert np.abs(D - Dp).max() < 1e-5 * ict_rig.frame.size


def _csv(path, rows, extra=()):
    cols = ["Timecode", "BlendShapeCount", *(c for c, _ in rows[0]), *extra]
    lines = [",".join(cols)]
    for i, row in enumerate(rows):
        s, f = divmod(i, 60)
        vals = [f"10:00:{s:02d}:{f:02d}.000", "61", *(f"{v:.6f}" for _, v in row), *("0.5" for _ in extra)]
        lines.append(",".join(vals))
    path.write_text("\n".join(lines) + "\n")


def _clip(glb_path, name):
    import facebones

    return facebones.read_rig(glb_path).clips[name]


def test_retarget_zero_capture_is_rest_and_jaw_open_is_the_baked_pose(ict_glb, ict_rig, tmp_path):
    import facebones

    rf = facebones.read_rig(ict_glb)
    rest = rest_offsets(rf.joint_positions, rf.joint_parents)
    cols = [n[0].upper() + n[1:] for n in ARKIT_NAMES]
    _csv(tmp_path / "zero.csv", [[(c, 0.0) for c in cols]] * 5)
    out = tmp_path / "z.glb"
    p = _cli("retarget", ict_glb, tmp_path / "zero.csv", "-o", out, "--quiet")
    assert p.returncode == 0, p.stderr
    c = _clip(out, "zero")
    np.testing.assert_allclose(
        c.translations, np.broadcast_to(rest[c.joints], c.translations.shape), atol=1e-6
    )
    np.testing.assert_allclose(np.abs(c.rotations[..., 3]), 1.0, atol=1e-7)
    # only jawOpen = 1: every frame is the baked jawOpen pose
    _csv(tmp_path / "jaw.csv", [[("JawOpen", 1.0)]] * 3, extra=("Whatever",))
    p = _cli(
        "retarget", ict_glb, tmp_path / "jaw.csv", "-o", out, "--clip", "jaw", "--report", tmp_path / "r.json"
    )
    assert p.returncode == 0, p.stderr
    assert "Whatever" in p.stderr  # unknown columns: one warning listing them
    assert json.loads((tmp_path / "r.json").read_text())["shapes"] == ["jawOpen"]
    c = _clip(out, "jaw")
    rot = np.tile([0, 0, 0, 1.0], (len(rest), 1))
    tr = rest.copy()
    rot[c.joints], tr[c.joints] = c.rotations[1], c.translations[1]
    D = pose_displacement(ict_rig, rot, tr)
    baked = dict(facebones.read_rig(out).morphs)["jawOpen"]
    vm = np.asarray(json.loads(out.read_bytes()[20 : 20 + int.from_bytes(out.read_bytes()[12:16], "little")])
                    ["meshes"][0]["extras"]["facebones_vertex_map"])  # fmt: skip
    assert np.abs(D[vm] - baked).max() < 1e-4 * ict_rig.frame.size
    # the rest of the file is kept: every clip, the morphs, the materials
    before, after = facebones.read_rig(ict_glb), facebones.read_rig(out)
    assert set(before.clips) | {"jaw"} == set(after.clips) and len(after.morphs) == 52


def test_retarget_head_rotation_drives_neck_and_head(ict_glb, tmp_path):
    rows = [[("JawOpen", 0.0), ("HeadYaw", 0.4 * i), ("HeadPitch", 0.0), ("HeadRoll", 0.0)] for i in range(3)]
    _csv(tmp_path / "h.csv", rows)
    out = tmp_path / "h.glb"
    assert _cli("retarget", ict_glb, tmp_path / "h.csv", "-o", out, "--quiet").returncode == 0
    c = _clip(out, "h")
    from scipy.spatial.transform import Rotation

    import facebones

    rf = facebones.read_rig(out)
    for joint in ("neck", "head"):
        j = list(c.joints).index(rf.joint_names.index(joint))
        ang = Rotation.from_quat(c.rotations[:, j]).magnitude()
        np.testing.assert_allclose(ang, [0, 0.2, 0.4], atol=1e-6)  # half of the yaw (0, 0.4, 0.8) each
        axis = Rotation.from_quat(c.rotations[2, j]).as_rotvec()
        assert abs(axis @ rf.frame[1]) / np.linalg.norm(axis) > 0.999  # about the head's up axis
    assert _cli("retarget", ict_glb, tmp_path / "h.csv", "-o", out, "--quiet", "--no-head").returncode == 0
    c = _clip(out, "h")
    assert rf.joint_names.index("neck") not in c.joints


def test_retarget_errors_are_one_line(ict_glb, tmp_path):
    (tmp_path / "none.csv").write_text("Timecode,Foo,Bar\n10:00:00:00.000,1,2\n10:00:00:01.000,1,2\n")
    bad = tmp_path / "bad.csv"
    bad.write_text("Timecode,BlendShapeCount,JawOpen\n10:00:00:00.000,61,0.1\n10:00:00:01.000,61,oops\n")
    plain = tmp_path / "plain.glb"
    assert _cli("rig", corpus_file("suzanne/suzanne.obj"), "-o", plain, "--quiet").returncode == 0
    cases = [
        (ict_glb, tmp_path / "none.csv", "ARKit"),
        (ict_glb, bad, "bad.csv:3"),
        (plain, bad, "--arkit"),
        (ict_glb, tmp_path / "missing.csv", "missing.csv"),
    ]
    for rig_file, cap, needle in cases:
        out = tmp_path / "o.glb"
        p = _cli("retarget", rig_file, cap, "-o", out)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], (needle, p.stderr)
        assert not out.exists()


def test_arkit_usd_has_blend_shapes(mask_rig, tmp_path):
    from conftest import require_usd

    pxr = require_usd()
    Usd, UsdSkel = pxr.Usd, pxr.UsdSkel
    out = mask_rig.save(tmp_path / "m.usda")
    stage = Usd.Stage.Open(str(out))
    shapes = [p for p in stage.Traverse() if p.IsA(UsdSkel.BlendShape)]
    names = set()
    for prim in stage.Traverse():
        api = UsdSkel.BindingAPI(prim)
        attr = api.GetBlendShapesAttr()
        if attr and attr.HasAuthoredValue():
            names |= set(attr.Get())
    assert len(shapes) == 52 and names == set(ARKIT_NAMES)


def test_docstring_examples_run():
    import doctest
    import importlib

    for mod in (importlib.import_module("facebones.arkit"), importlib.import_module("facebones.replay")):
        res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        assert res.failed == 0 and res.attempted > 0, mod.__name__


def test_retarget_stays_inside_the_rigs_limits(ict_glb, tmp_path):
    """Every replayed frame lies inside the joints' extras.limits, even for a capture with every
    shape at 1 (what no face can do)."""
    import facebones
    from facebones.limits import violations

    cols = [n[0].upper() + n[1:] for n in ARKIT_NAMES]
    _csv(tmp_path / "all.csv", [[(c, 1.0) for c in cols]] * 3)
    out = tmp_path / "all.glb"
    assert _cli("retarget", ict_glb, tmp_path / "all.csv", "-o", out, "--quiet").returncode == 0
    rf = facebones.read_rig(out)
    from facebones.gltf_read import read_glb

    lim = read_glb(out.read_bytes())["limits"]
    assert lim is not None
    c = rf.clips["all"]
    rest = rest_offsets(rf.joint_positions, rf.joint_parents)
    for i in range(len(c.times)):
        rot = np.tile([0, 0, 0, 1.0], (len(rest), 1))
        tr = rest.copy()
        rot[c.joints], tr[c.joints] = c.rotations[i], c.translations[i]
        assert violations(rot, tr, [lim.get(n) for n in rf.joint_names], tol_rad=1e-5, tol=1e-5) == []


#: mouthPucker is orbicularis oris: the lips go forward, the chin (over the mandible, which does not
#: move) hardly follows; ICT-FaceKit's own pucker moves its chin by a sixth of its lower lip's
#: travel (1.0 mm for 6.0 mm). Half leaves room for a coarse head's skin.
CHIN_SHARE = 0.5


def test_pucker_holds_the_chin():
    """On Rocketbox, whose chin is skinned half to the lower-lip bone, the puckered lower lip does not
    carry the chin along (a translation-only fit did: 0.7 of the lip's travel)."""
    import facebones

    r = facebones.rig(corpus_file("rocketbox-female-adult-01/head.obj"), clips=False)
    D = dict(arkit_morphs(r, arkit_poses(r)))["mouthPucker"]
    V = np.asarray(r.V, float)

    def travel(key):
        near = np.argsort(np.linalg.norm(V - r.face.points[key].point, axis=1))[:5]
        return float(np.linalg.norm(D[near].mean(0)))

    assert travel("chin") < CHIN_SHARE * travel("lip_lower")
