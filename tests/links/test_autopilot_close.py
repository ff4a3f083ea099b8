"""The daemon's last commands reach the autopilot even when it closes a TCP link full of unread telemetry.

Closing a TCP socket whose receive buffer holds unread data makes Linux answer with a reset instead of a FIN
(RFC 1122 4.2.2.13); a peer that has not read the last bytes yet then loses them. On a companion computer the
receive buffer is never empty (telemetry streams at the control rate), so without a graceful close the
neutral thrust, the released overrides and the disarm of a SIGTERM could vanish. Real sockets on 127.0.0.1.
"""

from __future__ import annotations

import os
import socket
import threading

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from usvctl.adapters.mavlink import AutopilotLink  # noqa: E402
from waiting import remaining, wait_for  # noqa: E402

MAV = mavutil.mavlink
TCP_ESTABLISHED = 1                            # linux/tcp_states.h; tcp_info's first byte is the state


def _tcp_state(conn: socket.socket) -> int:
    return conn.getsockopt(socket.IPPROTO_TCP, socket.TCP_INFO, 8)[0]


def _flooding_autopilot(listener: socket.socket, got: dict, flooded: threading.Event) -> None:
    """Accept one client, fill its receive buffer with heartbeats, read nothing until the client has ended its
    side of the connection (its FIN, or a reset, has arrived: the socket left ESTABLISHED), then read to EOF.
    Reading only then is what makes a reset lose the last commands: had it read them as they came, a close
    that resets would go unnoticed."""
    conn, _ = listener.accept()
    enc = MAV.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = enc.heartbeat_encode(MAV.MAV_TYPE_SURFACE_BOAT, MAV.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0).pack(enc)
    conn.setblocking(False)
    sent = 0
    try:
        while sent < 4 << 20:                 # until the client's buffers are full (it never reads)
            sent += conn.send(hb * 64)
    except BlockingIOError:
        pass
    flooded.set()
    try:
        wait_for(lambda: _tcp_state(conn) != TCP_ESTABLISHED, "the client's FIN or reset")
    except AssertionError as exc:
        got["error"] = str(exc)
    conn.setblocking(True)
    conn.settimeout(remaining())              # after its FIN the data and the EOF are here: the deadline guards a hang
    data = b""
    try:
        while chunk := conn.recv(65536):
            data += chunk
    except (ConnectionResetError, socket.timeout) as exc:
        got["error"] = repr(exc)
    got["data"] = data
    conn.close()


def _last_commands(close) -> dict:
    """A link to the flooding autopilot sends neutral, releases the overrides, disarms, and is closed with
    ``close(link)``; what the autopilot read ({"data": bytes} and "error" if its read failed)."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    got: dict = {}
    flooded = threading.Event()
    t = threading.Thread(target=_flooding_autopilot, args=(listener, got, flooded), daemon=True)
    t.start()
    link = AutopilotLink(f"tcp:127.0.0.1:{port}", target_system=1)
    assert flooded.wait(remaining()), "the autopilot never filled the client's buffers"
    link.send_rc_override(1500, 1500)
    link.release_overrides()
    link.arm(False)
    close(link)
    t.join(remaining())
    listener.close()
    return got


def test_last_commands_survive_close_with_unread_telemetry():
    got = _last_commands(lambda link: link.close())
    assert "error" not in got, got.get("error")
    parser = MAV.MAVLink(None)
    msgs = [m for m in parser.parse_buffer(got["data"]) or []]
    kinds = [m.get_type() for m in msgs]
    assert kinds[-3:] == ["RC_CHANNELS_OVERRIDE", "RC_CHANNELS_OVERRIDE", "COMMAND_LONG"], kinds
    release, disarm = msgs[-2], msgs[-1]
    assert (release.chan1_raw, release.chan3_raw) == (0, 0)
    assert disarm.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM and disarm.param1 == 0.0


def test_the_setup_catches_a_plain_close():
    """The check above is not vacuous: in the same setup a plain close of the socket (no half-close, no
    drain) resets the connection, and the autopilot's read fails."""
    got = _last_commands(lambda link: link.conn.close())
    assert "ConnectionResetError" in got.get("error", ""), got.get("error")
