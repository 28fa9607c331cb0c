"""The trainer drivers called with typed options: HERest -p shards merge to the
single-process result, HCompV segments, errors that name what is wrong.

The command lines (flag parsing, click) are tested in ``tests/cli``.
"""
from __future__ import annotations

import io

import numpy as np
import pytest

from gaitkit.errors import GaitkitError, GaitkitWarning
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.param import parse_kind, write_param
from gaitkit.train import hcompv, herest, hinit
from gaitkit.train.hcompv import HCompVOptions
from gaitkit.train.herest import HERestOptions
from gaitkit.train.hinit import HInitOptions

from train_parity import cwd, global_std, model_errors


def run_in(root, tool, options):
    """Run a tool's library function from `root`; return its trace text."""
    out = io.StringIO()
    with cwd(root):
        assert tool.run(options, out=out) == 0
    return out.getvalue()


COMMON = dict(configs=("config/train.cfg",), mlfs=("labels/steps.mlf",),
              macro_files=("diag/hmm0/hmmdefs",), hmm_list="lists/models.list")


@pytest.fixture(scope="module")
def root(fixtures_dir):
    return str(fixtures_dir / "train")


def _scripts(root, tmp_path):
    with open(f"{root}/lists/train.scp") as f:
        files = f.read().split()
    a, b = tmp_path / "a.scp", tmp_path / "b.scp"
    a.write_text("\n".join(files[:10]) + "\n")
    b.write_text("\n".join(files[10:]) + "\n")
    return str(a), str(b)


def test_parallel_shards_merge_to_single_run(root, tmp_path):
    single = tmp_path / "single"
    single.mkdir()
    run_in(root, herest, HERestOptions(**COMMON, scripts=("lists/train.scp",),
                                       out_dir=str(single)))
    shards = tmp_path / "shards"
    shards.mkdir()
    a, b = _scripts(root, tmp_path)
    for k, scp in ((1, a), (2, b)):
        run_in(root, herest, HERestOptions(**COMMON, parallel=k, scripts=(scp,),
                                           out_dir=str(shards)))
    merged = tmp_path / "merged"
    merged.mkdir()
    log = run_in(root, herest, HERestOptions(
        **COMMON, trace=1, parallel=0, out_dir=str(merged),
        data_files=(str(shards / "HER1.acc"), str(shards / "HER2.acc"))))
    assert "average log prob per frame = 1.809481e+02" in log
    err = model_errors(read_mmf([str(merged / "hmmdefs")]), read_mmf([str(single / "hmmdefs")]),
                       global_std(root, "diag"))
    assert err["trans"] <= 1e-12 and err["mean"] <= 1e-9 and err["var"] <= 1e-9


def test_hcompv_segment_label_and_constant_data(root, tmp_path):
    log = run_in(root, hcompv, HCompVOptions(
        trace=1, segment_label="L", mlfs=("labels/steps.mlf",), update_means=True,
        scripts=("lists/train.scp",), out_dir=str(tmp_path), model="diag/proto"))
    assert "Segment Label: L" in log
    ms = read_mmf([str(tmp_path / "proto")])
    assert ms["proto"].states[0].gaussian.mean.shape == (63,)


def test_hcompv_refuses_constant_dimension(tmp_path):
    data = np.zeros((20, 2), dtype=np.float32)
    data[:, 0] = np.arange(20)
    write_param(tmp_path / "c.htk", data, 333333, parse_kind("USER"))
    (tmp_path / "proto").write_text(
        "~o <VecSize> 2 <USER> <DiagC>\n~h \"proto\"\n<BeginHMM>\n<NumStates> 3\n<State> 2\n"
        "<Mean> 2\n 0 0\n<Variance> 2\n 1 1\n<TransP> 3\n 0 1 0\n 0 0.5 0.5\n 0 0 0\n<EndHMM>\n")
    with pytest.raises(GaitkitError, match="zero variance"):
        run_in(str(tmp_path), hcompv, HCompVOptions(out_dir=str(tmp_path), model="proto",
                                                    data_files=("c.htk",)))


def test_missing_output_directory(root, tmp_path):
    with pytest.raises(GaitkitError, match="does not exist"):
        run_in(root, herest, HERestOptions(**COMMON, out_dir=str(tmp_path / "nope"),
                                           scripts=("lists/train.scp",)))


def test_failed_run_leaves_previous_models(root, tmp_path):
    previous = (tmp_path / "hmmdefs")
    previous.write_text("previous\n")
    bad = tmp_path / "bad.htk"
    bad.write_bytes(b"\x00\x00")
    with pytest.raises(GaitkitError):
        run_in(root, herest, HERestOptions(**COMMON, out_dir=str(tmp_path),
                                           data_files=(str(bad),)))
    assert previous.read_text() == "previous\n"


def test_hinit_too_few_segments(root, tmp_path):
    # active_001 has 3 L steps
    with pytest.raises(GaitkitError,
                       match=r"only 3 training segments of label 'L' \(at least 4 needed"):
        run_in(root, hinit, HInitOptions(
            min_segments=4, configs=("config/train.cfg",), mlfs=("labels/steps.mlf",),
            macro_files=("diag/hcompv/macros",), segment_label="L", out_dir=str(tmp_path),
            model="diag/proto", data_files=("param/USER_D_A/dataset-1_walk_active_001.htk",)))


def test_herest_copies_models_with_too_few_examples(root, tmp_path):
    with pytest.warns(GaitkitWarning, match=r"UpdateModels: L\[1\] copied: only 135 egs"):
        run_in(root, herest, HERestOptions(**COMMON, min_examples=140,
                                           scripts=("lists/train.scp",), out_dir=str(tmp_path)))
    ours = read_mmf([str(tmp_path / "hmmdefs")])
    before = read_mmf([f"{root}/diag/hmm0/hmmdefs"])
    after = read_mmf([f"{root}/diag/hmm1/hmmdefs"])
    assert (ours["L"].states[0].gaussian.mean == before["L"].states[0].gaussian.mean).all()
    err = model_errors({"R": ours["R"]}, type(after)(after.options, {"R": after["R"]}, {}),
                       global_std(root, "diag"))
    assert err["mean"] <= 1e-4
