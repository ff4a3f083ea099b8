"""``fleet.json``: what happened to a ``fleet up`` run's processes, next to its metrics.json.

    {"fleet": "seed6", "epoch": 1767225600, "start": 1767225612.0, "warmup_s": 12.0, "duration_s": 100,
     "speedup": 2.0, "outcome": "running" | "judged" | "aborted" | "interrupted", "reason": "...",
     "judgement": {"status": 1, "not_converged_or_diverged": [3]},
     "processes": {"boat3": {"role": "daemon", "boat": 3, "pid": 4242, "died_at": 20.04,
                             "exit": {"signal": "SIGKILL"}, "stopped_by_fleet_up": false}, ...},
     "faults": [{"spec": "3:kill@20", "boat": 3, "kind": "kill", "at": 20.0, "duration": null,
                 "applied": [{"action": "kill", "signal": "SIGKILL", "t": 20.02}]}],
     "events": [{"t": 20.02, "kind": "fault", ...}, {"t": 20.04, "kind": "died", "process": "boat3", ...}],
     "contacts": [{"start": 44.7, "boats": [3, 6], "min_distance_m": 0.02, "min_at": 45.1, "end": 46.0}]}

Every ``t`` is in schedule seconds (the run's t = 0 = fleet Unix time ``start``, as in trace.csv); a process
that died during the run has ``died_at`` and the exit status (``{"status": N}``) or the signal that ended it
(``{"signal": "SIGKILL"}``); the others were stopped by fleet up at the end (``stopped_by_fleet_up``).
``contacts`` are the SITL's hull contacts (its contacts CSV, columns start_s, boat_a, boat_b, min_distance_m,
min_at_s, end_s in SITL seconds), moved onto schedule time; ``end`` null: still touching when the run ended.
The file is rewritten at every event, so a run that is killed itself still leaves what it saw.
"""

from __future__ import annotations

import csv
import json
import signal
from pathlib import Path


def exit_of(returncode: int) -> dict:
    """A Popen returncode as {"status": N} or {"signal": "SIGKILL"} (a negative code is the signal)."""
    if returncode < 0:
        try:
            return {"signal": signal.Signals(-returncode).name}
        except ValueError:
            return {"signal": f"signal {-returncode}"}
    return {"status": returncode}


def exit_text(returncode: int) -> str:
    e = exit_of(returncode)
    return f"killed by {e['signal']}" if "signal" in e else f"exited with status {e['status']}"


def read_contacts(path: Path, t_offset: float) -> list[dict]:
    """The SITL's contacts CSV on schedule time (``t_offset`` added to its SITL seconds); [] if absent."""
    if not path.exists():
        return []

    def t(text: str):
        return None if text == "" else round(float(text) + t_offset, 3)

    with path.open(newline="") as fh:
        return [{"start": t(r["start_s"]), "boats": [int(r["boat_a"]), int(r["boat_b"])],
                 "min_distance_m": float(r["min_distance_m"]), "min_at": t(r["min_at_s"]), "end": t(r["end_s"])}
                for r in csv.DictReader(fh)]


class FleetRecord:
    """The run's fleet.json, kept up to date as processes start, die and are stopped and as faults apply."""

    def __init__(self, path: Path, meta: dict):
        self.path = path
        self.doc = {**meta, "outcome": "running", "processes": {}, "faults": [], "events": [], "contacts": []}
        self.write()

    def started(self, name: str, pid: int, role: str, boat: int | None = None) -> None:
        self.doc["processes"][name] = {"role": role, "boat": boat, "pid": pid, "died_at": None, "exit": None,
                                       "stopped_by_fleet_up": False}
        self.write()

    def planned(self, faults: list[dict]) -> None:
        self.doc["faults"] = [{**f, "applied": []} for f in faults]
        self.write()

    def fault(self, t: float, index: int, action: str, signal_name: str, applied: bool, note: str = "") -> None:
        entry = {"action": action, "signal": signal_name, "t": round(t, 3), "applied": applied}
        if note:
            entry["note"] = note
        self.doc["faults"][index]["applied"].append(entry)
        self.doc["events"].append({"kind": "fault", "spec": self.doc["faults"][index]["spec"], **entry})
        self.write()

    def died(self, name: str, t: float, returncode: int) -> None:
        p = self.doc["processes"][name]
        p["died_at"], p["exit"] = round(t, 3), exit_of(returncode)
        self.doc["events"].append({"kind": "died", "t": round(t, 3), "process": name, "role": p["role"],
                                   "boat": p["boat"], **exit_of(returncode)})
        self.write()

    def stopped(self, name: str, returncode: int | None) -> None:
        """A process fleet up stopped at the end (its exit status after SIGTERM, or SIGKILL after the grace)."""
        p = self.doc["processes"][name]
        if p["died_at"] is None:
            p["stopped_by_fleet_up"] = True
            p["exit"] = None if returncode is None else exit_of(returncode)

    def finish(self, outcome: str, reason: str = "", contacts: list[dict] | None = None) -> None:
        self.doc["outcome"] = outcome
        if reason:
            self.doc["reason"] = reason
        if contacts is not None:
            self.doc["contacts"] = contacts
        self.write()

    def write(self) -> None:
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(self.doc, indent=1) + "\n")
        tmp.replace(self.path)
