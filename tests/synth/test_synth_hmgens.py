"""HMGenS parity on the HTS reference outputs (tests/fixtures/synth).

The reference files are HMGenS's own (HTS 2.3alpha); gaitkit's outputs are
compared byte for byte where HMGenS writes binary, and within 1e-4
relative (the issue's bound) where it writes text; the trace log is
compared line for line except the command line.
"""
import numpy as np
import pytest

from gaitkit.cli.hmgens import run_hmgens as run
from gaitkit.errors import GaitkitError, UsageError
from gaitkit.htk.config import read_config
from gaitkit.htk.label import Label, find_labels, read_mlf
from gaitkit.htk.mmf import read_mmf
from gaitkit.synth import hmgens as H

TAKES = ["dataset-1_walk_angry_002", "dataset-1_walk_giant_002",
         "dataset-1_walk_old_002", "dataset-1_walk_sad_002"]


@pytest.fixture
def synth_dir(fixtures_dir, monkeypatch):
    d = fixtures_dir / "synth"
    monkeypatch.chdir(d)          # the HMGenS command lines use relative paths
    return d


def _run(argv, capsys):
    assert run(argv) == 0
    return capsys.readouterr().out


def _state_cmd(out_dir, *extra, takes=TAKES):
    return (["-A", "-D", "-T", "1", "-C", "hts/hmgens.cfg", *extra, "-s", "-c", "0", "-f", "333333",
             "-H", "hts/hmm2/hmmdefs", "-I", "hts/align/states.mlf", "-X", "rec", "-M", str(out_dir),
             "lists/models.list"] + [f"hts/cmp/{t}" for t in takes])


def _same_log(got, ref_path):
    ref = open(ref_path).read().splitlines()
    got = got.splitlines()
    assert got[0].startswith("HMGenS -A -D -T 1")
    assert got[1:] == ref[1:]


def test_state_durations_binary_is_byte_identical(synth_dir, tmp_path, capsys):
    log = _run(_state_cmd(tmp_path, "-B"), capsys)
    for t in TAKES:
        ref = synth_dir / "hts/gen_state_bin" / f"{t}.par"
        assert (tmp_path / f"{t}.par").read_bytes() == ref.read_bytes()
    _same_log(log, synth_dir / "hts/gen_state_bin/hmgens.log")


def test_state_durations_text_within_1e4(synth_dir, tmp_path, capsys):
    log = _run(_state_cmd(tmp_path), capsys)
    _same_log(log, synth_dir / "hts/gen_state/hmgens.log")
    t = "dataset-1_walk_giant_002"
    got_text = (tmp_path / f"{t}.par").read_text()
    ref_text = (synth_dir / "hts/gen_state" / f"{t}.par").read_text()
    got, ref = np.loadtxt(tmp_path / f"{t}.par"), np.loadtxt(synth_dir / "hts/gen_state" / f"{t}.par")
    assert got.shape == ref.shape == (183, 12)
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=0)
    assert got_text == ref_text          # in fact the same %e strings


def test_duration_models_byte_identical_with_dur_files(synth_dir, tmp_path, capsys):
    argv = ["-A", "-D", "-T", "1", "-C", "hts/hmgens.cfg", "-B", "-c", "0", "-f", "333333",
            "-H", "hts/hmm2/hmmdefs", "-N", "hts/dur/dur.mmf", "-I", "labels/test_ref.mlf",
            "-M", str(tmp_path), "lists/models.list", "lists/models.list"] + TAKES
    log = _run(argv, capsys)
    _same_log(log, synth_dir / "hts/gen_dur/hmgens.log")
    for t in TAKES:
        for ext in ("par", "dur"):
            ref = synth_dir / "hts/gen_dur" / f"{t}.{ext}"
            assert (tmp_path / f"{t}.{ext}").read_bytes() == ref.read_bytes()


def test_pdf_output_byte_identical(synth_dir, tmp_path, capsys):
    t = "dataset-1_walk_giant_002"
    log = _run(_state_cmd(tmp_path, "-B", "-p", takes=[t]), capsys)
    _same_log(log, synth_dir / "hts/gen_pdf/hmgens.log")
    for ext in ("par", "par_pdf"):
        ref = synth_dir / "hts/gen_pdf" / f"{t}.{ext}"
        assert (tmp_path / f"{t}.{ext}").read_bytes() == ref.read_bytes()
    pdf = np.fromfile(tmp_path / f"{t}.par_pdf", ">f4").reshape(-1, 72)
    assert np.all(pdf[[0, -1], 36 + 12:] == 0)     # deltas/accels dropped at both edges
    assert np.all(pdf[1:-1, 36:] > 0)


def test_library_float64_resolve_against_text(synth_dir):
    # The float64 MLPG re-solve from the text model, before float32 storage.
    ms = read_mmf(["hts/hmm2/hmmdefs"], hmm_list="lists/models.list")
    ps = H.pdf_streams_from_config(read_config(["hts/hmgens.cfg"], tool="HMGENS"),
                                   ms.options.stream_widths)
    mlf = read_mlf("hts/align/states.mlf")
    t = "dataset-1_walk_giant_002"
    labels = find_labels(f"hts/cmp/{t}", mlfs=[mlf], label_ext="rec").labels
    segs = H.durations_from_alignment(labels, ms, 333333)
    assert sum(s.n_frames for s in segs) == 183
    gen = H.generate(ms, segs, ps)
    ref = np.loadtxt(f"hts/gen_state/{t}.par")
    np.testing.assert_allclose(gen.parameters[0], ref, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(gen.log_prob / 183, -4.599889e+02, rtol=1e-6)


def test_default_frame_period_scales_durations(synth_dir):
    # Quirk 12: without -f the 333333 label times are read in 5 ms frames.
    ms = read_mmf(["hts/hmm2/hmmdefs"], hmm_list="lists/models.list")
    labels = find_labels("hts/cmp/dataset-1_walk_giant_002", mlfs=[read_mlf("hts/align/states.mlf")],
                         label_ext="rec").labels
    n_default = sum(s.n_frames for s in H.durations_from_alignment(labels, ms))
    assert n_default == int(labels[-1].end / 50000 + 0.5)
    assert n_default / 183 == pytest.approx(333333 / 50000, rel=1e-2)


def test_transition_durations_are_expected_state_durations(synth_dir):
    ms = read_mmf(["hts/hmm2/hmmdefs"], hmm_list="lists/models.list")
    segs = H.durations_from_transitions([Label(None, None, "L")], ms)
    a = np.diag(ms["L"].trans_mat)[1:-1]
    assert segs[0].states == [2, 3, 4, 5, 6]
    assert segs[0].durations == [max(1, int(1 / (1 - x) + 0.5)) for x in a]


def test_window_files_are_required():
    with pytest.raises(UsageError, match="window file names are not specified"):
        H.pdf_streams_from_config(None, (36,))


def test_bad_alignment_labels(synth_dir):
    ms = read_mmf(["hts/hmm2/hmmdefs"], hmm_list="lists/models.list")
    with pytest.raises(GaitkitError, match="first label has no model name"):
        H.durations_from_alignment([Label(0, 333333, "L[2]")], ms, 333333)
    with pytest.raises(GaitkitError, match="out of range"):
        H.durations_from_alignment([Label(0, 333333, "L[7]", aux=["L"])], ms, 333333)


def test_full_covariance_models_generate_like_diagonal_ones(synth_dir, tmp_path):
    # The same model with its variances held as a (diagonal) full inverse
    # covariance: HMGenS's full path must give the diagonal result.
    from gaitkit.hmm.model import Gaussian
    ms = read_mmf(["hts/hmm2/hmmdefs"], hmm_list="lists/models.list")
    full = ms.copy()
    for hmm in full:
        for st in hmm.states:
            mix = st.streams[0].mixtures[0]
            g = mix.gaussian
            var32 = g.variance.astype(np.float32).astype(np.float64)
            mix.gaussian = Gaussian.full(g.mean, np.diag((1.0 / var32).astype(np.float32)))
    ps = H.pdf_streams_from_config(read_config(["hts/hmgens.cfg"], tool="HMGENS"),
                                   ms.options.stream_widths)
    labels = find_labels("hts/cmp/dataset-1_walk_giant_002", mlfs=[read_mlf("hts/align/states.mlf")],
                         label_ext="rec").labels
    segs = H.durations_from_alignment(labels, ms, 333333)
    g_diag, g_full = H.generate(ms, segs, ps), H.generate(full, segs, ps)
    assert g_full.precisions[0].shape == (183, 36, 36)
    np.testing.assert_allclose(g_full.parameters[0], g_diag.parameters[0], rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.diagonal(g_full.precisions[0], axis1=1, axis2=2),
                                  g_diag.precisions[0])
    H.write_pdfs(tmp_path / "x.par_pdf", g_full.weighted_means[0], g_full.precisions[0], binary=True)
    assert (tmp_path / "x.par_pdf").stat().st_size == 183 * (36 + 36 * 37 // 2) * 4


def test_trace_2_prints_the_durations(synth_dir, tmp_path, capsys):
    t = "dataset-1_walk_old_002"
    argv = ["-T", "2", "-C", "hts/hmgens.cfg", "-B", "-f", "333333", "-H", "hts/hmm2/hmmdefs",
            "-N", "hts/dur/dur.mmf", "-I", "labels/test_ref.mlf", "-M", str(tmp_path),
            "lists/models.list", "lists/models.list", t]
    out = _run(argv, capsys)
    assert out == (synth_dir / "hts/gen_dur" / f"{t}.dur").read_text()
