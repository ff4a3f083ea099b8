"""The view's server on a real socket (127.0.0.1) with a real ground link on a Zenoh bus of loopback peers:
bad websocket input, a client that never reads, the token, the Origin check, HOLD ALL reaching a boat's Bus,
the command log. aiohttp's client drives it; no browser."""

from __future__ import annotations

import asyncio
import json
import os
import socket
from pathlib import Path

import aiohttp
import pytest
from aiohttp import WSMsgType
from aiohttp.test_utils import TestServer

from usvctl.adapters.zenoh_bus import Bus
from usvctl.config import deploy, load_scenario
from usvctl.service.view.live import LiveFeed
from usvctl.service.view.picture import FleetPicture, fleet_info
from usvctl.service.view.server import MAX_MESSAGE_BYTES, ViewServer
from loopback_fleet import loopback_fleet
from waiting import remaining, wait_for

FLEET = Path(__file__).resolve().parent / "fleet-3.yaml"
TOKEN = "a-token-of-enough-characters-0123"


@pytest.fixture
def fleet_file(tmp_path) -> Path:
    """fleet-3 laid on free loopback ports."""
    return loopback_fleet(FLEET, tmp_path)


def _server(path: Path, **kw) -> tuple[ViewServer, LiveFeed]:
    sc = load_scenario(path)
    hello = fleet_info(sc, "live")
    feed = LiveFeed(sc, FleetPicture(sc, hello["start"]))
    return ViewServer(hello, feed, **kw), feed


async def _serving(server: ViewServer):
    ts = TestServer(server.app, host="127.0.0.1")
    await ts.start_server()
    return ts


def _serve(server: ViewServer, feed: LiveFeed, body):
    """``await body(ts)`` with ``server`` served on a free loopback port as ``ts``; the server is stopped and
    ``feed`` closed whatever happens. Returns what ``body`` returns."""
    async def run():
        ts = await _serving(server)
        try:
            return await body(ts)
        finally:
            await ts.close()
    try:
        return asyncio.run(run())
    finally:
        feed.close()


async def _next(ws, kind: str, limit: int = 200) -> dict:
    """The next message of type ``kind`` (others skipped)."""
    for _ in range(limit):
        msg = await ws.receive()
        if msg.type != WSMsgType.TEXT:
            raise AssertionError(f"websocket ended while waiting for {kind}: {msg}")
        doc = json.loads(msg.data)
        if doc.get("type") == kind:
            return doc
    raise AssertionError(f"no {kind} in {limit} messages")


def test_bad_frames_are_answered_and_a_huge_one_closes_only_its_socket(fleet_file):
    server, feed = _server(fleet_file)

    async def run(ts):
        async with aiohttp.ClientSession() as http:
            good = await http.ws_connect(ts.make_url("/ws"))
            bad = await http.ws_connect(ts.make_url("/ws"))
            assert (await _next(good, "welcome"))["may_command"] is True      # loopback, no token
            await _next(good, "snapshot")
            errors = []
            for frame in ("not json", "[1, 2]", '{"no": "type"}', '{"type": "launch_missiles"}',
                          '{"type": "where", "x": "e", "y": 1}', '{"type": "set_shape", "shape": "nonagon"}'):
                await bad.send_str(frame)
                errors.append(await _next(bad, "error") if "set_shape" not in frame else await _next(bad, "result"))
            await bad.send_bytes(b"\x00\xff" * 10)
            errors.append(await _next(bad, "error"))
            assert [e.get("error", e.get("result"))[:12] for e in errors] == [
                "not JSON", "a message is", "a message is", "unknown mess", "where: x and", "no shape 'no",
                "binary frame"], errors
            await bad.send_str('{"type": "where", "x": 10, "y": 20}')
            where = await _next(bad, "where")
            assert abs(where["lat"] - -35.363262) < 1e-3 and where["lat"] > -35.363262   # 20 m North
            await bad.send_str("x" * (MAX_MESSAGE_BYTES + 1))
            closed = await bad.receive()
            while closed.type == WSMsgType.TEXT:
                closed = await bad.receive()
            assert closed.type in (WSMsgType.CLOSE, WSMsgType.CLOSED, WSMsgType.ERROR), closed
            assert bad.close_code == aiohttp.WSCloseCode.MESSAGE_TOO_BIG, bad.close_code
            # the other page keeps its feed
            s1 = await _next(good, "snapshot")
            s2 = await _next(good, "snapshot")
            assert s1["type"] == s2["type"] == "snapshot" and len(s2["boats"]) == 3
            await good.close()

    _serve(server, feed, run)


def test_a_client_that_never_reads_is_dropped_and_the_others_keep_their_feed(fleet_file):
    server, feed = _server(fleet_file, feed_hz=200.0, send_timeout_s=0.5, max_buffer_bytes=64 * 1024)

    async def run(ts):
        # a raw websocket handshake with a tiny receive window, then never a read
        raw = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        raw.connect(("127.0.0.1", ts.port))
        raw.sendall(b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                    b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")
        async with aiohttp.ClientSession() as http:
            good = await http.ws_connect(ts.make_url("/ws"))
            await _next(good, "welcome")
            got = 0
            while not server.drops:
                await _next(good, "snapshot")
                got += 1
            assert len(server.drops) == 1 and ("not read" in server.drops[0][1]), server.drops
            for _ in range(20):            # the reading page's feed goes on
                await _next(good, "snapshot")
            assert len(server.clients) == 1
            await good.close()
        raw.close()

    _serve(server, feed, run)


def test_with_a_token_commands_without_it_are_refused_and_logged_and_hold_all_reaches_the_boats(fleet_file, caplog):
    sc = load_scenario(fleet_file)
    boat = Bus(deploy.bus_config(sc, 2), 2, [1])     # boat 2's bus, as its daemon opens it
    server, feed = _server(fleet_file, token=TOKEN, loopback_only=False)

    async def run():
        ts = await _serving(server)
        try:
            async with aiohttp.ClientSession() as http:
                anon = await http.ws_connect(ts.make_url("/ws"))
                assert (await _next(anon, "welcome")) == {"type": "welcome", "may_command": False,
                                                          "token_required": True}
                await anon.send_str(json.dumps({"type": "hold_all"}))
                refused = await _next(anon, "result")
                assert refused["ok"] is False and "token" in refused["result"], refused
                wrong = await http.ws_connect(ts.make_url("/ws").with_query(token=TOKEN[:-1] + "X"))
                assert (await _next(wrong, "welcome"))["may_command"] is False
                await wrong.send_str(json.dumps({"type": "set_shape", "shape": "triangle", "at": 100}))
                assert (await _next(wrong, "result"))["ok"] is False
                # nothing reached the boat
                assert boat.take_hold_commands() == [] and boat.take_formation_commands() == []
                op = await http.ws_connect(ts.make_url("/ws").with_query(token=TOKEN))
                assert (await _next(op, "welcome"))["may_command"] is True
                await op.send_str(json.dumps({"type": "set_shape", "shape": "triangle", "at": 100, "over": 12}))
                sent = await _next(op, "result")
                assert sent["ok"], sent
                await op.send_str(json.dumps({"type": "hold_all"}))
                held = await _next(op, "result")
                assert held["ok"] and isinstance(held["sent"]["id"], int), held
                for ws in (anon, wrong, op):
                    await ws.close()
                return sent["sent"], held["sent"]
        finally:
            await ts.close()
    try:
        with caplog.at_level("INFO", logger="usvctl.view"):
            shape, hold = asyncio.run(run())
        holds = wait_for(lambda: boat.take_hold_commands(), "the HOLD ALL on boat 2's bus", 0.05)
        assert holds == [hold] and hold["origin"].startswith("127.0.0.1 ws#3"), holds
        cmds = wait_for(lambda: boat.take_formation_commands(), "the shape change on boat 2's bus", 0.05)
        assert cmds[0]["shape"] == "triangle" and cmds[0]["at"] == pytest.approx(server.hello["start"] + 100)
        log = list(server.command_log)
        assert [(e["command"]["type"], e["ok"]) for e in log] == [("hold_all", False), ("set_shape", False),
                                                                  ("set_shape", True), ("hold_all", True)]
        assert all(e["origin"].startswith("127.0.0.1 ws#") for e in log)
        text = caplog.text
        assert "REFUSED: no valid token" in text and "command hold_all from 127.0.0.1 ws#3" in text, text
        assert TOKEN not in text
    finally:
        feed.close()
        boat.close()


def test_set_shape_with_assign_auto_is_worked_out_then_sent(fleet_file):
    """The page's assign select: a bad value is refused naming it; auto is worked out on the schedule the view
    knows (as every daemon will) and the command reaches the boat with assign auto."""
    sc = load_scenario(fleet_file)
    boat = Bus(deploy.bus_config(sc, 2), 2, [1])
    server, feed = _server(fleet_file, token=TOKEN, loopback_only=False)

    async def run():
        ts = await _serving(server)
        try:
            async with aiohttp.ClientSession() as http:
                op = await http.ws_connect(ts.make_url("/ws").with_query(token=TOKEN))
                await _next(op, "welcome")
                results = []
                for assign in ("sideways", "auto"):
                    await op.send_str(json.dumps({"type": "set_shape", "shape": "triangle", "at": 100,
                                                  "assign": assign}))
                    results.append(await _next(op, "result"))
                await op.close()
                return results
        finally:
            await ts.close()
    try:
        bad, sent = asyncio.run(run())
        assert not bad["ok"] and "assign" in bad["result"], bad
        assert sent["ok"] and sent["sent"]["assign"] == "auto", sent
        cmds = wait_for(lambda: boat.take_formation_commands(), "the shape change on boat 2's bus", 0.05)
        assert cmds[0]["shape"] == "triangle" and cmds[0]["assign"] == "auto", cmds
    finally:
        feed.close()
        boat.close()


def test_a_websocket_from_another_site_is_refused(fleet_file):
    server, feed = _server(fleet_file)

    async def run(ts):
        async with aiohttp.ClientSession() as http:
            with pytest.raises(aiohttp.WSServerHandshakeError) as err:
                await http.ws_connect(ts.make_url("/ws"), headers={"Origin": "http://evil.example"})
            assert err.value.status == 403
            rebound = f"evil.example:{ts.port}"     # a name re-bound to 127.0.0.1, its page's own origin
            with pytest.raises(aiohttp.WSServerHandshakeError) as err:
                await http.ws_connect(ts.make_url("/ws"), headers={"Host": rebound, "Origin": f"http://{rebound}"})
            assert err.value.status == 421
            assert (await http.get(ts.make_url("/"), headers={"Host": rebound})).status == 421
            ok = await http.ws_connect(ts.make_url("/ws"), headers={"Origin": f"http://127.0.0.1:{ts.port}"})
            assert (await _next(ok, "welcome"))["may_command"] is True
            await ok.close()
            page = await http.get(ts.make_url("/"))
            assert page.status == 200 and "default-src 'self'" in page.headers["Content-Security-Policy"]

    _serve(server, feed, run)


def test_hold_all_documents_on_the_bus_are_checked_and_counted(fleet_file):
    """A boat's Bus hands out valid HOLD ALL documents only; anything else on the key is dropped and counted."""
    sc = load_scenario(fleet_file)
    boat = Bus(deploy.bus_config(sc, 2), 2, [1])
    feed = LiveFeed(sc, FleetPicture(sc, 0.0))
    try:
        key = f"usv/{feed.link.fleet}/hold"
        wait_for(lambda: any(True for _ in feed.link.session.liveliness().get(f"usv/{feed.link.fleet}/2/alive",
                                                                              timeout=1.0)),
                 "boat 2's token seen from the ground", 0.1)
        for bad in (b"not json", b"[]", b'{"id": -1}', b'{"id": true}', b'{"id": 3, "origin": 7}'):
            feed.link.session.put(key, bad)
        sent = feed.hold_all(41, "test")
        got = wait_for(lambda: boat.take_hold_commands(), "the valid HOLD ALL", 0.05)
        assert got == [sent] == [{"id": 41, "origin": "test"}]
        wait_for(lambda: boat.counters["hold_dropped"] == 5 or None, "five malformed holds counted", 0.05)
        assert boat.counters["hold_received"] == 1 and boat.last_drop.startswith("hold:"), boat.last_drop
        with pytest.raises(ValueError):
            feed.hold_all(-2, "test")
    finally:
        feed.close()
        boat.close()


def _thread_names(pid: int) -> list[str]:
    return sorted((Path(f"/proc/{pid}/task") / t / "comm").read_text().strip() for t in os.listdir(f"/proc/{pid}/task"))


@pytest.mark.parametrize("given", [None, "(rx: (worker_threads: 2))"])
def test_the_view_reads_its_links_on_zenohs_network_thread_unless_told_otherwise(fleet_file, view_process,
                                                                                  monkeypatch, given):
    """``usvctl view`` hears the whole fleet: its Zenoh links are read on the network runtime's thread (net-0),
    not on receive threads besides it (zenoh_bus.GROUND_RUNTIME); a ZENOH_RUNTIME the user sets is kept. Looked
    at once the view hears boat 2 (a Bus in this process): Zenoh starts its receive threads with the first link."""
    import time

    from usvctl.adapters.zenoh_bus import Bus
    from usvctl.core.state_codec import NeighbourState

    if given is None:
        monkeypatch.delenv("ZENOH_RUNTIME", raising=False)
    else:
        monkeypatch.setenv("ZENOH_RUNTIME", given)
    sc = load_scenario(fleet_file)
    view = view_process("--fleet", str(fleet_file))
    with Bus(deploy.bus_config(sc, 2), 2, [1]) as boat:
        async def heard() -> None:
            async with aiohttp.ClientSession() as http:
                ws = await http.ws_connect(view.url.rstrip("/") + "/ws")
                while True:
                    boat.publish_state(NeighbourState(2, 0, 0, time.time(), 1.0, 2.0, 0.0, 0.5, 0.0, 0.0))
                    doc = await _next(ws, "snapshot", limit=10_000)
                    if any(b["id"] == 2 and b["seen"] == "fresh" for b in doc["boats"]):
                        return
        asyncio.run(asyncio.wait_for(heard(), remaining()))
        names = _thread_names(view.proc.pid)
    assert "net-0" in names, names
    rx = [n for n in names if n.startswith("rx-")]
    assert rx == ([] if given is None else ["rx-0", "rx-1"]), names
