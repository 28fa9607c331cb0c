"""StateTimer: the states inside the decoder's steps timed by their expected
durations and the tempo (gaitkit.decode.timing)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.decode.network import alternating, free_loop
from gaitkit.decode.timing import (
    TEMPO_HISTORY,
    TIMINGS,
    StateTimer,
    expected_state_durations,
)
from gaitkit.errors import GaitkitError
from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream

SEED = 20261216
#: self-loops whose expected durations 1 / (1 - a_ii) are 2, 4 and 5 frames
STAY = (0.5, 0.75, 0.8)


def known_model_set(stay=STAY, names=("L", "R")):
    """Left-to-right models whose states last 2, 4 and 5 frames on average."""
    hmms = {}
    for k, name in enumerate(names):
        states = [State([Stream([Mixture(1.0, Gaussian.diagonal([4.0 * k + i], [1.0]))])])
                  for i in range(len(stay))]
        n = len(stay) + 2
        trans = np.zeros((n, n))
        trans[0, 1] = 1.0
        for i, p in enumerate(stay, start=1):
            trans[i, i], trans[i, i + 1] = p, 1.0 - p
        hmms[name] = HMM(name, states, trans)
    return ModelSet(Options(1, cov_kind="DIAGC"), hmms)


@pytest.fixture(scope="module")
def net():
    return alternating(known_model_set(), ("L", "R"))


def cols(net, name):
    """The network states of model `name`, in state order."""
    at = np.flatnonzero(net.state_model == name)
    return at[np.argsort(net.state_num[at])]


def ranks(net, states):
    return [int(net.state_num[j]) - 2 for j in states]


def steps(net, pattern):
    """Decoder decisions of whole steps: ``[(model, frames, first rank)]`` ->
    network states (the decoder's own state fixed at the first rank)."""
    out = []
    for name, n, first in pattern:
        c = cols(net, name)
        out += [int(c[first])] * n
    return np.array(out)


def test_expected_durations_of_the_transitions(net):
    d = expected_state_durations(net.model_set, ["L", "R"])
    np.testing.assert_allclose(d["L"], [2.0, 4.0, 5.0], rtol=1e-12)
    np.testing.assert_allclose(d["R"], [2.0, 4.0, 5.0], rtol=1e-12)


def test_a_step_of_the_expected_length_gets_the_expected_states(net):
    # the step of 11 frames (2 + 4 + 5) after a first step of the take:
    # frame e of the step is in the state whose share (e + 0.5) / 11 has reached
    timer = StateTimer(net, {"L": 11, "R": 11}, "duration")
    out = timer.run(steps(net, [("L", 11, 0), ("R", 11, 0)]))
    assert ranks(net, out[:11]) == [0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 2]
    assert ranks(net, out[11:]) == [0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 2]
    assert all(net.state_model[out[:11]] == "L") and all(net.state_model[out[11:]] == "R")
    # the first step was cut by the take's start: it does not count in the tempo
    assert timer.tempo == pytest.approx(1.0, abs=1e-12)


def test_the_decoder_timing_passes_the_decisions_through(net):
    idx = steps(net, [("L", 3, 1), ("R", 5, 0), ("L", 4, 2)])
    np.testing.assert_array_equal(StateTimer(net, {"L": 11, "R": 11}).run(idx), idx)


def test_a_step_entered_at_a_later_state_has_begun_before(net):
    # the take starts mid-step: the decoder's first decision is the second
    # state, which begins 2 frames (the first state's 2 of 11) into the step
    timer = StateTimer(net, {"L": 11, "R": 11}, "duration")
    out = timer.run(steps(net, [("L", 9, 1)]))
    assert ranks(net, out) == [1, 1, 1, 1, 2, 2, 2, 2, 2]


def test_the_tempo_follows_a_sped_up_walk(net):
    # steps of 11 frames, then of 8: after TEMPO_HISTORY steps of 8 the
    # step estimate is 8 and the states are timed on 8 frames
    walk = [("L", 11, 0)] + [("R" if k % 2 else "L", 11, 0) for k in range(1, 5)]
    fast = [("L" if k % 2 else "R", 8, 0) for k in range(7)]
    timer = StateTimer(net, {"L": 11, "R": 11}, "duration")
    idx = steps(net, walk + fast)
    tempos, estimates = [], []
    for j in idx:
        timer.push(j)
        tempos.append(timer.tempo)
        estimates.append(timer.step_estimate)
    start_fast = 5 * 11
    assert tempos[start_fast - 1] == pytest.approx(1.0, abs=1e-12)
    starts = [start_fast + 8 * k for k in range(len(fast))]
    seen = [estimates[s] for s in starts]
    # the estimate falls from 11 to 8 over TEMPO_HISTORY steps, and stays there
    assert seen[0] == pytest.approx(11.0, abs=1e-12)
    assert np.all(np.diff(seen) <= 1e-12)
    np.testing.assert_allclose(seen[TEMPO_HISTORY:], 8.0, rtol=1e-12)
    np.testing.assert_allclose(seen[1], 11.0 - 3.0 / TEMPO_HISTORY, rtol=1e-12)
    # and the last fast step is timed on 8 frames: shares 2/11, 6/11 of 8
    last = timer.run(idx)[-8:]
    assert ranks(net, last) == [0, 1, 1, 1, 2, 2, 2, 2]


def test_a_held_step_counts_at_most_twice_the_median(net):
    timer = StateTimer(net, {"L": 11, "R": 11}, "duration")
    timer.run(steps(net, [("L", 11, 0), ("R", 60, 0), ("L", 1, 0)]))
    assert timer.tempo == pytest.approx((2.0 + TEMPO_HISTORY - 1) / TEMPO_HISTORY, rel=1e-12)


def test_the_last_state_holds_a_step_longer_than_expected(net):
    timer = StateTimer(net, {"L": 11, "R": 11}, "duration")
    out = timer.run(steps(net, [("L", 11, 0), ("R", 20, 0)]))
    assert ranks(net, out[11:]) == [0, 0, 1, 1, 1, 1] + [2] * 14


def test_the_blend_follows_the_posteriors_and_never_goes_back(net):
    timer = StateTimer(net, {"L": 11, "R": 11}, "blend", spread=0.5)
    c = cols(net, "L")
    idx = np.full(6, c[0])
    post = np.zeros((6, net.n_states))
    # the posteriors favour the last state, then the first again
    for t, k in enumerate([0, 2, 2, 0, 0, 1]):
        post[t, c[k]] = 0.9
        post[t, c[(k + 1) % 3]] = 0.1
    out = timer.run(idx, post)
    assert ranks(net, out) == [0, 2, 2, 2, 2, 2]
    # with a narrow spread the timing wins over the posteriors
    spread = 0.8 * post
    spread[:, c] += 0.2 / 3
    narrow = StateTimer(net, {"L": 11, "R": 11}, "blend", spread=0.01).run(idx, spread)
    assert ranks(net, narrow) == [0, 0, 1, 1, 1, 1]
    # no posterior left on the states ahead (all of it behind): the prior alone
    behind = np.zeros((8, net.n_states))
    behind[:4, c] = 1.0 / 3
    behind[4:, c[0]] = 1.0
    out = StateTimer(net, {"L": 11, "R": 11}, "blend", spread=0.01).run(
        np.full(8, c[0]), behind)
    assert ranks(net, out) == [0, 0, 1, 1, 1, 1, 2, 2]


def test_given_state_durations_replace_the_transitions(net):
    timer = StateTimer(net, {"L": 10, "R": 10}, "duration",
                       state_durations={"L": [1, 1, 8], "R": [5, 4, 1]})
    out = timer.run(steps(net, [("L", 10, 0), ("R", 10, 0)]))
    assert ranks(net, out) == [0, 1] + [2] * 8 + [0] * 5 + [1] * 4 + [2]


def test_a_restart_of_the_same_model_is_a_new_step():
    net = free_loop(known_model_set(), ["L", "R"])
    c = cols(net, "L")
    idx = np.array([c[0]] * 11 + [c[2]] + [c[0]] * 11)
    out = StateTimer(net, {"L": 11, "R": 11}, "duration").run(idx)
    assert ranks(net, out[12:]) == [0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 2]


def test_bad_timer_settings_are_refused(net):
    prior = {"L": 11, "R": 11}
    with pytest.raises(GaitkitError, match="unknown state timing 'late'"):
        StateTimer(net, prior, "late")
    with pytest.raises(GaitkitError, match="spread must be a fraction of the step > 0"):
        StateTimer(net, prior, "blend", spread=0.0)
    with pytest.raises(GaitkitError, match="tempo history must be a whole number"):
        StateTimer(net, prior, history=0)
    with pytest.raises(GaitkitError, match="no median step length for model.s. R"):
        StateTimer(net, {"L": 11})
    with pytest.raises(GaitkitError, match="median step of model 'L' must be > 0 frames"):
        StateTimer(net, {"L": 0, "R": 11})
    with pytest.raises(GaitkitError, match="no state durations for model 'R'"):
        StateTimer(net, prior, state_durations={"L": [1, 2, 3]})
    with pytest.raises(GaitkitError, match="state durations of model 'L' must be 3 durations"):
        StateTimer(net, prior, state_durations={"L": [1, 2], "R": [1, 2, 3]})
    with pytest.raises(GaitkitError, match="state durations of model 'R' must be 3 durations"):
        StateTimer(net, prior, state_durations={"L": [1, 2, 3], "R": [1, -2, 3]})
    timer = StateTimer(net, prior, "blend")
    with pytest.raises(GaitkitError, match="frame 0: the blend timing needs the decoder's "
                                           "posteriors"):
        timer.push(0)
    with pytest.raises(GaitkitError, match="frame 0: network state 99 is not one of"):
        timer.push(99, np.zeros(net.n_states))


@st.composite
def decoder_paths(draw):
    """A decoder's decisions over an alternating network of 2 to 4 models of
    1 to 4 states: each frame stays, moves on inside the step (one state or
    a re-synchronisation further) or enters the next model at any state."""
    n_models = draw(st.integers(2, 4))
    n_emit = draw(st.integers(1, 4))
    stay = draw(st.lists(st.floats(0.05, 0.95), min_size=n_emit, max_size=n_emit))
    names = [f"M{k}" for k in range(n_models)]
    ms = known_model_set(stay, names)
    net = alternating(ms, names)
    n = draw(st.integers(1, 80))
    moves = draw(st.lists(st.integers(0, 9), min_size=n, max_size=n))
    model = draw(st.integers(0, n_models - 1))
    rank = draw(st.integers(0, n_emit - 1))
    path = []
    for mv in moves:
        if mv >= 7:
            model, rank = (model + 1) % n_models, (mv - 7) % n_emit
        elif mv >= 5:
            rank = min(n_emit - 1, rank + mv - 4)
        path.append(int(cols(net, names[model])[rank]))
    prior = {m: draw(st.floats(1.0, 40.0)) for m in names}
    return net, np.array(path), prior


@settings(max_examples=60, deadline=None)
@given(case=decoder_paths(), mode=st.sampled_from(TIMINGS), seed=st.integers(0, 2**31 - 1),
       spread=st.floats(0.01, 1.0))
def test_timed_states_stay_in_the_decided_step_and_never_go_back(case, mode, seed, spread):
    net, path, prior = case
    rng = np.random.default_rng(seed)
    post = rng.dirichlet(np.ones(net.n_states), size=len(path))
    timer = StateTimer(net, prior, mode, spread=spread)
    out = timer.run(path, post)
    # one state per frame, of the decided model instance
    assert out.shape == path.shape and out.dtype.kind == "i"
    np.testing.assert_array_equal(net.state_model_inst[out], net.state_model_inst[path])
    # inside one decided step, the timed state never goes back
    num = np.asarray(net.state_num)
    for t in range(1, len(path)):
        same_step = (net.state_model_inst[path[t]] == net.state_model_inst[path[t - 1]]
                     and num[path[t]] >= num[path[t - 1]])
        if same_step:
            assert num[out[t]] >= num[out[t - 1]]
    # frame by frame, after a reset, the same as the whole take
    timer.reset()
    again = [timer.push(j, p) for j, p in zip(path, post)]
    np.testing.assert_array_equal(again, out)
