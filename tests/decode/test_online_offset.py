"""The decoder's scoring with the uncertainty of a causal calibration
offset (``offset_prior``): the widening schedule, the widened scorer, and
a worked example where the statics of the first frame mislead and their
widening lets the difference dimension decide."""
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from gaitkit.decode.network import alternating
from gaitkit.decode.online import OnlineDecoder
from gaitkit.errors import GaitkitError, GaitkitWarning
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.realtime.reconstructor import Reconstructor, load_model_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipe"))
from tiny_recipe import tiny_recipe_fixture  # noqa: E402


def _model_set(full=False):
    """L: static +1, difference +0.5; R: static -1, difference -0.5; three
    states each, variances 0.05 (full: with a covariance of 0.01 between
    the two dims), self-loops 0.8."""
    hmms = {}
    for name, sign in (("L", 1.0), ("R", -1.0)):
        mean = np.array([sign, 0.5 * sign])

        def gaussian():
            if full:
                return Gaussian.from_covariance(mean, np.array([[0.05, 0.01], [0.01, 0.05]]))
            return Gaussian.diagonal(mean, np.array([0.05, 0.05]))
        states = [State([Stream([Mixture(1.0, gaussian())])]) for _ in range(3)]
        trans = np.zeros((5, 5))
        trans[0, 1] = 1.0
        for i in range(1, 4):
            trans[i, i], trans[i, i + 1] = 0.8, 0.2
        hmms[name] = HMM(name, states, trans)
    return ModelSet(Options(2, parm_kind="USER", cov_kind="FULLC" if full else "DIAGC"), hmms)


def test_the_widening_schedule():
    dec = OnlineDecoder(alternating(_model_set(), ["L", "R"]), offset_prior=[4.0, np.inf],
                        offset_window=10)
    # the static's variance under the models: states at +-1 (variance
    # 0.05), equally often: 0.05 + 1; of it G / (n0 + 1) varies across takes
    g = 1.05
    n = np.minimum(np.arange(1, 11), 10)
    np.testing.assert_allclose(dec._offset_var[:, 0], g * 4.0 / (5.0 * (n + 4.0)), rtol=1e-12)
    np.testing.assert_array_equal(dec._offset_var[:, 1], 0.0)       # no offset there
    none = OnlineDecoder(alternating(_model_set(), ["L", "R"]), offset_prior=[0.0, np.inf])
    np.testing.assert_array_equal(none._offset_var, 0.0)            # the offset is known


@pytest.mark.parametrize("full", [False, True], ids=["diag", "full"])
def test_widened_by_nothing_is_the_plain_score(full):
    dec = OnlineDecoder(alternating(_model_set(full), ["L", "R"]))
    x = np.random.default_rng(2).normal(size=(7, 2))                # seed 2
    sc = dec._scorer
    # (the plain score's GCONST is HTK's, computed in single precision)
    np.testing.assert_allclose(sc.many_with(x, sc.widened(np.zeros(2))), sc.many(x),
                               rtol=0, atol=1e-6)
    # widened: each Gaussian's covariance plus the extra variance
    wide = sc.many_with(x, sc.widened(np.array([0.3, 0.0])))
    cov = sc.covariances()[0] + (np.diag([0.3, 0.0]) if full else np.array([0.3, 0.0]))
    cov = cov if full else np.diag(cov)
    d = x - sc.means[0]
    want = -0.5 * (np.einsum("tn,nm,tm->t", d, np.linalg.inv(cov), d)
                   + np.log(np.linalg.det(2 * np.pi * cov)))
    np.testing.assert_allclose(wide[:, dec.network.state_pdf[0]], want, rtol=1e-10)


@pytest.mark.parametrize("full", [False, True], ids=["diag", "full"])
def test_one_widened_frame_scores_as_the_widened_factors(full):
    """The per-frame path of the first frames (a Cholesky factor and one
    triangular solve per component) gives what the inverse factors give."""
    dec = OnlineDecoder(alternating(_model_set(full), ["L", "R"]))
    sc = dec._scorer
    rng = np.random.default_rng(3)                                  # seed 3
    for _ in range(5):
        x, extra = rng.normal(size=2), rng.uniform(0.0, 0.5, size=2)
        np.testing.assert_allclose(sc.one_widened(x, extra),
                                   sc.many_with(x[None], sc.widened(extra))[0],
                                   rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("full", [False, True], ids=["diag", "full"])
def test_a_misleading_static_weighs_less_while_the_offset_is_unknown(full):
    # frame 0: the static -0.3 is nearer R's -1 than L's +1, the
    # difference +0.5 is L's.  Plain scoring: the static wins (R); with
    # the offset's uncertainty (n0 = 1: variance G / 4 added at frame 0)
    # the difference decides (L)
    net = alternating(_model_set(full), ["L", "R"])
    x = np.array([[-0.3, 0.5]])
    plain = OnlineDecoder(net).viterbi_states(x)
    widened = OnlineDecoder(net, offset_prior=[1.0, np.inf]).viterbi_states(x)
    assert str(net.state_model[plain[0]]) == "R"
    assert str(net.state_model[widened[0]]) == "L"


def test_pushed_and_batched_widened_decisions_are_equal():
    net = alternating(_model_set(True), ["L", "R"])
    rng = np.random.default_rng(4)                                  # seed 4
    steps = np.repeat(np.where(np.arange(8) % 2, -1.0, 1.0), 12)
    x = np.c_[steps, 0.5 * steps] + rng.normal(scale=0.6, size=(96, 2))
    dec = OnlineDecoder(net, durations={"L": (6, 20), "R": (6, 20)}, resync=0.5,
                        offset_prior=[2.0, np.inf], offset_window=30)
    batched = dec.viterbi_states(x)
    pushed = [dec.push(row) for row in x]
    assert [d.frame for d in pushed] == list(range(96))             # no delay
    np.testing.assert_array_equal(batched, [d.index for d in pushed])
    dec.reset()
    many = dec.push_many(x[:40]) + dec.push_many(x[40:])
    np.testing.assert_array_equal(batched, [d.index for d in many])


def test_bad_offset_options_are_errors():
    net = alternating(_model_set(), ["L", "R"])
    with pytest.raises(GaitkitError, match="offset_prior must be 2 frame counts >= 0"):
        OnlineDecoder(net, offset_prior=[1.0])
    with pytest.raises(GaitkitError, match="offset_prior must be 2 frame counts >= 0"):
        OnlineDecoder(net, offset_prior=[-1.0, 1.0])
    with pytest.raises(GaitkitError, match="offset_window must be at least 1 frame"):
        OnlineDecoder(net, offset_prior=[1.0, 1.0], offset_window=0)


# ------------------------------------------------------- the reconstructor
def test_the_reconstructor_widens_its_phase_input_only(tmp_path_factory):
    # the tiny synthetic recipe of tests/recipe: the decoder's statics get
    # the calibration's prior, its differences none; phase-raw (no
    # calibration) and offset_variance off score as before
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        tiny = tiny_recipe_fixture(tmp_path_factory)
    model_set, manifest, stats = load_model_dir(tiny.models)
    rec = Reconstructor(model_set, manifest, train_mean=stats.mean)
    n = manifest.input_static.size
    var = rec.decoder._offset_var
    assert var.shape == (int(round(2.0 * manifest.frame_rate)), 2 * n)
    assert np.all(var[:, :n] > 0) and np.all(var[:, n:] == 0)
    assert np.all(np.diff(var[:, :n], axis=0) < 0)          # the offset becomes known
    for options in ({"offset_variance": False}, {"decoder_input": "phase-raw"}):
        assert Reconstructor(model_set, manifest, train_mean=stats.mean,
                             **options).decoder._offset_var is None
