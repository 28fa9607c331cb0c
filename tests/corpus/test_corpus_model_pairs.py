"""A corpus and a model that do not belong together (issue: wrong results with exit 0).

Every recipe step that takes a corpus and a model checks that they agree
and refuses with one message; ``evaluate`` scores the corpus' own test
takes; swapped folder arguments get a hint.  On the tiny synthetic corpus
of tests/recipe/tiny_recipe.py.
"""
import json
import shutil
import sys
import warnings
from pathlib import Path

import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.corpus import IncompatibleCorpusError, Manifest, ModelDir
from gaitkit.errors import GaitkitWarning, HTKFormatError, UsageError
from gaitkit.recipe.evaluate import QUICK_CONDITIONS, evaluate
from gaitkit.recipe.plots import demo_plots
from gaitkit.recipe.view import write_test_views

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipe"))
from tiny_recipe import (INPUT_JOINTS, JOINTS, OUTPUT_JOINTS, SECONDS, STYLES,  # noqa: E402
                         TAKES, tiny_recipe_fixture)


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def gaitkit_error(result, *texts):
    """Exit code 1, one "gaitkit: error:" line, no traceback, no missing-file message."""
    assert result.exit_code == 1, (result.output, result.exception)
    assert "gaitkit: error: " in result.stderr and "Traceback" not in result.output
    assert "No such file or directory" not in result.output
    for t in texts:
        assert t in result.stderr, result.stderr
    return result


def _prepare(out, *extra):
    args = ["prepare", "--synthetic", "--styles", ",".join(STYLES), "--takes", TAKES,
            "--seconds", SECONDS, "-o", out] + list(extra)
    result = run(*args)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture(scope="module")
def default_corpus(tmp_path_factory):
    """The tiny corpus prepared again without its settings (every varying joint)."""
    return _prepare(tmp_path_factory.mktemp("pairs") / "default")


@pytest.fixture(scope="module")
def corpus_001(tmp_path_factory):
    """The tiny corpus with the *_001 takes as its test set."""
    return _prepare(tmp_path_factory.mktemp("pairs") / "c001", "--joints", ",".join(JOINTS),
                    "--input-joints", ",".join(INPUT_JOINTS), "--output-joints",
                    ",".join(OUTPUT_JOINTS), "--test-pattern", "*_001")


def test_a_corpus_prepared_without_the_settings_is_refused(tiny, default_corpus):
    model = Manifest.read(tiny.models / "manifest.json")
    corpus = Manifest.read(default_corpus)
    assert corpus.vec_size > model.vec_size and [t.name for t in corpus.takes_of("test")] \
        == [t.name for t in model.takes_of("test")]
    message = (f"this model ({tiny.models}) was trained on a corpus with {model.vec_size} "
               f"dimensions ({model.n_static} statics, USER_D_A)")
    res = gaitkit_error(run("evaluate", tiny.models, default_corpus, "--quick"), message,
                        f"the corpus {default_corpus} has {corpus.vec_size} dimensions")
    assert "feature columns" in res.stderr
    gaitkit_error(run("decode", tiny.models, default_corpus), message)
    gaitkit_error(run("decode", tiny.models, default_corpus, "--strategy", "offline",
                      "--network", "grammar"), message)
    with pytest.raises(IncompatibleCorpusError, match=r"this model .* was trained on a corpus "
                                                      r"with 72 dimensions"):
        evaluate(default_corpus, tiny.models, conditions=QUICK_CONDITIONS[:1], baselines=False)


def test_evaluate_scores_the_corpus_own_test_takes(tiny, corpus_001):
    own = [t.name for t in Manifest.read(corpus_001).takes_of("test")]
    assert own == [f"walk_{s}_001" for s in STYLES]
    with pytest.warns(GaitkitWarning, match=r"3 of the 3 test takes of .* were training takes "
                                            r"of the model .*: the figures are not held-out"):
        result = evaluate(corpus_001, tiny.models, conditions=QUICK_CONDITIONS[:1],
                          baselines=False)
    assert result["test_takes"] == own
    # the model's own corpus: its held-out takes, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        result = evaluate(tiny.corpus, tiny.models, conditions=QUICK_CONDITIONS[:1],
                          baselines=False)
    assert result["test_takes"] == [f"walk_{s}_002" for s in STYLES]


def test_decode_decodes_the_corpus_own_split(tiny, corpus_001):
    res = run("decode", tiny.models, corpus_001, "--json", corpus_001 / "decode.json")
    assert res.exit_code == 0, res.output
    takes = [t["name"] for t in json.loads((corpus_001 / "decode.json").read_text())["takes"]]
    assert takes == [f"walk_{s}_001" for s in STYLES]


def test_swapped_folders_get_a_hint(tiny):
    hint = "it is a prepared corpus: are the corpus and model folder arguments swapped?"
    gaitkit_error(run("evaluate", tiny.corpus, tiny.models, "--quick"),
                  f"{tiny.corpus} is not a gaitkit model folder: hmmdefs is missing", hint)
    gaitkit_error(run("decode", tiny.corpus, tiny.models), hint)
    gaitkit_error(run("synthesise", tiny.corpus, "--steps", "LR", "-o", "x"), hint)
    gaitkit_error(run("reconstruct", tiny.corpus, tiny.bvh("walk_normal_002"), "-o", "x.bvh"),
                  hint)
    with pytest.raises(UsageError, match=r"is a gaitkit model folder, not a prepared corpus "
                                         r"\(are the corpus and model folder arguments "
                                         r"swapped\?\)"):
        evaluate(tiny.models, tiny.models, conditions=QUICK_CONDITIONS[:1], baselines=False)


def test_a_model_folder_whose_manifest_is_another_corpus_is_refused(tiny, default_corpus,
                                                                    tmp_path):
    models = tmp_path / "models"
    shutil.copytree(tiny.models, models)
    shutil.copy(default_corpus / "manifest.json", models / "manifest.json")
    with pytest.raises(HTKFormatError, match=r"hmmdefs: the models have vector size 72, but the "
                                             r"model folder's manifest\.json has \d+ dimensions"):
        ModelDir(models).load()
    gaitkit_error(run("synthesise", models, "--steps", "LRLR", "-o", tmp_path / "walk"),
                  "the models have vector size 72")
    gaitkit_error(run("reconstruct", models, tiny.bvh("walk_normal_002"), "-o",
                      tmp_path / "out.bvh"), "the models have vector size 72")


def test_synthesise_names_the_known_models(tiny, tmp_path):
    gaitkit_error(run("synthesise", tiny.models, "--steps", "LRXR", "-o", tmp_path / "w"),
                  "no model named X; the model set has L, R")


def test_an_incomplete_corpus_names_the_take(tiny, tmp_path):
    corpus = tmp_path / "corpus"
    shutil.copytree(tiny.corpus, corpus)
    (corpus / "param" / "walk_proud_002.htk").unlink()
    message = (f"{corpus}: the parameter file param/walk_proud_002.htk of take walk_proud_002 "
               f"is missing: the corpus folder is incomplete")
    gaitkit_error(run("evaluate", tiny.models, corpus, "--quick"), message)
    gaitkit_error(run("decode", tiny.models, corpus), message)


def test_the_views_and_plots_check_the_pair_too(tiny, default_corpus, tmp_path):
    with pytest.raises(IncompatibleCorpusError, match=r"this model .* was trained on a corpus "
                                                      r"with 72 dimensions"):
        write_test_views(tmp_path / "v", default_corpus, tiny.models, 1)
    with pytest.raises(IncompatibleCorpusError, match=r"this model .* was trained on a corpus "
                                                      r"with 72 dimensions"):
        demo_plots(tmp_path / "p", default_corpus, tiny.models)
