"""UDP --out like MAVProxy's, and MAVProxy itself (the PyPI ground station) connected headless."""

import os
import re
import shutil
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from sitl.mav import mavlink as m, new_parser
from sitl_helpers import Gcs, Sitl, free_udp_port, sitl_env
from waiting import wait_for


def _waiting(sock: socket.socket, parser) -> list:
    """(message, sender) of every datagram already waiting on a non-blocking UDP socket."""
    out = []
    while True:
        try:
            data, addr = sock.recvfrom(65536)
        except BlockingIOError:
            return out
        out += [(msg, addr) for msg in parser.parse_buffer(data) or []]


def test_udp_out_each_boat_from_its_own_socket():
    port = free_udp_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", port))
    gcs.setblocking(False)
    with Sitl("--vessels", "2", "--out", f"udp:127.0.0.1:{port}", n_vessels=2) as sim:
        sim.step(1)
        parser, sources = new_parser(), {}
        for msg, addr in _waiting(gcs, parser):
            if msg.get_type() == "HEARTBEAT":
                sources[msg.get_srcSystem()] = addr
        assert set(sources) == {1, 2} and sources[1] != sources[2]
        enc = m.MAVLink(None, srcSystem=255, srcComponent=190)
        gcs.sendto(enc.command_long_encode(2, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(enc),
                   sources[2])
        sim.step(100)
        acks, armed = [], {}
        for msg, _ in _waiting(gcs, parser):
            if msg.get_type() == "COMMAND_ACK":
                acks.append((msg.get_srcSystem(), msg.command, msg.result))
            if msg.get_type() == "HEARTBEAT":
                armed[msg.get_srcSystem()] = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
        assert acks == [(2, m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_ACCEPTED)]
        assert armed == {1: False, 2: True}
    gcs.close()


def test_out_boats_only_the_chosen_boats_send_to_the_out():
    """--out-boats 1: boat 1 (sysid 2) alone streams to the --out address (a clock for a big fleet)."""
    port = free_udp_port()
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", port))
    gcs.setblocking(False)
    with Sitl("--vessels", "3", "--out", f"127.0.0.1:{port}", "--out-boats", "1", n_vessels=3) as sim:
        sim.step(150)  # 3 s: three rounds of the 1 Hz streams
        kinds = {}
        for msg, _ in _waiting(gcs, new_parser()):
            kinds.setdefault(msg.get_srcSystem(), set()).add(msg.get_type())
        assert set(kinds) == {2}
        assert {"HEARTBEAT", "SYSTEM_TIME", "GLOBAL_POSITION_INT"} <= kinds[2]
    gcs.close()


def _mavproxy() -> str:
    exe = Path(os.sys.executable).with_name("mavproxy.py")
    if exe.exists():
        return str(exe)
    found = shutil.which("mavproxy.py")
    if not found:
        pytest.fail("MAVProxy is not installed (pip install MAVProxy)")
    return found


def _wait_for(path: Path, pattern: str) -> re.Match:
    """MAVProxy's output until it shows ``pattern`` (bounded by the test's deadline, tests/waiting.py)."""
    try:
        return wait_for(lambda: re.search(pattern, path.read_text(errors="replace")), f"MAVProxy printing {pattern!r}",
                        0.2)
    except AssertionError as exc:
        raise AssertionError(f"{exc}:\n{path.read_text(errors='replace')[-3000:]}") from None


def test_mavproxy_reads_mode_and_position(tmp_path):
    home = (-35.363262, 149.165237, 584.0)
    # real time (MAVProxy paces itself by the wall clock); the boat sits still at its home
    with Sitl("--vessels", "1", f"--home={home[0]},{home[1]},{home[2]},90", lockstep=False) as sim:
        out = tmp_path / "mavproxy.out"
        with open(out, "w") as fh:
            proc = subprocess.Popen([_mavproxy(), f"--master=tcp:127.0.0.1:{sim.ports[0]}", "--daemon",
                                     "--non-interactive", f"--state-basedir={tmp_path}",
                                     "--cmd=watch GLOBAL_POSITION_INT"],
                                    cwd=tmp_path, stdout=fh, stderr=subprocess.STDOUT, env=sitl_env(),
                                    stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            _wait_for(out, r"online system 1")
            _wait_for(out, r"Mode MANUAL")
            pos = _wait_for(out, r"GLOBAL_POSITION_INT \{[^}]*lat : (-?\d+), lon : (-?\d+)")
            assert abs(int(pos.group(1)) - home[0] * 1e7) <= 1 and abs(int(pos.group(2)) - home[1] * 1e7) <= 1
            hdg = _wait_for(out, r"GLOBAL_POSITION_INT \{[^}]*hdg : (\d+)")
            assert int(hdg.group(1)) == 9000                         # --home heading 90 = East
            gcs = Gcs(sim.ports[0])                                  # a second station changes the mode
            gcs.set_mode(4)
            _wait_for(out, r"Mode HOLD")
            gcs.close()
        finally:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)


def _recv_msgs(sock, parser, until):
    """Messages read from a UDP socket until until(msgs) holds (real-time mode; the test's deadline bounds
    the wait, tests/waiting.py)."""
    sock.settimeout(0.2)
    msgs = []

    def done():
        try:
            data, addr = sock.recvfrom(65536)
        except socket.timeout:
            return until(msgs)
        msgs.extend((m_, addr) for m_ in parser.parse_buffer(data) or [])
        return until(msgs)
    wait_for(done, "the messages awaited on a UDP socket", period=0)
    return msgs


def test_out_stride_and_real_time_udp_commands():
    base = free_udp_port()
    socks = []
    for k in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", base + 7 * k))
        except OSError:
            pytest.skip("UDP port of the stride is taken")
        socks.append(s)
    with Sitl("--vessels", "2", "--out", f"127.0.0.1:{base}", "--out-stride", "7", "--speedup", "5",
              n_vessels=2, lockstep=False):
        got = []
        for k, s in enumerate(socks):
            msgs = _recv_msgs(s, new_parser(), lambda ms: any(x.get_type() == "HEARTBEAT" for x, _ in ms))
            got.append({x.get_srcSystem() for x, _ in msgs})
        assert got == [{1}, {2}]
        # a command over UDP in real-time mode: boat 2 arms and acks
        _, addr2 = _recv_msgs(socks[1], new_parser(), lambda ms: bool(ms))[0]
        enc = m.MAVLink(None, srcSystem=255, srcComponent=190)
        socks[1].sendto(enc.command_long_encode(2, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
                        .pack(enc), addr2)
        msgs = _recv_msgs(socks[1], new_parser(), lambda ms: any(x.get_type() == "COMMAND_ACK" for x, _ in ms))
        ack = [x for x, _ in msgs if x.get_type() == "COMMAND_ACK"][0]
        assert (ack.command, ack.result) == (m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_ACCEPTED)
    for s in socks:
        s.close()
