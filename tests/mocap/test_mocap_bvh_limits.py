"""BVH files at the edges: deep hierarchies, frame counts the file cannot hold."""
import sys

import numpy as np
import pytest

from gaitkit.errors import HTKFormatError
from gaitkit.mocap.bvh import format_bvh, parse_bvh, read_bvh, write_bvh


def _chain(depth, frames=2, channels="CHANNELS 3 Zrotation Xrotation Yrotation"):
    """A root and `depth` joints, each the child of the one before."""
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", channels]
    for i in range(depth):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", channels]
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * (depth + 1)
    n = (depth + 1) * (3 if channels.split()[1] == "3" else 0)
    # seed 1000: any values will do
    values = np.random.default_rng(1000).uniform(-10, 10, size=(frames, n)).round(3)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0333333"]
    lines += [" ".join(repr(float(v)) for v in row) for row in values]
    return "\n".join(lines) + "\n", values


def test_a_hierarchy_deeper_than_the_recursion_limit_reads_and_writes():
    depth = sys.getrecursionlimit() + 200
    text, values = _chain(depth)
    m = parse_bvh(text, "deep.bvh")
    assert m.skeleton.n_joints == depth + 1
    assert list(m.skeleton.parents[:4]) == [-1, 0, 1, 2]
    assert m.skeleton.parents[-1] == depth - 1
    np.testing.assert_array_equal(m.values, values)
    back = parse_bvh(format_bvh(m), "<roundtrip>")
    assert back.skeleton.same_as(m.skeleton)
    np.testing.assert_array_equal(back.values, values)
    # the last joint hangs one unit above the one before: forward kinematics
    # over the whole chain works too
    assert m.positions().shape == (2, depth + 1, 3)


def test_a_deep_hierarchy_left_open_is_a_format_error():
    text, _ = _chain(1500)
    broken = text.replace("}\n}\nMOTION", "}\nMOTION")
    with pytest.raises(HTKFormatError, match=r"deep.bvh:\d+: expected '\}' closing joint r "
                                             r"\(hierarchy ends here\)"):
        parse_bvh(broken, "deep.bvh")


NO_CHANNELS = ("HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n"
               "MOTION\nFrames: {n}\nFrame Time: 0.0333\n")


def test_frames_of_a_skeleton_without_channels_must_be_in_the_file(tmp_path):
    path = tmp_path / "fixed.bvh"
    path.write_text(NO_CHANNELS.replace("{n}", "20000000"))
    assert path.stat().st_size < 120
    with pytest.raises(HTKFormatError,
                       match=r"fixed.bvh:13: 'Frames: 20000000' but the file has 0 frame lines "
                             r"\(a skeleton without channels has one blank line per frame\)"):
        read_bvh(path)


def test_a_frame_count_beyond_any_integer_type_is_a_format_error(tmp_path):
    path = tmp_path / "huge.bvh"
    path.write_text(NO_CHANNELS.replace("{n}", "1" + "0" * 23))
    with pytest.raises(HTKFormatError, match=r"huge.bvh:13: 'Frames: 1" + "0" * 23):
        read_bvh(path)
    path.write_text(NO_CHANNELS.replace("{n}", "1e23"))
    with pytest.raises(HTKFormatError,
                       match=r"huge.bvh:11: expected a whole number of frames, found '1e23'"):
        read_bvh(path)


def test_blank_frame_lines_of_a_skeleton_without_channels(tmp_path):
    text = NO_CHANNELS.replace("{n}", "3") + "\n\n\n"
    m = parse_bvh(text, "fixed.bvh")
    assert m.values.shape == (3, 0)
    write_bvh(tmp_path / "again.bvh", m)
    assert read_bvh(tmp_path / "again.bvh").n_frames == 3
    with pytest.raises(HTKFormatError, match=r"fixed.bvh:14:1: '1.5' on a frame line, but the "
                                             r"hierarchy has no channels"):
        parse_bvh(NO_CHANNELS.replace("{n}", "3") + "\n1.5\n\n", "fixed.bvh")
