"""The neighbour bus: boats' states, statuses and formation commands over Zenoh (eclipse-zenoh 1.x).

Key expressions (``<fleet>`` is one key chunk of ``[A-Za-z0-9_.-]``, ``<boat>`` the decimal id 0-255)::

    usv/<fleet>/<boat>/state      binary state, ``usvctl.core.state_codec`` (55 bytes, version 1),
                                  published by each boat at its control rate (20-50 Hz)
    usv/<fleet>/<boat>/alive      liveliness token of each boat's daemon (declared by ``Bus``)
    usv/<fleet>/<boat>/status     JSON object (mode, law, errors, saturation, neighbours, failsafe...),
                                  whatever dict the daemon passes to ``Bus.publish_status``
    usv/<fleet>/formation         JSON formation command {"shape", "at", "over", "profile", "epoch"}
    usv/<fleet>/<boat>/formation  queryable: the boat's current formation, JSON (``serve_formation``)

API::

    cfg = BusConfig.from_mapping(fleet_yaml["zenoh"], where="fleet.yaml: zenoh", fleet="alpha")
    with Bus(cfg, boat=2, neighbours=[1]) as bus:           # declares token, publisher, subscribers
        bus.on_formation(lambda cmd: ...)                     # validated command dicts
        bus.serve_formation(lambda: {"shape": ..., "epoch": ...})
        while running:
            bus.publish_state(NeighbourState(boat=2, epoch=e, seq=0, stamp=t, x=..., ...))
            state, status = bus.neighbour(1, now=t)           # extrapolated to t; "fresh"|"stale"|"lost"
            bus.publish_status({"mode": ..., "neighbours": bus.neighbour_report(t)})
    # ground tools (no boat identity):
    with FleetLink(cfg) as link:
        link.subscribe_statuses(lambda boat, doc: ...)
        link.publish_formation({"shape": "triangle", "at": 120.0, "over": "auto", "epoch": 3})
        link.query_formation()                                 # {boat: formation doc}
    router = run_router(cfg)  ...  router.close()              # a Zenoh session in router mode

``Bus.publish_state`` sets ``boat`` (the bus's own) and ``seq`` (its own counter) in what it sends.

Freshness. The bus never reads a clock for it: the caller passes ``now`` in fleet time, the clock of
the timestamps. age = now - stamp of the newest state received (by stamp; older or repeated stamps are
dropped and counted ``dropped_old``):

    fresh   token alive and |age| <= stale_after_s (default 0.5 s)
    stale   token alive and stale_after_s < |age| <= lost_after_s
    lost    never heard, or token gone, or |age| > lost_after_s (default 3 s)

``neighbour`` returns the state extrapolated to ``now`` (constant acceleration over the age) when fresh
or stale, and ``None`` when lost. Liveliness sees a killed peer at once (its links close), a frozen or
unplugged one only when its lease (``lease_s``, Zenoh ``transport/link/tx/lease``) ends; the
timestamps make it stale long before that. The lease that counts is the one the *frozen* node
announced (measured with zenoh 1.10: receiver 2 s / sender 10 s -> token gone after 10 s; receiver
10 s / sender 2 s -> after 2 s), so every boat of a fleet should use the fleet's ``lease_s``.

A neighbour that does not send its acceleration (flag bit clear, e.g. a plain MAVLink vessel relayed
as leader) gets one estimated by the receiver from successive states: finite differences of
(vx, vy, omega), low-pass filtered with time constant ``accel_filter_s`` (0 = raw differences),
restarted after a gap longer than ``stale_after_s``.

Radio budget: a state is 55 payload bytes and 71 bytes in the Zenoh TCP stream
(benchmarks/bench_bus.py), i.e. 28 kbit/s per boat at 50 Hz and 11 kbit/s at 20 Hz before IP/TCP
headers; on a shared telemetry radio of a few tens of kbit/s publish at 20 Hz or less.

Drops never raise in a Zenoh callback; they are counted in ``counters`` (a snapshot dict):

    received            states accepted
    dropped_malformed   wrong size, reserved flags, non-finite numbers (and empty payloads)
    dropped_version     unknown schema version
    dropped_foreign     another fleet's tag, or a boat id that is not the one in the key
    dropped_old         stamp not newer than the last accepted one (duplicates, reordering);
                        after the neighbour's token has gone, its next state starts afresh
                        (a restarted daemon may restart its seq, and its clock)
    seq_gaps            states missed, from the sequence numbers
    liveliness_events   token appearances and disappearances seen
    formation_received / formation_dropped, status_received / status_dropped,
    queries_served / query_errors, callback_errors (a user callback raised)

``last_drop`` holds the reason of the latest drop (for the status document).

Zenoh configuration (``BusConfig.zenoh_settings`` lists the keys set, all checked against
eclipse-zenoh 1.10 by tests/links): ``mode``; ``listen/endpoints``, ``connect/endpoints`` (explicit
endpoints such as ``tcp/127.0.0.1:7447``, ``tls/127.0.0.1:7448``); ``scouting/multicast/enabled``
always false; ``transport/link/tx/lease`` (ms) and ``transport/link/tx/keep_alive``;
TLS: ``transport/link/tls/root_ca_certificate``, ``listen_certificate``, ``listen_private_key``,
``connect_certificate``, ``connect_private_key``, ``enable_mtls``, ``verify_name_on_connect``;
user/password: ``transport/auth/usrpwd/user``, ``password``, ``dictionary_file`` (lines
``user:password``; a node that accepts connections checks them against it). With ``mutual: true``
and a dictionary on every listening boat, a node without a certificate of the fleet's CA, or without
a user/password of the dictionary, gets no Zenoh session at all: its publications reach nobody
(tests/links: wrong password, unknown user, certificate of another CA, no credentials).

The fleet YAML ``zenoh:`` section (``BusConfig.from_mapping``; ``fleet`` comes from the caller or
a ``fleet:`` key of the section)::

    zenoh:
      mode: peer                 # peer (default) | client (to a router) | router
      listen: [tls/0.0.0.0:7448]
      connect: [tls/10.0.0.1:7448, tls/10.0.0.2:7448]
      lease_s: 10.0              # Zenoh link lease; a frozen peer's token goes after this
      keep_alive: 4              # keep-alives per lease
      stale_after_s: 0.5
      lost_after_s: 3.0
      accel_filter_s: 0.1
      tls: {root_ca: ca.pem, certificate: boat2.pem, private_key: boat2.key, mutual: true,
            verify_name: true}
      auth: {user: boat2, password: ..., dictionary_file: fleet-users.txt}

Topology. In peer mode Zenoh routes only a node's own traffic (routing mode peer_to_peer): two boats
exchange data only over a direct link. Give every boat a listen endpoint and connect it to (some of)
the others; gossip scouting (left on) tells each peer the listen endpoints of the peers it meets, so
the mesh completes itself. A node without a listen endpoint is reachable only by those it connects
to. With a router, every boat is a client of it and the router forwards.

Relative paths are taken from ``base_dir`` (the YAML's folder) when given. In client mode
opening fails at once (``ConnectionError``) if no router answers on the connect endpoints: the daemon
decides whether to retry; in peer mode it returns and keeps retrying the connect endpoints in the
background. A listen endpoint that cannot be bound is a ``ConnectionError`` too.

Closing. A Zenoh session left open keeps the process from exiting (its callback thread is not a
daemon thread). ``close()`` (also ``__exit__``) undeclares everything and closes the session; it is
idempotent and must not be called from inside a bus callback. As a safety net, links still open when
the interpreter shuts down are closed before it waits for threads. A daemon that wants to stop on
SIGTERM installs a handler that raises (``signal.signal(SIGTERM, lambda *_: sys.exit(0))``) around
``with Bus(...)``.

Router: ``run_router(cfg)`` opens a session in router mode on ``cfg.listen`` (zenohd is not needed);
``python -m usvctl.adapters.zenoh_bus router --fleet F --listen tcp/0.0.0.0:7447 [--config fleet.yaml]`` runs
one until SIGINT/SIGTERM.

Threading: Zenoh calls the callbacks on its own threads; the neighbour table is under a lock, and user
callbacks (``on_formation``, ``subscribe_statuses``, ``serve_formation`` providers) run on those
threads and should return quickly.
"""

from __future__ import annotations

import json
import math
import os
import re
import threading
import weakref
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import zenoh

from usvctl.core.state_codec import (
    STATE_SIZE, ForeignPayload, NeighbourState, decode, encode, fleet_tag,
)

__all__ = [
    "BusConfig", "Bus", "FleetLink", "NeighbourState", "run_router", "parse_formation_command",
    "state_key", "alive_key", "status_key", "formation_command_key", "formation_query_key",
    "FRESH", "STALE", "LOST", "STATE_SIZE",
]

FRESH, STALE, LOST = "fresh", "stale", "lost"
MAX_JSON_BYTES = 65536
FORMATION_PROFILES = ("step", "values", "slots")

_FLEET_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_ENDPOINT_RE = re.compile(r"^(tcp|tls|udp|quic|ws|unixsock-stream|unixpipe|vsock|serial)/\S+$")
_MODES = ("peer", "client", "router")


# --------------------------------------------------------------------------------------------------
# key expressions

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


def _boat_of_key(key: str) -> int | None:
    parts = str(key).split("/")
    if len(parts) == 4 and parts[2].isdigit():
        b = int(parts[2])
        return b if 0 <= b <= 255 else None
    return None


# --------------------------------------------------------------------------------------------------
# configuration

def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_TLS_KEYS = {"root_ca", "certificate", "private_key", "mutual", "verify_name"}
_AUTH_KEYS = {"user", "password", "dictionary_file"}


def _path(v: Any, name: str, base_dir: Path | None) -> str:
    if not isinstance(v, (str, os.PathLike)) or not str(v):
        raise ValueError(f"{name}: must be a file path, got {v!r}")
    p = Path(v)
    if base_dir is not None and not p.is_absolute():
        p = base_dir / p
    if not p.is_file():
        raise ValueError(f"{name}: no such file {str(p)!r}")
    return str(p)


def _tls(m: Any, base_dir: Path | None) -> dict | None:
    if m is None:
        return None
    if not isinstance(m, Mapping):
        raise ValueError(f"tls: must be a mapping, got {m!r}")
    unknown = set(m) - _TLS_KEYS
    if unknown:
        raise ValueError(f"tls.{sorted(unknown)[0]}: unknown key (known: {', '.join(sorted(_TLS_KEYS))})")
    if "root_ca" not in m:
        raise ValueError("tls.root_ca: required (the fleet's CA certificate)")
    out = {"root_ca": _path(m["root_ca"], "tls.root_ca", base_dir),
           "certificate": None, "private_key": None}
    has_cert, has_key = m.get("certificate") is not None, m.get("private_key") is not None
    if has_cert != has_key:
        raise ValueError(f"tls.{'private_key' if has_cert else 'certificate'}: "
                         "certificate and private_key go together")
    if has_cert:
        out["certificate"] = _path(m["certificate"], "tls.certificate", base_dir)
        out["private_key"] = _path(m["private_key"], "tls.private_key", base_dir)
    for k, default in (("mutual", False), ("verify_name", True)):
        v = m.get(k, default)
        if not isinstance(v, bool):
            raise ValueError(f"tls.{k}: must be true or false, got {v!r}")
        out[k] = v
    if out["mutual"] and not has_cert:
        raise ValueError("tls.certificate: mutual authentication needs this node's certificate and key")
    return out


def _auth(m: Any, base_dir: Path | None) -> dict | None:
    if m is None:
        return None
    if not isinstance(m, Mapping):
        raise ValueError("auth: must be a mapping")
    unknown = set(m) - _AUTH_KEYS
    if unknown:
        raise ValueError(f"auth.{sorted(unknown)[0]}: unknown key (known: {', '.join(sorted(_AUTH_KEYS))})")
    out = {"user": None, "password": None, "dictionary_file": None}
    for k in ("user", "password"):
        v = m.get(k)
        if v is not None and (not isinstance(v, str) or not v):
            raise ValueError(f"auth.{k}: must be a non-empty string")
        out[k] = v
    if (out["user"] is None) != (out["password"] is None):
        raise ValueError(f"auth.{'password' if out['user'] is not None else 'user'}: "
                         "user and password go together")
    if m.get("dictionary_file") is not None:
        out["dictionary_file"] = _path(m["dictionary_file"], "auth.dictionary_file", base_dir)
    if out["user"] is None and out["dictionary_file"] is None:
        raise ValueError("auth: give user and password, and/or dictionary_file")
    return out


@dataclass(frozen=True)
class BusConfig:
    """Where and how a boat joins its fleet's Zenoh network, and the freshness thresholds.

    Validated on construction (``ValueError`` naming the field). ``tls`` and ``auth`` are the
    normalised mappings of ``from_mapping`` (paths resolved and checked to exist)."""

    fleet: str
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    lease_s: float = 10.0
    keep_alive: int = 4
    stale_after_s: float = 0.5
    lost_after_s: float = 3.0
    accel_filter_s: float = 0.1
    tls: dict | None = None
    auth: dict | None = field(default=None, repr=False)  # holds a password: kept out of repr

    def __post_init__(self):
        if not isinstance(self.fleet, str) or not _FLEET_RE.match(self.fleet):
            raise ValueError(f"fleet: must be a non-empty name of letters, digits, '_', '-', '.', "
                             f"got {self.fleet!r}")
        if self.mode not in _MODES:
            raise ValueError(f"mode: must be one of {', '.join(_MODES)}, got {self.mode!r}")
        for name in ("listen", "connect"):
            v = getattr(self, name)
            if isinstance(v, (str, bytes)) or not isinstance(v, Iterable):
                raise ValueError(f"{name}: must be a list of endpoints like 'tcp/127.0.0.1:7447', got {v!r}")
            v = tuple(v)
            for i, ep in enumerate(v):
                if not isinstance(ep, str) or not _ENDPOINT_RE.match(ep):
                    raise ValueError(f"{name}[{i}]: not an endpoint like 'tcp/127.0.0.1:7447': {ep!r}")
            object.__setattr__(self, name, v)
        if self.mode == "client":
            if not self.connect:
                raise ValueError("connect: client mode needs the router's endpoint(s)")
            if self.listen:
                raise ValueError("listen: a client does not listen; use peer mode or a router")
        if self.mode == "router" and not self.listen:
            raise ValueError("listen: a router needs at least one listen endpoint")
        for name in ("lease_s", "stale_after_s", "lost_after_s"):
            v = getattr(self, name)
            if not _is_number(v) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name}: must be a positive number of seconds, got {v!r}")
        if self.lease_s < 0.001:
            raise ValueError(f"lease_s: must be at least 0.001 s, got {self.lease_s!r}")
        if not (_is_number(self.accel_filter_s) and math.isfinite(self.accel_filter_s)
                and self.accel_filter_s >= 0):
            raise ValueError(f"accel_filter_s: must be a number >= 0, got {self.accel_filter_s!r}")
        if not isinstance(self.keep_alive, int) or isinstance(self.keep_alive, bool) or self.keep_alive < 1:
            raise ValueError(f"keep_alive: must be an integer >= 1, got {self.keep_alive!r}")
        if self.lost_after_s <= self.stale_after_s:
            raise ValueError(f"lost_after_s: must exceed stale_after_s ({self.stale_after_s}), "
                             f"got {self.lost_after_s!r}")
        if self.tls is not None:
            object.__setattr__(self, "tls", _tls(self.tls, None))
        if self.auth is not None:
            object.__setattr__(self, "auth", _auth(self.auth, None))
        if self.tls is None:
            for name in ("listen", "connect"):
                for i, ep in enumerate(getattr(self, name)):
                    if ep.startswith(("tls/", "quic/")):
                        raise ValueError(f"{name}[{i}]: {ep!r} needs the tls section (root_ca ...)")
        elif any(ep.startswith(("tls/", "quic/")) for ep in self.listen) and self.tls["certificate"] is None:
            raise ValueError("tls.certificate: listening on tls needs this node's certificate and key")

    @classmethod
    def from_mapping(cls, m: Mapping | None, where: str, *, fleet: str | None = None,
                     base_dir: str | os.PathLike | None = None) -> BusConfig:
        """A config from the fleet YAML ``zenoh:`` section. ``fleet`` (if given) overrides the
        mapping's ``fleet`` key; ``base_dir`` resolves relative certificate and dictionary paths.
        ``ValueError`` ``"<where>: <field>: <problem>"`` on bad input."""
        m = {} if m is None else m
        if not isinstance(m, Mapping):
            raise ValueError(f"{where}: must be a mapping, got {type(m).__name__}")
        known = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(m) - known)
        if unknown:
            raise ValueError(f"{where}: {unknown[0]}: unknown key (known: {', '.join(sorted(known))})")
        kw = dict(m)
        if fleet is not None:
            kw["fleet"] = fleet
        if "fleet" not in kw:
            raise ValueError(f"{where}: fleet: required")
        base = Path(base_dir) if base_dir is not None else None
        try:
            for name in ("listen", "connect"):
                if name in kw:
                    v = kw[name]
                    if v is None:
                        v = ()
                    elif isinstance(v, str):
                        v = (v,)
                    elif not isinstance(v, (list, tuple)):
                        raise ValueError(f"{name}: must be a list of endpoints, got {v!r}")
                    kw[name] = tuple(v)
            if "tls" in kw:
                kw["tls"] = _tls(kw["tls"], base)
            if "auth" in kw:
                kw["auth"] = _auth(kw["auth"], base)
            return cls(**kw)
        except ValueError as e:
            raise ValueError(f"{where}: {e}") from None

    def zenoh_settings(self, mode: str | None = None) -> dict[str, Any]:
        """The Zenoh 1.x configuration keys (``/``-separated paths) and values this config sets."""
        s: dict[str, Any] = {
            "mode": mode or self.mode,
            "listen/endpoints": list(self.listen),
            "connect/endpoints": list(self.connect),
            "scouting/multicast/enabled": False,
            "transport/link/tx/lease": max(1, int(round(self.lease_s * 1000))),
            "transport/link/tx/keep_alive": self.keep_alive,
        }
        if self.tls is not None:
            t = self.tls
            p = "transport/link/tls/"
            s[p + "root_ca_certificate"] = t["root_ca"]
            if t["certificate"] is not None:
                s[p + "listen_certificate"] = t["certificate"]
                s[p + "listen_private_key"] = t["private_key"]
                s[p + "connect_certificate"] = t["certificate"]
                s[p + "connect_private_key"] = t["private_key"]
            s[p + "enable_mtls"] = t["mutual"]
            s[p + "verify_name_on_connect"] = t["verify_name"]
        if self.auth is not None:
            for k in ("user", "password", "dictionary_file"):
                if self.auth[k] is not None:
                    s["transport/auth/usrpwd/" + k] = self.auth[k]
        return s

    def zenoh_config(self, mode: str | None = None) -> zenoh.Config:
        """A ``zenoh.Config`` from Zenoh's defaults with ``zenoh_settings`` inserted."""
        c = zenoh.Config()
        for key, value in self.zenoh_settings(mode).items():
            c.insert_json5(key, json.dumps(value))
        return c


# --------------------------------------------------------------------------------------------------
# JSON documents

def parse_formation_command(doc: Any) -> dict:
    """The normalised formation command ``{"shape", "at", "over", "profile", "epoch"}``.

    shape: non-empty string; at: fleet time (s, >= 0); over: seconds >= 0 or "auto" (default);
    profile: step | values | slots (default slots); epoch: integer 0..65535 (carried by the states).
    ``ValueError`` naming the field otherwise (unknown keys too)."""
    if not isinstance(doc, dict):
        raise ValueError(f"formation command must be a JSON object, got {type(doc).__name__}")
    unknown = sorted(set(doc) - {"shape", "at", "over", "profile", "epoch"})
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown key")
    for k in ("shape", "at", "epoch"):
        if k not in doc:
            raise ValueError(f"{k}: required")
    shape = doc["shape"]
    if not isinstance(shape, str) or not shape:
        raise ValueError(f"shape: must be a non-empty string, got {shape!r}")
    at = doc["at"]
    if not _is_number(at) or not math.isfinite(at) or at < 0:
        raise ValueError(f"at: must be a fleet time >= 0, got {at!r}")
    over = doc.get("over", "auto")
    if over != "auto" and (not _is_number(over) or not math.isfinite(over) or over < 0):
        raise ValueError(f"over: must be seconds >= 0 or 'auto', got {over!r}")
    profile = doc.get("profile", "slots")
    if profile not in FORMATION_PROFILES:
        raise ValueError(f"profile: must be one of {', '.join(FORMATION_PROFILES)}, got {profile!r}")
    epoch = doc["epoch"]
    if not isinstance(epoch, int) or isinstance(epoch, bool) or not 0 <= epoch <= 0xFFFF:
        raise ValueError(f"epoch: must be an integer 0..65535, got {epoch!r}")
    return {"shape": shape, "at": float(at), "over": over if over == "auto" else float(over),
            "profile": profile, "epoch": epoch}


def _jsonable(v: Any) -> Any:
    """Non-finite floats -> None (JSON has no NaN), numpy scalars/arrays -> Python, tuples -> lists."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "tolist") and callable(v.tolist):  # numpy
        return _jsonable(v.tolist())
    return v


def _dumps(doc: Any) -> bytes:
    return json.dumps(_jsonable(doc), allow_nan=False, separators=(",", ":")).encode("utf-8")


def _loads(payload: bytes) -> Any:
    if len(payload) > MAX_JSON_BYTES:
        raise ValueError(f"JSON document of {len(payload)} bytes exceeds {MAX_JSON_BYTES}")
    return json.loads(payload.decode("utf-8"))


# --------------------------------------------------------------------------------------------------
# exit safety net

_open_links: "weakref.WeakSet[FleetLink]" = weakref.WeakSet()
_hook_lock = threading.Lock()
_hook_installed = False
_log_initialised = False


def _close_open_links() -> None:
    for link in list(_open_links):
        try:
            link.close()
        except Exception:
            pass


def _install_exit_hook() -> None:
    """Close links still open at interpreter shutdown *before* Python joins non-daemon threads
    (Zenoh's callback thread is one, so atexit would come too late)."""
    global _hook_installed, _log_initialised
    with _hook_lock:
        if not _log_initialised:
            try:
                zenoh.init_log_from_env_or("error")
            except Exception:
                pass
            _log_initialised = True
        if _hook_installed:
            return
        register = getattr(threading, "_register_atexit", None)
        if register is not None:
            register(_close_open_links)
        else:  # pragma: no cover - CPython < 3.9
            import atexit
            atexit.register(_close_open_links)
        _hook_installed = True


def run_router(config: BusConfig) -> zenoh.Session:
    """A Zenoh session in router mode listening on ``config.listen`` (with the config's TLS, auth and
    lease): the router for client-mode boats, instead of zenohd. Close it when done (it is a context
    manager)."""
    if not config.listen:
        raise ValueError("listen: a router needs at least one listen endpoint")
    _install_exit_hook()
    return zenoh.open(config.zenoh_config(mode="router"))


# --------------------------------------------------------------------------------------------------
# the links

class FleetLink:
    """A session on the fleet's bus without a boat identity: statuses, formation commands and
    formation queries. Ground tools (``usvctl formation``) use it; ``Bus`` extends it."""

    def __init__(self, config: BusConfig):
        if not isinstance(config, BusConfig):
            raise TypeError("config must be a BusConfig")
        self.config = config
        self.fleet = config.fleet
        self.fleet_tag = fleet_tag(config.fleet)
        self._lock = threading.Lock()
        self._counters: dict[str, int] = {k: 0 for k in (
            "received", "dropped_malformed", "dropped_version", "dropped_foreign", "dropped_old",
            "seq_gaps", "liveliness_events", "formation_received", "formation_dropped",
            "status_received", "status_dropped", "queries_served", "query_errors",
            "callback_errors", "published_states")}
        self.last_drop: str | None = None
        self._entities: list[Any] = []
        self._closed = False
        self._formation_callbacks: list[Callable[[dict], Any]] = []
        self._formation_sub = None
        _install_exit_hook()
        try:
            self._session = zenoh.open(config.zenoh_config())
        except zenoh.ZError as e:
            raise ConnectionError(
                f"fleet {config.fleet}: cannot open a Zenoh session in {config.mode} mode (listen "
                f"{list(config.listen)}, connect {list(config.connect)}): {e}") from e
        _open_links.add(self)

    # ---- bookkeeping
    @property
    def counters(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counters)

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def session(self) -> zenoh.Session:
        return self._session

    def _count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counters[name] = self._counters.get(name, 0) + n

    def _drop(self, counter: str, reason: str) -> None:
        with self._lock:
            self._counters[counter] = self._counters.get(counter, 0) + 1
            self.last_drop = reason

    def _declare(self, obj: Any) -> Any:
        self._entities.append(obj)
        return obj

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the bus is closed")

    def _guarded(self, fn: Callable[[Any], None]) -> Callable[[Any], None]:
        """A Zenoh callback that never raises and does nothing once the link is closed."""
        def cb(arg: Any) -> None:
            if self._closed:
                return
            try:
                fn(arg)
            except Exception as e:  # never let anything escape into Zenoh's thread
                self._drop("callback_errors", f"{type(e).__name__}: {e}")
        return cb

    # ---- formation commands
    def publish_formation(self, cmd: Mapping) -> dict:
        """Validate ``cmd`` (``parse_formation_command``) and publish it on ``usv/<fleet>/formation``;
        returns the normalised command. ``ValueError`` if invalid (nothing is sent)."""
        self._check_open()
        doc = parse_formation_command(dict(cmd))
        self._session.put(formation_command_key(self.fleet), _dumps(doc),
                          encoding=zenoh.Encoding.APPLICATION_JSON,
                          congestion_control=zenoh.CongestionControl.BLOCK,
                          priority=zenoh.Priority.INTERACTIVE_HIGH)
        return doc

    def on_formation(self, callback: Callable[[dict], Any]) -> None:
        """Call ``callback(cmd)`` with each valid formation command (normalised dict) received on
        ``usv/<fleet>/formation``; malformed ones are dropped and counted ``formation_dropped``."""
        self._check_open()
        with self._lock:
            self._formation_callbacks.append(callback)
            need_sub = self._formation_sub is None
        if need_sub:
            self._formation_sub = self._declare(self._session.declare_subscriber(
                formation_command_key(self.fleet), self._guarded(self._on_formation_sample)))

    def _on_formation_sample(self, sample: zenoh.Sample) -> None:
        try:
            doc = parse_formation_command(_loads(sample.payload.to_bytes()))
        except (ValueError, UnicodeDecodeError) as e:
            self._drop("formation_dropped", f"formation command: {e}")
            return
        self._count("formation_received")
        with self._lock:
            callbacks = list(self._formation_callbacks)
        for cb in callbacks:
            try:
                cb(dict(doc))
            except Exception as e:
                self._drop("callback_errors", f"formation callback: {type(e).__name__}: {e}")

    # ---- statuses
    def subscribe_statuses(self, callback: Callable[[int, dict], Any]) -> None:
        """Call ``callback(boat, doc)`` with every boat's status on ``usv/<fleet>/*/status``;
        malformed documents are dropped and counted ``status_dropped``."""
        self._check_open()

        def on_sample(sample: zenoh.Sample) -> None:
            boat = _boat_of_key(sample.key_expr)
            try:
                if boat is None:
                    raise ValueError(f"key {sample.key_expr} has no boat id")
                doc = _loads(sample.payload.to_bytes())
                if not isinstance(doc, dict):
                    raise ValueError("status must be a JSON object")
            except (ValueError, UnicodeDecodeError) as e:
                self._drop("status_dropped", f"status: {e}")
                return
            self._count("status_received")
            try:
                callback(boat, doc)
            except Exception as e:
                self._drop("callback_errors", f"status callback: {type(e).__name__}: {e}")

        self._declare(self._session.declare_subscriber(status_key(self.fleet, "*"),
                                                       self._guarded(on_sample)))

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
                self._count("query_errors")
                continue
            b = _boat_of_key(ok.key_expr)
            try:
                doc = _loads(ok.payload.to_bytes())
            except (ValueError, UnicodeDecodeError):
                doc = None
            if b is None or not isinstance(doc, dict):
                self._count("query_errors")
                continue
            out[b] = doc
        return out

    # ---- closing
    def close(self) -> None:
        """Undeclare every entity and close the session. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            entities, self._entities = self._entities, []
        for ent in reversed(entities):
            try:
                ent.undeclare()
            except Exception:
                pass
        try:
            self._session.close()
        except Exception:
            pass
        _open_links.discard(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Track:
    """What the bus knows of one neighbour."""

    __slots__ = ("state", "alive", "est", "last_seq", "fresh_start")

    def __init__(self):
        self.fresh_start = False                    # token went away: next state not ordered
        self.state: NeighbourState | None = None   # newest accepted, with estimated accelerations
        self.last_seq: int | None = None            # seq of the last well-formed state, even if old
        self.alive = False                          # liveliness token seen and not withdrawn
        self.est: tuple[float, float, float] | None = None  # filtered (ax, ay, alpha) estimate


class Bus(FleetLink):
    """A boat's link to its neighbours: publishes its own state, status and liveliness token,
    subscribes to exactly its neighbours' states and tokens, answers formation queries."""

    def __init__(self, config: BusConfig, boat: int, neighbours: Iterable[int]):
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
        self._tracks = {n: _Track() for n in nbs}
        self._seq = 0
        self._formation_provider: Callable[[], Any] | None = None
        self._queryable = None
        super().__init__(config)
        try:
            s = self._session
            fleet = self.fleet
            self._state_pub = self._declare(s.declare_publisher(
                state_key(fleet, boat), encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.REAL_TIME,
                express=True))
            self._status_pub = self._declare(s.declare_publisher(
                status_key(fleet, boat), encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.DROP, priority=zenoh.Priority.DATA))
            for n in nbs:
                self._declare(s.declare_subscriber(
                    state_key(fleet, n), self._guarded(self._state_cb(n))))
                self._declare(s.liveliness().declare_subscriber(
                    alive_key(fleet, n), self._guarded(self._alive_cb(n)), history=True))
            self._token = self._declare(s.liveliness().declare_token(alive_key(fleet, boat)))
        except BaseException:
            self.close()
            raise

    # ---- own state and status
    def publish_state(self, s: NeighbourState) -> int:
        """Publish ``s`` as this boat's state (its ``boat`` and ``seq`` are replaced by the bus's own);
        returns the sequence number used. ``ValueError`` if a field cannot be encoded."""
        self._check_open()
        with self._lock:
            seq = self._seq
            self._seq = (self._seq + 1) & 0xFFFFFFFF
        payload = encode(replace(s, boat=self.boat, seq=seq), self.fleet_tag)
        self._state_pub.put(payload)
        self._count("published_states")
        return seq

    def publish_status(self, doc: Mapping) -> None:
        """Publish ``doc`` as JSON on ``usv/<fleet>/<boat>/status`` (non-finite floats become null)."""
        self._check_open()
        self._status_pub.put(_dumps(dict(doc)))

    # ---- formation queryable
    def serve_formation(self, provider: Callable[[], Any]) -> None:
        """Answer queries on ``usv/<fleet>/<boat>/formation`` with ``provider()`` as JSON. Calling it
        again replaces the provider. A provider that raises makes an error reply (counted)."""
        self._check_open()
        with self._lock:
            self._formation_provider = provider
            need = self._queryable is None
        if need:
            key = formation_query_key(self.fleet, self.boat)

            def on_query(query: zenoh.Query) -> None:
                with query:
                    try:
                        doc = _dumps(self._formation_provider())
                    except Exception as e:
                        self._drop("query_errors", f"formation provider: {type(e).__name__}: {e}")
                        query.reply_err(_dumps({"error": f"{type(e).__name__}: {e}"}))
                        return
                    query.reply(key, doc, encoding=zenoh.Encoding.APPLICATION_JSON)
                    self._count("queries_served")

            self._queryable = self._declare(self._session.declare_queryable(
                key, self._guarded(on_query), complete=True))

    # ---- receiving
    def _state_cb(self, n: int) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            self._on_state(n, sample.payload.to_bytes())
        return cb

    def _alive_cb(self, n: int) -> Callable[[zenoh.Sample], None]:
        def cb(sample: zenoh.Sample) -> None:
            alive = sample.kind == zenoh.SampleKind.PUT
            with self._lock:
                t = self._tracks[n]
                t.alive = alive
                if not alive:            # its daemon is gone: whatever comes next is a new life
                    t.fresh_start = True  # (seq and clock may restart): no ordering against the old
                    t.last_seq = None
                    t.est = None
                self._counters["liveliness_events"] += 1
        return cb

    def _on_state(self, n: int, payload: bytes) -> None:
        """Decode, check and store one state of neighbour ``n`` (the boat of the key it came on)."""
        try:
            s = decode(payload, self.fleet_tag)
            if s.boat != n:
                raise ForeignPayload(f"boat id {s.boat} in a state on the key of boat {n}")
        except ValueError as e:
            self._drop(getattr(e, "counter", "dropped_malformed"), f"state from boat {n}: {e}")
            return
        with self._lock:
            track = self._tracks[n]
            prev = track.state
            if track.last_seq is not None:
                gap = (s.seq - track.last_seq) & 0xFFFFFFFF
                if 1 < gap < 0x80000000:       # forward jump; a backward one is a restart or reorder
                    self._counters["seq_gaps"] += gap - 1
            track.last_seq = s.seq
            if track.fresh_start:
                prev = None
                track.fresh_start = False
            if prev is not None and s.stamp <= prev.stamp:
                self._counters["dropped_old"] += 1
                self.last_drop = (f"state from boat {n}: stamp {s.stamp} not newer than "
                                  f"{prev.stamp}")
                return
            if s.accel_valid:
                track.est = None
            else:
                s = self._with_estimate(track, prev, s)
            track.state = s
            self._counters["received"] += 1

    def _with_estimate(self, track: _Track, prev: NeighbourState | None,
                       s: NeighbourState) -> NeighbourState:
        """``s`` with (ax, ay, alpha) estimated from the previous state (lock held)."""
        dt = s.stamp - prev.stamp if prev is not None else 0.0
        if prev is None or not 0.0 < dt <= self.config.stale_after_s:
            track.est = None
            return replace(s, ax=0.0, ay=0.0, alpha=0.0)
        raw = ((s.vx - prev.vx) / dt, (s.vy - prev.vy) / dt, (s.omega - prev.omega) / dt)
        if track.est is None:
            est = raw
        else:
            k = dt / (self.config.accel_filter_s + dt)
            est = tuple(e + k * (r - e) for e, r in zip(track.est, raw))
        track.est = est
        return replace(s, ax=est[0], ay=est[1], alpha=est[2])

    # ---- what the daemon asks
    def _classify(self, track: _Track, now: float) -> tuple[NeighbourState | None, str, float | None]:
        s = track.state
        if s is None:
            return None, LOST, None
        age = now - s.stamp
        if not track.alive or not abs(age) <= self.config.lost_after_s:
            return None, LOST, age
        status = FRESH if abs(age) <= self.config.stale_after_s else STALE
        return s, status, age

    def neighbour(self, boat: int, now: float) -> tuple[NeighbourState | None, str]:
        """Neighbour ``boat``'s state extrapolated to fleet time ``now`` and its freshness
        ("fresh" | "stale" | "lost"; state None when lost). ``KeyError`` if not a neighbour."""
        with self._lock:
            s, status, _ = self._classify(self._tracks[boat], now)
        return (s.extrapolate(now) if s is not None else None), status

    def neighbours(self, now: float) -> dict[int, tuple[NeighbourState | None, str]]:
        """``neighbour(n, now)`` for every neighbour."""
        return {n: self.neighbour(n, now) for n in self.neighbour_ids}

    def last_state(self, boat: int) -> NeighbourState | None:
        """The newest state received from ``boat``, not extrapolated (even when lost)."""
        with self._lock:
            return self._tracks[boat].state

    def alive(self, boat: int) -> bool:
        """Whether ``boat``'s liveliness token is present."""
        with self._lock:
            return self._tracks[boat].alive

    def neighbour_report(self, now: float) -> dict[str, dict]:
        """Per neighbour (JSON-ready, for the status document): status, age (s), seq, epoch,
        token, and where the acceleration comes from ("sent" | "estimated")."""
        out = {}
        with self._lock:
            for n in self.neighbour_ids:
                t = self._tracks[n]
                _, status, age = self._classify(t, now)
                s = t.state
                out[str(n)] = {
                    "status": status, "age": age, "token": t.alive,
                    "seq": None if s is None else s.seq, "epoch": None if s is None else s.epoch,
                    "accel": None if s is None else ("sent" if s.accel_valid else "estimated"),
                }
        return out


# --------------------------------------------------------------------------------------------------
# python -m usvctl.adapters.zenoh_bus router ...

def main(argv: list[str] | None = None) -> int:
    import argparse
    import signal
    import sys
    import time

    ap = argparse.ArgumentParser(prog="python -m usvctl.adapters.zenoh_bus",
                                 description="Run a Zenoh router for a usvctl fleet (instead of zenohd).")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("router", help="run a router session until SIGINT/SIGTERM")
    r.add_argument("--config", help="fleet YAML with a 'zenoh:' section (tls, auth, lease...)")
    r.add_argument("--fleet", help="fleet name (overrides the YAML's)")
    r.add_argument("--listen", action="append", default=[], help="endpoint, e.g. tcp/0.0.0.0:7447")
    args = ap.parse_args(argv)
    section: dict = {}
    base = None
    if args.config:
        import yaml
        with open(args.config) as f:
            doc = yaml.safe_load(f) or {}
        section = dict(doc.get("zenoh") or {})
        section.setdefault("fleet", doc.get("fleet", doc.get("name")))
        base = Path(args.config).parent
    if args.listen:
        section["listen"] = args.listen
    section["mode"] = "router"
    section.pop("connect", None)
    try:
        cfg = BusConfig.from_mapping(section, args.config or "command line", fleet=args.fleet
                                     or section.get("fleet") or "fleet", base_dir=base)
    except ValueError as e:
        print(e, file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with run_router(cfg):
        print(f"router for fleet {cfg.fleet} on {', '.join(cfg.listen)}", flush=True)
        while not stop.is_set():
            time.sleep(0.2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
