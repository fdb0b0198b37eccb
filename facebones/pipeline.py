"""The whole method, stage by stage: ``rig(V, parts) -> Rig``. No file I/O here.

Stages (one module each): frame → topology (parts) → grouping → placement → skeleton →
weights. Every stage is timed; ``progress`` (optional) is called with the stage name.
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np

from . import proxy as px_mod
from . import topology as tp
from .constants import DEFAULT_DENSITY, DEFAULT_SEED, DENSITIES, KMEANS_RUNS, MOBILITY_GAIN, WELD_TOL
from .errors import FacebonesError
from .face import FRAME_WARN, Face, body_cut, find_frame, locate_face
from .face.eyes import APERTURE_CLOSED, BLINK_MEET
from .face.frame import Frame
from .face.landmarks import LANDMARK_KEYS
from .grouping import DepthGrouping, group_head
from .meshcheck import check_mesh
from .placement import FaceKMeans, place_bones
from .skeleton import Skeleton, assemble_skeleton
from .weights import skin_weights

log = logging.getLogger(__name__)

FACE_EVIDENCE = 1.4  # below this roughness contrast (a sphere 1.18, a capsule 1.25, ICT 1.57) no face
STAGES = ("frame", "parts", "grouping", "features", "placement", "skeleton", "weights")
#: Extra timings of a rig solved on a proxy (not reported to ``progress``).
PROXY_STAGES = ("proxy", "carry")
#: Feature overrides accepted by ``--landmarks`` besides the named points.
FEATURE_KEYS = ("mouth", "eye_L", "eye_R")


@dataclass
class Rig:
    """A face rig as plain arrays (input coordinates unless said otherwise).

    Attributes
    ----------
    V : (n, 3) float
        The input vertices, unchanged.
    parts : list of (str, (m_i, 3) int)
        The input's parts, unchanged.
    frame : Frame
    skeleton : Skeleton
        Joints in the head frame.
    joint_positions : (b, 3) float
        Global rest positions of the joints in input coordinates.
    joints, weights : (n, 4) int, (n, 4) float
        Skinning influences per input vertex.
    depth_group : (n,) int
        0 back, 1 middle, 2 face mask, −1 not grouped (inner parts, body).
    middle_group : (n,) int
        0 lower (neck), 1 upper, −1 elsewhere.
    facial_group : (n,) int
        k-means group of face-mask vertices, −1 elsewhere.
    kmeans : FaceKMeans
    grouping : DepthGrouping
        The depth grouping with its full merge history.
    landmarks : dict
        Head-frame heights and points the rig was built from, and the named landmarks
        (``points``, ``sources``, ``confidence``) in input coordinates.
    timings : dict
        Seconds per stage.
    face : Face
        The face stage's answer (frame, detection, features, named landmarks).
    proxy : facebones.proxy.Proxy or None
        For a large input rigged on a proxy: the proxy mesh and, per input vertex, its proxy
        vertex (``cluster``), proxy triangle (``tri``) and barycentrics (``bary``); the features in
        ``face`` index the proxy's welded vertices then. None when the input was rigged itself.
    outer_skin : (n,) bool or None
        On the face stage's outer skin (``face.features.fit_idx``: the face mask seen from the front,
        no mouth or eye-socket interior), carried to every input vertex. None for a rig that was not
        built by the stages (read back from a file).
    """

    V: np.ndarray
    parts: list
    frame: Frame
    skeleton: Skeleton
    joint_positions: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    depth_group: np.ndarray
    middle_group: np.ndarray
    facial_group: np.ndarray
    kmeans: FaceKMeans
    grouping: DepthGrouping
    landmarks: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    face: Face | None = None
    proxy: px_mod.Proxy | None = None
    outer_skin: np.ndarray | None = None

    @property
    def joint_names(self) -> list:
        return list(self.skeleton.names)

    @property
    def joint_parents(self) -> np.ndarray:
        return self.skeleton.parents

    def report(self) -> dict:
        """A JSON-serialisable summary."""
        sk = self.skeleton
        return {
            "vertices": int(len(self.V)),
            "faces": int(sum(len(f) for _, f in self.parts)),
            "parts": [name for name, _ in self.parts],
            "kind": self.frame.kind,
            "frame": {
                "x_width": np.round(self.frame.R[0], 5).tolist(),
                "y_up": np.round(self.frame.R[1], 5).tolist(),
                "z_forward": np.round(self.frame.R[2], 5).tolist(),
                "size": round(float(self.frame.size), 6),
                **{k: v for k, v in self.frame.info.items() if k not in ("up", "forward")},
            },
            "groups": {
                "depth_sizes": {
                    name: int((self.depth_group == g).sum())
                    for g, name in enumerate(("back", "middle", "face"))
                },
                "middle_sizes": {
                    "lower": int((self.middle_group == 0).sum()),
                    "upper": int((self.middle_group == 1).sum()),
                },
                "depth_merge_heights_last": [round(float(h), 6) for h in self.grouping.heights_[-10:]],
            },
            "bones": {
                "total": len(sk.names),
                "facial": int(sk.facial.sum()),
                "names": list(sk.names),
                "parents": [sk.names[p] if p >= 0 else None for p in sk.parents],
                "positions": np.round(self.joint_positions, 6).tolist(),
            },
            "kmeans": {
                "squared_error": float(self.kmeans.inertia_),
                "run_squared_errors": [float(e) for e in self.kmeans.run_inertias_],
                "iterations": int(self.kmeans.n_iter_),
            },
            "weights": {
                "max_influences": int(self.joints.shape[1]),
                "mean_influences": float((self.weights > 0).sum(1).mean()),
            },
            "landmarks": {
                k: (np.round(v, 6).tolist() if isinstance(v, np.ndarray) else v)
                for k, v in self.landmarks.items()
            },
            "timings_s": {k: round(v, 4) for k, v in self.timings.items()},
        }


def resolve_bones(n_bones: int | None, density: str | None) -> int:
    """Number of facial bones from ``--bones`` or ``--density``."""
    if n_bones is not None:
        if isinstance(n_bones, bool) or not isinstance(n_bones, (int, np.integer)) or n_bones < 1:
            raise FacebonesError(f"bones must be a positive integer, got {n_bones!r}")
        return int(n_bones)
    d = DEFAULT_DENSITY if density is None else density
    if d not in DENSITIES:
        raise FacebonesError(f"density must be one of {', '.join(DENSITIES)}, got {density!r}")
    return DENSITIES[d]


def validate_mesh(V: np.ndarray, parts: list, where: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Check the input once at the boundary (:func:`facebones.meshcheck.check_mesh`); returns
    (V float64, all faces (m, 3) int64 in part order)."""
    V, kept = check_mesh(V, parts, where)
    return V, np.concatenate([f for _, f in kept])


def rig(
    V: np.ndarray,
    parts: list,
    *,
    n_bones: int | None = None,
    density: str | None = DEFAULT_DENSITY,
    seed: int = DEFAULT_SEED,
    up=None,
    forward=None,
    n_init: int = KMEANS_RUNS,
    mobility_gain: float = MOBILITY_GAIN,
    progress=None,
    where: str = "mesh",
    landmarks: dict | None = None,
    detector: bool = True,
    proxy_above: int | None = px_mod.PROXY_ABOVE,
    convention: tuple | None = None,
) -> Rig:
    """Rig a head: Lin & Cheng's bone placement with surface-diffusion skinning.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (any units and orientation).
    parts : list of (str, (m_i, 3) int)
        Named triangle sets indexing V.
    n_bones : int, optional
        Number of facial bones; overrides ``density``.
    density : {"sparse", "dense"}
    seed : int
        k-means seed (deterministic for a given seed).
    up, forward : str or (3,) float, optional
        Axis overrides such as ``"y"``, ``"-z"`` or a vector.
    n_init : int
        k-means runs.
    mobility_gain : float
        Extra k-means weight of vertices near the face's mobile features (lips, lids, brows):
        weight = 1 + gain · mobility(v). 0 is the paper's unweighted k-means.
    progress : callable(str), optional
        Called before each stage.
    where : str
        Name of the input, for messages.
    landmarks : dict, optional
        Overrides of the face landmarks (:func:`check_landmarks`): any of ``LANDMARK_KEYS`` and
        ``mouth``, ``eye_L``, ``eye_R``; each a vertex index or an ``[x, y, z]`` point in input
        coordinates.
    detector : bool
        Use the face detector on rendered views (False: geometric cues only).
    proxy_above : int or None
        Above this many input vertices the stages run on a proxy of about
        ``facebones.proxy.PROXY_VERTICES`` vertices (at most half this bound) and the weights are
        carried back to every input
        vertex (:mod:`facebones.proxy`); None never uses a proxy. At or below it the rig is the
        input's own.
    convention : (up, forward), optional
        The file format's axes (``Mesh.axes``: glTF's ``("y", "z")``), the frame where no face is
        detected (:func:`facebones.face.frame.frame_and_detection`).

    Returns
    -------
    Rig
    """
    k = resolve_bones(n_bones, density)
    V, F = validate_mesh(V, parts, where)
    given = check_landmarks(landmarks, V, where)
    opts = dict(
        k=k,
        seed=seed,
        up=up,
        forward=forward,
        n_init=n_init,
        mobility_gain=mobility_gain,
        where=where,
        convention=convention,
    )
    if proxy_above is not None and len(V) > proxy_above:
        target = min(px_mod.PROXY_VERTICES, max(proxy_above // 2, 1))
        return _rig_on_proxy(V, parts, given, _Timer(progress), detector, opts, target)
    return _solve(V, F, parts, given, _Timer(progress), detector, **opts)[0]


def _solve(
    V, F, parts, given, timer, detector, *, k, seed, up, forward, n_init, mobility_gain, where, convention
):
    """The stages on one mesh → (Rig, Parts)."""
    with timer("frame"):  # where is the face: frame (and the detector's landmarks)
        draw = tp.detector_faces(parts)
        face = find_frame(
            V, F, up=up, forward=forward, seed=seed, detector=detector, draw=draw, convention=convention
        )
        frame = face.frame
        if frame.confidence < FRAME_WARN:
            log.warning(
                "warning: %s: the head's orientation is uncertain (confidence %.2f; forward from %s, up from "
                "%s); check the rig and pass --up/--forward (e.g. --up y --forward z) if it is wrong",
                where,
                frame.confidence,
                frame.info.get("forward_from", "?"),
                frame.info.get("up_from", "?"),
            )
    with timer("parts"):  # welded surface, eyeballs, mouth parts
        pa = tp.classify_parts(
            frame.to_frame(V), F, frame.size, WELD_TOL * frame.size, tongue=tp.named_tongue(parts, len(V))
        )
        skin = pa.skin
        if len(skin) == 0:
            raise FacebonesError(f"{where}: no surface large enough to be a face was found")
    with timer("grouping"):  # paper steps 2-3: depth groups, middle split
        groups = group_head(pa.U, skin, frame.kind, body_cut(face, pa.U[skin]))
    with timer("features"):  # where is the face: nose, mouth, chin, eyes, lids, named landmarks
        face = locate_face(face, pa, groups, parts, len(V), given)
        if not face.features.mouth_found:
            log.warning(
                "warning: %s: no mouth was found (no teeth or tongue, no lip slit, no detector face); the "
                "mouth and jaw controls leave this head still; pass --landmarks with a \"mouth\" point if "
                "it has one",
                where,
            )
    with timer("placement"):  # paper step 4: k-means facial bones
        km, _ = place_bones(pa.U, face.features, k, n_init, seed, mobility_gain, where)
    with timer("skeleton"):
        sk, facial_order = assemble_skeleton(pa.U, groups, face.features, km.cluster_centers_, frame.kind)
    with timer("weights"):
        jw, ww, facial_group = skin_weights(
            pa, groups, face.features, sk, facial_order, km.cluster_centers_, frame.kind
        )
    outer = np.zeros(len(pa.U), bool)
    outer[face.features.fit_idx] = True
    r = Rig(
        V=V,
        parts=parts,
        frame=frame,
        skeleton=sk,
        joint_positions=frame.from_frame(sk.positions),
        joints=jw[pa.rep],
        weights=ww[pa.rep],
        depth_group=groups.depth[pa.rep],
        middle_group=groups.middle[pa.rep],
        facial_group=facial_group[pa.rep],
        kmeans=km,
        grouping=groups.grouping,
        landmarks=_landmark_summary(face, groups, pa, given, sk),
        timings=timer.timings,
        face=face,
        outer_skin=outer[pa.rep],
    )
    return r, pa


def _rig_on_proxy(V, parts, given, timer, detector, opts, target) -> Rig:
    """The stages on a surface-uniform proxy (:mod:`facebones.proxy`), the results carried back to
    every input vertex: weights by barycentric blending at the closest proxy point, group labels
    from the nearest proxy corner. ``Rig.proxy`` holds the proxy and the map."""
    with timer("proxy", quiet=True):
        px = px_mod.build_proxy(V, parts, target)
        Vp, Fp = validate_mesh(px.V, px.parts, opts["where"])
    r, pa = _solve(Vp, Fp, px.parts, given, timer, detector, **opts)
    with timer("carry", quiet=True):
        tri, bary = px_mod.locate(V, px)
        joints, weights = px_mod.carry_influences(tri, bary, r.joints, r.weights)
        near = px_mod.nearest_corner(tri, bary)
        lm = dict(r.landmarks)
        lm["mouth_parts_vertices"] = int(np.isin(pa.rep[near], r.face.features.mouth_parts).sum())
    out = replace(
        r,
        V=V,
        parts=parts,
        joints=joints,
        weights=weights,
        depth_group=r.depth_group[near],
        middle_group=r.middle_group[near],
        facial_group=r.facial_group[near],
        outer_skin=r.outer_skin[near],
        landmarks=lm,
        timings=timer.timings,
        proxy=replace(px, tri=tri, bary=bary),
    )
    out.__dict__["_solved_on"] = r  # the proxy's own rig: per-head derivations may run on it
    return out


class _Timer:
    """Seconds per stage; calls ``progress(name)`` as each stage starts."""

    def __init__(self, progress):
        self.progress, self.timings, self._t = progress, {}, None

    @contextmanager
    def __call__(self, name: str, quiet: bool = False):
        if self.progress is not None and not quiet:
            self.progress(name)
        t = time.perf_counter()
        yield
        self.timings[name] = time.perf_counter() - t


def _landmark_summary(face, groups, pa, given, sk) -> dict:
    """The features the rig was built from (head-frame heights, input-coordinate points)."""
    f, fr = face.features, face.frame
    evidence = _face_evidence(fr)
    jaw_y = float(sk.positions[sk.index("jaw"), 1])  # the hinge as the skeleton placed it (head frame)
    return {
        "nose_tip": fr.from_frame(f.nose[None])[0],
        "mouth_height": f.y_mouth,
        "split_height": groups.y_split,
        "chin_height": f.y_chin,
        "eye_half_spacing": f.ex,
        "eye_height": f.y_eye,
        "face_height": f.h_face,
        "jaw_hinge_height": jaw_y,
        "eyes_found": sorted(f.eyes),
        "landmarks_given": sorted(given),
        "face_found": bool(given) or face.detection is not None or evidence >= FACE_EVIDENCE,
        "face_evidence": round(evidence, 4) if np.isfinite(evidence) else None,
        "features_from": dict(f.info),
        "lids": {
            side: {
                "kind": f.info.get("lid_kinds", {}).get(side, "eyeball" if side in f.eyes else "eye opening"),
                "upper_margin_deg": float(np.degrees(u)),
                "lower_margin_deg": float(np.degrees(lo)),
                "upper_close_deg": float(np.degrees((1.0 - BLINK_MEET) * (u - lo))),
                "lower_close_deg": float(-np.degrees(BLINK_MEET * (u - lo))),
            }
            for side, (u, lo) in f.lids.items()
        }
        | {
            side: {
                "kind": f.info["lid_kinds"][side],
                "aperture_bottom": lo,
                "aperture_top": hi,
                "closed_share": APERTURE_CLOSED,
            }
            for side, (lo, hi) in f.apertures.items()
        },
        "mouth_found": bool(f.mouth_found),
        "mouth_parts_vertices": int(np.isin(pa.rep, f.mouth_parts).sum()),
        **face.report(),
    }


def check_landmarks(landmarks: dict | None, V: np.ndarray, where: str = "landmarks") -> dict:
    """Validate landmark overrides → ``{key: (3,) point in input coordinates}``.

    Each value is a vertex index (int, 0-based) or a point ``[x, y, z]``.
    """
    allowed = LANDMARK_KEYS + FEATURE_KEYS
    if landmarks is None:
        return {}
    if not isinstance(landmarks, dict):
        raise FacebonesError(f"{where}: landmarks must be an object with keys {', '.join(allowed)}")
    out = {}
    for key, val in landmarks.items():
        if key not in allowed:
            raise FacebonesError(f"{where}: unknown landmark {key!r}; allowed: {', '.join(allowed)}")
        if isinstance(val, bool):
            val = None
        if isinstance(val, (int, np.integer)):
            if not 0 <= int(val) < len(V):
                raise FacebonesError(
                    f"{where}: landmark {key!r} is vertex {val}, but the mesh has {len(V)} "
                    "vertices (indices are 0-based)"
                )
            out[key] = np.asarray(V[int(val)], float)
        elif (
            isinstance(val, (list, tuple))
            and len(val) == 3
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in val)
            and np.isfinite(val).all()
        ):
            out[key] = np.asarray(val, float)
        else:
            raise FacebonesError(
                f"{where}: landmark {key!r} must be a vertex index or [x, y, z], got {val!r}"
            )
    return out


def _face_evidence(frame: Frame) -> float:
    """Facial detail: the roughest view's depth-map roughness over the smoothest (1 = featureless)."""
    if frame.info.get("forward_from", "").startswith("normals"):
        return float("inf")  # an open shell facing one way is a face mask
    r = frame.info.get("roughness")
    if not r:
        return float("inf")  # axes given by the user
    lo = min(r)
    return float(max(r) / lo) if lo > 0 else (float("inf") if max(r) > 0 else 1.0)
