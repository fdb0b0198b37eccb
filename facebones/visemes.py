"""The 15 Oculus visemes as bone poses of the rig: jaw opening and lip shape, set apart (JALI).

A viseme is the mouth shape of a group of phonemes (Meta's OVRLipSync set: ``viseme_sil`` …
``viseme_U``). Each is a recipe (``data/visemes.json``, with its sources) of two independent parts,
as in JALI (Edwards, Landreth, Fiume & Singh, *JALI: an animator-centric viseme model*, SIGGRAPH
2016):

- **jaw**: the vertical opening of the lower incisors from occlusion, ``jaw_mm`` (mm on an adult
  face, h = 200 mm: the AU fields' convention), from the phonetics of jaw height (sibilants the
  highest, /a/ the lowest; Burnett 1999, Vatikiotis-Bateson & Ostry 1995). A bare turn of the jaw
  about the head's x axis through its joint opens the incisors by o for

      θ = 2 · asin(o / 2L),   o = jaw_mm · h / 200,

  with L the distance from the jaw joint to the mid-line of the lips (where the incisors are). The
  rig opens by its own ARKit ``jawOpen`` pose instead (``JAW_FROM_ARKIT``: the mandible turns and
  glides forward as it opens, and carries the skin of the chin and the lower lip), at the weight
  whose incisal drop equals that of θ (:func:`_incisal_drop`); a rig without it takes the bare turn.
- **lips**: FACS action units, posed as the rig's ARKit shapes of the same units
  (:mod:`facebones.arkit`) by the AU → ARKit table of ``data/emfacs.json`` (``au_to_arkit``:
  AU10 ``mouthUpperUp``, AU16 ``mouthLowerDown``, AU17 ``mouthShrugLower``, AU20 ``mouthStretch``,
  AU23 / AU24 ``mouthPress`` and the lip rolls, ...; written for the emotion references, not for the
  visemes; ``LIPS_FROM_ARKIT``), and the lip units the table lacks as ARKit shapes directly (AU18
  pucker ``mouthPucker``, AU22 funnel ``mouthFunnel``, AU28 suck ``mouthRollLower`` /
  ``mouthRollUpper``). The ARKit poses keep a lip unit on its own lip where the AU fields
  (:data:`facebones.units.AU_FIELDS`) do not: on Rocketbox's head, whose lips are one surface,
  the AU16 field lowers the upper lip by nine tenths of the lower lip's travel, ``mouthLowerDown``
  by a sixth (the lip regions of bench/bench_visemes.py). The lip parts never move the jaw:
  the jaw joint takes the recipe's opening alone.
- **closed** (the bilabials, ``viseme_PP``): the lips must meet. After the recipe, the vertical gap
  between the upper and the lower lip at the mid-line (:func:`lip_gap`) is closed exactly by a
  lip-closing field fitted to the facial bones (:func:`_closure`): the upper lip comes down by
  ``UPPER_LIP_SHARE`` of the gap and the lower lip up by the rest, solved by the secant method
  until the gap is below ``CLOSE_TOL`` of the mouth width. A **labiodental** (``viseme_FF``) is
  closed the same way by the lower lip alone, up to the upper incisors' edge (``INCISOR_SHOW_MM``
  below the upper lip on a head with teeth, the upper lip itself on one without).
- **width** (the rounded vowels, ``viseme_O`` and ``viseme_U``): orbicularis oris draws the mouth
  corners toward the mid-line (AU18 pucker, AU22 funneler; the ARKit pucker and funnel carry the
  lips forward but draw the corners in by a sixth at most, ICT-FaceKit's own shapes: 18 % and 12 %);
  after the recipe, a corner-drawing field fitted to the facial bones (:func:`_rounding`) brings the
  corner-to-corner width (:func:`mouth_width`) to the recipe's share of the rest width, solved as
  the closure is. The opening itself is rounded too (``aperture``: its width over its height): the
  sphincter brings the lateral parts of the lips together, so the lips part at the middle only
  (:func:`_aperture`: the lips closed off the mid-line toward an ellipse of the pose's mid-line
  gap, the nearest the rig's lip bones can make).

Each pose is then averaged with its mirror image (:func:`_symmetric`): the ARKit parts carry the
template artist's small asymmetries. The poses are stored like the ARKit poses
(:class:`facebones.arkit.ArkitPoses`: one rotation vector and one translation offset per joint and
viseme) and composed the same way; the rig's limits include their reach
(:func:`facebones.limits.derive`). Nothing here reads example shapes of the head.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from .arkit import ARKIT_NAMES, ArkitPoses
from .constants import DEFAULT_VISEMES  # noqa: F401  (rig(..., visemes=)'s default, also from here)
from .errors import FacebonesError
from .lips import LIP_DEPTH_SHARE, MIDLINE_SHARE, LipLine, lip_gap, lip_midline  # noqa: F401  (re-exported)

#: Meta's OVRLipSync visemes, in their order (the ``viseme_*`` names ReadyPlayerMe and others use).
VISEMES: tuple[str, ...] = (
    "viseme_sil", "viseme_PP", "viseme_FF", "viseme_TH", "viseme_DD", "viseme_kk", "viseme_CH",
    "viseme_SS", "viseme_nn", "viseme_RR", "viseme_aa", "viseme_E", "viseme_I", "viseme_O", "viseme_U",
)  # fmt: skip
RECIPES = Path(__file__).parent / "data" / "visemes.json"
#: Share of a bilabial closure the upper lip makes (the lower lip, carried by the jaw and its own
#: elevators, makes the rest): the upper lip's share of the lip-closing movement is about a third
#: (Gracco & Abbs 1986, lip and jaw contributions to bilabial closure).
UPPER_LIP_SHARE = 0.35
#: The lips meet when the mid-line gap is below this share of the mouth width (a sheet of paper on
#: an adult mouth of 50 mm is 0.2 %; the criterion of the task is 5 %).
CLOSE_TOL = 0.005
CLOSE_ITERS = 8  # secant steps of the closure (it is linear in the bone offsets but for skinning)
#: The jaw's opening is the rig's ARKit ``jawOpen`` pose (its turn and glide, the skin it carries:
#: the mandible turns and slides forward as it opens, Ostry & Munhall 1994), scaled to the recipe's
#: angle; False: a bare turn about the jaw joint.
JAW_FROM_ARKIT = True
JAW_ITERS = 4  # fixed-point steps of the jawOpen weight that gives the recipe's incisal opening
FACE_MM = 200.0  # h in millimetres (the AU fields' convention; facebones.limits.FACE_MM)
#: How far the upper incisors' edge shows below the upper lip at rest: 1.9 mm (men) and 3.4 mm (women)
#: on average (Vig & Brundo, The kinetics of anterior tooth display, J. Prosthet. Dent. 39:502, 1978):
#: where a labiodental's lower lip meets them.
INCISOR_SHOW_MM = 2.0
#: Pose the recipes' FACS units as the rig's ARKit shapes of the same units (``au_to_arkit`` of
#: data/emfacs.json); False: as the AU fields (module notes).
LIPS_FROM_ARKIT = True


@lru_cache(maxsize=1)
def load_recipes(path: str | Path = RECIPES) -> dict:
    """The viseme recipes ``{name: {"jaw_mm", "aus", "arkit", "closed", ...}}`` of ``data/visemes.json``."""
    data = json.loads(Path(path).read_text())["visemes"]
    if tuple(data) != VISEMES:
        raise FacebonesError(f"{path}: the recipes must list the 15 visemes in order: {', '.join(VISEMES)}")
    return data


def jaw_angle(rig, jaw_mm: float) -> float:
    """The jaw's turn (radians, about the head's x axis) that opens the incisors by ``jaw_mm``.

    θ = 2 · asin(o / 2L), o = ``jaw_mm`` · h / 200 (h: the AU span, 200 mm on an adult), L: the
    distance from the jaw joint to the middle of the lips (the ``lip_upper`` / ``lip_lower``
    landmarks) in the head's mid-plane; capped at 90°.
    """
    from .units import face_anchors

    if jaw_mm <= 0 or "jaw" not in rig.skeleton.names:
        return 0.0
    pts = rig.face.points
    fr = rig.frame
    lips = [pts[k].point for k in ("lip_upper", "lip_lower") if pts.get(k) is not None]
    lips = [p for p in lips if p is not None]
    if not lips:
        return 0.0
    mid = fr.to_frame(np.mean(lips, axis=0)[None])[0]
    hinge = fr.to_frame(rig.joint_positions[rig.skeleton.index("jaw")][None])[0]
    L = float(np.hypot(mid[1] - hinge[1], mid[2] - hinge[2]))
    o = jaw_mm * float(face_anchors(rig)[1]) / FACE_MM
    return float(2.0 * np.arcsin(min(o / (2.0 * L), 1.0))) if L > 0 else 0.0


def unit_shapes(aus: dict) -> dict[str, float]:
    """FACS units ``{au: intensity}`` as ARKit shape weights ``{name: weight}`` by the AU → ARKit
    table of data/emfacs.json (``au_to_arkit``; a name without a side is both sides').

    Examples
    --------
    >>> unit_shapes({"16": 0.5})
    {'mouthLowerDownLeft': 0.5, 'mouthLowerDownRight': 0.5}
    """
    from .units import load_recipes as load_emfacs

    table = load_emfacs()["au_to_arkit"]
    out: dict[str, float] = {}
    for au, w in aus.items():
        if str(au) not in table:
            raise FacebonesError(
                f"viseme recipes: AU{au} has no ARKit shapes in data/emfacs.json's au_to_arkit; add them "
                "there or take the unit out of data/visemes.json"
            )
        for shape, f in table[str(au)].items():
            for name in (shape,) if shape in ARKIT_NAMES else (shape + "Left", shape + "Right"):
                out[name] = out.get(name, 0.0) + float(w) * float(f)
    return out


def _incisal_drop(rig, rv: np.ndarray, off: np.ndarray) -> float:
    """How far (input units, down the head's y axis) the jaw's local motion (rotation vector ``rv``
    about its joint, translation offset ``off``) carries the middle of the lips (the incisors)."""
    from scipy.spatial.transform import Rotation

    pts = rig.face.points
    p = np.mean([pts[k].point for k in ("lip_upper", "lip_lower")], axis=0)
    c = rig.joint_positions[rig.skeleton.index("jaw")]
    moved = c + off + Rotation.from_rotvec(rv).apply(p - c)
    return float(-(moved - p) @ rig.frame.R[1])


def viseme_poses(rig, arkit: ArkitPoses | None = None) -> ArkitPoses:
    """The 15 visemes as bone poses of one rig (module notes).

    Parameters
    ----------
    rig : Rig
        With its face stage (``rig.face``).
    arkit : ArkitPoses, optional
        The rig's ARKit poses, for the jaw's opening and the lip units (module notes); posed
        here (:func:`facebones.arkit.arkit_poses`) when not given.

    Returns
    -------
    ArkitPoses
        ``names`` = :data:`VISEMES`, ``rotvec`` / ``offset`` (15, b, 3) in the joints' local
        space (input coordinates); ``noop``: every viseme on a head where no mouth was found.

    Raises
    ------
    FacebonesError
        No face was found on the head.

    Examples
    --------
    >>> import facebones
    >>> from facebones.api import DEMO_MESH
    >>> r = facebones.rig(DEMO_MESH, clips=False)
    >>> p = viseme_poses(r)
    >>> p.names[1], p.rotvec.shape == (15, len(r.joint_names), 3)
    ('viseme_PP', True)
    """
    from scipy.spatial.transform import Rotation

    from .kinematics import rest_offsets
    from .units import pose_arrays

    if getattr(rig, "face", None) is None or not rig.landmarks.get("face_found", True):
        raise FacebonesError("visemes need a face: none was found on the head; give --landmarks FILE")
    sk = rig.skeleton
    b = len(sk.names)
    rotvec, offset = np.zeros((len(VISEMES), b, 3)), np.zeros((len(VISEMES), b, 3))
    if not rig.landmarks.get("mouth_found", True):
        return ArkitPoses(VISEMES, rotvec, offset, VISEMES)
    recipes = load_recipes()
    if arkit is None and (JAW_FROM_ARKIT or LIPS_FROM_ARKIT or any(r["arkit"] for r in recipes.values())):
        from .arkit import arkit_poses

        arkit = arkit_poses(rig)
    rest = rest_offsets(rig.joint_positions, sk.parents)
    j_jaw = sk.index("jaw") if "jaw" in sk.names else None
    mid = lip_midline(rig)
    for k, name in enumerate(VISEMES):
        rec = recipes[name]
        aus = {str(a): float(w) for a, w in rec["aus"].items()}
        shapes = {str(n): float(w) for n, w in rec["arkit"].items()}
        if LIPS_FROM_ARKIT:
            for shape, w in unit_shapes(aus).items():
                shapes[shape] = shapes.get(shape, 0.0) + w
            aus = {}
        rot, tr = pose_arrays(rig, aus)
        rv = Rotation.from_quat(rot).as_rotvec()
        off = tr - rest
        for shape, w in shapes.items():
            i = ARKIT_NAMES.index(shape)
            rv += w * arkit.rotvec[i]
            off += w * arkit.offset[i]
        if j_jaw is not None:  # JALI: the jaw takes the recipe's opening alone
            rv[j_jaw], off[j_jaw] = 0.0, 0.0
            d_rv, d_off = _jaw_pose(rig, arkit, jaw_angle(rig, float(rec["jaw_mm"])))
            rv, off = rv + d_rv, off + d_off
        rv, off = _symmetric(rig, rv, off)
        if rec.get("width") is not None:
            off = off + _rounding(rig, rv, rest + off, float(rec["width"]))
        if rec.get("aperture") is not None:
            off = off + _aperture(rig, rv, rest + off, mid, float(rec["aperture"]))
        if rec.get("closed"):
            off = off + _closure(rig, rv, rest + off, mid)
        elif rec.get("labiodental"):
            off = off + _closure(rig, rv, rest + off, mid, 0.0, _incisor_show(rig, mid))
        rotvec[k], offset[k] = rv, off
    return ArkitPoses(VISEMES, rotvec, offset, ())


def _jaw_pose(rig, arkit: ArkitPoses | None, theta: float) -> tuple[np.ndarray, np.ndarray]:
    """The jaw's opening for the bare turn ``theta``: rotation vectors and offsets (b, 3), input
    coordinates. With ``JAW_FROM_ARKIT`` and an ARKit ``jawOpen`` that turns the jaw open, that pose
    (the jaw's turn and glide, the skin it carries) at the weight w whose incisal drop equals the
    bare turn's (:func:`_incisal_drop`; fixed-point steps w ← w · want / drop(w)); else the bare turn
    about the head's x axis."""
    b, j = len(rig.skeleton.names), rig.skeleton.index("jaw")
    rv, off = np.zeros((b, 3)), np.zeros((b, 3))
    if theta <= 0:
        return rv, off
    R = rig.frame.R
    k = ARKIT_NAMES.index("jawOpen")
    turn = float(arkit.rotvec[k, j] @ R[0]) if JAW_FROM_ARKIT and arkit is not None else 0.0
    if turn <= 1e-6:
        rv[j] = theta * R[0]
        return rv, off
    want = _incisal_drop(rig, theta * R[0], np.zeros(3))
    w = theta / turn
    for _ in range(JAW_ITERS):  # the drop is near linear in the weight
        w *= want / max(_incisal_drop(rig, w * arkit.rotvec[k, j], w * arkit.offset[k, j]), 1e-12)
    return w * arkit.rotvec[k], w * arkit.offset[k]


def _symmetric(rig, rv: np.ndarray, off: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A pose (rotation vectors and offsets (b, 3), input coordinates) averaged with its mirror image.

    A viseme is the same on both sides (the Oculus reference is symmetric); the ARKit parts carry
    the template artist's small asymmetries (1-3 % of the motion), which this removes. The mirror
    is the reflection S = diag(−1, 1, 1) of the head frame, joints ``_L`` ↔ ``_R`` swapped: an
    offset t ↦ S t, a rotation vector (an axial vector) ω ↦ det(S) S ω = −S ω. A joint whose
    mirror partner is missing keeps its own pose.
    """
    names = list(rig.skeleton.names)
    mate = []
    for n in names:
        m = n[:-2] + {"_L": "_R", "_R": "_L"}[n[-2:]] if n.endswith(("_L", "_R")) else n
        mate.append(names.index(m) if m in names else names.index(n))
    R = rig.frame.R
    S = np.array([-1.0, 1.0, 1.0])
    rv_h, off_h = rv @ R.T, off @ R.T  # head frame
    rv_m, off_m = -(rv_h[mate] * S), off_h[mate] * S
    return 0.5 * (rv_h + rv_m) @ R, 0.5 * (off_h + off_m) @ R


def _closing_field(rig, upper_share: float = UPPER_LIP_SHARE, amount=None) -> np.ndarray | None:
    """Facial-bone offsets (b, 3), input coordinates, of the unit lip-closing field (:func:`_closure`),
    or None on a rig without an AU system.

    The field on the face vertices is ``−upper_share · ŷ`` on the upper lip and ``(1 − upper_share) ·
    ŷ`` on the lower (each vertex by its weight on the jaw side of the lip seal), fading as the AU
    fields do (a Gaussian of the AU falloff σ about the lip anchors); with ``amount`` (a function of
    the head-frame distance |x| from the mid-plane, input units) it fades in height only and closes
    the lips by ``amount(|x|)`` across (the lateral seal of a rounded vowel, :func:`_aperture`).
    Fitted to the facial bones through the rig's weights (the AU fit's least squares,
    :func:`facebones.units.au_offsets`).
    """
    from .units import _au_system, face_anchors
    from .weights import dense_from_top, lower_bones

    system = _au_system(rig)
    if system is None:
        return None
    face, P, A, G = system
    anchors, _, sigma = face_anchors(rig)
    W = dense_from_top(rig.joints[face], rig.weights[face], len(rig.skeleton.names))
    low = W[:, lower_bones(rig.skeleton)].sum(1)  # the lip seal's sides: 1 on the lower lip
    T = np.zeros_like(P)
    for anchor, side, share in (
        ("lip_upper", 1.0 - low, -upper_share),
        ("lip_lower", low, 1 - upper_share),
    ):
        if share == 0.0:
            continue
        ax, ay = anchors[anchor]
        if amount is None:
            g = np.exp(-((P[:, 0] - ax) ** 2 + (P[:, 1] - ay) ** 2) / (2 * sigma**2))
        else:
            g = np.exp(-((P[:, 1] - ay) ** 2) / (2 * sigma**2)) * amount(np.abs(P[:, 0]))
        T[:, 1] += share * g * side
    fac = np.flatnonzero(rig.skeleton.facial)
    unit = np.zeros((len(rig.skeleton.names), 3))
    unit[fac] = np.linalg.solve(G, A.T @ T) @ rig.frame.R  # head frame → input coordinates
    return unit


def _closure(
    rig, rv: np.ndarray, tr: np.ndarray, mid, upper_share: float = UPPER_LIP_SHARE, target: float = 0.0
) -> np.ndarray:
    """Facial-bone offsets (b, 3), input coordinates, that bring the lips of a pose together (to a
    mid-line gap of ``target``, a share of the mouth width: 0, the lips meet).

    The closing field (:func:`_closing_field`; ``upper_share`` is ``UPPER_LIP_SHARE`` for a bilabial
    closure, 0 for a labiodental contact, where the lower lip alone rises to the upper incisors'
    edge) at the scale s found by the secant method on the mid-line gap g(s) = 0 (:func:`lip_gap`).
    """
    from scipy.spatial.transform import Rotation

    from .units import pose_displacement

    zero = np.zeros_like(tr)
    unit = _closing_field(rig, upper_share)
    if unit is None or not len(mid.upper) or not len(mid.lower):
        return zero
    q = Rotation.from_rotvec(rv).as_quat()
    rows = np.concatenate([mid.upper, mid.lower])

    def gap(s: float) -> float:
        return lip_gap(rig, pose_displacement(rig, q, tr + s * unit, rows), mid) - target

    s0, g0 = 0.0, gap(0.0)
    if abs(g0) <= CLOSE_TOL:
        return zero
    s1 = g0 * mid.width  # the field moves the lips together by about one unit per unit of s
    g1 = gap(s1)
    for _ in range(CLOSE_ITERS):
        if abs(g1) <= CLOSE_TOL or g1 == g0:
            break
        s0, g0, s1 = s1, g1, s1 - g1 * (s1 - s0) / (g1 - g0)
        g1 = gap(s1)
    return s1 * unit


def mouth_width(rig, D: np.ndarray | None = None) -> float:
    """Corner-to-corner mouth width (input units, along the head's x axis) at rest or displaced by
    ``D`` (n, 3) (input coordinates; or (2, 3) at the two corner vertices, :func:`_corner_rows`).

    The corners are the vertices nearest the rig's ``mouth_L`` and ``mouth_R`` landmarks; NaN without
    them.

    Examples
    --------
    >>> import facebones
    >>> from facebones.api import DEMO_MESH
    >>> r = facebones.rig(DEMO_MESH, clips=False)
    >>> bool(mouth_width(r) > 0)
    True
    """
    rows = _corner_rows(rig)
    if rows is None:
        return float("nan")
    V = np.asarray(rig.V, float)[rows]
    if D is not None:
        D = np.asarray(D, float)
        V = V + (D[rows] if len(D) == len(rig.V) else D)
    x = rig.frame.to_frame(V)[:, 0]
    return float(abs(x[0] - x[1]))


def _corner_rows(rig) -> np.ndarray | None:
    pts = rig.face.points if getattr(rig, "face", None) is not None else {}
    if any(pts.get(k) is None or pts[k].point is None for k in ("mouth_L", "mouth_R")):
        return None
    V = np.asarray(rig.V, float)
    corners = ("mouth_L", "mouth_R")
    return np.array([int(np.argmin(np.linalg.norm(V - pts[k].point, axis=1))) for k in corners])


def _incisor_show(rig, mid: LipLine) -> float:
    """The mid-line lip gap (share of the mouth width) of a labiodental contact: the lower lip meets
    the upper incisors' edge, ``INCISOR_SHOW_MM`` below the upper lip on a head with teeth (the face
    stage found upper mouth parts), the upper lip itself on a head without."""
    f = rig.face.features
    if mid.width <= 0 or not np.asarray(f.mouth_upper, bool).any():
        return 0.0
    from .units import face_anchors

    return INCISOR_SHOW_MM * float(face_anchors(rig)[1]) / FACE_MM / mid.width


def _rounding(rig, rv: np.ndarray, tr: np.ndarray, width: float) -> np.ndarray:
    """Facial-bone offsets (b, 3), input coordinates, that draw the mouth corners of a pose toward the
    mid-line until the mouth is ``width`` of its rest width (:func:`mouth_width`).

    Lip rounding is the orbicularis oris drawing the corners medially (FACS AU18 lip pucker, AU22
    funneler; the sphincter's action, with the mandible nearly still): the field on the face vertices
    is ``−sign(x) · x̂`` fading about each mouth corner as the AU fields do (a Gaussian of the AU
    falloff σ), fitted to the facial bones through the rig's weights (the AU fit's least squares,
    :func:`facebones.units.au_offsets`); its scale is found by the secant method, as the closure's.
    A pose already as narrow is left as it is.
    """
    from scipy.spatial.transform import Rotation

    from .units import _au_system, face_anchors, pose_displacement

    zero = np.zeros_like(tr)
    rows, system = _corner_rows(rig), _au_system(rig)
    if rows is None or system is None:
        return zero
    face, P, A, G = system
    _, _, sigma = face_anchors(rig)
    C = rig.frame.to_frame(np.asarray(rig.V, float)[rows])
    T = np.zeros_like(P)
    for c in C:
        g = np.exp(-((P[:, 0] - c[0]) ** 2 + (P[:, 1] - c[1]) ** 2) / (2 * sigma**2))
        T[:, 0] -= np.sign(c[0]) * g * (np.sign(P[:, 0]) == np.sign(c[0]))
    fac = np.flatnonzero(rig.skeleton.facial)
    unit = np.zeros_like(tr)
    unit[fac] = np.linalg.solve(G, A.T @ T) @ rig.frame.R
    q = Rotation.from_rotvec(rv).as_quat()
    want = width * mouth_width(rig)

    def excess(s: float) -> float:
        return mouth_width(rig, pose_displacement(rig, q, tr + s * unit, rows)) - want

    s0, e0 = 0.0, excess(0.0)
    if e0 <= CLOSE_TOL * want:
        return zero
    s1 = 0.5 * e0  # each corner comes in by about one unit per unit of s
    e1 = excess(s1)
    for _ in range(CLOSE_ITERS):
        if abs(e1) <= CLOSE_TOL * want or e1 == e0:
            break
        s0, e0, s1 = s1, e1, s1 - e1 * (s1 - s0) / (e1 - e0)
        e1 = excess(s1)
    return s1 * unit


def _aperture(rig, rv: np.ndarray, tr: np.ndarray, mid: LipLine, aspect: float) -> np.ndarray:
    """Facial-bone offsets (b, 3), input coordinates, that seal the lips of a pose off the mid-line,
    leaving a round opening ``aspect`` times as wide as it is high (the rounded vowels).

    Lip rounding narrows the opening itself, not only the corner-to-corner width: the sphincter
    (orbicularis oris) brings the lateral parts of the lips together and the rounded vowels show a
    small round opening at the middle (Ladefoged & Johnson, *A Course in Phonetics*: lip rounding;
    FACS AU18 / AU22). The opening keeps the pose's mid-line gap h (:func:`lip_gap`: the jaw's
    opening and the lip units) and becomes an ellipse of half width a = ``aspect`` · h / 2: at each
    distance x from the mid-plane the lips close by what their gap g(x) exceeds the ellipse's
    height there, ``max(g(x) − h √(1 − x²/a²), 0)`` (g measured on the lip lines of
    :func:`lip_midline` ``at``, at rest positions: a is divided by the share of the rest width the
    pose's corners keep). Two fields (:func:`_closing_field`), that seal and the mid-line closure,
    at the scales that make the gap 0 at x = a and h at the mid-line (Newton steps, the 2 × 2
    Jacobian by differences). A pose whose opening is already that narrow, or without lips, is left
    as it is.
    """
    from scipy.spatial.transform import Rotation

    from .units import face_anchors, pose_displacement

    zero = np.zeros_like(tr)
    corners = _corner_rows(rig)
    if not len(mid.upper) or not len(mid.lower) or mid.width <= 0 or corners is None:
        return zero
    q = Rotation.from_rotvec(rv).as_quat()

    def gap_at(line: LipLine, t: np.ndarray) -> float:
        rows = np.concatenate([line.upper, line.lower])
        return lip_gap(rig, pose_displacement(rig, q, t, rows), line) if len(rows) else float("nan")

    h = gap_at(mid, tr)
    narrow = mouth_width(rig, pose_displacement(rig, q, tr, corners)) / mouth_width(rig)
    if not h > CLOSE_TOL or not narrow > 0:
        return zero
    half = 0.5 * mid.width
    a = 0.5 * aspect * h * mid.width / narrow  # rest distance of the opening's edge from the mid-plane
    if a / half + MIDLINE_SHARE >= 1.0:  # the opening would reach the corners: nothing to seal
        return zero
    ats = np.arange(0.0, 1.0, MIDLINE_SHARE)
    lines = [lip_midline(rig, at) for at in ats]
    g = np.array([gap_at(line, tr) for line in lines])
    ok = np.isfinite(g)
    if ok.sum() < 2:
        return zero
    x_g, g = ats[ok] * half, g[ok]
    excess = np.maximum(g - h * np.sqrt(np.clip(1.0 - (x_g / a) ** 2, 0.0, None)), 0.0)
    if not excess.max() > CLOSE_TOL:
        return zero
    excess = excess / excess.max()
    side = lip_midline(rig, a / half)
    if not len(side.upper) or not len(side.lower):
        return zero
    sigma = face_anchors(rig)[2]

    def amount(x: np.ndarray) -> np.ndarray:  # beyond the corners it fades as the AU fields do
        return np.interp(x, x_g, excess) * np.exp(-(np.maximum(x - half, 0.0) ** 2) / (2 * sigma**2))

    seal = _closing_field(rig, amount=amount)
    close = _closing_field(rig)
    want = h * np.sqrt(np.clip(1.0 - (x_g / a) ** 2, 0.0, None))
    used = [line for line, k in zip(lines, ok, strict=True) if k]

    rows = np.unique(np.concatenate([np.concatenate([line.upper, line.lower]) for line in used]))

    def err(s: np.ndarray) -> np.ndarray:
        D = np.zeros((len(rig.V), 3))
        D[rows] = pose_displacement(rig, q, tr + s[0] * seal + s[1] * close, rows)
        return np.array([lip_gap(rig, D, line) for line in used]) - want

    def fine(e: np.ndarray) -> bool:  # an opening is left at the mid-line, the lips pass no deeper than h
        return bool(e[0] + want[0] > CLOSE_TOL and (e + want).min() > -h)

    s, e = np.zeros(2), err(np.zeros(2))
    step = h * mid.width  # about the scale that closes a gap of h
    for _ in range(CLOSE_ITERS):
        J = np.stack([(err(s + step * np.eye(2)[i]) - e) / step for i in range(2)], 1)
        ds = np.linalg.lstsq(J, -e, rcond=None)[0]
        for _ in range(CLOSE_ITERS):  # backtracking: the step must lower the misfit and keep the opening
            e_new = err(s + ds)
            if fine(e_new) and e_new @ e_new < e @ e:
                break
            ds = 0.5 * ds
        else:
            break
        s, e = s + ds, e_new
        if np.abs(ds).max() <= CLOSE_TOL * step:
            break
    return s[0] * seal + s[1] * close


def viseme_morphs(rig, poses: ArkitPoses, limits=None) -> list[tuple[str, np.ndarray]]:
    """Each viseme's pose baked as a morph target ``[(name, D (n, 3))]`` (input coordinates), in
    :data:`VISEMES` order, each pose clamped to ``limits`` first when given (as ARKit's,
    :func:`facebones.arkit.arkit_morphs`)."""
    from .arkit import arkit_morphs

    return arkit_morphs(rig, poses, limits)
