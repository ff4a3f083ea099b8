"""ArduPilot Rover's RC input scaling and motor mix, transcribed (pure functions, no state).

Used twice: by the SITL as the autopilot's behaviour, and by the daemon as its model of the autopilot
it commands (``usvctl.core.ardupilot_rc``), so that what it sends makes the thrust it wants.

Sources (ArduPilot master, read with the code search of this project):
- RC input, ``RC_Channel::pwm_to_angle_dz_trim`` (libraries/RC_Channel/RC_Channel.cpp): the input is
  constrained to [RCn_MIN, RCn_MAX], a dead zone of RCn_DZ around RCn_TRIM gives 0, outside it the
  value is scaled linearly to +-high with C integer (truncating) arithmetic. Rover sets the steering
  channel to an angle of SERVO_MAX = 4500, the throttle channel to 100, and both dead zones to 30
  (Rover/radio.cpp, ``set_control_channels`` / ``init_rc_in``).
- Skid steering, ``AP_MotorsUGV::output_skid_steering`` (libraries/AR_Motors/AP_MotorsUGV.cpp):
  steering / 4500 and throttle / 100 scaled to [-1, 1]; with MOT_THST_ASYM a, the lower throttle limit
  is -1/a, the best steering throttle (1 - 1/a)/2; steering is limited to its range, throttle to
  [-1/a, 1]; if throttle + |steering| (or the lower side) saturates, MOT_STR_THR_MIX >= 0.5 keeps
  steering (scaled by lerp(1/sat, 1, mix) between 0.5 and 1) and gives the throttle what is left,
  below 0.5 it keeps throttle and gives steering what is left; then left = throttle + steering,
  right = throttle - steering, negative outputs times a. Steering > 0 turns right (clockwise).
- ``AP_MotorsUGV::get_scaled_throttle``: MOT_THR_MIN offset and the MOT_THST_EXPO thrust curve.
- Regular steering, ``AP_MotorsUGV::output_regular``: in MANUAL (no steering scaling) the steering is
  reversed when the throttle is negative; steering moves even when disarmed.
- Servo output, ``SRV_Channel::pwm_from_angle`` (libraries/SRV_Channel/SRV_Channel.cpp): scaled value
  in [-high, high] to trim +- (value (max - trim) / high) truncated to an integer. Thrusters use
  high = 1000 (``setup_servo_output``), steering 4500, throttle 100.
"""

from __future__ import annotations

import math

SERVO_MAX = 4500  # ArduPilot's steering "angle" unit (centidegrees, arbitrary)


def _cdiv(a: int, b: int) -> int:
    """C integer division: truncates toward zero."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b > 0) else -q


def _constrain(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def pwm_to_control(pwm: int, radio_min: int, radio_max: int, trim: int, dead_zone: int, high: int) -> int:
    """``RC_Channel::pwm_to_angle_dz_trim``: an RC PWM to a control value in [-high, high]."""
    trim_high = trim + dead_zone
    trim_low = trim - dead_zone
    r_in = int(_constrain(int(pwm), radio_min, radio_max))
    if r_in > trim_high and radio_max != trim_high:
        return _cdiv(high * (r_in - trim_high), radio_max - trim_high)
    if r_in < trim_low and trim_low != radio_min:
        return _cdiv(high * (r_in - trim_low), trim_low - radio_min)
    return 0


def _lerp(x: float, y: float, t: float, t_lo: float, t_hi: float) -> float:
    """ArduPilot ``linear_interpolate(low_output, high_output, var_value, var_low, var_high)``."""
    if t <= t_lo:
        return x
    if t >= t_hi:
        return y
    return x + (y - x) * (t - t_lo) / (t_hi - t_lo)


def skid_mix(steering: float, throttle: float, str_thr_mix: float = 0.5,
             thrust_asymmetry: float = 1.0) -> tuple[float, float]:
    """``output_skid_steering`` (armed): steering in [-4500, 4500], throttle in [-100, 100] ->
    (left, right) motor outputs in [-1, 1]."""
    steering = _constrain(steering, -4500.0, 4500.0)
    s = steering / 4500.0
    t = throttle * 0.01
    asym = max(thrust_asymmetry, 1.0)
    lower = -1.0 / asym
    best = (1.0 + lower) * 0.5
    steering_range = (max(t, 0.0) - lower) if t < best else (1.0 - best)
    s = _constrain(s, -steering_range, steering_range)
    t = _constrain(t, lower, 1.0)
    max_output = t + abs(s)
    min_output = t - abs(s)
    saturation = max(max_output, min_output / lower)
    if saturation > 1.0:
        mix = _constrain(str_thr_mix, 0.0, 1.0)
        fair = 1.0 / saturation
        if mix >= 0.5:
            s *= _lerp(fair, 1.0, mix, 0.5, 1.0)
            t = (1.0 - abs(s)) if t >= best else (abs(s) + lower)
        else:
            t *= _lerp(fair, 1.0, 0.5 - mix, 0.0, 0.5)
            sign = 1.0 if s > 0.0 else -1.0
            s = ((1.0 - t) if t >= best else (t - lower)) * sign
    left = t + s
    right = t - s
    if right < 0.0:
        right *= asym
    if left < 0.0:
        left *= asym
    return left, right


def slew_limit(previous: float, wanted: float, most: float) -> float:
    """``AP_MotorsUGV::slew_limit_throttle``: the throttle moved from ``previous`` towards ``wanted`` by at most
    ``most`` (MOT_SLEWRATE x the loop's dt, in percent)."""
    return max(previous - most, min(previous + most, wanted))


def scaled_throttle(throttle: float, throttle_min: float = 0.0, expo: float = 0.0) -> float:
    """``get_scaled_throttle``: throttle in [-100, 100] through MOT_THR_MIN and MOT_THST_EXPO."""
    if throttle == 0.0:
        return throttle
    if throttle_min > 0:
        scale = (100.0 - throttle_min) * 0.01
        throttle = (-throttle_min if throttle < 0 else throttle_min) + throttle * scale
    if expo == 0.0 or expo > 1.0 or expo < -1.0:
        return throttle
    sign = -1.0 if throttle < 0.0 else 1.0
    pct = _constrain(throttle, -100.0, 100.0) * 0.01
    root = math.sqrt(max((1.0 - expo) * (1.0 - expo) + 4.0 * expo * abs(pct), 0.0))
    return 100.0 * sign * ((expo - 1.0) + root) / (2.0 * expo)


def esc_command(pwm: int, pwm_min: int, pwm_trim: int, pwm_max: int) -> float:
    """What an ESC or servo makes of a PWM: a command in [-1, 1] (trim = 0); 0 PWM (no pulse) is 0."""
    if pwm <= 0:
        return 0.0
    if pwm >= pwm_trim:
        c = (pwm - pwm_trim) / max(pwm_max - pwm_trim, 1)
    else:
        c = (pwm - pwm_trim) / max(pwm_trim - pwm_min, 1)
    return -1.0 if c < -1.0 else 1.0 if c > 1.0 else c


def pwm_from_angle(scaled: float, high: float, servo_min: int, servo_max: int, servo_trim: int) -> int:
    """``SRV_Channel::pwm_from_angle``: scaled value in [-high, high] to a PWM (truncated)."""
    scaled = _constrain(scaled, -high, high)
    if scaled > 0:
        return servo_trim + int(scaled * (servo_max - servo_trim) / high)
    return servo_trim - int(-scaled * (servo_trim - servo_min) / high)
