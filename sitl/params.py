"""The parameters a simulated boat exposes over PARAM_REQUEST_LIST / _READ / PARAM_SET.

ArduPilot Rover's (names, types, defaults, ranges) come from the one table of ``usvctl.core.ardupilot_params``
(SYSID_MYGCS 255, RC_OVERRIDE_TIME 3 s, FRAME_CLASS 2 = Boat, RCn_* 1000-1500-2000 with RCn_DZ 30, SERVOn_* and
SERVOn_FUNCTION 73/74 (skid) or 26/70 (rudder), MOT_* of AP_MotorsUGV), the daemon's model of its autopilot
too; SYSID_THISMAV is the boat's sysid. ``SIM_*`` are this simulator's physical thruster limits (N) and
thruster lag (s).

Rules: values are floats on the wire (ArduPilot's MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT); a PARAM_SET
outside the range, non-finite, or of a read-only parameter is refused (counted) and answered with the
unchanged PARAM_VALUE; an unknown name is ignored (counted) as ArduPilot does. The fleet file's ``autopilot:``
block sets start values (``Params.configure``), read-only ones included: a boat with FRAME_CLASS 1 or another
SERVOn_FUNCTION, the way a misconfigured autopilot boots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.mav import mavlink as m
from usvctl.core.ardupilot_params import rover_params

INT8, INT16, REAL32 = m.MAV_PARAM_TYPE_INT8, m.MAV_PARAM_TYPE_INT16, m.MAV_PARAM_TYPE_REAL32
PTYPES = {"INT8": INT8, "INT16": INT16, "REAL32": REAL32}


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    ptype: int
    lo: float
    hi: float
    read_only: bool = False


def param_table(sysid: int, frame: str, max_forward: float, max_reverse: float, lag: float) -> list[ParamDef]:
    """The ordered definitions for one boat (the order is the PARAM_VALUE index)."""
    return [
        ParamDef("SYSID_THISMAV", sysid, INT16, 1, 255, read_only=True),
        *(ParamDef(p.name, p.default, PTYPES[p.ptype], p.lo, p.hi, p.read_only) for p in rover_params(frame)),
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
        """A PARAM_SET: 'ok', 'unknown' or 'refused' (read-only, non-finite or out of range)."""
        return self._store(name, value, read_only_too=False)

    def configure(self, name: str, value: float) -> None:
        """A start value (the fleet file's ``autopilot:``): any parameter of the table, read-only ones included,
        within its range; ValueError otherwise (the schema has already said so, naming the file's field)."""
        status = self._store(name, value, read_only_too=True)
        if status == "unknown":
            raise ValueError(f"{name}: no such parameter")
        if status == "refused":
            d = self.defs[self.index[name]]
            raise ValueError(f"{name}: {value} is outside {d.lo:g}..{d.hi:g}")

    def _store(self, name: str, value: float, read_only_too: bool) -> str:
        i = self.index.get(name)
        if i is None:
            return "unknown"
        d = self.defs[i]
        if (d.read_only and not read_only_too) or not math.isfinite(value) or not (d.lo <= value <= d.hi):
            return "refused"
        self.values[name] = float(value) if d.ptype == REAL32 else float(round(value))
        self.version += 1
        return "ok"

    def value_msg(self, mav: m.MAVLink, name: str) -> m.MAVLink_message:
        d = self.defs[self.index[name]]
        return mav.param_value_encode(name.encode(), self.values[name], d.ptype, len(self.defs), self.index[name])
