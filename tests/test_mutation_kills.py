"""Tests that kill the mutants of the core that survived the rest of the fast suite (issue 13 item 6).

benchmarks/mutation_score.py runs mutmut 3 on usvctl/core; each test here names the mutation it kills
(module, function, the edit) and was checked to fail with that mutant applied. Tolerances come from the
arithmetic in the comments: an exact equality where the computation is exact in binary floating point,
otherwise a bound on the rounding, far below the mutant's error. Pure functions only: no process, no socket.
"""

from __future__ import annotations

import copy
import math
from fractions import Fraction

import numpy as np
import pytest

import test_failsafe_laws as failsafe_laws   # its fleet (tests/ is on the path, as for waiting.py)

from usvctl.config import scenario_from_dict
from usvctl.core import frames, laws, model
from usvctl.core.controller import (NEUTRAL, NONE, STOPPED_SPEED, BoatController, ControlOutput, Estimate, Failsafe,
                                    Measurement, virtual_vehicle)
from usvctl.core.formation import ShapeChange, auto_over
from usvctl.core.frames import body_velocity, enu_from_ned, flu_from_frd, wrap_pi
from usvctl.core.laws import Desired, Drift, LawResult, Neighbour, Own
from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config
from usvctl.core.model import VesselParams, world_accelerations


# ==== frames ===================================================================================================

def test_wrap_pi_leaves_a_wrapped_angle_untouched_when_a_plus_pi_is_exact():
    """frames.wrap_pi, ``angle + pi`` -> ``angle - pi``: the same angle mod 2 pi, not the same number.

    For a in [-pi, pi) with a + pi exact in floating point, r = a + pi lies in [0, 2 pi), r % 2 pi = r exactly
    and r - pi = a exactly (a is representable): wrap_pi(a) == a bit for bit. The mutant's a - pi lies in
    [-2 pi, 0), and the % adds 2 pi with a rounding of its own, so for about a fifth of such angles the
    result is off by an ulp."""
    checked = 0
    for k in range(-3141, 3142):
        a = k / 1000.0
        if Fraction(a) + Fraction(math.pi) != Fraction(a + math.pi):
            continue            # a + pi rounded: both forms may be off by that rounding
        checked += 1
        assert wrap_pi(a) == a, a
    assert checked > 3000


def test_wrap_pi_just_below_minus_pi_stays_in_range_and_on_the_angle():
    """frames.wrap_pi, ``0.0 if r >= TWO_PI`` -> ``1.0 if ...``: the branch for r rounding up to 2 pi.

    a = the float just below -pi: a + pi = -2^-51 exactly, and (-2^-51) % 2 pi = 2 pi - 2^-51 rounds to 2 pi
    (a tie to even at the ulp 2^-50 of [4, 8)). The result must lie in [-pi, pi) and equal a mod 2 pi to
    within that rounding (2^-51 + the ulp of pi); the mutant gives 1 - pi, one radian off."""
    a = math.nextafter(-math.pi, -math.inf)
    assert (a + math.pi) % frames.TWO_PI >= frames.TWO_PI          # the branch is taken
    r = wrap_pi(a)
    assert -math.pi <= r < math.pi
    assert abs(math.remainder(r - a, frames.TWO_PI)) <= 2.0 ** -50


def test_the_down_and_up_components_default_to_zero():
    """frames.enu_from_ned / flu_from_frd, default ``down: float = 0.0`` -> ``1.0``: a planar vector (two
    arguments) has no vertical component: (east, north, 0) and (forward, left, 0), exactly (negation of 0.0
    gives -0.0, which equals 0.0)."""
    assert enu_from_ned(3.0, 2.0) == (2.0, 3.0, 0.0)
    assert flu_from_frd(3.0, 2.0) == (3.0, -2.0, 0.0)
    assert frames.ned_from_enu(3.0, 2.0) == (2.0, 3.0, 0.0)
    assert frames.frd_from_flu(3.0, 2.0) == (3.0, -2.0, 0.0)


# ==== ardupilot_motors ==========================================================================================

def test_skid_mix_between_half_and_full_steering_priority_interpolates_the_steering_scale():
    """ardupilot_motors._lerp, ``/ (t_hi - t_lo)`` -> ``/ (t_hi + t_lo)``: MOT_STR_THR_MIX strictly between 0.5
    and 1 (the existing tests use 0.5 and 1, where the two denominators give the same end points).

    steering 2250 (s = 0.5), throttle 100 (t = 1), no asymmetry: lower = -1, best = 0, range 1, saturation
    max(1 + 0.5, (1 - 0.5) / -1) = 1.5, so fair = 2/3. mix = 0.75 scales s by lerp(2/3, 1, 0.75, 0.5, 1) =
    2/3 + (1/3)(0.25 / 0.5) = 5/6: s = 5/12, t = 1 - 5/12 = 7/12, left = 1, right = 1/6. The mutant's
    0.25 / 1.5 gives s = 13/36 and right = 5/18. A handful of roundings on numbers below 2: 1e-12 is ample."""
    from usvctl.core.ardupilot_motors import skid_mix

    left, right = skid_mix(2250.0, 100.0, str_thr_mix=0.75)
    assert left == pytest.approx(1.0, abs=1e-12)
    assert right == pytest.approx(1.0 / 6.0, abs=1e-12)


def test_esc_command_of_no_pulse_and_of_a_tiny_pulse():
    """ardupilot_motors.esc_command, ``pwm <= 0`` -> ``pwm < 0`` / ``pwm <= 1``, ``return 0.0`` -> ``1.0``:
    PWM 0 is "no pulse", neutral, exactly 0; PWM 1 is a pulse far below pwm_min: (1 - 1500) / 500 < -1,
    clipped to full reverse, exactly -1."""
    from usvctl.core.ardupilot_motors import esc_command

    assert esc_command(0, 1000, 1500, 2000) == 0.0
    assert esc_command(-5, 1000, 1500, 2000) == 0.0
    assert esc_command(1, 1000, 1500, 2000) == -1.0


# ==== state_codec ==============================================================================================

def test_fleet_tag_is_the_little_endian_reading_of_the_blake2s_16_digest():
    """state_codec.fleet_tag, ``int.from_bytes(..., "little")`` -> ``int.from_bytes(...)`` (big-endian by
    default in Python >= 3.11): the documented tag is byte 0 + 256 byte 1 of the 2-byte digest. "seed"
    digests to 0a c1, so the tag is 0xc10a, the mutant's 0x0ac1."""
    import hashlib

    from usvctl.core.state_codec import fleet_tag

    digest = hashlib.blake2s(b"seed", digest_size=2).digest()
    assert digest[0] != digest[1]
    assert fleet_tag("seed") == digest[0] + 256 * digest[1] == 0xC10A


def test_esc_command_clips_to_full_reverse_and_full_forward():
    """ardupilot_motors.esc_command, the final clip ``-1.0 if c < -1.0 else 1.0 if c > 1.0 else c`` (dropped
    comparisons, -1.0 -> +1.0 / -2.0, -1.0 -> -2.0 as the bound): pulses 100 us beyond pwm_min / pwm_max of a
    1000-1500-2000 ESC give c = -1.2 / +1.2, clipped to exactly -1 / +1; inside, c is linear and exact
    ((1250 - 1500) / 500 = -0.5)."""
    from usvctl.core.ardupilot_motors import esc_command

    assert esc_command(900, 1000, 1500, 2000) == -1.0
    assert esc_command(2100, 1000, 1500, 2000) == 1.0
    assert esc_command(1250, 1000, 1500, 2000) == -0.5
    assert esc_command(1750, 1000, 1500, 2000) == 0.5


def test_esc_command_with_a_one_microsecond_range_is_full_one_step_from_trim():
    """ardupilot_motors.esc_command, ``max(pwm_max - pwm_trim, 1)`` -> ``max(..., 2)`` (and the same below
    trim): the floor 1 only guards a zero range, so with max = trim + 1 (min = trim - 1) one microsecond from
    trim is the full command, exactly +-1 (the mutant halves it)."""
    from usvctl.core.ardupilot_motors import esc_command

    assert esc_command(1501, 1499, 1500, 1501) == 1.0
    assert esc_command(1499, 1499, 1500, 1501) == -1.0


# ==== mixer ====================================================================================================

def test_propeller_rudder_validation_names_the_field():
    """mixer.PropellerRudder.__post_init__, the field names in the messages ("XXrudder_gainXX", a message of
    None): the error must say which field of the actuator config is wrong."""
    from usvctl.core.mixer import PropellerRudder, ThrustCurve

    prop = ThrustCurve(100.0, 50.0)
    with pytest.raises(ValueError, match=r"^propeller must be a ThrustCurve, got 3"):
        PropellerRudder(3, 1.0)
    with pytest.raises(ValueError, match=r"^rudder_gain must be a finite number > 0"):
        PropellerRudder(prop, 0.0)
    with pytest.raises(ValueError, match=r"^wash_gain must be a finite number >= 0"):
        PropellerRudder(prop, 1.0, -1.0)
    with pytest.raises(ValueError, match=r"^priority must be one of force, torque"):
        PropellerRudder(prop, 1.0, 0.0, "scale")


def test_propeller_rudder_forces_clip_the_rudder_command():
    """mixer.PropellerRudder.to_forces, ``_clip(rudder, -1.0, 1.0)`` -> bounds -2 / 2: a rudder command beyond
    full deflection makes the full-deflection torque. Linear propeller 100 N, throttle 0.5: t = 50 N;
    u = 2, wash 0.1: q = 4 + 5 = 9; k_r = 3: T = 3 * 9 * (+-1) = +-27 exactly (small integers)."""
    from usvctl.core.mixer import PropellerRudder, ThrustCurve

    m = PropellerRudder(ThrustCurve(100.0, 50.0), 3.0, 0.1)
    assert m.to_forces(0.5, 1.5, 2.0) == (50.0, 27.0)
    assert m.to_forces(0.5, -1.5, 2.0) == (50.0, -27.0)


def test_propeller_rudder_exactly_full_rudder_is_not_saturated():
    """mixer.PropellerRudder.to_commands, ``abs(raw) > 1.0`` -> ``>= 1.0``: saturated means the request was
    changed. k_r = 2, u = 1, no wash: q = 1, and T = 2 needs raw = 2 / (2 * 1) = 1 exactly: full rudder makes
    T exactly, nothing changed, not saturated."""
    from usvctl.core.mixer import PropellerRudder, ThrustCurve

    res = PropellerRudder(ThrustCurve(100.0, 50.0), 2.0).to_commands(10.0, 2.0, 1.0)
    assert res.commands == (0.1, 1.0) and res.T == 2.0 and res.F == 10.0
    assert res.saturated is False


def test_propeller_rudder_has_no_authority_at_exactly_q_min():
    """mixer.PropellerRudder.to_commands, ``q > Q_MIN`` -> ``q >= Q_MIN``: the convention at the boundary is
    "no authority unless q exceeds Q_MIN". Propeller 1 N linear, wash 1, u = 0, F = Q_MIN: the throttle is
    Q_MIN / 1 and its thrust Q_MIN * 1, both exact, so q = 0 + 1 * Q_MIN = Q_MIN exactly: rudder 0 and
    saturated (T != 0 not made); the mutant steers with rudder 0.1."""
    from usvctl.core.mixer import Q_MIN, PropellerRudder, ThrustCurve

    res = PropellerRudder(ThrustCurve(1.0, 1.0), 1.0, 1.0).to_commands(Q_MIN, 0.1 * Q_MIN, 0.0)
    assert res.commands == (Q_MIN, 0.0) and res.T == 0.0
    assert res.saturated is True


def test_c_integer_division_by_one():
    """ardupilot_motors._cdiv, ``(b > 0)`` -> ``(b > 1)``: a / 1 is a, with its sign (the mutant negates it).
    Also reached through pwm_to_control when RCn_MAX is one step above trim + dead zone: 100 (1531 - 1530) / 1."""
    from usvctl.core.ardupilot_motors import _cdiv, pwm_to_control

    assert _cdiv(5, 1) == 5 and _cdiv(-5, 1) == -5
    assert _cdiv(-7, 2) == -3 and _cdiv(7, -2) == -3 and _cdiv(-7, -2) == 3     # truncation toward zero
    assert pwm_to_control(1531, 1000, 1531, 1500, 30, 100) == 100


def test_pwm_from_angle_small_positive_values_go_above_trim():
    """ardupilot_motors.pwm_from_angle, ``scaled > 0`` -> ``scaled > 1``: with high = 1, scaled 0.5 is half way
    from trim to max: 1500 + int(0.5 * 500 / 1) = 1750 (the mutant takes the other side's scale, 1700)."""
    from usvctl.core.ardupilot_motors import pwm_from_angle

    assert pwm_from_angle(0.5, 1.0, 1100, 2000, 1500) == 1750
    assert pwm_from_angle(1.0, 1.0, 1100, 2000, 1500) == 2000
    assert pwm_from_angle(-0.5, 1.0, 1100, 2000, 1500) == 1300


def test_scaled_throttle_min_offset():
    """ardupilot_motors.scaled_throttle, MOT_THR_MIN: default 0 (-> 1.0), ``throttle_min > 0`` -> ``> 1``,
    ``throttle < 0`` -> ``< 1``: throttle = sign(t) min + t (100 - min) / 100. Defaults: unchanged (50 -> 50);
    min 0.5: 0.5 + 50 * 0.995 = 50.25; min 10, t = 0.5: 10 + 0.5 * 0.9 = 10.45 (positive side)."""
    from usvctl.core.ardupilot_motors import scaled_throttle

    assert scaled_throttle(50.0) == 50.0
    assert scaled_throttle(50.0, 0.5) == pytest.approx(50.25, abs=1e-12)
    assert scaled_throttle(0.5, 10.0) == pytest.approx(10.45, abs=1e-12)
    assert scaled_throttle(-0.5, 10.0) == pytest.approx(-10.45, abs=1e-12)


@pytest.mark.parametrize("expo", [1.0, 0.3, 0.5, -0.4, -1.0])
@pytest.mark.parametrize("throttle", [0.5, 10.0, 25.0, 75.0, -25.0, -0.5])
def test_scaled_throttle_expo_inverts_the_thrust_curve(expo, throttle):
    """ardupilot_motors.scaled_throttle, MOT_THST_EXPO e in [-1, 1] \\ {0}: the output o (in [-1, 1]) is the
    command whose thrust (1 - e) o + e o^2 (ArduPilot's curve, o >= 0, mirrored for o < 0) is |t| / 100:
    o = ((e - 1) + sqrt((1 - e)^2 + 4 e |t| / 100)) / (2 e) with the sign of t. Kills the mutants of the
    bounds (e = +-1 must use the curve), of the sign (t in (0, 1) is positive, t < 0 negative), of the
    max(., 0) under the root (-> 1: radicands below 1 for small e |t|), of "/ (2 e)" -> "* (2 e)" (e != 0.5).
    The residual is a few roundings of numbers <= 4: 1e-12."""
    from usvctl.core.ardupilot_motors import scaled_throttle

    o = scaled_throttle(throttle, 0.0, expo) / 100.0
    assert math.copysign(1.0, o) == math.copysign(1.0, throttle)
    a = abs(o)
    assert (1.0 - expo) * a + expo * a * a == pytest.approx(abs(throttle) / 100.0, abs=1e-12)


def test_scaled_throttle_expo_out_of_range_and_input_beyond_full_scale():
    """ardupilot_motors.scaled_throttle: |e| > 1 is ignored (``or`` -> ``and``, bounds 1 -> 2); an input beyond
    +-100 is clipped to full scale before the curve (bounds +-100 -> +-101): with e = 1, o = sqrt(1) = 1."""
    from usvctl.core.ardupilot_motors import scaled_throttle

    assert scaled_throttle(50.0, 0.0, 1.5) == 50.0
    assert scaled_throttle(50.0, 0.0, -1.5) == 50.0
    assert scaled_throttle(101.0, 0.0, 1.0) == 100.0
    assert scaled_throttle(-101.0, 0.0, 1.0) == -100.0


# ==== laws =====================================================================================================


P = VesselParams()
LAM = (0.4, 0.7)


def test_neutral_result_has_nan_outputs_and_rates():
    """laws._neutral, ``_NAN2`` -> ``None`` for outputs / error rates: a neutral result still carries two
    NaN outputs, errors and error rates (traces and statuses index them)."""
    res = laws.lpsi(Own(0.0, 0.0, math.nan, 1.0, 0.0, 0.0), Neighbour(5.0, 0.0, 0, 0, 0, 0),
                    Desired(3.0), Desired(0.5), P, 1.0, LAM)
    assert res.guard == "non_finite" and (res.F, res.T) == (0.0, 0.0)
    for pair in (res.outputs, res.errors, res.error_rates):
        assert len(pair) == 2 and all(math.isnan(x) for x in pair)


def test_track_point_with_a_current_measures_the_ground_velocity_error():
    """laws.track_point, ``point_kinematics(own, p, d, drift)`` -> drift dropped: with a current c the point's
    ground velocity is R(theta) [u, v + d r] + c, so the velocity error includes c. theta = 0: p' = (u + cx,
    v + d r + cy); exact sums of small binary fractions."""
    own = Own(0.0, 0.0, 0.0, 1.0, 0.25, 0.5)
    drift = Drift(cx=0.5, cy=-0.25)
    res = laws.track_point(own, P, 1.0, (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), LAM, drift)
    assert res.error_rates == (1.0 + 0.5, 0.25 + 1.0 * 0.5 - 0.25)


def test_track_point_goes_neutral_when_only_one_force_overflows():
    """laws.track_point, ``_finite(F, T)`` -> ``_finite(T)`` / ``_finite(F)``: at theta = 0 (c = 1, s = 0
    exactly) F = m11 ax and T = m33 / d ay separately, so a commanded 1e308 on one axis overflows one force
    only (200 * 1e308 = inf; 80 * 1e308 = inf) and the law must go neutral."""
    own = Own(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for acc in ((1e308, 0.0), (0.0, 1e308)):
        res = laws.track_point(own, P, 1.0, (1.0, 0.0), (0.0, 0.0), acc, LAM)
        assert res.guard == "non_finite" and (res.F, res.T) == (0.0, 0.0), acc


def test_ll_side_with_the_line_away_from_the_origin():
    """laws.ll_side, sign slips in (y2 - y1), (px - x1) and the comparison (>= 0, > 1): the cross product
    (x2 - x1)(py - y1) - (y2 - y1)(px - x1) of the line 1 -> 2 and p. Line (2, 3) -> (4, 5), direction
    (2, 2): p = (3, 4) gives 2 * 1 - 2 * 1 = 0 (on the line: "right", not left); p = (2.75, 4) gives
    2 * 1 - 2 * 0.75 = 0.5 ("left"); p = (4, 3) gives 2 * 0 - 2 * 2 = -4 ("right"); p = (0, 10): 14 - 4 = 10."""
    assert laws.ll_side(3.0, 4.0, 2.0, 3.0, 4.0, 5.0) == "right"
    assert laws.ll_side(2.75, 4.0, 2.0, 3.0, 4.0, 5.0) == "left"
    assert laws.ll_side(4.0, 3.0, 2.0, 3.0, 4.0, 5.0) == "right"
    assert laws.ll_side(0.0, 10.0, 2.0, 3.0, 4.0, 5.0) == "left"


def _desired_point(nb, want_l, want_psi):
    """The desired point D = q1 + L e^{i beta}, beta = theta1 + psi_d, and its two time derivatives, in complex
    arithmetic (independent of the law's component formulas):
    D' = q1' + (L' + i L beta') e^{i beta},  D'' = q1'' + (L'' - L beta'^2 + i (L beta'' + 2 L' beta')) e^{i beta}."""
    L, Ld, Ldd = want_l
    b = nb.theta + want_psi.value
    bd = nb.omega + want_psi.rate
    bdd = nb.alpha + want_psi.accel
    e = complex(math.cos(b), math.sin(b))
    D = complex(nb.x, nb.y) + L * e
    Dd = complex(nb.vx, nb.vy) + complex(Ld, L * bd) * e
    Ddd = complex(nb.ax, nb.ay) + complex(Ldd - L * bd * bd, L * bdd + 2.0 * Ld * bd) * e
    return (D.real, D.imag), (Dd.real, Dd.imag), (Ddd.real, Ddd.imag)


def test_lpsi_short_range_tracks_the_moving_desired_point():
    """laws._lpsi_short_range (the sign / operator / argument mutants of beta', beta'', vel, radial,
    tangential, acc, the finite check, the drift): at l < l_min, l-psi must give exactly what the tracking
    law gives for the desired point and its derivatives, with every term alive (neighbour turning and
    accelerating its turn, desired l and psi changing with rate and acceleration, a drift).

    Both sides are ~30 operations on numbers of size <= 20 (X below); the forces then scale by m11, m33 / d
    <= 200: a bound of 200 * 64 eps X ~ 6e-11 on the difference; the mutants change the acceleration by terms
    of order L beta'^2 ~ 1, i.e. forces by ~100."""
    nb = Neighbour(2.0, -3.0, 0.6, -0.4, 0.3, 0.2, 0.5, 0.8, 0.6)
    want_l, want_psi = Desired(3.0, 0.7, 0.4), Desired(0.9, -0.5, 0.3)
    drift = Drift(0.2, -0.1, 15.0, -8.0, 4.0)
    (Dx, Dy), vel, acc = _desired_point(nb, want_l, want_psi)
    d = 1.0
    # p within l_min of the neighbour's centre
    px, py, th = nb.x + 0.05, nb.y - 0.08, 0.9
    own = Own(px - d * math.cos(th), py - d * math.sin(th), th, 1.2, 0.1, 0.2)
    res = laws.lpsi(own, nb, want_l, want_psi, P, d, LAM, drift=drift)
    ref = laws.track_point(own, P, d, (Dx, Dy), vel, acc, LAM, drift)
    assert res.guard == "lpsi_short_range"
    assert res.F == pytest.approx(ref.F, abs=1e-9) and res.T == pytest.approx(ref.T, abs=1e-9)
    # what the law saw is l-psi's own outputs, errors and rates, not the tracking law's
    l, psi, l_dot, psi_dot, *_ = laws.lpsi_io(own, nb, P, d, drift)
    assert res.outputs == pytest.approx((l, psi), abs=1e-12)
    assert res.errors == pytest.approx((l - 3.0, wrap_pi(psi - 0.9)), abs=1e-12)
    assert res.error_rates == pytest.approx((l_dot - 0.7, psi_dot + 0.5), abs=1e-12)


@pytest.mark.parametrize("field", ["omega", "alpha"])
def test_lpsi_short_range_goes_neutral_on_a_non_finite_turn(field):
    """laws._lpsi_short_range, ``_finite(beta, beta_dot, beta_dd)`` with one argument dropped: an infinite
    neighbour yaw rate or yaw acceleration makes the desired point's derivatives non-finite: neutral."""
    vals = {"x": 0.0, "y": 0.0, "vx": 0.0, "vy": 0.0, "ax": 0.0, "ay": 0.0, "theta": 0.0, "omega": 0.0, "alpha": 0.0}
    vals[field] = math.inf
    nb = Neighbour(**vals)
    own = Own(-1.0 + 0.05, 0.0, 0.0, 1.0, 0.0, 0.0)      # p at (0.05, 0): within l_min
    res = laws.lpsi(own, nb, Desired(3.0), Desired(0.5), P, 1.0, LAM)
    assert res.guard == "non_finite" and (res.F, res.T) == (0.0, 0.0)


# ==== controller ===============================================================================================


FLEET = copy.deepcopy(failsafe_laws.BASE)    # the failsafe tests' fleet, with a second shape to command
FLEET["name"] = "kills"
FLEET["shapes"]["wide"] = {2: {"l": 6.0, "psi_deg": -90.0}, 3: {"l": [6.0, 6.0]}}


def test_measurement_of_a_hull_in_a_current():
    """controller.Measurement.of_state, sign and operator slips in R(theta) [u, v] + current: the ground
    velocity as a complex number (u + i v) e^{i theta} + (cx + i cy), an independent form; a few roundings."""
    th, u, v, cur = 0.7, 1.5, -0.4, (0.3, -0.2)
    m = Measurement.of_state([1.0, 2.0, th, u, v, 0.1], cur)
    g = complex(u, v) * complex(math.cos(th), math.sin(th)) + complex(*cur)
    assert (m.x, m.y, m.theta, m.r) == (1.0, 2.0, th, 0.1)
    assert m.vx == pytest.approx(g.real, abs=1e-14) and m.vy == pytest.approx(g.imag, abs=1e-14)


def test_hold_heading_says_why():
    """controller.Failsafe.hold, ``self.reason = f"..."`` -> ``None``: the status names the heading held."""
    fs = Failsafe((1,))
    assert fs.hold(Own(0.0, 0.0, math.radians(30.0), 1.0, 0.0, 0.0)) == math.radians(30.0)
    assert fs.reason == "no usable neighbour: holding heading 30 deg, slowing down"


def _controller(start):
    sc = scenario_from_dict(copy.deepcopy(FLEET))
    return sc, BoatController(sc.boat(3), sc.formation, start)


def test_formation_command_in_fleet_time_and_the_formation_document():
    """controller.BoatController.command / formation_doc (no test of the fast suite reached them: the daemon's
    tests are end to end): the command's ``at`` is fleet time, the schedule's is fleet time - start; every key
    of the command is read (shape, at, over, profile, epoch) and the document gives them back in fleet time."""
    sc, c = _controller(start=10.0)
    change = c.command({"shape": "wide", "at": 12.0, "over": 4.0, "profile": "values", "epoch": 7})
    assert change == ShapeChange(2.0, "wide", 4.0, "values")
    assert c.formation.schedule[-1] == change and c.epoch == 7
    assert c.formation_doc() == {"epoch": 7, "start": 10.0, "schedule": [
        {"at": 10.0, "shape": "start", "over": 0.0, "profile": sc.formation.schedule[0].profile},
        {"at": 12.0, "shape": "wide", "over": 4.0, "profile": "values"}]}


def test_formation_command_defaults_auto_over_slots_and_the_next_epoch():
    """controller.BoatController.command without over / profile / epoch: over "auto" from the leader's path
    (the root member, boat 1), profile "slots", epoch + 1."""
    _, c = _controller(start=10.0)
    ref_sc, _ = _controller(start=10.0)
    want_over = auto_over(ref_sc.formation, "start", "wide", ref_sc.formation.trajectories[1], 3.0)
    assert want_over > 0.0
    change = c.command({"shape": "wide", "at": 13.0})
    assert change == ShapeChange(3.0, "wide", want_over, "slots")
    assert c.epoch == 1
    c.command({"shape": "start", "at": 20.0, "over": 1.0})
    assert c.epoch == 2
    with pytest.raises(ValueError, match="unknown shape"):
        c.command({"shape": "nope", "at": 30.0})


RUDDER = {"frame": "rudder", "propeller": {"max_forward": 400.0, "max_reverse": 200.0}, "rudder_gain": 50.0,
          "wash_gain": 0.5}
CIRCLE = {"kind": "circle", "center": [0.0, 10.0], "radius": 10.0, "speed": 1.0, "phase_deg": -90.0}


def _fleet2(leader_law):
    """Leader on a circle (virtual or track), l-psi boat 2 with a propeller and rudder, l-l boat 3 whose two
    desired distances differ."""
    cfg = copy.deepcopy(FLEET)
    cfg["boats"][0] = {"id": 1, "law": leader_law, "trajectory": CIRCLE}
    cfg["boats"][1]["actuators"] = RUDDER
    cfg["shapes"]["start"][3] = {"l": [4.0, 5.0]}
    return scenario_from_dict(cfg)


def _own_of(m):
    return Own(m.x, m.y, m.theta, *body_velocity(m.theta, m.vx, m.vy), m.r)


def test_virtual_leader_step_publishes_its_path():
    """controller.virtual_vehicle (argument drops in its Neighbour, hypot of one component) and the virtual
    branch of BoatController.step (its constant fields): on a circle every published term is non-zero except
    the yaw acceleration; the output is exactly the path's state."""
    sc = _fleet2("virtual")
    traj = sc.boat(1).trajectory
    c = BoatController(sc.boat(1), sc.formation)
    t = 3.0
    out = c.step(t, None, {})
    q = traj.at(t)
    th, om, al = q.heading()
    want = Neighbour(q.x, q.y, q.vx, q.vy, q.ax, q.ay, th, om, al)
    assert out == ControlOutput(0.0, 0.0, 0.0, 0.0, None, False, None, None, NONE, "", want)
    assert abs(q.ax) > 0.01 and abs(q.ay) > 0.01 and abs(om) > 0.01 and abs(q.vx) > 0.1 and abs(q.vy) > 0.1
    state, nb = virtual_vehicle(traj, t)
    assert nb == want and state == (q.x, q.y, th, math.hypot(q.vx, q.vy), 0.0, om)


def test_track_leader_step_flies_the_tracking_law_from_schedule_time_zero():
    """controller.BoatController._law "track" branch (its arguments) and __init__'s default start 0.0: the
    leader's law is track_point on its path at t = now - start, exactly."""
    sc = _fleet2("track")
    b = sc.boat(1)
    c = BoatController(b, sc.formation)
    m = Measurement(0.5, -0.3, 0.1, 0.9, 0.2, 0.05)
    out = c.step(2.5, m, {})
    q = b.trajectory.at(2.5)
    ref = laws.track_point(_own_of(m), b.vessel, b.d, (q.x, q.y), (q.vx, q.vy), (q.ax, q.ay), b.lam)
    assert (out.F_law, out.T_law) == (ref.F, ref.T) and out.result == ref
    assert out.desired == (q.x, q.y) and out.mode == NONE


def test_rudder_boat_with_an_estimate_mixes_at_its_surge_speed_and_publishes_what_it_commands():
    """controller.BoatController.step / _law with an Estimate (drift) and a propeller-rudder mixer: the drift
    reaches the law, the ground velocity is R(theta) [u, v] + current, the rudder mixer gets the surge speed
    through the water, and the published accelerations are Eq. 1's for the forces made plus the drift's
    (world_accelerations with every argument). Same computations on both sides: exact equality."""
    sc = _fleet2("virtual")
    b = sc.boat(2)
    c = BoatController(b, sc.formation)
    assert c._rudder
    own = Own(1.0, -4.5, 0.3, 1.2, 0.15, 0.08)
    drift = Drift(0.2, -0.1, 12.0, -6.0, 3.0)
    nb = Neighbour(0.5, 0.1, 1.0, 0.05, 0.02, 0.01, 0.05, 0.1, 0.0)
    out = c.step(1.0, Estimate(own, drift), {1: (nb, "fresh")})
    want = sc.formation.desired(2, 1.0)
    ref = laws.lpsi(own, nb, want[0], want[1], b.vessel, b.d, b.lam, drift=drift)
    assert (out.F_law, out.T_law) == (ref.F, ref.T)
    mix = mixer_from_config(RUDDER).to_commands(ref.F, ref.T, own.u)
    assert (out.F, out.T, out.commands, out.saturated) == (mix.F, mix.T, mix.commands, mix.saturated)
    c_, s_ = math.cos(own.theta), math.sin(own.theta)
    vx, vy = own.u * c_ - own.v * s_ + drift.cx, own.u * s_ + own.v * c_ + drift.cy
    ax, ay, alpha = world_accelerations(b.vessel, own.theta, own.u, own.v, own.r, mix.F + drift.X, mix.T + drift.N,
                                        drift.Y)
    assert out.published == Neighbour(own.x, own.y, vx, vy, ax, ay, own.theta, own.r, alpha)
    assert out.drift == drift


def test_ll_boat_flies_both_desired_distances_and_falls_back_with_the_drift():
    """controller.BoatController._law: the l-l law gets want[0] and want[1] (4 and 5 m here, so a swap or a
    copy shows), and the fallback l-psi gets the drift; a fallback on the very first tick (neighbour 2 lost
    from the start) works from a fresh Failsafe (its ``fallback`` starts as None)."""
    sc = _fleet2("virtual")
    b = sc.boat(3)
    own = Own(-3.0, -2.0, 0.1, 1.0, 0.05, 0.02)
    drift = Drift(0.1, 0.2, 5.0, -3.0, 2.0)
    nb1 = Neighbour(0.5, 0.1, 1.0, 0.05, 0.02, 0.01, 0.05, 0.1, 0.0)
    nb2 = Neighbour(0.0, -4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    c = BoatController(b, sc.formation)
    out = c.step(1.0, Estimate(own, drift), {1: (nb1, "fresh"), 2: (nb2, "fresh")})
    want = sc.formation.desired(3, 1.0)
    assert (want[0].value, want[1].value) == (4.0, 5.0) and out.desired == (4.0, 5.0)
    ref = laws.ll(own, nb1, nb2, want[0], want[1], b.vessel, b.d, b.lam, drift=drift)
    assert (out.F_law, out.T_law) == (ref.F, ref.T)

    c = BoatController(b, sc.formation)
    out = c.step(1.0, Estimate(own, drift), {1: (nb1, "fresh"), 2: (None, "lost")})
    fb = c.failsafe.fallback
    assert out.mode == "fallback_lpsi" and fb.to == 1
    ref = laws.lpsi(own, nb1, Desired(fb.l), Desired(fb.psi), b.vessel, b.d, b.lam, drift=drift)
    assert (out.F_law, out.T_law) == (ref.F, ref.T)


def test_hold_heading_stops_only_below_the_stopped_speed():
    """controller.BoatController._law, ``abs(own.u) < STOPPED_SPEED`` -> ``<=`` and the "stopped" result's
    fields: at u = STOPPED_SPEED exactly (theta = 0: u = vx exactly) the boat still holds its heading; below,
    the law result is exactly F = T = 0, outputs (theta, u), errors and rates 0, desired (theta_hold, 0)."""
    sc = _fleet2("virtual")
    c = BoatController(sc.boat(2), sc.formation)
    out = c.step(1.0, Measurement(0.0, -4.0, 0.0, STOPPED_SPEED, 0.0, 0.0), {})
    assert out.mode == "hold_heading" and out.result.guard == "hold_heading"
    out = c.step(1.5, Measurement(0.0, -4.0, 0.0, 0.5 * STOPPED_SPEED, 0.0, 0.0), {})
    assert out.result == LawResult(0.0, 0.0, (0.0, 0.5 * STOPPED_SPEED), (0.0, 0.0), (0.0, 0.0), "stopped")
    assert out.desired == (0.0, 0.0)
    out = c.step(2.0, Measurement(0.0, -4.0, 0.0, 0.5 * STOPPED_SPEED, 0.0, 0.0), {})
    assert out.desired == (0.0, 0.0)      # theta_hold frozen at the first tick's 0.0


def test_a_diverged_boat_goes_neutral_says_so_and_reports_what_it_has():
    """controller.BoatController.step with a non-finite measurement: mode neutral with its reason, and the
    diverged-boat output still carries the mixer's T and commands and the desired values (None in the
    mutants); the published state is all NaN."""
    sc = _fleet2("virtual")
    c = BoatController(sc.boat(3), sc.formation)
    nb1 = Neighbour(0.5, 0.1, 1.0, 0.05, 0.02, 0.01, 0.05, 0.1, 0.0)
    nb2 = Neighbour(0.0, -4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = c.step(1.0, Measurement(-3.0, -2.0, 0.1, math.nan, 0.0, 0.0), {1: (nb1, "fresh"), 2: (nb2, "fresh")})
    assert out.mode == NEUTRAL and out.reason == "law output not finite: neutral thrust"
    assert (out.F, out.T, out.commands, out.saturated) == (0.0, 0.0, (0.0, 0.0), False)   # neutral: nothing to clip
    assert out.desired == (4.0, 5.0)
    assert all(math.isnan(v) for v in out.published)


def test_lpsi_goes_neutral_when_only_the_surge_force_overflows():
    """laws.lpsi, ``_finite(F, T)`` -> ``_finite(T)``: p straight ahead of the neighbour along the heading
    (gamma = 0: cos 1, sin 0 exactly) decouples F = m11 w1 from T = m33 / d w2, so a desired distance
    acceleration of 1e308 overflows F alone (200 * 1e308 = inf); the law must go neutral."""
    own = Own(4.0, 0.0, 0.0, 1.0, 0.0, 0.0)               # p = (5, 0), neighbour at the origin
    nb = Neighbour(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    res = laws.lpsi(own, nb, Desired(5.0, 0.0, 1e308), Desired(0.0), P, 1.0, LAM)
    assert res.guard == "non_finite" and (res.F, res.T) == (0.0, 0.0)


def test_skid_mix_default_steering_throttle_mix_is_one_half():
    """ardupilot_motors.skid_mix, default ``str_thr_mix = 0.5`` -> ``1.5`` (clipped to 1: full steering
    priority): at MOT_STR_THR_MIX 0.5 both outputs scale by 1 / saturation. steering 2250 (s = 0.5), throttle
    100: saturation 1.5, s = 1/3, t = 1 - 1/3: left = 1, right = 1/3 (the mutant: s = 0.5, right = 0)."""
    from usvctl.core.ardupilot_motors import skid_mix

    left, right = skid_mix(2250.0, 100.0)
    assert left == pytest.approx(1.0, abs=1e-12) and right == pytest.approx(1.0 / 3.0, abs=1e-12)


def test_a_boat_whose_velocity_sum_overflows_counts_as_diverged():
    """controller.BoatController.step, ``isfinite(th + vx + vy + r)`` -> ``th + vx - vy + r``: the check is on
    the sum, so velocities of 1e308 East and North (sum inf, difference 0) are a diverged boat: NaN published."""
    sc = _fleet2("virtual")
    c = BoatController(sc.boat(3), sc.formation)
    out = c.step(1.0, Measurement(-3.0, -2.0, 0.1, 1e308, 1e308, 0.0), {})
    assert all(math.isnan(v) for v in out.published)


def test_mixer_config_errors_name_the_field():
    """mixer: _keys / mixer_from_config / ThrustCurve messages ("XXXX" prefixes, rstrip(None), the kind's name):
    each error names the config field as the user wrote it."""
    from usvctl.core.mixer import ThrustCurve, mixer_from_config

    thr = {"max_forward": 400.0, "max_reverse": 200.0}
    with pytest.raises(ValueError, match=r"^separation is required$"):
        mixer_from_config({"frame": "skid", "thruster": thr})
    with pytest.raises(ValueError, match=r"^colour: unknown key"):
        mixer_from_config({"frame": "skid", "separation": 1.0, "thruster": thr, "colour": "red"})
    with pytest.raises(ValueError, match=r"^thruster must be a mapping, got 3$"):
        mixer_from_config({"frame": "skid", "separation": 1.0, "thruster": 3})
    with pytest.raises(ValueError, match=r"^kind must be one of linear, quadratic, got 'cubic'$"):
        ThrustCurve(1.0, 1.0, "cubic")


def test_rudder_mixer_from_config_has_no_wash_by_default():
    """mixer.mixer_from_config, ``spec.get("wash_gain", 0.0)`` -> ``1.0`` / no default: an unnamed wash gain is 0."""
    from usvctl.core.mixer import mixer_from_config

    m = mixer_from_config({"frame": "rudder", "propeller": {"max_forward": 400.0, "max_reverse": 200.0},
                           "rudder_gain": 50.0})
    assert m.wash_gain == 0.0 and m.priority == "force"


# ==== model ====================================================================================================


def test_fleet_params_are_float_arrays_and_refuse_an_empty_fleet():
    """model.FleetParams: ``dtype=float`` dropped (integer parameters would give int64 arrays), the message."""
    fp = model.FleetParams([VesselParams(200, 250, 80, 70, 100, 50)])
    assert fp.m11.dtype == np.float64 and fp.d33.dtype == np.float64
    with pytest.raises(ValueError, match=r"^a fleet needs at least one vessel$"):
        model.FleetParams([])


def test_body_and_world_accelerations_with_a_sway_force():
    """model.body_accelerations default ``Y = 0.0`` -> ``1.0``, world_accelerations dropping Y: Eq. 1 with a
    sway force Y: v' = (Y - m11 u r - d22 v) / m22; the world acceleration R(theta) [u' - v r, v' + u r]
    (complex form, independent). A few roundings of numbers below 10: 1e-12."""
    p = VesselParams()
    u, v, r, F, T, Y = 1.2, -0.3, 0.25, 150.0, -20.0, 40.0
    assert model.body_accelerations(p, u, v, r, F, T) == model.body_accelerations(p, u, v, r, F, T, 0.0)
    du, dv, dr = model.body_accelerations(p, u, v, r, F, T, Y)
    assert dv == pytest.approx((Y - p.m11 * u * r - p.d22 * v) / p.m22, abs=1e-12)
    th = 0.7
    a = complex(du - v * r, dv + u * r) * complex(math.cos(th), math.sin(th))
    assert model.world_accelerations(p, th, u, v, r, F, T, Y) == pytest.approx((a.real, a.imag, dr), abs=1e-12)


def test_fleet_derivatives_with_wind_sway_and_current_match_eq_1():
    """model.derivatives / rk4_step (wind turned into the body frame, sway force, current; ``w * c`` -> ``w / c``,
    ``a_v * u`` -> ``a_v / u``, 1 / m22 -> 2 / m22, sway dropped in rk4_step): for one boat at heading 0.7 the
    vectorised right-hand side is the scalar Eq. 1 with body force (F + w . e(theta), w . n(theta) + sway) plus
    the kinematics R(theta) [u, v] + current; and rk4_step is rk4 of it. Numbers below 10, a few roundings."""
    p = VesselParams()
    fp = model.FleetParams([p])
    th, u, v, r = 0.7, 1.3, -0.2, 0.15
    state = np.array([[1.0, 2.0, th, u, v, r]])
    F, T = np.array([120.0]), np.array([-15.0])
    wind, sway, cur = np.array([30.0, -45.0]), np.array([25.0]), np.array([0.3, -0.1])
    c, s = math.cos(th), math.sin(th)
    X, Yw = wind[0] * c + wind[1] * s, -wind[0] * s + wind[1] * c
    du, dv, dr = model.body_accelerations(p, u, v, r, F[0] + X, T[0], Yw + sway[0])
    got = model.derivatives(state, F, T, fp, cur, wind, sway)[0]
    want = [u * c - v * s + cur[0], u * s + v * c + cur[1], r, du, dv, dr]
    assert got == pytest.approx(want, abs=1e-12)
    dt = 0.05
    step = model.rk4_step(state, F, T, fp, dt, cur, wind, sway)
    ref = model.rk4(lambda _t, x: model.derivatives(x, F, T, fp, cur, wind, sway), 0.0, state, dt)
    assert np.array_equal(step, ref)
    assert not np.array_equal(step, model.rk4_step(state, F, T, fp, dt, cur, wind, None))


def test_vessel_params_error_names_the_parameter():
    """model.VesselParams.__post_init__, the message -> None."""
    with pytest.raises(ValueError, match=r"^vessel parameter d22 must be a finite number > 0, got -1.0$"):
        VesselParams(d22=-1.0)


# ==== laws: drift terms, l = 0, l-l outputs =====================================================================

def test_point_kinematics_adds_the_drift_force_and_the_current():
    """laws.point_kinematics (``b_left += Y/m22 + d N/m33`` -> ``=`` / ``Y * m22``, ``+ drift.cy`` -> ``-``):
    at theta = 0 (c = 1, s = 0 exactly) the world terms are the body ones: p' = (u + cx, v + d r + cy) and
    b = (b_fwd + X/m11, b_left + Y/m22 + d N/m33) with Eq. A's b_fwd, b_left. Small numbers, a few roundings."""
    p, d = VesselParams(), 0.8
    u, v, r = 1.1, 0.2, 0.3
    drift = Drift(0.25, -0.5, 20.0, -10.0, 6.0)
    k = laws.point_kinematics(Own(1.0, 2.0, 0.0, u, v, r), p, d, drift)
    md = p.m22 - p.m11
    b_fwd = (md * v * r - p.d11 * u) / p.m11 - d * r * r + drift.X / p.m11
    b_left = (md * u * r - p.d22 * v) / p.m22 - d * (md * u * v + p.d33 * r) / p.m33 + drift.Y / p.m22 \
        + d * drift.N / p.m33
    assert (k.px, k.py) == (1.0 + d, 2.0)
    assert (k.pvx, k.pvy) == pytest.approx((u + 0.25, v + d * r - 0.5), abs=1e-15)
    assert (k.bx, k.by) == pytest.approx((b_fwd, b_left), abs=1e-13)


def test_lpsi_at_zero_range_reports_a_zero_view_angle_rate():
    """laws._relative at l = 0, ``alpha_dot = 0.0`` -> ``1.0``: with p exactly on the neighbour's centre the
    direction is taken as East and its rate as 0, so the view-angle error rate reported is
    0 - omega1 - psi_d' exactly."""
    own = Own(-1.0, 0.0, 0.0, 1.0, 0.0, 0.0)                   # p = (0, 0)
    nb = Neighbour(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.25, 0.0)
    res = laws.lpsi(own, nb, Desired(3.0), Desired(0.5, 0.125), P, 1.0, LAM)
    assert res.guard == "lpsi_short_range"
    assert res.outputs[0] == 0.0 and res.error_rates[1] == -0.25 - 0.125


def test_ll_result_carries_its_rates_and_the_drift():
    """laws.ll: the drift reaches ll_io (``ll_io(..., drift)`` -> drift dropped: the current changes l1', l2'),
    and the result carries (l1' - l1_d', l2' - l2_d') (-> None)."""
    own = Own(-1.0, 0.0, 0.3, 1.0, 0.1, 0.05)
    nb1, nb2 = Neighbour(-4.0, 1.0, 1.0, 0, 0, 0), Neighbour(1.0, -4.0, 1.0, 0, 0, 0)
    drift = Drift(0.5, 0.75)
    w1, w2 = Desired(4.0, 0.1), Desired(4.5, -0.2)
    res = laws.ll(own, nb1, nb2, w1, w2, P, 1.0, LAM, drift=drift)
    l1, l2, l1d, l2d, *_ = laws.ll_io(own, nb1, nb2, P, 1.0, drift)
    assert res.outputs == (l1, l2) and res.error_rates == (l1d - 0.1, l2d + 0.2)
    assert res.error_rates != laws.ll(own, nb1, nb2, w1, w2, P, 1.0, LAM).error_rates


def test_ll_goes_neutral_when_only_the_surge_force_overflows():
    """laws.ll, ``_finite(F, T)`` -> ``_finite(T)``: p = (0, 0) heading East, neighbour 1 straight behind
    (gamma1 = 0) and neighbour 2 straight to the right (gamma2 = pi/2): S = 1 and F = m11 w1 s2, T = m33 / d
    w2 c1 decouple (the cross terms are exact zeros), so a desired l13'' of 1e308 overflows F alone."""
    own = Own(-1.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    nb1, nb2 = Neighbour(-4.0, 0.0, 0, 0, 0, 0), Neighbour(0.0, -4.0, 0, 0, 0, 0)
    res = laws.ll(own, nb1, nb2, Desired(4.0, 0.0, 1e308), Desired(4.0), P, 1.0, LAM)
    assert res.guard == "non_finite" and (res.F, res.T) == (0.0, 0.0)


def test_hold_heading_cancels_the_drift_moment_and_reports_its_fields():
    """laws.hold_heading (``- drift.N`` -> ``+``; the result's outputs -> None, error rates (r, 0) -> (r, 1)):
    T = m33 (-2 lam r - lam^2 e) + (m22 - m11) u v + d33 r - N, the same expression evaluated here; the
    result is exactly (F = 0, T, outputs (theta, u), errors (e, u), rates (r, 0), "hold_heading")."""
    p, lam = VesselParams(), 0.5
    own = Own(0.0, 0.0, 0.75, 1.25, 0.25, 0.125)
    drift = Drift(N=12.0)
    e = wrap_pi(0.75 - 0.5)
    T = p.m33 * (-2.0 * lam * own.r - lam * lam * e) + (p.m22 - p.m11) * own.u * own.v + p.d33 * own.r - 12.0
    res = laws.hold_heading(own, p, 0.5, lam, drift)
    assert res == laws.LawResult(0.0, T, (0.75, 1.25), (e, 1.25), (0.125, 0.0), "hold_heading")


def test_decode_error_messages_name_the_payload_fault():
    """state_codec.decode messages ("XXempty payloadXX", ``data[0]`` -> ``data[1]``): the reason and the version
    byte the payload really has."""
    from usvctl.core.state_codec import MalformedPayload, UnsupportedVersion, decode

    with pytest.raises(MalformedPayload, match=r"^empty payload$"):
        decode(b"", 0)
    with pytest.raises(UnsupportedVersion, match=r"^schema version 7, expected 1$"):
        decode(bytes([7, 0]) + bytes(53), 0)


# ---- survivors of the run with core.formation and core.ardupilot_rc (benchmarks/mutation_score.py) ---------------
from usvctl.core import state_codec  # noqa: E402
from usvctl.core.ardupilot_rc import AutopilotSettings  # noqa: E402
from usvctl.core.trajectory import HalfSine  # noqa: E402


def _state(**changes) -> state_codec.NeighbourState:
    base = dict(boat=3, epoch=1, seq=7, stamp=10.0, x=1.0, y=2.0, theta=0.3, vx=1.0, vy=0.1, omega=0.05)
    return state_codec.NeighbourState(**{**base, **changes})


@pytest.mark.parametrize("field, top, message", [
    ("boat", 0xFF, "boat id 256 out of range 0..255"),
    ("epoch", 0xFFFF, "formation epoch 65536 out of range 0..65535"),
    ("seq", 0xFFFFFFFF, "seq 4294967296 out of range 0..2^32-1"),
])
def test_encode_takes_each_integer_field_up_to_its_top_and_names_the_one_beyond(field, top, message):
    assert len(state_codec.encode(_state(**{field: top}), 1)) == 55
    with pytest.raises(ValueError) as err:
        state_codec.encode(_state(**{field: top + 1}), 1)
    assert str(err.value) == message


def test_encode_takes_the_fleet_tag_up_to_65535_and_names_it_beyond():
    assert len(state_codec.encode(_state(), 0xFFFF)) == 55
    with pytest.raises(ValueError, match="^fleet tag 65536 out of range 0..65535$"):
        state_codec.encode(_state(), 0x10000)


def test_encode_says_a_value_beyond_f32_does_not_fit():
    with pytest.raises(ValueError, match="^state does not fit the schema: "):
        state_codec.encode(_state(x=1e39), 1)          # finite, but beyond f32's 3.4e38


def test_lpsi_io_takes_the_current_into_the_point_s_velocity():
    """p' = R(theta) [u, v + d r] + c: a current c along the line from the neighbour to p adds |c| to l'."""
    own = Own(0.0, 5.0, 0.0, 1.0, 0.0, 0.0)                  # p ahead of the boat; neighbour at the origin
    nb = Neighbour(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    p = VesselParams()
    still = laws.lpsi_io(own, nb, p, 1.0)
    north = laws.lpsi_io(own, nb, p, 1.0, Drift(0.0, 0.4, 0.0, 0.0, 0.0))
    l, psi = still[0], still[1]
    e = (math.cos(psi), math.sin(psi))       # psi of the neighbour's heading 0: the direction from it to p
    assert north[2] - still[2] == pytest.approx(0.4 * e[1], abs=1e-12)
    assert abs(e[1]) > 0.9 and l > 5.0


def test_a_virtual_vehicle_publishes_its_heading_acceleration():
    """On a half-sine the heading turns and its rate changes: alpha = theta'' must reach the followers (Eq. 2)."""
    path = HalfSine((0.0, 0.0), 0.0, 3.0, 40.0, 1.0)
    for t in (5.0, 12.0, 30.0):
        _, nb = virtual_vehicle(path, t)
        th, om, al = path.at(t).heading()
        assert nb.alpha == al and nb.omega == om and nb.theta == th
        assert abs(al) > 1e-4


def test_problems_name_an_unknown_frame_class_and_an_other_servo_function():
    s = AutopilotSettings.from_params({"FRAME_CLASS": 7, "SERVO1_FUNCTION": 99}, "skid")
    got = s.problems("skid", 50.0)
    assert got[0] == "FRAME_CLASS is 7 (unknown), the daemon drives a Boat (2)"
    assert got[1] == "SERVO1_FUNCTION is 99 (other), a skid boat needs 73 (ThrottleLeft)"


def test_a_slew_rate_below_one_percent_a_second_is_refused_and_a_zero_dead_zone_is_fine():
    """0 is "no limit"; 0.5 %/s is a (very slow) limit; RCn_DZ 0 is a valid calibration (no dead zone)."""
    assert [p.split(" is ")[0] for p in AutopilotSettings.from_params({"MOT_SLEWRATE": 0.5}, "skid")
            .problems("skid", 50.0)] == ["MOT_SLEWRATE"]
    assert AutopilotSettings.from_params({"MOT_SLEWRATE": 0.0, "RC1_DZ": 0, "RC3_DZ": 0}, "skid"
                                         ).problems("skid", 50.0) == []


def test_all_well_clears_a_neutral_failsafe_that_holds_no_fallback_and_no_heading():
    """NEUTRAL (a non-finite law output) sets neither a fallback nor a heading to hold: all_well must still
    clear it when the neighbours are usable again."""
    fs = Failsafe((1, 2))
    fs.mode, fs.reason = NEUTRAL, "law output not finite: neutral thrust"
    fs.all_well()
    assert (fs.mode, fs.reason, fs.fallback, fs.theta_hold) == (NONE, "", None, None)


def test_lpsi_between_l_min_and_one_metre_flies_the_regular_law_with_its_outputs():
    """At l = 0.5 m (above L_MIN = 0.2 m, below 1 m) psi is defined: the regular law, finite forces, and the
    outputs it reports are lpsi_io's (l, psi)."""
    own = Own(0.5 - 1.0, 0.0, 0.0, 1.0, 0.0, 0.0)          # d = 1: p at (0.5, 0), 0.5 m ahead of the neighbour
    nb = Neighbour(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    p = VesselParams()
    l, psi = laws.lpsi_io(own, nb, p, 1.0)[:2]
    res = laws.lpsi(own, nb, Desired(0.6), Desired(0.1), p, 1.0, (0.5, 0.5))
    assert l == pytest.approx(0.5) and res.guard is None
    assert math.isfinite(res.F) and math.isfinite(res.T) and (res.F, res.T) != (0.0, 0.0)
    assert res.outputs == (l, psi)


def test_lpsi_at_exactly_l_min_flies_the_regular_law():
    """The guard is for l < l_min: at l = l_min exactly (0.25 m: -0.75 + 1.0 is exact in binary) the regular law."""
    own = Own(-0.75, 0.0, 0.0, 1.0, 0.0, 0.0)
    nb = Neighbour(0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    p = VesselParams()
    assert laws.lpsi_io(own, nb, p, 1.0)[0] == 0.25
    assert laws.lpsi(own, nb, Desired(0.6), Desired(0.1), p, 1.0, (0.5, 0.5), l_min=0.25).guard is None
    assert laws.lpsi(own, nb, Desired(0.6), Desired(0.1), p, 1.0, (0.5, 0.5), l_min=0.2501).guard == "lpsi_short_range"


def test_a_reset_shaper_shapes_as_a_new_one():
    """reset() (neutral, a new session) forgets the carried rounding residual: the next overrides are a new
    shaper's, not those of one still carrying the residual of the commands before."""
    from usvctl.core.ardupilot_rc import OutputShaper
    used, new = OutputShaper("skid"), OutputShaper("skid")
    for k in range(7):
        used.override(0.3 + 0.011 * k, -0.2 + 0.007 * k)
    assert used.residual != (0.0, 0.0)          # the rounding left something to carry
    used.reset()
    commands = [(0.123, -0.456), (0.5, 0.25), (-0.333, 0.777)]
    assert [used.override(*c) for c in commands] == [new.override(*c) for c in commands]


def test_unscaled_throttle_defaults_to_the_identity():
    """MOT_THR_MIN 0 and no thrust curve by default: the inverse of an identity."""
    from usvctl.core.ardupilot_rc import unscaled_throttle
    assert unscaled_throttle(50.0) == 50.0 and unscaled_throttle(-12.5) == -12.5


def test_skid_outputs_takes_a_thrust_asymmetry_over_the_settings():
    """thrust_asymmetry replaces the settings' MOT_THST_ASYM (1 by default): a pure turn (ch1 1800) is mixed
    symmetrically with 1, and with 2 the reverse side is the one that saturates (AP_MotorsUGV's skid mix)."""
    from usvctl.core.ardupilot_rc import skid_outputs
    assert skid_outputs(1800, 1500, thrust_asymmetry=1.0) == skid_outputs(1800, 1500) == (0.574, -0.574)
    left, right = skid_outputs(1800, 1500, thrust_asymmetry=2.0)
    assert right == -1.0 and 0.0 < left < 0.574


def test_rc_control_error_uses_the_narrower_side_of_the_dead_zone():
    """span = min(max - (trim + dz), (trim - dz) - min): 1000-2000, trim 1600, dz 30: min(370, 570) = 370 us."""
    from usvctl.core.ardupilot_rc import RcChannel
    assert RcChannel(1000, 2000, 1600, 30).control_error(100) == pytest.approx(1.0 + 0.5 * 100 / 370, rel=1e-12)


def test_on_a_fine_calibration_the_time_an_override_was_in_force_changes_nothing():
    """ArduPilot's defaults round finely (OutputShaper.fine): the shaper's mean is exact per tick, so ``held`` (the
    daemon's periods the previous override was in force) is ignored; a shaper that used it would shape otherwise."""
    from usvctl.core.ardupilot_rc import OutputShaper
    timed, plain = OutputShaper("skid"), OutputShaper("skid")
    assert timed.fine
    commands, held = [(0.123, -0.456), (0.5, 0.25), (-0.333, 0.777)], [1.0, 1.4, 0.7]
    assert [timed.override(*c, h) for c, h in zip(commands, held)] == [plain.override(*c) for c in commands]


def test_a_servo_range_of_one_microsecond_on_a_side_misses_by_a_whole_command():
    """command_error = 1 us over the shorter side: 1000-1501 with trim 1500 has 1 us above the trim: 1.0."""
    from usvctl.core.ardupilot_rc import ServoChannel
    assert ServoChannel(1000, 1501, 1500).command_error() == 1.0


def test_rounding_bound_adds_the_jump_of_a_one_percent_throttle_minimum():
    """MOT_THR_MIN 1 (no thrust curve): the RC part shrinks by 99/100 (curve_step) and the jump 2 y0 = 2 x 0.01
    is added; the servo's 1 us in 500 stays: bound(1) = 0.99 (bound(0) - 0.002) + 0.02 + 0.002."""
    s0 = AutopilotSettings.default("skid")
    s1 = AutopilotSettings.from_params({"MOT_THR_MIN": 1}, "skid")
    assert s1.rounding_bound("skid") == pytest.approx(0.99 * (s0.rounding_bound("skid") - 0.002) + 0.022, rel=1e-12)


def test_rounding_bound_of_a_rudder_boat_adds_the_jump_of_a_one_percent_throttle_minimum():
    """MOT_THR_MIN 1 on a rudder boat: the throttle's part is 0.99 dt (curve_step) + the jump 2 x 0.01 + the servo's
    1 / 500, the larger of the two (the steering's stays ds + 1 / 500)."""
    dt = (1 + 0.5 * 100 / 470) / 100
    s1 = AutopilotSettings.from_params({"MOT_THR_MIN": 1}, "rudder")
    assert s1.rounding_bound("rudder") == pytest.approx(0.99 * dt + 0.02 + 0.002, rel=1e-12)


def test_rounding_bound_of_a_rudder_boat_on_the_defaults():
    """max(throttle: dt + servo3, steering: ds + servo1) with dt = (1 + 0.5 x 100 / 470) / 100 (control_error on
    the 470 us beyond the dead zone), ds = (1 + 0.5 x 4500 / 470) / 4500 and 1 / 500 for a servo: the throttle's."""
    dt, ds = (1 + 0.5 * 100 / 470) / 100, (1 + 0.5 * 4500 / 470) / 4500
    assert AutopilotSettings.default("rudder").rounding_bound("rudder") == pytest.approx(max(dt, ds) + 0.002,
                                                                                         rel=1e-12)


def test_the_steepest_slope_of_the_default_linear_thruster_is_one():
    """_steepest: 1 for a linear curve (2 for k n|n|) times max(1, reverse / forward) = max(1, 200 / 400)."""
    from usvctl.core.ardupilot_rc import _steepest
    from usvctl.core.mixer import DEFAULT_ACTUATORS
    assert _steepest(mixer_from_config(DEFAULT_ACTUATORS).thruster) == 1.0


def test_an_override_held_exactly_one_period_shapes_as_an_untimed_one():
    """On a coarse calibration (MOT_THR_MIN 5, MOT_THST_EXPO 0.4) the shaper weighs the previous override by the
    periods it was in force; one period is the untimed case."""
    from usvctl.core.ardupilot_rc import OutputShaper
    from usvctl.core.mixer import DEFAULT_ACTUATORS
    coarse = AutopilotSettings.from_params({"MOT_THR_MIN": 5, "MOT_THST_EXPO": 0.4, "MOT_SLEWRATE": 0}, "skid")
    thruster = mixer_from_config(DEFAULT_ACTUATORS).thruster
    timed, plain = OutputShaper("skid", coarse, (thruster, thruster)), OutputShaper("skid", coarse, (thruster, thruster))
    assert not timed.fine
    commands = [(0.123, -0.456), (0.5, 0.25), (-0.333, 0.777), (0.2, 0.2)]
    assert [timed.override(*c, 1.0) for c in commands] == [plain.override(*c) for c in commands]


def test_track_leader_with_an_estimate_gives_the_drift_to_the_tracking_law():
    """The "track" branch passes the estimate's drift (current and force) to track_point: the same exact law
    with that drift, which differs from the law without it."""
    sc = _fleet2("track")
    b = sc.boat(1)
    c = BoatController(b, sc.formation)
    own = Own(0.5, -0.3, 0.1, 0.9, 0.2, 0.05)
    drift = Drift(0.3, -0.2, 15.0, -8.0, 2.0)
    out = c.step(2.5, Estimate(own, drift), {})
    q = b.trajectory.at(2.5)
    ref = laws.track_point(own, b.vessel, b.d, (q.x, q.y), (q.vx, q.vy), (q.ax, q.ay), b.lam, drift)
    plain = laws.track_point(own, b.vessel, b.d, (q.x, q.y), (q.vx, q.vy), (q.ax, q.ay), b.lam)
    assert (out.F_law, out.T_law) == (ref.F, ref.T) and (ref.F, ref.T) != (plain.F, plain.T)


# ---- survivors of the full ardupilot_rc and mixer runs (after deaf96d) -------------------------------------------

@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_fine_shaper_sends_full_reverse_as_full_reverse_whatever_residual_it_carries(sign):
    """OutputShaper._override, ``max(-1.0, ...)`` -> ``max(-2.0, ...)`` on either thruster's target (and, sign -1,
    the mirror image: ``min(1.0, ...)`` -> ``min(2.0, ...)`` at full forward), and ``self.output = got`` dropped:
    the target (command + carried residual) is clipped to the ESCs' range [-1, 1] before the chain is inverted.

    On ArduPilot's defaults (fine) the override for (-0.995, 0.5) gives the ESCs (-0.986, 0.506): both carried
    residuals are negative (-0.009, -0.006). Full reverse on both then asks for targets below -1. Clipped, they are
    (-1, -1): throttle -100 and no steering, ch1 at RC1_TRIM and ch3 at RC3_MIN, both ESCs at SERVO_MIN, i.e. -1.0
    exactly, and nothing is left to carry. Unclipped, the excess below -1 on one side is a difference of the two
    targets, i.e. steering (about -0.009 x 4500 / 2 = -20 on RC1), which skid_mix takes from the *other* thruster
    once the throttle is at -100: it gets -0.99 (left side too low) or -0.996 (right side) instead of full reverse.
    The chain and the defaults are symmetric about trim: (0.995, -0.5) then (1, 1) is the same at full forward."""
    from usvctl.core.ardupilot_rc import OutputShaper
    shaper = OutputShaper("skid")
    assert shaper.fine
    shaper.override(-0.995 * sign, 0.5 * sign)
    assert shaper.residual[0] * sign < 0.0 and shaper.residual[1] * sign < 0.0
    assert shaper.override(-sign, -sign) == (1500, 1000 if sign > 0 else 2000)
    assert shaper.output == (-sign, -sign) and shaper.residual == (0.0, 0.0)


# the issue's coarse calibration (tests/links/test_autopilot_settings.py, CAL): MOT_THR_MIN 5, MOT_THST_EXPO 0.4
_COARSE = {"RC1_TRIM": 1530, "RC1_DZ": 50, "RC3_MIN": 1100, "RC3_TRIM": 1480, "MOT_THST_ASYM": 1.6,
           "MOT_THST_EXPO": 0.4, "MOT_THR_MIN": 5}


def _timed_shaping_reference(settings, curve, steepest, commands, helds):
    """OutputShaper's coarse rule as its docstring states it, on the module's chain (skid_override / skid_outputs):
    u = thrust / max_forward; after an override in force ``held`` periods (h in [0, 2]; None or 1: untimed) the
    residual is r = clamp(miss h + carried (1 - h), B), B = 2 limit x the curve's steepest slope of u; the target
    u = clip(wanted u + r, u(-1), u(1)) is sent as the curve's command; miss = target u - u of what the ESC got, and
    the untimed residual is clamp(miss, B). Returns the overrides and the largest |miss h + carried (1 - h)| / B."""
    from usvctl.core.ardupilot_rc import skid_outputs, skid_override
    limit = max(0.02, settings.rounding_bound("skid"))
    bound = 2.0 * limit * steepest

    def u(c):
        return curve.thrust(c) / curve.max_forward

    def clamp(x):
        return max(-bound, min(bound, x))

    r, miss, carried, out, excess = (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), [], 0.0
    for (c0, c1), h in zip(commands, helds):
        if h is not None and h != 1.0:
            h = max(0.0, min(2.0, h))
            raw = [m * h + q * (1.0 - h) for m, q in zip(miss, carried)]
            excess = max(excess, max(abs(x) for x in raw) / bound)
            r = tuple(clamp(x) for x in raw)
        tu = [min(u(1.0), max(u(-1.0), u(c) + q)) for c, q in zip((c0, c1), r)]
        t = [curve.command(x * curve.max_forward)[0] for x in tu]
        ch = skid_override(t[0], t[1], settings)
        got = skid_outputs(*ch, settings)
        carried = r
        miss = tuple(x - u(g) for x, g in zip(tu, got))
        r = tuple(clamp(m) for m in miss)
        out.append(ch)
    return out, excess


def test_timed_shaping_clamps_the_residual_after_a_late_override_to_twice_the_limit_in_thrust():
    """OutputShaper.__init__'s residual bound ``_lims = 2 limit x _steepest(curve)``, mutated to ``2 limit /
    _steepest``, ``2 / limit x ...``, ``3 limit x ...`` and ``_steepest(None)`` (= 1): the clamp of the timed residual.

    After an override in force h = 2 periods (the most the rule takes: a late tick), r = 2 miss - carried. The rule
    is marginally stable there (|1 - h| = 1): commands that make each miss oppose the carried residual grow |r| by
    about 2 |miss| a tick, and the clamp B = 2 limit x slope is what bounds it (``|r| <= held |miss| / (1 - |1 -
    held|)`` holds only for |held - 1| < 1). With thrusters whose reverse is twice the forward thrust (200 / 400 N,
    linear: u's steepest slope is 2, so B = 4 limit, limit 0.189 here), the commands below (found by a greedy search
    for that growth; left = right) reach |2 miss - carried| = 1.3 B at the fifth override; the overrides must then
    be the documented rule's, which clamps. With too loose a bound (2 / limit x 2: 28 B; 3 limit x 2: 1.5 B) the
    fifth target, and so its PWMs, are not clamped; with too tight a one (2 limit / 2 = B / 4; 2 limit x 1 = B / 2)
    the third already is (0.54 B). It also kills override's ``held != 1.0`` -> ``held != 2.0``, which skips the
    timed rule at held = 2 (it agrees with the rule at held = 1 only, where the timed residual is the untimed one)."""
    from usvctl.core.ardupilot_rc import OutputShaper
    from usvctl.core.mixer import ThrustCurve
    s = AutopilotSettings.from_params(_COARSE, "skid")
    curve = ThrustCurve(200.0, 400.0, "linear")
    shaper = OutputShaper("skid", s, (curve, curve))
    assert not shaper.fine
    commands = [(c, c) for c in (0.3, -0.105, 0.498, -0.393, 0.849, -0.48, 0.0)]
    helds = [None] + [2.0] * (len(commands) - 1)
    want, excess = _timed_shaping_reference(s, curve, 2.0, commands, helds)
    assert excess > 1.2                            # the clamp acts
    assert [shaper.override(*c, h) for c, h in zip(commands, helds)] == want


@pytest.mark.parametrize("priority", ["torque", "force"])
def test_twin_thrusters_flag_a_surge_force_below_full_reverse_as_saturated(priority):
    """TwinThrusters.to_commands, the lower end of F's clip ``2.0 * lo`` -> ``3.0 * lo`` (torque: ``2 lo + |d|``;
    force: ``2 lo``). With T = 0 the feasible F is [2 lo, 2 hi] = [-400, 800] N (400 / 200 N thrusters); F = -500
    is beyond full reverse on both, so the policy must change the request: both commands -1, F = -400, and
    ``saturated`` True (MixResult: True exactly when the request was changed). The mutant's clip at 3 lo = -600
    keeps f = -500; the thrusters' own clip still makes -1 each, but f == F and d == D then report the request
    as met (saturated False) while 100 N of it is not."""
    m = mixer_from_config({**DEFAULT_ACTUATORS, "priority": priority})
    res = m.to_commands(-500.0, 0.0)
    assert res.commands == (-1.0, -1.0) and res.F == -400.0 and res.T == 0.0
    assert res.saturated
    assert not m.to_commands(-400.0, 0.0).saturated      # full reverse itself is feasible


def _coarse_shaper():
    from usvctl.core.ardupilot_rc import OutputShaper
    thruster = mixer_from_config(DEFAULT_ACTUATORS).thruster
    shaper = OutputShaper("skid", AutopilotSettings.from_params(_COARSE, "skid"), (thruster, thruster))
    assert not shaper.fine
    return shaper


@pytest.mark.parametrize("held", [0.0, 0.5, 2.0])
def test_the_first_override_of_a_coarse_shaper_weighs_no_earlier_one(held):
    """OutputShaper.__init__, ``_miss = (0.0, 0.0)`` / ``_carried = (0.0, 0.0)`` -> (1, 0) or (0, 1): before its
    first override a shaper has sent nothing, so there is no miss to weigh by the time it was in force: whatever
    ``held`` says (the daemon gives one after a reset, whose state must be a new shaper's), the first override is
    the untimed one, which carries no residual. A start value of 1 in either would enter the timed residual
    m h + r (1 - h) as h for m or as 1 - h for r (0.5 to 2 in size at these held, but for m at held 0), clamped to
    2 limit = 0.36 here: a third of full thrust added to that thruster's target."""
    commands = [(0.123, -0.456), (0.5, 0.25)]
    timed, plain = _coarse_shaper(), _coarse_shaper()
    assert timed.override(*commands[0], held) == plain.override(*commands[0])
    assert timed.residual == plain.residual and timed.output == plain.output


def test_a_new_shaper_reports_neutral_before_its_first_override():
    """OutputShaper.__init__, ``output = (0.0, 0.0)`` -> (1, 0) or (0, 1): ``output`` is what the ESCs get from the
    last override; before the first there is none, and the shaper must not report a thruster at full command."""
    from usvctl.core.ardupilot_rc import OutputShaper
    assert OutputShaper("skid").output == (0.0, 0.0)
    assert _coarse_shaper().output == (0.0, 0.0)


def test_mixer_config_errors_of_a_rudder_boat_and_of_the_frame_name_the_field_and_list_the_choices():
    """mixer.mixer_from_config / _keys: the rudder frame's keys are checked with no prefix (``""`` -> None gives
    "Nonecolour"), an unknown key's message lists the allowed keys with ", " (``'XX, XX'.join``), and an unknown
    frame is named "frame" (``"XXframeXX"``)."""
    prop = {"max_forward": 400.0, "max_reverse": 200.0}
    with pytest.raises(ValueError) as err:
        mixer_from_config({"frame": "rudder", "propeller": prop, "rudder_gain": 50.0, "colour": "red"})
    assert str(err.value) == "colour: unknown key (allowed: frame, propeller, rudder_gain, wash_gain, priority, lag_s)"
    with pytest.raises(ValueError, match=r"^rudder_gain is required$"):
        mixer_from_config({"frame": "rudder", "propeller": prop})
    with pytest.raises(ValueError, match=r"^frame must be one of skid, rudder, got 'boat'$"):
        mixer_from_config({"frame": "boat"})


def test_a_rudder_boat_at_zero_throttle_steers_unreversed():
    """ardupilot_rc.rudder_controls ``throttle >= 0`` -> ``> 0`` and rudder_outputs ``throttle < 0.0`` -> ``<= 0.0``
    or ``< 1.0``: ArduPilot reverses the steering only for a *negative* throttle (``output_regular``); at zero
    throttle a port rudder (core's rudder > 0) is ArduPilot's negative steering, below RC1's trim, and comes back as
    the same rudder. rudder 0.3 -> steering -1350 -> ch1 = 1470 - round(1350 x 470 / 4500) = 1329; back: the
    integer control and the servo's microsecond cost at most 1 / 4500 + 1 / 500 + 0.5 / 470 of a full command. A
    reversal at zero throttle turns it into -0.3."""
    from usvctl.core.ardupilot_rc import rudder_outputs, rudder_override
    ch1, ch3 = rudder_override(0.0, 0.3)
    assert (ch1, ch3) == (1329, 1500)
    thr, rud = rudder_outputs(ch1, ch3)
    assert thr == 0.0 and abs(rud - 0.3) <= 1 / 4500 + 1 / 500 + 0.5 / 470


def test_a_rudder_boat_at_full_throttle_gets_full_propeller_command():
    """ardupilot_rc.rudder_outputs, ``command_of(s.scaled(throttle), 100.0)`` -> ``101.0``: the throttle's scale is
    100. RC3 at its maximum (2000) is throttle 100, scaled 100 (no MOT_THR_MIN, no curve), SERVO3 at its maximum:
    the propeller gets 1.0 exactly (and -1.0 at RC3's minimum); over 101 it would get 1500 + int(500 x 100 / 101) =
    1995 us, 0.99."""
    from usvctl.core.ardupilot_rc import rudder_outputs
    assert rudder_outputs(1500, 2000) == (1.0, 0.0)
    assert rudder_outputs(1500, 1000) == (-1.0, 0.0)


@pytest.mark.parametrize("mix, want", [(1.0, (1.0, -1.0)), (0.5, (1.0, 0.0)), (0.0, (1.0, 1.0))])
def test_skid_outputs_saturate_with_the_settings_steering_throttle_mix(mix, want):
    """ardupilot_rc.skid_outputs, ``str_thr_mix=s.str_thr_mix`` -> None or dropped (skid_mix's default 0.5): the
    settings' MOT_STR_THR_MIX decides a saturated mix. Full steering and full throttle (ch1 = ch3 = 2000: s = 1,
    t = 1, saturation 2, fair 1/2): mix 1 keeps the steering (s = 1, t = 1 - |s| = 0: left 1, right -1), 0.5 scales
    it by lerp(1/2, 1, 0.5, ...) = 1/2 (t = 1/2: left 1, right 0), 0 keeps the throttle (s = (1 - t) = 0). Each
    output is a whole-range servo value, so the ESCs get these exactly."""
    from usvctl.core.ardupilot_rc import skid_outputs
    assert skid_outputs(2000, 2000, AutopilotSettings.from_params({"MOT_STR_THR_MIX": mix}, "skid")) == want


def test_a_calibration_with_no_range_has_no_slew_threshold():
    """AutopilotSettings.slew_steps, ``return 0`` -> ``return 1`` for a non-finite rounding bound: RC3_MAX 1520 with
    trim 1500 and dead zone 30 has no throttle range above the dead zone (control_error inf); there is nothing to
    shape, so no slew rate is too slow for it: ``problems`` names the calibration only, not MOT_SLEWRATE 30 %/s
    (with 1 step a tick it would ask for 50 %/s at 50 Hz)."""
    s = AutopilotSettings.from_params({"RC3_MAX": 1520, "MOT_SLEWRATE": 30}, "skid")
    assert s.slew_steps("skid") == 0
    assert s.problems("skid", 50.0) == ["RC3_TRIM + RC3_DZ (1500 + 30) >= RC3_MAX 1520: no range above the dead zone"]


def test_slew_steps_round_the_bound_up_to_a_whole_percent_at_a_millionth_of_a_percent():
    """AutopilotSettings.slew_steps = max(2, ceil(round(100 limit, 6))): ``round(.., 6)`` -> ``round(..)`` (or
    ``round(.., None)``) and -> ``round(.., 7)``.

    MOT_THR_MIN 1: limit = 0.034226 (test_rounding_bound_adds_the_jump_of_a_one_percent_throttle_minimum), 3.42 %:
    the shaper can move ArduPilot's throttle by 4 whole percent a tick, not the 3 of rounding first to an integer.
    The 6 decimals absorb the rounding noise of the bound's float sum (~1e-14 %), and only that: this pins the
    function's resolution of a millionth of a percent (MOT_THR_MIN 5 with MOT_THST_EXPO 0.4482167673547661, found by
    bisection, puts 100 limit at 19 + 2e-7: 19 steps; at 7 decimals it would be 20)."""
    assert AutopilotSettings.from_params({"MOT_THR_MIN": 1}, "skid").slew_steps("skid") == 4
    s = AutopilotSettings.from_params({"MOT_THR_MIN": 5, "MOT_THST_EXPO": 0.4482167673547661}, "skid")
    assert 1e-7 < 100.0 * s.rounding_bound("skid") - 19.0 < 5e-7
    assert s.slew_steps("skid") == 19


def test_unscaled_throttle_at_the_top_of_the_jump_and_beyond_full_scale():
    """ardupilot_rc.unscaled_throttle, ``if x > 0.0`` -> ``>= 0.0`` and ``min(abs(output), 100.0)`` -> ``101.0``.

    MOT_THR_MIN 5, no curve: an output of exactly 5 % (y0, the top of the jump at 0: p = 0.05, x = (5 - 5) x 100 /
    95 = 0) is made by the smallest positive throttle, 1e-6 %, which ArduPilot scales to 5 % and a hair; a throttle
    of 0 (the mutant's x = 0 returned) gives ArduPilot's 0, 5 % short. An output beyond full scale is made by full
    throttle, the nearest ArduPilot can make: 100.5 % -> 100, -150 % -> -100 (the mutant's 101 cap gives 100.5)."""
    from usvctl.core.ardupilot_motors import scaled_throttle
    from usvctl.core.ardupilot_rc import unscaled_throttle
    assert unscaled_throttle(5.0, 5) == 1e-6
    assert scaled_throttle(1e-6, 5) == pytest.approx(5.0, abs=1e-5)
    assert unscaled_throttle(100.5) == 100.0 and unscaled_throttle(-150.0) == -100.0


def test_unscaled_throttle_without_a_throttle_minimum_is_the_exact_identity():
    """ardupilot_rc.unscaled_throttle, ``if throttle_min <= 0`` -> ``< 0``: with MOT_THR_MIN 0 and no curve the
    inverse is 100 q, q = |output| / 100, one rounding fewer than the general (100 p - 0) x 100 / (100 - 0), whose
    extra product and quotient are off by an ulp for some outputs (0.013 % gives 0.013000000000000001). Wherever
    100 (v x 0.01) rounds back to v, the identity's inverse must return v itself."""
    from usvctl.core.ardupilot_rc import unscaled_throttle
    grid = [k / 1000.0 for k in range(1, 20001)]
    exact = [v for v in grid if 100.0 * (v * 0.01) == v]
    assert len(exact) > 0.5 * len(grid) and 0.013 in exact
    assert all(unscaled_throttle(v) == v and unscaled_throttle(-v) == -v for v in exact)


def test_unscaled_throttle_splits_the_jump_at_its_middle():
    """ardupilot_rc.unscaled_throttle, ``y0 = 100.0 * _curve(..)`` -> ``101.0 * ..`` and ``abs(output) < 0.5 * y0``
    -> ``<=``: MOT_THR_MIN 5, no curve: ArduPilot makes no output in (0, y0 = 5 %); the nearest it can make is 0
    below y0 / 2 = 2.5 % and y0 (throttle 1e-6 %) from there on, as the docstring says ("below y0 / 2 the answer is
    0"): 2.49 -> 0, 2.5 and 2.51 -> 1e-6. The mutants move the split to 2.525 or send the middle itself to 0."""
    from usvctl.core.ardupilot_rc import unscaled_throttle
    assert unscaled_throttle(2.49, 5) == 0.0
    assert unscaled_throttle(2.5, 5) == 1e-6 and unscaled_throttle(2.51, 5) == 1e-6
    assert unscaled_throttle(-2.51, 5) == -1e-6


def test_a_coarse_shaper_without_thrust_curves_clips_its_target_at_full_forward():
    """OutputShaper.override, ``min(_u(curve, 1.0), ..)`` -> ``_u(curve, 2.0)``: with no thrust curves (command
    space, _u the identity) the target's top is the command 1. On the issue's coarse calibration (0.9, 0.9) leaves a
    positive residual (0.006 each); full forward then asks for 1.006, clipped to 1, which the chain makes exactly
    (RC3 at its maximum, both ESCs at 1.0): nothing is left to carry. Unclipped, 0.006 would be carried as a miss
    that full thrust can never make up, and pushed into the next commands. (With a curve, thrust(2) = thrust(1)
    and u(1) = 1: the bound is the same, so the mutant ``_u(None, 1.0)`` is equivalent there and here.)"""
    from usvctl.core.ardupilot_rc import OutputShaper
    shaper = OutputShaper("skid", AutopilotSettings.from_params(_COARSE, "skid"))
    assert not shaper.fine and shaper.curves == (None, None)
    shaper.override(0.9, 0.9)
    assert shaper.residual[0] > 0.0 and shaper.residual[1] > 0.0
    assert shaper.override(1.0, 1.0) == (1530, 2000)
    assert shaper.output == (1.0, 1.0) and shaper.residual == (0.0, 0.0)


def test_a_timed_override_weighs_a_tick_later_than_two_periods_as_two():
    """OutputShaper.override, ``h = max(0.0, min(2.0, held))`` -> ``min(3.0, ..)``: the timed rule r = miss h +
    carried (1 - h) is stable only for h in (0, 2) and marginal at 2 (the rule takes held in [0, 2]); a later tick
    (held 3) is weighed as 2: the same overrides as held 2 on the sequence of the clamp test above. With h = 3,
    r = 3 miss - 2 carried: other targets once a miss is carried."""
    from usvctl.core.ardupilot_rc import OutputShaper
    from usvctl.core.mixer import ThrustCurve
    s = AutopilotSettings.from_params(_COARSE, "skid")
    curve = ThrustCurve(200.0, 400.0, "linear")
    commands = [(c, c) for c in (0.3, -0.105, 0.498, -0.393, 0.849, -0.48, 0.0)]
    late, two = OutputShaper("skid", s, (curve, curve)), OutputShaper("skid", s, (curve, curve))
    assert ([late.override(*c, None if k == 0 else 3.0) for k, c in enumerate(commands)]
            == [two.override(*c, None if k == 0 else 2.0) for k, c in enumerate(commands)])


# ---- survivors of the run with core.controller (re-attachment, the mirror side), formation and safety -----------

import dataclasses  # noqa: E402
import types  # noqa: E402
from pathlib import Path  # noqa: E402

import test_mirror_side as mirror_side  # noqa: E402   # its slot and mirror-image helpers

from usvctl.config import load_scenario  # noqa: E402
from usvctl.core.controller import (MIRROR_BAND, RECOVERING_SIDE, REATTACHED, REJOINING, Attachment,  # noqa: E402
                                    _signed_distance, measured_outputs)
from usvctl.core.formation import AUTO_OVER_FACTOR, AUTO_OVER_MIN, effective_speed  # noqa: E402

SEED6 = Path(__file__).resolve().parents[1] / "config" / "fleets" / "seed-6.yaml"


def _nb(x, y, theta=0.0, v=1.0):
    return Neighbour(x, y, v * math.cos(theta), v * math.sin(theta), 0.0, 0.0, theta, 0.0, 0.0)


def test_signed_distance_from_a_directed_line():
    """controller._signed_distance: cross(c - a, p - a) / |c - a|, positive on the left; 0 for a line of no length.
    a = (1, 2) -> c = (4, 6) has length 5 (hypot of both components); p = (5, 1): cross = 3 (-1) - 4 (4) = -19;
    p = (0, 5): 3 3 - 4 (-1) = 13. A line of length 0.5 (below 1) still divides by its length."""
    assert _signed_distance(5.0, 1.0, 1.0, 2.0, 4.0, 6.0) == pytest.approx(-19.0 / 5.0, abs=1e-15)
    assert _signed_distance(0.0, 5.0, 1.0, 2.0, 4.0, 6.0) == pytest.approx(13.0 / 5.0, abs=1e-15)
    assert _signed_distance(2.0, 3.0, 1.0, 2.0, 1.3, 2.4) == pytest.approx((0.3 * 1.0 - 0.4 * 1.0) / 0.5, abs=1e-14)
    assert _signed_distance(2.0, 3.0, 1.0, 2.0, 1.0, 2.0) == 0.0


def test_measured_view_angle_is_seen_from_the_neighbours_heading():
    """controller.measured_outputs, ``- nb.theta`` -> ``+``: psi is the bearing of p from the neighbour less the
    neighbour's heading (Eq. 9). p = (3, 4) + d (cos 0, sin 0), d = 1: (4, 4) from (0, 0): l = sqrt 32, bearing
    pi / 4; with the neighbour heading 0.3, psi = pi / 4 - 0.3."""
    own = Own(3.0, 4.0, 0.0, 1.0, 0.0, 0.0)
    l, psi = measured_outputs(own, 1.0, "lpsi", (_nb(0.0, 0.0, 0.3),))
    assert l == pytest.approx(math.sqrt(32.0), abs=1e-14) and psi == pytest.approx(math.pi / 4 - 0.3, abs=1e-15)


def test_a_blend_of_no_length_is_its_target_and_one_of_a_second_is_blended():
    """controller.Attachment.blend, ``self.over <= 0.0`` -> ``< 0.0`` (over 0 before since divides by zero) and
    -> ``<= 1.0`` (a 1 s blend skipped): halfway through a 1 s blend from (4, 3) to a constant (6, -3) the value is
    the midpoint (s(1/2) = 1/2 exactly) and its rate 1.875 / over times the gap (s'(1/2) = 1.875)."""
    want = (Desired(6.0), Desired(-3.0))
    assert Attachment("ll", (1, 2), "left", 10.0, (4.0, 3.0), 0.0).blend(9.0, want) == want
    a = Attachment("ll", (1, 2), "left", 10.0, (4.0, 3.0), 1.0)
    mid = a.blend(10.5, want)
    assert (mid[0].value, mid[1].value) == (5.0, 0.0)
    assert (mid[0].rate, mid[1].rate) == pytest.approx((1.875 * 2.0, 1.875 * -6.0), abs=1e-12)


def _seed6():
    return load_scenario(SEED6)


def test_a_reattached_boat_with_nobody_left_holds_its_heading_with_the_drift_then_stops():
    """controller.BoatController._attached, the hold branch (its result and desired values): boat 4 (l-psi to 2)
    has flown its law; with 2 lost and 2's own neighbour 1 lost too there is nobody to fly to. It holds the heading
    it had then (theta_hold, with the estimate's drift moment in hold_heading), attachment None; at u =
    STOPPED_SPEED exactly it still holds, below it is stopped (F = T = 0, outputs (theta, u), desired
    (theta_hold, 0))."""
    sc = _seed6()
    b = sc.boat(4)
    ctrl = BoatController(b, sc.formation, 0.0, 1.0, reattach=True)
    places = sc.formation.slots("rectangle")
    views = {j: (_nb(*places[j]), "fresh") for j in (1, 2)}
    ctrl.step(3.0, Measurement(places[4][0], places[4][1], 0.0, 1.0, 0.0, 0.0), views)
    lost = {1: (None, "lost"), 2: (None, "lost")}
    drift = Drift(0.1, -0.05, 3.0, -2.0, 4.0)
    own = Own(places[4][0], places[4][1], 0.4, 1.0, 0.1, 0.05)
    out = ctrl.step(3.05, Estimate(own, drift), lost)
    assert out.mode == "hold_heading" and ctrl.attachment is None
    assert out.result == laws.hold_heading(own, b.vessel, 0.4, b.lam[1], drift) and out.desired == (0.4, 0.0)
    turned = own._replace(theta=0.9, u=STOPPED_SPEED)
    out = ctrl.step(3.1, Estimate(turned, drift), lost)
    assert out.result == laws.hold_heading(turned, b.vessel, 0.4, b.lam[1], drift) and out.desired == (0.4, 0.0)
    slow = turned._replace(u=0.5 * STOPPED_SPEED)
    out = ctrl.step(3.15, Estimate(slow, drift), lost)
    assert out.result == LawResult(0.0, 0.0, (0.9, 0.5 * STOPPED_SPEED), (0.0, 0.0), (0.0, 0.0), "stopped")
    assert out.desired == (0.4, 0.0) and ctrl.attachment is None


def test_after_holding_the_heading_a_boat_reattaches_at_once():
    """controller.BoatController._attached, ``if fs.mode != HOLD_HEADING`` -> ``or True``: a boat that held its
    heading has no geometry to blend from: when 2's neighbour 1 is heard again (2 still lost) boat 4 flies l-psi
    to 1 at its slot at once (an attachment of over 0, desired values those of the slot), not through a blend
    from where it is (4 m off here)."""
    sc = _seed6()
    f = sc.formation
    ctrl = BoatController(sc.boat(4), f, 0.0, 1.0, reattach=True)
    places = f.slots("rectangle")
    at = Measurement(places[4][0], places[4][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(3.0, at, {j: (_nb(*places[j]), "fresh") for j in (1, 2)})
    assert ctrl.step(3.05, at, {1: (None, "lost"), 2: (None, "lost")}).mode == "hold_heading"
    off = Measurement(places[4][0] - 4.0, places[4][1], 0.0, 1.0, 0.0, 0.0)
    out = ctrl.step(3.1, off, {1: (_nb(*places[1]), "fresh"), 2: (None, "lost")})
    assert out.mode == REATTACHED and ctrl.attachment.neighbours == (1,) and ctrl.attachment.over == 0.0
    want = f.desired_between(4, "lpsi", (1,), 3.1)
    assert out.desired == (want[0].value, want[1].value)


def test_a_reattached_boat_keeps_its_blend_and_ends_on_the_replacements_geometry():
    """controller.BoatController._attached: ``flying = (a.law, a.neighbours) if a is not None`` -> ``... and False``
    (the blend restarted from where the boat is at every tick) and ``if original`` -> ``or True`` (the boat's own
    desired values for the replacement's geometry): boat 5, 3 lost, re-attaches at t = 5; later ticks keep that
    attachment (since 5), and once the blend is over its desired values are desired_between's for the pair."""
    sc = _seed6()
    f = sc.formation
    ctrl = BoatController(sc.boat(5), f, 0.0, 1.0, reattach=True)
    places = f.slots("rectangle")
    views = {j: (_nb(*places[j]), "fresh") for j in (1, 2, 3, 4)}
    m = Measurement(places[5][0] - 2.0, places[5][1] + 1.0, 0.0, 1.0, 0.0, 0.0)
    ctrl.step(4.95, m, views)
    views[3] = (None, "lost")
    assert ctrl.step(5.0, m, views).mode == REATTACHED
    a = ctrl.attachment
    assert a.since == 5.0 and a.over > AUTO_OVER_MIN - 1e-9
    ctrl.step(5.5, m, views)
    assert ctrl.attachment == a
    t = 5.0 + a.over + 1.0
    out = ctrl.step(t, m, views)
    want = f.desired_between(5, "ll", a.neighbours, t)
    own = f.desired(5, t)
    assert out.desired == (want[0].value, want[1].value)
    assert abs(own[1].value - want[1].value) > 0.1 or abs(own[0].value - want[0].value) > 0.1


def test_a_reattaching_boat_with_its_own_neighbours_follows_a_values_change():
    """controller.BoatController._attached, ``self.formation.desired(b.id, t) if original`` -> ``... and False``:
    with every own neighbour the boat flies the formation's own desired values, which for a ``values`` change
    are the blend of the numbers (rectangle -> triangle: boat 5's l1 stays 6.4031), not the distances between
    moving slots that desired_between gives."""
    sc = _seed6()
    f = sc.formation
    f.command("triangle", 10.0, 10.0, "values", f.trajectories[1])
    ctrl = BoatController(sc.boat(5), f, 0.0, 1.0, reattach=True)
    places = f.slots("triangle")
    views = {j: (_nb(*places[j]), "fresh") for j in (1, 2, 3, 4)}
    m = Measurement(places[5][0], places[5][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(14.95, m, views)
    out = ctrl.step(15.0, m, views)
    want, between = f.desired(5, 15.0), f.desired_between(5, "ll", (3, 4), 15.0)
    assert out.mode == "none" and out.desired == (want[0].value, want[1].value)
    assert max(abs(w.value - x.value) for w, x in zip(want, between)) > 0.05


def _blend_case(law, nbs, own, want, drift=(0.6, 0.2), t=12.0):
    sc = _seed6()
    f = sc.formation
    f.drift = drift
    boat = 5 if law == "ll" else 4
    ctrl = BoatController(sc.boat(boat), f, 0.0, 1.0, reattach=True)
    places = f.slots("rectangle")
    states = tuple(_nb(*places[j], 0.2) for j in nbs)
    a = ctrl._blend_from_here(t, own, law, nbs, "left" if law == "ll" else None, states, want)
    p = (own.x + math.cos(own.theta), own.y + math.sin(own.theta))          # d = 1
    y0 = [math.dist(p, (s.x, s.y)) for s in states]
    if law == "lpsi":
        y0.append(wrap_pi(math.atan2(p[1] - states[0].y, p[0] - states[0].x) - states[0].theta))
    speed = effective_speed(f.trajectories[1].at(t), drift)
    return a, y0, speed


@pytest.mark.parametrize("which", [0, 1])
def test_a_blend_from_here_takes_the_longest_distance_over_the_leaders_effective_speed(which):
    """controller.BoatController._blend_from_here, l-l: over = max(AUTO_OVER_MIN, AUTO_OVER_FACTOR gap / speed),
    gap the larger change of the two distances (each case makes another one the larger), speed the leader's
    effective speed with the formation's drift (0.6, 0.2) (not 1, so gap * speed differs); the side is kept.
    Mutants: a sign or index slip in the gap, the l-psi formula for l-l, the drift dropped, * speed, side None."""
    own = Own(-12.0, -3.0, 0.3, 1.0, 0.0, 0.0)
    _, y0, _ = _blend_case("ll", (3, 4), own, (Desired(1.0), Desired(1.0)))
    want = (Desired(y0[0] + 1.0), Desired(y0[1] + 10.0)) if which else (Desired(y0[0] + 10.0), Desired(y0[1] - 1.0))
    a, y0, speed = _blend_case("ll", (3, 4), own, want)
    gaps = [abs(want[0].value - y0[0]), abs(want[1].value - y0[1])]
    assert gaps.index(max(gaps)) == which and abs(speed - 1.0) > 0.1
    assert (a.law, a.neighbours, a.side, a.since) == ("ll", (3, 4), "left", 12.0)
    assert a.start == pytest.approx(tuple(y0), abs=1e-12)
    assert 4.0 * max(gaps) / speed > 5.0 and (AUTO_OVER_FACTOR, AUTO_OVER_MIN) == (4.0, 5.0)
    assert a.over == pytest.approx(AUTO_OVER_FACTOR * max(gaps) / speed, rel=1e-12)


@pytest.mark.parametrize("which", [0, 1])
def test_an_lpsi_blend_from_here_weighs_the_angle_by_the_desired_distance(which):
    """controller.BoatController._blend_from_here, l-psi: gap = max(|l - l0|, l |wrap(psi - psi0)|) (the arc the
    angle's change sweeps at the desired distance); each case makes another term the larger."""
    own = Own(-12.0, -3.0, 0.3, 1.0, 0.0, 0.0)
    _, y0, _ = _blend_case("lpsi", (2,), own, (Desired(1.0), Desired(0.0)))
    want = (Desired(y0[0] + 0.5), Desired(y0[1] + 2.0)) if which else (Desired(y0[0] + 12.0), Desired(y0[1] - 0.1))
    a, y0, speed = _blend_case("lpsi", (2,), own, want)
    gaps = [abs(want[0].value - y0[0]), want[0].value * abs(wrap_pi(want[1].value - y0[1]))]
    assert gaps.index(max(gaps)) == which and 4.0 * max(gaps) / speed > 5.0
    assert a.start == pytest.approx(tuple(y0), abs=1e-12) and a.side is None
    assert a.over == pytest.approx(AUTO_OVER_FACTOR * max(gaps) / speed, rel=1e-12)


def test_a_mirrored_boat_keeps_its_recovery_blend():
    """controller.BoatController._attached, ``(a.law, a.neighbours) != (law, nbs)`` -> ``==`` in the mirror-side
    branch: on the second mirrored tick the recovery is the same attachment (since the first tick), not a new
    blend from where the boat is then."""
    sc = _seed6()
    places, slot, mirror = mirror_side._slot_and_mirror(sc, 6, "rectangle")
    views = {j: (_nb(*places[j]), "fresh") for j in (1, 2, 3, 4, 5)}
    ctrl = BoatController(sc.boat(6), sc.formation, 0.0, 1.0, reattach=True)
    assert ctrl.step(5.0, Measurement(*mirror, 0.0, 1.0, 0.0, 0.0), views).mode == RECOVERING_SIDE
    a = ctrl.attachment
    moved = (mirror[0] + 0.5, mirror[1] - 0.3)
    assert ctrl.step(5.05, Measurement(*moved, 0.0, 1.0, 0.0, 0.0), views).mode == RECOVERING_SIDE
    assert ctrl.attachment == a and a.since == 5.0


def _mirror_ctrl(side="left"):
    """Boat 6 (l-l to 3 and 5, left) with its neighbours put at (0, 0) and (8, 0): p's signed distance from the
    line 3 -> 5 is p's y exactly (8 y / 8), and heading 0 makes p = (x + 1, y) exactly. band = MIRROR_BAND times
    the slot's distance from its neighbours' line in the formation, computed as the controller does."""
    sc = _seed6()
    b = dataclasses.replace(sc.boat(6), side=side)
    places = sc.formation.slots("rectangle")
    (ax, ay), (cx, cy), (mx, my) = places[3], places[5], places[6]
    band = MIRROR_BAND * abs(_signed_distance(mx + 1.0, my, ax, ay, cx, cy))
    views = {j: (_nb(*places[j]), "fresh") for j in (1, 2, 4)}
    views[3], views[5] = (_nb(0.0, 0.0), "fresh"), (_nb(8.0, 0.0), "fresh")
    ctrl = BoatController(b, sc.formation, 0.0, 1.0, reattach=True)
    return ctrl, views, band


def _at(y):
    return Measurement(3.0, y, 0.0, 1.0, 0.0, 0.0)


def test_the_mirror_side_is_entered_beyond_the_band_and_left_at_the_band():
    """controller.BoatController._on_mirror_side, ``on_side < -band`` -> ``<=`` and ``on_side < band`` ->
    ``<=``: entered *beyond* the band on the wrong side, left *at* the band on the right side (the docstring's
    hysteresis), both exactly at the boundary here."""
    ctrl, views, band = _mirror_ctrl()
    assert band > 1.0
    assert ctrl.step(5.0, _at(-band), views).mode == "none"
    assert ctrl.step(5.05, _at(-3.0 * band), views).mode == RECOVERING_SIDE
    assert ctrl.step(5.1, _at(band), views).mode == REJOINING


@pytest.mark.parametrize("side", ["left", "right"])
def test_inside_the_band_on_the_wrong_side_is_not_the_mirror_side(side):
    """controller.BoatController._on_mirror_side, the side's sign 1 / -1 -> 2 / -2: three quarters of the band
    on the wrong side (y = -0.75 band for a left boat, +0.75 band for a right one) is inside the band."""
    ctrl, views, band = _mirror_ctrl(side)
    y = -0.75 * band if side == "left" else 0.75 * band
    assert ctrl.step(5.0, _at(y), views).mode == "none"
    assert ctrl.step(5.05, _at(4.0 * y), views).mode == RECOVERING_SIDE       # beyond: recovered (it can fail)


def test_an_ll_boat_without_a_side_is_never_on_the_mirror_side():
    """controller.BoatController._on_mirror_side, ``return False`` -> ``True`` for a boat whose side is not
    left or right (the l-l law itself needs none): far on either side it flies its own law."""
    ctrl, views, band = _mirror_ctrl(None)
    assert ctrl.step(5.0, _at(-3.0 * band), views).mode == "none"
    assert ctrl.step(5.05, _at(3.0 * band), views).mode == "none"


def test_replacements_of_a_lost_boat_whose_neighbour_is_lost_too_and_of_a_boat_without_a_list():
    """controller.BoatController._replacements: ``todo.extend(neighbours)`` -> ``extend(None)`` (boat 5 with 3
    and 3's neighbour 2 lost: 2's neighbour 1 stands in, so 5 flies l-l to 1 and 4) and ``getattr(boat,
    "reattach", ())`` without its default (a boat object that has no reattach list at all)."""
    sc = _seed6()
    f = sc.formation
    places = f.slots("rectangle")
    fields = {k: v for k, v in vars(sc.boat(5)).items() if k != "reattach"}
    for boat in (sc.boat(5), types.SimpleNamespace(**fields)):
        ctrl = BoatController(boat, f, 0.0, 1.0, reattach=True)
        views = {j: (_nb(*places[j]), "fresh") for j in (1, 2, 3, 4)}
        m = Measurement(places[5][0], places[5][1], 0.0, 1.0, 0.0, 0.0)
        ctrl.step(4.95, m, views)
        views[3], views[2] = (None, "lost"), (None, "lost")
        assert ctrl.step(5.0, m, views).mode == REATTACHED
        assert ctrl.attachment.neighbours == (1, 4)


def _seed6_at_slots(boat, shape="rectangle", **replace):
    sc = _seed6()
    b = dataclasses.replace(sc.boat(boat), **replace) if replace else sc.boat(boat)
    ctrl = BoatController(b, sc.formation, 0.0, 1.0, reattach=True)
    places = sc.formation.slots(shape)
    views = {j: (_nb(*places[j]), "fresh") for j in range(1, 7) if j != boat}
    return sc, ctrl, places, views


def test_a_reattached_ll_boat_flies_the_replacements_geometry_with_the_drift_says_so_and_rejoins():
    """controller.BoatController._attached / _attachment_for, l-l: boat 5 (to 3 and 4), 3 lost, re-attaches l-l
    to (1, 4) on the side its slot is of the line 1 -> 4 (laws.ll_side of the slot's p), says which neighbour is
    unusable and to whom it flies; once the blend is over it flies laws.ll to the pair's states with both desired
    values of the pair and the estimate's drift; with 3 back it rejoins ("rejoining 3, 4") and is back to none at
    t = since + over exactly (the blend's end included); with 3 and 4 lost it names both."""
    sc, ctrl, places, views = _seed6_at_slots(5)
    b, f = ctrl.boat, sc.formation
    drift = Drift(0.1, -0.05, 3.0, -2.0, 4.0)
    own = Own(places[5][0] - 1.0, places[5][1] + 0.5, 0.1, 1.0, 0.05, 0.02)
    ctrl.step(4.95, Estimate(own, drift), views)
    views[3] = (None, "lost")
    out = ctrl.step(5.0, Estimate(own, drift), views)
    a = ctrl.attachment
    p = (places[5][0] + b.d, places[5][1])
    assert (a.law, a.neighbours) == ("ll", (1, 4)) and a.side == laws.ll_side(*p, *places[1], *places[4])
    assert out.mode == REATTACHED and out.reason == "neighbour 3 unusable: l-l to 1, 4 at its slot"
    t = a.since + a.over + 0.5
    out = ctrl.step(t, Estimate(own, drift), views)
    want = f.desired_between(5, "ll", (1, 4), t)
    assert want[0].value != want[1].value
    ref = laws.ll(own, views[1][0], views[4][0], want[0], want[1], b.vessel, b.d, b.lam, drift=drift)
    assert out.result == ref and out.desired == (want[0].value, want[1].value)
    views[3] = (_nb(*places[3]), "fresh")
    out = ctrl.step(t + 0.05, Estimate(own, drift), views)
    assert out.mode == REJOINING and out.reason == "rejoining 3, 4"
    back = ctrl.attachment
    assert ctrl.step(back.since + back.over, Estimate(own, drift), views).mode == "none"
    views[3], views[4] = (None, "lost"), (None, "lost")
    out = ctrl.step(t + 60.0, Estimate(own, drift), views)
    assert out.reason == "neighbour 3, 4 unusable: l-l to 1, 2 at its slot"


def test_a_reattached_lpsi_boat_flies_with_the_drift_and_holds_its_heading_when_its_stand_in_goes_too():
    """controller.BoatController._attached, l-psi: boat 4 (to 2), 2 lost, flies l-psi to 1 ("neighbour 2 unusable:
    l-psi to 1 at its slot") with the drift; when 1 goes too it holds the heading it has *then* (the heading held
    before is cleared while re-attached: ``fs.theta_hold = None``)."""
    sc, ctrl, places, views = _seed6_at_slots(4)
    b, f = ctrl.boat, sc.formation
    drift = Drift(0.1, -0.05, 3.0, -2.0, 4.0)
    own = Own(places[4][0] - 1.0, places[4][1] + 0.5, 0.1, 1.0, 0.05, 0.02)
    ctrl.step(4.95, Estimate(own, drift), views)
    views[2] = (None, "lost")
    out = ctrl.step(5.0, Estimate(own, drift), views)
    assert out.mode == REATTACHED and out.reason == "neighbour 2 unusable: l-psi to 1 at its slot"
    a = ctrl.attachment
    t = a.since + a.over + 0.5
    out = ctrl.step(t, Estimate(own, drift), views)
    want = f.desired_between(4, "lpsi", (1,), t)
    assert out.result == laws.lpsi(own, views[1][0], want[0], want[1], b.vessel, b.d, b.lam, drift=drift)
    views[1] = (None, "lost")
    out = ctrl.step(t + 0.05, Estimate(own._replace(theta=0.7), drift), views)
    assert out.mode == "hold_heading" and out.desired == (0.7, 0.0)


@pytest.mark.parametrize("view", [(_nb(0.0, 0.0), "lost"), (None, "stale")])
def test_a_stand_in_that_is_lost_or_has_no_state_is_not_taken(view):
    """controller.BoatController._attachment_for's ``alive``: ``views[j][0] is not None and views[j][1] != LOST``
    with ``and`` -> ``or`` or the status read for the state: boat 4's stand-in 1, reported lost with a state or
    stale without one, cannot be flown to: the boat holds its heading."""
    sc, ctrl, places, views = _seed6_at_slots(4)
    m = Measurement(places[4][0], places[4][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(4.95, m, views)
    views[2], views[1] = (None, "lost"), view
    assert ctrl.step(5.0, m, views).mode == "hold_heading" and ctrl.attachment is None


def test_an_lpsi_boat_with_two_stand_ins_stays_lpsi():
    """controller.BoatController._attachment_for, ``if b.law == "lpsi"`` mutated: boat 4 told to re-attach to 1 or
    5 flies l-psi to the first, never l-l to both (which its slot's geometry would allow: |sin| = 0.63)."""
    sc, ctrl, places, views = _seed6_at_slots(4, reattach=(1, 5))
    m = Measurement(places[4][0], places[4][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(4.95, m, views)
    views[2] = (None, "lost")
    assert ctrl.step(5.0, m, views).mode == REATTACHED
    assert (ctrl.attachment.law, ctrl.attachment.neighbours) == ("lpsi", (1,))


def test_an_ll_boat_with_one_stand_in_flies_lpsi_to_it_and_with_none_holds():
    """controller.BoatController._attachment_for's last line: boat 6 (to 3 and 5) with 2, 3, 4 and 5 lost has only
    1 (through 3's and 5's neighbours): l-psi to 1; boat 3 (to 1 and 2) with both lost has nobody: hold."""
    sc, ctrl, places, views = _seed6_at_slots(6)
    m = Measurement(places[6][0], places[6][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(4.95, m, views)
    for j in (2, 3, 4, 5):
        views[j] = (None, "lost")
    out = ctrl.step(5.0, m, views)
    assert (ctrl.attachment.law, ctrl.attachment.neighbours) == ("lpsi", (1,))
    assert out.reason == "neighbour 3, 5 unusable: l-psi to 1 at its slot"
    sc, ctrl, places, views = _seed6_at_slots(3)
    m = Measurement(places[3][0], places[3][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(4.95, m, views)
    views[1], views[2] = (None, "lost"), (None, "lost")
    assert ctrl.step(5.0, m, views).mode == "hold_heading"


def test_from_holding_its_heading_an_ll_boat_takes_its_stand_ins_at_once_on_its_side():
    """controller.BoatController._attached, the at-once attachment after holding the heading (its fields): boat 6
    with everyone lost holds; 1 and 2 heard again (3, 4, 5 lost): l-l to (1, 2) at once (since now, over 0) on the
    side of its slot, and the next tick keeps that very attachment (no blend started from it)."""
    sc, ctrl, places, views = _seed6_at_slots(6)
    m = Measurement(places[6][0], places[6][1], 0.0, 1.0, 0.0, 0.0)
    ctrl.step(4.95, m, views)
    lost = {j: (None, "lost") for j in range(1, 6)}
    assert ctrl.step(5.0, m, lost).mode == "hold_heading"
    back = {**lost, 1: views[1], 2: views[2]}
    assert ctrl.step(5.05, m, back).mode == REATTACHED
    a = ctrl.attachment
    p = (places[6][0] + 1.0, places[6][1])
    assert (a.law, a.neighbours, a.side, a.since, a.over) == ("ll", (1, 2), laws.ll_side(*p, *places[1], *places[2]),
                                                               5.05, 0.0)
    ctrl.step(5.1, m, back)
    assert ctrl.attachment is a


def _best_pair(f, boat, lost, shape):
    """An independent statement of the docstring's choice: the stand-ins of each lost neighbour are its own
    neighbours (theirs in turn when lost); l-l keeps the kept neighbour in its place (or pairs two stand-ins)
    and takes the pair whose directions from the slot's p are furthest from collinear, if |sin| >= SIN_MIN."""
    from itertools import combinations
    m = f.members[boat]
    places = f.slots(shape)
    p = (places[boat][0] + m.d, places[boat][1])

    def stand_ins(j):
        out = []
        for k in f.members[j].neighbours:
            out += stand_ins(k) if k in lost else [k]
        return out

    kept = [j for j in m.neighbours if j not in lost]
    spare = list(dict.fromkeys(k for j in m.neighbours if j in lost for k in stand_ins(j) if k not in kept))
    if kept:
        pairs = [((s, kept[0]) if m.neighbours.index(kept[0]) == 1 else (kept[0], s)) for s in spare]
    else:
        pairs = list(combinations(spare, 2))
    best = None
    for a, c in pairs:
        ua = (places[a][0] - p[0], places[a][1] - p[1])
        ub = (places[c][0] - p[0], places[c][1] - p[1])
        sin = abs(math.sin(math.atan2(ub[1], ub[0]) - math.atan2(ua[1], ua[0])))
        if sin >= formation_sin_min() and (best is None or sin > best[0]):
            best = (sin, (a, c), laws.ll_side(*p, *places[a], *places[c]))
    if best:
        return "ll", best[1], best[2]
    return ("lpsi", tuple((kept or spare)[:1]), None)


def formation_sin_min():
    from usvctl.core.formation import SIN_MIN_GEOMETRY
    return SIN_MIN_GEOMETRY


@pytest.mark.parametrize("shape,t", [("rectangle", 5.0), ("triangle", 90.0)])
def test_every_loss_of_an_ll_boat_reattaches_to_the_best_conditioned_stand_ins(shape, t):
    """controller.BoatController._attachment_for (the geometry: the slot's p, the pairs, sin, the side): for each
    l-l boat of seed-6 and each loss of one or both of its neighbours (with or without their own neighbours), the
    attachment is ``_best_pair``'s."""
    sc = _seed6()
    f = sc.formation
    places = f.slots(shape)
    cases = 0
    for boat in (3, 5, 6):
        own = f.members[boat].neighbours
        for lost in ([own[0]], [own[1]], list(own), [own[0], 2], [own[1], 2], [*own, 4]):
            lost = [j for j in dict.fromkeys(lost) if j != boat and j != 1 or j in own]
            ctrl = BoatController(sc.boat(boat), f, 0.0, 1.0, reattach=True)
            views = {j: (_nb(*places[j]), "fresh") for j in range(1, 7) if j != boat}
            m = Measurement(places[boat][0], places[boat][1], 0.0, 1.0, 0.0, 0.0)
            ctrl.step(t - 0.05, m, views)
            for j in lost:
                views[j] = (None, "lost")
            ctrl.step(t, m, views)
            want = _best_pair(f, boat, set(lost), shape)
            a = ctrl.attachment
            got = (a.law, a.neighbours, a.side) if a is not None else None
            assert got == (want if want[1] else None), (boat, lost)
            cases += 1
    assert cases == 18


def test_a_coarse_rudder_shaper_reads_its_chain_with_its_own_settings():
    """ardupilot_rc.OutputShaper._chain, ``rudder_outputs(ch1, ch3, s)`` -> without s: a rudder boat's shaper on the
    coarse calibration predicts what its own chain (MOT_THST_EXPO 0.4, MOT_THR_MIN 5, RC3 trims) makes of the
    override, not what the default settings would (0.14 instead of 0.294 throttle here)."""
    from usvctl.core.ardupilot_rc import OutputShaper, rudder_outputs
    s = AutopilotSettings.from_params(_COARSE, "rudder")
    shaper = OutputShaper("rudder", s)
    ch1, ch3 = shaper.override(0.3, 0.4)
    assert shaper.output == rudder_outputs(ch1, ch3, s)
    assert rudder_outputs(ch1, ch3, s) != rudder_outputs(ch1, ch3)


def test_a_shaper_without_settings_takes_its_frames_defaults():
    """ardupilot_rc.OutputShaper.__init__, ``AutopilotSettings.default(frame)`` -> ``default(None)``: a skid shaper
    without settings has the skid frame's defaults (default(None) is the rudder frame's)."""
    from usvctl.core.ardupilot_rc import OutputShaper
    assert OutputShaper("skid").settings == AutopilotSettings.default("skid") != AutopilotSettings.default("rudder")
    assert OutputShaper("rudder").settings == AutopilotSettings.default("rudder")


@pytest.mark.parametrize("kind,fwd,rev", [("linear", 400.0, 200.0), ("linear", 200.0, 400.0),
                                          ("quadratic", 400.0, 200.0), ("quadratic", 250.0, 400.0)])
def test_steepest_is_the_largest_slope_of_thrust_over_forward_thrust(kind, fwd, rev):
    """ardupilot_rc._steepest: max |du/dc| of u = thrust(c) / max_forward on [-1, 1] (1 without a curve), against
    central differences on a grid: u is linear or quadratic on each side of 0, so the differences are exact to
    rounding inside a side; the largest slope is at c = +-1 (quadratic, 2 max(1, rev / fwd)) or anywhere on the
    weaker side's line (linear, max(1, rev / fwd)). The grid's last points are h from +-1: slope error 2 h k."""
    from usvctl.core.ardupilot_rc import _steepest
    from usvctl.core.mixer import ThrustCurve
    assert _steepest(None) == 1.0
    curve = ThrustCurve(fwd, rev, kind)
    h = 1e-4
    cs = np.linspace(-1.0 + h, 1.0 - h, 2001)
    cs = cs[np.abs(cs) > h]                                       # not across the kink at 0
    slopes = [abs(curve.thrust(c + h) - curve.thrust(c - h)) / (2 * h) / fwd for c in cs]
    k = max(1.0, rev / fwd)
    assert _steepest(curve) == pytest.approx(max(slopes), abs=2 * h * 2 * k + 1e-9)


@pytest.mark.parametrize("expo,delta", [(0.4, 0.05), (0.4, 1.5), (-0.3, 0.05), (-0.3, 0.6)])
def test_curve_step_is_the_largest_change_of_the_esc_command(expo, delta):
    """AutopilotSettings.curve_step: the most the ESC command f(p) (MOT_THST_EXPO's curve, p in [p0, 1], p0 =
    MOT_THR_MIN / 100) changes when p moves by d = delta (100 - MOT_THR_MIN) / 100, the move clipped at p = 1:
    brute force over a grid of p (f is concave for e > 0, convex for e < 0: the extreme is at an end, which the grid
    contains, so the grid's maximum is exact to rounding). delta 1.5 runs past full output (the clip at 1)."""
    from usvctl.core.ardupilot_rc import _curve
    s = AutopilotSettings.from_params({"MOT_THST_EXPO": expo, "MOT_THR_MIN": 5}, "skid")
    d, p0 = delta * 0.95, 0.05
    ps = list(np.linspace(p0, 1.0, 2001)) + ([1.0 - d] if 1.0 - d > p0 else [])
    best = max(_curve(min(1.0, p + d), expo) - _curve(p, expo) for p in ps)
    assert s.curve_step(delta) == pytest.approx(best, abs=1e-12)


def test_a_boat_with_a_safety_layer_applies_it_when_hulls_are_around():
    """controller.BoatController.step, ``if self.safety is not None and others`` -> ``is None``: with a safety
    filter and a hull 0.5 m beyond the separation dead ahead, closing, the layer acts (out.safety active, the
    output changed from the law's); without one the same tick has no safety result."""
    from usvctl.core.safety import Obstacle, SafetyConfig, SafetyFilter
    sc = _fleet2("virtual")
    b = sc.boat(3)
    nb1 = Neighbour(0.5, 0.1, 1.0, 0.05, 0.02, 0.01, 0.05, 0.1, 0.0)
    nb2 = Neighbour(0.0, -4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    views = {1: (nb1, "fresh"), 2: (nb2, "fresh")}
    m = Measurement(-3.0, -2.0, 0.0, 1.0, 0.0, 0.0)
    flt = SafetyFilter(SafetyConfig(), b.vessel, b.d, mixer_from_config(b.actuators))
    ahead = Obstacle(-3.0 + b.d + flt.radius + 0.5, -2.0, -1.0, 0.0, 0.0, 0.0)
    out = BoatController(b, sc.formation, safety=flt).step(1.0, m, views, {9: (ahead, 0.0)})
    assert out.safety is not None and out.safety.active and (out.safety.F, out.safety.T) != (out.F_law, out.T_law)
    plain = BoatController(b, sc.formation).step(1.0, m, views, {9: (ahead, 0.0)})
    assert plain.safety is None and (plain.F_law, plain.T_law) == (out.F_law, out.T_law)


def test_the_plain_failsafe_holds_its_heading_with_the_drift():
    """controller.BoatController._law's hold (re-attachment off), ``hold_heading(.., drift)`` without the drift:
    with no neighbour and an estimate whose drift has a yaw moment, the law is hold_heading with that drift."""
    sc = _fleet2("virtual")
    b = sc.boat(2)
    own = Own(0.0, -4.0, 0.3, 1.0, 0.1, 0.05)
    drift = Drift(0.1, -0.05, 3.0, -2.0, 4.0)
    out = BoatController(b, sc.formation).step(1.0, Estimate(own, drift), {})
    assert out.mode == "hold_heading" and out.result == laws.hold_heading(own, b.vessel, 0.3, b.lam[1], drift)


def test_a_diverged_boat_still_reports_what_its_law_asked():
    """controller.BoatController.step's diverged return (``res.T`` -> None): F_law and T_law are the law's result."""
    sc = _fleet2("virtual")
    c = BoatController(sc.boat(3), sc.formation)
    nb1 = Neighbour(0.5, 0.1, 1.0, 0.05, 0.02, 0.01, 0.05, 0.1, 0.0)
    nb2 = Neighbour(0.0, -4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = c.step(1.0, Measurement(-3.0, -2.0, 0.1, math.nan, 0.0, 0.0), {1: (nb1, "fresh"), 2: (nb2, "fresh")})
    assert (out.F_law, out.T_law) == (out.result.F, out.result.T) and out.T_law is not None


def test_a_servo_channels_command_error_is_one_microsecond_of_its_shorter_side():
    """ardupilot_rc.ServoChannel.command_error, ``trim - servo_min`` -> ``trim + servo_min``: with the trim low
    (1000 / 1400 / 2000) the shorter side is the lower one, 400 us: 1 / 400 of a command; with it high, 1 / 300."""
    from usvctl.core.ardupilot_rc import ServoChannel
    assert ServoChannel(1000, 2000, 1400).command_error() == 1.0 / 400
    assert ServoChannel(1000, 2000, 1700).command_error() == 1.0 / 300


def test_a_rudder_boats_rounding_bound_adds_the_rudder_servos_microsecond():
    """AutopilotSettings.rounding_bound("rudder"), ``ds + servo1.command_error()`` -> ``ds - ..``: the rudder's
    output misses by its control's rounding plus one microsecond of its servo's shorter side (both add to the
    miss). A rudder servo of +-50 us (1 / 50 of a command per microsecond) makes the steering side the larger."""
    from usvctl.core.ardupilot_rc import STEERING_HIGH, THROTTLE_HIGH
    s = AutopilotSettings.from_params({"SERVO1_MIN": 1450, "SERVO1_MAX": 1550, "SERVO1_TRIM": 1500}, "rudder")
    ds = s.steering.control_error(STEERING_HIGH) / STEERING_HIGH
    dt = s.throttle.control_error(THROTTLE_HIGH) / THROTTLE_HIGH
    assert s.servo1.command_error() == 1.0 / 50
    throttle_side = s.curve_step(dt) + s.servo3.command_error()          # no MOT_THR_MIN: no jump
    assert s.rounding_bound("rudder") >= ds + 1.0 / 50 > throttle_side + 0.005
