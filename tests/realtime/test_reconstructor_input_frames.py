"""Reconstructor.input_frames: a BVH take's input vectors, as push takes
them (the README's realtime example starts from a BVH)."""
import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from gaitkit.errors import GaitkitWarning, UsageError
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import read_bvh
from gaitkit.realtime.reconstructor import Reconstructor

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "recipe"))
from tiny_recipe import tiny_recipe_fixture  # noqa: E402

TAKE = "walk_proud_002"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        return tiny_recipe_fixture(tmp_path_factory)


@pytest.fixture(scope="module")
def rec(tiny):
    return Reconstructor.from_model_dir(tiny.models)


def _crop(tiny, name):
    entry = tiny.manifest.take(name)
    return entry.crop_start, entry.crop_end, entry.bvh_frames


def test_input_frames_are_the_corpus_inputs(tiny, rec):
    frames = rec.input_frames(tiny.bvh(TAKE))
    start, end, total = _crop(tiny, TAKE)
    assert frames.shape == (total, rec.input_dim) and frames.dtype == np.float64
    # the parameter file holds the cropped take, as float32
    np.testing.assert_allclose(frames[start:end], tiny.inputs(TAKE), rtol=0, atol=1e-6)


def test_a_motion_already_read_and_push_accepts_them(tiny, rec):
    motion = read_bvh(tiny.bvh(TAKE))
    frames = rec.input_frames(motion)
    np.testing.assert_array_equal(frames, rec.input_frames(tiny.bvh(TAKE)))
    rec.reset()
    out = [o for x in frames[:30] for o in rec.push(x)] + rec.flush()
    assert len(out) == 30 and out[0].values.shape == (rec.output_dim,)


def test_another_frame_rate_is_resampled_to_the_models(tiny, rec):
    motion = read_bvh(tiny.bvh(TAKE))
    fast = F.resample(motion, 2 * rec.frame_rate)
    frames = rec.input_frames(fast)
    assert abs(frames.shape[0] - motion.n_frames) <= 1
    np.testing.assert_allclose(frames[:motion.n_frames - 2],
                               rec.input_frames(motion)[:motion.n_frames - 2], atol=1e-3)


def test_another_skeleton_is_refused(tiny, rec):
    motion = read_bvh(tiny.bvh(TAKE))
    sk = motion.skeleton
    names = type(sk.names)(("Chest2" if n == "Spine" else n) for n in sk.names)
    renamed = dataclasses.replace(motion, skeleton=dataclasses.replace(sk, names=names))
    with pytest.raises(UsageError, match=r"has another skeleton than the model's corpus "
                                         r"\(no joint Spine\)"):
        rec.input_frames(renamed)
