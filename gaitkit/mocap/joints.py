"""Joint roles, groups and per-dimension masks, by joint name.

Every joint gets a *role* (``upper_leg_l``, ``spine``, ``hand_r``, ...) from
its name, and every role belongs to a *group*:

* ``input``: what the performer shows (head, neck, spine/chest, shoulders
  and arms);
* ``output``: what is reconstructed (the pelvis/hips and the legs);
* ``other``: the rest (a constant reference root, unknown names).

Names are recognised by presets for the common skeletons (Bandai-Namco
``UpperLeg_L``, Mixamo/Blender/CMU-BVH ``LeftUpLeg``, CMU ASF ``lfemur``,
Blender rigify ``thigh.L``, SMPL ``L_Hip``, 3ds Max Biped ``Bip01 L Thigh``)
and, failing those, by patterns on the name.  Anything else is given
explicitly (``roles=`` or ``input_joints=``/``output_joints=``).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import UsageError

__all__ = [
    "ROLES",
    "GROUP_OF_ROLE",
    "PRESETS",
    "JointGroups",
    "joint_roles",
    "find_joint",
    "joint_groups",
    "dimension_mask",
]

_SIDED = ("shoulder", "upper_arm", "lower_arm", "hand", "hip_joint",
          "upper_leg", "lower_leg", "foot", "toes")
ROLES = (("root", "pelvis", "spine", "chest", "neck", "head")
         + tuple(f"{r}_{s}" for r in _SIDED for s in "lr"))

GROUP_OF_ROLE = {
    "root": "other",
    "pelvis": "output",
    "spine": "input", "chest": "input", "neck": "input", "head": "input",
}
for _r in _SIDED:
    for _s in "lr":
        GROUP_OF_ROLE[f"{_r}_{_s}"] = ("input" if _r in ("shoulder", "upper_arm",
                                                       "lower_arm", "hand")
                                      else "output")


def _table(base: dict, left: str, right: str) -> dict:
    """Expand ``{"UpperLeg{s}": "upper_leg"}`` with the two side spellings."""
    out = {}
    for pattern, role in base.items():
        if "{s}" in pattern:
            out[pattern.format(s=left)] = f"{role}_l"
            out[pattern.format(s=right)] = f"{role}_r"
        else:
            out[pattern] = role
    return out


#: preset name -> {joint name: role}
PRESETS = {
    "bandai": _table({"joint_Root": "root", "Hips": "pelvis", "Spine": "spine",
                      "Chest": "chest", "Neck": "neck", "Head": "head",
                      "Shoulder{s}": "shoulder", "UpperArm{s}": "upper_arm",
                      "LowerArm{s}": "lower_arm", "Hand{s}": "hand",
                      "UpperLeg{s}": "upper_leg", "LowerLeg{s}": "lower_leg",
                      "Foot{s}": "foot", "Toes{s}": "toes"}, "_L", "_R"),
    # Mixamo, Blender's BVH exports of them, and the CMU BVH conversions.
    "mixamo": _table({"Hips": "pelvis", "LowerBack": "spine", "Spine": "spine",
                      "Spine1": "chest", "Spine2": "chest", "Neck": "neck",
                      "Neck1": "neck", "Head": "head",
                      "{s}Shoulder": "shoulder", "{s}Arm": "upper_arm",
                      "{s}ForeArm": "lower_arm", "{s}Hand": "hand",
                      "{s}HipJoint": "hip_joint", "{s}UpLeg": "upper_leg",
                      "{s}Leg": "lower_leg", "{s}Foot": "foot",
                      "{s}ToeBase": "toes"}, "Left", "Right"),
    # CMU's ASF skeleton names (and BVH files that keep them).
    "cmu": _table({"root": "pelvis", "hip": "pelvis", "lowerback": "spine",
                   "upperback": "spine", "thorax": "chest", "lowerneck": "neck",
                   "upperneck": "neck", "head": "head",
                   "{s}clavicle": "shoulder", "{s}humerus": "upper_arm",
                   "{s}radius": "lower_arm", "{s}wrist": "hand", "{s}hand": "hand",
                   "{s}fingers": "hand", "{s}thumb": "hand",
                   "{s}hipjoint": "hip_joint", "{s}femur": "upper_leg",
                   "{s}tibia": "lower_leg", "{s}foot": "foot", "{s}toes": "toes"},
                  "l", "r"),
    "rigify": _table({"root": "root", "hips": "pelvis", "spine": "spine",
                      "spine.001": "spine", "spine.002": "chest", "spine.003": "chest",
                      "chest": "chest", "neck": "neck", "head": "head",
                      "shoulder{s}": "shoulder", "upper_arm{s}": "upper_arm",
                      "forearm{s}": "lower_arm", "hand{s}": "hand",
                      "thigh{s}": "upper_leg", "shin{s}": "lower_leg",
                      "foot{s}": "foot", "toe{s}": "toes"}, ".L", ".R"),
    # 3ds Max Character Studio's Biped: "Bip01" (older Max) or "Bip001"
    # (Max 2009 and later) before every name; the side sits between spaces.
    "biped": {name: role
              for prefix in ("Bip01", "Bip001")
              for name, role in _table({
                  prefix: "pelvis", f"{prefix} Pelvis": "pelvis",
                  f"{prefix} Spine": "spine", f"{prefix} Spine1": "spine",
                  f"{prefix} Spine2": "chest", f"{prefix} Spine3": "chest",
                  f"{prefix} Neck": "neck", f"{prefix} Neck1": "neck",
                  f"{prefix} Head": "head",
                  f"{prefix}{{s}}Clavicle": "shoulder", f"{prefix}{{s}}UpperArm": "upper_arm",
                  f"{prefix}{{s}}Forearm": "lower_arm", f"{prefix}{{s}}Hand": "hand",
                  f"{prefix}{{s}}Thigh": "upper_leg", f"{prefix}{{s}}Calf": "lower_leg",
                  f"{prefix}{{s}}Foot": "foot", f"{prefix}{{s}}Toe0": "toes"},
                  " L ", " R ").items()},
    "smpl": _table({"Pelvis": "pelvis", "Spine1": "spine", "Spine2": "spine",
                    "Spine3": "chest", "Neck": "neck", "Head": "head",
                    "{s}Collar": "shoulder", "{s}Shoulder": "upper_arm",
                    "{s}Elbow": "lower_arm", "{s}Wrist": "hand", "{s}Hand": "hand",
                    "{s}Hip": "upper_leg", "{s}Knee": "lower_leg",
                    "{s}Ankle": "foot", "{s}Foot": "toes"}, "L_", "R_"),
}

# Patterns for names no preset knows: (regex on the side-free, lower-case,
# alphanumeric-only base name, role without side or None for unsided).
_SIDED_PATTERNS = [
    (r"(clavicle|collar|shoulder)", "shoulder"),
    (r"(lowerarm|forearm|radius|elbow)", "lower_arm"),
    (r"(upperarm|uparm|humerus|arm)$", "upper_arm"),
    (r"(hand|wrist|finger|thumb|index|middle|ring|pinky)", "hand"),
    (r"hipjoint", "hip_joint"),
    (r"(upperleg|upleg|thigh|femur|hip)", "upper_leg"),
    (r"(lowerleg|leg|shin|calf|tibia|knee)", "lower_leg"),
    (r"(toe|ball)", "toes"),
    (r"(foot|ankle|heel)", "foot"),
]
_UNSIDED_PATTERNS = [
    (r"^(jointroot|root|reference|world|armature)$", "root"),
    (r"^(hips?|pelvis)$", "pelvis"),
    (r"(chest|thorax|upperback|spine[2-9]|spine0*0[2-9])", "chest"),
    (r"(spine|lowerback|back|abdomen|waist|torso)", "spine"),
    (r"neck", "neck"),
    (r"head", "head"),
]


def _strip_namespace(name: str) -> str:
    return re.split(r"[:|]", name)[-1]


def _side_and_base(name: str):
    """('l'|'r'|None, alphanumeric lower-case base) of a joint name."""
    n = _strip_namespace(name).strip()
    low = n.lower()
    for side, word in (("l", "left"), ("r", "right")):
        if low.startswith(word):
            return side, re.sub(r"[^a-z0-9]", "", low[len(word):])
        if low.endswith(word):
            return side, re.sub(r"[^a-z0-9]", "", low[:-len(word)])
    m = re.search(r"(^|[_.\- ])([lr])([_.\- ]|$)", low)
    if m:
        base = low[:m.start()] + " " + low[m.end():]
        return m.group(2), re.sub(r"[^a-z0-9]", "", base)
    # camel-case single letter: "LHipJoint", "RThigh"
    m = re.match(r"^([LR])(?=[A-Z])", n)
    if m:
        return m.group(1).lower(), re.sub(r"[^a-z0-9]", "", low[1:])
    # CMU ASF: "lfemur"
    m = re.match(r"^([lr])(femur|tibia|foot|toes|humerus|radius|wrist|hand|clavicle|"
                 r"hipjoint|thumb|fingers)$", low)
    if m:
        return m.group(1), m.group(2)
    return None, re.sub(r"[^a-z0-9]", "", low)


def _pattern_role(name: str):
    side, base = _side_and_base(name)
    if side is not None:
        for pattern, role in _SIDED_PATTERNS:
            if re.search(pattern, base):
                return f"{role}_{side}"
        return None
    for pattern, role in _UNSIDED_PATTERNS:
        if re.search(pattern, base):
            return role
    return None


def joint_roles(names, preset: str = "auto", roles: dict | None = None) -> dict:
    """The role of every joint.

    Parameters
    ----------
    names : sequence of str
        Joint names.
    preset : str
        ``"auto"`` (the preset that knows most names, then patterns for the
        rest), a key of :data:`PRESETS`, or ``"patterns"`` (patterns only).
    roles : dict, optional
        Explicit ``{joint name: role or None}``, applied last.

    Returns
    -------
    dict
        ``{name: role}``; role is None for a joint nobody recognised.
    """
    names = list(names)
    if preset not in PRESETS and preset not in ("auto", "patterns"):
        raise UsageError(f"unknown joint naming preset {preset!r} "
                         f"(choose auto, patterns or {', '.join(PRESETS)})")
    out = {}
    if preset == "auto":
        best = max(PRESETS, key=lambda p: sum(n in PRESETS[p] for n in names))
        table = PRESETS[best] if any(n in PRESETS[best] for n in names) else {}
    elif preset == "patterns":
        table = {}
    else:
        table = PRESETS[preset]
    for n in names:
        role = table.get(n)
        if role is None and preset in ("auto", "patterns"):
            role = _pattern_role(n)
        out[n] = role
    for n, role in (roles or {}).items():
        if n not in out:
            raise UsageError(f"joint {n!r} in the explicit roles is not in the skeleton")
        if role is not None and role not in ROLES:
            raise UsageError(f"unknown joint role {role!r} for {n!r} "
                             f"(roles: {', '.join(ROLES)})")
        out[n] = role
    return out


def find_joint(names, role: str, preset: str = "auto", roles: dict | None = None) -> str:
    """The first joint (file order) with `role`.

    Raises
    ------
    UsageError
        No joint has that role (say which with an explicit ``roles=``).
    """
    table = joint_roles(names, preset, roles)
    for n in names:
        if table[n] == role:
            return n
    raise UsageError(f"no joint recognised as {role!r} among {', '.join(names)}; "
                     f"give its role: --role JOINT={role} (gaitkit prepare) or "
                     f"roles = {{ JOINT = \"{role}\" }} under [corpus] in the recipe")


@dataclass(frozen=True)
class JointGroups:
    """Joints split into the input, output and other groups (file order)."""

    input: tuple
    output: tuple
    other: tuple

    def group_of(self, name: str) -> str:
        for g in ("input", "output", "other"):
            if name in getattr(self, g):
                return g
        raise UsageError(f"joint {name!r} is in no group")


def joint_groups(names, preset: str = "auto", roles: dict | None = None,
                 input_joints=None, output_joints=None) -> JointGroups:
    """Split joints into input / output / other.

    Parameters
    ----------
    names : sequence of str
    preset, roles
        As for :func:`joint_roles`.
    input_joints, output_joints : sequence of str, optional
        Explicit groups, replacing the roles: with only `input_joints`
        every other joint is output (and the other way round); with both,
        the joints in neither are "other".

    Returns
    -------
    JointGroups
    """
    names = list(names)
    for lst, what in ((input_joints, "input"), (output_joints, "output")):
        for n in lst or ():
            if n not in names:
                raise UsageError(f"{what} joint {n!r} is not in the skeleton "
                                 f"(joints: {', '.join(names)})")
    if input_joints and output_joints and set(input_joints) & set(output_joints):
        both = sorted(set(input_joints) & set(output_joints))
        raise UsageError(f"joints both input and output: {', '.join(both)}")
    if input_joints is None and output_joints is None:
        table = joint_roles(names, preset, roles)
        group = {n: (GROUP_OF_ROLE[table[n]] if table[n] else "other") for n in names}
    elif output_joints is None:
        group = {n: "input" if n in input_joints else "output" for n in names}
    elif input_joints is None:
        group = {n: "output" if n in output_joints else "input" for n in names}
    else:
        group = {n: "input" if n in input_joints else
                 "output" if n in output_joints else "other" for n in names}
    return JointGroups(tuple(n for n in names if group[n] == "input"),
                       tuple(n for n in names if group[n] == "output"),
                       tuple(n for n in names if group[n] == "other"))


def dimension_mask(dim_joints, groups: JointGroups) -> dict:
    """Boolean input/output masks over dimensions.

    Parameters
    ----------
    dim_joints : sequence of str, length n
        The joint each dimension belongs to.
    groups : JointGroups

    Returns
    -------
    dict
        ``{"input": ndarray bool (n,), "output": ndarray bool (n,)}``.
    """
    dim_joints = list(dim_joints)
    return {"input": np.array([j in groups.input for j in dim_joints], dtype=bool),
            "output": np.array([j in groups.output for j in dim_joints], dtype=bool)}
