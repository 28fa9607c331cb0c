"""The state-agreement bounds of tools/bench_online.py (c): the states
inside the steps of a reference path, by the observation and by the
expected durations alone (worked examples on two 3-state step models)."""
import sys
from pathlib import Path

import numpy as np

from gaitkit.decode.network import alternating
from gaitkit.decode.viterbi import StateScorer

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from bench_online import forced_within_steps, proportional_within_steps  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_online_recovery import _graded_model_set  # noqa: E402


def _net_and_ref():
    net = alternating(_graded_model_set(), ["L", "R"])
    inst, num = net.state_model_inst, np.asarray(net.state_num)
    col = {(int(i), int(n)): j for j, (i, n) in enumerate(zip(inst, num))}
    # an L step of 9 frames (3 per state), then an R step of 6 (2 per state)
    ref = np.array([col[(0, 2)]] * 3 + [col[(0, 3)]] * 3 + [col[(0, 4)]] * 3
                   + [col[(1, 2)]] * 2 + [col[(1, 3)]] * 2 + [col[(1, 4)]] * 2)
    return net, ref


def _log_b(net, x):
    scorer = StateScorer(net.pdfs, net.model_set.options.stream_widths)
    return scorer.log_output(np.asarray(x, dtype=np.float64)[:, None])[:, net.state_pdf]


def test_states_timed_by_expected_durations():
    # every state's a_ii is 0.8: equal expected durations, equal shares
    net, ref = _net_and_ref()
    np.testing.assert_array_equal(proportional_within_steps(net, ref), ref)


def test_states_aligned_inside_the_reference_steps():
    net, ref = _net_and_ref()
    # L's frames at its states' means 1, 4, 7 but shifted by one frame (the
    # second state starts a frame late); R's at -1, -4, -7 as the reference
    x = [1, 1, 1, 1, 4, 4, 7, 7, 7, -1, -1, -4, -4, -7, -7]
    forced = forced_within_steps(net, _log_b(net, x), ref)
    num = np.asarray(net.state_num)[forced]
    assert list(num[:9]) == [2, 2, 2, 2, 3, 3, 4, 4, 4]
    np.testing.assert_array_equal(forced[9:], ref[9:])
    # the model sequence and the step boundaries are the reference's
    np.testing.assert_array_equal(net.state_model_inst[forced], net.state_model_inst[ref])
