"""The fleet on real water, end to end: real processes (usv-sitl, usvctl leader, one usvctl run per boat)
flying in the SITL's current, wind, wrong hull and thruster lag (the fleet file's ``environment:`` and
``truth:``), each daemon estimating its water (``compensation: on``, the default).

Bounds: the issue's 5 cm and 10 mrad for the formation. They leave room for what the network adds to the
offline sim's sub-centimetre result (tests/test_water.py): the SITL's position quantum of 1e-7 deg
(1.1 cm) and 1 cm/s, ArduPilot's 1 % throttle steps, a 20 ms command latency (one SITL tick).
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from waiting import remaining

ROOT = Path(__file__).resolve().parents[2]
FLEET = yaml.safe_load((ROOT / "config" / "fleets" / "seed-6.yaml").read_text())


def fleet_up(path: Path, out: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", str(path), "--out", str(out), *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=remaining())


@pytest.mark.timeout(1800)
def test_seed6_holds_in_current_wind_model_error_and_lag(tmp_path):
    d = copy.deepcopy(FLEET)
    d["environment"] = {"current": {"east": 0.0, "north": 0.5}, "wind": {"speed": 6.0, "from_deg": 270.0},
                        "thruster_tau_s": 0.2}
    d["truth"] = {"vessel": {k: v * 1.15 for k, v in
                             {"m11": 200.0, "m22": 250.0, "m33": 80.0, "d11": 70.0, "d22": 100.0, "d33": 50.0}.items()}}
    d["defaults"]["actuators"] = dict(d["defaults"]["actuators"], lag_s=0.2)   # the lag as identified
    d["tolerance"] = {"l": 0.05, "angle": 0.01}
    # 30 s of warm-up, as offline (tests/test_water.py): the estimators find the current (within 30 s, the
    # test below) before the formation is judged; 6 s (the daemons' start alone) leaves that transient, with
    # boats turned over, in the judged window
    d.setdefault("sim", {})["warmup_s"] = 30.0
    path = tmp_path / "water.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    p = fleet_up(path, tmp_path / "run", "--speedup", "2", "--no-figures")
    assert p.returncode == 0, p.stdout + p.stderr[-3000:]
    doc = json.loads((tmp_path / "run" / "metrics.json").read_text())
    for bid, m in doc["boats"].items():
        if m["law"] not in ("lpsi", "ll"):
            continue
        assert not m["diverged"], (bid, m["problems"])
        l_err, second = (abs(e) for e in m["final_errors"])
        assert l_err < 0.05 and second < (0.01 if m["law"] == "lpsi" else 0.05), (bid, m["final_errors"])


@pytest.mark.timeout(1200)
def test_the_daemon_finds_the_sitl_s_current_within_30_s(tmp_path):
    """One l-psi boat behind a leader on a circle (R = 15 m, 1 m/s) in the SITL's 0.5 m/s current flowing
    east (along the first heading: found as the boat turns; 12 s offline, tests/test_water.py): its daemon's
    estimate, from its 1 Hz status, is within 0.05 m/s of the truth from 30 s on."""
    d = {"name": "circle-in-a-current", "fleet": "circle", "duration": 60.0, "start": 0.0,
         "environment": {"current": {"east": 0.5, "north": 0.0}},
         "daemon": {"rate_hz": 20}, "zenoh": {"mode": "peer", "lease_s": 2.0},
         "boats": [{"id": 1, "law": "virtual", "trajectory": {"kind": "circle", "center": [0, 0], "radius": 15.0,
                                                             "speed": 1.0, "phase_deg": -90}},
                   {"id": 2, "law": "lpsi", "neighbours": [1]}],
         "shapes": {"follow": {2: {"l": 5.0, "psi_deg": 180.0}}}, "schedule": [{"at": 0, "shape": "follow"}],
         "tolerance": {"l": 0.05, "angle": 0.01}}
    path = tmp_path / "circle.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    p = fleet_up(path, tmp_path / "run", "--speedup", "2", "--no-figures")
    assert p.returncode == 0, p.stdout + p.stderr[-3000:]
    est = json.loads((tmp_path / "run" / "metrics.json").read_text())["estimates"]["boats"]["2"]
    rows = np.array(est)
    late = rows[rows[:, 0] >= 30.0]
    assert len(late) >= 10, rows[:, 0]   # 1 Hz statuses of wall time: one per 2 s of the second half at x2
    err = np.hypot(late[:, 1] - 0.5, late[:, 2])
    assert np.all(err < 0.05), (err.max(), late[:, :3])
    assert math.isfinite(float(rows[-1, 3]))
