"""Observers of a hosts fleet, each a process inside one host, writing JSON lines the harness reads.

    python recorder.py mav FLEET OUT.jsonl BASE   (in the water host, the SITL's --base-port BASE) every boat's RC input, from its own TCP port
        on the SITL, signed with its key: RC_CHANNELS asked for at RC_HZ; a line per change of ch1 / ch3
        {"boat", "t", "prev_t", "rc": [ch1, ch3]} (t and prev_t: the sample and the one before it, simulated s)
        and a clock line {"t", "wall"} at most every CLOCK_EVERY_S wall seconds
    python recorder.py bus FLEET OUT.jsonl   (in the ground host) every daemon's 1 Hz status {"boat", "doc"},
        through the fleet's router with the ground's credentials, and every state's stamp {"s": boat, "t": stamp}
        (fleet time; a daemon publishes one per control tick, right after that tick's command went out)

``wall`` is time.monotonic() (one clock for every namespace): the harness orders its actions with it and
measures nothing with it. Stops on SIGTERM.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")

RC_HZ = 50.0           # the SITL's physics rate: one RC_CHANNELS per tick
CLOCK_EVERY_S = 0.02


def _writer(path: str):
    f = open(path, "a", buffering=1)
    lock = threading.Lock()

    def write(doc: dict) -> None:
        with lock:
            f.write(json.dumps(doc) + "\n")
    return write


def record_mav(fleet_file: str, out: str, base: int, stop: threading.Event) -> None:
    from pymavlink import mavutil

    from usvctl.config import load_scenario
    from usvctl.config.deploy import signing_key

    sc = load_scenario(fleet_file)
    write = _writer(out)
    real = [b for b in sc.boats if b.law != "virtual"]
    conns = []
    for k, b in enumerate(real):
        c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{base + 10 * k}", source_system=250 - k, dialect="ardupilotmega",
                                       autoreconnect=True)
        key = signing_key(sc, b.id)
        if key is not None:
            c.setup_signing(bytes(key), sign_outgoing=True, allow_unsigned_callback=lambda *a: False)
        conns.append((b.id, c, {"asked": -math.inf, "last": None, "prev_t": math.nan}))
    t_now, last_clock = math.nan, 0.0
    while not stop.is_set():
        got = False
        for boat, c, st in conns:
            wall = time.monotonic()
            if wall - st["asked"] > 2.0 and c.target_system:   # until RC_CHANNELS comes at the rate
                c.mav.command_long_send(c.target_system, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                        mavutil.mavlink.MAVLINK_MSG_ID_RC_CHANNELS, 1e6 / RC_HZ, 0, 0, 0, 0, 0)
                st["asked"] = wall
            while (msg := c.recv_match(blocking=False)) is not None:
                got = True
                kind = msg.get_type()
                if kind == "HEARTBEAT" and not c.target_system:
                    c.target_system = msg.get_srcSystem()
                if kind == "RC_CHANNELS":
                    t = msg.time_boot_ms * 1e-3
                    if math.isfinite(st["prev_t"]) and 0 < t - st["prev_t"] <= 1.5 / RC_HZ:
                        st["asked"] = math.inf     # it comes at the rate: asked no more
                    rc = [msg.chan1_raw, msg.chan3_raw]
                    if rc != st["last"]:
                        write({"boat": boat, "t": t, "prev_t": st["prev_t"] if math.isfinite(st["prev_t"]) else None,
                               "rc": rc})
                        st["last"] = rc
                    st["prev_t"] = t
                    t_now = t if not math.isfinite(t_now) else max(t_now, t)
        wall = time.monotonic()
        if math.isfinite(t_now) and wall - last_clock >= CLOCK_EVERY_S:
            write({"t": t_now, "wall": wall})
            last_clock = wall
        if not got:
            time.sleep(0.005)


def record_bus(fleet_file: str, out: str, stop: threading.Event) -> None:
    from usvctl.adapters.zenoh_bus import FleetLink
    from usvctl.config import load_scenario
    from usvctl.service.formation_cmd import ground_config

    import zenoh

    from usvctl.core.state_codec import decode, fleet_tag

    write = _writer(out)
    sc = load_scenario(fleet_file)
    tag = fleet_tag(sc.raw["fleet"])
    link = FleetLink(ground_config(sc))
    link.watch_statuses()
    states = link.session.declare_subscriber(f"usv/{sc.raw['fleet']}/*/state", zenoh.handlers.RingChannel(4096))
    try:
        while not stop.wait(0.02):
            for boat, doc in link.statuses():
                write({"boat": boat, "doc": doc, "wall": time.monotonic()})
            while (sample := states.try_recv()) is not None:
                try:
                    st = decode(sample.payload.to_bytes(), tag)
                except ValueError:
                    continue
                write({"s": st.boat, "t": st.stamp})
    finally:
        link.close()


def main(argv: list[str]) -> int:
    from usvctl.service.signals import stop_on_signals

    if not ((len(argv) == 4 and argv[0] == "mav" and argv[3].isdigit()) or (len(argv) == 3 and argv[0] == "bus")):
        print("usage: recorder.py mav FLEET OUT.jsonl BASE | recorder.py bus FLEET OUT.jsonl", file=sys.stderr)
        return 2
    stop = stop_on_signals(threading.Event())
    if argv[0] == "mav":
        record_mav(argv[1], argv[2], int(argv[3]), stop)
    else:
        record_bus(argv[1], argv[2], stop)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
