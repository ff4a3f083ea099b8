"""`usvctl relay`: a MAVLink vehicle that is not ours (here a SITL boat nobody commands) as a neighbour."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import yaml

from usvctl.service.fleet_up import free_ports, free_sitl_base
from usvctl.adapters.zenoh_bus import Bus
from usvctl.config.bus import BusConfig
from usvctl.offline.trace import read_trace

ROOT = Path(__file__).resolve().parents[2]


def test_a_foreign_vehicle_reaches_the_bus_as_a_neighbour(tmp_path):
    p1, p2 = free_ports(2)
    base = free_sitl_base(1)
    fleet = {
        "name": "relay", "fleet": "relay", "duration": 30, "start": 0.0,
        "boats": [
            {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "speed": 1.0},
             "zenoh": {"listen": [f"tcp/127.0.0.1:{p1}"]}},
            {"id": 2, "law": "lpsi", "neighbours": [1], "initial": {"x": -5, "y": 0, "heading_deg": 0}}],
        "shapes": {"s": {"2": {"l": 5.0, "psi_deg": 180.0}}}, "schedule": [{"at": 0, "shape": "s"}]}
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(fleet))
    # one SITL boat at 20 m East, 10 m North, heading North (yaw 0), 1.5 m/s, nobody driving it
    sitl_fleet = {"name": "foreign", "duration": 30, "boats": [
        {"id": 9, "law": "track", "trajectory": {"kind": "line", "start": [0, 0], "speed": 1.0},
         "initial": {"x": 20.0, "y": 10.0, "heading_deg": 90.0, "u": 1.5}}]}
    (tmp_path / "sitl.yaml").write_text(yaml.safe_dump(sitl_fleet))
    trace = tmp_path / "sitl.csv"
    started = time.time()
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--fleet", str(tmp_path / "sitl.yaml"), "--base-port",
                             str(base), "--trace", str(trace)], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    relay = None
    try:
        time.sleep(1.0)
        relay = subprocess.Popen([sys.executable, "-m", "usvctl", "relay", "--fleet", str(path), "--boat", "1",
                                  "--mavlink", f"tcp:127.0.0.1:{base}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
        cfg = BusConfig(fleet="relay", connect=(f"tcp/127.0.0.1:{p1}",), listen=(f"tcp/127.0.0.1:{p2}",))
        with Bus(cfg, 2, [1]) as bus:
            deadline = time.monotonic() + 15.0
            while bus.counters["received"] < 3 and time.monotonic() < deadline:
                time.sleep(0.1)
            assert bus.counters["received"] >= 3, bus.counters
            s = bus.last_state(1)
    finally:
        for p in (relay, sitl):
            if p is not None:
                p.terminate()
                p.wait(10)
    # the relayed state is the vehicle where the SITL had it at that time (GLOBAL_POSITION_INT: 1e-7 deg)
    header, table = read_trace(trace)
    col = {n: k for k, n in enumerate(header)}
    assert not s.accel_valid                       # a foreign vehicle sends no acceleration: receivers estimate it
    assert started - 5.0 < s.stamp < time.time() + 5.0  # the vehicle's SYSTEM_TIME (the SITL's epoch is now)
    rows = [r for r in table if abs((r[col["x_9"]] - s.x)) < 0.05 and abs(r[col["y_9"]] - s.y) < 0.05]
    assert rows, (s.x, s.y)                         # the relayed position is one the boat really had
    r = rows[0]
    assert abs(math.remainder(r[col["theta_9"]] - s.theta, 2 * math.pi)) < 0.01   # heading North: theta pi/2
    assert abs(s.vy - r[col["u_9"]] * math.sin(r[col["theta_9"]])) < 0.02      # ground velocity, cm/s resolution
