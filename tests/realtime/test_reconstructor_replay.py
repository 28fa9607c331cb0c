"""File replay computed a take at a time (Reconstructor.replay) against the
frame-by-frame stream (Reconstructor.run), and the batched pieces under it."""
import numpy as np
import pytest

from gaitkit.errors import GaitkitError
from gaitkit.synth.mlpg import solve_banded_many
from gaitkit.synth.reactive import WindowMLPG
from gaitkit.synth.windows import hts_windows, regression_windows

from test_reconstructor import loaded, make, take, tiny_model  # noqa: F401  (fixtures)

SEED = 20261213

OPTIONS = [
    pytest.param({}, id="paper"),
    pytest.param({"past": 5, "current": 3, "future": 2}, id="P5-C3-F2"),
    pytest.param({"past": 0}, id="P0"),
    pytest.param({"strategy": "fixed-lag", "lag": 2}, id="fixed-lag"),
    pytest.param({"strategy": "filter"}, id="filter"),
    pytest.param({"input_deltas": True, "calibration": "offset"}, id="deltas+offset"),
    pytest.param({"engine": "recursive", "calibration": "adaptive"}, id="recursive+adaptive"),
    pytest.param({"mapping": False}, id="no-mapping"),
    pytest.param({"assignment": "soft"}, id="soft (streams)"),
]


@pytest.mark.parametrize("options", OPTIONS)
def test_replay_gives_the_streamed_frames(loaded, take, options):
    rec = make(loaded, **options)
    streamed, frames = rec.run(take)
    result = rec.replay(take)
    assert result.push_seconds is None or options.get("assignment") == "soft"
    assert result.labels == [f.label for f in frames]
    np.testing.assert_array_equal(result.states, [f.state for f in frames])
    np.testing.assert_allclose(result.outputs, streamed, rtol=1e-9, atol=1e-12)
    with pytest.raises(GaitkitError, match="flushed"):
        rec.push(take[0])
    timed = rec.replay(take, timed=True)                    # the streamed path, timed
    np.testing.assert_array_equal(timed.outputs, streamed)
    assert timed.labels == result.labels
    assert timed.push_seconds.shape == (len(take) + 1,) and np.all(timed.push_seconds >= 0)
    stats = timed.stats(rec.frame_rate)
    assert stats["frames"] == len(take) and 0 < stats["median_us"] <= stats["p99_us"]
    assert stats["realtime_factor"] == pytest.approx(stats["replay_fps"] / rec.frame_rate)
    assert "median_us" not in result.stats(rec.frame_rate)


def test_replay_checks_its_input(loaded, take):
    rec = make(loaded)
    with pytest.raises(GaitkitError, match=r"shape \(T, 12\)"):
        rec.replay(take[:, :5])
    bad = take.copy()
    bad[7, 2] = np.nan
    with pytest.raises(GaitkitError, match="frame 7: input has NaN"):
        rec.replay(bad)


@pytest.mark.parametrize("kd", [1, 2, 8])
def test_solve_banded_many_matches_dense_solves(kd):
    rng = np.random.default_rng(SEED + kd)
    n, S = 13, 7
    dense = []
    ab = np.zeros((kd + 1, n, S))
    for s in range(S):
        a = rng.normal(size=(n, n))
        m = a @ a.T + n * np.eye(n)
        m = np.tril(np.triu(m, -kd), kd)                       # keep the band
        m += np.eye(n) * (np.abs(m).sum(1).max())               # diagonally dominant
        dense.append(m)
        for u in range(kd + 1):
            ab[u, :n - u, s] = np.diagonal(m, -u)
    rhs = rng.normal(size=(n, S))
    x = solve_banded_many(ab, rhs)
    for s in range(S):
        np.testing.assert_allclose(x[:, s], np.linalg.solve(dense[s], rhs[:, s]), rtol=1e-10)


def test_solve_banded_many_names_a_singular_system():
    ab = np.zeros((2, 4, 3))
    ab[0] = 1.0
    ab[0, 2, 1] = -1.0
    with pytest.raises(GaitkitError, match="system 1 is not positive definite at unknown 2"):
        solve_banded_many(ab, np.ones((4, 3)))


@pytest.mark.parametrize("windows", [hts_windows(), regression_windows(2, 2)],
                         ids=["hts", "regression"])
@pytest.mark.parametrize("pcf", [(20, 1, 0), (3, 2, 4), (0, 1, 0), (50, 1, 50)])
def test_window_engine_run_weighted_equals_pushing(windows, pcf):
    rng = np.random.default_rng(SEED)
    dim, T = 4, 37
    k = len(windows) * dim
    prec = np.exp(rng.normal(scale=2.0, size=(T, k)))          # four decades
    weighted = prec * rng.normal(size=(T, k))
    engine = WindowMLPG(windows, dim, *pcf)
    pushed = engine.reset() or np.concatenate(
        [engine.push_weighted(b, p) for b, p in zip(weighted, prec)] + [engine.flush()])
    np.testing.assert_allclose(engine.run_weighted(weighted, prec), pushed,
                               rtol=1e-9, atol=1e-12)


def test_viterbi_states_are_the_pushed_decisions(loaded, take):
    rec = make(loaded)
    dec = rec.decoder
    x = take[:, :]
    fast = dec.viterbi_states(x)
    dec.reset()
    np.testing.assert_array_equal(fast, [dec.push(row).index for row in x])


def test_viterbi_states_needs_the_viterbi_strategy(loaded, take):
    rec = make(loaded, strategy="filter")
    with pytest.raises(GaitkitError, match="decides as the 'viterbi' strategy"):
        rec.decoder.viterbi_states(take)
