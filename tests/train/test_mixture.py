"""HERest's mixture E-step and M-step on small models (gaitkit.train.mixture)."""
import io
import itertools

import numpy as np
import pytest

from gaitkit.errors import GaitkitError, UsageError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.train.herest import HERestOptions, run
from gaitkit.train.hrest import hrest
from gaitkit.train.mixture import (MixturePreparedSet, collect_mixtures, update_mixtures,
                                   _floor_weights)

SEED = 20261216


def _model_set(weights=(0.5, 0.5)):
    """One 3-state model (one emitting state), 2-d, components at -1 and +1."""
    mixes = [Mixture(w, Gaussian.diagonal([sign, 0.0], [0.5, 0.5]))
             for w, sign in zip(weights, (-1.0, 1.0))]
    trans = np.array([[0.0, 1.0, 0.0], [0.0, 0.8, 0.2], [0.0, 0.0, 0.0]])
    hmm = HMM("a", [State([Stream(mixes)])], trans)
    return ModelSet(Options(vec_size=2, parm_kind="USER"), {"a": hmm})


def _data(rng, n_utt=4, length=60):
    """Frames from two clusters, 30% at (-2, 0.5) and 70% at (1.5, -0.5)."""
    out = []
    for k in range(n_utt):
        left = rng.random(length) < 0.3
        x = np.where(left[:, None], [-2.0, 0.5], [1.5, -0.5]) + 0.3 * rng.standard_normal((length, 2))
        out.append((f"u{k}", x, ["a"]))
    return out


def _fit(ms, data, flags, **kw):
    acc = collect_mixtures(ms, data, min_log_occ=None)
    update_mixtures(ms, acc, flags=frozenset(flags), min_examples=1, **kw)
    return acc


def test_state_output_is_the_log_sum_over_components():
    ms = _model_set((0.25, 0.75))
    prep = MixturePreparedSet(ms)
    x = np.array([[0.3, -0.2], [-1.5, 0.1]])
    _, log_state = prep.log_likelihoods(x)
    mixes = ms["a"].states[0].streams[0].mixtures
    want = np.log(sum(m.weight * np.exp(m.gaussian.log_likelihood(x)) for m in mixes))
    np.testing.assert_allclose(log_state[:, 0], want, rtol=1e-12, atol=0)


def test_weights_follow_the_clusters_and_em_raises_the_likelihood():
    rng = np.random.default_rng(SEED)
    data = _data(rng)
    ms = _model_set()
    log_probs = []
    for _ in range(6):
        acc = _fit(ms, data, "tmvw")
        log_probs.append(acc.log_prob)
    # weights are computed in float32 as HTK does: near convergence that moves
    # log P by float32 noise (about 1e-7 of it)
    assert all(b >= a - 1e-6 * abs(a) for a, b in zip(log_probs, log_probs[1:])), log_probs
    w = [m.weight for m in ms["a"].states[0].streams[0].mixtures]
    np.testing.assert_allclose(w, [0.3, 0.7], rtol=0, atol=0.05)
    np.testing.assert_allclose(sum(w), 1.0, rtol=0, atol=1e-6)


@pytest.mark.parametrize("flags", ["".join(c) for r in range(1, 5)
                                   for c in itertools.combinations("tmvw", r)])
def test_only_the_named_parameters_change(flags):
    rng = np.random.default_rng(SEED)
    data = _data(rng)
    ms = _model_set()
    before = ms.copy()
    _fit(ms, data, flags)
    old, new = before["a"], ms["a"]
    changed = {
        "t": not np.array_equal(old.trans_mat, new.trans_mat),
        "w": any(a.weight != b.weight for a, b in zip(old.states[0].streams[0].mixtures,
                                                     new.states[0].streams[0].mixtures)),
        "m": any(not np.array_equal(a.gaussian.mean, b.gaussian.mean)
                 for a, b in zip(old.states[0].streams[0].mixtures,
                                 new.states[0].streams[0].mixtures)),
        "v": any(not np.array_equal(a.gaussian.variance, b.gaussian.variance)
                 for a, b in zip(old.states[0].streams[0].mixtures,
                                 new.states[0].streams[0].mixtures)),
    }
    assert {k for k, v in changed.items() if v} == set(flags)


def test_defunct_component_is_not_scored_nor_updated():
    rng = np.random.default_rng(SEED)
    ms = _model_set((1.0, 0.0))
    prep = MixturePreparedSet(ms)
    assert list(prep.live[0]) == [0]
    dead = ms["a"].states[0].streams[0].mixtures[1].gaussian
    mean, var = dead.mean.copy(), dead.variance.copy()
    _fit(ms, _data(rng), "tmvw")
    mixes = ms["a"].states[0].streams[0].mixtures
    assert mixes[1].weight == 0.0 and mixes[0].weight == 1.0
    np.testing.assert_array_equal(dead.mean, mean)
    np.testing.assert_array_equal(dead.variance, var)


def test_a_component_losing_its_frames_becomes_defunct():
    rng = np.random.default_rng(SEED)
    ms = _model_set((0.5, 0.5))
    far = ms["a"].states[0].streams[0].mixtures[1].gaussian
    far.mean = np.array([400.0, 400.0])
    far.gconst = None
    _fit(ms, _data(rng), "tmvw")
    mixes = ms["a"].states[0].streams[0].mixtures
    assert mixes[1].weight == 0.0
    np.testing.assert_array_equal(far.mean, [400.0, 400.0])


def test_weight_floor_as_herest():
    w = _floor_weights(np.array([0.6, 0.395, 0.005]), 0.05)
    assert w[2] == pytest.approx(0.05, abs=1e-7)
    np.testing.assert_allclose(w.sum(), 1.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(w[0] / w[1], 0.6 / 0.395, rtol=1e-6, atol=0)
    with pytest.raises(GaitkitError, match="weight floor 0.6 times 2 components is more than 1"):
        _floor_weights(np.array([0.9, 0.05, 0.05]), 0.6)


def test_every_component_defunct_is_an_error():
    ms = _model_set((0.0, 0.0))
    with pytest.raises(GaitkitError, match="state 2: every mixture component is defunct"):
        MixturePreparedSet(ms)


@pytest.mark.parametrize("switch, message", [
    (["-d", "hmms"], "-d is not supported by gaitkit: gaitkit loads the models from MMFs"),
    (["-o", "new"], "-o is not supported by gaitkit"),
    (["-x", "mmf"], "-x is not supported by gaitkit"),
])
def test_herest_refuses_model_file_switches(switch, message):
    options = HERestOptions.from_argv(switch + ["-H", "hmmdefs", "models.list", "a.htk"])
    with pytest.raises(UsageError, match=message):
        run(options, out=io.StringIO())


def test_herest_refuses_parallel_mode_on_mixtures(fixtures_dir, tmp_path):
    root = fixtures_dir / "train"
    options = HERestOptions.from_argv(
        ["-C", str(root / "config/train.cfg"), "-p", "1",
         "-H", str(fixtures_dir / "hhed/diag/mix2_hhed/hmmdefs"), "-M", str(tmp_path),
         str(root / "lists/models.list"), str(root / "param/USER_D_A/dataset-1_walk_sad_001.htk")])
    with pytest.raises(UsageError, match="mixture models in one process only"):
        run(options, out=io.StringIO())


def test_hrest_on_mixtures_never_lowers_the_likelihood():
    rng = np.random.default_rng(SEED)
    segments = [x for _, x, _ in _data(rng)]
    ms = _model_set()
    result = hrest(ms, "a", segments, max_iter=5, epsilon=0.0, flags=frozenset("tmvw"))
    probs = result.avg_log_probs
    assert len(probs) == 5
    assert all(b >= a - 1e-6 * abs(a) for a, b in zip(probs, probs[1:])), probs
    w = [m.weight for m in ms["a"].states[0].streams[0].mixtures]
    np.testing.assert_allclose(w, [0.3, 0.7], rtol=0, atol=0.05)
