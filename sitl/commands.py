"""Incoming MAVLink for one boat, handled the way ArduPilot Rover's GCS_MAVLink does.

- Routing (libraries/GCS_MAVLink/MAVLink_routing.cpp): a message with a target_system that is neither
  this boat nor 0 (broadcast) is not for us: ignored, counted ``other_sysid``.
- COMMAND_LONG / COMMAND_INT: MAV_CMD_COMPONENT_ARM_DISARM (param1 1 arm, 0 disarm),
  MAV_CMD_DO_SET_MODE (param1 needs MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 = Rover mode number),
  MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_GET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE,
  MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES; every command gets a COMMAND_ACK, others UNSUPPORTED.
- SET_MODE: as DO_SET_MODE; ArduPilot acks it with COMMAND_ACK whose command is the *message* id 11.
- RC_CHANNELS_OVERRIDE (GCS_Common.cpp ``handle_rc_channels_override``): only from the sysid in
  SYSID_MYGCS (else counted ``rc_not_mygcs``); channels 1-8: 65535 = ignore, 0 = release; channels
  9-18: 0 and 65535 = ignore, 65534 = release. A value outside 800-2200 us is ignored and counted
  ``pwm_out_of_range`` (ArduPilot would pass it on and constrain it later; a simulator should say so).
- MANUAL_CONTROL (Rover/GCS_Mavlink.cpp ``handle_manual_control_axes``): y -> steering channel, z ->
  throttle channel, ``manual_override``: pwm = RC_MIN + (RC_MAX - RC_MIN) (v + 1000) / 2000; INT16_MAX
  releases the axis; |v| > 1000 is ignored and counted. Same SYSID_MYGCS rule.
- PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET (see sitl.params), REQUEST_DATA_STREAM.
- MAVLink 2 signing (sitl.signing, GCS_Signing.cpp): once the boat has a key, a frame that is not signed with
  it, or whose timestamp does not move its stream on, is refused before anything else looks at it (counted by
  class); SETUP_SIGNING installs a key (or, all zero, removes it), taken under the same rule.
"""

from __future__ import annotations

import math

from sitl import autopilot as apm
from sitl.counters import Counters
from sitl.mav import mavlink as m
from sitl.telemetry import NAME_OF_ID, STREAMED

PWM_LO, PWM_HI = 800, 2200
UINT16_MAX, INT16_MAX = 65535, 32767


def _for_us(msg, sysid: int) -> bool:
    target = getattr(msg, "target_system", 0)
    return target in (0, sysid)


def _ack(boat, command: int, result: int, msg) -> None:
    boat.send(boat.mav.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def _int_param(value: float) -> int | None:
    return int(value) if math.isfinite(value) and abs(value) < 2 ** 31 else None


def _command(boat, cmd: int, p: list[float], msg, c: Counters, now_us: int) -> None:
    ap: apm.Autopilot = boat.ap
    A = m.MAV_RESULT_ACCEPTED
    if cmd == m.MAV_CMD_COMPONENT_ARM_DISARM:
        if p[0] == 1.0:
            _ack(boat, cmd, A if ap.arm(True) else m.MAV_RESULT_FAILED, msg)
        elif p[0] == 0.0:
            _ack(boat, cmd, A if ap.arm(False) else m.MAV_RESULT_FAILED, msg)
        else:
            c["bad_field"] += 1
            _ack(boat, cmd, m.MAV_RESULT_UNSUPPORTED, msg)
    elif cmd == m.MAV_CMD_DO_SET_MODE:
        base, custom = _int_param(p[0]), _int_param(p[1])
        if base is None or custom is None or not (base & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            c["bad_field"] += 1
            _ack(boat, cmd, m.MAV_RESULT_UNSUPPORTED, msg)
        else:
            _ack(boat, cmd, A if ap.set_mode(custom) else m.MAV_RESULT_FAILED, msg)
    elif cmd == m.MAV_CMD_SET_MESSAGE_INTERVAL:
        mid, iv = _int_param(p[0]), _int_param(p[1])
        name = NAME_OF_ID.get(mid)
        if name not in STREAMED or iv is None:
            c["bad_field"] += 1
            _ack(boat, cmd, m.MAV_RESULT_FAILED, msg)
        else:
            boat.streams.set_interval(name, iv, now_us)
            _ack(boat, cmd, A, msg)
    elif cmd == m.MAV_CMD_GET_MESSAGE_INTERVAL:
        mid = _int_param(p[0])
        name = NAME_OF_ID.get(mid)
        if name not in STREAMED:
            _ack(boat, cmd, m.MAV_RESULT_FAILED, msg)
        else:
            _ack(boat, cmd, A, msg)
            boat.send(boat.mav.message_interval_encode(mid, boat.streams.interval_of(name)))
    elif cmd == m.MAV_CMD_REQUEST_MESSAGE:
        mid = _int_param(p[0])
        name = NAME_OF_ID.get(mid)
        if name is None:
            c["bad_field"] += 1
            _ack(boat, cmd, m.MAV_RESULT_UNSUPPORTED, msg)
        else:
            _ack(boat, cmd, A, msg)
            boat.streams.once.append(name)
    elif cmd == m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        _ack(boat, cmd, A, msg)
        boat.streams.once.append("AUTOPILOT_VERSION")
    else:
        c["unsupported_cmd"] += 1
        _ack(boat, cmd, m.MAV_RESULT_UNSUPPORTED, msg)


def _rc_override(boat, msg, c: Counters, now_us: int) -> None:
    ap: apm.Autopilot = boat.ap
    values = [getattr(msg, f"chan{i}_raw", 0) for i in range(1, 19)]
    for i, v in enumerate(values):
        ch = i + 1
        if i < 8:
            if v == UINT16_MAX:
                continue
        else:
            if v in (0, UINT16_MAX):
                continue
            if v == UINT16_MAX - 1:
                v = 0
        if v != 0 and not PWM_LO <= v <= PWM_HI:
            c["pwm_out_of_range"] += 1
            continue
        ap.set_override(ch, v, now_us)


def _manual_control(boat, msg, c: Counters, now_us: int) -> None:
    ap: apm.Autopilot = boat.ap
    p = boat.params
    for ch, value in ((1, msg.y), (3, msg.z)):
        if value == INT16_MAX:
            ap.set_override(ch, 0, now_us)
            continue
        if not -1000 <= value <= 1000:
            c["pwm_out_of_range"] += 1
            continue
        lo, hi = int(p[f"RC{ch}_MIN"]), int(p[f"RC{ch}_MAX"])
        ap.set_override(ch, int(lo + (hi - lo) * (value + 1000) / 2000.0), now_us)


def _param(boat, msg, kind: str, c: Counters) -> None:
    params = boat.params
    if kind == "PARAM_REQUEST_LIST":
        for d in params.defs:
            boat.send(params.value_msg(boat.mav, d.name))
        return
    if kind == "PARAM_REQUEST_READ":
        idx = msg.param_index
        if 0 <= idx < len(params):
            name = params.defs[idx].name
        else:
            name = _param_name(msg.param_id)
            if name not in params.index:
                c["param_unknown"] += 1
                return
        boat.send(params.value_msg(boat.mav, name))
        return
    name = _param_name(msg.param_id)
    result = params.set(name, float(msg.param_value))
    if result == "unknown":
        c["param_unknown"] += 1
        return
    if result == "refused":
        c["param_refused"] += 1
    else:
        boat.on_param_change(name)
    boat.send(params.value_msg(boat.mav, name))


def handle(boat, msg, now_us: int, c: Counters) -> bool:
    """Apply one parsed message to boat (a ``sitl.sim.Boat``); never raises for bad content. True if the boat
    took the frame (a message of the dialect that passed the signing check), whatever it then did with it."""
    if not _admitted(boat, msg, c):
        return False
    c["rx_msgs"] += 1
    _dispatch(boat, msg, msg.get_type(), now_us, c)
    return True


def _admitted(boat, msg, c: Counters) -> bool:
    kind = msg.get_type()
    if kind == "BAD_DATA":
        reason = str(getattr(msg, "reason", ""))
        c["unknown_msg" if "unknown MAVLink message ID" in reason else "bad_data"] += 1
        return False
    if kind.startswith("UNKNOWN_"):  # pymavlink's MAVLink_unknown: a valid frame of an id not in the dialect
        c["unknown_msg"] += 1
        return False
    if boat.signing.active:
        verdict = boat.signing.check(msg)
        c[verdict] += 1
        if verdict not in ("signed_ok", "unsigned_allowed"):
            return False
    return True


def _dispatch(boat, msg, kind: str, now_us: int, c: Counters) -> None:
    if not _for_us(msg, boat.sysid):
        c["other_sysid"] += 1
        return
    if kind == "COMMAND_LONG":
        _command(boat, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                     msg.param7], msg, c, now_us)
    elif kind == "COMMAND_INT":
        _command(boat, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                                     msg.z], msg, c, now_us)
    elif kind == "SET_MODE":
        ok = bool(msg.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED) and boat.ap.set_mode(msg.custom_mode)
        _ack(boat, m.MAVLINK_MSG_ID_SET_MODE, m.MAV_RESULT_ACCEPTED if ok else m.MAV_RESULT_FAILED, msg)
    elif kind in ("RC_CHANNELS_OVERRIDE", "MANUAL_CONTROL"):
        if msg.get_srcSystem() != int(boat.params["SYSID_MYGCS"]):
            c["rc_not_mygcs"] += 1
        elif kind == "RC_CHANNELS_OVERRIDE":
            _rc_override(boat, msg, c, now_us)
        else:
            if msg.target != boat.sysid:
                c["other_sysid"] += 1
                return
            _manual_control(boat, msg, c, now_us)
    elif kind in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
        _param(boat, msg, kind, c)
    elif kind == "SETUP_SIGNING":
        key = bytes(msg.secret_key)
        if len(key) != 32:
            c["bad_field"] += 1
            return
        boat.signing.install(key, int(msg.initial_timestamp))
        c["signing_setup"] += 1
    elif kind == "REQUEST_DATA_STREAM":
        rate = msg.req_message_rate if msg.start_stop else 0
        if not boat.streams.set_group_rate(msg.req_stream_id, rate, now_us):
            c["bad_field"] += 1
    else:
        c["ignored_msg"] += 1

