"""Equivariance of the rig: a turned head should get the turned rig.

    .venv/bin/python bench/bench_equivariance.py                 # writes bench/RESULTS_equivariance.md
    .venv/bin/python bench/bench_equivariance.py --heads rpm --seeds 0 --print-only

Each head is rigged as given (``facebones.rig(mesh, bones=k, seed=s, clips=False)``) and again, two ways.
*Detected frame*: the mesh turned by Q (tilts of 0.01°, 0.1° and 1° about a fixed random axis, and 5
random rotations ``Rotation.random(random_state=i)``, i = 1..5), its frame detected again. *Given
frame*: the rig as given is made with its detected frame handed back (``up``/``forward``), and every
other rig gets that frame turned by Q and tilted by T: the mesh unturned and the frame tilted by
0.01°/0.1°/1°, or the mesh turned at random with the frame turned exactly (T = I) and with a 0.01° tilt
on top; so only the stages after the frame see the tilt. The turned rig's joints are turned back (Q⁻¹)
and compared with the rig as given: each facial bone with its partner (the optimal one-to-one
assignment of least total distance), every other joint by name. Distances are in units of the face
height h (``rig.face.features.h_face`` of the rig as given). The facial layout is *the same* when every
facial bone lies within ``SAME`` · h of its partner. "frame °" is the angle between the turned rig's
frame and the turned frame of the rig as given.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

import facebones

ROOT = Path(__file__).resolve().parents[1]
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", ROOT.parent / "shared" / "corpus"))
OUT = ROOT / "bench" / "RESULTS_equivariance.md"
HEADS = {
    "ict": ("ict-facekit/generic_neutral_mesh.obj", "ICT-FaceKit (development set)"),
    "rocketbox": ("rocketbox-female-adult-01/head.obj", "Rocketbox Female_Adult_01"),
    "rpm": ("rpm-template-xr/head.obj", "Ready Player Me template (RPM)"),
    "mask": ("mediapipe-canonical/canonical_face_model.obj", "MediaPipe canonical face mask"),
}
TILTS_DEG = (0.01, 0.1, 1.0)
N_RANDOM = 5
SAME = 0.01  # a bone within 1 % of the face height of its partner is the same bone


def log(*a):
    print(*a, flush=True)


def _tilt(deg: float) -> Rotation:
    axis = np.random.default_rng(7).normal(size=3)
    return Rotation.from_rotvec(np.radians(deg) * axis / np.linalg.norm(axis))


def rotations(given: bool) -> list[tuple[str, Rotation, Rotation]]:
    """(label, Q the turn of the mesh, T the tilt of the given frame) of every turned rig.

    Detected frame: the mesh is tilted (Q = the tilt) or turned at random, T unused. Given frame: the
    mesh stays (tilts) or is turned at random, and the frame handed to the rig is the turned frame of
    the rig as given, tilted by T, so that only the stages after the frame see the tilt.
    """
    ident = Rotation.identity()
    if not given:
        out = [(f"tilt {t:g}°", _tilt(t), ident) for t in TILTS_DEG]
        return out + [(f"random {i}", Rotation.random(random_state=i), ident) for i in range(1, N_RANDOM + 1)]
    out = [(f"tilt {t:g}°", ident, _tilt(t)) for t in TILTS_DEG]
    for i in range(1, N_RANDOM + 1):
        out += [(f"random {i}", Rotation.random(random_state=i), ident)]
        out += [(f"random {i} + tilt 0.01°", Rotation.random(random_state=i), _tilt(0.01))]
    return out


def facial(r) -> np.ndarray:
    return np.array([n.startswith("face_") for n in r.joint_names])


def compare(a, b, Q: Rotation, h: float) -> dict:
    """Turned rig b against rig a: facial bones by optimal partner, other joints by name (units of h)."""
    Pa = a.joint_positions
    Pb = Q.inv().apply(b.joint_positions)
    fa, fb = facial(a), facial(b)
    A, B = Pa[fa], Pb[fb]
    D = np.linalg.norm(A[:, None] - B[None], axis=2)
    i, j = linear_sum_assignment(D)
    d = D[i, j] / h
    if len(A) != len(B):
        d = np.r_[d, np.full(abs(len(A) - len(B)), np.inf)]
    names_a = [n for n, f in zip(a.joint_names, fa, strict=True) if not f]
    idx_b = {n: k for k, n in enumerate(b.joint_names)}
    other = [
        np.linalg.norm(Pa[k] - Pb[idx_b[n]]) / h if n in idx_b else np.inf
        for k, n in enumerate(a.joint_names)
        if n in names_a
    ]
    M = b.frame.R @ Q.apply(a.frame.R).T
    ang = float(np.degrees(np.arccos(np.clip((np.trace(M) - 1) / 2, -1, 1))))
    return {
        "max": float(d.max()),
        "median": float(np.median(d)),
        "moved": int((d > SAME).sum()),
        "same": bool((d <= SAME).all()),
        "other_max": float(max(other)) if other else 0.0,
        "frame_deg": ang,
    }


def kmeans_info(r) -> dict:
    E = np.asarray(r.kmeans.run_inertias_)
    srt = np.sort(E)
    return {
        "E": float(r.kmeans.inertia_),
        "runs": len(E),
        "gap": float(srt[1] / srt[0] - 1) if len(E) > 1 else float("nan"),
    }


def run_head(name: str, bones: int, seed: int, given: bool) -> list[dict]:
    rel, _ = HEADS[name]
    m = facebones.load_mesh(CORPUS / rel)
    t = time.time()
    a = facebones.rig(m, bones=bones, seed=seed, clips=False)
    if given:  # the detected frame, handed back: the rig as given with its own frame fixed
        a = facebones.rig(m, bones=bones, seed=seed, clips=False, up=a.frame.R[1], forward=a.frame.R[2])
    base_s = time.time() - t
    h = float(a.face.features.h_face)
    rows = []
    frame = "given" if given else "detected"
    for label, Q, T in rotations(given):
        t = time.time()
        kw = {}
        if given:
            R = (Q * T).apply(a.frame.R)
            kw = {"up": R[1], "forward": R[2]}
        b = facebones.rig((Q.apply(m.V), m.parts), bones=bones, seed=seed, clips=False, **kw)
        row = {
            "head": name,
            "frame": frame,
            "bones": bones,
            "seed": seed,
            "rotation": label,
            **compare(a, b, Q, h),
        }
        row["kmeans_gap"] = kmeans_info(b)["gap"]
        row["sec"] = round(time.time() - t, 2)
        rows.append(row)
        log(json.dumps({k: (round(v, 6) if isinstance(v, float) else v) for k, v in row.items()}))
    info = kmeans_info(a)
    rows.insert(
        0,
        {
            "head": name,
            "frame": frame,
            "bones": bones,
            "seed": seed,
            "rotation": "as given",
            "base": True,
            "E": info["E"],
            "kmeans_gap": info["gap"],
            "runs": info["runs"],
            "sec": round(base_s, 2),
            "placement_s": float(a.timings.get("placement", float("nan"))),
        },
    )
    return rows


def table(rows: list[dict]) -> list[str]:
    out = [
        "| head | frame | bones | seed | rotation | frame ° | max / h | median / h "
        "| facial bones moved > 1 % h | same layout | other joints max / h |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|---|---:|",
    ]
    for r in rows:
        if r.get("base"):
            continue
        out.append(
            f"| {r['head']} | {r['frame']} | {r['bones']} | {r['seed']} | {r['rotation']} | "
            f"{r['frame_deg']:.4f} | {r['max']:.4f} | {r['median']:.5f} | {r['moved']} | "
            f"{'yes' if r['same'] else '**no**'} | {r['other_max']:.4f} |"
        )
    return out


def summary(rows: list[dict]) -> list[str]:
    out = [
        "| head | frame | bones | tilts: same | random turns: same | random turns + 0.01° tilt: same | "
        "worst max / h (tilts) | worst max / h (turns) | placement s (as given) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    keys = sorted(
        {(r["head"], r["frame"], r["bones"]) for r in rows},
        key=lambda k: (list(HEADS).index(k[0]), k[1], k[2]),
    )
    for head, fr, k in keys:
        mine = [r for r in rows if (r["head"], r["frame"], r["bones"]) == (head, fr, k)]
        rs = [r for r in mine if not r.get("base")]
        tl = [r for r in rs if r["rotation"].startswith("tilt")]
        rd = [r for r in rs if r["rotation"].startswith("random") and "tilt" not in r["rotation"]]
        rt = [r for r in rs if r["rotation"].startswith("random") and "tilt" in r["rotation"]]
        pl = [r["placement_s"] for r in mine if r.get("base")]
        frac = lambda x: f"{sum(r['same'] for r in x)}/{len(x)}" if x else "–"  # noqa: E731
        out.append(
            f"| {head} | {fr} | {k} | {frac(tl)} | {frac(rd)} | {frac(rt)} | "
            f"{max(r['max'] for r in tl):.4f} | {max(r['max'] for r in rd + rt):.4f} | {np.mean(pl):.3f} |"
        )
    return out


KM_TILTS_DEG = (0.01, 0.1, 0.3)
KM_AXES = 4  # random tilt axes per case
KMEANS_NOTE = (
    "`SymmetricFaceKMeans` (the rig's settings) on the points, weights and mouth line of the rig as given "
    "(detected frame), against the same fit on the points turned about the frame's origin by a tilt, "
    "the centres turned back; the mouth line and the mirror plane x = 0 stay. *About x*: a turn about "
    "the mirror-plane normal (the fold is unchanged, only the mouth line y = y_mouth cuts the points "
    "elsewhere); *in the mirror plane*: about random axes in x = 0 (the plane itself tilts). "
    f"{KM_AXES} axes per tilt and seed; same = every centre within {SAME:g} h of its partner."
)
KM_CASES = {
    "about x (mouth line kept)": ("x", True),
    "about x, no mouth line": ("x", False),
    "in the mirror plane (the fold tilts)": ("plane", True),
}


def kmeans_inputs(name: str, bones: int, seed: int) -> dict:
    """The face-mask points, weights and mouth line the rig's symmetric k-means is fitted on."""
    from unittest import mock

    from facebones import placement

    got = {}
    fit = placement.SymmetricFaceKMeans.fit

    def spy(self, X, sample_weight=None):
        got.update(X=np.array(X), w=None if sample_weight is None else np.array(sample_weight))
        got["split_y"] = self.split_y
        return fit(self, X, sample_weight)

    rel, _ = HEADS[name]
    with mock.patch.object(placement.SymmetricFaceKMeans, "fit", spy):
        r = facebones.rig(facebones.load_mesh(CORPUS / rel), bones=bones, seed=seed, clips=False)
    got["h"] = float(r.face.features.h_face)
    return got


def kmeans_alone(name: str, bones: int, seed: int) -> list[dict]:
    """The k-means alone on its rig's inputs, the points tilted about the frame's origin, turned back."""
    from facebones.placement import SymmetricFaceKMeans

    g = kmeans_inputs(name, bones, seed)
    X, w, h = g["X"], g["w"], g["h"]
    rng = np.random.default_rng(11)
    rows = []
    for case, (about, split) in KM_CASES.items():
        sy = g["split_y"] if split else None

        def fit(P, sy=sy):
            return SymmetricFaceKMeans(n_clusters=bones, random_state=seed, split_y=sy).fit(P, w)

        base = fit(X).cluster_centers_
        for t in KM_TILTS_DEG:
            d = []
            for _ in range(KM_AXES):
                a = np.array([1.0, 0, 0]) if about == "x" else np.r_[0.0, rng.normal(size=2)]
                Q = Rotation.from_rotvec(np.radians(t) * a / np.linalg.norm(a))
                C = Q.inv().apply(fit(Q.apply(X)).cluster_centers_)
                if len(C) != len(base):
                    d.append(np.inf)
                    continue
                D = np.linalg.norm(base[:, None] - C[None], axis=2)
                i, j = linear_sum_assignment(D)
                d.append(float(D[i, j].max()) / h)
            rows.append(
                {
                    "head": name,
                    "bones": bones,
                    "seed": seed,
                    "case": case,
                    "tilt": t,
                    "same": int(sum(x <= SAME for x in d)),
                    "n": len(d),
                    "max": max(d),
                }
            )
        log(json.dumps(rows[-1]))
    return rows


def kmeans_table(rows: list[dict]) -> list[str]:
    tilts = sorted({r["tilt"] for r in rows})
    out = [
        "| head | bones | tilt axis | " + " | ".join(f"same at {t:g}°" for t in tilts) + " | worst max / h |",
        "|---|---:|---|" + "---:|" * (len(tilts) + 1),
    ]
    keys = sorted(
        {(r["head"], r["bones"], r["case"]) for r in rows},
        key=lambda k: (list(HEADS).index(k[0]), k[1], list(KM_CASES).index(k[2])),
    )
    for head, k, case in keys:
        rs = [r for r in rows if (r["head"], r["bones"], r["case"]) == (head, k, case)]
        cells = []
        for t in tilts:
            rt = [r for r in rs if r["tilt"] == t]
            cells.append(f"{sum(r['same'] for r in rt)}/{sum(r['n'] for r in rt)}")
        out.append(
            f"| {head} | {k} | {case} | " + " | ".join(cells) + f" | {max(r['max'] for r in rs):.3f} |"
        )
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heads", nargs="+", default=list(HEADS), choices=list(HEADS))
    ap.add_argument("--bones", nargs="+", type=int, default=[20])
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--frame", nargs="+", default=["detected", "given"], choices=["detected", "given"])
    ap.add_argument("--no-kmeans", action="store_true", help="skip the k-means-alone table")
    ap.add_argument("--print-only", action="store_true")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--note", default="", help="a line for the results file (what the code was)")
    args = ap.parse_args()
    t0 = time.time()
    rows = []
    for name in args.heads:
        for k in args.bones:
            for s in args.seeds:
                for fr in args.frame:
                    rows += run_head(name, k, s, fr == "given")
    km = []
    if not args.no_kmeans:
        for name in args.heads:
            for k in args.bones:
                for s in args.seeds:
                    km += kmeans_alone(name, k, s)
    if args.json:
        args.json.write_text(json.dumps({"rigs": rows, "kmeans": km}, indent=1))
    lines = [
        "# Equivariance: the rig of a turned head, turned back",
        "",
        "Command: `" + " ".join([".venv/bin/python bench/bench_equivariance.py", *sys.argv[1:]]) + "`",
        f"Run {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} ({(time.time() - t0) / 60:.1f} min) on a "
        "shared 2-core machine.",
        "",
        *([args.note, ""] if args.note else []),
        __doc__.split("\n\n", 2)[2].strip(),
        "",
        "ICT is the development set; the other heads are not used to choose anything.",
        "",
        "## Summary",
        "",
        *summary(rows),
        "",
        *(["## The k-means alone", "", KMEANS_NOTE, "", *kmeans_table(km), ""] if km else []),
        "## Every rig",
        "",
        *table(rows),
        "",
    ]
    text = "\n".join(lines)
    log(text)
    if not args.print_only:
        from facebones.files import write_text

        write_text(OUT, text)
        log(f"wrote {OUT}")


if __name__ == "__main__":
    main()
