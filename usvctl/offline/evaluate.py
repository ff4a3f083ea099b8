"""Judge a networked run from what the boats really did: a SITL (or field) trace.csv -> the results of `usvctl sim`.

The trace holds the real boats' states and forces on the simulator's clock; the virtual leaders are put
back on their paths, and each follower's outputs (l, psi or l1, l2 of its point p, seed Eq. 9, 30) and
errors against the formation's desired values are computed from the positions, so that ``metrics``,
``figures`` and ``usvctl check``'s verdicts apply unchanged.

Boats lost during the run (``lost``: {boat: schedule time its daemon died}, as ``fleet up`` records them):
from the first death on, every follower is judged by replaying its ``BoatController`` (with re-attachment,
as the daemons fly) on the recorded positions, the dead boats lost from their deaths: its outputs, errors
and failsafe modes are those of the law it then flew, to the neighbours it re-attached to, not to the
dead boat it no longer follows. The replay starts its blends at the trace's instants, not at the daemon's
ticks, so errors within a blend differ a little from the daemon's; once blended they are the same.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from usvctl.config import Scenario
from usvctl.core.frames import offset_point, wrap_pi
from usvctl.offline.trace import TRACE_FIELDS, read_trace
from usvctl.core.controller import BoatController, Measurement, virtual_vehicle
from usvctl.core.laws import Neighbour
from usvctl.offline.sim import BoatTrace, SimResult

_NAN2 = (math.nan, math.nan)


def result_from_trace(sc: Scenario, header: list[str], table: np.ndarray, t_offset: float = 0.0,
                      lost: dict[int, float] | None = None) -> SimResult:
    """A SimResult from a trace whose time column plus t_offset is the scenario's schedule time."""
    col = {name: k for k, name in enumerate(header)}
    t = table[:, col["t"]] + t_offset
    ids = [b.id for b in sc.boats]
    K, N = len(t), len(ids)
    states = np.full((K, N, 6), np.nan)
    F, T = np.zeros((K, N)), np.zeros((K, N))
    for k, b in enumerate(sc.boats):
        if b.law == "virtual":
            for i, ti in enumerate(t):
                states[i, k] = virtual_vehicle(b.trajectory, float(ti))[0]
            continue
        names = [f"{f}_{b.id}" for f in TRACE_FIELDS]
        missing = [n for n in names if n not in col]
        if missing:
            raise ValueError(f"trace has no column {missing[0]} for boat {b.id}")
        block = table[:, [col[n] for n in names]]
        states[:, k], F[:, k], T[:, k] = block[:, :6], block[:, 6], block[:, 7]
    traces = {b.id: BoatTrace() for b in sc.boats}
    index = {i: k for k, i in enumerate(ids)}
    for b in sc.boats:
        tr = traces[b.id]
        for i, ti in enumerate(t):
            outputs, want = _outputs(sc, b, states[i], index, float(ti))
            tr.outputs.append(outputs)
            tr.desired.append(want)
            if b.law in ("lpsi", "ll"):
                e0 = outputs[0] - want[0]
                e1 = wrap_pi(outputs[1] - want[1]) if b.law == "lpsi" else outputs[1] - want[1]
                tr.errors.append((e0, e1))
            elif b.law == "track":
                tr.errors.append((outputs[0] - want[0], outputs[1] - want[1]))
            else:
                tr.errors.append(_NAN2)
            tr.guards.append(None)
            tr.saturated.append(False)
            tr.modes.append("none")
            tr.current.append(_NAN2)
    if lost:
        _replay_after_losses(sc, t, states, traces, index, lost)
    return SimResult(sc, t, states, F, T, F.copy(), T.copy(), traces, ids)


def _replay_after_losses(sc: Scenario, t: np.ndarray, states: np.ndarray, traces: dict, index: dict,
                         lost: dict[int, float]) -> None:
    """Outputs, errors and modes of every follower from the first death on, by its own controller replayed
    on the recorded states (module docstring); a dead boat's own record is marked ``killed``."""
    first = min(lost.values())
    ctrls = {b.id: BoatController(b, sc.formation, 0.0, reattach=True) for b in sc.boats if b.law in ("lpsi", "ll")}
    # from the last instant before the first death: each controller has then flown its own neighbours, as the
    # daemons had (a controller re-attaches only after that)
    start = max(int(np.searchsorted(t, first)) - 1, 0)
    for i, ti in enumerate(t):
        if i < start:
            continue
        views = {}
        for b in sc.boats:
            x, y, th, u, v, r = states[i, index[b.id]]
            c, s = math.cos(th), math.sin(th)
            dead = b.id in lost and ti >= lost[b.id]
            views[b.id] = (None, "lost") if dead else (Neighbour(x, y, u * c - v * s, u * s + v * c, 0.0, 0.0, th, r, 0.0),
                                                       "fresh")
        for bid, ctrl in ctrls.items():
            tr = traces[bid]
            if bid in lost and ti >= lost[bid]:
                tr.modes[i] = "killed"
                tr.errors[i] = tr.outputs[i] = tr.desired[i] = _NAN2
                continue
            out = ctrl.step(float(ti), Measurement.of_state(states[i, index[bid]]), views)
            tr.outputs[i], tr.desired[i], tr.errors[i] = out.result.outputs, out.desired, out.result.errors
            tr.modes[i] = out.mode


def _outputs(sc: Scenario, b, row: np.ndarray, index: dict, t: float):
    """(outputs, desired) of boat b at one instant, from positions only."""
    if b.law == "virtual":
        return _NAN2, _NAN2
    x, y, th = row[index[b.id], :3]
    px, py = offset_point(x, y, th, b.d)
    if b.law == "track":
        q = b.trajectory.at(t)
        return (px, py), (q.x, q.y)
    want = sc.formation.desired(b.id, t)
    m = sc.formation.member(b.id, t)   # the role flown at t (an assign: auto change gives another)
    nbs = [row[index[j]] for j in m.neighbours]
    if m.law == "lpsi":
        nx, ny, nth = nbs[0][:3]
        l = math.hypot(px - nx, py - ny)
        return (l, wrap_pi(math.atan2(py - ny, px - nx) - nth)), (want[0].value, want[1].value)
    l1 = math.hypot(px - nbs[0][0], py - nbs[0][1])
    l2 = math.hypot(px - nbs[1][0], py - nbs[1][1])
    return (l1, l2), (want[0].value, want[1].value)


def evaluate_trace(sc: Scenario, trace: Path, t_offset: float = 0.0, t_start: float = -math.inf,
                   t_end: float = math.inf, lost: dict[int, float] | None = None) -> SimResult:
    """The result of a trace file between schedule times t_start and t_end (the maneuver's span); ``lost``:
    boats whose daemons died, with the schedule time of each death."""
    header, table = read_trace(trace)
    t = table[:, header.index("t")] + t_offset
    table = table[(t >= t_start - 1e-9) & (t <= t_end + 1e-9)]
    return result_from_trace(sc, header, table, t_offset, lost)
