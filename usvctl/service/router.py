"""``usvctl router``: a Zenoh router for a fleet whose members run in client mode (instead of zenohd).

It listens on the given endpoints with the fleet file's TLS, user/password dictionary and lease, enforces the
fleet's access control when it has one (``usvctl.config.bus_acl``: each member publishes only its own keys, only
the ground changes the formation), forwards between its clients, and stops on SIGTERM / SIGINT.
"""

from __future__ import annotations

import logging
from typing import Mapping

from usvctl.adapters.zenoh_bus import open_router
from usvctl.config.bus import BusConfig
from usvctl.service.signals import stop_on_signals

log = logging.getLogger("usvctl.router")


def run_router(cfg: BusConfig, stop=None, access_control: Mapping | None = None) -> int:
    """Serve until stopped; returns the exit status."""
    stop = stop_on_signals(stop)
    with open_router(cfg, access_control):
        acl = "" if access_control is None else \
            f", access control for {len(access_control['policies'])} members (everything else denied)"
        print(f"router for fleet {cfg.fleet} on {', '.join(cfg.listen)}{acl}", flush=True)
        while not stop.wait(0.2):
            pass
    return 0
