"""One command-line style (issue 15): tools/check_cli.py over every
command's --help, its rules on commands that break them, one error prefix
for click's own errors, and one argument order (MODEL_DIR CORPUS_DIR)."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from gaitkit.cli.errors import PrefixedErrors
from gaitkit.cli.htkargs import plain_help
from gaitkit.cli.main import cli

ROOT = Path(__file__).resolve().parents[2]


def _load_check_cli():
    spec = importlib.util.spec_from_file_location("check_cli", ROOT / "tools" / "check_cli.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


check_cli = _load_check_cli()


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


# -- tools/check_cli.py ------------------------------------------------------------
def test_every_command_follows_the_rules(capsys):
    assert check_cli.check() == []
    assert check_cli.main([]) == 0
    assert "every command's --help follows the rules" in capsys.readouterr().out


def _bad_group():
    @click.group(cls=PrefixedErrors)
    def root():
        """A root.

        Example: gaitkit good CORPUS_DIR
        """

    @root.command("good")
    @click.argument("model_dir")
    @click.argument("corpus_dir")
    @click.option("--covariance", type=click.Choice(["diag", "full"]), default="diag",
                  show_default=True, help="MLPG precisions.")
    def good(model_dir, corpus_dir, covariance):
        """Fine.

        Example: gaitkit good models corpus
        """

    @root.command("bad")
    @click.argument("corpus_dir")
    @click.argument("models")
    @click.option("--lag", type=int, default=0)
    @click.option("--states", type=int, default=None, help="States per model (5).")
    @click.option("--fps", type=float, default=None, help="Frame rate (default: the take's).")
    @click.option("--mlpg", "covariance", default=None, help="MLPG precisions.")
    def bad(corpus_dir, models, lag, states, fps, covariance):
        """Uses ``markup`` and :func:`roles`, and has no example."""

    @root.command("swapped")
    @click.argument("corpus_dir")
    @click.argument("model_dir")
    def swapped(corpus_dir, model_dir):
        """Example: gaitkit swapped corpus models"""
    return root


def test_check_cli_lists_each_rule_break():
    problems = check_cli.check(["good", "bad", "swapped"], root=_bad_group())
    assert not any(p.startswith("good:") for p in problems)
    wanted = [
        "bad: markup in --help: '``'",
        "bad: no example ('Example: gaitkit bad ...') in --help",
        "bad: argument MODELS should be MODEL_DIR",
        "bad: option --lag has no help text",
        "bad: option --states writes its default in the text",
        "bad: option --fps writes its default in the text",
        "swapped: arguments in the order CORPUS_DIR, MODEL_DIR; the rule is MODEL_DIR CORPUS_DIR",
        "one setting, 2 names: --covariance (good); --mlpg (bad)",
    ]
    for w in wanted:
        assert any(p.startswith(w) for p in problems), (w, problems)
    assert len(problems) == len(wanted)


def test_check_cli_exits_1_with_the_list(monkeypatch, capsys):
    monkeypatch.setattr(check_cli, "cli", _bad_group())
    monkeypatch.setattr(check_cli, "check",
                        lambda names, root=None, _c=check_cli.check: _c(names, root=_bad_group()))
    assert check_cli.main(["bad"]) == 1
    out, err = capsys.readouterr()
    assert "bad: option --lag has no help text" in out
    assert "check_cli: " in err and "problem(s)" in err


def test_plain_help_drops_rest_markup():
    assert plain_help("``gaitkit hvite``: over :func:`gaitkit.decode.hvite.run` "
                      "and :class:`~gaitkit.hmm.ModelSet`") == \
        "gaitkit hvite: over gaitkit.decode.hvite.run and gaitkit.hmm.ModelSet"


# -- one error prefix --------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["decode"], "gaitkit: error: Missing argument 'MODEL_DIR'."),
    (["--no-such-flag"], "gaitkit: error: No such option '--no-such-flag'"),
    (["no-such-command"], "gaitkit: error: No such command 'no-such-command'."),
    (["synthesise", ".", "-o", "x"], "gaitkit: error: give exactly one of --labels FILE or "
                                     "--steps LRLR..."),
    (["train", ".", "-o", "m", "--states", "0"], "gaitkit: error: Invalid value for "
                                                 "'--states'"),
])
def test_usage_errors_have_the_gaitkit_prefix_and_exit_2(args, message):
    res = run(*args)
    assert res.exit_code == 2, res.output
    assert message in res.stderr
    assert "Usage: " in res.stderr and "Try '" in res.stderr
    assert "Error: " not in res.stderr.replace("gaitkit: error: ", "")


def test_other_click_errors_have_the_prefix_and_exit_1():
    @click.group(cls=PrefixedErrors)
    def root():
        """Root."""

    @root.command("fail")
    def fail():
        raise click.ClickException("3 of 9 input lines were refused")
    res = CliRunner().invoke(root, ["fail"])
    assert res.exit_code == 1
    assert res.stderr == "gaitkit: error: 3 of 9 input lines were refused\n"


def test_an_htk_mirror_usage_error_has_the_prefix():
    res = run("hlist", "-s")
    assert res.exit_code == 2
    assert "gaitkit: error: " in res.stderr and "Error: " not in \
        res.stderr.replace("gaitkit: error: ", "")


# -- one argument order, one name per setting ---------------------------------------
@pytest.mark.parametrize("command", ["decode", "evaluate"])
def test_model_dir_comes_before_corpus_dir(command):
    res = run(command, "--help")
    assert res.exit_code == 0
    assert f"gaitkit {command} [OPTIONS] MODEL_DIR CORPUS_DIR" in res.stdout.replace(
        "Usage: cli", "Usage: gaitkit")


def test_synthesise_mlpg_is_the_old_name_of_covariance(tmp_path):
    res = run("synthesise", tmp_path, "--mlpg", "diag", "--steps", "LR", "-o", tmp_path / "w")
    assert "gaitkit: warning: --mlpg is deprecated; use --covariance" in res.stderr
    assert "--mlpg" not in run("synthesise", "--help").stdout


def test_decode_fixed_lag_needs_a_lag(tmp_path):
    res = run("decode", tmp_path, tmp_path, "--strategy", "fixed-lag")
    assert res.exit_code == 2
    assert "gaitkit: error: --strategy fixed-lag needs --lag N (N >= 1 frames of delay)" in \
        res.stderr


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    import warnings

    from gaitkit.errors import GaitkitWarning
    sys.path.insert(0, str(ROOT / "tests" / "recipe"))
    from tiny_recipe import tiny_recipe_fixture
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


@pytest.mark.parametrize("command", ["decode", "evaluate"])
def test_swapped_folders_get_a_hint(tiny, command):
    res = run(command, tiny.corpus, tiny.models)
    assert res.exit_code == 1, res.output
    assert (f"gaitkit: error: {tiny.corpus} is not a gaitkit model folder: hmmdefs is missing; "
            "it is a prepared corpus: are the corpus and model folder arguments swapped? "
            f"(gaitkit {command} MODEL_DIR CORPUS_DIR)") in res.stderr
