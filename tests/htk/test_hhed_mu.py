"""HHEd's MU (mixture splitting) and item lists, checked against HTK's rules by hand."""
import numpy as np
import pytest

from gaitkit.errors import UsageError
from gaitkit.hmm.model import HMM, Gaussian, Mixture, ModelSet, Options, State, Stream
from gaitkit.htk.hhed import mix_up, run_hhed
from gaitkit.htk.hhed_items import Item, parse_item_list
from gaitkit.htk.mmf import read_mmf

F32 = np.float32


@pytest.fixture()
def diag(fixtures_dir):
    return read_mmf(fixtures_dir / "mmf/diag/hmm0/hmmdefs")


@pytest.fixture()
def tied(fixtures_dir):
    return read_mmf(fixtures_dir / "mmf/tied.mmf")


def _step(g):
    """HTK's perturbation: float32(sqrt(var) * 0.2f)."""
    return (np.sqrt(g.variance) * float(F32(0.2))).astype(F32)


def test_mu2_halves_weights_and_moves_means_by_a_fifth_sd(diag):
    old = [s.gaussian for _, _, s in diag.emitting_states()]
    before, after = mix_up(diag, 2, "{*.state[2-6].mix}")
    assert (before, after) == (10, 20)
    for g, (_, _, state) in zip(old, diag.emitting_states()):
        m1, m2 = state.streams[0].mixtures
        assert m1.weight == m2.weight == 0.5
        x = _step(g)
        np.testing.assert_array_equal(m1.gaussian.mean, (g.mean.astype(F32) + x).astype(float))
        np.testing.assert_array_equal(m2.gaussian.mean, (g.mean.astype(F32) - x).astype(float))
        np.testing.assert_array_equal(m1.gaussian.variance, g.variance)
        assert m1.gaussian.variance is not m2.gaussian.variance
        assert m1.gaussian.gconst == float(F32(g.compute_gconst()))


def test_mu3_splits_the_first_of_equal_heaviest(diag):
    g = diag["L"].states[0].gaussian
    mix_up(diag, 3, "{L.state[2].mix}")
    mixes = diag["L"].states[0].streams[0].mixtures
    assert [m.weight for m in mixes] == [0.25, 0.5, 0.25]
    x = _step(g)
    up = g.mean.astype(F32) + x
    np.testing.assert_array_equal(mixes[0].gaussian.mean, (up + x).astype(float))
    np.testing.assert_array_equal(mixes[1].gaussian.mean, (g.mean.astype(F32) - x).astype(float))
    np.testing.assert_array_equal(mixes[2].gaussian.mean, (up - x).astype(float))
    assert len(diag["R"].states[0].streams[0].mixtures) == 1


def test_mu_increment_and_no_mix_down(diag):
    mix_up(diag, 2, "{L.state[2].mix}")
    mix_up(diag, "+2", "{L.state[2].mix}")
    assert len(diag["L"].states[0].streams[0].mixtures) == 4
    mix_up(diag, 1, "{L.state[2].mix}")
    assert len(diag["L"].states[0].streams[0].mixtures) == 4


def test_mu_on_one_stream_and_shared_state_once(tied):
    shared = tied.macros["s"]["shared_state"]
    mix_up(tied, "+1", "{(A,B).state[2].stream[2].mix}")
    # state 2 of A and B is the same ~s: its stream 2 is split once, not twice
    assert len(shared.streams[1].mixtures) == 2
    assert len(shared.streams[0].mixtures) == 2
    mix_up(tied, 2, "{A.state[3].mix}")
    assert [len(s.mixtures) for s in tied["A"].states[1].streams] == [2, 2]


def test_mu_restores_defunct_components_first(tmp_path):
    mmf = tmp_path / "d.mmf"
    mmf.write_text("~o <VecSize> 1 <USER> <DiagC>\n~h \"A\" <BeginHMM> <NumStates> 3 <State> 2\n"
                   "<NumMixes> 2 <Mixture> 1 1.0 <Mean> 1 0.0 <Variance> 1 4.0\n"
                   "<TransP> 3 0 1 0 0 0.5 0.5 0 0 0 <EndHMM>\n")
    ms = read_mmf(mmf)
    mixes = ms["A"].states[0].streams[0].mixtures
    assert [m.weight for m in mixes] == [1.0, 0.0]
    mix_up(ms, 2, "{A.state[2].mix}")
    assert [m.weight for m in mixes] == [0.5, 0.5]
    assert [m.gaussian.mean[0] for m in mixes] == [float(F32(0.4)), float(F32(-0.4))]


def _many_states_set(tiny_first):
    """20 single-Gaussian states and one 2-component stream (for HTK's GCONST outlier rule)."""
    states = [State([Stream([Mixture(1.0, Gaussian.diagonal([0.0, 0.0], [1.0, 1.0]))])])
              for _ in range(20)]
    heavy_var = [1e-9, 1e-9] if tiny_first else [1.0, 1.0]
    special = State([Stream([Mixture(0.75, Gaussian.diagonal([0.0, 0.0], heavy_var)),
                             Mixture(0.25, Gaussian.diagonal([1.0, 1.0], [1.0, 1.0]))])])
    n = len(states) + 3
    trans = np.zeros((n, n))
    trans[0, 1] = 1.0
    for i in range(1, n - 1):
        trans[i, i] = trans[i, i + 1] = 0.5
    hmm = HMM("M", [special] + states, trans)
    return ModelSet(Options(vec_size=2, parm_kind="USER"), {"M": hmm})


@pytest.mark.parametrize("tiny_first, split", [(False, 0), (True, 1)])
def test_mu_avoids_components_with_outlying_small_gconst(tiny_first, split):
    ms = _many_states_set(tiny_first)
    mix_up(ms, 3, "{M.state[2].mix}")
    weights = [m.weight for m in ms["M"].states[0].streams[0].mixtures]
    expected = [0.75, 0.25]
    expected[split] /= 2
    assert weights == expected + [expected[split]]


def test_mu_through_an_edit_script(fixtures_dir, tmp_path):
    d = fixtures_dir / "mmf"
    script = tmp_path / "mu.hed"
    script.write_text("MU 2 {*.state[2-6].mix}\n")
    lines = []
    run_hhed([d / "diag/hmm0/hmmdefs"], script, d / "lists/models.list",
             out_file=tmp_path / "out", log=lines.append)
    assert " MU: Number of mixes increased from 10 to 20" in lines
    text = (tmp_path / "out").read_text()
    assert text.count("<NUMMIXES> 2\n") == 10
    assert text.count("<MIXTURE> 2 5.000000e-01\n") == 10
    assert len(read_mmf(tmp_path / "out")["R"].states[4].streams[0].mixtures) == 2


@pytest.mark.parametrize("target, items, message", [
    (2, "{*.state[2].mix[1]}", "MU needs stream items"),
    (2, "{X*.state[2].mix}", "no model matches 'X\\*'"),
    (2, "{L.state[9].mix}", "state 9 out of range"),
    (2, "{L.state[2-].mix}", "number or range expected"),
    (2, "{L.state[2].mix", "ends early"),
    (2, "{L.transP}", "MU needs stream items"),
    (2, "{L.dur}", ".state\\[...\\] or .transP expected"),
])
def test_mu_argument_errors(diag, target, items, message):
    with pytest.raises(UsageError, match=message):
        mix_up(diag, target, items)


def test_mu_script_argument_errors(fixtures_dir, tmp_path):
    d = fixtures_dir / "mmf"
    script = tmp_path / "bad.hed"
    script.write_text("MU x {*.state[2].mix}\n")
    with pytest.raises(UsageError, match=r"bad.hed:1: MU: mixture target must be a positive"):
        run_hhed([d / "diag/hmm0/hmmdefs"], script, d / "lists/models.list",
                 out_file=tmp_path / "o")


def test_item_lists(diag):
    assert parse_item_list("{L}", diag) == [Item("h", "L")]
    assert parse_item_list("{(L,R).state[2,4-5]}", diag) == [
        Item("s", "L", 2), Item("s", "L", 4), Item("s", "L", 5),
        Item("s", "R", 2), Item("s", "R", 4), Item("s", "R", 5)]
    assert parse_item_list("{?.state[3].mix[1], R.state[2].stream[1].mix}", diag) == [
        Item("m", "L", 3, 1, 1), Item("m", "R", 3, 1, 1), Item("p", "R", 2, 1)]
