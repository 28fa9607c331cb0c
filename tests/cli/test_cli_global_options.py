"""-v, -q and --debug before or after the command's name, added to every command once."""
import click
import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli import main
from gaitkit.cli.main import COMMANDS, GLOBAL_OPTIONS, HTK_TOOLS, GlobalOption, cli
from gaitkit.errors import HTKFormatError
from gaitkit.htk import param as P


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_takes_the_global_options(name):
    command = cli.get_command(click.Context(cli), name)
    names = {d for p in command.params for d in getattr(p, "opts", [])}
    wanted = {d for g in GLOBAL_OPTIONS for d in g.decls}
    if name in HTK_TOOLS:
        # HTK's letters stay HTK's (HRest -v is the variance floor)
        assert {"--verbose", "--quiet", "--debug"} <= names
        assert not {"-v", "-q"} & names
    else:
        assert wanted <= names


def test_debug_after_the_command_shows_the_traceback(tmp_path):
    (tmp_path / "bad.bvh").write_text("HIERARCHY\nROOT\n")
    plain = run("prepare", tmp_path / "bad.bvh", "-o", tmp_path / "c")
    assert plain.exit_code == 1 and "gaitkit: error: " in plain.stderr
    for args in (["--debug", "prepare", tmp_path / "bad.bvh", "-o", tmp_path / "c"],
                 ["prepare", tmp_path / "bad.bvh", "-o", tmp_path / "c", "--debug"]):
        result = run(*args)
        assert isinstance(result.exception, HTKFormatError), result.output
        assert "ROOT without a joint name" in str(result.exception)


def test_reconstruct_takes_debug_after_its_name():
    result = run("reconstruct", "--debug", "--help")
    assert result.exit_code == 0, result.output
    assert "--debug" in result.output


def _param(tmp_path):
    path = tmp_path / "a.htk"
    P.write_param(path, np.zeros((3, 2)), 333333, "USER")
    return path


@pytest.mark.parametrize("args", [["-v", "hlist", "{f}"], ["hlist", "--verbose", "{f}"]])
def test_verbose_anywhere_adds_the_time_taken(tmp_path, args):
    f = _param(tmp_path)
    result = run(*[str(f) if a == "{f}" else a for a in args])
    assert result.exit_code == 0, result.output
    assert result.stderr.startswith("gaitkit: hlist: ") and result.stderr.endswith(" s\n")
    quiet = run("hlist", f)
    assert quiet.stderr == ""


def test_quiet_after_the_command(tmp_path):
    result = run("prepare", "--synthetic", "--styles", "normal", "--takes", "1",
                 "--seconds", "4", "-o", tmp_path / "c", "-q")
    assert result.exit_code == 0, result.output
    assert result.output == ""
    loud = run("prepare", "--synthetic", "--styles", "normal", "--takes", "1",
               "--seconds", "4", "-o", tmp_path / "d")
    assert "gaitkit prepare: 1 take " in loud.output


def test_htk_tools_keep_their_own_short_switches(tmp_path):
    result = run("hlist", "-q", _param(tmp_path))
    assert result.exit_code == 2
    assert "-q" in result.output


def test_counts_add_up_and_one_entry_adds_an_option_everywhere(monkeypatch):
    seen = []
    lanes = GlobalOption(("--lanes",), {"type": int, "default": None,
                                        "help": "a made-up option."},
                         apply=lambda settings: seen.append(settings.get("lanes")))
    monkeypatch.setattr(main, "GLOBAL_OPTIONS", GLOBAL_OPTIONS + (lanes,))

    @click.group()
    @click.pass_context
    def root(ctx):
        ctx.ensure_object(dict)

    @root.command()
    @click.pass_context
    def probe(ctx):
        s = ctx.find_root().obj
        click.echo(f"lanes={s['lanes']} verbose={s['verbose']} debug={s['debug']}")

    main._with_global_options(root)
    main._with_global_options(probe)
    runner = CliRunner()
    out = runner.invoke(root, ["-v", "--lanes", "2", "probe", "-vv", "--debug"]).output
    assert out == "lanes=2 verbose=3 debug=True\n"
    out = runner.invoke(root, ["probe", "--lanes", "4"]).output
    assert out == "lanes=4 verbose=0 debug=False\n"
    assert seen[-1] == 4
    # added once, however often the group hands the command out
    main._with_global_options(probe)
    assert sum("--lanes" in p.opts for p in probe.params) == 1
