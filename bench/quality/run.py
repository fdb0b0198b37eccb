"""Rig-quality benchmark: expression capacity and weight metrics of our rig against three baselines.

Run (after scripts/setup.sh and scripts/setup_bench.sh):

    .venv/bin/python bench/quality/run.py            # full: writes bench/RESULTS_quality.md (~10 min)
    .venv/bin/python bench/quality/run.py --quick    # ICT at 20 bones, robot at 10; prints only

Heads: ICT-FaceKit (53 ARKit shapes) and the robot head (3 morphs), at 10/20/40/60 facial bones.
Methods, all scored by facebones.quality (capacity = share of the shapes' motion energy that
linear blend skinning with the method's weights reproduces, best per-bone transforms per shape):

* ours: facebones.pipeline.rig(V, parts, n_bones=k), built from the neutral mesh alone: the
  rig is called before the ground truth is loaded and never sees it.
* gaussian: paper-literal weights on our joints: Euclidean Gaussian falloff, σ = median
  nearest-joint spacing, top 4, renormalised.
* blender: Blender's automatic weights (bone heat, ARMATURE_AUTO) on our joints, through
  .venv-blender (bone from each joint to a short tail along the head's up axis); Blender's
  weights normalised and cut to 4 influences; vertices it leaves unweighted do not move.
* dembones: Dem Bones (py-dem-bones) given rest + every shape, with as many bones as our rig;
  it learns bones and weights from the ground truth (an oracle-fed baseline). Scored by its own
  reconstruction (its rigid transforms) and by our fit with its weights.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import baselines as bl  # noqa: E402
from regions import FACE_END, ict_regions  # noqa: E402

from facebones import quality as q  # noqa: E402
from facebones.constants import WELD_TOL  # noqa: E402
from facebones.errors import FacebonesError  # noqa: E402
from facebones.io import load_mesh  # noqa: E402
from facebones.pipeline import rig  # noqa: E402
from facebones.topology import weld, welded_faces  # noqa: E402
from facebones.weights import dense_from_top  # noqa: E402

ROOT = HERE.parents[1]
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", ROOT.parent / "shared" / "corpus"))
HEADS = {
    "ict": ("ict-facekit", "generic_neutral_mesh.obj"),
    "robot": ("robot-expressive-head", "robot_head_neutral.obj"),
}
BONES = (10, 20, 40, 60)
DEMBONES_ITERS = 10  # 30 (the default) took 123 s at 29 bones on ICT for +0.001 capacity over 10
TAIL = 0.25  # Blender bone length, share of the median joint spacing
METHODS = ("ours", "gaussian", "blender", "dembones")
LABEL = {
    "ours": "ours (diffusion)",
    "gaussian": "Gaussian falloff (paper)",
    "blender": "Blender bone heat",
    "dembones": "Dem Bones (own transforms)",
    "dembones_w": "Dem Bones weights, our fit",
}


def log(*a):
    print(*a, flush=True)


def load_truth(head: str, n: int) -> tuple[np.ndarray, list[str]]:
    """Ground-truth deltas (s, n, 3) and names: only for scoring, after the rig is built."""
    d = np.load(CORPUS / HEADS[head][0] / "blendshapes.npz")
    deltas, names = d["deltas"].astype(np.float64), [str(x) for x in d["names"]]
    if deltas.shape[1] != n:
        raise RuntimeError(f"{head}: deltas index {deltas.shape[1]} vertices, the mesh has {n}")
    return deltas, names


def weight_metrics(V, F, W, regions) -> dict:
    out = {
        "dirichlet": q.dirichlet_energy(V, F, W),
        "pou_error": q.partition_of_unity_error(W),
        "influences": q.influence_histogram(W, 1e-6).tolist(),
    }
    if regions:
        Ff = F[(F < FACE_END).all(1)]
        out["dirichlet_face"] = q.dirichlet_energy(V[:FACE_END], Ff, W[:FACE_END])
        out["lip_bleed"] = q.lip_bleed(W, regions["lip_upper"], regions["lip_lower"])
        out["lid_bleed"] = float(
            np.mean([q.lip_bleed(W, regions[f"lid_upper_{s}"], regions[f"lid_lower_{s}"]) for s in "LR"])
        )
        out["lid_separation"] = float(
            np.mean(
                [q.eyelid_separation(W, regions[f"lid_upper_{s}"], regions[f"lid_lower_{s}"]) for s in "LR"]
            )
        )
    return out


def run_blender(V, F, r, deltas, regions) -> dict:
    """Bone heat on our joints; after a failure, once more on merged coincident vertices (as a user would)."""
    C = r.joint_positions
    tail = TAIL * bl.median_spacing(C)
    h = bl.blender_heat(V, F, C, r.joint_parents, r.frame.R[1], tail)
    attempt = "as-is"
    first = {"failed": h["failed"], "unweighted": h["unweighted"], "seconds": h["seconds"]}
    if h["failed"] or h["unweighted"] == len(V):
        rep, U = weld(V, WELD_TOL * r.frame.size)
        hw = bl.blender_heat(U, welded_faces(F, rep), C, r.joint_parents, r.frame.R[1], tail)
        for key in ("W", "W_raw"):
            hw[key] = hw[key][rep]
        hw["unweighted"] = int((hw["W_raw"].sum(1) <= 0).sum())
        h, attempt = hw, "merged by distance after the as-is mesh failed"
    Wb = h["W"]
    out = {
        "seconds": h["seconds"],
        "wall": h["wall"],
        "failed": h["failed"],
        "unweighted": h["unweighted"],
        "attempt": attempt,
        "as_is": first,
        "max_influences_raw": h["max_influences"],
        **score(V, Wb, C, deltas),
        **weight_metrics(V, F, Wb, regions),
    }
    # Blender leaves some vertices unweighted: partition of unity over the ones it weighted
    out["pou_error"] = q.partition_of_unity_error(Wb[Wb.sum(1) > 0]) if (Wb.sum(1) > 0).any() else 1.0
    return out


def score(V, W, C, deltas, modes=("rigid", "similarity", "affine")) -> dict:
    out = {}
    for mode in modes:
        t0 = time.perf_counter()
        c = q.capacity(V, W, C, deltas, mode)
        out[mode] = c.overall
        out[f"{mode}_per_shape"] = c.per_shape.tolist()
        out[f"{mode}_fit_s"] = time.perf_counter() - t0
    return out


def run_head(head: str, bones, quick: bool, blender_ok: bool, dembones_ok: bool) -> dict:
    folder, fname = HEADS[head]
    m = load_mesh(CORPUS / folder / fname)
    V, F = m.V, m.F
    res = {"vertices": len(V), "bones": {}}
    # 1. rigs first, from the neutral mesh alone (the ground truth is not loaded yet)
    rigs = {}
    for k in bones:
        t0 = time.perf_counter()
        try:
            r = rig(V.copy(), m.parts, n_bones=k)
        except FacebonesError as e:
            rigs[k] = (None, str(e), time.perf_counter() - t0)
            continue
        rigs[k] = (r, None, time.perf_counter() - t0)
    # 2. now the ground truth, for scoring
    deltas, names = load_truth(head, len(V))
    res["shapes"] = names
    regions = None
    if head == "ict":
        lm = json.loads((CORPUS / folder / "vertex_indices.json").read_text())["idx_to_landmark_verts"]
        regions = ict_regions(V, F, np.asarray(lm))
        res["regions"] = {k: len(v) for k, v in regions.items()}
    for k in bones:
        r, err, rig_s = rigs[k]
        if r is None:
            log(f"[{head} k={k}] rig failed: {err}")
            res["bones"][k] = {"error": err}
            continue
        b = len(r.joint_names)
        C = r.joint_positions
        row = {"total_bones": b, "methods": {}}
        res["bones"][k] = row
        W = dense_from_top(r.joints, r.weights, b)
        row["methods"]["ours"] = {
            "seconds": rig_s,
            **score(V, W, C, deltas),
            **weight_metrics(V, F, W, regions),
        }
        log(f"[{head} k={k}] ours rigid {row['methods']['ours']['rigid']:.4f} ({rig_s:.1f} s)")

        t0 = time.perf_counter()
        Wg = bl.gaussian_weights(V, C)
        gs = time.perf_counter() - t0
        row["methods"]["gaussian"] = {
            "seconds": gs,
            **score(V, Wg, C, deltas),
            **weight_metrics(V, F, Wg, regions),
        }
        log(f"[{head} k={k}] gaussian rigid {row['methods']['gaussian']['rigid']:.4f}")

        if blender_ok:
            try:
                row["methods"]["blender"] = run_blender(V, F, r, deltas, regions)
                mb = row["methods"]["blender"]
                log(
                    f"[{head} k={k}] blender rigid {mb['rigid']:.4f} ({mb['seconds']:.1f} s, "
                    f"{mb['attempt']}, unweighted={mb['unweighted']})"
                )
            except Exception as e:  # recorded, the benchmark goes on
                row["methods"]["blender"] = {"error": str(e)}
                log(f"[{head} k={k}] blender failed: {e}")

        if dembones_ok:
            it = 3 if quick else DEMBONES_ITERS
            try:
                d = bl.dem_bones(V, F, deltas, b, iterations=it)
                m_s = (deltas**2).sum((1, 2))
                r_s = ((deltas - d["fitted"]) ** 2).sum((1, 2))
                entry = {
                    "seconds": d["seconds"],
                    "iterations": it,
                    "bones_returned": d["bones"],
                    "rest_error": d["rest_error"],
                    "own": q.reconstruction_capacity(deltas, d["fitted"]),
                    "own_per_shape": np.where(m_s > 0, 1 - r_s / np.where(m_s > 0, m_s, 1), np.nan).tolist(),
                    **score(V, d["W"], d["centres"], deltas),
                    **weight_metrics(V, F, d["W"], regions),
                }
                row["methods"]["dembones"] = entry
                log(
                    f"[{head} k={k}] dembones own {entry['own']:.4f}, our rigid fit {entry['rigid']:.4f} "
                    f"({d['seconds']:.1f} s, {it} iterations)"
                )
            except Exception as e:
                row["methods"]["dembones"] = {"error": str(e)}
                log(f"[{head} k={k}] dembones failed: {e}")
    return res


# ------------------------------------------------------------------------------------------- report


def _f(x, nd=3):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "–"
    return f"{x:.{nd}f}"


def _cell(res, head, k, method, key, nd=3):
    if k not in res[head]["bones"]:
        return "–"
    row = res[head]["bones"][k]
    if "error" in row:
        return "rig failed"
    m = row.get("methods", {}).get(method)
    if m is None:
        return "not run"
    if "error" in m:
        return "failed"
    return _f(m.get(key), nd)


def capacity_table(res, head, key) -> list[str]:
    bones = list(res[head]["bones"])
    hdr = ["method"] + [
        f"{k} ({res[head]['bones'][k].get('total_bones', '–')})" if k in res[head]["bones"] else str(k)
        for k in bones
    ]
    lines = ["| " + " | ".join(hdr) + " |", "|---" * len(hdr) + "|"]
    rows = [("ours", key), ("gaussian", key), ("blender", key)]
    if key == "rigid":
        rows += [("dembones", "own"), ("dembones", key)]
    else:
        rows += [("dembones", key)]
    for method, kk in rows:
        label = LABEL["dembones" if kk == "own" else ("dembones_w" if method == "dembones" else method)]
        lines.append("| " + " | ".join([label] + [_cell(res, head, k, method, kk) for k in bones]) + " |")
    return lines


def time_table(res, bones) -> list[str]:
    hdr = ["head", "method"] + [str(k) for k in bones]
    lines = ["| " + " | ".join(hdr) + " |", "|---" * len(hdr) + "|"]
    for head in res:
        for method in METHODS:
            lines.append(
                "| "
                + " | ".join(
                    [head, LABEL[method]] + [_cell(res, head, k, method, "seconds", 1) for k in bones]
                )
                + " |"
            )
    return lines


def metrics_table(res, head) -> list[str]:
    bones = list(res[head]["bones"])
    keys = [("lip_bleed", "lip bleed"), ("lid_bleed", "lid bleed"), ("lid_separation", "lid separation")]
    keys = [(a, b) for a, b in keys if head == "ict"] + [("dirichlet", "Dirichlet")]
    keys += [("dirichlet_face", "Dirichlet (face)")] if head == "ict" else []
    keys += [("pou_error", "PoU error")]
    hdr = ["bones", "method"] + [b for _, b in keys] + ["influences 0/1/2/3/4+"]
    lines = ["| " + " | ".join(hdr) + " |", "|---" * len(hdr) + "|"]
    for k in bones:
        row = res[head]["bones"].get(k, {})
        for method in METHODS:
            m = row.get("methods", {}).get(method)
            if not m or "error" in m:
                continue
            h = list(m["influences"]) + [0] * 5
            hist = "/".join(str(x) for x in h[:4] + [sum(h[4:])])
            cells = [str(k), LABEL[method]] + [_f(m.get(a), 4 if a == "pou_error" else 3) for a, _ in keys]
            lines.append("| " + " | ".join(cells + [hist]) + " |")
    return lines


def worst_table(res, head, k, n=10) -> list[str]:
    row = res[head]["bones"].get(k, {})
    if "methods" not in row:
        return ["(rig failed)"]
    names = res[head]["shapes"]
    ours = np.asarray(row["methods"]["ours"]["rigid_per_shape"], float)
    order = np.argsort(np.where(np.isfinite(ours), ours, np.inf))[:n]
    cols = [("ours", "rigid_per_shape"), ("ours", "similarity_per_shape"), ("ours", "affine_per_shape")]
    cols += [("gaussian", "rigid_per_shape"), ("blender", "rigid_per_shape"), ("dembones", "own_per_shape")]
    hdr = [
        "shape",
        "ours rigid",
        "ours similarity",
        "ours affine",
        "Gaussian rigid",
        "Blender rigid",
        "Dem Bones own",
    ]
    lines = ["| " + " | ".join(hdr) + " |", "|---" * len(hdr) + "|"]
    for i in order:
        cells = [names[i]]
        for method, key in cols:
            m = row["methods"].get(method)
            cells.append(_f(m[key][i]) if m and key in m else "–")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def plot_curve(res, bones, path: Path) -> bool:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except Exception:
        return False
    fig, axes = plt.subplots(1, len(res), figsize=(5.5 * len(res), 4), squeeze=False)
    for ax, head in zip(axes[0], res, strict=True):
        for method, key, style in (
            ("ours", "rigid", "o-"),
            ("ours", "similarity", "o--"),
            ("gaussian", "rigid", "s-"),
            ("blender", "rigid", "^-"),
            ("dembones", "own", "d-"),
        ):
            xs, ys = [], []
            for k in bones:
                m = res[head]["bones"].get(k, {}).get("methods", {}).get(method)
                if m and key in m:
                    xs.append(k)
                    ys.append(m[key])
            if xs:
                ax.plot(xs, ys, style, label=f"{LABEL[method]} {key if method != 'dembones' else ''}".strip())
        ax.set_title(f"{head}: expression capacity")
        ax.set_xlabel("facial bones")
        ax.set_ylabel("capacity")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


INTRO = """\
# Rig quality: expression capacity and weight metrics

Command: `.venv/bin/python bench/quality/run.py` (setup: `scripts/setup.sh && scripts/setup_bench.sh`;
`--quick` for ICT at 20 bones and the robot at 10, printed only). Measured {date} on this 2-core machine
(shared with other jobs: times are indicative), total {total:.1f} min. Raw numbers:
`bench/quality/results.json`, curve: `bench/quality/capacity_curve.png`.

**Capacity** = 1 − Σ‖D − D̂‖² / Σ‖D‖² over all shapes (motion-weighted): the share of the ground-truth
shapes' motion that linear blend skinning with the method's fixed weights reproduces, with the best
per-bone transforms for each shape (`facebones.quality.capacity`; *rigid* = linearised rotation +
translation about each joint, 6 unknowns a bone; *similarity* + uniform scale; *affine* = any 3×4,
an upper bound). Our rig is built from the neutral mesh only; the shapes are loaded afterwards, for
scoring. Columns: facial bones asked for (total bones with neck, head, jaw, eyes in brackets).

Methods: **ours** = `facebones.pipeline.rig` (surface diffusion); **Gaussian** = paper-literal
Euclidean falloff from our joints (σ = median nearest-joint spacing, top 4); **Blender** = Blender
5.0.1 automatic weights (bone heat, `ARMATURE_AUTO`) on our joints (bones from each joint to a tail
{tail} × joint spacing along the head's up axis), normalised, top 4; **Dem Bones** = py-dem-bones
given rest + every shape (it *sees the ground truth* and learns its own bones: an oracle-fed
reference), as many bones as ours, {iters} iterations (capped for time: 30 iterations took 123 s at
29 bones for +0.001). *Own transforms* = its own reconstruction; *weights, our fit* = its weights
re-scored with our linear fit (bone centres = weight centroids).
"""

METRICS_TEXT = """\
## Weight quality

Lip bleed: mean weight that upper-lip vertices take from lower-lip bones and vice versa (a bone is a
lower-lip bone when most of its weight mass on the two lips is on the lower lip), averaged over the
two directions: 0 = the lips part cleanly. Lid bleed: the same for the upper/lower eyelids (mean of
both eyes). Lid separation: total-variation distance between the two lids' mean weight rows (1 =
driven by disjoint bones). Dirichlet: trace(Wᵀ L W) with the clamped cotangent Laplacian over the
whole mesh (lower = smoother). PoU error: max |Σ w − 1| (Blender: over the vertices it weighted).
Influences: vertices with 0/1/2/3/≥4 weights > 1e-6.

Regions (ICT, `bench/quality/regions.py`, from the mesh and its 68 iBUG landmarks, not from the
shapes): lips = face-part vertices inside the outer lip contour (front view, landmarks 48–59), corner
tenths cut off, split into the two surface-connected pieces by the mouth slit; lids = face-part
vertices inside the eye contour scaled ×1.7, corner fifths cut off, split by the eye opening.
Sizes: {sizes}.
"""


def report(res, bones, meta) -> str:
    L = INTRO.format(
        date=meta["date"],
        total=meta["total_s"] / 60,
        tail=TAIL,
        iters=meta["dembones_iters"],
    ).splitlines() + [""]
    for head in res:
        n = res[head]["vertices"]
        s = len(res[head]["shapes"])
        L += [f"## {head} ({n} vertices, {s} shapes)", ""]
        for key in ("rigid", "similarity", "affine"):
            L += [f"### Capacity, {key}", ""] + capacity_table(res, head, key) + [""]
        hb = list(res[head]["bones"])
        fails = [f"{k}: {res[head]['bones'][k]['error']}" for k in hb if "error" in res[head]["bones"][k]]
        if fails:
            L += ["Rig failures: " + "; ".join(fails), ""]
        bf = []
        for k in hb:
            m = res[head]["bones"][k].get("methods", {}).get("blender")
            if not m or "unweighted" not in m:
                continue
            a = m["as_is"]
            txt = f"{k} bones: as-is mesh {a['unweighted']} unweighted vertices"
            txt += ", bone-heat failure warning" if a["failed"] else ", no warning"
            if m["attempt"] != "as-is":
                txt += f"; after merge by distance {m['unweighted']} unweighted"
                txt += ", warning" if m["failed"] else ", no warning"
            bf.append(txt)
        if bf:
            L += ["Blender: " + "; ".join(bf) + ".", ""]
    if meta.get("curve"):
        L += ["## Capacity curve", "", "![capacity curve](quality/capacity_curve.png)", ""]
    L += [
        "## Time (s)",
        "",
        "ours: the whole `rig()` call; Gaussian: the weights; Blender: the `parent_set`",
        "operator (the subprocess with bpy's import adds ~3 s); Dem Bones: `solve_skinning`.",
        "",
    ]
    L += time_table(res, bones) + [""]
    sizes = ", ".join(f"{k} {v}" for k, v in res.get("ict", {}).get("regions", {}).items())
    L += METRICS_TEXT.format(sizes=sizes).splitlines() + [""]
    for head in res:
        L += [f"### {head}", ""] + metrics_table(res, head) + [""]
    if "ict" in res and 20 in res["ict"]["bones"]:
        L += ["## Worst 10 ICT shapes for ours at 20 facial bones (per-shape capacity)", ""]
        L += worst_table(res, "ict", 20) + [""]
    if "robot" in res:
        L += ["## Robot head, per shape (rigid capacity, ours)", ""]
        names = res["robot"]["shapes"]
        L += ["| bones | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        for k in res["robot"]["bones"]:
            m = res["robot"]["bones"][k].get("methods", {}).get("ours")
            if m:
                L.append(f"| {k} | " + " | ".join(_f(x) for x in m["rigid_per_shape"]) + " |")
        L.append("")
    L += ["## Not achieved / caveats", ""] + [f"- {x}" for x in meta.get("caveats", [])] + [""]
    L += [NOTES_OPEN, meta.get("notes", "").strip() or "(no notes yet)", NOTES_CLOSE, ""]
    return "\n".join(L)


NOTES_OPEN, NOTES_CLOSE = "<!-- notes: hand-written, kept on rerun -->", "<!-- /notes -->"


def kept_notes(path: Path) -> str:
    """The hand-written notes section of an earlier report (kept across reruns)."""
    if not path.exists():
        return ""
    text = path.read_text()
    if NOTES_OPEN in text and NOTES_CLOSE in text:
        return text.split(NOTES_OPEN, 1)[1].split(NOTES_CLOSE, 1)[0]
    return ""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="ICT at 20 bones and robot at 10; prints only")
    ap.add_argument("--bones", default=None, help="comma-separated facial bone counts (default 10,20,40,60)")
    ap.add_argument("--heads", default="ict,robot")
    ap.add_argument("--no-blender", action="store_true")
    ap.add_argument("--no-dembones", action="store_true")
    ap.add_argument(
        "--out", default=None, help="markdown report (default bench/RESULTS_quality.md unless --quick)"
    )
    ap.add_argument(
        "--report-only", action="store_true", help="rewrite the report from bench/quality/results.json"
    )
    a = ap.parse_args(argv)
    if a.report_only:
        saved = json.loads((HERE / "results.json").read_text())
        meta, res = saved["meta"], saved["results"]
        for h in res.values():
            h["bones"] = {int(k): v for k, v in h["bones"].items()}
        out = Path(a.out or ROOT / "bench" / "RESULTS_quality.md")
        meta["notes"] = kept_notes(out)
        out.write_text(report(res, sorted({k for h in res.values() for k in h["bones"]}), meta))
        log(f"wrote {out} from results.json")
        return
    t_all = time.perf_counter()
    caveats = []
    blender_ok = not a.no_blender
    if blender_ok:
        why = bl.blender_available()
        if why:
            blender_ok = False
            caveats.append(f"Blender baseline not run: {why}.")
            log("blender:", why)
    dembones_ok = not a.no_dembones
    if dembones_ok:
        try:
            import py_dem_bones  # noqa: F401
        except ImportError as e:
            dembones_ok = False
            caveats.append(f"Dem Bones baseline not run: {e} (run scripts/setup_bench.sh).")
    res = {}
    heads = a.heads.split(",")
    for head in heads:
        if a.quick:
            bones = (20,) if head == "ict" else (10,)
        elif a.bones:
            bones = tuple(int(x) for x in a.bones.split(","))
        else:
            bones = BONES
        res[head] = run_head(head, bones, a.quick, blender_ok, dembones_ok)
    all_bones = sorted({k for h in res.values() for k in h["bones"]})
    meta = {
        "date": time.strftime("%Y-%m-%d"),
        "total_s": time.perf_counter() - t_all,
        "dembones_iters": 3 if a.quick else DEMBONES_ITERS,
        "caveats": caveats,
    }
    out = a.out or (None if a.quick else str(ROOT / "bench" / "RESULTS_quality.md"))
    if out:
        meta["curve"] = plot_curve(res, all_bones, HERE / "capacity_curve.png")
        meta["caveats"] += CAVEATS
        meta["notes"] = kept_notes(Path(out))
        (HERE / "results.json").write_text(
            json.dumps({"meta": meta, "results": res}, indent=1, default=float)
        )
        Path(out).write_text(report(res, all_bones, meta))
        log(f"wrote {out} ({meta['total_s']:.0f} s)")
    else:
        print(report(res, all_bones, meta))


CAVEATS = [
    "Rigid capacity uses linearised rotations (R ≈ I + [ω]×), so large rotations (eyeLook*, jawOpen) are"
    " scored with a linear model; a true rotation would add a small second-order term either way.",
    "Dem Bones iterations are capped (see above); it fits the very shapes it is scored on.",
    "Blender's vertex groups are cut to 4 influences and renormalised (glTF plays 4); unweighted vertices"
    " (teeth, eye blend: bone heat reaches only what the bones 'see') stay still and count as residual.",
    "Lip and eyelid metrics exist for ICT only (the robot has no landmarks).",
    "Times are wall-clock on a 2-core machine shared with other jobs running at the same time; the same"
    " Dem Bones call varied 13–75 s between runs.",
    "Other engineers edit facebones/ in the same working tree: 'ours' is whatever the pipeline was at run"
    " time (rerun to update).",
]


if __name__ == "__main__":
    main()
