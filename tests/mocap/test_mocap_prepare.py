"""``prepare_corpus`` and ``gaitkit prepare``: corpora from BVH and from the walker."""
import json

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.prepare import prepare as prepare_cmd
from gaitkit.corpus import Manifest
from gaitkit.errors import HTKFormatError, UsageError
from gaitkit.htk.label import read_lab, read_mlf
from gaitkit.htk.param import parse_kind, read_param
from gaitkit.mocap.bvh import read_bvh, write_bvh
from gaitkit.mocap.features import extract_features, features_to_motion, resample
from gaitkit.recipe.prepare import PrepareConfig, prepare_corpus, prepare_synthetic

from mocap_cmu import cmu_like

FIXTURE_JOINTS = ("Spine", "UpperArm_L", "UpperArm_R", "UpperLeg_L", "LowerLeg_L",
                  "UpperLeg_R", "LowerLeg_R")


@pytest.fixture(scope="module")
def cmu_files(tmp_path_factory):
    """Two CMU-like 120 fps takes, a too-short one and a broken one, as BVH files."""
    folder = tmp_path_factory.mktemp("cmu")
    for style, seed in (("normal", 0), ("proud", 1)):
        write_bvh(folder / f"cmu_{style}.bvh", cmu_like(3.0, 120.0, style, seed)[0])
    short, _ = cmu_like(0.3, 120.0, "normal", 2)
    write_bvh(folder / "cmu_short.bvh", short)
    text = (folder / "cmu_normal.bvh").read_text().splitlines()
    text[7] = text[7].replace("OFFSET", "OFSET")
    (folder / "broken" ).mkdir()
    (folder / "broken" / "cmu_broken.bvh").write_text("\n".join(text) + "\n")
    return folder


def test_cmu_like_120fps_prepares_at_30fps(cmu_files, tmp_path):
    out = tmp_path / "corpus"
    seen = []
    man = prepare_corpus([cmu_files], out, PrepareConfig(fps=30.0, root="height_velocity",
                                                         test_pattern="*proud"),
                         progress=lambda *a: seen.append(a[2:4]))
    assert seen == [("cmu_normal", "ok"), ("cmu_proud", "ok"), ("cmu_short", "excluded")]
    assert man.frame_rate == pytest.approx(30.0) and man.samp_period == 333333
    assert [e.name for e in man.excluded] == ["cmu_short"]
    assert "no complete step" in man.excluded[0].reason
    assert man.legs.hip_l == "lfemur" and man.legs.knee_r == "rtibia"
    # masks by CMU names: arms and torso in, femurs and tibias out
    groups = man.groups
    assert {"lhumerus", "thorax", "head"} <= set(groups.input)
    assert {"lfemur", "rtibia", "root", "lhipjoint"} <= set(groups.output)
    dims = man.dimensions
    assert len(dims) == man.vec_size == 3 * man.n_static
    assert dims[0].kind == "static" and dims[man.n_static].kind == "delta"
    assert dims[-1].kind == "accel" and dims[-1].name.endswith(".accel")
    assert man.columns[-3:] == ("root.height", "root.vfwd", "root.vside")
    for d in dims:
        assert (d.index in man.input) == (d.joint in groups.input)
        assert (d.index in man.output) == (d.joint in groups.output)
    # the parameter files hold the labelled frames of the 30 fps motion
    spec = man.features
    for f in man.takes:
        p = read_param(out / f.param)
        assert p.parm_kind == parse_kind("USER_D_A") and p.samp_period == 333333
        assert p.data.shape == (f.frames, man.vec_size)
        m30 = resample(read_bvh(cmu_files / f"{f.name}.bvh"), 30.0)
        want = extract_features(m30, spec)[f.crop_start:f.crop_end].astype(np.float32)
        np.testing.assert_array_equal(p.data[:, :man.n_static], want)
        labs = read_lab(out / "labels" / "lab" / f"{f.name}.lab").labels
        assert [(lab.start // 333333, lab.end // 333333, lab.name) for lab in labs] == \
            list(f.steps)
        assert labs[0].start == 0 and labs[-1].end == f.frames * 333333
        names = [lab.name for lab in labs]
        assert all(a != b for a, b in zip(names, names[1:]))
        # and back to BVH from the corpus' own statics
        back = features_to_motion(p.data[:, :man.n_static].astype(np.float64), spec,
                                  frame_time=man.frame_time, origin=f.origin)
        ref = m30.positions()[f.crop_start:f.crop_end]
        assert np.max(np.abs(back.positions() - ref)) < 1e-2  # float32 storage
    assert (out / "lists" / "test.scp").read_text() == "param/cmu_proud.htk\n"
    assert (out / "lists" / "train.scp").read_text() == "param/cmu_normal.htk\n"
    mlf = read_mlf(out / "labels" / "steps.mlf")
    assert mlf.lookup("param/cmu_normal.htk").labels[0].name in ("L", "R")
    assert (out / "config" / "train.cfg").read_text() == "APPLYVFLOOR = T\n"
    assert Manifest.read(out) == man


def test_bvh_features_bvh_roundtrip_on_the_cmu_skeleton(cmu_walk):
    cmu, _ = cmu_walk
    from gaitkit.mocap.features import make_spec
    spec = make_spec(cmu, None, "position")
    back = features_to_motion(extract_features(cmu, spec), spec, frame_time=cmu.frame_time)
    assert back.skeleton.channels == cmu.skeleton.channels    # mixed orders kept
    assert np.max(np.abs(back.positions() - cmu.positions())) < 1e-9


def test_a_bad_file_stops_the_run_with_its_name(cmu_files, tmp_path):
    bad = cmu_files / "broken" / "cmu_broken.bvh"
    with pytest.raises(HTKFormatError, match=r"cmu_broken\.bvh:8:\d+: expected 'OFFSET'"):
        prepare_corpus([cmu_files / "cmu_normal.bvh", bad], tmp_path / "c", PrepareConfig())
    assert not (tmp_path / "c" / "manifest.json").exists()


def test_keep_going_reports_and_skips_the_bad_file(cmu_files, tmp_path):
    bad = cmu_files / "broken" / "cmu_broken.bvh"
    seen = []
    man = prepare_corpus([bad, cmu_files / "cmu_normal.bvh"], tmp_path / "c",
                         PrepareConfig(keep_going=True), progress=lambda *a: seen.append(a))
    assert [f.name for f in man.takes] == ["cmu_normal"]
    assert man.failed[0].source.endswith("cmu_broken.bvh")
    assert "expected 'OFFSET'" in man.failed[0].error
    assert seen[0][3] == "failed" and seen[0][:2] == (1, 2)


def test_takes_must_share_skeleton_and_rate(cmu_files, tmp_path):
    from gaitkit.mocap.synthetic import walk
    walker = walk("normal", seconds=3.0)
    with pytest.raises(UsageError, match="another skeleton .* than the corpus' first take"):
        prepare_corpus([resample(walker, 120.0), cmu_files / "cmu_normal.bvh"], tmp_path / "c")
    with pytest.raises(UsageError, match="runs at 120 fps, the corpus at 30 fps"):
        prepare_corpus([walker, resample(walk("sad", seconds=3.0), 120.0)], tmp_path / "c")
    with pytest.raises(UsageError, match="no take of the input has a complete step"):
        prepare_corpus([cmu_files / "cmu_short.bvh"], tmp_path / "c")
    with pytest.raises(UsageError, match="no such file or folder"):
        prepare_corpus([tmp_path / "missing.bvh"], tmp_path / "c")
    with pytest.raises(UsageError, match="accelerations need deltas"):
        PrepareConfig(deltas=False)


def test_bandai_corpus_matches_the_htk_reference(bandai_dir, shared_htk, tmp_path):
    """Same joints as the reference: USER_D_A files and MLFs identical to HTK's."""
    ref = json.loads((shared_htk / "manifest.json").read_text())
    tests = ",".join(f"*{f['name']}" for f in ref["files"] if f["split"] == "test")
    man = prepare_corpus([bandai_dir], tmp_path / "c",
                         PrepareConfig(joints=FIXTURE_JOINTS, test_pattern=tests))
    assert [e.name for e in man.excluded] == ["dataset-1_walk_normal_002"]
    assert list(man.columns) == ref["columns"] and man.samp_period == ref["samp_period"]
    mine = {f.name: f for f in man.takes}
    for f in ref["files"]:
        g = mine[f["name"]]
        assert (g.crop_start, g.crop_end, g.steps, g.split) == (
            f["crop_start"], f["crop_end"], tuple(map(tuple, f["steps"])), f["split"])
        a = read_param(tmp_path / "c" / g.param)
        b = read_param(shared_htk / "param" / "USER_D_A" / f"{f['name']}.htk")
        assert a.header == b.header
        np.testing.assert_array_equal(a.data, b.data)
    for mlf in ("steps.mlf", "test_ref.mlf"):
        assert (tmp_path / "c" / "labels" / mlf).read_bytes() == \
            (shared_htk / "labels" / mlf).read_bytes()


def test_synthetic_corpus_prepares(tmp_path):
    man = prepare_synthetic(tmp_path / "s", ["normal", "sad", "sneaky"], 2, seed=4,
                            seconds=4.0)
    assert man.source == "synthetic" and man.extra["synthetic"]["seed"] == 4
    assert [f.name for f in man.takes] == [
        "walk_normal_001", "walk_normal_002", "walk_sad_001", "walk_sad_002",
        "walk_sneaky_001", "walk_sneaky_002"]
    assert [f.split for f in man.takes] == ["train", "test"] * 3
    assert {f.style for f in man.takes} == {"normal", "sad", "sneaky"}
    assert man.parm_kind == "USER_D_A" and man.frame_rate == pytest.approx(30.0)


def test_cli_synthetic_and_flags(tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    r = runner.invoke(prepare_cmd, ["--synthetic", "--styles", "normal,old", "--takes", "2",
                                    "--seconds", "4", "--no-accels", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "4 takes" in r.output and "USER_D" in r.output
    man = Manifest.read(out)
    assert man.parm_kind == "USER_D" and man.vec_size == 2 * man.n_static
    assert (out / "lists" / "test.scp").read_text().splitlines() == [
        "param/walk_normal_002.htk", "param/walk_old_002.htk"]
    r = runner.invoke(prepare_cmd, ["--synthetic", "--styles", "zombie", "-o", str(out)])
    assert r.exit_code == 2 and "unknown style(s) zombie" in r.output
    r = runner.invoke(prepare_cmd, ["-o", str(out)])
    assert r.exit_code == 2 and "give BVH files or folders, or --synthetic" in r.output
    # (another folder: gaitkit prepare refuses to overwrite a corpus made with other settings)
    r = runner.invoke(prepare_cmd, ["--synthetic", "--joints", "Nope", "--styles", "normal",
                                    "-o", str(tmp_path / "other")])
    assert r.exit_code != 0 and "joints not in the skeleton: Nope" in str(r.exception)


def test_cli_bvh_keep_going_and_resampling(cmu_files, tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    args = [str(cmu_files / "cmu_normal.bvh"), str(cmu_files / "broken"), "--fps", "30",
            "--input-joints", "thorax,lhumerus,rhumerus", "-o", str(out)]
    r = runner.invoke(prepare_cmd, args)
    assert r.exit_code != 0 and isinstance(r.exception, HTKFormatError)
    r = runner.invoke(prepare_cmd, args + ["--keep-going"])
    assert r.exit_code == 0, r.output
    assert "skipped" in r.output and "cmu_broken.bvh" in r.output
    man = Manifest.read(out)
    assert man.groups.input == ("thorax", "lhumerus", "rhumerus")
    assert man.frame_rate == pytest.approx(30.0)


def test_hts_windows_make_the_reference_cmp_files(bandai_dir, shared_htk, tmp_path):
    """The leg joints with HTS windows give the reference corpus' hts/cmp files."""
    ref = json.loads((shared_htk / "manifest.json").read_text())
    legs = ("UpperLeg_L", "LowerLeg_L", "UpperLeg_R", "LowerLeg_R")
    names = ["dataset-1_walk_angry_002", "dataset-1_walk_sad_002"]
    win = [shared_htk / "hts" / "win" / w for w in ("win0", "win1", "win2")]
    man = prepare_corpus([bandai_dir / "dataset-1_walk_active_001.bvh"]
                         + [bandai_dir / f"{n}.bvh" for n in names], tmp_path / "h",
                         PrepareConfig(joints=legs, windows=tuple(win)))
    assert man.parm_kind == "USER" and man.vec_size == 36
    assert list(man.columns) == ref["columns"][9:]
    assert [d.kind for d in man.dimensions[::12]] == ["static", "delta", "accel"]
    for n in names:
        a = read_param(tmp_path / "h" / "param" / f"{n}.htk")
        b = read_param(shared_htk / "hts" / "cmp" / f"{n}.cmp")
        assert a.header == b.header
        np.testing.assert_array_equal(a.data, b.data)


def test_cli_explicit_roles_for_unknown_names(tmp_path):
    """A skeleton whose leg names no preset knows prepares with --role."""
    from gaitkit.mocap.skeleton import Skeleton
    from gaitkit.mocap.synthetic import walk
    m = walk("normal", seconds=3.0)
    rename = {"LeftUpLeg": "Oberschenkel_li", "RightUpLeg": "Oberschenkel_re",
              "LeftLeg": "Unterschenkel_li", "RightLeg": "Unterschenkel_re",
              "LeftFoot": "Fuss_li", "RightFoot": "Fuss_re"}
    sk = m.skeleton
    sk2 = Skeleton(tuple(rename.get(n, n) for n in sk.names), sk.parents, sk.offsets,
                   sk.channels, sk.end_sites)
    from gaitkit.mocap.bvh import Motion
    write_bvh(tmp_path / "de.bvh", Motion(sk2, m.frame_time, m.values))
    runner = CliRunner()
    r = runner.invoke(prepare_cmd, [str(tmp_path / "de.bvh"), "-o", str(tmp_path / "c")])
    assert r.exit_code != 0 and "no joint recognised as 'upper_leg_l'" in str(r.exception)
    roles = [f"--role={v}={k}" for k, v in (
        ("upper_leg_l", "Oberschenkel_li"), ("upper_leg_r", "Oberschenkel_re"),
        ("lower_leg_l", "Unterschenkel_li"), ("lower_leg_r", "Unterschenkel_re"),
        ("foot_l", "Fuss_li"), ("foot_r", "Fuss_re"))]
    r = runner.invoke(prepare_cmd, [str(tmp_path / "de.bvh"), "-o", str(tmp_path / "c")] + roles)
    assert r.exit_code == 0, r.output
    man = Manifest.read(tmp_path / "c")
    assert man.legs.hip_l == "Oberschenkel_li"
    assert len(man.takes[0].steps) >= 4
    r = runner.invoke(prepare_cmd, [str(tmp_path / "de.bvh"), "-o", str(tmp_path / "c"),
                                    "--role", "Fuss_li"])
    assert r.exit_code == 2 and "expected JOINT=ROLE" in r.output
