"""`gaitkit prepare --config`: the recipe's [corpus]/[synthetic] settings as defaults."""
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.corpus import Manifest

RECIPE = """
[corpus]
joints = ["Spine", "LeftArm", "RightArm", "LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg"]
[synthetic]
takes = 2
styles = ["normal", "proud"]
seconds = 3.0
"""


def test_recipe_settings_are_the_defaults(tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text(RECIPE)
    out = tmp_path / "corpus"
    result = CliRunner().invoke(cli, ["prepare", "--synthetic", "--config", str(recipe),
                                      "-o", str(out)])
    assert result.exit_code == 0, result.output
    manifest = Manifest.read(out)
    assert manifest.joints == ("Spine", "LeftArm", "RightArm", "LeftUpLeg", "LeftLeg",
                               "RightUpLeg", "RightLeg")
    assert len(manifest.takes) == 4


def test_command_line_wins_over_the_recipe(tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text(RECIPE)
    out = tmp_path / "corpus"
    result = CliRunner().invoke(cli, ["prepare", "--synthetic", "--config", str(recipe),
                                      "--takes", "1", "--styles", "normal", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert len(Manifest.read(out).takes) == 1


def test_bad_recipe_is_a_usage_error(tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text("[corpus]\nfps = 'fast'\n")
    result = CliRunner().invoke(cli, ["prepare", "--synthetic", "--config", str(recipe),
                                      "-o", str(tmp_path / "c")])
    assert result.exit_code == 2
    assert "fps must be float" in result.output
