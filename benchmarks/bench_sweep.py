"""Throughput of ``usvctl check --sweep`` (issue 7's target: at least 1e6 boat-steps per second per core):
prints figures, asserts nothing.

    python benchmarks/bench_sweep.py [--fleet config/fleets/seed-6.yaml] [--sweep current=0:0.3,wind=0:6]
                                     [--steps 2] [--jobs 1 2]

A boat-step is one hull moved one physics step by the plant, with everything that flies it on that step
(each boat's controller at its rate, its estimator, its safety layer, the mixer). Each ``--jobs`` value runs
the same sweep in ``usvctl.offline.sweep.sweep``; the figure per process is boat-steps / wall / processes,
the whole sweep's is boat-steps / wall. On a 2-core host shared with other work the per-process figure
falls when both cores are busy: give the host's load with the figure.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.config import read_scenario_data  # noqa: E402
from usvctl.offline.sweep import parse_sweep, points, sweep  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fleet", type=Path, default=ROOT / "config" / "fleets" / "seed-6.yaml")
    ap.add_argument("--sweep", default="current=0:0.3,wind=0:6")
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    data = read_scenario_data(args.fleet)
    axes = parse_sweep(args.sweep, args.steps)
    print(f"{args.fleet.name}, {args.sweep} ({len(points(axes))} points), load average {os.getloadavg()[0]:.2f}")
    for jobs in args.jobs:
        start = time.perf_counter()
        results = sweep(data, str(args.fleet), axes, jobs)
        wall = time.perf_counter() - start
        steps = sum(r.boat_steps for r in results)
        print(f"  jobs {jobs}: {steps:.3g} boat-steps in {wall:.1f} s: {steps / wall / jobs:.3g} per process, "
              f"{steps / wall:.3g} in all (target >= 1e6 per core); "
              f"{sum(r.verdict == 'sound' for r in results)} of {len(results)} sound")


if __name__ == "__main__":
    main()
