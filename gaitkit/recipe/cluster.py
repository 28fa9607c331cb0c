"""Where the recipe's tasks run: in this process, or on a Dask cluster.

An *engine* maps a function over a list of tasks and gives the results
back in task order.  Three kinds, chosen by :func:`open_engine`:

* in process (neither ``workers`` nor ``scheduler``): a plain loop; Dask
  is not imported;
* ``workers=N``: a ``distributed.LocalCluster`` of N worker processes,
  one thread each, started for the run and closed after it;
* ``scheduler="tcp://host:8786"`` (or ``GAITKIT_SCHEDULER``): an
  existing cluster, started with ``dask scheduler`` and ``dask worker``.

Dask (``pip install 'gaitkit[cluster]'``) is only imported by the last
two.  The engine never decides what a result is: the callers split their
work so that it does not depend on the number of workers (e.g. HERest's
fixed shards, :mod:`gaitkit.train.shards`) and reduce the results in task
order, so every engine gives the same model bit for bit.

Faults: a worker that dies mid-task has its task rerun on another worker
(Dask reschedules the tasks of a lost worker); a task that raises is
retried `retries` times, then its error reaches the caller naming the
worker; a scheduler that cannot be reached within `timeout` seconds is a
:class:`~gaitkit.errors.GaitkitError` naming its address.
"""
from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import sys

from gaitkit.errors import GaitkitError, UsageError

__all__ = ["InProcessEngine", "DaskEngine", "open_engine", "worker_address", "SCHEDULER_ENV"]

#: The environment variable naming an existing scheduler.
SCHEDULER_ENV = "GAITKIT_SCHEDULER"


class InProcessEngine:
    """Runs every task here, one after another."""

    name = "in-process"

    def describe(self) -> str:
        return "in process"

    def map(self, fn, items, *, shared=(), label=None, progress=None, names=None,
            finished=None, keep=True):
        """``[fn(*shared, item) for item in items]``, with progress after each.

        The arguments are those of :meth:`DaskEngine.map`; a task's error
        reaches the caller as it was raised.
        """
        items = list(items)
        out = []
        for k, item in enumerate(items):
            result = fn(*shared, item)
            out.append(result if keep else None)
            if finished is not None:
                finished(k, result)
            if progress is not None:
                progress(k + 1, len(items))
        return out


def worker_address():
    """The address of the Dask worker running the caller, or None outside one.

    Never imports Dask: a process that has not imported it is no worker.
    """
    distributed = sys.modules.get("distributed")
    if distributed is None:
        return None
    try:
        return distributed.get_worker().address
    except ValueError:                  # Dask imported, but not running a task
        return None


def _worker_address():
    return worker_address() or "a worker"


#: glibc's mallopt parameters (malloc.h) and the values of its adaptive
#: thresholds' ceiling on 64-bit Linux (DEFAULT_MMAP_THRESHOLD_MAX, twice it).
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_MMAP_THRESHOLD_MAX = 32 * 1024 * 1024
_worker_ready = False


def prepare_worker() -> bool:
    """Undo, once per worker process, the allocator setting of Dask's nanny.

    The nanny starts each worker with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``).  Setting any glibc malloc
    threshold by hand switches off the adaptive mmap threshold, so that
    every array above 128 kB is a fresh ``mmap`` whose pages fault in again
    on first touch: on HERest's E-step (arrays of a few MB per utterance)
    that was 8x the page faults and a quarter more CPU time per shard than
    in process.  The ceiling the adaptive thresholds reach in a long run is
    set instead, so a worker allocates as the client's own process does.

    Returns
    -------
    bool
        Whether the thresholds were set (glibc, the nanny's variable present).
    """
    global _worker_ready
    if _worker_ready:
        return False
    _worker_ready = True
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ or not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:                     # not glibc (musl): nothing was switched off
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_MAX)
                and libc.mallopt(_M_TRIM_THRESHOLD, 2 * _MMAP_THRESHOLD_MAX))


def _run_task(fn, name, *args):
    """Run one task on a worker; its error names the task and the worker."""
    prepare_worker()
    try:
        return fn(*args)
    except (GaitkitError, OSError, ValueError, ArithmeticError) as exc:
        where = f"{name} on worker {_worker_address()}" if name else \
            f"on worker {_worker_address()}"
        raise GaitkitError(f"{where}: {exc}") from None


#: Dask settings of the LocalCluster gaitkit starts: the workers' statistical
#: profiler (a stack sample every 10 ms, holding the GIL) and the scheduler's
#: work stealing (the tasks are fixed shards of about equal size, queued once)
#: only cost CPU time on the cores the workers need.
_LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                         "distributed.scheduler.work-stealing": False}


class DaskEngine:
    """Runs tasks on a Dask cluster (a local one, or one given by address).

    Parameters
    ----------
    workers : int, optional
        Start a ``LocalCluster`` of this many worker processes.
    scheduler : str, optional
        Connect to this scheduler (``tcp://host:port``) instead.
    timeout : float, s
        How long to wait for the scheduler.
    retries : int
        Reruns of a task that raised, before its error is reported.
    """

    name = "dask"

    def __init__(self, workers=None, scheduler=None, *, timeout=10.0, retries=2):
        if (workers is None) == (scheduler is None):
            raise UsageError("a Dask engine needs either a number of workers or a "
                             "scheduler address")
        if workers is not None and int(workers) < 1:
            raise UsageError(f"--workers must be at least 1, got {workers}")
        self.workers = None if workers is None else int(workers)
        self.scheduler = scheduler
        self.timeout = float(timeout)
        self.retries = int(retries)
        self._client = None
        self._cluster = None

    def describe(self) -> str:
        if self.scheduler is not None:
            return f"dask scheduler {self.scheduler}"
        return f"dask LocalCluster of {self.workers} worker process" + \
            ("es" if self.workers != 1 else "")

    def __enter__(self):
        try:
            # optional extra: only a cluster run needs Dask
            import distributed
        except ImportError:
            raise UsageError("running on a Dask cluster needs the cluster extra: "
                             "pip install 'gaitkit[cluster]'") from None
        # Dask logs each connection, worker and nanny event at INFO, which the
        # command's log handler would print: its warnings and errors only
        if logging.getLogger("distributed").getEffectiveLevel() < logging.WARNING:
            logging.getLogger("distributed").setLevel(logging.WARNING)
        if self.scheduler is not None:
            try:
                self._client = distributed.Client(self.scheduler, timeout=self.timeout,
                                                  set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise GaitkitError(f"cannot reach the Dask scheduler at {self.scheduler} "
                                   f"within {self.timeout:g} s ({exc})") from None
        else:
            import dask  # optional extra, as distributed above

            # set while the scheduler and the nannies are made: the nannies
            # hand this configuration to the worker processes they start
            with dask.config.set(_LOCAL_CLUSTER_CONFIG):
                self._cluster = distributed.LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address=None, silence_logs=40)
            self._client = distributed.Client(self._cluster, set_as_default=False)
        return self

    def __exit__(self, *exc):
        with contextlib.suppress(Exception):
            self._client.close()
        if self._cluster is not None:
            with contextlib.suppress(Exception):
                self._cluster.close()
        self._client = self._cluster = None
        return False

    def map(self, fn, items, *, shared=(), label=None, progress=None, names=None,
            finished=None, keep=True):
        """Run ``fn(*shared, item)`` for every item on the cluster; results in order.

        Parameters
        ----------
        fn : callable
            A module-level function (pickled by reference) or a closure.
        items : sequence
            One task each.
        shared : tuple
            Arguments common to every task (the model set, the test takes):
            sent to the workers once, not once per task.
        label : str, optional
            What the tasks are (for messages).
        progress : callable(done, total), optional
            After each task that finishes (in completion order).
        names : sequence of str, optional
            A name per task (a file, a fold, a row): a task's error starts
            with it and the worker's address.
        finished : callable(index, result), optional
            With each task's index and result as it finishes (completion
            order), before `progress`.
        keep : bool
            Keep the results (else `finished` consumes them, e.g. writes
            them, and the list holds None: the client then holds one
            result at a time).

        Returns
        -------
        list
            The results in the order of `items`, whatever order they finished in.
        """
        if self._client is None:
            raise GaitkitError("the Dask engine is not open (use it in a with block)")
        from distributed import as_completed  # optional extra, imported by __enter__

        items = list(items)
        names = [None] * len(items) if names is None else list(names)
        # a list of one: scatter would take an iterable (a model set) apart
        shared_futures = [self._client.scatter([s], broadcast=True, hash=False)[0]
                          for s in shared]
        futures = [self._client.submit(_run_task, fn, name, *shared_futures, item,
                                       pure=False, retries=self.retries)
                   for item, name in zip(items, names)]
        index = {f.key: k for k, f in enumerate(futures)}
        results = [None] * len(futures)
        try:
            done = 0
            for future, result in as_completed(futures, loop=self._client.loop,
                                               with_results=True, raise_errors=False):
                if future.status == "error":
                    # stop at the first failure: the caller writes nothing more
                    future.result()
                k = index[future.key]
                if keep:
                    results[k] = result
                future.release()
                done += 1
                if finished is not None:
                    finished(k, result)
                del result
                if progress is not None:
                    progress(done, len(futures))
            return results
        finally:
            for f in futures + shared_futures:
                f.release()


def open_engine(workers=None, scheduler=None, *, timeout=10.0, retries=2, environ=None):
    """The engine the options ask for (a context manager).

    Parameters
    ----------
    workers : int, optional
        ``--workers N``.
    scheduler : str, optional
        ``--scheduler ADDRESS``; else ``GAITKIT_SCHEDULER`` when it is set
        and `workers` is not given.

    Returns
    -------
    InProcessEngine or DaskEngine
        Use in a ``with`` block.
    """
    environ = os.environ if environ is None else environ
    if workers is not None and scheduler is not None:
        raise UsageError("--workers and --scheduler exclude each other")
    if workers is None and scheduler is None:
        scheduler = environ.get(SCHEDULER_ENV) or None
    if workers is None and scheduler is None:
        return contextlib.nullcontext(InProcessEngine())
    return DaskEngine(workers, scheduler, timeout=timeout, retries=retries)
