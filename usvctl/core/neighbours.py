"""What a boat knows of its neighbours: their newest states, liveliness and freshness (pure).

The table never reads a clock: the caller passes ``now`` in fleet time, the clock of the stamps.
age = now - stamp of the newest state accepted (older or repeated stamps are dropped, ``dropped_old``)::

    fresh   token alive and |age| <= stale_after_s
    stale   token alive and stale_after_s < |age| <= lost_after_s
    lost    never heard, or token gone, or |age| > lost_after_s

``neighbour`` returns the state extrapolated to ``now`` (constant acceleration over the age, see
``NeighbourState.extrapolate``) when fresh or stale, ``None`` when lost.

A neighbour that does not send its acceleration (flag clear, e.g. a plain MAVLink vessel relayed as
leader) gets one estimated from successive states: finite differences of (vx, vy, omega), low-pass
filtered with time constant ``accel_filter_s`` (0 = raw differences), restarted after a gap longer
than ``stale_after_s`` (and not from two states less than a millisecond apart). When a token goes, the next state starts afresh (a restarted daemon may restart
its sequence and its clock).

Clock window (``max_clock_skew_s``, None for none): a state handed in with the receiver's clock (``now`` of
``on_payload`` / ``on_state``, fleet time) whose stamp is further than that from it, ahead or behind, is dropped
(``dropped_skew``), also the first state after a fresh start: a recorded state replayed later, or a clock far
off, is never taken. With the ordering by stamp this is the replay guard: a replayed state carries its old
stamp (a sequence number that goes backwards is not dropped by itself: a restarted relay, which has no token,
restarts it). Without a ``now`` (or a non-finite one) the window is not checked.

Plausibility: a state no boat of a fleet can be in (speed over MAX_SPEED_MPS, yaw rate over MAX_YAW_RATE_RPS, or,
when it carries them, accelerations over MAX_ACCEL_MPS2 / MAX_ANGULAR_ACCEL_RPS2: finite numbers the codec takes,
from a faulty or hostile sender) is dropped (``dropped_implausible``) after the order checks, never taken.

Counters (``counters``): received, dropped_malformed, dropped_version, dropped_foreign, dropped_old,
dropped_skew, dropped_implausible, seq_gaps (states missed, from the sequence numbers), liveliness_events. ``last_drop`` holds the reason
of the latest drop. Nothing here raises on bad input.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Iterable

from usvctl.core.state_codec import ForeignPayload, NeighbourState, decode

FRESH, STALE, LOST = "fresh", "stale", "lost"
MAX_SPEED_MPS = 50.0           # far above any surface vessel of such a fleet (about 100 knots)
MAX_YAW_RATE_RPS = 10.0        # a hull turning 1.6 times a second
MAX_ACCEL_MPS2 = 100.0         # 10 g
MAX_ANGULAR_ACCEL_RPS2 = 100.0
MIN_ESTIMATE_DT_S = 1e-3    # two states closer than this in time give no acceleration estimate (a divided
#                             difference over a subnormal stamp step would overflow)
TABLE_COUNTERS = ("received", "dropped_malformed", "dropped_version", "dropped_foreign", "dropped_old",
                  "dropped_skew", "dropped_implausible", "seq_gaps", "liveliness_events")


class _Track:
    """What the table knows of one neighbour."""

    __slots__ = ("state", "alive", "est", "last_seq", "fresh_start")

    def __init__(self):
        self.state: NeighbourState | None = None   # newest accepted, with estimated accelerations
        self.alive = False                          # liveliness token seen and not withdrawn
        self.est: tuple[float, float, float] | None = None  # filtered (ax, ay, alpha) estimate
        self.last_seq: int | None = None            # seq of the last well-formed state, even if old
        self.fresh_start = False                    # token went away: next state not ordered


def implausible(s: NeighbourState) -> str:
    """Why no boat can be in state ``s`` (module docstring, "Plausibility"); "" when it can."""
    if not math.hypot(s.vx, s.vy) <= MAX_SPEED_MPS:
        return f"speed {math.hypot(s.vx, s.vy):.3g} m/s over {MAX_SPEED_MPS:g}"
    if not abs(s.omega) <= MAX_YAW_RATE_RPS:
        return f"yaw rate {s.omega:.3g} rad/s over {MAX_YAW_RATE_RPS:g}"
    if s.accel_valid and not math.hypot(s.ax, s.ay) <= MAX_ACCEL_MPS2:
        return f"acceleration {math.hypot(s.ax, s.ay):.3g} m/s2 over {MAX_ACCEL_MPS2:g}"
    if s.accel_valid and not abs(s.alpha) <= MAX_ANGULAR_ACCEL_RPS2:
        return f"angular acceleration {s.alpha:.3g} rad/s2 over {MAX_ANGULAR_ACCEL_RPS2:g}"
    return ""


def freshness(age: float | None, alive: bool, stale_after_s: float, lost_after_s: float) -> str:
    """fresh | stale | lost of a neighbour whose newest state is ``age`` seconds old (None: never heard)."""
    if age is None or not alive or not abs(age) <= lost_after_s:
        return LOST
    return FRESH if abs(age) <= stale_after_s else STALE


class NeighbourTable:
    """States and tokens of the boats ``ids``, as they arrive; freshness at any ``now``."""

    def __init__(self, ids: Iterable[int], fleet_tag: int, stale_after_s: float = 0.5,
                 lost_after_s: float = 3.0, accel_filter_s: float = 0.1, max_clock_skew_s: float | None = None):
        self.ids = tuple(dict.fromkeys(ids))
        self.max_clock_skew_s = max_clock_skew_s
        self.fleet_tag = fleet_tag
        self.stale_after_s, self.lost_after_s, self.accel_filter_s = stale_after_s, lost_after_s, accel_filter_s
        self._tracks = {n: _Track() for n in self.ids}
        self.counters: dict[str, int] = {k: 0 for k in TABLE_COUNTERS}
        self.last_drop: str | None = None

    def _drop(self, counter: str, reason: str) -> None:
        self.counters[counter] += 1
        self.last_drop = reason

    # ---- what arrives ------------------------------------------------------------------------------
    def on_alive(self, boat: int, alive: bool) -> None:
        """A liveliness token of ``boat`` appeared (True) or went (False)."""
        t = self._tracks.get(boat)
        if t is None:
            return
        t.alive = alive
        if not alive:              # its daemon is gone: whatever comes next is a new life
            t.fresh_start = True
            t.last_seq = None
            t.est = None
        self.counters["liveliness_events"] += 1

    def on_payload(self, boat: int, payload: bytes, now: float | None = None) -> bool:
        """Decode a payload received on ``boat``'s state key and take it (``now``: the receiver's clock, for the
        window); True if accepted."""
        try:
            s = decode(payload, self.fleet_tag)
            if s.boat != boat:
                raise ForeignPayload(f"boat id {s.boat} in a state on the key of boat {boat}")
        except ValueError as e:
            self._drop(getattr(e, "counter", "dropped_malformed"), f"state from boat {boat}: {e}")
            return False
        return self.on_state(s, now)

    def on_state(self, s: NeighbourState, now: float | None = None) -> bool:
        """Take a decoded state; True if accepted (within the clock window of ``now``, not older than the newest
        one)."""
        track = self._tracks.get(s.boat)
        if track is None:
            self._drop("dropped_foreign", f"state from boat {s.boat}, which is not a neighbour")
            return False
        w = self.max_clock_skew_s
        if w is not None and now is not None and math.isfinite(now) and not abs(s.stamp - now) <= w:
            self._drop("dropped_skew", f"state from boat {s.boat}: stamp {s.stamp} is {s.stamp - now:+.3f} s from "
                                       f"this clock, beyond the window of {w:g} s")
            return False
        prev = track.state
        if track.last_seq is not None:
            gap = (s.seq - track.last_seq) & 0xFFFFFFFF
            if 1 < gap < 0x80000000:       # forward jump; a backward one is a restart or reorder
                self.counters["seq_gaps"] += gap - 1
        track.last_seq = s.seq
        if track.fresh_start:
            prev = None
            track.fresh_start = False
        if prev is not None and s.stamp <= prev.stamp:
            self._drop("dropped_old", f"state from boat {s.boat}: stamp {s.stamp} not newer than {prev.stamp}")
            return False
        why = implausible(s)
        if why:
            self._drop("dropped_implausible", f"state from boat {s.boat}: {why}")
            return False
        if s.accel_valid:
            track.est = None
        else:
            s = self._with_estimate(track, prev, s)
        track.state = s
        self.counters["received"] += 1
        return True

    def _with_estimate(self, track: _Track, prev: NeighbourState | None, s: NeighbourState) -> NeighbourState:
        """``s`` with (ax, ay, alpha) estimated from the previous state."""
        dt = s.stamp - prev.stamp if prev is not None else 0.0
        if prev is None or not MIN_ESTIMATE_DT_S <= dt <= self.stale_after_s:
            track.est = None
            return replace(s, ax=0.0, ay=0.0, alpha=0.0)
        raw = ((s.vx - prev.vx) / dt, (s.vy - prev.vy) / dt, (s.omega - prev.omega) / dt)
        if not math.isfinite(sum(raw)):   # f32 velocities over 1 ms stay finite; kept as a last line
            track.est = None
            return replace(s, ax=0.0, ay=0.0, alpha=0.0)
        if track.est is None:
            est = raw
        else:
            k = dt / (self.accel_filter_s + dt)
            est = tuple(e + k * (r - e) for e, r in zip(track.est, raw))
        track.est = est
        return replace(s, ax=est[0], ay=est[1], alpha=est[2])

    # ---- what the controller asks ------------------------------------------------------------------
    def _classify(self, track: _Track, now: float) -> tuple[str, float | None]:
        s = track.state
        age = None if s is None else now - s.stamp
        return freshness(age, track.alive, self.stale_after_s, self.lost_after_s), age

    def neighbour(self, boat: int, now: float) -> tuple[NeighbourState | None, str]:
        """``boat``'s state extrapolated to ``now`` and its freshness; ``KeyError`` if not tracked."""
        track = self._tracks[boat]
        status, _ = self._classify(track, now)
        if status == LOST:
            return None, LOST
        return track.state.extrapolate(now), status

    def status(self, boat: int, now: float) -> tuple[str, float | None]:
        """``boat``'s freshness at ``now`` and the age of its newest state (None: never heard), without the
        extrapolation of ``neighbour``; ``KeyError`` if not tracked."""
        return self._classify(self._tracks[boat], now)

    def views(self, now: float) -> dict[int, tuple[NeighbourState | None, str]]:
        """``neighbour(n, now)`` for every tracked boat: what the per-boat controller takes."""
        return {n: self.neighbour(n, now) for n in self.ids}

    def last_state(self, boat: int) -> NeighbourState | None:
        """The newest state accepted from ``boat``, not extrapolated (even when lost)."""
        return self._tracks[boat].state

    def alive(self, boat: int) -> bool:
        return self._tracks[boat].alive

    def report(self, now: float, ids: Iterable[int] | None = None) -> dict[str, dict]:
        """Per neighbour (JSON-ready, for the status document): status, age (s), token, seq, epoch, and
        where the acceleration comes from ("sent" | "estimated"); of ``ids`` only when given."""
        out = {}
        for n in (self.ids if ids is None else [i for i in ids if i in self._tracks]):
            t = self._tracks[n]
            status, age = self._classify(t, now) if math.isfinite(now) else (LOST, None)
            s = t.state
            out[str(n)] = {"status": status, "age": age, "token": t.alive,
                           "seq": None if s is None else s.seq, "epoch": None if s is None else s.epoch,
                           "accel": None if s is None else ("sent" if s.accel_valid else "estimated")}
        return out
