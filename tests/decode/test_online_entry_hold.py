"""The decoder's entry anywhere in a step (``entry="occupancy"``) and the
re-synchronisation held to the step's shortest duration (``resync_hold``).

Worked examples on the graded step models of test_online_recovery (L's
states at +1, +4, +7, R's at -1, -4, -7, variance 0.05, self-loops 0.8:
every state expects 5 frames), and hypothesis properties: one decision
per frame and at that frame, decided steps that alternate L R L ..., no
step longer than its longest, and with ``resync_hold`` no step shorter
than its shortest followed by the middle of another step.
"""
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.decode.network import alternating
from gaitkit.decode.online import OnlineDecoder
from gaitkit.errors import GaitkitError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_online_recovery import _graded_model_set, _steps  # noqa: E402


def _net():
    return alternating(_graded_model_set(), ["L", "R"])


def _names(net, decided):
    return [f"{net.state_model[j]}{net.state_num[j]}" for j in decided]


# ------------------------------------------------------------------ entry
def test_occupancy_entry_shares_and_counts():
    dec = OnlineDecoder(_net(), durations={"L": (2, 30), "R": (2, 30)}, entry="occupancy")
    # six states of 5 expected frames each: a share of 1/6 each
    np.testing.assert_allclose(np.exp(dec._log_init), np.full(6, 1 / 6), rtol=1e-12)
    # the frames the model expects before each state: 0, 5, 10
    num = np.asarray(dec.network.state_num)
    np.testing.assert_array_equal(dec._dur0, 1 + 5 * (num - 2))
    # the forward filter starts from the same shares
    np.testing.assert_allclose(dec._init_sum / dec._init_sum.sum(), np.full(6, 1 / 6),
                               rtol=1e-12)


def test_a_take_that_starts_inside_a_step():
    # the take opens on L's last state (3 frames at +7), then an R step of
    # 15 frames (5 per state) and L again: entered at its first state, the
    # decoder must call the opening L[2] and, the step being 1 frame old,
    # may only leave it by a re-synchronisation; entered by occupancy it
    # calls it L[4] and, L[4]'s entry counting the 10 frames L expects
    # before it, moves on to R by a transition of the network
    net = _net()
    x = np.r_[np.full(3, 7.0), np.full(5, -1.0), np.full(5, -4.0), np.full(5, -7.0),
              np.full(5, 1.0)][:, None]
    bounds = {"L": (8, 30), "R": (8, 30)}
    first = OnlineDecoder(net, durations=bounds, resync=3.0)
    anywhere = OnlineDecoder(net, durations=bounds, resync=3.0, entry="occupancy")
    by_first, by_occupancy = first.viterbi_states(x), anywhere.viterbi_states(x)
    assert _names(net, by_first)[0] == "L2"
    assert _names(net, by_occupancy)[:3] == ["L4"] * 3
    assert _names(net, by_occupancy)[3:18] == ["R2"] * 5 + ["R3"] * 5 + ["R4"] * 5
    assert anywhere.resyncs == 0 and first.resyncs >= 1


def test_unknown_entry_is_an_error():
    with pytest.raises(GaitkitError, match="unknown decoder entry 'middle'"):
        OnlineDecoder(_net(), entry="middle")


# ------------------------------------------------------------------- hold
def _glitch_take():
    """An L step (4 frames a state), 3 frames of R's first state, 3 frames
    that look like L's last state again, then the rest of the R step and
    an L step: (frames (T, 1))."""
    return np.r_[np.full(4, 1.0), np.full(4, 4.0), np.full(4, 7.0), np.full(3, -1.0),
                 np.full(3, 7.0), np.full(4, -4.0), np.full(4, -7.0),
                 np.full(4, 1.0), np.full(4, 4.0)][:, None]


def test_without_hold_a_glitch_inserts_a_step_pair():
    net = _net()
    dec = OnlineDecoder(net, durations={"L": (6, 30), "R": (6, 30)}, resync=0.5)
    steps = _steps(dec, dec.viterbi_states(_glitch_take()))
    # L; R for 4 frames, re-synchronised back to L[4] one frame into the
    # glitch; 2 frames of L; re-synchronised to R again: two inserted
    # steps, both shorter than the shortest (6)
    assert steps == [12, 4, 2, 8, 8]
    assert dec.resyncs == 2


def test_hold_keeps_the_step_through_the_glitch():
    net = _net()
    dec = OnlineDecoder(net, durations={"L": (6, 30), "R": (6, 30)}, resync=0.5,
                        resync_hold="on")
    decided = dec.viterbi_states(_glitch_take())
    steps = _steps(dec, decided)
    assert steps == [12, 14, 8]                          # L, R, L: nothing inserted
    assert dec.resyncs == 0
    models = [str(net.state_model[j]) for j in decided]
    assert models[12:26] == ["R"] * 14


# ------------------------------------------------------------- properties
def _alternates(net, decided):
    runs, start = [], 0
    for t in range(1, len(decided) + 1):
        if t == len(decided) or net.state_model[decided[t]] != net.state_model[decided[start]] \
                or net.state_num[decided[t]] < net.state_num[decided[t - 1]]:
            runs.append(str(net.state_model[decided[start]]))
            start = t
    return all(a != b for a, b in zip(runs[:-1], runs[1:]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 16), d_min=st.integers(1, 6), extra=st.integers(0, 8),
       resync=st.sampled_from([0.1, 0.5, 3.0]), entry=st.sampled_from(["first", "occupancy"]),
       hold=st.sampled_from(["off", "after-first", "on"]))
def test_decisions_stay_a_path_of_the_network(seed, d_min, extra, resync, entry, hold):
    # random frames over both models' states (seeded by hypothesis' seed):
    # the best state jumps about, so re-synchronisations are frequent
    net = _net()
    x = np.random.default_rng(seed).uniform(-8.0, 8.0, size=(120, 1))
    d_max = d_min + extra
    bounds = {"L": (d_min, d_max), "R": (d_min, d_max)}
    dec = OnlineDecoder(net, durations=bounds, resync=resync, entry=entry, resync_hold=hold)
    decided = dec.viterbi_states(x)
    pushed = [dec.push(row) for row in x]
    # one decision per frame, made at that frame, the batched one
    assert [d.frame for d in pushed] == list(range(len(x)))
    np.testing.assert_array_equal(decided, [d.index for d in pushed])
    assert _alternates(net, decided)
    steps = _steps(dec, decided)
    # the first step of an entry by occupancy counts the frames before
    # its state, so only its remainder is decided
    assert max(steps) <= d_max
    if hold != "off":
        # a step shorter than its shortest is followed by a step from its
        # first state (the next step started), never by the middle of one
        starts = np.cumsum([0] + steps[:-1])
        first = 1 if entry == "occupancy" or hold == "after-first" else 0
        for k in range(first, len(steps) - 1):
            if steps[k] < d_min:
                assert net.state_num[decided[starts[k + 1]]] == 2
