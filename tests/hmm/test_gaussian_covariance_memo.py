"""marginal() and conditional() invert a full Gaussian's covariance once,
and see an inverse covariance edited in place or replaced."""
import numpy as np

from gaitkit.hmm import gaussian as G
from gaitkit.hmm.model import Gaussian


def _full(seed, n=6):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n, n))
    return Gaussian.from_covariance(rng.normal(size=n), a @ a.T + n * np.eye(n))


def test_the_remembered_covariance_is_the_inverse():
    g = _full(0)
    first = G._covariance(g)
    assert G._covariance(g) is first                       # inverted once
    np.testing.assert_allclose(first, g.covariance(), rtol=0, atol=1e-14)
    assert not first.flags.writeable
    m = G.marginal(g, [0, 2])
    np.testing.assert_allclose(np.linalg.inv(m.inv_covar), g.covariance()[np.ix_([0, 2], [0, 2])],
                               rtol=1e-12, atol=1e-14)


def test_an_edited_or_replaced_inverse_covariance_is_inverted_again():
    g = _full(1)
    before = G.conditional(g, [0, 1], [2, 3]).covariance
    g.inv_covar[2, 2] += 1.0                               # edited in place
    edited = G.conditional(g, [0, 1], [2, 3]).covariance
    fresh = _full(1)
    fresh.inv_covar[2, 2] += 1.0
    np.testing.assert_allclose(edited, G.conditional(fresh, [0, 1], [2, 3]).covariance,
                               rtol=1e-12, atol=1e-14)
    assert not np.allclose(edited, before)
    g.inv_covar = _full(2).inv_covar                       # replaced
    np.testing.assert_allclose(G._covariance(g), _full(2).covariance(), rtol=0, atol=1e-14)


def test_a_bank_of_marginals_is_the_same_remembered_or_not():
    gs = [_full(3), _full(4)]
    dims = [1, 3, 4]
    first = G.GaussianBank(gs, dims=dims)
    again = G.GaussianBank(gs, dims=dims)                  # from the remembered values
    x = np.random.default_rng(5).normal(size=(7, 6))
    np.testing.assert_array_equal(first.log_likelihoods(x), again.log_likelihoods(x))
    want = np.stack([G.marginal(g, dims).log_likelihood(x[:, dims]) for g in gs], axis=1)
    np.testing.assert_allclose(again.log_likelihoods(x), want, rtol=1e-12)
    gs[0].mean[3] += 0.5                                   # a mean edited in place
    edited = G.GaussianBank(gs, dims=dims)
    want = np.stack([G.marginal(g, dims).log_likelihood(x[:, dims]) for g in gs], axis=1)
    np.testing.assert_allclose(edited.log_likelihoods(x), want, rtol=1e-12)
