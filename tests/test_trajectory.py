"""Leader paths: the analytic derivatives are the derivatives (central differences, error O(h^2))."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvctl.core.trajectory import Circle, HalfSine, Line, Parabola, Polyline, from_config

PATHS = {
    "line": Line((1.0, -2.0), 30.0, 1.4),
    "circle": Circle((0.0, 0.0), 15.0, 9.42, -90.0),
    "circle_cw": Circle((3.0, 1.0), 8.0, -2.0, 10.0),
    "parabola": Parabola((40.0, -16.0), 20.0, 0.01, 1.5, 40.0),
    "half_sine": HalfSine((0.0, 0.0), -15.0, 20.0, 100.0, 1.0),
    "polyline": Polyline([(0, 0), (20, 5), (40, -5), (60, 10)], 1.2),
}
H = 1e-4


def _fd(path, t):
    lo, hi, mid = path.at(t - H), path.at(t + H), path.at(t)
    return mid, [((hi[i] - lo[i]) / (2 * H)) for i in range(8)]


@pytest.mark.parametrize("name", sorted(PATHS))
@given(t=st.floats(0.5, 99.5))
@settings(max_examples=60, deadline=None)
def test_derivatives_match_finite_differences(name, t):
    path = PATHS[name]
    if name == "half_sine" and min(abs(1.0 * t - 0.0), abs(1.0 * t - 100.0)) < 2 * H:
        return  # the third derivative jumps at the ends of the arch (the join is C2, not C3)
    if name == "polyline":
        knots = path.knots / path.speed
        if min(abs(t - k) for k in knots) < 2 * H:
            return  # the third derivative of a cubic spline jumps at its knots
    mid, d = _fd(path, t)
    # (x, y)' = (vx, vy), (vx, vy)' = (ax, ay), (ax, ay)' = (jx, jy); scale-aware tolerance for O(h^2) errors
    for k, (deriv, value) in enumerate([(d[0], mid.vx), (d[1], mid.vy), (d[2], mid.ax), (d[3], mid.ay),
                                        (d[4], mid.jx), (d[5], mid.jy)]):
        assert deriv == pytest.approx(value, abs=1e-5 * (1 + abs(value))), (name, k)


@pytest.mark.parametrize("name", sorted(PATHS))
def test_heading_rates_match_finite_differences(name):
    path = PATHS[name]
    for t in (3.3, 17.1, 55.5):
        th_lo, om_lo, _ = path.at(t - H).heading()
        th_hi, om_hi, _ = path.at(t + H).heading()
        th, om, al = path.at(t).heading()
        assert math.remainder(th_hi - th_lo, 2 * math.pi) / (2 * H) == pytest.approx(om, abs=1e-6)
        assert (om_hi - om_lo) / (2 * H) == pytest.approx(al, abs=1e-6)


def test_shapes_of_the_paths():
    c = PATHS["circle"]
    for t in (0.0, 1.0, 7.0):
        q = c.at(t)
        assert math.hypot(q.x, q.y) == pytest.approx(15.0)
        assert math.hypot(q.vx, q.vy) == pytest.approx(9.42)
        assert q.heading()[1] == pytest.approx(9.42 / 15.0)  # counter-clockwise for speed > 0
    assert PATHS["circle_cw"].at(0.0).heading()[1] < 0
    q = PATHS["line"].at(10.0)
    assert (q.x, q.y) == pytest.approx((1.0 + 14.0 * math.cos(math.radians(30)), -2.0 + 14.0 * math.sin(math.radians(30))))
    poly = PATHS["polyline"]
    for k, (wx, wy) in enumerate([(0, 0), (20, 5), (40, -5), (60, 10)]):
        q = poly.at(poly.knots[k] / poly.speed)
        assert (q.x, q.y) == pytest.approx((wx, wy), abs=1e-9)
    hs = PATHS["half_sine"]
    assert (hs.at(0.0).x, hs.at(0.0).y) == pytest.approx((0.0, 0.0))


def test_from_config_builds_every_kind():
    specs = [
        {"kind": "line", "start": [0, 0], "heading_deg": 90, "speed": 2},
        {"kind": "circle", "center": [0, 0], "radius": 5, "speed": 1},
        {"kind": "parabola", "vertex": [0, 0], "curvature": 0.1, "speed": 1},
        {"kind": "half_sine", "start": [0, 0], "amplitude": 3, "length": 30, "speed": 1},
        {"kind": "polyline", "waypoints": [[0, 0], [10, 0], [10, 10]], "speed": 1},
    ]
    for spec in specs:
        q = from_config(spec).at(1.0)
        assert all(math.isfinite(v) for v in q)
    assert from_config(specs[0]).at(1.0).y == pytest.approx(2.0)
