"""Evaluate's rows, leave-one-style-out's folds and prepare's takes as Dask tasks.

The same tables and files as in process, byte for byte (the timing
columns aside: they are measured where a row ran); errors that name the
row, fold or file and the worker; nothing half-written.  Skips when the
``cluster`` extra (dask.distributed) is not installed; ``.ci/run``
installs it.
"""
from __future__ import annotations

import filecmp
import json
import re
import warnings

import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.errors import GaitkitError, GaitkitWarning, HTKFormatError
from gaitkit.recipe.cluster import DaskEngine
from gaitkit.recipe.evaluate import DEFAULT_CONDITIONS, QUICK_CONDITIONS, evaluate
from gaitkit.recipe.loso import TIMING_KEYS, leave_one_style_out
from gaitkit.recipe.prepare import PrepareConfig, prepare_corpus
from tiny_recipe import INPUT_JOINTS, JOINTS, OUTPUT_JOINTS, TRAIN_OVERRIDES, train_config

distributed = pytest.importorskip(
    "distributed", reason="the cluster extra (pip install 'gaitkit[cluster]') is not installed")

#: a few reconstructor rows (P, F and shrinkage among them) and the baselines
ROWS = DEFAULT_CONDITIONS[:4] + tuple(c for c in DEFAULT_CONDITIONS
                                      if c[0] in ("mapping P5", "mapping shrinkage 1"))


@pytest.fixture(scope="module")
def local2():
    with DaskEngine(workers=2, timeout=30) as engine:
        yield engine


def _untimed(obj):
    """`obj` without the measured timing figures, as canonical JSON."""
    def strip(o):
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k not in TIMING_KEYS}
        if isinstance(o, list):
            return [strip(v) for v in o]
        return o
    return json.dumps(strip(obj), sort_keys=True)


def _quiet_warnings():
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    warnings.simplefilter("ignore", GaitkitWarning)     # tiny corpus: regularised states
    return ctx


# ------------------------------------------------------------------ evaluate rows

def test_rows_on_two_workers_give_the_in_process_table_in_table_order(tiny, local2):
    ref = evaluate(tiny.corpus, tiny.models, conditions=ROWS)
    finished = []
    got = evaluate(tiny.corpus, tiny.models, conditions=ROWS, engine=local2,
                   finished=finished.append)
    assert [r["condition"] for r in got["rows"]] == [r["condition"] for r in ref["rows"]]
    assert _untimed(got) == _untimed(ref)
    assert sorted(finished) == sorted(r["condition"] for r in ref["rows"])
    assert all(r["median_us"] > 0 for r in got["rows"] if "median_us" in r)


def test_a_failing_row_names_the_row_and_the_worker(tiny, local2):
    bad = ROWS[:1] + (("mapping P-1", {"past": -1}),)
    with pytest.raises(GaitkitError, match=r"row 'mapping P-1' on worker tcp://127\.0\.0\.1:\d+: "):
        evaluate(tiny.corpus, tiny.models, conditions=bad, baselines=False, engine=local2)


def test_evaluate_command_on_workers_writes_the_in_process_table(tiny, tmp_path):
    out = {}
    for how, extra in (("in", []), ("dask", ["--workers", "2"])):
        path = tmp_path / f"{how}.json"
        res = CliRunner().invoke(cli, ["evaluate", str(tiny.models), str(tiny.corpus),
                                       "--quick", "--json", str(path)] + extra)
        assert res.exit_code == 0, res.output
        out[how] = (json.loads(path.read_text()), res.stderr)
    assert _untimed(out["dask"][0]) == _untimed(out["in"][0])
    # one bar over all the rows: each row's line once, as it finished
    lines = [line for line in out["dask"][1].splitlines() if line.startswith("evaluating: ")]
    names = [re.match(r"evaluating: (.*) done \(\d+%, [\d.]+ s\)$", line).group(1)
             for line in lines]
    assert sorted(names) == sorted(r["condition"] for r in out["in"][0]["rows"])
    assert len(QUICK_CONDITIONS) + 4 == len(names)


# ------------------------------------------------------------------ leave one style out

@pytest.fixture(scope="module")
def loso_in_process(tiny, tmp_path_factory):
    work = tmp_path_factory.mktemp("loso") / "in-process"
    ctx = _quiet_warnings()
    try:
        summary = leave_one_style_out(tiny.corpus, work, train_config(), conditions=ROWS[:2])
    finally:
        ctx.__exit__(None, None, None)
    return work, summary


def test_folds_on_two_workers_give_the_in_process_models_and_table(tiny, loso_in_process,
                                                                 local2, tmp_path):
    ref_dir, ref = loso_in_process
    finished = []
    got = leave_one_style_out(tiny.corpus, tmp_path / "loso", train_config(),
                              conditions=ROWS[:2], engine=local2, finished=finished.append)
    assert got["folds"] == ref["folds"] == ["normal", "proud", "tired"]
    assert sorted(finished) == ref["folds"]
    # the warnings name the fold folders' files
    assert _untimed(got).replace(str(tmp_path / "loso"), "<work>") == \
        _untimed(ref).replace(str(ref_dir), "<work>")
    assert (tmp_path / "loso" / "results.txt").read_bytes() == \
        (ref_dir / "results.txt").read_bytes()
    for style in ref["folds"]:
        assert (tmp_path / "loso" / style / "models" / "hmmdefs").read_bytes() == \
            (ref_dir / style / "models" / "hmmdefs").read_bytes()
        fold = json.loads((tmp_path / "loso" / style / "results.json").read_text())
        assert fold["test_takes"] == [f"walk_{style}_001", f"walk_{style}_002"]


def test_a_failing_fold_names_the_fold_and_the_worker_and_writes_no_summary(tiny, local2,
                                                                         tmp_path):
    # a fold folder whose param/ is not the corpus' link: that fold refuses to run
    (tmp_path / "loso" / "proud" / "corpus" / "param").mkdir(parents=True)
    with pytest.raises(GaitkitError, match=r"fold 'proud' on worker tcp://127\.0\.0\.1:\d+: "
                                           r".*param exists and is not a link"):
        leave_one_style_out(tiny.corpus, tmp_path / "loso", train_config(),
                            conditions=ROWS[:1], baselines=False, engine=local2)
    assert not (tmp_path / "loso" / "results.json").exists()
    assert not (tmp_path / "loso" / "results.txt").exists()


def test_evaluate_loso_command_on_workers(tiny, loso_in_process, tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text("[train]\n" + "".join(f"{k} = {v}\n"
                                            for k, v in TRAIN_OVERRIDES["train"].items()))
    res = CliRunner().invoke(cli, ["evaluate", str(tiny.models), str(tiny.corpus), "--loso",
                                   "--loso-dir", str(tmp_path / "loso"), "--styles",
                                   "proud,tired", "--quick", "--config", str(recipe),
                                   "--workers", "2", "--text", str(tmp_path / "loso.txt")])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "loso.txt").read_text()
    assert text.startswith("leave one style out: mean over 2 folds (proud, tired)")
    assert sorted(re.findall(r"leave one style out: fold (\w+) done", res.stderr)) == \
        ["proud", "tired"]
    # the folds' models are those of the in-process run (the same recipe)
    ref_dir, _ = loso_in_process
    assert (tmp_path / "loso" / "tired" / "models" / "hmmdefs").read_bytes() == \
        (ref_dir / "tired" / "models" / "hmmdefs").read_bytes()


# ------------------------------------------------------------------ prepare

def _prepare_config(**kw):
    return PrepareConfig(test_pattern="*_002", joints=JOINTS, input_joints=INPUT_JOINTS,
                         output_joints=OUTPUT_JOINTS, **kw)


def _same_tree(a, b):
    cmp = filecmp.dircmp(a, b)
    assert not cmp.left_only and not cmp.right_only, (cmp.left_only, cmp.right_only)
    for name in cmp.common_files:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    for sub in cmp.common_dirs:
        _same_tree(a / sub, b / sub)


@pytest.fixture(scope="module")
def prepared_in_process(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("prepare") / "in-process"
    prepare_corpus([tiny.corpus / "bvh"], out, _prepare_config(save_bvh=True))
    return out


@pytest.mark.parametrize("ship_data", [False, True])
def test_prepare_on_two_workers_writes_the_in_process_corpus(tiny, prepared_in_process, local2,
                                                            tmp_path, ship_data):
    seen = []
    prepare_corpus([tiny.corpus / "bvh"], tmp_path / "c", _prepare_config(save_bvh=True),
                   engine=local2, ship_data=ship_data,
                   progress=lambda done, total, name, status, msg: seen.append((done, total)))
    _same_tree(prepared_in_process, tmp_path / "c")
    assert [d for d, _ in seen] == [1, 2, 3, 4, 5, 6] and {t for _, t in seen} == {6}


def test_an_unreadable_take_names_the_file_or_is_skipped_alike(tiny, local2, tmp_path):
    bvh = tmp_path / "bvh"
    bvh.mkdir()
    for f in sorted((tiny.corpus / "bvh").iterdir())[:3]:
        (bvh / f.name).write_bytes(f.read_bytes())
    (bvh / "walk_zz_bad_001.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    with pytest.raises(HTKFormatError, match=r"walk_zz_bad_001\.bvh:\d+.* \(read on worker "
                                             r"tcp://127\.0\.0\.1:\d+\)"):
        prepare_corpus([bvh], tmp_path / "c", _prepare_config(), engine=local2)
    assert not (tmp_path / "c" / "manifest.json").exists()
    skipping = _prepare_config(keep_going=True)
    prepare_corpus([bvh], tmp_path / "in", skipping)
    prepare_corpus([bvh], tmp_path / "dask", skipping, engine=local2)
    _same_tree(tmp_path / "in", tmp_path / "dask")
    assert "walk_zz_bad_001.bvh" in (tmp_path / "dask" / "manifest.json").read_text()


def test_prepare_command_on_workers(tiny, prepared_in_process, tmp_path):
    res = CliRunner().invoke(cli, ["prepare", str(tiny.corpus / "bvh"), "-o", str(tmp_path / "c"),
                                   "--test-pattern", "*_002", "--joints", ",".join(JOINTS),
                                   "--input-joints", ",".join(INPUT_JOINTS),
                                   "--output-joints", ",".join(OUTPUT_JOINTS), "--save-bvh",
                                   "--workers", "2", "--ship-data"])
    assert res.exit_code == 0, res.output
    assert "6 takes" in res.output
    assert (tmp_path / "c" / ".prepare.json").is_file()      # the command's own record
    for sub in ("param", "labels", "lists", "bvh"):
        _same_tree(prepared_in_process / sub, tmp_path / "c" / sub)
    assert (tmp_path / "c" / "manifest.json").read_bytes() == \
        (prepared_in_process / "manifest.json").read_bytes()
