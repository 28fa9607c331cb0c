"""gaitkit.recipe.reconstruct_file with one reconstructor built for many takes
(what gaitkit demo does), and evaluate with baselines fitted beforehand."""
import warnings

import numpy as np
import pytest

from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.mocap.bvh import read_bvh
from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.recipe.evaluate import QUICK_CONDITIONS, evaluate, fit_baselines
from gaitkit.recipe.reconstruct import reconstruct_file

from tiny_recipe import tiny_recipe_fixture

TAKES = ("walk_proud_002", "walk_normal_002")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


def test_a_shared_reconstructor_gives_the_files_of_fresh_ones(tiny, tmp_path):
    rec = Reconstructor.from_model_dir(tiny.models, future=1)
    for take in TAKES + TAKES[:1]:                       # the first take again, last
        shared = reconstruct_file(tiny.models, tiny.bvh(take), tmp_path / "shared.bvh",
                                  reconstructor=rec)
        fresh = reconstruct_file(tiny.models, tiny.bvh(take), tmp_path / "fresh.bvh", future=1)
        assert shared["options"] == fresh["options"]
        np.testing.assert_array_equal(read_bvh(tmp_path / "shared.bvh").values,
                                      read_bvh(tmp_path / "fresh.bvh").values)


def test_a_reconstructor_and_options_together_are_an_error(tiny, tmp_path):
    rec = Reconstructor.from_model_dir(tiny.models)
    with pytest.raises(UsageError, match="a reconstructor or options, not both"):
        reconstruct_file(tiny.models, tiny.bvh(TAKES[0]), tmp_path / "o.bvh",
                         reconstructor=rec, future=2)


def test_evaluate_with_baselines_fitted_before_is_the_same(tiny):
    conditions = QUICK_CONDITIONS[:1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        here = evaluate(tiny.corpus, tiny.models, conditions=conditions, gmr_components=2)
        fitted = fit_baselines(tiny.corpus, gmr_components=2)
        before = evaluate(tiny.corpus, tiny.models, conditions=conditions,
                          fitted_baselines=fitted)
    assert [r["condition"] for r in here["rows"]] == [r["condition"] for r in before["rows"]]
    for a, b in zip(here["rows"][1:], before["rows"][1:]):
        assert a == b
