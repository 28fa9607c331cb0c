"""The writers the corpus uses: HParse grammars (format_grammar) and HTS
window files (write_window), each read back by its reader."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import UsageError
from gaitkit.htk import grammar as G
from gaitkit.htk.deltas import (append_deltas, apply_windows, format_window, read_window,
                                regression_window_coefficients, write_window)
from gaitkit.htk.grammar import (alternatives, format_grammar, one_or_more, optional,
                                 parse_grammar, sequence, word, write_grammar, zero_or_more)
from gaitkit.synth.windows import regression_windows


def test_the_step_grammar(tmp_path):
    left, right = word("L"), word("R")
    grammar = alternatives(sequence(one_or_more(sequence(left, right)), optional(left)),
                           sequence(one_or_more(sequence(right, left)), optional(right)))
    write_grammar(tmp_path / "grammar", grammar)
    assert (tmp_path / "grammar").read_text() == "( < L R > [ L ] | < R L > [ R ] )\n"
    assert parse_grammar((tmp_path / "grammar").read_text()) == grammar


def test_alternatives_inside_a_sequence_are_bracketed():
    g = sequence(word("a"), alternatives(word("b"), word("c")), zero_or_more(word("d")))
    assert format_grammar(g) == "( a ( b | c ) { d } )\n"
    assert parse_grammar(format_grammar(g)) == g


@pytest.mark.parametrize("name", ["", "a b", "x|y", "$v", "<a>", "#c"])
def test_words_the_notation_cannot_hold(name):
    with pytest.raises(UsageError, match="cannot be a word of an HParse grammar"):
        word(name)


_words = st.sampled_from(["L", "R", "step", "!NULL", "w2"]).map(word)
_exprs = st.recursive(_words, lambda inner: st.one_of(
    st.lists(inner, min_size=2, max_size=3).map(lambda xs: sequence(*xs)),
    st.lists(inner, min_size=2, max_size=3).map(lambda xs: alternatives(*xs)),
    inner.map(optional), inner.map(zero_or_more), inner.map(one_or_more)), max_leaves=8)


@settings(max_examples=80, deadline=None)
@given(_exprs)
def test_format_then_parse_is_the_identity(expr):
    assert parse_grammar(format_grammar(expr)) == _flat(expr)


def _flat(e):
    """What the parser gives: nested sequences (alternatives) flattened into one."""
    if isinstance(e, G._Seq):
        items = []
        for i in map(_flat, e.items):
            items.extend(i.items if isinstance(i, G._Seq) else [i])
        return G._Seq(tuple(items))
    if isinstance(e, G._Alt):
        items = []
        for i in map(_flat, e.items):
            items.extend(i.items if isinstance(i, G._Alt) else [i])
        return G._Alt(tuple(items))
    if isinstance(e, G._Rep):
        return G._Rep(_flat(e.item), e.kind)
    return e


def test_window_file_round_trip(tmp_path):
    coef = np.array([1.0 / 3, -0.5, 0.0, 0.5, -1.0 / 3])
    write_window(tmp_path / "win1", coef)
    assert (tmp_path / "win1").read_text().startswith("5 0.3333333333333333 -0.5 ")
    np.testing.assert_array_equal(read_window(tmp_path / "win1"), coef)
    with pytest.raises(ValueError, match="a window file holds a centred window"):
        format_window([0.5, 0.5])
    with pytest.raises(ValueError, match="window coefficients must be finite"):
        format_window([np.nan])


def test_regression_windows_are_hcopy_deltas_inside_the_take():
    rng = np.random.default_rng(11)
    c = rng.normal(size=(40, 3)).astype(np.float32)
    htk = append_deltas(c, "USER_D_A", 2, 3).astype(np.float64)
    win = apply_windows(c, regression_window_coefficients(2, 3))
    inside = slice(5, 35)                     # beyond the edge frames HCopy replicates
    np.testing.assert_allclose(win[inside], htk[inside], rtol=0, atol=1e-5)
    for a, b in zip(regression_windows(2, 3), regression_window_coefficients(2, 3)):
        np.testing.assert_array_equal(a.coefficients, b)
        assert a.left == -(b.size // 2) and a.right == b.size // 2
