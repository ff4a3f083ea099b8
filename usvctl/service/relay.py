"""``usvctl relay``: a MAVLink vehicle that is not ours, on the bus as a neighbour (as ArduPilot's Follow mode
follows any GLOBAL_POSITION_INT source).

The vehicle's GLOBAL_POSITION_INT (position, ground velocity, heading ``hdg``) and, when it sends it,
ATTITUDE (yaw, yaw rate) become a state on ``usv/<fleet>/<boat>/state`` for the fleet file's boat id, which
the fleet file declares ``law: virtual`` with the path it is expected to follow (so ``usvctl check`` can
plan with it). The telemetry is read and turned into the core frame exactly as a daemon reads its own
autopilot (``adapters.mavlink.AutopilotLink``, ``core.frames.core_from_nav``). The state carries no
acceleration (flag clear): receivers estimate it from successive states. Stamps are the vehicle's Unix
time when it sends SYSTEM_TIME, else the time of arrival here.

``--hull`` relays a boat of the fleet whose daemon is lost (crashed, powered off) while its autopilot still
talks to a ground station or another radio: its telemetry goes out on ``usv/<fleet>/<boat>/hull`` only
(``adapters.zenoh_bus.HullLink``: no liveliness token, no state key), so every daemon's safety layer keeps
clear of where the hull really is instead of extrapolating its last state, while no follower takes the
drifting boat back as a neighbour. Run it where the boat's telemetry arrives (the ground station, MAVProxy
``--out udp:127.0.0.1:14551``): ``usvctl relay --fleet F --boat 3 --mavlink udpin:127.0.0.1:14551 --hull``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time

from usvctl.adapters.mavlink import AutopilotLink, Telemetry
from usvctl.adapters.zenoh_bus import Bus, HullLink
from usvctl.config import Scenario, deploy
from usvctl.core.frames import core_from_nav, local_from_geodetic
from usvctl.core.state_codec import NeighbourState
from usvctl.service.signals import stop_on_signals

log = logging.getLogger("usvctl.relay")


def relayed_state(boat: int, tm: Telemetry, origin, stamp: float) -> NeighbourState:
    """The bus state of a vehicle's latest telemetry: yaw from ATTITUDE if it sends it, else the heading of
    GLOBAL_POSITION_INT, else the direction of its ground velocity."""
    yaw = tm.yaw if math.isfinite(tm.yaw) else tm.hdg if math.isfinite(tm.hdg) else math.atan2(tm.ve, tm.vn)
    yawspeed = tm.yawspeed if math.isfinite(tm.yawspeed) else 0.0
    east, north, _ = local_from_geodetic(tm.lat, tm.lon, tm.alt, origin)
    theta, vx, vy, r = core_from_nav(yaw, tm.vn, tm.ve, yawspeed)
    return NeighbourState(boat, 0, 0, stamp, east, north, theta, vx, vy, r, accel_valid=False)


def run_relay(sc: Scenario, boat: int, url: str, sysid: int | None, stop: threading.Event | None = None,
              hull: bool = False, connect: list[str] | None = None) -> int:
    """Publish the vehicle at ``url`` as boat ``boat`` until stopped (``hull``: a lost boat's hull only;
    ``connect``: Zenoh endpoints instead of the boat's own section)."""
    stop = stop_on_signals(stop)
    law = sc.boat(boat).law
    if hull and law == "virtual":
        raise ValueError(f"boat {boat} is a virtual vehicle: --hull relays a real boat of the fleet whose daemon is lost")
    if not hull and law != "virtual":
        raise ValueError(f"boat {boat} is a {law} boat: a relayed vehicle is declared law: virtual "
                         "(a real boat whose daemon is lost: --hull)")
    link = AutopilotLink(url, target_system=sysid, adopt="position")
    sent, last_pos = 0, math.nan
    cfg = deploy.bus_config(sc, boat)
    if connect:
        cfg = dataclasses.replace(cfg, connect=tuple(connect), listen=())
    with (HullLink(cfg, boat) if hull else Bus(cfg, boat, [])) as bus:
        publish = bus.publish if hull else bus.publish_state
        log.info("relaying %s as %s %d of fleet %s", url, "the hull of boat" if hull else "boat", boat,
                 deploy.fleet_name(sc))
        try:
            while not stop.is_set():
                link.wait_readable(0.1)
                link.poll()
                tm = link.tm
                if link.broken:
                    stop.wait(1.0)
                    continue
                if not math.isfinite(tm.pos_boot_s) or tm.pos_boot_s == last_pos:
                    continue
                last_pos = tm.pos_boot_s
                stamp = tm.pos_boot_s + tm.unix_at_boot_s if math.isfinite(tm.unix_at_boot_s) else time.time()
                publish(relayed_state(boat, tm, sc.origin, stamp))
                sent += 1
        finally:
            link.close()
    log.info("relay stopped after %d states", sent)
    return 0
