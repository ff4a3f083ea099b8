"""A boat's own software gone wrong: states for BOAT with NaN or absurd values, on its state key, with its identity.

    python rogue.py FLEET BOAT SECONDS      (in boat BOAT's host, while its daemon keeps publishing its own)

For SECONDS of fleet time, RATE_HZ payloads a second on ``usv/<fleet>/<BOAT>/state`` through the router with the
boat's own credentials (the access control lets it: it is that boat), stamped with the fleet time of the boat's
own autopilot (read, signed, over its own link), alternately: a state whose position is NaN (the codec refuses to
make one: the f32 is written into an encoded payload) and an absurd one: 50 km off with 400 m/s. Prints how many
of each it sent.
"""

from __future__ import annotations

import math
import struct
import sys
import time

RATE_HZ = 50.0
ABSURD = {"x": 5.0e4, "y": -5.0e4, "vx": 400.0, "vy": -400.0}


def nan_payload(good: bytes) -> bytes:
    """``good`` (an encoded state) with its x replaced by a NaN f32 (x follows the header and the stamp)."""
    probe = bytearray(good)
    for off in range(len(probe) - 3):     # the first f32 slot that holds x
        if probe[off:off + 4] == struct.pack("<f", 1234.5):
            probe[off:off + 4] = struct.pack("<f", math.nan)
            return bytes(probe)
    raise RuntimeError("x not found in the payload")


def main(argv: list[str]) -> int:
    from dataclasses import replace

    import zenoh

    from usvctl.adapters.mavlink import AutopilotLink
    from usvctl.adapters.zenoh_bus import FleetLink
    from usvctl.config import deploy, load_scenario
    from usvctl.core.bus_messages import state_key
    from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

    if len(argv) != 3:
        print("usage: rogue.py FLEET BOAT SECONDS", file=sys.stderr)
        return 2
    sc, boat, seconds = load_scenario(argv[0]), int(argv[1]), float(argv[2])
    link = AutopilotLink(deploy.mavlink_url(sc, boat, None), signing_key=deploy.signing_key(sc, boat), sysid=254)
    bus = FleetLink(deploy.bus_config(sc, boat))
    tag = fleet_tag(sc.raw["fleet"])
    pub = bus.session.declare_publisher(state_key(sc.raw["fleet"], boat), encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM)
    sent = {"nan": 0, "absurd": 0}
    end, seq, k = None, 1 << 30, 0
    try:
        while True:
            link.wait_readable(1.0 / RATE_HZ)
            link.poll()
            now = link.tm.fleet_time()
            if not math.isfinite(now):
                continue
            end = now + seconds if end is None else end
            if now >= end:
                break
            base = NeighbourState(boat, 0, seq, now, 1234.5, 0.0, 0.0, 0.0, 0.0, 0.0)
            if k % 2 == 0:
                pub.put(nan_payload(encode(base, tag)))
                sent["nan"] += 1
            else:
                pub.put(encode(replace(base, **ABSURD), tag))
                sent["absurd"] += 1
            seq, k = seq + 1, k + 1
            time.sleep(1.0 / RATE_HZ)
    finally:
        pub.undeclare()
        bus.close()
        link.close()
    print(f"rogue boat {boat}: sent {sent['nan']} NaN and {sent['absurd']} absurd states", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
