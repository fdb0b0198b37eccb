"""Face-capture readers for ``facebones retarget`` (issue 11): ARKit's 52 weights per frame.

:func:`read_capture` turns a capture file into a :class:`Capture` (times from 0, the 52 weights in
:data:`~facebones.arkit.ARKIT_NAMES` order, optional head and eye rotations); :func:`resample` and
:func:`smooth` are pure functions on its arrays. The formats, chosen by suffix, else by content:

* **Live Link Face CSV** (Epic Games' iPhone app; one take's ``.csv``). Header ``Timecode,
  BlendShapeCount,EyeBlinkLeft,...,TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,
  LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll`` (the count is 61), one row per frame.
  Columns are matched by name (:func:`~facebones.arkit.arkit_name`), so a CSV with only some of
  them (``Timecode,JawOpen``) is read too. The timecode is ``HH:MM:SS:FF.fff``: ``FF`` is the frame
  number at the timecode rate and ``.fff`` the sub-frame fraction of that frame (public takes step
  ``FF`` by 2 with ``.fff`` drifting slowly, e.g. ``12:27:47:59.167`` then ``12:27:48:01.167``: a
  fraction of a frame, not milliseconds). ``HH:MM:SS;FF`` (drop-frame, at 29.97/59.94) is converted
  with the SMPTE drop-frame count. A column of plain seconds (``time``) may replace the timecode,
  and with ``fps`` given neither is needed (row ``i`` is at ``i / fps``).
* **JSON**: a list of frames ``{"time": seconds, "weights": {name: w}}``, or ``{"frames": [...]}``
  holding that list; a frame may instead carry MediaPipe's face-blendshape result
  (``"categories": [{"categoryName": "eyeBlinkLeft", "score": 0.1}, ...]``, also nested as
  ``"faceBlendshapes": [{"categories": [...]}]``, first face used); MediaPipe's ``_neutral`` is
  ignored silently. ``"timestamp_ms"`` may replace ``"time"``; an optional ``"head": [yaw, pitch,
  roll]`` (radians) on every frame gives the head rotation. A name missing from a frame weighs 0.
* **glTF / GLB** whose mesh names its morph targets in ``mesh.extras.targetNames`` (the convention
  three.js, Blender and Babylon read) and has an animation channel with path ``weights``: the
  keyframes are the frames (LINEAR and CUBICSPLINE keys as they are, CUBICSPLINE's value part only;
  STEP sampled at a uniform rate so that linear resampling keeps the steps).

Decisions (none of these is documented by Epic; the choices and the evidence):

* **Timecode rate.** ``fps`` if given. Otherwise the smallest of :data:`STANDARD_RATES` above the
  largest ``FF`` in the file (``FF`` runs ``0 .. rate-1``; Live Link Face records at a 60 fps
  timecode, 59.94 in NTSC regions, and public takes reach ``FF`` = 58 or 59 even when they sample
  every second frame). A clip that never crosses a second boundary says little about the largest
  ``FF``, so it is read at :data:`DEFAULT_TIMECODE_RATE` (60, the app's) unless ``fps`` is given.
  Non-drop timecodes count nominal frames (59.94 is read as 60: 0.1 % slow, the same for every
  frame). Hours and midnight are crossed: a timecode more than 12 hours before the previous one
  is taken as the next day.
* **Head and eye units.** Radians, as written (yaw, pitch, roll), not a -1..1 range: in public
  takes the eye angles match the gaze shapes as radians (``eyeLookUpLeft`` 0.47 with
  ``LeftEyePitch`` -0.20, i.e. 12 degrees up, and ``eyeLookDownLeft`` 0.24 with 0.15, 9 degrees
  down; read as ±1 = ±90 degrees they would be 18 and 14 degrees), and third-party importers read
  them as radians too. Signs are the app's (positive eye pitch looks down). Columns that are all
  exactly 0 (the app writes zeros when *Stream Head Rotation* is off) are read as absent (None).
* **Weights** are clipped to [0, 1]; columns or names the file lacks weigh 0 and are left out of
  :attr:`Capture.present`. Names that are not ARKit shapes are ignored, listed in
  :attr:`Capture.unknown` and logged once.

Examples
--------
>>> import pathlib, tempfile
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = (d / "take.csv").write_text(
...     "Timecode,BlendShapeCount,JawOpen,EyeBlinkLeft,HeadYaw,HeadPitch,HeadRoll\\n"
...     "10:00:00:58.000,61,0.0,1.0,0.1,0.0,0.0\\n"
...     "10:00:01:00.000,61,0.5,0.0,0.2,0.0,0.0\\n"
...     "10:00:01:02.000,61,1.0,0.0,0.3,0.0,0.0\\n")
>>> cap = read_capture(d / "take.csv")
>>> cap.fps, cap.times.round(4).tolist(), cap.present
(60.0, [0.0, 0.0333, 0.0667], ('eyeBlinkLeft', 'jawOpen'))
>>> cap.column("jawOpen").tolist(), cap.head[:, 0].round(2).tolist()
([0.0, 0.5, 1.0], [0.1, 0.2, 0.3])
>>> uniform = resample(cap, 30)
>>> uniform.times.round(4).tolist(), uniform.column("jawOpen").round(3).tolist()
([0.0, 0.0333, 0.0667], [0.0, 0.5, 1.0])
>>> smooth(uniform.weights, uniform.times, 0.0) is not uniform.weights
True
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from facebones.arkit import ARKIT_NAMES, arkit_name
from facebones.errors import FacebonesError

__all__ = [
    "Capture",
    "read_capture",
    "resample",
    "smooth",
    "STANDARD_RATES",
    "DEFAULT_TIMECODE_RATE",
]

_log = logging.getLogger(__name__)

#: Timecode rates a Live Link Face CSV's rate is rounded up to when ``fps`` is not given.
STANDARD_RATES: tuple[float, ...] = (24.0, 25.0, 30.0, 48.0, 50.0, 60.0)
#: The rate of a clip too short to infer it (Live Link Face's own timecode rate).
DEFAULT_TIMECODE_RATE = 60.0

_INDEX = {n: i for i, n in enumerate(ARKIT_NAMES)}
_HEAD = ("headyaw", "headpitch", "headroll")
_EYES = (
    ("lefteyeyaw", "lefteyepitch", "lefteyeroll"),
    ("righteyeyaw", "righteyepitch", "righteyeroll"),
)
_ROTATION_COLUMNS = {n: ("head", 0, k) for k, n in enumerate(_HEAD)} | {
    n: ("eyes", e, k) for e, names in enumerate(_EYES) for k, n in enumerate(names)
}
_SECONDS_COLUMNS = ("time", "seconds", "time_s", "timestamp")
_TIMECODE = re.compile(r"^\s*(\d+):(\d{1,2}):(\d{1,2})([:;])(\d+)(?:\.(\d+))?\s*$")
_EXPECTED = "ARKit blendshape names such as eyeBlinkLeft, jawOpen, mouthSmileLeft (Live Link Face's header)"


@dataclass(frozen=True, eq=False)
class Capture:
    """A face capture: ARKit's 52 weights per frame, and head and eye rotations when recorded.

    Attributes
    ----------
    times : numpy.ndarray, shape (T,)
        Seconds, strictly increasing, ``times[0] == 0`` (clip time 0 is the first frame).
    weights : numpy.ndarray, shape (T, 52)
        In :data:`~facebones.arkit.ARKIT_NAMES` order, clipped to [0, 1]; shapes the file lacks are 0.
    present : tuple of str
        The ARKit names the file had, in ARKit order.
    head : numpy.ndarray, shape (T, 3), or None
        Head yaw, pitch, roll in radians; None when the file has none.
    eyes : numpy.ndarray, shape (T, 2, 3), or None
        Left and right eye yaw, pitch, roll in radians; None when the file has none.
    fps : float
        The frame rate used: a Live Link CSV's timecode rate, else ``fps`` as given, else the
        median sample rate of the frames.
    unknown : tuple of str
        Column or shape names that were ignored, in file order.
    source : str
        The path read.
    """

    times: np.ndarray
    weights: np.ndarray
    present: tuple[str, ...]
    head: np.ndarray | None
    eyes: np.ndarray | None
    fps: float
    unknown: tuple[str, ...]
    source: str

    def __post_init__(self) -> None:
        T = len(self.times)
        checks = [
            (np.shape(self.times) == (T,) and T >= 1, "times must have shape (T,), T >= 1"),
            (np.shape(self.weights) == (T, len(ARKIT_NAMES)), "weights must have shape (T, 52)"),
            (self.head is None or np.shape(self.head) == (T, 3), "head must have shape (T, 3)"),
            (self.eyes is None or np.shape(self.eyes) == (T, 2, 3), "eyes must have shape (T, 2, 3)"),
        ]
        for ok, what in checks:
            if not ok:
                raise FacebonesError(f"Capture of {self.source}: {what}")

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return float(self.times[-1])

    def column(self, name: str) -> np.ndarray:
        """The weights of one shape over time, shape (T,), by ARKit name (any spelling
        :func:`~facebones.arkit.arkit_name` accepts)."""
        a = arkit_name(name)
        if a is None:
            raise FacebonesError(
                f"{name!r} is not an ARKit shape name; use one of facebones.arkit.ARKIT_NAMES"
            )
        return self.weights[:, _INDEX[a]]


def read_capture(path: str | PathLike[str], *, fps: float | None = None) -> Capture:
    """Read a face capture (Live Link Face CSV, JSON frames, or glTF/GLB morph-weight animation).

    Parameters
    ----------
    path : str or os.PathLike
        The capture file. ``.csv``, ``.json``, ``.glb`` and ``.gltf`` choose the reader; any other
        suffix is told by content (``glTF`` magic, a JSON object or list, else CSV).
    fps : float, optional
        Frame rate. CSV: the timecode rate (else inferred, see the module notes), or the row rate
        of a CSV without a time column. JSON: the rate of frames without a time. glTF: the rate a
        STEP animation is sampled at. Always reported as :attr:`Capture.fps` when given.

    Returns
    -------
    Capture
        Times from 0; weights (T, 52) in ARKit order.

    Raises
    ------
    FacebonesError
        Missing, empty or unreadable file; no ARKit column or name at all; a malformed row
        (names the file and line: ``take.csv:17: expected 61 fields, got 12; ...``); times that do
        not increase; no frames.

    Examples
    --------
    >>> import json, pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "frames.json"
    >>> _ = p.write_text(json.dumps([
    ...     {"time": 5.0, "weights": {"jawOpen": 0.2, "mouthSmile_L": 1.5, "blink": 1}},
    ...     {"time": 5.5, "categories": [{"categoryName": "_neutral", "score": 1.0},
    ...                                  {"categoryName": "jawOpen", "score": 0.4}]}]))
    >>> cap = read_capture(p)
    >>> cap.times.tolist(), cap.column("jawOpen").tolist(), cap.column("mouthSmileLeft").tolist()
    ([0.0, 0.5], [0.2, 0.4], [1.0, 0.0])
    >>> cap.present, cap.unknown, cap.fps
    (('jawOpen', 'mouthSmileLeft'), ('blink',), 2.0)
    """
    src = str(path)
    p = Path(path)
    if fps is not None and not _positive(fps):
        raise FacebonesError(f"fps must be a positive number of frames per second, got {fps!r}")
    if not p.is_file():
        raise FacebonesError(
            f"{src}: no such capture file; give a Live Link Face .csv, a .json of frames or a .glb/.gltf "
            "with a morph-weight animation"
        )
    data = p.read_bytes()
    if not data.strip():
        raise FacebonesError(f"{src}: the capture file is empty; record a take or pick another file")
    reader = {"csv": _read_csv, "json": _read_json, "gltf": _read_gltf}[_kind(p, data)]
    cap = reader(data, src, None if fps is None else float(fps), p)
    if cap.unknown:
        _log.warning(
            "%s: ignored %d column(s)/name(s) that are not ARKit shapes: %s",
            src,
            len(cap.unknown),
            ", ".join(cap.unknown),
        )
    return cap


def resample(capture: Capture, fps: float) -> Capture:
    """The capture at a uniform rate: frames at ``k / fps`` from 0 to its last time.

    Weights and angles are interpolated linearly between the two neighbouring frames (angles
    unwrapped first, then wrapped back to (-pi, pi]). The last frame is dropped when the duration is
    not a multiple of ``1 / fps``.

    Parameters
    ----------
    capture : Capture
    fps : float
        Frames per second of the result, > 0.

    Returns
    -------
    Capture
        ``times`` shape (N,) with ``N = floor(duration * fps) + 1``, ``fps`` as given; everything
        else as in ``capture``.

    Examples
    --------
    >>> import numpy as np
    >>> w = np.zeros((2, 52)); w[1, 17] = 1.0
    >>> cap = Capture(np.array([0.0, 1.0]), w, ("jawOpen",), None, None, 1.0, (), "demo")
    >>> resample(cap, 4).column("jawOpen").tolist()
    [0.0, 0.25, 0.5, 0.75, 1.0]
    """
    if not _positive(fps):
        raise FacebonesError(f"resample: fps must be a positive number, got {fps!r}")
    t = capture.times
    fps = float(fps)  # type: ignore[arg-type]
    n = int(math.floor(float(t[-1]) * fps + 1e-6)) + 1
    new = np.arange(n, dtype=np.float64) / fps
    weights = np.clip(_lerp(t, capture.weights, new), 0.0, 1.0)
    head = None if capture.head is None else _lerp_angles(t, capture.head, new)
    eyes = None if capture.eyes is None else _lerp_angles(t, capture.eyes, new)
    return dataclasses.replace(capture, times=new, weights=weights, head=head, eyes=eyes, fps=fps)


def smooth(weights: np.ndarray, times: np.ndarray, s: float) -> np.ndarray:
    """Centred Gaussian smoothing over time, standard deviation ``s`` seconds.

    Each frame becomes the average of the frames within ``3 s`` of it, weighted by
    ``exp(-dt² / 2s²)`` and renormalised, so uneven frame times are fine, a constant stays
    constant and values stay within the range of their neighbours (weights stay in [0, 1]). Near
    the ends the window is one-sided (no extrapolation). ``s = 0`` returns an unchanged copy.

    Parameters
    ----------
    weights : numpy.ndarray, shape (T, ...)
        Any per-frame values: (T, 52) weights, (T, 3) head angles, (T, 2, 3) eye angles.
    times : numpy.ndarray, shape (T,)
        Increasing seconds.
    s : float
        Standard deviation in seconds, >= 0 (e.g. 0.03 takes out per-frame jitter at 60 fps).

    Returns
    -------
    numpy.ndarray
        Same shape as ``weights``, float64.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(5) / 10
    >>> smooth(np.array([0.0, 0.0, 1.0, 0.0, 0.0]), t, 0.1).round(3).tolist()
    [0.077, 0.257, 0.403, 0.257, 0.077]
    """
    w = np.asarray(weights, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if t.ndim != 1 or w.ndim < 1 or len(w) != len(t):
        raise FacebonesError(
            f"smooth: times must have shape (T,) and weights (T, ...), got {t.shape} and {w.shape}"
        )
    if not (_positive(s) or _number(s) == 0):
        raise FacebonesError(f"smooth: s must be a number of seconds >= 0, got {s!r}")
    s = float(s)  # type: ignore[arg-type]
    if s == 0 or len(t) < 2:
        return w.copy()
    flat = w.reshape(len(t), -1)
    lo = np.searchsorted(t, t - 3.0 * s, side="left")
    hi = np.searchsorted(t, t + 3.0 * s, side="right")
    out = np.empty_like(flat)
    for i in range(len(t)):
        seg = slice(lo[i], hi[i])
        k = np.exp(-0.5 * ((t[seg] - t[i]) / s) ** 2)
        out[i] = k @ flat[seg] / k.sum()
    return out.reshape(w.shape)


# ---------------------------------------------------------------------------------------------
# shared


def _kind(p: Path, data: bytes) -> str:
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return "csv"
    if suffix == ".json":
        return "json"
    if suffix in (".glb", ".gltf") or data[:4] == b"glTF":
        return "gltf"
    head = data.lstrip()[:1]
    if head == b"[":
        return "json"
    if head == b"{":
        return "gltf" if b'"asset"' in data[:4096] and b'"accessors"' in data else "json"
    return "csv"


def _lerp(t: np.ndarray, y: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Piecewise-linear ``y(t)`` at ``new`` (held constant outside ``t``); y shape (T, ...)."""
    y = np.asarray(y, dtype=np.float64)
    if len(t) == 1:
        return np.repeat(y[:1], len(new), axis=0)
    i = np.clip(np.searchsorted(t, new, side="right") - 1, 0, len(t) - 2)
    f = np.clip((new - t[i]) / (t[i + 1] - t[i]), 0.0, 1.0).reshape((-1,) + (1,) * (y.ndim - 1))
    return y[i] * (1.0 - f) + y[i + 1] * f


def _lerp_angles(t: np.ndarray, a: np.ndarray, new: np.ndarray) -> np.ndarray:
    out = _lerp(t, np.unwrap(a, axis=0), new)
    return np.mod(out + np.pi, 2 * np.pi) - np.pi


def _rotations(values: np.ndarray | None) -> np.ndarray | None:
    """None for absent or all-zero rotation columns (Live Link Face writes zeros when off)."""
    if values is None or not np.any(values):
        return None
    return values


def _snap_rate(times: np.ndarray, fps: float | None) -> float:
    if fps is not None:
        return fps
    if len(times) < 2:
        return 30.0
    rate = 1.0 / float(np.median(np.diff(times)))
    near = [r for r in STANDARD_RATES if abs(rate - r) <= 0.02 * r]
    return near[0] if near else round(rate, 3)


def _capture(
    times: np.ndarray,
    weights: np.ndarray,
    present: set[str],
    head: np.ndarray | None,
    eyes: np.ndarray | None,
    fps: float,
    unknown: Sequence[str],
    src: str,
) -> Capture:
    times = np.asarray(times, dtype=np.float64)
    return Capture(
        times=times - times[0],
        weights=np.clip(np.asarray(weights, dtype=np.float64), 0.0, 1.0),
        present=tuple(n for n in ARKIT_NAMES if n in present),
        head=_rotations(head),
        eyes=_rotations(eyes),
        fps=float(fps),
        unknown=tuple(dict.fromkeys(unknown)),
        source=src,
    )


def _no_arkit(src: str, seen: Sequence[str], what: str) -> FacebonesError:
    listed = ", ".join(list(seen)[:8]) + (", ..." if len(seen) > 8 else "") if seen else "none"
    return FacebonesError(
        f"{src}: no ARKit shape among its {what} ({listed}); expected {_EXPECTED} — "
        "export the capture with ARKit blendshape names"
    )


def _positive(value: object) -> bool:
    x = _number(value)
    return x is not None and x > 0


def _number(value: object) -> float | None:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) and not isinstance(value, bool) else None


# ---------------------------------------------------------------------------------------------
# Live Link Face CSV


def _read_csv(data: bytes, src: str, fps: float | None, path: Path) -> Capture:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FacebonesError(f"{src}: not UTF-8 text (byte {e.start}); save the CSV as UTF-8") from None
    reader = csv.reader(io.StringIO(text))
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    try:
        for row in reader:
            if not any(f.strip() for f in row):
                continue
            if header is None:
                header, header_line = [f.strip() for f in row], reader.line_num
            else:
                rows.append((reader.line_num, row))
    except csv.Error as e:
        raise FacebonesError(f"{src}:{reader.line_num}: not valid CSV ({e}); fix that line") from None
    if header is None:
        raise FacebonesError(f"{src}: no header row, only empty fields; record a take or pick another file")

    time_col, time_kind = None, None
    weight_cols: dict[int, int] = {}
    rot_cols: dict[int, tuple[str, int, int]] = {}
    unknown: list[str] = []
    seen_arkit: dict[str, str] = {}
    for c, name in enumerate(header):
        low = name.lower()
        if low == "timecode" and time_col is None:
            time_col, time_kind = c, "timecode"
        elif low in _SECONDS_COLUMNS and time_col is None:
            time_col, time_kind = c, "seconds"
        elif low == "blendshapecount" or not name:
            continue
        elif (a := arkit_name(name)) is not None:
            if a in seen_arkit:
                raise FacebonesError(
                    f"{src}:{header_line}: columns {seen_arkit[a]} and {name} are both {a}; keep one of them"
                )
            seen_arkit[a] = name
            weight_cols[c] = _INDEX[a]
        elif low in _ROTATION_COLUMNS:
            rot_cols[c] = _ROTATION_COLUMNS[low]
        else:
            unknown.append(name)
    if not weight_cols:
        raise _no_arkit(src, [h for h in header if h], "columns")
    if time_col is None and fps is None:
        raise FacebonesError(
            f"{src}:{header_line}: no Timecode column; add one (HH:MM:SS:FF.fff) or pass fps (--fps) "
            "to time the rows at that rate"
        )
    if not rows:
        raise FacebonesError(f"{src}: no frames after the header; record a take or pick another file")

    n = len(header)
    T = len(rows)
    W = np.zeros((T, len(ARKIT_NAMES)))
    head = np.zeros((T, 3)) if any(k == "head" for k, _, _ in rot_cols.values()) else None
    eyes = np.zeros((T, 2, 3)) if any(k == "eyes" for k, _, _ in rot_cols.values()) else None
    stamps: list[tuple[int, int, int, str, int, float]] = []
    seconds = np.zeros(T)
    for r, (line, row) in enumerate(rows):
        if len(row) > n and not any(f.strip() for f in row[n:]):
            row = row[:n]  # trailing empty fields (a trailing comma)
        if len(row) != n:
            raise FacebonesError(f"{src}:{line}: expected {n} fields, got {len(row)}; fix or delete that row")
        for c, j in weight_cols.items():
            W[r, j] = _field(row, c, header, src, line)
        for c, (kind, e, k) in rot_cols.items():
            x = _field(row, c, header, src, line)
            if kind == "head":
                head[r, k] = x  # type: ignore[index]
            else:
                eyes[r, e, k] = x  # type: ignore[index]
        stamp = row[time_col] if time_col is not None else ""
        if time_kind == "timecode":
            m = _TIMECODE.match(stamp)
            if m is None or int(m.group(2)) > 59 or int(m.group(3)) > 59:
                raise FacebonesError(
                    f"{src}:{line}: bad timecode {stamp!r} (expected HH:MM:SS:FF or HH:MM:SS:FF.fff, "
                    "minutes and seconds 0-59); fix that row"
                )
            hh, mm, ss, sep, ff, frac = m.groups()
            stamps.append((int(hh), int(mm), int(ss), sep, int(ff), float("0." + frac) if frac else 0.0))
        elif time_kind == "seconds":
            x = _number(stamp)
            if x is None:
                raise FacebonesError(
                    f"{src}:{line}: column {header[time_col]}: {stamp!r} is not a number of seconds; "
                    "fix that row"
                )
            seconds[r] = x
        else:
            seconds[r] = r / fps  # type: ignore[operator]

    rate = fps
    if time_kind == "timecode":
        rate = _timecode_rate(stamps, fps, src, rows)
        seconds = _timecode_seconds(stamps, rate, src, rows)
    _check_increasing(seconds, src, [f"{src}:{line}" for line, _ in rows], "row")
    if time_kind == "seconds":
        rate = _snap_rate(seconds, fps)
    return _capture(seconds, W, set(seen_arkit), head, eyes, rate, unknown, src)  # type: ignore[arg-type]


def _field(row: list[str], c: int, header: list[str], src: str, line: int) -> float:
    x = _number(row[c])
    if x is None:
        raise FacebonesError(f"{src}:{line}: column {header[c]}: {row[c]!r} is not a number; fix that row")
    return x


def _timecode_rate(stamps, fps: float | None, src: str, rows) -> float:
    top = max(s[4] for s in stamps)
    if fps is not None:
        if top >= round(fps):
            r = next(i for i, s in enumerate(stamps) if s[4] == top)
            raise FacebonesError(
                f"{src}:{rows[r][0]}: frame {top} in the timecode, but fps is {fps:g} "
                f"(frames run 0-{round(fps) - 1}); pass the file's timecode rate"
            )
        return fps
    crosses = len({s[:3] for s in stamps}) > 1
    above = [r for r in STANDARD_RATES if r > top]
    if not above:
        raise FacebonesError(
            f"{src}: timecode frames reach {top}, above every standard rate {STANDARD_RATES}; "
            "pass the file's timecode rate (fps, --fps)"
        )
    return above[0] if crosses else max(above[0], DEFAULT_TIMECODE_RATE)


def _timecode_seconds(stamps, rate: float, src: str, rows) -> np.ndarray:
    nominal = round(rate)
    out = np.empty(len(stamps))
    day = 0.0
    prev = -math.inf
    for r, (hh, mm, ss, sep, ff, frac) in enumerate(stamps):
        if sep == ";":
            if nominal not in (30, 60):
                raise FacebonesError(
                    f"{src}:{rows[r][0]}: drop-frame timecode (;) at {rate:g} fps; drop-frame exists only at "
                    "29.97 and 59.94 — pass fps 30 or 60"
                )
            drop = nominal // 15
            minutes = 60 * hh + mm
            frames = (3600 * hh + 60 * mm + ss) * nominal + ff - drop * (minutes - minutes // 10)
            t = (frames + frac) * 1001.0 / (nominal * 1000.0)
        else:
            t = 3600.0 * hh + 60.0 * mm + ss + (ff + frac) / rate
        if t + day < prev - 43200.0:  # past midnight
            day += 86400.0
        out[r] = prev = t + day
    return out


def _check_increasing(t: np.ndarray, src: str, where: Sequence[str], unit: str) -> None:
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        raise FacebonesError(
            f"{where[i]}: time {t[i]:.6g} s is not after the previous {unit}'s {t[i - 1]:.6g} s; "
            f"times must increase — fix or delete that {unit}"
        )


# ---------------------------------------------------------------------------------------------
# JSON frames


def _read_json(data: bytes, src: str, fps: float | None, path: Path) -> Capture:
    try:
        obj = json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as e:
        raise FacebonesError(f"{src}: not UTF-8 text (byte {e.start}); save the JSON as UTF-8") from None
    except json.JSONDecodeError as e:
        raise FacebonesError(f"{src}:{e.lineno}: not valid JSON ({e.msg}); fix the file") from None
    frames = obj.get("frames") if isinstance(obj, dict) else obj
    if not isinstance(frames, list):
        raise FacebonesError(
            f'{src}: expected a list of frames {{"time": s, "weights": {{name: w}}}} or {{"frames": [...]}}; '
            "write the capture in that form"
        )
    if not frames:
        raise FacebonesError(f"{src}: no frames; record a take or pick another file")
    T = len(frames)
    W = np.zeros((T, len(ARKIT_NAMES)))
    times = np.zeros(T)
    heads: list[object] = []
    present: set[str] = set()
    unknown: list[str] = []
    for i, fr in enumerate(frames):
        where = f"{src}: frame {i}"
        if not isinstance(fr, dict):
            raise FacebonesError(
                f'{where}: expected an object {{"time": s, "weights": {{...}}}}; fix that frame'
            )
        times[i] = _frame_time(fr, i, fps, where)
        for name, value in _frame_weights(fr, where):
            if name == "_neutral":
                continue
            a = arkit_name(name)
            if a is None:
                unknown.append(str(name))
                continue
            x = _number(value)
            if x is None:
                raise FacebonesError(f"{where}: weight of {name} is {value!r}, not a number; fix that frame")
            W[i, _INDEX[a]] = x
            present.add(a)
        heads.append(fr.get("head"))
    if not present:
        raise _no_arkit(src, list(dict.fromkeys(unknown)), "names")
    _check_increasing(times, src, [f"{src}: frame {i}" for i in range(T)], "frame")
    head = None
    if any(h is not None for h in heads):
        head = np.zeros((T, 3))
        for i, h in enumerate(heads):
            vals = [h.get(k) for k in ("yaw", "pitch", "roll")] if isinstance(h, dict) else h
            nums = [_number(v) for v in vals] if isinstance(vals, list) and len(vals) == 3 else [None]
            if any(v is None for v in nums):
                raise FacebonesError(
                    f'{src}: frame {i}: "head" is {h!r}; give [yaw, pitch, roll] in radians '
                    "on every frame or on none"
                )
            head[i] = nums
    return _capture(times, W, present, head, None, _snap_rate(times - times[0], fps), unknown, src)


def _frame_time(fr: dict, i: int, fps: float | None, where: str) -> float:
    for key, scale in (
        ("time", 1.0),
        ("t", 1.0),
        ("timestamp", 1.0),
        ("timestamp_ms", 1e-3),
        ("timestampMs", 1e-3),
    ):
        if key in fr:
            x = _number(fr[key])
            if x is None:
                raise FacebonesError(f"{where}: {key} is {fr[key]!r}, not a number; fix that frame")
            return x * scale
    if fps is None:
        raise FacebonesError(f'{where}: no "time" (seconds); add one to every frame or pass fps (--fps)')
    return i / fps


def _frame_weights(fr: dict, where: str) -> list[tuple[str, object]]:
    w = fr.get("weights", fr.get("blendshapes"))
    if w is None and "faceBlendshapes" in fr:
        faces = fr["faceBlendshapes"]
        first = faces[0] if isinstance(faces, list) and faces else None
        w = first.get("categories") if isinstance(first, dict) else first
    if w is None:
        w = fr.get("categories")
    if w is None:
        return []
    if isinstance(w, dict):
        return [(str(k), v) for k, v in w.items()]
    if isinstance(w, list):
        out = []
        for c in w:
            name = (
                next((c[k] for k in ("categoryName", "category_name", "name") if k in c), None)
                if isinstance(c, dict)
                else None
            )
            value = (
                next((c[k] for k in ("score", "weight", "value") if k in c), None)
                if isinstance(c, dict)
                else None
            )
            if name is None or value is None:
                raise FacebonesError(
                    f"{where}: category {c!r} lacks a name or a score "
                    '(expected {"categoryName": ..., "score": ...})'
                )
            out.append((str(name), value))
        return out
    raise FacebonesError(
        f'{where}: "weights" must be an object {{name: w}} or a list of categories; fix that frame'
    )


# ---------------------------------------------------------------------------------------------
# glTF / GLB morph-weight animation


def _read_gltf(data: bytes, src: str, fps: float | None, path: Path) -> Capture:
    import pygltflib as gl

    from facebones.gltf_read import _accessor

    try:
        if data[:4] == b"glTF":
            gltf = gl.GLTF2.load_from_bytes(bytes(data))
        else:
            gltf = gl.GLTF2.gltf_from_json(data.decode("utf-8-sig"))
            gltf._path = path.parent
            gltf.convert_buffers(gl.BufferFormat.BINARYBLOB)
        blob = gltf.binary_blob() or b""
    except Exception as e:  # pygltflib raises many kinds on bad input
        raise FacebonesError(
            f"{src}: not a readable glTF/GLB file ({type(e).__name__}: {e}); export it again"
        ) from None

    def names_of(node_index: int | None) -> list[str]:
        if node_index is None or node_index >= len(gltf.nodes):
            return []
        mesh = gltf.nodes[node_index].mesh
        if mesh is None or mesh >= len(gltf.meshes):
            return []
        extras = gltf.meshes[mesh].extras or {}
        names = extras.get("targetNames") if isinstance(extras, dict) else None
        return [str(n) for n in names] if isinstance(names, list) else []

    all_names = [str(n) for m in gltf.meshes for n in ((m.extras or {}).get("targetNames") or [])]
    chosen = None
    for anim in gltf.animations:
        for ch in anim.channels:
            if ch.target is not None and ch.target.path == "weights":
                names = names_of(ch.target.node)
                if any(arkit_name(n) for n in names):
                    chosen = (anim, ch, names)
                    break
        if chosen:
            break
    if chosen is None:
        if not any(arkit_name(n) for n in all_names):
            raise _no_arkit(src, all_names, "morph targets in mesh.extras.targetNames")
        raise FacebonesError(
            f"{src}: the mesh has ARKit morph targets but no animation channel with path 'weights'; "
            "export the capture as a morph-weight animation"
        )
    anim, ch, names = chosen
    label = f"{src}: animation {anim.name or gltf.animations.index(anim)!r}"
    sampler = anim.samplers[ch.sampler]
    try:
        keys = np.asarray(_accessor(gltf, blob, sampler.input), dtype=np.float64).reshape(-1)
        values = np.asarray(_accessor(gltf, blob, sampler.output), dtype=np.float64).reshape(-1)
    except (FacebonesError, ValueError, IndexError, KeyError) as e:
        raise FacebonesError(f"{label}: cannot read its keyframes ({e}); export it again") from None
    K, n = len(keys), len(names)
    interp = (sampler.interpolation or "LINEAR").upper()
    per_key = 3 * n if interp == "CUBICSPLINE" else n
    if K == 0:
        raise FacebonesError(f"{label}: no keyframes; export a non-empty animation")
    if values.size != K * per_key:
        raise FacebonesError(
            f"{label}: {values.size} weight values for {K} keyframes of {n} targets ({interp}); "
            "the morph target names and the animation disagree — export it again"
        )
    values = values.reshape(K, 3, n)[:, 1] if interp == "CUBICSPLINE" else values.reshape(K, n)
    _check_increasing(keys, src, [f"{label}: keyframe {i}" for i in range(K)], "keyframe")
    rate = _snap_rate(keys - keys[0], fps)
    if interp == "STEP" and K > 1:  # hold each key until the next, sampled uniformly
        t = keys[0] + np.arange(int(math.floor((keys[-1] - keys[0]) * rate + 1e-6)) + 1) / rate
        values = values[np.clip(np.searchsorted(keys, t + 1e-9, side="right") - 1, 0, K - 1)]
        keys = t
    W = np.zeros((len(keys), len(ARKIT_NAMES)))
    present: set[str] = set()
    unknown: list[str] = []
    for j, name in enumerate(names):
        a = arkit_name(name)
        if a is None:
            unknown.append(name)
        elif a not in present:
            W[:, _INDEX[a]] = values[:, j]
            present.add(a)
    return _capture(keys, W, present, None, None, rate, unknown, src)
