"""Recording: one MAVLink telemetry log (.tlog) per boat, and trace.csv of the truth state.

.tlog is MAVProxy's format (what ``mavlogdump.py`` / ``mavutil.mavlink_connection(path)`` read): each
frame is preceded by its timestamp, a big-endian uint64 of microseconds since the Unix epoch. Here
the timestamp is the simulated Unix time (epoch + simulated time), so lockstep tlogs are repeatable.
The log holds every frame the boat delivered to its links (after loss and latency).

trace.csv: column ``t`` [s], then for every boat id i (file order) ``x_i, y_i, theta_i, u_i, v_i, r_i,
F_i, T_i`` in the core frame (ENU metres, rad CCW from East, m/s, rad/s, N, N m), one row per
``every`` physics ticks, starting at t = 0. Floats are written with repr() (exact round trip), so two
traces of repeatable runs are byte-identical. F, T are the forces applied during the step that ends
at t (0 in the first row).
"""

from __future__ import annotations

import os
import struct

import numpy as np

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


class Trace:
    def __init__(self, path: str, boat_ids: list[int], every: int = 1):
        self.fh = open(path, "w", encoding="ascii", newline="")
        self.every = max(1, int(every))
        cols = ["t"]
        for i in boat_ids:
            cols += [f"{name}_{i}" for name in ("x", "y", "theta", "u", "v", "r", "F", "T")]
        self.fh.write(",".join(cols) + "\n")

    def row(self, tick: int, t: float, state, F, T) -> None:
        if tick % self.every:
            return
        n = state.shape[0]
        row = np.empty(1 + 8 * n)
        row[0] = t
        cols = row[1:].reshape(n, 8)
        cols[:, :6], cols[:, 6], cols[:, 7] = state, F, T
        self.fh.write(",".join(map(repr, row.tolist())) + "\n")   # repr: the shortest exact decimal

    def close(self) -> None:
        self.fh.close()
