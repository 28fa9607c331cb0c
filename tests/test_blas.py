"""gaitkit.blas: the BLAS thread count and its sources."""
import numpy as np
import pytest
from threadpoolctl import threadpool_info

from gaitkit.blas import DEFAULT_THREADS, limit_threads, resolve_threads, use_threads
from gaitkit.errors import UsageError


def test_default_is_one_thread():
    assert resolve_threads(environ={}) == DEFAULT_THREADS == 1


def test_argument_wins_over_environment():
    assert resolve_threads(3, environ={"GAITKIT_THREADS": "2"}) == 3
    assert resolve_threads(environ={"GAITKIT_THREADS": " 2 "}) == 2


@pytest.mark.parametrize("value, match", [
    ("two", "GAITKIT_THREADS: expected a whole number of threads, got 'two'"),
    ("0", r"GAITKIT_THREADS: the thread count must be in 1\.\.1024, got 0"),
])
def test_bad_environment_is_named(value, match):
    with pytest.raises(UsageError, match=match):
        resolve_threads(environ={"GAITKIT_THREADS": value})


def test_bad_argument_is_named():
    with pytest.raises(UsageError, match=r"--threads: the thread count must be in 1\.\.1024, got -1"):
        resolve_threads(-1)


def _blas_threads():
    return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}


def test_limit_threads_restores_the_previous_limit():
    np.ones((2, 2)) @ np.ones((2, 2))   # make sure BLAS is loaded
    before = _blas_threads()
    with limit_threads(1):
        assert _blas_threads() <= {1}
    assert _blas_threads() == before


def test_use_threads_sets_the_process_limit():
    before = _blas_threads()
    try:
        assert use_threads(1) == 1
        assert _blas_threads() <= {1}
    finally:
        for n in before:
            use_threads(n)


def test_current_threads_reports_the_limit_in_force():
    from gaitkit.blas import current_threads
    np.ones((2, 2)) @ np.ones((2, 2))
    with limit_threads(1):
        assert current_threads() == 1
