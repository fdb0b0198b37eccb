"""The geometric creature frame (neck cut, muzzle, brain case) under rotation and scale; humans unchanged."""

import numpy as np
import pytest
from conftest import corpus_file
from scipy.spatial.transform import Rotation

from facebones.character import find_head
from facebones.face import find_frame
from facebones.face.frame import FRAME_WARN, sample_surface, symmetry_normal
from facebones.formats.gltf import GLTF_AXES, read_scene
from facebones.io import load_mesh

CREATURE_TOL_DEG = 25.0  # the bar for a creature's frame
HUMAN_TOL_DEG = 10.0  # the bar the detector path keeps on human heads (bench/RESULTS_face.md)
N_CASES = 6
SCALES = (0.01, 1.0, 100.0)
SEED0 = 100  # rotation seeds 101..106: not the bench's 1..20


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _fox_head():
    """The head region of the CC0 fox (corpus README: +Y up, head toward +Z), parts concatenated."""
    info = find_head(read_scene(corpus_file("quaternius-fox/Fox.glb")))
    Vs = [np.asarray(p["V"], float) for p in info.rigged]
    offs = np.cumsum([0] + [len(v) for v in Vs[:-1]])
    F = np.concatenate([np.asarray(p["F"]) + o for p, o in zip(info.rigged, offs, strict=True)])
    return np.concatenate(Vs), F, np.array([0.0, 1, 0]), np.array([0.0, 0, 1])


def _obj(rel):
    m = load_mesh(corpus_file(rel))
    return np.asarray(m.V, float), np.asarray(m.F)


def _robot():
    """The robot head; its truth is the file's +Y/+Z turned onto its symmetry plane (26° off x)."""
    V, F = _obj("robot-expressive-head/robot_head_neutral.obj")
    P, _ = sample_surface(V, F, 4000, 0)
    n, _ = symmetry_normal(P, float(np.linalg.norm(np.ptp(V, 0))))
    n = n if n[0] > 0 else -n
    r, _ = Rotation.align_vectors([n], [[1.0, 0, 0]])
    return V, F, r.apply([0.0, 1, 0]), r.apply([0.0, 0, 1])


def _suzanne():
    V, F = _obj("suzanne/suzanne.obj")  # faces +Z (checked by rendering, see tests/test_face.py)
    return V, F, np.array([0.0, 1, 0]), np.array([0.0, 0, 1])


def synthetic_creature(n_t=32, n_p=64):
    """A made quadruped head (+Y up, +Z forward): a ball with a snout, two ears and an open neck cut.

    Radius along unit direction d: 1 + 1.5·max(0, d·ẑ)^40 (a snout along +z, narrow: cos^40 falls to
    half within 11°) + 0.8·Σ max(0, d·e)^40 over two ear directions e (up, slightly back, ±x). Faces
    whose direction lies within 40° of the neck direction (back and down) are left out: the cut.
    """
    t = np.linspace(0, np.pi, n_t)
    p = np.linspace(0, 2 * np.pi, n_p, endpoint=False)
    T, Pp = np.meshgrid(t, p, indexing="ij")
    D = np.stack([np.sin(T) * np.cos(Pp), np.cos(T), np.sin(T) * np.sin(Pp)], -1).reshape(-1, 3)
    ears = [np.array([s * 0.45, 0.85, -0.2]) / np.linalg.norm([0.45, 0.85, 0.2]) for s in (-1, 1)]
    r = 1 + 1.5 * np.clip(D[:, 2], 0, None) ** 40 + sum(0.8 * np.clip(D @ e, 0, None) ** 40 for e in ears)
    V = D * r[:, None]
    F = []
    for i in range(n_t - 1):
        for j in range(n_p):
            a, b = i * n_p + j, i * n_p + (j + 1) % n_p
            c, d = a + n_p, b + n_p
            F += [[a, c, b], [b, c, d]]
    F = np.array(F)
    neck = np.array([0.0, -0.45, -0.9]) / np.linalg.norm([0.45, 0.9])
    centre = D[F].mean(1)
    keep = centre @ neck / np.linalg.norm(centre, axis=1) < np.cos(np.radians(40))
    # weld the seam and the poles so the only open boundary is the neck cut
    _, first, inv = np.unique(np.round(V, 9), axis=0, return_index=True, return_inverse=True)
    V, F = V[first], inv.ravel()[F[keep]]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])]
    return V, F, np.array([0.0, 1, 0]), np.array([0.0, 0, 1])


HEADS = {"fox": _fox_head, "robot": _robot, "suzanne": _suzanne}


def _cases():
    yield Rotation.identity(), 1.0
    for i in range(1, N_CASES + 1):
        yield Rotation.random(random_state=SEED0 + i), SCALES[i % len(SCALES)]


@pytest.mark.parametrize("name", sorted(HEADS))
def test_creature_frame_under_rotation_and_scale(name):
    """The geometric frame (what decides where no face is detected) turns and scales with the head.
    The detector is left out here for time; the full path is checked below and in bench_face.py."""
    V, F, up, fw = HEADS[name]()
    bad = []
    for rot, s in _cases():
        fr = find_frame(rot.apply(V) * s, F, detector=False).frame
        err = max(_angle(fr.R[1], rot.apply(up)), _angle(fr.R[2], rot.apply(fw)))
        if err > CREATURE_TOL_DEG:
            bad.append((round(err, 1), fr.info.get("frame_from"), round(fr.confidence, 2)))
    assert not bad, f"{name}: (error °, source, confidence) over {CREATURE_TOL_DEG}°: {bad}"


@pytest.mark.parametrize("name", sorted(HEADS))
def test_creature_full_path_finds_no_face_and_keeps_the_frame(name):
    """With the detector on, a turned creature head shows it no face and keeps its geometric frame."""
    V, F, up, fw = HEADS[name]()
    rot = Rotation.random(random_state=SEED0 + 1)
    face = find_frame(rot.apply(V) * SCALES[0], F)
    assert face.detection is None
    fr = face.frame
    assert max(_angle(fr.R[1], rot.apply(up)), _angle(fr.R[2], rot.apply(fw))) < CREATURE_TOL_DEG


@pytest.mark.parametrize("name", ["fox", "synthetic creature"])
def test_neck_and_muzzle_decide_a_cut_creature_head(name):
    """A head cut from a body with a snout: the muzzle cue decides; on the fox (a snout a fifth as wide
    as the skull) confidently, so a file-format convention does not override it when the file is turned."""
    V, F, up, fw = {**HEADS, "synthetic creature": synthetic_creature}[name]()
    rot = Rotation.random(random_state=SEED0)
    fr = find_frame(rot.apply(V), F, convention=GLTF_AXES if name == "fox" else None).frame
    assert fr.info["forward_from"].startswith("muzzle"), fr.info
    if name == "fox":
        assert fr.confidence >= FRAME_WARN
    assert max(_angle(fr.R[1], rot.apply(up)), _angle(fr.R[2], rot.apply(fw))) < CREATURE_TOL_DEG


def test_a_capped_neck_is_no_muzzle_cue():
    """Without the neck cut (the loop closed by a fan) the rule does not apply: no muzzle source."""
    V, F, _, _ = synthetic_creature()
    from facebones.topology import boundary_edges

    b = boundary_edges(F)
    c = len(V)
    V2 = np.vstack([V, V[np.unique(b)].mean(0)])
    F2 = np.vstack([F, np.c_[b, np.full(len(b), c)]])
    fr = find_frame(V2, F2, detector=False).frame
    assert not fr.info.get("forward_from", "").startswith("muzzle"), fr.info


@pytest.mark.parametrize("seed", [None, 7])
def test_human_head_keeps_the_detector_frame(seed):
    """A human head cut at the neck (Rocketbox head.obj): its far end from the neck is a cranium, not a
    muzzle, and the detector decides the frame as before."""
    V, F = _obj("rocketbox-female-adult-01/head.obj")
    rot = Rotation.identity() if seed is None else Rotation.random(random_state=seed)
    fr = find_frame(rot.apply(V), F).frame
    assert fr.info["frame_from"] in ("detector", "geometry, confirmed by the detector"), fr.info
    assert not fr.info.get("forward_from", "").startswith("muzzle"), fr.info
    err = max(_angle(fr.R[1], rot.apply([0, 1.0, 0])), _angle(fr.R[2], rot.apply([0, 0, 1.0])))
    assert err < HUMAN_TOL_DEG


def test_weak_evidence_warns():
    """A human head decimated so far (vertex clustering to 154 vertices) that the detector misses it and
    the geometric cues are weak: whatever frame comes out carries a confidence under FRAME_WARN."""
    from facebones.topology import weld, welded_faces

    V, F = _obj("lee-perry-smith/LeePerrySmith.obj")
    rep, U = weld(V, float(np.linalg.norm(np.ptp(V, 0))) / 12)
    Fw = welded_faces(F, rep)
    used = np.unique(Fw)
    remap = np.full(len(U), -1)
    remap[used] = np.arange(len(used))
    fr = find_frame(U[used], remap[Fw]).frame
    assert fr.info["frame_from"] == "geometry"
    assert fr.confidence < FRAME_WARN
