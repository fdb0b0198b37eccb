"""MediaPipe's face tracker on renders: the shipped models, the reading rule, rigs' clips and morphs.

ICT-FaceKit is the development head of the tracker reading (its renders were looked at while the
rendering and the rule were chosen); the figures on other heads are in bench/RESULTS_tracker.md.
"""

import numpy as np
import pytest
from conftest import corpus_file

from facebones.errors import FacebonesError
from facebones.face import tracker as tk


@pytest.fixture(scope="module")
def ict_read():
    """ICT's neutral, its six reference emotions (emotions_reference.npz, built from its own
    blendshapes) and three of its ARKit shapes, read through one re-framed front camera."""
    from facebones.io import load_mesh

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    ref = np.load(corpus_file("ict-facekit/emotions_reference.npz"))
    bs = np.load(corpus_file("ict-facekit/blendshapes.npz"))
    names = [str(n) for n in bs["names"]]
    poses = {str(e): m.V + D for e, D in zip(ref["names"], ref["deltas"], strict=True)}
    for n in ("jawOpen", "eyeBlink_L", "mouthSmile_R"):
        poses[n] = m.V + bs["deltas"][names.index(n)]
    cam = tk.face_camera({"V": m.V, "parts": m.parts})
    res = tk.read_poses(m.V, poses, m.parts, cam, colours=tk.eye_colours(m.V, m.parts))
    return m, res


def test_ict_reference_emotions_read(ict_read):
    _, res = ict_read
    assert res["face"]
    emotions = list(tk.SIGNATURES)
    read = [e for e in emotions if res["poses"][e]["read_as"] == e]
    assert len(read) >= 5, {e: res["poses"][e]["read_as"] for e in emotions}
    for e in read:  # the rule: its signature rises most, and by at least MIN_RISE
        sig = res["poses"][e]["signature_rise"]
        assert sig[e] == max(sig.values()) and sig[e] >= tk.MIN_RISE


def test_ict_shapes_read_as_themselves_on_the_right_side(ict_read):
    _, res = ict_read
    rise = res["poses"]["jawOpen"]["rise"]
    ranked = sorted(rise, key=rise.get, reverse=True)
    # ICT's full jaw drop scores jawOpen high (about 0.66 over the neutral); the two mouthDimple
    # outputs rise about as much on this render (bench/RESULTS_tracker.md), so: among the top three
    assert rise["jawOpen"] > 0.5 and ranked.index("jawOpen") < tk.TOP_K
    blink = res["poses"]["eyeBlink_L"]["rise"]  # ICT's _L is the person's left (+x)
    assert blink["eyeBlinkLeft"] > blink["eyeBlinkRight"] + tk.MIN_OUTPUT_RISE
    smile = res["poses"]["mouthSmile_R"]["rise"]
    assert smile["mouthSmileRight"] > smile["mouthSmileLeft"] + tk.MIN_OUTPUT_RISE


def test_the_same_still_face_reads_no_emotion(ict_read):
    """The neutral rendered at 288 px against 320 px: render noise stays under the reading floor."""
    from facebones.render import Camera, render_view

    m, res = ict_read
    cam = res["camera"]
    small = Camera(cam.basis, cam.centre, cam.scale * 288 / cam.size[0], (288, 288))
    colours = tk.eye_colours(m.V, m.parts)
    drawn = tk._parts_of(m.parts)
    img = render_view(m.V, drawn, camera=small, background=(128,) * 3, vertex_colours=colours)
    s288 = tk.blendshapes(img)
    assert s288 is not None
    verdict = tk.judge_emotions(tk.shape_rises(res["neutral"], s288))
    assert verdict["read_as"] is None, verdict
    assert max(abs(v) for v in verdict["signature_rise"].values()) < tk.MIN_RISE


def test_landmarks_are_in_the_input_picture_pixels(ict_read):
    """A wider picture (grey band on the left) is padded to a square: the landmarks come back in the
    picture's own pixels, shifted by the band."""
    from facebones.render import render_view

    m, res = ict_read
    img = render_view(m.V, tk._parts_of(m.parts), camera=res["camera"], background=(128,) * 3)
    wide = np.full((img.shape[0], img.shape[1] + 80, 3), 128, np.uint8)
    wide[:, 40 : 40 + img.shape[1]] = img
    a, b = tk.track(img), tk.track(wide)
    err = np.linalg.norm(b.landmarks[:, :2] - (a.landmarks[:, :2] + [40, 0]), axis=1)
    assert np.median(err) < 1.5, np.median(err)


def test_blank_and_bad_images():
    assert tk.blendshapes(np.full((256, 256), 128, np.uint8)) is None
    assert tk.blendshapes(np.zeros((200, 300, 3), np.float32)) is None  # non-square: padded, no face
    with pytest.raises(FacebonesError, match="at least 16"):
        tk.blendshapes(np.zeros((8, 8), np.uint8))
    with pytest.raises(FacebonesError, match="grey or"):
        tk.blendshapes(np.zeros((64, 64, 2), np.uint8))
    with pytest.raises(FacebonesError, match=r"\[0, 1\]"):
        tk.blendshapes(np.full((64, 64), 2.0))


def test_model_tables_match_the_models():
    """The subset and names tables against the blendshape model's tensors."""
    it = tk._dt._interpreter(tk._BLENDSHAPE_MODEL)
    assert list(it.get_input_details()[0]["shape"]) == [1, len(tk.BLENDSHAPE_SUBSET), 2]
    assert list(it.get_output_details()[0]["shape"]) == [len(tk.BLENDSHAPE_NAMES)]
    assert max(tk.BLENDSHAPE_SUBSET) == 477 and len(set(tk.BLENDSHAPE_SUBSET)) == 146
    lm = tk._dt._interpreter(tk._LANDMARK_MODEL)
    assert list(lm.get_input_details()[0]["shape"]) == [1, tk._LANDMARK_SIZE, tk._LANDMARK_SIZE, 3]
    shapes = [list(d["shape"]) for d in lm.get_output_details()]
    assert shapes[:2] == [[1, 1, 1, 3 * tk._N_LANDMARKS], [1, 1, 1, 1]]  # landmarks, presence logit


def test_rig_clips_and_morphs_are_read():
    """A real rig (the MediaPipe canonical mask, with --arkit): every emotion clip gets a verdict,
    each unread one a warning line, and its jawOpen morph reads as jawOpen."""
    import json

    import facebones

    rig = facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), arkit=True)
    ex = tk.read_expressions(rig)
    assert ex["face"] and ex["of"] == 6 and not ex["missing"]
    assert ex["reads"] == sum(v["reads"] for v in ex["emotions"].values())
    unread = [e for e, v in ex["emotions"].items() if not v["reads"]]
    assert len(ex["warnings"]) == len(unread)
    assert all(w.startswith(f"{e} does not read") for e, w in zip(unread, ex["warnings"], strict=True))
    mo = tk.read_morphs(rig, names=["jawOpen", "eyeBlinkLeft", "tongueOut"])
    assert mo["unscored"] == ["tongueOut"] and mo["scored"] == 2
    assert mo["morphs"]["jawOpen"]["reads"] and mo["morphs"]["jawOpen"]["rank"] == 1
    assert mo["reads"] == sum(v["reads"] for v in mo["morphs"].values())
    json.dumps(ex, allow_nan=False), json.dumps(mo, allow_nan=False)  # both go into the rig report as is


def test_doctests():
    import doctest

    res = doctest.testmod(tk, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted >= 8 and res.failed == 0


def test_cli_rig_reports_the_read_and_warns(tmp_path):
    """``facebones rig`` reads the clips by default: ``expressions.read`` in the report, one warning per
    emotion that does not read; ``--no-read`` leaves it out."""
    import json

    from fuzzing import run_forked

    src = str(corpus_file("mediapipe-canonical/canonical_face_model.obj"))
    rep = tmp_path / "r.json"
    rc, text = run_forked(["rig", src, "-o", str(tmp_path / "a.glb"), "--report", str(rep), "--quiet"])
    assert rc == 0, text
    read = json.loads(rep.read_text())["expressions"]["read"]
    assert read["of"] == 6 and 0 <= read["reads"] <= 6
    unread = [e for e, v in read["emotions"].items() if not v["reads"]]
    assert all(any(f"{e} does not read" in line for line in text.splitlines()) for e in unread), text
    rc, text = run_forked(["rig", src, "-o", str(tmp_path / "b.glb"), "--report", str(rep), "--no-read"])
    assert rc == 0 and "expressions" not in json.loads(rep.read_text()), text
