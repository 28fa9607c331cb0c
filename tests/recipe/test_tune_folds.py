"""A fold's Gaussians from the subtracted accumulators (gaitkit.recipe.tune)
equal the ones re-estimated from the other takes' frames (np.cov)."""
import numpy as np

from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.recipe.tune import _state_frames, _StateSums, fold_model_set


def _model_set(dim):
    states = [State([Stream([Mixture(1.0, Gaussian.from_covariance(np.zeros(dim),
                                                                   np.eye(dim)))])])
              for _ in range(2)]
    trans = np.zeros((4, 4))
    trans[0, 1], trans[1, 1], trans[1, 2], trans[2, 2], trans[2, 3] = 1, .5, .5, .5, .5
    return ModelSet(Options(dim, parm_kind="USER", cov_kind="FULLC"),
                    {"L": HMM("L", states, trans)})


def test_fold_gaussians_are_the_other_takes_mean_and_covariance():
    rng = np.random.default_rng(11)                      # seed 11, said so
    dim = 4
    # far from the origin and of small spread: the subtraction must not cancel
    takes = [5.0 + 0.01 * rng.normal(size=(n, dim)) for n in (30, 25, 40)]
    align = [[("L", 2 + int(v)) for v in rng.integers(0, 2, size=x.shape[0])] for x in takes]
    sums = _StateSums(takes, _state_frames(takes, align))
    for held_out in range(3):
        fold = fold_model_set(_model_set(dim), takes, align, held_out, min_frames=3, sums=sums)
        for state in (2, 3):
            rows = np.concatenate([x[[t for t, key in enumerate(al) if key == ("L", state)]]
                                   for k, (x, al) in enumerate(zip(takes, align))
                                   if k != held_out])
            g = fold["L"].states[state - 2].streams[0].mixtures[0].gaussian
            np.testing.assert_allclose(g.mean, rows.mean(axis=0), rtol=1e-13)
            cov = np.cov(rows, rowvar=False) + 1e-3 * np.eye(dim)
            np.testing.assert_allclose(g.covariance(), cov, rtol=1e-9)
