"""Environment and faults (current, wind, thruster lag, noise, latency, loss), the rudder frame, and the
status line with its counters."""

import math
import statistics

import pytest

from sitl_helpers import Gcs, Sitl, mavutil

ML = mavutil.mavlink


def start(*args, **kw):
    sim = Sitl("--vessels", "1", "--home=-35.363262,149.165237,584,0", *args, **kw)
    gcs = Gcs(sim.ports[0])
    gcs.param_set("MOT_SLEWRATE", 0)
    for mid in (ML.MAVLINK_MSG_ID_LOCAL_POSITION_NED, ML.MAVLINK_MSG_ID_ATTITUDE, ML.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW):
        gcs.set_interval(mid, 50)
    sim.step(1)
    gcs.drain()
    return sim, gcs


def test_current_carries_a_drifting_boat():
    sim, gcs = start("--current", "0.3,-0.2")
    try:
        sim.step(1000)
        lp = gcs.last(gcs.drain(), "LOCAL_POSITION_NED")
        assert lp.vx == pytest.approx(-0.2, abs=1e-6) and lp.vy == pytest.approx(0.3, abs=1e-6)
        assert lp.x == pytest.approx(-0.2 * lp.time_boot_ms / 1000, abs=1e-3)
    finally:
        gcs.close()
        sim.stop()


def test_wind_pushes_downwind():
    sim, gcs = start("--wind", "5,270,2")          # from the West: pushes East, 50 N
    try:
        sim.step(3000)
        lp = gcs.last(gcs.drain(), "LOCAL_POSITION_NED")
        assert lp.y > 5.0 and abs(lp.x) < 0.5 * lp.y and lp.vy > 0
    finally:
        gcs.close()
        sim.stop()


def test_thruster_lag_delays_the_speed():
    speeds = {}
    for tau in ("0", "1.0"):
        sim, gcs = start("--thruster-tau", tau)
        try:
            gcs.arm(True)
            gcs.override(1500, 2000)
            sim.step(50)
            speeds[tau] = gcs.last(gcs.drain(), "LOCAL_POSITION_NED").vx
        finally:
            gcs.close()
            sim.stop()
    assert speeds["0"] > 0.5 and speeds["1.0"] < 0.5 * speeds["0"]


def test_noise_latency_and_loss_on_the_wire():
    sim, gcs = start("--noise-pos", "0.5", "--noise-heading", "2", "--latency", "0.2", "--loss", "0.2",
                     "--seed", "5")
    try:
        gcs.request(ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        sim.step(10)                               # 0.1 s < latency: nothing of it yet
        assert not gcs.of(gcs.drain(), "AUTOPILOT_VERSION")
        sim.step(1000)
        msgs = gcs.drain()
        lps = gcs.of(msgs, "LOCAL_POSITION_NED")
        assert 300 < len(lps) < 480                # 500 sent at 50 Hz, about 20 % lost
        xs = [p.x for p in lps]
        assert 0.3 < statistics.pstdev(xs) < 0.7 and abs(statistics.mean(xs)) < 0.15
        yaws = [math.degrees(a.yaw) for a in gcs.of(msgs, "ATTITUDE")]
        assert 1.0 < statistics.pstdev(yaws) < 3.0
        assert sim.stats()["tx_lost"] > 50
    finally:
        gcs.close()
        sim.stop()


RUDDER = """
origin: {lat: 10, lon: 20, alt: 0}
actuators: {frame: rudder, propeller: {max_forward: 400, max_reverse: 100}, rudder_gain: 30, wash_gain: 0.1}
boats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 90}}]
"""


def test_rudder_boat_steers_with_servo1(tmp_path):
    p = tmp_path / "rudder.yaml"
    p.write_text(RUDDER)
    with Sitl("--fleet", str(p)) as sim:
        gcs = Gcs(sim.ports[0])
        gcs.param_set("MOT_SLEWRATE", 0)
        gcs.set_interval(ML.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50)
        gcs.set_interval(ML.MAVLINK_MSG_ID_ATTITUDE, 50)
        gcs.mav.param_request_read_send(1, 1, b"SERVO1_FUNCTION", -1)
        gcs.override(1800, 1800)                   # disarmed: the rudder moves, the propeller stays at trim
        sim.step(10)
        msgs = gcs.drain()
        assert gcs.last(msgs, "PARAM_VALUE").param_value == 26          # GroundSteering
        s = gcs.last(msgs, "SERVO_OUTPUT_RAW")
        assert s.servo1_raw > 1500 and s.servo3_raw == 1500
        gcs.arm(True)
        for _ in range(3):
            gcs.override(1800, 1800)
            sim.step(100)
        msgs = gcs.drain()
        s = gcs.last(msgs, "SERVO_OUTPUT_RAW")
        assert s.servo1_raw > 1500 and s.servo3_raw > 1500
        att = gcs.last(msgs, "ATTITUDE")
        assert att.yawspeed > 0.05 and att.yaw > 0.05                   # steering right turns clockwise
        gcs.close()


def test_status_line_shows_counters(tmp_path):
    err = tmp_path / "stderr.txt"
    with Sitl("--vessels", "1", stderr_path=str(err)) as sim:
        g = Gcs(sim.ports[0], sysid=77)
        g.override(1900, 1900)
        g.conn.write(b"\x00" * 40 + b"not mavlink at all " * 4)
        sim.step(10)
        g.close()
    text = err.read_text()
    line = [ln for ln in text.splitlines() if ln.startswith("usv-sitl t=")][-1]
    assert "rc_not_mygcs=1" in line and "bad_data=" in line and "vessels=1" in line
