"""Warnings on the command line: ``gaitkit: warning: ...``, one line, summaries of repeats."""
import sys
import types
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli import main
from gaitkit.errors import GaitkitWarning
from gaitkit.htk import param as P
from gaitkit.recipe import train
from gaitkit.recipe.train import Backend


def run(*args):
    return CliRunner().invoke(main.cli, [str(a) for a in args])


@pytest.fixture()
def slow_param(tmp_path):
    path = tmp_path / "slow.htk"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        P.write_param(path, np.zeros((4, 2)), 2_000_000, "USER")
    return path


def test_a_warning_is_one_readable_line(tmp_path, slow_param):
    result = run("hcopy", slow_param, tmp_path / "copy.htk")
    assert result.exit_code == 0, result.output
    assert result.stderr == ("gaitkit: warning: sample period above 1000000 x 100 ns (below "
                             "10 frames/s): gaitkit reads these parameter files, HTK 3.4.1's "
                             "tools refuse them\n")


def test_quiet_drops_warnings_and_debug_keeps_pythons_format(tmp_path, slow_param):
    assert run("hcopy", "--quiet", slow_param, tmp_path / "a.htk").stderr == ""
    debug = run("--debug", "hcopy", slow_param, tmp_path / "b.htk").stderr
    assert "GaitkitWarning: sample period above" in debug and ".py:" in debug


class ProbeOptions:
    """The options of a stand-in tool that warns once per state, as HRest does."""


def _run_probe(options, out=None):
    out.write("probe ran\n")
    for k, ridge in ((2, 0.005), (3, 0.02), (4, 0.01)):
        warnings.warn(f"HRest: R[{k}]: covariance regularised with {ridge:g} x variance "
                      "floor", GaitkitWarning, stacklevel=2)


@pytest.fixture()
def warning_tool(monkeypatch):
    """'gaitkit probe LOG': the gaitkit backend runs the stand-in tool as a stage."""
    import click

    @click.command("probe")
    @click.argument("log")
    def probe(log):
        Backend("gaitkit").run(ProbeOptions(), log)

    module = types.ModuleType("gaitkit_test_probe")
    module.probe = probe
    monkeypatch.setitem(train.GAITKIT_TOOLS, ProbeOptions, _run_probe)
    monkeypatch.setitem(sys.modules, "gaitkit_test_probe", module)
    monkeypatch.setitem(main.COMMANDS, "probe", ("gaitkit_test_probe", "probe", "Probe."))
    return module


def test_a_stage_keeps_every_warning_in_its_log_and_shows_one_line(tmp_path, warning_tool):
    log = tmp_path / "R.log"
    result = run("probe", log)
    assert result.exit_code == 0, result.output
    assert result.stderr == ("gaitkit: warning: HRest: R[2-4] (3 warnings): covariance "
                             "regularised with 0.005 to 0.02 x variance floor; all in "
                             f"{log}\n")
    assert log.read_text() == ("probe ran\n"
                               "warning: HRest: R[2]: covariance regularised with 0.005 x "
                               "variance floor\n"
                               "warning: HRest: R[3]: covariance regularised with 0.02 x "
                               "variance floor\n"
                               "warning: HRest: R[4]: covariance regularised with 0.01 x "
                               "variance floor\n")


def test_verbose_lists_the_warnings_behind_a_summary(tmp_path, warning_tool):
    result = run("probe", tmp_path / "R.log", "-v")
    lines = result.stderr.splitlines()
    assert lines[0].startswith("gaitkit: warning: HRest: R[2-4] (3 warnings)")
    assert lines[1:4] == [f"gaitkit:   HRest: R[{k}]: covariance regularised with {r} x "
                          "variance floor" for k, r in ((2, "0.005"), (3, "0.02"), (4, "0.01"))]
    assert lines[4].startswith("gaitkit: probe: ")
