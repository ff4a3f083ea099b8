"""The estimator never stays lost (``usvctl.core.estimator``: a diverged boat is started again from its
measurement). Found by fuzzing a running daemon (tests/e2e/test_daemon_fuzz.py): telemetry with a valid CRC whose
positions jump by hundreds of metres drove the current estimate to 1e11 m/s, then to NaN, and the daemon flew
neutral for the rest of its session. (Such positions are now gated, ``POSITION_GATE``; velocities that jump as far
still drive the filter off, and are what this test sends.)

The truth is the core plant in a 0.4 m/s current, measured exactly; the filter sees it at 20 Hz. "Found again" is
the issue's estimator target, the current within 0.05 m/s, and the boat within the fleet's 5 cm tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from usvctl.core.environment import Water
from usvctl.core.estimator import CURRENT_MAX, FleetEstimator
from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config
from usvctl.core.model import VesselParams
from usvctl.core.plant import Plant

DT = 0.05
CURRENT = (0.4, -0.1)
CMD = np.array([[0.5, 0.45]])      # both thrusters forward, a slow turn


def sea_and_filter():
    mixer = mixer_from_config(DEFAULT_ACTUATORS)
    sea = Plant([VesselParams()], [mixer], np.array([[0.0, 0.0, 0.3, 1.0, 0.0, 0.0]]), Water(CURRENT))
    return sea, FleetEstimator([VesselParams()], [mixer], np.zeros(1))


def fly(sea, est, t0: float, seconds: float, corrupt=None) -> float:
    """Observe, command, step for ``seconds`` from t0; ``corrupt(i, z)`` may replace a measurement."""
    t = t0
    for i in range(round(seconds / DT)):
        z = sea.measure()
        if corrupt is not None:
            z = corrupt(i, z)
        est.observe(t, z)
        est.sent(t, CMD)
        sea.step(CMD, DT)
        t += DT
    return t


def current_error(est) -> float:
    return math.hypot(est.x[0, 6] - CURRENT[0], est.x[0, 7] - CURRENT[1])


def position_error(sea, est, t: float) -> float:
    """The estimate carried to the sea's time t (it is one step behind: the last measurement's), against the truth."""
    return math.hypot(*(est.forecast(t).x[0, :2] - sea.state[0, :2]))


def test_a_sound_run_never_restarts_and_finds_the_current():
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 60.0)
    assert est.restarts[0] == 0
    assert current_error(est) < 0.05 and position_error(sea, est, t) < 0.05, est.x[0]


def test_jumping_positions_restart_the_filter_and_it_finds_the_water_again():
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 30.0)
    assert current_error(est) < 0.05 and est.restarts[0] == 0
    rng = np.random.default_rng(5)

    def spoofed(i, z):   # every other sample's ground velocity 300 to 1000 m/s off (positions that jump so far are
        if i % 2 == 0:   # not taken at all: tests/test_estimator_gate.py)
            z = z.copy()
            z[0, 3:5] += rng.uniform(300.0, 1000.0, 2) * rng.choice([-1, 1], 2)
        return z
    t = fly(sea, est, t, 2.0, spoofed)
    assert est.restarts[0] > 0                                   # it diverged, and was started again ...
    assert np.isfinite(est.x).all() and np.isfinite(est.P).all()
    assert math.hypot(*est.x[0, 6:8]) <= CURRENT_MAX             # ... never left with an absurd current
    # sound telemetry again: within 30 s the filter has the boat and the water as before the spoofing
    t = fly(sea, est, t, 40.0)
    assert position_error(sea, est, t) < 0.05 and current_error(est) < 0.05, est.x[0]


@pytest.mark.parametrize("columns, what", [(slice(0, 2), "gated"), (slice(3, 5), "restarts")])
def test_an_overflowing_measurement_does_not_leave_the_filter_nan(columns, what):
    """A position or a ground velocity of 1e30 (finite, but its square overflows): the estimate stays finite and
    recovers. The position is not taken (its innovation is beyond the gate); the velocity drives the filter off,
    and it is started again."""
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 10.0)

    def huge(i, z):
        if i == 0:
            z = z.copy()
            z[0, columns] = 1e30
        return z
    t = fly(sea, est, t, DT, huge)
    assert np.isfinite(est.x).all() and getattr(est, what)[0] >= 1
    t = fly(sea, est, t, 40.0)
    assert position_error(sea, est, t) < 0.05 and current_error(est) < 0.05, est.x[0]


def test_a_non_finite_measurement_waits_for_a_finite_one():
    """A diverged boat is started again only from a finite measurement: with NaN it waits (and stays NaN, which the
    laws turn into neutral thrust), then starts from the next sound one."""
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 5.0)
    est.x[0, 6] = math.nan          # diverged
    nan_z = np.full((1, 6), math.nan)
    est.observe(t, nan_z)
    assert est.restarts[0] == 0 and not np.isfinite(est.x).all()
    t = fly(sea, est, t, DT)       # the sound measurement of the same instant
    assert est.restarts[0] == 1 and np.isfinite(est.x).all()
    assert position_error(sea, est, t) < 0.05
