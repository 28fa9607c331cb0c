"""The switch and the cache of gaitkit's optional compiled kernels (numba).

numba is an optional extra (``pip install gaitkit[fast]``).  Each part
with compiled kernels (:mod:`gaitkit.decode._jit`, :mod:`gaitkit.synth._jit`)
keeps its own one-entry cache and loader, and resolves them here the same
way: the kernels are loaded (and warmed up) on first use and kept; when
numba is missing, or ``GAITKIT_NUMBA=0`` is set, the answer is None and
the caller runs its numpy counterpart, which gives the same values to
rounding.
"""
from __future__ import annotations

import os
from typing import Callable

__all__ = ["resolve_kernels"]


def resolve_kernels(cache: list, load: Callable[[], object]):
    """The kernels `load` gives, loaded once into `cache`, or None.

    Parameters
    ----------
    cache : list
        Empty before the first call, then ``[kernels]`` (the module, or
        None when numba could not be imported).
    load : callable
        Imports the kernel module (raises ImportError without numba) and
        returns it.

    Returns
    -------
    module or None
        None when numba is missing or ``GAITKIT_NUMBA=0`` (not cached, so
        the variable can be changed between calls).
    """
    if cache:
        return cache[0]
    if os.environ.get("GAITKIT_NUMBA", "1") == "0":
        return None
    try:
        kern = load()
    except ImportError:
        kern = None
    cache.append(kern)
    return kern
