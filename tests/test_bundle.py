"""The kernels' one numba argument (:mod:`ramp_env.bundle`): arrays shared, not copied, and an on-disk
cache index gone stale (one naming a module a later version moved) emptied once and refilled."""

from __future__ import annotations

import numpy as np
import pytest

import ramp_env.bundle as B


class _StaleIndex:
    """Stands in for the cached constructor whose on-disk index names a module that is gone."""

    def __init__(self, flush_error: type[Exception] | None = None):
        self.stale, self.flushes, self.flush_error, self.real = True, 0, flush_error, B._cached
        self._cache = self

    def flush(self) -> None:
        self.flushes += 1
        if self.flush_error is not None:
            raise self.flush_error("read-only cache folder")
        self.stale = False

    def __call__(self, items):
        if self.stale:
            raise ModuleNotFoundError("No module named 'ramp_env.moved_away'")
        return self.real(items)


def test_a_bundle_shares_its_arrays():
    items = (np.zeros(3), np.arange(2.0))
    b = B.bundle(items)
    b.items[0][1] = 5.0
    assert items[0][1] == 5.0 and np.shares_memory(b.items[1], items[1])


def test_a_stale_index_is_emptied_once_and_the_bundle_cached_again(monkeypatch):
    stale = _StaleIndex()
    monkeypatch.setattr(B, "_cached", stale)
    in_process = []
    monkeypatch.setattr(B, "_in_process", lambda items: in_process.append(items))
    items = (np.zeros(3), np.ones(2))
    assert np.shares_memory(B.bundle(items).items[0], items[0])
    B.bundle(items)
    assert stale.flushes == 1 and not in_process


@pytest.mark.parametrize("error", [OSError, PermissionError])
def test_an_index_that_cannot_be_emptied_falls_back_to_compiling_in_the_process(monkeypatch, error):
    stale = _StaleIndex(flush_error=error)
    monkeypatch.setattr(B, "_cached", stale)
    items = (np.zeros(3),)
    assert np.shares_memory(B.bundle(items).items[0], items[0])
    assert stale.flushes == 1 and stale.stale


def test_the_cached_constructor_has_the_index_the_stale_case_empties():
    # numba's Dispatcher keeps its on-disk cache as `_cache` (a FunctionCache with `flush`); should a
    # numba release rename it, a stale index would fall back to compiling in every process: this says so
    assert callable(getattr(getattr(B._cached, "_cache", None), "flush", None))
