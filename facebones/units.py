"""Action units as displacement fields on any rig: the units' anchors, fields, lids and bone fits.

Each action unit (AU) is a displacement field over the face, defined around anchor points
that are found on the head itself (eye centres, nose tip, mouth line, chin; see
:func:`face_anchors`), sampled at the facial bones: bone j moves by

    d_j = Σ_a A_a · exp(−‖p_j − a‖² / 2σ²) · u_a,

with anchors a, amplitudes A_a (a share of the face height h) and directions u_a in the
head frame (x left, y up, z forward); σ is a share of the eye spacing. Each unit is posed at its
intensity times a gain (``AU_GAIN``): the median of three artists' amplitude over these FACS base
fields (ICT-FaceKit, Microsoft Rocketbox, Ready Player Me), bounded by geometry and by the stress
bench; where a field's FACS rule has a parameter (where a term acts, its direction, whether it
keeps to one lip), the same three artists chose it, each choice checked on the artist left out
(bench/bench_units.py). The jaw drop (AU26)
and lips part (AU25) rotate the jaw about its hinge. Nothing here reads example shapes of the head.

This is the bottom of the motion modules: :mod:`facebones.arkit` and :mod:`facebones.limits` build on
it, and :mod:`facebones.expressions` (the one pose function, emotions and clips) on all three.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .face.eyes import BLINK_MEET
from .face.landmarks import ANCHOR_SIGMA as SIGMA
from .face.landmarks import anchor_points
from .kinematics import axis_angle_quat, rest_offsets
from .weights import dense_from_top

EMFACS = Path(__file__).parent / "data" / "emfacs.json"
EMOTIONS = ("happiness", "anger", "sadness", "fear", "disgust", "surprise")
CLIP_TIMES = (0.0, 0.4, 1.1, 1.5)  # rest → apex → hold → rest
#: AU26 and AU25 at intensity 1 before the artists' gains (below): FACS's jaw drop (a wider opening
#: is AU27) and lips part, as angles of the mandible.
JAW_DROP_FACS_DEG = 10.0
LIPS_PART_FACS_DEG = 4.0
ACTIVE_SHARE = 0.05  # a facial bone moves in an AU when its weighted share of the field is above this
CORE_SHARE = 0.5  # ... and the skin the bone leads lies inside the field's half maximum (its usual extent)
FIT_RIDGE = 1e-3  # ridge of the bone fit, relative to the mean diagonal of WᵀW
FIT_ROWS = 30_000  # at most this many face vertices in the bone fit (a stride through the rest; ICT 11k)
# The lid units as shares of the eye's opening (the angle between the lid margins at rest):
LID_RAISE = 0.175  # AU5: the upper lid raised by this share of the opening
#: AU7: the lower lid lifted to where the margins meet in a blink (FACS: it raises the lower lid and
#: narrows the aperture); the two share that stop (``face.eyes.BLINK_MEET``)
LID_TIGHTEN = BLINK_MEET
#: AU7's slight lowering of the upper lid (share of the opening); AU4 lowers it as much: FACS 2002,
#: AU4 "pushes the eye cover fold downwards and may narrow the eye aperture" (a trace, as in AU7)
LID_LOWER_SLIGHT = 0.05

# AU → list of (anchor, side, amplitude, direction (x, y, z)[, where]). Amplitudes are shares of the
# face height h, except on the brow anchors (BROW_ANCHORS), where they are shares of the brow's height
# above the eye centre (the span the brow moves in: about 20 mm on an adult, 0.1 h; a cartoon head's
# brows sit far higher over larger eyes and move as far again). They follow the usual FACS
# excursions for an adult face (h ≈ 20 cm hairline to chin): lip corners 8 mm up and back in AU12,
# 4 mm down in AU15, brows 7 mm in AU1/AU2, the upper lip 6 mm in AU10. These are the base fields:
# a unit is posed at its intensity times AU_GAIN (the artists' convention, below).
# side: "LR" mirrored pair (x direction mirrored), "M" mid-plane. where (optional, term_point and
# au_field): "x_of" (anchor, share) sets the term's |x| to that share of another anchor's, "dy" moves
# it by that share of h, "own_lip" (a share of h) keeps a one-lip muscle's term on its own side of the
# mouth slit, fading over that half width (the Gaussians otherwise reach across the closed lips).
# Where a rule has a parameter, bench/bench_units.py chose it on three artists' units (ICT, Rocketbox,
# RPM), each choice checked on the artist left out (RESULTS_units.md, "Shape, leave one artist out");
# FACS = Ekman, Friesen & Hager 2002.
AU_FIELDS: dict[str, list] = {
    "1": [("brow_inner", "LR", 0.35, (0, 1, 0))],
    # AU2 (frontalis, lateral part): the outer brow drawn up and, with the forehead's curve, out and back
    "2": [("brow_outer", "LR", 0.35, (0.2, 1, -0.2))],
    # AU4: the brow is lowered and drawn together (corrugator, depressor supercilii, procerus: all
    # insert medially); FACS: the inner portion always lowers, the central and outer only at times
    "4": [("brow_inner", "LR", 0.25, (-0.6, -1, 0.3)), ("brow_outer", "LR", 0.12, (-0.5, -1, 0.3))],
    "5": [("lid_upper", "LR", 0.012, (0, 1, 0))],
    # FACS AU6 (orbicularis oculi, orbital part): lifts the skin below the eye, narrows the eye from
    # below (a lift 0.03 h lower fits the three artists better together, but not one left out)
    "6": [("cheek", "LR", 0.025, (0, 1, 0.3)), ("lid_lower", "LR", 0.008, (0, 1, 0))],
    "7": [("lid_lower", "LR", 0.012, (0, 1, 0))],
    # AU9 (levator labii superioris alaeque nasi): the skin beside the nose and the upper lip drawn up;
    # FACS: it "lowers the medial portion of the brows" (the skin of the nasal root pulled down), all
    # three artists too
    "9": [
        ("nose", "LR", 0.03, (0, 1, 0.2)),
        ("lip_upper", "M", 0.01, (0, 1, 0)),
        ("brow_inner", "LR", 0.2, (-0.3, -1, 0)),
    ],
    # AU10 (levator labii superioris): inserts in the upper lip lateral to the philtrum and raises
    # that lip, drawing it up, out and back over the teeth (two of the three artists). Kept to the
    # upper lip ("own_lip") it fits all three better, but with AU16's kept to the lower the lower lip
    # folds beside the corners in mixes of every unit on ICT (stress bench)
    "10": [("lip_upper", "LR", 0.03, (0.3, 1, -0.2), {"x_of": ("corner", 0.35)})],
    "12": [("corner", "LR", 0.04, (0.6, 1, -0.4))],
    # AU15 (depressor anguli oris): the corner pulled down and laterally from below it (ICT and RPM
    # draw it back too, but back, in AU mixes, ICT's lips go behind its teeth: stress bench)
    "15": [("corner", "LR", 0.02, (0.3, -1, 0), {"dy": -0.02})],
    # AU16 (depressor labii inferioris): the lower lip pulled down and back either side of the
    # mid-line, near it (a quarter of the mouth's half width), the lower lip only (the muscle inserts
    # in it); FACS's lateral pull is not in the artists' units
    "16": [("lip_lower_side", "LR", 0.025, (0, -1, -0.3), {"x_of": ("corner", 0.25), "own_lip": 0.02})],
    # AU17 (mentalis): FACS "pushes the chin boss upward" and with it the lower lip: a 0.3 share of
    # the lift on the lower lip, which stays below the slit (reaching across, or the lift centred
    # higher above the chin anchor, it pushes ICT's lower lip through the upper: stress bench)
    "17": [
        ("chin", "M", 0.014, (0, 1, 0.3)),
        ("lip_lower", "M", 0.006, (0, 1, 0.3), {"own_lip": 0.01}),
    ],
    # AU20 (risorius, platysma): the corners stretched laterally. ICT and RPM also draw them back
    # along the dental arch (back 0.8 of the pull fits both better), but back more than this, in AU
    # mixes ICT's lips go behind its teeth (stress bench)
    "20": [("corner", "LR", 0.04, (1, -0.2, -0.2))],
    # AU23 (orbicularis oris): both red margins thin toward the slit and are drawn in (FACS 2002
    # scores "tightening and narrowing" in both lips; the mouth barely shortens, so no corner term);
    # the total is the earlier 0.017 h split equally between the lips. No artist lowers the upper lip
    # (all three fit better drawn in only), but drawn in with less descent it goes behind ICT's teeth
    # in AU mixes (stress bench)
    "23": [
        ("lip_lower", "M", 0.0085, (0, 1, -0.5)),
        ("lip_upper", "M", 0.0085, (0, -1, -0.5)),
    ],
    # AU24: the lips press together; the lower lip, pushed by the chin, does most of the moving (the
    # chin boss bulges forward and up), the upper lip comes down a little
    "24": [
        ("lip_lower", "M", 0.015, (0, 1, 0.4)),
        ("chin", "M", 0.01, (0, 0.6, 0.5)),
        ("lip_upper", "M", 0.004, (0, -1, 0)),
    ],
    "25": [],
    "26": [],
    "45": [("lid_upper", "LR", 0.03, (0, -1, 0)), ("lid_lower", "LR", 0.01, (0, 1, 0))],
}
AUS = tuple(AU_FIELDS)

#: Three artists' amplitude of each unit over ours with no gain (the base fields and angles above):
#: ‖theirs‖ / ‖ours‖, whole-head displacement norms with rigid motion removed, ours posed on a rig
#: of the artist's own neutral head (20 facial bones). Artists, in order: ICT-FaceKit (its ARKit
#: shapes through emfacs.json's ``au_to_arkit``), Microsoft Rocketbox (its own FACS shapes,
#: ``AU_nn_*``), Ready Player Me (ARKit shapes, the same mapping). Measured by bench/bench_units.py
#: (bench/RESULTS_units.md), which also checks each gain leave-one-artist-out.
#: None: our rig cannot show the unit on that head (RPM's lid bones barely move its lid skin: the
#: AU5 and AU45 peaks there are a quarter of ICT's and Rocketbox's), so it gives no gain.
ARTIST_GAINS: dict[str, tuple] = {
    "1": (1.5103, 1.5357, 3.1674), "2": (2.1059, 2.2274, 1.9202), "4": (1.6906, 3.2572, 1.525),
    "5": (2.3476, 1.6129, None), "6": (1.917, 2.2881, 1.6975), "7": (1.2394, 1.5998, 1.3164),
    "9": (1.5047, 0.6371, 0.6472), "10": (1.2299, 0.1412, 1.0319), "12": (1.5315, 0.4387, 1.7075),
    "15": (1.1908, 0.9615, 1.4567), "16": (1.5759, 1.3466, 2.1944), "17": (5.1115, 3.7345, 2.4585),
    "20": (1.0721, 0.8856, 1.0002), "23": (2.2627, 4.9289, 3.5972), "24": (2.0107, 1.0866, 4.0378),
    "25": (0.8085, 0.2967, 0.9319), "26": (1.0838, 0.3326, 1.2481), "45": (1.6106, 1.2813, None),
}  # fmt: skip
#: Units whose amplitude geometry fixes, not the artists: AU45 closes the eye (the margins meet at
#: ``BLINK_MEET``) and AU7 already lifts the lower lid to that meeting line (``LID_TIGHTEN``): more
#: would pass it. The artists' larger norms there are the skin around the lids and the lashes.
GEOMETRIC_AUS = ("7", "45")
#: The most gain a unit may take: above it, at the artists' median, the unit crosses the lips or
#: folds skin in mixes where at the cap it does not, which the poses' own guard
#: (:func:`facebones.limits.unfold`) can only mend by bringing the whole mix back toward rest, and
#: which engines, clamping to the joint boxes only, would show; a safety bound, not a fit to any
#: shape. Measured with and without each cap on the stress bench's heads and mixes
#: (bench/bench_units.py --caps: RESULTS_units.md, "Stress caps"). AU17 pushes the lower lip up into
#: the upper and AU23 draws the two together: the artists' lips interpenetrate there, ours must stay
#: sealed; at the median (3.7, 3.6) each alone crosses the lips of ICT, Lee Perry-Smith, Rocketbox
#: and RPM (the guard keeps 0.11-0.37 of it), so they keep the FACS base. At the median AU12 (1.53)
#: folds skin in 14 more of Lee Perry-Smith's 500 mixes and 56 more of RPM's than at 1.25, AU24
#: (2.01) in 8 more of Rocketbox's than at 1.5, AU16 (1.58) in 17 more of RPM's and AU10 (1.03) in
#: one more of RPM's than at 1.
STRESS_CAP = {"17": 1.0, "23": 1.0, "12": 1.25, "10": 1.0, "24": 1.5, "16": 1.0}
#: The units whose lid-bone share takes their gain: AU5's raise (the levator has room above the
#: margin). The lower lid's shares stop at the blink's meeting line (AU7 reaches it, AU6 two thirds of
#: it: more would pass the upper lid's margin in a blink) and AU4's is a trace, so AU6's and AU4's
#: gains scale their skin fields only.
LID_GAINED = ("5",)
#: The jaw's units take their gain in the angles (JAW_DROP_DEG, LIPS_PART_DEG), not as a weight.
JAW_AUS = ("25", "26")


def artist_gain(gains) -> float:
    """The convention from artists' gains: their median (one artist far off the others does not set
    it; of two, their geometric mean); None (not measured) is left out, and none gives 1.

    Examples
    --------
    >>> artist_gain((1.5315, 0.4021, 1.8076)), round(artist_gain((1.0, 4.0)), 6)
    (1.5315, 2.0)
    """
    g = np.sort(np.asarray([x for x in gains if x is not None], float))
    if len(g) == 0:
        return 1.0
    if len(g) % 2:
        return float(g[len(g) // 2])
    return float(np.sqrt(g[len(g) // 2 - 1] * g[len(g) // 2]))


#: The artists' columns of ``ARTIST_GAINS``.
ARTISTS = ("ict", "rocketbox", "rpm")


def unit_gains(artists=ARTISTS) -> tuple[dict, float, float]:
    """The units' convention from some of the artists: the weight each unit's intensity is
    multiplied by when posed (:func:`pose_arrays`), :func:`artist_gain` of their ``ARTIST_GAINS``
    (1 for ``GEOMETRIC_AUS`` and ``JAW_AUS``; at most ``STRESS_CAP``), and the jaw drop and lips
    part angles (degrees) at intensity 1, the FACS angles by their gains. The bench holds one
    artist out with it.

    Examples
    --------
    >>> g, jaw, lips = unit_gains(("ict", "rpm"))
    >>> g["45"], round(g["4"], 2), g["12"], round(jaw, 1)
    (1.0, 1.61, 1.25, 11.6)
    """
    cols = [ARTISTS.index(a) for a in artists]

    def gain(au):
        return artist_gain([ARTIST_GAINS[au][c] for c in cols])

    weights = {
        au: 1.0 if au in GEOMETRIC_AUS + JAW_AUS else round(min(gain(au), STRESS_CAP.get(au, np.inf)), 3)
        for au in AUS
    }
    return weights, round(JAW_DROP_FACS_DEG * gain("26"), 2), round(LIPS_PART_FACS_DEG * gain("25"), 2)


#: The weight of each unit's intensity (:func:`unit_gains` of all three artists; AU5 of ICT and
#: Rocketbox, 1.95), and AU26 and AU25 at intensity 1: the FACS angles by the median gain (ICT
#: 1.08, Rocketbox 0.33, RPM 1.25 → 10.8°; 0.81, 0.30, 0.93 → 3.2°).
AU_GAIN, JAW_DROP_DEG, LIPS_PART_DEG = unit_gains()
#: AU6's lift of the lower lid as a share of AU7's: their lower-lid amplitudes in AU_FIELDS.
CHEEK_LID = next(t[2] for t in AU_FIELDS["6"] if t[0] == "lid_lower") / next(
    t[2] for t in AU_FIELDS["7"] if t[0] == "lid_lower"
)


def load_recipes(path: str | Path = EMFACS) -> dict:
    """The EMFACS recipes: ``{"emotions": {name: {"aus": {au: w}}}, "au_to_arkit": {...}}``."""
    return json.loads(Path(path).read_text())


def face_anchors(rig) -> tuple[dict, float, float]:
    """Anchor points (head frame) of the face regions, the amplitude span h and the falloff σ.

    From the face stage (:class:`facebones.face.FaceFeatures`: anchors measured on the face's
    landmarks where it has them); a rig without a face stage falls back to proportions.
    """
    f = getattr(getattr(rig, "face", None), "features", None)
    if f is not None and f.anchors:
        return dict(f.anchors), float(f.h_au), SIGMA * float(f.ex)
    lm = rig.landmarks
    nose_y = float(rig.frame.to_frame(np.asarray(lm["nose_tip"])[None])[0, 1])
    ex, h = float(lm["eye_half_spacing"]), float(lm["face_height"])
    a = anchor_points(ex, float(lm["eye_height"]), float(lm["mouth_height"]), nose_y, h)
    return a, h, SIGMA * ex


def lid_closure(aus: dict) -> tuple[float, float]:
    """How far the upper and lower lid close for AU weights, as shares of the eye's opening (the
    angle between the margins at rest; negative opens): AU45 (blink) brings the margins together at
    ``BLINK_MEET`` of the opening above the lower margin (upper ``1 − BLINK_MEET``, lower
    ``BLINK_MEET``), AU5 raises the upper lid by ``LID_RAISE``, AU7 lifts the lower lid by
    ``LID_TIGHTEN`` and lowers the upper one by ``LID_LOWER_SLIGHT``, as AU4 does (the lowered brow
    pushes the eye cover fold down); AU6 (the orbital orbicularis: FACS "pushes the lower lid up")
    lifts the lower lid by ``LID_TIGHTEN`` in the ratio of the two units' lower-lid amplitudes in
    :data:`AU_FIELDS` (0.008 / 0.012 of h)."""
    blink, wide, tight, cheek, lower = (float(aus.get(k, 0.0)) for k in ("45", "5", "7", "6", "4"))
    return (
        blink * (1.0 - BLINK_MEET) - LID_RAISE * wide + LID_LOWER_SLIGHT * (tight + lower),
        blink * BLINK_MEET + LID_TIGHTEN * (tight + CHEEK_LID * cheek),
    )


def lid_angles(rig, aus: dict) -> dict:
    """Rotation (radians, about the head's x axis) of each lid joint for AU weights.

    Each lid turns by its :func:`lid_closure` share of the opening (the angle between the margins,
    ``upper_close_deg − lower_close_deg``: the two lids' turns that close it), so in a blink the
    margins meet. Bare eyeballs' lids do not turn (:func:`aperture_offsets`).
    """
    out = {}
    f_up, f_lo = lid_closure(aus)
    for side, g in rig.landmarks.get("lids", {}).items():
        if "upper_close_deg" not in g:
            continue
        opening = np.radians(g["upper_close_deg"] - g["lower_close_deg"])
        out[f"lid_upper_{side}"] = opening * f_up
        out[f"lid_lower_{side}"] = -opening * f_lo
    return out


def aperture_travel(lid: dict) -> float:
    """How far each lid of a bare eyeball slides from open to closed (head-frame units): half the
    eye's height less the closed line's (``landmarks["lids"][side]`` of kind bare eyeball)."""
    return 0.5 * (lid["aperture_top"] - lid["aperture_bottom"]) * (1.0 - lid["closed_share"])


def aperture_offsets(rig, aus: dict) -> dict:
    """Translation (head frame) of each bare eyeball's lid joints for AU weights.

    A bare eyeball (no lid skin) narrows instead: its upper half follows ``lid_upper``, its lower
    half ``lid_lower`` (weights linear in height). With no lids, what an AU changes is the eye's
    aperture (what FACS scores: "narrows" or "widens the eye aperture"), not which margin moves: the
    two halves close by the sum of the lids' :func:`lid_closure` shares of the opening,
    symmetrically about the eye's middle height, each by that share of the half height less
    ``APERTURE_CLOSED``. A blink leaves a line ``APERTURE_CLOSED`` of the eye high, AU5 opens the
    eye, and AU7's lifted lower lid narrows it without moving it up the face (the eye sliding up
    read as a look, and made the robot's anger look like its sad morph's raised lower lid: 0.37
    against 0.73).
    """
    out = {}
    f_up, f_lo = lid_closure(aus)
    share = f_up + f_lo
    for side, g in rig.landmarks.get("lids", {}).items():
        if "aperture_top" not in g:
            continue
        half = aperture_travel(g)
        out[f"lid_upper_{side}"] = np.array([0.0, -share * half, 0.0])
        out[f"lid_lower_{side}"] = np.array([0.0, share * half, 0.0])
    return out


#: Anchors on the mouth (lips, corners, chin): a head where the face stage found no mouth (a robot's
#: face plate) has nothing there to move, so the units' fields skip them and the jaw stays shut.
MOUTH_ANCHORS = ("corner", "lip_upper", "lip_lower", "lip_lower_side", "chin")
#: Anchors whose AU amplitudes are shares of the brow's height above the eye centre (not of h).
BROW_ANCHORS = ("brow_inner", "brow_outer")
#: The brow's height above the eye centre on an adult, as a share of h (about 20 mm of 20 cm); used
#: where a head's brow anchor does not sit above its eyes.
BROW_SPAN_PER_H = 0.1
#: |x| of the inner canthus over half the eye spacing: the intercanthal width (en–en, 31-33 mm) over
#: the interpupillary distance (60-63 mm) in adults (Farkas, Anthropometry of the Head and Face).
#: The brow units' taper to the eye line (the lid margin held by the levator) acts lateral of it.
INNER_CANTHUS_PER_EX = 0.52
#: Anchors on the skin the orbicularis oculi moves: the lids (its palpebral part) and the cheek
#: below the eye (its orbital part, AU6). Bare eyeballs (no lid skin: no orbicularis ring around
#: them; the eye itself narrows) skip them, so a robot's smile squints its eyes and leaves its
#: face plate still.
ORBIT_ANCHORS = ("lid_upper", "lid_lower", "cheek")

#: Lip anchors and the side of the mouth slit they lie on (+1 above, −1 below): a term with
#: ``"own_lip"`` in its ``where`` moves that lip only (see :func:`au_field`).
LIP_SIDE = {"lip_upper": 1.0, "lip_lower": -1.0, "lip_lower_side": -1.0}


def term_point(anchors: dict, h: float, anchor: str, where: dict) -> tuple[float, float]:
    """Where a field term acts: its anchor ``(|x|, y)``, moved by the term's ``where``: ``"x_of"``
    ``(name, share)`` puts |x| at that share of another anchor's |x|, ``"dy"`` shifts y by that
    share of h.

    Examples
    --------
    >>> term_point({"corner": (2.0, 0.0), "lip_upper": (0.0, 0.5)}, 10.0, "lip_upper",
    ...            {"x_of": ("corner", 0.5), "dy": -0.01})
    (1.0, 0.4)
    """
    ax, ay = anchors[anchor]
    if "x_of" in where:
        name, share = where["x_of"]
        ax = share * anchors[name][0]
    return float(ax), float(ay + where.get("dy", 0.0) * h)


def _slit(anchors: dict) -> float | None:
    """The mouth slit's height: midway between the lip anchors (measured on the lips)."""
    if "lip_upper" not in anchors or "lip_lower" not in anchors:
        return None
    return 0.5 * (anchors["lip_upper"][1] + anchors["lip_lower"][1])


def _lip_side(y: np.ndarray, slit: float, side: float, half_width: float) -> np.ndarray:
    """1 on a lip's side (``side``: +1 above) of the slit, 0 on the other, a smoothstep
    ``half_width`` (head-frame units) either side of it."""
    t = np.clip(0.5 + 0.5 * side * (y - slit) / half_width, 0.0, 1.0)
    return t * t * (3 - 2 * t)


def au_field(rig, aus: dict, P: np.ndarray, skin: bool = True) -> np.ndarray:
    """The AU displacement field (n, 3), head frame, at points P (n, 3) in the head frame.

    Each anchor contributes A · s · exp(−‖p_xy − a‖² / 2σ²) · u (s: the face height h, or the brow's
    height above the eye for the brow anchors); a mirrored anchor only moves its own side (x of the
    same sign), so the field is symmetric when the AUs are. On the skin, the brow anchors' terms
    fade by a smoothstep from the brow down to the eye line: the levator holds the upper lid's
    margin, so a brow unit stretches the skin between brow and lid and leaves the margin, the lashes
    and the eye socket in place; the fade holds over the lids only, lateral of the inner canthus
    (``INNER_CANTHUS_PER_EX``, by a smoothstep from the mid-line), so the skin of the nasal root,
    where there is no lid, moves in full. A term of one lip's muscle (``"own_lip"``: AU10's levator in the
    upper lip, AU16's depressor and AU17's mentalis in the lower) fades to nothing across the mouth
    slit (midway between the lip anchors), so it leaves the other lip, which the closed lips'
    Gaussians would otherwise drag along (AU10 lifted ICT's lower lip nine tenths as far as its upper,
    where ICT's artist lifts it a third). A term's centre is its anchor moved by its ``where``
    (:func:`term_point`). Anchors with nothing to act on are skipped: the mouth's on a head with no
    mouth found, the lids' and the cheek's around bare eyeballs, the brows' on the skin under
    floating brow parts (``skin=False``: the field at the brow parts themselves).
    """
    anchors, h, sigma = face_anchors(rig)
    ex = sigma / SIGMA
    y_eye = float(rig.landmarks["eye_height"])
    out = np.zeros((len(P), 3))
    lids = rig.landmarks.get("lids") or {}
    has_lids = bool(lids)
    mouth = rig.landmarks.get("mouth_found", True)
    # bare eyeballs have no lid skin around them, nor an orbicularis ring: the lid and cheek
    # anchors' fields have nothing to move (ORBIT_ANCHORS)
    bare = has_lids and all("aperture_top" in g for g in lids.values())
    # brows that float off the skin (a robot's brow bars) take the brow units alone
    f = getattr(getattr(rig, "face", None), "features", None)
    floating = skin and bool(getattr(f, "brows_float", False))
    slit = _slit(anchors)
    for au, w in aus.items():
        if has_lids and au in ("5", "45"):
            continue  # the lid bones do it
        for term in AU_FIELDS[au]:
            anchor, side, amp, d = term[:4]
            where = term[4] if len(term) > 4 else {}
            if (
                (not mouth and anchor in MOUTH_ANCHORS)
                or (bare and anchor in ORBIT_ANCHORS)
                or (floating and anchor in BROW_ANCHORS)
            ):
                continue
            ax, ay = term_point(anchors, h, anchor, where)
            span = h
            if anchor in BROW_ANCHORS:
                span = ay - y_eye if ay - y_eye > 0.5 * BROW_SPAN_PER_H * h else BROW_SPAN_PER_H * h
            d = np.asarray(d, float)
            for sgn in (1.0, -1.0) if side == "LR" else (0.0,):
                r2 = (P[:, 0] - sgn * ax) ** 2 + (P[:, 1] - ay) ** 2
                g = np.exp(-r2 / (2 * sigma**2))
                if sgn:
                    g = g * (np.sign(P[:, 0]) == sgn)
                if skin and anchor in BROW_ANCHORS:  # the lids' margins stay: taper to the eye line
                    t = np.clip((P[:, 1] - y_eye) / (ay - y_eye), 0.0, 1.0) if ay > y_eye else 1.0
                    # ... over the lids only: medial to the inner canthus (the nasal root) there is
                    # no lid margin to hold, and the brow units move the skin in full
                    m = np.clip(np.abs(P[:, 0]) / (INNER_CANTHUS_PER_EX * ex), 0.0, 1.0)
                    g = g * (1.0 - m * m * (3 - 2 * m) * (1.0 - t * t * (3 - 2 * t)))
                if slit is not None and "own_lip" in where:  # one lip's muscle: not across the slit
                    g = g * _lip_side(P[:, 1], slit, LIP_SIDE[anchor], where["own_lip"] * h)
                out += float(w) * amp * span * g[:, None] * (d * np.array([sgn if sgn else 1.0, 1.0, 1.0]))
    return out


def au_offsets(rig, aus: dict) -> tuple[np.ndarray, float]:
    """Bone translations (b, 3) in the head frame and the jaw angle (radians) for AU weights.

    The AU field is defined on the face surface (:func:`au_field` at the face-mask vertices);
    the facial bones' translations t are its least-squares fit through the rig's own weights,

        min_t Σ_v ‖Σ_j w_vj t_j − d(v)‖² + λ ‖t‖²,

    so each AU is realised as well as the bones allow (a first version moved each bone by the
    field at the bone itself, which lost what fell between bones: mean emotion cosine 0.72).

    Parameters
    ----------
    rig : Rig
    aus : dict
        ``{au: intensity}`` with AU keys from :data:`AUS` (strings) and intensities in [0, 1].
    """
    sk = rig.skeleton
    fac = np.flatnonzero(sk.facial)
    off = np.zeros((len(sk.names), 3))
    # AU25 and AU26 are one movement here, the mandible lowered (AU25's field is empty: its lips
    # part by a small jaw drop, which AU26 contains; FACS scores the usual jaw drop as 25+26), so
    # they do not add: the jaw takes the larger opening (a sum opened the jaw to 14° in AU mixes,
    # past AU26's own 10°, and folded ICT's skin beside the mouth corners)
    jaw = float(
        max(
            np.radians(JAW_DROP_DEG) * float(aus.get("26", 0.0)),
            np.radians(LIPS_PART_DEG) * float(aus.get("25", 0.0)),
        )
    ) * bool(rig.landmarks.get("mouth_found", True))
    system = _au_system(rig)
    if system is None:
        return off, jaw
    face, P, A, G = system
    fields = [au_field(rig, {au: w}, P) for au, w in aus.items()]
    T = np.zeros_like(P)
    for f_au in fields:  # the mix's field (au_field(rig, aus, P) to rounding: each unit summed first)
        T += f_au
    if not T.any():
        return off, jaw
    # only the bones the field reaches move: a bone whose weighted share of a unit's field is below
    # ACTIVE_SHARE of the largest, or where that field at the skin the bone leads is below
    # CORE_SHARE of its peak, stays put for that unit, so a brow unit leaves the chin still (a cheek
    # bone whose skin reaches up to the eye corner would otherwise take a share of a brow unit and
    # drag the jaw line). In a mix each unit keeps its own bones (judged on the whole mix's peak,
    # anger's lip tightener fell below half the brows' field and its lip bones stayed put).
    core = A.argmax(1)  # each face vertex's strongest facial bone
    active = np.zeros(len(fac), bool)
    for f_au in fields:
        mag = np.linalg.norm(f_au, axis=1)
        if not mag.any():
            continue
        reach = A.T @ mag
        at_core = np.zeros(len(fac))
        np.maximum.at(at_core, core, mag)
        active |= (reach > ACTIVE_SHARE * reach.max()) & (at_core > CORE_SHARE * mag.max())
    sub = np.ix_(active, active)
    off[fac[active]] = np.linalg.solve(G[sub], A[:, active].T @ T)
    return off, jaw


def _au_system(rig):
    """The rig's least-squares system for AU fits (face vertices, their head-frame positions, the
    facial bones' weights A and AᵀA + λI), built once per rig."""
    cached = rig.__dict__.get("_au_system")
    if cached is not None:
        return cached
    sk = rig.skeleton
    fac = np.flatnonzero(sk.facial)
    face = np.flatnonzero(rig.facial_group >= 0)
    if len(face) == 0 or len(fac) == 0:
        return None
    if len(face) > FIT_ROWS:  # a dense scan: every k-th face vertex fits the bones as well
        face = face[:: -(-len(face) // FIT_ROWS)]
    P = rig.frame.to_frame(rig.V[face])
    A = dense_from_top(rig.joints[face], rig.weights[face], len(sk.names))[:, fac]
    G = A.T @ A
    G[np.diag_indices_from(G)] += FIT_RIDGE * np.trace(G) / len(fac)
    system = (face, P, A, G)
    rig.__dict__["_au_system"] = system
    return system


def pose_arrays(rig, aus: dict) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations (b, 4) xyzw and local translations (b, 3) in input coordinates for AUs."""
    sk = rig.skeleton
    # the units' gains (AU_GAIN) scale the skin fields; of the lid bones' shares only AU5's raise
    # takes its gain (LID_GAINED)
    lids = {au: float(w) * (AU_GAIN.get(au, 1.0) if au in LID_GAINED else 1.0) for au, w in aus.items()}
    aus = {au: float(w) * AU_GAIN.get(au, 1.0) for au, w in aus.items()}
    off_f, jaw = au_offsets(rig, aus)
    R = rig.frame.R
    # a bone under the jaw moves with it: its offset is in the jaw's (rotated) space; fine for small angles
    off = off_f @ R
    rest_local = rest_offsets(rig.joint_positions, sk.parents)
    rot = np.tile([0.0, 0.0, 0.0, 1.0], (len(sk.names), 1))
    rot[sk.index("jaw")] = axis_angle_quat(R[0], jaw)  # about the head's x axis: positive opens the mouth
    for name, ang in lid_angles(rig, lids).items():
        rot[sk.index(name)] = axis_angle_quat(R[0], ang)  # positive turns the front of the eye downward
    for name, t in aperture_offsets(rig, lids).items():
        off[sk.index(name)] += t @ R
    for name, (q, t) in brow_motions(rig, aus).items():
        rot[sk.index(name)] = q
        off[sk.index(name)] = t
    return rot, rest_local + off


def brow_motions(rig, aus: dict) -> dict:
    """Rigid motion of each separate brow part: the rotation and translation (input coordinates)
    that best carry its vertices along the AU field (Kabsch about the brow bone), so AU1 lifts the
    inner end, AU2 the outer end and AU4 pulls the brow down and in, as on the skin."""
    from scipy.spatial.transform import Rotation

    out = {}
    f = getattr(getattr(rig, "face", None), "features", None)
    if f is None or not f.brows or not aus:
        return out
    R = rig.frame.R
    for side in f.brows:
        name = f"brow_{side}"
        if name not in rig.skeleton.names:
            continue
        j = rig.skeleton.index(name)
        mine = (rig.joints[:, 0] == j) & (rig.weights[:, 0] > 0.999)
        if mine.sum() < 3:
            continue
        pos = rig.frame.to_frame(rig.joint_positions[j][None])[0]
        P_mine = rig.frame.to_frame(rig.V[mine])
        X = P_mine - pos
        Y = X + au_field(rig, aus, P_mine, skin=False)
        xc, yc = X.mean(0), Y.mean(0)
        rot, _ = Rotation.align_vectors(Y - yc, X - xc)  # rot · (x − x̄) ≈ y − ȳ
        t_f = yc - rot.apply(xc)
        M = R.T @ rot.as_matrix() @ R  # the same rotation in input coordinates
        out[name] = (Rotation.from_matrix(M).as_quat(), t_f @ R)
    return out


def pose_displacement(rig, rot: np.ndarray, tr: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
    """Skinned displacement (input coordinates) of a pose: local rotations (b, 4) xyzw and local
    translations (b, 3), at all vertices or at ``rows``; the rest pose gives zeros."""
    from .kinematics import pose_globals, skin_vertices

    rows = slice(None) if rows is None else rows
    ibm = np.tile(np.eye(4), (len(rig.skeleton.names), 1, 1))
    ibm[:, :3, 3] = -rig.joint_positions
    G = pose_globals(rig.skeleton.parents, rig.joint_positions, rot, tr)
    V = rig.V[rows]
    return skin_vertices(V, rig.joints[rows], rig.weights[rows], G, ibm) - V
