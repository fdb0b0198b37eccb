import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", REPO.parent / "shared" / "corpus"))


def in_ci() -> bool:
    """CI runs ``.ci/run`` with ``CI=true``: there, a missing resource is a failure, not a skip."""
    return os.environ.get("CI") == "true"


def require(condition, what_and_fix: str) -> None:
    """Stop the test unless ``condition`` holds: fail under ``CI=true``, skip otherwise.

    The one place a test may skip for missing data or a missing tool (corpus, node, Blender venv,
    Chromium, usd-core). ``what_and_fix`` says what is missing and how to get it.
    """
    if condition:
        return
    if in_ci():
        pytest.fail(f"CI=true and {what_and_fix}", pytrace=False)
    pytest.skip(what_and_fix)


def require_usd():
    """usd-core's ``pxr`` (with ``pxr.Usd`` and ``pxr.UsdSkel`` loaded), else stop the test (``require``)."""
    try:
        import pxr
        from pxr import Usd, UsdSkel  # noqa: F401
    except ImportError:
        pxr = None
    require(pxr is not None, "usd-core (pxr) is not installed: run scripts/setup.sh (facebones[usd])")
    return pxr


def corpus_file(rel: str) -> Path:
    p = CORPUS / rel
    require(p.exists(), f"corpus file {p} not present (set FACEBONES_CORPUS)")
    return p


@pytest.fixture(scope="session")
def ict_rig():
    from facebones.io import load_mesh
    from facebones.pipeline import rig

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    return rig(m.V, m.parts)


@pytest.fixture(scope="session")
def suzanne():
    from facebones.io import load_mesh

    return load_mesh(corpus_file("suzanne/suzanne.obj"))


def synthetic_head(n_t=40, n_p=64, mouth_groove=False):
    """An ellipsoid open at the neck with a nose bump at the front (+z), up +y; optionally a
    horizontal mouth groove below the nose. Returns (V (n, 3), F (m, 3))."""
    import numpy as np

    t = np.linspace(0.02, 0.8 * np.pi, n_t)
    p = np.linspace(0, 2 * np.pi, n_p, endpoint=False)
    T, Pp = np.meshgrid(t, p, indexing="ij")
    X = np.sin(T) * np.sin(Pp)
    Y = 1.3 * np.cos(T)
    Z = 1.1 * np.sin(T) * np.cos(Pp)
    Z = Z + 0.35 * np.exp(-((X / 0.18) ** 2 + ((Y + 0.1) / 0.25) ** 2)) * (Z > 0)
    if mouth_groove:
        Z = Z - 0.08 * np.exp(-((X / 0.3) ** 2 + ((Y + 0.55) / 0.04) ** 2)) * (Z > 0)
    V = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    F = []
    for i in range(n_t - 1):
        for j in range(n_p):
            a, b = i * n_p + j, i * n_p + (j + 1) % n_p
            c, d = a + n_p, b + n_p
            F += [[a, c, b], [b, c, d]]
    top = len(V)
    V = np.vstack([V, [0.0, 1.3, 0.0]])
    F += [[top, j, (j + 1) % n_p] for j in range(n_p)]
    return V, np.array(F)
