"""Thruster commands -> the RC override PWMs that make ArduPilot Rover produce them (MANUAL mode), on an
autopilot set up as its parameters say (``AutopilotSettings``: the daemon reads them at connect).

ArduPilot scales an RC input with ``RC_Channel::pwm_to_angle_dz_trim`` (dead zone RCn_DZ around
RCn_TRIM, then linear to +-high, truncated to an integer: steering high = 4500, throttle high = 100),
limits the throttle to +-MOT_THR_MAX (``AP_MotorsUGV::set_throttle``), mixes skid steering in
``AP_MotorsUGV::output_skid_steering`` as left = throttle + steering, right = throttle - steering (steering
> 0 turns clockwise; negative outputs times MOT_THST_ASYM), shapes each output with MOT_THR_MIN and
MOT_THST_EXPO (``get_scaled_throttle``) and writes it as a whole-microsecond servo PWM in SERVOn_MIN / TRIM /
MAX (``SRV_Channel::pwm_from_angle``, truncated), to an ESC calibrated to that range. This module inverts
that chain, and shapes the rounding of its integer stages so that, averaged over a few ticks, each
thruster gets exactly the command the mixer asked for (``OutputShaper``). The chain itself is
``usvctl.core.ardupilot_motors`` (shared with the SITL). With |left|, |right| <= 1, ArduPilot's own mix
saturation never acts on what we send (beyond the rounding). What the daemon cannot drive, or does not
model (a slew rate that would filter its commands, a throttle limit below full thrust, a servo function
it does not command), is listed by ``AutopilotSettings.problems``: the daemon then refuses to arm. A slew
rate it can drive still limits large steps (a start, a brake): ``ThrottleSlew`` follows it, so that the
estimator is told what the ESCs really get (``OutputShaper.acting``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

from usvctl.core import ardupilot_params as ap
from usvctl.core.ardupilot_motors import (SERVO_MAX, esc_command, pwm_from_angle, pwm_to_control, scaled_throttle,
                                          skid_mix, slew_limit)

STEERING_HIGH = SERVO_MAX
THROTTLE_HIGH = 100
SHAPING_LIMIT = 0.02   # the carried rounding residual never exceeds 2 % of full command (more if the settings'
#                        rounding can miss by more: AutopilotSettings.rounding_bound)
SLEW_STEPS_PER_TICK = 2  # MOT_SLEWRATE must pass at least this many throttle percent per control tick (problems)
AP_LOOP_S = 0.02         # ArduPilot Rover's main loop (SCHED_LOOP_RATE 50 Hz), where the motors' slew acts

SETTING_NAMES = ("FRAME_CLASS", "RC1_MIN", "RC1_MAX", "RC1_TRIM", "RC1_DZ", "RC3_MIN", "RC3_MAX", "RC3_TRIM", "RC3_DZ",
                 "SERVO1_FUNCTION", "SERVO1_MIN", "SERVO1_MAX", "SERVO1_TRIM",
                 "SERVO3_FUNCTION", "SERVO3_MIN", "SERVO3_MAX", "SERVO3_TRIM",
                 "MOT_STR_THR_MIX", "MOT_THST_ASYM", "MOT_THST_EXPO", "MOT_THR_MIN", "MOT_THR_MAX", "MOT_SLEWRATE")


@dataclass(frozen=True)
class RcChannel:
    """An RC input channel's calibration (ArduPilot RCn_MIN, RCn_MAX, RCn_TRIM, RCn_DZ)."""

    radio_min: int = 1000
    radio_max: int = 2000
    trim: int = 1500
    dead_zone: int = 30

    def control_of(self, pwm: int, high: int) -> int:
        """The integer control ArduPilot makes of a PWM on this channel."""
        return pwm_to_control(pwm, self.radio_min, self.radio_max, self.trim, self.dead_zone, high)

    def pwm_for(self, control: float, high: int) -> int:
        """The PWM whose scaled value (pwm_to_angle_dz_trim) is nearest to control in [-high, high]."""
        control = max(-high, min(high, control))
        if control > 0:
            top = self.trim + self.dead_zone
            return min(self.radio_max, top + round(control * (self.radio_max - top) / high))
        if control < 0:
            bottom = self.trim - self.dead_zone
            return max(self.radio_min, bottom + round(control * (bottom - self.radio_min) / high))
        return self.trim

    def control_error(self, high: int) -> float:
        """The most ``control_of(pwm_for(c))`` can miss c by: half a microsecond (the rounding of ``pwm_for``)
        through the steeper side's slope, plus one integer step (the truncation of ``pwm_to_angle_dz_trim``)."""
        span = min(self.radio_max - (self.trim + self.dead_zone), (self.trim - self.dead_zone) - self.radio_min)
        return 1.0 + 0.5 * high / span if span > 0 else math.inf


@dataclass(frozen=True)
class ServoChannel:
    """An output channel's range (ArduPilot SERVOn_MIN, SERVOn_MAX, SERVOn_TRIM); the ESC or servo on it is
    calibrated to the same range (``ardupilot_motors.esc_command``)."""

    servo_min: int = 1000
    servo_max: int = 2000
    trim: int = 1500

    def command_of(self, scaled: float, high: float) -> float:
        """What the ESC or servo gets from a scaled output in [-high, high] (``SRV_Channel::pwm_from_angle``)."""
        pwm = pwm_from_angle(scaled, high, self.servo_min, self.servo_max, self.trim)
        return esc_command(pwm, self.servo_min, self.trim, self.servo_max)

    def command_error(self) -> float:
        """The most the truncation to a whole microsecond takes off a command: one microsecond of the shorter side."""
        span = min(self.servo_max - self.trim, self.trim - self.servo_min)
        return 1.0 / span if span > 0 else math.inf


def _expo_on(expo: float) -> bool:
    """``get_scaled_throttle`` skips the thrust curve when MOT_THST_EXPO is 0 or outside [-1, 1]."""
    return expo != 0.0 and -1.0 <= expo <= 1.0


def _curve(p: float, expo: float) -> float:
    """MOT_THST_EXPO's thrust curve on p in [0, 1] (``get_scaled_throttle``, one sign)."""
    if not _expo_on(expo):
        return p
    return ((expo - 1.0) + math.sqrt(max((1.0 - expo) ** 2 + 4.0 * expo * p, 0.0))) / (2.0 * expo)


def unscaled_throttle(output: float, throttle_min: float = 0.0, expo: float = 0.0) -> float:
    """The inverse of ``ardupilot_motors.scaled_throttle``: the throttle x in [-100, 100] whose scaled value is
    ``output`` (in [-100, 100]), or the nearest ArduPilot can make.

    ``get_scaled_throttle`` maps x > 0 to x' = MOT_THR_MIN + x (100 - MOT_THR_MIN) / 100, then with e =
    MOT_THST_EXPO to y = 100 f(x' / 100), f(p) = ((e - 1) + sqrt((1 - e)^2 + 4 e p)) / (2 e) (odd in x, 0 stays 0).
    Solving q = f(p) for p: 2 e q + 1 - e = sqrt((1 - e)^2 + 4 e p) (the left side is >= min(1 - e, 1 + e) >= 0
    on q in [0, 1], so this is the root taken), squared: p = (1 - e) q + e q^2 (the thrust curve f undoes). Then
    x = (100 p - MOT_THR_MIN) 100 / (100 - MOT_THR_MIN). Outputs between 0 and y0 = 100 f(MOT_THR_MIN / 100)
    exist for no x (the jump at 0 that MOT_THR_MIN is for): below y0 / 2 the answer is 0, above it a throttle
    1e-6 % above 0 (scaled to y0 and a hair)."""
    if output == 0.0:
        return 0.0
    sign = -1.0 if output < 0.0 else 1.0
    q = min(abs(output), 100.0) * 0.01
    p = (1.0 - expo) * q + expo * q * q if _expo_on(expo) else q
    if throttle_min <= 0:
        return sign * 100.0 * p
    x = (100.0 * p - throttle_min) * 100.0 / (100.0 - throttle_min)
    if x > 0.0:
        return sign * x
    y0 = 100.0 * _curve(throttle_min * 0.01, expo)
    return 0.0 if abs(output) < 0.5 * y0 else sign * 1e-6


@dataclass(frozen=True)
class AutopilotSettings:
    """The autopilot's parameters that shape what an override makes (ArduPilot's defaults, skid functions).

    ``throttle_min`` and ``throttle_max`` are the values ArduPilot flies (``AP_MotorsUGV::sanity_check_parameters``
    constrains MOT_THR_MAX to 5-100 and MOT_THR_MIN to 0-min(20, MOT_THR_MAX) and writes them back)."""

    steering: RcChannel = RcChannel()      # RC1
    throttle: RcChannel = RcChannel()      # RC3
    servo1: ServoChannel = ServoChannel()  # left thruster (skid) or rudder servo
    servo3: ServoChannel = ServoChannel()  # right thruster (skid) or propeller
    str_thr_mix: float = 0.5               # MOT_STR_THR_MIX
    thrust_asymmetry: float = 1.0          # MOT_THST_ASYM
    thrust_expo: float = 0.0               # MOT_THST_EXPO
    throttle_min: int = 0                  # MOT_THR_MIN [%]
    throttle_max: int = 100                # MOT_THR_MAX [%]
    slew_rate: float = 100.0               # MOT_SLEWRATE [%/s], 0 = no limit
    servo1_function: int = ap.SKID_FUNCTIONS[0]
    servo3_function: int = ap.SKID_FUNCTIONS[1]
    frame_class: int = ap.FRAME_BOAT

    @classmethod
    def default(cls, frame: str) -> AutopilotSettings:
        """ArduPilot's defaults on a boat set up for ``frame`` ("skid" or "rudder")."""
        return cls.from_params({}, frame)

    @classmethod
    def from_params(cls, values: Mapping[str, float], frame: str) -> AutopilotSettings:
        """Settings of parameter values by ArduPilot name (finite numbers; missing ones take the defaults of
        ``frame``, names not in SETTING_NAMES are ignored). Integer parameters are rounded, as ArduPilot
        stores them."""
        v = {**ap.defaults(frame), **{k: float(x) for k, x in values.items() if k in SETTING_NAMES}}
        bad = sorted(k for k in SETTING_NAMES if not math.isfinite(v[k]))
        if bad:
            raise ValueError(f"not finite: {', '.join(f'{k} = {v[k]}' for k in bad)}")
        i = {k: round(x) for k, x in v.items()}
        thr_max = max(5, min(100, i["MOT_THR_MAX"]))
        return cls(RcChannel(i["RC1_MIN"], i["RC1_MAX"], i["RC1_TRIM"], i["RC1_DZ"]),
                   RcChannel(i["RC3_MIN"], i["RC3_MAX"], i["RC3_TRIM"], i["RC3_DZ"]),
                   ServoChannel(i["SERVO1_MIN"], i["SERVO1_MAX"], i["SERVO1_TRIM"]),
                   ServoChannel(i["SERVO3_MIN"], i["SERVO3_MAX"], i["SERVO3_TRIM"]),
                   v["MOT_STR_THR_MIX"], v["MOT_THST_ASYM"], v["MOT_THST_EXPO"],
                   max(0, min(20, thr_max, i["MOT_THR_MIN"])), thr_max, v["MOT_SLEWRATE"],
                   i["SERVO1_FUNCTION"], i["SERVO3_FUNCTION"], i["FRAME_CLASS"])

    def params(self) -> dict[str, float]:
        """name -> value, as ArduPilot names them (for the log and the status)."""
        out: dict[str, float] = {"FRAME_CLASS": self.frame_class}
        for n, rc in ((1, self.steering), (3, self.throttle)):
            out.update({f"RC{n}_MIN": rc.radio_min, f"RC{n}_MAX": rc.radio_max, f"RC{n}_TRIM": rc.trim,
                        f"RC{n}_DZ": rc.dead_zone})
        for n, sv, fn in ((1, self.servo1, self.servo1_function), (3, self.servo3, self.servo3_function)):
            out.update({f"SERVO{n}_FUNCTION": fn, f"SERVO{n}_MIN": sv.servo_min, f"SERVO{n}_MAX": sv.servo_max,
                        f"SERVO{n}_TRIM": sv.trim})
        out.update({"MOT_STR_THR_MIX": self.str_thr_mix, "MOT_THST_ASYM": self.thrust_asymmetry,
                    "MOT_THST_EXPO": self.thrust_expo, "MOT_THR_MIN": self.throttle_min,
                    "MOT_THR_MAX": self.throttle_max, "MOT_SLEWRATE": self.slew_rate})
        return {k: out[k] for k in SETTING_NAMES}

    # ---- what the daemon cannot drive ---------------------------------------------------------------------
    def problems(self, frame: str, rate_hz: float) -> list[str]:
        """Why a daemon commanding a ``frame`` boat ("skid" or "rudder") at ``rate_hz`` cannot drive this
        autopilot, each naming the parameter and its value; empty if it can.

        - FRAME_CLASS other than 2 (Boat), SERVO1 / SERVO3_FUNCTION other than the frame's (73 / 74 ThrottleLeft /
          Right for skid, 26 / 70 GroundSteering / Throttle for a rudder): the overrides would drive something else.
        - MOT_THR_MAX < 100: ArduPilot clips the throttle the daemon's mixer counts on (its thrust limits are the
          fleet file's ``actuators``); lower those instead.
        - 0 < MOT_SLEWRATE < ``slew_steps`` % x rate_hz: the shaper's exact mean rests on each tick's throttle
          being in force for the tick. Holding a command (or one changing as slowly as in steady flight) it
          moves ArduPilot's integer throttle by at most ``slew_steps`` whole percent a tick: 2 on a fine
          calibration (40 %/s at 20 Hz), more where the dither is coarse (MOT_THR_MIN's jump: 19 on the issue's
          example, 380 %/s). A slew rate that passes that in a control period never acts on such commands; a
          slower one filters the dither into a bias again (5-7 cm of formation error in the SITL at 100 %/s on
          the issue's example) and lags every change the laws ask for, which they do not model. Large steps
          (the start, a change of shape) are slew limited at any rate below 200 % x rate_hz; the laws recover
          from those as from saturation.
        - an RC calibration with no range on one side of the dead zone (RCn_MIN >= RCn_TRIM - RCn_DZ,
          RCn_TRIM + RCn_DZ >= RCn_MAX, RCn_DZ < 0), a servo range with none on one side (SERVOn_MIN >= SERVOn_TRIM
          or SERVOn_TRIM >= SERVOn_MAX): some commands cannot be sent, or reach no ESC.
        """
        out = []
        if self.frame_class != ap.FRAME_BOAT:
            out.append(f"FRAME_CLASS is {self.frame_class} ({ap.FRAME_CLASSES.get(self.frame_class, 'unknown')}), "
                       f"the daemon drives a Boat ({ap.FRAME_BOAT})")
        wanted = ap.SKID_FUNCTIONS if frame == "skid" else ap.RUDDER_FUNCTIONS
        for n, got, want in ((1, self.servo1_function, wanted[0]), (3, self.servo3_function, wanted[1])):
            if got != want:
                out.append(f"SERVO{n}_FUNCTION is {got} ({ap.FUNCTION_NAMES.get(got, 'other')}), a {frame} boat "
                           f"needs {want} ({ap.FUNCTION_NAMES[want]})")
        if self.throttle_max < 100:
            out.append(f"MOT_THR_MAX is {self.throttle_max} %: the daemon needs 100 (set the thrust limits in the "
                       f"fleet file's actuators instead)")
        least = self.slew_steps(frame) * rate_hz
        if 0 < self.slew_rate < least:
            out.append(f"MOT_SLEWRATE is {self.slew_rate:g} %/s: at {rate_hz:g} Hz on this calibration the daemon "
                       f"needs 0 (off) or >= {least:g} %/s")
        for n, rc in ((1, self.steering), (3, self.throttle)):
            if rc.dead_zone < 0:
                out.append(f"RC{n}_DZ is {rc.dead_zone}: must be >= 0")
            if rc.radio_min >= rc.trim - rc.dead_zone:
                out.append(f"RC{n}_MIN {rc.radio_min} >= RC{n}_TRIM - RC{n}_DZ ({rc.trim} - {rc.dead_zone}): "
                           f"no range below the dead zone")
            if rc.trim + rc.dead_zone >= rc.radio_max:
                out.append(f"RC{n}_TRIM + RC{n}_DZ ({rc.trim} + {rc.dead_zone}) >= RC{n}_MAX {rc.radio_max}: "
                           f"no range above the dead zone")
        for n, sv in ((1, self.servo1), (3, self.servo3)):
            if not sv.servo_min < sv.trim < sv.servo_max:
                out.append(f"SERVO{n}_MIN {sv.servo_min}, SERVO{n}_TRIM {sv.trim}, SERVO{n}_MAX {sv.servo_max}: "
                           f"the trim must lie strictly between min and max")
        return out

    def slew_steps(self, frame: str) -> int:
        """The most whole throttle percent the shaper moves ArduPilot's throttle from one tick to the next while it
        holds a command: its residual stays within ``limit`` (SHAPING_LIMIT or the rounding bound), so the two
        thrusters' targets move by less than 2 limit a tick and their mean, the throttle, by about half of that
        through the inverse chain; 100 x limit whole percent (at least SLEW_STEPS_PER_TICK) bounds what the
        shaper does over every calibration tried (tests/links/test_autopilot_settings.py checks it)."""
        limit = max(SHAPING_LIMIT, self.rounding_bound(frame))
        if not math.isfinite(limit):     # a calibration with no range: nothing to shape (``problems`` says so)
            return 0
        return max(SLEW_STEPS_PER_TICK, math.ceil(round(100.0 * limit, 6)))

    # ---- the thrust chain -----------------------------------------------------------------------------------
    @property
    def linear_throttle(self) -> bool:
        """``get_scaled_throttle`` is the identity (MOT_THR_MIN 0 and no thrust curve)."""
        return self.throttle_min <= 0 and not _expo_on(self.thrust_expo)

    def motor_for(self, command: float) -> float:
        """The motor output in [-1, 1] that ``get_scaled_throttle`` turns into the ESC command ``command``."""
        if self.linear_throttle:
            return command
        return 0.01 * unscaled_throttle(100.0 * command, self.throttle_min, self.thrust_expo)

    def scaled(self, throttle: float) -> float:
        """``get_scaled_throttle`` of a throttle in [-100, 100] with these settings."""
        return scaled_throttle(throttle, self.throttle_min, self.thrust_expo)

    def curve_step(self, delta: float) -> float:
        """The most an ESC command changes when a motor output (in [-1, 1]) moves by ``delta`` on one side of 0:
        MOT_THR_MIN scales the move by (100 - MOT_THR_MIN) / 100; the thrust curve f is concave for e > 0
        (steepest at its lowest point, p0 = MOT_THR_MIN / 100) and convex for e < 0 (steepest at p = 1)."""
        d = delta * (100.0 - self.throttle_min) * 0.01
        e, p0 = self.thrust_expo, self.throttle_min * 0.01
        if not _expo_on(e):
            return d
        if e > 0:
            return _curve(min(1.0, p0 + d), e) - _curve(p0, e)
        return 1.0 - _curve(max(0.0, 1.0 - d), e)

    def rounding_bound(self, frame: str) -> float:
        """The most one override's outputs can miss the commands it was made for, inside [-1, 1]^2 away from the
        mix's saturation: each integer control misses its real value by ``RcChannel.control_error`` (dt throttle,
        ds steering units); a skid output by dt / 100 + ds / 4500 before the asymmetry and MOT_THST_ASYM times
        that after it; through the thrust curve by ``curve_step`` of that; with MOT_THR_MIN > 0 an output near 0
        can land on either side of the jump at 0 (2 y0 more); and the servo stage truncates one microsecond."""
        dt = self.throttle.control_error(THROTTLE_HIGH) / THROTTLE_HIGH
        ds = self.steering.control_error(STEERING_HIGH) / STEERING_HIGH
        jump = 2.0 * _curve(self.throttle_min * 0.01, self.thrust_expo) if self.throttle_min > 0 else 0.0
        if frame == "skid":
            servo = max(self.servo1.command_error(), self.servo3.command_error())
            return self.curve_step(max(self.thrust_asymmetry, 1.0) * (dt + ds)) + jump + servo
        return max(self.curve_step(dt) + jump + self.servo3.command_error(), ds + self.servo1.command_error())


SKID_DEFAULTS = AutopilotSettings.default("skid")
RUDDER_DEFAULTS = AutopilotSettings.default("rudder")


def skid_controls(left: float, right: float, thrust_asymmetry: float = 1.0) -> tuple[float, float]:
    """(steering in [-4500, 4500], throttle in [-100, 100]) for motor outputs left, right in [-1, 1]."""
    a = max(thrust_asymmetry, 1.0)
    pre_left = left if left >= 0 else left / a   # ArduPilot multiplies negative outputs by a
    pre_right = right if right >= 0 else right / a
    return 0.5 * (pre_left - pre_right) * STEERING_HIGH, 0.5 * (pre_left + pre_right) * THROTTLE_HIGH


def rudder_controls(throttle: float, rudder: float) -> tuple[float, float]:
    """(steering, throttle) controls for a propeller command and a rudder command in [-1, 1].

    The core's rudder > 0 turns counter-clockwise (port); ArduPilot's steering > 0 turns clockwise, hence
    the sign. ArduPilot reverses steering when the throttle is negative (``output_regular``): so does this.
    """
    steering = -rudder if throttle >= 0 else rudder
    return steering * STEERING_HIGH, throttle * THROTTLE_HIGH


def skid_override(left: float, right: float, settings: AutopilotSettings = SKID_DEFAULTS, *,
                  thrust_asymmetry: float | None = None) -> tuple[int, int]:
    """(ch1, ch3) override PWMs that give the ESCs the commands (left, right) in [-1, 1] (``thrust_asymmetry``,
    if given, replaces the settings' MOT_THST_ASYM)."""
    s = settings if thrust_asymmetry is None else replace(settings, thrust_asymmetry=thrust_asymmetry)
    steering, throttle = skid_controls(s.motor_for(left), s.motor_for(right), s.thrust_asymmetry)
    return s.steering.pwm_for(steering, STEERING_HIGH), s.throttle.pwm_for(throttle, THROTTLE_HIGH)


def controls_of(ch1: int, ch3: int, settings: AutopilotSettings) -> tuple[float, float]:
    """(steering, throttle) ArduPilot makes of an override (ch1, ch3): its integer controls, the throttle
    limited to +-MOT_THR_MAX (before the slew, ``ThrottleSlew``)."""
    s = settings
    return (float(s.steering.control_of(ch1, STEERING_HIGH)),
            float(max(-s.throttle_max, min(s.throttle_max, s.throttle.control_of(ch3, THROTTLE_HIGH)))))


def skid_escs(steering: float, throttle: float, s: AutopilotSettings) -> tuple[float, float]:
    """(left, right) ESC commands of a skid frame from ArduPilot's (steering, throttle): mix, MOT_THR_MIN /
    MOT_THST_EXPO, the servo's whole microseconds."""
    left, right = skid_mix(steering, throttle, str_thr_mix=s.str_thr_mix, thrust_asymmetry=s.thrust_asymmetry)
    return (s.servo1.command_of(s.scaled(100.0 * left) * 10.0, 1000.0),
            s.servo3.command_of(s.scaled(100.0 * right) * 10.0, 1000.0))


def skid_outputs(ch1: int, ch3: int, settings: AutopilotSettings = SKID_DEFAULTS, *,
                 thrust_asymmetry: float | None = None) -> tuple[float, float]:
    """What ArduPilot's ESCs get from an override (ch1, ch3): (left, right) commands after every rounding."""
    s = settings if thrust_asymmetry is None else replace(settings, thrust_asymmetry=thrust_asymmetry)
    return skid_escs(*controls_of(ch1, ch3, s), s)


def rudder_override(throttle: float, rudder: float, settings: AutopilotSettings = RUDDER_DEFAULTS) -> tuple[int, int]:
    """(ch1, ch3) override PWMs that give the propeller and the rudder the commands (throttle, rudder) in [-1, 1]."""
    steering, thr = rudder_controls(settings.motor_for(throttle), rudder)
    return settings.steering.pwm_for(steering, STEERING_HIGH), settings.throttle.pwm_for(thr, THROTTLE_HIGH)


def rudder_escs(steering: float, throttle: float, s: AutopilotSettings) -> tuple[float, float]:
    """(throttle, rudder) commands of the propeller and the rudder from ArduPilot's (steering, throttle)."""
    if throttle < 0.0:
        steering = -steering
    thr = s.servo3.command_of(s.scaled(throttle), 100.0)
    rud = s.servo1.command_of(steering, STEERING_HIGH)
    return thr, -rud


def rudder_outputs(ch1: int, ch3: int, settings: AutopilotSettings = RUDDER_DEFAULTS) -> tuple[float, float]:
    """(throttle, rudder) commands the propeller and rudder get from an override, after every rounding."""
    return rudder_escs(*controls_of(ch1, ch3, settings), settings)


class ThrottleSlew:
    """ArduPilot Rover's throttle slew (``AP_MotorsUGV::slew_limit_throttle``, MOT_SLEWRATE %/s of the throttle's
    range, 0 = none; ``sitl.autopilot``): at each loop of the autopilot (AP_LOOP_S) the throttle moves towards the
    one asked by at most rate x AP_LOOP_S, from 0 at arming; steering is not slewed. The laws do not model it (a
    large step, a start or a brake, is slew limited as a saturation would limit it), but the estimator must be
    told what the ESCs really get: told the step at once, it reads the slower response as water, a current and
    a force (0.12 m/s of current from one hard brake in still water, 0.0004 m/s told the slew:
    ``tests/test_throttle_slew.py``)."""

    def __init__(self, rate_pct_s: float):
        self.rate = float(rate_pct_s)
        self.reset()

    def reset(self) -> None:
        """Disarmed, or neutral sent: the throttle at 0, nothing asked."""
        self.throttle, self.wanted, self.t = 0.0, 0.0, math.nan

    def mean_over(self, t: float, wanted: float, period: float) -> float:
        """The mean throttle [%] over the autopilot loops of [t, t + period) once ``wanted`` is asked at t (fleet
        time; the throttle the previous one left is carried to t first, at the rate)."""
        if self.rate <= 0.0:
            self.throttle, self.wanted, self.t = wanted, wanted, t
            return wanted
        if math.isfinite(self.t) and t > self.t:
            self.throttle = slew_limit(self.throttle, self.wanted, self.rate * (t - self.t))
        self.t, self.wanted = t, wanted
        step, th, total = self.rate * AP_LOOP_S, self.throttle, 0.0
        loops = max(1, round(period / AP_LOOP_S))
        for _ in range(loops):
            th = slew_limit(th, wanted, step)
            total += th
        return total / loops


class OutputShaper:
    """First-order noise shaping of ArduPilot's integer stages (controls, then servo microseconds).

    Each tick sends the override nearest to (wanted + carried residual) and carries forward the
    difference between that target and what the ESCs will really get. Without it the roundings are a
    slowly varying *bias*: a 400 N thruster pair holds F only to about 4 N and T to about 0.4 N m, which
    the laws (no integral action) turn into steady errors of dF / (m11 lambda^2) ~ 0.1 m and
    d dT / (m33 l lambda^2) ~ 0.01 rad at lambda = 0.4, l = 6 m. The residual is clamped to ``limit``:
    SHAPING_LIMIT, or the settings' ``rounding_bound`` where that is larger (a coarse calibration, a
    thrust curve, the jump of MOT_THR_MIN), so that the clamp never cuts the rounding it shapes.

    On a coarse calibration (``fine`` False: a rounding bound above SHAPING_LIMIT, as MOT_THR_MIN's jump makes
    it, 0.19 on the issue's example) the dither is as large, and two things that are negligible on ArduPilot's
    defaults (dither 0.014) bias the mean the laws feel; the shaper then takes both into account:
    - time: overrides are not all in force equally long (a 20 Hz daemon on a 50 Hz autopilot ticks on telemetry
      60 and 40 ms apart). With E = integral of (wanted - got) dt and T the period, the target is wanted + E / T,
      and an override in force for held x T adds (wanted - got) held T to E: in residual form
      r_k = miss_k held + r_(k-1) (1 - held), miss_k = target_k - got_k (held = 1 is the untimed rule; |1 - held|
      < 1 keeps it stable: held is taken in [0, 2]). |r| <= held |miss| / (1 - |1 - held|) then: twice the miss
      for |held - 1| <= 1/3, so the clamp is 2 limit here. Untimed, the time mean misses by up to |held - 1| times
      the dither: 0.2 x 0.19, measured 0.01.
    - thrust: a dither across 0 of a thruster whose reverse thrust differs from its forward thrust (the fleet
      file's thrust curve, 400 / 200 N) has the right mean command but not the right mean thrust (+y0 and -y0
      alternating: 0 on average, +8 N of thrust for y0 = 0.079). Given the actuators' curves, the shaper shapes
      u = thrust / max_forward instead: target u = wanted u + residual, the command sent is the curve's inverse
      of it, the residual is target u - u of what the ESC gets (its clamp scaled by the curve's steepest slope).
    On a fine calibration the shaper is exactly the untimed command-space one it always was.
    """

    def __init__(self, frame: str, settings: AutopilotSettings | None = None, curves: tuple | None = None):
        """``curves``: the two outputs' ``core.mixer.ThrustCurve`` (None for one that is not a thruster: a rudder),
        used on a coarse calibration only."""
        self.frame = frame
        self.settings = settings if settings is not None else AutopilotSettings.default(frame)
        self.limit = max(SHAPING_LIMIT, self.settings.rounding_bound(frame))
        self.fine = self.limit <= SHAPING_LIMIT
        self.curves = (None, None) if self.fine or curves is None else tuple(curves)
        self._lims = tuple(2.0 * self.limit * _steepest(c) for c in self.curves)   # residual bounds, thrust space
        self.residual = (0.0, 0.0)
        self.output = (0.0, 0.0)     # what the ESCs get from the last override, after every rounding
        self._miss = (0.0, 0.0)      # target - got of the last override (coarse: in thrust space)
        self._carried = (0.0, 0.0)   # the residual the last override's target carried
        self.slew = ThrottleSlew(self.settings.slew_rate)   # the autopilot's throttle, from 0 at arming
        self._sent = None            # (ch1, ch3) of the last override

    def override(self, c0: float, c1: float, held: float | None = None) -> tuple[int, int]:
        """(ch1, ch3) for commands (left, right) of a skid frame or (throttle, rudder) of a rudder frame;
        ``held``: how long the previous override was in force, in periods (None: one; ignored when ``fine``)."""
        if self.fine:
            return self._override(c0, c1)
        lims = self._lims
        if held is not None and held != 1.0:
            h = max(0.0, min(2.0, held))
            self.residual = tuple(_clamp(m * h + r * (1.0 - h), lim)
                                  for m, r, lim in zip(self._miss, self._carried, lims))
        wanted = [_u(curve, c) for curve, c in zip(self.curves, (c0, c1))]
        tu = [min(_u(curve, 1.0), max(_u(curve, -1.0), w + r))
              for curve, w, r in zip(self.curves, wanted, self.residual)]
        t0, t1 = (_command(curve, u) for curve, u in zip(self.curves, tu))
        ch1, ch3, got = self._chain(t0, t1)
        self._carried = self.residual
        self._miss = tuple(u - _u(curve, g) for curve, u, g in zip(self.curves, tu, got))
        self.residual = tuple(_clamp(m, lim) for m, lim in zip(self._miss, lims))
        self.output = got
        return ch1, ch3

    def _override(self, c0: float, c1: float) -> tuple[int, int]:
        """The untimed command-space shaper (a fine calibration)."""
        t0 = max(-1.0, min(1.0, c0 + self.residual[0]))
        t1 = max(-1.0, min(1.0, c1 + self.residual[1]))
        ch1, ch3, got = self._chain(t0, t1)
        self.residual = (_clamp(t0 - got[0], self.limit), _clamp(t1 - got[1], self.limit))
        self.output = got
        return ch1, ch3

    def _chain(self, t0: float, t1: float) -> tuple[int, int, tuple[float, float]]:
        s = self.settings
        if self.frame == "skid":
            ch1, ch3 = skid_override(t0, t1, s)
            self._sent = (ch1, ch3)
            return ch1, ch3, skid_outputs(ch1, ch3, s)
        ch1, ch3 = rudder_override(t0, t1, s)
        self._sent = (ch1, ch3)
        return ch1, ch3, rudder_outputs(ch1, ch3, s)

    def acting(self, t: float, period: float) -> tuple[float, float]:
        """What the ESCs get on average over the control period from fleet time t, when the last override
        went out at t: ``output`` with the throttle through the autopilot's slew (``ThrottleSlew``). That is what
        the estimator is told acts on the water; equal to ``output`` once the throttle has reached what was
        asked."""
        if self._sent is None:
            return self.output
        steering, throttle = controls_of(*self._sent, self.settings)
        mean = self.slew.mean_over(t, throttle, period)
        if mean == throttle:
            return self.output
        escs = skid_escs if self.frame == "skid" else rudder_escs
        return escs(steering, mean, self.settings)

    def reset(self) -> None:
        self.residual = self._miss = self._carried = (0.0, 0.0)


def _clamp(x: float, lim: float) -> float:
    return max(-lim, min(lim, x))


def _u(curve, c: float) -> float:
    """Thrust over forward thrust of a command (the command itself without a curve)."""
    return c if curve is None else curve.thrust(c) / curve.max_forward


def _command(curve, u: float) -> float:
    return u if curve is None else curve.command(u * curve.max_forward)[0]


def _steepest(curve) -> float:
    """The largest slope of u against the command on [-1, 1]: reverse over forward thrust (2 x that, quadratic)."""
    if curve is None:
        return 1.0
    return (1.0 if curve.kind == "linear" else 2.0) * max(1.0, curve.max_reverse / curve.max_forward)
