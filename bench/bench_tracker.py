"""A tracker's eye: does MediaPipe's face tracker read the emotions and ARKit shapes, ours and the artists'?

Run: .venv/bin/python bench/bench_tracker.py  (writes bench/RESULTS_tracker.md; about 2-4 minutes)

Per head: the artist's reference emotions (each folder's emotions_reference.npz on the neutral
mesh it indexes: ICT's OBJ, Rocketbox's and Ready Player Me's head.obj) and the artist's own ARKit
shapes (blendshapes.npz / arkit.npz), read with :func:`facebones.face.tracker.read_poses`; then our
rig of the same neutral mesh (``facebones.rig(path, arkit=True)``, which never sees the shapes):
its six emotion clips (:func:`read_expressions`) and its 52 ARKit morphs (:func:`read_morphs`).
The rules are the library's: :func:`judge_emotions` for an emotion, :func:`morph_verdict` for a shape.
"""

import os
import time
from pathlib import Path

import numpy as np

import facebones
from facebones.face import tracker as tk
from facebones.files import write_text
from facebones.io import load_mesh

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))

#: (folder, mesh, artist's ARKit shapes, development set?)
HEADS = [
    ("ict-facekit", "generic_neutral_mesh.obj", "blendshapes.npz", True),
    ("rocketbox-female-adult-01", "head.obj", "arkit.npz", False),
    ("rpm-template-xr", "head.obj", "arkit.npz", False),
    ("mediapipe-canonical", "canonical_face_model.obj", None, False),
]
EMOTIONS = list(tk.SIGNATURES)


def arkit_name(n: str) -> str:
    """ICT's ``browDown_L`` → ARKit's ``browDownLeft`` (the person's left either way)."""
    return n[:-2] + "Left" if n.endswith("_L") else n[:-2] + "Right" if n.endswith("_R") else n


def artist(folder: str, mesh: str, shapes: str | None) -> dict:
    m = load_mesh(CORPUS / folder / mesh)
    cam = tk.face_camera({"V": m.V, "parts": m.parts})
    eyes = tk.eye_colours(m.V, m.parts)
    out = {"eyes": eyes is not None, "emotions": None, "shapes": None}
    ref_path = CORPUS / folder / "emotions_reference.npz"
    if ref_path.exists():
        ref = np.load(ref_path)
        assert np.abs(ref["neutral"] - m.V).max() < 1e-5, f"{folder}: the reference indexes another mesh"
        poses = {str(e): m.V + D for e, D in zip(ref["names"], ref["deltas"], strict=True)}
        out["emotions"] = tk.read_poses(m.V, poses, m.parts, cam, colours=eyes)
    if shapes is not None:
        bs = np.load(CORPUS / folder / shapes)
        assert np.abs(bs["neutral"] - m.V).max() < 1e-5, f"{folder}: {shapes} indexes another mesh"
        D = {arkit_name(str(n)): d for n, d in zip(bs["names"], bs["deltas"], strict=True)}
        for n in tk.BLENDSHAPE_NAMES[1:]:  # ICT splits browInnerUp and cheekPuff by side; ARKit does not
            if n not in D and n + "Left" in D and n + "Right" in D:
                D[n] = D[n + "Left"] + D[n + "Right"]
        poses = {n: m.V + d for n, d in D.items() if n in tk.BLENDSHAPE_NAMES}
        res = tk.read_poses(m.V, poses, m.parts, cam, colours=eyes, emotions=False)
        v = {n: tk.morph_verdict(p["rise"], n) for n, p in res["poses"].items() if p.get("scores")}
        out["shapes"] = v
    return out


def ours(folder: str, mesh: str) -> dict:
    t = time.perf_counter()
    r = facebones.rig(CORPUS / folder / mesh, arkit=True)
    t_rig = time.perf_counter() - t
    t = time.perf_counter()
    ex = tk.read_expressions(r)
    t_ex = time.perf_counter() - t
    t = time.perf_counter()
    mo = tk.read_morphs(r)
    t_mo = time.perf_counter() - t
    return {"ex": ex, "mo": mo, "t_rig": t_rig, "t_ex": t_ex, "t_mo": t_mo}


def cell(p: dict | None, e: str) -> str:
    if p is None:
        return "–"
    if p.get("scores") is None and "reads" not in p:
        return "no face"
    got = p.get("read_as")
    sig = p["signature_rise"][e]
    mark = "**yes**" if got == e else f"no ({got or 'none'})"
    return f"{mark} {sig:+.2f}"


def main() -> None:
    rows_e, rows_m, rows_t, notes = [], [], [], []
    per_shape: dict = {}
    ranks: dict = {}  # every rank of each output's own shape, artists' and ours
    for folder, mesh, shapes, dev in HEADS:
        print(folder, flush=True)
        a = artist(folder, mesh, shapes)
        o = ours(folder, mesh)
        label = f"{folder}{' (development set)' if dev else ''}"
        ref = a["emotions"]
        ref_n = None if ref is None else sum(ref["poses"][e]["read_as"] == e for e in EMOTIONS)
        ex = o["ex"]
        cells = []
        for e in EMOTIONS:
            r_cell = "–" if ref is None else cell(ref["poses"].get(e), e)
            ov = ex["emotions"].get(e)
            o_cell = "–" if ov is None else cell(ov, e)
            cells.append(f"{r_cell} / {o_cell}")
        ref_txt = "–" if ref_n is None else f"{ref_n} of 6"
        rows_e.append(f"| {label} | {ref_txt} | {ex['reads']} of {ex['of']} | " + " | ".join(cells) + " |")
        sh = a["shapes"]
        mo = o["mo"]
        if sh is not None:
            s_reads = sum(v["reads"] for v in sh.values())
            s_top = sum(v["in_top"] for v in sh.values())
            s_txt = f"{s_reads} / {s_top} of {len(sh)}"
        else:
            s_txt = "–"
        rows_m.append(
            f"| {label} | {'yes' if a['eyes'] else 'no'} | {s_txt} | "
            f"{mo['reads']} / {mo['in_top']} of {mo['scored']} |"
        )
        for n in tk.BLENDSHAPE_NAMES[1:]:
            s_v = (sh or {}).get(n)
            o_v = mo["morphs"].get(n)
            for v in (s_v, o_v):
                if v is not None and v["rank"] is not None:
                    ranks.setdefault(n, []).append(v["rank"])
            per_shape.setdefault(n, []).append(
                ("–" if s_v is None else ("**1**" if s_v["reads"] else str(s_v["rank"])))
                + " / "
                + ("–" if o_v is None else ("**1**" if o_v["reads"] else str(o_v["rank"])))
            )
        rows_t.append(
            f"| {folder} | {o['t_rig']:.1f} | {o['t_ex']:.2f} | {o['t_mo']:.1f} | {len(ex['warnings'])} |"
        )
        notes.append(f"- {folder}: " + ("; ".join(ex["warnings"]) or "no warnings"))
    heads = [f for f, *_ in HEADS]
    unseen = [ranks[n] for n in ranks if n.startswith(("noseSneer", "cheekSquint"))]
    lo, hi = min(min(r) for r in unseen), max(max(r) for r in unseen)
    jaw = ranks.get("jawOpen", [])
    lines = [
        "# A tracker's eye: MediaPipe's blendshapes on rendered expressions",
        "",
        "`.venv/bin/python bench/bench_tracker.py`. Each pose is rendered from the front in the head",
        "frame (grey background, the part colours, irises painted on the eyeballs when",
        "`topology.classify_parts` finds them, hair and lash cards not drawn), the camera re-framed on",
        "the tracker's landmarks of the rest render, and scored by MediaPipe's Face Landmarker models",
        "(BlazeFace, Face Mesh V2, Blendshape V2; `facebones/face/tracker.py`). Rise = pose score −",
        "rest score.",
        "",
        "Rules (`facebones.face.tracker`): an emotion **reads** when the mean rise of its signature",
        "(happiness: mouthSmile, cheekSquint; surprise: browInnerUp, browOuterUp, eyeWide, jawOpen;",
        "anger: browDown, mouthPress, eyeSquint; disgust: noseSneer, mouthUpperUp; fear: browInnerUp,",
        "eyeWide, mouthStretch; sadness: browInnerUp, mouthFrown; sides averaged) is the largest of the",
        f"six and at least {tk.MIN_RISE}. A single shape **reads as itself** when its own output rises",
        f"most of the tracker's 51 (by at least {tk.MIN_OUTPUT_RISE}); `top {tk.TOP_K}`: its rise is",
        f"among the {tk.TOP_K} largest. tongueOut has no tracker output and is not scored. The same",
        "rules read the artists' references and our rigs.",
        "",
        "## Development set, and what was chosen while looking",
        "",
        "All heads are public (the corpus). ICT-FaceKit is the development set: the rendering (irises",
        "painted on the eyeballs, hair and lash cards left out, the camera re-framed on the tracker's",
        "landmarks, 320 px) and the reading rule were chosen while looking at its renders and reads.",
        "Two choices were also made with the Rocketbox and Ready Player Me reference reads in view, so",
        "for them those heads are not strictly held out: (1) the rule is the task's own example (mean",
        "signature rise largest of the six); a variant comparing only the shapes that tell two",
        "signatures apart (browInnerUp, shared by surprise, fear and sadness, then counts for",
        "neither) read ICT 4, Rocketbox 4, RPM 3 of 6 references (before the iris painting) against",
        "5, 4, 3 for the mean rule, and was dropped; (2) the iris painting (anatomy: an 11.7 mm iris",
        "and a 4 mm pupil on a 12 mm eyeball) was kept for the eye shapes, though it moved the",
        "reference reads by one on Rocketbox (4 → 3) and none on ICT and RPM in that run. No constant",
        f"was fitted on a scored head: the floors ({tk.MIN_RISE} for a signature, {tk.MIN_OUTPUT_RISE}"
        " for one output) come from",
        "render-to-render noise on Lee Perry-Smith's scan (not in these tables), the render size and",
        "framing from the models' crop geometry. The MediaPipe canonical mask has no reference",
        "expressions and no eyeballs (eyes closed), so only our rig is read there.",
        "",
        "## Emotions: the artist's reference / our rig's clip",
        "",
        "Each cell: does it read (else what it reads as), then its own signature's mean rise.",
        "",
        "| head | reference reads | our clips read | " + " | ".join(EMOTIONS) + " |",
        "|---|---|---|" + "---|" * len(EMOTIONS),
        *rows_e,
        "",
        "## Single ARKit shapes: the artist's / our --arkit morphs",
        "",
        f"Reads as itself / in the top {tk.TOP_K}, of the shapes scored.",
        "",
        "| head | irises painted | artist's shapes | our morphs |",
        "|---|---|---|---|",
        *rows_m,
        "",
        "Rank of each shape's own output among the 51 rises, artist's / ours (**1**: reads as itself;",
        f"a plain 1: it rose most but by less than {tk.MIN_OUTPUT_RISE}; ties at no rise rank in output",
        "order):",
        "",
        "| shape | " + " | ".join(heads) + " |",
        "|---|" + "---|" * len(heads),
        *(f"| {n} | " + " | ".join(v) + " |" for n, v in per_shape.items()),
        "",
        "## Cost per rig (seconds, this 2-core machine shared with other jobs)",
        "",
        "| head | rig --arkit | read_expressions | read_morphs (52) | warnings |",
        "|---|---|---|---|---|",
        *rows_t,
        "",
        "## What the tracker cannot see on these renders",
        "",
        "- noseSneer and cheekSquint hardly rise for any head, the artists' shapes included (ranks",
        f"  {lo}-{hi} of 51): nose wrinkles and a raised cheek are mostly shading and texture detail that a",
        "  grey untextured render at this size does not show. Disgust then reads by mouthUpperUp alone",
        "  and happiness by mouthSmile alone.",
        "- Fear is read as surprise or sadness even on the artists' references: the EMFACS fear recipe",
        "  holds surprise's units (AU1+2+5+26) and the tracker scores eyeWide and mouthStretch low.",
        "- ICT's own eyeLook shapes rank 48-50: they move the lids only (the eyeball vertices do not",
        "  move: ICT turns the eyeballs separately), so the painted irises stay put.",
        "- A full jaw drop raises other mouth outputs too (on ICT's shape the two mouthDimple outputs",
        "  as much as jawOpen): the jawOpen shapes' own ranks, artists' and ours in table order, are",
        f"  {', '.join(map(str, jaw))}.",
        "",
        "## The warnings a rig report would carry",
        "",
        *notes,
        "",
    ]
    write_text(HERE / "RESULTS_tracker.md", "\n".join(lines))


if __name__ == "__main__":
    main()
