"""``--engine local``: a pool of worker processes on this machine.

``concurrent.futures.ProcessPoolExecutor`` on a *spawn* context (no forked copy of the caller's
threads or BLAS state): each worker sets one BLAS thread and imports the rig's modules once
(:func:`~facebones.engines.task.init_worker`), then runs :func:`~facebones.engines.task.run_asset`
asset after asset. At most ``2 × workers`` assets are in flight (one queued behind each running one,
so no worker waits for the parent to hand it the next): when a worker dies (killed, out of memory)
the pool breaks, and each asset that was in flight is run again alone in a fresh one-process pool;
an asset whose lone worker dies ``1 + max_retries`` times is recorded as failed (``error_kind``
``lost``) and the batch goes on.
"""

from __future__ import annotations

import multiprocessing
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from . import task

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

    def _pool(self, n: int) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=n, mp_context=multiprocessing.get_context("spawn"), initializer=task.init_worker
        )

    def run(self, jobs: Iterable[dict], fn: Callable[[dict], dict] = task.run_asset) -> Iterator[tuple]:
        """Yield ``(job, result)`` as assets finish (completion order); ``fn`` is run on every job.

        ``fn`` is :func:`~facebones.engines.task.run_asset` (another picklable function only in tests).
        """
        todo = deque(jobs)
        if not todo:
            return
        isolate: deque = deque()  # in flight when a worker died: rerun one at a time
        deaths: dict[int, int] = {}
        pool = self._pool(min(self.workers, len(todo)))
        running: dict = {}
        try:
            while todo or running:
                while todo and len(running) < 2 * self.workers:  # one queued behind each running
                    job = todo.popleft()
                    running[pool.submit(fn, job)] = job
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                broken = []
                for fut in done:
                    job = running.pop(fut)
                    try:
                        res = fut.result()
                    except BrokenProcessPool:
                        broken.append(job)
                        continue
                    yield job, res
                if broken:  # a worker died: every asset in flight is a suspect
                    broken += list(running.values())
                    running.clear()
                    pool.shutdown(wait=True, cancel_futures=True)
                    isolate.extend(broken)
                    yield from self._isolated(isolate, deaths, fn)
                    pool = self._pool(min(self.workers, max(1, len(todo))))
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def _isolated(self, isolate: deque, deaths: dict, fn) -> Iterator[tuple]:
        """The suspects of a broken pool, each alone in a one-process pool: the culprit is known."""
        while isolate:
            job = isolate.popleft()
            pool = self._pool(1)
            try:
                res = pool.submit(fn, job).result()
            except BrokenProcessPool:
                res = None
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
            if res is not None:
                yield job, res
                continue
            n = deaths[id(job)] = deaths.get(id(job), 0) + 1
            if n > self.max_retries:
                yield job, task.lost_result(job, f"it died running this asset alone {n} times")
            else:
                isolate.appendleft(job)
