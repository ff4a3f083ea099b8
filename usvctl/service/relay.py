"""``usvctl relay``: a MAVLink vehicle that is not ours, on the bus as a neighbour (as ArduPilot's Follow mode
follows any GLOBAL_POSITION_INT source).

The vehicle's GLOBAL_POSITION_INT (position, ground velocity, heading ``hdg``) and, when it sends it,
ATTITUDE (yaw, yaw rate) become a state on ``usv/<fleet>/<boat>/state`` for the fleet file's boat id, which
the fleet file declares ``law: virtual`` with the path it is expected to follow (so ``usvctl check`` can
plan with it). The state carries no acceleration (flag clear): receivers estimate it from successive
states. Stamps are the vehicle's Unix time when it sends SYSTEM_TIME, else the time of arrival here.
"""

from __future__ import annotations

import logging
import math
import threading
import time

from usvctl.config import deploy
from usvctl.config import Scenario
from usvctl.core.frames import local_from_geodetic, theta_from_yaw
from usvctl.adapters.mavlink import AutopilotLink
from usvctl.adapters.zenoh_bus import Bus
from usvctl.core.state_codec import NeighbourState

log = logging.getLogger("usvctl.service.relay")


def state_from_message(boat: int, msg, yaw: float | None, yawspeed: float, origin, stamp: float) -> NeighbourState:
    """A bus state from a GLOBAL_POSITION_INT (and the latest ATTITUDE yaw / yaw rate, if any)."""
    east, north, _ = local_from_geodetic(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, origin)
    if yaw is None:
        yaw = math.radians(msg.hdg * 0.01) if msg.hdg != 65535 else math.atan2(msg.vy, msg.vx)
    return NeighbourState(boat, 0, 0, stamp, east, north, theta_from_yaw(yaw), msg.vy * 0.01, msg.vx * 0.01,
                          -yawspeed, accel_valid=False)


def run_relay(sc: Scenario, boat: int, url: str, sysid: int | None, stop: threading.Event | None = None) -> int:
    """Publish the vehicle at ``url`` as boat ``boat`` until stopped."""
    stop = stop or threading.Event()
    deploy.stop_on_signals(stop)
    if sc.boat(boat).law != "virtual":
        raise ValueError(f"boat {boat} is a {sc.boat(boat).law} boat: a relayed vehicle is declared law: virtual")
    link = AutopilotLink(url, target_system=sysid)
    kinds = ["GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"]
    target, yaw, yawspeed, unix_at_boot, sent = sysid, None, 0.0, None, 0
    with Bus(deploy.bus_config(sc, boat), boat, []) as bus:
        log.info("relaying %s as boat %d of fleet %s", url, boat, deploy.fleet_name(sc))
        try:
            while not stop.is_set():
                link.wait_readable(0.1)
                try:
                    msg = link.conn.recv_match(type=kinds, blocking=False)
                except OSError:
                    stop.wait(1.0)
                    continue
                while msg is not None:
                    kind = msg.get_type()
                    if target is None and kind == "GLOBAL_POSITION_INT":
                        target = msg.get_srcSystem()  # the first vehicle that reports a position
                    if msg.get_srcSystem() == target:
                        if kind == "ATTITUDE":
                            yaw, yawspeed = msg.yaw, msg.yawspeed
                        elif kind == "SYSTEM_TIME" and msg.time_unix_usec:
                            unix_at_boot = msg.time_unix_usec * 1e-6 - msg.time_boot_ms * 1e-3
                        elif kind == "GLOBAL_POSITION_INT":
                            stamp = msg.time_boot_ms * 1e-3 + unix_at_boot if unix_at_boot else time.time()
                            bus.publish_state(state_from_message(boat, msg, yaw, yawspeed, sc.origin, stamp))
                            sent += 1
                    msg = link.conn.recv_match(type=kinds, blocking=False)
        finally:
            link.close()
    log.info("relay stopped after %d states", sent)
    return 0
