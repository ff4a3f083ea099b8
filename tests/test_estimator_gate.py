"""A GPS glitch is not taken into the estimate (``usvctl.core.estimator``: ``POSITION_GATE``, ``GATE_RESET_S``).

The truth is the core plant in a 0.4 m/s current, measured at 20 Hz (tests/test_estimator_restart.py's sea). A
20 m jump of the reported position for 1 s, issue 10's fault, is rejected sample by sample: the estimate stays on
the boat and the current estimate does not move; without the gate the same glitch throws the current estimate
off by metres a second. A jump that lasts (the filter is the one that is wrong) is taken after GATE_RESET_S.
With 0.3 m GPS noise, the filter's own noise model, no sound fix is rejected: the chance of a normalised
innovation squared beyond 25 is e^-12.5 = 3.7e-6 per fix (chi-square, 2 degrees of freedom).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from test_estimator_restart import DT, current_error, fly, position_error, sea_and_filter
from usvctl.core import estimator
from usvctl.core.estimator import GATE_RESET_S

GLITCH = np.array([20.0, 0.0])   # 20 m east


def glitch(start: int, samples: int):
    def corrupt(i, z):
        if start <= i < start + samples:
            z = z.copy()
            z[0, :2] += GLITCH
        return z
    return corrupt


def test_a_20_m_glitch_for_1_s_is_not_taken():
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 30.0)
    assert current_error(est) < 0.05
    worst = 0.0
    samples = round(1.0 / DT)
    for i in range(samples + 40):          # the glitch, then 2 s after it, watching every step
        t = fly(sea, est, t, DT, glitch(0, 1) if i < samples else None)
        worst = max(worst, position_error(sea, est, t))
        assert current_error(est) < 0.05, (i, est.x[0, 6:8])
    assert est.gated[0] == samples and est.reanchored[0] == 0 and est.restarts[0] == 0
    assert worst < 0.05, worst   # the estimate stayed on the boat (the position carried by the velocities)


def test_without_the_gate_the_same_glitch_throws_the_water_estimate_off(monkeypatch):
    monkeypatch.setattr(estimator, "POSITION_GATE", math.inf)
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 30.0)
    t = fly(sea, est, t, 1.0, glitch(0, round(1.0 / DT)))
    assert est.gated[0] == 0
    assert current_error(est) > 0.5 and position_error(sea, est, t) > 1.0


def test_a_jump_that_lasts_is_taken_after_the_reset_time():
    sea, est = sea_and_filter()
    t = fly(sea, est, 0.0, 30.0)
    steps = round((GATE_RESET_S + 1.0) / DT)
    reanchored_at = None
    for i in range(steps):
        t = fly(sea, est, t, DT, glitch(0, 1))
        if reanchored_at is None and est.reanchored[0]:
            reanchored_at = i * DT
    assert est.reanchored[0] == 1 and est.restarts[0] == 0
    assert reanchored_at == pytest.approx(GATE_RESET_S, abs=2 * DT)
    # from then on the filter follows the reported (shifted) position, and the water estimate was kept
    shifted = est.forecast(t).x[0, :2] - GLITCH
    assert math.hypot(*(shifted - sea.state[0, :2])) < 0.1
    assert current_error(est) < 0.05


def test_sound_noisy_fixes_are_never_gated():
    sea, est = sea_and_filter()
    rng = np.random.default_rng(11)

    def noisy(i, z):
        z = z.copy()
        z[0, :2] += rng.normal(0.0, 0.3, 2)
        return z
    fly(sea, est, 0.0, 120.0, noisy)
    assert est.gated[0] == 0 and est.reanchored[0] == 0
