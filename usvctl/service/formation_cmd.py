"""``usvctl formation``: change the fleet's shape at a common fleet time, or ask the boats what they fly.

``set SHAPE [--at T] [--over S]`` publishes ``{"shape", "at", "over", "profile", "epoch"}`` on
``usv/<fleet>/formation``; every daemon applies the same smooth transition from fleet time ``start + T``
(default: 3 s from now on the fleet's clock, read from the daemons' statuses). ``show`` queries each
daemon's ``usv/<fleet>/<boat>/formation`` and prints its schedule. The tool joins the fleet's Zenoh
network as a peer connecting to every boat's listen endpoint (or through the fleet's router).
"""

from __future__ import annotations

import json
import time
from dataclasses import replace

from usvctl.adapters.zenoh_bus import FleetLink
from usvctl.config import ConfigError, Scenario, deploy
from usvctl.config.bus import BusConfig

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


def _fleet_clock(link: FleetLink) -> tuple[float | None, int]:
    """(latest fleet time any daemon reported, highest formation epoch seen) after listening a moment."""
    link.watch_statuses()
    latest = None
    deadline = time.monotonic() + LISTEN_S
    while time.monotonic() < deadline:
        time.sleep(0.1)
        for _, doc in link.statuses():
            t = doc.get("time")
            if isinstance(t, (int, float)) and (latest is None or t > latest):
                latest = float(t)
    epoch = 0
    try:
        for doc in link.query_formation(timeout=2.0).values():
            epoch = max(epoch, int(doc.get("epoch", 0)))
    except (OSError, ValueError, TypeError):
        pass
    return latest, epoch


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
