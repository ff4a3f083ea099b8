"""A finished run for the page: its folder's trace.csv, metrics.json and scenario.resolved.yaml as frames.

The page gets every boat's pose, F and T and its ghost (``core.formation.desired_centre`` from the other boats' traced poses
and the run's schedule) at each kept row of the trace, and plays them itself (time slider, play / pause):
the frame at t is the trace's row at t. Rows are thinned to at most ``MAX_FRAMES`` (every k-th row kept).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from usvctl.config import ConfigError, load_scenario
from usvctl.offline.trace import read_trace
from usvctl.service.view.picture import fleet_info
from usvctl.core.formation import desired_centre

MAX_FRAMES = 20000
FILES = ("trace.csv", "metrics.json", "scenario.resolved.yaml")


def load_run(run_dir: Path) -> dict:
    """The page's hello for a run folder, with its frames. ``ValueError`` naming what is missing or bad."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"--run {run_dir}: not a folder")
    missing = [f for f in FILES if not (run_dir / f).is_file()]
    if missing:
        raise ValueError(f"--run {run_dir}: not a run folder (missing {', '.join(missing)}; "
                         f"`usvctl sim` and `usvctl fleet up` write them)")
    sc = load_scenario(run_dir / "scenario.resolved.yaml")
    try:
        metrics = json.loads((run_dir / "metrics.json").read_text())
    except ValueError as exc:
        raise ConfigError(str(run_dir / "metrics.json"), "json", str(exc)) from None
    header, table = read_trace(run_dir / "trace.csv")
    if table.size == 0 or "t" not in header:
        raise ValueError(f"{run_dir / 'trace.csv'}: no rows (or no t column)")
    ids = [b.id for b in sc.boats]
    col = {name: i for i, name in enumerate(header)}
    for b in ids:
        for f in ("x", "y", "theta", "F", "T"):
            if f"{f}_{b}" not in col:
                raise ValueError(f"{run_dir / 'trace.csv'}: no column {f}_{b} for boat {b} of the resolved file")
    step = max(1, math.ceil(len(table) / MAX_FRAMES))
    rows = table[::step]
    t = rows[:, col["t"]]
    boats = {}
    for b in ids:
        boats[b] = {k: rows[:, col[f"{k}_{b}"]] for k in ("x", "y", "theta", "F", "T")}
    formation, members = sc.formation, sc.formation.members
    for b in ids:
        gx, gy = np.full(len(t), np.nan), np.full(len(t), np.nan)
        if members[b].law in ("lpsi", "ll"):
            for k in range(len(t)):
                m = formation.member(b, float(t[k]))   # the role flown then (assign: auto changes it)
                poses = {j: (boats[j]["x"][k], boats[j]["y"][k], boats[j]["theta"][k]) for j in m.neighbours}
                g = desired_centre(m, formation, float(t[k]), float(boats[b]["theta"][k]), poses)
                if g is not None:
                    gx[k], gy[k] = g[0], g[1]
        boats[b]["gx"], boats[b]["gy"] = gx, gy
    info = fleet_info(sc, "replay")
    info["run"] = {"dir": str(run_dir), "t": _list(t), "step_rows": step,
                   "schedule": [{"at": c.at, "shape": c.shape, "over": c.over, "profile": c.profile,
                                 "assign": c.assign} for c in formation.schedule],
                   "boats": {str(b): {k: _list(v) for k, v in cols.items()} for b, cols in boats.items()},
                   "metrics": {str(b): {k: m.get(k) for k in ("law", "final_errors", "settling_time_s", "diverged",
                                                              "max_abs_F", "max_abs_T")}
                               for b, m in (metrics.get("boats") or {}).items() if isinstance(m, dict)}}
    return info


def _list(a) -> list:
    """Floats rounded to the millimetre / milliradian the page needs (NaN -> None)."""
    return [None if not math.isfinite(v) else round(float(v), 4) for v in a]
