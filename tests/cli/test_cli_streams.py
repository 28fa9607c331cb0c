"""``gaitkit hlist`` and ``gaitkit hcopy`` without ``click.get_text_stream``
(deprecated in Click 8.5, removed in Click 9)."""
import click
import numpy as np
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.htk import param as P


def _param_file(path):
    # seed 15: any small float data will do
    data = np.random.default_rng(15).normal(size=(4, 3)).astype(np.float32)
    P.write_param(path, data, 333333, "USER")
    return data


def test_hlist_and_hcopy_run_without_click_stream_helpers(tmp_path, monkeypatch):
    # Click 9 has no get_text_stream: the commands must not need it
    monkeypatch.delattr(click, "get_text_stream", raising=False)
    monkeypatch.delattr(click, "get_binary_stream", raising=False)
    src, dst = tmp_path / "a.htk", tmp_path / "b.htk"
    data = _param_file(src)
    listed = CliRunner().invoke(cli, ["hlist", "-h", str(src)])
    assert listed.exit_code == 0, listed.output
    assert "Num Samples:   4" in listed.output
    copied = CliRunner().invoke(cli, ["hcopy", "-A", str(src), str(dst)])
    assert copied.exit_code == 0, copied.output
    assert copied.output.startswith("HCopy -A ")
    np.testing.assert_array_equal(P.read_param(dst).data, data)
