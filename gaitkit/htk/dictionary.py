"""HTK pronunciation dictionaries (HDict): ``WORD [OUTSYM] [PROB] PHONE ...`` per line.

A word on several lines has several pronunciations, in file order;
:func:`read_dict` returns them as :class:`Pronunciation` tuples and
:func:`write_dict` writes a dictionary as HDMan does (words sorted,
padded columns).  Every malformed input ends in
:class:`~gaitkit.errors.HTKFormatError` with line and column.
"""
from __future__ import annotations

from collections.abc import Iterable

from gaitkit.errors import UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk._text import Ctx as _Ctx
from gaitkit.htk._text import decode_lines, network_words, rewrite_string
from gaitkit.htk.lattice import NULL_WORD

__all__ = ["Pronunciation", "read_dict", "parse_dict", "write_dict", "format_dict"]


class Pronunciation(tuple):
    """One pronunciation of a dictionary word: a tuple of model (phone) names.

    Parameters
    ----------
    phones : iterable of str
    outsym : str or None
        The output symbol (``[OUTSYM]``): the word itself when the file
        gives none, ``None`` for ``[]`` (output nothing).
    prob : float or None
        The pronunciation probability (linear, in (0, 1]); ``None`` when
        the file gives none (HTK's default, 1: a given 1.0 is held as
        ``None`` too, and HTK writes neither).
    """

    def __new__(cls, phones: Iterable[str], outsym: str | None = None,
                prob: float | None = None):
        self = super().__new__(cls, tuple(phones))
        self.__dict__["_outsym"] = outsym
        if prob is not None:
            prob = float(prob)
            if not 0.0 < prob <= 1.0:
                raise UsageError(f"a pronunciation probability is in (0, 1], got {prob}")
            if prob == 1.0:
                prob = None
        self.__dict__["_prob"] = prob
        return self

    def __setattr__(self, name, value):
        raise AttributeError("Pronunciation is immutable")

    def __reduce__(self):
        return (Pronunciation, (tuple(self), self.outsym, self.prob))

    @property
    def phones(self) -> tuple[str, ...]:
        """The model names, as a plain tuple."""
        return tuple(self)

    @property
    def outsym(self) -> str | None:
        return self.__dict__["_outsym"]

    @property
    def prob(self) -> float | None:
        return self.__dict__["_prob"]

    def __eq__(self, other):
        if isinstance(other, Pronunciation):
            return (tuple(self) == tuple(other) and self.outsym == other.outsym
                    and self.prob == other.prob)
        if isinstance(other, list):
            return list(self) == other
        return tuple.__eq__(self, other)

    def __ne__(self, other):
        return not self == other

    __hash__ = tuple.__hash__

    def __repr__(self):
        return (f"Pronunciation({list(self)!r}, outsym={self.outsym!r}, "
                f"prob={self.prob!r})")



def parse_dict(data: str | bytes, path=None) -> dict[str, list[Pronunciation]]:
    """Parse an HTK dictionary (see :func:`read_dict`)."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogateescape")
    ctx = _Ctx(path)
    out: dict[str, list[Pronunciation]] = {}
    for k, line in enumerate(decode_lines(data)):
        lineno = k + 1
        toks = network_words(line, lineno, ctx)
        if not toks:
            continue
        word = toks[0][0]
        if word == "":
            raise ctx.error("empty word name", lineno, toks[0][2])
        outsym: str | None = word
        prob = None
        phones = []
        outsym_given = False
        for text, quoted, col in toks[1:]:
            if not quoted and len(text) >= 2 and text[0] == "[" and text[-1] == "]":
                if outsym_given or phones or prob is not None:
                    raise ctx.error(f"only one output symbol, before the phones, is "
                                    f"allowed for word {word!r}", lineno, col)
                outsym_given = True
                outsym = text[1:-1] or None
                continue
            if not phones and prob is None and not quoted and text[:1] in "0123456789.+-":
                try:
                    value = float(text)
                except ValueError:
                    raise ctx.error(f"malformed pronunciation probability {text!r}",
                                    lineno, col) from None
                if not 0.0 < value <= 1.0:
                    raise ctx.error(f"pronunciation probability {text} is outside (0, 1]",
                                    lineno, col)
                prob = value
                continue
            if text == "":
                raise ctx.error("empty phone name", lineno, col)
            phones.append(text)
        if word == NULL_WORD and phones:
            raise ctx.error("the !NULL word cannot have a pronunciation", lineno,
                            toks[1][2])
        out.setdefault(word, []).append(Pronunciation(phones, outsym, prob))
    return out


def read_dict(path) -> dict[str, list[Pronunciation]]:
    """Read an HTK pronunciation dictionary.

    Each non-blank line is ``WORD [OUTSYM] [PROB] PHONE ...``; a word on
    several lines has several pronunciations, in file order.

    Returns
    -------
    dict of str to list of Pronunciation
        Each pronunciation is a tuple of model names, with ``outsym`` and
        ``prob`` attributes.
    """
    with open(path, "rb") as f:
        data = f.read()
    return parse_dict(data, path)


def _pad(n: int, minimum: int) -> str:
    return " " * max(n, minimum)


def format_dict(dictionary) -> str:
    """The text HDict's ``WriteDict`` writes (words sorted, padded columns)."""
    width = 16
    with_out = False
    with_probs = False
    for word, prons in dictionary.items():
        for pron in prons:
            outsym = getattr(pron, "outsym", word)
            if outsym != word:
                with_out = True
            if getattr(pron, "prob", None) is not None:
                with_probs = True
    lines = []
    for word in sorted(dictionary, key=lambda w: w.encode("utf-8", "surrogateescape")):
        for pron in dictionary[word]:
            name = rewrite_string(word)
            parts = [name, _pad(width - len(name), 1)]
            outsym = getattr(pron, "outsym", word)
            if outsym is None:
                parts.append("[]" + _pad(width - 2, 0))
            elif outsym != word:
                o = rewrite_string(outsym)
                parts.append(f"[{o}]" + _pad(width - len(o) - 2, 0))
            elif with_out:
                parts.append(_pad(width, 0))
            if with_probs:
                prob = getattr(pron, "prob", None)
                if prob is not None and prob < 1.0:
                    parts.append(" %8.6f" % prob)
                else:
                    parts.append(_pad(9, 0))
            for phone in pron:
                parts.append(" " + rewrite_string(phone))
            lines.append("".join(parts) + "\n")
    return "".join(lines)


def write_dict(path, dictionary) -> None:
    """Write a dictionary as HDict's ``WriteDict`` (HDMan) does (atomically)."""
    text = format_dict(dictionary)
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8", "surrogateescape"))
