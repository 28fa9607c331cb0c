"""Maximum-likelihood parameter generation (MLPG), as HTS's HMGenS does it.

Given, for every frame ``t``, the mean ``mu_t`` and precision ``P_t`` of the
observation vector ``o_t = [c_t, delta c_t, delta^2 c_t, ...]`` (one block
of ``dim`` values per window, window-major), the static trajectory ``c``
maximising ``sum_t log N(W_t c; mu_t, P_t^-1)`` solves

    (W^T P W) c = W^T P mu

(Tokuda et al., 2000).  ``W^T P W`` is banded: its half-bandwidth is the
widest window span ``max(right - left)`` (2 for the usual windows), and it
is solved with a banded Cholesky factorisation (LAPACK ``dpbsv``).

Layout conventions
------------------
``means``, ``weighted_means`` : ndarray, shape (T, n_windows * dim)
    Window-major per frame: ``[:, w * dim + d]`` is window ``w`` of static
    dimension ``d``.  ``weighted_means`` are ``P mu`` (HTS's ``mseq``, the
    first half of a ``.par_pdf`` frame).
``precisions`` : ndarray, shape (T, n_windows * dim) for diagonal
    covariances (inverse variances), or (T, n_windows * dim, n_windows *
    dim) for full ones (precision blocks coupling the dimensions of a
    frame).

Edge handling (HMGenS's): a row of window ``w`` at frame ``t`` whose
offsets ``t + left .. t + right`` leave ``[0, T)`` is dropped (precision
0), so the delta and acceleration of the usual windows are unused at the
first and last frame; the static window is always used.  In the
full-covariance case gaitkit drops the rows *and columns* of a dropped
window; HTS zeroes the entries whose later-ordered dimension is dropped.
The two agree whenever, within a frame, dropped windows come after kept
ones (true for static, delta, acceleration, where both dynamic windows
reach one frame).

Diagonal covariances: the ``dim`` static dimensions are independent; they
are stacked into one block-diagonal banded system and solved in one LAPACK
call (the bandwidth stays that of one dimension).  Full covariances: the
unknowns are ordered frame-major (``t * dim + d``) and the half-bandwidth
is ``(span + 1) * dim - 1``.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.linalg import blas, lapack

from gaitkit.errors import ConvergenceError, GaitkitError
from gaitkit.synth import _jit
from gaitkit.synth.windows import as_windows, edge_mask

__all__ = ["MLPGSystem", "mlpg", "mlpg_weighted", "pdf_sequence", "weight_means",
           "solve_banded_many"]

# Load the compiled kernels (numba, optional) with the module, so that a
# first solve does not pay numba's import.
_jit.kernels()

# A dense operator is used while it stays this small (elements); beyond
# that a sparse one keeps batch MLPG linear in T.
_DENSE_LIMIT = 200_000


def _check_covariance(covariance):
    if covariance not in ("diag", "full"):
        raise GaitkitError(f"covariance must be 'diag' or 'full', got {covariance!r}")
    return covariance


def weight_means(means, precisions) -> np.ndarray:
    """``P mu`` per frame, for diagonal (T, K) or full (T, K, K) precisions."""
    means = np.asarray(means, dtype=np.float64)
    precisions = np.asarray(precisions, dtype=np.float64)
    if precisions.ndim == means.ndim:
        return means * precisions
    return np.einsum("...ij,...j->...i", precisions, means)


class _NotPositive(Exception):
    def __init__(self, info):
        super().__init__(info)
        self.info = info


def solve_banded_many(ab, rhs) -> np.ndarray:
    """Solve many small symmetric positive definite band systems at once.

    A Cholesky factorisation vectorised over the systems: the loops run
    over the ``n`` unknowns and the band, each step one array operation
    over every system.  For narrow bands (HTS windows: half-bandwidth 2)
    and many systems this is far faster than one LAPACK band call on their
    concatenation, whose blocked kernels are made for wide bands.

    Parameters
    ----------
    ab : ndarray, shape (kd + 1, n, S)
        Lower band storage of the S matrices: ``ab[u, i, s] = A_s[i + u, i]``.
    rhs : ndarray, shape (n, S)

    Returns
    -------
    ndarray, shape (n, S)

    Raises
    ------
    GaitkitError
        A matrix that is not positive definite (the system and unknown named).
    """
    kd = ab.shape[0] - 1
    n = ab.shape[1]
    low = np.empty_like(ab)
    for i in range(n):
        acc = ab[0, i].copy()
        for u in range(1, min(kd, i) + 1):
            acc -= low[u, i - u] ** 2
        if not np.all(acc > 0):
            s = int(np.flatnonzero(~(acc > 0))[0])
            raise GaitkitError(f"MLPG: system {s} is not positive definite at unknown {i}")
        diag = np.sqrt(acc, out=low[0, i])
        for u in range(1, min(kd, n - 1 - i) + 1):
            acc = ab[u, i].copy()
            for v in range(1, min(kd - u, i) + 1):
                acc -= low[u + v, i - v] * low[v, i - v]
            np.divide(acc, diag, out=low[u, i])
    x = np.array(rhs, dtype=np.float64)
    for i in range(n):                      # forward: L y = b
        for u in range(1, min(kd, i) + 1):
            x[i] -= low[u, i - u] * x[i - u]
        x[i] /= low[0, i]
    for i in range(n - 1, -1, -1):          # backward: L^T x = y
        for u in range(1, min(kd, n - 1 - i) + 1):
            x[i] -= low[u, i] * x[i + u]
        x[i] /= low[0, i]
    return x


def band_tail_solve(ab, rhs, kd, first) -> np.ndarray:
    """The last frames of ``dim`` independent banded SPD systems.

    Parameters
    ----------
    ab : ndarray, shape (dim, n, kd + 1), C-contiguous
        Lower band storage, ``ab[i, t, u] = A_i[t + u, t]`` (entries with
        ``t + u >= n`` must be 0).  Overwritten by the Cholesky factor.
    rhs : ndarray, shape (dim, n), C-contiguous
        Overwritten.
    kd : int
        Half-bandwidth.
    first : int
        Return the frames ``first .. n - 1``.

    Returns
    -------
    ndarray, shape (n - first, dim)

    Notes
    -----
    Read as bytes, `ab` is LAPACK's lower band storage ``(kd + 1, dim * n)``
    (Fortran order) of the block-diagonal system of all dimensions, so one
    ``dpbtrf`` call factors them all, ``A = L L^T``.  The forward
    substitution ``L y = b`` is one ``dtbsv`` call; of the backward one,
    ``L^T c = y``, only the first ``n - first`` steps are needed, because
    it runs from the last frame back and a frame's value depends only on
    the later ones: they are the backward substitution of the trailing
    ``(n - first)``-square block of every ``L^T``.  With ``first = n - 1``
    (C=1, F=0) that is one division, ``c[n-1] = y[n-1] / L[n-1, n-1]``.
    The values are those of the full solve (``dpbsv``) bit for bit.
    """
    d, n = rhs.shape
    c, info = lapack.dpbtrf(ab.reshape(d * n, kd + 1).T, lower=1, overwrite_ab=1)
    if info != 0:
        raise _NotPositive(info)
    y = blas.dtbsv(kd, c, rhs.reshape(d * n), lower=1, overwrite_x=1)
    k = n - first
    if k == 1:
        last = slice(n - 1, d * n, n)
        return (y[last] / c[0, last])[None, :]
    if k == n:
        # a copy: dtbsv works in place in `rhs`, which the caller reuses
        return blas.dtbsv(kd, c, y, lower=1, trans=1, overwrite_x=1).reshape(d, n).T.copy()
    tail = np.ascontiguousarray(c.T.reshape(d, n, kd + 1)[:, first:, :])
    x = blas.dtbsv(kd, tail.reshape(d * k, kd + 1).T,
                   np.ascontiguousarray(y.reshape(d, n)[:, first:]).reshape(d * k),
                   lower=1, trans=1, overwrite_x=1)
    return x.reshape(d, k).T.copy()         # a copy: x may be a view of `rhs`


# Band work buffers of the LAPACK fallback stay below this many values
# (a few dimensions at a time): the memory of a long utterance's solve is
# then the output plus ~20 MB, not a band of every dimension at once.
_CHUNK_VALUES = 1_000_000


def _diag_lapack(windows, keep, values, precisions, weighted, kd, out, fail):
    """Batch diagonal MLPG with LAPACK, a few dimensions at a time.

    For each block of dimensions the band of ``W^T P W`` (LAPACK's lower
    band storage, all the block's systems one after the other) and
    ``W^T P mu`` are accumulated with one array operation per pair of
    window taps, then factored and solved in place (``dpbtrf``,
    ``dpbtrs``).  Fills and returns `out`, shape (n, dim).
    """
    n, dim = out.shape
    chunk = max(1, min(dim, _CHUNK_VALUES // (n * (kd + 1))))
    dropped = [np.flatnonzero(~keep[:, w]) for w in range(len(windows))]
    for d0 in range(0, dim, chunk):
        d1 = min(dim, d0 + chunk)
        c = d1 - d0
        band = np.zeros((kd + 1, c, n))          # band[u, i, t] = A_i[t + u, t]
        rhs = np.zeros((c, n))
        pm = np.empty((c, n))
        bm = np.empty((c, n))
        tmp = np.empty((c, n))
        for w, win in enumerate(windows):
            cols = slice(w * dim + d0, w * dim + d1)
            np.copyto(pm, precisions[:, cols].T)
            if weighted:
                np.copyto(bm, values[:, cols].T)
            else:
                np.multiply(values[:, cols].T, pm, out=bm)
            if dropped[w].size:
                pm[:, dropped[w]] = 0.0
                bm[:, dropped[w]] = 0.0
            taps = [(j, cj) for j, cj in zip(range(win.left, win.right + 1),
                                             win.coefficients) if cj != 0.0]
            for j, cj in taps:
                lo, hi = max(0, -j), min(n, n - j)      # rows whose tap j is inside
                if hi <= lo:
                    continue
                m = hi - lo
                np.multiply(bm[:, lo:hi], cj, out=tmp[:, :m])
                rhs[:, lo + j:hi + j] += tmp[:, :m]
                for k, ck in taps:
                    if k > j:
                        break
                    lo2 = max(lo, -k)
                    if hi <= lo2:
                        continue
                    m = hi - lo2
                    np.multiply(pm[:, lo2:hi], cj * ck, out=tmp[:, :m])
                    band[j - k, :, lo2 + k:hi + k] += tmp[:, :m]
        del pm, bm, tmp
        # LAPACK's lower band storage of the c systems one after the other:
        # (kd + 1, c * n), Fortran order, i.e. (c, n, kd + 1) in C order
        ab = np.ascontiguousarray(band.transpose(1, 2, 0)).reshape(c * n, kd + 1).T
        del band
        low, info = lapack.dpbtrf(ab, lower=1, overwrite_ab=1)
        if info != 0:
            fail(info + d0 * n if info > 0 else info, per_dim=True)
        x, info = lapack.dpbtrs(low, rhs.reshape(c * n, 1), lower=1, overwrite_b=1)
        if info != 0:
            fail(info, per_dim=True)
        out[:, d0:d1] = x.reshape(c, n).T
    return out


class MLPGSystem:
    """The structure of the MLPG normal equations for a fixed number of
    frames, computed once; :meth:`solve` only fills in the numbers.

    Parameters
    ----------
    windows : sequence of Window (or anything :func:`as_windows` takes)
    n_frames : int
    dim : int
        Number of static dimensions.
    covariance : {"diag", "full"}
    drop_edges : bool, default True
        Drop the window rows that leave ``[0, n_frames)`` (HMGenS).  With
        False a row keeps the offsets that stay inside (zero padding).
    keep : ndarray of bool, shape (n_frames, n_windows), optional
        Explicit row mask (overrides `drop_edges`).

    Notes
    -----
    Diagonal case: :meth:`solve` accumulates the band of ``W^T P W`` and
    ``W^T P mu`` straight from the frame arrays (no per-frame blocks, no
    map over the whole utterance) and solves it in place, dimension by
    dimension with the compiled kernel when numba is installed, else a few
    dimensions at a time with LAPACK ``dpbtrf``/``dpbtrs`` (see
    ``tools/bench_mlpg.py``).  The window engine's tail solve
    (:meth:`_solve_diag_tail`) uses two precomputed dense maps instead.
    """

    def __init__(self, windows, n_frames, dim, *, covariance="diag", drop_edges=True,
                 keep=None):
        self.windows = as_windows(windows)
        self.n_frames = int(n_frames)
        self.dim = int(dim)
        self.covariance = _check_covariance(covariance)
        if self.n_frames < 1 or self.dim < 1:
            raise GaitkitError(f"MLPG needs at least one frame and one dimension, "
                               f"got {self.n_frames} frames, {self.dim} dimensions")
        nw = len(self.windows)
        self.n_windows = nw
        self.vec_size = nw * self.dim
        if keep is None:
            if drop_edges:
                keep = edge_mask(self.windows, self.n_frames)
            else:
                keep = np.ones((self.n_frames, nw), dtype=bool)
        keep = np.asarray(keep, dtype=bool)
        if keep.shape != (self.n_frames, nw):
            raise GaitkitError(f"row mask has shape {keep.shape}, expected {(self.n_frames, nw)}")
        self.keep = keep
        self.span = max(w.right - w.left for w in self.windows)
        self._lo = min(w.left for w in self.windows)
        self._hi = max(w.right for w in self.windows)
        if self.covariance == "full":
            self._build_full()
        # the diagonal case needs no structure beyond `keep`, except the
        # dense maps of _solve_diag_tail (built on first use)

    # ----------------------------------------------------------- diagonal
    def _build_diag(self):
        n, nw, kd = self.n_frames, self.n_windows, self.span
        band_r, band_c, band_v = [], [], []
        rhs_r, rhs_c, rhs_v = [], [], []
        tau = np.arange(n)
        for w, win in enumerate(self.windows):
            rows = tau[self.keep[:, w]]
            col = rows * nw + w
            for j in range(win.left, win.right + 1):
                cj = win.coef(j)
                if cj == 0.0:
                    continue
                ok = (rows + j >= 0) & (rows + j < n)
                rhs_r.append(rows[ok] + j)
                rhs_c.append(col[ok])
                rhs_v.append(np.full(ok.sum(), cj))
                for k in range(win.left, j + 1):
                    ck = win.coef(k)
                    if ck == 0.0:
                        continue
                    ok2 = ok & (rows + k >= 0)
                    u = j - k
                    band_r.append(u * n + rows[ok2] + k)
                    band_c.append(col[ok2])
                    band_v.append(np.full(ok2.sum(), cj * ck))
        shape_map = ((kd + 1) * n, n * nw)
        shape_w = (n, n * nw)
        cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
        m = sparse.coo_matrix((cat(band_v), (cat(band_r).astype(np.intp), cat(band_c).astype(np.intp))),
                              shape=shape_map).tocsr()
        wt = sparse.coo_matrix((cat(rhs_v), (cat(rhs_r).astype(np.intp), cat(rhs_c).astype(np.intp))),
                               shape=shape_w).tocsr()
        if shape_map[0] * shape_map[1] <= _DENSE_LIMIT:
            m, wt = m.toarray(), wt.toarray()
        self._map, self._wt = m, wt

    def _tail_maps(self):
        """Dense maps for :meth:`_solve_diag_tail`, built on first use.

        ``band_t[tau * nw + w, t * (kd + 1) + u]`` is the weight of
        precision ``p[tau, w]`` in ``A[t + u, t]``, so ``p.T @ band_t``
        (shape (dim, n (kd + 1))) is, read as bytes, LAPACK's lower band
        storage of all dimensions' systems one after the other (Fortran
        order, ``(kd + 1, dim * n)``): no transpose or copy is needed
        before ``dpbtrf``.  ``rhs_t`` does the same for ``W^T P mu``.
        """
        maps = getattr(self, "_tail", None)
        if maps is None:
            self._build_diag()
            n, kd = self.n_frames, self.span
            m = self._map.toarray() if sparse.issparse(self._map) else self._map
            wt = self._wt.toarray() if sparse.issparse(self._wt) else self._wt
            # m rows are u * n + t; reorder them to t * (kd + 1) + u
            band_t = np.ascontiguousarray(
                m.reshape(kd + 1, n, -1).transpose(2, 1, 0).reshape(-1, n * (kd + 1)))
            maps = self._tail = (band_t, np.ascontiguousarray(wt.T),
                                 np.empty((self.dim, n, kd + 1)), np.empty((self.dim, n)))
        return maps

    def _solve_diag_tail(self, weighted, precisions, first):
        """Frames ``first .. n_frames - 1`` of the diagonal solution.

        Exactly the solution of :meth:`_solve_diag` (the same band, the
        same LAPACK factorisation), but only the part asked for is
        computed (see :func:`band_tail_solve`).

        Parameters
        ----------
        weighted, precisions : ndarray, shape (n_frames, n_windows * dim)
        first : int

        Returns
        -------
        ndarray, shape (n_frames - first, dim)
        """
        n, d, nw = self.n_frames, self.dim, self.n_windows
        band_t, rhs_t, ab_buf, rhs_buf = self._tail_maps()
        # (n, nw*d) -> (n*nw, d) -> transposed view (d, n*nw): BLAS takes it as is
        np.matmul(precisions.reshape(n * nw, d).T, band_t, out=ab_buf.reshape(d, -1))
        np.matmul(weighted.reshape(n * nw, d).T, rhs_t, out=rhs_buf)
        try:
            return band_tail_solve(ab_buf, rhs_buf, self.span, first)
        except _NotPositive as exc:
            self._fail(exc.info, per_dim=True)

    def _solve_diag(self, values, precisions, weighted=True):
        """All dimensions' solutions, shape (n_frames, dim).

        The band and right-hand side are accumulated straight from the
        frame arrays, a few dimensions at a time, and solved in place:
        by the compiled kernel (:mod:`gaitkit.synth._jit`) when numba is
        installed, else with LAPACK (``dpbtrf``/``dpbtrs``).  `values` are
        weighted means (``weighted=True``) or means.
        """
        kern = _jit.kernels()
        out = np.empty((self.n_frames, self.dim))
        if kern is not None:
            left, coef = self._tap_table()
            bad = kern.band_mlpg(left, coef, self._keep_u8(), values, precisions,
                                 bool(weighted), self.span, out)
            if bad >= 0:
                self._fail(bad + 1, per_dim=True)
            return out
        return _diag_lapack(self.windows, self.keep, values, precisions, weighted,
                            self.span, out, self._fail)

    def _tap_table(self):
        """Window lefts (nw,) and coefficients (nw, max width), for the kernels."""
        width = max(w.right - w.left + 1 for w in self.windows)
        coef = np.zeros((self.n_windows, width))
        for i, w in enumerate(self.windows):
            coef[i, :w.right - w.left + 1] = w.coefficients
        return np.array([w.left for w in self.windows], dtype=np.int64), coef

    def _keep_u8(self):
        return np.ascontiguousarray(self.keep, dtype=np.uint8)

    # --------------------------------------------------------------- full
    def _coef_table(self):
        """(n_offsets, n_frames, n_windows): masked coefficient of each
        offset ``j = lo .. hi`` for each frame and window."""
        offsets = range(self._lo, self._hi + 1)
        base = np.array([[w.coef(j) for w in self.windows] for j in offsets])   # (J, nw)
        return base[:, None, :] * self.keep[None, :, :]

    def _build_full(self):
        n, d = self.n_frames, self.dim
        coef = self._coef_table()                              # (J, n, nw)
        self._coef_t = np.ascontiguousarray(coef.transpose(1, 0, 2))   # (n, J, nw)
        J = coef.shape[0]
        span = self.span
        self.kd_full = (span + 1) * d - 1
        # Block pairs (j, k), j >= k, and the frames tau where both offsets
        # stay inside: A[(tau+j) d + ., (tau+k) d + .] += B_jk[tau].
        pairs = []
        for jj in range(J):
            for kk in range(jj + 1):
                j, k = jj + self._lo, kk + self._lo
                t0, t1 = max(0, -k), min(n, n - j)
                if t1 > t0 and np.any(coef[jj, t0:t1]) and np.any(coef[kk, t0:t1]):
                    pairs.append((jj, kk, j - k, t0, t1, k))
        self._pairs = pairs
        self._rhs_pairs = [(jj, max(0, -(jj + self._lo)), min(n, n - (jj + self._lo)), jj + self._lo)
                           for jj in range(J)]
        # Gather from the block band (span+1, n, d, d) into LAPACK's lower
        # band storage ab[r - c, c] = A[r, c].
        delta, t, dd, ee = np.meshgrid(np.arange(span + 1), np.arange(n), np.arange(d),
                                       np.arange(d), indexing="ij")
        u = delta * d + dd - ee
        ok = (u >= 0) & (t + delta < n)
        self._band_src = (((delta * n + t) * d + dd) * d + ee)[ok]
        self._band_dst = (u * (n * d) + t * d + ee)[ok]

    def _solve_full(self, weighted, precisions):
        n, nw, d = self.n_frames, self.n_windows, self.dim
        J = self._coef_t.shape[1]
        # R[t, j, (d, v, e)] = sum_w a[j, t, w] P[t, w, d, v, e]
        r = np.matmul(self._coef_t, precisions.reshape(n, nw, d * nw * d))
        r = r.reshape(n, J * d, nw, d)
        # B[t, (j, d), k, e] = sum_v a[k, t, v] R[t, j, d, v, e]
        blk = np.matmul(self._coef_t[:, None], r).reshape(n, J, d, J, d)
        band = np.zeros((self.span + 1, n, d, d))
        for jj, kk, delta, t0, t1, k in self._pairs:
            band[delta, t0 + k:t1 + k] += blk[t0:t1, jj, :, kk, :]
        ab = np.zeros((self.kd_full + 1, n * d))
        ab.ravel()[self._band_dst] = band.ravel()[self._band_src]
        rb = np.matmul(self._coef_t, weighted.reshape(n, nw, d))      # (n, J, d)
        rhs = np.zeros((n, d))
        for jj, t0, t1, j in self._rhs_pairs:
            if t1 > t0:
                rhs[t0 + j:t1 + j] += rb[t0:t1, jj]
        _, x, info = lapack.dpbsv(ab, rhs.reshape(n * d, 1), lower=1, overwrite_ab=1, overwrite_b=1)
        if info != 0:
            self._fail(info, per_dim=False)
        return x.reshape(n, d)

    # ------------------------------------------------------------- common
    def _fail(self, info, per_dim):
        if info < 0:
            raise GaitkitError(f"dpbsv rejected argument {-info}")
        i = info - 1
        if per_dim:
            where = f"dimension {i // self.n_frames}, frame {i % self.n_frames}"
        else:
            where = f"frame {i // self.dim}, dimension {i % self.dim}"
        raise ConvergenceError(f"MLPG normal equations are not positive definite at {where} "
                               f"(a frame without static precision?)")

    def _check(self, weighted, precisions):
        weighted = np.asarray(weighted, dtype=np.float64)
        precisions = np.asarray(precisions, dtype=np.float64)
        n, k = self.n_frames, self.vec_size
        if weighted.shape != (n, k):
            raise GaitkitError(f"weighted means have shape {weighted.shape}, expected {(n, k)}")
        want = (n, k) if self.covariance == "diag" else (n, k, k)
        if precisions.shape != want:
            raise GaitkitError(f"{self.covariance} precisions have shape {precisions.shape}, "
                               f"expected {want}")
        return weighted, precisions

    def solve(self, weighted_means, precisions) -> np.ndarray:
        """The static trajectory from precision-weighted means and precisions.

        Parameters
        ----------
        weighted_means : ndarray, shape (n_frames, n_windows * dim)
            ``P mu`` per frame.  For full precisions, those of the precisions
            with the dropped rows and columns zeroed (see
            :func:`pdf_sequence`); :meth:`solve_means` does that itself.
        precisions : ndarray, shape (n_frames, n_windows * dim) or
            (n_frames, n_windows * dim, n_windows * dim)

        Returns
        -------
        ndarray, shape (n_frames, dim), float64
        """
        weighted, precisions = self._check(weighted_means, precisions)
        if self.covariance == "diag":
            return self._solve_diag(weighted, precisions)
        return self._solve_full(weighted, precisions)

    def solve_means(self, means, precisions) -> np.ndarray:
        """As :meth:`solve`, from means instead of weighted means.

        For full precisions the weighted means are those of the precisions
        with the dropped rows and columns zeroed (HMGenS's ``mseq``), so a
        dropped window does not leak into the kept ones through the
        off-diagonal terms.
        """
        means = np.asarray(means, dtype=np.float64)
        precisions = np.asarray(precisions, dtype=np.float64)
        if self.covariance == "diag":
            means, precisions = self._check(means, precisions)
            return self._solve_diag(means, precisions, weighted=False)
        if self.covariance == "full":
            mask = np.repeat(self.keep, self.dim, axis=1).astype(np.float64)
            precisions = precisions * mask[:, :, None] * mask[:, None, :]
        return self.solve(weight_means(means, precisions), precisions)


def _infer(means, precisions, windows):
    windows = as_windows(windows)
    means = np.asarray(means, dtype=np.float64)
    precisions = np.asarray(precisions, dtype=np.float64)
    if means.ndim != 2:
        raise GaitkitError(f"means must be (T, n_windows * dim), got shape {means.shape}")
    nw = len(windows)
    if means.shape[1] % nw:
        raise GaitkitError(f"{means.shape[1]} values per frame is not a multiple of "
                           f"{nw} windows")
    if precisions.ndim == 2:
        covariance = "diag"
    elif precisions.ndim == 3:
        covariance = "full"
    else:
        raise GaitkitError(f"precisions must be (T, K) or (T, K, K), got shape {precisions.shape}")
    return windows, means, precisions, covariance, means.shape[1] // nw


def mlpg_weighted(weighted_means, precisions, windows=None, *, drop_edges=True) -> np.ndarray:
    """Batch MLPG from ``P mu`` and ``P`` (HTS's ``mseq``/``vseq``).

    Parameters
    ----------
    weighted_means : ndarray, shape (T, n_windows * dim)
    precisions : ndarray, shape (T, n_windows * dim) or (T, K, K)
    windows : sequence, optional
        Default: :func:`gaitkit.synth.windows.hts_windows`.
    drop_edges : bool, default True

    Returns
    -------
    ndarray, shape (T, dim)
    """
    windows, weighted, precisions, covariance, dim = _infer(weighted_means, precisions, windows)
    system = MLPGSystem(windows, weighted.shape[0], dim, covariance=covariance,
                        drop_edges=drop_edges)
    return system.solve(weighted, precisions)


def mlpg(means, precisions, windows=None, *, drop_edges=True) -> np.ndarray:
    """Batch MLPG from per-frame means and precisions.

    Parameters
    ----------
    means : ndarray, shape (T, n_windows * dim)
        Window-major: statics, then deltas, then accelerations, ...
    precisions : ndarray, shape (T, n_windows * dim) (inverse variances)
        or (T, n_windows * dim, n_windows * dim) (precision matrices)
    windows : sequence, optional
        Windows, .win paths or (left, right, coefficients) triples;
        default the HTS static/delta/acceleration set.
    drop_edges : bool, default True
        HMGenS's rule: rows reaching outside the utterance are dropped.

    Returns
    -------
    ndarray, shape (T, dim)

    Examples
    --------
    >>> import numpy as np
    >>> mu = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    >>> np.round(mlpg(mu, np.ones_like(mu)), 6).ravel().tolist()
    [0.333333, 1.0, 1.666667]
    """
    windows, means, precisions, covariance, dim = _infer(means, precisions, windows)
    system = MLPGSystem(windows, means.shape[0], dim, covariance=covariance,
                        drop_edges=drop_edges)
    return system.solve_means(means, precisions)


def pdf_sequence(means, precisions, windows=None, *, drop_edges=True):
    """What HMGenS feeds its solver (and writes with ``-p``): ``P mu`` and
    ``P`` with the dropped window rows set to 0.

    Returns
    -------
    weighted_means : ndarray, shape (T, K)
    precisions : ndarray, shape (T, K) or (T, K, K)
    """
    windows, means, precisions, covariance, dim = _infer(means, precisions, windows)
    T = means.shape[0]
    keep = edge_mask(windows, T) if drop_edges else np.ones((T, len(windows)), bool)
    mask = np.repeat(keep, dim, axis=1).astype(np.float64)        # (T, K)
    if covariance == "diag":
        p = precisions * mask
    else:
        p = precisions * mask[:, :, None] * mask[:, None, :]
    return weight_means(means, p), p
