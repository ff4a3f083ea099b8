"""The formation command of the bus (``usv/<fleet>/formation``), checked against its JSON Schema.

``{"shape", "at", "over", "profile", "assign", "epoch"}``: shape a non-empty string; at a fleet time (s,
>= 0); over seconds >= 0 or "auto" (the default); profile step | values | slots (default slots); assign keep
(default: every boat keeps its role) | auto (usvctl assigns the places, ``core.assignment``); epoch an
integer 0..65535 (carried by the states). The schema is ``schema.FORMATION_COMMAND``, the one that
``usvctl formation`` and every daemon apply.
"""

from __future__ import annotations

from typing import Any

from usvctl.config.schema import FORMATION_COMMAND, validate
from usvctl.core.formation import ShapeChange


def parse_formation_command(doc: Any) -> dict:
    """The normalised command (defaults filled, numbers as float, epoch as int; ``assign`` only when auto);
    ``SchemaViolation`` (a ``ValueError``) naming the field otherwise, unknown keys included."""
    validate(doc, FORMATION_COMMAND)
    over = doc.get("over", "auto")
    out = {"shape": doc["shape"], "at": float(doc["at"]), "over": over if over == "auto" else float(over),
           "profile": doc.get("profile", "slots"), "epoch": int(doc["epoch"])}
    if doc.get("assign", "keep") == "auto":   # keep is the default: a command keeping the roles stays as it was
        out["assign"] = "auto"
    return out


def schedule_of(doc: dict, start: float) -> list[ShapeChange]:
    """The schedule of a daemon's formation answer (``BoatController.formation_doc``, fleet times) in schedule
    time (``start`` the fleet time of t = 0); an ``assign: auto`` entry stays one (its ``takes`` is what the
    daemon found: the same as any other copy of the formation finds from the same schedule)."""
    return sorted((ShapeChange(float(c["at"]) - start, str(c["shape"]), float(c["over"]), str(c["profile"]),
                               str(c.get("assign", "keep"))) for c in doc["schedule"]), key=lambda c: c.at)
