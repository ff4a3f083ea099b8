"""The daemon's RC override encoding, run back to back with ArduPilot's decoding (sitl.motors_ugv).

Tolerance: ArduPilot truncates the throttle to whole percent and the steering to 1/4500 (integer
controls), and a PWM is a whole microsecond: on the default calibration (470 us above the dead zone)
one microsecond is 0.21 % of throttle and 9.6 steering units. So each thruster gets its command to
within 1 % (throttle truncation) + 0.11 % (rounding the throttle PWM) + 0.33 % (steering), < 0.015.
"""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from usvctl.core.ardupilot_motors import pwm_to_control, skid_mix
from usvctl.core.ardupilot_rc import STEERING_HIGH, THROTTLE_HIGH, RcChannel, skid_controls, skid_outputs, skid_override

CH = RcChannel()
unit = st.floats(-1.0, 1.0, allow_nan=False)


def ardupilot_outputs(ch1: int, ch3: int, asym: float = 1.0) -> tuple[float, float]:
    steering = pwm_to_control(ch1, CH.radio_min, CH.radio_max, CH.trim, CH.dead_zone, STEERING_HIGH)
    throttle = pwm_to_control(ch3, CH.radio_min, CH.radio_max, CH.trim, CH.dead_zone, THROTTLE_HIGH)
    return skid_mix(steering, throttle, thrust_asymmetry=asym)


@given(unit, unit, st.sampled_from([1.0, 1.5, 2.0]))
def test_each_thruster_gets_what_the_mixer_asked(left, right, asym):
    ch1, ch3 = skid_override(left, right, thrust_asymmetry=asym)
    assert 1000 <= ch1 <= 2000 and 1000 <= ch3 <= 2000
    got_left, got_right = ardupilot_outputs(ch1, ch3, asym)
    tol = 0.015 * asym  # reverse outputs are multiplied by a after the integer controls
    assert abs(got_left - left) <= tol and abs(got_right - right) <= tol


def test_signs_and_neutral():
    assert skid_override(0.0, 0.0) == (1500, 1500)
    ch1, ch3 = skid_override(0.5, 0.5)  # straight ahead: throttle up, no steering
    assert ch1 == 1500 and ch3 > 1530
    ch1, _ = skid_override(0.2, 0.6)    # right thruster harder: counter-clockwise, ArduPilot steering < 0
    assert ch1 < 1470
    steering, throttle = skid_controls(1.0, -1.0)
    assert (steering, throttle) == (STEERING_HIGH, 0.0)


def test_pwm_for_is_the_nearest_inverse_of_the_dead_zone_scaling():
    for high in (STEERING_HIGH, THROTTLE_HIGH):
        for control in range(-high, high + 1, max(1, high // 200)):
            pwm = CH.pwm_for(control, high)
            back = pwm_to_control(pwm, CH.radio_min, CH.radio_max, CH.trim, CH.dead_zone, high)
            step = high / 470.0  # control units per microsecond outside the dead zone
            assert abs(back - control) <= step + 1, (high, control, pwm, back)


inner = st.floats(-0.97, 0.97, allow_nan=False)  # room for the residual inside [-1, 1]


@given(inner, inner, st.sampled_from(["skid", "rudder"]))
def test_output_shaping_removes_the_rounding_bias(c0, c1, frame):
    """Held commands: the mean of what the ESCs get over N ticks equals the command to (2 x 0.02) / N, the
    bound of a first-order shaper whose carried residual stays within SHAPING_LIMIT = 0.02."""
    from usvctl.core.ardupilot_rc import OutputShaper, rudder_outputs, skid_outputs

    shaper = OutputShaper(frame)
    outputs = skid_outputs if frame == "skid" else rudder_outputs
    n = 200
    got = [outputs(*shaper.override(c0, c1)) for _ in range(n)]
    mean0 = sum(g[0] for g in got) / n
    mean1 = sum(g[1] for g in got) / n
    if frame == "rudder" and abs(c0) < 0.02:  # throttle sign flips reverse the rudder: no exact mean near zero
        return
    assert abs(mean0 - c0) <= 0.04 / n + 1e-12 and abs(mean1 - c1) <= 0.04 / n + 1e-12, (mean0, mean1)


def test_without_shaping_the_rounding_is_a_bias():
    """The reason the shaper exists: the same override every tick gives a steady offset from the wish."""
    left, right = 0.1305, 0.1297
    got = skid_outputs(*skid_override(left, right))
    assert abs(got[0] - left) + abs(got[1] - right) > 1e-3


# ---- the channel's inverse and its error bound, exhaustively (the mutation run's survivors of RcChannel)
def _scaled(ch: RcChannel, pwm: int, high: int) -> float:
    """``pwm_to_angle_dz_trim`` before its integer division: the real value a PWM stands for."""
    top, bottom = ch.trim + ch.dead_zone, ch.trim - ch.dead_zone
    if pwm > top:
        return high * (pwm - top) / (ch.radio_max - top)
    if pwm < bottom:
        return high * (pwm - bottom) / (bottom - ch.radio_min)
    return 0.0


ASYMMETRIC = RcChannel(radio_min=1100, radio_max=1900, trim=1400, dead_zone=30)   # 470 us above, 270 below


def _controls(high: int, n: int = 400):
    return [high * k / n for k in range(-n, n + 1)] + [0.25, 0.5, 1.0, -0.5, -1.0]


@pytest.mark.parametrize("ch", [CH, ASYMMETRIC], ids=["defaults", "asymmetric"])
@pytest.mark.parametrize("high", [THROTTLE_HIGH, STEERING_HIGH])
def test_pwm_for_is_the_nearest_pwm(ch, high):
    """``pwm_for(c)`` is a PWM whose real value is nearest to c among every PWM of the channel (ties either way):
    small positive controls too, which must leave the dead zone's top."""
    pwms = range(ch.radio_min, ch.radio_max + 1)
    for c in _controls(high):
        best = min(abs(_scaled(ch, p, high) - c) for p in pwms)
        got = abs(_scaled(ch, ch.pwm_for(c, high), high) - c)
        assert got <= best + 1e-9 * high, (c, ch.pwm_for(c, high), got, best)


@pytest.mark.parametrize("ch", [CH, ASYMMETRIC, RcChannel(1000, 1531, 1500, 30)],
                         ids=["defaults", "asymmetric", "one microsecond above"])
@pytest.mark.parametrize("high", [THROTTLE_HIGH, STEERING_HIGH])
def test_control_error_bounds_the_round_trip_and_is_reached_on_the_steeper_side(ch, high):
    """|control_of(pwm_for(c)) - c| <= control_error for every c, and the bound is finite for any channel with
    a side to drive. Its half-microsecond term is the steeper side's slope: on the asymmetric channel errors
    beyond what the shallower side's slope allows (1 + 0.5 high / 470) do happen (measured on 8001 controls:
    1.125 of 1.185 at high 100, 9.0 of 9.33 at 4500)."""
    bound = ch.control_error(high)
    assert math.isfinite(bound)
    worst = max(abs(ch.control_of(ch.pwm_for(c, high), high) - c) for c in _controls(high, 4000))
    assert worst <= bound + 1e-9, (worst, bound)
    if ch is ASYMMETRIC:
        assert worst > 1.0 + 0.5 * high / 470, worst
