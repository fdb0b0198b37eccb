"""Visemes: the rig's 15 Oculus visemes against an artist's, and bilabial closure on every public head.

Run: .venv/bin/python bench/bench_visemes.py   (appends or replaces the ``## Visemes`` section of
bench/RESULTS_speech.md; about a minute)

1. Artist check: the rig of Rocketbox's head.obj, built from the mesh alone with its visemes
   (``facebones.rig(..., visemes=True)``), bakes them into morphs as the exported file does
   (``Rig.viseme_morphs``: clamped to the rig's limits, which include the visemes' reach), and each
   is compared with the artist's shape of the same name (``visemes.npz``, whose vertices are
   head.obj's: README of the folder): the cosine of the two displacement fields over the mouth
   region, and the amplitude ratio ‖ours‖ / ‖artist's‖ there. Mouth region: the vertices within
   ``MOUTH_RADIUS`` mouth widths of the middle of the lips (the ``lip_upper`` / ``lip_lower``
   landmarks), all parts but the tongue (the rig has no tongue bone). No rigid motion is removed:
   the head stays still in both. ``viseme_sil`` is zero in the file (and here): out of the mean.
   For reading the figures (all fitted on the artist's visemes, so bounds, not results): the best
   per-bone rigid fit through the rig's weights; the best non-negative mix of the rig's ARKit
   morphs; the best non-negative mix of the artist's own ARKit shapes (``arkit.npz``, lower face),
   and those same weights on the rig's ARKit morphs (what a perfect viseme → ARKit table of this
   artist would give through the rig's ARKit poses); and the cosine per region of the mouth
   (upper lip, lower lip, corners, chin, above the lips).
2. Bilabial closure: the mid-line lip gap of ``viseme_PP`` (:func:`facebones.visemes.lip_gap`, a
   share of the mouth width; target ≤ 5 %) on every public head, with the rest gap and ``viseme_aa``'s
   opening for scale.

Development set: the recipes (``facebones/data/visemes.json``) were written from phonetics and FACS
before the first comparison with Rocketbox's visemes (mean cosine 0.224, held out); every change
made after it (listed in the section) makes the current figures development-set. No constant was
fitted numerically on them.
"""

import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import nnls

import facebones
from facebones.arkit import ARKIT_NAMES, arkit_morphs, arkit_poses
from facebones.quality import fit_bone_transforms
from facebones.visemes import VISEMES, lip_gap, lip_midline, viseme_poses
from facebones.weights import dense_from_top

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_emotions import cos  # noqa: E402

CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
RESULTS = HERE / "RESULTS_speech.md"
#: The mouth region's radius in mouth widths: the perioral skin the lips and the jaw move, from the
#: nose base (about 20 mm above the stomion) to the chin (stomion to menton about 45 mm on an adult,
#: Farkas) and past the corners (half the mouth width, 25 mm): about one mouth width (50 mm).
MOUTH_RADIUS = 1.0
#: The regions of the mouth for the per-region cosines, in mouth widths w about the middle of the
#: lips (head frame): the lips within 0.35 w of the mid-line (the red lips of a 50 mm mouth are
#: about 35 mm wide between the philtrum columns' feet and the corners' folds), the corners beyond,
#: each lip up to 0.08 w (4 mm) past its vermilion landmark; above and below that the nose base and
#: the chin.
LIP_HALF = 0.35
LIP_PAST = 0.08
REGION_NAMES = ("upper lip", "lower lip", "corners", "chin", "above")
#: How the figure came to be (each step measured with this bench, the step before it on the same code).
HISTORY = [
    "**Development-set figures.** The recipes were first written from phonetics and FACS (jaw "
    "opening per phoneme: Burnett 1999, Vatikiotis-Bateson & Ostry 1995; lip shape per phoneme: "
    "Ladefoged, the Oculus reference) and the jaw was a bare turn about the jaw joint; that first, "
    "held-out comparison with these artist visemes gave a mean cosine of **0.224**. Every change "
    "since was made after looking at them (this artist's visemes are the only ones here), so the "
    "figures below are development-set:",
    "",
    "1. the jaw's opening became the rig's own ARKit jawOpen pose (the mandible's turn and forward "
    "glide and the skin it carries) scaled to the same incisal opening: 0.224 → 0.339;",
    "2. AU16 (lower lip depressor, 0.5) in the visemes whose Oculus reference images show the teeth "
    "between parted lips (TH, DD, kk, CH, SS, nn, E, I): → 0.369 (0.373 with the AU gains of "
    "2026-12-21);",
    "3. the bench measures the visemes as the exported file holds them (the rig made with its "
    "visemes, whose limits include their reach); before, it clamped them to the limits of a rig "
    "without visemes, which cut the ARKit pucker and funnel of O, U, RR and CH: 0.373 → 0.370 on "
    "commit 7996476, 0.442 → 0.452 with the face stage's lip line from the detector's inner lips "
    "(facebones/face, 2026-12-21), which parts this head's lips at their slit;",
    "4. the recipes' FACS units are posed as the rig's ARKit shapes of the same units, by the AU → "
    "ARKit table of data/emfacs.json (`au_to_arkit`, written for the emotion references), not as the "
    "AU fields: on this head the AU16 field lowers the upper lip by nine tenths of the lower lip's "
    "travel, mouthLowerDown by a sixth: 0.370 → 0.376 on commit 7996476, 0.452 → 0.471 with the "
    "new lip line;",
    "5. two recipe changes from phonetics and FACS: PP's red lips turned in against each other "
    "(AU28 both lips, mouthRollUpper and mouthRollLower 0.3: a bilabial closure compresses the lips), "
    "and AU12 (a smile: the corners lifted) dropped from E and I, whose spreading is AU20's sideways "
    "pull: 0.376 → 0.400 on commit 7996476, 0.471 → 0.489 with the new lip line;",
    "6. lip rounding and the labiodental contact, from phonetics and anatomy, not from this artist's "
    "shapes: O and U draw the mouth corners in (orbicularis oris, AU18 / AU22) to a set share of the "
    "rest width (recipe `width`: U 0.75, O 0.8, the close rounded vowel narrower than the mid one; "
    "`visemes._rounding`, a corner-drawing field fitted to the facial bones, solved like the "
    "closure), O's lips less everted (funnel 0.6 / pucker 0.4 → 0.3 / 0.5: the funnel's eversion "
    "opened O past aa on this head); FF's lower lip rises to the upper incisors' edge (2 mm below the "
    "upper lip on a head with teeth, Vig & Brundo 1978; to the upper lip itself on one without, as "
    "here: `labiodental`, the closure with the lower lip alone): 0.489 → 0.511 (FF −0.01 → 0.22, "
    "O 0.77 → 0.79, U 0.33 → 0.38) on the tree of 2026-12-21 21:00. On this head the exported "
    "file holds O and U at −10 % of the rest width, not −20 % and −25 %: the limits' fold cap "
    "(facebones/limits.py) scales these visemes to 0.2 and 0.24 of their reach (PP 0.36, aa 0.30) "
    "for a triangle folding about 14 mm behind the lips' front, inside the mouth. On the tree of "
    "2026-12-21 22:57 (commit dbe1480: the lip-profile fix and the fold cap's new zones, which no "
    "longer cut O and U) the same code gave 0.473;",
    "7. the ARKit bone fit turns the facial bones as well as translating them "
    "(`arkit.bone_fit`, linearised LBS; before, translations only): on this head the chin is skinned "
    "half to the lower-lip bone (0.40-0.65 on the mid-line from the lip to the chin; the chin's own "
    "bone sits submental, at most 0.18 there), so a translation-only fit pushed the chin forward "
    "with the puckered lip (mouthPucker: chin 4.9 mm, of which 4.8 forward; ICT-FaceKit's own "
    "pucker moves its chin 1.0 mm; the template's jaw does not move in any lip shape, and the "
    "transferred field at the chin is 1.2 mm): with the turn, 2.2 mm (0.5 forward, 2.2 up). On the "
    "other heads the chin's travel grows (ICT 1.2 → 2.0, RPM 0.9 → 2.1, MediaPipe 1.3 → 1.6 mm: the "
    "turn lifts the chin 1-1.5 mm); its distance from the transferred field there falls on three "
    "of the four (ICT 2.0 → 1.6, Rocketbox 3.8 → 1.7, MediaPipe 1.8 → 0.6 mm) and rises on RPM "
    "(1.0 → 1.2 mm); table below. ICT's ARKit "
    "morphs (bench_arkit's figure, not blind): mean cosine 0.807 → 0.855, every mouth shape up "
    "(pucker 0.902 → 0.926, funnel 0.802 → 0.883, rollLower 0.469 → 0.613). Here: 0.473 → 0.478. "
    "Holding the chin instead (the fit's displacement at the chin landmark equal to the field's, a "
    "hard constraint) gave 0.464: the lower lip then protrudes less;",
    "8. the rounded vowels' opening is rounded, from phonetics, not from this artist's shapes "
    "(recipe `aperture`, the opening's width over its height: U 1.0, O 1.5; "
    "`visemes._aperture`: the lips sealed off the mid-line toward an ellipse of the pose's "
    "mid-line gap, the nearest the lip bones can make). Before, O and U parted the lips across the "
    "whole mouth like a small aa (the jaw's opening parts them everywhere) and did not read as "
    "rounded on the speech sheets; now, on renders of the morphs (front and side) and on a speech "
    "sheet of ICT (\"who goes home to you\"), ICT's O and U are small rounded openings at the middle "
    "with both lips forward; on Rocketbox (few lip vertices and bones) O is a lens and U a short "
    "slit with the lips pushed forward: rounder than before, not round. This artist's O "
    "is an open, wide mouth (its lower lip 14 mm down) and its U nearly shut, so the cosine drops: "
    "O 0.721 → 0.628, U 0.371 → 0.333, mean 0.478 → 0.469. Kept for the look (the lead may take "
    "`aperture` out of data/visemes.json to get 0.478 back).",
    "",
    "Tried and left out: opening the jaw from its rest rather than from occlusion (the recipes' "
    "jaw_mm less a 3 mm interocclusal rest space): 0.489 → 0.506 with the new lip line but 0.400 → "
    "0.364 on commit 7996476; AU17 in FF (the lower lip pushed up to the incisors): FF −0.01 → 0.53, "
    "but its lips pass each other (mid-line gap −2.4 % of the mouth width; the artist's FF is open, "
    "+11 %), and in speech the vowel after an f stays shut (tests/test_speak.py); rounding U by "
    "funnel 0.8 and pucker 0.3 instead of pucker 0.8 and funnel 0.3 (U 0.311 → 0.260, measured as "
    "in step 2). No weight was fitted numerically. The AU amplitudes (facebones/units.py) are medians "
    "of three artists' gains, Rocketbox's FACS shapes among them; with step 4 the visemes no longer "
    "use them.",
]
#: Where U's lips should meet: 0.6 of the half mouth width off the mid-line (an opening as high as
#: wide, 5-10 mm, with the corners at three quarters of a 50 mm mouth, is closed by 6 mm off it).
SIDE_AT = 0.6
HEADS = {
    "ICT-FaceKit": "ict-facekit/generic_neutral_mesh.obj",
    "Rocketbox head.obj": "rocketbox-female-adult-01/head.obj",
    "Ready Player Me head.obj": "rpm-template-xr/head.obj",
    "Lee Perry-Smith": "lee-perry-smith/LeePerrySmith.obj",
    "MediaPipe canonical": "mediapipe-canonical/canonical_face_model.obj",
    "Suzanne (hi)": "suzanne/suzanneHi.obj",
    "robot head": "robot-expressive-head/robot_head_neutral.obj",
}


def mouth_region(r, mesh) -> np.ndarray:
    """Rows within MOUTH_RADIUS mouth widths of the middle of the lips, the tongue excluded."""
    pts = r.face.points
    centre = 0.5 * (pts["lip_upper"].point + pts["lip_lower"].point)
    width = float(np.linalg.norm(pts["mouth_L"].point - pts["mouth_R"].point))
    near = np.linalg.norm(r.V - centre, axis=1) < MOUTH_RADIUS * width
    for name, F in mesh.parts:
        if "tongue" in name.lower():
            near[np.unique(F)] = False
    return np.flatnonzero(near)


def regions(r, rows) -> dict:
    """The mouth region's rows split into upper lip, lower lip, corners, chin and above the lips
    (``LIP_HALF``, ``LIP_PAST``; the lips apart at the middle of the two vermilion landmarks)."""
    pts = r.face.points
    P = {k: r.frame.to_frame(pts[k].point[None])[0] for k in ("lip_upper", "lip_lower", "mouth_L", "mouth_R")}
    w = float(np.linalg.norm(P["mouth_L"] - P["mouth_R"]))
    mid = 0.5 * (P["lip_upper"] + P["lip_lower"])
    X = r.frame.to_frame(r.V[rows]) - mid
    top, bottom = P["lip_upper"][1] - mid[1] + LIP_PAST * w, P["lip_lower"][1] - mid[1] - LIP_PAST * w
    inner, lips = np.abs(X[:, 0]) < LIP_HALF * w, (X[:, 1] < top) & (X[:, 1] > bottom)
    return {
        "upper lip": inner & lips & (X[:, 1] >= 0),
        "lower lip": inner & lips & (X[:, 1] < 0),
        "corners": ~inner & lips,
        "chin": X[:, 1] <= bottom,
        "above": X[:, 1] >= top,
    }


def artist_check() -> tuple[list, float, float, int, dict, dict]:
    from facebones.io import load_mesh

    path = CORPUS / "rocketbox-female-adult-01" / "head.obj"
    mesh = load_mesh(path)
    r = facebones.rig(path, clips=False, visemes=True)
    t = time.perf_counter()
    viseme_poses(r)
    seconds = time.perf_counter() - t
    morphs = dict(r.viseme_morphs())
    z = np.load(CORPUS / "rocketbox-female-adult-01" / "visemes.npz")
    ref = dict(zip([str(n) for n in z["names"]], z["deltas"].astype(float), strict=True))
    za = np.load(CORPUS / "rocketbox-female-adult-01" / "arkit.npz")
    art_ak = dict(zip([str(n) for n in za["names"]], za["deltas"].astype(float), strict=True))
    rows = mouth_region(r, mesh)
    parts = regions(r, rows)
    # bounds, fitted on the artist's visemes themselves (for reading the figures only): the best
    # per-bone rigid fit through the rig's weights (the skeleton's ceiling), and the best
    # non-negative mix of the rig's own ARKit morphs (what any recipe of ARKit shapes could reach)
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    moving = [n for n in VISEMES if np.abs(ref[n]).any()]
    fit = fit_bone_transforms(r.V, W, r.joint_positions, np.stack([ref[n] for n in moving])).fitted
    ceiling = dict(zip(moving, fit, strict=True))
    ak = dict(arkit_morphs(r, arkit_poses(r)))
    B = np.stack([ak[n][rows].ravel() for n in ARKIT_NAMES], 1)
    # the artist's lower-face ARKit shapes (its eye and brow shapes barely reach the mouth region:
    # a least-squares mix gives them weights in the hundreds)
    lower = [n for n in ARKIT_NAMES if n.startswith(("jaw", "mouth", "cheekPuff", "nose"))]
    B_art = np.stack([art_ak[n][rows].ravel() for n in lower], 1)
    B_rig = np.stack([ak[n][rows].ravel() for n in lower], 1)
    same = {n: cos(ak[n][rows], art_ak[n][rows]) for n in lower}
    out, by_region = [], {}
    for name in VISEMES:
        a, b = morphs[name][rows], ref[name][rows]
        if not np.abs(b).any():
            out.append((name, None, None, None, None, None, None))
            continue
        w, _ = nnls(B, b.ravel())
        w_art, _ = nnls(B_art, b.ravel())
        out.append(
            (
                name,
                cos(a, b),
                float(np.linalg.norm(a) / np.linalg.norm(b)),
                cos(ceiling[name][rows], b),
                cos(B @ w, b.ravel()),
                cos(B_art @ w_art, b.ravel()),
                cos(B_rig @ w_art, b.ravel()),
            )
        )
        by_region[name] = {
            k: (
                cos(a[m], b[m]),
                float((b[m] ** 2).sum() / (b**2).sum()),
                float((a[m] ** 2).sum() / (a**2).sum()),
            )
            for k, m in parts.items()
        }
    mean = float(np.mean([o[1] for o in out if o[1] is not None]))
    return out, mean, seconds, len(rows), by_region, same


def closure_rows() -> list:
    out = []
    for label, rel in HEADS.items():
        r = facebones.rig(CORPUS / rel, clips=False, visemes=True)
        line = lip_midline(r)
        if not r.landmarks.get("mouth_found", True):
            out.append((label, "no mouth found", None, None, line))
            continue
        if not len(line.upper) or not len(line.lower):
            out.append((label, "no lip vertices at the mid-line", None, None, line))
            continue
        m = dict(r.viseme_morphs())
        out.append((label, lip_gap(r), lip_gap(r, m["viseme_PP"]), lip_gap(r, m["viseme_aa"]), line))
    return out


def rounding_rows() -> list:
    """Per head with lips: mouthPucker's travel at the chin and at the lower lip (mm: h = 200 mm),
    and viseme_U's lip gap (mm) at the mid-line and at ``SIDE_AT`` of the half mouth width."""
    from facebones.units import face_anchors

    out = []
    for label, rel in HEADS.items():
        r = facebones.rig(CORPUS / rel, clips=False, visemes=True)
        line = lip_midline(r)
        if not r.landmarks.get("mouth_found", True) or not len(line.upper) or not len(line.lower):
            continue
        mm = 200.0 / face_anchors(r)[1]
        pucker = dict(arkit_morphs(r, arkit_poses(r)))["mouthPucker"]

        def travel(key, D=pucker, r=r, mm=mm):
            near = np.argsort(np.linalg.norm(r.V - r.face.points[key].point, axis=1))[:5]
            return float(np.linalg.norm(D[near].mean(0))) * mm

        u = dict(r.viseme_morphs())["viseme_U"]
        side = lip_midline(r, SIDE_AT)
        w = line.width * mm
        gaps = (lip_gap(r, u, line) * w, lip_gap(r, u, side) * w)
        out.append((label, travel("chin"), travel("lip_lower"), *gaps))
    return out


def section(scores, mean, seconds, n_rows, closure, by_region, same, rounding=()) -> str:
    lines = [
        "## Visemes",
        "",
        "`.venv/bin/python bench/bench_visemes.py` (facebones/visemes.py, recipes in "
        "facebones/data/visemes.json; the rig built from Rocketbox's head.obj alone, with its visemes, "
        "baked as the exported file bakes them).",
        "",
        *HISTORY,
        "",
        f"### Against an artist's visemes (Rocketbox head.obj; mouth region: {n_rows} vertices within "
        f"{MOUTH_RADIUS:g} mouth width of the lips' middle, tongue excluded)",
        "",
        "| viseme | cosine | amplitude ratio | skeleton ceiling | best mix of the rig's ARKit morphs "
        "| artist's own ARKit mix | that mix on the rig's ARKit morphs |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, c, a, ceil, mix, own, own_rig in scores:
        if c is None:
            lines.append(f"| {name} | (zero in the file: out of the mean) | | | | | |")
        else:
            lines.append(
                f"| {name} | {c:.3f} | {a:.2f} | {ceil:.3f} | {mix:.3f} | {own:.3f} | {own_rig:.3f} |"
            )
    kept = [o for o in scores if o[1] is not None]
    lines += [
        "",
        f"mean cosine over {len(kept)} visemes: **{mean:.3f}** (target ≥ 0.6). Skeleton ceiling "
        f"(best per-bone rigid fit of each artist viseme through the rig's weights, "
        f"`quality.fit_bone_transforms`): {np.mean([o[3] for o in kept]):.3f}; best non-negative mix "
        f"of the rig's 52 ARKit morphs fitted to each artist viseme: {np.mean([o[4] for o in kept]):.3f}; "
        f"best non-negative mix of the artist's own lower-face ARKit shapes (arkit.npz): "
        f"{np.mean([o[5] for o in kept]):.3f}, and those weights on the rig's ARKit morphs: "
        f"{np.mean([o[6] for o in kept]):.3f} (all fitted on the artist's visemes: bounds for reading "
        "the figure, not results). The artist builds its visemes almost exactly from its own ARKit "
        "shapes, but its mix carries over to the rig's ARKit poses (transferred from ICT-FaceKit's "
        "shapes) only in part: on this head's mouth region the rig's lower-face ARKit morphs have a "
        f"median cosine of {np.median(list(same.values())):.2f} with the artist's shapes of the same "
        "name, the lowest "
        + ", ".join(f"{n} {c:.2f}" for n, c in sorted(same.items(), key=lambda kv: kv[1])[:5])
        + ". So a viseme → ARKit table, however faithful to this artist, is bounded by the ARKit "
        f"transfer, not by the table. Posing the 15 visemes took {seconds:.2f} s (the ARKit transfer "
        "included).",
        "",
        "Per region: cosine of ours with the artist's there (the artist's share of its motion in that "
        "region / ours). Upper and lower lip: within "
        f"{LIP_HALF:g} mouth widths of the mid-line, apart at the middle of the vermilion landmarks, up "
        f"to {LIP_PAST:g} mouth widths past them; corners: beyond; chin and above: past the lips.",
        "",
        "| viseme | " + " | ".join(REGION_NAMES) + " |",
        "|---|" + "---|" * len(REGION_NAMES),
    ]
    for name, reg in by_region.items():
        cells = [f"{reg[k][0]:.2f} ({reg[k][1]:.2f} / {reg[k][2]:.2f})" for k in REGION_NAMES]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "### Bilabial closure (viseme_PP), every public head",
        "",
        "Mid-line lip gap, share of the mouth width (lowest upper-lip vertex less highest lower-lip "
        "vertex at the mid-line; on lips that are one surface at rest, less the rest gap). Target for "
        "PP: ≤ 5 %.",
        "",
        "| head | lips at rest | rest gap | PP gap | aa gap (for scale) |",
        "|---|---|---|---|---|",
    ]
    for label, rest, pp, aa, line in closure:
        if pp is None:
            lines.append(f"| {label} | {rest} | - | - | - |")
            continue
        kind = "one surface (bridged)" if line.bridged else "open slit"
        if line.split == "corners":
            kind += (
                "; the rig's lip seal puts every mid-line lip vertex on one side (its mouth line lies "
                "off the lips): lips told apart at the corners' height"
            )
        ok = "✓" if pp <= 0.05 else "✗"
        lines.append(f"| {label} | {kind} | {rest:.1%} | {pp:.1%} {ok} | {aa:.1%} |")
    odd = [label for label, _, pp, aa, line in closure if pp is not None and line.split == "corners"]
    if odd:
        lines += [
            "",
            f"On {', '.join(odd)} the rig's lip seal is not at the lips (the face stage's mouth line, "
            "`features.y_mouth`, lies off them), so its jaw does not part the lips (aa's gap about 0): "
            "their PP closure holds, but trivially. That is a fault of the face stage, not of the "
            "viseme poses.",
        ]
    if rounding:
        lines += [
            "",
            "### Lip shapes and rounding, every public head with lips",
            "",
            "mouthPucker's travel (mm, h = 200 mm; mean of the 5 vertices nearest each landmark) at the "
            "chin and at the lower lip (ICT-FaceKit's own pucker: chin 1.0 mm, lower lip 6.0 mm), and "
            f"viseme_U's lip gap (mm) at the mid-line and {SIDE_AT:g} of the half mouth width off it "
            "(a round opening: about 0 there; below 0 the lips overlap).",
            "",
            "| head | pucker: chin | pucker: lower lip | U gap, mid-line | U gap, off the mid-line |",
            "|---|---|---|---|---|",
        ]
        for label, chin, lip, mid, side in rounding:
            lines.append(f"| {label} | {chin:.1f} | {lip:.1f} | {mid:.1f} | {side:.1f} |")
    return "\n".join(lines) + "\n"


def write(text: str) -> None:
    """Replace the ``## Visemes`` section of RESULTS_speech.md (or append it), keeping the rest."""
    if RESULTS.exists():
        old = RESULTS.read_text()
    else:
        old = "# Speech\n"
    if "## Visemes" in old:
        head, rest = old.split("## Visemes", 1)
        nxt = rest.find("\n## ")
        tail = rest[nxt + 1 :] if nxt >= 0 else ""
        new = head.rstrip() + "\n\n" + text + ("\n" + tail if tail else "")
    else:
        new = old.rstrip() + "\n\n" + text
    RESULTS.write_text(new)


def main():
    scores, mean, seconds, n_rows, by_region, same = artist_check()
    closure = closure_rows()
    text = section(scores, mean, seconds, n_rows, closure, by_region, same, rounding_rows())
    write(text)
    print(text)


if __name__ == "__main__":
    main()
