"""The safety layer's figures (issue 11): prints them, asserts nothing. Run: python benchmarks/bench_safety.py

1. The adversarial cases of tests/test_safety_scenarios.py in `usvctl sim`, each with the layer off and on:
   the closest approach of two centres, hull contacts, how long a barrier was active (summed over boats),
   and the formation error it cost: the RMS over the run of every follower's output errors (the lost boat
   left out), on minus off.
2. The filter's cost per tick, in-process: ``BoatController.step`` of an l-l boat with 29 other hulls on
   the bus against none (nothing near, so nothing active: the usual tick), and ``SafetyFilter.filter``
   alone with 1 and 3 barriers active. The daemon's own figures with 30 members on the bus come from
   ``python benchmarks/bench_daemon.py --members 30``.
"""

from __future__ import annotations

import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
from test_safety_scenarios import CASES  # noqa: E402

from usvctl.config import load_scenario  # noqa: E402
from usvctl.config.deploy import safety_filter  # noqa: E402
from usvctl.core.controller import BoatController, Measurement  # noqa: E402
from usvctl.core.laws import Neighbour, Own, point_kinematics  # noqa: E402
from usvctl.core.safety import Obstacle  # noqa: E402
from usvctl.offline import metrics  # noqa: E402
from usvctl.offline.sim import simulate  # noqa: E402


def _formation_rms(res) -> float:
    errs = []
    for b in res.scenario.boats:
        if b.law in ("lpsi", "ll") and "killed" not in res.boats[b.id].modes:
            e = np.asarray(res.boats[b.id].errors, dtype=float)
            errs.append(e[np.isfinite(e).all(axis=1)])
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e ** 2)))


def cases() -> None:
    print("| case | closest approach off / on [m] | contacts off / on | barrier active [s] | formation RMS off / on |")
    print("|---|---|---|---|---|")
    for name, make in CASES.items():
        row = {}
        for on in (False, True):
            sc = make()
            sc.safety = dataclasses.replace(sc.safety, enabled=on)
            res = simulate(sc)
            m = metrics.compute(res)
            active = sum((e.get("safety") or {}).get("active_s", 0.0) for e in m["boats"].values())
            row[on] = (m["separation"]["min_m"], len(m["separation"]["contacts"]), active, _formation_rms(res))
        (a0, c0, _, r0), (a1, c1, t1, r1) = row[False], row[True]
        print(f"| {name} | {a0:.2f} / {a1:.2f} | {c0} / {c1} | {t1:.1f} | {r0:.3f} / {r1:.3f} |", flush=True)
    print(f"(min_separation {load_scenario(ROOT / 'config/scenarios/safety-head-on.yaml').safety.min_separation:g} m, "
          "contact 1.5 m; off the RMS includes the collision itself)")


def _time(fn, n: int) -> tuple[float, float]:
    """(median, p99) of n calls in microseconds."""
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e6)
    out.sort()
    return statistics.median(out), out[int(0.99 * n)]


def cost() -> None:
    sc = load_scenario(ROOT / "config/fleets/seed-6.yaml")
    b = sc.boat(6)
    ctrl_plain = BoatController(b, sc.formation, 0.0, 1.0)
    ctrl_safe = BoatController(b, sc.formation, 0.0, 1.0, safety_filter(sc, 6))
    m = Measurement(-10.0, -5.0, 0.0, 1.0, 0.0, 0.0)
    views = {3: (Neighbour(-4.0, -3.0, 1.0, 0.0, 0.0, 0.0), "fresh"), 5: (Neighbour(-10.0, 0.0, 1.0, 0.0, 0.0, 0.0), "fresh")}
    others = {100 + j: (Obstacle(-40.0 - 6 * (j // 6), 20.0 + 6 * (j % 6), 1.0, 0.0, 0.0, 0.0), 0.02) for j in range(29)}
    n = 20000
    p50a, p99a = _time(lambda: ctrl_plain.step(5.0, m, views), n)
    p50b, p99b = _time(lambda: ctrl_safe.step(5.0, m, views, others), n)
    print(f"BoatController.step, l-l boat: no layer {p50a:.1f} us (p99 {p99a:.1f}); with the layer and 29 hulls, "
          f"none near {p50b:.1f} us (p99 {p99b:.1f}): +{p50b - p50a:.1f} us a tick, {(p50b - p50a) * 50 / 1e4:.2f} % "
          "of a core at 50 Hz")
    flt = safety_filter(sc, 6)
    own = Own(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    k = point_kinematics(own, b.vessel, b.d)
    near = [Obstacle(k.px + flt.radius + 1.0, 0.3, -0.5, 0.0, 0.0, 0.0),
            Obstacle(k.px + 1.0, k.py + flt.radius + 0.8, 0.0, -0.5, 0.0, 0.0),
            Obstacle(k.px + 1.0, k.py - flt.radius - 0.8, 0.0, 0.5, 0.0, 0.0)]
    for count in (1, 3):
        obs = {j: o for j, o in enumerate(near[:count])}
        assert flt.filter(own, 300.0, 0.0, obs).active
        p50, p99 = _time(lambda: flt.filter(own, 300.0, 0.0, obs), 5000)
        print(f"SafetyFilter.filter with {count} barrier(s) active: {p50:.1f} us (p99 {p99:.1f})")


if __name__ == "__main__":
    cost()
    cases()
