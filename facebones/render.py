"""Headless pictures of a rig: shaded views, expression contact sheets, animations, bone figures.

The renderer is a small z-buffer rasterizer written in NumPy, so pictures need no GPU, no
OpenGL/EGL libraries and no extra packages: whatever installs ``facebones`` can render.
It draws triangles with an orthographic camera fitted to the mesh's bounding box, Lambert
shading from a headlight (the light sits at the camera), vertex normals and colours
interpolated across each triangle, and optional supersampling (``ssaa``) for smooth edges.
Measured on this project's 2-core machine, a 512x512 view of the ICT head (26.7k vertices,
52k triangles) takes about 0.15 s (0.55 s with ``ssaa=2``, i.e. 1024x1024 averaged down).

Cameras work in a head frame ``R`` whose rows are the head's width (x, toward the head's
left), up (y) and forward (z, toward the face) axes in the mesh's coordinates; the default
``R = identity`` is glTF's convention (Y up, face toward +Z). ``"front"`` looks at the face,
``"three_quarter"`` from 45 degrees to the head's right, ``"side"`` at the right cheek
(the face points to the right of the image).

The core functions return images (``numpy.uint8`` arrays of shape ``(H, W, 3)``, or a
``PIL.Image`` for :func:`contact_sheet`); only :func:`save_png` and :func:`save_animation`
write files, atomically (temporary file + rename, :mod:`facebones.io`).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from facebones.errors import FacebonesError
from facebones.export import part_colour, vertex_normals
from facebones.gltf_read import character_pose
from facebones.io import atomic_path, write_bytes
from facebones.kinematics import pose_globals, rest_offsets, rotations, skin_vertices, slerp
from facebones.meshcheck import check_faces
from facebones.raster import rasterize as _rasterize
from facebones.topology import OVERLAY_HINTS

__all__ = [
    "VIEWS",
    "EMOTIONS",
    "OVERLAY_HINTS",
    "Camera",
    "make_camera",
    "pose_at",
    "clip_apex",
    "render_view",
    "contact_sheet",
    "face_fit",
    "au_layout",
    "au_sheet",
    "present_clips",
    "expression_sheet",
    "animation_frames",
    "mouth_fit",
    "speech_sheet",
    "turntable_frames",
    "save_animation",
    "bones_figure",
    "group_colours",
    "save_png",
]

#: Camera azimuth in degrees about the head's up axis; 0 looks at the face, negative turns to its right.
VIEWS = {"front": 0.0, "three_quarter": -45.0, "side": -90.0}
#: The default rows of :func:`contact_sheet`: the rest pose and the six basic emotions.
EMOTIONS = ("neutral", "happiness", "anger", "sadness", "fear", "disgust", "surprise")

BACKGROUND = (255, 255, 255)
AMBIENT = 0.28  # share of the light that does not depend on the surface angle
MARGIN = 0.06  # empty border around the fitted mesh, share of the image size
GREY = (0.62, 0.62, 0.62)  # vertices outside every group in bones_figure
HEAT_FULL = 0.025  # contact_sheet(heat=True): full tint at this share of the framed height or above
HEAT_FLOOR = 0.05  # ... and none below this share of the full-tint displacement
HEAT_ALPHA = 0.7  # share of red at full tint
HEAT_COLOUR = (0.92, 0.12, 0.08)
#: Parts drawn as see-through overlays by their authors (ICT's eye occlusion and tear line, corneas);
#: drawn opaque they would hide the eyes, so ``(name, F)`` parts with these hints are left out.


# ----------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class Camera:
    """An orthographic camera producing pixel coordinates.

    Attributes
    ----------
    basis : (3, 3) float
        Rows: the image's right, the image's up and the direction toward the camera, in
        mesh coordinates (orthonormal).
    centre : (3,) float
        Mesh point shown at the image centre.
    scale : float
        Pixels per mesh unit.
    size : (int, int)
        Image ``(width, height)`` in pixels.
    """

    basis: np.ndarray
    centre: np.ndarray
    scale: float
    size: tuple[int, int]

    def project(self, P: np.ndarray) -> np.ndarray:
        """Mesh points (n, 3) → ``(x, y, depth)`` (n, 3): pixel column and row (y down, pixel
        centres at ``i + 0.5``) and the distance along the viewing direction (larger is farther)."""
        Q = (np.asarray(P, dtype=np.float64).reshape(-1, 3) - self.centre) @ self.basis.T
        W, H = self.size
        return np.column_stack([W / 2 + self.scale * Q[:, 0], H / 2 - self.scale * Q[:, 1], -Q[:, 2]])

    def scaled(self, k: int) -> Camera:
        """The same view on an image ``k`` times larger (for supersampling)."""
        return Camera(self.basis, self.centre, self.scale * k, (self.size[0] * k, self.size[1] * k))


def _check_frame(R) -> np.ndarray:
    if R is None:
        return np.eye(3)
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise FacebonesError(f"the head frame R must be a finite 3x3 matrix, got shape {R.shape}")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-3:
        raise FacebonesError(
            "the head frame R must be orthonormal (rows: width, up, forward unit axes in mesh coordinates)"
        )
    return R


def _check_size(size, name: str = "size") -> tuple[int, int]:
    try:
        W, H = (int(s) for s in size)
    except (TypeError, ValueError):
        raise FacebonesError(f"{name} must be (width, height) in pixels, got {size!r}") from None
    if not (8 <= W <= 8192 and 8 <= H <= 8192):
        raise FacebonesError(f"{name} must be between 8 and 8192 pixels each way, got {W}x{H}")
    return W, H


def _view_basis(view, R: np.ndarray) -> np.ndarray:
    if isinstance(view, str):
        if view not in VIEWS:
            raise FacebonesError(
                f"unknown view {view!r}; use one of {', '.join(VIEWS)} or an azimuth in degrees"
            )
        az = math.radians(VIEWS[view])
    else:
        try:
            az = math.radians(float(view))
        except (TypeError, ValueError):
            raise FacebonesError(
                f"view must be a name ({', '.join(VIEWS)}) or degrees, got {view!r}"
            ) from None
    back = np.array([math.sin(az), 0.0, math.cos(az)])
    up = np.array([0.0, 1.0, 0.0])
    right = np.cross(up, back)
    return np.stack([right, up, back]) @ R  # head-frame directions → mesh coordinates


def make_camera(
    V_fit: np.ndarray,
    view: str | float = "front",
    size: tuple[int, int] = (512, 512),
    R: np.ndarray | None = None,
    margin: float = MARGIN,
) -> Camera:
    """An orthographic camera that frames the points ``V_fit``.

    Parameters
    ----------
    V_fit : (n, 3) float
        Points to fit (usually the rest-pose vertices, so every pose shares one camera).
    view : {"front", "three_quarter", "side"} or float
        Named view or azimuth in degrees about the head's up axis (0 = front, -90 = right side).
    size : (int, int)
        Image ``(width, height)``.
    R : (3, 3) float, optional
        Head frame, rows x (width), y (up), z (forward) in mesh coordinates; identity by default.
    margin : float
        Empty border on each side, share of the image size.

    Returns
    -------
    Camera
    """
    W, H = _check_size(size)
    basis = _view_basis(view, _check_frame(R))
    P = np.asarray(V_fit, dtype=np.float64).reshape(-1, 3)
    P = P[np.all(np.isfinite(P), axis=1)]
    if len(P) == 0:
        raise FacebonesError("cannot fit a camera: the mesh has no finite vertices")
    Q = P @ basis.T
    lo, hi = Q.min(axis=0), Q.max(axis=0)
    ext = np.maximum(hi - lo, 1e-12 * max(float(np.abs(Q).max()), 1e-30))
    scale = min(W * (1 - 2 * margin) / ext[0], H * (1 - 2 * margin) / ext[1])
    return Camera(basis=basis, centre=basis.T @ ((lo + hi) / 2), scale=float(scale), size=(W, H))


# ----------------------------------------------------------------------------- posing


def _get_clip(glb: dict, clip: str) -> dict:
    clips = glb.get("clips") or {}
    if clip not in clips:
        have = ", ".join(repr(c) for c in clips) if clips else "none (the file has no animations)"
        raise FacebonesError(f"clip {clip!r} is not in this rig; available clips: {have}")
    return clips[clip]


def _sample(c: dict, t: float) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """Joint indices and their interpolated rotations / translations / scales at time ``t``."""
    times = np.asarray(c["times"], dtype=np.float64)
    t = float(np.clip(t, times[0], times[-1]))
    i = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)) if len(times) > 1 else 0
    span = times[i + 1] - times[i] if len(times) > 1 else 0.0
    u = float((t - times[i]) / span) if span > 0 else 0.0
    j1 = min(i + 1, len(times) - 1)
    rot = tr = sc = None
    if c.get("rotations") is not None:
        rot = slerp(np.asarray(c["rotations"][i]), np.asarray(c["rotations"][j1]), u)
    if c.get("translations") is not None:
        tr = (1 - u) * np.asarray(c["translations"][i]) + u * np.asarray(c["translations"][j1])
    if c.get("scales") is not None:
        sc = (1 - u) * np.asarray(c["scales"][i]) + u * np.asarray(c["scales"][j1])
    return np.asarray(c["joints"], dtype=np.int64), rot, tr, sc


def pose_at(glb: dict, clip: str | None, t: float) -> np.ndarray:
    """Skinned vertex positions of a rig posed by a clip at time ``t``.

    Parameters
    ----------
    glb : dict
        A rig as returned by :func:`facebones.gltf_read.read_glb`.
    clip : str or None
        Animation name; ``None`` gives the rest pose.
    t : float
        Time in seconds, clamped to the clip's key range. Rotations are slerped,
        translations and scales interpolated linearly; joints or paths the clip does not
        animate keep their rest values (identity rotation, translation ``position - parent
        position``, unit scale).

    Returns
    -------
    (n, 3) float64

    Raises
    ------
    FacebonesError
        If the clip is missing (the message lists the available clips) or ``t`` is not finite.

    Notes
    -----
    A character (:func:`facebones.gltf_read.read_character`) is posed by its glTF animation
    (:func:`facebones.gltf_read.character_pose`: every node the animation moves, linear blend
    skinning, rigid meshes by their node).
    """
    if _is_character(glb):
        if clip is not None:
            _get_clip(glb, clip)
            if not np.isfinite(t):
                raise FacebonesError(f"clip {clip!r}: time must be a finite number of seconds, got {t!r}")
        return character_pose(glb, clip, t)
    parents = np.asarray(glb["joint_parents"], dtype=np.int64)
    b = len(parents)
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (b, 1))
    tr = rest_offsets(glb["joint_positions"], glb["joint_parents"])
    sc = np.ones((b, 3))
    if clip is not None:
        c = _get_clip(glb, clip)
        if not np.isfinite(t):
            raise FacebonesError(f"clip {clip!r}: time must be a finite number of seconds, got {t!r}")
        joints, r, tt, s = _sample(c, t)
        if r is not None:
            rot[joints] = r
        if tt is not None:
            tr[joints] = tt
        if s is not None:
            sc[joints] = s
    G = pose_globals(parents, glb["joint_positions"], rot, tr, sc)
    return skin_vertices(glb["V"], glb["joints"], glb["weights"], G, glb["inverse_bind_matrices"])


def clip_apex(glb: dict, clip: str) -> float:
    """Key time at which a clip's joints are farthest from rest.

    The distance of a key is the sum over the animated joints of the rotation angle (radians)
    plus the translation offset from rest in units of a tenth of the head size (rest bounding
    box diagonal) plus ``|scale - 1|``.

    A character's clip (:func:`facebones.gltf_read.read_character`) is scored the same way on the
    nodes it animates below the head bone (its face bones; every node it animates when none is
    there: a body clip), in their local rest frames: the angle from the rest rotation, the
    translation offset in world units over a tenth of the head region's diagonal, ``|scale - rest|``.

    Raises
    ------
    FacebonesError
        If the clip is missing.
    """
    c = _get_clip(glb, clip)
    if _is_character(glb):
        return _character_apex(glb, c)
    times = np.asarray(c["times"], dtype=np.float64)
    joints = np.asarray(c["joints"], dtype=np.int64)
    score = np.zeros(len(times))
    if c.get("rotations") is not None:
        q = np.asarray(c["rotations"], dtype=np.float64)
        score += rotations(q.reshape(-1, 4)).magnitude().reshape(q.shape[:-1]).sum(axis=1)
    if c.get("translations") is not None:
        V = np.asarray(glb["V"], dtype=np.float64)
        unit = 0.1 * max(float(np.linalg.norm(np.ptp(V, axis=0))), 1e-12)
        rest = rest_offsets(glb["joint_positions"], glb["joint_parents"])
        off = np.asarray(c["translations"]) - rest[joints][None]
        score += np.linalg.norm(off, axis=-1).sum(axis=1) / unit
    if c.get("scales") is not None:
        score += np.abs(np.asarray(c["scales"]) - 1.0).sum(axis=(1, 2))
    return float(times[int(np.argmax(score))])


def _is_character(glb: dict) -> bool:
    return glb.get("kind") == "character"


def _sampler_at(scene, sampler: dict, times: np.ndarray) -> np.ndarray:
    """A glTF animation sampler's values at ``times`` (t, k): STEP held, else linear per component
    (CUBICSPLINE at its keys); rotations come back unnormalised."""
    t = scene.accessor(sampler["input"]).astype(np.float64).ravel()
    cubic = sampler.get("interpolation") == "CUBICSPLINE"
    v = scene.accessor(sampler["output"]).astype(np.float64).reshape(len(t) * (3 if cubic else 1), -1)
    if cubic:
        v = v[1::3]
    if sampler.get("interpolation") == "STEP" or len(t) == 1:
        return v[np.clip(np.searchsorted(t, times, side="right") - 1, 0, len(t) - 1)]
    return np.stack([np.interp(times, t, v[:, i]) for i in range(v.shape[1])], axis=1)


def _character_apex(glb: dict, c: dict) -> float:
    """:func:`clip_apex` of a character's clip ``c`` (an entry of ``glb["clips"]``)."""
    scene = glb["scene"]
    times = np.asarray(c["times"], dtype=np.float64)
    below = set(glb.get("head_subtree") or []) - {glb.get("head")}
    scored = [n for n in c["nodes"] if n in below] or list(c["nodes"])
    rows = np.asarray(glb.get("head_vertices", []), dtype=np.int64)
    V = np.asarray(glb["V"], dtype=np.float64)
    V = V[rows] if len(rows) else V
    unit = 0.1 * max(float(np.linalg.norm(np.ptp(V, axis=0))), 1e-12) if len(V) else 1.0
    W = scene.world_matrices()
    par = scene.parents()
    anim = scene.doc["animations"][c["animation"]]
    score = np.zeros(len(times))
    for ch in anim["channels"]:
        node, path = ch["target"].get("node"), ch["target"].get("path")
        if node not in scored or path not in ("rotation", "translation", "scale"):
            continue
        vals = _sampler_at(scene, anim["samplers"][ch["sampler"]], times)
        rest = scene.nodes[node]
        if path == "rotation":
            q = vals / np.maximum(np.linalg.norm(vals, axis=1, keepdims=True), 1e-30)
            q0 = rotations(np.asarray(rest.get("rotation", [0.0, 0.0, 0.0, 1.0]), np.float64)[None])
            score += (q0.inv() * rotations(q)).magnitude()
        elif path == "translation":
            lin = W[par[node]][:3, :3] if par[node] >= 0 else np.eye(3)
            off = (vals - np.asarray(rest.get("translation", [0.0, 0.0, 0.0]), np.float64)) @ lin.T
            score += np.linalg.norm(off, axis=1) / unit
        else:
            score += np.abs(vals - np.asarray(rest.get("scale", [1.0, 1.0, 1.0]), np.float64)).sum(axis=1)
    return float(times[int(np.argmax(score))])


# ----------------------------------------------------------------------------- rasterizer


def _to_unit_rgb(colour, where: str) -> np.ndarray:
    c = np.asarray(colour, dtype=np.float64)
    if c.shape[-1:] not in ((3,), (4,)) or not np.all(np.isfinite(c)):
        raise FacebonesError(f"{where}: colours must be RGB triples, got shape {c.shape}")
    c = c[..., :3]
    if np.issubdtype(np.asarray(colour).dtype, np.integer) or c.max(initial=0) > 1.0:
        c = c / 255.0
    return np.clip(c, 0.0, 1.0)


def _srgb(linear) -> np.ndarray:
    return np.clip(np.asarray(linear, dtype=np.float64), 0, 1) ** (1 / 2.2)


def _faces_and_colours(parts, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalise the ``parts`` argument into triangles (m, 3) and per-face sRGB colours (m, 3)."""
    if isinstance(parts, np.ndarray):
        parts = [parts]
    Fs, Cs = [], []
    skin = _srgb(part_colour("skin")[0][:3])
    for k, item in enumerate(parts):
        if isinstance(item, np.ndarray):
            F, col = item, skin
        elif isinstance(item, Sequence) and len(item) == 2 and isinstance(item[0], str):
            if any(h in item[0].lower() for h in OVERLAY_HINTS):
                continue
            F, col = item[1], _srgb(part_colour(item[0])[0][:3])
        elif isinstance(item, Sequence) and len(item) == 2:
            F = item[0]
            col = skin if item[1] is None else _to_unit_rgb(item[1], f"part {k}")
        else:
            raise FacebonesError(
                f"part {k}: give a triangle array, (name, triangles) or (triangles, colour), got {type(item)}"
            )
        F = check_faces(F, n, f"part {k}")
        if not len(F):
            continue
        Fs.append(F)
        Cs.append(np.broadcast_to(col, (len(F), 3)))
    if not Fs:
        return np.zeros((0, 3), np.int64), np.zeros((0, 3))
    return np.concatenate(Fs), np.concatenate(Cs)


def render_view(
    V: np.ndarray,
    parts,
    view: str | float = "front",
    size: tuple[int, int] = (512, 512),
    R: np.ndarray | None = None,
    *,
    vertex_colours: np.ndarray | None = None,
    camera: Camera | None = None,
    background: tuple[int, int, int] = BACKGROUND,
    ssaa: int = 1,
    smooth: bool = True,
) -> np.ndarray:
    """Shade a mesh from one view.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mesh coordinates; e.g. from :func:`pose_at`).
    parts : array or sequence
        Triangles to draw: one ``(m, 3)`` integer array, or a sequence whose items are
        ``(m, 3)`` arrays (skin colour), ``(name, F)`` pairs (colour chosen from the part
        name, as in the exported materials; ``read_glb(...)["parts"]`` works as is; names
        with an :data:`OVERLAY_HINTS` hint, such as eye occlusion shells, are skipped) or
        ``(F, colour)`` pairs (RGB in 0..1 or 0..255).
    view : {"front", "three_quarter", "side"} or float
        Named view or azimuth in degrees (ignored when ``camera`` is given).
    size : (int, int)
        Output ``(width, height)`` (ignored when ``camera`` is given).
    R : (3, 3) float, optional
        Head frame: rows width (x), up (y), forward (z) in mesh coordinates. Identity (glTF
        Y up, face toward +Z) by default.
    vertex_colours : (n, 3), optional
        Per-vertex RGB (0..1 floats or 0..255 integers); overrides the part colours.
    camera : Camera, optional
        Use this camera instead of fitting one to ``V`` (keeps poses of an animation aligned).
    background : (int, int, int)
        RGB of empty pixels.
    ssaa : int
        Supersampling factor (render ``ssaa`` times larger, then average down).
    smooth : bool
        Interpolate vertex normals (True) or shade each triangle flat.

    Returns
    -------
    (H, W, 3) uint8
    """
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or V.shape[1] != 3:
        raise FacebonesError(f"vertices must be an (n, 3) array, got shape {V.shape}")
    n = len(V)
    F, Cf = _faces_and_colours(parts, n)
    if camera is None:
        used = np.unique(F) if len(F) else np.arange(n)
        camera = make_camera(V[used] if len(used) else np.zeros((1, 3)), view, size, R)
    ssaa = int(ssaa)
    if not 1 <= ssaa <= 4:
        raise FacebonesError(f"ssaa must be 1..4, got {ssaa}")
    Cv = None
    if vertex_colours is not None:
        Cv = _to_unit_rgb(vertex_colours, "vertex_colours")
        if Cv.shape != (n, 3):
            raise FacebonesError(f"vertex_colours must have shape ({n}, 3), got {Cv.shape}")
    cam = camera.scaled(ssaa)
    W, H = cam.size
    tri, l1, l2 = _rasterize(cam.project(V), F, W, H)
    bg = np.asarray(background, dtype=np.float64) / 255.0
    img = np.broadcast_to(bg, (H * W, 3)).copy()
    fg = np.flatnonzero(tri >= 0)
    if len(fg):
        t = tri[fg]
        a, b = l1[fg, None], l2[fg, None]
        c = 1.0 - a - b
        v0, v1, v2 = F[t, 0], F[t, 1], F[t, 2]
        toward = cam.basis[2]
        if smooth:
            N = vertex_normals(V, F).astype(np.float64)
            nrm = c * N[v0] + a * N[v1] + b * N[v2]
        else:
            nrm = np.cross(V[v1] - V[v0], V[v2] - V[v0])
        lam = np.abs(nrm @ toward) / np.maximum(np.linalg.norm(nrm, axis=1), 1e-30)
        col = Cf[t] if Cv is None else c * Cv[v0] + a * Cv[v1] + b * Cv[v2]
        img[fg] = col * (AMBIENT + (1 - AMBIENT) * lam)[:, None]
    img = img.reshape(H, W, 3)
    if ssaa > 1:
        img = img.reshape(H // ssaa, ssaa, W // ssaa, ssaa, 3).mean(axis=(1, 3))
    return np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)


# ----------------------------------------------------------------------------- sheets and animations


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError, ImportError):  # Pillow without FreeType: the small bitmap font
        return ImageFont.load_default()


def _head_frame(glb: dict, R) -> np.ndarray | None:
    """``R`` if given, else a frame stored in the file's extras (``facebones.frame``), else None."""
    if R is not None:
        return R
    fr = ((glb.get("extras") or {}).get("facebones") or {}).get("frame") or {}
    try:
        M = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        return None
    return M if M.shape == (3, 3) and np.abs(M @ M.T - np.eye(3)).max() < 1e-3 else None


def _vertex_base_colours(F: np.ndarray, Cf: np.ndarray, n: int) -> np.ndarray:
    """Per-vertex colours (n, 3) from per-face colours (the last face touching a vertex wins)."""
    C = np.broadcast_to(_srgb(part_colour("skin")[0][:3]), (n, 3)).copy()
    for k in range(3):
        C[F[:, k]] = Cf
    return C


def _heat(base: np.ndarray, d: np.ndarray, full: float) -> np.ndarray:
    """``base`` tinted toward red by displacement ``d`` (n,): none below ``HEAT_FLOOR`` of ``full``,
    ``HEAT_ALPHA`` of red at ``full`` (the shading stays visible under the tint)."""
    a = np.clip((d / max(full, 1e-30) - HEAT_FLOOR) / (1 - HEAT_FLOOR), 0.0, 1.0)[:, None]
    a = HEAT_ALPHA * a**0.7
    return (1 - a) * base + a * np.asarray(HEAT_COLOUR)


def face_fit(glb: dict, R: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """Points (mesh coordinates) a camera fits to frame the face, not the whole mesh.

    The face box comes from, in this order: the named landmarks in the file's extras
    (``facebones.landmarks.points``, as in the rig report: eye corners, brows, mouth, chin) and the
    eye and brow joints, widened for the cheeks and raised for the forehead; the facial bones
    (``face_*`` joints, k-means centroids of the face mask) and eye joints; else the upper part of
    the head (the top of the mesh, as tall as it is wide, front half). The points returned are the
    drawn rest vertices inside that box in the head frame (the box corners when none are).

    Returns
    -------
    (k, 3) float, str
        The points and where the box came from (``"landmarks"``, ``"facial bones"``, ``"head"``).
    """
    R = _head_frame(glb, R)
    R = np.eye(3) if R is None else _check_frame(R)
    rest = np.asarray(glb["V"], dtype=np.float64)
    F_all, _ = _faces_and_colours(glb["parts"], len(rest))
    P = rest[np.unique(F_all)] if len(F_all) else rest
    head = np.asarray(glb.get("head_vertices", []), dtype=np.int64)
    if _is_character(glb) and len(head):  # a character: the face among its head region's vertices
        P = rest[np.intersect1d(head, np.unique(F_all))] if len(F_all) else rest[head]
    Q = P @ R.T
    meta = (glb.get("extras") or {}).get("facebones") or {}
    points = ((meta.get("landmarks") or {}).get("points")) or {}
    lm = [p for p in points.values() if p is not None]
    names = list(glb.get("joint_names") or [])
    bones = [i for i, nm in enumerate(names) if nm.startswith(("face_", "eye_"))]
    if len(lm) >= 3:
        # with the eye and brow joints: a head whose mouth and nose were guessed (a robot's plate)
        # still shows its eyes and brows
        feature = [i for i, nm in enumerate(names) if nm.startswith(("eye_", "brow_"))]
        L = np.asarray(lm, dtype=np.float64).reshape(-1, 3)
        L = np.vstack([L, np.asarray(glb["joint_positions"], dtype=np.float64)[feature]]) @ R.T
        pad_x, pad_lo, pad_hi, src = 0.2, 0.12, 0.35, "landmarks"
    elif len(bones) >= 3:
        L = np.asarray(glb["joint_positions"], dtype=np.float64)[bones] @ R.T
        pad_x, pad_lo, pad_hi, src = 0.12, 0.12, 0.0, "facial bones"
    else:
        lo, hi = Q.min(axis=0), Q.max(axis=0)
        w = hi[0] - lo[0]
        L = np.array([[lo[0], max(lo[1], hi[1] - w), (lo[2] + hi[2]) / 2], [hi[0], hi[1], hi[2]]])
        pad_x, pad_lo, pad_hi, src = 0.0, 0.0, 0.0, "head"
    lo, hi = L.min(axis=0), L.max(axis=0)
    ext = np.maximum(hi - lo, 1e-9 * max(float(np.abs(Q).max()), 1e-30))
    lo = np.array([lo[0] - pad_x * ext[0], lo[1] - pad_lo * ext[1], lo[2] - 0.3 * (1 + 2 * pad_x) * ext[0]])
    hi = np.array([hi[0] + pad_x * ext[0], hi[1] + pad_hi * ext[1], np.inf])
    inside = np.all((Q >= lo) & (Q <= hi), axis=1)
    if inside.sum() >= 10:
        return P[inside], src
    hi[2] = max(float(Q[:, 2].max()), lo[2])
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return corners @ R, src


def contact_sheet(
    glb: dict,
    clips: Sequence[str | None] | None = EMOTIONS,
    views: Sequence[str | float] = ("front", "three_quarter"),
    cell: tuple[int, int] = (256, 256),
    R: np.ndarray | None = None,
    ssaa: int = 2,
    *,
    columns: int | None = None,
    labels: dict | None = None,
    inset: str | float | None = None,
    heat: bool = False,
    frame: str = "mesh",
    morphs: dict | None = None,
) -> Image.Image:
    """A grid of expression renders: one column per clip, one row per view.

    Parameters
    ----------
    glb : dict
        A rig from :func:`facebones.gltf_read.read_glb`.
    clips : sequence of str or None
        Columns. ``"neutral"`` is the rest pose; any other name is rendered at its apex
        (:func:`clip_apex`); ``None`` entries are blank cells (to start a new row of the grid).
        ``None`` instead of a sequence means ``"neutral"`` followed by every clip in the file.
    views : sequence
        Rows (view names or azimuths in degrees).
    cell : (int, int)
        Size of one cell in pixels.
    R : (3, 3), optional
        Head frame; defaults to ``extras["facebones"]["frame"]`` when the file stores one
        (``x_width``, ``y_up``, ``z_forward`` rows), else the identity.
    ssaa : int
        Supersampling factor of each cell.
    columns : int, optional
        Clips per row of the grid (default: all in one row). Each row holds one cell per view
        and clip, the views stacked.
    labels : dict, optional
        ``{clip: title}``. Given, each cell gets a white label band at its top with the title
        and a second line (clip name, apex time, largest vertex displacement from rest as a
        share of the framed height ``h``), and the render fills the rest of the cell. Without it, the clip
        name and apex time are written over the render.
    inset : view, optional
        A second view drawn at a third of the cell in its bottom-right corner.
    heat : bool
        Tint each vertex toward red by its displacement from rest, full tint at the cell's
        largest displacement or at ``HEAT_FULL`` (2.5 %) of the framed height if that is
        larger (so a small AU stays faint and a big one shows its shape), none below
        ``HEAT_FLOOR`` (5 %) of full tint.
    frame : {"mesh", "face"}
        Fit the camera to the whole mesh, or to the face (:func:`face_fit`).

    Returns
    -------
    PIL.Image.Image
        RGB, ``columns * cell[0]`` wide and ``rows * len(views) * cell[1]`` high.

    Raises
    ------
    FacebonesError
        If a clip is missing (the message lists the available ones).
    """
    cw, ch = _check_size(cell, "cell")
    if clips is None:
        clips = ["neutral"] + [c for c in (glb.get("clips") or {}) if c != "neutral"]
    clips, views = list(clips), list(views)
    if not any(c is not None for c in clips) or not views:
        raise FacebonesError("contact_sheet needs at least one clip and one view")
    if frame not in ("mesh", "face"):
        raise FacebonesError(f"frame must be 'mesh' or 'face', got {frame!r}")
    ncol = len(clips) if columns is None else int(columns)
    if ncol < 1:
        raise FacebonesError(f"columns must be at least 1, got {columns!r}")
    nrow = -(-len(clips) // ncol)
    R = _head_frame(glb, R)
    morphs = morphs or {}
    for c in clips:
        if c is not None and c != "neutral" and c not in morphs:
            _get_clip(glb, c)  # fail before rendering anything
    rest = np.asarray(glb["V"], dtype=np.float64)
    parts = glb["parts"]
    F_all, C_all = _faces_and_colours(parts, len(rest))
    if frame == "face":
        fit, _ = face_fit(glb, R)
    else:
        fit = rest[np.unique(F_all)] if len(F_all) else rest
    fs, ss = max(10, ch // 16), max(9, ch // 22)
    band = fs + ss + 10 if labels is not None else 0
    rh = ch - band
    if rh < 8:
        raise FacebonesError(f"cell {cw}x{ch} is too small for labels")
    margin = 0.02 if frame == "face" else MARGIN
    cams = [make_camera(fit, v, (cw, rh), R, margin=margin) for v in views]
    iw, ih = max(8, cw // 3), max(8, rh // 3)
    inset_cam = make_camera(fit, inset, (iw, ih), R, margin=0.04) if inset is not None else None
    fh = float(np.ptp((fit @ (np.eye(3) if R is None else R).T)[:, 1])) or 1.0
    base = _vertex_base_colours(F_all, C_all, len(rest)) if heat else None
    sheet = Image.new("RGB", (cw * ncol, ch * len(views) * nrow), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    font, small = _font(fs), _font(ss)
    for i, c in enumerate(clips):
        if c is None:
            continue
        x0, y0 = (i % ncol) * cw, (i // ncol) * ch * len(views)
        if c == "neutral":
            V, t = rest, None
        elif c in morphs:
            V, t = rest + morphs[c], None
        else:
            t = clip_apex(glb, c)
            V = pose_at(glb, c, t)
        d = np.linalg.norm(V - rest, axis=1)
        used = np.unique(F_all) if len(F_all) else np.arange(len(rest))
        dmax = float(d[used].max()) if len(used) else 0.0
        colours = _heat(base, d, max(HEAT_FULL * fh, dmax)) if heat else None
        for j, cam in enumerate(cams):
            xy = (x0, y0 + j * ch)
            img = render_view(V, parts, camera=cam, ssaa=ssaa, vertex_colours=colours)
            sheet.paste(Image.fromarray(img), (xy[0], xy[1] + band))
            if inset_cam is not None:
                small_img = render_view(V, parts, camera=inset_cam, ssaa=ssaa, vertex_colours=colours)
                ix, iy = xy[0] + cw - iw - 3, xy[1] + ch - ih - 3
                sheet.paste(Image.fromarray(small_img), (ix, iy))
                draw.rectangle([ix - 1, iy - 1, ix + iw, iy + ih], outline=(150, 150, 150))
            if labels is None:
                label = c if t is None else f"{c}  t={t:.2f}s"
                draw.text((xy[0] + 6, xy[1] + 4), label, fill=(20, 20, 20), font=font)
            else:
                detail = "rest" if t is None else f"{c}  t={t:.2f}s"
                if c in morphs:
                    detail = "morph target at 1"
                if t is not None or c in morphs:
                    detail += f"  max {100 * dmax / fh:.1f}% h"
                draw.text((xy[0] + 6, xy[1] + 3), str(labels.get(c, c)), fill=(20, 20, 20), font=font)
                draw.text((xy[0] + 6, xy[1] + fs + 6), detail, fill=(90, 90, 90), font=small)
    for i in range(1, ncol):
        draw.line([(i * cw, 0), (i * cw, sheet.height)], fill=(210, 210, 210))
    for j in range(1, len(views) * nrow):
        draw.line([(0, j * ch), (sheet.width, j * ch)], fill=(210, 210, 210))
    return sheet


#: Upper-face action units (brows, lids, cheeks: FACS's upper-face group); the others are lower face.
UPPER_FACE_AUS = ("1", "2", "4", "5", "6", "7", "45")


def au_layout(glb: dict) -> tuple[list[str | None], int, dict, list[str]]:
    """The cells of :func:`au_sheet`: a first row of ``neutral`` and the six emotions, a row of the
    upper-face AU clips, then the lower-face AU clips (``AU09`` ... ``AU26``), seven per row.

    Returns
    -------
    cells : list of str or None
        Clip names in grid order, ``None`` for blank cells at the end of a row.
    columns : int
    labels : dict
        ``{clip: "AU12 lip corner puller"}`` for the AU clips, the clip name otherwise.
    missing : list of str
        Clips of the layout the file does not have (skipped; an old GLB has no AU clips).
    """
    from .expressions import AU_NAMES, AUS, au_clip_name

    ncol = len(EMOTIONS)
    lower = tuple(a for a in AUS if a not in UPPER_FACE_AUS)
    groups = [list(EMOTIONS), [au_clip_name(a) for a in UPPER_FACE_AUS], [au_clip_name(a) for a in lower]]
    labels = {c: c for c in EMOTIONS}
    labels.update({au_clip_name(a): f"AU{int(a)} {AU_NAMES[a]}" for a in AUS})
    cells: list[str | None] = []
    missing: list[str] = []
    for g in groups:
        present, lack = present_clips(glb, g)
        missing += lack
        if present:
            cells += present + [None] * (-len(present) % ncol)
    order = [*EMOTIONS, *(au_clip_name(a) for a in AUS)]
    return cells, ncol, labels, sorted(missing, key=order.index)


def present_clips(glb: dict, wanted: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split clip names into those the rig has (``"neutral"``, the rest pose, always) and those it lacks.

    Returns
    -------
    present, missing : list of str
        Both in the order of ``wanted``.
    """
    have = glb.get("clips") or {}
    present = [c for c in wanted if c == "neutral" or c in have]
    return present, [c for c in wanted if c not in present]


def expression_sheet(
    glb: dict,
    cell: tuple[int, int] = (320, 320),
    R: np.ndarray | None = None,
    ssaa: int = 2,
    views: Sequence[str | float] = ("front", "three_quarter"),
) -> tuple[Image.Image, list[str]]:
    """The preview sheet of ``facebones render --sheet``: :func:`contact_sheet` of ``neutral`` and the
    six emotions (those the file has), framed on the face (:func:`face_fit`, so a bust shows its face,
    not its shoulders), each cell labelled in a band above the render.

    A rig with none of the emotions (``facebones rig --no-clips``) gives one row of the rest pose
    from the front, three-quarter and side views.

    Returns
    -------
    PIL.Image.Image, list of str
        The sheet (one column per clip present, one row per view) and the emotions the file lacks.
    """
    clips, missing = present_clips(glb, EMOTIONS)
    if clips != ["neutral"]:
        labels = {c: c for c in clips}
        return contact_sheet(glb, clips, views, cell, R, ssaa, labels=labels, frame="face"), missing
    cells = [
        contact_sheet(glb, clips, (v,), cell, R, ssaa, labels={"neutral": f"neutral, {v}"}, frame="face")
        for v in VIEWS
    ]
    sheet = Image.new("RGB", (sum(c.width for c in cells), cells[0].height), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    for i, c in enumerate(cells):
        sheet.paste(c, (i * c.width, 0))
        if i:
            draw.line([(i * c.width, 0), (i * c.width, sheet.height)], fill=(210, 210, 210))
    return sheet, missing


def au_sheet(
    glb: dict,
    cell: tuple[int, int] = (320, 320),
    R: np.ndarray | None = None,
    ssaa: int = 2,
    heat: bool = True,
    inset: str | float | None = "three_quarter",
) -> tuple[Image.Image, list[str]]:
    """A labelled review sheet of every action unit: :func:`contact_sheet` with the cells of
    :func:`au_layout`, framed on the face, front view with a three-quarter inset, heat-tinted.

    Returns
    -------
    PIL.Image.Image, list of str
        The sheet (7 cells wide) and the clips of the layout the file lacks.
    """
    cells, ncol, labels, missing = au_layout(glb)
    sheet = contact_sheet(
        glb, cells, ("front",), cell, R, ssaa,
        columns=ncol, labels=labels, inset=inset, heat=heat, frame="face",
    )  # fmt: skip
    return sheet, missing


def rig_morphs(glb: dict) -> dict:
    """``{name: D (n, 3)}``: a rig's morph targets on the vertices of ``glb["V"]`` (read_glb gives
    them in input order; a textured rig's split vertices take their input vertex's)."""
    vmap = glb.get("vertex_map")
    return {n: (np.asarray(D) if vmap is None else np.asarray(D)[vmap]) for n, D in glb.get("morphs") or ()}


def arkit_sheet(
    glb: dict,
    cell: tuple[int, int] = (240, 240),
    R: np.ndarray | None = None,
    ssaa: int = 2,
    heat: bool = True,
    inset: str | float | None = "three_quarter",
) -> tuple[Image.Image, list[str]]:
    """A labelled review sheet of the 52 ARKit morph targets (``facebones rig --arkit``): the rest
    pose, then every shape at weight 1 in ARKit's order, eight per row, framed on the face, front
    view with a three-quarter inset, heat-tinted by displacement.

    Returns
    -------
    PIL.Image.Image, list of str
        The sheet and the ARKit shapes the file lacks (all 52 for a rig made without ``--arkit``).

    Raises
    ------
    FacebonesError
        When the rig has none of the 52 shapes.
    """
    from .arkit import ARKIT_NAMES

    morphs = rig_morphs(glb)
    present = [n for n in ARKIT_NAMES if n in morphs]
    if not present:
        raise FacebonesError("the rig has no ARKit morph targets; rig it with facebones rig --arkit")
    cells = ["neutral", *present]
    sheet = contact_sheet(
        glb, cells, ("front",), cell, R, ssaa, columns=8, labels={c: c for c in cells},
        inset=inset, heat=heat, frame="face", morphs=morphs,
    )  # fmt: skip
    return sheet, [n for n in ARKIT_NAMES if n not in morphs]


def animation_frames(
    glb: dict,
    clip: str,
    fps: float = 15,
    size: tuple[int, int] = (320, 320),
    view: str | float = "front",
    R: np.ndarray | None = None,
    ssaa: int = 1,
    *,
    frame: str = "mesh",
) -> list[np.ndarray]:
    """Render a clip frame by frame with one fixed camera (fitted to the rest pose).

    Parameters
    ----------
    glb : dict
        A rig from :func:`facebones.gltf_read.read_glb`.
    clip : str
        Animation name.
    fps : float
        Frames per second; frames are sampled at ``first key + i / fps`` up to and including
        the last key (``round(duration * fps) + 1`` frames).
    size : (int, int)
        Frame ``(width, height)``.
    view, R, ssaa
        As in :func:`render_view` (``R`` defaults as in :func:`contact_sheet`).
    frame : {"mesh", "face"}
        A head rig's camera fits its whole rest mesh, or its face (:func:`face_fit`: a speech clip,
        whose mouth must be large enough to read). A character's frames are fitted as below.

    Returns
    -------
    list of (H, W, 3) uint8

    Raises
    ------
    FacebonesError
        If the clip is missing or ``fps`` is not positive.
    """
    if frame not in ("mesh", "face"):
        raise FacebonesError(f"frame must be 'mesh' or 'face', got {frame!r}")
    c = _get_clip(glb, clip)
    if not (np.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise FacebonesError(f"fps must be in (0, {MAX_FPS:g}], got {fps!r}")
    times = np.asarray(c["times"], dtype=np.float64)
    t0, t1 = float(times[0]), float(times[-1])
    count = int(round((t1 - t0) * fps)) + 1
    ts = np.minimum(t0 + np.arange(count) / fps, t1)
    R = _head_frame(glb, R)
    rest = np.asarray(glb["V"], dtype=np.float64)
    F_all, _ = _faces_and_colours(glb["parts"], len(rest))
    if _is_character(glb):
        return _character_frames(glb, clip, c, ts, F_all, view, size, R, ssaa)
    if frame == "face":
        cam = make_camera(face_fit(glb, R)[0], view, size, R, margin=FACE_GIF_MARGIN)
    else:
        cam = make_camera(rest[np.unique(F_all)] if len(F_all) else rest, view, size, R, margin=0.1)
    return [render_view(pose_at(glb, clip, t), glb["parts"], camera=cam, ssaa=ssaa) for t in ts]


#: Border around the face in a face-framed animation, share of the frame (room for the jaw to drop).
FACE_GIF_MARGIN = 0.04
#: The box :func:`mouth_fit` frames, in mouth widths (corner to corner) about the mouth's middle:
#: half as wide again on each side (the cheeks that round and spread with the lips), and from the
#: nose tip down to this far below the chin (the jaw of an open vowel drops about a third of a
#: mouth width below its rest, Lindblom & Sundberg 1971's 10-20 mm for a 45-55 mm mouth).
MOUTH_BOX_HALF_WIDTH = 1.0
MOUTH_BOX_BELOW_CHIN = 0.35
#: Time step of :func:`speech_sheet`'s search for a viseme's peak (PocketSphinx's 10 ms frames).
SHEET_PEAK_STEP_S = 0.01


def mouth_fit(glb: dict, R: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """Points (mesh coordinates) that frame the mouth and lower face: nose tip to below the chin,
    :data:`MOUTH_BOX_HALF_WIDTH` mouth widths either side of the mouth's middle.

    From the named landmarks of the file's extras (``mouth_L``, ``mouth_R``, ``nose_tip``, ``chin``);
    a rig without them is framed on its face (:func:`face_fit`).

    Returns
    -------
    (8, 3) float or (k, 3) float, str
        The box corners and ``"mouth"``, or :func:`face_fit`'s points and source.

    Examples
    --------
    >>> import facebones, tempfile, pathlib
    >>> from facebones.api import DEMO_MESH
    >>> from facebones.gltf_read import read_for_render
    >>> path = facebones.rig(DEMO_MESH, bones=12, runs=2).save(pathlib.Path(tempfile.mkdtemp()) / "r.glb")
    >>> P, source = mouth_fit(read_for_render(path))
    >>> P.shape, source
    ((8, 3), 'mouth')
    """
    R = _head_frame(glb, R)
    M = np.eye(3) if R is None else _check_frame(R)
    meta = (glb.get("extras") or {}).get("facebones") or {}
    pts = ((meta.get("landmarks") or {}).get("points")) or {}
    need = ("mouth_L", "mouth_R", "nose_tip", "chin")
    if any(pts.get(k) is None for k in need):
        return face_fit(glb, R)
    L, Rm, nose, chin = (np.asarray(pts[k], dtype=np.float64) @ M.T for k in need)
    width = float(abs(L[0] - Rm[0]))
    if not width > 0:
        return face_fit(glb, R)
    mid = 0.5 * (L + Rm)
    x0, x1 = mid[0] - MOUTH_BOX_HALF_WIDTH * width, mid[0] + MOUTH_BOX_HALF_WIDTH * width
    y0, y1 = min(chin[1], mid[1]) - MOUTH_BOX_BELOW_CHIN * width, max(nose[1], mid[1])
    z0, z1 = mid[2] - width, max(nose[2], mid[2])
    box = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    return box @ M, "mouth"


def speech_sheet(
    glb: dict,
    clip: str,
    phones: Sequence,
    cell: tuple[int, int] = (200, 220),
    R: np.ndarray | None = None,
    ssaa: int = 2,
    *,
    columns: int = 8,
    view: str | float = "front",
    at: str = "peak",
) -> tuple[Image.Image, list[dict]]:
    """A contact sheet of a spoken line: the clip at each phone, labelled with the word and the
    phone, framed on the mouth (:func:`mouth_fit`).

    Parameters
    ----------
    glb : dict
        A rig from :func:`facebones.gltf_read.read_glb` with the speech clip.
    clip : str
        The clip (``facebones speak``'s, default name ``speech``).
    phones : sequence of facebones.speech.Phone
        Its timed phones (:func:`facebones.lipsync.clip_phones`); silences get no cell.
    cell : (int, int)
        One cell in pixels: a label band (the word; the phone, its Oculus visemes and time), then
        the render.
    R : (3, 3), optional
        Head frame, as in :func:`contact_sheet`.
    ssaa : int
        Supersampling of each cell.
    columns : int
        Cells per row.
    view : str or float
        The camera's view (front by default: the lips' shapes read best from the front).
    at : {"peak", "centre"}
        Each cell's time: where, within the phone, its (first) viseme's weight is highest — the
        shape at its fullest once its neighbours' blending is counted, weights from the stored phones
        by :func:`facebones.speech.timeline.blend`, 10 ms steps, the one closest to the phone's
        middle among equal highs — or the phone's middle.

    Returns
    -------
    PIL.Image.Image, list of dict
        The sheet (``columns`` cells wide), and one ``{"phone", "word", "time", "visemes", "box"}``
        per cell in order (``box`` the cell's pixel rectangle ``(x0, y0, x1, y1)``).

    Raises
    ------
    FacebonesError
        The clip is missing, or no phone is spoken.

    Examples
    --------
    >>> import facebones, tempfile, pathlib
    >>> from facebones.api import DEMO_MESH
    >>> from facebones.gltf_read import read_for_render
    >>> from facebones.lipsync import clip_phones
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = facebones.rig(DEMO_MESH, bones=12, runs=2, visemes=True).save(d / "rig.glb")
    >>> _ = facebones.speak(d / "rig.glb", text="map", out=d / "s.glb")
    >>> img, cells = speech_sheet(read_for_render(d / "s.glb"), "speech", clip_phones(d / "s.glb", "speech"))
    >>> [(c["phone"], c["visemes"]) for c in cells], img.size
    ([('M', 'PP'), ('AE', 'aa'), ('P', 'PP')], (600, 220))
    """
    from facebones.speech.timeline import PHONE_VISEMES, VISEMES, blend

    if at not in ("peak", "centre"):
        raise FacebonesError(f"at must be 'peak' or 'centre', got {at!r}")
    _get_clip(glb, clip)
    spoken = [p for p in phones if p.phone != "SIL"]
    if not spoken:
        raise FacebonesError(f"clip {clip!r}: no spoken phone to show (the clip is silence)")
    times = [float(p.centre) for p in spoken]
    if at == "peak":
        for i, p in enumerate(spoken):
            targets = PHONE_VISEMES.get(p.phone, ())
            if not targets:
                continue
            ts = np.append(np.arange(p.start, p.end, SHEET_PEAK_STEP_S), p.centre)
            w = blend(phones, ts)[0][:, VISEMES.index(f"viseme_{targets[0]}")]
            best = np.flatnonzero(w >= w.max() - 1e-9)
            times[i] = float(ts[best[np.argmin(np.abs(ts[best] - p.centre))]])
    cw, ch = _check_size(cell, "cell")
    ncol = max(1, min(int(columns), len(spoken)))
    nrow = -(-len(spoken) // ncol)
    fs, ss = max(10, ch // 12), max(9, ch // 18)
    band = fs + ss + 10
    rh = ch - band
    if rh < 8:
        raise FacebonesError(f"cell {cw}x{ch} is too small for labels")
    R = _head_frame(glb, R)
    fit, _ = mouth_fit(glb, R)
    cam = make_camera(fit, view, (cw, rh), R, margin=0.0)
    sheet = Image.new("RGB", (cw * ncol, ch * nrow), BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    font, small = _font(fs), _font(ss)
    cells = []
    for i, p in enumerate(spoken):
        x0, y0 = (i % ncol) * cw, (i // ncol) * ch
        t = times[i]
        img = render_view(pose_at(glb, clip, t), glb["parts"], camera=cam, ssaa=ssaa)
        sheet.paste(Image.fromarray(img), (x0, y0 + band))
        vis = "+".join(PHONE_VISEMES.get(p.phone, ())) or "-"
        draw.text((x0 + 6, y0 + 3), p.word or "?", fill=(20, 20, 20), font=font)
        draw.text((x0 + 6, y0 + fs + 6), f"{p.phone}  {vis}  {t:.2f}s", fill=(90, 90, 90), font=small)
        cells.append(
            {"phone": p.phone, "word": p.word, "time": t, "visemes": vis, "box": (x0, y0, x0 + cw, y0 + ch)}
        )
    for i in range(1, ncol):
        draw.line([(i * cw, 0), (i * cw, sheet.height)], fill=(210, 210, 210))
    for j in range(1, nrow):
        draw.line([(0, j * ch), (sheet.width, j * ch)], fill=(210, 210, 210))
    return sheet, cells


def _character_frames(glb, clip, c, ts, F_all, view, size, R, ssaa) -> list[np.ndarray]:
    """:func:`animation_frames` of a character: a face clip framed on the head region at rest, any
    other clip on the whole figure over every frame of the clip (so a dance stays in the picture)."""
    poses = [pose_at(glb, clip, t) for t in ts]
    used = np.unique(F_all) if len(F_all) else np.arange(len(glb["V"]))
    head = np.asarray(glb.get("head_vertices", []), dtype=np.int64)
    if c.get("face") and len(head):
        fit = np.asarray(glb["V"], dtype=np.float64)[np.intersect1d(head, used)]
    else:
        fit = np.vstack([P[used] for P in poses])
    cam = make_camera(fit, view, size, R, margin=0.1)
    return [render_view(P, glb["parts"], camera=cam, ssaa=ssaa) for P in poses]


def turntable_frames(
    glb: dict,
    fps: float = 15,
    size: tuple[int, int] = (320, 320),
    R: np.ndarray | None = None,
    ssaa: int = 1,
    duration: float = 3.0,
) -> list[np.ndarray]:
    """The rest pose turning from the front to the right side and back (a rig without clips).

    One camera scale for every frame (the smallest that fits each azimuth), so the head does not
    pulse; ``round(duration * fps) + 1`` frames over ``duration`` seconds, the azimuth easing
    0 → -90 → 0 degrees (``-45 * (1 - cos(2 pi t / duration))``).

    Raises
    ------
    FacebonesError
        If ``fps`` is not in (0, 120].
    """
    if not (np.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise FacebonesError(f"fps must be in (0, {MAX_FPS:g}], got {fps!r}")
    R = _head_frame(glb, R)
    rest = np.asarray(glb["V"], dtype=np.float64)
    F_all, _ = _faces_and_colours(glb["parts"], len(rest))
    fit = rest[np.unique(F_all)] if len(F_all) else rest
    count = int(round(duration * fps)) + 1
    u = np.arange(count) / max(count - 1, 1)
    azimuths = VIEWS["side"] * 0.5 * (1 - np.cos(2 * np.pi * u))
    cams = [make_camera(fit, float(a), size, R, margin=0.1) for a in azimuths]
    scale = min(c.scale for c in cams)
    return [
        render_view(rest, glb["parts"], camera=Camera(c.basis, c.centre, scale, c.size), ssaa=ssaa)
        for c in cams
    ]


def _as_pil(image) -> Image.Image:
    if isinstance(image, Image.Image):
        return image.convert("RGB")
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.dtype != np.uint8:
        raise FacebonesError(
            f"an image must be an (H, W, 3) uint8 array or a PIL image, got {a.dtype} {a.shape}"
        )
    return Image.fromarray(a[..., :3])


#: Highest animation frame rate written (a GIF's frames last whole 10 ms steps; players slow down
#: below 20 ms, so a GIF plays at most 50 fps whatever is asked).
MAX_FPS = 120.0


def _gif_duration(fps: float) -> int:
    """Frame duration in ms for a GIF: GIF counts in 10 ms steps and players slow down below 20 ms."""
    return int(max(2, round(100 / fps)) * 10)


def save_animation(frames: Sequence, path: str | os.PathLike, fps: float = 15) -> int:
    """Write frames as an animated GIF (``.gif``) or an H.264 MP4 (``.mp4``), atomically.

    GIF uses Pillow: an adaptive palette per frame, looping forever, each frame lasting
    ``1000 / fps`` ms rounded to GIF's 10 ms steps (15 fps → 70 ms). Pillow stores a run of
    identical consecutive frames (a held pose) once with the summed duration, so a reader may
    count fewer frames than given while the playback time is unchanged. MP4 (H.264,
    yuv420p; odd sizes padded by one pixel) needs the optional ``imageio-ffmpeg`` package,
    which bundles an ffmpeg binary.

    Returns
    -------
    int
        The number of frames the file stores (for a GIF, after Pillow merged held poses).

    Raises
    ------
    FacebonesError
        For an empty frame list, an unknown extension, or MP4 without imageio-ffmpeg.
    """
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".gif", ".mp4"):
        raise FacebonesError(
            f"{p}: animations are written as .gif or .mp4, got {p.suffix or 'no extension'!r}"
        )
    if not (np.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise FacebonesError(f"fps must be in (0, {MAX_FPS:g}], got {fps!r}")
    ims = [_as_pil(f) for f in frames]
    if not ims:
        raise FacebonesError(f"{p}: no frames to write")
    if any(im.size != ims[0].size for im in ims):
        raise FacebonesError(f"{p}: all frames must have the same size")
    if ext == ".gif":
        buf = io.BytesIO()
        ims[0].save(
            buf,
            format="GIF",
            save_all=True,
            append_images=ims[1:],
            duration=_gif_duration(fps),
            loop=0,
        )
        write_bytes(p, buf.getvalue())
        buf.seek(0)
        with Image.open(buf) as stored:
            return int(stored.n_frames)
    try:
        import imageio_ffmpeg
    except ImportError:
        raise FacebonesError(
            f"{p}: writing MP4 needs imageio-ffmpeg, an optional extra: pip install 'facebones[video]'"
            " (or write a .gif instead)"
        ) from None
    W, H = ims[0].size
    We, He = W + W % 2, H + H % 2  # yuv420p needs even sizes
    with atomic_path(p) as tmp:
        writer = imageio_ffmpeg.write_frames(
            tmp,
            (We, He),
            fps=float(fps),
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            macro_block_size=1,
            output_params=["-f", "mp4"],
        )
        writer.send(None)
        try:
            for im in ims:
                if (We, He) != (W, H):
                    canvas = Image.new("RGB", (We, He), BACKGROUND)
                    canvas.paste(im, (0, 0))
                    im = canvas
                writer.send(np.ascontiguousarray(np.asarray(im)).tobytes())
        finally:
            writer.close()
    return len(ims)


# ----------------------------------------------------------------------------- bones


_PALETTE = np.array(
    [
        (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
        (140, 86, 75), (227, 119, 194), (188, 189, 34), (23, 190, 207), (174, 199, 232),
        (255, 187, 120), (152, 223, 138), (255, 152, 150), (197, 176, 213), (196, 156, 148),
        (247, 182, 210), (219, 219, 141), (158, 218, 229), (57, 59, 121), (99, 121, 57),
    ],
    dtype=np.float64,
) / 255.0  # fmt: skip


def group_colours(groups: np.ndarray) -> np.ndarray:
    """Distinct RGB (0..1) per group value: a 20-colour palette, then golden-angle hues; −1 grey.

    Parameters
    ----------
    groups : (n,) int

    Returns
    -------
    (n, 3) float
    """
    g = np.asarray(groups)
    if g.ndim != 1 or not np.issubdtype(g.dtype, np.integer):
        raise FacebonesError(f"groups must be a 1-D integer array, got {g.dtype} {g.shape}")
    out = np.broadcast_to(np.asarray(GREY), (len(g), 3)).copy()
    vals = np.unique(g[g >= 0])
    for rank, v in enumerate(vals):
        if rank < len(_PALETTE):
            col = _PALETTE[rank]
        else:
            h = (rank * 0.618033988749895) % 1.0
            col = np.asarray(_hsv(h, 0.55 + 0.35 * (rank % 2), 0.85 - 0.2 * (rank % 3 == 0)))
        out[g == v] = col
    return out


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    i = int(h * 6) % 6
    f = h * 6 - int(h * 6)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


def _boxes_overlap(a, b, pad: float = 1.0) -> bool:
    return a[0] < b[2] + pad and b[0] < a[2] + pad and a[1] < b[3] + pad and b[1] < a[3] + pad


def _place_labels(draw, font, anchors, texts, r: float, bounds, taken=()) -> list[tuple]:
    """Boxes for labels beside their anchor points, none overlapping another or a box of ``taken``,
    inside ``bounds`` ``(x0, y0, x1, y1)``: the first free spot right or left of the anchor, then
    one, two, ... label heights above or below that (labels of joints on one pivot stack; names
    with ``upper`` go above, ``lower`` below).

    Returns a list of ``((x0, y0, x1, y1), (left, top))``: the box and the text's bbox offset
    (draw the text at ``(x0 - left, y0 - top)``)."""
    placed = list(taken)
    out = []
    for (x, y), text in zip(anchors, texts, strict=True):
        left, top, right, bottom = draw.textbbox((0, 0), text, font=font, stroke_width=2)
        w, h = right - left, bottom - top
        a = 1.4 * r + 3
        best, best_cost = None, math.inf
        # an upper lid's label goes above its pivot, a lower lid's below: stacked in that order
        prefer = -1 if "upper" in text else 1 if "lower" in text else 0
        for ring in range(int(prefer != 0), 10):
            step = ring * (h + 2)
            ups = (y - h / 2 - step, y - h / 2 + step) if ring else (y - h / 2,)
            spots = [(x0, y0) for y0 in (ups[::-1] if prefer > 0 else ups) for x0 in (x + a, x - a - w)]
            for x0, y0 in spots:
                x0 = min(max(x0, bounds[0]), bounds[2] - w)
                y0 = min(max(y0, bounds[1]), bounds[3] - h)
                box = (x0, y0, x0 + w, y0 + h)
                cost = sum(_boxes_overlap(box, q) for q in placed)
                if cost < best_cost:
                    best, best_cost = box, cost
            if best_cost == 0:
                break
        placed.append(best)
        out.append((tuple(float(v) for v in best), (left, top)))
    return out


def bones_figure(
    V: np.ndarray,
    F,
    groups: np.ndarray,
    joint_positions: np.ndarray,
    joint_parents: np.ndarray,
    joint_names: Sequence[str],
    R: np.ndarray | None = None,
    size: tuple[int, int] = (420, 420),
    views: Sequence[str | float] = ("front", "side"),
    ssaa: int = 2,
    *,
    title: str | None = None,
    return_layout: bool = False,
):
    """The head coloured by vertex group, with its skeleton drawn on top; one panel per view.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (mesh coordinates).
    F : array or sequence
        Triangles, in any form :func:`render_view` accepts (part colours are replaced).
    groups : (n,) int
        Group per vertex (e.g. ``Rig.facial_group``); each value gets a distinct colour,
        ``-1`` is grey.
    joint_positions : (b, 3) float
        Global rest joint positions in mesh coordinates.
    joint_parents : (b,) int
        Parent per joint, ``-1`` for roots; a bone is drawn from each joint to its parent.
    joint_names : sequence of str
        Joint names; the non-facial joints (names not starting with ``face_``) are labelled.
        Labels never overlap: joints sharing a pivot (``eye_L``, ``lid_upper_L``, ``lid_lower_L``)
        get their labels stacked beside it, with a leader line when a label sits away from its joint.
    R : (3, 3), optional
        Head frame as in :func:`render_view`.
    size : (int, int)
        Size of one panel.
    views : sequence
        Panels, left to right.
    ssaa : int
        Supersampling of the mesh render.
    title : str, optional
        Written centred in a white band across the top of the figure (the panels keep their size;
        the renders fit below the band).
    return_layout : bool
        Also return where the text went.

    Returns
    -------
    (H, len(views) * W, 3) uint8
        Bones are drawn over the mesh whatever their depth, so joints inside the head show.
    dict, with ``return_layout``
        ``{"labels": [(panel, name, (x0, y0, x1, y1)), ...], "title": title or None,
        "title_box": (x0, y0, x1, y1) or None}`` in figure pixels.
    """
    V = np.asarray(V, dtype=np.float64)
    g = np.asarray(groups)
    if g.shape != (len(V),):
        raise FacebonesError(f"groups must have one entry per vertex ({len(V)}), got shape {g.shape}")
    P = np.asarray(joint_positions, dtype=np.float64)
    par = np.asarray(joint_parents, dtype=np.int64)
    names = list(joint_names)
    if P.ndim != 2 or P.shape[1] != 3 or par.shape != (len(P),) or len(names) != len(P):
        raise FacebonesError(
            f"joint_positions (b, 3), joint_parents (b,) and joint_names (b) must agree, got "
            f"{P.shape}, {par.shape} and {len(names)}"
        )
    if len(par) and (par.max() >= len(P) or par.min() < -1):
        raise FacebonesError("joint_parents must be -1 or indices of other joints")
    W, H = _check_size(size)
    font = _font(max(10, H // 32))
    title_font = _font(max(12, H // 22))
    band = 0
    if title is not None:
        band = max(12, H // 22) + 12
        if H - band < 8:
            raise FacebonesError(f"panel {W}x{H} is too small for a title")
    Fa, _ = _faces_and_colours(F, len(V))
    colours = group_colours(g)
    fit = np.vstack([V[np.unique(Fa)] if len(Fa) else V, P])
    facial = np.array([nm.startswith("face_") for nm in names], bool)
    labelled = np.flatnonzero(~facial)
    fig = Image.new("RGB", (W * len(views), H), BACKGROUND)
    draw = ImageDraw.Draw(fig)
    layout: dict = {"labels": [], "title": title, "title_box": None}
    for j, view in enumerate(views):
        ox = j * W
        cam = make_camera(fit, view, (W, H - band), R)
        im = render_view(V, Fa, camera=cam, vertex_colours=colours, ssaa=ssaa)
        fig.paste(Image.fromarray(im), (ox, band))
        Q = cam.project(P)[:, :2] + [ox, band]
        r = max(2.0, W / 140)
        for i, p in enumerate(par):
            if p >= 0:
                seg = [tuple(Q[p]), tuple(Q[i])]
                draw.line(seg, fill=(255, 255, 255), width=max(3, int(r * 1.2)))
                draw.line(seg, fill=(25, 25, 25), width=max(1, int(r * 0.5)))
        for i, (x, y) in enumerate(Q):
            rr = r if facial[i] else r * 1.4
            fill = (230, 40, 40) if facial[i] else (255, 210, 0)
            draw.ellipse([x - rr, y - rr, x + rr, y + rr], fill=fill, outline=(0, 0, 0))
        vb = draw.textbbox((ox + 6, band + 4), str(view), font=font)
        draw.text((ox + 6, band + 4), str(view), fill=(60, 60, 60), font=font)
        texts = [names[i] for i in labelled]
        boxes = _place_labels(draw, font, Q[labelled], texts, r, (ox, band, ox + W, H), taken=[vb])
        for i, text, (box, (l, t)) in zip(labelled, texts, boxes, strict=True):  # labels last: on top
            x, y = Q[i]
            cx, cy = min(max(x, box[0]), box[2]), min(max(y, box[1]), box[3])
            if math.hypot(cx - x, cy - y) > 2.4 * r + 4:
                draw.line([(x, y), (cx, cy)], fill=(40, 40, 40), width=1)
            draw.text(
                (box[0] - l, box[1] - t), text, fill=(0, 0, 0), font=font, stroke_width=2,
                stroke_fill=(255, 255, 255),
            )  # fmt: skip
            layout["labels"].append((j, text, box))
    if title is not None:
        l, t, rr, b = draw.textbbox((0, 0), title, font=title_font)
        x0, y0 = (fig.width - (rr - l)) / 2, (band - (b - t)) / 2
        draw.text((x0 - l, y0 - t), title, fill=(20, 20, 20), font=title_font)
        layout["title_box"] = (x0, y0, x0 + rr - l, y0 + b - t)
        draw.line([(0, band - 1), (fig.width, band - 1)], fill=(210, 210, 210))
    img = np.asarray(fig).copy()
    return (img, layout) if return_layout else img


# ----------------------------------------------------------------------------- files


def save_png(image, path: str | os.PathLike) -> None:
    """Write an image (``(H, W, 3)`` uint8 array or PIL image) as PNG, atomically."""
    buf = io.BytesIO()
    _as_pil(image).save(buf, format="PNG")
    write_bytes(path, buf.getvalue())
