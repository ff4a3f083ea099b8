"""A daemon that starts late (restarted after a crash) catches up with the formation the fleet flies.

The fleet file gives every daemon the planned schedule; live commands (``usvctl formation set``, the view)
change it after the start, and a daemon that was down when they were sent never heard them: restarted, it
would fly the file's shapes beside boats flying the live ones. So at start a daemon asks the others
(``Bus.query_formation``, every daemon answers with ``BoatController.formation_doc``) and, if they fly a
newer epoch than its own, it replays the commands that turn its schedule into theirs. Pure: answers in,
commands out. The rule, so that one wrong answer cannot outvote the others: the schedule (with its epoch) that
most boats report; a tie goes to the newer epoch, then to the lowest boat id. Every entry is checked as a
formation command (``parse_formation_command``), and an answer that does not pass is left out.
"""

from __future__ import annotations

import math

from usvctl.config.formation_command import parse_formation_command
from usvctl.core.formation import ShapeChange

Entry = tuple[float, str, float, str, str]   # at (fleet time), shape, over, profile, assign


def _entries(doc) -> tuple[int, tuple[Entry, ...]] | None:
    """(epoch, schedule entries) of a formation answer, or None when it is not one a daemon writes."""
    if not isinstance(doc, dict) or not isinstance(doc.get("schedule"), list) or not doc["schedule"]:
        return None
    try:
        epoch = int(doc["epoch"])
        out = []
        for c in doc["schedule"]:
            if not isinstance(c, dict):
                return None
            cmd = parse_formation_command({k: c[k] for k in ("shape", "at", "over", "profile") if k in c}
                                          | {"assign": c.get("assign", "keep"), "epoch": epoch})
            if cmd["over"] == "auto":   # an answer carries the resolved duration
                return None
            out.append((cmd["at"], cmd["shape"], cmd["over"], cmd["profile"], cmd.get("assign", "keep")))
    except (KeyError, TypeError, ValueError):
        return None
    return epoch, tuple(sorted(out))


def fleet_formation(answers: dict[int, dict]) -> tuple[int, tuple[Entry, ...], list[int]] | None:
    """(epoch, schedule entries, boats reporting it) of the formation the fleet flies (the module's rule), or
    None when no answer is valid."""
    groups: dict[tuple[int, tuple[Entry, ...]], list[int]] = {}
    for boat in sorted(answers):
        got = _entries(answers[boat])
        if got is not None:
            groups.setdefault(got, []).append(boat)
    if not groups:
        return None
    (epoch, entries), boats = min(groups.items(), key=lambda kv: (-len(kv[1]), -kv[0][0], kv[1][0]))
    return epoch, entries, boats


def _same(a: ShapeChange, at: float, shape: str, over: float, profile: str, assign: str) -> bool:
    return (a.shape, a.profile, a.assign) == (shape, profile, assign) and math.isclose(a.at, at, abs_tol=1e-6) \
        and math.isclose(a.over, over, abs_tol=1e-6)


def catch_up_commands(answers: dict[int, dict], own_epoch: int, own: list[ShapeChange], start: float
                      ) -> tuple[list[dict], list[int]]:
    """The formation commands (``parse_formation_command``'s form, in time order) that turn schedule ``own``
    (schedule time: ``start`` is the fleet time of t = 0) into the fleet's, and the boats that reported it;
    ([], []) when the fleet flies no newer epoch than ``own_epoch`` or nothing differs."""
    found = fleet_formation(answers)
    if found is None or found[0] <= own_epoch:
        return [], []
    epoch, entries, boats = found
    k = 0
    while k < min(len(own), len(entries)) and _same(own[k], entries[k][0] - start, *entries[k][1:]):
        k += 1
    cmds = []
    for at, shape, over, profile, assign in entries[k:]:
        cmd = {"shape": shape, "at": at, "over": over, "profile": profile, "epoch": epoch}
        if assign == "auto":
            cmd["assign"] = "auto"
        cmds.append(cmd)
    return cmds, boats
