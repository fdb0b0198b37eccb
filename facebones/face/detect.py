"""Find a human face on an untextured mesh by rendering it and running MediaPipe's face models.

The mesh is drawn as a grey, two-sided Lambert render (orthographic camera, light at the
camera) from each of the given views. MediaPipe's BlazeFace detectors (short range, 128 px,
and full range, 192 px) look for a face in each render; the best view is re-rendered around the
detected face at the landmark model's 192 px input (rotated so the eyes are level, exactly the
square region MediaPipe would crop), the 468-point face landmark model runs on it, and a second
pass re-centres the region on the first landmarks. Each landmark pixel is cast back onto the
mesh through the z-buffer (the triangle under the pixel, at the landmark's sub-pixel position).

MediaPipe's canonical face (vertex ``i`` = landmark ``i``, +Y up, face toward +Z) is then fitted
to the cast points by a robust similarity transform (Umeyama); the rotation gives the face's up
and forward in the mesh's coordinates. The fit guards against false faces: a detection whose
fitted face does not look at the camera, or with too few landmarks on the surface, is rejected.

The models run on ``ai-edge-litert`` (the TensorFlow Lite runtime), loaded lazily on first use
and cached per process; see ``facebones/data/models/README.md`` for their provenance.
No files are read except the shipped model and canonical-face files; nothing is written.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from facebones.errors import FacebonesError
from facebones.meshcheck import check_faces, check_vertices
from facebones.raster import rasterize, shade_lambert, vertex_normals_area

__all__ = [
    "LANDMARK_INDEX",
    "FaceDetection",
    "ViewCamera",
    "render_depth_view",
    "detect_face",
    "named_points",
    "canonical_face",
]

log = logging.getLogger(__name__)

_DATA = Path(__file__).resolve().parents[1] / "data"
_MODEL_DIR = _DATA / "models"
_NUM_THREADS = 2

#: MediaPipe face-mesh indices of named points; ``_R``/``_L`` are the character's own right/left.
LANDMARK_INDEX = {
    "eye_outer_R": 33,
    "eye_inner_R": 133,
    "eye_inner_L": 362,
    "eye_outer_L": 263,
    "brow_R": 105,
    "brow_L": 334,
    "nose_tip": 4,
    "mouth_R": 61,
    "mouth_L": 291,
    "lip_upper": 0,
    "lip_lower": 17,
    "chin": 152,
}

#: BlazeFace variants: model file, input size, SSD anchor strides and whether each layer adds the
#: interpolated-scale anchor (MediaPipe's face_detection_short_range.pbtxt / _full_range.pbtxt:
#: short range strides 8, 16, 16, 16 with interpolated_scale_aspect_ratio 1.0 → 896 anchors;
#: full range one stride-4 layer with interpolated_scale_aspect_ratio 0.0 → 2304 anchors).
_DETECTORS = {
    "short": ("face_detection_short_range.tflite", 128, (8, 16, 16, 16), True),
    "full": ("face_detection_full_range_sparse.tflite", 192, (4,), False),
}
_LANDMARK_MODEL = "face_landmark.tflite"
_LANDMARK_SIZE = 192
_ROI_SCALE = 1.5  # MediaPipe enlarges the detection box / landmark box by 1.5 (square, long side)
_NMS_IOU = 0.3  # MediaPipe's weighted non-max suppression threshold
_EARLY_STOP = 0.85  # stop trying views once a detection scores this high
_MIN_HITS = 200  # landmarks that must land on the surface
_MIN_FACING = 0.5  # forward . toward-camera of the fitted face
_MIN_PRESENCE = 0.5  # face-presence probability of the landmark model (MediaPipe's tracking gate)
_ATTEMPTS = 2  # views (best detections first) given to the landmark stage before giving up
_TRIM = 0.2  # share of the worst-fitting landmarks dropped before the final fit
_AMBIENT = 0.1
_BACKGROUND = 0.5  # mid-grey background (grey values in [0, 1]); measured best for the landmarks
_SNAP = 2  # a landmark off the surface snaps to a drawn pixel at most this many pixels away
_EYE_OUTER = (33, 263)

_lock = threading.Lock()
_interpreters: dict[str, object] = {}
_anchor_cache: dict[str, np.ndarray] = {}
_canonical: np.ndarray | None = None


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class FaceDetection:
    """A face found on a mesh.

    Attributes
    ----------
    score : float
        Detector score (0..1) of the view used.
    view : (3, 3) float
        Camera basis of that view, rows: image right, image up, toward the camera (input coords).
    points : (468, 3) float
        MediaPipe face landmarks cast onto the mesh surface (input coordinates); NaN rows where
        the landmark's ray hit nothing.
    hit_faces : (468,) int
        Index (row of the input ``F``) of the triangle each landmark hit, ``-1`` for none.
    up : (3,) float
        The face's up direction (unit, input coordinates), from the similarity fit of the
        canonical face.
    forward : (3,) float
        The face's forward direction (unit): where the face looks.
    fit_rms : float
        RMS residual of the final similarity fit (over the kept landmarks), relative to the
        fitted outer-eye spacing.
    scale : float
        Fitted similarity scale, mesh units per canonical unit (the canonical face is in cm).
    """

    score: float
    view: np.ndarray
    points: np.ndarray
    hit_faces: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    fit_rms: float
    scale: float


@dataclass(frozen=True)
class ViewCamera:
    """Orthographic camera of a square grey render.

    Attributes
    ----------
    basis : (3, 3) float
        Rows: image right, image up, toward the camera (orthonormal, input coordinates).
    centre : (3,) float
        Point shown at the image centre.
    scale : float
        Pixels per mesh unit.
    size : int
        Image width and height in pixels.
    """

    basis: np.ndarray
    centre: np.ndarray
    scale: float
    size: int

    def project(self, P: np.ndarray) -> np.ndarray:
        """Points (n, 3) → (n, 3): pixel x, pixel y (y down, pixel centres at ``i + 0.5``), depth
        (larger is farther)."""
        Q = (np.asarray(P, dtype=np.float64).reshape(-1, 3) - self.centre) @ self.basis.T
        h = self.size / 2
        return np.column_stack([h + self.scale * Q[:, 0], h - self.scale * Q[:, 1], -Q[:, 2]])

    def sub(self, cx: float, cy: float, side: float, ex: np.ndarray, size: int) -> ViewCamera:
        """The camera whose ``size`` px image is the square of ``side`` px centred on pixel
        ``(cx, cy)`` of this image, with its x axis along the image direction ``ex`` (unit, y down)."""
        r, u, t = self.basis
        ex = np.asarray(ex, dtype=np.float64)
        ey = np.array([-ex[1], ex[0]])  # image "down" of the sub-image, in this image's pixels
        right = ex[0] * r - ex[1] * u
        up = -(ey[0] * r - ey[1] * u)
        h = self.size / 2
        centre = self.centre + ((cx - h) * r - (cy - h) * u) / self.scale
        return ViewCamera(np.stack([right, up, t]), centre, self.scale * size / side, int(size))


# ----------------------------------------------------------------------------- models


@contextlib.contextmanager
def _quiet_stderr():
    """Silence file descriptor 2 (C++ logging that Python's logging cannot reach)."""
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _interpreter(name: str):
    """The cached TFLite interpreter of a shipped model (loaded on first use)."""
    with _lock:
        it = _interpreters.get(name)
        if it is None:
            try:
                from ai_edge_litert.interpreter import Interpreter
            except ImportError:  # pragma: no cover - depends on the environment
                raise FacebonesError(
                    "face detection needs the package ai-edge-litert; install it with "
                    "`.venv/bin/pip install ai-edge-litert`"
                ) from None
            path = _MODEL_DIR / name
            if not path.is_file():
                raise FacebonesError(f"face model {path} is missing from the installation")
            with _quiet_stderr():  # the runtime prints an INFO line per interpreter to fd 2
                it = Interpreter(model_path=str(path), num_threads=_NUM_THREADS)
                it.allocate_tensors()
            _interpreters[name] = it
            log.debug("loaded %s", name)
        return it


def _run(name: str, x: np.ndarray) -> list[np.ndarray]:
    """Run a model on one input tensor; outputs ordered by their last dimension, largest first."""
    it = _interpreter(name)
    with _lock:
        it.set_tensor(it.get_input_details()[0]["index"], np.ascontiguousarray(x, dtype=np.float32))
        it.invoke()
        outs = [it.get_tensor(d["index"]).copy() for d in it.get_output_details()]
    return sorted(outs, key=lambda a: -a.shape[-1])


def canonical_face() -> np.ndarray:
    """MediaPipe's canonical face mesh vertices, (468, 3) float64 in cm, +Y up, face toward +Z."""
    global _canonical
    if _canonical is None:
        _canonical = np.load(_DATA / "canonical_face.npy").astype(np.float64)
    return _canonical


def _anchors(kind: str) -> np.ndarray:
    """SSD anchor centres (k, 2), normalised to the input, in the model's output order.

    MediaPipe's SsdAnchorsCalculator with ``fixed_anchor_size`` (anchor width = height = 1):
    consecutive layers with the same stride share one feature map; each layer adds one anchor per
    cell for aspect ratio 1, plus one for the interpolated scale when that option is positive.
    """
    a = _anchor_cache.get(kind)
    if a is not None:
        return a
    _, size, strides, interp = _DETECTORS[kind]
    out = []
    i = 0
    while i < len(strides):
        j = i
        per_cell = 0
        while j < len(strides) and strides[j] == strides[i]:
            per_cell += 2 if interp else 1
            j += 1
        fm = math.ceil(size / strides[i])
        ys, xs = np.meshgrid((np.arange(fm) + 0.5) / fm, (np.arange(fm) + 0.5) / fm, indexing="ij")
        cells = np.column_stack([xs.ravel(), ys.ravel()])
        out.append(np.repeat(cells, per_cell, axis=0))
        i = j
    a = np.concatenate(out)
    _anchor_cache[kind] = a
    return a


def _resize(img: np.ndarray, size: int) -> np.ndarray:
    """Bilinear (antialiased) resize of a square grey float image in [0, 1]."""
    if img.shape[0] == size:
        return img
    im = Image.fromarray(img.astype(np.float32), mode="F")
    return np.asarray(im.resize((size, size), Image.BILINEAR), dtype=np.float32)


def _detect(img: np.ndarray, kind: str) -> tuple[float, np.ndarray, np.ndarray] | None:
    """Best BlazeFace detection on a square grey image (values 0..1).

    Returns
    -------
    (score, box, keypoints) or None
        ``box`` (4,) = centre x, centre y, width, height and ``keypoints`` (6, 2), in pixels of
        ``img``; ``None`` when no anchor scores above 0.1.
    """
    name, size, _, _ = _DETECTORS[kind]
    x = _resize(img, size) * 2.0 - 1.0  # BlazeFace input range [-1, 1]
    reg, raw = _run(name, np.repeat(x[None, :, :, None], 3, axis=3))
    reg, raw = reg.reshape(-1, 16), raw.reshape(-1)
    scores = 1.0 / (1.0 + np.exp(-np.clip(raw.astype(np.float64), -100.0, 100.0)))
    best = int(np.argmax(scores))
    if scores[best] < 0.1:
        return None
    anc = _anchors(kind)
    dec = reg.astype(np.float64) / size  # offsets in input pixels → normalised
    dec[:, 0:1] += anc[:, 0:1]
    dec[:, 1:2] += anc[:, 1:2]
    dec[:, 4::2] += anc[:, 0:1]
    dec[:, 5::2] += anc[:, 1:2]
    # weighted non-max suppression around the best box (MediaPipe's WEIGHTED algorithm)
    cand = np.flatnonzero(scores >= 0.5 * scores[best])
    lo, hi = dec[cand, :2] - dec[cand, 2:4] / 2, dec[cand, :2] + dec[cand, 2:4] / 2
    lo0, hi0 = lo[cand == best][0], hi[cand == best][0]
    inter = np.prod(np.clip(np.minimum(hi, hi0) - np.maximum(lo, lo0), 0, None), axis=1)
    union = np.prod(hi - lo, axis=1) + np.prod(hi0 - lo0) - inter
    iou = inter / np.maximum(union, 1e-12)
    keep = cand[iou > _NMS_IOU]
    w = scores[keep]
    avg = (dec[keep] * w[:, None]).sum(0) / w.sum()
    px = avg * img.shape[0]
    return float(scores[best]), px[:4], px[4:].reshape(6, 2)


def _landmarks(img: np.ndarray) -> tuple[np.ndarray, float]:
    """468 landmarks (pixels of the 192 px input, with relative depth) and the face-presence
    probability of a 192x192 grey crop (values 0..1, the model's input range)."""
    pts, flag = _run(_LANDMARK_MODEL, np.repeat(img[None, :, :, None], 3, axis=3))
    presence = 1.0 / (1.0 + math.exp(-float(np.clip(flag.ravel()[0], -100, 100))))
    return pts.reshape(468, 3).astype(np.float64), presence


# ----------------------------------------------------------------------------- rendering


def _check_mesh(V, F, faces_mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    V = check_vertices(V, "vertices", outliers=False)
    F = check_faces(F, len(V), "triangles")
    drawn = np.arange(len(F))
    if faces_mask is not None:
        mask = np.asarray(faces_mask, dtype=bool)
        if mask.shape != (len(F),):
            raise FacebonesError(f"faces_mask must have one entry per triangle ({len(F)}), got {mask.shape}")
        drawn = np.flatnonzero(mask)
    return V, F, drawn


def _check_basis(basis) -> np.ndarray:
    B = np.asarray(basis, dtype=np.float64)
    if B.shape != (3, 3) or not np.all(np.isfinite(B)) or np.abs(B @ B.T - np.eye(3)).max() > 1e-3:
        raise FacebonesError("a view must be an orthonormal 3x3 basis (rows: right, up, toward the camera)")
    if np.linalg.det(B) < 0:
        raise FacebonesError(
            "a view basis must be right-handed (right x up = toward); a mirrored view swaps L/R"
        )
    return B


def _fit_camera(V: np.ndarray, basis: np.ndarray, size: int, margin: float) -> ViewCamera:
    Q = V @ basis.T
    lo, hi = Q.min(axis=0), Q.max(axis=0)
    ext = max(float((hi - lo)[:2].max()), 1e-12)
    return ViewCamera(basis, basis.T @ ((lo + hi) / 2), size * (1 - 2 * margin) / ext, int(size))


def _draw(V, F, N, cam: ViewCamera) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Grey image (s, s) float, per-pixel triangle (row of ``F``), barycentrics (2 arrays)."""
    s = cam.size
    tri, l1, l2 = rasterize(cam.project(V), F, s, s)
    img = shade_lambert(V, F, tri, l1, l2, cam.basis[2], _AMBIENT, _BACKGROUND, normals=N)
    return img.reshape(s, s), tri, l1, l2


def render_depth_view(
    V: np.ndarray,
    F: np.ndarray,
    basis: np.ndarray,
    size: int = 256,
    margin: float = 0.08,
    faces_mask: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, ViewCamera]:
    """Grey two-sided Lambert render of a mesh (orthographic, light at the camera).

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions.
    F : (m, 3) int
        Triangles.
    basis : (3, 3) float
        Camera rows: image right, image up, toward the camera (orthonormal, input coordinates).
    size : int
        Image width and height in pixels; the drawn vertices' bounding box is fitted inside.
    margin : float
        Empty border on each side, share of the image size.
    faces_mask : (m,) bool, optional
        Triangles to draw (all by default).

    Returns
    -------
    image : (size, size) uint8
        Grey values; the background is mid-grey (128).
    tri_ids : (size, size) int64
        Triangle (row of ``F``) seen at each pixel, ``-1`` for none.
    bary : (size, size, 2) float64
        Barycentric weights of the triangle's second and third vertex at the pixel centre.
    camera : ViewCamera
        The camera: ``camera.project(V)`` gives pixel x, pixel y and depth.
    """
    V, F, drawn = _check_mesh(V, F, faces_mask)
    B = _check_basis(basis)
    size = int(size)
    if not 16 <= size <= 4096:
        raise FacebonesError(f"size must be 16..4096 pixels, got {size}")
    Fd = F[drawn]
    used = np.unique(Fd) if len(Fd) else np.arange(len(V))
    cam = _fit_camera(V[used] if len(used) else np.zeros((1, 3)), B, size, float(margin))
    img, tri, l1, l2 = _draw(V, Fd, vertex_normals_area(V, Fd), cam)
    ids = np.where(tri >= 0, drawn[np.maximum(tri, 0)], -1).reshape(size, size)
    image = np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)
    return image, ids, np.stack([l1, l2], axis=1).reshape(size, size, 2), cam


# ----------------------------------------------------------------------------- casting and fitting


def _cast(V, F, cam: ViewCamera, tri: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Surface points under image positions ``xy`` (k, 2): (k, 3) points (NaN for misses) and
    the hit triangle (row of ``F``, ``-1``). The point is the exact orthographic ray hit on the
    triangle seen at the pixel containing the position."""
    s = cam.size
    k = len(xy)
    P = np.full((k, 3), np.nan)
    hit = np.full(k, -1, np.int64)
    ok = np.all(np.isfinite(xy), axis=1)
    col = np.floor(np.where(ok, xy[:, 0], -1)).astype(np.int64)
    row = np.floor(np.where(ok, xy[:, 1], -1)).astype(np.int64)
    ok &= (col >= 0) & (col < s) & (row >= 0) & (row < s)
    t = np.full(k, -1, np.int64)
    t[ok] = tri[row[ok] * s + col[ok]]
    # positions just off the silhouette (mask borders, chin line) snap to the nearest drawn pixel
    off = np.flatnonzero(ok & (t < 0))
    if len(off):
        g = np.arange(-_SNAP, _SNAP + 1)
        dr, dc = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
        rr = np.clip(row[off, None] + dr, 0, s - 1)
        cc = np.clip(col[off, None] + dc, 0, s - 1)
        cand = tri[rr * s + cc]
        dist = (cc + 0.5 - xy[off, 0, None]) ** 2 + (rr + 0.5 - xy[off, 1, None]) ** 2
        dist = np.where(cand >= 0, dist, np.inf)
        j = np.argmin(dist, axis=1)
        near = np.isfinite(dist[np.arange(len(off)), j])
        t[off[near]] = cand[np.arange(len(off)), j][near]
    sel = np.flatnonzero(t >= 0)
    if len(sel) == 0:
        return P, hit
    T = F[t[sel]]
    S = cam.project(V[T.reshape(-1)]).reshape(-1, 3, 3)
    e1, e2 = S[:, 1, :2] - S[:, 0, :2], S[:, 2, :2] - S[:, 0, :2]
    d = xy[sel] - S[:, 0, :2]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    a = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
    b = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
    # the position lies within a pixel or two of the triangle: clamp to it
    a, b = np.clip(a, 0, 1), np.clip(b, 0, 1)
    over = a + b > 1
    a[over], b[over] = a[over] / (a + b)[over], b[over] / (a + b)[over]
    Vt = V[T]
    P[sel] = (1 - a - b)[:, None] * Vt[:, 0] + a[:, None] * Vt[:, 1] + b[:, None] * Vt[:, 2]
    hit[sel] = t[sel]
    return P, hit


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity ``dst ≈ s R src + t`` (least squares, proper rotation; Umeyama 1991): ``s, R, t``."""
    ms, md = src.mean(0), dst.mean(0)
    A, B = src - ms, dst - md
    U, D, Wt = np.linalg.svd(B.T @ A / len(src))
    E = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Wt) < 0:
        E[2, 2] = -1
    R = U @ E @ Wt
    var = (A**2).sum() / len(src)
    s = float((D * np.diag(E)).sum() / max(var, 1e-30))
    return s, R, md - s * R @ ms


def _fit_canonical(points: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float] | None:
    """Robust similarity fit of the canonical face to the cast landmarks: fit on the landmarks that
    hit, drop the worst :data:`_TRIM` share and refit. Returns ``(scale, R, t, rms / eye spacing)``."""
    C = canonical_face()
    ok = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    if len(ok) < 10:
        return None
    s, R, t = umeyama(C[ok], points[ok])
    res = np.linalg.norm((s * C[ok] @ R.T + t) - points[ok], axis=1)
    keep = ok[np.argsort(res)[: max(10, int(round(len(ok) * (1 - _TRIM))))]]
    s, R, t = umeyama(C[keep], points[keep])
    res = np.linalg.norm((s * C[keep] @ R.T + t) - points[keep], axis=1)
    eye = s * float(np.linalg.norm(C[_EYE_OUTER[0]] - C[_EYE_OUTER[1]]))
    return s, R, t, float(np.sqrt(np.mean(res**2)) / max(eye, 1e-30))


def _landmark_pass(V, Fd, N, cam: ViewCamera, cx, cy, side, ex):
    """Render the square region (pixels of ``cam``) at the landmark model's input and run it.

    Returns the crop camera, its triangle ids, the landmarks (468, 3) in crop pixels, presence."""
    sub = cam.sub(cx, cy, side, ex, _LANDMARK_SIZE)
    img, tri, _, _ = _draw(V, Fd, N, sub)
    pts, presence = _landmarks(img.astype(np.float32))
    return sub, tri, pts, presence


def _roi_from_landmarks(xy: np.ndarray) -> tuple[float, float, float, np.ndarray]:
    """MediaPipe's landmarks → next region: rotation from the outer eye corners, box of the
    landmarks along the rotated axes, enlarged 1.5x, square."""
    ex = xy[_EYE_OUTER[1]] - xy[_EYE_OUTER[0]]
    ex = ex / max(float(np.linalg.norm(ex)), 1e-12)
    ey = np.array([-ex[1], ex[0]])
    u, v = xy @ ex, xy @ ey
    cu, cv = (u.min() + u.max()) / 2, (v.min() + v.max()) / 2
    side = _ROI_SCALE * max(u.max() - u.min(), v.max() - v.min())
    c = cu * ex + cv * ey
    return float(c[0]), float(c[1]), float(side), ex


def detect_face(
    V: np.ndarray,
    F: np.ndarray,
    views: Sequence[np.ndarray],
    size: int = 256,
    min_score: float = 0.5,
    faces_mask: np.ndarray | None = None,
) -> FaceDetection | None:
    """Find a human face on a mesh by render-and-detect, and fit MediaPipe's canonical face to it.

    Parameters
    ----------
    V : (n, 3) float
        Vertex positions (any units, any orientation).
    F : (m, 3) int
        Triangles.
    views : sequence of (3, 3) float
        Camera bases to try in order, rows: image right, image up, toward the camera (input
        coordinates). Each is rendered at ``size`` px and searched by both BlazeFace detectors;
        the best detection over the views is kept (the search stops once one scores 0.85).
    size : int
        Render size of the detection views.
    min_score : float
        Detector score below which no face is reported.
    faces_mask : (m,) bool, optional
        Triangles to draw (e.g. to leave out eyelashes or see-through shells); landmarks only
        hit drawn triangles.

    Returns
    -------
    FaceDetection or None
        ``None`` when no view scores ``min_score``, fewer than 200 landmarks land on the surface,
        or the fitted face does not look at the camera (``forward . view[2] < 0.5``), which
        rejects false faces on non-human heads.
    """
    V, F, drawn = _check_mesh(V, F, faces_mask)
    bases = [_check_basis(b) for b in views]
    if not bases:
        raise FacebonesError("detect_face needs at least one view")
    Fd = F[drawn]
    if len(Fd) == 0:
        return None
    N = vertex_normals_area(V, Fd)
    fitV = V[np.unique(Fd)]
    found = []  # (score, view number, camera, box, keypoints), best per view
    for i, B in enumerate(bases):
        cam = _fit_camera(fitV, B, int(size), 0.08)
        img = _draw(V, Fd, N, cam)[0]
        best = None
        for kind in _DETECTORS:
            d = _detect(img, kind)
            log.debug("view %d, %s range: %s", i, kind, None if d is None else round(d[0], 3))
            if d is not None and (best is None or d[0] > best[0]):
                best = (d[0], i, cam, d[1], d[2])
        if best is not None and best[0] >= min_score:
            found.append(best)
            if best[0] >= _EARLY_STOP:
                break
    if not found:
        log.info("no face found in %d view(s)", len(bases))
        return None
    found.sort(key=lambda c: -c[0])
    for score, i, cam, box, kp in found[:_ATTEMPTS]:
        det = _face_from_detection(V, Fd, N, drawn, cam, score, box, kp)
        if det is not None:
            return det
        log.info("view %d (score %.3f) rejected", i, score)
    return None


def _face_from_detection(V, Fd, N, drawn, cam: ViewCamera, score, box, kp) -> FaceDetection | None:
    """Landmarks, casting, canonical fit and the checks for one detection (see :func:`detect_face`)."""
    # detection → region: eyes level (keypoint 0 = right eye, 1 = left eye), box enlarged 1.5x
    ex = kp[1] - kp[0]
    ex = ex / max(float(np.linalg.norm(ex)), 1e-12)
    sub, tri, pts, presence = _landmark_pass(
        V, Fd, N, cam, box[0], box[1], _ROI_SCALE * max(box[2], box[3]), ex
    )
    # second pass centred on the first landmarks
    sub, tri, pts, presence = _landmark_pass(V, Fd, N, sub, *_roi_from_landmarks(pts[:, :2]))
    if presence < _MIN_PRESENCE:
        log.info("face rejected: the landmark model's face presence is %.3f", presence)
        return None
    P, hit_local = _cast(V, Fd, sub, tri, pts[:, :2])
    hit = np.where(hit_local >= 0, drawn[np.maximum(hit_local, 0)], -1)
    nhit = int((hit >= 0).sum())
    if nhit < _MIN_HITS:
        log.info("face rejected: only %d of 468 landmarks hit the surface", nhit)
        return None
    fit = _fit_canonical(P)
    if fit is None:
        return None
    s, R, _, rms = fit
    up, fwd = R[:, 1], R[:, 2]
    facing = float(fwd @ cam.basis[2])
    log.info(
        "face: score %.3f, presence %.3f, %d hits, fit rms %.3f eye spacings, facing %.3f",
        score,
        presence,
        nhit,
        rms,
        facing,
    )
    if facing < _MIN_FACING:
        log.info("face rejected: the fitted face does not look at the camera (%.2f)", facing)
        return None
    return FaceDetection(
        score=float(score),
        view=cam.basis.copy(),
        points=P,
        hit_faces=hit,
        up=up / np.linalg.norm(up),
        forward=fwd / np.linalg.norm(fwd),
        fit_rms=rms,
        scale=s,
    )


def named_points(det: FaceDetection) -> dict[str, np.ndarray | None]:
    """The :data:`LANDMARK_INDEX` points of a detection (input coordinates; ``None`` for misses)."""
    out: dict[str, np.ndarray | None] = {}
    for name, i in LANDMARK_INDEX.items():
        p = det.points[i]
        out[name] = p.copy() if np.all(np.isfinite(p)) else None
    return out
