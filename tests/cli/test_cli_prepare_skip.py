"""gaitkit prepare skips by content (issue 15): an unchanged corpus is left
as it is, a changed input is prepared again and said so, and a corpus made
with other settings is refused unless --force."""
from __future__ import annotations

import json
import os
import shutil
import warnings

import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.recipe.prepare import PrepareConfig
from gaitkit.recipe.prepare_stamp import STAMP_NAME, check_corpus, prepare_record

WALKER = ["--synthetic", "--styles", "normal,proud", "--takes", "2", "--seconds", "4"]


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def ok(result):
    assert result.exit_code == 0, (result.output, result.exception)
    return result


def error(result, *texts):
    assert result.exit_code == 1, (result.output, result.exception)
    for t in texts:
        assert t in result.stderr, result.stderr
    assert "Traceback" not in result.output


def test_the_walker_prepared_again_is_left_as_it_is(tmp_path):
    out = tmp_path / "corpus"
    first = ok(run("prepare", *WALKER, "-o", out))
    assert "gaitkit prepare: a new corpus" in first.stdout
    stamp = json.loads((out / STAMP_NAME).read_text())
    assert stamp["settings"]["synthetic"]["takes"] == 2 and stamp["inputs"] == []
    before = (out / "manifest.json").stat().st_mtime_ns
    again = ok(run("prepare", *WALKER, "-o", out))
    assert again.stdout == (f"gaitkit prepare: {out} is up to date (the same inputs and "
                            "settings made it); nothing prepared (--force prepares it again)\n")
    assert (out / "manifest.json").stat().st_mtime_ns == before
    forced = ok(run("prepare", *WALKER, "-o", out, "--force"))
    assert "prepared again (--force); the inputs and settings were unchanged" in forced.stdout


def test_other_settings_are_refused_unless_forced(tmp_path):
    out = tmp_path / "corpus"
    ok(run("prepare", *WALKER, "-o", out))
    manifest = (out / "manifest.json").read_bytes()
    error(run("prepare", *WALKER, "--fps", "60", "-o", out),
          f"gaitkit: error: {out} holds a corpus prepared with other settings (",
          "synthetic.fps 30.0 -> 60.0", "give --force to overwrite it, or another -o folder")
    assert (out / "manifest.json").read_bytes() == manifest      # untouched
    res = ok(run("prepare", *WALKER, "--fps", "60", "-o", out, "--force"))
    assert "overwrote the corpus made with other settings (--force)" in res.stdout
    assert json.loads((out / "manifest.json").read_text())["frame_rate"] == pytest.approx(60.0)


def test_a_record_without_a_setting_added_since_matches_its_default(tmp_path):
    """A corpus prepared before a setting existed (here [corpus] heading) was
    made with what is now its default: it is still up to date; the setting
    at another value is a difference, named."""
    out = tmp_path / "corpus"
    ok(run("prepare", *WALKER, "-o", out))
    stamp = json.loads((out / STAMP_NAME).read_text())
    assert stamp["settings"].pop("heading") == "keep"
    (out / STAMP_NAME).write_text(json.dumps(stamp))
    assert "is up to date" in ok(run("prepare", *WALKER, "-o", out)).stdout
    record = prepare_record(PrepareConfig(heading="remove"),
                            synthetic=stamp["settings"]["synthetic"])
    with pytest.raises(UsageError, match=r"heading \"keep\" -> \"remove\""):
        check_corpus(out, record)


def test_bvh_inputs_are_compared_by_content(tmp_path):
    walker = tmp_path / "walker"
    ok(run("prepare", *WALKER, "--save-bvh", "-o", walker))
    takes = tmp_path / "takes"
    shutil.copytree(walker / "bvh", takes)
    out = tmp_path / "corpus"
    args = ("prepare", takes, "--test-pattern", "*_002", "-o", out)
    ok(run(*args))
    # a new time, the same bytes: nothing to do
    bvh = takes / "walk_normal_001.bvh"
    os.utime(bvh, ns=(1, 1))
    assert "is up to date" in ok(run(*args)).stdout
    # other bytes: prepared again, and said so
    bvh.write_text(bvh.read_text().rstrip("\n") + "\n\n")
    res = ok(run(*args))
    assert "the inputs changed since the corpus was made: prepared again" in res.stdout
    assert "is up to date" in ok(run(*args)).stdout
    # a lost parameter file is remade
    next((out / "param").iterdir()).unlink()
    assert "the corpus had lost files: prepared again" in ok(run(*args)).stdout


def test_a_corpus_without_a_record_is_not_overwritten(tmp_path):
    out = tmp_path / "corpus"
    ok(run("prepare", *WALKER, "-o", out))
    (out / STAMP_NAME).unlink()                  # as an older gaitkit left it
    error(run("prepare", *WALKER, "-o", out),
          "holds a corpus that has no record of its settings (prepared by an older gaitkit)")
    (out / STAMP_NAME).write_text("{not json")
    error(run("prepare", *WALKER, "-o", out), f"has a damaged {STAMP_NAME}")
    ok(run("prepare", *WALKER, "-o", out, "--force"))
    assert "is up to date" in ok(run("prepare", *WALKER, "-o", out)).stdout


def test_check_corpus_of_a_folder_without_a_corpus(tmp_path):
    record = prepare_record(PrepareConfig(), [])
    assert check_corpus(tmp_path / "nothing", record) == "new"
    (tmp_path / "manifest.json").write_text("{}")
    with pytest.raises(UsageError, match=r"has no record of its settings"):
        check_corpus(tmp_path, record)
    assert check_corpus(tmp_path, record, force=True) == "forced"


def test_prepare_then_prepare_again_then_train_retrains_nothing(tmp_path):
    out, models = tmp_path / "corpus", tmp_path / "models"
    ok(run("prepare", *WALKER, "-o", out))
    train = ("-q", "train", out, "-o", models, "--covariance", "diag", "--iterations", "1")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        ok(run(*train))
        # byte-identical files with new times (the forced full retrain)
        ok(run("prepare", *WALKER, "-o", out, "--force"))
        res = ok(run("train", out, "-o", models, "--covariance", "diag", "--iterations", "1"))
    assert "0 stage(s) run" in res.stdout
