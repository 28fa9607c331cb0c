"""The leave-one-take-out tuning decodes each fold's held-out take once and
maps it per candidate (gaitkit.recipe.tune._FoldReplay): the same table as
building the reconstructor of every candidate and replaying the take."""
import warnings

import numpy as np
import pytest

from gaitkit.errors import GaitkitWarning
from gaitkit.realtime.reconstructor import load_model_dir
from gaitkit.recipe import tune
from gaitkit.recipe.evaluate import TakeScorer, load_takes

from tiny_recipe import tiny_recipe_fixture

GRID = (0.0, 1.0, 100.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


def _choose(tiny, **kwargs):
    model_set, manifest, stats = load_model_dir(tiny.models)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tune.choose_shrinkage(model_set, manifest, tiny.corpus, grid=GRID,
                                     train_mean=stats.mean, **kwargs)


@pytest.fixture(scope="module")
def both(tiny):
    """(fast table, per-candidate replay table), central deltas included."""
    fast = _choose(tiny, allow_delay=True)
    with pytest.MonkeyPatch.context() as mp:
        calls = []

        def replayed(self, candidate, heldout=None):
            calls.append(candidate["assignment"])
            return tune._fold_error(self.fold, self.train_mean, candidate, heldout)
        mp.setattr(tune._FoldReplay, "error", replayed)
        slow = _choose(tiny, allow_delay=True)
    assert "soft" in calls and "hard" in calls
    return fast, slow


def test_the_fast_table_is_the_replayed_one(both):
    fast, slow = both
    assert len(fast["table"]) == len(slow["table"]) > 5 * len(GRID)
    for a, b in zip(fast["table"], slow["table"]):
        assert {k: v for k, v in a.items() if k not in ("error_deg", "per_take")} == \
            {k: v for k, v in b.items() if k not in ("error_deg", "per_take")}
        np.testing.assert_allclose(a["per_take"], b["per_take"], rtol=0, atol=1e-9)
        assert a["error_deg"] == pytest.approx(b["error_deg"], rel=0, abs=1e-9)
    # every stage is in the table, the soft assignment's included
    assert {row["stage"] for row in fast["table"]} == {1, 2, 3, 4, 5}
    assert any(row["input_deltas"] is True for row in fast["table"])
    for key in tune.TUNING_KEYS:
        if key in ("error_deg",):
            assert fast[key] == pytest.approx(slow[key], rel=0, abs=1e-9)
        elif key in fast:
            assert fast[key] == slow[key], key


def test_the_rotation_error_is_the_scorers(tiny):
    model_set, manifest, _ = load_model_dir(tiny.models)
    takes = load_takes(tiny.corpus, manifest, "train")
    scorer = TakeScorer(manifest, takes)
    _, _, statics = takes[0]
    rng = np.random.default_rng(20261216)
    pred = statics[:, manifest.output_static] + rng.normal(0.0, 0.05, size=(
        statics.shape[0], manifest.output_static.size))
    assert tune._rot_error(scorer, statics, pred) == pytest.approx(
        scorer.score(statics, pred)["rot_deg"], rel=0, abs=1e-12)
    assert tune._rot_error(scorer, statics, statics[:, manifest.output_static]) == \
        pytest.approx(0.0, abs=1e-9)
