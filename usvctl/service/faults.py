"""Faults that ``usvctl fleet up --fault`` injects into a running fleet: a daemon killed or frozen at a fleet time.

    BOAT:kill@T          SIGKILL to boat BOAT's daemon at T s (a crash, a power cut of its companion computer)
    BOAT:freeze@T[+D]    SIGSTOP at T s (a hung computer: its Zenoh token stays until its lease ends), SIGCONT
                         D s later if D is given, else frozen to the end of the run

T and D are simulated seconds of the run's schedule (t = 0 is the schedule's start, as in trace.csv and
metrics.json), so they mean the same at any ``--speedup``. ``parse_fault`` checks the text alone (argparse's
``type``), ``check_faults`` against the fleet (a boat with a daemon, within the run); ``FaultPlan`` hands out
the signals as fleet time passes. Every error is a ValueError whose message names the bad value.
"""

from __future__ import annotations

import math
import re
import signal
from dataclasses import dataclass

_SPEC = re.compile(r"^\s*(?P<boat>[^:]+):(?P<kind>[a-z]+)@(?P<at>[^+]*)(?:\+(?P<duration>.*))?$")
KINDS = ("kill", "freeze")
SIGNALS = {"kill": signal.SIGKILL, "freeze": signal.SIGSTOP, "thaw": signal.SIGCONT}


@dataclass(frozen=True)
class Fault:
    boat: int
    kind: str                      # "kill" or "freeze"
    at: float                      # schedule seconds
    duration: float | None = None  # freeze only: seconds until SIGCONT (None: to the end)
    text: str = ""                 # as given on the command line

    def as_dict(self) -> dict:
        return {"spec": self.text, "boat": self.boat, "kind": self.kind, "at": self.at, "duration": self.duration}


def _seconds(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{spec!r}: {what} {text!r} is not a number of seconds") from None
    if not math.isfinite(value):
        raise ValueError(f"{spec!r}: {what} {text!r} is not a finite number of seconds")
    if value < 0:
        raise ValueError(f"{spec!r}: {what} {text} is negative (seconds from the run's t = 0)")
    return value


def parse_fault(text: str) -> Fault:
    """``BOAT:kill@T`` or ``BOAT:freeze@T[+D]`` as a Fault; ValueError naming what is wrong."""
    m = _SPEC.match(text)
    if m is None:
        raise ValueError(f"{text!r}: expected BOAT:kill@T or BOAT:freeze@T[+D] (e.g. 3:kill@20, 4:freeze@30+5)")
    try:
        boat = int(m["boat"])
    except ValueError:
        raise ValueError(f"{text!r}: boat {m['boat']!r} is not a boat id (an integer)") from None
    kind = m["kind"]
    if kind not in KINDS:
        raise ValueError(f"{text!r}: unknown fault {kind!r} (kill or freeze)")
    at = _seconds(m["at"], "time", text)
    duration = None
    if m["duration"] is not None:
        if kind == "kill":
            raise ValueError(f"{text!r}: a kill takes no duration (+D is for freeze)")
        duration = _seconds(m["duration"], "duration", text)
        if duration == 0:
            raise ValueError(f"{text!r}: duration must be > 0 seconds")
    return Fault(boat, kind, at, duration, text.strip())


def check_faults(faults: list[Fault], laws: dict[int, str], duration: float) -> None:
    """Every fault names a boat of the fleet that has a daemon (``laws``: boat id -> law) and falls within
    the run's ``duration``; ValueError naming the first one that does not."""
    daemons = sorted(b for b, law in laws.items() if law != "virtual")
    for f in faults:
        if f.boat not in laws:
            raise ValueError(f"{f.text!r}: boat {f.boat} is not in the fleet (boats with a daemon: "
                             f"{', '.join(map(str, daemons))})")
        if laws[f.boat] == "virtual":
            raise ValueError(f"{f.text!r}: boat {f.boat} is a virtual leader, not a daemon (`usvctl leader` "
                             f"flies it; boats with a daemon: {', '.join(map(str, daemons))})")
        if f.at >= duration:
            raise ValueError(f"{f.text!r}: time {f.at:g} s is not within the run (duration {duration:g} s)")


class FaultPlan:
    """The signals of a list of faults in fleet-time order: ``due(t)`` pops those whose time has come."""

    def __init__(self, faults: list[Fault]):
        actions = []
        for k, f in enumerate(faults):
            actions.append((f.at, f.kind, k, f))
            if f.kind == "freeze" and f.duration is not None:
                actions.append((f.at + f.duration, "thaw", k, f))
        self.pending = sorted(actions, key=lambda a: a[0])   # stable: the command line's order at equal times

    def due(self, t: float) -> list[tuple[str, int, Fault]]:
        """(action, index in the list, fault) for every action at or before schedule time ``t``; action kill,
        freeze or thaw."""
        out = []
        while self.pending and self.pending[0][0] <= t:
            _, action, k, f = self.pending.pop(0)
            out.append((action, k, f))
        return out
