"""Scale (issue 12): classify_parts linear in vertices + components, and large inputs rigged on a
proxy (facebones.proxy) with the weights carried back to every input vertex.

Speed figures live in bench/bench_scale.py (bench/RESULTS_scale.md), not in timed tests.
"""

import hashlib

import numpy as np
import pytest
from conftest import corpus_file, synthetic_head

#: classify_parts on the raw input (size = bbox diagonal, tol 1e-6 of it) before the linear rewrite:
#: role counts per (SKIN, EYE_L, EYE_R, MOUTH, OTHER, BROW_L, BROW_R) and the roles' sha256 prefix.
ROLES_BEFORE = {
    "ict-facekit/generic_neutral_mesh.obj": ([15785, 1594, 1594, 7389, 0, 0, 0], "07ec31487c40b12f"),
    "lee-perry-smith/LeePerrySmith.obj": ([8838, 0, 0, 0, 0, 0, 0], "2ae71c5781e5550b"),
    "suzanne/suzanne.obj": ([505, 0, 0, 0, 0, 0, 0], "bf45005795ffa876"),
    "robot-expressive-head/robot_head_neutral.obj": ([117, 45, 45, 0, 288, 8, 8], "b2aed0be62f6daa0"),
    "mediapipe-canonical/canonical_face_model.obj": ([468, 0, 0, 0, 0, 0, 0], "72ec3570721e1cd0"),
}
#: ICT with 300 loose tiny triangles (seed 1) scattered in its box, before the rewrite.
FRAGMENTS_BEFORE = ([15775, 1594, 1594, 7449, 840, 0, 0], "3d3fca86cd1e1369")
#: proxy rig of ICT subdivided once vs its plain rig: named joints within this share of the head
#: size (bbox diagonal), facial joints (matched one to one) within FACIAL_SHARE at most and
#: FACIAL_MEDIAN_SHARE at the median. The plain rigs of ICT and of ICT subdivided differ by about
#: as much (3.5 % named, 8.9 % facial at most): the method itself moves by that when resampled.
NAMED_SHARE, FACIAL_SHARE, FACIAL_MEDIAN_SHARE = 0.08, 0.12, 0.04


def _roles(V, F):
    from facebones import topology as tp

    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    pa = tp.classify_parts(V, F, size, 1e-6 * size)
    return np.bincount(pa.role, minlength=7).tolist(), hashlib.sha256(pa.role.tobytes()).hexdigest()[:16]


def _fragments(V, F, n, seed):
    rng = np.random.default_rng(seed)
    c = rng.uniform(V.min(0), V.max(0), (n, 3))
    tri = (c[:, None] + rng.normal(0, 0.05, (n, 3, 3))).reshape(-1, 3)
    return np.vstack([V, tri]), np.vstack([F, len(V) + np.arange(3 * n).reshape(-1, 3)])


# ----------------------------------------------------------------------------- classify_parts


def _inside_brute(p, S):
    """The enclosure test as it was: every skin point against p."""
    d = S - p
    r = np.linalg.norm(d, axis=1) + 1e-30
    u = d / r[:, None]
    u = u[r < 0.5 * np.ptp(S, axis=0).max()]
    if len(u) == 0:
        return False
    need = [np.array(v, float) for v in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1))]
    return all((u @ v > 0.7).any() for v in need)


def test_inside_skin_equals_the_brute_force_scan():
    from facebones.topology import _inside_skin

    V, _ = synthetic_head(n_t=30, n_p=48)
    rng = np.random.default_rng(0)
    Q = np.vstack([rng.uniform(V.min(0) - 0.3, V.max(0) + 0.3, (400, 3)), V[::7] * 0.98, V[::11]])
    got = _inside_skin(Q, V)
    want = np.array([_inside_brute(q, V) for q in Q])
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < len(Q)


@pytest.mark.parametrize("rel", sorted(ROLES_BEFORE))
def test_classify_parts_unchanged_on_the_corpus(rel):
    from facebones.io import load_mesh

    m = load_mesh(corpus_file(rel))
    assert list(_roles(m.V, m.F)) == list(ROLES_BEFORE[rel])


def test_classify_parts_unchanged_with_loose_fragments():
    from facebones.io import load_mesh

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    V, F = _fragments(m.V, m.F, 300, seed=1)
    assert list(_roles(V, F)) == list(FRAGMENTS_BEFORE)


def test_classify_parts_small_case_with_eyes_mouth_and_debris():
    """A head with two eyeballs, a tongue-like inner part and debris inside and outside."""
    import trimesh

    from facebones import topology as tp

    V, F = synthetic_head(n_t=30, n_p=48)
    parts = [(V, F)]
    for cx in (0.35, -0.35):
        s = trimesh.creation.icosphere(subdivisions=2, radius=0.12)
        parts.append((s.vertices + [cx, 0.35, 0.85], s.faces))
    inner = trimesh.creation.box(extents=(0.3, 0.05, 0.3))
    parts.append((inner.vertices + [0.0, -0.55, 0.5], inner.faces))
    Vs, Fs, off = [], [], 0
    for v, f in parts:
        Vs.append(v)
        Fs.append(np.asarray(f) + off)
        off += len(v)
    V, F = _fragments(np.vstack(Vs), np.vstack(Fs), 40, seed=3)
    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    pa = tp.classify_parts(V, F, size, 1e-6 * size)
    assert sorted(pa.eye_centres) == ["L", "R"]
    assert (pa.role == tp.MOUTH).sum() >= len(inner.vertices)
    # the same roles as the per-component scan it replaced
    comp, role = pa.comp, pa.role
    for c in np.unique(comp):
        assert len(np.unique(role[comp == c])) == 1
    outer = pa.U[comp == comp[np.argmax(np.bincount(comp))]]
    for c in np.unique(comp[role == tp.MOUTH]):
        assert _inside_brute(pa.U[comp == c].mean(0), outer)


# ----------------------------------------------------------------------------- below the threshold


def test_below_the_threshold_the_rig_is_bit_identical(ict_rig):
    """Below the proxy threshold the rig is the plain rig, bit for bit: the same arrays as the pipeline
    with the proxy switched off. (A stored digest of them held only on the machine that recorded it:
    another CPU's BLAS kernels round differently.)"""
    from facebones.io import load_mesh
    from facebones.pipeline import rig
    from facebones.proxy import PROXY_ABOVE

    assert len(ict_rig.V) <= PROXY_ABOVE and ict_rig.proxy is None
    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    plain = rig(m.V, m.parts, proxy_above=None)
    for name in ("joints", "weights", "joint_positions", "depth_group", "facial_group", "outer_skin"):
        assert np.array_equal(getattr(plain, name), getattr(ict_rig, name)), name


# ----------------------------------------------------------------------------- the proxy path


def _subdivided_head(times=1):
    import trimesh

    V, F = synthetic_head(n_t=40, n_p=64, mouth_groove=True)
    for _ in range(times):
        V, F = trimesh.remesh.subdivide(V, F)
    return np.asarray(V), np.asarray(F)


PROXY_TEST_ABOVE = 4000  # lowered threshold: the ~10k-vertex synthetic head goes through the proxy
#: the synthetic head has no face to orient it: its axes are given (rotated with it below)
OPTS = dict(n_bones=8, n_init=2, detector=False, proxy_above=PROXY_TEST_ABOVE, up="y", forward="z")


def partner(name: str) -> str:
    """The mirror joint's name: ``_L`` ↔ ``_R``, anything else itself."""
    return name[:-1] + {"L": "R", "R": "L"}[name[-1]] if name.endswith(("_L", "_R")) else name


@pytest.fixture(scope="module")
def head_proxy_rig():
    from facebones.pipeline import rig

    V, F = _subdivided_head()
    return V, F, rig(V, [("head", F)], **OPTS)


def test_proxy_rig_weights_are_valid_and_in_input_order(head_proxy_rig):
    from facebones.constants import MAX_INFLUENCES

    V, F, r = head_proxy_rig
    assert r.proxy is not None and len(r.proxy.V) < len(V) / 2
    np.testing.assert_array_equal(r.V, V)  # the input's vertices, unchanged, in input order
    assert r.parts[0][1] is F or np.array_equal(r.parts[0][1], F)
    for a in (r.joints, r.weights):
        assert a.shape == (len(V), MAX_INFLUENCES)
    for a in (r.depth_group, r.middle_group, r.facial_group, r.outer_skin, r.proxy.cluster):
        assert a.shape == (len(V),)
    # the outer skin is face-mask skin, carried from the proxy's corner like the groups
    assert r.outer_skin.any() and not (r.outer_skin & (r.facial_group < 0)).any()
    from facebones.proxy import nearest_corner

    solved = r.__dict__["_solved_on"]
    assert np.array_equal(r.outer_skin, solved.outer_skin[nearest_corner(r.proxy.tri, r.proxy.bary)])
    assert r.proxy.tri.shape == (len(V), 3) and r.proxy.bary.shape == (len(V), 3)
    w = r.weights
    assert (w >= 0).all() and (w <= 1).all()
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-12)
    assert ((w > 0).sum(1) <= MAX_INFLUENCES).all()
    assert (r.joints[w == 0] == 0).all() and (r.joints < len(r.joint_names)).all()
    b = r.proxy.bary
    assert (b >= 0).all()
    np.testing.assert_allclose(b.sum(1), 1.0, atol=1e-12)
    # the closest point lies on the proxy surface near the vertex (within a few cluster sizes)
    Y = np.einsum("nk,nkd->nd", b, r.proxy.V[r.proxy.tri])
    assert np.linalg.norm(Y - V, axis=1).max() < 0.05 * np.linalg.norm(np.ptp(V, axis=0))


def test_proxy_rig_mirrored_input_gives_the_mirrored_rig(head_proxy_rig):
    from facebones.pipeline import rig

    V, F, r = head_proxy_rig
    S = np.array([-1.0, 1.0, 1.0])
    m = rig(V * S, [("head", F[:, ::-1])], **OPTS)
    swap = {n: partner(n) for n in r.joint_names}
    assert sorted(swap[n] for n in r.joint_names) == sorted(m.joint_names)
    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    for i, n in enumerate(r.joint_names):
        j = m.joint_names.index(swap[n])
        np.testing.assert_allclose(m.joint_positions[j], r.joint_positions[i] * S, atol=1e-6 * size)
    # weights per vertex: the same bones (through the name swap), the same amounts
    to_m = np.array([m.joint_names.index(swap[n]) for n in r.joint_names])
    b = len(r.joint_names)
    Wr = np.zeros((len(V), b))
    Wm = np.zeros((len(V), b))
    np.add.at(Wr, (np.repeat(np.arange(len(V)), 4), to_m[r.joints].ravel()), r.weights.ravel())
    np.add.at(Wm, (np.repeat(np.arange(len(V)), 4), m.joints.ravel()), m.weights.ravel())
    # equal up to rounding, but for the rare vertex whose two nearest proxy triangles are equally
    # near (ties broken by rounding differ between the image and the original)
    diff = np.abs(Wm - Wr).max(1)
    assert diff.max() < 1e-3 and (diff > 1e-6).mean() < 1e-3, (diff.max(), (diff > 1e-6).sum())


def test_proxy_rig_rotated_input_gives_rotated_joints(head_proxy_rig):
    from scipy.spatial.transform import Rotation

    from facebones.pipeline import rig

    V, F, r = head_proxy_rig
    R = Rotation.from_euler("xyz", [20, -35, 10], degrees=True).as_matrix()
    opts = OPTS | {"up": R[:, 1], "forward": R[:, 2]}
    rot = rig(V @ R.T, [("head", F)], **opts)
    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    _check_joints_agree(rot, r, size, R)


def _check_joints_agree(a, b, size, R=None):
    """Named joints of rig a within NAMED_SHARE of b's (rotated by R), facial joints matched one to
    one within FACIAL_SHARE (FACIAL_MEDIAN_SHARE at the median); returns the matching."""
    from scipy.optimize import linear_sum_assignment

    R = np.eye(3) if R is None else R
    named = [n for n, f in zip(b.joint_names, b.skeleton.facial, strict=True) if not f]
    assert [n for n, f in zip(a.joint_names, a.skeleton.facial, strict=True) if not f] == named
    for n in named:
        pa, pb = a.joint_positions[a.joint_names.index(n)], b.joint_positions[b.joint_names.index(n)] @ R.T
        assert np.linalg.norm(pa - pb) < NAMED_SHARE * size, (n, np.linalg.norm(pa - pb) / size)
    Pa, Pb = a.joint_positions[a.skeleton.facial], b.joint_positions[b.skeleton.facial] @ R.T
    D = np.linalg.norm(Pa[:, None] - Pb[None], axis=2) / size
    i, j = linear_sum_assignment(D)
    assert D[i, j].max() < FACIAL_SHARE and np.median(D[i, j]) < FACIAL_MEDIAN_SHARE, D[i, j]
    return named, i, j


def test_proxy_rig_of_subdivided_ict_agrees_with_the_plain_rig():
    import trimesh

    from facebones.io import load_mesh
    from facebones.pipeline import rig

    m = load_mesh(corpus_file("ict-facekit/generic_neutral_mesh.obj"))
    V, F2 = trimesh.remesh.subdivide(m.V, m.F)
    parts, off = [], 0  # subdivide keeps each face's 4 children together: the parts carry over
    for name, f in m.parts:
        parts.append((name, F2[4 * off : 4 * (off + len(f))]))
        off += len(f)
    p = rig(V, parts)
    full = rig(V, parts, proxy_above=None)
    assert p.proxy is not None and full.proxy is None
    size = float(np.linalg.norm(np.ptp(V, axis=0)))
    named, i, j = _check_joints_agree(p, full, size)
    # weights where the surfaces coincide: the bones matched by name / by the assignment
    to_full = {k: full.joint_names.index(n) for k, n in enumerate(p.joint_names) if n in named}
    fa, fb = np.flatnonzero(p.skeleton.facial), np.flatnonzero(full.skeleton.facial)
    to_full.update({int(fa[x]): int(fb[y]) for x, y in zip(i, j, strict=True)})
    perm = np.array([to_full[k] for k in range(len(p.joint_names))])
    b = len(full.joint_names)
    n = len(V)
    Wp, Wf = np.zeros((n, b)), np.zeros((n, b))
    np.add.at(Wp, (np.repeat(np.arange(n), 4), perm[p.joints].ravel()), p.weights.ravel())
    np.add.at(Wf, (np.repeat(np.arange(n), 4), full.joints.ravel()), full.weights.ravel())
    tv = 0.5 * np.abs(Wp - Wf).sum(1)
    assert np.median(tv) < 0.02 and (tv < 0.25).mean() > 0.7, (np.median(tv), (tv < 0.25).mean())


def test_proxy_size_comes_from_the_final_count_of_clusters():
    from facebones.proxy import build_proxy

    V, F = _subdivided_head()
    for target in (1500, 2000, 3000):
        p = build_proxy(V, [("head", F)], target)
        assert abs(len(p.V) - target) < 0.05 * target, (target, len(p.V))


def test_coarser_cells_merge_the_finer_pieces_into_the_same_partition():
    """_coarsen (the finer split's pieces joined inside the coarser cells) = a new split."""
    from facebones import proxy as px

    V, F = _subdivided_head()
    code = px._morton(np.floor((V - V.min(0)) / np.ptp(V, axis=0).max() * 1023).astype(np.int64))
    order = np.argsort(code)
    cs = code[order] << (3 * (px.MORTON_BITS - 10))  # a 10-level code as a MORTON_BITS-level one

    def cells(m):
        starts = px._octree_cells(cs, m)
        cell = np.empty(len(V), np.int64)
        cell[order] = np.repeat(starts, np.diff(np.append(starts, len(cs))))
        return cell

    Fw = F.astype(np.int64)
    k1, fine = px._pieces(Fw, cells(3.0), len(V))
    coarse = cells(25.0)
    k2, merged = px._coarsen(Fw, coarse, fine, k1)
    k3, fresh = px._pieces(Fw, coarse, len(V))
    assert k1 > k2 == k3
    # the same partition: a one-to-one map between the labels
    pairs = np.unique(np.stack([merged, fresh], 1), axis=0)
    assert len(pairs) == k2 == len(np.unique(pairs[:, 0])) == len(np.unique(pairs[:, 1]))
