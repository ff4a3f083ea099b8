"""The view's feed as a websocket client sees it, for the tests that join the view to a secured bus."""

from __future__ import annotations

import json

import aiohttp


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
