"""``fleet up --secure``: the local fleet with MAVLink 2 signing and bus identities, as a deployed fleet has them.

``secure_fleet`` rewrites the laid-out fleet document (``fleet_up.local_fleet``'s) in place:
- a new signing key per real boat in ``OUT/keys`` (``usvctl keys signing``: 0600 files in a 0700 folder), named in
  each boat's ``mavlink_signing``: the SITL boots each boat with its key installed, and the boat's daemon signs with
  it, so the SITL refuses any unsigned command (``sitl.signing``);
- a username and password per member and for the ground in ``OUT/bus`` (``usvctl keys bus``): every member (the
  daemons, the leader, fleet up's own ground link, the view) joins in client mode through one ``usvctl router``
  on 127.0.0.1, which authenticates it and enforces the fleet's access control (``config.bus_acl``: a boat
  publishes only its own keys, only the ground changes the formation or holds the fleet).
The keys and passwords are the run's own, made afresh for each run and never printed.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from usvctl.config import Scenario
from usvctl.service.bus_keys import make_bus_credentials
from usvctl.service.keys import make_signing_keys

ROUTER_START_S = 15.0   # wall seconds for the router to say it listens (a loaded host starts Python slowly)
READY = "router for fleet "


def secure_fleet(sc: Scenario, doc: dict, out: Path, router_port: int, fleet_file: Path,
                 router_host: str = "127.0.0.1") -> list[str]:
    """Keys and credentials into ``out``, the document switched to them and to client mode through the router on
    ``router_host:router_port``; returns the router's command line (``usvctl router`` on the laid-out
    ``fleet_file``). ``router_host``: the router's address as the members reach it (another host's, in the hosts
    harness, tests/hosts)."""
    real = [b["id"] for b in doc["boats"] if b["law"] != "virtual"]
    keys = dict(make_signing_keys(out / "keys", real, replace=True))
    creds = make_bus_credentials(sc, out / "bus", replace=True)["dictionary"].parent
    endpoint = f"tcp/{router_host}:{router_port}"
    for b in doc["boats"]:
        b.pop("zenoh", None)
        if b["id"] in keys:
            b["mavlink_signing"] = {"key_file": str(keys[b["id"]].resolve())}
    z = doc.setdefault("zenoh", {})
    z.update(mode="client", connect=[endpoint], auth={"credentials_dir": str(creds.resolve())})
    z.pop("listen", None)
    return [sys.executable, "-m", "usvctl", "router", "--fleet", str(fleet_file), "--listen", endpoint]


def wait_for_router(proc, log: Path) -> str:
    """The router's readiness line (it listens, with its access control); RuntimeError naming the log if it exits
    or says nothing within ROUTER_START_S."""
    deadline = time.monotonic() + ROUTER_START_S
    while time.monotonic() < deadline and proc.poll() is None:
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith(READY):
                return line
        time.sleep(0.1)
    how = "exited" if proc.poll() is not None else f"did not say it listens within {ROUTER_START_S:g} s"
    raise RuntimeError(f"the fleet's router {how} (see {log})")
