"""HParse grammars and their compilation to word networks."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import HTKFormatError
from gaitkit.htk.lattice import format_lattice, parse_lattice, read_lattice
from gaitkit.htk.grammar import compile_grammar, parse_grammar, read_grammar


@pytest.fixture
def lists(fixtures_dir):
    return fixtures_dir / "labels" / "lists"


def test_compiled_grammar_accepts_what_hparse_accepts(lists):
    hparse = read_lattice(lists / "wdnet")
    ours = read_grammar(lists / "grammar")
    net = compile_grammar(ours)
    assert (net.num_nodes, net.num_arcs) == (8, 12)  # HParse: 9 nodes, 13 arcs
    for n in range(1, 12):
        assert net.language(n) == hparse.language(n), n
    # and it writes and reads back
    text = format_lattice(net)
    assert format_lattice(parse_lattice(text)) == text


@pytest.mark.parametrize("grammar, sentences", [
    ("( a b c )", {("a", "b", "c")}),
    ("( a | b c )", {("a",), ("b", "c")}),
    ("( a [ b ] c )", {("a", "c"), ("a", "b", "c")}),
    ("( a { b } )", {("a",), ("a", "b"), ("a", "b", "b"), ("a", "b", "b", "b")}),
    ("( < a > )", {("a",), ("a", "a"), ("a", "a", "a"), ("a", "a", "a", "a")}),
    ("$x = p | q;\n( $x $x )", {("p", "p"), ("p", "q"), ("q", "p"), ("q", "q")}),
    ("# comment\n( a ( b | c ) )  # more\n", {("a", "b"), ("a", "c")}),
    ("( a !NULL b )", {("a", "b")}),
    ("( { a } b )", {("b",), ("a", "b"), ("a", "a", "b"), ("a", "a", "a", "b")}),
])
def test_grammar_languages(grammar, sentences):
    assert compile_grammar(grammar).language(4) == sentences


@pytest.mark.parametrize("grammar, place, match", [
    ("a b", "1:1", "main expression"),
    ("( a b", "1:6", r"'\)' expected, found the end"),
    ("( a ) b", "1:7", "text after the main expression"),
    ("( $v )", "1:4", r"\$v is used before it is defined"),
    ("$v = a )", "1:8", "';' expected, found '\\)'"),
    ("( a | )", "1:7", "a word, \\$variable or bracket expected"),
    ("( << a >> )", "1:3", "not supported"),
    ("( [ a } )", "1:7", r"'\]' expected"),
])
def test_grammar_errors(grammar, place, match):
    with pytest.raises(HTKFormatError, match=rf"^gram:{place}: .*{match}"):
        parse_grammar(grammar, "gram")


# ------------------------------------------------------------ grammar law

_leaf = st.sampled_from(["a", "b", "c", "!NULL"])


def _tree():
    return st.recursive(
        _leaf,
        lambda inner: st.one_of(
            st.tuples(st.just("seq"), st.lists(inner, min_size=2, max_size=3)),
            st.tuples(st.just("alt"), st.lists(inner, min_size=2, max_size=3)),
            st.tuples(st.sampled_from(["opt", "star", "plus", "group"]), inner)),
        max_leaves=6)


def _text(t) -> str:
    if isinstance(t, str):
        return t
    kind, body = t
    if kind == "seq":
        return " ".join(_text(x) for x in body)
    if kind == "alt":
        return "( " + " | ".join(_text(x) for x in body) + " )"
    left, right = {"opt": "[]", "star": "{}", "plus": "<>", "group": "()"}[kind]
    return f"{left} {_text(body)} {right}"


def _lang(t, n) -> set:
    """The word sequences of at most n words, straight from the definition."""
    def cat(xs, ys):
        return {x + y for x in xs for y in ys if len(x + y) <= n}

    if isinstance(t, str):
        return {()} if t == "!NULL" else {(t,)}
    kind, body = t
    if kind == "seq":
        out = {()}
        for x in body:
            out = cat(out, _lang(x, n))
        return out
    if kind == "alt":
        return set().union(*(_lang(x, n) for x in body))
    inner = _lang(body, n)
    if kind == "group":
        return inner
    if kind == "opt":
        return inner | {()}
    star = {()}
    while True:
        grown = star | cat(star, inner)
        if grown == star:
            break
        star = grown
    return star if kind == "star" else cat(inner, star)


def _has_null_cycle(net) -> bool:
    succ = {i: [a.end for a in net.arcs if a.start == i and net.nodes[a.end].word is None]
            for i, node in enumerate(net.nodes) if node.word is None}
    state = {}

    def dfs(v):
        state[v] = 1
        for w in succ.get(v, []):
            if state.get(w) == 1 or (w not in state and dfs(w)):
                return True
        state[v] = 2
        return False

    return any(dfs(v) for v in succ if v not in state)


@settings(max_examples=150, deadline=None)
@given(_tree())
def test_compiled_grammar_language_law(tree):
    text = f"( {_text(tree)} )"
    net = compile_grammar(text)
    assert net.language(4) == _lang(tree, 4), text
    assert not _has_null_cycle(net), text
    assert len(net.start_nodes) == 1 and len(net.end_nodes) == 1
