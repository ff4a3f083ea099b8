"""One boat's ArduPilot Rover logic: mode, arming, RC input (override), motor outputs as PWM.

Modes: ArduPilot Rover's numbers (Rover/mode.h ``enum class Number``), from pymavlink's
``mode_mapping_rover`` (MANUAL = 0, HOLD = 4, ...). This simulator flies MANUAL and HOLD; other modes are
refused (MAV_RESULT_FAILED). INITIAL_MODE is 0 (MANUAL), the boat starts disarmed.

- MANUAL (Rover/mode_manual.cpp): steering and throttle are the RC inputs of channels 1 and 3 scaled
  by ``motors_ugv.pwm_to_control`` (4500 and 100). HOLD (mode_hold.cpp): throttle 0 and steering 0,
  "boats will drift".
- RC input: there is no radio, so a channel reads its trim unless a GCS override is active.
  Override semantics (libraries/RC_Channel/RC_Channel.cpp ``set_override`` / ``has_override``): a
  value > 0 stays in force for RC_OVERRIDE_TIME seconds after the last override message (0 disables
  overrides, -1 never times out); 0 releases the channel; 65535 (UINT16_MAX) leaves it unchanged.
- Motors (AP_MotorsUGV::output): disarmed means throttle 0 and thrusters at trim (or no pulse with
  MOT_SAFE_DISARM = 1); the throttle is limited to +-MOT_THR_MAX and slew limited by MOT_SLEWRATE %/s;
  then skid or regular output as in ``sitl.motors_ugv``.
"""

from __future__ import annotations

from usvctl.core import ardupilot_motors as mu
from sitl.mav import ROVER_MODES
from sitl.params import Params
from usvctl.core.ardupilot_motors import esc_command

MANUAL, HOLD = ROVER_MODES["MANUAL"], ROVER_MODES["HOLD"]
SUPPORTED_MODES = (MANUAL, HOLD)
N_RC = 18
N_SERVO = 16


class Autopilot:
    def __init__(self, params: Params, frame: str):
        self.params = params
        self.frame = frame
        self.armed = False
        self.mode = int(params["INITIAL_MODE"])
        self.override = [0] * N_RC          # PWM per channel, 0 = none
        self.override_t = [0] * N_RC        # time of the last override [us]
        self.steering = 0.0                 # -4500..4500, positive = right
        self.throttle = 0.0                 # -100..100
        self._throttle_prev = 0.0
        self.servo = [0] * N_SERVO
        self._pv = -1
        self._refresh()
        self._set_disarmed_outputs()
        self._command = self._esc_command()

    # -- parameters, cached per parameter version --------------------------------------------------
    def _refresh(self) -> None:
        p = self.params
        self._pv = p.version
        self._rc = {ch: (int(p[f"RC{ch}_MIN"]), int(p[f"RC{ch}_MAX"]), int(p[f"RC{ch}_TRIM"]), int(p[f"RC{ch}_DZ"]))
                    for ch in (1, 3)}
        self._srv = {ch: (int(p[f"SERVO{ch}_MIN"]), int(p[f"SERVO{ch}_MAX"]), int(p[f"SERVO{ch}_TRIM"]))
                     for ch in (1, 3)}
        t = p["RC_OVERRIDE_TIME"]
        self._ovr_timeout_us = None if t < 0 else int(round(t * 1e6))   # None = never times out
        self._thr_max, self._slew = p["MOT_THR_MAX"], p["MOT_SLEWRATE"]
        self._mix, self._asym = p["MOT_STR_THR_MIX"], p["MOT_THST_ASYM"]
        self._thr_min, self._expo = p["MOT_THR_MIN"], p["MOT_THST_EXPO"]
        self._safe_disarm = p["MOT_SAFE_DISARM"] >= 1
        self._key = None

    # -- RC input ---------------------------------------------------------------------------------
    def override_active(self, ch: int, now_us: int) -> bool:
        if self._pv != self.params.version:
            self._refresh()
        v = self.override[ch - 1]
        timeout = self._ovr_timeout_us
        if v == 0 or timeout == 0:
            return False
        return timeout is None or (now_us - self.override_t[ch - 1]) < timeout

    def set_override(self, ch: int, value: int, now_us: int) -> None:
        self.override[ch - 1] = value
        self.override_t[ch - 1] = now_us

    def rc_in(self, ch: int, now_us: int) -> int:
        if self.override_active(ch, now_us):
            return self.override[ch - 1]
        if ch in (1, 3):
            return self._rc[ch][2]
        return 1500

    def _control(self, pwm: int, ch: int, high: int) -> int:
        lo, hi, trim, dz = self._rc[ch]
        return mu.pwm_to_control(pwm, lo, hi, trim, dz, high)

    # -- mode and arming ----------------------------------------------------------------------------
    def set_mode(self, mode: int) -> bool:
        if mode not in SUPPORTED_MODES:
            return False
        self.mode = mode
        return True

    def arm(self, on: bool) -> bool:
        self.armed = bool(on)
        if not on:
            self.throttle = self._throttle_prev = 0.0
        self._key = None
        return True

    # -- outputs ------------------------------------------------------------------------------------
    def _servo_pwm(self, ch: int, scaled: float, high: float) -> int:
        lo, hi, trim = self._srv[ch]
        return mu.pwm_from_angle(scaled, high, lo, hi, trim)

    def _set_disarmed_outputs(self) -> None:
        if self._pv != self.params.version:
            self._refresh()
        for ch in ((1, 3) if self.frame == "skid" else (3,)):
            self.servo[ch - 1] = 0 if self._safe_disarm else self._srv[ch][2]

    def update(self, now_us: int, dt: float) -> None:
        """One motors cycle at simulated time now_us: RC input -> mode -> mix -> servo PWM.

        The outputs are a function of (mode, armed, RC inputs, parameters) once the throttle slew has
        settled, so an unchanged key skips the recomputation (the result would be identical)."""
        if self._pv != self.params.version:
            self._refresh()
        rc1, rc3 = self.rc_in(1, now_us), self.rc_in(3, now_us)
        key = (self.mode, self.armed, rc1, rc3)
        if key == self._key:
            return
        if self.mode == MANUAL:
            steering, throttle = float(self._control(rc1, 1, mu.SERVO_MAX)), float(self._control(rc3, 3, 100))
        else:  # HOLD
            steering, throttle = 0.0, 0.0
        throttle = max(-self._thr_max, min(self._thr_max, throttle)) if self.armed else 0.0
        wanted = throttle
        if self._slew > 0:
            throttle = mu.slew_limit(self._throttle_prev, throttle, self._slew * dt)
        self._throttle_prev = throttle
        self._key = key if throttle == wanted else None
        self.steering, self.throttle = steering, throttle
        thr_min, expo = self._thr_min, self._expo
        if self.frame == "skid":
            if not self.armed:
                self._set_disarmed_outputs()
            else:
                left, right = mu.skid_mix(steering, throttle, self._mix, self._asym)
                self.servo[0] = self._servo_pwm(1, mu.scaled_throttle(100.0 * left, thr_min, expo) * 10.0, 1000.0)
                self.servo[2] = self._servo_pwm(3, mu.scaled_throttle(100.0 * right, thr_min, expo) * 10.0, 1000.0)
        else:
            if self.armed:
                if throttle < 0.0:  # output_regular without steering scaling: reverse when backing up
                    steering = -steering
                self.servo[2] = self._servo_pwm(3, mu.scaled_throttle(throttle, thr_min, expo), 100.0)
            else:
                self._set_disarmed_outputs()
            self.servo[0] = self._servo_pwm(1, steering, mu.SERVO_MAX)  # steering always moves
        self._command = self._esc_command()

    def actuator_command(self) -> tuple[float, float]:
        """What the hull's ESCs / servo make of the PWM: skid (left, right); rudder (throttle, rudder),
        rudder in the core sense (positive = counter-clockwise torque, i.e. ArduPilot steering left)."""
        return self._command

    def _esc_command(self) -> tuple[float, float]:
        def esc(ch: int) -> float:
            lo, hi, trim = self._srv[ch]
            return esc_command(self.servo[ch - 1], lo, trim, hi)

        if self.frame == "skid":
            return esc(1), esc(3)
        return esc(3), -esc(1)
