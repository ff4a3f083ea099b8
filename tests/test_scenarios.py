"""The seed's Section 4 experiments, run as shipped and under the variations the product promises.

Convergence criteria come from the issue: every follower ends with |l - l^d| < 1 cm and |psi - psi^d| <
1 mrad; with lambda = 0.4 the error envelope (e0 + (e0' + lambda e0) t) exp(-lambda t) of Eq. 8 falls
below 1e-3 of a metre-sized start well before the end of each scenario, so these bounds leave margin
for the zero-order hold of the 20 Hz controller. No boat may diverge (usvctl.offline.metrics.judge).
"""

from __future__ import annotations

import math
import random
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.offline import metrics
from usvctl.config import load_scenario, scenario_from_dict
from usvctl.offline.sim import simulate

SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"
SEED = ["seed-4.1-lpsi-circle", "seed-4.2-ll-line", "seed-4.3a-rect-to-triangle", "seed-4.3b-triangle-to-rect"]


def _assert_converged_and_sound(result) -> None:
    for b in result.scenario.boats:
        assert metrics.judge(result, b.id) == [], f"boat {b.id}: {metrics.judge(result, b.id)}"
        if b.law not in ("lpsi", "ll"):
            continue
        e = np.asarray(result.boats[b.id].errors)[-1]
        assert abs(e[0]) < 0.01, f"boat {b.id}: final |l - l^d| = {abs(e[0]):.3g} m"
        second = 0.001 if b.law == "lpsi" else 0.01  # psi in rad for l-psi, the second distance for l-l
        assert abs(e[1]) < second, f"boat {b.id}: final second error {abs(e[1]):.3g}"


@pytest.mark.parametrize("name", SEED)
def test_seed_scenario_converges(name):
    result = simulate(load_scenario(SCENARIOS / f"{name}.yaml"))
    _assert_converged_and_sound(result)
    # followers really started off formation: the first errors are far from the final ones
    for b in result.scenario.boats:
        if b.law in ("lpsi", "ll"):
            e0 = np.asarray(result.boats[b.id].errors)[0]
            assert np.max(np.abs(e0)) > 0.1, f"boat {b.id} started in formation: {e0}"


# The seed's boats have no thrust limit. At 3 m/s the Sec. 4.3 maneuvers ask more than the fleet files'
# 400 N thrusters give (usvctl check says so); these variants test the laws and the transitions, so they
# fly the seed's idealisation: thrusters far beyond what is asked.
SEED_ACTUATORS = {"frame": "skid", "separation": 2.0, "thruster": {"max_forward": 4000, "max_reverse": 4000}}


def _variant(stem: str, speed: float, seed: int, magnitude: float = 1.0, heading_deg: float = 10.0) -> dict:
    data = yaml.safe_load((SCENARIOS / f"{stem}.yaml").read_text())
    data["defaults"]["actuators"] = SEED_ACTUATORS
    data["boats"][0]["trajectory"]["speed"] = speed
    rng = random.Random(seed)
    for b in data["boats"][1:]:
        ang = rng.uniform(0.0, 2.0 * math.pi)
        b["initial"] = {"slot_offset": [magnitude * math.cos(ang), magnitude * math.sin(ang)],
                        "heading_offset_deg": rng.choice([-heading_deg, heading_deg])}
    return data


@pytest.mark.parametrize("stem", ["seed-4.3a-rect-to-triangle", "seed-4.3b-triangle-to-rect"])
@pytest.mark.parametrize("speed", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_sec_4_3_maneuvers_robust(stem, speed, seed):
    """Leader at 1 m/s or more, every follower 1 m and 10 degrees off its place: the slot transition holds."""
    result = simulate(scenario_from_dict(_variant(stem, speed, seed)))
    _assert_converged_and_sound(result)


def test_transition_keeps_desired_values_consistent():
    """During a slot transition the desired values are those of one moving geometry: d/dt of the desired
    value matches its reported rate (finite differences, O(h^2) accurate)."""
    sc = load_scenario(SCENARIOS / "seed-4.3a-rect-to-triangle.yaml")
    change = sc.formation.schedule[1]
    h = 1e-4
    for boat in sc.formation.followers:
        for t in np.linspace(change.at + 1.0, change.at + change.over - 1.0, 7):
            mid = sc.formation.desired(boat, t)
            lo, hi = sc.formation.desired(boat, t - h), sc.formation.desired(boat, t + h)
            for k in range(2):
                rate = (hi[k].value - lo[k].value) / (2 * h)
                accel = (hi[k].rate - lo[k].rate) / (2 * h)
                assert rate == pytest.approx(mid[k].rate, abs=1e-6)
                assert accel == pytest.approx(mid[k].accel, abs=1e-6)
