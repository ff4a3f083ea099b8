"""`usvctl fleet up --secure` end to end: real SITL, router, leader and daemons as processes on 127.0.0.1.

The run is secured as a deployed fleet is (issue 10): every boat's MAVLink link is signed with its own new key
(0600), and every member joins the bus in client mode through one ``usvctl router`` that authenticates it and
enforces the fleet's access control. During the run the test tries what an intruder on either link would:
- an unsigned RC override on boat 2's autopilot port: the SITL refuses it and counts it, the daemon's signed
  frames are taken, and the boat still converges (the run's exit status);
- a formation command published with boat 3's credentials: it never reaches a subscriber, shown as in
  tests/links/test_bus_acl.py: boat 3's own probe, sent after it on the same link and priority, arrives, and
  delivery is in order on a link, so the command would have arrived before it had the router passed it.
No wall-clock bound: every wait is for an event, under the test's overall timeout (tests/waiting.py).
"""

from __future__ import annotations

import os
import re
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
import zenoh

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from usvctl.adapters.zenoh_bus import FleetLink  # noqa: E402
from usvctl.config import deploy, load_scenario  # noqa: E402
from usvctl.core.bus_messages import dumps, formation_command_key  # noqa: E402
from usvctl.service.formation_cmd import ground_config  # noqa: E402
from waiting import remaining, wait_for  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SKID = {"frame": "skid", "separation": 1.0, "thruster": {"max_forward": 400, "max_reverse": 200, "curve": "linear"}}
FLEET = {
    "name": "secure", "fleet": "secure", "duration": 60, "start": 0.0,
    "origin": {"lat": -35.363262, "lon": 149.165237, "alt": 584},
    "tolerance": {"l": 0.05, "angle": 0.01},
    "defaults": {"d": 1.0, "lambda": [0.6, 0.6], "actuators": SKID},
    "daemon": {"rate_hz": 20, "neighbour_timeout_s": 1.0},
    "zenoh": {"mode": "peer", "lease_s": 2.0, "stale_after_s": 0.5, "lost_after_s": 3.0},
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "lpsi", "neighbours": [1]},
        {"id": 3, "law": "lpsi", "neighbours": [1]},
    ],
    "shapes": {"wedge": {2: {"l": 6.0, "psi_deg": 150.0}, 3: {"l": 6.0, "psi_deg": 210.0}},
               "line": {2: {"l": 6.0, "psi_deg": 90.0}, 3: {"l": 6.0, "psi_deg": 270.0}}},
    "schedule": [{"at": 0, "shape": "wedge"}],
}
CMD = zenoh.Priority.INTERACTIVE_HIGH     # the priority of formation commands (FleetLink.publish_formation)
BLOCK = zenoh.CongestionControl.BLOCK


def sitl_counters(out: Path) -> dict[str, int]:
    """The SITL's counters from its last status line."""
    lines = [ln for ln in (out / "logs" / "sitl.log").read_text(errors="replace").splitlines()
             if ln.startswith("usv-sitl t=")]
    return {k: int(v) for k, v in re.findall(r"\b(\w+)=(\d+)\b", lines[-1])} if lines else {}


def _closed_by_peer(sock: socket.socket) -> bool:
    """Drain what the peer sent; True once it has closed its end (or reset it)."""
    while True:
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            return True
        if not data:
            return True


@pytest.mark.timeout(600)
def test_fleet_up_secure_signs_every_link_and_enforces_the_bus_identities(tmp_path):
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(FLEET, sort_keys=False))
    out = tmp_path / "run"
    runner = subprocess.Popen([sys.executable, "-m", "usvctl", "fleet", "up", str(path), "--out", str(out),
                               "--speedup", "3", "--no-figures", "--secure"], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        def loaded():
            assert runner.poll() is None, f"fleet up exited with status {runner.returncode}"
            try:
                return load_scenario(out / "fleet.resolved.yaml")
            except Exception:   # not written yet, or being written
                return None
        sc = wait_for(loaded, "the resolved fleet file", 0.2)
        z = sc.raw["zenoh"]
        assert z["mode"] == "client" and len(z["connect"]) == 1 and all("zenoh" not in b for b in sc.raw["boats"])
        for b in (2, 3):
            key = deploy.signing_key_file(sc, b)
            assert key.parent == (out / "keys").resolve() and stat.S_IMODE(key.stat().st_mode) == 0o600
        router_log = out / "logs" / "router.log"
        wait_for(lambda: (runner.poll() is None or pytest.fail(f"fleet up exited with status {runner.returncode}"))
                 and router_log.exists() and "router for fleet" in router_log.read_text(), "the router listening", 0.1)
        with FleetLink(ground_config(sc)) as ground, FleetLink(deploy.bus_config(sc, 3)) as boat3:
            ground.watch_statuses()
            running: set[int] = set()

            def all_running():
                assert runner.poll() is None, f"fleet up exited with status {runner.returncode}"
                running.update(b for b, d in ground.statuses() if d.get("mode") == "running" and d.get("ticks"))
                return running >= {2, 3}
            wait_for(all_running, "both daemons running through the router", 0.1)

            # the autopilot link: an unsigned override on boat 2's port
            gcs = mavutil.mavlink_connection(deploy.boat_raw(sc, 2)["mavlink"], source_system=250)
            try:
                wait_for(lambda: gcs.recv_match(type="HEARTBEAT", blocking=False), "a heartbeat from boat 2", 0.05)
                for _ in range(10):
                    gcs.mav.rc_channels_override_send(gcs.target_system or 1, 1, 2000, 65535, 2000, 65535, 65535,
                                                      65535, 65535, 65535)
                # Closing at once, with the SITL's telemetry unread, resets the connection, and a reset can take
                # the frames above with it before the SITL reads them (CI: 0 of 10 refused once). Half-close
                # instead and wait for the SITL's end: it reads a connection in order and closes it at our end,
                # so its close says it has taken every frame.
                gcs.port.shutdown(socket.SHUT_WR)
                wait_for(lambda: _closed_by_peer(gcs.port), "the SITL done with the unsigned frames", 0.02)
            finally:
                gcs.close()

            # the bus: a formation command under boat 3's identity, then boat 3's own probe on the same priority
            fleet = sc.raw["fleet"]
            probe_key = f"usv/{fleet}/3/probe"
            commands = ground.session.declare_subscriber(formation_command_key(fleet),
                                                         zenoh.handlers.RingChannel(16))
            probes = ground.session.declare_subscriber(probe_key, zenoh.handlers.RingChannel(16))
            for key in (formation_command_key(fleet), probe_key):
                pub = boat3.session.declare_publisher(key)
                wait_for(lambda: pub.matching_status.matching, f"boat 3's session knows a subscriber of {key}", 0.02)
                pub.undeclare()
            spoof = dumps({"shape": "line", "at": 20.0, "over": 10.0, "epoch": 9})
            for _ in range(3):
                boat3.session.put(formation_command_key(fleet), spoof, priority=CMD, congestion_control=BLOCK)
            boat3.session.put(probe_key, b"after the command", priority=CMD, congestion_control=BLOCK)
            wait_for(lambda: probes.try_recv() is not None, "boat 3's probe at the ground", 0.02)
            assert commands.try_recv() is None, "a formation command from a boat's identity reached a subscriber"
            flown = ground.query_formation(timeout=2.0)
            assert set(flown) == {2, 3} and all([c["shape"] for c in d["schedule"]] == ["wedge"]
                                                for d in flown.values()), flown

        out_text, _ = runner.communicate(timeout=remaining())
        assert runner.returncode == 0, out_text[-3000:]
        assert re.search(r"router for fleet secure on tcp/127\.0\.0\.1:\d+, access control for 4 members", out_text)
        c = sitl_counters(out)
        assert c.get("unsigned_refused", 0) >= 10 and c.get("signed_ok", 0) > 100, c
        assert not c.get("bad_signature") and not c.get("replay"), c
    finally:
        if runner.poll() is None:
            runner.terminate()
            runner.communicate(timeout=60)
