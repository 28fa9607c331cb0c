"""Alternating left/right step labels found from the motion, and their check.

The segmentation is the thigh-crossing rule of the HTK reference corpus
(its README, section 2), which on the Bandai-Namco walks gives exactly the
corpus' boundaries:

* per frame, ``lateral = hip_L − hip_R`` on the horizontal plane,
  ``forward = normalize(lateral × up)``; thigh flexion
  ``θ = atan2(thigh·forward, −thigh·up)`` (degrees) with
  ``thigh = knee − hip``; ``d = θ_L − θ_R`` smoothed by a centred moving
  average over 2/15 s (5 taps at 30 fps, 9 at 60, 17 at 120: the window is
  a time, so the same walk captured at another rate gets the same steps;
  truncated at the ends).  ``d > 0`` while the left thigh is ahead.
* threshold ``h = max(5°, 0.25 · median(|d| over frames with
  |d| ≥ p75(|d|)/2))``; the sign state flips only when ``d`` passes ``+h`` /
  ``−h``; the boundary of a flip is the first frame of the run of equal
  signs (``d > 0``) containing the frame where the threshold was passed.
  The first time a threshold is passed only sets the state.
* a step spans two consecutive boundaries, ``L`` while the left thigh
  leads, ``R`` otherwise; frames before the first and after the last
  boundary (partial steps) are dropped.

The method only needs the hip and knee joints (found by name with
:mod:`gaitkit.mocap.joints`), works for any speed, and needs no foot
contact, so shuffles, marches and limps are segmented the same way.  It
takes angles, so the skeleton's length unit and bone lengths do not
matter; it does need the BVH convention of +Y up (:func:`up_axis_problem`
says when a take's legs do not point down Y).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gaitkit.errors import UsageError
from gaitkit.mocap.bvh import Motion
from gaitkit.mocap.joints import find_joint

__all__ = [
    "StepSegmentation",
    "LegJoints",
    "leg_joints",
    "thigh_difference",
    "segment_steps",
    "smoothing_taps",
    "up_axis_problem",
    "find_steps",
    "StepCheck",
    "check_steps",
]

_UP = np.array([0.0, 1.0, 0.0])
MIN_THRESHOLD_DEG = 5.0
#: Half-width of the thigh difference's moving average, seconds (2 frames at
#: 30 fps, the rule's 5 taps on the Bandai-Namco walks).
SMOOTHING_HALF_SECONDS = 2.0 / 30.0


@dataclass(frozen=True)
class LegJoints:
    """Names of the joints the step finder and checker use."""

    hip_l: str
    hip_r: str
    knee_l: str
    knee_r: str
    ankle_l: str
    ankle_r: str
    root: str | None = None


def leg_joints(names, preset: str = "auto", roles: dict | None = None) -> LegJoints:
    """Find the hip (thigh), knee (shin) and ankle (foot) joints by name."""
    names = list(names)
    found = {k: find_joint(names, role, preset, roles) for k, role in (
        ("hip_l", "upper_leg_l"), ("hip_r", "upper_leg_r"),
        ("knee_l", "lower_leg_l"), ("knee_r", "lower_leg_r"),
        ("ankle_l", "foot_l"), ("ankle_r", "foot_r"))}
    try:
        root = find_joint(names, "pelvis", preset, roles)
    except UsageError:
        root = None
    return LegJoints(root=root, **found)


def smoothing_taps(frame_time: float | None) -> int:
    """Taps of the thigh difference's moving average at a frame time.

    ``2·round(SMOOTHING_HALF_SECONDS / frame_time) + 1`` (at least 3):
    5 at 30 fps, 9 at 60 fps, 17 at 120 fps; None (a rate not known) gives
    the 30 fps rule's 5.
    """
    if frame_time is None:
        return 5
    if not (frame_time > 0 and np.isfinite(frame_time)):
        raise UsageError(f"frame time must be a positive number of seconds, got {frame_time!r}")
    return 2 * max(1, int(round(SMOOTHING_HALF_SECONDS / float(frame_time)))) + 1


def up_axis_problem(positions: np.ndarray, legs: "LegJoints", names) -> str | None:
    """Why a take's legs do not look Y-up, or None when they do.

    The step finder and the features take +Y as up (the BVH convention).
    A file made Z-up (some exporters) has its thighs along -Z: the median
    over frames of the thighs' cosine with -Y is then below 0.5 (60 deg).

    Parameters
    ----------
    positions : ndarray, shape (T, J, 3)
    legs : LegJoints
    names : sequence of str

    Returns
    -------
    str or None
    """
    names = list(names)
    cosines = []
    for hip, knee in ((legs.hip_l, legs.knee_l), (legs.hip_r, legs.knee_r)):
        thigh = positions[:, names.index(knee)] - positions[:, names.index(hip)]
        n = np.linalg.norm(thigh, axis=1)
        ok = n > 0
        if np.any(ok):
            cosines.append(-(thigh[ok] @ _UP) / n[ok])
    if not cosines:
        return f"the thighs ({legs.hip_l}, {legs.hip_r}) have no length"
    c = float(np.median(np.concatenate(cosines)))
    if c >= 0.5:
        return None
    mean_dir = np.mean([positions[:, names.index(k)] - positions[:, names.index(h)]
                        for h, k in ((legs.hip_l, legs.knee_l), (legs.hip_r, legs.knee_r))],
                       axis=(0, 1))
    axis = "XYZ"[int(np.argmax(np.abs(mean_dir)))]
    sign = "-" if mean_dir[int(np.argmax(np.abs(mean_dir)))] < 0 else "+"
    return (f"the thighs ({legs.hip_l} -> {legs.knee_l}) point along {sign}{axis}, not down "
            f"the Y axis (median angle to -Y {np.degrees(np.arccos(np.clip(c, -1, 1))):.0f} "
            f"deg): gaitkit takes BVH files as +Y up; re-export the take Y-up")


def _moving_average(x: np.ndarray, taps: int = 5) -> np.ndarray:
    half = taps // 2
    c = np.concatenate([[0.0], np.cumsum(x)])
    n = len(x)
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + half + 1, 0, n)
    return (c[hi] - c[lo]) / (hi - lo)


def thigh_difference(positions: np.ndarray, legs: LegJoints, names,
                     frame_time: float | None = None) -> tuple:
    """Smoothed thigh-flexion difference ``d = θ_L − θ_R`` per frame.

    Parameters
    ----------
    positions : ndarray, shape (T, J, 3)
        World joint positions (+Y up).
    legs : LegJoints
    names : sequence of str
        Joint names of `positions`' second axis.
    frame_time : float, optional
        Seconds per frame: the moving average spans 2/15 s
        (:func:`smoothing_taps`); None: 5 taps, the 30 fps rule.

    Returns
    -------
    d : ndarray, shape (T,)
        Degrees, smoothed.
    forward : ndarray, shape (T, 3)
        Unit forward direction per frame.
    """
    names = list(names)
    hl, hr = positions[:, names.index(legs.hip_l)], positions[:, names.index(legs.hip_r)]
    kl, kr = positions[:, names.index(legs.knee_l)], positions[:, names.index(legs.knee_r)]
    lateral = hl - hr
    lateral = lateral - np.outer(lateral @ _UP, _UP)
    fwd = np.cross(lateral, _UP)
    n = np.linalg.norm(fwd, axis=1, keepdims=True)
    fwd = fwd / np.where(n > 0, n, 1.0)

    def flexion(knee, hip):
        thigh = knee - hip
        return np.degrees(np.arctan2(np.sum(thigh * fwd, axis=1), -(thigh @ _UP)))

    d = flexion(kl, hl) - flexion(kr, hr)
    return _moving_average(d, smoothing_taps(frame_time)), fwd


@dataclass(frozen=True)
class StepSegmentation:
    """Steps of one take.

    Attributes
    ----------
    boundaries : tuple of int
        Frames (of the whole take) where a step starts; the last one ends
        the last step.
    labels : tuple of str
        ``"L"``/``"R"`` per step (``len(boundaries) - 1`` of them).
    threshold : float
        Hysteresis threshold, degrees.
    n_frames : int
        Frames of the whole take.
    d : ndarray, shape (n_frames,)
        The smoothed thigh difference, degrees.
    """

    boundaries: tuple
    labels: tuple
    threshold: float
    n_frames: int
    d: np.ndarray = field(repr=False, compare=False)

    @property
    def crop(self) -> tuple:
        """Kept frames ``[start, end)``, or ``(0, 0)`` when no step is complete."""
        if len(self.boundaries) < 2:
            return (0, 0)
        return (self.boundaries[0], self.boundaries[-1])

    @property
    def n_steps(self) -> int:
        return len(self.labels)

    def steps(self, relative: bool = True) -> list:
        """``[start, end, label]`` per step, frames relative to the crop by default."""
        off = self.boundaries[0] if (relative and self.boundaries) else 0
        return [[self.boundaries[i] - off, self.boundaries[i + 1] - off, self.labels[i]]
                for i in range(len(self.labels))]


def segment_steps(d: np.ndarray, *, min_threshold: float = MIN_THRESHOLD_DEG,
                  left: str = "L", right: str = "R") -> StepSegmentation:
    """Segment a thigh-difference curve into alternating steps (see module doc).

    Parameters
    ----------
    d : ndarray, shape (T,)
        Smoothed ``θ_L − θ_R`` in degrees.
    min_threshold : float
        Lower bound of the hysteresis threshold, degrees.
    left, right : str
        Step label names.

    Returns
    -------
    StepSegmentation
    """
    d = np.asarray(d, dtype=np.float64)
    n = len(d)
    if n == 0:
        return StepSegmentation((), (), float(min_threshold), 0, d)
    a = np.abs(d)
    big = a[a >= np.percentile(a, 75) / 2.0]
    h = max(float(min_threshold), 0.25 * float(np.median(big)))
    positive = d > 0
    # start of the run of equal signs containing each frame
    run_start = np.zeros(n, dtype=np.int64)
    for t in range(1, n):
        run_start[t] = run_start[t - 1] if positive[t] == positive[t - 1] else t
    state = 0
    boundaries, labels = [], []
    for t in range(n):
        if d[t] >= h and state != 1:
            if state == -1:
                boundaries.append(int(run_start[t]))
                labels.append(left)
            state = 1
        elif d[t] <= -h and state != -1:
            if state == 1:
                boundaries.append(int(run_start[t]))
                labels.append(right)
            state = -1
    # labels[i] is the leader after boundary i: the step from boundary i to i+1
    return StepSegmentation(tuple(boundaries), tuple(labels[:-1]) if labels else (),
                            h, n, d)


def find_steps(motion: Motion, *, legs: LegJoints | None = None,
               positions: np.ndarray | None = None, **kwargs) -> StepSegmentation:
    """Step labels of a motion (forward kinematics + :func:`segment_steps`).

    Parameters
    ----------
    motion : Motion
    legs : LegJoints, optional
        Default :func:`leg_joints` of the skeleton's names.
    positions : ndarray, shape (T, J, 3), optional
        World positions if already computed.
    **kwargs
        Passed to :func:`segment_steps`.
    """
    names = motion.skeleton.names
    legs = legs or leg_joints(names)
    pos = motion.positions() if positions is None else positions
    d, _ = thigh_difference(pos, legs, names, motion.frame_time)
    return segment_steps(d, **kwargs)


@dataclass(frozen=True)
class StepCheck:
    """The plausibility check of one take's steps.

    Attributes
    ----------
    name : str
    n_steps : int
    alternate : bool
        Labels strictly alternate.
    forward_agrees : bool
        The forward axis points along the direction of travel.
    leading_ahead : float
        Fraction of steps whose named foot (ankle) is on average ahead.
    strike_low : float
        Fraction of steps in which the named foot touches down: its lowest
        point inside the step is in the lowest quarter of its height range
        over the take.
    boundary_feet : float
        Fraction of steps whose boundaries show the thigh crossing of a
        walk: at the first frame the named (swinging) foot is higher than
        the other, at the last frame (it has struck and bears the weight)
        lower.
    durations : tuple of int
        Frames per step.
    duration_ratio : tuple of float
        ``(min, max)`` of duration / median duration.
    durations_plausible : bool
        Every duration within 0.6 – 1.6 × the median.
    passed : bool
        All of the above hold (fractions equal to 1).
    """

    name: str
    n_steps: int
    alternate: bool
    forward_agrees: bool
    leading_ahead: float
    strike_low: float
    boundary_feet: float
    durations: tuple
    duration_ratio: tuple
    durations_plausible: bool
    passed: bool

    def problems(self) -> list:
        """What failed, in words."""
        out = []
        if self.n_steps == 0:
            out.append("no complete step")
        if not self.alternate:
            out.append("labels do not alternate")
        if not self.forward_agrees:
            out.append("forward axis against the direction of travel")
        if self.leading_ahead < 1:
            out.append(f"leading foot ahead in only {self.leading_ahead:.0%} of steps")
        if self.strike_low < 1:
            out.append(f"striking foot touches down in only {self.strike_low:.0%} of steps")
        if self.boundary_feet < 1:
            out.append(f"swing/stance feet right at the boundaries of only "
                       f"{self.boundary_feet:.0%} of steps")
        if not self.durations_plausible:
            out.append(f"step durations {self.duration_ratio[0]:.2f}-"
                       f"{self.duration_ratio[1]:.2f} x median (allowed 0.6-1.6)")
        return out


def check_steps(motion: Motion, seg: StepSegmentation, *, legs: LegJoints | None = None,
                positions: np.ndarray | None = None, left: str = "L",
                low_ratio: tuple = (0.6, 1.6)) -> StepCheck:
    """Check that a take's step labels are right.

    Parameters
    ----------
    motion : Motion
    seg : StepSegmentation
        From :func:`find_steps`.
    legs : LegJoints, optional
    positions : ndarray, shape (T, J, 3), optional
    left : str
        The label of a left step.
    low_ratio : (float, float)
        Allowed range of duration / median duration.

    Returns
    -------
    StepCheck
    """
    names = list(motion.skeleton.names)
    legs = legs or leg_joints(names)
    pos = motion.positions() if positions is None else positions
    _, fwd = thigh_difference(pos, legs, names, motion.frame_time)
    al, ar = pos[:, names.index(legs.ankle_l)], pos[:, names.index(legs.ankle_r)]
    root = pos[:, names.index(legs.root)] if legs.root else 0.5 * (al + ar)
    n = seg.n_steps
    labels = seg.labels
    alternate = all(labels[i] != labels[i + 1] for i in range(n - 1))
    travel = root[-1] - root[0]
    travel[1] = 0.0
    forward_agrees = bool(np.mean(fwd, axis=0) @ travel > 0)
    ahead, low, feet, durs = 0, 0, 0, []
    for i in range(n):
        s, e = seg.boundaries[i], seg.boundaries[i + 1]
        durs.append(e - s)
        is_left = labels[i] == left
        lead, trail = (al, ar) if is_left else (ar, al)
        rel = np.sum((lead[s:e] - trail[s:e]) * fwd[s:e], axis=1)
        ahead += bool(np.mean(rel) > 0)
        height = lead[:, 1]
        lo, hi = height.min(), height.max()
        low += bool(height[s:e].min() <= lo + 0.25 * (hi - lo))
        feet += bool(lead[s, 1] > trail[s, 1] and lead[e - 1, 1] < trail[e - 1, 1])
    med = float(np.median(durs)) if durs else 0.0
    ratio = (min(durs) / med, max(durs) / med) if durs else (0.0, 0.0)
    plausible = bool(durs) and low_ratio[0] <= ratio[0] and ratio[1] <= low_ratio[1]
    la = ahead / n if n else 0.0
    sl = low / n if n else 0.0
    bf = feet / n if n else 0.0
    passed = bool(n > 0 and alternate and forward_agrees and la == 1.0 and sl == 1.0
                  and bf == 1.0 and plausible)
    return StepCheck(motion.name, n, alternate, forward_agrees, la, sl, bf, tuple(durs),
                     ratio, plausible, passed)
