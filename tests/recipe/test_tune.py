"""The mapping's shrinkage chosen by leave-one-take-out (gaitkit.recipe.tune),
on the tiny synthetic corpus of tiny_recipe.py (generated with its fixed seed)."""
import dataclasses
import json
import warnings

import numpy as np
import pytest

from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.realtime.reconstructor import Reconstructor, load_model_dir
from gaitkit.recipe.train import train_models
from gaitkit.recipe.tune import choose_shrinkage, fold_model_set

from tiny_recipe import train_config, tiny_recipe_fixture


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


@pytest.fixture(scope="module")
def tuned(tiny):
    model_set, manifest, stats = load_model_dir(tiny.models)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return choose_shrinkage(model_set, manifest, tiny.corpus, grid=(0.0, 1.0, 100.0),
                                train_mean=stats.mean), manifest


def test_the_choice_is_the_row_of_lowest_mean_error(tuned):
    result, manifest = tuned
    errors = [row["error_deg"] for row in result["table"]]
    best = result["table"][int(np.argmin(errors))]
    for key in ("shrinkage", "input_deltas", "causal_span", "causal_accels", "shrink_to",
                "pool_shrinkage", "conditional_covariance", "heldout_variance",
                "dynamic_variance", "assignment"):
        assert result[key] == best[key], key
    assert result["error_deg"] == pytest.approx(min(errors), rel=1e-12)
    n_train = len(manifest.takes_of("train"))
    assert all(len(row["per_take"]) == n_train for row in result["table"])
    # stage 1: every input set without delay at every shrinkage; no delay unless asked for
    stage1 = [row for row in result["table"] if row["stage"] == 1]
    assert {(r["input_deltas"], r["causal_span"], r["causal_accels"]) for r in stage1} == {
        (False, 1, False), ("causal", 1, False), ("causal", 2, False), ("causal", 1, True)}
    assert len(stage1) == 4 * 3 and {r["stage"] for r in result["table"]} == {1, 2, 3, 4, 5}
    assert result["delay_frames"] == 0 and result["input_deltas"] in (False, "causal")
    # the tiny walker corpus (the synthetic walker's seed 0): the exact
    # regression with the causal differences; heavy shrinkage is worse
    by = {(row["shrinkage"], row["input_deltas"], row["causal_span"], row["causal_accels"]):
          row["error_deg"] for row in stage1}
    assert min(by, key=by.get) == (0.0, "causal", 1, False)
    assert by[(100.0, False, 1, False)] > by[(0.0, False, 1, False)]
    # stage 2 at that input set: shrunk towards the model's pooled regression
    # the mapping errs less than shrunk towards zero, at every shrinkage
    stage2 = [row for row in result["table"] if row["stage"] == 2]
    for lam in (1.0, 100.0):
        zero = [r["error_deg"] for r in stage2 if r["shrinkage"] == lam
                and r["shrink_to"] == "zero"]
        model = [r["error_deg"] for r in stage2 if r["shrinkage"] == lam
                 and r["shrink_to"] == "model"]
        assert len(zero) == 1 and len(model) == 3 and max(model) < zero[0]
    # then the held-out residual variance and the deltas' weight win, and
    # the soft assignment (with the decoder's offset uncertainty and
    # re-synchronisation hold, issue 13; hard before them)
    assert (result["shrinkage"], result["shrink_to"], result["heldout_variance"],
            result["dynamic_variance"], result["assignment"]) == (
        0.0, "zero", True, [4.0, 1.0], "soft")
    ny = 3 * manifest.output_static.size
    scale = np.asarray(result["variance_scale"])
    assert scale.shape == (ny,) and np.all(scale > 0)
    np.testing.assert_allclose(scale, np.repeat([1.0, 4.0, 1.0], ny // 3)
                               * np.asarray(result["heldout_ratio"]), rtol=1e-12)


def test_the_trainer_records_the_choice_and_the_reconstructor_uses_it(tiny):
    manifest = json.loads((tiny.models / "manifest.json").read_text())
    table = json.loads((tiny.models / "tuning.json").read_text())
    assert manifest["tuning"]["shrinkage"] == table["shrinkage"]
    model_set, manifest, stats = load_model_dir(tiny.models)
    assert manifest.extra["tuning"]["shrinkage"] == table["shrinkage"]
    rec = Reconstructor(model_set, manifest, train_mean=stats.mean)
    assert rec.shrinkage == table["shrinkage"] and rec.options["shrinkage"] < 0
    assert (rec.shrink_to, rec.conditional_covariance, rec.causal_span, rec.causal_accels,
            rec.pool_shrinkage, rec.assignment) == (
        table["shrink_to"], table["conditional_covariance"], table["causal_span"],
        table["causal_accels"], table["pool_shrinkage"], table["assignment"])
    scale = table["variance_scale"]
    if scale is None:
        assert rec.mapping.variance_scale is None
    else:
        np.testing.assert_allclose(rec.mapping.variance_scale, scale, rtol=1e-12)
    assert Reconstructor(model_set, manifest, variance_scale="off").mapping.variance_scale \
        is None
    # --shrinkage stays an override
    assert Reconstructor(model_set, manifest, shrinkage=0.5).shrinkage == 0.5


def test_fold_models_leave_the_take_out(tiny):
    model_set, manifest, _ = load_model_dir(tiny.models)
    takes = [np.ones((40, model_set.options.vec_size)), np.zeros((40, model_set.options.vec_size))]
    align = [[("L", 2)] * 40, [("L", 2)] * 40]
    fold = fold_model_set(model_set, takes, align, held_out=0, min_frames=10)
    # state L[2] now estimated from take 1 alone (zeros)
    np.testing.assert_allclose(fold["L"].states[0].streams[0].mixtures[0].gaussian.mean, 0.0,
                               atol=1e-12)


def test_one_training_take_is_an_error(tiny):
    model_set, manifest, _ = load_model_dir(tiny.models)
    one = dataclasses.replace(manifest, takes=manifest.takes_of("train")[:1])
    with pytest.raises(UsageError, match="needs two training takes"):
        choose_shrinkage(model_set, one, tiny.corpus)


def test_a_rerun_of_train_skips_the_unchanged_choice(tiny):
    before = (tiny.models / "tuning.json").read_text()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        report = train_models(tiny.corpus, tiny.models, train_config())
    assert report["tune"] == "skipped"
    assert (tiny.models / "tuning.json").read_text() == before
    assert "tuning" in json.loads((tiny.models / "manifest.json").read_text())
