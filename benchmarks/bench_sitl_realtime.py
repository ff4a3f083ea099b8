"""How many boats one simulator process holds in real time, at 50 Hz telemetry each, on one core.

    .venv/bin/python benchmarks/bench_sitl_realtime.py [--sizes 50,100,150,200] [--seconds 10] [--all50]

For each fleet size N the simulator runs pinned to one CPU (sched_setaffinity), every boat has a TCP
client (in this process, on another CPU when there is one) that reads and discards the bytes, and every
boat streams GLOBAL_POSITION_INT, ATTITUDE and LOCAL_POSITION_NED at 50 Hz (the state a formation daemon
needs) plus ArduPilot's 1 Hz defaults for the rest (``--all50``: all ten streamed messages at 50 Hz).
Physics at 50 Hz (the default; ``--rate 100`` to compare). Two measurements per N:
  * lockstep throughput: simulated seconds per wall second (>= 1 means it can hold real time);
  * a real-time run of the same fleet: ticks late by more than 0.1 s (must be 0) and frames delivered.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "sitl"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl.mav import mavlink as m  # noqa: E402
from sitl_helpers import Sitl, tcp_connect  # noqa: E402

FAST = (m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
ALL = FAST + (m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_SYS_STATUS, m.MAVLINK_MSG_ID_SYSTEM_TIME,
              m.MAVLINK_MSG_ID_GPS_RAW_INT, m.MAVLINK_MSG_ID_VFR_HUD, m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
              m.MAVLINK_MSG_ID_RC_CHANNELS)


def pin(pid: int, cpu: int) -> None:
    try:
        os.sched_setaffinity(pid, {cpu})
    except (AttributeError, OSError):
        pass


def connect_all(sim: Sitl, ids: tuple[int, ...]) -> list[socket.socket]:
    socks = []
    for k, port in enumerate(sim.ports):
        s = tcp_connect(port)
        enc = m.MAVLink(None, srcSystem=255, srcComponent=190)
        for mid in ids:
            s.sendall(enc.command_long_encode(k + 1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 20000, 0, 0, 0, 0,
                                              0).pack(enc))
        s.setblocking(False)
        socks.append(s)
    return socks


def drain(socks) -> int:
    n = 0
    for s in socks:
        try:
            while True:
                d = s.recv(1 << 20)
                if not d:
                    break
                n += len(d)
        except BlockingIOError:
            pass
    return n


def lockstep_factor(n: int, seconds: float, ids, rate: int) -> tuple[float, int]:
    with Sitl("--vessels", str(n), "--spacing", "3", "--status-interval", "0", f"--rate={rate}", n_vessels=n) as sim:
        pin(sim.proc.pid, 0)
        socks = connect_all(sim, ids)
        sim.step(1)
        drain(socks)
        nbytes = 0
        t0 = time.perf_counter()
        for _ in range(int(seconds * 10)):
            sim.step(rate // 10)    # 0.1 s
            nbytes += drain(socks)
        wall = time.perf_counter() - t0
        for s in socks:
            s.close()
    return seconds / wall, nbytes


def realtime_check(n: int, seconds: float, ids, rate: int) -> dict:
    import json
    err = Path(f"/tmp/bench_sitl_rt_{os.getpid()}.err")
    sim = Sitl("--vessels", str(n), "--spacing", "3", "--status-interval", "0", "--duration", str(seconds + 1),
               f"--rate={rate}", n_vessels=n, lockstep=False, stderr_path=str(err))
    pin(sim.proc.pid, 0)
    socks = connect_all(sim, ids)
    nbytes = 0
    end = time.monotonic() + seconds + 3
    while sim.alive() and time.monotonic() < end:
        nbytes += drain(socks)
        time.sleep(0.005)
    nbytes += drain(socks)
    for s in socks:
        s.close()
    sim.stop()
    last = [ln for ln in err.read_text().splitlines() if ln.startswith("usv-sitl t=")][-1]
    err.unlink()
    fields = dict(kv.split("=", 1) for kv in last.split()[1:])
    return {"t_sim": fields.get("t"), "late_ticks": int(fields.get("late_ticks", 0)),
            "tx_frames": int(fields.get("tx_frames", 0)), "bytes_read": nbytes, "status": json.dumps(last)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="25,50,100,150,200,250")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--all50", action="store_true")
    ap.add_argument("--rate", type=int, default=50, help="physics rate (50 = default, ArduPilot Rover's loop)")
    args = ap.parse_args()
    ids = ALL if args.all50 else FAST
    pin(0, 1 if os.cpu_count() and os.cpu_count() > 1 else 0)
    label = "all 10 streamed messages" if args.all50 else "GLOBAL_POSITION_INT+ATTITUDE+LOCAL_POSITION_NED"
    print(f"50 Hz: {label}; physics {args.rate} Hz; simulator pinned to CPU 0")
    print(f"{'N':>5} {'lockstep sim-s/wall-s':>22} {'MB/s read':>10} {'real-time late ticks':>21} {'frames/s':>9}")
    best = 0
    for n in (int(x) for x in args.sizes.split(",")):
        factor, nbytes = lockstep_factor(n, args.seconds, ids, args.rate)
        rt = realtime_check(n, args.seconds, ids, args.rate) if factor >= 0.9 else None
        late = rt["late_ticks"] if rt else "-"
        fps = rt["tx_frames"] / (args.seconds + 1) if rt else 0
        print(f"{n:5d} {factor:22.2f} {nbytes / 1e6 / (args.seconds / factor):10.2f} {late!s:>21} {fps:9.0f}",
              flush=True)
        if factor >= 1.0 and rt and rt["late_ticks"] == 0:
            best = n
        if factor < 0.8:
            break
    print(f"held in real time: {best} vessels (largest N tried with factor >= 1 and no late tick)")


if __name__ == "__main__":
    main()
