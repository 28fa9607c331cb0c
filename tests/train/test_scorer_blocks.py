"""GaussianScorer's full-covariance product by column blocks of the
triangular factors equals each Gaussian's own log-likelihood, at sizes
below, at and above the number of blocks."""
import numpy as np
import pytest

from gaitkit.hmm.model import Gaussian
from gaitkit.train.forward_backward import GaussianScorer


@pytest.mark.parametrize("n", [1, 2, 4, 7, 30])
def test_blocked_scores_are_the_gaussians_own(n):
    rng = np.random.default_rng(n)                        # seeded by the size
    gs = []
    for _ in range(3):
        a = rng.normal(size=(n, n))
        gs.append(Gaussian.from_covariance(rng.normal(size=n), a @ a.T + n * np.eye(n)))
    x = rng.normal(size=(600, n)) * 3.0                   # more than one block of rows
    got = GaussianScorer(gs).log_likelihoods(x)
    want = np.stack([g.log_likelihood(x) for g in gs], axis=1)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
