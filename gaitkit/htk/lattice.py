"""HTK word networks: Standard Lattice Format (SLF) files as HParse and HBuild write them.

A file holds header fields (``VERSION=1.0``, ``UTTERANCE=``, ``lmscale=``,
``base=`` ...), a size line ``N=<nodes> L=<arcs>``, one line per node
(``I=`` index, ``W=`` word, ``!NULL`` for none, ``t=`` time, ``v=``
pronunciation variant, ``s=`` tag, ``L=`` sub-lattice) and one per arc
(``J=`` index, ``S=`` start node, ``E=`` end node, ``W=`` word when words
sit on arcs, ``a=`` acoustic, ``l=`` language-model and ``r=``
pronunciation log likelihoods, ``d=`` alignment).  :func:`read_lattice`
returns an immutable :class:`Lattice`; :func:`write_lattice` writes it the
way HNet's ``WriteLattice`` does (same field widths, nodes sorted by time,
arcs by end then start node).

Log likelihoods are held in natural logarithms, whatever the file's
``base=`` (as HTK holds them).  Every malformed input ends in
:class:`~gaitkit.errors.HTKFormatError` with line and column.
"""
from __future__ import annotations

import math
import re
from collections import deque
from dataclasses import dataclass, replace

from gaitkit.errors import UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk._text import NETWORK_OCTAL, WS as _WS, Ctx as _Ctx
from gaitkit.htk._text import decode_lines, read_string, rewrite_string, unbytes

__all__ = [
    "NULL_WORD",
    "LatticeNode",
    "LatticeArc",
    "Lattice",
    "read_lattice",
    "parse_lattice",
    "write_lattice",
    "format_lattice",
]

#: The word of a node that carries none.
NULL_WORD = "!NULL"


# ---------------------------------------------------------------- values


@dataclass(frozen=True)
class LatticeNode:
    """A node of a word network.

    Attributes
    ----------
    word : str or None
        The word (``None`` for ``!NULL``).
    time : float or None
        ``t=``, seconds.
    pron : int or None
        ``v=``, the 1-based pronunciation variant.
    tag : str or None
        ``s=``, a semantic tag.
    sublat : str or None
        ``L=``, the name of the sub-lattice this node stands for.
    """

    word: str | None = None
    time: float | None = None
    pron: int | None = None
    tag: str | None = None
    sublat: str | None = None


@dataclass(frozen=True)
class LatticeArc:
    """An arc of a word network, from node ``start`` to node ``end``.

    Attributes
    ----------
    start, end : int
        Node indices.
    word : str or None
        ``W=`` on the arc (lattices with words on arcs); ``None`` otherwise.
    pron : int or None
        ``v=`` on the arc.
    log_acoustic, log_lm, log_pron : float or None
        ``a=``, ``l=``, ``r=`` as natural-log likelihoods (``None`` when
        the file gives none).
    align : str or None
        ``d=``: the alignment text as written (``:model,dur,like:...``).
    """

    start: int
    end: int
    word: str | None = None
    pron: int | None = None
    log_acoustic: float | None = None
    log_lm: float | None = None
    log_pron: float | None = None
    align: str | None = None

    @property
    def lm(self) -> float:
        """``log_lm`` with ``0.0`` for none (the decoder's view)."""
        return 0.0 if self.log_lm is None else self.log_lm


@dataclass(frozen=True)
class Lattice:
    """An HTK word network (SLF lattice), immutable.

    Attributes
    ----------
    nodes : tuple of LatticeNode
        ``nodes[i]`` is node ``I=i``.
    arcs : tuple of LatticeArc
        ``arcs[j]`` is arc ``J=j``.
    header : tuple of (str, str)
        The header fields other than ``N``/``L``, in file order, as text
        (``("VERSION", "1.0")``, ``("lmscale", "1.00")`` ...).
    log_base : float
        ``base=`` (1.0 = natural logs, 0.0 = linear); values in the arcs are
        always natural logs.
    name : str or None
        ``SUBLAT=`` of a sub-lattice.
    sublattices : tuple of Lattice
        The sub-lattices defined before the main one, in file order.
    """

    nodes: tuple[LatticeNode, ...]
    arcs: tuple[LatticeArc, ...]
    header: tuple[tuple[str, str], ...] = (("VERSION", "1.0"),)
    log_base: float = 1.0
    name: str | None = None
    sublattices: tuple["Lattice", ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "nodes", tuple(self.nodes))
        object.__setattr__(self, "arcs", tuple(self.arcs))
        object.__setattr__(self, "header", tuple((str(k), str(v)) for k, v in self.header))
        object.__setattr__(self, "sublattices", tuple(self.sublattices))
        n = len(self.nodes)
        for j, arc in enumerate(self.arcs):
            if not (0 <= arc.start < n and 0 <= arc.end < n):
                raise UsageError(f"arc {j} joins nodes {arc.start} -> {arc.end}, "
                                 f"outside 0..{n - 1}")

    # -- structure --------------------------------------------------------

    @property
    def num_nodes(self) -> int:
        return len(self.nodes)

    @property
    def num_arcs(self) -> int:
        return len(self.arcs)

    def successors(self, node: int) -> list[int]:
        """End nodes of the arcs leaving `node`, in arc order."""
        return [a.end for a in self.arcs if a.start == node]

    def predecessors(self, node: int) -> list[int]:
        """Start nodes of the arcs entering `node`, in arc order."""
        return [a.start for a in self.arcs if a.end == node]

    @property
    def start_nodes(self) -> list[int]:
        """Nodes without incoming arcs (HTK requires exactly one)."""
        ends = {a.end for a in self.arcs}
        return [i for i in range(len(self.nodes)) if i not in ends]

    @property
    def end_nodes(self) -> list[int]:
        """Nodes without outgoing arcs (HTK requires exactly one)."""
        starts = {a.start for a in self.arcs}
        return [i for i in range(len(self.nodes)) if i not in starts]

    @property
    def start(self) -> int:
        """The start node (raises when there is not exactly one)."""
        s = self.start_nodes
        if len(s) != 1:
            raise UsageError(f"the lattice has {len(s)} start nodes, HTK needs one")
        return s[0]

    @property
    def end(self) -> int:
        """The end node (raises when there is not exactly one)."""
        e = self.end_nodes
        if len(e) != 1:
            raise UsageError(f"the lattice has {len(e)} end nodes, HTK needs one")
        return e[0]

    @property
    def words(self) -> list[str]:
        """The distinct words on nodes and arcs, in first-seen order."""
        seen = {}
        for node in self.nodes:
            if node.word is not None:
                seen.setdefault(node.word, None)
        for arc in self.arcs:
            if arc.word is not None:
                seen.setdefault(arc.word, None)
        return list(seen)

    def language(self, max_words: int) -> set[tuple[str, ...]]:
        """Every word sequence of at most `max_words` words the network accepts.

        Paths run from the start node to the end node; a node's word (or
        an arc's word) is emitted when the path enters it.  Used to compare
        networks built differently (e.g. :func:`compile_grammar` against
        HParse's output).
        """
        start, end = self.start, self.end
        out_arcs = [[] for _ in self.nodes]
        for arc in self.arcs:
            out_arcs[arc.start].append(arc)
        first = () if self.nodes[start].word is None else (self.nodes[start].word,)
        if len(first) > max_words:
            return set()
        result = set()
        seen = {(start, first)}
        queue = deque([(start, first)])
        while queue:
            node, seq = queue.popleft()
            if node == end:
                result.add(seq)
            for arc in out_arcs[node]:
                # words on nodes, or on arcs (HTK reads an arc's W= as its
                # end node's word)
                w = self.nodes[arc.end].word
                if w is None:
                    w = arc.word
                nxt = seq if w is None else seq + (w,)
                if len(nxt) > max_words:
                    continue
                state = (arc.end, nxt)
                if state not in seen:
                    seen.add(state)
                    queue.append(state)
        return result

    def header_value(self, key: str, default: str | None = None) -> str | None:
        """The text of a header field (first occurrence), or `default`."""
        for k, v in self.header:
            if k == key:
                return v
        return default



def _read_string(line: str, i: int, lineno: int, ctx: _Ctx) -> tuple[str, int, bool]:
    """HShell's ``ReadString`` on one line from column ``i`` (0-based).

    Returns ``(text, next_index, was_quoted)``.
    """
    return read_string(line, i, lineno, ctx, **NETWORK_OCTAL)


# ---------------------------------------------------------------- lattices


_INT_RE = re.compile(r"[+-]?[0-9]+")
_HEADER_FLOATS = ("lmscale", "wdpenalty", "prscale", "acscale", "base", "tscale")


def _int_value(text, quoted, name, lineno, col, ctx) -> int:
    if quoted:
        raise ctx.error(f"{name}= expects an integer, found the string {text!r}",
                        lineno, col)
    if not _INT_RE.fullmatch(text):
        raise ctx.error(f"{name}= expects an integer, found {text!r}", lineno, col)
    return int(text)


def _float_value(text, quoted, name, lineno, col, ctx) -> float:
    if quoted:
        raise ctx.error(f"{name}= expects a number, found the string {text!r}",
                        lineno, col)
    try:
        value = float(text)
    except ValueError:
        raise ctx.error(f"{name}= expects a number, found {text!r}", lineno, col) from None
    if not math.isfinite(value) or text.lower().lstrip("+-").startswith(("inf", "nan")):
        raise ctx.error(f"{name}= expects a finite number, found {text!r}", lineno, col)
    return value


def _fields(line: str, lineno: int, ctx: _Ctx):
    """The ``name=value`` fields of a lattice line: ``[(name, value, quoted, col)]``.

    ``#`` starts a comment line; a line holding ``.`` ends a sub-lattice
    (returned as ``[(".", "", False, col)]``).
    """
    out = []
    i, n = 0, len(line)
    while True:
        while i < n and line[i] in _WS:
            i += 1
        if i >= n:
            return out
        col = i + 1
        c = line[i]
        if c == "#" and not out:
            return out
        if c == "." and not out:
            if line[i + 1:].strip(_WS):
                raise ctx.error("text after the sub-lattice end '.'", lineno, i + 2)
            return [(".", "", False, col, col)]
        if not c.isalnum():
            raise ctx.error(f"field name expected, found {c!r}", lineno, col)
        j = i
        while j < n and line[j].isalnum():
            j += 1
        name = line[i:j]
        if j >= n or line[j] not in "=~":
            raise ctx.error(f"'=' expected after the field name {name!r}", lineno, j + 1)
        if line[j] == "~":
            raise ctx.error(f"binary lattice fields ({name}~) are not supported",
                            lineno, j + 1)
        j += 1
        if j >= n or line[j] in _WS:
            raise ctx.error(f"value expected after {name}=", lineno, j + 1)
        value, i, quoted = _read_string(line, j, lineno, ctx)
        out.append((name, unbytes(value), quoted, j + 1, col))


def _from_base(value: float, base: float) -> float:
    """A file's likelihood in `base` to a natural log (HNet's ConvLogLikeFromBase)."""
    if base == 0.0:
        if value <= 0.0:
            raise ValueError("a linear likelihood must be > 0")
        return math.log(value)
    if base == 1.0:
        return value
    return value * math.log(base)


def _to_base(value: float, base: float) -> float:
    if base == 0.0:
        return math.exp(value)
    if base == 1.0:
        return value
    return value / math.log(base)


def _element_index(value, quoted, col, kind, what, size_name, slots, lineno, ctx) -> int:
    """The index of an ``I=`` (node) or ``J=`` (arc) line.

    Checked against the size given by ``N=``/``L=`` (``len(slots)``) and
    against the elements read so far (``slots``, None where not yet given).
    """
    k = _int_value(value, quoted, kind, lineno, col, ctx)
    size = len(slots)
    if not 0 <= k < size:
        raise ctx.error(f"{what} {k} is outside 0..{size - 1} ({size_name}={size})",
                        lineno, col)
    if slots[k] is not None:
        raise ctx.error(f"{what} {k} is given twice", lineno, col)
    return k


def _element_fields(fields, what, k, lineno, ctx):
    """The fields after the ``I=``/``J=`` one as ``(name, value, quoted, column)``.

    A field given twice on one line is an error.
    """
    given = set()
    for fname, fvalue, fq, fcol, ncol in fields[1:]:
        if fname in given:
            raise ctx.error(f"field {fname}= given twice on {what} {k}", lineno, ncol)
        given.add(fname)
        yield fname, fvalue, fq, fcol


def _parse_one(lines: list[str], pos: int, ctx: _Ctx):
    """One lattice (or sub-lattice) from line index `pos`; returns (lattice, next_pos)."""
    header: list[tuple[str, str]] = []
    nn = na = None
    size_line = None
    log_base = 1.0
    tscale = 1.0
    name = None
    n_lines = len(lines)
    # header: until N and L have both been given and the line ends
    while pos < n_lines:
        lineno = pos + 1
        fields = _fields(lines[pos], lineno, ctx)
        pos += 1
        if not fields:
            continue
        if fields[0][0] == ".":
            raise ctx.error("sub-lattice end '.' before the N= L= line", lineno,
                            fields[0][4])
        if fields[0][0] in ("I", "J"):
            raise ctx.error(f"{fields[0][0]}= line before the N= L= size line",
                            lineno, fields[0][4])
        for fname, value, quoted, col, _ in fields:
            if fname == "N":
                nn = _int_value(value, quoted, "N", lineno, col, ctx)
            elif fname == "L":
                na = _int_value(value, quoted, "L", lineno, col, ctx)
            else:
                if fname in _HEADER_FLOATS:
                    v = _float_value(value, quoted, fname, lineno, col, ctx)
                    if fname == "base":
                        if v < 0.0:
                            raise ctx.error(f"illegal log base {value}", lineno, col)
                        log_base = v
                    if fname == "tscale":
                        tscale = v
                if fname == "SUBLAT":
                    name = value
                header.append((fname, value))
        if nn is not None and na is not None:
            size_line = lineno
            break
    if size_line is None:
        raise ctx.error("premature end of the lattice file: no N= and L= size line",
                        max(1, pos), 1)
    if nn < 0 or na < 0:
        raise ctx.error(f"negative size N={nn} L={na}", size_line, 1)
    nodes: list[LatticeNode | None] = [None] * nn
    arcs: list[LatticeArc | None] = [None] * na
    seen_nodes = 0
    while pos < n_lines:
        lineno = pos + 1
        fields = _fields(lines[pos], lineno, ctx)
        pos += 1
        if not fields:
            continue
        kind, value, quoted, col, kind_col = fields[0]
        if kind == ".":
            break
        if kind == "I":
            i = _element_index(value, quoted, col, "I", "node", "N", nodes, lineno, ctx)
            attrs = {}
            for fname, fvalue, fq, fcol in _element_fields(fields, "node", i, lineno, ctx):
                if fname == "t":
                    attrs["time"] = _float_value(fvalue, fq, "t", lineno, fcol, ctx) * tscale
                elif fname == "W":
                    attrs["word"] = None if fvalue == NULL_WORD else fvalue
                elif fname == "v":
                    attrs["pron"] = _int_value(fvalue, fq, "v", lineno, fcol, ctx)
                elif fname == "s":
                    attrs["tag"] = fvalue
                elif fname == "L":
                    attrs["sublat"] = fvalue
                # other fields are skipped, as HTK skips them
            nodes[i] = LatticeNode(**attrs)
            seen_nodes += 1
        elif kind == "J":
            j = _element_index(value, quoted, col, "J", "arc", "L", arcs, lineno, ctx)
            attrs = {}
            for fname, fvalue, fq, fcol in _element_fields(fields, "arc", j, lineno, ctx):
                if fname in ("S", "E"):
                    k = _int_value(fvalue, fq, fname, lineno, fcol, ctx)
                    if not 0 <= k < nn:
                        raise ctx.error(f"arc {j}: {'start' if fname == 'S' else 'end'} "
                                        f"node {k} is outside 0..{nn - 1}", lineno, fcol)
                    attrs["start" if fname == "S" else "end"] = k
                elif fname == "W":
                    attrs["word"] = None if fvalue == NULL_WORD else fvalue
                elif fname == "v":
                    attrs["pron"] = _int_value(fvalue, fq, "v", lineno, fcol, ctx)
                elif fname in ("a", "l", "r"):
                    v = _float_value(fvalue, fq, fname, lineno, fcol, ctx)
                    try:
                        v = _from_base(v, log_base)
                    except ValueError:
                        raise ctx.error(f"{fname}={fvalue}: a linear likelihood "
                                        f"(base=0) must be > 0", lineno, fcol) from None
                    attrs[{"a": "log_acoustic", "l": "log_lm", "r": "log_pron"}[fname]] = v
                elif fname == "d":
                    attrs["align"] = fvalue
            if "start" not in attrs or "end" not in attrs:
                raise ctx.error(f"arc {j} needs both S= and E=", lineno, kind_col)
            arcs[j] = LatticeArc(**attrs)
        else:
            raise ctx.error(f"unexpected line type {kind}= (I= or J= expected after "
                            f"the size line)", lineno, kind_col)
    missing_arcs = [j for j, a in enumerate(arcs) if a is None]
    if missing_arcs:
        raise ctx.error(f"{len(missing_arcs)} of L={na} arcs are not given "
                        f"(first missing: J={missing_arcs[0]})", size_line, 1)
    if seen_nodes not in (0, nn):
        missing = [i for i, x in enumerate(nodes) if x is None]
        raise ctx.error(f"{len(missing)} of N={nn} nodes are not given "
                        f"(first missing: I={missing[0]})", size_line, 1)
    nodes = [LatticeNode() if x is None else x for x in nodes]
    for j, arc in enumerate(arcs):
        if arc.word is not None and nodes[arc.end].word is not None \
                and nodes[arc.end].word != arc.word:
            raise ctx.error(f"arc {j}: W={arc.word} differs from its end node's word "
                            f"{nodes[arc.end].word}", size_line, 1)
    lat = Lattice(tuple(nodes), tuple(arcs), tuple(header), log_base, name)
    if nn > 0:
        starts, ends = lat.start_nodes, lat.end_nodes
        if len(starts) != 1 or len(ends) != 1:
            raise ctx.error(f"a lattice needs exactly one start and one end node: "
                            f"{len(starts)} nodes have no incoming arc, {len(ends)} no "
                            f"outgoing arc", size_line, 1)
    return lat, pos


def parse_lattice(data: str | bytes, path=None) -> Lattice:
    """Parse the text of a word network (see :func:`read_lattice`)."""
    if isinstance(data, str):
        data = data.encode("utf-8", "surrogateescape")
    ctx = _Ctx(path)
    lines = decode_lines(data)
    subs = []
    pos = 0
    while True:
        lat, pos = _parse_one(lines, pos, ctx)
        if lat.name is None:
            break
        subs.append(lat)
        if not any(_fields(line, k + 1, ctx) for k, line in enumerate(lines[pos:], pos)):
            raise ctx.error(f"the file ends after sub-lattice {lat.name!r} without "
                            f"a main lattice", len(lines), 1)
    for k in range(pos, len(lines)):
        if _fields(lines[k], k + 1, ctx):
            raise ctx.error("text after the end of the lattice", k + 1, 1)
    if subs:
        # the file's global header (VERSION, UTTERANCE, ...) came before the
        # first SUBLAT= and belongs to the main lattice
        first = subs[0]
        glob = tuple(h for h in first.header if h[0] != "SUBLAT")
        subs[0] = replace(first, header=(("SUBLAT", first.name),))
        lat = replace(lat, header=glob + lat.header)
        names = {s.name for s in subs}
        for lattice in subs + [lat]:
            for node in lattice.nodes:
                if node.sublat is not None and node.sublat not in names:
                    raise ctx.error(f"sub-lattice {node.sublat!r} is not defined", 1, 1)
        lat = replace(lat, sublattices=tuple(subs))
    return lat


def read_lattice(path) -> Lattice:
    """Read an HTK word network / lattice file (as HParse or HBuild write them).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    Lattice

    Raises
    ------
    HTKFormatError
        With line and column: missing size line, bad field names or values,
        nodes or arcs out of range, given twice or missing, arcs without
        ``S=``/``E=``, more than one start or end node.
    """
    with open(path, "rb") as f:
        data = f.read()
    return parse_lattice(data, path)


def _format_one(lat: Lattice) -> list[str]:
    out = []
    if lat.name is not None:
        out.append(f"SUBLAT={lat.name}\n")
    out.append("N=%-4d L=%-5d\n" % (len(lat.nodes), len(lat.arcs)))
    base = lat.log_base
    has_times = any(n.time is not None for n in lat.nodes)
    words_on_nodes = any(n.word is not None or n.sublat is not None for n in lat.nodes)
    words_on_arcs = not words_on_nodes and any(a.word is not None for a in lat.arcs)
    order = sorted(range(len(lat.nodes)), key=lambda i: (lat.nodes[i].time or 0.0, i))
    rank = {old: new for new, old in enumerate(order)}
    if has_times or not words_on_arcs:
        for new, old in enumerate(order):
            node = lat.nodes[old]
            parts = ["I=%-4d " % new]
            if has_times:
                parts.append("t=%-5.2f " % (node.time or 0.0))
            if not words_on_arcs:
                if node.sublat is not None:
                    parts.append("L=%-19s " % rewrite_string(node.sublat))
                elif node.word is not None:
                    parts.append("W=%-19s " % rewrite_string(node.word))
                    if node.pron is not None and node.pron >= 0:
                        parts.append("v=%-2d " % node.pron)
                    if node.tag is not None:
                        parts.append("s=%-19s " % rewrite_string(node.tag))
                else:
                    parts.append("W=%-19s " % NULL_WORD)
            out.append("".join(parts) + "\n")
    arc_order = sorted(range(len(lat.arcs)),
                       key=lambda j: (rank[lat.arcs[j].end], rank[lat.arcs[j].start], j))
    has_lmname = lat.header_value("lmname") is not None
    for new, old in enumerate(arc_order):
        arc = lat.arcs[old]
        parts = ["J=%-5d " % new, "S=%-4d " % rank[arc.start], "E=%-4d " % rank[arc.end]]
        if words_on_arcs:
            word = arc.word if arc.word is not None else lat.nodes[arc.end].word
            parts.append("W=%-19s " % (NULL_WORD if word is None else rewrite_string(word)))
            if arc.pron is not None and arc.pron >= 0:
                parts.append("v=%-2d " % arc.pron)
        if arc.log_acoustic is not None:
            parts.append("a=%-9.2f " % _to_base(arc.log_acoustic, base))
        if arc.log_lm is not None:
            spec = "l=%-7.3f " if has_lmname else "l=%-8.2f "
            parts.append(spec % _to_base(arc.log_lm, base))
        if arc.log_pron is not None:
            parts.append("r=%-6.2f " % _to_base(arc.log_pron, base))
        if arc.align is not None:
            parts.append("d=" + arc.align)
        out.append("".join(parts) + "\n")
    if lat.name is not None:
        out.append(".\n\n")
    return out


def format_lattice(lattice: Lattice) -> str:
    """The text HNet's ``WriteLattice`` writes for `lattice`.

    Header fields are written as held in :attr:`Lattice.header` (``VERSION``
    first); nodes are renumbered in order of time (then index) and arcs in
    order of end node, then start node, then index, as HTK sorts them.
    Likelihoods are written with HTK's widths (``l=%-8.2f``, or
    ``l=%-7.3f`` when an ``lmname`` is given), in the file's log base.
    """
    out = []
    header = list(lattice.header)
    if not any(k == "VERSION" for k, _ in header):
        header.insert(0, ("VERSION", "1.0"))
    for key, value in header:
        if key == "SUBLAT":
            continue
        out.append(f"{key}={value}\n")
    for sub in lattice.sublattices:
        out.extend(_format_one(sub))
    out.extend(_format_one(replace(lattice, name=None)))
    return "".join(out)


def write_lattice(path, lattice: Lattice) -> None:
    """Write a word network as HParse/HBuild write it (atomically)."""
    text = format_lattice(lattice)
    with atomic_write(path, "wb") as f:
        f.write(text.encode("utf-8", "surrogateescape"))
