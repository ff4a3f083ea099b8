"""Reading an ArduPilot telemetry log (.tlog, MAVProxy's format) of one boat into the samples the identification
needs: time, position, heading, ground velocity, yaw rate, and the forces F, T its thrusters made.

pymavlink's ``mavutil.mavlink_connection`` reads the file. GLOBAL_POSITION_INT gives the position and the ground
velocity (NED cm/s), ATTITUDE the heading and yaw rate, SERVO_OUTPUT_RAW the PWM on the outputs; PARAM_VALUE
frames in the log (a daemon or ``identify --drive`` reads them at connect) give the servo ranges, else
ArduPilot's defaults. The PWM is turned into F and T as the hull's ESCs and thrusters do it: ``esc_command`` on
the output's SERVOn range, then the fleet file's mixer and thrust curve (``forces_of_servos``). Each
GLOBAL_POSITION_INT is one sample, with the newest ATTITUDE at or before its time_boot_ms and the
servo outputs in force from it on (``samples_of``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from usvctl.core.ardupilot_motors import esc_command  # noqa: E402
from usvctl.core.ardupilot_rc import SETTING_NAMES, AutopilotSettings  # noqa: E402
from usvctl.core.frames import core_from_nav, local_from_geodetic  # noqa: E402
from usvctl.core.mixer import PropellerRudder  # noqa: E402


def forces_of_servos(servo: tuple[int, ...], mixer, settings: AutopilotSettings, frame: str,
                     u: float = 0.0) -> tuple[float, float]:
    """(F [N], T [N m]) the thrusters make of the outputs' PWM ``servo`` (servo[0] is SERVO1): skid: SERVO1 the
    left thruster, SERVO3 the right; rudder: SERVO3 the propeller, SERVO1 the rudder (ArduPilot's steering sign
    reversed), with ``u`` the surge speed through the water for the rudder's dynamic pressure."""
    s1, s3 = settings.servo1, settings.servo3
    c1 = esc_command(int(servo[0]), s1.servo_min, s1.trim, s1.servo_max)
    c3 = esc_command(int(servo[2]), s3.servo_min, s3.trim, s3.servo_max)
    if frame == "skid":
        return mixer.to_forces(c1, c3)
    if isinstance(mixer, PropellerRudder):
        return mixer.to_forces(c3, -c1, u)
    raise ValueError(f"frame {frame!r} does not match the mixer {type(mixer).__name__}")


@dataclass
class TlogSamples:
    """Per GLOBAL_POSITION_INT of the vehicle: t [s, its time_boot_ms], x, y [m, ENU of origin], theta [rad CCW
    from East], vx, vy [m/s ground, east / north], r [rad/s CCW], F [N], T [N m]."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    r: np.ndarray
    F: np.ndarray
    T: np.ndarray
    sysid: int
    params_read: int     # how many of the servo settings came from the log's PARAM_VALUE


def read_tlog(path: Path, mixer, frame: str, origin: tuple[float, float, float],
              sysid: int | None = None) -> TlogSamples:
    """The samples of vehicle ``sysid`` (None: the first that sends a position) of tlog ``path``; ValueError names
    what is missing."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such tlog file")
    try:
        conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega", robust_parsing=True)
    except Exception as exc:  # noqa: BLE001 - pymavlink raises whatever it likes on a bad file
        raise ValueError(f"{path}: cannot be read as a tlog ({exc})") from None
    params: dict[str, float] = {}
    streams: dict[str, list] = {"GLOBAL_POSITION_INT": [], "ATTITUDE": [], "SERVO_OUTPUT_RAW": []}
    try:
        while True:
            msg = conn.recv_match(type=["GLOBAL_POSITION_INT", "ATTITUDE", "SERVO_OUTPUT_RAW", "PARAM_VALUE"])
            if msg is None:
                break
            kind = msg.get_type()
            src = msg.get_srcSystem()
            if kind == "GLOBAL_POSITION_INT" and sysid is None:
                sysid = src
            if src != sysid:
                continue
            if kind == "PARAM_VALUE":
                name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode("ascii", "replace")
                params[name.split("\x00", 1)[0]] = float(msg.param_value)
                continue
            streams[kind].append(stream_row(msg))
    finally:
        conn.close()
    seen = {k: len(v) for k, v in streams.items()}
    missing = [k for k, n in seen.items() if n == 0]
    if missing:
        raise ValueError(f"{path}: the log holds no {', '.join(missing)} of vehicle {sysid} (the identification "
                         "needs all three, at the control rate)")
    settings = AutopilotSettings.from_params({k: v for k, v in params.items() if k in SETTING_NAMES}, frame)
    return samples_of(streams, mixer, settings, frame, origin, int(sysid),
                      sum(1 for k in params if k in SETTING_NAMES))


def stream_row(msg) -> tuple:
    """The part of a GLOBAL_POSITION_INT (t, lat, lon, alt, vn, ve), ATTITUDE (t, yaw, yawspeed) or
    SERVO_OUTPUT_RAW (t, the 8 PWMs) that ``samples_of`` uses; t in seconds of the vehicle's boot."""
    kind = msg.get_type()
    if kind == "GLOBAL_POSITION_INT":
        return (msg.time_boot_ms * 1e-3, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, msg.vx * 0.01, msg.vy * 0.01)
    if kind == "ATTITUDE":
        return (msg.time_boot_ms * 1e-3, msg.yaw, msg.yawspeed)
    return (msg.time_usec * 1e-6, tuple(getattr(msg, f"servo{i}_raw") for i in range(1, 9)))


def samples_of(streams: dict, mixer, settings: AutopilotSettings, frame: str, origin, sysid: int,
               params_read: int = 0) -> TlogSamples:
    """One sample per GLOBAL_POSITION_INT that has an ATTITUDE at or before it and a SERVO_OUTPUT_RAW after it: the
    attitude the newest at or before its time, the servo outputs the first stamped after it. The forces of a
    sample are those in force from its time on (the convention of the trapezoid windows and of
    ``identification.lagged``), and a SERVO_OUTPUT_RAW reports the outputs in force up to its stamp: usv-sitl
    stamps the outputs set at t, flown over [t, t + dt], at t + dt (its tick: outputs, physics, then the messages);
    on ArduPilot, whose motors run at 400 Hz, the difference is one motor cycle."""
    pos = sorted(streams["GLOBAL_POSITION_INT"], key=lambda x: x[0])
    att = sorted(streams["ATTITUDE"], key=lambda x: x[0])
    srv = sorted(streams["SERVO_OUTPUT_RAW"], key=lambda x: x[0])
    ta = np.array([a[0] for a in att])
    ts = np.array([x[0] for x in srv])
    out = {k: [] for k in ("t", "x", "y", "theta", "vx", "vy", "r", "F", "T")}
    last = -math.inf
    for tp, lat, lon, alt, vn, ve in pos:
        ia = int(np.searchsorted(ta, tp + 1e-6)) - 1
        js = int(np.searchsorted(ts, tp + 1e-6))
        if ia < 0 or js >= len(srv) or tp <= last:
            continue
        last = tp
        _, yaw, yawspeed = att[ia]
        east, north, _ = local_from_geodetic(lat, lon, alt, origin)
        theta, vx, vy, r = core_from_nav(yaw, vn, ve, yawspeed)
        u = math.cos(theta) * vx + math.sin(theta) * vy
        F, T = forces_of_servos(srv[js][1], mixer, settings, frame, u)
        for k, val in zip(out, (tp, east, north, theta, vx, vy, r, F, T)):
            out[k].append(val)
    return TlogSamples(**{k: np.asarray(v, dtype=float) for k, v in out.items()}, sysid=sysid,
                       params_read=params_read)
