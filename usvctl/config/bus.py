"""The fleet file's ``zenoh:`` section: where and how a member joins the fleet's bus (pure, no Zenoh).

    zenoh:
      mode: peer                 # peer (default) | client (to a router) | router
      listen: [tls/0.0.0.0:7448]
      connect: [tls/10.0.0.1:7448, tls/10.0.0.2:7448]
      lease_s: 10.0              # Zenoh link lease; a frozen peer's token goes after this
      keep_alive: 4              # keep-alives per lease
      stale_after_s: 0.5         # freshness of the neighbours' states (usvctl.core.neighbours)
      lost_after_s: 3.0
      accel_filter_s: 0.1
      tls: {root_ca: ca.pem, certificate: boat2.pem, private_key: boat2.key, mutual: true, verify_name: true}
      auth: {user: boat2, password: ..., dictionary_file: fleet-users.txt}
      # or, from `usvctl keys bus --out keys/bus`: each member reads its own keys/bus/boat<K>.cred (the ground
      # tools ground.cred), `usvctl router` the dictionary keys/bus/bus-users.txt and enforces the fleet's access
      # control (usvctl.config.bus_acl)
      auth: {credentials_dir: keys/bus}        # or credentials_file: keys/bus/boat2.cred
      max_clock_skew_s: 5.0      # states stamped further than this from the receiver's clock are dropped

The structure is checked by ``usvctl.config.schema.ZENOH``; this module adds what needs several keys
(a client connects and does not listen, a router listens, tls endpoints need the tls section, lost
after stale) and the files (relative paths from ``base_dir``, which must exist).

``zenoh_settings`` lists the Zenoh 1.x configuration keys set (all checked against eclipse-zenoh 1.10 by
tests/links): ``mode``; ``listen/endpoints``, ``connect/endpoints``; ``scouting/multicast/enabled`` always
false; ``transport/link/tx/lease`` (ms) and ``keep_alive``; TLS ``transport/link/tls/root_ca_certificate``,
``listen_certificate``, ``listen_private_key``, ``connect_certificate``, ``connect_private_key``,
``enable_mtls``, ``verify_name_on_connect``; user/password ``transport/auth/usrpwd/user``, ``password``,
``dictionary_file`` (lines ``user:password``, checked by a node that accepts connections).

Topology. In peer mode Zenoh routes only a node's own traffic: two boats exchange data only over a
direct link. Give every boat a listen endpoint and connect it to (some of) the others; gossip scouting
(left on) tells each peer the listen endpoints of the peers it meets. With a router, every boat is a
client of it and the router forwards. The lease that counts is the one the *frozen* node announced
(measured with zenoh 1.10), so every member of a fleet should use the fleet's ``lease_s``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from usvctl.config import bus_credentials, schema


def _file(v: str, name: str, base_dir: Path | None) -> str:
    p = Path(v)
    if base_dir is not None and not p.is_absolute():
        p = base_dir / p
    if not p.is_file():
        raise ValueError(f"{name}: no such file {str(p)!r}")
    return str(p)


def _tls(m: Mapping | None, base_dir: Path | None) -> dict | None:
    """The TLS section normalised: paths resolved and checked, defaults filled in."""
    if m is None:
        return None
    out = {"root_ca": _file(m["root_ca"], "tls.root_ca", base_dir), "certificate": None, "private_key": None,
           "mutual": m.get("mutual", False), "verify_name": m.get("verify_name", True)}
    if m.get("certificate") is not None:
        out["certificate"] = _file(m["certificate"], "tls.certificate", base_dir)
        out["private_key"] = _file(m["private_key"], "tls.private_key", base_dir)
    return out


def _path(v: str, base_dir: Path | None) -> Path:
    p = Path(os.path.expanduser(v))
    return base_dir / p if base_dir is not None and not p.is_absolute() else p


def _auth(m: Mapping | None, base_dir: Path | None, member: int | None) -> dict | None:
    """The auth section normalised: the member's credentials read from its file (``credentials_file``, or
    ``credentials_dir``/boat<K>.cred, ground.cred for ``member`` None), files checked to exist and to be
    reachable by their owner only (``usvctl.config.bus_credentials``)."""
    if m is None:
        return None
    out = {"user": m.get("user"), "password": m.get("password"), "dictionary_file": None}
    cred = None
    if m.get("credentials_file") is not None:
        cred = ("auth.credentials_file", _path(m["credentials_file"], base_dir))
    elif m.get("credentials_dir") is not None:
        cred = ("auth.credentials_dir", _path(m["credentials_dir"], base_dir) / bus_credentials.credential_name(member))
    if cred is not None:
        if out["user"] is not None:
            raise ValueError(f"{cred[0]}: give the credentials in a file or as user/password, not both")
        try:
            out["user"], out["password"] = bus_credentials.read_credentials(cred[1])
        except bus_credentials.CredentialFileError as err:
            raise ValueError(f"{cred[0]}: {err}") from None
    if m.get("dictionary_file") is not None:
        out["dictionary_file"] = _file(m["dictionary_file"], "auth.dictionary_file", base_dir)
        try:
            bus_credentials.read_dictionary(out["dictionary_file"])
        except bus_credentials.CredentialFileError as err:
            raise ValueError(f"auth.dictionary_file: {err}") from None
    return out


def router_auth(m: Mapping | None) -> dict | None:
    """A router's auth section from the fleet's: the dictionary of ``credentials_dir`` (``usvctl keys bus``'s
    ``bus-users.txt``) or ``dictionary_file``; a router authenticates the members and is none of them."""
    if not m:
        return None
    if m.get("dictionary_file") is not None:
        return {"dictionary_file": m["dictionary_file"]}
    if m.get("credentials_dir") is not None:
        return {"dictionary_file": str(Path(m["credentials_dir"]) / bus_credentials.DICTIONARY_NAME)}
    return None


def absolute_auth_files(data, folder: str | os.PathLike) -> None:
    """Make the credential paths of a parsed fleet file's ``zenoh: auth:`` sections (the fleet's and each
    boat's) absolute, relative ones taken from ``folder`` (the file's), in place, as
    ``signing.absolute_key_files`` does for the MAVLink keys."""
    if not isinstance(data, dict):
        return
    sections = [data.get("zenoh")] + [b.get("zenoh") for b in data.get("boats") or [] if isinstance(b, dict)]
    for z in sections:
        auth = z.get("auth") if isinstance(z, dict) else None
        if not isinstance(auth, dict):
            continue
        for k in ("credentials_file", "credentials_dir", "dictionary_file"):
            if isinstance(auth.get(k), str) and auth[k]:
                auth[k] = str(_path(auth[k], Path(folder).resolve()))


@dataclass(frozen=True)
class BusConfig:
    """A member's place on the fleet's bus and the freshness thresholds; validated on construction
    (``ValueError`` naming the field). ``tls`` and ``auth`` are the normalised mappings of
    ``from_mapping`` (paths resolved and checked to exist)."""

    fleet: str
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    lease_s: float = 10.0
    keep_alive: int = 4
    stale_after_s: float = 0.5
    lost_after_s: float = 3.0
    accel_filter_s: float = 0.1
    max_clock_skew_s: float = 5.0
    tls: dict | None = None
    auth: dict | None = field(default=None, repr=False)  # holds a password: kept out of repr

    def __post_init__(self):
        object.__setattr__(self, "listen", tuple(self.listen))
        object.__setattr__(self, "connect", tuple(self.connect))
        doc = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("tls", "auth")}
        doc.update(listen=list(self.listen), connect=list(self.connect))
        schema.validate(doc, schema.ZENOH)
        if self.mode == "client":
            if not self.connect:
                raise ValueError("connect: client mode needs the router's endpoint(s)")
            if self.listen:
                raise ValueError("listen: a client does not listen; use peer mode or a router")
        if self.mode == "router" and not self.listen:
            raise ValueError("listen: a router needs at least one listen endpoint")
        if self.lost_after_s <= self.stale_after_s:
            raise ValueError(f"lost_after_s: must exceed stale_after_s ({self.stale_after_s}), "
                             f"got {self.lost_after_s!r}")
        if self.tls is None:
            for name in ("listen", "connect"):
                for i, ep in enumerate(getattr(self, name)):
                    if ep.startswith(("tls/", "quic/")):
                        raise ValueError(f"{name}[{i}]: {ep!r} needs the tls section (root_ca ...)")
        elif any(ep.startswith(("tls/", "quic/")) for ep in self.listen) and self.tls["certificate"] is None:
            raise ValueError("tls.certificate: listening on tls needs this node's certificate and key")

    @classmethod
    def from_mapping(cls, m: Mapping | None, where: str, *, fleet: str | None = None,
                     base_dir: str | os.PathLike | None = None, member: int | None = None) -> BusConfig:
        """A config from a ``zenoh:`` section. ``fleet`` (if given) overrides the mapping's ``fleet`` key;
        ``base_dir`` resolves relative certificate and dictionary paths; ``member`` is the boat whose
        credentials ``auth.credentials_dir`` gives (None: the ground station's). ``ValueError``
        ``"<where>: <field>: <problem>"`` on bad input."""
        m = {} if m is None else m
        if not isinstance(m, Mapping):
            raise ValueError(f"{where}: must be a mapping, got {type(m).__name__}")
        kw: dict[str, Any] = dict(m)
        for name in ("listen", "connect"):   # one endpoint may be written without the list
            if isinstance(kw.get(name), str):
                kw[name] = [kw[name]]
            elif kw.get(name) is None and name in kw:
                kw[name] = []
        if fleet is not None:
            kw["fleet"] = fleet
        try:
            schema.validate(kw, schema.ZENOH)
            if "fleet" not in kw:
                raise ValueError("fleet: required")
            base = Path(base_dir) if base_dir is not None else None
            kw["tls"] = _tls(kw.get("tls"), base)
            kw["auth"] = _auth(kw.get("auth"), base, member)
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
