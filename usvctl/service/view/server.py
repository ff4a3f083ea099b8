"""The view's web server (aiohttp): the page, its websocket feed, its commands.

Routes: ``/`` the page, ``/static/*`` its files, ``/api/hello`` the fleet's description (with a replay's
frames), ``/ws`` the feed: a live view sends every page a snapshot (``picture.FleetPicture.snapshot``) as soon as
new states arrive, at most FEED_HZ times a second (the newest one to each page: a slow page skips the older),
and takes its commands; ``{"type": "where", "x", "y"}`` asks for the geodetic position of a
point of the local plane (``core.frames``), for the cursor.

Security: the server listens on 127.0.0.1 unless told otherwise, and any other address needs a token
(``--token-file``). With a token, a page that does not present it (``/?token=...``, passed on to the
websocket) is read-only; without one (loopback only) every local page may command. Every command, sent or
refused, is logged with its origin (the peer's address, its websocket number, the User-Agent). A websocket
must come from the server's own page (its Origin header, when sent, must be this server: no other site
open in the operator's browser may drive the fleet), and a loopback server answers only requests whose Host is a
loopback name (a site re-bound to 127.0.0.1 by its DNS would otherwise count as this server's own origin). Bad input never stops the feed: a frame that is not a
JSON command is answered with an error, one larger than MAX_MESSAGE_BYTES closes that socket, a client
that does not read its feed for SEND_TIMEOUT_S (or lets more than MAX_BUFFER_BYTES pile up) is dropped.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import logging
import math
import socket
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import orjson
from aiohttp import WSMsgType, web

from usvctl.core.bus_messages import jsonable
from usvctl.core.frames import geodetic_from_local

log = logging.getLogger("usvctl.view")
STATIC = Path(__file__).resolve().parent / "static"
FEED_HZ = 10.0                # snapshots a second at most (sent as soon as new states arrive) ...
FEED_BURST = 1.5              # ... on average: up to this many at once (a token bucket)
POLL_S = 0.005                # the bus is polled this often
BURST_S = 0.001               # after new samples, drained again this often until a drain finds none ...
BURST_MAX_S = 0.010           # ... or this long
QUIET_S = 0.003               # no sample for this long: a round of states has ended ...
ROUND_FACTOR = 1.5            # ... and is sent at once if the last snapshot is 1 / (1.5 FEED_HZ) old
FORMATION_QUERY_S = 2.0       # the daemons' schedules are asked for this often
MAX_MESSAGE_BYTES = 16 * 1024
SEND_TIMEOUT_S = 2.0
MAX_BUFFER_BYTES = 1 << 20
SOCKET_SEND_BUFFER = 256 * 1024   # per page: the kernel's share of what a slow page has not read yet
COMMANDS_PER_S = 5.0          # per page: more are refused (a stuck key or a script must not flood the bus)
CSP = ("default-src 'self'; connect-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; "
       "object-src 'none'; frame-ancestors 'none'")    # inline styles: the F and T bars' widths


def snapshot_text(snap: dict) -> str:
    """A snapshot as compact JSON text, as ``bus_messages.jsonable`` + ``json.dumps`` write it (non-finite floats
    null, tuples lists, numpy values plain) but by orjson: 15-20 times faster on 100 boats, most of the feed's
    cost at 10 snapshots a second."""
    return orjson.dumps(snap, option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS).decode()


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 as ``[::1]:8080``); ``ValueError`` naming the problem."""
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"--listen {text!r}: expected HOST:PORT, e.g. 127.0.0.1:8080")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--listen {text!r}: port {port!r} is not a number") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"--listen {text!r}: port must be 0..65535")
    return host, p


@dataclass
class Client:
    number: int
    ws: web.WebSocketResponse
    origin: str
    may_command: bool
    pending: str | None = None                    # the newest snapshot not yet sent (older ones are skipped)
    replies: deque = field(default_factory=lambda: deque(maxlen=64))   # answers to its messages, in order
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sent_at: deque = field(default_factory=lambda: deque(maxlen=int(COMMANDS_PER_S)))
    dropped: str | None = None


class ViewServer:
    """One view: ``hello`` (the fleet's description, with the frames of a replay) and, live, a ``feed``
    (``live.LiveFeed``) polled every POLL_S, its snapshots at most ``feed_hz`` a second."""

    def __init__(self, hello: dict, feed=None, token: str | None = None, loopback_only: bool = True,
                 feed_hz: float = FEED_HZ, send_timeout_s: float = SEND_TIMEOUT_S,
                 max_buffer_bytes: int = MAX_BUFFER_BYTES, idle_s: float | None = None):
        self.hello, self.feed, self.token = hello, feed, token
        self.loopback_only = loopback_only
        self.feed_hz, self.send_timeout_s, self.max_buffer_bytes = feed_hz, send_timeout_s, max_buffer_bytes
        self.idle_s = 2.0 / feed_hz if idle_s is None else idle_s    # a snapshot this often with nothing new
        self.clients: dict[int, Client] = {}
        self.command_log: deque = deque(maxlen=1000)
        self.drops: list[tuple[int, str]] = []      # (client number, why) of the clients dropped
        self.hold: dict | None = None              # the last HOLD ALL sent: {"id", "origin", "sent_at"}
        self.snapshots = 0                         # snapshots built (each sent to every page then connected)
        self._numbers = 0
        self._hello_text = json.dumps(jsonable(hello), allow_nan=False, separators=(",", ":"))
        self._tasks: list[asyncio.Task] = []
        self.app = web.Application(client_max_size=MAX_MESSAGE_BYTES)
        self.app.add_routes([web.get("/", self._index), web.get("/api/hello", self._api_hello),
                             web.get("/ws", self._ws),
                             web.get("/favicon.ico", self._no_icon), web.static("/static", STATIC, follow_symlinks=False)])
        self.app.on_response_prepare.append(self._headers)
        self.app.on_startup.append(self._start)
        self.app.on_cleanup.append(self._stop)

    # ---- who may command
    def _may_command(self, request: web.Request) -> bool:
        if self.hello.get("mode") != "live":
            return False
        if self.token is None:
            return self.loopback_only
        given = request.query.get("token", "")
        return hmac.compare_digest(given.encode(), self.token.encode())

    def _host_allowed(self, request: web.Request) -> bool:
        """On loopback, the Host header must name loopback too: a site whose name an attacker re-binds to
        127.0.0.1 (DNS rebinding) would otherwise be this server's own origin in the operator's browser."""
        if not self.loopback_only:
            return True
        host = request.host.rsplit(":", 1)[0] if not request.host.endswith("]") else request.host
        return is_loopback(host.strip("[]"))

    @staticmethod
    def _same_origin(request: web.Request) -> bool:
        origin = request.headers.get("Origin")
        return origin is None or origin in (f"http://{request.host}", f"https://{request.host}")

    # ---- HTTP
    async def _headers(self, request: web.Request, response: web.StreamResponse) -> None:
        response.headers["Content-Security-Policy"] = CSP
        response.headers["X-Content-Type-Options"] = "nosniff"
        response.headers["Referrer-Policy"] = "no-referrer"
        response.headers["Cache-Control"] = "no-store"

    async def _index(self, request: web.Request) -> web.Response:
        if not self._host_allowed(request):
            raise web.HTTPMisdirectedRequest(text="this server answers for 127.0.0.1 / localhost only")
        return web.FileResponse(STATIC / "index.html")

    async def _no_icon(self, request: web.Request) -> web.Response:
        return web.Response(status=204)

    async def _api_hello(self, request: web.Request) -> web.Response:
        if not self._host_allowed(request):
            raise web.HTTPMisdirectedRequest(text="this server answers for 127.0.0.1 / localhost only")
        return web.Response(text=self._hello_text, content_type="application/json")

    # ---- the feed
    async def _start(self, app) -> None:
        if self.feed is not None:
            self._tasks.append(asyncio.create_task(self._broadcast(), name="view-feed"))
            self._tasks.append(asyncio.create_task(self._ask_formation(), name="view-formation"))

    async def _stop(self, app) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):  # noqa: BLE001 - stopping
                pass
        for c in list(self.clients.values()):
            await c.ws.close()

    async def _broadcast(self) -> None:
        """Snapshots as soon as new samples arrive, at most ``feed_hz`` a second on average (a token bucket of
        FEED_BURST), and every page gets the newest one when it can take it (``Client.pending``). Boats that
        publish in rounds at the feed's own rate would lock such a bucket (or any fixed gap) on whatever phase
        behind their rounds it started at, adding up to a period of lag: so the end of a round (no sample for
        QUIET_S) is sent at once too, if the last snapshot is at least ``1 / (ROUND_FACTOR feed_hz)`` old (looked
        for once per snapshot: a steady stream of independent boats has no end to wait for). A round is drained
        until quiet (BURST_MAX_S at most) before its snapshot. With nothing new, one every ``idle_s`` (default
        2 / feed_hz: statuses age, links go stale). The bus is polled every POLL_S (ring channels: never block)."""
        idle, round_gap = self.idle_s, 1.0 / (ROUND_FACTOR * self.feed_hz)
        last = -math.inf
        tokens, refilled = FEED_BURST, time.monotonic()
        fresh = 0                         # samples taken in since the last snapshot
        steady = False                    # since the last snapshot, a round's end was looked for and not found
        while True:
            try:
                fresh += self.feed.poll()
                now = time.monotonic()
                tokens = min(FEED_BURST, tokens + (now - refilled) * self.feed_hz)
                refilled = now
                send = now - last >= idle
                if fresh and (tokens >= 1.0 or (now - last >= round_gap and not steady)):
                    quiet, wait = False, BURST_S if tokens >= 1.0 else QUIET_S
                    until = now + BURST_MAX_S
                    while time.monotonic() < until:
                        await asyncio.sleep(wait)
                        n = self.feed.poll()
                        fresh += n
                        if n == 0:
                            quiet = True
                            break
                    steady = steady or (not quiet and tokens < 1.0)   # a steady stream: no rounds to wait for
                    send = send or tokens >= 1.0 or quiet
                if send:
                    fresh, steady = 0, False
                    tokens = max(0.0, tokens - 1.0)
                    last = time.monotonic()
                    snap = self.feed.snapshot(last)
                    snap["hold"] = self._hold_view(snap)
                    text = snapshot_text(snap)
                    self.snapshots += 1
                    for c in list(self.clients.values()):
                        c.pending = text
                        c.wake.set()
            except Exception:  # noqa: BLE001 - the feed must go on; the error is logged
                log.exception("view: snapshot failed")
                last = time.monotonic()
            await asyncio.sleep(POLL_S)

    async def _ask_formation(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            try:
                answers = await loop.run_in_executor(None, self.feed.query_formation)
                self.feed.picture.on_formation(answers)
            except Exception as exc:  # noqa: BLE001 - asked again later
                log.warning("view: formation query failed: %s", exc)
            await asyncio.sleep(FORMATION_QUERY_S)

    def _hold_view(self, snap: dict) -> dict | None:
        """HOLD ALL's progress: which real boats report this hold's id with their autopilot in HOLD."""
        if self.hold is None:
            return None
        real = [b["id"] for b in snap["boats"] if b["law"] not in ("virtual", "track")]
        acked = []
        for b in snap["boats"]:
            h = (b.get("status") or {}).get("hold") if b["id"] in real else None
            if isinstance(h, dict) and h.get("id") == self.hold["id"] and h.get("autopilot_hold"):
                acked.append(b["id"])
        return {**self.hold, "acked": acked, "waiting": [b for b in real if b not in acked],
                "all": len(acked) == len(real)}

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        if not self._host_allowed(request):
            log.warning("view: refused a request for host %r on a loopback server [%s]", request.host, request.remote)
            raise web.HTTPMisdirectedRequest(text="this server answers for 127.0.0.1 / localhost only")
        if not self._same_origin(request):
            log.warning("view: websocket refused: Origin %s is not this server (%s) [%s]",
                        request.headers.get("Origin"), request.host, request.remote)
            raise web.HTTPForbidden(text="websocket from another origin")
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE_BYTES, heartbeat=None, compress=False)
        await ws.prepare(request)
        sock = request.transport.get_extra_info("socket") if request.transport is not None else None
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_SEND_BUFFER)
        self._numbers += 1
        origin = f"{request.remote} ws#{self._numbers} ({request.headers.get('User-Agent', '?')[:80]})"
        client = Client(self._numbers, ws, origin, self._may_command(request))
        self.clients[client.number] = client
        self._reply(client, {"type": "welcome", "may_command": client.may_command,
                             "token_required": self.token is not None})
        sender = asyncio.create_task(self._send_loop(client, request))
        try:
            async for msg in ws:
                if msg.type == WSMsgType.TEXT:
                    self._reply(client, await self._handle(client, msg.data))
                elif msg.type == WSMsgType.BINARY:
                    self._reply(client, {"type": "error", "error": "binary frames are not accepted: send JSON text"})
                elif msg.type == WSMsgType.ERROR:
                    log.warning("view: %s: websocket error %s", origin, ws.exception())
                    break
                if client.dropped:
                    break
            if ws.close_code not in (None, 1000, 1001):
                log.warning("view: %s closed with code %s (%s)", origin, ws.close_code, ws.exception())
        except ConnectionError:
            pass
        finally:
            self.clients.pop(client.number, None)
            sender.cancel()
            try:
                await sender
            except (asyncio.CancelledError, Exception):  # noqa: BLE001
                pass
        return ws

    def _reply(self, client: Client, doc: dict | None) -> None:
        if doc is not None:
            client.replies.append(json.dumps(jsonable(doc), allow_nan=False))
            client.wake.set()

    async def _send_loop(self, client: Client, request: web.Request) -> None:
        """The only writer of a client's socket: its replies in order, then the newest snapshot."""
        ws = client.ws
        client.wake.set()
        while not ws.closed:
            await client.wake.wait()
            client.wake.clear()
            out = list(client.replies)
            client.replies.clear()
            if client.pending is not None:
                out.append(client.pending)
                client.pending = None
            for text in out:
                transport = request.transport
                if transport is not None and transport.get_write_buffer_size() > self.max_buffer_bytes:
                    self._drop(client, request, f"more than {self.max_buffer_bytes} bytes not read")
                    return
                try:
                    await asyncio.wait_for(ws.send_str(text), self.send_timeout_s)
                except asyncio.TimeoutError:
                    self._drop(client, request, f"feed not read for {self.send_timeout_s:g} s")
                    return
                except (ConnectionError, RuntimeError):
                    return

    def _drop(self, client: Client, request: web.Request, why: str) -> None:
        if client.dropped is not None:
            return
        client.dropped = why
        self.drops.append((client.number, why))
        log.warning("view: dropped %s: %s", client.origin, why)
        self.clients.pop(client.number, None)
        if request.transport is not None:
            request.transport.abort()

    # ---- commands
    async def _handle(self, client: Client, text: str) -> dict | None:
        try:
            cmd = json.loads(text)
        except ValueError:
            return {"type": "error", "error": "not JSON"}
        if not isinstance(cmd, dict) or not isinstance(cmd.get("type"), str):
            return {"type": "error", "error": "a message is a JSON object with a \"type\""}
        kind = cmd["type"]
        if kind == "ping":
            return {"type": "pong"}
        if kind == "where":
            x, y = cmd.get("x"), cmd.get("y")
            if not all(isinstance(v, (int, float)) and math.isfinite(v) and abs(v) < 1e7 for v in (x, y)):
                return {"type": "error", "error": "where: x and y must be finite numbers of metres"}
            lat, lon, _ = geodetic_from_local(float(x), float(y), 0.0, tuple(self.hello["origin"]))
            return {"type": "where", "x": x, "y": y, "lat": lat, "lon": lon}
        if kind not in ("set_shape", "hold_all"):
            return {"type": "error", "error": f"unknown message type {kind[:40]!r}"}
        now = time.monotonic()
        if not client.may_command:
            why = ("a replay is read-only" if self.hello.get("mode") != "live"
                   else "no valid token: this page is read-only")
            return self._logged(client, cmd, False, why)
        if len(client.sent_at) == client.sent_at.maxlen and now - client.sent_at[0] < 1.0:
            return self._logged(client, cmd, False, f"more than {COMMANDS_PER_S:g} commands a second")
        client.sent_at.append(now)
        loop = asyncio.get_running_loop()
        try:
            if kind == "hold_all":
                hold_id = (self.hold["id"] + 1) if self.hold else int(time.time()) % (2 ** 31 - 1000)
                doc = await loop.run_in_executor(None, self.feed.hold_all, hold_id, client.origin[:200])
                self.hold = {"id": doc["id"], "origin": client.origin, "sent_wall": time.time()}
            else:
                over = cmd.get("over", "auto")
                profile = cmd.get("profile", "slots")
                assign = cmd.get("assign", "keep")
                if assign not in ("keep", "auto"):
                    raise ValueError(f"assign: keep or auto, not {str(assign)[:20]!r}")
                at = cmd.get("at")
                if at is not None and not (isinstance(at, (int, float)) and math.isfinite(at)):
                    raise ValueError("at: a number of seconds after the fleet's start, or null")
                doc = await loop.run_in_executor(None, self.feed.set_shape, cmd.get("shape"), at, over, profile,
                                                 assign)
        except (ValueError, TypeError) as exc:
            return self._logged(client, cmd, False, str(exc))
        return self._logged(client, cmd, True, "sent", doc)

    def _logged(self, client: Client, cmd: dict, ok: bool, result: str, sent: dict | None = None) -> dict:
        entry = {"wall": time.time(), "origin": client.origin, "command": {k: cmd.get(k) for k in
                 ("type", "shape", "over", "profile", "assign", "at")}, "ok": ok, "result": result}
        self.command_log.append(entry)
        (log.warning if ok else log.error)("view: command %s from %s: %s%s", cmd.get("type"), client.origin,
                                           "sent" if ok else "REFUSED: " + result,
                                           f" {json.dumps(sent)}" if sent else "")
        return {"type": "result", "command": cmd.get("type"), "ok": ok, "result": result, "sent": sent}


async def serve(server: ViewServer, host: str, port: int, ready=None) -> None:
    """Run ``server`` on host:port until cancelled; ``ready(url)`` once it listens."""
    runner = web.AppRunner(server.app, access_log=None, handle_signals=False)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    try:
        sock = site._server.sockets[0].getsockname()     # the port, when 0 was asked for
        url = f"http://{'[' + host + ']' if ':' in host else host}:{sock[1]}/"
        if ready is not None:
            ready(url)
        await asyncio.Event().wait()
    finally:
        await runner.cleanup()
