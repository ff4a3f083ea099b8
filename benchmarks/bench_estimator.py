"""What one daemon tick's estimator costs (issue 7's target: the daemon with compensation under 5 % of a core at 50
Hz): prints figures, asserts nothing. Run: python benchmarks/bench_estimator.py [--seconds 10] [--rate 50]

The filter of one boat (``core.estimator.FleetEstimator``: observe, the estimate the laws take, the commands
sent), in this process, timed by CPU time two ways:
- back to back: ticks one after the other, the code and its data hot in the caches (what a profile shows);
- spaced: one tick per period of ``--rate`` with the process asleep between them, as in the daemon, where each
  tick starts with cold caches and branch predictors. That is the figure the daemon pays.
The same for the per-boat controller's step (``core.controller.BoatController``, an l-psi boat behind the virtual
leader) for comparison. On a shared host the spaced figure rises with the other work (it evicts the caches).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.config import load_scenario  # noqa: E402
from usvctl.core.controller import BoatController, Measurement  # noqa: E402
from usvctl.core.estimator import FleetEstimator  # noqa: E402
from usvctl.core.mixer import mixer_from_config  # noqa: E402


def _filter_tick(sc):
    b, c = sc.boat(2), sc.compensation
    est = FleetEstimator([b.vessel], [mixer_from_config(b.actuators)], np.array([b.lag_s]), c.position_m,
                         c.heading_deg, c.velocity_mps, c.yaw_rate_dps, c.latency_s)
    state = {"t": 0.0}

    def tick(h: float) -> None:
        t = state["t"] = state["t"] + h
        est.observe(t, np.array([[t, 0.0, 0.0, 1.0, 0.0, 0.0]]))
        est.own(0), est.drift(0)
        est.sent(t, np.array([(0.2, 0.2)]))
    return tick


def _controller_tick(sc):
    ctrl = BoatController(sc.boat(2), sc.formation, 0.0)
    leader = BoatController(sc.boat(1), sc.formation, 0.0)
    x0, y0, th0 = sc.boat(2).initial[:3]
    state = {"t": 0.0}

    def tick(h: float) -> None:
        t = state["t"] = state["t"] + h
        views = {1: (leader.step(t, None, {}).published, "fresh")}
        ctrl.step(t, Measurement(x0 + t, y0, th0, 1.0, 0.0, 0.0), views)
    return tick


def _cpu_per_tick(tick, h: float, seconds: float, spaced: bool) -> float:
    for _ in range(50):
        tick(h)
    n, c0, w0 = 0, time.process_time(), time.perf_counter()
    while time.perf_counter() - w0 < seconds:
        tick(h)
        n += 1
        if spaced:
            time.sleep(h)
    return (time.process_time() - c0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=50.0)
    args = ap.parse_args()
    sc = load_scenario(ROOT / "config" / "fleets" / "seed-6.yaml")
    h = 1.0 / args.rate
    print(f"load average {os.getloadavg()[0]:.2f}; {args.rate:g} Hz")
    for name, make in (("estimator", _filter_tick), ("controller", _controller_tick)):
        hot = _cpu_per_tick(make(sc), h, args.seconds / 2, spaced=False)
        cold = _cpu_per_tick(make(sc), h, args.seconds, spaced=True)
        print(f"  {name}: back to back {hot * 1e3:.3f} ms a tick; spaced {cold * 1e3:.3f} ms a tick = "
              f"{100 * cold * args.rate:.1f} % of a core at {args.rate:g} Hz")


if __name__ == "__main__":
    main()
