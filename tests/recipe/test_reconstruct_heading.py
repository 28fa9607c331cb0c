"""``[corpus] heading = "remove"`` through prepare, train, evaluate and reconstruct."""
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from tiny_recipe import INPUT_JOINTS, OUTPUT_JOINTS, STYLES, train_config

from gaitkit.corpus import Manifest
from gaitkit.errors import GaitkitWarning, HTKFormatError
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, read_bvh, write_bvh
from gaitkit.mocap.skeleton import Pose
from gaitkit.recipe.config import load_config
from gaitkit.recipe.demo import prepare_config
from gaitkit.recipe.evaluate import evaluate, format_table
from gaitkit.recipe.prepare import prepare_synthetic
from gaitkit.recipe.reconstruct import reconstruct_file
from gaitkit.recipe.train import train_models

OUTPUTS = ("Hips",) + OUTPUT_JOINTS


@pytest.fixture(scope="module")
def heading_models(tmp_path_factory):
    """The tiny corpus with the Hips as an output joint, in the heading frame."""
    root = tmp_path_factory.mktemp("heading")
    config = load_config(overrides={"corpus": {"heading": "remove"}})
    prep = prepare_config(config, test_pattern="*_002", save_bvh=True,
                          joints=INPUT_JOINTS + OUTPUTS, input_joints=INPUT_JOINTS,
                          output_joints=OUTPUTS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)   # few frames per state
        prepare_synthetic(root / "corpus", styles=list(STYLES), takes=2, seconds=5.0,
                          config=prep)
        train_models(root / "corpus", root / "models", train_config())
    return root


def _turned(motion, yaw):
    pose = motion.pose()
    turn = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0])).as_matrix()
    rot, trans = pose.rotations.copy(), pose.translations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    trans[:, 0] = np.einsum("tab,tb->ta", turn, trans[:, 0])
    return Motion.from_pose(motion.skeleton, Pose(rot, trans), motion.frame_time, motion.name)


OLD_MANIFEST = Path(__file__).parent.parent / "fixtures" / "corpus" / "manifest_v1_01ba4e3.json"


def test_the_corpus_manifest_round_trips_the_heading(heading_models, tmp_path):
    m = Manifest.read(heading_models / "corpus")
    assert m.features.heading == "remove" and m.features.heading_joint == "Hips"
    m.write(tmp_path / "again.json")
    back = Manifest.read(tmp_path / "again.json").features
    assert back.heading == "remove" and back.heading_start == m.features.heading_start
    np.testing.assert_array_equal(back.heading_joint_axis, m.features.heading_joint_axis)
    # a manifest written before the setting existed has no field: "keep"
    assert "heading" not in json.loads(OLD_MANIFEST.read_text())["features"]
    assert Manifest.read(OLD_MANIFEST).features.heading == "keep"


def test_reconstruct_writes_the_input_takes_own_heading(heading_models, tmp_path):
    """A take turned by 90 deg and one turning slowly come out with the same
    legs and heading-free Hips as the original, and the Hips carry the input
    take's turn."""
    spec = Manifest.read(heading_models / "corpus").features
    src = read_bvh(heading_models / "corpus" / "bvh" / "walk_normal_002.bvh")
    t = np.arange(src.n_frames) * src.frame_time
    write_bvh(tmp_path / "straight.bvh", src)
    reconstruct_file(heading_models / "models", tmp_path / "straight.bvh", tmp_path / "s_out.bvh")
    straight = read_bvh(tmp_path / "s_out.bvh")
    for yaw in (np.full(src.n_frames, np.pi / 2), np.radians(15.0) * t):
        turned = _turned(src, yaw)
        write_bvh(tmp_path / "turned.bvh", turned)
        reconstruct_file(heading_models / "models", tmp_path / "turned.bvh",
                         tmp_path / "t_out.bvh")
        out = read_bvh(tmp_path / "t_out.bvh")
        # the input's turn on the output's Hips: the input's heading is put back
        np.testing.assert_allclose(F.take_heading(out, spec) - F.take_heading(straight, spec),
                                   yaw, atol=1e-3)
        hips = out.skeleton.index("Hips")
        turn = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0])).as_matrix()
        np.testing.assert_allclose(out.pose().rotations[:, hips],
                                   turn @ straight.pose().rotations[:, hips], atol=1e-4)
        # near the turned take's real Hips (a heading-bearing model would be
        # off by the turn: 90 deg)
        off = (Rotation.from_matrix(out.pose().rotations[:, hips]).inv()
               * Rotation.from_matrix(turned.pose().rotations[:, hips])).magnitude()
        assert np.degrees(np.mean(off)) < 10.0
        # the same heading-free reconstruction (BVH text keeps ~6 digits)
        np.testing.assert_allclose(F.extract_features(out, spec),
                                   F.extract_features(straight, spec), atol=1e-3)


def test_evaluation_says_the_hips_are_heading_free(heading_models):
    result = evaluate(heading_models / "corpus", heading_models / "models",
                      conditions=(("recipe defaults", {}),), baselines=False)
    assert result["heading"] == "remove"
    assert "the hips in the take's heading frame" in format_table(result)


def test_a_bad_heading_key_is_named(tmp_path):
    path = tmp_path / "r.toml"
    path.write_text('[corpus]\nheading = "off"\n', encoding="utf-8")
    with pytest.raises(HTKFormatError, match=r"\[corpus\] heading must be one of keep, "
                                             r"remove, got 'off'"):
        load_config(path)
    assert load_config()["corpus"]["heading"] == "keep"
