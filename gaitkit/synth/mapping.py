"""Covariance-based mapping: each state's model of the synthesised
dimensions, conditioned on the observed ones.

For a state whose Gaussian covers ``[x (observed), y (synthesised)]``
with full covariance,

    mean_y|x = mu_y + S_yx S_xx^-1 (x - mu_x),
    S_y|x    = S_yy - S_yx S_xx^-1 S_xy

(the articulatory-inversion mapping of Hueber et al., after Zen et al.'s
trajectory GMM).  ``y`` holds the statics, deltas and accelerations of
the synthesised joints, so the dynamic features are mapped too.  The
regression ``A = S_yx S_xx^-1``, the offset ``mu_y - A mu_x``, the
conditional covariance and the precision MLPG uses are computed **once
per state and mask** (:class:`StateMapping`); per frame only
``offset + A x`` is evaluated — or directly the precision-weighted mean
``P offset + (P A) x`` that the MLPG engines consume
(:meth:`StateMapping.map_weighted`).

Precision handed to MLPG
------------------------
``covariance="full"``: the conditional precision ``S_y|x^-1`` (equal to
the ``yy`` block of the joint precision), coupling the dimensions of a
frame; use it with the full-covariance MLPG.

``covariance="diag"`` (the diagonal engine): the dimensions of a frame are
treated as independent.  Two choices exist: ``1 / diag(S_y|x)``
(``diag_precision="variance"``, the default) — the precision of each
value given the input alone, the marginal of the conditional — or
``diag(S_y|x^-1)`` (``"precision"``), the precision of each value given
the input *and all other synthesised values*.  The second is larger (it
assumes the other values known) and over-weights the frame; the first is
the one consistent with dropping the cross terms, so it is the default.

Diagonal models: ``S_yx = 0``, the regression is zero and the mapping is
the identity on means (``mean_y|x = mu_y``, the "average walk"); the
mapping says so with a :class:`~gaitkit.errors.GaitkitWarning` and
``StateMapping.identity``.

Shrinkage
---------
The exact regression ``S_yx S_xx^-1`` of a state overfits when the state
has a few hundred frames.  With ``shrinkage`` lam > 0 each state's
regression is shrunk, with ``D = diag(S_xx)`` (the state's input
variances), towards a target regression ``A_0``:

    A = (S_yx + lam A_0 D) (S_xx + lam D)^-1

— the posterior mean of a regression whose prior is centred on ``A_0``
(ridge regression when ``A_0 = 0``).  lam = 0 is the exact conditional,
lam -> inf gives ``A_0``.  ``shrink_to`` names the target: ``"zero"``
(ridge, the mapping pulled towards the state mean), ``"model"`` (the
regression pooled over the states of the state's model: ``A_0 = mean_s
S_yx,s (mean_s S_xx,s + lam_0 D_pool)^-1``, the states weighted equally,
their within-state covariances pooled, itself ridge-shrunk by
``pool_shrinkage`` lam_0) or ``"all"`` (pooled over every state).

The conditional covariance that goes with a shrunk regression
(``conditional_covariance``): ``"ridge"`` keeps ``S_yy - A S_xy`` (the
exact conditional at lam = 0; for a zero target larger than the residual
covariance by ``lam A D A^T``); ``"residual"`` is the covariance of what
the shrunk predictor leaves, ``S_yy - A S_xy - S_yx A^T + A S_xx A^T``,
positive definite for any ``A`` (a pooled target needs it: the ridge form
may then lose definiteness).

States with several mixture components (or streams) are reduced as HMGenS
does: per stream the component of largest weight, streams concatenated
(block-diagonal).  The mixture of regressions over every component, each
weighted by its posterior given the input, is
:class:`gaitkit.synth.mixmap.MixtureMapping` (the reconstructor's
``mixture_mapping`` option).
"""
from __future__ import annotations

import warnings

import numpy as np

from gaitkit.errors import GaitkitError, GaitkitWarning

# the covariance inverted once per Gaussian (the tuning builds many mappings
# over one model set)
from gaitkit.hmm.gaussian import _covariance, conditional
from gaitkit.hmm.model import Gaussian

__all__ = ["StateMapping", "stacked_dims", "state_gaussian", "SHRINK_TARGETS",
           "CONDITIONAL_COVARIANCES", "shrunk_regressions"]

#: What a state's regression is shrunk towards (module doc).
SHRINK_TARGETS = ("zero", "model", "all")
#: The conditional covariance of a shrunk regression (module doc).
CONDITIONAL_COVARIANCES = ("ridge", "residual")


def shrunk_regressions(s_xx, s_yx, s_yy, shrinkage, groups=None, *, residual=False,
                       pool_shrinkage=0.0):
    """Every state's regression shrunk towards its group's pooled regression.

    Parameters
    ----------
    s_xx : ndarray, shape (S, nx, nx)
    s_yx : ndarray, shape (S, ny, nx)
    s_yy : ndarray, shape (S, ny, ny)
        Each state's covariance blocks.
    shrinkage : float, >= 0
        lam (times each state's input variances ``diag(S_xx)``).
    groups : array-like of int, shape (S,), optional
        The pooling group of each state; None: the target is zero (ridge).
    residual : bool
        The residual covariance of the shrunk predictor, ``[-A I] S [-A
        I]^T``, instead of ``S_yy - A S_xy``.
    pool_shrinkage : float, >= 0
        Ridge shrinkage of the pooled regression itself, lam_0: ``A_0 =
        S_yx,pool (S_xx,pool + lam_0 diag(S_xx,pool))^-1`` (0: the exact
        pooled regression).

    Returns
    -------
    regressions : ndarray, shape (S, ny, nx)
        ``A_s = (S_yx,s + lam A_0 D_s) (S_xx,s + lam D_s)^-1``.
    covariances : ndarray, shape (S, ny, ny), symmetric
    """
    s_xx, s_yx, s_yy = (np.asarray(a, dtype=np.float64) for a in (s_xx, s_yx, s_yy))
    if not shrinkage >= 0:
        raise GaitkitError(f"shrinkage must be >= 0, got {shrinkage!r}")
    if not pool_shrinkage >= 0:
        raise GaitkitError(f"pool_shrinkage must be >= 0, got {pool_shrinkage!r}")
    lam = float(shrinkage)
    d = np.diagonal(s_xx, axis1=1, axis2=2)                      # (S, nx)
    target = np.zeros_like(s_yx)
    if groups is not None and lam:
        groups = np.asarray(groups, dtype=np.intp)
        for g in np.unique(groups):
            rows = groups == g
            pooled_xx, pooled_yx = s_xx[rows].mean(axis=0), s_yx[rows].mean(axis=0)
            pooled_xx = pooled_xx + pool_shrinkage * np.diag(np.diag(pooled_xx))
            target[rows] = np.linalg.solve(pooled_xx, pooled_yx.T).T
    lhs = s_xx + lam * d[:, None, :] * np.eye(d.shape[1])
    rhs = s_yx + lam * target * d[:, None, :]
    # A = rhs lhs^-1 (lhs symmetric), solved rather than inverted
    a = np.swapaxes(np.linalg.solve(lhs, np.swapaxes(rhs, 1, 2)), 1, 2)
    a_syx = a @ np.swapaxes(s_yx, 1, 2)
    if residual:
        cov = s_yy - a_syx - np.swapaxes(a_syx, 1, 2) + a @ s_xx @ np.swapaxes(a, 1, 2)
    else:
        cov = s_yy - a_syx
    return a, 0.5 * (cov + np.swapaxes(cov, 1, 2))


def stacked_dims(static_columns, n_static, windows=3) -> np.ndarray:
    """Indices of some static columns in every window block, window-major.

    Parameters
    ----------
    static_columns : sequence of int
        Columns among the ``n_static`` statics (e.g. the leg joints).
    n_static : int
        Number of static features per frame (21 for the walk corpus).
    windows : int or sequence of int
        How many blocks (3: statics, deltas, accelerations) or which ones
        (``(0,)``: statics only; ``(0, 1)``: statics and deltas).

    Returns
    -------
    ndarray of int
        ``[w * n_static + col for w in windows for col in static_columns]``
        — the layout MLPG expects for ``y`` (window-major).

    Examples
    --------
    >>> stacked_dims([1, 2], 4).tolist()
    [1, 2, 5, 6, 9, 10]
    """
    cols = np.asarray(static_columns, dtype=np.intp).ravel()
    blocks = range(int(windows)) if np.ndim(windows) == 0 else [int(w) for w in windows]
    if cols.size and (cols.min() < 0 or cols.max() >= n_static):
        raise GaitkitError(f"static column out of range 0..{n_static - 1}")
    return np.concatenate([w * int(n_static) + cols for w in blocks]) if cols.size else cols


def _best_gaussian(stream):
    best = max(stream.mixtures, key=lambda m: m.weight)
    return best.gaussian


def state_gaussian(state) -> Gaussian:
    """One Gaussian for a state: per stream the component of largest
    weight (HMGenS's choice), streams joined block-diagonally."""
    gs = [_best_gaussian(s) for s in state.streams]
    if len(gs) == 1:
        return gs[0]
    mean = np.concatenate([g.mean for g in gs])
    if not any(g.is_full for g in gs):
        return Gaussian.diagonal(mean, np.concatenate([g.variance for g in gs]))
    n = mean.size
    inv = np.zeros((n, n))
    i = 0
    for g in gs:
        k = g.dim
        inv[i:i + k, i:i + k] = g.inv_covar if g.is_full else np.diag(1.0 / g.variance)
        i += k
    return Gaussian.full(mean, inv)


class StateTable:
    """What every state-wise mapping shares: its states found by label, its
    input checked.

    A subclass sets ``labels``, ``_index`` (label -> state number) and
    ``nx`` (observed dimensions) in its constructor, and names in
    :attr:`state_pdf` what it takes of each emitting state.
    """

    #: what the mapping takes of an emitting state (a function of the state)
    state_pdf = None

    @classmethod
    def from_model_set(cls, model_set, x_dims, y_dims, **kwargs):
        """A mapping for every emitting state of a model set.

        States are numbered in model order (``model_set.hmms``), then state
        order (2 .. N-1); ``labels[i]`` is ``(model name, HTK state
        number)`` and :meth:`index` finds a state's number.  Tied states
        appear once per model that uses them (same numbers).
        """
        pdfs, labels = [], []
        for hmm, k, state in model_set.emitting_states():
            pdfs.append(cls.state_pdf(state))
            labels.append((hmm.name, k))
        kwargs.setdefault("labels", labels)
        return cls(pdfs, x_dims, y_dims, **kwargs)

    def index(self, label, state_number=None) -> int:
        """The state index of a label, or of ``(model name, state number)``."""
        key = label if state_number is None else (label, int(state_number))
        try:
            return self._index[key]
        except KeyError:
            raise GaitkitError(f"no state {key!r} in the mapping") from None

    def _x(self, x):
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1] != self.nx:
            raise GaitkitError(f"input has {x.shape[-1]} values, the mapping observes {self.nx}")
        return x

    def _sequence(self, state_indices, x):
        """A sequence's state numbers, shape (T,), and its input, shape (T, nx), checked."""
        s = np.asarray(state_indices, dtype=np.intp)
        x = self._x(x)
        if x.ndim != 2 or x.shape[0] != s.shape[0]:
            raise GaitkitError(f"{s.shape[0]} states for input of shape {x.shape}")
        return s, x


class StateMapping(StateTable):
    """Per-state conditional Gaussians of `y_dims` given `x_dims`.

    Parameters
    ----------
    gaussians : sequence of Gaussian, length S
        One per state, all of the same dimension.
    x_dims : array-like of int
        Observed dimensions (indices into a state's vector).
    y_dims : array-like of int
        Synthesised dimensions, window-major (see :func:`stacked_dims`).
    covariance : {"diag", "full"}
        What precision MLPG gets (see module doc).
    diag_precision : {"variance", "precision"}
        For ``covariance="diag"``: ``1 / diag(S_y|x)`` or ``diag(S_y|x^-1)``.
    labels : sequence, optional
        A label per state (e.g. ``(model name, state number)``).
    warn : bool, default True
        Warn when the mapping is the identity on means (diagonal models).
    condition : bool, default True
        False gives the "no mapping" baseline: every frame gets the
        state's marginal model of y (mean ``mu_y``, covariance ``S_yy``),
        whatever the input.
    shrinkage : float, default 0
        Ridge shrinkage of every state's regression (see
        :func:`gaitkit.hmm.gaussian.conditional`): 0 is the paper's exact
        conditional.
    shrink_to : {"zero", "model", "all"}, default "zero"
        The regression the shrinkage pulls towards (module doc); "model"
        pools over the states whose labels share their first item (the
        model name of ``(model name, state number)``).
    conditional_covariance : {"ridge", "residual"}, default "ridge"
        The covariance that goes with the shrunk regression (module doc);
        a pooled target takes "residual" whatever is asked (the ridge form
        may not be positive definite).
    pool_shrinkage : float, default 0
        Ridge shrinkage of the pooled target regression (lam_0 of
        :func:`shrunk_regressions`).
    variance_scale : array-like, shape (ny,), optional
        Every state's conditional variance of each synthesised dimension
        times this (correlations kept): e.g. the held-out residual
        variance over the model's, as the tuning measures it
        (:mod:`gaitkit.recipe.tune`).

    Attributes
    ----------
    n_states, nx, ny : int
    offsets : ndarray, shape (S, ny)
        ``mu_y - A mu_x``.
    regressions : ndarray, shape (S, ny, nx)
        ``A = S_yx S_xx^-1``.
    covariances : ndarray, shape (S, ny, ny)
        ``S_y|x``.
    precisions : ndarray, shape (S, ny) or (S, ny, ny)
        What MLPG gets.
    weighted_offsets, weighted_regressions : ndarray
        ``P offset`` (S, ny) and ``P A`` (S, ny, nx).
    identity : bool
        True when every regression is zero (diagonal models).
    """

    state_pdf = staticmethod(state_gaussian)

    def __init__(self, gaussians, x_dims, y_dims, *, covariance="diag",
                 diag_precision="variance", labels=None, warn=True, condition=True,
                 shrinkage=0.0, shrink_to="zero", conditional_covariance="ridge",
                 pool_shrinkage=0.0, variance_scale=None):
        gaussians = list(gaussians)
        if not gaussians:
            raise GaitkitError("a mapping needs at least one state")
        if covariance not in ("diag", "full"):
            raise GaitkitError(f"covariance must be 'diag' or 'full', got {covariance!r}")
        if diag_precision not in ("variance", "precision"):
            raise GaitkitError(f"diag_precision must be 'variance' or 'precision', "
                               f"got {diag_precision!r}")
        if shrink_to not in SHRINK_TARGETS:
            raise GaitkitError(f"shrink_to must be one of {', '.join(SHRINK_TARGETS)}, "
                               f"got {shrink_to!r}")
        if conditional_covariance not in CONDITIONAL_COVARIANCES:
            raise GaitkitError(f"conditional_covariance must be one of "
                               f"{', '.join(CONDITIONAL_COVARIANCES)}, got "
                               f"{conditional_covariance!r}")
        x_dims = np.asarray(x_dims, dtype=np.intp).ravel()
        y_dims = np.asarray(y_dims, dtype=np.intp).ravel()
        if np.intersect1d(x_dims, y_dims).size:
            raise GaitkitError("observed and synthesised dimensions overlap: "
                               f"{np.intersect1d(x_dims, y_dims).tolist()}")
        if y_dims.size == 0:
            raise GaitkitError("a mapping needs at least one synthesised dimension")
        self.covariance = covariance
        self.diag_precision = diag_precision
        self.x_dims, self.y_dims = x_dims, y_dims
        self.nx, self.ny = x_dims.size, y_dims.size
        self.n_states = len(gaussians)
        self.labels = list(labels) if labels is not None else list(range(self.n_states))
        if len(self.labels) != self.n_states:
            raise GaitkitError(f"{len(self.labels)} labels for {self.n_states} states")
        self._index = {lab: i for i, lab in enumerate(self.labels)}
        S, nx, ny = self.n_states, self.nx, self.ny
        self.offsets = np.empty((S, ny))
        self.regressions = np.empty((S, ny, nx))
        self.covariances = np.empty((S, ny, ny))
        self.mu_x = np.empty((S, nx))
        self.mu_y = np.empty((S, ny))
        self.condition = bool(condition)
        self.shrinkage = float(shrinkage)
        if not pool_shrinkage >= 0:
            raise GaitkitError(f"pool_shrinkage must be >= 0, got {pool_shrinkage!r}")
        self.pool_shrinkage = float(pool_shrinkage)
        pooled = shrink_to != "zero" and self.shrinkage > 0
        self.shrink_to = shrink_to if self.shrinkage > 0 else "zero"
        self.conditional_covariance = "residual" if pooled else conditional_covariance
        full = [g.is_full for g in gaussians]
        if condition and nx and any(full) and (pooled or conditional_covariance == "residual"):
            self._shrunk(gaussians, full)
        else:
            for s, g in enumerate(gaussians):
                cond = conditional(g, x_dims if condition else [], y_dims, shrinkage)
                a = cond.regression if condition else np.zeros((ny, nx))
                self.regressions[s] = a
                self.offsets[s] = cond.mu_y - a @ g.mean[x_dims]
                self.covariances[s] = cond.covariance
                self.mu_x[s], self.mu_y[s] = g.mean[x_dims], cond.mu_y
        self.identity = not np.any(self.regressions)
        self.variance_scale = None
        if variance_scale is not None:
            scale = np.asarray(variance_scale, dtype=np.float64)
            if scale.shape != (ny,) or not np.all(np.isfinite(scale) & (scale > 0)):
                raise GaitkitError(f"variance_scale must be {ny} positive numbers (one per "
                                   f"synthesised dimension), got shape {scale.shape}")
            # S C S with S = diag(sqrt(scale)): the variances times the
            # scale, the correlations kept
            root = np.sqrt(scale)
            self.covariances = self.covariances * root[:, None] * root[None, :]
            self.variance_scale = scale
        if covariance == "full":
            prec = np.linalg.inv(self.covariances)
            self.precisions = 0.5 * (prec + np.swapaxes(prec, 1, 2))
            self.weighted_offsets = np.einsum("sij,sj->si", self.precisions, self.offsets)
            self.weighted_regressions = self.precisions @ self.regressions
        else:
            if diag_precision == "variance":
                var = np.diagonal(self.covariances, axis1=1, axis2=2)
                if np.any(var <= 0):
                    raise GaitkitError("a conditional variance is not positive")
                self.precisions = 1.0 / var
            else:
                self.precisions = np.diagonal(np.linalg.inv(self.covariances), axis1=1, axis2=2).copy()
            self.weighted_offsets = self.precisions * self.offsets
            self.weighted_regressions = self.precisions[:, :, None] * self.regressions
        if self.identity and warn and condition:
            warnings.warn("the models have no covariance between observed and synthesised "
                          "dimensions (diagonal covariances?): the mapping is the identity on "
                          "means, every frame gets its state's mean", GaitkitWarning, stacklevel=2)

    def _shrunk(self, gaussians, full):
        """Regressions and covariances of :func:`shrunk_regressions` (the full
        states; a diagonal one keeps its zero regression, and takes no part
        in the pooling)."""
        xi, yi = self.x_dims, self.y_dims
        rows = np.flatnonzero(full)
        covs = [_covariance(gaussians[s]) for s in rows]
        groups = None
        if self.shrink_to == "model":
            names = [lab[0] if isinstance(lab, tuple) else None for lab in self.labels]
            keys = {}
            groups = [keys.setdefault(names[s], len(keys)) for s in rows]
        elif self.shrink_to == "all":
            groups = np.zeros(rows.size, dtype=np.intp)
        a, c = shrunk_regressions(np.array([c[np.ix_(xi, xi)] for c in covs]),
                                  np.array([c[np.ix_(yi, xi)] for c in covs]),
                                  np.array([c[np.ix_(yi, yi)] for c in covs]),
                                  self.shrinkage, groups,
                                  residual=self.conditional_covariance == "residual",
                                  pool_shrinkage=self.pool_shrinkage)
        k = 0
        for s, g in enumerate(gaussians):
            self.mu_x[s], self.mu_y[s] = g.mean[xi], g.mean[yi]
            if full[s]:
                self.regressions[s], self.covariances[s] = a[k], c[k]
                k += 1
            else:
                self.regressions[s] = 0.0
                self.covariances[s] = np.diag(g.variance[yi])
            self.offsets[s] = self.mu_y[s] - self.regressions[s] @ self.mu_x[s]

    def map(self, state_index, x):
        """The mapped model of one frame.

        Parameters
        ----------
        state_index : int
        x : ndarray, shape (nx,)
            The observed values (``frame[x_dims]``).

        Returns
        -------
        mean : ndarray, shape (ny,)
        precision : ndarray, shape (ny,) or (ny, ny)
            Read-only view of the precomputed precision.
        """
        return (self.offsets[state_index] + self.regressions[state_index] @ x,
                self.precisions[state_index])

    def map_weighted(self, state_index, x):
        """``(P mean, P)`` of one frame: what the MLPG engines consume."""
        return (self.weighted_offsets[state_index] + self.weighted_regressions[state_index] @ x,
                self.precisions[state_index])

    def map_sequence(self, state_indices, x):
        """Mapped models of a whole sequence.

        Parameters
        ----------
        state_indices : array-like of int, shape (T,)
        x : ndarray, shape (T, nx)

        Returns
        -------
        means : ndarray, shape (T, ny)
        precisions : ndarray, shape (T, ny) or (T, ny, ny)
        """
        s, x = self._sequence(state_indices, x)
        means = self.offsets[s] + np.einsum("tij,tj->ti", self.regressions[s], x)
        return means, self.precisions[s]
