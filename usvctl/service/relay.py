"""``usvctl relay``: a MAVLink vehicle that is not ours, on the bus as a neighbour (as ArduPilot's Follow mode
follows any GLOBAL_POSITION_INT source).

The vehicle's GLOBAL_POSITION_INT (position, ground velocity, heading ``hdg``) and, when it sends it,
ATTITUDE (yaw, yaw rate) become a state on ``usv/<fleet>/<boat>/state`` for the fleet file's boat id, which
the fleet file declares ``law: virtual`` with the path it is expected to follow (so ``usvctl check`` can
plan with it). The telemetry is read and turned into the core frame exactly as a daemon reads its own
autopilot (``adapters.mavlink.AutopilotLink``, ``core.frames.core_from_nav``). The state carries no
acceleration (flag clear): receivers estimate it from successive states. Stamps are the vehicle's Unix
time when it sends SYSTEM_TIME, else the time of arrival here.
"""

from __future__ import annotations

import logging
import math
import threading
import time

from usvctl.adapters.mavlink import AutopilotLink, Telemetry
from usvctl.adapters.zenoh_bus import Bus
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


def run_relay(sc: Scenario, boat: int, url: str, sysid: int | None, stop: threading.Event | None = None) -> int:
    """Publish the vehicle at ``url`` as boat ``boat`` until stopped."""
    stop = stop_on_signals(stop)
    if sc.boat(boat).law != "virtual":
        raise ValueError(f"boat {boat} is a {sc.boat(boat).law} boat: a relayed vehicle is declared law: virtual")
    link = AutopilotLink(url, target_system=sysid, adopt="position")
    sent, last_pos = 0, math.nan
    with Bus(deploy.bus_config(sc, boat), boat, []) as bus:
        log.info("relaying %s as boat %d of fleet %s", url, boat, deploy.fleet_name(sc))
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
                bus.publish_state(relayed_state(boat, tm, sc.origin, stamp))
                sent += 1
        finally:
            link.close()
    log.info("relay stopped after %d states", sent)
    return 0
