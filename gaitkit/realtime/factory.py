"""How a server makes its reconstructors: copies of one prototype, or new builds.

A :class:`ReconstructorFactory` reads a model folder once.  Calling it
returns an independent copy of the prototype (reading and preparing a
model set per new performer would stall the other streams); :meth:`build`
makes one with other settings (the per-model precomputation runs again,
which is why a server does it aside, off the frame path).
:func:`measure` gives what a reconstructor costs: seconds per frame and
bytes of its own arrays, which a server checks against its limits.
"""
from __future__ import annotations

import copy
import time

import numpy as np

from gaitkit.realtime.options import ReconstructorOptions
from gaitkit.realtime.reconstructor import Reconstructor

__all__ = ["ReconstructorFactory", "model_dir_factory", "measure", "array_bytes"]


class ReconstructorFactory:
    """Reconstructors of one model, sharing its read-only model set and manifest.

    Parameters
    ----------
    prototype : Reconstructor
        Built with the server's settings.

    Attributes
    ----------
    options : ReconstructorOptions
        The prototype's settings.
    """

    def __init__(self, prototype: Reconstructor):
        self.prototype = prototype
        self.options = prototype.settings
        self._shared = [prototype.model_set, prototype.manifest]

    def __call__(self) -> Reconstructor:
        fresh = copy.deepcopy(self.prototype, memo={id(obj): obj for obj in self._shared})
        fresh.reset()
        return fresh

    def build(self, options: ReconstructorOptions) -> Reconstructor:
        """A new reconstructor with `options` (a copy when they are the prototype's)."""
        if options == self.options:
            return self()
        p = self.prototype
        return Reconstructor(p.model_set, p.manifest, options, train_mean=p._train_mean)

    def shared(self) -> list:
        """The objects every reconstructor of this factory shares (not per stream)."""
        return list(self._shared)


def model_dir_factory(model_dir, options: ReconstructorOptions | None = None,
                      **settings) -> ReconstructorFactory:
    """A :class:`ReconstructorFactory` for one ``gaitkit train`` folder.

    Parameters
    ----------
    model_dir : str or os.PathLike
    options : ReconstructorOptions, optional
    **settings
        Settings by name, over `options`.
    """
    prototype = Reconstructor.from_model_dir(model_dir, options=options, **settings)
    return ReconstructorFactory(prototype)


def array_bytes(obj, exclude=()) -> int:
    """Bytes of the numpy arrays reachable from `obj` (each counted once).

    Parameters
    ----------
    obj : object
    exclude : iterable of objects
        Not entered (e.g. the model set every stream shares).
    """
    seen = {id(o) for o in exclude}
    total = 0
    stack = [obj]
    while stack:
        o = stack.pop()
        if id(o) in seen or o is None or isinstance(o, (str, bytes, int, float, bool)):
            continue
        seen.add(id(o))
        if isinstance(o, np.ndarray):
            total += o.nbytes if o.base is None else 0
            continue
        if isinstance(o, dict):
            stack.extend(o.values())
            continue
        if isinstance(o, (list, tuple, set, frozenset)):
            stack.extend(o)
            continue
        if hasattr(o, "__dict__"):
            stack.extend(vars(o).values())
        for slot in getattr(type(o), "__slots__", ()) or ():
            stack.append(getattr(o, slot, None))
        try:
            if hasattr(o, "__len__") and hasattr(o, "__iter__") and len(o) < 100000:
                stack.extend(iter(o))  # deques and other containers
        except TypeError:
            pass
    return total


def measure(reconstructor, frame, n: int = 24, exclude=()) -> tuple:
    """Seconds of CPU per frame (median of the last half of `n` pushes) and array bytes.

    The first pushes fill the state queue's past; the later ones cost what
    a running stream's frames do.

    The frames are pushed into `reconstructor` and it is then reset, so
    it starts a new take as if untouched.

    Parameters
    ----------
    reconstructor : Reconstructor (or the same protocol)
    frame : ndarray, shape (input_dim,)
        A typical input frame.
    n : int
    exclude : iterable
        Shared objects left out of the bytes.

    Returns
    -------
    seconds : float
    nbytes : int
    """
    times = []
    for _ in range(n):
        start = time.thread_time()
        reconstructor.push(frame)
        times.append(time.thread_time() - start)
    nbytes = array_bytes(reconstructor, exclude)
    reconstructor.reset()
    return float(np.median(times[n // 2:])), int(nbytes)
