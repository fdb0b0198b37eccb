"""Where ``facebones batch`` runs its assets: a local process pool or Ray tasks.

Both engines run the same per-asset function, :func:`facebones.engines.task.run_asset`, with the
same one-thread worker environment; they differ only in where it runs, so their files are
byte-identical. An engine is made by :func:`make_engine` and has ``start()`` (before the batch
installs its signal handlers: Ray sets its own), ``run(jobs, stop=...)``, an iterator of ``(job,
result)`` in completion order, and ``describe()``. A :class:`Stop` set while ``run`` iterates (the
batch's SIGINT / SIGTERM handler) makes the engine hand out no more work and yield only the results of
the assets already running; set twice, it stops them at once. Nothing heavy is imported here (the
workers import this package before setting their thread limits).
"""

from __future__ import annotations

from ..errors import FacebonesError

#: The engine names of ``facebones batch --engine``.
ENGINES = ("local", "ray")
#: How often (s) an engine waiting for results looks at its :class:`Stop`.
STOP_POLL_S = 0.2


class Stop:
    """A batch's stop request, set from a signal handler and read by the engine's loop.

    Attributes
    ----------
    requested : bool
        Hand out no more work; yield the results of the assets already running, then return.
    abort : bool
        A second request: stop the running assets too (their results are lost, never half-written).
    signum : int or None
        The first signal received.
    """

    def __init__(self):
        self.requested = False
        self.abort = False
        self.signum: int | None = None

    def request(self, signum: int | None = None) -> None:
        """Ask for a stop; a second call asks to abort. Safe in a signal handler (flags only)."""
        if self.requested:
            self.abort = True
        else:
            self.requested = True
            self.signum = signum


def make_engine(name: str, workers: int | None = None, address: str | None = None):
    """The engine called ``name`` (:data:`ENGINES`).

    Raises
    ------
    FacebonesError
        An unknown name, ``address`` with the local engine, Ray missing for ``ray``.
    """
    if name == "local":
        if address:
            raise FacebonesError("--address joins a Ray cluster: use it with --engine ray")
        from .local import LocalEngine

        return LocalEngine(workers)
    if name == "ray":
        from .ray_engine import RayEngine

        return RayEngine(workers, address)
    raise FacebonesError(f"--engine must be one of {', '.join(ENGINES)}, got {name!r}")
