"""HInit on mixture states and HTK's linear clustering, on small worked examples.

The parity with HTK's own HInit is in ``test_hinit_mixture_parity.py``.
Random data use ``numpy.random.default_rng(SEED)``.
"""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.cli.main import cli
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.train.hinit import HInitOptions, hinit
from gaitkit.train.kmeans import flat_cluster
from gaitkit.train.mixture import floor_mixes, htk_log_likelihoods

SEED = 20261216
F32 = np.float32


# ------------------------------------------------------------ HTK's clustering

def test_two_groups_worked_example():
    """All six points start in one cluster (centre 5.1); its centre moves
    by +0.051 (cluster 1) and a copy by -0.051 (cluster 2); the three low
    points are nearer the lower copy."""
    x = np.array([[0.0], [0.1], [0.2], [10.0], [10.1], [10.2]])
    clusters = flat_cluster(x, 2)
    assert clusters.assignment.tolist() == [1, 1, 1, 0, 0, 0]
    assert clusters.sizes.tolist() == [3, 3]
    np.testing.assert_allclose(clusters.centres[:, 0], [10.1, 0.1], rtol=1e-6, atol=0)
    # ML variance about the float32 centre: (0.01 + 0 + 0.01) / 3
    np.testing.assert_allclose(clusters.covariances[:, 0], [0.02 / 3, 0.02 / 3], rtol=1e-5,
                               atol=0)


def test_one_cluster_is_the_mean_and_ml_covariance():
    rng = np.random.default_rng(SEED)
    x = rng.standard_normal((50, 3)).astype(F32).astype(np.float64)
    clusters = flat_cluster(x, 1, full=True)
    centre = np.add.accumulate(x.astype(F32), axis=0, dtype=F32)[-1] / F32(50)
    np.testing.assert_array_equal(clusters.centres[0], centre)
    z = x - centre
    np.testing.assert_allclose(clusters.covariances[0], z.T @ z / 50, rtol=1e-6, atol=0)


def test_too_few_frames_for_the_components():
    with pytest.raises(GaitkitError, match="HInit: L\\[2\\]: only 2 frames for 3 mixture "
                                           "components"):
        flat_cluster(np.zeros((2, 1)), 3, where="HInit: L[2]")


def test_clusters_below_three_frames_cannot_be_repaired():
    x = np.array([[0.0], [0.1], [5.0], [5.1], [5.2]])
    with pytest.raises(GaitkitError, match="cannot make 2 clusters of at least 3 frames "
                                           "from 5 frames"):
        flat_cluster(x, 2)


@settings(max_examples=40, deadline=None)
@given(n_items=st.integers(12, 80), n_clusters=st.integers(1, 4), dims=st.integers(1, 4),
       seed=st.integers(0, 2 ** 31 - 1))
def test_clusters_partition_the_frames_and_centres_are_their_means(n_items, n_clusters,
                                                                    dims, seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n_items, dims)) + rng.integers(0, 3, (n_items, 1)) * 4.0
    try:
        clusters = flat_cluster(x, n_clusters)
    except GaitkitError as exc:          # HTK's FlatCluster fails on such data too
        assert "cannot make" in str(exc)
        return
    assert clusters.sizes.sum() == n_items
    assert clusters.sizes.min() >= 3
    assert np.array_equal(np.bincount(clusters.assignment, minlength=n_clusters),
                          clusters.sizes)
    x32 = x.astype(F32)
    for c in range(n_clusters):
        members = x32[clusters.assignment == c]
        mean = np.add.accumulate(members, axis=0, dtype=F32)[-1] / F32(members.shape[0])
        np.testing.assert_array_equal(clusters.centres[c], mean)


# ------------------------------------------------------------ weights and scores

def test_weight_floor_worked_example():
    w = floor_mixes([0.6, 0.395, 0.005], 0.05)
    np.testing.assert_allclose(w, [0.6 * 0.95 / 0.995, 0.395 * 0.95 / 0.995, 0.05],
                               rtol=1e-6, atol=0)
    np.testing.assert_allclose(floor_mixes([0.25, 0.25], 0.0), [0.5, 0.5], rtol=0, atol=0)
    with pytest.raises(GaitkitError, match="HInit -w: the weight floor 0.6 times 2 components "
                                           "is more than 1"):
        floor_mixes([0.9, 0.05, 0.05], 0.6)


@pytest.mark.parametrize("full", [False, True])
def test_float32_scores_are_the_log_densities(full):
    rng = np.random.default_rng(SEED)
    a = rng.standard_normal((3, 3))
    cov = a @ a.T + 3.0 * np.eye(3)
    g = Gaussian.from_covariance([0.5, -1.0, 2.0], cov) if full \
        else Gaussian.diagonal([0.5, -1.0, 2.0], np.diag(cov))
    x = rng.standard_normal((40, 3))
    got = htk_log_likelihoods([g], x)[:, 0]
    np.testing.assert_allclose(got, g.log_likelihood(x.astype(F32)), rtol=1e-5, atol=1e-5)


# ------------------------------------------------------------ HInit

def _left_right(n_emitting):
    n = n_emitting + 2
    trans = np.zeros((n, n))
    trans[0, 1] = 1.0
    for i in range(1, n - 1):
        trans[i, i] = trans[i, i + 1] = 0.5
    return trans


def _model(n_mix, dims=2, n_emitting=1, full=False, trans=None):
    states = []
    for _ in range(n_emitting):
        make = (lambda: Gaussian.from_covariance(np.zeros(dims), np.eye(dims))) if full \
            else (lambda: Gaussian.diagonal(np.zeros(dims), np.ones(dims)))
        states.append(State([Stream([Mixture(1.0 / n_mix, make()) for _ in range(n_mix)])]))
    hmm = HMM("a", states, _left_right(n_emitting) if trans is None else trans)
    return ModelSet(Options(vec_size=dims, parm_kind="USER",
                            cov_kind="FULLC" if full else "DIAGC"), {"a": hmm})


def _two_styles(rng, n_seg=6, length=50, share=0.3):
    """Segments whose frames come from two clusters: `share` at (-2, 1), the
    rest at (2, -1); also the realised share."""
    out, left_frames = [], 0
    for _ in range(n_seg):
        left = rng.random(length) < share
        left_frames += int(left.sum())
        x = np.where(left[:, None], [-2.0, 1.0], [2.0, -1.0]) \
            + 0.3 * rng.standard_normal((length, 2))
        out.append(x.astype(F32).astype(np.float64))
    return out, left_frames / (n_seg * length)


def test_hinit_finds_the_two_styles_of_a_state():
    """The clusters are 13 standard deviations apart: every frame goes to
    its own style's component, so the weights are the realised shares."""
    rng = np.random.default_rng(SEED)
    segments, share = _two_styles(rng)
    ms = _model(2)
    result = hinit(ms, "a", segments, max_iter=5, epsilon=0.0)
    mixes = ms["a"].states[0].streams[0].mixtures
    means = np.array([m.gaussian.mean for m in mixes])
    order = np.argsort(means[:, 0])
    np.testing.assert_allclose(means[order], [[-2.0, 1.0], [2.0, -1.0]], rtol=0, atol=0.1)
    weights = np.array([m.weight for m in mixes])[order]
    np.testing.assert_allclose(weights, [share, 1.0 - share], rtol=1e-6, atol=0)
    assert result.updates == len(result.avg_log_probs) and not result.empty


def test_a_component_that_is_no_frames_best_keeps_its_gaussian():
    rng = np.random.default_rng(SEED)
    segments, _ = _two_styles(rng)
    ms = _model(3)
    mixes = ms["a"].states[0].streams[0].mixtures
    mixes[0].gaussian.mean = np.array([-2.0, 1.0])
    mixes[1].gaussian.mean = np.array([2.0, -1.0])
    far = mixes[2].gaussian
    far.mean = np.array([50.0, 50.0])
    for g in (m.gaussian for m in mixes):
        g.gconst = None
    result = hinit(ms, "a", segments, max_iter=2, epsilon=0.0, uniform=False)
    assert mixes[2].weight == 0.0
    np.testing.assert_array_equal(far.mean, [50.0, 50.0])
    np.testing.assert_array_equal(far.variance, [1.0, 1.0])
    assert result.empty == [(1, "a[2] mix 3"), (2, "a[2] mix 3")]
    # with -w 100 the weight is floored at 1e-3 and the others scaled
    hinit(ms, "a", segments, max_iter=1, epsilon=0.0, uniform=False, weight_floor=100.0)
    assert mixes[2].weight == pytest.approx(1e-3, rel=1e-6)
    assert sum(m.weight for m in mixes) == pytest.approx(1.0, abs=1e-6)


def test_weights_stay_without_w():
    rng = np.random.default_rng(SEED)
    ms = _model(2)
    hinit(ms, "a", _two_styles(rng)[0], max_iter=3, epsilon=0.0, flags=frozenset("mvt"))
    assert [m.weight for m in ms["a"].states[0].streams[0].mixtures] == [0.5, 0.5]


def test_a_state_no_frame_is_aligned_to_is_an_error():
    """State 2 can be skipped (entry to state 3) and is far from the data."""
    trans = np.array([[0.0, 0.5, 0.5, 0.0], [0.0, 0.5, 0.5, 0.0], [0.0, 0.0, 0.9, 0.1],
                      [0.0, 0.0, 0.0, 0.0]])
    ms = _model(2, n_emitting=2, trans=trans)
    for mix in ms["a"].states[0].streams[0].mixtures:
        mix.gaussian.mean = np.array([100.0, 100.0])
        mix.gaussian.gconst = None
    rng = np.random.default_rng(SEED)
    with pytest.raises(GaitkitError, match=r"HInit: a\[2\]: no frame was aligned to the "
                                           "state; its mixture weights cannot be updated"):
        hinit(ms, "a", _two_styles(rng)[0], max_iter=1, uniform=False)


def test_full_covariance_from_too_few_frames_is_an_error():
    """36 frames near -5 and 4 near +5 in 4 dims: the first cluster's (the one
    whose centre moved up) covariance comes from 4 frames."""
    rng = np.random.default_rng(SEED)
    segments = [-5.0 + 0.1 * rng.standard_normal((12, 4)) for _ in range(3)]
    segments[0] = np.concatenate([segments[0], 5.0 + 0.1 * rng.standard_normal((4, 4))])
    ms = _model(2, dims=4, full=True)
    with pytest.raises(GaitkitError, match=r"a\[2\] mix 1: 4 frames for a 4-dim full "
                                           "covariance, which is therefore singular"):
        hinit(ms, "a", segments, max_iter=1)


def test_mixed_covariance_kinds_in_a_state_are_refused():
    ms = _model(2)
    ms["a"].states[0].streams[0].mixtures[1].gaussian = \
        Gaussian.from_covariance(np.zeros(2), np.eye(2))
    with pytest.raises(GaitkitError, match=r"model 'a' state 2 mixes diagonal and "
                                           "full-covariance components"):
        hinit(ms, "a", [np.zeros((5, 2))] * 3)


def test_several_streams_are_refused():
    ms = _model(2)
    state = ms["a"].states[0]
    state.streams.append(Stream([Mixture(1.0, Gaussian.diagonal([0.0], [1.0]))]))
    with pytest.raises(GaitkitError, match="model 'a' state 2 has 2 streams; gaitkit's HInit "
                                           "trains one stream"):
        hinit(ms, "a", [np.zeros((5, 2))] * 3)


def test_weight_floor_switch():
    assert HInitOptions.from_argv(["-w", "20", "proto"]).weight_floor == 20.0
    with pytest.raises(UsageError, match="-w -1 is below its minimum 0"):
        HInitOptions.from_argv(["-w", "-1", "proto"])
    result = CliRunner().invoke(cli, ["hinit", "--help"])
    assert result.exit_code == 0
    assert "-w f mixture weight floor (f times MINMIX, 1e-5" in " ".join(result.output.split())
