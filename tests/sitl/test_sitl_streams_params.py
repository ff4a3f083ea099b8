"""Stream rates (ArduPilot defaults, REQUEST_DATA_STREAM, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE) and the
parameter protocol."""

from collections import Counter

import pytest

from sitl.telemetry import STREAMED
from sitl_helpers import Gcs, Sitl, mavutil

ML = mavutil.mavlink


@pytest.fixture()
def rig():
    with Sitl("--vessels", "1") as sim:
        gcs = Gcs(sim.ports[0])
        sim.step(1)
        gcs.drain()
        yield sim, gcs
        gcs.close()


def counts(gcs, sim, seconds=2):
    sim.step(100 * seconds)
    return Counter(m.get_type() for m in gcs.drain())


def test_default_rates_are_ardupilot_rover_1hz(rig):
    sim, gcs = rig
    c = counts(gcs, sim, 3)
    for name in STREAMED:
        assert c[name] == 3, name
    assert set(STREAMED) == {"HEARTBEAT", "SYS_STATUS", "SYSTEM_TIME", "GPS_RAW_INT", "GLOBAL_POSITION_INT",
                             "LOCAL_POSITION_NED", "ATTITUDE", "VFR_HUD", "SERVO_OUTPUT_RAW", "RC_CHANNELS"}


def test_request_data_stream_and_message_interval(rig):
    sim, gcs = rig
    gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_POSITION, 10, 1)
    gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_EXTRA1, 80, 1)      # capped at 50 Hz
    sim.step(200)
    msgs = gcs.drain()
    c = Counter(m.get_type() for m in msgs)
    assert c["GLOBAL_POSITION_INT"] in (20, 21) and c["ATTITUDE"] in (100, 101) and c["VFR_HUD"] == 2
    for kind, ms in (("GLOBAL_POSITION_INT", 100), ("LOCAL_POSITION_NED", 100), ("ATTITUDE", 20)):
        t = [m.time_boot_ms for m in gcs.of(msgs, kind)]
        assert {b - a for a, b in zip(t[1:], t[2:])} == {ms}, kind
    gcs.mav.request_data_stream_send(1, 1, ML.MAV_DATA_STREAM_ALL, 0, 0)          # stop all streams
    c = counts(gcs, sim)
    assert c["HEARTBEAT"] == 2 and sum(c.values()) == 2
    gcs.set_interval(ML.MAVLINK_MSG_ID_VFR_HUD, 100)                              # capped at 50 Hz
    gcs.mav.command_long_send(1, 1, ML.MAV_CMD_SET_MESSAGE_INTERVAL, 0, ML.MAVLINK_MSG_ID_SYSTEM_TIME, 0,
                              0, 0, 0, 0, 0)                                       # 0 = default (1 Hz)
    gcs.mav.command_long_send(1, 1, ML.MAV_CMD_SET_MESSAGE_INTERVAL, 0, ML.MAVLINK_MSG_ID_HEARTBEAT, -1,
                              0, 0, 0, 0, 0)                                       # -1 = off
    c = counts(gcs, sim)
    assert c["VFR_HUD"] in (100, 101) and c["SYSTEM_TIME"] in (2, 3) and c["HEARTBEAT"] == 0
    gcs.mav.command_long_send(1, 1, ML.MAV_CMD_GET_MESSAGE_INTERVAL, 0, ML.MAVLINK_MSG_ID_VFR_HUD, 0, 0, 0, 0,
                              0, 0)
    gcs.mav.command_long_send(1, 1, ML.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 99999, 1000, 0, 0, 0, 0, 0)
    sim.step(1)
    msgs = gcs.drain()
    assert gcs.last(msgs, "MESSAGE_INTERVAL").interval_us == 20000
    acks = [(a.command, a.result) for a in gcs.of(msgs, "COMMAND_ACK")]
    assert (ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAV_RESULT_FAILED) in acks


def test_request_message_and_unsupported_command(rig):
    sim, gcs = rig
    gcs.request(ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    gcs.request(ML.MAVLINK_MSG_ID_SYS_STATUS)
    gcs.mav.command_long_send(1, 1, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0)
    sim.step(1)
    msgs = gcs.drain()
    av = gcs.last(msgs, "AUTOPILOT_VERSION")
    assert av.capabilities & ML.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert len(gcs.of(msgs, "SYS_STATUS")) == 1
    acks = {a.command: a.result for a in gcs.of(msgs, "COMMAND_ACK")}
    assert acks[ML.MAV_CMD_REQUEST_MESSAGE] == ML.MAV_RESULT_ACCEPTED
    assert acks[ML.MAV_CMD_NAV_TAKEOFF] == ML.MAV_RESULT_UNSUPPORTED
    assert sim.stats()["unsupported_cmd"] == 1


def test_parameters(rig):
    sim, gcs = rig
    gcs.mav.param_request_list_send(1, 1)
    sim.step(1)
    pv = gcs.of(gcs.drain(), "PARAM_VALUE")
    names = [p.param_id for p in pv]
    assert {"SYSID_MYGCS", "RC_OVERRIDE_TIME", "FRAME_CLASS", "SERVO1_FUNCTION", "MOT_THR_MAX",
            "SIM_THRUST_FWD", "SIM_THRUST_REV"} <= set(names)
    assert [p.param_index for p in pv] == list(range(len(pv))) and {p.param_count for p in pv} == {len(pv)}
    values = {p.param_id: p.param_value for p in pv}
    assert values["SYSID_MYGCS"] == 255 and values["RC_OVERRIDE_TIME"] == 3.0 and values["FRAME_CLASS"] == 2
    assert (values["SERVO1_FUNCTION"], values["SERVO3_FUNCTION"]) == (73, 74)   # skid steering
    assert (values["SIM_THRUST_FWD"], values["SIM_THRUST_REV"]) == (400, 200)
    gcs.mav.param_request_read_send(1, 1, b"MOT_THR_MAX", -1)
    gcs.mav.param_request_read_send(1, 1, b"", 2)
    gcs.param_set("MOT_THR_MAX", 500)        # out of range: refused, answered unchanged
    gcs.param_set("FRAME_CLASS", 1)          # read only
    gcs.param_set("NO_SUCH_PARAM", 1)        # unknown: ignored, no answer
    gcs.param_set("MOT_THR_MAX", 60)
    sim.step(1)
    pv = [(p.param_id, p.param_value) for p in gcs.of(gcs.drain(), "PARAM_VALUE")]
    assert pv == [("MOT_THR_MAX", 100), (names[2], values[names[2]]), ("MOT_THR_MAX", 100), ("FRAME_CLASS", 2),
                  ("MOT_THR_MAX", 60)]
    st = sim.stats()
    assert st["param_refused"] == 2 and st["param_unknown"] == 1


def test_thrust_limit_parameter_changes_the_physics(rig):
    sim, gcs = rig
    gcs.param_set("MOT_SLEWRATE", 0)
    gcs.arm(True)
    gcs.set_interval(ML.MAVLINK_MSG_ID_VFR_HUD, 10)

    def speed_after(seconds):
        for _ in range(seconds):
            gcs.override(1500, 2000)
            sim.step(100)
        return gcs.last(gcs.drain(), "VFR_HUD").groundspeed

    v400 = speed_after(30)                   # terminal speed 2 x 400 N / d11 = 11.4 m/s
    assert v400 == pytest.approx(800 / 70, rel=0.01)
    gcs.param_set("SIM_THRUST_FWD", 100)
    v100 = speed_after(30)
    assert v100 == pytest.approx(200 / 70, rel=0.01)
