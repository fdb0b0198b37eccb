"""Capture readers (facebones.capture): Live Link Face CSV, JSON frames, glTF morph-weight animations."""

from __future__ import annotations

import doctest
import json
import logging

import numpy as np
import pygltflib as gl
import pytest

from facebones import capture as capture_mod
from facebones.arkit import ARKIT_NAMES
from facebones.capture import Capture, read_capture, resample, smooth
from facebones.errors import FacebonesError

# Live Link Face's header, in the app's order (which is not ARKit's: JawRight before JawLeft,
# MouthRight before MouthLeft), as in public takes.
LLF_SHAPES = (
    "EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,EyeLookOutLeft,EyeLookUpLeft,EyeSquintLeft,EyeWideLeft,"
    "EyeBlinkRight,EyeLookDownRight,EyeLookInRight,EyeLookOutRight,EyeLookUpRight,EyeSquintRight,"
    "EyeWideRight,JawForward,JawRight,JawLeft,JawOpen,MouthClose,MouthFunnel,MouthPucker,MouthRight,"
    "MouthLeft,MouthSmileLeft,MouthSmileRight,MouthFrownLeft,MouthFrownRight,MouthDimpleLeft,"
    "MouthDimpleRight,MouthStretchLeft,MouthStretchRight,MouthRollLower,MouthRollUpper,MouthShrugLower,"
    "MouthShrugUpper,MouthPressLeft,MouthPressRight,MouthLowerDownLeft,MouthLowerDownRight,"
    "MouthUpperUpLeft,MouthUpperUpRight,BrowDownLeft,BrowDownRight,BrowInnerUp,BrowOuterUpLeft,"
    "BrowOuterUpRight,CheekPuff,CheekSquintLeft,CheekSquintRight,NoseSneerLeft,NoseSneerRight,TongueOut"
).split(",")
LLF_ROT = (
    "HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll"
)
LLF_HEADER = ["Timecode", "BlendShapeCount", *LLF_SHAPES, *LLF_ROT.split(",")]
assert len(LLF_HEADER) == 63


def _tc(frame: int, rate: int, start=(12, 27, 47), sub: float = 0.169) -> str:
    """Timecode of ``frame`` frames after ``start`` at ``rate``, with a sub-frame fraction."""
    h, m, s = start
    total = ((h * 60 + m) * 60 + s) * rate + frame
    ff = total % rate
    secs = total // rate
    return f"{secs // 3600 % 24:02d}:{secs // 60 % 60:02d}:{secs % 60:02d}:{ff:02d}.{round(sub * 1000):03d}"


def _llf_csv(path, frames, rate=60, step=2, start_ff=47, seed=0):
    """A synthetic Live Link Face take: returns (weights by LLF name (T, 52), rotations (T, 9))."""
    rng = np.random.default_rng(seed)
    W = rng.uniform(0, 1, (frames, 52)).round(6)
    R = rng.uniform(-0.4, 0.4, (frames, 9)).round(6)
    lines = [",".join(LLF_HEADER)]
    for i in range(frames):
        values = ",".join(f"{x:.10f}" for x in (*W[i], *R[i]))
        lines.append(f"{_tc(start_ff + step * i, rate)},61,{values}")
    path.write_text("\n".join(lines) + "\n")
    return W, R


def test_live_link_csv_round_trip(tmp_path):
    p = tmp_path / "take.csv"
    W, R = _llf_csv(p, frames=40)  # FF 47, 49, ... crosses two second boundaries at a 60 fps timecode
    cap = read_capture(p)
    assert isinstance(cap, Capture) and cap.source == str(p)
    assert cap.fps == 60.0
    np.testing.assert_allclose(cap.times, np.arange(40) * 2 / 60, atol=1e-9)
    assert cap.times[0] == 0.0
    assert cap.present == ARKIT_NAMES and cap.unknown == ()
    for j, name in enumerate(LLF_SHAPES):  # matched by name, not by position
        arkit = name[0].lower() + name[1:]
        np.testing.assert_allclose(cap.column(arkit), W[:, j], atol=1e-9)
    assert cap.column("jawLeft")[3] == W[3, LLF_SHAPES.index("JawLeft")]
    assert cap.column("mouthRight")[5] == W[5, LLF_SHAPES.index("MouthRight")]
    np.testing.assert_allclose(cap.head, R[:, 0:3], atol=1e-9)
    np.testing.assert_allclose(cap.eyes[:, 0], R[:, 3:6], atol=1e-9)
    np.testing.assert_allclose(cap.eyes[:, 1], R[:, 6:9], atol=1e-9)
    assert cap.weights.shape == (40, 52) and cap.head.shape == (40, 3) and cap.eyes.shape == (40, 2, 3)


def test_zero_head_columns_mean_no_head(tmp_path):
    """The app writes zeros when Stream Head Rotation is off: no head rotation, not a rest pose."""
    p = tmp_path / "nohead.csv"
    rows = ["Timecode,BlendShapeCount,JawOpen,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll"]
    rows += [f"{_tc(i, 60)},61,0.5,0,0,0,0.1,-0.2,0.0" for i in range(3)]
    p.write_text("\n".join(rows))
    cap = read_capture(p)
    assert cap.head is None
    assert cap.eyes is not None and cap.eyes.shape == (3, 2, 3)
    np.testing.assert_allclose(cap.eyes[:, 0, 1], -0.2)
    np.testing.assert_allclose(cap.eyes[:, 1], 0.0)  # right-eye columns absent


def test_csv_with_only_jaw_open(tmp_path):
    p = tmp_path / "jaw.csv"
    p.write_text("Timecode,JawOpen\n01:00:00:00.000,0.25\n01:00:00:01.000,1.7\n01:00:00:02.000,-0.2\n")
    cap = read_capture(p)
    assert cap.present == ("jawOpen",)
    assert cap.head is None and cap.eyes is None and cap.unknown == ()
    np.testing.assert_allclose(cap.column("jawOpen"), [0.25, 1.0, 0.0])  # clipped to [0, 1]
    others = np.delete(cap.weights, ARKIT_NAMES.index("jawOpen"), axis=1)
    assert not others.any()
    # never crosses a second: the app's 60 fps timecode is assumed
    assert cap.fps == 60.0
    np.testing.assert_allclose(cap.times, [0, 1 / 60, 2 / 60])


def test_unknown_columns_listed_and_logged_once(tmp_path, caplog):
    p = tmp_path / "extra.csv"
    p.write_text(
        "Timecode,BlendShapeCount,JawOpen,Confidence,mouthSmile_L,Foo\n"
        "00:00:00:00.000,61,0.1,0.9,0.2,x\n00:00:00:01.000,61,0.2,0.9,0.3,y\n"
    )
    with caplog.at_level(logging.WARNING, logger="facebones.capture"):
        cap = read_capture(p)
    assert cap.unknown == ("Confidence", "Foo")
    assert cap.present == ("jawOpen", "mouthSmileLeft")
    warnings = [r for r in caplog.records if r.name == "facebones.capture"]
    assert len(warnings) == 1 and "Confidence, Foo" in warnings[0].getMessage()


def test_no_arkit_column_is_one_clear_error(tmp_path):
    p = tmp_path / "other.csv"
    p.write_text("Timecode,Smile,Blink\n00:00:00:00.000,0.1,0.2\n")
    with pytest.raises(FacebonesError) as e:
        read_capture(p)
    msg = str(e.value)
    assert str(p) in msg and "ARKit" in msg and "Smile" in msg and "\n" not in msg


@pytest.mark.parametrize(
    "bad_row, expect",
    [
        ("12:27:48:03.167,61,0.1,0.2", "expected 63 fields, got 4"),
        (
            "12:27:48:03.167,61," + ",".join(["0.1"] * 60) + ",abc",
            "column RightEyeRoll: 'abc' is not a number",
        ),
        ("12:27:48:03.167,61," + ",".join(["0.1"] * 60) + ",", "column RightEyeRoll: '' is not a number"),
        ("12:27:48," + "61," + ",".join(["0.1"] * 61), "bad timecode '12:27:48'"),
        ("12:27:48:01.167,61," + ",".join(["0.1"] * 61), "is not after the previous row's"),
    ],
)
def test_malformed_row_names_file_and_line(tmp_path, bad_row, expect):
    p = tmp_path / "capture.csv"
    _llf_csv(p, frames=4)  # frames on lines 2-5, FF 47, 49, 51, 53
    lines = p.read_text().splitlines()
    lines.insert(3, bad_row)  # becomes line 4
    if "not after" in expect:
        lines[3] = lines[1]  # a repeat of the first frame's timecode
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(FacebonesError) as e:
        read_capture(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:4: "), msg
    assert expect.split("'")[0] in msg and "\n" not in msg


def test_decreasing_time_names_the_line(tmp_path):
    p = tmp_path / "back.csv"
    p.write_text("Timecode,JawOpen\n00:00:01:00.000,0\n00:00:01:10.000,0\n00:00:01:05.000,0\n")
    with pytest.raises(FacebonesError, match=r"back\.csv:4: time .* is not after the previous row's"):
        read_capture(p)


@pytest.mark.parametrize("rate", [24, 25, 30, 50, 60])
def test_timecode_rate_inferred_from_frames(tmp_path, rate):
    p = tmp_path / f"r{rate}.csv"
    rows = ["Timecode,JawOpen"] + [f"{_tc(i, rate, start=(9, 59, 59), sub=0.5)},0.5" for i in range(rate + 5)]
    p.write_text("\n".join(rows))
    cap = read_capture(p)
    assert cap.fps == float(rate)
    np.testing.assert_allclose(cap.times, np.arange(rate + 5) / rate, atol=1e-9)  # across an hour boundary


def test_timecode_seconds_with_given_fps_and_subframes(tmp_path):
    p = tmp_path / "sub.csv"
    p.write_text("Timecode,JawOpen\n10:00:00:10.000,0\n10:00:00:10.500,0\n10:00:01:00.250,0\n")
    cap = read_capture(p, fps=30)
    assert cap.fps == 30.0
    np.testing.assert_allclose(cap.times, [0.0, 0.5 / 30, 1 + 0.25 / 30 - 10 / 30], atol=1e-9)
    with pytest.raises(FacebonesError, match=r"sub\.csv:2: frame 10 in the timecode, but fps is 10"):
        read_capture(p, fps=10)


def test_timecode_crosses_midnight(tmp_path):
    p = tmp_path / "midnight.csv"
    p.write_text(
        "Timecode,JawOpen\n23:59:59:58.000,0\n23:59:59:59.000,0\n00:00:00:00.000,0\n00:00:00:01.000,0\n"
    )
    cap = read_capture(p)
    np.testing.assert_allclose(cap.times, np.arange(4) / 60, atol=1e-9)


def test_drop_frame_timecode(tmp_path):
    p = tmp_path / "df.csv"
    # 29.97 drop-frame skips labels ;00 and ;01 at each minute but every tenth
    p.write_text("Timecode,JawOpen\n00:00:59;28,0\n00:00:59;29,0\n00:01:00;02,0\n")
    cap = read_capture(p, fps=30)
    np.testing.assert_allclose(cap.times, np.arange(3) * 1001 / 30000, atol=1e-9)


def test_rows_without_time_use_fps(tmp_path):
    p = tmp_path / "plain.csv"
    p.write_text("jawOpen,eyeBlink_L\n0.1,0\n0.2,1\n0.3,0\n")
    with pytest.raises(FacebonesError, match="no Timecode column.*fps"):
        read_capture(p)
    cap = read_capture(p, fps=25)
    np.testing.assert_allclose(cap.times, [0, 0.04, 0.08])
    assert cap.fps == 25.0 and cap.present == ("eyeBlinkLeft", "jawOpen")


@pytest.mark.parametrize(
    "text, expect",
    [
        ("", "is empty"),
        ("Timecode,JawOpen\n", "no frames"),
        ("[]", "no frames"),
        ('{"x": 1}', "list of frames"),
    ],
)
def test_empty_captures_are_errors(tmp_path, text, expect):
    p = tmp_path / ("c.json" if text.startswith(("[", "{")) else "c.csv")
    p.write_text(text)
    with pytest.raises(FacebonesError, match=expect):
        read_capture(p)


def test_blank_header_and_numpy_fps(tmp_path):
    p = tmp_path / "blank.csv"
    p.write_text(",,,\n , ,\n")
    with pytest.raises(FacebonesError, match="no header row"):
        read_capture(p)
    p.write_text("jawOpen\n0.5\n0.6\n")
    cap = read_capture(p, fps=np.int64(20))
    assert cap.fps == 20.0 and resample(cap, np.float32(40)).times.tolist() == [0.0, 0.025, 0.05]
    assert smooth(cap.weights, cap.times, np.int64(0)).shape == (2, 52)
    with pytest.raises(FacebonesError, match="fps must be a positive number"):
        read_capture(p, fps=float("nan"))


def test_missing_file_is_an_error(tmp_path):
    with pytest.raises(FacebonesError, match="no such capture file"):
        read_capture(tmp_path / "nope.csv")


def test_json_list_and_frames_forms(tmp_path):
    frames = [
        {"time": 2.0, "weights": {"jawOpen": 0.5, "EyeBlinkLeft": 1.0, "extra": 3}},
        {"time": 2.1, "weights": {"jawOpen": 0.7}},
        {"time": 2.2, "weights": {"jawOpen": 0.9, "eyeBlinkLeft": 0.2}},
    ]
    a = tmp_path / "list.json"
    a.write_text(json.dumps(frames))
    b = tmp_path / "frames.json"
    b.write_text(json.dumps({"fps": 10, "frames": frames}))
    for p in (a, b):
        cap = read_capture(p)
        np.testing.assert_allclose(cap.times, [0.0, 0.1, 0.2], atol=1e-12)
        np.testing.assert_allclose(cap.column("jawOpen"), [0.5, 0.7, 0.9])
        np.testing.assert_allclose(cap.column("eyeBlinkLeft"), [1.0, 0.0, 0.2])  # missing → 0
        assert cap.present == ("eyeBlinkLeft", "jawOpen") and cap.unknown == ("extra",)
        assert cap.fps == 10.0 and cap.head is None


def test_json_mediapipe_categories(tmp_path):
    def cats(jaw, blink):
        return [
            {"index": 0, "categoryName": "_neutral", "score": 0.9},
            {"index": 9, "categoryName": "eyeBlinkLeft", "score": blink},
            {"index": 25, "categoryName": "jawOpen", "score": jaw},
        ]

    frames = [
        {"time": 0.0, "categories": cats(0.1, 0.0)},
        {"timestamp_ms": 33.0, "faceBlendshapes": [{"categories": cats(0.2, 0.5), "headIndex": -1}]},
    ]
    p = tmp_path / "mp.json"
    p.write_text(json.dumps(frames))
    cap = read_capture(p)
    assert cap.unknown == ()  # _neutral ignored silently
    np.testing.assert_allclose(cap.times, [0.0, 0.033])
    np.testing.assert_allclose(cap.column("jawOpen"), [0.1, 0.2])
    np.testing.assert_allclose(cap.column("eyeBlinkLeft"), [0.0, 0.5])
    assert cap.fps == 30.0  # 1/0.033 snapped to the standard rate


def test_json_errors_name_the_frame(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(
        json.dumps([{"time": 0, "weights": {"jawOpen": 0}}, {"time": 0.1, "weights": {"jawOpen": "x"}}])
    )
    with pytest.raises(FacebonesError, match=r"bad\.json: frame 1: weight of jawOpen is 'x'"):
        read_capture(p)
    p.write_text(
        json.dumps([{"time": 1, "weights": {"jawOpen": 0}}, {"time": 0.5, "weights": {"jawOpen": 0}}])
    )
    with pytest.raises(FacebonesError, match=r"bad\.json: frame 1: time .* is not after"):
        read_capture(p)
    p.write_text(json.dumps([{"time": 0, "weights": {"smile": 1}}]))
    with pytest.raises(FacebonesError, match=r"no ARKit shape among its names \(smile\)"):
        read_capture(p)
    p.write_text("[{")
    with pytest.raises(FacebonesError, match=r"bad\.json:1: not valid JSON"):
        read_capture(p)


def test_json_head_and_no_time(tmp_path):
    p = tmp_path / "h.json"
    p.write_text(json.dumps([{"weights": {"jawOpen": 1}, "head": [0.1, 0.2, 0.3]}] * 3))
    with pytest.raises(FacebonesError, match='no "time"'):
        read_capture(p)
    cap = read_capture(p, fps=50)
    np.testing.assert_allclose(cap.times, [0, 0.02, 0.04])
    np.testing.assert_allclose(cap.head, [[0.1, 0.2, 0.3]] * 3)


# ---------------------------------------------------------------------------------------------
# glTF


def _gltf_capture(names, keys, values, interpolation="LINEAR") -> gl.GLTF2:
    """A one-triangle mesh with len(names) morph targets and one morph-weight animation."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    deltas = [np.full((3, 3), 0.01 * (k + 1), np.float32) for k in range(len(names))]
    t = np.asarray(keys, np.float32)
    out = np.asarray(values, np.float32).reshape(-1)
    chunks = [pos, *deltas, t, out]
    blob, views, accessors = b"", [], []
    for k, c in enumerate(chunks):
        views.append(gl.BufferView(buffer=0, byteOffset=len(blob), byteLength=c.nbytes))
        is_vec = c.ndim == 2
        accessors.append(
            gl.Accessor(
                bufferView=k,
                componentType=gl.FLOAT,
                count=len(c),
                type=gl.VEC3 if is_vec else gl.SCALAR,
                min=c.min(axis=0).tolist() if is_vec else [float(c.min())],
                max=c.max(axis=0).tolist() if is_vec else [float(c.max())],
            )
        )
        blob += c.tobytes()
    prim = gl.Primitive(
        attributes=gl.Attributes(POSITION=0),
        targets=[gl.Attributes(POSITION=1 + k) for k in range(len(names))],
    )
    n = len(chunks)
    g = gl.GLTF2(
        scene=0,
        scenes=[gl.Scene(nodes=[0])],
        nodes=[gl.Node(mesh=0, name="face")],
        meshes=[gl.Mesh(primitives=[prim], weights=[0.0] * len(names), extras={"targetNames": list(names)})],
        buffers=[gl.Buffer(byteLength=len(blob))],
        bufferViews=views,
        accessors=accessors,
        animations=[
            gl.Animation(
                name="take",
                samplers=[gl.AnimationSampler(input=n - 2, output=n - 1, interpolation=interpolation)],
                channels=[
                    gl.AnimationChannel(sampler=0, target=gl.AnimationChannelTarget(node=0, path="weights"))
                ],
            )
        ],
    )
    g.set_binary_blob(blob)
    return g


NAMES = ("jawOpen", "eyeBlinkLeft", "wrinkle")
KEYS = [1.0, 1.5, 2.0]
VALUES = [[0.0, 1.0, 0.3], [0.5, 0.0, 0.3], [1.0, 0.25, 0.3]]


def test_glb_morph_weight_animation(tmp_path, caplog):
    p = tmp_path / "anim.glb"
    _gltf_capture(NAMES, KEYS, VALUES).save_binary(str(p))
    with caplog.at_level(logging.WARNING, logger="facebones.capture"):
        cap = read_capture(p)
    np.testing.assert_allclose(cap.times, [0.0, 0.5, 1.0])  # clip time 0 is the first key
    np.testing.assert_allclose(cap.column("jawOpen"), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(cap.column("eyeBlinkLeft"), [1.0, 0.0, 0.25])
    assert cap.present == ("eyeBlinkLeft", "jawOpen") and cap.unknown == ("wrinkle",)
    assert cap.fps == 2.0 and cap.head is None
    assert "wrinkle" in caplog.text


def test_gltf_text_file_with_embedded_buffer(tmp_path):
    p = tmp_path / "anim.gltf"
    g = _gltf_capture(NAMES, KEYS, VALUES)
    g.convert_buffers(gl.BufferFormat.DATAURI)
    g.save_json(str(p))
    cap = read_capture(p)
    np.testing.assert_allclose(cap.column("jawOpen"), [0.0, 0.5, 1.0])


def test_glb_cubicspline_takes_the_value_part(tmp_path):
    p = tmp_path / "cubic.glb"
    v = np.asarray(VALUES)
    packed = np.stack([v * 0 + 9.0, v, v * 0 - 9.0], axis=1)  # in-tangent, value, out-tangent per key
    _gltf_capture(NAMES, KEYS, packed, "CUBICSPLINE").save_binary(str(p))
    cap = read_capture(p)
    np.testing.assert_allclose(cap.column("jawOpen"), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(cap.column("eyeBlinkLeft"), [1.0, 0.0, 0.25])


def test_glb_step_holds_each_key(tmp_path):
    p = tmp_path / "step.glb"
    _gltf_capture(NAMES, KEYS, VALUES, "STEP").save_binary(str(p))
    cap = read_capture(p, fps=10)
    np.testing.assert_allclose(cap.times, np.arange(11) / 10, atol=1e-6)
    np.testing.assert_allclose(cap.column("jawOpen"), [0.0] * 5 + [0.5] * 5 + [1.0], atol=1e-6)
    # linear resampling of the held samples stays a step within one sample
    assert resample(cap, 10).column("jawOpen")[4] == pytest.approx(0.0, abs=1e-9)


def test_glb_without_arkit_names_or_animation(tmp_path):
    p = tmp_path / "plain.glb"
    _gltf_capture(("a", "b"), KEYS, np.zeros((3, 2))).save_binary(str(p))
    with pytest.raises(
        FacebonesError, match=r"no ARKit shape among its morph targets in mesh.extras.targetNames \(a, b\)"
    ):
        read_capture(p)
    g = _gltf_capture(NAMES, KEYS, VALUES)
    g.animations = []
    g.save_binary(str(p))
    with pytest.raises(FacebonesError, match="no animation channel with path 'weights'"):
        read_capture(p)


def test_content_sniffing_without_suffix(tmp_path):
    glb = tmp_path / "anim.capture"
    _gltf_capture(NAMES, KEYS, VALUES).save_binary(str(glb))
    assert read_capture(glb).present == ("eyeBlinkLeft", "jawOpen")
    js = tmp_path / "frames.txt"
    js.write_text(json.dumps([{"time": 0, "weights": {"jawOpen": 1}}]))
    assert read_capture(js).present == ("jawOpen",)
    cs = tmp_path / "take.dat"
    cs.write_text("Timecode,JawOpen\n00:00:00:00.000,1\n")
    assert read_capture(cs).present == ("jawOpen",)


# ---------------------------------------------------------------------------------------------
# resample / smooth


def _cap(times, weights, head=None, eyes=None):
    return Capture(np.asarray(times, float), np.asarray(weights, float), (), head, eyes, 30.0, (), "test")


def test_resample_invariants():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.01, 0.05, 50))
    t -= t[0]
    const = np.full((50, 52), 0.3)
    cap = _cap(t, const, head=np.full((50, 3), 0.2), eyes=np.full((50, 2, 3), -0.1))
    r = resample(cap, 60)
    assert r.times[0] == 0.0 and r.fps == 60.0
    np.testing.assert_allclose(np.diff(r.times), 1 / 60)
    assert r.times[-1] <= t[-1] + 1e-9 and t[-1] - r.times[-1] < 1 / 60
    np.testing.assert_allclose(r.weights, 0.3)
    np.testing.assert_allclose(r.head, 0.2)
    np.testing.assert_allclose(r.eyes, -0.1)
    # linear ramps are reproduced exactly
    ramp = np.tile(t[:, None] / t[-1], (1, 52))
    np.testing.assert_allclose(
        resample(_cap(t, ramp), 25).weights[:, 0], resample(_cap(t, ramp), 25).times / t[-1]
    )


def test_resample_angles_across_pi():
    head = np.array([[np.pi - 0.1, 0, 0], [-np.pi + 0.1, 0, 0]])
    r = resample(_cap([0.0, 1.0], np.zeros((2, 52)), head=head), 2)
    np.testing.assert_allclose(abs(r.head[1, 0]), np.pi, atol=1e-9)  # through ±pi, not through 0


def test_resample_single_frame_and_bad_fps():
    r = resample(_cap([0.0], np.full((1, 52), 0.5)), 30)
    assert r.times.tolist() == [0.0] and r.weights.shape == (1, 52)
    with pytest.raises(FacebonesError, match="fps"):
        resample(r, 0)


def test_smooth_invariants():
    rng = np.random.default_rng(2)
    t = np.sort(rng.uniform(0, 2, 120))
    w = rng.uniform(0, 1, (120, 52))
    same = smooth(w, t, 0)
    assert same is not w and np.array_equal(same, w)  # s = 0: unchanged
    np.testing.assert_allclose(smooth(np.full((120, 52), 0.7), t, 0.05), 0.7)  # constant stays constant
    s = smooth(w, t, 0.05)
    assert s.shape == w.shape and s.min() >= 0 and s.max() <= 1
    assert np.abs(np.diff(s, axis=0)).mean() < 0.5 * np.abs(np.diff(w, axis=0)).mean()  # less jitter
    eyes = rng.uniform(-1, 1, (120, 2, 3))
    assert smooth(eyes, t, 0.1).shape == (120, 2, 3)
    with pytest.raises(FacebonesError):
        smooth(w, t[:-1], 0.1)
    with pytest.raises(FacebonesError):
        smooth(w, t, -1)


def test_docstring_examples():
    res = doctest.testmod(capture_mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert res.attempted > 5 and res.failed == 0
