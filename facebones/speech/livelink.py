"""Speech curves as a face capture other engines play: a Live Link Face CSV, or JSON frames.

Both are the layouts :func:`facebones.capture.read_capture` reads (so ``facebones retarget`` and the
tests read them back):

* **CSV** — Live Link Face's take layout: ``Timecode,BlendShapeCount,EyeBlinkLeft,...,TongueOut,
  HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,...,RightEyeRoll`` (``BlendShapeCount`` 61), one row per
  frame, the timecode ``HH:MM:SS:FF.fff`` at the app's 60 fps timecode rate (``FF`` the frame at
  60 fps, ``.fff`` the fraction of it), starting at ``00:00:00:00.000``. The visemes become ARKit
  shapes through :data:`VISEME_ARKIT` (``w_arkit = Σ_v w_v A_v``, clipped to 1), ``jawOpen`` is the
  jaw curve and ``eyeBlinkLeft/Right`` the blink curve.
* **JSON** — ``{"fps", "visemes": [names], "phones": [{"phone", "start", "end", "word"}],
  "frames": [{"time", "weights": {arkit: w}, "visemes": [15 weights], "jaw", "head"?}]}``.
"""

from __future__ import annotations

import io
import json
from os import PathLike
from pathlib import Path

import numpy as np

from facebones.arkit import ARKIT_NAMES
from facebones.errors import FacebonesError
from facebones.files import write_text

from .timeline import VISEMES

__all__ = [
    "VISEME_ARKIT",
    "arkit_weights",
    "write_weights",
    "write_livelink_csv",
    "write_json",
    "LIVELINK_RATE",
]

#: Live Link Face's timecode rate (the app's; :data:`facebones.capture.DEFAULT_TIMECODE_RATE`).
LIVELINK_RATE = 60.0

_BOTH = ("Left", "Right")

#: Each viseme as ARKit mouth shapes (jaw excluded: ``jawOpen`` is the jaw curve). Lip postures
#: from the phonetic description of each Oculus viseme: PP lips pressed; FF lower lip rolled in under
#: the upper teeth; TH tongue between the teeth; CH and RR protruded, rounded lips; SS spread lips
#: with the teeth close; aa relaxed open lips; E and ih spread; oh rounded open; ou rounded, protruded.
VISEME_ARKIT: dict[str, dict[str, float]] = {
    "viseme_sil": {},
    "viseme_PP": {"mouthClose": 0.3, **{f"mouthPress{s}": 0.5 for s in _BOTH}},
    "viseme_FF": {"mouthRollLower": 0.7, **{f"mouthUpperUp{s}": 0.2 for s in _BOTH}},
    "viseme_TH": {"tongueOut": 0.3, **{f"mouthLowerDown{s}": 0.1 for s in _BOTH}},
    "viseme_DD": {**{f"mouthStretch{s}": 0.15 for s in _BOTH}},
    "viseme_kk": {**{f"mouthStretch{s}": 0.1 for s in _BOTH}},
    "viseme_CH": {"mouthFunnel": 0.5, "mouthPucker": 0.3, **{f"mouthUpperUp{s}": 0.2 for s in _BOTH}},
    "viseme_SS": {**{f"mouthStretch{s}": 0.35 for s in _BOTH}, **{f"mouthSmile{s}": 0.15 for s in _BOTH}},
    "viseme_nn": {**{f"mouthStretch{s}": 0.1 for s in _BOTH}},
    "viseme_RR": {"mouthFunnel": 0.3, "mouthPucker": 0.4},
    "viseme_aa": {**{f"mouthLowerDown{s}": 0.3 for s in _BOTH}},
    "viseme_E": {**{f"mouthStretch{s}": 0.3 for s in _BOTH}, **{f"mouthLowerDown{s}": 0.2 for s in _BOTH}},
    "viseme_I": {**{f"mouthStretch{s}": 0.4 for s in _BOTH}, **{f"mouthSmile{s}": 0.3 for s in _BOTH}},
    "viseme_O": {"mouthFunnel": 0.6, "mouthPucker": 0.3},
    "viseme_U": {"mouthPucker": 0.8, "mouthFunnel": 0.3},
}
assert set(VISEME_ARKIT) == set(VISEMES)
assert all(k in ARKIT_NAMES for m in VISEME_ARKIT.values() for k in m)

_A = np.zeros((len(VISEMES), len(ARKIT_NAMES)))
for _i, _v in enumerate(VISEMES):
    for _k, _x in VISEME_ARKIT[_v].items():
        _A[_i, ARKIT_NAMES.index(_k)] = _x


def arkit_weights(curves) -> np.ndarray:
    """The 52 ARKit weights per frame of :class:`~facebones.speech.SpeechCurves`, shape (T, 52).

    Examples
    --------
    >>> from facebones.speech import speech_curves
    >>> c = speech_curves(text="map")
    >>> arkit_weights(c).shape == (len(c.times), 52)
    True
    """
    W = np.clip(np.asarray(curves.visemes) @ _A, 0.0, 1.0)
    W[:, ARKIT_NAMES.index("jawOpen")] = curves.jaw
    if curves.blink is not None:
        W[:, ARKIT_NAMES.index("eyeBlinkLeft")] = curves.blink
        W[:, ARKIT_NAMES.index("eyeBlinkRight")] = curves.blink
    return W


def _timecode(t: float) -> str:
    f = round(t * LIVELINK_RATE, 3)
    whole = int(np.floor(f + 1e-9))
    frac = max(f - whole, 0.0)
    ss, ff = divmod(whole, int(LIVELINK_RATE))
    mm, ss = divmod(ss, 60)
    hh, mm = divmod(mm, 60)
    return f"{hh:02d}:{mm:02d}:{ss:02d}:{ff:02d}.{int(round(frac * 1000)):03d}"


def write_livelink_csv(curves, path: str | PathLike[str]) -> None:
    """Write ``curves`` as a Live Link Face CSV take (atomically).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from facebones.speech import speech_curves
    >>> from facebones.capture import read_capture
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "take.csv"
    >>> c = speech_curves(text="map")
    >>> write_livelink_csv(c, p)
    >>> read_capture(p).fps, len(read_capture(p).times) == len(c.times)
    (60.0, True)
    """
    W = arkit_weights(curves)
    head = curves.head if curves.head is not None else np.zeros((len(curves.times), 3))
    live = [n[0].upper() + n[1:] for n in ARKIT_NAMES]
    rot = ["HeadYaw", "HeadPitch", "HeadRoll"] + [
        f"{e}Eye{a}" for e in ("Left", "Right") for a in ("Yaw", "Pitch", "Roll")
    ]
    buf = io.StringIO()
    buf.write(",".join(["Timecode", "BlendShapeCount", *live, *rot]) + "\n")
    count = str(len(ARKIT_NAMES) + len(rot))
    for i, t in enumerate(curves.times):
        vals = [f"{x:.6g}" for x in W[i]] + [f"{x:.6g}" for x in head[i]] + ["0"] * 6
        buf.write(",".join([_timecode(float(t)), count, *vals]) + "\n")
    write_text(path, buf.getvalue())


def write_json(curves, path: str | PathLike[str]) -> None:
    """Write ``curves`` as JSON frames (atomically): ARKit weights, the 15 visemes, jaw, head, phones."""
    W = arkit_weights(curves)
    frames = []
    for i, t in enumerate(curves.times):
        fr = {
            "time": round(float(t), 6),
            "weights": {n: round(float(W[i, k]), 6) for k, n in enumerate(ARKIT_NAMES) if W[i, k] > 0},
            "visemes": [round(float(x), 6) for x in curves.visemes[i]],
            "jaw": round(float(curves.jaw[i]), 6),
        }
        if not fr["weights"]:
            fr["weights"] = {"jawOpen": 0.0}
        if curves.head is not None:
            fr["head"] = [round(float(x), 6) for x in curves.head[i]]
        frames.append(fr)
    doc = {
        "fps": curves.fps,
        "visemes": list(curves.names),
        "phones": [
            {"phone": p.phone, "start": round(p.start, 4), "end": round(p.end, 4), "word": p.word}
            for p in curves.phones
        ],
        "frames": frames,
    }
    write_text(path, json.dumps(doc, separators=(",", ":")) + "\n")


def write_weights(curves, path: str | PathLike[str]) -> None:
    """``--weights-out``: a Live Link Face CSV for ``.csv``, JSON frames for ``.json``.

    Raises
    ------
    FacebonesError
        Another suffix.
    """
    suffix = Path(path).suffix.lower()
    if suffix == ".csv":
        write_livelink_csv(curves, path)
    elif suffix == ".json":
        write_json(curves, path)
    else:
        raise FacebonesError(
            f"{path}: weights are written as .csv (Live Link Face) or .json; give one of those suffixes"
        )
