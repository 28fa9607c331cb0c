"""Motion features: joint rotations as exponential maps, root translation,
resampling, and the way back from features to a BVH motion.

A *feature spec* (:class:`FeatureSpec`) says which joints are features, how
the root's translation is represented and holds what is needed to invert
the features (the skeleton, the rest values of the joints that are not
features, the branch references).  Feature columns are named
``"<joint>.rx"``, ``".ry"``, ``".rz"`` for rotation vectors (radians) and
``"<root>.px|py|pz"`` or ``"<root>.height|vfwd|vside"`` for the root.

Exponential maps are made continuous over time by the branch rule of the
HTK reference corpus (its README, section 1): with ``u = v/|v|`` the
candidates are ``v + 2πk·u``, ``k ∈ {-1, 0, 1}``; frame 0 takes the candidate
closest to the joint's reference vector, every later frame the candidate
closest to the previous frame's output.

A spec may take the walking direction off the features (``heading =
"remove"``): the root-most feature joint (the hips) is then expressed in a
*heading frame*, its world rotation with the take's smoothed heading (the
yaw of its facing direction, unwrapped and smoothed over about one gait
cycle, :data:`HEADING_SMOOTH_SECONDS`) taken off, so a walk in another
direction than the training takes gives the same features while the
pelvis's own yaw swing inside a step stays in them.  The input joints
(local rotations relative to their parents) say nothing of the heading, so
no mapping can predict it; :func:`features_to_pose` puts one back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from gaitkit.errors import UsageError
from gaitkit.mocap.bvh import Motion
from gaitkit.mocap.skeleton import Pose, Skeleton, forward_kinematics

__all__ = [
    "ROOT_MODES",
    "HEADING_MODES",
    "HEADING_SMOOTH_SECONDS",
    "FeatureSpec",
    "continuous_rotvec",
    "varying_joints",
    "root_translation_joint",
    "make_spec",
    "extract_features",
    "features_to_pose",
    "features_to_motion",
    "take_heading",
    "smooth_heading",
    "resample",
    "samp_period_of",
]

ROOT_MODES = ("none", "position", "height_velocity")
_ROOT_AXES = {"none": (), "position": ("px", "py", "pz"),
              "height_velocity": ("height", "vfwd", "vside")}
_UP = np.array([0.0, 1.0, 0.0])
HEADING_MODES = ("keep", "remove")
#: Standard deviation (seconds) of the Gaussian that smooths a take's heading:
#: about one gait cycle (two steps, ~1 s) spans ±1 standard deviation, so the
#: pelvis's yaw swing (one period per cycle) is damped to a few percent
#: (exp(-2 π² σ² f²): 0.7% at 1 Hz, 4% at 0.8 Hz) while a turn passes.
HEADING_SMOOTH_SECONDS = 0.5
_TWO_PI = 2.0 * math.pi


def samp_period_of(frame_time: float) -> int:
    """HTK sample period in 100 ns units: ``round(1e7 · frame_time)``."""
    return int(round(1e7 * float(frame_time)))


def continuous_rotvec(v: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
    """Choose the branch of every rotation vector so the sequence is continuous.

    Parameters
    ----------
    v : ndarray, shape (T, 3) or (T, J, 3)
        Rotation vectors (any branch, e.g. scipy's canonical ``|v| <= π``).
    reference : ndarray, shape (3,) or (J, 3), optional
        Frame 0 takes the candidate closest to it; without one, frame 0 is
        kept as given.

    Returns
    -------
    ndarray, same shape as `v`
        Each frame's vector replaced by ``v + 2πk·v/|v|``, ``k ∈ {-1, 0, 1}``,
        the candidate closest (Euclidean) to the previous output.
    """
    v = np.asarray(v, dtype=np.float64)
    squeeze = v.ndim == 2
    if squeeze:
        v = v[:, None, :]
    if v.ndim != 3 or v.shape[-1] != 3:
        raise UsageError(f"rotation vectors must have shape (T, 3) or (T, J, 3), got {v.shape}")
    n_frames, n_joints, _ = v.shape
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(norm > 0, v / np.where(norm > 0, norm, 1.0), 0.0)
    # candidates: (T, J, 3 [k], 3 [xyz]) for k = -1, 0, +1
    ks = np.array([-1.0, 0.0, 1.0])
    cand = v[:, :, None, :] + _TWO_PI * ks[None, None, :, None] * u[:, :, None, :]
    out = np.empty_like(v)
    joint_idx = np.arange(n_joints)
    if reference is None:
        out[0] = v[0]
    else:
        ref = np.asarray(reference, dtype=np.float64).reshape(n_joints, 3)
        best = np.argmin(np.sum((cand[0] - ref[:, None, :]) ** 2, axis=-1), axis=-1)
        out[0] = cand[0, joint_idx, best]
    for t in range(1, n_frames):
        best = np.argmin(np.sum((cand[t] - out[t - 1][:, None, :]) ** 2, axis=-1), axis=-1)
        out[t] = cand[t, joint_idx, best]
    return out[:, 0, :] if squeeze else out


def varying_joints(motion: Motion, *, atol: float = 1e-9) -> list:
    """Joints whose rotation channels are not constant over `motion`."""
    sk = motion.skeleton
    starts = sk.channel_starts
    out = []
    for j, chans in enumerate(sk.channels):
        cols = [starts[j] + k for k, c in enumerate(chans) if c.endswith("rotation")]
        if cols and np.ptp(motion.values[:, cols], axis=0).max() > atol:
            out.append(sk.names[j])
    return out


def _position_varying(motion: Motion, atol: float = 1e-3) -> list:
    """Joints whose position channels vary by more than `atol` BVH units."""
    sk = motion.skeleton
    starts = sk.channel_starts
    out = []
    for j, chans in enumerate(sk.channels):
        cols = [starts[j] + k for k, c in enumerate(chans) if c.endswith("position")]
        if cols and motion.n_frames > 1 and np.ptp(motion.values[:, cols], axis=0).max() > atol:
            out.append(sk.names[j])
    return out


def root_translation_joint(motion: Motion, *, atol: float = 1e-9) -> str:
    """The first joint whose position channels vary (the body's root), else joint 0."""
    varying = _position_varying(motion, atol)
    return varying[0] if varying else motion.skeleton.names[0]


@dataclass(frozen=True, eq=False)
class FeatureSpec:
    """What the feature columns are and how to turn them back into motion.

    Parameters
    ----------
    skeleton : Skeleton
    joints : tuple of str
        Joints whose rotation is a feature (3 columns each), skeleton order.
    root : {"none", "position", "height_velocity"}
        Root translation features: none; world position ``px py pz``; or
        world height plus horizontal velocity (BVH units per second) along
        the body's heading and to its side (``up × heading``).
    root_joint : str
        The joint whose translation is the root's.
    heading_axis : ndarray, shape (3,)
        Local axis of `root_joint` whose horizontal projection is the heading.
    reference : ndarray, shape (len(joints), 3)
        Branch reference vector of each feature joint (radians).
    rest_rotvecs : ndarray, shape (J, 3)
        Rotation used for joints that are not features.
    rest_translations : ndarray, shape (J, 3)
        Local translation used for every joint (the root's is replaced).
    translation_joints : tuple of str
        Joints other than `root_joint` whose local translation (BVH units)
        is a feature (``<joint>.tx .ty .tz``): takes that key the position
        of more than one joint.
    heading : {"keep", "remove"}
        "remove": the rotation of :attr:`heading_joint` (the root-most
        feature joint) is its world rotation in the take's heading frame
        (see the module doc); "keep": its local rotation, as every other
        joint's.
    heading_joint_axis : ndarray, shape (3,), optional
        Local axis of :attr:`heading_joint` whose horizontal projection is
        its facing direction (``heading = "remove"`` only).
    heading_start : float
        The reference take's smoothed heading at frame 0 (radians, a yaw
        about +y): :func:`features_to_pose` puts it back when the caller
        gives none.
    """

    skeleton: Skeleton
    joints: tuple
    root: str
    root_joint: str
    heading_axis: np.ndarray
    reference: np.ndarray
    rest_rotvecs: np.ndarray
    rest_translations: np.ndarray
    translation_joints: tuple = ()
    heading: str = "keep"
    heading_joint_axis: np.ndarray | None = None
    heading_start: float = 0.0

    def __post_init__(self):
        if self.root not in ROOT_MODES:
            raise UsageError(f"unknown root feature mode {self.root!r} "
                             f"(choose {', '.join(ROOT_MODES)})")
        if self.heading not in HEADING_MODES:
            raise UsageError(f"heading must be one of {', '.join(HEADING_MODES)}, "
                             f"got {self.heading!r}")
        if self.heading == "remove":
            if not self.joints:
                raise UsageError('heading = "remove" needs a feature joint to take the '
                                 'heading off')
            if self.heading_joint_axis is None:
                raise UsageError('heading = "remove" needs the heading joint\'s facing axis')
            axis = np.asarray(self.heading_joint_axis, dtype=np.float64).reshape(3)
            object.__setattr__(self, "heading_joint_axis", axis)
        else:
            object.__setattr__(self, "heading_joint_axis", None)
        object.__setattr__(self, "heading_start", float(self.heading_start))
        for j in self.joints:
            self.skeleton.index(j)
        self.skeleton.index(self.root_joint)
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "translation_joints", tuple(self.translation_joints))
        for j in self.translation_joints:
            self.skeleton.index(j)
            if j == self.root_joint:
                raise UsageError(f"joint {j!r} is the root joint; its translation is "
                                 f"given by the root features")
        for name, shape in (("heading_axis", (3,)), ("reference", (len(self.joints), 3)),
                            ("rest_rotvecs", (self.skeleton.n_joints, 3)),
                            ("rest_translations", (self.skeleton.n_joints, 3))):
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(shape)
            object.__setattr__(self, name, arr)

    @property
    def heading_joint(self) -> str | None:
        """The root-most feature joint (fewest ancestors; the first of those
        in file order), whose rotation ``heading = "remove"`` takes the
        heading off; None without feature joints."""
        if not self.joints:
            return None
        parents = self.skeleton.parents

        def depth(j):
            d, p = 0, parents[self.skeleton.index(j)]
            while p >= 0:
                d, p = d + 1, parents[p]
            return d

        return min(self.joints, key=depth)

    @property
    def columns(self) -> list:
        """Column names, e.g. ``["Spine.rx", ..., "Hips.height", ...]``."""
        cols = [f"{j}.{a}" for j in self.joints for a in ("rx", "ry", "rz")]
        cols += [f"{self.root_joint}.{a}" for a in _ROOT_AXES[self.root]]
        return cols + [f"{j}.{a}" for j in self.translation_joints for a in ("tx", "ty", "tz")]

    @property
    def dim_joints(self) -> list:
        """The joint of every column."""
        return [c.rsplit(".", 1)[0] for c in self.columns]

    @property
    def n_dims(self) -> int:
        return (3 * len(self.joints) + len(_ROOT_AXES[self.root])
                + 3 * len(self.translation_joints))

    def to_dict(self) -> dict:
        return {"skeleton": self.skeleton.to_dict(), "joints": list(self.joints),
                "root": self.root, "root_joint": self.root_joint,
                "heading_axis": self.heading_axis.tolist(),
                "reference": {j: r.tolist() for j, r in zip(self.joints, self.reference)},
                "rest_rotvecs": self.rest_rotvecs.tolist(),
                "rest_translations": self.rest_translations.tolist(),
                "translation_joints": list(self.translation_joints),
                # written only when removed: a "keep" manifest stays byte for
                # byte the one written before the setting existed
                **({"heading": self.heading,
                    "heading_joint_axis": self.heading_joint_axis.tolist(),
                    "heading_start": self.heading_start}
                   if self.heading == "remove" else {})}

    @classmethod
    def from_dict(cls, d: dict) -> "FeatureSpec":
        joints = tuple(d["joints"])
        return cls(Skeleton.from_dict(d["skeleton"]), joints, d["root"], d["root_joint"],
                   np.array(d["heading_axis"]),
                   np.array([d["reference"][j] for j in joints]).reshape(-1, 3),
                   np.array(d["rest_rotvecs"]), np.array(d["rest_translations"]),
                   tuple(d.get("translation_joints", ())),
                   # manifests written before the heading setting keep it
                   d.get("heading", "keep"),
                   d.get("heading_joint_axis"), d.get("heading_start", 0.0))


def _canonical_rotvecs(pose: Pose) -> np.ndarray:
    n_frames, n_joints = pose.rotations.shape[:2]
    rv = Rotation.from_matrix(pose.rotations.reshape(-1, 3, 3)).as_rotvec()
    return rv.reshape(n_frames, n_joints, 3)


def _heading_axis(world_rot: np.ndarray, world_pos: np.ndarray) -> np.ndarray:
    """The local axis (±x, ±y, ±z) of the root that best points along travel."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    dirs = np.einsum("tab,kb->tka", world_rot, axes)       # (T, 6, 3)
    dirs[..., 1] = 0.0
    travel = world_pos[-1] - world_pos[0]
    travel[1] = 0.0
    if np.linalg.norm(travel) > 1e-9:
        score = np.mean(dirs @ (travel / np.linalg.norm(travel)), axis=0)
    else:
        score = np.mean(np.linalg.norm(dirs, axis=-1), axis=0)
    return axes[int(np.argmax(score))]


def _heading(world_rot_root: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Unit horizontal heading per frame, shape (T, 3)."""
    h = world_rot_root @ axis
    h[:, 1] = 0.0
    n = np.linalg.norm(h, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise UsageError("the root's heading axis points straight up in some frame; "
                         "choose another heading axis")
    return h / n


def _facing_yaw(world_rot: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Unwrapped yaw (radians, about +y, 0 facing +z) of ``world_rot @ axis``.

    Parameters
    ----------
    world_rot : ndarray, shape (T, 3, 3)
    axis : ndarray, shape (3,)

    Returns
    -------
    ndarray, shape (T,)
    """
    d = world_rot @ axis
    if np.any(np.hypot(d[:, 0], d[:, 2]) < 1e-9):
        raise UsageError("the heading joint's facing axis points straight up in some frame; "
                         "its heading is undefined there")
    return np.unwrap(np.arctan2(d[:, 0], d[:, 2]))


def smooth_heading(yaw, frame_time: float) -> np.ndarray:
    """A yaw track smoothed over about one gait cycle.

    A Gaussian of :data:`HEADING_SMOOTH_SECONDS` standard deviation; the
    ends are padded by point reflection (``2 y[0] - y[k]``), so a constant
    or steadily turning heading is kept exactly up to the ends.

    Parameters
    ----------
    yaw : array-like, shape (T,)
        Unwrapped yaw, radians.
    frame_time : float
        Seconds per frame.

    Returns
    -------
    ndarray, shape (T,)
    """
    yaw = np.asarray(yaw, dtype=np.float64).reshape(-1)
    if yaw.size < 2:
        return yaw.copy()
    sigma = HEADING_SMOOTH_SECONDS / float(frame_time)
    pad = math.ceil(4.0 * sigma) + 1
    padded = np.pad(yaw, pad, mode="reflect", reflect_type="odd")
    return gaussian_filter1d(padded, sigma, mode="nearest", truncate=4.0)[pad:pad + yaw.size]


def _yaw_matrices(yaw: np.ndarray) -> np.ndarray:
    """Rotations about +y by `yaw` (radians), shape (T, 3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((yaw.size, 3, 3))
    out[:, 0, 0] = c
    out[:, 0, 2] = s
    out[:, 1, 1] = 1.0
    out[:, 2, 0] = -s
    out[:, 2, 2] = c
    return out


def _heading_of(world_rot: np.ndarray, axis: np.ndarray, frame_time: float) -> np.ndarray:
    return smooth_heading(_facing_yaw(world_rot, axis), frame_time)


def take_heading(motion: Motion, spec: FeatureSpec) -> np.ndarray:
    """A take's smoothed heading: the yaw ``heading = "remove"`` takes off.

    Parameters
    ----------
    motion : Motion
        Of the spec's skeleton.
    spec : FeatureSpec
        With ``heading = "remove"``.

    Returns
    -------
    ndarray, shape (T,)
        Radians about +y (0 facing +z), unwrapped, per frame of `motion`.
    """
    if spec.heading != "remove":
        raise UsageError("the feature spec keeps the heading (heading = \"keep\"): "
                         "it takes none off")
    _, wrot = forward_kinematics(motion.skeleton, motion.pose())
    return _heading_of(wrot[:, motion.skeleton.index(spec.heading_joint)],
                       spec.heading_joint_axis, motion.frame_time)


def make_spec(motion: Motion, joints=None, root: str = "none", *,
              root_joint: str | None = None, reference: dict | None = None,
              translation_joints=None, heading: str = "keep") -> FeatureSpec:
    """A feature spec for motions of `motion`'s skeleton.

    Parameters
    ----------
    motion : Motion
        The reference take: its frame 0 gives the branch references (unless
        `reference` is given) and the rest values; its travel direction the
        heading axis.
    joints : sequence of str, optional
        Feature joints; default every joint whose rotation varies in `motion`.
        Kept in skeleton order.
    root : {"none", "position", "height_velocity"}
    root_joint : str, optional
        Default :func:`root_translation_joint`.
    reference : dict, optional
        ``{joint: rotation vector}`` branch references (e.g. from the HTK
        reference corpus' ``expmap_reference.json``).
    translation_joints : sequence of str, optional
        Joints whose local translation is a feature; default (unless `root`
        is "none") every joint but the root joint whose position channels
        vary in `motion`.
    heading : {"keep", "remove"}
        "remove": the root-most feature joint's rotation is expressed in the
        take's heading frame (see the module doc); its facing axis is the
        local axis that best points along `motion`'s travel.

    Returns
    -------
    FeatureSpec
    """
    sk = motion.skeleton
    if joints is None:
        joints = varying_joints(motion)
    missing = [j for j in joints if j not in sk.names]
    if missing:
        raise UsageError(f"joints not in the skeleton: {', '.join(missing)}")
    joints = [n for n in sk.names if n in set(joints)]
    pose = motion.pose()
    canon = _canonical_rotvecs(pose)[0]
    idx = [sk.index(j) for j in joints]
    if reference is None:
        ref = canon[idx]
    else:
        ref = np.array([reference[j] if j in reference else canon[i]
                        for j, i in zip(joints, idx)]).reshape(-1, 3)
    rj = root_joint or root_translation_joint(motion)
    wpos, wrot = forward_kinematics(sk, pose)
    axis = _heading_axis(wrot[:, sk.index(rj)], wpos[:, sk.index(rj)])
    if translation_joints is None:
        translation_joints = [] if root == "none" else [
            n for n in _position_varying(motion) if n != rj]
    spec = FeatureSpec(sk, tuple(joints), root, rj, axis, ref, canon,
                       pose.translations[0], tuple(translation_joints))
    if heading not in HEADING_MODES:
        raise UsageError(f"heading must be one of {', '.join(HEADING_MODES)}, "
                         f"got {heading!r}")
    if heading == "keep":
        return spec
    if not joints:
        raise UsageError('heading = "remove" needs a feature joint to take the heading off')
    hj = sk.index(spec.heading_joint)
    h_axis = _heading_axis(wrot[:, hj], wpos[:, hj])
    yaw = _heading_of(wrot[:, hj], h_axis, motion.frame_time)
    k = joints.index(spec.heading_joint)
    if reference is None or spec.heading_joint not in reference:
        # the branch reference of the heading-free rotation, not the local one
        ref = ref.copy()
        ref[k] = Rotation.from_matrix(_yaw_matrices(yaw[:1]).transpose(0, 2, 1)[0]
                                      @ wrot[0, hj]).as_rotvec()
    return FeatureSpec(sk, tuple(joints), root, rj, axis, ref, canon,
                       pose.translations[0], tuple(translation_joints), heading,
                       h_axis, float(yaw[0]))


def extract_features(motion: Motion, spec: FeatureSpec) -> np.ndarray:
    """Feature matrix of `motion` (float64), columns ``spec.columns``.

    Parameters
    ----------
    motion : Motion
        Must have the spec's skeleton (names and channels).
    spec : FeatureSpec

    Returns
    -------
    ndarray, shape (T, spec.n_dims)
    """
    sk = motion.skeleton
    if sk.names != spec.skeleton.names or sk.channels != spec.skeleton.channels:
        raise UsageError(f"motion {motion.name!r} has another skeleton than the feature spec")
    pose = motion.pose()
    idx = [sk.index(j) for j in spec.joints]
    cols = []
    if idx:
        rots = pose.rotations[:, idx]
        if spec.heading == "remove":
            # the heading joint's world rotation in the heading frame
            _, wrot = forward_kinematics(sk, pose)
            hj = sk.index(spec.heading_joint)
            yaw = _heading_of(wrot[:, hj], spec.heading_joint_axis, motion.frame_time)
            rots = rots.copy()
            rots[:, spec.joints.index(spec.heading_joint)] = \
                _yaw_matrices(yaw).transpose(0, 2, 1) @ wrot[:, hj]
        rv = _canonical_rotvecs(Pose(rots, pose.translations[:, idx]))
        rv = continuous_rotvec(rv, spec.reference)
        cols.append(rv.reshape(motion.n_frames, -1))
    if spec.root != "none":
        wpos, wrot = forward_kinematics(sk, pose)
        r = sk.index(spec.root_joint)
        p = wpos[:, r]
        if spec.root == "position":
            cols.append(p)
        else:
            h = _heading(wrot[:, r], spec.heading_axis)
            side = np.cross(_UP, h)
            vel = np.zeros_like(p)
            if motion.n_frames > 1:
                vel[1:] = np.diff(p, axis=0) / motion.frame_time
                vel[0] = vel[1]
            cols.append(np.stack([p[:, 1], np.sum(vel * h, axis=1),
                                  np.sum(vel * side, axis=1)], axis=1))
    if spec.translation_joints:
        tj = [sk.index(j) for j in spec.translation_joints]
        cols.append(pose.translations[:, tj].reshape(motion.n_frames, -1))
    if not cols:
        return np.empty((motion.n_frames, 0))
    return np.concatenate(cols, axis=1)


def features_to_pose(features: np.ndarray, spec: FeatureSpec, *, frame_time: float,
                     origin=None, heading=None) -> Pose:
    """Local transforms from a feature matrix (inverse of :func:`extract_features`).

    Parameters
    ----------
    features : ndarray, shape (T, spec.n_dims)
    spec : FeatureSpec
    frame_time : float
        Seconds per frame (integrates the root velocity).
    origin : array-like, shape (3,), optional
        World position of the root at frame 0 (``height_velocity`` uses its
        x and z; default 0).  Ignored for the other root modes.
    heading : float or array-like, shape (T,), optional
        With ``spec.heading == "remove"``: the heading (radians about +y,
        as :func:`take_heading` gives) put back on the heading joint, per
        frame or one for all; default ``spec.heading_start`` (the reference
        take's first frame).  Ignored when the spec keeps the heading.

    Returns
    -------
    Pose
        Joints that are not features keep the spec's rest values.
    """
    features = np.asarray(features, dtype=np.float64)
    if features.ndim != 2 or features.shape[1] != spec.n_dims:
        raise UsageError(f"features have shape {features.shape}, the spec has "
                         f"{spec.n_dims} columns")
    sk = spec.skeleton
    n_frames = features.shape[0]
    rv = np.broadcast_to(spec.rest_rotvecs, (n_frames, sk.n_joints, 3)).copy()
    idx = [sk.index(j) for j in spec.joints]
    nj = 3 * len(idx)
    if idx:
        rv[:, idx] = features[:, :nj].reshape(n_frames, len(idx), 3)
    rot = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(n_frames, sk.n_joints, 3, 3)
    trans = np.broadcast_to(spec.rest_translations, (n_frames, sk.n_joints, 3)).copy()
    if spec.heading == "remove":
        yaw = np.asarray(spec.heading_start if heading is None else heading, dtype=np.float64)
        if yaw.ndim == 0:
            yaw = np.full(n_frames, float(yaw))
        if yaw.shape != (n_frames,):
            raise UsageError(f"heading has shape {yaw.shape}, the features {n_frames} frames")
        hj = sk.index(spec.heading_joint)
        world = _yaw_matrices(yaw) @ rot[:, hj]
        p = sk.parents[hj]
        if p >= 0:
            # the heading joint's ancestors are no features: their rest rotations
            _, wrot = forward_kinematics(sk, Pose(rot, trans))
            world = wrot[:, p].transpose(0, 2, 1) @ world
        rot[:, hj] = world
    n_root = len(_ROOT_AXES[spec.root])
    if spec.translation_joints:
        tj = [sk.index(j) for j in spec.translation_joints]
        trans[:, tj] = features[:, nj + n_root:].reshape(n_frames, len(tj), 3)
    if spec.root == "none":
        return Pose(rot, trans)
    r = sk.index(spec.root_joint)
    root_feat = features[:, nj:nj + 3]
    # World transform of the root's parent (depends only on its ancestors).
    _, wrot = forward_kinematics(sk, Pose(rot, trans))
    if spec.root == "position":
        target = root_feat
    else:
        h = _heading(wrot[:, r], spec.heading_axis)
        side = np.cross(_UP, h)
        vel = root_feat[:, 1:2] * h + root_feat[:, 2:3] * side
        o = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64).reshape(3)
        target = np.empty((n_frames, 3))
        target[0] = o
        if n_frames > 1:
            target[1:] = o + np.cumsum(vel[1:] * frame_time, axis=0)
        target[:, 1] = root_feat[:, 0]
    p = sk.parents[r]
    if p < 0:
        trans[:, r] = target
    else:
        wpos, wrot = forward_kinematics(sk, Pose(rot, trans))   # the root's parent
        trans[:, r] = np.einsum("tba,tb->ta", wrot[:, p], target - wpos[:, p])
    return Pose(rot, trans)


def features_to_motion(features: np.ndarray, spec: FeatureSpec, *, frame_time: float,
                       origin=None, name: str = "", heading=None) -> Motion:
    """A BVH motion of the spec's skeleton from a feature matrix.

    See :func:`features_to_pose` (`origin`, `heading`); the result can be
    written with :func:`gaitkit.mocap.bvh.write_bvh`.
    """
    pose = features_to_pose(features, spec, frame_time=frame_time, origin=origin,
                            heading=heading)
    return Motion.from_pose(spec.skeleton, pose, frame_time, name)


def resample(motion: Motion, fps: float) -> Motion:
    """Resample a motion to `fps` frames per second.

    Rotations are interpolated by slerp (per joint, along the shortest arc),
    translations linearly; output frame k is at time ``k / fps`` and the
    output ends at the last input frame's time (rounded down to a frame).

    Parameters
    ----------
    motion : Motion
    fps : float
        Target frame rate (frames per second).

    Returns
    -------
    Motion
        ``frame_time = 1 / fps``.
    """
    if not (fps > 0 and math.isfinite(fps)):
        raise UsageError(f"target frame rate must be a positive number, got {fps!r}")
    n_in = motion.n_frames
    if n_in == 0:
        return Motion(motion.skeleton, 1.0 / fps, motion.values, motion.name)
    duration = (n_in - 1) * motion.frame_time
    n_out = int(math.floor(duration * fps + 1e-6)) + 1
    pos = np.arange(n_out) / fps / motion.frame_time        # fractional input frame
    i0 = np.clip(np.floor(pos + 1e-9).astype(np.int64), 0, n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    w = np.clip(pos - i0, 0.0, 1.0)
    w[i0 == i1] = 0.0
    w[np.abs(w) < 1e-9] = 0.0
    if np.all(w == 0.0):
        # e.g. 120 -> 30 fps: every output frame is an input frame.
        return Motion(motion.skeleton, 1.0 / fps, motion.values[i0], motion.name)
    pose = motion.pose()
    n_joints = motion.skeleton.n_joints
    r0 = Rotation.from_matrix(pose.rotations[i0].reshape(-1, 3, 3))
    r1 = Rotation.from_matrix(pose.rotations[i1].reshape(-1, 3, 3))
    step = (r0.inv() * r1).as_rotvec()
    wj = np.repeat(w, n_joints)[:, None]
    rot = (r0 * Rotation.from_rotvec(step * wj)).as_matrix().reshape(n_out, n_joints, 3, 3)
    exact = w == 0.0
    rot[exact] = pose.rotations[i0[exact]]
    trans = (pose.translations[i0] * (1.0 - w)[:, None, None]
             + pose.translations[i1] * w[:, None, None])
    return Motion.from_pose(motion.skeleton, Pose(rot, trans), 1.0 / fps, motion.name)
