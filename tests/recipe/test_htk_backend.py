"""The recipe's HTK backend: HTK command lines run as separate programs.

HTK itself is not installed here, so these tests put stand-ins named like
HTK's tools (``HCompV``, ``HERest``, ...) into ``$HTK_BIN``; each runs
gaitkit's mirror of that tool in a new process with the same command
line.  This checks what the backend owns: that the recipe writes command
lines HTK's tools take (switches, file arguments, ``-M`` folders), finds
the tools, runs them and reads back their files.  A test that runs the real
HTK tools follows; it skips where they are not on PATH.
"""
import os
import shutil
import stat
import sys

import numpy as np
import pytest

from gaitkit.errors import UsageError
from gaitkit.htk.mmf import read_mmf
from gaitkit.recipe.config import load_config
from gaitkit.recipe.decode import decode_corpus
from gaitkit.recipe.prepare import PrepareConfig, prepare_synthetic
from gaitkit.recipe.synthesise import synthesise_labels
from gaitkit.recipe.train import Backend, find_htk_tool, train_models

JOINTS = ("Spine", "LeftArm", "RightArm", "LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg")
TOOLS = {"HCompV": "hcompv", "HInit": "hinit", "HRest": "hrest", "HHEd": "hhed",
         "HERest": "herest", "HVite": "hvite", "HMGenS": "hmgens"}
HPARSE = """import sys
from gaitkit.htk.grammar import compile_grammar, read_grammar
from gaitkit.htk.lattice import write_lattice
args = [a for a in sys.argv[1:] if not a.startswith("-") and a not in ("1",)]
write_lattice(args[1], compile_grammar(read_grammar(args[0])))
"""


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("htk_backend")
    prepare_synthetic(root / "corpus", ["normal", "proud"], 2, seed=3, seconds=4.0,
                      config=PrepareConfig(joints=JOINTS, test_pattern="*_002"))
    return root


@pytest.fixture
def fake_htk(tmp_path, monkeypatch):
    """A folder of stand-ins for HTK's tools, as $HTK_BIN."""
    bindir = tmp_path / "htkbin"
    bindir.mkdir()
    for name, tool in TOOLS.items():
        script = bindir / name
        script.write_text(f"#!/bin/sh\nexec '{sys.executable}' -m gaitkit.cli.main {tool} \"$@\"\n")
        script.chmod(script.stat().st_mode | stat.S_IEXEC)
    hparse = bindir / "HParse"
    (bindir / "hparse.py").write_text(HPARSE)
    hparse.write_text(f"#!/bin/sh\nexec '{sys.executable}' '{bindir / 'hparse.py'}' \"$@\"\n")
    hparse.chmod(hparse.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setenv("HTK_BIN", str(bindir))
    return bindir


def _config():
    return load_config(overrides={"train": {"herest_iterations": 1, "hinit_iterations": 2,
                                            "hrest_iterations": 2, "covariance": "diag"}})


def test_missing_htk_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("HTK_BIN", str(tmp_path))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(UsageError, match="HTK's HERest was not found .*HTK_BIN="):
        find_htk_tool("herest")
    with pytest.raises(UsageError, match="HCompV was not found"):
        Backend("htk")


def test_htk_backend_trains_the_same_models(corpus, fake_htk):
    cfg = _config()
    train_models(corpus / "corpus", corpus / "models_gaitkit", cfg)
    cfg["train"]["backend"] = "htk"
    report = train_models(corpus / "corpus", corpus / "models_htk", cfg)
    assert report["backend"] == "htk"
    # every stage ran as a separate program and left its log
    log = (corpus / "models_htk" / "hmm1" / "herest.log").read_text()
    assert log.startswith("HERest -A -D -T 1 -C ")
    a = read_mmf([corpus / "models_gaitkit" / "hmmdefs"])
    b = read_mmf([corpus / "models_htk" / "hmmdefs"])
    for name in ("L", "R"):
        np.testing.assert_array_equal(a[name].trans_mat, b[name].trans_mat)
        for sa, sb in zip(a[name].states, b[name].states):
            np.testing.assert_array_equal(sa.gaussian.mean, sb.gaussian.mean)
            np.testing.assert_array_equal(sa.gaussian.variance, sb.gaussian.variance)


def test_htk_backend_runs_the_mixture_rounds_with_the_same_command_lines(corpus, fake_htk):
    cfg = _config()
    cfg["train"]["mixtures"] = [1, 2]
    train_models(corpus / "corpus", corpus / "mix_gaitkit", cfg)
    cfg["train"]["backend"] = "htk"
    train_models(corpus / "corpus", corpus / "mix_htk", cfg)
    for log in ("hmm0/hhed.log", "hmm1/herest.log"):
        ran = (corpus / "mix_htk" / "mix2" / log).read_text().splitlines()[0]
        assert ran.startswith(("HHEd -A -D -T 1 -H ", "HERest -A -D -T 1 -C "))
        # the same command line as the gaitkit backend's, in its own folder
        assert ran.replace("mix_htk", "mix_gaitkit") == \
            (corpus / "mix_gaitkit" / "mix2" / log).read_text().splitlines()[0]
    assert (corpus / "mix_htk" / "mix2" / "hmm0" / "hmmdefs").read_bytes().replace(
        b"mix_htk", b"mix_gaitkit") == \
        (corpus / "mix_gaitkit" / "mix2" / "hmm0" / "hmmdefs").read_bytes()
    a = read_mmf([corpus / "mix_gaitkit" / "hmmdefs"])
    b = read_mmf([corpus / "mix_htk" / "hmmdefs"])
    for name in ("L", "R"):
        np.testing.assert_array_equal(a[name].trans_mat, b[name].trans_mat)
        for sa, sb in zip(a[name].states, b[name].states):
            ma, mb = sa.streams[0].mixtures, sb.streams[0].mixtures
            assert len(ma) == len(mb) == 2
            for x, y in zip(ma, mb):
                assert x.weight == y.weight
                np.testing.assert_array_equal(x.gaussian.mean, y.gaussian.mean)
                np.testing.assert_array_equal(x.gaussian.variance, y.gaussian.variance)


def test_htk_backend_decodes_with_hparse_and_hvite(corpus, fake_htk):
    models = corpus / "models_gaitkit"
    if not (models / "hmmdefs").exists():
        train_models(corpus / "corpus", models, _config())
    ours = decode_corpus(models, corpus / "corpus", strategy="offline", mask="all",
                         network="grammar")
    theirs = decode_corpus(models, corpus / "corpus", strategy="offline", mask="all",
                           network="grammar", backend="htk", work_dir=corpus / "hvite")
    assert (corpus / "hvite" / "hvite.log").read_text().startswith("HVite -A -D -T 1 -f ")
    assert theirs["frame_agreement"] == ours["frame_agreement"] == 1.0
    assert theirs["percent_correct"] == ours["percent_correct"]


def test_htk_backend_refuses_online_decoding(corpus, fake_htk):
    with pytest.raises(UsageError, match="HTK has no online decoder"):
        decode_corpus(corpus / "models_gaitkit", corpus / "corpus", strategy="viterbi",
                      backend="htk")


def test_htk_backend_synthesises_with_hmgens(corpus, fake_htk, tmp_path):
    models = corpus / "models_gaitkit"
    if not (models / "hmmdefs").exists():
        train_models(corpus / "corpus", models, _config())
    ours = synthesise_labels(models, list("LRLR"), tmp_path / "ours")
    theirs = synthesise_labels(models, list("LRLR"), tmp_path / "theirs", backend="htk")
    assert theirs["frames"] == ours["frames"]
    from gaitkit.htk.param import read_param
    np.testing.assert_allclose(read_param(tmp_path / "theirs.htk").data,
                               read_param(tmp_path / "ours.htk").data, rtol=1e-5, atol=1e-6)


@pytest.mark.skipif(shutil.which("HERest") is None and not os.environ.get("HTK_BIN"),
                    reason="HTK's tools are not installed (not on PATH, no HTK_BIN)")
def test_real_htk_trains_models_gaitkit_reads(corpus):
    cfg = _config()
    cfg["train"]["backend"] = "htk"
    train_models(corpus / "corpus", corpus / "models_real_htk", cfg)
    ms = read_mmf([corpus / "models_real_htk" / "hmmdefs"])
    assert ms.names == ["L", "R"]
