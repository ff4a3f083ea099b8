"""Tune the Follow-style baseline (benchmarks/follow_baseline.py) offline, in still water, on the core plant.

    python benchmarks/follow_tune.py [--fleet config/fleets/seed-6.yaml] [--grid] [--gains JSON] [--env JSON]

The fleet flies its schedule in one process on ``usvctl.core.plant`` (the SITL's physics: seed Eq. 1, the
fleet's mixers, the water of --env), 50 Hz physics, the baseline at the fleet's control rate on the
measurements of ``usvctl.core.sensors`` (exact unless --env gives noise, latency, loss; a lost sample keeps
the last one; neighbours see each other's measurements, the leader is exact), its commands through ``OutputShaper`` (what ArduPilot's ESCs really get), the virtual leader on
its path; the run is judged by ``usvctl.offline.evaluate.result_from_trace`` and ``metrics.compute`` like a
SITL run. ``--grid`` searches the position, heading and inner-loop gains around the defaults (coordinate
descent) and prints the best; the objective is the worst follower's RMS error after t = 20 s (the initial 1 m offsets gone) (radians of
psi counted as metres at the boat's distance). Prints, asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from follow_baseline import DEFAULT_GAINS, FollowController, FollowGains  # noqa: E402
from usvctl.config import scenario_from_dict  # noqa: E402
from usvctl.core.ardupilot_rc import OutputShaper  # noqa: E402
from usvctl.core.controller import Measurement, virtual_vehicle  # noqa: E402
from usvctl.core.environment import Environment  # noqa: E402
from usvctl.core.mixer import mixer_from_config  # noqa: E402
from usvctl.core.plant import Plant  # noqa: E402
from usvctl.core.sensors import Sensors  # noqa: E402
from usvctl.offline import metrics  # noqa: E402
from usvctl.offline.evaluate import result_from_trace  # noqa: E402
from usvctl.offline.trace import TRACE_FIELDS  # noqa: E402

import yaml  # noqa: E402


class _Nb:
    __slots__ = ("x", "y", "theta", "vx", "vy", "omega")

    def __init__(self, x, y, theta, vx, vy, omega):
        self.x, self.y, self.theta, self.vx, self.vy, self.omega = x, y, theta, vx, vy, omega


def simulate(doc: dict, gains: FollowGains, duration: float | None = None, physics_hz: float = 50.0):
    """(SimResult, metrics document) of the fleet ``doc`` flown by the baseline offline."""
    sc = scenario_from_dict(doc)
    duration = duration or sc.duration
    env = Environment.from_config(doc.get("environment"))
    real = [b for b in sc.boats if b.law != "virtual"]
    virt = [b for b in sc.boats if b.law == "virtual"]
    rate = float(doc.get("daemon", {}).get("rate_hz", 20.0))
    period = 1.0 / rate
    sub = max(1, round(physics_hz * period))
    plant = Plant([b.truth_vessel for b in real], [mixer_from_config(b.truth_actuators) for b in real],
                  [b.initial for b in real], env.water, env.thruster_tau_s)
    ctrls = {b.id: FollowController(b, sc.formation, 0.0, gains, period) for b in real}
    shapers = {b.id: OutputShaper("skid") for b in real}
    order = [i for i in sc.formation.order if i in ctrls]
    col = {b.id: k for k, b in enumerate(real)}
    cmds = np.zeros((len(real), 2))
    sensors = Sensors(len(real), env)      # the environment's noise, latency and loss on each boat's telemetry
    seen = plant.measure()
    header = ["t"] + [f"{f}_{b.id}" for b in real for f in TRACE_FIELDS]
    rows = []
    steps = int(round(duration / period))
    for n in range(steps + 1):
        t = n * period
        got = sensors.deliver(t, plant.measure())
        if got is not None:                # a lost sample: the boat keeps the last one it had
            _, zs, ok = got
            seen[ok] = zs[ok]
        z = seen
        states = {b.id: _Nb(*[virtual_vehicle(b.trajectory, t)[1][k] for k in (0, 1, 6, 2, 3, 7)]) for b in virt}
        for bid in col:
            x, y, th, vx, vy, r = z[col[bid]]
            states[bid] = _Nb(x, y, th, vx, vy, r)
        for bid in order:
            ref = sc.formation.members[bid].neighbours[0]
            out = ctrls[bid].step(t, Measurement(*z[col[bid]]), states[ref])
            shapers[bid].override(*out.commands)
            cmds[col[bid]] = shapers[bid].output
        rows.append([t] + [v for b in real for v in (*plant.state[col[b.id]], plant.F[col[b.id]], plant.T[col[b.id]])])
        if n == steps:
            break
        for _ in range(sub):
            plant.step(cmds, period / sub)
    res = result_from_trace(sc, header, np.array(rows))
    return res, metrics.compute(res)


def score(res, doc_metrics, t_from: float = 20.0) -> float:
    """Worst follower's RMS error after t_from (psi in radians times the boat's l, in metres)."""
    worst = 0.0
    keep = res.t >= t_from
    for b in res.scenario.boats:
        if b.law not in ("lpsi", "ll"):
            continue
        e = np.asarray(res.boats[b.id].errors, dtype=float)[keep]
        if b.law == "lpsi":
            l = np.asarray(res.boats[b.id].outputs, dtype=float)[keep, 0]
            e = np.stack([e[:, 0], e[:, 1] * l], axis=1)
        rms = float(np.sqrt(np.nanmean(np.sum(e ** 2, axis=1))))
        worst = max(worst, rms if math.isfinite(rms) else math.inf)
        if doc_metrics["boats"][str(b.id)]["diverged"]:
            worst = math.inf
    return worst


def summary(doc_metrics) -> str:
    parts = []
    for bid, m in doc_metrics["boats"].items():
        if m["law"] in ("lpsi", "ll"):
            parts.append(f"{bid}:[{', '.join(f'{v:+.3f}' for v in m['final_errors'])}]{'D' if m['diverged'] else ''}")
    return " ".join(parts)


GRID = {"along_p": [0.15, 0.2, 0.3, 0.5, 0.8, 1.2], "xtrack_p": [0.3, 0.5, 0.8, 1.2, 1.6, 2.5, 3.5],
        "xtrack_i": [0.0, 0.02, 0.05, 0.1, 0.2, 0.4, 0.8], "heading_p": [1.0, 1.5, 2.0, 3.0],
        "speed_p": [0.2, 0.4, 0.8, 1.2], "speed_i": [0.1, 0.2, 0.5, 1.0], "rate_p": [0.2, 0.4, 0.8, 1.2],
        "rate_i": [0.1, 0.2, 0.5, 1.0], "rate_max": [0.5, 0.8, 1.2]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fleet", type=Path, default=ROOT / "config" / "fleets" / "seed-6.yaml")
    ap.add_argument("--gains", help="JSON object overriding FollowGains fields (the start of --grid)")
    ap.add_argument("--env", help="JSON environment block (default still water)")
    ap.add_argument("--grid", action="store_true", help="coordinate descent over GRID")
    ap.add_argument("--passes", type=int, default=2)
    ap.add_argument("--duration", type=float)
    args = ap.parse_args()
    doc = yaml.safe_load(args.fleet.read_text())
    if args.env:
        doc["environment"] = json.loads(args.env)
    gains = replace(DEFAULT_GAINS, **json.loads(args.gains)) if args.gains else DEFAULT_GAINS
    res, m = simulate(doc, gains, args.duration)
    best = score(res, m)
    print(f"start: score {best:.4f} m  final {summary(m)}")
    if not args.grid:
        return
    for p in range(args.passes):
        for name, values in GRID.items():
            for v in values:
                if v == getattr(gains, name):
                    continue
                g = replace(gains, **{name: v})
                res, m = simulate(doc, g, args.duration)
                s = score(res, m)
                print(f"  pass {p} {name}={v}: {s:.4f} m", flush=True)
                if s < best:
                    best, gains = s, g
            print(f"pass {p} after {name}: best {best:.4f} m with {name}={getattr(gains, name)}", flush=True)
    res, m = simulate(doc, gains, args.duration)
    print(f"best: score {best:.4f} m  final {summary(m)}")
    print("gains:", json.dumps(asdict(gains)))


if __name__ == "__main__":
    main()
