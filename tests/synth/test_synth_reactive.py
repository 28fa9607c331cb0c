"""State queue and the reactive engines against batch MLPG (seeded)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.synth import _jit
from gaitkit.synth.mlpg import mlpg
from gaitkit.synth.queue import StateQueue
from gaitkit.synth.reactive import RecursiveFullMLPG, RecursiveMLPG, WindowMLPG
from gaitkit.synth.windows import hts_windows, regression_windows

SEED = 20261213


def smooth_models(T, D, nw, seed):
    """Means of a smooth walk-like trajectory with noise, random precisions."""
    rng = np.random.default_rng(seed)
    t = np.arange(T)[:, None]
    mu = np.sin(0.2 * t + rng.uniform(0, 6, size=(1, nw * D))) + 0.3 * rng.normal(size=(T, nw * D))
    prec = rng.uniform(0.5, 4.0, size=(T, nw * D))
    return mu, prec


# ------------------------------------------------------------------ queue

@settings(max_examples=40, deadline=None)
@given(st.integers(0, 6), st.integers(1, 3), st.integers(0, 4), st.integers(0, 60))
def test_queue_order_after_wraparound(P, C, F, n_push):
    q = StateQueue(P, C, F, dim=1, n_windows=2)
    for i in range(n_push):
        q.push(np.array([i, -i], float), np.array([1.0, 2.0]))
    n = min(n_push, P + C + F)
    win = q.window()
    assert len(win) == n
    assert win.means[:, 0].tolist() == list(range(n_push - n, n_push))
    assert win.start == n_push - n
    np.testing.assert_array_equal(win.weighted_means[:, 1], -2.0 * win.means[:, 0])


def test_queue_window_is_a_view_and_memory_is_constant():
    q = StateQueue(20, 1, 0, dim=24, n_windows=3)
    before = q.nbytes
    for i in range(1000):
        q.push(np.full(72, float(i)), np.ones(72))
        win = q.window()
        assert win.means.base is not None              # a view, no copy
    assert q.nbytes == before
    assert win.means[-1, 0] == 999.0 and win.means[0, 0] == 979.0


def test_queue_full_precisions_and_reset():
    q = StateQueue(1, 1, 0, dim=1, n_windows=2, full=True)
    P = np.array([[2.0, 1.0], [1.0, 3.0]])
    q.push(np.array([1.0, 1.0]), P)
    np.testing.assert_allclose(q.window().weighted_means[0], [3.0, 4.0])
    q.reset()
    assert len(q) == 0 and q.pushed == 0


def test_queue_rejects_bad_sizes():
    with pytest.raises(GaitkitError, match="current >= 1"):
        StateQueue(20, 0, 0, dim=1, n_windows=3)
    q = StateQueue(2, 1, 0, dim=1, n_windows=1)
    with pytest.raises(GaitkitError, match="holds 0 entries"):
        q.window(1)


# ---------------------------------------------------------------- engines

@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(2, 2)], ids=["hts", "regr"])
@pytest.mark.parametrize("covariance", ["diag", "full"])
@pytest.mark.parametrize("current", [1, 3])
def test_all_future_context_equals_batch(wins, covariance, current):
    # P and F at least the take's length: everything is solved at flush
    # over the whole take, which is batch MLPG.
    T, D = 37, 2
    mu, prec = smooth_models(T, D, len(wins), SEED)
    if covariance == "full":
        prec = np.stack([np.diag(p) for p in prec])
    eng = WindowMLPG(wins, D, past=T, current=current, future=T, covariance=covariance)
    out = eng.run(mu, prec)
    np.testing.assert_allclose(out, mlpg(mu, prec, wins), rtol=0, atol=1e-10)


def test_recursive_with_full_lag_equals_batch():
    T, D = 50, 3
    mu, prec = smooth_models(T, D, 3, SEED + 1)
    out = RecursiveMLPG(hts_windows(), D, future=T).run(mu, prec)
    np.testing.assert_allclose(out, mlpg(mu, prec), rtol=0, atol=1e-10)


def test_window_output_converges_to_batch_with_large_past_and_future():
    T, D = 200, 2
    mu, prec = smooth_models(T, D, 3, SEED + 2)
    ref = mlpg(mu, prec)
    errs = []
    for n in (2, 5, 10, 40):
        out = WindowMLPG(hts_windows(), D, past=n, current=1, future=n).run(mu, prec)
        errs.append(np.abs(out - ref).max())
    assert errs[-1] < 1e-6
    assert errs == sorted(errs, reverse=True)


def test_more_lookahead_is_closer_to_batch():
    T, D = 200, 2
    mu, prec = smooth_models(T, D, 3, SEED + 8)
    ref = mlpg(mu, prec)
    errs = [np.abs(WindowMLPG(hts_windows(), D, past=40, future=F).run(mu, prec) - ref).max()
            for F in (0, 2, 5, 10, 40)]
    assert errs == sorted(errs, reverse=True)
    assert errs[0] > 1e-2 and errs[-1] < 1e-6


@pytest.mark.parametrize("F", [0, 1, 3])
@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(2, 2)], ids=["hts", "regr"])
def test_recursive_equals_window_engine_with_long_past(F, wins):
    T, D = 80, 2
    mu, prec = smooth_models(T, D, len(wins), SEED + 3)
    a = WindowMLPG(wins, D, past=T, current=1, future=F).run(mu, prec)
    b = RecursiveMLPG(wins, D, future=F).run(mu, prec)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


def test_recursive_approximates_short_window_engine():
    T, D = 150, 2
    mu, prec = smooth_models(T, D, 3, SEED + 4)
    rec = RecursiveMLPG(hts_windows(), D).run(mu, prec)
    win20 = WindowMLPG(hts_windows(), D, past=20).run(mu, prec)
    np.testing.assert_allclose(win20, rec, rtol=0, atol=1e-6)


@pytest.mark.parametrize("C,F", [(1, 0), (3, 0), (2, 2), (4, 1)])
def test_every_frame_comes_out_once_in_order(C, F):
    T, D = 23, 1
    mu, prec = smooth_models(T, D, 3, SEED + 5)
    eng = WindowMLPG(hts_windows(), D, past=5, current=C, future=F)
    counts = []
    for m, p in zip(mu, prec):
        counts.append(eng.push(m, p).shape[0])
    counts.append(eng.flush().shape[0])
    assert sum(counts) == T
    assert set(counts[:-1]) <= {0, C}
    # the first block appears once C + F frames are in
    assert counts[C + F - 1] == C and sum(counts[:C + F - 1]) == 0


def test_zero_delay_default_outputs_the_frame_just_pushed():
    eng = WindowMLPG(hts_windows(), 2)
    assert (eng.past, eng.current, eng.future, eng.delay) == (20, 1, 0, 0)
    out = eng.push(np.zeros(6), np.ones(6))
    assert out.shape == (1, 2)


def test_push_weighted_equals_push():
    T, D = 30, 2
    mu, prec = smooth_models(T, D, 3, SEED + 6)
    for make in (lambda: WindowMLPG(hts_windows(), D, past=6, future=1),
                 lambda: RecursiveMLPG(hts_windows(), D, future=1)):
        e1, e2 = make(), make()
        a = np.concatenate([e1.push(m, p) for m, p in zip(mu, prec)] + [e1.flush()])
        b = np.concatenate([e2.push_weighted(m * p, p) for m, p in zip(mu, prec)] + [e2.flush()])
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_reset_starts_a_new_take():
    T, D = 20, 1
    mu, prec = smooth_models(T, D, 3, SEED + 7)
    eng = WindowMLPG(hts_windows(), D, past=4)
    first = eng.run(mu, prec)
    second = eng.run(mu, prec)
    np.testing.assert_array_equal(first, second)


def test_engines_keep_constant_memory():
    rng = np.random.default_rng(SEED + 9)
    win, rec = WindowMLPG(hts_windows(), 4, past=10), RecursiveMLPG(hts_windows(), 4, future=3)

    def held(e):
        arrays = [v for v in vars(e).values() if isinstance(v, np.ndarray)]
        if hasattr(e, "queue"):
            arrays += [v for v in vars(e.queue).values() if isinstance(v, np.ndarray)]
        return sum(a.nbytes for a in arrays)

    sizes = []
    for n in (10, 2000):
        for _ in range(n):
            m, p = rng.normal(size=12), rng.uniform(1, 2, size=12)
            win.push(m, p)
            rec.push(m, p)
        sizes.append((held(win), held(rec)))
    assert sizes[0] == sizes[1]


def test_recursive_needs_single_tap_static_window():
    with pytest.raises(GaitkitError, match="single-tap static first window"):
        RecursiveMLPG([[-0.5, 0.0, 0.5], [1.0]], 1)


def random_full_models(T, D, nw, seed):
    rng = np.random.default_rng(seed)
    K = nw * D
    mu = np.cumsum(rng.normal(size=(T, K)), axis=0) * 0.2
    a = rng.normal(size=(T, K, K))
    return mu, a @ a.transpose(0, 2, 1) / K + np.eye(K)


@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(2, 2)], ids=["hts", "regr"])
def test_recursive_full_with_full_lag_equals_batch(wins):
    T, D = 30, 2
    mu, P = random_full_models(T, D, len(wins), SEED + 10)
    out = RecursiveFullMLPG(wins, D, future=T).run(mu, P)
    np.testing.assert_allclose(out, mlpg(mu, P, wins), rtol=0, atol=1e-10)


@pytest.mark.parametrize("F", [0, 1, 4])
@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(2, 2)], ids=["hts", "regr"])
def test_recursive_full_equals_full_window_engine_with_long_past(F, wins):
    T, D = 40, 2
    mu, P = random_full_models(T, D, len(wins), SEED + 11)
    a = WindowMLPG(wins, D, past=T, future=F, covariance="full").run(mu, P)
    b = RecursiveFullMLPG(wins, D, future=F).run(mu, P)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    e = RecursiveFullMLPG(wins, D, future=F)
    c = np.concatenate([e.push_weighted(P[t] @ mu[t], P[t]) for t in range(T)] + [e.flush()])
    np.testing.assert_allclose(c, b, rtol=0, atol=1e-8)     # push_weighted agrees


class _RebuildEngine(WindowMLPG):
    """The window engine as it was first written: every window's full
    system solved from the queue (MLPGSystem's dense band, dpbsv), all
    frames, then the output ones picked."""

    def _solve(self, n_out, n_window):
        win = self.queue.window(n_window)
        c = self._system(n_window)._solve_diag(win.weighted_means, win.precisions)
        first = self.emitted - win.start
        self.emitted += n_out
        return c[first:first + n_out]


@pytest.mark.parametrize("P,C,F", [(20, 1, 0), (8, 1, 0), (9, 1, 0), (5, 3, 2), (12, 2, 4)])
@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(2, 2)], ids=["hts", "regr"])
def test_window_engine_equals_full_solves_of_its_windows(P, C, F, wins):
    # A long stream whose precisions span four decades: the engine (only
    # the output frames solved for) gives the frames of solving each
    # window's whole system.  Seed SEED + 12.
    T, D = 400, 3
    rng = np.random.default_rng(SEED + 12)
    mu = rng.normal(size=(T, len(wins) * D))
    prec = 10.0 ** rng.uniform(-2, 2, size=(T, len(wins) * D))
    fast = WindowMLPG(wins, D, past=P, current=C, future=F)
    ref = _RebuildEngine(wins, D, past=P, current=C, future=F)
    for take in range(2):                       # and again after a reset
        a = fast.run(mu[take:], prec[take:])
        b = ref.run(mu[take:], prec[take:])
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
    fast.reset()
    c = np.concatenate([fast.push_weighted(m * p, p) for m, p in zip(mu, prec)] + [fast.flush()])
    np.testing.assert_allclose(c, ref.run(mu, prec), rtol=1e-10, atol=1e-12)


def test_window_engine_tail_solve_equals_full_solve():
    # Solving only the output frames (forward substitution, then the tail
    # of the backward one) equals the full banded solve.  Seed SEED + 13.
    from gaitkit.synth.mlpg import MLPGSystem
    rng = np.random.default_rng(SEED + 13)
    for wins in (hts_windows(), regression_windows(2, 2)):
        for n in (1, 3, 9, 21):
            system = MLPGSystem(wins, n, 4)
            b = rng.normal(size=(n, len(wins) * 4))
            p = 10.0 ** rng.uniform(-2, 2, size=(n, len(wins) * 4))
            full = system._solve_diag(b, p)
            for first in sorted({0, n // 2, n - 1}):
                np.testing.assert_allclose(system._solve_diag_tail(b, p, first), full[first:],
                                           rtol=1e-12, atol=1e-14)


# ------------------------------------------- compiled information-form filters

_FILTER_WINDOWS = [hts_windows(), regression_windows(2, 2), regression_windows(1, 1, order=1),
                   [(0, 0, [1.0]), (0, 2, [1.0, -1.0, 0.5])]]
needs_numba = pytest.mark.skipif(_jit.kernels() is None, reason="numba not installed")


def _numpy_engine(engine):
    """The same engine on its numpy path (what runs without numba)."""
    engine._fast = None
    engine.reset()
    return engine


@needs_numba
@settings(max_examples=50, deadline=None)
@given(st.integers(1, 45), st.integers(1, 4), st.sampled_from(range(len(_FILTER_WINDOWS))),
       st.integers(0, 25), st.integers(1, 3), st.integers(0, 4), st.integers(0, 2**31 - 1))
def test_compiled_window_engine_equals_numpy_engine(T, D, w, P, C, F, seed):
    wins = _FILTER_WINDOWS[w]
    nw = len(wins)
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(T, nw * D))
    prec = rng.uniform(0.1, 10.0, size=mu.shape)
    fast = WindowMLPG(wins, D, P, C, F)
    assert fast._fast is not None
    ref = _numpy_engine(WindowMLPG(wins, D, P, C, F)).run(mu, prec)
    np.testing.assert_allclose(fast.run(mu, prec), ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.run_weighted(mu * prec, prec), ref, rtol=0, atol=1e-10)


@needs_numba
@settings(max_examples=50, deadline=None)
@given(st.integers(1, 45), st.integers(1, 4), st.sampled_from([0, 1, 2]), st.integers(0, 35),
       st.integers(0, 2**31 - 1))
def test_compiled_recursive_engine_equals_numpy_engine(T, D, w, F, seed):
    wins = _FILTER_WINDOWS[w]
    nw = len(wins)
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(T, nw * D))
    prec = rng.uniform(0.1, 10.0, size=mu.shape)
    fast = RecursiveMLPG(wins, D, future=F)
    assert fast._fast is not None
    ref = _numpy_engine(RecursiveMLPG(wins, D, future=F)).run(mu, prec)
    np.testing.assert_allclose(fast.run(mu, prec), ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(fast.run_weighted(mu * prec, prec), ref, rtol=0, atol=1e-10)


@settings(max_examples=30, deadline=None)
@given(st.integers(20, 60), st.integers(1, 3), st.integers(0, 2**31 - 1))
def test_recursive_engine_approaches_batch_as_the_lag_grows(T, D, seed):
    # The fixed-lag estimate's error against batch MLPG shrinks with the
    # lag (geometrically: a decade every few frames here) and is rounding
    # once the lag covers the take.
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(T, 3 * D))
    prec = rng.uniform(0.1, 10.0, size=mu.shape)
    batch = mlpg(mu, prec)
    errors = [np.abs(RecursiveMLPG(hts_windows(), D, future=F).run(mu, prec) - batch).max()
              for F in (0, 4, 8, 16)]
    assert errors[3] <= errors[0]
    assert errors[3] < 1e-3 * max(errors[0], 1e-9) + 1e-12
    np.testing.assert_allclose(RecursiveMLPG(hts_windows(), D, future=T).run(mu, prec), batch,
                               rtol=0, atol=1e-10)


@needs_numba
def test_compiled_engines_name_a_frame_without_static_precision():
    rng = np.random.default_rng(SEED + 40)
    D = 2
    mu = rng.normal(size=(30, 3 * D))
    prec = rng.uniform(0.5, 2.0, size=mu.shape)
    prec[10:13, 1::D] = 0.0                        # no row at all for dimension 1 of frame 11
    prec[11, 1] = 0.0
    with pytest.raises(ConvergenceError, match="frame 11, dimension 1"):
        WindowMLPG(hts_windows(), D, 20, 1, 2).run(mu, prec)
    # the recursive engine gives such a frame a diffuse prior instead
    assert np.all(np.isfinite(RecursiveMLPG(hts_windows(), D, future=2).run(mu, prec)))


def _window_definition(wins, mu, prec, P, C, F):
    """WindowMLPG by its definition: batch MLPG of each window it solves."""
    T = mu.shape[0]
    cap = P + C + F
    out = np.empty((T, mu.shape[1] // len(wins)))
    emitted = 0
    for pushed in range(1, T + 1):
        if pushed - emitted >= C + F:
            s = pushed - min(pushed, cap)
            c = mlpg(mu[s:pushed], prec[s:pushed], wins)
            out[emitted:emitted + C] = c[emitted - s:emitted - s + C]
            emitted += C
    if T > emitted:
        s = T - min(T, cap)
        out[emitted:] = mlpg(mu[s:], prec[s:], wins)[emitted - s:]
    return out


@pytest.mark.parametrize("compiled", [False, True], ids=["numpy", "compiled"])
@pytest.mark.parametrize("P,C,F", [(0, 1, 1), (0, 2, 0), (1, 1, 1), (1, 2, 3), (3, 1, 2), (5, 3, 2)])
def test_window_engine_outputs_stay_valid_after_later_pushes(P, C, F, compiled):
    # Regression: the numpy path returned frames that were views of its
    # work buffer when it output a window's first frame, so a later solve
    # changed frames already returned.
    if compiled and _jit.kernels() is None:
        pytest.skip("numba not installed")
    rng = np.random.default_rng(SEED + 50)
    mu = rng.normal(size=(9, 6))
    prec = rng.uniform(0.1, 10.0, size=mu.shape)
    engine = WindowMLPG(hts_windows(), 2, P, C, F)
    if not compiled:
        _numpy_engine(engine)
    np.testing.assert_allclose(engine.run(mu, prec),
                               _window_definition(hts_windows(), mu, prec, P, C, F),
                               rtol=0, atol=1e-10)
