"""Gaussian maths in batch: log-likelihoods of many frames against many
states in one call, marginals and conditionals for a dimension mask.

Everything here is computed once per model set and mask; the per-frame
path only indexes and multiplies.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from gaitkit.errors import GaitkitError
from gaitkit.hmm.model import Gaussian

__all__ = ["GaussianBank", "marginal", "conditional", "ConditionalGaussian",
           "IndefiniteCovarianceError"]


class IndefiniteCovarianceError(GaitkitError, np.linalg.LinAlgError):
    """An inverse covariance that is not positive definite.

    A :class:`~gaitkit.errors.GaitkitError`, and numpy's ``LinAlgError``
    too, so that a caller that knows more (the decoder's state numbers)
    can catch it where it caught numpy's error and say so.
    """


def _as_index(dims, n):
    idx = np.arange(n) if dims is None else np.asarray(dims)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise GaitkitError(f"mask has {idx.shape[0]} entries, the Gaussian {n} dimensions")
        idx = np.flatnonzero(idx)
    idx = idx.astype(np.intp)
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise GaitkitError(f"dimension index out of range 0..{n - 1}")
    return idx


#: Gaussian -> (its inverse covariance and mean arrays, copies of them, a
#: dict of values computed from them): what the set-up of a bank or a
#: mapping derives from a full Gaussian (covariance, Cholesky factor of the
#: precision, marginals).  A reconstructor's set-up asks for each state's
#: covariance several times (decoder marginal, mapping), and the recipe
#: builds many reconstructors over one model set (evaluation conditions,
#: shrinkage candidates); an entry dies with its Gaussian.
_DERIVED = weakref.WeakKeyDictionary()


def _derived(gaussian: Gaussian) -> dict:
    """The remembered values of a full Gaussian: an empty dict again once its
    mean or inverse covariance changed (replaced, or edited in place: the
    values are compared on every call)."""
    inv, mean = gaussian.inv_covar, gaussian.mean
    hit = _DERIVED.get(gaussian)
    if (hit is not None and hit[0] is inv and hit[1] is mean and np.array_equal(hit[2], inv)
            and np.array_equal(hit[3], mean)):
        return hit[4]
    values = {}
    _DERIVED[gaussian] = (inv, mean, inv.copy(), mean.copy(), values)
    return values


def _covariance(gaussian: Gaussian) -> np.ndarray:
    """``gaussian.covariance()`` of a full Gaussian (read-only), inverted
    once while the Gaussian stays the same (:func:`_derived`)."""
    values = _derived(gaussian)
    cov = values.get("cov")
    if cov is None:
        cov = gaussian.covariance()
        cov.flags.writeable = False
        values["cov"] = cov
    return cov


def _chol_prec(gaussian: Gaussian) -> np.ndarray:
    """The Cholesky factor of a full Gaussian's precision (read-only;
    numpy's ``LinAlgError`` when it is not positive definite)."""
    values = _derived(gaussian)
    chol = values.get("chol")
    if chol is None:
        chol = np.linalg.cholesky(gaussian.inv_covar)
        chol.flags.writeable = False
        values["chol"] = chol
    return chol


def _bank_marginal(gaussian: Gaussian, idx) -> tuple:
    """``(mean, gconst, Cholesky factor of the precision)`` of the marginal
    of a full Gaussian over the dimensions `idx` (read-only, remembered)."""
    values = _derived(gaussian)
    key = ("marginal", idx.tobytes())
    parts = values.get(key)
    if parts is None:
        m = marginal(gaussian, idx)
        # a marginal's precision (the inverse of a sub-block of a
        # positive definite covariance) is positive definite too
        chol = np.linalg.cholesky(m.inv_covar)
        m.mean.flags.writeable = chol.flags.writeable = False
        parts = values[key] = (m.mean, m.compute_gconst(), chol)
    return parts


def marginal(gaussian: Gaussian, dims) -> Gaussian:
    """The marginal Gaussian of the dimensions `dims`.

    Parameters
    ----------
    gaussian : Gaussian, dimension n
    dims : array-like of int, or bool mask of shape (n,)

    Returns
    -------
    Gaussian
        A diagonal one for a diagonal input; a full one (with its own
        inverse covariance, the inverse of the covariance sub-block) for a
        full input.  Its GCONST is recomputed.
    """
    idx = _as_index(dims, gaussian.dim)
    mean = gaussian.mean[idx]
    if not gaussian.is_full:
        return Gaussian.diagonal(mean, gaussian.variance[idx])
    cov = _covariance(gaussian)[np.ix_(idx, idx)]
    return Gaussian.from_covariance(mean, cov)


@dataclass(frozen=True)
class ConditionalGaussian:
    """``p(y | x)`` of a joint Gaussian over ``[x, y]``.

    ``mean(x) = offset + regression @ x``, with ``offset = mu_y - A mu_x``,
    ``regression = A = S_yx S_xx^-1`` and ``covariance = S_yy - A S_xy``.

    Attributes
    ----------
    x_dims, y_dims : ndarray of int
    mu_x, mu_y : ndarray, shapes (nx,), (ny,)
    regression : ndarray, shape (ny, nx)
    covariance : ndarray, shape (ny, ny)
    """
    x_dims: np.ndarray
    y_dims: np.ndarray
    mu_x: np.ndarray
    mu_y: np.ndarray
    regression: np.ndarray
    covariance: np.ndarray

    def mean(self, x) -> np.ndarray:
        """Conditional mean for `x` of shape (nx,) or (T, nx)."""
        return self.mu_y + (np.asarray(x) - self.mu_x) @ self.regression.T


def conditional(gaussian: Gaussian, x_dims, y_dims, shrinkage: float = 0.0) -> ConditionalGaussian:
    """The Gaussian of `y_dims` given `x_dims` (Hueber-style mapping).

    For a diagonal Gaussian the regression is zero: the conditional mean is
    ``mu_y`` and the covariance ``diag(var_y)``.

    Parameters
    ----------
    gaussian : Gaussian
    x_dims, y_dims : array-like of int or bool mask
    shrinkage : float, >= 0
        Ridge shrinkage of the regression, relative to the input variances:
        ``A = S_yx (S_xx + shrinkage diag(S_xx))^-1`` and ``S_y|x = S_yy -
        A S_xy``.  0 (the default) is the exact conditional; larger values
        pull the mapping towards the state mean, which generalises better
        when the covariances come from few frames per state.
    """
    if not shrinkage >= 0:
        raise GaitkitError(f"shrinkage must be >= 0, got {shrinkage!r}")
    n = gaussian.dim
    xi, yi = _as_index(x_dims, n), _as_index(y_dims, n)
    mu_x, mu_y = gaussian.mean[xi], gaussian.mean[yi]
    if not gaussian.is_full:
        return ConditionalGaussian(xi, yi, mu_x, mu_y,
                                   np.zeros((yi.size, xi.size)),
                                   np.diag(gaussian.variance[yi]))
    cov = _covariance(gaussian)
    s_xx = cov[np.ix_(xi, xi)]
    s_yx = cov[np.ix_(yi, xi)]
    s_yy = cov[np.ix_(yi, yi)]
    if shrinkage:
        s_xx = s_xx + shrinkage * np.diag(np.diag(s_xx))
    # A = S_yx S_xx^-1, solved rather than inverted.
    a = np.linalg.solve(s_xx, s_yx.T).T if xi.size else np.zeros((yi.size, 0))
    c = s_yy - a @ s_yx.T
    return ConditionalGaussian(xi, yi, mu_x, mu_y, a, 0.5 * (c + c.T))


def _check_parameters(gaussians, labels=None):
    """Refuse Gaussians the bank cannot score, naming the first bad one.

    An MMF read by :mod:`gaitkit.htk.mmf` has passed these checks already;
    this catches model sets built or edited in code (a NaN mean from a
    failed update, a precision that lost definiteness), which would
    otherwise surface as numpy's ``LinAlgError`` or silent NaN scores.

    Returns
    -------
    list of ndarray or None
        The Cholesky factor of each precision matrix (full Gaussians).
    """
    chol_prec = []
    for s, g in enumerate(gaussians):
        name = f"Gaussian {labels[s]!s}" if labels is not None else f"Gaussian {s}"
        if not np.all(np.isfinite(g.mean)):
            raise GaitkitError(f"{name}: the mean has a value that is not finite")
        if g.is_full:
            if not np.all(np.isfinite(g.inv_covar)):
                raise GaitkitError(f"{name}: the inverse covariance has a value that is "
                                   f"not finite")
            try:
                chol_prec.append(_chol_prec(g))
            except np.linalg.LinAlgError:
                raise IndefiniteCovarianceError(f"{name}: the inverse covariance is not "
                                                f"positive definite") from None
        elif not np.all(np.isfinite(g.variance) & (g.variance > 0)):
            k = int(np.flatnonzero(~(np.isfinite(g.variance) & (g.variance > 0)))[0])
            raise GaitkitError(f"{name}: variance {k} is {g.variance[k]}; variances must be "
                               f"positive and finite")
    return chol_prec or None


class GaussianBank:
    """A stack of Gaussians, all diagonal or all full, scored in one call.

    Parameters
    ----------
    gaussians : sequence of Gaussian, length S
    dims : array-like of int or bool mask, optional
        Observed dimensions: the bank then holds the marginals (computed
        once here).
    use_file_gconst : bool, default True
        Use a GCONST read from a file (HTK does) when scoring all
        dimensions; marginals always recompute theirs.
    labels : sequence of str, optional
        A name per Gaussian (e.g. ``"R[3]"``) for error messages.

    Raises
    ------
    GaitkitError
        Gaussians of mixed kinds or sizes; a mean or variance that is not
        finite, a variance that is not positive, or an inverse covariance
        that is not positive definite (named by its label or index).

    Notes
    -----
    For full covariances the bank holds the Cholesky factor ``L`` of each
    precision matrix (``P = L L^T``), so that the Mahalanobis term is
    ``|(x - mu)^T L|^2``: one batched matrix product for all states.
    """

    def __init__(self, gaussians, dims=None, use_file_gconst=True, labels=None):
        gaussians = list(gaussians)
        if not gaussians:
            raise GaitkitError("a Gaussian bank needs at least one Gaussian")
        kinds = {g.is_full for g in gaussians}
        if len(kinds) != 1:
            raise GaitkitError("a Gaussian bank cannot mix diagonal and full Gaussians")
        self.full = kinds.pop()
        n = gaussians[0].dim
        if any(g.dim != n for g in gaussians):
            raise GaitkitError("Gaussians of different dimensions in one bank")
        chol_prec = _check_parameters(gaussians, labels)
        self.dims = None if dims is None else _as_index(dims, n)
        self.size = len(gaussians)
        if dims is not None and self.full:
            parts = [_bank_marginal(g, self.dims) for g in gaussians]
            self.dim = self.dims.size
            self.means = np.stack([p[0] for p in parts])                 # (S, n)
            self.gconsts = np.array([p[1] for p in parts])
            chol_prec = [p[2] for p in parts]
        else:
            if dims is not None:
                gaussians = [marginal(g, dims) for g in gaussians]
                use_file_gconst = False
            self.dim = gaussians[0].dim
            self.means = np.stack([g.mean for g in gaussians])          # (S, n)
            if use_file_gconst:
                self.gconsts = np.array([g.log_norm() for g in gaussians])
            else:
                self.gconsts = np.array([g.compute_gconst() for g in gaussians])
        if self.full:
            self.chol_prec = np.stack(chol_prec)
            self.inv_var = None
        else:
            self.inv_var = 1.0 / np.stack([g.variance for g in gaussians])   # (S, n)
            self.chol_prec = None
            # log N = -0.5 (g + sum x^2 w - 2 x.(mu w) + sum mu^2 w)
            self._mu_w = self.means * self.inv_var
            self._const = self.gconsts + np.sum(self.means * self._mu_w, axis=1)

    def log_likelihoods(self, x) -> np.ndarray:
        """Log-likelihood of every frame against every Gaussian.

        Parameters
        ----------
        x : array-like, shape (T, n)
            Frames; when the bank was built with `dims`, either the full
            vectors (they are indexed here) or already the observed part.

        Returns
        -------
        ndarray, shape (T, S)
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            return self.log_likelihoods(x[None])[0]
        if self.dims is not None and x.shape[1] != self.dim:
            x = x[:, self.dims]
        if x.shape[1] != self.dim:
            raise GaitkitError(f"frames have {x.shape[1]} dimensions, the models {self.dim}")
        if not self.full:
            maha = (x * x) @ self.inv_var.T - 2.0 * (x @ self._mu_w.T)
            return -0.5 * (maha + self._const)
        out = np.empty((x.shape[0], self.size))
        for s in range(self.size):
            z = (x - self.means[s]) @ self.chol_prec[s]
            out[:, s] = np.einsum("ij,ij->i", z, z)
        return -0.5 * (out + self.gconsts)
