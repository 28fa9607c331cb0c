"""A take as another capture set-up would have recorded it.

Each function returns a new :class:`~gaitkit.mocap.bvh.Motion` of the same
movement under one change of the set-up: the length unit or the bone
lengths (:func:`rescale`), the Euler order of the rotation channels
(:func:`reorder_channels`), the joint names (:func:`rename_joints`), the
frame rate (:func:`gaitkit.mocap.features.resample`) or the tempo
(:func:`retime`).  They are what ``tools/evaluate_transfer.py`` checks the
pipeline against: a unit, a channel order, a naming or a frame rate must
not change what gaitkit finds (the steps, the features, the figures) beyond
the resampling error; bone lengths and tempo change the walk itself.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from gaitkit.errors import UsageError
from gaitkit.mocap.bvh import Motion
from gaitkit.mocap.features import resample
from gaitkit.mocap.skeleton import Pose

__all__ = ["rescale", "reorder_channels", "rename_joints", "retime"]

_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def rescale(motion: Motion, factor: float) -> Motion:
    """Every offset, end site and translation times `factor`.

    ``factor = 0.01`` turns a skeleton in cm into metres; 0.9 or 1.1 gives a
    smaller or larger performer with the same joint rotations.

    Parameters
    ----------
    motion : Motion
    factor : float
        Positive.

    Returns
    -------
    Motion
        The same rotations; lengths times `factor`.
    """
    if not (factor > 0 and math.isfinite(factor)):
        raise UsageError(f"scale factor must be a positive number, got {factor!r}")
    sk = motion.skeleton
    pose = motion.pose()
    scaled = dataclasses.replace(
        sk, offsets=np.asarray(sk.offsets, dtype=np.float64) * factor,
        end_sites=tuple(None if e is None else np.asarray(e, dtype=np.float64) * factor
                        for e in sk.end_sites))
    return Motion.from_pose(scaled, Pose(pose.rotations, pose.translations * factor),
                            motion.frame_time, motion.name)


def reorder_channels(motion: Motion, order: str = "ZYX") -> Motion:
    """The same rotations written with the Euler order `order` on every joint.

    Position channels stay first, in their order; a joint without rotation
    channels keeps none.

    Parameters
    ----------
    motion : Motion
    order : str
        One of ``XYZ, XZY, YXZ, YZX, ZXY, ZYX`` (the channels' file order).

    Returns
    -------
    Motion
    """
    if order not in _ORDERS:
        raise UsageError(f"rotation order must be one of {', '.join(_ORDERS)}, got {order!r}")
    sk = motion.skeleton
    channels = tuple(tuple(c for c in ch if c.endswith("position"))
                     + (tuple(f"{a}rotation" for a in order)
                        if any(c.endswith("rotation") for c in ch) else ())
                     for ch in sk.channels)
    return Motion.from_pose(dataclasses.replace(sk, channels=channels), motion.pose(),
                            motion.frame_time, motion.name)


def rename_joints(motion: Motion, names: dict) -> Motion:
    """The joints renamed by the map `names` (``{old: new}``; others kept).

    Raises
    ------
    UsageError
        A name of the map that is not a joint, or two joints given one name.
    """
    sk = motion.skeleton
    unknown = [n for n in names if n not in sk.names]
    if unknown:
        raise UsageError(f"joint(s) {', '.join(map(repr, unknown))} to rename are not in the "
                         f"skeleton")
    new = tuple(names.get(n, n) for n in sk.names)
    if len(set(new)) != len(new):
        twice = sorted({n for n in new if new.count(n) > 1})
        raise UsageError(f"renaming gives two joints the name(s) {', '.join(twice)}")
    return Motion(dataclasses.replace(sk, names=new), motion.frame_time, motion.values,
                  motion.name)


def retime(motion: Motion, tempo: float) -> Motion:
    """The same walk `tempo` times as fast, at the same frame rate.

    The motion is resampled at ``fps / tempo`` (slerp) and its frames are
    played at ``fps``: ``tempo = 1.15`` is 15% faster (every step 1/1.15 as
    long), 0.85 slower.

    Parameters
    ----------
    motion : Motion
    tempo : float
        Positive.

    Returns
    -------
    Motion
        Frame time unchanged; about ``n_frames / tempo`` frames.
    """
    if not (tempo > 0 and math.isfinite(tempo)):
        raise UsageError(f"tempo must be a positive number, got {tempo!r}")
    r = resample(motion, motion.fps / tempo)
    return Motion(r.skeleton, motion.frame_time, r.values, motion.name)
