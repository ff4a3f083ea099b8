"""Thruster commands -> the RC override PWMs that make ArduPilot Rover produce them (MANUAL mode).

ArduPilot scales an RC input with ``RC_Channel::pwm_to_angle_dz_trim`` (dead zone RCn_DZ around
RCn_TRIM, then linear to +-high, truncated to an integer: steering high = 4500, throttle high = 100) and
mixes skid steering in ``AP_MotorsUGV::output_skid_steering`` as left = throttle + steering, right =
throttle - steering (steering > 0 turns clockwise), negative outputs multiplied by MOT_THST_ASYM. This
module inverts that chain, so that each thruster gets the normalised command the mixer asked for
(within the 1 % throttle and 1/4500 steering resolution of the integer controls). With |left|, |right| <= 1,
|throttle| + |steering| <= 1, so ArduPilot's own saturation handling never acts on what we send.
The SITL's ``sitl.motors_ugv`` is the forward chain; a test runs the two back to back.
"""

from __future__ import annotations

from dataclasses import dataclass

STEERING_HIGH = 4500
THROTTLE_HIGH = 100


@dataclass(frozen=True)
class RcChannel:
    """An RC input channel's calibration (ArduPilot RCn_MIN, RCn_MAX, RCn_TRIM, RCn_DZ)."""

    radio_min: int = 1000
    radio_max: int = 2000
    trim: int = 1500
    dead_zone: int = 30

    def control_of(self, pwm: int, high: int) -> int:
        """ArduPilot's ``RC_Channel::pwm_to_angle_dz_trim``: the integer control a PWM gives (C truncation)."""
        top, bottom = self.trim + self.dead_zone, self.trim - self.dead_zone
        r = min(max(int(pwm), self.radio_min), self.radio_max)
        if r > top and self.radio_max != top:
            return int(high * (r - top) / (self.radio_max - top))
        if r < bottom and bottom != self.radio_min:
            return int(high * (r - bottom) / (bottom - self.radio_min))
        return 0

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
    throttle = 0.5 * (pre_left + pre_right)
    steering = 0.5 * (pre_left - pre_right)
    return steering * STEERING_HIGH, throttle * THROTTLE_HIGH


class ErrorFeedback:
    """First-order noise shaping of ArduPilot's integer controls (1 % throttle, 1/4500 steering).

    Each tick sends the PWM nearest to (wanted + carried residual) and carries what the autopilot will
    really apply minus that forward, so that over a few ticks the mean control equals the wanted one.
    Without it a 400 N thruster pair holds F only to about 4 N, which the l-l / l-psi laws (no integral
    action) turn into a steady distance error of dF / (m11 lambda^2), about 0.1 m at lambda = 0.4.
    """

    def __init__(self, channel: RcChannel, high: int):
        self.channel, self.high, self.residual = channel, high, 0.0

    def pwm(self, control: float) -> int:
        target = max(-self.high, min(self.high, control + self.residual))
        pwm = self.channel.pwm_for(target, self.high)
        self.residual = max(-1.0 * self.high / 50, min(self.high / 50, target - self.channel.control_of(pwm, self.high)))
        return pwm

    def reset(self) -> None:
        self.residual = 0.0


def skid_override(left: float, right: float, steering_ch: RcChannel = RcChannel(), throttle_ch: RcChannel = RcChannel(),
                  thrust_asymmetry: float = 1.0) -> tuple[int, int]:
    """(ch1, ch3) override PWMs for twin-thruster commands (left, right) in [-1, 1]."""
    steering, throttle = skid_controls(left, right, thrust_asymmetry)
    return steering_ch.pwm_for(steering, STEERING_HIGH), throttle_ch.pwm_for(throttle, THROTTLE_HIGH)


def rudder_controls(throttle: float, rudder: float) -> tuple[float, float]:
    """(steering, throttle) controls for a propeller command and a rudder command in [-1, 1].

    The core's rudder > 0 turns counter-clockwise (port); ArduPilot's steering > 0 turns clockwise, hence
    the sign. ArduPilot reverses steering when the throttle is negative (``output_regular``): so does this.
    """
    steering = -rudder if throttle >= 0 else rudder
    return steering * STEERING_HIGH, throttle * THROTTLE_HIGH


def rudder_override(throttle: float, rudder: float, steering_ch: RcChannel = RcChannel(),
                    throttle_ch: RcChannel = RcChannel()) -> tuple[int, int]:
    """(ch1, ch3) for a propeller command and a rudder command in [-1, 1]."""
    steering, thr = rudder_controls(throttle, rudder)
    return steering_ch.pwm_for(steering, STEERING_HIGH), throttle_ch.pwm_for(thr, THROTTLE_HIGH)
