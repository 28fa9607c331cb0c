"""The compiled partial-Viterbi recursion (gaitkit.decode._jit) gives the
decisions of the numpy loop and of frame-by-frame pushing: with and
without step-duration bounds and the re-synchronising decision path, on
a worked example (the misleading start of test_online_recovery) and on
random networks (hypothesis)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.decode import _jit
from gaitkit.decode.network import alternating, free_loop
from gaitkit.decode.online import OnlineDecoder
from gaitkit.errors import GaitkitError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream

needs_numba = pytest.mark.skipif(_jit.kernels() is None, reason="numba not installed")


def _model_set(rng, n_states=3, dim=2):
    hmms = {}
    for name, centre in (("L", 1.0), ("R", -1.0)):
        states = []
        for _ in range(n_states):
            mean = centre + rng.normal(scale=0.5, size=dim)
            var = rng.uniform(0.05, 2.0, size=dim)
            states.append(State([Stream([Mixture(1.0, Gaussian.diagonal(mean, var))])]))
        trans = np.zeros((n_states + 2, n_states + 2))
        trans[0, 1] = 1.0
        for i in range(1, n_states + 1):
            stay = rng.uniform(0.5, 0.95)
            trans[i, i], trans[i, i + 1] = stay, 1.0 - stay
        hmms[name] = HMM(name, states, trans)
    return ModelSet(Options(dim, parm_kind="USER", cov_kind="DIAGC"), hmms)


def _take(rng, n_frames, dim=2):
    steps = np.repeat(np.where(np.arange(n_frames // 10 + 1) % 2, -1.0, 1.0), 10)[:n_frames]
    return steps[:, None] + rng.normal(scale=0.8, size=(n_frames, dim))


def _numpy_states(decoder, x, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(_jit, "_KERNELS", [None])
        out = decoder.viterbi_states(x)
        return out, decoder.resyncs


OPTIONS = [{}, {"durations": {"L": (8, 14), "R": (8, 14)}},
           {"durations": {"L": (8, 14), "R": (8, 14)}, "resync": 0.5},
           {"resync": 0.2}, {"durations": {"L": (3, 30)}, "resync": 0.0},
           {"durations": {"L": (8, 14), "R": (8, 14)}, "resync": 0.5, "resync_hold": "on"},
           {"durations": {"L": (8, 14), "R": (8, 14)}, "resync": 0.5, "entry": "occupancy"},
           {"entry": "occupancy"},
           {"durations": {"L": (8, 14), "R": (8, 14)}, "resync": 0.5, "entry": "occupancy",
            "resync_hold": "after-first"},
           {"durations": {"L": (8, 14), "R": (8, 14)}, "resync": 0.5,
            "resync_hold": "after-first", "offset_prior": [3.0, np.inf], "offset_window": 20}]


@needs_numba
@pytest.mark.parametrize("network", ["alternating", "free-loop"])
@pytest.mark.parametrize("options", OPTIONS, ids=["plain", "bounds", "bounds+resync",
                                                  "resync", "one-bound+resync0",
                                                  "bounds+resync+hold",
                                                  "bounds+resync+occupancy", "occupancy",
                                                  "bounds+resync+occupancy+hold",
                                                  "bounds+resync+hold1+offset"])
def test_compiled_decisions_are_the_numpy_and_pushed_ones(network, options, monkeypatch):
    rng = np.random.default_rng(3)                       # seed 3, said so
    ms = _model_set(rng)
    net = alternating(ms, ["L", "R"]) if network == "alternating" else free_loop(ms, ["L", "R"])
    dec = OnlineDecoder(net, **options)
    x = _take(rng, 200)
    fast = dec.viterbi_states(x)
    resyncs = dec.resyncs
    slow, slow_resyncs = _numpy_states(dec, x, monkeypatch)
    np.testing.assert_array_equal(fast, slow)
    assert resyncs == slow_resyncs
    dec.reset()
    np.testing.assert_array_equal(fast, [dec.push(row).index for row in x])
    assert dec.resyncs == resyncs
    if "resync" in options and options.get("durations"):
        assert resyncs > 0                   # the example exercises the re-synchronisation


@needs_numba
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_states=st.integers(1, 4),
       n_frames=st.integers(1, 80), d_min=st.integers(1, 6), extra=st.integers(0, 10),
       resync=st.sampled_from([None, 0.0, 0.3, 2.0]),
       entry=st.sampled_from(["first", "occupancy"]),
       hold=st.sampled_from(["off", "after-first", "on"]))
def test_compiled_decisions_on_random_networks(seed, n_states, n_frames, d_min, extra, resync,
                                               entry, hold):
    rng = np.random.default_rng(seed)
    ms = _model_set(rng, n_states)
    net = alternating(ms, ["L", "R"])
    bounds = {"L": (d_min, d_min + extra), "R": (d_min, d_min + extra)}
    dec = OnlineDecoder(net, durations=bounds, resync=resync, entry=entry, resync_hold=hold)
    x = _take(rng, n_frames)
    fast = dec.viterbi_states(x)
    dec.reset()
    np.testing.assert_array_equal(fast, [dec.push(row).index for row in x])


@needs_numba
def test_compiled_recursion_names_the_frame_no_state_can_emit():
    rng = np.random.default_rng(5)
    dec = OnlineDecoder(alternating(_model_set(rng), ["L", "R"]))
    x = _take(rng, 20)
    x[7, 0] = np.inf
    with np.errstate(invalid="ignore"), \
            pytest.raises(GaitkitError, match="frame 7: no state of the network can emit it"):
        dec.viterbi_states(x)
