"""Offline fleet simulation: every boat of a scenario in one process, deterministic.

Truth physics is seed Eq. 1 (``usvctl.core.model``) integrated with fixed-step RK4. The controllers run
either at their own rate with zero-order hold (``zoh``, as a daemon on a boat does: sample, compute,
hold F and T until the next tick) or evaluated continuously at every RK4 stage (``continuous``, the
idealised closed loop the seed analyses, used by the proofs). Each tick visits the boats in
topological order, so a follower sees its neighbours' accelerations for the forces they command at
that same instant (what a neighbour publishes on the bus, seed Eq. 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usvctl.core import laws
from usvctl.config import BoatConfig, Scenario
from usvctl.core.laws import Neighbour, Own
from usvctl.core.mixer import PropellerRudder, mixer_from_config
from usvctl.core.model import FleetParams, derivatives, rk4_step, rk4_step_scalar, world_accelerations

SCALAR_FLEET_MAX = 12   # up to this many boats plain-float RK4 beats numpy's per-call overhead
_NAN2 = (math.nan, math.nan)
_NAN6 = (math.nan,) * 6


@dataclass
class BoatTrace:
    """Per boat, per recorded instant: outputs, desired values, errors, guards, saturation."""

    outputs: list = field(default_factory=list)
    desired: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    guards: list = field(default_factory=list)
    saturated: list = field(default_factory=list)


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

    def column(self, boat_id: int) -> int:
        return self.ids.index(boat_id)


class FleetController:
    """All boats' laws for one scenario: ``step(t, states) -> (F, T)``, remembering what each law saw.

    ``states`` is a list of per-boat state tuples (plain floats: the laws are scalar code); virtual
    vehicles' entries are replaced by their states on their paths.
    """

    def __init__(self, scenario: Scenario):
        self.sc = scenario
        self.ids = [b.id for b in scenario.boats]
        index = {i: k for k, i in enumerate(self.ids)}
        self.order = [index[i] for i in scenario.formation.order]
        self.boats = scenario.boats
        self.mixers = [mixer_from_config(b.actuators) if b.actuators else None for b in scenario.boats]
        n = len(self.ids)
        self.F, self.T = [0.0] * n, [0.0] * n
        self.F_law, self.T_law = [0.0] * n, [0.0] * n
        self.last: dict[int, tuple] = {}

    @staticmethod
    def virtual_state(boat: BoatConfig, t: float) -> tuple[tuple, Neighbour]:
        """State and neighbour data of a virtual vehicle: on its path, heading tangent (seed Eq. 15)."""
        q = boat.trajectory.at(t)
        th, om, al = q.heading()
        return (q.x, q.y, th, math.hypot(q.vx, q.vy), 0.0, om), Neighbour(q.x, q.y, q.vx, q.vy, q.ax, q.ay, th, om, al)

    def step(self, t: float, states: list) -> tuple[list, list]:
        """Every boat's F, T at time t, in topological order so each sees its neighbours' commanded accelerations."""
        seen: dict[int, Neighbour] = {}
        desired = self.sc.formation.desired
        for k in self.order:
            b = self.boats[k]
            if b.law == "virtual":
                states[k], seen[b.id] = self.virtual_state(b, t)
                self.last[b.id] = (None, None, False)
                continue
            own = Own(*states[k])
            if b.law == "track":
                q = b.trajectory.at(t)
                res = laws.track_point(own, b.vessel, b.d, (q.x, q.y), (q.vx, q.vy), (q.ax, q.ay), b.lam)
                want = ((q.x, q.y), None)
            elif b.law == "lpsi":
                want = desired(b.id, t)
                res = laws.lpsi(own, seen[b.neighbours[0]], want[0], want[1], b.vessel, b.d, b.lam)
            else:
                want = desired(b.id, t)
                res = laws.ll(own, seen[b.neighbours[0]], seen[b.neighbours[1]], want[0], want[1],
                              b.vessel, b.d, b.lam)
            F, T, saturated = res.F, res.T, False
            mixer = self.mixers[k]
            if mixer is not None:
                mix = mixer.to_commands(F, T, own.u) if isinstance(mixer, PropellerRudder) else mixer.to_commands(F, T)
                F, T, saturated = mix.F, mix.T, mix.saturated
            self.F_law[k], self.T_law[k], self.F[k], self.T[k] = res.F, res.T, F, T
            x, y, th, u, v, r = own
            if not math.isfinite(th):  # a diverged boat (an RK4 stage may hold an infinity): NaN to its followers
                seen[b.id] = Neighbour(*(math.nan,) * 9)
                self.last[b.id] = (res, want, saturated)
                continue
            ax, ay, al = world_accelerations(b.vessel, th, u, v, r, F, T)
            c, s = math.cos(th), math.sin(th)
            seen[b.id] = Neighbour(x, y, u * c - v * s, u * s + v * c, ax, ay, th, r, al)
            self.last[b.id] = (res, want, saturated)
        return self.F, self.T


def simulate(scenario: Scenario, evaluation: str | None = None, progress=None) -> SimResult:
    """Run a scenario for its duration; ``progress(t)`` is called now and then when given."""
    sc = scenario
    mode = evaluation or sc.evaluation
    ctrl = FleetController(sc)
    real_idx = [k for k, b in enumerate(sc.boats) if b.law != "virtual"]
    scalar = len(real_idx) <= SCALAR_FLEET_MAX
    fp = FleetParams([b.vessel for b in sc.boats])
    states = [tuple(map(float, b.initial)) for b in sc.boats]
    ctrl.step(0.0, states)  # places the virtual vehicles
    dt = sc.dt
    tick = 1.0 / sc.controller_rate_hz
    substeps = max(1, round(tick / dt)) if mode == "zoh" else 1
    if mode == "zoh":
        dt = tick / substeps  # the physics step divides the controller period exactly
    n_steps = int(round(sc.duration / dt))
    every = sc.record_every * substeps

    rec_t, rec_x, rec_F, rec_T, rec_Fl, rec_Tl = [], [], [], [], [], []
    traces = {b.id: BoatTrace() for b in sc.boats}

    def record(t: float) -> None:
        rec_t.append(t)
        rec_x.append(list(states))
        rec_F.append(list(ctrl.F))
        rec_T.append(list(ctrl.T))
        rec_Fl.append(list(ctrl.F_law))
        rec_Tl.append(list(ctrl.T_law))
        for bid, (res, want, sat) in ctrl.last.items():
            tr = traces[bid]
            if res is None:
                tr.outputs.append(_NAN2)
                tr.desired.append(_NAN2)
                tr.errors.append(_NAN2)
                tr.guards.append(None)
                tr.saturated.append(False)
                continue
            tr.outputs.append(res.outputs)
            tr.desired.append(want[0] if want[1] is None else (want[0].value, want[1].value))
            tr.errors.append(res.errors)
            tr.guards.append(res.guard)
            tr.saturated.append(sat)

    def controls(t: float, x: np.ndarray):
        return ctrl.step(t, [tuple(row) for row in x.tolist()])

    for step in range(n_steps + 1):
        t = step * dt
        if step % substeps == 0:
            ctrl.step(t, states)
            if step % every == 0:
                record(t)
        if step == n_steps:
            break
        _advance(mode, scalar, states, real_idx, ctrl, sc, fp, t, dt, controls)
        if not any(math.isfinite(sum(states[k])) for k in real_idx):  # every boat has diverged
            record(t + dt)
            break
        if progress is not None and step % 500 == 0:
            progress(t)
    if progress is not None:
        progress(sc.duration)
    return SimResult(sc, np.array(rec_t), np.array(rec_x), np.array(rec_F), np.array(rec_T), np.array(rec_Fl),
                     np.array(rec_Tl), traces, ctrl.ids)


def _advance(mode, scalar, states, real_idx, ctrl, sc, fp, t, dt, controls) -> None:
    """One physics step of every real boat, in place: ZOH (plain-float or numpy RK4) or continuous.

    A boat whose state stops being finite becomes all-NaN (never an infinity), so that the laws of its
    followers go neutral (guard ``non_finite``) and the rest of the fleet runs on.
    """
    if scalar and mode == "zoh":
        F, T, boats = ctrl.F, ctrl.T, sc.boats
        for k in real_idx:
            try:
                nxt = rk4_step_scalar(boats[k].vessel, states[k], F[k], T[k], dt)
            except (ValueError, OverflowError):  # math.cos of an infinity
                nxt = _NAN6
            states[k] = nxt if math.isfinite(sum(nxt)) else _NAN6
        return
    with np.errstate(all="ignore"):
        if mode == "continuous":
            rows = _rk4_closed_loop(np.array(states), t, dt, fp, controls).tolist()
        else:
            rows = rk4_step(np.array(states), np.array(ctrl.F), np.array(ctrl.T), fp, dt).tolist()
    for k in real_idx:
        states[k] = tuple(rows[k]) if math.isfinite(sum(rows[k])) else _NAN6


def _rk4_closed_loop(x: np.ndarray, t: float, dt: float, fp: FleetParams, controls) -> np.ndarray:
    """RK4 with the controllers evaluated at every stage (continuous evaluation)."""

    def f(tt, xx):
        F, T = controls(tt, xx)
        return derivatives(xx, np.array(F), np.array(T), fp)

    k1 = f(t, x)
    k2 = f(t + dt / 2, x + dt / 2 * k1)
    k3 = f(t + dt / 2, x + dt / 2 * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
