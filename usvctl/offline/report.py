"""What a run leaves in its output folder: trace.csv (``usvctl.offline.trace``), metrics.json, the
resolved configuration and the figures."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from usvctl.offline import metrics
from usvctl.offline.sim import SimResult
from usvctl.offline.trace import write_trace

def write_run(result: SimResult, out_dir: Path, figures: bool = True, extra: dict | None = None) -> dict:
    """Write trace.csv, metrics.json, scenario.resolved.yaml (and the PNGs); returns the metrics.

    ``extra`` adds top-level keys to metrics.json (``fleet up`` adds ``realtime``)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_trace(out_dir / "trace.csv", result.ids, result.t, result.states, result.F, result.T)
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
