"""Offline fleet simulation: every boat of a scenario in one process, deterministic.

The water is the core plant (``usvctl.core.plant``: seed Eq. 1, RK4, the boats' actuators) and every boat
is flown by the per-boat controller the daemons run (``usvctl.core.controller``), so ``sim`` and ``check``
run the very maneuver the daemons fly. Two evaluations:

- ``zoh`` (default): each controller at its rate with zero-order hold, as a daemon on a boat does
  (sample, compute, hold the actuator commands until the next tick);
- ``continuous``: the controllers evaluated at every RK4 stage, the idealised closed loop the seed
  analyses (used by the proofs), with the forces the mixers make.

Each tick visits the boats in topological order (of the roles flown then: an ``assign: auto`` change gives
boats new neighbours), so a follower sees its neighbours' accelerations for the forces they command at that
same instant (what a neighbour publishes on the bus, seed Eq. 2).

``sim.warmup_s`` starts the run that much earlier, the boats moved back along the leader's path and
flying the starting shape (``fleet up`` gives its daemons the same warm-up); only t >= 0 is recorded.

Faults (the scenario's ``faults:``, zoh only) take a boat off the bus at a time:
``silent`` (its states stop reaching the others: stale, then lost), ``killed`` (its daemon dies: its token
goes at once, its autopilot holds the last commands for ``RC_OVERRIDE_TIME_S`` and then goes neutral). The
boats then hear each other through the pure neighbour table (``usvctl.core.neighbours``) with the fleet's
freshness thresholds, and their failsafes act as they would on the water.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usvctl.config import Scenario
from usvctl.config.scenario import states_earlier
from usvctl.config.deploy import daemon_policy, freshness_thresholds, lag_command, safety_filter
from usvctl.core.controller import BoatController, ControlOutput, Estimate, Measurement
from usvctl.core.estimator import FleetEstimator
from usvctl.core.mixer import mixer_from_config
from usvctl.core.neighbours import NeighbourTable
from usvctl.core.plant import Plant
from usvctl.core.sensors import Sensors
from usvctl.core.state_codec import NeighbourState

RC_OVERRIDE_TIME_S = 3.0   # ArduPilot's default: how long an autopilot holds the last override of a dead daemon
_NAN2 = (math.nan, math.nan)
_NAN6 = (math.nan,) * 6


@dataclass
class BoatTrace:
    """Per boat, per recorded instant: outputs, desired values, errors, guards, saturation, failsafe mode, and
    the current its estimator found."""

    outputs: list = field(default_factory=list)
    desired: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    guards: list = field(default_factory=list)
    saturated: list = field(default_factory=list)
    modes: list = field(default_factory=list)
    current: list = field(default_factory=list)   # the current the boat's laws compensated (its estimate)
    safety: list = field(default_factory=list)    # ids of the hulls whose barrier changed the law's output

    def add(self, out: ControlOutput | None) -> None:
        if out is None or out.result is None:    # a virtual vehicle, or a boat whose daemon is dead
            self.safety.append(())
            self.current.append(_NAN2)
            self.outputs.append(_NAN2)
            self.desired.append(_NAN2)
            self.errors.append(_NAN2)
            self.guards.append(None)
            self.saturated.append(False)
            self.modes.append("none" if out is not None else "killed")
            return
        self.safety.append(tuple([c.boat for c in out.safety.active]) if out.safety is not None and out.safety.active
                           else ())
        self.current.append((out.drift.cx, out.drift.cy))
        self.outputs.append(out.result.outputs)
        self.desired.append(out.desired)
        self.errors.append(out.result.errors)
        self.guards.append(out.result.guard)
        self.saturated.append(out.saturated)
        self.modes.append(out.mode)


@dataclass
class SimResult:
    scenario: Scenario
    t: np.ndarray                 # (K,)
    states: np.ndarray            # (K, N, 6) in scenario boat order
    F: np.ndarray                 # (K, N) force actually applied
    T: np.ndarray                 # (K, N)
    F_law: np.ndarray             # (K, N) what the law asked
    T_law: np.ndarray
    boats: dict[int, BoatTrace]
    ids: list[int]
    plant_steps: int = 0          # RK4 steps of the plant (each moves every real hull: boat-steps / hulls)

    def column(self, boat_id: int) -> int:
        return self.ids.index(boat_id)


class _Bus:
    """The bus between the simulated boats when faults are injected: one neighbour table everyone hears."""

    def __init__(self, sc: Scenario):
        stale, lost = freshness_thresholds(sc)
        self.table = NeighbourTable([b.id for b in sc.boats], 0, stale, lost)
        for b in sc.boats:
            self.table.on_alive(b.id, True)
        self.seq = {b.id: 0 for b in sc.boats}

    def publish(self, boat: int, t: float, nb) -> None:
        if not math.isfinite(nb.x):
            return
        self.seq[boat] += 1
        self.table.on_state(NeighbourState(boat, 0, self.seq[boat], t, nb.x, nb.y, nb.theta, nb.vx, nb.vy,
                                           nb.omega, nb.ax, nb.ay, nb.alpha, True))

    def views(self, t: float, neighbours) -> dict:
        return {j: self.table.neighbour(j, t) for j in neighbours}


class _Fleet:
    """The controllers of a scenario around one plant; ``control(t)`` runs every boat's tick.

    The plant is the real water and hulls (the file's ``environment:`` and ``truth:``); the controllers fly
    their own model (``vessel:``, ``actuators:``). In zoh mode each tick the sensors sample the water
    (noise, latency, loss), the estimator of every boat takes the sample (compensation on) and carries it
    over the latency it expects, and the controllers fly on that, as a daemon does."""

    def __init__(self, sc: Scenario, mode: str = "zoh"):
        self.sc = sc
        self.ids = [b.id for b in sc.boats]
        index = {i: k for k, i in enumerate(self.ids)}
        self.order = [index[i] for i in sc.formation.order]
        self._order_tree = sc.formation   # the roles whose order ``order`` is (``assign: auto`` changes them)
        policy = daemon_policy(sc)
        self.timeout, self.reattach, self.leader_from_file = (policy.neighbour_timeout_s, policy.reattach,
                                                              policy.leader_from_file)
        self.ctrls = [self._controller(b) for b in sc.boats]
        self.real = [k for k, b in enumerate(sc.boats) if b.law != "virtual"]
        self.hulls = {sc.boats[k].id for k in self.real}
        self.row = {k: r for r, k in enumerate(self.real)}   # a real boat's row in the plant
        self.heard: dict[int, tuple] = {}   # without a bus: each hull's newest published state and its time
        env = sc.environment
        reals = [sc.boats[k] for k in self.real]
        start = states_earlier(sc, sc.warmup_s) if sc.warmup_s > 0 else {b.id: b.initial for b in reals}
        self.plant = Plant([b.truth_vessel for b in reals], [mixer_from_config(b.truth_actuators) for b in reals],
                           [start[b.id] for b in reals], env.water, env.thruster_tau_s)
        self.plant.t = -sc.warmup_s
        self.sensors = Sensors(len(reals), env)
        self.exact_sensors = not (self.sensors.noisy or env.latency_s > 0 or env.loss > 0)
        comp = sc.compensation
        self.estimator = None
        if comp.on and mode == "zoh":
            self.estimator = FleetEstimator([b.vessel for b in reals], [self.ctrls[k].mixer for k in self.real],
                                            np.array([b.lag_s for b in reals]), comp.position_m, comp.heading_deg,
                                            comp.velocity_mps, comp.yaw_rate_dps, comp.latency_s)
        n = len(self.ids)
        self.states: list = [tuple(map(float, start.get(b.id, b.initial))) for b in sc.boats]
        self.outs: list[ControlOutput | None] = [None] * n
        self.commands = np.zeros((len(self.real), 2))
        self.faults = sorted(sc.faults, key=lambda f: f.at)
        self.bus = _Bus(sc) if (self.faults or not self.exact_sensors) else None
        self.dead_since: dict[int, float] = {}

    def sense(self, t: float) -> tuple[float, dict, np.ndarray] | None:
        """What the controllers know at real time t: (their clock, {k: own}, which boats got a sample), or
        None while the first sample is still on its way."""
        if self.exact_sensors:
            stamp, z, received = t, self.plant.measure(), None
        else:
            got = self.sensors.deliver(t, self.plant.measure())
            if got is None:
                return None
            stamp, z, received = got
        est = self.estimator
        if est is None:
            owns = {k: Measurement(*z[r].tolist()) for r, k in enumerate(self.real)}
            return stamp, owns, received
        est.observe(stamp, z, received)
        now = stamp + self.sc.compensation.latency_s
        ahead = est.forecast(now) if now > stamp else est
        owns = {k: Estimate(*e) for k, e in zip(self.real, ahead.estimates())}
        return now, owns, received

    def _controller(self, b) -> BoatController:
        return BoatController(b, self.sc.formation, 0.0, self.timeout, safety_filter(self.sc, b.id), self.reattach,
                              self.leader_from_file, lag_command(self.sc, b.id, 1.0 / self.sc.controller_rate_hz))

    def _others(self, me: int, t: float) -> dict:
        """Every other hull as this boat hears it: {id: (newest state, age)} from the bus (a quiet or dead
        one at its last state), or without a bus the states published this tick or the last."""
        if self.bus is not None:
            table = self.bus.table
            out = {}
            for j in self.hulls:
                last = table.last_state(j) if j != me else None
                if last is not None:
                    out[j] = (last, t - last.stamp)
            return out
        return {j: (nb, t - when) for j, (nb, when) in self.heard.items() if j != me}

    # ---- faults
    def _silent(self, boat: int, t: float) -> bool:
        return any(f.boat == boat and f.at <= t < f.at + f.duration for f in self.faults)

    def _killed(self, k: int, t: float) -> bool:
        boat = self.ids[k]
        dead = any(f.boat == boat and f.kind == "killed" and f.at <= t < f.at + f.duration for f in self.faults)
        if dead and boat not in self.dead_since:
            self.dead_since[boat] = t
            self.bus.table.on_alive(boat, False)
        elif not dead and boat in self.dead_since:   # the daemon restarts: a new controller, a new token
            del self.dead_since[boat]
            self.ctrls[k] = self._controller(self.sc.boats[k])
            self.bus.table.on_alive(boat, True)
        return dead

    # ---- one control tick
    def control(self, t: float, owns: dict | None = None, received=None) -> None:
        """Every boat's controller at its clock t, in topological order; actuator commands for the plant.
        ``owns``: each real boat's estimate or measurement (default: its exact measurement); a boat whose
        sample was lost (``received`` False) does not tick: its autopilot holds the last commands."""
        fresh: dict[int, tuple] = {}   # without a bus, the views: what the boats so far published this tick
        bus = self.bus
        tree = self.sc.formation.tree(t)
        if tree is not self._order_tree:   # new roles: neighbours first in their order
            index = {i: k for k, i in enumerate(self.ids)}
            self.order, self._order_tree = [index[i] for i in tree.order], tree
        for k in self.order:
            b, ctrl = self.sc.boats[k], self.ctrls[k]
            if bus is not None and self._killed(k, t):
                self.outs[k] = None
                continue
            if ctrl.virtual:
                out = ctrl.step(t, None, {})
                nb = out.published
                self.states[k] = (nb.x, nb.y, nb.theta, math.hypot(nb.vx, nb.vy), 0.0, nb.omega)
            else:
                if received is not None and not received[self.row[k]]:
                    continue
                own = owns[k] if owns is not None else Measurement.of_state(self.states[k], self.plant.current)
                # the whole fleet (a re-attaching boat may need any of them); a boat later in the order is unheard
                views = bus.table.views(t) if bus is not None else dict(fresh)
                out = ctrl.step(t, own, views, self._others(b.id, t) if ctrl.safety is not None else None)
                if bus is None:
                    self.heard[b.id] = (out.published, t)
            self.outs[k] = out
            fresh[b.id] = (out.published, "fresh")
            if bus is not None and not self._silent(b.id, t):
                bus.publish(b.id, t, out.published)
        commands = self.commands.tolist()   # filled on floats, written back at once
        for r, k in enumerate(self.real):
            out = self.outs[k]
            if out is not None:
                commands[r] = out.commands
            elif self.ids[k] in self.dead_since and t - self.dead_since[self.ids[k]] >= RC_OVERRIDE_TIME_S:
                commands[r] = (0.0, 0.0)   # the autopilot's override timed out: neutral
        if commands:   # (no real hull: nothing to write, and numpy cannot broadcast [] into (0, 2))
            self.commands[:] = commands

    def forces(self, t: float, x: np.ndarray) -> tuple[list, list]:
        """F, T of the real hulls with every controller evaluated on plant state x at time t (continuous)."""
        rows = np.where(np.isfinite(x).all(axis=1)[:, None], x, math.nan).tolist()   # an RK4 stage may hold inf
        for r, k in enumerate(self.real):
            self.states[k] = tuple(rows[r])
        self.control(t)     # continuous evaluation: the exact state, as the seed's analysis assumes
        return [self.outs[k].F for k in self.real], [self.outs[k].T for k in self.real]

    def take_plant_state(self) -> bool:
        """Copy the plant's rows into the fleet's states (a hull that stopped being finite becomes all
        NaN, never an infinity, so its followers go neutral); False once every hull has diverged."""
        st = self.plant.state
        rows = st.tolist()
        if not math.isfinite(sum(map(sum, rows))):   # a NaN or an infinity somewhere: find the hulls
            finite = np.isfinite(st).all(axis=1)
            st[~finite] = math.nan
            rows = st.tolist()
        else:
            finite = None
        for r, k in enumerate(self.real):
            self.states[k] = tuple(rows[r])
        return bool(rows) if finite is None else bool(finite.any())   # no hull at all: False, as before

    def applied(self) -> tuple[list, list, list, list]:
        """Per boat: applied F, T (what the plant gets) and the law's F, T."""
        n = len(self.ids)
        F, T, Fl, Tl = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
        Fp, Tp = self.plant.F.tolist(), self.plant.T.tolist()
        for r, k in enumerate(self.real):
            F[k], T[k] = Fp[r], Tp[r]
            out = self.outs[k]
            if out is not None:
                Fl[k], Tl[k] = out.F_law, out.T_law
        return F, T, Fl, Tl


def simulate(scenario: Scenario, evaluation: str | None = None, progress=None) -> SimResult:
    """Run a scenario for its duration; ``progress(t)`` is called now and then when given."""
    sc = scenario
    mode = evaluation or sc.evaluation
    if mode == "continuous" and sc.faults:
        raise ValueError("faults need the controllers' own rate: use evaluation zoh")
    fleet = _Fleet(sc, mode)
    plant = fleet.plant
    dt = sc.dt
    tick = 1.0 / sc.controller_rate_hz
    substeps = max(1, round(tick / dt)) if mode == "zoh" else 1
    if mode == "zoh":
        dt = tick / substeps  # the physics step divides the controller period exactly
    t0 = -sc.warmup_s       # a warm-up flies the starting shape before t = 0 (not recorded), as fleet up does
    n_steps = int(round((sc.duration - t0) / dt))
    every = sc.record_every * substeps
    first_recorded = int(round(-t0 / dt))
    rec_t, rec_x, rec_F, rec_T, rec_Fl, rec_Tl = [], [], [], [], [], []
    traces = {b.id: BoatTrace() for b in sc.boats}

    def record(t: float) -> None:
        F, T, Fl, Tl = fleet.applied()
        rec_t.append(t)
        rec_x.append(list(fleet.states))
        rec_F.append(F)
        rec_T.append(T)
        rec_Fl.append(Fl)
        rec_Tl.append(Tl)
        for bid, out in zip(fleet.ids, fleet.outs):
            traces[bid].add(out)

    for step in range(n_steps + 1):
        t = t0 + step * dt
        if step % substeps == 0:
            if mode == "continuous":
                fleet.control(t)
            else:
                sensed = fleet.sense(t)
                if sensed is not None:
                    fleet.control(*sensed)
                    if fleet.estimator is not None:
                        fleet.estimator.sent(sensed[0] - sc.compensation.latency_s, fleet.commands)
            plant.actuate(fleet.commands, 0.0 if mode == "continuous" else dt)
            if step >= first_recorded and (step - first_recorded) % every == 0:
                record(t)
        elif mode == "zoh":
            plant.actuate(fleet.commands, dt)
        if step == n_steps:
            advanced = step
            break
        if mode == "continuous":
            plant.advance(dt, forces=lambda tau, x: fleet.forces(t + tau, x))
        else:
            plant.advance(dt)
        if not fleet.take_plant_state():  # every boat has diverged
            record(t + dt)
            advanced = step + 1
            break
        if progress is not None and step % 500 == 0:
            progress(t)
    if progress is not None:
        progress(sc.duration)
    return SimResult(sc, np.array(rec_t), np.array(rec_x), np.array(rec_F), np.array(rec_T), np.array(rec_Fl),
                     np.array(rec_Tl), traces, fleet.ids, advanced)
