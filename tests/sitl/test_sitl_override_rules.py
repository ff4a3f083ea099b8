"""RC override rules of ArduPilot: only SYSID_MYGCS, RC_OVERRIDE_TIME, release, HOLD neutral, bad PWM."""

import pytest

from sitl_helpers import Gcs, Sitl, mavutil

ML = mavutil.mavlink


@pytest.fixture()
def rig():
    with Sitl("--vessels", "2", n_vessels=2) as sim:
        gcs = Gcs(sim.ports[0])
        other = Gcs(sim.ports[0], sysid=42)          # a second ground station on the same boat
        gcs.param_set("MOT_SLEWRATE", 0)
        gcs.set_interval(ML.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50)
        gcs.set_interval(ML.MAVLINK_MSG_ID_RC_CHANNELS, 50)
        gcs.arm(True)
        sim.step(1)
        gcs.drain()
        other.drain()
        yield sim, gcs, other
        gcs.close()
        other.close()


def servo(gcs, msgs):
    s = gcs.last(msgs, "SERVO_OUTPUT_RAW")
    return s.servo1_raw, s.servo3_raw


def test_override_from_other_sysid_is_ignored(rig):
    sim, gcs, other = rig
    other.override(1900, 1900)
    sim.step(10)
    assert servo(gcs, gcs.drain()) == (1500, 1500)
    assert sim.stats()["rc_not_mygcs"] == 1
    gcs.param_set("SYSID_MYGCS", 42)                 # now the other station is "my GCS"
    sim.step(1)
    other.override(1500, 1765)                       # 1765 -> 50 % throttle
    sim.step(10)
    assert servo(gcs, gcs.drain()) == (1750, 1750)


def test_override_times_out_after_rc_override_time(rig):
    sim, gcs, _ = rig
    gcs.override(1500, 2000)                         # full ahead, applied at t0
    t0 = sim.step(1) - 0.01
    msgs = gcs.drain()
    assert servo(gcs, msgs) == (2000, 2000)
    sim.step(285)                                    # t0 + 2.86 s: still overridden
    msgs = gcs.drain()
    assert servo(gcs, msgs) == (2000, 2000) and gcs.last(msgs, "RC_CHANNELS").chan3_raw == 2000
    sim.step(20)                                     # t0 + 3.06 s: lapsed (3 s default), outputs to trim
    msgs = gcs.drain()
    assert servo(gcs, msgs) == (1500, 1500) and gcs.last(msgs, "RC_CHANNELS").chan3_raw == 1500
    # the exact instant: the last 2000 is at t < t0 + 3, trim from t >= t0 + 3 (+ one tick of output)
    lapse = [s.time_usec for s in gcs.of(msgs, "SERVO_OUTPUT_RAW") if s.servo3_raw == 1500][0]
    assert 3.0 <= lapse / 1e6 - t0 <= 3.0 + 0.021
    # a shorter RC_OVERRIDE_TIME is honoured
    gcs.param_set("RC_OVERRIDE_TIME", 0.5)
    gcs.override(1500, 2000)
    sim.step(40)
    assert servo(gcs, gcs.drain()) == (2000, 2000)
    sim.step(15)
    assert servo(gcs, gcs.drain()) == (1500, 1500)


def test_release_hold_and_disarm_are_neutral(rig):
    sim, gcs, _ = rig
    gcs.override(1500, 1900)
    sim.step(5)
    assert servo(gcs, gcs.drain())[1] > 1500
    gcs.override(0, 0)                               # 0 releases the channel
    sim.step(5)
    assert servo(gcs, gcs.drain()) == (1500, 1500)
    gcs.override(1900, 1900)
    sim.step(5)
    assert servo(gcs, gcs.drain()) != (1500, 1500)
    gcs.set_mode(4)                                  # HOLD: thrusters neutral though the override holds
    sim.step(5)
    msgs = gcs.drain()
    assert servo(gcs, msgs) == (1500, 1500) and gcs.last(msgs, "RC_CHANNELS").chan3_raw == 1900
    gcs.set_mode(0)
    sim.step(5)
    assert servo(gcs, gcs.drain()) != (1500, 1500)
    gcs.arm(False)
    sim.step(5)
    assert servo(gcs, gcs.drain()) == (1500, 1500)


def test_bad_pwm_other_target_and_manual_control(rig):
    sim, gcs, _ = rig
    gcs.override(2500, 65535)                        # out of range: ignored and counted
    gcs.override(65535, 700)
    sim.step(5)
    assert servo(gcs, gcs.drain()) == (1500, 1500)
    gcs.override(1900, 1900, target=2)               # for boat sysid 2: not ours
    sim.step(5)
    assert servo(gcs, gcs.drain()) == (1500, 1500)
    st = sim.stats()
    assert st["pwm_out_of_range"] == 2 and st["other_sysid"] >= 1
    gcs.mav.manual_control_send(1, 0, 0, 1000, 0, 0)   # x, y steering, z throttle, r: full ahead
    sim.step(5)
    assert servo(gcs, gcs.drain()) == (2000, 2000)
    gcs.mav.manual_control_send(1, 0, 1000, 0, 0, 0)   # full right, no throttle: spin clockwise
    sim.step(5)
    assert servo(gcs, gcs.drain()) == (2000, 1000)


def test_set_mode_message_and_refused_modes(rig):
    sim, gcs, _ = rig
    gcs.mav.set_mode_send(1, ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    gcs.set_mode(10)                                 # AUTO: not simulated, refused
    sim.step(100)
    msgs = gcs.drain()
    acks = [(a.command, a.result) for a in gcs.of(msgs, "COMMAND_ACK")]
    assert (ML.MAVLINK_MSG_ID_SET_MODE, ML.MAV_RESULT_ACCEPTED) in acks
    assert (ML.MAV_CMD_DO_SET_MODE, ML.MAV_RESULT_FAILED) in acks
    assert gcs.last(msgs, "HEARTBEAT").custom_mode == 4
