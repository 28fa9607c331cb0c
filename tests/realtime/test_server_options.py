"""One declaration of every reconstructor setting: CLI, OSC/stdin and recipe file agree.

The command-line options of ``reconstruct``, ``serve`` and ``demo``, the
``/gaitkit/config`` parser and the recipe file's check are all made from
``ReconstructorOptions``' field metadata; these tests hold them to it,
including a property test: a value one of them accepts, all accept.
"""
import click
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.cli.recipe import demo, reconstruct
from gaitkit.cli.serve import serve
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.realtime.options import SETTINGS, ReconstructorOptions, parse_value, toml_check
from gaitkit.recipe.config import default_config, load_config

COMMANDS = {"reconstruct": reconstruct, "serve": serve, "demo": demo}


def _option(command, name):
    for param in command.params:
        if param.name == name:
            return param
    raise AssertionError(f"{command.name} has no option for {name}")


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_setting_is_an_option_with_help_of_every_command(command):
    cmd = COMMANDS[command]
    for name, setting in SETTINGS.items():
        option = _option(cmd, name)
        assert option.opts[0] == "--" + name.replace("_", "-")
        assert option.help and option.help.startswith(setting.help)
        assert "[default: " in option.help
        if setting.choices:
            assert list(option.type.choices) == list(setting.choices)
        elif setting.kind in (int, float):
            assert option.type.setting is setting  # read and checked by the setting
    # every option of these commands has a help text (issue 15)
    for param in cmd.params:
        if isinstance(param, click.Option) and not param.hidden:
            assert param.help, f"{command} {param.opts[0]} has no help"


def test_defaults_toml_equals_the_fields_defaults():
    config = default_config()
    for name, setting in SETTINGS.items():
        section, key = setting.toml
        assert config[section][key] == setting.default, name
    assert ReconstructorOptions() == ReconstructorOptions(
        **{name: config[s.toml[0]][s.toml[1]] for name, s in SETTINGS.items()})


def test_the_deprecated_mlpg_alias_is_hidden_and_still_works(monkeypatch, tmp_path):
    seen = {}

    def fake(model_dir, input_bvh, output_bvh, **options):
        seen.update(options)
        return {"timing": {"frames": 0, "median_us": 0, "p99_us": 0, "replay_fps": 0,
                           "realtime_factor": 0}, "delay_frames": 0}

    monkeypatch.setattr("gaitkit.cli.recipe.reconstruct_file", fake)
    (tmp_path / "m").mkdir()
    (tmp_path / "in.bvh").write_text("")
    result = CliRunner().invoke(reconstruct, [str(tmp_path / "m"), str(tmp_path / "in.bvh"),
                                              "-o", str(tmp_path / "o.bvh"), "--mlpg", "full"])
    assert result.exit_code == 0, result.output
    assert seen["covariance"] == "full"
    assert "--mlpg is deprecated; use --covariance" in result.stderr
    assert "--mlpg" not in CliRunner().invoke(reconstruct, ["--help"]).output


@pytest.mark.parametrize("args, match", [
    (["--strategy", "fixed-lag"], "fixed-lag needs a lag of at least 1 frame"),
    (["--past", "1000000"], "past must be within 0..150 frames (the limit of this setting)"),
])
def test_serve_refuses_what_the_settings_refuse(args, match, tmp_path):
    result = CliRunner().invoke(serve, [str(tmp_path), *args])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert match in result.output


def test_serve_strategy_is_a_choice():
    assert list(_option(serve, "strategy").type.choices) == ["viterbi", "filter", "fixed-lag"]


# ------------------------------------------------------------ the three readers agree
def _cli_accepts(name, value) -> bool:
    setting = SETTINGS[name]
    if setting.kind is bool:
        return isinstance(value, bool)
    option = _option(serve, name)
    try:  # the command line gives text
        option.type.convert(value if isinstance(value, str) else repr(value), option, None)
    except click.BadParameter:
        return False
    return True


def _osc_accepts(name, value) -> bool:
    try:
        parse_value(name, value)
    except UsageError:
        return False
    return True


def _toml_accepts(name, value) -> bool:
    setting = SETTINGS[name]
    section, key = setting.toml
    try:
        toml_check(section, key, value)
        load_config(overrides={section: {key: value}})
    except (UsageError, GaitkitError):
        return False
    return True


def _values(name):
    setting = SETTINGS[name]
    if setting.kind is bool:
        return st.booleans()
    if setting.kind is str:
        return st.one_of(st.sampled_from(setting.choices),
                         st.text(alphabet="abcdefghijklmnopqrstuvwxyz-", min_size=1, max_size=10))
    span = setting.high - setting.low
    if setting.kind is int:
        return st.integers(int(setting.low) - 5, int(setting.high + max(5, span)))
    return st.floats(setting.low - 1, setting.high * 2, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(sorted(SETTINGS)).flatmap(lambda n: st.tuples(st.just(n), _values(n))))
def test_a_value_accepted_by_one_reader_is_accepted_by_all(case):
    name, value = case
    if isinstance(value, str) and value in SETTINGS[name].toml_extra:
        return  # network = "grammar": the recipe's offline decoding only (documented)
    verdicts = {"cli": _cli_accepts(name, value), "osc": _osc_accepts(name, value),
                "toml": _toml_accepts(name, value)}
    assert len(set(verdicts.values())) == 1, (name, value, verdicts)
    if verdicts["osc"]:
        # and the options object takes it, with the strategy that fits a lag
        fits = {"lag": {"strategy": "fixed-lag"} if value else {},
                "strategy": {"lag": 1} if value == "fixed-lag" else {}}.get(name, {})
        options = ReconstructorOptions(**fits, **{name: value})
        assert getattr(options, name) == parse_value(name, value)


def test_a_new_field_reaches_all_three_readers():
    """A setting declared once appears in the CLI, OSC and TOML readers (shown on a copy)."""
    from gaitkit.cli.options import cli_values, click_options
    from gaitkit.realtime import options as module

    extra = module.Setting(7, "A test setting.", low=0, high=9, toml=("synthesis", "extra"),
                           name="extra")
    patched = dict(SETTINGS, extra=extra)
    try:
        module.SETTINGS.clear()
        module.SETTINGS.update(patched)

        @click.command()
        @click_options()
        def cmd(**kwargs):
            click.echo(repr(cli_values(kwargs)))

        result = CliRunner().invoke(cmd, ["--extra", "3"])
        assert result.output.strip() == "{'extra': 3}"
        assert CliRunner().invoke(cmd, ["--extra", "10"]).exit_code == 2
        assert module.parse_value("extra", "4") == 4
        with pytest.raises(UsageError, match=r"extra must be within 0\.\.9"):
            module.parse_value("extra", 12.0)
        assert toml_check("synthesis", "extra", 5)
    finally:
        module.SETTINGS.clear()
        module.SETTINGS.update({k: v for k, v in patched.items() if k != "extra"})
