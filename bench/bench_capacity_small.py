"""Rigid expression capacity on small heads (RPM, Rocketbox) and ICT, with a diagnosis of where it is lost.

    .venv/bin/python bench/bench_capacity_small.py                    # writes bench/RESULTS_capacity.md
    .venv/bin/python bench/bench_capacity_small.py --print-only --heads rocketbox --seeds 0

Heads: Ready Player Me's template head (``rpm-template-xr/head.obj``, 3,006 vertices), Rocketbox
Female_Adult_01 (``rocketbox-female-adult-01/head.obj``, 2,289) with the 52 ARKit shapes of their
``arkit.npz`` (indexed on head.obj's vertices), and ICT-FaceKit (26,719, 53 shapes; the development set).
Each rig is ``facebones.rig(path, bones=k, seed=s, clips=False)``, built from the neutral mesh alone:
every rig of a head is made before that head's shapes are loaded. Capacity is
``facebones.quality.capacity`` (rigid = linearised rotation + translation per bone; affine = any 3×4 per
bone, the bound of the weights whatever the bone model), motion-weighted over the shapes.

Diagnosis, per head at seed 0: the per-shape worst list; where the rigid residual sits, by the bone that
dominates each vertex (jaw, head/neck, eyes, lids, facial bones above / below the mouth line) and by
region of the face (heights in the rig's own landmarks: brows, eyes, cheeks/nose, lips, chin); and the
face mask's size per facial bone.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import facebones
from facebones import quality as q
from facebones.weights import dense_from_top

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", ROOT.parent / "shared" / "corpus"))
OUT = ROOT / "bench" / "RESULTS_capacity.md"
HEADS = {
    "rpm": ("rpm-template-xr", "head.obj", "arkit.npz", "Ready Player Me template (RPM)"),
    "rocketbox": ("rocketbox-female-adult-01", "head.obj", "arkit.npz", "Rocketbox Female_Adult_01"),
    "ict": ("ict-facekit", "generic_neutral_mesh.obj", "blendshapes.npz", "ICT-FaceKit (development set)"),
}
BONES = (20, 40)
SEEDS = (0, 1, 2)
GOAL = {20: 0.92, 40: 0.95}
WORST = 12
NO_BONE = ("tongueOut",)  # shapes no bone of the rig can follow (no tongue bone)


def log(*a):
    print(*a, flush=True)


def load_truth(head: str, n: int) -> tuple[np.ndarray, list[str]]:
    folder, _, npz, _ = HEADS[head]
    d = np.load(CORPUS / folder / npz)
    deltas = d["deltas"].astype(np.float64)
    if deltas.shape[1] != n:
        raise RuntimeError(f"{head}: the shapes index {deltas.shape[1]} vertices, the mesh has {n}")
    return deltas, [str(x) for x in d["names"]]


def bone_class(r) -> np.ndarray:
    """Per joint: 'jaw', 'head', 'eye', 'lid', 'face↑' (facial, head side) or 'face↓' (facial, jaw side)."""
    names = r.joint_names
    par = list(r.skeleton.parents)
    jaw = names.index("jaw") if "jaw" in names else -1
    out = []
    for j, nm in enumerate(names):
        if nm == "jaw":
            out.append("jaw")
        elif nm.startswith("lid_"):
            out.append("lid")
        elif nm.startswith("eye"):
            out.append("eye")
        elif nm.startswith("face_"):
            out.append("face↓" if par[j] == jaw else "face↑")
        else:
            out.append("head")
    return np.asarray(out)


def regions(r) -> np.ndarray:
    """Per input vertex a face region from the rig's own landmark heights (head frame)."""
    lm = r.landmarks
    y = r.frame.to_frame(np.asarray(r.V, float))[:, 1]
    ye, ym, yc = (float(lm[k]) for k in ("eye_height", "mouth_height", "chin_height"))
    yn = float(r.frame.to_frame(np.asarray(lm["nose_tip"], float)[None])[0, 1])
    h = ye - ym
    face = r.depth_group == 2
    reg = np.full(len(r.V), "other", dtype=object)
    reg[face & (y > ye + 0.25 * h)] = "brow/forehead"
    reg[face & (y <= ye + 0.25 * h) & (y > ye - 0.25 * h)] = "eyes/lids"
    reg[face & (y <= ye - 0.25 * h) & (y > 0.5 * (yn + ym))] = "cheek/nose"
    reg[face & (y <= 0.5 * (yn + ym)) & (y > ym - 0.35 * (ym - yc))] = "lips"
    reg[face & (y <= ym - 0.35 * (ym - yc))] = "chin"
    return reg


def score(r, deltas, modes=("rigid",)) -> dict:
    V = np.asarray(r.V, float)
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    out = {}
    for mode in modes:
        fit = q.fit_bone_transforms(V, W, r.joint_positions, deltas, mode)
        out[mode] = q.reconstruction_capacity(deltas, fit.fitted)
        out[f"{mode}_per_shape"] = np.asarray(fit.capacity).tolist()
        if mode == "rigid":
            out["residual"] = (fit.residual**2).sum(axis=(0, 2))  # per vertex, over shapes
            out["residual_shape"] = (fit.residual**2).sum(axis=(1, 2))
    out["motion"] = float((deltas**2).sum())
    return out


def parts_of(r) -> np.ndarray:
    """Per input vertex the name of the OBJ group (part) it belongs to."""
    out = np.full(len(r.V), "?", dtype=object)
    for name, F in r.parts:
        out[np.unique(F)] = name
    return out


def diagnose(r, deltas, names, sc) -> dict:
    W = dense_from_top(r.joints, r.weights, len(r.joint_names))
    cls = bone_class(r)
    dom = cls[np.argmax(W, axis=1)]
    res, tot = sc["residual"], sc["motion"]
    by_bone = {c: float(res[dom == c].sum() / tot) for c in np.unique(dom)}
    prt = parts_of(r)
    by_part = {c: float(res[prt == c].sum() / tot) for c in np.unique(prt)}
    reg = regions(r)
    by_region = {c: float(res[reg == c].sum() / tot) for c in np.unique(reg)}
    motion_v = (deltas**2).sum(axis=(0, 2))
    by_region_cap = {
        c: 1.0 - float(res[reg == c].sum() / max(motion_v[reg == c].sum(), 1e-30)) for c in np.unique(reg)
    }
    facial = cls == "face↑"
    facial |= cls == "face↓"
    face_n = int((r.depth_group == 2).sum())
    n_inf = (r.weights > 1e-6).sum(1)
    return {
        "by_bone": by_bone,
        "by_part": by_part,
        "motion_by_part": {c: float(motion_v[prt == c].sum() / tot) for c in np.unique(prt)},
        "eyes_found": list(r.landmarks.get("eyes_found", [])),
        "mouth_parts_vertices": int(r.landmarks.get("mouth_parts_vertices", 0)),
        "by_region": by_region,
        "region_capacity": by_region_cap,
        "face_vertices_per_bone": face_n / max(int(facial.sum()), 1),
        "at_cap": float(np.mean(n_inf[r.depth_group == 2] >= r.weights.shape[1])),
        "n_mid": int(getattr(r.kmeans, "n_mid_", -1)),
    }


def run(heads, bones, seeds) -> dict:
    res = {}
    for head in heads:
        folder, fname, _, _ = HEADS[head]
        path = CORPUS / folder / fname
        rigs = {}
        for k in bones:  # every rig first, from the neutral mesh alone
            for s in seeds:
                t0 = time.perf_counter()
                rigs[k, s] = (facebones.rig(path, bones=k, seed=s, clips=False), time.perf_counter() - t0)
        n = len(next(iter(rigs.values()))[0].V)
        deltas, names = load_truth(head, n)
        h = {"vertices": n, "shapes": names, "runs": {}}
        for (k, s), (r, sec) in rigs.items():
            modes = ("rigid", "affine") if s == seeds[0] else ("rigid",)
            sc = score(r, deltas, modes)
            keep = [i for i, nm in enumerate(names) if nm not in NO_BONE]
            m = (deltas**2).sum(axis=(1, 2))
            rp = np.nan_to_num(np.asarray(sc["rigid_per_shape"], float))
            row = {
                "rigid_no_tongue": float(1.0 - ((1.0 - rp[keep]) * m[keep]).sum() / m[keep].sum()),
                "seconds": sec,
                "bones": len(r.joint_names),
                "rigid": sc["rigid"],
                "rigid_per_shape": sc["rigid_per_shape"],
            }
            if "affine" in sc:
                row["affine"] = sc["affine"]
                row["affine_per_shape"] = sc["affine_per_shape"]
                row["diag"] = diagnose(r, deltas, names, sc)
            h["runs"][f"{k}/{s}"] = row
            log(f"[{head} k={k} seed={s}] rigid {sc['rigid']:.4f} ({sec:.1f} s)")
        res[head] = h
    return res


def fmt(x) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{x:.3f}"


def table(res, bones, seeds) -> list[str]:
    L = [
        "| head | vertices | facial bones | "
        + " | ".join(f"seed {s}" for s in seeds)
        + " | mean | mean w/o tongueOut | goal |",
        "|---|---:|---:|" + "---:|" * len(seeds) + "---:|---:|---:|",
    ]
    for head, h in res.items():
        for k in bones:
            c = [h["runs"][f"{k}/{s}"]["rigid"] for s in seeds]
            nt = [h["runs"][f"{k}/{s}"]["rigid_no_tongue"] for s in seeds]
            L.append(
                f"| {HEADS[head][3]} | {h['vertices']} | {k} | "
                + " | ".join(fmt(x) for x in c)
                + f" | **{fmt(np.mean(c))}** | {fmt(np.mean(nt))} | {GOAL.get(k, float('nan')):.2f} |"
            )
    return L


def report(res, bones, seeds, argv) -> str:
    s0 = seeds[0]
    L = [
        "# Rigid expression capacity on small heads",
        "",
        f"Command: `{' '.join(['.venv/bin/python bench/bench_capacity_small.py', *argv])}`",
        f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} on a shared 2-core machine.",
        "",
        "Rigs: `facebones.rig(head.obj, bones=k, seed=s, clips=False)`, from the neutral mesh alone (each",
        "head's shapes are loaded after all its rigs are built). Capacity = 1 − Σ‖D − D̂‖² / Σ‖D‖² over the",
        "52 ARKit shapes (ICT: 53), D̂ = linear blend skinning with the rig's weights and the best rigid",
        "(linearised) transform per bone and shape (`facebones.quality.capacity`). ICT is the development",
        "set; RPM is never used to choose anything (held out).",
        "",
        "## Rigid capacity",
        "",
        *table(res, bones, seeds),
        "",
        f"## Diagnosis (seed {s0})",
        "",
        "*affine*: the same weights with any 3×4 transform per bone (what the weights allow at best);",
        "*lost*: share of all motion left in the rigid residual, by the bone that dominates each vertex",
        "and by face region (heights from the rig's landmarks); *region cap.*: capacity within a region.",
        "*face v / bone*: face-mask vertices per facial bone; *at cap*: share of face-mask vertices using",
        "all 4 influences; *n_mid*: facial bones on the mid-line.",
        "",
    ]
    for head, h in res.items():
        L += [f"### {HEADS[head][3]}", ""]
        for k in bones:
            row = h["runs"][f"{k}/{s0}"]
            d = row["diag"]
            L.append(
                f"**{k} facial bones ({row['bones']} in all)**: rigid {fmt(row['rigid'])}, affine "
                f"{fmt(row['affine'])}; face v / bone {d['face_vertices_per_bone']:.0f}; at cap "
                f"{d['at_cap']:.2f}; n_mid {d['n_mid']}; eyes found {d['eyes_found'] or 'none'}; mouth-part "
                f"vertices {d['mouth_parts_vertices']}; without tongueOut {fmt(row['rigid_no_tongue'])}."
            )
            L.append("")
            L.append("| lost, by dominant bone | " + " | ".join(d["by_bone"]) + " |")
            L.append("|---|" + "---:|" * len(d["by_bone"]))
            L.append("| share of motion | " + " | ".join(f"{v:.3f}" for v in d["by_bone"].values()) + " |")
            L.append("")
            L.append("| by part (OBJ group) | " + " | ".join(d["by_part"]) + " |")
            L.append("|---|" + "---:|" * len(d["by_part"]))
            L.append("| lost | " + " | ".join(f"{v:.3f}" for v in d["by_part"].values()) + " |")
            L.append("| motion | " + " | ".join(f"{d['motion_by_part'][c]:.3f}" for c in d["by_part"]) + " |")
            L.append("")
            L.append("| by region | " + " | ".join(d["by_region"]) + " |")
            L.append("|---|" + "---:|" * len(d["by_region"]))
            L.append("| lost | " + " | ".join(f"{v:.3f}" for v in d["by_region"].values()) + " |")
            L.append(
                "| region cap. | " + " | ".join(fmt(d["region_capacity"][c]) for c in d["by_region"]) + " |"
            )
            L.append("")
            rp = np.asarray(row["rigid_per_shape"], float)
            ap = np.asarray(row["affine_per_shape"], float)
            order = np.argsort(np.where(np.isfinite(rp), rp, np.inf))[:WORST]
            L.append(
                f"Worst {WORST} shapes: "
                + ", ".join(f"{h['shapes'][i]} {rp[i]:.2f} ({ap[i]:.2f})" for i in order)
                + " (rigid (affine))."
            )
            L.append("")
    return "\n".join(L) + "\n"


NOTES_START, NOTES_END = "<!-- notes: hand-written, kept on rerun -->", "<!-- /notes -->"


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--heads", nargs="+", default=list(HEADS), choices=list(HEADS))
    ap.add_argument("--bones", type=int, nargs="+", default=list(BONES))
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--print-only", action="store_true")
    ap.add_argument("--json", type=Path, help="also write the raw figures here")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = run(a.heads, a.bones, a.seeds)
    text = report(res, a.bones, a.seeds, argv)
    text = text.replace("on a shared", f"({(time.perf_counter() - t0) / 60:.1f} min) on a shared")
    if a.json:
        a.json.write_text(json.dumps(res, default=float))
    if a.print_only:
        log(text)
        return
    notes = ""
    if OUT.exists():
        old = OUT.read_text()
        if NOTES_START in old and NOTES_END in old:
            notes = old[old.index(NOTES_START) : old.index(NOTES_END) + len(NOTES_END)] + "\n"
    from facebones.files import write_text

    write_text(OUT, text + "\n" + notes)
    log(f"wrote {OUT}")


if __name__ == "__main__":
    main()
