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
import io
import multiprocessing
import os
import pickle
import time

import numpy as np

from gaitkit.errors import GaitkitError
from gaitkit.realtime.options import ReconstructorOptions
from gaitkit.realtime.reconstructor import Reconstructor

__all__ = ["ReconstructorFactory", "BuildWorker", "model_dir_factory", "measure",
           "array_bytes"]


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

    def __init__(self, prototype: Reconstructor, model_dir=None):
        self.prototype = prototype
        self.options = prototype.settings
        self.model_dir = model_dir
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
    return ReconstructorFactory(prototype, model_dir)


class _SharedPickler(pickle.Pickler):
    """Pickles a reconstructor without the model set and manifest every copy shares."""

    def __init__(self, file, shared):
        super().__init__(file, protocol=pickle.HIGHEST_PROTOCOL)
        self._ids = {id(obj): k for k, obj in enumerate(shared)}

    def persistent_id(self, obj):
        return self._ids.get(id(obj))


class _SharedUnpickler(pickle.Unpickler):
    def __init__(self, file, shared):
        super().__init__(file)
        self._shared = shared

    def persistent_load(self, pid):
        return self._shared[pid]


def _worker_main(model_dir, options, conn, probe) -> None:
    """The build process: read the model once, then build what is asked until EOF."""
    try:
        os.nice(19)  # the server's frames come first when the cores are busy
    except (AttributeError, OSError):
        pass
    factory = model_dir_factory(model_dir, ReconstructorOptions(**options))
    shared = factory.shared()
    while True:
        try:
            settings, limit, max_bytes = conn.recv()
        except (EOFError, OSError):
            return
        try:
            candidate = factory.build(ReconstructorOptions(**settings))
            cost, nbytes = measure(candidate, probe, exclude=shared, limit=limit)
            if cost > limit or nbytes > max_bytes:  # refused: only the figures go back
                conn.send(("ok", None, cost, nbytes))
                continue
            buffer = io.BytesIO()
            _SharedPickler(buffer, shared).dump(candidate)
            conn.send(("ok", buffer.getvalue(), cost, nbytes))
        except Exception as exc:  # noqa: BLE001 -- reported to the sender
            conn.send(("error", type(exc).__name__, str(exc)))


class BuildWorker:
    """A process that builds reconstructors of a model folder with other settings.

    Building (the per-model precomputation) and measuring a new set of
    settings take tens of milliseconds of numpy calls; in a thread of the
    server they would hold its interpreter lock that long, delaying every
    stream's frames.  The worker reads the model folder once and sends
    back each reconstructor pickled without the model set and manifest,
    which the server's own copies replace.  It runs at the lowest CPU
    priority (nice 19), so that building never takes the cores from the
    server's frames.

    Parameters
    ----------
    factory : ReconstructorFactory
        With its ``model_dir``.
    probe : ndarray, shape (input_dim,)
        The frame :func:`measure` pushes.
    """

    def __init__(self, factory: ReconstructorFactory, probe):
        context = multiprocessing.get_context("spawn")
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_worker_main, name="gaitkit-build",
                                        args=(factory.model_dir, factory.options.as_dict(),
                                              child, probe), daemon=True)
        self._process.start()
        child.close()
        self._shared = factory.shared()

    def build(self, settings: ReconstructorOptions, limit, max_bytes) -> tuple:
        """``(reconstructor, seconds per frame, bytes)``; the worker's exception re-raised.

        The reconstructor is None when it costs more than `limit` (s per
        frame) or takes more than `max_bytes`: it is then not sent.

        Raises
        ------
        GaitkitError
            The settings failed to build (the worker's message).
        """
        self._conn.send((settings.as_dict(), limit, max_bytes))
        reply = self._conn.recv()
        if reply[0] == "error":
            raise GaitkitError(f"{reply[1]}: {reply[2]}")
        _, blob, cost, nbytes = reply
        if blob is None:
            return None, cost, nbytes
        return _SharedUnpickler(io.BytesIO(blob), self._shared).load(), cost, nbytes

    def close(self) -> None:
        self._conn.close()
        self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.terminate()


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


def measure(reconstructor, frame, n: int | None = None, exclude=(), limit: float | None = None
            ) -> tuple:
    """Seconds of CPU per frame of a running stream, and array bytes.

    A frame's cost grows while the state queue fills and jumps when the
    first output frames are due (after the delay), so the frames pushed
    are enough to fill the queue: P + C + F + lag + 8 for a
    :class:`Reconstructor` (24 for another kind).  The cost is the median
    of the last 8 pushes; with `limit`, the pushes stop at the first that
    costs more, which is then the cost (settings too dear are found
    quickly).  `reconstructor` is reset at the end, so it starts a new
    take as if untouched.

    Parameters
    ----------
    reconstructor : Reconstructor (or the same protocol)
    frame : ndarray, shape (input_dim,)
        A typical input frame.
    n : int, optional
    exclude : iterable
        Shared objects left out of the bytes.
    limit : float, optional, s

    Returns
    -------
    seconds : float
    nbytes : int
    """
    if n is None:
        o = getattr(reconstructor, "settings", None)
        n = 24 if o is None else o.past + o.current + o.future + o.lag + 8
    times = []
    for _ in range(n):
        start = time.thread_time()
        reconstructor.push(frame)
        times.append(time.thread_time() - start)
        if limit is not None and times[-1] > limit:
            break
    nbytes = array_bytes(reconstructor, exclude)
    reconstructor.reset()
    cost = times[-1] if limit is not None and times[-1] > limit else np.median(times[-8:])
    return float(cost), int(nbytes)
