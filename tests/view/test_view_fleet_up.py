"""``usvctl fleet up --view``: the live view served during a whole fleet run of real processes (usv-sitl, the
leader, two daemons, ``usvctl view``), its address printed, its websocket feed carrying every boat heard on
the bus with its status, and the view stopped with the fleet (fleet.json). A view that cannot start (here:
beyond loopback without a token) is refused before anything starts, with exit status 2.
"""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import urllib.request
from pathlib import Path

import aiohttp

from waiting import remaining

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


async def _snapshot_with_statuses(url: str, ids: set[int]) -> dict:
    """The first snapshot of the feed in which every boat of ``ids`` is seen with a daemon's status."""
    async with aiohttp.ClientSession() as s, s.ws_connect(url.rstrip("/") + "/ws") as ws:
        async for msg in ws:
            doc = json.loads(msg.data)
            if doc.get("type") != "snapshot":
                continue
            seen = {b["id"] for b in doc["boats"] if b["seen"] == "fresh" and b["status"]}
            if ids <= seen:
                return doc
    raise AssertionError("the feed closed before every boat was seen")


def test_fleet_up_serves_the_live_view_during_the_run(tmp_path):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "usvctl", "fleet", "up", str(HERE / "fleet-3.yaml"), "--out", str(out),
                          "--duration", "30", "--speedup", "2", "--no-figures", "--view"],
                         cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        url = None
        for line in p.stdout:
            if line.startswith("usvctl fleet up: live view at "):
                url = line.split(" at ", 1)[1].split()[0]
                break
        assert url is not None and url.startswith("http://127.0.0.1:"), url
        hello = json.loads(urllib.request.urlopen(url.rstrip("/") + "/api/hello", timeout=10).read())
        assert hello["mode"] == "live" and hello["fleet"] == "view3"
        doc = asyncio.run(asyncio.wait_for(_snapshot_with_statuses(url, {2, 3}), timeout=remaining()))
        for b in doc["boats"]:
            if b["id"] in (2, 3):
                assert b["status"]["law"] == ("lpsi" if b["id"] == 2 else "ll")
                assert all(isinstance(b[k], float) for k in ("x", "y", "theta"))
        rest, err = p.communicate(timeout=remaining())
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, rest + err[-3000:]
    view = json.loads((out / "fleet.json").read_text())["processes"]["view"]
    assert view["role"] == "view" and view["stopped_by_fleet_up"] and view["died_at"] is None


def test_a_view_beyond_loopback_without_a_token_is_refused_before_anything_starts(tmp_path):
    p = subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", str(HERE / "fleet-3.yaml"), "--out",
                        str(tmp_path / "run"), "--view", "0.0.0.0:8080"], cwd=ROOT, capture_output=True, text=True,
                       timeout=remaining())
    assert p.returncode == 2 and "--token-file" in p.stderr, p.stderr
    assert not (tmp_path / "run").exists()
