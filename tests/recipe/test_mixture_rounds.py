"""The recipe's mixture rounds (``mixtures = [1, 2, 4]``, issue 17): HHEd MU n
then HERest per round, every round kept in the model folder and loadable,
the same rounds with HTK's own tools (``--backend htk``)."""
import dataclasses
import io
import json
import os
import shutil
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.main import cli
from gaitkit.corpus import ModelDir
from gaitkit.errors import GaitkitError, GaitkitWarning, HTKFormatError, UsageError
from gaitkit.hmm.model import Gaussian, Mixture
from gaitkit.htk import hhed
from gaitkit.htk.hhed import HHEdOptions
from gaitkit.htk.mmf import read_mmf
from gaitkit.realtime.reconstructor import load_model_dir
from gaitkit.recipe import train as train_module
from gaitkit.recipe.config import load_config
from gaitkit.recipe.prepare import PrepareConfig, prepare_synthetic
from gaitkit.recipe.train import mixture_edit, mixture_iterations, train_models
from gaitkit.recipe.tune import _fold_components
from gaitkit.train import herest
from gaitkit.train.herest import HERestOptions
from tiny_recipe import train_config


@pytest.fixture(autouse=True)
def _quiet_regularisation():
    # tiny data: the trainers regularise and floor, and say so
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GaitkitWarning)
        yield


def _components(model_set):
    return {len(st.streams[0].mixtures) for h in model_set for st in h.states}


@pytest.fixture(scope="module")
def rounds12(tiny, tmp_path_factory):
    """Diagonal models of the tiny corpus with mixtures = [1, 2] (gaitkit backend)."""
    models = tmp_path_factory.mktemp("mix12") / "models"
    report = train_models(tiny.corpus, models, train_config(covariance="diag", mixtures=[1, 2]))
    return models, report


# ------------------------------------------------------------------ config
def test_defaults_grow_no_mixtures():
    tc = load_config()["train"]
    assert tc["mixtures"] == [1]
    assert mixture_iterations(tc) == tc["herest_iterations"]
    assert mixture_iterations(dict(tc, mixture_iterations=0)) == 0


@pytest.mark.parametrize("text, message", [
    ("mixtures = [2, 4]", r"\[train\] mixtures must start with 1 .*got \[2, 4\]"),
    ("mixtures = []", r"\[train\] mixtures must start with 1"),
    ("mixtures = [1, 4, 2]", r"mixtures must be increasing, got 2 after 4 at position 3"),
    ("mixtures = [1, 2, 2]", r"mixtures must be increasing, got 2 after 2 at position 3"),
    ("mixtures = [1, 128]", r"mixtures must be at most 64 components, got 128"),
    ('mixtures = [1, "2"]', r"mixtures must be a list of whole numbers, got '2' at position 2"),
    ("mixtures = [1, 2.0]", r"mixtures must be a list of whole numbers, got 2.0 at position 2"),
    ("mixtures = 2", r"\[train\] mixtures must be list, got 2"),
    ("mixture_iterations = -2", r"mixture_iterations must be -1 .*got -2"),
    ("mixture_iterations = 1.5", r"\[train\] mixture_iterations must be int, got 1.5"),
])
def test_bad_mixture_settings_name_the_file_and_key(tmp_path, text, message):
    path = tmp_path / "recipe.toml"
    path.write_text(f"[train]\n{text}\n")
    with pytest.raises(HTKFormatError, match=message) as err:
        load_config(path)
    assert str(path) in str(err.value)


def test_bad_mixtures_on_the_command_line():
    with pytest.raises(HTKFormatError, match=r"<command line>.*mixtures must start with 1"):
        load_config(overrides={"train": {"mixtures": [4]}})


def test_mixture_edit_covers_every_emitting_state():
    assert mixture_edit(2, 5) == "MU 2 {*.state[2-6].mix}\n"
    assert mixture_edit(8, 3) == "MU 8 {*.state[2-4].mix}\n"


# ------------------------------------------------------------ the rounds
def test_rounds_layout_and_record(rounds12, tiny):
    models, report = rounds12
    folder = ModelDir(models)
    # the single-Gaussian round where it always was, the second in mix2/
    for path in ("hmm0/hmmdefs", "hmm1/hmmdefs", "mix2/hmm0/hmmdefs", "mix2/hmm0/hhed.log",
                 "mix2/hmm1/hmmdefs", "mix2/hmm1/herest.log", "mix2/hmm1/stats",
                 "mix2/hmmdefs", ".stamps/mix2.json"):
        assert (models / path).is_file(), path
    assert (models / "mix2" / "hmm0" / "mu.hed").read_text() == "MU 2 {*.state[2-6].mix}\n"
    assert not [p for p in os.listdir(models) if p.startswith(".mix")]     # no temporaries
    assert (models / "hmmdefs").read_bytes() == (models / "mix2" / "hmmdefs").read_bytes()
    assert (models / "mix2" / "hmmdefs").read_bytes() == \
        (models / "mix2" / "hmm1" / "hmmdefs").read_bytes()
    log = (models / "mix2" / "hmm1" / "herest.log").read_text()
    assert log.startswith("HERest -A -D -T 1 -C ")
    assert "HERest  ML Updating: Transitions Means Variances MixWeights" in log
    # the record: every round, its log prob per frame (from its log), the final one
    rounds = folder.rounds()
    assert [(r.mixtures, r.model, r.herest_iterations, r.final) for r in rounds] == \
        [(1, "hmm1/hmmdefs", 1, False), (2, "mix2/hmmdefs", 1, True)]
    for r, mix_dir in zip(rounds, ("", "mix2")):
        line = next(ln for ln in (models / mix_dir / "hmm1" / "herest.log").read_text()
                    .splitlines() if "average log prob per frame" in ln)
        assert r.log_prob_per_frame == float(line.split("=")[-1])
    assert report["rounds"] == [{"mixtures": r.mixtures,
                                 "log_prob_per_frame": r.log_prob_per_frame} for r in rounds]
    assert report["log_prob_per_frame"] == rounds[-1].log_prob_per_frame
    assert json.loads((models / "recipe.json").read_text())["config"]["train"]["mixtures"] \
        == [1, 2]


def test_load_picks_a_round(rounds12):
    models, _ = rounds12
    final, manifest, _ = load_model_dir(models)
    assert _components(final) == {2}
    two, _, _ = ModelDir(models).load(mixtures=2)
    assert _components(two) == {2}
    one, _, _ = load_model_dir(models, mixtures=1)
    assert _components(one) == {1}
    ref = read_mmf([models / "hmm1" / "hmmdefs"])
    for name in ("L", "R"):
        np.testing.assert_array_equal(one[name].states[2].gaussian.mean,
                                      ref[name].states[2].gaussian.mean)
    assert manifest.extra["rounds"][-1]["final"] is True
    with pytest.raises(UsageError, match=r"no round of 4 mixture component\(s\) per state; "
                                         r"it has the rounds 1, 2"):
        ModelDir(models).load(mixtures=4)


def test_a_rerun_skips_every_round_and_a_new_setting_reruns_only_the_rounds(tiny, tmp_path):
    models = tmp_path / "models"
    config = train_config(covariance="diag", mixtures=[1, 2])
    train_models(tiny.corpus, models, config)
    again = train_models(tiny.corpus, models, config)
    assert set(again["stages"].values()) == {"skipped"}
    more = train_models(tiny.corpus, models, train_config(covariance="diag", mixtures=[1, 2],
                                                          mixture_iterations=2))
    assert more["stages"]["mix2"] != "skipped"
    assert {v for k, v in more["stages"].items() if k != "mix2"} == {"skipped"}
    assert (models / "mix2" / "hmm2" / "hmmdefs").is_file()
    assert ModelDir(models).rounds()[-1].herest_iterations == 2
    # a third round: the first two are kept
    grown = train_models(tiny.corpus, models, train_config(
        covariance="diag", mixtures=[1, 2, 3], mixture_iterations=2))
    assert grown["stages"]["mix2"] == "skipped" and grown["stages"]["mix3"] != "skipped"
    assert (models / "mix3" / "hmm0" / "mu.hed").read_text() == "MU 3 {*.state[2-6].mix}\n"
    assert _components(load_model_dir(models)[0]) == {3}
    # back to one Gaussian per state: the final models are the first round's again
    back = train_models(tiny.corpus, models, train_config(covariance="diag"))
    assert set(back["stages"].values()) == {"skipped"}
    assert (models / "hmmdefs").read_bytes() == (models / "hmm1" / "hmmdefs").read_bytes()
    assert [r.mixtures for r in ModelDir(models).rounds()] == [1]
    with pytest.raises(UsageError, match="no round of 2 .*it has the rounds 1$"):
        ModelDir(models).load(mixtures=2)
    # a round without HERest: the split models, and no log prob to record
    split = train_models(tiny.corpus, models, train_config(covariance="diag", mixtures=[1, 2],
                                                           mixture_iterations=0))
    assert split["rounds"][-1] == {"mixtures": 2, "log_prob_per_frame": None}
    assert "log_prob_per_frame" not in split        # the final round ran no HERest
    assert (models / "mix2" / "hmmdefs").read_bytes() == \
        (models / "mix2" / "hmm0" / "hmmdefs").read_bytes()
    assert not (models / "mix2" / "hmm1").exists()


def test_an_interrupted_round_leaves_no_half_round(tiny, tmp_path, monkeypatch):
    models = tmp_path / "models"
    train_models(tiny.corpus, models, train_config(covariance="diag", mixtures=[1, 2]))
    before = {p: (models / p).read_bytes() for p in ("hmmdefs", "mix2/hmmdefs",
                                                    "manifest.json")}
    real_run = train_module.Backend.run

    def failing(self, options, log_path):
        if isinstance(options, HERestOptions) and ".mix2.partial" in options.out_dir:
            raise GaitkitError("killed mid-round")
        return real_run(self, options, log_path)

    monkeypatch.setattr(train_module.Backend, "run", failing)
    config = train_config(covariance="diag", mixtures=[1, 2], mixture_iterations=2)
    with pytest.raises(GaitkitError, match="killed mid-round"):
        train_models(tiny.corpus, models, config)
    # the previous round, the final models and the record are as they were
    assert {p: (models / p).read_bytes() for p in before} == before
    assert not (models / "mix2" / "hmm2").exists()
    assert not (models / ".stamps" / "mix2.json").exists()
    monkeypatch.setattr(train_module.Backend, "run", real_run)
    report = train_models(tiny.corpus, models, config)
    assert report["stages"]["mix2"] != "skipped"
    assert not [p for p in os.listdir(models) if p.startswith(".mix")]
    assert ModelDir(models).rounds()[-1].herest_iterations == 2


def test_a_damaged_round_record_names_the_key(rounds12, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(rounds12[0], models)
    manifest = json.loads((models / "manifest.json").read_text())
    for change, message in (
            (lambda r: r[0].update(mixtures=0),
             r"key 'rounds\[0\].mixtures': expected a whole number >= 1, found 0"),
            (lambda r: r[1].update(model="../elsewhere"),
             r"key 'rounds\[1\].model': expected a path inside the model folder"),
            (lambda r: r[0].update(final=True),
             r"key 'rounds': expected one final round, found 2"),
            (lambda r: r.reverse(),
             r"key 'rounds': expected rounds of increasing components, found \[2, 1\]")):
        data = json.loads(json.dumps(manifest))
        change(data["rounds"])
        (models / "manifest.json").write_text(json.dumps(data))
        with pytest.raises(HTKFormatError, match=message) as err:
            ModelDir(models).load(mixtures=1)
        assert "manifest.json" in str(err.value)


def test_a_folder_without_rounds_loads_its_final_models(rounds12, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(rounds12[0], models)
    manifest = json.loads((models / "manifest.json").read_text())
    del manifest["rounds"]                      # trained before rounds were recorded
    (models / "manifest.json").write_text(json.dumps(manifest))
    assert ModelDir(models).rounds() == ()
    assert _components(load_model_dir(models)[0]) == {2}
    with pytest.raises(UsageError, match="no round of 1 .*records no rounds"):
        load_model_dir(models, mixtures=1)


def test_a_missing_round_file_is_a_clear_error(rounds12, tmp_path):
    models = tmp_path / "models"
    shutil.copytree(rounds12[0], models)
    os.remove(models / "hmm1" / "hmmdefs")
    with pytest.raises(UsageError, match=r"the model file hmm1/hmmdefs of the round of 1 "
                                         r"component\(s\) is missing"):
        ModelDir(models).load(mixtures=1)


# ------------------------------------------ the shrinkage tuner on mixtures
def test_fold_re_estimates_each_component_from_its_share_of_the_frames():
    # two well-separated clusters, one per component (seed 5)
    rng = np.random.default_rng(5)
    a = rng.normal([0.0, 0.0], 1.0, size=(400, 2))
    b = rng.normal([20.0, -20.0], 2.0, size=(200, 2))
    trained = [Mixture(0.6, Gaussian.from_covariance(np.array([0.5, 0.5]), np.eye(2))),
               Mixture(0.4, Gaussian.from_covariance(np.array([19.0, -19.0]), 4 * np.eye(2)))]
    fold = _fold_components(trained, list(np.vstack([a, b])), need=3)
    assert [m.weight for m in fold] == [0.6, 0.4]
    np.testing.assert_allclose(fold[0].gaussian.mean, a.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(fold[1].gaussian.mean, b.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(fold[1].gaussian.covariance(),
                               np.cov(b, rowvar=False) + np.diag(1e-3 * np.full(2, 4.0)),
                               rtol=1e-6)
    # a component with too small a share keeps its trained Gaussian
    few = _fold_components(trained, list(a), need=3)
    assert few[1].gaussian is trained[1].gaussian
    assert _fold_components(trained, [], need=3)[0].gaussian is trained[0].gaussian
    # a defunct component (weight 0, a diagonal placeholder) takes no frame
    defunct = [*trained, Mixture(0.0, Gaussian.diagonal(np.zeros(2), np.ones(2)))]
    fold = _fold_components(defunct, list(np.vstack([a, b])), need=3)
    assert fold[2].gaussian is defunct[2].gaussian and fold[2].weight == 0.0
    np.testing.assert_allclose(fold[1].gaussian.mean, b.mean(axis=0), atol=1e-9)


def test_train_cli_grows_full_mixtures_and_tunes_the_final_round(tiny, tmp_path):
    models = tmp_path / "models"
    result = CliRunner().invoke(cli, [
        "-q", "train", str(tiny.corpus), "-o", str(models), "--iterations", "1",
        "--mixtures", "1,2", "--config", str(_tiny_recipe(tmp_path))])
    assert result.exit_code == 0, result.output
    folder = ModelDir(models)
    assert [r.mixtures for r in folder.rounds()] == [1, 2]
    # the shrinkage was chosen on the final (2-component) models
    tuning = json.loads((models / "tuning.json").read_text())
    stamp = json.loads((models / ".stamps" / "tune.json").read_text())
    assert stamp["key"] == train_module._Stages(folder).key(
        "tune", [list(train_module.SHRINKAGE_GRID), "calibration_prior"],
        [str(models / "mix2" / "hmmdefs")] + [
            os.path.abspath(folder.manifest().param_path(tiny.corpus, f))
            for f in folder.manifest().takes_of("train")])
    assert folder.manifest().extra["tuning"]["shrinkage"] == tuning["shrinkage"]
    # reconstruct and evaluate take a round
    take = tiny.takes("test")[0]
    for n in ("1", "2"):
        out = tmp_path / f"rec{n}.bvh"
        result = CliRunner().invoke(cli, ["-q", "reconstruct", str(models),
                                          str(tiny.bvh(take)), "-o", str(out),
                                          "--mixtures", n])
        assert result.exit_code == 0, result.output
        assert out.is_file()
    result = CliRunner().invoke(cli, ["reconstruct", str(models), str(tiny.bvh(take)),
                                      "-o", str(tmp_path / "x.bvh"), "--mixtures", "4"])
    assert result.exit_code == 1
    assert "no round of 4 mixture component(s) per state; it has the rounds 1, 2" in \
        result.output
    result = CliRunner().invoke(cli, ["evaluate", "--help"])
    assert "--mixtures N" in result.output


def _tiny_recipe(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text("[train]\nhinit_iterations = 3\nhrest_iterations = 3\n")
    return path


def test_train_cli_refuses_bad_mixtures(tiny, tmp_path):
    result = CliRunner().invoke(cli, ["train", str(tiny.corpus), "-o", str(tmp_path / "m"),
                                      "--mixtures", "1,two"])
    assert result.exit_code == 2
    assert "expected whole numbers separated by commas, got '1,two'" in result.output
    result = CliRunner().invoke(cli, ["train", str(tiny.corpus), "-o", str(tmp_path / "m"),
                                      "--mixtures", "1,4,2"])
    assert result.exit_code == 1
    assert "mixtures must be increasing, got 2 after 4 at position 3" in result.output


# ------------------------------------------------------ with HTK's own tools
needs_htk = pytest.mark.skipif(shutil.which("HERest") is None and not os.environ.get("HTK_BIN"),
                               reason="HTK's tools are not installed (not on PATH, no HTK_BIN)")

#: HERest on mixture states against HTK, each stage from HTK's previous file:
#: the issue's parity tolerances (means of the global std, (co)variances
#: relative, weights and transitions absolute).  Measured on this corpus
#: (rounds of 2 and 4 components, 2 iterations each): means 5.2e-5,
#: variances 2.5e-4 (a 4-component state's variance of 1.6% of the global
#: one), weights 8.3e-6, transitions 5.1e-6.
HERE_MEAN_ATOL = 1e-4
HERE_VAR_RTOL = 1e-3
HERE_WEIGHT_ATOL = 1e-4
HERE_TRANS_ATOL = 1e-4
#: The whole recipe run by each backend on its own, the differences of every
#: stage carried through HInit, HRest and five HERest passes (EM amplifies
#: them as the components multiply).  Measured at 1, 2 and 4 components:
#: means 9.2e-6, 3.8e-5, 3.5e-4; variances 3.2e-5, 5.0e-4, 1.9e-3; weights
#: 0, 8.8e-6, 4.3e-5; transitions 4.8e-6, 4.5e-6, 5.1e-6.
CHAIN_MEAN_ATOL = 1e-3
CHAIN_VAR_RTOL = 1e-2
CHAIN_WEIGHT_ATOL = 2e-4
CHAIN_TRANS_ATOL = 2e-5


@pytest.fixture(scope="module")
def htk_rounds(tmp_path_factory):
    root = tmp_path_factory.mktemp("htk_rounds")
    prepare_synthetic(root / "corpus", ["normal", "proud"], 2, seed=3, seconds=4.0,
                      config=PrepareConfig(joints=("Spine", "LeftArm", "RightArm", "LeftUpLeg",
                                                   "LeftLeg", "RightUpLeg", "RightLeg"),
                                           test_pattern="*_002"))
    reports = {}
    for backend in ("gaitkit", "htk"):
        config = load_config(overrides={"train": {
            "herest_iterations": 1, "hinit_iterations": 2, "hrest_iterations": 2,
            "covariance": "diag", "backend": backend, "mixtures": [1, 2, 4],
            "mixture_iterations": 2}})
        reports[backend] = train_models(root / "corpus", root / backend, config)
    return root, reports


def _max_differences(a, b, std):
    mean = var = weight = trans = 0.0
    for name in b.names:
        trans = max(trans, float(np.abs(a[name].trans_mat - b[name].trans_mat).max()))
        for sa, sb in zip(a[name].states, b[name].states):
            ma, mb = sa.streams[0].mixtures, sb.streams[0].mixtures
            assert len(ma) == len(mb)
            for x, y in zip(ma, mb):
                weight = max(weight, abs(x.weight - y.weight))
                mean = max(mean, float((np.abs(x.gaussian.mean - y.gaussian.mean) / std).max()))
                var = max(var, float((np.abs(x.gaussian.variance - y.gaussian.variance)
                                      / y.gaussian.variance).max()))
    return mean, var, weight, trans


def _logged_argv(log, folder, name):
    """The command line HTK's tool ran (its -A echo), with the round's temporary
    folder where it is now."""
    with open(log, encoding="utf-8") as f:
        first = f.readline().split()
    return [a.replace(f".{name}.partial", name) for a in first[1:]]


@needs_htk
def test_real_htk_runs_the_same_rounds(htk_rounds):
    root, reports = htk_rounds
    assert reports["htk"]["backend"] == "htk"
    ours, theirs = ModelDir(root / "gaitkit"), ModelDir(root / "htk")
    assert [r.mixtures for r in theirs.rounds()] == [1, 2, 4]
    log = (root / "htk" / "mix4" / "hmm2" / "herest.log").read_text()
    assert "HERest -A -D -T 1 -C " in log.splitlines()[0]
    assert _components(theirs.model_set()) == {4}
    # the log prob per frame of every round to HERest's printed digits
    for a, b in zip(ours.rounds(), theirs.rounds()):
        assert a.log_prob_per_frame == pytest.approx(b.log_prob_per_frame, rel=1e-6)
    std = theirs.train_stats().std
    for n in (1, 2, 4):
        mean, var, weight, trans = _max_differences(ours.model_set(n), theirs.model_set(n), std)
        assert mean <= CHAIN_MEAN_ATOL and var <= CHAIN_VAR_RTOL, (n, mean, var)
        assert weight <= CHAIN_WEIGHT_ATOL and trans <= CHAIN_TRANS_ATOL, (n, weight, trans)


@needs_htk
def test_each_round_from_htks_previous_file(htk_rounds, tmp_path):
    """gaitkit's HHEd and HERest with the command lines HTK ran in the rounds, each
    from HTK's previous file: MU byte for byte, HERest within its tolerances."""
    root, _ = htk_rounds
    folder = ModelDir(root / "htk")
    std = folder.train_stats().std
    for n in (2, 4):
        name = f"mix{n}"
        argv = _logged_argv(os.path.join(folder.round_dir(n), "hmm0", "hhed.log"), folder, name)
        options = dataclasses.replace(HHEdOptions.from_argv(argv),
                                      out_file=str(tmp_path / f"{name}_hhed"))
        hhed.run(options, out=io.StringIO())
        with open(os.path.join(folder.round_dir(n), "hmm0", "hmmdefs"), "rb") as f:
            assert (tmp_path / f"{name}_hhed").read_bytes() == f.read()
        for i in (1, 2):
            log = os.path.join(folder.round_dir(n), f"hmm{i}", "herest.log")
            out = tmp_path / f"{name}_hmm{i}"
            out.mkdir()
            options = dataclasses.replace(HERestOptions.from_argv(_logged_argv(log, folder,
                                                                               name)),
                                          out_dir=str(out), stats_file=str(out / "stats"))
            herest.run(options, out=io.StringIO())
            theirs = read_mmf([os.path.join(folder.round_dir(n), f"hmm{i}", "hmmdefs")])
            mean, var, weight, trans = _max_differences(read_mmf([out / "hmmdefs"]), theirs,
                                                        std)
            assert mean <= HERE_MEAN_ATOL and var <= HERE_VAR_RTOL, (n, i, mean, var)
            assert weight <= HERE_WEIGHT_ATOL and trans <= HERE_TRANS_ATOL, (n, i, weight,
                                                                             trans)
