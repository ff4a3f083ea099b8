"""A small harness for end-to-end tests of the deployed fleet: real processes on 127.0.0.1.

- ``LocalFleet``: lays a fleet file on free loopback ports with ``fleet_up.local_fleet``, starts the SITL
  (real time, ``--speedup``), the virtual leader and one daemon per real boat with ``fleet_up.Processes``,
  and stops every one of them in ``stop()`` (SIGTERM, then SIGKILL after a grace period).
- ``StatusWatch``: every daemon's 1 Hz status JSON through ``FleetLink.statuses``, and the stamps of the
  states each boat publishes (one per control tick: ``seq`` is the tick's index, the stamp its fleet time).
- ``MavMonitor``: a pymavlink reader of the SITL's UDP ``--out`` stream (every boat, by sysid) on a thread:
  HEARTBEAT, SERVO_OUTPUT_RAW, RC_CHANNELS, simulated time.
- ``sim_time_after``: a simulated time no earlier than the moment of the call (a causal stamp).
- ``TcpRelay``: a byte relay between a daemon and its SITL port that can be cut (both sides closed, new
  connections refused), restored, and can inject bytes toward the daemon.
- ``gcs``: a second TCP connection to one SITL boat (the SITL accepts any number of clients) to set a
  message interval or a parameter.

Times: the SITL's t = 0 is fleet time ``epoch``; ``MavMonitor.sim_time()`` is the newest SITL time seen
and a daemon status's ``time`` is fleet time (``epoch + sim time``).

Waits are for events or simulated time (``waiting.wait_for``), bounded only by the test's overall deadline
(tests/waiting.py): nothing here bounds how many wall seconds something may take.
"""

from __future__ import annotations

import copy
import math
import os
import random
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import yaml
import zenoh

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from usvctl.config import load_scenario  # noqa: E402
from usvctl.service.fleet_up import Processes, free_ports, local_fleet  # noqa: E402
from usvctl.adapters.zenoh_bus import FleetLink  # noqa: E402
from usvctl.config.bus import BusConfig  # noqa: E402
from usvctl.core.state_codec import decode, fleet_tag  # noqa: E402
from waiting import wait_for  # noqa: E402,F401 - re-exported for the tests

REPO = Path(__file__).resolve().parents[2]
SEED6 = REPO / "config" / "fleets" / "seed-6.yaml"
MAV = mavutil.mavlink
PY = sys.executable


# ------------------------------------------------------------------------------------------------------
# MAVLink monitor on the SITL's --out stream

class MavMonitor:
    """Reads ``udpin:127.0.0.1:PORT`` on a thread; keeps, per sysid, the heartbeats and servo outputs."""

    def __init__(self, port: int):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=254, dialect="ardupilotmega")
        self.lock = threading.Lock()
        self.t = math.nan                    # newest SITL time [s] seen (time_boot_ms / time_usec)
        self.heartbeats: dict[int, list] = {}  # sysid -> [(sim t, base_mode, custom_mode)]
        self.servos: dict[int, list] = {}      # sysid -> [(sim t, servo1_raw, servo3_raw)]
        self.rc: dict[int, list] = {}          # sysid -> [(sim t, chan1_raw, chan3_raw)]: RC input, overrides in force
        self.unix_at_boot = math.nan
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="mav-monitor", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.2)
            except Exception:
                continue
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            kind, src = msg.get_type(), msg.get_srcSystem()
            with self.lock:
                if hasattr(msg, "time_boot_ms"):
                    self.t = max(_nan0(self.t), msg.time_boot_ms * 1e-3)
                if kind == "SYSTEM_TIME" and msg.time_unix_usec:
                    self.unix_at_boot = msg.time_unix_usec * 1e-6 - msg.time_boot_ms * 1e-3
                elif kind == "HEARTBEAT" and msg.type == MAV.MAV_TYPE_SURFACE_BOAT:
                    self.heartbeats.setdefault(src, []).append((self.t, msg.base_mode, msg.custom_mode))
                elif kind == "SERVO_OUTPUT_RAW":
                    t = msg.time_usec * 1e-6
                    self.t = max(_nan0(self.t), t)
                    self.servos.setdefault(src, []).append((t, msg.servo1_raw, msg.servo3_raw))
                elif kind == "RC_CHANNELS":
                    self.rc.setdefault(src, []).append((msg.time_boot_ms * 1e-3, msg.chan1_raw, msg.chan3_raw))

    def sim_time(self) -> float:
        with self.lock:
            return self.t

    def servo_samples(self, sysid: int, after: float = -math.inf) -> list[tuple[float, int, int]]:
        with self.lock:
            return [s for s in self.servos.get(sysid, []) if s[0] > after]

    def rc_samples(self, sysid: int, after: float = -math.inf) -> list[tuple[float, int, int]]:
        with self.lock:
            return [s for s in self.rc.get(sysid, []) if s[0] > after]

    def heartbeat_samples(self, sysid: int, after: float = -math.inf) -> list[tuple[float, int, int]]:
        with self.lock:
            return [h for h in self.heartbeats.get(sysid, []) if h[0] > after]

    def armed(self, sysid: int) -> bool | None:
        hb = self.heartbeat_samples(sysid)
        return None if not hb else bool(hb[-1][1] & MAV.MAV_MODE_FLAG_SAFETY_ARMED)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        try:
            self.conn.close()
        except OSError:
            pass


def _nan0(x: float) -> float:
    return 0.0 if math.isnan(x) else x


def gcs(port: int, sysid: int = 250):
    """A second MAVLink connection to one SITL boat's TCP port (not SYSID_MYGCS: it cannot override RC)."""
    return mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=sysid, dialect="ardupilotmega")


def first_change(samples: list[tuple], pred: Callable[[tuple], bool]) -> tuple[float, float] | None:
    """(time of the last sample before it, time) of the first sample for which ``pred`` holds, or None.

    The event happened in between, whatever the monitor missed (UDP may lose datagrams): bounds drawn from
    the bracket hold even with samples lost."""
    prev = -math.inf
    for s in samples:
        if pred(s):
            return prev, s[0]
        prev = s[0]
    return None


def sim_time_after(port: int) -> float:
    """A simulated time no earlier than the moment of the call: the stamp of the first timed message on a
    new connection to a boat's port. The SITL sends a client only what it builds after accepting it, and it
    applies every byte already received from any client in the same poll round as the accept or an earlier
    one (sitl.link.Links.poll, then Simulator.apply at that round's time); so whatever a process sent before
    this call (a daemon's last commands before it died or exited) was applied at a time before this stamp.
    Without latency faults (none in these fleets) nothing older is queued for the new client."""
    c = gcs(port)
    try:
        def stamped():
            msg = c.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                return None
            if msg.get_type() == "SERVO_OUTPUT_RAW":
                return (msg.time_usec * 1e-6,)
            if hasattr(msg, "time_boot_ms"):
                return (msg.time_boot_ms * 1e-3,)
            return None
        return wait_for(stamped, f"a timed message on a new connection to 127.0.0.1:{port}", period=0)[0]
    finally:
        c.close()


def command_ack(conn, target: int, command: int, *params: float) -> int:
    """COMMAND_LONG to ``target`` (component 1) over TCP; the COMMAND_ACK result, waited for (the deadline)."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(target, 1, command, 0, *p)

    def ack():
        msg = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == target and msg.command == command:
            return (msg.result,)
        return None
    return wait_for(ack, f"COMMAND_ACK of command {command} from sysid {target}", period=0)[0]


def set_message_interval(port: int, sysid: int, msg_id: int, hz: float) -> None:
    c = gcs(port)
    try:
        res = command_ack(c, sysid, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, int(1e6 / hz))
        assert res == MAV.MAV_RESULT_ACCEPTED, f"SET_MESSAGE_INTERVAL({msg_id}) on sysid {sysid}: ack {res}"
    finally:
        c.close()


def _param_value(c, sysid: int, name: str) -> float:
    def value():
        msg = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == sysid and msg.param_id.rstrip("\x00") == name:
            return (msg.param_value,)
        return None
    return wait_for(value, f"PARAM_VALUE of {name} from sysid {sysid}", period=0)[0]


def set_param(port: int, sysid: int, name: str, value: float) -> None:
    c = gcs(port)
    try:
        c.mav.param_set_send(sysid, 1, name.encode(), float(value), MAV.MAV_PARAM_TYPE_REAL32)
        got = _param_value(c, sysid, name)
        assert abs(got - value) < 1e-6, f"{name} = {got}, wanted {value}"
    finally:
        c.close()


def get_param(port: int, sysid: int, name: str) -> float:
    c = gcs(port)
    try:
        c.mav.param_request_read_send(sysid, 1, name.encode(), -1)
        return _param_value(c, sysid, name)
    finally:
        c.close()


# ------------------------------------------------------------------------------------------------------
# statuses

class StatusWatch:
    """Every daemon's status (``usv/<fleet>/*/status``), kept as (wall time, doc) per boat, and the stamp of
    every state each boat publishes (``usv/<fleet>/*/state``: a daemon publishes one per control tick, its
    ``seq`` the tick's index from 0 and its stamp the tick's fleet time; a status's ``ticks`` counts them).
    A thread drains the ground link every 20 ms (it is the link's only user), so the wall times are those of
    arrival: they order a status after an action of the test, nothing is measured with them."""

    def __init__(self, fleet: str, connect: list[str]):
        cfg = BusConfig.from_mapping({"mode": "peer", "connect": list(connect), "lease_s": 2.0}, "status watch",
                                     fleet=fleet)
        self.lock = threading.Lock()
        self.docs: dict[int, list[tuple[float, dict]]] = {}
        self.stamps: dict[int, dict[int, float]] = {}     # boat -> {seq: stamp}
        self.tag = fleet_tag(fleet)
        self.link = FleetLink(cfg)
        self.link.watch_statuses()
        self._states = self.link.session.declare_subscriber(f"usv/{fleet}/*/state", zenoh.handlers.RingChannel(4096))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while not self._stop.wait(0.02):
            got = self.link.statuses()
            now = time.monotonic()
            states = []
            while (sample := self._states.try_recv()) is not None:
                try:
                    states.append(decode(sample.payload.to_bytes(), self.tag))
                except ValueError:
                    pass
            with self.lock:
                for boat, doc in got:
                    self.docs.setdefault(boat, []).append((now, doc))
                for st in states:
                    self.stamps.setdefault(st.boat, {})[st.seq] = st.stamp

    def tick_stamp(self, boat: int, index: int) -> float | None:
        """The fleet time of ``boat``'s control tick ``index`` (its state of that seq); if that state was
        missed, of the nearest earlier tick seen (an earlier time: a bound ``<=`` drawn from it still holds)."""
        with self.lock:
            seen = [q for q in self.stamps.get(boat, {}) if q <= index]
            return self.stamps[boat][max(seen)] if seen else None

    def history(self, boat: int, since_wall: float = -math.inf) -> list[dict]:
        with self.lock:
            return [d for w, d in self.docs.get(boat, []) if w >= since_wall]

    def latest(self, boat: int) -> dict | None:
        with self.lock:
            h = self.docs.get(boat)
            return h[-1][1] if h else None

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=30)
        self.link.close()


# ------------------------------------------------------------------------------------------------------
# TCP relay

def _shut(*socks: socket.socket) -> None:
    """Shut down and close each socket (both directions; errors of an already closed one ignored)."""
    for s in socks:
        try:
            s.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        s.close()


class TcpRelay:
    """127.0.0.1:port -> 127.0.0.1:upstream, byte for byte, both ways; cut / restore / inject."""

    def __init__(self, upstream: int, port: int | None = None):
        self.upstream = upstream
        self.port = port or free_ports(1)[0]
        self.lock = threading.Lock()
        self.pairs: list[tuple[socket.socket, socket.socket]] = []   # (toward the daemon, toward the SITL)
        self.accepted = 0
        self.listener: socket.socket | None = None
        self._closed = False
        self._listen()

    def _listen(self) -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", self.port))
        s.listen(8)
        self.listener = s
        threading.Thread(target=self._accept_loop, args=(s,), daemon=True, name="relay-accept").start()

    def _accept_loop(self, lsock: socket.socket) -> None:
        while True:
            try:
                down, _ = lsock.accept()
            except OSError:
                return
            try:
                up = socket.create_connection(("127.0.0.1", self.upstream), timeout=5)
            except OSError:
                down.close()
                continue
            for s in (down, up):
                s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                s.settimeout(None)
            with self.lock:
                if self._closed or self.listener is not lsock:
                    down.close()
                    up.close()
                    return
                self.pairs.append((down, up))
                self.accepted += 1
            threading.Thread(target=self._pump, args=(up, down), daemon=True).start()
            threading.Thread(target=self._pump, args=(down, up), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        passing = self.filter(src)
        while True:
            try:
                data = src.recv(65536)
            except OSError:
                data = b""
            if not data:
                break
            out = passing(data) if passing is not None else data
            try:
                if out:
                    with self.lock:   # so that inject() lands between two chunks
                        dst.sendall(out)
            except OSError:
                break
        _shut(src, dst)

    def filter(self, src: socket.socket):
        """What passes of the bytes read from ``src``: None (everything), or a function of each chunk."""
        return None

    def connections(self) -> int:
        with self.lock:
            return sum(1 for d, _ in self.pairs if d.fileno() >= 0)

    def inject(self, data: bytes) -> int:
        """Send data toward the daemon on every open connection; returns how many got it."""
        n = 0
        with self.lock:
            for down, _ in self.pairs:
                try:
                    down.sendall(data)
                    n += 1
                except OSError:
                    pass
        return n

    def cut(self) -> None:
        """Close both sides of every connection and stop listening (new connections are refused)."""
        with self.lock:
            lsock, self.listener = self.listener, None
            pairs, self.pairs = self.pairs, []
        if lsock is not None:
            lsock.close()
        for pair in pairs:
            _shut(*pair)

    def restore(self) -> None:
        with self.lock:
            if self.listener is not None:
                return
        self._listen()

    def close(self) -> None:
        with self.lock:
            self._closed = True
        self.cut()


def garbage(rng: random.Random, n: int) -> bytes:
    """Random bytes with MAVLink 1 / 2 start markers sprinkled in (truncated, bad-CRC frames)."""
    out = bytearray(rng.randbytes(n))
    for i in range(0, n, 17):
        out[i] = rng.choice((0xFD, 0xFE))
    return bytes(out)


# ------------------------------------------------------------------------------------------------------
# the fleet

class LocalFleet:
    """The fleet as local processes: ``sitl``, ``leader`` and ``boat<ID>``, logs in ``tmp/logs``.

    ``edit(doc, fleet)`` may change the laid-out fleet document before it is written (e.g. a boat's
    ``mavlink:`` to a relay). Use as a context manager, or call ``stop()`` in a ``finally``."""

    def __init__(self, tmp: Path, path: Path = SEED6, speedup: float = 3.0, warmup: float = 6.0,
                 duration: float = 200.0):
        self.tmp = Path(tmp)
        self.speedup = speedup
        self.warmup = warmup
        self.sc = load_scenario(path)
        self.epoch = math.floor(time.time())
        self.start_time = self.epoch + warmup
        self.doc, self.base, (self.clock_port, self.monitor_port) = local_fleet(
            self.sc, self.epoch, self.start_time, duration)
        self.real = [b["id"] for b in self.doc["boats"] if b["law"] != "virtual"]
        self.virtual = [b["id"] for b in self.doc["boats"] if b["law"] == "virtual"]
        self.fleet = self.doc["fleet"]
        (self.tmp / "logs").mkdir(parents=True, exist_ok=True)
        self.procs = Processes(self.tmp / "logs")
        self.monitor: MavMonitor | None = None
        self.status: StatusWatch | None = None
        self.fleet_file = self.tmp / "fleet.resolved.yaml"
        self.relays: list[TcpRelay] = []

    # ---- identities and ports
    def boat_raw(self, boat: int) -> dict:
        return next(b for b in self.doc["boats"] if b["id"] == boat)

    def sysid(self, boat: int) -> int:
        """The SITL's sysid of a real boat: its 1-based rank among the real boats in file order."""
        sysids = (self.doc.get("sitl") or {}).get("sysids") or {}
        return sysids.get(boat, self.real.index(boat) + 1)

    def sitl_port(self, boat: int) -> int:
        return self.base + 10 * self.real.index(boat)

    def zenoh_listen(self, boat: int) -> str:
        return self.boat_raw(boat)["zenoh"]["listen"][0]

    def daemon_name(self, boat: int) -> str:
        return f"boat{boat}"

    def proc(self, name: str):
        return self.procs.procs[name]

    def relay_boat(self, boat: int) -> TcpRelay:
        """Put a TCP relay between boat's daemon and its SITL port (call before ``start``)."""
        relay = TcpRelay(self.sitl_port(boat))
        self.relays.append(relay)
        self.boat_raw(boat)["mavlink"] = f"tcp:127.0.0.1:{relay.port}"
        return relay

    def daemon_policy(self) -> dict:
        return dict(self.doc.get("daemon", {}))

    def zenoh_thresholds(self) -> dict:
        z = self.doc.get("zenoh", {})
        return {"stale_after_s": z.get("stale_after_s", 0.5), "lost_after_s": z.get("lost_after_s", 3.0),
                "lease_s": z.get("lease_s", 10.0)}

    # ---- running
    def start(self, daemon_overrides: dict[int, dict] | None = None, wait_boats: list[int] | None = None,
              withhold: tuple[str, ...] = ()) -> None:
        """Start everything, wait until every daemon (or those of ``wait_boats``) reports mode running and ticks.

        ``daemon_overrides`` {boat: {key: value}} gives that boat's daemon its own copy of the fleet file
        with those ``daemon:`` policy keys changed (e.g. ``disarm_on_exit``). ``withhold``: processes (``leader``,
        ``boat<ID>``) not started now but by ``start_withheld``."""
        self.fleet_file.write_text(yaml.safe_dump(self.doc, sort_keys=False))
        f = str(self.fleet_file)
        files = {}
        for b, over in (daemon_overrides or {}).items():
            doc = copy.deepcopy(self.doc)
            doc.setdefault("daemon", {}).update(over)
            files[b] = self.tmp / f"fleet.boat{b}.yaml"
            files[b].write_text(yaml.safe_dump(doc, sort_keys=False))
        self.monitor = MavMonitor(self.monitor_port)
        self.procs.start("sitl", [PY, "-m", "sitl", "--fleet", f, "--base-port", str(self.base),
                                  "--epoch", str(self.epoch), "--speedup", str(self.speedup),
                                  "--out", f"127.0.0.1:{self.clock_port}", "--out", f"127.0.0.1:{self.monitor_port}",
                                  "--out-stride", "0", "--status-interval", "2",
                                  "--underway-until-armed"])   # as fleet up: a late daemon finds its boat in its slot
        wait_for(lambda: math.isfinite(self.monitor.sim_time()) or self._check_alive(),
                 "the SITL's telemetry on its --out stream")
        self._commands = {}
        if self.virtual:
            self._commands["leader"] = [PY, "-m", "usvctl", "leader", "--fleet", f, "--clock",
                                        f"mavlink:udpin:127.0.0.1:{self.clock_port}"]
        for b in self.real:
            self._commands[self.daemon_name(b)] = [PY, "-m", "usvctl", "run", "--fleet", str(files.get(b, f)),
                                                   "--boat", str(b)]
        for name, cmd in self._commands.items():
            if name not in withhold:
                self.procs.start(name, cmd)
        self.status = StatusWatch(self.fleet, [self.zenoh_listen(b) for b in self.real])

        def running():
            self._check_alive()
            return all((d := self.status.latest(b)) is not None and d["mode"] == "running" and d["ticks"] > 0
                       for b in (self.real if wait_boats is None else wait_boats))
        wait_for(running, "every daemon running", 0.2)

    def start_withheld(self, name: str) -> None:
        """Start a process that ``start`` withheld."""
        self.procs.start(name, self._commands[name])

    def _check_alive(self, allowed_dead: tuple[str, ...] = ()) -> bool:
        dead = [(n, rc) for n, rc in self.procs.died() if n not in allowed_dead]
        if dead:
            raise AssertionError(f"processes died: {dead}\n{self.logs_tail([n for n, _ in dead])}")
        return False

    def assert_alive(self, except_: tuple[str, ...] = ()) -> None:
        self._check_alive(except_)

    def wait_sim(self, t: float, allowed_dead: tuple[str, ...] = ()) -> None:
        """Wait until the SITL's time reaches t (s), checking that every process lives."""
        wait_for(lambda: self._check_alive(allowed_dead) or self.monitor.sim_time() >= t, f"SITL time {t:.1f} s",
                 0.05)

    def sitl_dt(self) -> float:
        """The SITL's physics step [s], from its readiness line (``usv-sitl ready ... dt=0.02``)."""
        log = self.tmp / "logs" / "sitl.log"
        line = wait_for(lambda: next((ln for ln in log.read_text(errors="replace").splitlines()
                                      if ln.startswith("usv-sitl ready")), None), "the SITL's readiness line")
        return float(line.rsplit("dt=", 1)[1].split()[0])

    def sched_time(self) -> float:
        """The schedule's time now (SITL time - warmup)."""
        return self.monitor.sim_time() - self.warmup

    def logs_tail(self, names: list[str] | None = None, n: int = 30) -> str:
        out = []
        for name in names or list(self.procs.procs):
            p = self.tmp / "logs" / f"{name}.log"
            if p.exists():
                lines = p.read_text(errors="replace").splitlines()[-n:]
                out.append(f"--- {name}.log ---\n" + "\n".join(lines))
        return "\n".join(out)

    def stop(self) -> None:
        """Stop every process (daemons first, so that they go neutral), then the watchers."""
        try:
            daemons = [self.daemon_name(b) for b in self.real]
            self.procs.stop([n for n in daemons + ["leader"] if n in self.procs.procs])
            self.procs.stop()
        finally:
            for r in self.relays:
                r.close()
            if self.status is not None:
                self.status.close()
            if self.monitor is not None:
                self.monitor.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
