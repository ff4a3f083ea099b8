"""The view's feed as a websocket client sees it, for the tests that join the view to a secured bus."""

from __future__ import annotations

import asyncio
import json
import time

import aiohttp
import pytest

from usvctl.core.state_codec import NeighbourState
from waiting import wait_for


async def feed_until(url: str, boat: int, x: float, hold: bool) -> dict:
    """Snapshots of the view until ``boat`` is fresh at ``x``; then HOLD ALL if asked, and its result."""
    async with aiohttp.ClientSession() as s, s.ws_connect(url.rstrip("/") + "/ws") as ws:
        async for msg in ws:
            doc = json.loads(msg.data)
            if doc.get("type") != "snapshot":
                continue
            seen = {b["id"]: b for b in doc["boats"]}
            if seen[boat]["seen"] == "fresh" and seen[boat]["x"] == x:
                if not hold:
                    return seen[boat]
                await ws.send_str(json.dumps({"type": "hold_all"}))
                async for reply in ws:
                    r = json.loads(reply.data)
                    if r.get("type") == "result":
                        return r
    raise AssertionError("the feed closed")


def show_then_hold(url: str, bus, x: float, y: float, theta: float, path: str) -> None:
    """Boat 3 (``bus``, its session) publishes its state on the fleet's clock 10 times a second until the view at
    ``url`` shows it fresh where it was sent (the heading to the state codec's float32); then the page's HOLD ALL
    must succeed and reach boat 3's subscription (``path``: the way it takes, for the failure message)."""
    async def publish_and_watch(hold: bool):
        task = asyncio.create_task(feed_until(url, 3, x, hold))
        seq = 0
        while not task.done():
            seq += 1
            bus.publish_state(NeighbourState(boat=3, epoch=1, seq=seq, stamp=time.time(), x=x, y=y, theta=theta,
                                             vx=1.0, vy=0.0, omega=0.0, ax=0.0, ay=0.0, alpha=0.0, accel_valid=True))
            await asyncio.sleep(0.1)
        return task.result()

    shown = asyncio.run(publish_and_watch(hold=False))
    assert (shown["x"], shown["y"]) == (x, y)
    assert shown["theta"] == pytest.approx(theta, rel=2 ** -23)
    result = asyncio.run(publish_and_watch(hold=True))
    assert result["ok"], result
    got = wait_for(bus.take_hold_commands, f"the view's HOLD ALL at boat 3 {path}")
    assert got[0]["id"] == result["sent"]["id"]
