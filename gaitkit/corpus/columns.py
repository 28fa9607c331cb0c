"""The names of a corpus' feature columns, parsed in one place.

A static feature column is named ``"<joint>.<axis>"``, as
:attr:`gaitkit.mocap.features.FeatureSpec.columns` makes it:

========================  ==============  =====================================
axis                      kind            value
========================  ==============  =====================================
``rx`` ``ry`` ``rz``      ``rotation``    rotation vector (exponential map), rad
``px`` ``py`` ``pz``      ``position``    root world position, skeleton unit
``height``                ``height``      root world height, skeleton unit
``vfwd`` ``vside``        ``velocity``    root velocity along / across the
                                          heading, skeleton unit per second
``tx`` ``ty`` ``tz``      ``translation`` a joint's local translation, unit
========================  ==============  =====================================

The dynamic columns of a corpus add the block's kind: ``"LeftLeg.rx.delta"``,
``".accel"`` (``".win3"`` ... for more HTS windows); see
:attr:`gaitkit.corpus.Manifest.dimensions`.
"""
from __future__ import annotations

from dataclasses import dataclass

from gaitkit.errors import UsageError

__all__ = ["Column", "parse_column", "split_column", "column_unit", "rotation_joints",
           "ROTATION_AXES", "POSITION_AXES", "HEIGHT_VELOCITY_AXES", "TRANSLATION_AXES",
           "ROOT_MODE_AXES"]

ROTATION_AXES = ("rx", "ry", "rz")
POSITION_AXES = ("px", "py", "pz")
HEIGHT_VELOCITY_AXES = ("height", "vfwd", "vside")
TRANSLATION_AXES = ("tx", "ty", "tz")
#: The root columns of each root feature mode of a feature spec.
ROOT_MODE_AXES = {"none": (), "position": POSITION_AXES,
                  "height_velocity": HEIGHT_VELOCITY_AXES}

_KIND = {**{a: "rotation" for a in ROTATION_AXES}, **{a: "position" for a in POSITION_AXES},
         "height": "height", "vfwd": "velocity", "vside": "velocity",
         **{a: "translation" for a in TRANSLATION_AXES}}
_UNIT = {"rotation": "rad", "position": "unit", "height": "unit", "velocity": "unit/s",
         "translation": "unit"}


@dataclass(frozen=True)
class Column:
    """One static feature column.

    Attributes
    ----------
    name : str
        ``"<joint>.<axis>"``.
    joint : str
    axis : str
        One of the axes of the module table.
    kind : {"rotation", "position", "height", "velocity", "translation"}
    """

    name: str
    joint: str
    axis: str
    kind: str

    @property
    def unit(self) -> str:
        """``"rad"``, ``"unit"`` (the skeleton's) or ``"unit/s"``."""
        return _UNIT[self.kind]

    @property
    def root_mode(self) -> str | None:
        """The feature spec's root mode this column belongs to
        (``"position"`` or ``"height_velocity"``), None for other columns."""
        if self.kind == "position":
            return "position"
        if self.kind in ("height", "velocity"):
            return "height_velocity"
        return None


def split_column(name) -> tuple:
    """``"Joint.axis"`` -> ``("Joint", "axis")``; a name without a dot gives
    ``(name, "")``.  Any axis is accepted (for labels of plots)."""
    joint, dot, axis = str(name).rpartition(".")
    if not dot:
        return str(name), ""
    return joint, axis


def parse_column(name, what: str = "feature column") -> Column:
    """Parse a static feature column name.

    Parameters
    ----------
    name : str
    what : str
        What the name is, for the message (``"input dimension"``).

    Raises
    ------
    UsageError
        A name that is not ``"<joint>.<axis>"`` with an axis of the module
        table.
    """
    joint, axis = split_column(name)
    if not axis or not joint:
        raise UsageError(f"{what} {name!r} is not '<joint>.<axis>'")
    kind = _KIND.get(axis)
    if kind is None:
        raise UsageError(f"{what} {name!r}: unknown axis {axis!r} "
                         f"(known: {', '.join(_KIND)})")
    return Column(str(name), joint, axis, kind)


def column_unit(name) -> str:
    """The unit of a column (``"rad"``, ``"unit"``, ``"unit/s"``); ``"unit"``
    for a name whose axis is unknown."""
    kind = _KIND.get(split_column(name)[1])
    return _UNIT[kind] if kind else "unit"


def rotation_joints(names) -> list:
    """The joints with all three rotation columns among `names`.

    Parameters
    ----------
    names : sequence of str
        Column names (any axes; other columns are skipped).

    Returns
    -------
    list of (str, (int, int, int))
        Each joint (in the order of its first rotation column) and the
        positions of its ``rx``, ``ry``, ``rz`` columns in `names`.
    """
    where: dict = {}
    for k, n in enumerate(names):
        joint, axis = split_column(n)
        if axis in ROTATION_AXES:
            where.setdefault(joint, {}).setdefault(axis, k)
    return [(j, tuple(ax[a] for a in ROTATION_AXES)) for j, ax in where.items()
            if len(ax) == 3]
