"""The recipe commands through click's runner: gaitkit train, decode,
synthesise, reconstruct, evaluate and demo (exit codes, outputs, errors)."""
import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.corpus import Manifest
from gaitkit.errors import GaitkitWarning, HTKFormatError, UsageError
from gaitkit.cli.main import cli
from gaitkit.htk.label import read_mlf
from gaitkit.htk.param import read_param
from gaitkit.mocap.bvh import read_bvh
from tiny_recipe import JOINTS, STYLES, TRAIN_OVERRIDES

TAKE = "walk_normal_002"


@pytest.fixture(autouse=True)
def _quiet_regularisation():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        yield


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def ok(result):
    assert result.exit_code == 0, (result.output, result.exception)
    return result


def usage_error(result, *texts):
    """Exit code 2, click's usage message naming `texts`."""
    assert result.exit_code == 2, (result.output, result.exception)
    assert "Usage:" in result.stderr
    for t in texts:
        assert str(t) in result.stderr
    return result


def gaitkit_error(result, *texts):
    """Exit code 1, one "gaitkit: error:" line, no traceback."""
    assert result.exit_code == 1, (result.output, result.exception)
    assert "gaitkit: error: " in result.stderr
    assert "Traceback" not in result.output
    for t in texts:
        assert str(t) in result.stderr
    return result


def write_recipe(path, text):
    path.write_text(text, encoding="utf-8")
    return path


# ------------------------------------------------------------------ train
def test_train_happy_path_then_unchanged(tiny, tmp_path):
    recipe = write_recipe(tmp_path / "r.toml",
                          "[train]\nherest_iterations = 1\nhinit_iterations = 3\n"
                          "hrest_iterations = 3\n")
    out = tmp_path / "models"
    res = ok(run("train", tiny.corpus, "-o", out, "--config", recipe))
    assert "7 stage(s) run, 0 unchanged" in res.stdout
    assert "HERest average log prob per frame" in res.stdout
    assert "training" in res.stderr                    # the progress bar
    assert (out / "hmmdefs").is_file() and (out / "train_stats.json").is_file()
    res = ok(run("train", tiny.corpus, "-o", out, "--config", recipe))
    assert "0 stage(s) run, 7 unchanged" in res.stdout
    # --iterations overrides the recipe file (one more HERest pass); -q is silent
    res = ok(run("-q", "train", tiny.corpus, "-o", out, "--config", recipe, "--iterations", "2"))
    assert res.stdout == "" and res.stderr == ""
    assert (out / "hmm2" / "hmmdefs").read_bytes() == (out / "hmmdefs").read_bytes()


def test_train_records_the_blas_threads(tiny, tmp_path, monkeypatch):
    from gaitkit.blas import ENV_VAR, use_threads
    monkeypatch.setenv(ENV_VAR, "")   # restored (absent) after the test
    recipe = write_recipe(tmp_path / "r.toml",
                          "[train]\nherest_iterations = 1\nhinit_iterations = 1\n"
                          "hrest_iterations = 1\n")
    try:
        for threads, out in ((None, tmp_path / "m1"), ("2", tmp_path / "m2")):
            ok(run(*(["--threads", threads] if threads else []), "-q", "train", tiny.corpus,
                   "-o", out, "--config", recipe))
            assert json.loads((out / "recipe.json").read_text())["blas_threads"] == \
                int(threads or 1)
    finally:
        use_threads(1)


def test_train_missing_corpus_dir(tmp_path):
    usage_error(run("train", tmp_path / "nowhere", "-o", tmp_path / "m"),
                "nowhere", "does not exist")


def test_train_needs_an_output(tiny):
    usage_error(run("train", tiny.corpus), "Missing option '-o'")


def test_train_on_a_folder_that_is_not_a_corpus(tmp_path):
    gaitkit_error(run("train", tmp_path, "-o", tmp_path / "m"),
                  "is not a prepared corpus (no manifest.json)")


@pytest.mark.parametrize("args, text", [
    (["--states", "0"], "'--states': 0 is not in the range 1<=x<=50"),
    (["--iterations", "-1"], "'--iterations'"),
    (["--covariance", "tied"], "'--covariance'"),
    (["--backend", "kaldi"], "'--backend'"),
])
def test_train_bad_options(tiny, tmp_path, args, text):
    usage_error(run("train", tiny.corpus, "-o", tmp_path / "m", *args), text)


def test_train_missing_recipe_file(tiny, tmp_path):
    usage_error(run("train", tiny.corpus, "-o", tmp_path / "m", "--config",
                    tmp_path / "none.toml"), "none.toml", "does not exist")


def test_train_bad_recipe_file_names_the_place(tiny, tmp_path):
    recipe = write_recipe(tmp_path / "bad.toml", "[train]\nstates = = 3\n")
    gaitkit_error(run("train", tiny.corpus, "-o", tmp_path / "m", "--config", recipe),
                  "bad.toml:2:10: not valid TOML")
    recipe = write_recipe(tmp_path / "bad.toml", "[train]\nstate = 3\n")
    gaitkit_error(run("train", tiny.corpus, "-o", tmp_path / "m", "--config", recipe),
                  "unknown setting [train] state")


def test_debug_reraises(tmp_path):
    res = run("--debug", "train", tmp_path, "-o", tmp_path / "m")
    assert res.exit_code == 1
    assert isinstance(res.exception, UsageError)
    assert "is not a prepared corpus" in str(res.exception)
    res = run("--debug", "train", tmp_path, "-o", tmp_path / "m", "--config",
              write_recipe(tmp_path / "bad.toml", "x = [\n"))
    assert isinstance(res.exception, HTKFormatError)


# ----------------------------------------------------------------- decode
def test_decode_happy_path(tiny, tmp_path):
    mlf, js = tmp_path / "rec.mlf", tmp_path / "rec.json"
    res = ok(run("decode", tiny.models, tiny.corpus, "--strategy", "fixed-lag", "--lag", "2",
                 "-i", mlf, "--json", js))
    assert res.stdout.startswith("fixed-lag L=2 (input dims, 3 takes): state agreement with "
                                 "the offline alignment ")
    figures = json.loads(js.read_text())
    assert figures["strategy"] == "fixed-lag" and figures["lag"] == 2
    assert f"Acc={figures['percent_accuracy']:.2f}" in res.stdout
    assert len(read_mlf(mlf).entries) == 3
    res = ok(run("-q", "decode", tiny.models, tiny.corpus, "--strategy", "offline",
                 "--mask", "all", "--split", "train"))
    assert res.stdout == ""


def test_decode_lag_without_fixed_lag(tiny):
    usage_error(run("decode", tiny.models, tiny.corpus, "--lag", "2"),
                "--lag needs --strategy fixed-lag")


def test_decode_missing_and_wrong_folders(tiny, tmp_path):
    usage_error(run("decode", tmp_path / "nomodels", tiny.corpus), "nomodels", "does not exist")
    usage_error(run("decode", tiny.models, tmp_path / "nocorpus"), "nocorpus", "does not exist")
    gaitkit_error(run("decode", tiny.corpus, tiny.corpus),
                  "is not a gaitkit model folder: hmmdefs is missing")


def test_decode_bad_strategy(tiny):
    usage_error(run("decode", tiny.models, tiny.corpus, "--strategy", "beam"), "'--strategy'")


# ------------------------------------------------------------- synthesise
def test_synthesise_from_steps_and_from_a_label_file(tiny, tmp_path):
    res = ok(run("synthesise", tiny.models, "-o", tmp_path / "a", "--steps", "LRLR"))
    assert "frames ->" in res.stdout
    a = read_param(tmp_path / "a.htk").data
    assert read_bvh(tmp_path / "a.bvh").n_frames == a.shape[0]
    # the same steps as a label file, reactive, diagonal MLPG
    lab = tmp_path / "steps.lab"
    lab.write_text("".join(f"{n}\n" for n in "LRLR"))
    ok(run("-q", "synthesise", tiny.models, "-o", tmp_path / "b", "--labels", lab,
           "--mode", "reactive", "--mlpg", "diag", "--past", "5", "--current", "2",
           "--future", "1"))
    assert read_param(tmp_path / "b.htk").data.shape == a.shape
    # comma-separated names
    ok(run("-q", "synthesise", tiny.models, "-o", tmp_path / "c", "--steps", "L,R,L,R"))
    np.testing.assert_array_equal(read_param(tmp_path / "c.htk").data, a)


def test_synthesise_needs_exactly_one_label_source(tiny, tmp_path):
    lab = tmp_path / "s.lab"
    lab.write_text("L\n")
    usage_error(run("synthesise", tiny.models, "-o", tmp_path / "x", "--steps", "LR",
                    "--labels", lab), "give exactly one of --labels FILE or --steps")
    usage_error(run("synthesise", tiny.models, "-o", tmp_path / "x"),
                "give exactly one of --labels FILE or --steps")


def test_synthesise_errors(tiny, tmp_path):
    usage_error(run("synthesise", tiny.models, "-o", tmp_path / "x", "--labels",
                    tmp_path / "none.lab"), "none.lab", "does not exist")
    usage_error(run("synthesise", tiny.models, "-o", tmp_path / "x", "--steps", "LR",
                    "--current", "0"), "'--current'")
    gaitkit_error(run("synthesise", tiny.models, "-o", tmp_path / "x", "--steps", "LRX"),
                  "X")
    assert not (tmp_path / "x.htk").exists()


# ------------------------------------------------------------ reconstruct
def test_reconstruct_happy_path(tiny, tmp_path):
    out, stats, labs = tmp_path / "r.bvh", tmp_path / "r.json", tmp_path / "r.lab"
    res = ok(run("reconstruct", tiny.models, tiny.bvh(TAKE), "-o", out, "--stats", stats,
                 "--labels", labs, "--future", "2", "--past", "10"))
    assert "frames ->" in res.stdout and "delay 2 frame(s)" in res.stdout
    n = read_bvh(tiny.bvh(TAKE)).n_frames
    assert read_bvh(out).n_frames == n
    saved = json.loads(stats.read_text())
    assert saved["options"]["future"] == 2 and saved["options"]["past"] == 10
    assert saved["timing"]["frames"] == n
    assert labs.is_file()


def test_reconstruct_options_from_the_recipe_file(tiny, tmp_path):
    recipe = write_recipe(tmp_path / "r.toml", "[synthesis]\nmapping = false\nfuture = 1\n"
                                               "[decode]\nstrategy = \"filter\"\n")
    stats = tmp_path / "r.json"
    ok(run("-q", "reconstruct", tiny.models, tiny.bvh(TAKE), "-o", tmp_path / "r.bvh",
           "--config", recipe, "--stats", stats))
    options = json.loads(stats.read_text())["options"]
    assert options["mapping"] is False and options["future"] == 1
    assert options["strategy"] == "filter"


def test_reconstruct_bad_options(tiny, tmp_path):
    args = ("reconstruct", tiny.models, tiny.bvh(TAKE), "-o", tmp_path / "r.bvh")
    usage_error(run(*args, "--lag", "2"), "--lag needs --strategy fixed-lag")
    usage_error(run(*args, "--current", "0"), "'--current'")
    usage_error(run(*args, "--engine", "kalman"), "'--engine'")
    assert not (tmp_path / "r.bvh").exists()


def test_reconstruct_missing_files(tiny, tmp_path):
    usage_error(run("reconstruct", tiny.models, tmp_path / "none.bvh", "-o", tmp_path / "r.bvh"),
                "none.bvh", "does not exist")
    usage_error(run("reconstruct", tmp_path / "nomodels", tiny.bvh(TAKE), "-o",
                    tmp_path / "r.bvh"), "nomodels", "does not exist")
    gaitkit_error(run("reconstruct", tiny.corpus, tiny.bvh(TAKE), "-o", tmp_path / "r.bvh"),
                  "is not a gaitkit model folder")


def test_reconstruct_a_file_that_is_not_bvh(tiny, tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    res = gaitkit_error(run("reconstruct", tiny.models, bad, "-o", tmp_path / "r.bvh"),
                        "bad.bvh")
    assert not (tmp_path / "r.bvh").exists()
    assert res.stdout == ""


# --------------------------------------------------------------- evaluate
def test_evaluate_quick_writes_json_and_text(tiny, tmp_path):
    js, txt = tmp_path / "e.json", tmp_path / "e.txt"
    recipe = write_recipe(tmp_path / "r.toml", "[evaluate]\ngmr_components = 2\n")
    res = ok(run("evaluate", tiny.models, tiny.corpus, "--quick", "--config", recipe,
                 "--json", js, "--text", txt))
    result = json.loads(js.read_text())
    assert txt.read_text().rstrip() == res.stdout.rstrip()
    assert "mapping P20 C1 F0 (paper)" in res.stdout
    assert len(result["rows"]) >= 6
    assert "evaluating" in res.stderr


def test_evaluate_takes_the_recipes_synthesis_settings(tiny, tmp_path):
    # with mapping off in the recipe (and the folder's variance scale and
    # soft assignment, which the baseline does not take), the "recipe
    # defaults" row is the state means too (the paper row decodes with the
    # paper's decoder)
    recipe = write_recipe(tmp_path / "r.toml", "[synthesis]\nmapping = false\n"
                                               "variance_scale = \"off\"\n"
                                               "assignment = \"hard\"\n"
                                               "[evaluate]\nbaselines = false\n")
    js = tmp_path / "e.json"
    ok(run("-q", "evaluate", tiny.models, tiny.corpus, "--quick", "--config", recipe,
           "--json", js))
    rows = {r["condition"]: r for r in json.loads(js.read_text())["rows"]}
    assert rows["recipe defaults"]["rot_deg"] == \
        pytest.approx(rows["no mapping (state means)"]["rot_deg"], rel=1e-12)
    assert not any("baseline" in name for name in rows)


def test_evaluate_missing_folders(tiny, tmp_path):
    usage_error(run("evaluate", tiny.models, tmp_path / "nocorpus"), "nocorpus")
    gaitkit_error(run("evaluate", tiny.corpus, tiny.corpus), "is not a gaitkit model folder")


# ------------------------------------------------------------------- demo
def test_demo_end_to_end(tmp_path):
    joints = ", ".join(f'"{j}"' for j in JOINTS)
    t = TRAIN_OVERRIDES["train"]
    recipe = write_recipe(tmp_path / "demo.toml", f"""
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
gmr_components = 2
""")
    out = tmp_path / "demo"
    res = ok(run("demo", out, "--config", recipe, "--styles", ",".join(STYLES)))
    assert res.stdout.startswith(f"gaitkit demo in {out}:")
    assert "mapping P20 C1 F0 (paper)" in res.stdout
    result = json.loads((out / "results.json").read_text())
    assert result["styles"] == sorted(STYLES)
    assert result["test_takes"] == [f"walk_{s}_002" for s in STYLES]
    assert (out / "results.txt").read_text().splitlines()[0].startswith("condition")
    for take in result["test_takes"]:
        rec = read_bvh(out / "reconstructed" / f"{take}.bvh")
        assert rec.n_frames == read_bvh(out / "corpus" / "bvh" / f"{take}.bvh").n_frames
        assert json.loads((out / "reconstructed" / f"{take}.json").read_text())["timing"]
    assert (out / "models" / "hmmdefs").is_file()
    manifest = Manifest.read(out / "corpus")
    assert manifest.extra["synthetic"]["styles"] == list(STYLES)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "plots skipped" in res.stdout
    else:
        assert sorted(p.suffix for p in (out / "plots").iterdir()) == [".png"] * 4
    # the animated view of the first test take (no matplotlib needed)
    assert [p.name for p in (out / "views").iterdir()] == [f"view_walk_{STYLES[0]}_002.html"]
    # a second run redoes nothing it does not have to: same corpus, same models
    key = (out / "corpus" / ".recipe-key").stat().st_mtime_ns
    hmmdefs = (out / "models" / "hmm1" / "hmmdefs").stat().st_mtime_ns
    ok(run("-q", "demo", out, "--config", recipe, "--styles", ",".join(STYLES), "--no-plots"))
    assert (out / "corpus" / ".recipe-key").stat().st_mtime_ns == key
    assert (out / "models" / "hmm1" / "hmmdefs").stat().st_mtime_ns == hmmdefs


def test_demo_bad_arguments(tmp_path):
    usage_error(run("demo", tmp_path / "d", "--takes", "1"), "'--takes'")
    usage_error(run("demo", tmp_path / "d", "--seconds", "0.5"), "'--seconds'")
    gaitkit_error(run("demo", tmp_path / "d", "--styles", "normal,moonwalk", "--no-plots"),
                  "moonwalk")
