"""Every test's deadline for ``waiting.wait_for``: pytest-timeout's timeout of the test (see waiting.py)."""

from __future__ import annotations

import pytest

import waiting


def _timeout_of(item: pytest.Item) -> float | None:
    """The timeout pytest-timeout applies to ``item``: its marker, else --timeout, else the ini value."""
    marker = item.get_closest_marker("timeout")
    if marker is not None:
        if marker.args:
            return float(marker.args[0])
        if "timeout" in marker.kwargs:
            return float(marker.kwargs["timeout"])
    try:
        option = item.config.getoption("timeout")
        if option is not None:
            return float(option)
        ini = item.config.getini("timeout")
    except ValueError:          # pytest-timeout not loaded (-p no:timeout): no deadline
        return None
    return float(ini) if ini not in (None, "") else None


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    waiting.begin_test(_timeout_of(item))
