"""Phones to viseme weight curves: the Oculus viseme of each phone, coarticulation, the jaw, idle motion.

**Visemes.** The 15 Oculus Lipsync visemes (Meta, *Oculus Lipsync Viseme Reference*: sil; PP p b m;
FF f v; TH th; DD t d; kk k g; CH tʃ dʒ ʃ; SS s z; nn n l; RR r; aa "car"; E "bed"; ih "tip";
oh "toe"; ou "book"). :data:`PHONE_VISEMES` maps the 39 ARPAbet phones onto them: the consonants as
the reference lists them (ZH with CH, DH with TH, NG with kk — velar — and the glides W → ou,
Y → ih, their vowel lip shapes); AE and AH (open vowels) → aa, AO → oh, ER → RR; a diphthong is its
two targets in turn (AY aa→ih, AW aa→ou, EY E→ih, OY oh→ih).

**Coarticulation** (Cohen & Massaro 1993, "Modeling coarticulation in synthetic visual speech").
Each phone segment ``s`` with target viseme ``v_s`` has a dominance over time

    D_s(t) = α_s exp(-(d_s(t) / τ_s±)^c),

``d_s(t)`` the distance from ``t`` to the segment's interval (0 inside it: a long vowel holds its
target), ``τ_s-`` before the segment (anticipation) and ``τ_s+`` after it (carry-over), and
``c`` = :data:`DOMINANCE_POWER`. The weight of viseme ``v`` is the dominance-weighted share of
the segments aiming at it,

    w_v(t) = Σ_{s: v_s = v} D_s(t) / Σ_s D_s(t),

so the 15 weights are non-negative, sum to 1 and move smoothly from one target to the next; no
shape switches on at a frame. Tongue consonants (t d k g n l s z th, Cohen & Massaro's low-dominance
segments for the lips) have a small ``α`` — the lips take their neighbours' shape, as in "tea" vs
"two" —; vowels reach further back than forward (the lips anticipate the next vowel: rounding
starts during the consonants before a rounded vowel, Benguerel & Cowan 1974), rounded vowels the
furthest; ``HH`` is transparent (no lip target; it takes its neighbours'). JALI's rule (Edwards et
al. 2016) is then imposed on the result: **bilabials and labiodentals reach closure** — over each
p b m (f v) interval the weight of PP (FF) is 1, eased in and out with a raised cosine over
:data:`CLOSURE_RAMP_S`, the duration of a lip-closing movement.

**Jaw.** JALI's separation of jaw and lips: the jaw opens with loudness. ``jaw(t) = e(t) ·
Σ_s D_s(t) j_s / Σ_s D_s(t)`` (the bilabial closures imposed as for the visemes,
:data:`JAW_CLOSURE_VISEMES`) with ``e`` the speech level
(:func:`~facebones.speech.audio.energy_envelope`, low-passed at :data:`JAW_LOWPASS_HZ`) and ``j_s``
the jaw opening of each phone (:data:`PHONE_JAW`: vowels by their height on the IPA chart, open 1,
close a third; consonants by their speaking positions, the sibilants' the highest; bilabials 0) —
per phone, not per viseme, since one viseme (aa) covers vowels of different heights. The dominances
are the lips' (:data:`DOMINANCE`); Cohen & Massaro give each articulator its own.

**Idle** (``idle=True``): spontaneous blinks (a renewal process at :data:`BLINK_RATE_PER_MIN`, each a
fast closing and slower opening, Evinger et al. 1991) and small head rotations (band-limited noise
of a few degrees with a nod that follows the speech level, after Busso et al. 2007 and Munhall et
al. 2004 on head motion and prosody), seeded so a run repeats.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "VISEMES",
    "PHONE_VISEMES",
    "PHONE_JAW",
    "OPEN_VOWELS",
    "viseme_weights",
    "blend",
    "jaw_curve",
    "blink_curve",
    "head_curve",
    "frame_times",
]

#: The 15 Oculus visemes, in Oculus Lipsync's order.
VISEMES: tuple[str, ...] = (
    "viseme_sil", "viseme_PP", "viseme_FF", "viseme_TH", "viseme_DD", "viseme_kk", "viseme_CH",
    "viseme_SS", "viseme_nn", "viseme_RR", "viseme_aa", "viseme_E", "viseme_I", "viseme_O", "viseme_U",
)  # fmt: skip
_V = {n[len("viseme_") :]: i for i, n in enumerate(VISEMES)}

#: ARPAbet phone → the Oculus viseme(s) it is, in time order (a diphthong has two; HH none).
PHONE_VISEMES: dict[str, tuple[str, ...]] = {
    "SIL": ("sil",),
    "P": ("PP",), "B": ("PP",), "M": ("PP",),
    "F": ("FF",), "V": ("FF",),
    "TH": ("TH",), "DH": ("TH",),
    "T": ("DD",), "D": ("DD",),
    "K": ("kk",), "G": ("kk",), "NG": ("kk",),
    "CH": ("CH",), "JH": ("CH",), "SH": ("CH",), "ZH": ("CH",),
    "S": ("SS",), "Z": ("SS",),
    "N": ("nn",), "L": ("nn",),
    "R": ("RR",), "ER": ("RR",),
    "W": ("U",), "Y": ("I",), "HH": (),
    "AA": ("aa",), "AE": ("aa",), "AH": ("aa",), "AO": ("O",),
    "EH": ("E",), "IH": ("I",), "IY": ("I",), "OW": ("O",), "UH": ("U",), "UW": ("U",),
    "AY": ("aa", "I"), "AW": ("aa", "U"), "EY": ("E", "I"), "OY": ("O", "I"),
}  # fmt: skip

#: The open vowels (the mouth-opening figure is measured on them).
OPEN_VOWELS = frozenset({"AA", "AE", "AH", "AO", "AW", "AY"})

#: Incisal jaw opening (mm from occlusion, adult face) of a close and of an open vowel: the viseme
#: recipes' I / U and aa (``jaw_mm`` of facebones/data/visemes.json, from Burnett 1999,
#: Vatikiotis-Bateson & Ostry 1995, Lindblom & Sundberg 1971), so the jaw curve and the rig's
#: viseme poses open on one scale.
CLOSE_VOWEL_JAW_MM, OPEN_VOWEL_JAW_MM = 5.0, 15.0
#: Height of each vowel target on the IPA chart's seven steps (0 close, 1 near-close, 2 close-mid,
#: 3 mid, 4 open-mid, 5 near-open, 6 open), General American as Ladefoged & Johnson (*A Course in
#: Phonetics*, ch. 4) place it: /i u/ 0, /ɪ ʊ/ 1, /e o/ 2, /ɝ/ 3, /ɛ ʌ ɔ/ 4, /æ/ 5, /ɑ a/ 6;
#: a diphthong's targets are its nucleus and its offglide (/aɪ aʊ/: /a/ then /ɪ ʊ/; /eɪ/, /ɔɪ/;
#: /oʊ/ is one target, its nucleus). The open-close dimension of vowels is the jaw's (Lindblom &
#: Sundberg 1971), and jaw height follows vowel height in English (Keating, Lindblom, Lubker &
#: Kreiman 1994: lowest for /ɑ æ/, highest for /i u/); the opening is taken linear in the steps
#: between the two values above.
VOWEL_HEIGHT: dict[str, tuple[int, ...]] = {
    "IY": (0,), "UW": (0,), "IH": (1,), "UH": (1,), "OW": (2,), "EY": (2, 1), "ER": (3,),
    "EH": (4,), "AH": (4,), "AO": (4,), "OY": (4, 1), "AE": (5,), "AA": (6,), "AY": (6, 1), "AW": (6, 1),
}  # fmt: skip
#: Incisal opening of the consonants, mm: the jaw_mm of their viseme (facebones/data/visemes.json:
#: Burnett 1999's speaking positions, sibilants the highest at 2.5 mm); the bilabials 0, their lips
#: sealed (JALI's closure: no opening shows, whatever the incisors do); W and Y their vowels' (U, I).
CONSONANT_JAW_MM: dict[str, float] = {
    "P": 0.0, "B": 0.0, "M": 0.0, "F": 3.0, "V": 3.0, "TH": 5.0, "DH": 5.0, "T": 4.0, "D": 4.0,
    "K": 6.0, "G": 6.0, "NG": 6.0, "CH": 3.0, "JH": 3.0, "SH": 3.0, "ZH": 3.0, "S": 2.5, "Z": 2.5,
    "N": 4.0, "L": 4.0, "R": 5.0, "W": 5.0, "Y": 5.0,
}  # fmt: skip


def _vowel_jaw_mm(step: int) -> float:
    return CLOSE_VOWEL_JAW_MM + (OPEN_VOWEL_JAW_MM - CLOSE_VOWEL_JAW_MM) * step / 6.0


#: Jaw opening of each phone at full loudness, 0..1 (1: an open vowel, :data:`OPEN_VOWEL_JAW_MM`),
#: one value per viseme target of :data:`PHONE_VISEMES`: vowels by :data:`VOWEL_HEIGHT`, consonants
#: by :data:`CONSONANT_JAW_MM`, both over :data:`OPEN_VOWEL_JAW_MM`; silence 0, HH none (it takes
#: its neighbours').
PHONE_JAW: dict[str, tuple[float, ...]] = {
    "SIL": (0.0,),
    "HH": (),
    **{p: tuple(_vowel_jaw_mm(h) / OPEN_VOWEL_JAW_MM for h in hs) for p, hs in VOWEL_HEIGHT.items()},
    **{p: (mm / OPEN_VOWEL_JAW_MM,) for p, mm in CONSONANT_JAW_MM.items()},
}
assert PHONE_JAW.keys() == PHONE_VISEMES.keys()
assert all(len(PHONE_JAW[k]) == len(v) for k, v in PHONE_VISEMES.items())

#: Dominance magnitude α per viseme: the lip-articulated segments 1, the tongue consonants low
#: (Cohen & Massaro's low lip dominance of /t d k g n s/), silence between the two.
DOMINANCE: dict[str, float] = {
    "sil": 0.5, "PP": 1.0, "FF": 1.0, "TH": 0.4, "DD": 0.3, "kk": 0.3, "CH": 0.8, "SS": 0.4,
    "nn": 0.3, "RR": 0.8, "aa": 1.0, "E": 1.0, "I": 1.0, "O": 1.0, "U": 1.0,
}  # fmt: skip
#: Reach of the dominance before (anticipation) and after (carry-over) a segment, seconds. Vowels
#: reach back about a consonant's length (~70 ms; rounded vowels 120 ms: lip rounding leads the
#: vowel by 100-200 ms, Bell-Berti & Harris 1979); consonants about half that both ways.
REACH_BEFORE: dict[str, float] = {"vowel": 0.07, "round": 0.12, "consonant": 0.035, "sil": 0.03}
REACH_AFTER: dict[str, float] = {"vowel": 0.05, "round": 0.06, "consonant": 0.03, "sil": 0.03}
_ROUND = frozenset({"O", "U"})
_VOWEL_V = frozenset({"aa", "E", "I", "O", "U"})

#: Cohen & Massaro's exponent ``c`` of the distance: 2 keeps the reach (the dominance is 1/e of its
#: peak at the reach either way) but lets it die within about twice the reach, so a vowel does not
#: tint a silence half a second away.
DOMINANCE_POWER = 2.0

#: Duration of a lip-closing (or opening) movement for a bilabial: about 80-120 ms in kinematic
#: studies (Gracco 1988; Löfqvist & Gracco 1997); the closure eases in and out over this.
CLOSURE_RAMP_S = 0.08
#: The visemes that must reach their target (JALI: bilabials and labiodentals always close).
CLOSURE_VISEMES = ("PP", "FF")
#: The closures imposed on the jaw curve too (the mouth's opening): a bilabial seals the lips, so
#: nothing opens whatever the incisors do; a labiodental does not (the upper teeth rest on the lower
#: lip, the lips apart), so around f v the jaw keeps its blended targets (f v's own is 3 mm).
JAW_CLOSURE_VISEMES = ("PP",)
#: Shortest time a closure is held: a flap-length p (the acoustic stop closure of a fast /p/ is
#: rarely under 40 ms); a shorter aligned interval is widened to it around its centre.
MIN_CLOSURE_S = 0.04

#: The jaw's level is low-passed here: speech's intelligible envelope lies below ~16 Hz (Drullman
#: et al. 1994) and jaw cycles follow the syllable rate (4-8 Hz).
JAW_LOWPASS_HZ = 10.0

#: Spontaneous blink rate during conversation: about 26 per minute (Bentivoglio et al. 1997:
#: 17 at rest, 26 in conversation, 4.5 reading); we use a calmer 20.
BLINK_RATE_PER_MIN = 20.0
#: Shortest interval between two blinks, seconds (blinks are rarely closer than ~1 s).
BLINK_REFRACTORY_S = 1.0
#: Blink phases: closing ~80 ms, closed ~40 ms, opening ~2x slower than closing (Evinger et al. 1991).
BLINK_CLOSE_S, BLINK_HOLD_S, BLINK_OPEN_S = 0.08, 0.04, 0.18
#: Head rotation amplitude (standard deviation, radians) of yaw, pitch, roll while talking:
#: a few degrees (Busso et al. 2007 report rotation ranges of a few degrees in conversation).
HEAD_STD_RAD = np.radians([1.5, 1.2, 0.6])
#: Head motion band: slow sway, 0.1-1 Hz.
HEAD_BAND_HZ = (0.1, 1.0)
#: Extra nod (pitch, radians) at full speech level: head pitch follows prosodic emphasis.
HEAD_NOD_RAD = np.radians(1.5)


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Frame times ``0, 1/fps, ...`` up to and including ``duration`` (at least one frame).

    Examples
    --------
    >>> frame_times(0.1, 30).round(4).tolist()
    [0.0, 0.0333, 0.0667, 0.1]
    """
    n = int(np.floor(duration * fps + 1e-9)) + 1
    return np.arange(n) / float(fps)


def _segments(phones) -> list[tuple[int, float, float, str, float]]:
    """(viseme index, start, end, class, jaw) per target: a diphthong's interval split in two halves."""
    out = []
    for p in phones:
        targets = PHONE_VISEMES.get(p.phone, ("sil",))
        jaws = PHONE_JAW.get(p.phone, (0.0,))
        n = len(targets)
        for k, (v, jaw) in enumerate(zip(targets, jaws, strict=True)):
            a = p.start + (p.end - p.start) * k / n
            b = p.start + (p.end - p.start) * (k + 1) / n
            cls = (
                "sil" if v == "sil" else "round" if v in _ROUND else "vowel" if v in _VOWEL_V else "consonant"
            )
            out.append((_V[v], a, b, cls, jaw))
    return out


def viseme_weights(phones, times: np.ndarray) -> np.ndarray:
    """Oculus viseme weights over time from timed phones (dominance blend, then closures).

    Parameters
    ----------
    phones : sequence of Phone
        Timed phones (:mod:`facebones.speech.phones`), in order.
    times : numpy.ndarray, shape (T,)
        Seconds.

    Returns
    -------
    numpy.ndarray, shape (T, 15)
        In :data:`VISEMES` order; each row non-negative, summing to 1. At the centre of every
        p b m (f v) the PP (FF) weight is 1.

    Examples
    --------
    >>> from facebones.speech.phones import Phone
    >>> ph = [Phone("SIL", 0, .2), Phone("M", .2, .28), Phone("AA", .28, .5), Phone("SIL", .5, .8)]
    >>> w = viseme_weights(ph, np.array([0.0, 0.24, 0.4]))
    >>> w[:, VISEMES.index("viseme_PP")].round(2).tolist(), w.sum(axis=1).round(6).tolist()
    ([0.0, 1.0, 0.0], [1.0, 1.0, 1.0])
    """
    return blend(phones, times)[0]


#: Where a dominance is cut off, in reaches: exp(-4^2) = 1e-7 of its peak.
_CUTOFF = 4.0


def blend(phones, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Viseme weights (T, 15) and jaw targets (T,) of the phones, blended with the same dominances
    and closures (:func:`viseme_weights` is the first; :func:`jaw_curve` scales the second).

    Each segment's dominance is evaluated only within :data:`_CUTOFF` reaches of it (beyond, it is
    below 1e-7 of its peak), so the cost grows with the number of frames plus phones.
    """
    t = np.asarray(times, dtype=np.float64)
    T = len(t)
    W = np.zeros((T, len(VISEMES)))
    J = np.zeros(T)
    total = np.zeros(T)
    names = list(_V)
    for v, a, b, cls, jaw in _segments(phones):
        lo = np.searchsorted(t, a - _CUTOFF * REACH_BEFORE[cls])
        hi = np.searchsorted(t, b + _CUTOFF * REACH_AFTER[cls], side="right")
        if hi <= lo:
            continue
        u = t[lo:hi]
        before = np.maximum(a - u, 0.0) / REACH_BEFORE[cls]
        after = np.maximum(u - b, 0.0) / REACH_AFTER[cls]
        d = DOMINANCE[names[v]] * np.exp(-((before + after) ** DOMINANCE_POWER))
        W[lo:hi, v] += d
        J[lo:hi] += d * jaw
        total[lo:hi] += d
    empty = total <= 0.0  # nothing reaches (only inside a very long transparent HH): rest
    W[empty, 0] = 1.0
    total[empty] = 1.0
    W /= total[:, None]
    J /= total
    for p in phones:
        targets = PHONE_VISEMES.get(p.phone, ())
        for v in CLOSURE_VISEMES:
            if v in targets:
                c = 0.5 * (p.start + p.end)
                reach = max(0.5 * (p.end - p.start), 0.5 * MIN_CLOSURE_S) + CLOSURE_RAMP_S
                lo, hi = np.searchsorted(t, c - reach), np.searchsorted(t, c + reach, side="right")
                g = _closure(t[lo:hi], p.start, p.end)[:, None]
                W[lo:hi] *= 1.0 - g
                W[lo:hi, _V[v]] += g[:, 0]
                if v in JAW_CLOSURE_VISEMES:
                    J[lo:hi] = g[:, 0] * PHONE_JAW[p.phone][0] + (1.0 - g[:, 0]) * J[lo:hi]
    return W, J


def _closure(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """1 on [start, end] (widened to :data:`MIN_CLOSURE_S`), raised-cosine ramps of
    :data:`CLOSURE_RAMP_S` outside it, 0 beyond."""
    c = 0.5 * (start + end)
    half = max(0.5 * (end - start), 0.5 * MIN_CLOSURE_S)
    d = np.maximum(np.abs(t - c) - half, 0.0) / CLOSURE_RAMP_S
    return np.where(d < 1.0, 0.5 * (1.0 + np.cos(np.pi * np.minimum(d, 1.0))), 0.0)


def _lowpass(x: np.ndarray, fps: float, hz: float) -> np.ndarray:
    """Zero-phase Gaussian low-pass with its -3 dB point at ``hz``: ``σ = sqrt(ln 2 / 2) / (π hz)``
    (the Gaussian's gain ``exp(-2 π² σ² f²)`` is 1/√2 at ``f = hz``); edges padded by reflection."""
    sigma = np.sqrt(np.log(2.0) / 2.0) / (np.pi * hz) * fps  # in frames
    if sigma < 0.3 or len(x) < 2:
        return np.asarray(x, dtype=np.float64)
    r = int(np.ceil(4 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    xp = np.pad(np.asarray(x, dtype=np.float64), r, mode="reflect" if len(x) > r else "edge")
    return np.convolve(xp, k, mode="valid")


def jaw_curve(targets: np.ndarray, level: np.ndarray | None, fps: float) -> np.ndarray:
    """Jaw opening in [0, 1]: the blended jaw targets of the phones (:func:`blend`, from
    :data:`PHONE_JAW`) scaled by the speech level.

    Parameters
    ----------
    targets : numpy.ndarray, shape (T,)
        ``blend(phones, times)[1]``.
    level : numpy.ndarray, shape (T,), or None
        Speech level in [0, 1] (:func:`~facebones.speech.audio.energy_envelope`); None (text only)
        reads as full level.
    fps : float
        Frame rate of the rows.

    Returns
    -------
    numpy.ndarray, shape (T,)

    Examples
    --------
    >>> from facebones.speech.phones import Phone
    >>> ph = [Phone("SIL", 0, .3), Phone("AA", .3, .6), Phone("SIL", .6, .9)]
    >>> targets = blend(ph, np.array([0.0, 0.45, 0.9]))[1]
    >>> jaw_curve(targets, np.full(3, 0.5), 30).round(2).tolist()
    [0.0, 0.5, 0.0]
    """
    target = np.asarray(targets, dtype=np.float64)
    if level is None:
        return np.clip(target, 0.0, 1.0)
    e = np.clip(_lowpass(np.asarray(level, dtype=np.float64), fps, JAW_LOWPASS_HZ), 0.0, 1.0)
    return np.clip(target * e, 0.0, 1.0)


def blink_curve(times: np.ndarray, seed: int = 0) -> np.ndarray:
    """Eyelid closure in [0, 1] with spontaneous blinks at :data:`BLINK_RATE_PER_MIN`.

    Intervals are :data:`BLINK_REFRACTORY_S` plus an exponential (a renewal process); each blink
    closes over :data:`BLINK_CLOSE_S` (raised cosine), holds, and opens over :data:`BLINK_OPEN_S`.

    Examples
    --------
    >>> b = blink_curve(np.arange(0, 30, 1 / 30))
    >>> float(b.min()), float(b.max())
    (0.0, 1.0)
    """
    t = np.asarray(times, dtype=np.float64)
    rng = np.random.default_rng(seed)
    mean = 60.0 / BLINK_RATE_PER_MIN
    out = np.zeros(len(t))
    if len(t) == 0:
        return out
    start = BLINK_REFRACTORY_S * rng.uniform(0.5, 1.5)
    span = BLINK_CLOSE_S + BLINK_HOLD_S + BLINK_OPEN_S
    while start + span <= t[-1]:
        u = t - start
        closing = (u >= 0) & (u < BLINK_CLOSE_S)
        held = (u >= BLINK_CLOSE_S) & (u < BLINK_CLOSE_S + BLINK_HOLD_S)
        o = u - BLINK_CLOSE_S - BLINK_HOLD_S
        opening = (o >= 0) & (o < BLINK_OPEN_S)
        out[closing] = np.maximum(out[closing], 0.5 - 0.5 * np.cos(np.pi * u[closing] / BLINK_CLOSE_S))
        out[held] = 1.0
        out[opening] = np.maximum(out[opening], 0.5 + 0.5 * np.cos(np.pi * o[opening] / BLINK_OPEN_S))
        start += span + BLINK_REFRACTORY_S + rng.exponential(max(mean - BLINK_REFRACTORY_S - span, 0.1))
    return out


def head_curve(times: np.ndarray, level: np.ndarray | None, fps: float, seed: int = 0) -> np.ndarray:
    """Small head rotations (yaw, pitch, roll; radians) while talking.

    Gaussian noise band-limited to :data:`HEAD_BAND_HZ` (ideal band-pass in the Fourier domain)
    scaled to :data:`HEAD_STD_RAD` per axis, plus a
    pitch nod of :data:`HEAD_NOD_RAD` times the low-passed speech level (its mean removed).

    Returns
    -------
    numpy.ndarray, shape (T, 3)

    Examples
    --------
    >>> h = head_curve(np.arange(0, 10, 1 / 30), None, 30)
    >>> h.shape, bool(np.degrees(np.abs(h)).max() < 10)
    ((300, 3), True)
    """
    t = np.asarray(times, dtype=np.float64)
    T = len(t)
    rng = np.random.default_rng(seed + 1)
    out = np.zeros((T, 3))
    if T < 16:
        return out
    lo, hi = HEAD_BAND_HZ
    f = np.fft.rfftfreq(T, 1.0 / fps)
    spec = np.fft.rfft(rng.standard_normal((T, 3)), axis=0)
    spec[(f < lo) | (f > hi)] = 0.0
    band = np.fft.irfft(spec, n=T, axis=0)
    band /= np.maximum(band.std(axis=0), 1e-12)
    out = band * HEAD_STD_RAD
    if level is not None and T:
        e = _lowpass(np.asarray(level, dtype=np.float64), fps, HEAD_BAND_HZ[1])
        out[:, 1] += HEAD_NOD_RAD * (e - e.mean())
    # start and end at rest: ease in and out over the first and last second
    ease = np.clip(np.minimum(t - t[0], t[-1] - t) / 1.0, 0.0, 1.0)
    return out * (0.5 - 0.5 * np.cos(np.pi * ease))[:, None]
