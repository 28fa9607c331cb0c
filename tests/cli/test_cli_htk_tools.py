"""The HTK tool commands through ``gaitkit``'s root group (click's CliRunner):
help and usage errors, exit codes, and errors that name the file and place."""
from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.htk.param import read_param, write_param

HTK_COMMANDS = ("hlist", "hcopy", "hcompv", "hinit", "hrest", "herest", "hhed", "hvite",
                "hresults", "hmgens")
MODELS = "diag/hmm4/hmmdefs"
TAKE = "param/USER_D_A/dataset-1_walk_old_002.htk"
TAKE_TRAIN = "param/USER_D_A/dataset-1_walk_active_001.htk"


def invoke(*argv):
    return CliRunner().invoke(cli, [str(a) for a in argv])


@pytest.fixture
def decode_dir(fixtures_dir, monkeypatch):
    monkeypatch.chdir(fixtures_dir / "decode")
    return fixtures_dir / "decode"


@pytest.fixture
def train_dir(fixtures_dir, monkeypatch):
    monkeypatch.chdir(fixtures_dir / "train")
    return fixtures_dir / "train"


@pytest.mark.parametrize("command", HTK_COMMANDS)
def test_help_and_no_arguments(command):
    r = invoke(command, "--help")
    assert r.exit_code == 0 and "Usage:" in r.output
    r = invoke(command)
    assert r.exit_code == 2 and "Usage:" in r.output


@pytest.mark.parametrize("command, argv, message", [
    ("herest", ["-u", "tmq", "lists/models.list"], "unknown update flag"),
    ("herest", ["-t", "-5", "lists/models.list"], "below its minimum"),
    ("herest", ["-t", "100", "50", "lists/models.list"], "-t takes 1 or 3 values"),
    ("herest", ["-Q", "lists/models.list"], "unknown or unsupported switch -Q"),
    ("hinit", ["-i", "x", "diag/proto"], "-i expects int, got 'x'"),
    ("hrest", ["-u", "tt", "diag/proto"], "a letter is repeated"),
    ("hcompv", ["-f", "-1", "diag/proto"], "below its minimum"),
    ("hvite", ["-o", "Q", "-w", "w", "-H", "m", "d", "l"], "unknown formatting letter(s) Q"),
    ("hvite", ["-H", "m", "d"], "expected at least 2 file argument(s), got 1"),
    ("hhed", ["-H", "m", "a", "b", "c"], "expected 2 file argument(s), got 3"),
    ("hmgens", ["-c", "1", "-H", "m", "l", "x"], "-c 1 (EM-based generation) is not supported"),
    ("hresults", ["-z"], "-z needs 1 value(s)"),
    ("hlist", ["-s", "5", "-e", "2", "x.htk"], "HList: -e 2 is before -s 5"),
    ("hlist", ["-p", "x.htk"], "HList: -p (audio playback) is not supported by gaitkit"),
    ("hlist", ["-F", "WAV", "x.htk"], "HList: source format WAV is not supported"),
    ("hcopy", ["-x", "L", "a", "b"], "HCopy: -x (label extraction) is not supported"),
    ("hcopy", ["-t", "5", "a", "b"], "HCopy: -t 5 is below its minimum 10"),
    ("hcopy", ["a", "+"], "HCopy: append file name expected after +"),
])
def test_usage_errors_exit_2_and_say_what_is_wrong(train_dir, command, argv, message):
    r = invoke(command, *argv)
    assert r.exit_code == 2, r.output
    assert message in r.output


def test_hlist_checks_e_only_against_an_earlier_s(train_dir):
    """As HList: ``-e 2 -s 5`` is not checked (-e came first); nothing is listed."""
    r = invoke("hlist", "-e", "2", "-s", "5", "-r", TAKE_TRAIN)
    assert r.exit_code == 0, r.output


def test_missing_output_folder_exits_1_naming_it(train_dir, tmp_path):
    r = invoke("herest", "-H", "diag/hmm0/hmmdefs", "-M", tmp_path / "nope", "-S",
               "lists/train.scp", "-I", "labels/steps.mlf", "lists/models.list")
    assert r.exit_code == 1
    assert f"gaitkit: error: HERest: output directory {tmp_path / 'nope'} does not exist" \
        in r.output


def test_hcompv_writes_the_flat_start_and_its_trace(train_dir, tmp_path):
    r = invoke("hcompv", "-T", "1", "-C", "config/train.cfg", "-f", "0.01", "-m", "-S",
               "lists/train.scp", "-M", tmp_path, "diag/proto")
    assert r.exit_code == 0, r.output
    assert "UpdatingMeans: Yes" in r.output
    assert (tmp_path / "proto").is_file() and (tmp_path / "vFloors").is_file()


def _broken_take(tmp_path, frame, value):
    pf = read_param(TAKE)
    path = tmp_path / f"broken_{frame}.htk"
    header = write_param(path, pf.data, pf.header.samp_period, pf.parm_kind)
    # the frame's bytes replaced on disk: write_param refuses NaN itself
    raw = bytearray(path.read_bytes())
    at = 12 + header.samp_size * frame
    raw[at:at + header.samp_size] = np.full(pf.dim, value, ">f4").tobytes()
    path.write_bytes(bytes(raw))
    return path


@pytest.mark.parametrize("value", [1e30, np.nan])
def test_hvite_without_beam_names_the_file_and_frame_no_token_survives(decode_dir, tmp_path,
                                                                        value):
    """Issue 15: no -t, a frame no state can output: a gaitkit error, exit 1 (was a
    TypeError formatting the beam None)."""
    path = _broken_take(tmp_path, 17, value)
    r = invoke("hvite", "-H", MODELS, "-i", tmp_path / "o.mlf", "-w", "lists/wdnet",
               "lists/dict", "lists/models.list", path)
    assert r.exit_code == 1, r.output
    assert "gaitkit: error:" in r.output
    assert str(path) in r.output and "frame 17" in r.output
    assert "Traceback" not in r.output
    assert not (tmp_path / "o.mlf").exists()


def test_hvite_with_beam_warns_and_goes_on_where_no_token_survives(decode_dir, tmp_path):
    """With -t the file is skipped with HVite's warning (HTK's behaviour), exit 0."""
    path = _broken_take(tmp_path, 17, 1e30)
    r = CliRunner().invoke(cli, ["hvite", "-t", "200", "-H", MODELS, "-i",
                                 str(tmp_path / "o.mlf"), "-w", "lists/wdnet", "lists/dict",
                                 "lists/models.list", str(path), TAKE])
    assert r.exit_code == 0, r.output
    assert f"no tokens survived to the end of the network for {path} (beam 200)" in r.stderr
    assert (tmp_path / "o.mlf").is_file()


def test_hresults_scores_hvite_output(decode_dir, tmp_path):
    out = tmp_path / "steps.mlf"
    r = invoke("hvite", "-H", MODELS, "-S", "lists/test.scp", "-i", out, "-w", "lists/wdnet",
               "lists/dict", "lists/models.list")
    assert r.exit_code == 0, r.output
    r = invoke("hresults", "-I", "labels/test_ref.mlf", "lists/models.list", out)
    assert r.exit_code == 0, r.output
    assert "SENT: %Correct=" in r.output and "WORD: %Corr=" in r.output
