"""``--engine ray``: one Ray task per asset, on a local Ray or a running cluster (``--address``).

Each task is :func:`~facebones.engines.task.run_asset` with ``num_cpus=1``, its worker started with
the same one-thread environment as the local engine (``runtime_env`` ``env_vars``), so the files
are the bytes the local engine writes. A task whose worker or node dies is retried by Ray
(``max_retries``); past that the asset is recorded as failed (``error_kind`` ``lost``) and the
batch goes on. Tasks read their input and write their output by path: on a cluster, the inputs and
the output folder must be on storage every node mounts at the same path (NFS, a ReadWriteMany
volume). Only the small result rows travel through the object store.

On a stop request (:class:`~facebones.engines.Stop`, the batch's SIGINT / SIGTERM) no more tasks
are submitted and the ones in flight (at most two per CPU) are collected as they finish; a second
request cancels them. Errors of tasks that end while the batch stops (a Ctrl-C that reached the
workers too) are not recorded: a rerun runs those assets. A local Ray started here shares the
driver's fate: Ray starts its processes with a parent-death watch, so a driver killed with SIGKILL
takes its workers with it; tasks on a cluster joined with ``--address`` belong to the driver's job,
which the cluster ends when the driver is gone.

Ray is an optional extra: ``pip install 'facebones[ray]'``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator

from ..errors import FacebonesError
from . import STOP_POLL_S, Stop, task

#: Ray's retries of a task whose worker process or node died (application errors never reach Ray:
#: :func:`~facebones.engines.task.run_asset` returns them as failed rows).
MAX_RETRIES = 3
#: Object store of the local Ray this engine starts: the tasks move only result rows through it.
LOCAL_OBJECT_STORE_BYTES = 200 * 1024**2
MISSING_RAY = "--engine ray needs Ray, an optional extra: pip install 'facebones[ray]'"


def import_ray():
    """The ``ray`` module, or a one-line :class:`FacebonesError` naming the extra."""
    try:
        import ray
    except ImportError:
        raise FacebonesError(MISSING_RAY) from None
    return ray


class RayEngine:
    """Run assets as Ray tasks.

    Parameters
    ----------
    workers : int, optional
        Without ``address``: the CPUs of the local Ray started here (default: the CPU count). With
        ``address``: at most this many tasks in flight (default: the cluster's CPUs).
    address : str, optional
        A running cluster: ``"auto"``, ``"HOST:6379"`` or ``"ray://HOST:10001"`` (Ray Client).
        None: a Ray already initialised in this process, else a local one started for the batch and
        shut down after it.
    max_retries : int
        Ray's retries of a task whose worker died.
    """

    name = "ray"

    def __init__(
        self, workers: int | None = None, address: str | None = None, max_retries: int = MAX_RETRIES
    ):
        self.ray = import_ray()
        self.workers = int(workers) if workers else None
        self.address = address
        self.max_retries = max_retries
        self._started = False

    def describe(self) -> str:
        where = self.address or "local Ray"
        return f"ray ({where}, {self.workers or 'all'} CPUs)"

    def _init(self) -> None:
        ray = self.ray
        if ray.is_initialized():
            return
        kw = dict(include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
        if self.address:
            try:
                ray.init(address=self.address, **kw)
            except Exception as exc:
                raise FacebonesError(
                    f"--address {self.address}: cannot join the Ray cluster ({type(exc).__name__}: {exc})"
                ) from None
        else:
            from .local import cpu_count

            self.workers = self.workers or cpu_count()
            # "local": a new Ray of our own, never one that RAY_ADDRESS or an earlier `ray start` points to
            ray.init("local", num_cpus=self.workers, object_store_memory=LOCAL_OBJECT_STORE_BYTES, **kw)
        self._started = True

    def start(self) -> None:
        """Start (or join) Ray now: ``ray.init`` sets its own SIGTERM handler, which the batch's
        handlers, installed after this, replace while it runs."""
        self._init()

    def close(self) -> None:
        if self._started:
            self.ray.shutdown()
            self._started = False

    def run(
        self, jobs: Iterable[dict], fn: Callable[[dict], dict] = task.run_asset, stop: Stop | None = None
    ) -> Iterator[tuple]:
        """Yield ``(job, result)`` as tasks finish; ``fn`` (:func:`~facebones.engines.task.run_asset`)
        runs in the tasks. ``stop``: no more tasks submitted, those in flight yielded as they finish
        (``stop.abort``: cancelled)."""
        stop = stop or Stop()
        jobs = list(jobs)
        if not jobs:
            return
        ray = self.ray
        self._init()
        running: dict = {}
        try:
            remote = ray.remote(fn).options(
                num_cpus=1,
                max_retries=self.max_retries,
                retry_exceptions=False,
                runtime_env={"env_vars": dict(task.THREAD_ENV)},
            )
            limit = self.workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
            limit *= 2  # one queued behind each running task: no CPU waits for the driver
            todo = iter(jobs)
            for job in todo:
                running[remote.remote(job)] = job
                if len(running) >= limit:
                    break
            while running and not stop.abort:
                ready, _ = ray.wait(list(running), num_returns=1, timeout=STOP_POLL_S)
                for ref in ready:
                    job = running.pop(ref)
                    try:
                        res = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # the worker or node died past the retries
                        if stop.requested:  # interrupted with the batch: a rerun runs it
                            continue
                        res = task.lost_result(job, f"{type(exc).__name__} after {self.max_retries} retries")
                    nxt = None if stop.requested else next(todo, None)
                    if nxt is not None:
                        running[remote.remote(nxt)] = nxt
                    yield job, res
        finally:
            for ref in running:  # interrupted: nothing keeps running on a cluster that outlives us
                ray.cancel(ref)
            self.close()
