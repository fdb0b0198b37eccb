"""FBX through Blender: :func:`write_fbx` converts a facebones GLB to FBX, :func:`fbx_to_glb` an FBX head
to a static GLB, and for whole characters :func:`fbx_scene_to_glb` / :func:`glb_scene_to_fbx` convert
keeping the armature, the skin, the shape keys and every take.

Blender is not imported here. ``bpy`` 5.0.1 needs Python 3.11 and numpy < 2, so it lives in its
own venv (``.venv-blender``, made by ``scripts/setup_blender.sh``) and runs in a subprocess:
it imports the GLB with its glTF importer (Y-up → Z-up) and exports FBX with the FBX exporter's
default axes (-Z forward, Y up), no leaf bones, every clip baked as a take and the GLB's textures
embedded (``path_mode="COPY", embed_textures=True``: the FBX is one self-contained file). The FBX is
written to a temporary file beside the output and renamed, so a failed export leaves nothing.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

from facebones.errors import FacebonesError
from facebones.files import atomic_path

__all__ = [
    "blender_python",
    "write_fbx",
    "fbx_to_glb",
    "fbx_scene_to_glb",
    "glb_scene_to_fbx",
    "BLENDER_VENV",
    "SETUP_HINT",
    "TIMEOUT_S",
    "SCENE_TIMEOUT_S",
]

ROOT = Path(__file__).resolve().parents[2]
BLENDER_VENV = ROOT / ".venv-blender"
SETUP_HINT = "run scripts/setup_blender.sh (installs bpy 5.0.1 in .venv-blender)"
_SCRIPT = Path(__file__).with_name("_bpy_fbx.py")  # GLB ↔ FBX, by a command or the input's suffix
#: Seconds to wait for Blender converting a head or a facebones rig.
TIMEOUT_S = 600
#: Seconds to wait for Blender converting a whole character (every take is baked frame by frame; the
#: rigged CC0 robot, 70 bones and 41 takes, takes about 15 s).
SCENE_TIMEOUT_S = 900
#: The script's prefix of its one-line failure message.
_SCRIPT_ERROR = "facebones-blender: error: "


def blender_python(what: str = "FBX export") -> Path:
    """The Python interpreter that has ``bpy``: ``$FACEBONES_BLENDER_PYTHON`` or ``.venv-blender/bin/python``.

    Raises
    ------
    FacebonesError
        If neither exists.
    """
    env = os.environ.get("FACEBONES_BLENDER_PYTHON")
    if env:
        p = Path(env)
        if not (p.is_file() and os.access(p, os.X_OK)):
            raise FacebonesError(f"FACEBONES_BLENDER_PYTHON={env} is not an executable file; {SETUP_HINT}")
        return p
    p = BLENDER_VENV / "bin" / "python"
    if not p.exists():
        raise FacebonesError(f"{what} needs Blender: {SETUP_HINT}")
    return p


def _clean_env() -> dict:
    env = dict(os.environ)
    for k in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP", "VIRTUAL_ENV"):
        env.pop(k, None)
    return env


def _last_error(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    for ln in reversed(lines):  # the script's own message first: it names the file and what to do
        if ln.startswith(_SCRIPT_ERROR):
            return ln[len(_SCRIPT_ERROR) :]
    for ln in reversed(lines):
        if "error:" in ln.lower() or ln.startswith(("ModuleNotFoundError", "ImportError", "RuntimeError")):
            return ln
    return lines[-1] if lines else "no output"


def write_fbx(
    glb_path: str | os.PathLike, fbx_path: str | os.PathLike, *, timeout: float = TIMEOUT_S
) -> dict:
    """Convert a skinned, animated GLB (as :func:`facebones.export.build_glb` writes) to FBX with Blender.

    Parameters
    ----------
    glb_path : path
        Input GLB.
    fbx_path : path
        Output ``.fbx``; written atomically (temporary file in the same folder, then renamed).
    timeout : float
        Seconds to wait for Blender.

    Returns
    -------
    dict
        ``{"bones": [...], "actions": [...], "seconds": float}`` as Blender saw the rig.

    Raises
    ------
    FacebonesError
        Blender missing (see :func:`blender_python`), unreadable input, unwritable output, or a
        failed export; the message is one line.
    """
    src = Path(glb_path)
    dst = Path(fbx_path)
    if not src.is_file():
        raise FacebonesError(f"{src}: no such GLB file")
    if dst.suffix.lower() != ".fbx":
        raise FacebonesError(f"{dst}: the output must end in .fbx")
    return _convert(
        src, dst, None, "FBX export", "the FBX export", "FBX export failed in Blender", timeout, where=dst
    )


def _run_blender(
    py: Path,
    src: Path,
    out: str,
    where: Path,
    what: str,
    doing: str,
    failed: str,
    timeout: float,
    command: str | None = None,
):
    """Run ``_bpy_fbx.py [COMMAND] SRC OUT`` in Blender's Python; the JSON line it prints, as a dict.

    ``where`` names the file in messages, ``what`` the feature that needs Blender, ``doing`` the
    task for the time-out message and ``failed`` the failure (the script's own message is kept,
    in brackets unless it already names ``where``). Without ``command`` the direction follows the
    suffix of ``src``.
    """
    resolved = str(src.resolve())
    try:
        proc = subprocess.run(
            [str(py), str(_SCRIPT), *([command] if command else []), resolved, str(out)],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=_clean_env(),
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired:
        raise FacebonesError(f"{where}: Blender did not finish {doing} within {timeout:.0f} s") from None
    except OSError as exc:
        raise FacebonesError(f"cannot run Blender's Python {py} ({exc.strerror}); {SETUP_HINT}") from None
    if proc.returncode != 0:
        msg = _last_error(proc.stderr + "\n" + proc.stdout)
        if msg.startswith(resolved + ":"):
            msg = str(where) + msg[len(resolved) :]
        if "No module named 'bpy'" in msg:
            raise FacebonesError(f"{what} needs Blender: {py} has no bpy; {SETUP_HINT}")
        raise FacebonesError(msg if msg.startswith(str(where)) else f"{where}: {failed} ({msg})")
    if not os.path.isfile(out) or os.path.getsize(out) == 0:
        raise FacebonesError(f"{where}: Blender wrote no {Path(out).suffix[1:].upper()} data")
    for ln in reversed(proc.stdout.splitlines()):
        if ln.startswith("{"):
            return json.loads(ln)
    return {}


def fbx_to_glb(
    fbx_path: str | os.PathLike, glb_path: str | os.PathLike, *, timeout: float = TIMEOUT_S
) -> dict:
    """Convert an FBX head to a static GLB with Blender (for :func:`facebones.io.load_mesh`).

    Parameters
    ----------
    fbx_path : path
        Input ``.fbx`` (only read).
    glb_path : path
        Output ``.glb`` (a temporary file of the caller's).
    timeout : float
        Seconds to wait for Blender.

    Returns
    -------
    dict
        ``{"meshes": [...], "vertices": int}`` as Blender saw the file.

    Raises
    ------
    FacebonesError
        Blender missing (one line naming ``scripts/setup_blender.sh``) or a failed conversion.
    """
    src = Path(fbx_path)
    py = blender_python("FBX input")
    return _run_blender(
        py, src, str(glb_path), src, "FBX input", "reading the FBX", "Blender could not read the FBX", timeout
    )


def _check_paths(src: Path, dst: Path, src_suffix: str, dst_suffix: str) -> None:
    if not src.is_file():
        raise FacebonesError(f"{src}: no such {src_suffix[1:].upper()} file")
    if dst.suffix.lower() != dst_suffix:
        raise FacebonesError(f"{dst}: the output must end in {dst_suffix}")
    if dst.exists() and os.path.samefile(src, dst):
        raise FacebonesError(f"{dst}: is the input file; choose another output")


def _convert(
    src: Path,
    dst: Path,
    command: str | None,
    what: str,
    doing: str,
    failed: str,
    timeout: float,
    where: Path | None = None,
) -> dict:
    """Run ``command`` of the script from ``src`` onto ``dst`` atomically; the script's JSON, timed.
    ``where`` names the file in messages (default ``src``)."""
    py = blender_python(what)
    t0 = time.perf_counter()
    with atomic_path(dst) as tmp:
        out = tmp + dst.suffix.lower()  # Blender's exporters want their suffix; renamed onto tmp when done
        try:
            info = _run_blender(py, src, out, where or src, what, doing, failed, timeout, command)
            os.replace(out, tmp)
        finally:
            if os.path.exists(out):
                os.unlink(out)
    info["seconds"] = time.perf_counter() - t0
    return info


def fbx_scene_to_glb(
    fbx_path: str | os.PathLike, glb_path: str | os.PathLike, *, timeout: float = SCENE_TIMEOUT_S
) -> dict:
    """Convert an FBX character to one GLB with Blender, keeping its skeleton, skin, shape keys and takes.

    Blender's FBX importer reads the file with its defaults (centimetres → metres, Y up, animations
    on); the glTF exporter writes the armature (every bone a joint, names and hierarchy as in the
    FBX), the skin, each mesh's shape keys as morph targets named in ``extras.targetNames`` (sparse
    accessors where smaller, no morph normals) and every take as one glTF animation named after it
    (armature, object and shape-key curves of the take merged). Each skinned mesh is unparented
    keeping its world transform and that transform is applied to its vertices and shape keys, so its
    glTF node has no transform (what the corpus's ``rocketbox-female-adult-01.glb`` was made with).
    Vertices come out in Blender's order, split at UV and normal seams and one primitive per
    material, not in the FBX's control-point order.

    Parameters
    ----------
    fbx_path : path
        Input binary ``.fbx`` (only read; Blender reads no ASCII FBX).
    glb_path : path
        Output ``.glb``; written atomically (temporary file in the same folder, then renamed).
    timeout : float
        Seconds to wait for Blender.

    Returns
    -------
    dict
        As Blender saw the scene: ``armatures`` (object names), ``bones`` (every armature's bone
        names), ``meshes``, ``shape_keys`` (``{mesh: [name, ...]}``, the basis left out),
        ``actions``, ``takes`` (the animation names written, in file order), ``vertices`` (int,
        Blender's count before the glTF split) and ``seconds``.

    Raises
    ------
    FacebonesError
        Blender missing (one line naming ``scripts/setup_blender.sh``), a missing, broken or ASCII
        FBX, an FBX with no mesh, a failed export or a time-out; the message is one line.
    """
    src, dst = Path(fbx_path), Path(glb_path)
    _check_paths(src, dst, ".fbx", ".glb")
    failed = "Blender could not read the FBX"
    return _convert(src, dst, "fbx-scene-to-glb", "FBX input", "reading the FBX", failed, timeout)


def glb_scene_to_fbx(
    glb_path: str | os.PathLike, fbx_path: str | os.PathLike, *, timeout: float = SCENE_TIMEOUT_S
) -> dict:
    """Convert a character GLB (as :meth:`facebones.api.CharacterRig.save` writes it) to FBX with Blender.

    Blender's glTF importer reads the GLB (Y-up → Z-up; one action per glTF animation); the FBX
    exporter writes the armature with no leaf bones, every mesh with its shape keys as blend shapes,
    every action baked as a take (``bake_anim_use_all_actions``, every frame kept) and the images
    embedded, with its default axes (-Z forward, Y up). Unlike :func:`write_fbx`, no control shapes
    are added: a character's face clips are takes like its body's. Re-imported into Blender, the
    takes come back as actions named ``<armature>|<armature>|<clip>``; :func:`fbx_scene_to_glb`
    names them ``<clip>`` again.

    Parameters
    ----------
    glb_path : path
        Input ``.glb`` with at least one skin (only read).
    fbx_path : path
        Output ``.fbx``; written atomically (temporary file in the same folder, then renamed).
    timeout : float
        Seconds to wait for Blender.

    Returns
    -------
    dict
        As Blender saw the scene before the export: ``armatures``, ``bones``, ``meshes``,
        ``shape_keys`` (``{mesh: [name, ...]}``), ``actions`` (the takes written), ``vertices``
        and ``seconds``.

    Raises
    ------
    FacebonesError
        Blender missing, an unreadable GLB, a GLB with no armature, a failed export or a time-out;
        the message is one line.
    """
    src, dst = Path(glb_path), Path(fbx_path)
    _check_paths(src, dst, ".glb", ".fbx")
    return _convert(
        src, dst, "glb-scene-to-fbx", "FBX export", "the FBX export", "FBX export failed in Blender", timeout
    )
