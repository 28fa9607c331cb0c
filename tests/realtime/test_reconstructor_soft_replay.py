"""The soft state assignment replayed a take at a time (one forward-filter
pass, OnlineDecoder.filtered_posteriors, and the posterior-weighted mapped
models in matrix products) against the streamed frames."""
import numpy as np
import pytest

from gaitkit.errors import GaitkitError
from gaitkit.realtime.reconstructor import phase_features

from test_reconstructor import loaded, make, take, tiny_model  # noqa: F401  (fixtures)

SOFT = [
    pytest.param({}, id="defaults"),
    pytest.param({"strategy": "fixed-lag", "lag": 2}, id="fixed-lag"),
    pytest.param({"strategy": "filter", "lag": 2}, id="filter-lag2"),
    pytest.param({"past": 5, "current": 3, "future": 2}, id="P5-C3-F2"),
    pytest.param({"engine": "recursive", "calibration": "adaptive"}, id="recursive+adaptive"),
    pytest.param({"covariance": "full"}, id="full MLPG"),
    pytest.param({"input_deltas": True, "calibration": "offset"}, id="deltas+offset"),
    pytest.param({"causal_deltas": "on", "causal_accels": "on", "shrinkage": 1.0},
                 id="causal accels"),
    pytest.param({"mapping": False}, id="no-mapping"),
    pytest.param({"decoder_input": "mapping", "resync": 0.0, "step_bounds": False},
                 id="mapping input"),
]


@pytest.mark.parametrize("options", SOFT)
def test_soft_replay_gives_the_streamed_frames(loaded, take, options):
    rec = make(loaded, assignment="soft", **options)
    streamed = rec.replay(take, stream=True)
    result = rec.replay(take)
    assert result.push_seconds is None                    # not streamed
    assert result.labels == streamed.labels
    np.testing.assert_array_equal(result.states, streamed.states)
    np.testing.assert_allclose(result.outputs, streamed.outputs, rtol=0, atol=1e-9)
    # the soft frames are not the hard ones (the weights are used)
    hard = make(loaded, assignment="hard", **options).replay(take).outputs
    assert np.max(np.abs(hard - result.outputs)) > 1e-6


@pytest.mark.parametrize("strategy, lag", [("viterbi", 0), ("fixed-lag", 3), ("filter", 1)])
def test_filtered_posteriors_are_the_pushed_ones(loaded, take, strategy, lag):
    rec = make(loaded, strategy=strategy, lag=lag)
    dec = rec.decoder
    obs = phase_features(take)
    dec.reset()
    pushed = []
    for row in obs:
        dec.push(row)
        pushed.append(dec.posteriors)
    batched = dec.filtered_posteriors(obs)
    assert dec.t == 0                                     # left reset
    np.testing.assert_allclose(batched, pushed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(batched.sum(axis=1), 1.0, rtol=1e-12)
    # the per-frame recursion (the underflow rescue's path) gives them too
    log_b = dec._log_b(obs, 0)[:, dec._state_pdf]        # (with the offset's uncertainty)
    np.testing.assert_array_equal(dec._posteriors_advanced(log_b), batched)


def test_filtered_posteriors_check_their_input(loaded, take):
    dec = make(loaded).decoder
    with pytest.raises(GaitkitError, match=r"shape \(T, n\)"):
        dec.filtered_posteriors(phase_features(take)[0])
    with pytest.raises(GaitkitError, match="values, expected"):
        dec.filtered_posteriors(take[:, :5])


def test_map_take_with_another_mapping_is_that_reconstructors_replay(loaded, take):
    # the tuning's use: one decoding, the mapping of other settings
    base = make(loaded, assignment="soft", causal_deltas="on", shrinkage=0.0)
    other = make(loaded, assignment="soft", causal_deltas="on", shrinkage=3.0,
                 shrink_to="model", pool_shrinkage=1.0)
    net_states, obs, post = base.decided_take(take)
    assert post.shape == (len(take), base.decoder.network.n_states)
    for weights in (post, None):
        got = base.map_take(net_states, obs, posteriors=weights, mapping=other.mapping)
        want = make(loaded, assignment="soft" if weights is not None else "hard",
                    causal_deltas="on", shrinkage=3.0, shrink_to="model",
                    pool_shrinkage=1.0).replay(take).outputs
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    with pytest.raises(GaitkitError, match="observations"):
        base.map_take(net_states, obs[:, :3], mapping=other.mapping)
