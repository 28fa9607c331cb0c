"""gaitkit.corpus.columns: the one parser of feature column names."""
import pytest

from gaitkit.corpus import column_unit, parse_column, rotation_joints, split_column
from gaitkit.errors import UsageError
from gaitkit.mocap.features import make_spec
from gaitkit.mocap.synthetic import walk


@pytest.mark.parametrize("name, joint, axis, kind, unit, root_mode", [
    ("LeftLeg.rx", "LeftLeg", "rx", "rotation", "rad", None),
    ("Hips.pz", "Hips", "pz", "position", "unit", "position"),
    ("Hips.height", "Hips", "height", "height", "unit", "height_velocity"),
    ("Hips.vside", "Hips", "vside", "velocity", "unit/s", "height_velocity"),
    ("Hand.ty", "Hand", "ty", "translation", "unit", None),
    ("mixamorig:Hips.ry", "mixamorig:Hips", "ry", "rotation", "rad", None),
])
def test_every_axis(name, joint, axis, kind, unit, root_mode):
    c = parse_column(name)
    assert (c.name, c.joint, c.axis, c.kind, c.unit, c.root_mode) == (
        name, joint, axis, kind, unit, root_mode)
    assert column_unit(name) == unit


@pytest.mark.parametrize("name, message", [
    ("Hips", r"feature column 'Hips' is not '<joint>\.<axis>'"),
    (".rx", r"feature column '\.rx' is not '<joint>\.<axis>'"),
    ("Spine.q", r"feature column 'Spine\.q': unknown axis 'q' \(known: rx, ry, rz"),
])
def test_bad_names(name, message):
    with pytest.raises(UsageError, match=message):
        parse_column(name)
    with pytest.raises(UsageError, match=r"^input dimension"):
        parse_column(name, "input dimension")


def test_lenient_split_for_labels():
    assert split_column("Spine.r0") == ("Spine", "r0") and column_unit("Spine.r0") == "unit"
    assert split_column("Hips") == ("Hips", "")


def test_rotation_joints_need_all_three_axes():
    names = ["A.rx", "A.ry", "B.rx", "A.rz", "Hips.height", "B.ry", "B.rz", "C.rz"]
    assert rotation_joints(names) == [("A", (0, 1, 3)), ("B", (2, 5, 6))]


@pytest.mark.parametrize("root", ["none", "position", "height_velocity"])
def test_every_column_a_feature_spec_makes_parses(root):
    motion = walk("normal", seconds=2.0)
    spec = make_spec(motion, root=root)
    cols = [parse_column(c) for c in spec.columns]
    assert [c.joint for c in cols] == spec.dim_joints
    assert {c.root_mode for c in cols} - {None} == ({root} if root != "none" else set())
    assert [j for j, _ in rotation_joints(spec.columns)] == list(spec.joints)
