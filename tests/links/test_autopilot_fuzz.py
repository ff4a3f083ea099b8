"""Structured mutation fuzzing of the daemon's MAVLink input: ``AutopilotLink.poll()`` over a real UDP socket.

An ``AutopilotLink`` listens on ``udpin:127.0.0.1:<free port>``; a plain UDP socket on 127.0.0.1 sends it valid
MAVLink 2 frames of what an autopilot sends (HEARTBEAT, GLOBAL_POSITION_INT, ATTITUDE, SYSTEM_TIME,
COMMAND_ACK), mutated by class. Each mutant datagram is followed by a flush datagram (300 zero bytes: longer
than any frame, so whatever half frame the mutant left is completed and rejected) and a sentinel frame from
another system; the link is polled until the counters have moved by the expected amount (one generous
overall deadline: the test's, tests/waiting.py; no sleeps), then compared exactly.

Oracles:
- counting: a reference parser (pymavlink's, robust, as the link's) reads the same datagrams; every message
  it yields must be counted in exactly one of bad_data / foreign / messages (heartbeats is a part of
  messages), and ``poll()``'s return must sum to the position and attitude samples of the target;
- a priori per class: a corrupt frame yields no message of a known type (only BAD_DATA, or an unknown id,
  whose CRC cannot be checked); a valid frame comes through exactly once, intact;
- telemetry: ``link.tm`` equals a model that applies only the valid frames of the target system, as the
  adapter documents its units (1e-7 deg, mm, cm/s, centidegrees, ms): never a value of a corrupt frame, of
  another system, or of the flush.

Out-of-range values in a frame with a valid CRC (class ``out_of_range``: lat = 2^31 - 1, i.e. 214.7 deg,
lon = -2^31, hdg 36000..65534, NaN / inf / 1e30 yaw and yawspeed, time_boot_ms = 2^32 - 1, time_unix_usec =
2^64 - 1 or before boot): what the daemon should do, decided here, is to keep such a sample out of the
telemetry (and count it), because the controller would act on it: a latitude beyond +-90 deg or a longitude
beyond +-180 deg puts the boat thousands of km from its slot (full thrust), a non-finite yaw or yaw rate
stalls the measurement, and a time_boot_ms far ahead of the autopilot's clock pins ``tm.boot_s`` (the
adapter keeps the maximum) so that no later position is "fresh" and the daemon stops ticking while the
heartbeat keeps the link alive. The adapter (``usvctl.adapters.mavlink.implausible``) keeps such samples
out and counts them ``implausible``; the fuzz's model below applies the same rules, written here from the
decision (not from the adapter), and ``test_absurd_values_with_a_valid_crc_stay_out_of_the_telemetry`` checks
each field. Position and attitude are taken from the autopilot's component only (another component of the
same system, a companion computer or a gimbal, is counted ``other_component``).
"""

from __future__ import annotations

import math
import os
import random
import socket
import struct
from collections import Counter

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as m  # noqa: E402

from usvctl.adapters.mavlink import AutopilotLink, Telemetry  # noqa: E402
from waiting import wait_for  # noqa: E402

SEED = 0xF00D13
SCALE = float(os.environ.get("USVCTL_FUZZ_SCALE", "1"))   # more (or fewer) mutants: USVCTL_FUZZ_SCALE=10
ROUNDS = max(1, round(300 * SCALE))                         # mutants per class (burst: BURST_ROUNDS)
BURST_ROUNDS = max(1, round(8 * SCALE))
TARGET, COMP = 1, 1      # the autopilot
SENTINEL = (250, 250)    # sysid / compid of the frame after each flush (another system: counted foreign)
FLUSH = bytes(300)
BOAT = m.MAV_TYPE_SURFACE_BOAT
TELEMETRY_KINDS = ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME", "COMMAND_ACK", "RC_CHANNELS")
E = m.MAVLink(None, srcSystem=TARGET, srcComponent=COMP)   # only builds message objects


class Frames:
    """Valid MAVLink 2 frames, one encoder (its own sequence) per (sysid, compid)."""

    def __init__(self):
        self.enc = {}

    def pack(self, msg, src=(TARGET, COMP)) -> bytes:
        if src not in self.enc:
            self.enc[src] = m.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        mav = self.enc[src]
        data = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return bytes(data)


def reframe(frame: bytes, *, payload: bytes | None = None, msgid: int | None = None) -> bytes:
    """The frame with another payload and / or message id, its length and CRC made valid again."""
    payload = frame[10:10 + frame[1]] if payload is None else payload
    msgid = int.from_bytes(frame[7:10], "little") if msgid is None else msgid
    hdr = bytes([0xFD, len(payload)]) + frame[2:7] + msgid.to_bytes(3, "little")
    extra = m.mavlink_map[msgid].crc_extra if msgid in m.mavlink_map else 0
    return hdr + payload + struct.pack("<H", m.x25crc(hdr[1:] + payload + bytes([extra])).crc)


class Autopilot:
    """Plausible telemetry of one boat, with a clock that moves forward."""

    def __init__(self, rng: random.Random):
        self.rng = rng
        self.t_ms = 1000

    def message(self, kind: str):
        r = self.rng
        self.t_ms += r.randint(1, 50)
        if kind == "HEARTBEAT":
            return E.heartbeat_encode(BOAT, m.MAV_AUTOPILOT_ARDUPILOTMEGA, r.choice([0x01, 0x81, 0x41]),
                                      r.choice([0, 4]), m.MAV_STATE_ACTIVE)
        if kind == "GLOBAL_POSITION_INT":
            return E.global_position_int_encode(
                self.t_ms, -353632620 + r.randint(-10 ** 5, 10 ** 5), 1491652370 + r.randint(-10 ** 5, 10 ** 5),
                584000 + r.randint(-999, 999), r.randint(-999, 999), r.randint(-300, 300), r.randint(-300, 300), 0,
                r.choice([r.randrange(36000), 65535]))
        if kind == "ATTITUDE":
            return E.attitude_encode(self.t_ms, r.uniform(-0.1, 0.1), r.uniform(-0.1, 0.1),
                                     r.uniform(-math.pi, math.pi), r.uniform(-0.1, 0.1), r.uniform(-0.1, 0.1),
                                     r.uniform(-1, 1))
        if kind == "SYSTEM_TIME":
            return E.system_time_encode(1_767_225_600_000_000 + self.t_ms * 1000 + r.randint(0, 999), self.t_ms)
        if kind == "COMMAND_ACK":
            return E.command_ack_encode(r.choice([400, 176, 511]), r.randrange(5), 0, 0, 255, 191)
        if kind == "RC_CHANNELS":
            chans = [r.choice([0, 1500, r.randint(1000, 2000), 65535]) for _ in range(18)]
            return E.rc_channels_encode(self.t_ms, 16, *chans, 255)
        raise AssertionError(kind)

    def out_of_range(self):
        """A valid frame whose values no autopilot should send."""
        r = self.rng
        kind = r.choice(("GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME", "HEARTBEAT", "COMMAND_ACK"))
        if kind == "GLOBAL_POSITION_INT":
            v = [self.t_ms, -353632620, 1491652370, 584000, 0, 0, 0, 0, 0]
            i = r.choice([0, 1, 2, 3, 4, 5, 8])
            v[i] = r.choice({0: [0, 2 ** 32 - 1, 2 ** 31], 1: [2 ** 31 - 1, -2 ** 31, 900000001, -900000001],
                             2: [2 ** 31 - 1, -2 ** 31, 1800000001], 3: [2 ** 31 - 1, -2 ** 31],
                             4: [32767, -32768], 5: [32767, -32768], 8: [36000, 40000, 65534]}[i])
            return kind, E.global_position_int_encode(*v)
        if kind == "ATTITUDE":
            v = [self.t_ms, 0.0, 0.0, 0.5, 0.0, 0.0, 0.1]
            i = r.choice([0, 3, 6, 1])
            v[i] = r.choice([2 ** 32 - 1, 0]) if i == 0 else r.choice([math.nan, math.inf, -math.inf, 1e30, -3.4e38])
            return kind, E.attitude_encode(*v)
        if kind == "SYSTEM_TIME":
            return kind, E.system_time_encode(r.choice([2 ** 64 - 1, 1, 10 ** 6, 2 ** 63]),
                                              r.choice([self.t_ms, 2 ** 32 - 1]))
        if kind == "HEARTBEAT":
            return kind, E.heartbeat_encode(r.choice([BOAT, 0, 255]), 255, 0xFF, 2 ** 32 - 1, 255, 255)
        return kind, E.command_ack_encode(65535, 255, 255, -2 ** 31, 0, 0)


def _flip(frame: bytes, lo: int, hi: int, rng) -> bytes:
    i = rng.randrange(lo, hi)
    return frame[:i] + bytes([frame[i] ^ (1 << rng.randrange(8))]) + frame[i + 1:]


def _no_magic(rng, n: int) -> bytes:
    return bytes(rng.choice([b for b in range(256) if b not in (0xFD, 0xFE)]) for _ in range(n))


CLASSES = ("valid", "other_sysid", "other_compid", "flip_header", "flip_payload", "flip_crc", "truncate", "extend",
           "wrong_id_unknown", "wrong_id_known", "out_of_range", "garbage_between", "split", "batch", "burst")
CORRUPT = ("flip_header", "flip_payload", "flip_crc", "truncate", "wrong_id_unknown")


def make_mutant(cls: str, rng, F: Frames, ap: Autopilot) -> tuple[str, list[bytes], list[bytes]]:
    """(base kind, the datagrams, the valid frames they must deliver intact, each once)."""
    kind = rng.choice(TELEMETRY_KINDS)
    f = F.pack(ap.message(kind))
    n = f[1]
    if cls == "valid":
        return kind, [f], [f]
    if cls == "other_sysid":
        g = F.pack(ap.message(kind), src=(rng.choice([2, 42, 255, 0, rng.randint(2, 254)]), rng.choice([1, 191])))
        return kind, [g], [g]
    if cls == "other_compid":                     # the target system, another component (a companion, a gimbal)
        g = F.pack(ap.message(kind), src=(TARGET, rng.choice([154, 191, 240, 0])))
        return kind, [g], [g]
    if cls == "flip_header":
        return kind, [_flip(f, 0, 10, rng)], []
    if cls == "flip_payload":
        return kind, [_flip(f, 10, 10 + n, rng)], []
    if cls == "flip_crc":
        return kind, [_flip(f, 10 + n, 12 + n, rng)], []
    if cls == "truncate":
        return kind, [f[:rng.randrange(1, len(f))]], []
    if cls == "extend":
        return kind, [f + bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))], [f]
    if cls == "wrong_id_unknown":
        mid = next(i for i in iter(lambda: rng.randrange(1 << 24), None) if i not in m.mavlink_map)
        return kind, [reframe(f, msgid=mid)], []
    if cls == "wrong_id_known":                   # valid CRC for the new id: the payload read as another message
        ids = [getattr(m, f"MAVLINK_MSG_ID_{k}") for k in TELEMETRY_KINDS]
        own = int.from_bytes(f[7:10], "little")
        mid = rng.choice([i for i in (rng.choice(ids), rng.choice(list(m.mavlink_map))) if i != own] or [0])
        g = reframe(f, msgid=mid)
        return kind, [g], [g]
    if cls == "out_of_range":
        kind, msg = ap.out_of_range()
        g = F.pack(msg)
        return kind, [g], [g]
    if cls == "garbage_between":
        g = F.pack(ap.message(rng.choice(TELEMETRY_KINDS)))
        return kind, [_no_magic(rng, rng.randint(1, 60)) + f + _no_magic(rng, rng.randint(1, 60)) + g], [f, g]
    if cls == "split":                            # one frame over two datagrams
        i = rng.randrange(1, len(f))
        return kind, [f[:i], f[i:]], [f]
    if cls == "batch":                            # several frames, mixed sources, one datagram
        frames = [F.pack(ap.message(rng.choice(TELEMETRY_KINDS)),
                         src=rng.choice([(TARGET, COMP), (TARGET, COMP), (42, 1), (255, 190)]))
                  for _ in range(rng.randint(2, 6))]
        return kind, [b"".join(frames)], frames
    if cls == "burst":                            # more frames in one datagram than poll() takes at once
        frames = [F.pack(ap.message(rng.choice(("ATTITUDE", "HEARTBEAT", "GLOBAL_POSITION_INT"))))
                  for _ in range(rng.randint(520, 900))]
        return kind, [b"".join(frames)], frames
    raise AssertionError(cls)


# ---- the reference: what the link must make of the same bytes ---------------------------------------------------
def reference_events(parser, datagram: bytes) -> list:
    """Every message pymavlink's parser yields for one datagram, as poll() feeds it."""
    out = []
    try:
        msg = parser.parse_char(datagram)
    except Exception:  # noqa: BLE001
        msg = "error"
    while msg is not None:
        out.append(msg)
        try:
            msg = parser.parse_char(b"")
        except Exception:  # noqa: BLE001
            msg = "error"
    return out


def classify(msg) -> tuple[str, ...]:
    """The counters one message must move: bad_data | foreign | messages (+ heartbeats)."""
    if msg == "error" or msg.get_type() == "BAD_DATA":
        return ("bad_data",)
    if msg.get_srcSystem() != TARGET:
        return ("foreign",)
    if msg.get_type() == "HEARTBEAT" and (msg.get_srcComponent() == COMP or msg.type == BOAT):
        return ("messages", "heartbeats")
    return ("messages",)


def _plausible(tm: Telemetry, msg) -> bool:
    """The decided rules: |lat| <= 90 deg, |lon| <= 180 deg, |vx|, |vy| <= 100 m/s; yaw and yaw rate finite,
    |yaw| <= 2 pi, |yaw rate| <= 20 rad/s; no sample more than 30 s ahead of the newest; Unix time at boot in
    2000..2100."""
    kind = msg.get_type()
    if kind == "SYSTEM_TIME":
        boot_unix = msg.time_unix_usec * 1e-6 - msg.time_boot_ms * 1e-3
        return not msg.time_unix_usec or 946684800.0 <= boot_unix <= 4102444800.0
    if not math.isnan(tm.boot_s) and msg.time_boot_ms * 1e-3 > tm.boot_s + 30.0:
        return False
    if kind == "GLOBAL_POSITION_INT":
        return abs(msg.lat) <= 900_000_000 and abs(msg.lon) <= 1_800_000_000 and max(abs(msg.vx), abs(msg.vy)) <= 10_000
    return (math.isfinite(msg.yaw) and math.isfinite(msg.yawspeed) and abs(msg.yaw) <= 2 * math.pi
            and abs(msg.yawspeed) <= 20.0)


def model(tm: Telemetry, acks: dict, msg) -> int:
    """Apply a valid message of the target to the expected telemetry, in the units the adapter documents;
    returns the position / attitude samples it is (poll()'s count)."""
    kind = msg.get_type()
    if kind in ("GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"):
        if not _plausible(tm, msg) or (kind != "SYSTEM_TIME" and msg.get_srcComponent() != COMP):
            return 0
    if kind == "HEARTBEAT" and (msg.get_srcComponent() == COMP or msg.type == BOAT):
        tm.custom_mode, tm.armed = msg.custom_mode, bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
    elif kind == "GLOBAL_POSITION_INT":
        tm.lat, tm.lon, tm.alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        tm.vn, tm.ve = msg.vx * 0.01, msg.vy * 0.01
        tm.hdg = math.nan if msg.hdg == 65535 else math.radians(msg.hdg * 0.01)
        tm.pos_boot_s = msg.time_boot_ms * 1e-3
        tm.boot_s = max(0.0 if math.isnan(tm.boot_s) else tm.boot_s, tm.pos_boot_s)
        return 1
    elif kind == "ATTITUDE":
        tm.yaw, tm.yawspeed = msg.yaw, msg.yawspeed
        tm.att_boot_s = msg.time_boot_ms * 1e-3
        tm.boot_s = max(0.0 if math.isnan(tm.boot_s) else tm.boot_s, tm.att_boot_s)
        return 1
    elif kind == "SYSTEM_TIME" and msg.time_unix_usec:
        tm.unix_s = msg.time_unix_usec * 1e-6
        tm.unix_at_boot_s = tm.unix_s - msg.time_boot_ms * 1e-3
    elif kind == "COMMAND_ACK":
        acks[msg.command] = msg.result
    elif kind == "RC_CHANNELS" and msg.get_srcComponent() == COMP:
        tm.rc_reports.append((msg.time_boot_ms * 1e-3, msg.chan1_raw, msg.chan3_raw))
    return 0


def same(a: Telemetry, b: Telemetry) -> bool:
    """Field by field, NaN equal to NaN (bit patterns of floats, so a NaN never passes for a number)."""
    for k in vars(a):
        x, y = getattr(a, k), getattr(b, k)
        if isinstance(x, float) or isinstance(y, float):
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


def open_link() -> tuple[AutopilotLink, int]:
    for _ in range(20):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        s.close()
        try:
            return AutopilotLink(f"udpin:127.0.0.1:{port}"), port
        except OSError:
            continue
    raise RuntimeError("no free UDP port")


class Harness:
    """The link, a sender, the reference parser and the expected state; ``send`` waits until counted."""

    def __init__(self):
        self.link, port = open_link()
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.tx.bind(("127.0.0.1", 0))
        self.addr = ("127.0.0.1", port)
        self.ref = m.MAVLink(None, srcSystem=0, srcComponent=0)
        self.ref.robust_parsing = True
        self.want = Counter({"messages": 0, "bad_data": 0, "foreign": 0, "heartbeats": 0, "implausible": 0,
                             "other_component": 0})
        self.fresh_want = self.fresh_got = 0
        self.tm, self.acks = Telemetry(), {}

    def close(self):
        self.tx.close()
        self.link.close()

    def send(self, datagrams: list[bytes], where: str) -> list:
        """Send, then poll until every message of the reference was counted; the reference's messages."""
        events = []
        for d in datagrams:
            self.tx.sendto(d, self.addr)
            events += reference_events(self.ref, d)
        for e in events:
            for k in classify(e):
                self.want[k] += 1
            if e != "error" and e.get_type() != "BAD_DATA" and e.get_srcSystem() == TARGET:
                if e.get_type() in ("GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME"):   # a part of messages
                    if not _plausible(self.tm, e):
                        self.want["implausible"] += 1
                    elif e.get_type() != "SYSTEM_TIME" and e.get_srcComponent() != COMP:
                        self.want["other_component"] += 1
                self.fresh_want += model(self.tm, self.acks, e)
        total = sum(v for k, v in self.want.items() if k in ("messages", "bad_data", "foreign"))
        def counted():
            self.link.wait_readable(0.05)
            self.fresh_got += self.link.poll()
            return sum(v for k, v in self.link.counters.items() if k in ("messages", "bad_data", "foreign")) >= total

        wait_for(counted, f"{where}: every frame counted ({dict(self.want)}, now {self.link.counters})", period=0.0)
        assert self.link.counters == dict(self.want), (where, self.link.counters, dict(self.want))
        assert self.fresh_got == self.fresh_want, (where, self.fresh_got, self.fresh_want)
        return [e for e in events if e != "error"]


def test_structured_mutants_are_counted_once_and_only_valid_frames_reach_the_telemetry():
    rng = random.Random(SEED)
    F, ap = Frames(), Autopilot(rng)
    sentinel_src = Frames()
    h = Harness()
    counts, by_kind, per_class = Counter(), Counter(), {c: Counter() for c in CLASSES}
    try:
        # adoption: corrupt boat heartbeats of another system, a valid one of another type: nobody adopted
        hb9 = E.heartbeat_encode(BOAT, m.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        for i in range(20):
            g = F.pack(hb9, src=(9, 1))
            h.send([_flip(g, 10, len(g), rng), FLUSH], f"adoption {i}")
        h.send([F.pack(E.heartbeat_encode(m.MAV_TYPE_GCS, 8, 0, 0, 0), src=(9, 1))], "gcs heartbeat")
        assert h.link.target_system is None and h.link.counters["bad_data"] >= 20
        h.send([F.pack(ap.message("HEARTBEAT"))], "the boat's heartbeat")   # adopted, and counted as its message
        assert h.link.target_system == TARGET and h.link.counters["heartbeats"] == 1
        assert same(h.link.tm, h.tm)
        order = [c for c in CLASSES for _ in range(BURST_ROUNDS if c == "burst" else ROUNDS)]
        rng.shuffle(order)
        for i, cls in enumerate(order):
            kind, datagrams, intact = make_mutant(cls, rng, F, ap)
            where = f"seed {SEED:#x}, mutant {i} ({cls}/{kind}): {' | '.join(d.hex() for d in datagrams)[:2000]}"
            counts[cls] += 1
            by_kind[cls, kind] += 1
            mine = h.send(datagrams, where)
            rest = h.send([FLUSH, sentinel_src.pack(E.heartbeat_encode(m.MAV_TYPE_GCS, 8, 0, 0, 0), src=SENTINEL)],
                          where + " (flush)")
            # what the flush completed (a half frame of the mutant) belongs to the mutant; then the zero run and
            # the sentinel, which must come out intact: the stream is in sync again
            assert rest and (rest[-1].get_type(), rest[-1].get_srcSystem()) == ("HEARTBEAT", SENTINEL[0]), where
            zero_runs = [e for e in rest[:-1] if e.get_type() == "BAD_DATA" and not any(e.data)]
            assert len(zero_runs) == 1 and rest[-2] is zero_runs[0], where
            mine += rest[:-2]
            for e in mine:
                per_class[cls].update(classify(e))
            valid = [e for e in mine if e.get_type() != "BAD_DATA"]
            frames, want_frames = Counter(bytes(e.get_msgbuf()) for e in valid), Counter(intact)
            assert all(frames[f] == n for f, n in want_frames.items()), where   # each valid frame, as often as sent
            if cls in CORRUPT:                       # nothing of a known type out of a corrupt frame
                assert all(e.get_type().startswith("UNKNOWN_") for e in valid), where
                assert len(mine) >= 1, where
                if cls in ("flip_payload", "flip_crc"):
                    assert len(mine) == 1 and mine[0].get_type() == "BAD_DATA", where
            else:
                assert len(valid) >= len(intact), where
            # the telemetry: exactly the model of the valid frames of the target
            assert same(h.link.tm, h.tm), (where, h.link.tm, h.tm)
            assert h.link.acks == h.acks, where
    finally:
        h.close()
    print(f"\nautopilot link mutants (seed {SEED:#x}): {dict(counts)}")
    print("counter moves per class (mutant's own):", {c: dict(+per_class[c]) for c in CLASSES})
    print("totals:", h.link.counters, "position/attitude samples:", h.fresh_got)
    for cls in CLASSES:
        assert counts[cls] == (BURST_ROUNDS if cls == "burst" else ROUNDS), cls
    # every class reached the counter it is for
    for cls, key in (("valid", "messages"), ("other_sysid", "foreign"), ("other_compid", "messages"),
                     ("flip_payload", "bad_data"), ("flip_crc", "bad_data"), ("truncate", "bad_data"),
                     ("garbage_between", "bad_data"), ("split", "messages"), ("burst", "messages")):
        assert per_class[cls][key] >= counts[cls], (cls, per_class[cls])
    # an id outside the dialect cannot be CRC-checked; pymavlink's MAVLink_unknown has no header (source 0), so
    # the link counts it foreign, whoever sent it
    assert per_class["wrong_id_unknown"] == {"foreign": counts["wrong_id_unknown"]}, per_class["wrong_id_unknown"]
    assert per_class["burst"]["messages"] > 500 * BURST_ROUNDS


# ---- out-of-range values with a valid CRC: what the daemon should do (decided above; not done today) --------------
def _link_with_target():
    h = Harness()
    F = Frames()
    h.send([F.pack(E.heartbeat_encode(BOAT, 3, 0, 0, 0))], "heartbeat")
    assert h.link.target_system == TARGET
    good = [E.global_position_int_encode(1000, -353632620, 1491652370, 584000, 0, 10, -20, 0, 9000),
            E.attitude_encode(1000, 0.0, 0.0, 0.5, 0.0, 0.0, 0.1),
            E.system_time_encode(1_767_225_601_000_000, 1000)]
    for msg in good:
        h.send([F.pack(msg)], "good")
    return h, F


ABSURD = [
    ("lat 2^31-1 (214.7 deg)",
     lambda: E.global_position_int_encode(1020, 2 ** 31 - 1, 1491652370, 584000, 0, 0, 0, 0, 0),
     lambda tm: abs(tm.lat) <= 90),
    ("lon -2^31 (-214.7 deg)",
     lambda: E.global_position_int_encode(1020, -353632620, -2 ** 31, 584000, 0, 0, 0, 0, 0),
     lambda tm: abs(tm.lon) <= 180),
    ("yaw NaN", lambda: E.attitude_encode(1020, 0, 0, math.nan, 0, 0, 0), lambda tm: math.isfinite(tm.yaw)),
    ("yawspeed inf", lambda: E.attitude_encode(1020, 0, 0, 0.5, 0, 0, math.inf),
     lambda tm: math.isfinite(tm.yawspeed)),
    ("time_boot_ms 2^32-1 (49.7 days ahead)",
     lambda: E.attitude_encode(2 ** 32 - 1, 0, 0, 0.5, 0, 0, 0.1), lambda tm: tm.boot_s < 100.0),
    ("time_unix_usec 2^64-1", lambda: E.system_time_encode(2 ** 64 - 1, 1020), lambda tm: tm.unix_at_boot_s < 4e9),
]


@pytest.mark.parametrize("name, make, plausible", ABSURD, ids=[a[0] for a in ABSURD])
def test_absurd_values_with_a_valid_crc_stay_out_of_the_telemetry(name, make, plausible):
    h, F = _link_with_target()
    try:
        h.tx.sendto(F.pack(make()), h.addr)
        def counted():                               # counted somewhere (as messages, and implausible)
            h.link.wait_readable(0.05)
            h.link.poll()
            return sum(v for k, v in h.link.counters.items() if k in ("messages", "bad_data", "foreign")) >= 5

        wait_for(counted, f"the frame counted ({h.link.counters})", period=0.0)
        assert plausible(h.link.tm), (name, h.link.tm)
    finally:
        h.close()


def test_a_frame_from_the_future_does_not_pin_the_clock():
    """One ATTITUDE 49.7 days ahead (time_boot_ms 2^32 - 1) used to pin tm.boot_s (the newest time is kept), so a
    later position was never "fresh" and the daemon's tick condition (``tm.pos_boot_s >= tm.boot_s - 1e-6``,
    usvctl/service/daemon.py) stayed false while heartbeats kept the link up. It is now implausible: the next
    position is fresh."""
    h, F = _link_with_target()
    try:
        h.send([F.pack(E.attitude_encode(2 ** 32 - 1, 0, 0, 0.5, 0, 0, 0.1))], "future attitude")
        h.send([F.pack(E.global_position_int_encode(1040, -353632620, 1491652370, 584000, 0, 0, 0, 0, 0))], "position")
        tm = h.link.tm
        assert h.link.counters["implausible"] == 1
        assert tm.pos_boot_s == 1.04 and tm.pos_boot_s >= tm.boot_s - 1e-6
    finally:
        h.close()

def test_fleet_time_is_unknown_until_the_autopilot_clock_is_heard():
    """After a reconnection the SITL's position stream can arrive before its 1 Hz SYSTEM_TIME; boot seconds
    used to pass for Unix time then, the daemon ticked 1.8e9 s before the fleet and died on a state the codec
    could not pack. Until SYSTEM_TIME maps boot time to Unix time the fleet time is NaN (the daemon waits)."""
    h = Harness()
    F = Frames()
    try:
        h.send([F.pack(E.heartbeat_encode(BOAT, 3, 0, 0, 0))], "heartbeat")
        h.send([F.pack(E.global_position_int_encode(1000, -353632620, 1491652370, 584000, 0, 10, -20, 0, 9000)),
                F.pack(E.attitude_encode(1000, 0.0, 0.0, 0.5, 0.0, 0.0, 0.1))], "position and attitude")
        tm = h.link.tm
        assert tm.complete() and math.isnan(tm.fleet_time())
        h.send([F.pack(E.system_time_encode(1_767_225_601_000_000, 1000))], "clock")
        assert tm.fleet_time() == pytest.approx(1_767_225_601.0, abs=1e-6)
    finally:
        h.close()
