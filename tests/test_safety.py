"""The safety layer's mathematics (usvctl.core.safety), without a simulation.

- The barrier's constraint (C) is the time derivative of (B): along any motion of p and of the obstacle,
  dh/dt + gamma h = n . z - beta (checked against central differences, error O(dt^2)).
- The filter is minimally invasive: a law output that satisfies every (C) passes unchanged, bit for bit;
  otherwise the result satisfies every (C) and the actuators' set and is the nearest such point in the
  acceleration of p (checked against a dense grid over the actuators' set).
- A quiet member drifts as the docstring says: constant acceleration while fresh, then its last velocity
  held for the autopilot's override time, then Eq. 1's surge drag with the current (against an RK4-free
  closed form integrated numerically here), its uncertainty growing to the cap.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from usvctl.core.laws import Drift, Own, point_kinematics
from usvctl.core.mixer import DEFAULT_ACTUATORS, PropellerRudder, ThrustCurve, mixer_from_config
from usvctl.core.model import VesselParams
from usvctl.core.safety import (AUTOPILOT_HOLD_S, Obstacle, SafetyConfig, SafetyFilter, barrier, quiet_obstacle)

P = VesselParams()
D = 1.0
CFG = SafetyConfig()
TWIN = mixer_from_config(DEFAULT_ACTUATORS)


def _h(p, v, ob, t, radius, cfg=CFG):
    """h of (B) for p moving with constant acceleration from (p, v) and the obstacle with its own, at t."""
    (px, py), (vx, vy), (ax, ay) = p, v, (0.3, -0.2)
    q = Obstacle(ob.x + ob.vx * t + 0.5 * ob.ax * t * t, ob.y + ob.vy * t + 0.5 * ob.ay * t * t,
                 ob.vx + ob.ax * t, ob.vy + ob.ay * t, ob.ax, ob.ay)
    return barrier(px + vx * t + 0.5 * ax * t * t, py + vy * t + 0.5 * ay * t * t, vx + ax * t, vy + ay * t,
                   q, radius, cfg)


@pytest.mark.parametrize("seed", range(20))
def test_the_constraint_is_the_derivative_of_the_barrier(seed):
    rng = random.Random(seed)
    radius = 3.0
    h0 = -1.0
    while h0 <= 0.1:   # (C) is only claimed where h > 0: draw until the state is inside with room
        ob = Obstacle(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-1, 1), rng.uniform(-1, 1),
                      rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
        ang = rng.uniform(0, 2 * math.pi)
        rho = rng.uniform(radius + 0.5, radius + 8)
        p = (ob.x + rho * math.cos(ang), ob.y + rho * math.sin(ang))
        v = (rng.uniform(-2, 2), rng.uniform(-2, 2))
        nx, ny, beta, r0, rdot, h0 = _h(p, v, ob, 0.0, radius)
    z = (0.3, -0.2)       # p's acceleration in _h
    dt = 1e-5
    dh = (_h(p, v, ob, dt, radius)[5] - _h(p, v, ob, -dt, radius)[5]) / (2 * dt)
    # central difference error ~ h''' dt^2 / 6; h''' is O(1 / room^3) here, room >= 0.7 m: 1e-7 is ample
    assert dh + CFG.gamma * h0 == pytest.approx(nx * z[0] + ny * z[1] - beta, abs=1e-6)
    assert r0 == pytest.approx(rho, abs=1e-12) and math.hypot(nx, ny) == pytest.approx(1.0, abs=1e-12)


def test_the_barrier_is_the_braking_distance():
    """h = 0 exactly when braking at a_b from the closing speed stops p at the radius: v^2 = 2 a_b gap."""
    a_b, gap, radius = CFG.brake_accel, 2.0, 3.0
    v = math.sqrt(2 * a_b * gap)
    ob = Obstacle(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    *_, rho, rdot, h = barrier(radius + gap, 0.0, -v, 0.0, ob, radius, CFG)
    assert rdot == pytest.approx(-v) and h == pytest.approx(0.0, abs=1e-12)
    *_, h_faster = barrier(radius + gap, 0.0, -1.01 * v, 0.0, ob, radius, CFG)
    assert h_faster < 0


def _own(rng):
    return Own(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi), rng.uniform(0.2, 2.0),
               rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3))


def _z(own, F, T, drift=Drift()):
    """p's world acceleration for (F, T) (laws Eq. A)."""
    k = point_kinematics(own, P, D, drift)
    c, s = k.c, k.s
    return (k.bx + c * F / P.m11 - s * D / P.m33 * T, k.by + s * F / P.m11 + c * D / P.m33 * T)


def _inside_twin(F, T, tol=1e-6):
    lo, hi = -TWIN.thruster.max_reverse, TWIN.thruster.max_forward
    Dd = 2 * T / TWIN.separation
    return F - abs(Dd) >= 2 * lo - tol and F + abs(Dd) <= 2 * hi + tol   # the mixer's parallelogram


@pytest.mark.parametrize("seed", range(40))
def test_the_filter_passes_a_safe_output_unchanged_and_projects_an_unsafe_one(seed):
    rng = random.Random(1000 + seed)
    own = _own(rng)
    flt = SafetyFilter(CFG, P, D, TWIN)
    k = point_kinematics(own, P, D)
    obstacles = {}
    for j in range(rng.randint(1, 3)):
        ang = rng.uniform(0, 2 * math.pi)
        rho = rng.uniform(flt.radius + 0.3, flt.radius + 4)
        obstacles[j + 2] = Obstacle(k.px - rho * math.cos(ang), k.py - rho * math.sin(ang),
                                    rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0, 0.0)
    F, T = rng.uniform(-300, 700), rng.uniform(-250, 250)
    out = flt.filter(own, F, T, obstacles)
    rows = [barrier(k.px, k.py, k.pvx, k.pvy, ob, flt.radius, CFG)[:3] for ob in obstacles.values()]
    z_law = _z(own, F, T)
    if all(nx * z_law[0] + ny * z_law[1] >= beta for nx, ny, beta in rows):
        assert (out.F, out.T, out.active) == (F, T, ())     # the very same floats
        return
    assert out.active
    z = _z(own, out.F, out.T)
    if out.infeasible:
        assert _inside_twin(out.F, out.T)
        return
    scale = [1.0 + abs(beta) for *_, beta in rows]
    assert all(nx * z[0] + ny * z[1] >= beta - 1e-7 * s for (nx, ny, beta), s in zip(rows, scale))
    assert _inside_twin(out.F, out.T)
    # optimality: no feasible (F, T) of a fine grid over the actuators' set is nearer in z (to the grid's
    # spacing: a cell of 1.5 N x 1 N m moves z by at most |M| x cell ~ 0.02 m/s^2)
    Fg, Tg = np.meshgrid(np.linspace(-400, 800, 801), np.linspace(-300, 300, 601))
    kk = point_kinematics(own, P, D)
    zx = kk.bx + kk.c * Fg / P.m11 - kk.s * D / P.m33 * Tg
    zy = kk.by + kk.s * Fg / P.m11 + kk.c * D / P.m33 * Tg
    ok = (Fg - np.abs(2 * Tg) >= -400) & (Fg + np.abs(2 * Tg) <= 800)
    for nx, ny, beta in rows:
        ok &= nx * zx + ny * zy >= beta
    if ok.any():
        best = np.min(np.hypot(zx - z_law[0], zy - z_law[1])[ok])
        assert math.dist(z, z_law) <= best + 1e-9
        assert math.dist(z, z_law) >= best - 0.03


def test_boxed_in_the_filter_keeps_the_actuators_and_reports_it():
    """Hulls dead ahead and dead astern, both closing: no acceleration satisfies both barriers."""
    own = Own(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    k = point_kinematics(own, P, D)
    flt = SafetyFilter(CFG, P, D, TWIN)
    ahead = Obstacle(k.px + flt.radius + 0.2, k.py, -1.5, 0.0, 0.0, 0.0)
    astern = Obstacle(k.px - flt.radius - 0.2, k.py, 2.5, 0.0, 0.0, 0.0)
    out = flt.filter(own, 200.0, 0.0, {2: ahead, 3: astern})
    assert out.infeasible and {c.boat for c in out.active} == {2, 3}
    assert _inside_twin(out.F, out.T)
    assert "boxed in" in out.reason(CFG.min_separation)


def test_a_rudder_boat_stays_inside_what_its_rudder_can_make():
    rudder = PropellerRudder(ThrustCurve(400.0, 200.0), rudder_gain=60.0, wash_gain=0.0)
    own = Own(0.0, 0.0, 0.0, 1.2, 0.0, 0.0)
    k = point_kinematics(own, P, D)
    flt = SafetyFilter(CFG, P, D, rudder)
    ob = Obstacle(k.px + flt.radius + 2.0, k.py + 0.5, 0.0, 0.0, 0.0, 0.0)
    out = flt.filter(own, 300.0, 0.0, {2: ob})
    assert out.active and not out.infeasible
    mix = rudder.to_commands(out.F, out.T, own.u)
    # what the rudder makes of it is what the filter asked (to rounding on the edge of its set)
    assert (mix.F, mix.T) == pytest.approx((out.F, out.T), rel=1e-9, abs=1e-9)


def test_a_quiet_member_holds_then_drifts_on_its_surge_drag():
    last = Obstacle(10.0, 5.0, 1.0, 0.2, 0.1, 0.0)
    cur = (0.1, -0.05)
    fresh = quiet_obstacle(last, 0.3, 0.5, P, cur, CFG)
    assert fresh == pytest.approx(Obstacle(10.0 + 0.3 + 0.5 * 0.1 * 0.09, 5.0 + 0.06, 1.0 + 0.03, 0.2, 0.1, 0.0, 0.0))
    age = AUTOPILOT_HOLD_S + 4.0
    lost = quiet_obstacle(last, age, 0.5, P, cur, CFG)
    # numerically: x' = c + w, w' = -(d11 / m11) w after the hold (Euler, 1e-5 s steps: error ~ 1e-5 m)
    x, y = 10.0 + 1.0 * AUTOPILOT_HOLD_S, 5.0 + 0.2 * AUTOPILOT_HOLD_S
    wx, wy = 1.0 - cur[0], 0.2 - cur[1]
    h = 1e-5
    for _ in range(int(round(4.0 / h))):
        x, y = x + h * (cur[0] + wx), y + h * (cur[1] + wy)
        wx, wy = wx - h * P.d11 / P.m11 * wx, wy - h * P.d11 / P.m11 * wy
    assert (lost.x, lost.y) == pytest.approx((x, y), abs=1e-4)
    assert (lost.vx, lost.vy) == pytest.approx((cur[0] + wx, cur[1] + wy), abs=1e-4)
    assert lost.sigma == pytest.approx(CFG.lost_growth_mps * (age - 0.5))
    assert quiet_obstacle(last, 1e4, 0.5, P, cur, CFG).sigma == CFG.max_uncertainty_m


def test_a_boat_that_gives_way_is_no_obstacle_while_fresh_but_is_once_quiet():
    flt = SafetyFilter(CFG, P, D, TWIN, stands_on=frozenset({4}))
    s = Obstacle(3.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert set(flt.obstacles({4: (s, 0.1), 2: (s, 0.1)}, (0.0, 0.0))) == {2}
    assert set(flt.obstacles({4: (s, 0.6), 2: (s, 0.1)}, (0.0, 0.0))) == {2, 4}
    nan = Obstacle(math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert flt.obstacles({2: (nan, 0.0), 3: (None, 0.0)}, (0.0, 0.0)) == {}


def test_config_defaults_follow_the_hull():
    assert SafetyConfig.from_config({"hull_radius": 1.0}).min_separation == pytest.approx(2.5)
    assert SafetyConfig.from_config({"hull_radius": 1.0, "min_separation": 4}).min_separation == 4.0
    assert SafetyConfig.from_config(None) == SafetyConfig()
    assert SafetyConfig().contact_distance == pytest.approx(1.5)


@pytest.mark.parametrize("seed", range(60))
def test_the_screen_changes_nothing(seed):
    """``apply`` (screen, then the filter) gives exactly ``filter(obstacles(...))``: on random fleets around the
    boat, near and far, fresh, stale and non-finite, giving way or not."""
    rng = random.Random(5000 + seed)
    own = _own(rng)
    flt = SafetyFilter(CFG, P, D, TWIN, stands_on=frozenset({7}))
    k = point_kinematics(own, P, D)
    others = {}
    for j in range(2, rng.randint(3, 9)):
        ang, rho = rng.uniform(0, 2 * math.pi), rng.uniform(0.5, 25.0)
        st = Obstacle(k.px + rho * math.cos(ang), k.py + rho * math.sin(ang), rng.uniform(-1.5, 1.5),
                      rng.uniform(-1.5, 1.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
        if rng.random() < 0.05:
            st = st._replace(x=math.nan)
        others[j] = (st, rng.choice([0.0, 0.05, 0.3, 0.49, 0.8, 5.0]))
    F, T = rng.uniform(-300, 700), rng.uniform(-250, 250)
    assert flt.apply(own, F, T, others, (0.1, 0.0)) == flt.filter(own, F, T, flt.obstacles(others, (0.1, 0.0)))


def test_the_screen_lets_the_usual_tick_through_without_obstacles():
    """Hulls 10 m and more away moving with the boat: nothing to compute, the law's output as it is."""
    own = Own(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    flt = SafetyFilter(CFG, P, D, TWIN)
    others = {j: (Obstacle(-10.0 * j, 5.0, 1.0, 0.0, 0.0, 0.0), 0.05) for j in range(2, 8)}
    calls = []
    flt.obstacles = lambda *a: calls.append(a) or {}
    assert flt.apply(own, 150.0, 10.0, others, (0.0, 0.0)) == (150.0, 10.0, (), False)
    assert calls == []


# ---- survivors of the mutation run (benchmarks/mutation_score.py) ----------------------------------------------

def test_the_status_line_names_each_hull_its_distance_and_how_fast_it_closes():
    """SafetyResult.reason: "" with nothing active; otherwise the head (keeping the separation, or boxed in) and
    one entry per hull joined by ", ", the closing speed being -rho' floored at 0 (an opening hull closes at
    0.00 m/s). Mutants: "XXXX" for "", parts None, another separator, +closing, a floor of 1, "boxed in" always."""
    from usvctl.core.safety import Constraint, SafetyResult
    assert SafetyResult(1.0, 2.0).reason(2.0) == ""
    closing, opening = Constraint(3, 2.34, -0.5, 0.1), Constraint(4, 7.06, 0.25, 2.0)
    assert (SafetyResult(1.0, 2.0, (closing, opening)).reason(2.0)
            == "keeping 2 m: boat 3 at 2.3 m closing 0.50 m/s, boat 4 at 7.1 m closing 0.00 m/s")
    assert (SafetyResult(1.0, 2.0, (closing,), True).reason(2.0)
            == "boxed in, braking as hard as allowed: boat 3 at 2.3 m closing 0.50 m/s")


# A box [-1, 0.5] x [1, 3] (rows g . z <= e) and a barrier -4 x + y <= e_b that no point of it satisfies: the least
# common slack is t* = min over the box of (-4 x + y) - e_b, a linear function whose minimum is at the vertex
# (0.5, 1) only, so the least-slack point is that vertex whatever z0. The bisection brackets t* in [0, hi0], hi0 the
# barrier's violation at the first corner (0.5, 3) plus 1e-9, and ends within hi0 2^-40 (< 6e-12 here) above t*;
# there the feasible set is a triangle at the vertex with legs (t - t*) and (t - t*) / 4, so the point found is
# within 6e-12 of it, plus what the feasibility test admits beyond each row (_TOL (1 + |e|) <= 4e-9, 1.5e-9 past
# x = 0.5 in fact), a few times over through the barrier's slope 4: 1e-8 bounds both. The first corner differs from the answer, so a bracket that misses t* (whose
# bisection then ends on corners[0]) shows.
_BOX = [(1.0, 0.0, 0.5), (-1.0, 0.0, 1.0), (0.0, 1.0, 3.0), (0.0, -1.0, -1.0)]


@pytest.mark.parametrize("e_b", [-5.0, -1.5])     # t* = 4 and t* = 0.5 (below 1: a bracket from 1 up misses it)
def test_least_slack_relaxes_every_barrier_by_the_least_common_slack(e_b):
    """safety._least_slack, mutants of its bracket (hi from another point or with +e, lo = 1), its bisection
    (mid, the feasibility test's sign) and its end (None, corners[0]), and of the missing-corners test."""
    from usvctl.core.safety import _least_slack, _vertices
    assert _vertices(_BOX)[0] == (0.5, 3.0)                         # the corner the bracket starts from
    for z0 in [(0.0, 2.5), (-3.0, 0.0), (2.0, 5.0)]:
        z = _least_slack(z0, _BOX, [(-4.0, 1.0, e_b)])
        assert z == pytest.approx((0.5, 1.0), abs=1e-8), z0


def test_on_a_barrier_is_within_its_tolerance():
    """safety._on (which active barriers are reported): g . z >= e - 1e-7 (1 + |e|), exactly at that bound
    included. Row 2 x - y <= 3 (tolerance 4e-7): on the line, 3e-7 inside and exactly at the bound of the row
    x <= 0 (-1e-7, an exact float sum) are on it; 5e-7 and 1e-3 inside are not."""
    from usvctl.core.safety import _on
    row = (2.0, -1.0, 3.0)

    def at(gap):       # the point of the line 2 x - y = 3 - gap at x = 0.7: y = 1.4 - 3 + gap
        return (0.7, 1.4 - 3.0 + gap)
    assert _on(row, at(0.0)) and _on(row, at(3e-7))
    assert not _on(row, at(5e-7)) and not _on(row, at(1e-3))
    assert _on((1.0, 0.0, 0.0), (-1e-7, 5.0)) and not _on((1.0, 0.0, 0.0), (-2e-7, 5.0))
    assert _on((0.5, 0.25, -2.0), (-4.0, 0.0)) and not _on((0.5, 0.25, -2.0), (-4.0, -0.1))


def test_apply_without_hulls_or_with_a_non_finite_law_output_passes_it():
    """SafetyFilter.apply's first return (its fields): nobody around, or a law output that is not finite (the
    law's neutral, which the controller handles): the output as it came, nothing active."""
    flt = SafetyFilter(CFG, P, D, TWIN)
    own = Own(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    assert flt.apply(own, 150.0, -20.0, {}, (0.0, 0.0)) == (150.0, -20.0, (), False)
    near = {2: (Obstacle(2.5, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0)}
    out = flt.apply(own, math.nan, -20.0, near, (0.0, 0.0))
    assert math.isnan(out.F) and (out.T, out.active, out.infeasible) == (-20.0, (), False)


# States where the screen's bound on |z_law| matters: with the drift's force and these (F, T), z_law = b + M u has
# |z_law| = Z in (1.5, 5) while dropping the drift, doubling 1 / m11, flipping one term of z or dividing by g2 gives
# at most 0.9 Z - a_b (found by a search over random states, kept as inputs only). A hull moving with p (W = 0), not accelerating,
# straight along z_law at rho = R + 0.9 Z^2 / (2 a_b gamma^2): there (C) binds (room = 0.95 Z / gamma < Z / gamma,
# n . z_law = -Z < beta = -gamma room), and the screen must send the tick to the filter.
_SCREEN_CASES = [
    (Own(0.0, 0.0, 2.0, 0.772, 0.141, -0.0079), 492.5, -57.4, Drift(0.0, 0.0, 197.7, -159.5, 76.5)),
    (Own(0.0, 0.0, 0.5, 1.056, -0.103, -0.0421), -147.8, -208.8, Drift(0.0, 0.0, 587.4, 292.6, 75.8)),
    (Own(0.0, 0.0, 0.5, 0.983, 0.121, -0.1748), -258.5, 156.6, Drift(0.0, 0.0, -33.3, -144.5, -58.0)),
    (Own(0.0, 0.0, -0.8, 0.334, 0.134, -0.0269), 514.7, -298.7, Drift(0.0, 0.0, -65.5, 265.8, -54.2)),
    # (solved for, not searched: T small enough that s T / g2 cancels z_law's x, no drift) for ``k.s / g2 * T``
    (Own(0.0, 0.0, 0.5, 1.0, 0.05, 0.02), 747.3, 0.0782, Drift()),
]


def _hull_at_the_screen_edge(own, F, T, drift, flt) -> Obstacle:
    """A still hull (relative to p) dead along z_law, at 0.9 of the screen's reach beyond the barrier's radius."""
    z = _z(own, F, T, drift)
    Z = math.hypot(*z)
    k = point_kinematics(own, P, D, drift)
    rho = flt.radius + 0.9 * Z * Z / (2.0 * CFG.brake_accel * CFG.gamma ** 2)
    return Obstacle(k.px + rho * z[0] / Z, k.py + rho * z[1] / Z, k.pvx, k.pvy, 0.0, 0.0)


@pytest.mark.parametrize("case", range(len(_SCREEN_CASES)))
def test_the_screen_sends_a_binding_tick_to_the_filter(case):
    """SafetyFilter.apply, the screen's z_law (the drift in point_kinematics, g1 = 1 / m11, the signs of its
    terms): ``apply`` is exactly ``filter`` on a tick whose barrier binds at the edge of the screen's reach."""
    own, F, T, drift = _SCREEN_CASES[case]
    flt = SafetyFilter(CFG, P, D, TWIN)
    ob = _hull_at_the_screen_edge(own, F, T, drift, flt)
    others = {2: (ob, 0.0)}
    want = flt.filter(own, F, T, flt.obstacles(others, (0.0, 0.0)), drift)
    assert (want.F, want.T) != (F, T)      # the filter changes the output: passing the law's would be wrong
    assert flt.apply(own, F, T, others, (0.0, 0.0), drift) == want


@pytest.mark.parametrize("seed", range(40))
def test_the_screen_changes_nothing_at_the_edge_where_a_barrier_starts_to_bind(seed):
    """SafetyFilter.apply's screen (its extrapolation of a fresh state over its age, the closing speed, the other
    hull's acceleration, the slack, its age limits, a member without a state or one that gives way): ``apply`` is
    exactly ``filter`` on both sides of the distance at which the filter starts to change the output (found by
    bisection), where a screen that is not conservative would pass a tick the barrier binds. Random states with
    the drift, gamma 0.5 or 2, an age up to the table's 0.5 s, the other hull closing and accelerating; every
    other case in the screen's worst case (the hull dead along z_law, closing head on)."""
    rng = random.Random(9000 + seed)
    cfg = SafetyConfig(gamma=rng.choice([0.5, 2.0]))
    own = _own(rng)
    drift = Drift(rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), rng.uniform(-300, 300), rng.uniform(-200, 200),
                  rng.uniform(-50, 50))
    flt = SafetyFilter(cfg, P, D, TWIN, stands_on=frozenset({4}))
    F, T = rng.uniform(-300, 700), rng.uniform(-250, 250)
    k = point_kinematics(own, P, D, drift)
    age = rng.choice([0.0, 0.1, 0.3, 0.5])
    if seed % 2:   # random geometry
        ang = rng.uniform(0, 2 * math.pi)
        w = (rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5))       # p' less the other hull's velocity
        a = (rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8))
    else:          # the screen's worst case: the hull straight along z_law, closing head on, pushing along n
        z = _z(own, F, T, drift)
        ang = math.atan2(-z[1], -z[0])
        n = (math.cos(ang), math.sin(ang))
        closing, push = rng.uniform(0.0, 1.5), rng.uniform(-0.8, 0.8)
        w = (-closing * n[0], -closing * n[1])
        a = (push * n[0], push * n[1])

    def others_at(rho):
        """The other hull at rho from p, now; its newest state ``age`` earlier (constant acceleration back)."""
        cx, cy = k.px - rho * math.cos(ang), k.py - rho * math.sin(ang)
        vx, vy = k.pvx - w[0] - a[0] * age, k.pvy - w[1] - a[1] * age
        last = Obstacle(cx - vx * age - 0.5 * a[0] * age * age, cy - vy * age - 0.5 * a[1] * age * age, vx, vy, *a)
        far = Obstacle(k.px + 3.0, k.py, k.pvx, k.pvy, 0.0, 0.0)      # gives way to this boat: left out
        return {3: (None, 0.1), 4: (far, 0.1), 2: (last, age)}

    def exact(rho):
        others = others_at(rho)
        return flt.filter(own, F, T, flt.obstacles(others, (0.0, 0.0)), drift), others

    if (exact(flt.radius)[0].F, exact(flt.radius)[0].T) == (F, T):
        pytest.skip("the barrier does not bind even at contact: no edge")
    lo, hi = flt.radius, flt.radius + 400.0
    assert (exact(hi)[0].F, exact(hi)[0].T) == (F, T)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        out = exact(mid)[0]
        lo, hi = (mid, hi) if (out.F, out.T) != (F, T) else (lo, mid)
    for rho in (lo, hi, lo - 1e-3, hi + 1e-3):
        want, others = exact(rho)
        assert flt.apply(own, F, T, others, (0.0, 0.0), drift) == want, rho


def test_a_quiet_member_at_exactly_the_stale_age_is_still_extrapolated_as_fresh():
    """safety.quiet_obstacle, ``age <= stale_after_s`` -> ``<``, and the y term ``0.5 ay tau^2`` -> ``1.5``: at the
    table's stale age itself the state is still extrapolated at constant acceleration (the docstring's "up to"),
    in both axes (ay != 0 here)."""
    last = Obstacle(10.0, 5.0, 1.0, 0.2, 0.1, -0.3)
    tau = 0.5
    got = quiet_obstacle(last, tau, tau, P, (0.1, -0.05), CFG)
    want = (10.0 + tau + 0.05 * tau * tau, 5.0 + 0.2 * tau - 0.15 * tau * tau, 1.0 + 0.1 * tau, 0.2 - 0.3 * tau,
            0.1, -0.3, 0.0)
    assert tuple(got) == pytest.approx(want, abs=1e-12)


def test_a_drifting_quiet_member_accelerates_as_its_velocity_decays():
    """safety.quiet_obstacle after the hold: its acceleration is the derivative of its velocity (central difference
    in age, h = 1e-4: error ~ k^3 w h^2 / 6, far below 1e-8), in both axes (``-k * w`` -> ``-k / w`` mutated)."""
    last = Obstacle(10.0, 5.0, 1.0, 0.6, 0.1, 0.0)
    cur, h = (0.1, -0.05), 1e-4
    age = AUTOPILOT_HOLD_S + 2.5
    mid, lo, hi = (quiet_obstacle(last, a, 0.5, P, cur, CFG) for a in (age, age - h, age + h))
    assert mid.ax == pytest.approx((hi.vx - lo.vx) / (2 * h), abs=1e-8)
    assert mid.ay == pytest.approx((hi.vy - lo.vy) / (2 * h), abs=1e-8)
    assert abs(mid.ax) > 1e-3 and abs(mid.ay) > 1e-3


def test_on_the_boundary_a_barrier_asks_to_stop_closing_and_nothing_else():
    """safety.barrier with no room (p at R): beta = a_b while closing, else only the other hull's acceleration
    along n (``rdot < 0`` -> ``<=``: moving along the boundary, rdot = 0 exactly, asks no braking), and an opening
    p (h = rho' > 0) is not pushed (``min(h, 0)`` -> ``min(h, 1)``)."""
    R = 3.0
    ob = Obstacle(0.0, 0.0, 0.0, 0.0, 0.2, -0.1)
    nx, ny, beta, rho, rdot, h = barrier(R, 0.0, 0.0, 1.0, ob, R, CFG)          # tangential: rdot = 0 * 0 + 0 * 1
    assert (nx, ny, rdot) == (1.0, 0.0, 0.0) and beta == pytest.approx(0.2, abs=1e-15)
    *_, beta, rho, rdot, h = barrier(R, 0.0, 0.5, 0.0, ob, R, CFG)               # opening at 0.5 m/s
    assert rdot == 0.5 and h == 0.5 and beta == pytest.approx(0.2, abs=1e-15)
    *_, beta, rho, rdot, h = barrier(R, 0.0, -0.5, 0.0, ob, R, CFG)              # closing: brake, and h < 0
    assert beta == pytest.approx(CFG.brake_accel + CFG.gamma * 0.5 + 0.2, abs=1e-15)


def test_a_barrier_the_whole_actuator_set_satisfies_is_not_reported():
    """SafetyFilter.filter / _binds (``corners = None``: every row would bind): on the fourth screen case the law's
    output breaks the barrier but lies outside the actuators' set, and every point of that set satisfies the
    barrier: the output is the set's nearest point, and no barrier is reported as having changed it."""
    own, F, T, drift = _SCREEN_CASES[3]
    flt = SafetyFilter(CFG, P, D, TWIN)
    ob = _hull_at_the_screen_edge(own, F, T, drift, flt)
    out = flt.filter(own, F, T, {2: ob}, drift)
    assert (out.F, out.T) != (F, T) and out.active == () and not out.infeasible
    assert not _inside_twin(F, T) and _inside_twin(out.F, out.T)


def test_the_config_keeps_enabled_a_bool():
    """SafetyConfig.from_config, ``k == "enabled"`` -> ``"XXenabledXX"`` (enabled made a float): the switch stays a
    bool, every other key a float."""
    cfg = SafetyConfig.from_config({"enabled": False, "gamma": 3})
    assert cfg.enabled is False and cfg.gamma == 3.0 and type(cfg.gamma) is float


def test_a_reported_barrier_carries_the_hulls_distance_and_closing_speed():
    """SafetyFilter.filter's hits (Constraint(boat, distance, closing, h)): in the boxed-in case each reported hull
    carries the distance from p to its centre and rho' = n . (p' - v_j) (``seen`` / ``hits`` index slips put the
    closing speed in the distance)."""
    own = Own(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    k = point_kinematics(own, P, D)
    flt = SafetyFilter(CFG, P, D, TWIN)
    obs = {2: Obstacle(k.px + flt.radius + 0.2, k.py, -1.5, 0.0, 0.0, 0.0),
           3: Obstacle(k.px - flt.radius - 0.2, k.py, 2.5, 0.0, 0.0, 0.0)}
    out = flt.filter(own, 200.0, 0.0, obs)
    for c in out.active:
        ob = obs[c.boat]
        rho = math.dist((k.px, k.py), (ob.x, ob.y))
        n = ((k.px - ob.x) / rho, (k.py - ob.y) / rho)
        assert c.distance == pytest.approx(rho, abs=1e-12)
        assert c.closing == pytest.approx(n[0] * (k.pvx - ob.vx) + n[1] * (k.pvy - ob.vy), abs=1e-12)
    assert {c.boat for c in out.active} == {2, 3}


def test_obstacles_keep_a_fresh_members_acceleration_and_drop_one_it_could_not_say():
    """SafetyFilter.obstacles, ``if not math.isfinite(ax + ay)`` -> ``if math.isfinite(..)``: a fresh member's
    acceleration is extrapolated with (quiet_obstacle of its state); a NaN one is taken as none."""
    flt = SafetyFilter(CFG, P, D, TWIN)
    st = Obstacle(10.0, 5.0, 1.0, 0.2, 0.3, -0.2)
    got = flt.obstacles({2: (st, 0.3)}, (0.0, 0.0))[2]
    assert got == quiet_obstacle(st, 0.3, 0.5, P, (0.0, 0.0), CFG) and (got.ax, got.ay) == (0.3, -0.2)
    blind = flt.obstacles({2: (st._replace(ay=math.nan), 0.3)}, (0.0, 0.0))[2]
    assert blind == quiet_obstacle(st._replace(ax=0.0, ay=0.0), 0.3, 0.5, P, (0.0, 0.0), CFG)


def test_a_quiet_member_holding_its_last_velocity_does_not_accelerate():
    """safety.quiet_obstacle between the stale age and the end of the autopilot's hold: the last velocity held, no
    acceleration in either axis (``-k wy decay if drift_t > 0`` -> ``or True``)."""
    last = Obstacle(10.0, 5.0, 1.0, 0.6, 0.1, 0.2)
    held = quiet_obstacle(last, 1.0, 0.5, P, (0.1, -0.05), CFG)
    assert (held.vx, held.vy, held.ax, held.ay) == (1.0, 0.6, 0.0, 0.0)
    assert (held.x, held.y) == pytest.approx((11.0, 5.6), abs=1e-12)
