"""Batch MLPG against a dense reference, windows, worked example (seeded)."""
import importlib

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gaitkit.errors import ConvergenceError, GaitkitError, HTKFormatError
from gaitkit.synth import _jit
from gaitkit.synth.mlpg import MLPGSystem, _diag_lapack, mlpg, mlpg_weighted, pdf_sequence
from gaitkit.synth.windows import (Window, as_windows, edge_mask, hts_windows, read_window,
                                   regression_windows, window_matrix)

SEED = 20261213
# the module (gaitkit.synth's `mlpg` attribute is the function)
mlpg_module = importlib.import_module("gaitkit.synth.mlpg")


def dense_diag(mu, prec, wins):
    """(W^T P W)^-1 W^T P mu per dimension with np.linalg.solve."""
    T, nw = mu.shape[0], len(wins)
    D = mu.shape[1] // nw
    W = window_matrix(wins, T)
    out = np.zeros((T, D))
    for d in range(D):
        p = prec[:, d::D][:, :nw].ravel()         # frame-major (t, w)
        m = mu[:, d::D][:, :nw].ravel()
        out[:, d] = np.linalg.solve(W.T @ (p[:, None] * W), W.T @ (p * m))
    return out


def dense_full(mu, P, wins):
    T, nw = mu.shape[0], len(wins)
    D = mu.shape[1] // nw
    K = nw * D
    keep = np.repeat(edge_mask(wins, T), D, axis=1).ravel().astype(float)
    H = np.zeros((T * K, T * D))
    for t in range(T):
        for w, win in enumerate(wins):
            for j in range(win.left, win.right + 1):
                if 0 <= t + j < T:
                    for d in range(D):
                        H[t * K + w * D + d, (t + j) * D + d] += win.coef(j)
    big = np.zeros((T * K, T * K))
    for t in range(T):
        big[t * K:(t + 1) * K, t * K:(t + 1) * K] = P[t]
    big *= keep[:, None] * keep[None, :]
    return np.linalg.solve(H.T @ big @ H, H.T @ big @ mu.ravel()).reshape(T, D)


def test_worked_example_three_frames():
    # statics 0, 1, 2 with zero delta/accel means, unit precisions: the
    # middle frame's delta/accel rows pull the ends towards the middle.
    mu = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    c = mlpg(mu, np.ones_like(mu))
    np.testing.assert_allclose(c.ravel(), [1 / 3, 1.0, 5 / 3], rtol=0, atol=1e-12)


@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(2, 2)],
                         ids=["hts", "regression"])
@pytest.mark.parametrize("T", [1, 2, 3, 7, 40])
def test_diag_matches_dense_solve(wins, T):
    rng = np.random.default_rng(SEED + T)
    D = 3
    mu = rng.normal(size=(T, len(wins) * D))
    prec = rng.uniform(0.2, 3.0, size=mu.shape)
    np.testing.assert_allclose(mlpg(mu, prec, wins), dense_diag(mu, prec, wins),
                               rtol=0, atol=1e-10)


@pytest.mark.parametrize("wins", [hts_windows(), regression_windows(1, 1)],
                         ids=["hts", "regression"])
@pytest.mark.parametrize("T", [1, 2, 5, 11])
def test_full_matches_dense_solve(wins, T):
    rng = np.random.default_rng(SEED + 100 + T)
    D = 2
    K = len(wins) * D
    mu = rng.normal(size=(T, K))
    a = rng.normal(size=(T, K, K))
    P = a @ a.transpose(0, 2, 1) / K + np.eye(K)
    np.testing.assert_allclose(mlpg(mu, P, wins), dense_full(mu, P, wins), rtol=0, atol=1e-10)


def test_full_with_diagonal_blocks_equals_diag():
    rng = np.random.default_rng(SEED + 7)
    T, D = 25, 4
    mu = rng.normal(size=(T, 3 * D))
    prec = rng.uniform(0.5, 2.0, size=mu.shape)
    full = np.zeros((T, 3 * D, 3 * D))
    full[:, np.arange(3 * D), np.arange(3 * D)] = prec
    np.testing.assert_allclose(mlpg(mu, full), mlpg(mu, prec), rtol=0, atol=1e-11)


def test_long_utterance_agrees():
    rng = np.random.default_rng(SEED + 8)
    T, D = 600, 2
    mu = rng.normal(size=(T, 3 * D))
    prec = rng.uniform(0.5, 2.0, size=mu.shape)
    np.testing.assert_allclose(mlpg(mu, prec), dense_diag(mu, prec, hts_windows()),
                               rtol=0, atol=1e-9)


def _map_solution(system, weighted, prec):
    """The band-map solve (the batch solution before the direct kernels,
    still the window engine's tail solve), every frame."""
    return system._solve_diag_tail(weighted, prec, 0)


_KERNEL_WINDOWS = [hts_windows(), regression_windows(2, 2), regression_windows(1, 1, order=1),
                   [(0, 0, [1.0]), (0, 2, [1.0, -1.0, 0.5])]]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 9), st.sampled_from(range(len(_KERNEL_WINDOWS))),
       st.booleans(), st.integers(0, 2**31 - 1))
def test_direct_kernels_equal_band_map_solution(T, D, w, drop_edges, seed):
    # The compiled kernel (when numba is installed) and the LAPACK path
    # both equal the band-map solution on random systems.
    wins = as_windows(_KERNEL_WINDOWS[w])
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(T, len(wins) * D))
    prec = rng.uniform(0.1, 10.0, size=mu.shape)
    system = MLPGSystem(wins, T, D, drop_edges=drop_edges)
    ref = _map_solution(system, mu * prec, prec)
    np.testing.assert_allclose(system.solve_means(mu, prec), ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(system.solve(mu * prec, prec), ref, rtol=0, atol=1e-10)
    out = np.empty((T, D))
    _diag_lapack(system.windows, system.keep, mu, prec, False, system.span, out,
                 system._fail)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-10)


def test_lapack_path_in_several_blocks(monkeypatch):
    # Few values per block: the dimensions are solved a block at a time.
    monkeypatch.setattr(mlpg_module, "_CHUNK_VALUES", 50)
    rng = np.random.default_rng(SEED + 9)
    T, D = 30, 5
    mu = rng.normal(size=(T, 3 * D))
    prec = rng.uniform(0.5, 2.0, size=mu.shape)
    system = MLPGSystem(hts_windows(), T, D)
    out = np.empty((T, D))
    _diag_lapack(system.windows, system.keep, mu * prec, prec, True, system.span, out,
                 system._fail)
    np.testing.assert_allclose(out, dense_diag(mu, prec, hts_windows()), rtol=0, atol=1e-10)
    prec[T // 2, 3] = 0.0                              # no static precision at (frame 15, dim 3)
    prec[T // 2, D + 3] = prec[T // 2, 2 * D + 3] = 0.0
    prec[T // 2 + 1, D + 3] = prec[T // 2 - 1, D + 3] = 0.0
    prec[T // 2 + 1, 2 * D + 3] = prec[T // 2 - 1, 2 * D + 3] = 0.0
    with pytest.raises(ConvergenceError, match="dimension 3, frame 15"):
        _diag_lapack(system.windows, system.keep, mu * prec, prec, True, system.span, out,
                     system._fail)


@pytest.mark.skipif(_jit.kernels() is None, reason="numba not installed")
def test_kernel_names_the_frame_without_precision():
    rng = np.random.default_rng(SEED + 10)
    T, D = 30, 5
    mu = rng.normal(size=(T, 3 * D))
    prec = rng.uniform(0.5, 2.0, size=mu.shape)
    prec[15, 3] = 0.0
    for w in (1, 2):
        prec[14:17, w * D + 3] = 0.0
    with pytest.raises(ConvergenceError, match="dimension 3, frame 15"):
        mlpg(mu, prec)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 30), st.integers(1, 4), st.integers(0, 2**31 - 1))
def test_static_only_equals_means(T, D, seed):
    # With the static window alone MLPG returns the static means.
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(T, D))
    prec = rng.uniform(0.1, 5.0, size=(T, D))
    np.testing.assert_allclose(mlpg(mu, prec, [[1.0]]), mu, rtol=1e-12, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 30), st.integers(0, 2**31 - 1))
def test_consistent_trajectory_is_reproduced(T, seed):
    # If the means are the windows applied to some trajectory (edges
    # dropped), that trajectory is the ML solution whatever the precisions.
    rng = np.random.default_rng(seed)
    c = np.cumsum(rng.normal(size=(T, 2)), axis=0)
    wins = hts_windows()
    W = window_matrix(wins, T, drop_edges=False)
    mu = np.concatenate([(W @ c)[w::3] for w in range(3)], axis=1)
    prec = rng.uniform(0.1, 5.0, size=mu.shape)
    np.testing.assert_allclose(mlpg(mu, prec), c, rtol=1e-9, atol=1e-9)


def test_edge_rows_are_dropped_hmgens_rule():
    keep = edge_mask(hts_windows(), 4)
    assert keep.tolist() == [[True, False, False], [True, True, True],
                             [True, True, True], [True, False, False]]
    w, p = pdf_sequence(np.ones((4, 3)), np.full((4, 3), 2.0))
    assert p[:, 1:].tolist() == [[0, 0], [2, 2], [2, 2], [0, 0]]
    np.testing.assert_array_equal(w, p)


def test_weighted_entry_point_equals_means_entry_point():
    rng = np.random.default_rng(SEED + 9)
    mu = rng.normal(size=(9, 6))
    prec = rng.uniform(0.5, 2.0, size=mu.shape)
    np.testing.assert_allclose(mlpg_weighted(mu * prec, prec), mlpg(mu, prec), rtol=1e-13, atol=1e-13)


def test_zero_static_precision_is_a_convergence_error():
    mu = np.zeros((3, 3))
    prec = np.zeros((3, 3))
    with pytest.raises(ConvergenceError, match="not positive definite"):
        mlpg(mu, prec)


def test_shape_errors_say_what_was_expected():
    with pytest.raises(GaitkitError, match="not a multiple of 3 windows"):
        mlpg(np.zeros((4, 4)), np.ones((4, 4)))
    sysm = MLPGSystem(hts_windows(), 4, 2)
    with pytest.raises(GaitkitError, match=r"expected \(4, 6\)"):
        sysm.solve(np.zeros((4, 5)), np.ones((4, 6)))


def test_window_centring_and_specs(tmp_path):
    assert (Window.from_coefficients([1, 2, 3]).left, Window.from_coefficients([1, 2, 3]).right) == (-1, 1)
    even = Window.from_coefficients([1.0, -1.0])
    assert (even.left, even.right) == (-1, 0)
    trip = as_windows([(1, 1, [-0.5, 0.0, 0.5])])[0]
    assert (trip.left, trip.right) == (-1, 1)
    plain = as_windows([(1.0, -2.0, 1.0)])[0]
    np.testing.assert_array_equal(plain.coefficients, [1.0, -2.0, 1.0])
    f = tmp_path / "win1"
    f.write_text("3 -0.5 0.0 0.5\n")
    np.testing.assert_array_equal(read_window(f).coefficients, [-0.5, 0.0, 0.5])
    with pytest.raises(HTKFormatError, match="cannot read window file"):
        read_window(tmp_path / "missing.win")


def test_regression_windows_match_htk_deltas_inside():
    from gaitkit.htk.deltas import regression_deltas
    rng = np.random.default_rng(SEED + 10)
    c = rng.normal(size=(30, 2))
    st_, dl, ac = regression_windows(2, 2)
    W = window_matrix((dl,), 30, drop_edges=False)
    d_ref = regression_deltas(c, 2).astype(np.float64)
    a_ref = regression_deltas(d_ref.astype(np.float32), 2).astype(np.float64)
    Wa = window_matrix((ac,), 30, drop_edges=False)
    inner = slice(4, 26)          # away from HCopy's replicated edges
    np.testing.assert_allclose((W @ c)[inner], d_ref[inner], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose((Wa @ c)[inner], a_ref[inner], rtol=1e-5, atol=1e-6)
