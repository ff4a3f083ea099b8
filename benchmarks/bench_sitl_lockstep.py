"""Lockstep speed-up for 6 boats with a scripted client, as a formation test would drive it.

    .venv/bin/python benchmarks/bench_sitl_lockstep.py [--vessels 6] [--seconds 60]

The client is a stand-in for the daemons: every control period (20 ms of simulated time, i.e. 50 Hz;
then 100 ms and 1 s) it parses, with pymavlink, all telemetry of every boat (GLOBAL_POSITION_INT,
ATTITUDE and LOCAL_POSITION_NED at 50 Hz, the rest at ArduPilot's 1 Hz defaults), sends one
RC_CHANNELS_OVERRIDE per boat, then ``step``s (a second run of each reads the bytes without parsing,
to show the simulator's own share). Physics at 50 Hz (default) and 100 Hz. Speed-up = simulated / wall time.
Neither process is pinned: in lockstep they take turns, and pinning them to different CPUs measured
slower (cross-CPU wake-ups on every step); the simulator itself is one thread.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sitl"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.mav import mavlink as m, new_parser  # noqa: E402
from sitl_helpers import Sitl, tcp_connect  # noqa: E402

FAST = (m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED)


def run(n: int, seconds: float, period_s: float, rate: int, parse: bool = True, hz: float = 50.0
        ) -> tuple[float, int]:
    period_ticks = max(1, int(round(period_s * rate)))
    with Sitl("--vessels", str(n), "--spacing", "5", "--status-interval", "0", f"--rate={rate}",
              n_vessels=n) as sim:
        socks, encs, parsers = [], [], []
        for k, port in enumerate(sim.ports):
            s = tcp_connect(port)
            e = m.MAVLink(None, srcSystem=255, srcComponent=190)
            s.sendall(e.param_set_encode(k + 1, 1, b"MOT_SLEWRATE", 0, 9).pack(e))
            s.sendall(e.command_long_encode(k + 1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(e))
            for mid in FAST:
                s.sendall(e.command_long_encode(k + 1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, int(1e6 / hz),
                                                0, 0, 0, 0, 0).pack(e))
            s.setblocking(False)
            socks.append(s)
            encs.append(e)
            parsers.append(new_parser())
        sim.step(1)
        n_msgs = 0
        steps = int(round(seconds * rate / period_ticks))
        t0 = time.perf_counter()
        for i in range(steps):
            for k, s in enumerate(socks):
                try:
                    while True:
                        data = s.recv(1 << 20)
                        if not data:
                            break
                        if parse:
                            n_msgs += len(parsers[k].parse_buffer(data) or [])
                except BlockingIOError:
                    pass
                steer = 1500 + int(200 * math.sin(0.01 * i + k))
                s.setblocking(True)
                s.sendall(encs[k].rc_channels_override_encode(k + 1, 1, steer, 65535, 1800, *([65535] * 5))
                          .pack(encs[k]))
                s.setblocking(False)
            sim.step(period_ticks)
        wall = time.perf_counter() - t0
        for s in socks:
            s.close()
    return seconds / wall, n_msgs


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--vessels", type=int, default=6)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", default="50,100", help="physics rates to try (50 = ArduPilot Rover's loop rate)")
    ap.add_argument("--hz", type=float, default=50.0, help="rate of the three position/attitude messages")
    args = ap.parse_args()
    print(f"{args.vessels} vessels, {args.seconds:g} s simulated, {args.hz:g} Hz position/attitude telemetry")
    for rate in (int(r) for r in args.rates.split(",")):
        for period in (0.02, 0.1, 1.0):
            for parse in (True, False):
                speedup, n_msgs = run(args.vessels, args.seconds, period, rate, parse, args.hz)
                what = f"{n_msgs} messages parsed by the client" if parse else "client reads, does not parse"
                print(f"physics {rate:3d} Hz, client period {period * 1000:5.0f} ms: speed-up {speedup:6.1f}x "
                      f"real time ({what})", flush=True)


if __name__ == "__main__":
    main()
