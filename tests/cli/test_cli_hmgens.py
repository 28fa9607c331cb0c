"""``gaitkit hmgens`` (click's CliRunner): durations from the transitions, text pdf
output, and usage errors.  The parity with HTS's HMGenS is in tests/synth."""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.hmgens import hmgens


@pytest.fixture
def synth_dir(fixtures_dir, monkeypatch):
    d = fixtures_dir / "synth"
    monkeypatch.chdir(d)          # the HMGenS command lines use relative paths
    return d


def test_cli_transition_durations_and_text_pdf(synth_dir, tmp_path):
    res = CliRunner().invoke(hmgens, ["-C", "hts/hmgens.cfg", "-p", "-M", str(tmp_path),
                                      "-H", "hts/hmm2/hmmdefs", "-I", "labels/test_ref.mlf",
                                      "lists/models.list", "dataset-1_walk_sad_002"])
    assert res.exit_code == 0, res.output
    par = np.loadtxt(tmp_path / "dataset-1_walk_sad_002.par")
    pdf = np.loadtxt(tmp_path / "dataset-1_walk_sad_002.par_pdf")
    assert par.shape[1] == 12 and pdf.shape == (2 * par.shape[0], 36)
    assert (tmp_path / "dataset-1_walk_sad_002.dur").exists()


def test_cli_errors(synth_dir, tmp_path):
    runner = CliRunner()
    res = runner.invoke(hmgens, ["-c", "1", "-H", "hts/hmm2/hmmdefs", "lists/models.list", "x"])
    assert res.exit_code == 2 and "not supported" in res.output
    res = runner.invoke(hmgens, ["-s", "lists/models.list", "x"])
    assert res.exit_code == 2 and "no model file given" in res.output
