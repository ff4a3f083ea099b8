"""Garbage in never stops the simulator: random bytes, truncated and corrupted frames, unknown message
ids, wild field values and other sysids, over TCP and UDP, are ignored and counted."""

import socket
import struct

from hypothesis import HealthCheck, given, settings, strategies as st

from sitl.mav import mavlink as m
from sitl_helpers import Gcs, Sitl, free_udp_port, tcp_connect

u8 = st.integers(0, 255)
target = st.one_of(st.sampled_from([1, 1, 1, 0]), st.integers(0, 255))
u16 = st.integers(0, 65535)
i16 = st.integers(-32768, 32767)
anyf = st.floats(allow_nan=True, allow_infinity=True, width=32)
name = st.text(alphabet=st.characters(min_codepoint=32, max_codepoint=126), max_size=16).map(str.encode)
E = m.MAVLink(None, srcSystem=255, srcComponent=190)   # only used to build message objects
COMMANDS = st.one_of(st.sampled_from([400, 176, 511, 510, 512, 520, 22, 0]), u16)

MESSAGES = st.one_of(
    st.builds(lambda t, c, p: E.command_long_encode(t, 1, c, 0, *p), target, COMMANDS,
              st.lists(anyf, min_size=7, max_size=7)),
    st.builds(lambda t, c, p, x, y: E.command_int_encode(t, 1, 0, c, 0, 0, *p, x, y, 0.0), target,
              COMMANDS, st.lists(anyf, min_size=4, max_size=4), st.integers(-2**31, 2**31 - 1),
              st.integers(-2**31, 2**31 - 1)),
    st.builds(lambda t, ch: E.rc_channels_override_encode(t, 1, *ch), target,
              st.lists(u16, min_size=18, max_size=18)),
    st.builds(lambda t, a: E.manual_control_encode(t, *a, 0), target,
              st.lists(i16, min_size=4, max_size=4)),
    st.builds(lambda t, n, v: E.param_set_encode(t, 1, n, v, 9), target, name, anyf),
    st.builds(lambda t, n, i: E.param_request_read_encode(t, 1, n, i), target, name, i16),
    st.builds(lambda t: E.param_request_list_encode(t, 1), target),
    st.builds(lambda t, b, c: E.set_mode_encode(t, b, c), target, u8, st.integers(0, 2**32 - 1)),
    st.builds(lambda t, s, r, o: E.request_data_stream_encode(t, 1, s, r, o), target, u8, u16,
              st.integers(0, 1)),
    st.just(None).map(lambda _: E.heartbeat_encode(6, 8, 0, 0, 0)),
)


def frame(msg, sysid: int, mutation: str, pos: int, mavlink1: bool) -> bytes:
    enc = m.MAVLink(None, srcSystem=sysid, srcComponent=190)
    data = msg.pack(enc, force_mavlink1=mavlink1)
    if mutation == "truncate":
        return data[: pos % max(len(data), 1)]
    if mutation == "flip":
        i = pos % len(data)
        return data[:i] + bytes([data[i] ^ 0x5A]) + data[i + 1:]
    if mutation == "unknown_id" and not mavlink1:
        return bytes([0xFD, 3, 0, 0, 0, sysid, 190]) + struct.pack("<I", 60000 + pos % 5000)[:3] + b"abc\x00\x00"
    return data


@st.composite
def payloads(draw):
    kind = draw(st.sampled_from(["garbage", "frame", "frames"]))
    if kind == "garbage":
        return draw(st.binary(max_size=400))
    out = b""
    for _ in range(draw(st.integers(1, 4)) if kind == "frames" else 1):
        msg = draw(MESSAGES)
        out += frame(msg, draw(st.sampled_from([255, 255, 42, 0, 1])),
                     draw(st.sampled_from(["none", "none", "truncate", "flip", "unknown_id"])),
                     draw(st.integers(0, 10_000)), draw(st.booleans()))
        if draw(st.booleans()):
            out += draw(st.binary(max_size=30))
    return out


def test_garbage_never_stops_the_simulator():
    gcs_udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp_port = free_udp_port()
    gcs_udp.bind(("127.0.0.1", udp_port))
    gcs_udp.settimeout(10)
    with Sitl("--vessels", "1", "--out", f"127.0.0.1:{udp_port}") as sim:
        tcp = tcp_connect(sim.ports[0])
        tcp.setblocking(False)
        sim.step(1)
        _, sim_udp = gcs_udp.recvfrom(65536)          # the boat's UDP source address
        gcs_udp.setblocking(False)

        def discard():
            for s in (tcp, gcs_udp):
                try:
                    while s.recv(65536):
                        pass
                except BlockingIOError:
                    pass

        @settings(max_examples=200, deadline=None, database=None,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
        @given(payloads(), st.booleans(), st.integers(1, 50))
        def one(data, via_udp, split):
            if via_udp:
                if data:
                    gcs_udp.sendto(data, sim_udp)
            else:
                tcp.sendall(data[:split])
                tcp.sendall(data[split:])
            sim.step(1)
            discard()
            assert sim.alive()

        one()
        # and one of each kind for sure, so that every counter is exercised whatever hypothesis drew
        enc = m.MAVLink(None, srcSystem=255, srcComponent=190)
        fresh = tcp_connect(sim.ports[0])              # a new parser: no half frame pending from above
        fresh.sendall(b"\x00junk" * 10
                    + frame(E.heartbeat_encode(6, 8, 0, 0, 0), 255, "unknown_id", 7, False)
                    + E.rc_channels_override_encode(1, 1, 3000, *([65535] * 7)).pack(enc)
                    + E.rc_channels_override_encode(9, 1, *([1600] * 8)).pack(enc)
                    + E.param_set_encode(1, 1, b"NOPE", 1.0, 9).pack(enc))
        sim.step(100)
        fresh.close()
        st_ = sim.stats()
        assert sim.alive()
        for key in ("bad_data", "rx_msgs", "unknown_msg", "other_sysid", "pwm_out_of_range", "param_unknown"):
            assert st_.get(key, 0) > 0, (key, st_)
        assert st_.get("handler_error", 0) == 0, st_
        # the boat still answers a well-behaved ground station
        g = Gcs(sim.ports[0])
        g.mav.param_request_read_send(1, 1, b"SYSID_THISMAV", -1)
        sim.step(100)
        msgs = g.drain()
        assert g.last(msgs, "HEARTBEAT").type == m.MAV_TYPE_SURFACE_BOAT
        assert g.last(msgs, "PARAM_VALUE").param_value == 1.0
        g.close()
        tcp.close()
    gcs_udp.close()


def test_control_socket_and_connections_survive_abuse():
    with Sitl("--vessels", "1") as sim:
        for line in [b"", b"step -1", b"step 1 2", b"step x", b"run", b"frobnicate", b"\xff\xfe\x00", b"x" * 5000]:
            sim.ctl.sendall(line + b"\n")
            assert sim.ctl_file.readline().startswith("err"), line
        for _ in range(20):                            # clients that connect, send half a frame and vanish
            s = tcp_connect(sim.ports[0])
            s.sendall(b"\xfd\x09\x00\x00")
            s.close()
        sim.step(10)
        st_ = sim.stats()
        assert st_["clients"] == 20 and st_["disconnects"] == 20 and st_.get("clients_now", 0) == 0
        g = Gcs(sim.ports[0])
        sim.step(100)
        assert g.last(g.drain(), "HEARTBEAT").type == m.MAV_TYPE_SURFACE_BOAT
        g.close()
