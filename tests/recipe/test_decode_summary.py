"""gaitkit reconstruct's one-line decode summary (gaitkit.recipe.reconstruct.decode_summary)."""
import warnings

import pytest

from gaitkit.errors import GaitkitWarning
from gaitkit.recipe.reconstruct import decode_summary, reconstruct_file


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


def test_a_run_longer_than_a_step_may_last_warns():
    # longest training step 3 frames: a step may last ceil(1.1 * 3) = 4
    with pytest.warns(GaitkitWarning, match=r"walk.bvh: the decoder stayed on one model for "
                                            r"3.0 s from 0.0 s, longer than a step may last "
                                            r"\(2.0 s, 1.1x the longest training step\)"):
        out = decode_summary(["R"] * 6, [2, 2, 3, 3, 4, 4], 2.0, {"L": [2], "R": [3]},
                             name="walk.bvh")
    assert out["steps"] == 1 and out["longest_training_step_s"] == pytest.approx(1.5)
    assert out["longest_allowed_step_s"] == pytest.approx(2.0)


def test_a_step_a_little_longer_than_every_training_step_is_no_lock_up():
    # the demo's false alarm: 30-frame steps where the longest training step
    # has 23 frames, inside the decoder's own bound of 30 (one of them at it)
    labels = ["L"] * 30 + ["R"] * 20 + ["L"] * 29 + ["R"] * 5
    states = [2] * 10 + [3] * 10 + [4] * 10 + [2] * 20 + [2] * 29 + [2] * 5
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        out = decode_summary(labels, states, 30.0, {"L": [20, 23], "R": [18, 23]},
                             bounds={"L": (10, 30), "R": (10, 30)})
    assert out["steps"] == 4 and out["pinned_steps"] == 1


def test_a_model_held_at_the_bound_and_come_back_to_warns():
    # under the bounds a run cannot outlast them: a lock-up shows as a model
    # held for the longest allowed step, left for less than the shortest
    # one, and taken again (R here, twice)
    labels = ["R"] * 10 + ["L"] * 4 + ["R"] * 10 + ["L"] * 3 + ["R"] * 10 + ["L"] * 6
    states = [2] * len(labels)
    with pytest.warns(GaitkitWarning, match=r"take: 2 times from 0.0 s the decoder held R as "
                                            r"long as a step may \(1.0 s\) and came back to "
                                            r"it after a step shorter than the shortest "
                                            r"allowed: it followed its duration bound"):
        out = decode_summary(labels, states, 10.0, {"L": [6, 7], "R": [7]},
                             bounds={"L": (5, 10), "R": (5, 10)})
    assert out["pinned_steps"] == 3 and out["locked"] == 2


def test_steps_at_the_bound_between_normal_ones_are_no_lock_up():
    # the demo's slowest walker: its steps reach the bound now and then
    labels = (["R"] * 10 + ["L"] * 8) * 4 + ["R"] * 5
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        out = decode_summary(labels, [2] * len(labels), 10.0, {"L": [9], "R": [9]},
                             bounds={"L": (5, 10), "R": (5, 10)})
    assert out["pinned_steps"] == 4 and out["locked"] == 0


def test_one_step_at_the_bound_in_many_is_no_lock_up():
    labels = (["L"] * 6 + ["R"] * 6) * 4 + ["L"] * 10 + ["R"] * 6
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        out = decode_summary(labels, [2] * len(labels), 10.0, {"L": [7], "R": [7]},
                             bounds={"L": (3, 10), "R": (3, 10)})
    assert out["pinned_steps"] == 1 and out["steps"] == 10


def test_the_last_step_at_the_bound_is_cut_by_the_take_end_not_pinned():
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        out = decode_summary(["L"] * 4 + ["R"] * 10 + ["L"] * 10, [2] * 24, 10.0,
                             {"L": [7], "R": [7]}, bounds={"L": (3, 10), "R": (3, 10)})
    assert out["pinned_steps"] == 1


def test_no_run_outlasts_the_bound_on_the_tiny_test_takes(tiny, tmp_path):
    # with the recipe's defaults (main at 83a3183 decoded 27 frames on one
    # model in walk_tired_002, past its bound of 26: a re-synchronisation
    # inside the step had restarted the step's count)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GaitkitWarning)
        for name in tiny.takes("test"):
            stats = reconstruct_file(tiny.models, tiny.bvh(name), tmp_path / f"{name}.bvh")
            decode = stats["decode"]
            assert decode["longest_run_s"] <= decode["longest_allowed_step_s"] + 1e-9
    assert not [w for w in caught if "stayed on one model" in str(w.message)]
