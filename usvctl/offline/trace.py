"""trace.csv, the one record of a run's truth: written by ``usvctl sim`` and ``usv-sitl``, read by
``usvctl evaluate``, the figures and the tests.

Column ``t`` [s], then for every boat id i (file order) ``x_i, y_i, theta_i, u_i, v_i, r_i, F_i, T_i`` in the
core frame (ENU metres, rad counter-clockwise from East, body u forward and v left through the water
[m/s], r [rad/s], F [N], T [N m]). Floats are written with repr(), the shortest exact decimal, so a trace
reads back bit for bit and two repeatable runs give byte-identical files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TRACE_FIELDS = ("x", "y", "theta", "u", "v", "r", "F", "T")
# contacts.csv, the hull contacts of a run (``usvctl sim`` from its states, ``usv-sitl`` as they happen): one row
# per contact, times in the run's seconds, ``end_s`` empty for a contact still open when the run ended
CONTACT_COLUMNS = ("start_s", "boat_a", "boat_b", "min_distance_m", "min_at_s", "end_s")


def contact_row(start_s: float, a: int, b: int, min_distance_m: float, min_at_s: float, end_s: float | None) -> str:
    """One line of contacts.csv (no newline)."""
    end = "" if end_s is None else f"{end_s:.3f}"
    return f"{start_s:.3f},{a},{b},{min_distance_m:.4f},{min_at_s:.3f},{end}"


def trace_header(ids: list[int]) -> list[str]:
    return ["t"] + [f"{name}_{i}" for i in ids for name in TRACE_FIELDS]


class TraceWriter:
    """A trace.csv written row by row: ``row(t, state (N, 6), F (N,), T (N,))``."""

    def __init__(self, path, ids: list[int]):
        self.fh = open(path, "w", encoding="ascii", newline="")
        self.fh.write(",".join(trace_header(ids)) + "\n")

    def row(self, t: float, state, F, T) -> None:
        state = np.asarray(state, dtype=float)
        n = state.shape[0]
        row = np.empty(1 + 8 * n)
        row[0] = t
        cols = row[1:].reshape(n, 8)
        cols[:, :6], cols[:, 6], cols[:, 7] = state, F, T
        self.fh.write(",".join(map(repr, row.tolist())) + "\n")

    def close(self) -> None:
        self.fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_trace(path: Path, ids: list[int], t, states, F, T) -> None:
    """A whole trace: t (K,), states (K, N, 6), F and T (K, N)."""
    with TraceWriter(path, ids) as w:
        for k in range(len(t)):
            w.row(float(t[k]), states[k], F[k], T[k])


def read_trace(path: Path) -> tuple[list[str], np.ndarray]:
    """(header, table) of a trace.csv, the table (K, 1 + 8 N) in column order."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
