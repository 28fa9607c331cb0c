"""HInit on mixture states against HTK 3.4.1's HInit (``tests/fixtures/hinit_mix``).

Each case runs ``gaitkit hinit`` with HTK's command line (``commands.sh`` of
that folder) from a folder that links the inputs of ``tests/fixtures/train``
and holds the prototypes written by ``make_inputs.py``, and compares the
model with HTK's: the MMF written is byte-identical to HTK's (gaitkit
follows HTK's float32 arithmetic in HInit's mixture path), and, as for
the other trainers, means within 1e-4 of the global standard deviation,
(co)variances 1e-3 relative, weights and transitions 1e-4 absolute, and
the logged average log probability of every iteration (HTK's float32
averages per segment, about 3500 to 4600: 1e-6 relative, as the
single-Gaussian HInit parity test) with HTK's number of iterations.
Full-covariance models are written in binary, as HTK wrote its references,
so that the comparison is not blurred by the 7 digits of a text MMF.
"""
from __future__ import annotations

import importlib.util
import io
import os
import warnings

import numpy as np
import pytest

from gaitkit.cli.hinit import run_hinit
from gaitkit.cli.hrest import run_hrest
from gaitkit.errors import GaitkitError
from gaitkit.htk.mmf import read_mmf
from gaitkit.train.driver import load_segments
from gaitkit.train.hinit import HInitOptions, uniform_states
from gaitkit.train.kmeans import flat_cluster
from gaitkit.htk.macrofiles import MacroFiles

from train_parity import cwd, global_std, iteration_log_probs, mixture_errors

TRANS_ATOL = 1e-4
WEIGHT_ATOL = 1e-4
MEAN_ATOL_SD = 1e-4
VAR_RTOL = 1e-3
SEG_LOGP_RTOL = 1e-6


def _inputs_module(folder):
    spec = importlib.util.spec_from_file_location("hinit_mix_inputs", folder / "make_inputs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def mix_root(fixtures_dir, tmp_path_factory):
    """A run folder as ``commands.sh`` expects it (links and prototypes)."""
    here = fixtures_dir / "hinit_mix"
    root = tmp_path_factory.mktemp("hinit_mix")
    for name in ("config", "labels", "lists", "param", "diag"):
        os.symlink(fixtures_dir / "train" / name, root / name)
    os.symlink(here / "full", root / "full")
    os.symlink(here / "empty", root / "empty")
    inputs = _inputs_module(here)
    for kind in ("diag", "full"):
        for n_mix in (2, 4):
            (root / f"{kind}{n_mix}").mkdir()
            (root / f"{kind}{n_mix}" / "proto").write_text(inputs.prototype(kind, n_mix))
    return root


def _run(root, out_dir, argv):
    buf = io.StringIO()
    with cwd(root), warnings.catch_warnings():
        warnings.simplefilter("error")          # HTK's references need no regularisation
        run_hinit(["-T", "1"] + argv + ["-M", str(out_dir)], out=buf)
    return buf.getvalue()


def _common(kind, model):
    return ["-C", "config/train.cfg", "-S", "lists/train.scp", "-I", "labels/steps.mlf",
            "-H", f"{kind}/hcompv/macros", "-l", model, "-o", model]


CASES = [
    # (name, reference folder, model, extra switches, model file)
    ("diag2", "diag2/hinit_i0", "L", ["-i", "0"], "diag2/proto"),
    ("diag4", "diag4/hinit_i0", "L", ["-i", "0"], "diag4/proto"),
    ("full2", "full2/hinit_i0", "L", ["-B", "-i", "0"], "full2/proto"),
    ("full2", "full2/hinit_i0", "R", ["-B", "-i", "0"], "full2/proto"),
    ("diag2", "diag2/hinit", "L", [], "diag2/proto"),
    ("diag2", "diag2/hinit", "R", [], "diag2/proto"),
    ("diag4", "diag4/hinit", "L", [], "diag4/proto"),
    ("diag4", "diag4/hinit", "R", [], "diag4/proto"),
    ("full2", "full2/hinit", "L", ["-B"], "full2/proto"),
    ("full2", "full2/hinit", "R", ["-B"], "full2/proto"),
    ("diag2", "diag2/hinit_umv", "L", ["-u", "mv"], "diag2/proto"),
    ("diag4", "diag4/hinit_w2000", "L", ["-w", "2000"], "diag4/proto"),
    ("empty", "empty/hinit_n", "L", ["-n", "-i", "3"], "empty/init"),
    ("empty", "empty/hinit_n_w100", "L", ["-n", "-i", "3", "-w", "100"], "empty/init"),
]


@pytest.mark.parametrize("name,ref,model,extra,proto", CASES,
                         ids=[f"{c[1]}-{c[2]}" for c in CASES])
def test_hinit_mixtures_match_htk(fixtures_dir, mix_root, tmp_path, name, ref, model, extra,
                                  proto):
    kind = "full" if name.startswith("full") else "diag"
    log = _run(mix_root, tmp_path, _common(kind, model) + extra + [proto])
    here = fixtures_dir / "hinit_mix"
    ours = read_mmf([mix_root / kind / "hcompv" / "macros", tmp_path / model])
    theirs = read_mmf([mix_root / kind / "hcompv" / "macros", here / ref / model])
    # the global sd of the data (HCompV's variances, the same for both sets)
    # HTK's float32 arithmetic is followed: the very file HTK wrote
    assert (tmp_path / model).read_bytes() == (here / ref / model).read_bytes()
    err = mixture_errors(ours, theirs, global_std(str(fixtures_dir / "train"), "diag"))
    assert err["trans"] <= TRANS_ATOL, err
    assert err["weight"] <= WEIGHT_ATOL, err
    assert err["mean"] <= MEAN_ATOL_SD, err
    assert err["var"] <= VAR_RTOL, err
    got = iteration_log_probs(log)
    want = iteration_log_probs((here / ref / f"{model}.log").read_text())
    assert len(got) == len(want)
    np.testing.assert_allclose(got, want, rtol=SEG_LOGP_RTOL, atol=0)


def test_the_uniform_full_covariance_is_not_floored_on_its_diagonal(fixtures_dir, mix_root,
                                                                    tmp_path):
    """HTK floors the diagonal of the inverse there: a variance below the
    floor stays (``full2/hinit_i0/R``, state 4 component 1, dimension 21)."""
    _run(mix_root, tmp_path, _common("full", "R") + ["-B", "-i", "0", "full2/proto"])
    for folder in (tmp_path, fixtures_dir / "hinit_mix" / "full2" / "hinit_i0"):
        ms = read_mmf([mix_root / "full/hcompv/macros", folder / "R"])
        variance = np.diag(ms["R"].states[2].streams[0].mixtures[0].gaussian.covariance())
        floor = ms.var_floor(1)
        assert np.flatnonzero(variance < floor).tolist() == [20]
        np.testing.assert_allclose(variance[20], 4.99372e-8, rtol=1e-5, atol=0)


def test_the_empty_component_is_kept_with_weight_zero(fixtures_dir, mix_root, tmp_path):
    _run(mix_root, tmp_path, _common("diag", "L") + ["-n", "-i", "3", "empty/init"])
    for folder in (tmp_path, fixtures_dir / "hinit_mix" / "empty" / "hinit_n"):
        mixes = read_mmf([mix_root / "diag/hcompv/macros", folder / "L"])["L"] \
            .states[1].streams[0].mixtures
        assert len(mixes) == 3
        assert mixes[2].weight == 0.0
        np.testing.assert_array_equal(mixes[2].gaussian.mean, np.full(63, 50.0))


@pytest.mark.parametrize("model,component,frames,var0", [("L", 1, 33, "0.000087"),
                                                         ("R", 2, 8, "0.000231")])
def test_full_covariance_4_components_stops_where_htk_stops(fixtures_dir, mix_root, tmp_path,
                                                            model, component, frames, var0):
    """HTK's HInit stops in the uniform segmentation ("CovInvert: [v ...] not
    invertible", v the covariance's first element); gaitkit stops at the same
    component of the same state, whose covariance starts with HTK's v."""
    htk_log = (fixtures_dir / "hinit_mix" / "full4" / "hinit" / f"{model}.log").read_text()
    assert f"CovInvert: [{var0} ...] not invertible" in htk_log
    with pytest.raises(GaitkitError, match=rf"proto\[2\] mix {component}: {frames} frames "
                                           r"for a 63-dim full covariance"):
        _run(mix_root, tmp_path, _common("full", model) + ["-B", "full4/proto"])
    with cwd(mix_root):
        options = HInitOptions.from_argv(_common("full", model) + ["full4/proto"])
        files = MacroFiles(options.macro_files, extra=[options.model])
        hmm = files.model_set["proto"]
        segs = load_segments(options, (), hmm, model, "HInit")
    state_frames = np.concatenate([s[uniform_states(s.shape[0], 5) == 0] for s in segs])
    clusters = flat_cluster(state_frames, 4, full=True)
    assert clusters.sizes[component - 1] == frames
    assert f"{clusters.covariances[component - 1][0, 0]:f}" == var0


def test_hrest_weight_floor_matches_htk(fixtures_dir, mix_root, tmp_path):
    """``HRest -i 2 -w 42000`` (floor 0.42) on HTK's MU 2 of its HRest L: the
    second update floors a weight and scales the other."""
    src = fixtures_dir / "hhed" / "diag" / "hrest_mu2"
    argv = ["-T", "1", "-C", "config/train.cfg", "-i", "2", "-w", "42000",
            "-S", "lists/train.scp",
            "-I", "labels/steps.mlf", "-H", str(src / "macros"), "-l", "L",
            "-M", str(tmp_path), str(src / "L")]
    buf = io.StringIO()
    with cwd(mix_root):
        run_hrest(argv, out=buf)
    ref = fixtures_dir / "hinit_mix" / "hrest_w42000_i2"
    ours = read_mmf([src / "macros", tmp_path / "L"])
    theirs = read_mmf([src / "macros", ref / "L"])
    weights = [m.weight for s in theirs["L"].states for m in s.streams[0].mixtures]
    assert min(weights) == pytest.approx(0.42, abs=1e-7)
    err = mixture_errors(ours, theirs, global_std(str(fixtures_dir / "train"), "diag"))
    assert err["trans"] <= TRANS_ATOL, err
    assert err["weight"] <= WEIGHT_ATOL, err
    assert err["mean"] <= MEAN_ATOL_SD, err
    assert err["var"] <= VAR_RTOL, err
    got = iteration_log_probs(buf.getvalue())
    want = iteration_log_probs((ref / "L.log").read_text())
    assert len(got) == len(want)
    np.testing.assert_allclose(got, want, rtol=2e-6, atol=0)
    # HRest's float32 arithmetic on mixtures is followed (gaitkit.train.hrest_mixture)
    assert (tmp_path / "L").read_bytes() == (ref / "L").read_bytes()
