"""The heading frame of the root-most feature joint (``heading = "remove"``)."""
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gaitkit.errors import UsageError
from gaitkit.mocap.bvh import Motion
from gaitkit.mocap.features import (
    HEADING_SMOOTH_SECONDS,
    FeatureSpec,
    extract_features,
    features_to_pose,
    make_spec,
    smooth_heading,
    take_heading,
)
from gaitkit.mocap.skeleton import Pose
from gaitkit.mocap.synthetic import walk


def _turned(motion: Motion, yaw) -> Motion:
    """`motion` with its root (the Hips) turned about +y by `yaw` (radians,
    one per frame): world rotation and position, as a walk in another
    direction."""
    pose = motion.pose()
    turn = Rotation.from_rotvec(np.outer(np.broadcast_to(yaw, (motion.n_frames,)),
                                         [0.0, 1.0, 0.0])).as_matrix()
    rot, trans = pose.rotations.copy(), pose.translations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    trans[:, 0] = np.einsum("tab,tb->ta", turn, trans[:, 0])
    return Motion.from_pose(motion.skeleton, Pose(rot, trans), motion.frame_time, motion.name)


def _angles(a, b):
    """Geodesic angle (radians) between rotation matrices, shape (T, J)."""
    rel = np.einsum("...ba,...bc->...ac", a, b)
    cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(cos)


@pytest.fixture(scope="module")
def straight():
    return walk("normal", seconds=6.0, seed=3)


@pytest.fixture(scope="module")
def spec_remove(straight):
    return make_spec(straight, heading="remove")


def test_heading_joint_is_the_root_most_feature_joint(straight, spec_remove):
    assert spec_remove.heading_joint == "Hips"
    keep = make_spec(straight)
    assert keep.heading == "keep" and keep.heading_joint_axis is None
    no_hips = make_spec(straight, ["Spine", "LeftUpLeg", "LeftLeg"], heading="remove")
    assert no_hips.heading_joint in ("Spine", "LeftUpLeg")   # both one below the root
    assert no_hips.heading_joint == "Spine"                    # the first in file order


@pytest.mark.parametrize("kind", ["constant 90 deg", "slow turn"])
def test_a_turned_walk_has_the_heading_free_features_of_the_straight_one(
        straight, spec_remove, kind):
    n = straight.n_frames
    t = np.arange(n) * straight.frame_time
    yaw = (np.full(n, np.pi / 2) if kind == "constant 90 deg"
           else np.radians(20.0) * t)                          # 20 deg/s, 120 deg in 6 s
    turned = _turned(straight, yaw)
    f_straight = extract_features(straight, spec_remove)
    f_turned = extract_features(turned, spec_remove)
    np.testing.assert_allclose(f_turned, f_straight, atol=1e-9)
    # the heading that was taken off is the turn's
    np.testing.assert_allclose(take_heading(turned, spec_remove) - take_heading(
        straight, spec_remove), yaw, atol=1e-9)
    # the local features (heading kept) do carry the turn on the Hips
    keep = make_spec(straight)
    hips = slice(0, 3)
    assert np.max(np.abs(extract_features(turned, keep)[:, hips]
                         - extract_features(straight, keep)[:, hips])) > 0.3
    # the turned take's own heading gives back its rotations
    pose = features_to_pose(f_turned, spec_remove, frame_time=turned.frame_time,
                            heading=take_heading(turned, spec_remove))
    idx = [turned.skeleton.index(j) for j in spec_remove.joints]
    assert np.max(_angles(pose.rotations[:, idx], turned.pose().rotations[:, idx])) < 1e-7


def test_the_pelvis_yaw_swing_stays_in_the_features(straight, spec_remove):
    """The heading is smoothed over a gait cycle: the Hips' yaw inside a step
    is not taken off with it."""
    f = extract_features(straight, spec_remove)[:, :3]
    yaw_in_frame = Rotation.from_rotvec(f).as_euler("YXZ")[:, 0]
    raw = Rotation.from_matrix(straight.pose().rotations[:, 0]).as_euler("YXZ")[:, 0]
    # the walker's pelvis swings a few degrees a step; the heading frame keeps it
    assert np.std(yaw_in_frame) > 0.5 * np.std(raw - np.mean(raw))


def test_without_a_heading_the_reference_takes_first_one_is_put_back(straight, spec_remove):
    f = extract_features(straight, spec_remove)
    default = features_to_pose(f, spec_remove, frame_time=straight.frame_time)
    given_ = features_to_pose(f, spec_remove, frame_time=straight.frame_time,
                              heading=spec_remove.heading_start)
    np.testing.assert_array_equal(default.rotations, given_.rotations)
    assert spec_remove.heading_start == pytest.approx(take_heading(straight, spec_remove)[0],
                                                      abs=1e-12)
    with pytest.raises(UsageError, match=r"heading has shape \(3,\), the features 180 frames"):
        features_to_pose(f, spec_remove, frame_time=straight.frame_time, heading=np.zeros(3))


def test_smooth_heading_keeps_a_steady_turn_and_damps_the_swing():
    frame_time = 1.0 / 30.0
    t = np.arange(300) * frame_time
    ramp = 0.3 + 0.4 * t
    np.testing.assert_allclose(smooth_heading(ramp, frame_time), ramp, atol=1e-12)
    swing = np.radians(5.0) * np.sin(2 * np.pi * 1.0 * t)      # one period per 1 s cycle
    inner = slice(60, 240)
    assert np.max(np.abs(smooth_heading(swing, frame_time)[inner])) < 0.02 * np.radians(5.0)
    assert HEADING_SMOOTH_SECONDS == 0.5


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), offset=st.floats(-10.0, 10.0),
       rate=st.floats(-1.5, 1.5), wobble=st.floats(0.0, 0.5))
def test_extract_then_invert_with_the_same_heading_is_the_identity(seed, offset, rate, wobble):
    """Law: for any yaw track, features_to_pose(extract_features(m), heading=
    take_heading(m)) gives back m's feature joints' rotations."""
    base = walk("normal", seconds=3.0, seed=seed % 1000)
    rng = np.random.default_rng(seed)
    t = np.arange(base.n_frames) * base.frame_time
    yaw = offset + rate * t + wobble * np.sin(2 * np.pi * rng.uniform(0.1, 2.0) * t
                                              + rng.uniform(0, 6))
    m = _turned(base, yaw)
    spec = make_spec(base, heading="remove")
    pose = features_to_pose(extract_features(m, spec), spec, frame_time=m.frame_time,
                            heading=take_heading(m, spec))
    idx = [m.skeleton.index(j) for j in spec.joints]
    np.testing.assert_allclose(_angles(pose.rotations[:, idx], m.pose().rotations[:, idx]),
                               0.0, atol=1e-6)


def test_the_heading_setting_round_trips_through_the_spec_dict(straight, spec_remove):
    d = json.loads(json.dumps(spec_remove.to_dict()))
    assert d["heading"] == "remove"
    back = FeatureSpec.from_dict(d)
    assert back.heading == "remove" and back.heading_joint == "Hips"
    np.testing.assert_array_equal(back.heading_joint_axis, spec_remove.heading_joint_axis)
    assert back.heading_start == spec_remove.heading_start
    np.testing.assert_array_equal(extract_features(straight, back),
                                  extract_features(straight, spec_remove))
    # "keep" writes no field (a manifest written before the setting existed
    # has none either): read back as "keep"
    keep = make_spec(straight).to_dict()
    assert "heading" not in keep and "heading_joint_axis" not in keep
    assert FeatureSpec.from_dict(keep).heading == "keep"
    assert FeatureSpec.from_dict(dict(keep, heading="keep")).heading == "keep"


def test_a_bad_heading_value_is_named(straight):
    with pytest.raises(UsageError, match=r"heading must be one of keep, remove, got 'off'"):
        make_spec(straight, heading="off")
    d = dict(make_spec(straight).to_dict(), heading="drop")
    with pytest.raises(UsageError, match=r"heading must be one of keep, remove, got 'drop'"):
        FeatureSpec.from_dict(d)
    with pytest.raises(UsageError, match=r"heading = \"remove\" needs a feature joint"):
        make_spec(straight, [], heading="remove")
    keep = make_spec(straight)
    with pytest.raises(UsageError, match=r"keeps the heading"):
        take_heading(straight, keep)
