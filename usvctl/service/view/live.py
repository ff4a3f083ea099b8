"""The view's link to a live fleet: a ground member of its Zenoh bus, like ``usvctl formation``.

It hears every boat's state (``usv/<fleet>/*/state``), liveliness token and status, asks the daemons for
their formation, and sends the two commands of the page: a shape change (the command of ``usvctl formation
set``) and HOLD ALL. ``poll()`` never blocks (Zenoh ring channels drained); ``query_formation`` does (up to
its timeout): call it off the event loop.

States are drained as they come but decoded into the picture in one pass when a snapshot is taken
(``snapshot``), every one in arrival order, as a liveliness event is (the states before it first): a hundred
boats at 10 Hz are a thousand states a second, and decoded one at a time between the loop's other work each
costs more than in a pass (benchmarks/bench_view.py).
"""

from __future__ import annotations

import copy
import time

import zenoh

from usvctl.adapters.zenoh_bus import EVENT_QUEUE, STATE_QUEUE, FleetLink
from usvctl.config import Scenario
from usvctl.core.bus_messages import alive_key, boat_of_key, state_key
from usvctl.core.formation import LAWS_ROOT
from usvctl.service.formation_cmd import LEAD_S, ground_config
from usvctl.service.view.picture import FleetPicture


KEYS_KEPT = 512   # state keys whose boat id is remembered (a key is parsed once, not per state)


class LiveFeed:
    def __init__(self, sc: Scenario, picture: FleetPicture):
        self.sc, self.picture = sc, picture
        self._pending: list[tuple[str, bytes]] = []    # (key, payload) of the states drained, not yet taken in
        self._boat_of: dict[str, int | None] = {}      # state key -> boat id (None: not a boat's key)
        self.link = FleetLink(ground_config(sc))
        try:
            self.link.watch_statuses()
            s, fleet = self.link.session, self.link.fleet
            self._states = s.declare_subscriber(state_key(fleet, "*"), zenoh.handlers.RingChannel(STATE_QUEUE * 4))
            self._alive = s.liveliness().declare_subscriber(alive_key(fleet, "*"),
                                                            zenoh.handlers.RingChannel(EVENT_QUEUE), history=True)
        except BaseException:
            self.link.close()
            raise

    def poll(self) -> int:
        """Drain what arrived: tokens and statuses into the picture, states kept for ``snapshot``; returns how
        many samples."""
        n = 0
        while (sample := self._alive.try_recv()) is not None:
            self._take_states()       # the states that came before the token's event first
            boat = boat_of_key(str(sample.key_expr))
            if boat is not None:
                self.picture.on_alive(boat, sample.kind == zenoh.SampleKind.PUT)
            n += 1
        pending = self._pending
        while (sample := self._states.try_recv()) is not None:
            pending.append((str(sample.key_expr), sample.payload.to_bytes()))
            n += 1
        wall = time.monotonic()
        for boat, doc in self.link.statuses():
            self.picture.on_status(boat, doc, wall)
            n += 1
        return n

    def _take_states(self) -> None:
        """The states drained since the last call into the picture, in arrival order."""
        if not self._pending:
            return
        pending, self._pending = self._pending, []
        boat_of, picture = self._boat_of, self.picture
        for key, payload in pending:
            try:
                boat = boat_of[key]
            except KeyError:
                boat = boat_of_key(key)
                if len(boat_of) < KEYS_KEPT:
                    boat_of[key] = boat
            if boat is not None:
                picture.on_payload(boat, payload)

    def snapshot(self, wall: float) -> dict:
        """The picture's snapshot (``FleetPicture.snapshot``) with every state drained so far taken in."""
        self._take_states()
        return self.picture.snapshot(wall)

    def query_formation(self, timeout: float = 1.5) -> dict[int, dict]:
        """The daemons' formations (blocking up to ``timeout``: call it off the loop, then hand the answers to
        ``picture.on_formation`` on the loop's thread, the picture's only one)."""
        return self.link.query_formation(timeout=timeout)

    def set_shape(self, shape: str, at: float | None, over, profile: str, assign: str = "keep") -> dict:
        """Publish the shape change ``usvctl formation set`` would: at schedule time ``at`` (default: LEAD_S
        after the fleet's now), epoch one above the newest the daemons reported. ``ValueError`` if invalid, or
        (``assign`` auto) if no assignment keeps the separation on the schedule the daemons reported: worked
        out first on a copy, as each daemon will, and nothing is sent."""
        pic = self.picture
        if shape not in self.sc.formation.shapes:
            raise ValueError(f"no shape {shape!r} (shapes are {sorted(self.sc.formation.shapes)})")
        if at is None:
            if pic.now != pic.now:
                raise ValueError("no boat heard yet: the fleet's time is unknown (give at)")
            when = pic.now + LEAD_S
        else:
            when = pic.start + float(at)
        if assign == "auto":
            f = copy.deepcopy(self.sc.formation)
            f.schedule = list(pic.formation.schedule)   # the daemons' (``on_formation``); read once, not changed
            leader = next(i for i in f.order if f.members[i].law in LAWS_ROOT)
            f.command(shape, when - pic.start, over, profile, f.trajectories[leader], "auto")
        return self.link.publish_formation({"shape": shape, "at": when, "over": over, "profile": profile,
                                            "assign": assign, "epoch": (pic.epoch + 1) % 65536})

    def hold_all(self, hold_id: int, origin: str) -> dict:
        return self.link.publish_hold_all(hold_id, origin)

    def close(self) -> None:
        for ent in (self._states, self._alive):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001 - the session may be gone
                pass
        self.link.close()
