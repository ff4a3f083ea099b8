"""The parameters a simulated boat exposes over PARAM_REQUEST_LIST / _READ / PARAM_SET.

Names, types and defaults are ArduPilot Rover's where the parameter exists there (SYSID_MYGCS 255,
RC_OVERRIDE_TIME 3 s, MOT_* of libraries/AR_Motors/AP_MotorsUGV.cpp: THR_MIN 0, THR_MAX 100,
SLEWRATE 100 %/s, STR_THR_MIX 0.5, THST_ASYM 1, THST_EXPO 0; RCn_DZ 30 from Rover/radio.cpp;
FRAME_CLASS 2 = Boat; SERVOn_FUNCTION 73/74 = ThrottleLeft/Right for skid steering, 26/70 =
GroundSteering/Throttle for a rudder boat). RC and servo ranges are 1000-1500-2000 as the issue asks.
``SIM_*`` are this simulator's physical thruster limits (N) and thruster lag (s).

Rules: values are floats on the wire (ArduPilot's MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT); a PARAM_SET
outside the range, non-finite, or of a read-only parameter is refused (counted) and answered with the
unchanged PARAM_VALUE; an unknown name is ignored (counted) as ArduPilot does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.mav import mavlink as m

INT8, INT16, REAL32 = m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_INT16, m.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    ptype: int
    lo: float
    hi: float
    read_only: bool = False


def _rc(ch: int) -> list[ParamDef]:
    return [ParamDef(f"RC{ch}_MIN", 1000, INT16, 800, 2200), ParamDef(f"RC{ch}_MAX", 2000, INT16, 800, 2200),
            ParamDef(f"RC{ch}_TRIM", 1500, INT16, 800, 2200), ParamDef(f"RC{ch}_DZ", 30, INT16, 0, 200)]


def _servo(ch: int, function: int) -> list[ParamDef]:
    return [ParamDef(f"SERVO{ch}_FUNCTION", function, INT16, 0, 200, read_only=True),
            ParamDef(f"SERVO{ch}_MIN", 1000, INT16, 800, 2200), ParamDef(f"SERVO{ch}_MAX", 2000, INT16, 800, 2200),
            ParamDef(f"SERVO{ch}_TRIM", 1500, INT16, 800, 2200)]


SKID_FUNCTIONS = (73, 74)     # SERVO1 ThrottleLeft, SERVO3 ThrottleRight
RUDDER_FUNCTIONS = (26, 70)   # SERVO1 GroundSteering, SERVO3 Throttle


def param_table(sysid: int, frame: str, max_forward: float, max_reverse: float, lag: float) -> list[ParamDef]:
    """The ordered definitions for one boat (the order is the PARAM_VALUE index)."""
    f1, f3 = SKID_FUNCTIONS if frame == "skid" else RUDDER_FUNCTIONS
    return [
        ParamDef("SYSID_THISMAV", sysid, INT16, 1, 255, read_only=True),
        ParamDef("SYSID_MYGCS", 255, INT16, 1, 255),
        ParamDef("RC_OVERRIDE_TIME", 3.0, REAL32, -1.0, 120.0),
        ParamDef("FRAME_CLASS", 2, INT8, 0, 10, read_only=True),
        ParamDef("INITIAL_MODE", 0, INT8, 0, 16, read_only=True),
        *_rc(1), *_rc(3),
        *_servo(1, f1), *_servo(3, f3),
        ParamDef("MOT_THR_MIN", 0, INT16, 0, 20),
        ParamDef("MOT_THR_MAX", 100, INT16, 5, 100),
        ParamDef("MOT_SLEWRATE", 100, INT16, 0, 1000),
        ParamDef("MOT_STR_THR_MIX", 0.5, REAL32, 0.2, 1.0),
        ParamDef("MOT_THST_ASYM", 1.0, REAL32, 1.0, 10.0),
        ParamDef("MOT_THST_EXPO", 0.0, REAL32, -1.0, 1.0),
        ParamDef("MOT_SAFE_DISARM", 0, INT8, 0, 1),
        ParamDef("SIM_THRUST_FWD", max_forward, REAL32, 1e-3, 1e6),
        ParamDef("SIM_THRUST_REV", max_reverse, REAL32, 1e-3, 1e6),
        ParamDef("SIM_THR_TC", lag, REAL32, 0.0, 10.0),
    ]


class Params:
    """One boat's parameter values; ``set`` enforces the rules of the module docstring."""

    def __init__(self, defs: list[ParamDef]):
        self.defs = defs
        self.index = {d.name: i for i, d in enumerate(defs)}
        self.values = {d.name: float(d.default) for d in defs}
        self.version = 0  # bumped on every accepted change, so users can cache derived values

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def __len__(self) -> int:
        return len(self.defs)

    def set(self, name: str, value: float) -> str:
        """'ok', 'unknown' or 'refused'."""
        i = self.index.get(name)
        if i is None:
            return "unknown"
        d = self.defs[i]
        if d.read_only or not math.isfinite(value) or not (d.lo <= value <= d.hi):
            return "refused"
        if d.ptype != REAL32:
            value = float(round(value))
        self.values[name] = float(value)
        self.version += 1
        return "ok"

    def value_msg(self, mav: m.MAVLink, name: str) -> m.MAVLink_message:
        d = self.defs[self.index[name]]
        return mav.param_value_encode(name.encode(), self.values[name], d.ptype, len(self.defs), self.index[name])
