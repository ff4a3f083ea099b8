"""What a run leaves in its output folder: trace.csv, metrics.json, the resolved configuration.

trace.csv: column ``t``, then for every boat id i ``x_i, y_i, theta_i, u_i, v_i, r_i, F_i, T_i`` in the
core frame (ENU plane, theta counter-clockwise from East, body u forward, v left), SI units.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from usvctl.offline import metrics
from usvctl.offline.sim import SimResult

TRACE_FIELDS = ("x", "y", "theta", "u", "v", "r", "F", "T")


def trace_header(ids: list[int]) -> list[str]:
    return ["t"] + [f"{name}_{i}" for i in ids for name in TRACE_FIELDS]


def trace_table(result: SimResult) -> np.ndarray:
    """(K, 1 + 8 N) array in trace.csv column order."""
    cols = [result.t[:, None]]
    for k, _ in enumerate(result.ids):
        cols += [result.states[:, k, :], result.F[:, k, None], result.T[:, k, None]]
    return np.hstack(cols)


def write_trace(path: Path, ids: list[int], table: np.ndarray) -> None:
    np.savetxt(path, table, delimiter=",", header=",".join(trace_header(ids)), comments="", fmt="%.9g")


def read_trace(path: Path) -> tuple[list[str], np.ndarray]:
    """(header, table) of a trace.csv."""
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def write_run(result: SimResult, out_dir: Path, figures: bool = True, extra: dict | None = None) -> dict:
    """Write trace.csv, metrics.json, scenario.resolved.yaml (and the PNGs); returns the metrics.

    ``extra`` adds top-level keys to metrics.json (``fleet up`` adds ``realtime``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_trace(out_dir / "trace.csv", result.ids, trace_table(result))
    doc = metrics.compute(result)
    doc.update(extra or {})
    (out_dir / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    (out_dir / "scenario.resolved.yaml").write_text(
        "# the configuration this run used, defaults filled in and `over: auto` resolved\n"
        + yaml.safe_dump(result.scenario.raw, sort_keys=False))
    if figures:
        from usvctl.offline.figures import write_figures
        write_figures(result, out_dir)
    return doc
