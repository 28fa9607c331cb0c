"""HShell's string reading, shared by the line-based HTK text readers.

HTK reads a name as HShell's ``ReadString`` does: a string starting with
``"`` or ``'`` runs to the matching quote, any other to the next white
space; in both, ``\\c`` stands for the character c and ``\\ooo`` (three
octal digits) for one byte.  The readers here work on one line at a time
(a quote must close on its own line) and raise
:class:`~gaitkit.errors.HTKFormatError` with the line and column.

The line is a ``str``; a reader of bytes passes ``line.decode("latin-1")``
(one character per byte, so columns stay byte columns) and encodes what it
gets back the same way.  An octal escape gives the character of that code
(0..255).
"""
from __future__ import annotations

import os
from collections.abc import Iterator

from gaitkit.errors import HTKFormatError

#: White space between HTK words (a line break ends the line itself).
WS = " \t\v\f"

_OCTAL = "01234567"


class Ctx:
    """Where a text being parsed came from: its path, for the errors."""

    __slots__ = ("path",)

    def __init__(self, path):
        self.path = None if path is None else os.fspath(path)

    def error(self, message, line, column=None):
        return HTKFormatError(message, self.path, line=line, column=column)


def read_string(line: str, i: int, lineno: int, ctx: Ctx, *, bad_octal: str,
                big_octal: str) -> tuple[str, int, bool]:
    """HShell's ``ReadString`` on one line from column ``i`` (0-based).

    Parameters
    ----------
    line : str
        The line, without its line break.
    i : int
        Where the string starts (not white space).
    lineno : int
        The line's number (1-based), for the errors.
    ctx : Ctx
    bad_octal, big_octal : str
        The messages for an octal escape without three octal digits and for
        one larger than a byte; ``{digits}`` in them is replaced by the
        three digits.

    Returns
    -------
    text : str
        The string, quotes removed and escapes resolved.
    next_index : int
        The index just after the string (after its closing quote).
    was_quoted : bool
    """
    n = len(line)
    quote = line[i] if line[i] in "\"'" else None
    col = i + 1
    if quote is not None:
        i += 1
    out = []
    while True:
        if i >= n:
            if quote is not None:
                raise ctx.error(f"unterminated quoted string (no closing {quote} on "
                                f"this line)", lineno, col)
            break
        c = line[i]
        if quote is not None and c == quote:
            i += 1
            break
        if quote is None and c in WS:
            break
        if c == "\\":
            if i + 1 >= n:
                raise ctx.error("escape character '\\' at the end of the line",
                                lineno, i + 1)
            d = line[i + 1]
            if d in _OCTAL:
                digits = line[i + 1:i + 4]
                if len(digits) < 3 or any(x not in _OCTAL for x in digits):
                    raise ctx.error(bad_octal.format(digits=digits), lineno, i + 1)
                value = int(digits, 8)
                if value > 255:
                    raise ctx.error(big_octal.format(digits=digits), lineno, i + 1)
                out.append(chr(value))
                i += 4
                continue
            out.append(d)
            i += 2
            continue
        out.append(c)
        i += 1
    return "".join(out), i, quote is not None


def iter_words(line: str, lineno: int, ctx: Ctx, *, bad_octal: str,
               big_octal: str) -> Iterator[tuple[str, bool, int]]:
    """Every string of a line in turn, read by :func:`read_string`.

    Each is read only when asked for, so a caller checking one before
    reading the next reports the first error of the line.

    Yields
    ------
    (text, was_quoted, column)
        ``column`` is where the string starts (1-based).
    """
    i, n = 0, len(line)
    while True:
        while i < n and line[i] in WS:
            i += 1
        if i >= n:
            return
        col = i + 1
        text, i, quoted = read_string(line, i, lineno, ctx, bad_octal=bad_octal,
                                      big_octal=big_octal)
        yield text, quoted, col


# ---------------------------------------------------------------- network files

#: the messages network files (lattices, dictionaries, HMM lists) give for bad octal escapes
NETWORK_OCTAL = {"bad_octal": "bad octal escape",
                   "big_octal": "octal escape larger than a byte"}


def network_words(line: str, lineno: int, ctx: Ctx) -> list[tuple[str, bool, int]]:
    """The strings of one line as ``(text, was_quoted, column)``, escapes decoded."""
    return [(unbytes(text), quoted, col)
            for text, quoted, col in iter_words(line, lineno, ctx, **NETWORK_OCTAL)]


def rewrite_string(s: str) -> str:
    """HShell's ``ReWriteString`` with the escape character as quote.

    No surrounding quotes; ``\\`` and a leading quote are escaped, and
    characters that are not printable ASCII (white space included) are
    written as ``\\ooo``.
    """
    out = []
    raw = s.encode("utf-8", "surrogateescape")
    for k, c in enumerate(raw):
        ch = chr(c)
        if ch == "\\" or (k == 0 and ch in "\"'"):
            out.append("\\" + ch)
        elif 33 <= c <= 126:
            out.append(ch)
        else:
            out.append("\\%03o" % c)
    return "".join(out)


def unbytes(s: str) -> str:
    """Characters 0-255 from escapes back to a UTF-8 str where they form one."""
    try:
        return s.encode("latin-1").decode("utf-8", "surrogateescape")
    except UnicodeEncodeError:
        return s


def decode_lines(data: bytes) -> list[str]:
    """The lines of a file's bytes, undecodable bytes kept as surrogates."""
    return data.decode("utf-8", "surrogateescape").splitlines()
