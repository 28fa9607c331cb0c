"""The reconstructor's state timing (the state_timing option): the streamed
pushes and the whole-file replay give the same frames, the decided steps
are the decoder's, and the option reaches the recipe and the CLI."""
import numpy as np
import pytest

from gaitkit.decode.timing import TIMINGS
from gaitkit.errors import UsageError
from gaitkit.realtime.options import SETTINGS, ReconstructorOptions

from test_reconstructor import loaded, make, take, tiny_model  # noqa: F401  (fixtures)
from test_reconstructor_replay import test_replay_gives_the_streamed_frames as replay_equal

OPTIONS = [
    pytest.param({"state_timing": "duration"}, id="duration"),
    pytest.param({"state_timing": "blend"}, id="blend (streams)"),
    pytest.param({"state_timing": "duration", "past": 5, "current": 3, "future": 2},
                 id="duration P5-C3-F2"),
    pytest.param({"state_timing": "duration", "strategy": "fixed-lag", "lag": 2},
                 id="duration fixed-lag"),
    pytest.param({"state_timing": "blend", "strategy": "fixed-lag", "lag": 2},
                 id="blend fixed-lag"),
    pytest.param({"state_timing": "duration", "strategy": "filter"}, id="duration filter"),
    pytest.param({"state_timing": "duration", "network": "free-loop"}, id="duration free-loop"),
    pytest.param({"state_timing": "duration", "input_deltas": True}, id="duration deltas"),
    pytest.param({"state_timing": "blend", "assignment": "soft"}, id="blend soft"),
]


@pytest.mark.parametrize("options", OPTIONS)
def test_replay_gives_the_streamed_frames_with_timed_states(loaded, take, options):
    replay_equal(loaded, take, options)


@pytest.mark.parametrize("mode", ["duration", "blend"])
def test_the_timing_keeps_the_decoded_steps_and_retimes_their_states(loaded, take, mode):
    # the hard assignment: the soft one maps with the decoder's posteriors,
    # which the timing does not change
    decoder = make(loaded, assignment="hard").replay(take)
    timed = make(loaded, state_timing=mode, assignment="hard").replay(take)
    # the same model on every frame: the decoder decides the steps
    assert timed.labels == decoder.labels
    changed = np.flatnonzero(timed.states != decoder.states)
    assert changed.size > 0
    assert not np.array_equal(timed.outputs, decoder.outputs)
    # inside each decided step the timed state never goes back
    for t in range(1, len(take)):
        if decoder.labels[t] == decoder.labels[t - 1] and \
                decoder.states[t] >= decoder.states[t - 1]:
            assert timed.states[t] >= timed.states[t - 1]


def test_the_timing_restarts_with_the_take(loaded, take):
    rec = make(loaded, state_timing="duration")
    first = rec.replay(take[:40], stream=True)
    rec.replay(take[40:], stream=True)
    again = rec.replay(take[:40], stream=True)
    np.testing.assert_array_equal(again.states, first.states)
    np.testing.assert_array_equal(again.outputs, first.outputs)


def test_the_state_timing_setting():
    setting = SETTINGS["state_timing"]
    assert setting.choices == TIMINGS
    assert setting.toml == ("decode", "state_timing")
    assert ReconstructorOptions().state_timing == "decoder"
    with pytest.raises(UsageError, match="unknown state_timing 'late'"):
        ReconstructorOptions(state_timing="late")
    assert ReconstructorOptions().changed(state_timing="blend").state_timing == "blend"


def test_the_tempo_prior_is_the_median_training_step(loaded):
    from gaitkit.decode.timing import expected_state_durations
    from gaitkit.realtime.reconstructor import _state_timer

    rec = make(loaded, state_timing="duration")
    assert rec.timer.step_frames == {m: float(np.median(v)) for m, v in rec.step_frames.items()}
    # a model folder without training steps: the models' expected step durations
    model_set = loaded[0]
    timer = _state_timer(rec.decoder.network, model_set, {}, "duration")
    for m, d in expected_state_durations(model_set, list(rec.step_frames)).items():
        assert timer.step_frames[m] == pytest.approx(float(d.sum()), rel=1e-12)
