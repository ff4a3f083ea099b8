"""Telemetry as ArduPilot Rover sends it: message builders and the per-boat stream scheduler.

Units and frames on the wire: NED, yaw clockwise from North in [-pi, pi), body FRD (yawspeed =
-r of the core), lat/lon in 1e-7 degrees, altitude in mm, velocities in cm/s, headings in
centidegrees [0, 36000). Conversions go through ``usvctl.core.frames``; geodetic positions through
pymap3d (``sitl.geo``).

LOCAL_POSITION_NED is relative to each boat's own EKF origin, as on a real autopilot: here its start
position (sent as GPS_GLOBAL_ORIGIN / HOME_POSITION on MAV_CMD_REQUEST_MESSAGE). A client that wants a
fleet frame must use GLOBAL_POSITION_INT and its own origin, exactly as on real boats.

Default rates: ArduPilot Rover's SRn_* stream defaults are all 1 Hz
(libraries/GCS_MAVLink/GCS_MAVLink_Parameters.cpp, AP_MAV_DEFAULT_STREAM_RATE_* for
APM_BUILD_Rover); HEARTBEAT is 1 Hz. Stream membership follows GCS_Common.cpp ``STREAM_*_msgs``:
EXTENDED_STATUS (2) = SYS_STATUS, GPS_RAW_INT; RC_CHANNELS (3) = SERVO_OUTPUT_RAW, RC_CHANNELS;
POSITION (6) = GLOBAL_POSITION_INT, LOCAL_POSITION_NED; EXTRA1 (10) = ATTITUDE; EXTRA2 (11) =
VFR_HUD; EXTRA3 (12) = SYSTEM_TIME. REQUEST_DATA_STREAM sets a group (0 = all), MAV_CMD_SET_MESSAGE_
INTERVAL one message (-1 off, 0 default); every rate is capped at 50 Hz and at the physics rate.
"""

from __future__ import annotations

import math

import numpy as np

from usvctl.core import frames

from sitl import autopilot as apm
from sitl.mav import mavlink as m

MAX_RATE_HZ = 50.0
DEFAULT_INTERVAL_US = 1_000_000

STREAM_GROUPS = {
    m.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT"),
    m.MAV_DATA_STREAM_RC_CHANNELS: ("SERVO_OUTPUT_RAW", "RC_CHANNELS"),
    m.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    m.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    m.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    m.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
STREAMED = ("HEARTBEAT",) + tuple(n for g in STREAM_GROUPS.values() for n in g)
ON_REQUEST = ("AUTOPILOT_VERSION", "HOME_POSITION", "GPS_GLOBAL_ORIGIN")
MSG_IDS = {name: getattr(m, f"MAVLINK_MSG_ID_{name}") for name in STREAMED + ON_REQUEST}
NAME_OF_ID = {v: k for k, v in MSG_IDS.items()}
NEEDS_GEODETIC = ("GPS_RAW_INT", "GLOBAL_POSITION_INT")

# Rover's MAVLINK_SENSOR_PRESENT_DEFAULT (Rover/GCS_Mavlink.h) plus GPS
SENSORS = (m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | m.MAV_SYS_STATUS_SENSOR_YAW_POSITION | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | m.MAV_SYS_STATUS_AHRS | m.MAV_SYS_STATUS_SENSOR_GPS)
CAPABILITIES = (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT)


class Streams:
    """Per-boat message intervals [us] (0 = off) and next due times, on simulated time."""

    def __init__(self, dt_us: int):
        self.min_interval = max(int(round(1e6 / MAX_RATE_HZ)), dt_us)
        self.interval = {name: DEFAULT_INTERVAL_US for name in STREAMED}
        self.next_due = {name: 0 for name in STREAMED}
        self.once: list[str] = []  # MAV_CMD_REQUEST_MESSAGE queue
        self._earliest = 0         # no message is due before this time

    def set_interval(self, name: str, interval_us: int, now_us: int) -> None:
        """interval_us: -1 off, 0 default, > 0 requested (capped at 50 Hz / the physics rate)."""
        if interval_us < 0:
            self.interval[name] = 0
        else:
            self.interval[name] = DEFAULT_INTERVAL_US if interval_us == 0 else max(interval_us, self.min_interval)
            self.next_due[name] = now_us
            self._earliest = min(self._earliest, now_us)

    def set_group_rate(self, stream_id: int, rate_hz: int, now_us: int) -> bool:
        groups = list(STREAM_GROUPS) if stream_id == m.MAV_DATA_STREAM_ALL else [stream_id]
        if not all(g in STREAM_GROUPS for g in groups):
            return stream_id in (m.MAV_DATA_STREAM_RAW_SENSORS, m.MAV_DATA_STREAM_RAW_CONTROLLER)
        for g in groups:
            for name in STREAM_GROUPS[g]:
                self.set_interval(name, -1 if rate_hz <= 0 else int(round(1e6 / min(rate_hz, MAX_RATE_HZ))),
                                  now_us)
        return True

    def due(self, now_us: int) -> list[str]:
        if now_us < self._earliest and not self.once:
            return []
        out = []
        earliest = None
        for name, iv in self.interval.items():
            if not iv:
                continue
            if now_us >= self.next_due[name]:
                out.append(name)
                nxt = self.next_due[name] + iv
                self.next_due[name] = nxt if nxt > now_us else now_us + iv
            if earliest is None or self.next_due[name] < earliest:
                earliest = self.next_due[name]
        self._earliest = earliest if earliest is not None else 1 << 62
        if self.once:
            out.extend(self.once)
            self.once = []
        return out

    def interval_of(self, name: str) -> int:
        return self.interval.get(name, 0) or -1


class Snapshot:
    """What the sensors report at one instant, for all N boats (arrays), plus the time base."""

    def __init__(self, now_us: int, epoch_us: int, pos_en: np.ndarray, vel_en: np.ndarray,
                 theta: np.ndarray, r: np.ndarray, ekf_origin_en: np.ndarray, geo,
                 clock_offset_us: np.ndarray | None = None) -> None:
        self.now_us = now_us
        self.time_boot_ms = now_us // 1000
        self.unix_us = epoch_us + now_us
        self.clock_offset_us = clock_offset_us   # per boat: its GPS time's error (``--inject clock-step``)
        self.pos_en, self.vel_en, self.theta, self.r = pos_en, vel_en, theta, r
        self.ekf_origin_en = ekf_origin_en
        self._geo = geo
        self._latlon: tuple[np.ndarray, np.ndarray] | None = None

    def gps_unix_us(self, k: int) -> int:
        """Boat k's GPS time [us]: the fleet's, unless its clock is stepped."""
        return self.unix_us + (0 if self.clock_offset_us is None else int(self.clock_offset_us[k]))

    def latlon_e7(self) -> tuple[np.ndarray, np.ndarray]:
        if self._latlon is None:
            lat, lon = self._geo(self.pos_en[:, 0], self.pos_en[:, 1])
            self._latlon = (np.round(lat * 1e7).astype(np.int64), np.round(lon * 1e7).astype(np.int64))
        return self._latlon


def _cdeg(yaw: float) -> int:
    return int(round(math.degrees(frames.wrap_2pi(yaw)) * 100.0)) % 36000


def build(name: str, mav: m.MAVLink, s: Snapshot, k: int, ap: apm.Autopilot, alt_m: float,
          origin_latlon_e7: tuple[int, int]) -> m.MAVLink_message:
    """The message ``name`` for boat k."""
    if name == "HEARTBEAT":
        # Rover/GCS_MAVLink_Rover.cpp: base_mode() = CUSTOM_MODE_ENABLED | MANUAL_INPUT_ENABLED if the mode
        # has manual input (MANUAL, not HOLD) | SAFETY_ARMED if armed; vehicle_system_status() = STANDBY
        # in HOLD, ACTIVE otherwise (CRITICAL on failsafe, which this simulator does not raise)
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if ap.mode == apm.MANUAL:
            base |= m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if ap.armed:
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        status = m.MAV_STATE_STANDBY if ap.mode == apm.HOLD else m.MAV_STATE_ACTIVE
        return mav.heartbeat_encode(m.MAV_TYPE_SURFACE_BOAT, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base, ap.mode, status, 3)
    theta, r = float(s.theta[k]), float(s.r[k])
    yaw = frames.yaw_from_theta(theta)
    ve, vn = float(s.vel_en[k, 0]), float(s.vel_en[k, 1])
    if name == "ATTITUDE":
        _, _, yawspeed = frames.frd_from_flu(0.0, 0.0, r)  # r_FRD = -r_FLU (about the down axis)
        return mav.attitude_encode(s.time_boot_ms, 0.0, 0.0, yaw, 0.0, 0.0, yawspeed)
    if name == "GLOBAL_POSITION_INT":
        lat, lon = s.latlon_e7()
        n_cm, e_cm, _ = frames.ned_from_enu(ve * 100.0, vn * 100.0)
        return mav.global_position_int_encode(s.time_boot_ms, int(lat[k]), int(lon[k]), int(round(alt_m * 1000)),
                                              0, int(round(n_cm)), int(round(e_cm)), 0, _cdeg(yaw))
    if name == "LOCAL_POSITION_NED":
        de = float(s.pos_en[k, 0] - s.ekf_origin_en[k, 0])
        dn = float(s.pos_en[k, 1] - s.ekf_origin_en[k, 1])
        n, e, d = frames.ned_from_enu(de, dn, 0.0)
        vx, vy, vz = frames.ned_from_enu(ve, vn, 0.0)
        return mav.local_position_ned_encode(s.time_boot_ms, n, e, d, vx, vy, vz)
    if name == "GPS_RAW_INT":
        lat, lon = s.latlon_e7()
        gs = math.hypot(ve, vn)
        cog = _cdeg(math.atan2(ve, vn)) if gs > 0.05 else 65535
        return mav.gps_raw_int_encode(s.gps_unix_us(k), m.GPS_FIX_TYPE_3D_FIX, int(lat[k]), int(lon[k]),
                                      int(round(alt_m * 1000)), 121, 200, int(round(gs * 100)), cog, 10)
    if name == "VFR_HUD":
        gs = math.hypot(ve, vn)
        heading = int(math.degrees(frames.wrap_2pi(yaw))) % 360
        return mav.vfr_hud_encode(gs, gs, heading, int(round(abs(ap.throttle))), alt_m, 0.0)
    if name == "SYS_STATUS":
        # GEOFENCE: not present, but healthy (GCS_Common.cpp sets the health bit unless the fence failed)
        return mav.sys_status_encode(SENSORS, SENSORS, SENSORS | m.MAV_SYS_STATUS_GEOFENCE, 100, 12600, -1, -1,
                                     0, 0, 0, 0, 0, 0)
    if name == "SYSTEM_TIME":
        return mav.system_time_encode(s.gps_unix_us(k), s.time_boot_ms)
    if name == "SERVO_OUTPUT_RAW":
        return mav.servo_output_raw_encode(s.now_us & 0xFFFFFFFF, 0, *ap.servo)
    if name == "RC_CHANNELS":
        chans = [ap.rc_in(ch, s.now_us) for ch in range(1, 19)]
        return mav.rc_channels_encode(s.time_boot_ms, 16, *chans, 255)
    if name == "AUTOPILOT_VERSION":
        return mav.autopilot_version_encode(CAPABILITIES, (4 << 24) | (5 << 16) | (0 << 8) | 255, 0, 0, 0,
                                            [0] * 8, [0] * 8, [0] * 8, 0, 0, 0)
    if name == "HOME_POSITION":
        lat0, lon0 = origin_latlon_e7
        return mav.home_position_encode(lat0, lon0, int(round(alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0, s.unix_us)
    if name == "GPS_GLOBAL_ORIGIN":
        lat0, lon0 = origin_latlon_e7
        return mav.gps_global_origin_encode(lat0, lon0, int(round(alt_m * 1000)), s.unix_us)
    raise KeyError(name)
