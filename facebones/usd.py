"""UsdSkel export and import of a facebones rig (``usd-core``, imported lazily).

:func:`write_usd` writes one stage (``.usda`` text, ``.usdc`` or ``.usd`` binary crate)::

    /Rig                  SkelRoot (default prim), SkelBindingAPI → skel:skeleton = /Rig/Skeleton
      Skeleton            Skeleton: joints (paths "neck", "neck/head", …), bindTransforms (world),
                          restTransforms (local), skel:animationSource → one of the animations
      Head                Mesh: points (every input vertex, in input order, float32),
                          faceVertexCounts / faceVertexIndices (the parts' triangles, in part order),
                          normals, SkelBindingAPI: primvars:skel:jointIndices / jointWeights
                          (vertex interpolation, elementSize 4), skel:geomBindTransform = identity
        <part>            GeomSubset (familyName "part", elementType face) per input part
      Animations/<clip>   SkelAnimation per clip: joints, translations, rotations, scales per key

With ``morphs`` (morph targets, as :func:`facebones.export.build_glb` takes them) the Head mesh also has

      Head                skel:blendShapes (token[], one identifier per target, in order) and
                          skel:blendShapeTargets → its BlendShape children
        <target>          BlendShape: offsets (vector3f[], in the points' space and units) and, when at
                          most ``MORPH_SPARSE_SHARE`` of the points move, pointIndices (the moving points;
                          else one offset per point); the original name in ``customData``
      Animations/<clip>   also blendShapes (the same tokens) and blendShapeWeights (all 0)

A point moves as in the GLB (``|d| > MORPH_MOVE_TOLERANCE`` times the bounding-box diagonal).
Normals are the input's when it has them (a read_glb dict's ``normals``, else the assets' normals:
``vertex`` interpolation when every point has one normal, else ``faceVarying``, one per face corner;
corners without one get the computed normal), else computed (area-weighted, per point).

Matrices follow USD's row-vector convention in the file; :func:`read_usd` returns them in the
column-vector convention of :mod:`facebones.gltf_read` (translation in the last column). Key times
are written at ``timeCodesPerSecond`` (30) time codes; :func:`read_usd` returns seconds.
The points are the input's, unchanged; ``upAxis`` and ``metersPerUnit`` describe them (given,
or guessed from the rig: see :func:`write_usd`). Names that are not USD identifiers are made
valid; the originals are kept in ``customData`` (``facebones:…``) and returned by :func:`read_usd`.

With the input's UVs or materials (``assets``, see :func:`write_usd`) the Head mesh also has

      Head                primvars:st (texCoord2f[]): ``vertex`` interpolation when every point has one
                          UV (a glTF input), else ``faceVarying``, indexed (one value per split vertex,
                          ``primvars:st:indices`` per face corner); st = (u, 1 - v) of glTF's UVs;
                          primvars:st1 for a second UV set; material:binding (one material), or
        material_<m>      GeomSubset (familyName "materialBind") per material, bound to it
      Materials/<m>       Material → PreviewSurface (UsdPreviewSurface: diffuseColor, metallic,
                          roughness, opacity), with a texture: BaseColorTexture (UsdUVTexture,
                          file @./<stem>_<i>.png@ next to the USD file, scale = base colour factor,
                          sRGB) ← PrimvarReader (UsdPrimvarReader_float2, varname "st")
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .errors import FacebonesError
from .io import atomic_path
from .kinematics import parents_first, rest_offsets

__all__ = ["write_usd", "read_usd", "USD_EXTENSIONS", "TIME_CODES_PER_SECOND"]

USD_EXTENSIONS = (".usda", ".usdc", ".usd")
TIME_CODES_PER_SECOND = 30.0
_NAME_KEY = "facebones:name"
MISSING_USD = "USD files need usd-core, an optional extra: pip install 'facebones[usd]'"


def _pxr():
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt
    except ImportError:
        raise FacebonesError(MISSING_USD) from None
    return Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt


# ----------------------------------------------------------------------------- input


def _get(src, key, default=None):
    if isinstance(src, Mapping):
        return src.get(key, default)
    return getattr(src, key, default)


def _clips_as_dicts(clips, b: int, rest_local: np.ndarray) -> list[tuple[str, dict]]:
    """Clips (a list of :class:`facebones.export.Clip` or read_glb's name → dict) as
    ``(name, {times, joints, rotations, translations, scales})`` with every path filled."""
    if clips is None:
        return []
    items = list(clips.items()) if isinstance(clips, Mapping) else [(c.name, c) for c in clips]
    out = []
    for name, c in items:
        times = np.asarray(_get(c, "times"), dtype=np.float64)
        joints = np.asarray(_get(c, "joints"), dtype=np.int64)
        t, j = len(times), len(joints)
        if times.ndim != 1 or t < 1 or joints.ndim != 1 or j < 1:
            raise FacebonesError(f"clip {name!r}: needs key times (t,) and joint indices (j,)")
        if joints.min() < 0 or joints.max() >= b or len(set(joints.tolist())) != j:
            raise FacebonesError(f"clip {name!r}: joint indices must be unique and in 0..{b - 1}")
        if np.any(np.diff(times) <= 0):
            raise FacebonesError(f"clip {name!r}: key times must increase")
        rot = _get(c, "rotations")
        tr = _get(c, "translations")
        sc = _get(c, "scales")
        rot = np.tile([0.0, 0.0, 0.0, 1.0], (t, j, 1)) if rot is None else np.asarray(rot, np.float64)
        tr = np.broadcast_to(rest_local[joints], (t, j, 3)) if tr is None else np.asarray(tr, np.float64)
        sc = np.ones((t, j, 3)) if sc is None else np.asarray(sc, np.float64)
        for arr, w, what in ((rot, 4, "rotations"), (tr, 3, "translations"), (sc, 3, "scales")):
            if arr.shape != (t, j, w):
                raise FacebonesError(f"clip {name!r}: {what} must have shape {(t, j, w)}, got {arr.shape}")
        rot = rot / np.linalg.norm(rot, axis=2, keepdims=True)
        clip = {"times": times, "joints": joints, "rotations": rot, "translations": tr, "scales": sc}
        out.append((str(name), clip))
    return out


def _unique_identifiers(names: Sequence[str], Tf, taken=()) -> list[str]:
    seen: set[str] = set(taken)
    out = []
    for n in names:
        base = Tf.MakeValidIdentifier(str(n)) or "_"
        cand, k = base, 1
        while cand in seen:
            cand = f"{base}_{k}"
            k += 1
        seen.add(cand)
        out.append(cand)
    return out


_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _frame_info(rig) -> dict:
    """The head frame as a dict: a Rig's ``frame`` (R rows, info), else a GLB's
    ``extras["facebones"]["frame"]`` (``y_up``, ``z_forward``, ``units_guess``), else {}."""
    frame = _get(rig, "frame")
    if frame is not None and getattr(frame, "R", None) is not None:
        R = np.asarray(frame.R, dtype=np.float64)
        return {**getattr(frame, "info", {}), "y_up": R[1].tolist(), "z_forward": R[2].tolist()}
    extras = _get(rig, "extras") or {}
    fb = extras.get("facebones") if isinstance(extras, Mapping) else None
    fr = fb.get("frame") if isinstance(fb, Mapping) else None
    return dict(fr) if isinstance(fr, Mapping) else {}


def _guess_units(rig, V: np.ndarray) -> float:
    """metersPerUnit: the rig's own unit guess (face height 0.1–0.6 → m, 10–60 → cm, 100–600 → mm),
    else the same rule on the bounding box height; 0.01 (USD's fallback) when nothing fits."""
    guess = _frame_info(rig).get("units_guess")
    if guess is None:
        h = float(np.ptp(V, axis=0).max())
        for lo, hi, name in ((0.1, 0.6, "m"), (10, 60, "cm"), (100, 600, "mm")):
            if lo <= h <= hi:
                guess = name
    return _UNITS.get(guess, 0.01)


def _guess_up(rig, names: list, P: np.ndarray) -> str:
    """Stage up axis: "Z" when the head's up (the rig's frame, else neck → head) is closest to ±Z."""
    up = _frame_info(rig).get("y_up")
    if up is None and "neck" in names and "head" in names:
        up = P[names.index("head")] - P[names.index("neck")]
    up = None if up is None else np.asarray(up, dtype=np.float64)
    if up is None or up.shape != (3,) or not np.any(up):
        return "Y"
    return "Z" if np.argmax(np.abs(up)) == 2 else "Y"


def _mat_usd(M: np.ndarray, Gf):
    """A column-vector 4x4 (translation in the last column) as a row-vector Gf.Matrix4d."""
    return Gf.Matrix4d(*np.asarray(M, dtype=np.float64).T.reshape(-1).tolist())


def _mats_usd(Ms: np.ndarray, Vt):
    return Vt.Matrix4dArray.FromNumpy(np.ascontiguousarray(np.asarray(Ms, np.float64).transpose(0, 2, 1)))


# ----------------------------------------------------------------------------- surface (UVs, materials)

_WRAP = {33071: "clamp", 33648: "mirror", 10497: "repeat"}
_IMAGE_EXT = {"image/png": ".png", "image/jpeg": ".jpg", "image/webp": ".webp", "image/ktx2": ".ktx2"}


def _assets_from_glb(d: Mapping, parts: list, n: int):
    """A read_glb dict's UVs, materials and embedded images as MeshAssets on its own vertices;
    None when it has neither UVs nor a texture (a rig written without assets)."""
    from .io import Image, Material, MeshAssets

    uv0, uv1 = d.get("texcoord_0"), d.get("texcoord_1")
    mats, imgs = list(d.get("materials") or []), list(d.get("images") or [])
    pm = list(d.get("part_materials") or [])
    if uv0 is None and uv1 is None and not any(m.get("image") is not None for m in mats):
        return None
    images, image_of = [], {}
    for i, im in enumerate(imgs):
        if im.get("data") is not None:
            image_of[i] = len(images)
            images.append(
                Image(data=bytes(im["data"]), mime_type=im.get("mime_type") or "", name=im.get("name") or "")
            )
    made: dict[int, Material] = {}

    def material(mi):
        if mi is None or not 0 <= mi < len(mats):
            return None
        if mi not in made:
            m = mats[mi]
            made[mi] = Material(
                name=m.get("name") or "",
                base_color=tuple(float(c) for c in m.get("base_color", (1.0, 1.0, 1.0, 1.0))),
                image=image_of.get(m.get("image")),
                texcoord=int(m.get("texcoord") or 0),
                metallic=m.get("metallic"),
                roughness=m.get("roughness"),
                alpha_mode=m.get("alpha_mode"),
                double_sided=bool(m.get("double_sided")),
            )
        return made[mi]

    return MeshAssets(
        vertex=np.arange(n, dtype=np.int64),
        faces=tuple(np.asarray(F, dtype=np.int64).reshape(-1, 3) for _, F in parts),
        uv0=None if uv0 is None else np.asarray(uv0, dtype=np.float64),
        uv1=None if uv1 is None else np.asarray(uv1, dtype=np.float64),
        materials=tuple(material(pm[i] if i < len(pm) else None) for i in range(len(parts))),
        images=tuple(images),
    )


def _resolve_assets(rig, assets, parts: list, n: int):
    """The assets to write: given, else a Rig's ``mesh.assets``, else a GLB dict's (or None)."""
    if assets is None:
        assets = _get(_get(rig, "mesh"), "assets")
    if assets is None and isinstance(rig, Mapping):
        assets = _assets_from_glb(rig, parts, n)
    return assets


def _surface(assets, parts: list, n: int) -> dict | None:
    """The resolved assets checked against the parts like :func:`facebones.export.build_glb` does;
    None when there is nothing USD would show."""
    from .export import _check_assets

    kept = _check_assets(assets, parts, n)
    if kept is None or (
        assets.uv0 is None and assets.uv1 is None and all(m is None for m in assets.materials)
    ):  # no UVs and no materials: nothing to bind (colours stay out; normals are written by _normals)
        return None
    names = [str(p) for p, F in parts if np.asarray(F).size]
    return {"assets": assets, "kept": kept, "names": names}


def _write_surface(stage, mesh, surface: dict, path: Path, n: int) -> list[tuple[Path, bytes]]:
    """UV primvars, UsdPreviewSurface materials and their bindings; returns the texture files
    to write as (path, bytes)."""
    from pxr import Gf, Sdf, Tf, UsdGeom, UsdShade, Vt

    from .export import part_colour

    assets, kept, names = surface["assets"], surface["kept"], surface["names"]
    vmap = np.asarray(assets.vertex, dtype=np.int64)
    per_vertex = len(vmap) == n and np.array_equal(vmap, np.arange(n))  # no seams: one UV per point
    corners = np.concatenate([np.asarray(G, dtype=np.int64).reshape(-1) for G, _, _ in kept])
    pv_api = UsdGeom.PrimvarsAPI(mesh.GetPrim())
    for key, pv_name in (("uv0", "st"), ("uv1", "st1")):
        uv = getattr(assets, key)
        if uv is None:
            continue
        st = np.asarray(uv, dtype=np.float64).copy()
        st[:, 1] = 1.0 - st[:, 1]  # glTF's v runs down, USD's st up
        interp = UsdGeom.Tokens.vertex if per_vertex else UsdGeom.Tokens.faceVarying
        pv = pv_api.CreatePrimvar(pv_name, Sdf.ValueTypeNames.TexCoord2fArray, interp)
        pv.Set(Vt.Vec2fArray.FromNumpy(np.ascontiguousarray(st, dtype=np.float32)))
        if not per_vertex:
            pv.SetIndices(Vt.IntArray.FromNumpy(corners.astype(np.int32)))

    # one material per distinct input material; parts without one get their part colour
    groups: list[tuple[str, object, list[int]]] = []  # (name, material or part name, face indices)
    index_of: dict[int, int] = {}
    start = 0
    for pname, (G, mat, _) in zip(names, kept, strict=True):
        faces = list(range(start, start + len(G)))
        start += len(G)
        key = id(mat) if mat is not None else None
        if key is not None and key in index_of:
            groups[index_of[key]][2].extend(faces)
            continue
        if key is not None:
            index_of[key] = len(groups)
        groups.append(((mat.name if mat is not None and mat.name else pname), (mat, pname), faces))

    UsdGeom.Scope.Define(stage, "/Rig/Materials")
    ids = _unique_identifiers([g[0] for g in groups], Tf)
    files: dict[int, tuple[Path, bytes]] = {}
    bound = []
    for (gname, (mat, pname), faces), mid in zip(groups, ids, strict=True):
        m = UsdShade.Material.Define(stage, f"/Rig/Materials/{mid}")
        m.GetPrim().SetCustomDataByKey(_NAME_KEY, gname)
        surf = UsdShade.Shader.Define(stage, f"/Rig/Materials/{mid}/PreviewSurface")
        surf.CreateIdAttr("UsdPreviewSurface")
        colour, roughness = part_colour(pname)
        metallic = 0.0
        uv_key = "uv0"
        if mat is not None:
            if mat.base_color is not None:
                colour = tuple(float(c) for c in mat.base_color)
            elif mat.image is not None:
                colour = (1.0, 1.0, 1.0, 1.0)
            roughness = roughness if mat.roughness is None else float(mat.roughness)
            metallic = 0.0 if mat.metallic is None else float(mat.metallic)
            uv_key = "uv1" if mat.texcoord == 1 else "uv0"
        colour = tuple(min(max(c, 0.0), 1.0) for c in colour)
        alpha_mode = getattr(mat, "alpha_mode", None)
        surf.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
        surf.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(min(max(metallic, 0.0), 1.0))
        surf.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(min(max(roughness, 0.0), 1.0))
        diffuse = surf.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
        opacity = surf.CreateInput("opacity", Sdf.ValueTypeNames.Float)
        if alpha_mode == "MASK" and mat.alpha_cutoff is not None:
            surf.CreateInput("opacityThreshold", Sdf.ValueTypeNames.Float).Set(float(mat.alpha_cutoff))
        image = None if mat is None or getattr(assets, uv_key) is None else mat.image
        if image is not None:
            if image not in files:
                img = assets.images[image]
                ext = _IMAGE_EXT.get(img.mime_type, ".bin")
                files[image] = (path.parent / f"{path.stem}_{len(files)}{ext}", bytes(img.data))
            reader = UsdShade.Shader.Define(stage, f"/Rig/Materials/{mid}/PrimvarReader")
            reader.CreateIdAttr("UsdPrimvarReader_float2")
            reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st1" if uv_key == "uv1" else "st")
            reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
            tex = UsdShade.Shader.Define(stage, f"/Rig/Materials/{mid}/BaseColorTexture")
            tex.CreateIdAttr("UsdUVTexture")
            tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(f"./{files[image][0].name}"))
            tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
                reader.ConnectableAPI(), "result"
            )
            smp = mat.sampler or {}
            for axis in ("wrapS", "wrapT"):
                tex.CreateInput(axis, Sdf.ValueTypeNames.Token).Set(_WRAP.get(smp.get(axis), "repeat"))
            tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
            tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*colour))
            tex.CreateInput("fallback", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*colour))
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3)
            tex.CreateOutput("a", Sdf.ValueTypeNames.Float)
            diffuse.ConnectToSource(tex.ConnectableAPI(), "rgb")
            if alpha_mode in ("MASK", "BLEND"):
                opacity.ConnectToSource(tex.ConnectableAPI(), "a")
            else:
                opacity.Set(1.0)
        else:
            diffuse.Set(Gf.Vec3f(*colour[:3]))
            opacity.Set(colour[3] if alpha_mode in ("MASK", "BLEND") else 1.0)
        surf.CreateOutput("surface", Sdf.ValueTypeNames.Token)
        m.CreateSurfaceOutput().ConnectToSource(surf.ConnectableAPI(), "surface")
        bound.append((m, mid, faces))

    mesh_binding = UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim())
    if len(bound) == 1:
        mesh_binding.Bind(bound[0][0])
    else:
        for m, mid, faces in bound:
            sub = mesh_binding.CreateMaterialBindSubset(f"material_{mid}", Vt.IntArray(faces))
            UsdShade.MaterialBindingAPI.Apply(sub.GetPrim()).Bind(m)
        mesh_binding.SetMaterialBindSubsetsFamilyType(UsdGeom.Tokens.partition)
    return list(files.values())


# ----------------------------------------------------------------------------- normals, blend shapes

# Split copies of one point whose normals differ by less than this (unit vectors) count as one normal.
_SAME_NORMAL = 1e-6


def _normals(rig, assets, parts: list, V: np.ndarray, F_cat: np.ndarray) -> tuple[np.ndarray, str]:
    """The normals to write and their interpolation (``vertex``: (n, 3); ``faceVarying``: (3m, 3) in
    the order of ``F_cat``'s corners): a read_glb dict's, else the input's (``assets.normals``, rows of
    zeros filled with computed ones), else computed."""
    from .export import _check_assets, _unit32, vertex_normals

    given = _get(rig, "normals")
    if given is not None:
        return np.asarray(given, dtype=np.float32), "vertex"
    computed = vertex_normals(V, F_cat)
    n = len(V)
    if (
        assets is None
        or getattr(assets, "normals", None) is None
        or not getattr(assets, "has_surface", False)
    ):
        return computed, "vertex"
    kept = _check_assets(assets, parts, n)
    vmap = np.asarray(assets.vertex, dtype=np.int64)
    N = np.asarray(assets.normals, dtype=np.float64)
    ok = np.linalg.norm(N, axis=1) > 1e-6
    split = computed[vmap].copy()
    split[ok] = _unit32(N[ok])
    first = np.unique(vmap, return_index=True)[1]  # every point has a split copy
    per_point = computed.copy()
    per_point[vmap[first]] = split[first]
    if np.all(np.abs(split - per_point[vmap]) <= _SAME_NORMAL):
        return per_point, "vertex"
    corners = np.concatenate([np.asarray(G, dtype=np.int64).reshape(-1) for G, _, _ in kept])
    return np.ascontiguousarray(split[corners]), "faceVarying"


def _morph_list(rig, morphs, V: np.ndarray) -> list:
    """Checked morph targets on the points (:func:`facebones.export.check_morphs`): given, else the
    rig's own ``morphs`` (a read_glb dict's are in input order: mapped through its vertex_map)."""
    from .export import check_morphs

    if morphs is None:
        morphs = _get(rig, "morphs") or ()
        vmap = _get(rig, "vertex_map") if isinstance(rig, Mapping) else None
        if vmap is not None and len(vmap) == len(V):
            vmap = np.asarray(vmap, dtype=np.int64)
            morphs = [(name, np.asarray(D)[vmap]) for name, D in morphs]
    return check_morphs(morphs, V)


def _write_blend_shapes(stage, mesh, binding, targets: list, Tf, Vt, UsdSkel) -> list[str]:
    """BlendShape prims under the mesh and the mesh's skel:blendShapes / skel:blendShapeTargets;
    returns the tokens (for the animations' ``blendShapes``)."""
    from .export import MORPH_SPARSE_SHARE

    n = len(mesh.GetPointsAttr().Get())
    taken = {c.GetName() for c in mesh.GetPrim().GetChildren()}
    tokens = _unique_identifiers([name for name, _, _ in targets], Tf, taken)
    paths = []
    for (name, D, moves), tok in zip(targets, tokens, strict=True):
        shape = UsdSkel.BlendShape.Define(stage, mesh.GetPath().AppendChild(tok))
        shape.GetPrim().SetCustomDataByKey(_NAME_KEY, name)
        idx = np.flatnonzero(moves)
        if idx.size <= MORPH_SPARSE_SHARE * n:
            shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(D[idx], dtype=np.float32)))
            shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(idx.astype(np.int32)))
        else:
            shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(D, dtype=np.float32)))
        paths.append(shape.GetPath())
    binding.CreateBlendShapesAttr(Vt.TokenArray(tokens))
    binding.CreateBlendShapeTargetsRel().SetTargets(paths)
    return tokens


# ----------------------------------------------------------------------------- writing


def write_usd(
    rig,
    path,
    clips=None,
    *,
    up_axis: str | None = None,
    meters_per_unit: float | None = None,
    bind_clip: str | None = None,
    assets=None,
    morphs=None,
    limits=None,
) -> Path:
    """Write a UsdSkel rig.

    Parameters
    ----------
    rig : facebones.pipeline.Rig or dict
        Anything with ``V``, ``parts``, ``joint_names``, ``joint_parents``, ``joint_positions``,
        ``joints`` and ``weights`` (a :class:`~facebones.pipeline.Rig`, or the dict of
        :func:`facebones.gltf_read.read_glb`, whose ``inverse_bind_matrices``,
        ``rest_local_translations``, ``normals`` and ``clips`` are used when present).
    path : str or path-like
        Output ``.usda`` (text), ``.usdc`` or ``.usd`` (binary). Written atomically: a temporary
        file with the same extension in the same folder, then :func:`os.replace`.
    clips : list of facebones.export.Clip or dict, optional
        Animation clips (e.g. :func:`facebones.expressions.build_clips`); default: ``rig["clips"]``
        for a dict, none for a Rig.
    up_axis : {"Y", "Z"}, optional
        Stage ``upAxis`` (the points are never changed); default: the axis closest to the head's
        up direction (the rig's frame, else neck → head), "Y" unless that is ±Z.
    meters_per_unit : float, optional
        Stage ``metersPerUnit``; default: the rig's unit guess (m, cm, mm from the head height),
        0.01 (USD's own fallback) when the size fits none.
    bind_clip : str, optional
        The clip bound as the skeleton's ``skel:animationSource``; default ``showcase`` if
        present, else the first clip.
    assets : facebones.io.MeshAssets, optional
        UVs, materials and textures of the input (default: ``rig.mesh.assets`` of a
        :class:`facebones.api.Rig`; for a :func:`~facebones.gltf_read.read_glb` dict, its
        ``texcoord_0`` / ``materials`` / ``images`` when it has UVs or a texture). With UVs the mesh
        gets ``primvars:st`` (see the module docstring), and every part a bound ``UsdPreviewSurface``
        material; base-colour textures are written next to ``path`` as ``<stem>_<i>.<ext>``
        (atomically, before the stage; removed again if the stage cannot be written). Without
        assets the file is exactly what it was before assets existed. When the assets carry the
        input's normals, the mesh's normals are those (see the module docstring), not computed ones.
    morphs : sequence of (str, numpy.ndarray of shape (n, 3)), optional
        Morph targets (unique non-empty names, the displacement of every point, as
        :func:`facebones.export.build_glb` takes them), written as UsdSkel BlendShapes (see the
        module docstring). Default: the rig's own ``morphs`` if it has any (a read_glb dict's,
        through its ``vertex_map``); ``()`` writes none.
    limits : dict, optional
        Joint limits ``{joint name: entry}`` (:mod:`facebones.limits`; default: the rig's own
        ``limits`` when it has them, a read_glb dict's too): written as custom attributes on the
        Skeleton prim, one element per joint in the Skeleton's joint order
        (:data:`facebones.limits.USD_ATTRS`: ``bool[] facebones:limits:hasRotation``,
        ``double3[] facebones:limits:rotationMin`` / ``rotationMax`` (Euler XYZ, radians, the joint's
        local frame), ``double[] facebones:limits:rotationCone`` (-1: none),
        ``bool[] facebones:limits:hasTranslation``, ``double3[] facebones:limits:translationMin`` /
        ``translationMax`` (the joint's local translation)). None given and none on the rig: the
        file is what it was before limits existed.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt = _pxr()
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in USD_EXTENSIONS:
        raise FacebonesError(f"{path}: a USD output must end in {', '.join(USD_EXTENSIONS)}")
    if up_axis not in (None, "Y", "Z"):
        raise FacebonesError(f"up_axis must be 'Y' or 'Z', got {up_axis!r}")
    if meters_per_unit is not None and not (np.isfinite(meters_per_unit) and meters_per_unit > 0):
        raise FacebonesError(f"meters_per_unit must be a positive number, got {meters_per_unit!r}")

    V = np.asarray(_get(rig, "V"), dtype=np.float32)
    parts = list(_get(rig, "parts") or [])
    names = [str(n) for n in _get(rig, "joint_names")]
    parents = np.asarray(_get(rig, "joint_parents"), dtype=np.int64)
    P = np.asarray(_get(rig, "joint_positions"), dtype=np.float64)
    J = np.asarray(_get(rig, "joints"), dtype=np.int64)
    W = np.asarray(_get(rig, "weights"), dtype=np.float32)
    n, b = len(V), len(names)
    if V.ndim != 2 or V.shape[1] != 3 or n == 0:
        raise FacebonesError(f"V must have shape (n, 3) with n > 0, got {V.shape}")
    if not np.all(np.isfinite(V)):
        raise FacebonesError("V contains NaN or infinity")
    if b == 0 or parents.shape != (b,) or P.shape != (b, 3):
        raise FacebonesError(f"joint_parents (b,) and joint_positions (b, 3) must match {b} joint names")
    if np.any((parents < -1) | (parents >= b)):
        raise FacebonesError("joint_parents must be -1 or a joint index")
    if J.ndim != 2 or J.shape[0] != n or W.shape != J.shape:
        raise FacebonesError(f"joints and weights must both have shape ({n}, k), got {J.shape} and {W.shape}")
    if J.size and (J.min() < 0 or J.max() >= b):
        raise FacebonesError(f"joint indices must be in 0..{b - 1}")
    k = J.shape[1]
    if k < 4:  # UsdSkel has no fixed width, but keep 4 (glTF's) so every consumer agrees
        J = np.concatenate([J, np.zeros((n, 4 - k), np.int64)], axis=1)
        W = np.concatenate([W, np.zeros((n, 4 - k), np.float32)], axis=1)
        k = 4
    F_all, counts, subsets = [], [], []
    start = 0
    for pname, F in parts:
        F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
        if F.size and (F.min() < 0 or F.max() >= n):
            raise FacebonesError(f"part {pname!r}: face indices out of range 0..{n - 1}")
        if len(F) == 0:
            continue
        F_all.append(F)
        subsets.append((str(pname), np.arange(start, start + len(F))))
        start += len(F)
    if not F_all:
        raise FacebonesError("the rig has no faces")
    F_cat = np.concatenate(F_all)
    counts = np.full(len(F_cat), 3, dtype=np.int32)

    # skeleton transforms (column-vector convention here, converted when written)
    ibm = _get(rig, "inverse_bind_matrices")
    if ibm is not None:
        bind = np.linalg.inv(np.asarray(ibm, dtype=np.float64))
    else:
        bind = np.tile(np.eye(4), (b, 1, 1))
        bind[:, :3, 3] = P
    rest_t = _get(rig, "rest_local_translations")
    rest_t = rest_offsets(P, parents) if rest_t is None else np.asarray(rest_t, dtype=np.float64)
    rest = np.tile(np.eye(4), (b, 1, 1))
    rest[:, :3, 3] = rest_t

    order = parents_first(parents)  # UsdSkel needs parents before children
    reordered = not np.array_equal(order, np.arange(b))
    ids = _unique_identifiers(names, Tf)
    paths: list[str] = [""] * b
    for i in order:
        paths[i] = ids[i] if parents[i] < 0 else f"{paths[parents[i]]}/{ids[i]}"

    clip_list = _clips_as_dicts(_get(rig, "clips") if clips is None else clips, b, rest_t)
    if bind_clip is not None and bind_clip not in [c for c, _ in clip_list]:
        raise FacebonesError(f"bind_clip {bind_clip!r} is not one of the clips")

    assets = _resolve_assets(rig, assets, parts, n)
    normals, normals_interp = _normals(rig, assets, parts, V, F_cat)
    surface = _surface(assets, parts, n)
    targets = _morph_list(rig, morphs, V)

    # --- the stage
    stage = Usd.Stage.CreateInMemory(f"rig{ext}")
    up_axis = up_axis or _guess_up(rig, names, P)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis == "Y" else UsdGeom.Tokens.z)
    mpu = float(meters_per_unit) if meters_per_unit is not None else _guess_units(rig, V)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    stage.SetTimeCodesPerSecond(TIME_CODES_PER_SECOND)
    stage.SetFramesPerSecond(TIME_CODES_PER_SECOND)
    root = UsdSkel.Root.Define(stage, "/Rig")
    stage.SetDefaultPrim(root.GetPrim())
    from . import __version__

    root.GetPrim().SetCustomDataByKey("facebones:version", __version__)
    stage.GetRootLayer().documentation = "facebones rig (UsdSkel)"

    skel = UsdSkel.Skeleton.Define(stage, "/Rig/Skeleton")
    skel.CreateJointsAttr(Vt.TokenArray([paths[i] for i in order]))
    skel.CreateJointNamesAttr(Vt.TokenArray([ids[i] for i in order]))
    skel.CreateBindTransformsAttr(_mats_usd(bind[order], Vt))
    skel.CreateRestTransformsAttr(_mats_usd(rest[order], Vt))
    skel.GetPrim().SetCustomDataByKey("facebones:jointNames", Vt.StringArray([names[i] for i in order]))
    if limits is None:
        limits = _get(rig, "limits")
    if limits:  # joint limits (issue 13) as custom attributes, in the Skeleton's joint order
        from .limits import USD_ATTRS, usd_arrays

        arrays = usd_arrays(limits, [names[i] for i in order])
        for key in USD_ATTRS:
            a = arrays[key]
            if a.dtype == bool:
                attr = skel.GetPrim().CreateAttribute(key, Sdf.ValueTypeNames.BoolArray, custom=True)
                attr.Set(Vt.BoolArray([bool(x) for x in a]))
            elif a.ndim == 1:
                attr = skel.GetPrim().CreateAttribute(key, Sdf.ValueTypeNames.DoubleArray, custom=True)
                attr.Set(Vt.DoubleArray([float(x) for x in a]))
            else:
                attr = skel.GetPrim().CreateAttribute(key, Sdf.ValueTypeNames.Double3Array, custom=True)
                attr.Set(Vt.Vec3dArray([Gf.Vec3d(*map(float, r)) for r in a]))
    UsdSkel.BindingAPI.Apply(root.GetPrim()).CreateSkeletonRel().SetTargets([skel.GetPath()])

    mesh = UsdGeom.Mesh.Define(stage, "/Rig/Head")
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(V)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(counts))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(F_cat.reshape(-1).astype(np.int32)))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(normals)))
    mesh.SetNormalsInterpolation(
        UsdGeom.Tokens.vertex if normals_interp == "vertex" else UsdGeom.Tokens.faceVarying
    )
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*V.min(0).tolist()), Gf.Vec3f(*V.max(0).tolist())]))
    for (pname, faces), sid in zip(subsets, _unique_identifiers([s for s, _ in subsets], Tf), strict=True):
        sub = UsdGeom.Subset.CreateGeomSubset(
            mesh, sid, UsdGeom.Tokens.face, Vt.IntArray.FromNumpy(faces.astype(np.int32)), "part"
        )
        sub.GetPrim().SetCustomDataByKey(_NAME_KEY, pname)
    UsdGeom.Subset.SetFamilyType(mesh, "part", UsdGeom.Tokens.partition)

    binding = UsdSkel.BindingAPI.Apply(mesh.GetPrim())
    binding.CreateSkeletonRel().SetTargets([skel.GetPath()])
    binding.CreateGeomBindTransformAttr(Gf.Matrix4d(1.0))
    if reordered:  # the influences index the input order; tell UsdSkel which joints that is
        binding.CreateJointsAttr(Vt.TokenArray(paths))
    ji = binding.CreateJointIndicesPrimvar(False, k)
    ji.Set(Vt.IntArray.FromNumpy(J.reshape(-1).astype(np.int32)))
    jw = binding.CreateJointWeightsPrimvar(False, k)
    jw.Set(Vt.FloatArray.FromNumpy(W.reshape(-1)))
    textures = _write_surface(stage, mesh, surface, path, n) if surface is not None else []
    shape_tokens = _write_blend_shapes(stage, mesh, binding, targets, Tf, Vt, UsdSkel) if targets else []

    if clip_list:
        UsdGeom.Scope.Define(stage, "/Rig/Animations")
        anim_ids = _unique_identifiers([c for c, _ in clip_list], Tf)
        bound = bind_clip or ("showcase" if "showcase" in [c for c, _ in clip_list] else clip_list[0][0])
        for (cname, c), aid in zip(clip_list, anim_ids, strict=True):
            anim = UsdSkel.Animation.Define(stage, f"/Rig/Animations/{aid}")
            anim.GetPrim().SetCustomDataByKey(_NAME_KEY, cname)
            anim.CreateJointsAttr(Vt.TokenArray([paths[j] for j in c["joints"]]))
            ta, ra, sa = anim.CreateTranslationsAttr(), anim.CreateRotationsAttr(), anim.CreateScalesAttr()
            for ti, t in enumerate(c["times"]):
                code = Usd.TimeCode(float(t) * TIME_CODES_PER_SECOND)
                quats = [
                    Gf.Quatf(float(w), float(x), float(y), float(z)) for x, y, z, w in c["rotations"][ti]
                ]
                ta.Set(Vt.Vec3fArray.FromNumpy(c["translations"][ti].astype(np.float32)), code)
                ra.Set(Vt.QuatfArray(quats), code)
                sa.Set(Vt.Vec3hArray([Gf.Vec3h(*s) for s in c["scales"][ti].tolist()]), code)
            if shape_tokens:  # the clips move bones only: every blend shape stays at weight 0
                anim.CreateBlendShapesAttr(Vt.TokenArray(shape_tokens))
                anim.CreateBlendShapeWeightsAttr(Vt.FloatArray(len(shape_tokens)))
            if cname == bound:
                skel_binding = UsdSkel.BindingAPI.Apply(skel.GetPrim())
                skel_binding.CreateAnimationSourceRel().SetTargets([anim.GetPath()])
                stage.SetStartTimeCode(float(c["times"][0]) * TIME_CODES_PER_SECOND)
                stage.SetEndTimeCode(float(c["times"][-1]) * TIME_CODES_PER_SECOND)
        root.GetPrim().SetCustomDataByKey("facebones:clips", Vt.StringArray([c for c, _ in clip_list]))

    try:
        for file, data in textures:  # the texture files first: the stage names them
            with atomic_path(file) as tmp:
                Path(tmp).write_bytes(data)
        _export_atomic(stage, path)
    except BaseException:
        for file, _ in textures:
            file.unlink(missing_ok=True)
        raise
    return path


def _export_atomic(stage, path: Path) -> None:
    # the temporary file keeps the extension: USD picks the file format by it
    with atomic_path(path, suffix=path.suffix) as tmp:
        if not stage.GetRootLayer().Export(tmp):
            raise FacebonesError(f"{path}: USD could not write the file")


# ----------------------------------------------------------------------------- reading


def _rows_to_cols(arr) -> np.ndarray:
    return np.asarray(arr, dtype=np.float64).reshape(-1, 4, 4).transpose(0, 2, 1).copy()


def read_usd(path) -> dict:
    """Read a rig written by :func:`write_usd` (or any stage with one skinned mesh).

    Returns
    -------
    dict
        ``joint_paths`` list of str; ``joint_names`` (original names, else the paths' leaf names);
        ``joint_parents`` (b,) int64; ``bind_transforms`` / ``rest_transforms`` (b, 4, 4) float64
        (column-vector convention); ``joint_positions`` (b, 3) bind translations; ``V`` (n, 3)
        float32 points; ``normals`` (n, 3) (``vertex`` interpolation) or (3m, 3) (``faceVarying``: per face
        corner, in the order of ``parts``' triangles) or None, and ``normals_interpolation``;
        ``parts`` list of ``(name, F (m, 3) int64)``;
        ``joints`` (n, k) int64 (skeleton joint order) and ``weights`` (n, k) float32;
        ``clips`` name → {times (s), joints, rotations (t, j, 4) xyzw, translations, scales};
        ``bound_clip``; ``up_axis``; ``meters_per_unit``; ``mesh_path``; ``skeleton_path``;
        ``uv`` (3m, 2) float32 ``primvars:st`` per face corner (in the order of ``parts``' triangles,
        glTF's convention: v runs down, as :func:`~facebones.gltf_read.read_glb`'s ``texcoord_0``)
        or None, and its ``uv_interpolation``; ``materials`` list of dicts (``name``, ``path``,
        ``base_color`` (4,), ``metallic``, ``roughness``, ``texture`` the resolved image file or
        None, ``faces`` the face indices bound to it), empty when no material is bound; ``morphs`` list
        of ``(name, D (n, 3) float32)``, the mesh's blend shapes (``skel:blendShapeTargets``, in
        ``skel:blendShapes`` order) as displacements of every point (zero where ``pointIndices`` leave
        a point out), named by their original names (``customData``, else the token); ``[]`` without.
    """
    Gf, Sdf, Tf, Usd, UsdGeom, UsdSkel, Vt = _pxr()
    path = Path(path)
    if not path.is_file():
        raise FacebonesError(f"{path}: no such file")
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise FacebonesError(f"{path}: not a USD stage")
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh) and p.HasAPI(UsdSkel.BindingAPI)]
    if len(meshes) != 1:
        raise FacebonesError(f"{path}: expected one skinned mesh, found {len(meshes)}")
    mprim = meshes[0]
    mesh = UsdGeom.Mesh(mprim)
    binding = UsdSkel.BindingAPI(mprim)
    skel = binding.GetInheritedSkeleton()
    if not skel:
        raise FacebonesError(f"{path}: the mesh is bound to no skeleton")
    joints_tok = list(skel.GetJointsAttr().Get() or [])
    b = len(joints_tok)
    topo = UsdSkel.Topology(Vt.TokenArray(joints_tok))
    ok, why = topo.Validate()
    if not ok:
        raise FacebonesError(f"{path}: invalid skeleton ({why})")
    parents = np.asarray(topo.GetParentIndices(), dtype=np.int64)
    orig = skel.GetPrim().GetCustomDataByKey("facebones:jointNames")
    names = list(orig) if orig is not None and len(orig) == b else [str(Sdf.Path(j).name) for j in joints_tok]
    bind = _rows_to_cols(skel.GetBindTransformsAttr().Get())
    rest = _rows_to_cols(skel.GetRestTransformsAttr().Get())
    from .limits import USD_ATTRS, from_usd_arrays

    lim_attrs = {k: skel.GetPrim().GetAttribute(k) for k in USD_ATTRS}
    limits = None
    if all(a and a.HasAuthoredValue() for a in lim_attrs.values()):
        limits = from_usd_arrays({k: np.asarray(a.Get()) for k, a in lim_attrs.items()}, names)

    V = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float32).reshape(-1, 3)
    nrm = mesh.GetNormalsAttr().Get()
    normals = None if nrm is None else np.asarray(nrm, dtype=np.float32).reshape(-1, 3)
    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(), dtype=np.int64)
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64)
    if counts.size and np.any(counts != 3):
        raise FacebonesError(f"{path}: only triangle meshes are read")
    F = idx.reshape(-1, 3)
    subsets = UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, "part")
    if subsets:
        parts = []
        for s in subsets:
            pname = s.GetPrim().GetCustomDataByKey(_NAME_KEY) or s.GetPrim().GetName()
            parts.append((str(pname), F[np.asarray(s.GetIndicesAttr().Get(), dtype=np.int64)]))
    else:
        parts = [(mprim.GetName(), F)]

    normals_interp = None if normals is None else str(mesh.GetNormalsInterpolation())
    uv, uv_interp = _read_st(mesh, idx, UsdGeom)
    morphs = _read_blend_shapes(stage, binding, len(V), UsdSkel)
    materials = _read_materials(mesh, len(F))

    ji = binding.GetJointIndicesPrimvar()
    jw = binding.GetJointWeightsPrimvar()
    k = ji.GetElementSize()
    J = np.asarray(ji.Get(), dtype=np.int64).reshape(-1, k)
    Wt = np.asarray(jw.Get(), dtype=np.float32).reshape(-1, k)
    mesh_joints = binding.GetJointsAttr().Get()
    if mesh_joints:  # the influences index the mesh's own joint order
        where = {str(t): i for i, t in enumerate(joints_tok)}
        remap = np.asarray([where[str(t)] for t in mesh_joints], dtype=np.int64)
        J = remap[J]

    clips: dict[str, dict] = {}
    tcps = stage.GetTimeCodesPerSecond()
    for prim in stage.Traverse():
        if not prim.IsA(UsdSkel.Animation):
            continue
        anim = UsdSkel.Animation(prim)
        cname = str(prim.GetCustomDataByKey(_NAME_KEY) or prim.GetName())
        where = {str(t): i for i, t in enumerate(joints_tok)}
        cj = np.asarray([where[str(t)] for t in anim.GetJointsAttr().Get()], dtype=np.int64)
        codes = sorted(
            set(anim.GetTranslationsAttr().GetTimeSamples())
            | set(anim.GetRotationsAttr().GetTimeSamples())
            | set(anim.GetScalesAttr().GetTimeSamples())
        )
        tr, rot, sc = [], [], []
        for c in codes:
            tr.append(np.asarray(anim.GetTranslationsAttr().Get(c), dtype=np.float64).reshape(-1, 3))
            qs = anim.GetRotationsAttr().Get(c)
            rot.append(np.asarray([[*q.GetImaginary(), q.GetReal()] for q in qs], dtype=np.float64))
            sc.append(np.asarray(anim.GetScalesAttr().Get(c), dtype=np.float64).reshape(-1, 3))
        clips[cname] = {
            "times": np.asarray(codes, dtype=np.float64) / tcps,
            "joints": cj,
            "rotations": np.stack(rot) if rot else None,
            "translations": np.stack(tr) if tr else None,
            "scales": np.stack(sc) if sc else None,
        }
    src = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel().GetTargets()
    bound = None
    if src:
        p = stage.GetPrimAtPath(src[0])
        bound = str(p.GetCustomDataByKey(_NAME_KEY) or p.GetName()) if p else None
    mpu = (
        UsdGeom.GetStageMetersPerUnit(stage)
        if stage.HasAuthoredMetadata(UsdGeom.Tokens.metersPerUnit)
        else None
    )
    return {
        "joint_paths": [str(j) for j in joints_tok],
        "joint_names": names,
        "joint_parents": parents,
        "bind_transforms": bind,
        "rest_transforms": rest,
        "joint_positions": bind[:, :3, 3].copy(),
        "V": V,
        "normals": normals,
        "normals_interpolation": normals_interp,
        "parts": parts,
        "joints": J,
        "weights": Wt,
        "clips": clips,
        "bound_clip": bound,
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": mpu,
        "uv": uv,
        "uv_interpolation": uv_interp,
        "materials": materials,
        "morphs": morphs,
        "mesh_path": str(mprim.GetPath()),
        "skeleton_path": str(skel.GetPath()),
        "limits": limits,
    }


def _read_blend_shapes(stage, binding, n: int, UsdSkel) -> list[tuple[str, np.ndarray]]:
    tokens = list(binding.GetBlendShapesAttr().Get() or [])
    targets = list(binding.GetBlendShapeTargetsRel().GetTargets())
    if len(tokens) != len(targets):
        raise FacebonesError(
            f"{binding.GetPrim().GetPath()}: {len(tokens)} skel:blendShapes but {len(targets)} targets"
        )
    out = []
    for tok, target in zip(tokens, targets, strict=True):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        if not shape:
            raise FacebonesError(f"{target}: skel:blendShapeTargets names no BlendShape")
        offsets = np.asarray(shape.GetOffsetsAttr().Get() or [], dtype=np.float32).reshape(-1, 3)
        indices = shape.GetPointIndicesAttr().Get()
        D = np.zeros((n, 3), dtype=np.float32)
        if indices is not None:
            ok, why = shape.ValidatePointIndices(indices, n)
            if not ok or len(indices) != len(offsets):
                raise FacebonesError(f"{target}: bad pointIndices ({why or 'not one per offset'})")
            D[np.asarray(indices, dtype=np.int64)] = offsets
        elif len(offsets) == n:
            D[:] = offsets
        else:
            raise FacebonesError(f"{target}: {len(offsets)} offsets for {n} points and no pointIndices")
        out.append((str(shape.GetPrim().GetCustomDataByKey(_NAME_KEY) or tok), D))
    return out


def _read_st(mesh, idx: np.ndarray, UsdGeom) -> tuple[np.ndarray | None, str | None]:
    pv = UsdGeom.PrimvarsAPI(mesh.GetPrim()).GetPrimvar("st")
    if not pv or not pv.HasValue():
        return None, None
    st = np.asarray(pv.ComputeFlattened(), dtype=np.float32).reshape(-1, 2)
    interp = str(pv.GetInterpolation())
    if interp in ("vertex", "varying"):
        st = st[idx]
    elif interp != "faceVarying" or len(st) != len(idx):
        return None, interp
    st = st.copy()
    st[:, 1] = 1.0 - st[:, 1]
    return st, interp


def _read_materials(mesh, m: int) -> list[dict]:
    from pxr import UsdShade

    api = UsdShade.MaterialBindingAPI(mesh.GetPrim())
    targets = [
        (sub.GetPrim(), np.asarray(sub.GetIndicesAttr().Get(), dtype=np.int64))
        for sub in api.GetMaterialBindSubsets()
    ]
    if not targets:
        targets = [(mesh.GetPrim(), np.arange(m, dtype=np.int64))]
    out = []
    for prim, faces in targets:
        mat = UsdShade.MaterialBindingAPI(prim).GetDirectBinding().GetMaterial()
        if not mat:
            continue
        name = mat.GetPrim().GetCustomDataByKey(_NAME_KEY) or mat.GetPrim().GetName()
        d = {"name": str(name), "path": str(mat.GetPath()), "base_color": None, "metallic": None}
        d.update(roughness=None, texture=None, faces=faces)
        shader = mat.ComputeSurfaceSource()[0]
        if shader:
            for key in ("metallic", "roughness"):
                inp = shader.GetInput(key)
                d[key] = None if not inp or inp.Get() is None else float(inp.Get())
            diffuse, opacity = shader.GetInput("diffuseColor"), shader.GetInput("opacity")
            alpha = 1.0 if not opacity or opacity.Get() is None else float(opacity.Get())
            src = diffuse.GetConnectedSources()[0] if diffuse else []
            if src:
                tex = UsdShade.Shader(src[0].source.GetPrim())
                file = tex.GetInput("file")
                asset = file.Get() if file else None
                if asset is not None:
                    d["texture"] = asset.resolvedPath or asset.path
                scale = tex.GetInput("scale")
                value = scale.Get() if scale else None
                d["base_color"] = np.asarray((1, 1, 1, 1) if value is None else value, dtype=np.float64)
            elif diffuse and diffuse.Get() is not None:
                d["base_color"] = np.asarray([*diffuse.Get(), alpha], dtype=np.float64)
        out.append(d)
    return out
