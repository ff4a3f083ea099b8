"""Structured mutation fuzzing of the simulator's MAVLink input, in process: valid MAVLink 2 frames of the
messages a ground station or the daemon sends, mutated by class, through the simulator's own parsing path
(``sitl.link.Links._parse`` with a ``sitl.mav.new_parser`` parser) into ``sitl.commands.handle`` on a real
``sitl.sim.Boat`` of a ``sitl.sim.Simulator`` built from ``fleet_from_flags``. No sockets.

One long-lived boat and one parser (one connection) take every mutant in sequence. After each mutant the
stream gets 300 zero bytes (longer than any MAVLink frame: whatever half frame a mutant left is completed
and rejected) and a sentinel HEARTBEAT, which must come out intact: the parser is in sync again and every
byte of the mutant was looked at. Messages are attributed to the mutant (what its bytes produced) or to
the flush (the all-zero run, the sentinel); handle takes them all, and must never raise.

The oracle for a frame with a valid CRC is ``model``: the rules of ``sitl.commands`` (its docstring, ArduPilot
Rover's GCS_MAVLink) restated on a snapshot of the boat (RC overrides, arming, mode, parameters, stream
intervals) and the replies it must send. Each class also states a priori what must happen (a corrupt frame:
only bad_data / unknown_msg and no effect; a valid one: exactly that frame decoded and its effect; an
out-of-range value: the class's counter), and the test counts the mutants of every class and asserts each
class ran and reached the code it is meant for.
"""

from __future__ import annotations

import copy
import math
import os
import random
import struct
from collections import Counter

from sitl import commands
from sitl.counters import Counters
from sitl.fleet_file import CMAC_HOME, fleet_from_flags
from sitl.link import Links
from sitl.mav import mavlink as m, new_encoder, new_parser
from sitl.sim import Boat, Options, Simulator
from sitl.telemetry import MAX_RATE_HZ, STREAM_GROUPS, STREAMED

SEED = 0x5EED13
ROUNDS = max(1, round(400 * float(os.environ.get("USVCTL_FUZZ_SCALE", "1"))))   # mutants per class
GCS, SENTINEL_SYSID = 255, 77
FLUSH = bytes(300)      # > 280, the longest MAVLink 2 frame (255 payload + 12 header/CRC + 13 signature)
MIN_FRAME = 12
DT_US = 20_000          # simulated time between two mutants

# ---- the rules, restated (sitl/commands.py docstring; ArduPilot Rover) -----------------------------------------
PWM_LO, PWM_HI = 800, 2200
ACCEPTED, FAILED, UNSUPPORTED = m.MAV_RESULT_ACCEPTED, m.MAV_RESULT_FAILED, m.MAV_RESULT_UNSUPPORTED
MODES_FLOWN = (0, 4)                     # MANUAL, HOLD
CUSTOM_FLAG = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
RAW_STREAMS = (m.MAV_DATA_STREAM_RAW_SENSORS, m.MAV_DATA_STREAM_RAW_CONTROLLER)
CMD_ARM, CMD_MODE = m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_CMD_DO_SET_MODE
CMD_SET_IV, CMD_GET_IV = m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAV_CMD_GET_MESSAGE_INTERVAL
CMD_REQ_MSG, CMD_CAPS = m.MAV_CMD_REQUEST_MESSAGE, m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
KNOWN_CMDS = (CMD_ARM, CMD_MODE, CMD_SET_IV, CMD_GET_IV, CMD_REQ_MSG, CMD_CAPS)
ON_REQUEST = ("AUTOPILOT_VERSION", "HOME_POSITION", "GPS_GLOBAL_ORIGIN")
MSG_ID = {n: getattr(m, f"MAVLINK_MSG_ID_{n}") for n in STREAMED + ON_REQUEST}
NAME_OF = {v: k for k, v in MSG_ID.items()}
HANDLED_IDS = (m.MAVLINK_MSG_ID_COMMAND_LONG, m.MAVLINK_MSG_ID_COMMAND_INT, m.MAVLINK_MSG_ID_SET_MODE,
               m.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE, m.MAVLINK_MSG_ID_MANUAL_CONTROL,
               m.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, m.MAVLINK_MSG_ID_PARAM_REQUEST_READ, m.MAVLINK_MSG_ID_PARAM_SET,
               m.MAVLINK_MSG_ID_REQUEST_DATA_STREAM)


def snapshot(boat) -> dict:
    ap, st_ = boat.ap, boat.streams
    return dict(override=list(ap.override), override_t=list(ap.override_t), armed=ap.armed, mode=ap.mode,
                params=dict(boat.params.values), interval=dict(st_.interval), next_due=dict(st_.next_due),
                once=list(st_.once))


def _int(v: float):
    return int(v) if math.isfinite(v) and abs(v) < 2 ** 31 else None


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


def _set_interval(s, name, iv, now, min_iv):
    if iv < 0:
        s["interval"][name] = 0
    else:
        s["interval"][name] = 1_000_000 if iv == 0 else max(iv, min_iv)
        s["next_due"][name] = now


def model(s: dict, msg, now: int, boat) -> tuple[dict, Counter, list]:
    """(snapshot after, counter deltas, replies) that handle(msg) must give from snapshot s, for a message with
    a valid CRC. Replies: ("ACK", command, result), ("PARAM", name, value), ("INTERVAL", id, us)."""
    s, c, out = copy.deepcopy(s), Counter(), []
    kind = msg.get_type()
    if kind.startswith("UNKNOWN_"):
        c["unknown_msg"] += 1
        return s, c, out
    c["rx_msgs"] += 1
    defs = {d.name: d for d in boat.params.defs}
    params = s["params"]
    min_iv = boat.streams.min_interval
    if getattr(msg, "target_system", 0) not in (0, boat.sysid):
        c["other_sysid"] += 1
        return s, c, out
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        cmd = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4] + (
            [msg.param5, msg.param6] if kind == "COMMAND_LONG" else [float(msg.x), float(msg.y)])
        if cmd == CMD_ARM:
            if p[0] in (0.0, 1.0):
                s["armed"] = p[0] == 1.0
                out.append(("ACK", cmd, ACCEPTED))
            else:
                c["bad_field"] += 1
                out.append(("ACK", cmd, UNSUPPORTED))
        elif cmd == CMD_MODE:
            base, custom = _int(p[0]), _int(p[1])
            if base is None or custom is None or not base & CUSTOM_FLAG:
                c["bad_field"] += 1
                out.append(("ACK", cmd, UNSUPPORTED))
            elif custom in MODES_FLOWN:
                s["mode"] = custom
                out.append(("ACK", cmd, ACCEPTED))
            else:
                out.append(("ACK", cmd, FAILED))
        elif cmd == CMD_SET_IV:
            mid, iv = _int(p[0]), _int(p[1])
            if NAME_OF.get(mid) not in STREAMED or iv is None:
                c["bad_field"] += 1
                out.append(("ACK", cmd, FAILED))
            else:
                _set_interval(s, NAME_OF[mid], iv, now, min_iv)
                out.append(("ACK", cmd, ACCEPTED))
        elif cmd == CMD_GET_IV:
            mid = _int(p[0])
            if NAME_OF.get(mid) in STREAMED:
                out.append(("ACK", cmd, ACCEPTED))
                out.append(("INTERVAL", mid, s["interval"][NAME_OF[mid]] or -1))
            else:
                out.append(("ACK", cmd, FAILED))
        elif cmd == CMD_REQ_MSG:
            mid = _int(p[0])
            if mid in NAME_OF:
                out.append(("ACK", cmd, ACCEPTED))
                s["once"].append(NAME_OF[mid])
            else:
                c["bad_field"] += 1
                out.append(("ACK", cmd, UNSUPPORTED))
        elif cmd == CMD_CAPS:
            out.append(("ACK", cmd, ACCEPTED))
            s["once"].append("AUTOPILOT_VERSION")
        else:
            c["unsupported_cmd"] += 1
            out.append(("ACK", cmd, UNSUPPORTED))
    elif kind == "SET_MODE":
        ok = bool(msg.base_mode & CUSTOM_FLAG) and msg.custom_mode in MODES_FLOWN
        if ok:
            s["mode"] = msg.custom_mode
        out.append(("ACK", m.MAVLINK_MSG_ID_SET_MODE, ACCEPTED if ok else FAILED))
    elif kind in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL"):
        if msg.get_srcSystem() != params["SYSID_MYGCS"]:
            c["rc_not_mygcs"] += 1
        elif kind == "RC_CHANNELS_OVERRIDE":
            for ch in range(1, 19):
                v = getattr(msg, f"chan{ch}_raw")
                if ch <= 8 and v == 65535 or ch > 8 and v in (0, 65535):
                    continue                                  # "leave unchanged"
                if ch > 8 and v == 65534:
                    v = 0                                     # release of channels 9-18
                if v != 0 and not PWM_LO <= v <= PWM_HI:
                    c["pwm_out_of_range"] += 1
                    continue
                s["override"][ch - 1], s["override_t"][ch - 1] = v, now
        elif msg.target != boat.sysid:
            c["other_sysid"] += 1
        else:
            for ch, v in ((1, msg.y), (3, msg.z)):
                if v == 32767:
                    s["override"][ch - 1], s["override_t"][ch - 1] = 0, now
                elif not -1000 <= v <= 1000:
                    c["pwm_out_of_range"] += 1
                else:
                    lo, hi = int(params[f"RC{ch}_MIN"]), int(params[f"RC{ch}_MAX"])
                    s["override"][ch - 1], s["override_t"][ch - 1] = int(lo + (hi - lo) * (v + 1000) / 2000.0), now
    elif kind == "PARAM_REQUEST_LIST":
        out.extend(("PARAM", d.name, params[d.name]) for d in boat.params.defs)
    elif kind == "PARAM_REQUEST_READ":
        names = [d.name for d in boat.params.defs]
        name = names[msg.param_index] if 0 <= msg.param_index < len(names) else str(msg.param_id).split("\0")[0]
        if name in defs:
            out.append(("PARAM", name, params[name]))
        else:
            c["param_unknown"] += 1
    elif kind == "PARAM_SET":
        name, v = str(msg.param_id).split("\0")[0], float(msg.param_value)
        d = defs.get(name)
        if d is None:
            c["param_unknown"] += 1
        else:
            if d.read_only or not math.isfinite(v) or not d.lo <= v <= d.hi:
                c["param_refused"] += 1
            else:
                params[name] = v if d.ptype == m.MAV_PARAM_TYPE_REAL32 else float(round(v))
            out.append(("PARAM", name, params[name]))
    elif kind == "REQUEST_DATA_STREAM":
        rate = msg.req_message_rate if msg.start_stop else 0
        sid = msg.req_stream_id
        groups = list(STREAM_GROUPS) if sid == 0 else [sid]
        if all(g in STREAM_GROUPS for g in groups):
            for g in groups:
                for name in STREAM_GROUPS[g]:
                    _set_interval(s, name, -1 if rate <= 0 else int(round(1e6 / min(rate, MAX_RATE_HZ))), now, min_iv)
        elif sid not in RAW_STREAMS:                   # accepted, nothing to stream
            c["bad_field"] += 1
    else:
        c["ignored_msg"] += 1
    return s, c, out


def replies_of(frames: list[bytes]) -> list:
    p = new_parser()
    out = []
    for msg in p.parse_buffer(b"".join(frames)) or []:
        kind = msg.get_type()
        if kind == "COMMAND_ACK":
            out.append(("ACK", msg.command, msg.result))
        elif kind == "PARAM_VALUE":
            out.append(("PARAM", msg.param_id, msg.param_value))
        elif kind == "MESSAGE_INTERVAL":
            out.append(("INTERVAL", msg.message_id, msg.interval_us))
        else:
            out.append((kind,))
    return out


# ---- frames and their surgery --------------------------------------------------------------------------------
class Frames:
    """Valid MAVLink 2 frames from any source sysid (one encoder, one sequence, per source)."""

    def __init__(self):
        self.enc = {}

    def pack(self, msg, src: int = GCS) -> bytes:
        if src not in self.enc:
            self.enc[src] = new_encoder(src, 190)
        mav, sink = self.enc[src]
        mav.send(msg)
        return sink.take()[0]


E = m.MAVLink(None, srcSystem=GCS, srcComponent=190)   # only builds message objects


def reframe(frame: bytes, *, payload: bytes | None = None, msgid: int | None = None) -> bytes:
    """The frame with another payload and / or message id, its length and CRC made valid again."""
    old_len = frame[1]
    payload = frame[10:10 + old_len] if payload is None else payload
    msgid = int.from_bytes(frame[7:10], "little") if msgid is None else msgid
    hdr = bytes([0xFD, len(payload)]) + frame[2:7] + msgid.to_bytes(3, "little")
    extra = m.mavlink_map[msgid].crc_extra if msgid in m.mavlink_map else 0
    crc = m.x25crc(hdr[1:] + payload + bytes([extra])).crc
    return hdr + payload + struct.pack("<H", crc)


def full_payload(frame: bytes) -> bytes:
    """The payload with MAVLink 2's trailing-zero truncation undone (the message's whole wire size)."""
    msgid = int.from_bytes(frame[7:10], "little")
    p = frame[10:10 + frame[1]]
    return p + bytes(m.mavlink_map[msgid].unpacker.size - len(p))


# ---- the base messages (valid) and the mutant classes -----------------------------------------------------------

def new_simulator() -> Simulator:
    return Simulator(fleet_from_flags(1, (*CMAC_HOME, 0.0), 5.0), Options(lockstep=True))


DEFS = new_simulator().boats[0].params.defs
READ_ONLY = [d for d in DEFS if d.read_only]
WRITABLE = [d for d in DEFS if not d.read_only and d.name not in ("SYSID_MYGCS", "RC_OVERRIDE_TIME")]
KINDS = ("rc_override", "manual_control", "arm", "mode", "message_interval", "param_set", "set_mode",
         "request_data_stream")
RC_EDGES = (0, 1, 799, 800, 2200, 2201, 65533, 65534, 65535, 3000, 1000, 1500, 2000)
I16_EDGES = (-32768, -1001, -1000, 0, 1000, 1001, 32766, 32767)
BAD_FLOATS = (math.nan, -math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 2.0 ** 31, -2.0 ** 31 - 256)


def base_message(kind: str, rng: random.Random, target: int = 1):
    if kind == "rc_override":
        ch = [rng.choice([65535, rng.randint(1000, 2000)]) for _ in range(8)]
        ch[0], ch[2] = rng.randint(1000, 2000), rng.randint(1000, 2000)         # steering and throttle set
        ext = [rng.choice([0, 65535, rng.randint(1000, 2000)]) for _ in range(10)]
        return E.rc_channels_override_encode(target, 1, *ch, *ext)
    if kind == "manual_control":
        return E.manual_control_encode(target, rng.randint(-1000, 1000), rng.randint(-1000, 1000),
                                       rng.randint(-1000, 1000), rng.randint(-1000, 1000), rng.randrange(65536))
    if kind == "arm":
        return E.command_long_encode(target, 1, CMD_ARM, 0, float(rng.randint(0, 1)), 0, 0, 0, 0, 0, 0)
    if kind == "mode":
        return E.command_long_encode(target, 1, CMD_MODE, 0, float(CUSTOM_FLAG), float(rng.choice(MODES_FLOWN)),
                                     0, 0, 0, 0, 0)
    if kind == "message_interval":
        return E.command_long_encode(target, 1, CMD_SET_IV, 0, float(MSG_ID[rng.choice(STREAMED)]),
                                     float(rng.choice([-1, 0, rng.randint(1, 2_000_000)])), 0, 0, 0, 0, 0)
    if kind == "param_set":
        d = rng.choice(WRITABLE)
        v = rng.uniform(d.lo, d.hi) if d.ptype == m.MAV_PARAM_TYPE_REAL32 else float(rng.randint(int(d.lo), int(d.hi)))
        return E.param_set_encode(target, 1, d.name.encode(), _f32(v) if d.lo <= _f32(v) <= d.hi else d.lo, d.ptype)
    if kind == "set_mode":
        return E.set_mode_encode(target, CUSTOM_FLAG | rng.choice([0, 128]), rng.choice(MODES_FLOWN))
    if kind == "request_data_stream":
        return E.request_data_stream_encode(target, 1, rng.choice([0] + list(STREAM_GROUPS)), rng.randint(1, 60), 1)
    raise AssertionError(kind)


def _flip(frame: bytes, lo: int, hi: int, rng) -> bytes:
    i = rng.randrange(lo, hi)
    return frame[:i] + bytes([frame[i] ^ (1 << rng.randrange(8))]) + frame[i + 1:]


def _no_magic(rng, n: int) -> bytes:
    return bytes(rng.choice([b for b in range(256) if b not in (0xFD, 0xFE)]) for _ in range(n))


def make_mutant(cls: str, rng, F: Frames) -> tuple[str, bytes, bytes | None]:
    """(base kind, mutant bytes, the one valid frame the mutant must deliver intact, or None)."""
    kind = rng.choice(KINDS)
    if cls == "valid":
        f = F.pack(base_message(kind, rng))
        return kind, f, f
    if cls in ("flip_header", "flip_payload", "flip_crc", "truncate", "extend"):
        f = F.pack(base_message(kind, rng))
        n = f[1]
        if cls == "flip_header":
            return kind, _flip(f, 0, 10, rng), None
        if cls == "flip_payload":
            return kind, _flip(f, 10, 10 + n, rng), None
        if cls == "flip_crc":
            return kind, _flip(f, 10 + n, 12 + n, rng), None
        if cls == "truncate":
            return kind, f[:rng.randrange(1, len(f))], None
        tail = bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
        return kind, f + tail, f
    if cls == "extend_payload":                      # longer than the message: the extra bytes are ignored
        f = F.pack(base_message(kind, rng))
        p = full_payload(f)
        g = reframe(f, payload=(p + bytes(rng.randrange(256) for _ in range(rng.randint(1, 255 - len(p)))))[:255])
        return kind, g, g
    if cls == "truncate_payload":                    # shorter, valid CRC: the missing fields read as zero
        f = F.pack(base_message(kind, rng))
        g = reframe(f, payload=f[10:10 + rng.randrange(f[1])])
        return kind, g, g
    if cls == "wrong_id_unknown":
        f = F.pack(base_message(kind, rng))
        mid = next(i for i in iter(lambda: rng.randrange(1 << 24), None) if i not in m.mavlink_map)
        return kind, reframe(f, msgid=mid), None
    if cls == "wrong_id_known":
        f = F.pack(base_message(kind, rng))
        own = int.from_bytes(f[7:10], "little")
        mid = rng.choice([i for i in (rng.choice(HANDLED_IDS) if rng.random() < 0.5 else rng.choice(list(m.mavlink_map))
                                      for _ in range(3)) if i != own] or [0])
        g = reframe(f, msgid=mid)
        return kind, g, g
    if cls == "pwm_out_of_range":
        kind = "rc_override"
        ch = [rng.choice(RC_EDGES + (rng.randrange(65536),)) for _ in range(18)]
        bad = rng.randrange(18)
        ch[bad] = rng.choice([v for v in RC_EDGES if v not in (0, 65535, 65534) and not PWM_LO <= v <= PWM_HI])
        g = F.pack(E.rc_channels_override_encode(rng.choice([0, 1]), 1, *ch))
        return kind, g, g
    if cls == "manual_out_of_range":
        kind = "manual_control"
        y, z = (rng.choice(I16_EDGES + (rng.randint(-32768, 32767),)) for _ in range(2))
        if -1000 <= y <= 1000 or y == 32767:
            z = rng.choice([-32768, -1001, 1001, 32766, rng.randint(1001, 32766)])
        g = F.pack(E.manual_control_encode(1, 0, y, z, 0, 0))
        return kind, g, g
    if cls == "float_out_of_range":                  # NaN, inf, beyond int32, or not 0 / 1 for arming
        kind = rng.choice(("arm", "mode", "message_interval", "param_set"))
        bad = rng.choice(BAD_FLOATS)
        if kind == "arm":
            msg = E.command_long_encode(1, 1, CMD_ARM, 0, rng.choice([bad, 0.5, 2.0, -1.0]), 0, 0, 0, 0, 0, 0)
        elif kind == "mode":
            p = [float(CUSTOM_FLAG), 4.0]
            p[rng.randrange(2)] = bad
            msg = E.command_long_encode(1, 1, CMD_MODE, 0, *p, 0, 0, 0, 0, 0)
        elif kind == "message_interval":
            p = [float(MSG_ID["ATTITUDE"]), 50_000.0]
            p[rng.randrange(2)] = bad
            msg = E.command_long_encode(1, 1, CMD_SET_IV, 0, *p, 0, 0, 0, 0, 0)
        else:
            d = rng.choice(WRITABLE)
            msg = E.param_set_encode(1, 1, d.name.encode(), rng.choice([bad, d.hi * 2 + 1, d.lo - 1]), d.ptype)
        g = F.pack(msg)
        return kind, g, g
    if cls == "unknown_mode":
        kind = rng.choice(("mode", "set_mode"))
        custom = rng.choice([1, 2, 3, 5, 10, 11, 15, 16, 255, 2 ** 32 - 1, rng.randrange(2 ** 32)])
        flags = rng.choice([CUSTOM_FLAG, CUSTOM_FLAG | 128, 0, 128])
        if custom in MODES_FLOWN:
            flags = 0
        if kind == "mode":
            msg = E.command_long_encode(1, 1, CMD_MODE, 0, float(flags), float(custom), 0, 0, 0, 0, 0)
        else:
            msg = E.set_mode_encode(1, flags, custom)
        g = F.pack(msg)
        return kind, g, g
    if cls == "param_unknown":
        kind = "param_set"
        known = {d.name for d in WRITABLE} | {"SYSID_MYGCS", "RC_OVERRIDE_TIME", "SYSID_THISMAV", "FRAME_CLASS",
                                               "INITIAL_MODE", "SERVO1_FUNCTION", "SERVO3_FUNCTION"}
        while True:
            name = rng.choice([b"NOPE", b"sysid_mygcs", b"RC1_MIN ", b"X" * 16, b"\xff\xfe\x80",
                               bytes(rng.randrange(1, 256) for _ in range(rng.randint(1, 16)))])
            if name.decode("ascii", "replace").split("\0")[0] not in known:
                break
        g = F.pack(E.param_set_encode(1, 1, name, 1.0, 9))
        return kind, g, g
    if cls == "param_refused":
        kind = "param_set"
        if rng.random() < 0.3:
            d = rng.choice(READ_ONLY)
            v = d.default
        else:
            d = rng.choice(WRITABLE)
            v = rng.choice([d.lo - 1.0, d.hi + 1.0, -3e38, 3e38, math.nan, math.inf])
        g = F.pack(E.param_set_encode(1, 1, d.name.encode(), v, d.ptype))
        return kind, g, g
    if cls == "unknown_command":
        kind = "command"
        cmd = rng.choice([c for c in (0, 16, 22, 183, 246, 300, 65535, rng.randrange(65536)) if c not in KNOWN_CMDS])
        g = F.pack(E.command_long_encode(1, 1, cmd, 0, *(rng.uniform(-1e3, 1e3) for _ in range(7))))
        return kind, g, g
    if cls == "bad_stream":
        kind = "request_data_stream"
        sid = rng.choice([s for s in range(256) if s not in STREAM_GROUPS and s not in (0, *RAW_STREAMS)])
        g = F.pack(E.request_data_stream_encode(1, 1, sid, rng.randint(0, 65535), rng.randint(0, 1)))
        return kind, g, g
    if cls == "wrong_target":
        other = rng.choice([2, 42, 254, 255, rng.randint(2, 255)])
        msg = base_message(kind, rng, target=other)
        if kind == "manual_control" and rng.random() < 0.3:
            msg = base_message(kind, rng, target=0)     # MANUAL_CONTROL is never broadcast (Rover)
        g = F.pack(msg)
        return kind, g, g
    if cls == "wrong_source":
        g = F.pack(base_message(kind, rng), src=rng.choice([1, 2, 42, 254, rng.randint(1, 254)]))
        return kind, g, g
    if cls == "garbage_between":
        f = F.pack(base_message(kind, rng))
        return kind, _no_magic(rng, rng.randint(1, 60)) + f + _no_magic(rng, rng.randint(1, 60)), f
    raise AssertionError(cls)


CLASSES = ("valid", "flip_header", "flip_payload", "flip_crc", "truncate", "extend", "extend_payload",
           "truncate_payload", "wrong_id_unknown", "wrong_id_known", "pwm_out_of_range", "manual_out_of_range",
           "float_out_of_range", "unknown_mode", "param_unknown", "param_refused", "unknown_command", "bad_stream",
           "wrong_target", "wrong_source", "garbage_between")
CORRUPT = ("flip_header", "flip_payload", "flip_crc", "truncate", "wrong_id_unknown")


def test_structured_mutants_reach_the_handlers_and_count_right():
    rng = random.Random(SEED)
    sim = new_simulator()
    boat: Boat = sim.boats[0]
    links = Links([], [], Counters())                 # no sockets: only its parsing path is used
    parser = new_parser()
    F = Frames()
    sentinel_src = Frames()
    counts, outcome, targets_hit = Counter(), Counter(), Counter()
    per_class = {cls: Counter() for cls in CLASSES}   # counter totals of each class's mutants
    now = 0
    try:
        order = [c for c in CLASSES for _ in range(ROUNDS)]
        rng.shuffle(order)
        for i, cls in enumerate(order):
            now += DT_US
            kind, data, intact = make_mutant(cls, rng, F)
            where = f"seed {SEED:#x}, mutant {i} ({cls}/{kind}): {data.hex()}"
            counts[cls] += 1
            outcome[cls, kind] += 1
            # the bytes, as one read of a connection, then the flush, then the sentinel
            mine, flush = [], []
            links._parse(parser, data, mine, 0)
            got = []
            links._parse(parser, FLUSH, got, 0)
            for k, msg in got:
                is_zero_run = msg.get_type() == "BAD_DATA" and not any(msg.data)
                (flush if is_zero_run else mine).append((k, msg))
            sentinel = []
            links._parse(parser, sentinel_src.pack(E.heartbeat_encode(6, 8, 0, 0, 0), src=SENTINEL_SYSID), sentinel, 0)
            assert [(x.get_type(), x.get_srcSystem()) for _, x in sentinel] == [("HEARTBEAT", SENTINEL_SYSID)], where
            # every message into handle, the expected outcome from the model
            c = Counters()
            s = s0 = snapshot(boat)
            want_c, want_replies = Counter(), []
            valid_msgs = []
            for _, msg in mine:
                kind_ = msg.get_type()
                if kind_ == "BAD_DATA":
                    want_c["bad_data"] += 1
                else:
                    valid_msgs.append(msg)
                    s, dc, rep = model(s, msg, now, boat)
                    want_c.update(dc)
                    want_replies += rep
                commands.handle(boat, msg, now, c)      # must never raise
            per_class[cls].update(c)
            got_replies = replies_of(boat.sink.take())
            assert snapshot(boat) == s, where
            assert +Counter(c) == +want_c, (where, dict(c), dict(want_c))
            assert got_replies == [(r[0], *r[1:]) for r in want_replies], (where, got_replies, want_replies)
            for _, msg in flush + sentinel:                # the flush's own messages: bad_data and ignored_msg only
                c2 = Counters()
                commands.handle(boat, msg, now, c2)
                assert set(+c2) <= {"bad_data", "rx_msgs", "ignored_msg"}, (where, c2)
            boat.ap.update(now, DT_US / 1e6)               # and the motors take whatever the mutant left
            assert all(math.isfinite(v) for v in boat.ap.actuator_command()), where
            # ---- a priori, per class ----
            if intact is not None:                         # exactly that frame came through, once
                assert [bytes(x.get_msgbuf()) for x in valid_msgs].count(intact) == 1, where
            targets_hit[cls] += check_class(cls, kind, +Counter(c), s0, snapshot(boat), valid_msgs, intact,
                                            want_replies, boat, now, where)
    finally:
        links.close()
    print(f"\nSITL structured mutants (seed {SEED:#x}): {dict(counts)}")
    print("by base kind:", {f"{c}/{k}": n for (c, k), n in sorted(outcome.items())})
    print("reached their target:", dict(targets_hit))
    print("counters per class:", {cls: dict(+per_class[cls]) for cls in CLASSES})
    for cls in CLASSES:                               # every class ran, and every mutant reached its code
        assert counts[cls] == ROUNDS, cls
        assert targets_hit[cls] == ROUNDS, (cls, targets_hit[cls])


EFFECT_COUNTERS = {"other_sysid", "rc_not_mygcs", "bad_field", "pwm_out_of_range", "param_unknown", "param_refused",
                   "unsupported_cmd"}


def check_class(cls, kind, c: Counter, s0: dict, s1: dict, valid_msgs, intact, replies, boat, now, where) -> bool:
    """What the class must do, stated a priori (beyond agreeing with the model); True: the mutant reached
    the code the class is for."""
    if cls in CORRUPT:                                 # nothing valid and no effect from a corrupt frame
        assert c["rx_msgs"] == 0 and s1 == s0 and not replies, (where, c)
        assert all(x.get_type().startswith("UNKNOWN_") for x in valid_msgs), where
        if cls in ("flip_payload", "flip_crc"):        # length intact: one frame, one bad_data
            assert c == {"bad_data": 1}, (where, c)
        if cls == "wrong_id_unknown":                  # no CRC extra to check it with: an unknown message
            assert c == {"unknown_msg": 1}, (where, c)
        return c["bad_data"] + c["unknown_msg"] >= 1   # (a cut or flipped header can read as an unknown id)
    if cls in ("valid", "extend", "extend_payload", "garbage_between") or (
            cls == "wrong_source" and kind not in ("rc_override", "manual_control")):
        assert c["rx_msgs"] == 1 and not set(c) & EFFECT_COUNTERS, (where, c)
        if cls == "garbage_between":                   # one run of garbage before the frame, one after
            assert c["bad_data"] == 2, (where, c)
        if cls == "extend":
            assert c["bad_data"] + c["unknown_msg"] >= 1, (where, c)
        check_effect(boat, next(x for x in valid_msgs if bytes(x.get_msgbuf()) == intact), now, where)
        return True
    if cls == "wrong_source":                          # overrides only from SYSID_MYGCS
        assert c == {"rx_msgs": 1, "rc_not_mygcs": 1} and s1 == s0, (where, c)
        return True
    if cls in ("wrong_id_known", "truncate_payload"):  # a valid frame of whatever it now reads as: the model's
        return c["rx_msgs"] == 1 and not c["bad_data"]
    if cls == "pwm_out_of_range":
        msg = valid_msgs[0]
        for ch in range(1, 19):                        # an out-of-range pulse never becomes an override
            v = getattr(msg, f"chan{ch}_raw")
            if v not in (0, 65534, 65535) and not PWM_LO <= v <= PWM_HI:
                assert s1["override"][ch - 1] == s0["override"][ch - 1], where
        return c["pwm_out_of_range"] >= 1
    if cls == "manual_out_of_range":
        msg = valid_msgs[0]
        for ch, v in ((1, msg.y), (3, msg.z)):
            if v != 32767 and not -1000 <= v <= 1000:
                assert s1["override"][ch - 1] == s0["override"][ch - 1], where
        return c["pwm_out_of_range"] >= 1
    if cls == "unknown_mode":
        assert c["rx_msgs"] == 1 and s1["mode"] == s0["mode"] and len(replies) == 1 and replies[0][2] != ACCEPTED, where
        return True
    # refused outright: the counter of the class, by one, and no effect
    want = {"float_out_of_range": ("bad_field", "param_refused"), "param_unknown": ("param_unknown",),
            "param_refused": ("param_refused",), "unknown_command": ("unsupported_cmd",), "bad_stream": ("bad_field",),
            "wrong_target": ("other_sysid",)}[cls]
    assert set(c) - {"rx_msgs"} <= set(want) and sum(c[k] for k in want) == 1 and s1 == s0, (where, c)
    return True


def check_effect(boat, msg, now: int, where: str) -> None:
    """The effect of a valid message, stated directly on the boat (not through the model)."""
    ap, kind = boat.ap, msg.get_type()
    if kind == "RC_CHANNELS_OVERRIDE":
        for ch in (1, 3):                                  # an accepted override is the autopilot's RC input
            v = getattr(msg, f"chan{ch}_raw")
            if 0 < v < 65535:
                assert ap.rc_in(ch, now) == v, where
    elif kind == "MANUAL_CONTROL":
        for ch, v in ((1, msg.y), (3, msg.z)):
            lo, hi = int(boat.params[f"RC{ch}_MIN"]), int(boat.params[f"RC{ch}_MAX"])
            assert ap.rc_in(ch, now) == int(lo + (hi - lo) * (v + 1000) / 2000.0), where
    elif kind == "COMMAND_LONG" and msg.command == CMD_ARM:
        assert ap.armed == (msg.param1 == 1.0), where
    elif kind == "COMMAND_LONG" and msg.command == CMD_MODE:
        assert ap.mode == int(msg.param2), where
    elif kind == "COMMAND_LONG" and msg.command == CMD_SET_IV:
        iv = int(msg.param2)
        want = 0 if iv < 0 else 1_000_000 if iv == 0 else max(iv, boat.streams.min_interval)
        assert boat.streams.interval[NAME_OF[int(msg.param1)]] == want, where
    elif kind == "SET_MODE":
        assert ap.mode == msg.custom_mode, where
    elif kind == "PARAM_SET":
        d = next(d for d in boat.params.defs if d.name == msg.param_id)
        v = msg.param_value if d.ptype == m.MAV_PARAM_TYPE_REAL32 else float(round(msg.param_value))
        assert boat.params[msg.param_id] == v, where
    elif kind == "REQUEST_DATA_STREAM":
        names = [n for g in (STREAM_GROUPS if msg.req_stream_id == 0 else [msg.req_stream_id])
                 for n in STREAM_GROUPS[g]]
        want = max(int(round(1e6 / min(msg.req_message_rate, MAX_RATE_HZ))), boat.streams.min_interval)
        assert all(boat.streams.interval[n] == want for n in names), where
    else:
        raise AssertionError(f"{where}: no effect check for {kind}")
