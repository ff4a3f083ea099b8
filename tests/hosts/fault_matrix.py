"""The fault matrix of issue 10 over the hosts fleet: each case a fault on real processes, and its figures.

seed-6: boat 1 virtual; 2 lpsi->1; 3 ll->1,2; 4 lpsi->2; 5 ll->3,4; 6 ll->3,5. Each case has a fault window
[t0, t1] of simulated time and a slot of SLOT_AFTER_S after it; ``run`` flies several cases one after the other in
one fleet (the first at FIRST_AT_S of the schedule, once the triangle is flown). A fault ends at its end's
action (SIGCONT, the rule removed, ...), a kill when the restarted process publishes its first state. Figures, all in simulated (fleet)
time, from the recordings (``recorder.py``) and the SITL's trace:

- fallback_s: for each boat that depends on the failed one (not asked of 30 % loss, the GPS glitch and the NaN or
  absurd states: no boat fails there, its states come late or wrong beside its good ones, and a dependent falls back
  only if they stop being usable), its status's ``failsafe_since`` (the fleet time of the
  tick that left ``none``) minus t0 (the newest SITL time seen before the fault was applied: an earlier time, so
  the figure is an upper bound); the largest over the dependents. Expected <= FALLBACK_S.
- stale_s (cases whose daemon stops commanding the failed boat): the boat's RC input back at trim (the first
  RC_CHANNELS sample at trim, one a physics tick) minus the SITL time of the last RC override its autopilot took
  before that sample (from the boat's tlog, which holds the frames it took when it took them). Expected <=
  RC_OVERRIDE_TIME + one physics tick (the sample that shows the lapse). (Counted from the stamp of the daemon's
  last published state instead, as it was first, the figure also holds the telemetry's age and the tick's
  time to its override: 3.04 s once in CI on a loaded host, 40 ms of simulated time at x2.)
- closest_m: the smallest distance between two hull centres in the trace from t0 to the end of the slot.
  Expected >= MIN_SEPARATION_M.
- recovery_s: from t1 (a killed process restarted at the fault's end: its first state, the boat flown again)
  to the first status time from which every follower reports failsafe ``none`` and errors within the fleet file's
  tolerance in every status to the end of the slot (at least twice, and at least HOLD_S before the slot's end).
  Expected <= RECOVERY_S.
"""

from __future__ import annotations

import math
import signal
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from usvctl.offline.trace import read_trace

FALLBACK_S = 1.0
RC_OVERRIDE_TIME = 3.0      # the SITL's (ArduPilot's) default, simulated seconds
SITL_DT = 0.02
MIN_SEPARATION_M = 1.0
RECOVERY_S = 30.0
HOLD_S = 4.0
FIRST_AT_S = 70.0           # schedule seconds: the triangle (from t = 30 over auto) is flown by then
SLOT_AFTER_S = RECOVERY_S + HOLD_S + 4.0
RESTART_S = 20.0            # a restarted process's start (imports: wall seconds, twice as many simulated at x2)
TRIM = [1500, 1500]
DEPENDS = {2: (3, 4), 3: (5, 6), 4: (5,), 5: (6,), 6: (), 1: (2, 3)}   # seed-6: who flies to whom


@dataclass
class Case:
    name: str
    boat: int                     # the failed member (1: the virtual leader)
    duration: float               # simulated seconds of the fault
    apply: Callable | None = None   # (fleet) -> None, at t0 (None: injected by the SITL)
    end: Callable | None = None     # (fleet) -> None, at t1
    stops_commands: bool = False  # its daemon stops commanding the boat (the stale-command check applies)
    inject: str | None = None     # the SITL's --inject spec, with {t0} and {d} (simulated seconds)
    dependents: tuple[int, ...] | None = None   # None: who flies to the failed boat (DEPENDS); (): nobody fails
    dead: tuple[str, ...] = ()    # processes allowed to be dead during the fault
    restarts: bool = False        # the fault ends when the restarted process flies again (its first state)

    def __post_init__(self):
        if self.dependents is None:
            self.dependents = DEPENDS[self.boat]


@dataclass
class Row:
    case: str
    t0: float
    t1: float
    fallback_s: float | None = None
    fallback_by: dict = field(default_factory=dict)
    stale_s: float | None = None
    closest_m: float | None = None
    recovery_s: float | None = None
    sitl_lag_s: float | None = None   # the SITL's clock behind the wall clock's pace over the slot (a loaded host)
    notes: list[str] = field(default_factory=list)

    def met(self, case: Case) -> dict[str, bool]:
        out = {"fallback": bool(case.dependents) and self.fallback_s is not None and self.fallback_s <= FALLBACK_S
               if case.dependents else True,
               "closest": self.closest_m is not None and self.closest_m >= MIN_SEPARATION_M,
               "recovery": self.recovery_s is not None and self.recovery_s <= RECOVERY_S}
        if case.stops_commands:
            out["stale"] = self.stale_s is not None and self.stale_s <= RC_OVERRIDE_TIME + SITL_DT + 1e-6
        return out


def _sig(name: str, sig: int):
    return lambda f: f.signal(name, sig)


def _restart(name: str):
    return lambda f: f.start_process(name)


def cases() -> list[Case]:
    """Every case of the matrix, the virtual leader's kill last (issue 10, item 4)."""
    return [
        # restarted 2 s later, as deploy/usvctl@.service does (Restart=on-failure, RestartSec=2)
        Case("kill -9 follower 3", 3, 2.0, _sig("boat3", signal.SIGKILL), _restart("boat3"), True, dead=("boat3",),
             restarts=True),
        Case("SIGSTOP follower 4 for 5 s", 4, 5.0, _sig("boat4", signal.SIGSTOP), _sig("boat4", signal.SIGCONT), True),
        Case("partition boat 3 from the bus 5 s", 3, 5.0, lambda f: f.partition(3), lambda f: f.clear("partition3")),
        Case("30 % loss on boat 4 for 20 s", 4, 20.0, lambda f: f.loss(4, 0.3), lambda f: f.clear("loss4"),
             dependents=()),
        Case("autopilot link of boat 2 cut 5 s", 2, 5.0, lambda f: f.cut_autopilot(2), lambda f: f.clear("cut2"), True),
        Case("clock of boat 3 stepped +2 s for 5 s", 3, 5.0, inject="clock-step:3@{t0}+{d}:2"),
        Case("GPS glitch 20 m for 1 s on boat 4", 4, 1.0, inject="gps-glitch:4@{t0}+{d}:20,0", dependents=()),
        Case("boat 3 publishing NaN and absurd states 5 s", 3, 5.0, lambda f: f.start_rogue(3, 5.0),
             lambda f: f.end_rogue(3), dependents=()),
        Case("kill -9 the virtual leader", 1, 5.0, _sig("leader", signal.SIGKILL), _restart("leader"),
             dead=("leader",), restarts=True),
    ]


def plan(chosen: list[Case], warmup: float) -> list[tuple[Case, float]]:
    """(case, SITL time of its fault) one slot after the other from FIRST_AT_S of the schedule."""
    out, t = [], warmup + FIRST_AT_S
    for c in chosen:
        out.append((c, t))
        t += c.duration + SLOT_AFTER_S + (RESTART_S if c.restarts else 0.0)
    return out


def injections(planned: list[tuple[Case, float]]) -> list[str]:
    return [c.inject.format(t0=f"{t0:g}", d=f"{c.duration:g}") for c, t0 in planned if c.inject]


def end_of(planned: list[tuple[Case, float]]) -> float:
    c, t0 = planned[-1]
    return t0 + c.duration + SLOT_AFTER_S + (RESTART_S if c.restarts else 0.0)


def fly(fleet, planned: list[tuple[Case, float]]) -> list[tuple[float, float, float]]:
    """Apply each case at its time on the running fleet; returns each (t0, the end's action, t1) as applied (SITL
    seconds; t1 is later than the action when the fault ends with a restarted process flying again)."""
    windows = []
    for c, at in planned:
        allowed = c.dead
        fleet.wait_sim(at)
        if c.apply is None:              # the SITL injects it at exactly its time
            windows.append((at, at + c.duration, at + c.duration))
            fleet.wait_sim(at + c.duration)
            continue
        t0 = fleet.sim_time()            # at or before the fault: the figures from it are upper bounds
        c.apply(fleet)
        fleet.wait_sim(t0 + c.duration, allowed)
        t1 = fleet.sim_time()            # at or before its end: the recovery counted from it is an upper bound
        c.end(fleet)
        back = fleet.first_stamp_after(c.boat, t1) - fleet.epoch if c.restarts else t1
        windows.append((t0, t1, back))   # restarted: back when the new process publishes its first state
    fleet.wait_sim(end_of(planned))
    return windows


def _status_time(doc: dict) -> float | None:
    t = doc.get("time")
    return t if isinstance(t, (int, float)) and math.isfinite(t) else None


def measure(fleet, c: Case, t0: float, t_end: float, t1: float, slot_end: float, trace) -> Row:
    """The figures of one case (module docstring); times in SITL seconds, statuses' in fleet time."""
    ep, tol_l, tol_a = fleet.epoch, fleet.sc.tolerance_l, fleet.sc.tolerance_angle
    row = Row(c.name, t0, t1)
    # fallback: each dependent's first status after t0 not in `none`, its failsafe_since
    for d in c.dependents:
        docs = [s for s in fleet.status.get(d, []) if (st := _status_time(s)) is not None and ep + t0 < st <= ep + t1 + 2]
        before = [s for s in fleet.status.get(d, []) if (st := _status_time(s)) is not None and st <= ep + t0]
        if before and before[-1].get("failsafe") != "none":
            row.notes.append(f"boat {d} was in {before[-1]['failsafe']} before the fault")
        hit = next((s for s in docs if s.get("failsafe") not in ("none", None)), None)
        if hit is None:
            row.fallback_by[d] = None
            continue
        since = hit.get("failsafe_since")
        row.fallback_by[d] = (round(since - (ep + t0), 3), hit["failsafe"]) if isinstance(since, (int, float)) else None
    lat = [v[0] for v in row.fallback_by.values() if v is not None]
    if c.dependents and len(lat) == len(c.dependents):
        row.fallback_s = max(lat)
    # stale command: the failed boat's RC input back at trim, after the last state its daemon published before it
    if c.stops_commands:
        trim = next((e for e in fleet.rc.get(c.boat, []) if t0 < e["t"] <= t_end + RC_OVERRIDE_TIME + 1.0
                     and e["rc"] == TRIM), None)
        last = None if trim is None else max([t for t in fleet.overrides_taken(c.boat) if t < trim["t"]],
                                             default=None)
        if trim is None:
            row.notes.append("its RC input never came back to trim during the fault")
        elif last is None:
            row.notes.append("its tlog holds no RC override before its RC input came back to trim")
        else:
            row.stale_s = round(trim["t"] - last, 3)
    # real time: how far the SITL fell behind its pace over the slot (wall seconds; the figures stay simulated)
    clock = [(w, t) for w, t in fleet.clock if t0 <= t <= slot_end]
    if clock:
        w0, s0 = clock[0]
        row.sitl_lag_s = round(max((w - w0) - (t - s0) / fleet.speedup for w, t in clock), 3)
    # closest approach of two hulls in the trace
    header, table = trace
    cols = {n: k for k, n in enumerate(header)}
    boats = [b for b in fleet.real if f"x_{b}" in cols]
    rows = (table[:, 0] >= t0) & (table[:, 0] <= slot_end)
    if rows.any():
        xy = np.stack([np.stack([table[rows, cols[f"x_{b}"]], table[rows, cols[f"y_{b}"]]], 1) for b in boats], 1)
        dmin = math.inf
        for i in range(len(boats)):
            for j in range(i + 1, len(boats)):
                dmin = min(dmin, float(np.min(np.hypot(*(xy[:, i] - xy[:, j]).T))))
        row.closest_m = round(dmin, 3)
    # recovery: from t1, the first status time from which every follower reports well to the end of the slot
    def ok(s):
        e = s.get("errors") or []
        return (s.get("failsafe") == "none" and len(e) == 2 and all(v is not None for v in e)
                and abs(e[0]) <= tol_l and abs(e[1]) <= (tol_a if fleet.law(s["boat"]) == "lpsi" else tol_l))
    since, last_bad = [], {}
    for b in fleet.real:
        docs = [(st - ep, s) for s in fleet.status.get(b, []) if (st := _status_time(s)) is not None
                and t1 <= st - ep <= slot_end]
        seen = [(t, ok(s)) for t, s in docs]
        bad = [k for k, (_, good) in enumerate(seen) if not good]
        well = seen[bad[-1] + 1:] if bad else seen
        since.append(well[0][0] if len(well) >= 2 else math.inf)
        if bad:
            last_bad[b] = docs[bad[-1]]
        elif len(well) < 2:
            last_bad[b] = (None, {"failsafe": f"{len(well)} statuses in the slot"})
    tr = max(since, default=math.inf)
    if tr + HOLD_S <= slot_end:
        row.recovery_s = round(max(0.0, tr - t1), 3)
    else:   # say who was not well, and how, at the last status that was not (the row shows it when it fails)
        for b, (t, s) in sorted(last_bad.items()):
            e = [None if v is None else round(v, 2) for v in (s.get("errors") or [])]
            at = "" if t is None else f" at {t:.1f} s"
            row.notes.append(f"boat {b}{at}: {s.get('failsafe')} {s.get('reason', '')!r} errors {e}".rstrip())
    return row


def run(fleet_factory, chosen: list[Case], after_start=None) -> list[tuple[Case, Row]]:
    """Fly ``chosen`` in one hosts fleet (``fleet_factory()`` -> a HostsFleet not yet started); (case, row) each."""
    fleet = fleet_factory()
    planned = plan(chosen, fleet.warmup)
    fleet.inject = injections(planned)
    try:
        fleet.start()
        if after_start is not None:
            after_start(fleet)
        windows = fly(fleet, planned)
        fleet.read()
    finally:
        fleet.stop()
    trace = read_trace(fleet.out / "sitl-trace.csv")
    rows = []
    ends = [at for _, at in planned[1:]] + [end_of(planned)]
    for (c, at), (t0, t_end, t1), nxt in zip(planned, windows, ends):
        rows.append((c, measure(fleet, c, t0, t_end, t1, min(t1 + SLOT_AFTER_S, nxt) - 0.5, trace)))
    return rows


def table(rows: list[tuple[Case, Row]]) -> str:
    def f(v, unit=""):
        return "-" if v is None else f"{v:.2f}{unit}"
    lines = [f"{'case':<44} {'fallback':>9} {'stale cmd':>9} {'closest':>8} {'recovery':>9} {'SITL lag':>8}  met",
             f"{'(expected)':<44} {'<= 1 s':>9} {'<= 3.02 s':>9} {'>= 1 m':>8} {'<= 30 s':>9} {'(wall)':>8}"]
    for c, r in rows:
        m = r.met(c)
        verdict = "met" if all(m.values()) else "NOT met: " + ", ".join(k for k, v in m.items() if not v)
        lines.append(f"{c.name:<44} {f(r.fallback_s, ' s') if c.dependents else 'n/a':>9} "
                     f"{f(r.stale_s, ' s') if c.stops_commands else 'n/a':>9} {f(r.closest_m, ' m'):>8} "
                     f"{f(r.recovery_s, ' s'):>9} {f(r.sitl_lag_s, ' s'):>8}  {verdict}" + (f"  ({'; '.join(r.notes)})" if r.notes else ""))
    return "\n".join(lines)
