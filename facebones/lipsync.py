"""``facebones speak``: a recording (or a line of text) turned into a lip-sync clip on a rig.

An edge module, like :mod:`facebones.replay`: the curves come from :mod:`facebones.speech` (phones
by forced alignment or recognition, visemes blended by dominance functions), the rig's viseme
poses from its GLB extras (``facebones.visemes``, written by ``facebones rig --visemes``), and each
frame's bone transforms are the viseme weights composed in each bone's local space
(:func:`facebones.replay.capture_clip`, the function that replays captures), clamped to the rig's
limits. The clip is appended to the rig's GLB; nothing else of it changes. The clip's glTF animation
carries its timed phones in its extras (``extras.facebones.speech``, :func:`clip_phones` reads
them), so pictures of the clip can show what is said when (``facebones render --speech-sheet``).

The jaw: every viseme pose carries its own jaw opening (JALI's jaw and lip components, set per
viseme from phonetics in ``data/visemes.json``), so the bones follow the visemes alone. The
loudness-driven jaw curve of :mod:`facebones.speech` goes to the ``JawOpen`` column of
``--weights-out`` for engines that drive ARKit shapes. With ``idle`` the rig's ARKit blink poses
(a rig made with ``--arkit``) close the lids and the head turns a little about the head frame.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .arkit import ArkitPoses
from .constants import DEFAULT_SPEECH_CLIP, DEFAULT_SPEECH_FPS
from .errors import FacebonesError
from .export import Clip

#: The ARKit shapes an idle blink drives (a rig made with --arkit has their poses).
BLINK_SHAPES = ("eyeBlinkLeft", "eyeBlinkRight")
#: Decimals of the phone times stored with a clip (milliseconds: the aligner's frames are 10 ms).
PHONE_TIME_DECIMALS = 3


@dataclass(frozen=True)
class Spoken:
    """What :func:`speak` made: the clip, the speech curves it came from and a JSON-ready report."""

    clip: Clip
    curves: object
    report: dict


def speak(
    rig: str | os.PathLike,
    audio: str | os.PathLike | None = None,
    text: str | None = None,
    *,
    out: str | os.PathLike | None = None,
    clip: str | None = None,
    fps: float = DEFAULT_SPEECH_FPS,
    idle: bool = False,
    force: bool = False,
    weights_out: str | os.PathLike | None = None,
    text_source: str = "--text",
) -> Spoken:
    """Lip-sync a rig to a recording, a transcript, or both.

    Parameters
    ----------
    rig : path
        A GLB written by ``facebones rig --visemes`` (its extras hold the viseme poses).
    audio : path, optional
        WAV, FLAC or OGG at any rate. Without it, ``text`` is timed by typical phone durations.
    text : str, optional
        The transcript (English): forced alignment with ``audio``, phone recognition without.
    out : path, optional
        Write the rig with the new clip here (``.glb``; may be ``rig`` itself, atomically).
    clip : str, optional
        Clip name (default :data:`DEFAULT_SPEECH_CLIP`); a name the rig has is refused unless ``force``.
    fps : float
        Frames per second of the clip.
    idle : bool
        Add blinks (needs a rig with ``--arkit``) and small head motion.
    force : bool
        Replace a clip of the same name.
    weights_out : path, optional
        Also write the curves as a Live Link Face CSV (``.csv``) or JSON (``.json``).
    text_source : str
        How messages name the transcript (``--text`` or the ``--text-file`` path).

    Returns
    -------
    Spoken

    Examples
    --------
    >>> import facebones, tempfile, pathlib
    >>> from facebones.api import DEMO_MESH
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = facebones.rig(DEMO_MESH, bones=12, runs=2, visemes=True).save(d / "rig.glb")
    >>> s = facebones.speak(d / "rig.glb", text="map")
    >>> s.clip.name, s.report["source"], s.report["frames"] > 5
    ('speech', 'text', True)
    """
    from .export import append_clips
    from .files import check_writable, refuse_overwrite, write_bytes
    from .replay import _skin_joints, capture_clip, free_clip_name, read_posed_rig
    from .speech import speech_curves

    rig_path = Path(rig)
    if not rig_path.is_file():
        raise FacebonesError(f"{rig_path}: no such file; give a GLB written by facebones rig --visemes")
    if out is not None and Path(out).suffix.lower() != ".glb":
        raise FacebonesError(f"{out}: speak writes a .glb; give an output ending in .glb")
    if weights_out is not None and Path(weights_out).suffix.lower() not in (".csv", ".json"):
        raise FacebonesError(f"{weights_out}: --weights-out writes .csv (Live Link Face) or .json")
    if audio is None and not (text and str(text).strip()):
        raise FacebonesError("speak needs a recording, or --text / --text-file to time phones from")
    inputs = {"RIG": rig_path} | ({"AUDIO": audio} if audio is not None else {})
    outputs = {"-o": out, "--weights-out": weights_out}
    refuse_overwrite(outputs, inputs, allow=(("-o", "RIG"),))
    for p in (out, weights_out):
        if p is not None:
            check_writable(p)
    data, doc, meta = read_posed_rig(rig_path, "visemes", "viseme poses")
    name = free_clip_name(doc, DEFAULT_SPEECH_CLIP if clip is None else clip, rig_path, force)
    names, rest_local, limits = _skin_joints(doc, rig_path)
    poses = ArkitPoses.from_json(meta["visemes"], names)
    curves = speech_curves(audio, text, fps=fps, idle=idle, text_source=text_source)
    weights = np.asarray(curves.visemes, float)[:, [list(curves.names).index(n) for n in poses.names]]
    blink = idle and curves.blink is not None and "arkit" in meta
    if blink:
        ark = ArkitPoses.from_json(meta["arkit"], names)
        rows = [list(ark.names).index(n) for n in BLINK_SHAPES]
        poses = ArkitPoses(
            tuple(poses.names) + BLINK_SHAPES,
            np.concatenate([poses.rotvec, ark.rotvec[rows]]),
            np.concatenate([poses.offset, ark.offset[rows]]),
        )
        weights = np.concatenate([weights, np.repeat(np.asarray(curves.blink, float)[:, None], 2, 1)], 1)
    fr = meta.get("frame") or {}
    frame = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]], float) if fr else None
    head = curves.head if idle and frame is not None else None
    times = np.asarray(curves.times, float)
    if len(times) < 2:  # a single frame (a one-phone text): hold it for one more frame
        times, weights = np.array([0.0, 1.0 / fps]), np.repeat(weights[:1], 2, 0)
        head = None if head is None else np.repeat(np.asarray(head)[:1], 2, 0)
    c = capture_clip(
        poses, names, rest_local, weights, times, name=name, head=head, frame=frame, limits=limits
    )
    if out is not None:
        write_bytes(out, with_phones(append_clips(data, [c], replace=force), name, curves))
    if weights_out is not None:
        from .speech.livelink import write_weights

        write_weights(curves, weights_out)
    report = {
        "clip": name,
        "source": curves.source,
        "frames": int(len(times)),
        "duration_s": round(float(times[-1]), 6),
        "fps": float(fps),
        "phones": [
            {"phone": p.phone, "start": round(p.start, 3), "end": round(p.end, 3), "word": p.word}
            for p in curves.phones
        ],
        "blinks": bool(blink),
        "head": head is not None,
        "joints": [names[j] for j in c.joints],
        "warnings": list(curves.warnings),
    }
    return Spoken(c, curves, report)


def with_phones(data: bytes, clip: str, curves) -> bytes:
    """The GLB ``data`` with the timed phones of ``curves`` in the extras of its animation ``clip``:
    ``extras.facebones.speech = {"source", "fps", "phones": [[phone, start, end, word], ...]}``
    (seconds, silence as ``"SIL"`` with word null). Everything else is kept as it was."""
    from .export import glb_container, split_glb

    doc, blob = split_glb(data)
    anim = next(a for a in doc.get("animations") or [] if a.get("name") == clip)
    d = PHONE_TIME_DECIMALS
    speech = {
        "source": curves.source,
        "fps": float(curves.fps),
        "phones": [[p.phone, round(p.start, d), round(p.end, d), p.word] for p in curves.phones],
    }
    anim.setdefault("extras", {}).setdefault("facebones", {})["speech"] = speech
    return glb_container(doc, blob)


def clip_phones(rig: str | os.PathLike, clip: str) -> list | None:
    """The timed phones stored with a speech clip of a GLB (:func:`with_phones`).

    Returns
    -------
    list of facebones.speech.Phone, or None
        None when the file has no animation ``clip`` or it carries no phones (not made by ``speak``).

    Examples
    --------
    >>> import facebones, tempfile, pathlib
    >>> from facebones.api import DEMO_MESH
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = facebones.rig(DEMO_MESH, bones=12, runs=2, visemes=True).save(d / "rig.glb")
    >>> _ = facebones.speak(d / "rig.glb", text="map", out=d / "spoken.glb")
    >>> [(p.phone, p.word) for p in clip_phones(d / "spoken.glb", "speech")][1:4]
    [('M', 'map'), ('AE', 'map'), ('P', 'map')]
    """
    from .export import split_glb
    from .speech.phones import Phone

    path = Path(rig)
    try:
        doc, _ = split_glb(path.read_bytes())
    except OSError as exc:
        raise FacebonesError(f"{path}: cannot read ({exc.strerror}); check the path") from None
    except FacebonesError as exc:
        raise FacebonesError(f"{path}: {exc}; give a GLB written by facebones speak") from None
    anim = next((a for a in doc.get("animations") or [] if a.get("name") == clip), None)
    speech = (((anim or {}).get("extras") or {}).get("facebones") or {}).get("speech")
    if not speech or not isinstance(speech.get("phones"), list):
        return None
    try:
        return [
            Phone(str(ph), float(a), float(b), None if w is None else str(w))
            for ph, a, b, w in speech["phones"]
        ]
    except (TypeError, ValueError):
        raise FacebonesError(
            f"{path}: clip {clip!r} has malformed phones in its extras; run facebones speak again"
        ) from None
