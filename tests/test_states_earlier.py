"""usvctl.config.scenario.states_earlier (a run started ``lead`` seconds early: ``sim.warmup_s``, fleet up's
warm-up): every boat's place, heading and velocity over the ground turn with the leader's path, the speed
over the ground scales with the leader's (seed-6's parabola: 1.72 m/s at t = -30 s, 1.28 at t = 0), also in
a current, where the velocity through the water has to be solved again for the turned heading."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import scenario_from_dict
from usvctl.config.scenario import states_earlier

ROOT = Path(__file__).resolve().parents[1]
FLEET = yaml.safe_load((ROOT / "config" / "fleets" / "seed-6.yaml").read_text())
LEAD = 30.0


def ground(state, current) -> np.ndarray:
    x, y, th, u, v, r = state
    return np.array([u * math.cos(th) - v * math.sin(th), u * math.sin(th) + v * math.cos(th)]) + current


def rotation(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@pytest.mark.parametrize("current", [(0.0, 0.0), (0.0, 0.5), (-0.4, 0.3)])
def test_the_velocity_over_the_ground_turns_with_the_leader(current):
    doc = copy.deepcopy(FLEET)
    doc["environment"] = {"current": {"east": current[0], "north": current[1]}}
    sc = scenario_from_dict(doc, "seed-6.yaml")
    root = next(b for b in sc.boats if b.trajectory is not None)
    q0, qw = root.trajectory.at(0.0), root.trajectory.at(-LEAD)
    turn = qw.heading()[0] - q0.heading()[0]
    scale = math.hypot(qw.vx, qw.vy) / math.hypot(q0.vx, q0.vy)
    assert abs(turn) > 0.1 and scale > 1.2   # the parabola turns and slows over the lead: the test can tell
    c = np.array(current)
    for bid, moved in states_earlier(sc, LEAD).items():
        start = next(b for b in sc.boats if b.id == bid).initial
        np.testing.assert_allclose(ground(moved, c), scale * rotation(turn) @ ground(start, c), atol=1e-12)
        assert moved[2] == pytest.approx(start[2] + turn, abs=1e-12)
        lead_offset = np.array(moved[:2]) - (qw.x, qw.y)       # the place relative to the leader, turned
        np.testing.assert_allclose(lead_offset, rotation(turn) @ (np.array(start[:2]) - (q0.x, q0.y)), atol=1e-9)
