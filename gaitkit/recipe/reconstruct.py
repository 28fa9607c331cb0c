"""Recipe step "reconstruct": a BVH take's upper body through the realtime
reconstructor, written back as a full-body BVH.

The output has the input's skeleton and frame count: every joint keeps the
input's rotation and the root its translation, except the synthesised
(output-mask) joints, whose rotations are the reconstructor's.  The frames
are those of a live stream; they are computed a take at a time
(:meth:`Reconstructor.replay`), and the statistics also time a streamed
replay push by push (the latency a live input would see).

A corpus with ``[corpus] heading = "remove"`` synthesises the hips in the
heading frame (the walking direction taken off); they are written with the
input take's own smoothed heading
(:func:`gaitkit.mocap.features.take_heading`): the capture gives the upper
body's world orientation, which a BVH carries through its root, the hips.
The heading is smoothed over about a gait cycle centred on each frame (half
a second of the input ahead), a property of the written file, not of the
reconstructor's zero-delay stream.
"""
from __future__ import annotations

import json
import os
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from gaitkit.corpus.columns import rotation_joints
from gaitkit.errors import GaitkitError, GaitkitWarning, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.htk.label import Label, Transcription, write_lab
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, read_bvh, write_bvh
from gaitkit.mocap.skeleton import Pose, forward_kinematics
from gaitkit.realtime.reconstructor import STEP_MAX_OF_LONGEST, Reconstructor, ReplayResult

__all__ = ["reconstruct_motion", "reconstruct_file", "replay_timing"]


def reconstruct_motion(reconstructor: Reconstructor, motion: Motion, *, timed=False):
    """Reconstruct the output joints of `motion` from its input joints.

    A take at another frame rate than the model's is resampled to the
    model's rate for the reconstructor, and the synthesised rotations are
    brought back to the take's frame times (slerp, the last one held past
    the end), so the result keeps the take's frame rate and frame count
    and every other joint's channels exactly.

    Parameters
    ----------
    reconstructor : Reconstructor
    motion : Motion
    timed : bool
        Stream the take push by push and time every push (the frames are
        the same; see :meth:`Reconstructor.replay`).

    Returns
    -------
    Motion
        The full-body result (input skeleton, frame rate and frame count).
    ReplayResult
        At the model's frame rate.
    """
    manifest = reconstructor.manifest
    spec = manifest.features
    if motion.skeleton.names != spec.skeleton.names:
        missing = [j for j in spec.joints if j not in motion.skeleton.names]
        raise UsageError(f"take {motion.name or '<motion>'} has another skeleton than the "
                         f"model's corpus" + (f" (no joint {missing[0]})" if missing else ""))
    manifest.check_skeleton(motion.skeleton, f"take {motion.name or '<motion>'}")
    source = motion
    if abs(motion.fps - reconstructor.frame_rate) > 1e-3 * reconstructor.frame_rate:
        motion = F.resample(motion, reconstructor.frame_rate)
    feats = F.extract_features(motion, spec)
    result = reconstructor.replay(feats[:, reconstructor.in_static], timed=timed)
    pose = source.pose()
    rot = pose.rotations.copy()
    sk = source.skeleton
    if source is not motion:
        # output frame k (time k / fps_in) between model frames i0 and i1
        t = np.arange(source.n_frames) * source.frame_time * reconstructor.frame_rate
        n = motion.n_frames
        i0 = np.clip(np.floor(t + 1e-9).astype(np.intp), 0, n - 1)
        i1 = np.minimum(i0 + 1, n - 1)
        w = np.where(i0 == i1, 0.0, np.clip(t - i0, 0.0, 1.0))[:, None]
    for joint, cols in rotation_joints(reconstructor.output_names):
        r = Rotation.from_rotvec(result.outputs[:, list(cols)])
        if source is not motion:
            r0, r1 = r[i0], r[i1]
            r = r0 * Rotation.from_rotvec((r0.inv() * r1).as_rotvec() * w)
        rot[:, sk.index(joint)] = r.as_matrix()
        if spec.heading == "remove" and joint == spec.heading_joint:
            rot[:, sk.index(joint)] = _with_heading(source, spec, rot[:, sk.index(joint)])
    out = Motion.from_pose(sk, Pose(rot, pose.translations), source.frame_time,
                           (source.name or "take") + "_reconstructed")
    return out, result


def _with_heading(source: Motion, spec, free):
    """The heading joint's local rotations, shape (T, 3, 3), from its
    heading-free ones `free`: the `source` take's own heading put back."""
    yaw = F.take_heading(source, spec)
    world = Rotation.from_rotvec(np.outer(yaw, [0.0, 1.0, 0.0])).as_matrix() @ free
    parent = source.skeleton.parents[source.skeleton.index(spec.heading_joint)]
    if parent < 0:
        return world
    _, wrot = forward_kinematics(source.skeleton, source.pose())
    return wrot[:, parent].transpose(0, 2, 1) @ world


def decode_summary(labels, states, frame_rate, step_frames=None, name="take",
                   bounds=None) -> dict:
    """The decoded steps of a take in one line, and a warning for a lock-up.

    A decoded step may be somewhat longer than every training step (the
    decoder's duration bounds allow
    :data:`~gaitkit.realtime.reconstructor.STEP_MAX_OF_LONGEST` times the
    longest); a lock-up is a run longer than that, or, under the bounds
    (which no run outlasts), a model held as long as the bound allows and
    come back to after a step shorter than the shortest allowed, twice or
    more: the bound, not the input, moves the decoder off it.  A step at
    the bound alone is no lock-up (the slowest walker's steps reach it).

    Parameters
    ----------
    labels : sequence of str
        The decided model per frame.
    states : sequence of int
        The decided HTK state number per frame.
    frame_rate : float, frames per second
    step_frames : dict, optional
        Training step lengths per model (frames), as
        :func:`~gaitkit.realtime.reconstructor.training_step_frames` gives.
    name : str
        The take, for the message.
    bounds : dict of str to (int, int), optional
        The decoder's step-duration bounds in frames (``OnlineDecoder.durations``);
        without them a step may last ``STEP_MAX_OF_LONGEST`` times the
        longest training step.

    Returns
    -------
    dict
        ``steps``, ``frames``, ``longest_run_s`` (seconds on one model),
        ``longest_training_step_s`` and ``longest_allowed_step_s`` (or
        None), ``pinned_steps`` (steps cut at the longest allowed length),
        ``locked`` (those of them the decoder came back to after a step
        shorter than the shortest allowed) and the line ``summary``.  Warns
        (:class:`~gaitkit.errors.GaitkitWarning`) on a lock-up.
    """
    n, runs, start = len(labels), [], 0
    for t in range(1, n + 1):
        if t == n or labels[t] != labels[start] or states[t] < states[t - 1]:
            runs.append((start, t - start, str(labels[start])))
            start = t
    run = max((r for _, r, _ in runs), default=0)
    trained = {m: max(v) for m, v in (step_frames or {}).items() if v}
    longest = max(trained.values(), default=None)
    if bounds:
        allowed = {m: int(hi) for m, (_, hi) in bounds.items()}
    else:
        allowed = {m: int(np.ceil(STEP_MAX_OF_LONGEST * v)) for m, v in trained.items()}
    cap = max(allowed.values(), default=None)
    limits = [allowed.get(m, cap) for _, _, m in runs]
    over = [k for k, (_, r, _) in enumerate(runs) if limits[k] is not None and r > limits[k]]
    # steps cut at the bound, not counting a take's last (cut by its end)
    pinned = [k for k, (_, r, _) in enumerate(runs[:-1])
              if bounds and limits[k] is not None and r >= limits[k]]
    shortest = {m: int(lo) for m, (lo, _) in (bounds or {}).items()}
    locked = [k for k in pinned if k + 2 < len(runs) and runs[k + 2][2] == runs[k][2]
              and runs[k + 1][1] < shortest.get(runs[k + 1][2], 0)]
    out = {"steps": len(runs), "frames": n, "longest_run_s": run / frame_rate,
           "longest_training_step_s": None if longest is None else longest / frame_rate,
           "longest_allowed_step_s": None if cap is None else cap / frame_rate,
           "pinned_steps": len(pinned), "locked": len(locked)}
    out["summary"] = (f"{len(runs)} steps recognised in {n} frames; longest run on one model "
                      f"{run / frame_rate:.1f} s")
    if over:
        k = max(over, key=lambda k: runs[k][1])
        warnings.warn(f"{name}: the decoder stayed on one model for "
                      f"{runs[k][1] / frame_rate:.1f} s from {runs[k][0] / frame_rate:.1f} s, "
                      f"longer than a step may last ({limits[k] / frame_rate:.1f} s, "
                      f"{STEP_MAX_OF_LONGEST}x the longest training step): the decoded steps "
                      f"(and the legs) are likely wrong there", GaitkitWarning, stacklevel=2)
    elif len(locked) >= 2:
        k = locked[0]
        warnings.warn(f"{name}: {len(locked)} times from {runs[k][0] / frame_rate:.1f} s the "
                      f"decoder held {runs[k][2]} as long as a step may "
                      f"({limits[k] / frame_rate:.1f} s) and came back to it after a step "
                      f"shorter than the shortest allowed: it followed its duration bound, "
                      f"not the input; the decoded steps (and the legs) are likely wrong "
                      f"there", GaitkitWarning, stacklevel=2)
    return out


def _model_inputs(rec, motion):
    """The take's input statics at the model's frame rate."""
    if abs(motion.fps - rec.frame_rate) > 1e-3 * rec.frame_rate:
        motion = F.resample(motion, rec.frame_rate)
    return F.extract_features(motion, rec.manifest.features)[:, rec.in_static]


def replay_timing(rec: Reconstructor, whole: ReplayResult, streamed: ReplayResult) -> dict:
    """The figures ``gaitkit reconstruct`` reports for one take.

    ``replay_fps`` and ``realtime_factor``: the whole-file replay (`whole`,
    the take computed a take at a time).  ``median_us``, ``p90_us``,
    ``p99_us``, ``max_us``, ``mean_us`` and ``stream_fps``: the same take
    streamed push by push (`streamed`, a timed :meth:`Reconstructor.replay`),
    the latency a live input sees.  The two replays give the same frames
    (checked here, to rounding).
    """
    if not np.allclose(streamed.outputs, whole.outputs, rtol=0, atol=1e-9):
        raise GaitkitError("the streamed and whole-file replays differ (max "
                           f"{np.max(np.abs(streamed.outputs - whole.outputs)):.3g})")
    timing = streamed.stats(rec.frame_rate)
    timing["stream_fps"] = timing.pop("replay_fps")
    timing.update(whole.stats(rec.frame_rate))
    return timing


def reconstruct_file(model_dir, input_bvh, output_bvh, *, stats_path=None,
                     labels_path=None, mixtures=None, reconstructor=None,
                     **options) -> dict:
    """``gaitkit reconstruct``: BVH in, full-body BVH out.

    Parameters
    ----------
    model_dir : str or os.PathLike
        A ``gaitkit train`` folder.
    input_bvh, output_bvh : str or os.PathLike
    stats_path : str or os.PathLike, optional
        Write the timing (see :func:`replay_timing`) and options as JSON.
    labels_path : str or os.PathLike, optional
        Write the decoded steps as an HTK label file.
    mixtures : int, optional
        The model folder's training round of this many mixture components
        per state (default: its final models).
    reconstructor : Reconstructor, optional
        One already built from `model_dir` (then neither `mixtures` nor
        `options`): a caller that reconstructs many takes builds it once.
    **options
        :class:`~gaitkit.realtime.reconstructor.Reconstructor` options.

    Returns
    -------
    dict
        Timing statistics (``timing``, see :func:`replay_timing`) and the
        options used.
    """
    if reconstructor is not None and (options or mixtures is not None):
        raise UsageError("reconstruct_file takes a reconstructor or options, not both")
    rec = reconstructor if reconstructor is not None else \
        Reconstructor.from_model_dir(model_dir, mixtures=mixtures, **options)
    motion = read_bvh(input_bvh)
    out, result = reconstruct_motion(rec, motion)
    write_bvh(output_bvh, out)
    stats = {"input": os.fspath(input_bvh), "output": os.fspath(output_bvh),
             "options": rec.options, "delay_frames": rec.delay,
             "timing": replay_timing(rec, result, rec.replay(_model_inputs(rec, motion),
                                                             timed=True)),
             "decode": decode_summary(result.labels, result.states, rec.frame_rate,
                                      rec.step_frames, os.path.basename(os.fspath(input_bvh)),
                                      bounds=rec.decoder.durations)}
    if labels_path is not None:
        samp = rec.manifest.samp_period
        labs, start = [], 0
        for t in range(1, len(result.labels) + 1):
            if t == len(result.labels) or result.labels[t] != result.labels[start] or \
                    (result.states[t] < result.states[t - 1]):
                labs.append(Label(start * samp, t * samp, result.labels[start]))
                start = t
        write_lab(labels_path, Transcription.from_labels(labs))
    if stats_path is not None:
        with atomic_write(stats_path, "w") as f:
            json.dump(stats, f, indent=1)
    return stats
