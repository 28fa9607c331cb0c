"""Full covariances that survive being written: inversion, regularisation, checks.

HTK keeps a full covariance as its inverse, and an MMF stores that inverse
rounded: ``%e`` with 7 significant digits in a text file (a relative error
of at most 5e-7 per entry), float32 in a binary one (6e-8), and HTK holds
it in float32 in memory.  An estimate from few frames in many dimensions
(HInit's uniform segmentation of a 189-dim corpus) can be positive definite
in float64 and yet not after that rounding: the model as written cannot be
read back and scored.

The rule used here (:func:`invert_covariance`):

* Let ``P`` be the inverse covariance and ``Q = D^-1/2 P D^-1/2``, with
  ``D = diag(P)``, its unit-diagonal form.  Rounding each entry with a
  relative error of at most ``u`` (``ROUND_OFF`` = 6e-7, covering the text
  and binary formats and float32) scales each entry of ``Q`` by the same
  ``1 + delta_ij``, so the perturbation ``E`` has
  ``||E||_2 <= ||E||_F <= u ||Q||_F`` and, by Weyl's inequality, moves the
  smallest eigenvalue of ``Q`` by at most ``u ||Q||_F``.
* The *written margin* of ``P`` is ``lambda_min(Q) / (u ||Q||_F)``
  (:func:`written_margin`).  Above 1, no rounding within ``u`` can make
  the written inverse indefinite.  Real rounding errors are independent and
  spread over ``[-u, u]``: a symmetric matrix of such errors has a spectral
  norm of about ``2 u ||Q||_F / sqrt(3 n)`` (about ``2 sigma sqrt(n)`` for
  entries of standard deviation ``sigma``; checked numerically), so the
  smallest eigenvalue typically moves by at most ``1.15 / (margin sqrt n)``
  of itself (first order, ``v' E v``, it moves less still).  A covariance is accepted when its margin reaches
  :func:`required_margin` ``(n) = max(1, 11.5 / sqrt(n))``: positive
  definite whatever the rounding, and a typical change of its smallest
  eigenvalue of at most 10 %.  (Scale-free: it depends neither on the
  units of the dimensions nor on the file's exponents.  The
  full-covariance HTK fixtures, 63 dims, have margins of 56 and more; the
  162-dim walking set of ``tools/bench_herest.py``, which HTK trains, 2.2
  to 5.9: none of them is touched.)
* Otherwise a ridge ``lambda * d`` is added to the covariance's diagonal
  (``d`` the variance floor when one is given, else the covariance's own
  diagonal), with the smallest ``lambda`` of the ladder 1e-6, 2e-6, 5e-6,
  1e-5, ... 100 that passes; the chosen inverse is then rounded as a text
  MMF and float32 (:func:`round_as_written`) and must still factorise
  (Cholesky), which the bound guarantees.
"""
from __future__ import annotations

import numpy as np

from gaitkit.errors import GaitkitError

__all__ = ["ROUND_OFF", "MARGIN", "RIDGES", "invert_covariance", "written_margin",
           "required_margin",
           "round_as_written", "indefinite_gaussians", "check_positive_definite",
           "regularised_message", "smallest_unit_eigenvalue"]

#: Largest relative error of one written inverse-covariance entry: half a
#: unit in the 7th significant digit (``%e``), plus float32's 2**-24.
ROUND_OFF = 6e-7

#: The accepted typical change of the smallest eigenvalue is 1 / MARGIN.
MARGIN = 10.0

#: The ridge scales tried, in order (after 0).
RIDGES = tuple(float(f"{m}e{e}") for e in range(-6, 3) for m in (1, 2, 5)
               if float(f"{m}e{e}") <= 100.0)


def required_margin(n, margin=MARGIN) -> float:
    """The smallest accepted written margin for `n` dimensions.

    ``max(1, margin * 2 / sqrt(3 n))``: at least the worst-case guarantee
    (1), and enough that random rounding typically moves the smallest
    eigenvalue by at most ``1 / margin`` of itself (see the module
    docstring).
    """
    return max(1.0, margin * 2.0 / np.sqrt(3.0 * max(int(n), 1)))


def _unit_diagonal(m):
    """``D^-1/2 M D^-1/2`` and ``sqrt(diag M)``, or ``(None, None)``."""
    m = np.asarray(m, dtype=np.float64)
    d = np.diag(m)
    if d.size == 0 or not np.all(d > 0) or not np.all(np.isfinite(m)):
        return None, None
    s = np.sqrt(d)
    return m / np.outer(s, s), s


def written_margin(inv) -> float:
    """How far the inverse covariance `inv` is from losing positive
    definiteness when written.

    Parameters
    ----------
    inv : ndarray, shape (n, n)
        An inverse covariance (precision) matrix.

    Returns
    -------
    float
        ``lambda_min(Q) / (ROUND_OFF * ||Q||_F)`` with ``Q`` the
        unit-diagonal form of `inv` (symmetrised): above 1 the rounding of a
        text or binary MMF cannot make it indefinite.  ``-inf`` when the
        diagonal is not positive or an entry is not finite; negative when
        `inv` is already indefinite.
    """
    p = np.asarray(inv, dtype=np.float64)
    q, _ = _unit_diagonal(0.5 * (p + p.T))
    if q is None:
        return -np.inf
    w = np.linalg.eigvalsh(q)
    return float(w[0] / (ROUND_OFF * np.linalg.norm(q)))


def round_as_written(inv) -> np.ndarray:
    """`inv` as a text MMF stores it (7 significant digits) and HTK holds it
    (float32), back in float64.

    Parameters
    ----------
    inv : ndarray

    Returns
    -------
    ndarray, same shape, float64
    """
    a = np.asarray(inv, dtype=np.float64)
    out = a.copy()
    nz = np.isfinite(a) & (a != 0.0)
    expo = np.floor(np.log10(np.abs(a[nz])))
    scale = 10.0 ** expo
    out[nz] = np.round(a[nz] / scale, 6) * scale
    return out.astype(np.float32).astype(np.float64)


def _factorises(m) -> bool:
    try:
        np.linalg.cholesky(m)
        return True
    except np.linalg.LinAlgError:
        return False


def has_written_margin(inv, need) -> bool:
    """``written_margin(inv) >= need``, without the eigenvalues.

    ``lambda_min(Q) >= c`` exactly when ``Q - c I`` is positive
    semi-definite, which one Cholesky factorisation tells (a tenth of the
    cost of :func:`numpy.linalg.eigvalsh` at 162 dimensions; the trainer
    asks this for every state at every iteration).

    Parameters
    ----------
    inv : ndarray, shape (n, n)
    need : float
        The margin asked for (:func:`required_margin`).
    """
    p = np.asarray(inv, dtype=np.float64)
    q, _ = _unit_diagonal(0.5 * (p + p.T))
    if q is None:
        return False
    c = need * ROUND_OFF * np.linalg.norm(q)
    return _factorises(q - c * np.eye(q.shape[0]))


def _lower_inverse(low, base=32):
    """The inverse of a lower-triangular matrix, blockwise: ``[[A, 0], [B,
    C]]^-1 = [[A^-1, 0], [-C^-1 B A^-1, C^-1]]``, numpy's ``inv`` on the
    blocks of `base` rows or fewer.  A third of the products of a general
    inverse (LU), in matrix products: about 4x faster than ``inv`` at 162
    dimensions, where the trainer inverts every state's factor at every
    iteration (numpy has no triangular inverse, and scipy's would add its
    import to every tool's start)."""
    n = low.shape[0]
    if n <= base:
        return np.linalg.inv(low)
    h = n // 2
    a_inv = _lower_inverse(low[:h, :h], base)
    c_inv = _lower_inverse(low[h:, h:], base)
    out = np.zeros_like(low)
    out[:h, :h] = a_inv
    out[h:, h:] = c_inv
    out[h:, :h] = -(c_inv @ (low[h:, :h] @ a_inv))
    return out


def _try(cov, scale, ridge, need):
    """The inverse of ``cov + ridge * diag(scale)`` if its written margin
    reaches `need`, else None."""
    m = cov + np.diag(ridge * scale) if ridge else cov
    corr, s = _unit_diagonal(m)
    if corr is None:
        return None
    try:
        chol = np.linalg.cholesky(corr)
    except np.linalg.LinAlgError:
        return None
    inv_chol = _lower_inverse(chol)
    inv = (inv_chol.T @ inv_chol) / np.outer(s, s)
    inv = 0.5 * (inv + inv.T)
    return inv if has_written_margin(inv, need) else None


def invert_covariance(cov, floor=None, min_rcond=None, *, margin=MARGIN):
    """Invert a covariance matrix, regularising it until its inverse can be
    written to an MMF and read back positive definite.

    The inverse is accepted when its written margin (:func:`written_margin`:
    the smallest eigenvalue of its unit-diagonal form over the largest
    change that 7-digit or float32 rounding can cause) reaches
    :func:`required_margin` ``(n, margin)`` = ``max(1, 11.5 / sqrt(n))`` for
    the default `margin` 10, and its copy rounded as a text MMF factorises.
    Otherwise ``lambda * d`` is added to the diagonal of `cov`, ``d`` the
    variance floor when given (else the diagonal of `cov`), with the
    smallest ``lambda`` of :data:`RIDGES` (1e-6, 2e-6, 5e-6, 1e-5, ... 100)
    that passes (found by bisection over the ladder, then checked).  HTK
    stops with an error on such a covariance; see the module docstring for
    the derivation.

    Parameters
    ----------
    cov : ndarray, shape (n, n)
        The covariance (any units).
    floor : ndarray, shape (n,), optional
        The variance floor (same units): the shape of the ridge.
    min_rcond : float, optional
        An additional bound: the reciprocal condition number of the inverse's
        unit-diagonal form must reach it.
    margin : float
        The accepted typical change of the smallest eigenvalue is
        ``1 / margin`` of itself.

    Returns
    -------
    inv : ndarray, shape (n, n)
        The symmetric inverse.
    ridge : float
        The ``lambda`` used (0.0 when none was needed).

    Raises
    ------
    numpy.linalg.LinAlgError
        Not even ``lambda = 100`` helps (e.g. NaN entries).
    """
    cov = np.asarray(cov, dtype=np.float64)
    cov = 0.5 * (cov + cov.T)
    diag = np.diag(cov)
    top = float(np.max(np.abs(diag))) if diag.size and np.all(np.isfinite(diag)) else 0.0
    scale = np.asarray(floor, dtype=np.float64) if floor is not None else np.abs(diag)
    scale = np.where(scale > 0, scale, max(top, 1e-300) * 1e-6)
    need = required_margin(cov.shape[0], margin)

    def accept(ridge):
        inv = _try(cov, scale, ridge, need)
        if inv is None:
            return None
        if min_rcond is not None:
            w = np.linalg.eigvalsh(_unit_diagonal(inv)[0])
            if w[0] < min_rcond * w[-1]:
                return None
        return inv if _factorises(round_as_written(inv)) else None

    inv = accept(0.0)
    if inv is not None:
        return inv, 0.0
    # bisection for the first passing rung (the margin grows with the ridge),
    # then a walk upwards in case it does not quite
    lo, hi = -1, len(RIDGES) - 1
    found = {}
    while hi - lo > 1:
        mid = (lo + hi) // 2
        found[mid] = accept(RIDGES[mid])
        if found[mid] is not None:
            hi = mid
        else:
            lo = mid
    for k in range(hi, len(RIDGES)):
        inv = found[k] if k in found else accept(RIDGES[k])
        if inv is not None:
            return inv, RIDGES[k]
    raise np.linalg.LinAlgError("covariance cannot be regularised")


def regularised_message(tool, where, ridge, *, floor_given, frames=None, dims=None) -> str:
    """The warning (and trace) text for a regularised covariance."""
    source = f" from {frames} frames in {dims} dims" if frames is not None else ""
    what = "variance floor" if floor_given else "its diagonal"
    return (f"{tool}: {where}: covariance{source} singular or too ill-conditioned to "
            f"stay positive definite when written; regularised with {ridge:g} x {what} "
            "on the diagonal")


def smallest_unit_eigenvalue(p) -> float:
    """The smallest eigenvalue of the unit-diagonal form of `p` (``nan``
    when its diagonal is not positive or an entry is not finite)."""
    q, _ = _unit_diagonal(0.5 * (np.asarray(p, dtype=np.float64) + np.asarray(p).T))
    return float(np.linalg.eigvalsh(q)[0]) if q is not None else float("nan")


def indefinite_gaussians(model_set):
    """The full-covariance Gaussians of `model_set` whose inverse covariance
    is not positive definite.

    Parameters
    ----------
    model_set : ModelSet

    Returns
    -------
    list of (str, int, int, Gaussian, float)
        Model name, HTK state index (2-based), mixture index (1-based; 0
        when the stream has one Gaussian), the
        Gaussian and the smallest eigenvalue of its unit-diagonal form
        (``nan`` when the diagonal is not positive).  A tied Gaussian is
        listed once, at its first owner.
    """
    seen = set()
    bad = []
    for hmm in model_set:
        for k, state in enumerate(hmm.states):
            for stream in state.streams:
                for m, mix in enumerate(stream.mixtures, start=1):
                    g = mix.gaussian
                    if not g.is_full or id(g) in seen:
                        continue
                    seen.add(id(g))
                    if _factorises(g.inv_covar):
                        continue
                    low = smallest_unit_eigenvalue(g.inv_covar)
                    bad.append((hmm.name, k + 2, m if len(stream.mixtures) > 1 else 0,
                                g, low))
    return bad


def check_positive_definite(model_set, tool, describe=None) -> None:
    """Stop with a clear error if a full covariance of `model_set` cannot be scored.

    Parameters
    ----------
    model_set : ModelSet
    tool : str
        Named first in the message (``"HRest"``).
    describe : callable, optional
        ``describe(model_name, gaussian) -> str`` saying where the Gaussian
        came from (e.g. ``"in file models/hinit/L"``); default nothing.

    Raises
    ------
    GaitkitError
        Naming the model, the state, the mixture when there are several,
        the file and the smallest eigenvalue, for the first bad Gaussian
        (and how many there are).
    """
    bad = indefinite_gaussians(model_set)
    if not bad:
        return
    name, state, mix, g, low = bad[0]
    where = f" {describe(name, g)}" if describe is not None else ""
    part = f"model {name!r} state {state}" + (f" mixture {mix}" if mix else "")
    more = f" ({len(bad) - 1} more Gaussian(s) likewise)" if len(bad) > 1 else ""
    raise GaitkitError(
        f"{tool}: {part}{where}: the inverse covariance <INVCOVAR> is not positive "
        f"definite (smallest eigenvalue of its unit-diagonal form {low:.3g}), so it "
        f"has no Gaussian density{more}; re-estimate the model with gaitkit's HInit, "
        "which regularises covariances so that they stay positive definite when "
        "written")
