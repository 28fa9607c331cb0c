"""Full covariances that survive being written (gaitkit.train.covariance): the
rounding bound, the regularisation rule, a few-frames-many-dims corpus through
HCompV -> HInit -> text MMF -> HRest -> HERest, and the readers' errors."""
from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gaitkit.cli.hcompv import run_hcompv
from gaitkit.cli.herest import run_herest
from gaitkit.cli.hinit import run_hinit
from gaitkit.cli.hrest import run_hrest
from gaitkit.errors import GaitkitError, GaitkitWarning
from gaitkit.hmm import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.htk.label import Label, Transcription, write_mlf
from gaitkit.htk.mmf import read_mmf, write_mmf
from gaitkit.htk.param import parse_kind, write_param
from gaitkit.train.covariance import (ROUND_OFF, check_positive_definite, invert_covariance,
                                      required_margin, round_as_written, written_margin)
from gaitkit.train.forward_backward import GaussianScorer

DIM, STATES, PER_STATE_PER_FILE, FILES = 60, 5, 10, 4     # 40 frames per state


def _unit(p):
    s = np.sqrt(np.diag(p))
    return p / np.outer(s, s)


def _collinear(rng, n_frames, dim=DIM, rank=6, noise=1e-4):
    """Frames of `rank` latent factors mixed into `dim` near-collinear dims."""
    mix = rng.normal(size=(rank, dim))
    return rng.normal(size=(n_frames, rank)) @ mix + noise * rng.normal(size=(n_frames, dim))


def _worst_rounding(p):
    """`p` with each entry moved by ROUND_OFF of itself in the direction that
    lowers its smallest eigenvalue most (an admissible 7-digit rounding)."""
    p = 0.5 * (p + p.T)
    v = np.linalg.eigh(p)[1][:, 0]
    return p - ROUND_OFF * np.abs(p) * np.sign(np.outer(v, v))


# ----------------------------------------------------------------------- the rule

@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 40))
def test_rounding_moves_the_smallest_eigenvalue_by_at_most_the_bound(seed, n):
    # Weyl: entry-wise relative errors <= u move lambda_min(Q) by <= u ||Q||_F
    rng = np.random.default_rng(seed)           # seed drawn by hypothesis
    a = rng.normal(size=(n, n))
    p = a @ a.T + 1e-3 * np.eye(n)
    q = _unit(p)
    delta = rng.uniform(-ROUND_OFF, ROUND_OFF, size=(n, n))
    delta = np.triu(delta) + np.triu(delta, 1).T
    moved = np.linalg.eigvalsh(q * (1.0 + delta))[0] - np.linalg.eigvalsh(q)[0]
    assert abs(moved) <= ROUND_OFF * np.linalg.norm(q) * (1.0 + 1e-6)


def test_round_as_written_keeps_seven_significant_digits():
    x = np.array([[1.23456789e-3, -9.87654321e4], [0.0, 5.55555555]])
    got = round_as_written(x)
    np.testing.assert_allclose(got, [[1.234568e-3, -9.876543e4], [0.0, 5.555556]],
                               rtol=1e-7, atol=0)


def test_written_margin_is_scale_free_and_negative_when_indefinite():
    rng = np.random.default_rng(21)             # seed 21
    a = rng.normal(size=(8, 8))
    p = a @ a.T + np.eye(8)
    d = np.diag(10.0 ** rng.uniform(-6, 6, size=8))
    assert written_margin(d @ p @ d) == pytest.approx(written_margin(p), rel=1e-6)
    assert written_margin(p - 2.0 * np.linalg.eigvalsh(p)[-1] * np.eye(8)) < 0
    assert written_margin(np.full((2, 2), np.nan)) == -np.inf


def test_well_conditioned_covariance_is_inverted_without_ridge():
    rng = np.random.default_rng(22)             # seed 22
    x = rng.normal(size=(500, 10))
    cov = np.cov(x.T, bias=True)
    inv, ridge = invert_covariance(cov)
    assert ridge == 0.0
    np.testing.assert_allclose(inv @ cov, np.eye(10), rtol=0, atol=1e-10)


def test_near_collinear_covariance_gets_the_smallest_sufficient_ridge():
    rng = np.random.default_rng(23)             # seed 23
    x = _collinear(rng, 40)
    cov = np.cov(x.T, bias=True)
    floor = 0.01 * np.diag(cov)
    inv, ridge = invert_covariance(cov, floor)
    assert ridge > 0
    assert written_margin(inv) >= required_margin(DIM)
    # rounding takes at most 1 off the margin (Weyl)
    assert written_margin(round_as_written(inv)) >= required_margin(DIM) - 1.0
    np.linalg.cholesky(round_as_written(inv))
    # the old rule's 1e-4 ridge is not enough: an admissible rounding (every
    # entry moved by at most ROUND_OFF, against the smallest eigenvector)
    # makes the written inverse indefinite, while the new one stays definite
    weak = np.linalg.inv(cov + np.diag(1e-4 * floor))
    assert written_margin(weak) < 1.0
    assert np.linalg.eigvalsh(_worst_rounding(weak))[0] < 0
    assert np.linalg.eigvalsh(_worst_rounding(inv))[0] > 0


def test_required_margin_is_the_guarantee_or_a_ten_percent_typical_change():
    assert required_margin(1) == pytest.approx(20 / np.sqrt(3), rel=1e-12)
    assert required_margin(60) == pytest.approx(20 / np.sqrt(180), rel=1e-12)
    assert required_margin(162) == 1.0 and required_margin(189) == 1.0


def test_covariance_with_nan_cannot_be_regularised():
    cov = np.eye(3)
    cov[0, 1] = cov[1, 0] = np.nan
    with pytest.raises(np.linalg.LinAlgError, match="cannot be regularised"):
        invert_covariance(cov)


# --------------------------------------------------- few frames in many dims, by file

def _corpus(tmp_path, rng):
    """Four files of model a then model b, 10 frames per state each."""
    kind = parse_kind("USER")
    scp, entries = [], {}
    per_model = STATES * PER_STATE_PER_FILE
    offsets = rng.normal(scale=3.0, size=(2, STATES, DIM))
    for f in range(FILES):
        x = _collinear(rng, 2 * per_model)
        x += np.repeat(offsets.reshape(2 * STATES, DIM), PER_STATE_PER_FILE, axis=0)
        path = tmp_path / f"take{f}.htk"
        write_param(path, x.astype(np.float32), 100000, kind)
        scp.append(str(path))
        t = per_model * 100000
        entries[f"*/take{f}.lab"] = Transcription.from_labels([Label(0, t, "a"),
                                                              Label(t, 2 * t, "b")])
    (tmp_path / "train.scp").write_text("\n".join(scp) + "\n")
    write_mlf(tmp_path / "steps.mlf", entries)
    (tmp_path / "models.list").write_text("a\nb\n")
    states = [State([Stream([Mixture(1.0, Gaussian.full(np.zeros(DIM), np.eye(DIM)))])])
              for _ in range(STATES)]
    tm = np.zeros((STATES + 2, STATES + 2))
    tm[0, 1] = 1.0
    for i in range(1, STATES + 1):
        tm[i, i], tm[i, i + 1] = 0.6, 0.4
    proto = ModelSet(Options(vec_size=DIM, parm_kind="USER", cov_kind="FULLC"),
                     {"proto": HMM("proto", states, tm)}, {})
    write_mmf(tmp_path / "proto", proto)


def _run(run, argv):
    out = io.StringIO()
    run([str(a) for a in argv], out=out)
    return out.getvalue()


@pytest.fixture()
def corpus(tmp_path):
    _corpus(tmp_path, np.random.default_rng(24))    # seed 24
    for d in ("hcompv", "hinit", "hrest", "hmm1"):
        (tmp_path / d).mkdir()
    _run(run_hcompv, ["-f", "0.01", "-m", "-S", tmp_path / "train.scp",
                      "-M", tmp_path / "hcompv", tmp_path / "proto"])
    floors = (tmp_path / "hcompv" / "vFloors").read_text()
    (tmp_path / "hcompv" / "macros").write_text(f"~o <VecSize> {DIM} <USER> <FullC>\n{floors}")
    return tmp_path


def test_few_frames_in_many_dims_train_through_written_models(corpus):
    t = corpus
    common = ["-S", t / "train.scp", "-I", t / "steps.mlf", "-H", t / "hcompv" / "macros"]
    for name in ("a", "b"):
        with pytest.warns(GaitkitWarning, match="regularised with .* x variance floor"):
            log = _run(run_hinit, ["-T", "1", "-i", "3"] + common +
                       ["-l", name, "-o", name, "-M", t / "hinit", t / "proto"])
        assert "regularised to stay positive definite when written (lambda" in log
        # the text MMF as written reads back positive definite, with margin
        written = read_mmf([t / "hcompv" / "macros", t / "hinit" / name])
        for state in written[name].states:
            assert written_margin(state.gaussian.inv_covar) >= required_margin(DIM) - 1.0
        with pytest.warns(GaitkitWarning, match=rf"HRest: {name}\[\d\]: .*regularised"):
            _run(run_hrest, ["-i", "3"] + common + ["-l", name, "-M", t / "hrest",
                                                      t / "hinit" / name])
        again = read_mmf([t / "hcompv" / "macros", t / "hrest" / name])
        for state in again[name].states:
            assert written_margin(state.gaussian.inv_covar) >= required_margin(DIM) - 1.0
    # no APPLYVFLOOR: HERest's ridge is shaped by each covariance's own diagonal
    with pytest.warns(GaitkitWarning, match=r"HERest: .*regularised with .* x its diagonal"):
        _run(run_herest, ["-S", t / "train.scp", "-I", t / "steps.mlf",
                          "-H", t / "hcompv" / "macros", "-H", t / "hrest" / "a",
                          "-H", t / "hrest" / "b", "-M", t / "hmm1", t / "models.list"])
    final = read_mmf([t / "hmm1" / "macros", t / "hmm1" / "a", t / "hmm1" / "b"])
    for hmm in final:
        for state in hmm.states:
            assert written_margin(state.gaussian.inv_covar) >= required_margin(DIM) - 1.0
            assert np.all(np.isfinite(state.gaussian.mean))


# ---------------------------------------------------------------- readers' errors

def _indefinite_model_set(macro=False):
    """Model 'walk', 3 emitting states in 4 dims; state 3's inverse covariance
    has a correlation of 2 (indefinite), as macro ~i "bad" when `macro`."""
    rng = np.random.default_rng(25)             # seed 25
    a = rng.normal(size=(4, 4))
    good = a @ a.T + np.eye(4)
    bad = good.copy()
    bad[0, 1] = bad[1, 0] = 2.0 * np.sqrt(bad[0, 0] * bad[1, 1])
    states = [State([Stream([Mixture(1.0, Gaussian.full(np.zeros(4), p, gconst=1.0))])])
              for p in (good, bad, good)]
    tm = np.zeros((5, 5))
    tm[0, 1] = 1.0
    for i in range(1, 4):
        tm[i, i], tm[i, i + 1] = 0.5, 0.5
    macros = {"i": {"bad": states[1].gaussian.inv_covar}} if macro else {}
    return ModelSet(Options(vec_size=4, parm_kind="USER", cov_kind="FULLC"),
                    {"walk": HMM("walk", states, tm)}, macros)


def test_scorer_names_the_indefinite_gaussian():
    gs = [s.gaussian for s in _indefinite_model_set()["walk"].states]
    with pytest.raises(GaitkitError, match=r"model 'walk' state 3: the inverse covariance "
                                           r"is not positive definite \(smallest eigenvalue"):
        GaussianScorer(gs, [f"model 'walk' state {k + 2}" for k in range(3)])
    with pytest.raises(GaitkitError, match="Gaussian 1: the inverse covariance is not"):
        GaussianScorer(gs)


def test_hrest_input_with_an_indefinite_covariance_is_refused_at_its_line(tmp_path):
    write_mmf(tmp_path / "walk", _indefinite_model_set())
    # refused when the file is read (file and line), before HRest's own check
    with pytest.raises(GaitkitError, match=r"walk:\d+:1: model 'walk', stream 1: <INVCOVAR> 4 "
                                           r"is not positive definite"):
        _run(run_hrest, ["-l", "walk", tmp_path / "walk", tmp_path / "none.htk"])


def test_herest_input_names_the_indefinite_macro_and_its_line(tmp_path):
    ms = _indefinite_model_set(macro=True)
    write_mmf(tmp_path / "walk", ms)
    assert "~i \"bad\"" in (tmp_path / "walk").read_text()
    (tmp_path / "list").write_text("walk\n")
    with pytest.raises(GaitkitError, match=r"walk:\d+:1: macro ~i 'bad': <INVCOVAR> 4 is not "
                                           r"positive definite"):
        _run(run_herest, ["-H", tmp_path / "walk", tmp_path / "list", tmp_path / "none.htk"])


def test_check_positive_definite_describes_with_the_callers_words():
    ms = _indefinite_model_set()
    check_positive_definite(ModelSet(ms.options, {}, {}), "HVite")      # nothing to check
    with pytest.raises(GaitkitError, match=r"HVite: model 'walk' state 3 \(somewhere\)"):
        check_positive_definite(ms, "HVite", describe=lambda name, g: "(somewhere)")
