"""gaitkit reconstruct's one-line decode summary (gaitkit.recipe.reconstruct.decode_summary)."""
import warnings

import pytest

from gaitkit.errors import GaitkitWarning
from gaitkit.recipe.reconstruct import decode_summary


def test_a_worked_example():
    # L for 3 frames, R for 4, L again for 2 (its state number goes back: a new step)
    labels = list("LLLRRRRLL")
    states = [2, 3, 4, 2, 2, 3, 4, 2, 3]
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        out = decode_summary(labels, states, 2.0, {"L": [4, 5], "R": [5]})
    assert out["steps"] == 3 and out["frames"] == 9
    assert out["longest_run_s"] == pytest.approx(2.0, rel=1e-12)
    assert out["summary"] == "3 steps recognised in 9 frames; longest run on one model 2.0 s"


def test_a_run_longer_than_every_training_step_warns():
    with pytest.warns(GaitkitWarning, match=r"walk.bvh: the decoder stayed on one model for "
                                            r"3.0 s, longer than the longest training step "
                                            r"\(1.5 s\)"):
        out = decode_summary(["R"] * 6, [2, 2, 3, 3, 4, 4], 2.0, {"L": [2], "R": [3]},
                             name="walk.bvh")
    assert out["steps"] == 1 and out["longest_training_step_s"] == pytest.approx(1.5)
