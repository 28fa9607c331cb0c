"""HTK HMM lists: one ``logical [physical]`` pair of model names per line.

The list names the models a tool works on.  A line holds a logical name
and, optionally, the physical model it shares (tied models); names may be
quoted and escaped as HShell reads them, and blank lines are skipped.
This is the one reader of HMM lists: the model-file loader
(:func:`gaitkit.htk.mmf.read_mmf`) and the tools use it alike.  Every
malformed list ends in :class:`~gaitkit.errors.HTKFormatError` with line
and column.
"""
from __future__ import annotations

import os

from gaitkit.errors import HTKFormatError
from gaitkit.fileio import atomic_write
from gaitkit.htk._text import Ctx, decode_lines, network_words, rewrite_string

__all__ = ["read_hmm_entries", "read_hmm_list", "read_hmm_map", "format_hmm_list",
           "write_hmm_list"]


def read_hmm_entries(path) -> list[tuple[str, str]]:
    """The ``(logical, physical)`` names of an HMM list, in file order.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    list of (str, str)
        The physical name equals the logical one where the line gives none.

    Raises
    ------
    HTKFormatError
        An unreadable file, more than two names on a line, an empty name,
        or a logical name listed twice.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise HTKFormatError(f"cannot read the HMM list: {exc.strerror}", path) from None
    ctx = Ctx(path)
    out = []
    seen = {}
    for lineno, line in enumerate(decode_lines(data), 1):
        toks = [(text, col) for text, _, col in network_words(line, lineno, ctx)]
        if not toks:
            continue
        if len(toks) > 2:
            raise ctx.error(f"an HMM list line holds a logical name and optionally a "
                            f"physical one, found {len(toks)} names", lineno, toks[2][1])
        logical = toks[0][0]
        physical = toks[1][0] if len(toks) == 2 else logical
        if logical == "" or physical == "":
            raise ctx.error("empty HMM name", lineno, toks[0][1])
        if logical in seen:
            raise ctx.error(f"HMM {logical!r} is listed twice (first on line "
                            f"{seen[logical]})", lineno, toks[0][1])
        seen[logical] = lineno
        out.append((logical, physical))
    return out


def read_hmm_list(path) -> list[str]:
    """The logical model names of an HMM list, in file order.

    See :func:`read_hmm_entries`; :func:`read_hmm_map` gives the physical
    names.
    """
    return [logical for logical, _ in read_hmm_entries(path)]


def read_hmm_map(path) -> dict[str, str]:
    """An HMM list as ``{logical: physical}`` (physical = logical when not given)."""
    return dict(read_hmm_entries(path))


def format_hmm_list(entries) -> str:
    """The text of an HMM list.

    Parameters
    ----------
    entries : iterable of str or (str, str)
        Logical names, or ``(logical, physical)`` pairs; a pair whose names
        are equal is written as one name, as HHEd writes lists.
    """
    lines = []
    for entry in entries:
        logical, physical = (entry, entry) if isinstance(entry, str) else entry
        if not logical or not physical:
            raise HTKFormatError("empty HMM name in the list to write", None)
        names = [logical] if logical == physical else [logical, physical]
        lines.append(" ".join(rewrite_string(n) for n in names) + "\n")
    return "".join(lines)


def write_hmm_list(path, entries) -> None:
    """Write an HMM list (atomically); see :func:`format_hmm_list`."""
    text = format_hmm_list(entries)
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8", "surrogateescape"))
