"""The one per-asset function of ``facebones batch``: :func:`run_asset`, what every engine calls.

An engine only decides *where* :func:`run_asset` runs (a local worker process, a Ray task); the rig
code, the error lines and the result fields are here, once, so the engines' outputs are the same
bytes. This module imports nothing heavy at the top: a worker sets its thread limits
(:func:`init_worker`) before NumPy is imported.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
import traceback
import warnings
from pathlib import Path
from typing import Any

#: Thread limits of every worker: one BLAS / OpenMP thread per process (the engines run one asset per
#: CPU), which also keeps the floating-point reductions, hence the output bytes, the same everywhere.
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}
#: The keyword arguments of :func:`facebones.rig` that a batch passes per asset.
RIG_OPTIONS = (
    "bones",
    "density",
    "seed",
    "runs",
    "up",
    "forward",
    "landmarks",
    "expressions",
    "clips",
    "arkit",
    "head_bone",
    "visemes",
)
#: Per-asset keys of a manifest that are not rig options: a recording (and its transcript) to lip-sync
#: the rig to with :func:`facebones.lipsync.speak` after it is written (the rig gets viseme poses).
SPEECH_OPTIONS = ("audio", "text")
#: ``error_kind`` of a failed asset: ``input`` (the head or its options: failing again on the same
#: bytes, so a rerun skips it), ``output`` (writing the rig), ``internal`` (a bug), ``lost`` (the
#: worker died: killed, out of memory); all but ``input`` are retried by a rerun.
ERROR_KINDS = ("input", "output", "internal", "lost")
_HASH_CHUNK = 1 << 20
#: ``prctl`` option of Linux: the signal a process gets when its parent dies.
PR_SET_PDEATHSIG = 1
#: Exit status of a worker whose parent (the batch) died.
ORPHAN_EXIT = 70
#: How often (s) the portable parent watch polls ``os.getppid()`` when it has no pipe to wait on.
PARENT_POLL_S = 0.5


def sha256_file(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_HASH_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _orphaned() -> None:
    os._exit(ORPHAN_EXIT)


def watch_parent(parent_pid: int, pdeathsig: bool = True) -> None:
    """Make this worker process die with its parent (the batch), however the parent dies.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``, so the kernel kills the worker when its parent
    exits, SIGKILL included. Everywhere: a daemon thread that waits on the pipe
    :func:`multiprocessing.parent_process` holds from the parent (end of file when the parent is
    gone), or polls :func:`os.getppid` without one, and ends the process (:data:`ORPHAN_EXIT`).

    Parameters
    ----------
    parent_pid : int
        The batch's process id (a worker already orphaned when this runs exits at once).
    pdeathsig : bool
        Use ``prctl`` where there is one (False: the portable watch alone, as tested).
    """
    import signal
    import sys
    import threading

    if pdeathsig and sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
            pass
    if os.getppid() != parent_pid:  # the parent died before the watch was set
        _orphaned()
    import multiprocessing
    import multiprocessing.connection

    parent = multiprocessing.parent_process()
    sentinel = getattr(parent, "sentinel", None)

    def _watch() -> None:
        if sentinel is not None:
            try:
                multiprocessing.connection.wait([sentinel])
            except OSError:
                pass
            if parent is not None and not parent.is_alive():
                _orphaned()
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        _orphaned()

    threading.Thread(target=_watch, name="facebones-parent-watch", daemon=True).start()


def init_worker(parent_pid: int | None = None) -> float:
    """Set the thread limits, then import the rig's modules: paid once per worker process.

    Parameters
    ----------
    parent_pid : int, optional
        The batch's process id: the worker dies with it (:func:`watch_parent`) and ignores SIGINT
        (a Ctrl-C reaches the whole process group: the batch decides, and collects what the
        running workers finish).

    Returns the import time (s). If NumPy was imported before (by a ``__main__`` that imports it), the
    limits are applied through threadpoolctl when it is installed.
    """
    import signal
    import sys

    if parent_pid is not None:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        watch_parent(parent_pid)
    for k, v in THREAD_ENV.items():
        os.environ[k] = v
    if "numpy" in sys.modules:  # pragma: no cover - depends on the parent's __main__
        try:
            from threadpoolctl import threadpool_limits

            threadpool_limits(1)
        except ImportError:
            pass
    t = time.perf_counter()
    from .. import api, export, expressions, pipeline  # noqa: F401
    from ..face import detect  # noqa: F401

    return time.perf_counter() - t


class _Capture(logging.Handler):
    """The rig's warnings of one asset, as the lines the CLI prints (``facebones: warning: ...``)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(f"facebones: {record.getMessage()}")


def lost_result(job: dict, why: str) -> dict:
    """The result of an asset whose worker died (after the engine's retries)."""
    _remove_stale(job)
    _remove_partial(job)
    return {
        **_empty(),
        "error": f"facebones: error: {job['input']}: the worker process died ({why}); a rerun retries it",
        "error_kind": "lost",
    }


def _empty() -> dict[str, Any]:
    return {
        "sha256": None,
        "status": "failed",
        "error": None,
        "error_kind": None,
        "wall_s": 0.0,
        "vertices": None,
        "bones": None,
        "face_found": None,
        "face_confidence": None,
        "warnings": [],
        "speech": None,
    }


def _remove_stale(job: dict) -> None:
    """A failed asset leaves no output: an earlier run's file (other options, other bytes) is removed."""
    try:
        os.unlink(job["output"])
    except OSError:
        pass


def _remove_partial(job: dict) -> None:
    """A failed asset's rig under its temporary name (``job["partial"]``), if it got that far."""
    if job.get("partial"):
        try:
            os.unlink(job["partial"])
        except OSError:
            pass


def _cell_error(job: dict, exc: Exception) -> str | None:
    """The error line of a bad per-asset value from a manifest: the manifest file and line, the asset,
    the column (CSV) or key (JSON); None when the bad value is not the manifest's."""
    param = getattr(exc, "param", None)
    if param is None or param not in (job.get("cells") or ()):
        return None
    origin = job.get("origin") or "manifest"
    what = "column" if origin.rsplit(":", 1)[0].lower().endswith(".csv") else "key"
    return f"facebones: error: {origin}: {job['input']}: {what} {param} {exc.detail}"


def speech_options(options: dict) -> dict:
    """An asset's options as rigged: with ``audio`` or ``text`` (:data:`SPEECH_OPTIONS`), ``visemes``
    is on (as ``facebones rig --visemes``), since :func:`facebones.lipsync.speak` needs the poses.

    Examples
    --------
    >>> speech_options({"audio": "line.wav", "visemes": False, "bones": 12})
    {'audio': 'line.wav', 'visemes': True, 'bones': 12}
    >>> speech_options({"bones": 12})
    {'bones': 12}
    """
    if options.get("audio") or options.get("text"):
        return {**options, "visemes": True}
    return options


def _speech_error(job: dict, exc: Exception) -> str:
    """The error line of a lip-sync that failed: the manifest's line, the asset, the column or key."""
    origin = job.get("origin") or "manifest"
    what = "column" if origin.rsplit(":", 1)[0].lower().endswith(".csv") else "key"
    cell = "audio" if job["options"].get("audio") else "text"
    return f"facebones: error: {origin}: {job['input']}: {what} {cell}: {exc}"


def _speak(job: dict, rig_path: Path) -> dict:
    """Lip-sync the written rig in place to the asset's ``audio`` / ``text``; the clip's summary."""
    from ..errors import FacebonesError
    from ..lipsync import speak

    opts = job["options"]
    if not isinstance(opts.get("audio"), (str, os.PathLike, type(None))):
        raise FacebonesError(f"must be the path of a recording, got {opts['audio']!r}")
    if rig_path.suffix.lower() != ".glb":
        raise FacebonesError(f"lip-sync writes GLB rigs; rig it with format glb, not {rig_path.suffix[1:]}")
    s = speak(rig_path, opts.get("audio"), opts.get("text"), out=rig_path)
    rep = s.report
    return {k: rep[k] for k in ("clip", "source", "frames", "duration_s", "fps")} | {
        "words": list(dict.fromkeys(p["word"] for p in rep["phones"] if p["word"])),
        "warnings": rep["warnings"],
    }


def face_confidence(rep: dict) -> float:
    """The mean confidence of the named landmarks in a rig report (0 when no face was found)."""
    lm = rep.get("landmarks") or {}
    conf = [float(c) for c in (lm.get("confidence") or {}).values() if c is not None]
    if not lm.get("face_found", True) or not conf:
        return 0.0
    return round(sum(conf) / len(conf), 4)


def run_asset(job: dict) -> dict:
    """Rig one head and save it: the function every engine runs, once per asset.

    Parameters
    ----------
    job : dict
        ``input`` (absolute path of the head), ``output`` (absolute path of the rig file, its
        extension the format) and ``options`` (keyword arguments of :func:`facebones.rig`, names
        from :data:`RIG_OPTIONS`). Optional: ``partial``, where the rig is written instead of
        ``output`` (the batch renames it once its manifest row is written); ``origin`` (a manifest's
        ``file:line``) and ``cells`` (the option names that line sets), so a bad value there is
        reported with them.

    Returns
    -------
    dict
        ``sha256`` (of the input's bytes), ``status`` (``done`` / ``failed``), ``error`` (the line
        ``facebones rig`` prints for the same failure), ``error_kind`` (:data:`ERROR_KINDS`),
        ``wall_s``, ``vertices``, ``bones`` (total), ``face_found``, ``face_confidence``
        (:func:`face_confidence`), ``warnings`` (the rig's warning lines) and ``speech`` (with audio
        or text: the clip's ``clip`` name, ``source``, ``frames``, ``duration_s``, ``fps``, the
        ``words`` aligned and the aligner's ``warnings``; else None). Never raises for a bad
        asset: a batch goes on.
    """
    from ..errors import FacebonesError, error_line
    from ..io import os_fault

    t0 = time.perf_counter()
    res = _empty()
    fb_log = logging.getLogger("facebones")
    cap = _Capture()
    fb_log.addHandler(cap)
    propagate, fb_log.propagate = fb_log.propagate, False  # the warnings go to the row, not a worker's stderr
    stage = "input"
    try:
        try:
            res["sha256"] = sha256_file(job["input"])
        except OSError:
            pass  # missing, a folder, unreadable: the loader's message says which
        from ..api import rig

        with warnings.catch_warnings():  # numpy's and the libraries' warnings never reach a terminal
            warnings.simplefilter("ignore")
            opts = speech_options(job["options"])
            r = rig(job["input"], **{k: v for k, v in opts.items() if k in RIG_OPTIONS}, progress=None)
            stage = "output"
            saved = Path(job.get("partial") or job["output"])
            r.save(saved)
            if opts is not job["options"]:
                stage = "speech"
                res["speech"] = _speak(job, saved)
        rep = r.report()
        res.update(
            status="done",
            vertices=int(rep["vertices"]),
            bones=int(rep["bones"]["total"]),
            face_found=bool(rep["landmarks"].get("face_found", True)),
            face_confidence=face_confidence(rep),
        )
    except FacebonesError as exc:
        if stage == "speech":  # the asset's recording or transcript: the same bytes fail again
            res.update(error=_speech_error(job, exc), error_kind="input")
        else:
            res.update(error=_cell_error(job, exc) or error_line(exc), error_kind=stage)
    except Exception as exc:  # a bug on one head: recorded with its traceback, the batch goes on
        fault = (
            os_fault(exc, verb="cannot read" if stage == "input" else "cannot write")
            if isinstance(exc, OSError)
            else None
        )
        if fault is not None:  # a full disk, a quota, a read-only folder: the user's system, in words
            res.update(error=error_line(fault), error_kind="input" if stage == "input" else "output")
        else:
            res.update(error=error_line(exc), error_kind="internal", traceback=traceback.format_exc())
    finally:
        fb_log.removeHandler(cap)
        fb_log.propagate = propagate
    if res["status"] != "done":
        _remove_stale(job)
        _remove_partial(job)
    res["warnings"] = cap.lines
    res["wall_s"] = round(time.perf_counter() - t0, 3)
    return res
