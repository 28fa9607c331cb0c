"""The online decoder's recovery from a misleading start (issue 13).

A worked example: two step models of three states over one dimension, L
near +1 and R near -1, except that R's first state is broad (variance
25): it is the only state that explains frames far from both (a posture
no training take had).  The take opens with 2 s of such frames, then
alternates L and R steps of 15 frames.  With noisy steps (sd 0.6) the
paper's forward-only Viterbi keeps deciding R's broad state through the
start and the first step after it; with the step-duration bounds and the
re-synchronising decision path no decision run is longer than the longest
step allowed.  With clearer steps (sd 0.3) the recovering decoder is
right at every frame from the second step after the start on.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.decode.network import alternating
from gaitkit.decode.online import OnlineDecoder
from gaitkit.errors import GaitkitError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream

STEP = 15                  # frames per step
MISLEAD = 60               # 2 s at 30 fps


def _model_set():
    hmms = {}
    for name, mean, first_var in (("L", 1.0, 0.05), ("R", -1.0, 25.0)):
        states = []
        for k in range(3):
            var = first_var if k == 0 else 0.05
            states.append(State([Stream([Mixture(1.0, Gaussian.diagonal(
                np.array([mean]), np.array([var])))])]))
        trans = np.zeros((5, 5))
        trans[0, 1] = 1.0
        for i in range(1, 4):
            trans[i, i], trans[i, i + 1] = 0.8, 0.2
        hmms[name] = HMM(name, states, trans)
    return ModelSet(Options(1, parm_kind="USER", cov_kind="DIAGC"), hmms)


def _take(seed=7, noise=0.6):
    """(frames (T, 1), true model per frame; '' over the misleading start)."""
    rng = np.random.default_rng(seed)                  # seed 7, said so
    x = [np.full(MISLEAD, 6.0)]
    truth = [""] * MISLEAD
    for k in range(8):
        name = "LR"[k % 2]
        x.append(np.full(STEP, 1.0 if name == "L" else -1.0))
        truth += [name] * STEP
    x = np.concatenate(x) + rng.normal(scale=noise, size=MISLEAD + 8 * STEP)
    return x[:, None], np.array(truth)


def _decided_models(decoder, x):
    net = decoder.network
    return np.array([str(net.state_model[j]) for j in decoder.viterbi_states(x)])


def _longest_run(models):
    run = best = 1
    for a, b in zip(models[:-1], models[1:]):
        run = run + 1 if a == b else 1
        best = max(best, run)
    return best


def test_plain_forward_viterbi_stays_on_the_broad_state():
    net = alternating(_model_set(), ["L", "R"])
    x, truth = _take()
    models = _decided_models(OnlineDecoder(net), x)
    # through the misleading start and the whole first L step after it
    assert _longest_run(models) > MISLEAD + STEP
    assert np.all(models[MISLEAD:MISLEAD + STEP] == "R")


def test_bounded_decision_path_cannot_lock_up():
    net = alternating(_model_set(), ["L", "R"])
    x, truth = _take()
    dec = OnlineDecoder(net, durations={"L": (9, 20), "R": (9, 20)}, resync=3.0)
    models = _decided_models(dec, x)
    assert _longest_run(models) <= 20
    # it follows the steps after the start better than the plain decoder
    plain = _decided_models(OnlineDecoder(net), x)
    after = slice(MISLEAD + STEP, None)
    assert np.mean(models[after] == truth[after]) > np.mean(plain[after] == truth[after])


@pytest.mark.parametrize("hold", ["off", "after-first", "on"])
@pytest.mark.parametrize("seed", [7, 1])
def test_recovered_within_one_step(seed, hold):
    # less noise: the steps are clear once the misleading start is over;
    # a re-synchronisation held to the steps' shortest duration may still
    # catch the start of a step, so the hold does not slow the recovery
    net = alternating(_model_set(), ["L", "R"])
    x, truth = _take(seed, noise=0.3)
    dec = OnlineDecoder(net, durations={"L": (9, 20), "R": (9, 20)}, resync=3.0,
                        resync_hold=hold)
    models = _decided_models(dec, x)
    wrong = np.flatnonzero(models[MISLEAD:] != truth[MISLEAD:])
    assert wrong.size and wrong.max() < STEP          # misled, then right from step 2 on


def test_pushed_decisions_equal_the_batched_ones_with_recovery():
    net = alternating(_model_set(), ["L", "R"])
    x, _ = _take()
    dec = OnlineDecoder(net, durations={"L": (9, 20), "R": (9, 20)}, resync=3.0)
    fast = dec.viterbi_states(x)
    np.testing.assert_array_equal(fast, [dec.push(row).index for row in x])


def test_bad_recovery_options_are_errors():
    net = alternating(_model_set(), ["L", "R"])
    with pytest.raises(GaitkitError, match="1 <= min <= max"):
        OnlineDecoder(net, durations={"L": (5, 2)})
    with pytest.raises(GaitkitError, match="does not use"):
        OnlineDecoder(net, durations={"X": (1, 2)})
    with pytest.raises(GaitkitError, match="resync applies to the 'viterbi' strategy"):
        OnlineDecoder(net, strategy="filter", resync=1.0)
    with pytest.raises(GaitkitError, match="margin >= 0"):
        OnlineDecoder(net, resync=-1.0)



def _graded_model_set():
    """L's states at +1, +4, +7, R's at -1, -4, -7 (variance 0.05)."""
    hmms = {}
    for name, sign in (("L", 1.0), ("R", -1.0)):
        states = [State([Stream([Mixture(1.0, Gaussian.diagonal(
            np.array([sign * (1 + 3 * k)]), np.array([0.05])))])]) for k in range(3)]
        trans = np.zeros((5, 5))
        trans[0, 1] = 1.0
        for i in range(1, 4):
            trans[i, i], trans[i, i + 1] = 0.8, 0.2
        hmms[name] = HMM(name, states, trans)
    return ModelSet(Options(1, parm_kind="USER", cov_kind="DIAGC"), hmms)


def test_a_resync_forward_inside_a_step_keeps_its_count():
    # 5 frames at L's first state, one half-way to its second (the decision
    # stays: staying is likelier than moving on), then 30 at its last: the
    # decision path re-synchronises from L[2] to L[4] (no transition
    # between them) and must still end the step at its longest, 10 frames
    # from its start
    net = alternating(_graded_model_set(), ["L", "R"])
    x = np.r_[np.full(5, 1.0), 2.5, np.full(30, 7.0)][:, None]
    dec = OnlineDecoder(net, durations={"L": (2, 10), "R": (2, 10)}, resync=3.0)
    decided = dec.viterbi_states(x)
    assert [int(net.state_num[j]) for j in decided[:7]] == [2] * 6 + [4]
    assert dec.resyncs >= 1
    assert _steps(dec, decided)[0] == 10
    assert str(net.state_model[decided[10]]) == "R"


def _steps(decoder, decided):
    """Frames per decided step: a new step where the model changes or its
    state number goes back (as the decode summary cuts them)."""
    net = decoder.network
    runs, start = [], 0
    for t in range(1, len(decided) + 1):
        if t == len(decided) or net.state_model[decided[t]] != net.state_model[decided[start]] \
                or net.state_num[decided[t]] < net.state_num[decided[t - 1]]:
            runs.append(t - start)
            start = t
    return runs


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), d_max=st.integers(4, 12),
       resync=st.sampled_from([0.1, 0.5, 1.0, 3.0]))
def test_no_decided_step_is_longer_than_the_longest_allowed(seed, d_max, resync):
    # frames anywhere over both models' states: the best state jumps about,
    # and a re-synchronisation forward inside a step (skipping a state)
    # must not restart its count
    net = alternating(_graded_model_set(), ["L", "R"])
    x = np.random.default_rng(seed).uniform(-8.0, 8.0, size=(150, 1))
    dec = OnlineDecoder(net, durations={"L": (3, d_max), "R": (3, d_max)}, resync=resync)
    assert max(_steps(dec, dec.viterbi_states(x))) <= d_max


def test_a_resync_never_goes_back_inside_the_decided_step():
    # L's three states in turn, then frames at L's middle state again: the
    # best partial path is the one that stayed in L[3], but the decision
    # path may not go back inside its step -- in the alternating network
    # that would be an L step with no R step before it
    net = alternating(_graded_model_set(), ["L", "R"])
    x = np.r_[np.full(4, 1.0), np.full(4, 4.0), np.full(2, 7.0), np.full(10, 4.0)][:, None]
    dec = OnlineDecoder(net, durations={"L": (2, 30), "R": (2, 30)}, resync=3.0)
    decided = dec.viterbi_states(x)
    num = np.asarray(net.state_num)[decided]
    model = np.array([str(m) for m in net.state_model[decided]])
    assert list(num[:10]) == [2] * 4 + [3] * 4 + [4] * 2
    same = model[1:] == model[:-1]
    assert not np.any(same & (num[1:] < num[:-1]))
    # without the rule the decision goes back to L[3]
    dec._behind[:] = False
    again = dec.viterbi_states(x)
    assert np.any((np.asarray(net.state_num)[again][1:] < np.asarray(net.state_num)[again][:-1])
                  & (net.state_model[again][1:] == net.state_model[again][:-1]))
