"""gaitkit.recipe.view and ``gaitkit view``: the numpy parts (frames,
kinematics, camera, highlights, labels) without matplotlib, the three
output formats checked by reading them back, bad input, and the recipe's
hooks (reconstruct --view, evaluate --view, write_test_views)."""
from __future__ import annotations

import json
import os
import re
import shutil
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gaitkit.cli.main import cli
from gaitkit.errors import GaitkitError, GaitkitWarning, HTKFormatError, UsageError
from gaitkit.htk.label import Label, Transcription, write_lab, write_mlf
from gaitkit.mocap.features import resample
from gaitkit.mocap.bvh import Motion, read_bvh, write_bvh
from gaitkit.mocap.skeleton import Pose
from gaitkit.mocap.synthetic import walk
from gaitkit.recipe import view as V
from tiny_recipe import OUTPUT_JOINTS

RATE = 30.0


@pytest.fixture(autouse=True)
def _quiet_regularisation():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        yield


@pytest.fixture(scope="module")
def takes(tmp_path_factory):
    """Two 2 s walker takes (normal and proud, seeds 1 and 2) as BVH files."""
    folder = tmp_path_factory.mktemp("takes")
    paths = []
    for style, seed in (("normal", 1), ("proud", 2)):
        p = folder / f"walk_{style}.bvh"
        write_bvh(p, walk(style, seconds=2.0, fps=RATE, seed=seed))
        paths.append(p)
    return paths


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def page_data(path):
    """The frames embedded in a view page."""
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script type="application/json" id="gaitkit-data">(.*?)</script>', text,
                  re.S)
    assert m is not None
    return json.loads(m.group(1).replace("<\\/", "</"))


def _rotated(motion, joint, degrees, frames):
    """`motion` with `joint` turned by `degrees` more about its x axis on `frames`."""
    pose = motion.pose()
    rot = pose.rotations.copy()
    j = motion.skeleton.index(joint)
    extra = Rotation.from_euler("x", degrees, degrees=True).as_matrix()
    rot[frames, j] = rot[frames, j] @ extra
    return Motion.from_pose(motion.skeleton, Pose(rot, pose.translations), motion.frame_time,
                            motion.name + "_bent")


# ---------------------------------------------------------------- frame choice
@pytest.mark.parametrize("text, expected", [("10:20", (10, 20)), (":5", (None, 5)),
                                            ("5:", (5, None)), (":", (None, None)),
                                            (None, (None, None)), (" 3 : 7 ", (3, 7))])
def test_parse_frame_range(text, expected):
    assert V.parse_frame_range(text) == expected


@pytest.mark.parametrize("text, message", [("5", "must be START:END"),
                                           ("1:2:3", "must be START:END"),
                                           ("a:9", "'a' is not a frame number"),
                                           ("-1:9", "frame numbers start at 0")])
def test_parse_frame_range_errors(text, message):
    with pytest.raises(UsageError, match=message):
        V.parse_frame_range(text)


def test_select_frames_clips_the_end_and_refuses_empty_and_long_ranges():
    assert V.select_frames((None, None), 60) == (0, 60)
    assert V.select_frames((10, 500), 60) == (10, 60)
    with pytest.raises(UsageError, match=r"a\.bvh: empty frame range 70:60 \(frames 0:60"):
        V.select_frames((70, None), 60, what="a.bvh")
    with pytest.raises(UsageError, match="empty frame range 5:5"):
        V.select_frames((5, 5), 60)
    with pytest.raises(UsageError, match="50 frames are more than --max-frames 40"):
        V.select_frames((10, None), 60, max_frames=40)
    assert V.select_frames((20, None), 60, max_frames=40) == (20, 60)


@pytest.mark.parametrize("name, fmt", [("a.html", "html"), ("a.HTM", "html"),
                                       ("x/y.gif", "gif"), ("b.mp4", "mp4")])
def test_output_format(name, fmt):
    assert V.output_format(name) == fmt


@pytest.mark.parametrize("name", ["a.avi", "a", "a.html.txt"])
def test_output_format_unknown_extension_names_the_file(name):
    with pytest.raises(UsageError, match=re.escape(name) + ": unknown output extension"):
        V.output_format(name)


# ------------------------------------------------------------------ kinematics
def test_take_points_are_the_joints_then_the_end_sites():
    m = walk("normal", seconds=1.0, fps=RATE, seed=0)
    points, parents, rot = V.take_points(m, 5, 12)
    n_ends = sum(e is not None for e in m.skeleton.end_sites)
    assert points.shape == (7, m.skeleton.n_joints + n_ends, 3)
    assert rot.shape == (7, m.skeleton.n_joints, 3, 3)
    np.testing.assert_allclose(points[:, :m.skeleton.n_joints], m.positions()[5:12],
                               rtol=0, atol=1e-9)
    assert list(parents[:m.skeleton.n_joints]) == list(m.skeleton.parents)
    assert all(0 <= p < m.skeleton.n_joints for p in parents[m.skeleton.n_joints:])


def test_rotation_difference_worked_example():
    a = Rotation.from_euler("z", 0, degrees=True).as_matrix()
    b = Rotation.from_euler("z", 30, degrees=True).as_matrix()
    c = Rotation.from_euler("x", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(V.rotation_difference_deg(a, b), 30.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(V.rotation_difference_deg(b, b), 0.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(V.rotation_difference_deg(np.stack([a, c]), np.stack([c, a])),
                               [90.0, 90.0], rtol=0, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_rotation_difference_is_the_relative_rotations_angle(seed):
    # seeded by hypothesis' integer: random rotation pairs
    rng = np.random.default_rng(seed)
    ra = Rotation.random(5, random_state=rng)
    rb = Rotation.random(5, random_state=rng)
    got = V.rotation_difference_deg(ra.as_matrix(), rb.as_matrix())
    np.testing.assert_allclose(got, np.degrees((ra.inv() * rb).magnitude()), rtol=0,
                               atol=1e-5)
    np.testing.assert_allclose(got, V.rotation_difference_deg(rb.as_matrix(), ra.as_matrix()),
                               rtol=0, atol=1e-9)


def test_highlight_marks_the_bent_joint_on_the_bent_frames_only():
    m = walk("normal", seconds=1.0, fps=RATE, seed=0)
    bent = _rotated(m, "LeftLeg", 40.0, slice(10, 20))
    _, _, ra = V.take_points(m)
    _, _, rb = V.take_points(bent)
    names = m.skeleton.names
    masks = V.highlight_masks([ra, rb], [names, names], 20.0)
    assert not masks[0].any()                       # the reference is never marked
    expected = np.zeros_like(masks[1])
    expected[10:20, m.skeleton.index("LeftLeg")] = True
    np.testing.assert_array_equal(masks[1], expected)
    assert not V.highlight_masks([ra, rb], [names, names], 45.0)[1].any()
    assert not V.highlight_masks([ra, rb], [names, names], None)[1].any()


def test_highlight_matches_joints_by_name_across_skeletons():
    m = walk("normal", seconds=1.0, fps=RATE, seed=0)
    _, _, ra = V.take_points(m)
    names = list(m.skeleton.names)
    # the second take lists its joints in another order and has one the first lacks
    order = list(range(len(names)))[::-1]
    rb = np.concatenate([ra[:, order], ra[:, :1]], axis=1).copy()
    names_b = [names[j] for j in order] + ["Extra"]
    j = names_b.index("RightLeg")
    rb[:, j] = rb[:, j] @ Rotation.from_euler("y", 60, degrees=True).as_matrix()
    rb[:, -1] = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    mask = V.highlight_masks([ra, rb], [names, names_b], 10.0)[1]
    assert mask.shape == (ra.shape[0], len(names_b))
    assert set(np.flatnonzero(mask.any(axis=0))) == {j}


# ----------------------------------------------------------------------- camera
def test_camera_side_view_worked_example():
    # walking along +Z with +Y up: the walker's right is -X (Z x Y); from
    # there the walk goes to the screen's right, Y stays up
    basis = V.camera_basis([0.0, 0.0, 1.0], azimuth=0.0, elevation=0.0)
    np.testing.assert_allclose(basis, [[0, 0, 1], [0, 1, 0], [1, 0, 0]], rtol=0, atol=1e-12)
    front = V.camera_basis([0.0, 0.0, 1.0], azimuth=90.0, elevation=0.0)
    np.testing.assert_allclose(front[2], [0, 0, -1], rtol=0, atol=1e-12)   # looks back at it
    with pytest.raises(UsageError, match="elevation must be between -89 and 89"):
        V.camera_basis([0.0, 0.0, 1.0], elevation=90.0)
    with pytest.raises(UsageError, match="horizontal component"):
        V.camera_basis([0.0, 1.0, 0.0])


@settings(max_examples=60, deadline=None)
@given(st.floats(-360, 360), st.floats(-89, 89), st.floats(0, 2 * np.pi))
def test_camera_basis_is_a_right_handed_orthonormal_frame(azimuth, elevation, heading):
    basis = V.camera_basis([np.sin(heading), 0.0, np.cos(heading)], azimuth, elevation)
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), rtol=0, atol=1e-9)
    # screen x is horizontal, screen up never points down
    assert abs(basis[0, 1]) < 1e-9 and basis[1, 1] > 0
    np.testing.assert_allclose(np.cross(basis[0], basis[1]), -basis[2], rtol=0, atol=1e-9)


def test_project_follows_the_pelvis_and_shifts_the_world():
    m = walk("normal", seconds=2.0, fps=RATE, seed=0)
    points, parents, _ = V.take_points(m)
    hips = m.skeleton.index("Hips")
    forward = V.walk_direction(points, parents, hips)
    np.testing.assert_allclose(forward, [0, 0, 1], rtol=0, atol=0.05)
    basis = V.camera_basis(forward, 0.0, 0.0)
    xy, shift = V.project(points, basis, points[:, hips])
    np.testing.assert_allclose(xy[:, hips, 0], 0.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(xy[:, hips, 1], points[:, hips, 1], rtol=0, atol=1e-9)
    # the world origin moves back as the walker moves on
    travel = points[-1, hips] @ basis[0] - points[0, hips] @ basis[0]
    np.testing.assert_allclose(shift[-1, 0] - shift[0, 0], -travel, rtol=1e-9, atol=1e-9)


def test_walk_direction_on_the_spot_uses_the_forward_leaf_bones():
    m = walk("normal", seconds=2.0, fps=RATE, seed=0)
    points, parents, _ = V.take_points(m)
    hips = m.skeleton.index("Hips")
    still = points - points[:, hips:hips + 1] * np.array([1.0, 0.0, 1.0])   # no travel
    np.testing.assert_allclose(V.walk_direction(still, parents, hips), [0, 0, 1], rtol=0,
                               atol=0.2)


# ----------------------------------------------------------------------- labels
def _steps(names, seconds):
    t = np.cumsum([0.0] + list(seconds))
    return [Label.from_seconds(a, b, n) for a, b, n in zip(t[:-1], t[1:], names)]


def test_label_track_of_steps_and_lookup_at_frame_centres():
    track = V.label_track(Transcription.from_labels(_steps("LRL", [0.5, 0.5, 0.5])))
    assert track.steps == ("L", "R", "L") and track.states == ("", "", "")
    times = (np.arange(50) + 0.5) / RATE           # 50 frames at 30 fps
    steps, states = V.labels_at_frames(track, times)
    assert steps[:15] == ["L"] * 15 and steps[15:30] == ["R"] * 15
    assert steps[30:45] == ["L"] * 15 and steps[45:] == [""] * 5   # after the last label
    assert states == [""] * 50
    assert V.labels_at_frames(None, times) == ([""] * 50, [""] * 50)


def test_label_track_of_states_and_steps():
    # HVite -f: state lines, the step as their first auxiliary label
    states = [Label.from_seconds(0.0, 0.2, "L[2]"), Label.from_seconds(0.2, 0.5, "L[3]"),
              Label.from_seconds(0.5, 1.0, "R[2]")]
    models = [Label.from_seconds(0.0, 0.5, "L"), Label.from_seconds(0.5, 1.0, "R")]
    track = V.label_track(Transcription.from_levels([states, models]))
    assert track.steps == ("L", "L", "R") and track.states == ("L[2]", "L[3]", "R[2]")
    steps, names = V.labels_at_frames(track, [0.1, 0.3, 0.7])
    assert steps == ["L", "L", "R"] and names == ["L[2]", "L[3]", "R[2]"]


def test_track_from_frames_and_from_manifest_steps():
    track = V.track_from_frames(list("LLLRRR"), [2, 2, 3, 2, 2, 2], 0.1)
    assert track.steps == ("L", "L", "R") and track.states == ("2", "3", "2")
    np.testing.assert_allclose(track.starts, [0.0, 0.2, 0.3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(track.ends, [0.2, 0.3, 0.6], rtol=0, atol=1e-12)
    with pytest.raises(UsageError, match="6 frame labels but 2 states"):
        V.track_from_frames(list("LLLRRR"), [2, 2], 0.1)
    steps = V.track_from_steps([(3, 9, "R"), (0, 3, "L")], 0.1)
    assert steps.steps == ("L", "R")
    np.testing.assert_allclose(steps.ends, [0.3, 0.9], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------ scene
def test_scene_of_identical_takes_has_no_highlight_and_equal_figures():
    m = walk("normal", seconds=1.0, fps=RATE, seed=0)
    scene = V.build_scene([V.ViewTake(m, "a"), V.ViewTake(m, "b")], frames=(3, 20))
    assert scene.n_frames == 17 and scene.start == 3 and scene.fps == RATE
    assert not any(t.highlight.any() for t in scene.takes)
    np.testing.assert_array_equal(scene.takes[0].xy, scene.takes[1].xy)
    xmin, xmax, ymin, ymax = scene.bounds
    xy = scene.takes[0].xy
    assert xmin < xy[..., 0].min() and xy[..., 0].max() < xmax
    assert ymin < xy[..., 1].min() and xy[..., 1].max() < ymax


def test_scene_resamples_another_frame_rate_to_the_first_takes():
    a = walk("normal", seconds=2.0, fps=30.0, seed=0)
    b = resample(a, 60.0)                          # the same walk at twice the rate
    scene = V.build_scene([V.ViewTake(a, "a"), V.ViewTake(b, "b")])
    assert b.n_frames == 2 * a.n_frames - 1 and scene.n_frames == a.n_frames
    assert scene.takes[1].note == "resampled from 60 to 30 fps" and scene.takes[0].note == ""
    # the same walk at two rates: after resampling, the same figure
    np.testing.assert_allclose(scene.takes[1].xy, scene.takes[0].xy, rtol=0, atol=1.0)


def test_scene_bad_options():
    m = walk("normal", seconds=1.0, fps=RATE, seed=0)
    with pytest.raises(UsageError, match="no takes to view"):
        V.build_scene([])
    with pytest.raises(UsageError, match="fps must be a positive number"):
        V.build_scene([V.ViewTake(m)], fps=0.0)
    with pytest.raises(UsageError, match="empty frame range 40:30"):
        V.build_scene([V.ViewTake(m, source="m.bvh")], frames=(40, None))


# -------------------------------------------------------------------- formats
def test_html_page_is_self_contained_with_every_frame(takes, tmp_path):
    out = tmp_path / "v.html"
    scene = V.view_files(takes, out, frames=(5, 50))
    data = page_data(out)
    assert data["n_frames"] == 45 == scene.n_frames and data["start"] == 5
    for t in data["takes"]:
        assert len(t["xy"]) == 45 and len(t["hl"]) == 45 and len(t["lab"]) == 45
    assert [t["title"] for t in data["takes"]] == ["walk_normal", "walk_proud"]
    text = out.read_text(encoding="utf-8")
    # one file: no fetched script, style, image or font
    assert not re.search(r"(src|href)\s*=|https?://|@import|url\(", text)
    # the two styles differ by more than 20 degrees somewhere, the reference never
    assert any(t for t in data["takes"][1]["hl"]) and not any(data["takes"][0]["hl"])


def test_html_labels_from_an_mlf_and_a_label_file(takes, tmp_path):
    mlf = tmp_path / "steps.mlf"
    write_mlf(mlf, {"*/walk_normal.lab": Transcription.from_labels(_steps("LR", [1.0, 1.0]))})
    lab = tmp_path / "walk_proud.lab"
    write_lab(lab, Transcription.from_labels(_steps("RL", [0.5, 1.5])))
    out = tmp_path / "v.html"
    V.view_files(takes, out, labels=[mlf, lab])
    data = page_data(out)
    normal, proud = data["takes"]
    assert [normal["labels"][i] for i in normal["lab"][:2]] == [["L", ""], ["L", ""]]
    assert normal["labels"][normal["lab"][40]] == ["R", ""]
    assert proud["labels"][proud["lab"][10]] == ["R", ""]
    assert proud["labels"][proud["lab"][20]] == ["L", ""]


def test_labels_that_name_no_take(takes, tmp_path):
    lab = tmp_path / "other.lab"
    write_lab(lab, Transcription.from_labels(_steps("L", [1.0])))
    with pytest.raises(UsageError, match=r"other\.lab: a label file is matched to the take "
                                         r"of the same name.*walk_normal, walk_proud"):
        V.view_files(takes, tmp_path / "v.html", labels=[lab])
    mlf = tmp_path / "none.mlf"
    write_mlf(mlf, {"*/else.lab": Transcription.from_labels(_steps("L", [1.0]))})
    with pytest.raises(UsageError, match=r"none\.mlf: no entry for any take"):
        V.view_files(takes, tmp_path / "v.html", labels=[mlf])
    assert not (tmp_path / "v.html").exists()


def test_gif_frame_count_and_size(takes, tmp_path):
    pytest.importorskip("matplotlib")
    from PIL import Image

    out = tmp_path / "v.gif"
    scene = V.view_files(takes, out, frames=(0, 24), fps=12.0)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == 24 == scene.n_frames
        width, height = im.size
        assert height == 360 + 26 + 34 and width % 2 == 0 and width > 2 * 150
        # GIF keeps frame durations in hundredths of a second: 83 ms frames
        # alternate 80 and 90 ms so that 24 frames last exactly 2 s
        durations = []
        for k in range(im.n_frames):
            im.seek(k)
            durations.append(im.info["duration"])
        assert set(durations) == {80, 90} and sum(durations) == 2000
        # frames differ (the figures move) and are not blank
        im.seek(0)
        first = np.asarray(im.convert("L"), dtype=np.float64)
        im.seek(12)
        later = np.asarray(im.convert("L"), dtype=np.float64)
    assert first.var() > 10.0 and np.abs(first - later).max() > 50.0
    overlay = tmp_path / "o.gif"
    V.view_files(takes, overlay, frames=(0, 6), overlay=True)
    with Image.open(overlay) as im:
        assert im.n_frames == 6 and im.size[0] < width      # one panel, not two


def test_mp4_needs_ffmpeg_and_leaves_nothing(takes, tmp_path, monkeypatch):
    matplotlib = pytest.importorskip("matplotlib")
    monkeypatch.setitem(matplotlib.rcParams, "animation.ffmpeg_path", "no-such-ffmpeg")
    out = tmp_path / "v.mp4"
    with pytest.raises(GaitkitError, match=r"v\.mp4: MP4 needs ffmpeg, which was not found "
                                           r"\('no-such-ffmpeg' is not on the PATH\)"):
        V.view_files(takes, out, frames=(0, 5))
    assert os.listdir(tmp_path) == []


def test_mp4_frame_count(takes, tmp_path):
    pytest.importorskip("matplotlib")
    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg is not installed (MP4 output needs it)")
    import subprocess

    out = tmp_path / "v.mp4"
    V.view_files(takes, out, frames=(0, 15))
    assert out.read_bytes()[4:8] == b"ftyp"
    if shutil.which("ffprobe") is None:
        pytest.skip("ffprobe is not installed (to count the MP4's frames)")
    probe = subprocess.run(["ffprobe", "-v", "error", "-count_frames", "-select_streams", "v:0",
                            "-show_entries", "stream=nb_read_frames,width,height",
                            "-of", "json", str(out)], capture_output=True, text=True,
                           check=True, timeout=60)
    stream = json.loads(probe.stdout)["streams"][0]
    assert int(stream["nb_read_frames"]) == 15 and stream["height"] == 420


def test_a_failure_while_writing_leaves_no_partial_file(takes, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    real = V._caption
    calls = []

    def failing(track, k):
        calls.append(k)
        if len(calls) > 7:
            raise RuntimeError("disk on fire")
        return real(track, k)
    monkeypatch.setattr(V, "_caption", failing)
    with pytest.raises(RuntimeError, match="disk on fire"):
        V.view_files(takes, tmp_path / "v.gif", frames=(0, 10))
    assert os.listdir(tmp_path) == []


def test_bad_bvh_names_the_file_and_writes_nothing(takes, tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n", encoding="ascii")
    with pytest.raises(HTKFormatError,
                       match=r"broken\.bvh:5: expected OFFSET value of joint Hips"):
        V.view_files([takes[0], bad], tmp_path / "v.html")
    assert sorted(os.listdir(tmp_path)) == ["broken.bvh"]


# ------------------------------------------------------------------------ CLI
def test_cli_view_html_side_by_side_and_overlay(takes, tmp_path):
    out = tmp_path / "v.html"
    res = run("view", *takes, "-o", out, "--frames", "10:40", "--azimuth", "30",
              "--elevation", "20", "--highlight", "0", "--name", "true", "--name", "other")
    assert res.exit_code == 0, (res.output, res.exception)
    assert f"2 take(s), 30 frames from frame 10 -> {out}" in res.stdout
    data = page_data(out)
    assert data["n_frames"] == 30 and not data["overlay"]
    assert [t["title"] for t in data["takes"]] == ["true", "other"]
    assert not any(any(h) for t in data["takes"] for h in t["hl"])      # --highlight 0: off
    res = run("-q", "view", *takes, "-o", out, "--overlay", "--fps", "10")
    assert res.exit_code == 0 and res.stdout == ""
    data = page_data(out)
    assert data["overlay"] and data["fps"] == 10.0 and len(data["panels"]) == 1


@pytest.mark.parametrize("args, message", [
    (["-o", "{tmp}/v.avi"], "v.avi: unknown output extension '.avi'"),
    (["-o", "{tmp}/v.html", "--frames", "90:"], "empty frame range 90:60"),
    (["-o", "{tmp}/v.html", "--max-frames", "30"], "60 frames are more than --max-frames 30"),
])
def test_cli_view_errors_exit_1_and_write_nothing(takes, tmp_path, args, message):
    res = run("view", *takes, *[a.format(tmp=tmp_path) for a in args])
    assert res.exit_code == 1, (res.output, res.exception)
    assert "gaitkit: error: " in res.stderr and message in res.stderr
    assert "Traceback" not in res.output
    assert os.listdir(tmp_path) == []


def test_cli_view_bad_bvh_and_usage(takes, tmp_path):
    bad = tmp_path / "notbvh.bvh"
    bad.write_text("hello\n", encoding="ascii")
    res = run("view", takes[0], bad, "-o", tmp_path / "v.html")
    assert res.exit_code == 1 and "notbvh.bvh" in res.stderr
    assert not (tmp_path / "v.html").exists()
    res = run("view", takes[0], "-o", tmp_path / "v.html", "--elevation", "95")
    assert res.exit_code == 2 and "'--elevation'" in res.stderr
    res = run("view", "-o", tmp_path / "v.html")
    assert res.exit_code == 2 and "BVH_FILES" in res.stderr


# ---------------------------------------------------------------- recipe hooks
def test_reconstruct_view_shows_the_input_and_the_decoded_steps(tiny, tmp_path):
    take = "walk_normal_002"
    out, labs, page = tmp_path / "r.bvh", tmp_path / "r.lab", tmp_path / "r.html"
    res = run("reconstruct", tiny.models, tiny.bvh(take), "-o", out, "--labels", labs,
              "--view", page)
    assert res.exit_code == 0, (res.output, res.exception)
    assert f"view -> {page}" in res.stdout
    data = page_data(page)
    assert [t["title"] for t in data["takes"]] == ["input", "reconstructed"]
    rec = data["takes"][1]
    assert {rec["labels"][i][0] for i in rec["lab"]} <= {"L", "R", ""}
    assert {rec["labels"][i][0] for i in rec["lab"]} & {"L", "R"}
    assert any(rec["hl"])
    # the highlighted joints are synthesised ones: the rest is the input's
    scene = V.view_reconstruction(tmp_path / "again.html", tiny.bvh(take), out, labs)
    names = read_bvh(out).skeleton.names
    marked = {names[j] for j in np.flatnonzero(scene.takes[1].highlight.any(axis=0))}
    assert marked and marked <= set(OUTPUT_JOINTS)


def test_reconstruct_view_bad_extension_fails_before_any_work(tiny, tmp_path):
    out = tmp_path / "r.bvh"
    res = run("reconstruct", tiny.models, tiny.bvh("walk_normal_002"), "-o", out,
              "--view", tmp_path / "r.webm")
    assert res.exit_code == 1 and "r.webm: unknown output extension" in res.stderr
    assert os.listdir(tmp_path) == []


def test_write_test_views_true_reconstructed_no_mapping(tiny, tmp_path):
    paths = V.write_test_views(tmp_path / "views", tiny.corpus, tiny.models, 2)
    tests = tiny.takes("test")
    assert [os.path.basename(p) for p in paths] == [f"view_{t}.html" for t in tests[:2]]
    data = page_data(tmp_path / "views" / f"view_{tests[0]}.html")
    assert [t["title"] for t in data["takes"]] == ["true", "reconstructed", "no mapping"]
    n = tiny.statics(tests[0]).shape[0]
    assert data["n_frames"] == n
    true, rec, plain = data["takes"]
    # the true steps come from the manifest, the decoded ones carry states
    assert {true["labels"][i][0] for i in true["lab"]} & {"L", "R"}
    assert all(s == "" for _, s in true["labels"])
    assert any(s != "" for _, s in rec["labels"])
    # the upper body is the input in all three; the legs are synthesised
    assert true["xy"][0] != plain["xy"][0]
    with pytest.raises(UsageError, match="view format must be html, gif or mp4"):
        V.write_test_views(tmp_path / "x", tiny.corpus, tiny.models, 1, fmt="avi")


def test_cli_evaluate_view(tiny, tmp_path):
    views = tmp_path / "pages"
    res = run("evaluate", tiny.corpus, tiny.models, "--quick", "--view", "1",
              "--view-dir", views)
    assert res.exit_code == 0, (res.output, res.exception)
    assert f"views: 1 page(s) in {views}" in res.stdout
    assert [p.name for p in views.iterdir()] == [f"view_{tiny.takes('test')[0]}.html"]


def test_default_frame_limit_depends_on_the_format(tmp_path):
    # 61 s at 30 fps: within the page's limit, above the GIF's (every GIF
    # frame is held in memory); refused before anything is drawn
    long = tmp_path / "long.bvh"
    write_bvh(long, walk("normal", seconds=61.0, fps=RATE, seed=0))
    scene = V.view_files([long], tmp_path / "v.html")
    assert scene.n_frames == 1830
    with pytest.raises(UsageError, match=r"long\.bvh: 1830 frames are more than --max-frames "
                                         r"1800"):
        V.view_files([long], tmp_path / "v.gif")
    assert not (tmp_path / "v.gif").exists()
    assert V.view_files([long], tmp_path / "v2.html", frames=(0, 30), max_frames=30).n_frames \
        == 30


def test_a_single_frame_and_a_standing_take(tmp_path):
    m = walk("normal", seconds=1.0, fps=RATE, seed=0)
    still = Motion(m.skeleton, m.frame_time, np.repeat(m.values[:1], 5, axis=0), "still")
    scene = V.build_scene([V.ViewTake(still, "still"), V.ViewTake(m, "walk")], frames=(0, 1))
    assert scene.n_frames == 1
    np.testing.assert_allclose(scene.takes[0].xy, scene.takes[1].xy, rtol=0, atol=1e-9)
    # standing still: no travel, the walk direction comes from the feet
    scene = V.build_scene([V.ViewTake(still, "still")])
    assert scene.n_frames == 5 and np.all(np.isfinite(scene.takes[0].xy))
    V.write_html(scene, tmp_path / "still.html")
    assert page_data(tmp_path / "still.html")["n_frames"] == 5
