"""The autopilot's settings end to end (issue 7, item 5): real SITL, leader and daemons as processes, real TCP and
Zenoh on 127.0.0.1 (fleet_harness.py), the SITL in real time at x3.

One fleet, a virtual leader on a line and three l-psi followers of it, each showing one case of what a daemon
finds at connect:
- boat 2's autopilot is calibrated away from ArduPilot's defaults (the fleet file's ``autopilot:`` block: RC1 trim
  and dead zone, RC3 range and trim, thrust asymmetry, thrust curve, throttle minimum, and a slew rate fast
  enough for the coarse dither MOT_THR_MIN's jump needs, 400 %/s: ArduPilot's 100 is refused on this calibration,
  AutopilotSettings.problems): its daemon reads them and flies as boat 4 does;
- boat 3's is set up for a rudder on a skid boat (SERVO1_FUNCTION 26): refused, never armed nor overridden, the
  status says why;
- boat 4 sits behind a relay that drops every PARAM_VALUE (a router that does not pass parameters): flown with
  ArduPilot's defaults, which this autopilot has, and a warning.

Bound: the fleet's networked acceptance, 5 cm and 10 mrad (seed-6's ``tolerance``, issue 4). At lambda = 0.6 the
error envelope (1 + lambda t) exp(-lambda t) of a 1 m start offset is below 5 mm by t = 13 s; from 30 s after the
boat's first tick on (all times simulated: the daemons' fleet times) boat 4's every status must be within the
tolerance, and boat 2's root mean square over those statuses. Boat 2's calibration is coarse (MOT_THR_MIN's jump):
its override dithers by ~8 % of the throttle from tick to tick (ch3 1511-1543 measured, against 1572-1576 on the
defaults), and the mean thrust of a dither holds only if each override is in force as long as the daemon counts.
On this host the SITL takes one override in twenty an autopilot loop (20 ms) late (its tlog), an impulse error of
~1.5 N s; a velocity kick of 1.5 / m11 = 7.6 mm/s peaks at v0 / (lambda e) = 4.7 mm of position, and such kicks,
of random sign about once a second, add to single statuses of 1-5 cm on a loaded host (up to 11 cm once at x2
beside two busy loops) while their mean stays zero. A status can catch a peak; the RMS over the window is the
steady error the tolerance is about, and a missing calibration (below) is a bias no window averages away.
Each boat's own first tick, not the schedule's start: boat 4 waits for its parameters until the daemon gives up
(``PARAM_TIMEOUT_S``, wall seconds, 15 s or more of schedule time at x3, more on a loaded host).
Without the calibration the same boat misses by far more: a 5 % throttle minimum and a 0.4 thrust curve
unmodelled are a force error of ~5 % of 400 N in steady flight, a steady error of dF / (m11 lambda^2) =
20 / (200 x 0.36) = 0.28 m.
"""

from __future__ import annotations

import math
import os

import pytest
import yaml

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from fleet_harness import MAV, LocalFleet, TcpRelay, wait_for  # noqa: E402

CAL = {"RC1_TRIM": 1530, "RC1_DZ": 50, "RC3_MIN": 1100, "RC3_TRIM": 1480, "MOT_THST_ASYM": 1.6,
       "MOT_THST_EXPO": 0.4, "MOT_THR_MIN": 5, "MOT_SLEWRATE": 400}
SKID = {"frame": "skid", "separation": 1.0, "thruster": {"max_forward": 400, "max_reverse": 200, "curve": "linear"}}
FLEET = {
    "name": "autopilot-settings", "fleet": "apset", "duration": 200, "start": 0.0,
    "origin": {"lat": -35.363262, "lon": 149.165237, "alt": 584},
    "tolerance": {"l": 0.05, "angle": 0.01},
    "defaults": {"d": 1.0, "lambda": [0.6, 0.6], "actuators": SKID},
    "daemon": {"rate_hz": 20, "take_manual": True, "arm": True, "disarm_on_exit": True, "neighbour_timeout_s": 1.0},
    "zenoh": {"mode": "peer", "lease_s": 2.0, "stale_after_s": 0.5, "lost_after_s": 3.0},
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "lpsi", "neighbours": [1], "autopilot": CAL,
         "initial": {"slot_offset": [-1.0, 0.5], "heading_offset_deg": 10}},
        {"id": 3, "law": "lpsi", "neighbours": [1], "autopilot": {"SERVO1_FUNCTION": 26}},
        {"id": 4, "law": "lpsi", "neighbours": [1], "initial": {"slot_offset": [1.0, -0.5], "heading_offset_deg": -10}},
    ],
    "shapes": {"wedge": {2: {"l": 6.0, "psi_deg": 150.0}, 3: {"l": 8.0, "psi_deg": 180.0},
                         4: {"l": 6.0, "psi_deg": 210.0}}},
    "schedule": [{"at": 0, "shape": "wedge"}],
}
SETTLED_S = 30.0      # time after a boat's first tick from which its every status is within tolerance (docstring)


class ParamDroppingRelay(TcpRelay):
    """fleet_harness's relay, with every PARAM_VALUE on the way from the SITL to the daemon dropped (whole frames
    parsed by pymavlink, the others passed on byte for byte)."""

    def filter(self, src):
        with self.lock:
            from_sitl = any(src is up for _, up in self.pairs)
        if not from_sitl:
            return None
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        return lambda data: b"".join(bytes(m.get_msgbuf()) for m in parser.parse_buffer(data) or []
                                     if m.get_type() not in ("PARAM_VALUE", "BAD_DATA"))


@pytest.mark.timeout(900)
def test_calibrated_flies_undrivable_is_refused_silent_flies_defaults(tmp_path):
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(FLEET, sort_keys=False))
    f = LocalFleet(tmp_path / "run", path=path, speedup=3.0, warmup=6.0, duration=200.0)
    try:
        relay = ParamDroppingRelay(f.sitl_port(4))
        f.relays.append(relay)
        f.boat_raw(4)["mavlink"] = f"tcp:127.0.0.1:{relay.port}"
        f.start(wait_boats=[2, 4])

        # boat 3: refused, with the parameter named, in its status and its log
        def refused():
            f.assert_alive()
            d = f.status.latest(3)
            return d if d is not None and d["mode"] == "refused" else None
        d3 = wait_for(refused, "boat 3 refused", 0.1)
        assert "SERVO1_FUNCTION is 26 (GroundSteering), a skid boat needs 73 (ThrottleLeft)" in d3["reason"], d3
        assert d3["ticks"] == 0 and d3["autopilot_settings"]["values"]["SERVO1_FUNCTION"] == 26
        log3 = (f.tmp / "logs" / "boat3.log").read_text()
        assert "refusing to arm" in log3 and "SERVO1_FUNCTION is 26" in log3

        # boat 2 flies the calibration it read; boat 4 the defaults, with a warning that says why
        d2, d4 = f.status.latest(2), f.status.latest(4)
        assert d2["autopilot_settings"]["source"] == "read" and d2["warning"] == ""
        assert {k: d2["autopilot_settings"]["values"][k] for k in CAL} == pytest.approx(CAL, rel=1e-7)  # float32
        assert d4["autopilot_settings"]["source"] == "defaults" and "no answer from the autopilot" in d4["warning"]
        assert d4["autopilot_settings"]["values"]["RC1_DZ"] == 30
        assert "autopilot settings (read)" in (f.tmp / "logs" / "boat2.log").read_text()

        # both converge, and stay converged (every status from SETTLED_S after the boat's first tick; simulated)
        first = {b: min(d["time"] for d in f.status.history(b) if d.get("time") is not None
                        and d["mode"] == "running" and d["ticks"] > 0) for b in (2, 4)}
        f.wait_sim(max(first.values()) - f.epoch + SETTLED_S + 15.0)
        tol = (f.sc.tolerance_l, f.sc.tolerance_angle)
        for b in (2, 4):
            late = [d for d in f.status.history(b) if d.get("time") is not None
                    and d["time"] >= first[b] + SETTLED_S and d["mode"] == "running"]
            assert len(late) >= 3, (b, late)
            errors = [d["errors"] for d in late]
            print(f"boat {b}: errors {errors[-3:]}")
            assert all(e is not None and math.isfinite(e) for es in errors for e in es), (b, errors)
            if b == 4:     # ArduPilot's defaults, a fine dither: every status
                bad = [es for es in errors if not all(abs(e) < t for e, t in zip(es, tol))]
                assert not bad, (b, bad, tol)
            else:          # a coarse calibration: the window's RMS (docstring)
                rms = [math.sqrt(sum(es[i] ** 2 for es in errors) / len(errors)) for i in range(2)]
                assert all(r < t for r, t in zip(rms, tol)), (b, rms, tol, errors)
            assert {d["failsafe"] for d in late} == {"none"}

        # boat 3 never armed, no override ever in force, the thrusters at trim throughout (SITL telemetry)
        sysid3 = f.sysid(3)
        hb = f.monitor.heartbeat_samples(sysid3)
        rc = f.monitor.rc_samples(sysid3)
        servo = f.monitor.servo_samples(sysid3)
        assert len(hb) >= 10 and len(rc) >= 10 and len(servo) >= 10, (len(hb), len(rc), len(servo))
        assert not any(h[1] & MAV.MAV_MODE_FLAG_SAFETY_ARMED for h in hb)
        assert {s[1:] for s in rc} == {(1500, 1500)} and {s[1:] for s in servo} == {(1500, 1500)}
        assert f.status.latest(3)["mode"] == "refused"
        f.assert_alive()
    finally:
        f.stop()
