"""Mixture-of-regressions mapping: Gaussian mixture regression inside each
HMM state (as XMM's hierarchical HMR does).

A state with K components ``(w_k, N([x, y]; mu_k, S_k))`` maps the observed
values ``x`` through every component's conditional
(:func:`gaitkit.hmm.gaussian.conditional`),

    m_k(x) = mu_y,k + A_k (x - mu_x,k),   A_k = S_yx,k S_xx,k^-1,
    C_k    = S_yy,k - A_k S_xy,k,

weighted by the posterior of the component given ``x`` (weights times each
component's marginal likelihood of the observed dimensions, normalised in
the log domain):

    g_k(x) = w_k N(x; mu_x,k, S_xx,k) / sum_j w_j N(x; mu_x,j, S_xx,j).

The MLPG state queue takes one Gaussian per frame; two ways to get it
(``feed``):

``"moment"``
    the moment-matched Gaussian of the mixture of conditionals: mean
    ``m = sum_k g_k m_k`` and covariance ``sum_k g_k (C_k + (m_k - m)(m_k -
    m)^T)`` (the spread of the component means included);
``"best"``
    the conditional of the component of largest posterior, whose ``(P m,
    P)`` are precomputed as for a single Gaussian.

HMGenS's own reduction, the component of largest *weight* whatever the
input, is :func:`gaitkit.synth.mapping.state_gaussian` with
:class:`~gaitkit.synth.mapping.StateMapping` (:func:`mapping_of_model_set`
with ``feed="heaviest"``).

Everything per component and mask is computed once: the conditional's
offset, regression, covariance and precision (a
:class:`~gaitkit.synth.mapping.StateMapping` over the components, so the
mapping's ridge shrinkage applies to each component's regression), and the
Cholesky factor of each component's marginal precision of ``x`` with its
log-normaliser.  Per frame, for the decoded state only: K Mahalanobis
distances in ``nx`` dimensions, K conditional means (``ny x nx``), and for
``"moment"`` the mixture's moments (``K ny`` with the diagonal engine;
``K ny^2`` and one ``ny x ny`` inverse with the full one).  The posterior
uses the exact marginal of ``x`` (no shrinkage): it is the decoder's
likelihood of the component.
"""
from __future__ import annotations

import numpy as np

from gaitkit.errors import GaitkitError
from gaitkit.hmm.gaussian import marginal
from gaitkit.synth.mapping import StateMapping, StateTable, state_gaussian

__all__ = ["FEEDS", "MixtureMapping", "mapping_of_model_set", "state_components"]

#: How a mixture state feeds MLPG: the moment-matched Gaussian, the best
#: component given the input, or HMGenS's heaviest component (no posterior).
FEEDS = ("moment", "best", "heaviest")


def state_components(state) -> list:
    """The ``(weight, Gaussian)`` pairs of a state, for the mixture mapping.

    Components of weight 0 (defunct) are left out, as the decoder's scorer
    does.  A state of several streams is returned as one component (HMGenS's
    block-diagonal join, :func:`~gaitkit.synth.mapping.state_gaussian`)
    when each stream has one component.

    Raises
    ------
    GaitkitError
        A multi-stream state with mixtures (its mixture over the product of
        streams is not formed here).
    """
    if len(state.streams) == 1:
        pairs = [(float(m.weight), m.gaussian) for m in state.streams[0].mixtures
                 if m.weight > 0.0]
        if not pairs:
            raise GaitkitError("a state has no component of positive weight")
        return pairs
    if any(len(s.mixtures) > 1 for s in state.streams):
        raise GaitkitError(f"a state of {len(state.streams)} streams has mixtures: the mixture "
                           f"mapping takes single-stream mixture states (use the heaviest "
                           f"component: mixture_mapping heaviest)")
    return [(1.0, state_gaussian(state))]


class MixtureMapping(StateTable):
    """Per-state mixtures of conditional Gaussians of `y_dims` given `x_dims`.

    Parameters
    ----------
    states : sequence of sequence of (float, Gaussian), length S
        Each state's components ``(weight, Gaussian)`` (weights summing to
        one), all Gaussians of the same dimension
        (:func:`state_components`).
    x_dims : array-like of int
        Observed dimensions (indices into a component's vector).
    y_dims : array-like of int
        Synthesised dimensions, window-major
        (:func:`~gaitkit.synth.mapping.stacked_dims`).
    feed : {"moment", "best"}
        What MLPG gets per frame (module doc).
    covariance, diag_precision, condition, shrinkage, variance_scale
        As for :class:`~gaitkit.synth.mapping.StateMapping`, applied to
        every component (the variance scale to each component's
        conditional covariance).  With ``condition=False`` (or no observed
        dimension) the posteriors are the weights.
    labels : sequence, optional
        A label per state (e.g. ``(model name, state number)``).

    Attributes
    ----------
    n_states, nx, ny : int
    n_components : ndarray of int, shape (S,)
    components : StateMapping
        The conditionals of every component (``C = n_components.sum()``
        "states", state ``s``'s components at ``starts[s]:starts[s + 1]``).
    starts : ndarray of int, shape (S + 1,)
    log_weights : ndarray, shape (C,)
    identity : bool
        True when every regression is zero (diagonal models).
    """

    state_pdf = staticmethod(state_components)

    def __init__(self, states, x_dims, y_dims, *, feed="moment", covariance="diag",
                 diag_precision="variance", labels=None, condition=True, shrinkage=0.0,
                 variance_scale=None):
        states = [list(s) for s in states]
        if not states:
            raise GaitkitError("a mapping needs at least one state")
        if feed not in ("moment", "best"):
            raise GaitkitError(f"feed must be 'moment' or 'best', got {feed!r}")
        empty = [s for s, comps in enumerate(states) if not comps]
        if empty:
            raise GaitkitError(f"state {empty[0]} has no component")
        self.n_states = len(states)
        self.labels = list(labels) if labels is not None else list(range(self.n_states))
        if len(self.labels) != self.n_states:
            raise GaitkitError(f"{len(self.labels)} labels for {self.n_states} states")
        self._index = {lab: i for i, lab in enumerate(self.labels)}
        self.feed = feed
        self.n_components = np.array([len(c) for c in states], dtype=np.intp)
        self.starts = np.concatenate([[0], np.cumsum(self.n_components)]).astype(np.intp)
        self._bounds = [(int(a), int(b)) for a, b in zip(self.starts[:-1], self.starts[1:])]
        flat = [g for comps in states for _, g in comps]
        weights = np.array([w for comps in states for w, _ in comps], dtype=np.float64)
        if not np.all(weights > 0) or not np.all(np.isfinite(weights)):
            bad = int(np.flatnonzero(~(weights > 0) | ~np.isfinite(weights))[0])
            raise GaitkitError(f"component {bad}: weight {float(weights[bad])!r} is not positive")
        self.log_weights = np.log(weights)
        # every per-component product once: the conditional of each component
        self.components = StateMapping(flat, x_dims, y_dims, covariance=covariance,
                                       diag_precision=diag_precision, warn=False,
                                       condition=condition, shrinkage=shrinkage,
                                       variance_scale=variance_scale)
        c = self.components
        self.covariance, self.diag_precision = covariance, diag_precision
        self.x_dims, self.y_dims = c.x_dims, c.y_dims
        self.nx, self.ny = c.nx, c.ny
        self.condition, self.shrinkage = c.condition, c.shrinkage
        self.identity = c.identity
        # the posterior's terms: each component's marginal of x
        self._observes = bool(condition) and self.nx > 0
        n_comp = len(flat)
        self.mu_x = np.empty((n_comp, self.nx))
        self.chol_x = np.empty((n_comp, self.nx, self.nx))      # P_xx = L L^T
        self.log_norms = self.log_weights.copy()                 # log w - 0.5 gconst_x
        if self._observes:
            for k, g in enumerate(flat):
                mg = marginal(g, self.x_dims)
                prec = mg.inv_covar if mg.is_full else np.diag(1.0 / mg.variance)
                try:
                    self.chol_x[k] = np.linalg.cholesky(prec)
                except np.linalg.LinAlgError:
                    s = int(np.searchsorted(self.starts, k, side="right")) - 1
                    raise GaitkitError(f"state {self.labels[s]!r}, component "
                                       f"{k - self.starts[s] + 1}: the marginal covariance of "
                                       f"the observed dimensions is not positive "
                                       f"definite") from None
                self.mu_x[k] = mg.mean
                # gconst from the factor: n log 2 pi - log|P_xx|
                log_det_prec = 2.0 * np.sum(np.log(np.diag(self.chol_x[k])))
                self.log_norms[k] -= 0.5 * (self.nx * np.log(2.0 * np.pi) - log_det_prec)
        # the conditional variances the diagonal moment match needs
        self._cond_var = np.diagonal(c.covariances, axis1=1, axis2=2).copy()   # (C, ny)

    # -- the posterior --------------------------------------------------------
    def log_posteriors(self, state_index, x) -> np.ndarray:
        """``log g_k(x)`` of a state's components.

        Parameters
        ----------
        state_index : int
        x : ndarray, shape (nx,) or (T, nx)

        Returns
        -------
        ndarray, shape (K,) or (T, K)
            Normalised: ``logsumexp`` over the last axis is 0.
        """
        a, b = self.starts[state_index], self.starts[state_index + 1]
        x = self._x(x)
        if not self._observes:
            lp = np.broadcast_to(self.log_weights[a:b], x.shape[:-1] + (b - a,))
        elif x.ndim == 1:
            # one frame (the realtime path): K products of (nx,) by (nx, nx)
            z = np.matmul((x - self.mu_x[a:b])[:, None, :], self.chol_x[a:b])[:, 0, :]
            lp = self.log_norms[a:b] - 0.5 * np.sum(z * z, axis=-1)
        else:
            d = x[None, :, :] - self.mu_x[a:b, None, :]                  # (K, T, nx)
            z = np.matmul(d, self.chol_x[a:b])
            lp = self.log_norms[a:b] - 0.5 * np.sum(z * z, axis=-1).T     # (T, K)
        # normalised in the log domain (numpy's own max shift: scipy's
        # logsumexp costs ~10x more per call, too much per frame)
        top = np.max(lp, axis=-1, keepdims=True)
        return lp - (top + np.log(np.sum(np.exp(lp - top), axis=-1, keepdims=True)))

    def posteriors(self, state_index, x) -> np.ndarray:
        """``g_k(x)``: :meth:`log_posteriors`, exponentiated (sums to 1)."""
        return np.exp(self.log_posteriors(state_index, x))

    # -- per frame ------------------------------------------------------------
    def conditional_moments(self, state_index, x):
        """The moment-matched Gaussian of a state's mixture of conditionals.

        Parameters
        ----------
        state_index : int
        x : ndarray, shape (nx,)

        Returns
        -------
        mean : ndarray, shape (ny,)
            ``sum_k g_k m_k``.
        covariance : ndarray, shape (ny, ny)
            ``sum_k g_k (C_k + (m_k - mean)(m_k - mean)^T)``.
        """
        a, b = self.starts[state_index], self.starts[state_index + 1]
        c = self.components
        x = self._x(x)
        g = self.posteriors(state_index, x)
        means = c.offsets[a:b] + c.regressions[a:b] @ x                   # (K, ny)
        mean = g @ means
        dm = means - mean
        cov = np.einsum("k,kij->ij", g, c.covariances[a:b]) + (dm.T * g) @ dm
        return mean, 0.5 * (cov + cov.T)

    def map_weighted(self, state_index, x):
        """``(P mean, P)`` of one frame: what the MLPG engines consume.

        Parameters
        ----------
        state_index : int
        x : ndarray, shape (nx,)
            The observed values (``frame[x_dims]``).

        Returns
        -------
        weighted_mean : ndarray, shape (ny,)
        precision : ndarray, shape (ny,) or (ny, ny)
            A read-only view of a precomputed precision for a one-component
            state and with ``feed="best"``.
        """
        a, b = self._bounds[state_index]
        c = self.components
        if b - a == 1:
            return c.weighted_offsets[a] + c.weighted_regressions[a] @ x, c.precisions[a]
        if self._observes:
            z = np.matmul((x - self.mu_x[a:b])[:, None, :], self.chol_x[a:b])[:, 0, :]
            lp = self.log_norms[a:b] - 0.5 * np.sum(z * z, axis=-1)
        else:
            lp = self.log_weights[a:b]
        if self.feed == "best":
            k = a + int(np.argmax(lp))
            return c.weighted_offsets[k] + c.weighted_regressions[k] @ x, c.precisions[k]
        g = np.exp(lp - lp.max())
        return self._moment_frame(a, b, g / g.sum(), x)

    def map(self, state_index, x):
        """The mapped model of one frame: ``(mean, P)``.

        Parameters
        ----------
        state_index : int
        x : ndarray, shape (nx,)

        Returns
        -------
        mean : ndarray, shape (ny,)
        precision : ndarray, shape (ny,) or (ny, ny)
        """
        wm, prec = self.map_weighted(state_index, self._x(x))
        if prec.ndim == 1:
            return wm / prec, prec
        return np.linalg.solve(prec, wm), prec

    def _moment_frame(self, a, b, g, x):
        """``(P m, P)`` of the moment-matched Gaussian of one frame: `g` (K,),
        `x` (nx,)."""
        c = self.components
        means = c.offsets[a:b] + c.regressions[a:b] @ x                   # (K, ny)
        mean = g @ means
        dm = means - mean
        if self.covariance == "diag" and self.diag_precision == "variance":
            prec = 1.0 / (g @ (self._cond_var[a:b] + dm * dm))
            return prec * mean, prec
        cov = np.tensordot(g, c.covariances[a:b], axes=1) + (dm.T * g) @ dm
        full = np.linalg.inv(0.5 * (cov + cov.T))
        full = 0.5 * (full + full.T)
        if self.covariance == "full":
            return full @ mean, full
        prec = np.diagonal(full).copy()
        return prec * mean, prec

    def _moment_weighted(self, a, b, g, x):
        """``(P m, P)`` of the moment-matched Gaussians of T frames of one state.

        `g` (T, K) posteriors, `x` (T, nx); returns shapes (T, ny) and
        (T, ny) or (T, ny, ny).
        """
        c = self.components
        means = c.offsets[a:b] + np.einsum("kyn,tn->tky", c.regressions[a:b], x)   # (T, K, ny)
        mean = np.einsum("tk,tky->ty", g, means)
        dm = means - mean[:, None, :]
        if self.covariance == "diag" and self.diag_precision == "variance":
            var = g @ self._cond_var[a:b] + np.einsum("tk,tky->ty", g, dm * dm)
            prec = 1.0 / var
            wm = prec * mean
        else:
            cov = np.einsum("tk,kij->tij", g, c.covariances[a:b]) + \
                np.einsum("tk,tki,tkj->tij", g, dm, dm)
            full = np.linalg.inv(0.5 * (cov + np.swapaxes(cov, 1, 2)))
            full = 0.5 * (full + np.swapaxes(full, 1, 2))
            if self.covariance == "full":
                prec = full
                wm = np.einsum("tij,tj->ti", prec, mean)
            else:
                prec = np.diagonal(full, axis1=1, axis2=2).copy()
                wm = prec * mean
        return wm, prec

    def map_sequence_weighted(self, state_indices, x):
        """``(P mean, P)`` of a whole sequence, one batched product per state used.

        Parameters
        ----------
        state_indices : array-like of int, shape (T,)
        x : ndarray, shape (T, nx)

        Returns
        -------
        weighted_means : ndarray, shape (T, ny)
        precisions : ndarray, shape (T, ny) or (T, ny, ny)
        """
        s, x = self._sequence(state_indices, x)
        c = self.components
        n = s.shape[0]
        wm = np.empty((n, self.ny))
        prec = np.empty((n,) + c.precisions.shape[1:])
        order = np.argsort(s, kind="stable")
        bounds = np.flatnonzero(np.diff(s[order])) + 1
        for rows in np.split(order, bounds) if n else []:
            state = int(s[rows[0]])
            a, b = self.starts[state], self.starts[state + 1]
            xs = x[rows]
            if b - a == 1 or self.feed == "best":
                k = np.full(rows.size, a) if b - a == 1 else \
                    a + np.argmax(self.log_posteriors(state, xs), axis=1)
                wm[rows] = c.weighted_offsets[k] + np.einsum("tyn,tn->ty",
                                                             c.weighted_regressions[k], xs)
                prec[rows] = c.precisions[k]
            else:
                g = self.posteriors(state, xs)
                wm[rows], prec[rows] = self._moment_weighted(a, b, g, xs)
        return wm, prec

    def map_sequence(self, state_indices, x):
        """Mapped models of a whole sequence: ``(means, precisions)``, shapes
        (T, ny) and (T, ny) or (T, ny, ny)."""
        wm, prec = self.map_sequence_weighted(state_indices, x)
        if prec.ndim == 2:
            return wm / prec, prec
        return np.linalg.solve(prec, wm[..., None])[..., 0], prec

    def map_soft_weighted(self, weights, x):
        """Posterior-weighted sum of every state's ``(P mean, P)`` (the soft
        state assignment), over the states of positive weight.

        Parameters
        ----------
        weights : ndarray, shape (S,)
        x : ndarray, shape (nx,)

        Returns
        -------
        weighted_mean : ndarray, shape (ny,)
        precision : ndarray, shape (ny,) or (ny, ny)
        """
        wm = np.zeros(self.ny)
        prec = np.zeros(self.components.precisions.shape[1:])
        for s in np.flatnonzero(np.asarray(weights) > 0.0):
            w, p = self.map_weighted(int(s), x)
            wm += weights[s] * w
            prec += weights[s] * p
        return wm, prec


def mapping_of_model_set(model_set, x_dims, y_dims, *, feed="moment", **kwargs):
    """The mapping of a model set's emitting states, for its mixtures.

    Parameters
    ----------
    model_set : ModelSet
    x_dims, y_dims : array-like of int
    feed : {"moment", "best", "heaviest"}
        How a mixture state feeds MLPG (:data:`FEEDS`); ``"heaviest"`` is
        HMGenS's choice (a :class:`StateMapping` of each state's heaviest
        component).
    **kwargs
        Passed on (``covariance``, ``diag_precision``, ``shrinkage``,
        ``condition``, ``labels``, and ``warn``, ``shrink_to``,
        ``pool_shrinkage`` and ``conditional_covariance`` for a
        StateMapping; a MixtureMapping takes only their defaults).

    Returns
    -------
    StateMapping or MixtureMapping
        A :class:`StateMapping` (today's single-Gaussian path, unchanged)
        when every state has one component or `feed` is ``"heaviest"``.
    """
    if feed not in FEEDS:
        raise GaitkitError(f"unknown mixture feed {feed!r} (choose {', '.join(FEEDS)})")
    single = all(len(s.mixtures) == 1 for _, _, state in model_set.emitting_states()
                 for s in state.streams)
    if single or feed == "heaviest":
        return StateMapping.from_model_set(model_set, x_dims, y_dims, **kwargs)
    kwargs.pop("warn", None)
    # a mixture of regressions shrinks each component's towards zero
    # (ridge); the pooled targets are the single-Gaussian mapping's
    if kwargs.pop("shrink_to", "zero") != "zero" and kwargs.get("shrinkage"):
        raise GaitkitError("a mapping of mixture states shrinks towards zero only "
                           "(shrink_to zero, or mixture_mapping heaviest)")
    kwargs.pop("pool_shrinkage", None)
    if kwargs.pop("conditional_covariance", "ridge") != "ridge":
        raise GaitkitError("a mapping of mixture states takes the ridge conditional "
                           "covariance only (or mixture_mapping heaviest)")
    return MixtureMapping.from_model_set(model_set, x_dims, y_dims, feed=feed, **kwargs)

