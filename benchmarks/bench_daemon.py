"""The daemon's figures (issue 4 targets): prints them, asserts nothing. Run: python benchmarks/bench_daemon.py

1. telemetry arrival -> command sent, p50 / p99: this script plays the autopilot on a TCP port (pymavlink),
   sends ATTITUDE and GLOBAL_POSITION_INT at the control rate (HEARTBEAT and SYSTEM_TIME at 1 Hz, as the
   daemon asks an ArduPilot autopilot) to a real `usvctl run` process
   (a follower of a virtual leader published by `usvctl leader` on the system clock), and times each
   RC_CHANNELS_OVERRIDE against the GLOBAL_POSITION_INT that triggered it (both ends on loopback, so the
   figure includes two TCP hops and pymavlink's parsing on each side); target p99 < 2 ms;
2. CPU share and RSS of that daemon at 50 Hz from /proc over the same run; targets < 5 % of a core, < 100 MB;
   with --members N the fleet file has N boats, the daemon under test is the last one (every other hull comes
   before it in the formation's order, so its safety layer keeps clear of all of them: the most work), flown
   at its slot, and this script publishes the other N - 2 members' states at their slots (20 Hz, with
   liveliness tokens) on Zenoh straight to the daemon (issue 11's target: still p99 < 2 ms and < 5 % with 30);
3. with --fleet-sizes, the largest fleet `usvctl fleet up` holds in real time with every follower
   converged: a grid of l-psi and l-l followers behind a virtual leader, every boat within two links of
   it (target >= 30 boats; `grid` says why not a ladder or a chain).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from usvctl.service.fleet_up import free_ports  # noqa: E402
from usvctl.core.frames import geodetic_from_local  # noqa: E402

MAV = mavutil.mavlink
ORIGIN = (-35.363262, 149.165237, 584.0)


def grid_places(n: int, columns: int = 6, spacing: float = 5.0) -> tuple[dict, dict]:
    """The grid's cells {(row, column): boat} and every boat's centre {boat: (x, y)} (the leader at 0, 0)."""
    cells = {}
    for k in range(2, n + 1):
        r, c = divmod(k - 2, columns)
        cells[(r, c)] = k
    place = {1: (0.0, 0.0)}
    place.update({k: (-spacing * (r + 1), spacing * (c - (columns - 1) / 2)) for (r, c), k in cells.items()})
    return cells, place


def grid(n: int, columns: int = 6, spacing: float = 5.0, d: float = 1.0) -> tuple[list[dict], dict]:
    """n boats: a virtual leader heading East and n - 1 followers on a grid behind it, `columns` abreast.

    Checkerboard roles keep every boat within two links of the leader: a cell with (row + column) even
    is an anchor (l-psi to the leader, at its place), an odd cell is l-l to two anchors, the one ahead
    (or behind, in the first row) and the one beside it, which meet it at a right angle
    (sin(alpha2 - alpha1) = +-1, far from the l-l singularity). Deeper graphs are not a fair test of the
    daemon: position errors of a ladder of l-l boats (each on the two before it) add up rung by rung
    (|F|max 118 N at boat 15, 815 N at boat 21, 12 kN at boat 24; a 30-boat ladder diverges offline even with continuous
    evaluation), and a chain of l-psi boats passes heading wobble down the line; `usvctl check` flags both.
    Returns (boat entries without links, shape values)."""
    cells, place = grid_places(n, columns, spacing)
    boats = [{"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}}]
    shape = {}
    for (r, c), k in cells.items():
        px, py = place[k][0] + d, place[k][1]
        ahead = [cells.get((r - 1, c)) if r else cells.get((r + 1, c))]
        beside = [cells.get((r, c - 1)), cells.get((r, c + 1))]
        pair = [next((j for j in ahead if j), None), next((j for j in beside if j), None)]
        if (r + c) % 2 == 0 or None in pair:
            boats.append({"id": k, "law": "lpsi", "neighbours": [1]})
            shape[str(k)] = {"l": math.hypot(px, py), "psi_deg": math.degrees(math.atan2(py, px))}
            continue
        a, b = pair
        (ax, ay), (bx, by) = place[a], place[b]
        side = "left" if (bx - ax) * (py - ay) - (by - ay) * (px - ax) > 0 else "right"
        boats.append({"id": k, "law": "ll", "neighbours": [a, b], "side": side})
        shape[str(k)] = {"l": [math.hypot(px - ax, py - ay), math.hypot(px - bx, py - by)]}
    for b in boats[1:]:
        b["initial"] = {"slot_offset": [0.5, 0.5], "heading_offset_deg": 5}
    return boats, shape


def fleet_doc(n: int, ports: list[int], mav_port: int | None, rate: float, compensation: str = "on") -> dict:
    """The grid fleet of n boats (boat 1 a virtual leader on a line East at 1 m/s) on loopback ports."""
    boats, shape = grid(n)
    for b in boats:
        k = b["id"]
        b["zenoh"] = {"listen": [f"tcp/127.0.0.1:{ports[k - 1]}"],
                      "connect": [f"tcp/127.0.0.1:{ports[j - 1]}" for j in b.get("neighbours", [])]}
        if mav_port is not None and b["law"] != "virtual":
            b["mavlink"] = f"tcp:127.0.0.1:{mav_port}"
    return {"name": f"grid-{n}", "fleet": f"grid{n}", "duration": 60, "start": 0.0,
            "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": ORIGIN[2]}, "daemon": {"rate_hz": rate},
            "zenoh": {"lease_s": 2.0}, "boats": boats, "shapes": {"grid": shape},
            "schedule": [{"at": 0, "shape": "grid"}], "tolerance": {"l": 0.05, "angle": 0.01},
            "compensation": compensation}


def proc_cpu_rss(pid: int) -> tuple[float, float]:
    """(CPU seconds, RSS MB) of a process from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    cpu = (int(fields[11]) + int(fields[12])) / ticks
    rss = next(int(line.split()[1]) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
               if line.startswith("VmRSS:")) / 1024.0
    return cpu, rss


class FakeMembers:
    """Boats 3..n of the grid fleet on the bus, flying their slots East at 1 m/s: a thread publishing their
    states at 20 Hz on one Zenoh session connected to the daemon under test, with their tokens."""

    def __init__(self, doc: dict, endpoint: str, start: float, under_test: int):
        import threading

        import zenoh

        from usvctl.core.bus_messages import alive_key, state_key
        from usvctl.core.state_codec import NeighbourState, encode, fleet_tag
        cfg = zenoh.Config()
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
        cfg.insert_json5("listen/endpoints", "[]")
        cfg.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(cfg)
        fleet, tag = doc["fleet"], fleet_tag(doc["fleet"])
        _, places = grid_places(len(doc["boats"]))
        ids = [b["id"] for b in doc["boats"][1:] if b["id"] != under_test]
        self.tokens = [self.session.liveliness().declare_token(alive_key(fleet, j)) for j in ids]
        pubs = {j: self.session.declare_publisher(state_key(fleet, j)) for j in ids}
        self.stop = threading.Event()

        def run():
            seq = 0
            while not self.stop.wait(0.05):
                t = time.time()
                seq += 1
                for j, pub in pubs.items():
                    x, y = places[j]
                    pub.put(encode(NeighbourState(j, 0, seq, t, x + (t - start), y, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
                                                  0.0, True), tag))

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        self.thread.join(2)
        self.session.close()


def latency_and_load(seconds: float, rate: float, compensation: str, members: int = 2) -> None:
    zports = free_ports(max(2, members))
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    mav_port = srv.getsockname()[1]
    start = math.floor(time.time())
    doc = fleet_doc(max(2, members), zports, mav_port, rate, compensation)
    doc["start"] = float(start)
    fakes = None
    with tempfile.TemporaryDirectory() as tmp:
        fleet = Path(tmp) / "fleet.yaml"
        fleet.write_text(yaml.safe_dump(doc))
        leader = subprocess.Popen([sys.executable, "-m", "usvctl", "leader", "--fleet", str(fleet)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        me = max(2, members)
        daemon = subprocess.Popen([sys.executable, "-m", "usvctl", "run", "--fleet", str(fleet), "--boat", str(me)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if members > 2:
            fakes = FakeMembers(doc, f"tcp/127.0.0.1:{zports[me - 1]}", start, me)
        try:
            conn, _ = srv.accept()
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            mav = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
            lat_samples, sent_at = [], {}
            period = 1.0 / rate   # what the daemon asks for; HEARTBEAT and SYSTEM_TIME once a second, as ArduPilot
            next_second = 0.0
            t0 = time.time()
            next_send = time.monotonic()
            cpu0 = None
            rss_max = 0.0
            x, y = grid_places(max(2, members))[1][me] if members > 2 else (-6.0, -3.0)
            x -= 1.0
            while time.time() - t0 < seconds:
                now = time.monotonic()
                if now >= next_send:
                    next_send += period
                    unix = time.time()
                    boot_ms = int((unix - t0) * 1000)
                    x += 1.0 * period
                    lat, lon, _ = geodetic_from_local(x, y, 0.0, ORIGIN)
                    msgs = []
                    if now >= next_second:
                        next_second = now + 1.0
                        msgs += [mav.heartbeat_encode(MAV.MAV_TYPE_SURFACE_BOAT, MAV.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                      MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                                      | MAV.MAV_MODE_FLAG_SAFETY_ARMED, 0, MAV.MAV_STATE_ACTIVE),
                                 mav.system_time_encode(int(unix * 1e6), boot_ms)]
                    msgs += [mav.attitude_encode(boot_ms, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0),
                             mav.global_position_int_encode(boot_ms, int(lat * 1e7), int(lon * 1e7), 0, 0, 0, 100, 0,
                                                            9000)]
                    conn.sendall(b"".join(m.pack(mav) for m in msgs))
                    sent_at[boot_ms] = time.perf_counter()
                conn.settimeout(max(0.0, next_send - time.monotonic()))
                try:
                    data = conn.recv(4096)
                except (socket.timeout, BlockingIOError):
                    data = b""
                got = time.perf_counter()
                if data:
                    for m in (mav.parse_buffer(data) or []):
                        if m.get_type() == "RC_CHANNELS_OVERRIDE" and sent_at:
                            latest = max(sent_at)
                            lat_samples.append(got - sent_at.pop(latest))
                            sent_at.clear()
                if time.time() - t0 > 5.0:
                    c, r = proc_cpu_rss(daemon.pid)
                    rss_max = max(rss_max, r)
                    if cpu0 is None:
                        cpu0, w0 = c, time.monotonic()
            cpu1, w1 = proc_cpu_rss(daemon.pid)[0], time.monotonic()
        finally:
            if fakes is not None:
                fakes.close()
            for p in (daemon, leader):
                p.terminate()
            for p in (daemon, leader):
                p.wait(10)
    lat_samples.sort()
    n = len(lat_samples)
    if n:
        p50, p99 = lat_samples[n // 2] * 1e3, lat_samples[min(n - 1, int(0.99 * n))] * 1e3
        print(f"{members} members, compensation {compensation}: telemetry -> command ({n} ticks at {rate:g} Hz): p50 {p50:.2f} ms, p99 {p99:.2f} ms, "
              f"max {lat_samples[-1] * 1e3:.2f} ms (target p99 < 2 ms)")
    else:
        print("no override received: the daemon did not run (see its log by running it by hand)")
    if cpu0 is not None:
        print(f"{members} members, compensation {compensation}: daemon at {rate:g} Hz: CPU {100 * (cpu1 - cpu0) / (w1 - w0):.1f} % of a core, RSS max {rss_max:.0f} MB "
              "(targets < 5 %, < 100 MB)")


def largest_fleet(sizes: list[int], seconds: float, repeats: int) -> None:
    """Each size `repeats` times: converged (fleet up's exit status) and real time held (its metrics.json)."""
    for n in sizes:
        for attempt in range(repeats):
            doc = fleet_doc(n, free_ports(n), None, 20.0)
            doc["duration"] = seconds
            with tempfile.TemporaryDirectory() as tmp:
                fleet = Path(tmp) / "fleet.yaml"
                fleet.write_text(yaml.safe_dump(doc))
                start = time.monotonic()
                p = subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", str(fleet), "--out", f"{tmp}/out",
                                    "--no-figures"], capture_output=True, text=True)
                wall = time.monotonic() - start
                try:
                    metrics = json.loads((Path(tmp) / "out" / "metrics.json").read_text())
                except (OSError, ValueError):
                    metrics = {}
            rt = metrics.get("realtime", {})
            errs = [abs(e) for b in metrics.get("boats", {}).values() if b["law"] in ("lpsi", "ll")
                    for e in b["final_errors"]]
            verdict = "every follower converged" if p.returncode == 0 else f"NOT converged (status {p.returncode})"
            print(f"fleet up, {n} boats ({n - 1} daemons), {seconds:g} s: {verdict}"
                  f"{f', worst final error {max(errs):.3f}' if errs else ''}; real time "
                  f"{'held' if rt.get('held') else 'NOT held'} (SITL lag max {rt.get('sitl_max_lag_s', float('nan')):.2f} s, "
                  f"slowest daemon {100 * (rt.get('daemon_tick_ratio_min') or float('nan')):.1f} % of its ticks); "
                  f"{wall:.0f} s wall", flush=True)
            if p.returncode != 0 and not metrics:
                print(p.stdout[-2000:], p.stderr[-2000:])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="length of the latency / load run")
    ap.add_argument("--rate", type=float, default=50.0, help="daemon rate for the latency / load run")
    ap.add_argument("--fleet-sizes", type=int, nargs="*", default=[], help="fleet up sizes to try, e.g. 10 20 30 40")
    ap.add_argument("--fleet-seconds", type=float, default=60.0, help="schedule length of each fleet run")
    ap.add_argument("--fleet-repeats", type=int, default=1, help="runs per fleet size (the machine's load varies)")
    ap.add_argument("--skip-latency", action="store_true", help="only the fleet sizes")
    ap.add_argument("--compensation", nargs="+", choices=("on", "off"), default=["on", "off"],
                    help="the latency / load run with the estimator and compensated laws (on, the default of a "
                         "fleet file), the seed's plain laws (off), or both in turn (the default)")
    ap.add_argument("--members", type=int, nargs="+", default=[2],
                    help="fleet sizes of the latency / load run (2: the daemon and its leader; 30: 28 more "
                         "members published by this script)")
    args = ap.parse_args()
    if not args.skip_latency:
        for members in args.members:
            for comp in args.compensation:
                latency_and_load(args.seconds, args.rate, comp, members)
    if args.fleet_sizes:
        largest_fleet(args.fleet_sizes, args.fleet_seconds, args.fleet_repeats)


if __name__ == "__main__":
    main()
