"""``usvctl identify --drive`` and ``--tlog`` against a real usv-sitl process whose hull differs from the fleet
file's model (``truth:``, every parameter 15-25 % off), with sensor noise on (0.3 m GPS, 1 deg heading) and a 0.2 s thruster lag.

Why the issue's 5 % is reachable: the maneuver (speed steps through 0.5-2 m/s, a zig-zag of +-25 deg with a yaw
torque alternately full and half, U-turns at the box's edge) changes u, v and r independently of each other and
of the damping terms, so the six columns of the integrated-Eq. 1 regressor are far from collinear: its scaled
condition number is asserted below 100 (the identification calls > 1e3 poor excitation), and an error of the data
reaches the estimates multiplied by at most that. The data errors are small: the ground velocity and yaw rate
come exact up to the wire's 1 cm/s, and the heading noise is averaged out by the heading filter
(``core.identification.smoothed_heading``). A steady turn or a straight line would give a condition of 1e4 or
infinity and the same tolerance would fail (tests/test_identify.py shows the problems reported then).

Then the point of it: seed-6 in ``usvctl sim`` on that true hull with the plain law (``compensation: off``, no
integral action to hide a wrong model) ends 0.27 m off with the fleet file's model, more than the 5 cm
tolerance, and within it with the identified ``vessel:``.

The SITL runs at --speedup (real time, faster): the assertions are on simulated quantities only, none on the
wall clock.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from sitl_helpers import REPO, Sitl, sitl_env
from waiting import remaining

FLEET = yaml.safe_load((REPO / "config" / "fleets" / "seed-6.yaml").read_text())
MODEL = {"m11": 200.0, "m22": 250.0, "m33": 80.0, "d11": 70.0, "d22": 100.0, "d33": 50.0}
OFF = {"m11": 1.20, "m22": 1.15, "m33": 0.80, "d11": 1.25, "d22": 0.85, "d33": 1.20}
TRUTH = {k: v * OFF[k] for k, v in MODEL.items()}
BOX_M = 40.0
LAG_S = 0.2   # the SITL's thruster lag (its plant's exact discretisation per 20 ms step: measured 0.19-0.2 s)


def fleet_file(tmp: Path, port: int, noise: bool = True) -> Path:
    d = copy.deepcopy(FLEET)
    d["boats"] = [b for b in d["boats"] if b["id"] in (1, 2)]
    d["boats"][1]["mavlink"] = f"tcp:127.0.0.1:{port}"
    d["boats"][1].pop("zenoh", None)
    d["boats"][0].pop("zenoh", None)
    d["shapes"] = {k: {2: v[2]} for k, v in d["shapes"].items()}
    d["schedule"] = [{"at": 0, "shape": "rectangle"}]
    d.pop("zenoh", None)
    if noise:
        d["environment"] = {"noise": {"position_m": 0.3, "heading_deg": 1.0}, "seed": 7, "thruster_tau_s": LAG_S}
    d["truth"] = {"vessel": TRUTH}
    path = tmp / "ident.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    return path


def usvctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", *args], cwd=REPO, env=sitl_env(), capture_output=True,
                          text=True, timeout=remaining())


def estimates(path: Path) -> dict:
    return yaml.safe_load(path.read_text())["vessel"]


def hull_within_5_percent(p: subprocess.CompletedProcess, out: Path, label: str) -> None:
    """An identify run that ended (0, or 1 with problems reported) and wrote every parameter within 5 %."""
    print(p.stdout)
    assert p.returncode in (0, 1), p.stdout + p.stderr[-3000:]
    got = estimates(out / "vessel.yaml")
    errors = {k: got[k] / TRUTH[k] - 1 for k in TRUTH}
    print(f"{label} errors", {k: f"{e:+.2%}" for k, e in errors.items()})
    assert all(abs(e) < 0.05 for e in errors.values()), errors


@pytest.mark.timeout(900)
def test_drive_and_tlog_recover_the_hull_within_5_percent(tmp_path):
    from sitl_helpers import free_base_port
    base = free_base_port(1)
    fleet = fleet_file(tmp_path, base)
    tlogs = tmp_path / "tlog"
    with Sitl("--fleet", str(fleet), "--rate", "50", "--speedup", "5", "--tlog", str(tlogs), lockstep=False,
              base_port=base) as sim:
        p = usvctl("identify", "--drive", "--fleet", str(fleet), "--boat", "2", "--box", str(BOX_M), "--out",
                   str(tmp_path / "drive"))
        assert sim.alive()
        time.sleep(1.0)   # the SITL's heartbeats after the drive, into its tlog
    hull_within_5_percent(p, tmp_path / "drive", "drive")
    cond = float(p.stdout.split("condition number ")[1].split(";")[0])
    assert cond < 100, cond
    tau = float(p.stdout.split("thruster lag ")[1].split(" s")[0])
    assert abs(tau - LAG_S) < 0.03, tau
    assert yaml.safe_load((tmp_path / "drive" / "vessel.yaml").read_text())["actuators"]["lag_s"] == pytest.approx(tau, abs=1e-3)
    box = float(p.stdout.split("at most ")[1].split(" m")[0])
    assert box < BOX_M
    (tlog,) = tlogs.glob("*.tlog")
    beats, servos = after_drive(tlog)
    assert any(armed and mode == 0 for armed, mode in beats), "never armed in MANUAL"
    assert not beats[-1][0], "still armed after the drive"
    assert servos[-1][0] in (0, 1500) and servos[-1][2] in (0, 1500), servos[-1]   # neutral (or no pulse)
    # the tlog of the same run
    q = usvctl("identify", "--tlog", str(tlog), "--fleet", str(fleet), "--boat", "2", "--out", str(tmp_path / "tl"))
    hull_within_5_percent(q, tmp_path / "tl", "tlog")
    assert (tmp_path / "tl" / "trace.csv").is_file()
    # the fleet flown with the identified hull converges where the fleet file's model did not
    wrong = seed6_sim(tmp_path, "wrong", None)
    right = seed6_sim(tmp_path, "identified", estimates(tmp_path / "drive" / "vessel.yaml"))
    print(f"seed-6, plain law, true hull: final error {wrong:.3f} m with the model, {right:.4f} m identified")
    assert wrong > 0.05 and right < 0.05, (wrong, right)


def seed6_sim(tmp: Path, name: str, vessel: dict | None) -> float:
    """``usvctl sim`` of seed-6 on the true hull, plain law; the worst follower's final distance error [m]."""
    d = copy.deepcopy(FLEET)
    d["truth"] = {"vessel": TRUTH}
    d["compensation"] = "off"
    d.setdefault("sim", {})["warmup_s"] = 30.0
    if vessel is not None:
        d["defaults"]["vessel"] = vessel
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    p = usvctl("sim", str(path), "--out", str(tmp / name), "--no-figures", "--quiet")
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads((tmp / name / "metrics.json").read_text())
    followers = [m for m in doc["boats"].values() if m["law"] in ("lpsi", "ll")]
    assert not any(m.get("diverged") for m in followers)
    return max(max(abs(m["final_errors"][0]), abs(m["final_errors"][1]) if m["law"] == "ll" else 0.0)
               for m in followers)


def after_drive(tlog: Path) -> tuple[list, list]:
    """The boat's heartbeats (armed, custom mode) and SERVO_OUTPUT_RAW (servo1..3) in the tlog, in order."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil
    conn = mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    beats, servos = [], []
    while (m := conn.recv_match(type=["HEARTBEAT", "SERVO_OUTPUT_RAW"])) is not None:
        if m.get_type() == "HEARTBEAT":
            beats.append((bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED), m.custom_mode))
        else:
            servos.append((m.servo1_raw, m.servo2_raw, m.servo3_raw))
    conn.close()
    return beats, servos


@pytest.mark.timeout(300)
def test_sigterm_mid_drive_leaves_the_boat_neutral_and_disarmed(tmp_path):
    """SIGTERM during the maneuver: the drive stops, sends neutral, releases the overrides and disarms (exit 130);
    the SITL's tlog shows the boat armed in MANUAL during it and disarmed and neutral after."""
    from sitl_helpers import free_base_port
    base = free_base_port(1)
    fleet = fleet_file(tmp_path, base, noise=False)
    tlogs = tmp_path / "tlog"
    with Sitl("--fleet", str(fleet), "--rate", "50", "--speedup", "5", "--tlog", str(tlogs), lockstep=False,
              base_port=base):
        p = subprocess.Popen([sys.executable, "-m", "usvctl", "identify", "--drive", "--fleet", str(fleet), "--boat",
                              "2", "--out", str(tmp_path / "drive")], cwd=REPO, env=sitl_env(),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(8.0)    # well into the maneuver (setup takes about a second); not an assertion
        p.terminate()
        out, err = p.communicate(timeout=remaining())
        time.sleep(1.0)    # the SITL's heartbeats after it, into the tlog
    assert p.returncode == 130 and "interrupted" in err, out + err[-2000:]
    (tlog,) = tlogs.glob("*.tlog")
    beats, servos = after_drive(tlog)
    assert any(armed and mode == 0 for armed, mode in beats), "never armed in MANUAL"
    assert any(s[0] not in (0, 1500) for s in servos), "never driven"
    assert not beats[-1][0], "still armed after SIGTERM"
    assert servos[-1][0] in (0, 1500) and servos[-1][2] in (0, 1500), servos[-1]
