"""Skinned glTF 2.0 (GLB) writer.

:func:`build_glb` turns a mesh, a joint hierarchy, per-vertex influences and optional
animation clips into the bytes of one binary glTF file. It does no file I/O; the caller
writes the bytes. The output is meant to pass the Khronos glTF-Validator with zero errors
and zero warnings (see :mod:`facebones.validate`).

Layout of the file
------------------
* **One mesh, one primitive per part.** Every primitive references the *same* ``POSITION``,
  ``NORMAL``, ``JOINTS_0`` and ``WEIGHTS_0`` accessors, so the vertex array is written once,
  unchanged and in input order (vertices used by no face are still there), and each part
  only adds its own ``indices`` accessor and material. Sharing attribute accessors between
  primitives is valid glTF and the validator reports nothing for it, so the alternative (one
  mesh per part with a remapped vertex subset) was not needed. Parts with no faces are dropped.
* **Nodes.** Nodes ``0 .. b-1`` are the joints, in the order given (the skin's joint ``i``
  is node ``i``). Each joint has identity rest rotation and the translation
  ``position - parent position``. Node ``b`` holds the skinned mesh; it is a scene root
  with no transform (the validator warns about transforms or parents on skinned-mesh nodes).
  If the skeleton has several roots, node ``b + 1`` is an extra, identity transform node
  ``"<name>_root"`` parenting them, because the validator requires the joints of a skin
  to share a common root; it is then ``skin.skeleton``, otherwise the single root joint is.
* **Skin.** ``inverseBindMatrices`` is ``translation(-p_j)`` per joint (column-major
  ``MAT4`` float32), the inverse of the rest global transform.
* **Animations.** One per :class:`Clip`, one ``LINEAR`` sampler per animated joint and
  path, all sharing the clip's time accessor.
* **Materials.** One per part, named after the part, with a flat ``pbrMetallicRoughness``
  colour picked by name hints (eye, teeth, tongue, lash/brow, else skin).
* **Part names** are stored as ``primitive.extras["name"]`` (and as the material name),
  so :func:`facebones.gltf_read.read_glb` can return them.
* **extras** given to :func:`build_glb` are written to both ``asset.extras`` and the
  scene's ``extras`` (three.js exposes the latter as ``scene.userData``).

Surface data
------------
With ``assets`` (:class:`facebones.io.MeshAssets`, what :func:`facebones.io.load_mesh` found
in the input: UVs, normals, colours, materials, textures) the vertex array is the assets' *split
vertices* instead: one per distinct (position, UV, normal) corner, so a position on a UV seam is
written once per UV. Each split vertex copies the position, joints and weights of its input vertex
(the skin is the same function of position). ``mesh.extras["facebones_vertex_map"]`` lists, for
every written vertex, the row of ``V`` (the input's vertex order) it came from; every input vertex
appears at least once. The shared attributes then also include ``TEXCOORD_0`` / ``TEXCOORD_1``
(glTF UV convention, origin top-left), ``COLOR_0`` (float RGBA) and ``NORMAL`` (the input's
normals where it had them, else computed on the welded positions, so seams stay smooth). Parts
with an input material get it as glTF PBR: ``baseColorFactor``, metallic / roughness if given,
and the base-colour texture embedded in the binary chunk (``image.bufferView`` + ``mimeType``,
one image per distinct input image; the input's sampler or linear/mipmap/repeat). Parts without
one keep the colour by name hint. Primitive extras may add ``"node"`` (the input's object / node
name); ``mesh.extras["facebones_source_transforms"]`` holds the column-major node transforms
load_mesh applied to a glTF input's positions when they are not the identity.

Morph targets
-------------
``morphs`` (``(name, D)`` pairs, ``D`` the displacement of every input vertex) become one morph
target each on *every* primitive: a ``POSITION`` accessor shared by all primitives (like the
vertex attributes), through the same vertex map as the positions when ``assets`` split vertices.
glTF applies morphs before skinning, so ``D`` is in bind space (the coordinates of ``V``).
``mesh.weights`` are all 0 and the names are ``mesh.extras["targetNames"]`` (what three.js,
Blender and Babylon read). A vertex *moves* when ``|d| > MORPH_MOVE_TOLERANCE`` times the
bounding-box diagonal of ``V``; smaller displacements are written as exactly 0. A target where at
most ``MORPH_SPARSE_SHARE`` of the vertices move is a *sparse* accessor (no base buffer view, so
zeros, plus the moving vertices' indices and values); a target that moves nothing is an accessor
with neither (all zeros); otherwise a dense one. Every target accessor has ``min`` / ``max`` (the
spec requires them for ``POSITION``), taken over all its values, zeros included.

Every attribute, index, matrix and animation array has its own buffer view, aligned to
4 bytes, without ``byteStride`` (so nothing is interleaved and the validator's stride
rules never apply). Vertex and index views carry their ``target``; sparse index and value
views carry none (the spec forbids it).

Speed (issue 19; the 2.12M-vertex head of ``bench/bench_scale.py --read``, build_glb alone on a
shared 2-core machine, load 1-5, so one run each): 4.7 s before, 2.4-2.6 s now, the same bytes.
What was tried and kept: vertex normals from 1-D gathers per coordinate (a gather of (3,) float64
rows is ~3x slower) with np.cross's own products in its order, so the same bits (3.1 -> 0.9 s);
:func:`normalize_influences` on contiguous columns with a sorting network instead of a per-row
argsort and two ``take_along_axis`` (same order: the key (-weight, slot) is total); no gathers
through an identity vertex map; the vertex map's JSON list written by :func:`_int_list_json` from a
digit table (0.1 s, against 0.7 s through Python ints and json); the BIN chunk kept as views of
the arrays and joined once into the file's bytes (two 160 MB copies fewer). Not done: the sums
stay NumPy's own reductions on the same (n, k) arrays (a column-wise sum rounds differently).
"""

from __future__ import annotations

import dataclasses
import json
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pygltflib as gl

from facebones import __version__
from facebones.constants import MAX_INFLUENCES, WEIGHT_CLIP
from facebones.errors import FacebonesError
from facebones.kinematics import rest_offsets
from facebones.meshcheck import check_parts, check_vertices

__all__ = [
    "Clip",
    "build_glb",
    "check_morphs",
    "normalize_influences",
    "vertex_normals",
    "part_colour",
    "MORPH_MOVE_TOLERANCE",
    "MORPH_SPARSE_SHARE",
]

# glTF component types / targets (numeric constants from the spec).
_FLOAT = 5126
_UBYTE = 5121
_USHORT = 5123
_UINT = 5125
_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963

# Largest vertex index an UNSIGNED_SHORT index buffer may hold (65535 is primitive restart).
_USHORT_MAX_INDEX = 65534

# Flat base colours (linear RGBA) and roughness by part-name hint; first match wins.
_SKIN = (0.80, 0.58, 0.47, 1.0)
_COLOUR_HINTS: tuple[tuple[tuple[str, ...], tuple[float, float, float, float], float], ...] = (
    (("lid", "socket", "lip"), _SKIN, 0.6),  # before "eye": eyelids are skin
    (("lash", "brow", "hair", "beard"), (0.08, 0.05, 0.04, 1.0), 0.8),
    (("teeth", "tooth"), (0.93, 0.90, 0.82, 1.0), 0.3),
    (("tongue", "gum", "mouth"), (0.75, 0.30, 0.32, 1.0), 0.4),
    (("pupil",), (0.02, 0.02, 0.02, 1.0), 0.1),
    (("iris",), (0.25, 0.15, 0.08, 1.0), 0.2),
    (("eye", "sclera", "cornea"), (0.95, 0.95, 0.95, 1.0), 0.1),
)
_SKIN_ROUGHNESS = 0.6

# A morph target moves a vertex when |d| exceeds this share of the bounding-box diagonal of V
# (1e-6: 0.25 um on a 25 cm head, a few float32 steps of its coordinates); smaller |d| are written as 0.
MORPH_MOVE_TOLERANCE = 1e-6
# A morph target is stored sparse when at most this share of the vertices move ("most do not").
MORPH_SPARSE_SHARE = 0.5

# The normal of a vertex without a non-degenerate incident face.
_NO_NORMAL = np.array([0.0, 1.0, 0.0])

# mesh.extras key of the vertex map (split vertices → input rows), and the marker string the JSON
# text holds in its place until the list is written (_to_glb).
_VERTEX_MAP = "facebones_vertex_map"
_VERTEX_MAP_MARK = "\x00facebones_vertex_map\x00"

# Texture sampler when the input gives none: linear filtering with mipmaps, repeat.
_DEFAULT_SAMPLER = {"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}


@dataclass(frozen=True, eq=False)
class Clip:
    """One animation clip on the joints of a skeleton.

    Parameters
    ----------
    name : str
        Animation name (unique within one file).
    times : numpy.ndarray, shape (t,)
        Key times in seconds, ``t >= 2``, non-negative and strictly increasing
        (also after rounding to float32).
    joints : numpy.ndarray, shape (j,)
        Indices into the skeleton of the animated joints, without repeats.
    rotations : numpy.ndarray or None, shape (t, j, 4)
        LOCAL rotation of each joint relative to its parent as quaternions ``(x, y, z, w)``;
        the rest pose is the identity. Normalised on export.
    translations : numpy.ndarray or None, shape (t, j, 3)
        LOCAL translation of each joint as glTF expects it, i.e. the absolute local
        translation (rest offset from the parent plus any displacement).
    scales : numpy.ndarray or None, shape (t, j, 3)
        LOCAL scale of each joint.

    Notes
    -----
    At least one of ``rotations``, ``translations`` and ``scales`` must be given. The arrays
    are converted (``times``, ``rotations``, ``translations``, ``scales`` to float64,
    ``joints`` to int64) and their shapes checked on construction; joint indices are
    checked against the skeleton by :func:`build_glb`. Instances compare by identity.
    """

    name: str
    times: np.ndarray
    joints: np.ndarray
    rotations: np.ndarray | None = None
    translations: np.ndarray | None = None
    scales: np.ndarray | None = None

    def __post_init__(self) -> None:
        where = f"clip {self.name!r}"
        if not isinstance(self.name, str):
            raise FacebonesError(f"{where}: name must be a str, got {type(self.name).__name__}")
        times = np.asarray(self.times, dtype=np.float64)
        if times.ndim != 1 or times.shape[0] < 2:
            raise FacebonesError(f"{where}: times must have shape (t,) with t >= 2, got {times.shape}")
        joints = np.asarray(self.joints)
        if joints.ndim != 1 or joints.shape[0] < 1 or not np.issubdtype(joints.dtype, np.integer):
            raise FacebonesError(
                f"{where}: joints must be a non-empty 1-D integer array, got {joints.dtype} {joints.shape}"
            )
        joints = joints.astype(np.int64)
        t, j = times.shape[0], joints.shape[0]
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "joints", joints)
        given = 0
        for attr, width in (("rotations", 4), ("translations", 3), ("scales", 3)):
            value = getattr(self, attr)
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape != (t, j, width):
                raise FacebonesError(f"{where}: {attr} must have shape {(t, j, width)}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise FacebonesError(f"{where}: {attr} contain NaN or infinity")
            object.__setattr__(self, attr, arr)
            given += 1
        if given == 0:
            raise FacebonesError(f"{where}: give at least one of rotations, translations, scales")


def part_colour(part_name: str) -> tuple[tuple[float, float, float, float], float]:
    """Base colour and roughness for a part, chosen by hints in its name.

    Parameters
    ----------
    part_name : str
        Part name; matched case-insensitively against hints (first match wins): ``lid``,
        ``socket``, ``lip`` (skin); ``lash``, ``brow``, ``hair``, ``beard``; ``teeth``,
        ``tooth``; ``tongue``, ``gum``, ``mouth``; ``pupil``; ``iris``; ``eye``, ``sclera``,
        ``cornea``. Anything else gets the skin colour.

    Returns
    -------
    colour : tuple of 4 float
        Linear RGBA base colour factor.
    roughness : float
        Roughness factor (metallic is always 0).
    """
    low = part_name.lower()
    for hints, colour, roughness in _COLOUR_HINTS:
        if any(h in low for h in hints):
            return colour, roughness
    return _SKIN, _SKIN_ROUGHNESS


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals.

    Parameters
    ----------
    V : numpy.ndarray, shape (n, 3)
        Vertex positions.
    F : numpy.ndarray, shape (m, 3)
        Triangles (indices into ``V``).

    Returns
    -------
    numpy.ndarray, shape (n, 3), float32
        Unit normals. Vertices without a non-degenerate incident face get ``(0, 1, 0)``.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    N = np.zeros_like(V)
    if F.shape[0]:
        # The cross product's length is twice the triangle area: area weighting for free. Per
        # coordinate on 1-D arrays (a gather of single floats is ~3x faster than of (3,) rows), the
        # products and differences of np.cross in its order, so the same bits.
        X = [np.ascontiguousarray(V[:, c]) for c in range(3)]
        f0, f1, f2 = (np.ascontiguousarray(F[:, c]) for c in range(3))
        a, b = [], []
        for x in X:
            x0 = x.take(f0)
            a.append(x.take(f1) - x0)
            b.append(x.take(f2) - x0)
        del f0, f1, f2, x0
        idx = F.reshape(-1)
        for c in range(3):
            i, j = (c + 1) % 3, (c + 2) % 3
            fn = a[i] * b[j]
            fn -= a[j] * b[i]
            N[:, c] = np.bincount(idx, weights=np.repeat(fn, 3), minlength=V.shape[0])
        del a, b, X
    length = np.linalg.norm(N, axis=1)
    scale = np.max(np.abs(V)) if V.size else 1.0
    ok = length > 1e-12 * max(scale, 1e-30) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(ok[:, None], N / length[:, None], _NO_NORMAL)  # N[ok] / length[ok]: same bits
    out32 = out.astype(np.float32)
    # Renormalise in float32 so the validator's unit-length check sees |n| == 1 to float32 precision.
    out32 /= np.linalg.norm(out32, axis=1, keepdims=True).astype(np.float32)
    return out32


def normalize_influences(
    joints: np.ndarray, weights: np.ndarray, n_joints: int
) -> tuple[np.ndarray, np.ndarray]:
    """Make per-vertex influences glTF-valid.

    Negative weights are clipped to 0 and weights below ``WEIGHT_CLIP`` dropped; slots that
    name the same joint are merged; the slots are sorted by decreasing weight; unused slots
    get joint 0 and weight 0; each row is renormalised so that its float32 sum is 1 to
    within float32 rounding (the largest weight absorbs the rounding residual).

    Parameters
    ----------
    joints : numpy.ndarray, shape (n, k)
        Joint indices per vertex, ``k <= 4``; entries of zero-weight slots are ignored.
    weights : numpy.ndarray, shape (n, k)
        Weights per vertex.
    n_joints : int
        Number of joints ``b``; every joint with a nonzero weight must be in ``[0, b)``.

    Returns
    -------
    joints : numpy.ndarray, shape (n, 4), int64
    weights : numpy.ndarray, shape (n, 4), float32

    Raises
    ------
    FacebonesError
        On bad shapes, non-finite weights, out-of-range joints or a row whose weights sum to 0.
    """
    J = np.asarray(joints)
    W = np.asarray(weights, dtype=np.float64)
    if J.ndim != 2 or W.shape != J.shape or not 1 <= J.shape[1] <= MAX_INFLUENCES:
        raise FacebonesError(
            f"joints and weights must both have shape (n, k) with k <= {MAX_INFLUENCES}, "
            f"got {J.shape} and {W.shape}"
        )
    if J.size and not np.issubdtype(J.dtype, np.integer):
        raise FacebonesError(f"joints must be integers, got dtype {J.dtype}")
    if not np.all(np.isfinite(W)):
        bad = int(np.argwhere(~np.isfinite(W))[0, 0])
        raise FacebonesError(f"weights of vertex {bad} contain NaN or infinity")
    n, k = J.shape
    J = J.astype(np.int64)
    # per slot, on contiguous columns (a column of an (n, 4) array is a strided walk); the sums are
    # taken on (n, k) arrays as before, so every number is the same
    Jc = [np.ascontiguousarray(J[:, s]) for s in range(k)]
    Wc = [np.ascontiguousarray(W[:, s]) for s in range(k)]
    Wc = [np.where(w < WEIGHT_CLIP, 0.0, w) for w in Wc]
    used = [w > 0 for w in Wc]
    if any(np.any(u & ((j < 0) | (j >= n_joints))) for u, j in zip(used, Jc, strict=True)):
        oob = np.stack(used, axis=1) & ((J < 0) | (J >= n_joints))
        v, s = np.argwhere(oob)[0]
        raise FacebonesError(
            f"vertex {v} slot {s} uses joint {J[v, s]}, outside the skeleton's {n_joints} joints"
        )
    Jc = [np.where(u, j, 0) for u, j in zip(used, Jc, strict=True)]
    # Merge slots naming the same joint: add weight into the first such slot.
    for a in range(k):
        for c in range(a + 1, k):
            dup = used[a] & used[c] & (Jc[a] == Jc[c])
            if np.any(dup):
                Wc[a][dup] += Wc[c][dup]
                Wc[c][dup] = 0.0
                used[c][dup] = False
                Jc[c][dup] = 0
    total = np.stack(Wc, axis=1).sum(axis=1)
    if np.any(total <= 0):
        bad = np.flatnonzero(total <= 0)
        raise FacebonesError(
            f"{bad.size} vertices have no positive weight (first: vertex {bad[0]}); "
            "every vertex needs at least one influence"
        )
    Wc = [w / total for w in Wc]
    _sort_slots(Wc, Jc)
    Wc += [np.zeros(n)] * (MAX_INFLUENCES - k)
    Jc += [np.zeros(n, np.int64)] * (MAX_INFLUENCES - k)
    W32 = np.stack(Wc, axis=1).astype(np.float32)
    del Wc
    # Slot 0 holds the largest weight; let it absorb the float32 rounding of the sum.
    rest = W32[:, 1:].astype(np.float64).sum(axis=1)
    W32[:, 0] = (1.0 - rest).astype(np.float32)
    J = np.where(W32 > 0, np.stack(Jc, axis=1), 0)
    return J, W32


#: Compare-exchange steps that sort 1 to 4 slots (optimal sorting networks).
_SORT_NETWORKS = {
    1: (),
    2: ((0, 1),),
    3: ((0, 1), (1, 2), (0, 1)),
    4: ((0, 1), (2, 3), (0, 2), (1, 3), (1, 2)),
}


def _sort_slots(Wc: list, Jc: list) -> None:
    """Sort every row's slots by decreasing weight, in place on the column lists: what
    ``np.argsort(-W, axis=1, kind="stable")`` gives (ties keep their slot order).

    A sorting network on the key (-weight, slot): a total order, so the sorted rows are the stable
    sort's. A few passes over columns instead of a per-row argsort and two gathers.
    """
    slot = [np.full(len(Wc[0]), s, np.int8) for s in range(len(Wc))]
    for i, j in _SORT_NETWORKS[len(Wc)]:
        swap = (Wc[j] > Wc[i]) | ((Wc[j] == Wc[i]) & (slot[j] < slot[i]))
        for col in (Wc, Jc, slot):
            col[i], col[j] = np.where(swap, col[j], col[i]), np.where(swap, col[i], col[j])


def check_morphs(morphs, V: np.ndarray) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Check morph targets and find the vertices each one moves.

    Parameters
    ----------
    morphs : sequence of (str, numpy.ndarray of shape (n, 3)), or dict of str to such arrays
        Target names (unique, non-empty) and the displacement of every vertex of ``V``.
    V : numpy.ndarray, shape (n, 3)
        The rest positions the displacements apply to (only their extent is used).

    Returns
    -------
    list of (str, numpy.ndarray of shape (n, 3) float32, numpy.ndarray of shape (n,) bool)
        Per target, in the given order: its name, the displacements with every row of
        ``|d| <= MORPH_MOVE_TOLERANCE * diagonal(V)`` set to exactly 0, and which vertices move.

    Raises
    ------
    FacebonesError
        Not (name, array) pairs, a name that is not a non-empty str or repeats, an array of the
        wrong shape, or NaN / infinity (also after conversion to float32).
    """
    V = np.asarray(V, dtype=np.float64)
    n = V.shape[0]
    items = list(morphs.items()) if isinstance(morphs, Mapping) else morphs
    try:
        items = [(name, D) for name, D in items]
    except (TypeError, ValueError):
        raise FacebonesError("morphs must be a sequence of (name, displacements) pairs") from None
    diagonal = float(np.linalg.norm(np.ptp(V, axis=0))) if n else 0.0
    tol = MORPH_MOVE_TOLERANCE * diagonal
    seen: set[str] = set()
    out = []
    for i, (name, D) in enumerate(items):
        if not isinstance(name, str) or not name:
            raise FacebonesError(f"morph {i}: the name must be a non-empty str, got {name!r}")
        if name in seen:
            raise FacebonesError(f"morph names must be unique; {name!r} repeats")
        seen.add(name)
        try:
            D = np.asarray(D, dtype=np.float64)
        except (TypeError, ValueError):
            raise FacebonesError(f"morph {name!r}: displacements must be a numeric ({n}, 3) array") from None
        if D.shape != (n, 3):
            raise FacebonesError(f"morph {name!r}: displacements must have shape ({n}, 3), got {D.shape}")
        with np.errstate(over="ignore"):
            D32 = D.astype(np.float32)
        if not np.all(np.isfinite(D32)):
            raise FacebonesError(f"morph {name!r}: displacements contain NaN or infinity (or exceed float32)")
        moves = np.linalg.norm(D, axis=1) > tol
        D32[~moves] = 0.0
        out.append((name, D32, moves))
    return out


# ----------------------------------------------------------------------------- internals


def _is_identity(vmap: np.ndarray, n: int) -> bool:
    """True if the vertex map ``vmap`` is ``arange(n)`` (each input vertex written once, in order)."""
    return len(vmap) == n and bool(np.array_equal(vmap, np.arange(n)))


class _Blob:
    """Accumulates the binary chunk and the buffer views / accessors that describe it.

    The chunk is kept as pieces (bytes, or byte views of the arrays given to :meth:`accessor`)
    joined once, by :meth:`data` or :func:`glb_container`: a vertex array is copied once, into
    the file's bytes. The arrays must not change before that join.
    """

    def __init__(self, gltf: gl.GLTF2) -> None:
        self.gltf = gltf
        self.parts: list = []
        self.offset = 0

    def view(self, data, target: int | None = None) -> int:
        """A buffer view of ``data`` (bytes-like), padded to 4 bytes; its index."""
        size = memoryview(data).nbytes
        self.gltf.bufferViews.append(
            gl.BufferView(buffer=0, byteOffset=self.offset, byteLength=size, target=target)
        )
        pad = -size % 4
        self.parts.append(data)
        if pad:
            self.parts.append(b"\0" * pad)
        self.offset += size + pad
        return len(self.gltf.bufferViews) - 1

    def accessor(
        self,
        arr: np.ndarray,
        component: int,
        kind: str,
        *,
        target: int | None = None,
        bounds: bool = False,
    ) -> int:
        dtype = {_FLOAT: "<f4", _UBYTE: "u1", _USHORT: "<u2", _UINT: "<u4"}[component]
        a = np.ascontiguousarray(arr, dtype=dtype)
        count = a.shape[0]
        acc = gl.Accessor(
            bufferView=self.view(_byte_view(a), target),
            byteOffset=0,
            componentType=component,
            count=int(count),
            type=kind,
        )
        if bounds:
            flat = a.reshape(count, -1)
            acc.min = [float(x) for x in flat.min(axis=0)]
            acc.max = [float(x) for x in flat.max(axis=0)]
        else:
            acc.min = None
            acc.max = None
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def morph(self, D32: np.ndarray, moves: np.ndarray) -> int:
        """A morph-target POSITION accessor: dense, sparse or all zeros (see *Morph targets*)."""
        count = int(D32.shape[0])
        idx = np.flatnonzero(moves)
        acc = gl.Accessor(byteOffset=None, componentType=_FLOAT, count=count, type="VEC3")
        if idx.size > MORPH_SPARSE_SHARE * count:
            acc.bufferView = self.view(_byte_view(np.ascontiguousarray(D32, dtype="<f4")), _ARRAY_BUFFER)
            acc.byteOffset = 0
        elif idx.size:
            itype, idt = (_USHORT, "<u2") if count <= 65536 else (_UINT, "<u4")
            acc.sparse = gl.Sparse(
                count=int(idx.size),
                indices=gl.AccessorSparseIndices(
                    bufferView=self.view(idx.astype(idt).tobytes()), byteOffset=0, componentType=itype
                ),
                values=gl.AccessorSparseValues(
                    bufferView=self.view(np.ascontiguousarray(D32[idx], dtype="<f4").tobytes()), byteOffset=0
                ),
            )
        # bounds over every value, the zeros of the vertices that do not move included
        acc.min = [float(x) for x in D32.min(axis=0)]
        acc.max = [float(x) for x in D32.max(axis=0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def data(self) -> bytes:
        """The binary chunk as one bytes object."""
        return b"".join(self.parts)


def _byte_view(a: np.ndarray) -> memoryview:
    """The bytes of a C-contiguous array, without a copy."""
    return memoryview(a.reshape(-1).view(np.uint8))


def _int_list_json(a: np.ndarray) -> bytes:
    """``json.dumps(a.tolist(), separators=(",", ":"))`` of a 1-D int array, in a few array passes.

    Each number is written right-aligned in a fixed-width digit table, then the leading zeros are
    dropped by one boolean mask (0.1 s for 2M numbers, against 0.7 s through Python ints).
    """
    a = np.asarray(a, np.int64).reshape(-1)
    if len(a) == 0 or int(a.min()) < 0:
        return json.dumps(a.tolist(), separators=(",", ":")).encode()
    width = len(str(int(a.max())))
    table = np.empty((len(a), width + 1), np.uint8)
    table[:, width] = ord(",")
    rest = a
    for col in range(width - 1, -1, -1):
        rest, digit = np.divmod(rest, 10)
        table[:, col] = digit + ord("0")
    ndigits = np.ones(len(a), np.int64)
    for p in range(1, width):
        ndigits += a >= 10**p
    keep = np.arange(width + 1) >= (width - ndigits)[:, None]
    return b"[" + table[keep][:-1].tobytes() + b"]"


def _json_extras(extras: Mapping | None) -> dict:
    if extras is None:
        return {}
    if not isinstance(extras, Mapping):
        raise FacebonesError(f"extras must be a dict, got {type(extras).__name__}")

    def default(o):
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(f"{type(o).__name__} is not JSON serialisable")

    try:
        return json.loads(json.dumps(dict(extras), default=default, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise FacebonesError(f"extras must be JSON-serialisable: {exc}") from None


def _check_skeleton(
    joint_names: Sequence[str], joint_parents: np.ndarray, joint_positions: np.ndarray
) -> tuple[list[str], np.ndarray, np.ndarray]:
    names = [str(s) for s in joint_names]
    b = len(names)
    if b == 0:
        raise FacebonesError("the skeleton has no joints")
    if len(set(names)) != b:
        seen: set[str] = set()
        dup = next(s for s in names if s in seen or seen.add(s))
        raise FacebonesError(f"joint names must be unique; {dup!r} repeats")
    parents = np.asarray(joint_parents)
    if parents.shape != (b,) or not np.issubdtype(parents.dtype, np.integer):
        raise FacebonesError(f"joint_parents must be {b} integers, got {parents.dtype} {parents.shape}")
    parents = parents.astype(np.int64)
    for i, p in enumerate(parents):
        if p != -1 and not 0 <= p < i:
            raise FacebonesError(
                f"joint {i} ({names[i]!r}) has parent {p}; parents must be -1 or precede their children"
            )
    P = np.asarray(joint_positions, dtype=np.float64)
    if P.shape != (b, 3) or not np.all(np.isfinite(P)):
        raise FacebonesError(f"joint_positions must be finite with shape ({b}, 3), got {P.shape}")
    return names, parents, P


def _check_mesh(V: np.ndarray, parts) -> tuple[np.ndarray, list[tuple[str, np.ndarray]]]:
    """The mesh check (:mod:`facebones.meshcheck`) plus what a GLB needs: float32 positions."""
    V = check_vertices(V, "V", outliers=False)
    V32 = V.astype(np.float32)
    if not np.all(np.isfinite(V32)):
        raise FacebonesError("V: values too large for float32; the file is broken")
    kept = check_parts(parts, len(V), "mesh")
    if not kept:
        raise FacebonesError("no part has any faces; nothing to export")
    return V32, kept


def _check_assets(assets, parts, n: int) -> list[tuple] | None:
    """``(faces on split vertices, material, node name)`` of each non-empty part, or None if
    ``assets`` has nothing to write."""
    if assets is None or not getattr(assets, "has_surface", False):
        return None
    parts = list(parts)
    vmap = np.asarray(assets.vertex)
    if vmap.ndim != 1 or not np.issubdtype(vmap.dtype, np.integer) or vmap.size == 0:
        raise FacebonesError("assets.vertex must be a non-empty 1-D integer array")
    if vmap.min() < 0 or vmap.max() >= n:
        raise FacebonesError(
            f"assets.vertex must index the {n} vertices of V, got {vmap.min()}..{vmap.max()}"
        )
    if len(assets.faces) != len(parts):
        raise FacebonesError(
            f"assets describe {len(assets.faces)} parts but {len(parts)} parts were given; "
            "pass the parts of the mesh the assets were loaded with"
        )
    out = []
    k = vmap.shape[0]
    identity = _is_identity(vmap, n)
    materials = list(assets.materials) or [None] * len(parts)
    nodes = list(assets.node_names) or [None] * len(parts)
    if len(materials) != len(parts) or len(nodes) != len(parts):
        raise FacebonesError("assets.materials and assets.node_names need one entry per part")
    for (pname, F), G, mat, node in zip(parts, assets.faces, materials, nodes, strict=True):
        F = np.asarray(F)
        if F.size == 0:
            continue
        G = np.asarray(G, dtype=np.int64).reshape(-1, 3)
        if (
            G.shape != F.shape
            or (G.size and (G.min() < 0 or G.max() >= k))
            or not np.array_equal(G if identity else vmap[G], F)
        ):
            raise FacebonesError(
                f"part {pname!r}: the assets' faces do not match the part's triangles; "
                "pass the parts of the mesh the assets were loaded with"
            )
        out.append((G, mat, node))
    for key, width in (("uv0", 2), ("uv1", 2), ("normals", 3), ("colors", 4)):
        arr = getattr(assets, key)
        if arr is not None and np.shape(arr) != (k, width):
            raise FacebonesError(f"assets.{key} must have shape ({k}, {width}), got {np.shape(arr)}")
        if arr is not None and not np.all(np.isfinite(np.asarray(arr, dtype=np.float32))):
            raise FacebonesError(f"assets.{key} contain NaN or infinity")
    return out


def _unit32(N: np.ndarray) -> np.ndarray:
    out = np.asarray(N, dtype=np.float32)
    out = out / np.linalg.norm(out, axis=1, keepdims=True).astype(np.float32)
    return out / np.linalg.norm(out, axis=1, keepdims=True).astype(np.float32)


def _surface_mesh(gltf, blob, name, V32, kept, J, W, b, assets, surface):
    """Mesh on the split vertices of ``assets`` (see *Surface data* in the module docstring)."""
    vmap = np.asarray(assets.vertex, dtype=np.int64)
    k = vmap.shape[0]
    split = slice(None) if _is_identity(vmap, len(V32)) else vmap  # every vertex once, in order: no gather
    pos_acc = blob.accessor(V32[split], _FLOAT, "VEC3", target=_ARRAY_BUFFER, bounds=True)
    all_faces = np.concatenate([F for _, F in kept], axis=0)
    N = vertex_normals(V32, all_faces)[split]
    del all_faces
    if assets.normals is not None:
        given = np.asarray(assets.normals, dtype=np.float64)
        ok = np.linalg.norm(given, axis=1) > 1e-6
        N = N.copy()
        N[ok] = _unit32(given[ok])
    attrs = {"POSITION": pos_acc}
    attrs["NORMAL"] = blob.accessor(N, _FLOAT, "VEC3", target=_ARRAY_BUFFER)
    for key, attr in (("uv0", "TEXCOORD_0"), ("uv1", "TEXCOORD_1")):
        arr = getattr(assets, key)
        if arr is not None:
            attrs[attr] = blob.accessor(np.asarray(arr, np.float32), _FLOAT, "VEC2", target=_ARRAY_BUFFER)
    if assets.colors is not None:
        C = np.clip(np.asarray(assets.colors, np.float32), 0.0, 1.0)
        attrs["COLOR_0"] = blob.accessor(C, _FLOAT, "VEC4", target=_ARRAY_BUFFER)
    jnt_type = _UBYTE if b <= 256 else _USHORT
    attrs["JOINTS_0"] = blob.accessor(J[split], jnt_type, "VEC4", target=_ARRAY_BUFFER)
    attrs["WEIGHTS_0"] = blob.accessor(W[split], _FLOAT, "VEC4", target=_ARRAY_BUFFER)

    image_of: dict[int, int] = {}
    texture_of: dict[tuple, int] = {}
    sampler_of: dict[tuple, int] = {}

    def texture(mat) -> gl.TextureInfo | None:
        uv_key = "uv1" if mat.texcoord == 1 else "uv0"
        if mat.image is None or getattr(assets, uv_key) is None:
            return None
        img = assets.images[mat.image]
        if mat.image not in image_of:
            view = blob.view(bytes(img.data))
            gltf.images.append(gl.Image(name=img.name or None, bufferView=view, mimeType=img.mime_type))
            image_of[mat.image] = len(gltf.images) - 1
        smp = dict(_DEFAULT_SAMPLER)
        smp.update(mat.sampler or {})
        skey = tuple(sorted(smp.items()))
        if skey not in sampler_of:
            gltf.samplers.append(gl.Sampler(**smp))
            sampler_of[skey] = len(gltf.samplers) - 1
        tkey = (image_of[mat.image], sampler_of[skey])
        if tkey not in texture_of:
            gltf.textures.append(gl.Texture(source=tkey[0], sampler=tkey[1]))
            texture_of[tkey] = len(gltf.textures) - 1
        return gl.TextureInfo(index=texture_of[tkey], texCoord=1 if uv_key == "uv1" else None)

    material_of: dict[int, int] = {}
    mesh = gl.Mesh(name=name)
    for (pname, _), (G, mat, node) in zip(kept, surface, strict=True):
        colour, roughness = part_colour(pname)
        if mat is None:
            gltf.materials.append(
                gl.Material(
                    name=pname,
                    pbrMetallicRoughness=gl.PbrMetallicRoughness(
                        baseColorFactor=list(colour), metallicFactor=0.0, roughnessFactor=roughness
                    ),
                )
            )
            mi = len(gltf.materials) - 1
        elif id(mat) in material_of:
            mi = material_of[id(mat)]
        else:
            tex = texture(mat)
            if mat.base_color is not None:
                colour = tuple(float(c) for c in mat.base_color)
            elif tex is not None:
                colour = (1.0, 1.0, 1.0, 1.0)
            alpha_mode = mat.alpha_mode if mat.alpha_mode in ("MASK", "BLEND") else None
            gltf.materials.append(
                gl.Material(
                    name=mat.name or pname,
                    pbrMetallicRoughness=gl.PbrMetallicRoughness(
                        baseColorFactor=[min(max(c, 0.0), 1.0) for c in colour],
                        baseColorTexture=tex,
                        metallicFactor=0.0 if mat.metallic is None else min(max(mat.metallic, 0.0), 1.0),
                        roughnessFactor=(
                            roughness if mat.roughness is None else min(max(mat.roughness, 0.0), 1.0)
                        ),
                    ),
                    alphaMode=alpha_mode,
                    alphaCutoff=mat.alpha_cutoff if alpha_mode == "MASK" else None,
                    doubleSided=True if mat.double_sided else None,
                )
            )
            mi = material_of[id(mat)] = len(gltf.materials) - 1
        itype = _USHORT if k - 1 <= _USHORT_MAX_INDEX else _UINT
        idx_acc = blob.accessor(G.reshape(-1), itype, "SCALAR", target=_ELEMENT_ARRAY_BUFFER)
        pextras = {"name": pname}
        if node and node != pname:
            pextras["node"] = str(node)
        mesh.primitives.append(
            gl.Primitive(
                attributes=gl.Attributes(**attrs),
                indices=idx_acc,
                material=mi,
                mode=gl.TRIANGLES,
                extras=pextras,
            )
        )
    mesh_extras = {_VERTEX_MAP: vmap}  # written by _to_glb as the JSON list of its numbers
    if assets.node_matrices:
        mats = [np.asarray(M, dtype=np.float64) for M in assets.node_matrices]
        if any(not np.allclose(M, np.eye(4)) for M in mats):
            mesh_extras["facebones_source_transforms"] = [[float(x) for x in M.T.reshape(-1)] for M in mats]
    return mesh, mesh_extras


def _mat4_translation_colmajor(t: np.ndarray) -> np.ndarray:
    """(b, 3) translations -> (b, 16) column-major 4x4 translation matrices."""
    b = t.shape[0]
    M = np.tile(np.eye(4), (b, 1, 1))
    M[:, :3, 3] = t
    return M.transpose(0, 2, 1).reshape(b, 16)


def _add_clip(gltf: gl.GLTF2, blob: _Blob, clip: Clip, b: int) -> None:
    where = f"clip {clip.name!r}"
    times32 = clip.times.astype(np.float32)
    if not np.all(np.isfinite(times32)) or times32[0] < 0:
        raise FacebonesError(f"{where}: times must be finite and >= 0")
    if np.any(np.diff(times32) <= 0):
        raise FacebonesError(f"{where}: times must be strictly increasing (in float32)")
    J = clip.joints
    if J.min() < 0 or J.max() >= b:
        raise FacebonesError(f"{where}: joint indices must lie in [0, {b}), got {J.min()}..{J.max()}")
    if np.unique(J).size != J.size:
        raise FacebonesError(f"{where}: joints repeat; each joint may appear once per clip")
    t_acc = blob.accessor(times32, _FLOAT, "SCALAR", bounds=True)
    anim = gl.Animation(name=clip.name)
    tracks: list[tuple[str, np.ndarray, str]] = []
    if clip.rotations is not None:
        q = clip.rotations
        norm = np.linalg.norm(q, axis=2, keepdims=True)
        if np.any(norm < 1e-12):
            raise FacebonesError(f"{where}: a rotation quaternion has zero length")
        q32 = (q / norm).astype(np.float32)
        q32 /= np.linalg.norm(q32, axis=2, keepdims=True).astype(np.float32)
        tracks.append(("rotation", q32, "VEC4"))
    if clip.translations is not None:
        tracks.append(("translation", clip.translations, "VEC3"))
    if clip.scales is not None:
        tracks.append(("scale", clip.scales, "VEC3"))
    for path, values, kind in tracks:
        for c, joint in enumerate(J):
            out = blob.accessor(values[:, c, :], _FLOAT, kind)
            anim.samplers.append(gl.AnimationSampler(input=t_acc, output=out, interpolation="LINEAR"))
            anim.channels.append(
                gl.AnimationChannel(
                    sampler=len(anim.samplers) - 1,
                    target=gl.AnimationChannelTarget(node=int(joint), path=path),
                )
            )
    gltf.animations.append(anim)


def build_glb(
    V: np.ndarray,
    parts: Sequence[tuple[str, np.ndarray]],
    joint_names: Sequence[str],
    joint_parents: np.ndarray,
    joint_positions: np.ndarray,
    joints: np.ndarray,
    weights: np.ndarray,
    clips: Sequence[Clip] = (),
    *,
    name: str = "facebones_rig",
    extras: Mapping | None = None,
    assets=None,
    morphs=(),
    limits=None,
) -> bytes:
    """Write a skinned mesh, its skeleton and animation clips as one GLB file.

    Parameters
    ----------
    V : numpy.ndarray, shape (n, 3)
        Vertex positions, written unchanged as float32 in input order.
    parts : sequence of (str, numpy.ndarray of shape (m_i, 3))
        Named triangle sets indexing ``V``; one primitive each. Empty parts are dropped.
    joint_names : sequence of str, length b
        Unique joint names.
    joint_parents : numpy.ndarray, shape (b,)
        Parent index per joint, ``-1`` for a root; parents precede their children.
    joint_positions : numpy.ndarray, shape (b, 3)
        GLOBAL rest positions of the joints in the coordinates of ``V``.
    joints : numpy.ndarray, shape (n, k), k <= 4
        Joint indices per vertex.
    weights : numpy.ndarray, shape (n, k)
        Skinning weights per vertex; cleaned with :func:`normalize_influences`.
    clips : sequence of Clip
        Animation clips (unique names).
    name : str
        Name of the mesh, its node, the skin and the scene.
    extras : dict, optional
        JSON-serialisable metadata written to ``asset.extras`` and the scene's ``extras``.
    assets : facebones.io.MeshAssets, optional
        The input's surface data (``Mesh.assets`` from :func:`facebones.io.load_mesh`; its
        ``faces`` must match ``parts``). None (or assets with nothing to write) gives exactly the
        file written without it. Otherwise the vertices are the split vertices of ``assets``
        (see *Surface data* in the module docstring).
    morphs : sequence of (str, numpy.ndarray of shape (n, 3)), optional
        Morph targets: unique non-empty names and the displacement of every vertex of ``V``
        (same coordinates and units, bind space), one target each on every primitive (see
        *Morph targets* in the module docstring; checked by :func:`check_morphs`). None given
        gives exactly the file written without them.
    limits : dict or sequence, optional
        Joint limits (:mod:`facebones.limits`): ``{joint name: entry}`` or one entry per joint,
        written as ``extras.limits`` on each joint node (the entry verbatim, JSON ``null`` for an
        absent rotation or translation; a joint with no entry gets no extras). None (or empty)
        gives exactly the file written without them.

    Returns
    -------
    bytes
        The GLB file.

    Raises
    ------
    FacebonesError
        On inconsistent shapes, bad indices, weight rows summing to 0, bad clips, bad morphs or
        non-serialisable extras.
    """
    V32, kept = _check_mesh(V, parts)
    n = V32.shape[0]
    names, parents, P = _check_skeleton(joint_names, joint_parents, joint_positions)
    b = len(names)
    if np.asarray(joints).shape[:1] != (n,) or np.asarray(weights).shape[:1] != (n,):
        raise FacebonesError(
            f"joints and weights need one row per vertex ({n}), got "
            f"{np.asarray(joints).shape} and {np.asarray(weights).shape}"
        )
    J, W = normalize_influences(joints, weights, b)
    clips = list(clips)
    clip_names = [c.name for c in clips]
    if len(set(clip_names)) != len(clip_names):
        raise FacebonesError(f"clip names must be unique, got {clip_names}")
    extras_json = _json_extras(extras)
    targets = check_morphs(morphs, V32)
    node_extras = _limits_extras(limits, names)

    gltf = gl.GLTF2()
    gltf.asset = gl.Asset(generator=f"facebones {__version__}", version="2.0")
    blob = _Blob(gltf)

    surface = _check_assets(assets, parts, n)
    mesh_extras: dict = {}
    if surface is None:
        # --- vertex attributes (shared by every primitive)
        pos_acc = blob.accessor(V32, _FLOAT, "VEC3", target=_ARRAY_BUFFER, bounds=True)
        all_faces = np.concatenate([F for _, F in kept], axis=0)
        nrm_acc = blob.accessor(vertex_normals(V32, all_faces), _FLOAT, "VEC3", target=_ARRAY_BUFFER)
        jnt_type = _UBYTE if b <= 256 else _USHORT
        jnt_acc = blob.accessor(J, jnt_type, "VEC4", target=_ARRAY_BUFFER)
        wgt_acc = blob.accessor(W, _FLOAT, "VEC4", target=_ARRAY_BUFFER)

        # --- one primitive + material per part
        mesh = gl.Mesh(name=name)
        for pname, F in kept:
            colour, roughness = part_colour(pname)
            gltf.materials.append(
                gl.Material(
                    name=pname,
                    pbrMetallicRoughness=gl.PbrMetallicRoughness(
                        baseColorFactor=list(colour), metallicFactor=0.0, roughnessFactor=roughness
                    ),
                )
            )
            itype = _USHORT if int(F.max()) <= _USHORT_MAX_INDEX else _UINT
            idx_acc = blob.accessor(F.reshape(-1), itype, "SCALAR", target=_ELEMENT_ARRAY_BUFFER)
            mesh.primitives.append(
                gl.Primitive(
                    attributes=gl.Attributes(
                        POSITION=pos_acc, NORMAL=nrm_acc, JOINTS_0=jnt_acc, WEIGHTS_0=wgt_acc
                    ),
                    indices=idx_acc,
                    material=len(gltf.materials) - 1,
                    mode=gl.TRIANGLES,
                    extras={"name": pname},
                )
            )
    else:
        mesh, mesh_extras = _surface_mesh(gltf, blob, name, V32, kept, J, W, b, assets, surface)
    if targets:
        # morph targets on the written vertices: the input's, or the split ones through the vertex map
        vmap = slice(None) if surface is None else np.asarray(assets.vertex, dtype=np.int64)
        accs = [blob.morph(D[vmap], moves[vmap]) for _, D, moves in targets]
        for prim in mesh.primitives:
            prim.targets = [gl.Attributes(POSITION=a) for a in accs]
        mesh.weights = [0.0] * len(targets)
        mesh_extras = {"targetNames": [t[0] for t in targets], **mesh_extras}
    gltf.meshes.append(mesh)

    # --- joint nodes, mesh node, optional common root
    local_t = rest_offsets(P, parents)
    has_parent = parents >= 0
    for i in range(b):
        gltf.nodes.append(gl.Node(name=names[i], translation=[float(x) for x in local_t[i]]))
    for i in range(b):
        if parents[i] >= 0:
            gltf.nodes[parents[i]].children.append(i)
    roots = [int(i) for i in np.flatnonzero(~has_parent)]
    mesh_node = b
    gltf.nodes.append(gl.Node(name=name, mesh=0, skin=0))
    if len(roots) == 1:
        skeleton_root = roots[0]
        scene_nodes = [roots[0], mesh_node]
    else:
        skeleton_root = b + 1
        gltf.nodes.append(gl.Node(name=f"{name}_root", children=roots))
        scene_nodes = [skeleton_root, mesh_node]

    ibm = _mat4_translation_colmajor(-P)
    ibm_acc = blob.accessor(ibm.reshape(b, 16), _FLOAT, "MAT4")
    gltf.skins.append(
        gl.Skin(name=name, inverseBindMatrices=ibm_acc, skeleton=skeleton_root, joints=list(range(b)))
    )

    for clip in clips:
        _add_clip(gltf, blob, clip, b)

    gltf.scenes.append(gl.Scene(name=name, nodes=scene_nodes))
    gltf.scene = 0

    gltf.buffers.append(gl.Buffer(byteLength=blob.offset))
    return _to_glb(gltf, blob.parts, extras_json, mesh_extras, node_extras)


def _limits_extras(limits, names: list) -> dict:
    """``{node index: {"limits": entry}}`` for :func:`build_glb` (joint node i is joint i)."""
    if not limits:
        return {}
    if isinstance(limits, Mapping):
        unknown = sorted(set(limits) - set(names))
        if unknown:
            raise FacebonesError(f"limits name joints the skeleton lacks: {unknown[:5]}")
        entries = [limits.get(n) for n in names]
    else:
        entries = list(limits)
        if len(entries) != len(names):
            raise FacebonesError(f"limits: {len(entries)} entries for {len(names)} joints")
    return {i: {"limits": _json_extras(e)} for i, e in enumerate(entries) if e is not None}


def gltf_document(gltf: gl.GLTF2) -> dict:
    """The JSON document of a pygltflib ``GLTF2``: what ``json.loads(gltf.gltf_to_json())`` gives
    (fields in declaration order, ``None`` and empty values dropped as pygltflib drops them, the
    dicts of ``extensions`` kept), built without dataclasses-json's per-field copies (a third of the
    GLB write on ICT)."""
    return gl.delete_empty_keys(_plain(gltf))


_FIELDS: dict = {}
_LEAVES = frozenset({int, float, str, bool, type(None)})


def _plain(obj):
    """Dataclasses → dicts (field order), lists and dicts copied, leaves as they are."""
    kind = type(obj)
    if kind in _LEAVES:
        return obj
    if kind is list or kind is tuple:
        return [_plain(v) for v in obj]
    if kind is dict:
        return {k: _plain(v) for k, v in obj.items()}
    if kind is gl.Attributes:
        return dict(obj.__dict__)
    names = _FIELDS.get(kind)
    if names is None:
        if not dataclasses.is_dataclass(obj):
            return obj
        names = _FIELDS[kind] = tuple(f.name for f in dataclasses.fields(obj))
    return {k: _plain(getattr(obj, k)) for k in names}


def _to_glb(
    gltf: gl.GLTF2,
    data,
    extras: dict,
    mesh_extras: dict | None = None,
    node_extras: dict | None = None,
) -> bytes:
    """Assemble the GLB container (header, JSON chunk padded with spaces, BIN chunk).

    pygltflib drops empty and ``None`` values recursively, also inside ``extras``; the
    user's extras are therefore inserted after its serialisation, verbatim. ``data`` is the
    BIN chunk, as bytes or as its pieces (:class:`_Blob`). The vertex map (an int array in
    ``mesh_extras``) is written by :func:`_int_list_json` into the place of a marker string.
    """
    doc = gltf_document(gltf)
    if extras:
        doc["asset"]["extras"] = extras
        doc["scenes"][0]["extras"] = extras
    vmap = None
    if mesh_extras:
        mesh_extras = dict(mesh_extras)
        if isinstance(mesh_extras.get(_VERTEX_MAP), np.ndarray):
            vmap = mesh_extras[_VERTEX_MAP]
            mesh_extras[_VERTEX_MAP] = _VERTEX_MAP_MARK
        doc["meshes"][0]["extras"] = mesh_extras
    for i, ex in (node_extras or {}).items():  # joint limits (issue 13), JSON nulls kept
        doc["nodes"][i]["extras"] = ex
    js = _json_bytes(doc)
    if vmap is not None:
        mark = _json_bytes(_VERTEX_MAP_MARK)
        if js.count(mark) == 1:
            js = js.replace(mark, _int_list_json(vmap))
        else:  # the marker also in the user's extras: the slow way
            mesh_extras[_VERTEX_MAP] = vmap.tolist()
            js = _json_bytes(doc)
    return _container(js, data)


def _json_bytes(doc) -> bytes:
    return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")


def glb_container(doc: dict, data) -> bytes:
    """A GLB 2.0 file: header, the JSON chunk (compact, padded with spaces), the BIN chunk.

    ``data`` is the BIN chunk: bytes, or a sequence of bytes-like pieces joined in order.
    """
    return _container(_json_bytes(doc), data)


def _container(js: bytes, data) -> bytes:
    """:func:`glb_container` on the document's JSON bytes (one copy of every piece of ``data``)."""
    pieces = [data] if isinstance(data, (bytes, bytearray, memoryview)) else list(data)
    size = sum(memoryview(p).nbytes for p in pieces)
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + size
    return b"".join(
        [
            struct.pack("<4sII", b"glTF", 2, total),
            struct.pack("<I4s", len(js), b"JSON"),
            js,
            struct.pack("<I4s", size, b"BIN\0"),
            *pieces,
        ]
    )


def split_glb(data: bytes) -> tuple[dict, bytes]:
    """A GLB container's JSON document and BIN chunk (``b""`` when it has none): the reader of
    :mod:`facebones.formats.gltf`.

    Raises
    ------
    FacebonesError
        When ``data`` is not a GLB 2.0 container.
    """
    from .formats.gltf import parse_glb

    return parse_glb(data)


def append_clips(data: bytes, clips: Sequence[Clip], *, replace: bool = False) -> bytes:
    """The GLB ``data`` with more animation clips; everything else is kept as it was.

    Parameters
    ----------
    data : bytes
        A skinned GLB (one skin; a clip's joint ``i`` is the skin's ``i``-th joint).
    clips : sequence of Clip
        New clips (unique names).
    replace : bool
        An existing animation with a clip's name is replaced; False makes it an error.

    Returns
    -------
    bytes
        The new GLB: the JSON gains buffer views, accessors and animations, the BIN chunk grows.

    Raises
    ------
    FacebonesError
        No skin, a clip name already taken (without ``replace``), or a bad clip.
    """
    doc, blob = split_glb(data)
    skins = doc.get("skins") or []
    if not skins:
        raise FacebonesError("the GLB has no skin: give a rig written by facebones rig")
    nodes = np.asarray(skins[0]["joints"], dtype=np.int64)
    anims = doc.setdefault("animations", [])
    for c in clips:
        taken = [i for i, a in enumerate(anims) if a.get("name") == c.name]
        if taken and not replace:
            raise FacebonesError(f"the rig already has a clip named {c.name!r}; choose another name")
        for i in reversed(taken):
            del anims[i]
    # the new accessors are built on a scratch document, then renumbered onto this one
    scratch = gl.GLTF2()
    new = _Blob(scratch)
    new.offset = len(blob) + (-len(blob) % 4)
    for c in clips:
        _add_clip(scratch, new, replace_nodes(c, nodes), len(doc.get("nodes") or []))
    sdoc = gltf_document(scratch)
    n_views, n_acc = len(doc.get("bufferViews") or []), len(doc.get("accessors") or [])
    for v in sdoc.get("bufferViews", []):
        v["buffer"] = 0
    for a in sdoc.get("accessors", []):
        a["bufferView"] += n_views
    for an in sdoc.get("animations", []):
        for s in an["samplers"]:
            s["input"] += n_acc
            s["output"] += n_acc
    doc.setdefault("bufferViews", []).extend(sdoc.get("bufferViews", []))
    doc.setdefault("accessors", []).extend(sdoc.get("accessors", []))
    anims.extend(sdoc.get("animations", []))
    body = blob + b"\0" * (-len(blob) % 4) + new.data()
    if doc.get("buffers"):
        doc["buffers"][0]["byteLength"] = len(body)
    else:
        doc["buffers"] = [{"byteLength": len(body)}]
    return glb_container(doc, body)


def replace_nodes(clip: Clip, nodes: np.ndarray) -> Clip:
    """The clip with its joint indices turned into node indices (``nodes[joint]``)."""
    return Clip(
        name=clip.name,
        times=clip.times,
        joints=np.asarray(nodes)[np.asarray(clip.joints)],
        rotations=clip.rotations,
        translations=clip.translations,
        scales=clip.scales,
    )
