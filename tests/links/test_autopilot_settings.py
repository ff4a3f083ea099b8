"""The daemon's model of an autopilot that is not set up as ArduPilot's defaults (``core.ardupilot_rc``):
the inverse of ``get_scaled_throttle``, the override chain inverted on a non-default calibration, the
noise shaping on it, and the list of what the daemon cannot drive.

The forward chain here is written from ``ardupilot_motors``' transcriptions with the raw parameter values
(as ``sitl.autopilot`` does), not from the module under test: RC_Channel::pwm_to_angle_dz_trim on RC1 / RC3,
AP_MotorsUGV::set_throttle's +-MOT_THR_MAX, output_skid_steering (or output_regular), get_scaled_throttle,
SRV_Channel::pwm_from_angle on SERVO1 / SERVO3, and the ESC calibrated to the servo range.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from usvctl.core import ardupilot_params as ap
from usvctl.core.ardupilot_motors import esc_command, pwm_from_angle, pwm_to_control, scaled_throttle, skid_mix
from usvctl.core.ardupilot_rc import (SETTING_NAMES, SLEW_STEPS_PER_TICK, SKID_DEFAULTS, AutopilotSettings,
                                      OutputShaper, rudder_override, skid_override, unscaled_throttle)
from usvctl.core.mixer import ThrustCurve

# the calibration, and one with the servo ranges, a convex thrust curve and a larger asymmetry moved
CAL = {"RC1_TRIM": 1530, "RC1_DZ": 50, "RC3_MIN": 1100, "RC3_TRIM": 1480, "MOT_THST_ASYM": 1.6,
       "MOT_THST_EXPO": 0.4, "MOT_THR_MIN": 5}
CAL2 = {"RC1_MIN": 1100, "RC1_MAX": 1900, "RC3_DZ": 10, "RC3_MAX": 1950, "SERVO1_MIN": 1050, "SERVO1_TRIM": 1490,
        "SERVO3_MAX": 1950, "SERVO3_TRIM": 1510, "MOT_THST_ASYM": 2.0, "MOT_THST_EXPO": -0.5, "MOT_THR_MIN": 2}
CALS = {"issue": CAL, "servo-convex": CAL2}


def params(frame: str, over: dict) -> dict:
    return {**ap.defaults(frame), **over}


# ---- the forward chain, from the transcriptions -------------------------------------------------------
def _control(p: dict, ch: int, pwm: int, high: int) -> int:
    return pwm_to_control(pwm, int(p[f"RC{ch}_MIN"]), int(p[f"RC{ch}_MAX"]), int(p[f"RC{ch}_TRIM"]),
                          int(p[f"RC{ch}_DZ"]), high)


def _esc(p: dict, ch: int, scaled: float, high: float) -> float:
    lo, hi, trim = int(p[f"SERVO{ch}_MIN"]), int(p[f"SERVO{ch}_MAX"]), int(p[f"SERVO{ch}_TRIM"])
    return esc_command(pwm_from_angle(scaled, high, lo, hi, trim), lo, trim, hi)


def forward(p: dict, frame: str, ch1: int, ch3: int) -> tuple[float, float]:
    """What the ESCs get: skid (left, right); rudder (throttle, rudder in the core's sense)."""
    thr_max = p["MOT_THR_MAX"]
    steering = float(_control(p, 1, ch1, 4500))
    throttle = max(-thr_max, min(thr_max, float(_control(p, 3, ch3, 100))))
    thr_min, expo = p["MOT_THR_MIN"], p["MOT_THST_EXPO"]
    if frame == "skid":
        left, right = skid_mix(steering, throttle, p["MOT_STR_THR_MIX"], p["MOT_THST_ASYM"])
        return (_esc(p, 1, scaled_throttle(100 * left, thr_min, expo) * 10, 1000.0),
                _esc(p, 3, scaled_throttle(100 * right, thr_min, expo) * 10, 1000.0))
    if throttle < 0:
        steering = -steering
    return _esc(p, 3, scaled_throttle(throttle, thr_min, expo), 100.0), -_esc(p, 1, steering, 4500.0)


# ---- the bound of one override ---------------------------------------------------------------------------
# An override misses its commands by ArduPilot's integer stages, taken through the chain's slopes:
# - RC input: the PWM is the nearest whole microsecond to the real one (half a microsecond), then
#   pwm_to_angle_dz_trim truncates to an integer (less than one step): dT = 1 + 0.5 * 100 / span3 throttle
#   percent, dS = 1 + 0.5 * 4500 / span1 steering units, span the microseconds on the shorter side of the dead
#   zone (RCn_MAX - (RCn_TRIM + RCn_DZ) or (RCn_TRIM - RCn_DZ) - RCn_MIN), where the slope is steepest.
# - skid mix: left = t + s, right = t - s (t = throttle / 100, s = steering / 4500): each output misses by
#   d = dT / 100 + dS / 4500 before the asymmetry, MOT_THST_ASYM times that if it is (or may round) negative.
#   Near the edge of the feasible set (an output within d of 1 or of -1 / a) the rounded controls may saturate
#   the mix; with MOT_STR_THR_MIX 0.5 the saturated output lands on the edge (within d of the wish) and the other
#   moves by at most the excess (output_skid_steering: right' - right = -(t - s) eps / (1 + eps)): 2 d there.
# - get_scaled_throttle: the output x moves by (100 - MOT_THR_MIN) / 100 of a motor move on one side of 0, then
#   through the thrust curve f, whose largest rise over a move D is at its steepest end: f(p0 + D) - f(p0) for
#   e > 0 (concave, p0 = MOT_THR_MIN / 100), 1 - f(1 - D) for e < 0 (convex), D for e = 0. If the rounding can
#   cross 0 (the wanted motor output within d of it), MOT_THR_MIN's jump from -y0 to +y0 adds 2 y0.
# - servo output: pwm_from_angle truncates to a whole microsecond: 1 / (shorter servo span) of the command.
def _f(p: float, e: float) -> float:
    return scaled_throttle(100.0 * p, 0.0, e) / 100.0


def _rise(pr: dict, move: float) -> float:
    """The largest change of an ESC command when a motor output moves by ``move`` on one side of 0."""
    thr_min, e = pr["MOT_THR_MIN"], pr["MOT_THST_EXPO"]
    d = move * (100.0 - thr_min) / 100.0
    if e == 0.0 or abs(e) > 1.0:
        return d
    p0 = thr_min / 100.0
    return _f(min(1.0, p0 + d), e) - _f(p0, e) if e > 0 else 1.0 - _f(max(0.0, 1.0 - d), e)


def _span(pr: dict, ch: int) -> int:
    return min(pr[f"RC{ch}_MAX"] - pr[f"RC{ch}_TRIM"] - pr[f"RC{ch}_DZ"], pr[f"RC{ch}_TRIM"] - pr[f"RC{ch}_DZ"]
               - pr[f"RC{ch}_MIN"])


def _servo(pr: dict, ch: int) -> float:
    return 1.0 / min(pr[f"SERVO{ch}_MAX"] - pr[f"SERVO{ch}_TRIM"], pr[f"SERVO{ch}_TRIM"] - pr[f"SERVO{ch}_MIN"])


def _motor_of(pr: dict, c: float) -> float:
    """The motor output whose scaled value is the ESC command c, by bisection of scaled_throttle (monotonic)."""
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if scaled_throttle(100 * mid, pr["MOT_THR_MIN"], pr["MOT_THST_EXPO"]) < 100 * abs(c) \
            else (lo, mid)
    return math.copysign(hi, c) if c else 0.0


def skid_bound(pr: dict, c: float, c_other: float) -> float:
    """The most thruster command c (the other one c_other) may be missed by one override."""
    dT = 1.0 + 0.5 * 100.0 / _span(pr, 3)
    dS = 1.0 + 0.5 * 4500.0 / _span(pr, 1)
    d = dT / 100.0 + dS / 4500.0
    a = max(pr["MOT_THST_ASYM"], 1.0)
    pre = [m if m >= 0 else m / a for m in (_motor_of(pr, c), _motor_of(pr, c_other))]
    if any(x > 1.0 - d or x < -1.0 / a + d for x in pre):
        d *= 2.0
    m = _motor_of(pr, c)
    move = d if m >= d else a * d
    jump = 2.0 * scaled_throttle(1e-9, pr["MOT_THR_MIN"], pr["MOT_THST_EXPO"]) / 100.0 \
        if pr["MOT_THR_MIN"] > 0 and abs(m) < a * d else 0.0
    return _rise(pr, move) + jump + max(_servo(pr, 1), _servo(pr, 3))


def skid_bound_max(pr: dict) -> float:
    """The bound over every target: saturation's factor 2, the asymmetry and the jump all at once."""
    dT = 1.0 + 0.5 * 100.0 / _span(pr, 3)
    dS = 1.0 + 0.5 * 4500.0 / _span(pr, 1)
    a = max(pr["MOT_THST_ASYM"], 1.0)
    jump = 2.0 * scaled_throttle(1e-9, pr["MOT_THR_MIN"], pr["MOT_THST_EXPO"]) / 100.0 if pr["MOT_THR_MIN"] else 0.0
    return _rise(pr, 2.0 * a * (dT / 100.0 + dS / 4500.0)) + jump + max(_servo(pr, 1), _servo(pr, 3))


# ---- the inverse of get_scaled_throttle ---------------------------------------------------------------------
FLT_EPSILON = 1.1920929e-7   # ArduPilot's is_zero() threshold: a smaller MOT_THST_EXPO is no curve on the autopilot
expos = st.one_of(st.floats(-1.0, 1.0, allow_nan=False).filter(lambda e: e == 0.0 or abs(e) >= FLT_EPSILON),
                  st.sampled_from([0.0, 1.5, -2.0]))


def _float_error(expo: float) -> float:
    """What double arithmetic leaves in get_scaled_throttle's output [%]: its numerator (e - 1) + sqrt(...) is the
    difference of two numbers near 1 - e, good to a few ulps (~4.4e-16), then divided by 2 e and times 100:
    ~2.2e-14 / |e|; 2e-13 / |e| leaves a factor 10, plus 1e-9 for the rest (a hair beside one throttle step)."""
    return 1e-9 + (2e-13 / abs(expo) if expo != 0.0 and abs(expo) <= 1.0 else 0.0)


@given(st.floats(-100.0, 100.0, allow_nan=False), st.sampled_from([0, 1, 5, 20]), expos)
@example(10.0, 20, 0.0)    # the midpoint of MOT_THR_MIN 20's jump, where hypothesis once found the tie
@example(50.0, 0, -1.0)    # the ends of MOT_THST_EXPO's range: the curve still applies there
@example(-30.0, 5, 1.0)
def test_unscaled_throttle_round_trips_scaled_throttle(y, thr_min, expo):
    """scaled_throttle(unscaled_throttle(y)) = y wherever ArduPilot can make y, to floating point; in the jump
    (0, y0) of MOT_THR_MIN, the nearer of 0 and y0 (the inverse gives 0 or a throttle 1e-6 % above it)."""
    x = unscaled_throttle(y, thr_min, expo)
    assert -100.0 <= x <= 100.0 and (x == 0.0 or math.copysign(1.0, x) == math.copysign(1.0, y))
    back = scaled_throttle(x, thr_min, expo)
    y0 = scaled_throttle(1e-12, thr_min, expo)      # the smallest output a throttle above 0 makes
    if abs(y) >= y0 or thr_min == 0:
        assert abs(back - y) <= _float_error(expo), (y, x, back)
    elif abs(abs(y) - 0.5 * y0) <= 1e-9 * y0:    # the jump's midpoint (y0 here carries 1e-12 of throttle):
        assert back == 0.0 or abs(abs(back) - y0) <= 1e-4, (y, x, back, y0)    # 0 and y0 are equally near
    else:
        nearest = 0.0 if abs(y) < 0.5 * y0 else math.copysign(y0, y)
        assert abs(back - nearest) <= 1e-4, (y, x, back, y0)     # 1e-6 % of throttle through a slope < 2.5


@given(st.floats(-100.0, 100.0, allow_nan=False), st.sampled_from([0, 1, 5, 20]), expos)
def test_scaled_throttle_then_unscaled_gives_the_throttle_back(x, thr_min, expo):
    """The other way round: every throttle is found again (the inverse's slope (1 - e + 2 e q) 100 / (100 - thr_min)
    is at most 2.5, so the forward's floating-point error grows by that much at most); a throttle a hair above 0
    gives the jump's edge y0, whose inverse is the throttle 1e-6 % above 0."""
    back = unscaled_throttle(scaled_throttle(x, thr_min, expo), thr_min, expo)
    assert abs(back - x) <= 2.5 * _float_error(expo) + (1e-6 if thr_min > 0 and abs(x) < 1e-6 else 0.0), back


# ---- one override on a non-default calibration ------------------------------------------------------------------
GRID = np.linspace(-1.0, 1.0, 41)


@pytest.mark.parametrize("name", list(CALS))
def test_skid_override_on_a_non_default_calibration(name):
    """For every wanted (left, right) of a 41 x 41 grid of [-1, 1]^2 the override, through the forward chain with
    the same parameters, gives each thruster its command within the bound derived above."""
    pr = params("skid", CALS[name])
    s = AutopilotSettings.from_params(pr, "skid")
    worst = 0.0
    for left in GRID:
        for right in GRID:
            ch1, ch3 = skid_override(left, right, s)
            got = forward(pr, "skid", ch1, ch3)
            for g, c, other in ((got[0], left, right), (got[1], right, left)):
                bound = skid_bound(pr, c, other)
                assert abs(g - c) <= bound + 1e-12, (name, left, right, ch1, ch3, got, bound)
                worst = max(worst, abs(g - c) / bound)
    assert worst > 0.3, worst        # the bound is of the size of what happens, not a blanket


def test_rudder_override_on_a_non_default_calibration():
    """A rudder boat: the propeller's command within dT / 100 through the curve (+ the jump near 0) and one servo
    microsecond; the rudder's within dS / 4500 and one microsecond (away from a throttle that rounds to the
    other sign, where ArduPilot reverses the rudder: |throttle| above the rounding)."""
    pr = params("rudder", CAL)
    s = AutopilotSettings.from_params(pr, "rudder")
    dT = 1.0 + 0.5 * 100.0 / _span(pr, 3)
    dS = 1.0 + 0.5 * 4500.0 / _span(pr, 1)
    y0 = scaled_throttle(1e-9, pr["MOT_THR_MIN"], pr["MOT_THST_EXPO"]) / 100.0
    for thr in GRID:
        for rud in GRID:
            ch1, ch3 = rudder_override(thr, rud, s)
            got_thr, got_rud = forward(pr, "rudder", ch1, ch3)
            near0 = abs(_motor_of(pr, thr)) < dT / 100.0
            assert abs(got_thr - thr) <= _rise(pr, dT / 100.0) + (2 * y0 if near0 else 0.0) + _servo(pr, 3) + 1e-12
            if not near0:
                assert abs(got_rud - rud) <= dS / 4500.0 + _servo(pr, 1) + 1e-12, (thr, rud, got_rud)


# ---- the noise shaping on it -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(CALS))
def test_shaping_gives_the_exact_mean_on_a_non_default_calibration(name):
    """Held commands: sum_k got_k = N c + r_0 - r_N (first-order error feedback telescopes while the residual is
    never clamped and the target never clipped), so |mean - c| <= |r_N| / N <= E / N with E the bound of one
    override over every target (skid_bound_max: saturation, asymmetry, the jump). The grid keeps |c| <= 1 - E so
    that c + r stays inside [-1, 1]."""
    pr = params("skid", CALS[name])
    s = AutopilotSettings.from_params(pr, "skid")
    e_max = skid_bound_max(pr)
    n = 200
    for left in np.linspace(-(1.0 - e_max), 1.0 - e_max, 13):
        for right in np.linspace(-(1.0 - e_max), 1.0 - e_max, 13):
            shaper = OutputShaper("skid", s)
            total = np.zeros(2)
            for _ in range(n):
                got = forward(pr, "skid", *shaper.override(left, right))
                assert np.allclose(got, shaper.output, rtol=0, atol=1e-15)   # the shaper's model is the chain
                total += got
            err = np.abs(total / n - (left, right))
            assert np.all(err <= e_max / n + 1e-12), (name, left, right, err, e_max / n)


inner = st.floats(-0.95, 0.95, allow_nan=False)


@given(inner, inner, st.floats(-0.002, 0.002), st.floats(-0.002, 0.002))
def test_held_commands_move_the_throttle_by_at_most_two_steps_a_tick(c0, c1, v0, v1):
    """The MOT_SLEWRATE threshold's premise (AutopilotSettings.problems): on ArduPilot's defaults, a held command
    (or one that changes by up to 0.002 a tick, 0.04 /s at 20 Hz: the laws' commands in steady flight) moves the
    integer throttle control by at most SLEW_STEPS_PER_TICK steps from one tick to the next."""
    shaper = OutputShaper("skid")
    assert SKID_DEFAULTS.slew_steps("skid") == SLEW_STEPS_PER_TICK == 2
    prev = None
    for k in range(60):
        _, ch3 = shaper.override(c0 + v0 * k, c1 + v1 * k)
        t = SKID_DEFAULTS.throttle.control_of(ch3, 100)
        if prev is not None and k > 2:
            assert abs(t - prev) <= SLEW_STEPS_PER_TICK, (k, prev, t)
        prev = t


COARSE = {**CALS, "thr-min-10": {"MOT_THR_MIN": 10}, "thr-min-20-expo": {"MOT_THR_MIN": 20, "MOT_THST_EXPO": 0.3},
          "asym-expo": {"MOT_THST_ASYM": 1.6, "MOT_THST_EXPO": 0.4}}


@pytest.mark.parametrize("name", list(COARSE))
@pytest.mark.parametrize("frame", ["skid", "rudder"])
def test_held_commands_move_the_throttle_by_at_most_slew_steps_on_a_coarse_calibration(name, frame):
    """The same premise where the dither is coarse: held commands of a 17 x 17 grid, the daemon's timed and
    thrust-space shaping (20 Hz ticks on a 50 Hz autopilot: held 0.8 and 1.2 in turn; 400 / 200 N thrusters),
    move the throttle by at most ``slew_steps`` whole percent a tick."""
    s = AutopilotSettings.from_params(COARSE[name], frame)
    curve = ThrustCurve(400.0, 200.0)
    steps = s.slew_steps(frame)
    worst = 0
    for c0 in np.linspace(-0.95, 0.95, 17):
        for c1 in np.linspace(-0.95, 0.95, 17):
            shaper = OutputShaper(frame, s, (curve, curve) if frame == "skid" else (curve, None))
            prev = None
            for k in range(30):
                _, ch3 = shaper.override(c0, c1, held=1.2 if k % 2 else 0.8)
                t = s.throttle.control_of(ch3, 100)
                if prev is not None and k > 3:
                    worst = max(worst, abs(t - prev))
                prev = t
    assert worst <= steps, (name, frame, worst, steps)


# ---- settings and problems -----------------------------------------------------------------------------------
def test_settings_of_parameters():
    s = AutopilotSettings.from_params(params("skid", CAL), "skid")
    assert (s.steering.trim, s.steering.dead_zone, s.throttle.radio_min, s.throttle.trim) == (1530, 50, 1100, 1480)
    assert (s.thrust_asymmetry, s.thrust_expo, s.throttle_min) == (1.6, 0.4, 5)
    assert AutopilotSettings.from_params(s.params(), "skid") == s and list(s.params()) == list(SETTING_NAMES)
    assert AutopilotSettings.default("skid") == AutopilotSettings() == AutopilotSettings.from_params({}, "skid")
    rudder = AutopilotSettings.default("rudder")
    assert (rudder.servo1_function, rudder.servo3_function) == (26, 70)
    # AP_MotorsUGV::sanity_check_parameters: MOT_THR_MAX in 5..100, MOT_THR_MIN in 0..min(20, MOT_THR_MAX)
    s = AutopilotSettings.from_params({"MOT_THR_MAX": 250, "MOT_THR_MIN": 35, "RC1_TRIM": 1519.6}, "skid")
    assert (s.throttle_max, s.throttle_min, s.steering.trim) == (100, 20, 1520)
    assert AutopilotSettings.from_params({"MOT_THR_MAX": 2, "MOT_THR_MIN": 9}, "skid").throttle_min == 5
    with pytest.raises(ValueError, match="RC3_TRIM = nan"):
        AutopilotSettings.from_params({"RC3_TRIM": math.nan}, "skid")


def test_the_defaults_and_the_calibrations_can_be_driven():
    for frame in ("skid", "rudder"):
        assert AutopilotSettings.default(frame).problems(frame, 20.0) == []
        assert AutopilotSettings.from_params(params(frame, {**CAL, "MOT_SLEWRATE": 400}), frame).problems(frame, 20.0) \
            == []
    s = AutopilotSettings.from_params({"MOT_SLEWRATE": 0}, "skid")             # 0: no slew limit at all
    assert s.problems("skid", 50.0) == []
    assert AutopilotSettings.from_params({"MOT_SLEWRATE": 40}, "skid").problems("skid", 20.0) == []


UNDRIVABLE = [
    ("skid", {"FRAME_CLASS": 1}, "FRAME_CLASS is 1 (Rover)"),
    ("skid", {"SERVO1_FUNCTION": 26}, "SERVO1_FUNCTION is 26 (GroundSteering), a skid boat needs 73 (ThrottleLeft)"),
    ("skid", {"SERVO3_FUNCTION": 70}, "SERVO3_FUNCTION is 70 (Throttle), a skid boat needs 74 (ThrottleRight)"),
    ("rudder", {"SERVO1_FUNCTION": 73}, "SERVO1_FUNCTION is 73 (ThrottleLeft), a rudder boat needs 26"),
    ("rudder", {"SERVO3_FUNCTION": 0}, "SERVO3_FUNCTION is 0 (Disabled), a rudder boat needs 70 (Throttle)"),
    ("skid", {"MOT_THR_MAX": 80}, "MOT_THR_MAX is 80 %"),
    ("skid", {"MOT_SLEWRATE": 39}, "MOT_SLEWRATE is 39 %/s: at 20 Hz on this calibration the daemon needs 0 (off) or "
                                   ">= 40 %/s"),
    ("skid", {**CAL, "MOT_SLEWRATE": 379}, "MOT_SLEWRATE is 379 %/s: at 20 Hz on this calibration the daemon needs 0 "
                                           "(off) or >= 380 %/s"),
    ("rudder", {"RC1_MIN": 1470}, "RC1_MIN 1470 >= RC1_TRIM - RC1_DZ (1500 - 30)"),
    ("skid", {"RC3_MAX": 1530}, "RC3_TRIM + RC3_DZ (1500 + 30) >= RC3_MAX 1530"),
    ("skid", {"RC3_DZ": -1}, "RC3_DZ is -1"),
    ("skid", {"RC1_MIN": 1600, "RC1_MAX": 1400}, "RC1_MIN 1600 >= RC1_TRIM - RC1_DZ"),
    ("skid", {"SERVO3_TRIM": 2000}, "SERVO3_MIN 1000, SERVO3_TRIM 2000, SERVO3_MAX 2000"),
    ("rudder", {"SERVO1_MIN": 1500}, "SERVO1_MIN 1500, SERVO1_TRIM 1500, SERVO1_MAX 2000"),
]


@pytest.mark.parametrize("frame, over, needle", UNDRIVABLE)
def test_each_undrivable_setting_is_named(frame, over, needle):
    problems = AutopilotSettings.from_params(over, frame).problems(frame, 20.0)
    assert any(needle in p for p in problems), problems
    assert all(any(k in p for k in over) for p in problems), problems   # and nothing else is blamed


@pytest.mark.parametrize("name", list(CALS))
@pytest.mark.parametrize("kind", ["linear", "quadratic"])
def test_timed_thrust_shaping_gives_the_exact_time_mean_of_thrust(name, kind):
    """On a coarse calibration the daemon's shaper makes the *time* mean of the *thrust* exact, with overrides in
    force 0.8 and 1.2 periods in turn (a 20 Hz daemon on a 50 Hz autopilot) and a thrust curve whose reverse is
    half its forward thrust. With E = integral of (wanted - got) u dt (u = thrust / max_forward) and the residual
    r = E / T never clamped, sum_k (u_w - u_k) held_k = r_N, and |r| <= held |miss| / (1 - |1 - held|) <= 1.5 x
    the miss of one override in u (its command miss, skid_bound_max, through the curve's steepest slope: 1 linear,
    2 quadratic); over N ticks (sum of held = N) the mean thrust misses by at most that over N."""
    pr = params("skid", CALS[name])
    s = AutopilotSettings.from_params(pr, "skid")
    curve = ThrustCurve(400.0, 200.0, kind)
    slope = 1.0 if kind == "linear" else 2.0
    bound = 1.5 * skid_bound_max(pr) * slope
    n = 200
    margin = 1.0 - 2.0 * skid_bound_max(pr)
    for left in np.linspace(-margin, margin, 9):
        for right in np.linspace(-margin, margin, 9):
            shaper = OutputShaper("skid", s, (curve, curve))
            assert not shaper.fine
            total = np.zeros(2)
            for k in range(n):
                held = 1.2 if k % 2 else 0.8                 # how long the *previous* override was in force
                got = forward(pr, "skid", *shaper.override(left, right, held=held if k else None))
                # this override is in force for the held the next call is given: 1.2 after an even k, 0.8 after odd
                total += np.array([curve.thrust(g) for g in got]) * (0.8 if k % 2 else 1.2)
            want = np.array([curve.thrust(left), curve.thrust(right)])
            err = np.abs(total / n - want) / curve.max_forward
            assert np.all(err <= bound / n + 1e-12), (name, kind, left, right, err, bound / n)


def test_non_finite_parameters_are_named_each():
    with pytest.raises(ValueError) as exc:
        AutopilotSettings.from_params({"RC1_MIN": math.nan, "MOT_THR_MIN": math.inf}, "skid")
    assert str(exc.value) == "not finite: MOT_THR_MIN = inf, RC1_MIN = nan"
