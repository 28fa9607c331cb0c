"""The compiled decoder kernel (numba, an optional extra: ``pip install gaitkit[fast]``).

A file replay decides every frame by the forward-only partial-Viterbi
recursion of :meth:`gaitkit.decode.online.OnlineDecoder.viterbi_states`.
The network has a few states, so a numpy step costs a couple of dozen
calls of about a microsecond each per frame; the same recursion as one
compiled loop over the frames (:mod:`gaitkit.decode._kernels`) costs well
under a microsecond per frame.  :func:`kernels` returns None when numba is
missing or ``GAITKIT_NUMBA=0``, and the numpy loop runs instead (the same
decisions: the recursion only adds, compares and counts).  Figures:
``tools/bench_reconstructor.py``.
"""
from __future__ import annotations

from gaitkit.compiled import resolve_kernels

__all__ = ["kernels"]

_KERNELS = []          # [None] or [module]: resolved on first use, then kept


def kernels():
    """The compiled kernel module, or None (numba missing, or ``GAITKIT_NUMBA=0``)."""
    return resolve_kernels(_KERNELS, _load)


def _load():
    # optional dependency, imported on first use so that gaitkit starts
    # without numba's import time when numba is not installed
    from gaitkit.decode import _kernels
    _kernels.warm_up()
    return _kernels
