"""Compiled MLPG kernels (numba, an optional extra: ``pip install gaitkit[fast]``).

The MLPG systems of a diagonal model are narrow bands (half-bandwidth 2
with the HTS windows, 8 with HCopy's regression windows), one per static
dimension.  LAPACK's band routines pay a fixed cost per column (about
80 ns in ``dpbtrf`` and 160 ns in ``dpbtrs`` here, kd=2), and a numpy
loop pays about a microsecond per step, so the fastest solves are plain
loops compiled once.  Every kernel here has a numpy/LAPACK counterpart
in :mod:`gaitkit.synth.mlpg` or :mod:`gaitkit.synth.reactive` that gives
the same values to rounding; :func:`kernels` returns None when numba is
missing or ``GAITKIT_NUMBA=0`` (then the counterparts run).

Kernels
-------
``band_mlpg(left, coef, keep, x, p, weighted, out)``
    Batch MLPG of every dimension, dimension by dimension: the band of
    ``W^T P W`` and ``W^T P mu`` are accumulated straight from the frame
    arrays into one ``(n, kd + 1)`` work buffer, then factored (band
    Cholesky) and solved in place.  Memory: the output and one band.
``lag_step(...)``
    One push of the recursive (information-form) streaming MLPG, for a
    set of filters at once (see :class:`gaitkit.synth.reactive.BandFilter`).
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["kernels"]

_KERNELS = []          # [None] or [namespace]: resolved on first use, then kept


def kernels():
    """The compiled kernels, or None (numba missing, or ``GAITKIT_NUMBA=0``)."""
    if _KERNELS:
        return _KERNELS[0]
    if os.environ.get("GAITKIT_NUMBA", "1") == "0":
        return None
    try:
        # optional dependency, imported on first use so that gaitkit starts
        # without paying numba's import time
        import numba
    except ImportError:
        _KERNELS.append(None)
        return None
    _KERNELS.append(_compile(numba))
    return _KERNELS[0]


def _compile(numba):
    BLOCK = 4          # dimensions per pass: a band of 4 x T x (kd + 1) values
    jit = numba.njit(cache=True, nogil=True, fastmath=False)

    @jit
    def band_mlpg(left, coef, keep, x, p, weighted, kd, out):
        # left (nw,), coef (nw, J) taps from `left`, keep (n, nw) uint8,
        # x (n, nw*d) means or weighted means, p (n, nw*d), out (n, d).
        # Returns -1, or the flat index (dim * n + frame) of a non-positive
        # pivot.  Dimensions go BLOCK at a time, innermost, so that every
        # loop reads and writes contiguous memory.
        n, d = out.shape
        nw, J = coef.shape
        blk = min(d, BLOCK)
        band = np.empty((n, kd + 1, blk))
        rhs = np.empty((n, blk))
        for d0 in range(0, d, blk):
            nb = min(blk, d - d0)
            band[:, :, :] = 0.0
            rhs[:, :] = 0.0
            for tau in range(n):
                for w in range(nw):
                    if keep[tau, w] == 0:
                        continue
                    c0 = w * d + d0
                    for jj in range(J):
                        cj = coef[w, jj]
                        if cj == 0.0:
                            continue
                        tj = tau + left[w] + jj
                        if tj < 0 or tj >= n:
                            continue
                        for k in range(nb):
                            bw = x[tau, c0 + k] if weighted else x[tau, c0 + k] * p[tau, c0 + k]
                            rhs[tj, k] += cj * bw
                        for kk in range(jj + 1):
                            ck = coef[w, kk]
                            if ck == 0.0:
                                continue
                            tk = tau + left[w] + kk
                            if tk < 0:
                                continue
                            c = cj * ck
                            u = tj - tk
                            for k in range(nb):
                                band[tk, u, k] += c * p[tau, c0 + k]
            # band Cholesky in place: band[t, u] = L[t + u, t]
            for j in range(n):
                for k in range(nb):
                    s = band[j, 0, k]
                    for u in range(1, min(kd, j) + 1):
                        v = band[j - u, u, k]
                        s -= v * v
                    if not s > 0.0:
                        return (d0 + k) * n + j
                    band[j, 0, k] = np.sqrt(s)
                for u in range(1, min(kd, n - 1 - j) + 1):
                    for k in range(nb):
                        a = band[j, u, k]
                        for v in range(1, min(kd - u, j) + 1):
                            a -= band[j - v, u + v, k] * band[j - v, v, k]
                        band[j, u, k] = a / band[j, 0, k]
            for i in range(n):                      # L y = b
                for k in range(nb):
                    a = rhs[i, k]
                    for u in range(1, min(kd, i) + 1):
                        a -= band[i - u, u, k] * rhs[i - u, k]
                    rhs[i, k] = a / band[i, 0, k]
            for i in range(n - 1, -1, -1):          # L^T c = y
                for k in range(nb):
                    a = rhs[i, k]
                    for u in range(1, min(kd, n - 1 - i) + 1):
                        a -= band[i, u, k] * rhs[i + u, k]
                    rhs[i, k] = a / band[i, 0, k]
                    out[i, d0 + k] = rhs[i, k]
        return -1

    class _Namespace:
        pass

    ns = _Namespace()
    ns.band_mlpg = band_mlpg
    # one tiny call per kernel loads its machine code from numba's cache
    # (or compiles it) now, not inside the caller's first timed solve
    band_mlpg(np.zeros(1, np.int64), np.ones((1, 1)), np.ones((2, 1), np.uint8),
              np.ones((2, 1)), np.ones((2, 1)), True, 0, np.empty((2, 1)))
    return ns
