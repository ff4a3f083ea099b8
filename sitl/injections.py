"""Sensor faults injected into chosen boats at chosen simulated times (``usv-sitl --inject``).

    gps-glitch:BOAT@T+D:E,N    boat BOAT's GPS reports its position E m east and N m north of the truth
                               from T to T + D (GLOBAL_POSITION_INT, GPS_RAW_INT, LOCAL_POSITION_NED)
    clock-step:BOAT@T+D:S      boat BOAT's GPS time (SYSTEM_TIME, GPS_RAW_INT's time_usec) is S s off the
                               fleet's from T to T + D (a clock that stepped, then was corrected)

BOAT is the fleet file's boat id; T and D are simulated seconds from the SITL's t = 0 (its ``--epoch``, fleet
time epoch + T). The truth (physics, trace, contacts) never moves: only what the autopilot reports. ``parse``
checks the text (ValueError naming the bad part); ``Injections`` gives each tick's offsets.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

KINDS = {"gps-glitch": 2, "clock-step": 1}   # kind -> number of values
_SPEC = re.compile(r"^(?P<kind>[a-z-]+):(?P<boat>[^@]+)@(?P<at>[^+]+)\+(?P<dur>[^:]+):(?P<values>.+)$")
USAGE = "expected gps-glitch:BOAT@T+D:E,N or clock-step:BOAT@T+D:S (e.g. gps-glitch:4@20+1:20,0)"


@dataclass(frozen=True)
class Injection:
    kind: str
    boat: int
    at: float          # simulated seconds from the SITL's t = 0
    duration: float
    values: tuple[float, ...]

    def active(self, t: float) -> bool:
        return self.at <= t < self.at + self.duration


def _number(text: str, what: str, spec: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"--inject {spec!r}: {what} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"--inject {spec!r}: {what} {text!r} is not finite")
    return v


def parse(spec: str) -> Injection:
    m = _SPEC.match(spec.strip())
    if m is None:
        raise ValueError(f"--inject {spec!r}: {USAGE}")
    kind = m["kind"]
    if kind not in KINDS:
        raise ValueError(f"--inject {spec!r}: unknown fault {kind!r} (gps-glitch or clock-step)")
    try:
        boat = int(m["boat"])
    except ValueError:
        raise ValueError(f"--inject {spec!r}: boat {m['boat']!r} is not a boat id (an integer)") from None
    at, dur = _number(m["at"], "time", spec), _number(m["dur"], "duration", spec)
    if at < 0 or dur <= 0:
        raise ValueError(f"--inject {spec!r}: the time must be >= 0 and the duration > 0 s")
    values = tuple(_number(v, "value", spec) for v in m["values"].split(","))
    if len(values) != KINDS[kind]:
        raise ValueError(f"--inject {spec!r}: {kind} takes {KINDS[kind]} value(s), got {len(values)}")
    if kind == "gps-glitch" and math.hypot(*values) > 10_000:
        raise ValueError(f"--inject {spec!r}: a glitch of more than 10 km is not a glitch")
    if kind == "clock-step" and abs(values[0]) > 86_400:
        raise ValueError(f"--inject {spec!r}: a clock step of more than a day")
    return Injection(kind, boat, at, dur, values)


class Injections:
    """The injections of a fleet: per tick, each boat's position offset [m, east, north] and GPS time offset [us]."""

    def __init__(self, items: list[Injection], boat_ids: list[int]):
        k_of = {b: k for k, b in enumerate(boat_ids)}
        for i in items:
            if i.boat not in k_of:
                raise ValueError(f"--inject: boat {i.boat} is not in the fleet (boats {', '.join(map(str, boat_ids))})")
        self.items = [(k_of[i.boat], i) for i in items]
        self.n = len(boat_ids)

    def position(self, t: float) -> np.ndarray | None:
        """(n, 2) offsets at simulated time t, or None when no glitch is active."""
        on = [(k, i) for k, i in self.items if i.kind == "gps-glitch" and i.active(t)]
        if not on:
            return None
        out = np.zeros((self.n, 2))
        for k, i in on:
            out[k] += i.values
        return out

    def clock_us(self, t: float) -> np.ndarray | None:
        """(n,) GPS time offsets [us] at simulated time t, or None when no step is active."""
        on = [(k, i) for k, i in self.items if i.kind == "clock-step" and i.active(t)]
        if not on:
            return None
        out = np.zeros(self.n, dtype=np.int64)
        for k, i in on:
            out[k] += int(round(i.values[0] * 1e6))
        return out
