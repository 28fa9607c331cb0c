"""Joint roles from names, groups and dimension masks."""
import numpy as np
import pytest

from gaitkit.errors import UsageError
from gaitkit.mocap.joints import (PRESETS, dimension_mask, find_joint, joint_groups,
                                  joint_roles)

BANDAI = ["joint_Root", "Hips", "Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L",
          "LowerArm_L", "Hand_L", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L"]
MIXAMO = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "LeftShoulder", "LeftArm",
          "LeftForeArm", "LeftHand", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"]
CMU = ["root", "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head",
       "lclavicle", "lhumerus", "lradius", "lwrist", "rhipjoint", "rfemur", "rtibia", "rfoot",
       "rtoes"]
BIPED = ["Bip01", "Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine1", "Bip01 Neck", "Bip01 Head",
         "Bip01 L Clavicle", "Bip01 L UpperArm", "Bip01 L Forearm", "Bip01 L Hand",
         "Bip01 R Thigh", "Bip01 R Calf", "Bip01 R Foot", "Bip01 R Toe0"]


@pytest.mark.parametrize("names,preset", [(BANDAI, "bandai"), (MIXAMO, "mixamo"), (CMU, "cmu"),
                                         (BIPED, "biped")])
def test_auto_picks_the_preset_that_knows_the_names(names, preset):
    assert joint_roles(names) == joint_roles(names, preset)
    assert all(r is not None for r in joint_roles(names).values())


def test_roles_of_the_three_namings_agree():
    assert joint_roles(BANDAI)["UpperLeg_L"] == "upper_leg_l"
    assert joint_roles(MIXAMO)["RightUpLeg"] == "upper_leg_r"
    assert joint_roles(MIXAMO)["RightLeg"] == "lower_leg_r"
    assert joint_roles(CMU)["rfemur"] == "upper_leg_r"
    assert joint_roles(CMU)["lhumerus"] == "upper_arm_l"
    assert joint_roles(CMU)["rhipjoint"] == "hip_joint_r"
    assert joint_roles(BIPED)["Bip01 R Thigh"] == "upper_leg_r"
    assert joint_roles(BIPED)["Bip01 L Forearm"] == "lower_arm_l"
    assert joint_roles(BIPED)["Bip01"] == "pelvis"


def test_biped_preset_knows_both_prefixes():
    newer = [n.replace("Bip01", "Bip001") for n in BIPED]
    assert joint_roles(newer, "biped") == {n.replace("Bip01", "Bip001"): r
                                           for n, r in joint_roles(BIPED, "biped").items()}


@pytest.mark.parametrize("name,role", [
    ("mixamorig:LeftUpLeg", "upper_leg_l"), ("Bip01 L Thigh", "upper_leg_l"),
    ("Bip01 R Calf", "lower_leg_r"), ("thigh.L", "upper_leg_l"), ("shin.R", "lower_leg_r"),
    ("L_Hip", "upper_leg_l"), ("r_knee", "lower_leg_r"), ("left_ankle", "foot_l"),
    ("RThigh", "upper_leg_r"), ("upperarm_l", "upper_arm_l"), ("lowerarm_r", "lower_arm_r"),
    ("calf_l", "lower_leg_l"), ("ball_r", "toes_r"), ("pelvis", "pelvis"),
    ("clavicle_l", "shoulder_l"), ("spine_03", "chest"), ("neck_01", "neck"),
    ("Head", "head"), ("HeadTop_End", "head"), ("Armature", "root"), ("Tail", None),
])
def test_patterns_recognise_other_namings(name, role):
    assert joint_roles([name], "patterns")[name] == role


def test_default_groups_put_upper_body_in_and_legs_out():
    g = joint_groups(BANDAI)
    assert g.input == ("Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L",
                       "LowerArm_L", "Hand_L")
    assert g.output == ("Hips", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L")
    assert g.other == ("joint_Root",)


def test_explicit_groups_and_roles():
    g = joint_groups(BANDAI, input_joints=["Head", "Hand_L"])
    assert g.input == ("Head", "Hand_L") and "Spine" in g.output and g.other == ()
    g = joint_groups(BANDAI, input_joints=["Head"], output_joints=["Foot_L"])
    assert g.input == ("Head",) and g.output == ("Foot_L",) and len(g.other) == 12
    roles = joint_roles(["a", "b"], roles={"a": "upper_leg_l"})
    assert roles == {"a": "upper_leg_l", "b": None}
    with pytest.raises(UsageError, match="input joint 'Knee' is not in the skeleton"):
        joint_groups(BANDAI, input_joints=["Knee"])
    with pytest.raises(UsageError, match="joints both input and output: Head"):
        joint_groups(BANDAI, input_joints=["Head"], output_joints=["Head"])
    with pytest.raises(UsageError, match="unknown joint role 'tail'"):
        joint_roles(["a"], roles={"a": "tail"})
    with pytest.raises(UsageError, match="unknown joint naming preset 'maya'"):
        joint_roles(BANDAI, "maya")
    with pytest.raises(UsageError, match="no joint recognised as 'upper_leg_r'"):
        find_joint(BANDAI, "upper_leg_r")
    # the message says the two ways of naming it: the command line and the recipe
    with pytest.raises(UsageError, match=r"give its role: --role JOINT=upper_leg_r \(gaitkit "
                                         r"prepare\) or roles = \{ JOINT = \"upper_leg_r\" \} "
                                         r"under \[corpus\]"):
        find_joint(["Becken", "Bein_L"], "upper_leg_r")


def test_dimension_mask_by_joint():
    g = joint_groups(BANDAI)
    dims = ["Spine", "Spine", "UpperLeg_L", "joint_Root"]
    m = dimension_mask(dims, g)
    np.testing.assert_array_equal(m["input"], [True, True, False, False])
    np.testing.assert_array_equal(m["output"], [False, False, True, False])


def test_presets_cover_both_sides():
    for preset in PRESETS.values():
        roles = set(preset.values())
        for side_role in ("upper_leg", "lower_leg", "foot"):
            assert {f"{side_role}_l", f"{side_role}_r"} <= roles
