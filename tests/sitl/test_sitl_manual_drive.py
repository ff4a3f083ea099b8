"""A pymavlink GCS drives a simulated boat in MANUAL over a real TCP socket, and what the boat reports
is what the core model (usvctl.core.model, usvctl.core.mixer) integrates for the same commands."""

import math

import numpy as np
import pymap3d
import pytest

from usvctl.core import frames
from usvctl.core.mixer import ThrustCurve, TwinThrusters
from usvctl.core.model import FleetParams, VesselParams, rk4_step

from sitl_helpers import Gcs, Sitl, mavutil

ML = mavutil.mavlink
ORIGIN = (47.0, 8.0, 300.0)
TRUTH = VesselParams(m11=180.0, m22=260.0, m33=70.0, d11=60.0, d22=110.0, d33=45.0)  # not the seed values
FLEET = f"""
origin: {{lat: {ORIGIN[0]}, lon: {ORIGIN[1]}, alt: {ORIGIN[2]}}}
vessel: {{m11: 180, m22: 260, m33: 70, d11: 60, d22: 110, d33: 45}}
actuators: {{frame: skid, separation: 0.8, thruster: {{max_forward: 300, max_reverse: 150}}}}
boats:
  - {{id: 5, initial: {{x: 12.0, y: -7.5, heading_deg: 30}}}}
"""
MIXER = TwinThrusters(0.8, ThrustCurve(300.0, 150.0))


def esc(pwm):
    return (pwm - 1500) / 500.0


def expected_pwm(ch1, ch3):
    """Golden pipeline by hand: RC (dz 30, 1000-2000) -> skid mix inside the box -> servo PWM."""
    def ctl(pwm, high):
        if pwm > 1530:
            return int(high * (pwm - 1530) / 470)
        if pwm < 1470:
            return -int(high * (1470 - pwm) / 470)
        return 0
    s, t = ctl(ch1, 4500) / 4500.0, ctl(ch3, 100) / 100.0
    assert abs(s) + abs(t) <= 1.0
    left, right = t + s, t - s
    return 1500 + int(left * 500) if left > 0 else 1500 - int(-left * 500), \
        1500 + int(right * 500) if right > 0 else 1500 - int(-right * 500)


@pytest.fixture(params=[50, 100], ids=["50Hz-default", "100Hz"])
def boat(tmp_path, request):
    p = tmp_path / "fleet.yaml"
    p.write_text(FLEET)
    with Sitl("--fleet", str(p), f"--rate={request.param}") as sim:
        gcs = Gcs(sim.ports[0])
        sim.rate = request.param
        yield sim, gcs
        gcs.close()


def test_heartbeat_arm_manual_override_matches_core_model(boat):
    sim, gcs = boat
    rate, dt = sim.rate, 1.0 / sim.rate
    assert sim.step(1) == dt
    msgs = gcs.drain()
    hb = gcs.last(msgs, "HEARTBEAT")
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == ML.MAV_TYPE_SURFACE_BOAT and hb.autopilot == ML.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 0                                       # Rover MANUAL (INITIAL_MODE 0)
    assert not hb.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.system_status == ML.MAV_STATE_ACTIVE                 # Rover: STANDBY only in HOLD
    assert mavutil.mode_string_v10(hb) == "MANUAL"

    gcs.param_set("MOT_SLEWRATE", 0)        # ArduPilot's default 100 %/s ramp off, for a step input
    gcs.set_mode(4)                          # HOLD
    gcs.arm(True)
    for mid in (ML.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, ML.MAVLINK_MSG_ID_ATTITUDE, ML.MAVLINK_MSG_ID_VFR_HUD,
                ML.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, ML.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                ML.MAVLINK_MSG_ID_HEARTBEAT):
        gcs.set_interval(mid, 50)
    sim.step(1)
    msgs = gcs.drain()
    acks = {(a.command, a.result) for a in gcs.of(msgs, "COMMAND_ACK")}
    assert (ML.MAV_CMD_COMPONENT_ARM_DISARM, ML.MAV_RESULT_ACCEPTED) in acks
    assert (ML.MAV_CMD_DO_SET_MODE, ML.MAV_RESULT_ACCEPTED) in acks
    assert (ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAV_RESULT_ACCEPTED) in acks
    pv = gcs.last(msgs, "PARAM_VALUE")
    assert pv.param_id == "MOT_SLEWRATE" and pv.param_value == 0.0
    sim.step(1)
    hb = gcs.last(gcs.drain(), "HEARTBEAT")
    assert hb.custom_mode == 4 and hb.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED
    assert not hb.base_mode & ML.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    assert hb.system_status == ML.MAV_STATE_STANDBY

    gcs.set_mode(0)
    t0 = sim.step(1)                         # the time at which the override below is applied
    gcs.drain()
    ch1, ch3 = 1700, 1800                    # right turn, 57 % throttle
    pwm_l, pwm_r = expected_pwm(ch1, ch3)
    reports = []
    for _ in range(4):                       # 4 s, the override refreshed every second (< RC_OVERRIDE_TIME)
        gcs.override(ch1, ch3)
        sim.step(rate)
        reports += gcs.drain()
    servo = gcs.of(reports, "SERVO_OUTPUT_RAW")
    assert {(s.servo1_raw, s.servo3_raw) for s in servo} == {(pwm_l, pwm_r)}
    assert pwm_l > pwm_r > 1500

    # the core model, integrated from the initial state for the same commands
    F, T = MIXER.to_forces(esc(pwm_l), esc(pwm_r))
    fp = FleetParams([TRUTH])
    x = np.array([[12.0, -7.5, math.radians(30), 0.0, 0.0, 0.0]])
    expected = {}
    for k in range(1, 4 * rate + 1):
        x = rk4_step(x, np.array([F]), np.array([T]), fp, dt)
        expected[round((t0 + dt * k) * 1000)] = x[0].copy()

    gpi = gcs.of(reports, "GLOBAL_POSITION_INT")
    att = {a.time_boot_ms: a for a in gcs.of(reports, "ATTITUDE")}
    hud = gcs.of(reports, "VFR_HUD")
    assert len(gpi) == 200 and len(att) == 200                     # 50 Hz for 4 simulated seconds
    for g in gpi:
        st = expected[g.time_boot_ms]
        lat, lon, _ = frames.geodetic_from_local(st[0], st[1], 0.0, ORIGIN)
        assert abs(g.lat - lat * 1e7) <= 1.0 and abs(g.lon - lon * 1e7) <= 1.0
        ve = st[3] * math.cos(st[2]) - st[4] * math.sin(st[2])
        vn = st[3] * math.sin(st[2]) + st[4] * math.cos(st[2])
        assert abs(g.vx - vn * 100) <= 1.0 and abs(g.vy - ve * 100) <= 1.0      # NED, cm/s
        a = att[g.time_boot_ms]
        assert abs(frames.wrap_pi(a.yaw - frames.yaw_from_theta(st[2]))) < 1e-5
        assert a.yawspeed == pytest.approx(-st[5], abs=1e-5)                   # FRD
        assert abs(g.hdg / 100.0 - math.degrees(frames.wrap_2pi(a.yaw))) < 0.011 or g.hdg < 2
    final = expected[round((t0 + 4.0) * 1000)]
    last = expected[gpi[-1].time_boot_ms]                       # VFR_HUD is on the same 50 Hz schedule
    assert hud[-1].groundspeed == pytest.approx(math.hypot(last[3], last[4]), abs=1e-5)
    assert hud[-1].throttle == 57
    # the boat did move and turn as the model says: > 3 m, right turn (theta decreasing)
    assert math.hypot(final[0] - 12.0, final[1] + 7.5) > 3.0 and final[2] < math.radians(30) - 0.5
    for lpn in gcs.of(reports, "LOCAL_POSITION_NED"):                   # relative to the start (EKF origin)
        st = expected[lpn.time_boot_ms]
        assert lpn.x == pytest.approx(st[1] + 7.5, abs=1e-4) and lpn.y == pytest.approx(st[0] - 12.0, abs=1e-4)


def test_timestamps_follow_simulated_time(boat):
    sim, gcs = boat
    gcs.set_interval(ML.MAVLINK_MSG_ID_SYSTEM_TIME, 10)
    t = sim.step(sim.rate * 5 // 2)
    msgs = gcs.drain()
    st = gcs.of(msgs, "SYSTEM_TIME")
    assert st[-1].time_boot_ms == 2500 and t == 2.5
    assert st[-1].time_unix_usec == 1767225600 * 10 ** 6 + 2_500_000        # lockstep epoch + t
    hb_times = [m.get_header() for m in gcs.of(msgs, "HEARTBEAT")]
    assert len(hb_times) == 3                                              # 1 Hz: t = dt, 1.0, 2.0
    gps = gcs.last(msgs, "GPS_RAW_INT")
    assert gps.fix_type == 3 and gps.time_usec == 1767225600 * 10 ** 6 + 2_000_000
    origin_lat, origin_lon, _ = frames.geodetic_from_local(12.0, -7.5, 0.0, ORIGIN)
    assert abs(gps.lat - origin_lat * 1e7) <= 1 and abs(gps.lon - origin_lon * 1e7) <= 1
    # and back, by pymap3d itself: the reported position is the start (12, -7.5) to the 1e-7 deg quantum, rounded:
    # 0.5e-7 deg x (M + h) = 5.6 mm North, 0.5e-7 deg x (N + h) cos(47 deg) = 3.8 mm East (+1e-6 m of pymap3d)
    e, n, _ = pymap3d.geodetic2enu(gps.lat * 1e-7, gps.lon * 1e-7, gps.alt * 1e-3, *ORIGIN)
    q = math.radians(0.5e-7)
    assert abs(n + 7.5) <= q * (pymap3d.meridian(ORIGIN[0], deg=True) + ORIGIN[2]) + 1e-6, n
    assert abs(e - 12.0) <= q * (pymap3d.parallel(ORIGIN[0], deg=True)            # parallel: N cos(lat)
                                 + ORIGIN[2] * math.cos(math.radians(ORIGIN[0]))) + 1e-6, e
