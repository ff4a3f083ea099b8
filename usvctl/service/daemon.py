"""``usvctl run``: the per-boat daemon. Autopilot over MAVLink, neighbours over Zenoh, the core's law between.

Each control tick (default 20 Hz, on the autopilot's clock so that a speeded-up SITL works): read the
boat's state from its telemetry, its neighbours' from the bus (extrapolated to the tick), evaluate the law
the formation assigns to the boat, mix F, T into thruster commands, send them as RC overrides (or
MANUAL_CONTROL), and publish the boat's own state with the acceleration it now commands (seed Eq. 2).

Failsafes (the ``failsafe`` field of the status):
- ``fallback_lpsi``: an l-l boat whose neighbour has been stale or lost for longer than
  ``neighbour_timeout_s`` holds l-psi to the other one, at the distance and view angle it had then;
- ``hold_heading``: no usable neighbour (or the leader's path ended): hold the heading, F = 0, the boat
  slows down on its own drag; below 0.2 m/s, neutral;
- ``neutral``: a non-finite law output: neutral thrust;
- ``link_lost``: no autopilot heartbeat for ``heartbeat_timeout_s``: stop sending overrides (the
  autopilot's RC_OVERRIDE_TIME then makes the boat safe), report it, keep trying to reconnect;
- on SIGTERM / Ctrl-C: neutral commands, release the overrides, disarm if the policy says so, close the
  Zenoh session.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, field

from usvctl.config import deploy

from usvctl.core import laws
from usvctl.config import Scenario
from usvctl.service.formation_cmd import apply_command
from usvctl.core.frames import wrap_pi
from usvctl.core.laws import Desired, Neighbour
from usvctl.core.ardupilot_rc import OutputShaper
from usvctl.adapters.mavlink import AutopilotLink
from usvctl.adapters.zenoh_bus import Bus
from usvctl.core.state_codec import NeighbourState
from usvctl.core.mixer import DEFAULT_ACTUATORS, PropellerRudder, TwinThrusters, mixer_from_config
from usvctl.core.model import world_accelerations

log = logging.getLogger("usvctl.run")
STOPPED_SPEED = 0.2            # m/s: in hold_heading below this, neutral
OPEN_RETRY_LOG_EVERY = 30      # a link that cannot be opened is logged at the first attempt, then every 30th


class TickClock:
    """One control tick per period of the autopilot's clock: ``due(now)`` is true for the first sample of
    each new period [k T, (k + 1) T).

    Telemetry stamps are whole milliseconds and often fall exactly on a period boundary (a 20 Hz stream
    of a 50 Hz autopilot comes at 0, 60, 100, 160, 200 ms); fleet time is epoch + boot time in floating
    point, so such a sample can land a hair below the boundary. Half a millisecond of slack puts it in
    the period it belongs to; without it about one tick in five was skipped."""

    SLACK_S = 0.5e-3

    def __init__(self, period: float):
        self.period = period
        self.last = -math.inf

    def due(self, now: float) -> bool:
        k = math.floor((now + self.SLACK_S) / self.period)
        if k > self.last:
            self.last = k
            return True
        return False


@dataclass
class LoopState:
    """What the daemon knows between ticks (reported in the status)."""

    mode: str = "starting"
    failsafe: str = "none"
    law: str = ""
    errors: tuple = (math.nan, math.nan)
    guard: str | None = None
    saturated: bool = False
    F: float = 0.0
    T: float = 0.0
    ticks: int = 0
    stale_since: dict = field(default_factory=dict)
    fallback_ref: dict = field(default_factory=dict)
    theta_hold: float | None = None
    epoch: int = 0


class BoatDaemon:
    def __init__(self, scenario: Scenario, boat_id: int, mavlink: str | None = None, start: float | None = None):
        self.sc = scenario
        self.boat = scenario.boat(boat_id)
        if self.boat.law == "virtual":
            raise ValueError(f"boat {boat_id} is a virtual leader: run it with `usvctl leader`")
        self.policy = deploy.daemon_policy(scenario)
        self.start = deploy.start_time(scenario, start)
        self.url = deploy.mavlink_url(scenario, boat_id, mavlink)
        self.bus_cfg = deploy.bus_config(scenario, boat_id)
        self.origin = scenario.origin
        self.mixer = mixer_from_config(self.boat.actuators or DEFAULT_ACTUATORS)
        self.period = 1.0 / self.policy.rate_hz
        self.state = LoopState(law=self.boat.law)
        self.stop = threading.Event()
        self.link: AutopilotLink | None = None
        self.shaper = OutputShaper("skid" if isinstance(self.mixer, TwinThrusters) else "rudder")
        self.bus: Bus | None = None
        self._open_failures = 0   # consecutive failures to open the autopilot link (for the log)

    # ---- lifecycle --------------------------------------------------------------------------------------
    def run(self) -> int:
        """Run until SIGTERM / SIGINT (or ``stop`` is set); returns the exit status."""
        deploy.stop_on_signals(self.stop)
        with Bus(self.bus_cfg, self.boat.id, self.boat.neighbours) as bus:
            self.bus = bus
            bus.on_formation(self._on_formation)
            bus.serve_formation(self._formation_doc)
            try:
                while not self.stop.is_set():
                    self._session()
            finally:
                self._shutdown()
        return 0

    def _session(self) -> None:
        """One autopilot connection: wait for it, set it up, fly until the link is lost or we stop."""
        try:
            self.link = AutopilotLink(self.url)
        except OSError as exc:  # nobody listening yet (or any more): report, wait, try again
            self._open_failures += 1
            n = self._open_failures
            if n == 1 or n % OPEN_RETRY_LOG_EVERY == 0:  # once a second would flood a boat's log for hours
                log.warning("boat %d: cannot open %s: %s; retrying every second (%d attempts)", self.boat.id,
                            self.url, exc, n)
            self.link = None
            self.state.failsafe = "link_lost"
            self._publish_status(math.nan)
            self.stop.wait(1.0)
            return
        self._open_failures = 0
        log.info("boat %d: waiting for the autopilot at %s", self.boat.id, self.url)
        while not self.stop.is_set() and not self.link.wait_heartbeat(1.0):
            self._publish_status(math.nan)
            if self.link.broken:
                self.link.close()
                self.link = None
                return
        if self.stop.is_set():
            return
        log.info("boat %d: autopilot sysid %s found", self.boat.id, self.link.target_system)
        try:
            self.link.request_streams(self.policy.rate_hz)
            if self.policy.take_manual:
                self.link.set_mode("MANUAL")
            if self.policy.arm:
                self.link.arm(True)
            self.state.mode = "running"
            self.state.failsafe = "none"
            self._fly()
        except OSError as exc:  # the link failed while sending (the autopilot closed it, a cable came out)
            log.warning("boat %d: %s", self.boat.id, exc)
        if not self.stop.is_set():
            self.state.failsafe = "link_lost"
            log.warning("boat %d: autopilot link lost; overrides stopped, reconnecting", self.boat.id)
            self._publish_status(math.nan)
        self.link.close()
        self.link = None

    def _fly(self) -> None:
        """The control loop on one live link; returns when the link is lost or we stop."""
        ticks, next_beat, next_log = TickClock(self.period), 0.0, 0.0
        while not self.stop.is_set():
            self.link.wait_readable(0.02)
            self.link.poll()
            wall = time.monotonic()
            if wall >= next_beat:
                self.link.send_heartbeat()
                next_beat = wall + 1.0
            if not self.link.alive(self.policy.heartbeat_timeout_s):
                return
            tm = self.link.tm
            if not tm.complete():
                continue
            now = tm.fleet_time()
            if tm.pos_boot_s >= tm.boot_s - 1e-6 and ticks.due(now):  # tick on a fresh position
                self._tick(now)
            if wall >= next_log:
                next_log = wall + 1.0
                self._publish_status(now)
                log.info(self._log_line(now))

    def _shutdown(self) -> None:
        """Neutral thrust, overrides released, disarm if asked; the bus closes with its context.

        If the link was between sessions when the signal came, a fresh one is opened for this (best effort,
        about a second): the boat must not keep the last thrust until RC_OVERRIDE_TIME runs out."""
        if self.link is None:
            try:
                self.link = AutopilotLink(self.url)
                if not self.link.wait_heartbeat(1.0):
                    raise OSError("no heartbeat")
            except OSError as exc:
                log.warning("boat %d: stopped without reaching the autopilot (%s); RC_OVERRIDE_TIME will "
                            "neutralise it", self.boat.id, exc)
                if self.link is not None:
                    self.link.close()
                return
        try:
            self._send(0.0, 0.0, neutral=True)
            self.link.release_overrides()
            if self.policy.disarm_on_exit:
                self.link.arm(False)
            log.info("boat %d: stopped (neutral, overrides released%s)", self.boat.id,
                     ", disarmed" if self.policy.disarm_on_exit else "")
        except OSError as exc:
            log.warning("boat %d: stopped, but the last commands did not reach the autopilot: %s", self.boat.id, exc)
        self.link.close()

    # ---- control ----------------------------------------------------------------------------------------
    def _tick(self, now: float) -> None:
        b, st = self.boat, self.state
        own = self.link.tm.core_state(self.origin)
        t = now - self.start
        res = self._law(own, t, now)
        F, T = res.F, res.T
        if not (math.isfinite(F) and math.isfinite(T)):
            F = T = 0.0
            st.failsafe = "neutral"
        commands, F, T, st.saturated = self._mix(F, T, own.u)
        self._send(*commands)
        st.F, st.T, st.errors, st.guard, st.ticks = F, T, res.errors, res.guard, st.ticks + 1
        ax, ay, alpha = world_accelerations(b.vessel, own.theta, own.u, own.v, own.r, F, T)
        c, s = math.cos(own.theta), math.sin(own.theta)
        self.bus.publish_state(NeighbourState(b.id, st.epoch, 0, now, own.x, own.y, own.theta,
                                              own.u * c - own.v * s, own.u * s + own.v * c, own.r,
                                              ax, ay, alpha, True))

    def _law(self, own: laws.Own, t: float, now: float) -> laws.LawResult:
        b, st = self.boat, self.state
        if b.law == "track":
            st.failsafe = "none"
            q = b.trajectory.at(t)
            return laws.track_point(own, b.vessel, b.d, (q.x, q.y), (q.vx, q.vy), (q.ax, q.ay), b.lam)
        usable = {}
        for j in b.neighbours:
            s, status = self.bus.neighbour(j, now)
            if status == "fresh":
                st.stale_since.pop(j, None)
            else:
                st.stale_since.setdefault(j, now)
            if s is not None and now - st.stale_since.get(j, now) <= self.policy.neighbour_timeout_s:
                usable[j] = Neighbour(s.x, s.y, s.vx, s.vy, s.ax, s.ay, s.theta, s.omega, s.alpha)
        if len(usable) == len(b.neighbours):
            st.failsafe, st.fallback_ref, st.theta_hold = "none", {}, None
            want = self.sc.formation.desired(b.id, t)
            if b.law == "lpsi":
                return laws.lpsi(own, usable[b.neighbours[0]], want[0], want[1], b.vessel, b.d, b.lam)
            return laws.ll(own, usable[b.neighbours[0]], usable[b.neighbours[1]], want[0], want[1], b.vessel, b.d, b.lam)
        if usable:  # an l-l boat with one neighbour left: l-psi to it, holding the geometry it had
            (j, nb), = usable.items()
            if st.fallback_ref.get("to") != j:
                px, py = own.x + b.d * math.cos(own.theta), own.y + b.d * math.sin(own.theta)
                st.fallback_ref = {"to": j, "l": math.hypot(px - nb.x, py - nb.y),
                                   "psi": wrap_pi(math.atan2(py - nb.y, px - nb.x) - nb.theta)}
                log.warning("boat %d: neighbour lost; fallback l-psi to %d at l = %.2f m, psi = %.1f deg", b.id, j,
                            st.fallback_ref["l"], math.degrees(st.fallback_ref["psi"]))
            st.failsafe = "fallback_lpsi"
            return laws.lpsi(own, nb, Desired(st.fallback_ref["l"]), Desired(st.fallback_ref["psi"]), b.vessel, b.d, b.lam)
        if st.theta_hold is None:
            st.theta_hold = own.theta
            log.warning("boat %d: no neighbour; holding heading %.0f deg and slowing down", b.id,
                        math.degrees(own.theta))
        st.failsafe = "hold_heading"
        if abs(own.u) < STOPPED_SPEED:
            return laws.LawResult(0.0, 0.0, (own.theta, own.u), (0.0, 0.0), (0.0, 0.0), "stopped")
        return laws.hold_heading(own, b.vessel, st.theta_hold, b.lam[1])

    def _mix(self, F: float, T: float, u: float):
        if isinstance(self.mixer, PropellerRudder):
            m = self.mixer.to_commands(F, T, u)
        else:
            m = self.mixer.to_commands(F, T)
        return m.commands, m.F, m.T, m.saturated

    def _send(self, c0: float, c1: float, neutral: bool = False) -> None:
        """Thruster commands to the autopilot: RC override ch1/ch3 (ArduPilot's chain inverted, rounding shaped)
        or the same pulses as MANUAL_CONTROL (ArduPilot maps its y, z in +-1000 linearly onto RC 1000-2000 us,
        then the same dead zone and mix apply)."""
        if neutral:
            self.shaper.reset()
        ch1, ch3 = self.shaper.override(c0, c1)
        if self.policy.command == "manual_control":
            self.link.send_manual_control((ch1 - 1500) / 500.0, (ch3 - 1500) / 500.0)
        else:
            self.link.send_rc_override(ch1, ch3)

    # ---- formation commands -----------------------------------------------------------------------------
    def _on_formation(self, cmd: dict) -> None:
        try:
            change = apply_command(self.sc, cmd, self.start)
        except ValueError as exc:
            log.warning("boat %d: formation command ignored: %s", self.boat.id, exc)
            return
        self.state.epoch = int(cmd.get("epoch", self.state.epoch + 1))
        log.info("boat %d: shape %s at t = %.1f s over %.1f s", self.boat.id, change.shape, change.at, change.over)

    def _formation_doc(self) -> dict:
        return {"epoch": self.state.epoch, "start": self.start,
                "schedule": [{"at": c.at + self.start, "shape": c.shape, "over": c.over, "profile": c.profile}
                             for c in self.sc.formation.schedule]}

    # ---- reporting --------------------------------------------------------------------------------------
    def _publish_status(self, now: float) -> None:
        st = self.state
        doc = {"boat": self.boat.id, "mode": st.mode, "law": st.law, "failsafe": st.failsafe,
               "errors": [None if not math.isfinite(e) else e for e in st.errors], "guard": st.guard,
               "saturated": st.saturated, "F": st.F, "T": st.T, "ticks": st.ticks, "time": now,
               "neighbours": self.bus.neighbour_report(now) if math.isfinite(now) else {},
               "autopilot": dict(self.link.counters) if self.link else {}, "bus": self.bus.counters}
        self.bus.publish_status(doc)

    def _log_line(self, now: float) -> str:
        st = self.state
        errs = ", ".join("nan" if not math.isfinite(e) else f"{e:+.3f}" for e in st.errors)
        nbs = " ".join(f"{j}:{v['status']}" for j, v in self.bus.neighbour_report(now).items())
        return (f"boat {self.boat.id} t={now - self.start:7.1f}s {st.law} e=[{errs}] F={st.F:6.0f}N T={st.T:6.0f}Nm "
                f"{'SAT ' if st.saturated else ''}failsafe={st.failsafe} nb[{nbs}]")
