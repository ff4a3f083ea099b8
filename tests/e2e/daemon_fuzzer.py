"""Fuzzing a running daemon (issue 10, item 5): ``usvctl run`` as a real process, this module as its autopilot
(MAVLink over TCP, pymavlink) and as its neighbour on the bus (Zenoh on 127.0.0.1, multicast scouting off), both
streams full of mutants. Used by tests/e2e/test_daemon_fuzz.py (a short run) and benchmarks/fuzz_daemon.py (1e6
frames and 1e5 payloads).

- MAVLink: a boat's valid telemetry at 20 Hz (HEARTBEAT and SYSTEM_TIME once a second, as ArduPilot sends them
  when asked), and between its frames the mutants of every class of tests/links/test_autopilot_fuzz.py
  (``make_mutant``: bit flips in header, payload and CRC, truncated, extended, wrong ids, other systems and
  components, out-of-range values with a valid CRC, garbage between frames, split and batched frames), with no
  flush between them: a cut frame eats into the next one, as on a noisy radio. A reference parser (pymavlink's,
  robust, as the daemon's link) reads the same byte stream, and every item it yields must be counted once, in
  the daemon's ``bad_data``, ``foreign`` or ``messages``.
- Zenoh: the neighbour's valid states at 20 Hz, and between them the structured mutants of every class of
  tests/links/test_links_codec.py (``mutants``: bits and bytes of every field, non-finite and huge values, cut and
  extended payloads, swapped fields, stamps and sequences out of order, another boat or fleet, reserved flags),
  all on the neighbour's key: every payload must be counted once, in ``received`` or one ``dropped_*``.

At the end both streams stop for a moment (heartbeats only, each counted) and the daemon's status must come to
the reference's counts, no more (over-counting fails at once) and no less (within the deadline). Throughout, the
daemon must stay alive and keep publishing its status.
"""

from __future__ import annotations

import json
import math
import os
import random
import socket
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml
import zenoh

HERE = Path(__file__).resolve().parent
for p in (HERE.parent, HERE.parent / "links"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

import test_autopilot_fuzz as mavfuzz  # noqa: E402
import test_links_codec as codecfuzz  # noqa: E402
from usvctl.core.bus_messages import alive_key, state_key, status_key  # noqa: E402
from usvctl.core.frames import geodetic_from_local  # noqa: E402
from usvctl.core.state_codec import NeighbourState, decode, encode  # noqa: E402
from usvctl.service.fleet_up import free_ports  # noqa: E402

FLEET = "alpha"   # the codec fuzz's fleet tag (test_links_codec.TAG), so that its mutants are this fleet's
EPOCH = 1_767_225_600   # the autopilot's Unix time at boot: the mutants' SYSTEM_TIME (mavfuzz.Autopilot) use it too
ORIGIN = (-35.363262, 149.165237, 584.0)
BUS_COUNTERS = ("received", "dropped_malformed", "dropped_version", "dropped_foreign", "dropped_old", "dropped_skew")
# every payload is counted in one of these: the above, or a state no boat can be in (core.neighbours), which the
# mutants seldom make (a bit flip that leaves a decodable state over 50 m/s that also passes the order checks)
BUS_COUNTED = BUS_COUNTERS + ("dropped_implausible",)
MAV_COUNTERS = ("bad_data", "foreign", "messages")
RATE_HZ = 20.0


def fleet_doc(zport: int, mav_port: int) -> dict:
    """A virtual leader 1 (played here on the bus) and boat 2, the daemon under test, on loopback."""
    return {"name": "fuzz", "fleet": FLEET, "duration": 3600, "start": float(EPOCH),
            "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": ORIGIN[2]},
            "daemon": {"rate_hz": RATE_HZ, "wait_for_neighbours_s": 0},
            "zenoh": {"mode": "peer", "lease_s": 2.0},
            "boats": [{"id": 1, "law": "virtual",
                       "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
                      {"id": 2, "law": "lpsi", "neighbours": [1], "mavlink": f"tcp:127.0.0.1:{mav_port}",
                       "zenoh": {"listen": [f"tcp/127.0.0.1:{zport}"]}}],
            "shapes": {"line": {2: {"l": 6.0, "psi_deg": 180.0}}}, "schedule": [{"at": 0, "shape": "line"}]}


@dataclass
class Result:
    frames: Counter = field(default_factory=Counter)      # mutants sent, per class
    payloads: Counter = field(default_factory=Counter)    # Zenoh mutants sent, per class
    ref: Counter = field(default_factory=Counter)         # what the reference parser says the daemon must count
    bus_expected: int = 0                                 # payloads the daemon must count (valid ones too)
    status: dict = field(default_factory=dict)            # the daemon's status that matched
    before: dict = field(default_factory=dict)            # its status when the flood began (flying)
    statuses: int = 0                                     # statuses heard during the run
    wall_s: float = 0.0
    recovered_s: float = math.nan                         # from sound data again to the daemon on its own law
    after: dict = field(default_factory=dict)             # its status then
    bytes_sent: int = 0


class _Reference:
    """pymavlink's robust parser over the bytes sent, counting as the daemon's link must (classify)."""

    def __init__(self):
        self.parser = mav.MAVLink(None, srcSystem=0, srcComponent=0)
        self.parser.robust_parsing = True
        self.counts = Counter()

    def feed(self, data: bytes) -> None:
        while True:
            try:
                msg = self.parser.parse_char(data)
            except Exception:  # noqa: BLE001 - as the link: whatever pymavlink raises is bad data
                msg = "error"
            data = b""
            if msg is None:
                return
            for key in mavfuzz.classify(msg):
                if key in MAV_COUNTERS:
                    self.counts[key] += 1


def run(tmp: Path, n_frames: int, n_payloads: int, seed: int = 1, frames_per_tick: int | None = None,
        deadline_s: float = 30.0, progress=None) -> Result:
    """Fly the daemon under both floods until ``n_frames`` MAVLink mutants and ``n_payloads`` Zenoh mutants are
    sent (spread over the same ticks), then wait for its counts. AssertionError if the daemon dies, goes quiet,
    over-counts, or does not come to the counts within ``deadline_s`` of the end."""
    rng = random.Random(seed)
    zport, = free_ports(1)
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    doc = fleet_doc(zport, srv.getsockname()[1])
    fleet_file = tmp / "fleet.yaml"
    fleet_file.write_text(yaml.safe_dump(doc, sort_keys=False))
    log = open(tmp / "boat2.log", "w")
    daemon = subprocess.Popen([sys.executable, "-m", "usvctl", "run", "--fleet", str(fleet_file), "--boat", "2"],
                              stdout=log, stderr=subprocess.STDOUT)
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{zport}"]))
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("scouting/multicast/enabled", "false")
    res, ref = Result(), _Reference()
    session = statuses = conn = token = None
    try:
        srv.settimeout(30.0)
        conn, _ = srv.accept()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)
        session = zenoh.open(cfg)
        statuses = session.declare_subscriber(status_key(FLEET, 2), zenoh.handlers.RingChannel(64))
        pub = session.declare_publisher(state_key(FLEET, 1), congestion_control=zenoh.CongestionControl.BLOCK)
        token = session.liveliness().declare_token(alive_key(FLEET, 1))   # the leader is alive (its states fresh)
        t_end = time.monotonic() + 30.0
        while not pub.matching_status.matching:
            assert time.monotonic() < t_end and daemon.poll() is None, "the daemon's subscription never appeared"
            time.sleep(0.01)
        tx = mav.MAVLink(None, srcSystem=mavfuzz.TARGET, srcComponent=mavfuzz.COMP)
        frames, ap = mavfuzz.Frames(), mavfuzz.Autopilot(rng)
        order = [c for c in mavfuzz.CLASSES if c != "burst"]
        ticks = max(1, math.ceil(n_frames / frames_per_tick)) if frames_per_tick else max(1, n_frames // 50)
        per_tick, z_per_tick = n_frames / ticks, n_payloads / ticks
        t0 = time.time()
        boot0 = time.monotonic()
        latest: dict = {}

        def send(data: bytes) -> None:
            ref.feed(data)
            res.bytes_sent += len(data)
            view = memoryview(data)
            while view:
                try:
                    k = conn.send(view)
                    view = view[k:]
                except BlockingIOError:
                    drain()
                    time.sleep(0.0005)

        def drain() -> None:
            try:
                while conn.recv(65536):
                    pass
            except BlockingIOError:
                pass
            while (s := statuses.try_recv()) is not None:
                res.statuses += 1
                latest.clear()
                latest.update(json.loads(s.payload.to_bytes()))

        def boot_ms() -> int:
            return int((time.monotonic() - boot0) * 1000) + 1000

        def telemetry(k: int, heartbeat_only: bool = False) -> bytes:
            """The boat's valid telemetry of tick k, on the clock EPOCH + boot (a boat 6 m behind the leader)."""
            ms = boot_ms()
            msgs = []
            if heartbeat_only or k % int(RATE_HZ) == 0:
                msgs += [tx.heartbeat_encode(mav.MAV_TYPE_SURFACE_BOAT, mav.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav.MAV_MODE_FLAG_SAFETY_ARMED,
                                             0, mav.MAV_STATE_ACTIVE)]
                if not heartbeat_only:
                    msgs.append(tx.system_time_encode(EPOCH * 1_000_000 + ms * 1000, ms))
            if not heartbeat_only:
                lat, lon, _ = geodetic_from_local(ms * 1e-3 - 6.0, 0.0, 0.0, ORIGIN)
                msgs += [tx.attitude_encode(ms, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0),
                         tx.global_position_int_encode(ms, int(lat * 1e7), int(lon * 1e7), 584000, 0, 0, 100, 0, 9000)]
            return b"".join(bytes(m.pack(tx)) for m in msgs)

        def leader_state(k: int) -> bytes:
            """The leader's valid state on the same clock: on its line at 1 m/s from the schedule's t = 0."""
            t = boot_ms() * 1e-3
            return encode(NeighbourState(1, 0, k, EPOCH + t, t, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, True),
                          codecfuzz.TAG)

        # warm-up: valid telemetry and leader states only (counted too), until the daemon flies
        k = 0
        while not (latest.get("mode") == "running" and latest.get("ticks", 0) > 0):
            assert time.monotonic() < t_end + 30.0 and daemon.poll() is None, ("the daemon never flew", latest)
            send(telemetry(k))
            pub.put(leader_state(k))
            res.bus_expected += 1
            k += 1
            drain()
            time.sleep(1.0 / RATE_HZ)
        res.before = dict(latest)

        sent_frames = sent_payloads = 0
        seq = k
        for i in range(ticks):
            tick_at = time.monotonic()
            assert daemon.poll() is None, f"the daemon died (status {daemon.returncode}) after {sent_frames} mutants"
            seq += 1
            data = [telemetry(seq)]
            ap.t_ms = boot_ms()   # the mutants' telemetry near the boat's clock (their SYSTEM_TIME: EPOCH too)
            while sent_frames < round((i + 1) * per_tick):
                cls = order[sent_frames % len(order)]
                _, datagrams, _ = mavfuzz.make_mutant(cls, rng, frames, ap)
                data.append(b"".join(datagrams))
                res.frames[cls] += 1
                sent_frames += 1
            send(b"".join(data))
            payload = leader_state(seq)
            pub.put(payload)
            res.bus_expected += 1
            valid = decode(payload, codecfuzz.TAG)
            prev = replace(valid, seq=seq - 1, stamp=valid.stamp - 1.0 / RATE_HZ)
            batch = [(c, m) for c, m, _ in codecfuzz.mutants(payload, prev, rng)]
            rng.shuffle(batch)
            while sent_payloads < round((i + 1) * z_per_tick):
                c, m = batch[sent_payloads % len(batch)]
                pub.put(m)
                res.payloads[c] += 1
                res.bus_expected += 1
                sent_payloads += 1
            drain()
            if progress is not None and i % 100 == 0:
                progress(sent_frames, sent_payloads, latest)
            time.sleep(max(0.0, tick_at + 1.0 / RATE_HZ - time.monotonic()))
        res.wall_s = time.time() - t0
        # the end: heartbeats only (each counted by the reference too) until the status comes to the counts
        want_statuses = res.statuses
        until = time.monotonic() + deadline_s
        next_beat = 0.0
        while True:
            assert daemon.poll() is None, f"the daemon died (status {daemon.returncode}) at the end"
            drain()
            got_mav = {k: latest.get("autopilot", {}).get(k, 0) for k in MAV_COUNTERS}
            got_bus = sum(latest.get("bus", {}).get(k, 0) for k in BUS_COUNTED)
            assert sum(got_mav.values()) <= sum(ref.counts.values()), ("over-counted MAVLink", got_mav, ref.counts)
            assert got_bus <= res.bus_expected, ("over-counted payloads", got_bus, res.bus_expected)
            if res.statuses > want_statuses and got_mav == {k: ref.counts[k] for k in MAV_COUNTERS} \
                    and got_bus == res.bus_expected:
                res.status, res.ref = dict(latest), Counter(ref.counts)
                break
            assert time.monotonic() < until, (f"the daemon's counts never came to the reference's within "
                                              f"{deadline_s:g} s", got_mav, dict(ref.counts), got_bus,
                                              res.bus_expected)
            if time.monotonic() >= next_beat:
                next_beat = time.monotonic() + 0.5
                send(telemetry(0, heartbeat_only=True))
            time.sleep(0.01)
        # sound data again: the daemon flies its own law with no operator action (a mutant state stamped up to
        # the bus's clock window ahead keeps the leader's real ones "old" until their stamps pass it)
        t_sound = time.monotonic()
        until = t_sound + deadline_s
        ticks = res.status.get("ticks", 0)
        while not (latest.get("failsafe") == "none" and latest.get("ticks", 0) > ticks
                   and all(e is not None and math.isfinite(e) for e in latest.get("errors", [None]))):
            assert daemon.poll() is None, f"the daemon died (status {daemon.returncode}) after the fuzz"
            assert time.monotonic() < until, ("the daemon did not fly its own law again", latest)
            seq += 1
            send(telemetry(seq))
            pub.put(leader_state(seq))
            drain()
            time.sleep(1.0 / RATE_HZ)
        res.recovered_s = time.monotonic() - t_sound
        res.after = dict(latest)
        return res
    finally:
        for c in (conn, srv):
            if c is not None:
                c.close()
        if token is not None:
            token.undeclare()
        if session is not None:
            session.close()
        if daemon.poll() is None:
            daemon.terminate()
            daemon.wait(15)
        log.close()
