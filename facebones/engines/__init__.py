"""Where ``facebones batch`` runs its assets: a local process pool or Ray tasks.

Both engines run the same per-asset function, :func:`facebones.engines.task.run_asset`, with the
same one-thread worker environment; they differ only in where it runs, so their files are
byte-identical. An engine is made by :func:`make_engine` and has ``run(jobs)``, an iterator of
``(job, result)`` in completion order, and ``describe()``. Nothing heavy is imported here (the workers
import this package before setting their thread limits).
"""

from __future__ import annotations

from ..errors import FacebonesError

#: The engine names of ``facebones batch --engine``.
ENGINES = ("local", "ray")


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
