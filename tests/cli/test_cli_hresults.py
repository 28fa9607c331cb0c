"""``gaitkit hresults`` (click's CliRunner) on a recognised take with an error."""
from __future__ import annotations

from click.testing import CliRunner

from gaitkit.cli.hresults import hresults


def test_hresults_command_on_an_erroneous_take(tmp_path, fixtures_dir, monkeypatch):
    monkeypatch.chdir(fixtures_dir / "decode")
    rec = tmp_path / "rec.mlf"
    rec.write_text('#!MLF!#\n"param/USER_D_A/dataset-1_walk_giant_002.rec"\n'
                   "L\nR\nR\nL\nR\nL\nR\nL\n.\n")
    r = CliRunner().invoke(hresults, ["-f", "-I", "labels/test_ref.mlf",
                                      "lists/models.list", str(rec)])
    assert r.exit_code == 0, r.output
    # the reference is L R L R L R L R L: one R L pair recognised as R only
    assert "dataset-1_walk_giant_002.rec:   88.89( 88.89)  [H=   8, D=  1, S=  0, I=  0, N=  9]" \
        in r.output
    assert "WORD: %Corr=88.89, Acc=88.89 [H=8, D=1, S=0, I=0, N=9]" in r.output
