"""One BLAS thread per node process (mrdrive_core.blas_threads)."""
from __future__ import annotations

import pytest

from mrdrive_core import blas_threads as bt


def _pool_sizes():
    from threadpoolctl import threadpool_info
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


@pytest.mark.parametrize("text,n", [("", 1), ("1", 1), ("3", 3), ("0", 0), (" 2 ", 2)])
def test_the_pool_size_comes_from_the_environment(monkeypatch, text, n):
    monkeypatch.setenv(bt.ENV, text)
    assert bt.node_blas_threads() == n


@pytest.mark.parametrize("text", ["-1", "two", "1.5"])
def test_a_bad_pool_size_names_the_variable(monkeypatch, text):
    monkeypatch.setenv(bt.ENV, text)
    with pytest.raises(ValueError, match=bt.ENV):
        bt.node_blas_threads()


def test_the_limit_applies_to_numpy_and_scipy(monkeypatch):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=2):
        monkeypatch.setenv(bt.ENV, "1")
        assert bt.limit_blas_threads() == 1
        assert _pool_sizes() == [1]
        bt._LIMITS.pop().restore_original_limits()
    monkeypatch.setenv(bt.ENV, "0")
    assert bt.limit_blas_threads() == 0
