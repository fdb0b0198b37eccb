import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", REPO.parent / "shared" / "corpus"))


def corpus_file(rel: str) -> Path:
    p = CORPUS / rel
    if not p.exists():
        pytest.skip(f"corpus file {p} not present (set FACEBONES_CORPUS)")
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
