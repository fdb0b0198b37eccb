"""The library API: :func:`rig` a head, :meth:`Rig.save` it, :func:`read_rig` it back.

The command line (:mod:`facebones.cli`) is a thin layer over this module: ``facebones rig IN -o OUT``
is ``facebones.rig(IN, ...).save(OUT)`` plus the report and the summary, so a script gets the
same rig, the same clips and the same bytes. Defaults come from :mod:`facebones.constants`.

Every bad argument raises :class:`~facebones.errors.FacebonesError` with a one-line message
(:class:`ParameterError`, a subclass, when one argument's value is wrong; its ``param`` names it).

Examples
--------
>>> import json, pathlib, tempfile
>>> import facebones
>>> from facebones.api import DEMO_MESH
>>> head = facebones.load_mesh(DEMO_MESH)  # the ICT-FaceKit neutral head shipped inside
>>> rig = facebones.rig(head)
>>> rig.joint_names[:5]
['neck', 'head', 'jaw', 'eye_L', 'eye_R']
>>> rig.face.points["nose_tip"].source
'detector'
>>> [c.name for c in rig.clips][:3]
['happiness', 'anger', 'sadness']
>>> out = rig.save(pathlib.Path(tempfile.mkdtemp()) / "head.glb")
>>> back = facebones.read_rig(out)
>>> back.joint_names == tuple(rig.joint_names), len(back.clips) == len(rig.clips)
(True, True)
>>> json.loads(json.dumps(rig.report()))["bones"]["facial"]
20
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from . import pipeline as _pl
from .constants import DEFAULT_DENSITY, DEFAULT_SEED, DEFAULT_VISEMES, DENSITIES, KMEANS_RUNS
from .errors import FacebonesError
from .io import Mesh, load_mesh, os_fault

__all__ = [
    "rig",
    "read_rig",
    "Rig",
    "CharacterRig",
    "FigureRig",
    "RigFile",
    "ParameterError",
    "check_output",
    "DEMO_MESH",
    "OUTPUT_EXTENSIONS",
    "LANDMARK_FAR_SHARE",
]

log = logging.getLogger(__name__)

#: The demo head shipped inside the package (ICT-FaceKit generic neutral mesh, MIT).
DEMO_MESH = Path(__file__).parent / "data" / "ict_neutral.npz"
#: What :meth:`Rig.save` writes, by extension.
OUTPUT_EXTENSIONS = (".glb", ".usda", ".usdc", ".usd", ".fbx")
#: A given landmark farther than this share of the face height from where the face stage finds it
#: gets a warning (a vertex index off by a file's numbering, a point in other units or axes).
LANDMARK_FAR_SHARE = 0.15
#: The largest seed (seeds are unsigned 32-bit integers, as NumPy's legacy generators take).
MAX_SEED = 2**32 - 1

PathLike = str | os.PathLike
#: A head: a path, a :class:`~facebones.io.Mesh`, ``(V, F)`` or ``(V, [(name, F), ...])``.
MeshLike = PathLike | Mesh | tuple
#: An axis: ``"x"``, ``"-z"``, ``"0,0.94,0.34"`` or a 3-vector.
Axis = str | Sequence[float] | np.ndarray


class ParameterError(FacebonesError):
    """A bad value for one argument of :func:`rig`.

    Attributes
    ----------
    param : str
        The argument's name (``"seed"``, ``"runs"``, ...); the CLI prints its option instead.
    detail : str
        The message without the name (``"must be ..., got -1"``).
    """

    def __init__(self, param: str, detail: str):
        super().__init__(f"{param} {detail}")
        self.param = param
        self.detail = detail


# ----------------------------------------------------------------------------- result type


@dataclass
class Rig(_pl.Rig):
    """A face rig: the pipeline's arrays plus its clips, ready to save.

    Everything of :class:`facebones.pipeline.Rig` (``V``, ``parts``, ``frame``, ``skeleton``,
    ``joint_positions``, ``joints``, ``weights``, depth/middle/facial groups, ``kmeans``,
    ``grouping``, ``landmarks``, ``timings``, ``face``) and:

    Attributes
    ----------
    arkit : facebones.arkit.ArkitPoses or None
        The 52 ARKit shapes as bone poses (``rig(..., arkit=True)``): written to the GLB's extras
        (``facebones.arkit``, what ``facebones retarget`` replays) and baked as morph targets.
    visemes : facebones.arkit.ArkitPoses or None
        The 15 Oculus visemes as bone poses (``rig(..., visemes=True)``,
        :func:`facebones.visemes.viseme_poses`): written to the GLB's extras (``facebones.visemes``)
        and baked as morph targets named after them.
    clips : tuple of facebones.export.Clip
        The animation clips (:func:`facebones.expressions.build_clips`): six emotions, ``blink``,
        ``jaw_open``, ``showcase``, one per action unit, then the custom ones. Empty when
        ``clips=False`` or when the head has no face (a warning is logged).
    source : str
        Where the mesh came from (for messages).
    settings : dict
        The settings it was rigged with (``facial_bones``, ``seed``, ``runs``, ``up``, ``forward``);
        written into the GLB's extras so ``facebones render`` can rig again the same way.
    mesh : Mesh or None
        The input mesh as loaded (or built from ``(V, F)``).
    """

    clips: tuple = ()
    source: str = "mesh"
    settings: dict = field(default_factory=dict)
    mesh: Mesh | None = field(default=None, repr=False)
    arkit: Any = None
    visemes: Any = None

    def pose(self, aus=None, arkit=None, emotions=None, visemes=None) -> tuple[np.ndarray, np.ndarray]:
        """Local joint rotations (b, 4) xyzw and translations (b, 3) for a mix of controls.

        :func:`facebones.expressions.pose`: ``aus={"12": 0.8}``, ``arkit={"jawOpen": 0.3}`` (a rig
        made with ``arkit=True``), ``emotions={"happiness": 1.0}``, ``visemes={"viseme_aa": 0.7}`` (a
        rig made with ``visemes=True``), each in [0, 1]; the composition rules are documented there.
        The clips are made with it.

        Examples
        --------
        >>> import facebones
        >>> from facebones.api import DEMO_MESH
        >>> r = facebones.rig(DEMO_MESH, bones=12, runs=2, clips=False)
        >>> rot, tr = r.pose(aus={"26": 1.0})
        >>> rot.shape, bool(abs(rot[r.joint_names.index("jaw"), 3]) < 1)  # the jaw turned
        ((21, 4), True)
        """
        from .expressions import pose

        return pose(self, aus=aus, arkit=arkit, emotions=emotions, visemes=visemes)

    @property
    def limits(self) -> dict:
        """Joint limits ``{joint name: {"rotation": ..., "translation": ...}}`` derived for this head
        (:func:`facebones.limits.derive`, schema there); :meth:`pose` clamps to them, and :meth:`save`
        / :meth:`to_glb` write them (GLB joint-node ``extras.limits``, USD Skeleton attributes)."""
        from .limits import rig_limits

        return rig_limits(self)

    def arkit_morphs(self) -> list:
        """The 52 ARKit poses baked as morph targets ``[(name, D (n, 3))]`` (empty without ``arkit``),
        each pose clamped to :attr:`limits` as the file's limits clamp a replayed capture."""
        if self.arkit is None:
            return []
        cached = self.__dict__.get("_arkit_morphs")
        if cached is None:
            from .arkit import arkit_morphs

            lim = self.limits if self.clips else None  # the rigs whose files carry limits
            cached = self.__dict__["_arkit_morphs"] = arkit_morphs(self, self.arkit, lim)
        return cached

    def viseme_morphs(self) -> list:
        """The 15 viseme poses baked as morph targets ``[(name, D (n, 3))]`` (empty without
        ``visemes``), each clamped to :attr:`limits` as :meth:`arkit_morphs` are."""
        if self.visemes is None:
            return []
        cached = self.__dict__.get("_viseme_morphs")
        if cached is None:
            from .visemes import viseme_morphs

            lim = self.limits if self.clips else None  # the rigs whose files carry limits
            cached = self.__dict__["_viseme_morphs"] = viseme_morphs(self, self.visemes, lim)
        return cached

    def morph_targets(self) -> list:
        """Every morph target the rig's files carry: :meth:`arkit_morphs`, then :meth:`viseme_morphs`."""
        return self.arkit_morphs() + self.viseme_morphs()

    def read_expressions(self) -> dict:
        """What a face tracker reads in each emotion clip's apex (computed once, then in :meth:`report`
        as ``expressions.read``): :func:`facebones.face.tracker.read_expressions` — MediaPipe's
        blendshape model scores front renders of the neutral and of each apex, and an emotion reads
        when its signature's shapes rise most. ``warnings`` has one line per emotion that does not."""
        cached = self.__dict__.get("_read")
        if cached is None:
            from .face.tracker import read_expressions

            cached = self.__dict__["_read"] = read_expressions(self)
        return cached

    def report(self) -> dict[str, Any]:
        """The rig report (what ``facebones rig --report`` writes): strictly valid JSON.

        Returns
        -------
        dict
            ``vertices``, ``faces``, ``parts``, ``kind``, ``frame``, ``groups``, ``bones``,
            ``kmeans``, ``weights``, ``landmarks``, ``timings_s``, ``clips`` (names) and
            ``settings``. Non-finite numbers are ``None`` (JSON ``null``), so
            ``json.dumps(report, allow_nan=False)`` always works.

        Examples
        --------
        >>> import json, math
        >>> from facebones.api import strict_json
        >>> json.dumps(strict_json({"a": math.inf, "b": [1.5, math.nan]}), allow_nan=False)
        '{"a": null, "b": [1.5, null]}'
        """
        rep = super().report()
        rep["clips"] = [c.name for c in self.clips]
        rep["settings"] = dict(self.settings)
        if "_read" in self.__dict__:
            rep["expressions"] = {"read": self.__dict__["_read"]}
        return strict_json(rep)

    def glb_extras(self) -> dict[str, Any]:
        """The ``scene.extras`` of the GLB: a summary under ``"facebones"``."""
        rep = self.report()
        st = self.settings
        return {
            "facebones": {
                "version": __version__,
                "kind": rep["kind"],
                "bones": rep["bones"]["total"],
                "frame": rep["frame"],
                "landmarks": {k: rep["landmarks"][k] for k in ("points", "sources")},
                **({"arkit": self.arkit.to_json(self.joint_names)} if self.arkit is not None else {}),
                **({"visemes": self.visemes.to_json(self.joint_names)} if self.visemes is not None else {}),
                "settings": {
                    "facial_bones": rep["bones"]["facial"],
                    "seed": st.get("seed", DEFAULT_SEED),
                    "runs": st.get("runs", KMEANS_RUNS),
                    "up": st.get("up"),
                    "forward": st.get("forward"),
                },
            }
        }

    def to_glb(self) -> bytes:
        """The skinned, animated GLB file as bytes (what :meth:`save` writes to a ``.glb``)."""
        from .export import build_glb

        assets = getattr(self.mesh, "assets", None)  # UVs, materials, ... when the loader found them
        return build_glb(
            self.V,
            self.parts,
            self.joint_names,
            self.joint_parents,
            self.joint_positions,
            self.joints,
            self.weights,
            self.clips,
            extras=self.glb_extras(),
            **({"assets": assets} if assets is not None else {}),
            **({"morphs": self.morph_targets()} if self.morph_targets() else {}),
            **({"limits": self.limits} if self.clips else {}),
        )

    def save(self, path: PathLike) -> Path:
        """Write the rig, format by extension, atomically (temporary file, then rename).

        Parameters
        ----------
        path : str or path-like
            ``.glb`` (skinned glTF 2.0), ``.usda`` / ``.usdc`` / ``.usd`` (UsdSkel) or ``.fbx``
            (through Blender, ``scripts/setup_blender.sh``). The bytes are what ``facebones rig -o``
            writes for the same input and settings.

        Returns
        -------
        pathlib.Path
            The path written.

        Raises
        ------
        FacebonesError
            An unknown extension, a missing or unwritable folder, a full disk, Blender missing for
            FBX, or ``path`` is the input file itself. Nothing is left behind on failure.
        """
        from .io import refuse_overwrite

        out = Path(path)
        kind = check_output(out)
        read = getattr(self.mesh, "files", ()) or ((self.source,) if os.path.exists(self.source) else ())
        refuse_overwrite({"path": out}, input_files(read))
        if kind == "usd":
            from .usd import write_usd

            limits = self.limits if self.clips else None
            write_usd(self, out, list(self.clips), morphs=self.morph_targets() or None, limits=limits)
            return out
        from .io import write_bytes

        data = self.to_glb()
        if kind == "fbx":
            import tempfile

            from .blender import write_fbx

            with tempfile.TemporaryDirectory(prefix="facebones_") as tmp:
                glb = Path(tmp) / "rig.glb"
                write_bytes(glb, data)
                write_fbx(glb, out)
        else:
            write_bytes(out, data)
        return out


@dataclass(frozen=True, eq=False)
class RigFile:
    """A rig read back from a file (:func:`read_rig`).

    Attributes
    ----------
    V : (n, 3) float32
        Vertex positions in input order.
    parts : tuple of (str, (m, 3) int64)
        Named triangle sets, one per primitive / subset.
    normals : (n, 3) float32 or None
    joint_names : tuple of str
    joint_parents : (b,) int64
        Parent index per joint, -1 for the root.
    joint_positions : (b, 3) float64
        Global rest positions of the joints.
    joints, weights : (n, 4) int64, (n, 4) float32
        Skinning influences.
    clips : dict of str to facebones.export.Clip
        The animations by name (local rotations ``(x, y, z, w)``, absolute local translations).
    frame : (3, 3) float or None
        The head frame the rig was built in: rows x (width, toward the character's left), y (up),
        z (forward), from the file's extras; None when the file has none.
    landmarks : dict of str to (3,) float or None
        The named landmarks from the extras (None where not found).
    extras : dict
        The file's ``scene.extras`` (GLB; ``{}`` for USD).
    source : str
        The path read.
    morphs : tuple of (str, (n, 3) float32)
        Morph targets / blend shapes by name, on the vertices of ``V`` (``rig --arkit``: the 52
        ARKit shapes).
    uv : (n, 2) float32 or None
        TEXCOORD_0 per vertex (glTF convention, v down); None without UVs or when USD stores them
        per face corner only.
    uv_corners : (c, 2) float32 or None
        The UVs per face corner, in the parts' triangle order (both formats).
    arkit : facebones.arkit.ArkitPoses or None
        The ARKit bone poses from the extras (``rig --arkit``), what ``facebones retarget`` replays.
    visemes : facebones.arkit.ArkitPoses or None
        The viseme bone poses from the extras (``rig --visemes``).
    """

    V: np.ndarray
    parts: tuple
    normals: np.ndarray | None
    joint_names: tuple
    joint_parents: np.ndarray
    joint_positions: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    clips: Mapping[str, Any]
    frame: np.ndarray | None
    landmarks: Mapping[str, np.ndarray | None]
    extras: Mapping[str, Any]
    source: str = ""
    morphs: tuple = ()
    uv: np.ndarray | None = None
    uv_corners: np.ndarray | None = None
    arkit: Any = None
    visemes: Any = None

    @property
    def settings(self) -> dict[str, Any]:
        """The settings the rig was made with (``facial_bones``, ``seed``, ...), ``{}`` if unknown."""
        return dict((self.extras.get("facebones") or {}).get("settings") or {})


# ----------------------------------------------------------------------------- helpers


def strict_json(obj: Any) -> Any:
    """``obj`` as plain JSON values: NumPy scalars and arrays converted, NaN and ±inf → None."""
    if isinstance(obj, Mapping):
        return {str(k): strict_json(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return strict_json(obj.tolist())
    if isinstance(obj, (list, tuple)):
        return [strict_json(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def check_output(path: PathLike) -> str:
    """The output kind of ``path`` (``"glb"``, ``"usd"`` or ``"fbx"``), checked before any work.

    Raises
    ------
    FacebonesError
        Unknown extension; for FBX, Blender not installed.
    """
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in OUTPUT_EXTENSIONS:
        raise FacebonesError(f"{out}: the output must end in .glb, .fbx, .usda, .usdc or .usd")
    if suffix == ".fbx":
        from .blender import blender_python

        blender_python()  # fail before rigging when Blender is missing
        return "fbx"
    return "glb" if suffix == ".glb" else "usd"


def read_json(path: PathLike, what: str) -> Any:
    """A JSON option file (``landmarks``, ``expressions``), with one-line errors."""
    src = Path(path)
    try:
        return json.loads(src.read_text())
    except FileNotFoundError:
        raise FacebonesError(f"{src}: no such {what} file") from None
    except IsADirectoryError:
        raise FacebonesError(f"{src}: is a folder, not a {what} file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FacebonesError(f"{src}: not valid JSON ({exc})") from None


def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _check_params(bones, density, seed, runs, up, forward, progress, clips, arkit=False) -> None:
    """Every argument's value, checked before any work; :class:`ParameterError` names it."""
    from .face.frame import parse_axis

    if bones is not None and (not _is_int(bones) or bones < 1):
        raise ParameterError("bones", f"must be a positive integer, got {bones!r}")
    if density is not None and density not in DENSITIES:
        raise ParameterError("density", f"must be one of {', '.join(DENSITIES)}, got {density!r}")
    if not _is_int(seed) or not 0 <= seed <= MAX_SEED:
        raise ParameterError("seed", f"must be an integer from 0 to {MAX_SEED}, got {seed!r}")
    if not _is_int(runs) or runs < 1:
        raise ParameterError("runs", f"must be a positive integer (k-means runs), got {runs!r}")
    for name, val in (("up", up), ("forward", forward)):
        if val is None:
            continue
        try:
            parse_axis(val, name)
        except (FacebonesError, TypeError, ValueError):
            raise ParameterError(
                name, f"must be one of x, y, z, -x, -y, -z or a vector like 0,0.94,0.34, got {val!r}"
            ) from None
    if not (progress is None or isinstance(progress, bool) or callable(progress)):
        raise ParameterError("progress", f"must be a callable(stage name), True or None, got {progress!r}")
    if not isinstance(clips, (bool, np.bool_)):
        raise ParameterError("clips", f"must be True or False, got {clips!r}")
    if not isinstance(arkit, (bool, np.bool_)):
        raise ParameterError("arkit", f"must be True or False, got {arkit!r}")


def _as_mesh(mesh_or_path: MeshLike) -> tuple[Mesh, float | None]:
    """A :class:`Mesh` from any accepted head, and the load time when it was read from a file."""
    if isinstance(mesh_or_path, Mesh):
        return mesh_or_path, None
    if isinstance(mesh_or_path, (str, os.PathLike)):
        t = time.perf_counter()
        try:
            mesh = load_mesh(mesh_or_path)
        except OSError as exc:  # unreadable (permissions, a vanished file, an I/O error): in words
            fault = os_fault(exc, mesh_or_path, "cannot read")
            if fault is None:
                raise
            raise fault from None
        return mesh, time.perf_counter() - t
    if isinstance(mesh_or_path, tuple) and len(mesh_or_path) == 2:
        V, second = mesh_or_path
        is_parts = (
            isinstance(second, (list, tuple))
            and len(second) > 0
            and all(isinstance(p, (list, tuple)) and len(p) == 2 and isinstance(p[0], str) for p in second)
        )
        if is_parts:
            parts = [(name, np.asarray(F, np.int64).reshape(-1, 3)) for name, F in second]
        else:
            try:
                F = np.asarray(second)
            except (TypeError, ValueError):
                F = np.zeros((0, 0))
            if F.ndim != 2 or F.shape[1] != 3 or (F.size and not np.issubdtype(F.dtype, np.integer)):
                raise ParameterError(
                    "mesh_or_path", f"(V, F): F must be an (m, 3) integer array, got shape {F.shape}"
                )
            parts = [("mesh", F.astype(np.int64))]
        return Mesh(V=np.asarray(V), parts=parts, source="mesh"), None
    raise ParameterError(
        "mesh_or_path",
        "must be a path, a facebones Mesh, (V, F) or (V, [(name, F), ...]), got "
        f"{type(mesh_or_path).__name__}",
    )


class _Bar:
    """A tqdm progress bar over the pipeline's stages, on stderr."""

    def __init__(self):
        from tqdm import tqdm

        self.bar = tqdm(total=len(_pl.STAGES), desc="rig", unit="stage", file=sys.stderr, leave=False)
        self.n = 0

    def __call__(self, name: str) -> None:
        if self.n:
            self.bar.update(1)
        self.bar.set_description(name)
        self.n += 1

    def close(self) -> None:
        self.bar.update(self.bar.total - self.bar.n)
        self.bar.close()


def _detector_estimates(face) -> dict[str, np.ndarray]:
    """Where the face detector puts each landmark key (input coordinates), when it found the face."""
    from .face.detect import named_points

    if face is None or face.detection is None:
        return {}
    pts = {k: p for k, p in named_points(face.detection).items() if p is not None}
    pairs = {"mouth": ("mouth_L", "mouth_R"), "eye_L": ("eye_outer_L", "eye_inner_L")}
    pairs["eye_R"] = ("eye_outer_R", "eye_inner_R")
    for key, (a, b) in pairs.items():
        if a in pts and b in pts:
            pts[key] = 0.5 * (pts[a] + pts[b])
    return pts


def _warn_far_landmarks(r: _pl.Rig, given: dict, where: str) -> list[str]:
    """One warning for the given landmarks far from where the face stage finds them; their keys.

    Compared with the face detector's landmarks (heads it finds no face on are not checked):
    farther than ``LANDMARK_FAR_SHARE`` × the face height is far.
    """
    est = _detector_estimates(r.face)
    h = float(r.face.features.h_face) if r.face is not None and r.face.features is not None else 0.0
    if not given or not est or h <= 0:
        return []
    far = []
    for key, p in given.items():
        if key in est:
            d = float(np.linalg.norm(np.asarray(p, float) - est[key]))
            if d > LANDMARK_FAR_SHARE * h:
                far.append(f"{key} is {d:.3g} away ({d / h:.2f} of the face height)")
    if far:
        log.warning(
            "warning: %s: given landmarks far from where the face stage finds them: %s (more than "
            "LANDMARK_FAR_SHARE = %s of the face height %.3g); check the vertex indices (0-based) and "
            "the points' coordinates",
            where,
            "; ".join(far),
            LANDMARK_FAR_SHARE,
            h,
        )
    return [f.split(" ", 1)[0] for f in far]


# ----------------------------------------------------------------------------- entry points


def rig(
    mesh_or_path: MeshLike,
    *,
    bones: int | None = None,
    density: str | None = DEFAULT_DENSITY,
    seed: int = DEFAULT_SEED,
    up: Axis | None = None,
    forward: Axis | None = None,
    landmarks: Mapping[str, Any] | PathLike | None = None,
    expressions: Mapping[str, Any] | PathLike | None = None,
    runs: int = KMEANS_RUNS,
    progress: Callable[[str], None] | bool | None = None,
    clips: bool = True,
    arkit: bool = False,
    head_bone: str | None = None,
    visemes: bool = DEFAULT_VISEMES,
) -> Rig | CharacterRig:
    """Rig a head: skeleton, skin weights and expression clips (what ``facebones rig`` does).

    A glTF file (``.glb``, ``.gltf``, ``.vrm``) with a skeleton is a whole character: its head is
    found (:func:`facebones.character.find_head`), rigged as a head, and the face rig is added to the
    character's own scene (:class:`CharacterRig`); everything else of the file is kept.

    Parameters
    ----------
    mesh_or_path : path, Mesh or tuple
        A mesh file (OBJ, PLY, STL, OFF, GLB/glTF, read with :func:`facebones.load_mesh`), a
        :class:`~facebones.io.Mesh`, ``(V, F)`` with ``V`` (n, 3) and ``F`` (m, 3) int, or
        ``(V, [(name, F), ...])``. Any units and orientation.
    bones : int, optional
        Number of facial bones; overrides ``density``.
    density : {"sparse", "dense"}, optional
        20 or 40 facial bones (:data:`facebones.constants.DENSITIES`); None is the default, sparse.
    seed : int
        k-means seed, 0 to 2**32 - 1; the rig is deterministic for a given seed.
    up, forward : str or (3,) float, optional
        Override the detected frame: ``"y"``, ``"-z"``, ``"0,0.94,0.34"`` or a vector.
    landmarks : dict or path, optional
        Override face landmarks: ``{"nose_tip": 4857, "chin": [x, y, z], ...}`` (0-based vertex
        index or a point in the mesh's coordinates), or the path of a JSON file holding that.
        Keys: the report's ``landmarks.points`` keys and ``mouth``, ``eye_L``, ``eye_R``. A given
        point farther than :data:`LANDMARK_FAR_SHARE` of the face height from where the face
        detector finds it is logged as a warning.
    expressions : dict or path, optional
        Extra clips, ``{"clips": {"smirk": {"aus": {"12": 0.8}, "arkit": {"mouthSmile_L": 0.5}}}}``,
        or the path of a JSON file holding that.
    runs : int
        k-means runs (the lowest squared error is kept).
    progress : callable or bool, optional
        ``progress(stage_name)`` is called as each stage starts; True shows a tqdm bar on stderr.
    clips : bool
        Build the animation clips (False: skeleton and skin only).
    arkit : bool
        Also pose the 52 ARKit shapes (:func:`facebones.arkit.arkit_poses`): saved as morph targets
        named after them and as bone poses in the extras, which ``facebones retarget`` replays.
    visemes : bool
        Also pose the 15 Oculus visemes (:func:`facebones.visemes.viseme_poses`: jaw opening and
        lip shape per phoneme group): saved as morph targets named after them (``viseme_sil`` …
        ``viseme_U``) and as bone poses in the extras; :meth:`Rig.pose` takes ``visemes={...}``.
    head_bone : str, optional
        A character's head bone by node name, instead of the search (names, then the skeleton's
        shape).

    Returns
    -------
    Rig
        With ``skeleton``, ``joints`` / ``weights``, ``clips``, ``face`` (frame and landmarks),
        :meth:`Rig.report` and :meth:`Rig.save`.

    Raises
    ------
    ParameterError
        A bad argument value (its ``param`` names the argument).
    FacebonesError
        Bad input: unreadable mesh, no faces, degenerate geometry, bad landmark or expression
        files, fewer face vertices than bones.

    Notes
    -----
    A head with no facial detail (a ball) gets a logged warning and no clips, instead of made-up
    expressions; give ``landmarks`` to place the face.

    Examples
    --------
    >>> import facebones
    >>> from facebones.api import DEMO_MESH
    >>> r = facebones.rig(DEMO_MESH, bones=12, seed=3, runs=2, landmarks={"nose_tip": 4857})
    >>> r.report()["bones"]["facial"], r.face.points["nose_tip"].source
    (12, 'given')
    >>> r.weights.shape == (len(r.V), 4), bool(abs(r.weights.sum(1) - 1).max() < 1e-6)
    (True, True)
    >>> "jaw_open" in [c.name for c in r.clips]
    True
    """
    _check_params(bones, density, seed, runs, up, forward, progress, clips, arkit)
    if not isinstance(visemes, (bool, np.bool_)):
        raise ParameterError("visemes", f"must be True or False, got {visemes!r}")
    if head_bone is not None and not isinstance(head_bone, str):
        raise ParameterError("head_bone", f"must be a node name (str), got {head_bone!r}")
    scene = _character_scene(mesh_or_path)
    if scene is not None:
        opts = dict(bones=bones, density=density, seed=seed, up=up, forward=forward, landmarks=landmarks)
        opts |= dict(expressions=expressions, runs=runs, progress=progress, clips=clips, arkit=arkit)
        opts |= dict(visemes=visemes)
        return _rig_character(scene, head_bone, opts)
    if head_bone is not None:
        raise ParameterError(
            "head_bone", f"is for characters (a glTF file with a skeleton); {mesh_or_path} has none"
        )
    lm_data = landmarks
    if isinstance(landmarks, (str, os.PathLike)):
        lm_data = read_json(landmarks, "landmarks")
    custom = None
    if expressions is not None and clips:
        from .expressions import parse_expressions

        if isinstance(expressions, (str, os.PathLike)):
            custom = parse_expressions(read_json(expressions, "expressions"), str(expressions))
        else:
            custom = parse_expressions(expressions, "expressions")
    mesh, load_s = _as_mesh(mesh_or_path)
    where = mesh.source or "mesh"
    for note in mesh.assets.notes if mesh.assets is not None else ():  # a missing .mtl or texture
        log.warning("warning: %s", note)
    if not isinstance(mesh_or_path, Mesh) or mesh.source:
        figure = _figure_of(mesh, up)
        if figure is not None:  # a whole static figure: its head is rigged, the rest rides a body bone
            opts = dict(bones=bones, density=density, seed=seed, forward=forward, landmarks=landmarks)
            opts |= dict(expressions=expressions, runs=runs, progress=progress, clips=clips, arkit=arkit)
            opts |= dict(visemes=visemes)
            return _rig_figure(mesh, figure, opts)
    bar = _Bar() if progress is True else None
    try:
        r = _pl.rig(
            mesh.V,
            mesh.parts,
            n_bones=None if bones is None else int(bones),
            density=DEFAULT_DENSITY if density is None else density,
            seed=int(seed),
            up=up,
            forward=forward,
            n_init=int(runs),
            progress=bar if bar is not None else (progress or None),
            where=where,
            landmarks=lm_data,
            convention=mesh.axes,
        )
    except FacebonesError as exc:  # every message names the file
        if isinstance(exc, ParameterError) or str(exc).startswith(where):
            raise
        raise FacebonesError(f"{where}: {exc}") from None
    finally:
        if bar is not None:
            bar.close()
    timings = ({"load": load_s} if load_s is not None else {}) | r.timings
    poses = None
    if arkit:  # before the clips: the limits they are clamped to include the ARKit poses' reach
        from .arkit import arkit_poses

        t = time.perf_counter()
        try:
            poses = arkit_poses(r)
        except FacebonesError as exc:
            raise FacebonesError(f"{where}: {exc}") from None
        r.arkit = poses
        timings["arkit"] = time.perf_counter() - t
    vis = None
    if visemes:  # before the clips too: the limits include the visemes' reach
        from .visemes import viseme_poses

        t = time.perf_counter()
        try:
            vis = viseme_poses(r, poses)
        except FacebonesError as exc:
            raise FacebonesError(f"{where}: {exc}") from None
        r.visemes = vis
        timings["visemes"] = time.perf_counter() - t
    built: tuple = ()
    if clips:
        from .expressions import build_clips

        t = time.perf_counter()
        try:
            built = tuple(build_clips(r, custom))
        except FacebonesError as exc:
            if r.landmarks.get("face_found", True):
                raise
            log.warning("warning: %s: %s", where, exc)
        timings["clips"] = time.perf_counter() - t
    if lm_data:
        _warn_far_landmarks(r, _pl.check_landmarks(lm_data, r.V, where), where)
    settings = strict_json(
        {
            "facial_bones": int(r.skeleton.facial.sum()),
            "seed": int(seed),
            "runs": int(runs),
            "up": up,
            "forward": forward,
        }
    )
    base = {f.name: getattr(r, f.name) for f in fields(_pl.Rig)}
    base["timings"] = timings
    out = Rig(**base, clips=built, source=where, settings=settings, mesh=mesh, arkit=poses, visemes=vis)
    for cache in ("_limits", "_au_system"):  # derived once, on the pipeline's rig, for the same arrays
        if cache in r.__dict__:
            out.__dict__[cache] = r.__dict__[cache]
    return out


def _figure_of(mesh: Mesh, up) -> Any:
    """The head of a static whole figure (:func:`facebones.figure.figure_head`), or None for a head.

    The mesh is checked first (:func:`facebones.pipeline.validate_mesh`): a broken one gets the
    pipeline's one-line error here, before the figure's cross-sections are cut.
    """
    from .face.frame import parse_axis
    from .figure import figure_head

    V, F = _pl.validate_mesh(mesh.V, mesh.parts, mesh.source or "mesh")
    return figure_head(V, F, up=None if up is None else parse_axis(up, "up"))


@dataclass(eq=False)
class FigureRig:
    """A static whole figure: its head rigged, the rest of it on one ``body`` bone (the neck's parent).

    Attributes
    ----------
    face : Rig
        The rig of the head (the figure's vertices ``head_rows``, their triangles).
    mesh : Mesh
        The whole figure as loaded (its UVs and materials are written back with it).
    head_rows : (h,) int
        The figure's vertices that are the head and a short neck.
    figure : dict
        The report's ``figure`` section.
    """

    face: Rig
    mesh: Mesh
    head_rows: np.ndarray
    figure: dict

    @property
    def clips(self) -> tuple:
        return self.face.clips

    @property
    def source(self) -> str:
        return self.mesh.source

    def report(self) -> dict[str, Any]:
        rep = self.face.report()
        rep["figure"] = self.figure
        return rep

    def to_glb(self) -> bytes:
        from .export import Clip, build_glb

        f, n = self.face, len(self.mesh.V)
        names = [BODY_BONE, *f.joint_names]  # the body bone first: parents precede their children
        parents = np.concatenate(
            [[-1], np.where(np.asarray(f.joint_parents) < 0, 0, np.asarray(f.joint_parents) + 1)]
        )
        rest = np.setdiff1d(np.arange(n), self.head_rows)
        # the body bone at the origin: the head rig's roots keep their translations, in clips too
        positions = np.vstack([np.zeros(3), f.joint_positions])
        J, W = np.zeros((n, 4), np.int64), np.zeros((n, 4))
        J[self.head_rows], W[self.head_rows] = np.asarray(f.joints) + 1, f.weights
        W[rest, 0] = 1.0  # joint 0, the body bone
        clips = [
            Clip(
                name=c.name,
                times=c.times,
                joints=c.joints + 1,
                rotations=c.rotations,
                translations=c.translations,
                scales=c.scales,
            )
            for c in f.clips
        ]
        morphs = []
        for name, D in f.morph_targets():
            full = np.zeros((n, 3))
            full[self.head_rows] = D
            morphs.append((name, full))
        assets = getattr(self.mesh, "assets", None)
        return build_glb(
            self.mesh.V,
            self.mesh.parts,
            names,
            parents,
            positions,
            J,
            W,
            clips,
            extras=f.glb_extras() | {"facebones_figure": self.figure},
            **({"assets": assets} if assets is not None else {}),
            **({"morphs": morphs} if morphs else {}),
            **({"limits": f.limits} if f.clips else {}),
        )

    def save(self, path: PathLike) -> Path:
        """Write the figure as a GLB (atomically); ``path`` must not be one of its input files."""
        from .io import refuse_overwrite, write_bytes

        out = Path(path)
        if out.suffix.lower() != ".glb":
            raise FacebonesError(
                f"{out}: a rigged whole figure is written as .glb; give an output ending in .glb"
            )
        refuse_overwrite({"path": out}, input_files(getattr(self.mesh, "files", ()) or ()))
        write_bytes(out, self.to_glb())
        return out


#: The bone a static figure's body rides, the parent of the head rig's neck.
BODY_BONE = "body"


def _rig_figure(mesh: Mesh, figure, opts: dict) -> FigureRig:
    """Rig the head of a static figure: its vertices and the triangles among them."""
    rows = np.flatnonzero(figure.mask)
    local = np.full(len(mesh.V), -1, np.int64)
    local[rows] = np.arange(len(rows))
    parts = []
    for name, F in mesh.parts:
        keep = figure.mask[F].all(1)
        if keep.any():
            parts.append((name, local[F[keep]]))
    where = mesh.source or "mesh"
    log.warning(
        "warning: %s: a whole figure (%s): its head (%d of %d vertices) is rigged, the rest rides the bone "
        "%r; check the head region in the report",
        where,
        figure.why,
        len(rows),
        len(mesh.V),
        BODY_BONE,
    )
    face = rig(Mesh(V=np.asarray(mesh.V)[rows], parts=parts, source=f"{where} (head of the figure)"), **opts)
    section = {
        "why": figure.why,
        "confidence": round(float(figure.confidence), 3),
        "up": [round(float(x), 6) for x in figure.up],
        "head_vertices": int(len(rows)),
        "vertices": int(len(mesh.V)),
        "body_bone": BODY_BONE,
    }
    return FigureRig(face=face, mesh=mesh, head_rows=rows, figure=section)


#: Inputs that may be whole characters (a skeleton, animations): read as scenes, written back whole.
CHARACTER_EXTENSIONS = (".glb", ".gltf", ".vrm", ".fbx")


@dataclass(eq=False)
class CharacterRig:
    """A whole character with a face rig added to its own scene.

    Attributes
    ----------
    scene : facebones.scene.Scene
        The input's scene, with the face bones, the head region's new weights and the face clips.
    head : facebones.character.HeadInfo
        Where the head is: its bone, how it was found, its region, the input's jaw and eyes.
    face : Rig
        The face rig of the head region (its vertices in the order of ``head.rigged``: the pieces
        but the rigid accessories).
    character : dict
        The report's ``character`` section.
    source : str
    """

    scene: Any
    head: Any
    face: Rig
    character: dict
    source: str = ""

    @property
    def clips(self) -> tuple:
        return self.face.clips

    def report(self) -> dict[str, Any]:
        """The face rig's report with a ``character`` section."""
        rep = self.face.report()
        rep["character"] = self.character
        return rep

    def to_glb(self) -> bytes:
        from .formats.gltf import scene_glb

        return scene_glb(self.scene)

    def save(self, path: PathLike) -> Path:
        """Write the character as a GLB (atomically); ``path`` must not be the input.

        Raises
        ------
        FacebonesError
            Another extension than ``.glb`` or ``.fbx`` (FBX through Blender; USD characters: not
            yet), a missing or unwritable folder, a full disk, ``path`` the input itself.
        """
        from .io import refuse_overwrite, write_bytes

        out = Path(path)
        if out.suffix.lower() not in (".glb", ".fbx"):
            raise FacebonesError(
                f"{out}: a character is written as .glb or .fbx (whole: skeleton, animations, morphs); USD "
                "of characters is not supported yet"
            )
        refuse_overwrite({"path": out}, {"input": self.source if os.path.exists(self.source) else None})
        if out.suffix.lower() == ".fbx":  # through Blender: armature, shape keys, every clip as a take
            import tempfile

            from .blender.fbx import glb_scene_to_fbx

            with tempfile.TemporaryDirectory(prefix="facebones_") as tmp:
                glb = Path(tmp) / "character.glb"
                write_bytes(glb, self.to_glb())
                glb_scene_to_fbx(glb, out)
            return out
        write_bytes(out, self.to_glb())
        return out


def input_files(files: Sequence) -> dict:
    """Labels for the files an input was read from, for :func:`~facebones.io.refuse_overwrite`: the
    first is ``input``, the others the files it uses (``head.obj's material file``, ``texture``, ...).
    """
    out: dict = {}
    for i, f in enumerate(files):
        kind = {".mtl": "material", ".bin": "buffer"}.get(Path(f).suffix.lower(), "texture")
        label = "input" if i == 0 else f"{Path(files[0]).name}'s {kind} file"
        while label in out:
            label += "'"
        out[label] = f
    return out


def _character_scene(mesh_or_path) -> Any:
    """The scene of a glTF input with a skeleton, or None (a head: the usual path)."""
    if not isinstance(mesh_or_path, (str, os.PathLike)):
        return None
    p = Path(mesh_or_path)
    if p.suffix.lower() not in CHARACTER_EXTENSIONS or not p.is_file():
        return None
    from .character import is_character
    from .formats.gltf import read_scene

    if p.suffix.lower() == ".fbx":  # through Blender: armature, shape keys and every take kept
        import tempfile

        from .blender.fbx import fbx_scene_to_glb

        with tempfile.TemporaryDirectory(prefix="facebones_") as tmp:
            glb = Path(tmp) / (p.stem + ".glb")
            fbx_scene_to_glb(p, glb)
            scene = read_scene(glb)
        scene.source = str(p)
        return scene if is_character(scene) else None
    try:
        scene = read_scene(p)
    except FacebonesError:
        return None  # the mesh loader says what is wrong with it
    meta = ((scene.doc.get("scenes") or [{}])[0].get("extras") or {}).get("facebones")
    if meta is not None:
        return None  # a head rig of ours: rigged again as a head, with the options given now
    return scene if is_character(scene) else None


def _rig_character(scene, head_bone: str | None, opts: dict) -> CharacterRig:
    """Find the head, rig its region, add the face rig to the scene."""
    from .character import add_face_rig, find_head
    from .formats.gltf import GLTF_AXES

    t = time.perf_counter()
    info = find_head(scene, head_bone)
    V = np.concatenate([p["V"] for p in info.rigged])
    parts, off = [], 0
    for p in info.rigged:
        parts.append((p["name"], p["F"] + off))
        off += len(p["V"])
    find_s = time.perf_counter() - t
    face = rig(Mesh(V=V, parts=parts, source=f"{scene.source} (head region)", axes=GLTF_AXES), **opts)
    n_morphs = sum(len(m["primitives"][0].get("targets") or []) for m in scene.doc.get("meshes") or [])
    n_anims = len(scene.doc.get("animations") or [])
    section = add_face_rig(scene, info, face)
    if face.arkit is not None and section["face_rig"] == "added":
        from .character import add_morphs

        section["arkit"] = add_morphs(scene, info, face.arkit_morphs())
        if section["arkit"]["kept"]:
            log.warning(
                "warning: %s: the character has %d of the ARKit shapes already; the artist's are kept, "
                "%d added",
                scene.source,
                len(section["arkit"]["kept"]),
                len(section["arkit"]["added"]),
            )
    if face.visemes is not None and section["face_rig"] == "added":
        from .character import add_morphs

        section["visemes"] = add_morphs(scene, info, face.viseme_morphs())
    nodes = scene.nodes
    section = {
        "found_by": info.found_by,
        "head_bone": nodes[info.head].get("name"),
        "head_region_vertices": info.n_vertices,
        "parts": [
            {"name": p["name"], "vertices": len(p["verts"]), "mesh": p["kind"], "role": p["role"]}
            | ({"skin_distance": p["skin_distance"]} if "skin_distance" in p else {})
            for p in info.pieces
        ],
        "own_facial_bones": [nodes[j].get("name") for j in info.facial],
        **section,
        "kept": {
            "nodes": len(nodes) - len(section.get("added_bones", [])),
            "animations": n_anims,
            "morph_targets": n_morphs,
        },
        "seconds": {"find_head": round(find_s, 3)},
    }
    if section["face_rig"] == "kept":
        log.warning(
            "warning: %s: %s; the character is written back unchanged", scene.source, section["reason"]
        )
    return CharacterRig(scene=scene, head=info, face=face, character=section, source=scene.source)


def read_rig(path: PathLike) -> RigFile:
    """Read a rig file written by :meth:`Rig.save` (``.glb``; ``.usda`` / ``.usdc`` / ``.usd``).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    RigFile
        Joints, weights, clips, frame, landmarks and extras as typed fields.

    Raises
    ------
    FacebonesError
        Missing file, not a rig file.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import facebones
    >>> from facebones.api import DEMO_MESH
    >>> path = facebones.rig(DEMO_MESH, clips=False).save(pathlib.Path(tempfile.mkdtemp()) / "h.glb")
    >>> rf = facebones.read_rig(path)
    >>> rf.joint_names[:3], rf.joint_parents[:3].tolist(), rf.weights.shape[1], rf.clips
    (('neck', 'head', 'jaw'), [-1, 0, 1], 4, {})
    >>> rf.frame[1].round(2).tolist(), rf.settings["facial_bones"]
    ([0.0, 1.0, 0.0], 20)
    """
    from .export import Clip

    src = Path(path)
    if not src.exists():
        raise FacebonesError(f"{src}: no such file")
    suffix = src.suffix.lower()
    if suffix in (".usda", ".usdc", ".usd"):
        from .usd import read_usd

        d = read_usd(src)
        d["extras"] = {}
        corner_uv = d.get("uv")
        vertex_uv = corner_uv if d.get("uv_interpolation") == "vertex" else None
        if vertex_uv is not None:
            corner_uv = vertex_uv[np.concatenate([F for _, F in d["parts"]]).ravel()]
        if d.get("normals_interpolation") == "faceVarying":
            d["normals"] = None  # one per face corner: not per vertex
        morphs = tuple(d.get("morphs") or ())
    elif suffix == ".glb":
        from .gltf_read import read_glb

        try:
            d = read_glb(src.read_bytes())
        except FacebonesError as exc:
            raise FacebonesError(f"{src}: {exc}") from None
        except Exception as exc:
            raise FacebonesError(
                f"{src}: not a readable GLB ({type(exc).__name__}); give a file from facebones rig"
            ) from None
        vertex_uv = d.get("texcoord_0")
        corner_uv = None
        if vertex_uv is not None:
            corner_uv = vertex_uv[np.concatenate([F for _, F in d["parts"]]).ravel()]
        vmap = d.get("vertex_map")
        morphs = tuple(
            (name, D if vmap is None else np.asarray(D)[vmap]) for name, D in (d.get("morphs") or ())
        )
    else:
        raise FacebonesError(f"{src}: read_rig reads .glb, .usda, .usdc or .usd files")
    meta = (d.get("extras") or {}).get("facebones") or {}
    fr = meta.get("frame")
    R = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]], float) if fr else None
    pts = (meta.get("landmarks") or {}).get("points") or {}
    clips = {
        name: Clip(
            name=name,
            times=c["times"],
            joints=c["joints"],
            rotations=c.get("rotations"),
            translations=c.get("translations"),
            scales=c.get("scales"),
        )
        for name, c in d["clips"].items()
    }
    return RigFile(
        V=d["V"],
        parts=tuple((str(n), F) for n, F in d["parts"]),
        normals=d.get("normals"),
        joint_names=tuple(d["joint_names"]),
        joint_parents=np.asarray(d["joint_parents"], np.int64),
        joint_positions=np.asarray(d["joint_positions"], np.float64),
        joints=d["joints"],
        weights=d["weights"],
        clips=clips,
        frame=R,
        landmarks={k: (None if v is None else np.asarray(v, float)) for k, v in pts.items()},
        extras=d.get("extras") or {},
        source=str(src),
        morphs=morphs,
        uv=vertex_uv,
        uv_corners=corner_uv,
        arkit=_arkit_from(meta, d["joint_names"]),
        visemes=_arkit_from(meta, d["joint_names"], "visemes"),
    )


def _arkit_from(meta: Mapping, joint_names, key: str = "arkit") -> Any:
    """The ARKit (``key="visemes"``: viseme) poses of a rig's extras, or None."""
    if key not in meta:
        return None
    from .arkit import ArkitPoses

    return ArkitPoses.from_json(meta[key], list(joint_names))
