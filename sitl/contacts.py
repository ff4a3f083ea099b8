"""Hull contacts between the simulated boats: two centres closer than 2 * hull_radius, as events.

Every physics tick the detector takes the boats' true positions (the plant's, not the noisy telemetry) and
computes every pairwise distance at once (numpy, N x N, upper triangle: a fleet of a few dozen boats costs
microseconds). A pair whose distance drops below ``2 r`` starts a contact; the contact ends only when the
distance rises above ``2 r (1 + HYSTERESIS)``, so that two hulls scraping along each other at about 2 r are
one event, not one per tick. A contact holds its start time, the pair (smaller id first), the minimum
distance reached while in contact and when, and its end time (None while it lasts, also at the end of a
run that stops with the boats still touching).

``ContactLog`` writes the contacts CSV (``--contacts``, or by default with ``--trace`` the file
``contacts_path`` names next to the trace; trace.csv is not changed: other tools read its columns): columns
``COLUMNS``, times in SITL seconds, one row per contact as it ends, then the ones still open when the
simulator stops (``end_s`` empty).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usvctl.core.safety import CONTACT_HYSTERESIS as HYSTERESIS  # a contact ends beyond 2 r (1 + HYSTERESIS)
from usvctl.core.safety import DEFAULT_HULL_RADIUS as DEFAULT_HULL_RADIUS_M   # safety.hull_radius's default
from usvctl.offline.trace import CONTACT_COLUMNS as COLUMNS
from usvctl.offline.trace import contact_row


@dataclass
class Contact:
    start_s: float
    a: int                 # boat ids, a < b
    b: int
    min_distance_m: float
    min_at_s: float
    end_s: float | None = None

    def row(self) -> str:
        return contact_row(self.start_s, self.a, self.b, self.min_distance_m, self.min_at_s, self.end_s)


class ContactDetector:
    """Pairwise hull contacts of boats ``ids`` (in the plant's row order) with hysteresis."""

    def __init__(self, ids: list[int], hull_radius: float = DEFAULT_HULL_RADIUS_M):
        if not (math.isfinite(hull_radius) and hull_radius > 0):
            raise ValueError(f"hull radius must be a finite number > 0, got {hull_radius!r}")
        self.ids = list(ids)
        self.hull_radius = hull_radius
        self.touch_m = 2.0 * hull_radius
        self.release_m = self.touch_m * (1.0 + HYSTERESIS)
        self._iu, self._ju = np.triu_indices(len(self.ids), k=1)
        self.open: dict[tuple[int, int], Contact] = {}   # (row i, row j) -> the contact in progress
        self.count = 0

    def distances(self, positions: np.ndarray) -> np.ndarray:
        """Distances of every pair (i < j, in ``np.triu_indices`` order) of an (N, 2) array of positions."""
        p = np.asarray(positions, dtype=float)[:, :2]
        diff = p[self._iu] - p[self._ju]
        return np.hypot(diff[:, 0], diff[:, 1])

    def update(self, t_s: float, positions: np.ndarray) -> tuple[list[Contact], list[Contact]]:
        """One tick at simulated time ``t_s``: (contacts that started, contacts that ended)."""
        d = self.distances(positions)
        started, ended = [], []
        for k in np.flatnonzero(d < self.touch_m):
            key = (int(self._iu[k]), int(self._ju[k]))
            if key not in self.open:
                a, b = sorted((self.ids[key[0]], self.ids[key[1]]))
                c = self.open[key] = Contact(t_s, a, b, float(d[k]), t_s)
                self.count += 1
                started.append(c)
        for key, c in list(self.open.items()):
            k = self._pair_index(key)
            if d[k] < c.min_distance_m:
                c.min_distance_m, c.min_at_s = float(d[k]), t_s
            if d[k] > self.release_m:
                c.end_s = t_s
                ended.append(self.open.pop(key))
        return started, ended

    def _pair_index(self, key: tuple[int, int]) -> int:
        i, j, n = key[0], key[1], len(self.ids)
        return i * n - i * (i + 1) // 2 + (j - i - 1)    # the row of (i, j) in np.triu_indices(n, 1)


def contacts_path(trace_path: str | Path) -> Path:
    """``runs/x/sitl-trace.csv`` -> ``runs/x/sitl-trace.contacts.csv``."""
    p = Path(trace_path)
    return p.with_name(p.stem + ".contacts.csv")


class ContactLog:
    """The contacts CSV: a header, then one row per contact (flushed as each one ends)."""

    def __init__(self, path: str | Path):
        self.fh = open(path, "w", encoding="ascii")
        self.fh.write(",".join(COLUMNS) + "\n")
        self.fh.flush()

    def write(self, c: Contact) -> None:
        self.fh.write(c.row() + "\n")
        self.fh.flush()

    def close(self, still_open: list[Contact] = ()) -> None:
        for c in still_open:
            self.write(c)
        self.fh.close()

