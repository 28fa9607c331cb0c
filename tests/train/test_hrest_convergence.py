"""HRest's stopping test sees HTK's single-precision average (issue 12).

Fixture ``tests/fixtures/train/hrest54`` (README there): a 4-emitting-state
diagonal model with a skip (state 2 -> 4), USER_D_A with 54 dims (the 63-dim
fixture takes without the Spine columns), ``HRest -i 10 -e 0.001`` from
HTK's own HInit models.  HTK adds the segments' log probabilities in
float32 (``LogFloat``), whose ulp at 2700 is 2.4e-4: the epsilon of 1e-3 is
four ulps, so the stopping iteration depends on that rounding.
"""
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from gaitkit.cli.hcompv import run_hcompv
from gaitkit.cli.hrest import run_hrest
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.param import read_param, write_param
from train_parity import iteration_log_probs, model_errors, run_tool

TRAIN = Path(__file__).resolve().parents[1] / "fixtures" / "train"
CASE = TRAIN / "hrest54"
#: The columns kept from each block (statics, deltas, accelerations) of the
#: 63-dim fixture files: all but the first joint (Spine, 3 columns).
KEEP = [c for block in range(3) for c in range(block * 21 + 3, block * 21 + 21)]
#: float32 ulp of the averages (2048 <= |x| < 4096).
ULP = 2.0 ** -12


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """A folder laid out as the one HTK ran in (commands in the README)."""
    root = tmp_path_factory.mktemp("hrest54")
    for sub in ("config", "labels"):
        shutil.copytree(TRAIN / sub, root / sub)
    for sub in ("hcompv", "hinit", "hrest"):
        shutil.copytree(CASE / sub, root / sub)
    shutil.copy(CASE / "proto", root / "proto")
    (root / "lists").mkdir()
    shutil.copy(CASE / "train54.scp", root / "lists" / "train54.scp")
    out = root / "param" / "USER_D_A_54"
    out.mkdir(parents=True)
    for path in sorted((TRAIN / "param" / "USER_D_A").iterdir()):
        p = read_param(path)
        write_param(out / path.name, p.data[:, KEEP], p.header.samp_period, "USER_D_A")
    return root


def test_the_derived_files_are_htks_input(root, tmp_path):
    """gaitkit's HCompV on the derived files gives HTK's vFloors: the same data."""
    run_tool(run_hcompv, root, ["-C", "config/train.cfg", "-f", "0.01", "-m", "-S",
                                "lists/train54.scp", "-M", str(tmp_path), "proto"])
    head = "~o <VecSize> 54 <USER_D_A> <DiagC>\n"
    (tmp_path / "ours").write_text(head + (tmp_path / "vFloors").read_text())
    ours = read_mmf([str(tmp_path / "ours")]).var_floor()
    theirs = read_mmf([str(root / "hcompv" / "macros")]).var_floor()
    np.testing.assert_allclose(ours, theirs, rtol=1e-5, atol=0)


def _stop(text):
    return re.search(r"Estimation (converged|aborted) at iteration (\d+)", text).groups()


@pytest.mark.parametrize("model", ["L", "R"])
def test_hrest_stops_where_htk_stops(root, model, tmp_path):
    ref_log = (root / "hrest" / f"{model}.log").read_text()
    log = run_tool(run_hrest, root, ["-T", "1", "-C", "config/train.cfg", "-i", "10", "-e",
                                     "0.001", "-S", "lists/train54.scp", "-I",
                                     "labels/steps.mlf", "-H", "hcompv/macros", "-l", model,
                                     "-M", str(tmp_path), f"hinit/{model}"])
    assert _stop(log) == _stop(ref_log)
    ref, got = iteration_log_probs(ref_log), iteration_log_probs(log)
    assert len(got) == len(ref)
    # before any update the model is HTK's own: the float32 sum gives HTK's
    # printed average exactly (a float64 sum rounded once is an ulp off for R)
    assert got[0] == ref[0]
    # later, HTK's float32 accumulators move its models by a few ulps of
    # the average per iteration
    np.testing.assert_allclose(got, ref, rtol=0, atol=5 * ULP)
    ours = read_mmf([str(root / "hcompv" / "macros"), str(tmp_path / model)])
    theirs = read_mmf([str(root / "hcompv" / "macros"), str(root / "hrest" / model)])
    sd = np.sqrt(theirs.var_floor() / 0.01)
    err = model_errors(ours, theirs, sd)
    assert err["trans"] <= 1e-3 and err["mean"] <= 1e-3 and err["var"] <= 1e-2, err


def test_float32_average_differs_from_float64_here(root):
    """Why the emulation is needed: HTK's first R average is the float32
    running sum of the segments' log probabilities, not their float64 mean
    rounded to float32."""
    from gaitkit.htk.label import read_mlf
    from gaitkit.train.forward_backward import Composite, GaussianScorer, forward_backward
    from gaitkit.train.segments import extract_segments
    ms = read_mmf([str(root / "hcompv" / "macros"), str(root / "hinit" / "R")])
    hmm = ms["R"]
    mlf = read_mlf(root / "labels" / "steps.mlf")
    e = len(hmm.states)
    segs = []
    for line in (root / "lists" / "train54.scp").read_text().split():
        p = read_param(root / line)
        name = os.path.splitext(os.path.basename(line))[0] + ".lab"
        labels = mlf.first_match(name).transcription.labels
        segs += extract_segments(p.data, labels, "R", p.header.samp_period, e)
    scorer = GaussianScorer([s.gaussian for s in hmm.states])
    comp = Composite([hmm], [np.arange(e)])
    probs = [forward_backward(comp, scorer.log_likelihoods(x.astype(np.float64))).log_prob
             for x in segs]
    total32 = np.float32(0.0)
    for p in probs:
        total32 = np.float32(total32 + np.float32(p))
    ref = iteration_log_probs((root / "hrest" / "R.log").read_text())[0]
    assert f"{np.float32(total32 / np.float32(len(probs))):10.5f}" == f"{ref:10.5f}"
    assert f"{np.float32(np.mean(probs)):10.5f}" != f"{ref:10.5f}"
