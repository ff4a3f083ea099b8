"""A child process that uses the bus, for the tests that need a real second process.

    peer_proc.py publish FLEET BOAT CONNECT LEASE_S   publish BOAT's state at 50 Hz (stamp = time.time())
    peer_proc.py exit-close PORT                      two buses talk, close(), return
    peer_proc.py exit-sigterm PORT                    publish inside ``with Bus``; SIGTERM -> sys.exit
    peer_proc.py exit-forgot PORT                     two buses, never closed (nothing holds the exit)

Prints ``ready`` once set up; ``closed`` / ``done`` before returning.
"""

from __future__ import annotations

import signal
import sys
import time

from usvctl.adapters.zenoh_bus import Bus
from usvctl.config.bus import BusConfig
from usvctl.core.state_codec import NeighbourState


def state(boat: int, t: float) -> NeighbourState:
    return NeighbourState(boat=boat, epoch=0, seq=0, stamp=t, x=t % 100.0, y=1.0, theta=0.5, vx=1.0,
                          vy=0.0, omega=0.0)


def pair(port: int) -> tuple[Bus, Bus]:
    a = Bus(BusConfig(fleet="exit", listen=(f"tcp/127.0.0.1:{port}",)), 1, [2])
    b = Bus(BusConfig(fleet="exit", connect=(f"tcp/127.0.0.1:{port}",)), 2, [1])
    a.take_formation_commands()
    b.watch_statuses()
    b.serve_formation(lambda: {"shape": "line"})
    return a, b


def main(argv: list[str]) -> int:
    mode = argv[0]
    if mode == "publish":
        fleet, boat, connect, lease = argv[1], int(argv[2]), argv[3], float(argv[4])
        with Bus(BusConfig(fleet=fleet, connect=(connect,), lease_s=lease), boat, []) as bus:
            print("ready", flush=True)
            while True:
                bus.publish_state(state(boat, time.time()))
                time.sleep(0.02)
    port = int(argv[1])
    if mode == "exit-close":
        a, b = pair(port)
        print("ready", flush=True)
        for i in range(20):
            b.publish_state(state(2, float(i)))
            time.sleep(0.01)
        a.close()
        b.close()
        print("closed", flush=True)
        return 0
    if mode == "exit-sigterm":
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
        with Bus(BusConfig(fleet="exit", listen=(f"tcp/127.0.0.1:{port}",)), 1, [2]) as a, \
                Bus(BusConfig(fleet="exit", connect=(f"tcp/127.0.0.1:{port}",)), 2, [1]) as b:
            print("ready", flush=True)
            i = 0
            while True:
                b.publish_state(state(2, float(i)))
                i += 1
                time.sleep(0.01)
    if mode == "exit-forgot":
        a, b = pair(port)
        b.publish_state(state(2, 1.0))
        print("done", flush=True)
        return 0
    raise SystemExit(f"unknown mode {mode}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
