"""Compiled MLPG kernels (numba, an optional extra: ``pip install gaitkit[fast]``).

The MLPG systems of a diagonal model are narrow bands (half-bandwidth 2
with the HTS windows, 8 with HCopy's regression windows), one per static
dimension.  A numpy loop pays about a microsecond per step and LAPACK's
band routines a fixed cost per column and per call, so the fastest
solves are plain loops compiled once (:mod:`gaitkit.synth._kernels`).
Every kernel has a numpy/LAPACK counterpart in :mod:`gaitkit.synth.mlpg`
or :mod:`gaitkit.synth.reactive` that gives the same values to rounding;
:func:`kernels` returns None when numba is missing or ``GAITKIT_NUMBA=0``
(then the counterparts run).  Figures: ``tools/bench_mlpg.py``.

Kernels
-------
``band_mlpg``
    Batch MLPG of every dimension, a few dimensions at a time: the band
    of ``W^T P W`` and ``W^T P mu`` are accumulated straight from the
    frame arrays into one work band, factored (band Cholesky) and solved
    in place.  Memory: the output and a band of 4 dimensions.
``lag_push``, ``lag_step``, ``lag_emit``, ``lag_run``
    The streaming (information-form) MLPG filters of
    :class:`gaitkit.synth.reactive.WindowMLPG` and
    :class:`~gaitkit.synth.reactive.RecursiveMLPG`: one push, one push on
    the packed state, the output without a push, a whole stream.
"""
from __future__ import annotations

from gaitkit.compiled import resolve_kernels

__all__ = ["kernels"]

_KERNELS = []          # [None] or [namespace]: resolved on first use, then kept


def kernels():
    """The compiled kernels, or None (numba missing, or ``GAITKIT_NUMBA=0``)."""
    return resolve_kernels(_KERNELS, _load)


def _load():
    # optional dependency, imported on first use so that gaitkit starts
    # without numba's import time when numba is not installed
    from gaitkit.synth import _kernels
    _kernels.warm_up()
    return _kernels
