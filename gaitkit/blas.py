"""BLAS thread control: how many threads numpy's BLAS may start.

Everything gaitkit computes per frame, per segment or per state is
small-matrix work (a few hundred dimensions at most), where a
multi-threaded BLAS cannot help: OpenBLAS's default of one thread per core
makes such products slower, and on a busy machine (a performer's laptop
running a 3D engine and an audio patch) its spinning threads compete with
everything else.  It also makes results depend on the thread count, since
a threaded product sums in another order.

gaitkit therefore runs BLAS single-threaded unless told otherwise, through
:mod:`threadpoolctl`, which changes the limit of the BLAS libraries already
loaded (an environment variable such as ``OPENBLAS_NUM_THREADS`` only works
when set before numpy is imported).

The thread count comes, in this order, from an explicit argument (the
``--threads`` option), the ``GAITKIT_THREADS`` environment variable, or
:data:`DEFAULT_THREADS`.
"""
from __future__ import annotations

import os

from threadpoolctl import threadpool_info, threadpool_limits

from gaitkit.errors import UsageError

__all__ = ["DEFAULT_THREADS", "ENV_VAR", "resolve_threads", "limit_threads",
           "use_threads", "current_threads"]

#: BLAS threads when nothing else is asked for.
DEFAULT_THREADS = 1

#: The environment variable that sets the thread count.
ENV_VAR = "GAITKIT_THREADS"

#: Variables a BLAS or OpenMP library reads when it is loaded.
LATER_LIBRARIES_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

#: The largest thread count accepted (a guard against typing errors).
MAX_THREADS = 1024


def resolve_threads(threads=None, environ=None):
    """The BLAS thread count to use.

    Parameters
    ----------
    threads : int or str, optional
        An explicit count (``--threads``); wins over the environment.
    environ : mapping, optional
        Where to look for ``GAITKIT_THREADS``; default ``os.environ``.

    Returns
    -------
    int
        A count in 1 .. :data:`MAX_THREADS`.

    Raises
    ------
    UsageError
        A count that is not an integer in range, naming where it came from.
    """
    source = "--threads"
    if threads is None:
        environ = os.environ if environ is None else environ
        threads = environ.get(ENV_VAR)
        source = ENV_VAR
        if threads is None or str(threads).strip() == "":
            return DEFAULT_THREADS
    try:
        count = int(str(threads).strip())
    except ValueError:
        raise UsageError(f"{source}: expected a whole number of threads, got {threads!r}") from None
    if not 1 <= count <= MAX_THREADS:
        raise UsageError(f"{source}: the thread count must be in 1..{MAX_THREADS}, got {count}")
    return count


def limit_threads(threads=None):
    """Limit BLAS to `threads` threads inside a ``with`` block.

    Parameters
    ----------
    threads : int, optional
        As for :func:`resolve_threads`.

    Returns
    -------
    threadpoolctl.threadpool_limits
        A context manager; the previous limits come back on exit.

    Examples
    --------
    >>> import numpy as np
    >>> with limit_threads(1):
    ...     _ = np.ones((3, 3)) @ np.ones((3, 3))
    """
    return threadpool_limits(limits=resolve_threads(threads), user_api="blas")


def use_threads(threads=None):
    """Set the BLAS thread limit for the rest of the process.

    For a command-line run or a long-lived server, where entering a context
    manager around every call would cost time on the per-frame path.  The
    BLAS libraries already loaded are limited through threadpoolctl; the
    count is also put in ``OPENBLAS_NUM_THREADS``, ``OMP_NUM_THREADS`` and
    ``MKL_NUM_THREADS`` for a library loaded later (scipy's own OpenBLAS)
    and for processes started from this one.

    Parameters
    ----------
    threads : int, optional
        As for :func:`resolve_threads`.

    Returns
    -------
    int
        The count now in force.
    """
    count = resolve_threads(threads)
    threadpool_limits(limits=count, user_api="blas")
    # threadpoolctl reaches only the BLAS libraries loaded by now; another
    # one loaded later (scipy ships its own OpenBLAS) reads its thread count
    # from the environment when it starts, so the count goes there too
    for var in LATER_LIBRARIES_ENV:
        os.environ[var] = str(count)
    return count


def current_threads():
    """The BLAS thread limit in force in this process (the largest over its BLAS libraries).

    For handing the same limit to another process (an engine's worker).

    Returns
    -------
    int
        1 when no BLAS library is loaded.
    """
    counts = [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]
    return max(counts, default=1)

