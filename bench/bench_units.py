"""Action units across three artists: each AU's amplitude and shape, ours against theirs.

Run: .venv/bin/python bench/bench_units.py  (writes bench/RESULTS_units.md; about 1 min)
     .venv/bin/python bench/bench_units.py --caps  (its stress-cap section only; about 10 min)

Three artists' versions of the same units, each on its own head (the npz are on head.obj's
vertices, ``neutral`` = head.obj; checked below):

- ICT-FaceKit (``ict-facekit/blendshapes.npz``), each AU through ``au_to_arkit`` in
  ``facebones/data/emfacs.json`` (the mapping the emotion references are built with);
- Microsoft Rocketbox (``rocketbox-female-adult-01/facs.npz``), its own ``AU_nn_*`` shapes
  (both sides); its ``arkit.npz`` through the same mapping is listed too, as the source of its
  emotion references;
- Ready Player Me (``rpm-template-xr/arkit.npz``) through the same mapping.

For every AU and head: ours = the AU at intensity 1 posed on a rig of the neutral head
(``units.pose_arrays``, skinned), theirs = the artist's shape; both with the whole head's rigid
motion removed (Kabsch). Amplitude = ‖D‖ (all vertices, the norm the emotion bench's amplitude
ratio uses) and the peak (99.5th percentile of the vertex displacements) as a share of the face
height h (the rig's AU span). Gain g = ‖theirs‖ / ‖ours‖ with the units' gains off (the FACS base
fields); leave-one-artist-out: the geometric mean of two artists' gains applied to the third.
Shape: each unit's field rule (``field_variants``) has its parameters chosen on two artists and is
scored on the third (``shape_section``); the fields and gains so chosen without each artist are
written to ``units_held_out.json`` (``held_out`` poses them: the emotion bench's held-out rows) and
every variant's cosines to ``units_variants.json``.
"""

from __future__ import annotations

import json
import os
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_emotions import cos, remove_rigid  # noqa: E402

from facebones import arkit as K  # noqa: E402
from facebones import units as U  # noqa: E402
from facebones.io import load_mesh  # noqa: E402
from facebones.pipeline import rig  # noqa: E402

CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
HEADS = {
    "ict": ("ict-facekit/generic_neutral_mesh.obj", "ict-facekit/blendshapes.npz"),
    "rocketbox": ("rocketbox-female-adult-01/head.obj", "rocketbox-female-adult-01/facs.npz"),
    "rpm": ("rpm-template-xr/head.obj", "rpm-template-xr/arkit.npz"),
}
ARTISTS = tuple(HEADS)
ROCKETBOX_ARKIT = "rocketbox-female-adult-01/arkit.npz"
#: Each unit's field and gain as chosen without one artist (:func:`shape_section` writes it,
#: :func:`held_out` reads it).
HELD_OUT_FIELDS = HERE / "units_held_out.json"
#: Rocketbox's FACS shape for each of our AUs (the bilateral one).
ROCKETBOX_AU = {
    "1": "AU_01_InnerBrowRaiser", "2": "AU_02_OuterBrowRaiser", "4": "AU_04_BrowLowerer",
    "5": "AU_05_UpperLidRaiser", "6": "AU_06_CheekRaiser", "7": "AU_07_LidTightener",
    "9": "AU_09_NoseWrinkler", "10": "AU_10_UpperLipRaiser", "12": "AU_12_LipCornerPuller",
    "15": "AU_15_LipCornerDepressor", "16": "AU_16_LowerLipDepressor", "17": "AU_17_ChinRaiser",
    "20": "AU_20_LipStretcher", "23": "AU_23_LipTightener", "24": "AU_24_LipPressor",
    "25": "AU_25_LipsPart", "26": "AU_26_JawDrop", "45": "AU_45_Blink",
}  # fmt: skip
#: (head, AU) our rig cannot show there, so it gives no gain: RPM's lid bones barely move its lid
#: skin (base AU5 and AU45 peaks a quarter of ICT's and Rocketbox's; the table shows them).
RIG_CANNOT = {("rpm", "5"), ("rpm", "45")}
PEAK_Q = 99.5  # percentile of the vertex displacements taken as the peak (one stray vertex is not it)


def arkit_deltas(npz) -> dict:
    """ARKit name → (n, 3) delta for an npz with ``names``/``deltas`` (ICT's ``_L``/``_R`` spelling
    as ``Left``/``Right``; ICT also splits browInnerUp, which ARKit does not)."""

    def name(n: str) -> str:
        return n[:-2] + {"_L": "Left", "_R": "Right"}[n[-2:]] if n[-2:] in ("_L", "_R") else n

    return {name(str(n)): np.asarray(d, float) for n, d in zip(npz["names"], npz["deltas"], strict=True)}


def mapped(shapes: dict, recipe: dict) -> np.ndarray:
    """An AU as the weighted sum of ARKit shapes (a name without a side takes both sides)."""
    out = 0.0
    for name, w in recipe.items():
        hits = [n for n in (name, name + "Left", name + "Right") if n in shapes]
        assert hits, f"no shape for {name}"
        out = out + w * sum(shapes[n] for n in hits)
    return out


def artist_units(head: str) -> dict:
    """AU → the artist's (n, 3) displacement on head.obj's vertices."""
    npz = np.load(CORPUS / HEADS[head][1])
    if head == "rocketbox":
        names = [str(n) for n in npz["names"]]
        return {au: np.asarray(npz["deltas"][names.index(s)], float) for au, s in ROCKETBOX_AU.items()}
    shapes = arkit_deltas(npz)
    recipes = U.load_recipes()["au_to_arkit"]
    return {au: mapped(shapes, recipes[au]) for au in U.AUS}


@contextmanager
def convention(weights: dict, jaw_deg: float, lips_deg: float):
    """The units' gains (``units.AU_GAIN``) and jaw angles set while inside."""
    old = dict(U.AU_GAIN), U.JAW_DROP_DEG, U.LIPS_PART_DEG
    U.AU_GAIN.clear()
    U.AU_GAIN.update({au: float(weights.get(au, 1.0)) for au in old[0]})
    U.JAW_DROP_DEG, U.LIPS_PART_DEG = jaw_deg, lips_deg
    try:
        yield
    finally:
        U.AU_GAIN.clear()
        U.AU_GAIN.update(old[0])
        U.JAW_DROP_DEG, U.LIPS_PART_DEG = old[1], old[2]


def base():
    """No gains: the FACS base fields and angles."""
    return convention({}, U.JAW_DROP_FACS_DEG, U.LIPS_PART_FACS_DEG)


@contextmanager
def held_out(artist: str, shapes: bool = True):
    """The convention from the other two artists: their gains (``units.unit_gains``) and, with
    ``shapes``, each unit's field variant they choose and its gain from them (``HELD_OUT_FIELDS``,
    written by :func:`shape_section`; the fields in force where that file is missing)."""
    weights, jaw, lips = U.unit_gains(tuple(a for a in U.ARTISTS if a != artist))
    fields = {}
    if shapes and HELD_OUT_FIELDS.exists():
        fields = json.loads(HELD_OUT_FIELDS.read_text())[artist]
        for au, f in fields.items():
            g = U.artist_gain(f["gains"])
            weights[au] = round(min(g, U.STRESS_CAP.get(au, np.inf)), 3)
    old = {au: U.AU_FIELDS[au] for au in fields}
    with convention(weights, jaw, lips):
        try:
            for au, f in fields.items():
                U.AU_FIELDS[au] = [tuple(t) for t in f["terms"]]
            yield
        finally:
            U.AU_FIELDS.update(old)


def effective(weights: dict, jaw_deg: float, lips_deg: float) -> dict:
    """AU → the gain a convention gives each unit (the jaw's as its angle over FACS's)."""
    out = dict(weights)
    out["26"], out["25"] = jaw_deg / U.JAW_DROP_FACS_DEG, lips_deg / U.LIPS_PART_FACS_DEG
    return out


def our_units(r, aus=U.AUS) -> dict:
    """AU → our skinned displacement (n, 3) at intensity 1, rigid motion removed."""
    out = {}
    for au in aus:
        D = U.pose_displacement(r, *U.pose_arrays(r, {au: 1.0}))
        out[au] = remove_rigid(r.V, D)
    return out


def peak(D: np.ndarray) -> float:
    return float(np.percentile(np.linalg.norm(D, axis=1), PEAK_Q))


def anchor_means(r, D: np.ndarray, au: str) -> list:
    """For each anchor term of an AU: the artist's Gaussian-weighted mean displacement there
    (head frame, x as lateral-positive on a mirrored anchor) as shares of h, on face vertices."""
    anchors, h, sigma = U.face_anchors(r)
    face = np.flatnonzero(r.facial_group >= 0)
    P = r.frame.to_frame(r.V[face])
    Dh = D[face] @ r.frame.R.T
    out = []
    for term in U.AU_FIELDS[au]:
        anchor, side = term[:2]
        ax, ay = U.term_point(anchors, h, anchor, term[4] if len(term) > 4 else {})
        acc, wsum = np.zeros(3), 0.0
        for sgn in (1.0, -1.0) if side == "LR" else (0.0,):
            g = np.exp(-((P[:, 0] - sgn * ax) ** 2 + (P[:, 1] - ay) ** 2) / (2 * sigma**2))
            if sgn:
                g = g * (np.sign(P[:, 0]) == sgn)
            m = (g[:, None] * Dh).sum(0)
            if sgn:
                m[0] *= sgn
            acc += m
            wsum += g.sum()
        out.append((anchor, acc / max(wsum, 1e-30) / h))
    return out


#: The fields as they were developed on ICT alone (before the cross-artist shape check below): the
#: "before" of that check.
FIELDS_BEFORE: dict = {
    "2": [("brow_outer", "LR", 0.35, (0, 1, 0))],
    "6": [("cheek", "LR", 0.025, (0, 1, 0.3)), ("lid_lower", "LR", 0.008, (0, 1, 0))],
    "9": [("nose", "LR", 0.03, (0, 1, 0.2)), ("lip_upper", "M", 0.01, (0, 1, 0))],
    "10": [("lip_upper", "M", 0.03, (0, 1, 0.2))],
    "12": [("corner", "LR", 0.04, (0.6, 1, -0.4))],
    "15": [("corner", "LR", 0.02, (0.1, -1, 0))],
    "16": [("lip_lower_side", "LR", 0.025, (0.3, -1, 0.0))],
    "17": [("chin", "M", 0.02, (0, 1, 0.3))],
    "20": [("corner", "LR", 0.04, (1, -0.2, -0.2))],
    "23": [("lip_lower", "M", 0.0085, (0, 1, -0.5)), ("lip_upper", "M", 0.0085, (0, -1, -0.5))],
    "24": [
        ("lip_lower", "M", 0.015, (0, 1, 0.4)), ("chin", "M", 0.01, (0, 0.6, 0.5)),
        ("lip_upper", "M", 0.004, (0, -1, 0)),
    ],
}  # fmt: skip
#: Half widths (shares of h) of the fade across the mouth slit tried for a one-lip muscle's terms
#: (None: the term's Gaussian reaches across the closed lips, as before).
OWN_LIP = (None, 0.005, 0.01, 0.02)


def _lip(where: dict, w) -> dict:
    return dict(where) if w is None else {**where, "own_lip": w}


def field_variants() -> dict:
    """AU → {variant name: field terms}: each unit's rule from FACS / anatomy with its parameters on
    a small grid (FACS = Ekman, Friesen & Hager 2002, the AU's description):

    - AU2 (frontalis, lateral part): the outer brow drawn up and, following the forehead, out and back.
    - AU6 (orbicularis oculi, orbital part): the cheek anchor's height and the lift's forward share.
    - AU9 (levator labii superioris alaeque nasi): FACS "lowers the medial portion of the brows" and
      raises the upper lip: a term at the inner brow, downwards, and the lip term on the upper lip only.
    - AU10 (levator labii superioris): it inserts in the upper lip lateral to the philtrum and raises
      that lip (the lower lip is another muscle's): the anchor's |x| as a share of the corner's, the
      lateral and forward shares, and whether the term stops at the slit.
    - AU12 (zygomaticus major): the corner's pull, lateral and back shares along the muscle's line.
    - AU15 (depressor anguli oris): the corner pulled down, laterally and back.
    - AU16 (depressor labii inferioris): the lower lip pulled down and out, either side of the
      mid-line: the anchor's |x| and height, its lateral and forward shares, the lower lip only.
    - AU17 (mentalis): "pushes the chin boss up" and with it the lower lip: the anchor's height
      between chin and lower lip, a lip share, the forward share.
    - AU20 (risorius, platysma): the corners stretched laterally; the back share (the corner follows
      the dental arch).
    - AU23, AU24 (orbicularis oris: both lips): the upper lip's direction.
    """
    V: dict = {}
    V["2"] = {
        f"lat {lat} z {z}": [("brow_outer", "LR", 0.35, (lat, 1, z))]
        for lat in (0.0, 0.2, 0.4)
        for z in (0.0, -0.2)
    }
    V["6"] = {
        f"dy {dy} z {z}": [
            ("cheek", "LR", 0.025, (0, 1, z), {"dy": dy}),
            ("lid_lower", "LR", 0.008, (0, 1, 0)),
        ]
        for dy in (-0.03, 0.0, 0.03)
        for z in (0.0, 0.3)
    }
    V["9"] = {
        f"brow {b} lip {lip} own {w}": [("nose", "LR", 0.03, (0, 1, 0.2))]
        + ([("lip_upper", "M", lip, (0, 1, 0), _lip({}, w))] if lip else [])
        + ([("brow_inner", "LR", b, (-0.3, -1, 0))] if b else [])
        for b in (0.0, 0.1, 0.2)
        for lip in (0.0, 0.01)
        for w in ((None, 0.01) if lip else (None,))
    }
    V["10"] = {
        f"x {x} lat {lat} z {z} own {w}": [
            ("lip_upper", "LR", 0.03, (lat, 1, z), _lip({"x_of": ("corner", x)}, w))
            if x
            else ("lip_upper", "M", 0.03, (0, 1, z), _lip({}, w))
        ]
        for x in (0.0, 0.35, 0.6)
        for lat in (0.0, 0.3)
        for z in (0.2, -0.2)
        for w in OWN_LIP
        if x or not lat
    }
    V["12"] = {
        f"lat {lat} z {z}": [("corner", "LR", 0.04, (lat, 1, z))]
        for lat in (0.6, 0.9)
        for z in (-0.2, -0.4, -0.7)
    }
    V["15"] = {
        f"lat {lat} z {z} dy {dy}": [("corner", "LR", 0.02, (lat, -1, z), {"dy": dy})]
        for lat in (0.1, 0.3, 0.5)
        for z in (0.0, -0.3)
        for dy in (0.0, -0.02)
    }
    V["16"] = {
        f"x {x} dy {dy} lat {lat} z {z} own {w}": [
            ("lip_lower_side", "LR", 0.025, (lat, -1, z), _lip({"x_of": ("corner", x), "dy": dy}, w))
        ]
        for x in (0.25, 0.4, 0.55)
        for dy in (0.0, -0.02)
        for lat in (0.0, 0.3)
        for z in (0.0, -0.3)
        for w in OWN_LIP
    }
    V["17"] = {
        f"dy {dy} lip {q} z {z} own {w}": [("chin", "M", 0.02 * (1 - q), (0, 1, z), {"dy": dy})]
        + ([("lip_lower", "M", 0.02 * q, (0, 1, z), _lip({}, w))] if q else [])
        for dy in (0.0, 0.02, 0.04)
        for q in (0.0, 0.3)
        for z in (0.3, 0.6)
        for w in ((None, 0.01) if q else (None,))
    }
    V["20"] = {
        f"y {y} z {z}": [("corner", "LR", 0.04, (1, y, z))] for y in (-0.2, -0.5) for z in (-0.2, -0.5, -0.8)
    }
    for au in ("23", "24"):  # the upper lip's term: down (before), drawn in only, or up
        rest = [t for t in FIELDS_BEFORE[au] if t[0] != "lip_upper"]
        _, _, up, d = next(t for t in FIELDS_BEFORE[au] if t[0] == "lip_upper")
        V[au] = {
            f"upper lip y {uy}": rest + [("lip_upper", "M", up, (d[0], uy, d[2]))] for uy in (-1, -0.5, 0, 1)
        }
    for au, f in FIELDS_BEFORE.items():  # the field before, by name
        V[au]["before"] = f
    return V


def variant_scores(r, theirs: dict, variants: dict) -> dict:
    """AU → variant → (cosine of ours (now) to theirs, ‖ours with no gain‖), on one head."""
    out = {}
    for au, vs in variants.items():
        old = U.AU_FIELDS[au]
        out[au] = {}
        try:
            for name, terms in vs.items():
                U.AU_FIELDS[au] = terms
                c = cos(our_units(r, (au,))[au], theirs[au])
                with base():
                    n = float(np.linalg.norm(our_units(r, (au,))[au]))
                out[au][name] = (c, n)
        finally:
            U.AU_FIELDS[au] = old
    return out


#: A variant replaces the field before only when its mean cosine is higher by more than this (the
#: grids' neighbouring variants differ by about as much: below it a choice is noise).
CHOOSE_MARGIN = 0.01


def stress_safe(au: str, terms: list) -> bool:
    """Variants the stress bench (bench_stress.py: 500 AU mixes on ICT) rules out, whatever the
    artists say: AU10 kept to the upper lip (with AU16 kept to the lower, the lower lip folds beside
    the corners in mixes of every unit); AU17's lift centred above the chin anchor, or its lip share
    reaching across the slit (alone, either pushes the lower lip through the upper); AU23's upper lip
    drawn in with less than its full descent (y above −1: it goes back behind ICT's teeth), AU9
    without its lift of the upper lip, or with it kept to that lip, and the corners drawn back in AU15
    or further back than before in AU20 (each the same, in 1-3 of the 500 mixes)."""
    where = [t[4] if len(t) > 4 else {} for t in terms]
    if au == "10":
        return not any("own_lip" in w for w in where)
    if au == "17":
        return all(
            (t[0] != "chin" or w.get("dy", 0) <= 0) and (t[0] != "lip_lower" or "own_lip" in w)
            for t, w in zip(terms, where, strict=True)
        )
    if au == "15":
        return all(t[3][2] >= 0 for t in terms)
    if au == "20":
        return terms == FIELDS_BEFORE["20"]
    if au == "9":
        return any(t[0] == "lip_upper" and "own_lip" not in w for t, w in zip(terms, where, strict=True))
    if au == "23":
        return all(t[0] != "lip_upper" or t[3][1] <= -1 for t in terms)
    return True


def choose(scores: dict, au: str, artists, variants: dict) -> str:
    """The stress-safe variant with the highest mean cosine over some artists
    (``scores[artist][au][name]``), if it beats the field before by more than ``CHOOSE_MARGIN``;
    else ``"before"``."""

    def mean(n):
        return float(np.mean([scores[a][au][n][0] for a in artists]))

    best = max((n for n in scores[artists[0]][au] if stress_safe(au, variants[au][n])), key=mean)
    return best if mean(best) > mean("before") + CHOOSE_MARGIN else "before"


def shape_section(res: dict) -> list:
    """Each unit's field chosen on two artists and checked on the third; writes HELD_OUT_FIELDS (the
    fields and gains the other two choose, for ``held_out``)."""
    variants = field_variants()
    scores = {a: variant_scores(res[a]["rig"], res[a]["theirs"], variants) for a in ARTISTS}
    # Rocketbox's ARKit shapes (its emotion references' source), never used for a choice
    rb = res["rocketbox"]["rig"]
    shapes, rec = arkit_deltas(np.load(CORPUS / ROCKETBOX_ARKIT)), U.load_recipes()["au_to_arkit"]
    rb_arkit = {au: remove_rigid(rb.V, mapped(shapes, rec[au])) for au in variants}
    inforce = {au: {"in force": U.AU_FIELDS[au]} for au in variants}
    check = variant_scores(rb, rb_arkit, {au: {**variants[au], **inforce[au]} for au in variants})
    held: dict = {a: {} for a in ARTISTS}
    lines = [
        "\n## Shape, leave one artist out: each field's rule chosen on two artists, checked on the third\n",
        "For each unit a rule from FACS / anatomy with a few parameters on a grid "
        "(`bench_units.field_variants`, its docstring names the rule). Held out X: the variant with the "
        "highest mean cosine on the other two artists (of those the stress bench allows, "
        "`bench_units.stress_safe`), scored on X; *before* = the field as developed on "
        "ICT alone (`FIELDS_BEFORE`). *all three* = the variant of the highest mean over the three "
        "where the held-out changes of its rotations sum above 0, else the field before (what "
        "`units.AU_FIELDS` carries: a development-set choice on every head). Cosines of ours (now) to "
        "theirs, all vertices, rigid motion removed.\n",
        "| AU | "
        + " | ".join(f"held out {a}: before → chosen" for a in ARTISTS)
        + " | all three | in force | rocketbox arkit: before → held-out choice / in force |",
        "|---" * (4 + len(ARTISTS)) + "|",
    ]
    diffs = []
    for au in variants:
        cells, gain = [], 0.0
        for a in ARTISTS:
            others = tuple(b for b in ARTISTS if b != a)
            v = choose(scores, au, others, variants)
            b, c = scores[a][au]["before"][0], scores[a][au][v][0]
            diffs.append(c - b)
            gain += c - b
            cells.append(f"{b:.2f} → **{c:.2f}** ({v})")
            gains = []
            for o in others:
                if (o, au) in RIG_CANNOT:
                    continue
                gains.append(res[o]["units"][au]["theirs_norm"] / max(scores[o][au][v][1], 1e-30))
            held[a][au] = {"variant": v, "terms": variants[au][v], "gains": gains}
        allv = choose(scores, au, ARTISTS, variants)
        if gain <= 0:  # the rule does not hold on the artists left out: the field stays
            allv = "before"
        now = " / ".join(f"{res[a]['units'][au]['cos']:.2f}" for a in ARTISTS)
        ck = check[au]
        rbc = (
            f"{ck['before'][0]:.2f} → {ck[held['rocketbox'][au]['variant']][0]:.2f} / {ck['in force'][0]:.2f}"
        )
        lines.append(f"| {au} | " + " | ".join(cells) + f" | {allv} | {now} | {rbc} |")
    lines.append(
        f"\nHeld-out change over the {len(diffs)} (unit, artist) pairs: median {np.median(diffs):+.3f}, "
        f"{sum(d > 0.01 for d in diffs)} up by more than 0.01, {sum(d < -0.01 for d in diffs)} down by more "
        "than 0.01. *in force* = `units.AU_FIELDS` as posed in the tables above (ict / rocketbox / rpm). "
        "*rocketbox arkit* = the cosine to Rocketbox's ARKit shapes through `au_to_arkit` (the source of its "
        "emotion references; no choice read them): the field before, the one chosen without Rocketbox, the "
        "one in force.\n"
    )
    HELD_OUT_FIELDS.write_text(json.dumps(held, indent=1) + "\n")
    grid = {
        a: {au: {n: round(v[0], 4) for n, v in d.items()} for au, d in scores[a].items()} for a in ARTISTS
    }
    (HERE / "units_variants.json").write_text(json.dumps(grid, indent=1) + "\n")
    return lines


def measure() -> dict:
    res = {}
    for head, (obj, npz_path) in HEADS.items():
        m = load_mesh(CORPUS / obj)
        neutral = np.load(CORPUS / npz_path)["neutral"]
        assert np.allclose(neutral, m.V, atol=1e-4), f"{npz_path} is not on {obj}'s vertices"
        r = rig(m.V, m.parts, n_bones=20)
        h = U.face_anchors(r)[1]
        theirs = {au: remove_rigid(r.V, d) for au, d in artist_units(head).items()}
        with base():
            base_d = our_units(r)
        now = our_units(r)
        row = {}
        for au in U.AUS:
            row[au] = {
                "theirs_norm": float(np.linalg.norm(theirs[au])),
                "base_norm": float(np.linalg.norm(base_d[au])),
                "now_norm": float(np.linalg.norm(now[au])),
                "theirs_peak": peak(theirs[au]) / h,
                "base_peak": peak(base_d[au]) / h,
                "now_peak": peak(now[au]) / h,
                "cos": cos(now[au], theirs[au]),
                "anchors_theirs": [(a, v.tolist()) for a, v in anchor_means(r, theirs[au], au)],
                "anchors_base": [(a, v.tolist()) for a, v in anchor_means(r, base_d[au], au)],
            }
        extra = {}
        if head == "rocketbox":  # the emotion references' source on this head
            shapes = arkit_deltas(np.load(CORPUS / ROCKETBOX_ARKIT))
            rec = U.load_recipes()["au_to_arkit"]
            for au in U.AUS:
                t = remove_rigid(r.V, mapped(shapes, rec[au]))
                extra[au] = {
                    "norm": float(np.linalg.norm(t)),
                    "gain": float(np.linalg.norm(t)) / max(row[au]["base_norm"], 1e-30),
                    "cos": cos(now[au], t),
                    "cos_facs": cos(t, theirs[au]),
                }
        res[head] = {"h": h, "units": row, "rocketbox_arkit": extra, "rig": r, "theirs": theirs}
    return res


def geomean(x) -> float:
    return float(np.exp(np.mean(np.log(np.asarray(x, float)))))


def gain_table(res: dict) -> dict:
    """AU → per-artist gain ‖theirs‖ / ‖ours with the gains off‖ (None where our rig cannot show it)."""
    return {
        au: tuple(
            None
            if (a, au) in RIG_CANNOT
            else res[a]["units"][au]["theirs_norm"] / max(res[a]["units"][au]["base_norm"], 1e-30)
            for a in ARTISTS
        )
        for au in U.AUS
    }


ARKIT_HEADS = {
    "ict": ("ict-facekit/generic_neutral_mesh.obj", "ict-facekit/blendshapes.npz"),
    "rocketbox": ("rocketbox-female-adult-01/head.obj", ROCKETBOX_ARKIT),
    "rpm": ("rpm-template-xr/head.obj", "rpm-template-xr/arkit.npz"),
}
#: Shapes left out of the ARKit amplitudes: eye looks (ICT's move only its lids, ours turn the
#: eyeballs) and tongueOut (ICT has none; we have no tongue bone).
ARKIT_SKIP = tuple(n for n in K.ARKIT_NAMES if n.startswith("eyeLook")) + ("tongueOut",)
#: Shapes whose lids the lid bones set as the AUs do (arkit.LID_AU): geometric, no gain.
ARKIT_GEOMETRIC = tuple(n for n in K.ARKIT_NAMES if n.startswith(tuple(K.LID_AU)))


@contextmanager
def arkit_gain(g: dict):
    old = dict(K.ARKIT_GAIN)
    K.ARKIT_GAIN.clear()
    K.ARKIT_GAIN.update(g)
    try:
        yield
    finally:
        K.ARKIT_GAIN.clear()
        K.ARKIT_GAIN.update(old)


def arkit_measure() -> dict:
    """Shape → per-artist (‖theirs‖, ‖ours with no gain‖, ‖ours now‖, cosine now) on each head,
    ours = the baked --arkit morph (clamped to the rig's limits, as the files carry them)."""
    from facebones.limits import rig_limits

    out = {}
    for head, (obj, npz) in ARKIT_HEADS.items():
        m = load_mesh(CORPUS / obj)
        r = rig(m.V, m.parts, n_bones=20)
        z = np.load(CORPUS / npz)
        theirs: dict = {}
        for n, d in zip(z["names"], z["deltas"], strict=True):  # ICT's browInnerUp_L/_R summed
            a = K.arkit_name(str(n)) or K.arkit_name(str(n)[:-2])
            theirs[a] = theirs.get(a, 0) + np.asarray(d, float)
        lim = rig_limits(r)
        with arkit_gain({}):
            base_m = dict(K.arkit_morphs(r, K.arkit_poses(r), lim))
        now_m = dict(K.arkit_morphs(r, K.arkit_poses(r), lim))
        row = {}
        for name in K.ARKIT_NAMES:
            if name in ARKIT_SKIP or name not in theirs:
                continue
            t = remove_rigid(r.V, theirs[name])
            b, n_ = remove_rigid(r.V, base_m[name]), remove_rigid(r.V, now_m[name])
            row[name] = (
                float(np.linalg.norm(t)),
                float(np.linalg.norm(b)),
                float(np.linalg.norm(n_)),
                cos(n_, t),
            )
        out[head] = row
    return out


def arkit_section(A: dict) -> list:
    names = [n for n in K.ARKIT_NAMES if all(n in A[h] for h in ARKIT_HEADS)]
    lines = [
        "\n## ARKit shapes (--arkit morphs): amplitude against the three artists\n",
        "Ours = each baked morph (`arkit.arkit_morphs`, clamped to the rig's limits) on a rig of the "
        "artist's neutral head; theirs = the artist's shape of that name (ICT `blendshapes.npz`, "
        "Rocketbox and RPM `arkit.npz`). Ratio = ‖ours‖ / ‖theirs‖ (rigid motion removed). *base* = "
        "no per-shape gain (the ICT template's own amplitude, transferred), *now* = with "
        "`arkit.ARKIT_GAIN`. The template IS ICT, so ICT's column is development (capacity, not "
        "transfer). Eye looks and tongueOut are left out. *LOO* = the ratio a per-shape gain set from the "
        "other two artists (their geometric mean, 1 for the lid shapes) would give the third: the check "
        "of such a convention before it is set (`arkit.ARKIT_GAIN` sets none: see its comment).\n",
        "| shape | ict base | rocketbox base | rpm base | median base | LOO (gain of two → held out) "
        "ict / rocketbox / rpm | gain | ict now | rocketbox now | rpm now | cos now ict / rocketbox / rpm |",
        "|---" * 11 + "|",
    ]
    base_r, now_r, loo_r = [], [], []
    for n in names:
        rb = [A[h][n][1] / max(A[h][n][0], 1e-30) for h in ARKIT_HEADS]
        rn = [A[h][n][2] / max(A[h][n][0], 1e-30) for h in ARKIT_HEADS]
        loo = []
        for i in range(3):
            if n in ARKIT_GEOMETRIC:
                g2 = 1.0
            else:
                g2 = U.artist_gain([1 / rb[j] for j in range(3) if j != i])
            loo.append(g2 * rb[i])
        base_r.append(rb)
        now_r.append(rn)
        loo_r.append(loo)
        cs = " / ".join(f"{A[h][n][3]:.2f}" for h in ARKIT_HEADS)
        lines.append(
            f"| {n} | "
            + " | ".join(f"{x:.2f}" for x in rb)
            + f" | {U.artist_gain(rb):.2f} | "
            + " / ".join(f"{x:.2f}" for x in loo)
            + f" | {K.ARKIT_GAIN.get(n, 1.0):.2f} | "
            + " | ".join(f"{x:.2f}" for x in rn)
            + f" | {cs} |"
        )
    B, N, L = np.array(base_r), np.array(now_r), np.array(loo_r)

    def within(X):
        return int(((X >= 0.8) & (X <= 1.25)).sum())

    lines.append(
        f"\nRatios within 0.8–1.25 of {B.size}: base {within(B)}, now {within(N)}, held out (the gain from "
        f"the other two artists) {within(L)}. Median ratio per head, base: "
        + ", ".join(f"{h} {np.median(B[:, i]):.2f}" for i, h in enumerate(ARKIT_HEADS))
        + "; now: "
        + ", ".join(f"{h} {np.median(N[:, i]):.2f}" for i, h in enumerate(ARKIT_HEADS))
        + "; held out: "
        + ", ".join(f"{h} {np.median(L[:, i]):.2f}" for i, h in enumerate(ARKIT_HEADS))
        + ". Whole-set motion (Σ‖ours‖² / Σ‖theirs‖², square root), base: "
        + ", ".join(
            f"{h} {np.sqrt(sum(A[h][n][1] ** 2 for n in names) / sum(A[h][n][0] ** 2 for n in names)):.2f}"
            for h in ARKIT_HEADS
        )
        + "; now: "
        + ", ".join(
            f"{h} {np.sqrt(sum(A[h][n][2] ** 2 for n in names) / sum(A[h][n][0] ** 2 for n in names)):.2f}"
            for h in ARKIT_HEADS
        )
        + ".\n"
    )
    gains = {n: [round(1 / x, 4) for x in rb] for n, rb in zip(names, base_r, strict=True)}
    lines.append(
        "Per-artist gains (1 / base ratio; ict, rocketbox, rpm):\n\n```\n" + json.dumps(gains) + "\n```\n"
    )
    return lines


CAPS_READING = """
Reading (2026-12-22, after the poses began to guard themselves; ICT figures are development-set).

- **Reach.** `limits.unit_reach` is 1 for every capped unit on every head, capped or not: none of
  them folds skin alone, so the fold cap of single units never bounds them (the only reaches below 1
  are Rocketbox's AU26 and RPM's AU20, which have no stress cap). What the caps prevent is what
  `unfold` mends: lips that cross, and skin folded in mixes.
- **AU17, AU23: keep.** At the artists' median (3.7, 3.6) each alone crosses the lips on ICT, Lee
  Perry-Smith, Rocketbox and RPM, and `unfold` gives back 0.11-0.37 of the pose: the guard turns the
  median into about the cap anyway, and in a mix it shrinks the whole expression to do so (AU17 at
  its median: 16 more of Rocketbox's mixes unfolded; AU23: 19 more of RPM's, 5 of the mask's). At
  the cap AU17 alone is still unfolded on Lee Perry-Smith, Rocketbox and RPM (s 0.41-0.51) and
  AU23 on the same three (0.73, 0.98, 0.77): the FACS base is already at the edge there.
- **AU12, AU24, AU16, AU10: keep.** None folds alone, but each at its median folds skin in more mixes
  than at its cap, which `unfold` can only fix by shrinking the whole mix, and which engines (they
  clamp to the joint boxes only) would show: AU12 (1.53) in 14 more of Lee Perry-Smith's mixes and
  56 more of RPM's, AU24 (2.01) in 8 more of Rocketbox's, AU16 (1.58) in 17 more of RPM's, AU10
  (1.03, 3 % above its cap) in one more of RPM's. ICT, the mask, the robot and both Suzannes show
  none of these four at their median. AU24 alone at 1.5 already crosses the lips on three heads,
  where the guard leaves it the same amplitude at either gain (Lee Perry-Smith: s 0.55 at 1.5,
  0.41 at 2.01).
- **RPM**'s mixes fold whatever the caps (232 of 500 with them, every AU at 1 back to 0.71): that is
  the rig on that head, not the gains.
- **What the caps cost the benches.** Held-out emotion cosine (bench_emotions.py, the other two
  artists' gains) with the caps / with none: ICT 0.735 / 0.713, Rocketbox 0.516 / 0.501, RPM 0.687
  / 0.682, mask 0.725 / 0.733. With AU10 and AU16 alone at their median (tried first, then dropped
  for RPM's folds): 0.722, 0.518, 0.690, 0.720 (ICT's held-out disgust 0.54 → 0.46, its amplitude
  ratio 0.36 → 0.40).
- **Disgust and the tracker.** The caps are not why MediaPipe's tracker does not read our disgust:
  with no caps at all its signature rise (noseSneer, mouthUpperUp) is +0.02 on ICT (+0.01 with
  them), +0.04 on Rocketbox (+0.01), +0.25 on RPM (+0.19; RPM reads either way); of disgust's units
  only AU10 and AU16 are capped. Its nose term is AU9's, at the artists' median gain 0.65 (ICT 1.50,
  Rocketbox 0.64, RPM 0.65), below the FACS base: that is where ICT's disgust amplitude goes.
- **Gains refreshed.** The brow taper over the lids only and the mouth slit kept to the corners
  (2026-12-21) moved the measured gains (`units.ARTIST_GAINS` now this run's): AU1's median 1.89 →
  1.54 (Rocketbox 1.89 → 1.54, RPM 3.29 → 3.17), AU4's 1.72 → 1.69 (Rocketbox 3.94 → 3.26), AU20's
  1.01 → 1.00, AU9's 0.66 → 0.65; the capped units' medians rose (AU17 3.48 → 3.73, AU23 3.49 →
  3.60, AU16 Rocketbox 1.22 → 1.35). With them, whatever the caps, the tracker no longer reads ICT's
  sadness (+0.08 → +0.03; 5 → 4 of 6) nor RPM's anger (+0.07 → +0.05; 4 → 3), Rocketbox swaps
  surprise for happiness (2 of 6), and the held-out emotion cosine moves ICT 0.734 → 0.735,
  Rocketbox 0.517 → 0.516, RPM 0.690 → 0.687, mask 0.722 → 0.725.
"""

READING = """
### Reading

- **Amplitude.** With the FACS base fields our units were fainter than all three artists' for most
  units: the base peak was below every artist's for AU1, AU2, AU4, AU5, AU6, AU17, AU23 and AU24, by
  1.5–7.6× (peak table; RPM's AU5 left out). The units now take the median of the three artists'
  gains (`units.AU_GAIN`, each value's provenance in `units.ARTIST_GAINS`), except where geometry or
  the poses' guard bounds them: AU7 and AU45 (the lower lid already reaches the blink's meeting
  line), AU17, AU23, AU10 and AU16 at 1, AU12 at 1.25, AU24 at 1.5 (`units.STRESS_CAP`; "Stress
  caps" below says why each stays now that the poses guard themselves). The lid bones take AU5's
  gain only.
- **The artists disagree.** One artist's unit against the convention of the other two lands within
  0.8–1.25 for about a third of the units (table above): Rocketbox's own FACS shapes are 2.5–4×
  fainter than ICT's and RPM's in the lower face (AU10 0.17, AU12 0.40 of our base, against 1.4–1.8)
  and 2–4× stronger at the brows (AU4 4.4), RPM's brows and AU24 are the largest. So no single
  amplitude convention reproduces each artist within 0.8–1.25; the median is the one least far from
  all three. The held-out emotion ratios (RESULTS_emotions.md) inherit this.
- **Shape.** The cosines of ours to each artist's unit were highest on ICT (the units were developed
  there) and lowest on Rocketbox; the mouth units on Rocketbox (AU16, AU23, AU24, AU25, AU26) are
  low even for the jaw drop, where Rocketbox's FACS and ARKit shapes agree (0.99): our rig's jaw on
  that head moves unlike its artist's (no teeth; and its mouth line, found 9 mm low by the face
  stage, a bug being fixed there), a rig matter, not a unit. Rocketbox's FACS shapes for AU1, 2, 5,
  6, 7, 15, 25 and 45 move their vertices along y only (x and z exactly 0 in `facs.npz`; AU10 moves
  50 vertices, AU25 68): any lateral or depth share costs cosine there by construction, which is
  why Rocketbox often drops where ICT and RPM gain.
- **Shape, leave one artist out** (the section above). The faults the per-anchor diagnostics show
  (Gaussian means of each artist's displacement at every anchor, not only the unit's own), and the
  rules from FACS that mend them, each parameter chosen on two artists (figures: held out, before →
  chosen; `units_variants.json` has every variant's cosines, those the stress bench rules out too):
  - *One-lip muscles reached across the closed lips.* Our Gaussians at the lip anchors moved both
    lips: AU10 lifted ICT's lower lip nine tenths as far as its upper, ICT's artist a third. The
    rule: a term of a muscle that inserts in one lip stops at the slit (`own_lip`, a smoothstep
    0.005-0.02 h wide: the widths tie within 0.01). Chosen in every rotation for AU16 (depressor
    labii inferioris: ICT 0.57 → 0.70, Rocketbox 0.18 → 0.23, RPM 0.38 → 0.58) and for AU17's
    lower-lip share. For AU10 (levator labii superioris) it fits all three artists better still
    (in force it would give 0.78 / 0.36 / 0.84 against 0.78 / 0.23 / 0.79), but together with
    AU16's it folds ICT's lower lip beside the corners in mixes of every unit (stress bench), so
    AU10's term still crosses the slit; its lift turns back (ICT and RPM: the lip goes back over
    the teeth as it rises; ours went forward) and, with all three, its anchor moves out where the
    muscle inserts (0.35 of the corner's |x|): held out ICT 0.79 → 0.78 and Rocketbox 0.23 → 0.23
    with that anchor, RPM 0.62 → 0.71 with the mid-line one.
  - *Extent.* AU17: the artists' displacement is centred 0.02-0.07 h below the slit, ours was at
    the chin (0.14-0.15 h); FACS's mentalis "pushes the chin boss upward" and the lower lip with
    it: a 0.3 share on the lower lip (ICT 0.72 → 0.79, RPM 0.23 → 0.41; Rocketbox, whose AU17
    moves the chin, 0.73 → 0.63). AU9: all three artists lower the inner brow (mean at the inner
    brow −0.8 to −1.9 of the unit's rms; ours −0.2 to −0.4), as FACS's AU9 does ("lowers the
    medial portion of the brows"): a term there (ICT 0.69 → 0.71, Rocketbox 0.46 → 0.51, RPM 0.56
    → 0.62). AU6: the lift 0.03 h lower fits the three together (Rocketbox 0.40 → 0.48 in force)
    but no artist left out (ICT 0.51 → 0.50, RPM 0.75 → 0.74): the field stays. AU2: up with a
    little out and back (RPM 0.63 → 0.65, Rocketbox 0.45 → 0.44; ICT's rotation keeps the field).
    AU15: the corner pulled laterally as well (RPM 0.72 → 0.74, Rocketbox 0.35 → 0.34). AU12 and
    AU24: no variant beats the field by 0.01.
  - *Directions the teeth forbid.* AU20 (risorius): ICT and RPM draw the corners back along the
    dental arch (mean direction (lateral, up, forward) (0.85, −0.15, −0.51) and (0.56, −0.21,
    −0.80); ours (0.97, −0.16, −0.16)): back 0.8 of the pull gives 0.83 / 0.29 / 0.78 against 0.80
    / 0.25 / 0.56 in force; AU23 with the upper lip drawn in, not lowered (what all three artists
    do), 0.52 / −0.09 / 0.40 against 0.43 / −0.13 / 0.15; AU15 drawn back 0.74 / 0.32 / 0.81. Each
    puts ICT's teeth through its lips in 1-3 of the stress bench's 500 mixes (`stress_safe`), so
    AU20 and AU23 keep their fields.
  - *Check on a set no choice read:* Rocketbox's ARKit shapes (its emotion references' source):
    AU16 0.30 → 0.39 and AU9 0.35 → 0.36 rise, AU2 0.39 → 0.37 falls (last column above).
  - *The mouth line.* These figures are on the face stage with the mouth line from the detector's
    inner lips (commit 7f28c45: Rocketbox's slit had been found 9 mm low); on the face stage
    before it the same rules won with other mouth parameters (AU16's anchor at 0.55 of the corner's
    |x|, AU10 on the mid-line), and Rocketbox's AU25 and AU26 gains fell from 0.92 and 1.03 to 0.30
    and 0.33 (its lips now part with our jaw). The parameters within a rule (a grid step apart)
    move with such changes; the rules do not.
- **AU23 and AU17 (lips).** Every artist moves both lips the same way in AU23 (up, or forward for
  Rocketbox), none brings the upper lip down as our field does (anchor table, upper lip); in AU17
  all three raise the lower lip more than the upper (Gaussian means at the lips' mid-line, half our
  σ), i.e. the lips press into each other. Ours keep the lips sealed, so these two stay at the FACS
  base amplitude.
- **AU4, the brow lowerer (issue 9's browDown question).** FACS 2002 (AU4): the corrugator and
  depressor supercilii lower the brow and draw the brows together; the inner portion always lowers,
  the central and outer portions only at times. Two of the three artists show that variant: the
  artist's own FACS-named unit (Rocketbox AU_04) lowers the inner brow twice the outer (outer/inner
  0.50) and pulls it medially as much as down (1.09), and RPM's browDown is nearly all inner (0.07,
  medial 0.42). ICT's browDown lowers the outer end as much or more (1.24) and Rocketbox's ARKit
  browDown both evenly with no medial pull (1.07, 0.00): the ARKit shape name covers both variants.
  The data support the FACS variant we use (inner lowered more, drawn medially); our posed field is
  nearly even on ICT (0.88) because the two anchors' fields overlap, and its medial pull (0.48 of
  the descent) is below the FACS-named unit's 1.09.
"""


#: The section ``--caps`` writes and a plain run keeps (its measurement takes the stress bench's time).
CAPS_HEADER = "## Stress caps: each capped unit with and without its cap"


def _pose_clamped(r, aus: dict):
    """``expressions.pose`` up to the clamp (each unit capped at its reach), before ``limits.unfold``:
    (rotations, translations, limits)."""
    from facebones import limits as L
    from facebones.expressions import MAX_INTENSITY

    reach = L.unit_reach(r)
    total = {k: min(float(aus[k]), MAX_INTENSITY, reach.get(k, 1.0)) for k in U.AUS if aus.get(k, 0) > 0}
    lim = L.rig_limits(r)
    return (*L.clamp(*U.pose_arrays(r, total), lim), lim)


def caps_measure(task) -> dict:
    """One variant of ``units.STRESS_CAP`` (``task`` = (label, caps, heads, poses, seed)) on the
    stress bench's heads and mixes (bench_stress.py): each unit's reach (``limits.unit_reach``) and,
    over the mixes, the poses ``limits.unfold`` changes (clamped pose in, pose out), the share s it
    returns (the last share it scaled the pose by), how many of them crossed the lips
    (``limits.lips_cross`` on the clamped pose; the rest only folded skin), and the share s of each
    unit posed alone at 1."""
    import bench_stress as S

    import facebones
    from facebones import limits as L

    label, caps, heads, n, seed = task
    old_cap, old_gain = dict(U.STRESS_CAP), dict(U.AU_GAIN)
    U.STRESS_CAP.clear()
    U.STRESS_CAP.update(caps)
    U.AU_GAIN.clear()
    U.AU_GAIN.update(U.unit_gains()[0])
    shares = []
    scaled = L._scaled

    def spy(rots, trs, rest, scale):
        shares.append(float(scale[0]))
        return scaled(rots, trs, rest, scale)

    out = {"label": label, "gains": {au: U.AU_GAIN[au] for au in old_cap}, "heads": {}}
    L._scaled = spy
    try:
        for key in heads:
            r = facebones.rig(S.CORPUS / S.HEADS[key][0])
            if not r.clips:
                continue
            steps, lips, alone = [], 0, {}
            for aus in S.controls(n, seed):
                q, t, lim = _pose_clamped(r, aus)
                shares.clear()
                q2, t2 = L.unfold(r, q, t, lim)
                if np.array_equal(q2, q) and np.array_equal(t2, t):
                    continue
                steps.append(shares[-1])
                lips += bool(L.lips_cross(r, r.V + U.pose_displacement(r, q, t)))
                if len(aus) == 1:
                    alone[next(iter(aus))] = shares[-1]
            out["heads"][key] = {
                "reach": {au: v for au, v in L.unit_reach(r).items() if v < 1},
                "unfolded": len(steps),
                "lips": lips,
                "s_mean": float(np.mean(steps)) if steps else 1.0,
                "s_min": float(min(steps, default=1.0)),
                "alone": alone,
                "n": n,
            }
            print(label, key, out["heads"][key], flush=True)
    finally:
        L._scaled = scaled
        U.STRESS_CAP.clear()
        U.STRESS_CAP.update(old_cap)
        U.AU_GAIN.clear()
        U.AU_GAIN.update(old_gain)
    return out


def caps_section(runs: list) -> list:
    """The markdown of :func:`caps_measure`'s variants."""
    lines = [
        f"\n{CAPS_HEADER}\n",
        "`.venv/bin/python bench/bench_units.py --caps` (writes this section; a plain run keeps it). "
        "Each variant of `units.STRESS_CAP` is posed on every stress-bench head over its mixes "
        "(`bench/bench_stress.py`: every AU at 1, all but one, each alone, then seeded uniform "
        "mixes; `expressions.pose` up to the clamp), and `limits.unfold` is asked to guard it: "
        "*unfolded* = poses it changes (of which *lips* crossed the lips, the rest folded skin), "
        "*s* = the share of the pose it returns (mean over the poses it changes / the least); "
        "*alone* = s of each unit posed alone at 1 where it is below 1. Units whose reach "
        "(`limits.unit_reach`) is below 1 are listed per head. ICT is the development head.\n",
    ]
    for run in runs:
        g = ", ".join(f"AU{au} {v:g}" for au, v in run["gains"].items())
        lines += [f"\n**{run['label']}** ({g}):\n"]
        lines.append("| head | unfolded | lips | s mean | s min | alone | reach < 1 |")
        lines.append("|---|---|---|---|---|---|---|")
        for key, x in run["heads"].items():
            alone = ", ".join(f"AU{au} {v:.2f}" for au, v in x["alone"].items()) or "–"
            reach = ", ".join(f"AU{au} {v:.2f}" for au, v in x["reach"].items()) or "–"
            lines.append(
                f"| {key}{' (development)' if key == 'ict' else ''} | {x['unfolded']} of {x['n']} | "
                f"{x['lips']} | {x['s_mean']:.3f} | {x['s_min']:.3f} | {alone} | {reach} |"
            )
    return lines + [CAPS_READING]


def caps_study(poses: int = 500, seed: int = 13) -> list:
    """:func:`caps_measure` for the caps in force, none (the artists' median), and each cap in
    force lifted alone, on all stress-bench heads (two processes)."""
    from multiprocessing import Pool

    import bench_stress as S

    heads = list(S.HEADS)
    tasks = [("caps in force", dict(U.STRESS_CAP), heads, poses, seed), ("no caps", {}, heads, poses, seed)]
    for au in U.STRESS_CAP:
        caps = {k: v for k, v in U.STRESS_CAP.items() if k != au}
        tasks.append((f"AU{au} at the artists' median, the other caps in force", caps, heads, poses, seed))
    with Pool(2) as pool:
        return pool.map(caps_measure, tasks)


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--caps", action="store_true", help="measure the stress caps (RESULTS_units.md section)")
    a = ap.parse_args(argv)
    path = HERE / "RESULTS_units.md"
    old = path.read_text() if path.exists() else ""
    kept = old[old.index(CAPS_HEADER) :] if CAPS_HEADER in old else ""
    if "\nReading (" in kept:  # the measured tables stay, the reading is this file's
        kept = kept[: kept.index("\nReading (")] + CAPS_READING
    if a.caps:
        body = old[: old.index(CAPS_HEADER)].rstrip("\n") if kept else old.rstrip("\n")
        path.write_text(body + "\n" + "\n".join(caps_section(caps_study())) + "\n")
        return
    res = measure()
    G = gain_table(res)
    lines = [
        "# Action units across three artists\n",
        "`.venv/bin/python bench/bench_units.py` (the method is in its docstring). ICT and RPM are "
        "ARKit shapes combined by `au_to_arkit` (emfacs.json); Rocketbox is its own FACS shapes "
        "(`facs.npz`). Our units are posed on a rig of each head's neutral mesh (20 facial bones); the "
        "rig reads no shape. h = the rig's AU span (physiognomic face height): ICT "
        + ", ".join(f"{a} {res[a]['h']:.4g}" for a in ARTISTS)
        + " (each head's own units).\n",
        "## Amplitude: peak displacement / h (99.5th percentile), theirs and ours\n",
        "*base* = our FACS base fields (gains off), *now* = with `units.AU_GAIN`. Gain = ‖theirs‖ / "
        "‖base‖ (whole-head norm, rigid motion removed).\n",
        "| AU | " + " | ".join(f"{a} theirs | {a} base | {a} now | {a} gain" for a in ARTISTS) + " |",
        "|---" * (1 + 4 * len(ARTISTS)) + "|",
    ]
    for au in U.AUS:
        cells = []
        for i, a in enumerate(ARTISTS):
            u = res[a]["units"][au]
            cells += [f"{u['theirs_peak']:.4f}", f"{u['base_peak']:.4f}", f"{u['now_peak']:.4f}"]
            cells.append("—" if G[au][i] is None else f"{G[au][i]:.2f}")
        lines.append(f"| {au} | " + " | ".join(cells) + " |")
    now = effective(U.AU_GAIN, U.JAW_DROP_DEG, U.LIPS_PART_DEG)
    loo = {a: effective(*U.unit_gains(tuple(b for b in ARTISTS if b != a))) for a in ARTISTS}
    lines += [
        "\n## Leave one artist out\n",
        "The convention from two artists (`units.unit_gains` of the other two: their geometric mean; "
        "1 for the geometric units 7 and 45, at most `units.STRESS_CAP`) applied to the third: "
        "ratio = that gain / the third's "
        "gain (1 = the held-out artist's amplitude). *units.py* = the gain in force (median of the "
        "three); *spread* = max/min of the artists' gains. — = our rig cannot show the unit there "
        f"({', '.join(f'{a} AU{u}' for a, u in sorted(RIG_CANNOT))}).\n",
        "| AU | "
        + " | ".join(f"held out {a}: others' gain → ratio" for a in ARTISTS)
        + " | spread | units.py |",
        "|---" * (3 + len(ARTISTS)) + "|",
    ]
    loo_ratios = []
    for au in U.AUS:
        g = G[au]
        cells = []
        for i, a in enumerate(ARTISTS):
            gl = loo[a][au]
            if g[i] is None:
                cells.append(f"{gl:.2f} → —")
                continue
            cells.append(f"{gl:.2f} → {gl / g[i]:.2f}")
            loo_ratios.append((au, i, gl / g[i]))
        gs = [x for x in g if x is not None]
        lines.append(f"| {au} | " + " | ".join(cells) + f" | {max(gs) / min(gs):.2f} | {now[au]:.2f} |")
    inside = sum(0.8 <= x <= 1.25 for _, _, x in loo_ratios)
    free = [x for au, _, x in loo_ratios if au not in U.GEOMETRIC_AUS]
    lines.append(
        f"\nLeave-one-out ratios within 0.8–1.25: {inside} of {len(loo_ratios)} "
        f"({sum(0.8 <= x <= 1.25 for x in free)} of {len(free)} without the geometric units); median "
        f"|log ratio| {np.median([abs(np.log(x)) for x in free]):.2f}. With no gains (the FACS base) the "
        f"same ratios would be 1 / gain: within 0.8–1.25 for "
        f"{sum(0.8 <= 1 / x <= 1.25 for g in G.values() for x in g if x is not None)} of "
        f"{sum(x is not None for g in G.values() for x in g)}.\n"
    )
    lines += [
        "\n## Shape: cosine of ours (now) to theirs (all vertices, rigid motion removed)\n",
        "*rocketbox arkit* = Rocketbox's ARKit shapes through `au_to_arkit` (the source of its emotion "
        "references), against ours and against its own FACS shape, and its gain (not used in the "
        "convention: the FACS shapes are the artist's units).\n",
        "| AU | "
        + " | ".join(ARTISTS)
        + " | rocketbox arkit (mapped) | rocketbox arkit vs facs | rocketbox arkit gain |",
        "|---" * (5 + len(ARTISTS)) + "|",
    ]
    for au in U.AUS:
        cells = [f"{res[a]['units'][au]['cos']:.2f}" for a in ARTISTS]
        ex = res["rocketbox"]["rocketbox_arkit"][au]
        lines.append(
            f"| {au} | "
            + " | ".join(cells)
            + f" | {ex['cos']:.2f} | {ex['cos_facs']:.2f} | {ex['gain']:.2f} |"
        )
    lines += [
        "\n## Where each unit moves: the artist's mean displacement at our anchors\n",
        "Gaussian-weighted (our σ) mean displacement of the face vertices around each anchor term, "
        "as shares of h: (lateral, up, forward); a mirrored anchor is averaged over both sides with x "
        "lateral-positive. *base* = our FACS base field posed on the same head.\n",
        "| AU | anchor | " + " | ".join(ARTISTS) + " | base (on ict) |",
        "|---" * (3 + len(ARTISTS)) + "|",
    ]

    def fmt(v):
        return "(" + ", ".join(f"{x:+.4f}" for x in v) + ")"

    for au in U.AUS:
        for k, (anchor, _) in enumerate(res["ict"]["units"][au]["anchors_theirs"]):
            cells = [fmt(res[a]["units"][au]["anchors_theirs"][k][1]) for a in ARTISTS]
            lines.append(
                f"| {au} | {anchor} | "
                + " | ".join(cells)
                + f" | {fmt(res['ict']['units'][au]['anchors_base'][k][1])} |"
            )
    # AU4, the brow lowerer: inner against outer and the medial pull (issue 9's browDown question)
    lines.append("\n## AU4 (brow lowerer): which variant the data supports\n")
    lines.append("| head | inner down / h | outer down / h | outer / inner | inner medial / down | source |")
    lines.append("|---|---|---|---|---|---|")
    for a in ARTISTS:
        an = dict(res[a]["units"]["4"]["anchors_theirs"])
        i, o = np.asarray(an["brow_inner"]), np.asarray(an["brow_outer"])
        src = "facs.npz AU_04" if a == "rocketbox" else "browDown (ARKit)"
        lines.append(f"| {a} | {-i[1]:.4f} | {-o[1]:.4f} | {o[1] / i[1]:.2f} | {-i[0] / -i[1]:.2f} | {src} |")
    rb = np.load(CORPUS / ROCKETBOX_ARKIT)
    shapes = arkit_deltas(rb)
    r = res["rocketbox"]["rig"]
    an = dict(anchor_means(r, remove_rigid(r.V, mapped(shapes, {"browDown": 1.0})), "4"))
    i, o = np.asarray(an["brow_inner"]), np.asarray(an["brow_outer"])
    lines.append(
        f"| rocketbox | {-i[1]:.4f} | {-o[1]:.4f} | {o[1] / i[1]:.2f} | {-i[0] / -i[1]:.2f} "
        "| arkit.npz browDown |"
    )
    an = dict(res["ict"]["units"]["4"]["anchors_base"])
    i, o = np.asarray(an["brow_inner"]), np.asarray(an["brow_outer"])
    lines.append(
        f"| ours (base, on ict) | {-i[1]:.4f} | {-o[1]:.4f} | {o[1] / i[1]:.2f} | {-i[0] / -i[1]:.2f} "
        "| units.py |"
    )
    lines += shape_section(res)
    lines.append(READING)
    out = {au: [None if x is None else round(x, 4) for x in g] for au, g in G.items()}
    lines.append("\nPer-artist gains (ict, rocketbox, rpm), for `units.ARTIST_GAINS`:\n")
    lines.append("```\n" + json.dumps(out) + "\n```\n")
    lines += arkit_section(arkit_measure())
    text = "\n".join(lines) + "\n"
    if kept:
        text += "\n" + kept
    path.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
