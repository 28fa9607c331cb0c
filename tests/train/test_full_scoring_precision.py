"""Why gaitkit's full-covariance HERest differs from HTK's (issue 12).

HTK's full-covariance log-likelihood (``FOutP``) sums the n (n - 1) / 2
terms of the quadratic form in float32.  With the walking data's
precision matrices (entries up to 1e10 at 162 dims, 1e7 at 63) the
rounding error of that sum reaches tenths of a nat, which moves state
occupancies and so the re-estimated means.  gaitkit's scoring is exact to
1e-9 (checked against long double); with HTK's float32 scoring emulated
(``gaitkit.train.forward_backward.htk_full_log_likelihood``) gaitkit's HERest reproduces HTK's
means to HTK's own rounding noise.  The 162-dim figures are in
tests/fixtures/README.md; this test runs the 63-dim set of
``../shared/fixtures/htk`` (skipped without it).
"""
import os

import numpy as np
import pytest

from gaitkit.htk.label import read_mlf
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.param import read_param
from gaitkit.train.herest import MIN_LOG_FWD, PreparedSet, accumulate_utterance, reestimate
from gaitkit.train.stats import Accumulators
from gaitkit.train.forward_backward import htk_full_log_likelihood
from train_parity import global_std


def _utterances(root):
    mlf = read_mlf(os.path.join(root, "labels", "steps.mlf"))
    with open(os.path.join(root, "lists", "train.scp")) as f:
        paths = f.read().split()
    for path in paths:
        name = os.path.splitext(os.path.basename(path))[0] + ".lab"
        labels = [lab.name for lab in mlf.first_match(name).transcription.labels]
        yield read_param(os.path.join(root, path)).data.astype(np.float64), labels


def _herest(root, htk_scoring):
    ms = read_mmf([os.path.join(root, "full", "hmm0", "hmmdefs")])
    prepared = PreparedSet(ms)
    acc = Accumulators.zeros(ms)
    for x, labels in _utterances(root):
        log_pdf = None
        if htk_scoring:
            log_pdf = np.stack([htk_full_log_likelihood(x, g) for g in prepared.gaussians],
                               axis=1).astype(np.float64)
        accumulate_utterance(acc, prepared, x, labels, min_log_fwd=MIN_LOG_FWD,
                             min_log_occ=-MIN_LOG_FWD, log_pdf=log_pdf)
    reestimate(ms, acc.flush(), var_floor=ms.var_floor())
    return ms, prepared


def _max_mean_error(ours, theirs, sd):
    return max(float(np.max(np.abs(a.gaussian.mean - b.gaussian.mean) / sd))
               for name in theirs.names
               for a, b in zip(ours[name].states, theirs[name].states))


@pytest.fixture(scope="module")
def results(shared_htk):
    root = str(shared_htk)
    theirs = read_mmf([os.path.join(root, "full", "hmm1", "hmmdefs")])
    sd = global_std(root, "full")
    exact, _ = _herest(root, htk_scoring=False)
    emulated, _ = _herest(root, htk_scoring=True)
    # (re-estimation updates the Gaussians in place: score with hmm0 again)
    prepared = PreparedSet(read_mmf([os.path.join(root, "full", "hmm0", "hmmdefs")]))
    return root, prepared, _max_mean_error(exact, theirs, sd), \
        _max_mean_error(emulated, theirs, sd)


def test_gaitkit_scoring_is_exact(results):
    root, prepared, _, _ = results
    x, _ = next(_utterances(root))
    ours = prepared.scorer.log_likelihoods(x)
    for k, g in enumerate(prepared.gaussians):
        z = x.astype(np.longdouble) - g.mean.astype(np.longdouble)
        exact = -0.5 * (((z @ g.inv_covar.astype(np.longdouble)) * z).sum(axis=1)
                        + np.longdouble(g.log_norm()))
        htk = htk_full_log_likelihood(x, g)
        assert np.max(np.abs(ours[:, k] - exact)) < 1e-8
        # HTK's float32 sum is far off in comparison (and not by its final
        # rounding alone: that would be 6e-8 relative)
        assert np.max(np.abs(htk - exact)) > 1e3 * np.max(np.abs(ours[:, k] - exact))


def test_htk_scoring_explains_the_mean_differences(results):
    _, _, exact_err, emulated_err = results
    print(f"max mean error, gaitkit scoring {exact_err:.3g} sd, HTK's float32 scoring "
          f"{emulated_err:.3g} sd")
    # with HTK's float32 scoring the means come within HTK's own noise
    # (listing the data twice moves HTK's means by 1.2e-5 sd at 162 dims)
    assert emulated_err < 2e-5
    assert emulated_err < exact_err / 2, (exact_err, emulated_err)
