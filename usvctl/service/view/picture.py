"""What the page shows of a live fleet, kept from the bus: boats, ghosts, links, statuses, schedule, alerts.

Fed by ``live.LiveFeed`` (states, liveliness tokens, statuses, the daemons' formation answers); read with
``snapshot()``, a JSON-ready document sent to every page. Fleet time "now" is the newest state stamp heard
(the fleet's own clock, which a SITL may run faster than the wall's). Statuses are judged recent by the wall
clock of their arrival (they come once a second).
"""

from __future__ import annotations

import copy
import math
from collections import deque
from dataclasses import dataclass, field

from usvctl.config import Scenario, deploy
from usvctl.core.formation import ShapeChange, desired_centre
from usvctl.core.neighbours import FRESH, LOST, STALE, NeighbourTable
from usvctl.core.state_codec import NeighbourState, fleet_tag

STATUS_RECENT_S = 3.0      # a status older than this (wall) no longer tells how its boat sees its links
ALERTS_KEPT = 100
RANK = {FRESH: 0, STALE: 1, LOST: 2}
_UNSEEN = object()        # no value seen yet (``FleetPicture._seen``)


def limits(boat) -> dict | None:
    """F and T limits of a twin-thruster boat (its feasible parallelogram's extremes), None otherwise."""
    act = boat.actuators or {}
    th = act.get("thruster")
    if act.get("frame", "skid") != "skid" or not isinstance(th, dict):
        return None
    hi, lo, b = float(th.get("max_forward", 0)), float(th.get("max_reverse", 0)), float(act.get("separation", 1))
    return {"F": [-2.0 * lo, 2.0 * hi], "T": [-0.5 * b * (hi + lo), 0.5 * b * (hi + lo)]}


def fleet_info(sc: Scenario, mode: str) -> dict:
    """The page's static description of the fleet: boats, laws, neighbours, shapes, origin, start."""
    return {"type": "hello", "mode": mode, "fleet": deploy.fleet_name(sc) if mode == "live" else sc.name,
            "name": sc.name, "origin": list(sc.origin), "start": deploy.start_time(sc, None) if mode == "live" else 0.0,
            "duration": sc.duration, "shapes": sorted(sc.formation.shapes),
            "boats": [{"id": b.id, "law": b.law, "neighbours": list(b.neighbours), "d": b.d, "side": b.side,
                       "limits": limits(b)} for b in sc.boats]}


@dataclass
class Alert:
    id: int
    wall: float
    boat: int
    kind: str
    text: str


@dataclass
class FleetPicture:
    sc: Scenario
    start: float
    status_recent_s: float = STATUS_RECENT_S
    statuses: dict[int, tuple[float, dict]] = field(default_factory=dict)   # boat -> (wall, its view for the page)
    alerts: deque = field(default_factory=lambda: deque(maxlen=ALERTS_KEPT))
    epoch: int = 0

    def __post_init__(self) -> None:
        cfg = deploy.bus_config(self.sc, None)
        self.ids = [b.id for b in self.sc.boats]
        self.boats = {b.id: b for b in self.sc.boats}
        self.table = NeighbourTable(self.ids, fleet_tag(cfg.fleet), cfg.stale_after_s, cfg.lost_after_s,
                                    cfg.accel_filter_s, None)
        self.formation = copy.deepcopy(self.sc.formation)
        self.now = math.nan            # fleet time: the newest stamp heard
        self._alert_id = 0
        self._seen: dict[tuple[int, str], object] = {}   # (boat, what) -> last value, for alerts on changes

    # ---- what comes in
    def on_payload(self, boat: int, payload: bytes) -> None:
        if boat in self.boats and self.table.on_payload(boat, payload):
            s = self.table.last_state(boat)
            if s is not None and (not math.isfinite(self.now) or s.stamp > self.now):
                self.now = s.stamp

    def on_alive(self, boat: int, alive: bool) -> None:
        if boat in self.boats:
            self.table.on_alive(boat, alive)

    def on_status(self, boat: int, doc: dict, wall: float) -> None:
        if boat not in self.boats:
            return
        view = _status_view(doc)
        reports = view["neighbours"]
        self.statuses[boat] = (wall, view)
        fs = doc.get("failsafe")
        self._change(wall, boat, "failsafe", fs, lambda: None if fs in (None, "none") else
                     f"boat {boat}: failsafe {fs}" + (f": {doc.get('reason')}" if doc.get("reason") else ""))
        sat = bool(doc.get("saturated"))
        self._change(wall, boat, "saturated", sat, lambda: f"boat {boat}: actuators saturated" if sat else None)
        for j, rep in reports.items():
            st = rep.get("status")
            self._change(wall, boat, f"nb{j}", st, lambda: f"boat {boat}: neighbour {j} {st}" if st == LOST else None)

    def on_formation(self, answers: dict[int, dict]) -> None:
        """The daemons' formation answers: the newest epoch's schedule becomes the picture's."""
        best = max(answers.values(), key=lambda d: int(d.get("epoch", 0)), default=None)
        if best is None or not best.get("schedule"):
            return
        try:
            sched = [ShapeChange(float(c["at"]) - self.start, str(c["shape"]), float(c["over"]), str(c["profile"]),
                                 str(c.get("assign", "keep")))
                     for c in best["schedule"] if c["shape"] in self.formation.shapes]
        except (KeyError, TypeError, ValueError):
            return
        if sched:
            self.formation.schedule = sorted(sched, key=lambda c: c.at)
            self.epoch = int(best.get("epoch", 0))

    def _change(self, wall: float, boat: int, what: str, value, text) -> None:
        key = (boat, what)
        if key in self._seen and self._seen[key] == value:
            return
        self._seen[key] = value
        message = text()
        if message:
            self._alert_id += 1
            self.alerts.append(Alert(self._alert_id, wall, boat, what, message))

    # ---- what goes out
    def freshness(self, boat: int) -> tuple[NeighbourState | None, str, float | None]:
        """(newest state, freshness, age [s of fleet time]) of a boat as the ground hears it."""
        s = self.table.last_state(boat)
        if not math.isfinite(self.now):
            return s, LOST, None
        status, age = self.table.status(boat, self.now)
        return s, status, age

    def snapshot(self, wall: float) -> dict:
        t = self.now - self.start if math.isfinite(self.now) else math.nan
        timed = math.isfinite(t)
        seen = {b: self.freshness(b) for b in self.ids}
        poses = {b: (s.x, s.y, s.theta) for b, (s, st, _) in seen.items() if s is not None and st != LOST}
        members = self.formation.tree(t).members if timed else self.formation.members   # the roles now
        boats, links = [], []
        for b in self.ids:
            s, st, age = seen[b]
            if s is not None and self._seen.get((b, "seen"), _UNSEEN) != st:
                # alerts on what the ground hears (a boat never heard is no news)
                self._change(wall, b, "seen", st, lambda: f"boat {b}: lost on the bus (no state for "
                             f"{age:.1f} s or its token gone)" if st == LOST and age is not None else
                             (f"boat {b}: lost on the bus" if st == LOST else None))
            m = members[b]
            wall_doc = self.statuses.get(b)
            recent = wall_doc is not None and wall - wall_doc[0] <= self.status_recent_s
            c = desired_centre(m, self.formation, t, s.theta, poses) if s is not None and timed else None
            if s is None:
                boat = {"id": b, "law": m.law, "seen": st, "age": age, "x": None, "y": None, "theta": None,
                        "vx": None, "vy": None, "stamp": None, "epoch": None}
            else:
                boat = {"id": b, "law": m.law, "seen": st, "age": age, "x": s.x, "y": s.y, "theta": s.theta,
                        "vx": s.vx, "vy": s.vy, "stamp": s.stamp, "epoch": s.epoch}
            boat["ghost"] = [c[0], c[1], s.theta] if c is not None else None    # the slot, heading like the boat
            boat["status"] = wall_doc[1] if wall_doc else None
            boat["status_age"] = (wall - wall_doc[0]) if wall_doc else None
            boat["status_recent"] = recent
            boats.append(boat)
            reports = wall_doc[1]["neighbours"] if recent else {}
            rank = RANK[st]
            for j in m.neighbours:
                worst, worst_rank = (st, rank) if rank >= RANK[seen[j][1]] else (seen[j][1], RANK[seen[j][1]])
                reported = reports.get(str(j)) if reports else None
                said = reported.get("status") if reported is not None else None
                if said in RANK and RANK[said] > worst_rank:
                    worst = said
                links.append({"from": b, "to": j, "status": worst,
                              "age": reported.get("age") if reported is not None else None})
        return {"type": "snapshot", "time": self.now, "t": t, "epoch": self.epoch,
                "schedule": [{"at": c.at, "shape": c.shape, "over": c.over, "profile": c.profile, "assign": c.assign}
                             for c in self.formation.schedule],
                "boats": boats, "links": links,
                "alerts": [{"id": a.id, "boat": a.boat, "kind": a.kind, "text": a.text} for a in self.alerts]}


def _neighbour_reports(doc: dict) -> dict[str, dict]:
    """A status's reports of its neighbours (``{"j": {"status", "age", ...}}``), those that are objects, each
    report's ``status`` kept only when it is text: {} when it has none or sends something else, so that a
    malformed status never stops the feed or the page."""
    reports = doc.get("neighbours")
    if not isinstance(reports, dict):
        return {}
    return {str(j): r if isinstance(r.get("status"), (str, type(None))) else {**r, "status": None}
            for j, r in reports.items() if isinstance(r, dict)}


def _status_view(doc: dict) -> dict:
    """The fields of a daemon's status that the page shows (its neighbours' reports as ``_neighbour_reports``; the
    page iterates ``errors`` and reads ``hold``'s fields: either of another type is shown as absent)."""
    keys = ("mode", "law", "failsafe", "reason", "warning", "guard", "saturated", "F", "T", "ticks",
            "time", "failsafe_since", "safety")
    errors, hold = doc.get("errors"), doc.get("hold")
    return {**{k: doc.get(k) for k in keys}, "neighbours": _neighbour_reports(doc),
            "errors": errors if isinstance(errors, list) else None, "hold": hold if isinstance(hold, dict) else None}
