"""Reading a recording: WAV, FLAC or OGG (libsndfile, through ``soundfile``) to 16 kHz mono.

:func:`read_audio` returns an :class:`Audio` (float samples in [-1, 1] at :data:`RATE`);
:func:`energy_envelope` is the short-time RMS level the jaw follows; :func:`is_silent` says when
a recording holds no speech at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from facebones.errors import FacebonesError

__all__ = ["Audio", "read_audio", "as_audio", "energy_envelope", "is_silent", "RATE"]

#: The acoustic model's sample rate (PocketSphinx's en-us model is trained on 16 kHz speech).
RATE = 16000
#: Analysis window and hop of the energy envelope: 25 ms / 10 ms, the usual short-time frame of
#: speech analysis (and PocketSphinx's own frame rate of 100 per second).
WINDOW_S = 0.025
HOP_S = 0.010
#: A recording whose loudest 25 ms frame is below this level (dB re full scale) holds no speech:
#: a quiet room recorded at speech gain sits around -60 to -50 dBFS, and speech peaks near -20 to -6.
SILENCE_DBFS = -50.0
#: The level range the envelope maps to [0, 1]: speech spans about 30 dB between its peaks and its
#: weakest audible parts (the dynamic range ANSI S3.5-1997, the Speech Intelligibility Index, assumes).
SPEECH_RANGE_DB = 30.0
#: The loud reference of the envelope: this percentile of the frame levels above the silence level
#: (peaks of a recording, robust to a click).
LOUD_PERCENTILE = 95.0

#: Zero padding after the signal before Fourier resampling, so its end does not ring into its start.
RESAMPLE_GUARD_S = 0.05

_SUFFIXES = "WAV, FLAC or OGG"


@dataclass(frozen=True, eq=False)
class Audio:
    """A mono recording at :data:`RATE`.

    Attributes
    ----------
    samples : numpy.ndarray, shape (N,), float32
        Samples in [-1, 1] at :data:`RATE` per second.
    rate : int
        :data:`RATE`.
    source : str
        The file read, or ``"<array>"``.
    source_rate : int
        The rate of the file before resampling.
    """

    samples: np.ndarray
    rate: int
    source: str
    source_rate: int

    @property
    def duration(self) -> float:
        """Seconds of audio."""
        return len(self.samples) / self.rate

    def pcm16(self) -> bytes:
        """The samples as 16-bit signed little-endian PCM (what PocketSphinx decodes)."""
        return (np.clip(self.samples, -1.0, 1.0) * 32767.0).astype("<i2").tobytes()


def read_audio(path: str | PathLike[str]) -> Audio:
    """Read a recording (WAV, FLAC, OGG; any sample rate; any channel count) as 16 kHz mono.

    Channels are averaged; another rate is converted by band-limited Fourier interpolation
    (:func:`_resample`).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Audio

    Raises
    ------
    FacebonesError
        The file is missing, not audio libsndfile reads, or holds no samples.

    Examples
    --------
    >>> import pathlib, tempfile, numpy as np, soundfile as sf
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "tone.flac"
    >>> sf.write(p, 0.3 * np.sin(np.linspace(0, 2000, 44100)), 44100)
    >>> a = read_audio(p)
    >>> a.rate, a.source_rate, round(a.duration, 3)
    (16000, 44100, 1.0)
    """
    try:
        import soundfile as sf
    except ImportError:
        raise FacebonesError(
            "reading audio needs soundfile, an optional extra: pip install 'facebones[speech]'"
        ) from None
    p = Path(path)
    if not p.is_file():
        raise FacebonesError(f"{p}: no such audio file; give a {_SUFFIXES} recording")
    try:
        data, rate = sf.read(str(p), dtype="float32", always_2d=True)
    except (RuntimeError, TypeError, ValueError) as e:  # soundfile.LibsndfileError is a RuntimeError
        why = str(e).split(":")[-1].strip() or type(e).__name__
        raise FacebonesError(
            f"{p}: not a readable audio file ({why}); give a {_SUFFIXES} recording"
        ) from None
    return as_audio(data, rate, source=str(p))


def as_audio(samples: np.ndarray, rate: int, *, source: str = "<array>") -> Audio:
    """Samples of any rate, shape (N,) or (N, channels), as a 16 kHz mono :class:`Audio`.

    Examples
    --------
    >>> a = as_audio(np.zeros((8000, 2)), 8000)
    >>> a.samples.shape, a.rate
    ((16000,), 16000)
    """
    x = np.asarray(samples)
    if np.issubdtype(x.dtype, np.integer):
        x = x.astype(np.float64) / float(np.iinfo(x.dtype).max)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 2:
        x = x.mean(axis=1)
    if x.ndim != 1 or len(x) == 0:
        raise FacebonesError(f"{source}: the recording holds no samples; give a recording with speech")
    if not np.all(np.isfinite(x)):
        raise FacebonesError(f"{source}: the recording has non-finite samples (NaN or inf); re-export it")
    rate = int(rate)
    if rate <= 0:
        raise FacebonesError(f"{source}: sample rate {rate} is not positive; re-export the recording")
    if rate != RATE:
        x = _resample(x, rate)
    return Audio(samples=np.clip(x, -1.0, 1.0).astype(np.float32), rate=RATE, source=source, source_rate=rate)


def _smooth_at_least(k: int) -> int:
    """The smallest integer >= k whose prime factors are 2, 3, 5 and 7 (a fast FFT length)."""
    best = None
    p2 = 1
    while p2 < 2 * k:
        p3 = p2
        while p3 < 2 * k:
            p5 = p3
            while p5 < 2 * k:
                p7 = p5
                while p7 < k:
                    p7 *= 7
                best = p7 if best is None else min(best, p7)
                p5 *= 5
            p3 *= 3
        p2 *= 2
    return int(best)


def _resample(x: np.ndarray, rate: int) -> np.ndarray:
    """``x`` at ``rate`` resampled to :data:`RATE` by band-limited (Fourier) interpolation.

    The signal is zero-padded (a guard of :data:`RESAMPLE_GUARD_S` against wrap-around, then up to
    a length ``n'`` that is a multiple of ``rate / g`` with a fast factorisation,
    ``g = gcd(rate, RATE)``), its spectrum cut at the lower Nyquist frequency (the ideal anti-aliasing
    low-pass) and re-synthesised at exactly ``n' * RATE / rate`` samples, then cropped to
    ``round(N * RATE / rate)``. numpy's FFT only: scipy.signal's import alone takes over a second.
    """
    g = math.gcd(rate, RATE)
    up, down = RATE // g, rate // g
    n = len(x)
    n_pad = down * _smooth_at_least(-(-(n + int(RESAMPLE_GUARD_S * rate)) // down))
    m_pad = n_pad // down * up
    spec = np.fft.rfft(x, n=n_pad)
    keep = min(len(spec), m_pad // 2 + 1)
    out = np.zeros(m_pad // 2 + 1, dtype=complex)
    out[:keep] = spec[:keep]
    if m_pad % 2 == 0 and n_pad > m_pad:
        out[-1] = out[-1].real  # the new Nyquist bin of an even length is real
    y = np.fft.irfft(out, n=m_pad) * (m_pad / n_pad)
    return y[: max(1, int(round(n * up / down)))]


def frame_levels(audio: Audio) -> tuple[np.ndarray, np.ndarray]:
    """Short-time RMS level of ``audio`` in dB re full scale, every :data:`HOP_S`.

    Returns
    -------
    times : numpy.ndarray, shape (K,)
        Centre of each frame, seconds.
    db : numpy.ndarray, shape (K,)
        ``20 log10(rms)`` of a :data:`WINDOW_S` Hann-windowed frame (floored at -120 dB).
    """
    x = audio.samples.astype(np.float64)
    win = int(round(WINDOW_S * audio.rate))
    hop = int(round(HOP_S * audio.rate))
    if len(x) < win:
        x = np.pad(x, (0, win - len(x)))
    w = np.hanning(win)
    frames = np.lib.stride_tricks.sliding_window_view(x * x, win)[::hop]
    n = len(frames)
    rms = np.sqrt(np.maximum(frames @ w, 0.0) / w.sum())
    times = (hop * np.arange(n) + win / 2) / audio.rate
    return times, 20.0 * np.log10(np.maximum(rms, 1e-6))


def is_silent(audio: Audio) -> bool:
    """True when no 25 ms frame of ``audio`` reaches :data:`SILENCE_DBFS`.

    Examples
    --------
    >>> is_silent(as_audio(np.zeros(16000), 16000)), is_silent(as_audio(0.2 * np.ones(16000), 16000))
    (True, False)
    """
    return bool(frame_levels(audio)[1].max() < SILENCE_DBFS)


def energy_envelope(audio: Audio, times: np.ndarray) -> np.ndarray:
    """The speech level at ``times``, in [0, 1]: 1 at the recording's loud peaks, 0 at
    :data:`SPEECH_RANGE_DB` below them or quieter.

    ``e = clip((L - (L_loud - R)) / R, 0, 1)`` with ``L`` the frame level in dB, ``L_loud`` the
    :data:`LOUD_PERCENTILE` of the levels above :data:`SILENCE_DBFS` and ``R`` =
    :data:`SPEECH_RANGE_DB`; linearly interpolated between the 10 ms frames.

    Parameters
    ----------
    audio : Audio
    times : numpy.ndarray, shape (T,)
        Seconds.

    Returns
    -------
    numpy.ndarray, shape (T,)

    Examples
    --------
    >>> t = np.arange(32000) / 16000
    >>> a = as_audio(np.where(t < 1, 0.5, 0.0) * np.sin(2 * np.pi * 200 * t), 16000)
    >>> energy_envelope(a, np.array([0.5, 1.5])).round(2).tolist()
    [1.0, 0.0]
    """
    ft, db = frame_levels(audio)
    voiced = db[db >= SILENCE_DBFS]
    loud = np.percentile(voiced, LOUD_PERCENTILE) if len(voiced) else SILENCE_DBFS
    e = np.clip((db - (loud - SPEECH_RANGE_DB)) / SPEECH_RANGE_DB, 0.0, 1.0)
    return np.interp(np.asarray(times, dtype=np.float64), ft, e)
