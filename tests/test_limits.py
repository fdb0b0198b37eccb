"""Joint limits (issue 13): the schema, GLB / USD round trips, every pose inside the limits, lids that
never pass the closed margin, and the composition rule where two AUs fight."""

import json

import numpy as np
import pytest
from conftest import corpus_file, require_usd
from scipy.spatial.transform import Rotation

import facebones
from facebones import limits as L
from facebones.arkit import ARKIT_NAMES
from facebones.errors import FacebonesError
from facebones.expressions import AUS, EMOTIONS, load_recipes, pose, pose_arrays
from facebones.gltf_read import read_glb


@pytest.fixture(scope="module")
def ict():
    return facebones.rig(corpus_file("ict-facekit/generic_neutral_mesh.obj"), arkit=True)


def _random_controls(rng, with_arkit=True):
    aus = {a: float(rng.random()) for a in AUS}
    emo = {e: float(rng.random()) for e in EMOTIONS} if rng.random() < 0.5 else None
    ark = {n: float(rng.random()) for n in ARKIT_NAMES} if with_arkit and rng.random() < 0.5 else None
    return aus, emo, ark


def test_schema(ict):
    lim = ict.limits
    assert list(lim) == ict.joint_names
    assert L.validate(lim, ict.joint_names) == lim
    for name, e in lim.items():
        assert set(e) == {"rotation", "translation"}
        if e["rotation"] is not None:
            r = e["rotation"]
            assert r["unit"] == "rad" and r["order"] == "XYZ"
            assert np.all(np.asarray(r["min"]) <= r["max"]), name
        if e["translation"] is not None:
            assert np.all(np.asarray(e["translation"]["min"]) <= e["translation"]["max"]), name
    # anatomy: the jaw opens 0..30° about the hinge (ICT's frame is the file's), nothing the other way
    jaw = lim["jaw"]["rotation"]
    assert jaw["max"][0] == pytest.approx(np.radians(30.0)) and jaw["min"][0] == pytest.approx(0, abs=0.01)
    assert lim["neck"]["translation"] is None and lim["neck"]["rotation"] is not None
    assert lim["eye_L"]["rotation"]["cone"] == pytest.approx(np.radians(np.hypot(30, 30)))
    # facial bones translate only in the rig's own controls; the ARKit poses turn them too
    # (facebones.arkit.bone_fit), and the rest pose is inside those boxes
    fac = [n for n in ict.joint_names if n.startswith("face_")]
    box = {n: np.asarray([lim[n]["rotation"]["min"], lim[n]["rotation"]["max"]]) for n in fac}
    assert fac and all((b[0] <= 0).all() and (b[1] >= 0).all() for b in box.values())
    plain = facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), clips=False).limits
    fac = [n for n in plain if n.startswith("face_")]
    assert fac and all(plain[n]["rotation"]["min"] == plain[n]["rotation"]["max"] == [0, 0, 0] for n in fac)
    with pytest.raises(FacebonesError, match="min exceeds max"):
        L.validate({"jaw": {"rotation": {"min": [1, 0, 0], "max": [0, 0, 0]}}}, ict.joint_names)
    with pytest.raises(FacebonesError, match="unknown joint"):
        L.validate({"nose": None}, ict.joint_names)


def test_glb_round_trip_and_byte_identity(ict, tmp_path):
    data = ict.to_glb()
    back = read_glb(data)["limits"]
    assert back == json.loads(json.dumps(ict.limits))
    doc = json.loads(data[20 : 20 + int.from_bytes(data[12:16], "little")])
    neck = next(n for n in doc["nodes"] if n.get("name") == "neck")
    assert neck["extras"]["limits"]["translation"] is None  # JSON null kept (pygltflib would drop it)
    # no limits given: the file is byte for byte what it was without them
    from facebones.export import build_glb

    args = (
        ict.V,
        ict.parts,
        ict.joint_names,
        ict.joint_parents,
        ict.joint_positions,
        ict.joints,
        ict.weights,
    )
    plain = build_glb(*args, ict.clips[:2])
    assert build_glb(*args, ict.clips[:2], limits=None) == plain == build_glb(*args, ict.clips[:2], limits={})
    assert b'"limits"' not in plain and read_glb(plain)["limits"] is None
    with_lim = build_glb(*args, ict.clips[:2], limits=ict.limits)
    assert read_glb(with_lim)["limits"] == back
    with pytest.raises(FacebonesError, match="lacks"):
        build_glb(*args, limits={"nose": None})


def test_usd_round_trip(ict, tmp_path):
    require_usd()
    from facebones.usd import read_usd

    out = ict.save(tmp_path / "rig.usda")
    text = out.read_text()
    assert "custom double3[] facebones:limits:rotationMin" in text
    u = read_usd(out)
    assert {n: u["limits"][n] for n in ict.joint_names} == json.loads(json.dumps(ict.limits))


def test_every_pose_of_random_controls_lies_within_limits(ict):
    rng = np.random.default_rng(13)
    lim = ict.limits
    mixes = [({a: 1.0 for a in AUS}, {e: 1.0 for e in EMOTIONS}, {n: 1.0 for n in ARKIT_NAMES})]
    mixes += [({a: 1.0 for a in AUS}, None, None), ({}, None, {n: 1.0 for n in ARKIT_NAMES})]
    mixes += [_random_controls(rng) for _ in range(60)]
    clamped = 0
    for aus, emo, ark in mixes:
        rot, tr = pose(ict, aus=aus, emotions=emo, arkit=ark)
        assert L.violations(rot, tr, lim, tol_rad=1e-9, tol=1e-9) == [], (aus, emo, ark)
        raw = pose_arrays(ict, aus)
        clamped += bool(L.violations(raw[0], raw[1], lim, tol_rad=1e-9, tol=1e-9))
    assert clamped > 0  # the limits are not vacuous: raw mixes leave them


def test_single_controls_are_not_clamped(ict):
    """Every shipped single-control pose (each AU, each emotion at 1) lies inside the limits already,
    so the clips are what they were before limits existed."""
    recipes = load_recipes()["emotions"]
    specs = [{a: 1.0} for a in AUS] + [
        {a: min(float(i), 1.0) for a, i in recipes[e]["aus"].items()} for e in EMOTIONS
    ]
    for s in specs:
        raw = pose_arrays(ict, s)
        rot, tr = pose(ict, aus=s)
        assert np.array_equal(tr, raw[1]) and np.array_equal(rot, raw[0]), s


def _lid_angle(rig, rot, name):
    rv = Rotation.from_quat(rot[rig.joint_names.index(name)]).as_rotvec()
    return float(rv @ rig.frame.R[0])


def test_lids_never_pass_the_closed_margin(ict):
    lids = ict.landmarks["lids"]
    rng = np.random.default_rng(45)
    mixes = [{"45": 1.0, "7": 1.0, "6": 1.0}, {a: 1.0 for a in AUS}]
    mixes += [{a: float(rng.random()) for a in AUS} for _ in range(40)]
    ark = {"eyeBlinkLeft": 1.0, "eyeBlinkRight": 1.0, "eyeSquintLeft": 1.0, "eyeLookDownLeft": 1.0}
    for aus in mixes:
        for arkit in (None, ark):
            rot, _ = pose(ict, aus=aus, arkit=arkit)
            for side, g in lids.items():
                up = _lid_angle(ict, rot, f"lid_upper_{side}")
                lo = _lid_angle(ict, rot, f"lid_lower_{side}")
                assert up <= np.radians(g["upper_close_deg"]) + 1e-9, (aus, arkit, side)
                assert lo >= np.radians(g["lower_close_deg"]) - 1e-9, (aus, arkit, side)
    # the blink plus the lid tightener used to turn both lids through each other; now they meet
    raw, _ = pose_arrays(ict, {"45": 1.0, "7": 1.0})
    rot, _ = pose(ict, aus={"45": 1.0, "7": 1.0})
    close = np.radians(lids["L"]["upper_close_deg"])
    assert _lid_angle(ict, raw, "lid_upper_L") > close + 1e-3
    assert _lid_angle(ict, rot, "lid_upper_L") == pytest.approx(close, abs=1e-9)
    assert _lid_angle(ict, rot, "lid_lower_L") == pytest.approx(
        np.radians(lids["L"]["lower_close_deg"]), abs=1e-9
    )


def test_composition_where_two_aus_fight(ict):
    """AU12 (lip corner puller, up and back) against AU15 (depressor, down): the fields add linearly
    (rule 3 of expressions.pose), then the limits clamp (rule 4): the corner goes up by less than in
    AU12 alone, the result does not depend on the order, and equals clamp(AU12 + AU15 composed)."""
    sk, R = ict.skeleton, ict.frame.R
    rest = pose_arrays(ict, {})[1]
    up = lambda tr: (tr - rest) @ R[1]  # noqa: E731  head-frame vertical offset per joint
    a12, a15, both = (pose(ict, aus=s)[1] for s in ({"12": 1.0}, {"15": 1.0}, {"12": 1.0, "15": 1.0}))
    corner = int(np.argmax(up(a12) * sk.facial))  # the bone AU12 lifts most
    assert up(a12)[corner] > 0 > up(a15)[corner]
    assert up(a15)[corner] < up(both)[corner] < up(a12)[corner]
    rev = pose(ict, aus={"15": 1.0, "12": 1.0})
    assert np.array_equal(rev[1], both) and np.array_equal(rev[0], pose(ict, aus={"12": 1.0, "15": 1.0})[0])
    raw = pose_arrays(ict, {"12": 1.0, "15": 1.0})
    c = L.clamp(*raw, ict.limits)
    assert np.array_equal(c[1], both)
    # synergists (AU12 + AU20 both pull the corner out) are clamped to the furthest single reach + margin
    syn = pose(ict, aus={"12": 1.0, "20": 1.0})
    assert L.check(*syn, ict.limits)


def test_clamp():
    lim = [
        {
            "rotation": {"min": [0, -0.1, -0.1], "max": [0.5, 0.1, 0.1], "unit": "rad", "order": "XYZ"},
            "translation": {"min": [-1, -1, -1], "max": [1, 1, 1]},
        },
        {
            "rotation": {"min": [-1, -1, -1], "max": [1, 1, 1], "unit": "rad", "order": "XYZ", "cone": 0.3},
            "translation": None,
        },
        None,
    ]
    rot = Rotation.from_euler("xyz", [[0.2, 0.05, 0.0], [0.4, 0.4, 0.0], [2.0, 0, 0]]).as_quat()
    tr = np.array([[0.5, 0.0, 0.0], [5.0, 0, 0], [9.0, 9, 9]])
    r2, t2 = L.clamp(rot, tr, lim)
    assert np.array_equal(r2[0], rot[0]) and np.array_equal(t2[0], tr[0])  # inside: bit for bit
    assert np.array_equal(r2[2], rot[2]) and np.array_equal(t2[1:], tr[1:])  # no limit: untouched
    assert np.linalg.norm(Rotation.from_quat(r2[1]).as_rotvec()) == pytest.approx(0.3)  # the cone
    r3, t3 = L.clamp(Rotation.from_euler("xyz", [[0.9, 0.0, -0.5]] * 3).as_quat(), tr * 3, lim)
    np.testing.assert_allclose(Rotation.from_quat(r3[0]).as_euler("xyz"), [0.5, 0.0, -0.1], atol=1e-12)
    np.testing.assert_allclose(t3[0], [1.0, 0.0, 0.0])
    assert L.check(r3, t3, lim) and not L.check(rot, tr * 3, lim)
    assert L.violations(rot, tr * 3, lim) == [0, 1]
    # the USD array form round-trips
    names = ["a", "b", "c"]
    assert L.from_usd_arrays(L.usd_arrays(lim, names), names) == dict(
        zip(names, [lim[0], lim[1], {"rotation": None, "translation": None}], strict=True)
    )


def test_fold_check_leaves_out_the_mouth_interior_only(monkeypatch):
    """Rocketbox's mouth interior is welded to the face: its triangles (no corner on the face stage's
    outer skin, opening onto the slit) are fold zones, nothing else is added, and a control's fold cap
    can only widen (fewer triangles judged); some control (on Rocketbox or RPM) was capped by the
    interior alone."""
    from facebones.kinematics import rest_offsets

    r = facebones.rig(corpus_file("rocketbox-female-adult-01/head.obj"), visemes=True)
    vis = L.visible_skin(r)
    assert vis is not None and vis.shape == (len(r.V),) and 0 < vis.sum() < len(r.V)
    assert not (vis & (r.facial_group < 0)).any()  # the outer skin is face-mask skin
    monkeypatch.setattr(L, "VISIBLE_ONLY", False)
    F0, zone0 = L.fold_zone(r)
    monkeypatch.setattr(L, "VISIBLE_ONLY", True)
    F1, zone1 = L.fold_zone(r)
    assert np.array_equal(F0, F1) and not (zone0 & ~zone1).any()
    added = zone1 & ~zone0
    assert added.any()
    assert not vis[F1[added]].any()  # only hidden triangles join the zones
    pts = r.landmarks["points"]
    ml, mr = np.asarray(pts["mouth_L"]), np.asarray(pts["mouth_R"])
    w = np.linalg.norm(ml - mr)
    c = r.frame.to_frame(np.asarray(r.V)[F1[added]].mean(1)) - r.frame.to_frame(0.5 * (ml + mr)[None])
    assert np.all(np.abs(c[:, :2]) < [w, 0.5 * w])  # behind the mouth, not the nostrils or eye sockets
    assert np.all(c[:, 2] < 0.5 * w)  # not in front of the lips

    # Rocketbox's lips, sealed along its slit out to the corners, and its tongue, a mouth part on
    # the jaw, no longer fold its interior under any control; RPM's jaw drop (0.30 of its reach with
    # the interior judged) and lip units still do
    capped = []
    for head in (r, facebones.rig(corpus_file("rpm-template-xr/head.obj"), visemes=True)):
        rots, trs = L._control_poses(head)
        rest = rest_offsets(head.joint_positions, head.skeleton.parents)
        scales = {}
        for on in (False, True):
            monkeypatch.setattr(L, "VISIBLE_ONLY", on)
            head.__dict__.pop("_fold_check", None)
            scales[on] = L._fold_scales(head, rots, trs, rest)
        head.__dict__.pop("_fold_check", None)
        assert np.all(scales[True] >= scales[False])
        capped.append(bool(np.any(scales[True] > scales[False])))
    assert any(capped)


def _judged_flips(r, rot, tr) -> int:
    """Face-mask triangles outside the fold zones turned over by a pose (the fold cap's own test)."""
    from facebones.units import pose_displacement

    rows, Fi, V0, n0 = L._fold_check(r)
    V = V0 + pose_displacement(r, rot, tr, rows)
    n1 = np.cross(V[Fi[:, 1]] - V[Fi[:, 0]], V[Fi[:, 2]] - V[Fi[:, 0]])
    return int((np.einsum("ij,ij->i", n0, n1) < 0).sum())


@pytest.fixture(scope="module")
def rpm():
    return facebones.rig(corpus_file("rpm-template-xr/head.obj"))


def test_unit_reach_caps_a_single_unit_where_it_would_fold(rpm):
    """RPM's lip stretcher (AU20) folds lip skin before intensity 1: its reach is under 1, the posed
    unit at 1 is the unit at its reach (the joint boxes alone let it fold), and folds nothing."""
    from facebones.units import pose_displacement

    reach = L.unit_reach(rpm)
    assert set(reach) == set(AUS) and all(0.0 <= v <= 1.0 for v in reach.values())
    assert reach["20"] < 1.0
    raw = pose_arrays(rpm, {"20": 1.0})
    assert _judged_flips(rpm, *raw) > 0
    rot, tr = pose(rpm, aus={"20": 1.0})
    assert _judged_flips(rpm, rot, tr) == 0
    at_reach = pose_arrays(rpm, {"20": reach["20"]})
    d = pose_displacement(rpm, rot, tr) - pose_displacement(rpm, *at_reach)
    assert np.abs(d).max() < 1e-9 * rpm.frame.size


def test_a_mix_of_fold_free_units_is_unfolded(rpm):
    """A smile with the jaw dropped (AU12 + AU26, each fold-free at its reach) turns lip skin on RPM
    when only clamped to the boxes; the pose comes back toward rest until none turns, and stays
    inside the limits."""
    mix = {"12": 1.0, "26": 1.0}
    reach = L.unit_reach(rpm)
    capped = {k: min(v, reach[k]) for k, v in mix.items()}
    lim = L.rig_limits(rpm)
    boxed = L.clamp(*pose_arrays(rpm, capped), lim)
    assert _judged_flips(rpm, *boxed) > 0
    rot, tr = pose(rpm, aus=mix)
    assert _judged_flips(rpm, rot, tr) == 0
    assert L.violations(rot, tr, lim, tol_rad=1e-9, tol=1e-9) == []
    assert not np.allclose(tr, pose_arrays(rpm, {})[1])  # brought back, not to rest


def test_lips_do_not_cross_in_a_pressed_mouth(rpm):
    """The lip presser (AU24) at 1 pushes RPM's lower lip through the upper one when only clamped
    to the boxes; posed, the lips meet and do not cross."""
    from facebones.units import pose_displacement

    assert len(L._lip_line(rpm).upper) and len(L._lip_line(rpm).lower)
    lim = L.rig_limits(rpm)
    boxed = L.clamp(*pose_arrays(rpm, {"24": L.unit_reach(rpm)["24"]}), lim)
    assert L.lips_cross(rpm, rpm.V + pose_displacement(rpm, *boxed))
    rot, tr = pose(rpm, aus={"24": 1.0})
    assert not L.lips_cross(rpm, rpm.V + pose_displacement(rpm, rot, tr))
