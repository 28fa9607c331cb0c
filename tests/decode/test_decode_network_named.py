"""decode.network.named: the recognition network a recipe setting names."""
import numpy as np
import pytest

from gaitkit.decode.network import alternating, free_loop, named
from gaitkit.errors import UsageError
from gaitkit.htk.dictionary import Pronunciation
from gaitkit.htk.grammar import compile_grammar

from decode_stubs import dense

SEED = 5
GRAMMAR = "( < L R > [ L ] | < R L > [ R ] )"
DICT = {"L": [Pronunciation(["L"], "L")], "R": [Pronunciation(["R"], "R")]}


def _same(a, b):
    np.testing.assert_array_equal(dense(a), dense(b))
    np.testing.assert_array_equal(a.log_init, b.log_init)
    np.testing.assert_array_equal(a.log_final, b.log_final)


def test_each_name_gives_its_builder(stub):
    ms = stub(np.random.default_rng(SEED), n_emit=3)
    _same(named("alternating", ms, ["L", "R"]), alternating(ms, ["L", "R"]))
    _same(named("free-loop", ms), free_loop(ms))
    _same(named("alternating", ms, ["L", "R"], online=True), alternating(ms, ["L", "R"]))
    # text, parse or lattice: the same network
    text = named("grammar", ms, grammar=GRAMMAR, dictionary=DICT)
    _same(text, named("grammar", ms, grammar=compile_grammar(GRAMMAR), dictionary=DICT))
    assert np.isfinite(text.log_final).sum() > 0


def test_bad_choices(stub):
    ms = stub(np.random.default_rng(SEED), n_emit=2)
    with pytest.raises(UsageError, match=r"unknown network 'ring' \(choose alternating, "
                                         r"free-loop, grammar\)"):
        named("ring", ms)
    with pytest.raises(UsageError, match=r"unknown network 'ring' \(choose alternating, "
                                         r"free-loop\)$"):
        named("ring", ms, online=True)
    with pytest.raises(UsageError, match="the realtime decoder needs a network without end"):
        named("grammar", ms, grammar=GRAMMAR, dictionary=DICT, online=True)
    with pytest.raises(UsageError, match="a grammar network needs the grammar and the "
                                         "dictionary"):
        named("grammar", ms, grammar=GRAMMAR)
