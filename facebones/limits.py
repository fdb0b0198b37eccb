"""Joint limits: the range each bone of a face rig may move in, derived for the given head.

Every pose goes through :func:`facebones.expressions.pose`, which composes the controls and then
applies :func:`clamp` with the rig's limits (:func:`rig_limits`), so any mix of controls in [0, 1]
gives a pose inside them. The same limits are written to every output and enforced by every client:
the GLB (``extras.limits`` on each joint node), USD (custom attributes on the Skeleton prim,
:func:`usd_arrays`), Blender (Limit Rotation / Limit Location constraints, owner space local) and
the three.js viewer.

Schema (one entry per joint, in the joint's LOCAL frame: the parent joint's axes, which at rest are
the axes of the file, since every rest rotation is the identity)::

    {
      "rotation": {"min": [x, y, z], "max": [x, y, z], "unit": "rad", "order": "XYZ",
                   "cone": 0.74} | null,
      "translation": {"min": [x, y, z], "max": [x, y, z]} | null
    }

- ``rotation``: bounds of the Euler angles of the joint's local rotation. ``order`` ``"XYZ"`` is
  Blender's convention: extrinsic x, then y, then z, ``R = Rz(z) · Ry(y) · Rx(x)`` (scipy
  ``Rotation.as_euler("xyz")``; three.js ``Euler`` order ``"ZYX"``). ``cone`` (optional, radians):
  the largest angle of the rotation as a whole (the eyes: the eye-look range), applied after the
  box by shortening the rotation vector. ``null``: no rotation limit.
- ``translation``: bounds of the joint's local translation, the glTF node ``translation`` itself
  (rest offset from the parent included), in the units of the file. ``null``: no limit.
- Clamping (:func:`clamp`) is per component: Euler angles to their bounds (then the cone),
  translation components to theirs; a pose already inside is returned unchanged to the last bit.

How the limits are derived (:func:`derive`; h is the AU amplitude span, the physiognomic face height
of :func:`facebones.expressions.face_anchors`, taken as 200 mm for the anatomical distances):

- **jaw**: rotation about the hinge (the head's x axis) from 0 (teeth in occlusion) to
  ``JAW_OPEN_DEG`` = 30° opening: the maximal incisal opening of an adult is about 50 mm (normal
  40-60 mm; Okeson, *Management of Temporomandibular Disorders and Occlusion*), i.e. a turn of about
  2·asin(25 / 100) ≈ 29° of a mandible whose incisors sit ~100 mm from the condyles; the small
  lateral turn and roll of a lateral excursion (``JAW_YAW_DEG``, ``JAW_ROLL_DEG``); translation:
  protrusion up to ``JAW_PROTRUSION_MM`` (≈ 9 mm maximal protrusion), 1 mm retrusion, lateral slide
  ``JAW_LATERAL_MM`` each way (lateral excursion 8-12 mm), ``JAW_VERTICAL_MM`` up/down; widened to
  the controls' own jaw poses (+ margin), since the jaw joint is not the condyle and a fitted opening
  (ARKit ``jawOpen``) carries an offset of the joint too; the opening is never above 30°.
- **lids** (``lid_upper_*``, ``lid_lower_*``): the turn about the head's x axis through the eyeball
  centre, from the most open pose of any control (AU5's raise, the lid following an upward look) to
  the closed margin (``upper_close_deg`` / ``lower_close_deg`` of ``landmarks["lids"]``: the angle at
  which the margins meet in a blink), never past it: no margin on the closing side. A bare
  eyeball's lids (kind ``bare eyeball``: the eye itself narrows) do not turn: they slide along the
  head's y axis from the most open control to the closed line (``APERTURE_CLOSED`` of the eye's
  height left), never past it.
- **eyes**: the eye-look range of :data:`facebones.constants.EYE_LOOK_DEG` (25° up, 30° down, in and
  out) as a box, and a cone of hypot(30°, 30°) ≈ 42° (a diagonal look at full weight; the
  oculomotor range is ±45-50°).
- **neck / head**: half each of the adult cervical range of motion (flexion 50°, extension 60°,
  lateral flexion 45°, axial rotation 80° each side); no translation limit (the root places the
  character).
- **facial bones** and **brows**: translation boxes (and, where a control turns them, rotation
  boxes) from the extents of every single control at intensity 0..1: each AU of
  :data:`facebones.expressions.AUS`, each emotion and, when the rig has them, each ARKit and viseme
  pose, plus
  ``MARGIN`` of the extent per axis and ``MARGIN_FLOOR`` · h (≈ 0.4 mm) either side. A bone no control
  turns gets a zero rotation box (facial bones translate only). Mixes beyond the furthest single
  control are clamped to it: two pullers in the same direction do not add past what the strongest
  one reaches.
- **no folds**: before the boxes are taken, each control's pose is scaled down to the largest share
  of its motion (bisection to 1/128) that turns no face-mask triangle by more than 90° outside the
  fold zones, where folds are real (skin the lid bones move, and within ``CORNER_ZONE`` of the half
  mouth width of the mouth corners: ICT-FaceKit's own ``eyeBlink_L`` and ``jawOpen`` flip triangles
  only there), nor in the mouth interior (face-mask skin off the face stage's outer skin that opens
  onto the slit, :func:`fold_zone`: hidden behind the lips, its folds are seen by no one; the inner
  lip pushed through the outer one turns visible lip triangles, which stay checked). The jaw keeps
  its anatomical opening (a wide opening folds skin on real faces too).
  A control that folds nothing keeps its full reach, so on most heads no clip changes. Then each
  single AU and emotion at 1, clamped to the boxes (what its clip shows), is checked the same way,
  and while one folds, the translation boxes of the bones that move a folded triangle shrink toward
  rest by ``SHRINK`` (up to ``FOLD_ITERS`` rounds, each of which must remove folded triangles).

The anatomical ranges are Euler boxes (XYZ) in the head frame (x toward the character's left, y up,
z forward); where the head frame is not the file's axes (a tilted head) they are turned into the local
frame and bounded by their smallest Euler (or translation) box.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import FacebonesError

__all__ = [
    "derive",
    "rig_limits",
    "clamp",
    "check",
    "violations",
    "limits_list",
    "validate",
    "usd_arrays",
    "from_usd_arrays",
]

ORDER = "XYZ"  # Blender's extrinsic x-y-z; scipy "xyz"
JAW_OPEN_DEG = 30.0
JAW_YAW_DEG = 6.0  # a 10 mm lateral excursion at ~100 mm from the condyles
JAW_ROLL_DEG = 3.0
JAW_PROTRUSION_MM = 9.0
JAW_RETRUSION_MM = 1.0
JAW_LATERAL_MM = 10.0
JAW_VERTICAL_MM = 2.0
FACE_MM = 200.0  # h in millimetres (the AU fields' own convention, expressions.AU_FIELDS)
CERVICAL_DEG = {"flexion": 50.0, "extension": 60.0, "lateral": 45.0, "rotation": 80.0}
NECK_SHARE = 0.5  # the neck and the head joint take half of the cervical range each
MARGIN = 0.1
MARGIN_FLOOR = 0.002
ROT_MARGIN_FLOOR_DEG = 0.5
LOCKED = 1e-9  # a joint that turns less than this (radians) under every control gets a zero box
FOLD_CAP = True  # cap each control's reach where it starts to fold skin outside the fold zones
VISIBLE_ONLY = True  # the fold checks leave out the mouth interior (hidden skin behind the lips)
# The mouth interior opens onto the slit, whose mid-point is the corners' midpoint (the stomion): it
# comes within the lips' contact of it (~0 at rest). The nearest other hidden skin, the nostril sill,
# lies subnasale-stomion ≈ 19-22 mm above it, ≈ 0.4 of the ≈ 50 mm mouth width (Farkas, Anthropometry
# of the Head and Face, 1994): a quarter of the mouth width separates the two.
MOUTH_INTERIOR_REACH = 0.25
CORNER_ZONE = 0.35  # mouth-corner fold zone: this share of the half mouth width around each corner
FOLD_STEPS = 7  # bisection steps of a control's flip-free share (1/128)
FOLD_MAX_TRIANGLES = 15_000  # face triangles checked (a stride through a denser face; ICT has 12.6k)
FOLD_ITERS = 8
SHRINK = 0.8  # a folding bone's translation box shrinks toward rest by this factor per round


def _euler(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(np.asarray(q, float).reshape(-1, 4)).as_euler("xyz")


def _box_of_head_rotations(R: np.ndarray, lo, hi, n: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Euler box (local = input axes) of the head-frame Euler box [lo, hi] (XYZ): the same box when
    the head frame is the file's axes, else the bounds of a grid of it turned into the file's axes
    (a head-frame rotation M is Rᵀ M R in input coordinates)."""
    axes = [np.linspace(a, b, n) if b > a else np.array([a]) for a, b in zip(lo, hi, strict=True)]
    G = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if np.allclose(R, np.eye(3), atol=1e-12):
        return np.asarray(lo, float), np.asarray(hi, float)
    M = Rotation.from_euler("xyz", G).as_matrix()
    E = Rotation.from_matrix(R.T @ M @ R).as_euler("xyz")
    return E.min(0), E.max(0)


def _box_of_head_offsets(R: np.ndarray, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    C = np.stack(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij"), -1).reshape(-1, 3) @ R
    return C.min(0), C.max(0)


def _control_poses(rig):
    """Local rotations (k, b, 4) and translations (k, b, 3) of every single control at 1 (unclamped)."""
    from .units import AUS, EMOTIONS, load_recipes, pose_arrays

    recipes = load_recipes()["emotions"]
    specs = [{au: 1.0} for au in AUS]
    specs += [{au: min(float(i), 1.0) for au, i in recipes[e]["aus"].items()} for e in EMOTIONS]
    rots, trs = zip(*(pose_arrays(rig, s) for s in specs), strict=True)
    rots, trs = np.stack(rots), np.stack(trs)
    for poses in (getattr(rig, "arkit", None), getattr(rig, "visemes", None)):
        if poses is None:
            continue
        rest_rot, rest_tr = pose_arrays(rig, {})
        k, b = poses.rotvec.shape[:2]
        q = Rotation.from_rotvec(poses.rotvec.reshape(-1, 3)).as_quat().reshape(k, b, 4)
        rots = np.concatenate([rots, q])
        trs = np.concatenate([trs, rest_tr[None] + poses.offset])
    return rots, trs


def derive(rig) -> dict[str, dict]:
    """The limits of every joint of ``rig``, ``{joint name: entry}`` in joint order (module notes).

    Uses ``rig.skeleton``, ``rig.frame.R``, ``rig.joint_positions``, ``rig.landmarks`` and, when set,
    ``rig.arkit`` and ``rig.visemes`` (their poses widen the boxes); computes the pose of every single
    control once.
    """
    return _derive(rig)[0]


def _derive(rig) -> tuple[dict[str, dict], dict[str, float]]:
    """:func:`derive`'s limits and each action unit's reach (:func:`unit_reach`)."""
    from .constants import EYE_LOOK_DEG
    from .kinematics import rest_offsets
    from .units import AUS, aperture_travel, face_anchors

    sk = rig.skeleton
    names = list(sk.names)
    R = np.asarray(rig.frame.R, float)
    rest = rest_offsets(rig.joint_positions, sk.parents)
    try:
        h = float(face_anchors(rig)[1])
    except (KeyError, TypeError, ValueError):
        h = float(getattr(rig.frame, "size", 1.0)) * 0.5
    mm = h / FACE_MM
    rots, trs = _control_poses(rig)
    raw_rots, raw_trs = rots, trs
    scale = np.ones(len(rots))
    if FOLD_CAP:
        scale = _fold_scales(rig, rots, trs, rest)
        rots, trs = _scaled(rots, trs, rest, scale)
    E = _euler(rots).reshape(rots.shape[0], rots.shape[1], 3)
    E_lo = np.minimum(E.min(0), 0.0)
    E_hi = np.maximum(E.max(0), 0.0)
    T_lo = np.minimum(trs.min(0), rest)
    T_hi = np.maximum(trs.max(0), rest)
    # head-frame x angle of each joint under each control (lids and jaw turn about it)
    pitch = Rotation.from_quat(rots.reshape(-1, 4)).as_rotvec().reshape(E.shape) @ R[0]
    lids = rig.landmarks.get("lids") or {}
    out: dict[str, dict] = {}
    for j, name in enumerate(names):
        rot: dict | None
        tr: dict | None
        if name in ("neck", "head"):
            c = {k: NECK_SHARE * np.radians(v) for k, v in CERVICAL_DEG.items()}
            lo, hi = _box_of_head_rotations(
                R,
                [-c["extension"], -c["rotation"], -c["lateral"]],
                [c["flexion"], c["rotation"], c["lateral"]],
            )
            rot, tr = _rot(lo, hi), None
        elif name == "jaw":
            yaw, roll = np.radians(JAW_YAW_DEG), np.radians(JAW_ROLL_DEG)
            lo, hi = _box_of_head_rotations(R, [0.0, -yaw, -roll], [np.radians(JAW_OPEN_DEG), yaw, roll])
            dlo = [-JAW_LATERAL_MM * mm, -JAW_VERTICAL_MM * mm, -JAW_RETRUSION_MM * mm]
            dhi = [JAW_LATERAL_MM * mm, JAW_VERTICAL_MM * mm, JAW_PROTRUSION_MM * mm]
            tlo, thi = _box_of_head_offsets(R, dlo, dhi)
            # the controls' own jaw poses (an ARKit jawOpen fitted about the joint, which is not the
            # condyle, carries an offset too) widen the boxes; the opening stays capped at 30°
            m = MARGIN * (T_hi[j] - T_lo[j]) + MARGIN_FLOOR * h
            tlo, thi = np.minimum(rest[j] + tlo, T_lo[j] - m), np.maximum(rest[j] + thi, T_hi[j] + m)
            lo, hi = np.minimum(lo, E_lo[j]), np.minimum(np.maximum(hi, E_hi[j]), hi.max())
            rot, tr = _rot(lo, hi), _tr(tlo, thi)
        elif name.startswith("lid_") and "aperture_top" in lids.get(name[-1], {}):
            # a bare eyeball's lid: a slide along the head's y axis, from the most open control to
            # the closed line exactly (never past it: the halves would cross)
            half = aperture_travel(lids[name[-1]])
            s = (trs[:, j] - rest[j]) @ R[1]
            if name.startswith("lid_upper"):
                a, b = -half, max(0.0, s.max())
                b += MARGIN * (b - a)
            else:
                a, b = min(0.0, s.min()), half
                a -= MARGIN * (b - a)
            ends = rest[j] + np.outer([a, b], R[1])
            rot, tr = _rot(np.zeros(3), np.zeros(3)), _tr(ends.min(0), ends.max(0))
        elif name.startswith("lid_") and name[-1] in lids:
            kind = "upper" if name.startswith("lid_upper") else "lower"
            close = float(np.radians(lids[name[-1]][f"{kind}_close_deg"]))
            p = pitch[:, j]
            if close >= 0:  # closes by a positive turn: open side from the controls, closed margin exactly
                a, b = min(0.0, p.min()), close
                a -= MARGIN * (b - a)
            else:
                a, b = close, max(0.0, p.max())
                b += MARGIN * (b - a)
            lo, hi = _box_of_head_rotations(R, [a, 0.0, 0.0], [b, 0.0, 0.0], n=9)
            rot, tr = _rot(lo, hi), _tr(rest[j], rest[j])
        elif name.startswith("eye_"):
            up, down = np.radians(EYE_LOOK_DEG["Up"]), np.radians(EYE_LOOK_DEG["Down"])
            side = np.radians(max(EYE_LOOK_DEG["In"], EYE_LOOK_DEG["Out"]))
            lo, hi = _box_of_head_rotations(R, [-up, -side, 0.0], [down, side, 0.0], n=7)
            lo, hi = np.minimum(lo, E_lo[j]), np.maximum(hi, E_hi[j])
            cone = float(np.hypot(max(up, down), side))
            rot, tr = _rot(lo, hi, cone=cone), _tr(rest[j], rest[j])
        else:
            if max(np.abs(E_lo[j]).max(), np.abs(E_hi[j]).max()) < LOCKED:
                rot = _rot(np.zeros(3), np.zeros(3))
            else:
                m = MARGIN * (E_hi[j] - E_lo[j]) + np.radians(ROT_MARGIN_FLOOR_DEG)
                rot = _rot(E_lo[j] - m, E_hi[j] + m)
            m = MARGIN * (T_hi[j] - T_lo[j]) + MARGIN_FLOOR * h
            tr = _tr(T_lo[j] - m, T_hi[j] + m)
        out[name] = {"rotation": rot, "translation": tr}
    if FOLD_CAP:
        from .units import AUS, EMOTIONS

        k = len(AUS) + len(EMOTIONS)  # the single controls the shipped clips are made of
        _shrink_for_folds(rig, out, names, rest, raw_rots[:k], raw_trs[:k])
    return out, {au: float(sc) for au, sc in zip(AUS, scale[: len(AUS)], strict=True)}


def _fold_check(rig):
    """(rows, triangles over rows, rest positions, rest normals) of the face-mask triangles outside
    the fold zones (once per rig: both fold searches use it)."""
    cached = rig.__dict__.get("_fold_check")
    if cached is None:
        cached = rig.__dict__["_fold_check"] = _fold_rows(rig)
    return cached


def _fold_rows(rig):
    F, zone = fold_zone(rig)
    F = F[~zone]
    if len(F) > FOLD_MAX_TRIANGLES:
        F = F[:: -(-len(F) // FOLD_MAX_TRIANGLES)]
    rows, Fi = np.unique(F, return_inverse=True)
    Fi = Fi.reshape(F.shape)
    V0 = np.asarray(rig.V, float)[rows]
    return rows, Fi, V0, np.cross(V0[Fi[:, 1]] - V0[Fi[:, 0]], V0[Fi[:, 2]] - V0[Fi[:, 0]])


def _shrink_for_folds(rig, out: dict, names: list, rest: np.ndarray, rots, trs) -> None:
    """A single control at 1, clamped to the boxes (what its clip shows), can still fold the skin
    when another control widened a bone's box (AU10 inside the box disgust opened). While one does
    (up to ``FOLD_ITERS`` rounds), the translation boxes of the facial and brow bones that move a
    folded triangle (weight > 0.1) shrink toward rest by ``SHRINK``, as long as each round removes
    folded triangles (a round that does not is undone, and the search stops). In place."""
    from .units import pose_displacement

    rows, Fi, V0, n0 = _fold_check(rig)
    if not len(Fi):
        return
    movable = np.array(
        [n.startswith(("face_", "brow_")) and out[n]["translation"] is not None for n in names]
    )
    J, W = np.asarray(rig.joints)[rows], np.asarray(rig.weights)[rows]

    def folds() -> np.ndarray:
        lim = [out[n] for n in names]
        folded = np.zeros(len(Fi), bool)
        for rot, tr in zip(rots, trs, strict=True):
            q, t = clamp(rot, tr, lim)
            V = V0 + pose_displacement(rig, q, t, rows)
            n1 = np.cross(V[Fi[:, 1]] - V[Fi[:, 0]], V[Fi[:, 2]] - V[Fi[:, 0]])
            folded |= np.einsum("ij,ij->i", n0, n1) < 0
        return folded

    folded = folds()
    for _ in range(FOLD_ITERS):
        if not folded.any():
            return
        v = np.unique(Fi[folded])
        bones = np.unique(J[v][W[v] > 0.1])
        bones = bones[movable[bones]]
        if not len(bones):
            return
        saved = {j: dict(out[names[j]]["translation"]) for j in bones}
        for j in bones:
            box = out[names[j]]["translation"]
            box["min"] = [float(r + SHRINK * (x - r)) for x, r in zip(box["min"], rest[j], strict=True)]
            box["max"] = [float(r + SHRINK * (x - r)) for x, r in zip(box["max"], rest[j], strict=True)]
        now = folds()
        if now.sum() >= folded.sum():  # shrinking these bones does not help: the fold comes from elsewhere
            for j, box in saved.items():
                out[names[j]]["translation"] = box
            return
        folded = now


#: The lips cross when the upper lip's mid-line comes below the lower lip's by more than this share
#: of the face height h (≈ 0.4 mm on an adult; a mesh's lips meet to about that at rest).
LIP_CROSS_TOL = 0.002


def lips_cross(rig, V: np.ndarray) -> bool:
    """Do the lips cross in the posed vertices ``V`` (n, 3): the gap between them at the mid-line
    (:func:`facebones.lips.lip_gap`'s measure on :func:`facebones.lips.lip_midline`'s rows)
    below 0, or below what it was at rest when that is less, by more than ``LIP_CROSS_TOL`` · h?
    False without lips."""
    line = _lip_line(rig)
    if not len(line.upper) or not len(line.lower) or line.width <= 0:
        return False
    rows = np.concatenate([line.upper, line.lower])
    return _lips_cross_at(rig, line, np.asarray(V, float)[rows] - np.asarray(rig.V, float)[rows])


def _lips_cross_at(rig, line, D: np.ndarray) -> bool:
    """:func:`lips_cross` from the displacement D (r, 3) of the line's upper then lower rows."""
    from .lips import lip_gap
    from .units import face_anchors

    h = float(face_anchors(rig)[1])
    # the gap itself (the rest gap is the line's), not less the rest gap as lip_gap gives it on
    # bridged lips (one surface): a bridged mouth whose mid-line rows stand apart at rest
    # (SuzanneHi's, 18 % of the width) closes without crossing
    rest = float(line.rest)
    gap = lip_gap(rig, D, line) + (rest if line.bridged else 0.0)
    return bool(gap < min(rest, 0.0) - LIP_CROSS_TOL * h / line.width)


def _lip_line(rig):
    """:func:`facebones.lips.lip_midline` once per rig."""
    from .lips import lip_midline

    line = rig.__dict__.get("_lip_line")
    if line is None:
        line = rig.__dict__["_lip_line"] = lip_midline(rig)
    return line


def unfold(rig, rot: np.ndarray, tr: np.ndarray, limits=None) -> tuple[np.ndarray, np.ndarray]:
    """A pose (local rotations (b, 4) xyzw, translations (b, 3)) brought back toward rest, by the
    largest share s in [0, 1] of its motion (bisection, ``FOLD_STEPS``) that turns no face-mask
    triangle outside the fold zones over (:func:`fold_zone`) and does not cross the lips
    (:func:`lips_cross`); the pose itself, bit for bit, when it does neither. With ``limits``
    (:func:`clamp`'s), every share tried is clamped to them (a shortened rotation vector can leave
    an Euler box by a hair).

    The fold cap holds each single control (:func:`unit_reach`); a mix of controls that are each
    fold-free can still turn skin between the bones they move (a smile with the jaw dropped on a
    coarse lip), which no joint box can see. Python's poses (:func:`facebones.expressions.pose`:
    clips, ``Rig.pose``) pass through here; engines clamp to the boxes only.

    Examples
    --------
    >>> import facebones
    >>> from facebones.limits import unfold
    >>> r = facebones.rig("head.obj")  # doctest: +SKIP
    >>> rot, tr = unfold(r, *r.pose(aus={"12": 1.0, "26": 1.0}))  # doctest: +SKIP
    """
    from .kinematics import rest_offsets
    from .units import pose_displacement

    src = rig.__dict__.get("_solved_on", rig)
    if not FOLD_CAP or not hasattr(src, "parts"):
        return rot, tr
    rows, Fi, V0, n0 = _fold_check(src)
    line = _lip_line(src)
    lips = len(line.upper) and len(line.lower) and line.width > 0
    lip = np.concatenate([line.upper, line.lower]) if lips else rows[:0]
    if not len(Fi) and not len(lip):
        return rot, tr
    every = np.union1d(rows, lip)
    at_rows, at_lip = np.searchsorted(every, rows), np.searchsorted(every, lip)

    def folds(q, t) -> bool:
        D = pose_displacement(src, q, t, every)
        V = V0 + D[at_rows]
        n1 = np.cross(V[Fi[:, 1]] - V[Fi[:, 0]], V[Fi[:, 2]] - V[Fi[:, 0]])
        if len(Fi) and (np.einsum("ij,ij->i", n0, n1) < 0).any():
            return True
        return bool(len(lip)) and _lips_cross_at(src, line, D[at_lip])

    if not folds(rot, tr):
        return rot, tr
    rest = rest_offsets(src.joint_positions, src.skeleton.parents)

    def at(sc: float) -> tuple[np.ndarray, np.ndarray]:
        q, t = (x[0] for x in _scaled(rot[None], tr[None], rest, np.array([sc])))
        return (q, t) if limits is None else clamp(q, t, limits)

    a, b = 0.0, 1.0
    for _ in range(FOLD_STEPS):
        m = 0.5 * (a + b)
        a, b = (m, b) if not folds(*at(m)) else (a, m)
    return tuple(at(a))


def _scaled(rots, trs, rest, scale):
    """Control poses with their motion from rest scaled by ``scale`` (k,): rotation vectors and
    offsets."""
    k, b = rots.shape[:2]
    rv = Rotation.from_quat(rots.reshape(-1, 4)).as_rotvec().reshape(k, b, 3) * scale[:, None, None]
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(k, b, 4)
    return q, rest[None] + scale[:, None, None] * (trs - rest[None])


def visible_skin(rig) -> np.ndarray | None:
    """Per rig vertex (n,) bool: on the face stage's outer skin (``Rig.outer_skin``: the face mask
    seen from the front, :func:`facebones.face.landmarks.outer_skin`), i.e. not mouth or eye-socket
    interior. None when the rig does not carry it (a rig read back from a file).

    Examples
    --------
    >>> import facebones
    >>> from facebones.limits import visible_skin
    >>> r = facebones.rig("suzanneHi.obj")  # doctest: +SKIP
    >>> vis = visible_skin(r)  # (n,) bool, None for a rig without its face stage  # doctest: +SKIP
    """
    vis = getattr(rig, "outer_skin", None)
    return None if vis is None or len(vis) != len(rig.V) else np.asarray(vis, bool)


def fold_zone(
    rig, corner: float = CORNER_ZONE, interior: bool | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Skin triangles (m, 3) of the face mask and whether each lies in a fold zone, where folds are
    real: touching skin the lid bones move (weight > 0.05), or within ``corner`` (default
    ``CORNER_ZONE``) of the half mouth width of a mouth-corner landmark.

    With ``interior`` (default ``VISIBLE_ONLY``), the mouth interior counts as a fold zone too
    (:func:`_mouth_interior`): skin
    welded to the face that is not on the outer skin (:func:`visible_skin`) and opens onto the mouth
    slit. It lies behind the closed lips, so it turning over is no artefact anyone sees. What would
    be one, the inner lip pushed out through the outer lip, turns the visible triangles of the lip it
    goes through, and those stay checked (a triangle with a corner on the outer skin, the lip's inner
    rim, is not interior)."""
    skin = np.asarray(rig.facial_group) >= 0
    F = np.concatenate([np.asarray(F, np.int64).reshape(-1, 3) for _, F in rig.parts])
    F = F[skin[F].all(1)]
    names = list(rig.skeleton.names)
    lid_j = [j for j, n in enumerate(names) if n.startswith("lid_")]
    zone_v = np.zeros(len(rig.V), bool)
    if lid_j:
        lid_w = (np.isin(rig.joints, lid_j) * rig.weights).sum(1)
        zone_v |= lid_w > 0.05
    pts = rig.landmarks.get("points") or {}
    ml, mr = pts.get("mouth_L"), pts.get("mouth_R")
    if ml is not None and mr is not None:
        ml, mr = np.asarray(ml, float), np.asarray(mr, float)
        r = corner * 0.5 * np.linalg.norm(ml - mr)
        zone_v |= (np.linalg.norm(rig.V - ml, axis=1) < r) | (np.linalg.norm(rig.V - mr, axis=1) < r)
    zone = zone_v[F].any(1)
    if (VISIBLE_ONLY if interior is None else interior) and ml is not None and mr is not None:
        zone |= _mouth_interior(rig, F, 0.5 * (ml + mr), float(np.linalg.norm(ml - mr)))
    return F, zone


def _mouth_interior(rig, F: np.ndarray, centre: np.ndarray, width: float) -> np.ndarray:
    """Per triangle of ``F`` (m, 3): mouth interior, i.e. no corner on the outer skin
    (:func:`visible_skin`) and in a connected piece of such hidden triangles that comes within
    ``MOUTH_INTERIOR_REACH`` · ``width`` of ``centre`` (the mouth corners' midpoint, the stomion).
    All False when the rig does not carry the face stage's outer skin."""
    from .topology import components

    vis = visible_skin(rig)
    out = np.zeros(len(F), bool)
    if vis is None:
        return out
    hidden = ~vis[F].any(1)
    if not hidden.any():
        return out
    Fh = F[hidden]
    comp = components(len(rig.V), Fh)
    used = np.unique(Fh)
    near = np.linalg.norm(np.asarray(rig.V, float)[used] - centre, axis=1) < MOUTH_INTERIOR_REACH * width
    out[np.flatnonzero(hidden)[np.isin(comp[Fh[:, 0]], comp[used[near]])]] = True
    return out


def _fold_scales(rig, rots, trs, rest) -> np.ndarray:
    """Per control, the largest share s in [0, 1] of its motion (bisection, ``FOLD_STEPS``) that
    turns no face-mask triangle outside the fold zones (:func:`fold_zone`) by more than 90°."""
    from .units import pose_displacement

    scale = np.ones(len(rots))
    if not len(rots) or not hasattr(rig, "parts"):
        return scale
    rows, Fi, V0, n0 = _fold_check(rig)
    if not len(Fi):
        return scale

    def normals(V):
        return np.cross(V[Fi[:, 1]] - V[Fi[:, 0]], V[Fi[:, 2]] - V[Fi[:, 0]])

    def flips(k, sc):
        q, t = _scaled(rots[k : k + 1], trs[k : k + 1], rest, np.array([sc]))
        V = V0 + pose_displacement(rig, q[0], t[0], rows)
        return bool((np.einsum("ij,ij->i", n0, normals(V)) < 0).any())

    for k in range(len(rots)):
        if not flips(k, 1.0):
            continue
        a, b = 0.0, 1.0
        for _ in range(FOLD_STEPS):
            m = 0.5 * (a + b)
            a, b = (m, b) if not flips(k, m) else (a, m)
        scale[k] = a
    return scale


def _rot(lo, hi, cone: float | None = None) -> dict:
    d = {"min": [float(x) for x in lo], "max": [float(x) for x in hi], "unit": "rad", "order": ORDER}
    if cone is not None:
        d["cone"] = float(cone)
    return d


def _tr(lo, hi) -> dict:
    return {"min": [float(x) for x in lo], "max": [float(x) for x in hi]}


def rig_limits(rig) -> dict[str, dict]:
    """:func:`derive` once per rig (cached on it; derived again when ``rig.arkit`` or ``rig.visemes`` is
    replaced); a rig
    solved on a proxy (:mod:`facebones.proxy`) is derived on the proxy's own rig (same joints)."""
    return _cached(rig)[0]


def unit_reach(rig) -> dict[str, float]:
    """Per action unit (``"26"``, ...), the share of its motion at intensity 1 that folds no skin
    outside the fold zones (the fold cap, :func:`_fold_scales`): 1 where nothing folds. The joint
    boxes alone cannot hold a unit there when other controls widened them (the jaw's box is the
    mandible's anatomical range), so :func:`facebones.expressions.pose` caps each unit's intensity
    at its reach. Cached with :func:`rig_limits`.

    Examples
    --------
    >>> import facebones
    >>> from facebones.limits import unit_reach
    >>> r = facebones.rig("head.obj")  # doctest: +SKIP
    >>> unit_reach(r)["26"]  # 1.0 unless the jaw drop folds skin before its full opening  # doctest: +SKIP
    1.0
    """
    return _cached(rig)[1]


def _cached(rig) -> tuple[dict, dict]:
    key = (id(getattr(rig, "arkit", None)), id(getattr(rig, "visemes", None)))
    cached = rig.__dict__.get("_limits")
    if cached is not None and cached[0] == key:
        return cached[1], cached[2]
    # a scan rigged on a proxy: the same joints, the limits derived on the proxy's surface
    src = rig.__dict__.get("_solved_on", rig)
    if src is not rig:
        src.arkit = getattr(rig, "arkit", None)
        src.visemes = getattr(rig, "visemes", None)
    lim, reach = _derive(src)
    rig.__dict__["_limits"] = (key, lim, reach)
    return lim, reach


def limits_list(limits, names: Sequence[str] | None = None) -> list:
    """Limits as a list aligned with the joints: from a list (returned as is) or ``{name: entry}``
    (in ``names`` order when given, else the mapping's order; a missing joint gets None)."""
    if isinstance(limits, Mapping):
        if names is None:
            return list(limits.values())
        return [limits.get(n) for n in names]
    return list(limits)


def validate(limits, names: Sequence[str]) -> dict[str, dict]:
    """Check a limits document against the schema; returns ``{name: entry}``. Raises FacebonesError."""
    if not isinstance(limits, Mapping):
        raise FacebonesError(f"limits must be an object {{joint name: entry}}, got {type(limits).__name__}")
    out = {}
    for name, e in limits.items():
        if name not in names:
            raise FacebonesError(f"limits: unknown joint {name!r}")
        if e is None:
            out[name] = None
            continue
        if not isinstance(e, Mapping) or not set(e) <= {"rotation", "translation"}:
            raise FacebonesError(f"limits[{name!r}] must have 'rotation' and/or 'translation', got {e!r}")
        for key in ("rotation", "translation"):
            v = e.get(key)
            if v is None:
                continue
            lo, hi = np.asarray(v.get("min"), float), np.asarray(v.get("max"), float)
            if lo.shape != (3,) or hi.shape != (3,) or not (np.isfinite(lo).all() and np.isfinite(hi).all()):
                raise FacebonesError(f"limits[{name!r}][{key!r}] needs finite 3-vectors min and max")
            if (lo > hi).any():
                raise FacebonesError(f"limits[{name!r}][{key!r}]: min exceeds max")
            if key == "rotation" and (v.get("unit", "rad") != "rad" or v.get("order", ORDER) != ORDER):
                raise FacebonesError(f"limits[{name!r}]['rotation'] must be in rad, order {ORDER}")
        out[name] = {"rotation": e.get("rotation"), "translation": e.get("translation")}
    return out


def _arrays(limits, b: int):
    L = limits_list(limits)
    if len(L) != b:
        raise FacebonesError(f"limits for {len(L)} joints, the pose has {b}")
    rlo, rhi = np.full((b, 3), -np.inf), np.full((b, 3), np.inf)
    tlo, thi = np.full((b, 3), -np.inf), np.full((b, 3), np.inf)
    cone = np.full(b, np.inf)
    for j, e in enumerate(L):
        if not e:
            continue
        if e.get("rotation"):
            rlo[j], rhi[j] = e["rotation"]["min"], e["rotation"]["max"]
            cone[j] = e["rotation"].get("cone", np.inf)
        if e.get("translation"):
            tlo[j], thi[j] = e["translation"]["min"], e["translation"]["max"]
    return rlo, rhi, cone, tlo, thi


def clamp(rot: np.ndarray, tr: np.ndarray, limits) -> tuple[np.ndarray, np.ndarray]:
    """A pose (local rotations (b, 4) xyzw, local translations (b, 3)) brought inside ``limits``.

    ``limits``: one entry per joint (a list, or ``{name: entry}`` in joint order; see the module
    notes for the schema). Euler angles (order XYZ) are clipped to their box, then the rotation
    vector is shortened to the cone; translations are clipped per component. Joints already inside
    are returned bit for bit.
    """
    rot = np.asarray(rot, float).reshape(-1, 4)
    tr = np.asarray(tr, float).reshape(-1, 3)
    rlo, rhi, cone, tlo, thi = _arrays(limits, len(rot))
    out_r, out_t = rot.copy(), np.clip(tr, tlo, thi)
    E = _euler(rot)
    Ec = np.clip(E, rlo, rhi)
    moved = (Ec != E).any(1)
    if moved.any():
        out_r[moved] = Rotation.from_euler("xyz", Ec[moved]).as_quat()
    rv = Rotation.from_quat(out_r).as_rotvec()
    ang = np.linalg.norm(rv, axis=1)
    over = ang > cone
    if over.any():
        out_r[over] = Rotation.from_rotvec(rv[over] * (cone[over] / ang[over])[:, None]).as_quat()
    return out_r, out_t


def violations(rot: np.ndarray, tr: np.ndarray, limits, tol_rad: float = 1e-6, tol: float = 0.0) -> list:
    """Joints (indices) of a pose outside ``limits`` by more than the tolerances."""
    rot = np.asarray(rot, float).reshape(-1, 4)
    tr = np.asarray(tr, float).reshape(-1, 3)
    rlo, rhi, cone, tlo, thi = _arrays(limits, len(rot))
    E = _euler(rot)
    ang = np.linalg.norm(Rotation.from_quat(rot).as_rotvec(), axis=1)
    bad = (E < rlo - tol_rad).any(1) | (E > rhi + tol_rad).any(1) | (ang > cone + tol_rad)
    bad |= (tr < tlo - tol).any(1) | (tr > thi + tol).any(1)
    return [int(j) for j in np.flatnonzero(bad)]


def check(rot, tr, limits, tol_rad: float = 1e-6, tol: float = 0.0) -> bool:
    """True when the pose lies inside ``limits`` (:func:`violations` is empty)."""
    return not violations(rot, tr, limits, tol_rad, tol)


#: USD custom attributes on the Skeleton prim (one element per joint, joint order).
USD_ATTRS = (
    "facebones:limits:hasRotation",
    "facebones:limits:rotationMin",
    "facebones:limits:rotationMax",
    "facebones:limits:rotationCone",
    "facebones:limits:hasTranslation",
    "facebones:limits:translationMin",
    "facebones:limits:translationMax",
)


def usd_arrays(limits, names: Sequence[str]) -> dict:
    """The limits as per-joint arrays for USD: ``has*`` (b,) bool, ``*Min``/``*Max`` (b, 3) float
    (zeros where absent), ``rotationCone`` (b,) float (-1: none). Keys are :data:`USD_ATTRS`."""
    L = limits_list(limits, names)
    b = len(names)
    hr, ht = np.zeros(b, bool), np.zeros(b, bool)
    rmin, rmax, tmin, tmax = (np.zeros((b, 3)) for _ in range(4))
    cone = np.full(b, -1.0)
    for j, e in enumerate(L):
        e = e or {}
        if e.get("rotation"):
            hr[j] = True
            rmin[j], rmax[j] = e["rotation"]["min"], e["rotation"]["max"]
            cone[j] = e["rotation"].get("cone", -1.0)
        if e.get("translation"):
            ht[j] = True
            tmin[j], tmax[j] = e["translation"]["min"], e["translation"]["max"]
    return dict(zip(USD_ATTRS, (hr, rmin, rmax, cone, ht, tmin, tmax), strict=True))


def from_usd_arrays(arrays: Mapping, names: Sequence[str]) -> dict[str, dict]:
    """Inverse of :func:`usd_arrays`."""
    hr, rmin, rmax, cone, ht, tmin, tmax = (np.asarray(arrays[k]) for k in USD_ATTRS)
    out = {}
    for j, n in enumerate(names):
        rot = _rot(rmin[j], rmax[j], float(cone[j]) if cone[j] >= 0 else None) if hr[j] else None
        out[n] = {"rotation": rot, "translation": _tr(tmin[j], tmax[j]) if ht[j] else None}
    return out
