"""``gaitkit prepare`` reports each left-out take once and counts in words."""
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.mocap import synthetic
from gaitkit.mocap.bvh import write_bvh


def test_a_left_out_take_is_reported_once_and_counts_agree(tmp_path):
    write_bvh(tmp_path / "long.bvh", synthetic.walk("normal", seconds=8.0, name="long"))
    # a second is too short for a complete step
    write_bvh(tmp_path / "short.bvh", synthetic.walk("normal", seconds=1.0, name="short"))
    result = CliRunner().invoke(cli, ["prepare", str(tmp_path / "long.bvh"),
                                      str(tmp_path / "short.bvh"), "-o", str(tmp_path / "c")])
    assert result.exit_code == 0, result.output
    everything = result.stdout + result.stderr
    assert everything.count("short") == 1, everything
    assert "gaitkit prepare: short: excluded: no complete step" in result.stderr
    assert "gaitkit prepare: 1 take (" in result.stdout
    assert "gaitkit prepare: 1 take left out (reasons above)" in result.stdout
