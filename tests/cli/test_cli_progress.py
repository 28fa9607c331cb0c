"""Honest progress (issue 15): evaluate's bar names the row being computed
and weighs rows by their cost; off a terminal progress is complete lines;
gaitkit demo prints each stage with its time."""
from __future__ import annotations

import io
import re
import sys
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner

from gaitkit.cli import recipe as cli_recipe
from gaitkit.cli.main import cli
from gaitkit.cli.progress import Progress
from gaitkit.errors import GaitkitWarning

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipe"))
from tiny_recipe import JOINTS, STYLES, TRAIN_OVERRIDES, tiny_recipe_fixture  # noqa: E402


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


@pytest.fixture(autouse=True)
def _quiet_regularisation():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        yield


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


class _Terminal(io.StringIO):
    def isatty(self):
        return True


# -- the helper ------------------------------------------------------------------
def test_lines_off_a_terminal_are_complete_and_weighted():
    out = io.StringIO()
    bar = Progress("evaluating", 10.0, stream=out, quiet=False)
    assert not bar.terminal
    bar.start("cheap row", 1.0)
    bar.start("dear row", 8.0)
    bar.start("last row", 1.0)
    bar.close()
    lines = out.getvalue().splitlines()
    assert out.getvalue().endswith("\n")
    shares = [re.match(r"evaluating: (.*) \((\d+)%, [\d.]+ s\)$", line).groups()
              for line in lines]
    # each line names the row now computed and the share of the work done before it
    assert shares == [("cheap row", "0"), ("dear row", "10"), ("last row", "90")]
    assert bar.position == 10.0


def test_the_bar_on_a_terminal_names_the_row_and_moves_by_weight():
    out = _Terminal()
    bar = Progress("evaluating", 10.0, stream=out, quiet=False)
    assert bar.terminal and bar.bar is not None
    bar.start("cheap row", 1.0)
    assert bar.bar.label == "evaluating: cheap row" and bar.bar.pos == 0
    bar.start("dear row", 8.0)
    assert bar.bar.label == "evaluating: dear row" and bar.bar.pos == 100
    bar.close()
    assert "evaluating: dear row" in out.getvalue()


def test_quiet_prints_nothing():
    out = io.StringIO()
    bar = Progress("training", 3, stream=out, quiet=True)
    bar.done("hcompv")
    bar.start("hinit-L")
    bar.close()
    assert out.getvalue() == ""


def test_done_counts_after_the_fact_and_takes_a_new_total():
    out = io.StringIO()
    bar = Progress("training", 4, stream=out, quiet=False)
    bar.done("proto", 2, total=8)
    bar.done("hcompv", 1)
    assert out.getvalue().splitlines() == [
        line for line in out.getvalue().splitlines() if line.startswith("training: ")]
    assert "training: hcompv done (38%" in out.getvalue()


# -- the commands ----------------------------------------------------------------
def test_the_row_costs_name_evaluates_own_rows(tiny):
    from gaitkit.recipe.evaluate import DEFAULT_CONDITIONS, evaluate
    result = evaluate(tiny.corpus, tiny.models, conditions=DEFAULT_CONDITIONS[:1],
                      baselines=True, gmr_components=2)
    baselines = [r["condition"] for r in result["rows"][1:]]
    assert baselines == cli_recipe._baseline_rows(4)
    named = {c for c, _ in DEFAULT_CONDITIONS} | set(baselines)
    assert set(cli_recipe._ROW_COST) <= named


def test_evaluate_names_each_row_on_its_own_line(tiny):
    res = run("evaluate", tiny.models, tiny.corpus, "--quick")
    assert res.exit_code == 0, res.output
    lines = [line for line in res.stderr.splitlines() if line.startswith("evaluating: ")]
    assert lines[0].startswith("evaluating: recipe defaults (0%")
    assert any(line.startswith("evaluating: mapping P20 C1 F0 (paper) (") for line in lines)
    assert any(line.startswith("evaluating: GMR baseline, 5 frames stacked (") for line in lines)
    # nothing glued onto a progress line, and the table on stdout starts clean
    assert not any("evaluating" in line[1:] for line in res.stderr.splitlines())
    assert res.stdout.startswith("condition")


def test_train_progress_lines_then_the_summary(tiny, tmp_path):
    res = run("train", tiny.corpus, "-o", tmp_path / "models", "--iterations", "1")
    assert res.exit_code == 0, res.output
    lines = res.stderr.splitlines()
    assert lines[0].startswith("training: hcompv done (")
    assert lines[-1].startswith("training: hmm1 done (")
    assert res.stdout.startswith("gaitkit train: ")


def test_demo_prints_each_stage_with_its_time(tmp_path):
    joints = ", ".join(f'"{j}"' for j in JOINTS)
    t = TRAIN_OVERRIDES["train"]
    recipe = tmp_path / "demo.toml"
    recipe.write_text(f"""
[corpus]
joints = [{joints}]

[synthetic]
takes = 2
seconds = 4.0

[train]
herest_iterations = {t["herest_iterations"]}
hinit_iterations = {t["hinit_iterations"]}
hrest_iterations = {t["hrest_iterations"]}

[evaluate]
baselines = false
""", encoding="utf-8")
    res = run("demo", tmp_path / "demo", "--config", recipe, "--styles", ",".join(STYLES),
              "--no-plots", "--view", "0")
    assert res.exit_code == 0, res.output
    stages = [re.match(r"gaitkit demo: (\w+) (\d+\.\d) s$", line)
              for line in res.stderr.splitlines() if line.startswith("gaitkit demo: ")]
    assert [m.group(1) for m in stages] == ["prepare", "train", "reconstruct", "evaluate",
                                            "plots"]
    quiet = run("-q", "demo", tmp_path / "demo", "--config", recipe, "--styles",
                ",".join(STYLES), "--no-plots", "--view", "0")
    assert quiet.exit_code == 0 and "gaitkit demo: " not in quiet.stderr
