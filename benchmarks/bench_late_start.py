"""Daemons that start late (prints a table, asserts nothing): a fleet through `usvctl fleet up` with chosen
boats' daemons started some wall seconds after the others, as on a loaded companion computer or a boat
whose computer boots slowly. Per case: hull contacts (also in the warm-up), the closest approach, boats
that ended on the mirror side of their l-l neighbours or diverged, and fleet up's exit status.

    python benchmarks/bench_late_start.py                       # seed-6 in the water e2e's conditions
    python benchmarks/bench_late_start.py --case 4:3 --case 2:4,6:6 --fleet config/fleets/seed-6.yaml --still

Each case is `BOAT:SECONDS[,BOAT:SECONDS...]` (wall seconds of delay); the default cases are none, 4:3, 2:4
and 3:3,5:5,6:6. The water (unless --still): the e2e test's 0.5 m/s current to the north, 6 m/s wind from
the west, hull 15 % heavier than the model, 0.2 s thruster lag, 30 s warm-up (tests/e2e/test_water_fleet.py).
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.service.fleet_up import fleet_up  # noqa: E402

DEFAULT_CASES = ["", "4:3", "2:4", "3:3,5:5,6:6"]


def water(doc: dict) -> dict:
    d = copy.deepcopy(doc)
    d["environment"] = {"current": {"east": 0.0, "north": 0.5}, "wind": {"speed": 6.0, "from_deg": 270.0},
                        "thruster_tau_s": 0.2}
    d["truth"] = {"vessel": {k: v * 1.15 for k, v in
                             {"m11": 200.0, "m22": 250.0, "m33": 80.0, "d11": 70.0, "d22": 100.0, "d33": 50.0}.items()}}
    d["defaults"]["actuators"] = dict(d["defaults"]["actuators"], lag_s=0.2)
    d.setdefault("sim", {})["warmup_s"] = 30.0
    return d


def parse_case(text: str) -> dict[int, float]:
    out = {}
    for part in filter(None, text.split(",")):
        boat, _, delay = part.partition(":")
        out[int(boat)] = float(delay)
    return out


def run_case(fleet: Path, delays: dict[int, float], out: Path, speedup: float) -> dict:
    def argv(fleet_file, boat):
        cmd = f"exec {sys.executable} -m usvctl run --fleet {fleet_file} --boat {boat}"
        return ["bash", "-c", (f"sleep {delays[boat]}; " if boat in delays else "") + cmd]

    rc = fleet_up(fleet, out, None, speedup, figures=False, progress=False, boat_argv=argv)
    m = json.loads((out / "metrics.json").read_text())
    contacts = json.loads((out / "fleet.json").read_text()).get("contacts", [])
    kinds = {b: {p["kind"] for p in v.get("problems") or []} for b, v in m["boats"].items()}
    return {"rc": rc, "contacts": contacts, "closest": m["separation"]["min_m"],
            "mirrored": sorted(b for b, k in kinds.items() if "mirror_side" in k),
            "diverged": sorted(b for b, v in m["boats"].items() if v.get("diverged"))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fleet", type=Path, default=ROOT / "config" / "fleets" / "seed-6.yaml")
    ap.add_argument("--case", action="append", help="BOAT:SECONDS[,...] (repeatable; default: four cases)")
    ap.add_argument("--still", action="store_true", help="the fleet file's own water (default: the e2e's water)")
    ap.add_argument("--speedup", type=float, default=2.0)
    ap.add_argument("--keep", type=Path, metavar="DIR", help="write the run folders (run0, run1, ...) to DIR and "
                    "keep them (default: a temporary folder, removed)")
    args = ap.parse_args()
    doc = yaml.safe_load(args.fleet.read_text())
    if not args.still:
        doc = water(doc)
    print("| late daemons (wall s) | exit | hull contacts (t, pair, closest) | closest approach | mirrored | diverged |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        tmp = args.keep or Path(scratch)
        tmp.mkdir(parents=True, exist_ok=True)
        fleet = Path(tmp) / "fleet.yaml"
        fleet.write_text(yaml.safe_dump(doc, sort_keys=False))
        for k, case in enumerate(args.case or DEFAULT_CASES):
            r = run_case(fleet, parse_case(case), Path(tmp) / f"run{k}", args.speedup)
            touches = "; ".join(f"{c['start']:.1f} s {c['boats'][0]}-{c['boats'][1]} {c['min_distance_m']:.2f} m"
                                for c in r["contacts"]) or "none"
            print(f"| {case or 'none'} | {r['rc']} | {touches} | {r['closest']:.2f} m | {r['mirrored'] or '-'} | "
                  f"{r['diverged'] or '-'} |", flush=True)


if __name__ == "__main__":
    main()
