"""Visemes: the 15 Oculus visemes as bone poses, morph targets, extras and controls."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import corpus_file, require

import facebones
from facebones.arkit import ARKIT_NAMES, arkit_morphs, arkit_poses
from facebones.errors import FacebonesError
from facebones.gltf_read import read_glb
from facebones.kinematics import rest_offsets
from facebones.limits import check, clamp
from facebones.units import AU_FIELDS
from facebones.visemes import (
    DEFAULT_VISEMES,
    VISEMES,
    lip_gap,
    lip_midline,
    load_recipes,
    unit_shapes,
    viseme_morphs,
    viseme_poses,
)

CLI = [sys.executable, "-m", "facebones.cli"]
#: The task's criterion for a bilabial: the lips meet within this share of the mouth width.
PP_GAP = 0.05
#: A mirror partner: a vertex this close (share of the mouth width) to another's mirror image.
MIRROR_TOL = 1e-3
#: A lip unit keeps to its own lip: the other lip's vertical travel at most this share of its own
#: (FACS: AU16 depresses the lower lip, AU10 raises the upper; a quarter leaves room for the skin
#: each lip drags across the slit).
OTHER_LIP_SHARE = 0.25


@pytest.fixture(scope="module")
def rocketbox():
    return facebones.rig(corpus_file("rocketbox-female-adult-01/head.obj"), visemes=True)


@pytest.fixture(scope="module")
def mask():
    return facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), visemes=True)


@pytest.fixture(scope="module")
def rocketbox_glb(tmp_path_factory):
    out = tmp_path_factory.mktemp("visemes") / "rb.glb"
    src = corpus_file("rocketbox-female-adult-01/head.obj")
    p = subprocess.run(
        [*CLI, "rig", str(src), "-o", str(out), "--visemes", "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert p.returncode == 0, p.stderr
    return out


def _morphs(r) -> dict:
    return dict(r.viseme_morphs())


def test_names_and_recipes():
    assert len(VISEMES) == 15 and len(set(VISEMES)) == 15 and VISEMES[0] == "viseme_sil"
    rec = load_recipes()
    assert tuple(rec) == VISEMES
    for name, r in rec.items():
        assert set(r["aus"]) <= set(AU_FIELDS), name
        assert set(r["arkit"]) <= set(ARKIT_NAMES), name
        assert all(0 < w <= 1 for w in [*r["aus"].values(), *r["arkit"].values()]), name
        assert r["jaw_mm"] >= 0 and r["why"], name
    jaw = {n[7:]: r["jaw_mm"] for n, r in rec.items()}
    # phonetics: the open vowel lowest, then mid, then close; the sibilant the highest consonant
    assert jaw["aa"] > jaw["E"] > jaw["I"] and jaw["aa"] > jaw["O"] > jaw["U"]
    assert jaw["SS"] <= min(v for k, v in jaw.items() if k not in ("sil", "PP", "SS"))
    assert [n for n, r in rec.items() if r.get("closed")] == ["viseme_PP"]
    assert [n for n, r in rec.items() if r.get("labiodental")] == ["viseme_FF"]
    # the rounded vowels draw the corners in, the close one (U) more than the mid one (O)
    width = {n: r["width"] for n, r in rec.items() if "width" in r}
    assert set(width) == {"viseme_O", "viseme_U"} and 0 < width["viseme_U"] < width["viseme_O"] < 1
    data = json.loads((facebones.visemes.RECIPES).read_text())
    assert len(data["sources"]) >= 4


def test_recipe_units_have_arkit_shapes():
    """Every FACS unit of the recipes is posed as ARKit shapes (data/emfacs.json's au_to_arkit),
    each a real ARKit name with a positive weight, both sides for a sided shape."""
    for name, rec in load_recipes().items():
        shapes = unit_shapes(rec["aus"])
        assert set(shapes) <= set(ARKIT_NAMES), name
        assert all(w > 0 for w in shapes.values()), name
        assert bool(shapes) == bool(rec["aus"]), name
    assert unit_shapes({"16": 0.5}) == {"mouthLowerDownLeft": 0.5, "mouthLowerDownRight": 0.5}
    with pytest.raises(FacebonesError, match="au_to_arkit"):
        unit_shapes({"99": 1.0})


@pytest.mark.parametrize("which", ["ict_rig", "mask"])
def test_lip_units_keep_to_their_lip(which, request):
    """The visemes' lower-lip unit (AU16) and upper-lip unit (AU10), as the rig's ARKit shapes,
    move their own lip's vermilion point and leave the other's nearly still."""
    r = request.getfixturevalue(which)
    morphs = dict(arkit_morphs(r, arkit_poses(r)))
    pts = r.face.points
    up, lo = (int(np.argmin(np.linalg.norm(r.V - pts[k].point, axis=1))) for k in ("lip_upper", "lip_lower"))
    for au, own, other, sign in (("16", lo, up, -1.0), ("10", up, lo, 1.0)):
        D = sum(w * morphs[n] for n, w in unit_shapes({au: 0.5}).items())
        y = D @ r.frame.R[1]
        assert sign * y[own] > 0, au
        assert abs(y[other]) <= OTHER_LIP_SHARE * abs(y[own]), au


@pytest.mark.parametrize("which", ["rocketbox", "mask"])
def test_pp_brings_the_lips_together(which, request):
    r = request.getfixturevalue(which)
    m = _morphs(r)
    line = lip_midline(r)
    assert len(line.upper) and len(line.lower)
    assert lip_gap(r, m["viseme_PP"]) <= PP_GAP
    # and the open vowel does open them, by far more than the criterion
    assert lip_gap(r, m["viseme_aa"]) > 3 * PP_GAP


def test_pp_closes_an_open_slit(ict_rig):
    """ICT's lips are apart at rest (an open slit, no triangle across): PP closes them, the jaw
    open by its 2 mm or not."""
    line = lip_midline(ict_rig)
    assert not line.bridged and lip_gap(ict_rig) > 0
    m = dict(viseme_morphs(ict_rig, viseme_poses(ict_rig)))
    assert abs(lip_gap(ict_rig, m["viseme_PP"])) <= PP_GAP


def _jaw_angle(r, k):
    return float(np.linalg.norm(r.visemes.rotvec[k, r.joint_names.index("jaw")]))


def test_aa_opens_the_jaw_more_than_e(rocketbox):
    r = rocketbox
    aa, e, i = (VISEMES.index(n) for n in ("viseme_aa", "viseme_E", "viseme_I"))
    assert _jaw_angle(r, aa) > _jaw_angle(r, e) > _jaw_angle(r, i) > 0
    m = _morphs(r)
    assert lip_gap(r, m["viseme_aa"]) > lip_gap(r, m["viseme_E"]) > lip_gap(r, m["viseme_PP"])
    assert not np.abs(m["viseme_sil"]).any()


def _mouth_width(r, D=None):
    """Distance between the vertices nearest the mouth-corner landmarks (head frame x)."""
    pts = r.face.points
    V = np.asarray(r.V, float) + (0 if D is None else D)
    i = [int(np.argmin(np.linalg.norm(r.V - pts[k].point, axis=1))) for k in ("mouth_L", "mouth_R")]
    X = r.frame.to_frame(V[i])
    return float(abs(X[0, 0] - X[1, 0]))


@pytest.mark.parametrize("which", ["rocketbox", "mask"])
def test_rounded_narrow_and_spread_widen(which, request):
    r = request.getfixturevalue(which)
    m = _morphs(r)
    rest = _mouth_width(r)
    for n in ("viseme_O", "viseme_U"):
        assert _mouth_width(r, m[n]) < rest, n
    for n in ("viseme_I", "viseme_E"):
        assert _mouth_width(r, m[n]) > rest, n
    assert _mouth_width(r, m["viseme_U"]) < _mouth_width(r, m["viseme_I"])


def _lips_forward(r, D):
    """Forward travel (head frame z, share of the mouth width) of the two lips' vermilion points."""
    pts = r.face.points
    i = [int(np.argmin(np.linalg.norm(r.V - pts[k].point, axis=1))) for k in ("lip_upper", "lip_lower")]
    return (np.asarray(D, float)[i] @ r.frame.R[2]) / _mouth_width(r)


@pytest.mark.parametrize("which", ["ict_rig", "mask"])
def test_rounded_vowels_round_the_lips(which, request):
    """O and U as posed (before the limits): the corners drawn in to the recipe's share of the rest
    width, U narrower than O, and both lips pushed forward."""
    r = request.getfixturevalue(which)
    m = dict(viseme_morphs(r, viseme_poses(r)))
    rec, rest = load_recipes(), _mouth_width(r)
    for n in ("viseme_O", "viseme_U"):
        assert _mouth_width(r, m[n]) <= (rec[n]["width"] + 2 * facebones.visemes.CLOSE_TOL) * rest, n
        assert _mouth_width(r, m[n]) >= (rec[n]["width"] - 2 * facebones.visemes.CLOSE_TOL) * rest, n
    assert _mouth_width(r, m["viseme_U"]) < _mouth_width(r, m["viseme_O"])
    assert (_lips_forward(r, m["viseme_U"]) > 0).all()


#: A rounded vowel's opening is round, not a slit across the mouth: U's lips (recipe ``aperture`` 1,
#: corners at three quarters of the rest width) meet about a third of the way to the corners; at
#: 0.6 of the half mouth width their gap is at most this share of the mid-line gap (room for a
#: skin whose lip bones are some 15 mm apart).
ROUND_SIDE_SHARE = 0.25


@pytest.mark.parametrize("which", ["rocketbox", "mask"])
def test_u_opens_at_the_middle_only(which, request):
    """U as exported: the lips part at the mid-line and (nearly) meet half-way to the corners."""
    r = request.getfixturevalue(which)
    m = _morphs(r)
    centre, side = lip_midline(r), lip_midline(r, 0.6)
    g_centre, g_side = lip_gap(r, m["viseme_U"], centre), lip_gap(r, m["viseme_U"], side)
    assert g_centre > facebones.visemes.CLOSE_TOL
    assert g_side < ROUND_SIDE_SHARE * g_centre


@pytest.mark.parametrize("which", ["ict_rig", "mask"])
def test_ff_lower_lip_meets_the_upper(which, request):
    """FF: the lower lip rises to the upper incisors' edge (ICT, with teeth: INCISOR_SHOW_MM below
    the upper lip) or to the upper lip itself (the mask, no teeth), drawn back behind it."""
    r = request.getfixturevalue(which)
    m = dict(viseme_morphs(r, viseme_poses(r)))
    line = lip_midline(r)
    teeth = bool(np.asarray(r.face.features.mouth_upper).any())
    assert teeth == (which == "ict_rig")
    want = facebones.visemes._incisor_show(r, line)
    assert (want > 0) == teeth
    assert abs(lip_gap(r, m["viseme_FF"]) - want) <= 2 * facebones.visemes.CLOSE_TOL
    up, lo = _lips_forward(r, m["viseme_FF"])
    assert lo < 0 and lo < up


def test_lip_shapes_leave_the_jaw(ict_rig):
    """ARKit's mouthPucker and mouthFunnel (orbicularis oris alone: the mandible does not take part)
    do not move the jaw; jawOpen does."""
    p = arkit_poses(ict_rig)
    j = ict_rig.joint_names.index("jaw")
    for n in ("mouthPucker", "mouthFunnel"):
        k = ARKIT_NAMES.index(n)
        assert not p.rotvec[k, j].any() and not p.offset[k, j].any(), n
        assert np.abs(p.offset[k]).max() > 0, n
    assert np.abs(p.rotvec[ARKIT_NAMES.index("jawOpen"), j]).max() > 0


def test_poses_are_within_the_limits(rocketbox):
    """Every control through Rig.pose is inside the limits, and the baked morphs are the clamped
    poses; the limits include the visemes' reach, so clamping changes a viseme little."""
    r = rocketbox
    rest = rest_offsets(r.joint_positions, r.skeleton.parents)
    from scipy.spatial.transform import Rotation

    m = _morphs(r)
    for k, n in enumerate(VISEMES):
        q, t = r.pose(visemes={n: 1.0})
        assert check(q, t, r.limits, tol=1e-12), n
        raw_q, raw_t = Rotation.from_rotvec(r.visemes.rotvec[k]).as_quat(), rest + r.visemes.offset[k]
        cq, ct = clamp(raw_q, raw_t, r.limits)
        from facebones.units import pose_displacement

        np.testing.assert_allclose(m[n], pose_displacement(r, cq, ct), atol=1e-9)
    # a mix of two visemes composes as the ARKit shapes do and stays inside too
    q, t = r.pose(visemes={"viseme_aa": 0.6, "viseme_U": 0.8}, aus={"12": 0.5})
    assert check(q, t, r.limits, tol=1e-12)


def test_mirror_symmetric(mask):
    """On the MediaPipe mask (mirror-symmetric by construction) each viseme moves mirrored
    vertices mirrored."""
    r = mask
    U = r.frame.to_frame(r.V)
    from scipy.spatial import cKDTree

    d, mate = cKDTree(U).query(U * [-1.0, 1.0, 1.0])
    width = lip_midline(r).width
    ok = d < MIRROR_TOL * width
    assert ok.mean() > 0.95
    S = np.array([-1.0, 1.0, 1.0])
    for n, D in _morphs(r).items():
        Dh = D @ r.frame.R.T
        err = np.linalg.norm(Dh[ok] - Dh[mate[ok]] * S, axis=1).max()
        assert err <= 0.02 * max(np.linalg.norm(Dh, axis=1).max(), 1e-12), n


def test_glb_targets_extras_and_read_back(rocketbox_glb, rocketbox):
    d = read_glb(rocketbox_glb.read_bytes())
    names = [n for n, _ in d["morphs"]]
    assert names == list(VISEMES)
    doc_names = json.dumps(d["extras"])
    assert "viseme_PP" in doc_names
    rf = facebones.read_rig(rocketbox_glb)
    assert rf.visemes is not None and rf.visemes.names == VISEMES and rf.arkit is None
    # the bone poses read back are those of the same rig made through the API
    np.testing.assert_allclose(rf.visemes.rotvec, rocketbox.visemes.rotvec, atol=1e-6)
    np.testing.assert_allclose(rf.visemes.offset, rocketbox.visemes.offset, atol=1e-7)
    # the morph targets are the API's baked visemes (float32 in the file)
    api = _morphs(rocketbox)
    for n, D in rf.morphs:
        np.testing.assert_allclose(D, api[n], atol=1e-6)


def test_glb_validates(rocketbox_glb):
    require(shutil.which("node") is not None, "Node.js (node) is not installed: run scripts/setup.sh")
    from facebones.validate import validate_glb

    issues = validate_glb(rocketbox_glb)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:10]


def test_usd_blend_shapes(rocketbox, tmp_path):
    from conftest import require_usd

    require_usd()
    out = rocketbox.save(tmp_path / "rb.usda")
    back = facebones.read_rig(out)
    assert [n for n, _ in back.morphs] == list(VISEMES)


def test_controls_refuse_what_the_rig_lacks(rocketbox):
    with pytest.raises(FacebonesError, match="unknown viseme"):
        rocketbox.pose(visemes={"viseme_XX": 1.0})
    with pytest.raises(FacebonesError, match="must be a number"):
        rocketbox.pose(visemes={"viseme_aa": 2.0})
    plain = facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), clips=False)
    assert plain.visemes is None and plain.viseme_morphs() == []
    with pytest.raises(FacebonesError, match="visemes=True"):
        plain.pose(visemes={"viseme_aa": 1.0})
    with pytest.raises(facebones.api.ParameterError, match="visemes"):
        facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), visemes="yes")


def test_cli_default_is_the_apis():
    from facebones.cli import build_parser

    args = build_parser().parse_args(["rig", "in.obj", "-o", "out.glb"])
    assert args.visemes is DEFAULT_VISEMES
    args = build_parser().parse_args(["rig", "in.obj", "-o", "out.glb", "--visemes"])
    assert args.visemes is True


def test_a_mouthless_head_gets_still_visemes():
    r = facebones.rig(corpus_file("robot-expressive-head/robot_head_neutral.obj"), clips=False, visemes=True)
    assert not r.landmarks.get("mouth_found", True)
    assert set(r.visemes.noop) == set(VISEMES)
    assert all(not np.abs(D).any() for _, D in r.viseme_morphs())


def test_docstring_examples_run():
    import doctest

    import facebones.visemes as mod

    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0 and res.attempted > 0


VIEWER_CHECK = """
import { createRequire } from 'node:module';
const require = createRequire(process.env.FB_TOOLS + '/');
const { chromium } = require('playwright-core');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
               '--use-angle=swiftshader', '--no-first-run', '--disable-background-networking'];
const browser = await chromium.launch({ executablePath: process.env.CHROMIUM, headless: true, args: FLAGS });
let out = {};
try {
  const page = await browser.newPage({ viewport: { width: 480, height: 480 }, deviceScaleFactor: 1 });
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(process.argv[2], { waitUntil: 'load', timeout: 120000 });
  const done = () => { const v = window.facebonesViewer; return v && (v.ready || v.failed); };
  await page.waitForFunction(done, null, { timeout: 120000, polling: 100 });
  out = await page.evaluate(() => {
    const v = window.facebonesViewer;
    const diff = (a, b) => {
      let n = 0;
      for (let i = 0; i < a.data.length; i += 4) {
        const d = Math.max(Math.abs(a.data[i] - b.data[i]), Math.abs(a.data[i + 1] - b.data[i + 1]),
                           Math.abs(a.data[i + 2] - b.data[i + 2]));
        if (d > 16) n++;
      }
      return n / (a.width * a.height);
    };
    v.resetPose();
    v.renderNow();
    const rest = v.capture();
    v.setPose('viseme_aa', 1, false);
    v.renderNow();
    const aa = v.capture();
    return { ready: v.ready, errors: v.errors, visemeSliders: v.visemeSliders,
             shown: !document.getElementById('visemes-section').hidden, aaMoves: diff(rest, aa) };
  });
  out.consoleErrors = errors;
} finally {
  await browser.close();
}
process.stdout.write(JSON.stringify(out) + '\\n');
"""


def test_viewer_has_a_visemes_section(rocketbox_glb, tmp_path):
    from test_viewer import _require_browser, _run_page_script

    _require_browser()
    res = _run_page_script(tmp_path / "visemes_check.mjs", VIEWER_CHECK, [rocketbox_glb], timeout=600)
    assert res["ready"] and res["errors"] == [] and res["consoleErrors"] == [], res
    assert res["shown"] and res["visemeSliders"] == list(VISEMES[1:])  # sil is the rest pose: no slider
    assert res["aaMoves"] > 0.002


def test_blender_controls_include_the_visemes(rocketbox_glb):
    """The add-on's controls (read from the GLB alone, no bpy) have one per moving viseme."""
    import importlib.util

    from conftest import REPO

    spec = importlib.util.spec_from_file_location(
        "facebones_addon_core", REPO / "facebones" / "blender" / "addon" / "core.py"
    )
    core = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(core)
    names = [n for n, _ in core.read_rig_controls(str(rocketbox_glb))["controls"]]
    assert [n for n in names if n.startswith("viseme_")] == list(VISEMES[1:])
