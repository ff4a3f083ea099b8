"""``usvctl check`` on a fleet that ends its maneuver in a turn (issue 7, item 6).

A boat's heading is judged against the zero dynamics' equilibrium of the moment
(``zero_dynamics.steady_heading``), not against a constant heading difference to its neighbour: on a
path whose curvature keeps changing the difference keeps moving, and a healthy follower used to be
reported as a predicted failure.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from usvctl.config import scenario_from_dict
from usvctl.core.model import VesselParams
from usvctl.core.zero_dynamics import lpsi_circle_equilibrium, steady_heading
from usvctl.offline import metrics
from usvctl.offline.check import check
from usvctl.offline.sim import simulate


def test_the_steady_heading_is_the_corrected_eq19_on_a_circle():
    """Behind a leader on a circle (heading 0 at the instant), p moves at (s1 - l w sin psi, l w cos psi)
    in the leader's frame (Eq. 16); the general balance must give the same delta_e = -theta_e as the
    closed form of Eq. 19, which ``lpsi_circle_equilibrium`` checks against the printed formula itself."""
    rng = random.Random(7)
    checked = 0
    while checked < 200:
        p = VesselParams(m11=rng.uniform(50, 400), m22=rng.uniform(50, 600), m33=rng.uniform(10, 200),
                         d11=rng.uniform(10, 200), d22=rng.uniform(20, 400), d33=rng.uniform(10, 200))
        d, s1, w = rng.uniform(0.2, 3.0), rng.uniform(0.5, 10.0), rng.uniform(-0.6, 0.6)
        l, psi = rng.uniform(0.5, 8.0), rng.uniform(-math.pi, math.pi)
        try:
            delta_e, _, _ = lpsi_circle_equilibrium(p, d, s1, w, l, psi)
        except ValueError:
            continue
        theta_e = float(steady_heading(p, d, s1 - l * w * math.sin(psi), l * w * math.cos(psi), w))
        assert math.remainder(-theta_e - delta_e, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        checked += 1


def test_on_a_straight_line_the_steady_heading_is_the_course_and_at_rest_there_is_none():
    p = VesselParams()
    assert float(steady_heading(p, 1.0, 0.0, 2.0, 0.0)) == pytest.approx(math.pi / 2, abs=1e-12)   # Eq. 24 / 39
    assert float(steady_heading(p, 1.0, -1.0, 0.0, 0.0)) == pytest.approx(-math.pi, abs=1e-12) or \
        float(steady_heading(p, 1.0, -1.0, 0.0, 0.0)) == pytest.approx(math.pi, abs=1e-12)
    assert math.isnan(steady_heading(p, 1.0, 0.0, 0.0, 0.0))
    assert math.isnan(steady_heading(p, 1.0, 0.1, 0.0, 0.5))     # p too slow for the turn at d = 1 m
    both = steady_heading(p, 1.0, np.array([1.0, 0.0]), np.array([0.0, 1.0]), np.zeros(2))
    assert both == pytest.approx([0.0, math.pi / 2])


def _half_sine(duration: float, initial: dict) -> object:
    """An l-psi follower 4 m abeam of a virtual leader on a half sine (amplitude 60 m, length 90 m, 2 m/s):
    the path's curvature changes all along, so the heading difference changes with it."""
    return scenario_from_dict({
        "name": "turn-at-the-end", "duration": duration,
        "defaults": {"d": 1.0, "lambda": [0.5, 0.5],
                     "actuators": {"frame": "skid", "separation": 2.0,
                                   "thruster": {"max_forward": 4000, "max_reverse": 4000}}},
        "boats": [{"id": 1, "law": "virtual", "trajectory": {"kind": "half_sine", "start": [0, 0], "axis_deg": 0,
                                                             "amplitude": 60, "length": 90, "speed": 2.0}},
                  {"id": 2, "law": "lpsi", "neighbours": [1], "initial": initial}],
        "shapes": {"abeam": {2: {"l": 4.0, "psi_deg": 90}}},
        "schedule": [{"at": 0, "shape": "abeam"}]}, "turn-at-the-end")


def _tail(a: np.ndarray) -> np.ndarray:
    return a[int(0.9 * len(a)):]


def test_a_healthy_follower_still_turning_at_the_end_is_sound():
    sc = _half_sine(31.5, {"x": -3, "y": -1, "heading_deg": 0, "u": 2.0})
    result = simulate(sc)
    moving = np.ptp(_tail(metrics._delta(result, 2)))
    assert moving > metrics.SETTLE_RANGE          # the old judge (a constant heading difference) failed it
    off = np.ptp(_tail(metrics._off_equilibrium(result, 2)))
    assert off < metrics.SETTLE_RANGE / 3         # the heading follows its equilibrium of the moment
    sound, lines = check(sc)
    assert sound, lines


def test_a_follower_still_settling_is_not_sound():
    """The same path, a start 150 degrees off and a run of 5 s, too short to settle: the heading is still
    moving about its equilibrium (by 0.13 rad over the last 0.5 s), so the judge still fails it."""
    sc = _half_sine(5.0, {"x": -4, "y": 3, "heading_deg": 150, "u": 1.0})
    sound, lines = check(sc)
    assert not sound and any("not_settled" in ln for ln in lines), lines
