"""Characters (issue 20): what a rigged character keeps, what its face clips move, and whether they
agree with the rig of the same head cut out.

Run: .venv/bin/python bench/bench_characters.py   (writes bench/RESULTS_characters.md)

Per public character (../shared/corpus: Ready Player Me template, the CC0 robot, Quaternius' fox,
Rocketbox female adult 01), rigged with the CLI's defaults (``facebones.rig(path).save(out)``):
how the head was found; joints under the same parent; weights outside the head region kept (every
joint within 0.01); animations and morph-target names kept; per emotion the largest face and body
displacement at the apex (shares of the figure's size); the largest deviation of a rigid accessory
from its best rigid fit (share of the head's size); validator errors the input did not have; wall
time (the second of two runs in one process: imports and the detector's model load excluded). For
characters with a cut head (``head.obj`` + ``head_index.json``), the cosine between the emotion
displacement fields of the character's rig and of the head's rig on the same vertices. None of the
figures is fitted: the character path has no constant tuned on these files.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CORPUS = Path(os.environ.get("FACEBONES_CORPUS", HERE.parents[1] / "shared" / "corpus"))
CHARACTERS = {  # folder → file
    "rpm-template-xr": "rpm_core_Template_Mesh_XR.glb",
    "robot-expressive": "RobotExpressive.glb",
    "quaternius-fox": "Fox.glb",
    "rocketbox-female-adult-01": "rocketbox-female-adult-01.glb",
}
EMOTIONS = ("happiness", "anger", "sadness", "fear", "disgust", "surprise")
APEX_S = 0.4  # the emotion clips' apex (rest → apex 0.4 s → hold → rest)


def _positions(s, anim=None, t=0.0):
    W = s.world_matrices() if anim is None else s.world_matrices(s.animation_pose(anim, t))
    return {i: s.skinned_positions(i, W) for i, n in enumerate(s.nodes) if "mesh" in n}


def _errors(path) -> Counter:
    from facebones.validate import validate_glb

    ms = validate_glb(path)["issues"]["messages"]
    return Counter((m["code"], m["pointer"]) for m in ms if m["severity"] == 0)


def _head_cosines(folder: Path, b, out_dir: Path) -> dict | None:
    """Cosine per emotion between the character rig's and the cut head's rig's displacements."""
    import facebones
    from facebones.formats.gltf import read_scene

    idx_file, head_obj = folder / "head_index.json", folder / "head.obj"
    if not idx_file.exists() or not head_obj.exists():
        return None
    mp = json.loads(idx_file.read_text())["map"]
    if not mp or len(mp[0]) != 3:
        return None
    node_of = {b.doc["meshes"][n["mesh"]].get("name"): i for i, n in enumerate(b.nodes) if "mesh" in n}
    h = read_scene(facebones.rig(head_obj).save(out_dir / "head.glb"))
    hnode = next(i for i, n in enumerate(h.nodes) if "mesh" in n)
    out = {}
    rest_b, rest_h = _positions(b), _positions(h)
    names_b = [a["name"] for a in b.doc["animations"]]
    names_h = [a["name"] for a in h.doc["animations"]]
    for emo in EMOTIONS:
        pb = _positions(b, names_b.index(emo), APEX_S)
        ph = _positions(h, names_h.index(emo), APEX_S)
        db = np.array([pb[node_of[m]][k][v] - rest_b[node_of[m]][k][v] for m, k, v in mp])
        dh_all = np.concatenate([x - y for x, y in zip(ph[hnode], rest_h[hnode], strict=True)])
        dh = dh_all[: len(mp)]
        denom = np.linalg.norm(db) * np.linalg.norm(dh)
        out[emo] = float((db * dh).sum() / denom) if denom > 0 else 0.0
    return out


def bench(key: str, file: str, out_dir: Path) -> dict:
    import facebones
    from facebones.formats.gltf import read_scene

    src = CORPUS / key / file
    facebones.rig(src)  # warm: imports, the detector's model
    t = time.perf_counter()
    r = facebones.rig(src)
    out = r.save(out_dir / f"{key}.glb")
    wall = time.perf_counter() - t
    a, b = read_scene(src), read_scene(out)
    ch = r.report()["character"]
    row = {
        "character": key,
        "found_by": ch["found_by"],
        "head_bone": ch["head_bone"],
        "face_rig": ch["face_rig"],
    }
    row["head_vertices"] = ch["head_region_vertices"]
    row["wall_s"] = round(wall, 2)
    row["vertices"] = sum(
        b.doc["accessors"][p["attributes"]["POSITION"]]["count"]
        for m in a.doc["meshes"]
        for p in m["primitives"]
    )
    pa, pb = a.parents(), b.parents()
    joints = sorted({j for sk in a.doc["skins"] for j in sk["joints"]})
    row["joints_same_parent"] = f"{sum(pa[j] == pb[j] for j in joints)}/{len(joints)}"
    from facebones.character import weights_kept

    region = {(p["node"], p["prim"]): p["verts"] for p in r.head.pieces}
    kept, total = weights_kept(a, b, r.head)
    row["weights_kept"] = f"{kept / total:.4%}" if total else "-"
    an_a = [x.get("name") for x in a.doc.get("animations", [])]
    an_b = [x.get("name") for x in b.doc.get("animations", [])]
    row["animations_kept"] = f"{sum(x == y for x, y in zip(an_a, an_b, strict=False))}/{len(an_a)}"
    tn = lambda s: [t for m in s.doc["meshes"] for t in (m.get("extras") or {}).get("targetNames", [])]  # noqa: E731
    row["morph_names_kept"] = f"{sum(1 for t in tn(a) if t in set(tn(b)))}/{len(tn(a))}"
    rest = _positions(b)
    size = float(np.ptp(np.concatenate([v for vs in rest.values() for v in vs]), 0).max())
    head_size = float(np.ptp(np.concatenate([p["V"] for p in r.head.pieces]), 0).max())
    names = [x["name"] for x in b.doc.get("animations", [])]
    emo = {}
    rigid = [(p["node"], p["prim"]) for p in r.head.pieces if p["role"] == "rigid accessory"]
    worst_rigid = 0.0
    for e in EMOTIONS:
        if e not in names:
            continue
        pose = _positions(b, names.index(e), APEX_S)
        face = body = 0.0
        for i, vs in pose.items():
            for k, (x, y) in enumerate(zip(vs, rest[i], strict=True)):
                d = np.linalg.norm(x - y, axis=1)
                m = np.zeros(len(d), bool)
                m[region.get((i, k), [])] = True
                face, body = max(face, d[m].max(initial=0)), max(body, d[~m].max(initial=0))
                if (i, k) in rigid:
                    A, B = y - y.mean(0), x - x.mean(0)
                    U, _, Vt = np.linalg.svd(A.T @ B)
                    D = np.diag([1, 1, np.sign(np.linalg.det(U @ Vt))])
                    worst_rigid = max(worst_rigid, float(np.linalg.norm(A @ (U @ D @ Vt) - B, axis=1).max()))
        emo[e] = (face / size, body / size)
    row["face_max"] = max((f for f, _ in emo.values()), default=0.0)
    row["body_max"] = max((b_ for _, b_ in emo.values()), default=0.0)
    row["rigid_dev"] = worst_rigid / head_size if rigid else None
    try:
        new = _errors(out) - _errors(src)
        row["new_errors"] = sum(new.values())
    except Exception as exc:  # noqa: BLE001  (no node: the table says so)
        row["new_errors"] = f"validator unavailable ({type(exc).__name__})"
    rigged = ch["face_rig"] in ("added", "driven")
    row["head_cosine"] = _head_cosines(CORPUS / key, b, out_dir) if rigged else None
    return row


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for key, file in CHARACTERS.items():
            rows.append(bench(key, file, Path(tmp)))
        big = timing_30k(Path(tmp))
    load = os.getloadavg()[0]
    head = (
        "| character | vertices | head found by | head vertices | face rig | joints same parent "
        "| weights kept | animations kept | morph names kept | face max | body max | rigid dev "
        "| new validator errors | wall |"
    )
    lines = [
        "# Characters (bench/bench_characters.py)",
        "",
        f"Public characters of ../shared/corpus, rigged with the defaults; load average {load:.2f} "
        "(2 cores, shared). Face / body: the largest displacement at the emotions' apex, share of the "
        "figure's size (body = every vertex outside the head region; target ≤ 0.002). Rigid: the worst "
        "deviation of a rigid accessory from its best rigid fit, share of the head's size (target ≤ "
        "0.01). Wall: rig + write, warm process. No figure here is fitted: the character path has no "
        "constant tuned on these files.",
        "",
        head,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rigid = "-" if r["rigid_dev"] is None else f"{r['rigid_dev']:.5f}"
        found = f"{r['found_by']} ({r['head_bone']})"
        lines.append(
            f"| {r['character']} | {r['vertices']:,} | {found} | {r['head_vertices']:,} | {r['face_rig']} "
            f"| {r['joints_same_parent']} | {r['weights_kept']} | {r['animations_kept']} "
            f"| {r['morph_names_kept']} | {r['face_max']:.4f} | {r['body_max']:.5f} | {rigid} "
            f"| {r['new_errors']} | {r['wall_s']:.2f} s |"
        )
    lines += [
        "",
        "Emotion displacement on the character against the rig of its cut `head.obj` (same vertices, "
        "cosine; target: mean within 0.05 of 1, i.e. the two rigs agree):",
        "",
    ]
    lines += ["| character | " + " | ".join(EMOTIONS) + " | mean |", "|---|" + "---|" * (len(EMOTIONS) + 1)]
    for r in rows:
        c = r["head_cosine"]
        if c:
            lines.append(
                f"| {r['character']} | "
                + " | ".join(f"{c[e]:.3f}" for e in EMOTIONS)
                + f" | {np.mean(list(c.values())):.3f} |"
            )
    lines += [
        "",
        f"A {big['vertices']:,}-vertex character (RPM with copies of its skinned body and outfit meshes): "
        f"{big['wall_s']:.2f} s rig + write (target ≤ 3 s on 2 cores; load average "
        f"{os.getloadavg()[0]:.2f}).",
    ]
    (HERE / "RESULTS_characters.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines), file=sys.stderr)


def timing_30k(out_dir: Path) -> dict:
    """Wall of a ~30k-vertex character: RPM with copies of its skinned body and outfit meshes drawn
    again (the work outside the head region is per vertex, the face rig's is on the head region)."""
    import facebones
    from facebones.formats.gltf import read_scene, scene_glb

    s = read_scene(CORPUS / "rpm-template-xr" / CHARACTERS["rpm-template-xr"])
    body = [
        i
        for i, n in enumerate(s.nodes)
        if "mesh" in n and n.get("name", "").startswith(("Wolf3D_Body", "Wolf3D_Outfit"))
    ]
    total = lambda: sum(  # noqa: E731
        s.doc["accessors"][p["attributes"]["POSITION"]]["count"]
        for n in s.nodes
        if "mesh" in n
        for p in s.doc["meshes"][n["mesh"]]["primitives"]
    )
    k = 0
    while total() < 30_000:
        i = body[k % len(body)]
        s.add_node({**{kk: v for kk, v in s.nodes[i].items() if kk != "children"}, "name": f"copy{k}"})
        k += 1
    src = out_dir / "rpm30k.glb"
    src.write_bytes(scene_glb(s))
    facebones.rig(src)  # warm
    t = time.perf_counter()
    facebones.rig(src).save(out_dir / "rpm30k_rig.glb")
    return {"vertices": total(), "wall_s": round(time.perf_counter() - t, 2)}


if __name__ == "__main__":
    main()
