"""Planning figures (issue 12): how long `usvctl formation plan` takes to plan a tree.

1. Planning time (core.plan.plan_tree alone, and the whole file: resolve the shapes, plan, write, load
   the planned file) for 10, 30 and 100 boats on vee -> diamond and grid -> circle at 5 m;
2. with --sweep, every template kind for N = 2..30 boats (8 m -> 5 m, the test's open -> close change)
   planned and flown through `usvctl check`: the verdicts, the laws chosen and the time taken.

Prints figures, asserts nothing:  python benchmarks/bench_plan.py [--sweep] [--sizes 10,30,100]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from usvctl.core.formation import LAWS_ROOT  # noqa: E402
from usvctl.core.plan import plan_tree  # noqa: E402
from usvctl.core.templates import KINDS, MIN_FOLLOWERS  # noqa: E402
from usvctl.offline.planner import _provisional, plan_doc, templates_fleet  # noqa: E402


def timing(sizes: list[int], repeat: int = 3) -> None:
    print("planning time [s] (best of %d)" % repeat)
    print(f"{'boats':>6} {'shapes':<16} {'plan_tree':>10} {'whole file':>11} {'l-psi':>6} {'l-l':>5} {'depth':>6}")
    for pair in (("vee", "diamond"), ("grid", "circle")):
        for n in sizes:
            doc = templates_fleet(n, [(k, {"kind": k, "spacing": 5.0}) for k in pair])
            _, sc = _provisional(doc, "bench")
            f = sc.formation
            roots = {i: f.roots[i] for i in f.members if f.members[i].law in LAWS_ROOT}
            followers = [b.id for b in sc.boats if b.law not in LAWS_ROOT]
            places = {name: {i: f.slot_places(name)[i] for i in followers} for name in f.shapes}
            d = {i: f.members[i].d for i in followers}
            best_core = best_file = float("inf")
            for _ in range(repeat):
                t = time.perf_counter()
                p = plan_tree(roots, followers, places, d, [pair])
                best_core = min(best_core, time.perf_counter() - t)
                t = time.perf_counter()
                plan_doc(doc, "bench", run_check=False)
                best_file = min(best_file, time.perf_counter() - t)
            lpsi = sum(c.law == "lpsi" for c in p.choices.values())
            print(f"{n:>6} {'->'.join(pair):<16} {best_core:>10.3f} {best_file:>11.3f} {lpsi:>6} "
                  f"{len(p.choices) - lpsi:>5} {p.depth():>6}", flush=True)


def sweep(kinds: list[str], sizes: range) -> None:
    print(f"\ntemplates {', '.join(kinds)}, N = {sizes.start}..{sizes.stop - 1}, open (8 m) -> close (5 m), "
          "usvctl check on the plan")
    print(f"{'kind':<13} {'N':>3} {'verdict':<8} {'l-psi':>6} {'l-l':>5} {'over s':>7} {'check s':>8}  problems")
    fails = 0
    for kind in kinds:
        for n in sizes:
            if n - 1 < MIN_FOLLOWERS[kind]:
                print(f"{kind:<13} {n:>3} {'refused':<8} (a {kind} needs {MIN_FOLLOWERS[kind]} followers)")
                continue
            t = time.perf_counter()
            planned = plan_doc(templates_fleet(n, [("open", {"kind": kind, "spacing": 8.0}),
                                                    ("close", {"kind": kind, "spacing": 5.0})]), "sweep")
            lpsi = sum(c.law == "lpsi" for c in planned.plan.choices.values())
            bad = [line for line in planned.check_lines if "FAIL" in line]
            fails += not planned.ok
            print(f"{kind:<13} {n:>3} {'ok' if planned.ok else 'FAIL':<8} {lpsi:>6} "
                  f"{len(planned.plan.choices) - lpsi:>5} {planned.scenario.formation.schedule[1].over:>7.0f} "
                  f"{time.perf_counter() - t:>8.1f}  {'; '.join(bad[:2])}", flush=True)
    print(f"predicted failures: {fails}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10,30,100")
    ap.add_argument("--sweep", action="store_true", help="also every template for N = 2..30 through usvctl check")
    ap.add_argument("--kinds", default=",".join(KINDS), help="the sweep's template kinds (default all)")
    ap.add_argument("--sweep-sizes", default="2-30", metavar="A-B", help="the sweep's fleet sizes N (default 2-30)")
    ap.add_argument("--no-timing", action="store_true", help="skip the planning-time table")
    args = ap.parse_args()
    kinds = args.kinds.split(",")
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        ap.error(f"--kinds: unknown kind(s) {', '.join(unknown)} (kinds are {', '.join(KINDS)})")
    try:
        a, b = (int(x) for x in args.sweep_sizes.split("-"))
    except ValueError:
        ap.error(f"--sweep-sizes: expected A-B, e.g. 2-30, got {args.sweep_sizes!r}")
    if not 2 <= a <= b:
        ap.error(f"--sweep-sizes: need 2 <= A <= B, got {args.sweep_sizes!r}")
    if not args.no_timing:
        timing([int(x) for x in args.sizes.split(",")])
    if args.sweep:
        sweep(kinds, range(a, b + 1))


if __name__ == "__main__":
    main()
