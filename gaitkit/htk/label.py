"""HTK label files and master label files (MLFs), as HLabel reads and writes them.

An HTK transcription is one or more *alternatives* separated by a line
``///``; each alternative is a list of labels, one per line::

    [start [end]] name [score] {aux_name [aux_score]}

Times are integers in 100 ns units (HTK reads them as numbers and writes
them with ``%.0f``); a line may give no time or only the start.  The names
after the first (with their optional scores) are the *auxiliary* labels:
the higher levels of a multi-level transcription, written on the line of
the first lower-level label they span (HVite ``-f`` writes the model name
beside the first state of each model).  A score column is written with
``%f`` when any label of the alternative has a non-zero score in it (HTK's
rule), so a missing score in such a column is written as ``0.000000``.

An MLF (``#!MLF!#``) holds a sequence of entries, each a quoted pattern
followed either by an immediate transcription ended by a line holding
only ``.``, or by ``->`` (simple) / ``=>`` (full) and a quoted
sub-directory in which to look for the label file.  Patterns use ``*``
(any string, ``/`` included) and ``?`` (any one character); ``%`` is an
ordinary character there, as in HTK's ``DoMatch`` (it is a wildcard only in
speaker masks, see :func:`mask_match`).  A data file's labels are found as
HTK's tools find them (:func:`label_file_name`, :func:`find_labels`): the
label file name is made from the data file name (directory replaced by the
label directory ``-L``, extension by the label extension ``-X``), matched
against every loaded MLF entry in order, and opened directly when no entry
matches.

Reading is strict where HTK would silently misread: every error is an
:class:`~gaitkit.errors.HTKFormatError` naming the file, the line and the
column.  Names are bytes in HTK; here they are ``str`` decoded as UTF-8
(undecodable bytes kept with ``surrogateescape``) and written back with
HTK's escapes (``\\ooo`` octal for bytes that are not printable ASCII).

Where gaitkit and HTK differ, on purpose:

* HTK accepts, and gaitkit refuses: a last MLF entry without its ``.``;
  text outside entries (HTK ignores lines without quotes there); an entry
  line that is really the next entry's pattern (a lost ``.``: a lone quoted
  string holding ``*``, ``?`` or ``/`` or ending ``.lab``/``.rec``, or a
  ``->``/``=>`` line); ``.`` with spaces around it (HTK reads a label named
  ``.`` and runs on into the next entries); an unquoted label name
  beginning with a digit (the HTK book forbids it; HTK reads ``12x34`` as a
  name); ``start > end``; negative times; numbers ``sscanf`` would read only
  in part (``1-2``); a quoted string running over a line end.
* HTK refuses as gaitkit does: text after a blank line inside a
  transcription ("Junk at end of HTK transcription"), ``///`` first.
* A final ``.`` without a line break ends the entry (HTK would read a
  label named ``.``).
* The writer quotes or escapes names HTK would write unreadably (white
  space, names that look like numbers, ``///``, ``.``).
* HLabel starts each MLF search at the entry after the one last found, so
  with several entries matching one name HTK's answer depends on the order
  of earlier look-ups; gaitkit always returns the first match in file order
  (the same answer whenever one entry matches).
* ``->``/``=>`` sub-directories are relative to the working directory, as
  in HTK.
"""
from __future__ import annotations

import math
import os
import re
import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, HTKFormatError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk._text import Ctx as _Ctx
from gaitkit.htk._text import WS, iter_words

__all__ = [
    "AuxLabel",
    "Label",
    "Transcription",
    "MLF",
    "MLFEntry",
    "LabelNotFoundError",
    "HTK_TIME_UNITS_PER_SECOND",
    "seconds_to_htk",
    "htk_to_seconds",
    "parse_transcription",
    "format_transcription",
    "read_lab",
    "write_lab",
    "read_mlf",
    "parse_mlf",
    "write_mlf",
    "format_mlf",
    "pattern_match",
    "mask_match",
    "label_file_name",
    "find_labels",
]

#: HTK times are integers in 100 ns units.
HTK_TIME_UNITS_PER_SECOND = 10_000_000

MLF_HEADER = "#!MLF!#"
_F32 = struct.Struct("f")
LEVEL_SEPARATOR = "///"


def seconds_to_htk(seconds: float) -> int:
    """Seconds to HTK's 100 ns units, rounded to the nearest integer.

    Never truncated: ``int(1e7 * 0.57)`` would give ``5699999``.

    >>> seconds_to_htk(0.57)
    5700000
    >>> seconds_to_htk(1 / 30)
    333333
    """
    value = float(seconds) * HTK_TIME_UNITS_PER_SECOND
    if not math.isfinite(value):
        raise UsageError(f"time must be finite, got {seconds!r} s")
    return int(round(value))


def htk_to_seconds(units: int) -> float:
    """HTK's 100 ns units to seconds (float64)."""
    return int(units) / HTK_TIME_UNITS_PER_SECOND


def _float32(value: float) -> float:
    """`value` rounded to float32 (HTK holds label scores as ``float``); may be inf."""
    try:
        return _F32.unpack(_F32.pack(value))[0]
    except OverflowError:
        return math.copysign(math.inf, value)


# ---------------------------------------------------------------- values


@dataclass(frozen=True)
class AuxLabel:
    """An auxiliary (higher-level) label on a label line.

    Parameters
    ----------
    name : str
    score : float, optional
        Log-domain score as HTK writes it (``None`` = not given).
    """

    name: str
    score: float | None = None

    def __post_init__(self):
        _check_name(self.name)
        if self.score is not None:
            object.__setattr__(self, "score", _check_score(self.score))


@dataclass(frozen=True)
class Label:
    """One labelled segment: a line of an HTK label file.

    Parameters
    ----------
    start, end : int or None
        Start and end times in 100 ns units (``None`` when the file gives
        none; ``end`` may only be given with ``start``).  ``start <= end``.
    name : str
        The label name (a model, state ``L[2]``, or word name).
    score : float, optional
        The score (HVite writes the log likelihood); ``None`` = not given.
    aux : tuple of AuxLabel
        The auxiliary labels of the higher levels on this line.  Items may
        be given as :class:`AuxLabel`, ``(name, score)`` pairs or names.

    Examples
    --------
    >>> Label(0, 333333, "L[2]", 186.733063, aux=["L"])
    Label(start=0, end=333333, name='L[2]', score=186.733063, aux=(AuxLabel(name='L', score=None),))
    """

    start: int | None
    end: int | None
    name: str
    score: float | None = None
    aux: tuple[AuxLabel, ...] = field(default=())

    def __post_init__(self):
        start = _check_time(self.start, "start")
        end = _check_time(self.end, "end")
        if start is None and end is not None:
            raise UsageError(f"label {self.name!r}: an end time needs a start time")
        if start is not None and end is not None and start > end:
            raise UsageError(f"label {self.name!r}: start {start} > end {end}")
        _check_name(self.name)
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        if self.score is not None:
            object.__setattr__(self, "score", _check_score(self.score))
        object.__setattr__(self, "aux", tuple(_as_aux(a) for a in self.aux))

    @classmethod
    def from_seconds(cls, start: float | None, end: float | None, name: str,
                     score: float | None = None, aux=()) -> "Label":
        """A label with times given in seconds (rounded to 100 ns)."""
        return cls(None if start is None else seconds_to_htk(start),
                   None if end is None else seconds_to_htk(end),
                   name, score, aux)

    @property
    def start_seconds(self) -> float | None:
        """The start time in seconds (``None`` when not given)."""
        return None if self.start is None else htk_to_seconds(self.start)

    @property
    def end_seconds(self) -> float | None:
        """The end time in seconds (``None`` when not given)."""
        return None if self.end is None else htk_to_seconds(self.end)

    @property
    def duration(self) -> int | None:
        """``end - start`` in 100 ns units (``None`` when a time is missing)."""
        if self.start is None or self.end is None:
            return None
        return self.end - self.start


def _check_time(value, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise UsageError(f"label {what} time must be an int in 100 ns units, "
                         f"got {value!r} (use Label.from_seconds for seconds)")
    value = int(value)
    if value < 0:
        raise UsageError(f"label {what} time must be >= 0, got {value}")
    return value


def _check_name(name) -> None:
    if not isinstance(name, str) or name == "":
        raise UsageError(f"a label name must be a non-empty str, got {name!r}")
    if "\n" in name or "\r" in name:
        raise UsageError(f"a label name cannot hold a line break: {name!r}")


def _check_score(score) -> float:
    if isinstance(score, bool):
        raise UsageError(f"a label score must be a number, got {score!r}")
    try:
        value = float(score)
    except (TypeError, ValueError):
        raise UsageError(f"a label score must be a number, got {score!r}") from None
    if not math.isfinite(value):
        raise UsageError(f"a label score must be finite, got {score!r}")
    return value


def _as_aux(item) -> AuxLabel:
    if isinstance(item, AuxLabel):
        return item
    if isinstance(item, str):
        return AuxLabel(item)
    if isinstance(item, tuple) and len(item) == 2:
        return AuxLabel(item[0], item[1])
    raise UsageError(f"an auxiliary label is an AuxLabel, a name or a "
                     f"(name, score) pair, got {item!r}")


@dataclass(frozen=True)
class Transcription:
    """An HTK transcription: alternatives, each a list of labels.

    Parameters
    ----------
    alternatives : sequence of sequence of Label
        The label lists separated by ``///`` in the file (usually one).

    Notes
    -----
    Levels are held as HTK holds them: the labels of level 0 are the lines,
    the higher levels are the auxiliary labels (:attr:`Label.aux`); see
    :meth:`level` and :meth:`from_levels`.
    """

    alternatives: tuple[tuple[Label, ...], ...] = ()

    def __post_init__(self):
        alts = []
        for alt in self.alternatives:
            if isinstance(alt, Label):
                raise UsageError("Transcription takes a sequence of label lists; "
                                 "use Transcription.from_labels(labels)")
            alt = tuple(alt)
            for lab in alt:
                if not isinstance(lab, Label):
                    raise UsageError(f"a label list holds Label objects, got {lab!r}")
            alts.append(alt)
        object.__setattr__(self, "alternatives", tuple(alts))

    @classmethod
    def from_labels(cls, labels: Iterable[Label]) -> "Transcription":
        """A transcription of one alternative."""
        return cls((tuple(labels),))

    @classmethod
    def from_levels(cls, levels: Sequence[Sequence[Label]]) -> "Transcription":
        """Merge separate level lists into one multi-level alternative.

        Parameters
        ----------
        levels : sequence of sequence of Label
            ``levels[0]`` are the lines (e.g. states); each label of
            ``levels[k]`` (e.g. models, then words) becomes auxiliary label
            ``k`` of the level-0 line starting at its start time, as HVite
            ``-f -m`` writes them.  Its end must be the end of a level-0
            line, and a level-``k`` label needs a level-``k-1`` label
            starting at the same time.

        Returns
        -------
        Transcription
        """
        if not levels:
            return cls(((),))
        base = [lab for lab in levels[0]]
        if any(lab.aux for lab in base):
            raise UsageError("from_levels: level-0 labels must not carry aux labels")
        by_start = {}
        for i, lab in enumerate(base):
            if lab.start is None:
                raise UsageError("from_levels: level-0 labels need times")
            by_start.setdefault(lab.start, i)
        ends = {lab.end for lab in base}
        aux = [[] for _ in base]
        for k, level in enumerate(levels[1:], start=1):
            for lab in level:
                i = by_start.get(lab.start)
                if i is None or lab.end not in ends:
                    raise UsageError(f"from_levels: level {k} label {lab.name!r} "
                                     f"[{lab.start}, {lab.end}] does not start and "
                                     f"end on level-0 boundaries")
                if len(aux[i]) != k - 1:
                    raise UsageError(f"from_levels: level {k} label {lab.name!r} at "
                                     f"{lab.start} has no level {k - 1} label there")
                aux[i].append(AuxLabel(lab.name, lab.score))
        lines = [Label(lab.start, lab.end, lab.name, lab.score, tuple(a))
                 for lab, a in zip(base, aux)]
        return cls((tuple(lines),))

    @property
    def labels(self) -> list[Label]:
        """The labels of the first alternative (an empty list if none)."""
        return list(self.alternatives[0]) if self.alternatives else []

    @property
    def num_levels(self) -> int:
        """1 + the largest number of auxiliary labels on any line."""
        most = 0
        for alt in self.alternatives:
            for lab in alt:
                most = max(most, len(lab.aux))
        return 1 + most

    def level(self, level: int = 0, alternative: int = 0) -> list[Label]:
        """The labels of one level, as HTK's ``TRANSLEV`` filter gives them.

        Level 0 is the lines themselves (without their aux labels); level
        ``k > 0`` is aux label ``k``: each starts at its line's start and
        ends at the end of the last line before the next line carrying a
        level-``k`` label (HLabel's ``AuxLabEndTime``).
        """
        if level < 0:
            raise UsageError(f"level must be >= 0, got {level}")
        alt = self.alternatives[alternative] if self.alternatives else ()
        if level == 0:
            return [Label(lab.start, lab.end, lab.name, lab.score) for lab in alt]
        out = []
        for i, lab in enumerate(alt):
            if len(lab.aux) < level:
                continue
            j = i
            while j + 1 < len(alt) and len(alt[j + 1].aux) < level:
                j += 1
            aux = lab.aux[level - 1]
            end = alt[j].end if lab.start is not None else None
            out.append(Label(lab.start, end, aux.name, aux.score))
        return out


# ---------------------------------------------------------------- lexing


_WS = WS.encode("ascii")
_INT_RE = re.compile(rb"[+-]?[0-9]+")
_BAD_OCTAL = "bad octal escape: '\\' and a digit must be followed by three octal digits"
_BIG_OCTAL = "octal escape \\{digits} is larger than a byte"


_NUMERIC_RE = re.compile(rb"[0-9]|[0-9+-][0-9.eE+-]*[0-9]")


def _is_numeric(raw: bytes) -> bool:
    """HLabel's ``IsNumeric``: a token HTK reads as a number.

    First character a digit or sign, last a digit, the others digits,
    ``.``, signs or ``e``/``E``.
    """
    return _NUMERIC_RE.fullmatch(raw) is not None


def _decode(raw: bytes) -> str:
    return raw.decode("utf-8", "surrogateescape")


def _tokens(line: bytes, lineno: int, ctx: _Ctx):
    """The tokens of one line, ``(is_number, value, column, raw, quoted)``, in turn.

    Strings follow HShell's ``ReadString``: a token starting with ``"`` or
    ``'`` runs to the matching quote (on the same line here), otherwise to
    the next white space; ``\\c`` is the character c and ``\\ooo`` an octal
    byte in both.  An unquoted token is a number when HLabel's
    ``IsNumeric`` says so.

    A generator: each token is made when the parser asks for it, so a
    50 MB line with a mistake near its start fails there, without first
    holding a Python tuple for every token of the line (some 50 times
    the line's size).
    """
    if b"\\" not in line and b'"' not in line and b"'" not in line:
        yield from _plain_tokens(line, lineno, ctx)
        return
    words = iter_words(line.decode("latin-1"), lineno, ctx, bad_octal=_BAD_OCTAL,
                       big_octal=_BIG_OCTAL)
    for text, quoted, col in words:
        raw = text.encode("latin-1")
        if not quoted and _is_numeric(raw):
            yield (True, _number(raw, lineno, col, ctx), col, raw, False)
        else:
            if not quoted and raw[:1].isdigit():
                raise ctx.error(f"malformed number {_decode(raw)!r} (a label name "
                                f"must not begin with a digit)", lineno, col)
            yield (False, _decode(raw), col, raw, quoted)


_PLAIN_TOKEN = re.compile(rb"[^ \t\v\f]+")


def _plain_tokens(line: bytes, lineno: int, ctx: _Ctx):
    """:func:`_tokens` for a line without quotes or escapes (the usual case)."""
    for m in _PLAIN_TOKEN.finditer(line):
        raw = m.group()
        col = m.start() + 1
        if _is_numeric(raw):
            yield (True, _number(raw, lineno, col, ctx), col, raw, False)
        else:
            if raw[:1].isdigit():
                raise ctx.error(f"malformed number {_decode(raw)!r} (a label name "
                                f"must not begin with a digit)", lineno, col)
            yield (False, _decode(raw), col, raw, False)


class _Cursor:
    """One token of look-ahead over :func:`_tokens` (``tok`` is None at the end)."""

    __slots__ = ("_it", "tok", "last")

    def __init__(self, tokens):
        self._it = tokens
        self.last = None
        self.tok = next(tokens, None)

    def take(self):
        self.last = self.tok
        self.tok = next(self._it, None)
        return self.last


def _number(raw: bytes, lineno: int, col: int, ctx: _Ctx):
    if _INT_RE.fullmatch(raw):
        return int(raw)
    try:
        value = float(raw)
    except ValueError:
        raise ctx.error(f"malformed number {raw.decode('ascii')!r}", lineno, col) from None
    if not math.isfinite(value):
        raise ctx.error(f"number {raw.decode('ascii')!r} is out of range", lineno, col)
    return value


def _time(value, lineno, col, ctx, what):
    if value < 0:
        raise ctx.error(f"negative {what} time {value}", lineno, col)
    t = int(round(value))
    return t


def _score(tok, lineno, ctx) -> float:
    value = float(tok[1])
    if not math.isfinite(_float32(value)):
        raise ctx.error(f"score {tok[3].decode()} is out of the range of HTK's "
                        f"(float32) scores", lineno, tok[2])
    return value


#: HLabel keeps the auxiliary labels of a line in arrays of 100 and stops
#: at the 99th ("Too many auxiliary fields in label file").
MAX_AUX_LABELS = 98


def _parse_line(cur: _Cursor, lineno, ctx) -> Label:
    """One label line (HLabel's ``LoadHTKList`` body), from its tokens."""
    start = end = None
    start_col = None
    if cur.tok[0]:
        tok = cur.take()
        start = _time(tok[1], lineno, tok[2], ctx, "start")
        start_col = tok[2]
        if cur.tok is not None and cur.tok[0]:
            tok = cur.take()
            end = _time(tok[1], lineno, tok[2], ctx, "end")
    if cur.tok is None:
        raise ctx.error("label name expected after the times", lineno,
                        cur.last[2] + len(cur.last[3]))
    if cur.tok[0]:
        raise ctx.error(f"label name expected, found the number {cur.tok[3].decode()!r} "
                        f"(at most two times may precede a name)", lineno, cur.tok[2])
    if start is not None and end is not None and start > end:
        raise ctx.error(f"start time {start} > end time {end}", lineno, start_col)
    tok = cur.take()
    name = tok[1]
    if name == "":
        raise ctx.error("empty label name", lineno, tok[2])
    score = None
    if cur.tok is not None and cur.tok[0]:
        score = _score(cur.take(), lineno, ctx)
    aux = []
    while cur.tok is not None:
        tok = cur.take()
        if tok[0]:
            raise ctx.error(f"auxiliary label name expected, found the number "
                            f"{tok[3].decode()!r}", lineno, tok[2])
        if tok[1] == "":
            raise ctx.error("empty auxiliary label name", lineno, tok[2])
        if len(aux) == MAX_AUX_LABELS:
            raise ctx.error(f"more than {MAX_AUX_LABELS} auxiliary labels on one line "
                            f"(HTK's limit)", lineno, tok[2])
        aux_score = None
        if cur.tok is not None and cur.tok[0]:
            aux_score = _score(cur.take(), lineno, ctx)
        aux.append(_new(AuxLabel, name=tok[1], score=aux_score))
    return _new(Label, start=start, end=end, name=name, score=score, aux=tuple(aux))


def _new(cls, **fields):
    """A frozen value built from fields the parser has already checked."""
    obj = object.__new__(cls)
    for key, value in fields.items():
        object.__setattr__(obj, key, value)
    return obj


def _parse_lines(lines: Sequence[bytes], first_lineno: int, ctx: _Ctx) -> Transcription:
    """A transcription from its lines (no line terminators)."""
    alternatives: list[list[Label]] = []
    current: list[Label] | None = None
    blank_at = None
    for offset, line in enumerate(lines):
        lineno = first_lineno + offset
        cur = _Cursor(_tokens(line, lineno, ctx))
        first = cur.tok
        if first is None:
            if blank_at is None:
                blank_at = lineno
            continue
        if blank_at is not None:
            raise ctx.error(f"text after the blank line {blank_at} (HTK ends a "
                            f"transcription at a blank line)", lineno, first[2])
        is_word = not first[0] and not first[4]
        if is_word and first[3] in (b"///", b"."):
            cur.take()
            alone = cur.tok is None
            if first[3] == b"///":
                if not alone:
                    raise ctx.error("the alternative separator '///' must stand alone "
                                    "on its line", lineno, cur.tok[2])
                if current is None:
                    raise ctx.error("the alternative separator '///' comes before any "
                                    "label", lineno, first[2])
                current = []
                alternatives.append(current)
                continue
            if alone:
                raise ctx.error("'.' line outside a master label file entry "
                                "(or with spaces around it)", lineno, first[2])
            # a label named '.' followed by more: parse the line from its start
            cur = _Cursor(_tokens(line, lineno, ctx))
        if current is None:
            current = []
            alternatives.append(current)
        current.append(_parse_line(cur, lineno, ctx))
    return Transcription(tuple(tuple(a) for a in alternatives))


def _split_lines(data: bytes) -> list[bytes]:
    """Lines without terminators; ``\\n``, ``\\r\\n`` and ``\\r`` end a line."""
    return data.splitlines()


def parse_transcription(text: str | bytes, path=None, *, first_line: int = 1) -> Transcription:
    """Parse the text of an HTK label file.

    Parameters
    ----------
    text : str or bytes
    path : str, optional
        Named in errors.
    first_line : int
        Line number of the text's first line (for errors).
    """
    data = text.encode("utf-8", "surrogateescape") if isinstance(text, str) else bytes(text)
    return _parse_lines(_split_lines(data), first_line, _Ctx(path))


def read_lab(path) -> Transcription:
    """Read an HTK label file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Transcription

    Raises
    ------
    HTKFormatError
        With line and column, for anything HTK would not read as a label
        file (or would misread), including an MLF given as a label file.
    """
    with open(path, "rb") as f:
        data = f.read()
    lines = _split_lines(data)
    if lines and lines[0].strip() == MLF_HEADER.encode():
        raise HTKFormatError("this is a master label file (#!MLF!#), read it with "
                             "read_mlf", path, line=1, column=1)
    return _parse_lines(lines, 1, _Ctx(path))


# ---------------------------------------------------------------- writing


_NEEDS_QUOTES = re.compile(r"\s")


def _write_name(name: str) -> str:
    """A name as HShell's ``WriteString`` writes it, readable back.

    Like HTK: a name starting with ``"`` is put in single quotes, one
    starting with ``'`` in double quotes; ``\\`` and the quote are escaped;
    bytes that are not printable ASCII become ``\\ooo``.  Beyond HTK (whose
    output would be misread there): white space is written as ``\\040``
    etc., and names HTK would read as numbers, as ``///`` or ``.``, or
    beginning with a digit, are double-quoted.
    """
    raw = name.encode("utf-8", "surrogateescape")
    quote = None
    if raw[:1] == b'"':
        quote = "'"
    elif raw[:1] == b"'":
        quote = '"'
    elif _is_numeric(raw) or raw in (b"///", b".") or raw[:1].isdigit():
        quote = '"'
    out = []
    for c in raw:
        ch = chr(c)
        if ch == "\\" or (quote is not None and ch == quote):
            out.append("\\" + ch)
        elif 33 <= c <= 126 or (c == 32 and quote is not None):
            out.append(ch)
        else:
            out.append("\\%03o" % c)
    body = "".join(out)
    return body if quote is None else quote + body + quote


def _score_text(score: float) -> str:
    value = _float32(score)
    if not math.isfinite(value):
        raise UsageError(f"score {score!r} does not fit HTK's float")
    return "%f" % value


def format_transcription(transcription: "Transcription | Sequence[Label]") -> str:
    """The text HTK's ``SaveHTKLabels`` writes for a transcription."""
    if not isinstance(transcription, Transcription):
        transcription = Transcription.from_labels(transcription)
    parts = []
    alts = transcription.alternatives
    for a, alt in enumerate(alts):
        n_aux = max((len(lab.aux) for lab in alt), default=0)
        has_score = [False] * (n_aux + 1)
        for lab in alt:
            if lab.score is not None and _float32(lab.score) != 0.0:
                has_score[0] = True
            for j, aux in enumerate(lab.aux, start=1):
                if aux.score is not None and _float32(aux.score) != 0.0:
                    has_score[j] = True
        for lab in alt:
            fields = []
            if lab.start is not None:
                fields.append("%d " % lab.start)
                if lab.end is not None:
                    fields.append("%d " % lab.end)
            fields.append(_write_name(lab.name))
            if has_score[0]:
                fields.append(" " + _score_text(lab.score or 0.0))
            for j, aux in enumerate(lab.aux, start=1):
                fields.append(" " + _write_name(aux.name))
                if has_score[j]:
                    fields.append(" " + _score_text(aux.score or 0.0))
            fields.append("\n")
            parts.append("".join(fields))
        if a < len(alts) - 1:
            parts.append(LEVEL_SEPARATOR + "\n")
    return "".join(parts)


def write_lab(path, transcription: "Transcription | Sequence[Label]") -> None:
    """Write an HTK label file exactly as HTK's ``LSave`` does (atomically)."""
    text = format_transcription(transcription)
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8", "surrogateescape"))


# ---------------------------------------------------------------- patterns


def _glob_regex(pattern: str, percent: bool = False) -> re.Pattern:
    parts = []
    for ch in pattern:
        if ch == "*":
            parts.append(".*")
        elif ch == "?":
            parts.append(".")
        elif ch == "%" and percent:
            parts.append("(.)")
        else:
            parts.append(re.escape(ch))
    return re.compile("".join(parts), re.DOTALL)


def pattern_match(name: str, pattern: str) -> bool:
    """HTK's ``DoMatch``: ``*`` matches any string (``/`` too), ``?`` one character.

    >>> pattern_match("param/USER_D_A/x.lab", "*/x.lab")
    True
    >>> pattern_match("x.lab", "*/x.lab")
    False
    """
    return _glob_regex(pattern).fullmatch(name) is not None


def mask_match(mask: str, name: str) -> str | None:
    """HTK's ``MaskMatch`` (speaker masks, e.g. HERest ``-h``).

    ``*`` and ``?`` as in :func:`pattern_match`; each ``%`` matches one
    character, and the characters matched by the ``%`` s, in order, are
    returned (the speaker name).  ``None`` when `name` does not match.

    >>> mask_match("*/%%%_*.htk", "data/spk_001.htk")
    'spk'
    """
    m = _glob_regex(mask, percent=True).fullmatch(name)
    if m is None:
        return None
    return "".join(m.groups())


# ---------------------------------------------------------------- MLFs


class LabelNotFoundError(GaitkitError, LookupError):
    """No MLF entry matches a label file name and the file does not exist."""


@dataclass(frozen=True)
class MLFEntry:
    """One entry of a master label file.

    Attributes
    ----------
    pattern : str
        The pattern as written between the quotes.
    kind : {"immediate", "simple", "full"}
        An immediate transcription, a ``->`` (simple) or ``=>`` (full)
        sub-directory search.
    transcription : Transcription or None
        The immediate transcription.
    subdir : str or None
        The sub-directory of a search entry.
    line : int
        Line of the pattern in the MLF (1-based).
    """

    pattern: str
    kind: str
    transcription: Transcription | None = None
    subdir: str | None = None
    line: int = 0

    def matches(self, label_name: str) -> bool:
        """Whether this entry's pattern matches `label_name` as HTK decides.

        Like HLabel: a pattern ``*/name`` without other wildcards matches
        any label file name whose last path component is ``name`` (also a
        name without a directory); other patterns with wildcards use
        :func:`pattern_match`; patterns without wildcards compare equal.
        """
        kind = _pattern_kind(self.pattern)
        if kind == "anypath":
            return label_name.rsplit("/", 1)[-1] == self.pattern[2:]
        if kind == "fixed":
            return label_name == self.pattern
        return pattern_match(label_name, self.pattern)


def _pattern_kind(pattern: str) -> str:
    """HLabel's ``ClassifyMLFPattern``: "fixed", "anypath" or "general"."""
    if "?" in pattern:
        return "general"
    if "*" not in pattern:
        return "fixed"
    if len(pattern) <= 2 or not pattern.startswith("*/"):
        return "general"
    if "*" in pattern[2:]:
        return "general"
    return "anypath"


class MLF:
    """A master label file: its entries in file order, with HTK's lookup.

    Parameters
    ----------
    entries : sequence of MLFEntry
    path : str, optional
        The file the entries came from.
    """

    def __init__(self, entries: Iterable[MLFEntry], path=None):
        self.entries: tuple[MLFEntry, ...] = tuple(entries)
        self.path = None if path is None else os.fspath(path)
        self._fixed: dict[str, int] = {}
        self._anypath: dict[str, int] = {}
        self._general: list[int] = []
        for i, e in enumerate(self.entries):
            kind = _pattern_kind(e.pattern)
            if kind == "fixed":
                self._fixed.setdefault(e.pattern, i)
            elif kind == "anypath":
                self._anypath.setdefault(e.pattern[2:], i)
            else:
                self._general.append(i)

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self):
        return iter(self.entries)

    def __repr__(self) -> str:
        return f"MLF({len(self.entries)} entries, path={self.path!r})"

    def matching(self, label_name: str) -> list[MLFEntry]:
        """Every entry whose pattern matches `label_name`, in file order."""
        return [e for e in self.entries if e.matches(label_name)]

    def first_match(self, label_name: str) -> MLFEntry | None:
        """The first entry (in file order) whose pattern matches, or ``None``."""
        i = self._first_index(label_name)
        return None if i is None else self.entries[i]

    def _first_index(self, label_name: str) -> int | None:
        best = None
        i = self._fixed.get(label_name)
        if i is not None:
            best = i
        i = self._anypath.get(label_name.rsplit("/", 1)[-1])
        if i is not None and (best is None or i < best):
            best = i
        for i in self._general:
            if best is not None and i > best:
                break
            if pattern_match(label_name, self.entries[i].pattern):
                best = i
                break
        return best

    def immediate(self) -> dict[str, Transcription]:
        """The immediate entries as ``{pattern: transcription}`` (first wins)."""
        out = {}
        for e in self.entries:
            if e.kind == "immediate":
                out.setdefault(e.pattern, e.transcription)
        return out

    def lookup(self, data_path, label_ext: str | None = "lab",
               label_dir: str | None = None) -> Transcription:
        """The transcription of a data file, found through this MLF.

        Parameters
        ----------
        data_path : str or os.PathLike
            The data (parameter) file, as given in the script file.
        label_ext : str or None
            The label file extension (HTK's ``-X``, default ``lab``);
            ``None`` keeps the data file's own extension.
        label_dir : str, optional
            HTK's ``-L``: the directory replacing the data file's.

        Returns
        -------
        Transcription

        Raises
        ------
        LabelNotFoundError
            When no entry leads to a transcription (the direct open of the
            label file that HTK tries last is :func:`find_labels`'s job).
        """
        name = label_file_name(data_path, label_dir=label_dir, label_ext=label_ext)
        found = _search([self], name)
        if found is None:
            raise LabelNotFoundError(f"no entry of {self.path or 'the MLF'} gives "
                                     f"labels for {name!r}")
        return found


def _search(mlfs: Sequence[MLF], name: str) -> Transcription | None:
    """HLabel's ``OpenLabFile`` over loaded MLFs (without the direct open)."""
    for mlf in mlfs:
        start = mlf._first_index(name)
        if start is None:
            continue
        if mlf.entries[start].kind == "immediate":
            return mlf.entries[start].transcription
        # A search entry: try it and every later matching entry, in order.
        for e in mlf.entries[start:]:
            if not e.matches(name):
                continue
            if e.kind == "immediate":
                return e.transcription
            for candidate in _subdir_candidates(name, e.subdir, e.kind == "full"):
                if os.path.isfile(candidate):
                    return read_lab(candidate)
    return None


def _subdir_candidates(name: str, subdir: str, full: bool) -> list[str]:
    """The files HLabel's ``SplitPath`` tries for a ``->`` / ``=>`` entry.

    ``->``: ``subdir/file``.  ``=>``: ``subdir/file``, ``subdir/d1/file``,
    ``subdir/d2/d1/file``, ... up the label file name's directories.
    """
    sep = "" if subdir.endswith("/") else "/"
    parts = name.split("/")
    base = parts[-1]
    dirs = [p for p in parts[:-1]]
    out = [subdir + sep + base]
    if full:
        tail = base
        for d in reversed(dirs):
            if d == "":
                break
            tail = d + "/" + tail
            out.append(subdir + sep + tail)
    return out


def label_file_name(data_path, label_dir: str | None = None,
                    label_ext: str | None = "lab") -> str:
    """The label file name an HTK tool makes for a data file (HShell's ``MakeFN``).

    The data file's extension is replaced by `label_ext` and, when
    `label_dir` is given (``-L``), its directory by `label_dir`.

    >>> label_file_name("param/USER_D_A/take.htk")
    'param/USER_D_A/take.lab'
    >>> label_file_name("param/USER_D_A/take.htk", label_dir="*", label_ext="rec")
    '*/take.rec'
    """
    data_path = os.fspath(data_path)
    slash = data_path.rfind("/")
    directory, name = data_path[:slash + 1], data_path[slash + 1:]
    dot = name.rfind(".")
    base = name if dot < 0 else name[:dot]
    ext = name[dot + 1:] if (label_ext is None and dot >= 0) else (label_ext or "")
    if label_dir is not None:
        directory = label_dir
        if directory and not directory.endswith("/"):
            directory += "/"
    return directory + base + ("." + ext if ext else "")


def find_labels(data_path, mlfs: Sequence = (), label_dir: str | None = None,
                label_ext: str | None = "lab") -> Transcription:
    """A data file's transcription, found in HTK's order.

    The label file name (:func:`label_file_name`) is matched against every
    entry of the MLFs (``-I``, in the order given); an immediate entry is
    returned, a ``->``/``=>`` entry searched in its sub-directory (a failed
    search goes on with the next matching entry); when nothing is found the
    label file itself is read.

    Parameters
    ----------
    data_path : str or os.PathLike
    mlfs : sequence of MLF or path
        Paths are read with :func:`read_mlf`.
    label_dir : str, optional
        ``-L``.
    label_ext : str or None
        ``-X`` (default ``lab``).

    Raises
    ------
    LabelNotFoundError
        When neither an MLF nor the file system has the labels.
    HTKFormatError
        When the label file found is malformed.
    """
    loaded = [m if isinstance(m, MLF) else read_mlf(m) for m in mlfs]
    name = label_file_name(data_path, label_dir=label_dir, label_ext=label_ext)
    found = _search(loaded, name)
    if found is not None:
        return found
    if os.path.isfile(name):
        return read_lab(name)
    where = ", ".join(m.path or "<MLF>" for m in loaded) or "no MLF"
    raise LabelNotFoundError(f"cannot find labels {name!r} for {os.fspath(data_path)!r} "
                             f"(searched {where}, then the file itself)")


_ENTRY_RE = re.compile(rb'"([^"]*)"[ \t]*(?:(->|=>)[ \t]*"([^"]*)")?[ \t]*')


def _entry_header(line: bytes, lineno: int, ctx: _Ctx):
    """Parse a pattern line: ``"pat"``, ``"pat" -> "dir"``, ``"pat" => "dir"``."""
    stripped = line.lstrip(_WS)
    col = len(line) - len(stripped) + 1
    if not stripped.startswith(b'"'):
        raise ctx.error(f"expected a quoted pattern (\"...\") to start an MLF entry, "
                        f"found {_decode(stripped[:20])!r}", lineno, col)
    if stripped.count(b'"') < 2:
        raise ctx.error("unterminated pattern quote", lineno, col)
    m = _ENTRY_RE.match(stripped)
    if m is None or m.end() != len(stripped):
        pos = m.end() if m is not None else stripped.index(b'"', 1) + 1
        rest = stripped[pos:]
        if rest.lstrip(_WS)[:2] in (b"->", b"=>"):
            raise ctx.error("missing or unterminated quoted sub-directory after "
                            f"{_decode(rest.lstrip(_WS)[:2])}", lineno, col + pos)
        raise ctx.error(f"unexpected text after the pattern: {_decode(rest[:20])!r}",
                        lineno, col + pos)
    pattern = _decode(m.group(1))
    if pattern == "":
        raise ctx.error("empty pattern", lineno, col)
    if m.group(2) is None:
        return pattern, "immediate", None
    subdir = _decode(m.group(3))
    if subdir == "":
        raise ctx.error("empty sub-directory", lineno, col)
    return pattern, ("simple" if m.group(2) == b"->" else "full"), subdir


def _looks_like_pattern_line(line: bytes) -> bool:
    """An entry line that is really the next entry's pattern (a '.' was lost)."""
    s = line.strip(_WS)
    if not (s.startswith(b'"') and s.count(b'"') >= 2):
        return False
    m = _ENTRY_RE.fullmatch(s)
    if m is None:
        return False
    if m.group(2) is not None:
        return True
    text = m.group(1)
    return any(c in text for c in b"*?/") or text.endswith((b".lab", b".rec"))


def parse_mlf(data: str | bytes, path=None) -> MLF:
    """Parse the text of a master label file (see :func:`read_mlf`)."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogateescape")
    ctx = _Ctx(path)
    lines = _split_lines(data)
    if not lines or lines[0].strip() != MLF_HEADER.encode():
        first = _decode(lines[0][:20]) if lines else ""
        raise ctx.error(f"missing MLF header {MLF_HEADER!r} (found {first!r})", 1, 1)
    entries = []
    i, n = 1, len(lines)
    while i < n:
        line = lines[i]
        lineno = i + 1
        if not line.strip(_WS):
            i += 1
            continue
        pattern, kind, subdir = _entry_header(line, lineno, ctx)
        i += 1
        if kind != "immediate":
            entries.append(MLFEntry(pattern, kind, None, subdir, lineno))
            continue
        body_start = i
        while True:
            if i >= n:
                raise ctx.error(f"entry {pattern!r} is not terminated by a line "
                                f"holding only '.'", lineno, 1)
            body_line = lines[i]
            if body_line == b".":
                break
            if body_line.strip(_WS) == b"." :
                raise ctx.error("the entry terminator '.' must stand alone on its "
                                "line, without spaces", i + 1, 1)
            if _looks_like_pattern_line(body_line):
                raise ctx.error(f"a pattern line inside entry {pattern!r} (line "
                                f"{lineno}): is its terminating '.' missing?", i + 1, 1)
            i += 1
        trans = _parse_lines(lines[body_start:i], body_start + 1, ctx)
        entries.append(MLFEntry(pattern, "immediate", trans, None, lineno))
        i += 1
    return MLF(entries, path)


def read_mlf(path) -> MLF:
    """Read a master label file.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    MLF
        Its entries in file order; immediate transcriptions are parsed.

    Raises
    ------
    HTKFormatError
        With line and column: missing header, a line outside an entry that
        is not a quoted pattern, an unterminated quote, an entry without its
        terminating ``.``, or a malformed label inside an entry.
    """
    with open(path, "rb") as f:
        data = f.read()
    return parse_mlf(data, path)


def _check_entry_name(name: str) -> None:
    if not isinstance(name, str) or name == "":
        raise UsageError(f"an MLF entry name must be a non-empty str, got {name!r}")
    if '"' in name or "\n" in name or "\r" in name:
        raise UsageError(f"an MLF entry name cannot hold '\"' or a line break: {name!r}")


def format_mlf(entries: Mapping[str, "Transcription | Sequence[Label]"]) -> str:
    """The text HTK writes for an output MLF (``SaveToMasterfile`` + ``LSave``)."""
    parts = [MLF_HEADER + "\n"]
    for name, trans in entries.items():
        _check_entry_name(name)
        parts.append('"%s"\n' % name)
        parts.append(format_transcription(trans))
        parts.append(".\n")
    return "".join(parts)


def write_mlf(path, entries: Mapping[str, "Transcription | Sequence[Label]"]) -> None:
    """Write an MLF of immediate entries, as HVite ``-i`` does (atomically).

    Parameters
    ----------
    path : str or os.PathLike
    entries : mapping of str to Transcription
        Entry name (e.g. ``"param/USER_D_A/take.rec"`` or
        ``"*/take.lab"``) to its transcription, written in mapping order.
    """
    text = format_mlf(entries)
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8", "surrogateescape"))
