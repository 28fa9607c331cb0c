"""Collecting gaitkit's warnings and summarising the ones that repeat.

A training stage can warn once per state ("HRest: R[2]: covariance ...
regularised with 0.02 x variance floor ...", then R[3], R[4], ...).  The
recipe keeps every one in the stage's log and shows one line per kind of
warning instead::

    HRest: R[2-6] (5 warnings): covariance singular or too ill-conditioned ...;
    regularised with 0.005 to 0.02 x variance floor on the diagonal; all in models/hrest/R.log

Warnings are grouped by their text with the place (``R[3]``, a model
name with a state index) and the numbers taken out; within a group the
places are listed and each number is shown as its range.
"""
from __future__ import annotations

import re
import warnings

from gaitkit.errors import GaitkitWarning

__all__ = ["WarningLog", "WarningSummary", "summarise"]

_PLACE = re.compile(r"(?<![\w\]])([A-Za-z_][\w.-]*)\[(\d+)\]")
_NUMBER = re.compile(r"(?<![\w.\[])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w\]])")


class WarningSummary(GaitkitWarning):
    """One warning standing for several of the same kind.

    Attributes
    ----------
    details : tuple of str
        The warnings it summarises, in the order they were raised.
    """

    def __init__(self, text, details=()):
        super().__init__(text)
        self.details = tuple(details)


def _template(text):
    """`text` with its places and numbers replaced, and what was taken out."""
    places = [(m.group(1), int(m.group(2))) for m in _PLACE.finditer(text)]
    stripped = _PLACE.sub("\0P", text)
    numbers = [m.group() for m in _NUMBER.finditer(stripped)]
    return _NUMBER.sub("\0N", stripped), places, numbers


def _places_text(places):
    """``L[2-6], R[2,4]``: the places of a group, by name, in first-seen order."""
    by_name = {}
    for name, index in places:
        by_name.setdefault(name, [])
        if index not in by_name[name]:
            by_name[name].append(index)
    parts = []
    for name, indices in by_name.items():
        indices = sorted(indices)
        runs, start = [], indices[0]
        for a, b in zip(indices, indices[1:] + [None]):
            if b != a + 1:
                runs.append(str(start) if start == a else f"{start}-{a}")
                start = b
        parts.append(f"{name}[{','.join(runs)}]")
    return ", ".join(parts)


def _range_text(values):
    numbers = [float(v) for v in values]
    low, high = min(numbers), max(numbers)
    if low == high:
        return values[0]
    pick = {float(v): v for v in values}
    return f"{pick[low]} to {pick[high]}"


def summarise(messages, see=None) -> list:
    """One line per kind of warning in `messages`.

    Parameters
    ----------
    messages : sequence of str
    see : str, optional
        Where the full list is kept (a log file), named in each summary
        of several warnings.

    Returns
    -------
    list of (str, tuple of str)
        The summary text and the messages it stands for; a warning with
        no other of its kind is its own summary.
    """
    groups = {}
    for text in messages:
        key, places, numbers = _template(text)
        groups.setdefault(key, []).append((text, places, numbers))
    out = []
    for key, items in groups.items():
        texts = tuple(t for t, _, _ in items)
        if len(items) == 1:
            out.append((texts[0], texts))
            continue
        columns = list(zip(*(n for _, _, n in items)))
        numbers = iter(_range_text(list(c)) for c in columns)
        places = [p for _, ps, _ in items for p in ps]
        parts = key.split("\0P")
        text = parts[0]
        for k, part in enumerate(parts[1:]):
            # the first place stands for all of the group's places
            text += (_places_text(places) + f" ({len(items)} warnings)") if k == 0 else "[.]"
            text += part
        if not places:
            text = f"{len(items)} warnings: " + text
        text = re.sub("\0N", lambda _: next(numbers), text)
        if see is not None:
            text += f"; all in {see}"
        out.append((text, texts))
    return out


class WarningLog:
    """Collect the :class:`~gaitkit.errors.GaitkitWarning` raised inside a ``with`` block.

    Other warnings are passed on unchanged when the block ends.

    Attributes
    ----------
    messages : list of str
        The gaitkit warnings, in order (repeats included).

    Examples
    --------
    >>> log = WarningLog()
    >>> with log:
    ...     warnings.warn("HRest: R[2]: left unchanged", GaitkitWarning)
    ...     warnings.warn("HRest: R[3]: left unchanged", GaitkitWarning)
    >>> log.summaries()[0][0]
    'HRest: R[2-3] (2 warnings): left unchanged'
    """

    def __init__(self):
        self.messages = []
        self._catcher = None
        self._caught = None

    def __enter__(self):
        self._catcher = warnings.catch_warnings(record=True)
        self._caught = self._catcher.__enter__()
        warnings.simplefilter("always", GaitkitWarning)
        return self

    def __exit__(self, *exc):
        caught, self._caught = self._caught, None
        self._catcher.__exit__(*exc)
        for w in caught:
            if issubclass(w.category, GaitkitWarning):
                self.messages.append(str(w.message))
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno,
                                       source=w.source)
        return False

    def text(self) -> str:
        """Every message as a ``warning: ...`` line, for a log file."""
        return "".join(f"warning: {m}\n" for m in self.messages)

    def summaries(self, see=None) -> list:
        """:func:`summarise` of the messages."""
        return summarise(self.messages, see)

    def reissue(self, see=None, stacklevel=2) -> None:
        """Warn once per kind of collected warning (:class:`WarningSummary`).

        `stacklevel` as for :func:`warnings.warn` here: 2, the default,
        names the caller of this method.
        """
        for text, details in self.summaries(see):
            warnings.warn(WarningSummary(text, details), stacklevel=stacklevel)
