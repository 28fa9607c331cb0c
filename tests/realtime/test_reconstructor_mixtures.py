"""The reconstructor on mixture models: the mixture_mapping option (moment,
best, heaviest), the batched replay against the stream, and the
single-Gaussian path unchanged."""
import numpy as np
import pytest

from gaitkit.htk.hhed import mix_up
from gaitkit.realtime.options import SETTINGS, ReconstructorOptions
from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.synth.mapping import StateMapping
from gaitkit.synth.mixmap import MixtureMapping

from test_reconstructor import loaded, make, take, tiny_model  # noqa: F401  (fixtures)


@pytest.fixture(scope="module")
def mixed(loaded):
    """The tiny models with 2 components per state (HHEd MU 2), the second
    component's weight raised so that the heaviest is not always the first."""
    model_set, manifest, stats = loaded
    ms = model_set.copy()
    n_states = next(iter(ms.hmms.values())).num_states
    mix_up(ms, 2, f"{{*.state[2-{n_states - 1}].mix}}")
    for k, (_, _, state) in enumerate(ms.emitting_states()):
        comps = state.streams[0].mixtures
        comps[0].weight, comps[1].weight = (0.35, 0.65) if k % 2 else (0.6, 0.4)
    return ms, manifest, stats


def build(models, **options):
    model_set, manifest, stats = models
    return Reconstructor(model_set, manifest, train_mean=stats.mean, **options)


def test_the_option_is_a_reconstructor_setting():
    s = SETTINGS["mixture_mapping"]
    assert s.choices == ("moment", "best", "heaviest") and s.default == "moment"
    assert s.toml == ("synthesis", "mixture_mapping")
    assert ReconstructorOptions(mixture_mapping="best").mixture_mapping == "best"


def test_single_gaussian_models_are_mapped_as_before_whatever_the_option(loaded, take):
    ref = make(loaded).replay(take).outputs
    for feed in ("moment", "best", "heaviest"):
        rec = make(loaded, mixture_mapping=feed)
        assert type(rec.mapping) is StateMapping
        np.testing.assert_array_equal(rec.replay(take).outputs, ref)


OPTIONS = [
    pytest.param({}, id="defaults"),
    pytest.param({"decoder_input": "mapping", "resync": 0.0, "step_bounds": False,
                  "shrinkage": 0.0, "causal_deltas": "off"}, id="paper"),
    pytest.param({"covariance": "full"}, id="full MLPG"),
    pytest.param({"engine": "recursive", "shrinkage": 1.0}, id="recursive+shrinkage"),
    pytest.param({"mapping": False}, id="no-mapping"),
    pytest.param({"assignment": "soft"}, id="soft"),
    pytest.param({"strategy": "filter", "input_deltas": True}, id="filter+deltas"),
]


@pytest.mark.parametrize("feed", ["moment", "best"])
@pytest.mark.parametrize("options", OPTIONS)
def test_mixture_replay_gives_the_streamed_frames(mixed, take, feed, options):
    rec = build(mixed, mixture_mapping=feed, **options)
    assert isinstance(rec.mapping, MixtureMapping) and rec.mapping.feed == feed
    streamed, frames = rec.run(take)
    result = rec.replay(take)
    assert result.labels == [f.label for f in frames]
    np.testing.assert_allclose(result.outputs, streamed, rtol=1e-9, atol=1e-12)
    assert np.all(np.isfinite(streamed))


def test_heaviest_is_the_single_gaussian_mapping_of_each_heaviest_component(mixed, take):
    ms, manifest, stats = mixed
    rec = build(mixed, mixture_mapping="heaviest")
    assert type(rec.mapping) is StateMapping
    reduced = ms.copy()
    for _, _, state in reduced.emitting_states():
        comps = state.streams[0].mixtures
        best = max(comps, key=lambda m: m.weight)
        best.weight = 1.0
        state.streams[0].mixtures = [best]
    # the decoder differs (it scores the mixture), so compare the mapping itself
    ref = Reconstructor(reduced, manifest, train_mean=stats.mean).mapping
    np.testing.assert_array_equal(rec.mapping.weighted_offsets, ref.weighted_offsets)
    np.testing.assert_array_equal(rec.mapping.precisions, ref.precisions)


def test_the_feeds_give_different_reconstructions(mixed, take):
    out = {feed: build(mixed, mixture_mapping=feed).replay(take).outputs
           for feed in ("moment", "best", "heaviest")}
    assert not np.allclose(out["moment"], out["heaviest"], rtol=1e-6, atol=1e-9)
    assert not np.allclose(out["moment"], out["best"], rtol=1e-6, atol=1e-9)
