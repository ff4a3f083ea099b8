"""``usvctl run``: the per-boat daemon, a loop of I/O around the per-boat controller.

Each control tick (default 20 Hz, on the autopilot's clock so that a speeded-up SITL works): the boat's
measurement from its telemetry (``adapters.mavlink``), its neighbours from the bus (``adapters.zenoh_bus``,
extrapolated to the tick), one step of ``core.controller.BoatController`` (law, failsafes, mixer), the
actuator commands to the autopilot as RC overrides or MANUAL_CONTROL with ArduPilot's rounding shaped
(``core.ardupilot_rc.OutputShaper``), and the boat's own state with the acceleration it now commands on
the bus (seed Eq. 2). With ``compensation: on`` (the default) the measurement goes through the boat's
estimator first (``core.estimator``: the water current and a lumped force, carried over the telemetry's
latency with the commands already sent), and the controller flies on the estimate. Formation commands
and queries are taken from the bus in the same loop, so nothing else ever touches the controller. One GLOBAL_POSITION_INT reaches one RC_CHANNELS_OVERRIDE through
``AutopilotLink.poll`` -> ``Telemetry.measurement`` -> ``FleetEstimator.observe`` -> ``BoatController.step`` ->
``OutputShaper.override`` -> ``AutopilotLink.send_rc_override``.

At connect, before it arms, the daemon reads the autopilot's parameters that shape its commands (RC1 / RC3
calibration, SERVO1 / SERVO3 ranges and functions, MOT_*, FRAME_CLASS: ``core.ardupilot_rc.SETTING_NAMES``) with
PARAM_REQUEST_READ and builds its output shaping from them. An autopilot set up in a way the daemon cannot
drive (``AutopilotSettings.problems``) is refused: never armed, no override, mode ``refused`` with the reasons
in the status and an error in the log; the parameters are read again every REFUSED_RETRY_S on the same link
(a ground station may fix them; FRAME_CLASS and SERVOn_FUNCTION need a reboot, i.e. a new link) and the boat
flies once they can be driven. Parameters that do not answer within ``PARAM_TIMEOUT_S`` (an autopilot or
router that does not serve parameters) take ArduPilot's defaults, the behaviour before this check, with a
warning in the log and the status: refusing them would ground every boat behind such a link, while the
defaults are what the autopilot ships with.

Beyond the controller's failsafes (``core.controller``), the daemon's own:
- ``link_lost``: no autopilot heartbeat for ``heartbeat_timeout_s``: stop sending overrides (the
  autopilot's RC_OVERRIDE_TIME then makes the boat safe), report it, keep trying to reconnect;
- on SIGTERM / Ctrl-C: neutral commands, release the overrides, disarm if the policy says so, close the
  Zenoh session;
- HOLD ALL (``usv/<fleet>/hold``, from the ground: ``usvctl view``): neutral commands, overrides released,
  the autopilot put in HOLD (asked again every HOLD_RETRY_S until its heartbeat says HOLD, also on a new
  link), and no more commands until the daemon is restarted; the boat's state is still published from its
  telemetry, and the status carries ``hold`` (the command's id, when, and whether the autopilot is in HOLD).

A daemon that starts after the fleet (restarted after a crash) catches up with the live formation commands it
missed: a thread asks the other daemons for their formation (every CATCH_UP_EVERY_S for up to CATCH_UP_S,
until someone answers) and hands the commands of ``config.formation_catch_up`` to the control loop, which
applies them like any formation command, all or none.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time

import numpy as np

from usvctl.adapters.mavlink import ROVER_MODES, AutopilotLink, ParamRead
from usvctl.adapters.zenoh_bus import Bus
from usvctl.config import Scenario, deploy
from usvctl.config.formation_catch_up import catch_up_commands
from usvctl.core.ardupilot_rc import SETTING_NAMES, AutopilotSettings, OutputShaper
from usvctl.core.controller import BoatController, ControlOutput, Estimate
from usvctl.core.estimator import GATE_RESET_S, FleetEstimator
from usvctl.core.mixer import TwinThrusters
from usvctl.core.neighbours import FRESH, LOST
from usvctl.core.override_timing import OverrideTiming
from usvctl.core.state_codec import NeighbourState
from usvctl.service.signals import stop_on_signals

log = logging.getLogger("usvctl.run")
OPEN_RETRY_LOG_EVERY = 30      # a link that cannot be opened is logged at the first attempt, then every 30th
REFUSED_RETRY_S = 5.0          # a refused autopilot's parameters are read again this often (wall time)
CATCH_UP_S = 10.0              # a starting daemon asks the others for their formation for this long (wall time)...
CATCH_UP_EVERY_S = 1.0         # ... this often, until one answers
HOLD_RETRY_S = 0.5             # HOLD ALL: the mode change is asked again this often until the autopilot reports it


class TickClock:
    """One control tick per period T of the autopilot's clock, on the telemetry's own samples: ``due(now)`` is true
    for a sample at least T - EARLY after the last tick, and the ticks keep a grid of T so that they never run
    faster than one per period on average.

    Telemetry does not come on a grid of T: a 20 Hz stream of a 50 Hz autopilot comes every 40 or 60 ms, and its
    phase is where the stream was last requested (ArduPilot and the SITL restart a stream's schedule at
    SET_MESSAGE_INTERVAL). Buckets [k T, (k + 1) T) would hold two samples of such a stream in one period and none
    in the next for one phase in five (40, 100, 140, 200 ms: a 10 Hz controller). Here ``allowed``, the earliest
    time of the next tick, moves on by T at each tick, or to now + T - EARLY if the tick came later than that
    (no credit for a gap). So ticks are at least T - EARLY apart, the k-th tick after the first comes no earlier
    than k T - EARLY after it, and a stream at the rate whose samples are late by less than EARLY ticks on every
    sample. EARLY = T / 4 holds the 20 ms jitter of a 20 Hz stream on a 50 Hz loop."""

    EARLY = 0.25   # of a period

    def __init__(self, period: float):
        self.period = period
        self.allowed = -math.inf

    def due(self, now: float) -> bool:
        if now < self.allowed:
            return False
        self.allowed = max(self.allowed + self.period, now + (1.0 - self.EARLY) * self.period)
        return True


def _load_the_solver() -> None:
    """Import scipy (core.assignment's solver, imported there only when an assignment is solved) beside the
    start, not in the control loop: a live `assign: auto` command must not stall a flying daemon for the second
    its import takes (measured in CI: every daemon of seed-6 importing it at the command's instant at x3 lost its
    neighbours and boat 5 turned over), and a restarted daemon must not wait for it before it flies its boat
    again (it was a second of the 2.5 s `usvctl run` took to import here, and the boat coasts meanwhile). It
    costs each daemon about 40 MB of RSS."""
    import scipy.optimize  # noqa: F401


class BoatDaemon:
    def __init__(self, scenario: Scenario, boat_id: int, mavlink: str | None = None, start: float | None = None):
        self.sc = scenario
        self.boat = scenario.boat(boat_id)
        if self.boat.law == "virtual":
            raise ValueError(f"boat {boat_id} is a virtual leader: run it with `usvctl leader`")
        self.policy = deploy.daemon_policy(scenario)
        self.start = deploy.start_time(scenario, start)
        self.url = deploy.mavlink_url(scenario, boat_id, mavlink)
        self.signing_key = deploy.signing_key(scenario, boat_id)   # MAVLink 2 signing (None: unsigned link)
        self.bus_cfg = deploy.bus_config(scenario, boat_id)
        self.origin = scenario.origin
        self.controller = BoatController(self.boat, scenario.formation, self.start, self.policy.neighbour_timeout_s,
                                         deploy.safety_filter(scenario, boat_id), self.policy.reattach,
                                         self.policy.leader_from_file,
                                         deploy.lag_command(scenario, boat_id, 1.0 / self.policy.rate_hz))
        # every member is heard (the safety layer keeps clear of every hull; a re-attaching boat may fly to any)
        self.members = tuple(b.id for b in scenario.boats if b.id != boat_id)
        self.hulls = tuple(b.id for b in scenario.boats if b.id != boat_id and b.law != "virtual")
        self.period = 1.0 / self.policy.rate_hz
        self.frame = "skid" if isinstance(self.controller.mixer, TwinThrusters) else "rudder"
        self.settings = AutopilotSettings.default(self.frame)   # until the autopilot's are read (each session)
        self.shaper = self._shaper(self.settings)
        self.settings_doc: dict = {"source": "none"}  # the settings in use, for the status
        self.warning = ""               # parameters that did not answer (flown with defaults)
        self.refusal = ""               # why the autopilot cannot be driven (mode refused)
        self.stop = threading.Event()
        self.link: AutopilotLink | None = None
        self.bus: Bus | None = None
        self.mode = "starting"          # starting | waiting | running | refused (the session), for the status
        self.waiting_for: list[int] = []   # own neighbours not yet fresh (mode waiting)
        self.taken = False              # the boat was taken (MANUAL, armed) once: a new link does not wait again
        self.link_lost = False
        self.last: ControlOutput | None = None
        self.ticks = 0
        self.tick_time = math.nan       # fleet time of the last tick (the time its command is for)
        self.failsafe_since = math.nan  # fleet time the current failsafe mode began
        self.comp = scenario.compensation
        self.estimator: FleetEstimator | None = None
        self.unpublishable = 0                         # states the codec refused (non-finite, out of range)
        self._open_failures = 0   # consecutive failures to open the autopilot link (for the log)
        self._next_beat = self._next_status = 0.0   # wall times of the next heartbeat and status off the control loop
        self._sent_at = math.nan  # fleet time of the tick whose override was sent last (how long it was in force)
        self.timing = OverrideTiming()   # when the overrides really acted (RC_CHANNELS), for the estimator
        self._rc_seen = -math.inf        # fleet time of the last RC_CHANNELS taken into account
        self.hold: dict | None = None   # HOLD ALL received: {"id", "origin", "since"}; latched until restart
        self._caught_up: queue.Queue = queue.Queue()   # the fleet's formation answers, from the catch-up thread
        self._hold_asked = -math.inf    # wall time the HOLD mode was last asked for

    # ---- lifecycle --------------------------------------------------------------------------------------
    def run(self) -> int:
        """Run until SIGTERM / SIGINT (or ``stop`` is set); returns the exit status."""
        stop_on_signals(self.stop)
        with Bus(self.bus_cfg, self.boat.id, self.members, self.hulls, clock=lambda: self.link.tm.fleet_time() if self.link else math.nan) as bus:
            self.bus = bus
            bus.serve_formation(self.controller.formation_doc)
            threading.Thread(target=self._ask_the_fleet, name=f"catch-up-{self.boat.id}", daemon=True).start()
            threading.Thread(target=_load_the_solver, name="scipy", daemon=True).start()
            try:
                while not self.stop.is_set():
                    self._session()
            finally:
                self._shutdown()
        return 0

    def _session(self) -> None:
        """One autopilot connection: wait for it, set it up, fly until the link is lost or we stop."""
        try:
            self.link = AutopilotLink(self.url, signing_key=self.signing_key)
        except OSError as exc:  # nobody listening yet (or any more): report, wait, try again
            self._open_failures += 1
            n = self._open_failures
            if n == 1 or n % OPEN_RETRY_LOG_EVERY == 0:  # once a second would flood a boat's log for hours
                log.warning("boat %d: cannot open %s: %s; retrying every second (%d attempts)", self.boat.id,
                            self.url, exc, n)
            self.link, self.link_lost = None, True
            self._publish_status(math.nan)
            self.stop.wait(1.0)
            return
        self._open_failures = 0
        log.info("boat %d: waiting for the autopilot at %s%s", self.boat.id, self.url,
                 f" (MAVLink signing on, key file {deploy.signing_key_file(self.sc, self.boat.id)})"
                 if self.signing_key else "")
        warned = False
        while not self.stop.is_set() and not self.link.wait_heartbeat(1.0):
            refused = self.link.signing_refusals()
            if not warned and (refused.get("unsigned") or refused.get("bad_signature")):   # not a clock behind
                warned = True
                log.warning("boat %d: the autopilot's frames are refused by MAVLink signing (%s): is this boat's key "
                            "installed on it? (usvctl keys install)", self.boat.id,
                            ", ".join(f"{k} {v}" for k, v in refused.items()))
            self._bus_io()
            self._publish_status(math.nan)
            if self.link.broken:
                self.link.close()
                self.link = None
                return
        if self.stop.is_set():
            return
        log.info("boat %d: autopilot sysid %s found", self.boat.id, self.link.target_system)
        try:
            if self._configure():
                self.link.request_streams(self.policy.rate_hz)
                self._take_and_fly()
        except OSError as exc:  # the link failed while sending (the autopilot closed it, a cable came out)
            log.warning("boat %d: %s", self.boat.id, exc)
        if not self.stop.is_set():
            self.link_lost = True
            log.warning("boat %d: autopilot link lost; overrides stopped, reconnecting", self.boat.id)
            self._publish_status(math.nan)
        self.link.close()
        self.link = None

    def _take_and_fly(self) -> None:
        """Once the neighbours are heard (``_wait_for_neighbours``): MANUAL and arm as the policy says, then fly."""
        if not self._wait_for_neighbours():
            return
        if self.hold is None and self.policy.take_manual:
            self.link.set_mode("MANUAL")
        if self.hold is None and self.policy.arm:
            self.link.arm(True)
        self.mode, self.link_lost, self.taken = "running", False, True
        self.estimator = self._new_estimator()     # a new link: the boat is estimated afresh
        self.timing, self._rc_seen = OverrideTiming(), -math.inf
        self._fly()

    # ---- the autopilot's settings ---------------------------------------------------------------------
    def _configure(self) -> bool:
        """Read the autopilot's settings and build the shaper from them; True when it can be driven. Refused:
        mode ``refused``, nothing armed or sent, the parameters read again every REFUSED_RETRY_S until they can
        be driven; False if the link is lost or we stop first."""
        while True:
            read = self.link.read_params(list(SETTING_NAMES), idle=lambda: not self._service())
            if self.stop.is_set() or not self.link.alive(self.policy.heartbeat_timeout_s):
                return False
            settings = self._settings_of(read)
            problems = settings.problems(self.frame, self.policy.rate_hz)
            if not problems:
                self.settings, self.shaper, self.refusal = settings, self._shaper(settings), ""
                self._sent_at = math.nan
                log.info("boat %d: autopilot settings (%s): %s", self.boat.id, self.settings_doc["source"],
                         " ".join(f"{k}={v:g}" for k, v in settings.params().items()))
                return True
            if self.refusal != "; ".join(problems):
                log.error("boat %d: refusing to arm: the autopilot is set up in a way this daemon cannot drive: %s "
                          "(parameters read again every %g s)", self.boat.id, "; ".join(problems), REFUSED_RETRY_S)
            self.mode, self.refusal = "refused", "; ".join(problems)
            self._next_status = 0.0
            deadline = time.monotonic() + REFUSED_RETRY_S
            while time.monotonic() < deadline:
                self.link.wait_readable(0.05)
                self.link.poll()
                if not self._service():
                    return False

    def _shaper(self, settings: AutopilotSettings) -> OutputShaper:
        """The output shaping of an autopilot so set up, with the thrust curves the mixer allocates for."""
        mixer = self.controller.mixer
        curves = (mixer.thruster, mixer.thruster) if isinstance(mixer, TwinThrusters) else (mixer.propeller, None)
        return OutputShaper(self.frame, settings, curves)

    def _settings_of(self, read: ParamRead) -> AutopilotSettings:
        """The settings of what the autopilot answered, ArduPilot's defaults for what it did not (with a warning)."""
        missing = list(read.missing)
        source = "read" if not missing else ("defaults" if not read.values else "partly read")
        if missing:
            odd = f" (not finite: {', '.join(f'{k} = {v}' for k, v in read.odd.items())})" if read.odd else ""
            self.warning = (f"no answer from the autopilot for {len(missing)} of {len(SETTING_NAMES)} parameters "
                            f"({', '.join(missing)}){odd}: flown with ArduPilot's defaults for them")
            log.warning("boat %d: %s", self.boat.id, self.warning)
        else:
            self.warning = ""
        settings = AutopilotSettings.from_params(read.values, self.frame)
        self.settings_doc = {"source": source, "missing": missing, "values": settings.params()}
        return settings

    def _service(self) -> bool:
        """Off the control loop (reading parameters, refused): the bus, a heartbeat and a status once a second;
        False when the link is lost or we stop."""
        self._bus_io()
        wall = time.monotonic()
        if wall >= self._next_beat:
            self.link.send_heartbeat()
            self._next_beat = wall + 1.0
        if wall >= self._next_status:
            self._next_status = wall + 1.0
            self._publish_status(math.nan)
        return not self.stop.is_set() and self.link.alive(self.policy.heartbeat_timeout_s)

    def _rounds(self):
        """The loop on one live link: poll the autopilot and the bus, a heartbeat a second; yields (wall time, fleet
        time) whenever the telemetry is complete (a position, an attitude and the clock); ends when the link is lost
        or we stop."""
        next_beat = 0.0
        while not self.stop.is_set():
            self.link.wait_readable(0.02)
            self.link.poll()
            self._bus_io()
            wall = time.monotonic()
            if wall >= next_beat:
                self.link.send_heartbeat()
                next_beat = wall + 1.0
            if not self.link.alive(self.policy.heartbeat_timeout_s):
                return
            now = self.link.tm.fleet_time()
            if self.link.tm.complete() and math.isfinite(now):
                yield wall, now

    def _wait_for_neighbours(self) -> bool:
        """Before the boat is first taken (MANUAL, armed): until every own neighbour is fresh on the bus, or for
        ``wait_for_neighbours_s`` of fleet time, the boat is left to its autopilot (mode ``waiting``) and its measured
        state is published, so that the boats behind can follow it. A daemon that flew at once without its
        neighbours would hold its heading and slow down in front of the boat behind (the controller's failsafe).
        True: go on (neighbours heard, waited long enough, or HOLD ALL); False: the link was lost or we stop."""
        limit = self.policy.wait_for_neighbours_s
        if self.taken or not self.boat.neighbours or limit <= 0.0:
            return True
        ticks, next_log, until = TickClock(self.period), 0.0, math.nan
        self.mode = "waiting"
        for wall, now in self._rounds():
            views = self.bus.table.views(now)
            own = self.controller.formation.member(self.boat.id, now - self.start).neighbours   # the role's, now
            missing = [j for j in own if views.get(j, (None, LOST))[1] != FRESH]
            until = now + limit if math.isnan(until) else until
            if self.hold is not None or not missing:
                return True
            if now >= until:
                log.warning("boat %d: neighbour(s) %s not heard in %g s: flying without them (failsafe)",
                            self.boat.id, ", ".join(map(str, missing)), limit)
                return True
            self.waiting_for = missing
            self._publish_measured(now, ticks)
            if wall >= next_log:
                next_log = wall + 1.0
                self._publish_status(now)
        return False

    def _fly(self) -> None:
        """The control loop on one live link; returns when the link is lost or we stop."""
        ticks, next_log = TickClock(self.period), 0.0
        for wall, now in self._rounds():
            tm = self.link.tm
            if self.hold is not None:
                self._keep_holding(now, ticks)
            elif tm.pos_boot_s >= tm.boot_s - 1e-6 and ticks.due(now):  # tick on a fresh position
                self._tick(now)
            if wall >= next_log:
                next_log = wall + 1.0
                self._publish_status(now)
                log.info(self._log_line(now))

    def _ask_the_fleet(self) -> None:
        """The catch-up thread: the other daemons' formation answers (the session is thread-safe; nothing here
        touches the controller), handed to the control loop through a queue."""
        until = time.monotonic() + CATCH_UP_S
        while not self.stop.is_set() and time.monotonic() < until:
            try:
                answers = {b: doc for b, doc in self.bus.query_formation(timeout=CATCH_UP_EVERY_S).items()
                           if b != self.boat.id}
            except Exception as exc:  # noqa: BLE001 - a closed or failing session: the file's schedule stays
                log.warning("boat %d: could not ask the fleet for its formation: %s", self.boat.id, exc)
                return
            if answers:
                self._caught_up.put(answers)
                return
            self.stop.wait(CATCH_UP_EVERY_S)

    def _catch_up(self, answers: dict[int, dict]) -> None:
        """Apply the commands that bring this boat to the fleet's formation (``config.formation_catch_up``), all
        of them or, if one is refused, none."""
        c = self.controller
        cmds, boats = catch_up_commands(answers, c.epoch, c.formation.schedule, self.start)
        if not cmds:
            return
        schedule, epoch = list(c.formation.schedule), c.epoch
        try:
            for cmd in cmds:
                c.command(cmd)
        except ValueError as exc:
            c.formation.schedule, c.epoch = schedule, epoch
            log.warning("boat %d: the fleet's formation (epoch %d, boats %s) refused, the file's kept: %s",
                        self.boat.id, cmds[-1]["epoch"], ", ".join(map(str, boats)), exc)
            return
        log.info("boat %d: caught up with the fleet's formation, epoch %d (boats %s): %s", self.boat.id, c.epoch,
                 ", ".join(map(str, boats)), "; ".join(f"{x['shape']} at {x['at'] - self.start:.1f} s"
                                                       for x in cmds))

    def _bus_io(self) -> None:
        """Formation commands from the bus to the controller, HOLD ALL; formation queries answered (same thread)."""
        while not self._caught_up.empty():
            self._catch_up(self._caught_up.get_nowait())
        for hold in self.bus.take_hold_commands():
            self._start_hold(hold)
        for cmd in self.bus.take_formation_commands():
            try:
                change = self.controller.command(cmd)
            except ValueError as exc:
                log.warning("boat %d: formation command ignored: %s", self.boat.id, exc)
                continue
            log.info("boat %d: shape %s at t = %.1f s over %.1f s", self.boat.id, change.shape, change.at, change.over)
            if change.assign == "auto":
                m = self.controller.formation.member(self.boat.id, change.at)
                log.info("boat %d: assigned boat %d's place: %s to %s", self.boat.id,
                         self.controller.formation.era(change.at).takes[self.boat.id], m.law,
                         ", ".join(map(str, m.neighbours)))

    # ---- HOLD ALL -----------------------------------------------------------------------------------------
    def _start_hold(self, hold: dict) -> None:
        """HOLD ALL received: neutral, overrides released, autopilot to HOLD now (if linked), status at once."""
        first = self.hold is None
        since = self.hold["since"] if not first else (self.link.tm.fleet_time() if self.link else math.nan)
        self.hold = {"id": hold["id"], "origin": hold["origin"], "since": since}
        if first:
            log.warning("boat %d: HOLD ALL (id %d from %s): neutral, overrides released, autopilot to HOLD",
                        self.boat.id, hold["id"], hold["origin"] or "the ground")
        if self.link is not None and self.mode == "running" and self.link.target_system is not None:
            try:
                self._send(0.0, 0.0, neutral=True)
                self.link.release_overrides()
                self.link.set_mode("HOLD")
                self._hold_asked = time.monotonic()
            except OSError as exc:
                log.warning("boat %d: HOLD ALL did not reach the autopilot yet: %s", self.boat.id, exc)
        if self.bus is not None:
            self._publish_status(self.link.tm.fleet_time() if self.link else math.nan)

    def _holding(self) -> bool:
        """The autopilot reports HOLD in its heartbeat."""
        return self.link is not None and self.link.tm.custom_mode == ROVER_MODES["HOLD"]

    def _keep_holding(self, now: float, ticks: TickClock) -> None:
        """While held: no commands; HOLD asked again until the autopilot reports it; the state published from
        the telemetry (no commanded acceleration) so that the others and the view still see the boat."""
        wall = time.monotonic()
        if not self._holding() and wall - self._hold_asked >= HOLD_RETRY_S:
            self.link.release_overrides()
            self.link.set_mode("HOLD")
            self._hold_asked = wall
        self._publish_measured(now, ticks)

    def _publish_measured(self, now: float, ticks: TickClock) -> None:
        """The boat's state from its telemetry on the bus, once a tick on a fresh position, without a commanded
        acceleration (held or waiting: the daemon commands nothing)."""
        tm = self.link.tm
        if tm.pos_boot_s >= tm.boot_s - 1e-6 and ticks.due(now):
            z = tm.measurement(self.origin)
            try:
                self.bus.publish_state(NeighbourState(self.boat.id, self.controller.epoch, 0, now, z.x, z.y, z.theta,
                                                      z.vx, z.vy, z.r, 0.0, 0.0, 0.0, False))
            except ValueError:
                self.unpublishable += 1
            self.tick_time = now

    def _hold_doc(self) -> dict | None:
        if self.hold is None:
            return None
        return {**self.hold, "autopilot_hold": self._holding()}

    def _new_estimator(self) -> FleetEstimator | None:
        """The current and disturbance estimator of ``compensation: on`` (None: the seed's plain laws)."""
        if not self.comp.on:
            return None
        c, b = self.comp, self.boat
        return FleetEstimator([b.vessel], [self.controller.mixer], np.array([b.lag_s]), c.position_m, c.heading_deg,
                              c.velocity_mps, c.yaw_rate_dps, c.latency_s)

    def _tick(self, now: float) -> None:
        """One control tick on the telemetry of fleet time ``now``: estimate (carried over the latency the
        fleet file expects), control, command, publish."""
        z = self.link.tm.measurement(self.origin)
        own, at = z, now
        est = self.estimator
        if est is not None:
            restarts, gated, reanchored = int(est.restarts[0]), int(est.gated[0]), int(est.reanchored[0])
            if self.shaper.fine:
                self._retime(est, now)
            est.observe(now, np.array([z]))
            if est.restarts[0] != restarts and (restarts == 0 or est.restarts[0] % 100 == 0):
                log.warning("boat %d: the estimate diverged (telemetry that jumps: a faulty or spoofed autopilot "
                            "link?): started again from this measurement (%d so far)", self.boat.id, est.restarts[0])
            if est.gated[0] != gated and (gated == 0 or est.gated[0] % 100 == 0):
                log.warning("boat %d: GPS fix %.1f m from the estimate not taken (a glitch?; %d so far)",
                            self.boat.id, math.dist(z[:2], est.x[0, :2]), est.gated[0])
            if est.reanchored[0] != reanchored:
                log.warning("boat %d: GPS fixes rejected for %.0f s: the position re-anchored on them (%d so far)",
                            self.boat.id, GATE_RESET_S, est.reanchored[0])
            at = now + self.comp.latency_s
            ahead = est.forecast(at) if at > now else est
            own = Estimate(ahead.own(0), ahead.drift(0))
        others = None
        if self.controller.safety is not None:   # every hull: its daemon's state, or a relay's (relay --hull)
            others = {j: (s, at - s.stamp) for j in self.hulls if (s := self.bus.newest_hull(j)) is not None}
        out = self.controller.step(at, own, self.bus.table.views(at), others)
        held = (now - self._sent_at) / self.period if math.isfinite(self._sent_at) else None
        self._sent_at = now     # the override goes out now and is in force until the next tick's
        ch1, ch3 = self._send(*out.commands, held=held)
        if est is not None:   # what the ESCs really get, after ArduPilot's roundings and its throttle slew
            est.sent(now, np.array([self.shaper.acting(now, self.period)]))
            self.timing.sent(now + est.latency_s, ch1, ch3)
        p = out.published
        try:
            self.bus.publish_state(NeighbourState(self.boat.id, self.controller.epoch, 0, at, p.x, p.y, p.theta,
                                                  p.vx, p.vy, p.omega, p.ax, p.ay, p.alpha, True))
        except ValueError as exc:   # a value the wire cannot carry: the followers see this boat go stale
            self.unpublishable += 1
            if self.unpublishable == 1 or self.unpublishable % 100 == 0:
                log.warning("boat %d: state not published (%d so far): %s", self.boat.id, self.unpublishable, exc)
        if out.mode != (self.last.mode if self.last else "none"):
            log.warning("boat %d: failsafe %s: %s", self.boat.id, out.mode, out.reason or "all neighbours usable")
            self.failsafe_since = at
        if self._avoiding(out) != self._avoiding(self.last):
            log.warning("boat %d: safety %s", self.boat.id, self._safety_doc(out)["reason"] or "clear")
        self.last, self.ticks, self.tick_time = out, self.ticks + 1, at

    def _retime(self, est: FleetEstimator, now: float) -> None:
        """Overrides the autopilot's RC_CHANNELS shows had not acted yet (a late arrival on a starved host) act
        from the report's stamp in the estimator (``core.override_timing``). Reports newer than the position
        ``now`` wait for a later tick: nothing is moved past the telemetry the filter is about to take.

        On a fine calibration only. On a coarse one (``OutputShaper.fine`` False) the shaper's dither is large
        and timed by the tick stamps (``held``): a late override moves its time mean, a real force error that the
        estimator, told the same timing, takes in as a disturbance and the laws cancel. Re-timed alone, the
        estimator explains the motion by the late arrival instead, and that error is flown (the coarse boat of
        tests/e2e/test_autopilot_settings_e2e.py beside two busy loops: 5 runs of 20 failed, 0.2-0.5 m off in 4;
        none of 12 without). Re-timing there needs the shaper's residual corrected by the same arrivals."""
        tm = self.link.tm
        reports = tm.rc_reports
        while reports:
            t = reports[0][0] + tm.unix_at_boot_s
            if t > now + 1e-9:
                break
            _, ch1, ch3 = reports.popleft()
            if not t > self._rc_seen:   # an older report than one taken (a reordered frame), or no clock yet
                continue
            self._rc_seen = t
            late = self.timing.reported(t, ch1, ch3)
            if late is not None:
                est.late(*late)

    def _send(self, c0: float, c1: float, neutral: bool = False, held: float | None = None) -> tuple[int, int]:
        """Thruster commands to the autopilot: RC override ch1/ch3 (ArduPilot's chain inverted on the autopilot's
        settings, rounding shaped; ``held``: periods the previous override was in force) or the same pulses as
        MANUAL_CONTROL (ArduPilot maps its y, z in +-1000 linearly onto RCn_MIN..RCn_MAX, then the same dead zone
        and mix apply)."""
        if neutral:
            self.shaper.reset()
        ch1, ch3 = self.shaper.override(c0, c1, held)
        if self.policy.command == "manual_control":
            st, th = self.settings.steering, self.settings.throttle
            self.link.send_manual_control_pwm(ch1, ch3, (st.radio_min, st.radio_max), (th.radio_min, th.radio_max))
        else:
            self.link.send_rc_override(ch1, ch3)
        return ch1, ch3

    def _shutdown(self) -> None:
        """Neutral thrust, overrides released, disarm if asked; the bus closes with its context.

        If the link was between sessions when the signal came, a fresh one is opened for this (best effort,
        about a second): the boat must not keep the last thrust until RC_OVERRIDE_TIME runs out. A refused autopilot,
        or one still waiting for its neighbours, is left as it is: this daemon never armed or commanded it."""
        if self.mode in ("refused", "waiting"):   # never taken: the autopilot is left as its operator had it
            log.info("boat %d: stopped (%s: nothing sent)", self.boat.id,
                     "the autopilot was refused" if self.mode == "refused" else "still waiting for its neighbours")
            if self.link is not None:
                self.link.close()
            return
        if self.link is None:
            try:
                self.link = AutopilotLink(self.url, signing_key=self.signing_key)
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

    # ---- reporting --------------------------------------------------------------------------------------
    def _failsafe(self) -> str:
        return "link_lost" if self.link_lost else (self.last.mode if self.last else "none")

    def _publish_status(self, now: float) -> None:
        out = self.last
        errors = out.result.errors if out is not None else (math.nan, math.nan)
        reason = "autopilot link lost" if self.link_lost else (out.reason if out else "")
        doc = {"boat": self.boat.id, "mode": self.mode, "law": self.controller.boat.law, "failsafe": self._failsafe(),
               "reason": self.refusal if self.mode == "refused" else (
                   f"waiting for neighbour(s) {', '.join(map(str, self.waiting_for))}" if self.mode == "waiting" else reason),
               "warning": self.warning, "autopilot_settings": self.settings_doc,
               "errors": [None if not math.isfinite(e) else e for e in errors],
               "guard": out.result.guard if out else None,
               "saturated": out.saturated if out and self.hold is None else False,   # held: neutral, nothing saturates
               "F": out.F if out and self.hold is None else 0.0, "T": out.T if out and self.hold is None else 0.0, "ticks": self.ticks, "time": now,
               "tick_time": self.tick_time, "failsafe_since": self.failsafe_since, "unpublishable": self.unpublishable,
               "neighbours": self.bus.neighbour_report(now, self._flown_to()) if math.isfinite(now) else {},
               "autopilot": dict(self.link.counters) if self.link else {}, "bus": self.bus.counters,
               "water": self._water(), "safety": self._safety_doc(out), "hold": self._hold_doc()}
        self.bus.publish_status(doc)

    def _flown_to(self) -> list[int]:
        """The boat's own neighbours (its role's, after an ``assign: auto`` change), and those it flies to while
        re-attached (the status reports them)."""
        a = self.controller.attachment
        return list(dict.fromkeys(tuple(self.controller.boat.neighbours) + (a.neighbours if a is not None else ())))

    @staticmethod
    def _avoiding(out: ControlOutput | None) -> tuple[int, ...]:
        return tuple(c.boat for c in out.safety.active) if out is not None and out.safety is not None else ()

    def _safety_doc(self, out: ControlOutput | None) -> dict:
        """What the safety layer did on the last tick: which hulls constrained the law, and why."""
        safe = out.safety if out is not None else None
        if safe is None or not safe.active:
            return {"active": [], "infeasible": False, "reason": ""}
        return {"active": [{"boat": c.boat, "distance_m": c.distance, "closing_mps": -c.closing, "h": c.h}
                           for c in safe.active],
                "infeasible": safe.infeasible, "reason": safe.reason(self.sc.safety.min_separation)}

    def _water(self) -> dict | None:
        """The estimator's current [m/s, east, north] and force [N, world] (None without compensation)."""
        est = self.estimator
        if est is None or not est.started[0]:
            return None
        return {"current": [float(v) for v in est.x[0, 6:8]], "force": [float(v) for v in est.x[0, 8:10]],
                "restarts": int(est.restarts[0]), "gated": int(est.gated[0]), "reanchored": int(est.reanchored[0]),
                "retimed": self.timing.retimed}

    def _log_line(self, now: float) -> str:
        out = self.last
        errs = ", ".join("nan" if not math.isfinite(e) else f"{e:+.3f}"
                         for e in (out.result.errors if out else (math.nan, math.nan)))
        nbs = " ".join(f"{j}:{v['status']}" for j, v in self.bus.neighbour_report(now, self._flown_to()).items())
        F, T = (out.F, out.T) if out else (0.0, 0.0)
        water = self._water()
        w = "" if water is None else (" current=[{:+.2f},{:+.2f}] force=[{:+.0f},{:+.0f}]N".format(
            *water["current"], *water["force"]))
        return (f"boat {self.boat.id} t={now - self.start:7.1f}s {self.controller.boat.law} e=[{errs}] F={F:6.0f}N T={T:6.0f}Nm "
                f"{'SAT ' if out and out.saturated else ''}failsafe={self._failsafe()}{w} nb[{nbs}]")
