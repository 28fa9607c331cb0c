"""Recipe step "reconstruct": a BVH take's upper body streamed frame by frame
through the realtime reconstructor, written back as a full-body BVH.

The output has the input's skeleton and frame count: every joint keeps the
input's rotation and the root its translation, except the synthesised
(output-mask) joints, whose rotations are the reconstructor's.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np
from scipy.spatial.transform import Rotation

from gaitkit.corpus.columns import rotation_joints
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.fileio import atomic_write
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, read_bvh, write_bvh
from gaitkit.mocap.skeleton import Pose
from gaitkit.realtime.reconstructor import Reconstructor

__all__ = ["ReplayResult", "replay_features", "reconstruct_motion", "reconstruct_file",
           "timing_summary"]


def timing_summary(seconds) -> dict:
    """Per-frame timing percentiles in microseconds."""
    us = np.asarray(seconds, dtype=np.float64) * 1e6
    if us.size == 0:
        return {"frames": 0}
    return {"frames": int(us.size), "median_us": float(np.median(us)),
            "p90_us": float(np.percentile(us, 90)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "mean_us": float(us.mean())}


class ReplayResult:
    """What a file replay produced.

    Attributes
    ----------
    outputs : ndarray, shape (T, n_output)
        Output statics per input frame.
    labels : list of str
    states : ndarray of int, shape (T,)
    push_seconds : ndarray, shape (T + 1,)
        Time of each :meth:`Reconstructor.push` (and the final flush).
    wall_seconds : float
    """

    def __init__(self, outputs, labels, states, push_seconds, wall_seconds):
        self.outputs = outputs
        self.labels = labels
        self.states = states
        self.push_seconds = push_seconds
        self.wall_seconds = wall_seconds

    def stats(self, frame_rate) -> dict:
        n = self.outputs.shape[0]
        timing = timing_summary(self.push_seconds[:n])
        timing["replay_fps"] = n / self.wall_seconds if self.wall_seconds > 0 else float("inf")
        timing["realtime_factor"] = timing["replay_fps"] / frame_rate
        return timing


def replay_features(reconstructor: Reconstructor, inputs) -> ReplayResult:
    """Stream input statics (T, n_input) through the reconstructor, timing each push."""
    inputs = np.asarray(inputs, dtype=np.float64)
    reconstructor.reset()
    n = inputs.shape[0]
    out = np.zeros((n, reconstructor.output_dim))
    labels = [""] * n
    states = np.zeros(n, dtype=np.intp)
    times = np.empty(n + 1)
    clock = time.perf_counter
    wall = clock()
    for t in range(n):
        t0 = clock()
        frames = reconstructor.push(inputs[t])
        times[t] = clock() - t0
        for f in frames:
            out[f.index], labels[f.index], states[f.index] = f.values, f.label, f.state
    t0 = clock()
    for f in reconstructor.flush():
        out[f.index], labels[f.index], states[f.index] = f.values, f.label, f.state
    times[n] = clock() - t0
    wall = clock() - wall
    if reconstructor.frames_out != n:
        raise GaitkitError(f"the reconstructor gave {reconstructor.frames_out} frames for {n}")
    return ReplayResult(out, labels, states, times, wall)


def reconstruct_motion(reconstructor: Reconstructor, motion: Motion):
    """Reconstruct the output joints of `motion` from its input joints.

    A take at another frame rate than the model's is resampled to the
    model's rate for the reconstructor, and the synthesised rotations are
    brought back to the take's frame times (slerp, the last one held past
    the end), so the result keeps the take's frame rate and frame count
    and every other joint's channels exactly.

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
    result = replay_features(reconstructor, feats[:, reconstructor.in_static])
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
    out = Motion.from_pose(sk, Pose(rot, pose.translations), source.frame_time,
                           (source.name or "take") + "_reconstructed")
    return out, result


def reconstruct_file(model_dir, input_bvh, output_bvh, *, stats_path=None,
                     labels_path=None, **options) -> dict:
    """``gaitkit reconstruct``: BVH in, full-body BVH out.

    Parameters
    ----------
    model_dir : str or os.PathLike
        A ``gaitkit train`` folder.
    input_bvh, output_bvh : str or os.PathLike
    stats_path : str or os.PathLike, optional
        Write the per-frame timing percentiles (and options) as JSON.
    labels_path : str or os.PathLike, optional
        Write the decoded steps as an HTK label file.
    **options
        :class:`~gaitkit.realtime.reconstructor.Reconstructor` options.

    Returns
    -------
    dict
        Timing statistics and the options used.
    """
    rec = Reconstructor.from_model_dir(model_dir, **options)
    motion = read_bvh(input_bvh)
    out, result = reconstruct_motion(rec, motion)
    write_bvh(output_bvh, out)
    stats = {"input": os.fspath(input_bvh), "output": os.fspath(output_bvh),
             "options": rec.options, "delay_frames": rec.delay,
             "timing": result.stats(rec.frame_rate)}
    if labels_path is not None:
        from gaitkit.htk.label import Label, Transcription, write_lab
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
