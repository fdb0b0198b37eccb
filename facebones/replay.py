"""``facebones retarget``: replay a face capture on a rig as a bone animation clip (issue 11).

(The module is ``replay`` so that ``facebones.retarget`` stays the function.)

An edge module (it reads and writes files): the capture is read by :mod:`facebones.capture`, the
rig's ARKit poses come from its GLB extras (``facebones.arkit``, written by ``facebones rig
--arkit``), and each frame's bone transforms are the capture's weights composed in each bone's
local space (:meth:`facebones.arkit.ArkitPoses.compose`: rotation vectors and offsets summed with
the weights, so rotations stay on the sphere). The new clip is appended to the rig's GLB, whose
mesh, materials, textures, morphs and clips are kept as they are.

Head rotation columns (yaw, pitch, roll, radians) turn the head about the rig's head frame
(yaw about up, pitch about the width axis with positive looking down, as the capture's eye pitch,
roll about forward), shared between the neck and the head joint (``HEAD_SHARE``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .arkit import ARKIT_NAMES, ArkitPoses
from .constants import DEFAULT_SMOOTH
from .errors import FacebonesError
from .export import Clip

#: The head joint's share of the head rotation, the neck's the rest: the upper cervical joints
#: (occiput–C1–C2) give about half of the neck's axial rotation and of its flexion (Penning 1978).
HEAD_SHARE = 0.5


@dataclass(frozen=True)
class Retargeted:
    """What :func:`retarget` wrote: the clip and a JSON-ready summary (``report``)."""

    clip: Clip
    report: dict


def capture_clip(
    poses: ArkitPoses,
    joint_names,
    rest_local: np.ndarray,
    weights: np.ndarray,
    times: np.ndarray,
    *,
    name: str,
    head: np.ndarray | None = None,
    frame: np.ndarray | None = None,
    limits: list | None = None,
) -> Clip:
    """The bone clip that replays a weight stream.

    Parameters
    ----------
    poses : ArkitPoses
        The rig's 52 poses.
    joint_names : sequence of str, length b
    rest_local : (b, 3) float
        Rest local translations (:func:`facebones.kinematics.rest_offsets`).
    weights : (T, 52) float
        ARKit weights per frame (``ARKIT_NAMES`` order).
    times : (T,) float
        Frame times (seconds, increasing, from 0).
    name : str
        Clip name.
    head : (T, 3) float, optional
        Head yaw, pitch, roll (radians) per frame; needs ``frame``.
    frame : (3, 3) float, optional
        The rig's head frame, rows x (width), y (up), z (forward) in the rig's coordinates.
    limits : list, optional
        One entry per joint (:mod:`facebones.limits`, the joint nodes' ``extras.limits``): every
        frame is clamped to them, as :func:`facebones.expressions.pose` clamps every control mix.

    Returns
    -------
    Clip
        Joints that move in some frame (and ``neck``/``head`` with ``head``), local rotations and
        absolute local translations per frame.

    Examples
    --------
    >>> import numpy as np
    >>> rv = np.zeros((52, 2, 3)); rv[ARKIT_NAMES.index("jawOpen"), 1] = [0.3, 0, 0]
    >>> poses = ArkitPoses(ARKIT_NAMES, rv, np.zeros((52, 2, 3)))
    >>> w = np.zeros((3, 52)); w[:, ARKIT_NAMES.index("jawOpen")] = [0, 0.5, 1]
    >>> c = capture_clip(poses, ["head", "jaw"], np.zeros((2, 3)), w, np.array([0, 0.5, 1.0]), name="t")
    >>> c.joints.tolist(), Rotation.from_quat(c.rotations[:, 0]).magnitude().round(2).tolist()
    ([1], [0.0, 0.15, 0.3])
    """
    names = list(joint_names)
    rot, tr = poses.compose(weights, rest_local)  # (T, b, 4), (T, b, 3)
    moving = np.abs(poses.rotvec).sum((0, 2)) + np.abs(poses.offset).sum((0, 2)) > 0
    if head is not None and frame is not None:
        F = np.asarray(frame, float)
        turn = Rotation.from_euler("YXZ", np.asarray(head, float)[:, [0, 1, 2]])  # head frame
        rv_in = turn.as_rotvec() @ F  # a rotation vector in the rig's coordinates
        for joint, share in (("neck", 1.0 - HEAD_SHARE), ("head", HEAD_SHARE)):
            if joint in names:
                j = names.index(joint)
                rot[:, j] = (Rotation.from_rotvec(share * rv_in) * Rotation.from_quat(rot[:, j])).as_quat()
                moving[j] = True
    if limits is not None and any(e is not None for e in limits):
        from .limits import clamp

        T, b = rot.shape[:2]
        q, t = clamp(rot.reshape(-1, 4), tr.reshape(-1, 3), list(limits) * T)
        rot, tr = q.reshape(T, b, 4), t.reshape(T, b, 3)
    J = np.flatnonzero(moving)
    if not len(J):
        J = np.array([names.index("head") if "head" in names else 0])
    t = np.asarray(times, float)
    return Clip(name=name, times=t, joints=J, rotations=rot[:, J], translations=tr[:, J])


def retarget(
    rig_path: str | os.PathLike,
    capture_path: str | os.PathLike,
    out_path: str | os.PathLike,
    *,
    clip: str | None = None,
    fps: float | None = None,
    smooth: float = DEFAULT_SMOOTH,
    head: bool = True,
    force: bool = False,
) -> Retargeted:
    """Replay a capture on a rig: write ``out_path``, the rig's GLB with one more clip.

    Parameters
    ----------
    rig_path : path
        A GLB written by ``facebones rig --arkit`` (its extras hold the ARKit poses).
    capture_path : path
        Live Link Face CSV, JSON frames or a GLB with an ARKit morph-weight animation
        (:func:`facebones.capture.read_capture`).
    out_path : path
        The output ``.glb``. It may be ``rig_path`` itself, an in-place edit written atomically
        (the old file stays whole until the new one is complete); it may not be the capture.
    clip : str, optional
        Clip name (default: the capture file's stem). A name the rig already has is refused
        unless ``force``.
    fps : float, optional
        Resample the capture to this rate (default: its own frames).
    smooth : float
        Gaussian smoothing of the weights, seconds (0: none).
    head : bool
        Let the capture's head rotation turn the neck and head joints.
    force : bool
        Replace an existing clip of the same name (a built-in emotion or an earlier capture).

    Returns
    -------
    Retargeted

    Raises
    ------
    FacebonesError
        A rig without ARKit poses, an unreadable capture, a bad option value, a clip name the rig
        has (without ``force``), ``out_path`` the capture file.
    """
    from .capture import read_capture, resample
    from .capture import smooth as smooth_weights
    from .export import append_clips
    from .io import check_writable, refuse_overwrite, write_bytes

    if fps is not None and (isinstance(fps, bool) or not np.isfinite(fps) or fps <= 0):
        raise FacebonesError(f"--fps must be a positive number of frames per second, got {fps!r}")
    if isinstance(smooth, bool) or not np.isfinite(smooth) or smooth < 0:
        raise FacebonesError(f"--smooth must be a number of seconds >= 0, got {smooth!r}")
    rig_path, out_path = Path(rig_path), Path(out_path)
    if out_path.suffix.lower() != ".glb":
        raise FacebonesError(f"{out_path}: retarget writes a .glb; give an output ending in .glb")
    if not rig_path.is_file():
        raise FacebonesError(f"{rig_path}: no such file")
    refuse_overwrite({"-o": out_path}, {"RIG": rig_path, "CAPTURE": capture_path}, allow=(("-o", "RIG"),))
    check_writable(out_path)
    data, doc, meta = read_posed_rig(rig_path, "arkit", "ARKit poses")
    names, rest_local, limits = _skin_joints(doc, rig_path)
    poses = ArkitPoses.from_json(meta["arkit"], names)
    cap = read_capture(capture_path)
    if fps is not None:
        cap = resample(cap, float(fps))
    if len(cap.times) < 2:
        raise FacebonesError(f"{capture_path}: a capture needs at least 2 frames, got {len(cap.times)}")
    weights = smooth_weights(cap.weights, cap.times, float(smooth)) if smooth else cap.weights
    fr = meta.get("frame") or {}
    frame = np.array([fr["x_width"], fr["y_up"], fr["z_forward"]], float) if fr else None
    name = free_clip_name(doc, clip or Path(capture_path).stem, rig_path, force)
    use_head = head and cap.head is not None and frame is not None
    c = capture_clip(
        poses,
        names,
        rest_local,
        weights,
        cap.times,
        name=name,
        head=cap.head if use_head else None,
        frame=frame,
        limits=limits,
    )
    write_bytes(out_path, append_clips(data, [c], replace=force))
    report = {
        "clip": name,
        "frames": int(len(cap.times)),
        "duration_s": round(float(cap.times[-1]), 6),
        "fps": round(float(cap.fps), 6),
        "shapes": list(cap.present),
        "ignored": list(cap.unknown),
        "head": bool(use_head),
        "joints": [names[j] for j in c.joints],
        "missing_shapes": [n for n in ARKIT_NAMES if n not in cap.present],
    }
    return Retargeted(c, report)


def read_posed_rig(rig_path: Path, key: str, what: str) -> tuple[bytes, dict, dict]:
    """A rig GLB's bytes, JSON and ``facebones`` extras, which must hold ``key`` (the poses a replay
    composes: ``arkit`` from ``rig --arkit``, ``visemes`` from ``rig --visemes``)."""
    from .export import split_glb

    data = rig_path.read_bytes()
    try:
        doc, _ = split_glb(data)
    except FacebonesError as exc:
        raise FacebonesError(f"{rig_path}: {exc}; give a GLB written by facebones rig --{key}") from None
    meta = ((doc.get("scenes") or [{}])[0].get("extras") or {}).get("facebones") or {}
    if key not in meta:
        raise FacebonesError(
            f"{rig_path}: the rig has no {what}; rig the head again with facebones rig --{key}"
        )
    return data, doc, meta


def free_clip_name(doc: dict, name: str, rig_path, force: bool) -> str:
    """``name`` checked: not empty, and not a clip the rig has unless ``force`` (it is replaced)."""
    if not str(name).strip():
        raise FacebonesError("--clip must be a non-empty name")
    if not force and any(a.get("name") == name for a in doc.get("animations") or []):
        raise FacebonesError(
            f"--clip {name}: {rig_path} already has a clip {name!r}; choose another --clip, or --force "
            "to replace it"
        )
    return str(name)


def _skin_joints(doc: dict, where) -> tuple[list, np.ndarray, list]:
    """Joint names, rest local translations (b, 3) and limits (``extras.limits`` per joint, None
    where absent) of a GLB's skin, from its JSON alone (the rig's joints have identity rest
    rotations, so the node translations are the rest offsets)."""
    skins = doc.get("skins") or []
    if not skins:
        raise FacebonesError(f"{where}: the GLB has no skin; give a rig written by facebones rig --arkit")
    nodes = doc.get("nodes") or []
    joints = skins[0]["joints"]
    names = [nodes[j].get("name", f"joint_{i}") for i, j in enumerate(joints)]
    rest = np.array([nodes[j].get("translation", [0.0, 0.0, 0.0]) for j in joints], float)
    limits = [(nodes[j].get("extras") or {}).get("limits") for j in joints]
    return names, rest, limits
