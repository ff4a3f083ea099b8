"""Thruster commands -> the RC override PWMs that make ArduPilot Rover produce them (MANUAL mode).

ArduPilot scales an RC input with ``RC_Channel::pwm_to_angle_dz_trim`` (dead zone RCn_DZ around
RCn_TRIM, then linear to +-high, truncated to an integer: steering high = 4500, throttle high = 100),
mixes skid steering in ``AP_MotorsUGV::output_skid_steering`` as left = throttle + steering, right =
throttle - steering (steering > 0 turns clockwise; negative outputs times MOT_THST_ASYM), and writes
each output as a whole-microsecond servo PWM (``SRV_Channel::pwm_from_angle``, truncated). This module
inverts that chain, and shapes the rounding of its two integer stages so that, averaged over a few
ticks, each thruster gets exactly the command the mixer asked for (``OutputShaper``). The chain itself
is ``usvctl.core.ardupilot_motors`` (shared with the SITL). Defaults are ArduPilot's parameter
defaults; with |left|, |right| <= 1, ArduPilot's own mix saturation never acts on what we send.
"""

from __future__ import annotations

from dataclasses import dataclass

from usvctl.core.ardupilot_motors import SERVO_MAX, esc_command, pwm_from_angle, pwm_to_control, scaled_throttle, skid_mix

STEERING_HIGH = SERVO_MAX
THROTTLE_HIGH = 100
SHAPING_LIMIT = 0.02   # the carried rounding residual never exceeds 2 % of full command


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


def skid_controls(left: float, right: float, thrust_asymmetry: float = 1.0) -> tuple[float, float]:
    """(steering in [-4500, 4500], throttle in [-100, 100]) for thruster commands left, right in [-1, 1]."""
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


def skid_override(left: float, right: float, steering_ch: RcChannel = RcChannel(), throttle_ch: RcChannel = RcChannel(),
                  thrust_asymmetry: float = 1.0) -> tuple[int, int]:
    """(ch1, ch3) override PWMs for twin-thruster commands (left, right) in [-1, 1]."""
    steering, throttle = skid_controls(left, right, thrust_asymmetry)
    return steering_ch.pwm_for(steering, STEERING_HIGH), throttle_ch.pwm_for(throttle, THROTTLE_HIGH)


def skid_outputs(ch1: int, ch3: int, steering_ch: RcChannel = RcChannel(), throttle_ch: RcChannel = RcChannel(),
                 thrust_asymmetry: float = 1.0) -> tuple[float, float]:
    """What ArduPilot's ESCs get from an override (ch1, ch3): (left, right) commands after every rounding."""
    left, right = skid_mix(steering_ch.control_of(ch1, STEERING_HIGH), throttle_ch.control_of(ch3, THROTTLE_HIGH),
                           thrust_asymmetry=thrust_asymmetry)
    return tuple(esc_command(pwm_from_angle(scaled_throttle(100.0 * out) * 10.0, 1000.0, 1000, 2000, 1500),
                             1000, 1500, 2000) for out in (left, right))


def rudder_outputs(ch1: int, ch3: int, steering_ch: RcChannel = RcChannel(), throttle_ch: RcChannel = RcChannel()
                   ) -> tuple[float, float]:
    """(throttle, rudder) commands the propeller and rudder get from an override, after every rounding."""
    steering = float(steering_ch.control_of(ch1, STEERING_HIGH))
    throttle = float(throttle_ch.control_of(ch3, THROTTLE_HIGH))
    if throttle < 0.0:
        steering = -steering
    thr = esc_command(pwm_from_angle(scaled_throttle(throttle), 100.0, 1000, 2000, 1500), 1000, 1500, 2000)
    rud = esc_command(pwm_from_angle(steering, STEERING_HIGH, 1000, 2000, 1500), 1000, 1500, 2000)
    return thr, -rud


class OutputShaper:
    """First-order noise shaping of ArduPilot's integer stages (controls, then servo microseconds).

    Each tick sends the override nearest to (wanted + carried residual) and carries forward the
    difference between that target and what the ESCs will really get. Without it the roundings are a
    slowly varying *bias*: a 400 N thruster pair holds F only to about 4 N and T to about 0.4 N m, which
    the laws (no integral action) turn into steady errors of dF / (m11 lambda^2) ~ 0.1 m and
    d dT / (m33 l lambda^2) ~ 0.01 rad at lambda = 0.4, l = 6 m.
    """

    def __init__(self, frame: str):
        self.frame = frame
        self.residual = (0.0, 0.0)
        self.output = (0.0, 0.0)     # what the ESCs get from the last override, after every rounding

    def override(self, c0: float, c1: float) -> tuple[int, int]:
        """(ch1, ch3) for commands (left, right) of a skid frame or (throttle, rudder) of a rudder frame."""
        t0 = max(-1.0, min(1.0, c0 + self.residual[0]))
        t1 = max(-1.0, min(1.0, c1 + self.residual[1]))
        if self.frame == "skid":
            steering, throttle = skid_controls(t0, t1)
            ch1, ch3 = RcChannel().pwm_for(steering, STEERING_HIGH), RcChannel().pwm_for(throttle, THROTTLE_HIGH)
            got = skid_outputs(ch1, ch3)
        else:
            steering, throttle = rudder_controls(t0, t1)
            ch1, ch3 = RcChannel().pwm_for(steering, STEERING_HIGH), RcChannel().pwm_for(throttle, THROTTLE_HIGH)
            got = rudder_outputs(ch1, ch3)
        clamp = lambda r: max(-SHAPING_LIMIT, min(SHAPING_LIMIT, r))  # noqa: E731
        self.residual = (clamp(t0 - got[0]), clamp(t1 - got[1]))
        self.output = got
        return ch1, ch3

    def reset(self) -> None:
        self.residual = (0.0, 0.0)
