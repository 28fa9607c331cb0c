"""HVite on mixture states (log-sum-exp over the live components, HTK's float32
arithmetic), against HTK 3.4.1's HVite on the HERest outputs of
tests/fixtures/hhed (its commands.sh)."""
import pytest
from click.testing import CliRunner

from gaitkit.cli.hvite import hvite
from gaitkit.htk.label import read_mlf

P = 333333
#: worst |score difference| per frame of a state segment; one-frame segments
#: of the full-covariance set differ by up to 2.7e-3 (HTK's float32 LAdd chain)
CASES = {"diag/mix4_herest/hmmdefs": ("diag/hvite_mix4/states.mlf", 1e-4),
         "full/mix2_herest_bin/hmmdefs": ("full/hvite_mix2/states.mlf", 5e-3)}


@pytest.mark.parametrize("models", sorted(CASES))
def test_hvite_state_alignment_of_mixture_models_matches_htk(fixtures_dir, tmp_path,
                                                             monkeypatch, models):
    hhed = fixtures_dir / "hhed"
    ref, tol = CASES[models]
    monkeypatch.chdir(fixtures_dir / "decode")
    out = tmp_path / "states.mlf"
    result = CliRunner().invoke(hvite, ["-T", "1", "-f", "-H", str(hhed / models),
                                        "-S", "lists/test.scp", "-i", str(out),
                                        "-w", "lists/wdnet", "lists/dict", "lists/models.list"])
    assert result.exit_code == 0, result.output
    ours, theirs = read_mlf(out).immediate(), read_mlf(hhed / ref).immediate()
    assert [n.rsplit("/", 1)[-1] for n in ours] == [n.rsplit("/", 1)[-1] for n in theirs]
    worst = 0.0
    for la, lb in zip(ours.values(), theirs.values()):
        assert [(x.start, x.end, x.name) for x in la.labels] == \
               [(x.start, x.end, x.name) for x in lb.labels]
        for x, y in zip(la.labels, lb.labels):
            worst = max(worst, abs(x.score - y.score) / round((x.end - x.start) / P))
    assert worst <= tol
