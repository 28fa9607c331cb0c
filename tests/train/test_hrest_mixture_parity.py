"""HRest on mixture states against HTK 3.4.1's HRest (``tests/fixtures/hrest_mix``).

Each case runs ``gaitkit hrest`` with HTK's command line (``commands.sh``
of that folder) from HTK's own previous file (its HInit on mixtures, or
its HHEd MU 2 of its HRest model), for HTK's 20 iterations, and compares
the model with HTK's: means within 1e-4 of the global standard deviation,
(co)variances 1e-3 relative, weights and transitions 1e-4 absolute, the
logged average log probability of every iteration, and the MMF itself,
which is byte-identical (gaitkit follows HRest's float32 arithmetic on
mixtures, :mod:`gaitkit.train.hrest_mixture`).

Byte-identity is what parity takes here: HTK's own result moves by more
than the tolerances when only the order of the training files changes
(``test_htk_itself_moves_with_the_order_of_the_segments``), because 20
Baum-Welch iterations on mixtures amplify its float32 rounding.
"""
from __future__ import annotations

import io
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.cli.hrest import run_hrest
from gaitkit.errors import GaitkitError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.htk.mmf import read_mmf
from gaitkit.train.hrest import hrest

from train_parity import cwd, global_std, iteration_log_probs, mixture_errors

TRANS_ATOL = 1e-4
WEIGHT_ATOL = 1e-4
MEAN_ATOL_SD = 1e-4
VAR_RTOL = 1e-3
SEG_LOGP_RTOL = 1e-6
SEED = 20261216


@pytest.fixture(scope="module")
def rest_root(fixtures_dir, tmp_path_factory):
    """A run folder as ``commands.sh`` expects it (links only)."""
    root = tmp_path_factory.mktemp("hrest_mix")
    for name in ("config", "labels", "lists", "param", "diag"):
        os.symlink(fixtures_dir / "train" / name, root / name)
    os.symlink(fixtures_dir / "hinit_mix" / "full", root / "full")
    os.symlink(fixtures_dir / "hinit_mix" / "empty", root / "empty")
    os.symlink(fixtures_dir / "hinit_mix", root / "hinit_mix")
    os.symlink(fixtures_dir / "hhed", root / "hhed")
    os.symlink(fixtures_dir / "hrest_mix" / "train_shuf.scp", root / "train_shuf.scp")
    return root


CASES = [
    # (reference folder, extra switches, list, macros, model)
    ("diag2", [], "lists/train.scp", "diag/hcompv/macros", "hinit_mix/diag2/hinit/L"),
    ("diag4", [], "lists/train.scp", "diag/hcompv/macros", "hinit_mix/diag4/hinit/L"),
    ("full2", ["-B"], "lists/train.scp", "full/hcompv/macros", "hinit_mix/full2/hinit/L"),
    ("w42000", ["-w", "42000"], "lists/train.scp", "hhed/diag/hrest_mu2/macros",
     "hhed/diag/hrest_mu2/L"),
    ("empty_w1000", ["-w", "1000"], "lists/train.scp", "diag/hcompv/macros",
     "empty/hinit_n/L"),
    ("u_t", ["-u", "t"], "lists/train.scp", "diag/hcompv/macros", "hinit_mix/diag2/hinit/L"),
    ("u_w", ["-u", "w"], "lists/train.scp", "diag/hcompv/macros", "hinit_mix/diag2/hinit/L"),
    ("u_mv", ["-u", "mv"], "lists/train.scp", "diag/hcompv/macros",
     "hinit_mix/diag2/hinit/L"),
    ("u_tw", ["-u", "tw"], "lists/train.scp", "diag/hcompv/macros",
     "hinit_mix/diag2/hinit/L"),
    ("shuf_diag2", [], "train_shuf.scp", "diag/hcompv/macros", "hinit_mix/diag2/hinit/L"),
]


def _run(root, out_dir, extra, scp, macros, model):
    argv = ["-T", "1", "-C", "config/train.cfg", "-I", "labels/steps.mlf", "-l", "L", *extra,
            "-S", scp, "-H", macros, "-M", str(out_dir), model]
    buf = io.StringIO()
    with cwd(root):
        run_hrest(argv, out=buf)
    return buf.getvalue()


@pytest.mark.parametrize("ref,extra,scp,macros,model", CASES, ids=[c[0] for c in CASES])
def test_hrest_mixtures_match_htk(fixtures_dir, rest_root, tmp_path, ref, extra, scp, macros,
                                  model):
    log = _run(rest_root, tmp_path, extra, scp, macros, model)
    here = fixtures_dir / "hrest_mix" / ref
    ours = read_mmf([rest_root / macros, tmp_path / "L"])
    theirs = read_mmf([rest_root / macros, here / "L"])
    err = mixture_errors(ours, theirs, global_std(str(fixtures_dir / "train"), "diag"))
    assert err["trans"] <= TRANS_ATOL, err
    assert err["weight"] <= WEIGHT_ATOL, err
    assert err["mean"] <= MEAN_ATOL_SD, err
    assert err["var"] <= VAR_RTOL, err
    got = iteration_log_probs(log)
    want = iteration_log_probs((here / "L.log").read_text())
    assert len(got) == len(want)
    np.testing.assert_allclose(got, want, rtol=SEG_LOGP_RTOL, atol=0)
    # HRest's float32 arithmetic is followed: the very file HTK wrote
    assert (tmp_path / "L").read_bytes() == (here / "L").read_bytes()


def test_htk_itself_moves_with_the_order_of_the_segments(fixtures_dir, rest_root):
    """The same segments in another order: HTK's two models differ by more
    than the parity tolerances (its float32 sums, amplified by 20
    iterations), and they stop at different iterations."""
    here = fixtures_dir / "hrest_mix"
    macros = rest_root / "diag/hcompv/macros"
    a = read_mmf([macros, here / "diag2" / "L"])
    b = read_mmf([macros, here / "shuf_diag2" / "L"])
    err = mixture_errors(b, a, global_std(str(fixtures_dir / "train"), "diag"))
    assert err["mean"] > 10 * MEAN_ATOL_SD, err
    assert err["var"] > VAR_RTOL, err
    assert err["weight"] > WEIGHT_ATOL, err
    n_a = len(iteration_log_probs((here / "diag2" / "L.log").read_text()))
    n_b = len(iteration_log_probs((here / "shuf_diag2" / "L.log").read_text()))
    assert (n_a, n_b) == (20, 16)



def test_a_floored_component_without_frames_keeps_its_gaussian(fixtures_dir, rest_root,
                                                                 tmp_path):
    """``-w 1000`` on a component of weight 0 far from the data: each update
    gives it weight 0 (no occupancy), so it is not re-estimated, and the
    floor then raises it to 0.01 (it is scored, and its GCONST recomputed)."""
    _run(rest_root, tmp_path, ["-w", "1000"], "lists/train.scp", "diag/hcompv/macros",
         "empty/hinit_n/L")
    for folder in (tmp_path, fixtures_dir / "hrest_mix" / "empty_w1000"):
        mixes = read_mmf([rest_root / "diag/hcompv/macros", folder / "L"])["L"] \
            .states[1].streams[0].mixtures
        assert len(mixes) == 3
        assert mixes[2].weight == pytest.approx(0.01, rel=1e-6)
        np.testing.assert_array_equal(mixes[2].gaussian.mean, np.full(63, 50.0))
        np.testing.assert_array_equal(mixes[2].gaussian.variance, np.ones(63))

# ------------------------------------------------------------ small worked examples

def _two_state_set(mixes_2, mixes_3):
    opts = Options(vec_size=1, stream_widths=(1,), parm_kind="USER", cov_kind="DIAGC",
                   msd_info=(0,))
    tm = np.zeros((4, 4))
    tm[0, 1] = 1.0
    tm[1, 1], tm[1, 2] = 0.5, 0.5
    tm[2, 2], tm[2, 3] = 0.5, 0.5
    hmm = HMM("L", [State([Stream(mixes_2)]), State([Stream(mixes_3)])], tm)
    return ModelSet(opts, {"L": hmm}, {})


def _segments(n=6, length=12):
    rng = np.random.default_rng(SEED)
    return [np.concatenate([rng.normal(-1.0, 0.5, (length // 2, 1)),
                            rng.normal(2.0, 0.5, (length - length // 2, 1))])
            .astype(np.float32).astype(np.float64) for _ in range(n)]


def test_weights_stay_a_distribution_and_likelihood_does_not_fall():
    ms = _two_state_set([Mixture(0.5, Gaussian.diagonal([-1.5], [1.0])),
                         Mixture(0.5, Gaussian.diagonal([-0.5], [1.0]))],
                        [Mixture(1.0, Gaussian.diagonal([1.0], [1.0]))])
    result = hrest(ms, "L", _segments(), max_iter=8, epsilon=0.0, flags=frozenset("tmvw"))
    mixes = ms["L"].states[0].streams[0].mixtures
    assert sum(m.weight for m in mixes) == pytest.approx(1.0, abs=1e-6)
    assert ms["L"].states[1].streams[0].mixtures[0].weight == pytest.approx(1.0, abs=1e-6)
    # EM (in float32): the average log probability rises up to rounding
    assert np.all(np.diff(result.avg_log_probs) > -1e-3)
    np.testing.assert_allclose(ms["L"].trans_mat.sum(axis=1)[:-1], 1.0, rtol=0, atol=1e-6)


def test_a_shared_gaussian_is_refused():
    g = Gaussian.diagonal([0.0], [1.0])
    ms = _two_state_set([Mixture(0.5, g), Mixture(0.5, Gaussian.diagonal([1.0], [1.0]))],
                        [Mixture(0.5, g), Mixture(0.5, Gaussian.diagonal([2.0], [1.0]))])
    with pytest.raises(GaitkitError, match=r"state 3 mix 1 shares its Gaussian with state 2 "
                                           r"mix 1"):
        hrest(ms, "L", _segments(), max_iter=1)


def test_a_state_of_defunct_components_is_refused():
    ms = _two_state_set([Mixture(1e-6, Gaussian.diagonal([-1.0], [1.0])),
                         Mixture(0.0, Gaussian.diagonal([1.0], [1.0]))],
                        [Mixture(1.0, Gaussian.diagonal([2.0], [1.0]))])
    with pytest.raises(GaitkitError, match=r"state 2: every mixture component is defunct"):
        hrest(ms, "L", _segments(), max_iter=1)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), n_mix=st.integers(2, 3))
def test_em_does_not_lower_the_likelihood(seed, n_mix):
    """Random 2-state models on random 2-mode data (seed from hypothesis):
    HRest's average log probability never falls by more than float32
    rounding, and every state's weights stay a distribution."""
    rng = np.random.default_rng(seed)
    means = np.sort(rng.normal(0.0, 2.0, n_mix))
    ms = _two_state_set([Mixture(1.0 / n_mix, Gaussian.diagonal([m], [1.0])) for m in means],
                        [Mixture(0.5, Gaussian.diagonal([1.0], [1.0])),
                         Mixture(0.5, Gaussian.diagonal([3.0], [1.0]))])
    segments = [np.concatenate([rng.normal(rng.choice([-1.0, 1.0]), 0.3, (6, 1)),
                                rng.normal(rng.choice([1.0, 3.0]), 0.3, (6, 1))])
                .astype(np.float32).astype(np.float64) for _ in range(8)]
    result = hrest(ms, "L", segments, max_iter=6, epsilon=0.0, var_floor=1e-3,
                   flags=frozenset("tmvw"))
    p = np.asarray(result.avg_log_probs)
    assert np.all(np.diff(p) >= -1e-5 * np.abs(p[1:]) - 1e-4), p
    for state in ms["L"].states:
        weights = [m.weight for m in state.streams[0].mixtures]
        assert sum(weights) == pytest.approx(1.0, abs=1e-6)
        assert min(weights) >= 0.0
