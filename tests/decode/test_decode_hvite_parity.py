"""HVite / HResults parity on the HTK reference outputs (tests/fixtures/decode).

The reference MLFs were made by HTK 3.4.1's HVite from the same files (see
tests/fixtures/decode/README.md); we require the same label sequences, the
same boundaries (to the 100 ns unit: HVite's float32 state durations
included), the same state alignments, and scores within 1e-3 per frame.
"""
import re

import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.hresults import hresults
from gaitkit.cli.hvite import hvite
from gaitkit.htk.label import read_mlf

P = 333333
MODELS = {"diag": "diag/hmm4/hmmdefs", "full": "full/hmm3/hmmdefs"}
RUNS = {
    "steps": ["-w", "lists/wdnet"],
    "states": ["-f", "-w", "lists/wdnet"],
    "align_states": ["-a", "-f", "-I", "labels/test_ref.mlf"],
}


@pytest.fixture
def decode_dir(fixtures_dir, monkeypatch):
    root = fixtures_dir / "decode"
    monkeypatch.chdir(root)
    return root


def run_hvite(out, flavour, kind):
    argv = ["-T", "1", "-H", MODELS[flavour], "-S", "lists/test.scp", "-i", str(out),
            *RUNS[kind], "lists/dict", "lists/models.list"]
    result = CliRunner().invoke(hvite, argv)
    assert result.exit_code == 0, result.output
    return result.output


def compare(ours, theirs):
    """Max per-frame score difference; asserts everything else is identical."""
    a, b = read_mlf(ours).immediate(), read_mlf(theirs).immediate()
    assert list(a) == list(b)
    worst = 0.0
    for name in a:
        la, lb = a[name].labels, b[name].labels
        assert [(x.start, x.end, x.name, [y.name for y in x.aux]) for x in la] == \
               [(x.start, x.end, x.name, [y.name for y in x.aux]) for x in lb]
        for x, y in zip(la, lb):
            frames = round((x.end - x.start) / P)
            worst = max(worst, abs(x.score - y.score) / frames)
    return worst


@pytest.mark.parametrize("flavour", ["diag", "full"])
@pytest.mark.parametrize("kind", ["steps", "states", "align_states"])
def test_hvite_reproduces_htk(decode_dir, tmp_path, flavour, kind):
    out = tmp_path / f"{kind}.mlf"
    run_hvite(out, flavour, kind)
    worst = compare(out, decode_dir / flavour / "hvite" / f"{kind}.mlf")
    assert worst < 1e-3


@pytest.mark.parametrize("flavour", ["diag", "full"])
@pytest.mark.parametrize("log", ["steps.log", "states.log", "align.log"])
def test_hvite_trace_matches_htk_log(decode_dir, tmp_path, flavour, log):
    """The HTK log's own command line, rerun: the same -A -D -T 1 output."""
    theirs = (decode_dir / flavour / "hvite" / log).read_text().splitlines()
    ours = run_hvite_argv(tmp_path, theirs[0].split()[1:])
    assert len(ours) == len(theirs)
    for a, b in zip(ours, theirs):
        if "==" not in a:
            assert a == b
            continue
        # words and frame count exactly; the log prob per frame (4 decimals)
        # and the total (1 decimal) to their printed precision, a rounding
        # boundary apart at most; not HVite's active-model count "(Act=...)"
        wa = re.match(r"(.*)\[(\d+) frames\] (\S+) \[Ac=(\S+) LM=(\S+)\]", a).groups()
        wb = re.match(r"(.*)\[(\d+) frames\] (\S+) \[Ac=(\S+) LM=(\S+)\]", b).groups()
        assert wa[:2] == wb[:2]
        assert float(wa[2]) == pytest.approx(float(wb[2]), abs=1.5e-4)
        assert float(wa[3]) == pytest.approx(float(wb[3]), abs=0.15)
        assert wa[4] == wb[4]


def run_hvite_argv(tmp_path, argv):
    """Run with -i redirected to tmp_path, return the output lines with the
    command line echoed as given."""
    k = argv.index("-i")
    real = list(argv)
    real[k + 1] = str(tmp_path / "out.mlf")
    result = CliRunner().invoke(hvite, real)
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    lines[0] = "HVite " + " ".join(argv) + " "
    return lines


@pytest.mark.parametrize("flavour", ["diag", "full"])
def test_hresults_reproduces_htk(decode_dir, flavour):
    argv = ["-A", "-D", "-T", "1", "-I", "labels/test_ref.mlf", "lists/models.list",
            f"{flavour}/hvite/steps.mlf"]
    result = CliRunner().invoke(hresults, argv)
    assert result.exit_code == 0, result.output
    expected = (decode_dir / flavour / "hvite" / "hresults.txt").read_text()
    strip = lambda text: [l for l in text.splitlines() if not l.startswith("  Date: ")]
    assert strip(result.output) == strip(expected)


def test_float64_scores_stay_close_for_diagonal_models(decode_dir, tmp_path):
    """The library's default float64 arithmetic, not HTK's float32 emulation."""
    from gaitkit.decode.network import from_lattice
    from gaitkit.decode.viterbi import decode, transcription_labels
    from gaitkit.htk.label import Transcription, write_mlf
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.dictionary import read_dict
    from gaitkit.htk.lattice import read_lattice
    from gaitkit.htk.param import read_param
    ms = read_mmf(MODELS["diag"], hmm_list=["L", "R"])
    net = from_lattice(read_lattice("lists/wdnet"), read_dict("lists/dict"), ms)
    entries = {}
    for line in open("lists/test.scp"):
        path = line.strip()
        al = decode(net, read_param(path).data)
        entries[path[:-4] + ".rec"] = Transcription.from_labels(
            transcription_labels(al, P, states=True))
    write_mlf(tmp_path / "f64.mlf", entries)
    assert compare(tmp_path / "f64.mlf", decode_dir / "diag/hvite/states.mlf") < 1e-3


def test_hvite_label_files_and_model_level(decode_dir, tmp_path):
    """-l writes one label file per data file; -m -f puts model names on first states."""
    argv = ["-m", "-f", "-o", "N", "-l", str(tmp_path), "-H", MODELS["diag"], "-w",
            "lists/wdnet", "lists/dict", "lists/models.list",
            "param/USER_D_A/dataset-1_walk_giant_002.htk"]
    r = CliRunner().invoke(hvite, argv)
    assert r.exit_code == 0, r.output
    from gaitkit.htk.label import read_lab
    labs = read_lab(tmp_path / "dataset-1_walk_giant_002.rec").labels
    assert labs[0].name == "L[2]" and [a.name for a in labs[0].aux] == ["L", "L"]
    # -o N: per-frame scores, around the log prob per frame of the take
    assert all(100 < lab.score < 300 for lab in labs)


def test_hvite_beam_retry(decode_dir, tmp_path):
    """-t f i l: a beam that loses every path is widened until one survives; without
    i l the file gets no transcription and a warning (as HVite)."""
    base = ["-H", MODELS["diag"], "-w", "lists/wdnet", "lists/dict", "lists/models.list",
            "param/USER_D_A/dataset-1_walk_giant_002.htk",
            "param/USER_D_A/dataset-1_walk_old_002.htk"]
    r = CliRunner().invoke(hvite, ["-i", str(tmp_path / "a.mlf"),
                                   "-t", "0.5", *base])
    assert r.exit_code == 0, r.output
    assert "no tokens survived to the end of the network for " \
           "param/USER_D_A/dataset-1_walk_old_002.htk (beam 0.5)" in r.stderr
    assert list(read_mlf(tmp_path / "a.mlf").immediate()) == \
        ["param/USER_D_A/dataset-1_walk_giant_002.rec"]
    r = CliRunner().invoke(hvite, ["-T", "1", "-i", str(tmp_path / "b.mlf"),
                                   "-t", "0.5", "100", "1000", *base])
    assert r.exit_code == 0, r.output
    assert "Retrying with beam 100.5" in r.output
    ref = read_mlf(decode_dir / "diag/hvite/steps.mlf").immediate()
    got = read_mlf(tmp_path / "b.mlf").immediate()
    for name in got:
        assert [l.name for l in got[name].labels] == [l.name for l in ref[name].labels]


def test_hts_state_alignment(shared_htk, tmp_path, monkeypatch):
    """HVite -a -f on the HTS-style 36-dim USER models (../shared only)."""
    monkeypatch.chdir(shared_htk)
    out = tmp_path / "states.mlf"
    r = CliRunner().invoke(hvite, ["-a", "-f", "-H", "hts/hmm2/hmmdefs", "-S", "hts/test.scp",
                                   "-I", "labels/test_ref.mlf", "-i", str(out),
                                   "lists/dict", "lists/models.list"])
    assert r.exit_code == 0, r.output
    assert compare(out, shared_htk / "hts/align/states.mlf") < 1e-3


def test_hvite_converts_static_files_to_the_models_kind(shared_htk, tmp_path, monkeypatch):
    """USER files decoded with USER_D_A models: deltas added as HCopy adds them."""
    monkeypatch.chdir(shared_htk)
    out = tmp_path / "user.mlf"
    takes = [f"param/USER/dataset-1_walk_{t}_002.htk" for t in ("angry", "old")]
    r = CliRunner().invoke(hvite, ["-H", "diag/hmm4/hmmdefs", "-i", str(out), "-w",
                                   "lists/wdnet", "lists/dict", "lists/models.list", *takes])
    assert r.exit_code == 0, r.output
    ours = read_mlf(out).immediate()
    ref = read_mlf(shared_htk / "diag/hvite/steps.mlf").immediate()
    for name, trans in ours.items():
        theirs = ref[name.replace("param/USER/", "param/USER_D_A/")]
        assert [(l.start, l.end, l.name) for l in trans.labels] == \
               [(l.start, l.end, l.name) for l in theirs.labels]
        np.testing.assert_allclose([l.score for l in trans.labels],
                                   [l.score for l in theirs.labels], rtol=0, atol=1e-2)


@pytest.mark.parametrize("flavour", ["diag", "full"])
def test_online_decoder_with_unbounded_lag_is_the_offline_path_on_real_data(decode_dir,
                                                                            flavour):
    """All 63 dims observed, lag >= T: the online decisions are HVite's state path."""
    from gaitkit.decode.network import from_lattice
    from gaitkit.decode.online import OnlineDecoder
    from gaitkit.decode.viterbi import decode
    from gaitkit.htk.mmf import read_mmf
    from gaitkit.htk.dictionary import read_dict
    from gaitkit.htk.lattice import read_lattice
    from gaitkit.htk.param import read_param
    ms = read_mmf(MODELS[flavour], hmm_list=["L", "R"])
    net = from_lattice(read_lattice("lists/wdnet"), read_dict("lists/dict"), ms)
    x = read_param("param/USER_D_A/dataset-1_walk_old_002.htk").data
    offline = decode(net, x)
    dec = OnlineDecoder(net, strategy="fixed-lag", lag=len(x))
    assert all(dec.push(v) is None for v in x)
    got = dec.flush()
    np.testing.assert_array_equal([d.index for d in got], offline.states)
    # and it is HVite's state alignment
    ref = read_mlf(decode_dir / flavour / "hvite/states.mlf").immediate()
    labels = ref["param/USER_D_A/dataset-1_walk_old_002.rec"].labels
    expect = []
    for lab in labels:
        n = round((lab.end - lab.start) / P)
        expect += [lab.name] * n
    assert [f"{d.label}[{d.state}]" for d in got] == expect
