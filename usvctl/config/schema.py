"""JSON Schema (draft 2020-12) of every section of a scenario or fleet file, checked with jsonschema.

One schema serves usvctl and the SITL alike: the scenario (``SCENARIO``) with its water (``ENVIRONMENT``,
``TRUTH``, ``COMPENSATION``) and deployment sections (``ZENOH``, ``DAEMON``, ``SITL``, per-boat ``mavlink`` /
``zenoh`` / ``mavlink_signing``, the simulated autopilots' parameters ``AUTOPILOT``), the SITL's own fleet files (``SITL_FLEET``), and
the formation command that travels on the bus (``FORMATION_COMMAND``).

Structure only: types, ranges, required and unknown keys. What needs the whole file (neighbours that
exist, cycles, singular l-l places, files that exist) is checked by the code that resolves it.
``validate`` raises ``SchemaViolation`` with the dotted field (``boats[2].vessel.m11``) and a short
message; the callers prefix the file.
"""

from __future__ import annotations

import math
import re

import jsonschema

from usvctl.core.ardupilot_params import rover_params

_num = {"type": "number"}
_pos = {"type": "number", "exclusiveMinimum": 0}
_nonneg = {"type": "number", "minimum": 0}
_bool = {"type": "boolean"}
_xy = {"type": "array", "items": _num, "minItems": 2, "maxItems": 2}
_pair_pos = {"type": "array", "items": _pos, "minItems": 2, "maxItems": 2}
_text = {"type": "string", "minLength": 1}


def _range(lo: float, hi: float) -> dict:
    return {"type": "number", "minimum": lo, "maximum": hi}


def _obj(properties: dict, required: tuple[str, ...] = (), **extra) -> dict:
    return {"type": "object", "properties": properties, "required": list(required), "additionalProperties": False,
            **extra}


VESSEL = _obj({k: _pos for k in ("m11", "m22", "m33", "d11", "d22", "d33")})

THRUST_CURVE = _obj({"max_forward": _pos, "max_reverse": _pos, "curve": {"enum": ["linear", "quadratic"]}},
                    ("max_forward", "max_reverse"))

_lag = _range(0, 10)   # the thrusters' first-order lag [s] as the controllers model it (usvctl identify finds it)
ACTUATORS = {
    "oneOf": [
        {"type": "null"},
        _obj({"frame": {"const": "skid"}, "separation": _pos, "thruster": THRUST_CURVE,
              "priority": {"enum": ["torque", "force", "scale"]}, "lag_s": _lag}, ("frame", "separation", "thruster")),
        _obj({"frame": {"const": "rudder"}, "propeller": THRUST_CURVE, "rudder_gain": _pos, "wash_gain": _nonneg,
              "priority": {"enum": ["torque", "force"]}, "lag_s": _lag}, ("frame", "propeller", "rudder_gain")),
    ]
}

# the real hull where it differs from the model the controllers use (vessel:, actuators:)
TRUTH = _obj({"vessel": VESSEL, "actuators": ACTUATORS})

# what the controllers do about the water: off (the seed's plain laws) or on with the estimator's assumptions
COMPENSATION = {"oneOf": [
    {"enum": ["on", "off", True, False]},
    _obj({"latency_s": _range(0, 10), "lag_horizon_s": _pos,
          "noise": _obj({"position_m": _pos, "heading_deg": _pos, "velocity_mps": _pos, "yaw_rate_dps": _pos})}),
]}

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

# ---- the Zenoh bus (usvctl.config.bus) ------------------------------------------------------------------
FLEET_NAME = {"type": "string", "pattern": "^[A-Za-z0-9_][A-Za-z0-9_.-]*$"}
ENDPOINT = {"type": "string", "pattern": r"^(tcp|tls|udp|quic|ws|unixsock-stream|unixpipe|vsock|serial)/\S+$"}
_endpoints = {"type": "array", "items": ENDPOINT}
TLS = _obj({"root_ca": _text, "certificate": _text, "private_key": _text, "mutual": _bool, "verify_name": _bool},
           ("root_ca",), dependentRequired={"certificate": ["private_key"], "private_key": ["certificate"]},
           **{"if": {"properties": {"mutual": {"const": True}}, "required": ["mutual"]},
              "then": {"required": ["certificate"]}})
# user/password inline, or a member's own credential file, or the folder of ``usvctl keys bus`` (the member's file
# by its id, and the routers' dictionary); dictionary_file: the users a node that accepts connections knows
AUTH = _obj({"user": _text, "password": _text, "dictionary_file": _text, "credentials_file": _text,
             "credentials_dir": _text}, minProperties=1,
            dependentRequired={"user": ["password"], "password": ["user"]})
ZENOH = _obj({
    "fleet": FLEET_NAME, "mode": {"enum": ["peer", "client", "router"]}, "listen": _endpoints, "connect": _endpoints,
    "lease_s": {"type": "number", "minimum": 0.001}, "keep_alive": {"type": "integer", "minimum": 1},
    "stale_after_s": _pos, "lost_after_s": _pos, "accel_filter_s": _nonneg, "max_clock_skew_s": _pos,
    "tls": TLS, "auth": AUTH,
})
BOAT_ZENOH = _obj({"listen": _endpoints, "connect": _endpoints, "tls": TLS, "auth": AUTH})

# ---- the daemon's policy (usvctl.config.deploy) ---------------------------------------------------------
DAEMON = _obj({"rate_hz": _range(1, 50), "take_manual": _bool, "arm": _bool, "disarm_on_exit": _bool,
               "neighbour_timeout_s": _pos, "command": {"enum": ["rc_override", "manual_control"]},
               "heartbeat_timeout_s": _pos, "reattach": _bool, "leader_from_file": _bool,
               "wait_for_neighbours_s": _nonneg})

# ---- the water and the sensors (usvctl.core.environment), the same in sim, check and the SITL ----------
ENVIRONMENT = _obj({
    "current": _obj({"east": _num, "north": _num,
                     "vary": _obj({"amplitude": _nonneg, "period_s": _pos}, ("amplitude", "period_s"))}),
    "wind": _obj({"speed": _range(0, 100), "from_deg": _num, "coeff": _nonneg}),
    "noise": _obj({"position_m": _range(0, 1000), "heading_deg": _range(0, 180)}),
    "latency_s": _range(0, 10), "loss": _range(0, 1), "thruster_tau_s": _range(0, 10),
    "seed": {"type": "integer", "minimum": 0},
})

# ---- the simulator's own settings (sitl.environment) ------------------------------------------------------
SITL = _obj({
    "rate_hz": _range(1, 2000),
    "sysids": {"type": "object", "patternProperties": {"^[0-9]+$": {"type": "integer", "minimum": 1, "maximum": 254}},
               "additionalProperties": False},
})

# ---- the SITL's autopilot parameters (usvctl.core.ardupilot_params), per boat or as the fleet's default ----
# ArduPilot's names and ranges; integer parameters (AP_Int8 / AP_Int16) take whole numbers. Not here: the SITL's
# SYSID_THISMAV (sitl.sysids) and SIM_* (the actuators and environment blocks). On the water the daemon reads the
# autopilot's own; usvctl sim and check model no autopilot.
AUTOPILOT = _obj({p.name: {"type": "integer" if p.integer else "number", "minimum": p.lo, "maximum": p.hi}
                  for p in rover_params("skid")})

# The safety layer (usvctl.core.safety): hull size, the separation it keeps, and its braking budget.
SAFETY = _obj({"enabled": _bool, "hull_radius": _range(0.05, 100), "min_separation": _range(0.1, 1000),
               "brake_accel": _range(0.01, 10), "gamma": _range(0.01, 100), "lost_growth_mps": _range(0, 10),
               "max_uncertainty_m": _range(0, 100)})

# MAVLink 2 signing between a daemon and its autopilot (usvctl.config.signing): the boat's key file (64 hex
# characters, mode 0600; a relative path is relative to the fleet file's folder)
MAVLINK_SIGNING = _obj({"key_file": _text}, ("key_file",))

ORIGIN = _obj({"lat": _range(-90, 90), "lon": _range(-180, 180), "alt": _range(-1e4, 1e5)}, ("lat", "lon"))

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
    "mavlink": _text,
    "mavlink_signing": MAVLINK_SIGNING,
    "zenoh": BOAT_ZENOH,
    "truth": TRUTH,
    "autopilot": AUTOPILOT,
    "reattach": {"type": "array", "items": {"type": "integer"}, "minItems": 1},
}, ("id", "law"))

# a boat's place in a shape: the numbers of its law (l, psi_deg), or its slot [x, y] (formation frame: x forward
# along the leader's heading, y to its left, the first leader's centre at [0, 0]), or both (they must agree)
SHAPE_VALUES = _obj({"l": {"oneOf": [_pos, _pair_pos]}, "psi_deg": _num, "slot": _xy}, minProperties=1)

# the slots of the fleet's followers, in file order (usvctl.core.templates: kinds and parameters)
TEMPLATE = {
    "type": "object",
    "required": ["kind"],
    "properties": {"kind": {"enum": ["line_abreast", "column", "vee", "echelon", "diamond", "grid", "circle"]}},
    "allOf": [
        {"if": {"properties": {"kind": {"const": kind}}, "required": ["kind"]},
         "then": _obj(dict(props, kind={"const": kind}, spacing=_pos), required)}
        for kind, props, required in [
            ("line_abreast", {}, ("spacing",)),
            ("column", {}, ("spacing",)),
            ("vee", {"angle_deg": {"type": "number", "exclusiveMinimum": 0, "maximum": 90}}, ("spacing",)),
            ("echelon", {"angle_deg": {"type": "number", "exclusiveMinimum": 0, "maximum": 90},
                         "side": {"enum": ["left", "right"]}}, ("spacing",)),
            ("diamond", {}, ("spacing",)),
            ("grid", {"columns": {"type": "integer", "minimum": 1}}, ("spacing",)),
            ("circle", {"radius": _pos}, ()),
        ]
    ],
}

SHAPE = {"type": "object", "properties": {"template": TEMPLATE}, "patternProperties": {"^[0-9]+$": SHAPE_VALUES},
         "additionalProperties": False}

SCENARIO = _obj({
    "name": _text,
    "description": {"type": "string"},
    "duration": _pos,
    "origin": ORIGIN,
    "sim": _obj({"dt": _pos, "controller_rate_hz": {"type": "number", "exclusiveMinimum": 0, "maximum": 1000},
                 "evaluation": {"enum": ["zoh", "continuous"]}, "record_every": {"type": "integer", "minimum": 1},
                 "warmup_s": _nonneg}),
    "tolerance": _obj({"l": _pos, "angle": _pos}),
    "defaults": _obj({"vessel": VESSEL, "d": _pos, "lambda": _pair_pos, "actuators": ACTUATORS,
                      "autopilot": AUTOPILOT, "mavlink_signing": MAVLINK_SIGNING}),
    "boats": {"type": "array", "items": BOAT, "minItems": 1},
    "shapes": {"type": "object", "minProperties": 1, "additionalProperties": SHAPE},
    "schedule": {"type": "array", "minItems": 1, "items": _obj({
        "at": _nonneg, "shape": {"type": "string"}, "over": {"oneOf": [_nonneg, {"const": "auto"}]},
        "profile": {"enum": ["step", "values", "slots"]}, "assign": {"enum": ["keep", "auto"]}}, ("at", "shape"))},
    "fleet": FLEET_NAME,
    "environment": ENVIRONMENT,
    "truth": TRUTH,
    "compensation": COMPENSATION,
    "sitl": SITL,
    "start": _nonneg,
    "zenoh": ZENOH,
    "daemon": DAEMON,
    "safety": SAFETY,
    "faults": {"type": "array", "items": _obj({"boat": {"type": "integer"}, "at": _nonneg,
                                               "kind": {"enum": ["silent", "killed"]}, "duration": _pos},
                                              ("boat", "at", "kind"))},
    "check": _obj({"max_abs_r": _pos, "max_sway": _pos, "min_separation": _nonneg,
                   "max_saturated_fraction": _range(0, 1)}),
}, ("name", "duration", "boats"))

# A fleet file of the SITL alone (no name / duration): hulls at absolute places. Keys it does not know are
# left alone at the top and in a boat, so that other tools' files can be given as they are.
SITL_FLEET = {
    "type": "object",
    "properties": {
        "origin": ORIGIN, "vessel": VESSEL, "actuators": ACTUATORS, "sitl": SITL, "environment": ENVIRONMENT,
        "autopilot": AUTOPILOT, "safety": SAFETY, "mavlink_signing": MAVLINK_SIGNING,
        "boats": {"type": "array", "minItems": 1, "items": {
            "type": "object", "required": ["id"],
            "properties": {
                "id": {"type": "integer"}, "law": {"type": "string"}, "vessel": VESSEL, "actuators": ACTUATORS,
                "autopilot": AUTOPILOT, "mavlink_signing": MAVLINK_SIGNING,
                "initial": _obj({"x": _num, "y": _num, "heading_deg": _num, "u": _num, "v": _num, "r": _num},
                                ("x", "y", "heading_deg")),
            },
            "if": {"not": {"properties": {"law": {"const": "virtual"}}, "required": ["law"]}},
            "then": {"required": ["initial"]}}},
    },
    "required": ["boats"],
}

FORMATION_COMMAND = _obj({"shape": _text, "at": _nonneg, "over": {"oneOf": [_nonneg, {"const": "auto"}]},
                          "profile": {"enum": ["step", "values", "slots"]}, "assign": {"enum": ["keep", "auto"]},
                          "epoch": {"type": "integer", "minimum": 0, "maximum": 65535}}, ("shape", "at", "epoch"))


class SchemaViolation(ValueError):
    """``field`` (dotted path, "" for the top) and ``message`` of the first problem found."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field, self.message = field, message


def path_str(path) -> str:
    """``boats[2].vessel.m11`` of a path of keys and indices."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _message(err: jsonschema.ValidationError) -> tuple[str, str]:
    """A short, field-named message for the most specific schema error."""
    if err.context:  # oneOf / anyOf: report the branch that went deepest
        err = max(err.context, key=lambda e: len(e.absolute_path))
    where = path_str(err.absolute_path)
    if err.validator == "additionalProperties":
        patterns = err.schema.get("patternProperties", {})
        extra = sorted(k for k in err.instance if k not in err.schema.get("properties", {})
                       and not any(re.search(p, k) for p in patterns))
        if len(extra) == 1:
            return _join(where, extra[0]), f"unknown key {extra[0]!r}"
        return where, f"unknown keys {', '.join(map(repr, extra))}"
    if err.validator == "required":
        missing = next(k for k in err.validator_value if k not in err.instance)
        return _join(where, missing), f"{missing!r} is missing"
    if err.validator == "dependentRequired":
        for key, needs in err.validator_value.items():
            lacking = [k for k in needs if key in err.instance and k not in err.instance]
            if lacking:
                return _join(where, lacking[0]), f"{key} and {lacking[0]} go together: {lacking[0]!r} is missing"
    if err.validator == "exclusiveMinimum":
        return where, f"must be > {err.validator_value}, got {err.instance!r}"
    if err.validator == "minProperties" and err.validator_value == 1:
        return where, "must not be empty"
    return where, err.message


def non_finite_path(data, path=()) -> tuple | None:
    """Path of the first NaN or infinity in a parsed document (YAML's .nan / .inf, JSON's NaN), or None."""
    if isinstance(data, float) and not math.isfinite(data):
        return path
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for k, v in items:
        found = non_finite_path(v, path + (k,))
        if found is not None:
            return found
    return None


_validators: dict[int, jsonschema.Draft202012Validator] = {}


def validate(instance, schema: dict) -> None:
    """Raise ``SchemaViolation`` for the first problem of ``instance`` against ``schema`` (non-finite numbers
    first: NaN fails no comparison and infinity passes "> 0")."""
    bad = non_finite_path(instance)
    if bad is not None:
        raise SchemaViolation(path_str(bad), "must be a finite number")
    v = _validators.get(id(schema))
    if v is None:
        v = _validators[id(schema)] = jsonschema.Draft202012Validator(schema)
    # a missing key first (it explains the others), then by place and message: the same input, the same error
    errors = sorted(v.iter_errors(instance),
                    key=lambda e: (list(map(str, e.absolute_path)), e.validator != "required", e.message))
    if errors:
        raise SchemaViolation(*_message(jsonschema.exceptions.best_match(errors)))
