"""The fleet on real water in ``usvctl sim``: current, wind and a wrong model, with and without compensation.

The fleet is seed-6 as shipped (config/fleets/seed-6.yaml: the leader on the parabola, every follower 1 m
and 10 degrees off its place, the rectangle-to-triangle change at 30 s) with a 30 s warm-up, so that the
maneuver starts in water the boats already sail in, as ``fleet up`` does.

Without compensation the seed's laws have no integral action: a constant unmodelled acceleration a of
the point p leaves an output error of a / lambda^2. A 0.5 m/s current seen as speed through the water
misplaces the damping by d11 * 0.5 / m11 = 0.175 m/s^2, i.e. ~0.5 m at lambda = 0.6; 8 m/s of wind
(64 N) is 0.32 m/s^2 on m11 = 200 kg, ~0.9 m; a 20 % heavier hull asks 20 % of the maneuver's
accelerations back, some 0.1 m. So the plain law must end more than 5 cm off in each case (the test
can fail), and the compensated one within the issue's 1 cm and 1 mrad with no boat diverged.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import ConfigError, scenario_from_dict
from usvctl.offline import metrics
from usvctl.offline.check import check
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
FLEET = yaml.safe_load((ROOT / "config" / "fleets" / "seed-6.yaml").read_text())
SCENARIOS = ROOT / "config" / "scenarios"
MODEL_PLUS = {"vessel": {"m11": 240.0, "m22": 300.0, "m33": 96.0, "d11": 84.0, "d22": 120.0, "d33": 60.0}}
MODEL_MINUS = {"vessel": {"m11": 160.0, "m22": 200.0, "m33": 64.0, "d11": 56.0, "d22": 80.0, "d33": 40.0}}
WATER = {
    "current east 0.5": ({"current": {"east": 0.5}}, None),
    "current north 0.5": ({"current": {"north": 0.5}}, None),
    "current west 0.5": ({"current": {"east": -0.5}}, None),
    "current south 0.5": ({"current": {"north": -0.5}}, None),
    "wind 8 from the west": ({"wind": {"speed": 8.0, "from_deg": 270.0}}, None),
    "wind 8 from the north": ({"wind": {"speed": 8.0, "from_deg": 0.0}}, None),
    "model +20 %": (None, MODEL_PLUS),
    "model -20 %": (None, MODEL_MINUS),
}


def fleet(environment=None, truth=None, compensation="on", warmup=30.0, **changes) -> dict:
    d = copy.deepcopy(FLEET)
    if environment:
        d["environment"] = environment
    if truth:
        d["truth"] = truth
    d["compensation"] = compensation
    d.setdefault("sim", {})["warmup_s"] = warmup
    d.update(changes)
    return d


def worst(result) -> tuple[float, float, float, list]:
    """(worst |distance error| m, worst |l-l second distance error| m, worst |psi error| rad, diverged boats)."""
    doc = metrics.compute(result)
    followers = {b: m for b, m in doc["boats"].items() if m["law"] in ("lpsi", "ll")}
    dist = max(abs(m["final_errors"][0]) for m in followers.values())
    second = max(abs(m["final_errors"][1]) for m in followers.values() if m["law"] == "ll")
    psi = max(abs(m["final_errors"][1]) for m in followers.values() if m["law"] == "lpsi")
    return dist, second, psi, [b for b, m in doc["boats"].items() if m.get("diverged")]


@pytest.mark.parametrize("name", list(WATER))
def test_compensation_holds_the_formation(name):
    env, truth = WATER[name]
    dist, second, psi, diverged = worst(simulate(scenario_from_dict(fleet(env, truth), name)))
    assert diverged == [], diverged
    assert dist < 0.01 and second < 0.01 and psi < 1e-3, (dist, second, psi)


@pytest.mark.parametrize("name", list(WATER))
def test_the_seed_s_plain_law_keeps_a_steady_error(name):
    env, truth = WATER[name]
    dist, second, psi, _ = worst(simulate(scenario_from_dict(fleet(env, truth, "off"), name)))
    assert max(dist, second) > 0.05, (dist, second, psi)


@pytest.mark.parametrize("scenario", ["seed-4.2-ll-line", "seed-4.3a-rect-to-triangle"])
def test_in_still_water_the_compensated_laws_are_the_seed_s(scenario):
    """With an exact model and nothing in the water the estimator's prediction (the plant's own RK4) equals
    the water's next state, the innovations are rounding, and the compensated boats fly the seed's laws: the
    trajectories agree to 1e-9 m (rounding of ~1e-15 per tick through a stable loop over 2000 ticks is
    ~1e-12). So the zero-order-hold proofs of tests/test_zero_dynamics.py and test_scenarios.py, which run
    with compensation on (the default), are proofs of the seed's laws; the continuous-evaluation proofs of
    test_closed_loop.py evaluate the laws on the exact state."""
    data = yaml.safe_load((SCENARIOS / f"{scenario}.yaml").read_text())
    runs = {}
    for comp in ("on", "off"):
        d = copy.deepcopy(data)
        d["compensation"] = comp
        runs[comp] = simulate(scenario_from_dict(d, scenario))
    assert np.nanmax(np.abs(runs["on"].states - runs["off"].states)) < 1e-9
    on_current = np.array([c for b in runs["on"].boats.values() for c in b.current if not math.isnan(c[0])])
    assert on_current.size and np.abs(on_current).max() < 1e-9      # the estimator saw no current


@pytest.mark.parametrize("east, north", [(0.5, 0.0), (0.0, 0.5), (-0.5, 0.0), (0.0, -0.5)])
def test_the_estimator_finds_the_current_within_30_s(east, north):
    """One l-psi boat behind a leader on a circle (R = 15 m, 1 m/s: its heading turns 90 degrees in 23.6 s).
    Along a straight line a current along the heading and a force along it cannot be told apart by any
    measurement (only X + d11 c enters the surge dynamics, usvctl.core.estimator); turning separates them, so a
    current along the first heading (east, west) is found only as the boat turns (measured: 12 and 20 s), one
    across it at once (2-4 s). The estimate is within 0.05 m/s of the truth from 30 s on."""
    d = {"name": "circle in a current", "duration": 60.0, "environment": {"current": {"east": east, "north": north}},
         "boats": [{"id": 1, "law": "virtual", "trajectory": {"kind": "circle", "center": [0, 0], "radius": 15.0,
                                                             "speed": 1.0, "phase_deg": -90}},
                   {"id": 2, "law": "lpsi", "neighbours": [1]}],
         "shapes": {"follow": {2: {"l": 5.0, "psi_deg": 180.0}}}, "schedule": [{"at": 0, "shape": "follow"}]}
    res = simulate(scenario_from_dict(d, "circle"))
    err = np.hypot(*(np.array(res.boats[2].current) - (east, north)).T)
    assert np.all(err[res.t >= 30.0] < 0.05), (err[res.t >= 30.0].max(), err[::100])


def test_check_tells_the_truth_about_the_water():
    """``check`` flies the file's environment: seed-6 in a 0.5 m/s current with the plain law is a predicted
    failure (it was 'sound' when check knew only still water), and with compensation it is sound."""
    ok, lines = check(scenario_from_dict(fleet({"current": {"east": -0.5}}, compensation="off", warmup=0.0), "x"))
    assert not ok and any("FAIL" in ln for ln in lines), lines
    ok, lines = check(scenario_from_dict(fleet({"current": {"east": -0.5}}, tolerance={"l": 0.01, "angle": 0.001}),
                                         "x"))
    assert ok, lines


@pytest.mark.parametrize("key, value, field", [
    ("environment", {"current": {"east": "fast"}}, "environment.current.east"),
    ("environment", {"currents": {}}, "environment.currents"),
    ("environment", {"loss": 1.5}, "environment.loss"),
    ("environment", {"wind": {"speed": -1}}, "environment.wind.speed"),
    ("environment", {"current": {"vary": {"amplitude": 0.1}}}, "environment.current.vary.period_s"),
    ("truth", {"vessel": {"m11": 0}}, "truth.vessel.m11"),
    ("truth", {"hull": {}}, "truth.hull"),
    ("compensation", "maybe", "compensation"),
    ("compensation", {"noise": {"position_m": 0}}, "compensation.noise.position_m"),
])
def test_bad_water_is_named(key, value, field):
    d = copy.deepcopy(FLEET)
    d[key] = value
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(d, "f.yaml")
    assert err.value.field == field or err.value.field.startswith(field), (err.value.field, str(err.value))
