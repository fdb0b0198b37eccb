"""Long recordings cut at pauses, and the pieces decoded on several cores.

One PocketSphinx utterance costs more than its length (its search and backpointer table grow with it:
60 s of speech take 3 s of CPU to align, 180 s 3.4 times that and 0.6 GB), and the Python binding
holds the GIL. So a recording longer than :data:`CHUNK_MAX_S` is cut in pauses into
chunks of at most that length, and the chunks are decoded in worker processes
(:func:`chunk_pool`). A recording that is not longer is never cut: it decodes as one utterance,
exactly as before.

Pauses come from the short-time level (:func:`facebones.speech.audio.frame_levels`): a run of at
least :data:`MIN_PAUSE_S` whose frames are all :data:`PAUSE_BELOW_DB` below the recording's loud
level, or near its noise floor in a noisy recording (:func:`pauses`). The cut is the pause's
quietest moment, so each chunk starts and ends in silence.

Examples
--------
>>> import numpy as np
>>> from facebones.speech.audio import as_audio
>>> t = np.arange(16000 * 40) / 16000
>>> x = 0.3 * np.sin(2 * np.pi * 150 * t) * (t % 10 < 9)  # 9 s tone, 1 s pause, four times
>>> [round(c, 2) for c in cut_times(as_audio(x, 16000))]
[9.49, 19.49, 29.49]
"""

from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import Executor, Future
from contextlib import contextmanager

import numpy as np

from .audio import HOP_S, LOUD_PERCENTILE, SILENCE_DBFS, SPEECH_RANGE_DB, WINDOW_S, Audio, frame_levels

__all__ = ["pauses", "cut_times", "chunk_pool", "CHUNK_MAX_S", "MIN_PAUSE_S"]

#: Recordings longer than this are cut into chunks of at most this length (when the pauses allow).
#: A bound on one decoder utterance, not a phonetic quantity: it holds several breath groups (spoken
#: phrases between breaths last 2-4 s, Lieberman 1967), so cuts fall where speakers pause anyway,
#: and the recordings people lip-sync one line at a time (a few seconds) are never cut.
CHUNK_MAX_S = 15.0
#: The shortest silence that is a pause between phrases: silent stop closures inside words last
#: under 200 ms, juncture and breath pauses from about 250 ms (Goldman-Eisler 1968's 250 ms floor).
MIN_PAUSE_S = 0.30
#: A frame is silent when its level is this far below the recording's loud level: the bottom of the
#: 30 dB range speech spans (:data:`facebones.speech.audio.SPEECH_RANGE_DB`) ...
PAUSE_BELOW_DB = SPEECH_RANGE_DB
#: ... or, in a noisy recording whose noise floor lies above that, within this much of the floor (the
#: 25 ms level of steady noise varies by a few dB from frame to frame; 6 dB holds nearly all of it) ...
NOISE_MARGIN_DB = 6.0
#: ... unless that comes nearer the loud level than ITU-T P.56's activity margin (frames within
#: 15.9 dB of the speech level count as active speech): then noise and weak speech cannot be told
#: apart by level, and only the 30 dB rule holds (a very noisy recording is not cut).
ACTIVE_MARGIN_DB = 15.9
#: The noise floor: this percentile of the frame levels (the quietest twentieth of a recording: its
#: noise, between the words and phrases of one that pauses).
FLOOR_PERCENTILE = 5.0
#: A pause is cut at its quietest moment, the level averaged over this long (a third of the shortest
#: pause: long enough to pass over one frame's dip, short enough to stay inside the pause).
QUIET_WINDOW_S = MIN_PAUSE_S / 3


def pauses(audio: Audio) -> np.ndarray:
    """Silent stretches of ``audio`` at least :data:`MIN_PAUSE_S` long.

    A 10 ms frame is silent when its 25 ms level is below

        max(L_loud - PAUSE_BELOW_DB, L_floor + NOISE_MARGIN_DB, SILENCE_DBFS)

    with ``L_loud`` the :data:`~facebones.speech.audio.LOUD_PERCENTILE` of the frame levels above
    :data:`~facebones.speech.audio.SILENCE_DBFS` (as the jaw's energy envelope) and ``L_floor`` the
    :data:`FLOOR_PERCENTILE` of all frame levels; the floor term only where it stays
    :data:`ACTIVE_MARGIN_DB` below ``L_loud``. So: 30 dB below the peaks in a clean recording, just
    above the noise in a noisy one, and none in one whose noise is within about 20 dB of its peaks.

    Returns
    -------
    numpy.ndarray, shape (k, 3)
        Start and end of each pause, seconds (the span the silent frames' windows cover), and its
        quietest moment: the frame of lowest level averaged over :data:`QUIET_WINDOW_S`, at least
        half of :data:`MIN_PAUSE_S` from either end (the one nearest the middle among equals). In
        noise the run of quiet frames can begin inside a weak word-final sound, so its middle is
        not always silence; and a stop's silent closure can end it, so its quietest frame need not be
        far from speech: the edges are kept off.

    Examples
    --------
    >>> from facebones.speech.audio import as_audio
    >>> t = np.arange(16000 * 2) / 16000
    >>> pauses(as_audio(0.3 * np.sin(2 * np.pi * 150 * t) * (t < 1), 16000)).round(2).tolist()
    [[1.0, 2.0, 1.49]]
    """
    ft, db = frame_levels(audio)
    voiced = db[db >= SILENCE_DBFS]
    if not len(voiced):
        return np.array([[0.0, audio.duration, 0.5 * audio.duration]])
    loud = float(np.percentile(voiced, LOUD_PERCENTILE))
    floor = float(np.percentile(db, FLOOR_PERCENTILE))
    noisy = floor + NOISE_MARGIN_DB if floor + NOISE_MARGIN_DB <= loud - ACTIVE_MARGIN_DB else -np.inf
    level = max(loud - PAUSE_BELOW_DB, noisy, SILENCE_DBFS)
    quiet = np.concatenate([[False], db < level, [False]])
    edges = np.flatnonzero(np.diff(quiet.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2]  # frame runs [s, e)
    t0 = np.maximum(ft[starts] - WINDOW_S / 2, 0.0)
    t1 = np.minimum(ft[ends - 1] + WINDOW_S / 2, audio.duration)
    keep = (t1 - t0) >= MIN_PAUSE_S - 1e-9
    k = max(1, int(round(QUIET_WINDOW_S / HOP_S)))
    smooth = np.convolve(db, np.ones(k) / k, mode="same")
    quietest = []
    edge = int(round(0.5 * MIN_PAUSE_S / HOP_S))
    for a, b in zip(starts[keep], ends[keep], strict=True):
        lo, hi = min(a + edge, (a + b - 1) // 2), max(b - edge, (a + b - 1) // 2 + 1)
        run = smooth[lo:hi]
        low = np.flatnonzero(run <= run.min() + 1e-9)
        quietest.append(ft[lo + low[np.argmin(np.abs(lo + low - 0.5 * (a + b - 1)))]])
    return np.column_stack([t0[keep], t1[keep], np.asarray(quietest, dtype=np.float64)])


def cut_times(audio: Audio, max_s: float = CHUNK_MAX_S) -> list[float]:
    """Where to cut ``audio`` into chunks of at most ``max_s`` seconds: in pauses.

    From the start, each cut is the quietest moment (:func:`pauses`, on the 10 ms frame grid) of the
    last pause that ends a chunk no longer than ``max_s``; where no pause lies within ``max_s`` the
    chunk runs on to the next pause (speech is never cut). A recording of at most ``max_s`` is not
    cut.

    Returns
    -------
    list of float
        Interior cut times, seconds, increasing (empty: one chunk).
    """
    if audio.duration <= max_s:
        return []
    p = pauses(audio)
    mids = [_on_frames(m) for m in p[:, 2]]
    mids = [m for m in mids if HOP_S <= m <= audio.duration - HOP_S]
    cuts: list[float] = []
    start = 0.0
    while audio.duration - start > max_s:
        inside = [m for m in mids if start < m <= start + max_s]
        later = [m for m in mids if m > start + max_s]
        nxt = inside[-1] if inside else (later[0] if later else None)
        if nxt is None:
            break
        cuts.append(nxt)
        start = nxt
    return cuts


def _on_frames(t: float) -> float:
    """``t`` rounded to PocketSphinx's 10 ms frames, so that a chunk's phone times (frames from its
    start) stay on the recording's frame grid."""
    return round(t / HOP_S) * HOP_S


class _Inline(Executor):
    """An executor that runs each call at once, in this process (one core, or one chunk)."""

    def submit(self, fn, /, *args, **kwargs):
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as e:  # handed to the caller through the future, as a pool would
            f.set_exception(e)
        return f


def cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@contextmanager
def chunk_pool(n_chunks: int, workers: int | None = None):
    """An executor for decoding ``n_chunks`` chunks: worker processes when more than one chunk and
    core (PocketSphinx holds the GIL, so threads would run one at a time), else in this process.

    Parameters
    ----------
    n_chunks : int
    workers : int, optional
        Processes at most (default: the cores this process may use; 1 in a process that is itself a
        multiprocessing worker, e.g. a job of ``facebones batch``, whose pool already fills the cores).

    Examples
    --------
    >>> with chunk_pool(1) as pool:
    ...     pool.submit(sum, [1, 2]).result()
    3

    Notes
    -----
    Workers are forked on Linux when this process runs a single thread (they start at once, with
    the model and dictionary already read), spawned otherwise (forking a threaded process can
    inherit a held lock).
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor  # its import (multiprocessing's queues) only here

    if workers is None:
        # a worker process of some pool (facebones batch's jobs): its parent spreads the work already
        workers = 1 if mp.parent_process() is not None else cores()
    n = min(int(workers), n_chunks)
    if n <= 1:
        yield _Inline()
        return

    method = "fork" if sys.platform == "linux" and threading.active_count() == 1 else "spawn"
    with ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context(method)) as ex:
        yield ex
