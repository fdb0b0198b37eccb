"""The face stage: every answer to "where is the face" (frame, features, named landmarks, eyes).

Two calls, because the features need the parts and the depth groups of the head:

1. :func:`find_frame` — the head frame (x width, y up, z forward) in any orientation and
   units, and the face detector's landmarks when the head is human-like
   (:mod:`.frame`, :mod:`.detect`).
2. :func:`locate_face` — the features the rig is built around (nose tip, mouth slit, chin
   line, eye centres, lid openings, the face mask without the neck) and the twelve named
   landmarks of the report, each with its source (``detector``, ``geometry``, ``given``) and
   a confidence (:mod:`.landmarks`, :mod:`.eyes`).

No other module guesses where the face is: placement, skeleton, weights and expressions read
the :class:`Face` this stage returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .. import topology as tp
from ..grouping import DepthGrouping, HeadGroups, _split_height, two_means_split
from .detect import FaceDetection, named_points
from .eyes import covered, eye_openings, is_bare, opening_gap
from .frame import FRAME_WARN, Frame, frame_and_detection
from .landmarks import (
    EYE_FROM_NOSE,
    EYE_SPACING_SHARE,
    FACE_HEIGHT_PER_EYE_CHIN,
    LANDMARK_KEYS,
    MOUTH_FROM_NOSE,
    anchor_points,
    bust_cut,
    chin_height,
    geometric_points,
    local_faces,
    measured_anchors,
    mouth_slit,
    nose_tip,
    outer_skin,
    slit_from_lips,
)

__all__ = ["Face", "FaceFeatures", "Landmark", "find_frame", "locate_face", "FRAME_WARN", "LANDMARK_KEYS"]

EYEBALL_PER_FISSURE = 0.4  # eyeball radius (12 mm) over the eye's corner-to-corner width (28-31 mm)
#: A mouth piece holding more than this share of the mouth parts' vertices is more than a tooth
#: (32 teeth: about 3 % each): gums, tongue or a merged row, split vertex by vertex when it spans
#: both jaws.
SPAN_SHARE = 0.1
#: Mouth pieces of fewer vertices are fragments (a decimation's collapsed bits), not teeth.
MIN_PIECE = 12
CLOSED_SQUEEZE_DEG = 4.0  # a closed sculpted eye's lids press together by this much in a blink
OUTER_MIN_SHARE = 0.3  # the outer skin stands for the face mask when it holds at least this share of it
GEOMETRY_POINT_CONFIDENCE = 0.4  # a named point from geometric cues alone
#: Separate brows touch the skin when a vertex lies within this many eyeball radii of it: a hair card
#: sits on the skin (within about 1 mm of a 12 mm eyeball radius); farther off, the brows float.
BROW_CONTACT = 0.1
BROW_SAMPLES = 400  # brow vertices tested against the skin (a stride through denser brows)
#: The mouth's height when nothing shows a mouth (no mouth parts, no detector, no lip slit in the
#: profile): a head without one (a robot's face plate) gets no mouth motion from the controls.
MOUTH_BY_PROPORTION = "proportion of nose to chin (no mouth found)"


@dataclass(frozen=True)
class Landmark:
    """A named point: ``point`` (3,) in input coordinates (None: not found), its source and confidence."""

    point: np.ndarray | None
    source: str | None
    confidence: float


@dataclass(frozen=True)
class FaceFeatures:
    """What the rig is built around, in the head frame (welded vertex indices).

    Attributes
    ----------
    face_idx : (f,) int
        The face mask: front depth group above the chin line (the neck excluded).
    fit_idx : (g,) int
        Its outer skin (no mouth or eye-socket interior): where the facial bones are placed.
    front_idx : (h,) int
        The whole front depth group, neck included (for meshes too small for the bones asked for).
    nose : (3,) float
        Nose tip.
    y_mouth, y_chin, y_bottom, y_top : float
        Mouth slit height; the chin line (below it the front is neck); lowest and highest
        face-mask heights.
    width : float
        Width of the skin.
    ex, y_eye : float
        Half the eye spacing and the eye height.
    h_face : float
        Face height (``y_top - y_bottom``).
    eyes, eye_radii : dict
        Eyeball centres (3,) and radii by side.
    lid_eyes : dict
        ``{side: (centre (3,), radius)}`` of every eye that can carry lids (eyeballs or openings).
    lids : dict
        ``{side: (upper margin angle, lower margin angle)}`` (radians) of the eyes with lids.
    mouth_parts : (p,) int
        Teeth, gums and tongue vertices; ``mouth_upper`` (u,) bool says which follow the head.
    info : dict
        Where each feature came from.
    anchors : dict
        AU anchors ``name → (|x|, y)``: measured on the detector's landmarks where it found the
        face (:func:`.landmarks.measured_anchors`), else from proportions (:func:`.landmarks.anchor_points`).
    brows : dict
        ``{side: (inner end, outer end)}`` of separate brow parts (:func:`..topology.classify_parts`).
    apertures : dict
        ``{side: (lowest, highest height)}`` of bare eyeballs (no lid skin around them): their lid
        bones squash the eye itself (:func:`.eyes.aperture_weights`); such sides are in ``lid_eyes``
        but not in ``lids``.
    brows_float : bool
        Separate brow parts stand off the skin (:func:`_brows_float`): the brow units move them,
        not the skin around them.
    mouth_found : bool
        False when nothing shows a mouth (no mouth parts, detector or lip slit): the mouth's
        controls (AU10-AU26, ARKit jaw and mouth shapes) then leave the face still.
    h_au : float
        The span AU amplitudes are shares of: the physiognomic face height estimated as
        ``FACE_HEIGHT_PER_EYE_CHIN`` × (eye line − chin landmark), or the face-mask height without a chin.
    """

    face_idx: np.ndarray
    fit_idx: np.ndarray
    front_idx: np.ndarray
    nose: np.ndarray
    y_mouth: float
    y_chin: float
    y_bottom: float
    y_top: float
    width: float
    ex: float
    y_eye: float
    h_face: float
    eyes: dict
    eye_radii: dict
    lid_eyes: dict
    lids: dict
    mouth_parts: np.ndarray
    mouth_upper: np.ndarray
    info: dict = field(default_factory=dict)
    anchors: dict = field(default_factory=dict)
    h_au: float = 0.0
    brows: dict = field(default_factory=dict)
    apertures: dict = field(default_factory=dict)
    mouth_found: bool = True
    brows_float: bool = False


@dataclass(frozen=True)
class Face:
    """The face stage's answer.

    Attributes
    ----------
    frame : Frame
        Head frame (with its confidence).
    detection : FaceDetection or None
        The detector's 468 landmarks cast onto the mesh, when a face was found.
    features : FaceFeatures or None
        Set by :func:`locate_face`.
    points : dict
        ``{key: Landmark}`` for every key of ``LANDMARK_KEYS`` (set by :func:`locate_face`).
    """

    frame: Frame
    detection: FaceDetection | None = None
    features: FaceFeatures | None = None
    points: dict = field(default_factory=dict)

    def report(self) -> dict:
        """The named landmarks as JSON: points (input coordinates, null when not found), sources."""
        pts = {k: self.points.get(k, Landmark(None, None, 0.0)) for k in LANDMARK_KEYS}
        return {
            "points": {
                k: (None if p.point is None else np.round(p.point, 6).tolist()) for k, p in pts.items()
            },
            "sources": {k: p.source for k, p in pts.items()},
            "confidence": {k: round(float(p.confidence), 4) for k, p in pts.items()},
            "detector_score": None if self.detection is None else round(float(self.detection.score), 4),
        }


def find_frame(
    V: np.ndarray,
    F: np.ndarray,
    up=None,
    forward=None,
    seed: int = 0,
    detector: bool = True,
    draw=None,
    convention=None,
) -> Face:
    """Stage 1 of the face: the head frame and the detected face (see :func:`.frame.frame_and_detection`).

    Examples
    --------
    >>> import numpy as np
    >>> from facebones.face import find_frame
    >>> t = np.linspace(0, np.pi, 20); p = np.linspace(0, 2 * np.pi, 40)
    >>> V = np.c_[(np.sin(t)[:, None] * np.cos(p)).ravel(), (np.cos(t)[:, None] + 0 * p).ravel(),
    ...           (1.3 * np.sin(t)[:, None] * np.sin(p)).ravel()]
    >>> F = np.array([[i * 40 + j, i * 40 + (j + 1) % 40, (i + 1) * 40 + j]
    ...               for i in range(19) for j in range(40)])
    >>> face = find_frame(V, F, up="y", forward="z")
    >>> face.frame.R[1].round(3).tolist(), face.detection is None
    ([0.0, 1.0, 0.0], True)
    """
    frame, det = frame_and_detection(V, F, up, forward, seed, detector, draw, convention)
    return Face(frame=frame, detection=det)


def body_cut(face: Face, S: np.ndarray) -> float | None:
    """Height (head frame) below which a bust's skin S (s, 3) is body, None for a head or mask."""
    return bust_cut(S) if face.frame.kind == "bust" else None


def locate_face(
    face: Face,
    pa: tp.Parts,
    groups: HeadGroups,
    parts: list,
    n_input: int,
    given: dict | None = None,
) -> Face:
    """Stage 2 of the face: features and named landmarks, on the grouped head.

    Parameters
    ----------
    face : Face
        From :func:`find_frame`.
    pa : topology.Parts
        Welded head (head frame) with part roles.
    groups : HeadGroups
        Depth groups of the head.
    parts : list of (str, (m, 3) int)
        The input's parts (lids are measured on the part that holds most skin around an eye).
    n_input : int
        Number of input vertices.
    given : dict, optional
        ``{key: (3,) point in input coordinates}`` from the user (:func:`..pipeline.check_landmarks`).

    Returns
    -------
    Face
        ``face`` with ``features`` and ``points`` set.
    """
    given = given or {}
    fr = face.frame
    to_f = lambda p: fr.to_frame(np.asarray(p, float)[None])[0]  # noqa: E731
    U, role = pa.U, pa.role
    skin, Fs = pa.skin, pa.skin_faces
    S = U[skin]
    width = float(np.ptp(S[:, 0]))
    det_pts = _detector_points(face)
    info: dict = {}
    H = U[groups.head_idx]
    if fr.kind == "mask":
        face_idx = front = groups.head_idx
        y_neck = float(H[:, 1].min())
    else:
        front = groups.head_idx[groups.depth[groups.head_idx] == 2]
        y_neck = chin_height(H, width)
        if "chin" in given:
            y_neck = float(to_f(given["chin"])[1])
        face_idx = front[U[front, 1] >= y_neck]  # neck vertices excluded from the face mask
        if len(face_idx) == 0:
            face_idx = front
    outer = outer_skin(U[face_idx])
    fit_idx = face_idx[outer] if outer.sum() >= OUTER_MIN_SHARE * len(face_idx) else face_idx
    nose = to_f(given["nose_tip"]) if "nose_tip" in given else nose_tip(U[face_idx], width)
    y_bottom, y_top = float(U[face_idx, 1].min()), float(U[face_idx, 1].max())
    mouth_parts = np.flatnonzero(role == tp.MOUTH)
    mouth_upper = np.zeros(len(U), bool)  # a named tongue stays on the jaw's side
    # the rows of teeth decide where the jaws meet; a named tongue follows the jaw wherever it is
    toothed = mouth_parts if pa.tongue is None else mouth_parts[~pa.tongue[mouth_parts]]
    teeth_y = None  # where the teeth meet, when there are mouth parts
    if len(toothed) >= 2 and len(np.unique(U[toothed, 1])) >= 2:
        mouth_upper, y_mouth = _split_mouth_parts(U, pa.comp, toothed)
        teeth_y = y_mouth
        info["mouth_from"] = "mouth parts"
    elif det_pts.get("mouth_L") is not None and det_pts.get("mouth_R") is not None:
        y_mouth = 0.5 * float(to_f(det_pts["mouth_L"])[1] + to_f(det_pts["mouth_R"])[1])
        info["mouth_from"] = "detector (mouth corners)"
    else:
        y_mouth = float(nose[1] - MOUTH_FROM_NOSE * (nose[1] - y_bottom))
        info["mouth_from"] = MOUTH_BY_PROPORTION
    P468 = None if face.detection is None else fr.to_frame(face.detection.points)
    # the lip profile's dip at the detector's inner lips where it found the face (teeth meet a few mm
    # off the lips, a closed scan's profile dips deepest under the lower lip); else the profile on the
    # outer skin only (no mouth interior), near where the teeth meet when there are mouth parts; at the
    # detector's lips the profile of the outer skin's surface (its triangles), else of its vertices
    at_lips = slit_from_lips(P468, U[fit_idx], nose, y_bottom, width, F=local_faces(Fs, fit_idx, len(U)))
    y_slit = mouth_slit(U[fit_idx], nose, y_bottom, width, near=teeth_y) if at_lips is None else None
    if at_lips is not None:
        y_mouth, info["mouth_from"] = at_lips
    elif y_slit is not None:
        y_mouth = y_slit
        info["mouth_from"] = "lip profile (slit)"
    if "mouth" in given:
        y_mouth = float(to_f(given["mouth"])[1])
        info["mouth_from"] = "given"
    eyes = dict(pa.eye_centres)
    eye_pts = {}
    for sd in ("L", "R"):
        if f"eye_{sd}" in given:
            eye_pts[sd], src = to_f(given[f"eye_{sd}"]), "given"
        elif sd in eyes:
            eye_pts[sd], src = eyes[sd], "eyeball"
        elif det_pts.get(f"eye_outer_{sd}") is not None and det_pts.get(f"eye_inner_{sd}") is not None:
            eye_pts[sd] = 0.5 * (to_f(det_pts[f"eye_outer_{sd}"]) + to_f(det_pts[f"eye_inner_{sd}"]))
            src = "detector (eye corners)"
        else:
            continue
        info[f"eye_{sd}_from"] = src
    if "L" in eye_pts and "R" in eye_pts:
        ex = 0.5 * abs(eye_pts["L"][0] - eye_pts["R"][0])
        y_eye = 0.5 * float(eye_pts["L"][1] + eye_pts["R"][1])
    else:
        ex = EYE_SPACING_SHARE * float(np.ptp(U[face_idx, 0]))
        y_eye = float(nose[1] + EYE_FROM_NOSE * (y_top - nose[1]))
        info["eyes_from"] = "proportions of the face"
    h_face = max(y_top - y_bottom, 1e-12)
    lid_eyes, lids, kinds, apertures = _lids(
        U, Fs, skin, eyes, pa, parts, n_input, y_mouth, float(np.ptp(U[face_idx, 0]))
    )
    closed_eyes(face, lid_eyes, lids, kinds)
    info["lid_kinds"] = kinds
    feats = FaceFeatures(
        face_idx=face_idx,
        fit_idx=fit_idx,
        front_idx=front,
        nose=nose,
        y_mouth=float(y_mouth),
        y_chin=float(y_neck),
        y_bottom=y_bottom,
        y_top=y_top,
        width=width,
        ex=float(ex),
        y_eye=float(y_eye),
        h_face=float(h_face),
        eyes=eyes,
        eye_radii=dict(pa.eye_radii),
        lid_eyes=lid_eyes,
        lids=lids,
        mouth_parts=mouth_parts,
        mouth_upper=mouth_upper,
        info=info,
        apertures=apertures,
        mouth_found=info["mouth_from"] != MOUTH_BY_PROPORTION,
    )
    points = _named(face, feats, U[fit_idx], given, det_pts)
    chin = points["chin"].point
    h_au = h_face
    if chin is not None and y_eye - to_f(chin)[1] > 0:
        h_au = FACE_HEIGHT_PER_EYE_CHIN * float(y_eye - to_f(chin)[1])
    fallback = anchor_points(feats.ex, feats.y_eye, feats.y_mouth, float(nose[1]), h_au)
    anchors, anchor_src = measured_anchors(P468, fallback)
    if pa.brows and anchor_src["brow_inner"] != "detector":  # separate brow parts: their two ends
        for name, k in (("brow_inner", 0), ("brow_outer", 1)):
            ends = np.array([e[k] for e in pa.brows.values()])
            anchors[name] = (float(np.abs(ends[:, 0]).mean()), float(ends[:, 1].mean()))
            anchor_src[name] = "brow parts"
    info["anchors_from"] = anchor_src
    info["au_span"] = "eye line to chin" if h_au != h_face else "face-mask height"
    floating = _brows_float(pa, skin, Fs)
    if pa.brows:
        info["brows"] = (
            "floating off the skin (the brow units move them alone)" if floating else "on the skin"
        )
    feats = replace(feats, anchors=anchors, h_au=float(h_au), brows=dict(pa.brows), brows_float=floating)
    return Face(frame=fr, detection=face.detection, features=feats, points=points)


def _brows_float(pa: tp.Parts, skin: np.ndarray, Fs: np.ndarray) -> bool:
    """Do the separate brow parts stand off the skin (a robot's brow bars) rather than lie on it
    (hair cards)? Floating when every brow vertex is farther than ``BROW_CONTACT`` eyeball radii
    from the skin surface."""
    from ..proxy import surface_distance

    ball = [r for sd, r in pa.eye_radii.items() if sd in pa.brows]
    if not pa.brows or not ball or len(Fs) == 0:
        return False
    B = pa.U[(pa.role == tp.BROW_L) | (pa.role == tp.BROW_R)]
    B = B[:: max(1, len(B) // BROW_SAMPLES)]
    reach = float(np.ptp(B, axis=0).max()) + BROW_CONTACT * max(ball)
    c = pa.U[Fs].mean(1)
    near = Fs[np.linalg.norm(c - B.mean(0), axis=1) < reach]
    if len(near) == 0:
        return True
    return bool(surface_distance(B, pa.U, near).min() > BROW_CONTACT * max(ball))


def _detector_points(face: Face) -> dict:
    """The detector's named points (input coordinates), None where a ray missed the surface."""
    if face.detection is None:
        return {}
    return {
        k: (None if p is None or not np.isfinite(p).all() else p)
        for k, p in named_points(face.detection).items()
    }


def _named(face: Face, f: FaceFeatures, S: np.ndarray, given: dict, det: dict) -> dict:
    """The twelve named landmarks: given, else the detector's, else geometric (input coordinates)."""
    fr = face.frame
    centres = {sd: c for sd, (c, _) in f.lid_eyes.items()}
    radii = {sd: r for sd, (_, r) in f.lid_eyes.items()}
    geo = geometric_points(S, centres, radii, f)
    score = 0.0 if face.detection is None else float(face.detection.score)
    out = {}
    for k in LANDMARK_KEYS:
        if k in given:
            out[k] = Landmark(np.asarray(given[k], float), "given", 1.0)
        elif det.get(k) is not None:
            out[k] = Landmark(np.asarray(det[k], float), "detector", score)
        elif geo.get(k) is not None:
            conf = GEOMETRY_POINT_CONFIDENCE * min(1.0, fr.confidence / 0.6)
            out[k] = Landmark(fr.from_frame(geo[k][None])[0], "geometry", conf)
        else:
            out[k] = Landmark(None, None, 0.0)
    return out


def _lids(U, Fs, skin, eyes, pa, parts, n_input, y_mouth, face_width) -> tuple[dict, dict, dict, dict]:
    """Eyes that carry lids (eyeballs, else mirrored openings), their lid margins, kinds, and the
    bare eyeballs (no lid skin around them: the eye itself narrows) with their height extents."""
    part_w = _welded_part_labels(parts, pa.rep, n_input, len(U))
    lid_eyes = {sd: (eyes[sd], pa.eye_radii[sd]) for sd in eyes}
    if not lid_eyes:  # no eyeball parts: eye openings (holes in the skin) can still have lids
        lid_eyes = eye_openings(U, Fs, float(y_mouth), face_width)
    S = U[skin]
    lids = {}
    apertures = {}
    covered_eyes = set()
    for side, (c, rad) in lid_eyes.items():
        # the lids are measured on the input part that holds most skin around the eye (not lashes)
        around = skin[np.linalg.norm(S - c, axis=1) < 1.75 * rad]
        lid_skin = S
        if len(around):
            main = np.bincount(part_w[around] + 1).argmax() - 1
            lid_skin = U[skin[part_w[skin] == main]]
        gap = opening_gap(lid_skin, c, rad)
        if not is_bare(gap):
            lids[side] = gap
        elif gap is None and side in eyes and covered(lid_skin, c, rad):
            # skin closed over the eyeball (no opening, no crease found): the lids press together
            # about straight ahead, as closed sculpted eyes do
            sq = np.radians(CLOSED_SQUEEZE_DEG)
            lids[side] = (sq, -sq)
            covered_eyes.add(side)
        elif side in eyes:
            ball = U[pa.role == (tp.EYE_L if side == "L" else tp.EYE_R), 1]
            if len(ball):
                apertures[side] = (float(ball.min()), float(ball.max()))  # a bare eyeball: it narrows
    for side, other in (("L", "R"), ("R", "L")):
        if side in lids and other not in lids and other in lid_eyes and other not in apertures:
            lids[other] = lids[side]  # one opening measured: the mirror image has the same margins
    if set(apertures) == {"L", "R"}:  # one mirrored pair: the mean of both sides' extents
        lo, hi = np.mean([a for a, _ in apertures.values()]), np.mean([b for _, b in apertures.values()])
        apertures = {sd: (float(lo), float(hi)) for sd in apertures}
    kinds = {sd: ("eyeball" if sd in eyes else "eye opening") for sd in lids}
    kinds.update({sd: "closed over an eyeball (no opening in the skin)" for sd in covered_eyes})
    kinds.update({sd: "bare eyeball (the eye itself narrows)" for sd in apertures})
    return {sd: lid_eyes[sd] for sd in (*lids, *apertures)}, lids, kinds, apertures


def closed_eyes(face: Face, lid_eyes: dict, lids: dict, kinds: dict) -> None:
    """Lids for closed, sculpted eyes (no eyeball, no opening), from the detector's lid line.

    The eyeball is placed ``EYEBALL_PER_FISSURE`` × the corner-to-corner width behind the middle
    of the closed lids (its radius: an adult eyeball is 12 mm across the 28–31 mm palpebral
    fissure); the lids meet on the line through that middle, and in a blink the two lid bones
    turn by 2 × ``CLOSED_SQUEEZE_DEG`` together (orbicularis pressing the closed lids together: the
    crease deepens), shared as in any blink (``eyes.BLINK_MEET``: the upper lid most).
    Fills ``lid_eyes``, ``lids`` and ``kinds`` in place for the sides it can.
    """
    if face.detection is None:
        return
    fr = face.frame
    P = fr.to_frame(face.detection.points)

    lid_idx = {"R": (33, 133, 159, 145), "L": (263, 362, 386, 374)}
    for side, (o, i, u, lo) in lid_idx.items():
        if side in lids or side in kinds or not np.isfinite(P[[o, i]]).all():
            continue
        fissure = float(np.linalg.norm(P[o] - P[i]))
        r = EYEBALL_PER_FISSURE * fissure
        mids = P[[u, lo]][np.isfinite(P[[u, lo]]).all(1)]
        mid = mids.mean(0) if len(mids) else 0.5 * (P[o] + P[i])
        c = mid - np.array([0.0, 0.0, r])
        phi = float(np.arctan2(mid[1] - c[1], mid[2] - c[2]))
        sq = np.radians(CLOSED_SQUEEZE_DEG)
        lid_eyes[side] = (c, r)
        lids[side] = (phi + sq, phi - sq)
        kinds[side] = "closed (lid line from landmarks)"
    closed = [sd for sd in ("L", "R") if kinds.get(sd, "").startswith("closed")]
    if len(closed) == 2:  # one mirrored pair: the mean of both sides' measurements
        (cl, rl), (cr, rr) = lid_eyes["L"], lid_eyes["R"]
        c = 0.5 * (cl + cr * np.array([-1.0, 1.0, 1.0]))
        r = 0.5 * (rl + rr)
        lid_eyes["L"], lid_eyes["R"] = (c, r), (c * np.array([-1.0, 1.0, 1.0]), r)
        margins = 0.5 * (np.array(lids["L"]) + np.array(lids["R"]))
        lids["L"] = lids["R"] = (float(margins[0]), float(margins[1]))


def _welded_part_labels(parts: list, rep: np.ndarray, n: int, u: int) -> np.ndarray:
    """Input part index of each welded vertex (the first part whose faces use it; −1 if none)."""
    lab = np.full(n, -1, np.int64)
    for i in range(len(parts) - 1, -1, -1):
        f = np.asarray(parts[i][1], np.int64).ravel()
        lab[f] = i
    out = np.full(u, -1, np.int64)
    order = np.argsort(lab, kind="stable")  # larger labels first overwritten by smaller ones below
    out[rep[order[::-1]]] = lab[order[::-1]]
    return out


def _split_mouth_parts(U: np.ndarray, comp: np.ndarray, mouth: np.ndarray) -> tuple[np.ndarray, float]:
    """Upper (head) or lower (jaw) for every mouth-part vertex, and the height between them.

    Separate pieces (each tooth, often) go whole to one side, by average-linkage grouping of
    their centroid heights into two: a per-vertex height cut would hand the crowns of the
    upper teeth, which overlap the lower ones in height, to the jaw. A piece that spans both
    groups and holds more than ``SPAN_SHARE`` of the mouth's vertices (gums and tongue in one
    mesh; both rows of teeth merged, as a decimation leaves them) is split vertex by vertex,
    each vertex taking the side of the nearest vertex of the single-side pieces (whole to its own
    group when that group has no single-side piece); fragments of
    fewer than ``MIN_PIECE`` vertices (a decimation's collapsed bits) do the same. With no
    single-side piece, or one piece only, each piece is split at its own heights
    (:func:`..grouping.two_means_split`).
    """
    from scipy.spatial import cKDTree

    upper = np.zeros(len(U), bool)
    ids, counts = np.unique(comp[mouth], return_counts=True)
    ids = ids[counts >= MIN_PIECE]
    cy = np.array([U[mouth[comp[mouth] == c], 1].mean() for c in ids])
    if len(ids) >= 2 and len(np.unique(cy)) >= 2:
        g = DepthGrouping(n_clusters=2).fit(cy).labels_
        y_split = _split_height(cy, g)
        side = dict(zip(ids, g == 1, strict=True))
        solid_ids = []
        for c in ids:
            yc = U[mouth[comp[mouth] == c], 1]
            frac = float(np.mean(yc > y_split))
            if not (0.2 < frac < 0.8 and len(yc) > SPAN_SHARE * len(mouth)):
                solid_ids.append(c)
        solid = mouth[np.isin(comp[mouth], solid_ids)]
        if len(solid):
            for c in solid_ids:
                upper[mouth[comp[mouth] == c]] = side[c]
            # a spanning piece whose side has no single-side piece (both rows of a low-poly mouth
            # each span the other's crowns) goes whole to its side: no neighbour could carry it there
            lonely = [c for c in ids if c not in solid_ids and side[c] not in {side[s] for s in solid_ids}]
            for c in lonely:
                upper[mouth[comp[mouth] == c]] = side[c]
            mixed = mouth[~np.isin(comp[mouth], solid_ids + lonely)]
            if len(mixed):
                _, nn = cKDTree(U[solid]).query(U[mixed])
                upper[mixed] = upper[solid[nn]]
            return upper, float(y_split)
        # no single-side piece (every piece spans both jaws): each is split at its own heights by
        # two-means (the rows are of a size; average linkage split off root tips instead: 74-88 %
        # of a decimated ICT's tooth vertices on their side, against 95 %, the best any height
        # cut does there, the incisors overlapping), the fragments go with the nearest
        splits, sizes = [], []
        for c in ids:
            v = mouth[comp[mouth] == c]
            t = two_means_split(U[v, 1])
            upper[v[U[v, 1] > t]] = True
            splits.append(t)
            sizes.append(len(v))
        pieces = mouth[np.isin(comp[mouth], ids)]
        rest = mouth[~np.isin(comp[mouth], ids)]
        if len(rest):
            _, nn = cKDTree(U[pieces]).query(U[rest])
            upper[rest] = upper[pieces[nn]]
        return upper, float(np.average(splits, weights=sizes))
    t = two_means_split(U[mouth, 1])  # one piece (and fragments): split at its own heights
    upper[mouth[U[mouth, 1] > t]] = True
    return upper, t
