"""Other capture set-ups: the transforms of gaitkit.mocap.capture, and what
gaitkit finds under them (steps in seconds at any frame rate, the same
features in any unit, channel order or naming, a clear error for Z-up)."""
import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import UsageError
from gaitkit.mocap import capture as C
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, parse_bvh, format_bvh
from gaitkit.mocap.skeleton import Pose
from gaitkit.mocap.steps import (find_steps, leg_joints, segment_steps, smoothing_taps,
                                 thigh_difference, up_axis_problem)
from gaitkit.mocap.synthetic import STYLE_NAMES, walk


def test_smoothing_taps_worked_example():
    # 2/15 s of frames: 5 taps at 30 fps (the reference corpus' rule), 9 at
    # 60, 17 at 120; 3 at least; None keeps the 30 fps rule
    assert smoothing_taps(1 / 30) == 5
    assert smoothing_taps(0.0333333) == 5
    assert smoothing_taps(1 / 60) == 9
    assert smoothing_taps(1 / 120) == 17
    assert smoothing_taps(1 / 24) == 5
    assert smoothing_taps(1 / 5) == 3
    assert smoothing_taps(None) == 5
    with pytest.raises(UsageError, match="frame time must be a positive"):
        smoothing_taps(0.0)


def _agree_within(a_s, b_s, lo, hi, tol):
    """Every boundary of one list inside (lo, hi) has one of the other within tol."""
    a_s, b_s = np.asarray(a_s), np.asarray(b_s)
    return (all(np.min(np.abs(b_s - t)) <= tol for t in a_s[(a_s > lo) & (a_s < hi)])
            and all(np.min(np.abs(a_s - t)) <= tol for t in b_s[(b_s > lo) & (b_s < hi)]))


@settings(max_examples=8, deadline=None)
@given(style=st.sampled_from(STYLE_NAMES), seed=st.integers(0, 50),
       fps=st.sampled_from([60.0, 90.0, 120.0]))
def test_same_walk_at_another_rate_gives_the_same_steps_in_seconds(style, seed, fps):
    # the walk at `fps`, and the same walk resampled to 30 fps: away from the
    # take's ends (where a last crossing may fall after the shorter take's
    # end) every step boundary has one of the other within one 30 fps frame
    fast = walk(style, seconds=6.0, fps=fps, seed=seed)
    slow = F.resample(fast, 30.0)
    a, b = find_steps(fast), find_steps(slow)
    end = (slow.n_frames - 1) * slow.frame_time
    assert _agree_within(np.array(a.boundaries) * fast.frame_time,
                         np.array(b.boundaries) * slow.frame_time, 0.3, end - 0.3,
                         1.0 / 30.0 + 1e-9)


def test_smoothing_in_seconds_keeps_a_jittery_120fps_take_from_an_extra_step():
    # the macho walk at 120 fps with 2 cm of jitter on every joint position
    # (seeded): smoothed over 2/15 s (17 taps) it has the steps of the clean
    # walk at 30 fps, boundaries within a 30 fps frame; with the 30 fps rule's
    # 5 taps (1/30 s at this rate) the jitter makes one step more
    fast = walk("macho", seconds=6.0, fps=120.0, seed=0)
    clean = find_steps(F.resample(fast, 30.0))
    jitter = fast.positions() + np.random.default_rng(0).normal(0.0, 2.0,
                                                                 fast.positions().shape)
    seg = find_steps(fast, positions=jitter)
    assert seg.labels == clean.labels
    np.testing.assert_allclose(np.array(seg.boundaries) / 120.0,
                               np.array(clean.boundaries) / 30.0, atol=1.0 / 30.0 + 1e-9)
    legs = leg_joints(fast.skeleton.names)
    d5, _ = thigh_difference(jitter, legs, fast.skeleton.names)          # 5 taps
    assert segment_steps(d5).n_steps == clean.n_steps + 1


def test_rate_independent_smoothing_keeps_the_30fps_result():
    # at 30 fps the frame-time smoothing is the 5-tap rule: nothing moves
    m = walk("normal", seconds=5.0, fps=30.0, seed=3)
    legs = leg_joints(m.skeleton.names)
    d_rate, _ = thigh_difference(m.positions(), legs, m.skeleton.names, m.frame_time)
    d_rule, _ = thigh_difference(m.positions(), legs, m.skeleton.names)
    np.testing.assert_array_equal(d_rate, d_rule)


def _rotated_z_up(motion):
    """The motion turned so +Z is up (the root's rotation and translation)."""
    pose = motion.pose()
    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +Y -> +Z
    rot = pose.rotations.copy()
    trans = pose.translations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    trans[:, 0] = trans[:, 0] @ turn.T
    return Motion.from_pose(motion.skeleton, Pose(rot, trans), motion.frame_time, motion.name)


def test_up_axis_problem_names_a_z_up_take():
    m = walk("normal", seconds=3.0, fps=30.0, seed=0)
    legs = leg_joints(m.skeleton.names)
    assert up_axis_problem(m.positions(), legs, m.skeleton.names) is None
    z = _rotated_z_up(m)
    text = up_axis_problem(z.positions(), legs, z.skeleton.names)
    assert text is not None and "point along -Z, not down the Y axis" in text
    assert "re-export the take Y-up" in text


def test_rescale_keeps_rotations_and_scales_positions():
    m = walk("proud", seconds=3.0, fps=30.0, seed=1)
    small = C.rescale(m, 0.01)
    spec = F.make_spec(m)
    np.testing.assert_allclose(F.extract_features(small, F.make_spec(small)),
                               F.extract_features(m, spec), atol=1e-9)
    np.testing.assert_allclose(small.positions(), 0.01 * m.positions(), rtol=1e-9, atol=1e-12)
    assert find_steps(small).boundaries == find_steps(m).boundaries
    with pytest.raises(UsageError, match="scale factor must be a positive"):
        C.rescale(m, -1.0)


@settings(max_examples=6, deadline=None)
@given(order=st.sampled_from(["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]),
       seed=st.integers(0, 20))
def test_reorder_channels_gives_the_same_rotations(order, seed):
    m = walk("happy", seconds=2.0, fps=30.0, seed=seed)
    r = C.reorder_channels(m, order)
    assert all(ch[-3:] == tuple(f"{a}rotation" for a in order) for ch in r.skeleton.channels)
    # through the BVH text (6 decimals) and back: the same poses
    back = parse_bvh(format_bvh(r))
    np.testing.assert_allclose(back.pose().rotations, m.pose().rotations, atol=1e-5)
    assert find_steps(back).boundaries == find_steps(m).boundaries


def test_rename_joints_and_its_errors():
    m = walk("normal", seconds=2.0, fps=30.0, seed=0)
    r = C.rename_joints(m, {"LeftUpLeg": "Oberschenkel_li"})
    assert r.skeleton.names[m.skeleton.index("LeftUpLeg")] == "Oberschenkel_li"
    np.testing.assert_array_equal(r.values, m.values)
    with pytest.raises(UsageError, match="'Nope' to rename are not in the skeleton"):
        C.rename_joints(m, {"Nope": "x"})
    with pytest.raises(UsageError, match="two joints the name"):
        C.rename_joints(m, {"LeftUpLeg": "Hips"})


def test_retime_worked_example():
    # 91 frames at 30 fps (3 s) 1.5 x as fast: resampled at 20 fps (2 s of
    # frames, 61), played at 30 fps: 2 s long, every step 2/3 as long
    m = walk("normal", seconds=91 / 30.0, fps=30.0, seed=0)
    assert m.n_frames == 91
    fast = C.retime(m, 1.5)
    assert fast.n_frames == 61 and fast.frame_time == m.frame_time
    np.testing.assert_allclose(fast.values[::2][:10], F.resample(m, 20.0).values[::2][:10])
    with pytest.raises(UsageError, match="tempo must be a positive"):
        C.retime(m, 0.0)


def test_reorder_channels_rejects_an_unknown_order():
    m = walk("normal", seconds=1.0, fps=30.0, seed=0)
    with pytest.raises(UsageError, match="rotation order must be one of"):
        C.reorder_channels(m, "XXY")
    # a joint with no rotation channel keeps none
    sk = m.skeleton
    channels = list(sk.channels)
    channels[0] = ("Xposition", "Yposition", "Zposition")
    flat = dataclasses.replace(sk, channels=tuple(channels))
    mm = Motion(flat, m.frame_time, np.delete(m.values, [3, 4, 5], axis=1), m.name)
    assert C.reorder_channels(mm, "XYZ").skeleton.channels[0] == channels[0]
