"""The live view against a real fleet: usv-sitl, `usvctl leader`, two `usvctl run` daemons and `usvctl view` as
processes on 127.0.0.1, the page in headless Chromium (tests/view/fleet-3.yaml; harness: tests/e2e/fleet_harness).

From the page itself: every boat is drawn where the bus says it was (the page's drawn pixel and the bus's state
of the same stamp, within 0.5 m at the page's scale); the shape button (confirmed) changes the daemons' schedule
(asked with FleetLink.query_formation); HOLD ALL brings every SITL boat to HOLD mode and neutral servos (read
with pymavlink from the SITL) and the page says every boat acknowledged; a killed daemon's links turn lost.
Screenshots in the test's tmp dir. Waits are for events; nothing is bounded by wall time but the test's timeout.
"""

from __future__ import annotations

import math
import os
import signal
import threading
from pathlib import Path

import pytest
import zenoh

from fleet_harness import MAV, LocalFleet, set_message_interval, sim_time_after, wait_for
from usvctl.adapters.zenoh_bus import FleetLink
from usvctl.config import load_scenario
from usvctl.core.state_codec import decode, fleet_tag
from usvctl.service.formation_cmd import ground_config
from waiting import remaining

FLEET = Path(__file__).resolve().parent / "fleet-3.yaml"
HOLD = 4            # ArduPilot Rover's HOLD custom mode
TRIM = 1500
TOLERANCE_M = 0.5


class StateLog:
    """Every state on ``usv/<fleet>/*/state``, kept by (boat, stamp): what the bus said, for the page to match."""

    def __init__(self, link: FleetLink):
        self.tag = fleet_tag(link.fleet)
        self.sub = link.session.declare_subscriber(f"usv/{link.fleet}/*/state", zenoh.handlers.RingChannel(65536))
        self.states: dict[tuple[int, float], tuple[float, float]] = {}
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.01):
            while (sample := self.sub.try_recv()) is not None:
                try:
                    s = decode(sample.payload.to_bytes(), self.tag)
                except ValueError:
                    continue
                with self.lock:
                    self.states[(s.boat, s.stamp)] = (s.x, s.y)

    def at(self, boat: int, stamp: float):
        with self.lock:
            return self.states.get((boat, stamp))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)


def _page_boats(page):
    """The page's drawn boats with its map transform, read at one instant."""
    return page.evaluate("""() => { const V = window.usvView;
        return {view: Object.assign({}, V.view), boats: Object.values(V.boats).map(b => ({id: b.id, sx: b.sx, sy: b.sy,
                stamp: b.drawnStamp, seen: b.seen, ghost: b.ghost})), links: V.links, hold: V.hold,
                schedule: V.schedule, may_command: V.may_command, frames: V.frames}; }""")


@pytest.mark.timeout(420)
def test_live_view_draws_commands_and_holds_a_real_fleet(tmp_path, open_page, view_process):
    f = LocalFleet(tmp_path / "fleet", path=FLEET, speedup=2.0, warmup=6.0, duration=400.0)
    link = log = None
    try:
        f.start()
        assert f.real == [2, 3] and f.virtual == [1]
        for b in f.real:
            set_message_interval(f.sitl_port(b), f.sysid(b), MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 10.0)
        sc = load_scenario(f.fleet_file)
        link = FleetLink(ground_config(sc))
        log = StateLog(link)
        view = view_process("--fleet", str(f.fleet_file))
        p = open_page(view.url)
        page = p.page
        page.wait_for_function("() => window.usvView && window.usvView.may_command && "
                               "[1, 2, 3].every(i => window.usvView.boats[i] && window.usvView.boats[i].drawnStamp "
                               "&& window.usvView.boats[i].seen === 'fresh')", timeout=(remaining() or 60) * 1000)

        # 1. every boat drawn where the bus says, at the page's scale
        def matched():
            snap = _page_boats(page)
            v, out = snap["view"], {}
            for b in snap["boats"]:
                bus = log.at(b["id"], b["stamp"])
                if bus is None:
                    return None            # that state not (yet) in the test's own log: read again
                x = v["ox"] + (b["sx"] - v["cx"]) / v["scale"]
                y = v["oy"] - (b["sy"] - v["cy"]) / v["scale"]
                out[b["id"]] = (math.dist((x, y), bus), b, bus)
            return out if len(out) == 3 else None
        where = wait_for(matched, "the page's drawn boats and the bus's states of the same stamps", 0.1)
        for boat, (err, drawn, bus) in where.items():
            print(f"boat {boat}: drawn {err * 1000:.3f} mm from the bus's state at stamp {drawn['stamp']:.3f}")
            assert err <= TOLERANCE_M, (boat, err, drawn, bus)
        snap = _page_boats(page)
        ghosts = {b["id"]: b["ghost"] for b in snap["boats"]}
        assert ghosts[1] is None and ghosts[2] is not None and ghosts[3] is not None, ghosts
        assert {(l["from"], l["to"]) for l in snap["links"]} == {(2, 1), (3, 1), (3, 2)}
        assert all(l["status"] != "lost" for l in snap["links"]), snap["links"]   # fresh (stale on a slow machine)
        page.screenshot(path=str(tmp_path / "view-live.png"))
        assert not p.foreign_requests(view.url), p.foreign_requests(view.url)

        # 2. the shape button, confirmed, changes every daemon's schedule
        before = link.query_formation(timeout=2.0)
        assert set(before) == {2, 3} and all(d["schedule"][-1]["shape"] == "rectangle" for d in before.values())
        page.select_option("#shape", "triangle")
        page.fill("#over", "12")
        page.click("#set-shape")
        assert "triangle" in page.inner_text("#confirm-text")
        page.click("#confirm-yes")
        page.wait_for_function("() => window.usvView.lastResult && window.usvView.lastResult.command === 'set_shape'")
        result = page.evaluate("() => window.usvView.lastResult")
        assert result["ok"], result

        def changed():
            answers = link.query_formation(timeout=2.0)
            ok = set(answers) == {2, 3} and all(
                d["schedule"][-1]["shape"] == "triangle" and d["schedule"][-1]["over"] == 12.0
                and d["epoch"] == result["sent"]["epoch"] for d in answers.values())
            return answers if ok else None
        after = wait_for(changed, "both daemons reporting the triangle in their schedule", 0.2)
        print("schedules after the button:", after)
        page.wait_for_function("() => window.usvView.schedule.some(c => c.shape === 'triangle')")
        assert "command set_shape from 127.0.0.1" in view.text()

        # 3. HOLD ALL: every SITL boat in HOLD with neutral servos, and the page says all acknowledged
        t_click = sim_time_after(f.sitl_port(2))
        page.click("#hold-all")
        for b in f.real:
            sysid = f.sysid(b)
            hb = wait_for(lambda: next((h for h in f.monitor.heartbeat_samples(sysid, after=t_click) if h[2] == HOLD),
                                       None), f"boat {b} (sysid {sysid}) in HOLD", 0.05)
            print(f"boat {b}: HOLD heartbeat {hb[0] - t_click:.2f} s (sim, speedup {f.speedup:g}) after the click")
            trim = wait_for(lambda: next((s for s in f.monitor.servo_samples(sysid, after=hb[0])
                                          if s[1] == TRIM and s[2] == TRIM), None), f"boat {b} neutral servos", 0.05)
            f.wait_sim(trim[0] + 1.0)
            later = f.monitor.servo_samples(sysid, after=trim[0])
            assert len(later) >= 5 and all(s[1] == TRIM and s[2] == TRIM for s in later), later
            assert f.monitor.heartbeat_samples(sysid)[-1][2] == HOLD
        page.wait_for_function("() => window.usvView.hold && window.usvView.hold.all")
        hold = page.evaluate("() => window.usvView.hold")
        assert sorted(hold["acked"]) == [2, 3], hold
        assert "every boat holds" in page.inner_text("#hold-state")
        page.wait_for_function("() => [2, 3].every(i => window.usvView.boats[i].status.F === 0 && "
                               "window.usvView.boats[i].status.T === 0)")        # held boats report neutral
        page.screenshot(path=str(tmp_path / "view-hold.png"))

        # 4. a killed daemon's links turn lost on the page
        daemon3 = f.proc("boat3")
        os.kill(daemon3.pid, signal.SIGKILL)
        assert daemon3.wait(remaining()) == -signal.SIGKILL
        page.wait_for_function("() => window.usvView.links.filter(l => l.from === 3).every(l => l.status === 'lost')"
                               " && window.usvView.boats[3].seen === 'lost'")
        links = {(l["from"], l["to"]): l["status"] for l in _page_boats(page)["links"]}
        assert links == {(2, 1): "fresh", (3, 1): "lost", (3, 2): "lost"}, links
        page.wait_for_function("() => window.usvView.alerts.some(a => a.boat === 3 && a.kind === 'seen')")
        page.screenshot(path=str(tmp_path / "view-lost.png"))
        assert not p.errors, p.errors
        f.assert_alive(("boat3",))
    finally:
        if log is not None:
            log.close()
        if link is not None:
            link.close()
        f.stop()
