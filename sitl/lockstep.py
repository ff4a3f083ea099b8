"""Lockstep: the simulator advances only when told to, over a plain-text TCP control socket.

Protocol (``--lockstep``, control socket on 127.0.0.1:``--control-port``, default base_port + 9;
ASCII lines ending in "\\n", one reply line per command, commands run in order):

    step [N]      advance N physics ticks (default 1). First every MAVLink byte already received on
                  any boat's sockets is read and applied (boat order, then connection order), at the
                  current simulated time; then N ticks run, each: autopilot update, physics step,
                  telemetry due at the new time. The reply is sent only after all telemetry of the
                  N ticks was written to the MAVLink sockets:
                  -> "ok <tick> <t>"   (tick count and simulated time in seconds, repr of a float)
    run S         the same for round(S / dt) ticks (S seconds of simulated time)
    time          -> "ok <tick> <t>"
    stats         -> "ok <json of the counters>"
    quit          -> "ok bye", then the simulator closes its logs and exits with status 0
    anything else -> "err <reason>"

Determinism: nothing depends on the wall clock in this mode. Telemetry timestamps, RC override
timeouts, latency and loss all use simulated time and seeded generators, and input is applied only
at step boundaries. A client that sends MAVLink and then ``step`` on loopback gets its messages
applied at that step (Linux delivers loopback data into the receiving socket before send() returns).
Clients must open their TCP sockets with TCP_NODELAY (pymavlink's mavutil does): otherwise Nagle's
algorithm may hold a small frame back while an earlier one is unacknowledged, past the ``step``.
Runs with the same inputs give the same bytes on every socket, tlog and trace.csv.
"""

from __future__ import annotations

import json
import socket

MAX_LINE = 4096


class ControlServer:
    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))
        self.sock.listen(4)
        self.port = self.sock.getsockname()[1]
        self.clients: dict[socket.socket, bytearray] = {}

    def close(self) -> None:
        for c in self.clients:
            c.close()
        self.sock.close()

    def accept(self) -> socket.socket | None:
        try:
            c, _ = self.sock.accept()
        except OSError:
            return None
        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.clients[c] = bytearray()
        return c

    def read_lines(self, c: socket.socket) -> list[str] | None:
        """Complete lines from client c, or None if it closed."""
        try:
            data = c.recv(65536)
        except OSError:
            data = b""
        if not data:
            self.drop(c)
            return None
        buf = self.clients[c]
        buf += data
        lines = []
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            lines.append(line.decode("ascii", "replace").strip())
        if len(buf) > MAX_LINE:
            buf.clear()
            lines.append("<line too long>")
        return lines

    def drop(self, c: socket.socket) -> None:
        self.clients.pop(c, None)
        c.close()

    @staticmethod
    def reply(c: socket.socket, text: str) -> None:
        try:
            c.sendall((text + "\n").encode("ascii", "replace"))
        except OSError:
            pass


def parse(line: str, dt: float) -> tuple[str, int] | tuple[str, str]:
    """('step', n) / ('time', 0) / ('stats', 0) / ('quit', 0) / ('err', reason)."""
    parts = line.split()
    if not parts:
        return "err", "empty command"
    cmd, args = parts[0].lower(), parts[1:]
    if cmd in ("step", "run"):
        if len(args) > 1:
            return "err", f"{cmd} takes one argument"
        try:
            if cmd == "step":
                n = int(args[0]) if args else 1
            else:
                n = int(round(float(args[0]) / dt)) if args else 0
        except ValueError:
            return "err", f"bad number: {args[0]!r}"
        if not 1 <= n <= 10_000_000:
            return "err", "the number of ticks must be in 1..10000000"
        return "step", n
    if cmd in ("time", "stats", "quit") and not args:
        return cmd, 0
    return "err", f"unknown command {ascii(line[:40])}"


def stats_reply(counters) -> str:
    return "ok " + json.dumps(dict(sorted(counters.items())), separators=(",", ":"))
