"""Waiting in tests: for an event or for simulated time, never for a length of wall-clock time.

The project's rule: tests never assert on time (the benchmarks measure it). A test waits for what it needs
(a message, a status, a counter, a process's readiness line, the SITL's clock) with ``wait_for``, and
the one bound on wall time is the test's overall timeout, pytest-timeout's (``timeout`` in
[tool.pytest.ini_options], ``@pytest.mark.timeout(seconds)`` on a slower test). It only guards against a
hang: nothing waits for a given number of seconds and nothing asserts that something was quick.

``tests/conftest.py`` starts each test's deadline a margin before that timeout: a wait that never ends then
fails naming what it waited for (instead of pytest-timeout's thread dump), and the margin is left to the
teardown (stopping a fleet of processes takes seconds). Blocking calls that take a timeout (a process's
``wait``, ``communicate``) get ``remaining()``.
"""

from __future__ import annotations

import math
import time
from typing import Callable, TypeVar

T = TypeVar("T")

_deadline = math.inf
_timeout: float | None = None


def begin_test(timeout_s: float | None) -> None:
    """Start a test's deadline: ``timeout_s`` (pytest-timeout's, None or 0 for none) less a margin of a fifth,
    at most 60 s, for the teardown."""
    global _deadline, _timeout
    _timeout = timeout_s if timeout_s and timeout_s > 0 else None
    if _timeout is None:
        _deadline = math.inf
    else:
        _deadline = time.monotonic() + _timeout - min(60.0, _timeout / 5.0)


def remaining() -> float | None:
    """Wall seconds left before the test's deadline (None: no deadline), for a blocking call's timeout;
    AssertionError once it has passed."""
    if math.isinf(_deadline):
        return None
    left = _deadline - time.monotonic()
    if left <= 0:
        raise AssertionError(_gave_up("a blocking call"))
    return left


def _gave_up(what: str) -> str:
    return (f"gave up waiting for {what}: the test's deadline passed (pytest-timeout {_timeout:g} s less the "
            f"teardown's margin); a hang, or a machine far slower than this test was sized for")


def wait_for(pred: Callable[[], T], what: str, period: float = 0.01) -> T:
    """Call ``pred`` every ``period`` s until it returns something truthy, and return that. AssertionError
    naming ``what`` if the test's deadline passes first. ``pred`` may raise to fail at once (a process died)."""
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() >= _deadline:
            raise AssertionError(_gave_up(what))
        time.sleep(period)
