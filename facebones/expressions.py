"""Stage 6: facial expressions and animation clips from FACS action units, on any rig.

The one pose function (:func:`pose`: action units, emotions and ARKit weights composed, then
clamped to the rig's limits) and the clips built from it. The units' fields live in
:mod:`facebones.units`; an emotion is a weighted sum of AUs (EMFACS recipes, ``data/emfacs.json``).
Nothing here reads example shapes of the head.
"""

from __future__ import annotations

import numpy as np

from .errors import FacebonesError
from .export import Clip
from .units import (  # noqa: F401  (JAW_DROP_DEG … pose_displacement: the units' names, also from here)
    AU_FIELDS,
    AUS,
    CLIP_TIMES,
    EMOTIONS,
    JAW_DROP_DEG,
    LIPS_PART_DEG,
    face_anchors,
    load_recipes,
    pose_arrays,
    pose_displacement,
)

#: An action unit's total intensity after composition: a unit cannot be more than fully on.
MAX_INTENSITY = 1.0


def pose(
    rig,
    aus: dict | None = None,
    arkit: dict | None = None,
    emotions: dict | None = None,
    visemes: dict | None = None,
):
    """The one pose function: local joint rotations (b, 4) xyzw and translations (b, 3) for a mix of
    controls (what clips, sliders and ``Rig.pose`` use).

    Composition rules:

    1. Emotions expand into action units through their EMFACS recipes (``data/emfacs.json``):
       emotion weight × recipe intensity, added to ``aus``. Each unit's total is clipped to
       [0, ``MAX_INTENSITY``].
    2. The AU pose (:func:`pose_arrays`: the AU fields fitted to the facial bones, the jaw drop, the
       lid bones), the ARKit pose and the viseme pose (:meth:`facebones.arkit.ArkitPoses.compose`)
       add per joint in the joint's local space: rotation vectors add (the result is turned back
       into a unit quaternion) and translation offsets from the rest add.
    3. AU25 (lips part) and AU26 (jaw drop) both lower the mandible: the jaw takes the larger of
       their openings (:func:`au_offsets`), not their sum.
       Antagonists (AU12 lip corner puller against AU15 depressor, AU5 lid raiser against AU45 blink)
       are not resolved by a priority: their fields add linearly, so equal intensities cancel along
       the directions they oppose and keep what they share (AU12 + AU15: the corner goes back and
       out, neither up nor down).
    4. Each unit's total is capped at its reach (:func:`facebones.limits.unit_reach`: the share of
       its motion that folds no skin outside the fold zones; 1 on most heads), before composing.
    5. Limits last (:mod:`facebones.limits`): the composed pose is clamped per joint to the rig's
       limits (:func:`facebones.limits.clamp`: Euler angles and translation components clipped to
       their boxes). Antagonists are composed by rule 3 first, so AU12 + AU15 is clamped only where
       their sum leaves the box; two synergists (AU12 + AU20 on the corners) add, and the sum is
       clamped to the furthest single control's reach plus the margin; the blink plus AU7 stops at
       the closed margin instead of turning the lids through each other. Then a pose that still
       turns skin over outside the fold zones comes back toward rest until none turns
       (:func:`facebones.limits.unfold`).

    Parameters
    ----------
    rig : Rig
    aus : dict, optional
        ``{"12": 0.8, ...}`` (keys ``"12"``, ``12`` or ``"AU12"``), intensities in [0, 1].
    arkit : dict, optional
        ``{"jawOpen": 0.3, ...}``; needs the rig's ARKit poses (``rig(..., arkit=True)``).
    emotions : dict, optional
        ``{"happiness": 1.0, ...}``.
    visemes : dict, optional
        ``{"viseme_aa": 0.7, ...}`` (:data:`facebones.visemes.VISEMES`); needs the rig's viseme
        poses (``rig(..., visemes=True)``).

    Returns
    -------
    rotations : (b, 4) float
    translations : (b, 3) float
        Absolute local translations, as glTF nodes store them.

    Raises
    ------
    FacebonesError
        An unknown name, an intensity outside [0, 1], or ARKit (viseme) weights on a rig without
        ARKit (viseme) poses.
    """
    from scipy.spatial.transform import Rotation

    total = {k: _unit(w, f"aus[{k!r}]") for k, w in _au_keys(aus or {}).items()}
    recipes = load_recipes()["emotions"]
    for e, w in (emotions or {}).items():
        if e not in recipes:
            raise FacebonesError(f"pose: unknown emotion {e!r}; allowed: {', '.join(EMOTIONS)}")
        w = _unit(w, f"emotions[{e!r}]")
        for au, i in recipes[e]["aus"].items():
            total[au] = total.get(au, 0.0) + w * float(i)
    # in AUS order, whatever order the controls came in: the sums of the AU fields do not depend on it
    total = {k: min(max(total[k], 0.0), MAX_INTENSITY) for k in AUS if total.get(k, 0.0) > 0}
    from .limits import clamp, rig_limits, unfold, unit_reach

    reach = unit_reach(rig) if total else {}
    total = {k: min(v, reach.get(k, MAX_INTENSITY)) for k, v in total.items()}
    rot, tr = pose_arrays(rig, total)
    # --- limits (facebones.limits, issue 13): every pose, whatever the mix, is clamped to the rig's
    # joint limits (jaw 0-30° about the hinge, lids never past the closed margin, facial bones inside
    # the boxes of the single controls' extents), after rules 1-3 have composed it.
    from .arkit import ARKIT_NAMES
    from .visemes import VISEMES

    mixes = (
        (arkit, "arkit", ARKIT_NAMES, "ARKit", "arkit=True (facebones rig --arkit)"),
        (visemes, "visemes", VISEMES, "viseme", "visemes=True (facebones rig --visemes)"),
    )
    rv = None
    for weights, attr, names, what, how in mixes:
        if not weights:
            continue
        poses = getattr(rig, attr, None)
        if poses is None:
            raise FacebonesError(f"pose: {what} weights need a rig made with {how}")
        w = np.zeros(len(names))
        for name, v in weights.items():
            if name not in names:
                raise FacebonesError(f"pose: unknown {what} shape {name!r}; allowed: {', '.join(names)}")
            w[names.index(name)] = _unit(v, f"{attr}[{name!r}]")
        rv = Rotation.from_quat(rot).as_rotvec() if rv is None else rv
        rv = rv + np.einsum("k,kbc->bc", w, poses.rotvec)
        tr = tr + np.einsum("k,kbc->bc", w, poses.offset)
    if rv is not None:
        rot = Rotation.from_rotvec(rv).as_quat()
    lim = rig_limits(rig)
    return unfold(rig, *clamp(rot, tr, lim), lim)


def _unit(w, what: str) -> float:
    number = isinstance(w, (int, float, np.number)) and not isinstance(w, bool)
    if not number or not np.isfinite(w) or not 0 <= w <= 1:
        raise FacebonesError(f"pose: {what} must be a number in [0, 1], got {w!r}")
    return float(w)


def _au_keys(aus: dict) -> dict:
    out = {}
    for au, w in aus.items():
        key = str(au).upper().removeprefix("AU").lstrip("0") or "0"
        if key not in AU_FIELDS:
            raise FacebonesError(f"pose: unknown action unit {au!r}; allowed: {', '.join(AUS)}")
        out[key] = w
    return out


def clip_for(rig, name: str, aus: dict) -> Clip:
    """rest → apex → hold → rest (``CLIP_TIMES``) for one AU combination (:func:`pose`)."""
    rot, tr = pose(rig, aus)
    rest_rot, rest_tr = pose_arrays(rig, {})
    keys = [0.0, 1.0, 1.0, 0.0]
    R = np.stack([rest_rot + k * (rot - rest_rot) for k in keys])
    R /= np.linalg.norm(R, axis=2, keepdims=True)
    T = np.stack([rest_tr + k * (tr - rest_tr) for k in keys])
    b = len(rig.skeleton.names)
    return Clip(name=name, times=np.array(CLIP_TIMES), joints=np.arange(b), rotations=R, translations=T)


def parse_expressions(data: dict, where: str = "expressions") -> dict:
    """Validate a custom-expressions document → ``{clip name: {au: intensity}}``.

    Format::

        {"clips": {"smirk": {"aus": {"12": 0.8}, "arkit": {"mouthSmile_L": 0.5}}, ...}}

    ARKit names map to AUs through ``au_to_arkit`` of the EMFACS recipes (a ``_L``/``_R``
    suffix is accepted and applies to both sides).
    """
    recipes = load_recipes()
    arkit_to_au = {}
    for au, shapes in recipes["au_to_arkit"].items():
        for shp, wt in shapes.items():
            arkit_to_au.setdefault(shp, (au, wt))
    if not isinstance(data, dict) or "clips" not in data or not isinstance(data["clips"], dict):
        raise FacebonesError(f'{where}: needs a top-level object {{"clips": {{name: {{"aus": ...}}}}}}')
    out = {}
    for name, spec in data["clips"].items():
        if not isinstance(name, str) or not name.strip():
            raise FacebonesError(f"{where}: clip names must be non-empty strings, got {name!r}")
        if not isinstance(spec, dict) or not set(spec) <= {"aus", "arkit"} or not spec:
            raise FacebonesError(
                f"{where}: clip {name!r} must be an object with 'aus' and/or 'arkit', got {spec!r}"
            )
        aus: dict = {}
        for au, w in (spec.get("aus") or {}).items():
            key = str(au).upper().removeprefix("AU")
            if key not in AU_FIELDS:
                raise FacebonesError(
                    f"{where}: clip {name!r}: unknown action unit {au!r}; allowed: {', '.join(AUS)}"
                )
            aus[key] = aus.get(key, 0.0) + _intensity(w, where, name, au)
        for shp, w in (spec.get("arkit") or {}).items():
            base = shp[:-2] if shp.endswith(("_L", "_R")) else shp
            if base not in arkit_to_au:
                raise FacebonesError(
                    f"{where}: clip {name!r}: unknown ARKit shape {shp!r}; allowed: "
                    f"{', '.join(sorted(arkit_to_au))} (optionally with _L/_R)"
                )
            au, wt = arkit_to_au[base]
            aus[au] = aus.get(au, 0.0) + _intensity(w, where, name, shp) / wt
        out[name] = {k: min(v, MAX_INTENSITY) for k, v in aus.items()}
    return out


def _intensity(w, where, name, key) -> float:
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w) or not 0 <= w <= 1:
        raise FacebonesError(f"{where}: clip {name!r}: {key!r} must be a number in [0, 1], got {w!r}")
    return float(w)


#: FACS names of the action units in :data:`AUS` (Ekman & Friesen), for labels.
AU_NAMES = {
    "1": "inner brow raiser",
    "2": "outer brow raiser",
    "4": "brow lowerer",
    "5": "upper lid raiser",
    "6": "cheek raiser",
    "7": "lid tightener",
    "9": "nose wrinkler",
    "10": "upper lip raiser",
    "12": "lip corner puller",
    "15": "lip corner depressor",
    "16": "lower lip depressor",
    "17": "chin raiser",
    "20": "lip stretcher",
    "23": "lip tightener",
    "24": "lip pressor",
    "25": "lips part",
    "26": "jaw drop",
    "45": "blink",
}


def au_clip_name(au) -> str:
    """Name of the built-in clip of one action unit: ``"1"`` → ``"AU01"``, ``"45"`` → ``"AU45"``."""
    return f"AU{int(au):02d}"


def build_clips(rig, custom: dict | None = None) -> list[Clip]:
    """The standard clips plus custom ones, in a stable order: the six emotions, ``blink``,
    ``jaw_open``, ``showcase``, then one clip per action unit of :data:`AUS` at intensity 1
    (``AU01``, ``AU02``, ..., ``AU45``), then the custom clips.

    A custom clip named like a built-in AU clip (``AU12``) replaces it in place; any other
    built-in name is refused.

    Raises
    ------
    FacebonesError
        When no face was found on the head (``rig.landmarks["face_found"]`` is false): no
        expression is made up; landmarks can be given instead.
    """
    if not rig.landmarks.get("face_found", True):
        raise FacebonesError(
            "no face found (the surface has no facial detail: evidence "
            f"{rig.landmarks.get('face_evidence')}); "
            "the rig has no expression clips; give --landmarks FILE to place the face"
        )
    recipes = load_recipes()
    specs = {e: recipes["emotions"][e]["aus"] for e in EMOTIONS}
    clips = [clip_for(rig, e, specs[e]) for e in EMOTIONS]
    clips.append(clip_for(rig, "blink", {"45": 1.0}))
    clips.append(clip_for(rig, "jaw_open", {"26": 1.0}))
    # showcase: all six in turn
    times, rots, trs = [], [], []
    for i, c in enumerate(clips[: len(EMOTIONS)]):
        t = c.times + i * (CLIP_TIMES[-1] + 0.1)
        times.append(t)
        rots.append(c.rotations)
        trs.append(c.translations)
    clips.append(
        Clip(
            name="showcase",
            times=np.concatenate(times),
            joints=clips[0].joints,
            rotations=np.concatenate(rots),
            translations=np.concatenate(trs),
        )
    )
    custom = dict(custom or {})
    for au in AUS:
        name = au_clip_name(au)
        clips.append(clip_for(rig, name, custom.pop(name) if name in custom else {au: 1.0}))
    taken = {c.name for c in clips}
    for name, aus in custom.items():
        if name in taken:
            raise FacebonesError(f"expressions: clip name {name!r} is already a built-in clip; rename it")
        clips.append(clip_for(rig, name, aus))
    return clips
