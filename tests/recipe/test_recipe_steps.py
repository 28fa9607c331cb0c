"""The recipe steps as library calls: train, decode, synthesise,
reconstruct, evaluate (on the session's tiny corpus, tests/recipe/tiny_recipe.py)."""
import json
import math
import shutil
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gaitkit.corpus import Manifest, ModelDir
from gaitkit.errors import GaitkitError, GaitkitWarning, UsageError
from gaitkit.htk.label import read_lab, read_mlf
from gaitkit.htk.mmf import read_mmf
from gaitkit.htk.param import read_param
from gaitkit.mocap.bvh import read_bvh
from gaitkit.mocap.synthetic import walker_skeleton
from gaitkit.recipe.decode import decode_corpus, runs_to_labels
from gaitkit.recipe.evaluate import (QUICK_CONDITIONS, TakeScorer, evaluate, format_table,
                                     load_takes, write_results)
from gaitkit.recipe.reconstruct import reconstruct_file
from gaitkit.recipe.synthesise import synthesise_labels
from gaitkit.recipe.train import train_models
from tiny_recipe import INPUT_JOINTS, OUTPUT_JOINTS, train_config

TEST_TAKE = "walk_proud_002"


@pytest.fixture(autouse=True)
def _quiet_regularisation():
    # tiny data, 72 full-covariance dims: the trainers regularise and say so
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        yield


# ----------------------------------------------------------------- train
def test_train_writes_the_model_folder(tiny):
    m = tiny.models
    model_set = read_mmf([m / "hmmdefs"])
    assert sorted(model_set.names) == ["L", "R"]
    assert model_set.options.vec_size == tiny.manifest.vec_size
    assert model_set.options.cov_kind == "FULLC"
    assert all(len(model_set[n].states) == 5 for n in ("L", "R"))
    assert (m / "models.list").read_text().split() == ["L", "R"]
    folder = ModelDir(m)
    written = folder.manifest()
    # the corpus manifest, the mapping's leave-one-take-out choice and the
    # one (single-Gaussian) round
    tuning = dict(written.extra)["tuning"]
    rounds = [{"mixtures": 1, "model": "hmm1/hmmdefs", "herest_iterations": 1,
               "log_prob_per_frame": json.loads((m / "recipe.json").read_text())
               ["report"]["log_prob_per_frame"], "final": True}]
    assert written.to_dict() == dict(tiny.manifest.to_dict(), tuning=tuning, rounds=rounds)
    assert tuning == {k: json.loads((m / "tuning.json").read_text())[k] for k in tuning}
    stats = folder.train_stats()
    n_train = sum(read_param(tiny.param(n)).header.n_samples for n in tiny.takes("train"))
    assert stats.frames == n_train
    assert stats.mean.size == stats.std.size == tiny.manifest.vec_size
    assert np.all(stats.std >= 0)
    # the final model set is the last HERest iteration's
    assert (m / "hmmdefs").read_bytes() == (m / "hmm1" / "hmmdefs").read_bytes()
    recipe = json.loads((m / "recipe.json").read_text())
    assert recipe["config"]["train"]["herest_iterations"] == 1
    for stage in ("hcompv", "hinit-L", "hrest-R", "hmm0", "hmm1"):
        assert isinstance(recipe["report"]["stages"][stage], float)


def test_train_skips_unchanged_stages_and_reruns_changed_ones(tiny, tmp_path):
    models = tmp_path / "models"
    config = train_config()
    calls = []
    first = train_models(tiny.corpus, models, config,
                         progress=lambda stage, done, total: calls.append((stage, done, total)))
    stages = list(first["stages"])
    assert stages == ["hcompv", "hinit-L", "hrest-L", "hinit-R", "hrest-R", "hmm0", "hmm1"]
    assert not any(v == "skipped" for v in first["stages"].values())
    # progress after every stage, ending at its total
    assert [c[0] for c in calls] == stages
    dones = [c[1] for c in calls]
    assert dones == sorted(dones) and dones[-1] == calls[-1][2]
    hmmdefs = (models / "hmmdefs").read_bytes()

    second = train_models(tiny.corpus, models, config)
    assert second["stages"] == {s: "skipped" for s in stages}
    assert (models / "hmmdefs").read_bytes() == hmmdefs

    # HRest's iterations changed: HCompV and HInit stay, HRest and later rerun
    changed = train_models(tiny.corpus, models, train_config(hrest_iterations=2))
    assert {s for s, v in changed["stages"].items() if v == "skipped"} == \
        {"hcompv", "hinit-L", "hinit-R"}

    # a deleted output is remade even though the stamp is unchanged
    (models / "hmm1" / "hmmdefs").unlink()
    again = train_models(tiny.corpus, models, train_config(hrest_iterations=2))
    assert [s for s, v in again["stages"].items() if v != "skipped"] == ["hmm1"]

    forced = train_models(tiny.corpus, models, train_config(hrest_iterations=2), force=True)
    assert not any(v == "skipped" for v in forced["stages"].values())


def test_train_on_a_folder_that_is_not_a_corpus(tmp_path):
    with pytest.raises(UsageError, match=r"is not a prepared corpus \(no manifest\.json\)"):
        train_models(tmp_path, tmp_path / "models", train_config())


def test_train_htk_backend_without_htk_says_so(tiny, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("HTK_BIN", str(tmp_path))
    with pytest.raises(UsageError, match=r"HTK's HCompV was not found \(in HTK_BIN=.* or on "
                                         r"PATH\)"):
        train_models(tiny.corpus, tmp_path / "models", train_config(backend="htk"))


# ---------------------------------------------------------------- decode
@pytest.mark.parametrize("strategy, lag", [("offline", 0), ("viterbi", 0), ("filter", 0),
                                           ("fixed-lag", 3)])
def test_decode_corpus_figures_and_mlf(tiny, tmp_path, strategy, lag):
    mlf_path = tmp_path / "rec.mlf"
    result = decode_corpus(tiny.models, tiny.corpus, strategy=strategy, lag=lag,
                           out_mlf=mlf_path)
    assert result["strategy"] == strategy and result["lag"] == lag
    assert [t["name"] for t in result["takes"]] == tiny.takes("test")
    assert 0.0 <= result["frame_agreement"] <= 1.0
    assert 0.0 <= result["percent_correct"] <= 100.0
    assert result["percent_accuracy"] <= result["percent_correct"]
    assert result["median_us"] > 0 and result["p99_us"] >= result["median_us"]
    mlf = read_mlf(mlf_path)
    assert len(mlf.entries) == len(tiny.takes("test"))
    for take in result["takes"]:
        assert 0.0 <= take["frame_agreement"] <= 1.0
        f = tiny.manifest.take(take["name"])
        labels = mlf.lookup(f.param, label_ext="rec").labels
        assert len(labels) == take["steps_rec"] > 0
        assert {lab.name for lab in labels} <= {"L", "R"}
        # contiguous from 0 to the end of the take
        samp = tiny.manifest.samp_period
        assert labels[0].start == 0
        assert labels[-1].end == take["frames"] * samp
        assert all(a.end == b.start for a, b in zip(labels, labels[1:]))


def test_offline_decoding_on_all_dims_agrees_with_itself(tiny):
    result = decode_corpus(tiny.models, tiny.corpus, strategy="offline", mask="all")
    assert result["frame_agreement"] == 1.0


def test_decode_bad_arguments(tiny):
    with pytest.raises(UsageError, match=r"unknown strategy 'beam'"):
        decode_corpus(tiny.models, tiny.corpus, strategy="beam")
    with pytest.raises(UsageError, match=r"mask must be 'input' or 'all', got 'legs'"):
        decode_corpus(tiny.models, tiny.corpus, mask="legs")
    with pytest.raises(UsageError, match=r"is not a gaitkit model folder: hmmdefs is missing"):
        decode_corpus(tiny.corpus, tiny.corpus)


def test_runs_to_labels_splits_on_model_change_and_state_restart():
    labels = runs_to_labels(["L", "L", "L", "L", "R", "R"], [2, 3, 2, 3, 2, 4], 10)
    assert [(lab.start, lab.end, lab.name) for lab in labels] == \
        [(0, 20, "L"), (20, 40, "L"), (40, 60, "R")]


# ------------------------------------------------------------ synthesise
def test_synthesise_batch_and_reactive(tiny, tmp_path):
    steps = list("LRL")
    batch = synthesise_labels(tiny.models, steps, tmp_path / "batch", mode="batch")
    reactive = synthesise_labels(tiny.models, steps, tmp_path / "reactive", mode="reactive",
                                 covariance="diag", past=10, current=3, future=2)
    assert batch["frames"] == reactive["frames"] > 0
    # expected durations 1 / (1 - a_ii) per state, one segment per step
    assert [d[0] for d in batch["durations"]] == steps
    assert batch["frames"] == sum(sum(d[2]) for d in batch["durations"])
    for result in (batch, reactive):
        param = read_param(result["param"])
        assert param.data.shape == (result["frames"], tiny.manifest.n_static)
        assert np.all(np.isfinite(param.data))
        motion = read_bvh(result["bvh"])
        assert motion.n_frames == result["frames"]
        assert motion.skeleton.names == walker_skeleton().names
        assert motion.frame_time == pytest.approx(tiny.manifest.frame_time, rel=1e-6)


@pytest.mark.parametrize("covariance", ["diag", "full"])
def test_reactive_with_all_past_and_future_equals_batch(tiny, tmp_path, covariance):
    steps = list("LRL")
    batch = synthesise_labels(tiny.models, steps, tmp_path / "b", covariance=covariance)
    reactive = synthesise_labels(tiny.models, steps, tmp_path / "r", mode="reactive",
                                 past=60, future=60, covariance=covariance)
    assert batch["frames"] < 60
    a, b = read_param(batch["param"]).data, read_param(reactive["param"]).data
    # batch keeps HTS's float32 precisions, the reactive engine float64
    np.testing.assert_allclose(b, a, atol=1e-5)


def test_synthesise_from_a_state_alignment_keeps_its_durations(tiny, tmp_path):
    from gaitkit.htk.label import AuxLabel, Label
    samp = tiny.manifest.samp_period
    durations = [2, 5, 1, 3, 4]
    labels, t = [], 0
    for k, d in zip(range(2, 7), durations):
        # as HVite -f writes them: the model name on its first state
        labels.append(Label(t * samp, (t + d) * samp, f"L[{k}]",
                            aux=(AuxLabel("L"),) if k == 2 else ()))
        t += d
    result = synthesise_labels(tiny.models, labels, tmp_path / "s")
    assert result["durations"] == [("L", [2, 3, 4, 5, 6], durations)]
    assert result["frames"] == sum(durations)


def test_synthesise_bad_arguments(tiny, tmp_path):
    with pytest.raises(UsageError, match=r"unknown mode 'online'"):
        synthesise_labels(tiny.models, ["L"], tmp_path / "x", mode="online")
    with pytest.raises(UsageError, match=r"unknown covariance 'tied'"):
        synthesise_labels(tiny.models, ["L"], tmp_path / "x", covariance="tied")
    with pytest.raises(UsageError, match=r"no labels to synthesise"):
        synthesise_labels(tiny.models, [], tmp_path / "x")


# ----------------------------------------------------------- reconstruct
def _channel_columns(skeleton, joints):
    cols, k = {}, 0
    for name, chans in zip(skeleton.names, skeleton.channels):
        cols[name] = list(range(k, k + len(chans)))
        k += len(chans)
    return [c for j in joints for c in cols[j]]


def test_reconstruct_file_keeps_the_take_and_changes_only_the_output_joints(tiny, tmp_path):
    src = tiny.bvh(TEST_TAKE)
    out, stats_path, lab_path = tmp_path / "out.bvh", tmp_path / "stats.json", tmp_path / "d.lab"
    stats = reconstruct_file(tiny.models, src, out, stats_path=stats_path, labels_path=lab_path)
    a, b = read_bvh(src), read_bvh(out)
    assert b.n_frames == a.n_frames
    assert b.skeleton.names == a.skeleton.names
    assert b.skeleton.channels == a.skeleton.channels
    np.testing.assert_allclose(b.skeleton.offsets, a.skeleton.offsets, atol=1e-9)
    assert b.frame_time == pytest.approx(a.frame_time, rel=1e-9)
    others = [j for j in a.skeleton.names if j not in OUTPUT_JOINTS]
    assert set(INPUT_JOINTS) <= set(others)
    keep = _channel_columns(a.skeleton, others)
    # the same rotations, through matrices and back to Euler angles (degrees)
    np.testing.assert_allclose(b.values[:, keep], a.values[:, keep], atol=1e-4)
    changed = _channel_columns(a.skeleton, OUTPUT_JOINTS)
    diff = np.abs(b.values[:, changed] - a.values[:, changed]).max(axis=0)
    assert np.all(diff > 1e-3), "every output channel is synthesised"
    # near the real ones as rotations (Euler triples may take the other
    # equivalent branch, so the angle between the rotations is compared)
    ra, rb = a.pose().rotations, b.pose().rotations
    angle = [np.degrees((Rotation.from_matrix(ra[:, k]).inv()
                         * Rotation.from_matrix(rb[:, k])).magnitude())
             for k in (a.skeleton.index(j) for j in OUTPUT_JOINTS)]
    assert np.mean(angle) < 30.0
    saved = json.loads(stats_path.read_text())
    assert saved == json.loads(json.dumps(stats))
    timing = saved["timing"]
    assert timing["frames"] == a.n_frames
    assert 0 < timing["median_us"] <= timing["p99_us"] <= timing["max_us"]
    assert saved["delay_frames"] == 0 and saved["options"]["past"] == 20
    labels = read_lab(lab_path).labels
    assert labels[0].start == 0
    assert labels[-1].end == a.n_frames * tiny.manifest.samp_period
    assert {lab.name for lab in labels} <= {"L", "R"}


def test_reconstruct_options_reach_the_reconstructor(tiny, tmp_path):
    stats = reconstruct_file(tiny.models, tiny.bvh(TEST_TAKE), tmp_path / "o.bvh",
                             future=2, strategy="fixed-lag", lag=1, mapping=False)
    assert stats["delay_frames"] == 3
    assert stats["options"]["mapping"] is False
    assert read_bvh(tmp_path / "o.bvh").n_frames == read_bvh(tiny.bvh(TEST_TAKE)).n_frames


def test_reconstruct_rejects_another_skeleton(tiny, tmp_path):
    from gaitkit.mocap.bvh import Motion, write_bvh
    a = read_bvh(tiny.bvh(TEST_TAKE))
    sk = a.skeleton
    names = tuple("Pelvis" if n == "Hips" else n for n in sk.names)
    other = type(sk)(names=names, parents=sk.parents, offsets=sk.offsets,
                     channels=sk.channels, end_sites=sk.end_sites)
    path = tmp_path / "other.bvh"
    write_bvh(path, Motion(other, a.frame_time, a.values, "other"))
    with pytest.raises(UsageError, match=r"take other has another skeleton than the model's"):
        reconstruct_file(tiny.models, path, tmp_path / "o.bvh")


# -------------------------------------------------------------- evaluate
def test_evaluate_rows_and_table(tiny, tmp_path):
    conditions = QUICK_CONDITIONS[:2]
    result = evaluate(tiny.corpus, tiny.models, conditions=conditions, gmr_components=2)
    names = [r["condition"] for r in result["rows"]]
    assert names == [c[0] for c in conditions] + [
        "ridge baseline, current frame", "ridge baseline, 5 frames stacked",
        "GMR baseline, current frame", "GMR baseline, 5 frames stacked"]
    for row in result["rows"]:
        for key in ("rot_deg", "pos", "jerk", "style_acc"):
            assert math.isfinite(row[key]), (row["condition"], key)
        assert row["rot_deg"] >= 0 and row["pos"] >= 0 and row["jerk"] > 0
        assert 0.0 <= row["style_acc"] <= 1.0
        assert row["takes"] == 3
    assert result["chance"] == pytest.approx(1 / 3)
    assert result["styles"] == ["normal", "proud", "tired"]
    assert result["test_takes"] == tiny.takes("test")
    text = format_table(result)
    lines = text.splitlines()
    assert lines[0].split()[:2] == ["condition", "rot(deg)"]
    for row in result["rows"]:
        line = next(ln for ln in lines if ln.startswith(row["condition"]))
        assert f"{row['rot_deg']:.2f}" in line and f"{row['pos']:.3f}" in line
    assert "style classifier: chance 0.33" in lines[-1]
    assert lines[-2].startswith("units: rot degrees (legs: the output joints but the hips)")
    assert "jerk reconstructed over real" in lines[-2]
    write_results(result, tmp_path / "r.json", tmp_path / "r.txt")
    assert json.loads((tmp_path / "r.json").read_text()) == json.loads(json.dumps(result))
    assert (tmp_path / "r.txt").read_text() == text


def test_scorer_legs_error_leaves_the_hips_out(tiny):
    """Worked example: one leg joint turned by 12 degrees, everything else exact.

    The legs' mean is 12 / (output joints but the root joint), the whole
    output's 12 / (output joints), and the per-joint table names the joint."""
    manifest = Manifest.of_corpus(tiny.corpus)
    takes = load_takes(tiny.corpus, manifest, "train")
    scorer = TakeScorer(manifest, takes)
    statics = takes[0][2]
    y = statics[:, scorer.out_static].copy()
    joints = scorer.rot_joints
    root = manifest.features.root_joint
    leg = next(j for j in joints if j != root)
    k = joints.index(leg)
    cols = scorer.rot_cols[k]
    turned = (Rotation.from_rotvec(y[:, cols])
              * Rotation.from_rotvec([np.radians(12.0), 0.0, 0.0])).as_rotvec()
    y[:, cols] = turned
    m = scorer.score(statics, y)
    n_legs = sum(j != root for j in joints)
    assert set(m["rot_joint_deg"]) == set(joints)
    assert m["rot_joint_deg"][leg] == pytest.approx(12.0, abs=1e-6)
    assert all(m["rot_joint_deg"][j] == pytest.approx(0.0, abs=1e-6) for j in joints if j != leg)
    assert m["rot_legs_deg"] == pytest.approx(12.0 / n_legs, abs=1e-6)
    assert m["rot_deg"] == pytest.approx(12.0 / len(joints), abs=1e-6)


def test_mapping_beats_state_means_on_the_test_takes(tiny):
    conditions = [c for c in QUICK_CONDITIONS
                  if c[0] in ("recipe defaults", "mapping P20 C1 F0 (paper)",
                              "no mapping (state means)")]
    result = evaluate(tiny.corpus, tiny.models, conditions=conditions, baselines=False)
    defaults, paper, means = result["rows"]
    assert means["condition"].startswith("no map")
    assert defaults["rot_deg"] < means["rot_deg"] and paper["rot_deg"] < means["rot_deg"]


def test_evaluate_without_test_takes(tiny, tmp_path):
    corpus = tmp_path / "corpus"
    shutil.copytree(tiny.corpus, corpus)
    models = tmp_path / "models"
    shutil.copytree(tiny.models, models)
    # the corpus' own split counts, not the one the models were trained with
    manifest = json.loads((corpus / "manifest.json").read_text())
    for f in manifest["files"]:
        f["split"] = "train"
    (corpus / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(UsageError, match=r"the corpus has no test takes to evaluate"):
        evaluate(corpus, models, conditions=QUICK_CONDITIONS[:1], baselines=False)


def test_reconstruct_a_take_at_another_frame_rate_keeps_its_rate(tiny, tmp_path):
    from gaitkit.mocap import features as F
    from gaitkit.mocap.bvh import write_bvh
    src = read_bvh(tiny.bvh(TEST_TAKE))
    fast = F.resample(src, 2 * src.fps)                 # every other frame is an input frame
    write_bvh(tmp_path / "fast.bvh", fast)
    reconstruct_file(tiny.models, tiny.bvh(TEST_TAKE), tmp_path / "slow_out.bvh")
    stats = reconstruct_file(tiny.models, tmp_path / "fast.bvh", tmp_path / "fast_out.bvh")
    fast_in, fast_out = read_bvh(tmp_path / "fast.bvh"), read_bvh(tmp_path / "fast_out.bvh")
    slow_out = read_bvh(tmp_path / "slow_out.bvh")
    assert fast_out.n_frames == fast_in.n_frames == 2 * src.n_frames - 1
    assert fast_out.fps == pytest.approx(fast_in.fps, rel=1e-6)
    assert stats["timing"]["frames"] == src.n_frames    # streamed at the model's rate
    keep = _channel_columns(src.skeleton, [j for j in src.skeleton.names
                                           if j not in OUTPUT_JOINTS])
    np.testing.assert_allclose(fast_out.values[:, keep], fast_in.values[:, keep], atol=1e-4)
    # the model-rate frames are those of the model-rate take
    np.testing.assert_allclose(fast_out.values[::2], slow_out.values, atol=1e-4)


def test_train_with_the_other_backend_reuses_nothing(tiny, tmp_path, monkeypatch):
    models = tmp_path / "models"
    train_models(tiny.corpus, models, train_config(herest_iterations=0))
    bin_dir = tmp_path / "htk"
    bin_dir.mkdir()
    for tool in ("HCompV", "HInit", "HRest", "HHEd", "HERest"):
        exe = bin_dir / tool
        exe.write_text("#!/bin/sh\necho \"fake $0\"\nexit 3\n")
        exe.chmod(0o755)
    monkeypatch.setenv("HTK_BIN", str(bin_dir))
    # the gaitkit models are up to date, yet HTK's HCompV must run
    with pytest.raises(GaitkitError, match=r"HCompV failed \(exit 3\); see .*hcompv\.log"):
        train_models(tiny.corpus, models, train_config(backend="htk", herest_iterations=0))
    assert "fake" in (models / "hcompv" / "hcompv.log").read_text()
