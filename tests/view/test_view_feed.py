"""The live feed's timing, through a real Zenoh bus and the server on a real socket: a snapshot goes out as
soon as a state arrives (not at the next tick of a clock: with no idle snapshots, the snapshot after each
state carries it, though the test waits between states longer than the old 10 Hz tick), and states arriving
faster than ``feed_hz`` are coalesced (at most ROUND_FACTOR feed_hz snapshots a second, the newest state in the
last)."""

from __future__ import annotations

import asyncio
import json
import time
from dataclasses import replace

import aiohttp
import pytest
from aiohttp import WSMsgType

from usvctl.adapters.zenoh_bus import Bus
from usvctl.config import deploy, load_scenario
from usvctl.core.state_codec import NeighbourState
from usvctl.service.view.server import FEED_BURST, ROUND_FACTOR
from test_view_server import _next, _serve, _server, fleet_file  # noqa: F401 - the fixture

from waiting import remaining


def _state(k: int, stamp: float) -> NeighbourState:
    return NeighbourState(boat=2, epoch=0, seq=k, stamp=stamp, x=10.0 + k, y=-5.0, theta=0.3, vx=1.0, vy=0.0,
                          omega=0.0, ax=0.0, ay=0.0, alpha=0.0, accel_valid=True)


async def _snapshot_with(ws, stamp: float) -> dict:
    while True:
        doc = await _next(ws, "snapshot", limit=10_000)
        if doc["time"] == stamp:
            return doc


def test_a_state_is_sent_as_soon_as_it_arrives(fleet_file):  # noqa: F811
    sc = load_scenario(fleet_file)
    boat = Bus(deploy.bus_config(sc, 2), 2, [1])
    server, feed = _server(fleet_file, feed_hz=50.0, idle_s=3600.0)
    base = time.time()

    async def run(ts):
        async with aiohttp.ClientSession() as http:
            ws = await http.ws_connect(ts.make_url("/ws"))
            await _next(ws, "welcome")
            boat.publish_state(_state(0, base))
            await asyncio.wait_for(_snapshot_with(ws, base), remaining())   # the bus is up both ways
            for k in range(1, 6):
                await asyncio.sleep(0.3)          # three ticks of a 10 Hz feed: none here (idle_s)
                boat.publish_state(_state(k, base + k))
                doc = await asyncio.wait_for(_next(ws, "snapshot"), remaining())
                assert doc["time"] == base + k, (k, doc["time"] - base)
                assert [b["x"] for b in doc["boats"] if b["id"] == 2] == [10.0 + k]
            await ws.close()

    try:
        _serve(server, feed, run)
    finally:
        boat.close()


def test_states_faster_than_the_feed_are_coalesced(fleet_file):  # noqa: F811
    sc = load_scenario(fleet_file)
    boat = Bus(deploy.bus_config(sc, 2), 2, [1])
    hz = 4.0
    server, feed = _server(fleet_file, feed_hz=hz, idle_s=3600.0)
    base = time.time()

    async def run(ts):
        async with aiohttp.ClientSession() as http:
            ws = await http.ws_connect(ts.make_url("/ws"))
            await _next(ws, "welcome")
            boat.publish_state(_state(0, base))
            await asyncio.wait_for(_snapshot_with(ws, base), remaining())
            got: list[float] = []

            async def read():
                async for msg in ws:
                    if msg.type == WSMsgType.TEXT and json.loads(msg.data).get("type") == "snapshot":
                        got.append(json.loads(msg.data)["time"])
            reader = asyncio.create_task(read())
            n = 60
            t0 = time.monotonic()
            for k in range(1, n + 1):             # 100 states a second for 0.6 s
                boat.publish_state(_state(k, base + k))
                await asyncio.sleep(0.01)
            last = base + n
            while not got or got[-1] != last:
                await asyncio.wait_for(asyncio.sleep(0.01), remaining())
            elapsed = time.monotonic() - t0
            reader.cancel()
            # at most ROUND_FACTOR feed_hz a second (ends of rounds: here every state is one), + the
            # bucket's FEED_BURST, the newest state in the last
            assert 1 <= len(got) <= elapsed * hz * ROUND_FACTOR + FEED_BURST, (len(got), elapsed)
            assert len(got) < n
            await ws.close()

    try:
        _serve(server, feed, run)
    finally:
        boat.close()


def test_snapshot_text_writes_what_jsonable_and_json_dumps_write():
    """orjson writes the feed's snapshots: the same JSON document as ``jsonable`` + ``json.dumps`` for what a
    snapshot can hold (NaN and infinities as null, tuples, numpy scalars and arrays, int keys, nested status
    documents), and strict JSON (no NaN token) that a browser's JSON.parse accepts."""
    import math

    import numpy as np

    from usvctl.core.bus_messages import jsonable
    from usvctl.service.view.server import snapshot_text

    snap = {"type": "snapshot", "time": math.nan, "t": -math.inf, "epoch": 3,
            "boats": [{"id": 2, "x": 1.25, "ghost": (1.0, np.float64(2.5), math.nan), "age": None,
                       "status": {"errors": [0.01, math.inf], "neighbours": {3: {"age": np.float32(0.5)}}}}],
            "links": [{"from": 2, "to": 1, "status": "fresh"}], "arr": np.array([1.0, np.nan])}
    text = snapshot_text(snap)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == json.loads(json.dumps(jsonable(snap), allow_nan=False))
    assert json.loads(text)["boats"][0]["ghost"] == [1.0, 2.5, None]


class _Channel:
    """A ring channel's ``try_recv`` over a list the test fills (the samples of one poll)."""

    def __init__(self):
        self.samples: list = []

    def try_recv(self):
        return self.samples.pop(0) if self.samples else None


class _Sample:
    def __init__(self, key: str, payload: bytes = b"", kind=None):
        self.key_expr, self.kind = key, kind
        self.payload = type("Payload", (), {"to_bytes": lambda _self: payload})()


class _NoStatuses:
    def statuses(self) -> list:
        return []


def test_states_are_taken_in_before_the_token_event_that_follows_them(fleet_file):  # noqa: F811
    """States are decoded at the snapshot, tokens at once; a token's event must still come after the states
    drained before it. A daemon restarted between two polls (its clock too) is taken afresh: its old state first,
    then the token going and coming, then the new life's state with an earlier stamp. Taken in the wrong order,
    the old state would be the fresh start and the new life's states dropped as older (LiveFeed's ordering,
    with the ring channels replaced by lists: the order of the samples is the test's)."""
    import zenoh

    from usvctl.core.bus_messages import alive_key, state_key
    from usvctl.core.state_codec import encode, fleet_tag
    from usvctl.service.view.live import LiveFeed
    from usvctl.service.view.picture import FleetPicture

    sc = load_scenario(fleet_file)
    fleet = deploy.bus_config(sc, None).fleet
    feed = LiveFeed.__new__(LiveFeed)
    feed.sc, feed.picture = sc, FleetPicture(sc, 0.0)
    feed._pending, feed._boat_of = [], {}
    feed._states, feed._alive, feed.link = _Channel(), _Channel(), _NoStatuses()
    tag = fleet_tag(fleet)
    old, new = _state(500, 1000.0), replace(_state(0, 10.0), x=-42.0)
    feed._alive.samples = [_Sample(alive_key(fleet, 2), kind=zenoh.SampleKind.PUT)]
    feed._states.samples = [_Sample(state_key(fleet, 2), encode(old, tag))]
    assert feed.poll() == 2
    feed._alive.samples = [_Sample(alive_key(fleet, 2), kind=zenoh.SampleKind.DELETE),
                           _Sample(alive_key(fleet, 2), kind=zenoh.SampleKind.PUT)]
    feed._states.samples = [_Sample(state_key(fleet, 2), encode(new, tag))]
    assert feed.poll() == 3
    snap = feed.snapshot(time.monotonic())
    (b2,) = [b for b in snap["boats"] if b["id"] == 2]
    assert (b2["x"], b2["stamp"]) == (-42.0, 10.0), b2
    assert feed.picture.table.counters["dropped_old"] == 0
    # a key that names no boat is dropped, and only a bounded number of keys is remembered
    feed._states.samples = [_Sample(f"usv/{fleet}/x{k}/state", encode(new, tag)) for k in range(600)]
    assert feed.poll() == 600
    feed.snapshot(time.monotonic())
    assert len(feed._boat_of) <= 512 and feed.picture.table.counters["received"] == 2


def _picture_of(path):
    from usvctl.core.state_codec import fleet_tag
    from usvctl.service.view.picture import FleetPicture
    sc = load_scenario(path)
    return FleetPicture(sc, 0.0), fleet_tag(deploy.bus_config(sc, None).fleet)


@pytest.mark.parametrize("neighbours, shown", [([1, 2], {}), ("1", {}), (7, {}), ({"1": "lost", "2": [1]}, {}),
                                               ({"1": None}, {}),
                                               ({"1": {"status": [1]}, "2": {"status": {"x": 1}}},
                                                {"1": {"status": None}, "2": {"status": None}})])
def test_a_status_with_malformed_neighbour_reports_never_stops_the_snapshots(fleet_file, neighbours,  # noqa: F811
                                                                              shown):
    """A status is only checked to be an object on the bus; its ``neighbours`` may be anything a buggy or old
    daemon sends. Its reports that are not objects are left out (the page gets ``{}`` or the good ones), no
    alert is made of them, and the snapshot is built (it raised before, on every snapshot, until that boat sent
    a good status); ``errors`` and ``hold`` of another type go to the page as absent (it iterates the one and
    reads the other's fields); a good status afterwards is shown again."""
    from usvctl.core.state_codec import encode

    pic, tag = _picture_of(fleet_file)
    for b in (1, 2, 3):
        pic.on_alive(b, True)
        pic.on_payload(b, encode(replace(_state(1, 100.0), boat=b, x=5.0 * b), tag))
    pic.on_status(3, {"mode": "running", "failsafe": "none", "neighbours": neighbours, "errors": "x", "hold": 5},
                  10.0)
    snap = pic.snapshot(10.5)
    (b3,) = [b for b in snap["boats"] if b["id"] == 3]
    assert b3["status"]["mode"] == "running" and b3["status"]["neighbours"] == shown, b3["status"]
    assert b3["status"]["errors"] is None and b3["status"]["hold"] is None   # the page iterates and reads them
    assert {(lk["from"], lk["to"]): lk["status"] for lk in snap["links"] if lk["from"] == 3} == {(3, 1): "fresh",
                                                                                             (3, 2): "fresh"}
    assert not [a for a in snap["alerts"] if a["boat"] == 3], snap["alerts"]
    pic.on_status(3, {"mode": "running", "neighbours": {"1": {"status": "lost", "age": 4.0}}, "errors": [0.1, 0.2],
                      "hold": {"id": 7}}, 11.0)
    snap = pic.snapshot(11.5)
    (b3,) = [b for b in snap["boats"] if b["id"] == 3]
    assert (b3["status"]["errors"], b3["status"]["hold"]) == ([0.1, 0.2], {"id": 7})
    links = {(lk["from"], lk["to"]): (lk["status"], lk["age"]) for lk in snap["links"] if lk["from"] == 3}
    assert links == {(3, 1): ("lost", 4.0), (3, 2): ("fresh", None)}, links
    assert [a["text"] for a in snap["alerts"] if a["boat"] == 3] == ["boat 3: neighbour 1 lost"]
