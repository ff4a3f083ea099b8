"""``usvctl leader``: virtual leaders on the bus, published like boats (seed Sec. 3: a hypothetical group
leader that carries the planned trajectory).

Each virtual boat of the fleet file sits on its path at fleet time t (schedule time t - start), heading
tangent (seed Eq. 15), and its state with its exact acceleration and heading acceleration is published on
``usv/<fleet>/<boat>/state`` at the control rate. The clock is the fleet's: the system clock (Unix time), or
with ``--clock mavlink:URL`` the SYSTEM_TIME of an autopilot (so a speeded-up SITL drives the leader too).
"""

from __future__ import annotations

import logging
import math
import threading
import time

from usvctl.adapters.zenoh_bus import Bus
from usvctl.config import Scenario, deploy
from usvctl.core.controller import BoatController
from usvctl.core.state_codec import NeighbourState
from usvctl.service.signals import stop_on_signals

log = logging.getLogger("usvctl.leader")


class Clock:
    """Fleet time: Unix time of the system, or of an autopilot's telemetry (``mavlink:URL``)."""

    def __init__(self, spec: str):
        self.link = None
        if spec == "system":
            return
        if not spec.startswith("mavlink:"):
            raise ValueError(f"--clock: 'system' or 'mavlink:URL', got {spec!r}")
        from usvctl.adapters.mavlink import AutopilotLink   # only a MAVLink clock needs pymavlink
        self.link = AutopilotLink(spec[len("mavlink:"):])

    def wait(self, period: float) -> float | None:
        """Block for about one period; the fleet time then, or None while the autopilot clock is unknown."""
        if self.link is None:
            time.sleep(period - (time.time() % period))
            return time.time()
        self.link.wait_readable(period)
        self.link.poll()
        tm = self.link.tm
        now = tm.fleet_time()
        return now if math.isfinite(now) else None

    def close(self) -> None:
        if self.link is not None:
            self.link.close()


def run_leader(sc: Scenario, boats: list[int] | None, clock_spec: str, start: float | None,
               stop: threading.Event | None = None) -> int:
    """Publish the virtual boats' states until stopped; returns the exit status."""
    stop = stop_on_signals(stop)
    t0 = deploy.start_time(sc, start)
    virtual = [b for b in sc.boats if b.law == "virtual" and (not boats or b.id in boats)]
    if not virtual:
        raise ValueError("no virtual leader in the fleet file" + (f" among boats {boats}" if boats else ""))
    period = 1.0 / deploy.daemon_policy(sc).rate_hz
    clock = Clock(clock_spec)
    ctrls = [BoatController(b, sc.formation, t0) for b in virtual]
    buses = [Bus(deploy.bus_config(sc, b.id), b.id, []) for b in virtual]
    log.info("virtual leader(s) %s on fleet %s, t = 0 at fleet time %.3f", [b.id for b in virtual],
             deploy.fleet_name(sc), t0)
    last_now = -math.inf
    try:
        while not stop.is_set():
            now = clock.wait(period)
            if now is None or now <= last_now:
                continue
            last_now = now
            for b, ctrl, bus in zip(virtual, ctrls, buses):
                p = ctrl.step(now, None, {}).published
                bus.publish_state(NeighbourState(b.id, 0, 0, now, p.x, p.y, p.theta, p.vx, p.vy, p.omega, p.ax, p.ay,
                                                 p.alpha, True))
    finally:
        for bus in buses:
            bus.close()
        clock.close()
    return 0
