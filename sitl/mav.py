"""The one place pymavlink is imported: MAVLink 2, dialect ardupilotmega.

``MAVLINK20=1`` is set before pymavlink is imported so that ``mavutil`` (used by clients and tests)
also speaks MAVLink 2; the simulator itself uses the v20 dialect module directly.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

__all__ = ["mavlink", "ROVER_MODES", "Sink", "new_encoder", "new_parser"]
ROVER_MODES = {name: number for number, name in mavutil.mode_mapping_rover.items()}   # ArduPilot Rover's modes


class Sink:
    """File-like target for ``MAVLink.send``: collects the packed frames of one vessel, in order."""

    __slots__ = ("frames",)

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))

    def take(self) -> list[bytes]:
        out, self.frames = self.frames, []
        return out


def new_encoder(sysid: int, compid: int = 1) -> tuple[mavlink.MAVLink, Sink]:
    """A MAVLink 2 encoder for one vehicle (its own sequence numbers) and the sink it writes to."""
    sink = Sink()
    mav = mavlink.MAVLink(sink, srcSystem=sysid, srcComponent=compid)
    return mav, sink


def new_parser() -> mavlink.MAVLink:
    """A parser for one connection; robust_parsing turns bad bytes into MAVLink_bad_data, not errors."""
    mav = mavlink.MAVLink(None, srcSystem=0, srcComponent=0)
    mav.robust_parsing = True
    return mav
