"""Stage 4: joints, names and hierarchy.

Hierarchy (paper Sec. 3.1/3.2: "We connect the facial bones to the head bone for children"):

    [root] → neck → head → { jaw → lower facial bones, eye_L, eye_R,
                             lid_upper_L/R, lid_lower_L/R, upper facial bones }

``root`` exists for busts (the shoulders). Facial bones below the mouth line hang under the
jaw so that opening the jaw carries the chin and lower lip; all facial bones are descendants
of the head bone, so they all follow it. Names carry a side: ``_L`` (x > 0, the head's
left), ``_R`` (x < 0) or ``_M`` (on the mid-plane), as engines' mirroring tools expect: a
mirrored pair (R at L's position with x negated) shares its stem ``face_NN`` (Blender X-mirror,
Maya mirror joint and pose flipping pair ``face_03_L`` with ``face_03_R``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import SIDE_TOL


@dataclass(frozen=True)
class Skeleton:
    """Joints in the head frame.

    Attributes
    ----------
    names : list of str (b,)
    parents : (b,) int, −1 for the root; parents precede children
    positions : (b, 3) float, global rest positions (head frame)
    facial : (b,) bool, True for the k-means facial bones
    """

    names: list
    parents: np.ndarray
    positions: np.ndarray
    facial: np.ndarray

    def index(self, name: str) -> int:
        return self.names.index(name)


MIRROR_TOL = 1e-9  # share of the head width within which a joint is the mirror of another


def side_of(x: float, width: float) -> str:
    """``L``, ``R`` or ``M`` from the signed head-frame x (``M``: |x| ≤ SIDE_TOL · width)."""
    if abs(x) <= SIDE_TOL * width:
        return "M"
    return "L" if x > 0 else "R"


def mirror_units(P: np.ndarray, width: float) -> list:
    """Group facial bones (k, 3), head frame, into naming units: mirrored pairs and single bones.

    A bone at x > 0 and one at x < 0 whose position is the first's with x negated (within
    ``MIRROR_TOL`` · width) form a pair ``{"L": i, "R": j}``; a bone at x = 0 exactly is ``{"M": i}``;
    any other bone (an asymmetric placement) is a single ``{side_of(x): i}``.

    Returns
    -------
    list of dict
        ``{side: row of P}`` per unit.
    """
    P = np.asarray(P, float)
    tol = MIRROR_TOL * width
    units, used = [], np.zeros(len(P), bool)
    right = np.flatnonzero(P[:, 0] < 0)
    for i in np.flatnonzero(P[:, 0] > 0):
        if len(right):
            d = np.linalg.norm(P[right] - P[i] * [-1.0, 1.0, 1.0], axis=1)
            d[used[right]] = np.inf
            j = int(np.argmin(d))
            if d[j] <= tol:
                used[i] = used[right[j]] = True
                units.append({"L": int(i), "R": int(right[j])})
    for i in np.flatnonzero(~used):
        units.append({("M" if P[i, 0] == 0 else side_of(P[i, 0], width)): int(i)})
    return units


def build_skeleton(
    neck: np.ndarray,
    head: np.ndarray,
    jaw: np.ndarray,
    eyes: dict,
    facial: np.ndarray,
    under_jaw: np.ndarray,
    width: float,
    root: np.ndarray | None = None,
    lids: dict | None = None,
    brows: dict | None = None,
    apertures=(),
) -> tuple[Skeleton, np.ndarray]:
    """Assemble the skeleton.

    Parameters
    ----------
    neck, head, jaw : (3,) float
        Joint positions (head frame).
    eyes : dict
        ``{"L": (3,), "R": (3,)}`` eye centres (either may be missing).
    facial : (k, 3) float
        Facial bone positions (k-means centroids). Mirrored pairs (:func:`mirror_units`) are named
        ``face_NN_L`` / ``face_NN_R`` with the same NN, bones at x = 0 ``face_NN_M``; NN ranks the
        pairs and single bones top to bottom, then right to left.
    under_jaw : (k,) bool
        Which facial bones hang under the jaw (the same for both bones of a pair when computed from
        y and z, as :func:`assemble_skeleton` does).
    width : float
        Head width, for the mid-plane tolerance.
    root : (3,) float, optional
        Root joint (busts).
    lids : dict, optional
        ``{side: (3,) pivot}``: sides that get ``lid_upper_<side>`` and ``lid_lower_<side>``
        joints, pivoting at the eye centre (an eyeball's, or one estimated behind an opening).
    brows : dict, optional
        ``{side: (3,) point}`` of separate brow parts (``brow_<side>`` joints).
    apertures : collection of str, optional
        Sides whose lids squash a bare eyeball: their lid joints are children of ``eye_<side>``.

    Returns
    -------
    skeleton : Skeleton
    facial_order : (k,) int
        Skeleton index of each facial bone, in the order of ``facial``.
    """
    eyes, lids, brows = (_mirrored(d or {}, width) for d in (eyes, lids, brows))
    names, parents, pos, is_facial = [], [], [], []

    def add(name, parent, p, fac=False):
        names.append(name)
        parents.append(parent)
        pos.append(np.asarray(p, float))
        is_facial.append(fac)
        return len(names) - 1

    r = add("root", -1, root) if root is not None else -1
    i_neck = add("neck", r, neck)
    i_head = add("head", i_neck, head)
    i_jaw = add("jaw", i_head, jaw)
    for side in ("L", "R"):
        if side in eyes:
            add(f"eye_{side}", i_head, eyes[side])
    i_eye = {n[-1]: i for i, n in enumerate(names) if n.startswith("eye_")}
    for side in ("L", "R"):
        if side in lids:
            # a bare eyeball's lids are the eye itself: they turn with it (children of its bone)
            parent = i_eye[side] if side in apertures and side in i_eye else i_head
            add(f"lid_upper_{side}", parent, lids[side])
            add(f"lid_lower_{side}", parent, lids[side])
    for side in ("L", "R"):
        if side in brows:
            add(f"brow_{side}", i_head, brows[side])
    # stable names: units (mirrored pairs, single bones) top to bottom, then right to left; the two
    # bones of a pair share the rank (the pair is ordered by its R member)
    units = mirror_units(facial, width)
    first = [u.get("R", next(iter(u.values()))) for u in units]
    order = np.lexsort((facial[first, 0], -facial[first, 1])) if units else np.zeros(0, np.int64)
    facial_index = np.zeros(len(facial), np.int64)
    for rank, ui in enumerate(order):
        for s in ("R", "L", "M"):
            i = units[ui].get(s)
            if i is not None:
                parent = i_jaw if under_jaw[i] else i_head
                facial_index[i] = add(f"face_{rank:02d}_{s}", parent, facial[i], True)
    sk = Skeleton(
        names=names,
        parents=np.asarray(parents, np.int64),
        positions=np.asarray(pos),
        facial=np.asarray(is_facial, bool),
    )
    return sk, facial_index


#: A left/right pair of measured joints (eyes, lids, brows) already this close to mirror images
#: (share of the head width) is kept as measured ...
PAIR_EXACT = 1e-6
#: ... and one within this share, the same feature measured on both sides of a slightly asymmetric
#: head (the robot's eyeballs: 0.5 %), is placed at the mirrored mean, so mirror tools find the pair
#: (an eye then turns about a point 0.25 % of the head off its ball's centre: no visible wobble).
PAIR_SNAP = 0.02


def _mirrored(points: dict, width: float) -> dict:
    """``{"L": p, "R": q}`` (head frame) → the pair at the mirrored mean when it is nearly mirrored."""
    if not {"L", "R"} <= set(points):
        return dict(points)
    L, R = np.asarray(points["L"], float), np.asarray(points["R"], float)
    flip = np.array([-1.0, 1.0, 1.0])
    gap = float(np.linalg.norm(L - R * flip))
    if not PAIR_EXACT * width < gap < PAIR_SNAP * width:
        return dict(points)
    m = 0.5 * (L + R * flip)
    return {**points, "L": m, "R": m * flip}


HEAD_BELOW_JAW = 0.15  # the head joint sits at least this share of the face height below the jaw hinge
NECK_LENGTH = 0.25  # the neck bone is at least this share of the face height long (when the mesh allows)
JAW_ABOVE_NOSE = 0.1  # the jaw hinge sits this share of the way from the nose tip up to the eyes


def assemble_skeleton(U: np.ndarray, groups, feats, C: np.ndarray, kind: str) -> tuple[Skeleton, np.ndarray]:
    """Joints from the depth groups (head, neck), the face's features (jaw, eyes, lids) and the
    facial bones C (k, 3), all in the head frame.

    The head bone runs up through the upper middle mean; it starts at the top of the neck, half
    way between the middle group's split and the jaw hinge (about the atlas), and the neck bone
    runs from below the lower middle mean up to it, passing through that mean. The jaw hinge is
    level with the nose a little toward the eyes, at the middle group's mean depth.

    Returns
    -------
    skeleton : Skeleton
    facial_order : (k,) int
        Skeleton index of each facial bone (row of C).
    """
    head_p, neck_p = groups.head.copy(), groups.neck.copy()
    jaw_z = float(head_p[2]) if kind == "mask" else float(U[groups.middle >= 0, 2].mean())
    nose_y = float(feats.nose[1])
    jaw_p = np.array([0.0, nose_y + JAW_ABOVE_NOSE * (feats.y_eye - nose_y), jaw_z])
    if kind != "mask":
        y_bot = float(U[groups.head_idx, 1].min())
        head_p[1] = min(0.5 * (groups.y_split + jaw_p[1]), jaw_p[1] - HEAD_BELOW_JAW * feats.h_face)
        lo_mean = groups.lower_mean
        neck_p = lo_mean + (lo_mean - head_p)
        neck_p[0] = 0.0
        neck_p[1] = max(min(neck_p[1], head_p[1] - NECK_LENGTH * feats.h_face), y_bot)
    under_jaw = (C[:, 1] < feats.y_mouth) & (C[:, 2] > jaw_z)
    root_p = None
    if groups.body.any():
        root_p = U[groups.body].mean(0)
        root_p[0] = 0.0
    return build_skeleton(
        neck_p,
        head_p,
        jaw_p,
        feats.eyes,
        C,
        under_jaw,
        feats.width,
        root=root_p,
        lids={sd: feats.lid_eyes[sd][0] for sd in (*feats.lids, *feats.apertures)},
        brows={sd: 0.5 * (a + b) for sd, (a, b) in feats.brows.items()},
        apertures=tuple(feats.apertures),
    )
