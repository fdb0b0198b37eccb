"""Visemes: the rig's 15 Oculus visemes against an artist's, and bilabial closure on every public head.

Run: .venv/bin/python bench/bench_visemes.py   (appends or replaces the ``## Visemes`` section of
bench/RESULTS_speech.md; about a minute)

1. Artist check: the rig of Rocketbox's head.obj (built from the mesh alone, ``viseme_poses``) is
   baked into morphs (``viseme_morphs``, clamped to the rig's limits) and each is compared with the
   artist's shape of the same name (``visemes.npz``, whose vertices are head.obj's: README of the
   folder): the cosine of the two displacement fields over the mouth region, and the amplitude
   ratio ‖ours‖ / ‖artist's‖ there. Mouth region: the vertices within ``MOUTH_RADIUS`` mouth widths
   of the middle of the lips (the ``lip_upper`` / ``lip_lower`` landmarks), all parts but the
   tongue (the rig has no tongue bone). No rigid motion is removed: the head stays still in both.
   ``viseme_sil`` is zero in the file (and here): out of the mean.
2. Bilabial closure: the mid-line lip gap of ``viseme_PP`` (:func:`facebones.visemes.lip_gap`, a
   share of the mouth width; target ≤ 5 %) on every public head, with the rest gap and ``viseme_aa``'s
   opening for scale.

Development set: the recipes (``facebones/data/visemes.json``) were written from phonetics and FACS
before the first comparison with Rocketbox's visemes (mean cosine 0.224, held out); two changes made
after it (the jaw from the rig's jawOpen pose, AU16 in the parted-lip visemes) make the current
figures development-set (the section says so). No constant was fitted numerically on them.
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
from facebones.visemes import VISEMES, lip_gap, lip_midline, viseme_morphs, viseme_poses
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


def artist_check() -> tuple[list, float, float, int]:
    from facebones.io import load_mesh

    path = CORPUS / "rocketbox-female-adult-01" / "head.obj"
    mesh = load_mesh(path)
    r = facebones.rig(path, clips=False)
    t = time.perf_counter()
    poses = viseme_poses(r)
    seconds = time.perf_counter() - t
    morphs = dict(viseme_morphs(r, poses, r.limits))
    z = np.load(CORPUS / "rocketbox-female-adult-01" / "visemes.npz")
    ref = dict(zip([str(n) for n in z["names"]], z["deltas"].astype(float), strict=True))
    rows = mouth_region(r, mesh)
    # bounds, fitted on the artist's visemes themselves (for reading the figures only): the best
    # per-bone rigid fit through the rig's weights (the skeleton's ceiling), and the best
    # non-negative mix of the rig's own ARKit morphs (what any recipe of ARKit shapes could reach)
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    moving = [n for n in VISEMES if np.abs(ref[n]).any()]
    fit = fit_bone_transforms(r.V, W, r.joint_positions, np.stack([ref[n] for n in moving])).fitted
    ceiling = dict(zip(moving, fit, strict=True))
    ak = dict(arkit_morphs(r, arkit_poses(r)))
    B = np.stack([ak[n][rows].ravel() for n in ARKIT_NAMES], 1)
    out = []
    for name in VISEMES:
        a, b = morphs[name][rows], ref[name][rows]
        if not np.abs(b).any():
            out.append((name, None, None, None, None))
            continue
        w, _ = nnls(B, b.ravel())
        out.append(
            (
                name,
                cos(a, b),
                float(np.linalg.norm(a) / np.linalg.norm(b)),
                cos(ceiling[name][rows], b),
                cos(B @ w, b.ravel()),
            )
        )
    mean = float(np.mean([o[1] for o in out if o[1] is not None]))
    return out, mean, seconds, len(rows)


def closure_rows() -> list:
    out = []
    for label, rel in HEADS.items():
        r = facebones.rig(CORPUS / rel, clips=False)
        line = lip_midline(r)
        if not r.landmarks.get("mouth_found", True):
            out.append((label, "no mouth found", None, None, line))
            continue
        if not len(line.upper) or not len(line.lower):
            out.append((label, "no lip vertices at the mid-line", None, None, line))
            continue
        m = dict(viseme_morphs(r, viseme_poses(r), r.limits))
        out.append((label, lip_gap(r), lip_gap(r, m["viseme_PP"]), lip_gap(r, m["viseme_aa"]), line))
    return out


def section(scores, mean, seconds, n_rows, closure) -> str:
    lines = [
        "## Visemes",
        "",
        "`.venv/bin/python bench/bench_visemes.py` (facebones/visemes.py, recipes in "
        "facebones/data/visemes.json; the rig built from Rocketbox's head.obj alone).",
        "",
        "**Development-set figures.** The recipes were first written from phonetics and FACS (jaw "
        "opening per phoneme: Burnett 1999, Vatikiotis-Bateson & Ostry 1995; lip shape per phoneme: "
        "Ladefoged, the Oculus reference) and the jaw was a bare turn about the jaw joint; that first, "
        "held-out comparison with these artist visemes gave a mean cosine of **0.224**. Two changes "
        "were then made after looking at it (so the figures below are development-set, this artist's "
        "visemes being the only ones here): the jaw's opening became the rig's own ARKit jawOpen pose "
        "(the mandible's turn and forward glide and the skin it carries) scaled to the same incisal "
        "opening (0.224 → 0.339), and AU16 (lower lip depressor, 0.5) was added to the visemes whose "
        "Oculus reference images show the teeth between parted lips (TH, DD, kk, CH, SS, nn, E, I), "
        "after a non-negative decomposition of the artist's visemes into its own ARKit shapes showed "
        "it lowering the lower lip in them (0.339 → 0.369). The poses are also made mirror-symmetric "
        "(no change here). No weight was fitted numerically. The table is re-measured on every run, "
        "with the AU amplitudes and ARKit poses of the day (0.369 became 0.373 when facebones/units.py "
        "changed its AU gains on 2026-12-21). The AU amplitudes (facebones/units.py "
        "`AU_GAIN`) are medians of three artists' gains, Rocketbox's FACS shapes among them.",
        "",
        f"### Against an artist's visemes (Rocketbox head.obj; mouth region: {n_rows} vertices within "
        f"{MOUTH_RADIUS:g} mouth width of the lips' middle, tongue excluded)",
        "",
        "| viseme | cosine | amplitude ratio | skeleton ceiling | best mix of the rig's ARKit morphs |",
        "|---|---|---|---|---|",
    ]
    for name, c, a, ceil, mix in scores:
        if c is None:
            lines.append(f"| {name} | (zero in the file: out of the mean) | | | |")
        else:
            lines.append(f"| {name} | {c:.3f} | {a:.2f} | {ceil:.3f} | {mix:.3f} |")
    kept = [o for o in scores if o[1] is not None]
    lines += [
        "",
        f"mean cosine over {len(kept)} visemes: **{mean:.3f}** (target ≥ 0.6). Skeleton ceiling "
        f"(best per-bone rigid fit of each artist viseme through the rig's weights, "
        f"`quality.fit_bone_transforms`): {np.mean([o[3] for o in kept]):.3f}; best non-negative mix "
        f"of the rig's 52 ARKit morphs fitted to each artist viseme: {np.mean([o[4] for o in kept]):.3f} "
        "(both fitted on the artist's visemes: bounds for reading the figure, not results). Posing the "
        f"15 visemes took {seconds:.2f} s (the ARKit transfer for the jaw and the pucker, funnel and "
        "lip-roll units included).",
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
    scores, mean, seconds, n_rows = artist_check()
    closure = closure_rows()
    text = section(scores, mean, seconds, n_rows, closure)
    write(text)
    print(text)


if __name__ == "__main__":
    main()
