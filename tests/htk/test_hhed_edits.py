"""HHEd's TI, AT/RT, SH and MU against the real HHEd (tests/fixtures/hhed/commands.sh)."""
import io

import numpy as np
import pytest

from gaitkit.errors import UsageError
from gaitkit.htk.hhed import HHEdOptions, edit_transitions, run, tie
from gaitkit.htk.hhed_items import parse_item_list
from gaitkit.htk.mmf import load_mmfs, read_mmf


def _run_hhed(fixtures_dir, tmp_path, mmf, script):
    """Run gaitkit's HHEd with -T 1; return (saved bytes, trace text)."""
    out = tmp_path / "hmmdefs"
    trace = io.StringIO()
    run(HHEdOptions(macro_files=(str(mmf),), out_file=str(out), trace=1,
                    edit_script=str(fixtures_dir / "hhed/edits" / script),
                    hmm_list=str(fixtures_dir / "mmf/lists/models.list")), out=trace)
    return out.read_bytes(), trace.getvalue()


def _trace_body(text):
    """The trace from the load summary to the end of the edits (no command line)."""
    return text[text.index("HHEd\n"):text.index("Edit Complete")]


@pytest.mark.parametrize("script, ref", [
    ("tie.hed", "diag/tie"),
    ("at.hed", "diag/at"),
    ("tie2.hed", "diag/tie2"),
])
def test_edits_match_hhed_byte_for_byte(fixtures_dir, tmp_path, script, ref):
    saved, trace = _run_hhed(fixtures_dir, tmp_path, fixtures_dir / "mmf/diag/hmm0/hmmdefs",
                             script)
    assert saved == (fixtures_dir / "hhed" / ref / "hmmdefs").read_bytes()
    htk_log = (fixtures_dir / "hhed" / ref / "hhed.log").read_text()
    assert _trace_body(trace) == _trace_body(htk_log)


@pytest.mark.parametrize("source, script, ref", [
    ("mmf/diag/hmm4/hmmdefs", "mu2.hed", "diag/mix2_hhed"),
    ("hhed/diag/mix2_herest/hmmdefs", "mu4.hed", "diag/mix4_hhed"),
])
def test_mu_after_herest_splits_the_heaviest_as_hhed(fixtures_dir, tmp_path, source, script,
                                                      ref):
    # from MU 4 on trained 2-component states the weights differ, so the
    # split order (heaviest first, split counts) decides the output
    saved, _ = _run_hhed(fixtures_dir, tmp_path, fixtures_dir / source, script)
    assert saved == (fixtures_dir / "hhed" / ref / "hmmdefs").read_bytes()


def test_mu_full_covariance_means_and_gconsts_match_hhed(fixtures_dir, tmp_path):
    saved, _ = _run_hhed(fixtures_dir, tmp_path, fixtures_dir / "mmf/full/hmm3_bin/hmmdefs",
                         "mu2.hed")
    lines = saved.decode().splitlines()
    # as `grep -A1 -e '<MEAN>' -e '<GCONST>'`: each match and the line after it
    keep = sorted({i + k for i, line in enumerate(lines)
                   if line.startswith(("<MEAN>", "<GCONST>")) for k in (0, 1)})
    picked = [lines[i] for i in keep if i < len(lines)]
    ref = (fixtures_dir / "hhed/full/mix2_hhed.means").read_text().splitlines()
    assert picked == ref


def test_tie_states_keeps_the_typical_state(fixtures_dir):
    loaded = load_mmfs([str(fixtures_dir / "mmf/diag/hmm0/hmmdefs")],
                       str(fixtures_dir / "mmf/lists/models.list"))
    ms = loaded.model_set
    gconsts = {n: ms[n].states[0].gaussian.gconst for n in ("L", "R")}
    widest = max(gconsts, key=gconsts.get)
    kept = ms[widest].states[0]
    tie(loaded, "st2", "{(L,R).state[2]}")
    assert ms["L"].states[0] is ms["R"].states[0] is kept
    assert ms.macros["s"]["st2"] is kept


def test_tie_means_averages_in_float32(fixtures_dir):
    loaded = load_mmfs([str(fixtures_dir / "mmf/diag/hmm0/hmmdefs")],
                       str(fixtures_dir / "mmf/lists/models.list"))
    ms = loaded.model_set
    a = ms["L"].states[2].gaussian.mean.astype(np.float32)
    b = ms["R"].states[2].gaussian.mean.astype(np.float32)
    tie(loaded, "mn", "{(L,R).state[4].mix[1].mean}")
    want = ((a + b) / np.float32(2)).astype(np.float32)
    np.testing.assert_array_equal(ms["L"].states[2].gaussian.mean, want.astype(float))
    assert ms["L"].states[2].gaussian.mean is ms["R"].states[2].gaussian.mean


def test_items_in_htk_order(fixtures_dir):
    ms = read_mmf(fixtures_dir / "mmf/diag/hmm0/hmmdefs")
    items = parse_item_list("{R.state[2-3],L.state[5]}", ms, htk_order=True)
    assert [(it.model, it.state) for it in items] == [("L", 5), ("R", 3), ("R", 2)]
    items = parse_item_list("{R.state[2-3],L.state[5]}", ms)
    assert [(it.model, it.state) for it in items] == [("R", 2), ("R", 3), ("L", 5)]


def test_rt_renormalises_the_row(fixtures_dir):
    ms = read_mmf(fixtures_dir / "mmf/diag/hmm0/hmmdefs")
    assert edit_transitions(ms, 2, 3, None, "{L.transP}") == 1
    row = ms["L"].trans_mat[1]
    assert row[2] == 0.0
    np.testing.assert_allclose(row.sum(), 1.0, atol=1e-6)


@pytest.mark.parametrize("line, message", [
    ("AT 2 9 0.1 {*.transP}", "to state 9 out of range 2..7"),
    ("AT 2 4 1.5 {*.transP}", "probability 1.5 out of range"),
    ("AT 2 4 x {*.transP}", "probability must be a number"),
    ("AT 2 4 {*.transP}", "AT needs AT i j prob"),
    ("RT 2 {*.transP}", "RT needs RT i j"),
    ("AT 2 4 0.1 {*.state[2]}", "AT/RT need transition items"),
    ("TI x {*.state[2].mix}", "gaitkit ties states"),
    ("TI x {(L,R).state[2],L.transP}", "gaitkit ties states"),
    ("TI", "TI needs a macro name"),
    ("CL {*.state[2]}", "HHEd command CL is not supported by gaitkit"),
    ("ZZ", "unknown HHEd command ZZ"),
])
def test_edit_errors_name_the_command(fixtures_dir, tmp_path, line, message):
    script = tmp_path / "edit.hed"
    script.write_text(line + "\n")
    with pytest.raises(UsageError, match=message):
        run(HHEdOptions(macro_files=(str(fixtures_dir / "mmf/diag/hmm0/hmmdefs"),),
                        out_file=str(tmp_path / "out"), edit_script=str(script),
                        hmm_list=str(fixtures_dir / "mmf/lists/models.list")),
            out=io.StringIO())
