"""``usvctl router``: a Zenoh router for a fleet whose members run in client mode (instead of zenohd).

It listens on the given endpoints with the fleet file's TLS, user/password and lease, forwards between its
clients, and stops on SIGTERM / SIGINT.
"""

from __future__ import annotations

import logging

from usvctl.adapters.zenoh_bus import open_router
from usvctl.config.bus import BusConfig
from usvctl.service.signals import stop_on_signals

log = logging.getLogger("usvctl.router")


def run_router(cfg: BusConfig, stop=None) -> int:
    """Serve until stopped; returns the exit status."""
    stop = stop_on_signals(stop)
    with open_router(cfg):
        print(f"router for fleet {cfg.fleet} on {', '.join(cfg.listen)}", flush=True)
        while not stop.wait(0.2):
            pass
    return 0
