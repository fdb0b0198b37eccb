"""Run the Khronos glTF-Validator on a file.

The validator is the npm package ``gltf-validator``, driven by ``tools/validate.mjs``
under Node.js. ``tools/`` is looked up next to the package directory (the repository
root), or in the directory named by the environment variable ``FACEBONES_TOOLS``. Set it
up with ``scripts/setup.sh`` (which runs ``npm ci`` in ``tools/``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["validate_glb", "validate_bytes", "tools_dir"]

_SETUP = "run scripts/setup.sh (it installs Node.js packages with `npm ci` in tools/)"
_TIMEOUT_S = 300


def tools_dir() -> Path:
    """The directory holding ``validate.mjs`` and its ``node_modules``.

    Returns
    -------
    pathlib.Path
        ``$FACEBONES_TOOLS`` if set, else ``<repository root>/tools``.
    """
    env = os.environ.get("FACEBONES_TOOLS")
    if env:
        return Path(env).expanduser().resolve()
    return Path(__file__).resolve().parent.parent / "tools"


def _command(path: Path) -> list[str]:
    node = shutil.which("node")
    if node is None:
        raise RuntimeError(f"glTF validation needs Node.js, but `node` is not on PATH; {_SETUP}")
    tools = tools_dir()
    script = tools / "validate.mjs"
    if not script.is_file():
        raise RuntimeError(f"glTF validation script {script} not found (set FACEBONES_TOOLS?); {_SETUP}")
    if not (tools / "node_modules" / "gltf-validator" / "package.json").is_file():
        raise RuntimeError(
            f"the npm package gltf-validator is not installed in {tools / 'node_modules'}; {_SETUP}"
        )
    return [node, str(script), str(path)]


def validate_glb(path: str | os.PathLike) -> dict:
    """Validate a glTF/GLB file with the Khronos glTF-Validator.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.glb`` (or ``.gltf``) file.

    Returns
    -------
    dict
        The validator's JSON report. ``report["issues"]`` has ``numErrors``,
        ``numWarnings``, ``numInfos``, ``numHints`` and ``messages`` (a list of dicts with
        ``code``, ``message``, ``severity`` (0 error, 1 warning, 2 info, 3 hint) and
        ``pointer`` or ``offset``); ``report["info"]`` summarises the asset.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    RuntimeError
        If Node.js or the ``gltf-validator`` package is missing (set up with
        ``scripts/setup.sh``), or the validator fails to produce a report.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"no such file: {p}")
    cmd = _command(p.resolve())
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"glTF-Validator timed out after {_TIMEOUT_S} s on {p}") from None
    if proc.returncode != 0:
        detail = proc.stderr.strip() or proc.stdout.strip()[:500]
        raise RuntimeError(f"glTF-Validator failed on {p} (exit {proc.returncode}): {detail}")
    try:
        return json.loads(proc.stdout)
    except json.JSONDecodeError as exc:
        raise RuntimeError(f"glTF-Validator printed no JSON report for {p}: {exc}") from None


def validate_bytes(data: bytes, suffix: str = ".glb") -> dict:
    """Validate in-memory GLB (or glTF JSON) bytes; see :func:`validate_glb`.

    Parameters
    ----------
    data : bytes
        File contents.
    suffix : str
        File name suffix telling the validator the format (``".glb"`` or ``".gltf"``).

    Returns
    -------
    dict
        The validator's JSON report.
    """
    with tempfile.TemporaryDirectory(prefix="facebones_validate_") as tmp:
        f = Path(tmp) / f"asset{suffix}"
        f.write_bytes(data)
        return validate_glb(f)
