"""HERest's E-step over fixed shards: the partition and the ordered reduction."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import GaitkitError, HTKFormatError
from gaitkit.recipe.cluster import InProcessEngine
from gaitkit.train.herest import collect
from gaitkit.train.shards import (Utterance, collect_shard, collect_sharded, load_frames,
                                  partition, reduce_in_order, utterances_of)


@pytest.fixture(scope="module")
def chain(diag_chain):
    return diag_chain


def _same(a, b):
    for name in a.models:
        for attr in ("trans", "occ", "gauss_occ", "sum_x", "sum_xx"):
            assert getattr(a.models[name], attr).tobytes() == \
                getattr(b.models[name], attr).tobytes(), (name, attr)
    assert (a.log_prob, a.n_frames, a.n_utterances) == (b.log_prob, b.n_frames, b.n_utterances)


def test_partition_worked_example():
    utts = [Utterance(f"u{k}", f"u{k}", ("L",), n) for k, n in enumerate([5, 3, 9, 1, 1, 4])]
    shards = partition(utts, shard_frames=8)
    assert [[u.key for u in s] for s in shards] == [["u0", "u1"], ["u2"], ["u3", "u4", "u5"]]


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(1, 500), max_size=40), st.integers(1, 2000))
def test_partition_law(frames, shard_frames):
    """Law: every utterance once, in order; every shard but the last is full."""
    utts = [Utterance(str(k), str(k), (), n) for k, n in enumerate(frames)]
    shards = partition(utts, shard_frames)
    assert [u for s in shards for u in s] == utts
    assert all(shards)
    assert all(sum(u.n_frames for u in s) >= shard_frames for s in shards[:-1])


def test_bad_shard_size_is_refused():
    with pytest.raises(GaitkitError, match="the shard size must be at least 1 frame, got 0"):
        partition([], 0)


def test_one_shard_equals_herest_collect(chain):
    """With every file in one shard, the E-step is HERest's own, bit for bit."""
    ms, entries = chain
    utts = utterances_of(entries)
    whole = collect(ms, ((u.key, load_frames(u), u.names) for u in utts))
    acc, results = collect_sharded(ms, utts, shard_frames=10 ** 9)
    _same(acc, whole)
    assert len(results) == len(utts) == 25


def test_sharded_statistics_agree_with_one_pass(chain):
    ms, entries = chain
    utts = utterances_of(entries)
    one, _ = collect_sharded(ms, utts, shard_frames=10 ** 9)
    many, _ = collect_sharded(ms, utts, shard_frames=700)
    for name in one.models:
        np.testing.assert_allclose(many.models[name].sum_xx, one.models[name].sum_xx,
                                   rtol=1e-12, atol=1e-9)
    assert many.n_frames == one.n_frames


def test_engine_and_loop_give_the_same_bits(chain):
    ms, entries = chain
    utts = utterances_of(entries)
    loop, _ = collect_sharded(ms, utts, shard_frames=700)
    engine, _ = collect_sharded(ms, utts, InProcessEngine(), shard_frames=700)
    _same(loop, engine)


def test_shipped_bytes_equal_read_files(chain):
    ms, entries = chain
    read, _ = collect_sharded(ms, utterances_of(entries), shard_frames=700)
    shipped, _ = collect_sharded(ms, utterances_of(entries, ship_data=True), shard_frames=700)
    _same(read, shipped)


def test_reduce_refuses_a_missing_shard(chain):
    ms, entries = chain
    part = collect_shard(ms, utterances_of(entries[:1]), 1)
    with pytest.raises(GaitkitError, match=r"shard results \[1\] are not one per shard"):
        reduce_in_order(ms, [part])


def test_unreadable_file_is_named(chain, tmp_path):
    ms, entries = chain
    with pytest.raises(HTKFormatError, match=r"gone\.htk: cannot read the parameter file"):
        utterances_of([("gone", tmp_path / "gone.htk", ["L"])])


def test_label_without_model_is_named(chain):
    ms, entries = chain
    key, path, _ = entries[0]
    with pytest.raises(GaitkitError, match=r"label\(s\) X have no model"):
        collect_sharded(ms, utterances_of([(key, path, ["L", "X"])]))
