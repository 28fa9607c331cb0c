"""The mixture-of-regressions mapping (GMR inside each HMM state): a worked
example, the single-Gaussian path unchanged, property tests."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gaitkit.errors import GaitkitError
from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.synth.mapping import StateMapping
from gaitkit.synth.mixmap import MixtureMapping, mapping_of_model_set, state_components

SEED = 1701


def random_gaussian(rng, n, full=True):
    mean = rng.normal(size=n)
    if not full:
        return Gaussian.diagonal(mean, rng.uniform(0.3, 2.0, size=n))
    a = rng.normal(size=(n, n))
    return Gaussian.from_covariance(mean, a @ a.T + 0.3 * np.eye(n))


def model_set_of(states_components, dim):
    """One model of the given states (lists of (weight, Gaussian))."""
    states = [State([Stream([Mixture(w, g) for w, g in comps])])
              for comps in states_components]
    n = len(states) + 2
    trans = np.zeros((n, n))
    trans[0, 1] = 1.0
    for i in range(1, n - 1):
        trans[i, i], trans[i, i + 1] = 0.6, 0.4
    return ModelSet(Options(dim, cov_kind="FULLC"), {"L": HMM("L", states, trans)})


# ------------------------------------------------------------------ worked example
#: two components over [x, y], 1 + 1 dimensions
C1 = (0.25, Gaussian.from_covariance([0.0, 0.0], [[1.0, 0.5], [0.5, 1.0]]))
C2 = (0.75, Gaussian.from_covariance([2.0, 1.0], [[4.0, 0.0], [0.0, 1.0]]))


def test_worked_example_two_components():
    """x = 1: N(1; 0, 1) = e^-1/2 / sqrt(2 pi), N(1; 2, 4) = e^-1/8 / (2 sqrt(2 pi)),
    so g1 / g2 = (0.25 e^-1/2) / (0.375 e^-1/8) = 1 / (1.5 e^(3/8)).
    Conditionals: component 1 has A = 0.5, mean 0.5, variance 1 - 0.25 = 0.75;
    component 2 has A = 0, mean 1, variance 1."""
    g1 = 1.0 / (1.0 + 1.5 * np.exp(0.375))
    g2 = 1.0 - g1
    mm = MixtureMapping([[C1, C2]], [0], [1])
    x = np.array([1.0])
    np.testing.assert_allclose(mm.posteriors(0, x), [g1, g2], rtol=1e-12)
    mean = g1 * 0.5 + g2 * 1.0
    var = g1 * (0.75 + (0.5 - mean) ** 2) + g2 * (1.0 + (1.0 - mean) ** 2)
    m, cov = mm.conditional_moments(0, x)
    np.testing.assert_allclose(m, [mean], rtol=1e-12)
    np.testing.assert_allclose(cov, [[var]], rtol=1e-12)
    got_mean, got_prec = mm.map(0, x)
    np.testing.assert_allclose(got_mean, [mean], rtol=1e-12)
    np.testing.assert_allclose(got_prec, [1.0 / var], rtol=1e-12)
    wm, prec = mm.map_weighted(0, x)
    np.testing.assert_allclose(wm, [mean / var], rtol=1e-12)
    np.testing.assert_allclose(prec, [1.0 / var], rtol=1e-12)
    # the full engine gets the inverse of the same 1 x 1 covariance
    full = MixtureMapping([[C1, C2]], [0], [1], covariance="full")
    np.testing.assert_allclose(full.map_weighted(0, x)[1], [[1.0 / var]], rtol=1e-12)
    # best: component 2 (g2 > g1), its own conditional
    assert g2 > g1
    best = MixtureMapping([[C1, C2]], [0], [1], feed="best")
    np.testing.assert_allclose(best.map(0, x)[0], [1.0], rtol=1e-12)
    np.testing.assert_allclose(best.map(0, x)[1], [1.0], rtol=1e-12)
    # at x = -1 component 1 wins (0.25 e^-1/2 > 0.375 e^-9/8): mean 0.5 x
    np.testing.assert_allclose(best.map(0, np.array([-1.0]))[0], [-0.5], rtol=1e-12)


def test_worked_example_shrinkage_applies_to_each_component():
    """Shrinkage 1 doubles S_xx in the regression: component 1's A = 0.5 / 2,
    mean at x = 1 is 0.25 and variance 1 - 0.25 * 0.5 = 0.875; the posterior
    keeps the exact marginal."""
    g1 = 1.0 / (1.0 + 1.5 * np.exp(0.375))
    g2 = 1.0 - g1
    mm = MixtureMapping([[C1, C2]], [0], [1], shrinkage=1.0)
    x = np.array([1.0])
    np.testing.assert_allclose(mm.posteriors(0, x), [g1, g2], rtol=1e-12)
    mean = g1 * 0.25 + g2 * 1.0
    var = g1 * (0.875 + (0.25 - mean) ** 2) + g2 * (1.0 + (1.0 - mean) ** 2)
    np.testing.assert_allclose(mm.map(0, x)[0], [mean], rtol=1e-12)
    np.testing.assert_allclose(mm.map(0, x)[1], [1.0 / var], rtol=1e-12)


def test_without_input_the_posteriors_are_the_weights():
    """condition=False (the "no mapping" baseline): the mixture's moments of y."""
    mm = MixtureMapping([[C1, C2]], [0], [1], condition=False)
    np.testing.assert_allclose(mm.posteriors(0, np.array([5.0])), [0.25, 0.75], rtol=1e-12)
    mean = 0.25 * 0.0 + 0.75 * 1.0
    var = 0.25 * (1.0 + mean ** 2) + 0.75 * (1.0 + (1.0 - mean) ** 2)
    np.testing.assert_allclose(mm.map(0, np.array([5.0])), [[mean], [1.0 / var]], rtol=1e-12)
    none = MixtureMapping([[C1, C2]], [], [1])
    np.testing.assert_allclose(none.map(0, np.zeros(0))[0], [mean], rtol=1e-12)


# ------------------------------------------------------------------ K = 1: today's mapping
@pytest.mark.parametrize("covariance", ["diag", "full"])
@pytest.mark.parametrize("shrinkage", [0.0, 0.5])
def test_single_gaussian_states_map_exactly_as_today(covariance, shrinkage):
    rng = np.random.default_rng(SEED)          # seed 1701
    gs = [random_gaussian(rng, 6) for _ in range(4)]
    ms = model_set_of([[(1.0, g)] for g in gs], 6)
    x_dims, y_dims = [0, 2], [1, 3, 4, 5]
    today = StateMapping.from_model_set(ms, x_dims, y_dims, covariance=covariance,
                                        shrinkage=shrinkage)
    for feed in ("moment", "best", "heaviest"):
        got = mapping_of_model_set(ms, x_dims, y_dims, feed=feed, covariance=covariance,
                                   shrinkage=shrinkage)
        assert type(got) is StateMapping
        for name in ("offsets", "regressions", "precisions", "weighted_offsets",
                     "weighted_regressions"):
            np.testing.assert_array_equal(getattr(got, name), getattr(today, name))
        assert got.labels == today.labels
    x = rng.normal(size=(10, 2))
    states = rng.integers(0, 4, size=10)
    for feed in ("moment", "best"):
        mm = MixtureMapping.from_model_set(ms, x_dims, y_dims, feed=feed,
                                           covariance=covariance, shrinkage=shrinkage)
        for s, xt in zip(states, x):
            wm, prec = mm.map_weighted(s, xt)
            ref_wm, ref_prec = today.map_weighted(s, xt)
            np.testing.assert_array_equal(wm, ref_wm)
            np.testing.assert_array_equal(prec, ref_prec)
        wm, prec = mm.map_sequence_weighted(states, x)
        np.testing.assert_allclose(wm, [today.map_weighted(s, xt)[0]
                                        for s, xt in zip(states, x)], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(prec, today.precisions[states])


def test_heaviest_feed_is_hmgens_reduction():
    rng = np.random.default_rng(SEED)
    a, b = random_gaussian(rng, 3), random_gaussian(rng, 3)
    ms = model_set_of([[(0.3, a), (0.7, b)]], 3)
    got = mapping_of_model_set(ms, [0], [1, 2], feed="heaviest")
    ref = StateMapping([b], [0], [1, 2])
    assert type(got) is StateMapping
    np.testing.assert_array_equal(got.weighted_offsets, ref.weighted_offsets)
    assert isinstance(mapping_of_model_set(ms, [0], [1, 2]), MixtureMapping)


# ------------------------------------------------------------------ properties
def random_mixture(seed, n_mix, nx, ny, full):
    rng = np.random.default_rng(seed)
    w = rng.dirichlet(np.full(n_mix, 1.5))
    comps = [(float(w[k]), random_gaussian(rng, nx + ny, full)) for k in range(n_mix)]
    x = rng.normal(scale=1.5, size=(6, nx))
    return comps, x


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_mix=st.integers(1, 5), nx=st.integers(1, 4),
       ny=st.integers(1, 4), full=st.booleans(), shrinkage=st.sampled_from([0.0, 0.3]))
def test_posteriors_sum_to_one_and_moment_covariance_is_psd(seed, n_mix, nx, ny, full,
                                                            shrinkage):
    comps, x = random_mixture(seed, n_mix, nx, ny, full)
    x_dims, y_dims = np.arange(nx), np.arange(nx, nx + ny)
    mm = MixtureMapping([comps], x_dims, y_dims, shrinkage=shrinkage)
    g = mm.posteriors(0, x)
    assert g.shape == (6, n_mix)
    assert np.all(g >= 0.0)
    np.testing.assert_allclose(g.sum(axis=1), 1.0, rtol=1e-12)
    for xt in x:
        _, cov = mm.conditional_moments(0, xt)
        np.testing.assert_allclose(cov, cov.T, rtol=0, atol=0)
        lam = np.linalg.eigvalsh(cov)
        assert lam.min() >= -1e-10 * max(1.0, lam.max())
        # the mixture's covariance is at least the posterior-weighted conditional ones
        within = sum(gk * mm.components.covariances[k] for k, gk in
                     enumerate(mm.posteriors(0, xt)))
        assert np.linalg.eigvalsh(cov - within).min() >= -1e-9 * max(1.0, lam.max())


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_mix=st.integers(2, 5), nx=st.integers(1, 3),
       ny=st.integers(1, 3), covariance=st.sampled_from(["diag", "full"]),
       feed=st.sampled_from(["moment", "best"]), data=st.data())
def test_the_mapping_does_not_depend_on_the_order_of_the_components(seed, n_mix, nx, ny,
                                                                    covariance, feed, data):
    comps, x = random_mixture(seed, n_mix, nx, ny, True)
    perm = data.draw(st.permutations(list(range(n_mix))))
    x_dims, y_dims = np.arange(nx), np.arange(nx, nx + ny)
    a = MixtureMapping([comps], x_dims, y_dims, feed=feed, covariance=covariance)
    b = MixtureMapping([[comps[k] for k in perm]], x_dims, y_dims, feed=feed,
                       covariance=covariance)
    np.testing.assert_allclose(b.posteriors(0, x), a.posteriors(0, x)[:, perm],
                               rtol=1e-10, atol=1e-14)
    for xt in x:
        for u, v in zip(a.map_weighted(0, xt), b.map_weighted(0, xt)):
            np.testing.assert_allclose(u, v, rtol=1e-9, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), covariance=st.sampled_from(["diag", "full"]),
       diag_precision=st.sampled_from(["variance", "precision"]),
       feed=st.sampled_from(["moment", "best"]))
def test_sequence_and_soft_mapping_agree_with_the_per_frame_one(seed, covariance,
                                                                diag_precision, feed):
    rng = np.random.default_rng(seed)
    states = [[(0.4, random_gaussian(rng, 5)), (0.6, random_gaussian(rng, 5))],
              [(1.0, random_gaussian(rng, 5))],
              [(0.2, random_gaussian(rng, 5)), (0.5, random_gaussian(rng, 5)),
               (0.3, random_gaussian(rng, 5))]]
    mm = MixtureMapping(states, [0, 1], [2, 3, 4], feed=feed, covariance=covariance,
                        diag_precision=diag_precision)
    x = rng.normal(size=(12, 2))
    s = rng.integers(0, 3, size=12)
    wm, prec = mm.map_sequence_weighted(s, x)
    for t in range(12):
        w1, p1 = mm.map_weighted(s[t], x[t])
        np.testing.assert_allclose(wm[t], w1, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(prec[t], p1, rtol=1e-10, atol=1e-12)
    means, _ = mm.map_sequence(s, x)
    for t in range(12):
        np.testing.assert_allclose(means[t], mm.map(s[t], x[t])[0], rtol=1e-9, atol=1e-12)
    if feed == "moment" and covariance == "full":
        m, cov = mm.conditional_moments(s[0], x[0])
        np.testing.assert_allclose(np.linalg.inv(cov), prec[0], rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(m, means[0], rtol=1e-9, atol=1e-12)
    weights = rng.dirichlet(np.ones(3))
    w_soft, p_soft = mm.map_soft_weighted(weights, x[0])
    parts = [mm.map_weighted(k, x[0]) for k in range(3)]
    np.testing.assert_allclose(w_soft, sum(w * p[0] for w, p in zip(weights, parts)),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(p_soft, sum(w * p[1] for w, p in zip(weights, parts)),
                               rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------------ errors
def test_mixture_mapping_errors():
    with pytest.raises(GaitkitError, match="feed must be"):
        MixtureMapping([[C1]], [0], [1], feed="heaviest")
    with pytest.raises(GaitkitError, match="at least one state"):
        MixtureMapping([], [0], [1])
    with pytest.raises(GaitkitError, match="state 1 has no component"):
        MixtureMapping([[C1], []], [0], [1])
    with pytest.raises(GaitkitError, match="weight 0.0 is not positive"):
        MixtureMapping([[(0.0, C1[1]), C2]], [0], [1])
    with pytest.raises(GaitkitError, match="input has 2 values, the mapping observes 1"):
        MixtureMapping([[C1, C2]], [0], [1]).map(0, np.zeros(2))
    with pytest.raises(GaitkitError, match="no state 'X'"):
        MixtureMapping([[C1, C2]], [0], [1]).index("X")
    with pytest.raises(GaitkitError, match="3 states for input of shape"):
        MixtureMapping([[C1, C2]], [0], [1]).map_sequence_weighted([0, 0, 0], np.zeros((2, 1)))
    ms = model_set_of([[C1, C2]], 2)
    with pytest.raises(GaitkitError, match="unknown mixture feed 'mean'"):
        mapping_of_model_set(ms, [0], [1], feed="mean")


def test_state_components_of_streams():
    g = Gaussian.diagonal([0.0, 1.0], [1.0, 2.0])
    two = State([Stream([Mixture(1.0, g)]), Stream([Mixture(1.0, g)])])
    (w, joined), = state_components(two)
    assert w == 1.0 and joined.dim == 4
    mixed = State([Stream([Mixture(0.5, g), Mixture(0.5, g)]), Stream([Mixture(1.0, g)])])
    with pytest.raises(GaitkitError, match="a state of 2 streams has mixtures"):
        state_components(mixed)
    defunct = State([Stream([Mixture(0.0, g), Mixture(1.0, g)])])
    assert len(state_components(defunct)) == 1


def test_mixture_mapping_shrinks_towards_zero_only_and_scales_each_component():
    ms = model_set_of([[C1, C2]], 2)
    with pytest.raises(GaitkitError, match="shrinks towards zero only"):
        mapping_of_model_set(ms, [0], [1], shrinkage=1.0, shrink_to="model")
    with pytest.raises(GaitkitError, match="ridge conditional covariance only"):
        mapping_of_model_set(ms, [0], [1], conditional_covariance="residual")
    plain = mapping_of_model_set(ms, [0], [1])
    scaled = mapping_of_model_set(ms, [0], [1], variance_scale=[3.0])
    # the components' conditional variances: 1 - 0.25 and 1, times 3
    np.testing.assert_allclose(scaled.components.covariances[:, 0, 0], [2.25, 3.0], rtol=1e-12)
    np.testing.assert_allclose(scaled.components.regressions, plain.components.regressions,
                               rtol=1e-12)
