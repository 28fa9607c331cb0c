"""Recognition networks: word graphs expanded into HMM state graphs.

A recognition network, as HVite builds it, has one copy of a model's
states per word instance (a node of the word network) and per model of
that word's pronunciation, joined through non-emitting nodes: each
model's entry and exit states, the word-end points and HParse's
``!NULL`` nodes.  For decoding, paths through the non-emitting nodes are
collapsed once, here, into direct transitions between emitting states, so
that the per-frame recursion is a fixed gather / max (or log-sum-exp) over
a padded predecessor table:

``delta_t[j] = max_k (delta_{t-1}[pred[j, k]] + log_trans[j, k]) + log b_j(x_t)``

Each collapsed transition remembers whether its best path crossed a model
or a word boundary, and which part of its log probability belongs to the
state it leaves (the transition out of that state, including the exit
transition of its model: HVite charges it to that state's score), the
rest (entry transitions, word-network arc probabilities) to the state it
enters.

Builders
--------
:func:`from_lattice`
    an HParse word network + dictionary + model set (``HVite -w``).
:func:`linear`
    a word sequence (``HVite -a`` forced alignment).
:func:`free_loop`
    any model, any number of times.
:func:`alternating`
    ``L -> R -> L -> ...`` (a cycle over the given models).
:func:`named`
    one of these by the name a recipe or an option gives
    (``"alternating"``, ``"free-loop"``, ``"grammar"``).
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import GaitkitError, UsageError
from gaitkit.htk.grammar import compile_grammar
from gaitkit.htk.lattice import Lattice

__all__ = [
    "WordGraph", "RecognitionNetwork", "build", "from_lattice", "linear",
    "free_loop", "alternating", "named", "NETWORKS", "ONLINE_NETWORKS", "WITHIN",
    "MODEL_BOUNDARY", "WORD_BOUNDARY",
]

#: The networks :func:`named` builds; the online decoder needs one without end.
NETWORKS = ("alternating", "free-loop", "grammar")
ONLINE_NETWORKS = ("alternating", "free-loop")

#: Boundary codes of a collapsed transition.
WITHIN, MODEL_BOUNDARY, WORD_BOUNDARY = 0, 1, 2

_NEG_INF = -math.inf


@dataclass
class WordGraph:
    """A word-level network: nodes carrying words (``None`` = ``!NULL``) and arcs.

    Attributes
    ----------
    words : list of str or None
        The word of each node; ``None`` for a non-emitting ``!NULL`` node.
    arcs : list of (int, int, float)
        ``(start_node, end_node, log_prob)``; the log probability is the
        (already scaled) language-model score of the arc, 0 for none.
    start, end : int
        The network's entry and exit nodes.
    prons : list of int or None
        Optional pronunciation index per node (HTK's ``v=``); ``None`` means
        every pronunciation of the word, in parallel.
    """
    words: list
    arcs: list
    start: int
    end: int
    prons: list | None = None

    def __post_init__(self):
        n = len(self.words)
        for k, (s, e, _) in enumerate(self.arcs):
            if not (0 <= s < n and 0 <= e < n):
                raise GaitkitError(f"arc {k} joins nodes {s} -> {e}, the graph has {n} nodes")
        if not (0 <= self.start < n and 0 <= self.end < n):
            raise GaitkitError("start or end node out of range")


@dataclass
class RecognitionNetwork:
    """A compiled recognition network over emitting states.

    Attributes
    ----------
    model_set : ModelSet
    n_states : int
        S, the number of emitting state instances.
    pdfs : list of State
        The distinct emitting states (tied states appear once).
    state_pdf : ndarray of int, shape (S,)
        Index into `pdfs` of each state instance.
    state_model : ndarray of object, shape (S,)
        Model name of each state instance.
    state_num : ndarray of int, shape (S,)
        HTK's state number (2 .. N-1) inside its model.
    state_position : ndarray of float, shape (S,)
        Position of the state inside its model, 0 (first emitting state)
        to 1 (last).
    state_model_inst : ndarray of int, shape (S,)
        Model instance (one per model of each word instance).
    state_word_inst : ndarray of int, shape (S,)
        Word instance (node of the word graph).
    word_inst_name : list of str or None
        Output symbol of each word instance (``None`` for no output).
    model_inst_first : ndarray of int
        First state instance of each model instance.
    pred : ndarray of int, shape (S, K)
        Predecessor state instances, padded with 0 where
        ``log_trans == -inf``.
    log_trans : ndarray, shape (S, K)
        Best (Viterbi) log probability from ``pred[j, k]`` to ``j``.
    log_trans_sum : ndarray, shape (S, K)
        The same summed over all non-emitting paths (forward algorithm).
    log_trans_src : ndarray, shape (S, K)
        The part of `log_trans` charged to the state left.
    log_trans_lm : ndarray, shape (S, K)
        The word-network (language model) part of `log_trans`.
    boundary : ndarray of int8, shape (S, K)
        :data:`WITHIN`, :data:`MODEL_BOUNDARY` or :data:`WORD_BOUNDARY`.
    log_init, log_init_sum, log_init_lm : ndarray, shape (S,)
        From the network entry to each state (best, summed, LM part).
    log_final, log_final_sum : ndarray, shape (S,)
        From each state to the network exit (all charged to that state).
    """
    model_set: object
    n_states: int
    pdfs: list
    state_pdf: np.ndarray
    state_model: np.ndarray
    state_num: np.ndarray
    state_position: np.ndarray
    state_model_inst: np.ndarray
    state_word_inst: np.ndarray
    word_inst_name: list
    model_inst_first: np.ndarray
    pred: np.ndarray
    log_trans: np.ndarray
    log_trans_sum: np.ndarray
    log_trans_src: np.ndarray
    log_trans_lm: np.ndarray
    boundary: np.ndarray
    log_init: np.ndarray
    log_init_sum: np.ndarray
    log_init_lm: np.ndarray
    log_final: np.ndarray
    log_final_sum: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def n_models(self) -> int:
        """Number of model instances."""
        return int(self.model_inst_first.shape[0])

    def state_label(self, j: int) -> str:
        """HTK's state label, e.g. ``"L[2]"``."""
        return f"{self.state_model[j]}[{int(self.state_num[j])}]"


# ---------------------------------------------------------------------------
# Expansion into a graph of emitting states and non-emitting nodes

class _Graph:
    """Nodes are emitting (carry a state instance) or not; edges carry log probs."""

    def __init__(self):
        self.emitting = []          # node -> state instance or -1
        self.edges = []             # node -> list of (dest, log_p, kind, lm)
        # kind: 0 within model, 1 model exit, 2 word end (set on edges out of
        # exit nodes)

    def node(self, state=-1):
        self.emitting.append(state)
        self.edges.append([])
        return len(self.emitting) - 1

    def edge(self, a, b, log_p, kind=WITHIN, lm=0.0):
        if log_p > _NEG_INF:
            self.edges[a].append((b, float(log_p), kind, float(lm)))


def build(graph: WordGraph, dictionary: dict, model_set) -> RecognitionNetwork:
    """Expand a word graph into a recognition network.

    Parameters
    ----------
    graph : WordGraph
    dictionary : dict of str to list of list of str
        Word -> pronunciations (each a list of model names), as
        :func:`gaitkit.htk.dictionary.read_dict` returns.  A word missing from
        the dictionary is an error, as in HVite.
    model_set : ModelSet

    Returns
    -------
    RecognitionNetwork
    """
    g = _Graph()
    st_pdf, st_model, st_num, st_pos, st_minst, st_winst = [], [], [], [], [], []
    pdf_index = {}
    pdfs = []
    word_inst_name = []
    model_inst_first = []
    node_in, node_out = {}, {}

    def add_model(name, winst):
        hmm = model_set[name]
        n = hmm.num_states
        log_a = hmm.log_trans_mat()
        minst = len(model_inst_first)
        entry, exit_ = g.node(), g.node()
        emit = []
        first = len(st_pdf)
        model_inst_first.append(first)
        n_emit = n - 2
        for i, state in enumerate(hmm.states):
            key = id(state)
            if key not in pdf_index:
                pdf_index[key] = len(pdfs)
                pdfs.append(state)
            st_pdf.append(pdf_index[key])
            st_model.append(name)
            st_num.append(i + 2)
            st_pos.append(i / (n_emit - 1) if n_emit > 1 else 0.0)
            st_minst.append(minst)
            st_winst.append(winst)
            emit.append(g.node(len(st_pdf) - 1))
        full = [entry] + emit + [exit_]
        for a in range(n - 1):
            for b in range(1, n):
                if a == 0 and b == n - 1:
                    g.edge(entry, exit_, log_a[0, n - 1])     # a tee model
                elif log_a[a, b] > _NEG_INF:
                    kind = MODEL_BOUNDARY if b == n - 1 else WITHIN
                    g.edge(full[a], full[b], log_a[a, b], kind)
        return entry, exit_

    for node, word in enumerate(graph.words):
        if word is None:
            nin = g.node()
            node_in[node], node_out[node] = nin, nin
            word_inst_name.append(None)
            continue
        prons = dictionary.get(word)
        if prons and not all(len(p) for p in prons):
            raise GaitkitError(f"word {word!r} has an empty pronunciation")
        if not prons:
            raise GaitkitError(f"word {word!r} of the network is not in the dictionary")
        if graph.prons is not None and graph.prons[node] is not None:
            v = graph.prons[node]
            if not 0 <= v < len(prons):
                raise GaitkitError(f"word {word!r} has no pronunciation {v + 1}")
            prons = [prons[v]]
        start, end = g.node(), g.node()
        node_in[node], node_out[node] = start, end
        for pron in prons:
            # each pronunciation is its own word instance: its output symbol
            # (``[OUTSYM]``, HTK's outSym; the word when none is given) is
            # what the word level reports, and its probability is part of
            # the word-network score
            winst = len(word_inst_name)
            word_inst_name.append(getattr(pron, "outsym", word) if hasattr(pron, "outsym")
                                  else word)
            prob = getattr(pron, "prob", None)
            log_prob = 0.0 if prob is None else math.log(prob)
            prev = start
            for k, name in enumerate(pron):
                if name not in model_set:
                    raise GaitkitError(f"model {name!r} (pronunciation of {word!r}) "
                                       f"is not in the model set")
                entry, exit_ = add_model(name, winst)
                if k:
                    g.edge(prev, entry, 0.0, MODEL_BOUNDARY)
                else:
                    g.edge(prev, entry, log_prob, WORD_BOUNDARY, lm=log_prob)
                prev = exit_
            g.edge(prev, end, 0.0, MODEL_BOUNDARY)
    # word-graph arcs: from a node's end to the next node's start
    for s, e, log_p in graph.arcs:
        g.edge(node_out[s], node_in[e], log_p, WORD_BOUNDARY, lm=log_p)

    return _compile(g, node_in[graph.start], node_out[graph.end], model_set, pdfs,
                    st_pdf, st_model, st_num, st_pos, st_minst, st_winst,
                    word_inst_name, model_inst_first)


def _null_order(g):
    """Topological order of the non-emitting nodes, or raise on a null loop."""
    null = [i for i, s in enumerate(g.emitting) if s < 0]
    indeg = {i: 0 for i in null}
    for i in null:
        for b, *_ in g.edges[i]:
            if g.emitting[b] < 0:
                indeg[b] += 1
    order = [i for i in null if indeg[i] == 0]
    k = 0
    while k < len(order):
        i = order[k]
        k += 1
        for b, *_ in g.edges[i]:
            if g.emitting[b] < 0:
                indeg[b] -= 1
                if indeg[b] == 0:
                    order.append(b)
    if len(order) != len(null):
        raise GaitkitError("the network has a loop of non-emitting nodes "
                           "(a word or model that can be passed without a frame, in a cycle)")
    return order, {n: r for r, n in enumerate(order)}


def _compile(g, start, end, model_set, pdfs, st_pdf, st_model, st_num, st_pos,
             st_minst, st_winst, word_inst_name, model_inst_first):
    S = len(st_pdf)
    if S == 0:
        raise GaitkitError("the network has no emitting state")
    order, rank = _null_order(g)
    node_of_state = np.empty(S, dtype=np.intp)
    for node, s in enumerate(g.emitting):
        if s >= 0:
            node_of_state[s] = node
    incoming = [dict() for _ in range(S)]    # j -> {i: (best, sum, src, bnd, lm)}
    log_final = np.full(S, _NEG_INF)
    log_final_sum = np.full(S, _NEG_INF)

    def targets(edges_from):
        direct, null_src = {}, {}
        for b, lp, kind, lm in edges_from:
            # the part charged to the state left is its own outgoing
            # transition (a self loop, the next state, or its model's exit)
            _merge_simple(direct if g.emitting[b] >= 0 else null_src, b, (lp, lp, kind, lm))
        return direct, null_src

    for i in range(S):
        node = node_of_state[i]
        direct, null_src = targets(g.edges[node])
        reached = _spread_from(g, null_src, rank)
        for b, (lp, lp_sum, src, bnd, lm) in direct.items():
            reached_b = reached.get(b)
            if reached_b is None:
                reached[b] = (lp, lp_sum, src, bnd, lm)
            else:
                best = (lp, src, bnd, lm) if lp > reached_b[0] else \
                    (reached_b[0], reached_b[2], reached_b[3], reached_b[4])
                reached[b] = (best[0], float(np.logaddexp(lp_sum, reached_b[1])),
                              best[1], best[2], best[3])
        for b, (lp, ls, src, bnd, lm) in reached.items():
            s = g.emitting[b]
            if s >= 0:
                incoming[s][i] = (lp, ls, src, bnd, lm)
            elif b == end:
                log_final[i], log_final_sum[i] = lp, ls
    # from the network entry
    log_init = np.full(S, _NEG_INF)
    log_init_sum = np.full(S, _NEG_INF)
    log_init_lm = np.zeros(S)
    if g.emitting[start] >= 0:
        raise GaitkitError("the network entry must be non-emitting")
    reached = _spread_from(g, {start: (0.0, 0.0, 0.0, WORD_BOUNDARY, 0.0)}, rank)
    for b, (lp, ls, src, bnd, lm) in reached.items():
        s = g.emitting[b]
        if s >= 0:
            log_init[s], log_init_sum[s], log_init_lm[s] = lp, ls, lm
    if not np.isfinite(log_init).any():
        raise GaitkitError("no emitting state can be reached from the network entry")
    if not np.isfinite(log_final).any():
        raise GaitkitError("the network exit cannot be reached from any emitting state")

    K = max(1, max(len(d) for d in incoming))
    pred = np.zeros((S, K), dtype=np.intp)
    log_trans = np.full((S, K), _NEG_INF)
    log_trans_sum = np.full((S, K), _NEG_INF)
    log_trans_src = np.zeros((S, K))
    log_trans_lm = np.zeros((S, K))
    boundary = np.zeros((S, K), dtype=np.int8)
    for j, d in enumerate(incoming):
        # predecessors in increasing index order: ties go to the lower index
        for k, i in enumerate(sorted(d)):
            lp, ls, src, bnd, lm = d[i]
            pred[j, k] = i
            log_trans[j, k] = lp
            log_trans_sum[j, k] = ls
            log_trans_src[j, k] = src
            log_trans_lm[j, k] = lm
            boundary[j, k] = bnd
    return RecognitionNetwork(
        model_set=model_set, n_states=S, pdfs=pdfs,
        state_pdf=np.asarray(st_pdf, dtype=np.intp),
        state_model=np.asarray(st_model, dtype=object),
        state_num=np.asarray(st_num, dtype=np.intp),
        state_position=np.asarray(st_pos, dtype=np.float64),
        state_model_inst=np.asarray(st_minst, dtype=np.intp),
        state_word_inst=np.asarray(st_winst, dtype=np.intp),
        word_inst_name=list(word_inst_name),
        model_inst_first=np.asarray(model_inst_first, dtype=np.intp),
        pred=pred, log_trans=log_trans, log_trans_sum=log_trans_sum,
        log_trans_src=log_trans_src, log_trans_lm=log_trans_lm, boundary=boundary,
        log_init=log_init, log_init_sum=log_init_sum, log_init_lm=log_init_lm,
        log_final=log_final, log_final_sum=log_final_sum,
        info={"nodes": len(g.emitting), "links": sum(len(e) for e in g.edges)})


def _merge_simple(d, node, val):
    lp, src, kind, lm = val
    old = d.get(node)
    if old is None:
        d[node] = (lp, lp, src, kind, lm)
    else:
        best = (lp, src, kind, lm) if lp > old[0] else (old[0], old[2], old[3], old[4])
        d[node] = (best[0], float(np.logaddexp(old[1], lp)), best[1], best[2], best[3])


def _spread_from(g, null_src, rank):
    """Propagate ``{null_node: (best, sum, src, boundary, lm)}`` through null nodes.

    Returns ``{node: (best, sum, src, boundary, lm)}`` for every emitting
    node and non-emitting node reached.
    """
    state = dict(null_src)
    heap = [(rank[n], n) for n in state]
    heapq.heapify(heap)
    done = set()
    out = {}
    while heap:
        _, node = heapq.heappop(heap)
        if node in done:
            continue
        done.add(node)
        lp, ls, src, bnd, lm = state[node]
        out[node] = state[node]
        for b, e_lp, kind, e_lm in g.edges[node]:
            val = (lp + e_lp, ls + e_lp, src, max(bnd, kind), lm + e_lm)
            old = state.get(b)
            if old is None:
                state[b] = val
                if g.emitting[b] < 0:
                    heapq.heappush(heap, (rank[b], b))
            else:
                best = val if val[0] > old[0] else old
                state[b] = (best[0], float(np.logaddexp(old[1], val[1])),
                            best[2], best[3], best[4])
    for node, val in state.items():
        if g.emitting[node] >= 0:
            out[node] = val
    return out


# ---------------------------------------------------------------------------
# Builders

def from_lattice(lattice, dictionary: dict, model_set) -> RecognitionNetwork:
    """The recognition network of an HParse word network (``HVite -w``).

    Parameters
    ----------
    lattice : gaitkit.htk.lattice.Lattice
        As :func:`gaitkit.htk.lattice.read_lattice` returns it.
    dictionary : dict of str to list of list of str
    model_set : ModelSet
    """
    return build(word_graph_from_lattice(lattice), dictionary, model_set)


def word_graph_from_lattice(lattice) -> WordGraph:
    """A :class:`WordGraph` from a lattice object of :mod:`gaitkit.htk.lattice`.

    The entry is the node without predecessors and the exit the node without
    successors (HTK requires exactly one of each).
    """
    nodes = list(lattice.nodes)
    words, prons = [], []
    for node in nodes:
        word = getattr(node, "word", None)
        words.append(None if word in (None, "!NULL") else word)
        v = getattr(node, "pron", None)
        if v is None:
            v = getattr(node, "variant", None)
        prons.append(None if v is None else int(v) - 1)
    arcs = []
    for arc in lattice.arcs:
        lm = getattr(arc, "lm", None)
        if lm is None:
            lm = getattr(arc, "lm_score", None)
        arcs.append((int(arc.start), int(arc.end), float(lm or 0.0)))
    has_pred = {e for _, e, _ in arcs}
    has_succ = {s for s, _, _ in arcs}
    starts = [i for i in range(len(nodes)) if i not in has_pred]
    ends = [i for i in range(len(nodes)) if i not in has_succ]
    if len(starts) != 1 or len(ends) != 1:
        raise GaitkitError(f"a word network needs exactly one entry and one exit node "
                           f"(found {len(starts)} without predecessors, "
                           f"{len(ends)} without successors)")
    return WordGraph(words, arcs, starts[0], ends[0],
                     prons if any(p is not None for p in prons) else None)


def linear(words, dictionary: dict, model_set) -> RecognitionNetwork:
    """The network of one word sequence, for forced alignment (``HVite -a``).

    Parameters
    ----------
    words : sequence of str
    dictionary : dict of str to list of list of str
    model_set : ModelSet
    """
    words = list(words)
    if not words:
        raise GaitkitError("cannot align to an empty transcription")
    n = len(words)
    graph = WordGraph([None] + words + [None],
                      [(k, k + 1, 0.0) for k in range(n + 1)], 0, n + 1)
    return build(graph, dictionary, model_set)


def _identity_dict(names):
    return {name: [[name]] for name in names}


def free_loop(model_set, names=None, *, log_penalty: float = 0.0) -> RecognitionNetwork:
    """Any model, any number of times (at least one).

    Parameters
    ----------
    model_set : ModelSet
    names : sequence of str, optional
        Models in the loop (default: all).
    log_penalty : float
        Log probability added at every model entry (HVite's ``-p``).
    """
    names = list(model_set.names if names is None else names)
    n = len(names)
    # 0: start, 1: loop-back null, 2..n+1: words, n+2: end
    words = [None, None] + names + [None]
    arcs = [(0, 1, 0.0)]
    for k in range(n):
        arcs.append((1, 2 + k, log_penalty))
        arcs.append((2 + k, n + 2, 0.0))
    graph = WordGraph(words, arcs, 0, n + 2)
    # loop back from every word end to the loop node
    graph.arcs += [(2 + k, 1, 0.0) for k in range(n)]
    return build(graph, _identity_dict(names), model_set)


def alternating(model_set, names=("L", "R"), *, first=None) -> RecognitionNetwork:
    """A cycle ``names[0] -> names[1] -> ... -> names[0] -> ...``.

    Parameters
    ----------
    model_set : ModelSet
    names : sequence of str
        The models in cycle order.
    first : str, optional
        The model the stream must start with (default: any).
    """
    names = list(names)
    n = len(names)
    if n < 1:
        raise GaitkitError("an alternating network needs at least one model")
    if first is not None and first not in names:
        raise GaitkitError(f"first model {first!r} is not one of {names}")
    words = [None] + names + [None]
    arcs = []
    for k in range(n):
        if first is None or names[k] == first:
            arcs.append((0, 1 + k, 0.0))
        arcs.append((1 + k, 1 + (k + 1) % n, 0.0))
        arcs.append((1 + k, n + 1, 0.0))
    graph = WordGraph(words, arcs, 0, n + 1)
    return build(graph, _identity_dict(names), model_set)


def named(kind: str, model_set, labels=None, *, grammar=None, dictionary=None,
          online: bool = False) -> RecognitionNetwork:
    """The recognition network a recipe setting names.

    Parameters
    ----------
    kind : {"alternating", "free-loop", "grammar"}
        The step models in alternation (:func:`alternating`), in any order
        (:func:`free_loop`), or the corpus' HParse grammar with its
        dictionary (:func:`from_lattice`).
    model_set : ModelSet
    labels : sequence of str, optional
        The step models (default all of the model set).
    grammar : Lattice, str or grammar expression, optional
        For ``"grammar"``: the word network, or the grammar (text or parse)
        it is compiled from.
    dictionary : dict, optional
        For ``"grammar"``: the pronunciation dictionary.
    online : bool
        For the realtime decoder, which needs a network without end: a
        grammar is refused.

    Raises
    ------
    UsageError
        An unknown kind, a grammar for the online decoder, or a grammar
        network without its grammar and dictionary.
    """
    labels = list(model_set.names if labels is None else labels)
    choices = ONLINE_NETWORKS if online else NETWORKS
    if kind == "grammar" and online:
        raise UsageError("the realtime decoder needs a network without end: "
                         "alternating or free-loop (a grammar network is for offline decoding)")
    if kind not in choices:
        raise UsageError(f"unknown network {kind!r} (choose {', '.join(choices)})")
    if kind == "alternating":
        return alternating(model_set, labels)
    if kind == "free-loop":
        return free_loop(model_set, labels)
    if grammar is None or dictionary is None:
        raise UsageError("a grammar network needs the grammar and the dictionary")
    lattice = grammar if isinstance(grammar, Lattice) else compile_grammar(grammar)
    return from_lattice(lattice, dictionary, model_set)
