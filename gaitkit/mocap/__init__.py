"""Motion capture front end: BVH in and out, features, joint groups, step labels.

Modules
-------
bvh
    Read any BVH file (:func:`read_bvh`), write one (:func:`write_bvh`).
skeleton
    The hierarchy as arrays and vectorised forward kinematics.
features
    Joint rotations as continuous exponential maps, root translation
    features, resampling, and features back to BVH.
joints
    Joint roles from names (presets for common skeletons), input/output
    groups and per-dimension masks.
steps
    Alternating left/right step labels from the thigh crossings, and a
    check of the labels.
synthetic
    A procedural stylistic walker (the built-in corpus).
capture
    A take as another capture set-up records it: another length unit or
    bone lengths, Euler order, joint names, tempo.
"""
from gaitkit.mocap.bvh import Motion, format_bvh, parse_bvh, read_bvh, write_bvh
from gaitkit.mocap.skeleton import Pose, Skeleton, forward_kinematics

__all__ = ["Motion", "Pose", "Skeleton", "forward_kinematics", "format_bvh", "parse_bvh",
           "read_bvh", "write_bvh"]
