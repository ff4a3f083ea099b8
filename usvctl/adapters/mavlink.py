"""The link to the boat's own autopilot (ArduPilot Rover or the project's SITL) over MAVLink, by pymavlink.

What it does, as ArduPilot expects a companion computer to behave:
- connects by a pymavlink URL (``tcp:HOST:PORT``, ``udpin:HOST:PORT``, ``udpout:HOST:PORT``, a serial
  device such as ``/dev/ttyACM0`` with ``baud``) as sysid 255 (ArduPilot's default SYSID_MYGCS, so
  its RC overrides are accepted), component MAV_COMP_ID_ONBOARD_COMPUTER, and sends its own HEARTBEAT
  (MAV_TYPE_ONBOARD_CONTROLLER) once a second;
- waits for the autopilot's heartbeat and asks for the streams it needs at the control rate with
  MAV_CMD_SET_MESSAGE_INTERVAL (GLOBAL_POSITION_INT, ATTITUDE; SYSTEM_TIME at 1 Hz);
- turns telemetry (NED, yaw clockwise from North, body FRD, 1e-7 deg, cm/s) into the core's
  ``Measurement`` (ENU plane of the fleet origin via pymap3d, ``usvctl.core.frames.core_from_nav``);
- reads parameters by name with PARAM_REQUEST_READ (``read_params``: a few in flight at once, the unanswered
  asked again, what never answered reported missing);
- commands the thrusters through RC_CHANNELS_OVERRIDE (channel 1 steering, channel 3 throttle; 0
  releases a channel) or MANUAL_CONTROL, and sets MANUAL / HOLD and arms through COMMAND_LONG;
- with the boat's key (``signing_key``), signs everything it sends (MAVLink 2 signing, pymavlink's
  ``setup_signing``) and takes from the autopilot only frames signed with that key whose timestamp moves on
  (below); ``install_signing_key`` sends SETUP_SIGNING, which ArduPilot takes over a link it trusts.

Signing. The timestamp of what the link sends starts at the wall clock (10 us since 2015, MAVLink 2's rule;
never below what an earlier link of this process used, so a reconnect does not go back in time) and follows the
autopilot's when that is ahead (``MAVLink.check_signature`` keeps the larger). Incoming frames are checked in
the order of the MAVLink C library (``mavlink_signature_check``, which ArduPilot runs): the signature first, then
the timestamp against the stream's last one (link id, sysid, component: a replay is refused), a new stream at
most a minute behind ours. pymavlink checks the timestamp first and records it before the signature, so one
forged frame with a far timestamp would shut the autopilot's real stream out: its check is replaced with that
order. Refused frames are counted ``unsigned``, ``bad_signature``, ``replay`` and ``old_timestamp``. A signing
link speaks first (a heartbeat in ``wait_heartbeat``): an autopilot's clock behind ours (no GPS fix, a SITL on a
fixed epoch) is refused as an old stream until it has heard one of our frames and moved its timestamp up.

The time base is the autopilot's (``time_boot_ms`` of its telemetry), so a speeded-up SITL works.
"""

from __future__ import annotations

import hashlib
import math
import os
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from usvctl.config.signing import KEY_BYTES, signing_timestamp  # noqa: E402
from usvctl.core.controller import Measurement  # noqa: E402
from usvctl.core.frames import core_from_nav, local_from_geodetic  # noqa: E402

MAV = mavutil.mavlink
ROVER_MODES = {name: number for number, name in mavutil.mode_mapping_rover.items()}   # ArduPilot Rover's
STREAMS = (MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, MAV.MAVLINK_MSG_ID_ATTITUDE)  # at the control rate
RC_STREAM_HZ = 50.0     # RC_CHANNELS at Rover's loop rate (ArduPilot's stream cap): when each override really acted
RC_REPORTS_KEPT = 64    # RC_CHANNELS kept between two control ticks (a second of them)
CLOCK_STREAM_HZ = 1.0   # SYSTEM_TIME only maps boot time to Unix time: once a second is plenty
RECV_CHUNK = 65536     # bytes per socket read in poll()
LINK_TIMEOUT_S = 2.0   # no heartbeat for this long (autopilot time or wall time): the link is lost
CONNECT_TIMEOUT_S = 1.0  # a TCP link's connect gives up after this (wall): a cut link drops the SYN silently, and
#                          a blocking connect would stall the daemon (no bus, no status) for the kernel's ~2 min
PARAM_TIMEOUT_S = 5.0  # a parameter not answered by then is missing (ArduPilot answers within tens of ms)
PARAM_RETRY_S = 1.0    # a request unanswered this long is sent again (a lost frame, a full queue)
NEW_STREAM_MAX_BEHIND = 60 * 100_000   # a new signed stream at most a minute behind our timestamp (10 us units)
SIGNING_REFUSALS = ("unsigned", "bad_signature", "replay", "old_timestamp")   # counters of refused frames
_last_signing_timestamp = 0  # the newest signing timestamp any link of this process used (a reconnect goes on)
PARAM_WINDOW = 8       # requests in flight at once: ArduPilot queues 20 for all its links and 5 replies
#                        (libraries/GCS_MAVLink/GCS_Param.cpp param_requests(20), param_replies(5))


@dataclass
class Telemetry:
    """The latest navigation data of the autopilot, as it sent it (NED / FRD, SI units)."""

    boot_s: float = math.nan         # autopilot time of the newest position or attitude
    lat: float = math.nan            # deg
    lon: float = math.nan            # deg
    alt: float = 0.0                 # m
    vn: float = math.nan             # m/s North
    ve: float = math.nan             # m/s East
    yaw: float = math.nan            # rad, clockwise from North
    yawspeed: float = math.nan       # rad/s, FRD (clockwise positive)
    hdg: float = math.nan            # rad, GLOBAL_POSITION_INT's heading (NaN when the vehicle sends none)
    pos_boot_s: float = math.nan
    att_boot_s: float = math.nan
    unix_s: float = math.nan         # SYSTEM_TIME time_unix_usec
    unix_at_boot_s: float = math.nan # SYSTEM_TIME's boot time, to map boot time to fleet (Unix) time
    custom_mode: int = -1
    armed: bool = False
    # RC_CHANNELS not yet taken by the daemon: (autopilot time, channel 1, channel 3) in force over the loop that
    # ended then (the override's pulses while one is active: ``core.override_timing``), oldest first
    rc_reports: deque = field(default_factory=lambda: deque(maxlen=RC_REPORTS_KEPT))

    def complete(self) -> bool:
        return all(math.isfinite(v) for v in (self.lat, self.lon, self.vn, self.ve, self.yaw, self.yawspeed))

    def measurement(self, origin: tuple[float, float, float]) -> Measurement:
        """The boat in the core frame: ENU plane of origin, theta CCW from East, ground velocity, r CCW."""
        east, north, _ = local_from_geodetic(self.lat, self.lon, self.alt, origin)
        return Measurement(east, north, *core_from_nav(self.yaw, self.vn, self.ve, self.yawspeed))

    def fleet_time(self) -> float:
        """Unix time of the newest sample on the autopilot's clock; NaN until its SYSTEM_TIME has been heard
        (the fleet's shared clock is Unix time: boot seconds would put the boat decades before the fleet)."""
        return self.boot_s + self.unix_at_boot_s


@dataclass
class ParamRead:
    """The answer to ``read_params``: finite values by name, the names that never answered (in the order asked),
    and the names that answered only with a value that is not a finite number (also missing)."""

    values: dict[str, float] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    odd: dict[str, float] = field(default_factory=dict)


class AutopilotLink:
    """One autopilot over pymavlink; ``poll()`` reads what arrived, the ``send_*`` methods command it."""

    def __init__(self, url: str, *, sysid: int = 255, compid: int = MAV.MAV_COMP_ID_ONBOARD_COMPUTER,
                 baud: int = 57600, target_system: int | None = None, adopt: str = "boat",
                 signing_key: bytes | None = None):
        """``adopt``: whom to take as the vehicle when ``target_system`` is None: the first boat autopilot
        heard ("boat", a daemon's own autopilot) or the first vehicle that reports a position
        ("position", a relayed vehicle of any kind). ``signing_key``: the boat's 32-byte MAVLink 2 signing key
        (None: the link is not signed)."""
        self.url = url
        previous = socket.getdefaulttimeout()
        socket.setdefaulttimeout(CONNECT_TIMEOUT_S)   # pymavlink's TCP connect takes no timeout of its own
        try:
            self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid, baud=baud,
                                                   dialect="ardupilotmega", autoreconnect=False,
                                                   retries=0)
        finally:
            socket.setdefaulttimeout(previous)
        # no pymavlink auto-reconnect: it retries for seconds inside recv and would freeze the control loop;
        # a closed TCP link raises instead (pymavlink would print and spin on EOF), the daemon opens a new one.
        self.broken = False
        if hasattr(self.conn, "handle_eof"):
            self.conn.handle_eof = self.conn.handle_disconnect = self._closed
        self.target_system = target_system
        self.adopt = adopt
        self.target_component = 1
        self.tm = Telemetry()
        self.counters = {"messages": 0, "bad_data": 0, "foreign": 0, "heartbeats": 0, "implausible": 0,
                         "other_component": 0}
        self.last_heartbeat_boot_s = math.nan
        self.last_heartbeat_wall = math.nan
        self.acks: dict[int, int] = {}
        self.params: dict[str, float] = {}      # every PARAM_VALUE of the autopilot's component, by name
        self.last_heartbeat_frame: bytes | None = None   # the autopilot's last heartbeat as sent (signed or not)
        self.signing = False
        self._verdict = ""                      # why the last signed frame failed check_signature
        if signing_key is not None:
            self.enable_signing(signing_key)

    # ---- signing ----------------------------------------------------------------------------------------
    def enable_signing(self, key: bytes) -> None:
        """Sign everything sent from now on with ``key`` and take only frames signed with it (module docstring)."""
        global _last_signing_timestamp
        if len(key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes")
        start = max(signing_timestamp(time.time()), _last_signing_timestamp + 1)
        self.conn.setup_signing(bytes(key), sign_outgoing=True, allow_unsigned_callback=self._refused,
                                initial_timestamp=start)
        self.conn.mav.check_signature = self._check_signature   # the C library's order (module docstring)
        for k in SIGNING_REFUSALS:
            self.counters.setdefault(k, 0)
        self.signing = True

    def signing_refusals(self) -> dict[str, int]:
        """The autopilot's frames refused by signing so far, by class (empty when none or not signing)."""
        return {k: self.counters[k] for k in SIGNING_REFUSALS if self.counters.get(k)}

    def signing_timestamp(self) -> int:
        return int(self.conn.mav.signing.timestamp)

    def _check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        global _last_signing_timestamp
        sg = self.conn.mav.signing
        if hashlib.sha256(sg.secret_key + bytes(msgbuf[:-6])).digest()[:6] != bytes(msgbuf[-6:]):
            self._verdict = "bad_signature"
            return False
        stamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        stream = (msgbuf[-13], src_system, src_component)
        last = sg.stream_timestamps.get(stream)
        if last is None and stamp + NEW_STREAM_MAX_BEHIND < sg.timestamp:
            self._verdict = "old_timestamp"
            return False
        if last is not None and stamp <= last:
            self._verdict = "replay"
            return False
        sg.stream_timestamps[stream] = stamp
        sg.timestamp = max(sg.timestamp, stamp)
        _last_signing_timestamp = max(_last_signing_timestamp, sg.timestamp)
        return True

    def _refused(self, _mav, _msg_id: int) -> bool:
        """pymavlink's allow_unsigned_callback: nothing unsigned or badly signed is taken from the autopilot."""
        self.counters[self._verdict or "unsigned"] += 1
        self._verdict = ""
        return False

    def install_signing_key(self, key: bytes, initial_timestamp: int | None = None) -> None:
        """SETUP_SIGNING to the autopilot with ``key``, then sign with it: ArduPilot stores the key and signs from
        its next frame on; it takes the message only where it would take any other (unsigned while it has no key
        or on its USB port, else signed with the key it has: ``enable_signing`` with that key first)."""
        if len(key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes")
        stamp = initial_timestamp if initial_timestamp is not None else signing_timestamp(time.time())
        self.conn.mav.setup_signing_send(self.target_system or 1, self.target_component, list(key), stamp)
        self.enable_signing(key)

    # ---- receiving --------------------------------------------------------------------------------------
    def poll(self, max_messages: int = 500) -> int:
        """Read every message waiting (non-blocking); returns how many new position/attitude samples came.

        The bytes are read in large chunks and handed to pymavlink's parser, not through ``recv_match``: that
        reads each message with two small socket reads and keeps bookkeeping the daemon does not use, and
        at 20-50 Hz per boat this loop is most of the daemon's CPU."""
        fresh = n = 0   # n: frames handled, good or bad (the loop ends whatever the parser does)
        parser = self.conn.mav
        while n < max_messages:
            try:
                data = self.conn.recv(RECV_CHUNK)
            except OSError:  # the connection itself failed: stop reading, alive() will say so
                self.broken = True
                break
            handled = n
            while n < max_messages:
                try:
                    msg = parser.parse_char(data)   # the new bytes once, then what the parser still holds
                except Exception:  # noqa: BLE001 - whatever pymavlink raises on a frame, it is bad data
                    self.counters["bad_data"] += 1
                    msg = False
                data = b""
                if msg is None:
                    break
                n += 1
                if msg is not False:
                    fresh += self._take(msg)
            if n == handled:  # nothing complete arrived: wait for more
                break
        return fresh

    def _take(self, msg) -> int:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counters["bad_data"] += 1
            return 0
        src = msg.get_srcSystem()
        if self.target_system is None and (
                (self.adopt == "boat" and kind == "HEARTBEAT" and msg.type == MAV.MAV_TYPE_SURFACE_BOAT)
                or (self.adopt == "position" and kind == "GLOBAL_POSITION_INT")):
            self.target_system = src  # the first boat autopilot (or vehicle with a position) heard is ours
        if src != self.target_system:
            self.counters["foreign"] += 1
            return 0
        self.counters["messages"] += 1
        tm = self.tm
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() == self.target_component or msg.type == MAV.MAV_TYPE_SURFACE_BOAT:
                self.counters["heartbeats"] += 1
                self.last_heartbeat_frame = bytes(msg.get_msgbuf())
                tm.custom_mode = msg.custom_mode
                tm.armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
                self.last_heartbeat_boot_s = tm.boot_s
                self.last_heartbeat_wall = time.monotonic()
            return 0
        if kind in ("GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"):
            why = implausible(msg, tm)
            if why or (kind != "SYSTEM_TIME" and msg.get_srcComponent() != self.target_component):
                self.counters["implausible" if why else "other_component"] += 1
                return 0
        if kind == "GLOBAL_POSITION_INT":
            tm.lat, tm.lon, tm.alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
            tm.vn, tm.ve = msg.vx * 0.01, msg.vy * 0.01
            tm.hdg = math.radians(msg.hdg * 0.01) if msg.hdg != 65535 else math.nan
            tm.pos_boot_s = msg.time_boot_ms * 1e-3
            tm.boot_s = max(_nan_to(tm.boot_s, 0.0), tm.pos_boot_s)
            return 1
        if kind == "ATTITUDE":
            tm.yaw, tm.yawspeed = msg.yaw, msg.yawspeed
            tm.att_boot_s = msg.time_boot_ms * 1e-3
            tm.boot_s = max(_nan_to(tm.boot_s, 0.0), tm.att_boot_s)
            return 1
        if kind == "SYSTEM_TIME":
            if msg.time_unix_usec:
                tm.unix_s = msg.time_unix_usec * 1e-6
                tm.unix_at_boot_s = tm.unix_s - msg.time_boot_ms * 1e-3
        elif kind == "RC_CHANNELS":
            if msg.get_srcComponent() == self.target_component:
                tm.rc_reports.append((msg.time_boot_ms * 1e-3, msg.chan1_raw, msg.chan3_raw))
        elif kind == "COMMAND_ACK":
            self.acks[msg.command] = msg.result
        elif kind == "PARAM_VALUE":
            if msg.get_srcComponent() != self.target_component:   # a camera's or a gimbal's parameter
                self.counters["other_component"] += 1
            else:
                self.params[_param_name(msg.param_id)] = float(msg.param_value)
        return 0

    def wait_heartbeat(self, timeout_s: float) -> bool:
        """Block until the autopilot's heartbeat (a MAV_TYPE_SURFACE_BOAT, or target_system's). A signing link
        sends its own heartbeat first (module docstring)."""
        deadline = time.monotonic() + timeout_s
        if self.signing:
            try:
                self.send_heartbeat()
            except OSError:
                self.broken = True
                return False
        while time.monotonic() < deadline:
            try:
                msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
            except OSError:
                self.broken = True
                return False
            if msg is not None:
                self._take(msg)
                if self.counters["heartbeats"]:
                    return True
        return False

    def alive(self, timeout_s: float = LINK_TIMEOUT_S) -> bool:
        """Heard a heartbeat within timeout_s of wall time (the link, not the boat's clock), socket intact."""
        return (not self.broken and math.isfinite(self.last_heartbeat_wall)
                and time.monotonic() - self.last_heartbeat_wall < timeout_s)

    def wait_readable(self, timeout_s: float) -> None:
        """Sleep until data arrives on the link or timeout_s passes (pymavlink's select on its descriptor)."""
        try:
            if getattr(self.conn, "fd", None) is not None:
                self.conn.select(timeout_s)
            else:
                time.sleep(timeout_s)
        except (OSError, ValueError):
            time.sleep(timeout_s)

    # ---- sending ----------------------------------------------------------------------------------------
    def send_heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(MAV.MAV_TYPE_ONBOARD_CONTROLLER, MAV.MAV_AUTOPILOT_INVALID, 0, 0,
                                     MAV.MAV_STATE_ACTIVE)

    def request_streams(self, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: position and attitude at the control rate, RC_CHANNELS at the autopilot's
        loop rate (RC_STREAM_HZ), SYSTEM_TIME at 1 Hz.

        (Every message parsed costs the daemon CPU: pymavlink decodes in Python.)"""
        interval_us = int(round(1e6 / rate_hz))
        for msg_id in STREAMS:
            self._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        self._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_RC_CHANNELS, int(round(1e6 / RC_STREAM_HZ)))
        self._command(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_SYSTEM_TIME,
                      int(round(1e6 / min(rate_hz, CLOCK_STREAM_HZ))))

    def read_params(self, names: list[str], timeout_s: float = PARAM_TIMEOUT_S, retry_s: float = PARAM_RETRY_S,
                    idle: Callable[[], bool | None] | None = None) -> ParamRead:
        """The autopilot's values of ``names``, by PARAM_REQUEST_READ (by name, param_index -1).

        Up to PARAM_WINDOW requests are in flight; one unanswered for ``retry_s`` is sent again; after
        ``timeout_s`` (wall time: a network wait) what has not answered is ``missing``. A name the autopilot does
        not have is never answered (ArduPilot's ``param_io_timer`` drops it): missing, like a lost one. A PARAM_VALUE
        that is not a finite number is kept out of ``values`` (``odd``, and missing unless a finite one follows).
        ``idle()`` runs between reads (the daemon serves its bus and heartbeat); if it returns True, or the link
        fails, the read stops early with what it has. Raises OSError if a request cannot be sent."""
        for n in names:
            self.params.pop(n, None)        # only answers to these requests count
        start = time.monotonic()
        sent: dict[str, float] = {}
        odd: dict[str, float] = {}
        pending = list(dict.fromkeys(names))
        while pending:
            now = time.monotonic()
            if now - start >= timeout_s:
                break
            flying = sum(1 for n in pending if n in sent and now - sent[n] < retry_s)
            for n in pending:
                if flying >= PARAM_WINDOW:
                    break
                if n not in sent or now - sent[n] >= retry_s:
                    self.conn.mav.param_request_read_send(self.target_system or 1, self.target_component,
                                                          n.encode("ascii"), -1)
                    sent[n] = now
                    flying += 1
            self.wait_readable(0.02)
            self.poll()
            for n in pending:
                v = self.params.get(n)
                if v is not None and not math.isfinite(v):
                    odd[n] = self.params.pop(n)
            pending = [n for n in pending if n not in self.params]
            if self.broken or (idle is not None and idle()):
                break
        values = {n: self.params[n] for n in names if n in self.params}
        return ParamRead(values, [n for n in dict.fromkeys(names) if n not in values], odd)

    def set_mode(self, name: str) -> None:
        """MAV_CMD_DO_SET_MODE with a Rover custom mode (MANUAL, HOLD, ...)."""
        self._command(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, ROVER_MODES[name])

    def arm(self, armed: bool) -> None:
        self._command(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1 if armed else 0)

    def send_rc_override(self, ch1: int, ch3: int) -> None:
        """Steering on channel 1 and throttle on channel 3 in PWM; 0 releases, 65535 leaves unchanged (MAVLink 2)."""
        other = 65535
        self.conn.mav.rc_channels_override_send(self.target_system or 1, self.target_component, ch1, other, ch3,
                                                other, other, other, other, other)

    def release_overrides(self) -> None:
        self.conn.mav.rc_channels_override_send(self.target_system or 1, self.target_component, 0, 0, 0, 0, 0, 0, 0, 0)

    def send_manual_control_pwm(self, ch1: int, ch3: int, steering_range: tuple[int, int] = (1000, 2000),
                                throttle_range: tuple[int, int] = (1000, 2000)) -> None:
        """MANUAL_CONTROL carrying the pulses ch1 (steering) and ch3 (throttle). ArduPilot maps y, z in +-1000
        onto the channel's RCn_MIN..RCn_MAX (``GCS_MAVLINK::manual_override``: pwm = min + (max - min) (v + 1000)
        / 2000, truncated); the smallest v that gives the pulse is v = ceil(2000 (pwm - min) / (max - min)) - 1000
        (exact while max - min <= 2000 us), on the default 1000-2000 us y = 2 (ch1 - 1500)."""
        y, z = _manual_axis(ch1, *steering_range), _manual_axis(ch3, *throttle_range)
        self.conn.mav.manual_control_send(self.target_system or 1, 0, y, z, 0, 0)

    def _command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.target_system or 1, self.target_component, command, 0, *p)

    def _closed(self) -> None:
        self.broken = True
        raise ConnectionError(f"{self.url}: the autopilot closed the link")

    def close(self, drain_s: float = 0.5) -> None:
        """Close the link; on TCP, gracefully.

        Closing a TCP socket with unread telemetry in its receive buffer makes Linux send a reset (RFC 1122
        4.2.2.13) instead of a FIN, and the autopilot may then discard the last commands before it reads
        them: the neutral thrust, the released overrides, the disarm. So: half-close (FIN after the data),
        read until the autopilot closes its side or ``drain_s`` passes, then close."""
        global _last_signing_timestamp
        if self.signing:
            _last_signing_timestamp = max(_last_signing_timestamp, self.signing_timestamp())
        sock = getattr(self.conn, "port", None)
        if isinstance(sock, socket.socket) and sock.type == socket.SOCK_STREAM:
            try:
                sock.shutdown(socket.SHUT_WR)
                deadline = time.monotonic() + drain_s
                sock.settimeout(0.05)
                while time.monotonic() < deadline:
                    try:
                        if not sock.recv(65536):
                            break
                    except socket.timeout:
                        continue
            except OSError:
                pass
        try:
            self.conn.close()
        except (OSError, AttributeError):
            pass


def signed_with(frame: bytes, key: bytes | None = None) -> bool:
    """Whether a MAVLink 2 frame carries a signature (``key`` None), or a signature of ``key`` (its timestamp
    not judged)."""
    signed = len(frame) > 25 and frame[0] == MAV.PROTOCOL_MARKER_V2 and bool(frame[2] & MAV.MAVLINK_IFLAG_SIGNED)
    if not signed or key is None:
        return signed
    return hashlib.sha256(bytes(key) + bytes(frame[:-6])).digest()[:6] == bytes(frame[-6:])


AHEAD_MAX_S = 30.0          # a sample this far ahead of the newest one is a corrupt clock, not news
UNIX_RANGE_S = (946684800.0, 4102444800.0)   # 2000-01-01 .. 2100-01-01


def implausible(msg, tm: Telemetry) -> str | None:
    """Why a well-formed position, attitude or time message of the vehicle cannot be true (None if it can).

    A frame with a valid CRC may still carry values no autopilot sends, and the controller would act on them:
    a latitude beyond +-90 deg puts the boat thousands of km from its slot, a non-finite yaw stalls the
    measurement, and a time_boot_ms far ahead of the newest sample would pin the clock (the newest time is
    kept) so that no later position is fresh. Such samples are counted ``implausible`` and not used."""
    kind = msg.get_type()
    ahead = math.isfinite(tm.boot_s) and msg.time_boot_ms * 1e-3 > tm.boot_s + AHEAD_MAX_S
    if kind == "GLOBAL_POSITION_INT":
        if abs(msg.lat) > 900_000_000 or abs(msg.lon) > 1_800_000_000:
            return "latitude or longitude out of range"
        if abs(msg.vx) > 10_000 or abs(msg.vy) > 10_000:       # 100 m/s
            return "ground velocity beyond 100 m/s"
    elif kind == "ATTITUDE":
        if not (math.isfinite(msg.yaw) and math.isfinite(msg.yawspeed)) or abs(msg.yaw) > 2 * math.pi \
                or abs(msg.yawspeed) > 20.0:
            return "yaw or yaw rate not finite or out of range"
    elif kind == "SYSTEM_TIME":
        unix = msg.time_unix_usec * 1e-6
        if msg.time_unix_usec and not (UNIX_RANGE_S[0] <= unix - msg.time_boot_ms * 1e-3 <= UNIX_RANGE_S[1]):
            return "Unix time out of range"
        return None
    if ahead:
        return "time_boot_ms far ahead of the newest sample"
    return None


def _manual_axis(pwm: int, lo: int, hi: int) -> int:
    """The MANUAL_CONTROL axis value in [-1000, 1000] that ArduPilot turns into ``pwm`` on a channel of range lo..hi."""
    if hi <= lo:
        return 0
    return max(-1000, min(1000, -((-2000 * (int(pwm) - lo)) // (hi - lo)) - 1000))


def _param_name(raw) -> str:
    """A PARAM_VALUE's param_id as text (pymavlink gives str, or bytes; up to the first NUL)."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def _nan_to(x: float, default: float) -> float:
    return default if math.isnan(x) else x
