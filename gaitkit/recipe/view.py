"""``gaitkit view``: takes drawn as moving stick figures, side by side or
overlaid, as a self-contained HTML page, a GIF or an MP4.

The work is split in two:

* plain numpy functions (no matplotlib) that choose the frames, run each
  take's own forward kinematics, project the joints with one camera for
  all takes, mark the joints whose local rotation differs from the first
  take's, and look up the step and state label of every frame; they build
  a :class:`Scene`;
* writers of a scene: :func:`write_html` (a small canvas player with the
  projected frames embedded as JSON: no matplotlib, no network, one file)
  and :func:`write_animation` (GIF through matplotlib's Pillow writer, MP4
  through its ffmpeg writer when ffmpeg is on the PATH).

Why a canvas player and not matplotlib's ``to_jshtml``: ``to_jshtml``
embeds one PNG per frame, so a 10 s take at 30 fps gives a page of several
megabytes that matplotlib needs seconds to draw, and the browser swaps
images; the canvas player embeds the 2-D joint coordinates (a few hundred
kilobytes), draws each frame at the screen's resolution, and renders in
well under a second (``tools/bench_view.py`` measures both; the figures
are in the README's "Watch it" section).

The camera (module :func:`camera_basis`): orthographic, following each
take's pelvis horizontally (so a walk stays in its panel) while dashes on
the ground stay fixed in the world (so a foot that slides is seen sliding
over them).  ``azimuth`` 0 looks at the walker from its right side with
the walk going to the right of the screen; positive azimuths turn the
camera round towards the walker's front; ``elevation`` raises it.  The
walk direction is the first take's (its pelvis' horizontal travel).

Takes of different frame rates are resampled to the first take's rate
(:func:`gaitkit.mocap.features.resample`: slerp of rotations), and the
page says so; takes of different lengths are shown over their common
frames.
"""
from __future__ import annotations

import contextlib
import html
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass

import numpy as np

from gaitkit.corpus.manifest import Manifest
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.label import LabelNotFoundError, read_lab, read_mlf
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, read_bvh
from gaitkit.mocap.joints import joint_roles
from gaitkit.mocap.skeleton import forward_kinematics
from gaitkit.realtime.reconstructor import Reconstructor
from gaitkit.recipe.evaluate import load_takes

__all__ = [
    "FORMATS", "DEFAULT_MAX_FRAMES", "LabelTrack", "ViewTake", "Scene",
    "parse_frame_range", "select_frames", "output_format",
    "take_points", "rotation_difference_deg", "highlight_masks",
    "label_track", "track_from_frames", "track_from_steps", "labels_at_frames",
    "walk_direction", "camera_basis", "project",
    "build_scene", "write_html", "write_animation", "write_view",
    "view_files", "view_reconstruction", "write_test_views",
]

#: Output extensions and what writes them.
FORMATS = {".html": "html", ".htm": "html", ".gif": "gif", ".mp4": "mp4"}

#: Frames above which a view is refused (``--max-frames``), per format.
#: The page grows by about 0.27 kB per frame and take (10 min at 30 fps of
#: two takes: about 10 MB); MP4 frames stream to ffmpeg; the GIF writer
#: holds every frame as an image (about 0.2 MB each at the default size),
#: so a GIF stops at 60 s at 30 fps (about 0.4 GB).
DEFAULT_MAX_FRAMES = {"html": 18000, "mp4": 18000, "gif": 1800}

_UP = 1                                         # BVH: +Y is up
_TAKE_COLOURS = ("#333333", "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#17becf")
_HIGHLIGHT = "#e6007e"
_TICK = "#b0b0b0"
_PANEL_PX = 360                                 # figure height in the page, CSS pixels


# ----------------------------------------------------------------------- labels
@dataclass(frozen=True, eq=False)
class LabelTrack:
    """Labelled segments of a take: the step and the state at every time.

    Parameters
    ----------
    starts, ends : ndarray, shape (S,)
        Segment times in seconds, sorted, ``starts[i] < ends[i]``.
    steps : tuple of str, length S
        The step (model) name of each segment.
    states : tuple of str, length S
        The state of each segment ("" when the labels have no state level).
    """

    starts: np.ndarray
    ends: np.ndarray
    steps: tuple
    states: tuple


def label_track(transcription) -> LabelTrack:
    """The segments of an HTK transcription.

    A transcription with one level gives steps only; one with two or more
    (HVite ``-f``: states on the lines, the model as the first auxiliary
    label) gives the state as level 0 and the step as level 1.

    Parameters
    ----------
    transcription : gaitkit.htk.label.Transcription

    Returns
    -------
    LabelTrack
    """
    if transcription.num_levels >= 2:
        states = transcription.level(0)
        models = transcription.level(1)
        model_starts = np.array([lab.start for lab in models], dtype=np.int64)
        steps = []
        for lab in states:
            i = int(np.searchsorted(model_starts, lab.start, side="right")) - 1
            steps.append(models[i].name if i >= 0 else "")
        names = [lab.name for lab in states]
        labs = states
    else:
        labs = transcription.level(0)
        steps = [lab.name for lab in labs]
        names = [""] * len(labs)
    timed = [(lab.start_seconds, lab.end_seconds, s, n)
             for lab, s, n in zip(labs, steps, names)
             if lab.start is not None and lab.end is not None]
    timed.sort(key=lambda x: x[0])
    return LabelTrack(np.array([t[0] for t in timed], dtype=np.float64),
                      np.array([t[1] for t in timed], dtype=np.float64),
                      tuple(t[2] for t in timed), tuple(t[3] for t in timed))


def track_from_frames(labels, states, frame_time) -> LabelTrack:
    """Segments from per-frame decoder output (runs of equal step and state).

    Parameters
    ----------
    labels : sequence of str, length T
        The step of every frame (:class:`~gaitkit.realtime.reconstructor.ReplayResult`).
    states : array-like of int, shape (T,)
        The state of every frame.
    frame_time : float
        Seconds per frame.
    """
    states = np.asarray(states).reshape(-1)
    n = len(labels)
    if states.size != n:
        raise UsageError(f"{n} frame labels but {states.size} states")
    starts, ends, steps, names = [], [], [], []
    k = 0
    for t in range(1, n + 1):
        if t == n or labels[t] != labels[k] or states[t] != states[k]:
            starts.append(k * frame_time)
            ends.append(t * frame_time)
            steps.append(str(labels[k]))
            names.append(str(int(states[k])))
            k = t
    return LabelTrack(np.array(starts), np.array(ends), tuple(steps), tuple(names))


def track_from_steps(steps, frame_time) -> LabelTrack:
    """Segments from a take's steps (:attr:`gaitkit.corpus.CorpusTake.steps`):
    (start, end, name) in frames."""
    rows = sorted((int(s), int(e), str(nm)) for s, e, nm in steps or ())
    return LabelTrack(np.array([r[0] * frame_time for r in rows], dtype=np.float64),
                      np.array([r[1] * frame_time for r in rows], dtype=np.float64),
                      tuple(r[2] for r in rows), ("",) * len(rows))


def labels_at_frames(track: LabelTrack, times) -> tuple:
    """The step and state shown at each time.

    Parameters
    ----------
    track : LabelTrack or None
    times : array-like, shape (T,)
        Seconds (a frame's centre, so a frame takes the label that covers
        most of it).

    Returns
    -------
    steps, states : list of str, length T
        "" where no segment covers the time.
    """
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    if track is None or track.starts.size == 0:
        return [""] * times.size, [""] * times.size
    i = np.searchsorted(track.starts, times, side="right") - 1
    inside = (i >= 0) & (times < track.ends[np.maximum(i, 0)])
    steps = [track.steps[k] if ok else "" for k, ok in zip(i, inside)]
    states = [track.states[k] if ok else "" for k, ok in zip(i, inside)]
    return steps, states


# ---------------------------------------------------------------- frame choice
def output_format(path) -> str:
    """"html", "gif" or "mp4" from the output's extension (UsageError otherwise)."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in FORMATS:
        raise UsageError(f"{os.fspath(path)}: unknown output extension {ext or '(none)'!r}; "
                         f"write .html, .gif or .mp4")
    return FORMATS[ext]


def parse_frame_range(text):
    """``"START:END"`` (either may be left out) as ``(start, end)``, None for a
    missing side; END is exclusive, as a Python slice."""
    if text is None:
        return None, None
    parts = str(text).split(":")
    if len(parts) != 2:
        raise UsageError(f"frame range {text!r} must be START:END (e.g. 0:300, 60:, :90)")
    out = []
    for p in parts:
        p = p.strip()
        if p == "":
            out.append(None)
            continue
        try:
            v = int(p)
        except ValueError:
            raise UsageError(f"frame range {text!r}: {p!r} is not a frame number") from None
        if v < 0:
            raise UsageError(f"frame range {text!r}: frame numbers start at 0")
        out.append(v)
    return out[0], out[1]


def select_frames(frame_range, n_frames: int, *, max_frames: int = DEFAULT_MAX_FRAMES["html"],
                  what: str = "the takes") -> tuple:
    """The frames to show: ``(start, end)``, end exclusive.

    Parameters
    ----------
    frame_range : (int or None, int or None)
        From :func:`parse_frame_range`; END past the last frame is clipped.
    n_frames : int
        Frames common to every take.
    max_frames : int
        Refuse more frames than this (memory of the writers).
    what : str
        Names the takes (their files) in messages.
    """
    start, end = frame_range if frame_range is not None else (None, None)
    start = 0 if start is None else start
    end = n_frames if end is None else min(end, n_frames)
    if not start < end:
        raise UsageError(f"{what}: empty frame range {start}:{end} (frames 0:{n_frames} "
                         f"can be shown)")
    if end - start > max_frames:
        raise UsageError(f"{what}: {end - start} frames are more than --max-frames "
                         f"{max_frames}; show a part with --frames START:END or raise "
                         f"--max-frames")
    return start, end


# ------------------------------------------------------------------ kinematics
@dataclass(frozen=True, eq=False)
class ViewTake:
    """One take to show.

    Parameters
    ----------
    motion : Motion
    label : str
        Shown under the figure (default the motion's name).
    labels : LabelTrack, optional
        The steps and states to show under the figure.
    source : str, optional
        The file, for messages.
    """

    motion: Motion
    label: str = ""
    labels: LabelTrack | None = None
    source: str = ""

    @property
    def title(self) -> str:
        return self.label or self.motion.name or os.path.basename(self.source) or "take"


def take_points(motion: Motion, start: int = 0, end: int | None = None):
    """World positions of the joints and End Sites of some frames.

    Forward kinematics runs on the chosen frames only, so a long take costs
    memory for what is shown.

    Parameters
    ----------
    motion : Motion
    start, end : int
        Frames ``start:end``.

    Returns
    -------
    points : ndarray, shape (T, P, 3)
        Joints first (skeleton order), then the End Sites; BVH units.
    parents : ndarray of int, shape (P,)
        Parent point of each point, -1 for a root.
    rotations : ndarray, shape (T, J, 3, 3)
        Local joint rotations (for :func:`highlight_masks`).
    """
    sk = motion.skeleton
    part = Motion(sk, motion.frame_time, motion.values[start:end], motion.name)
    pose = part.pose()
    pos, _, ends = forward_kinematics(sk, pose, end_sites=True)
    points = np.concatenate([pos, ends], axis=1)
    parents = np.concatenate([sk.parents, [j for j, e in enumerate(sk.end_sites)
                                           if e is not None]]).astype(np.intp)
    return points, parents, pose.rotations


def rotation_difference_deg(rot_a, rot_b) -> np.ndarray:
    """Geodesic angle between rotation matrices, degrees.

    Parameters
    ----------
    rot_a, rot_b : ndarray, shape (..., 3, 3)

    Returns
    -------
    ndarray, shape (...)
    """
    rot_a = np.asarray(rot_a, dtype=np.float64)
    rot_b = np.asarray(rot_b, dtype=np.float64)
    trace = np.einsum("...ij,...ij->...", rot_a, rot_b)      # trace(A^T B)
    return np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))


def highlight_masks(rotations, names, threshold_deg) -> list:
    """Joints whose local rotation differs from the first take's by more
    than `threshold_deg`, frame by frame.

    Joints are matched by name, so skeletons may differ; a joint the first
    take does not have is never marked, nor is any joint of the first take.

    Parameters
    ----------
    rotations : sequence of ndarray, each shape (T, J_k, 3, 3)
        Local rotations of each take over the same T frames.
    names : sequence of sequence of str
        Joint names of each take.
    threshold_deg : float or None
        None or 0: nothing is marked.

    Returns
    -------
    list of ndarray of bool, each shape (T, J_k)
    """
    out = [np.zeros(r.shape[:2], dtype=bool) for r in rotations]
    if not threshold_deg or len(rotations) < 2:
        return out
    ref = {n: j for j, n in enumerate(names[0])}
    for k in range(1, len(rotations)):
        pairs = [(j, ref[n]) for j, n in enumerate(names[k]) if n in ref]
        if not pairs:
            continue
        mine = np.array([p[0] for p in pairs])
        theirs = np.array([p[1] for p in pairs])
        diff = rotation_difference_deg(rotations[0][:, theirs], rotations[k][:, mine])
        out[k][:, mine] = diff > threshold_deg
    return out


# ----------------------------------------------------------------------- camera
def _pelvis(motion: Motion) -> int:
    """The joint the camera follows: the pelvis, else the first root."""
    names = motion.skeleton.names
    roles = joint_roles(names)
    for j, n in enumerate(names):
        if roles[n] == "pelvis":
            return j
    return int(np.flatnonzero(motion.skeleton.parents < 0)[0])


def walk_direction(points, parents, centre: int = 0) -> np.ndarray:
    """Unit horizontal direction of a walk.

    The pelvis' (`centre`'s) horizontal travel from the first to the last
    frame, when it travels more than 5 % of the body's height; else (a walk
    on the spot) the mean horizontal direction of the leaf bones that point
    forward in most skeletons (toes, head end), else +Z.

    Parameters
    ----------
    points : ndarray, shape (T, P, 3)
    parents : ndarray of int, shape (P,)
    centre : int
        The pelvis point.

    Returns
    -------
    ndarray, shape (3,)
    """
    horiz = [a for a in range(3) if a != _UP]
    height = float(np.ptp(points[..., _UP])) or 1.0
    travel = points[-1, centre] - points[0, centre]
    travel[_UP] = 0.0
    if np.linalg.norm(travel) > 0.05 * height:
        return travel / np.linalg.norm(travel)
    has_child = np.zeros(parents.size, dtype=bool)
    has_child[parents[parents >= 0]] = True
    leaves = [j for j in range(parents.size) if not has_child[j] and parents[j] >= 0]
    d = np.zeros(3)
    if leaves:
        bones = points[:, leaves] - points[:, parents[leaves]]
        d[horiz] = bones[..., horiz].reshape(-1, 2).sum(axis=0)
    if not np.linalg.norm(d) > 1e-9 * height:
        d = np.array([0.0, 0.0, 1.0])
    return d / np.linalg.norm(d)


def camera_basis(forward, azimuth: float = 0.0, elevation: float = 0.0) -> np.ndarray:
    """The screen's right, up and viewing directions in world coordinates.

    Parameters
    ----------
    forward : array-like, shape (3,)
        The walk's horizontal direction.
    azimuth : float, degrees
        0: from the walker's right side, the walk going to the screen's
        right; 90: from the front; -90: from behind.
    elevation : float, degrees, in [-89, 89]
        Height of the camera above the walker's horizon.

    Returns
    -------
    ndarray, shape (3, 3)
        Rows: screen right, screen up, viewing direction (into the screen).
    """
    if not -89.0 <= elevation <= 89.0:
        raise UsageError(f"elevation must be between -89 and 89 degrees, got {elevation}")
    up = np.zeros(3)
    up[_UP] = 1.0
    f = np.asarray(forward, dtype=np.float64).reshape(3).copy()
    f[_UP] = 0.0
    if not np.linalg.norm(f) > 0:
        raise UsageError("the walk direction must have a horizontal component")
    f /= np.linalg.norm(f)
    right = np.cross(f, up)                              # the walker's right
    a, e = math.radians(azimuth), math.radians(elevation)
    towards_camera = math.cos(e) * (math.cos(a) * right + math.sin(a) * f) + math.sin(e) * up
    view = -towards_camera
    screen_x = np.cross(view, up)
    screen_x /= np.linalg.norm(screen_x)
    screen_y = np.cross(screen_x, view)
    return np.stack([screen_x, screen_y, view])


def project(points, basis, follow) -> tuple:
    """Screen coordinates of points, the camera following `follow` horizontally.

    Parameters
    ----------
    points : ndarray, shape (T, P, 3)
    basis : ndarray, shape (3, 3)
        From :func:`camera_basis`.
    follow : ndarray, shape (T, 3)
        The world position the camera keeps centred (its height is ignored).

    Returns
    -------
    xy : ndarray, shape (T, P, 2)
        Screen coordinates (right, up) in world units.
    shift : ndarray, shape (T, 2)
        Where the world origin appears at each frame: add it to the screen
        coordinates of anything fixed in the world (the ground marks).
    """
    horiz = np.asarray(follow, dtype=np.float64).copy()
    horiz[:, _UP] = 0.0
    xy = (points - horiz[:, None, :]) @ basis[:2].T
    shift = -(horiz @ basis[:2].T)
    return xy, shift


def _sides(names) -> np.ndarray:
    """0 left, 1 right, 2 centre for each joint (by its role)."""
    roles = joint_roles(names)
    return np.array([0 if (r or "").endswith("_l") else 1 if (r or "").endswith("_r") else 2
                     for r in (roles[n] for n in names)], dtype=np.intp)


# ------------------------------------------------------------------------ scene
@dataclass(frozen=True, eq=False)
class TakeTrack:
    """One take as drawn: projected points and what colours them.

    Attributes
    ----------
    title, colour, note : str
    xy : ndarray, shape (T, P, 2)
        Screen coordinates, world units.
    shift : ndarray, shape (T, 2)
        Screen position of the world origin per frame (:func:`project`).
    bones : ndarray of int, shape (B, 2)
        (child point, parent point), in drawing order (far side first).
    bone_side : ndarray of int, shape (B,)
        0 left, 1 right, 2 centre.
    bone_joint : ndarray of int, shape (B,)
        The joint whose rotation moves the bone (its parent).
    highlight : ndarray of bool, shape (T, J)
    steps, states : tuple of str, length T
    """

    title: str
    colour: str
    note: str
    xy: np.ndarray
    shift: np.ndarray
    bones: np.ndarray
    bone_side: np.ndarray
    bone_joint: np.ndarray
    highlight: np.ndarray
    steps: tuple
    states: tuple


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything a writer needs (no file names, no matplotlib).

    Attributes
    ----------
    takes : tuple of TakeTrack
    start : int
        Take frame number of the scene's frame 0.
    frame_time : float
        Seconds per take frame.
    fps : float
        Playback frames per second.
    overlay : bool
        All takes in one panel.
    ticks : ndarray, shape (K, 2, 2)
        Ground dashes (two screen points each) relative to the world origin.
    bounds : (xmin, xmax, ymin, ymax)
        Screen extent of a panel, world units.
    highlight_deg : float or None
    """

    takes: tuple
    start: int
    frame_time: float
    fps: float
    overlay: bool
    ticks: np.ndarray
    bounds: tuple
    highlight_deg: float | None

    @property
    def n_frames(self) -> int:
        return self.takes[0].xy.shape[0]


def _same_rate(takes):
    """Resample every take to the first take's frame rate (module doc)."""
    rate = takes[0].motion.fps
    out, notes = [], []
    for t in takes:
        note = ""
        if abs(t.motion.fps - rate) > 1e-6 * rate:
            note = f"resampled from {t.motion.fps:g} to {rate:g} fps"
            try:
                motion = F.resample(t.motion, rate)
            except GaitkitError as exc:
                raise UsageError(f"{t.source or t.title}: cannot resample to {rate:g} fps "
                                 f"({exc})") from None
            t = ViewTake(motion, t.label or t.motion.name, t.labels, t.source)
        out.append(t)
        notes.append(note)
    return out, notes


def build_scene(takes, *, frames=None, azimuth=0.0, elevation=10.0, fps=None,
                highlight=20.0, overlay=False, max_frames=DEFAULT_MAX_FRAMES["html"]) -> Scene:
    """The frames, kinematics, camera, highlights and labels of a view.

    Parameters
    ----------
    takes : sequence of ViewTake
        The first take is the reference of the highlights and the clock.
    frames : (int or None, int or None), optional
        From :func:`parse_frame_range`.
    azimuth, elevation : float, degrees
        :func:`camera_basis`.
    fps : float, optional
        Playback rate (default the first take's frame rate).
    highlight : float or None, degrees
        :func:`highlight_masks` threshold (None or 0: off).
    overlay : bool
    max_frames : int

    Returns
    -------
    Scene
    """
    takes = list(takes)
    if not takes:
        raise UsageError("no takes to view")
    takes, notes = _same_rate(takes)
    n_common = min(t.motion.n_frames for t in takes)
    what = ", ".join(t.source or t.title for t in takes)
    start, end = select_frames(frames, n_common, max_frames=max_frames, what=what)
    frame_time = takes[0].motion.frame_time
    if fps is None:
        fps = 1.0 / frame_time
    if not (fps > 0 and math.isfinite(fps)):
        raise UsageError(f"fps must be a positive number, got {fps!r}")
    kin = [take_points(t.motion, start, end) for t in takes]
    centres = [_pelvis(t.motion) for t in takes]
    forward = walk_direction(kin[0][0], kin[0][1], centres[0])
    basis = camera_basis(forward, azimuth, elevation)
    masks = highlight_masks([k[2] for k in kin], [t.motion.skeleton.names for t in takes],
                            highlight)
    times = (np.arange(start, end) + 0.5) * frame_time
    camera_right = math.cos(math.radians(azimuth)) >= 0
    tracks, shown = [], []
    for k, (t, (points, parents, _), centre, mask, note) in enumerate(
            zip(takes, kin, centres, masks, notes)):
        xy, shift = project(points, basis, points[:, centre])
        sk = t.motion.skeleton
        side_j = _sides(sk.names)
        # a root that never moves (Bandai-Namco's ground-level joint_Root) is
        # not part of the body: no bone to it, not in the panel's extent
        hidden = np.array([j < sk.n_joints and sk.parents[j] < 0 and j != centre
                           and np.ptp(points[:, j], axis=0).max() < 1e-9
                           for j in range(parents.size)])
        bones = np.array([(c, parents[c]) for c in range(parents.size)
                          if parents[c] >= 0 and not hidden[parents[c]]],
                         dtype=np.intp).reshape(-1, 2)
        shown.append(xy[:, ~hidden])
        joint = bones[:, 1]
        side = side_j[joint]
        # ends take their joint's side; a bone from a centre joint to a
        # sided child (hips -> left thigh) is drawn on the child's side
        child_side = np.where(bones[:, 0] < sk.n_joints, side_j[np.minimum(bones[:, 0],
                                                                            sk.n_joints - 1)],
                              side)
        side = np.where(side == 2, child_side, side)
        far = 0 if camera_right else 1
        order = np.argsort(np.where(side == far, 0, np.where(side == 2, 1, 2)), kind="stable")
        steps, states = labels_at_frames(t.labels, times)
        tracks.append(TakeTrack(t.title, _TAKE_COLOURS[k % len(_TAKE_COLOURS)], note,
                                xy, shift, bones[order], side[order], joint[order], mask,
                                tuple(steps), tuple(states)))
    # the panel's extent: every take's figure over every frame, with a margin
    all_xy = np.concatenate([xy.reshape(-1, 2) for xy in shown])
    lo, hi = all_xy.min(axis=0), all_xy.max(axis=0)
    height = max(hi[1] - lo[1], 1e-9)
    # overlaid takes share one panel: wide enough for their stacked captions
    width = max(hi[0] - lo[0], (0.8 if overlay else 0.55) * height)
    cx = 0.5 * (lo[0] + hi[0])
    bounds = (cx - 0.62 * width, cx + 0.62 * width, lo[1] - 0.06 * height, hi[1] + 0.04 * height)
    ticks = _ground_ticks(kin[0][0], forward, basis, centres[0], height)
    return Scene(tuple(tracks), start, frame_time, float(fps), bool(overlay), ticks, bounds,
                 highlight or None)


def _ground_ticks(points, forward, basis, centre, height) -> np.ndarray:
    """Dashes on the ground along the walk, fixed in the world, covering
    the pelvis' travel and a body height either side."""
    up = np.zeros(3)
    up[_UP] = 1.0
    ground = float(points[..., _UP].min())
    along = points[:, centre] @ forward
    spacing = 0.25 * height
    first = math.floor((along.min() - 1.5 * height) / spacing)
    last = math.ceil((along.max() + 1.5 * height) / spacing)
    side = np.cross(forward, up)
    offset = float(np.mean(points[:, centre] @ side))
    k = np.arange(first, last + 1)
    a = (k * spacing)[:, None] * forward + offset * side + ground * up
    b = a + 0.5 * spacing * forward
    seg = np.stack([a, b], axis=1)                            # (K, 2, 3)
    return seg @ basis[:2].T


# ------------------------------------------------------------------------- HTML
_PLAYER_JS = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("gaitkit-data").textContent);
  var canvas = document.getElementById("view");
  var ctx = canvas.getContext("2d");
  var ratio = window.devicePixelRatio || 1;
  canvas.width = Math.round(D.width * ratio);
  canvas.height = Math.round(D.height * ratio);
  canvas.style.width = D.width + "px";
  canvas.style.height = D.height + "px";
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  var slider = document.getElementById("slider");
  var button = document.getElementById("play");
  var frameOut = document.getElementById("frame");
  var timeOut = document.getElementById("time");
  var drawnOut = document.getElementById("drawn");
  var n = D.n_frames, current = 0, playing = true, t0 = null, k0 = 0, drawn = 0;
  slider.max = n - 1;

  function lighter(hex) {
    var v = parseInt(hex.slice(1), 16), r = v >> 16, g = (v >> 8) & 255, b = v & 255;
    function mix(c) { return Math.round(c + 0.5 * (255 - c)); }
    return "rgb(" + mix(r) + "," + mix(g) + "," + mix(b) + ")";
  }
  for (var i = 0; i < D.takes.length; i++) { D.takes[i].light = lighter(D.takes[i].colour); }

  function drawTake(T, k, ox, oy) {
    var xy = T.xy[k], hl = {}, h = T.hl[k];
    for (var i = 0; i < h.length; i++) { hl[h[i]] = true; }
    var sx = T.shift[k][0] / 10, sy = T.shift[k][1] / 10;
    ctx.lineCap = "round";
    ctx.strokeStyle = D.tick; ctx.lineWidth = 2;
    ctx.beginPath();
    for (var t = 0; t < D.ticks.length; t++) {
      var q = D.ticks[t];
      ctx.moveTo(ox + q[0] / 10 + sx, oy + q[1] / 10 + sy);
      ctx.lineTo(ox + q[2] / 10 + sx, oy + q[3] / 10 + sy);
    }
    ctx.stroke();
    for (var b = 0; b < T.bones.length; b++) {
      var c = T.bones[b][0], p = T.bones[b][1];
      ctx.strokeStyle = hl[T.joint[b]] ? D.highlight : (T.side[b] === 0 ? T.light : T.colour);
      ctx.lineWidth = hl[T.joint[b]] ? 4 : 3;
      ctx.beginPath();
      ctx.moveTo(ox + xy[2 * p] / 10, oy + xy[2 * p + 1] / 10);
      ctx.lineTo(ox + xy[2 * c] / 10, oy + xy[2 * c + 1] / 10);
      ctx.stroke();
    }
    ctx.fillStyle = D.highlight;
    for (var j = 0; j < h.length; j++) {
      ctx.beginPath();
      ctx.arc(ox + xy[2 * h[j]] / 10, oy + xy[2 * h[j] + 1] / 10, 4, 0, 2 * Math.PI);
      ctx.fill();
    }
  }

  function caption(T, k) {
    var step = T.labels[T.lab[k]];
    var text = T.title;
    if (step && (step[0] || step[1])) {
      text += "  \u00b7  step " + (step[0] || "-") + (step[1] ? "  state " + step[1] : "");
    }
    return text;
  }

  function draw(k) {
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, D.width, D.height);
    ctx.font = "14px sans-serif";
    ctx.textAlign = "center";
    for (var i = 0; i < D.takes.length; i++) {
      var panel = D.overlay ? 0 : i;
      var ox = D.panels[panel][0], oy = D.panels[panel][1];
      ctx.save();
      ctx.beginPath();
      ctx.rect(panel * D.panel_width, D.top, D.panel_width, D.panel_height);
      ctx.clip();
      drawTake(D.takes[i], k, ox, oy);
      ctx.restore();
      ctx.fillStyle = D.takes[i].colour;
      var line = D.overlay ? i : 0;
      ctx.fillText(caption(D.takes[i], k), panel * D.panel_width + D.panel_width / 2,
                   D.top + D.panel_height + 18 + 18 * line);
    }
    var f = D.start + k;
    ctx.fillStyle = "#555555";
    ctx.textAlign = "left";
    ctx.fillText("frame " + f + "   " + (f * D.frame_time).toFixed(2) + " s", 8, 18);
    frameOut.textContent = String(f);
    timeOut.textContent = (f * D.frame_time).toFixed(3);
    slider.value = k;
    drawn += 1;
    drawnOut.textContent = String(drawn);
  }

  function show(k) { current = ((k % n) + n) % n; draw(current); }

  // requestAnimationFrame paints in step with the screen; where it does not
  // run (a headless browser, some embedded views) a timer takes over
  var lastPaint = -1e9;
  function advance(now) {
    if (!playing) { return; }
    if (t0 === null) { t0 = now; k0 = current; }
    var k = (k0 + Math.floor((now - t0) * D.fps / 1000)) % n;
    if (k !== current) { show(k); }
  }
  function tick() {
    // one clock for both paths (a frame's timestamp may lag performance.now)
    var now = window.performance.now();
    lastPaint = now;
    advance(now);
    window.requestAnimationFrame(tick);
  }
  window.setInterval(function () {
    var now = window.performance.now();
    if (now - lastPaint > 250) { advance(now); }
  }, Math.max(10, 1000 / D.fps / 2));

  function setPlaying(on) {
    playing = on; t0 = null;
    button.textContent = on ? "pause" : "play";
  }
  button.addEventListener("click", function () { setPlaying(!playing); });
  slider.addEventListener("input", function () {
    setPlaying(false);
    show(parseInt(slider.value, 10));
  });
  document.addEventListener("keydown", function (e) {
    if (e.key === " ") { setPlaying(!playing); e.preventDefault(); }
    else if (e.key === "ArrowRight") { setPlaying(false); show(current + 1); }
    else if (e.key === "ArrowLeft") { setPlaying(false); show(current - 1); }
  });
  show(0);
  document.body.setAttribute("data-player", "started");
  window.requestAnimationFrame(tick);
})();
"""

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ font-family: sans-serif; margin: 12px; color: #222; }}
#controls {{ margin: 6px 0; display: flex; gap: 10px; align-items: center; font-size: 14px; }}
#slider {{ flex: 1; max-width: {width}px; }}
#errors {{ color: #b00; white-space: pre-wrap; }}
.note {{ color: #666; font-size: 13px; }}
</style>
<script>
window.onerror = function (message, source, line) {{
  var e = document.getElementById("errors");
  if (e) {{ e.textContent += message + " (line " + line + ")\\n"; }}
}};
</script>
</head>
<body data-player="loading">
<canvas id="view" width="{width}" height="{height}"></canvas>
<div id="controls">
<button id="play" type="button">pause</button>
<input id="slider" type="range" min="0" max="0" step="1" value="0">
<span>frame <span id="frame">-</span>, <span id="time">-</span> s</span>
<span class="note">(<span id="drawn">0</span> drawn)</span>
</div>
<div class="note">{notes}</div>
<pre id="errors"></pre>
<script type="application/json" id="gaitkit-data">{data}</script>
<script>{player}</script>
</body>
</html>
"""


def _html_data(scene: Scene) -> dict:
    """The scene in canvas pixels (tenths, as integers: 0.1 px is finer than
    any screen shows, and integers keep the page small)."""
    xmin, xmax, ymin, ymax = scene.bounds
    panel_h = _PANEL_PX
    scale = panel_h / (ymax - ymin)
    panel_w = int(math.ceil((xmax - xmin) * scale))
    n_panels = 1 if scene.overlay else len(scene.takes)
    top = 26
    caption_lines = len(scene.takes) if scene.overlay else 1
    height = top + panel_h + 10 + 18 * caption_lines + 6
    panels = [[p * panel_w - xmin * scale, top + ymax * scale] for p in range(n_panels)]

    def px(a):
        # screen y grows downwards
        return np.rint(np.stack([a[..., 0] * scale, -a[..., 1] * scale], axis=-1) * 10
                       ).astype(np.int64)

    takes = []
    for tr in scene.takes:
        table, index, lab = {}, [], []
        for s in zip(tr.steps, tr.states):
            if s not in table:
                table[s] = len(table)
                lab.append(list(s))
            index.append(table[s])
        takes.append({
            "title": tr.title, "colour": tr.colour,
            "xy": px(tr.xy).reshape(tr.xy.shape[0], -1).tolist(),
            "shift": px(tr.shift).tolist(),
            "bones": tr.bones.tolist(), "side": tr.bone_side.tolist(),
            "joint": tr.bone_joint.tolist(),
            "hl": [np.flatnonzero(row).tolist() for row in tr.highlight],
            "labels": lab, "lab": index})
    return {"n_frames": scene.n_frames, "start": scene.start, "frame_time": scene.frame_time,
            "fps": scene.fps, "overlay": scene.overlay, "width": n_panels * panel_w,
            "height": height, "top": top, "panel_width": panel_w, "panel_height": panel_h,
            "panels": panels, "scale": scale, "highlight": _HIGHLIGHT, "tick": _TICK,
            "ticks": px(scene.ticks).reshape(-1, 4).tolist(), "takes": takes}


def _notes(scene: Scene) -> str:
    parts = [f"{scene.n_frames} frames from frame {scene.start} "
             f"({1 / scene.frame_time:g} fps), played at {scene.fps:g} fps"]
    if scene.highlight_deg:
        parts.append(f"joints whose rotation differs from {scene.takes[0].title} by more "
                     f"than {scene.highlight_deg:g}\u00b0 in colour")
    parts += [f"{tr.title}: {tr.note}" for tr in scene.takes if tr.note]
    parts.append("space: play/pause, arrows: step")
    return html.escape("; ".join(parts))


def html_page(scene: Scene) -> str:
    """The self-contained page of a scene (module doc)."""
    data = _html_data(scene)
    # "</" cannot end the JSON's script element early
    text = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    title = " | ".join(tr.title for tr in scene.takes)
    return _PAGE.format(title=html.escape(f"gaitkit view: {title}"), width=data["width"],
                        height=data["height"], notes=_notes(scene), data=text,
                        player=_PLAYER_JS)


def write_html(scene: Scene, path) -> str:
    """Write the page atomically; returns `path`."""
    with atomic_write(path, "w") as f:
        f.write(html_page(scene))
    return os.fspath(path)


# ------------------------------------------------------------------- GIF / MP4
@contextlib.contextmanager
def _temporary_beside(path):
    """A temporary file name beside `path` with its extension (the writers
    pick their format from it), renamed over `path` on success; removed on
    any failure, so no partial output is left (as gaitkit.fileio's
    atomic_write does for files written through a file object)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".",
                               suffix=os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def _lighter(hex_colour):
    v = int(hex_colour[1:], 16)
    rgb = np.array([(v >> 16) & 255, (v >> 8) & 255, v & 255]) / 255.0
    return tuple(rgb + 0.5 * (1.0 - rgb))


def _animation_figure(scene: Scene, dpi: int):
    """A matplotlib Figure (Agg canvas, no pyplot), its moving artists and
    their per-frame update."""
    # matplotlib is an optional extra (gaitkit[plots]); only GIF/MP4 need it
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection
        from matplotlib.figure import Figure
    except ImportError:
        raise GaitkitError("GIF and MP4 views need matplotlib, which is not installed: "
                           "pip install 'gaitkit[plots]' (or write .html)") from None
    xmin, xmax, ymin, ymax = scene.bounds
    n_panels = 1 if scene.overlay else len(scene.takes)
    caption_lines = len(scene.takes) if scene.overlay else 1
    # sizes in whole even pixels over a power-of-two dpi, so inches * dpi is
    # exact (the writers' frame size is the canvas') and even (ffmpeg's
    # yuv420p needs it)
    panel_h = _PANEL_PX
    panel_w = 2 * math.ceil(panel_h * (xmax - xmin) / (ymax - ymin) / 2)
    top, bottom = 26, 10 + 18 * caption_lines + 6
    width, height = n_panels * panel_w, panel_h + top + bottom
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    axes = []
    for p in range(n_panels):
        ax = fig.add_axes([p / n_panels, bottom / height, 1 / n_panels, panel_h / height])
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_axis_off()
        axes.append(ax)
    font = 14 * 72 / dpi                          # 14 px, as the page's captions
    header = fig.text(8 / width, 1 - 14 / height, "", fontsize=font, color="0.35",
                      va="center")
    moving, artists = [header], []
    for i, tr in enumerate(scene.takes):
        ax = axes[0 if scene.overlay else i]
        ticks = LineCollection([], colors=_TICK, linewidths=2 * 72 / dpi, capstyle="round")
        ax.add_collection(ticks)
        light = _lighter(tr.colour)
        base = [light if s == 0 else tr.colour for s in tr.bone_side]
        bones = LineCollection([], linewidths=3 * 72 / dpi, capstyle="round")
        ax.add_collection(bones)
        dots = ax.scatter(np.empty(0), np.empty(0), s=(8 * 72 / dpi) ** 2, color=_HIGHLIGHT,
                          zorder=3, linewidths=0)
        centre = (0 if scene.overlay else i) + 0.5
        line = i if scene.overlay else 0
        cap = fig.text(centre / n_panels, (bottom - 18 - 18 * line) / height, "",
                       fontsize=font, color=tr.colour, ha="center", va="center")
        artists.append((tr, ticks, bones, dots, cap, base))
        moving += [ticks, bones, dots, cap]

    def update(k):
        f = scene.start + k
        header.set_text(f"frame {f}   {f * scene.frame_time:.2f} s")
        for tr, ticks, bones, dots, cap, base in artists:
            ticks.set_segments(scene.ticks + tr.shift[k])
            xy = tr.xy[k]
            bones.set_segments(np.stack([xy[tr.bones[:, 1]], xy[tr.bones[:, 0]]], axis=1))
            hl = tr.highlight[k][tr.bone_joint]
            bones.set_color([_HIGHLIGHT if h else c for h, c in zip(hl, base)])
            bones.set_linewidth(np.where(hl, 4.0, 3.0) * 72 / dpi)
            joints = np.flatnonzero(tr.highlight[k])
            dots.set_offsets(xy[joints] if joints.size else np.empty((0, 2)))
            cap.set_text(_caption(tr, k))
    return fig, moving, update


def _caption(track: TakeTrack, k: int) -> str:
    """The text under a figure: its title, then the step and state shown."""
    step, state = track.steps[k], track.states[k]
    if not (step or state):
        return track.title
    return f"{track.title}  \u00b7  step {step or '-'}" + (f"  state {state}" if state else "")


def write_animation(scene: Scene, path, *, dpi: int = 64) -> str:
    """Write a GIF (matplotlib's Pillow writer) or an MP4 (its ffmpeg writer).

    Each frame redraws only the moving artists over a saved background
    (matplotlib's blitting) and hands the canvas' pixels to the writer,
    which is several times faster than a full ``savefig`` per frame.

    Parameters
    ----------
    scene : Scene
    path : str or os.PathLike
        ``.gif`` or ``.mp4``.
    dpi : int
        Pixels per inch of the figure (a power of two keeps the pixel
        sizes exact); the sizes are in pixels whatever it is.

    Returns
    -------
    str
        `path`.
    """
    fmt = output_format(path)
    if fmt not in ("gif", "mp4"):
        raise UsageError(f"{os.fspath(path)}: write_animation writes .gif or .mp4")
    fig, moving, update = _animation_figure(scene, dpi)
    from matplotlib import rcParams                    # optional extra, as above

    if fmt == "mp4":
        exe = rcParams["animation.ffmpeg_path"]
        if shutil.which(exe) is None:
            raise GaitkitError(f"{os.fspath(path)}: MP4 needs ffmpeg, which was not found "
                               f"({exe!r} is not on the PATH); install it (Debian: apt-get "
                               f"install ffmpeg) or write .html or .gif")
    writer = _writer(fmt, scene.fps)
    canvas = fig.canvas
    with _temporary_beside(path) as tmp:
        with writer.saving(fig, tmp, dpi):
            canvas.draw()                              # the moving artists are empty here
            background = canvas.copy_from_bbox(fig.bbox)
            for k in range(scene.n_frames):
                canvas.restore_region(background)
                update(k)
                for a in moving:
                    fig.draw_artist(a)
                writer.add_rgba(np.asarray(canvas.buffer_rgba()))
    return os.fspath(path)


def _writer(fmt, fps):
    """matplotlib's Pillow or ffmpeg writer, fed the canvas' pixels.

    The Pillow writer holds each frame as a 256-colour image (a quarter of
    the RGB memory; line art on white loses nothing); the ffmpeg writer
    pipes the RGBA bytes to ffmpeg (H.264, yuv420p for every player).
    """
    from matplotlib.animation import FFMpegWriter, PillowWriter   # optional extra
    from PIL import Image                                         # with matplotlib

    class Pillow(PillowWriter):
        def add_rgba(self, rgba):
            self._frames.append(Image.fromarray(np.ascontiguousarray(rgba[..., :3])).quantize(
                256, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))

        def finish(self):
            # GIF times frames in hundredths of a second: frame k starts at
            # k/fps rounded to that grid, so 30 fps plays as 30, 30, 40 ms...
            # and keeps its clock, not as 30 ms each (33 fps)
            start = np.round(np.arange(len(self._frames) + 1) * 100.0 / self.fps) * 10
            self._frames[0].save(self.outfile, format="GIF", save_all=True,
                                 append_images=self._frames[1:], loop=0,
                                 duration=np.diff(start).astype(int).tolist())

    class FFMpeg(FFMpegWriter):
        def add_rgba(self, rgba):
            self._proc.stdin.write(np.ascontiguousarray(rgba).tobytes())

    if fmt == "gif":
        return Pillow(fps=fps)
    return FFMpeg(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])


# ------------------------------------------------------------------ one call
def write_view(takes, path, **options) -> Scene:
    """Build the scene of `takes` and write it to `path` (format by extension).

    Parameters
    ----------
    takes : sequence of ViewTake
    path : str or os.PathLike
        ``.html``, ``.gif`` or ``.mp4``.
    **options
        :func:`build_scene` options; ``max_frames`` None or left out: the
        format's :data:`DEFAULT_MAX_FRAMES`.

    Returns
    -------
    Scene
    """
    fmt = output_format(path)              # before any work
    if options.get("max_frames") is None:
        options["max_frames"] = DEFAULT_MAX_FRAMES[fmt]
    scene = build_scene(takes, **options)
    if fmt == "html":
        write_html(scene, path)
    else:
        write_animation(scene, path)
    return scene


def _read_labels(paths, takes):
    """Attach label files to takes: an MLF gives each take the entry of its
    name (``*/<stem>.lab``); a plain label file goes to the take of its stem."""
    tracks = [None] * len(takes)
    stems = [os.path.splitext(os.path.basename(t.source))[0] for t in takes]
    for p in paths or ():
        p = os.fspath(p)
        with open(p, "rb") as f:
            is_mlf = f.read(7) == b"#!MLF!#"
        if is_mlf:
            mlf = read_mlf(p)
            found = 0
            for k, stem in enumerate(stems):
                try:
                    tracks[k] = label_track(mlf.lookup(stem + ".lab"))
                    found += 1
                except LabelNotFoundError:
                    continue
            if not found:
                raise UsageError(f"{p}: no entry for any take ({', '.join(stems)})")
        else:
            stem = os.path.splitext(os.path.basename(p))[0]
            if stem not in stems:
                raise UsageError(f"{p}: a label file is matched to the take of the same "
                                 f"name, and no take is called {stem!r} "
                                 f"({', '.join(stems)}); rename it or use an MLF")
            tracks[stems.index(stem)] = label_track(read_lab(p))
    return [ViewTake(t.motion, t.label, tr if tr is not None else t.labels, t.source)
            for t, tr in zip(takes, tracks)]


def view_files(bvh_paths, out_path, *, labels=(), names=None, **options) -> Scene:
    """``gaitkit view``: BVH files to one animated view.

    Parameters
    ----------
    bvh_paths : sequence of str or os.PathLike
    out_path : str or os.PathLike
        ``.html``, ``.gif`` or ``.mp4``.
    labels : sequence of str or os.PathLike
        MLFs or label files (:func:`_read_labels`).
    names : sequence of str, optional
        Captions instead of the file names.
    **options
        :func:`build_scene` options.
    """
    output_format(out_path)
    takes = []
    for k, p in enumerate(bvh_paths):
        motion = read_bvh(p)
        if motion.n_frames == 0:
            raise UsageError(f"{os.fspath(p)}: the take has no frames")
        label = names[k] if names and k < len(names) else \
            os.path.splitext(os.path.basename(os.fspath(p)))[0]
        takes.append(ViewTake(motion, label, None, os.fspath(p)))
    takes = _read_labels(labels, takes)
    return write_view(takes, out_path, **options)


def view_reconstruction(view_path, input_bvh, output_bvh, labels_path=None, **options):
    """``gaitkit reconstruct --view``: the input take beside its
    reconstruction, the decoded steps (``--labels``) under the latter."""
    inp, out = read_bvh(input_bvh), read_bvh(output_bvh)
    track = label_track(read_lab(labels_path)) if labels_path else None
    takes = [ViewTake(inp, "input", None, os.fspath(input_bvh)),
             ViewTake(out, "reconstructed", track, os.fspath(output_bvh))]
    return write_view(takes, view_path, **options)


def write_test_views(out_dir, corpus_dir, model_dir, n_takes, *, options=None,
                     fmt="html", **view_options) -> list:
    """Views of the first `n_takes` test takes of a corpus: the true take,
    its reconstruction and the no-mapping reconstruction (state means),
    with the true and decoded steps and states under them.

    Parameters
    ----------
    out_dir : str or os.PathLike
        Written as ``view_<take>.<fmt>``.
    corpus_dir, model_dir : str or os.PathLike
    n_takes : int
    options : dict, optional
        :class:`~gaitkit.realtime.reconstructor.Reconstructor` options.
    fmt : {"html", "gif", "mp4"}
    **view_options
        :func:`build_scene` options.

    Returns
    -------
    list of str
        The files written.
    """
    if fmt not in ("html", "gif", "mp4"):
        raise UsageError(f"view format must be html, gif or mp4, got {fmt!r}")
    options = dict(options or {})
    rec = Reconstructor.from_model_dir(model_dir, **options)
    plain = Reconstructor.from_model_dir(model_dir, **dict(options, mapping=False))
    # the corpus' own test takes, once it is known to be one the models fit
    manifest = Manifest.of_corpus(corpus_dir)
    rec.manifest.check_compatible(manifest, model=os.fspath(model_dir),
                                  corpus=os.fspath(corpus_dir))
    spec = manifest.features
    frame_time = manifest.frame_time
    tests = load_takes(os.fspath(corpus_dir), manifest, "test")[:max(int(n_takes), 0)]
    paths = []
    for name, _, statics in tests:
        entry = manifest.take(name)
        origin = entry.origin
        takes = [ViewTake(Motion.from_pose(spec.skeleton, F.features_to_pose(
            statics, spec, frame_time=frame_time, origin=origin), frame_time, name),
            "true", track_from_steps(entry.steps, frame_time), name)]
        for label, r in (("reconstructed", rec), ("no mapping", plain)):
            result = r.replay(statics[:, r.in_static])
            full = statics.copy()
            full[:, r.out_static] = result.outputs
            pose = F.features_to_pose(full, spec, frame_time=frame_time, origin=origin)
            takes.append(ViewTake(Motion.from_pose(spec.skeleton, pose, frame_time, name),
                                  label, track_from_frames(result.labels, result.states,
                                                           frame_time), name))
        path = os.path.join(os.fspath(out_dir), f"view_{name}.{fmt}")
        write_view(takes, path, **view_options)
        paths.append(path)
    return paths
