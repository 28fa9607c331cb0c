"""gaitkit.compiled: the optional kernels are loaded once, and None is the
answer without numba or with GAITKIT_NUMBA=0."""
from gaitkit.compiled import resolve_kernels


def test_loaded_once_then_kept(monkeypatch):
    monkeypatch.delenv("GAITKIT_NUMBA", raising=False)
    calls, cache = [], []

    def load():
        calls.append(1)
        return "kernels"

    assert resolve_kernels(cache, load) == "kernels"
    assert resolve_kernels(cache, load) == "kernels"
    assert calls == [1] and cache == ["kernels"]


def test_missing_numba_is_none_and_kept(monkeypatch):
    monkeypatch.delenv("GAITKIT_NUMBA", raising=False)
    calls, cache = [], []

    def load():
        calls.append(1)
        raise ImportError("No module named 'numba'")

    assert resolve_kernels(cache, load) is None
    assert resolve_kernels(cache, load) is None
    assert calls == [1] and cache == [None]


def test_switched_off_is_none_and_not_kept(monkeypatch):
    cache = []
    monkeypatch.setenv("GAITKIT_NUMBA", "0")
    assert resolve_kernels(cache, lambda: "kernels") is None
    assert cache == []
    monkeypatch.setenv("GAITKIT_NUMBA", "1")
    assert resolve_kernels(cache, lambda: "kernels") == "kernels"
