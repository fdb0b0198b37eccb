"""Stress bench of the face controls (issue 13): random and extreme AU mixes on every public head.

Run: .venv/bin/python bench/bench_stress.py [--poses 500] [--seed 13] [--heads ict,...]
(writes bench/RESULTS_stress.md; FACEBONES_CORPUS points at the corpus).

Every corpus head is rigged as ``facebones rig`` does (default settings, clips). Each head gets
``--poses`` control vectors: the extremes first (every AU at 1; every AU at 1 but one, for each AU;
each AU alone at 1), then seeded uniform vectors (every AU in [0, 1]). Each vector is posed by
:func:`facebones.expressions.pose` (limits applied) and, for comparison, by the raw composition
(:func:`facebones.expressions.pose_arrays`, what the rig did before limits), skinned, and checked for:

- ``lips`` (:func:`facebones.limits.lips_cross`): the upper lip's mid-line crosses below the lower
  lip's (:func:`facebones.lips.lip_midline`, :func:`~facebones.lips.lip_gap`: the lowest
  mid-line upper-lip vertex below the highest lower-lip one) by more than ``LIP_CROSS_TOL`` · h,
  and further than at rest;
- ``teeth``: a teeth vertex (a part named teeth/tooth) pokes through the lip: every teeth vertex
  that the skin covers at rest (seen from the front: the frontmost forward-facing skin triangle over
  it) is still under that triangle in the pose (barycentric coordinates, 5 % slack) but more than
  ``TOL`` · h in front of its plane (a mouth that opens uncovers the teeth, which is no artefact);
- ``lid_in_eye``: a lid skin vertex (lid-bone weight > 0.3) goes inside the eyeball (a sphere at the
  eye joint with the eye's measured radius, less 1 %) where it was outside at rest (heads with
  eyeballs only);
- ``limits``: a bone outside its limits (:func:`facebones.limits.violations`, 1e-9);
- ``flips``: a skin triangle whose normal turns by more than 90° from rest, outside the lid folds
  (triangles touching skin the lid bones move) and the mouth corners (within 0.35 of the half mouth
  width of either corner landmark), and, where the head has its own expression shapes (ICT's 53, the
  robot's 3), outside the triangles those shapes flip themselves (ICT's own ``eyeBlink_L`` flips 145
  triangles and ``jawOpen`` 54: folds are real there), and outside the mouth interior: the zones are
  :func:`facebones.limits.fold_zone`'s, the same visible skin the limits' fold cap judges, and that
  leaves out face-mask skin off the face stage's outer skin that opens onto the mouth slit (mouth
  interior welded to the face: hidden behind the lips, its folds are seen by no one; the inner lip
  pushed through the outer one turns visible lip triangles, which stay counted). Flips of the mouth
  interior are still counted apart (``interior``: poses flipping one, and the most in one pose), in
  the notes under the table.

h is the AU amplitude span (the physiognomic face height). The shipped clips are checked the same
way at every key. Pose counts are out of ``--poses``; a pose counts once per artefact kind.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import facebones  # noqa: E402
from facebones import limits as L  # noqa: E402
from facebones.expressions import AUS, face_anchors, pose, pose_arrays, pose_displacement  # noqa: E402
from facebones.lips import lip_midline  # noqa: E402

CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
HEADS = {
    "ict": ("ict-facekit/generic_neutral_mesh.obj", "ict-facekit/blendshapes.npz"),
    "lee-perry-smith": ("lee-perry-smith/LeePerrySmith.obj", None),
    "mediapipe": ("mediapipe-canonical/canonical_face_model.obj", None),
    "robot": ("robot-expressive-head/robot_head_neutral.obj", "robot-expressive-head/blendshapes.npz"),
    "suzanne": ("suzanne/suzanne.obj", None),
    "suzanneHi": ("suzanne/suzanneHi.obj", None),
    "rocketbox": ("rocketbox-female-adult-01/head.obj", "rocketbox-female-adult-01/arkit.npz"),
    "rpm": ("rpm-template-xr/head.obj", "rpm-template-xr/arkit.npz"),
}
KINDS = ("lips", "teeth", "lid_in_eye", "limits", "flips")
TOL = 0.002  # of h (≈ 0.4 mm)
WIDE_CORNER = 0.6  # a corner zone that spans the modiolus (reported beside the default 0.35)


def controls(n: int, seed: int) -> list[dict]:
    aus = list(AUS)
    out = [{a: 1.0 for a in aus}]
    out += [{a: 1.0 for a in aus if a != b} for b in aus]
    out += [{b: 1.0} for b in aus]
    rng = np.random.default_rng(seed)
    while len(out) < n:
        out.append({a: float(rng.random()) for a in aus})
    return out[:n]


def _tri_normals(V, F):
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def _bary2(p, T):
    """Barycentric coordinates (m, 3) of 2-D points p (m, 2) in triangles T (m, 3, 2)."""
    a, b, c = T[:, 0], T[:, 1], T[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    den = np.where(np.abs(den) < 1e-300, 1e-300, den)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1 - v - w, v, w], 1)


class Checker:
    """The artefact tests of one rig (module notes)."""

    def __init__(self, r, reference: np.ndarray | None):
        self.r = r
        sk = r.skeleton
        self.limits = L.rig_limits(r)
        f = r.face.features
        _, self.h, _ = face_anchors(r)
        self.P = r.frame.to_frame(r.V)
        skin = r.facial_group >= 0
        self.skin = skin
        W = np.zeros((len(r.V), len(sk.names)))
        np.add.at(W, (np.repeat(np.arange(len(r.V)), r.joints.shape[1]), r.joints.ravel()), r.weights.ravel())
        self.W = W
        pts = r.landmarks.get("points", {})
        ml, mr = pts.get("mouth_L"), pts.get("mouth_R")
        line = lip_midline(r)  # the library's own lips (limits.lips_cross judges them)
        self.lips = (line.upper, line.lower) if len(line.upper) and len(line.lower) else None
        if ml is not None and mr is not None:
            half = 0.5 * np.linalg.norm(np.asarray(ml) - np.asarray(mr))
            self.mouth = (np.asarray(ml, float), np.asarray(mr, float), half)
        else:
            self.mouth = None
        # teeth and the lip skin in front of them: for every teeth vertex, the frontmost skin triangle
        # covering it at rest (seen from the front); a pose pokes the tooth through when the vertex is
        # still under that triangle (barycentric, 5 % slack) and in front of its plane
        teeth = [F for n, F in r.parts if any(w in n.lower() for w in ("teeth", "tooth"))]
        self.teeth = None
        if teeth:
            tv = np.unique(np.concatenate(teeth).ravel())
            F = np.concatenate([F for _, F in r.parts])
            F = F[skin[F].all(1)]
            n = _tri_normals(self.P, F)
            F = F[n[:, 2] > 0]  # facing forward
            cen = self.P[F].mean(1)
            tree = cKDTree(cen[:, :2])
            _, cand = tree.query(self.P[tv, :2], k=min(24, len(F)))
            best = np.full(len(tv), -1)
            bz = np.full(len(tv), -np.inf)
            for c in range(cand.shape[1]):
                tri = F[cand[:, c]]
                b = _bary2(self.P[tv, :2], self.P[tri, :2])
                z = (b * self.P[tri, 2]).sum(1)
                ok = (b >= -1e-9).all(1) & (z > self.P[tv, 2]) & (z > bz)
                best[ok], bz[ok] = cand[ok, c], z[ok]
            has = best >= 0
            self.teeth = (tv[has], F[best[has]])
        # eyeballs and lid skin
        lid_j = [j for j, n in enumerate(sk.names) if n.startswith("lid_")]
        self.lid_v = np.flatnonzero(W[:, lid_j].sum(1) > 0.3) if lid_j else np.zeros(0, int)
        self.eyes = []
        for side, rad in (f.eye_radii or {}).items():
            if (
                f"eye_{side}" in sk.names
                and len(self.lid_v)
                and r.landmarks.get("lids", {}).get(side, {}).get("kind") == "eyeball"
            ):
                c = r.joint_positions[sk.names.index(f"eye_{side}")]
                outside = np.linalg.norm(r.V[self.lid_v] - c, axis=1) >= 0.99 * rad
                self.eyes.append((c, 0.99 * rad, self.lid_v[outside]))
        # skin triangles and the places where folds are real (the zones the limits use too)
        F, folds = L.fold_zone(r)
        self.F = F
        self.n0 = _tri_normals(r.V, F)
        self.geom_folds = folds.copy()
        self.interior = folds & ~L.fold_zone(r, interior=False)[1]  # mouth interior, no other zone
        self.ref_flips = {}
        if reference is not None:
            names, deltas = reference
            for name, D in zip(names, deltas, strict=True):
                fl = np.einsum("ij,ij->i", self.n0, _tri_normals(r.V + D, F)) < 0
                self.ref_flips[str(name)] = (int(fl.sum()), int((fl & ~self.geom_folds).sum()))
                folds |= fl
        self.folds = folds
        # the same with a corner zone that spans the modiolus (~1 cm lateral of the mouth angle)
        self.folds_wide = folds | L.fold_zone(r, corner=WIDE_CORNER)[1]

    def _teeth_front(self, P):
        tv, tri = self.teeth
        b = _bary2(P[tv, :2], P[tri, :2])
        under = (b >= -0.05).all(1)
        A, B, C = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
        n = np.cross(B - A, C - A)
        n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-300
        n *= np.sign(n[:, 2:3] + 1e-300)  # toward the front
        return under & (np.einsum("ij,ij->i", P[tv] - A, n) > TOL * self.h)

    def check(self, rot, tr) -> dict:
        r = self.r
        V = r.V + pose_displacement(r, rot, tr)
        P = r.frame.to_frame(V)
        out = dict.fromkeys(KINDS, False)
        if self.lips is not None:
            out["lips"] = bool(L.lips_cross(r, V))
        if self.teeth is not None and len(self.teeth[0]):
            out["teeth"] = bool(self._teeth_front(P).any())
        for c, rad, lid in self.eyes:
            if len(lid) and (np.linalg.norm(V[lid] - c, axis=1) < rad).any():
                out["lid_in_eye"] = True
        out["limits"] = bool(L.violations(rot, tr, self.limits, tol_rad=1e-9, tol=1e-9 * self.h))
        fl = np.einsum("ij,ij->i", self.n0, _tri_normals(V, self.F)) < 0
        out["flips"] = int((fl & ~self.folds).sum())
        out["flips_wide"] = int((fl & ~self.folds_wide).sum())
        out["flips_interior"] = int((fl & self.interior).sum())
        return out


def load_reference(rel):
    if rel is None or not (CORPUS / rel).exists():
        return None
    z = np.load(CORPUS / rel)
    return z["names"], z["deltas"]


def run_head(key, n, seed):
    src, ref = HEADS[key]
    t0 = time.perf_counter()
    r = facebones.rig(CORPUS / src)
    row = {"head": key, "vertices": len(r.V), "bones": len(r.joint_names), "rig_s": time.perf_counter() - t0}
    if not r.clips:
        row["note"] = "no face found: no controls or clips (the rig refuses to make them up)"
        return row, None
    chk = Checker(r, load_reference(ref))
    row["ref_flips"] = chk.ref_flips
    row["checks"] = {
        "lips": chk.lips is not None,
        "teeth": chk.teeth is not None,
        "lid_in_eye": bool(chk.eyes),
        "flips": f"{len(chk.F)} skin triangles, {int(chk.folds.sum())} in folds "
        f"({int(chk.interior.sum())} of them mouth interior)",
    }
    counts = {m: dict.fromkeys(KINDS, 0) for m in ("limited", "raw")}
    any_bad = {"limited": 0, "raw": 0}
    wide = {"limited": 0, "raw": 0}
    flips_max = {"limited": 0, "raw": 0}
    interior = {"limited": [0, 0], "raw": [0, 0]}  # poses flipping the mouth interior, most in one pose
    worst = {}
    t1 = time.perf_counter()
    vecs = controls(n, seed)
    for i, aus in enumerate(vecs):
        for mode, (rot, tr) in (("limited", pose(r, aus=aus)), ("raw", pose_arrays(r, aus))):
            res = chk.check(rot, tr)
            bad = False
            for k in KINDS:
                v = res[k]
                if v:
                    counts[mode][k] += 1
                    bad = True
            flips_max[mode] = max(flips_max[mode], res["flips"])
            wide[mode] += res["flips_wide"] > 0
            interior[mode][0] += res["flips_interior"] > 0
            interior[mode][1] = max(interior[mode][1], res["flips_interior"])
            any_bad[mode] += bad
            if mode == "limited" and bad and len(worst) < 6:
                worst[i] = {k: res[k] for k in KINDS if res[k]}
    row["pose_s"] = time.perf_counter() - t1
    row.update(n=len(vecs), counts=counts, any=any_bad, flips_max=flips_max, examples=worst, wide=wide)
    row["interior"] = interior
    clips = []
    for c in r.clips:
        kinds = dict.fromkeys(KINDS, 0)
        keys = range(len(c.times))
        flips = 0
        for k in keys:
            res = chk.check(c.rotations[k], c.translations[k])
            for kind in KINDS:
                kinds[kind] += bool(res[kind])
            flips = max(flips, res["flips"])
        clips.append((c.name, len(c.times), kinds, flips))
    return row, clips


HEADER = """# Stress bench: random and extreme AU mixes (issue 13)

`.venv/bin/python bench/bench_stress.py` (its docstring says what is checked and how). Each head is
rigged with the shipped defaults; the first vectors are the extremes (every AU at 1, every AU at 1
but one, each AU alone), then seeded uniform vectors in [0, 1]^18. *limited* = `expressions.pose`
(limits applied: what clips, sliders and `Rig.pose` give); *raw* = the same composition without the
limits. A pose counts once per artefact kind; *any* = poses with at least one artefact. The last
column counts the poses that flip a triangle outside a corner zone of 0.6 (not 0.35) of the half mouth
width, which spans the modiolus (~1 cm lateral of the mouth angle); it is not part of *any*.

| head | poses | mode | lips | teeth | lid in eye | off limits | flips | max flips | any | flips, modiolus |
|---|---|---|---|---|---|---|---|---|---|---|"""

CLIP_HEADER = """| head | clip | keys | lips | teeth | lid in eye | limits | flips (keys) | max flips |
|---|---|---|---|---|---|---|---|---|"""


def _cell(counts: dict, kind: str, on: bool) -> str:
    return str(counts[kind]) if on else "n/a"


def write(rows, path):
    lines = HEADER.splitlines()
    notes = []
    for row, _ in rows:
        if "counts" not in row:
            lines.append(f"| {row['head']} | – | – | – | – | – | – | – | – | {row['note']} | – |")
            continue
        ch = row["checks"]
        for mode in ("limited", "raw"):
            c = row["counts"][mode]
            cells = [_cell(c, "lips", ch["lips"]), _cell(c, "teeth", ch["teeth"])]
            cells += [_cell(c, "lid_in_eye", ch["lid_in_eye"]), str(c["limits"]), str(c["flips"])]
            cells += [str(row["flips_max"][mode]), str(row["any"][mode]), str(row["wide"][mode])]
            lines.append(f"| {row['head']} | {row['n']} | {mode} | " + " | ".join(cells) + " |")
        notes.append(
            f"- **{row['head']}**: {row['vertices']} vertices, {row['bones']} bones, "
            f"rig {row['rig_s']:.1f} s, {row['n']} × 2 poses in {row['pose_s']:.1f} s; "
            f"flips over {ch['flips']}; mouth interior (not judged) flipped in "
            + ", ".join(f"{m} {a} poses (max {b})" for m, (a, b) in row["interior"].items())
            + "."
        )
        if row["ref_flips"]:
            keep = ("eyeBlink_L", "jawOpen", "mouthUpperUp_L", "noseSneer_L", "Angry", "Surprised", "Sad")
            show = {k: v for k, v in row["ref_flips"].items() if k in keep}
            total = sum(a for a, _ in row["ref_flips"].values())
            notes.append(
                "  Its own shapes flip (all triangles; outside the lid, corner and mouth-interior zones): "
                + ", ".join(f"`{k}` {a} ({b})" for k, (a, b) in show.items())
                + f"; {total} over its {len(row['ref_flips'])} shapes."
            )
        if row["examples"]:
            ex = "; ".join(
                f"#{i}: " + ", ".join(f"{k}={v}" for k, v in d.items())
                for i, d in list(row["examples"].items())[:4]
            )
            notes.append(f"  First limited poses with an artefact (#0 = every AU at 1): {ex}.")
    lines += ["", *notes, "", "## Shipped clips (every key)", "", *CLIP_HEADER.splitlines()]
    for row, clips in rows:
        if not clips:
            continue
        clean = [c[0] for c in clips if not any(c[2].values())]
        for name, nk, kinds, flips in clips:
            if name in clean:
                continue
            cells = [str(kinds[k]) for k in ("lips", "teeth", "lid_in_eye", "limits", "flips")]
            lines.append(f"| {row['head']} | {name} | {nk} | " + " | ".join(cells) + f" | {flips} |")
        lines.append(f"| {row['head']} | the {len(clean)} other clips | | 0 | 0 | 0 | 0 | 0 | 0 |")
    Path(path).write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=500)
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--heads", default=",".join(HEADS))
    ap.add_argument("--out", default=str(HERE / "RESULTS_stress.md"))
    a = ap.parse_args(argv)
    rows = []
    for key in a.heads.split(","):
        row, clips = run_head(key, a.poses, a.seed)
        print(key, {k: row.get(k) for k in ("counts", "any", "flips_max", "note")}, flush=True)
        rows.append((row, clips))
    write(rows, a.out)
    return rows


if __name__ == "__main__":
    main()
