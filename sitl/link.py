"""Sockets of the simulator, all on 127.0.0.1 (``BIND``; ``usv-sitl --bind`` sets it), all non-blocking, one selector.

Boat k (0-based) serves MAVLink on TCP BIND:(base_port + 10 k), the port scheme of ArduPilot's
SITL (instance k on 5760 + 10 k), any number of clients at once. With ``--out HOST:PORT`` every boat
also sends its telemetry by UDP to that address from its own socket (an ephemeral port), and reads
what comes back on it, like MAVProxy's --out. Each connection has its own pymavlink parser (robust
parsing: garbage becomes BAD_DATA, never an exception). A TCP client that does not read is given up
to ``MAX_BACKLOG`` bytes of backlog, then frames for it are dropped (counted ``tx_overflow``).
"""

from __future__ import annotations

import selectors
import socket

from sitl.counters import Counters
from sitl.mav import new_parser

MAX_BACKLOG = 4 * 1024 * 1024
UDP_MAX = 1400
RECV = 65536
BIND = "127.0.0.1"  # address of the boats' TCP servers and UDP --out sockets (0.0.0.0 in a container)


class TcpClient:
    def __init__(self, sock: socket.socket):
        self.sock = sock
        self.parser = new_parser()
        self.out = bytearray()
        self.closed = False


class BoatLink:
    """All sockets of one boat."""

    def __init__(self, k: int, port: int, outs: list[tuple[str, int]]):
        self.k = k
        self.port = port
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((BIND, port))
        self.listener.listen(64)
        self.listener.setblocking(False)
        self.clients: list[TcpClient] = []
        self.outs = outs
        self.udp = None
        self.udp_parser = new_parser()
        if outs:
            self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.udp.bind((BIND, 0))
            self.udp.setblocking(False)

    def close(self) -> None:
        for c in self.clients:
            c.sock.close()
        self.listener.close()
        if self.udp is not None:
            self.udp.close()


class Links:
    """Every boat's sockets; ``poll`` / ``drain`` return parsed messages as (k, msg) in a fixed order."""

    def __init__(self, ports: list[int], outs: list[tuple[str, int]], counters: Counters, lockstep: bool = False,
                 out_stride: int = 0, out_boats: tuple[int, ...] | None = None):
        """In lockstep, connections are not watched for input (input is read only by ``drain``, at step
        boundaries; new connections are still accepted while idle); TCP clients are watched for output
        only while they have a backlog."""
        self.c = counters
        self.lockstep = lockstep
        self.sel = selectors.DefaultSelector()
        self.boats: list[BoatLink] = []
        self._events: dict = {}
        try:
            for k, port in enumerate(ports):
                sends = out_boats is None or k in out_boats
                b = BoatLink(k, port, [(h, p + out_stride * k) for h, p in outs] if sends else [])
                self.boats.append(b)
                # new connections are accepted at once in both modes (accepting applies no input)
                self._watch(b.listener, selectors.EVENT_READ, ("accept", b, None))
                if b.udp is not None and not lockstep:
                    self._watch(b.udp, selectors.EVENT_READ, ("udp", b, None))
        except OSError:
            self.close()
            raise

    def _watch(self, sock, events: int, data) -> None:
        """Register, modify or unregister sock so that the selector watches exactly ``events``."""
        old = self._events.get(sock, 0)
        try:
            if events and not old:
                self.sel.register(sock, events, data)
            elif events and old != events:
                self.sel.modify(sock, events, data)
            elif not events and old:
                self.sel.unregister(sock)
        except (KeyError, ValueError, OSError):
            return
        if events:
            self._events[sock] = events
        else:
            self._events.pop(sock, None)

    def watch_extra(self, sock, data) -> None:
        """Also wait for input on a socket that is not a boat's (the lockstep control socket)."""
        self._watch(sock, selectors.EVENT_READ, data)

    def unwatch(self, sock) -> None:
        self._watch(sock, 0, None)

    def _read_events(self) -> int:
        return 0 if self.lockstep else selectors.EVENT_READ

    def close(self) -> None:
        for b in self.boats:
            b.close()
        self.sel.close()

    # -- input ----------------------------------------------------------------------------------------
    def _accept(self, b: BoatLink) -> None:
        while True:
            try:
                sock, _ = b.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            client = TcpClient(sock)
            b.clients.append(client)
            self._watch(sock, self._read_events(), ("tcp", b, client))
            self.c["clients"] += 1

    def _drop(self, b: BoatLink, client: TcpClient) -> None:
        if client.closed:
            return
        client.closed = True
        self._watch(client.sock, 0, None)
        client.sock.close()
        b.clients.remove(client)
        self.c["disconnects"] += 1

    def _parse(self, parser, data: bytes, out: list, k: int) -> None:
        self.c["rx_bytes"] += len(data)
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises for a few malformed frames even when robust
            self.c["bad_data"] += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            msgs = []
        out.extend((k, msg) for msg in msgs)

    def _read_tcp(self, b: BoatLink, client: TcpClient, out: list) -> None:
        while not client.closed:
            try:
                data = client.sock.recv(RECV)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._drop(b, client)
                return
            if not data:
                self._drop(b, client)
                return
            self._parse(client.parser, data, out, b.k)

    def _read_udp(self, b: BoatLink, out: list) -> None:
        while True:
            try:
                data, _ = b.udp.recvfrom(RECV)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. an ICMP port unreachable of an earlier send, reported here
                self.c["udp_errors"] += 1
                return
            self._parse(b.udp_parser, data, out, b.k)

    def poll(self, timeout: float | None) -> tuple[list, list]:
        """Wait up to timeout; return (messages of the boat sockets that were ready, data of the ready
        extra sockets)."""
        out: list = []
        extra: list = []
        for key, events in self.sel.select(timeout):
            if key.data[0] == "extra":
                extra.append(key.data[1])
                continue
            kind, b, client = key.data
            if kind == "accept":
                self._accept(b)
            elif kind == "udp":
                self._read_udp(b, out)
            elif kind == "tcp":
                if events & selectors.EVENT_READ:
                    self._read_tcp(b, client, out)
                if events & selectors.EVENT_WRITE and not client.closed:
                    self._flush(b, client)
        return out, extra

    def drain(self) -> list:
        """Everything already received, every socket, in boat order then accept order (deterministic)."""
        out: list = []
        for b in self.boats:
            self._accept(b)
            for client in list(b.clients):
                self._read_tcp(b, client, out)
            if b.udp is not None:
                self._read_udp(b, out)
        return out

    # -- output ---------------------------------------------------------------------------------------
    def _flush(self, b: BoatLink, client: TcpClient) -> None:
        try:
            sent = client.sock.send(client.out)
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError:
            self._drop(b, client)
            return
        del client.out[:sent]
        self._watch(client.sock, self._read_events() | (selectors.EVENT_WRITE if client.out else 0),
                    ("tcp", b, client))

    def send(self, k: int, frames: list[bytes]) -> None:
        if not frames:
            return
        b = self.boats[k]
        if b.clients:
            data = b"".join(frames)
            for client in list(b.clients):
                if len(client.out) + len(data) > MAX_BACKLOG:
                    self.c["tx_overflow"] += len(frames)
                    continue
                had_backlog = bool(client.out)
                client.out += data
                if not had_backlog:
                    self._flush(b, client)
        if b.udp is not None:
            chunk = bytearray()
            datagrams = []
            for f in frames:
                if chunk and len(chunk) + len(f) > UDP_MAX:
                    datagrams.append(bytes(chunk))
                    chunk = bytearray()
                chunk += f
            if chunk:
                datagrams.append(bytes(chunk))
            for addr in b.outs:
                for d in datagrams:
                    try:
                        b.udp.sendto(d, addr)
                    except OSError:  # nobody listening yet (ICMP), buffer full: UDP may lose frames
                        self.c["udp_errors"] += 1

    def n_clients(self) -> int:
        return sum(len(b.clients) for b in self.boats)
