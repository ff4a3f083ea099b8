"""The safety layer in ``usvctl sim``: the adversarial cases of issue 11, each with the layer on and off.

Off must show the conflict (centres closer than ``min_separation``, most of them a hull contact), so each
test can fail; on, no two centres come closer than ``min_separation`` less the zero-order hold's share:
within one 50 ms tick the relative acceleration of two hulls changes by at most a few m/s^2 (the default
thrusters give p about 2 m/s^2 astern and 4 m/s^2 ahead), which moves them by a_rel dt^2 / 2 < 1 cm.
With no conflict the layer changes nothing: the trajectories are those of the plain law, bit for bit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import load_scenario, scenario_from_dict
from usvctl.offline import metrics
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
HOLD_MARGIN = 0.01   # m: the zero-order hold's share (module docstring)


def seed6_lost_boat(kind: str = "killed", duration: float | None = None):
    """seed-6 with boat 3 taken off the bus at t = 40 s, during the shape change (issue 11's case)."""
    data = yaml.safe_load((ROOT / "config" / "fleets" / "seed-6.yaml").read_text())
    fault = {"boat": 3, "at": 40, "kind": kind}
    if duration is not None:
        fault["duration"] = duration
    data["faults"] = [fault]
    return scenario_from_dict(data, "seed-6 with boat 3 lost at 40 s")


CASES = {
    "stopped boat in a follower's path": lambda: load_scenario(SCENARIOS / "safety-stopped-boat.yaml"),
    "slots that swap sides": lambda: load_scenario(SCENARIOS / "safety-slot-swap.yaml"),
    "two formations head-on": lambda: load_scenario(SCENARIOS / "safety-head-on.yaml"),
    "lost neighbour during a shape change": seed6_lost_boat,
}


def _run(make, on: bool):
    sc = make()
    sc.safety = dataclasses.replace(sc.safety, enabled=on)
    res = simulate(sc)
    return sc, res, metrics.compute(res)


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    make = CASES[request.param]
    return request.param, _run(make, False), _run(make, True)


def test_without_the_layer_the_case_is_a_conflict(case):
    name, (sc, _, m_off), _ = case
    sep = m_off["separation"]
    assert sep["min_m"] < sc.safety.min_separation, (name, sep)


def test_with_the_layer_no_two_hulls_come_closer_than_the_separation(case):
    name, _, (sc, res, m_on) = case
    sep = m_on["separation"]
    assert sep["min_m"] >= sc.safety.min_separation - HOLD_MARGIN, (name, sep)
    assert sep["contacts"] == []
    # the layer did act, and the boats that used it say so in metrics.json
    acting = {b for b, e in m_on["boats"].items() if e.get("safety", {}).get("active_s")}
    assert acting, name
    for b in acting:
        assert m_on["boats"][b]["safety"]["against"], (name, b)


def test_the_off_runs_count_their_contacts_as_events(case):
    name, (sc, res, m_off), _ = case
    sep = m_off["separation"]
    if sep["min_m"] >= sc.safety.contact_distance:
        assert sep["contacts"] == []
        return
    assert sep["contacts"], name
    for c in sep["contacts"]:
        assert c["min_m"] < sc.safety.contact_distance
        assert c["t_end"] is None or c["t_end"] > c["t_start"]
    assert min(c["min_m"] for c in sep["contacts"]) == pytest.approx(sep["min_m"])


def test_the_lost_neighbour_case_reforms_and_converges():
    """seed-6, boat 3 killed at t = 40 s: 5 and 6 re-attach to the boats 3 followed, keep clear of the hull
    3 leaves on the water, no boat diverges, and 5 and 6 end at their slots within the fleet's tolerance."""
    sc, res, m = _run(seed6_lost_boat, True)
    for b in ("5", "6"):
        e = m["boats"][b]
        assert "reattached" in e["failsafe"], e["failsafe"]
        assert not e["diverged"], e["problems"]
        assert abs(e["final_errors"][0]) < sc.tolerance_l and abs(e["final_errors"][1]) < sc.tolerance_l
    assert not any(e["diverged"] for k, e in m["boats"].items() if k != "3")
    assert m["separation"]["min_m"] >= sc.safety.min_separation - HOLD_MARGIN


@pytest.mark.parametrize("path", ["seed-4.3a-rect-to-triangle.yaml", "seed-4.3b-triangle-to-rect.yaml",
                                  "seed-4.2-ll-line.yaml"])
def test_with_no_conflict_the_layer_changes_nothing(path):
    sc = load_scenario(SCENARIOS / path)
    on = simulate(sc)
    assert not any(any(x) for tr in on.boats.values() for x in tr.safety)
    sc.safety = dataclasses.replace(sc.safety, enabled=False)
    off = simulate(sc)
    assert np.array_equal(on.states, off.states, equal_nan=True)
    assert np.array_equal(on.F, off.F) and np.array_equal(on.T, off.T)


def test_usvctl_sim_writes_the_contacts_it_counts(tmp_path):
    """`usvctl sim` of the slot swap without the layer: contacts.csv (the SITL's columns) holds the one contact
    that metrics.json counts, with the same pair and closest distance."""
    import csv
    import json
    import subprocess
    import sys

    data = yaml.safe_load((SCENARIOS / "safety-slot-swap.yaml").read_text())
    data["safety"] = {"enabled": False}
    path = tmp_path / "swap.yaml"
    path.write_text(yaml.safe_dump(data))
    p = subprocess.run([sys.executable, "-m", "usvctl", "sim", str(path), "--out", str(tmp_path / "run"), "--no-figures"],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    sep = json.loads((tmp_path / "run" / "metrics.json").read_text())["separation"]
    with (tmp_path / "run" / "contacts.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(sep["contacts"]) == 1, (rows, sep)
    assert (int(rows[0]["boat_a"]), int(rows[0]["boat_b"])) == (2, 3)
    assert float(rows[0]["min_distance_m"]) == pytest.approx(sep["contacts"][0]["min_m"], abs=1e-4)
    assert float(rows[0]["min_distance_m"]) < 2 * 0.75


def test_a_run_with_a_dead_daemon_is_judged_by_what_its_followers_flew(tmp_path):
    """``fleet up``'s judgement of a trace with a death (``evaluate_trace(..., lost=)``): the trace of the
    lost-neighbour case, judged without being told of the death, has 5 and 6 far from slots they no longer
    fly to; told of it, their controllers are replayed and they are re-attached and converged there."""
    from usvctl.offline.evaluate import evaluate_trace
    from usvctl.offline.trace import write_trace

    sc, res, _ = _run(seed6_lost_boat, True)
    path = tmp_path / "trace.csv"
    write_trace(path, res.ids, res.t, res.states, res.F, res.T)
    plain = load_scenario(ROOT / "config" / "fleets" / "seed-6.yaml")     # no faults: fleet up's flown file
    blind = metrics.compute(evaluate_trace(plain, path))
    told = metrics.compute(evaluate_trace(plain, path, lost={3: 40.0}))
    for b in ("5", "6"):
        assert max(abs(v) for v in blind["boats"][b]["final_errors"]) > 1.0, blind["boats"][b]["final_errors"]
        e = told["boats"][b]
        assert "reattached" in e["failsafe"], e["failsafe"]
        assert max(abs(v) for v in e["final_errors"]) < sc.tolerance_l, e["final_errors"]
    assert "killed" in told["boats"]["3"]["failsafe"]
