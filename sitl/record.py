"""Recording: one MAVLink telemetry log (.tlog) per boat (trace.csv is ``usvctl.offline.trace``).

.tlog is MAVProxy's format (what ``mavlogdump.py`` / ``mavutil.mavlink_connection(path)`` read): each
frame is preceded by its timestamp, a big-endian uint64 of microseconds since the Unix epoch. Here
the timestamp is the simulated Unix time (epoch + simulated time), so lockstep tlogs are repeatable.
The log holds every frame the boat delivered to its links (after loss and latency) and, as a ground
station's tlog holds both directions, every frame it took (of the dialect, past the signing check) at the
simulated time it took it: the time an RC override's RC_OVERRIDE_TIME runs from.
"""

from __future__ import annotations

import os
import struct

_TS = struct.Struct(">Q")


class Tlog:
    def __init__(self, path: str):
        self.fh = open(path, "wb")

    def write(self, unix_us: int, frame: bytes) -> None:
        self.fh.write(_TS.pack(unix_us) + frame)

    def close(self) -> None:
        self.fh.close()


def tlog_paths(directory: str, sysids: list[int]) -> list[str]:
    os.makedirs(directory, exist_ok=True)
    return [os.path.join(directory, f"vessel{sid}.tlog") for sid in sysids]
