"""HHEd item lists: ``{*.state[2-4].mix}``, ``{(L,R).state[2].stream[1-2].mix}``.

An item list names parts of the models of a model set.  This module
parses the forms that select HMMs, states, streams and mixtures (HTK's
item types ``h``, ``s``, ``p`` and ``m``)::

    itemList = "{" itemSet { "," itemSet } "}"
    itemSet  = hmmName [ "." "transP" | "." "state" "[" intRange "]"
                        [ "." "stream" "[" intRange "]" ]
                        [ "." "mix" [ "[" intRange "]" [ "." ( "mean" | "cov" ) ] ] ] ]
    hmmName  = pattern | "(" pattern { "," pattern } ")"
    intRange = int [ "-" int ] { "," int [ "-" int ] }

Patterns match the logical model names with ``*`` (any run) and ``?``
(one character).  A state without ``.stream`` means all its streams.
A ``.mix[...]`` item names only live components (weight above MINMIX).

HTK builds its item list by prepending each item it finds, so the order
matters where an edit keeps "the first item" (``TI`` of transitions or
mixtures): :func:`parse_item_list` with ``htk_order=True`` gives HTK's
order (the last item set first; models in the order their names are
written, a wildcard's matches in HTK's hash-table order; within a model
the highest state, stream and component first).
"""
from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass

from gaitkit.errors import UsageError
from gaitkit.htk.mmf_write import htk_hash

_MINMIX = 1.0e-5

__all__ = ["Item", "parse_item_list"]


@dataclass(frozen=True)
class Item:
    """One selected part.

    Attributes
    ----------
    kind : {"h", "t", "s", "p", "m", "u", "c"}
        Model, transition matrix, state, stream (the mixture set of a
        stream), mixture component, a component's mean, or its covariance
        (``~v`` for a diagonal one, ``~i`` for a full one).
    model : str
        Logical model name.
    state : int or None
        HTK state number (2 .. N-1).
    stream : int or None
        1-based stream.
    mix : int or None
        1-based mixture component.
    """
    kind: str
    model: str
    state: int | None = None
    stream: int | None = None
    mix: int | None = None


_TOKEN = re.compile(r"\s*([{}(),.\[\]]|[^\s{}(),.\[\]]+)")
_RANGE = re.compile(r"(\d+)(?:-(\d+))?$")


def _tokens(text, where):
    pos, out = 0, []
    text = text.strip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:  # pragma: no cover - the pattern matches any non-space
            raise UsageError(f"{where}: cannot read the item list at {text[pos:]!r}")
        out.append(m.group(1))
        pos = m.end()
    return out


class _Parser:
    def __init__(self, text, where):
        self.toks = _tokens(text, where)
        self.i = 0
        self.where = where
        self.text = text

    def peek(self):
        return self.toks[self.i] if self.i < len(self.toks) else None

    def take(self, expected=None):
        tok = self.peek()
        if tok is None:
            raise UsageError(f"{self.where}: item list {self.text!r} ends early"
                             + (f" (expected {expected!r})" if expected else ""))
        if expected is not None and tok != expected:
            raise UsageError(f"{self.where}: item list {self.text!r}: expected {expected!r}, "
                             f"found {tok!r}")
        self.i += 1
        return tok

    def int_range(self):
        self.take("[")
        values = []
        while True:
            tok = self.take()
            m = _RANGE.match(tok)
            if m is None:
                raise UsageError(f"{self.where}: item list {self.text!r}: number or range "
                                 f"expected, found {tok!r}")
            lo = int(m.group(1))
            hi = int(m.group(2)) if m.group(2) else lo
            if hi < lo:
                raise UsageError(f"{self.where}: bad range {lo}-{hi} in {self.text!r}")
            values.extend(range(lo, hi + 1))
            if self.peek() == ",":
                self.take(",")
                continue
            self.take("]")
            return values

    def names(self):
        if self.peek() == "(":
            self.take("(")
            pats = [self.take()]
            while self.peek() == ",":
                self.take(",")
                pats.append(self.take())
            self.take(")")
            return pats
        return [self.take()]

    def models(self, model_set, patterns):
        """The logical models the patterns match (HTK: each pattern in turn)."""
        rank = {n: i for i, n in enumerate(model_set.hmms)}
        found = []
        for pat in patterns:
            if "*" in pat or "?" in pat:
                # HTK scans its macro hash table: bucket by bucket, newest first
                hits = [n for n in model_set.hmms if fnmatch.fnmatchcase(n, pat)]
                found.extend(sorted(hits, key=lambda n: (htk_hash(n), -rank[n])))
            elif pat in model_set.hmms:
                found.append(pat)
        return found

    def item_set(self, model_set, htk_order):
        """The items of one item set, each model's in ascending order."""
        patterns = self.names()
        models = self.models(model_set, patterns)
        if not htk_order:
            models = list(dict.fromkeys(models))
        if not models:
            raise UsageError(f"{self.where}: no model matches {'/'.join(patterns)!r}")
        per_model = [[] for _ in models]
        if self.peek() != ".":
            return [[Item("h", n)] for n in models]
        self.take(".")
        what = self.take()
        if what == "transP":
            return [[Item("t", n)] for n in models]
        if what != "state":
            raise UsageError(f"{self.where}: item list {self.text!r}: .state[...] or .transP "
                             f"expected, found .{what}")
        states = self.int_range()
        streams = None
        want = "s"
        mixes = None
        if self.peek() == ".":
            self.take(".")
            what = self.take()
            if what == "stream":
                streams = self.int_range()
                self.take(".")
                what = self.take()
            if what != "mix":
                raise UsageError(f"{self.where}: item list {self.text!r}: expected .mix, "
                                 f"found .{what}")
            want = "p"
            if self.peek() == "[":
                mixes = self.int_range()
                want = "m"
                if self.peek() == ".":
                    self.take(".")
                    what = self.take()
                    if what not in ("mean", "cov"):
                        raise UsageError(f"{self.where}: item list {self.text!r}: expected "
                                         f".mean or .cov, found .{what}")
                    want = "u" if what == "mean" else "c"
        for name, out in zip(models, per_model):
            hmm = model_set.hmms[name]
            for s in states:
                if not 2 <= s <= hmm.num_states - 1:
                    raise UsageError(f"{self.where}: state {s} out of range for model {name!r} "
                                     f"(2..{hmm.num_states - 1})")
                if want == "s":
                    out.append(Item("s", name, s))
                    continue
                n_streams = len(hmm.states[s - 2].streams)
                for st in (streams or range(1, n_streams + 1)):
                    if not 1 <= st <= n_streams:
                        raise UsageError(f"{self.where}: stream {st} out of range for model "
                                         f"{name!r}")
                    if want == "p":
                        out.append(Item("p", name, s, st))
                        continue
                    mixtures = hmm.states[s - 2].streams[st - 1].mixtures
                    out.extend(Item(want, name, s, st, m) for m in mixes
                               if 1 <= m <= len(mixtures)
                               and mixtures[m - 1].weight > _MINMIX)
        return per_model


def parse_item_list(text: str, model_set, *, where="item list", htk_order=False) -> list:
    """The items of `model_set` that an HHEd item list names.

    Parameters
    ----------
    text : str
        The item list, e.g. ``"{(L,R).state[2]}"``.
    model_set : ModelSet
    where : str
        Place named in errors (``script:line``).
    htk_order : bool
        Return HTK's order (see the module notes) instead of the order of
        reading (each model once).

    Raises
    ------
    UsageError
        Syntax errors, patterns matching no model, indices out of range,
        item kinds gaitkit does not support (``dur``, ``weights`` ...).
    """
    p = _Parser(text, where)
    sets = []
    braced = p.peek() == "{"
    if braced:
        p.take("{")
    while True:
        sets.append(p.item_set(model_set, htk_order))
        if p.peek() == ",":
            p.take(",")
            continue
        break
    if braced:
        p.take("}")
    if p.peek() is not None:
        raise UsageError(f"{where}: unexpected {p.peek()!r} after the item list {text!r}")
    if htk_order:
        return [it for per_model in reversed(sets) for items in per_model
                for it in reversed(items)]
    return [it for per_model in sets for items in per_model for it in items]
