"""The words of the figures (issue 15): the states figure's step agreement
is not decode's state agreement, and the demo figures say why a take has
fewer frames than its BVH."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from gaitkit.errors import GaitkitWarning  # noqa: E402
from gaitkit.recipe import plots  # noqa: E402
from gaitkit.recipe.plots import crop_note, demo_plots, plot_states  # noqa: E402


@pytest.fixture
def titles(monkeypatch):
    """The titles (axes and figure) of every figure saved while the test runs."""
    seen = []
    real_save = plots._save

    def save(fig, path):
        seen.append([ax.get_title(loc="left") or ax.get_title() for ax in fig.axes]
                    + [fig._suptitle.get_text() if fig._suptitle else ""])
        return real_save(fig, path)
    monkeypatch.setattr(plots, "_save", save)
    return seen


def test_crop_note_says_which_frames_and_why():
    entry = {"crop_start": 11, "crop_end": 138, "bvh_frames": 150}
    assert crop_note(entry) == "frames 11-138 of 150: prepare keeps whole steps only"

    class Take:                       # a manifest entry as an object
        crop_start, crop_end, bvh_frames = 0, 150, 150
    assert crop_note(Take()) == ""
    assert crop_note({"frames": 150}) == ""


def test_states_title_names_the_step_agreement(tmp_path, titles):
    labels = ["L"] * 10 + ["R"] * 10
    states = np.tile(np.repeat(np.arange(2, 7), 2), 2)
    plot_states(tmp_path / "s.png", labels, states, 30.0,
                reference=[(0, 10, "L"), (10, 15, "R"), (15, 20, "L")])
    head = titles[0][0]
    assert "step agreement with the reference 75.0 %" in head
    assert "frame agreement" not in head


def test_demo_plots_say_why_frames_are_cropped(tmp_path, titles):
    from gaitkit.recipe.config import load_config
    from gaitkit.recipe.prepare import prepare_synthetic
    from gaitkit.recipe.train import train_models

    corpus, models = tmp_path / "corpus", tmp_path / "models"
    prepare_synthetic(corpus, styles=["normal", "proud"], takes=2, seconds=4.0, seed=0)
    config = load_config(overrides={"train": {"covariance": "diag", "hinit_iterations": 2,
                                              "hrest_iterations": 2, "herest_iterations": 1}})
    with warnings.catch_warnings():     # a tiny corpus: singular-covariance warnings
        warnings.simplefilter("ignore", GaitkitWarning)
        train_models(corpus, models, config)
        demo_plots(tmp_path / "plots", corpus, models, take="walk_proud_002")
    files = json.loads((corpus / "manifest.json").read_text(encoding="utf-8"))["files"]
    take = next(f for f in files if f["name"] == "walk_proud_002")
    assert take["crop_end"] - take["crop_start"] < take["bvh_frames"]
    note = (f"frames {take['crop_start']}-{take['crop_end']} of {take['bvh_frames']}: "
            "prepare keeps whole steps only")
    trajectories, states, errors, _ = titles
    assert note in trajectories[-1] and note in states[0] and note in errors[-1]
