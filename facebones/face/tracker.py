"""A tracker's eye on a rig: MediaPipe's blendshape scores of rendered expressions.

A face tracker is the audience a face rig is made for: if MediaPipe's Face Landmarker, shown a
render of the rig's *happiness*, scores ``mouthSmile`` and ``cheekSquint`` higher than on the
neutral render, the smile reads. This module runs that tracker on grey renders:

1. BlazeFace (the detectors of :mod:`.detect`) finds the face; the square region around it, enlarged
   1.5x and rotated so the eyes are level, is cut out at 256 px (MediaPipe's
   ``face_detection_front_detection_to_roi``), and Face Mesh V2 (``face_landmarks_detector.tflite``,
   478 points with irises, input RGB in [0, 1]) finds the landmarks. A second pass re-centres the
   region on the first landmarks, as MediaPipe's tracking does from one video frame to the next.
2. The blendshape model (``face_blendshapes.tflite``, MediaPipe's "Blendshape V2") reads x and y of
   146 of the 478 landmarks (:data:`BLENDSHAPE_SUBSET`, MediaPipe's ``kLandmarksSubsetIdxs`` of
   ``face_blendshapes_graph.cc``) in image pixels and gives 52 scores in [0, 1]: ``_neutral`` and 51
   ARKit shapes (every ARKit name but ``tongueOut``), in :data:`BLENDSHAPE_NAMES` order. The model
   normalises the points itself: scores are unchanged (to 1e-5) when the points are shifted or
   scaled, so pixels of the whole image or of the crop give the same answer. Its ``Left`` / ``Right``
   are the person's own sides on an unmirrored image (ICT's ``eyeBlink_L`` shape raises
   ``eyeBlinkLeft``), as in ARKit and in the rigs' morph names.

:func:`blendshapes` scores one image; :func:`read_expressions` renders a rig's neutral and each
emotion clip's apex from the front in the head frame and says whether each emotion's signature
(:data:`SIGNATURES`) rises most (:func:`judge_emotions`); :func:`read_morphs` asks whether each
``--arkit`` morph target raises its own score most (:func:`morph_verdict`); :func:`read_poses` is the
common core on plain vertex arrays (an artist's reference expression, a morph, a pose).

The renders (:func:`facebones.render.render_view`) are shaded in the parts' colours on mid-grey,
without hair and lash cards (:data:`facebones.topology.HIDDEN_FROM_DETECTOR`), with an iris and a
pupil painted on each eyeball (:func:`eye_colours`: a tracker reads gaze and eye opening by the
iris); the camera looks at the face from the front and is re-framed on the tracker's landmarks of
the rest render (:data:`FACE_SHARE`), then kept for every pose. The models come with the package
(``facebones/data/models/README.md``); the interpreters are cached per process by :mod:`.detect`.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from facebones.errors import FacebonesError

from . import detect as _dt

__all__ = [
    "BLENDSHAPE_NAMES",
    "BLENDSHAPE_SUBSET",
    "SIGNATURES",
    "Tracked",
    "track",
    "blendshapes",
    "shape_rises",
    "judge_emotions",
    "morph_verdict",
    "eye_colours",
    "read_poses",
    "read_expressions",
    "read_morphs",
    "face_camera",
]

log = logging.getLogger(__name__)

_LANDMARK_MODEL = "face_landmarks_detector.tflite"
_BLENDSHAPE_MODEL = "face_blendshapes.tflite"
_LANDMARK_SIZE = 256  # Face Mesh V2's input: 1x256x256x3 float, RGB in [0, 1]
_N_LANDMARKS = 478  # 468 mesh points + 5 per iris
_PASSES = 2  # detection region, then the region of the first landmarks (MediaPipe's tracking step)
_MIN_DETECTION = 0.5  # MediaPipe FaceLandmarker's default min_face_detection_confidence
_BACKGROUND = 0.5  # grey of the padding around a non-square image and outside it in a crop

#: MediaPipe's ``kLandmarksSubsetIdxs`` (face_blendshapes_graph.cc): the 146 of the 478 landmarks the
#: blendshape model reads, in its input order (the last ten are the irises, 468-477).
BLENDSHAPE_SUBSET: tuple[int, ...] = (
    0, 1, 4, 5, 6, 7, 8, 10, 13, 14, 17, 21, 33, 37, 39, 40, 46, 52, 53, 54, 55, 58, 61, 63, 65, 66, 67,
    70, 78, 80, 81, 82, 84, 87, 88, 91, 93, 95, 103, 105, 107, 109, 127, 132, 133, 136, 144, 145, 146,
    148, 149, 150, 152, 153, 154, 155, 157, 158, 159, 160, 161, 162, 163, 168, 172, 173, 176, 178, 181,
    185, 191, 195, 197, 234, 246, 249, 251, 263, 267, 269, 270, 276, 282, 283, 284, 285, 288, 291, 293,
    295, 296, 297, 300, 308, 310, 311, 312, 314, 317, 318, 321, 323, 324, 332, 334, 336, 338, 356, 361,
    362, 365, 373, 374, 375, 377, 378, 379, 380, 381, 382, 384, 385, 386, 387, 388, 389, 390, 397, 398,
    400, 402, 405, 409, 415, 454, 466, 468, 469, 470, 471, 472, 473, 474, 475, 476, 477,
)  # fmt: skip
assert len(BLENDSHAPE_SUBSET) == 146

#: The blendshape model's 52 outputs in order (MediaPipe's ``kBlendshapeNames``): ``_neutral`` and the
#: ARKit names in Apple's alphabetical order without ``tongueOut``.
BLENDSHAPE_NAMES: tuple[str, ...] = (
    "_neutral", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "eyeBlinkLeft", "eyeBlinkRight", "eyeLookDownLeft",
    "eyeLookDownRight", "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft", "eyeLookOutRight",
    "eyeLookUpLeft", "eyeLookUpRight", "eyeSquintLeft", "eyeSquintRight", "eyeWideLeft", "eyeWideRight",
    "jawForward", "jawLeft", "jawOpen", "jawRight", "mouthClose", "mouthDimpleLeft", "mouthDimpleRight",
    "mouthFrownLeft", "mouthFrownRight", "mouthFunnel", "mouthLeft", "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthPressLeft", "mouthPressRight", "mouthPucker", "mouthRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthSmileLeft",
    "mouthSmileRight", "mouthStretchLeft", "mouthStretchRight", "mouthUpperUpLeft", "mouthUpperUpRight",
    "noseSneerLeft", "noseSneerRight",
)  # fmt: skip
assert len(BLENDSHAPE_NAMES) == 52

#: The shapes a tracker must see rise for each emotion: the ARKit shapes of the emotion's defining
#: FACS units (Ekman & Friesen's EMFACS prototypes, the recipes of ``expressions/emfacs.json``:
#: happiness AU6+12, surprise 1+2+5+26, anger 4+7+23/24, disgust 9+10, fear 1+5+20, sadness 1+15).
#: A name without a side stands for the mean of its ``Left`` and ``Right`` scores.
SIGNATURES: dict[str, tuple[str, ...]] = {
    "happiness": ("mouthSmile", "cheekSquint"),
    "surprise": ("browInnerUp", "browOuterUp", "eyeWide", "jawOpen"),
    "anger": ("browDown", "mouthPress", "eyeSquint"),
    "disgust": ("noseSneer", "mouthUpperUp"),
    "fear": ("browInnerUp", "eyeWide", "mouthStretch"),
    "sadness": ("browInnerUp", "mouthFrown"),
}

#: An emotion reads only when its signature's mean score rises by at least this much over the neutral
#: (scores are 0..1). Value: over three times the largest change of a signature's mean between
#: renders of the same still face (Lee Perry-Smith's scan, a head outside the benchmarks, re-framed
#: renders at 288 / 320 / 352 px: 0.015), so render noise never reads as an emotion.
MIN_RISE = 0.05
#: A morph reads as itself when its own output's rise is the largest of the 51 and at least this:
#: 1.5 times the largest change of a single output between those renders (0.065, eyeLookInRight).
MIN_OUTPUT_RISE = 0.1
#: ``in_top`` of :func:`read_morphs` counts the morphs whose own rise is among the TOP_K largest.
TOP_K = 3
#: Risers listed per pose in the result.
N_TOP = 5
#: Render size of the reading: with the face re-framed to :data:`FACE_SHARE`, MediaPipe's 1.5x crop
#: is 288 px, just above Face Mesh V2's 256 px input (the crop is never upsampled).
READ_SIZE = 320
#: Border of the first, face-framed render (:func:`face_camera`, share of the image size each side)
#: in which the tracker finds the face before the camera is re-framed on its landmarks.
READ_MARGIN = 0.12
#: Angular radius of the iris on the eyeball, seen from its centre: asin(5.85 / 12) for the adult
#: iris's 11.7 mm visible diameter (white-to-white, Rüfer et al. 2005) on a 12 mm eyeball radius
#: (axial length about 24 mm, Bekerman et al. 2014).
IRIS_ANGLE = math.asin(5.85 / 12.0)
#: ... and of a 4 mm pupil (the middle of its 2-8 mm range).
PUPIL_ANGLE = math.asin(2.0 / 12.0)
#: The reading's camera is re-framed on the tracker's landmarks of the rest render so that they span
#: this share of the image: MediaPipe crops 1.5x the landmarks' box, which then fills 0.9 of the
#: picture (about 290 px of a 320 px render for the model's 256 px input: no upsampling).
FACE_SHARE = 0.6
_GREY = (128, 128, 128)


# ----------------------------------------------------------------------------- one image


@dataclass(frozen=True)
class Tracked:
    """What the tracker sees in one image.

    Attributes
    ----------
    scores : dict
        ``{name: score}`` for the 51 ARKit names of :data:`BLENDSHAPE_NAMES` (``_neutral`` left out),
        each in [0, 1].
    neutral : float
        The model's ``_neutral`` output.
    landmarks : (478, 3) float
        Face Mesh V2 landmarks: x, y in pixels of the input image (y down), z relative depth in
        crop pixels.
    presence : float
        The landmark model's face-presence probability.
    detection : float
        BlazeFace's score.
    """

    scores: dict
    neutral: float
    landmarks: np.ndarray
    presence: float
    detection: float


def _invoke(name: str, x: np.ndarray) -> list[np.ndarray]:
    """Run a shipped model (interpreter cached by :mod:`.detect`); outputs in the model's order."""
    it = _dt._interpreter(name)
    with _dt._lock:
        it.set_tensor(it.get_input_details()[0]["index"], np.ascontiguousarray(x, dtype=np.float32))
        it.invoke()
        return [it.get_tensor(d["index"]).copy() for d in it.get_output_details()]


def _as_float_image(image) -> tuple[np.ndarray, tuple[int, int]]:
    """(H, W) or (H, W, 3|4) uint8 / float → square (s, s, 3) float32 in [0, 1] (padded with grey)
    and the pixel offset ``(x, y)`` of the picture in the square."""
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = a[..., :3]
    elif a.ndim == 2:
        a = a[..., None]
    else:
        raise FacebonesError(f"image must be (H, W) grey or (H, W, 3) RGB, got shape {a.shape}")
    if min(a.shape[:2]) < 16:
        raise FacebonesError(f"image must be at least 16 x 16 pixels, got {a.shape[1]} x {a.shape[0]}")
    if a.dtype == np.uint8:
        f = a.astype(np.float32) / 255.0
    elif np.issubdtype(a.dtype, np.floating):
        f = a.astype(np.float32)
        if not np.all(np.isfinite(f)) or f.min() < 0 or f.max() > 1:
            raise FacebonesError("a float image must hold finite values in [0, 1]")
    else:
        raise FacebonesError(f"image must be uint8 (0..255) or float (0..1), got {a.dtype}")
    f = np.repeat(f, 3, axis=2) if f.shape[2] == 1 else f
    h, w = f.shape[:2]
    s = max(h, w)
    if h != w:
        oy, ox = (s - h) // 2, (s - w) // 2
        out = np.full((s, s, 3), _BACKGROUND, np.float32)
        out[oy : oy + h, ox : ox + w] = f
        return out, (ox, oy)
    return f, (0, 0)


def _crop(img: np.ndarray, cx: float, cy: float, side: float, ex: np.ndarray) -> np.ndarray:
    """The ``side`` px square centred on pixel ``(cx, cy)`` of ``img`` (s, s, 3 uint8), its x axis
    along the unit image direction ``ex``, resampled bilinearly to the landmark model's 256 px (grey
    outside), as float32 RGB in [0, 1].

    Pillow's affine transform samples the input at ``A (j + 0.5, i + 0.5) + c`` for output pixel
    ``(j, i)`` (pixel centres at ``i + 0.5``), so ``A = side / n [ex ey]`` and ``c`` is the square's
    corner."""
    from PIL import Image

    n = _LANDMARK_SIZE
    ey = np.array([-ex[1], ex[0]])
    k = side / n
    x0 = cx - side / 2 * (ex[0] + ey[0])
    y0 = cy - side / 2 * (ex[1] + ey[1])
    grey = int(round(255 * _BACKGROUND))
    out = Image.fromarray(img).transform(
        (n, n),
        Image.AFFINE,
        (k * ex[0], k * ey[0], x0, k * ex[1], k * ey[1], y0),
        resample=Image.BILINEAR,
        fillcolor=(grey, grey, grey),
    )
    return np.asarray(out, dtype=np.float32) / 255.0


def track(image) -> Tracked | None:
    """Run MediaPipe's face landmarker and blendshape models on one image.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
        A grey or RGB picture (uint8 0..255 or float 0..1), e.g. a render of a head; a non-square
        image is padded to a square with mid-grey.

    Returns
    -------
    Tracked or None
        None when no face is found: no BlazeFace detection scores 0.5 (MediaPipe's default
        ``min_face_detection_confidence``) or the landmark model's face presence is below 0.5.

    Raises
    ------
    FacebonesError
        An image of the wrong shape, type or range.

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face.tracker import track
    >>> track(np.zeros((128, 96, 3), np.uint8)) is None  # black: no face
    True
    """
    img, offset = _as_float_image(image)
    img8 = np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)
    grey = img.mean(axis=2)
    best = None
    for kind in _dt._DETECTORS:
        d = _dt._detect(grey, kind)
        if d is not None and (best is None or d[0] > best[0]):
            best = d
    if best is None or best[0] < _MIN_DETECTION:
        return None
    score, box, kp = best
    ex = kp[1] - kp[0]  # keypoint 0: right eye, 1: left eye (the person's)
    ex = ex / max(float(np.linalg.norm(ex)), 1e-12)
    cx, cy, side = float(box[0]), float(box[1]), _dt._ROI_SCALE * float(max(box[2], box[3]))
    for _ in range(_PASSES):
        out = _invoke(_LANDMARK_MODEL, _crop(img8, cx, cy, side, ex)[None])
        pts = out[0].reshape(_N_LANDMARKS, 3).astype(np.float64)
        presence = 1.0 / (1.0 + math.exp(-float(np.clip(out[1].ravel()[0], -100, 100))))
        ey = np.array([-ex[1], ex[0]])
        u, w = pts[:, 0] / _LANDMARK_SIZE - 0.5, pts[:, 1] / _LANDMARK_SIZE - 0.5
        xy = np.column_stack([cx + side * (u * ex[0] + w * ey[0]), cy + side * (u * ex[1] + w * ey[1])])
        cx, cy, side, ex = _dt._roi_from_landmarks(xy[:468])
    if presence < _dt._MIN_PRESENCE:
        return None
    s = _invoke(_BLENDSHAPE_MODEL, xy[list(BLENDSHAPE_SUBSET)][None].astype(np.float32))[0].ravel()
    scores = {n: float(v) for n, v in zip(BLENDSHAPE_NAMES[1:], s[1:], strict=True)}
    pts[:, :2] = xy - np.asarray(offset, dtype=np.float64)
    return Tracked(scores, float(s[0]), pts, float(presence), float(score))


def blendshapes(image) -> dict[str, float] | None:
    """The 51 ARKit blendshape scores MediaPipe's tracker gives a picture of a face.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array
        Grey or RGB, uint8 or float in [0, 1] (e.g. :func:`facebones.render.render_view`'s output).

    Returns
    -------
    dict or None
        ``{ARKit name: score in [0, 1]}`` (every ARKit name but ``tongueOut``, which the model
        lacks), or None when the image shows no face (:func:`track`).

    Raises
    ------
    FacebonesError
        An image of the wrong shape, type or range.

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face.tracker import blendshapes
    >>> blendshapes(np.full((256, 256), 128, np.uint8)) is None  # a blank picture has no face
    True
    """
    t = track(image)
    return None if t is None else t.scores


# ----------------------------------------------------------------------------- judging


def _base(name: str) -> str:
    for side in ("Left", "Right"):
        if name.endswith(side):
            return name[: -len(side)]
    return name


def shape_rises(neutral: Mapping[str, float], pose: Mapping[str, float]) -> dict[str, float]:
    """Per-shape rise ``pose - neutral`` with the two sides of a shape merged (their mean).

    Returns
    -------
    dict
        ``{shape: rise}`` for the 30 shapes of the tracker's 51 outputs (``mouthSmile`` for
        ``mouthSmileLeft`` and ``mouthSmileRight``, ``jawOpen`` as is).

    Examples
    --------
    >>> from facebones.face.tracker import shape_rises
    >>> shape_rises({"jawOpen": 0.1, "eyeBlinkLeft": 0.0, "eyeBlinkRight": 0.2},
    ...             {"jawOpen": 0.5, "eyeBlinkLeft": 0.6, "eyeBlinkRight": 0.2})
    {'jawOpen': 0.4, 'eyeBlink': 0.3}
    """
    acc: dict[str, list[float]] = {}
    for n, v in pose.items():
        acc.setdefault(_base(n), []).append(float(v) - float(neutral[n]))
    return {k: float(np.mean(v)) for k, v in acc.items()}


def judge_emotions(rises: Mapping[str, float]) -> dict:
    """Which emotion a set of shape rises reads as.

    The rule: an emotion's *signature rise* is the mean rise of its :data:`SIGNATURES` shapes; the
    expression reads as the emotion whose signature rise is the largest of the six, when that rise
    is at least :data:`MIN_RISE` (else it reads as none). The same rule reads the artists' reference
    expressions in ``bench/bench_tracker.py``.

    Parameters
    ----------
    rises : dict
        :func:`shape_rises` of the expression against the neutral.

    Returns
    -------
    dict
        ``signature_rise`` ``{emotion: mean rise}``, ``margin`` ``{emotion: its signature rise minus
        the largest of the five others}`` (positive for the one that is largest), ``read_as`` (an
        emotion or None) and ``top`` (the :data:`N_TOP` largest shape rises, ``[[shape, rise], ...]``).

    Examples
    --------
    >>> from facebones.face.tracker import judge_emotions
    >>> judge_emotions({"mouthSmile": 0.8, "cheekSquint": 0.3, "jawOpen": 0.1})["read_as"]
    'happiness'
    >>> judge_emotions({"mouthSmile": 0.04})["read_as"] is None  # below MIN_RISE
    True
    """
    sig = {e: float(np.mean([rises.get(x, 0.0) for x in S])) for e, S in SIGNATURES.items()}
    margin = {e: v - max(w for f, w in sig.items() if f != e) for e, v in sig.items()}
    best = max(sig, key=sig.__getitem__)
    top = sorted(rises.items(), key=lambda kv: -kv[1])[:N_TOP]
    return {
        "signature_rise": {e: round(v, 4) for e, v in sig.items()},
        "margin": {e: round(v, 4) for e, v in margin.items()},
        "read_as": best if sig[best] >= MIN_RISE and margin[best] > 0 else None,
        "top": [[k, round(v, 4)] for k, v in top],
    }


def morph_verdict(rise: Mapping[str, float], name: str) -> dict:
    """Does a single ARKit shape read as itself? Its own output's rank among the 51 rises.

    Parameters
    ----------
    rise : dict
        ``{output: score rise}`` of the shape's render over the neutral's (:func:`read_poses`'s
        ``rise``), the 51 outputs of :data:`BLENDSHAPE_NAMES`.
    name : str
        The shape's ARKit name (e.g. ``"eyeBlinkLeft"``: the person's left).

    Returns
    -------
    dict
        ``rank`` (1: its own output rose most), ``own_rise``, ``reads`` (rank 1 and a rise of at least
        :data:`MIN_OUTPUT_RISE`), ``in_top`` (rank within :data:`TOP_K`, same floor) and ``top``
        (the :data:`N_TOP` largest rises, ``[[output, rise], ...]``).

    Examples
    --------
    >>> from facebones.face.tracker import morph_verdict
    >>> v = morph_verdict({"jawOpen": 0.6, "mouthFunnel": 0.2, "eyeBlinkLeft": 0.0}, "jawOpen")
    >>> v["rank"], v["reads"]
    (1, True)
    """
    if name not in rise:
        raise FacebonesError(f"{name!r} is not one of the tracker's outputs")
    order = sorted(rise.items(), key=lambda kv: -kv[1])
    rank = 1 + [k for k, _ in order].index(name)
    own = float(rise[name])
    return {
        "reads": rank == 1 and own >= MIN_OUTPUT_RISE,
        "in_top": rank <= TOP_K and own >= MIN_OUTPUT_RISE,
        "rank": rank,
        "own_rise": round(own, 4),
        "top": [[k, round(float(v), 4)] for k, v in order[:N_TOP]],
    }


# ----------------------------------------------------------------------------- meshes and rigs


def _parts_of(parts) -> list:
    """Drawn parts for render_view: ``[(name, F)]`` or triangle arrays (hair-like cards left out)."""
    from facebones.topology import HIDDEN_FROM_DETECTOR

    if isinstance(parts, np.ndarray):
        return [parts]
    out = []
    for p in parts:
        if isinstance(p, Sequence) and len(p) == 2 and isinstance(p[0], str):
            if any(h in p[0].lower() for h in HIDDEN_FROM_DETECTOR):
                continue
        out.append(p)
    return out


def eye_colours(V: np.ndarray, parts, R: np.ndarray | None = None) -> np.ndarray | None:
    """Per-vertex colours that paint an iris and a pupil on each eyeball, for a grey render to show
    where the eyes look and how wide they open (a tracker reads the eyes by their irises; the parts'
    flat colours leave eyeballs white).

    The eyeballs are the near-spheres :func:`facebones.topology.classify_parts` finds (in the head
    frame ``R``); on each, the vertices within :data:`IRIS_ANGLE` of the frame's forward axis, seen
    from the sphere's centre, get the iris colour and those within :data:`PUPIL_ANGLE` the pupil's
    (the colours of the exported ``iris`` / ``pupil`` materials). The caps ride with their vertices,
    so a gaze shape turns them.

    Parameters
    ----------
    V : (n, 3) float
        Rest positions.
    parts : sequence
        ``[(name, F)]`` or triangle arrays.
    R : (3, 3) float, optional
        Head frame (rows width, up, forward); identity by default.

    Returns
    -------
    (n, 3) float or None
        sRGB colours in [0, 1] for :func:`facebones.render.render_view`'s ``vertex_colours``, or None
        when no pair of eyeballs is found.

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face.tracker import eye_colours
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    >>> eye_colours(V, [("skin", np.array([[0, 1, 2]]))]) is None  # no eyeballs
    True
    """
    from facebones import render as rd
    from facebones import topology as tp
    from facebones.constants import WELD_TOL
    from facebones.export import part_colour

    V = np.asarray(V, dtype=np.float64)
    R = np.eye(3) if R is None else np.asarray(R, dtype=np.float64)
    F, C = rd._faces_and_colours(parts, len(V))
    if len(F) == 0:
        return None
    P = V @ R.T
    size = float(np.linalg.norm(np.ptp(P[np.unique(F)], axis=0)))
    pa = tp.classify_parts(P, F, size, WELD_TOL * size)
    if len(pa.eye_centres) < 2:
        return None
    out = rd._vertex_base_colours(F, C, len(V))
    role = pa.role[pa.rep]
    iris, pupil = (rd._srgb(part_colour(n)[0][:3]) for n in ("iris", "pupil"))
    for side, code in (("L", tp.EYE_L), ("R", tp.EYE_R)):
        idx = np.flatnonzero(role == code)
        d = P[idx] - pa.eye_centres[side]
        cos = d[:, 2] / np.maximum(np.linalg.norm(d, axis=1), 1e-30)
        out[idx[cos >= math.cos(IRIS_ANGLE)]] = iris
        out[idx[cos >= math.cos(PUPIL_ANGLE)]] = pupil
    return out


def _rig_eyes(glb: Mapping, R) -> np.ndarray | None:
    """:func:`eye_colours` of a rig's rest pose in its head frame."""
    from facebones.render import _head_frame

    return eye_colours(np.asarray(glb["V"], dtype=np.float64), glb["parts"], _head_frame(dict(glb), R))


def face_camera(glb: Mapping, R: np.ndarray | None = None, size: int = READ_SIZE):
    """The front camera of a reading: framed on the face (:func:`facebones.render.face_fit`) in the
    head frame ``R`` (default: the frame stored in the rig, else identity), ``size`` px square.

    Returns
    -------
    facebones.render.Camera

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face.tracker import face_camera
    >>> V = np.random.default_rng(0).normal(size=(50, 3))
    >>> face_camera({"V": V, "parts": [("skin", np.array([[0, 1, 2]]))]}, size=256).size
    (256, 256)
    """
    from facebones import render as rd

    R = rd._head_frame(dict(glb), R)
    fit, _ = rd.face_fit(dict(glb), R)
    return rd.make_camera(fit, "front", (int(size), int(size)), R, margin=READ_MARGIN)


def _reframe(camera, xy: np.ndarray):
    """The camera of the same view whose image shows the face landmarks ``xy`` (k, 2), pixels of
    ``camera``'s image, centred and :data:`FACE_SHARE` of the image size across (their longer side)."""
    from facebones.render import Camera

    W, H = camera.size
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    cx, cy = (lo + hi) / 2
    r, u, _ = camera.basis
    centre = camera.centre + ((cx - W / 2) * r - (cy - H / 2) * u) / camera.scale
    k = FACE_SHARE * min(W, H) / max(float((hi - lo).max()), 1e-9)
    return Camera(camera.basis, centre, camera.scale * k, camera.size)


def read_poses(
    rest: np.ndarray,
    poses: Mapping[str, np.ndarray],
    parts,
    camera,
    *,
    emotions: bool = True,
    colours: np.ndarray | None = None,
) -> dict:
    """Render a head at rest and in each pose with one camera, and score every render.

    Parameters
    ----------
    rest : (n, 3) float
        Rest (neutral) vertex positions.
    poses : dict
        ``{name: (n, 3) positions}``.
    parts : array or sequence
        Triangles, as :func:`facebones.render.render_view` takes them (``[(name, F)]``; hair, lash
        and see-through overlay parts are not drawn: they hide the eyes from the tracker).
    camera : facebones.render.Camera
        The first view of the rest pose (e.g. :func:`face_camera`): the tracker's landmarks on it
        re-frame the camera (same direction, the landmarks centred and :data:`FACE_SHARE` of the
        image across), and that camera renders the rest pose and every pose, on mid-grey.
    emotions : bool
        Also judge each pose as an emotion (:func:`judge_emotions`).
    colours : (n, 3) float, optional
        Per-vertex colours of every render (e.g. :func:`eye_colours`); the parts' colours otherwise.

    Returns
    -------
    dict
        ``face`` (bool: the tracker found the face on the rest render), ``neutral`` (its 51
        scores, None without a face) and ``poses`` ``{name: {"scores", "rise" (per-output rise,
        51), "shape_rise" (sides merged, 30), "top" [[shape, rise], ...]}}`` plus, with
        ``emotions``, ``signature_rise`` and ``read_as``; a pose where the tracker finds no face
        gets ``{"scores": None}``. ``camera``: the re-framed camera; ``seconds``: the wall time.

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face.tracker import read_poses
    >>> from facebones.render import make_camera
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float); F = np.array([[0, 1, 2]])
    >>> read_poses(V, {"moved": V + 0.1}, F, make_camera(V, size=(64, 64)))["face"]  # no face here
    False
    """
    from facebones.render import render_view

    t0 = time.perf_counter()
    drawn = _parts_of(parts)
    rest = np.asarray(rest, dtype=np.float64)

    def score(V):
        img = render_view(V, drawn, camera=camera, background=_GREY, vertex_colours=colours)
        return blendshapes(img)

    first = track(render_view(rest, drawn, camera=camera, background=_GREY, vertex_colours=colours))
    s0 = None
    if first is not None:
        camera = _reframe(camera, first.landmarks[:468, :2])
        s0 = score(rest)
    out: dict = {"face": s0 is not None, "neutral": s0, "poses": {}, "camera": camera}
    if s0 is None:
        log.info("the face tracker finds no face on the rest render")
        out["seconds"] = time.perf_counter() - t0
        return out
    for name, V in poses.items():
        V = np.asarray(V, dtype=np.float64)
        if V.shape != rest.shape:
            raise FacebonesError(f"pose {name!r}: positions must have shape {rest.shape}, got {V.shape}")
        s = score(V)
        if s is None:
            out["poses"][name] = {"scores": None}
            continue
        rise = {k: round(s[k] - s0[k], 4) for k in s}
        merged = shape_rises(s0, s)
        entry = {
            "scores": {k: round(v, 4) for k, v in s.items()},
            "rise": rise,
            "shape_rise": {k: round(v, 4) for k, v in merged.items()},
        }
        if emotions:
            entry.update(judge_emotions(merged))
        else:
            top = sorted(merged.items(), key=lambda kv: -kv[1])[:N_TOP]
            entry["top"] = [[k, round(v, 4)] for k, v in top]
        out["poses"][name] = entry
    out["seconds"] = time.perf_counter() - t0
    return out


def _head_rig_dict(rig) -> dict:
    """What :func:`facebones.gltf_read.read_glb` gives for a head rig's GLB, from the rig's own arrays
    (no GLB round trip: reading the file back costs seconds where this costs nothing). The joints
    rest unrotated, so the inverse bind matrices are translations by minus the rest positions
    (:func:`facebones.export.build_glb`)."""
    P = np.asarray(rig.joint_positions, dtype=np.float64)
    ibm = np.tile(np.eye(4), (len(P), 1, 1))
    ibm[:, :3, 3] = -P
    clips = {
        c.name: {
            "times": c.times,
            "joints": c.joints,
            "rotations": c.rotations,
            "translations": c.translations,
            "scales": c.scales,
        }
        for c in rig.clips
    }
    rep = rig.report()
    arkit = getattr(rig, "arkit_morphs", None)
    return {
        "V": np.asarray(rig.V, dtype=np.float64),
        "parts": list(rig.parts),
        "joint_names": list(getattr(rig, "joint_names", [])),
        "joint_parents": np.asarray(rig.joint_parents, dtype=np.int64),
        "joint_positions": P,
        "joints": np.asarray(rig.joints, dtype=np.int64),
        "weights": np.asarray(rig.weights, dtype=np.float64),
        "inverse_bind_matrices": ibm,
        "clips": clips,
        "extras": {"facebones": {"frame": rep["frame"], "landmarks": rep["landmarks"]}},
        "morphs": list(arkit()) if callable(arkit) else [],
    }


def _as_glb(glb_or_rig) -> dict:
    """A rig dict for :mod:`facebones.render` from a dict, GLB bytes, a path or a Rig."""
    from facebones.gltf_read import read_for_render, read_glb

    if isinstance(glb_or_rig, Mapping):
        return dict(glb_or_rig)
    from facebones.pipeline import Rig  # the base of facebones.api.Rig (the API imports this module)

    if isinstance(glb_or_rig, Rig) and hasattr(glb_or_rig, "clips"):  # a head rig (a character's or a
        # figure's goes through its GLB)
        return _head_rig_dict(glb_or_rig)
    if isinstance(glb_or_rig, (bytes, bytearray)):
        return read_glb(bytes(glb_or_rig))
    if isinstance(glb_or_rig, (str, os.PathLike)):
        return read_for_render(Path(glb_or_rig))
    to_glb = getattr(glb_or_rig, "to_glb", None)
    if callable(to_glb):
        data = to_glb()
        if data[:4] == b"glTF":
            try:
                return read_glb(data)
            except FacebonesError:  # a character's scene: read it as any rigged glTF
                pass
        import tempfile

        with tempfile.TemporaryDirectory(prefix="facebones_") as tmp:
            p = Path(tmp) / "rig.glb"
            p.write_bytes(data)
            return read_for_render(p)
    raise FacebonesError(
        f"read a rig from a GLB dict, GLB bytes, a .glb path or a facebones Rig, got {type(glb_or_rig)}"
    )


def read_expressions(
    glb_or_rig,
    *,
    R: np.ndarray | None = None,
    size: int = READ_SIZE,
    emotions: Sequence[str] = tuple(SIGNATURES),
) -> dict:
    """Does each emotion clip of a rig read as that emotion to MediaPipe's tracker?

    The neutral (rest pose) and each emotion clip at its apex (:func:`facebones.render.clip_apex`)
    are rendered from the front, framed on the face in the head frame (:func:`face_camera`), and
    scored (:func:`read_poses`); an emotion *reads* when :func:`judge_emotions` reads its apex as
    that emotion: the mean rise of its signature shapes over the neutral is the largest of the six
    signatures and at least :data:`MIN_RISE`.

    Parameters
    ----------
    glb_or_rig : dict, bytes, path or Rig
        A rig: :func:`facebones.gltf_read.read_glb` / ``read_for_render`` dict, GLB bytes, a
        ``.glb`` path, or the result of :func:`facebones.rig` (:class:`facebones.api.Rig`,
        ``CharacterRig``).
    R : (3, 3) float, optional
        Head frame (rows width, up, forward); default the one stored in the rig.
    size : int
        Render size in pixels.
    emotions : sequence of str
        Clips to read (names of :data:`SIGNATURES`).

    Returns
    -------
    dict
        ``face`` (bool), ``rule`` (the reading rule in words), ``emotions`` ``{name: {"reads",
        "read_as", "signature_rise", "top", "shape_rise"}}`` for the clips the rig has, ``reads``
        (how many read), ``of`` (how many were read), ``missing`` (emotions without a clip),
        ``warnings`` (one line per emotion that does not read, or for no face), ``seconds``.

    Raises
    ------
    FacebonesError
        An unreadable rig, or an emotion name not in :data:`SIGNATURES`.

    Examples
    --------
    >>> import facebones
    >>> from facebones.face.tracker import read_expressions
    >>> r = read_expressions(facebones.rig("head.obj"))               # doctest: +SKIP
    >>> r["reads"], r["of"], r["warnings"]                            # doctest: +SKIP
    (4, 6, ['disgust does not read: a face tracker sees no emotion (...)', ...])
    """
    from facebones.render import clip_apex, pose_at

    for e in emotions:
        if e not in SIGNATURES:
            raise FacebonesError(f"unknown emotion {e!r}; use some of {', '.join(SIGNATURES)}")
    t0 = time.perf_counter()
    glb = _as_glb(glb_or_rig)
    have = glb.get("clips") or {}
    present = [e for e in emotions if e in have]
    missing = [e for e in emotions if e not in have]
    poses = {e: pose_at(glb, e, clip_apex(glb, e)) for e in present}
    rest = np.asarray(glb["V"], dtype=np.float64)  # the rest pose, as the contact sheets draw it
    res = read_poses(rest, poses, glb["parts"], face_camera(glb, R, size), colours=_rig_eyes(glb, R))
    out: dict = {
        "face": res["face"],
        "rule": _RULE,
        "emotions": {},
        "reads": 0,
        "of": len(present),
        "missing": missing,
        "warnings": [],
    }
    if not res["face"]:
        if present:
            out["warnings"].append(
                "expressions not read: the face tracker finds no face on the front render of the rest pose"
            )
        out["seconds"] = round(time.perf_counter() - t0, 3)
        return out
    for e in present:
        p = res["poses"][e]
        if p.get("scores") is None:
            out["emotions"][e] = {"reads": False, "read_as": None, "tracked": False}
            out["warnings"].append(f"{e} does not read: the face tracker loses the face at the clip's apex")
            continue
        reads = p["read_as"] == e
        out["emotions"][e] = {
            "reads": reads,
            "read_as": p["read_as"],
            "signature_rise": p["signature_rise"],
            "margin": p["margin"],
            "top": p["top"],
            "shape_rise": p["shape_rise"],
        }
        out["reads"] += int(reads)
        if not reads:
            sig = ", ".join(SIGNATURES[e])
            seen = p["read_as"] or "no emotion"
            out["warnings"].append(
                f"{e} does not read: a face tracker sees {seen} (its {sig} rise by "
                f"{p['signature_rise'][e]:+.2f}; most risen {p['top'][0][0]} {p['top'][0][1]:+.2f})"
            )
    out["seconds"] = round(time.perf_counter() - t0, 3)
    return out


_RULE = (
    "front render at the clip's apex vs the rest pose; an emotion reads when the mean rise of its "
    f"signature shapes is the largest of the six signatures and at least {MIN_RISE}"
)


def read_morphs(
    glb_or_rig,
    *,
    R: np.ndarray | None = None,
    size: int = READ_SIZE,
    names: Sequence[str] | None = None,
) -> dict:
    """How many of a rig's ARKit morph targets (``facebones rig --arkit``) read as themselves.

    Each morph at weight 1 is rendered from the front (rest pose plus the morph's displacements,
    :func:`face_camera`) and scored against the rest render. A morph *reads* when the tracker's
    score of the same ARKit name (same side) rises most of the 51, by at least :data:`MIN_OUTPUT_RISE`;
    ``in_top`` counts those whose own rise is among the :data:`TOP_K` largest. ``tongueOut`` is not
    scored (the tracker has no such output).

    Parameters
    ----------
    glb_or_rig : dict, bytes, path or Rig
        As :func:`read_expressions`.
    R : (3, 3) float, optional
        Head frame; default the rig's.
    size : int
        Render size in pixels.
    names : sequence of str, optional
        Morphs to read (default: every ARKit-named morph of the rig).

    Returns
    -------
    dict
        ``face`` (bool), ``morphs`` ``{name: verdict}`` (:func:`morph_verdict`; a morph whose render
        loses the face gets ``reads`` False and ``rank`` None), ``reads``, ``in_top``, ``top_k``,
        ``scored`` (morphs the tracker has an output for), ``unscored`` (names it lacks), ``seconds``.

    Examples
    --------
    >>> import facebones
    >>> from facebones.face.tracker import read_morphs
    >>> r = read_morphs(facebones.rig("head.obj", arkit=True))        # doctest: +SKIP
    >>> r["reads"], r["in_top"], r["scored"]                           # doctest: +SKIP
    (16, 21, 51)
    """
    from facebones.arkit import ARKIT_NAMES
    from facebones.render import rig_morphs

    t0 = time.perf_counter()
    glb = _as_glb(glb_or_rig)
    morphs = rig_morphs(glb)
    wanted = [n for n in (names if names is not None else ARKIT_NAMES) if n in morphs]
    scored = [n for n in wanted if n in BLENDSHAPE_NAMES]
    rest = np.asarray(glb["V"], dtype=np.float64)
    poses = {n: rest + morphs[n] for n in scored}
    cam = face_camera(glb, R, size)
    res = read_poses(rest, poses, glb["parts"], cam, emotions=False, colours=_rig_eyes(glb, R))
    out: dict = {
        "face": res["face"],
        "morphs": {},
        "reads": 0,
        "in_top": 0,
        "top_k": TOP_K,
        "scored": len(scored),
        "unscored": [n for n in wanted if n not in BLENDSHAPE_NAMES],
    }
    if res["face"]:
        for n in scored:
            p = res["poses"][n]
            if p.get("scores") is None:
                lost = {"reads": False, "in_top": False, "rank": None, "own_rise": None, "top": []}
                out["morphs"][n] = lost
                continue
            v = morph_verdict(p["rise"], n)
            out["morphs"][n] = v
            out["reads"] += int(v["reads"])
            out["in_top"] += int(v["in_top"])
    out["seconds"] = round(time.perf_counter() - t0, 3)
    return out
