"""JSON Schema (draft 2020-12) of a scenario or fleet YAML file, checked with the jsonschema library.

Structure only: types, ranges, required and unknown keys. What needs the whole file (neighbours that
exist, cycles, singular l-l places) is checked by ``usvctl.config`` after this.
"""

from __future__ import annotations

_num = {"type": "number"}
_pos = {"type": "number", "exclusiveMinimum": 0}
_nonneg = {"type": "number", "minimum": 0}
_xy = {"type": "array", "items": _num, "minItems": 2, "maxItems": 2}
_pair_pos = {"type": "array", "items": _pos, "minItems": 2, "maxItems": 2}


def _obj(properties: dict, required: tuple[str, ...] = ()) -> dict:
    return {"type": "object", "properties": properties, "required": list(required), "additionalProperties": False}


VESSEL = _obj({k: _pos for k in ("m11", "m22", "m33", "d11", "d22", "d33")})

THRUST_CURVE = _obj({"max_forward": _pos, "max_reverse": _pos, "curve": {"enum": ["linear", "quadratic"]}},
                    ("max_forward", "max_reverse"))

ACTUATORS = {
    "oneOf": [
        {"type": "null"},
        _obj({"frame": {"const": "skid"}, "separation": _pos, "thruster": THRUST_CURVE,
              "priority": {"enum": ["torque", "force", "scale"]}}, ("frame", "separation", "thruster")),
        _obj({"frame": {"const": "rudder"}, "propeller": THRUST_CURVE, "rudder_gain": _pos, "wash_gain": _nonneg,
              "priority": {"enum": ["torque", "force"]}}, ("frame", "propeller", "rudder_gain")),
    ]
}

TRAJECTORY = {
    "type": "object",
    "required": ["kind"],
    "properties": {"kind": {"enum": ["line", "circle", "parabola", "half_sine", "polyline"]}},
    "allOf": [
        {"if": {"properties": {"kind": {"const": kind}}, "required": ["kind"]},
         "then": _obj(dict(props, kind={"const": kind}), required)}
        for kind, props, required in [
            ("line", {"start": _xy, "heading_deg": _num, "speed": _num}, ("start", "speed")),
            ("circle", {"center": _xy, "radius": _pos, "speed": _num, "phase_deg": _num},
             ("center", "radius", "speed")),
            ("parabola", {"vertex": _xy, "axis_deg": _num, "curvature": _num, "speed": _pos, "t_vertex": _num},
             ("vertex", "curvature", "speed")),
            ("half_sine", {"start": _xy, "axis_deg": _num, "amplitude": _num, "length": _pos, "speed": _pos},
             ("start", "amplitude", "length", "speed")),
            ("polyline", {"waypoints": {"type": "array", "items": _xy, "minItems": 2}, "speed": _pos},
             ("waypoints", "speed")),
        ]
    ],
}

INITIAL = _obj({"x": _num, "y": _num, "heading_deg": _num, "u": _num, "v": _num, "r": _num,
                "slot_offset": _xy, "heading_offset_deg": _num})

BOAT = _obj({
    "id": {"type": "integer", "minimum": 1, "maximum": 250},
    "law": {"enum": ["virtual", "track", "lpsi", "ll"]},
    "neighbours": {"type": "array", "items": {"type": "integer"}, "maxItems": 2},
    "side": {"enum": ["left", "right"]},
    "d": _pos,
    "lambda": _pair_pos,
    "trajectory": TRAJECTORY,
    "initial": INITIAL,
    "vessel": VESSEL,
    "actuators": ACTUATORS,
    "mavlink": {"type": "string", "minLength": 1},
    "zenoh": {"type": "object"},
}, ("id", "law"))

SHAPE_VALUES = _obj({"l": {"oneOf": [_pos, _pair_pos]}, "psi_deg": _num})

SCENARIO = _obj({
    "name": {"type": "string", "minLength": 1},
    "description": {"type": "string"},
    "duration": _pos,
    "origin": _obj({"lat": {"type": "number", "minimum": -90, "maximum": 90},
                    "lon": {"type": "number", "minimum": -180, "maximum": 180}, "alt": _num}, ("lat", "lon")),
    "sim": _obj({"dt": _pos, "controller_rate_hz": {"type": "number", "exclusiveMinimum": 0, "maximum": 1000},
                 "evaluation": {"enum": ["zoh", "continuous"]}, "record_every": {"type": "integer", "minimum": 1}}),
    "tolerance": _obj({"l": _pos, "angle": _pos}),
    "defaults": _obj({"vessel": VESSEL, "d": _pos, "lambda": _pair_pos, "actuators": ACTUATORS}),
    "boats": {"type": "array", "items": BOAT, "minItems": 1},
    "shapes": {"type": "object", "minProperties": 1,
               "additionalProperties": {"type": "object", "patternProperties": {"^[0-9]+$": SHAPE_VALUES},
                                        "additionalProperties": False}},
    "schedule": {"type": "array", "minItems": 1, "items": _obj({
        "at": _nonneg, "shape": {"type": "string"}, "over": {"oneOf": [_nonneg, {"const": "auto"}]},
        "profile": {"enum": ["step", "values", "slots"]}}, ("at", "shape"))},
    "fleet": {"type": "string", "pattern": "^[A-Za-z0-9_.-]+$"},
    "sitl": {"type": "object"},  # simulator-only settings, validated by sitl.environment
    "start": _nonneg,
    "zenoh": {"type": "object"},
    "daemon": _obj({"rate_hz": {"type": "number", "minimum": 1, "maximum": 50}, "take_manual": {"type": "boolean"},
                    "arm": {"type": "boolean"}, "disarm_on_exit": {"type": "boolean"},
                    "neighbour_timeout_s": _pos, "command": {"enum": ["rc_override", "manual_control"]},
                    "heartbeat_timeout_s": _pos}),
    "check": _obj({"max_abs_r": _pos, "max_sway": _pos, "min_separation": _nonneg, "max_saturated_fraction": {"type": "number",
                                                                                     "minimum": 0, "maximum": 1}}),
}, ("name", "duration", "boats"))
