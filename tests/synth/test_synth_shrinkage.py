"""The mapping's shrinkage towards a pooled regression, its conditional
covariance and variance scale: a worked example, the limits, properties."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaitkit.errors import GaitkitError
from gaitkit.hmm.model import Gaussian
from gaitkit.synth.mapping import StateMapping, shrunk_regressions

SEED = 20261216


def two_states():
    """A tiny corpus of two states over ``[x, y]``: the first's regression of
    y on x is 2 (covariance [[1, 2], [2, 5]]: residual variance 1), the
    second's 0 (identity covariance).  Pooled over both, ``S_xx = 1`` and
    ``S_yx = 1``: the pooled regression is 1."""
    return [Gaussian.from_covariance(np.array([0.5, 1.0]), np.array([[1.0, 2.0], [2.0, 5.0]])),
            Gaussian.from_covariance(np.array([-0.5, 3.0]), np.eye(2))]


def test_worked_example_towards_the_pooled_regression():
    g = two_states()
    labels = [("L", 2), ("L", 3)]            # one model: "model" pools over both states
    for target in ("model", "all"):
        m = StateMapping(g, [0], [1], labels=labels, shrinkage=1.0, shrink_to=target)
        # A = (S_yx + lam A_0 D) / (S_xx + lam D), D = S_xx = 1, A_0 = 1:
        # (2 + 1) / 2 and (0 + 1) / 2, halfway between each state's own and the pool
        np.testing.assert_allclose(m.regressions[:, 0, 0], [1.5, 0.5], rtol=1e-12)
        # the residual covariance S_yy - 2 A S_xy + A^2 S_xx: 5 - 6 + 2.25 and 1 + 0.25
        np.testing.assert_allclose(m.covariances[:, 0, 0], [1.25, 1.25], rtol=1e-12)
        assert m.conditional_covariance == "residual"
        # the offsets keep each state's mean: mu_y - A mu_x
        np.testing.assert_allclose(m.offsets[:, 0], [1.0 - 0.75, 3.0 + 0.25], rtol=1e-12)
    # each state its own model: its pool is itself, the shrinkage changes nothing
    own = StateMapping(g, [0], [1], labels=[("L", 2), ("R", 2)], shrinkage=1.0,
                       shrink_to="model")
    np.testing.assert_allclose(own.regressions[:, 0, 0], [2.0, 0.0], atol=1e-12)


def test_worked_example_ridge_covariance_forms():
    g = two_states()
    ridge = StateMapping(g, [0], [1], shrinkage=1.0)
    resid = StateMapping(g, [0], [1], shrinkage=1.0, conditional_covariance="residual")
    # towards zero: A = S_yx / (S_xx + lam D) = 1 and 0, both forms
    np.testing.assert_allclose(ridge.regressions[:, 0, 0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(resid.regressions, ridge.regressions, atol=1e-12)
    # S_yy - A S_xy = 5 - 2 = 3; the residual 5 - 4 + 1 = 2: less by lam A D A = 1
    np.testing.assert_allclose(ridge.covariances[:, 0, 0], [3.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(resid.covariances[:, 0, 0], [2.0, 1.0], rtol=1e-12)


@pytest.mark.parametrize("target", ["zero", "model", "all"])
def test_no_shrinkage_is_the_exact_conditional(target):
    rng = np.random.default_rng(SEED)
    gs = []
    for _ in range(3):
        a = rng.normal(size=(6, 6))
        gs.append(Gaussian.from_covariance(rng.normal(size=6), a @ a.T + 3 * np.eye(6)))
    exact = StateMapping(gs, [0, 1, 2], [3, 4, 5])
    for form in ("ridge", "residual"):
        m = StateMapping(gs, [0, 1, 2], [3, 4, 5], shrink_to=target,
                         conditional_covariance=form)
        np.testing.assert_allclose(m.regressions, exact.regressions, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m.covariances, exact.covariances, rtol=1e-9, atol=1e-12)


def test_infinite_shrinkage_is_the_pooled_regression():
    rng = np.random.default_rng(SEED + 1)
    s_xx, s_yx, s_yy = [], [], []
    for _ in range(4):
        a = rng.normal(size=(5, 5))
        c = a @ a.T + 2 * np.eye(5)
        s_xx.append(c[:2, :2]), s_yx.append(c[2:, :2]), s_yy.append(c[2:, 2:])
    s_xx, s_yx, s_yy = map(np.array, (s_xx, s_yx, s_yy))
    groups = [0, 0, 1, 1]
    a, _ = shrunk_regressions(s_xx, s_yx, s_yy, 1e9, groups)
    for rows in ([0, 1], [2, 3]):
        pooled = s_yx[rows].mean(0) @ np.linalg.inv(s_xx[rows].mean(0))
        for r in rows:
            np.testing.assert_allclose(a[r], pooled, rtol=1e-6, atol=1e-8)
    # the pooled regression ridge-shrunk itself (lam_0): the limit is its ridge
    a0, _ = shrunk_regressions(s_xx, s_yx, s_yy, 1e9, groups, pool_shrinkage=0.5)
    pxx = s_xx[:2].mean(0)
    ridge = s_yx[:2].mean(0) @ np.linalg.inv(pxx + 0.5 * np.diag(np.diag(pxx)))
    np.testing.assert_allclose(a0[0], ridge, rtol=1e-6, atol=1e-8)
    # towards zero, the regression vanishes
    az, _ = shrunk_regressions(s_xx, s_yx, s_yy, 1e9)
    np.testing.assert_allclose(az, 0.0, atol=1e-7)


def test_variance_scale_scales_the_variances_and_keeps_the_correlations():
    rng = np.random.default_rng(SEED + 2)
    a = rng.normal(size=(5, 5))
    g = Gaussian.from_covariance(rng.normal(size=5), a @ a.T + np.eye(5))
    plain = StateMapping([g], [0, 1], [2, 3, 4], covariance="full")
    scale = np.array([2.0, 0.5, 4.0])
    m = StateMapping([g], [0, 1], [2, 3, 4], covariance="full", variance_scale=scale)
    np.testing.assert_allclose(np.diag(m.covariances[0]), scale * np.diag(plain.covariances[0]),
                               rtol=1e-12)
    corr = lambda c: c / np.sqrt(np.outer(np.diag(c), np.diag(c)))
    np.testing.assert_allclose(corr(m.covariances[0]), corr(plain.covariances[0]), rtol=1e-12)
    np.testing.assert_allclose(m.regressions, plain.regressions, rtol=1e-12)
    with pytest.raises(GaitkitError, match="variance_scale must be 3 positive numbers"):
        StateMapping([g], [0, 1], [2, 3, 4], variance_scale=[1.0, -1.0, 1.0])
    with pytest.raises(GaitkitError, match="variance_scale must be 3 positive numbers"):
        StateMapping([g], [0, 1], [2, 3, 4], variance_scale=[1.0, 1.0])


def test_bad_options_are_refused():
    g = two_states()
    with pytest.raises(GaitkitError, match="shrink_to must be one of"):
        StateMapping(g, [0], [1], shrink_to="mean")
    with pytest.raises(GaitkitError, match="conditional_covariance must be one of"):
        StateMapping(g, [0], [1], conditional_covariance="exact")
    with pytest.raises(GaitkitError, match="pool_shrinkage must be >= 0"):
        StateMapping(g, [0], [1], shrinkage=1.0, shrink_to="all", pool_shrinkage=-1.0)
    with pytest.raises(GaitkitError, match="shrinkage must be >= 0"):
        shrunk_regressions(np.eye(1)[None], np.ones((1, 1, 1)), np.eye(1)[None], -0.1)


@st.composite
def state_blocks(draw):
    n_states = draw(st.integers(1, 4))
    nx, ny = draw(st.integers(1, 3)), draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    covs = []
    for _ in range(n_states):
        a = rng.normal(size=(nx + ny, nx + ny))
        covs.append(a @ a.T + 0.1 * np.eye(nx + ny))
    covs = np.array(covs)
    groups = draw(st.lists(st.integers(0, 1), min_size=n_states, max_size=n_states))
    return covs[:, :nx, :nx], covs[:, nx:, :nx], covs[:, nx:, nx:], groups


@settings(max_examples=60, deadline=None)
@given(state_blocks(), st.floats(0.0, 1e4), st.sampled_from(["none", "groups"]),
       st.booleans())
def test_property_shapes_symmetric_positive_definite(blocks, lam, pooling, residual):
    s_xx, s_yx, s_yy, groups = blocks
    # the ridge form is definite towards zero; a pooled target takes the residual
    residual = residual or pooling == "groups"
    a, c = shrunk_regressions(s_xx, s_yx, s_yy, lam, groups if pooling == "groups" else None,
                              residual=residual)
    n, ny, nx = s_yx.shape
    assert a.shape == (n, ny, nx) and c.shape == (n, ny, ny)
    np.testing.assert_array_equal(c, np.swapaxes(c, 1, 2))
    scale = np.max(np.abs(s_yy), axis=(1, 2))
    assert np.all(np.linalg.eigvalsh(c).min(axis=1) > -1e-9 * scale)
    # never less than the exact conditional (the best linear predictor's)
    exact = s_yy - s_yx @ np.linalg.solve(s_xx, np.swapaxes(s_yx, 1, 2))
    assert np.all(np.linalg.eigvalsh(c - exact).min(axis=1) > -1e-7 * scale)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.1, 10.0), st.floats(-3.0, 3.0), st.floats(0.1, 10.0), st.floats(-3.0, 3.0),
       st.floats(0.0, 1e3))
def test_property_one_input_shrinks_on_the_segment(v1, r1, v2, r2, lam):
    """One input, one output: with D = S_xx the shrunk regression is the
    convex combination ``(A_s + lam A_0) / (1 + lam)`` of the state's own
    and the pooled regression."""
    s_xx = np.array([[[v1]], [[v2]]])
    s_yx = np.array([[[r1 * v1]], [[r2 * v2]]])              # own regressions r1, r2
    s_yy = np.array([[[r1 * r1 * v1 + 1.0]], [[r2 * r2 * v2 + 1.0]]])
    a, _ = shrunk_regressions(s_xx, s_yx, s_yy, lam, [0, 0], residual=True)
    pooled = (r1 * v1 + r2 * v2) / (v1 + v2)
    np.testing.assert_allclose(a[:, 0, 0], (np.array([r1, r2]) + lam * pooled) / (1 + lam),
                               rtol=1e-9, atol=1e-12)
    lo, hi = np.minimum([r1, r2], pooled), np.maximum([r1, r2], pooled)
    assert np.all(a[:, 0, 0] >= lo - 1e-9) and np.all(a[:, 0, 0] <= hi + 1e-9)
