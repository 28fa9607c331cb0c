"""The mapping's leave-one-take-out options in the reconstructor: the causal
inputs (span, second differences), the pooled shrinkage targets and the
variance scale give the same frames streamed and replayed a take at a time,
on the tiny synthetic corpus of tiny_recipe.py."""
import warnings

import numpy as np
import pytest
from tiny_recipe import tiny_recipe_fixture

from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.realtime.reconstructor import Reconstructor, causal_inputs, load_model_dir


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


@pytest.fixture(scope="module")
def loaded(tiny):
    return load_model_dir(tiny.models)


def test_causal_inputs_worked_example():
    x = np.array([[0.0], [1.0], [3.0], [6.0]])
    got = causal_inputs(x, span=2, accels=True)
    # (x_t - x_(t-2)) / 2 with the first frame repeated before the take
    np.testing.assert_allclose(got[:, 1], [0.0, 0.5, 1.5, 2.5], rtol=1e-12)
    # x_t - 2 x_(t-1) + x_(t-2)
    np.testing.assert_allclose(got[:, 2], [0.0, 1.0, 1.0, 1.0], rtol=1e-12)
    np.testing.assert_array_equal(got[:, 0], x[:, 0])
    assert causal_inputs(x).shape == (4, 2)


OPTIONS = [
    pytest.param({"causal_deltas": "on", "causal_span": 2}, id="span 2"),
    pytest.param({"causal_deltas": "on", "causal_accels": "on", "shrinkage": 1.0,
                  "conditional_covariance": "residual"}, id="accels+residual"),
    pytest.param({"causal_deltas": "on", "shrinkage": 3.0, "shrink_to": "model",
                  "pool_shrinkage": 1.0}, id="pooled per model"),
    pytest.param({"causal_deltas": "on", "causal_accels": "on", "causal_span": 3,
                  "shrinkage": 1.0, "shrink_to": "all", "assignment": "soft"},
                 id="pooled over all, soft"),
]


@pytest.mark.parametrize("options", OPTIONS)
def test_the_options_stream_as_they_replay(tiny, loaded, options):
    model_set, manifest, stats = loaded
    rec = Reconstructor(model_set, manifest, train_mean=stats.mean, **options)
    take = tiny.inputs(tiny.takes("test")[0])
    streamed, frames = rec.run(take)
    result = rec.replay(take)
    np.testing.assert_array_equal(result.states, [f.state for f in frames])
    np.testing.assert_allclose(result.outputs, streamed, rtol=1e-9, atol=1e-12)
    assert rec.delay == 0
    n_in = manifest.input_static.size
    assert rec.mapping.nx == n_in * (3 if options.get("causal_accels") == "on" else 2)


def test_the_mapped_take_is_what_the_replay_feeds_mlpg(tiny, loaded):
    model_set, manifest, stats = loaded
    rec = Reconstructor(model_set, manifest, train_mean=stats.mean, assignment="hard",
                        variance_scale="off")
    take = tiny.inputs(tiny.takes("test")[0])
    states, means, variances = rec.mapped_take(take)
    assert means.shape == variances.shape == (len(take), rec.y_dims.size)
    # the MLPG of these means and precisions is the replay
    rec.reset()
    out = rec.engine.run_weighted(means / variances, 1.0 / variances)
    np.testing.assert_allclose(out, rec.replay(take).outputs, rtol=1e-9, atol=1e-12)
    labels = [rec.mapping.labels[s] for s in states]
    result = rec.replay(take)
    assert [lab[0] for lab in labels] == result.labels


def test_the_options_are_checked(loaded):
    model_set, manifest, _ = loaded
    with pytest.raises(UsageError, match="causal_span must be within"):
        Reconstructor(model_set, manifest, causal_span=-1)
    with pytest.raises(UsageError, match=r"unknown shrink_to .mean. \(choose auto, zero, model, all\)"):
        Reconstructor(model_set, manifest, shrink_to="mean")
