"""Slot assignment figures (issue 12 item 4): ``assign: auto`` against keeping the roles.

1. Planning time of an assigned change, what every daemon does on ``formation set SHAPE --assign auto``
   (``Formation.command``: the assignment, the tree planned again for the places taken, the new shapes'
   numbers), and of ``core.assignment.optimal_assignment`` alone, for 10, 20, 30 and 100 boats on
   vee -> diamond at 5 m (the tree planned by ``usvctl formation plan`` for both shapes);
2. per ordered pair of template kinds (10 boats, 5 m, the tree planned for the pair): the longest path, the
   total travel and the closest pass between centres (leader included) of the desired places, keeping the
   roles (the slot profile: l-psi boats on arcs about their neighbour, l-l boats straight) and assigned
   (straight, simultaneous); the closest pass kept is sampled on 400 steps of the change, the assigned one
   exact (``assignment.closest_pass``).

3. with --check, ``usvctl check`` on every pair's change, kept and assigned.

Prints figures, asserts nothing:  python benchmarks/bench_assign.py [--sizes 10,20,30,100] [--boats 10] [--check]
"""

from __future__ import annotations

import argparse
import copy
import itertools
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from usvctl.config import scenario_from_dict  # noqa: E402
from usvctl.core.assignment import optimal_assignment  # noqa: E402
from usvctl.core.formation import LAWS_ROOT  # noqa: E402
from usvctl.core.templates import KINDS, MIN_FOLLOWERS  # noqa: E402
from usvctl.offline.planner import plan_doc, templates_fleet  # noqa: E402

SPACING = 5.0


def planned(n: int, a: str, b: str):
    """The scenario of n boats (boat 1 a virtual leader) flying template a, with b among its shapes, the tree
    planned by ``formation plan`` for the change a -> b; and the at of that change."""
    doc = templates_fleet(n, [(a, {"kind": a, "spacing": SPACING}), (b, {"kind": b, "spacing": SPACING})])
    p = plan_doc(doc, "bench", run_check=False)
    at = p.doc["schedule"][1]["at"]
    doc = copy.deepcopy(p.doc)
    doc["schedule"] = doc["schedule"][:1]
    return scenario_from_dict(doc, "bench"), at


def lpsi(era) -> int:
    """How many boats the tree planned after an assigned change flies on l-psi (to a leader)."""
    return sum(c.law == "lpsi" for c in era.plan.choices.values())


def timing(sizes: list[int], repeat: int = 3) -> None:
    print(f"planning time of an assigned change vee -> diamond at {SPACING:g} m [s] (best of {repeat})")
    print(f"{'boats':>6} {'Formation.command':>18} {'assignment alone':>17} {'cost':>8} {'searched':>8} "
          f"{'crossings':>9} {'l-psi':>6} {'depth':>6} {'total m':>8} {'closest m':>9}")
    for n in sizes:
        sc, at = planned(n, "vee", "diamond")
        leader = next(i for i in sc.formation.order if sc.formation.members[i].law in LAWS_ROOT)
        best_cmd = best_core = math.inf
        for _ in range(repeat):
            f = copy.deepcopy(sc.formation)
            t = time.perf_counter()
            f.command("diamond", at, "auto", "slots", f.trajectories[leader], "auto")
            best_cmd = min(best_cmd, time.perf_counter() - t)
            era = f.eras()[-1]
            old = {i: era.old[i] for i in era.takes}
            new = {r: f.slots("diamond")[r] for r in era.takes}
            roots = {i: era.old[i] for i in era.old if i not in era.takes}
            t = time.perf_counter()
            optimal_assignment(old, new, roots, f.separation)
            best_core = min(best_core, time.perf_counter() - t)
        a = era.assignment
        print(f"{n:>6} {best_cmd:>18.3f} {best_core:>17.4f} {a.cost:>8} {a.searched:>8} {a.crossings:>9} "
              f"{lpsi(era):>6} {era.plan.depth():>6} {a.total:>8.1f} {a.closest:>9.2f}", flush=True)


def kept(f, a: str, b: str, samples: int = 400) -> tuple[float, float, float]:
    """(longest path, total travel, closest pass) of the roles kept: ``Formation``'s own slot profile."""
    prev, lengths, closest = None, {}, math.inf
    for k in range(samples + 1):
        places = f._moving_places(a, b, k / samples, 0.0, 0.0)
        com = {i: places[i][1][0] for i in places}
        for i, j in itertools.combinations(sorted(com), 2):
            closest = min(closest, math.dist(com[i], com[j]))
        if prev is not None:
            for i in com:
                lengths[i] = lengths.get(i, 0.0) + math.dist(com[i], prev[i])
        prev = com
    return max(lengths.values()), sum(lengths.values()), closest


def checked(n: int) -> None:
    """``usvctl check`` on every template pair's change, the roles kept and assigned (the tree planned again)."""
    from usvctl.offline.check import check
    print(f"\nusvctl check per template pair, {n} boats at {SPACING:g} m: roles kept | assign auto")
    print(f"{'change':<26} {'keep':<6} {'auto':<6} problems (auto)")
    bad = 0
    for a, b in itertools.permutations(KINDS, 2):
        if n - 1 < max(MIN_FOLLOWERS[a], MIN_FOLLOWERS[b]):
            continue
        verdicts, problems = [], ""
        for assign in ("keep", "auto"):
            sc, at = planned(n, a, b)
            f = sc.formation
            leader = next(i for i in f.order if f.members[i].law in LAWS_ROOT)
            f.command(b, at, "auto", "slots", f.trajectories[leader], assign)
            ok, lines = check(sc)
            verdicts.append("ok" if ok else "FAIL")
            if assign == "auto" and not ok:
                bad += 1
                problems = "; ".join(line for line in lines if "FAIL" in line)[:120]
        print(f"{a + ' -> ' + b:<26} {verdicts[0]:<6} {verdicts[1]:<6} {problems}", flush=True)
    print(f"assigned changes check finds unsound: {bad}")


def pairs(n: int) -> None:
    print(f"\nper template pair, {n} boats at {SPACING:g} m: longest path / total travel / closest pass [m], "
          f"keeping the roles vs assign auto (separation 2 m)")
    print(f"{'change':<26} {'keep longest':>12} {'total':>7} {'closest':>8} | {'auto longest':>12} {'total':>7} "
          f"{'closest':>8} {'moved':>6} {'l-psi':>6} {'depth':>6} {'cost':>8} {'crossings':>9}")
    for a, b in itertools.permutations(KINDS, 2):
        if n - 1 < max(MIN_FOLLOWERS[a], MIN_FOLLOWERS[b]):
            continue
        name = f"{a} -> {b}"
        try:
            sc, at = planned(n, a, b)
        except Exception as exc:   # noqa: BLE001 -- a pair the planner refuses is a figure too
            print(f"{name:<26} planning refused: {exc}")
            continue
        f = sc.formation
        k_long, k_total, k_close = kept(f, a, b)
        leader = next(i for i in f.order if f.members[i].law in LAWS_ROOT)
        try:
            f.command(b, at, "auto", "slots", f.trajectories[leader], "auto")
        except ValueError as exc:
            print(f"{name:<26} {k_long:>12.1f} {k_total:>7.1f} {k_close:>8.2f} | refused: {exc}")
            continue
        era = f.eras()[-1]
        x = era.assignment
        moved = sum(1 for i, r in era.takes.items() if i != r)
        print(f"{name:<26} {k_long:>12.1f} {k_total:>7.1f} {k_close:>8.2f} | {x.longest:>12.1f} {x.total:>7.1f} "
              f"{x.closest:>8.2f} {moved:>6} {lpsi(era):>6} {era.plan.depth():>6} {x.cost:>8} {x.crossings:>9}",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="10,20,30,100", help="fleet sizes (boats, the leader included)")
    ap.add_argument("--boats", type=int, default=10, help="fleet size of the template-pair table")
    ap.add_argument("--no-pairs", action="store_true")
    ap.add_argument("--no-timing", action="store_true")
    ap.add_argument("--check", action="store_true", help="also run usvctl check on every pair, kept and assigned "
                                                         "(a few minutes)")
    args = ap.parse_args()
    if not args.no_timing:
        timing([int(s) for s in args.sizes.split(",")])
    if not args.no_pairs:
        pairs(args.boats)
    if args.check:
        checked(args.boats)


if __name__ == "__main__":
    main()
