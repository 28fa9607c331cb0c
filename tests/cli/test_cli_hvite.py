"""``gaitkit hvite`` and ``gaitkit hresults`` (click's CliRunner): usage errors and
bad input named.  The parity with HTK's HVite and HResults is in tests/decode."""
from __future__ import annotations

import pytest
from click.testing import CliRunner

from gaitkit.cli.hresults import hresults
from gaitkit.cli.hvite import hvite
from gaitkit.errors import GaitkitError, HTKFormatError

MODELS = {"diag": "diag/hmm4/hmmdefs", "full": "full/hmm3/hmmdefs"}


@pytest.fixture
def decode_dir(fixtures_dir, monkeypatch):
    root = fixtures_dir / "decode"
    monkeypatch.chdir(root)
    return root


def test_hvite_usage_errors(decode_dir):
    runner = CliRunner()
    r = runner.invoke(hvite, ["-H", MODELS["diag"], "lists/dict", "lists/models.list"])
    assert r.exit_code == 2 and "give a word network with -w" in r.output
    r = runner.invoke(hvite, ["-o", "Q", "-w", "lists/wdnet", "-H", MODELS["diag"],
                              "lists/dict", "lists/models.list", "x.htk"])
    assert r.exit_code == 2 and "unknown formatting letter(s) Q" in r.output
    r = runner.invoke(hvite, ["-a", "-w", "lists/wdnet", "-H", MODELS["diag"],
                              "lists/dict", "lists/models.list"])
    assert r.exit_code == 2 and "exclude each other" in r.output


@pytest.mark.parametrize("argv, message", [
    (["-w", "lists/wdnet", "lists/dict", "lists/models.list", "param/none.htk"],
     "param/none.htk: cannot open"),
    (["-w", "lists/none", "lists/dict", "lists/models.list", "x.htk"],
     "lists/none: cannot open"),
    (["-a", "lists/dict", "lists/models.list", "param/USER_D_A/dataset-1_walk_old_002.htk"],
     "cannot find labels 'param/USER_D_A/dataset-1_walk_old_002.lab'"),
])
def test_hvite_bad_input_is_a_named_error(decode_dir, tmp_path, argv, message):
    r = CliRunner().invoke(hvite, ["-H", MODELS["diag"], "-i", str(tmp_path / "o.mlf"), *argv])
    assert r.exit_code != 0
    assert isinstance(r.exception, GaitkitError)
    assert message in str(r.exception)
    assert not (tmp_path / "o.mlf").exists()


def test_hresults_missing_reference_is_a_named_error(decode_dir):
    r = CliRunner().invoke(hresults, ["-I", "labels/none.mlf", "lists/models.list",
                                      "diag/hvite/steps.mlf"])
    assert isinstance(r.exception, HTKFormatError)
    assert "labels/none.mlf: cannot open" in str(r.exception)
