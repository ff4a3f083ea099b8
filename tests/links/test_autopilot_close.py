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
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from usvctl.adapters.mavlink import AutopilotLink  # noqa: E402

MAV = mavutil.mavlink


def _flooding_autopilot(listener: socket.socket, got: dict, flooded: threading.Event) -> None:
    """Accept one client, fill its receive buffer with heartbeats, read nothing for a while, then read to EOF."""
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
    time.sleep(0.3)                           # the client sends its last commands and closes meanwhile
    conn.setblocking(True)
    conn.settimeout(3.0)
    data = b""
    try:
        while chunk := conn.recv(65536):
            data += chunk
    except (ConnectionResetError, socket.timeout) as exc:
        got["error"] = repr(exc)
    got["data"] = data
    conn.close()


def test_last_commands_survive_close_with_unread_telemetry():
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    got: dict = {}
    flooded = threading.Event()
    t = threading.Thread(target=_flooding_autopilot, args=(listener, got, flooded), daemon=True)
    t.start()
    link = AutopilotLink(f"tcp:127.0.0.1:{port}", target_system=1)
    assert flooded.wait(5.0)
    link.send_rc_override(1500, 1500)
    link.release_overrides()
    link.arm(False)
    link.close()
    t.join(5.0)
    listener.close()
    assert "error" not in got, got.get("error")
    parser = MAV.MAVLink(None)
    msgs = [m for m in parser.parse_buffer(got["data"]) or []]
    kinds = [m.get_type() for m in msgs]
    assert kinds[-3:] == ["RC_CHANNELS_OVERRIDE", "RC_CHANNELS_OVERRIDE", "COMMAND_LONG"], kinds
    release, disarm = msgs[-2], msgs[-1]
    assert (release.chan1_raw, release.chan3_raw) == (0, 0)
    assert disarm.command == MAV.MAV_CMD_COMPONENT_ARM_DISARM and disarm.param1 == 0.0
