"""HVite and the online decoder's scorer on mixture states (log-sum-exp over the live components, HTK's float32
arithmetic), against HTK 3.4.1's HVite on the HERest outputs of
tests/fixtures/hhed (its commands.sh)."""
import numpy as np
import pytest
from click.testing import CliRunner

from gaitkit.cli.hvite import hvite
from gaitkit.decode.viterbi import StateScorer
from gaitkit.hmm.gaussian import marginal
from gaitkit.htk.label import read_mlf
from gaitkit.htk.mmf import read_mmf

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


def test_masked_scoring_of_a_mixture_state_is_the_mixture_of_component_marginals(fixtures_dir):
    """The online decoder's scorer (StateScorer with observed dimensions)."""
    ms = read_mmf(fixtures_dir / "hhed/diag/mix4_herest/hmmdefs")
    pdfs = [st for hmm in ms for st in hmm.states]
    rng = np.random.default_rng(17)          # seed 17
    dims = np.sort(rng.choice(ms.options.vec_size, size=20, replace=False))
    x = np.stack([m.gaussian.mean for m in pdfs[0].streams[0].mixtures])[:, dims] \
        + 0.01 * rng.standard_normal((4, dims.size))
    got = StateScorer(pdfs, ms.options.stream_widths, dims=dims).log_output(x)
    for p, state in enumerate(pdfs):
        terms = [np.log(m.weight) + marginal(m.gaussian, dims).log_likelihood(x)
                 for m in state.streams[0].mixtures]
        np.testing.assert_allclose(got[:, p], np.logaddexp.reduce(terms, axis=0),
                                   rtol=1e-10, atol=1e-8)
