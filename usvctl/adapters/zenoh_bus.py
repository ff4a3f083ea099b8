"""The fleet's Zenoh sessions (eclipse-zenoh 1.x): a thin layer between Zenoh and the pure core.

What goes on the bus is defined in ``usvctl.core.bus_messages`` (keys, JSON documents) and
``usvctl.core.state_codec`` (the 55-byte state); what a boat makes of its neighbours' states is
``usvctl.core.neighbours.NeighbourTable``; where a member connects is ``usvctl.config.bus.BusConfig``.

Every subscription and queryable uses a Zenoh *handler* (a ring channel that keeps the newest samples),
never a Python callback: nothing runs on Zenoh's threads, nothing needs a lock, and a session left open
does not keep the interpreter from exiting. The owner drains the channels from its own loop with
``poll()`` (every accessor of ``Bus`` polls first)::

    with Bus(cfg, boat=2, neighbours=[1]) as bus:       # token, publishers, subscribers, queryable
        bus.serve_formation(lambda: {"shape": ..., "epoch": ...})
        while running:
            bus.poll()                                   # states and tokens into bus.table, commands queued
            for cmd in bus.take_formation_commands(): ...   # validated command dicts, in arrival order
            state, status = bus.neighbour(1, now=t)      # extrapolated to t; "fresh" | "stale" | "lost"
            bus.publish_state(NeighbourState(boat=2, epoch=e, seq=0, stamp=t, x=..., ...))
            bus.publish_status({"mode": ..., "neighbours": bus.neighbour_report(t)})
    with FleetLink(cfg) as link:                         # ground tools, no boat identity
        link.watch_statuses(); ...; link.statuses()      # [(boat, doc)] received since the last call
        link.publish_formation({"shape": "triangle", "at": 120.0, "over": "auto", "epoch": 3})
        link.query_formation()                           # {boat: formation doc}
        link.publish_hold_all(7, "view 127.0.0.1")        # HOLD ALL; a Bus hands it out in take_hold_commands()

``Bus.publish_state`` sets ``boat`` (the bus's own) and ``seq`` (its own counter). Drops never raise;
they are counted in ``counters`` (the neighbour table's, see ``usvctl.core.neighbours``, plus
formation_received / formation_dropped, status_received / status_dropped, queries_served /
query_errors, published_states); ``last_drop`` holds the latest reason.

Liveliness sees a killed peer at once (its links close), a frozen or unplugged one only when its lease
ends; the timestamps make it stale long before that. In client mode opening fails at once
(``ConnectionError``) if no router answers; in peer mode it returns and keeps retrying the connect
endpoints in the background. A listen endpoint that cannot be bound is a ``ConnectionError`` too.

Radio budget: a state is 55 payload bytes and 71 bytes in the Zenoh TCP stream (benchmarks/bench_bus.py),
i.e. 28 kbit/s per boat at 50 Hz and 11 kbit/s at 20 Hz before IP/TCP headers.
"""

from __future__ import annotations

import json
import os
import threading
from collections import deque
from dataclasses import replace
from typing import Any, Callable, Iterable, Mapping

import zenoh

from usvctl.config.bus import BusConfig
from usvctl.config.formation_command import parse_formation_command
from usvctl.core.bus_messages import (
    alive_key, boat_of_key, dumps, formation_command_key, formation_query_key, hold_all_key, hull_key, loads,
    state_key, status_key,
)
from usvctl.core.neighbours import FRESH, LOST, STALE, NeighbourTable  # noqa: F401 - re-exported names
from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

__all__ = ["Bus", "BusConfig", "FleetLink", "open_router", "zenoh_config", "FRESH", "STALE", "LOST"]

STATE_QUEUE = 256       # newest states kept per neighbour between two polls (older ones are dropped)
EVENT_QUEUE = 256       # tokens, commands, statuses and queries kept between two polls
LINK_COUNTERS = ("formation_received", "formation_dropped", "status_received", "status_dropped",
                 "queries_served", "query_errors", "published_states", "hold_received", "hold_dropped")
# Zenoh's runtimes (zenoh-runtime reads ZENOH_RUNTIME, in RON, once, when a process opens its first session): for a
# ground member that hears the whole fleet (``usvctl view``: a hundred boats at 10 Hz are a thousand states a
# second), its links read on the network runtime's one thread instead of a pool of two receive threads besides
# it, which costs a third less CPU per state (a bare subscriber of those states: 8.6 -> 6.2 % of a core). Nothing
# here runs on Zenoh's threads (handlers, no callbacks), so nothing waits on them. A daemon, which hears a few
# neighbours, measured the same either way (benchmarks/bench_daemon.py) and keeps Zenoh's default.
GROUND_RUNTIME = "(rx: (handover: net))"
_log_once = threading.Lock()
_log_ready = False


def zenoh_config(config: BusConfig, mode: str | None = None) -> zenoh.Config:
    """A ``zenoh.Config`` from Zenoh's defaults with ``config.zenoh_settings`` inserted."""
    c = zenoh.Config()
    for key, value in config.zenoh_settings(mode).items():
        c.insert_json5(key, json.dumps(value))
    return c


def _open(config: BusConfig, mode: str | None = None, access_control: Mapping | None = None) -> zenoh.Session:
    global _log_ready
    with _log_once:
        if not _log_ready:
            try:
                zenoh.init_log_from_env_or("error")
            except Exception:  # noqa: BLE001 - logging is a nicety
                pass
            _log_ready = True
    c = zenoh_config(config, mode)
    if access_control is not None:
        c.insert_json5("access_control", json.dumps(dict(access_control)))
    return zenoh.open(c)


def open_router(config: BusConfig, access_control: Mapping | None = None) -> zenoh.Session:
    """A Zenoh session in router mode listening on ``config.listen`` (TLS, auth and lease of the config):
    the router for client-mode members, instead of zenohd. ``access_control``: the Zenoh section it enforces
    on its clients (``usvctl.config.bus_acl.fleet_acl``). Close it when done (a context manager)."""
    if not config.listen:
        raise ValueError("listen: a router needs at least one listen endpoint")
    return _open(config, mode="router", access_control=access_control)


def use_ground_runtime() -> None:
    """Zenoh's runtimes as GROUND_RUNTIME, unless ZENOH_RUNTIME is set: call it before the process's first
    session (later it changes nothing)."""
    os.environ.setdefault("ZENOH_RUNTIME", GROUND_RUNTIME)


def parse_hold_command(doc) -> dict:
    """A HOLD ALL document ``{"id": int 0..2^31-1, "origin": str}``; ``ValueError`` if it is not one."""
    if not isinstance(doc, dict):
        raise ValueError("hold: must be a JSON object")
    hid = doc.get("id")
    if not isinstance(hid, int) or isinstance(hid, bool) or not 0 <= hid < 2 ** 31:
        raise ValueError(f"hold: id must be an integer 0..2^31-1, got {hid!r}")
    origin = doc.get("origin", "")
    if not isinstance(origin, str) or len(origin) > 200:
        raise ValueError("hold: origin must be a string of at most 200 characters")
    return {"id": hid, "origin": origin}


def _drain(channel_owner) -> list:
    """Everything a subscriber's or queryable's channel holds now."""
    out = []
    while True:
        item = channel_owner.try_recv()
        if item is None:
            return out
        out.append(item)


class FleetLink:
    """A session on the fleet's bus without a boat identity: statuses, formation commands and queries."""

    def __init__(self, config: BusConfig):
        if not isinstance(config, BusConfig):
            raise TypeError("config must be a BusConfig")
        self.config = config
        self.fleet = config.fleet
        self.fleet_tag = fleet_tag(config.fleet)
        self._counters: dict[str, int] = {k: 0 for k in LINK_COUNTERS}
        self.last_drop: str | None = None
        self._entities: list[Any] = []
        self._closed = False
        self._status_sub = None
        self._statuses: list[tuple[int, dict]] = []
        try:
            self._session = _open(config)
        except zenoh.ZError as e:
            raise ConnectionError(
                f"fleet {config.fleet}: cannot open a Zenoh session in {config.mode} mode (listen "
                f"{list(config.listen)}, connect {list(config.connect)}): {e}") from e

    # ---- bookkeeping
    @property
    def counters(self) -> dict[str, int]:
        self.poll()
        return dict(self._counters)

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def _drop(self, counter: str, reason: str) -> None:
        self._counters[counter] += 1
        self.last_drop = reason

    def _declare(self, obj: Any) -> Any:
        self._entities.append(obj)
        return obj

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the bus is closed")

    def poll(self) -> None:
        """Move what arrived from Zenoh's channels into this link's tables and queues."""
        if self._closed or self._status_sub is None:
            return
        for sample in _drain(self._status_sub):
            boat = boat_of_key(sample.key_expr)
            try:
                if boat is None:
                    raise ValueError(f"key {sample.key_expr} has no boat id")
                doc = loads(sample.payload.to_bytes())
                if not isinstance(doc, dict):
                    raise ValueError("status must be a JSON object")
            except (ValueError, UnicodeDecodeError) as e:
                self._drop("status_dropped", f"status: {e}")
                continue
            self._counters["status_received"] += 1
            self._statuses.append((boat, doc))

    # ---- formation commands
    def publish_formation(self, cmd: Mapping) -> dict:
        """Validate ``cmd`` (``parse_formation_command``) and publish it on ``usv/<fleet>/formation``;
        returns the normalised command. ``ValueError`` if invalid (nothing is sent)."""
        self._check_open()
        doc = parse_formation_command(dict(cmd))
        self._session.put(formation_command_key(self.fleet), dumps(doc), encoding=zenoh.Encoding.APPLICATION_JSON,
                          congestion_control=zenoh.CongestionControl.BLOCK,
                          priority=zenoh.Priority.INTERACTIVE_HIGH)
        return doc

    def publish_hold_all(self, hold_id: int, origin: str = "") -> dict:
        """Publish HOLD ALL on ``usv/<fleet>/hold``: ``{"id": hold_id, "origin": origin}``; every daemon goes
        neutral, releases its overrides, puts its autopilot in HOLD and reports ``hold.id`` in its status."""
        self._check_open()
        doc = parse_hold_command({"id": hold_id, "origin": origin})
        self._session.put(hold_all_key(self.fleet), dumps(doc), encoding=zenoh.Encoding.APPLICATION_JSON,
                          congestion_control=zenoh.CongestionControl.BLOCK,
                          priority=zenoh.Priority.INTERACTIVE_HIGH)
        return doc

    # ---- statuses
    def watch_statuses(self) -> None:
        """Subscribe to every boat's status on ``usv/<fleet>/*/status``; ``statuses()`` hands them out."""
        self._check_open()
        if self._status_sub is None:
            self._status_sub = self._declare(self._session.declare_subscriber(
                status_key(self.fleet, "*"), zenoh.handlers.RingChannel(EVENT_QUEUE)))

    def statuses(self) -> list[tuple[int, dict]]:
        """The (boat, document) statuses received since the last call, in arrival order; malformed
        documents are dropped and counted ``status_dropped``."""
        self.poll()
        out, self._statuses = self._statuses, []
        return out

    # ---- formation queries
    def query_formation(self, boat: int | None = None, timeout: float = 2.0) -> dict[int, dict]:
        """Ask boat ``boat`` (or every boat) for its current formation: ``{boat: doc}`` of the replies
        received within ``timeout`` s. Error replies and unparsable ones are counted ``query_errors``."""
        self._check_open()
        target = "*" if boat is None else int(boat)
        replies = self._session.get(
            formation_query_key(self.fleet, target), target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.QueryConsolidation(zenoh.ConsolidationMode.NONE), timeout=timeout)
        out: dict[int, dict] = {}
        for reply in replies:
            ok = reply.ok
            if ok is None:
                self._counters["query_errors"] += 1
                continue
            b = boat_of_key(ok.key_expr)
            try:
                doc = loads(ok.payload.to_bytes())
            except (ValueError, UnicodeDecodeError):
                doc = None
            if b is None or not isinstance(doc, dict):
                self._counters["query_errors"] += 1
                continue
            out[b] = doc
        return out

    # ---- closing
    def close(self) -> None:
        """Undeclare every entity and close the session. Idempotent."""
        if self._closed:
            return
        self._closed = True
        entities, self._entities = self._entities, []
        for ent in reversed(entities):
            try:
                ent.undeclare()
            except Exception:  # noqa: BLE001 - the session may already be gone
                pass
        try:
            self._session.close()
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class HullLink(FleetLink):
    """A relay's link for a lost boat's hull: publishes its states on ``usv/<fleet>/<boat>/hull`` only, with no
    liveliness token and no state key, so that no follower takes it back as a neighbour while every safety
    layer keeps clear of it."""

    def __init__(self, config: BusConfig, boat: int):
        super().__init__(config)
        self.boat = boat
        try:
            self._pub = self._declare(self._session.declare_publisher(
                hull_key(self.fleet, boat), encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME, express=True))
        except BaseException:
            self.close()
            raise
        self._seq = 0

    def publish(self, s: NeighbourState) -> int:
        """Publish one hull state (seq numbered here); ``ValueError`` if the codec refuses it."""
        self._check_open()
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        self._pub.put(encode(replace(s, boat=self.boat, seq=self._seq), self.fleet_tag))
        return self._seq


class Bus(FleetLink):
    """A boat's link to its neighbours: publishes its own state, status and liveliness token,
    subscribes to exactly its neighbours' states and tokens and to formation commands, answers
    formation queries. Use from one thread (the owner's loop)."""

    def __init__(self, config: BusConfig, boat: int, neighbours: Iterable[int], hulls: Iterable[int] = (),
                 clock: Callable[[], float] | None = None):
        if not isinstance(boat, int) or isinstance(boat, bool) or not 0 <= boat <= 255:
            raise ValueError(f"boat: must be an id 0..255, got {boat!r}")
        nbs = []
        for n in neighbours:
            if not isinstance(n, int) or isinstance(n, bool) or not 0 <= n <= 255:
                raise ValueError(f"neighbours: ids must be 0..255, got {n!r}")
            if n == boat:
                raise ValueError(f"neighbours: boat {boat} cannot be its own neighbour")
            if n not in nbs:
                nbs.append(n)
        self.boat = boat
        self.neighbour_ids: tuple[int, ...] = tuple(nbs)
        self.clock = clock      # the receiver's fleet clock: states stamped beyond max_clock_skew_s are dropped
        self.table = NeighbourTable(nbs, fleet_tag(config.fleet), config.stale_after_s, config.lost_after_s,
                                    config.accel_filter_s, config.max_clock_skew_s)
        # hulls relayed for boats whose daemons are lost (``usvctl relay --hull``): obstacles only, no token
        self.hull_ids = tuple(h for h in dict.fromkeys(hulls) if h != boat)
        self.hulls = NeighbourTable(self.hull_ids, fleet_tag(config.fleet), config.stale_after_s, config.lost_after_s,
                                    config.accel_filter_s, config.max_clock_skew_s)
        for h in self.hull_ids:
            self.hulls.on_alive(h, True)
        self._hull_subs: list[tuple[int, Any]] = []
        self._seq = 0
        self._commands: deque[dict] = deque()
        self._holds: deque[dict] = deque()
        self._formation_provider: Callable[[], Any] | None = None
        self._state_subs: list[tuple[int, Any]] = []
        self._alive_subs: list[tuple[int, Any]] = []
        super().__init__(config)
        try:
            s, fleet = self._session, self.fleet
            self._state_pub = self._declare(s.declare_publisher(
                state_key(fleet, boat), encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME, express=True))
            self._status_pub = self._declare(s.declare_publisher(
                status_key(fleet, boat), encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.DATA))
            for n in nbs:
                self._state_subs.append((n, self._declare(s.declare_subscriber(
                    state_key(fleet, n), zenoh.handlers.RingChannel(STATE_QUEUE)))))
                self._alive_subs.append((n, self._declare(s.liveliness().declare_subscriber(
                    alive_key(fleet, n), zenoh.handlers.RingChannel(EVENT_QUEUE), history=True))))
            for h in self.hull_ids:
                self._hull_subs.append((h, self._declare(s.declare_subscriber(
                    hull_key(fleet, h), zenoh.handlers.RingChannel(STATE_QUEUE)))))
            self._formation_sub = self._declare(s.declare_subscriber(
                formation_command_key(fleet), zenoh.handlers.RingChannel(EVENT_QUEUE)))
            self._hold_sub = self._declare(s.declare_subscriber(
                hold_all_key(fleet), zenoh.handlers.RingChannel(EVENT_QUEUE)))
            self._queryable = self._declare(s.declare_queryable(
                formation_query_key(fleet, boat), zenoh.handlers.RingChannel(EVENT_QUEUE), complete=True))
            self._token = self._declare(s.liveliness().declare_token(alive_key(fleet, boat)))
        except BaseException:
            self.close()
            raise

    # ---- draining Zenoh's channels
    def poll(self) -> None:
        """Tokens and states into ``table``, formation commands into the queue, queries answered."""
        if self._closed:
            return
        for n, sub in self._alive_subs:
            for sample in _drain(sub):
                self.table.on_alive(n, sample.kind == zenoh.SampleKind.PUT)
        now = self.clock() if self.clock is not None else None
        for n, sub in self._state_subs:
            for sample in _drain(sub):
                self.table.on_payload(n, sample.payload.to_bytes(), now)
        for h, sub in self._hull_subs:
            for sample in _drain(sub):
                self.hulls.on_payload(h, sample.payload.to_bytes(), now)
        for sample in _drain(self._formation_sub):
            try:
                cmd = parse_formation_command(loads(sample.payload.to_bytes()))
            except (ValueError, UnicodeDecodeError) as e:
                self._drop("formation_dropped", f"formation command: {e}")
                continue
            self._counters["formation_received"] += 1
            self._commands.append(cmd)
        for sample in _drain(self._hold_sub):
            try:
                hold = parse_hold_command(loads(sample.payload.to_bytes()))
            except (ValueError, UnicodeDecodeError) as e:
                self._drop("hold_dropped", f"hold: {e}")
                continue
            self._counters["hold_received"] += 1
            self._holds.append(hold)
        for query in _drain(self._queryable):
            self._answer(query)
        super().poll()

    def _answer(self, query) -> None:
        with query:
            provider = self._formation_provider
            try:
                if provider is None:
                    raise LookupError("this boat serves no formation")
                doc = dumps(provider())
            except Exception as e:  # noqa: BLE001 - any provider failure is an error reply, counted
                self._drop("query_errors", f"formation provider: {type(e).__name__}: {e}")
                query.reply_err(dumps({"error": f"{type(e).__name__}: {e}"}))
                return
            query.reply(formation_query_key(self.fleet, self.boat), doc, encoding=zenoh.Encoding.APPLICATION_JSON)
            self._counters["queries_served"] += 1

    @property
    def counters(self) -> dict[str, int]:
        self.poll()
        return {**self._counters, **self.table.counters}

    @property
    def last_drop(self) -> str | None:
        return self._last_drop or self.table.last_drop

    @last_drop.setter
    def last_drop(self, value: str | None) -> None:
        self._last_drop = value

    # ---- own state and status
    def publish_state(self, s: NeighbourState) -> int:
        """Publish ``s`` as this boat's state (its ``boat`` and ``seq`` are replaced by the bus's own);
        returns the sequence number used. ``ValueError`` if a field cannot be encoded."""
        self._check_open()
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFFFFFF
        self._state_pub.put(encode(replace(s, boat=self.boat, seq=seq), self.fleet_tag))
        self._counters["published_states"] += 1
        return seq

    def publish_status(self, doc: Mapping) -> None:
        """Publish ``doc`` as JSON on ``usv/<fleet>/<boat>/status`` (non-finite floats become null)."""
        self._check_open()
        self._status_pub.put(dumps(dict(doc)))

    # ---- formation commands and queries
    def take_formation_commands(self) -> list[dict]:
        """The valid formation commands received since the last call, oldest first."""
        self.poll()
        out = list(self._commands)
        self._commands.clear()
        return out

    def take_hold_commands(self) -> list[dict]:
        """The valid HOLD ALL documents received since the last call, oldest first."""
        self.poll()
        out = list(self._holds)
        self._holds.clear()
        return out

    def serve_formation(self, provider: Callable[[], Any]) -> None:
        """Answer queries on ``usv/<fleet>/<boat>/formation`` with ``provider()`` as JSON, during ``poll``.
        Calling it again replaces the provider. A provider that raises makes an error reply (counted)."""
        self._check_open()
        self._formation_provider = provider

    # ---- what the daemon asks (each polls first)
    def neighbour(self, boat: int, now: float) -> tuple[NeighbourState | None, str]:
        """Neighbour ``boat``'s state extrapolated to fleet time ``now`` and its freshness ("fresh" | "stale"
        | "lost"; state None when lost). ``KeyError`` if not a neighbour."""
        self.poll()
        return self.table.neighbour(boat, now)

    def last_state(self, boat: int) -> NeighbourState | None:
        self.poll()
        return self.table.last_state(boat)

    def alive(self, boat: int) -> bool:
        self.poll()
        return self.table.alive(boat)

    def newest_hull(self, boat: int):
        """The newest state of a hull: the boat's own (its daemon) or a relay's, whichever is newer."""
        own = self.table.last_state(boat) if boat in self.table.ids else None
        relayed = self.hulls.last_state(boat) if boat in self.hulls.ids else None
        if own is None or (relayed is not None and relayed.stamp > own.stamp):
            return relayed
        return own

    def neighbour_report(self, now: float, ids: Iterable[int] | None = None) -> dict[str, dict]:
        """The table's report (``NeighbourTable.report``) of ``ids`` (default: every boat heard)."""
        self.poll()
        return self.table.report(now, ids)
