"""Another performer's capture set-up through prepare (and train): a joint
that never moves, a Z-up file, joint names no preset knows given as roles in
the recipe, a frame rate other than 30 fps, one training take."""
import dataclasses
import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.corpus import Manifest
from gaitkit.errors import GaitkitWarning, HTKFormatError, UsageError
from gaitkit.mocap import capture as C
from gaitkit.mocap import features as F
from gaitkit.mocap.bvh import Motion, write_bvh
from gaitkit.mocap.skeleton import Pose
from gaitkit.mocap.synthetic import walk
from gaitkit.recipe.config import load_config
from gaitkit.recipe.demo import prepare_config
from gaitkit.recipe.prepare import PrepareConfig, prepare_corpus
from gaitkit.realtime.reconstructor import load_model_dir
from gaitkit.recipe.train import ONE_TAKE_SHRINKAGE, train_models

JOINTS = ("Spine", "Neck", "LeftArm", "RightArm", "LeftUpLeg", "LeftLeg", "RightUpLeg",
          "RightLeg")


def _takes(tmp_path, transform=None, styles=("normal", "proud"), takes=2, seconds=4.0,
           fps=30.0, sub="takes"):
    """Walker takes ``walk_<style>_<k>`` written as BVH files into tmp_path/sub."""
    folder = tmp_path / sub
    folder.mkdir(exist_ok=True)
    for style in styles:
        for k in range(1, takes + 1):
            m = walk(style, seconds=seconds, seed=k, take=k, name=f"walk_{style}_{k:03d}")
            if fps != 30.0:
                m = F.resample(m, fps)          # the same walk captured at `fps`
            write_bvh(folder / f"{m.name}.bvh", transform(m) if transform else m)
    return folder


def _frozen(joint):
    """A transform that holds `joint` at its rest pose (no rotation) in every
    frame, as the CMU conversions hold the clavicles."""
    def freeze(m):
        pose = m.pose()
        rot = pose.rotations.copy()
        rot[:, m.skeleton.index(joint)] = np.eye(3)
        return Motion.from_pose(m.skeleton, Pose(rot, pose.translations), m.frame_time, m.name)
    return freeze


def test_a_joint_that_never_moves_is_named_before_training(tmp_path):
    # CMU's clavicles in the BVH conversions: HCompV cannot model a constant
    # dimension; prepare names the joint and the setting to change
    folder = _takes(tmp_path, _frozen("LeftShoulder"))
    with pytest.raises(UsageError, match=r"feature joint\(s\) LeftShoulder do not move in any "
                                         r"training take \(3 constant column\(s\): "
                                         r"LeftShoulder.rx.*\[corpus\] joints or --joints"):
        prepare_corpus([folder], tmp_path / "corpus",
                       PrepareConfig(joints=JOINTS + ("LeftShoulder",), test_pattern="*_002"))
    # left out, the same takes prepare
    m = prepare_corpus([folder], tmp_path / "corpus2",
                       PrepareConfig(joints=JOINTS, test_pattern="*_002"))
    assert m.joints == JOINTS


def test_a_joint_still_only_in_the_test_takes_is_no_error(tmp_path):
    folder = _takes(tmp_path)
    write_bvh(folder / "walk_normal_002.bvh",
              _frozen("LeftShoulder")(walk("normal", seconds=4.0, seed=2, take=2,
                                           name="walk_normal_002")))
    m = prepare_corpus([folder], tmp_path / "corpus",
                       PrepareConfig(joints=JOINTS + ("LeftShoulder",), test_pattern="*_002"))
    assert "LeftShoulder" in m.joints


def _z_up(m):
    pose = m.pose()
    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    rot, trans = pose.rotations.copy(), pose.translations.copy()
    rot[:, 0] = turn @ rot[:, 0]
    trans[:, 0] = trans[:, 0] @ turn.T
    return Motion.from_pose(m.skeleton, Pose(rot, trans), m.frame_time, m.name)


def test_a_z_up_file_is_named_in_a_warning(tmp_path):
    folder = _takes(tmp_path, _z_up, styles=("normal",), takes=1)
    with pytest.warns(GaitkitWarning, match=r"walk_normal_001\.bvh: take walk_normal_001: the "
                                            r"thighs \(LeftUpLeg -> LeftLeg\) point along -Z, "
                                            r"not down the Y axis .*re-export the take Y-up; its "
                                            r"root features and step check"):
        m = prepare_corpus([folder], tmp_path / "corpus", PrepareConfig())
    assert len(m.takes) == 1
    # a Y-up take: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", GaitkitWarning)
        prepare_corpus([_takes(tmp_path, styles=("normal",), takes=1, sub="y")],
                       tmp_path / "corpus_y", PrepareConfig())


RENAME = {"Hips": "Becken", "Spine": "Ruecken", "Neck": "Hals", "LeftArm": "Oberarm_li",
          "RightArm": "Oberarm_re", "LeftUpLeg": "Oberschenkel_li", "LeftLeg": "Knie_li",
          "LeftFoot": "Knoechel_li", "RightUpLeg": "Oberschenkel_re", "RightLeg": "Knie_re",
          "RightFoot": "Knoechel_re"}
ROLES = {"Becken": "pelvis", "Ruecken": "spine", "Hals": "neck", "Oberarm_li": "upper_arm_l",
         "Oberarm_re": "upper_arm_r", "Oberschenkel_li": "upper_leg_l",
         "Oberschenkel_re": "upper_leg_r", "Knie_li": "lower_leg_l", "Knie_re": "lower_leg_r",
         "Knoechel_li": "foot_l", "Knoechel_re": "foot_r"}


def _recipe_text(joints, roles):
    table = ", ".join(f'{k} = "{v}"' for k, v in roles.items())
    return ("[corpus]\njoint_preset = \"patterns\"\ntest_pattern = \"*_002\"\njoints = ["
            + ", ".join(f'"{j}"' for j in joints) + "]\nroles = { " + table + " }\n")


def test_roles_in_the_recipe_name_a_skeleton_no_preset_knows(tmp_path):
    # the same takes with the joints renamed: with the roles in the recipe
    # the corpus has the original's steps, groups and features
    original = _takes(tmp_path, sub="a")
    renamed = _takes(tmp_path, lambda m: C.rename_joints(m, RENAME), sub="b")
    recipe = tmp_path / "recipe.toml"
    recipe.write_text(_recipe_text([RENAME[j] for j in JOINTS], ROLES))
    config = load_config(recipe)
    assert config["corpus"]["roles"] == ROLES
    ref = prepare_corpus([original], tmp_path / "ref",
                         PrepareConfig(joints=JOINTS, test_pattern="*_002"))
    out = tmp_path / "corpus"
    result = CliRunner().invoke(cli, ["prepare", str(renamed), "--config", str(recipe),
                                      "-o", str(out)])
    assert result.exit_code == 0, result.output
    got = Manifest.read(out)
    assert got.joints == tuple(RENAME[j] for j in JOINTS)
    assert [t.steps for t in got.takes] == [t.steps for t in ref.takes]
    assert [RENAME.get(j, j) for j in ref.groups.input] == list(got.groups.input)
    assert [RENAME.get(j, j) for j in ref.groups.output] == list(got.groups.output)
    # the library's recipe route (evaluate_bandai, demo) carries them too
    assert prepare_config(config).roles == ROLES


def test_bad_roles_in_the_recipe_name_the_file_and_joint(tmp_path):
    recipe = tmp_path / "recipe.toml"
    recipe.write_text('[corpus]\nroles = { Bein_L = "thigh_l" }\n')
    with pytest.raises(HTKFormatError, match=r"\[corpus\] roles: joint 'Bein_L' has role "
                                             r"'thigh_l', not one of root, pelvis"):
        load_config(recipe)
    recipe.write_text('[corpus]\nroles = ["Bein_L"]\n')
    with pytest.raises(HTKFormatError, match=r"\[corpus\] roles must be a table"):
        load_config(recipe)


def test_takes_at_60fps_prepared_at_60fps_have_the_30fps_steps_in_seconds(tmp_path):
    slow = prepare_corpus([_takes(tmp_path, sub="a")], tmp_path / "c30",
                          PrepareConfig(joints=JOINTS, test_pattern="*_002"))
    fast = prepare_corpus([_takes(tmp_path, fps=60.0, sub="b")], tmp_path / "c60",
                          PrepareConfig(joints=JOINTS, test_pattern="*_002"))
    assert fast.frame_rate == pytest.approx(60.0) and slow.frame_rate == pytest.approx(30.0)
    for a, b in zip(slow.takes, fast.takes):
        assert [s[2] for s in a.steps] == [s[2] for s in b.steps], a.name
        np.testing.assert_allclose(np.array([s[:2] for s in a.steps]) / 30.0,
                                   np.array([s[:2] for s in b.steps]) / 60.0,
                                   atol=1.0 / 30.0 + 1e-9)


def test_one_training_take_gets_the_recorded_fallback_shrinkage(tmp_path):
    # nothing to leave out: not the exact mapping (shrinkage 0) but the
    # Bandai splits' choice, written in the model folder and said to be so
    folder = _takes(tmp_path, styles=("normal",), takes=2, seconds=6.0)
    corpus, models = tmp_path / "corpus", tmp_path / "models"
    prepare_corpus([folder], corpus, PrepareConfig(joints=JOINTS, test_pattern="*_002"))
    config = load_config(overrides={"train": {"herest_iterations": 1, "hrest_iterations": 3,
                                              "hinit_iterations": 3}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        report = train_models(corpus, models, config)
    tuning = json.loads((models / "tuning.json").read_text())
    assert tuning["shrinkage"] == ONE_TAKE_SHRINKAGE == 1.0
    assert tuning["input_deltas"] == "causal" and tuning["delay_frames"] == 0
    assert "not cross-validated (one training take)" in tuning["criterion"]
    assert tuning["takes"] == ["walk_normal_001"]
    assert "one training take" in report["tune_note"]
    assert Manifest.read(models).extra["tuning"]["shrinkage"] == 1.0


def test_the_resync_margin_is_per_thirtieth_of_a_second(tiny):
    # the same models read as a 120 fps corpus: a score gap over the same
    # seconds of walk is 4 x as many frames, so the margin is 4 x the 30 fps one
    from gaitkit.realtime.reconstructor import RESYNC_REFERENCE_RATE, Reconstructor
    model_set, manifest, stats = load_model_dir(tiny.models)
    at_30 = Reconstructor(model_set, manifest, train_mean=stats.mean)
    fast = dataclasses.replace(manifest, frame_time=manifest.frame_time / 4.0)
    at_120 = Reconstructor(model_set, fast, train_mean=stats.mean)
    assert RESYNC_REFERENCE_RATE == 30.0
    assert at_30.decoder.resync == pytest.approx(3.0 * manifest.frame_rate / 30.0, rel=1e-12)
    assert at_120.decoder.resync == pytest.approx(4.0 * at_30.decoder.resync, rel=1e-9)
    # the paper's set-up (no re-synchronisation) stays without at any rate
    assert Reconstructor(model_set, fast, train_mean=stats.mean, resync=0.0).decoder.resync \
        is None


def _transfer_tool():
    import importlib.util
    import sys
    from pathlib import Path
    tools = Path(__file__).resolve().parents[2] / "tools"
    sys.path.insert(0, str(tools))            # it imports evaluate_bandai beside it
    try:
        spec = importlib.util.spec_from_file_location("evaluate_transfer",
                                                      tools / "evaluate_transfer.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(tools))
    return module


def test_evaluate_transfer_skips_without_the_data_and_adapts_the_recipe(tmp_path, capsys):
    tool = _transfer_tool()
    assert tool.main(["--data", str(tmp_path / "absent"), "--work", str(tmp_path / "w")]) == 0
    assert "is absent (or has no BVH files): skipped" in capsys.readouterr().out
    (tmp_path / "some").mkdir()
    (tmp_path / "some" / "a.bvh").write_text("HIERARCHY\n")
    assert tool.main(["--data", str(tmp_path / "some"), "--transforms", "fps59"]) == 2
    assert "unknown transform(s) fps59" in capsys.readouterr().err
    base = load_config(tool.EB.DEFAULT_RECIPE)
    renamed = tool.transform_config(base, "renamed")
    assert renamed["corpus"]["joints"][0] == "Becken"
    assert renamed["corpus"]["roles"]["Oberschenkel_li"] == "upper_leg_l"
    native = tool.transform_config(base, "fps120-native")
    assert native["corpus"]["fps"] == 120.0 and native["synthesis"]["past"] == 80
    assert tool.transform_config(base, "fps60-native-p20")["synthesis"]["past"] == 20
    # a transform that should not change the figures, outside the tolerance
    row = {sub: {"rot_deg": 10.0, "ridge_hist_deg": 12.0, "acc_mean": 90.0, "takes_90": 3,
                 "takes": 4} for _, _, sub in tool.EB.SPLITS}
    moved = {sub: dict(r, rot_deg=10.6) for sub, r in row.items()}
    text = tool.format_table({"original": row, "metres": moved, "bones1.1": moved}, 0.5, 10.0)
    assert "metres" in text and "max |d rot| 0.60, |d %Acc| 0.0 OUTSIDE the tolerance" in text
    assert text.count("OUTSIDE") == 1         # bone lengths change the walk: no verdict
