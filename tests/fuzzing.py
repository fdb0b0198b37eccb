"""Corrupted copies of a mesh file and a forked CLI run, for the fault tests (tests/test_faults.py).

Each corruption is what a broken download, a bad disk or a careless export does to a file: bytes
flipped, bytes inserted or deleted, the file cut short, a chunk repeated, a number made huge,
infinite or NaN, a line of garbage. ``run_forked`` runs ``facebones.cli.main`` in a forked child
(the package imported once in the parent), its stderr on a file of its own, so hundreds of runs
cost what the rigs cost, not hundreds of interpreter start-ups, and each run is a separate process
as on the command line (its exit status, its stderr, nothing shared back).
"""

from __future__ import annotations

import logging
import os
import re
import signal
import sys
import tempfile
import time
import warnings

import numpy as np

#: Seconds one forked CLI run may take before it counts as hung.
RUN_TIMEOUT_S = 60.0

_NUMBER = re.compile(rb"-?\d+\.\d+(?:[eE][-+]?\d+)?")
_HUGE = (b"3e38", b"-1e308", b"1e400", b"inf")
_GARBAGE = (b"f 1 2", b"v 1 2", b"f 0 0 0", b"f 99999 1 2", b"vt", b"v a b c", b"f 1/2/3/4 5", b"end_header")


def corrupt(data: bytes, rng: np.random.Generator, text: bool) -> bytes:
    """One random corruption of ``data`` (a file's bytes); ``text`` adds number and line edits."""
    b = bytearray(data)
    n = len(b)
    kinds = ["flip", "insert", "delete", "truncate", "repeat", "zero"]
    if text:
        kinds += ["huge", "nan", "garbage_line", "swap_lines"]
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "flip":
        for i in rng.integers(0, n, int(rng.integers(1, 40))):
            b[i] ^= 1 << int(rng.integers(8))
    elif kind == "insert":
        at = int(rng.integers(0, n))
        b[at:at] = rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8).tobytes()
    elif kind == "delete":
        at = int(rng.integers(0, n))
        del b[at : at + int(rng.integers(1, 512))]
    elif kind == "truncate":
        del b[int(rng.integers(0, n)) :]
    elif kind == "repeat":
        at = int(rng.integers(0, n))
        b[at:at] = b[at : at + int(rng.integers(1, 2048))]
    elif kind == "zero":
        at = int(rng.integers(0, n))
        b[at : at + int(rng.integers(1, 256))] = bytes(min(n - at, 256))[: len(b[at : at + 256])]
    else:
        nums = list(_NUMBER.finditer(bytes(b)))
        if kind in ("huge", "nan") and nums:
            out = bytes(b)
            picks = rng.choice(len(nums), min(len(nums), int(rng.integers(1, 4))), replace=False)
            for m in sorted(picks)[::-1]:
                s, e = nums[int(m)].span()
                val = _HUGE[int(rng.integers(len(_HUGE)))] if kind == "huge" else b"nan"
                out = out[:s] + val + out[e:]
            return out
        lines = bytes(b).split(b"\n")
        i = int(rng.integers(0, len(lines)))
        if kind == "garbage_line":
            lines.insert(i, _GARBAGE[int(rng.integers(len(_GARBAGE)))])
        else:
            j = int(rng.integers(0, len(lines)))
            lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    return bytes(b)


def _spawn(argv: list[str], err) -> int:
    """Fork a child that runs ``facebones.cli.main(argv)`` with fds 1 and 2 on ``err``; its pid."""
    from facebones.cli import main

    pid = os.fork()
    if pid:
        return pid
    rc = 99  # the child: never returns into the parent's code
    try:
        os.dup2(err.fileno(), 2)
        os.dup2(err.fileno(), 1)
        # as a fresh interpreter has them: streams on fds 1 and 2 (not a test runner's capture), no
        # log handlers, Python's default warning filters
        sys.stderr = open(2, "w", closefd=False, buffering=1)
        sys.stdout = open(1, "w", closefd=False, buffering=1)
        logging.getLogger().handlers.clear()
        warnings.resetwarnings()
        warnings.simplefilter("default")
        rc = main(list(argv))
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 2
    except BaseException:
        import traceback

        traceback.print_exc()
    finally:
        sys.stderr.flush()
        sys.stdout.flush()
        os._exit(rc)


def run_many(argvs: list[list[str]], jobs: int = 2, timeout: float = RUN_TIMEOUT_S) -> list[tuple[int, str]]:
    """``facebones.cli.main(argv)`` for each command line, each in a forked child, ``jobs`` at a time.

    Returns
    -------
    list of (int, str)
        Per command line, in order: the exit status and what the child wrote on stderr and stdout.
        A child that raised out of ``main`` printed its traceback and exited 99; one that ran longer
        than ``timeout`` seconds was killed: status −9 and "timeout" appended to its text.
    """
    results: list = [None] * len(argvs)
    running: dict[int, tuple] = {}  # pid → (index, stderr file, start)
    todo = list(range(len(argvs)))[::-1]
    while todo or running:
        while todo and len(running) < jobs:
            i = todo.pop()
            err = tempfile.TemporaryFile()
            running[_spawn(argvs[i], err)] = (i, err, time.monotonic())
        for pid, (i, err, t0) in list(running.items()):
            done, status = os.waitpid(pid, os.WNOHANG)
            late = not done and time.monotonic() - t0 > timeout
            if late:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            if done or late:
                err.seek(0)
                text = err.read().decode("utf-8", "replace")
                err.close()
                results[i] = (-9, text + "\ntimeout") if late else (os.waitstatus_to_exitcode(status), text)
                del running[pid]
        time.sleep(0.005)
    return results


def run_forked(argv: list[str], timeout: float = RUN_TIMEOUT_S) -> tuple[int, str]:
    """One command line through :func:`run_many`: (exit status, stderr and stdout)."""
    return run_many([argv], jobs=1, timeout=timeout)[0]
