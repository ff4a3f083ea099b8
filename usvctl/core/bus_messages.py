"""What travels on the fleet's bus besides the binary state: key expressions and JSON documents.

Key expressions (``<fleet>`` is one key chunk of ``[A-Za-z0-9_.-]``, ``<boat>`` the decimal id 0-255)::

    usv/<fleet>/<boat>/state      binary state (``usvctl.core.state_codec``, 55 bytes), at the control rate
    usv/<fleet>/<boat>/alive      liveliness token of the boat's daemon
    usv/<fleet>/<boat>/status     JSON object (mode, law, errors, saturation, neighbours, failsafe...)
    usv/<fleet>/formation         JSON formation command {"shape", "at", "over", "profile", "epoch"}
    usv/<fleet>/<boat>/formation  queryable: the boat's current formation, JSON

JSON documents are at most ``MAX_JSON_BYTES``; non-finite floats become ``null`` on the way out.
Pure module: no I/O, no clock, no Zenoh.
"""

from __future__ import annotations

import json
import math
from typing import Any

MAX_JSON_BYTES = 65536
FORMATION_PROFILES = ("step", "values", "slots")
FORMATION_KEYS = ("shape", "at", "over", "profile", "epoch")


def state_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/state"


def alive_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/alive"


def status_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/status"


def formation_command_key(fleet: str) -> str:
    return f"usv/{fleet}/formation"


def formation_query_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/formation"


def boat_of_key(key: str) -> int | None:
    """The boat id of ``usv/<fleet>/<boat>/<what>``, or None if the key names no boat 0-255."""
    parts = str(key).split("/")
    if len(parts) == 4 and parts[2].isdigit():
        b = int(parts[2])
        return b if 0 <= b <= 255 else None
    return None


def is_number(v: Any) -> bool:
    """A JSON number (int or float, not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def parse_formation_command(doc: Any) -> dict:
    """The normalised formation command ``{"shape", "at", "over", "profile", "epoch"}``.

    shape: non-empty string; at: fleet time (s, >= 0); over: seconds >= 0 or "auto" (default);
    profile: step | values | slots (default slots); epoch: integer 0..65535 (carried by the states).
    ``ValueError`` naming the field otherwise (unknown keys too)."""
    if not isinstance(doc, dict):
        raise ValueError(f"formation command must be a JSON object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - set(FORMATION_KEYS))
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown key")
    for k in ("shape", "at", "epoch"):
        if k not in doc:
            raise ValueError(f"{k}: required")
    shape = doc["shape"]
    if not isinstance(shape, str) or not shape:
        raise ValueError(f"shape: must be a non-empty string, got {shape!r}")
    at = doc["at"]
    if not is_number(at) or not math.isfinite(at) or at < 0:
        raise ValueError(f"at: must be a fleet time >= 0, got {at!r}")
    over = doc.get("over", "auto")
    if over != "auto" and (not is_number(over) or not math.isfinite(over) or over < 0):
        raise ValueError(f"over: must be seconds >= 0 or 'auto', got {over!r}")
    profile = doc.get("profile", "slots")
    if profile not in FORMATION_PROFILES:
        raise ValueError(f"profile: must be one of {', '.join(FORMATION_PROFILES)}, got {profile!r}")
    epoch = doc["epoch"]
    if not isinstance(epoch, int) or isinstance(epoch, bool) or not 0 <= epoch <= 0xFFFF:
        raise ValueError(f"epoch: must be an integer 0..65535, got {epoch!r}")
    return {"shape": shape, "at": float(at), "over": over if over == "auto" else float(over),
            "profile": profile, "epoch": epoch}


def jsonable(v: Any) -> Any:
    """Non-finite floats -> None (JSON has no NaN), numpy scalars/arrays -> Python, tuples -> lists."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if hasattr(v, "tolist") and callable(v.tolist):  # numpy
        return jsonable(v.tolist())
    return v


def dumps(doc: Any) -> bytes:
    """Compact UTF-8 JSON of ``doc`` (through ``jsonable``)."""
    return json.dumps(jsonable(doc), allow_nan=False, separators=(",", ":")).encode("utf-8")


def loads(payload: bytes) -> Any:
    """The JSON value of a payload; ``ValueError`` (or ``UnicodeDecodeError``) if too big or not JSON."""
    if len(payload) > MAX_JSON_BYTES:
        raise ValueError(f"JSON document of {len(payload)} bytes exceeds {MAX_JSON_BYTES}")
    return json.loads(payload.decode("utf-8"))
