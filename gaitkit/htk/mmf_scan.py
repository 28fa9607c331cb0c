"""The lexical scanner of HTK model files (MMFs), text and binary.

HTK's model files mix two forms of every keyword: the text form
``<MEAN>`` (case-insensitive) and the binary form ``:`` followed by one
byte, the keyword's number.  The numbers that follow a keyword are text
(``%e``, ``%d``) after a text keyword and big-endian binary (int16
counts, float32 values) after a binary one.  Macro headers (``~h "L"``)
and the parameter and covariance kinds of ``~o`` stay text in both
forms.  This module turns a file's bytes into those tokens and numbers;
:mod:`gaitkit.htk.mmf` gives them meaning.

Errors are :class:`~gaitkit.errors.HTKFormatError` naming the file and
the place: line and column for text files, the byte offset once a binary
keyword has been seen.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import HTKFormatError
from gaitkit.htk.param import kind_name, parse_kind

__all__ = ["Token", "Scanner", "KEYWORDS", "BINARY_CODES", "MACRO_TYPES"]

#: HTS/HTK keyword numbers of the binary form, in code order (0, 1, ...).
#: HTS inserts ``MSDINFO`` after ``VECSIZE`` (so ``NULLD`` is 8).
KEYWORDS = (
    "BEGINHMM", "USE", "ENDHMM", "NUMMIXES", "NUMSTATES", "STREAMINFO", "VECSIZE",
    "MSDINFO", "NULLD", "POISSOND", "GAMMAD", "RELD", "GEND",
    "DIAGC", "FULLC", "XFORMC",
    "STATE", "TMIX", "MIXTURE", "STREAM", "SWEIGHTS",
    "MEAN", "VARIANCE", "INVCOVAR", "XFORM", "GCONST",
    "DURATION", "INVDIAGC", "TRANSP", "DPROB", "LLTC", "LLTCOVAR",
    "PROJSIZE",
)
BINARY_CODES = {name: code for code, name in enumerate(KEYWORDS)}

#: Keywords HTK knows (transforms, regression trees, ANN layers) that
#: gaitkit recognises only to reject them clearly.
FOREIGN_KEYWORDS = frozenset((
    "RCLASS", "REGTREE", "NODE", "TNODE", "HMMSETID", "PARMKIND", "MACRO", "EOF",
    "XFORMKIND", "PARENTXFORM", "NUMXFORMS", "XFORMSET", "LINXFORM", "OFFSET",
    "BIAS", "LOGDET", "BLOCKINFO", "BLOCK", "BASECLASS", "CLASS", "XFORMWGTSET",
    "CLASSXFORM", "MMFIDMASK", "PARAMETERS", "NUMCLASSES", "ADAPTKIND", "PREQUAL",
    "INPUTXFORM", "HMMFEATURESOURCE", "BEGINANN",
))

#: Macro types HTK's scanner accepts after ``~``.
MACRO_TYPES = frozenset("smuxdcrabgfyjvitwhoqzFLMNV")

_SPACE = frozenset(b" \t\n\r\f\v")
_WS = re.compile(rb"[ \t\n\r\f\v]*")
_INT = re.compile(rb"[ \t\n\r\f\v]*([-+]?[0-9]+)")
_FLOAT = re.compile(rb"[ \t\n\r\f\v]*([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)")
_BE_I2 = np.dtype(">i2")
_BE_I4 = np.dtype(">i4")
_BE_F4 = np.dtype(">f4")


@dataclass(frozen=True)
class Token:
    """One token of an MMF.

    Attributes
    ----------
    kind : {"keyword", "parmkind", "macro", "eof"}
    value : str
        The keyword in upper case (``"MEAN"``), the parameter kind
        (``"USER_D_A"``), or the macro type letter (``"h"``).
    pos : int
        Byte offset where the token starts.
    binary : bool
        True for a binary keyword (``:`` + byte): its numbers are binary.
    """
    kind: str
    value: str
    pos: int
    binary: bool = False

    def is_kw(self, *names) -> bool:
        return self.kind == "keyword" and self.value in names

    def is_macro(self, *types) -> bool:
        return self.kind == "macro" and (not types or self.value in types)

    def describe(self) -> str:
        if self.kind == "keyword":
            return f"<{self.value}>"
        if self.kind == "parmkind":
            return f"parameter kind <{self.value}>"
        if self.kind == "macro":
            return f"macro ~{self.value}"
        return "end of file"


class Scanner:
    """Tokens and numbers of one MMF held in memory.

    Parameters
    ----------
    data : bytes
        The whole file.
    path : str
        For error messages.
    """

    def __init__(self, data: bytes, path):
        self.data = data
        self.path = path
        self.pos = 0
        self.binary = False  # a binary keyword has been seen: report byte offsets

    # ------------------------------------------------------------ errors
    def error(self, message, pos=None) -> HTKFormatError:
        """An :class:`HTKFormatError` at `pos` (default: the current place)."""
        pos = self.pos if pos is None else pos
        pos = max(0, min(pos, len(self.data)))
        if self.binary:
            return HTKFormatError(message, self.path, offset=pos)
        line = self.data.count(b"\n", 0, pos) + 1
        column = pos - (self.data.rfind(b"\n", 0, pos) + 1) + 1
        return HTKFormatError(message, self.path, line=line, column=column)

    # ------------------------------------------------------------ tokens
    def _skip_space(self):
        self.pos = _WS.match(self.data, self.pos).end()

    def next_token(self) -> Token:
        """Read the next keyword, parameter kind, macro type or end of file."""
        self._skip_space()
        data, start = self.data, self.pos
        if start >= len(data):
            return Token("eof", "", start)
        c = data[start]
        if c == 0x7E:  # ~
            if start + 1 >= len(data):
                raise self.error("file ends after '~': macro type expected", start)
            t = chr(data[start + 1])
            if t not in MACRO_TYPES:
                raise self.error(f"illegal macro type ~{t} (HTK's are ~o ~h ~s ~m ~u ~v "
                                 f"~i ~c ~x ~t ~w ~d ...)", start)
            self.pos = start + 2
            return Token("macro", t, start)
        if c == 0x3C:  # <
            end = data.find(b">", start + 1, start + 64)
            if end < 0:
                if data.find(b">", start + 1) < 0 and start + 64 > len(data):
                    raise self.error("file ends inside a keyword (<...> not closed)", start)
                raise self.error("'>' missing in keyword", start)
            word = data[start + 1:end].decode("latin-1").upper()
            self.pos = end + 1
            if word in BINARY_CODES:
                return Token("keyword", word, start)
            if word in FOREIGN_KEYWORDS:
                return Token("keyword", word, start)
            try:
                kind = kind_name(parse_kind(word))
            except ValueError:
                raise self.error(f"unknown keyword <{word}> (neither an HMM keyword "
                                 f"nor a parameter kind)", start) from None
            if kind.startswith("ANON"):
                raise self.error(f"unknown keyword <{word}>", start)
            return Token("parmkind", kind, start)
        if c == 0x3A:  # :
            if start + 1 >= len(data):
                raise self.error("file ends after ':': binary keyword expected", start)
            code = data[start + 1]
            self.binary = True
            self.pos = start + 2
            if code < len(KEYWORDS):
                return Token("keyword", KEYWORDS[code], start, True)
            raise self.error(f"unknown binary keyword code {code} after ':'", start)
        if c == 0x2E:  # '.' : HTK's old separator between models
            raise self.error("old-style '.' model separator is not supported by gaitkit", start)
        if c == 0x23:  # '#!MMF!#'
            raise self.error("old-style #!MMF!# header is not supported by gaitkit", start)
        text = data[start:start + 20].split(None, 1)[0].decode("latin-1", "replace")
        raise self.error(f"keyword (<...>) or macro (~...) expected, found {text!r}", start)

    # ------------------------------------------------------------ strings
    def read_string(self, what="macro name") -> str:
        """A macro name: quoted (``"L"``, with backslash escapes) or bare."""
        self._skip_space()
        data, pos = self.data, self.pos
        n = len(data)
        if pos >= n:
            raise self.error(f"file ends where a {what} was expected")
        quote = data[pos]
        out = bytearray()
        if quote in (0x22, 0x27):  # " or '
            pos += 1
            while True:
                if pos >= n:
                    raise self.error(f"file ends inside the quoted {what}", self.pos)
                c = data[pos]
                if c == quote:
                    pos += 1
                    break
                if c == 0x5C:  # backslash
                    if pos + 3 < n and all(0x30 <= d <= 0x37 for d in data[pos + 1:pos + 4]):
                        out.append(int(data[pos + 1:pos + 4], 8) & 0xFF)
                        pos += 4
                        continue
                    if pos + 1 >= n:
                        raise self.error(f"file ends inside the quoted {what}", self.pos)
                    out.append(data[pos + 1])
                    pos += 2
                    continue
                out.append(c)
                pos += 1
        else:
            while pos < n and data[pos] not in _SPACE:
                c = data[pos]
                if c == 0x5C and pos + 1 < n:
                    out.append(data[pos + 1])
                    pos += 2
                    continue
                out.append(c)
                pos += 1
        if not out:
            raise self.error(f"empty {what}", self.pos)
        self.pos = pos
        return out.decode("utf-8", "surrogateescape")

    # ------------------------------------------------------------ numbers
    def read_ints(self, count: int, binary: bool, what: str, *, int32: bool = False) -> list:
        """`count` integers: big-endian int16 if `binary`, else text.

        `int32`: the binary form is int32 (HTK writes ``<NUMMIXES>`` so).
        """
        if binary:
            dtype, kind = (_BE_I4, "int32") if int32 else (_BE_I2, "int16")
            end = self.pos + dtype.itemsize * count
            if end > len(self.data):
                raise self.error(f"file ends inside {what} ({count} {kind} expected)")
            vals = np.frombuffer(self.data, dtype, count, self.pos)
            self.pos = end
            return [int(v) for v in vals]
        out = []
        for _ in range(count):
            m = _INT.match(self.data, self.pos)
            if m is None:
                self._skip_space()
                if self.pos >= len(self.data):
                    raise self.error(f"file ends where {what} was expected")
                found = self.data[self.pos:self.pos + 16].split(None, 1)[0].decode("latin-1", "replace")
                raise self.error(f"{what}: integer expected, found {found!r}")
            value = int(m.group(1))
            if not -32768 <= value <= 32767:
                raise self.error(f"{what}: {value} does not fit HTK's 16-bit count", m.start(1))
            self.pos = m.end()
            out.append(value)
        return out

    def read_int(self, binary: bool, what: str) -> int:
        return self.read_ints(1, binary, what)[0]

    def read_floats(self, count: int, binary: bool, what: str) -> np.ndarray:
        """`count` float32 values (returned as float64).

        Text values are parsed in one vectorised call over the span that
        holds them; only a bad span falls back to value-by-value parsing
        to find the culprit.
        """
        if count == 0:
            return np.zeros(0)
        if binary:
            end = self.pos + 4 * count
            if end > len(self.data):
                raise self.error(f"file ends inside {what} ({count} float32 expected, "
                                 f"{(len(self.data) - self.pos) // 4} present)")
            vals = np.frombuffer(self.data, _BE_F4, count, self.pos).astype(np.float64)
            if not np.all(np.isfinite(vals)):
                bad = int(np.flatnonzero(~np.isfinite(vals))[0])
                raise self.error(f"{what}: value {bad + 1} is not a finite number",
                                 self.pos + 4 * bad)
            self.pos = end
            return vals
        data, start = self.data, self.pos
        n = len(data)
        width = 16 * count + 64
        while True:
            stop = min(n, start + width)
            pieces = data[start:stop].split(None, count)
            if len(pieces) > count or stop >= n:
                break
            width *= 2
        if len(pieces) > count:
            words = pieces[:count]
            new_pos = stop - len(pieces[count])
        else:
            words = pieces
            new_pos = n
        span = data[start:new_pos]
        if len(words) == count and not (b"<" in span or b"~" in span or b":" in span
                                        or b"_" in span):
            try:
                if count <= 16:
                    vals = np.array([float(w) for w in words])
                else:
                    vals = np.array(words).astype(np.float64)
            except ValueError:
                vals = None
            if vals is not None:
                with np.errstate(over="ignore"):
                    vals32 = vals.astype(np.float32)
                if np.all(np.isfinite(vals32)):
                    self.pos = new_pos
                    return vals32.astype(np.float64)
        return self._read_floats_slowly(count, what)

    def _read_floats_slowly(self, count, what):
        out = []  # not np.empty(count): a corrupt count may be huge
        for i in range(count):
            m = _FLOAT.match(self.data, self.pos)
            if m is None:
                self._skip_space()
                if self.pos >= len(self.data):
                    raise self.error(f"file ends inside {what}: {count} values expected, "
                                     f"{i} found")
                found = self.data[self.pos:self.pos + 16].split(None, 1)[0]
                found = found.decode("latin-1", "replace")
                if found.startswith(("<", "~", ":")):
                    raise self.error(f"{what}: {count} values expected, only {i} found "
                                     f"before {found[:12]!r}")
                raise self.error(f"{what}: value {i + 1} of {count} is not a number: "
                                 f"{found!r}")
            end = m.end()
            if end < len(self.data) and self.data[end] not in _SPACE and \
                    self.data[end] not in b"<~":
                found = self.data[m.start(1):m.start(1) + 16].split(None, 1)[0]
                raise self.error(f"{what}: value {i + 1} of {count} is not a number: "
                                 f"{found.decode('latin-1', 'replace')!r}", m.start(1))
            out.append(float(m.group(1)))
            with np.errstate(over="ignore"):
                finite = np.isfinite(np.float32(out[i]))
            if not finite:
                raise self.error(f"{what}: value {i + 1} ({m.group(1).decode()}) overflows float32",
                                 m.start(1))
            self.pos = end
        return np.array(out).astype(np.float32).astype(np.float64)

    def read_float(self, binary: bool, what: str) -> float:
        return float(self.read_floats(1, binary, what)[0])
