"""The document: a glTF 2.0 scene kept whole, which stages read and add to.

A :class:`Scene` is the input file's glTF JSON exactly as read (nodes and their names, meshes and
primitives, skins, morph targets and ``extras.targetNames``, animations, materials, textures, samplers,
cameras, ``extras`` and ``extensions`` such as VRM's) and its binary buffers. Nothing is parsed into a
second model that could forget a field: a stage reads arrays through :meth:`Scene.accessor` and the node
helpers, and adds what it makes with :meth:`Scene.add_accessor`, :meth:`Scene.add_node` and plain edits
of :attr:`Scene.doc`; what it does not touch goes out as it came in (glTF-Transform's Document is the
model; this one is thinner: the JSON is the document). Readers and writers live in
:mod:`facebones.formats.gltf`; this module does no file I/O.

Indices are the file's: node ``i`` is ``doc["nodes"][i]``. New objects are appended, so every index
the input had still names the same object in the output.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import FacebonesError

__all__ = ["Scene", "COMPONENT_DTYPES", "TYPE_WIDTH"]

#: glTF componentType → numpy dtype (little-endian).
COMPONENT_DTYPES = {5120: "i1", 5121: "u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
#: glTF accessor type → values per element.
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_COMPONENT_OF = {np.dtype(v).newbyteorder("<"): k for k, v in COMPONENT_DTYPES.items()}
_NORM_DIV = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_TYPE_OF_WIDTH = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


@dataclass(eq=False)
class Scene:
    """A glTF 2.0 document and its buffers.

    Attributes
    ----------
    doc : dict
        The glTF JSON as read; stages edit it in place only by appending objects or by pointing a
        primitive attribute at a new accessor.
    buffers : list of bytearray
        The bytes of each ``doc["buffers"]`` entry (a GLB's BIN chunk, an external ``.bin``, a data
        URI), in order. New data is appended to buffer 0.
    source : str
        Where it came from (for messages).
    images : dict of int → (bytes, str)
        Images the file referenced by URI (an external file), read so the writer can embed them:
        image index → (bytes, MIME type).

    Examples
    --------
    >>> s = Scene({"asset": {"version": "2.0"}, "nodes": [{"name": "root"}]}, [])
    >>> a = s.add_accessor(np.array([[0.0, 1.0, 2.0]], np.float32))
    >>> s.accessor(a).tolist(), s.doc["accessors"][a]["type"]
    ([[0.0, 1.0, 2.0]], 'VEC3')
    >>> s.add_node({"name": "child"}, parent=0), s.doc["nodes"][0]["children"]
    (1, [1])
    """

    doc: dict
    buffers: list = field(default_factory=list)
    source: str = ""
    images: dict = field(default_factory=dict)

    # ---------------------------------------------------------------- reading
    def _rows(self, view: int, offset: int, count: int, dtype: np.dtype, width: int) -> np.ndarray:
        bv = self.doc["bufferViews"][view]
        buf = self.buffers[bv["buffer"]]
        start = bv.get("byteOffset", 0) + (offset or 0)
        elem = dtype.itemsize * width
        stride = bv.get("byteStride") or elem
        if count == 0:
            return np.zeros((0, width), dtype=dtype)
        need = start + stride * (count - 1) + elem
        if need > len(buf):
            raise FacebonesError(
                f"{self.source}: buffer view {view} reaches byte {need} of a {len(buf)}-byte buffer; the "
                "file is cut short or broken"
            )
        raw = np.frombuffer(buf, dtype=np.uint8, count=stride * (count - 1) + elem, offset=start)
        rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
        return rows.copy().view(dtype).reshape(count, width)  # a copy: the buffer stays growable

    def accessor(self, index: int, *, normalize: bool = True) -> np.ndarray:
        """The elements of accessor ``index``: (count, width), or (count,) for scalars.

        Honours byte strides, sparse storage and (with ``normalize``) normalised integers, which
        become floats in [0, 1] / [-1, 1].
        """
        acc = self.doc["accessors"][index]
        width = TYPE_WIDTH[acc["type"]]
        dtype = np.dtype(COMPONENT_DTYPES[acc["componentType"]])
        if acc["type"] in ("MAT2", "MAT3") and dtype.itemsize < 4:
            raise FacebonesError(
                f"{self.source}: accessor {index}: padded small-int matrices are not supported"
            )
        if acc.get("bufferView") is None:
            out = np.zeros((acc["count"], width), dtype=dtype)
        else:
            out = self._rows(acc["bufferView"], acc.get("byteOffset", 0), acc["count"], dtype, width)
        sp = acc.get("sparse")
        if sp and sp.get("count"):
            ix = sp["indices"]
            idx = self._rows(
                ix["bufferView"],
                ix.get("byteOffset", 0),
                sp["count"],
                np.dtype(COMPONENT_DTYPES[ix["componentType"]]),
                1,
            )[:, 0]
            if idx.size and int(idx.max()) >= acc["count"]:
                raise FacebonesError(
                    f"{self.source}: accessor {index}: sparse indices exceed its {acc['count']} elements"
                )
            vals = sp["values"]
            out = out.copy()
            out[idx.astype(np.int64)] = self._rows(
                vals["bufferView"], vals.get("byteOffset", 0), sp["count"], dtype, width
            )
        if normalize and acc.get("normalized"):
            out = np.maximum(out.astype(np.float64) / _NORM_DIV[acc["componentType"]], -1.0)
        return out[:, 0] if width == 1 else out

    # ---------------------------------------------------------------- nodes
    @property
    def nodes(self) -> list:
        return self.doc.setdefault("nodes", [])

    def parents(self) -> np.ndarray:
        """Parent node index of every node (−1 for roots), (N,) int64."""
        par = np.full(len(self.nodes), -1, np.int64)
        for i, n in enumerate(self.nodes):
            for c in n.get("children") or []:
                par[c] = i
        return par

    def local_matrix(self, i: int) -> np.ndarray:
        """Node ``i``'s local transform (4, 4) at rest (its ``matrix``, else T · R · S)."""
        n = self.nodes[i]
        if "matrix" in n:
            return np.asarray(n["matrix"], np.float64).reshape(4, 4).T
        M = np.eye(4)
        M[:3, :3] = Rotation.from_quat(n.get("rotation", [0, 0, 0, 1])).as_matrix() * np.asarray(
            n.get("scale", [1, 1, 1]), np.float64
        )
        M[:3, 3] = n.get("translation", [0, 0, 0])
        return M

    def world_matrices(self, local: dict | None = None) -> np.ndarray:
        """Every node's world transform, (N, 4, 4) float64: at rest, or with ``local`` (node → (4, 4)
        local transform) in place of those nodes' rest transforms (a pose)."""
        par = self.parents()
        local = local or {}
        W = np.zeros((len(self.nodes), 4, 4))
        done = np.zeros(len(self.nodes), bool)

        def world(i: int) -> np.ndarray:
            stack = []
            while i >= 0 and not done[i]:
                stack.append(i)
                i = par[i]
            for j in reversed(stack):
                L = local[j] if j in local else self.local_matrix(j)
                W[j] = (W[par[j]] if par[j] >= 0 else np.eye(4)) @ L
                done[j] = True
            return W

        for i in range(len(self.nodes)):
            world(i)
        return W

    def animation_pose(self, animation: int, time: float) -> dict:
        """Node → local transform (4, 4) of the nodes animation ``animation`` moves, at ``time``
        (linear interpolation, slerp for rotations, STEP held; CUBICSPLINE read at its keys)."""
        anim = self.doc["animations"][animation]
        trs: dict[int, dict] = {}
        for ch in anim["channels"]:
            node, path = ch["target"].get("node"), ch["target"]["path"]
            if node is None or path == "weights":
                continue
            smp = anim["samplers"][ch["sampler"]]
            t = self.accessor(smp["input"]).astype(np.float64).ravel()
            v = (
                self.accessor(smp["output"])
                .astype(np.float64)
                .reshape(len(t) * (3 if smp.get("interpolation") == "CUBICSPLINE" else 1), -1)
            )
            if smp.get("interpolation") == "CUBICSPLINE":
                v = v[1::3]
            k = int(np.clip(np.searchsorted(t, time, side="right") - 1, 0, len(t) - 1))
            k1 = min(k + 1, len(t) - 1)
            u = (
                0.0
                if k1 == k or smp.get("interpolation") == "STEP"
                else float(np.clip((time - t[k]) / (t[k1] - t[k]), 0, 1))
            )
            if path == "rotation":
                from scipy.spatial.transform import Slerp

                val = Slerp([0, 1], Rotation.from_quat(v[[k, k1]]))(u).as_quat() if k1 != k else v[k]
            else:
                val = (1 - u) * v[k] + u * v[k1]
            trs.setdefault(node, {})[path] = val
        out = {}
        for node, d in trs.items():
            n = self.nodes[node]
            M = np.eye(4)
            M[:3, :3] = Rotation.from_quat(
                d.get("rotation", n.get("rotation", [0, 0, 0, 1]))
            ).as_matrix() * np.asarray(d.get("scale", n.get("scale", [1, 1, 1])), np.float64)
            M[:3, 3] = d.get("translation", n.get("translation", [0, 0, 0]))
            out[node] = M
        return out

    def skinned_positions(self, node: int, worlds: np.ndarray) -> list:
        """Positions of a mesh node's primitives as an engine draws them given node ``worlds``
        ((N, 4, 4), from :meth:`world_matrices`): linear blend skinning for a skinned node (its own
        transform ignored, as glTF says), the node's world transform otherwise. Morphs at weight 0."""
        n = self.nodes[node]
        out = []
        if "skin" in n:
            skin = self.doc["skins"][n["skin"]]
            joints = skin["joints"]
            if "inverseBindMatrices" in skin:
                B = self.accessor(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
            else:
                B = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
            S = worlds[joints] @ B
        for prim in self.doc["meshes"][n["mesh"]]["primitives"]:
            a = prim["attributes"]
            V = self.accessor(a["POSITION"]).astype(np.float64)
            Vh = np.c_[V, np.ones(len(V))]
            if "skin" not in n:
                out.append(Vh @ worlds[node][:3].T)
                continue
            J, Wt = self.influences(prim)
            out.append(np.einsum("nk,nkij,nj->ni", Wt, S[J], Vh)[:, :3])
        return out

    def influences(self, prim: dict) -> tuple[np.ndarray, np.ndarray]:
        """A skinned primitive's joint slots and weights, every ``JOINTS_n`` / ``WEIGHTS_n`` set side by
        side: (n, 4 · sets) int64 (indices into its skin's joints) and float64."""
        a = prim["attributes"]
        n = self.doc["accessors"][a["POSITION"]]["count"]
        sets = sorted(k[7:] for k in a if k.startswith("JOINTS_"))
        J = [self.accessor(a["JOINTS_" + k], normalize=False).reshape(n, -1) for k in sets]
        W = [self.accessor(a["WEIGHTS_" + k]).reshape(n, -1) for k in sets]
        return np.concatenate(J, 1).astype(np.int64), np.concatenate(W, 1).astype(np.float64)

    def descendants(self, i: int) -> list[int]:
        """Node ``i`` and every node below it, depth first."""
        out, stack = [], [i]
        while stack:
            j = stack.pop()
            out.append(j)
            stack.extend(reversed(self.nodes[j].get("children") or []))
        return out

    def add_node(self, node: dict, parent: int | None = None) -> int:
        """Append ``node`` (a glTF node dict), as a child of ``parent`` or a root of the first scene."""
        self.nodes.append(node)
        i = len(self.nodes) - 1
        if parent is None:
            scenes = self.doc.setdefault("scenes", [{"nodes": []}])
            scenes[self.doc.get("scene", 0)].setdefault("nodes", []).append(i)
        else:
            self.nodes[parent].setdefault("children", []).append(i)
        return i

    # ---------------------------------------------------------------- writing
    def add_accessor(
        self,
        array: np.ndarray,
        *,
        normalized: bool = False,
        min_max: bool = False,
        target: int | None = None,
        type: str | None = None,
    ) -> int:
        """Append ``array`` (n,) or (n, k) as a new tightly packed buffer view and accessor in buffer 0.

        Parameters
        ----------
        array : numpy.ndarray
            int8/uint8/int16/uint16/uint32/float32 values; (n, 16) is stored as MAT4.
        normalized : bool
            Integer values that stand for [0, 1] (weights).
        min_max : bool
            Write ``min`` / ``max`` (required for POSITION and animation inputs).
        target : int, optional
            ``bufferView.target`` (34962 vertex attributes, 34963 indices).
        type : str, optional
            The accessor type when the width is ambiguous.

        Returns
        -------
        int
            The new accessor's index.
        """
        a = np.ascontiguousarray(array)
        if a.ndim == 1:
            a2, width = a[:, None], 1
        else:
            a2, width = a, a.shape[1]
        comp = _COMPONENT_OF.get(a.dtype.newbyteorder("<"))
        if comp is None:
            raise FacebonesError(f"add_accessor: dtype {a.dtype} has no glTF component type")
        if not self.buffers:
            self.buffers.append(bytearray())
            self.doc.setdefault("buffers", []).insert(0, {"byteLength": 0})
        buf = self.buffers[0]
        if not isinstance(buf, bytearray):
            buf = self.buffers[0] = bytearray(buf)
        buf.extend(b"\0" * (-len(buf) % 4))
        offset = len(buf)
        data = a2.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
        buf.extend(data)
        self.doc["buffers"][0]["byteLength"] = len(buf)
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        views = self.doc.setdefault("bufferViews", [])
        views.append(view)
        acc = {
            "bufferView": len(views) - 1,
            "componentType": comp,
            "count": int(a2.shape[0]),
            "type": type or _TYPE_OF_WIDTH[width],
        }
        if normalized:
            acc["normalized"] = True
        if min_max and len(a2):
            acc["min"] = [float(v) if comp == 5126 else int(v) for v in a2.min(0)]
            acc["max"] = [float(v) if comp == 5126 else int(v) for v in a2.max(0)]
        accs = self.doc.setdefault("accessors", [])
        accs.append(acc)
        return len(accs) - 1
