"""ARKit's 52 face shapes as bone poses of the rig (issue 11).

The names are Apple's ``ARFaceAnchor.BlendShapeLocation`` names, in Apple's order; capture
apps (Live Link Face, MediaPipe's face blendshapes) emit one weight per name per frame.
"""

from __future__ import annotations

#: Apple's 52 ARKit blendshape names, in ARKit's order.
ARKIT_NAMES: tuple[str, ...] = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft",
    "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
    "eyeSquintRight", "eyeWideRight",
    "jawForward", "jawLeft", "jawRight", "jawOpen",
    "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight",
    "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight",
    "mouthUpperUpLeft", "mouthUpperUpRight",
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight",
    "noseSneerLeft", "noseSneerRight",
    "tongueOut",
)  # fmt: skip
assert len(ARKIT_NAMES) == 52 and len(set(ARKIT_NAMES)) == 52


def arkit_name(name: str) -> str | None:
    """The ARKit name for a capture column or shape name, or None.

    Matches case-insensitively on the first letter (Live Link Face writes ``EyeBlinkLeft``) and
    accepts the ``_L``/``_R`` spelling (``eyeBlink_L`` → ``eyeBlinkLeft``).

    Examples
    --------
    >>> arkit_name("EyeBlinkLeft"), arkit_name("mouthSmile_R"), arkit_name("HeadYaw")
    ('eyeBlinkLeft', 'mouthSmileRight', None)
    """
    s = str(name).strip()
    if s.endswith("_L"):
        s = s[:-2] + "Left"
    elif s.endswith("_R"):
        s = s[:-2] + "Right"
    return _LOWER.get(s.lower())


_LOWER = {n.lower(): n for n in ARKIT_NAMES}


# ---------------------------------------------------------------- poses from a template face
#
# How a shape reaches a head the rig has never seen (no example shapes of that head are read):
#
# 1. Register ICT-FaceKit's face (the template, data/arkit_template.npz, built by
#    scripts/build_arkit_template.py) onto the head: a similarity (Umeyama) on the landmarks
#    both faces have — the face stage's twelve named points, and the detector's 468 when both
#    faces have them, each set together with its mirror image so the warp is mirror-equivariant —
#    then a thin-plate spline on what the similarity leaves.
# 2. Transfer: each face vertex of the head takes the displacement of its nearest warped
#    template vertices (inverse-distance mean of TRANSFER_K), searched only among template
#    vertices on the same side of the mouth (following the jaw or not, on both rigs), so an upper
#    lip never takes the lower lip's motion; the displacement is turned and scaled by the
#    similarity (template units are half eye spacings).
# 3. Fit: the jaw takes the template's mandible motion (its rotation ω about the hinge h and
#    translation τ, fitted to ICT's lower teeth: zero in every shape but the jaw shapes), the parts
#    that are not skin motion are set by anatomy (eye-look shapes turn the eye bones and the lids
#    follow the gaze; blink / wide / squint turn the lid bones as the AUs 45 / 5 / 7 do), and the
#    facial bones then carry the skin along what is left of the transferred field d, each by a
#    translation t_j and a turn ω_j about its joint c_j — linear blend skinning, linearised for
#    small turns (R_j p ≈ p + ω_j × p):
#
#        min Σ_v ‖Σ_j w_vj (t_j + ω_j × (p_v − c_j)) − d(v)‖² + λ Σ_j (‖t_j‖² + ‖ω_j ℓ‖²),
#
#    ℓ = the half eye spacing (``TURN_LENGTH``: a turn is weighed as the motion it gives at that
#    distance). The turn is what lets a lip bone carry its lip while the skin it shares further
#    away stays: on a coarse head whose chin is skinned half to the lower-lip bone (Rocketbox), a
#    translation-only fit pushes the chin forward with a puckered lip (4.8 mm, ICT's pucker moves
#    it 1 mm), a turn about the lip holds it (bench/RESULTS_speech.md, Visemes). The turns found
#    are not all small (lip bones 25-30° in the lip rolls and the funnel; up to 75° on a bone with
#    one vertex of its own, on the MediaPipe mask), where the linearisation is rough; the poses and
#    the baked morphs use the exact turn. Only bones the field reaches move
#    (``expressions.ACTIVE_SHARE``).
#
# A pose is stored per bone in its parent's space as a rotation vector and a translation offset,
# so weighted shapes compose on the sphere: R_j = exp(Σ_k w_k ω_kj), t_j = rest_j + Σ_k w_k δ_kj.

from dataclasses import dataclass  # noqa: E402
from functools import lru_cache  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from .constants import EYE_LOOK_DEG  # noqa: E402  (the eye-look range; limits reads it there too)

TEMPLATE = Path(__file__).parent / "data" / "arkit_template.npz"
TRANSFER_K = 4  # template vertices averaged per head vertex
#: ℓ of the bone fit, in half eye spacings: a facial bone's turn is weighed as the motion it gives
#: at this distance from the joint (about the reach of one facial bone's skin: 20 facial bones
#: share a face some 6 half eye spacings across).
TURN_LENGTH = 1.0
TPS_SMOOTHING = 1e-2  # thin-plate smoothing (template units²): landmarks are good to ~0.03 eye spacings
#: Lid–globe synergy: the upper lid follows vertical gaze nearly one to one, the lower lid about
#: 0.4 of it in down-gaze (Becker & Fuchs' lid-saccade measurements).
LID_FOLLOW = {"upper": 0.9, "lower": 0.4}
#: Shapes whose lids are set by the lid bones, as the matching action unit does (expressions.lid_angles).
LID_AU = {"eyeBlink": "45", "eyeWide": "5", "eyeSquint": "7"}
#: Shapes of the mouth and jaw: no-ops on a head where the face stage found no mouth.
MOUTH_SHAPES = ("jaw", "mouth", "cheekPuff")
SIDES = {"Left": "L", "Right": "R"}
#: Per-shape gain on the transferred skin motion and the jaw's (not on the eye and lid bones the
#: anatomy sets): shape name → gain, 1 where absent. None is set. The shapes' amplitude is the ICT
#: template's, transferred; against three artists' (bench/bench_units.py, RESULTS_units.md: ‖our
#: morph‖ / ‖theirs‖ on each artist's own head) the jaw shapes are at theirs (jawOpen: ICT 1.02,
#: Rocketbox 1.13, RPM 1.20) and so are the lower-lip, dimple, brow-down and nose shapes, and the
#: whole set's motion is 0.86, 1.16 and 0.98 of theirs. Where ours fall short of ICT's and RPM's
#: (mouthPucker 0.31 and 0.31, mouthFunnel, cheekPuff, mouthRollUpper) it is short of the template
#: itself, i.e. of what the bones can make, and Rocketbox's are fainter still (pucker 1.16, smile
#: 3.76: its smile moves 4.5 mm), so a gain from two artists misses the third (the table's
#: leave-one-out column) and would push shapes the bones cannot make.
ARKIT_GAIN: dict[str, float] = {}


@dataclass(frozen=True)
class ArkitPoses:
    """The 52 ARKit shapes as bone poses of one rig.

    Attributes
    ----------
    names : tuple of str, length 52
        ``ARKIT_NAMES``.
    rotvec : (52, b, 3) float
        Local rotation of each joint (rotation vector, radians, input coordinates) per shape.
    offset : (52, b, 3) float
        Local translation offset of each joint from its rest offset (input coordinates) per shape.
    noop : tuple of str
        Shapes the head cannot show (``tongueOut`` without a tongue bone; eye looks without eye
        bones): zero poses.
    """

    names: tuple
    rotvec: np.ndarray
    offset: np.ndarray
    noop: tuple = ()

    def compose(self, weights: np.ndarray, rest_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (..., b, 4) xyzw and translations (..., b, 3) for weights (..., 52).

        Rotation vectors and offsets are summed per bone with the weights (the exponential map
        keeps the rotation on the sphere); weights of 0 give the rest pose exactly.
        """
        from scipy.spatial.transform import Rotation

        w = np.asarray(weights, float)
        rv = np.einsum("...k,kbc->...bc", w, self.rotvec)
        q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(rv.shape[:-1] + (4,))
        return q, rest_local + np.einsum("...k,kbc->...bc", w, self.offset)

    def to_json(self, joint_names) -> dict:
        """``{"names", "joints", "rotvec", "offset", "noop"}`` with nonzero joints only (GLB extras)."""
        moving = np.flatnonzero(np.abs(self.rotvec).sum((0, 2)) + np.abs(self.offset).sum((0, 2)) > 0)
        return {
            "names": list(self.names),
            "joints": [joint_names[j] for j in moving],
            "rotvec": np.round(self.rotvec[:, moving], 7).tolist(),
            "offset": np.round(self.offset[:, moving], 8).tolist(),
            "noop": list(self.noop),
        }

    @classmethod
    def from_json(cls, data: dict, joint_names) -> ArkitPoses:
        """Inverse of :meth:`to_json` for a skeleton with ``joint_names``."""
        b = len(joint_names)
        idx = [list(joint_names).index(n) for n in data["joints"]]
        rv, off = np.zeros((len(data["names"]), b, 3)), np.zeros((len(data["names"]), b, 3))
        if idx:
            rv[:, idx] = np.asarray(data["rotvec"], float)
            off[:, idx] = np.asarray(data["offset"], float)
        return cls(tuple(data["names"]), rv, off, tuple(data.get("noop", ())))


@lru_cache(maxsize=1)
def load_template() -> dict:
    """The template face (see ``scripts/build_arkit_template.py``), as float64 arrays."""
    with np.load(TEMPLATE) as z:
        return {k: (z[k].astype(np.float64) if z[k].dtype.kind == "f" else z[k]) for k in z.files}


_NAMED_MIRROR = {
    "eye_outer_L": "eye_outer_R", "eye_inner_L": "eye_inner_R", "brow_L": "brow_R", "mouth_L": "mouth_R",
}  # fmt: skip


def _correspondences(rig, tpl: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Template and head landmarks, mirror-symmetrised.

    Units: half eye spacings, nose tip at 0, head frame (the template's own for the template).
    Each point is averaged with the mirror image of its partner (``(p_i + S p_m(i)) / 2``,
    S = diag(−1, 1, 1)), so the set is its own mirror image and the warp fitted to it is
    mirror-equivariant. Also returns the head's nose tip (head frame) and half eye spacing.
    """
    from .face.landmarks import LANDMARK_KEYS, _mirror_index

    f, fr = rig.face.features, rig.frame
    ex = float(f.ex)
    nose_p = rig.face.points.get("nose_tip")
    nose = fr.to_frame(nose_p.point[None])[0] if nose_p is not None and nose_p.point is not None else f.nose
    mirror_of = {**_NAMED_MIRROR, **{v: k for k, v in _NAMED_MIRROR.items()}}
    named = np.full((len(LANDMARK_KEYS), 3), np.nan)
    for i, k in enumerate(LANDMARK_KEYS):
        p = rig.face.points.get(k)
        if p is not None and p.point is not None:
            named[i] = (fr.to_frame(p.point[None])[0] - nose) / ex
    m_named = np.array([LANDMARK_KEYS.index(mirror_of.get(k, k)) for k in LANDMARK_KEYS])
    src, dst, mirror = [tpl["named"]], [named], [m_named]
    if rig.face.detection is not None:
        src.append(tpl["detector"])
        dst.append((fr.to_frame(rig.face.detection.points) - nose) / ex)
        mirror.append(_mirror_index() + len(LANDMARK_KEYS))
    src, dst, mirror = np.vstack(src), np.vstack(dst), np.concatenate(mirror)
    S = np.array([-1.0, 1.0, 1.0])
    ok = np.isfinite(src).all(1) & np.isfinite(dst).all(1)
    ok &= ok[mirror]
    src, dst = (src + src[mirror] * S) / 2, (dst + dst[mirror] * S) / 2
    return src[ok], dst[ok], nose, ex


def _tps(X: np.ndarray, Y: np.ndarray, smoothing: float):
    """Thin-plate spline f with f(X) ≈ Y (kernel r² log r plus an affine part, smoothing on the
    kernel's diagonal: scipy's ``RBFInterpolator(kernel="thin_plate_spline")``), as a callable."""

    from scipy.spatial.distance import cdist

    def kernel(A, B):
        r = cdist(A, B)
        return r**2 * np.log(np.maximum(r, 1e-300))

    n = len(X)
    Pm = np.hstack([np.ones((n, 1)), X])
    L = np.zeros((n + 4, n + 4))
    L[:n, :n] = kernel(X, X) + smoothing * np.eye(n)
    L[:n, n:], L[n:, :n] = Pm, Pm.T
    coef = np.linalg.solve(L, np.vstack([Y, np.zeros((4, Y.shape[1]))]))

    def f(Q):
        return kernel(Q, X) @ coef[:n] + np.hstack([np.ones((len(Q), 1)), Q]) @ coef[n:]

    return f


def transfer(rig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The template's 52 shapes carried onto the rig's face vertices and its jaw.

    Returns
    -------
    rows : (f,) int
        The face vertices (``rig.facial_group >= 0``).
    T : (52, f, 3) float
        Displacement of each shape at each of them, head frame, mesh units.
    jaw : (52, 2, 3) float
        The jaw's motion in each shape: rotation vector (head frame) about the rig's jaw joint,
        and the joint's shift (head frame, mesh units) — the template's lower-teeth motion
        carried over, so the jaw moves only in the shapes where the mandible moves.
    """
    from scipy.spatial import cKDTree
    from scipy.spatial.transform import Rotation

    from .face.detect import umeyama
    from .weights import lower_bones

    tpl = load_template()
    src, dst, nose, ex = _correspondences(rig, tpl)
    s, R, t = umeyama(src, dst)
    sim = src @ R.T * s + t
    tps = _tps(sim, dst - sim, TPS_SMOOTHING)

    def warp(X):
        Y = X @ R.T * s + t
        return Y + tps(Y)

    P = warp(tpl["P"])
    rows = np.flatnonzero(rig.facial_group >= 0)
    Q = (rig.frame.to_frame(rig.V[rows]) - nose) / ex
    low = lower_bones(rig.skeleton)
    W = _dense_weights(rig, rows)
    q_lower = W[:, low].sum(1) > 0.5
    D = tpl["D"] @ R.T * (s * ex)  # (52, t, 3) in head units
    T = np.zeros((len(D), len(rows), 3))
    for side in (False, True):
        mine, theirs = q_lower == side, np.flatnonzero(tpl["lower"] == side)
        if not mine.any() or not len(theirs):
            continue
        d, i = cKDTree(P[theirs]).query(Q[mine], k=TRANSFER_K)
        w = 1.0 / (d + 1e-3)
        w /= w.sum(1, keepdims=True)
        T[:, mine] = np.einsum("fk,sfkc->sfc", w, D[:, theirs[i]])
    jaw = np.zeros((len(D), 2, 3))
    if "jaw" in rig.skeleton.names:
        h_mapped = warp(tpl["hinge"][None])[0] * ex + nose
        h_rig = rig.frame.to_frame(rig.joint_positions[rig.skeleton.index("jaw")][None])[0]
        jaw[:, 0] = tpl["jaw"][:, :3] @ R.T
        shift = tpl["jaw"][:, 3:] @ R.T * (s * ex)
        # the same motion about the rig's joint: R(x − h_m) + h_m + τ = R(x − h) + h + τ + (R − I)(h − h_m)
        turned = Rotation.from_rotvec(jaw[:, 0]).apply(h_rig - h_mapped)
        jaw[:, 1] = shift + turned - (h_rig - h_mapped)
    return rows, T, jaw


def _dense_weights(rig, rows: np.ndarray) -> np.ndarray:
    """(len(rows), b) dense skin weights of some vertices."""
    from .weights import dense_from_top

    return dense_from_top(rig.joints[rows], rig.weights[rows], len(rig.skeleton.names))


def _anatomy(rig, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Local rotation vectors and translation offsets (b, 3), input coordinates, of the parts of a
    shape that are not skin motion (eye bones, lid bones); None when the shape has none on this rig."""
    from .units import aperture_offsets, lid_angles

    sk, R = rig.skeleton, rig.frame.R
    side = next((s for word, s in SIDES.items() if name.endswith(word)), None)
    stem = name[: -len("Left")] if side == "L" else name[: -len("Right")] if side == "R" else name
    rv, off = np.zeros((len(sk.names), 3)), np.zeros((len(sk.names), 3))
    if stem.startswith("eyeLook"):
        eye = f"eye_{side}"
        if eye not in sk.names:
            return None
        where = stem.removeprefix("eyeLook")
        ang = np.radians(EYE_LOOK_DEG[where])
        if where in ("Up", "Down"):
            pitch = ang if where == "Down" else -ang  # about the head's x axis, + turns the front down
            rv[sk.index(eye)] = pitch * R[0]
            for lid, follow in LID_FOLLOW.items():
                n = f"lid_{lid}_{side}"
                # a bare eyeball's lids are children of its bone: they turn with it already
                if n in sk.names and sk.parents[sk.index(n)] != sk.index(eye):
                    rv[sk.index(n)] = follow * pitch * R[0]
        else:  # about the head's y axis, + turns the front toward +x (the head's left)
            out = 1.0 if side == "L" else -1.0
            rv[sk.index(eye)] = (out if where == "Out" else -out) * ang * R[1]
        return rv, off
    if stem in LID_AU:
        aus = {LID_AU[stem]: 1.0}
        angles = {k: a for k, a in lid_angles(rig, aus).items() if k.endswith(f"_{side}")}
        slides = {k: t for k, t in aperture_offsets(rig, aus).items() if k.endswith(f"_{side}")}
        if not angles and not slides:
            return None
        for k, a in angles.items():
            rv[sk.index(k)] = a * R[0]
        for k, t in slides.items():
            off[sk.index(k)] = t @ R
        return rv, off
    return None


def arkit_poses(rig) -> ArkitPoses:
    """The 52 ARKit shapes as bone poses of ``rig`` (see the module notes: register, transfer, fit).

    Parameters
    ----------
    rig : facebones.pipeline.Rig
        A rig whose face stage found the face (``rig.face.features``).

    Returns
    -------
    ArkitPoses

    Raises
    ------
    FacebonesError
        When the rig has no face (no features, or no face vertices).
    """
    from .errors import FacebonesError
    from .kinematics import rest_offsets
    from .units import ACTIVE_SHARE, FIT_RIDGE, pose_displacement
    feats = getattr(getattr(rig, "face", None), "features", None)
    if feats is None or not rig.landmarks.get("face_found", True):
        raise FacebonesError("ARKit shapes need a face: none was found on the head; give --landmarks FILE")
    sk, Rf = rig.skeleton, rig.frame.R
    b = len(sk.names)
    rows, T, jaw = transfer(rig)
    if not len(rows):
        raise FacebonesError("ARKit shapes need a face mask: the head has no face vertices")
    W = _dense_weights(rig, rows)
    fac = np.flatnonzero(sk.facial)
    A = W[:, fac]  # the weights of the face vertices on the facial bones
    P = rig.frame.to_frame(np.asarray(rig.V, float)[rows])
    C = rig.frame.to_frame(rig.joint_positions[fac])
    turn = TURN_LENGTH * float(feats.ex)
    M, MtM = _fit_system(A, P, C, turn)
    rest_local = rest_offsets(rig.joint_positions, sk.parents)
    rotvec, offset, noop = np.zeros((len(ARKIT_NAMES), b, 3)), np.zeros((len(ARKIT_NAMES), b, 3)), []
    j_jaw = sk.index("jaw") if "jaw" in sk.names else None
    mouthless = not rig.landmarks.get("mouth_found", True)
    for k, name in enumerate(ARKIT_NAMES):
        anat = _anatomy(rig, name)
        if (
            name == "tongueOut"
            or (name.startswith("eyeLook") and anat is None)
            or (mouthless and name.startswith(MOUTH_SHAPES))
        ):
            noop.append(name)
            continue
        rv, offset[k] = (np.zeros((b, 3)), 0.0) if anat is None else anat
        gain = ARKIT_GAIN.get(name, 1.0)
        if j_jaw is not None:
            rv[j_jaw] = gain * jaw[k, 0] @ Rf
            offset[k, j_jaw] = gain * jaw[k, 1] @ Rf
        target = gain * T[k]
        if rv.any() or offset[k].any():
            rotvec[k] = rv
            target = target - pose_displacement(rig, _quats(rv), rest_local + offset[k], rows) @ Rf.T
        mag = np.linalg.norm(target, axis=1)
        reach = A.T @ mag
        if not reach.any():
            continue
        on = reach > ACTIVE_SHARE * reach.max()
        t, w = _fit_solve(M, MtM, A, np.flatnonzero(on), target, turn, FIT_RIDGE)
        offset[k, fac[on]], rotvec[k, fac[on]] = t @ Rf, w @ Rf
    return ArkitPoses(ARKIT_NAMES, rotvec, offset, tuple(noop))


def bone_fit(
    A: np.ndarray, P: np.ndarray, C: np.ndarray, D: np.ndarray, length: float, ridge: float
) -> tuple[np.ndarray, np.ndarray]:
    """Bone translations and turns that best carry skin along a displacement field (ridge least squares).

    Linear blend skinning linearised for small turns: vertex v moves by Σ_j A_vj (t_j + ω_j × (p_v − c_j)),

        min_{t, ω} Σ_v ‖Σ_j A_vj (t_j + ω_j × (p_v − c_j)) − D_v‖² + λ Σ_j (‖t_j‖² + ‖ℓ ω_j‖²),

    λ = ``ridge`` · the mean of diag(AᵀA), ℓ = ``length`` (a turn is weighed as the motion it gives
    at that distance). ω × r = −[r]× ω, so the system is linear in (t, ℓω): 6 unknowns per bone.

    Parameters
    ----------
    A : (f, m) float
        Skin weights of f vertices on m bones.
    P : (f, 3) float
        The vertices' rest positions.
    C : (m, 3) float
        The bones' joint positions (the centres of their turns).
    D : (f, 3) float
        The displacement to carry (same frame and units as P).
    length, ridge : float
        ℓ (units of P) and the relative ridge.

    Returns
    -------
    t : (m, 3) float
        Translations.
    omega : (m, 3) float
        Rotation vectors (radians) about each joint.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[0.0, 1, 0], [0, -1, 0], [1, 0, 0]])
    >>> D = np.cross([0.0, 0, 0.1], P)  # a small turn about z through the origin
    >>> t, w = bone_fit(np.ones((3, 1)), P, np.zeros((1, 3)), D, 1.0, 1e-9)
    >>> np.round(w, 3).tolist(), np.round(t, 3).tolist()
    ([[0.0, 0.0, 0.1]], [[0.0, 0.0, 0.0]])
    """
    M, G = _fit_system(A, P, C, length)
    return _fit_solve(M, G, A, np.arange(A.shape[1]), D, length, ridge)


def _fit_system(A: np.ndarray, P: np.ndarray, C: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """The linearised skinning matrix M (3f, 6m) of :func:`bone_fit` (per bone: t, then ℓω) and MᵀM:
    :func:`facebones.quality.design_matrix`'s rigid columns (ω, t) per bone, reordered, ω's divided
    by ℓ (ω × (p − c) = ℓω × (p − c)/ℓ)."""
    from .quality import design_matrix

    m = A.shape[1]
    M = design_matrix(P, A, C, "rigid").toarray().reshape(-1, m, 6)[:, :, [3, 4, 5, 0, 1, 2]]
    M[:, :, 3:] /= length
    M = M.reshape(-1, 6 * m)
    return M, M.T @ M


def _fit_solve(M, G, A, on: np.ndarray, D: np.ndarray, length: float, ridge: float):
    """:func:`bone_fit` of the bones ``on`` (indices into A's columns) from the full system."""
    cols = (6 * on[:, None] + np.arange(6)).ravel()
    Gs = G[np.ix_(cols, cols)].copy()
    Gs[np.diag_indices_from(Gs)] += ridge * float((A[:, on] ** 2).sum()) / len(on)
    sol = np.linalg.solve(Gs, M[:, cols].T @ D.reshape(-1)).reshape(len(on), 6)
    return sol[:, :3], sol[:, 3:] / length


def _quats(rv: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(rv).as_quat()


def arkit_morphs(rig, poses: ArkitPoses, limits=None) -> list[tuple[str, np.ndarray]]:
    """Each shape's pose baked as a morph target: ``[(name, D (n, 3))]``, the skinned displacement
    of every input vertex (input coordinates) at full weight, in ``poses.names`` order; with
    ``limits`` (:mod:`facebones.limits`) each pose is clamped to them first."""
    from .kinematics import rest_offsets
    from .units import pose_displacement

    rest_local = rest_offsets(rig.joint_positions, rig.skeleton.parents)
    out = []
    for k, name in enumerate(poses.names):
        if not (poses.rotvec[k].any() or poses.offset[k].any()):
            out.append((name, np.zeros_like(rig.V, dtype=float)))
            continue
        q, t = _quats(poses.rotvec[k]), rest_local + poses.offset[k]
        if limits is not None:
            from .limits import clamp

            q, t = clamp(q, t, limits)
        out.append((name, pose_displacement(rig, q, t)))
    return out
