"""Eyelids that open and close: lid bones pivoting at the eyeball centre.

Around an eyeball of centre c and radius r, the skin in front of the eye is described by its
elevation φ = atan2(y − c_y, z − c_z) in the head frame (x left, y up, z forward). Near the
eye's vertical mid-line the lid skin covers every elevation except the opening, which is the
widest gap in φ around the forward direction: its top edge φ_u is the upper lid margin, its
bottom edge φ_l the lower one. A rotation by α about the head's x axis through c lowers φ by α,
so the lids meet at φ_m = φ_l + ``BLINK_MEET`` · (φ_u − φ_l) when the upper lid turns by φ_u − φ_m
and the lower by −(φ_m − φ_l): in a blink the upper lid does most of the closing. Lid weights are 1
on the lid skin near the eyeball and fall smoothly to 0 at ``LID_OUTER`` radii; upper versus lower
is φ above or below the opening's middle, so the lids never share a bone.

A bare eyeball (an opening wider than ``MAX_OPEN_DEG``: no lid skin, as on robots and toys) gets
lids all the same, made of the eye itself: its upper and lower halves follow the two lid bones
(children of the eye bone) with weights linear in height (:func:`aperture_weights`), and the
bones slide toward the eye's middle, so the eye narrows affinely and a blink closes it to a line
``APERTURE_CLOSED`` of its height.
"""

from __future__ import annotations

import numpy as np

from ..constants import EYE_LOOK_DEG  # noqa: F401  (the eye-look range, re-exported)

LID_INNER = 1.25  # full lid weight within this many eyeball radii of the centre
LID_OUTER = 1.75  # no lid weight beyond this many radii
MID_LINE = 0.4  # |x − c_x| < MID_LINE · r: the skin used to find the opening
MIN_GAP_DEG = 2.0
MIN_OPEN_DEG = 8.0  # a narrower opening means something covers the eye: look again without shells
OPENING_SIZE = (0.06, 0.3)  # an eye opening spans this share of the face width
SHELL = 1.13  # skin closer than this many radii to the centre may be a shell on the eyeball
#: The widest opening lids leave: the widest human palpebral fissure (about 14 mm, eyes wide open,
#: against 10-12 mm at rest; Farkas) on a 24 mm globe exposes 2·asin(7/12) ≈ 71° of elevation. A
#: wider gap is a bare eyeball sitting in or on the skin (robots, toys): no skin covers the globe
#: to make a lid of, so no skin is turned as a lid (turning the skin around it by the margins'
#: closing angle would fold it across the face): the eye itself narrows (``APERTURE_CLOSED``).
MAX_OPEN_DEG = float(np.degrees(2 * np.arcsin(7 / 12)))
#: A bare eyeball's "lids" are the eye itself (the cartoon convention: the eye narrows, and closes to
#: a line). Closed, it keeps this share of its height: the thickness of two closed lid margins
#: (about 1 mm each) over the 10-12 mm palpebral fissure at rest (Farkas), so it never degenerates.
APERTURE_CLOSED = 0.15
#: Where the margins meet in a blink, as a share of the opening above the lower margin. The upper
#: lid sweeps most of the fissure (levator relaxed, palpebral orbicularis closing: about 9-10 mm of
#: the 10-12 mm fissure), the lower lid rises 1-2 mm; the lids meet where the lower lid stops when
#: it is lifted furthest (AU7, ``expressions.LID_TIGHTEN``), so a squint and a blink share that
#: stop and the lids never pass each other. (Meeting in the middle, ICT's blink scored 0.38 against
#: its own eyeBlink shapes, whose upper lashes sweep down to the lower lid.)
BLINK_MEET = 0.175


def opening_gap(S: np.ndarray, centre: np.ndarray, r: float) -> tuple[float, float] | None:
    """Upper and lower margin elevations (radians) of the eye opening: the widest gap in the skin
    in front of the eye, however wide (:func:`is_bare` says whether lids can close it), or None
    when there is none.

    The gap is looked for in the skin within ``LID_OUTER`` radii of the centre; a gap there that
    skin further out covers (a deep-set or closed eye under the brow: the view from the eyeball
    through it meets the brow) is not an opening, and the next widest is taken.

    Parameters
    ----------
    S : (m, 3) float
        Skin positions in the head frame.
    centre : (3,) float
    r : float
        Eyeball radius.
    """
    d = S - centre
    dist = np.linalg.norm(d, axis=1)
    band = _front_band(d, r)
    base = band & (dist < LID_OUTER * r)
    far = _elevations(d[band & (dist >= LID_OUTER * r)])
    found = _widest_gap(d[base], far)
    if found is None or found[0] - found[1] < np.radians(MIN_OPEN_DEG):
        # thin shells hugging the eyeball (tear line, occlusion meshes) fill the opening: skip them
        found = _widest_gap(d[base & (dist > SHELL * r)], far)
    return found


def covered(S: np.ndarray, centre: np.ndarray, r: float) -> bool:
    """Skin lies straight in front of the eyeball, within ``MIN_OPEN_DEG`` of elevation of straight
    ahead near its vertical mid-line (at any distance): lids closed over it, not a bare eyeball."""
    d = S - centre
    band = _front_band(d, r) & (np.linalg.norm(d, axis=1) > r)
    return bool((np.abs(_elevations(d[band])) < np.radians(MIN_OPEN_DEG)).any())


def _front_band(d: np.ndarray, r: float) -> np.ndarray:
    """Offsets d (n, 3) from the eye centre near its vertical mid-line and in front of it (n,) bool."""
    return (np.abs(d[:, 0]) < MID_LINE * r) & (d[:, 2] > 0.2 * r)


def is_bare(gap: tuple[float, float] | None) -> bool:
    """No lid skin to close: no opening was found, or it is wider than ``MAX_OPEN_DEG``."""
    return gap is None or gap[0] - gap[1] > np.radians(MAX_OPEN_DEG)


def aperture_weights(y: np.ndarray, y_lo: float, y_hi: float) -> np.ndarray:
    """Upper-lid weight (n,) of a bare eyeball's vertices at heights y (head frame): linear from 0
    at the eyeball's lowest point ``y_lo`` to 1 at its highest ``y_hi`` (the lower lid takes the
    rest), so opposite translations of the two lid bones squash the eye affinely along y."""
    return np.clip((np.asarray(y, float) - y_lo) / max(y_hi - y_lo, 1e-12), 0.0, 1.0)


def _elevations(d: np.ndarray) -> np.ndarray:
    """Elevation φ = atan2(y, z) (radians) of offsets d (n, 3) from the eye centre."""
    return np.arctan2(d[:, 1], d[:, 2])


#: A gap in the near skin counts as hidden when skin further out lies inside it, more than this
#: share of the gap's span away from both its ends.
HIDDEN_INSET = 0.1


def _widest_gap(d: np.ndarray, far: np.ndarray | None = None) -> tuple[float, float] | None:
    if len(d) < 6:
        return None
    phi = np.sort(_elevations(d))
    phi = phi[np.abs(phi) < np.radians(80)]
    if len(phi) < 4:
        return None
    gaps = np.diff(phi)
    # the opening: widest gap whose span contains or is nearest to straight ahead, and that no
    # skin further out covers (elevations ``far``)
    mid = 0.5 * (phi[1:] + phi[:-1])
    score = gaps - 0.25 * np.abs(mid)
    for i in np.argsort(-score, kind="stable"):
        if gaps[i] < np.radians(MIN_GAP_DEG):
            return None
        inset = HIDDEN_INSET * gaps[i]
        if far is None or not ((far > phi[i] + inset) & (far < phi[i + 1] - inset)).any():
            return float(phi[i + 1]), float(phi[i])
    return None


def lid_weights(P: np.ndarray, centre: np.ndarray, r: float, phi_mid: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth lid weights (n,) for the upper and lower lid of one eye.

    Parameters
    ----------
    P : (n, 3) float
        Positions (head frame) of the vertices that may belong to a lid (skin).
    centre : (3,) float
    r : float
    phi_mid : float
        Elevation where the lids meet.
    """
    d = P - centre
    dist = np.linalg.norm(d, axis=1)
    t = np.clip((LID_OUTER * r - dist) / ((LID_OUTER - LID_INNER) * r), 0.0, 1.0)
    w = t * t * (3 - 2 * t)  # smoothstep
    front = d[:, 2] > -0.1 * r
    w = np.where(front, w, 0.0)
    phi = np.arctan2(d[:, 1], d[:, 2])
    upper = phi >= phi_mid
    return np.where(upper, w, 0.0), np.where(~upper, w, 0.0)


def eye_openings(U: np.ndarray, F: np.ndarray, y_min: float, width: float) -> dict:
    """Eye openings of a head without eyeball parts: a mirrored pair of holes in the skin.

    Boundary loops (edges used by one face) of the skin above ``y_min`` (the mouth), off the
    mid-plane, between ``OPENING_SIZE`` of the face width across, whose mirror images match;
    the eye centre sits half the opening's width behind the opening's centroid, with that half
    width as its radius (an eyeball fills its opening).

    Parameters
    ----------
    U : (u, 3) float
        Welded positions, head frame.
    F : (m, 3) int
        Welded faces of the skin.
    y_min : float
    width : float
        Face width.

    Returns
    -------
    dict
        ``{"L": (centre (3,), radius), "R": ...}``, empty when no pair is found.
    """
    if len(F) == 0:
        return {}
    from ..topology import boundary_edges, components

    b = boundary_edges(F)
    if len(b) == 0:
        return {}
    lab = components(len(U), b[:, [0, 1, 1]])
    loops = []
    for c in np.unique(lab[b[:, 0]]):
        vid = np.unique(b[lab[b[:, 0]] == c])
        P = U[vid]
        across = float(np.ptp(P[:, 0]))
        m = P.mean(0)
        if (
            m[1] > y_min
            and abs(m[0]) > 0.1 * width
            and OPENING_SIZE[0] * width < across < OPENING_SIZE[1] * width
        ):
            loops.append((m, 0.5 * across))
    out: dict = {}
    best = None
    for i, (m1, r1) in enumerate(loops):
        for m2, r2 in loops[i + 1 :]:
            if m1[0] * m2[0] >= 0:
                continue
            mirror = np.linalg.norm(m1 * [-1, 1, 1] - m2) / width
            front = 0.5 * (m1[2] + m2[2])
            if mirror < 0.08 and abs(r1 - r2) < 0.3 * max(r1, r2) and (best is None or front > best[0]):
                best = (front, (m1, r1), (m2, r2))  # the frontmost pair: the openings, not a socket behind
    if best is None:
        return {}
    for m, r in best[1:]:
        out["L" if m[0] > 0 else "R"] = (m - np.array([0.0, 0.0, r]), r)
    return out
