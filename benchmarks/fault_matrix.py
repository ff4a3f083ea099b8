"""Issue 10's fault matrix on the hosts fleet (tests/hosts): the figures of every case, as a table (root only).

    nice -n 19 python benchmarks/fault_matrix.py [--out DIR] [--speedup X] [--grouped] [--case TEXT ...]

Each case flies in a fleet of its own (``--grouped``: all in one fleet, as the tests fly them); the table and
``DIR/fault_matrix.json`` give, per case, the fallback latency, the stale-command time, the closest pass, the
recovery time and whether each meets its expectation (tests/hosts/fault_matrix.py says how each is measured, in
simulated time). Status 0 if every case is met, 1 if one is not, 2 if this machine cannot run it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "hosts"))

import fault_matrix as fm  # noqa: E402
import netns  # noqa: E402
from netns_fleet import HostsFleet  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/fault_matrix.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("fault-matrix"), help="run folder (default fault-matrix)")
    ap.add_argument("--speedup", type=float, default=2.0, help="the SITL's real-time factor (default 2)")
    ap.add_argument("--grouped", action="store_true", help="every case in one fleet, one after the other")
    ap.add_argument("--case", action="append", default=[], metavar="TEXT",
                    help="only the cases whose name contains TEXT (repeatable)")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.speedup) and 0.1 <= args.speedup <= 10):
        ap.error(f"--speedup must be in [0.1, 10], got {args.speedup:g}")
    chosen = [c for c in fm.cases() if not args.case or any(t in c.name for t in args.case)]
    if not chosen:
        ap.error(f"no case matches {args.case} (cases: {'; '.join(c.name for c in fm.cases())})")
    why = netns.unavailable()
    if why:
        print(f"fault_matrix: cannot run here: {why}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    groups = [chosen] if args.grouped else [[c] for c in chosen]
    rows, wall = [], time.monotonic()
    for k, group in enumerate(groups):
        out = args.out / (f"run{k}" if not args.grouped else "grouped")
        rows += fm.run(lambda: HostsFleet(out, speedup=args.speedup), group)
        print(fm.table(rows[-len(group):]).splitlines()[-1] if not args.grouped else "", flush=True)
    text = fm.table(rows)
    print(f"\n{text}\n\n{len(rows)} cases, {time.monotonic() - wall:.0f} s wall at x{args.speedup:g}")
    doc = [{"case": c.name, "boat": c.boat, "dependents": list(c.dependents), "t0": r.t0, "t1": r.t1,
            "fallback_s": r.fallback_s, "fallback_by": {str(k): v for k, v in r.fallback_by.items()},
            "stale_s": r.stale_s, "closest_m": r.closest_m, "recovery_s": r.recovery_s, "sitl_lag_s": r.sitl_lag_s,
            "notes": r.notes,
            "met": r.met(c)} for c, r in rows]
    (args.out / "fault_matrix.json").write_text(json.dumps(doc, indent=1))
    (args.out / "fault_matrix.txt").write_text(text + "\n")
    return 0 if all(all(r.met(c).values()) for c, r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
