"""``--engine local``: a pool of worker processes on this machine.

``concurrent.futures.ProcessPoolExecutor`` on a *spawn* context (no forked copy of the caller's
threads or BLAS state): each worker sets one BLAS thread and imports the rig's modules once
(:func:`~facebones.engines.task.init_worker`), then runs :func:`~facebones.engines.task.run_asset`
asset after asset. At most ``2 × workers`` assets are in flight (one queued behind each running one,
so no worker waits for the parent to hand it the next): when a worker dies (killed, out of memory)
the pool breaks, and each asset that was in flight is run again alone in a fresh one-process pool;
an asset whose lone worker dies ``1 + max_retries`` times is recorded as failed (``error_kind``
``lost``) and the batch goes on.

Workers die with the batch (:func:`~facebones.engines.task.watch_parent`: ``PR_SET_PDEATHSIG`` on
Linux, a thread watching the parent everywhere), so a batch killed with SIGKILL leaves no worker
writing behind it; the pool's resource tracker ends when the last of them is gone. Workers ignore
SIGINT: on a stop request (:class:`~facebones.engines.Stop`) the queued assets are cancelled and
the running ones finish and are yielded; a second request kills the workers.
"""

from __future__ import annotations

import multiprocessing
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, CancelledError, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from . import STOP_POLL_S, Stop, task

#: Runs of an asset whose worker died, after the first.
MAX_RETRIES = 2


def cpu_count() -> int:
    """The CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


class LocalEngine:
    """Run assets in ``workers`` local processes (default: the CPU count).

    Parameters
    ----------
    workers : int, optional
        Worker processes; None: :func:`cpu_count`.
    max_retries : int
        Extra runs of an asset whose worker died.
    """

    name = "local"

    def __init__(self, workers: int | None = None, max_retries: int = MAX_RETRIES):
        self.workers = int(workers) if workers else cpu_count()
        self.max_retries = max_retries

    def describe(self) -> str:
        return f"local, {self.workers} worker process{'es' if self.workers != 1 else ''}"

    def start(self) -> None:
        """Nothing to start: the pool is made by :meth:`run`."""

    def _pool(self, n: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=task.init_worker,
            initargs=(os.getpid(),),  # the workers die with this process and leave SIGINT to it
        )

    @staticmethod
    def _kill(pool: ProcessPoolExecutor) -> None:
        """End a pool now: its workers killed (their assets' results are lost, nothing half-written)."""
        for p in list((getattr(pool, "_processes", None) or {}).values()):  # no public handle on them
            try:
                p.kill()
            except (OSError, AttributeError, ValueError):
                pass
        pool.shutdown(wait=True, cancel_futures=True)

    def run(
        self, jobs: Iterable[dict], fn: Callable[[dict], dict] = task.run_asset, stop: Stop | None = None
    ) -> Iterator[tuple]:
        """Yield ``(job, result)`` as assets finish (completion order); ``fn`` is run on every job.

        ``fn`` is :func:`~facebones.engines.task.run_asset` (another picklable function only in tests).
        ``stop`` (set by a signal handler while this iterates): no more jobs start, the running ones
        are yielded as they finish, then the iterator ends; ``stop.abort``: it ends at once, the
        workers killed. Closed early (the consumer raised), it kills its workers too.
        """
        stop = stop or Stop()
        todo = deque(jobs)
        if not todo:
            return
        isolate: deque = deque()  # in flight when a worker died: rerun one at a time
        deaths: dict[int, int] = {}
        pool = self._pool(min(self.workers, len(todo)))
        running: dict = {}
        clean = False
        try:
            while running or (todo and not stop.requested):
                if stop.abort:
                    break
                if stop.requested:  # queued, not started: cancelled (the rest of `todo` never starts)
                    for fut in [f for f in running if f.cancel()]:
                        del running[fut]
                while todo and not stop.requested and len(running) < 2 * self.workers:
                    job = todo.popleft()  # one queued behind each running
                    running[pool.submit(fn, job)] = job
                if not running:
                    continue
                done, _ = wait(running, timeout=STOP_POLL_S, return_when=FIRST_COMPLETED)
                broken = []
                for fut in done:
                    job = running.pop(fut)
                    try:
                        res = fut.result()
                    except CancelledError:
                        continue
                    except BrokenProcessPool:
                        broken.append(job)
                        continue
                    yield job, res
                if broken:  # a worker died: every asset in flight is a suspect
                    broken += list(running.values())
                    running.clear()
                    pool.shutdown(wait=True, cancel_futures=True)
                    if stop.requested:  # stopping (a signal to the group killed it): not rerun, not recorded
                        break
                    isolate.extend(broken)
                    yield from self._isolated(isolate, deaths, fn, stop)
                    pool = self._pool(min(self.workers, max(1, len(todo))))
            clean = not stop.abort
        finally:
            if clean:
                pool.shutdown(wait=True, cancel_futures=True)
            else:  # aborted, or closed early by an exception: nothing waits for the running assets
                self._kill(pool)

    def _isolated(self, isolate: deque, deaths: dict, fn, stop: Stop) -> Iterator[tuple]:
        """The suspects of a broken pool, each alone in a one-process pool: the culprit is known."""
        while isolate and not stop.requested:
            job = isolate.popleft()
            pool = self._pool(1)
            fut = pool.submit(fn, job)
            try:
                while not stop.abort:
                    done, _ = wait([fut], timeout=STOP_POLL_S)
                    if done:
                        break
                res = fut.result() if fut.done() else None
            except BrokenProcessPool:
                res = None
            finally:
                if stop.abort or not fut.done():
                    self._kill(pool)
                else:
                    pool.shutdown(wait=True, cancel_futures=True)
            if res is not None:
                yield job, res
                continue
            if stop.requested:  # died while the batch stops (a signal to the group): not recorded
                return
            n = deaths[id(job)] = deaths.get(id(job), 0) + 1
            if n > self.max_retries:
                yield job, task.lost_result(job, f"it died running this asset alone {n} times")
            else:
                isolate.appendleft(job)
