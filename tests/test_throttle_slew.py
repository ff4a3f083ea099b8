"""ArduPilot Rover's throttle slew (MOT_SLEWRATE) as the daemon tells its estimator (``ardupilot_rc.ThrottleSlew``,
``OutputShaper.acting``), against the SITL's autopilot (``sitl.autopilot``, ArduPilot's ``slew_limit_throttle``).

- the slewed throttle's mean over a control period is the mean of the autopilot's throttle over its loops, to
  rounding, for periods of 2 and 5 loops, steps up and down, a change of mind mid-ramp, and no slew (0);
- the ESC commands it gives are the autopilot's mean ESC commands to one whole microsecond of the servo (the
  servo's truncation, 1 / 500 of the range: the mean of truncated values against the truncation of the mean);
  once the throttle has reached what was asked, ``acting`` is ``output`` itself;
- what for: a boat at 1 m/s braking hard (-60 % throttle for 0.4 s) in still water; told the commands at once the
  estimator finds a current beyond issue 7's 0.05 m/s, told them through the slew it stays within it.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sitl.autopilot import MANUAL, Autopilot
from sitl.params import Params, param_table
from usvctl.config import load_scenario
from usvctl.core.ardupilot_rc import AP_LOOP_S, AutopilotSettings, OutputShaper, ThrottleSlew, controls_of
from usvctl.core.estimator import FleetEstimator
from usvctl.core.mixer import ThrustCurve, mixer_from_config
from usvctl.core.plant import Plant

SEED6 = Path(__file__).resolve().parents[1] / "config" / "fleets" / "seed-6.yaml"
SERVO_STEP = 1.0 / 500.0     # one whole microsecond of a 1000-1500-2000 servo, as an ESC command


def _autopilot(slew: float) -> Autopilot:
    p = Params(param_table(2, "skid", 400, 200, 0.0))
    p.configure("MOT_SLEWRATE", slew)
    ap = Autopilot(p, "skid")
    ap.set_mode(MANUAL)
    ap.arm(True)
    return ap


def _fly(slew: float, loops: int, asks: list[tuple[float, float]]):
    """Each ask (left, right in [-1, 1]) held for ``loops`` autopilot loops: the SITL's throttle and ESC commands
    loop by loop, and the shaper's slewed mean and ``acting`` for each period."""
    ap, settings = _autopilot(slew), replace(AutopilotSettings.default("skid"), slew_rate=float(slew))
    shaper, mine = OutputShaper("skid", settings), ThrottleSlew(slew)
    period, t, now_us, rows = loops * AP_LOOP_S, 0.0, 0, []
    for left, right in asks:
        ch1, ch3 = shaper.override(left, right)
        ap.set_override(1, ch1, now_us)
        ap.set_override(3, ch3, now_us)
        thr, escs = [], []
        for _ in range(loops):
            now_us += int(AP_LOOP_S * 1e6)
            ap.update(now_us, AP_LOOP_S)
            thr.append(ap.throttle)
            escs.append(ap.actuator_command())
        wanted = controls_of(ch1, ch3, settings)[1]
        rows.append((np.mean(thr), mine.mean_over(t, wanted, period), np.mean(escs, axis=0),
                     shaper.acting(t, period), shaper.output, thr[-1] == wanted))
        t += period
    return rows


ASKS = [(0.3, 0.3)] * 3 + [(-0.6, -0.6)] * 4 + [(0.8, 0.6)] * 2 + [(-0.2, -0.1)] + [(0.5, 0.5)] * 60


@pytest.mark.parametrize("slew", [100.0, 37.0, 0.0])
@pytest.mark.parametrize("loops", [2, 5])
def test_the_slewed_mean_is_the_autopilots(slew, loops):
    rows = _fly(slew, loops, ASKS)
    same = 0
    for k, (sitl_thr, my_thr, sitl_esc, acting, output, settled) in enumerate(rows):
        assert my_thr == pytest.approx(sitl_thr, abs=1e-9), k
        assert np.allclose(acting, sitl_esc, atol=SERVO_STEP + 1e-9), (k, acting, sitl_esc)
        if settled and (k == 0 or rows[k - 1][5]):     # reached in this period and the one before: no slew left
            assert acting == output, k
            same += 1
    assert same >= 10                               # the steady end (60 periods of one ask) took that branch
    if slew:
        assert any(not r[5] for r in rows)          # the slew did act on these steps (so the test can fail)


def test_a_tick_stamped_before_the_last_carries_nothing():
    """A fleet clock stepped back (a tick stamped before the one before it) carries the throttle nowhere: the
    period starts from the throttle the last carry left, as a fresh slew's first period does."""
    s, fresh = ThrottleSlew(100.0), ThrottleSlew(100.0)
    s.mean_over(1.0, 50.0, AP_LOOP_S)
    assert s.mean_over(0.9, 50.0, AP_LOOP_S) == fresh.mean_over(0.9, 50.0, AP_LOOP_S) == 100.0 * AP_LOOP_S


def test_before_any_override_the_escs_get_neutral():
    for frame in ("skid", "rudder"):
        assert OutputShaper(frame).acting(0.0, 2 * AP_LOOP_S) == (0.0, 0.0)


def test_a_command_held_at_the_end_of_reverse_does_not_wind_the_residual_up():
    """A coarse calibration (MOT_THR_MIN 5) with 400 N forward, 200 N reverse thrusters: its shaper works in
    thrust over forward thrust, u in [-0.5, 1]. Held at full reverse on an autopilot that limits the throttle to
    80 % (MOT_THR_MAX), the ESCs get 0.8 of it: what the shaper misses there cannot be made up beyond the range's
    end, so the residual after 60 ticks is the one after 2 (it does not accumulate), and the first override
    asked neutral afterwards is the same as after a short hold."""
    settings = AutopilotSettings.from_params({"MOT_THR_MIN": 5, "MOT_THR_MAX": 80}, "skid")
    curve = ThrustCurve(400.0, 200.0)

    def held(ticks: int) -> tuple:
        sh = OutputShaper("skid", settings, (curve, curve))
        assert not sh.fine
        for _ in range(ticks):
            sh.override(-1.0, -1.0)
        return sh.residual, sh.override(0.0, 0.0)

    assert held(60) == held(2)


def test_without_the_slew_the_estimator_reads_a_brake_as_water():
    sc = load_scenario(SEED6)
    b = sc.boat(6)
    mixer = mixer_from_config(b.actuators)
    found = {}
    for told in ("output", "acting"):
        ap = _autopilot(100.0)
        shaper = OutputShaper("skid")
        plant = Plant([b.vessel], [mixer], [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
        est = FleetEstimator([b.vessel], [mixer], np.array([0.0]))
        period, now_us, worst = 2 * AP_LOOP_S, 0, 0.0
        for k in range(150):                          # 6 s of 25 Hz control ticks
            t = k * period
            est.observe(t, plant.measure())
            ask = 0.15 if t < 0.2 else (-0.6 if t < 0.6 else 0.25)
            ch1, ch3 = shaper.override(ask, ask)
            ap.set_override(1, ch1, now_us)
            ap.set_override(3, ch3, now_us)
            est.sent(t, np.array([shaper.output if told == "output" else shaper.acting(t, period)]))
            for _ in range(2):
                now_us += int(AP_LOOP_S * 1e6)
                ap.update(now_us, AP_LOOP_S)
                plant.step(np.array([ap.actuator_command()]), AP_LOOP_S)
            worst = max(worst, math.hypot(*est.current(0)))
        found[told] = worst
    assert found["output"] > 0.05 and found["acting"] <= 0.05, found
