"""Overrides that act later than the daemon assumed (``usvctl.core.override_timing``, ``FleetEstimator.late``).

On a starved host an override reaches the autopilot a loop or more after the tick's telemetry stamp, and the one
before stays in force meanwhile. Told when each one really acted (the autopilot's RC_CHANNELS, loop by loop),
the filter's prediction is the water's next state again: with the model exact and nothing in the water its
current and force stay at zero to rounding. Not told, it reads the misplaced torque as water.

The truth is the core plant stepped exactly as the filter predicts (the same segments: the earlier override up
to the late one's arrival, then the late one), so "to rounding" is a bound of float64 arithmetic: 1e-9 m/s and
1e-6 N over 20 s, where the untold filter is off by orders of magnitude more.
"""

from __future__ import annotations

import numpy as np
import pytest

from usvctl.core.environment import Water
from usvctl.core.estimator import FleetEstimator
from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config
from usvctl.core.model import VesselParams
from usvctl.core.override_timing import OverrideTiming

DT = 0.05           # a 20 Hz daemon
LOOP = 0.01         # the autopilot's loop here: a late override arrives a whole number of loops late
SECONDS = 20.0


def command(k: int) -> np.ndarray:
    """Full differential thrust, its sign flipped every half second: the saturated turns of a hard start."""
    turn = 1.0 if (k // 10) % 2 == 0 else -1.0
    return np.array([[0.5 + 0.5 * turn, 0.5 - 0.5 * turn]])


def late_loops(k: int) -> int:
    """Every third override arrives two or three loops late."""
    return 0 if k % 3 else 2 + k % 2


def fly(tell: bool) -> FleetEstimator:
    from usvctl.core.plant import Plant
    mixer = mixer_from_config(DEFAULT_ACTUATORS)
    sea = Plant([VesselParams()], [mixer], np.array([[0.0, 0.0, 0.3, 1.0, 0.0, 0.0]]), Water())
    est = FleetEstimator([VesselParams()], [mixer], np.zeros(1))
    acting = np.zeros((1, 2))
    for k in range(round(SECONDS / DT)):
        t = k * DT
        est.observe(t, sea.measure())
        c = command(k)
        est.sent(t, c)
        lag = late_loops(k) * LOOP
        if lag:
            sea.step(acting, lag)      # the previous override, until this one arrives
            if tell:                   # what RC_CHANNELS shows, before the next tick's telemetry is taken
                est.late(t, t + lag)
        sea.step(c, DT - lag)
        acting = c
    return est


def test_told_the_late_overrides_the_filter_stays_exact():
    est = fly(tell=True)
    current, force = np.abs(est.x[0, 6:8]).max(), np.abs(est.x[0, 8:10]).max()
    assert current < 1e-9 and force < 1e-6, (current, force)


def test_not_told_it_reads_them_as_water():
    est = fly(tell=False)
    current, force = np.abs(est.x[0, 6:8]).max(), np.abs(est.x[0, 8:10]).max()
    assert current > 1e-3 and force > 1.0, (current, force)   # measured 0.05 m/s and 20 N


def test_late_moves_only_what_was_still_to_act():
    est = FleetEstimator([VesselParams()], [mixer_from_config(DEFAULT_ACTUATORS)], np.zeros(1))
    a, b, c = (np.full((1, 2), v) for v in (0.1, 0.2, 0.3))
    est.observe(0.0, np.zeros((1, 6)))
    est.sent(0.0, a)
    est.sent(0.05, b)
    est.sent(0.10, c)
    assert est.late(0.05, 0.12) == 2          # b and c had not acted by 0.12
    assert np.array_equal(est._acting(0.11), a)
    assert np.array_equal(est._acting(0.12), c)   # both arrived by then: the newer is in force
    assert est.late(0.20, 0.30) == 0          # nothing assumed from 0.20 on


# ---- OverrideTiming: RC_CHANNELS against the overrides sent --------------------------------------------

def test_a_report_of_the_override_assumed_changes_nothing():
    t = OverrideTiming()
    t.sent(1.00, 1500, 1600)
    t.sent(1.05, 1510, 1610)
    assert t.reported(1.06, 1510, 1610) is None and t.retimed == 0


def test_a_report_of_an_earlier_one_retimes_the_later_ones():
    t = OverrideTiming()
    t.sent(1.00, 1500, 1600)
    t.sent(1.05, 1510, 1610)
    t.sent(1.10, 1520, 1620)
    assert t.reported(1.12, 1500, 1600) == (1.05, 1.12)   # neither the second nor the third had acted
    assert t.retimed == 1
    assert t.reported(1.12, 1500, 1600) is None           # remembered: from 1.12 on, not shown in this report
    assert t.reported(1.14, 1520, 1620) is None           # then the newest: as now assumed


def test_an_override_from_the_report_s_own_stamp_is_not_shown_by_it():
    t = OverrideTiming()
    t.sent(2.00, 1500, 1600)
    t.sent(2.05, 1510, 1610)
    assert t.reported(2.05, 1500, 1600) is None      # the loop ending at 2.05 ran the first


@pytest.mark.parametrize("report", [(1300, 1300), (1500, 1500)])
def test_pulses_never_sent_say_nothing(report):
    t = OverrideTiming()
    t.sent(1.00, 1500, 1600)
    t.sent(1.05, 1510, 1610)
    assert t.reported(1.10, *report) is None and t.retimed == 0   # a pilot's radio, trim after a timeout


def test_repeated_pulses_are_the_same_override():
    t = OverrideTiming()
    t.sent(1.00, 1500, 1600)
    t.sent(1.05, 1510, 1610)
    t.sent(1.10, 1500, 1600)
    assert t.reported(1.12, 1500, 1600) is None      # the newest shows those pulses: it may be the one in force


def test_the_immediate_predecessor_is_found_and_every_retime_counted():
    t = OverrideTiming()
    t.sent(1.00, 1500, 1600)
    t.sent(1.05, 1510, 1610)
    assert t.reported(1.07, 1500, 1600) == (1.05, 1.07)   # the one just before the newest is still in force
    t.sent(1.10, 1520, 1620)
    assert t.reported(1.12, 1510, 1610) == (1.10, 1.12)
    assert t.retimed == 2


def test_only_the_last_keep_overrides_are_remembered():
    t = OverrideTiming(keep=3)
    for i in range(4):
        t.sent(1.0 + 0.05 * i, 1500 + i, 1600)
    assert t.reported(1.2, 1500, 1600) is None            # the first was forgotten: those pulses say nothing now
    assert t.reported(1.2, 1501, 1600) == (1.10, 1.2)
