"""facebones: automatic face rigs from a static head mesh.

>>> import facebones
>>> rig = facebones.rig("head.obj")            # doctest: +SKIP
>>> rig.save("head.glb")                        # doctest: +SKIP

The public API (:mod:`facebones.api`): :func:`rig`, :func:`load_mesh`, :func:`read_rig`,
:func:`retarget` (a face capture replayed on a rig, :mod:`facebones.replay`), :func:`speak`
(lip-sync from a recording or text, :mod:`facebones.lipsync`), :func:`batch` (a
library of heads on a local process pool or Ray, :mod:`facebones.batching`), the
result types :class:`Rig`, :class:`Mesh`, :class:`RigFile`, and :class:`FacebonesError` (the one
exception type for bad input). They are imported on first use, so ``import facebones`` stays light.

Pipeline (one module per stage): ``face`` → ``topology`` → ``grouping`` → ``placement`` →
``skeleton`` → ``weights`` → ``expressions`` → ``export``; ``io``, ``api`` and ``cli`` sit at the edges.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .errors import FacebonesError

__version__ = "0.1.0"

__all__ = [
    "rig", "batch", "load_mesh", "read_rig", "retarget", "speak", "Rig", "Mesh", "RigFile", "FacebonesError",
    "__version__",
]  # fmt: skip

#: Public name → module that defines it (imported on first access: PEP 562).
_LAZY = {
    "rig": "facebones.api",
    "batch": "facebones.batching",
    "read_rig": "facebones.api",
    "Rig": "facebones.api",
    "RigFile": "facebones.api",
    "retarget": "facebones.replay",
    "speak": "facebones.lipsync",
    "load_mesh": "facebones.io",
    "Mesh": "facebones.io",
}

if TYPE_CHECKING:
    from .api import Rig, RigFile, read_rig, rig
    from .batching import batch
    from .io import Mesh, load_mesh
    from .lipsync import speak
    from .replay import retarget


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'facebones' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
