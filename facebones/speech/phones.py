"""Phones and their times: forced alignment, phone recognition, and durations from text alone.

* :func:`align` — Viterbi forced alignment of a transcript with PocketSphinx 5 (the wheel's US English
  continuous acoustic model and CMU dictionary): a word pass (``Decoder.set_align_text``) then a
  phone pass (``Decoder.set_alignment`` / ``get_alignment``), 10 ms resolution.
* :func:`recognise` — phone recognition without a transcript: PocketSphinx's ``allphone`` search with
  the wheel's phone trigram (``en-us-phone.lm.bin``), language weight 2 as its documentation gives
  for phone decoding, beams 1e-10 (:data:`ALLPHONE_BEAM`).
* :func:`text_phones` — no audio: phones timed by Klatt's duration rules (Klatt 1979, "Synthesis by
  rule of segmental durations in English sentences"; the table and rules as in Allen, Hunnicutt &
  Klatt 1987, *From Text to Speech: the MITalk system*, ch. 9).

Words come from the CMU dictionary; a word it lacks gets :func:`letter_to_sound`'s rough spelling
rules, unless most of the transcript is unknown (then the text is not English: an error).
"""

from __future__ import annotations

import logging
import re
import threading
import unicodedata
from dataclasses import dataclass

import numpy as np

from facebones.errors import FacebonesError, count

from .audio import Audio

__all__ = [
    "Phone",
    "PHONES",
    "words_of",
    "read_text",
    "pronounce",
    "align",
    "recognise",
    "text_phones",
    "letter_to_sound",
    "KLATT_DURATIONS",
]

_log = logging.getLogger(__name__)

#: The 39 ARPAbet phones of the CMU dictionary and the en-us model (no stress marks), and SIL.
PHONES: tuple[str, ...] = (
    "AA", "AE", "AH", "AO", "AW", "AY", "EH", "ER", "EY", "IH", "IY", "OW", "OY", "UH", "UW",
    "B", "CH", "D", "DH", "F", "G", "HH", "JH", "K", "L", "M", "N", "NG", "P", "R", "S", "SH",
    "T", "TH", "V", "W", "Y", "Z", "ZH", "SIL",
)  # fmt: skip
VOWELS = frozenset(PHONES[:15])

#: PocketSphinx decodes at 100 frames per second (its ``frate``).
FRAME_RATE = 100.0
#: Phone-recognition settings. Language weight 2 as in the PocketSphinx documentation's phoneme-
#: recognition example; its beams of 1e-20 are narrowed to 1e-10: two thirds of the CPU time (3.6 s
#: instead of 5.4 s for 60 s of speech) for the same share of frames with the aligned viseme on the
#: test recordings (0.615 both; a development-set choice, bench/RESULTS_speech.md).
ALLPHONE_BEAM = 1e-10
ALLPHONE_LW = 2.0

#: Klatt (1979) inherent and minimum durations, ms (MITalk's table, Allen, Hunnicutt & Klatt 1987).
KLATT_DURATIONS: dict[str, tuple[float, float]] = {
    "AA": (240, 100), "AE": (230, 80), "AH": (140, 60), "AO": (240, 100), "AW": (260, 100),
    "AY": (250, 150), "EH": (150, 70), "ER": (180, 80), "EY": (190, 100), "IH": (135, 40),
    "IY": (155, 55), "OW": (220, 80), "OY": (280, 150), "UH": (160, 60), "UW": (210, 70),
    "B": (85, 60), "CH": (70, 50), "D": (75, 50), "DH": (50, 30), "F": (100, 80), "G": (80, 60),
    "HH": (80, 20), "JH": (70, 50), "K": (80, 60), "L": (80, 40), "M": (70, 60), "N": (60, 50),
    "NG": (95, 60), "P": (85, 50), "R": (80, 30), "S": (105, 60), "SH": (105, 80), "T": (75, 50),
    "TH": (90, 60), "V": (60, 40), "W": (80, 60), "Y": (80, 40), "Z": (75, 40), "ZH": (70, 40),
}  # fmt: skip
#: Klatt's rules used (percent factors on the compressible part, DUR = MIN + (INH - MIN) * PRCNT / 100):
#: rule 2, clause-final lengthening of the last vowel before a pause; rule 3, non-phrase-final
#: shortening of vowels; rule 5, polysyllabic shortening; rule 6, non-initial consonant shortening.
KLATT_FINAL_LENGTHENING = 1.40
KLATT_NONFINAL_SHORTENING = 0.60
KLATT_POLYSYLLABIC_SHORTENING = 0.80
KLATT_NONINITIAL_CONSONANT = 0.85
#: Klatt's rule 1: a 200 ms pause at a clause boundary (a comma or a sentence end).
KLATT_PAUSE_S = 0.200
#: Rest before and after text-only speech, long enough for the lips' anticipation of the first phone.
TEXT_EDGE_S = 0.150

_WORD = re.compile(r"[a-z0-9']+|[.,;:!?]")
_BOUNDARY = frozenset(".,;:!?")


@dataclass(frozen=True)
class Phone:
    """One phone in time.

    Attributes
    ----------
    phone : str
        ARPAbet without stress (:data:`PHONES`), ``"SIL"`` for silence and noise.
    start, end : float
        Seconds, ``end > start``.
    word : str or None
        The word the phone belongs to (None for silence and for recognised phones).
    """

    phone: str
    start: float
    end: float
    word: str | None = None

    @property
    def centre(self) -> float:
        return 0.5 * (self.start + self.end)


# ---------------------------------------------------------------------------------------- text


_ONES = (
    "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen "
    "sixteen seventeen eighteen nineteen".split()
)
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()


def _number_words(n: int) -> list[str]:
    if n < 20:
        return [_ONES[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_ONES[n % 10]] if n % 10 else [])
    if n < 1000:
        return [_ONES[n // 100], "hundred"] + (_number_words(n % 100) if n % 100 else [])
    for size, name in ((10**9, "billion"), (10**6, "million"), (1000, "thousand")):
        if n >= size:
            rest = _number_words(n % size) if n % size else []
            return _number_words(n // size) + [name] + rest
    raise AssertionError(n)


def read_text(path) -> str:
    """A transcript file (``--text-file``): UTF-8 text, any line breaks.

    Raises
    ------
    FacebonesError
        Missing, unreadable or not UTF-8.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "t.txt"
    >>> _ = p.write_text("go forward\\nten meters\\n")
    >>> words_of(read_text(p))
    ['go', 'forward', 'ten', 'meters']
    """
    from pathlib import Path

    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise FacebonesError(
            f"{p}: no such transcript file; give a UTF-8 text file of the words said"
        ) from None
    except OSError as e:
        raise FacebonesError(f"{p}: cannot read the transcript ({e.strerror}); check the path") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FacebonesError(f"{p}: not UTF-8 text (byte {e.start}); save the transcript as UTF-8") from None


def words_of(text: str) -> list[str]:
    """The transcript as dictionary tokens: lower case, accents stripped, digits spelled out,
    punctuation that marks a pause (``, . ; : ! ?``) kept as its own token.

    Examples
    --------
    >>> words_of("Go forward, 10 metres!")
    ['go', 'forward', ',', 'ten', 'metres', '!']
    """
    s = unicodedata.normalize("NFKD", text)
    s = "".join(c for c in s if not unicodedata.combining(c)).lower().replace("\u2019", "'")
    out: list[str] = []
    for tok in _WORD.findall(s):
        if tok.isdigit():
            out.extend(_number_words(int(tok)) if len(tok) <= 12 else [_ONES[int(d)] for d in tok])
        elif re.fullmatch(r"\d+", tok.strip("'")) is None and any(c.isdigit() for c in tok):
            for part in re.findall(r"\d+|[a-z']+", tok):
                out.extend(_number_words(int(part)) if part.isdigit() else [part])
        else:
            tok = tok.strip("'") if tok not in _BOUNDARY else tok
            if tok:
                out.append(tok)
    return out


# Spelling → phones, longest match first: a rough fallback for a name the dictionary lacks.
_LTS = sorted(
    {
        "tch": "CH", "sch": "S K", "igh": "AY", "ough": "AO", "tion": "SH AH N", "sion": "ZH AH N",
        "ch": "CH", "sh": "SH", "th": "TH", "ph": "F", "wh": "W", "ck": "K", "ng": "NG", "qu": "K W",
        "gh": "", "ee": "IY", "ea": "IY", "oo": "UW", "ou": "AW", "ow": "OW", "oi": "OY", "oy": "OY",
        "ai": "EY", "ay": "EY", "au": "AO", "aw": "AO", "ie": "IY", "ei": "EY", "ey": "IY",
        "er": "ER", "ir": "ER", "ur": "ER", "ar": "AA R", "or": "AO R", "x": "K S",
        "a": "AE", "b": "B", "c": "K", "d": "D", "e": "EH", "f": "F", "g": "G", "h": "HH", "i": "IH",
        "j": "JH", "k": "K", "l": "L", "m": "M", "n": "N", "o": "AA", "p": "P", "q": "K", "r": "R",
        "s": "S", "t": "T", "u": "AH", "v": "V", "w": "W", "y": "IY", "z": "Z",
    }.items(),
    key=lambda kv: -len(kv[0]),
)  # fmt: skip


def letter_to_sound(word: str) -> list[str]:
    """Rough English spelling-to-sound rules for a word the dictionary lacks (greedy longest match,
    doubled letters read once, a final silent ``e``, ``c`` soft before ``e i y``, initial ``kn wr``).

    Good enough to place the lips (a bilabial stays a bilabial); not a pronunciation model.

    Examples
    --------
    >>> letter_to_sound("facebones")
    ['F', 'AE', 'S', 'EH', 'B', 'AA', 'N', 'S']
    """
    w = re.sub(r"[^a-z]", "", word.lower())
    w = re.sub(r"^(kn|wr)", lambda m: m.group(0)[1], w)
    w = re.sub(r"([^aeiou])\1", r"\1", w)
    w = re.sub(r"c(?=[eiy])", "s", w)
    w = re.sub(r"([aeiou][^aeiou])e(s?)$", r"\1\2", w) if len(w) > 3 else w
    out: list[str] = []
    i = 0
    while i < len(w):
        if w[i] == "y" and i == 0:
            out.append("Y")
            i += 1
            continue
        for g, ph in _LTS:
            if w.startswith(g, i):
                out.extend(ph.split())
                i += len(g)
                break
        else:
            i += 1
    return out


def pronounce(tokens: list[str], lookup, *, what: str = "text") -> list[tuple[str, list[str]]]:
    """Each word of ``tokens`` (from :func:`words_of`) with its phones; pause tokens as ``(",", [])``.

    Parameters
    ----------
    tokens : list of str
    lookup : callable
        ``lookup(word) -> "PH ON ES" or None`` (the CMU dictionary).
    what : str
        How the messages name the text (``"--text"``, a file).

    Returns
    -------
    list of (word, phones)
        Unknown words get :func:`letter_to_sound` (logged).

    Raises
    ------
    FacebonesError
        No pronounceable word; or most words are not English (not in the CMU dictionary).
    """
    words = [t for t in tokens if t not in _BOUNDARY]
    if not words:
        raise FacebonesError(
            f"{what}: no pronounceable word (the model reads English words in the Latin alphabet); "
            "give the words spoken"
        )
    out: list[tuple[str, list[str]]] = []
    unknown: list[str] = []
    for t in tokens:
        if t in _BOUNDARY:
            out.append((t, []))
            continue
        ph = lookup(t)
        if ph is None:
            unknown.append(t)
            phones = letter_to_sound(t)
        else:
            phones = ph.split()
        out.append((t, phones))
    if len(unknown) >= 2 and 2 * len(unknown) > len(words):
        raise FacebonesError(
            f"{what}: {len(unknown)} of {len(words)} words are not in the English dictionary "
            f"(e.g. {', '.join(repr(u) for u in unknown[:3])}); the speech model is US English — give an "
            "English transcript, or none to recognise the phones"
        )
    if unknown:
        _log.info("not in the CMU dictionary, spelled by rule: %s", ", ".join(unknown))
    if not any(ph for _, ph in out):
        raise FacebonesError(f"{what}: no pronounceable word; give the words spoken")
    return out


#: Frequent function words of German, French, Spanish, Italian, Portuguese and Dutch that are not
#: English words (from the heads of those languages' Snowball stop-word lists; words that are also
#: English — die, in, an, war, den, van, son, ton, per, non, con, um, os — left out). Several of them
#: in a transcript, written in lower case or opening a sentence, mean it is not English.
FOREIGN_WORDS = frozenset(
    "und der das nicht ist ein eine einen mit sich auf fur ich sie wir dem zu von auch nach bei wie "
    "oder aber noch nur sehr kein uns le les des est et une dans pour que qui du au avec sur cette ces "
    "mais sont nous vous ils je el los las y del muy pero como esta este su il di che sono della gli "
    "questo nao uma voce isso muito het een niet ik zijn hij".split()
)
#: Letters of those languages that English spelling does not use (é, è, à appear in English loans).
FOREIGN_LETTERS = frozenset("äöüßñãõçåøæœ")
#: At least this many foreign words, and this share of the words, make a transcript not English.
FOREIGN_MIN_WORDS = 2
FOREIGN_MIN_SHARE = 0.2


def _script_check(text: str, what: str) -> None:
    letters = [c for c in unicodedata.normalize("NFKD", text) if c.isalpha()]
    if letters and not any(c.isascii() for c in letters):
        raise FacebonesError(
            f"{what}: the text is not in the Latin alphabet; the speech model is US English — give an "
            "English transcript, or none to recognise the phones"
        )
    tokens = re.findall(r"[^\W\d_]+(?:'[^\W\d_]+)?|[.!?]", text)
    words = [t for t in tokens if t not in ".!?"]
    foreign: list[str] = []
    initial = True
    for t in tokens:
        if t in ".!?":
            initial = True
            continue
        low = t.lower()
        if any(c in FOREIGN_LETTERS for c in low) or (low in FOREIGN_WORDS and (initial or t == low)):
            foreign.append(t)
        initial = False
    if len(foreign) >= FOREIGN_MIN_WORDS and len(foreign) >= FOREIGN_MIN_SHARE * len(words):
        raise FacebonesError(
            f"{what}: this does not look like English ({', '.join(repr(f) for f in foreign[:3])} are words "
            "of another language); the speech model is US English — give an English transcript, or none to "
            "recognise the phones"
        )


# ------------------------------------------------------------------------------------- decoders

_LOCK = threading.Lock()
_DICTIONARY: list = []


def _pocketsphinx():
    try:
        import pocketsphinx
    except ImportError:
        raise FacebonesError(
            "speech needs pocketsphinx, an optional extra: pip install 'facebones[speech]'"
        ) from None
    return pocketsphinx


class _Dictionary:
    """The wheel's CMU dictionary (``cmudict-en-us.dict``, sorted by word), looked up by binary search
    over its lines: loading its 134 860 entries into a decoder costs 0.12 s of CPU at every start,
    a lookup here microseconds. Alternative pronunciations are the lines ``word(2)``, ``word(3)``."""

    def __init__(self, path: str):
        from pathlib import Path

        self.data = Path(path).read_bytes()
        ends = np.flatnonzero(np.frombuffer(self.data, dtype=np.uint8) == 10)
        starts = np.concatenate([[0], ends + 1])
        self.starts = starts[starts < len(self.data)]

    def _base(self, i: int) -> bytes:
        s = int(self.starts[i])
        key = self.data[s : self.data.find(b" ", s)]
        return key.split(b"(", 1)[0]

    def lines(self, word: str) -> list[str]:
        """The dictionary lines of ``word`` (``"word PH ON ES"``, alternates after), [] if absent."""
        import bisect

        w = word.encode("utf-8")
        i = bisect.bisect_left(range(len(self.starts)), w, key=self._base)
        out = []
        while i < len(self.starts) and self._base(i) == w:
            s = int(self.starts[i])
            e = self.data.find(b"\n", s)
            out.append(self.data[s : e if e >= 0 else len(self.data)].decode("utf-8").strip())
            i += 1
        return out

    def lookup(self, word: str) -> str | None:
        """The first pronunciation of ``word`` (space-separated phones), or None."""
        lines = self.lines(word)
        return lines[0].split(" ", 1)[1].strip() if lines else None


def _dictionary() -> _Dictionary:
    with _LOCK:
        if not _DICTIONARY:
            _DICTIONARY.append(_Dictionary(_pocketsphinx().get_model_path("en-us/cmudict-en-us.dict")))
        return _DICTIONARY[0]


def _decoder_with(lines: list[str], **config):
    """A PocketSphinx decoder whose dictionary holds only ``lines`` (``"word PH ON ES"``)."""
    import os
    import tempfile

    ps = _pocketsphinx()
    with tempfile.TemporaryDirectory(prefix="facebones-speech-") as tmp:
        path = os.path.join(tmp, "words.dict")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")
        return ps.Decoder(dict=path, loglevel="FATAL", **config)


def _allphone_decoder():
    """A new phone-recognition decoder (30 ms to make). One per recording: a decoder keeps state
    from one utterance to the next (its noise estimate, ``remove_noise``), so a reused one would
    recognise the same audio differently after other recordings."""
    ps = _pocketsphinx()
    return _decoder_with(
        ["a AH"],  # allphone search reads no words; the decoder wants a dictionary all the same
        allphone=ps.get_model_path("en-us/en-us-phone.lm.bin"),
        beam=ALLPHONE_BEAM,
        pbeam=ALLPHONE_BEAM,
        lw=ALLPHONE_LW,
    )


def _phone_name(name: str) -> str:
    name = re.sub(r"\d", "", name).upper()
    return name if name in PHONES else "SIL"


def _tidy(phones: list[Phone], duration: float) -> tuple[Phone, ...]:
    """Silence filled in at gaps and the ends, neighbouring silences merged, times clipped to the audio."""
    out: list[Phone] = []
    t = 0.0
    for p in phones:
        start, end = max(p.start, t), min(p.end, duration)
        if end <= start:
            continue
        if start > t + 1e-9:
            out.append(Phone("SIL", t, start))
        out.append(Phone(p.phone, start, end, p.word))
        t = end
    if duration > t + 1e-9:
        out.append(Phone("SIL", t, duration))
    merged: list[Phone] = []
    for p in out:
        if merged and p.phone == "SIL" and merged[-1].phone == "SIL":
            merged[-1] = Phone("SIL", merged[-1].start, p.end)
        else:
            merged.append(p)
    return tuple(merged)


# ----------------------------------------------------------------------------------- alignment


def align(audio: Audio, text: str, *, what: str = "--text", workers: int | None = None) -> tuple[Phone, ...]:
    """Phones of ``text`` aligned to ``audio`` (forced alignment, PocketSphinx 5).

    A recording of at most :data:`~facebones.speech.chunks.CHUNK_MAX_S` is one utterance: a word pass
    (``set_align_text``) then a phone pass (``set_alignment``). A longer one is cut at pauses
    (:func:`~facebones.speech.chunks.cut_times`) and each chunk aligned the same way, on its share
    of the words, in worker processes (:func:`_align_chunked`).

    Parameters
    ----------
    audio : Audio
        16 kHz mono (:func:`~facebones.speech.audio.read_audio`).
    text : str
        What is said, in English.
    what : str
        How messages name the transcript.
    workers : int, optional
        Processes for the chunks of a long recording (default: the cores this process may use).

    Returns
    -------
    tuple of Phone
        Covering ``[0, audio.duration]`` without gaps; silence as ``"SIL"``.

    Raises
    ------
    FacebonesError
        Text without an English word, or a transcript that cannot be aligned to the audio.

    Examples
    --------
    >>> from facebones.speech.audio import read_audio
    >>> a = read_audio("tests/data/speech/goforward.wav")  # doctest: +SKIP
    >>> [p.phone for p in align(a, "go forward ten meters") if p.word == "go"]  # doctest: +SKIP
    ['G', 'OW']
    """
    from .chunks import cut_times

    _script_check(text, what)
    tokens = words_of(text)
    dictionary = _dictionary()
    prons = pronounce(tokens, dictionary.lookup, what=what)
    words = [w for w, ph in prons if ph]
    entries: dict[str, list[str]] = {}
    for w, ph in prons:
        if ph and w not in entries:
            entries[w] = dictionary.lines(w) or [f"{w} {' '.join(ph)}"]
    cuts = cut_times(audio)
    if cuts:
        phones = _align_chunked(audio, words, entries, cuts, workers)
        if phones is not None:
            return phones
        _log.info("%s: a chunk could not be aligned; aligning the recording as one utterance", audio.source)
    phones = _align_words(audio.samples, words, entries)
    if phones is None:
        raise FacebonesError(
            f"{audio.source}: the transcript ({count(len(words), 'word')}) cannot be aligned to the "
            f"recording; check that {what} is what is said, or give no transcript to recognise the phones"
        )
    if not any(p.word is not None for p in phones):
        raise FacebonesError(
            f"{audio.source}: no word of the transcript was found in the recording; check {what}"
        )
    return phones


def _entry_lines(words: list[str], entries: dict[str, list[str]]) -> list[str]:
    """The dictionary lines of ``words`` (each word once, in order of first use)."""
    return [line for w in dict.fromkeys(words) for line in entries[w]]


def _align_words(samples: np.ndarray, words: list[str], entries: dict[str, list[str]]):
    """Forced alignment of ``words`` to 16 kHz ``samples`` as one utterance: a word pass then a
    phone pass, with a decoder whose dictionary holds the words' lines only. When the phone pass
    fails after ``set_align_text``'s word pass, both passes are run again on
    :func:`_activate_word_grammar`'s grammar.

    Returns
    -------
    tuple of Phone or None
        Covering the samples (:func:`_tidy`); None when the words cannot be aligned.
    """
    from .audio import RATE

    a = Audio(samples=samples, rate=RATE, source="<chunk>", source_rate=RATE)
    pcm = a.pcm16()
    alignment = None
    for grammar in ("align_text", "words"):
        d = _decoder_with(_entry_lines(words, entries), lm=None)
        try:
            if grammar == "align_text":
                d.set_align_text(" ".join(words))
            else:
                _activate_word_grammar(d, words, entries)
            d.start_utt()
            d.process_raw(pcm, full_utt=True)
            d.end_utt()
            if d.hyp() is None:
                raise RuntimeError("no alignment")
            d.set_alignment()
            d.start_utt()
            d.process_raw(pcm, full_utt=True)
            d.end_utt()
            alignment = d.get_alignment()
        except RuntimeError:
            alignment = None
        if alignment is not None:
            break
    if alignment is None:
        return None
    phones = []
    for word in alignment:
        wname = re.sub(r"\(\d+\)$", "", word.name)
        filler = wname.startswith("<") or wname.startswith("[") or wname.startswith("+")
        for ph in word:
            phones.append(
                Phone(
                    "SIL" if filler else _phone_name(ph.name),
                    ph.start / FRAME_RATE,
                    (ph.start + ph.duration) / FRAME_RATE,
                    None if filler else wname,
                )
            )
    return _tidy(phones, a.duration)


def _activate_word_grammar(decoder, words: list[str], entries: dict[str, list[str]]) -> None:
    """Search ``words`` in order with silence allowed anywhere and their alternative pronunciations:
    ``set_align_text``'s grammar without its sentence-start and -end words. PocketSphinx 5's phone
    pass fails ("Failed to stop utterance processing") when the word pass puts a one-frame ``<s>``
    before a leading silence, as it does on some recordings that start in silence; this grammar has
    no ``<s>``, so the retry aligns them."""
    tr = [(j, j + 1, 1.0, w) for j, w in enumerate(words)]
    _activate_fsg(decoder, "words", len(words), tr, words, entries)


def _activate_fsg(decoder, name: str, final: int, tr: list, words: list[str], entries: dict) -> None:
    """Add and activate PocketSphinx grammar ``name`` (transitions ``tr`` from state 0 to ``final``)
    with silence allowed anywhere and the words' alternative pronunciations, as ``set_align_text``'s."""
    fsg = decoder.create_fsg(name, 0, final, tr)
    fsg.add_silence("<sil>", -1, 1.0)
    for w in dict.fromkeys(words):
        for alt in entries[w][1:]:
            fsg.add_alt(w, alt.split()[0])
    decoder.add_fsg(name, fsg)
    decoder.activate_search(name)


#: The most words a chunk's word pass looks ahead in the transcript per second of the chunk: fast
#: read speech reaches 6-7 syllables per second (Jacewicz et al. 2009) and a word has at least one.
MAX_WORDS_PER_S = 8.0
#: The chunk word pass scores the acoustic model every second 10 ms frame (PocketSphinx's ``ds``,
#: frame downsampling): it only has to tell which words lie before a pause of at least 300 ms, 15
#: frames of 20 ms, and costs 0.6 of the full-rate pass (0.71 s instead of 1.19 s of CPU per minute).
#: The chunks are then aligned at the full rate.
PREFIX_DOWNSAMPLE = 2


def _prefix_words(
    decoder, samples: np.ndarray, words: list[str], entries: dict[str, list[str]]
) -> int | None:
    """How many of ``words`` (from their first) are said in ``samples``: a Viterbi word pass over a
    grammar of the words in order that may end after any of them (a null transition from each word's
    end to the final state), silence and alternative pronunciations allowed as in
    ``set_align_text``'s grammar. None when no path reaches the end."""
    from .audio import RATE

    m = len(words)
    tr: list[tuple] = [(0, 1, 1.0, "<s>")]
    tr += [(j + 1, j + 2, 1.0, w) for j, w in enumerate(words)]
    final = m + 2
    tr += [(j, final, 1.0) for j in range(1, m + 2)]
    tr.append((final, final + 1, 1.0, "</s>"))
    _activate_fsg(decoder, "prefix", final + 1, tr, words, entries)
    pcm = Audio(samples=samples, rate=RATE, source="<chunk>", source_rate=RATE).pcm16()
    try:
        decoder.start_utt()
        decoder.process_raw(pcm, full_utt=True)
        decoder.end_utt()
    except RuntimeError:
        return None
    if decoder.hyp() is None:
        return None
    said = [s.word for s in decoder.seg() if not s.word.startswith(("<", "[", "+"))]
    return len(said)


def _offset(phones, t0: float) -> list[Phone]:
    return [Phone(p.phone, p.start + t0, p.end + t0, p.word) for p in phones]


def _align_chunked(audio: Audio, words: list[str], entries, cuts: list[float], workers: int | None):
    """:func:`align` of a recording cut at ``cuts``, or None when a chunk cannot be aligned.

    The words are shared out chunk by chunk, in order: a word pass over each chunk on a grammar of
    the words not yet placed that may stop after any word (:func:`_prefix_words`) says how many the
    chunk holds; the last chunk takes the rest. This keeps the transcript's order (a repeated
    phrase cannot be placed in the wrong chunk, as matching each chunk against the whole text
    could) and each pass sees one chunk, so cost and memory grow with the length, not faster.
    A chunk whose pass finds no path is merged with the next. Each chunk and its words are then
    aligned as a recording of their own (:func:`_align_words`, the same two passes as a short
    recording) in :func:`~facebones.speech.chunks.chunk_pool`'s workers, submitted as soon as their
    words are known; the chunks' phones, shifted to their start, tile the recording.
    """
    from .audio import RATE
    from .chunks import chunk_pool

    x = audio.samples
    edges = [0, *(int(round(c * RATE)) for c in cuts), len(x)]
    n = len(edges) - 1
    jobs: list[tuple[int, int, object]] = []
    decoder = _decoder_with(_entry_lines(words, entries), lm=None, ds=PREFIX_DOWNSAMPLE)
    with chunk_pool(n, workers) as pool:
        i = 0
        s = edges[0]
        for k in range(n):
            e = edges[k + 1]
            if k == n - 1:
                take = words[i:]
            else:
                look = int(np.ceil((e - s) / RATE * MAX_WORDS_PER_S)) + 2
                got = _prefix_words(decoder, x[s:e], words[i : i + look], entries)
                if got is None:
                    continue  # merged with the next chunk
                take = words[i : i + got]
            job = pool.submit(_align_words, x[s:e], take, {w: entries[w] for w in take}) if take else None
            jobs.append((s, e, job))
            i += len(take)
            s = e
        out: list[Phone] = []
        for s, e, job in jobs:
            if job is None:
                out.append(Phone("SIL", s / RATE, e / RATE))
                continue
            got = job.result()
            if got is None:
                return None
            out.extend(_offset(got, s / RATE))
    if not any(p.word is not None for p in out):
        return None
    return _tidy(out, audio.duration)


def recognise(audio: Audio, *, workers: int | None = None) -> tuple[Phone, ...]:
    """Phones recognised in ``audio`` without a transcript (PocketSphinx allphone search with the
    wheel's English phone trigram).

    A recording longer than :data:`~facebones.speech.chunks.CHUNK_MAX_S` is cut at pauses and the
    chunks recognised in worker processes (``workers``, default the cores this process may use).

    Returns
    -------
    tuple of Phone
        Covering ``[0, audio.duration]``; noise and silence as ``"SIL"``; ``word`` is None.
    """
    from .audio import RATE
    from .chunks import chunk_pool, cut_times

    cuts = cut_times(audio)
    if not cuts:
        return _recognise_samples(audio.samples)
    x = audio.samples
    edges = [0, *(int(round(c * RATE)) for c in cuts), len(x)]
    with chunk_pool(len(edges) - 1, workers) as pool:
        spans = zip(edges[:-1], edges[1:], strict=True)
        jobs = [(s, pool.submit(_recognise_samples, x[s:e])) for s, e in spans]
        out = [p for s, job in jobs for p in _offset(job.result(), s / RATE)]
    return _tidy(out, audio.duration)


def _recognise_samples(samples: np.ndarray) -> tuple[Phone, ...]:
    """Allphone recognition of 16 kHz ``samples`` as one utterance (:func:`_tidy`)."""
    from .audio import RATE

    a = Audio(samples=samples, rate=RATE, source="<chunk>", source_rate=RATE)
    d = _allphone_decoder()
    d.start_utt()
    d.process_raw(a.pcm16(), full_utt=True)
    d.end_utt()
    phones = [
        Phone(_phone_name(s.word), s.start_frame / FRAME_RATE, (s.end_frame + 1) / FRAME_RATE)
        for s in d.seg()
    ]
    return _tidy(phones, a.duration)


# ------------------------------------------------------------------------------------ text only


def text_phones(text: str, *, what: str = "--text") -> tuple[Phone, ...]:
    """Phones of ``text`` timed by Klatt's (1979) duration rules, with no recording.

    Each phone lasts ``MIN + (INH - MIN) * k`` (:data:`KLATT_DURATIONS`) with ``k`` the product of the
    rules that apply: vowels not in a phrase's last word ×0.6, the last vowel before a pause ×1.4,
    vowels of words of more than one syllable ×0.8, consonants not word-initial ×0.85. A 200 ms pause
    at ``, ; : . ! ?``; :data:`TEXT_EDGE_S` of rest at both ends.

    Examples
    --------
    >>> ph = text_phones("map")
    >>> [p.phone for p in ph], round(ph[2].end - ph[2].start, 3)
    (['SIL', 'M', 'AE', 'P', 'SIL'], 0.29)
    """
    _script_check(text, what)
    tokens = words_of(text)
    prons = pronounce(tokens, _dictionary().lookup, what=what)
    # phrase structure: the index of each word's phrase-final status
    items = [(w, ph) for w, ph in prons if ph or w in _BOUNDARY]
    out: list[Phone] = [Phone("SIL", 0.0, TEXT_EDGE_S)]
    t = TEXT_EDGE_S
    n = len(items)
    for i, (w, ph) in enumerate(items):
        if not ph:
            if t > TEXT_EDGE_S and out[-1].phone != "SIL":
                out.append(Phone("SIL", t, t + KLATT_PAUSE_S))
                t += KLATT_PAUSE_S
            continue
        phrase_final = i + 1 >= n or not items[i + 1][1]
        vowels = [j for j, p in enumerate(ph) if p in VOWELS]
        for j, p in enumerate(ph):
            inh, mn = KLATT_DURATIONS[p]
            k = 1.0
            if p in VOWELS:
                if phrase_final and vowels and j == vowels[-1]:
                    k *= KLATT_FINAL_LENGTHENING
                elif not phrase_final:
                    k *= KLATT_NONFINAL_SHORTENING
                if len(vowels) > 1:
                    k *= KLATT_POLYSYLLABIC_SHORTENING
            elif j > 0:
                k *= KLATT_NONINITIAL_CONSONANT
            dur = (mn + (inh - mn) * k) / 1000.0
            out.append(Phone(p, t, t + dur, w))
            t += dur
    if out[-1].phone == "SIL":
        out[-1] = Phone("SIL", out[-1].start, out[-1].start + TEXT_EDGE_S)
        t = out[-1].end
    else:
        out.append(Phone("SIL", t, t + TEXT_EDGE_S))
        t += TEXT_EDGE_S
    return _tidy(out, float(np.round(t, 6)))
