"""``facebones speak``: a recording or a line of text as a lip-sync clip on a rig made with --visemes.

Real PocketSphinx on PocketSphinx's own test recording (tests/data/speech), a real rig of a public
head (Rocketbox's head.obj, MIT) with its viseme poses: the clip is appended to the GLB, the lips meet
at the bilabial the aligner found, open for the vowels, and bad input is one line with exit 2.
"""

import json

import numpy as np
import pytest
from conftest import REPO, corpus_file
from fuzzing import run_forked

import facebones
from facebones.capture import read_capture
from facebones.errors import FacebonesError
from facebones.formats.gltf import read_scene
from facebones.kinematics import rest_offsets
from facebones.units import pose_displacement
from facebones.visemes import lip_gap

AUDIO = REPO / "tests" / "data" / "speech" / "goforward.wav"
TEXT = "go forward ten meters"
#: Around a bilabial's centre the lips are closed: the gap at most this share of the clip's widest.
CLOSED_SHARE = 0.10
#: ... within this many seconds of the aligned phone's centre (the issue's 40 ms).
CLOSED_WITHIN_S = 0.04


@pytest.fixture(scope="module")
def spoken(tmp_path_factory):
    d = tmp_path_factory.mktemp("speak")
    r = facebones.rig(corpus_file("rocketbox-female-adult-01/head.obj"), visemes=True, clips=False)
    rig_path = r.save(d / "rig.glb")
    s = facebones.speak(rig_path, AUDIO, TEXT, out=d / "spoken.glb", weights_out=d / "w.csv")
    return r, rig_path, s, d


def _gaps(r, clip) -> np.ndarray:
    names = list(r.joint_names)
    rest = rest_offsets(np.asarray(r.joint_positions), np.asarray(r.joint_parents))
    out = []
    for t in range(len(clip.times)):
        rot, tr = np.tile([0.0, 0, 0, 1], (len(names), 1)), rest.copy()
        rot[clip.joints], tr[clip.joints] = clip.rotations[t], clip.translations[t]
        out.append(lip_gap(r, pose_displacement(r, rot, tr)))
    return np.array(out)


def test_the_clip_is_appended_and_nothing_else_changes(spoken):
    _, rig_path, s, d = spoken
    a, b = read_scene(rig_path), read_scene(d / "spoken.glb")
    assert [x["name"] for x in b.doc["animations"]] == [x["name"] for x in a.doc.get("animations", [])] + [
        "speech"
    ]
    assert a.doc["nodes"] == b.doc["nodes"] and a.doc["meshes"] == b.doc["meshes"]
    assert s.report["source"] == "aligned" and s.report["frames"] == len(s.clip.times)
    words = [p["word"] for p in s.report["phones"] if p["word"]]
    assert list(dict.fromkeys(words)) == TEXT.split()


def test_lips_close_on_the_bilabial_and_open_on_vowels(spoken):
    r, _, s, _ = spoken
    gaps = _gaps(r, s.clip)
    t = s.clip.times
    widest = gaps.max()
    assert widest > 0.05, widest  # the mouth opens at all (5 % of its width)
    bilabials = [p for p in s.report["phones"] if p["phone"] in ("P", "B", "M")]
    assert bilabials  # "meters"
    for p in bilabials:
        c = 0.5 * (p["start"] + p["end"])
        near = np.abs(t - c) <= CLOSED_WITHIN_S + 0.5 / s.report["fps"]
        assert gaps[near].min() <= CLOSED_SHARE * widest, (p, gaps[near], widest)
    vowels = [p for p in s.report["phones"] if p["phone"] in ("AO", "EH", "OW", "AA", "AE", "AH")]
    opened = [gaps[np.argmin(np.abs(t - 0.5 * (p["start"] + p["end"])))] for p in vowels]
    assert np.mean(opened) > 0.3 * widest, (opened, widest)


def test_weights_out_is_a_live_link_take(spoken):
    _, _, s, d = spoken
    cap = read_capture(d / "w.csv")
    assert len(cap.times) >= len(s.clip.times) // 3 and not cap.unknown
    assert cap.weights.max() > 0.1  # the mouth moves in it


def test_text_alone_times_the_phones(spoken, tmp_path):
    _, rig_path, _, _ = spoken
    s = facebones.speak(rig_path, text="map of the moon")
    assert s.report["source"] == "text" and s.report["frames"] > 10
    assert {"M", "P"} <= {p["phone"] for p in s.report["phones"]}


def test_cli_speak_and_its_bad_input(spoken, tmp_path):
    r, rig_path, _, _ = spoken
    out, rep = tmp_path / "o.glb", tmp_path / "r.json"
    argv = ["speak", str(rig_path), str(AUDIO), "--text", TEXT, "-o", str(out), "--report", str(rep)]
    rc, text = run_forked(argv)
    assert rc == 0, text
    assert json.loads(rep.read_text())["clip"] == "speech" and out.is_file()
    rc, text = run_forked(["speak", str(out), str(AUDIO), "--text", TEXT, "-o", str(tmp_path / "p.glb")])
    assert rc == 2 and text.count("\n") == 1 and "--force" in text, text  # the clip name is taken
    no_vis = facebones.rig(corpus_file("mediapipe-canonical/canonical_face_model.obj"), clips=False)
    nv = no_vis.save(tmp_path / "nv.glb")
    rc, text = run_forked(["speak", str(nv), str(AUDIO), "-o", str(tmp_path / "q.glb")])
    assert rc == 2 and text.count("\n") == 1 and "--visemes" in text, text
    missing = tmp_path / "none.wav"
    rc, text = run_forked(["speak", str(rig_path), str(missing), "-o", str(tmp_path / "q.glb")])
    assert rc == 2 and text.count("\n") == 1, text
    rc, text = run_forked(["speak", str(rig_path), str(AUDIO), "-o", str(AUDIO)])
    assert rc == 2 and text.count("\n") == 1, text
    assert not (tmp_path / "q.glb").exists()


def test_api_errors_name_the_fix(spoken, tmp_path):
    _, rig_path, _, _ = spoken
    with pytest.raises(FacebonesError, match="--text"):
        facebones.speak(rig_path)
    with pytest.raises(FacebonesError, match=r"\.glb"):
        facebones.speak(rig_path, text="map", out=tmp_path / "x.obj")


def test_speech_sheet_has_a_labelled_cell_per_phone_and_shut_lips_for_pp(spoken, tmp_path):
    from PIL import Image

    from facebones.gltf_read import read_for_render
    from facebones.lipsync import clip_phones
    from facebones.render import pose_at, speech_sheet

    _, rig_path, _, _ = spoken
    out, png = tmp_path / "map.glb", tmp_path / "sheet.png"
    facebones.speak(rig_path, text="map", out=out)
    rc, text = run_forked(["render", str(out), "--speech-sheet", str(png), "--size", "120"])
    assert rc == 0, text
    phones = clip_phones(out, "speech")  # stored with the clip by speak
    said = [p for p in phones if p.phone != "SIL"]
    assert [(p.phone, p.word) for p in said] == [("M", "map"), ("AE", "map"), ("P", "map")]
    glb = read_for_render(out)
    img, cells = speech_sheet(glb, "speech", phones, cell=(120, 132))
    with Image.open(png) as im:
        assert im.size == img.size == (3 * 120, 132)
    assert [(c["phone"], c["visemes"]) for c in cells] == [("M", "PP"), ("AE", "aa"), ("P", "PP")]
    a = np.asarray(img).min(axis=2)
    for c, p in zip(cells, said, strict=True):
        assert p.start <= c["time"] <= p.end  # at its viseme's peak within the phone
        x0, y0, x1, y1 = c["box"]
        assert (a[y0 : y0 + 28, x0 + 2 : x1 - 2] < 100).sum() > 30  # a label is written in its band
        assert (a[y0 + 32 : y1, x0 + 2 : x1 - 2] < 250).mean() > 0.9  # the face fills the render
    # the lips, on the posed vertices: the gap between the middles of the upper and lower lip (the
    # rest vertices nearest the rig's lip landmarks, along the head's up axis)
    meta = glb["extras"]["facebones"]
    up = np.asarray(meta["frame"]["y_up"])
    rest = np.asarray(glb["V"])
    mid = [
        int(np.argmin(np.linalg.norm(rest - meta["landmarks"]["points"][k], axis=1)))
        for k in ("lip_upper", "lip_lower")
    ]
    gap = [float(np.subtract(*(pose_at(glb, "speech", c["time"])[mid] @ up))) for c in cells]
    rest_gap = float(np.subtract(*(rest[mid] @ up)))
    assert gap[0] < gap[1] and gap[2] < gap[1], gap  # PP closes more than aa
    assert gap[1] > rest_gap and max(gap[0], gap[2]) <= rest_gap + 1e-6, (gap, rest_gap)  # open, shut
    # a clip without phones (appended by other means) is refused in one line, nothing written
    from facebones.export import append_clips

    bare = tmp_path / "bare.glb"
    bare.write_bytes(append_clips(rig_path.read_bytes(), [facebones.speak(rig_path, text="map").clip]))
    png.unlink()
    rc, text = run_forked(["render", str(bare), "--speech-sheet", str(png)])
    assert rc == 2 and text.count("\n") == 1 and "facebones speak" in text and not png.exists(), text


def test_speech_gif_is_framed_on_the_face(spoken, tmp_path):
    from PIL import Image

    from facebones import render as rd
    from facebones.gltf_read import read_for_render

    _, _, _, d = spoken
    gif = tmp_path / "s.gif"
    argv = [
        "render",
        str(d / "spoken.glb"),
        "--gif",
        str(gif),
        "--clip",
        "speech",
        "--fps",
        "5",
        "--size",
        "96",
    ]
    rc, text = run_forked(argv)
    assert rc == 0, text
    glb = read_for_render(d / "spoken.glb")
    face = rd.animation_frames(glb, "speech", fps=5, size=(96, 96), frame="face")
    whole = rd.animation_frames(glb, "speech", fps=5, size=(96, 96))
    with Image.open(gif) as im:
        first = np.asarray(im.convert("RGB")).astype(int)
    # the GIF is the face-framed animation (up to its palette), where the face fills more of the frame
    assert np.abs(first - face[0]).mean() < 0.5 * np.abs(first - whole[0]).mean()
    covered = [float((f != 255).any(axis=2).mean()) for f in (face[0], whole[0])]
    assert covered[0] > covered[1] + 0.1, covered


def test_doctests():
    import doctest

    from facebones import lipsync

    res = doctest.testmod(lipsync, optionflags=doctest.ELLIPSIS)
    assert res.attempted >= 3 and res.failed == 0
