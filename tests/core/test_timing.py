"""tests/timing.py: the deadlines of the suite scale with MRDRIVE_TEST_SLOWDOWN
and the load, never below the quiet machine's."""
from __future__ import annotations

import os

import pytest

from tests import timing


def test_unset_factor_is_one_and_the_load_only_lengthens(monkeypatch):
    monkeypatch.delenv(timing.ENV, raising=False)
    assert timing.configured_slowdown() == 1.0
    monkeypatch.setattr(os, "getloadavg", lambda: (6.0, 0.0, 0.0))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert timing.load_slowdown() == 4.0          # 1 + 6 / 2
    assert timing.deadline(10.0) == 40.0
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert timing.deadline(10.0) == 10.0


def test_configured_factor_multiplies(monkeypatch):
    monkeypatch.setenv(timing.ENV, "3")
    monkeypatch.setattr(os, "getloadavg", lambda: (2.0, 0.0, 0.0))
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert timing.slowdown() == 6.0


@pytest.mark.parametrize("text,why", [("fast", "not a number"), ("0.5", ">= 1"),
                                      ("nan", ">= 1"), ("inf", ">= 1")])
def test_bad_factor_names_the_variable_and_the_reason(monkeypatch, text, why):
    monkeypatch.setenv(timing.ENV, text)
    with pytest.raises(ValueError, match=rf"{timing.ENV}=.*{why}"):
        timing.configured_slowdown()
