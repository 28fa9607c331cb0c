"""HERest and HRest on mixture states, against HTK 3.4.1's tools.

Each run starts from HTK's previous file (``tests/fixtures/hhed``, made by
its ``commands.sh``): HHEd ``MU 2`` on HERest's 4th iteration, HERest,
``MU 4``, HERest.  Tolerances as the single-Gaussian parity tests (issue
4), plus mixture weights 1e-4 absolute.

Full covariance: at 2 components a state's frames are split in two and
some covariances are nearly singular (correlation condition numbers up
to 4e5).  HTK accumulates them in float32 and the MMF keeps the inverse
to 7 digits, so the re-inverted covariance of such a component carries
noise of about ``cond * 1e-8`` in HTK's own file; the covariance check
applies to the components with a condition number below 2e4.
"""
from __future__ import annotations

import numpy as np
import pytest

from gaitkit.cli.herest import run_herest
from gaitkit.cli.hrest import run_hrest
from gaitkit.htk.mmf import read_mmf

from train_parity import (global_std, herest_log_probs, iteration_log_probs, mixture_errors,
                          run_tool)

TRANS_ATOL = 1e-4
MEAN_ATOL_SD = 1e-4
VAR_RTOL = 1e-3
WEIGHT_ATOL = 1e-4
LOGP_ATOL = 1e-3
#: covariances compared where the correlation matrix is this well conditioned
FULL_COND_MAX = 2e4


@pytest.fixture(scope="module")
def train_root(fixtures_dir):
    return str(fixtures_dir / "train")


@pytest.fixture(scope="module")
def hhed_dir(fixtures_dir):
    return fixtures_dir / "hhed"


def _herest(root, source, out_dir, extra=()):
    argv = ["-T", "1", "-C", "config/train.cfg", *extra, "-S", "lists/train.scp",
            "-I", "labels/steps.mlf", "-H", str(source), "-M", str(out_dir),
            "lists/models.list"]
    return run_tool(run_herest, root, argv)


@pytest.mark.parametrize("source, ref, extra", [
    ("diag/mix2_hhed", "diag/mix2_herest", ()),
    ("diag/mix4_hhed", "diag/mix4_herest", ()),
    ("diag/mix2_hhed", "diag/mix2_uw", ("-u", "w")),
    ("diag/mix2_hhed", "diag/mix2_umv", ("-u", "mv")),
    ("diag/mix4_hhed", "diag/mix4_w20000", ("-w", "20000")),
])
def test_herest_diagonal_mixtures_match_htk(train_root, hhed_dir, tmp_path, source, ref, extra):
    log = _herest(train_root, hhed_dir / source / "hmmdefs", tmp_path, extra)
    ours = read_mmf([str(tmp_path / "hmmdefs")])
    theirs = read_mmf([str(hhed_dir / ref / "hmmdefs")])
    err = mixture_errors(ours, theirs, global_std(train_root, "diag"))
    assert err["trans"] <= TRANS_ATOL, err
    assert err["mean"] <= MEAN_ATOL_SD, err
    assert err["var"] <= VAR_RTOL, err
    assert err["weight"] <= WEIGHT_ATOL, err
    got, got_avg = herest_log_probs(log)
    want, want_avg = herest_log_probs((hhed_dir / ref / "herest.log").read_text())
    np.testing.assert_allclose(got, want, rtol=0, atol=LOGP_ATOL)
    assert abs(got_avg - want_avg) <= LOGP_ATOL


def test_herest_weight_floor_raises_the_light_components(train_root, hhed_dir, tmp_path):
    _herest(train_root, hhed_dir / "diag/mix4_hhed/hmmdefs", tmp_path, ("-w", "20000"))
    ours = read_mmf([str(tmp_path / "hmmdefs")])
    floored = 0
    for hmm in ours:
        for state in hmm.states:
            w = np.array([m.weight for m in state.streams[0].mixtures])
            # a weight just above the floor is then scaled down by the others'
            # share (HTK's FloorMixes; HERest's own file has 0.1943544)
            assert w.min() >= 0.9 * float(np.float32(0.2))
            np.testing.assert_allclose(w.sum(), 1.0, rtol=0, atol=1e-5)
            floored += int(np.sum(w == float(np.float32(0.2))))
    assert floored > 0


def test_herest_full_covariance_mixtures_match_htk(train_root, hhed_dir, tmp_path):
    log = _herest(train_root, hhed_dir / "full/mix2_hhed_bin/hmmdefs", tmp_path)
    ours = read_mmf([str(tmp_path / "hmmdefs")])
    theirs = read_mmf([str(hhed_dir / "full/mix2_herest_bin/hmmdefs")])
    sd = global_std(train_root, "diag")     # the same frames: HCompV's global variance
    err = mixture_errors(ours, theirs, sd)
    assert err["trans"] <= TRANS_ATOL, err
    assert err["mean"] <= MEAN_ATOL_SD, err
    assert err["weight"] <= WEIGHT_ATOL, err
    compared = 0
    for name in theirs.hmms:
        for sa, sb in zip(ours[name].states, theirs[name].states):
            for ma, mb in zip(sa.streams[0].mixtures, sb.streams[0].mixtures):
                cb = mb.gaussian.covariance()
                s = np.sqrt(np.diag(cb))
                if np.linalg.cond(cb / np.outer(s, s)) > FULL_COND_MAX:
                    continue
                ca = ma.gaussian.covariance()
                assert np.max(np.abs(ca - cb) / np.outer(s, s)) <= VAR_RTOL
                compared += 1
    assert compared >= 12
    got, got_avg = herest_log_probs(log)
    want, want_avg = herest_log_probs((hhed_dir / "full/mix2_herest_bin/herest.log").read_text())
    np.testing.assert_allclose(got, want, rtol=0, atol=LOGP_ATOL)


@pytest.mark.parametrize("ref, extra", [("diag/hrest_mix2_i1", ("-i", "1")),
                                        ("diag/hrest_mix2", ())])
def test_hrest_mixtures_match_htk(train_root, hhed_dir, tmp_path, ref, extra):
    """HRest on HTK's MU 2 of its own HRest model: one iteration, and HTK's 20."""
    src = hhed_dir / "diag/hrest_mu2"
    argv = ["-T", "1", "-C", "config/train.cfg", *extra, "-S", "lists/train.scp",
            "-I", "labels/steps.mlf", "-H", str(src / "macros"), "-l", "L",
            "-M", str(tmp_path), str(src / "L")]
    log = run_tool(run_hrest, train_root, argv)
    ours = read_mmf([str(src / "macros"), str(tmp_path / "L")])
    theirs = read_mmf([str(src / "macros"), str(hhed_dir / ref / "L")])
    err = mixture_errors(ours, theirs, global_std(train_root, "diag"))
    assert err["trans"] <= TRANS_ATOL, err
    assert err["mean"] <= MEAN_ATOL_SD, err
    assert err["var"] <= VAR_RTOL, err
    assert err["weight"] <= WEIGHT_ATOL, err
    got = iteration_log_probs(log)
    want = iteration_log_probs((hhed_dir / ref / "L.log").read_text())
    assert len(got) == len(want)
    # float32 averages of ~3500 per example, HTK's summed in float32: 2e-6 relative
    np.testing.assert_allclose(got, want, rtol=2e-6, atol=0)
    # HRest's float32 arithmetic on mixtures is followed (gaitkit.train.hrest_mixture)
    assert (tmp_path / "L").read_bytes() == (hhed_dir / ref / "L").read_bytes()
