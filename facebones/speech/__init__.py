"""Speech to viseme weight curves: what ``facebones speak`` animates a rig with.

:func:`speech_curves` takes a recording, a transcript, or both, and returns :class:`SpeechCurves`:
the 15 Oculus viseme weights per frame, a jaw opening, the timed phones, and optionally blinks and
head motion. It does not know the rig; turning the curves into a clip is the caller's.

Choices (what is used, and why):

* **Model: CMU PocketSphinx 5** (``pocketsphinx`` on PyPI, BSD-2-Clause) and the US English model
  its wheel ships (``model/en-us``: the continuous 16 kHz acoustic model ``en-us``, the CMU
  pronouncing dictionary ``cmudict-en-us.dict``, 134 860 entries, and the phone trigram
  ``en-us-phone.lm.bin``). Nothing is downloaded; decoding is offline, on the CPU.
* **With a transcript: forced alignment** — a word-level Viterbi pass (``set_align_text``) then a
  phone-level pass (``set_alignment`` / ``get_alignment``), 10 ms frames
  (:func:`facebones.speech.phones.align`). The decoder gets the dictionary lines of the transcript's
  words only (the dictionary is binary-searched in its sorted file: loading it whole costs 0.12 s).
  Words outside the dictionary are spelled by rule; a transcript mostly outside it, or with several
  frequent words of another language, is refused as not English.
* **Without: phone recognition** — PocketSphinx's ``allphone`` search with the phone trigram
  (language weight 2 as its phoneme-recognition documentation gives; beams 1e-10)
  (:func:`facebones.speech.phones.recognise`). Much less accurate than alignment: give the
  transcript when there is one.
* **Text alone: Klatt's (1979) duration rules** (:func:`facebones.speech.phones.text_phones`).
* **Phones → visemes: Oculus Lipsync's viseme reference**, then **Cohen–Massaro (1993) dominance
  blending** with **JALI's closure rule** (bilabials and labiodentals always close) and **JALI's
  jaw from loudness** (:mod:`facebones.speech.timeline`).
* **Audio** through libsndfile (``soundfile``): WAV, FLAC, OGG at any rate, mixed to mono and
  resampled to 16 kHz by band-limited Fourier interpolation in numpy (scipy.signal's import alone
  takes over a second) (:mod:`facebones.speech.audio`).
* **Long recordings** (over 15 s, :data:`facebones.speech.chunks.CHUNK_MAX_S`) are cut in the
  quietest moment of pauses (energy below the speech range, or near the noise floor of a noisy
  recording, for at least 0.3 s) into chunks of at most that
  length; the transcript's words are shared out chunk by chunk in order (a word pass per chunk that
  may stop after any word), and the chunks are aligned — or recognised — in worker processes, one
  per core (PocketSphinx holds the GIL). Cost and memory grow with the length, not faster
  (:mod:`facebones.speech.chunks`). Shorter recordings are one utterance, as before.
* **Limits.** US English only. Allphone recognition misses many consonants (word-final bilabials
  among them). A long recording without pauses of 0.3 s is one utterance (slow, large).

Both libraries are the optional extra ``facebones[speech]``.

Examples
--------
>>> c = speech_curves(text="Hello, world.")
>>> c.visemes.shape[1], c.source, c.names[1]
(15, 'text', 'viseme_PP')
>>> bool(abs(c.visemes.sum(axis=1) - 1).max() < 1e-9)
True
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from os import PathLike

import numpy as np

from facebones.errors import FacebonesError

from .audio import Audio, energy_envelope, is_silent, read_audio
from .phones import Phone, align, recognise, text_phones
from .timeline import VISEMES, blend, blink_curve, frame_times, head_curve, jaw_curve

__all__ = ["SpeechCurves", "speech_curves", "Phone", "VISEMES", "MAX_FPS"]

_log = logging.getLogger(__name__)

#: Highest frame rate accepted (a sample per 4 ms: finer than any phone boundary PocketSphinx gives).
MAX_FPS = 240.0


@dataclass(frozen=True, eq=False)
class SpeechCurves:
    """Viseme weight curves of one utterance.

    Attributes
    ----------
    times : numpy.ndarray, shape (T,)
        Frame times, seconds, ``0, 1/fps, ...`` to the end of the speech.
    visemes : numpy.ndarray, shape (T, 15)
        Oculus viseme weights in :attr:`names` order, each row in [0, 1] summing to 1.
    names : tuple of str
        :data:`~facebones.speech.timeline.VISEMES` (``viseme_sil`` … ``viseme_U``).
    jaw : numpy.ndarray, shape (T,)
        Jaw opening in [0, 1] (1: an open vowel at full loudness).
    phones : tuple of Phone
        The timed phones the curves were made from (silence as ``"SIL"``).
    blink : numpy.ndarray, shape (T,), or None
        Eyelid closure in [0, 1] (both eyes); None unless ``idle``.
    head : numpy.ndarray, shape (T, 3), or None
        Head yaw, pitch, roll in radians; None unless ``idle``.
    fps : float
    source : str
        ``"aligned"`` (audio and transcript), ``"recognised"`` (audio), ``"text"`` (no audio) or
        ``"silence"`` (audio without speech: a rest clip).
    warnings : tuple of str
        One line per thing the user should be told (silence); each is also logged once
        (``facebones.speech`` logger, ``"warning: ..."``, the form the CLI shows).
    """

    times: np.ndarray
    visemes: np.ndarray
    names: tuple[str, ...]
    jaw: np.ndarray
    phones: tuple[Phone, ...]
    blink: np.ndarray | None
    head: np.ndarray | None
    fps: float
    source: str
    warnings: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def column(self, name: str) -> np.ndarray:
        """One viseme's weights over time, shape (T,), by name (``"viseme_PP"`` or ``"PP"``)."""
        key = name if name.startswith("viseme_") else f"viseme_{name}"
        if key not in self.names:
            raise FacebonesError(f"{name!r} is not an Oculus viseme; use one of {', '.join(self.names)}")
        return self.visemes[:, self.names.index(key)]


def speech_curves(
    audio: str | PathLike[str] | Audio | None = None,
    text: str | None = None,
    fps: float = 30,
    idle: bool = False,
    *,
    seed: int = 0,
    text_source: str = "--text",
) -> SpeechCurves:
    """Viseme, jaw (and idle) curves from a recording, a transcript, or both.

    Parameters
    ----------
    audio : path-like or Audio, optional
        WAV, FLAC or OGG at any rate (:func:`~facebones.speech.audio.read_audio`).
    text : str, optional
        What is said (English). With ``audio``: forced alignment; alone: Klatt durations.
    fps : float, default 30
        Frames per second of the curves, in (0, :data:`MAX_FPS`].
    idle : bool, default False
        Add blinks and small head motion.
    seed : int, default 0
        Seed of the idle motion (the same seed gives the same blinks).
    text_source : str, default "--text"
        How error messages name the transcript (e.g. the ``--text-file`` path).

    Returns
    -------
    SpeechCurves

    Raises
    ------
    FacebonesError
        No input, a bad fps, unreadable or empty audio, a transcript with no English word, or one
        that cannot be aligned. Silence is not an error: a rest clip with a warning.

    Examples
    --------
    >>> c = speech_curves(text="bob", fps=100)
    >>> [p.phone for p in c.phones]
    ['SIL', 'B', 'AA', 'B', 'SIL']
    >>> b = c.phones[1]
    >>> float(c.column("PP")[int(round(b.centre * 100))])
    1.0
    """
    if audio is None and text is None:
        raise FacebonesError("speech needs a recording, a transcript (text), or both; give one")
    try:
        fps = float(fps)
    except (TypeError, ValueError):
        raise FacebonesError(f"fps {fps!r} is not a number; give frames per second, e.g. 30") from None
    if not (0 < fps <= MAX_FPS):
        raise FacebonesError(f"fps {fps:g} is out of range; give frames per second in (0, {MAX_FPS:g}]")
    if text is not None and not isinstance(text, str):
        raise FacebonesError(f"text must be a string, not {type(text).__name__}")

    warnings: list[str] = []
    level = None
    if audio is None:
        phones = text_phones(text, what=text_source)  # type: ignore[arg-type]
        source = "text"
        duration = phones[-1].end
    else:
        a = audio if isinstance(audio, Audio) else read_audio(audio)
        duration = a.duration
        if is_silent(a):
            phones, source = (Phone("SIL", 0.0, duration),), "silence"
            warnings.append(f"{a.source}: the recording is silent (no speech found); the clip is at rest")
        elif text is not None:
            phones, source = align(a, text, what=text_source), "aligned"
        else:
            phones, source = recognise(a), "recognised"
            if all(p.phone == "SIL" for p in phones):
                source = "silence"
                warnings.append(f"{a.source}: no speech recognised in the recording; the clip is at rest")
        if source != "silence":
            level = energy_envelope(a, frame_times(duration, fps))
    for w in warnings:
        _log.warning("warning: %s", w)

    times = frame_times(duration, fps)
    W, targets = blend(phones, times)
    jaw = jaw_curve(targets, level, fps) if source != "silence" else np.zeros(len(times))
    blink = head = None
    if idle:
        blink = blink_curve(times, seed)
        head = head_curve(times, level, fps, seed)
    return SpeechCurves(
        times=times,
        visemes=W,
        names=VISEMES,
        jaw=jaw,
        phones=tuple(phones),
        blink=blink,
        head=head,
        fps=fps,
        source=source,
        warnings=tuple(warnings),
    )
