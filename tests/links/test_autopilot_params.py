"""``AutopilotLink.read_params``: PARAM_REQUEST_READ by name against the real SITL over UDP (its ``--out``, set up
by a fleet file's ``autopilot:`` block), and against a scripted peer on a real UDP socket that answers with what
an autopilot should not send (NaN, infinity, another component's or another system's value, garbage)."""

from __future__ import annotations

import math
import os
import socket
import struct
import sys
from collections import Counter
from pathlib import Path

import yaml

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as m  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sitl"))
from sitl_helpers import Sitl, free_udp_port  # noqa: E402

from usvctl.adapters.mavlink import AutopilotLink, _manual_axis  # noqa: E402
from usvctl.core import ardupilot_params as ap  # noqa: E402
from usvctl.core.ardupilot_rc import SETTING_NAMES, AutopilotSettings  # noqa: E402
from waiting import remaining, wait_for  # noqa: E402

AUTOPILOT = {"RC1_TRIM": 1530, "RC1_DZ": 50, "RC3_MIN": 1100, "RC3_TRIM": 1480, "MOT_THST_ASYM": 1.6,
             "MOT_THST_EXPO": 0.4, "MOT_THR_MIN": 5, "SERVO1_FUNCTION": 26, "FRAME_CLASS": 1}


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_read_params_from_the_sitl_over_udp(tmp_path):
    """Every setting the daemon reads comes back as the fleet file set it (read-only ones included), the rest as
    ArduPilot's defaults; a name the SITL does not have is reported missing, and nothing breaks."""
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(yaml.safe_dump({"autopilot": {"MOT_THR_MIN": 2, "RC1_TRIM": 1510, "MOT_SLEWRATE": 200},
                                     "boats": [{"id": 1, "initial": {"x": 0, "y": 0, "heading_deg": 90},
                                                "autopilot": AUTOPILOT}]}))
    port = free_udp_port()
    with Sitl("--fleet", str(fleet), "--out", f"udp:127.0.0.1:{port}", lockstep=False) as sim:
        link = AutopilotLink(f"udpin:127.0.0.1:{port}")
        try:
            assert link.wait_heartbeat(remaining() or 60.0)
            read = link.read_params([*SETTING_NAMES, "NO_SUCH_PARAM"], timeout_s=2.0, retry_s=0.5)
            assert sim.alive()
            again = link.read_params(["MOT_THST_ASYM"])         # the link still works after the missing one
        finally:
            link.close()
    assert read.missing == ["NO_SUCH_PARAM"] and read.odd == {}
    # the boat's block over the fleet's, name by name, over ArduPilot's defaults; float32 on the wire
    want = {**ap.defaults("skid"), "MOT_SLEWRATE": 200, **AUTOPILOT}
    assert read.values == {k: f32(want[k]) for k in SETTING_NAMES}
    assert again.values == {"MOT_THST_ASYM": f32(1.6)}
    settings = AutopilotSettings.from_params(read.values, "skid")
    assert settings.steering.trim == 1530 and settings.throttle_min == 5
    # MOT_SLEWRATE 200 %/s is below what this coarse calibration (MOT_THR_MIN 5) needs at 20 Hz (slew_steps)
    assert settings.slew_steps("skid") * 20.0 > 200
    assert [p.split(" is ")[0] for p in settings.problems("skid", 20.0)] == ["FRAME_CLASS", "SERVO1_FUNCTION",
                                                                             "MOT_SLEWRATE"]


class Peer:
    """A plain UDP socket on 127.0.0.1 playing the autopilot (sysid 7): answers the link's PARAM_REQUEST_READs
    as ``answer(name, times asked)`` says, from the frames the link really sent."""

    def __init__(self, port: int):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.enc = {}
        self.parser = m.MAVLink(None)
        self.parser.robust_parsing = True
        self.asked: Counter = Counter()

    def send(self, msg, src=(7, 1)) -> None:
        if src not in self.enc:
            self.enc[src] = m.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        self.sock.sendto(msg.pack(self.enc[src]), ("127.0.0.1", self.port))

    def value(self, name: str, v: float, src=(7, 1)) -> None:
        self.send(m.MAVLink_param_value_message(name.encode(), v, m.MAV_PARAM_TYPE_REAL32, 40, 0), src)

    def serve(self, answer) -> None:
        while True:
            try:
                data, _ = self.sock.recvfrom(65536)
            except BlockingIOError:
                return
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "PARAM_REQUEST_READ" and msg.target_system == 7 and msg.param_index == -1:
                    self.asked[msg.param_id] += 1
                    answer(msg.param_id, self.asked[msg.param_id])


def test_odd_foreign_and_missing_param_values_never_reach_the_values():
    port = free_udp_port()
    link = AutopilotLink(f"udpin:127.0.0.1:{port}")
    peer = Peer(port)
    try:
        peer.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_SURFACE_BOAT, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0, 3))
        wait_for(lambda: link.poll() >= 0 and link.counters["heartbeats"], "the peer's heartbeat", 0.01)

        def answer(name: str, n: int) -> None:
            if name == "RC1_TRIM":
                peer.value(name, math.nan)                  # never a finite value: odd and missing
            elif name == "RC3_TRIM":
                peer.value(name, math.inf if n == 1 else 1480.0)   # a finite one follows on the retry
            elif name == "MOT_THR_MAX":
                peer.value(name, 50.0, src=(7, 154))        # a gimbal's parameter of that name: not the autopilot's
                peer.value(name, 60.0, src=(9, 1))          # another system's
                if n == 1:   # garbage, then 300 zero bytes that complete (and spoil) whatever frame it began
                    peer.sock.sendto(b"\xfd\x09garbage\xfe", ("127.0.0.1", port))
                    peer.sock.sendto(bytes(300), ("127.0.0.1", port))
                if n >= 2:
                    peer.value(name, 100.0)                 # the autopilot answers the retry only
            elif name == "RC1_DZ":
                peer.value(name, 50.0)
            # SERVO1_FUNCTION: never answered
        names = ["RC1_TRIM", "RC1_DZ", "RC3_TRIM", "MOT_THR_MAX", "SERVO1_FUNCTION"]
        read = link.read_params(names, timeout_s=2.0, retry_s=0.3, idle=lambda: peer.serve(answer))
    finally:
        link.close()
        peer.sock.close()
    assert read.values == {"RC1_DZ": 50.0, "RC3_TRIM": 1480.0, "MOT_THR_MAX": 100.0}
    assert read.missing == ["RC1_TRIM", "SERVO1_FUNCTION"]
    assert set(read.odd) == {"RC1_TRIM", "RC3_TRIM"} and math.isnan(read.odd["RC1_TRIM"]) \
        and read.odd["RC3_TRIM"] == math.inf
    assert peer.asked["RC1_TRIM"] >= 2 and peer.asked["SERVO1_FUNCTION"] >= 2 and peer.asked["RC1_DZ"] == 1
    assert link.counters["other_component"] >= 1 and link.counters["foreign"] >= 1 and link.counters["bad_data"] >= 1
    # the daemon then flies ArduPilot's defaults for the missing ones
    s = AutopilotSettings.from_params(read.values, "skid")
    assert (s.steering.trim, s.steering.dead_zone, s.throttle.trim, s.servo1_function) == (1500, 50, 1480, 73)


def test_manual_control_axis_gives_the_pulse_on_any_rc_range():
    """MANUAL_CONTROL: ArduPilot makes pwm = int(min + (max - min) (v + 1000) / 2000) of an axis value v
    (GCS_MAVLINK::manual_override); the axis the link sends for a pulse gives that very pulse back."""
    for lo, hi in ((1000, 2000), (1100, 1900), (800, 2200), (1050, 1980)):
        for pwm in range(lo, hi + 1):
            v = _manual_axis(pwm, lo, hi)
            assert -1000 <= v <= 1000 and int(lo + (hi - lo) * (v + 1000) / 2000.0) == pwm, (lo, hi, pwm, v)
    assert [_manual_axis(p, 1000, 2000) for p in (1000, 1500, 1501, 2000)] == [-1000, 0, 2, 1000]  # 2 (pwm - 1500)
