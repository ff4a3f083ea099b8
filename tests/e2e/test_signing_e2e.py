"""A daemon with its boat's signing key drives a signed SITL boat (issue 10, item 1), end to end: the SITL, the
virtual leader and one daemon as processes (fleet_harness.LocalFleet), real TCP and Zenoh on 127.0.0.1, the SITL
in real time at x3.

The SITL boots the boat with the fleet file's key file (``mavlink_signing``) and takes nothing unsigned; the daemon
reads its parameters, takes MANUAL, arms and flies its slot through that signed link, and its status shows no
frame of the autopilot refused. A ground station without the key, on the same boat, is refused and counted.
"""

from __future__ import annotations

import re

import pytest
import yaml

from fleet_harness import MAV, LocalFleet, gcs, wait_for  # noqa: F401

from usvctl.config.signing import new_key, write_key

SKID = {"frame": "skid", "separation": 1.0, "thruster": {"max_forward": 400, "max_reverse": 200, "curve": "linear"}}
FLEET = {
    "name": "signed", "fleet": "signed", "duration": 200, "start": 0.0,
    "origin": {"lat": -35.363262, "lon": 149.165237, "alt": 584},
    "tolerance": {"l": 0.05, "angle": 0.01},
    "defaults": {"d": 1.0, "lambda": [0.6, 0.6], "actuators": SKID},
    "daemon": {"rate_hz": 20, "take_manual": True, "arm": True, "disarm_on_exit": True},
    "zenoh": {"mode": "peer", "lease_s": 2.0, "stale_after_s": 0.5, "lost_after_s": 3.0},
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "lpsi", "neighbours": [1], "initial": {"slot_offset": [-1.0, 0.5], "heading_offset_deg": 10}},
    ],
    "shapes": {"trail": {2: {"l": 6.0, "psi_deg": 180.0}}},
    "schedule": [{"at": 0, "shape": "trail"}],
}


def sitl_counter(f: LocalFleet, name: str) -> int:
    """The newest value of a counter on the SITL's status line (stderr, every 2 s of wall time)."""
    found = re.findall(rf"\b{name}=(\d+)", (f.tmp / "logs" / "sitl.log").read_text(errors="replace"))
    return int(found[-1]) if found else 0


@pytest.mark.timeout(600)
def test_the_daemon_with_the_key_flies_a_signed_boat(tmp_path):
    key = write_key(tmp_path / "boat2.key", new_key())
    path = tmp_path / "fleet.yaml"
    doc = dict(FLEET, defaults=dict(FLEET["defaults"], mavlink_signing={"key_file": "boat2.key"}))
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    f = LocalFleet(tmp_path / "run", path=path, speedup=3.0, warmup=6.0, duration=200.0)
    f.doc["defaults"]["mavlink_signing"] = {"key_file": str(key)}   # the laid-out file lives in another folder
    try:
        f.start()
        assert "signed=1" in (f.tmp / "logs" / "sitl.log").read_text()
        sysid = f.sysid(2)
        # the daemon armed the boat and its overrides are in force (RC input away from trim), all signed
        wait_for(lambda: f.assert_alive() or f.monitor.armed(sysid), "boat 2 armed by its daemon", 0.1)
        wait_for(lambda: f.assert_alive() or any(s[2] != 1500 for s in f.monitor.rc_samples(sysid)),
                 "boat 2's throttle override in force", 0.1)
        d = f.status.latest(2)
        assert d["mode"] == "running" and d["autopilot_settings"]["source"] == "read", d
        assert not any(d["autopilot"].get(k) for k in ("unsigned", "bad_signature", "replay")), d["autopilot"]
        wait_for(lambda: f.assert_alive() or sitl_counter(f, "signed_ok") > 100, "the SITL counting signed frames",
                 0.2)
        assert sitl_counter(f, "unsigned_refused") == 0 and sitl_counter(f, "bad_signature") == 0

        # a ground station without the key: its override is refused (and the daemon keeps the boat)
        g = gcs(f.sitl_port(2), sysid=255)
        g.mav.rc_channels_override_send(sysid, 1, 1500, 65535, 1000, 65535, 65535, 65535, 65535, 65535)
        wait_for(lambda: f.assert_alive() or sitl_counter(f, "unsigned_refused") >= 1, "the unsigned override "
                 "refused and counted", 0.2)
        g.close()

        # and the boat converges on its slot, flown through the signed link (statuses on simulated time; the
        # leader lost for a moment on a loaded machine is the failsafes' business, not this test's)
        def converged():
            f.assert_alive()
            return [s for s in f.status.history(2) if s.get("time") is not None and s["time"] >= f.start_time + 20.0
                    and s["mode"] == "running" and s["failsafe"] == "none" and None not in s["errors"]
                    and abs(s["errors"][0]) < 0.05 and abs(s["errors"][1]) < 0.01]
        wait_for(converged, "boat 2 within 5 cm and 10 mrad of its slot", 0.2)
        assert all(s["mode"] == "running" for s in f.status.history(2) if s.get("time") is not None
                   and s["time"] >= f.start_time)
        log = (f.tmp / "logs" / "boat2.log").read_text()
        assert "MAVLink signing on, key file" in log and key.read_text().strip() not in log
        f.assert_alive()
    finally:
        f.stop()
