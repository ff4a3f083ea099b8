"""What a run leaves in its output folder: trace.csv (``usvctl.offline.trace``), metrics.json, the
resolved configuration, run.mcap (``usvctl.offline.mcap_export``) and the figures."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from usvctl.offline import metrics
from usvctl.offline.mcap_export import write_mcap
from usvctl.offline.sim import SimResult
from usvctl.offline.trace import CONTACT_COLUMNS, contact_row, write_trace

def write_run(result: SimResult, out_dir: Path, figures: bool = True, extra: dict | None = None,
              contacts: bool = True) -> dict:
    """Write trace.csv, metrics.json, scenario.resolved.yaml, contacts.csv, run.mcap (and the PNGs); returns the
    metrics.

    ``extra`` adds top-level keys to metrics.json (``fleet up`` adds ``realtime``); ``contacts`` False leaves
    contacts.csv to whoever saw them happen (``fleet up``: the SITL, at its physics rate)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    write_trace(out_dir / "trace.csv", result.ids, result.t, result.states, result.F, result.T)
    doc = metrics.compute(result)
    doc.update(extra or {})
    (out_dir / "metrics.json").write_text(json.dumps(doc, indent=2) + "\n")
    if contacts:
        rows = [contact_row(c["t_start"], *c["pair"], c["min_m"], c["min_at"], c["t_end"])
                for c in doc["separation"]["contacts"]]
        (out_dir / "contacts.csv").write_text("\n".join([",".join(CONTACT_COLUMNS), *rows]) + "\n")
    (out_dir / "scenario.resolved.yaml").write_text(
        "# the configuration this run used, defaults filled in and `over: auto` resolved\n"
        + yaml.safe_dump(result.scenario.raw, sort_keys=False))
    write_mcap(result, out_dir / "run.mcap")
    if figures:
        from usvctl.offline.figures import write_figures
        write_figures(result, out_dir)
    return doc
