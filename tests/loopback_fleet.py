"""A fleet file laid on free loopback ports (``fleet_up.local_fleet``: the SITL's base port, one Zenoh endpoint per
boat), started 5 s from now, for tests that run its members or their buses on 127.0.0.1."""

from __future__ import annotations

import math
import time
from pathlib import Path

import yaml

from usvctl.config import load_scenario
from usvctl.service.fleet_up import local_fleet


def loopback_fleet(source: Path, folder: Path, duration: float = 300.0) -> Path:
    """``source`` rewritten for loopback into ``folder``/fleet.yaml; returns that path."""
    now = math.floor(time.time())
    doc, _, _ = local_fleet(load_scenario(source), now, now + 5.0, duration)
    path = folder / "fleet.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path
