"""Live view figures: prints them, asserts nothing. Run: python benchmarks/bench_view.py [--boats 100] [--seconds 20]

A fleet of N boats (a planned grid, `usvctl formation plan`'s planner) publishes its states at 10 Hz on a real
Zenoh bus on 127.0.0.1: one publisher process, each boat at its own phase of the 100 ms period (independent
boats), or all together with --burst; with --statuses each boat also sends a daemon-like JSON status once a
second. `usvctl view --fleet` runs as a process (the ground member of that bus), and the page runs in Debian's
headless Chromium (/usr/bin/chromium, driven by Playwright, the flags of tests/view/conftest.py). Figures:

- page load [ms]: navigation start -> load event, and -> the first snapshot drawn, over --loads fresh pages
  (each in a new browser context: nothing cached), median and max;
- external requests: every request of those pages not to the view's own origin (http or ws): must be none;
- frames per second of the page: a requestAnimationFrame counter injected in the page over the window, and the
  page's own draws (usvView.frames: it draws when a snapshot or the user changes something) and snapshots;
- the server's CPU: (utime + stime) of the view's process from /proc over the window, as a share of one core;
- the feed's lag bus -> page: ``usvView.lags`` (the wall clock at a snapshot's arrival less the newest state's
  stamp, the publisher stamping with time.time(); same machine, same clock): p50, p99, max over the window;
  and the same lag at a plain websocket client (aiohttp, in this process, parsing each snapshot) over the same
  window: the server's share of the lag, without the browser's.

Targets of issue 9: 30 fps, server < 10 % of a core, lag p99 < 50 ms, load < 1 s.
--view-path DIR runs the view from another checkout (PYTHONPATH), to compare a feed before and after a change.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--disable-quic"]     # as tests/view/conftest.py
RATE_HZ = 10.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fleet_doc(n: int, endpoint: str, start: float) -> dict:
    """A planned n-boat grid fleet whose bus is one endpoint (the publisher's), started at ``start``."""
    from usvctl.offline.planner import plan_doc, templates_fleet

    doc = plan_doc(templates_fleet(n, [("grid", {"kind": "grid", "spacing": 5.0})]), "bench", run_check=False).doc
    doc["name"], doc["fleet"], doc["start"], doc["duration"] = f"bench-view-{n}", f"benchview{n}", start, 3600.0
    doc["zenoh"] = {"mode": "peer", "lease_s": 2.0, "stale_after_s": 0.5, "lost_after_s": 3.0}
    for b in doc["boats"]:
        b.pop("zenoh", None)
    doc["boats"][0]["zenoh"] = {"listen": [endpoint]}
    return doc


# ---- the publisher (child process) -------------------------------------------------------------------

def publisher(fleet_file: str, burst: bool, statuses: bool, seconds: float) -> None:
    import zenoh

    from usvctl.adapters.zenoh_bus import zenoh_config
    from usvctl.config import deploy, load_scenario
    from usvctl.core.bus_messages import alive_key, state_key
    from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

    sc = load_scenario(Path(fleet_file))
    cfg = deploy.bus_config(sc, sc.boats[0].id)
    session = zenoh.open(zenoh_config(cfg))
    fleet, tag = cfg.fleet, fleet_tag(cfg.fleet)
    ids = [b.id for b in sc.boats]
    pubs = {b: session.declare_publisher(state_key(fleet, b)) for b in ids}
    stat = {b: session.declare_publisher(f"usv/{fleet}/{b}/status") for b in ids} if statuses else {}
    tokens = [session.liveliness().declare_token(alive_key(fleet, b)) for b in ids]
    places = {b.id: (5.0 * (k % 10), -5.0 * (k // 10)) for k, b in enumerate(sc.boats)}
    print("ready", flush=True)
    period = 1.0 / RATE_HZ
    slot = 0.0 if burst else period / len(ids)
    t0 = time.monotonic()
    sent = seq = 0
    k = 0
    while time.monotonic() - t0 < seconds:
        for n, b in enumerate(ids):
            due = t0 + k * period + n * slot
            while (d := due - time.monotonic()) > 0:
                time.sleep(min(d, 0.002))
            now = time.time()
            x0, y0 = places[b]
            tt = now - sc.raw["start"]
            pubs[b].put(encode(NeighbourState(b, 0, seq, now, x0 + tt, y0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, True), tag))
            seq += 1
            sent += 1
            if statuses and k % int(RATE_HZ) == n % int(RATE_HZ):
                stat[b].put(json.dumps({"boat": b, "time": now, "mode": "MANUAL", "law": "lpsi", "failsafe": "none",
                                        "errors": [0.01, -0.002], "saturated": False, "F": 120.0, "T": 3.0,
                                        "neighbours": {}, "ticks": k * 2}))
        k += 1
    print(f"sent {sent} states in {time.monotonic() - t0:.1f} s", flush=True)
    for t in tokens:
        t.undeclare()
    session.close()


# ---- measuring ---------------------------------------------------------------------------------------

def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pct(values: list[float], q: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))]


class WsLag:
    """A plain websocket client of the feed in a thread: (arrival wall time - snapshot's newest stamp) [ms]."""

    def __init__(self, url: str):
        import threading
        self.lags: list[float] = []
        self.on = False
        self.stop = False
        self.thread = threading.Thread(target=self._run, args=(url,), daemon=True)
        self.thread.start()

    def _run(self, url: str) -> None:
        import asyncio

        import aiohttp

        async def go():
            async with aiohttp.ClientSession() as s, s.ws_connect(url.rstrip("/") + "/ws", max_msg_size=0) as ws:
                while not self.stop:
                    msg = await ws.receive()
                    if msg.type != aiohttp.WSMsgType.TEXT:
                        return
                    now = time.time()
                    doc = json.loads(msg.data)
                    if self.on and doc.get("type") == "snapshot" and doc.get("time"):
                        self.lags.append(1000.0 * (now - doc["time"]))
        asyncio.run(go())


def measure(args) -> None:
    from playwright.sync_api import sync_playwright

    tmp = Path(tempfile.mkdtemp(prefix="bench-view-"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    import yaml
    fleet = tmp / "fleet.yaml"
    fleet.write_text(yaml.safe_dump(fleet_doc(args.boats, endpoint, time.time()), sort_keys=False))
    total = args.seconds + 30.0 + args.loads * 3.0
    pub = subprocess.Popen([sys.executable, __file__, "--publisher", str(fleet), "--seconds", str(total)]
                           + (["--burst"] if args.burst else []) + (["--statuses"] if args.statuses else []),
                           stdout=subprocess.PIPE, text=True)
    env = dict(os.environ)
    if args.view_path:
        env["PYTHONPATH"] = str(Path(args.view_path).resolve())
    log = open(tmp / "view.log", "w+")
    view = subprocess.Popen([sys.executable, "-m", "usvctl", "view", "--fleet", str(fleet), "--listen", "127.0.0.1:0"],
                            stdout=log, stderr=subprocess.STDOUT, env=env, cwd=args.view_path or ROOT)
    try:
        assert pub.stdout.readline().strip() == "ready"
        url = None
        for _ in range(300):
            m = re.search(r" at (http://\S+/)", (tmp / "view.log").read_text())
            if m:
                url = m.group(1)
                break
            if view.poll() is not None:
                raise SystemExit(f"usvctl view exited:\n{(tmp / 'view.log').read_text()}")
            time.sleep(0.1)
        origin = url.rstrip("/")
        print(f"{args.boats} boats at {RATE_HZ:g} Hz ({'in bursts' if args.burst else 'each at its own phase'}"
              f"{', statuses at 1 Hz' if args.statuses else ''}); view {url} (pid {view.pid})"
              f"{' from ' + args.view_path if args.view_path else ''}")
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            requests: list[str] = []
            loads, firsts = [], []
            time.sleep(2.0)          # the view hears every boat
            for _ in range(args.loads):
                ctx = browser.new_context(viewport={"width": 1400, "height": 850}, bypass_csp=True)
                page = ctx.new_page()
                page.on("request", lambda r: requests.append(r.url))
                page.goto(url, wait_until="load")
                page.wait_for_function("window.usvView && usvView.snapshots > 0 && usvView.frames > 0")
                first = page.evaluate("performance.now()")
                nav = page.evaluate("performance.getEntriesByType('navigation')[0].loadEventEnd")
                loads.append(nav)
                firsts.append(first)
                ctx.close()
            foreign = [u for u in requests if not (u.startswith(origin + "/") or u.startswith(origin.replace("http", "ws", 1) + "/"))]
            ctx = browser.new_context(viewport={"width": 1400, "height": 850}, bypass_csp=True)
            page = ctx.new_page()
            page.on("request", lambda r: requests.append(r.url))
            page.goto(url, wait_until="load")
            page.wait_for_function("window.usvView && usvView.snapshots > 5")
            page.evaluate("() => { window.__raf = 0; const f = () => { window.__raf++; requestAnimationFrame(f); };"
                          " requestAnimationFrame(f); }")
            time.sleep(1.0)
            read = "() => ({raf: window.__raf, frames: usvView.frames, snaps: usvView.snapshots, now: performance.now()})"
            page.evaluate("() => { usvView.lags.length = 0; }")
            client = WsLag(url)
            time.sleep(0.5)
            client.on = True
            a, c0, w0 = page.evaluate(read), cpu_s(view.pid), time.monotonic()
            time.sleep(args.seconds)
            b, c1, w1 = page.evaluate(read), cpu_s(view.pid), time.monotonic()
            lags = [1000.0 * v for v in page.evaluate("usvView.lags")]
            client.on, client.stop = False, True
            boats = page.evaluate("Object.values(usvView.boats).filter((b) => b.seen === 'fresh').length")
            foreign += [u for u in requests if not (u.startswith(origin + "/") or u.startswith(origin.replace("http", "ws", 1) + "/"))]
            ctx.close()
            browser.close()
        span = (b["now"] - a["now"]) / 1000.0
        print(f"\n{'figure':<44} {'target':>10} {'measured':>22}")
        print(f"{'page load, navigation -> load event [ms]':<44} {'< 1000':>10} "
              f"{'median %.0f, max %.0f' % (statistics.median(loads), max(loads)):>22}")
        print(f"{'page load -> first snapshot drawn [ms]':<44} {'':>10} "
              f"{'median %.0f, max %.0f' % (statistics.median(firsts), max(firsts)):>22}")
        print(f"{'external requests':<44} {'none':>10} {len(foreign):>22}")
        for u in foreign[:5]:
            print(f"    {u}")
        print(f"{'page frames per second (requestAnimationFrame)':<44} {'>= 30':>10} {(b['raf'] - a['raf']) / span:>22.1f}")
        print(f"{'page draws per second (usvView.frames)':<44} {'':>10} {(b['frames'] - a['frames']) / span:>22.1f}")
        print(f"{'snapshots received per second':<44} {'':>10} {(b['snaps'] - a['snaps']) / span:>22.1f}")
        print(f"{'server CPU [% of a core]':<44} {'< 10':>10} {100.0 * (c1 - c0) / (w1 - w0):>22.1f}")
        if lags:
            print(f"{'feed lag bus -> page [ms] p50 / p99 / max':<44} {'p99 < 50':>10} "
                  f"{'%.1f / %.1f / %.1f' % (pct(lags, 0.5), pct(lags, 0.99), max(lags)):>22}")
            print(f"    ({len(lags)} snapshots; {boats} of {args.boats} boats fresh on the page at the end)")
        else:
            print("feed lag: no snapshot in the window")
        if client.lags:
            cl = client.lags
            print(f"{'feed lag bus -> websocket client [ms]':<44} {'':>10} "
                  f"{'%.1f / %.1f / %.1f' % (pct(cl, 0.5), pct(cl, 0.99), max(cl)):>22}")
            print(f"    ({len(cl)} snapshots at the client)")
    finally:
        for proc in (view, pub):
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
        log.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--boats", type=int, default=100)
    ap.add_argument("--seconds", type=float, default=20.0, help="the measuring window")
    ap.add_argument("--loads", type=int, default=5, help="fresh page loads timed")
    ap.add_argument("--burst", action="store_true", help="every boat publishes at the same instant of the period")
    ap.add_argument("--statuses", action="store_true", help="each boat also sends a JSON status at 1 Hz")
    ap.add_argument("--view-path", help="run `usvctl view` from this checkout instead (PYTHONPATH)")
    ap.add_argument("--publisher", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.publisher:
        publisher(args.publisher, args.burst, args.statuses, args.seconds)
    else:
        measure(args)


if __name__ == "__main__":
    main()
