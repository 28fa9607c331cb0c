"""HParse grammars: the notation, and its compilation to a word network.

:func:`parse_grammar` reads HParse's notation (``$var = ...;``,
sequences, ``|``, ``[ ]`` optional, ``{ }`` zero or more, ``< >`` one or
more, ``( )`` grouping); :func:`compile_grammar` turns it into an
equivalent :class:`~gaitkit.htk.lattice.Lattice` (the same word
sequences; the node numbering differs from HParse's).
"""
from __future__ import annotations

from dataclasses import dataclass

from gaitkit.errors import UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk._text import WS as _WS, Ctx as _Ctx
from gaitkit.htk.lattice import NULL_WORD, Lattice, LatticeArc, LatticeNode

__all__ = ["parse_grammar", "read_grammar", "compile_grammar", "format_grammar",
           "write_grammar", "word", "sequence", "alternatives", "optional", "zero_or_more",
           "one_or_more"]


@dataclass(frozen=True)
class _Word:
    name: str


@dataclass(frozen=True)
class _Seq:
    items: tuple


@dataclass(frozen=True)
class _Alt:
    items: tuple


@dataclass(frozen=True)
class _Rep:
    item: object
    kind: str  # "opt" [ ], "star" { }, "plus" < >


_META = set("()[]{}<>|=;$")


class _GrammarLexer:
    def __init__(self, text: str, ctx: _Ctx):
        self.toks = []
        for k, line in enumerate(text.splitlines()):
            lineno = k + 1
            i, n = 0, len(line)
            while i < n:
                c = line[i]
                if c in _WS:
                    i += 1
                    continue
                if c == "#":
                    break
                if c in "<>" and line[i:i + 2] in ("<<", ">>"):
                    raise ctx.error("HParse's '<< >>' context loops are not supported",
                                    lineno, i + 1)
                if c in _META:
                    self.toks.append((c, c, lineno, i + 1))
                    i += 1
                    continue
                j = i
                while j < n and line[j] not in _WS and line[j] not in _META \
                        and line[j] != "#":
                    j += 1
                self.toks.append(("word", line[i:j], lineno, i + 1))
                i = j
        self.pos = 0
        self.ctx = ctx
        lines = text.splitlines() or [""]
        self.eof = ("eof", "", len(lines), len(lines[-1]) + 1)

    def peek(self):
        return self.toks[self.pos] if self.pos < len(self.toks) else self.eof

    def take(self, kind=None):
        tok = self.peek()
        if kind is not None and tok[0] != kind:
            found = "the end of the grammar" if tok[0] == "eof" else repr(tok[1])
            raise self.ctx.error(f"{kind!r} expected, found {found}", tok[2], tok[3])
        self.pos += 1
        return tok


def parse_grammar(text: str, path=None):
    """Parse HParse's grammar notation into an expression tree.

    The grammar is a sequence of variable definitions ``$name = expr ;``
    followed by the main expression ``( expr )``.  An expression is a
    sequence of terms separated by ``|`` (alternatives); a term is a word,
    ``$name``, ``( expr )``, ``[ expr ]`` (optional), ``{ expr }`` (zero or
    more) or ``< expr >`` (one or more).  ``#`` starts a comment.

    Returns
    -------
    object
        The expression tree, consumed by :func:`compile_grammar`.
    """
    ctx = _Ctx(path)
    lex = _GrammarLexer(text, ctx)
    variables: dict[str, object] = {}

    def expr():
        alts = [seq()]
        while lex.peek()[0] == "|":
            lex.take("|")
            alts.append(seq())
        return alts[0] if len(alts) == 1 else _Alt(tuple(alts))

    def seq():
        items = []
        while lex.peek()[0] in ("word", "$", "(", "[", "{", "<"):
            items.append(term())
        if not items:
            tok = lex.peek()
            found = "the end of the grammar" if tok[0] == "eof" else repr(tok[1])
            raise ctx.error(f"a word, $variable or bracket expected, found {found}",
                            tok[2], tok[3])
        return items[0] if len(items) == 1 else _Seq(tuple(items))

    closing = {"(": ")", "[": "]", "{": "}", "<": ">"}
    kinds = {"(": None, "[": "opt", "{": "star", "<": "plus"}

    def term():
        tok = lex.peek()
        if tok[0] == "word":
            lex.take()
            return _Word(tok[1])
        if tok[0] == "$":
            lex.take()
            name_tok = lex.take("word")
            if name_tok[1] not in variables:
                raise ctx.error(f"variable ${name_tok[1]} is used before it is defined",
                                name_tok[2], name_tok[3])
            return variables[name_tok[1]]
        lex.take()
        inner = expr()
        lex.take(closing[tok[0]])
        kind = kinds[tok[0]]
        return inner if kind is None else _Rep(inner, kind)

    while lex.peek()[0] == "$":
        lex.take("$")
        name_tok = lex.take("word")
        lex.take("=")
        variables[name_tok[1]] = expr()
        lex.take(";")
    tok = lex.peek()
    if tok[0] != "(":
        found = "the end of the grammar" if tok[0] == "eof" else repr(tok[1])
        raise ctx.error(f"the main expression '( ... )' expected, found {found}",
                        tok[2], tok[3])
    lex.take("(")
    main = expr()
    lex.take(")")
    tok = lex.peek()
    if tok[0] != "eof":
        raise ctx.error(f"text after the main expression: {tok[1]!r}", tok[2], tok[3])
    return main


def read_grammar(path):
    """Read and parse an HParse grammar file (see :func:`parse_grammar`)."""
    with open(path, "rb") as f:
        text = f.read().decode("utf-8", "surrogateescape")
    return parse_grammar(text, path)


# -- building a grammar in code, and writing it ------------------------------


def word(name: str):
    """A word of a grammar expression (see :func:`format_grammar`)."""
    name = str(name)
    if not name or any(c in _META or c in _WS or c == "#" for c in name):
        raise UsageError(f"{name!r} cannot be a word of an HParse grammar "
                         f"(empty, or holds a space or one of {''.join(sorted(_META))}#)")
    return _Word(name)


def sequence(*items):
    """The items one after the other."""
    return items[0] if len(items) == 1 else _Seq(tuple(items))


def alternatives(*items):
    """One of the items (``a | b``)."""
    return items[0] if len(items) == 1 else _Alt(tuple(items))


def optional(item):
    """``[ item ]``."""
    return _Rep(item, "opt")


def zero_or_more(item):
    """``{ item }``."""
    return _Rep(item, "star")


def one_or_more(item):
    """``< item >``."""
    return _Rep(item, "plus")


def _format(e, inside_sequence=False) -> str:
    if isinstance(e, _Word):
        return e.name
    if isinstance(e, _Seq):
        return " ".join(_format(i, True) for i in e.items)
    if isinstance(e, _Alt):
        text = " | ".join(_format(i) for i in e.items)
        return f"( {text} )" if inside_sequence else text
    if isinstance(e, _Rep):
        left, right = {"opt": "[]", "star": "{}", "plus": "<>"}[e.kind]
        return f"{left} {_format(e.item)} {right}"
    raise UsageError(f"not a grammar expression: {e!r}")


def format_grammar(grammar) -> str:
    """HParse's notation of an expression tree: the main expression ``( ... )``.

    :func:`parse_grammar` of the text gives the tree back.

    Parameters
    ----------
    grammar : expression tree
        From :func:`parse_grammar`, or built with :func:`word`,
        :func:`sequence`, :func:`alternatives`, :func:`optional`,
        :func:`zero_or_more` and :func:`one_or_more`.

    Examples
    --------
    >>> left, right = word("L"), word("R")
    >>> format_grammar(alternatives(sequence(one_or_more(sequence(left, right)), optional(left)),
    ...                             sequence(one_or_more(sequence(right, left)), optional(right))))
    '( < L R > [ L ] | < R L > [ R ] )\\n'
    """
    return f"( {_format(grammar)} )\n"


def write_grammar(path, grammar) -> None:
    """Write an HParse grammar file (atomically); see :func:`format_grammar`."""
    text = format_grammar(grammar)
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8", "surrogateescape"))


class _Builder:
    def __init__(self):
        self.words: list[str | None] = []
        self.arcs: set[tuple[int, int]] = set()

    def node(self, word=None) -> int:
        self.words.append(word)
        return len(self.words) - 1

    def arc(self, a, b):
        self.arcs.add((a, b))

    def build(self, e) -> tuple[int, int]:
        """Fragment (entry node, exit node) for expression `e`."""
        if isinstance(e, _Word):
            n = self.node(None if e.name == NULL_WORD else e.name)
            return n, n
        if isinstance(e, _Seq):
            first_in, prev_out = self.build(e.items[0])
            for item in e.items[1:]:
                i, o = self.build(item)
                self.arc(prev_out, i)
                prev_out = o
            return first_in, prev_out
        if isinstance(e, _Alt):
            s, t = self.node(), self.node()
            for item in e.items:
                i, o = self.build(item)
                self.arc(s, i)
                self.arc(o, t)
            return s, t
        if isinstance(e, _Rep):
            s, t = self.node(), self.node()
            i, o = self.build(e.item)
            self.arc(s, i)
            if e.kind == "opt":
                self.arc(o, t)
                self.arc(s, t)
            elif e.kind == "star":
                self.arc(o, s)
                self.arc(s, t)
            else:  # plus
                self.arc(o, t)
                self.arc(t, s)
            return s, t
        raise UsageError(f"not a grammar expression: {e!r}")


def _merge_null_cycles(words, arcs):
    """Merge every cycle of !NULL nodes into one node (same language, no null loops).

    Returns the new arcs (node numbers kept; merged nodes point to their
    representative, the others are left without arcs).
    """
    null = [w is None for w in words]
    succ = {i: [] for i in range(len(words))}
    for a, b in arcs:
        if null[a] and null[b]:
            succ[a].append(b)
    # Tarjan's strongly connected components on the !NULL subgraph
    index, low, on_stack, stack, comp = {}, {}, set(), [], {}
    counter = [0]

    def visit(v):
        work = [(v, iter(succ[v]))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        while work:
            node, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ[w])))
                    advanced = True
                    break
                if w in on_stack:
                    low[node] = min(low[node], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                members = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    members.append(w)
                    if w == node:
                        break
                rep = min(members)
                for w in members:
                    comp[w] = rep

    for v in range(len(words)):
        if null[v] and v not in index:
            visit(v)
    out = set()
    for a, b in arcs:
        a, b = comp.get(a, a), comp.get(b, b)
        if a == b and null[a]:
            continue
        out.add((a, b))
    return sorted(out)


def _remove_nulls(words, arcs, keep):
    """Bypass !NULL nodes with one predecessor or one successor (same language)."""
    succ = {i: set() for i in range(len(words))}
    pred = {i: set() for i in range(len(words))}
    for a, b in arcs:
        succ[a].add(b)
        pred[b].add(a)
    alive = set(range(len(words)))
    changed = True
    while changed:
        changed = False
        for n in sorted(alive):
            if words[n] is not None or n in keep:
                continue
            ins, outs = pred[n] - {n}, succ[n] - {n}
            if len(ins) != 1 and len(outs) != 1:
                continue
            for p in ins:
                succ[p].discard(n)
            for s in outs:
                pred[s].discard(n)
            for p in ins:
                for s in outs:
                    if p == s and words[p] is None:
                        continue  # a !NULL self-loop accepts nothing new
                    succ[p].add(s)
                    pred[s].add(p)
            alive.discard(n)
            succ[n], pred[n] = set(), set()
            changed = True
    order = sorted(alive)
    new = {old: k for k, old in enumerate(order)}
    out_arcs = sorted((new[a], new[b]) for a in order for b in succ[a])
    return [words[i] for i in order], out_arcs, new


def compile_grammar(grammar) -> Lattice:
    """A word network accepting the word sequences of an HParse grammar.

    Cycles made only of ``!NULL`` nodes (e.g. from ``< [ a ] >``) are merged
    into one node, so a decoder never meets a loop that consumes nothing.

    Parameters
    ----------
    grammar : str or expression tree
        Grammar text (parsed with :func:`parse_grammar`) or its parse.

    Returns
    -------
    Lattice
        One ``!NULL`` start node, one ``!NULL`` end node, a node per word
        occurrence, and ``!NULL`` nodes only where they are needed.  The
        language equals HParse's network for the same grammar; node and arc
        numbering differ.
    """
    if isinstance(grammar, str):
        grammar = parse_grammar(grammar)
    b = _Builder()
    start = b.node()
    i, o = b.build(grammar)
    end = b.node()
    b.arc(start, i)
    b.arc(o, end)
    arcs = _merge_null_cycles(b.words, sorted(b.arcs))
    words, arcs, new = _remove_nulls(b.words, arcs, keep={start, end})
    # nodes merged away by the cycle merge are left without arcs: drop them
    used = {a for a, _ in arcs} | {e for _, e in arcs} | {new[start], new[end]}
    if len(used) != len(words):
        keep_ids = sorted(used)
        renum = {old: k for k, old in enumerate(keep_ids)}
        words = [words[i] for i in keep_ids]
        arcs = [(renum[a], renum[e]) for a, e in arcs]
        new = {k: renum[v] for k, v in new.items() if v in renum}
    nodes = tuple(LatticeNode(word=w) for w in words)
    lat_arcs = tuple(LatticeArc(s, e) for s, e in arcs)
    lat = Lattice(nodes, lat_arcs, (("VERSION", "1.0"),))
    if lat.start_nodes != [new[start]] or lat.end_nodes != [new[end]]:
        raise UsageError("the grammar does not give a network with one start and one "
                         "end node (is it all optional loops?)")
    return lat
