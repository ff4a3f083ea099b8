"""The simulator's main loop: boats (autopilot + streams + encoder) around one vectorised fleet.

One tick of dt (1 / rate_hz, integer microseconds, so simulated time is exact):
  1. hull contacts of the state at the current time (``sitl.contacts``): counted, logged, a STATUSTEXT from
     both boats, a row of the contacts CSV as each one ends;
  2. every autopilot updates at the current time (RC input, mode, mix -> servo PWM);
  3. the fleet physics steps dt with the actuator commands of those PWMs (``usvctl.core.plant``);
  4. time advances; sensor noise is drawn; every boat builds the messages now due;
  5. outgoing frames go through loss / latency and are delivered (sockets, tlog); a trace row.
Input is applied between ticks: in real time as it arrives, in lockstep at step boundaries.
"""

from __future__ import annotations

import collections
import struct
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from usvctl.core import frames
from usvctl.core.mixer import mixer_from_config
from usvctl.core.plant import Plant
from usvctl.core.sensors import Sensors
from usvctl.core.trajectory import carried_along
from usvctl.offline.trace import TraceWriter
from usvctl.service.signals import stop_on_signals

from sitl import commands, telemetry
from sitl.autopilot import Autopilot
from sitl.contacts import Contact, ContactDetector, ContactLog, contacts_path
from sitl.counters import Counters
from sitl.environment import LinkFaults
from sitl.fleet_file import BoatSpec, FleetSpec
from sitl.geo import Geodetic
from sitl.injections import Injections
from sitl.link import Links
from sitl.lockstep import ControlServer, parse, stats_reply
from sitl.mav import mavlink, new_encoder
from sitl.params import Params, param_table
from sitl.record import Tlog, tlog_paths
from sitl.signing import BoatSigning

LOCKSTEP_EPOCH_S = 1767225600  # 2026-01-01T00:00:00Z: a fixed Unix time base makes lockstep repeatable


@dataclass
class Options:
    base_port: int = 5760
    outs: list[tuple[str, int]] = field(default_factory=list)
    out_stride: int = 0
    out_boats: tuple[int, ...] | None = None   # boats that send to outs (None: all)
    lockstep: bool = False
    control_port: int | None = None
    speedup: float = 1.0
    epoch_s: float | None = None
    tlog_dir: str | None = None
    trace_path: str | None = None
    trace_every: int = 1
    status_interval: float = 5.0
    duration: float | None = None  # real-time mode: stop after this much simulated time
    hull_radius: float | None = None  # hull contacts at 2 hull_radius (None: the fleet file's safety.hull_radius)
    contacts_path: str | None = None  # the contacts CSV (None: <trace>.contacts.csv if there is a trace)
    underway_until_armed: bool = False  # until its first arm a boat is carried in its place (``carry_underway``)
    injections: list = field(default_factory=list)   # sensor faults (``sitl.injections``, ``--inject``)


class Boat:
    """One simulated vehicle: its MAVLink identity, parameters, autopilot and streams."""

    def __init__(self, k: int, spec: BoatSpec, sim: "Simulator"):
        self.k = k
        self.spec = spec
        self.sysid = spec.sysid
        self.sim = sim
        self.mav, self.sink = new_encoder(spec.sysid, 1)
        self.signing = BoatSigning(self.mav, spec.signing_key)   # signs what mav sends once it has a key
        fwd, rev = spec.thrust_limits
        self.params = Params(param_table(spec.sysid, spec.frame, fwd, rev, sim.settings.env.thruster_tau_s))
        for name, value in spec.autopilot.items():     # the fleet file's autopilot: block, before the autopilot boots
            self.params.configure(name, float(value))
        self.ap = Autopilot(self.params, spec.frame)
        self.streams = telemetry.Streams(sim.dt_us)
        self.pending: collections.deque = collections.deque()  # (due_us, frame) under latency
        self.tlog: Tlog | None = None

    def send(self, msg) -> None:
        self.mav.send(msg)

    def on_param_change(self, name: str) -> None:
        if name in ("SIM_THRUST_FWD", "SIM_THRUST_REV"):
            spec = dict(self.spec.actuators)
            key = "thruster" if spec.get("frame") == "skid" else "propeller"
            curve = dict(spec[key])
            curve["max_forward"] = self.params["SIM_THRUST_FWD"]
            curve["max_reverse"] = self.params["SIM_THRUST_REV"]
            spec[key] = curve
            self.sim.plant.set_mixer(self.k, mixer_from_config(spec))
        elif name == "SIM_THR_TC":
            self.sim.plant.tau[self.k] = self.params["SIM_THR_TC"]


class Simulator:
    def __init__(self, fleet: FleetSpec, opts: Options):
        self.spec = fleet
        self.opts = opts
        self.settings = fleet.settings
        self.dt_us = fleet.settings.dt_us
        self.dt = self.dt_us / 1e6
        self.tick_count = 0
        self.t_us = 0
        self.counters = Counters()
        env = fleet.settings.env
        self.plant = Plant([b.vessel for b in fleet.boats], [b.mixer for b in fleet.boats],
                           [b.initial for b in fleet.boats], env.water, env.thruster_tau_s)
        self.boats = [Boat(k, b, self) for k, b in enumerate(fleet.boats)]
        self.sensors = Sensors(len(self.boats), env)
        self.faults = LinkFaults(env)
        self.injections = Injections(list(opts.injections), [b.id for b in fleet.boats])
        self.geo = Geodetic(fleet.origin)
        self.alt = fleet.origin[2]
        self.ekf_origin_en = self.plant.state[:, :2].copy()
        self.origin_latlon_e7 = []
        for b in fleet.boats:
            lat, lon, _ = frames.geodetic_from_local(b.initial[0], b.initial[1], 0.0, fleet.origin)
            self.origin_latlon_e7.append((int(round(lat * 1e7)), int(round(lon * 1e7))))
        if opts.epoch_s is not None:
            self.epoch_us = int(round(opts.epoch_s * 1e6))
        else:
            self.epoch_us = LOCKSTEP_EPOCH_S * 1_000_000 if opts.lockstep else int(time.time() * 1e6)
        for b in self.boats:        # the GPS time at boot (ArduPilot's update_signing_timestamp)
            b.signing.clock(self.epoch_us / 1e6)
        self.links: Links | None = None
        self.control: ControlServer | None = None
        self.trace: TraceWriter | None = None
        self.contacts = ContactDetector([b.id for b in fleet.boats],
                                        opts.hull_radius if opts.hull_radius is not None else fleet.hull_radius)
        self.contact_log: ContactLog | None = None
        self._k_of_id = {b.spec.id: b.k for b in self.boats}
        # boats still on their initial motion (``Options.underway_until_armed``): released at their first arm
        self.underway = np.full(len(self.boats), bool(opts.underway_until_armed))
        # with a formation path and start: the path's time at this simulator's t = 0 (its epoch, when the boats
        # are in their initial states), and those states, which a boat not yet armed is carried from
        self._carry_from = ((self.epoch_us / 1e6 - fleet.start_s, [tuple(b.initial) for b in fleet.boats])
                            if fleet.path is not None and fleet.start_s is not None else None)
        self._stop_event = threading.Event()
        self._last_status = time.monotonic()

    # -- set-up / tear-down ---------------------------------------------------------------------------
    def ports(self) -> list[int]:
        return [self.opts.base_port + 10 * k for k in range(len(self.boats))]

    def open_records(self) -> None:
        """tlog and trace files (before any socket, so that a bad path is a config error)."""
        if self.opts.tlog_dir:
            for boat, path in zip(self.boats, tlog_paths(self.opts.tlog_dir, [b.sysid for b in self.boats])):
                boat.tlog = Tlog(path)
        if self.opts.trace_path:
            self.trace = TraceWriter(self.opts.trace_path, [b.spec.id for b in self.boats])
            self.trace.row(0.0, self.plant.state, self.plant.F, self.plant.T)
        path = self.opts.contacts_path or (contacts_path(self.opts.trace_path) if self.opts.trace_path else None)
        if path:
            self.contact_log = ContactLog(path)

    def open_sockets(self) -> None:
        self.links = Links(self.ports(), self.opts.outs, self.counters, lockstep=self.opts.lockstep,
                           out_stride=self.opts.out_stride, out_boats=self.opts.out_boats)
        if self.opts.lockstep:
            port = self.opts.control_port if self.opts.control_port is not None else self.opts.base_port + 9
            self.control = ControlServer(port)
            self.links.watch_extra(self.control.sock, ("extra", ("accept", None)))

    def open(self) -> None:
        self.open_records()
        self.open_sockets()

    def ready_line(self) -> str:
        parts = [f"usv-sitl ready vessels={len(self.boats)}", f"tcp={','.join(map(str, self.ports()))}",
                 f"sysids={','.join(str(b.sysid) for b in self.boats)}", f"dt={self.dt!r}"]
        if self.control is not None:
            parts.append(f"control={self.control.port}")
        signed = [str(b.sysid) for b in self.boats if b.signing.active]
        if signed:
            parts.append(f"signed={','.join(signed)}")     # sysids that boot with a signing key (never the key)
        return " ".join(parts)

    def close(self) -> None:
        for b in self.boats:
            if b.tlog is not None:
                b.tlog.close()
        if self.trace is not None:
            self.trace.close()
        if self.contact_log is not None:
            self.contact_log.close(list(self.contacts.open.values()))
            self.contact_log = None
        if self.control is not None:
            self.control.close()
        if self.links is not None:
            self.links.close()

    # -- the core cycle -------------------------------------------------------------------------------
    def apply(self, msgs: list) -> None:
        now = self.t_us
        unix = self.epoch_us + now
        for k, msg in msgs:
            b = self.boats[k]
            try:
                took = commands.handle(b, msg, now, self.counters)
            except Exception:  # a field pymavlink decoded but we could not use: never stop
                self.counters["handler_error"] += 1
                continue
            if took and b.tlog is not None:   # a GCS's tlog holds both directions; so does the boat's
                b.tlog.write(unix, msg.get_msgbuf())
        if msgs:
            self.flush()

    def flush(self) -> None:
        """Send what every boat encoded, through loss and latency, to its links and tlog."""
        now = self.t_us
        lat = self.faults.latency_us
        unix = self.epoch_us + now
        for b in self.boats:
            frames_out = b.sink.take()
            deliver = []
            for f in frames_out:
                if self.faults.dropped():
                    self.counters["tx_lost"] += 1
                elif lat:
                    b.pending.append((now + lat, f))
                else:
                    deliver.append(f)
            while b.pending and b.pending[0][0] <= now:
                deliver.append(b.pending.popleft()[1])
            if deliver:
                self.counters["tx_frames"] += len(deliver)
                if b.tlog is not None:
                    for f in deliver:
                        b.tlog.write(unix, f)
                self.links.send(b.k, deliver)

    def tick(self) -> None:
        now = self.t_us
        n = len(self.boats)
        for b in self.boats:
            b.signing.clock((self.epoch_us + now) / 1e6)
        self.check_contacts()      # the state at `now` (the trace's previous row): announced in this tick's flush
        target = np.empty((n, 2))
        for k, b in enumerate(self.boats):
            b.ap.update(now, self.dt)
            target[k] = b.ap.actuator_command()
        before = self.plant.state.copy() if self.underway.any() else None
        self.plant.step(target, self.dt)
        if before is not None:
            self.carry_underway(before)
        self.tick_count += 1
        self.t_us = self.tick_count * self.dt_us
        noise = self.sensors.draw()
        due = [b.streams.due(self.t_us) for b in self.boats]
        if any(due):
            st = self.plant.state
            pos = st[:, :2] + noise[:, :2] if self.sensors.noisy else st[:, :2]
            theta = st[:, 2] + noise[:, 2] if self.sensors.noisy else st[:, 2]
            t = self.t_us / 1e6
            glitch = self.injections.position(t)
            if glitch is not None:
                pos = pos + glitch
            snap = telemetry.Snapshot(self.t_us, self.epoch_us, pos, self.plant.ground_velocity(), theta,
                                      st[:, 5], self.ekf_origin_en, self.geo, self.injections.clock_us(t))
            for k, names in enumerate(due):
                b = self.boats[k]
                for name in names:
                    try:
                        b.mav.send(telemetry.build(name, b.mav, snap, k, b.ap, self.alt, self.origin_latlon_e7[k]))
                    except (struct.error, ValueError, OverflowError):  # a value the field cannot hold
                        self.counters["telemetry_error"] += 1
        self.flush()
        if self.trace is not None and self.tick_count % self.opts.trace_every == 0:
            self.trace.row(self.t_us / 1e6, self.plant.state, self.plant.F, self.plant.T)

    def carry_underway(self, before: np.ndarray) -> None:
        """Boats not yet armed once keep their initial state relative to the formation's path: they move and
        turn with it from their initial states (``core.trajectory.carried_along``, the same move that places
        them for a warm-up), so a daemon that starts late finds its boat where the fleet file put it, heading
        offsets and all (``Options.underway_until_armed``). Without a path and a start (a fleet of SITL boats
        only) they keep their body velocity and heading and the current carries them. An armed boat is
        released to the physics for good."""
        for k, b in enumerate(self.boats):
            if self.underway[k] and b.ap.armed:
                self.underway[k] = False
        if not self.underway.any():
            return
        if self._carry_from is not None:
            t0, initial = self._carry_from
            t = (self.tick_count + 1) * self.dt          # the time of the state being made
            water, path = self.plant.water, self.spec.path
            c0, c1 = water.current_at(0.0), water.current_at(t)
            for k in np.flatnonzero(self.underway):
                self.plant.state[k] = carried_along(path, initial[k], t0, t0 + t, c0, c1)
            return
        th, u, v = before[:, 2], before[:, 3], before[:, 4]
        c, s = np.cos(th), np.sin(th)
        ground = np.stack([u * c - v * s, u * s + v * c], axis=1) + self.plant.current
        carried = before.copy()
        carried[:, :2] += self.dt * ground
        self.plant.state[self.underway] = carried[self.underway]

    def check_contacts(self) -> None:
        """Hull contacts at the current time: counted, logged, announced by both boats, recorded."""
        started, ended = self.contacts.update(self.t_us / 1e6, self.plant.state)
        for c in started:
            self.counters["contacts"] += 1
            self._announce(c, mavlink.MAV_SEVERITY_WARNING, "Hull contact with boat {other}: {d:.2f} m",
                           f"contact boats {c.a}-{c.b} began at {c.min_distance_m:.3f} m")
        for c in ended:
            if self.contact_log is not None:
                self.contact_log.write(c)
            self._announce(c, mavlink.MAV_SEVERITY_INFO, "Hull contact with boat {other} over, min {d:.2f} m",
                           f"contact boats {c.a}-{c.b} ended: closest {c.min_distance_m:.3f} m at "
                           f"t={c.min_at_s:.2f}s, began t={c.start_s:.2f}s")
        if self.counters["contacts"]:
            self.counters["contacts_now"] = len(self.contacts.open)

    def _announce(self, c: Contact, severity: int, text: str, log: str) -> None:
        print(f"usv-sitl t={self.t_us / 1e6:.2f}s {log} (2 x hull radius {self.contacts.touch_m:g} m)",
              file=sys.stderr, flush=True)
        for me, other in ((c.a, c.b), (c.b, c.a)):
            msg = text.format(other=other, d=c.min_distance_m).encode()[:50]
            self.boats[self._k_of_id[me]].send(self.boats[self._k_of_id[me]].mav.statustext_encode(severity, msg))

    def status(self, force: bool = False) -> None:
        now = time.monotonic()
        if force or (self.opts.status_interval > 0 and now - self._last_status >= self.opts.status_interval):
            self._last_status = now
            self.counters["clients_now"] = self.links.n_clients() if self.links else 0
            print(self.counters.line(self.t_us / 1e6, len(self.boats)), file=sys.stderr, flush=True)

    # -- modes of running -----------------------------------------------------------------------------
    def run(self) -> int:
        stop_on_signals(self._stop_event)
        try:
            return self.run_lockstep() if self.opts.lockstep else self.run_realtime()
        finally:
            self.status(force=True)
            self.close()

    def run_realtime(self) -> int:
        period = self.dt / self.opts.speedup
        start = time.monotonic()
        end_tick = None if self.opts.duration is None else int(round(self.opts.duration / self.dt))
        while not self._stop_event.is_set():
            if end_tick is not None and self.tick_count >= end_tick:
                break
            target = start + self.tick_count * period
            wait = target - time.monotonic()
            if wait > 0:
                msgs, _ = self.links.poll(wait)
                self.apply(msgs)
                continue
            if wait < -0.1:
                self.counters["late_ticks"] += 1
            msgs, _ = self.links.poll(0)
            self.apply(msgs)
            self.tick()
            self.status()
        return 0

    def run_lockstep(self) -> int:
        ctl = self.control
        while not self._stop_event.is_set():
            _, ready = self.links.poll(1.0)
            for kind, sock in ready:
                if kind == "accept":
                    c = ctl.accept()
                    if c is not None:
                        self.links.watch_extra(c, ("extra", ("client", c)))
                    continue
                lines = ctl.read_lines(sock)
                if lines is None:
                    self.links.unwatch(sock)
                    continue
                for line in lines:
                    if self._command(sock, line):
                        return 0
            self.status()
        return 0

    def _command(self, sock, line: str) -> bool:
        """Run one control line; True when the simulator must exit."""
        cmd, arg = parse(line, self.dt)
        ctl = self.control
        if cmd == "err":
            ctl.reply(sock, f"err {arg}")
        elif cmd == "step":
            self.apply(self.links.drain())
            for _ in range(arg):
                self.tick()
            ctl.reply(sock, f"ok {self.tick_count} {self.t_us / 1e6!r}")
        elif cmd == "time":
            ctl.reply(sock, f"ok {self.tick_count} {self.t_us / 1e6!r}")
        elif cmd == "stats":
            self.counters["clients_now"] = self.links.n_clients()
            ctl.reply(sock, stats_reply(self.counters))
        elif cmd == "quit":
            ctl.reply(sock, "ok bye")
            return True
        return False
