"""``usvctl formation``: change the fleet's shape at a common fleet time, or ask the boats what they fly.

``set SHAPE [--at T] [--over S] [--assign auto]`` publishes ``{"shape", "at", "over", "profile", "assign",
"epoch"}`` on ``usv/<fleet>/formation``; every daemon applies the same smooth transition from fleet time
``start + T`` (default: 3 s from now on the fleet's clock, read from the daemons' statuses). With ``--assign
auto`` usvctl chooses which boat takes which place (``core.assignment``): the tool first works the
assignment out on the schedule the daemons report, as each daemon will, prints it, and refuses (publishing
nothing) when no assignment keeps the fleet's separation. ``show`` queries each daemon's
``usv/<fleet>/<boat>/formation`` and prints its schedule, after the fleet file's shapes in both forms (each
boat's slot and its law's numbers, ``shape_lines``; ``--local`` prints only those) and the assignments of
its ``assign: auto`` entries. The tool joins the fleet's Zenoh network as a peer connecting to every boat's
listen endpoint (or through the fleet's router).
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import replace

from usvctl.adapters.zenoh_bus import FleetLink
from usvctl.config import ConfigError, Scenario, deploy
from usvctl.config.bus import BusConfig
from usvctl.config.formation_command import schedule_of
from usvctl.core.formation import LAWS_ROOT, Formation

LEAD_S = 3.0          # default: the change starts this long after the fleet's "now"
LISTEN_S = 2.5        # how long to listen for statuses to learn the fleet's clock and epoch


def ground_config(sc: Scenario) -> BusConfig:
    """A Zenoh config for a ground tool: the fleet's, connecting to every boat's listen endpoint."""
    base = deploy.bus_config(sc, None)
    endpoints = []
    for b in sc.raw["boats"]:
        for ep in b.get("zenoh", {}).get("listen", []):
            endpoints.append(ep.replace("0.0.0.0", "127.0.0.1"))
    connect = tuple(dict.fromkeys(base.connect + tuple(endpoints)))
    return replace(base, mode="client" if base.mode == "client" else "peer", listen=(), connect=connect)


def _fleet_clock(link: FleetLink) -> tuple[float | None, int, dict | None]:
    """(latest fleet time any daemon reported, highest formation epoch seen, the formation answer of that epoch)
    after listening a moment."""
    link.watch_statuses()
    latest = None
    deadline = time.monotonic() + LISTEN_S
    while time.monotonic() < deadline:
        time.sleep(0.1)
        for _, doc in link.statuses():
            t = doc.get("time")
            if isinstance(t, (int, float)) and (latest is None or t > latest):
                latest = float(t)
    epoch, newest = 0, None
    try:
        for doc in link.query_formation(timeout=2.0).values():
            if newest is None or int(doc.get("epoch", 0)) > epoch:
                epoch, newest = int(doc.get("epoch", 0)), doc
    except (OSError, ValueError, TypeError, KeyError):
        pass
    return latest, epoch, newest


def assignment_lines(f: Formation, at: float) -> list[str]:
    """What the ``assign: auto`` change at schedule time ``at`` does: each boat's new place (whose role, its law
    and neighbours), the total and longest travel and the closest pass; [] when that change keeps the roles."""
    era = next((e for e in f.eras() if e.at == at), None)
    if era is None:
        return []
    a = era.assignment
    lines = [f"assign auto at t = {at:.1f} s: total travel {a.total:.2f} m, longest {a.longest:.2f} m, closest pass "
             f"{a.closest:.2f} m" + (f" (boats {a.closest_pair[0]} and {a.closest_pair[1]} at s = {a.closest_s:.2f})"
                                     if a.closest_pair else "") + f", cost {a.cost}"]
    for boat in sorted(era.takes):
        m = era.tree.members[boat]
        role = era.takes[boat]
        place = "its own place" if role == boat else f"boat {role}'s place"
        side = f" side {m.side}" if m.side else ""
        depth = era.plan.choices[boat].depth
        lines.append(f"  boat {boat:>3} takes {place}: {m.law} {','.join(map(str, m.neighbours))}{side} (depth "
                     f"{depth}), {math.dist(era.old[boat], era.new[boat]):.2f} m")
    return lines


def set_shape(sc: Scenario, shape: str, at: float | None, over, profile: str, start: float | None,
              assign: str = "keep") -> int:
    if shape not in sc.formation.shapes:
        raise ConfigError(sc.source, "shapes", f"no shape {shape!r} (shapes are {sorted(sc.formation.shapes)})")
    t0 = deploy.start_time(sc, start)
    with FleetLink(ground_config(sc)) as link:
        now, epoch, flown = _fleet_clock(link)
        if at is None:
            if now is None:
                print("usvctl formation: no daemon answered: give --at (seconds after the fleet's start)")
                return 1
            when = now + LEAD_S
        else:
            when = t0 + at
        if assign == "auto":   # what every daemon will work out, from the schedule they fly
            f = copy.deepcopy(sc.formation)
            if flown is not None:
                f.schedule = schedule_of(flown, float(flown.get("start", t0)))
            leader = next(i for i in f.order if f.members[i].law in LAWS_ROOT)
            try:
                change = f.command(shape, when - t0, over, profile, f.trajectories[leader], "auto")
            except ValueError as exc:
                print(f"usvctl formation: refused, nothing sent: {exc}")
                return 1
            for line in assignment_lines(f, change.at):
                print(line)
        cmd = link.publish_formation({"shape": shape, "at": when, "over": over, "profile": profile, "assign": assign,
                                      "epoch": (epoch + 1) % 65536})
    print(f"formation {shape} at t = {when - t0:.1f} s (fleet time {when:.3f}), over {over}, "
          f"assign {assign}, epoch {cmd['epoch']}")
    return 0


def shape_lines(sc: Scenario, only: str | None = None) -> list[str]:
    """The file's shapes in both forms: every boat's slot (formation frame: x forward, y left, metres, the
    first leader's centre at [0, 0]) and the numbers of its law (l, psi or l1, l2 and the side)."""
    f = sc.formation
    if only is not None and only not in f.shapes:
        raise ConfigError(sc.source, "shapes", f"no shape {only!r} (shapes are {sorted(f.shapes)})")
    first = next(i for i in f.members if f.members[i].law in ("virtual", "track"))
    lines = []
    for name in f.shapes if only is None else [only]:
        places = f.slot_places(name)
        ox, oy = places[first]
        lines.append(f"shape {name} (slot: x forward, y left [m], boat {first}'s centre at [0, 0])")
        for i in f.order:
            m = f.members[i]
            x, y = (round(places[i][0] - ox, 3) + 0.0, round(places[i][1] - oy, 3) + 0.0)   # no "-0.000"
            slot = f"slot [{x:8.3f}, {y:8.3f}]"
            law = m.law + (" " + ",".join(map(str, m.neighbours)) if m.neighbours else "")
            if m.law == "lpsi":
                v = f.shapes[name][i]
                numbers = f"l {v['l']:.4f} m, psi {math.degrees(v['psi']):.4f} deg"
            elif m.law == "ll":
                v = f.shapes[name][i]
                numbers = f"l [{v['l'][0]:.4f}, {v['l'][1]:.4f}] m, side {m.side}"
            else:
                numbers = "leader"
            lines.append(f"  boat {i:>3}  {law:<10} {slot}  {numbers}")
    return lines


def show(sc: Scenario, local: bool = False, only: str | None = None) -> int:
    for line in shape_lines(sc, only):
        print(line)
    for c in sc.formation.schedule:   # the file's assigned changes
        for line in assignment_lines(sc.formation, c.at):
            print(line)
    if local:
        return 0
    print("the daemons' schedules:")
    with FleetLink(ground_config(sc)) as link:
        time.sleep(0.5)
        answers = link.query_formation(timeout=2.0)
    if not answers:
        print("usvctl formation: no daemon answered")
        return 1
    for boat in sorted(answers):
        print(f"boat {boat}: {json.dumps(answers[boat])}")
    return 0
