"""Gaussian maths against scipy's reference densities (seeded)."""
import numpy as np
import pytest
from scipy.stats import multivariate_normal

from gaitkit.hmm import Gaussian, GaussianBank, conditional, marginal

SEED = 20261213


@pytest.fixture
def joint():
    rng = np.random.default_rng(SEED)
    a = rng.normal(size=(5, 5))
    cov = a @ a.T + 0.5 * np.eye(5)
    mean = rng.normal(size=5)
    return mean, cov, rng.normal(size=(7, 5))


def test_full_log_likelihood_matches_scipy(joint):
    mean, cov, x = joint
    g = Gaussian.from_covariance(mean, cov)
    np.testing.assert_allclose(g.log_likelihood(x), multivariate_normal(mean, cov).logpdf(x),
                               rtol=1e-10)


def test_bank_scores_all_states_at_once(joint):
    mean, cov, x = joint
    gs = [Gaussian.from_covariance(mean + k, cov * (k + 1)) for k in range(3)]
    ll = GaussianBank(gs).log_likelihoods(x)
    for k in range(3):
        ref = multivariate_normal(mean + k, cov * (k + 1)).logpdf(x)
        np.testing.assert_allclose(ll[:, k], ref, rtol=1e-10)


def test_diag_bank_matches_scipy(joint):
    mean, cov, x = joint
    var = np.diag(cov)
    ll = GaussianBank([Gaussian.diagonal(mean, var)]).log_likelihoods(x)[:, 0]
    # GCONST of a diagonal Gaussian is summed in float32, as HTK does.
    np.testing.assert_allclose(ll, multivariate_normal(mean, np.diag(var)).logpdf(x), rtol=1e-6)


def test_masked_bank_is_the_marginal(joint):
    mean, cov, x = joint
    dims = [0, 3, 4]
    ll = GaussianBank([Gaussian.from_covariance(mean, cov)], dims=dims).log_likelihoods(x)[:, 0]
    ref = multivariate_normal(mean[dims], cov[np.ix_(dims, dims)]).logpdf(x[:, dims])
    np.testing.assert_allclose(ll, ref, rtol=1e-10)
    m = marginal(Gaussian.from_covariance(mean, cov), np.isin(np.arange(5), dims))
    np.testing.assert_allclose(m.covariance(), cov[np.ix_(dims, dims)], rtol=1e-10)


def test_conditional_matches_textbook(joint):
    mean, cov, x = joint
    xi, yi = [0, 1], [2, 3, 4]
    c = conditional(Gaussian.from_covariance(mean, cov), xi, yi)
    s_xx, s_yx = cov[np.ix_(xi, xi)], cov[np.ix_(yi, xi)]
    a = s_yx @ np.linalg.inv(s_xx)
    np.testing.assert_allclose(c.regression, a, rtol=1e-9)
    np.testing.assert_allclose(c.covariance, cov[np.ix_(yi, yi)] - a @ s_yx.T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(c.mean(x[0, xi]), mean[yi] + a @ (x[0, xi] - mean[xi]), rtol=1e-9)


def test_diag_conditional_is_identity_on_means(joint):
    mean, cov, _ = joint
    c = conditional(Gaussian.diagonal(mean, np.diag(cov)), [0, 1], [2, 3, 4])
    np.testing.assert_array_equal(c.mean(np.ones(2)), mean[2:])


def test_diag_gconst_accumulates_in_float32():
    var = np.array([1.605414e-05, 2.104335e-03, 7.323364e-04])
    g = Gaussian.diagonal(np.zeros(3), var)
    assert g.compute_gconst() == pytest.approx(3 * np.log(2 * np.pi) + np.log(var).sum(), rel=1e-6)


def test_shrunk_conditional_is_ridge_on_the_input_block(joint):
    mean, cov, _ = joint
    xi, yi = [0, 1, 2], [3, 4]
    g = Gaussian.from_covariance(mean, cov)
    c = conditional(g, xi, yi, shrinkage=0.5)
    s_xx = cov[np.ix_(xi, xi)]
    s_xx = s_xx + 0.5 * np.diag(np.diag(s_xx))
    a = cov[np.ix_(yi, xi)] @ np.linalg.inv(s_xx)
    np.testing.assert_allclose(c.regression, a, rtol=1e-9)
    np.testing.assert_allclose(c.covariance, cov[np.ix_(yi, yi)] - a @ cov[np.ix_(xi, yi)],
                               rtol=1e-9, atol=1e-12)
    # shrinking pulls the regression towards zero
    assert np.linalg.norm(c.regression) < np.linalg.norm(conditional(g, xi, yi).regression)


def test_negative_shrinkage_is_refused(joint):
    mean, cov, _ = joint
    with pytest.raises(Exception, match="shrinkage must be >= 0"):
        conditional(Gaussian.from_covariance(mean, cov), [0], [1], shrinkage=-1.0)


# ---------------------------------------------------------------- input checks

def test_bank_refuses_an_indefinite_precision_built_in_code():
    from gaitkit.errors import GaitkitError
    from gaitkit.hmm.gaussian import IndefiniteCovarianceError
    good = Gaussian.full([0.0, 0.0], np.eye(2))
    bad = Gaussian.full([0.0, 0.0], np.array([[1.0, 2.0], [2.0, 1.0]]), gconst=1.0)
    with pytest.raises(GaitkitError, match=r"Gaussian R\[3\]: the inverse covariance is not "
                                           r"positive definite"):
        GaussianBank([good, bad], labels=["R[2]", "R[3]"])
    # also numpy's error type, for callers that name the state themselves
    with pytest.raises(np.linalg.LinAlgError, match="Gaussian 1: the inverse covariance"):
        GaussianBank([good, bad])
    assert issubclass(IndefiniteCovarianceError, GaitkitError)


@pytest.mark.parametrize("gaussian, message", [
    (Gaussian.diagonal([0.0, np.nan], [1.0, 1.0]), r"Gaussian 0: the mean has a value that is "
                                                    r"not finite"),
    (Gaussian.diagonal([0.0, 0.0], [1.0, 0.0]), r"Gaussian 0: variance 1 is 0.0; variances "
                                                 r"must be positive and finite"),
    (Gaussian.diagonal([0.0, 0.0], [np.inf, 1.0]), r"variance 0 is inf"),
    (Gaussian.full([0.0, 0.0], np.array([[1.0, np.nan], [np.nan, 1.0]])),
     r"Gaussian 0: the inverse covariance has a value that is not finite"),
])
def test_bank_refuses_parameters_it_cannot_score(gaussian, message):
    from gaitkit.errors import GaitkitError
    with pytest.raises(GaitkitError, match=message):
        GaussianBank([gaussian])
