"""Emotion fidelity on the ICT head: cosine between our clip apex and the reference displacement.

Run: .venv/bin/python bench/bench_emotions.py  (writes bench/RESULTS_emotions.md;
FACEBONES_BENCH_BONES=40 for another bone count: 0.787 at 40 against 0.785 at 20)
The rig is built from the neutral mesh alone; the reference (emotions_reference.npz, built from
ICT's own blendshapes with the EMFACS recipes) is read only here, for scoring.
"""

import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from facebones.expressions import EMOTIONS, load_recipes, pose_arrays
from facebones.gltf_read import pose_globals, skin_vertices
from facebones.io import load_mesh
from facebones.pipeline import rig
from facebones.quality import fit_bone_transforms
from facebones.weights import dense_from_top

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))


def remove_rigid(V: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Displacement D (n,3) less the best rigid motion of V (Kabsch)."""
    X, Y = V - V.mean(0), (V + D) - (V + D).mean(0)
    U, _, Wt = np.linalg.svd(X.T @ Y)
    S = np.eye(3)
    S[2, 2] = np.sign(np.linalg.det(U @ Wt))
    R = U @ S @ Wt
    fitted = X @ R + (V + D).mean(0)
    return (V + D) - fitted


def cos(a, b):
    a, b = a.ravel(), b.ravel()
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-30))


ROBOT_MORPHS = {"Angry": "anger", "Surprised": "surprise", "Sad": "sadness"}


def apex_displacements(r, emotions) -> dict:
    """Skinned apex displacement (n, 3) of each emotion's pose, whole-head rigid motion removed."""
    b = len(r.joint_names)
    ibm = np.tile(np.eye(4), (b, 1, 1))
    ibm[:, :3, 3] = -r.joint_positions
    recipes = load_recipes()["emotions"]
    out = {}
    for e in emotions:
        rot, tr = pose_arrays(r, recipes[e]["aus"])
        G = pose_globals(r.joint_parents, r.joint_positions, rot, tr)
        out[e] = remove_rigid(r.V, skin_vertices(r.V, r.joints, r.weights, G, ibm) - r.V)
    return out


def ceiling(r, refs: dict, names) -> np.ndarray:
    """The most any pose of this skeleton can score: the cosine of the best fit of each reference
    by per-bone rigid transforms through the rig's own weights (``quality.fit_bone_transforms``,
    every bone, jaw and lids included), whole-head rigid motion removed as for the clips."""
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    fit = fit_bone_transforms(r.V, W, r.joint_positions, np.stack([refs[n] for n in names]), "rigid")
    return np.array([cos(remove_rigid(r.V, fit.fitted[i]), refs[n]) for i, n in enumerate(names)])


def table(rows, cols, M, amp=None, top=None) -> list:
    head = "| clip \\ reference | " + " | ".join(cols) + (" | amplitude ratio |" if amp is not None else " |")
    head += " ceiling |" if top is not None else ""
    lines = [head, "|---" * (len(cols) + 1 + (amp is not None) + (top is not None)) + "|"]
    for i, e in enumerate(rows):
        cells = [f"**{v:.2f}**" if j == i else f"{v:.2f}" for j, v in enumerate(M[i])]
        line = f"| {e} | " + " | ".join(cells) + (f" | {amp[i]:.2f} |" if amp is not None else " |")
        lines.append(line + (f" {top[i]:.2f} |" if top is not None else ""))
    return lines


def score(ours: dict, refs: dict, rows: list, cols: list):
    M = np.array([[cos(ours[e], refs[f]) for f in cols] for e in rows])
    amp = np.array(
        [
            np.linalg.norm(ours[e]) / max(np.linalg.norm(refs[c]), 1e-30)
            for e, c in zip(rows, cols, strict=True)
        ]
    )
    own = sum(int(np.argmax(M[i]) == i) for i in range(len(rows)))
    return M, amp, own


#: Seeds of the turned and scaled copies (a random rotation, a scale of 10^U(-2, 2)).
POSE_SEEDS = (1, 2, 3)
#: Vertex-clustering cells of the decimated copies, as shares of the head size (the ARKit bench's).
DECIMATE_SHARES = (0.006, 0.01)


def turned(seed: int):
    """The rotation and scale of one turned and scaled copy."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed), float(10.0 ** rng.uniform(-2, 2))


def own_scores(mesh, deltas: np.ndarray, names: list, bones: int, seed: int | None) -> tuple:
    """Own cosines (k,) and the count most similar to their own reference, for the head as given
    (seed None) or turned and scaled at random (the references turned and scaled with it)."""
    V, D = mesh.V, deltas
    if seed is not None:
        rot, sc = turned(seed)
        V, D = rot.apply(V) * sc, np.stack([rot.apply(d) * sc for d in deltas])
    r = rig(V, mesh.parts, n_bones=bones)
    ours = apex_displacements(r, names)
    refs = {n: remove_rigid(r.V, D[i]) for i, n in enumerate(names)}
    M, _, own = score(ours, refs, names, names)
    return np.diag(M), own


def robustness_section(bones: int) -> str:
    """Both tables' own cosines on copies of the heads turned and scaled at random."""
    ict = load_mesh(CORPUS / "ict-facekit" / "generic_neutral_mesh.obj")
    ict_ref = np.load(CORPUS / "ict-facekit" / "emotions_reference.npz")
    ict_names = [str(n) for n in ict_ref["names"]]
    rob = load_mesh(CORPUS / "robot-expressive-head" / "robot_head_neutral.obj")
    rob_ref = np.load(CORPUS / "robot-expressive-head" / "blendshapes.npz")
    rob_names = [ROBOT_MORPHS[str(n)] for n in rob_ref["names"]]
    lines = [
        "\n## Turned, scaled and decimated\n",
        "Each head turned by a random rotation and scaled by 10^U(−2, 2) (seeds "
        f"{', '.join(map(str, POSE_SEEDS))}), its references turned and scaled with it; the rig "
        "detects the frame and units again. ICT also decimated by vertex clustering (cells of "
        f"{' and '.join(map(str, DECIMATE_SHARES))} of its size, parts kept; a new topology), each "
        "reference carried to the new vertices as the mean of each cluster's.\n",
        "| head | copy | mean own cosine | most similar to their own |",
        "|---|---|---|---|",
    ]
    for head, mesh, deltas, names in (
        ("ict", ict, ict_ref["deltas"], ict_names),
        ("robot", rob, rob_ref["deltas"], rob_names),
    ):
        for seed in (None, *POSE_SEEDS):
            d, own = own_scores(mesh, deltas, names, bones, seed)
            label = "as given" if seed is None else f"turned and scaled, seed {seed}"
            lines.append(f"| {head} | {label} | {d.mean():.3f} | {own} of {len(names)} |")
    from bench_arkit import decimate  # the ARKit bench's vertex clustering (parts kept)

    size = float(np.linalg.norm(np.ptp(ict.V, 0)))
    for share in DECIMATE_SHARES:
        Vd, Pd, inv = decimate(ict.V, ict.parts, share * size)
        cnt = np.bincount(inv)[:, None]
        Dd = np.zeros((len(ict_names), len(Vd), 3))
        for i in range(len(ict_names)):  # each new vertex moves as the mean of its cluster
            np.add.at(Dd[i], inv, ict_ref["deltas"][i])
        Dd /= cnt[None]
        d, own = own_scores(SimpleNamespace(V=Vd, parts=Pd), Dd, ict_names, bones, None)
        k = len(ict_names)
        lines.append(f"| ict | decimated to {len(Vd)} vertices | {d.mean():.3f} | {own} of {k} |")
    lines.append(
        "\nReading (2026-12-15): the first run of the decimated rows gave 0.551 and 0.592. Three "
        "faults of the face and weight stages on a new topology were behind it, each fixed by a "
        "geometric rule and tested (`tests/test_face.py`): both rows of teeth merged into pieces "
        "that span the jaws and every tooth went to the head (the jaw opened the lips and left the "
        "teeth shut; now two-means of each piece's heights), the lip profile's deepest dip was the "
        "groove under the lower lip, 1.5 cm low (now the dip nearest where the teeth meet), and the "
        "lashes, no longer welded to the lids, kept the weights from before the lid bones (now "
        "they take the skin's final weights). None of the three changes any public head's rig. "
        "The rest of the gap to the full head is the coarser lips (the slit found 3 mm low at "
        "cells of 1 %) and the reference itself, averaged over each cluster.\n"
    )
    return "\n".join(lines) + "\n"


def robot_section(bones: int) -> str:
    m = load_mesh(CORPUS / "robot-expressive-head" / "robot_head_neutral.obj")
    r = rig(m.V, m.parts, n_bones=bones)
    ref = np.load(CORPUS / "robot-expressive-head" / "blendshapes.npz")
    names = [str(n) for n in ref["names"]]
    emotions = [ROBOT_MORPHS[n] for n in names]
    ours = apex_displacements(r, emotions)
    refs = {ROBOT_MORPHS[n]: remove_rigid(r.V, ref["deltas"][i]) for i, n in enumerate(names)}
    M, amp, own = score(ours, refs, emotions, emotions)
    top = ceiling(r, refs, emotions)
    return (
        f"\n## Robot head (its three public morphs; {int(r.skeleton.facial.sum())} facial bones)\n\n"
        "The morphs (Angry, Surprised, Sad, by Don McCurdy) are compared with our anger, surprise and "
        "sadness clips.\n\n"
        + "\n".join(
            table(emotions, [f"{n} ({e})" for n, e in zip(names, emotions, strict=True)], M, amp, top)
        )
        + f"\n\nmean own cosine {np.diag(M).mean():.3f}; clips most similar to their own morph: {own} of 3. "
        f"Target: mean ≥ 0.4 and 3 of 3. Ceiling (the best rigid fit of each morph by these bones): "
        f"mean {top.mean():.3f}.\n\n"
        "Honesty note: since 2026-12-15 these are development-set figures too. The AU amplitudes "
        "were never fitted to these morphs, but four rules were written after looking at how they "
        "move (the brow bars turn and rise, the bare eyeballs squash, nothing else moves): bare "
        "eyeballs narrow instead of turning skin as lids (`face/eyes.py`), a head where no mouth was "
        "found gets no mouth motion, brow parts that float off the skin move alone, and the brow "
        "units are shares of the brow's height above the eye. Each rule is set by geometry or FACS, "
        "not by these morphs (0.156 → 0.442 with them). Two more on 2026-12-15, after looking at "
        "this table: a bare eyeball narrows about its own middle (it has no lids to say which margin "
        "moves; AU7's lifted lower lid had slid the whole eye up, so anger matched the Sad morph's "
        "raised lower lid, 0.73, better than Angry's even squash, 0.37), and AU4 lowers the upper lid "
        "a trace as FACS says it may (as much as AU7 does): 0.442 → 0.617, 1 → 2 of 3. Sadness is the "
        "one left: EMFACS's sadness (AUs 1, 4, 15; no mouth here) moves only the brows, and 96 % of "
        "this Sad morph's motion is its eyes' raised lower lids, so the sadness clip's brows (inner "
        "ends up, their middle a little up) resemble Surprised's raised brows more. The cross-artist "
        "amplitudes (2026-12-21; held out here: no robot morph set them) cost this table 0.617 → "
        f"{np.diag(M).mean():.3f}: anger's AU5 (0.5, now at 1.95 times the base raise) opens the bare "
        "eyes against AU7's squint and AU4 lowers the brow bars 1.76 times as far, while the Angry morph "
        "only squashes the eyes.\n"
    )


#: Heads by other artists with emotion references built from their ARKit shapes (emfacs.json).
ARTIST_HEADS = {
    "rocketbox": ("Rocketbox (Microsoft, realistic woman)", "rocketbox-female-adult-01/head.obj"),
    "rpm": ("Ready Player Me (stylised-realistic man)", "rpm-template-xr/head.obj"),
}


#: The same heads' figures with the FACS base amplitudes (no gains), measured before the change.
BASE_FIGURES = {
    "rocketbox": "mean own cosine 0.349, 5 of 6; amplitude ratio 0.68–2.29 (median 1.18; 2 of 6 "
    "within 0.8–1.25)",
    "rpm": "mean own cosine 0.606, 5 of 6; amplitude ratio 0.50–0.99 (median 0.63; 2 of 6 within 0.8–1.25)",
}


#: What each artist's head is a development head for (the faults found by looking at it, below).
HEAD_NOTES = {
    "rocketbox": "It is a development head for the two fixes of 2026-12-21 (the mouth slit kept to the "
    'measured corners, the brow taper over the lids only; "Faults found" below): both were found '
    "by looking at this head's emotions against these references.",
    "rpm": 'The two fixes of 2026-12-21 ("Faults found" below) were found on Rocketbox and only '
    "checked here.",
}

#: Held-out mean own cosine and per-clip own cosines before the fixes of 2026-12-21, measured with
#: this bench's held-out scoring (``held_out_scores``) on the code before them.
BEFORE_FAULTS = {
    "ict": (0.734, (0.75, 0.65, 0.66, 0.87, 0.54, 0.93)),
    "rocketbox": (0.455, (0.24, 0.37, 0.45, 0.68, 0.35, 0.65)),
    "rpm": (0.682, (0.84, 0.46, 0.65, 0.70, 0.60, 0.85)),
    "mediapipe face mask": (0.721, (0.68, 0.63, 0.75, 0.84, 0.54, 0.88)),
}


def faults_section() -> str:
    """The faults found on Rocketbox's held-out emotions (2026-12-21): before (``BEFORE_FAULTS``) and
    now (the held-out rows of this run), with the diagnosis."""
    lines = [
        "\n## Faults found (2026-12-21)\n",
        "Diagnosed on Rocketbox (happiness, anger, disgust, sadness) and RPM (anger) by breaking the "
        "displacement of ours, of our AU field and of the reference down by face region (MediaPipe "
        "landmarks of the face stage: brows, lids, cheeks, nose, lips, corners, chin, the rest), and by "
        "comparing our jaw-side weights with the share of the chin's motion each vertex takes in the "
        "artist's own `jawOpen`. Two faults, each fixed by a rule of geometry or anatomy that holds on "
        "every head, each with a test (`tests/test_units.py`):\n",
        "1. *The mouth slit drifted off the lips toward the corners* (`face/landmarks.py::"
        "mouth_slit_curve`). The walk from the mid-line out took, strip by strip, the profile dip "
        "nearest the previous strip's; on Rocketbox's coarse lips it slid down the groove under the "
        "lower lip, ending 0.09 h (16 mm) below the commissure the detector measured (0.005 h). The lip "
        "seal then counted the lower lip's outer half as upper lip: vertices the artist's jaw carries "
        "with 86-105 % of the chin's motion (its 99th percentile) had no weight on our jaw's side, and a "
        "head bone placed 0.15 h behind the lips (face_10_M) led them. Now, where the detector measured the "
        "corners, the walk "
        "keeps to a band about the chord from the mid-line's slit to the corners, as wide as its search "
        "window at the mid-line and two bins at the corner. ICT's and RPM's curves are unchanged (their "
        "walks stayed in the band); on Rocketbox every visible lower-lip vertex within 0.8 of the "
        "mouth's half width that the artist's jaw carries with ≥ 80 % of the chin's motion now has most "
        "of its weight on our jaw's side.",
        "2. *The brow units' taper to the eye line reached the nasal root* (`units.au_field`). The taper "
        "holds the lid margin (the levator holds it while the brow moves), but it was applied across "
        "the whole width, so between the eyes, where there is no lid, AU1 lifted the skin of the nasal "
        "root a sixth to a half of its field and AU4 lowered it as little (in sadness Rocketbox's nasal "
        "root rises 53-60 ×10⁻³ h, ours rose 18-23). The taper now acts lateral of the inner canthus (|x| = "
        "0.52 of half "
        "the eye spacing: Farkas' intercanthal over interpupillary width), by a smoothstep from the "
        "mid-line.\n",
        "Held-out mean own cosine (the units' gains of the other artists, as in the summary):\n",
        "| head | before | now | per clip before (" + ", ".join(EMOTIONS) + ") | per clip now |",
        "|---|---|---|---|---|",
    ]
    for head, _, M, _, _ in HELD_OUT:
        if head not in BEFORE_FAULTS:
            continue
        mean0, per0 = BEFORE_FAULTS[head]
        d = np.diag(M)
        lines.append(
            f"| {head} | {mean0:.3f} | {d.mean():.3f} | "
            + ", ".join(f"{v:.2f}" for v in per0)
            + " | "
            + ", ".join(f"{v:.2f}" for v in d)
            + " |"
        )
    lines += [
        "\nBy fix (same scoring; held-out means ICT / Rocketbox / RPM / mask): the slit alone 0.734 / "
        "0.485 / 0.682 / 0.721, the brow taper alone 0.734 / 0.465 / 0.690 / 0.722. The fold cap "
        "(`limits.py`, pose with limits) on Rocketbox: AU26 0.42 → 0.40 of its reach (the two flipping "
        "triangles above the mouth corners remain), fear no longer capped (0.91-0.95 before), and its "
        "mouth interior no longer folds under any control (viseme_FF needed the interior exemption "
        "before); ICT and RPM unchanged. Stress bench: unchanged with limits (RESULTS_stress.md).\n",
        "Reading. Rocketbox stays far from the target (≥ 0.70) because most of the gap is not in a fault "
        "this bench can see but in the artist's convention and in our bone layout on this head. Per "
        "region, our AU field itself (before any bone fit; before the fixes) matches Rocketbox's "
        "references at cosine 0.33 (happiness), 0.48 (anger), 0.34 (disgust), 0.49 (sadness), while the "
        "bones reproduce the "
        "field at 0.80-0.90: in happiness Rocketbox's smile lifts the corners (6.6, 12.5, −0.4 ×10⁻³ h, "
        "lateral, up, forward) and the cheeks and leaves the lips still (upper 2.4, lower −1.6 up), "
        "where ICT's and RPM's lift the lips with the corners at about 0.4-0.55 of them and draw them back "
        "as "
        "far as up (ICT: corners 36, 42, −44); our AU12 (corner Gaussian, σ = 0.55 of half the eye "
        "spacing, reaching the mid-lips at 0.4 of the corner's lift, and the held-out direction "
        "(0.6, 1, −0.7) the other two artists chose) follows ICT and RPM, and the head's whole-head "
        "rigid fit then tilts the upper face to absorb our mouth's backward motion (brows and lids "
        "+5-8 forward in ours). Its disgust lifts the nose by 2 (ours 26: AU9's alar term at the "
        "other artists' gain) and its anger raises the corners (mouthPress 0.6 in the AU23 mapping: "
        "11, up) where FACS's AU23 does not; RPM's anger does the same (corners 18 up, lower lip 12 "
        "up), and that is RPM's weakest clip (0.48). The amplitude ratios (Rocketbox 0.9-3.0) are the "
        "artists' too: Rocketbox's jaw opens a third of the other two's (AU26 gain 0.33 against 1.08 "
        "and 1.26), its smile 0.42 of ours. In the bones: Rocketbox's 20 facial bones leave the brow "
        "line (0.455 h in the head frame) between a bone row at the eyes (0.35 h) and one at the "
        "glabella and temples (0.54-0.59 h), so its brows reach half their field (anger: 13 against "
        "28 ×10⁻³ h rms); RPM's brow bones also lead the forehead above them (anger moves RPM's "
        "forehead 30 down where the artist's moves 4); the bone layout is placement.py's. Two "
        "triangles above Rocketbox's mouth corners still flip under the jaw: upper-lip vertices "
        "0.045 h above the corners keep 0.2-0.7 of their weight on a corner bone under the jaw, where "
        "the lip seal fades with |x| toward the corners whatever the height (weights.py). Tried and not "
        "kept: that fade confined to a lip height of the slit frees Rocketbox's jaw (no cap) and RPM's "
        "AU20, but caps ICT's AU12 at 0.70 and costs the mask 0.722 → 0.713.\n",
    ]
    return "\n".join(lines) + "\n"


def head_scores(r, ref) -> tuple:
    """Cosine matrix, amplitude ratios and own count of the six clips on a rig against a reference npz."""
    names = [str(n) for n in ref["names"]]
    ours = apex_displacements(r, EMOTIONS)
    refs = {n: remove_rigid(r.V, ref["deltas"][i]) for i, n in enumerate(names)}
    return score(ours, refs, list(EMOTIONS), list(EMOTIONS)), refs


def held_out_scores(head: str, r, ref) -> tuple:
    """The same with the units' convention from the other two artists (bench_units.held_out)."""
    from bench_units import held_out

    with held_out(head):
        return head_scores(r, ref)[0]


#: Held-out rows for the summary table, filled by the sections as they run: (head, target, M, amp, own).
HELD_OUT: list = []


def summary_table() -> str:
    """The held-out figures of every head against the issue's targets (mean own cosine ≥ 0.70 and 6
    of 6 on full heads, ≥ 0.60 on a face mask; amplitude ratio 0.8–1.25)."""
    lines = [
        "\n## Held-out summary\n",
        "Each head scored with the units' amplitudes from the artists other than the one whose shapes "
        "built its reference (`units.unit_gains`, leave one artist out); the AU shapes were developed "
        "on ICT, so ICT's and the mask's rows are held out for the amplitudes only.\n",
        "| head | mean own cosine | own | target | amplitude ratio per clip (" + ", ".join(EMOTIONS) + ") "
        "| within 0.8–1.25 |",
        "|---|---|---|---|---|---|",
    ]
    for head, target, M, amp, own in HELD_OUT:
        d = np.diag(M).mean()
        ok = "met" if d >= target and (own == 6 or target < 0.7) else "not met"
        lines.append(
            f"| {head} | {d:.3f} | {own} of 6 | ≥ {target:.2f}: {ok} | "
            + ", ".join(f"{a:.2f}" for a in amp)
            + f" | {int(((amp >= 0.8) & (amp <= 1.25)).sum())} of 6 |"
        )
    return "\n".join(lines) + "\n"


def summary(M, amp, own) -> str:
    d = np.diag(M)
    return (
        f"mean own cosine {d.mean():.3f}; clips most similar to their own reference: {own} of 6; amplitude "
        f"ratio {amp.min():.2f}–{amp.max():.2f} (median {np.median(amp):.2f}; "
        f"{int(((amp >= 0.8) & (amp <= 1.25)).sum())} of 6 within 0.8–1.25)"
    )


def artists_section(bones: int) -> str:
    """Rocketbox and RPM: held out (the convention from the other two artists) and in force."""
    lines = []
    for head, (title, obj) in ARTIST_HEADS.items():
        m = load_mesh(CORPUS / obj)
        r = rig(m.V, m.parts, n_bones=bones)
        ref = np.load(Path(CORPUS / obj).parent / "emotions_reference.npz")
        assert np.allclose(ref["neutral"], m.V, atol=1e-4), f"{head}: the reference is not on head.obj"
        (M, amp, own), refs = head_scores(r, ref)
        Mh, amph, ownh = held_out_scores(head, r, ref)
        HELD_OUT.append((head, 0.70, Mh, amph, ownh))
        top = ceiling(r, refs, list(EMOTIONS))
        lines += [
            f"\n## {title}: {head} head.obj ({int(r.skeleton.facial.sum())} facial bones) — held out\n",
            "References: its own ARKit shapes through emfacs.json "
            f"(`{Path(obj).parent}/emotions_reference.npz`). "
            "Held out: the units' amplitudes from the other two artists only (`units.unit_gains`, "
            "leave-one-artist-out); no AU shape was revised on this head. " + HEAD_NOTES.get(head, "") + "\n",
            *table(list(EMOTIONS), list(EMOTIONS), Mh, amph, top),
            f"\nHeld out: {summary(Mh, amph, ownh)}. Ceiling mean {top.mean():.3f}.\n",
            f"With the FACS base amplitudes (before the cross-artist gains): {BASE_FIGURES[head]}.\n",
            f"With the gains in force (all three artists, this one included, so development for the "
            f"amplitudes): {summary(M, amp, own)}; per clip "
            + ", ".join(f"{e} {a:.2f}" for e, a in zip(EMOTIONS, amp, strict=True))
            + ".\n",
        ]
    return "\n".join(lines) + "\n"


def mask_section(bones: int) -> str:
    """The MediaPipe canonical face mask (vertex i = MediaPipe landmark i), its references carried
    from ICT's through the detector: the face stage casts MediaPipe's 468 landmarks onto ICT
    (``rig.face.detection.points``); landmark i takes the reference displacement of ICT's nearest
    skin vertex, turned from ICT's head frame into the mask's and scaled by the two faces' h."""
    from bench_units import held_out
    from scipy.spatial import cKDTree

    from facebones.units import face_anchors

    ict = load_mesh(CORPUS / "ict-facekit" / "generic_neutral_mesh.obj")
    ri = rig(ict.V, ict.parts, n_bones=bones)
    ref = np.load(CORPUS / "ict-facekit" / "emotions_reference.npz")
    names = [str(n) for n in ref["names"]]
    pts = ri.face.detection.points
    ok = np.all(np.isfinite(pts), axis=1)
    skin = np.flatnonzero(ri.facial_group >= 0)
    dist, near = cKDTree(ri.V[skin]).query(pts[ok])
    m = load_mesh(CORPUS / "mediapipe-canonical" / "canonical_face_model.obj")
    rm = rig(m.V, m.parts, n_bones=bones)
    scale = face_anchors(rm)[1] / face_anchors(ri)[1]
    D = np.zeros((len(names), len(m.V), 3))
    for k in range(len(names)):
        d_head = ref["deltas"][k][skin[near]] @ ri.frame.R.T
        D[k, np.flatnonzero(ok)] = d_head @ rm.frame.R * scale
    refs = {n: remove_rigid(rm.V, D[i]) for i, n in enumerate(names)}
    ours = apex_displacements(rm, EMOTIONS)
    M, amp, own = score(ours, refs, list(EMOTIONS), list(EMOTIONS))
    with held_out("ict"):
        Mh, amph, ownh = score(apex_displacements(rm, EMOTIONS), refs, list(EMOTIONS), list(EMOTIONS))
    HELD_OUT.append(("mediapipe face mask", 0.60, Mh, amph, ownh))
    h_ict = face_anchors(ri)[1]
    return (
        f"\n## MediaPipe canonical face mask ({len(m.V)} vertices, "
        f"{int(rm.skeleton.facial.sum())} facial bones)\n\n"
        "References carried from ICT's emotion references by our detector's correspondence (there is "
        "no ground-truth ICT-to-canonical map in the corpus): the face stage casts MediaPipe's 468 "
        "landmarks onto ICT, and mask vertex i (= landmark i) takes the displacement of ICT's nearest "
        f"skin vertex ({int(ok.sum())} of 468 landmarks hit; median distance "
        f"{np.median(dist) / h_ict:.4f} h, detector fit residual {ri.face.detection.fit_rms:.3f} of the "
        "eye spacing), turned into the mask's head frame and scaled by the faces' h. The mask's eyes "
        "and mouth are closed. Held out: the units' gains from Rocketbox and RPM (the reference is "
        "ICT's motion); the AU shapes are ICT-developed.\n\n"
        + "\n".join(table(list(EMOTIONS), list(EMOTIONS), Mh, amph))
        + f"\n\nHeld out: {summary(Mh, amph, ownh)}. In force: {summary(M, amp, own)}.\n"
    )


def main():
    bones = int(os.environ.get("FACEBONES_BENCH_BONES", "20"))
    m = load_mesh(CORPUS / "ict-facekit" / "generic_neutral_mesh.obj")
    r = rig(m.V, m.parts, n_bones=bones)
    ref = np.load(CORPUS / "ict-facekit" / "emotions_reference.npz")
    names = [str(n) for n in ref["names"]]
    ours = apex_displacements(r, EMOTIONS)
    refs = {n: remove_rigid(r.V, ref["deltas"][i]) for i, n in enumerate(names)}
    M, amp, own = score(ours, refs, list(EMOTIONS), list(EMOTIONS))
    diag = np.diag(M)
    top = ceiling(r, refs, list(EMOTIONS))
    Mh, amph, ownh = held_out_scores("ict", r, ref)
    HELD_OUT.clear()
    HELD_OUT.append(("ict", 0.70, Mh, amph, ownh))
    text = (
        "# Emotion fidelity\n\n`.venv/bin/python bench/bench_emotions.py`: cosine between "
        "the apex displacement of our clip and the reference displacement, whole-head rigid motion removed "
        "from both (Kabsch); amplitude ratio = ‖ours‖ / ‖reference‖. The rigs are built from the neutral "
        "meshes alone; the references are read only here, for scoring.\n\n"
        f"## ICT head ({int(r.skeleton.facial.sum())} facial bones) — development set\n\n"
        + "\n".join(table(list(EMOTIONS), list(EMOTIONS), M, amp, top))
        + f"\n\nmean own cosine {diag.mean():.3f}; clips most similar to their own reference: {own} of 6. "
        "Target: mean ≥ 0.85 and 6 of 6.\n\n"
        f"Ceiling: the most any pose of this skeleton can score, the cosine of the best fit of each "
        f"reference by per-bone rigid transforms through the rig's own weights (every bone, jaw and "
        f"lids included; `quality.fit_bone_transforms`): mean {top.mean():.3f}. The clips reach "
        f"{diag.mean() / top.mean():.0%} of it. The AU fit moves the facial bones by translations "
        "only (the jaw and lids turn).\n\n"
        "Honesty note: these are development-set figures. The rig never reads the shapes, but earlier "
        "sessions revised AU definitions after per-AU diagnostics against ICT's single ARKit shapes (AU4, "
        "AU6, AU9, AU15, AU16, AU23, AU24). Since then the anchors are measured on each head's own "
        "landmarks (MediaPipe points chosen by anatomy) and the amplitudes are shares of the physiognomic "
        "face height estimated from the eye-to-chin span (Farkas' ratio), not of ICT's face-mask height. "
        "Two choices were made while looking at this table, so they are development-set choices too: the "
        "AU2 anchor was moved from MediaPipe point 46 (the brow's lateral end) to 63 (above the outer "
        "canthus), which took the mean from 0.760 to 0.769; and the k-means mobility weights keep the "
        "proportional anchors rather than the measured ones, chosen on ICT's rigid capacity (mean over "
        "seeds 0-4 at 20 bones 0.929 against 0.907). On 2026-12-15 the brow units became shares of the "
        "brow's height above the eye (0.1 h on an adult, so the same on a typical face) and AU4 lowers the "
        "inner brow more than the outer (FACS); that was checked on this table (0.741 → 0.744). The brow "
        "units' skin term then got a taper to the eye line (the levator holds the lid margin), found by "
        "per-AU diagnostics against ICT's shapes: per AU, AU1 0.685 → 0.759, AU2 0.602 → 0.676, AU4 "
        "0.538 → 0.704 (cosine, all vertices); emotions 0.744 → 0.742. AU6 now lifts the lower lid bone too "
        "(FACS: it pushes the lower lid up; by AU7's share in the ratio of their lower-lid amplitudes): "
        "AU6 0.443 → 0.557, emotions 0.742 → 0.743. Then a composition bug was fixed: the activity gate "
        "judged every bone on the whole mix's peak, so in anger the lip tightener (AU23) fell below half "
        "the brows' field and its lip bones stayed still (AU4 + AU23 moved the lips 0); each unit now keeps "
        "its own bones in a mix. That is right for animators and costs this table 0.743 → 0.734 (anger "
        "0.57 → 0.52): AU23's field matched ICT's mouthPress/roll mix at 0.26 only. AU23 was then rewritten "
        "from FACS 2002's criteria (both lips thin and are drawn in, the mouth barely shortens: no corner "
        "term, the lips' share split equally, drawn in at −0.5): AU23 0.258 → 0.433, anger 0.52 → 0.62, "
        "emotions 0.734 → 0.750; checked on this table, so a development-set choice too. Later on "
        "2026-12-15 AU4 got FACS's lid term (it 'pushes the eye cover fold downwards and may narrow "
        "the eye aperture': the upper lid lowered a trace, as much as AU7 lowers it), for the robot's "
        "sake; here it costs 0.750 → 0.749 (ICT's browDown moves the upper lid margin by 3 % of its "
        "blink only). The blink now closes with the upper lid (`face/eyes.py::BLINK_MEET`, from "
        "anatomy: the lower lid rises 1-2 mm of the 10-12 mm fissure); no emotion has a blink, so "
        "this table is unchanged by it, while ICT's eyeBlink shapes went from 0.38 to 0.65.\n\n"
        "Amplitudes (2026-12-21): the units' amplitudes are now a cross-artist convention, each unit's "
        "intensity scaled by the median of three artists' amplitude over our FACS base field "
        "(`units.AU_GAIN`; ICT's ARKit shapes, Rocketbox's FACS shapes and RPM's ARKit shapes, "
        "`bench/bench_units.py` → RESULTS_units.md), bounded where geometry or the stress bench says "
        "so (AU7, AU45, AU17, AU23 at the base; AU10 at 1, AU12 at 1.25, AU24 at 1.5). ICT is one of the "
        "three, so the table above is development for the amplitudes too; the held-out table below "
        "uses the gains of Rocketbox and RPM alone. With the FACS base (before) this table's mean was "
        "0.749 (6 of 6) and its amplitude ratios 0.52–0.88 (2 of 6 within 0.8–1.25).\n"
        + "\n\nHeld out for the amplitudes (the units' gains from Rocketbox and RPM only, "
        "`units.unit_gains`; the AU shapes above are still ICT-developed):\n\n"
        + "\n".join(table(list(EMOTIONS), list(EMOTIONS), Mh, amph))
        + f"\n\nHeld out: {summary(Mh, amph, ownh)}. In force (development): {summary(M, amp, own)}.\n"
        + artists_section(bones)
        + mask_section(bones)
        + summary_table()
        + faults_section()
        + robot_section(bones)
        + robustness_section(bones)
    )
    (HERE / "RESULTS_emotions.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
