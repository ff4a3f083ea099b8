"""ArduPilot Rover's parameters that shape a boat's commands: names, defaults, types and ranges, in one table.

Three users: the SITL exposes them over MAVLink (``sitl.params``, which adds its own SYSID_THISMAV and
``SIM_*``), a fleet file sets them for the SITL's autopilots (the ``autopilot:`` block, checked by
``usvctl.config.schema``), and the daemon reads them from its autopilot at connect (``usvctl.core.ardupilot_rc``).

Defaults, types and ranges are ArduPilot's @Param documentation: RCn_MIN / MAX / TRIM 800-2200 and RCn_DZ
0-200 (libraries/RC_Channel/RC_Channel.cpp; Rover sets the dead zone of steering and throttle to 30,
Rover/radio.cpp); SERVOn_MIN / MAX / TRIM (libraries/SRV_Channel/SRV_Channel.cpp, 800-2200 here);
SERVOn_FUNCTION 73 / 74 ThrottleLeft / Right for skid steering, 26 / 70 GroundSteering / Throttle for a rudder
boat; MOT_* (libraries/AR_Motors/AP_MotorsUGV.cpp ``var_info``); FRAME_CLASS 2 = Boat, INITIAL_MODE,
SYSID_MYGCS (Rover/Parameters.cpp); RC_OVERRIDE_TIME (libraries/RC_Channel/RC_Channels_VarInfo.h). RC and
servo ranges default to 1000-1500-2000. ``ptype`` names the MAV_PARAM_TYPE the value travels as; ``read_only``:
ArduPilot needs a reboot for it, so the SITL refuses it over MAVLink (a fleet file may still set it).
"""

from __future__ import annotations

from dataclasses import dataclass

SKID_FUNCTIONS = (73, 74)     # SERVO1 ThrottleLeft, SERVO3 ThrottleRight
RUDDER_FUNCTIONS = (26, 70)   # SERVO1 GroundSteering, SERVO3 Throttle
FUNCTION_NAMES = {0: "Disabled", 26: "GroundSteering", 70: "Throttle", 73: "ThrottleLeft", 74: "ThrottleRight"}
FRAME_CLASSES = {0: "Undefined", 1: "Rover", 2: "Boat", 3: "BalanceBot"}
FRAME_BOAT = 2


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: float
    ptype: str          # "INT8", "INT16" or "REAL32" (MAV_PARAM_TYPE_*)
    lo: float
    hi: float
    read_only: bool = False

    @property
    def integer(self) -> bool:
        return self.ptype != "REAL32"


def _rc(ch: int) -> list[ParamSpec]:
    return [ParamSpec(f"RC{ch}_MIN", 1000, "INT16", 800, 2200), ParamSpec(f"RC{ch}_MAX", 2000, "INT16", 800, 2200),
            ParamSpec(f"RC{ch}_TRIM", 1500, "INT16", 800, 2200), ParamSpec(f"RC{ch}_DZ", 30, "INT16", 0, 200)]


def _servo(ch: int, function: int) -> list[ParamSpec]:
    return [ParamSpec(f"SERVO{ch}_FUNCTION", function, "INT16", 0, 200, read_only=True),
            ParamSpec(f"SERVO{ch}_MIN", 1000, "INT16", 800, 2200),
            ParamSpec(f"SERVO{ch}_MAX", 2000, "INT16", 800, 2200),
            ParamSpec(f"SERVO{ch}_TRIM", 1500, "INT16", 800, 2200)]


def rover_params(frame: str) -> list[ParamSpec]:
    """The table for a "skid" or "rudder" boat, in the SITL's PARAM_VALUE order (after SYSID_THISMAV)."""
    f1, f3 = SKID_FUNCTIONS if frame == "skid" else RUDDER_FUNCTIONS
    return [
        ParamSpec("SYSID_MYGCS", 255, "INT16", 1, 255),
        ParamSpec("RC_OVERRIDE_TIME", 3.0, "REAL32", -1.0, 120.0),
        ParamSpec("FRAME_CLASS", FRAME_BOAT, "INT8", 0, 10, read_only=True),
        ParamSpec("INITIAL_MODE", 0, "INT8", 0, 16, read_only=True),
        *_rc(1), *_rc(3),
        *_servo(1, f1), *_servo(3, f3),
        ParamSpec("MOT_THR_MIN", 0, "INT16", 0, 20),
        ParamSpec("MOT_THR_MAX", 100, "INT16", 5, 100),
        ParamSpec("MOT_SLEWRATE", 100, "INT16", 0, 1000),
        ParamSpec("MOT_STR_THR_MIX", 0.5, "REAL32", 0.2, 1.0),
        ParamSpec("MOT_THST_ASYM", 1.0, "REAL32", 1.0, 10.0),
        ParamSpec("MOT_THST_EXPO", 0.0, "REAL32", -1.0, 1.0),
        ParamSpec("MOT_SAFE_DISARM", 0, "INT8", 0, 1),
    ]


def defaults(frame: str) -> dict[str, float]:
    """name -> ArduPilot's default for a "skid" or "rudder" boat."""
    return {p.name: float(p.default) for p in rover_params(frame)}
