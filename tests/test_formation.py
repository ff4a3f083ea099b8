"""Unit tests of usvctl.core.formation (pure; the whole file runs in well under a second).

Covered: the quintic smoothstep and its derivatives (against the polynomial and finite differences),
the neighbour graph's topological order and its errors, the l-l circle intersection (both sides, no
intersection, tangency, coincident neighbours, the near-collinear refusal), the formation-frame slot
places and the static desired values (hand-built formations and the seed Sec. 4.3a rectangle and
triangle), ``_distance_and_angle``, the schedule (``active``, ``desired`` before, during and after a
change, for the ``step``, ``values`` and ``slots`` profiles, exact midpoints and rates against finite
differences in t), ``transition_path_length``, ``effective_speed``, ``auto_over``, ``Formation.command``
and ``FormationError``.

Expectations come from the geometry and the formulas in the module's docstrings, worked by hand in the
comments; hand-built formations keep the numbers simple (3-4-5 triangles). Conventions (module
docstring and ``slot_places``): formation frame x forward, y left, every heading 0; an l-psi boat's
point p sits at its neighbour's centre of mass + l (cos psi, sin psi); an l-l boat's point p is at l1, l2
from its neighbours' centres of mass, on the given side of the directed line a -> b; a boat's centre of
mass sits d behind its point p.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from usvctl.config import load_scenario
from usvctl.core import formation as fm
from usvctl.core.formation import (
    Formation,
    FormationError,
    Member,
    ShapeChange,
    auto_over,
    effective_speed,
    smoothstep5,
    topological_order,
)
from usvctl.core.laws import Desired
from usvctl.core.trajectory import Line, PathPoint

SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"
EXACT = 1e-12     # a few ulps of numbers of order 10: the computation is closed-form, no approximation


# ==== smoothstep5 ==============================================================================================

def quintic(t):
    """s = 10 t^3 - 15 t^4 + 6 t^5 and its first two derivatives, written out independently of the code."""
    return (10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5,
            30 * t ** 2 - 60 * t ** 3 + 30 * t ** 4,
            60 * t - 180 * t ** 2 + 120 * t ** 3)


def test_smoothstep_end_and_mid_values():
    assert smoothstep5(0.0) == (0.0, 0.0, 0.0)
    assert smoothstep5(1.0) == (1.0, 0.0, 0.0)
    s, ds, dds = smoothstep5(0.5)
    # s(1/2) = 10/8 - 15/16 + 6/32 = 1/2; s'(1/2) = 30/16 = 1.875; s''(1/2) = 0 (the inflection): exact in binary
    assert (s, ds, dds) == (0.5, 1.875, 0.0)


@pytest.mark.parametrize("t", [0.05, 0.1, 0.25, 0.3, 0.6, 0.75, 0.9, 0.99])
def test_smoothstep_is_the_quintic(t):
    got, want = smoothstep5(t), quintic(t)
    for g, w in zip(got, want):
        assert g == pytest.approx(w, abs=EXACT)   # the same polynomial, evaluated in another order


@pytest.mark.parametrize("t", [0.1, 0.3, 0.8])
def test_smoothstep_is_symmetric(t):
    # s(1 - t) = 1 - s(t), s' even and s'' odd about t = 1/2
    s, ds, dds = smoothstep5(t)
    s1, ds1, dds1 = smoothstep5(1.0 - t)
    assert s1 == pytest.approx(1.0 - s, abs=EXACT)
    assert ds1 == pytest.approx(ds, abs=EXACT)
    assert dds1 == pytest.approx(-dds, abs=EXACT)


@pytest.mark.parametrize("t, want", [(-1.0, (0.0, 0.0, 0.0)), (-1e-9, (0.0, 0.0, 0.0)),
                                     (1.0 + 1e-9, (1.0, 0.0, 0.0)), (2.5, (1.0, 0.0, 0.0))])
def test_smoothstep_clamps_outside_unit_interval(t, want):
    assert smoothstep5(t) == want


def test_smoothstep_rate_and_accel_vanish_at_both_ends():
    # approaching the ends from inside: s' = 30 t^2 (1-t)^2 and s'' = 60 t (1-t)(1-2t) go to 0, s to 0 / 1
    for t in (1e-6, 1.0 - 1e-6):
        s, ds, dds = smoothstep5(t)
        assert abs(ds) < 1e-9 and abs(dds) < 1e-3
        assert min(abs(s), abs(1.0 - s)) < 1e-15


@pytest.mark.parametrize("t", [0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.95])
def test_smoothstep_derivatives_match_finite_differences(t):
    h = 1e-4
    lo, hi, mid = smoothstep5(t - h), smoothstep5(t + h), smoothstep5(t)
    # central difference error <= h^2 / 6 * max|f'''|: s''' = 60 - 360 t + 360 t^2 has |s'''| <= 60, so
    # 1e-7 for s'; s'''' = 720 t - 360 has |s''''| <= 360, so 6e-7 for s''; rounding ~ 1e-16 / h is negligible
    assert (hi[0] - lo[0]) / (2 * h) == pytest.approx(mid[1], abs=1e-6)
    assert (hi[1] - lo[1]) / (2 * h) == pytest.approx(mid[2], abs=1e-6)


# ==== topological_order ========================================================================================

def root(i):
    return Member(i, "virtual", (), 0.0)


def lpsi(i, j, d=1.0):
    return Member(i, "lpsi", (j,), d)


def ll(i, a, b, side="left", d=1.0):
    return Member(i, "ll", (a, b), d, side)


def assert_leaders_first(members, order):
    assert sorted(order) == sorted(members)
    for i in order:
        for j in members[i].neighbours:
            assert order.index(j) < order.index(i), (j, i, order)


def test_order_chain_given_backwards():
    members = {4: lpsi(4, 3), 3: lpsi(3, 2), 2: lpsi(2, 1), 1: root(1)}
    assert topological_order(members) == [1, 2, 3, 4]


def test_order_seed_table_1_and_a_diamond():
    seed = {6: ll(6, 3, 5), 5: ll(5, 3, 4), 4: lpsi(4, 2), 3: ll(3, 1, 2), 2: lpsi(2, 1),
            1: Member(1, "track", (), 1.0)}
    assert_leaders_first(seed, topological_order(seed))
    diamond = {4: ll(4, 2, 3), 2: lpsi(2, 1), 3: lpsi(3, 1), 1: root(1)}
    order = topological_order(diamond)
    assert_leaders_first(diamond, order)
    assert order[0] == 1 and order[-1] == 4


def test_order_cycle_raises_naming_it():
    members = {1: root(1), 2: lpsi(2, 3), 3: lpsi(3, 2)}
    with pytest.raises(FormationError) as e:
        topological_order(members)
    assert e.value.field == "boats"
    assert "cycle: 2 -> 3 -> 2" in str(e.value)


def test_order_longer_cycle_named_from_where_it_closes():
    # visit 1 (root), then 2 -> 3 -> 4 -> 3: the cycle is 3 -> 4 -> 3, the entry 2 is not part of it
    members = {1: root(1), 2: lpsi(2, 3), 3: lpsi(3, 4), 4: ll(4, 1, 3)}
    with pytest.raises(FormationError, match=r"cycle: 3 -> 4 -> 3$"):
        topological_order(members)


def test_order_unknown_neighbour_names_the_boat():
    with pytest.raises(FormationError) as e:
        topological_order({1: root(1), 2: lpsi(2, 9)})
    assert e.value.field == "boats[id=2].neighbours"
    assert e.value.message == "unknown neighbour 9"


# ==== _circle_intersection =====================================================================================

def test_circles_symmetric_pair_left_and_right():
    # centres 4 apart, radii 3: a = (9 - 9 + 16) / 8 = 2, h = sqrt(9 - 4) = sqrt 5; left of +x is +y
    left = fm._circle_intersection((0.0, 0.0), 3.0, (4.0, 0.0), 3.0, "left", "w")
    right = fm._circle_intersection((0.0, 0.0), 3.0, (4.0, 0.0), 3.0, "right", "w")
    assert left == pytest.approx((2.0, math.sqrt(5.0)), abs=EXACT)
    assert right == pytest.approx((2.0, -math.sqrt(5.0)), abs=EXACT)


def test_circles_asymmetric_3_4_5():
    # centres (1,1) -> (1,6), D = 5, radii 3, 4: a = (9 - 16 + 25) / 10 = 1.8 along +y, h = sqrt(9 - 3.24) = 2.4;
    # left of +y is -x: (1 - 2.4, 2.8); distances: (2.4, 1.8) -> 3 and (2.4, 3.2) -> 4
    ca, cb = (1.0, 1.0), (1.0, 6.0)
    assert fm._circle_intersection(ca, 3.0, cb, 4.0, "left", "w") == pytest.approx((-1.4, 2.8), abs=EXACT)
    assert fm._circle_intersection(ca, 3.0, cb, 4.0, "right", "w") == pytest.approx((3.4, 2.8), abs=EXACT)
    # the radii belong to their centres: swapped, the foot moves to 3.2 along the line
    assert fm._circle_intersection(ca, 4.0, cb, 3.0, "left", "w") == pytest.approx((-1.4, 4.2), abs=EXACT)


@pytest.mark.parametrize("la, lb", [(1.0, 1.0), (5.0, 1.0), (1.0, 5.0)])
def test_circles_without_intersection_raise(la, lb):
    # 4 m apart: 1 + 1 < 4 (apart), 5 - 1 = 4 is internal tangency (h = 0), 1 vs 5 likewise
    with pytest.raises(FormationError) as e:
        fm._circle_intersection((0.0, 0.0), la, (4.0, 0.0), lb, "left", "shapes.s.3")
    assert e.value.field == "shapes.s.3"
    assert e.value.message == f"no point is {la:g} m from one neighbour and {lb:g} m from the other (4 m apart)"


def test_circles_tangent_raise():
    # radii 2, 2, 4 apart: a = 2, h^2 = 4 - 4 = 0 exactly: one point, on the line: refused (h2 <= 0)
    with pytest.raises(FormationError, match="no point is 2 m"):
        fm._circle_intersection((0.0, 0.0), 2.0, (4.0, 0.0), 2.0, "left", "w")


def test_circles_same_centre_raise():
    with pytest.raises(FormationError) as e:
        fm._circle_intersection((1.0, 2.0), 3.0, (1.0, 2.0), 3.0, "left", "here")
    assert e.value.field == "here"
    assert e.value.message == "both neighbours sit at the same place: l-l is undefined"


def _la_for_sin(sigma):
    """Radius la = lb for centres (0,0), (4,0) at which |sin(alpha2 - alpha1)| = sigma: with t = h / 2 the
    tangent of alpha1, sin(pi - 2 alpha1) = 2 t / (1 + t^2) = sigma, t = (1 - sqrt(1 - sigma^2)) / sigma."""
    t = (1.0 - math.sqrt(1.0 - sigma * sigma)) / sigma
    return math.sqrt(4.0 + 4.0 * t * t)


@pytest.mark.parametrize("shift", [(0.0, 0.0), (3.0, 5.0), (-7.0, 2.0)])
def test_circles_near_collinear_refused_below_sin_min(shift):
    # the same geometry anywhere in the plane: the refusal depends on the angles only
    assert fm.SIN_MIN_GEOMETRY == 0.2
    sx, sy = shift
    ca, cb = (sx, sy), (sx + 4.0, sy)
    la = _la_for_sin(0.19)
    with pytest.raises(FormationError, match=r"collinear .*0\.190 < 0\.2"):
        fm._circle_intersection(ca, la, cb, la, "left", "w")
    la = _la_for_sin(0.21)
    px, py = fm._circle_intersection(ca, la, cb, la, "right", "w")
    assert px == pytest.approx(sx + 2.0, abs=EXACT) and py < sy


def test_circles_close_centres_are_not_the_same_place():
    # centres 0.5 m apart, radii 1: a = 0.25, h = sqrt(1 - 1/16); sin(alpha2 - alpha1) = 0.5 h / 1 = 0.48 > 0.2
    px, py = fm._circle_intersection((0.0, 0.0), 1.0, (0.5, 0.0), 1.0, "left", "w")
    assert (px, py) == pytest.approx((0.25, math.sqrt(15.0 / 16.0)), abs=EXACT)


# ==== hand-built formations ====================================================================================
#
# Boat 1 a virtual root at the origin; boat 2 l-psi to 1 (d = 1); boat 3 l-l to 1 and 2, left (d = 1).
#   A: 2 at l = 5, psi = atan2(4, -3): p2 = (-3, 4), com2 = (-4, 4); 3: p3 = (-3, 0): l1 = 3, l2 = |(1, -4)| = sqrt 17
#      (left of 1 -> 2, direction (-4, 4), left normal (-4, -4): p3 . n = 12 > 0)
#   B: 2 as in A; 3: p3 = (-3, -3): l1 = sqrt 18, l2 = |(1, -7)| = sqrt 50 (p3 . n = 24 > 0)
#   C: 2 at l = 4, psi = pi / 2: p2 = (0, 4), com2 = (-1, 4); 3: p3 = (-3, 0) again: l1 = 3, l2 = |(-2, -4)| = sqrt 20
#      (direction (-1, 4), left normal (-4, -1): p3 . n = 12 > 0)

PSI_A = math.atan2(4.0, -3.0)
SHAPES = {
    "A": {2: {"l": 5.0, "psi": PSI_A}, 3: {"l": (3.0, math.sqrt(17.0))}},
    "B": {2: {"l": 5.0, "psi": PSI_A}, 3: {"l": (math.sqrt(18.0), math.sqrt(50.0))}},
    "C": {2: {"l": 4.0, "psi": math.pi / 2}, 3: {"l": (3.0, math.sqrt(20.0))}},
}


def three(schedule=None, side="left", shapes=None, **kw):
    members = {1: root(1), 2: lpsi(2, 1), 3: ll(3, 1, 2, side)}
    return Formation(members, shapes or SHAPES, schedule or [ShapeChange(0.0, "A")], **kw)


def two(psi_a, psi_b, l_a=2.0, l_b=2.0, schedule=None):
    """Root 1 and one l-psi boat 2 (d = 0.5), shapes "a" and "b"."""
    shapes = {"a": {2: {"l": l_a, "psi": psi_a}}, "b": {2: {"l": l_b, "psi": psi_b}}}
    return Formation({1: root(1), 2: lpsi(2, 1, d=0.5)}, shapes, schedule or [ShapeChange(0.0, "a")])


def close(a, b, tol=EXACT):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def test_slot_places_of_hand_shapes():
    f = three()
    want = {"A": {1: (0, 0), 2: (-4, 4), 3: (-4, 0)}, "B": {1: (0, 0), 2: (-4, 4), 3: (-4, -3)},
            "C": {1: (0, 0), 2: (-1, 4), 3: (-4, 0)}}
    for shape, places in want.items():
        got = f.slot_places(shape)
        for i, p in places.items():
            assert close(got[i], p), (shape, i, got[i], p)


def test_slot_places_right_side_mirrors_across_the_neighbour_line():
    # the mirror of p3 = (-3, 0) across the line through 1 and 2 (direction (-1, 1) / sqrt 2) is (0, 3):
    # |(0, 3)| = 3 and |(0, 3) - (-4, 4)| = |(4, -1)| = sqrt 17; com3 = (-1, 3)
    f = three(side="right", shapes={"A": SHAPES["A"]})
    assert close(f.slot_places("A")[3], (-1.0, 3.0))


def test_slot_places_follow_the_root_place():
    f = three(roots={1: (10.0, -2.0)})
    got = f.slot_places("A")
    assert close(got[1], (10.0, -2.0)) and close(got[2], (6.0, 2.0)) and close(got[3], (6.0, -2.0))


def test_slot_places_missing_values_name_the_boat_and_shape():
    shapes = {"A": SHAPES["A"], "bad": {2: SHAPES["A"][2]}}
    with pytest.raises(FormationError) as e:
        three(shapes=shapes)
    assert e.value.field == "shapes.bad.3"
    assert "boat 3 (ll) has no desired values in shape 'bad'" in e.value.message


def test_slot_places_impossible_ll_names_the_shape_and_boat():
    shapes = {"A": SHAPES["A"], "far": {2: SHAPES["A"][2], 3: {"l": (1.0, 1.0)}}}   # 1 + 1 < |com2| = sqrt 32
    with pytest.raises(FormationError) as e:
        three(shapes=shapes)
    assert e.value.field == "shapes.far.3"


def test_empty_schedule_raises():
    with pytest.raises(FormationError) as e:
        Formation({1: root(1)}, {}, [])
    assert str(e.value) == "schedule: needs at least one entry (the starting shape)"


def test_order_and_followers_exclude_roots():
    f = three()
    assert f.order == [1, 2, 3] and f.followers == [2, 3]


def test_static_desired_are_the_shape_values():
    f = three()
    assert f.desired(2, 7.0) == (Desired(5.0, 0.0, 0.0), Desired(PSI_A, 0.0, 0.0))
    assert f.desired(3, 7.0) == (Desired(3.0, 0.0, 0.0), Desired(math.sqrt(17.0), 0.0, 0.0))


def test_static_desired_reproduce_the_slot_geometry():
    # the distances and view angle of the slot places seen from the neighbours' centres of mass are the values
    f = three(schedule=[ShapeChange(0.0, "C")])
    places = f.slot_places("C")
    p2 = (places[2][0] + 1.0, places[2][1])
    p3 = (places[3][0] + 1.0, places[3][1])
    l, psi = f.desired(2, 0.0)
    assert math.dist(p2, places[1]) == pytest.approx(l.value, abs=EXACT)
    assert math.atan2(p2[1] - places[1][1], p2[0] - places[1][0]) == pytest.approx(psi.value, abs=EXACT)
    l1, l2 = f.desired(3, 0.0)
    assert math.dist(p3, places[1]) == pytest.approx(l1.value, abs=EXACT)
    assert math.dist(p3, places[2]) == pytest.approx(l2.value, abs=EXACT)


# ==== the seed Sec. 4.3a shapes ================================================================================

@pytest.fixture(scope="module")
def seed43a():
    return load_scenario(SCENARIOS / "seed-4.3a-rect-to-triangle.yaml").formation


def test_seed_slots_are_the_5m_grids(seed43a):
    # rectangle (x forward, y left): 4 1 3 in front, 2 5 6 behind; triangle: 1; 2 3; 4 5 6 (the file's sketch)
    grids = {"rectangle": {2: (-5, 5), 3: (0, -5), 4: (0, 5), 5: (-5, 0), 6: (-5, -5)},
             "triangle": {2: (-5, 5), 3: (-5, -5), 4: (-10, 10), 5: (-10, 0), 6: (-10, -10)}}
    for shape, grid in grids.items():
        places = seed43a.slot_places(shape)
        c1 = places[1]
        for i, (x, y) in grid.items():
            # the file's values are rounded to 1e-4 m and 1e-4 deg: places agree to a few 1e-4 m
            assert close((places[i][0] - c1[0], places[i][1] - c1[1]), (x, y), 1e-3), (shape, i, places[i])


def test_seed_static_desired_are_the_table(seed43a):
    l, psi = seed43a.desired(2, 10.0)
    assert l == Desired(6.4031) and psi.value == pytest.approx(math.radians(128.6598), abs=EXACT)
    assert seed43a.desired(6, 10.0) == (Desired(4.0), Desired(5.0990))
    assert seed43a.desired(6, 200.0) == (Desired(6.4031), Desired(10.0499))
    assert seed43a.desired(4, 200.0)[1].value == pytest.approx(math.radians(128.6598), abs=EXACT)


def test_seed_auto_over_resolved_by_the_rule(seed43a):
    change = seed43a.schedule[1]
    move = seed43a.transition_path_length("rectangle", "triangle")
    speed = effective_speed(seed43a.trajectories[1].at(change.at), seed43a.drift)
    assert change.over == pytest.approx(max(5.0, 4.0 * move / speed), rel=1e-12)
    # boat 4's p swings about com2 from psi 0 to 128.7 deg (l 6 -> 6.4): an arc of about 6.2 m x 2.25 rad = 14 m,
    # longer than any straight slide and than its own 11.2 m chord from (1, 5) to (-9, 10)
    assert move > math.hypot(10.0, 5.0)


# ==== _distance_and_angle ======================================================================================

STILL = ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))


def test_distance_and_angle_static():
    l, ang = fm._distance_and_angle(((3.0, 4.0), (0.0, 0.0), (0.0, 0.0)), STILL)
    assert l == Desired(5.0, 0.0, 0.0)
    assert ang == Desired(math.atan2(4.0, 3.0), 0.0, 0.0)
    # p seen from q, not q from p: p straight left of q is at +pi/2
    _, ang = fm._distance_and_angle(((1.0, 3.0), (0.0, 0.0), (0.0, 0.0)), ((1.0, 1.0), (0.0, 0.0), (0.0, 0.0)))
    assert ang.value == pytest.approx(math.pi / 2, abs=EXACT)


def test_distance_and_angle_circling():
    # p on a circle of radius R about q at rate w: l = R, l' = l'' = 0, angle' = w, angle'' = 0
    R, w, phi = 2.0, 0.3, 0.7
    c, s = math.cos(phi), math.sin(phi)
    p = ((R * c, R * s), (-R * w * s, R * w * c), (-R * w * w * c, -R * w * w * s))
    l, ang = fm._distance_and_angle(p, STILL)
    assert l.value == pytest.approx(R, abs=EXACT) and abs(l.rate) < EXACT and abs(l.accel) < EXACT
    assert ang.value == pytest.approx(phi, abs=EXACT)
    assert ang.rate == pytest.approx(w, abs=EXACT) and abs(ang.accel) < EXACT


def test_distance_and_angle_radial():
    # p = r(t) (cos phi, sin phi), r = 1 + 2t + 3t^2 at t = 1: r = 6, r' = 8, r'' = 6; angle constant
    c, s = 0.6, 0.8
    p = ((6 * c, 6 * s), (8 * c, 8 * s), (6 * c, 6 * s))
    l, ang = fm._distance_and_angle(p, STILL)
    assert close(l, (6.0, 8.0, 6.0))
    assert close(ang, (math.atan2(0.8, 0.6), 0.0, 0.0))


def test_distance_and_angle_match_finite_differences_with_both_moving():
    # p(t) = (1 + t + t^2, 2 - t^2 / 2), q(t) = (-t, 0.5 t + 0.25 t^2): polynomials with exact derivatives
    def motion(t):
        p = ((1 + t + t * t, 2 - 0.5 * t * t), (1 + 2 * t, -t), (2.0, -1.0))
        q = ((-t, 0.5 * t + 0.25 * t * t), (-1.0, 0.5 + 0.5 * t), (0.0, 0.5))
        return p, q

    def geom(t):
        (rp, _, _), (rq, _, _) = motion(t)
        return math.dist(rp, rq), math.atan2(rp[1] - rq[1], rp[0] - rq[0])

    h = 1e-4
    for t in (0.0, 0.4, 1.3):
        l, ang = fm._distance_and_angle(*motion(t))
        assert close((l.value, ang.value), geom(t))
        for k, d in enumerate((l, ang)):
            lo, mid, hi = geom(t - h)[k], geom(t)[k], geom(t + h)[k]
            # O(h^2) truncation with third / fourth derivatives of order 1 here: 1e-8; rounding eps / h^2 ~ 1e-8
            assert (hi - lo) / (2 * h) == pytest.approx(d.rate, abs=1e-6)
            assert (hi - 2 * mid + lo) / (h * h) == pytest.approx(d.accel, abs=1e-5)


# ==== the schedule =============================================================================================

def test_active_picks_the_last_change_not_after_t():
    sched = [ShapeChange(20.0, "C"), ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0)]   # sorted on build
    f = three(schedule=sched)
    assert [c.at for c in f.schedule] == [0.0, 10.0, 20.0]
    assert f.active(-5.0) == (None, f.schedule[0])
    assert f.active(9.999) == (None, f.schedule[0])
    assert f.active(10.0) == (f.schedule[0], f.schedule[1])
    assert f.active(19.0) == (f.schedule[0], f.schedule[1])
    assert f.active(20.0) == (f.schedule[1], f.schedule[2])
    assert f.active(1e9) == (f.schedule[1], f.schedule[2])


@pytest.mark.parametrize("profile", ["step", "values", "slots"])
def test_before_and_after_a_change_the_static_values(profile):
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0, profile)])
    a3 = (Desired(3.0), Desired(math.sqrt(17.0)))
    b3 = (Desired(math.sqrt(18.0)), Desired(math.sqrt(50.0)))
    assert f.desired(3, 9.99) == a3
    assert f.desired(3, 14.0) == b3
    assert f.desired(3, 100.0) == b3
    if profile == "step":
        assert f.desired(3, 10.0) == b3 and f.desired(3, 10.5) == b3
    else:   # at t = at the blend starts from the old values with zero rate and acceleration
        assert close([x for d in f.desired(3, 10.0) for x in d], [3.0, 0, 0, math.sqrt(17.0), 0, 0])
        assert f.desired(3, 12.0) != b3


def test_zero_over_is_a_step():
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 0.0, "values")])
    assert f.desired(3, 10.0) == (Desired(math.sqrt(18.0)), Desired(math.sqrt(50.0)))


def test_values_midpoint():
    # tau = 1/2: s = 1/2, ds/dt = 1.875 / over, d2s/dt2 = 0
    over = 4.0
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", over, "values")])
    l1, l2 = f.desired(3, 12.0)
    for d, x0, x1 in ((l1, 3.0, math.sqrt(18.0)), (l2, math.sqrt(17.0), math.sqrt(50.0))):
        assert close(d, ((x0 + x1) / 2, 1.875 / over * (x1 - x0), 0.0))


@pytest.mark.parametrize("profile", ["values", "slots"])
def test_short_change_still_blends(profile):
    # over = 0.5 s is a blend, not a step: at its middle boat 2 (l 5 -> 4 in A -> C) asks 4.5 m at -1.875 / 0.5 m/s
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "C", 0.5, profile)])
    l, _ = f.desired(2, 10.25)
    assert close(l, (4.5, -1.875 / 0.5, 0.0))


def test_values_quarter_point_accel_uses_over_squared():
    # tau = 1/4: s'' = 60 (1/4)(3/4)(1/2) = 5.625, d2/dt2 = 5.625 / over^2; s = 10/64 - 15/256 + 6/1024 = 0.103515625
    over = 4.0
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", over, "values")])
    l1, _ = f.desired(3, 11.0)
    dx = math.sqrt(18.0) - 3.0
    s, ds, dds = quintic(0.25)
    assert close(l1, (3.0 + s * dx, ds / over * dx, dds / over ** 2 * dx))
    assert dds == 5.625 and s == 0.103515625


def test_lpsi_blend_takes_the_short_way_round():
    # psi 170 deg -> -170 deg: 20 deg through 180, not 340 deg through 0; midpoint 180 deg (= pi), rate +20 deg
    over = 2.0
    for profile in ("values", "slots"):
        f = two(math.radians(170.0), math.radians(-170.0), 2.0, 3.0,
                schedule=[ShapeChange(0.0, "a"), ShapeChange(5.0, "b", over, profile)])
        l, psi = f.desired(2, 6.0)
        assert close(l, (2.5, 1.875 / over, 0.0)), profile
        assert close(psi, (math.pi, 1.875 / over * math.radians(20.0), 0.0), 1e-12), profile


def test_slots_midpoint_ll_from_the_moving_places():
    # A -> B moves only boat 3's p on the line (-3, 0) -> (-3, -3): at s = 1/2, p3 = (-3, -1.5), velocity
    # (0, -3) 1.875 / over; from com1 = (0, 0): l1 = sqrt 11.25, l1' = r . v / l; from com2 = (-4, 4): l2 = sqrt 31.25
    over = 4.0
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", over, "slots")])
    l1, l2 = f.desired(3, 12.0)
    vy = -3.0 * 1.875 / over
    assert l1.value == pytest.approx(math.sqrt(11.25), abs=EXACT)
    assert l1.rate == pytest.approx(-1.5 * vy / math.sqrt(11.25), abs=EXACT)
    assert l2.value == pytest.approx(math.sqrt(31.25), abs=EXACT)
    assert l2.rate == pytest.approx(-5.5 * vy / math.sqrt(31.25), abs=EXACT)
    # not the blend of the numbers (the values profile): (3 + sqrt 18) / 2 = 3.62 vs sqrt 11.25 = 3.35
    assert abs(l1.value - (3.0 + math.sqrt(18.0)) / 2) > 0.2


def test_slots_midpoint_ll_follows_its_swinging_neighbour():
    # A -> C: boat 2 swings on its arc (l 5 -> 4, psi PSI_A -> pi/2), boat 3's p stays at (-3, 0);
    # at s = 1/2: com2 = 4.5 (cos psi_m, sin psi_m) - (1, 0), psi_m = (PSI_A + pi/2) / 2
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "C", 4.0, "slots")])
    psi_m = (PSI_A + math.pi / 2) / 2
    com2 = (4.5 * math.cos(psi_m) - 1.0, 4.5 * math.sin(psi_m))
    l1, l2 = f.desired(3, 12.0)
    assert l1.value == pytest.approx(3.0, abs=EXACT) and abs(l1.rate) < EXACT and abs(l1.accel) < EXACT
    assert l2.value == pytest.approx(math.dist((-3.0, 0.0), com2), abs=EXACT)
    l, psi = f.desired(2, 12.0)
    assert close(l, (4.5, 1.875 / 4.0 * -1.0, 0.0)) and psi.value == pytest.approx(psi_m, abs=EXACT)


CHANGES = [("A", "B"), ("A", "C"), ("C", "B"), ("B", "C")]

# Five boats: the three above, boat 4 l-psi to boat 2 at l = 3, psi = pi
# (p4 = com2 + (-3, 0), com4 = com2 - (4, 0)), and boat 5 l-l to 1 and 4, left, with p5 at
# (-6, -2) in A and C and (-2, -2) in B (left of 1 -> 4 in each: cross(com4 - com1, p5 - com1) > 0):
#   A, B: com4 = (-8, 4): A l = (sqrt 40, |(2, -6)| = sqrt 40), B l = (sqrt 8, |(6, -6)| = sqrt 72)
#   C: com4 = (-5, 4): l = (sqrt 40, |(-1, -6)| = sqrt 37)
# so boat 5 slides along x (A -> B) and follows an l-psi boat whose own neighbour swings (A -> C).
FIVE_SHAPES = {name: {**v, 4: {"l": 3.0, "psi": math.pi}} for name, v in SHAPES.items()}
FIVE_SHAPES["A"][5] = {"l": (math.sqrt(40.0), math.sqrt(40.0))}
FIVE_SHAPES["B"][5] = {"l": (math.sqrt(8.0), math.sqrt(72.0))}
FIVE_SHAPES["C"][5] = {"l": (math.sqrt(40.0), math.sqrt(37.0))}


def five(schedule):
    members = {1: root(1), 2: lpsi(2, 1), 3: ll(3, 1, 2), 4: lpsi(4, 2), 5: ll(5, 1, 4)}
    return Formation(members, FIVE_SHAPES, schedule)


def test_five_slot_places():
    f = five([ShapeChange(0.0, "A")])
    want = {"A": {4: (-8, 4), 5: (-7, -2)}, "B": {4: (-8, 4), 5: (-3, -2)}, "C": {4: (-5, 4), 5: (-7, -2)}}
    for shape, places in want.items():
        got = f.slot_places(shape)
        for i, p in places.items():
            assert close(got[i], p), (shape, i, got[i], p)


@pytest.mark.parametrize("profile", ["values", "slots"])
@pytest.mark.parametrize("a, b", CHANGES)
def test_five_blend_starts_and_ends_on_the_static_values(profile, a, b):
    # the moving places at s = 0 and s = 1 are the slots: the l-l distances from them are the table's
    f = five([ShapeChange(0.0, a), ShapeChange(10.0, b, 3.0, profile)])
    for boat in (2, 3, 4, 5):
        for t, shape in ((10.0, a), (13.0 - 1e-9, b)):
            got = f.desired(boat, t)
            want = f._static(f.members[boat], shape)
            for k in range(2):
                # s = 1 - O(1e-25) at the end: values agree to rounding; rates O(1e-17)
                assert got[k].value == pytest.approx(want[k].value, abs=1e-9), (boat, t, k)
                assert abs(got[k].rate) < 1e-9 and abs(got[k].accel) < 1e-6, (boat, t, k)


@pytest.mark.parametrize("profile", ["values", "slots"])
@pytest.mark.parametrize("a, b", CHANGES)
def test_five_blend_rates_match_finite_differences_in_t(profile, a, b):
    over, at = 3.0, 10.0
    _assert_rates_match_finite_differences(five([ShapeChange(0.0, a), ShapeChange(at, b, over, profile)]),
                                           (2, 3, 4, 5), at, over)


def test_five_path_length_of_the_x_slide():
    # A -> B: boat 5 slides 4 m along x, boat 3 3 m along y; the others stay
    f = five([ShapeChange(0.0, "A")])
    assert f.transition_path_length("A", "B") == pytest.approx(4.0, abs=1e-12)




@pytest.mark.parametrize("profile", ["values", "slots"])
@pytest.mark.parametrize("a, b", CHANGES)
def test_blend_rates_match_finite_differences_in_t(profile, a, b):
    over, at = 3.0, 10.0
    _assert_rates_match_finite_differences(three(schedule=[ShapeChange(0.0, a), ShapeChange(at, b, over, profile)]),
                                           (2, 3), at, over)


def _assert_rates_match_finite_differences(f, boats, at: float, over: float) -> None:
    """Each desired value's rate and acceleration against central differences in t during the change. Error
    h^2 / 6 |x'''|: third derivatives here are below ~100 (s''' <= 60 over over^3, times geometry factors of
    order 10 m), so < 2e-7; rounding 1e-16 * 10 / h ~ 1e-11."""
    h = 1e-4
    for boat in boats:
        for tau in (0.1, 0.3, 0.5, 0.62, 0.85):
            t = at + tau * over
            lo, mid, hi = f.desired(boat, t - h), f.desired(boat, t), f.desired(boat, t + h)
            for k in range(2):
                assert (hi[k].value - lo[k].value) / (2 * h) == pytest.approx(mid[k].rate, abs=1e-6), (boat, k, tau)
                assert (hi[k].rate - lo[k].rate) / (2 * h) == pytest.approx(mid[k].accel, abs=1e-6), (boat, k, tau)


@pytest.mark.parametrize("profile", ["values", "slots"])
def test_blend_is_continuous_into_the_new_shape(profile):
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "C", 3.0, profile)])
    for boat in (2, 3):
        late, done = f.desired(boat, 13.0 - 1e-7), f.desired(boat, 13.0)
        for k in range(2):
            # s = 1 - O(1e-35), s' ~ 30 (1e-7/3)^2 / 3 ~ 1e-14: the last instant of the blend is the new shape
            assert late[k].value == pytest.approx(done[k].value, abs=1e-9)
            assert abs(late[k].rate) < 1e-9 and abs(late[k].accel) < 1e-5


# ==== transition_path_length, effective_speed, auto_over =======================================================

def test_path_length_of_a_straight_slide():
    # A -> B: boat 3's p slides 3 m on a line, boats 1 and 2 stay
    assert three().transition_path_length("A", "B") == pytest.approx(3.0, abs=1e-12)
    assert three().transition_path_length("A", "A") == 0.0


def test_path_length_of_an_arc_is_the_chord_sum():
    # l = 2 fixed, psi 10 deg -> 70 deg, sampled at s = k / n: n chords of 2 l sin(dpsi / 2n)
    f = two(math.radians(10.0), math.radians(70.0))
    for n in (64, 8):
        want = n * 2 * 2.0 * math.sin(math.radians(60.0) / (2 * n))
        assert f.transition_path_length("a", "b", samples=n) == pytest.approx(want, abs=1e-12)
    assert f.transition_path_length("a", "b") == pytest.approx(64 * 4.0 * math.sin(math.radians(60.0) / 128), abs=1e-12)


def test_path_length_wraps_psi():
    # 170 -> -170 deg is a 20 deg arc
    f = two(math.radians(170.0), math.radians(-170.0))
    assert f.transition_path_length("a", "b") == pytest.approx(64 * 4.0 * math.sin(math.radians(20.0) / 128), abs=1e-12)


def test_path_length_is_the_longest_boat():
    # A -> C: boat 3's p stays at (-3, 0); boat 2's p swings on the spiral L = 5 - s, psi = PSI_A + s dpsi
    # (dpsi = pi/2 - PSI_A), of length int_0^1 sqrt(1 + L^2 dpsi^2) ds (midpoint rule with 20000 steps, error
    # ~1e-9); the 64 chords fall short of it by about (dpsi / 64)^2 / 24 relative (< 1e-5)
    f = three()
    dpsi = math.pi / 2 - PSI_A
    n = 20000
    spiral = sum(math.sqrt(1.0 + (5.0 - (k + 0.5) / n) ** 2 * dpsi * dpsi) for k in range(n)) / n
    got = f.transition_path_length("A", "C")
    assert got == pytest.approx(spiral, rel=1e-5)
    # B -> C: boat 3 also slides 3 m, less than the spiral: the longest is still the spiral
    assert spiral > 3.0
    assert f.transition_path_length("B", "C") == pytest.approx(got, abs=1e-12)
    # and a slide longer than any arc wins: A -> B has only the 3 m slide
    assert f.transition_path_length("B", "A") == pytest.approx(3.0, abs=1e-12)


def pp(vx, vy):
    return PathPoint(0.0, 0.0, vx, vy, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("q, drift, want", [
    (pp(1.0, 0.0), (0.0, 0.0), 1.0),
    (pp(1.2, 1.6), (0.0, 0.0), 2.0),            # |(1.2, 1.6)| = 2
    (pp(1.0, 0.0), (0.5, 0.0), 0.5),            # a following current gives 0.5 m/s for free
    (pp(1.0, 0.0), (-0.5, 0.0), 1.5),           # a head current asks for more through the water
    (pp(1.0, 0.0), (0.0, 5.0), 1.0),            # a cross drift is not along the path
    (pp(0.0, 2.0), (0.3, 0.4), 1.6),            # along = (0.3, 0.4) . (0, 1) = 0.4
    (pp(1.0, 0.0), (0.9, 0.0), 0.25),           # floor: a quarter of the speed
    (pp(0.0, -2.0), (0.0, -3.0), 0.5),          # floor 0.25 * 2 beats 2 - 3 < 0
    (pp(0.0, 0.0), (1.0, 1.0), 1e-3),           # standing leader
])
def test_effective_speed(q, drift, want):
    assert effective_speed(q, drift) == pytest.approx(want, abs=1e-12)


def test_effective_speed_floor_of_a_crawling_leader():
    # 2 mm/s with a 2 mm/s following drift: max(0, 0.5 mm/s, 1 mm/s) = 1 mm/s
    assert effective_speed(pp(0.002, 0.0), (0.002, 0.0)) == pytest.approx(1e-3, abs=1e-15)


def test_effective_speed_default_drift_is_none():
    assert effective_speed(pp(3.0, 4.0)) == pytest.approx(5.0, abs=1e-12)


class Speeding:
    """A leader along +x whose speed is t m/s at time t (to see which instant auto_over reads)."""

    def at(self, t):
        return pp(t, 0.0)


@pytest.mark.parametrize("speed, want", [(1.0, 12.0), (2.0, 6.0), (0.5, 24.0), (4.0, 5.0)])
def test_auto_over_is_4_path_over_speed(speed, want):
    # A -> B: longest path 3 m; over = max(5, 4 * 3 / V)
    assert fm.AUTO_OVER_FACTOR == 4.0 and fm.AUTO_OVER_MIN == 5.0
    leader = Line((0.0, 0.0), 30.0, speed)
    assert auto_over(three(), "A", "B", leader, 7.0) == pytest.approx(want, rel=1e-12)


def test_auto_over_reads_the_speed_at_the_change_and_the_drift():
    assert auto_over(three(), "A", "B", Speeding(), 0.4) == pytest.approx(30.0, rel=1e-12)   # 12 / 0.4
    f = three(drift=(0.5, 0.0))
    assert auto_over(f, "A", "B", Line((0.0, 0.0), 0.0, 2.0), 0.0) == pytest.approx(8.0, rel=1e-12)   # 12 / 1.5


def test_auto_over_of_no_move_is_the_minimum():
    assert auto_over(three(), "A", "A", Line((0.0, 0.0), 0.0, 1.0), 0.0) == 5.0


# ==== command ==================================================================================================

def test_command_replaces_later_entries():
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0), ShapeChange(15.0, "A"),
                        ShapeChange(20.0, "C", 2.0)])
    change = f.command("C", 15.0, 2, "values", leader=None)
    assert change == ShapeChange(15.0, "C", 2.0, "values") and isinstance(change.over, float)
    # the entry at 10 stays; the one at 15 (same instant) and the one at 20 are replaced
    assert f.schedule == [ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0), change]
    assert f.active(30.0) == (ShapeChange(10.0, "B", 4.0), change)


def test_command_before_everything_keeps_only_earlier():
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0)])
    f.command("C", 5.0, 1.0, "slots", None)
    assert f.schedule == [ShapeChange(0.0, "A"), ShapeChange(5.0, "C", 1.0, "slots")]


def test_command_unknown_shape_names_it():
    f = three()
    with pytest.raises(ValueError, match=r"unknown shape 'nope' \(shapes are \['A', 'B', 'C'\]\)"):
        f.command("nope", 5.0, 1.0, "slots", None)
    assert f.schedule == [ShapeChange(0.0, "A")]


def test_command_auto_over_from_the_active_shape():
    # at t = 20 the active shape is B (from t = 10); B -> A slides boat 3 by 3 m: over = 4 * 3 / 1 = 12.
    # (from the first shape A to A it would be the 5 s minimum)
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0)])
    change = f.command("A", 20.0, "auto", "slots", Line((0.0, 0.0), 0.0, 1.0))
    assert change.over == pytest.approx(12.0, rel=1e-12)
    change = f.command("A", 20.0, "auto", "slots", Speeding())     # speed 20 at t = 20: 0.6 s, so the minimum
    assert change.over == 5.0


def test_command_auto_over_reads_the_leader_at_at():
    f = three()
    assert f.command("B", 0.5, "auto", "slots", Speeding()).over == pytest.approx(24.0, rel=1e-12)   # 12 / 0.5


# ==== FormationError ===========================================================================================

def test_shape_change_defaults_and_frozen_records():
    # the module docstring: over 0 unless given, profile "slots" by default; members and changes are values
    assert ShapeChange(1.0, "A") == ShapeChange(1.0, "A", 0.0, "slots")
    assert fm.PROFILES == ("step", "values", "slots")
    assert fm.LAWS_FOLLOWER == ("lpsi", "ll") and fm.LAWS_ROOT == ("virtual", "track")
    with pytest.raises(AttributeError):
        ShapeChange(1.0, "A").over = 2.0
    with pytest.raises(AttributeError):
        root(1).d = 2.0


def test_formation_error_carries_field_and_message():
    e = FormationError("shapes.x.3", "no values")
    assert isinstance(e, ValueError)
    assert str(e) == "shapes.x.3: no values"
    assert (e.field, e.message) == ("shapes.x.3", "no values")


# ==== desired_between, desired_centre, places -> values (survivors of the mutation run) ==========================

def test_desired_between_before_any_change_is_the_first_shape_even_with_an_over():
    """Formation.desired_between, ``prev is None or ...`` -> ``prev is None and ...``: before the second entry
    there is nothing to blend from, whatever the first entry's over (a blend would read prev.shape of None).
    Shape A: p3 = (-3, 0) is 3 from com1 = (0, 0) and sqrt 17 from com2 = (-4, 4); p2 = (-3, 4) seen from com1."""
    f = three(schedule=[ShapeChange(0.0, "A", 5.0, "slots")])
    l1, l2 = f.desired_between(3, "ll", (1, 2), 1.0)
    assert close((l1.value, l1.rate, l1.accel), (3.0, 0.0, 0.0)) and close((l2.value, l2.rate), (math.sqrt(17.0), 0.0))
    l, psi = f.desired_between(2, "lpsi", (1,), 1.0)
    assert close((l.value, psi.value), (5.0, PSI_A))


def test_desired_between_a_step_jumps_at_its_time_whatever_its_over():
    """Formation.desired_between, ``cur.profile == "step"`` mutated ("XXstepXX", "STEP", ``and`` with the
    over test): a step change with over 4 gives the new shape's values from its time on, never a blend.
    Shape B: p3 = (-3, -3): l1 = sqrt 18, l2 = |(1, -7)| = sqrt 50."""
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 4.0, "step")])
    for t in (10.0, 11.0, 12.0, 13.9):
        l1, l2 = f.desired_between(3, "ll", (1, 2), t)
        assert close((l1.value, l1.rate, l2.value, l2.rate), (math.sqrt(18.0), 0.0, math.sqrt(50.0), 0.0)), t


def test_desired_between_blends_a_one_second_change():
    """Formation.desired_between, ``cur.over <= 0.0`` -> ``<= 1.0``: a change over 1 s is blended like any other.
    Midway through A -> B (slots) p3 = (-3, -1.5) (test_slots_midpoint_ll_from_the_moving_places): l1 = sqrt 11.25,
    the same geometry as ``desired`` for the boat's own neighbours."""
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B", 1.0, "slots")])
    l1, l2 = f.desired_between(3, "ll", (1, 2), 10.5)
    assert l1.value == pytest.approx(math.sqrt(11.25), abs=EXACT) and abs(l1.rate) > 1.0
    w1, w2 = f.desired(3, 10.5)
    assert close((l1.value, l1.rate, l2.value, l2.rate), (w1.value, w1.rate, w2.value, w2.rate))


@pytest.mark.parametrize("t", [14.0, 20.0])
def test_desired_between_once_a_change_is_over_is_the_new_shape_exactly(t):
    """Formation.desired_between, ``or t >= cur.at + cur.over`` -> ``and`` or ``t > ...``: from the end of a
    change (t = at + over included) the places are the new shape's, bit for bit the values of a formation that
    always flew it. Blending on with s = 1 is not: psi_a + 1.0 wrap_pi(psi_b - psi_a) = 0.7000000000000001 for
    psi_a = 0.1, psi_b = 0.7 (the wrap's roundings), and the angle seen from the leader moves with it."""
    changed = two(0.1, 0.7, schedule=[ShapeChange(0.0, "a"), ShapeChange(10.0, "b", 4.0, "slots")])
    always = two(0.1, 0.7, schedule=[ShapeChange(0.0, "b")])
    assert 0.1 + 1.0 * fm.wrap_pi(0.7 - 0.1) != 0.7                             # the rounding the test relies on
    assert changed.desired_between(2, "lpsi", (1,), t) == always.desired_between(2, "lpsi", (1,), t)


def _moved(p, phi, shift):
    """p rotated by phi about the origin, then shifted: the formation frame placed in the world."""
    c, s = math.cos(phi), math.sin(phi)
    return shift[0] + c * p[0] - s * p[1], shift[1] + s * p[0] + c * p[1]


@pytest.mark.parametrize("side", ["left", "right"])
def test_desired_centre_is_the_slot_carried_by_the_neighbours_poses(side):
    """formation.desired_centre (its mutants had no test): with the neighbours on their slots of shape A rotated
    by phi and shifted, every heading phi, a follower's desired centre is its slot moved the same way (l-psi:
    l and psi from the neighbour's heading; l-l on its side); its own heading only sets where d behind p the
    centre is. Closed forms of numbers of order 10: 1e-12."""
    f = three(side=side, shapes={"A": SHAPES["A"]})
    places = f.slot_places("A")
    phi, shift = 0.6, (10.0, -3.0)
    poses = {i: (*_moved(places[i], phi, shift), phi) for i in (1, 2)}
    for i in (2, 3):
        m = f.members[i]
        assert close(fm.desired_centre(m, f, 0.0, phi, poses), _moved(places[i], phi, shift)), (side, i)
        # another own heading: p is the same point (the slot's p = centre + d along phi), the centre d behind it
        p = _moved((places[i][0] + m.d, places[i][1]), phi, shift)
        own = phi + 0.4
        assert close(fm.desired_centre(m, f, 0.0, own, poses), (p[0] - m.d * math.cos(own), p[1] - m.d * math.sin(own)))


def test_desired_centre_of_a_leader_a_missing_or_unknown_neighbour_and_no_solution_is_none():
    f = three()
    places = f.slot_places("A")
    poses = {i: (*places[i], 0.0) for i in (1, 2)}
    assert fm.desired_centre(f.members[1], f, 0.0, 0.0, poses) is None                  # a leader
    assert fm.desired_centre(f.members[3], f, 0.0, 0.0, {1: poses[1]}) is None          # neighbour 2 unknown
    assert fm.desired_centre(f.members[3], f, 0.0, 0.0, {**poses, 2: (math.nan, 4.0, 0.0)}) is None
    assert fm.desired_centre(f.members[3], f, 0.0, 0.0, {**poses, 2: (-4.0, 4.0, math.inf)}) is None
    assert fm.desired_centre(f.members[2], f, 0.0, 0.0, {1: (0.0, math.nan, 0.0)}) is None
    far = {1: (0.0, 0.0, 0.0), 2: (-40.0, 40.0, 0.0)}       # 3 + sqrt 17 < |(-40, 40)|: the circles do not meet
    assert fm.desired_centre(f.members[3], f, 0.0, 0.0, far) is None
    assert fm.desired_centre(f.members[2], f, 0.0, 0.0, far) is not None                # l-psi needs only 1


def test_desired_centre_reads_the_desired_values_at_its_time():
    """desired_centre, ``formation.desired(member.id, t)`` -> ``desired(.., None)``: with a second entry in the
    schedule the time matters (before the change, shape A's slot; after it, B's: p3 = (-3, -3))."""
    f = three(schedule=[ShapeChange(0.0, "A"), ShapeChange(10.0, "B")])
    places = f.slot_places("A")
    poses = {i: (*places[i], 0.0) for i in (1, 2)}
    assert close(fm.desired_centre(f.members[3], f, 5.0, 0.0, poses), places[3])
    assert close(fm.desired_centre(f.members[3], f, 12.0, 0.0, poses), f.slot_places("B")[3])


def test_desired_centre_of_an_ll_member_without_a_side_takes_the_left_solution():
    f = three()
    places = f.slot_places("A")
    poses = {i: (*places[i], 0.0) for i in (1, 2)}
    sideless = Member(3, "ll", (1, 2), 1.0, None)
    assert close(fm.desired_centre(sideless, f, 0.0, 0.0, poses), places[3])


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("root", [(0.0, 0.0), (10.0, -2.0)])
def test_values_from_place_inverts_slot_places(side, root):
    """formation.values_from_place (reached by no test of the mutation run's selection): the places of shape A
    (the leader at the origin or elsewhere, so no neighbour's coordinate is 0) give back its values and side; an
    l-psi place 0.5 m from its neighbour is fine (the refusal is below 1e-6)."""
    f = three(side=side, shapes={"A": SHAPES["A"]}, roots={1: root})
    places = f.slot_places("A")
    v2, s2 = fm.values_from_place(f.members[2], places[2], places, "w")
    assert s2 is None and close((v2["l"], v2["psi"]), (5.0, PSI_A))
    v3, s3 = fm.values_from_place(f.members[3], places[3], places, "w")
    assert s3 == side and close(v3["l"], (3.0, math.sqrt(17.0)))
    near, _ = fm.values_from_place(f.members[2], (-0.5, 0.5 - 1.0), {1: (0.0, 0.0)}, "w")   # p = (0.5, -0.5)
    assert close((near["l"], near["psi"]), (math.sqrt(0.5), -math.pi / 4))


def test_values_from_place_takes_points_down_to_a_micrometre_from_a_neighbour_and_close_neighbours():
    """values_from_place's refusals are strict: p exactly 1e-6 from a neighbour (d = 0: p is the place, the
    distance exact) is flown, l-psi and l-l; an l-l point 0.8 m from one neighbour, neighbours 0.5 m apart, or
    one above the other (the same x) are fine; neighbours 1e-9 apart are not "the same place" (the geometry is
    refused as collinear instead)."""
    lp, ll_ = Member(2, "lpsi", (1,), 0.0), Member(3, "ll", (1, 2), 0.0, "left")
    com = {1: (0.0, 0.0), 2: (0.0, 5.0)}
    assert fm.values_from_place(lp, (1e-6, 0.0), com, "w")[0]["l"] == 1e-6
    assert fm.values_from_place(ll_, (1e-6, 0.0), com, "w")[0]["l"][0] == 1e-6
    for place, c in [((0.8, 0.0), com), ((0.6, 0.8), {1: (0.0, 0.0), 2: (0.5, 0.0)}),
                     ((-2.0, 1.0), {1: (0.0, 0.0), 2: (0.0, 4.0)})]:
        values, side = fm.values_from_place(ll_, place, c, "w")
        ls = values["l"]
        assert close(ls, (math.dist(place, c[1]), math.dist(place, c[2]))) and side in ("left", "right"), place
    with pytest.raises(FormationError) as e:
        fm.values_from_place(ll_, (0.5, 2.0), {1: (0.0, 0.0), 2: (1e-9, 0.0)}, "w")
    assert "collinear" in e.value.message


def test_values_from_place_names_why_a_place_cannot_be_flown():
    f = three()
    places = f.slot_places("A")
    with pytest.raises(FormationError) as e:        # p on the leader's centre
        fm.values_from_place(f.members[2], (-1.0, 0.0), places, "shapes.s.2")
    assert e.value.field == "shapes.s.2" and "neighbour 1's centre: l-psi needs l > 0" in e.value.message
    for j in (1, 2):                                # p on either neighbour of the l-l boat
        with pytest.raises(FormationError) as e:
            fm.values_from_place(f.members[3], (places[j][0] - 1.0, places[j][1]), places, "shapes.s.3")
        assert e.value.field == "shapes.s.3" and f"sit on its neighbour {j}'s centre" in e.value.message
    for here in [(0.0, 0.0), (2.0, 1.0)]:           # both neighbours at one place (off the origin too)
        with pytest.raises(FormationError) as e:
            fm.values_from_place(f.members[3], (-4.0, 0.0), {1: here, 2: here}, "shapes.s.3")
        assert e.value.field == "shapes.s.3" and "neighbours 1 and 2 sit at the same place" in e.value.message
    # p = (2, 0.2) beside the line com1 = (0, 0) -> com2 = (4, 0): sin(alpha2 - alpha1) = cross / (|pa| |pb|)
    s = 4.0 * 0.2 / (math.hypot(2.0, 0.2) ** 2)
    assert s < fm.SIN_MIN_GEOMETRY
    with pytest.raises(FormationError) as e:
        fm.values_from_place(f.members[3], (1.0, 0.2), {1: (0.0, 0.0), 2: (4.0, 0.0)}, "shapes.s.3")
    assert f"|sin(alpha2 - alpha1)| = {s:.3f} < {fm.SIN_MIN_GEOMETRY}" in e.value.message
    assert e.value.field == "shapes.s.3"
    # just outside the band it is accepted, on the left of 1 -> 2
    y = 1.2
    assert 4.0 * y / (4.0 + y * y) > fm.SIN_MIN_GEOMETRY
    assert fm.values_from_place(f.members[3], (1.0, y), {1: (0.0, 0.0), 2: (4.0, 0.0)}, "w")[1] == "left"


def test_ll_sin_and_side_of_the_directed_line():
    """formation.ll_sin = sin(alpha2 - alpha1) = cross(p - ca, p - cb) / (|p - ca| |p - cb|) (an independent form)
    and side_of: the sign of cross(cb - ca, p - ca)."""
    ca, cb = (1.0, 2.0), (5.0, -1.0)
    # far from the line, and 0.05 m to either side of it at three places along it (|cross| = 0.25 there)
    along = [(ca[0] + k * 4.0, ca[1] - k * 3.0) for k in (-0.5, 0.3, 1.4)]
    beside = [(x + sgn * 0.05 * 3.0 / 5.0, y + sgn * 0.05 * 4.0 / 5.0) for x, y in along for sgn in (1, -1)]
    for p in [(3.0, 3.0), (2.0, -4.0), (-1.0, 0.5), (7.0, 1.0)] + beside:
        ux, uy, vx, vy = p[0] - ca[0], p[1] - ca[1], p[0] - cb[0], p[1] - cb[1]
        want = (ux * vy - uy * vx) / (math.hypot(ux, uy) * math.hypot(vx, vy))
        assert fm.ll_sin(p, ca, cb) == pytest.approx(want, abs=EXACT), p
        cross = (cb[0] - ca[0]) * (p[1] - ca[1]) - (cb[1] - ca[1]) * (p[0] - ca[0])
        assert fm.side_of(p, ca, cb) == ("left" if cross > 0 else "right") and abs(cross) > 0.2
        assert (want > 0) == (fm.side_of(p, ca, cb) == "left")
