"""A daemon waits for its neighbours before it takes its boat (``daemon: {wait_for_neighbours_s}``): real SITL,
leader and daemons as processes, Zenoh on 127.0.0.1 (fleet_harness.py), the SITL at x3.

A virtual leader 1 on a line; boat 2 follows 1, boat 3 follows 2, boat 4 follows 1. The leader is started late:
- boat 2 waits (mode ``waiting``, the reason names neighbour 1): its autopilot is not armed, and its measured
  state is on the bus, so boat 3 flies behind it on its own law (no failsafe);
- boat 4's daemon is told to wait 4 s only (``wait_for_neighbours_s: 4``): it gives up, says so in its log, arms
  and flies the failsafe;
- once the leader is up, boat 2 is armed and flies its own law, and boat 4 leaves its failsafe.
Every time is simulated (the daemons' fleet clocks), so a loaded host does not change what is judged.
"""

from __future__ import annotations

import pytest
import yaml

from fleet_harness import LocalFleet, wait_for

SKID = {"frame": "skid", "separation": 1.0, "thruster": {"max_forward": 400, "max_reverse": 200, "curve": "linear"}}
FLEET = {
    "name": "start-wait", "fleet": "startwait", "duration": 200, "start": 0.0,
    "origin": {"lat": -35.363262, "lon": 149.165237, "alt": 584},
    "defaults": {"d": 1.0, "lambda": [0.6, 0.6], "actuators": SKID},
    "daemon": {"rate_hz": 20, "neighbour_timeout_s": 1.0, "wait_for_neighbours_s": 600},
    "zenoh": {"mode": "peer", "lease_s": 2.0, "stale_after_s": 0.5, "lost_after_s": 3.0},
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "lpsi", "neighbours": [1]},
        {"id": 3, "law": "lpsi", "neighbours": [2]},
        {"id": 4, "law": "lpsi", "neighbours": [1]},
    ],
    "shapes": {"wedge": {2: {"l": 6.0, "psi_deg": 150.0}, 3: {"l": 6.0, "psi_deg": 180.0},
                         4: {"l": 6.0, "psi_deg": 210.0}}},
    "schedule": [{"at": 0, "shape": "wedge"}],
}
GIVE_UP_S = 4.0


@pytest.mark.timeout(600)
def test_a_boat_waits_for_its_neighbours_before_its_daemon_takes_it(tmp_path):
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(FLEET, sort_keys=False))
    f = LocalFleet(tmp_path / "run", path=path, speedup=3.0, warmup=6.0, duration=200.0)
    try:
        f.start(daemon_overrides={4: {"wait_for_neighbours_s": GIVE_UP_S}}, wait_boats=[3, 4], withhold=("leader",))
        # boat 4 gave up on its neighbour and flies the failsafe; its log says why
        log4 = (f.tmp / "logs" / "boat4.log").read_text(errors="replace")
        assert f"neighbour(s) 1 not heard in {GIVE_UP_S:g} s" in log4, log4[-2000:]
        waited4 = [d for d in f.status.history(4) if d["mode"] == "waiting"]
        assert waited4 and all("1" in d["reason"] for d in waited4), waited4
        wait_for(lambda: f.assert_alive() or f.monitor.armed(f.sysid(4)), "boat 4 armed after it gave up", 0.1)
        d4 = wait_for(lambda: f.assert_alive() or next((d for d in reversed(f.status.history(4))
                                                        if d["mode"] == "running" and d["ticks"] > 0), None),
                      "boat 4's status once flying", 0.1)
        assert d4["failsafe"] != "none", d4

        # boat 3 flies on its own law behind boat 2, which is still waiting and publishing its measured state
        d3 = wait_for(lambda: f.assert_alive() or next((d for d in reversed(f.status.history(3))
                                                        if d["failsafe"] == "none" and d["ticks"] > 0), None),
                      "boat 3 on its own law behind the waiting boat 2", 0.1)
        assert d3["neighbours"]["2"]["status"] == "fresh", d3
        # boat 2's status comes once a wall second while it waits; the watch may not have had one yet
        d2 = wait_for(lambda: f.assert_alive() or f.status.latest(2), "a status of the waiting boat 2", 0.1)
        assert d2["mode"] == "waiting" and d2["reason"] == "waiting for neighbour(s) 1" and d2["ticks"] == 0, d2
        assert f.monitor.armed(f.sysid(2)) is False, "boat 2 was armed before its neighbour was heard"
        # boat 3 armed: its daemon says so at once, the autopilot's heartbeat up to a heartbeat period later
        wait_for(lambda: f.assert_alive() or f.monitor.armed(f.sysid(3)), "boat 3 armed behind the waiting boat 2", 0.1)
        assert f.monitor.armed(f.sysid(2)) is False, "boat 2 was armed before its neighbour was heard"

        # the leader comes: boat 2 is taken and flies its own law, boat 4 leaves the failsafe
        f.start_withheld("leader")
        wait_for(lambda: f.assert_alive() or any(d["mode"] == "running" and d["ticks"] > 0 and d["failsafe"] == "none"
                                                 for d in f.status.history(2)), "boat 2 flying on its own law", 0.1)
        wait_for(lambda: f.assert_alive() or f.monitor.armed(f.sysid(2)), "boat 2 armed once the leader is heard", 0.1)
        wait_for(lambda: f.assert_alive() or (f.status.latest(4) or {}).get("failsafe") == "none",
                 "boat 4 back on its own law", 0.1)
    finally:
        f.stop()
