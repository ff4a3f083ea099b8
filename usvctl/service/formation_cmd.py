"""``usvctl formation``: change the fleet's shape at a common fleet time, or ask the boats what they fly.

``set SHAPE [--at T] [--over S]`` publishes ``{"shape", "at", "over", "profile", "epoch"}`` on
``usv/<fleet>/formation``; every daemon applies the same smooth transition from fleet time ``start + T``
(default: 3 s from now on the fleet's clock, read from the daemons' statuses). ``show`` queries each
daemon's ``usv/<fleet>/<boat>/formation`` and prints its schedule. The tool joins the fleet's Zenoh
network as a peer connecting to every boat's listen endpoint (or through the fleet's router).
"""

from __future__ import annotations

import json
import threading
import time

from usvctl.config import deploy
from usvctl.config import ConfigError, Scenario, auto_over
from usvctl.core.formation import ShapeChange
from usvctl.adapters.zenoh_bus import BusConfig, FleetLink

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
    from dataclasses import replace
    return replace(base, mode="client" if base.mode == "client" else "peer", listen=(), connect=connect)


def _fleet_clock(link: FleetLink) -> tuple[float | None, int]:
    """(latest fleet time any daemon reported, highest formation epoch seen) after listening a moment."""
    seen = {"time": None, "epoch": 0}
    lock = threading.Lock()

    def on_status(boat: int, doc: dict) -> None:
        with lock:
            t = doc.get("time")
            if isinstance(t, (int, float)) and (seen["time"] is None or t > seen["time"]):
                seen["time"] = float(t)

    link.subscribe_statuses(on_status)
    time.sleep(LISTEN_S)
    try:
        for doc in link.query_formation(timeout=2.0).values():
            seen["epoch"] = max(seen["epoch"], int(doc.get("epoch", 0)))
    except (OSError, ValueError, TypeError):
        pass
    return seen["time"], seen["epoch"]


def apply_command(sc: Scenario, cmd: dict, start: float) -> ShapeChange:
    """Put a formation command (fleet time ``at``) into the scenario's schedule, as every daemon does.

    Later entries of the schedule are replaced by it (a new command overrides what was planned after it).
    ValueError for an unknown shape."""
    f = sc.formation
    if cmd["shape"] not in f.shapes:
        raise ValueError(f"unknown shape {cmd['shape']!r} (shapes are {sorted(f.shapes)})")
    at = float(cmd["at"]) - start
    over = cmd.get("over", "auto")
    if over == "auto":
        leader = next(b.trajectory for b in sc.boats if b.trajectory is not None)
        over = auto_over(f, f.active(at)[1].shape, cmd["shape"], leader, at)
    change = ShapeChange(at, cmd["shape"], float(over), cmd.get("profile", "slots"))
    f.schedule = sorted([c for c in f.schedule if c.at < at] + [change], key=lambda c: c.at)
    return change


def set_shape(sc: Scenario, shape: str, at: float | None, over, profile: str, start: float | None) -> int:
    if shape not in sc.formation.shapes:
        raise ConfigError(sc.source, "shapes", f"no shape {shape!r} (shapes are {sorted(sc.formation.shapes)})")
    t0 = deploy.start_time(sc, start)
    with FleetLink(ground_config(sc)) as link:
        now, epoch = _fleet_clock(link)
        if at is None:
            if now is None:
                print("usvctl formation: no daemon answered: give --at (seconds after the fleet's start)")
                return 1
            when = now + LEAD_S
        else:
            when = t0 + at
        cmd = link.publish_formation({"shape": shape, "at": when, "over": over, "profile": profile,
                                      "epoch": (epoch + 1) % 65536})
    print(f"formation {shape} at t = {when - t0:.1f} s (fleet time {when:.3f}), over {over}, epoch {cmd['epoch']}")
    return 0


def show(sc: Scenario) -> int:
    with FleetLink(ground_config(sc)) as link:
        time.sleep(0.5)
        answers = link.query_formation(timeout=2.0)
    if not answers:
        print("usvctl formation: no daemon answered")
        return 1
    for boat in sorted(answers):
        print(f"boat {boat}: {json.dumps(answers[boat])}")
    return 0
