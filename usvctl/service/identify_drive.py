"""``usvctl identify --drive``: fly one boat through an excitation maneuver over its autopilot link, record it,
identify its seed Eq. 1 parameters from the record.

What it does to the boat (the CLI's --help says the same): it connects to the boat's autopilot as the daemon
does (``adapters.mavlink.AutopilotLink``, sysid 255, the fleet file's URL and signing key), reads the parameters
that shape its commands (and refuses an autopilot the daemon would refuse), asks for position, attitude and
SERVO_OUTPUT_RAW at the control rate, puts it in MANUAL and ARMS it, then drives it with RC_CHANNELS_OVERRIDE
through the daemon's output shaping (``core.ardupilot_rc.OutputShaper``) and mixer (``core.mixer``):

- speed steps: the surge force F steps through levels d11 u for target speeds SPEEDS_MPS (the fleet file's
  model d11), one level every STEP_S seconds;
- a zig-zag: the yaw torque T = +-T0 (T0 = d33 R_ZIG, alternately full and half), reversed each time the
  heading passes +-ZIG_DEG of the leg's course;
- a box: the legs' course is turned back towards the start whenever the boat, along its course, comes within
  a margin (one turning diameter and BOX_MARGIN_M, ``turn_back_margin``; the box must be at least MIN_BOX_M) of
  the edge of the box of half-size ``box`` metres around
  its start position. If it ever leaves the box it stops at once (neutral, released, disarmed) and fails.

At the end (or on any error or Ctrl-C) it sends neutral, releases the overrides and disarms. It records, at each
position sample, the telemetry (position, heading, ground velocity, yaw rate) and the forces F, T the ESCs got
(every SERVO_OUTPUT_RAW turned into F, T through the fleet file's mixer, aligned with the positions exactly as a
tlog is: ``adapters.tlog.samples_of``, so both routes see the same samples) as a ``trace.csv``
(``offline.trace``), then identifies the boat from it (``core.identification``; the thruster lag by a 1-D
search over tau). The commands are the mixer's (F, T) through the daemon's shaper; what the ESCs got differs
from them by ArduPilot's roundings only, and it is what the hull felt.

Velocity through the water: ground velocity minus the fleet file's ``environment.current`` at time 0 (the SITL's
current; on real water a known, uniform current). The body velocities u, v are the ground velocity rotated by a
heading that integrates the yaw rate, its offset to the measured heading averaged
(``core.identification.smoothed_heading``): GNSS/compass
heading noise would otherwise go straight into v (1 deg of noise at 1.5 m/s is 2.6 cm/s).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usvctl.adapters.mavlink import MAV, ROVER_MODES, AutopilotLink, implausible
from usvctl.adapters.tlog import read_tlog, samples_of, stream_row
from usvctl.config import Scenario, deploy
from usvctl.core.ardupilot_rc import SETTING_NAMES, AutopilotSettings, OutputShaper
from usvctl.core.frames import wrap_pi
from usvctl.core.identification import DEFAULT_WINDOW_S, body_velocities
from usvctl.core.mixer import PropellerRudder, TwinThrusters, mixer_from_config
from usvctl.offline.identify import identify_recorded, min_rows
from usvctl.offline.trace import write_trace

log = logging.getLogger("usvctl.identify")

SPEEDS_MPS = (0.8, 1.6, 0.5, 1.2, 2.0, 1.0)   # speed steps: F = d11 u, in this order, repeated
STEP_S = 13.0          # one speed level this long (not a multiple of the zig-zag's half-period)
ZIG_DEG = 25.0         # zig-zag: T reversed when the heading passes +-ZIG_DEG of the course
R_ZIG = 0.35           # rad/s: T0 = d33 R_ZIG, alternately full and half
BOX_MARGIN_M = 5.0
DEFAULT_DURATION_S = 300.0
DEFAULT_BOX_M = 60.0
DEFAULT_RATE_HZ = 50.0
SETUP_TIMEOUT_S = 10.0


def turn_back_margin() -> float:
    """How far before the box's edge (along the course) a leg turns back: one turning diameter at the fastest
    speed step and the half zig-zag torque's steady yaw rate, plus BOX_MARGIN_M."""
    return 2.0 * max(SPEEDS_MPS) / (0.5 * R_ZIG) + BOX_MARGIN_M


MIN_BOX_M = turn_back_margin() + 10.0   # a box smaller than this leaves the legs no length


class DriveError(RuntimeError):
    """The drive could not be flown (no autopilot, refused, not armed, left the box)."""


class _Link(AutopilotLink):
    """The daemon's link, also keeping every position, attitude and SERVO_OUTPUT_RAW of its autopilot as it came
    (``adapters.tlog.stream_row``), while ``recording``."""

    recording = False

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.streams: dict[str, list] = {"GLOBAL_POSITION_INT": [], "ATTITUDE": [], "SERVO_OUTPUT_RAW": []}

    def _take(self, msg) -> int:
        kind = msg.get_type()
        if (self.recording and kind in self.streams and msg.get_srcSystem() == self.target_system
                and msg.get_srcComponent() == self.target_component):
            if kind == "SERVO_OUTPUT_RAW" or not implausible(msg, self.tm):
                self.streams[kind].append(stream_row(msg))
        return super()._take(msg)


@dataclass
class Maneuver:
    """The excitation's command law, a function of time and the boat's state only (``command``)."""

    d11: float
    d33: float
    start: tuple[float, float]
    box_m: float
    course: float
    zig_sign: float = 1.0
    zig_count: int = 0

    def margin(self) -> float:
        return turn_back_margin()

    def command(self, t: float, x: float, y: float, theta: float) -> tuple[float, float]:
        """(F, T) at maneuver time t [s] for the boat at (x, y), heading theta."""
        dx, dy = x - self.start[0], y - self.start[1]
        ahead = dx * math.cos(self.course) + dy * math.sin(self.course)
        if ahead > self.box_m - self.margin():
            self.course = math.atan2(-dy, -dx) if math.hypot(dx, dy) > 1.0 else self.course + math.pi
        e = wrap_pi(theta - self.course)
        if self.zig_sign > 0 and e > math.radians(ZIG_DEG):
            self.zig_sign, self.zig_count = -1.0, self.zig_count + 1
        elif self.zig_sign < 0 and e < -math.radians(ZIG_DEG):
            self.zig_sign, self.zig_count = 1.0, self.zig_count + 1
        amp = 1.0 if (self.zig_count // 2) % 2 == 0 else 0.5
        speed = SPEEDS_MPS[int(t // STEP_S) % len(SPEEDS_MPS)]
        return self.d11 * speed, self.zig_sign * amp * self.d33 * R_ZIG


@dataclass
class DriveRecord:
    trace: Path
    duration_s: float       # simulated (autopilot) seconds of the maneuver
    max_excursion_m: float  # the largest |dx|, |dy| from the start
    samples: int
    servo_rows: int         # rows whose F, T came from SERVO_OUTPUT_RAW (all: a drive without them fails)
    raw: dict               # t, theta, r, vx, vy (ground), F, T as recorded, and the current subtracted


def drive(sc: Scenario, boat_id: int, out_dir: Path, *, box_m: float = DEFAULT_BOX_M,
          duration_s: float = DEFAULT_DURATION_S, rate_hz: float = DEFAULT_RATE_HZ,
          mavlink: str | None = None) -> DriveRecord:
    """Fly the maneuver on boat ``boat_id`` of the fleet ``sc`` and write ``out_dir/trace.csv``."""
    if not box_m >= MIN_BOX_M:
        raise DriveError(f"--box {box_m:g} m is too small for the maneuver: at least {MIN_BOX_M:.0f} m (half-size; "
                         f"the legs turn back {turn_back_margin():.0f} m before the edge)")
    boat = sc.boat(boat_id)
    if boat.law == "virtual":
        raise DriveError(f"boat {boat_id} is a virtual leader: it has no autopilot to drive")
    mixer = mixer_from_config(boat.actuators)
    frame = "skid" if isinstance(mixer, TwinThrusters) else "rudder"
    url = deploy.mavlink_url(sc, boat_id, mavlink)
    current = sc.environment.water.current_at(0.0)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        link = _Link(url, signing_key=deploy.signing_key(sc, boat_id))
    except OSError as exc:
        raise DriveError(f"cannot open the autopilot link {url}: {exc}") from None
    armed = False
    shaper = None
    span = (math.nan, math.nan, 0.0)
    try:
        if not link.wait_heartbeat(SETUP_TIMEOUT_S):
            raise DriveError(f"no autopilot heartbeat at {url} within {SETUP_TIMEOUT_S:g} s")
        read = link.read_params(list(SETTING_NAMES))
        settings = AutopilotSettings.from_params(read.values, frame)
        problems = settings.problems(frame, rate_hz)
        if problems:
            raise DriveError("the autopilot is set up in a way this drive cannot fly: " + "; ".join(problems))
        if read.missing:
            log.warning("boat %d: no answer for %s: ArduPilot's defaults assumed", boat_id, ", ".join(read.missing))
        curves = (mixer.thruster, mixer.thruster) if frame == "skid" else (mixer.propeller, None)
        shaper = OutputShaper(frame, settings, curves)
        link.request_streams(rate_hz)
        link._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, int(round(1e6 / rate_hz)))
        link.set_mode("MANUAL")
        link.arm(True)
        armed = True
        deadline = time.monotonic() + SETUP_TIMEOUT_S
        while not (link.tm.armed and link.tm.custom_mode == ROVER_MODES["MANUAL"] and link.tm.complete()):
            if time.monotonic() > deadline:
                raise DriveError(f"the autopilot did not arm in MANUAL within {SETUP_TIMEOUT_S:g} s "
                                 f"(mode {link.tm.custom_mode}, armed {link.tm.armed})")
            link.wait_readable(0.05)
            link.poll()
            link.send_heartbeat()
        link.recording = True
        span = _fly(link, shaper, mixer, boat, box_m, duration_s, sc.origin)
    finally:
        link.recording = False
        if shaper is not None:
            try:
                shaper.reset()
                ch1, ch3 = shaper.override(0.0, 0.0)
                link.send_rc_override(ch1, ch3)
                link.release_overrides()
                if armed:
                    link.arm(False)
            except OSError as exc:
                log.warning("boat %d: the final neutral / release / disarm did not reach the autopilot: %s",
                            boat_id, exc)
        link.close()
    t0, t1, excursion = span
    if not link.streams["SERVO_OUTPUT_RAW"]:
        raise DriveError("the autopilot sent no SERVO_OUTPUT_RAW: the forces applied are not known")
    s = samples_of(link.streams, mixer, settings, frame, sc.origin, int(link.target_system), len(read.values))
    keep = (s.t >= t0 - 1e-6) & (s.t <= t1 + 1e-6)
    if keep.sum() < 3:
        raise DriveError(f"only {int(keep.sum())} telemetry samples recorded")
    t, x, y, th, vx, vy, r, F, T = (getattr(s, k)[keep] for k in ("t", "x", "y", "theta", "vx", "vy", "r", "F", "T"))
    u, v, _ = body_velocities(t, th, r, vx, vy, current)
    states = np.stack([x, y, th, u, v, r], axis=1)[:, None, :]
    path = out_dir / "trace.csv"
    write_trace(path, [boat_id], t - t[0], states, F[:, None], T[:, None])
    raw = {"t": t - t[0], "theta": th, "r": r, "vx": vx, "vy": vy, "F": F, "T": T, "current": current}
    return DriveRecord(path, float(t[-1] - t[0]), excursion, len(t), len(t), raw)


def _fly(link, shaper, mixer, boat, box_m, duration_s, origin) -> tuple[float, float, float]:
    """The maneuver, one command per fresh position; (start, end [s of the autopilot's clock], the largest
    excursion from the start [m, the larger of |dx|, |dy|])."""
    man: Maneuver | None = None
    t0 = math.nan
    last_pos = -math.inf
    next_beat = 0.0
    excursion = 0.0
    rudder = isinstance(mixer, PropellerRudder)
    while True:
        link.wait_readable(0.02)
        link.poll()
        wall = time.monotonic()
        if wall >= next_beat:
            link.send_heartbeat()
            next_beat = wall + 1.0
        if not link.alive():
            raise DriveError("the autopilot link was lost during the maneuver")
        tm = link.tm
        if not (tm.pos_boot_s > last_pos and tm.att_boot_s >= tm.pos_boot_s - 1e-6):
            continue
        last_pos = tm.pos_boot_s
        z = tm.measurement(origin)
        t = tm.pos_boot_s
        if man is None:
            t0 = t
            man = Maneuver(boat.vessel.d11, boat.vessel.d33, (z.x, z.y), box_m, z.theta)
        excursion = max(excursion, abs(z.x - man.start[0]), abs(z.y - man.start[1]))
        if excursion > box_m:
            raise DriveError(f"the boat left the {box_m:g} m box around its start at t = {t - t0:.1f} s: stopped")
        if t - t0 >= duration_s:
            return t0, t, excursion
        Fd, Td = man.command(t - t0, z.x, z.y, z.theta)
        mix = mixer.to_commands(Fd, Td, _u(z)) if rudder else mixer.to_commands(Fd, Td)
        ch1, ch3 = shaper.override(*mix.commands)
        link.send_rc_override(ch1, ch3)


def _u(z) -> float:
    return math.cos(z.theta) * z.vx + math.sin(z.theta) * z.vy


def identify_tlog(path: Path, sc, boat: int, out_dir: Path | None = None, lag: bool = True):
    """Identify boat ``boat`` of fleet ``sc`` from an ArduPilot tlog (``adapters.tlog``); with ``out_dir``, the
    samples are also written as out_dir/trace.csv. Returns (fit, tau, samples)."""
    b = sc.boat(boat)
    if b.law == "virtual":
        raise ValueError(f"boat {boat} is a virtual leader: it has no autopilot log")
    mixer = mixer_from_config(b.actuators)
    frame = "skid" if isinstance(mixer, TwinThrusters) else "rudder"
    s = read_tlog(path, mixer, frame, sc.origin)
    need = min_rows(window_s=DEFAULT_WINDOW_S, dt=float(np.median(np.diff(s.t)))) if len(s.t) > 2 else 3
    if len(s.t) < need:
        raise ValueError(f"{path}: too few samples: {len(s.t)}; identification needs at least {need}")
    fit, tau, u, v = identify_recorded(s.t, s.theta, s.r, s.vx, s.vy, s.F, s.T,
                                       sc.environment.water.current_at(0.0), lag)
    if out_dir is not None:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        states = np.stack([s.x, s.y, s.theta, u, v, s.r], axis=1)[:, None, :]
        write_trace(Path(out_dir) / "trace.csv", [boat], s.t - s.t[0], states, s.F[:, None], s.T[:, None])
    return fit, tau, s
