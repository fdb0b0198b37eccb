"""The face stage: frame under any rotation and units, named landmarks, warnings, overrides."""

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import corpus_file
from conftest import synthetic_head as _synthetic_head
from scipy.spatial.transform import Rotation

from facebones.face import LANDMARK_KEYS, find_frame
from facebones.face.frame import modelling_grid, sample_surface, symmetry_normal
from facebones.io import load_mesh
from facebones.pipeline import rig

FRAME_TOL_DEG = 10.0  # the bar for up and forward
PAIR_TOL = 0.01  # a mirrored pair's measurements differ by less than this share (the robot's eyes: 0.2 %)
N_ROTATIONS = 20
SCALES = (0.01, 1.0, 100.0)
LANDMARK_TOL = 0.05  # mean landmark error, share of the outer-eye spacing (MediaPipe mask)
MASK_INDEX = {
    "eye_outer_R": 33, "eye_inner_R": 133, "eye_inner_L": 362, "eye_outer_L": 263, "brow_R": 105,
    "brow_L": 334, "nose_tip": 4, "mouth_R": 61, "mouth_L": 291, "lip_upper": 0, "lip_lower": 17, "chin": 152,
}  # fmt: skip

# (file, up, forward) in the file's coordinates, checked by rendering: suzanne.obj (three.js's
# low-poly copy) faces +Z, suzanneHi.obj faces -Z. The robot's head is tilted in its file (its
# symmetry plane is 26 degrees off x): its truth is the file's frame turned onto that plane.
HEADS = {
    "ict": ("ict-facekit/generic_neutral_mesh.obj", (0, 1, 0), (0, 0, 1)),
    "mask": ("mediapipe-canonical/canonical_face_model.obj", (0, 1, 0), (0, 0, 1)),
    "lps": ("lee-perry-smith/LeePerrySmith.obj", (0, 1, 0), (0, 0, 1)),
    "lps_glb": ("lee-perry-smith/LeePerrySmith.glb", (0, 1, 0), (0, 0, 1)),
    "robot": ("robot-expressive-head/robot_head_neutral.obj", (0, 1, 0), (0, 0, 1)),
    "suzanne": ("suzanne/suzanne.obj", (0, 1, 0), (0, 0, 1)),
    "suzanne_hi": ("suzanne/suzanneHi.obj", (0, 1, 0), (0, 0, -1)),
}


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _truth(name, m):
    rel, up, fw = HEADS[name]
    up, fw = np.array(up, float), np.array(fw, float)
    if name == "robot":
        P, _ = sample_surface(m.V, m.F, 4000, 0)
        n, _ = symmetry_normal(P, float(np.linalg.norm(np.ptp(m.V, 0))))
        n = n if n[0] > 0 else -n
        r, _ = Rotation.align_vectors([n], [[1.0, 0, 0]])
        up, fw = r.apply(up), r.apply(fw)
    return up, fw


@pytest.mark.parametrize("name", sorted(HEADS))
def test_frame_under_random_rotations_and_scales(name):
    m = load_mesh(corpus_file(HEADS[name][0]))
    up, fw = _truth(name, m)
    errors = []
    for i in range(N_ROTATIONS + 1):
        rot = Rotation.identity() if i == 0 else Rotation.random(random_state=i)
        s = SCALES[i % len(SCALES)]
        fr = find_frame(rot.apply(m.V * s), m.F).frame
        errors.append(max(_angle(fr.R[1], rot.apply(up)), _angle(fr.R[2], rot.apply(fw))))
    bad = [(i, round(e, 1)) for i, e in enumerate(errors) if e > FRAME_TOL_DEG]
    assert not bad, f"{name}: (rotation seed, error in degrees) over {FRAME_TOL_DEG}: {bad}"


@pytest.mark.parametrize("seed", [None, 3, 11, 29])
def test_mask_landmarks_within_tolerance(seed):
    m = load_mesh(corpus_file(HEADS["mask"][0]))
    rot = Rotation.identity() if seed is None else Rotation.random(random_state=seed)
    V = rot.apply(m.V)
    r = rig(V, m.parts, n_bones=12)
    pts, src = r.landmarks["points"], r.landmarks["sources"]
    assert list(pts) == list(LANDMARK_KEYS)
    spacing = np.linalg.norm(V[MASK_INDEX["eye_outer_L"]] - V[MASK_INDEX["eye_outer_R"]])
    err = [np.linalg.norm(np.asarray(pts[k]) - V[i]) / spacing for k, i in MASK_INDEX.items()]
    assert all(src[k] == "detector" for k in MASK_INDEX)
    assert np.mean(err) <= LANDMARK_TOL, dict(zip(MASK_INDEX, np.round(err, 3), strict=True))
    # sides: the character's own left is +x of the head frame
    P = r.frame.to_frame(np.array([pts["eye_outer_L"], pts["eye_outer_R"], pts["mouth_L"], pts["mouth_R"]]))
    assert P[0, 0] > 0 > P[1, 0] and P[2, 0] > 0 > P[3, 0]


def test_synthetic_head_frame_rotates_with_the_input():
    """Rotated input ⇒ rotated frame (any rotation, any scale and offset), width = mirror normal.

    (A smooth ellipsoid has no modelling grid, so geometry alone does not fix its in-plane angle
    exactly; the corpus tests above hold the absolute angle on real heads.)
    """
    V, F = _synthetic_head()
    base = find_frame(V, F, detector=False).frame.R
    assert min(_angle(base[0], np.array([1.0, 0, 0])), _angle(-base[0], np.array([1.0, 0, 0]))) < 1.0
    assert base[2] @ np.array([0, 0, 1.0]) > 0  # the face side (nose bump) is in front
    for seed in range(5):
        Q = Rotation.random(random_state=100 + seed)
        R = find_frame(Q.apply(V) * 7.0 + 3.0, F, detector=False).frame.R
        for k in range(3):
            assert _angle(R[k], Q.apply(base[k])) < 2.0, (seed, k)


def test_mirrored_input_gives_the_same_up_and_forward():
    V, F = _synthetic_head()
    M = V * np.array([-1.0, 1, 1])
    a = find_frame(V, F, detector=False).frame.R
    b = find_frame(M, F[:, ::-1], detector=False).frame.R
    assert _angle(a[1], b[1]) < 1.0 and _angle(a[2], b[2]) < 1.0


def test_symmetry_plane_found_in_any_direction():
    V, F = _synthetic_head()
    P, _ = sample_surface(V, F, 4000, 0)
    for seed in range(4):
        Q = Rotation.random(random_state=seed)
        n, asym = symmetry_normal(Q.apply(P), 3.0)
        assert min(_angle(n, Q.apply([1.0, 0, 0])), _angle(-n, Q.apply([1.0, 0, 0]))) < 1.0
        assert asym < 0.01


def test_modelling_grid_of_a_box_is_its_axes():
    import trimesh

    box = trimesh.creation.box((1.0, 2.0, 3.0))
    Q = Rotation.from_euler("xyz", [0.3, 0.0, 0.0])  # turn about x: the grid turns in the y-z plane
    e1, e2, strength = modelling_grid(Q.apply(box.vertices), box.faces, np.array([1.0, 0, 0]))
    assert strength > 0.99
    ang = min(_angle(e1, Q.apply(a)) for a in ([0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]))
    assert ang < 0.5


def test_report_landmarks_keys_and_strict_json(tmp_path):
    path = corpus_file(HEADS["suzanne"][0])
    rep = tmp_path / "r.json"
    out = subprocess.run(
        [sys.executable, "-m", "facebones.cli", "rig", str(path), "-o", str(tmp_path / "s.glb"),
         "--report", str(rep), "--quiet"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    data = json.loads(rep.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    lm = data["landmarks"]
    assert list(lm["points"]) == list(LANDMARK_KEYS)
    assert set(lm["sources"].values()) <= {"detector", "geometry", "given", None}
    assert lm["points"]["nose_tip"] is not None and lm["sources"]["nose_tip"] == "geometry"
    assert 0.0 <= data["frame"]["confidence"] <= 1.0


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "facebones.cli", *map(str, args)], capture_output=True, text=True
    )


def test_uncertain_frame_warns_once_naming_the_overrides(tmp_path):
    path = corpus_file(HEADS["robot"][0])
    out = _cli("rig", path, "-o", tmp_path / "r.glb", "--quiet")
    assert out.returncode == 0, out.stderr
    warn = [ln for ln in out.stderr.splitlines() if "orientation is uncertain" in ln]
    assert len(warn) == 1 and "--up/--forward" in warn[0]
    given = _cli("rig", path, "-o", tmp_path / "g.glb", "--quiet", "--up", "y", "--forward", "z")
    assert given.returncode == 0 and "uncertain" not in given.stderr


def test_axis_overrides_accept_a_leading_minus_and_vectors(tmp_path):
    path = corpus_file(HEADS["suzanne_hi"][0])
    rep = tmp_path / "r.json"
    out = _cli(
        "rig", path, "-o", tmp_path / "s.glb", "--quiet", "--up", "y", "--forward", "-z", "--report", rep
    )
    assert out.returncode == 0, out.stderr
    fr = json.loads(rep.read_text())["frame"]
    np.testing.assert_allclose(fr["z_forward"], [0, 0, -1], atol=1e-6)
    out = _cli("rig", path, "-o", tmp_path / "t.glb", "--quiet", "--up", "0,0.94,0.34", "--forward", "-z",
               "--report", rep)  # fmt: skip
    assert out.returncode == 0, out.stderr
    fr = json.loads(rep.read_text())["frame"]
    up = np.array([0, 0.94, 0.34]) / np.linalg.norm([0, 0.94, 0.34])
    np.testing.assert_allclose(fr["y_up"], up, atol=1e-4)
    bad = _cli("rig", path, "-o", tmp_path / "u.glb", "--quiet", "--up", "sideways")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "up must be" in bad.stderr


def test_given_landmarks_override_the_detector():
    m = load_mesh(corpus_file(HEADS["mask"][0]))
    r = rig(m.V, m.parts, n_bones=12, landmarks={"chin": 152, "nose_tip": [0.0, 0.0, 7.0]})
    assert r.landmarks["sources"]["chin"] == "given"
    np.testing.assert_allclose(r.landmarks["points"]["chin"], m.V[152], atol=1e-6)
    np.testing.assert_allclose(r.landmarks["points"]["nose_tip"], [0.0, 0.0, 7.0])
    assert r.landmarks["sources"]["eye_outer_L"] == "detector"


# ICT's iBUG-68 landmark vertices (vertex_indices.json) that are the same points as named keys
ICT_IBUG = {"eye_outer_R": 36, "eye_inner_R": 39, "eye_inner_L": 42, "eye_outer_L": 45, "nose_tip": 30,
            "mouth_R": 48, "mouth_L": 54}  # fmt: skip


@pytest.mark.parametrize("seed", [None, 1])
def test_ict_landmarks_within_tolerance(seed):
    m = load_mesh(corpus_file(HEADS["ict"][0]))
    ibug = json.loads(corpus_file("ict-facekit/vertex_indices.json").read_text())["idx_to_landmark_verts"]
    rot = Rotation.identity() if seed is None else Rotation.random(random_state=seed)
    V = rot.apply(m.V)
    r = rig(V, m.parts)
    pts = r.landmarks["points"]
    spacing = np.linalg.norm(V[ibug[45]] - V[ibug[36]])
    err = {k: np.linalg.norm(np.asarray(pts[k]) - V[ibug[i]]) / spacing for k, i in ICT_IBUG.items()}
    assert np.mean(list(err.values())) <= LANDMARK_TOL, err
    assert max(err.values()) <= 2 * LANDMARK_TOL, err


@pytest.mark.parametrize("name", ["lps", "mask"])
def test_closed_sculpted_eyes_get_lids_that_press_in_a_blink(name):
    from facebones.expressions import pose_arrays
    from facebones.gltf_read import pose_globals, skin_vertices

    m = load_mesh(corpus_file(HEADS[name][0]))
    r = rig(m.V, m.parts, n_bones=20)
    lids = r.landmarks["lids"]
    assert set(lids) == {"L", "R"}
    assert all(v["kind"].startswith("closed") for v in lids.values())
    assert {"lid_upper_L", "lid_lower_L", "lid_upper_R", "lid_lower_R"} <= set(r.joint_names)
    ibm = np.tile(np.eye(4), (len(r.joint_names), 1, 1))
    ibm[:, :3, 3] = -r.joint_positions
    rot, tr = pose_arrays(r, {"45": 1.0})
    D = skin_vertices(
        r.V, r.joints, r.weights, pose_globals(r.joint_parents, r.joint_positions, rot, tr), ibm
    )
    P, Pd = r.frame.to_frame(r.V), r.frame.to_frame(D)
    pts = r.frame.to_frame(np.array([r.landmarks["points"][k] for k in ("eye_outer_L", "eye_inner_L")]))
    near = np.linalg.norm(P[:, :2] - pts.mean(0)[:2], axis=1) < 0.5 * np.linalg.norm(pts[0] - pts[1])
    above = near & (P[:, 1] > pts.mean(0)[1])
    assert above.any()
    assert (Pd[above, 1] - P[above, 1]).mean() < 0  # the upper lid presses down
    chin = (
        P[:, 1]
        < r.frame.to_frame(np.asarray(r.landmarks["points"]["chin"])[None])[0, 1] + 0.02 * r.frame.size
    )
    assert np.abs(Pd[chin] - P[chin]).max() < 1e-9 * r.frame.size + 1e-12  # the chin stays still


def _eyeballs_under_closed_lids(m, r, rot=None):
    """Lee Perry-Smith with an icosphere eyeball under each closed lid: centred behind the lid
    pivot where the skin is farthest, radius 0.92 of that clearance (no skin inside the ball)."""
    import trimesh

    fr, names = r.frame, r.joint_names
    P = fr.to_frame(m.V)
    ex = r.landmarks["eye_half_spacing"]
    V, parts, n = [m.V], list(m.parts), len(m.V)
    for sd in ("L", "R"):
        c = fr.to_frame(r.joint_positions[names.index(f"lid_upper_{sd}")][None])[0]
        best = (0.0, c)
        for k in np.linspace(-0.7, 0.2, 46) * ex:
            cc = c + np.array([0.0, 0.0, k])
            best = max(best, (float(np.linalg.norm(P - cc, axis=1).min()), cc), key=lambda t: t[0])
        ball = trimesh.creation.icosphere(subdivisions=3, radius=0.92 * best[0])
        parts.append((f"eyeball_{sd}", ball.faces + n))
        V.append(fr.from_frame(ball.vertices + best[1]))
        n += len(ball.vertices)
    V = np.vstack(V)
    return (V if rot is None else rot.apply(V)), parts


@pytest.mark.parametrize("seed", [None, 4])
def test_eyeballs_under_closed_lids_are_closed_eyes(seed):
    """Eyeballs the skin closes over (no opening, only skin farther out in front: the brow, the
    closed lids) are closed eyes, not bare ones: lids that press together in a blink, the eyeball
    does not narrow. A gap in the skin near the ball that skin farther out covers is no opening
    (before, one eye took the 59° between its lid and its brow for one and folded the brow shut).
    Also turned at random."""
    from facebones.expressions import pose, pose_displacement

    m = load_mesh(corpus_file(HEADS["lps"][0]))
    r0 = rig(m.V, m.parts)
    rot = None if seed is None else Rotation.random(random_state=seed)
    V, parts = _eyeballs_under_closed_lids(m, r0, rot)
    r = rig(V, parts)
    assert r.landmarks["eyes_found"] == ["L", "R"]
    names = r.joint_names
    ex = r.landmarks["eye_half_spacing"]
    D = pose_displacement(r, *pose(r, {"45": 1.0}))
    balls = np.isin(r.joints[:, 0], [names.index("eye_L"), names.index("eye_R")])
    assert balls.sum() >= 2 * 600 and np.abs(D[balls]).max() < 1e-9  # the eyeballs stay whole
    for sd in ("L", "R"):
        g = r.landmarks["lids"][sd]
        assert g["kind"].startswith("closed over an eyeball"), (sd, g)
        assert g["upper_margin_deg"] - g["lower_margin_deg"] < 10.0  # pressed, not opened
    assert 0 < np.linalg.norm(D, axis=1).max() < 0.1 * ex  # a crease press, no fold


def _cluster(V, cell, part_of=None):
    """Vertex clustering on a grid of ``cell`` (each part on its own with ``part_of`` (n,)): the
    cluster means and the cluster of each vertex."""
    key = np.floor(V / cell).astype(np.int64)
    if part_of is not None:
        key = np.column_stack([part_of, key])
    inv = np.unique(key, axis=0, return_inverse=True)[1].ravel()
    W = np.zeros((inv.max() + 1, 3))
    np.add.at(W, inv, V)
    return W / np.bincount(inv)[:, None], inv


def _kept_faces(inv, F):
    """Faces F (m, 3) on the clusters ``inv``, without those that collapsed."""
    G = inv[F]
    return G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])]


def _decimate(V, F, cell):
    """Vertex clustering on a grid of ``cell``: a coarser mesh of the same surface (new topology)."""
    W, inv = _cluster(V, cell)
    return W, _kept_faces(inv, F)


def _decimated_ict(share):
    """ICT decimated part by part (vertex clustering, cells of ``share`` of the head): the mesh,
    its parts, the cluster of each input vertex and the input."""
    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    part_of = np.zeros(len(m.V), np.int64)
    for i, (_, F) in enumerate(m.parts):
        part_of[np.unique(F)] = i
    Vd, inv = _cluster(m.V, share * float(np.linalg.norm(np.ptp(m.V, 0))), part_of)
    return Vd, [(name, _kept_faces(inv, F)) for name, F in m.parts], inv, m


@pytest.mark.parametrize("share", [0.006, 0.01])
def test_mouth_of_a_decimated_head(ict_rig, share):
    """ICT decimated part by part (vertex clustering, cells of 0.6 and 1 % of the head): both rows of teeth
    merge into pieces that span the jaws, and single vertices are left over. Each decimated tooth
    vertex still goes where its cluster went on the full head (lower teeth to the jaw, upper to the
    head), so AU26 opens the teeth with the lips (before, every mouth vertex went to the head and
    the teeth stayed shut)."""
    from facebones.expressions import pose, pose_displacement

    Vd, parts, inv, m = _decimated_ict(share)
    r = rig(Vd, parts)
    full = ict_rig
    teeth = np.unique(dict(m.parts)["M_Teeth"])
    on_jaw = full.joints[teeth, 0] == full.joint_names.index("jaw")  # the full head's split
    votes = np.bincount(inv[teeth], weights=on_jaw, minlength=len(Vd))
    n = np.bincount(inv[teeth], minlength=len(Vd))
    clear = (n > 0) & ((votes == 0) | (votes == n))  # clusters of one side only
    lower, upper = np.flatnonzero(clear & (votes > 0)), np.flatnonzero(clear & (votes == 0))
    assert len(lower) > 20 and len(upper) > 20
    names = r.joint_names
    assert (r.joints[lower, 0] == names.index("jaw")).mean() > 0.95
    assert (r.joints[upper, 0] == names.index("head")).mean() > 0.95
    D = pose_displacement(r, *pose(r, {"26": 1.0}))
    assert np.median(np.linalg.norm(D[lower], axis=1)) > 0.005 * r.frame.size  # the teeth open
    assert (np.linalg.norm(D[upper], axis=1) < 1e-9 * r.frame.size).mean() > 0.95  # the upper stay
    # the slit, from the lip profile near where the teeth meet, stays near the full head's (not
    # the groove under the lower lip, which the coarse profile dips into deeper: 9 % off before)
    nose_y = full.frame.to_frame(np.asarray(full.landmarks["nose_tip"])[None])[0, 1]
    span = nose_y - full.landmarks["chin_height"]
    assert abs(r.landmarks["mouth_height"] - full.landmarks["mouth_height"]) < 0.06 * span


def test_separate_lashes_follow_the_lids():
    """Decimated part by part, ICT's eyelashes and tear lines are no longer welded to the lids:
    separate parts on the skin take the skin's final weights, lid bones included, so the upper
    lashes sweep down in a blink (before, they kept the weights from before the lids and stayed)."""
    from facebones.expressions import pose, pose_displacement

    Vd, parts, inv, m = _decimated_ict(0.01)
    r = rig(Vd, parts)
    names = r.joint_names
    lashes = np.unique(dict(parts)["M_EyeLashes"])
    lid_bones = [names.index(f"lid_{k}_{sd}") for k in ("upper", "lower") for sd in "LR"]
    assert np.isin(r.joints[lashes, 0], lid_bones).mean() > 0.8
    D = pose_displacement(r, *pose(r, {"45": 1.0}))
    P = r.frame.to_frame(r.V)
    up = lashes[P[lashes, 1] > r.landmarks["eye_height"]]
    assert len(up) > 20
    down = (D[up] @ r.frame.R[1]) < -0.002 * r.frame.size
    assert down.mean() > 0.8


@pytest.mark.parametrize(
    "name,share", [("ict", 0.02), ("lps", 0.02), ("suzanne_hi", 0.02), ("mask", 0.02), ("robot", 0.01)]
)
def test_frame_on_decimated_heads_under_rotation(name, share):
    """Decimated to a vertex cell of ``share`` of the head size (ICT: 26.7k → 2.7k vertices).
    (The robot decimated at 0.02, 329 vertices, loses its frame in 2 of 6 cases: not claimed.)"""
    m = load_mesh(corpus_file(HEADS[name][0]))
    up, fw = _truth(name, m)
    V, F = _decimate(m.V, m.F, share * float(np.linalg.norm(np.ptp(m.V, 0))))
    for i in range(6):
        rot = Rotation.identity() if i == 0 else Rotation.random(random_state=50 + i)
        fr = find_frame(rot.apply(V), F).frame
        err = max(_angle(fr.R[1], rot.apply(up)), _angle(fr.R[2], rot.apply(fw)))
        assert err < FRAME_TOL_DEG, (name, i, err)


def test_bare_eyeballs_narrow_instead_of_lids():
    """The robot's eyeballs sit bare on its face plate (the gap in the skin around them spans 105°
    of elevation, wider than any human eye opens, ``MAX_OPEN_DEG``): no skin is turned as a lid
    (that folded the plate); the eyeball's own halves are its lids, children of the eye bone. A
    blink narrows the eye to ``APERTURE_CLOSED`` of its height, AU5 opens it, the plate stays
    still, and an eye look still turns the whole eyeball. Eyes with lid skin keep turned lids
    (SuzanneHi: 63°)."""
    from facebones.expressions import pose, pose_displacement
    from facebones.face.eyes import APERTURE_CLOSED, MAX_OPEN_DEG

    assert 70 < MAX_OPEN_DEG < 72
    m = load_mesh(corpus_file("robot-expressive-head/robot_head_neutral.obj"))
    r = rig(m.V, m.parts)
    names = r.joint_names
    assert {"eye_L", "eye_R", "lid_upper_L", "lid_lower_L", "lid_upper_R", "lid_lower_R"} <= set(names)
    for side in ("L", "R"):
        assert r.landmarks["lids"][side]["kind"].startswith("bare eyeball")
        for lid in ("upper", "lower"):
            assert names[r.skeleton.parents[names.index(f"lid_{lid}_{side}")]] == f"eye_{side}"
    ball = {
        sd: np.isin(r.joints[:, 0], [names.index(f"lid_upper_{sd}"), names.index(f"lid_lower_{sd}")])
        for sd in ("L", "R")
    }
    skin = ~(ball["L"] | ball["R"])
    P = r.frame.to_frame(r.V)
    for aus, share in (({"45": 1.0}, APERTURE_CLOSED), ({"5": 1.0}, None)):
        D = pose_displacement(r, *pose(r, aus))
        Q = r.frame.to_frame(r.V + D)
        for sd in ("L", "R"):
            h0, h1 = np.ptp(P[ball[sd], 1]), np.ptp(Q[ball[sd], 1])
            if share is not None:
                # closed to a line, never past it (to within the two eyes' difference: their
                # extents are averaged into one mirrored pair)
                assert abs(h1 / h0 - share) < PAIR_TOL
            else:
                assert h1 / h0 > 1.05  # opened
            assert np.ptp(Q[ball[sd], 0]) == pytest.approx(np.ptp(P[ball[sd], 0]), rel=1e-9)
        assert np.abs(D[skin]).max() < 1e-9  # the plate does not move
    # with no lids, an AU changes the aperture, not where the eye sits: AU7's lifted lower lid
    # narrows the eye about its own middle height
    D = pose_displacement(r, *pose(r, {"7": 1.0}))
    Q = r.frame.to_frame(r.V + D)
    for sd in ("L", "R"):
        h0, h1 = np.ptp(P[ball[sd], 1]), np.ptp(Q[ball[sd], 1])
        assert h1 < 0.9 * h0
        mid0 = 0.5 * (P[ball[sd], 1].max() + P[ball[sd], 1].min())
        mid1 = 0.5 * (Q[ball[sd], 1].max() + Q[ball[sd], 1].min())
        assert abs(mid1 - mid0) < PAIR_TOL * h0  # (the pair's averaged extents; it slid 0.05 h0 up)
    # a look turns the eyeball whole (its lids are children of the eye bone)
    rot, tr = pose(r, {})
    rot = rot.copy()
    rot[names.index("eye_L")] = Rotation.from_rotvec(0.3 * r.frame.R[1]).as_quat()
    D = pose_displacement(r, rot, tr)
    assert np.linalg.norm(D[ball["L"]], axis=1).max() > 0.05 * r.landmarks["eye_half_spacing"]
    assert np.abs(D[~ball["L"]]).max() < 1e-9
    m = load_mesh(corpus_file("suzanne/suzanneHi.obj"))
    r = rig(m.V, m.parts)
    assert {"lid_upper_L", "lid_lower_L", "lid_upper_R", "lid_lower_R"} <= set(r.joint_names)
    assert r.landmarks["lids"]["L"]["kind"] == "eyeball"


def test_mouthless_head_and_floating_brows():
    """The robot has no mouth (no mouth parts, no detector, no lip slit in its profile): the face
    stage says so, the mouth units and the jaw leave it still, and its brow bars, which float off
    the plate, move alone in the brow units (AU4 narrows the eyes too; the plate under them stays
    still)."""
    from facebones.expressions import pose, pose_displacement

    m = load_mesh(corpus_file("robot-expressive-head/robot_head_neutral.obj"))
    r = rig(m.V, m.parts)
    assert r.landmarks["mouth_found"] is False
    assert "no mouth found" in r.landmarks["features_from"]["mouth_from"]
    assert r.landmarks["features_from"]["brows"].startswith("floating")
    for au in ("10", "12", "15", "16", "17", "20", "23", "24", "25", "26"):
        assert np.abs(pose_displacement(r, *pose(r, {au: 1.0}))).max() < 1e-9, au
    names = r.joint_names
    brow = np.isin(r.joints[:, 0], [names.index("brow_L"), names.index("brow_R")])
    eyes = np.isin(r.joints[:, 0], [names.index(f"lid_{k}_{sd}") for k in ("upper", "lower") for sd in "LR"])
    for au in ("1", "2", "4"):
        D = pose_displacement(r, *pose(r, {au: 1.0}))
        assert np.linalg.norm(D[brow], axis=1).max() > 0.02 * r.landmarks["face_height"], au
        # AU4 also narrows the eyes a trace (FACS: it "may narrow the eye aperture"); the plate stays
        still = ~brow & ~eyes if au == "4" else ~brow
        assert np.abs(D[still]).max() < 1e-9, au
        assert (np.abs(D[eyes]).max() > 1e-3 * r.landmarks["face_height"]) == (au == "4"), au
    # with bare eyeballs there is no orbicularis ring around the eyes: AU6 and the smile narrow the
    # eyes from below and leave the plate still (its cheek term moved the plate before)
    P = r.frame.to_frame(r.V)
    for aus in ({"6": 1.0}, {"6": 1.0, "12": 1.0, "25": 0.5}):
        D = pose_displacement(r, *pose(r, aus))
        assert np.abs(D[~eyes]).max() < 1e-9, aus
        Q = r.frame.to_frame(r.V + D)
        assert np.ptp(Q[eyes, 1]) < 0.97 * np.ptp(P[eyes, 1]), aus
    # a human head keeps its mouth (and ICT has no separate brows)
    h = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    r = rig(h.V, h.parts)
    assert r.landmarks["mouth_found"] is True
    assert np.abs(pose_displacement(r, *pose(r, {"26": 1.0}))).max() > 0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_robot_features_hold_under_rotation_and_scale(seed):
    """Bare eyeballs, the missing mouth and the floating brows are found on the robot turned and
    scaled at random too, and its blink still closes each eye to ``APERTURE_CLOSED`` of its height."""
    from facebones.expressions import pose, pose_displacement
    from facebones.face.eyes import APERTURE_CLOSED

    m = load_mesh(corpus_file("robot-expressive-head/robot_head_neutral.obj"))
    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=seed)
    s = float(10.0 ** rng.uniform(-2, 2))
    r = rig(rot.apply(m.V) * s, m.parts)
    assert r.landmarks["mouth_found"] is False
    assert r.landmarks["features_from"]["brows"].startswith("floating")
    names = r.joint_names
    P = r.frame.to_frame(r.V)
    Q = r.frame.to_frame(r.V + pose_displacement(r, *pose(r, {"45": 1.0})))
    for sd in ("L", "R"):
        assert r.landmarks["lids"][sd]["kind"].startswith("bare eyeball")
        ball = np.isin(r.joints[:, 0], [names.index(f"lid_upper_{sd}"), names.index(f"lid_lower_{sd}")])
        assert abs(np.ptp(Q[ball, 1]) / np.ptp(P[ball, 1]) - APERTURE_CLOSED) < PAIR_TOL


def test_a_given_mouth_gives_the_robot_mouth_motion():
    """``--landmarks`` with a mouth point tells the face stage where the mouth is: the warning's
    remedy works, and the mouth units move the face again."""
    from facebones.expressions import pose, pose_displacement

    m = load_mesh(corpus_file("robot-expressive-head/robot_head_neutral.obj"))
    r0 = rig(m.V, m.parts)
    P = r0.frame.to_frame(r0.V)
    y = float(r0.landmarks["mouth_height"])
    front = np.flatnonzero(np.abs(P[:, 1] - y) < 0.05 * r0.frame.size)
    mouth = int(front[np.argmax(P[front, 2] - 10 * np.abs(P[front, 0]))])  # the plate's front, mid-line
    r = rig(m.V, m.parts, landmarks={"mouth": mouth})
    assert r.landmarks["mouth_found"] is True
    assert r.landmarks["features_from"]["mouth_from"] == "given"
    assert np.abs(pose_displacement(r, *pose(r, {"26": 1.0}))).max() > 0.01 * r.frame.size


def test_one_merged_mouth_piece_is_split_between_its_rows():
    """Both rows of teeth in one piece (crowns meeting, roots reaching up and down) plus a loose
    fragment: split at the two-means of the piece's heights, the upper row to the head and the
    lower row to the jaw; the fragment follows the nearest piece vertex."""
    from facebones.face import _split_mouth_parts

    rng = np.random.default_rng(2)

    def row(y0, y1, n):
        return np.column_stack([rng.uniform(-1, 1, n), rng.uniform(y0, y1, n), rng.uniform(0, 1, n)])

    U = np.vstack([row(0.02, 0.6, 400), row(0.6, 1.6, 60), row(-0.6, -0.02, 400), row(-1.5, -0.6, 60)])
    U = np.vstack([U, [[0.0, -0.3, 0.5]]])
    comp = np.zeros(len(U), np.int64)
    comp[-1] = 1  # a single-vertex fragment
    up, y = _split_mouth_parts(U, comp, np.arange(len(U)))
    assert up[:460].all() and not up[460:].any()
    assert -0.02 <= y <= 0.02


def test_fit_ball_accepts_a_closed_hemisphere_and_a_cornea_rejects_a_card():
    """A low-poly game eye (front hemisphere closed by a disc) and a globe with a cornea bulge are
    eyeballs; a shallow cap (a curved card) is not, however well it lies on its sphere."""
    from facebones.topology import fit_ball, fit_sphere

    t, p = np.meshgrid(np.linspace(0, np.pi / 2, 8), np.linspace(0, 2 * np.pi, 16, endpoint=False))
    d = np.c_[(np.sin(t) * np.cos(p)).ravel(), (np.sin(t) * np.sin(p)).ravel(), np.cos(t).ravel()]
    ring = np.c_[0.6 * np.cos(p[:, 0]), 0.6 * np.sin(p[:, 0]), np.zeros(16)]
    P = 0.02 * np.r_[d, ring] + [0.03, 0.03, 0.07]
    N = np.r_[d, np.tile([0.0, 0.0, -1.0], (16, 1))]
    assert fit_sphere(P)[2] > 0.06 * fit_sphere(P)[1]  # the plain fit rejects it
    c, r, ok = fit_ball(P, N)
    assert ok and np.allclose(c, [0.03, 0.03, 0.07], atol=1e-6) and abs(r - 0.02) < 1e-6
    # a whole globe with a cornea: front vertices within 25° of +z pushed out by up to 0.2 r
    t2, p2 = np.meshgrid(np.linspace(0, np.pi, 14), np.linspace(0, 2 * np.pi, 20, endpoint=False))
    g = np.c_[(np.sin(t2) * np.cos(p2)).ravel(), (np.sin(t2) * np.sin(p2)).ravel(), np.cos(t2).ravel()]
    bulge = 1 + 0.2 * np.clip((g[:, 2] - np.cos(np.radians(25))) / (1 - np.cos(np.radians(25))), 0, 1)
    c, r, ok = fit_ball(g * bulge[:, None], g)
    # the cornea's foot (within EYE_ON_SPHERE of the sphere) stays in the fit: a few % of r off
    assert ok and np.linalg.norm(c) < 0.05 and abs(r - 1) < 0.05
    # a shallow cap (40° half-angle) lies on its sphere but is not a ball
    cap = d[np.arccos(np.clip(d[:, 2], -1, 1)) < np.radians(40)]
    assert not fit_ball(cap, cap)[2]


def _face_stage(rel: str):
    """Frame, parts and features of a corpus head (the pipeline's own stage calls)."""
    from facebones import topology as tp
    from facebones.constants import WELD_TOL
    from facebones.face import body_cut, locate_face
    from facebones.grouping import group_head
    from facebones.pipeline import validate_mesh

    m = load_mesh(corpus_file(rel))
    V, F = validate_mesh(m.V, m.parts, rel)
    face = find_frame(V, F, draw=tp.detector_faces(m.parts))
    fr = face.frame
    pa = tp.classify_parts(fr.to_frame(V), F, fr.size, WELD_TOL * fr.size)
    groups = group_head(pa.U, pa.skin, fr.kind, body_cut(face, pa.U[pa.skin]))
    return m, pa, locate_face(face, pa, groups, m.parts, len(V), {})


def test_rpm_hemisphere_eyes_are_eyes_and_its_beard_follows_the_skin():
    """Ready Player Me's eyes are front hemispheres closed by a disc: both are eyeballs with lids; its
    beard lies on the skin's outside (not a mouth part); its teeth split into both jaws."""
    from facebones import topology as tp

    m, pa, face = _face_stage("rpm-template-xr/head.obj")
    roles = {n: set(pa.role[pa.rep[np.unique(np.asarray(f).ravel())]].tolist()) for n, f in m.parts}
    assert roles["eye_L"] == {tp.EYE_L} and roles["eye_R"] == {tp.EYE_R}
    assert roles["beard"] == {tp.OTHER} and roles["teeth"] == {tp.MOUTH}
    f = face.features
    assert set(f.lids) == {"L", "R"} and set(f.info["lid_kinds"].values()) == {"eyeball"}
    up = f.mouth_upper[f.mouth_parts]
    assert 0 < up.sum() < len(up)  # both rows: the upper to the head, the lower to the jaw


# where the lip profiles meet in each head's mid-plane section (looked at: the section of the skin with
# x = 0, head frame, in the head's own units; ±2 mm of a 70 mm nose-to-chin span)
SLIT_TRUTH = {
    "rocketbox-female-adult-01/head.obj": (0.0, 0.002),
    "lee-perry-smith/LeePerrySmith.obj": (0.44, 0.055),
    "rpm-template-xr/head.obj": (-0.039, 0.002),
}


@pytest.mark.parametrize("rel", sorted(SLIT_TRUTH))
def test_mouth_line_at_the_lips_on_closed_mouths(rel):
    truth, tol = SLIT_TRUTH[rel]
    _, _, face = _face_stage(rel)
    f = face.features
    assert face.detection is not None
    assert abs(f.y_mouth - truth) < tol, (f.y_mouth, f.info["mouth_from"])


@pytest.mark.parametrize("deg, axis", [(0.1, (0, 1, 0)), (0.2, (1, 1, 1))])
def test_a_frame_a_fraction_of_a_degree_off_places_the_same_bones(deg, axis):
    """The mask's frame turned by a tenth of a degree (what a turned copy's detected frame is off by):
    the same bones at the same places (within the mouth line's own shift), not another k-means
    solution (a point order by coordinates reshuffled every seed draw: other bones, 0.1-0.5 of the
    size away)."""
    m = load_mesh(corpus_file(HEADS["mask"][0]))
    a = rig(m.V, m.parts, detector=False)
    t = Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, float) / np.linalg.norm(axis))
    b = rig(m.V, m.parts, detector=False, up=t.apply(a.frame.R[1]), forward=t.apply(a.frame.R[2]))
    assert b.skeleton.names == a.skeleton.names
    assert np.linalg.norm(b.joint_positions - a.joint_positions, axis=1).max() < 0.01 * a.frame.size


def _subdivided(X: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle split in 4 at its edge midpoints: the same piecewise-linear surface, more vertices."""
    E, inv = np.unique(
        np.sort(np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1), axis=0, return_inverse=True
    )
    m = len(X) + inv.reshape(3, -1).T  # midpoints of the edges (0,1), (1,2), (2,0) of each triangle
    Y = np.r_[X, 0.5 * (X[E[:, 0]] + X[E[:, 1]])]
    a, b, c = F.T
    ab, bc, ca = m.T
    return Y, np.r_[np.c_[a, ab, ca], np.c_[ab, b, bc], np.c_[ca, bc, c], np.c_[ab, bc, ca]]


def test_the_mouth_line_is_a_property_of_the_surface_not_of_its_vertices():
    """Lee Perry-Smith's lips meet in a dense edge loop at y ≈ 0.44 (head frame) while a crease vertex
    alone in a sparse profile bin further down made the vertices' profile dip deepest at 0.39: the
    mouth line the detector's inner lips confirm is the surface's profile dip, so splitting every
    outer-skin triangle in 4 (the same surface) moves it by at most one profile bin."""
    from facebones.face.landmarks import INNER_LIPS, MOUTH_BINS, MOUTH_RANGE, local_faces, slit_from_lips

    _, pa, face = _face_stage("lee-perry-smith/LeePerrySmith.obj")
    f = face.features
    P = face.frame.to_frame(face.detection.points)
    X, F = pa.U[f.fit_idx], local_faces(pa.skin_faces, f.fit_idx, len(pa.U))
    y_chin = float(pa.U[f.face_idx, 1].min())
    width = float(np.ptp(pa.U[pa.skin, 0]))
    y, src = slit_from_lips(P, X, f.nose, y_chin, width, F=F)
    X2, F2 = _subdivided(X, F)
    y2, _ = slit_from_lips(P, X2, f.nose, y_chin, width, F=F2)
    bin_h = (MOUTH_RANGE[1] - MOUTH_RANGE[0]) * (f.nose[1] - y_chin) / MOUTH_BINS
    assert src == "lip profile at the detector's lips"
    assert abs(y - y2) <= bin_h + 1e-12
    assert abs(f.y_mouth - y) < 1e-12
    # between the detector's inner lips (within one bin)
    y_a, y_b = sorted(float(P[i, 1]) for i in INNER_LIPS)
    assert y_a - bin_h <= y <= y_b + bin_h


def test_a_part_named_tongue_is_a_mouth_part_even_when_attached():
    """A tongue modelled onto the mouth's floor is one component with the skin; its name makes it a
    mouth part, the seam it shares with the skin stays skin."""
    from facebones import topology as tp

    parts = [("head_skin", np.array([[0, 1, 2], [1, 2, 3]])), ("Tongue", np.array([[2, 3, 4], [3, 4, 5]]))]
    named = tp.named_tongue(parts, 6)
    np.testing.assert_array_equal(named, [False, False, False, False, True, True])
    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0], [1, 2, 0.0]])
    F = np.concatenate([f for _, f in parts])
    plain = tp.classify_parts(P, F, 3.0, 1e-9)
    hinted = tp.classify_parts(P, F, 3.0, 1e-9, tongue=named)
    assert (plain.role == tp.SKIN).all()
    np.testing.assert_array_equal(hinted.role[hinted.rep], [tp.SKIN] * 4 + [tp.MOUTH] * 2)
    np.testing.assert_array_equal(hinted.tongue[hinted.rep], named)


def test_rocketbox_tongue_follows_the_jaw():
    """Rocketbox's tongue shares 6 vertices with the skin: its other vertices are mouth parts and go
    rigidly to the jaw; the seam stays on the skin's weights."""
    path = corpus_file("rocketbox-female-adult-01/head.obj")
    m = load_mesh(path)
    r = rig(m.V, m.parts, n_bones=20)
    tongue = dict(m.parts)["tongue"]
    own = np.setdiff1d(np.unique(tongue), np.unique(dict(m.parts)["head_skin"]))
    assert len(own) == 21
    jaw = r.joint_names.index("jaw")
    np.testing.assert_array_equal(r.joints[own, 0], jaw)
    np.testing.assert_allclose(r.weights[own, 0], 1.0)
    assert r.landmarks["mouth_parts_vertices"] == len(own)


def test_a_tongue_the_geometry_finds_keeps_its_split():
    """ICT's "M_GumsTongue" (gums and tongue in one separate mesh) is a mouth part by geometry: the
    name hint leaves it alone, so its upper gums stay on the head."""
    from facebones import topology as tp
    from facebones.constants import WELD_TOL

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    F = np.concatenate([f for _, f in m.parts])
    size = float(np.linalg.norm(np.ptp(m.V, axis=0)))
    named = tp.named_tongue(m.parts, len(m.V))
    assert named.any()  # the name matches ...
    pa = tp.classify_parts(m.V - m.V.mean(0), F, size, WELD_TOL * size, tongue=named)
    assert not pa.tongue.any()  # ... but the geometry already made it a mouth part
    assert (pa.role[pa.rep[named]] == tp.MOUTH).all()
