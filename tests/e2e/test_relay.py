"""`usvctl relay`: a MAVLink vehicle that is not ours (here a SITL boat nobody commands) as a neighbour."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from usvctl.service.fleet_up import free_ports, free_sitl_base
from usvctl.adapters.zenoh_bus import Bus
from usvctl.config.bus import BusConfig
from usvctl.offline.trace import read_trace
from waiting import remaining, wait_for

ROOT = Path(__file__).resolve().parents[2]
EPOCH = 1767225600.0       # the SITL's Unix time at t = 0 (2026-01-01), given, so that a relayed stamp is checkable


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
    sitl = subprocess.Popen([sys.executable, "-m", "sitl", "--fleet", str(tmp_path / "sitl.yaml"), "--base-port",
                             str(base), "--trace", str(trace), "--epoch", str(EPOCH)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    relay = None
    try:
        ready = sitl.stdout.readline()             # its readiness line, once its sockets are open
        assert ready.startswith("usv-sitl ready"), ready
        relay = subprocess.Popen([sys.executable, "-m", "usvctl", "relay", "--fleet", str(path), "--boat", "1",
                                  "--mavlink", f"tcp:127.0.0.1:{base}"], cwd=ROOT, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
        cfg = BusConfig(fleet="relay", connect=(f"tcp/127.0.0.1:{p1}",), listen=(f"tcp/127.0.0.1:{p2}",))
        with Bus(cfg, 2, [1]) as bus:
            wait_for(lambda: bus.counters["received"] >= 3, "three relayed states on the bus", period=0.1)
            s = bus.last_state(1)
    finally:
        for p in (relay, sitl):
            if p is not None:
                p.terminate()
                p.wait(remaining())
    # the relayed state is the vehicle where the SITL had it at that time (GLOBAL_POSITION_INT: 1e-7 deg)
    header, table = read_trace(trace)
    col = {n: k for k, n in enumerate(header)}
    assert not s.accel_valid                       # a foreign vehicle sends no acceleration: receivers estimate it
    # the stamp is the vehicle's clock (SYSTEM_TIME's Unix time at boot + the position's time_boot_ms), not the
    # relay's: the trace has a row every tick, and the one at the stamp's time (time_boot_ms: 1 ms, the float
    # sum with the epoch: 0.25 us) is where the relayed position was, to GLOBAL_POSITION_INT's rounding to
    # 1e-7 deg: half a step is 0.555 cm North (1.110 cm per 1e-7 deg of latitude at 35.4 deg S) and 0.454 cm
    # East (x cos 35.4 deg); the state's float32 adds < 1e-6 m at 30 m
    k = int(np.argmin(np.abs(table[:, 0] - (s.stamp - EPOCH))))
    r = table[k]
    assert abs(r[0] - (s.stamp - EPOCH)) < 1e-3, (s.stamp - EPOCH, r[0])
    assert abs(r[col["x_9"]] - s.x) < 0.00455 and abs(r[col["y_9"]] - s.y) < 0.00556, (r[col["x_9"]], r[col["y_9"]], s)
    assert abs(math.remainder(r[col["theta_9"]] - s.theta, 2 * math.pi)) < 0.01   # heading North: theta pi/2
    assert abs(s.vy - r[col["u_9"]] * math.sin(r[col["theta_9"]])) < 0.02      # ground velocity, cm/s resolution
