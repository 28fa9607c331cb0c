"""The recipe's gaitkit backend runs every HTK tool mirror from its typed options.

``Backend("gaitkit").run("hvite", ...)`` once raised AttributeError: the
backend looked up ``gaitkit.cli.<tool>.run_<tool>`` and three CLI modules
named theirs ``run``.  The backend now calls the library functions from
the options' type; these tests run each tool the HTK backend knows through
it and compare the log with the command's own output.
"""
from __future__ import annotations

import ast
from dataclasses import replace
from pathlib import Path

import pytest
from click.testing import CliRunner

import gaitkit.recipe
from gaitkit.cli.main import cli
from gaitkit.decode.hvite import HViteOptions
from gaitkit.decode.results import HResultsOptions
from gaitkit.errors import UsageError
from gaitkit.htk.label import read_mlf
from gaitkit.recipe.train import _HTK_NAMES, GAITKIT_TOOLS, Backend
from gaitkit.synth.hmgens import HMGenSOptions

MODELS = "diag/hmm4/hmmdefs"


def test_every_htk_tool_but_hparse_has_a_gaitkit_mirror():
    mirrored = {options.TOOL.lower() for options in GAITKIT_TOOLS}
    assert mirrored == set(_HTK_NAMES) - {"hparse"}
    for options, run in GAITKIT_TOOLS.items():
        assert run.__name__ == "run" and run.__module__.startswith("gaitkit.")
        assert not run.__module__.startswith("gaitkit.cli")


def test_gaitkit_backend_runs_hvite_and_hresults(fixtures_dir, monkeypatch, tmp_path):
    monkeypatch.chdir(fixtures_dir / "decode")
    backend = Backend("gaitkit")
    out = tmp_path / "steps.mlf"
    hvite = HViteOptions(trace=1, macro_files=(MODELS,), scripts=("lists/test.scp",),
                         out_mlf=str(out), word_network="lists/wdnet", dict_file="lists/dict",
                         hmm_list="lists/models.list")
    backend.run(hvite, tmp_path / "hvite.log")
    cli_out = tmp_path / "cli.mlf"
    r = CliRunner().invoke(cli, ["hvite", *replace(hvite, out_mlf=str(cli_out)).to_argv()])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "hvite.log").read_text() == r.output
    assert read_mlf(out).immediate().keys() == read_mlf(cli_out).immediate().keys()
    hresults = HResultsOptions(mlfs=("labels/test_ref.mlf",), label_list="lists/models.list",
                               rec_files=(str(out),))
    backend.run(hresults, tmp_path / "hresults.log")
    r = CliRunner().invoke(cli, ["hresults", *hresults.to_argv()])
    assert r.exit_code == 0, r.output
    log = (tmp_path / "hresults.log").read_text()
    assert "SENT: %Correct=" in log
    # the report's date line differs by the second at most
    strip = [line for line in log.splitlines() if "Date:" not in line]
    assert strip == [line for line in r.output.splitlines() if "Date:" not in line]


def test_gaitkit_backend_runs_hmgens(fixtures_dir, monkeypatch, tmp_path):
    monkeypatch.chdir(fixtures_dir / "synth")
    options = HMGenSOptions(trace=1, configs=("hts/hmgens.cfg",), state_align=True,
                            frame_period=333333.0, macro_files=("hts/hmm2/hmmdefs",),
                            mlfs=("hts/align/states.mlf",), label_ext="rec",
                            out_dir=str(tmp_path), hmm_list="lists/models.list",
                            label_files=("hts/cmp/dataset-1_walk_old_002",))
    Backend("gaitkit").run(options, tmp_path / "hmgens.log")
    assert "Generation complete" in (tmp_path / "hmgens.log").read_text()
    assert any(p.name.startswith("dataset-1_walk_old_002.") for p in tmp_path.iterdir())


def test_gaitkit_backend_refuses_command_lines_and_unknown_options(tmp_path):
    backend = Backend("gaitkit")
    with pytest.raises(UsageError, match="HParse command lines run with the HTK backend only"):
        backend.run_command("hparse", ["grammar", "wdnet"], tmp_path / "hparse.log")
    with pytest.raises(UsageError, match="gaitkit has no mirror taking dict"):
        backend.run({}, tmp_path / "x.log")


def test_the_recipe_never_imports_the_cli_nor_builds_modules_by_name():
    for path in Path(gaitkit.recipe.__file__).parent.glob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith("gaitkit.cli"), (path, node.lineno)
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith("gaitkit.cli") for a in node.names), path
            elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                assert node.func.id != "__import__", (path, node.lineno)
