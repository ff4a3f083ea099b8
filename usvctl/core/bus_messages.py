"""What travels on the fleet's bus besides the binary state: key expressions and JSON documents.

Key expressions (``<fleet>`` is one key chunk of ``[A-Za-z0-9_.-]``, ``<boat>`` the decimal id 0-255)::

    usv/<fleet>/<boat>/state      binary state (``usvctl.core.state_codec``, 55 bytes), at the control rate
    usv/<fleet>/<boat>/alive      liveliness token of the boat's daemon
    usv/<fleet>/<boat>/status     JSON object (mode, law, errors, saturation, neighbours, failsafe...)
    usv/<fleet>/formation         JSON formation command (``usvctl.config.formation_command``)
    usv/<fleet>/hold              HOLD ALL (``usvctl view``; only the ground identity may publish it, ``config.bus_acl``)
    usv/<fleet>/<boat>/formation  queryable: the boat's current formation, JSON

JSON documents are at most ``MAX_JSON_BYTES``; non-finite floats become ``null`` on the way out.
Pure module: no I/O, no clock, no Zenoh.
"""

from __future__ import annotations

import json
import math
from typing import Any

MAX_JSON_BYTES = 65536


def state_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/state"


def hull_key(fleet: str, boat: int | str) -> str:
    """Where a relay publishes a lost boat's hull (``usvctl relay --hull``): an obstacle, never a neighbour."""
    return f"usv/{fleet}/{boat}/hull"


def alive_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/alive"


def status_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/status"


def formation_command_key(fleet: str) -> str:
    return f"usv/{fleet}/formation"


def hold_all_key(fleet: str) -> str:
    """HOLD ALL (every daemon to neutral and its autopilot to HOLD); the bus's access control gives it to the
    ground only."""
    return f"usv/{fleet}/hold"


def formation_query_key(fleet: str, boat: int | str) -> str:
    return f"usv/{fleet}/{boat}/formation"


def boat_of_key(key: str) -> int | None:
    """The boat id of ``usv/<fleet>/<boat>/<what>``, or None if the key names no boat 0-255."""
    parts = str(key).split("/")
    if len(parts) == 4 and parts[2].isdigit():
        b = int(parts[2])
        return b if 0 <= b <= 255 else None
    return None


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
