"""One tiny synthetic corpus and its models, shared by the recipe and the
realtime reconstructor tests.

Three walker styles, two 5-second takes each (the ``*_002`` takes are the
test set), eight feature joints (four observed: spine, neck, arms; four
synthesised: thighs and knees), one HERest iteration.  It builds in a
couple of seconds; the folder is made once per test session (a marker file
says it is complete) and must be treated as read-only by the tests.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaitkit.corpus import Manifest
from gaitkit.errors import GaitkitWarning

STYLES = ("normal", "proud", "tired")
TAKES = 2
SECONDS = 5.0
INPUT_JOINTS = ("Spine", "Neck", "LeftArm", "RightArm")
OUTPUT_JOINTS = ("LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg")
JOINTS = INPUT_JOINTS + OUTPUT_JOINTS
TRAIN_OVERRIDES = {"train": {"herest_iterations": 1, "hrest_iterations": 3,
                             "hinit_iterations": 3}}


@dataclass(frozen=True)
class TinyRecipe:
    """Where the tiny corpus and models are, and the corpus manifest."""

    root: Path
    corpus: Path
    models: Path
    manifest: Manifest

    def param(self, name: str) -> Path:
        """The parameter file of take `name`."""
        return self.corpus / self.manifest.take(name).param

    def bvh(self, name: str) -> Path:
        """The BVH of take `name` (as prepared)."""
        return self.corpus / "bvh" / f"{name}.bvh"

    def takes(self, split: str) -> list:
        return [f.name for f in self.manifest.takes_of(split)]

    def statics(self, name: str) -> np.ndarray:
        """The static features of take `name`, shape (T, n_static), float64."""
        from gaitkit.htk.param import read_param
        data = read_param(self.param(name)).data.astype(np.float64)
        return data[:, :self.manifest.n_static]

    def inputs(self, name: str) -> np.ndarray:
        """The reconstructor's input (the observed statics) of take `name`, (T, n_in)."""
        return self.statics(name)[:, self.manifest.input_static]


def prepare_tiny(corpus_dir, *, seconds=SECONDS) -> dict:
    """Prepare the tiny corpus in `corpus_dir`; returns its Manifest."""
    from gaitkit.recipe.prepare import PrepareConfig, prepare_synthetic

    config = PrepareConfig(test_pattern="*_002", save_bvh=True, joints=JOINTS,
                           input_joints=INPUT_JOINTS, output_joints=OUTPUT_JOINTS)
    return prepare_synthetic(corpus_dir, styles=list(STYLES), takes=TAKES, seconds=seconds,
                             config=config)


def train_config(**train):
    """The tiny training settings (load_config with the overrides), plus `train`."""
    from gaitkit.recipe.config import load_config
    return load_config(overrides={"train": dict(TRAIN_OVERRIDES["train"], **train)})


def build_tiny(root) -> TinyRecipe:
    """The tiny corpus and models under `root` (built unless already complete)."""
    from gaitkit.recipe.train import train_models

    root = Path(root)
    corpus, models = root / "corpus", root / "models"
    done = root / "complete"
    if not done.is_file():
        with warnings.catch_warnings():
            # 72 full-covariance dimensions from ~40 frames per state:
            # HInit/HRest regularise and warn, as they should.
            warnings.simplefilter("ignore", GaitkitWarning)
            prepare_tiny(corpus)
            train_models(corpus, models, train_config())
        done.write_text("ok\n", encoding="utf-8")
    return TinyRecipe(root, corpus, models, Manifest.read(corpus))


def tiny_recipe_fixture(tmp_path_factory) -> TinyRecipe:
    """The session's tiny recipe (one folder per test session)."""
    return build_tiny(tmp_path_factory.getbasetemp() / "gaitkit-tiny-recipe")


__all__ = ["TinyRecipe", "build_tiny", "prepare_tiny", "train_config", "tiny_recipe_fixture",
           "STYLES", "TAKES", "SECONDS", "JOINTS", "INPUT_JOINTS", "OUTPUT_JOINTS",
           "TRAIN_OVERRIDES"]
