"""ArduPilot's RC scaling and AP_MotorsUGV skid mix against golden vectors worked out by hand from
the documented algorithm (libraries/AR_Motors/AP_MotorsUGV.cpp, output_skid_steering), saturation
included, plus properties that must hold for any input."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from usvctl.core import ardupilot_motors as mu

# (steering -4500..4500, throttle -100..100, MOT_STR_THR_MIX, MOT_THST_ASYM) -> (left, right)
GOLDEN = [
    ((0, 0, 0.5, 1.0), (0.0, 0.0)),
    ((0, 50, 0.5, 1.0), (0.5, 0.5)),
    ((2250, 0, 0.5, 1.0), (0.5, -0.5)),                  # steering > 0: turn right, left thruster ahead
    ((-4500, 0, 0.5, 1.0), (-1.0, 1.0)),
    ((2250, 50, 0.5, 1.0), (1.0, 0.0)),                  # exactly at the limit: no scaling
    ((4500, 100, 0.5, 1.0), (1.0, 0.0)),                 # saturation 2: s *= 1/2, t = 1 - |s|
    ((-4500, 100, 0.5, 1.0), (0.0, 1.0)),
    ((4500, -100, 0.5, 1.0), (0.0, -1.0)),               # lower limit: t = |s| - 1
    ((2250, 100, 0.5, 1.0), (1.0, 1.0 / 3.0)),           # saturation 1.5: s = 1/3, t = 2/3
    ((2250, 100, 1.0, 1.0), (1.0, 0.0)),                 # steering priority: s kept, t = 1 - s
    # throttle priority 0.2: fair = 2/3, t *= lerp(2/3, 1, 0.3 of [0, 0.5]) = 2/3 + 0.2, s = 1 - t
    ((2250, 100, 0.2, 1.0), (1.0, 2 * (2 / 3 + 0.2) - 1.0)),
    ((2250, 100, 0.0, 1.0), (1.0, 1.0)),                 # throttle priority at 0: steering dropped
    ((0, -100, 0.5, 2.0), (-1.0, -1.0)),                 # asymmetry 2: throttle limited to -1/2, x2 below 0
    ((4500, 0, 0.5, 2.0), (0.5, -1.0)),                  # steering range max(t,0) + 1/2 at low throttle
    ((4500, 100, 0.5, 2.0), (1.0, 1.0 - 2 * (0.75 / 1.75))),   # range 0.75, saturation 1.75
    ((9000, 150, 0.5, 1.0), (1.0, 0.0)),                 # inputs constrained first
]


@pytest.mark.parametrize("inputs,expected", GOLDEN)
def test_skid_mix_golden(inputs, expected):
    left, right = mu.skid_mix(*inputs)
    assert left == pytest.approx(expected[0], abs=1e-12)
    assert right == pytest.approx(expected[1], abs=1e-12)


@pytest.mark.parametrize("pwm,high,expected", [
    (1500, 4500, 0), (1530, 4500, 0), (1470, 4500, 0),          # RCn_DZ = 30 around trim
    (1531, 4500, 9), (1469, 4500, -9),                          # C truncation toward zero, not floor
    (2000, 4500, 4500), (1000, 4500, -4500), (2200, 4500, 4500), (700, 4500, -4500),
    (1750, 100, 46), (1250, 100, -46), (1765, 4500, 2250),
])
def test_rc_scaling(pwm, high, expected):
    assert mu.pwm_to_control(pwm, 1000, 2000, 1500, 30, high) == expected


@pytest.mark.parametrize("scaled,high,expected", [
    (1000, 1000, 2000), (-1000, 1000, 1000), (0, 1000, 1500), (333.3, 1000, 1666), (-333.3, 1000, 1334),
    (4500, 4500, 2000), (-2250, 4500, 1250), (50, 100, 1750), (5000, 1000, 2000),
])
def test_servo_pwm(scaled, high, expected):
    assert mu.pwm_from_angle(scaled, high, 1000, 2000, 1500) == expected


def test_scaled_throttle():
    assert mu.scaled_throttle(0.0, 10, 0.0) == 0.0
    assert mu.scaled_throttle(50.0, 10, 0.0) == pytest.approx(55.0)
    assert mu.scaled_throttle(-50.0, 10, 0.0) == pytest.approx(-55.0)
    assert mu.scaled_throttle(50.0, 0, 0.5) == pytest.approx(100 * (-0.5 + math.sqrt(1.25)))
    assert mu.scaled_throttle(100.0, 0, 0.5) == pytest.approx(100.0)


@settings(max_examples=300, deadline=None)
@given(st.floats(-9000, 9000), st.floats(-200, 200), st.floats(0, 1), st.floats(1, 10))
def test_skid_mix_properties(steering, throttle, mix, asym):
    left, right = mu.skid_mix(steering, throttle, mix, asym)
    assert -1.0 - 1e-9 <= left <= 1.0 + 1e-9 and -1.0 - 1e-9 <= right <= 1.0 + 1e-9
    # mirror symmetry: steering the other way swaps the thrusters
    l2, r2 = mu.skid_mix(-steering, throttle, mix, asym)
    if steering != 0:
        assert (l2, r2) == pytest.approx((right, left), abs=1e-9)
    # turning right never makes the left thruster weaker than the right
    if steering > 0:
        assert left >= right - 1e-12


@settings(max_examples=200, deadline=None)
@given(st.floats(-1, 1), st.floats(-1, 1))
def test_skid_mix_is_plain_sum_inside_the_box(s, t):
    if abs(s) + abs(t) <= 1.0:
        left, right = mu.skid_mix(4500 * s, 100 * t)
        assert left == pytest.approx(t + s, abs=1e-9) and right == pytest.approx(t - s, abs=1e-9)
