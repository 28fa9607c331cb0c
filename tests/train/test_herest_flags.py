"""HERest's switches of a mixture recipe: ``-w``, ``-m``, ``-h``, ``-d``/``-o``/``-x``.

``-w`` is checked against HTK in ``test_mixture_parity.py`` (``mix4_w20000``)
and ``-m`` in ``test_train_drivers.py`` (a model with too few examples is
copied, the others match HTK); here ``-h`` (HTK's models are the same with
and without it when no adaptation transform is estimated, see
``tests/fixtures/hinit_mix/README.md``) and what ``--help`` lists.
"""
from __future__ import annotations

import io

import pytest
from click.testing import CliRunner

from gaitkit.cli.herest import run_herest
from gaitkit.cli.main import cli
from gaitkit.errors import UsageError
from gaitkit.htk.mmf import read_mmf
from gaitkit.train.herest import HERestOptions, run

from train_parity import global_std, model_errors, run_tool


def _herest(root, out_dir, extra):
    return run_tool(run_herest, root, ["-C", "config/train.cfg", *extra, "-S", "lists/train.scp",
                                       "-I", "labels/steps.mlf", "-H", "diag/hmm0/hmmdefs",
                                       "-M", str(out_dir), "lists/models.list"])


def test_speaker_mask_leaves_the_models_as_htk_does(fixtures_dir, tmp_path):
    root = str(fixtures_dir / "train")
    (tmp_path / "plain").mkdir()
    (tmp_path / "mask").mkdir()
    _herest(root, tmp_path / "plain", [])
    _herest(root, tmp_path / "mask", ["-h", "*_%%%%"])
    assert (tmp_path / "mask" / "hmmdefs").read_bytes() == \
        (tmp_path / "plain" / "hmmdefs").read_bytes()
    err = model_errors(read_mmf([tmp_path / "mask" / "hmmdefs"]),
                       read_mmf([fixtures_dir / "train" / "diag" / "hmm1" / "hmmdefs"]),
                       global_std(root, "diag"))
    assert err["mean"] <= 1e-4 and err["var"] <= 1e-3 and err["trans"] <= 1e-4, err


@pytest.mark.parametrize("switch, message", [
    (["-d", "hmms"], "-d is not supported by gaitkit: gaitkit loads the models from MMFs"),
    (["-o", "new"], "-o is not supported by gaitkit: gaitkit saves the models as MMFs"),
    (["-x", "mmf"], "-x is not supported by gaitkit: gaitkit loads the models from MMFs"),
    (["-u", "tmvwa"], r"unknown update flag\(s\) 'a'"),
])
def test_model_file_switches_and_adaptation_are_refused_by_name(switch, message):
    with pytest.raises(UsageError, match=message):
        run(HERestOptions.from_argv(switch + ["-H", "hmmdefs", "models.list", "a.htk"]),
            out=io.StringIO())


@pytest.mark.parametrize("tool, phrases", [
    ("herest", ["-w f mixture weight floor (f times MINMIX, 1e-5", "-m N minimum examples (3)",
                "-h s is HTK's speaker name mask", "Refused by name: -d and -x",
                "-o (saved as MMFs in -M)", "-u tmvw what to update"]),
    ("hinit", ["-w f mixture weight floor (f times MINMIX, 1e-5", "-u tmvw what to update"]),
    ("hrest", ["-w f mixture weight floor (f times MINMIX, 1e-5",
               "tmvw (w: the weights of mixture states)"]),
])
def test_help_lists_the_mixture_switches(tool, phrases):
    result = CliRunner().invoke(cli, [tool, "--help"])
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for phrase in phrases:
        assert phrase in text, phrase
