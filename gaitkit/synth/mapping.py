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
from gaitkit.hmm.gaussian import conditional
from gaitkit.hmm.model import Gaussian

__all__ = ["StateMapping", "stacked_dims", "state_gaussian"]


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
                 shrinkage=0.0):
        gaussians = list(gaussians)
        if not gaussians:
            raise GaitkitError("a mapping needs at least one state")
        if covariance not in ("diag", "full"):
            raise GaitkitError(f"covariance must be 'diag' or 'full', got {covariance!r}")
        if diag_precision not in ("variance", "precision"):
            raise GaitkitError(f"diag_precision must be 'variance' or 'precision', "
                               f"got {diag_precision!r}")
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
        for s, g in enumerate(gaussians):
            cond = conditional(g, x_dims if condition else [], y_dims, shrinkage)
            a = cond.regression if condition else np.zeros((ny, nx))
            self.regressions[s] = a
            self.offsets[s] = cond.mu_y - a @ g.mean[x_dims]
            self.covariances[s] = cond.covariance
            self.mu_x[s], self.mu_y[s] = g.mean[x_dims], cond.mu_y
        self.identity = not np.any(self.regressions)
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
