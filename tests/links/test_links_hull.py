"""A lost boat's hull on the bus (``usvctl relay --hull``, ``adapters.zenoh_bus.HullLink``): real Zenoh sessions
on 127.0.0.1. What a relay publishes reaches every daemon's hull table and ``Bus.newest_hull`` (the newer of the
boat's own state and the relayed one), never its neighbour table: no token, no state key, so no follower takes
the drifting boat back as a neighbour."""

from __future__ import annotations

from bus_helpers import free_port, wait_for, wait_routed
from usvctl.adapters.zenoh_bus import Bus, HullLink
from usvctl.config.bus import BusConfig
from usvctl.core.bus_messages import hull_key
from usvctl.core.neighbours import LOST
from usvctl.core.state_codec import NeighbourState

FLEET = "alpha"


def st(boat: int, t: float) -> NeighbourState:
    return NeighbourState(boat, 0, 0, t, 10.0 + t, -5.0, 0.3, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)


def test_a_relayed_hull_is_an_obstacle_and_never_a_neighbour():
    port = free_port()
    daemon = Bus(BusConfig(fleet=FLEET, listen=(f"tcp/127.0.0.1:{port}",)), 5, [3, 4], hulls=[3, 4])
    relay = HullLink(BusConfig(fleet=FLEET, connect=(f"tcp/127.0.0.1:{port}",)), 3)
    try:
        wait_routed(relay.session, hull_key(FLEET, 3), "relay -> daemon")
        assert daemon.newest_hull(3) is None
        k = [0]

        def arrived():   # publish the next state once the previous one is in (states go out with DROP)
            daemon.poll()
            got = daemon.newest_hull(3)
            if got is not None and got.stamp == 100.0 + k[0]:
                return got
            k[0] += 1
            relay.publish(st(3, 100.0 + k[0]))
            return None

        got = wait_for(arrived, "the relayed hull")
        assert (got.boat, got.x) == (3, 10.0 + got.stamp)
        # the neighbour table never heard of it: boat 3 stays lost to its followers (no token, no state)
        assert daemon.table.last_state(3) is None and daemon.table.neighbour(3, got.stamp) == (None, LOST)
        assert daemon.hulls.last_state(4) is None and daemon.newest_hull(4) is None
        # a state of the boat's own (an older one) does not hide the newer relayed hull, and a newer one wins
        daemon.table.on_alive(3, True)
        daemon.table.on_state(st(3, got.stamp - 5.0))
        assert daemon.newest_hull(3).stamp == got.stamp
        daemon.table.on_state(st(3, got.stamp + 5.0))
        assert daemon.newest_hull(3).stamp == got.stamp + 5.0
    finally:
        relay.close()
        daemon.close()
