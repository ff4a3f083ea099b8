"""Frames and angles (usvctl.core.frames) and the frame conventions of the vessel model (usvctl.core.model).

Core: x East, y North, heading theta counter-clockwise from East; body u forward, v left, r CCW.
MAVLink: NED, yaw clockwise from North; body FRD.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from usvctl.core import frames
from usvctl.core.frames import TWO_PI
from usvctl.core.model import FleetParams, VesselParams, rk4_step

PI = math.pi
angles = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
small_angles = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
coords = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


def mod_2pi_distance(a: float, b: float) -> float:
    """|a - b| modulo 2 pi, in [0, pi]."""
    return abs(math.remainder(a - b, TWO_PI))


def angle_tol(*values: float) -> float:
    return 1e-12 * max(1.0, *(abs(v) for v in values))


# ---- wrap_pi / wrap_2pi -------------------------------------------------------------------------------

@given(angles)
@example(PI)
@example(-PI)
@example(3 * PI)
@example(0.0)
@example(-0.0)
def test_wrap_pi_range_and_multiple_of_2pi(a):
    w = frames.wrap_pi(a)
    assert -PI <= w < PI, w
    k = round((a - w) / TWO_PI)
    assert abs(a - w - k * TWO_PI) <= angle_tol(a), (a, w, k)


@given(angles)
@example(-1e-20)  # wraps to TWO_PI itself: see test_wrap_2pi_tiny_negative
@example(TWO_PI)
@example(0.0)
@example(-PI)
def test_wrap_2pi_range_and_multiple_of_2pi(a):
    w = frames.wrap_2pi(a)
    assert 0.0 <= w < TWO_PI, w
    k = round((a - w) / TWO_PI)
    assert abs(a - w - k * TWO_PI) <= angle_tol(a), (a, w, k)


@given(st.floats(-PI, PI, exclude_max=True))
def test_wrap_pi_is_identity_on_its_range(a):
    """Identity up to rounding, modulo 2 pi: (a + pi) rounds to 2 pi for a within an ulp of pi, which then
    wraps to -pi (the same angle to 4e-16 rad)."""
    assert mod_2pi_distance(frames.wrap_pi(a), a) <= 1e-15


@given(st.floats(0.0, TWO_PI, exclude_max=True))
def test_wrap_2pi_is_identity_on_its_range(a):
    assert frames.wrap_2pi(a) == a


@pytest.mark.parametrize("a", [math.nextafter(-PI, -4.0), math.nextafter(-3 * PI, -10.0), math.nextafter(PI, 4.0)],
                         ids=["below-minus-pi", "below-minus-3pi", "above-pi"])
def test_wrap_pi_just_below_minus_pi(a):
    """Just below -pi must wrap to just below +pi, never to +pi itself (the interval is [-pi, pi))."""
    w = frames.wrap_pi(a)
    assert -PI <= w < PI, w


@pytest.mark.parametrize("a", [-1e-20, -1e-17, -5e-324], ids=["-1e-20", "-1e-17", "-denormal"])
def test_wrap_2pi_tiny_negative(a):
    """A tiny negative angle must wrap into [0, 2 pi): Python's a % TWO_PI rounds it to TWO_PI itself."""
    w = frames.wrap_2pi(a)
    assert 0.0 <= w < TWO_PI, w


def test_wrap_fixed_values():
    assert frames.wrap_pi(PI) == -PI
    assert frames.wrap_pi(-PI) == -PI
    assert frames.wrap_pi(0.5) == 0.5
    assert frames.wrap_pi(PI + 0.5) == pytest.approx(-PI + 0.5)
    assert frames.wrap_2pi(-0.5) == pytest.approx(TWO_PI - 0.5)
    assert frames.wrap_2pi(TWO_PI) == 0.0


# ---- heading: theta (CCW from East) <-> yaw (CW from North) ---------------------------------------------

@given(angles)
def test_theta_yaw_round_trip(theta):
    yaw = frames.yaw_from_theta(theta)
    assert -PI <= yaw < PI
    back = frames.theta_from_yaw(yaw)
    assert -PI <= back < PI
    assert mod_2pi_distance(back, theta) <= angle_tol(theta)


@given(angles)
def test_yaw_theta_round_trip(yaw):
    theta = frames.theta_from_yaw(yaw)
    assert mod_2pi_distance(frames.yaw_from_theta(theta), yaw) <= angle_tol(yaw)


@pytest.mark.parametrize("theta, yaw", [
    (0.0, PI / 2),          # East
    (PI / 2, 0.0),          # North
    (PI, -PI / 2),          # West
    (-PI / 2, -PI),         # South (yaw pi, wrapped to -pi)
    (PI / 4, PI / 4),       # North-East
    (3 * PI / 4, -PI / 4),  # North-West
])
def test_heading_fixed_points(theta, yaw):
    assert mod_2pi_distance(frames.yaw_from_theta(theta), yaw) < 1e-15
    assert mod_2pi_distance(frames.theta_from_yaw(yaw), theta) < 1e-15


def test_heading_fixed_points_exact():
    assert frames.yaw_from_theta(0.0) == pytest.approx(PI / 2, abs=1e-15)
    assert frames.yaw_from_theta(PI / 2) == pytest.approx(0.0, abs=1e-15)
    assert frames.theta_from_yaw(PI / 2) == pytest.approx(0.0, abs=1e-15)
    assert frames.theta_from_yaw(0.0) == pytest.approx(PI / 2, abs=1e-15)


@given(small_angles, st.floats(1e-6, 1e-2))
def test_ccw_turn_in_core_is_negative_yaw_rate_in_ned(theta, dtheta):
    """theta increasing (CCW, r > 0 in FLU) is yaw decreasing: yaw rate in NED/FRD = -r."""
    dyaw = math.remainder(frames.yaw_from_theta(theta + dtheta) - frames.yaw_from_theta(theta), TWO_PI)
    assert dyaw == pytest.approx(-dtheta, rel=1e-6, abs=1e-12)


@given(st.floats(-10.0, 10.0))
def test_yaw_rate_maps_with_frd_from_flu(r):
    """An angular rate about body up (FLU z) is minus that about body down (FRD z)."""
    assert frames.frd_from_flu(0.0, 0.0, r) == (0.0, -0.0, -r)
    assert frames.flu_from_frd(0.0, 0.0, -r) == (0.0, -0.0, r)


@given(small_angles)
def test_heading_unit_vector_agrees_between_enu_and_ned(theta):
    """The unit vector of heading theta in ENU, written in NED, is (cos yaw, sin yaw) for yaw = yaw_from_theta."""
    n, e, d = frames.ned_from_enu(math.cos(theta), math.sin(theta), 0.0)
    yaw = frames.yaw_from_theta(theta)
    assert n == pytest.approx(math.cos(yaw), abs=1e-12)
    assert e == pytest.approx(math.sin(yaw), abs=1e-12)
    assert d == 0.0


@given(small_angles, st.floats(-10, 10), st.floats(-10, 10))
def test_body_velocity_agrees_between_core_and_mavlink(theta, u, v):
    """World velocity of body (u forward, v left) at heading theta (ENU), and of body FRD at yaw (NED), agree."""
    east = u * math.cos(theta) - v * math.sin(theta)
    north = u * math.sin(theta) + v * math.cos(theta)
    fwd, right, _ = frames.frd_from_flu(u, v, 0.0)
    yaw = frames.yaw_from_theta(theta)
    n = fwd * math.cos(yaw) - right * math.sin(yaw)
    e = fwd * math.sin(yaw) + right * math.cos(yaw)
    assert (n, e) == pytest.approx(frames.ned_from_enu(east, north, 0.0)[:2], abs=1e-9)


# ---- ENU <-> NED and FLU <-> FRD -----------------------------------------------------------------------------

@given(coords, coords, coords)
def test_enu_ned_round_trip_and_axes(e, n, u):
    ned = frames.ned_from_enu(e, n, u)
    assert ned == (n, e, -u)
    assert frames.enu_from_ned(*ned) == (e, n, u)
    assert frames.ned_from_enu(*frames.enu_from_ned(e, n, u)) == (e, n, u)


@given(coords, coords, coords)
def test_flu_frd_round_trip_and_axes(f, l, u):
    frd = frames.frd_from_flu(f, l, u)
    assert frd == (f, -l, -u)
    assert frames.flu_from_frd(*frd) == (f, l, u)
    assert frames.frd_from_flu(*frames.flu_from_frd(f, l, u)) == (f, l, u)


def test_named_axes():
    # 1 m North, 0 East: NED (1, 0, 0), ENU (0, 1, 0)
    assert frames.ned_from_enu(0.0, 1.0, 0.0) == (1.0, 0.0, 0.0)
    assert frames.enu_from_ned(1.0, 0.0, 0.0) == (0.0, 1.0, 0.0)
    # 1 m East: NED (0, 1, 0); 1 m up: down -1
    assert frames.ned_from_enu(1.0, 0.0, 0.0) == (0.0, 1.0, 0.0)
    assert frames.ned_from_enu(0.0, 0.0, 1.0) == (0.0, 0.0, -1.0)
    assert frames.enu_from_ned(0.0, 0.0, 1.0) == (0.0, 0.0, -1.0)
    # body: left (FLU (0, 1, 0)) is FRD (0, -1, 0); forward stays forward
    assert frames.frd_from_flu(0.0, 1.0, 0.0) == (0.0, -1.0, -0.0)
    assert frames.frd_from_flu(1.0, 0.0, 0.0) == (1.0, -0.0, -0.0)
    assert frames.flu_from_frd(0.0, 1.0, 0.0) == (0.0, -1.0, -0.0)
    # 2-argument forms (z defaults to 0)
    assert frames.ned_from_enu(3.0, 4.0) == (4.0, 3.0, -0.0)
    assert frames.frd_from_flu(3.0, 4.0) == (3.0, -4.0, -0.0)


# ---- geodetic <-> local ENU (pymap3d, WGS84) -------------------------------------------------------------------

origins = st.tuples(st.floats(-89.0, 89.0), st.floats(-180.0, 180.0), st.floats(-100.0, 3000.0))


@st.composite
def local_points(draw, radius: float = 10_000.0):
    r = draw(st.floats(0.0, radius))
    bearing = draw(st.floats(-PI, PI))
    return r * math.cos(bearing), r * math.sin(bearing), draw(st.floats(-100.0, 100.0))


@settings(max_examples=300, deadline=None)
@given(origins, local_points())
def test_local_geodetic_round_trip(origin, enu):
    lat, lon, alt = frames.geodetic_from_local(*enu, origin)
    assert -90.0 <= lat <= 90.0
    assert all(isinstance(x, float) for x in (lat, lon, alt))
    back = frames.local_from_geodetic(lat, lon, alt, origin)
    assert math.dist(back, enu) < 1e-6, (origin, enu, back)


@settings(max_examples=200, deadline=None)
@given(origins, local_points())
def test_geodetic_local_round_trip(origin, enu):
    """Start from a geodetic point near the origin: local and back gives the same point."""
    point = pymap3d.enu2geodetic(*enu, *origin)
    local = frames.local_from_geodetic(*map(float, point), origin)
    lat, lon, alt = frames.geodetic_from_local(*local, origin)
    assert lat == pytest.approx(float(point[0]), abs=1e-10)
    assert math.remainder(lon - float(point[1]), 360.0) == pytest.approx(0.0, abs=1e-10 / max(1e-3, math.cos(
        math.radians(origin[0]))))
    assert alt == pytest.approx(float(point[2]), abs=1e-6)


def test_origin_maps_to_zero():
    origin = (47.3977, 8.5456, 488.0)
    assert frames.local_from_geodetic(*origin, origin) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert frames.geodetic_from_local(0.0, 0.0, 0.0, origin) == pytest.approx(origin, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(origins)
def test_one_metre_north_raises_latitude(origin):
    lat0, lon0, alt0 = origin
    lat, lon, alt = frames.geodetic_from_local(0.0, 1.0, 0.0, origin)
    dlat = lat - lat0
    assert dlat > 0.0  # North is +latitude
    # pymap3d's meridian radius of curvature M: 1 m North is 1 / (M + h) radians of latitude
    expected = math.degrees(1.0 / (pymap3d.meridian(lat0, deg=True) + alt0))
    assert dlat == pytest.approx(expected, rel=1e-3)
    # about 1 / 111320 degree (a meridian degree is 110.57 km at the equator, 111.69 km at the poles)
    assert dlat == pytest.approx(1.0 / 111_320.0, rel=1e-2)
    assert abs(math.remainder(lon - lon0, 360.0)) < 1e-9
    assert abs(alt - alt0) < 1e-6


@settings(max_examples=200, deadline=None)
@given(st.tuples(st.floats(-80.0, 80.0), st.floats(-180.0, 180.0), st.floats(-100.0, 3000.0)))
def test_one_metre_east_raises_longitude(origin):
    lat0, lon0, alt0 = origin
    lat, lon, alt = frames.geodetic_from_local(1.0, 0.0, 0.0, origin)
    dlon = math.remainder(lon - lon0, 360.0)
    assert dlon > 0.0  # East is +longitude
    radius = pymap3d.parallel(lat0, deg=True) + alt0 * math.cos(math.radians(lat0))
    assert dlon == pytest.approx(math.degrees(1.0 / radius), rel=1e-3)
    assert abs(lat - lat0) < 1e-9


def test_one_metre_up_raises_altitude():
    origin = (-33.9, 151.2, 10.0)
    lat, lon, alt = frames.geodetic_from_local(0.0, 0.0, 1.0, origin)
    assert alt == pytest.approx(11.0, abs=1e-6)
    assert (lat, lon) == pytest.approx(origin[:2], abs=1e-10)


# ---- the model's frames -----------------------------------------------------------------------------------------

P = VesselParams()
FP = FleetParams([P])


def step1(state, F: float, T: float, dt: float = 0.05, params: VesselParams = P) -> np.ndarray:
    fp = FP if params is P else FleetParams([params])
    return rk4_step(np.array([state], dtype=float), np.array([F]), np.array([T]), fp, dt)[0]


@given(st.floats(0.1, 10.0))
def test_heading_north_with_positive_surge_moves_north(u):
    s = step1([0.0, 0.0, PI / 2, u, 0.0, 0.0], F=P.d11 * u, T=0.0, dt=0.1)
    assert s[1] == pytest.approx(0.1 * u, rel=1e-9)   # +y (North)
    assert abs(s[0]) < 1e-12                          # no East motion
    assert s[2] == PI / 2


@given(st.floats(0.1, 10.0))
def test_heading_east_with_positive_surge_moves_east(u):
    s = step1([0.0, 0.0, 0.0, u, 0.0, 0.0], F=P.d11 * u, T=0.0, dt=0.1)
    assert s[0] == pytest.approx(0.1 * u, rel=1e-9)
    assert abs(s[1]) < 1e-12


@given(small_angles, st.floats(0.1, 5.0), st.floats(-5.0, 5.0))
def test_positive_sway_is_to_the_left(theta, u, v):
    """v > 0 is sway to the left of the heading (body FLU)."""
    s = step1([0.0, 0.0, theta, u, v, 0.0], F=0.0, T=0.0, dt=1e-4)
    left = (-math.sin(theta), math.cos(theta))
    lateral = s[0] * left[0] + s[1] * left[1]
    assert lateral == pytest.approx(1e-4 * v, rel=1e-3, abs=1e-12)


@given(small_angles, st.floats(1.0, 500.0))
def test_positive_torque_turns_counter_clockwise(theta, T):
    state = [0.0, 0.0, theta, 0.0, 0.0, 0.0]
    s = state
    for _ in range(10):
        s = step1(s, F=0.0, T=T, dt=0.05)
    assert s[5] > 0.0            # r > 0
    assert s[2] > theta          # theta increases: CCW


def test_ccw_turn_heading_east_curves_north():
    s = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0]
    for _ in range(40):
        s = step1(s, F=P.d11 * 2.0, T=200.0, dt=0.05)
    assert s[2] > 0.0 and s[1] > 0.0   # heading turned toward North and the boat went left (North)
    # and in MAVLink terms the yaw decreased from pi/2 (East) toward 0 (North)
    assert frames.yaw_from_theta(s[2]) < PI / 2


vessels = st.builds(VesselParams, *(st.floats(10.0, 1000.0) for _ in range(3)),
                    *(st.floats(1.0, 300.0) for _ in range(3)))
states = st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-10.0, 10.0),
                   st.floats(-10.0, 10.0), st.floats(-5.0, 5.0), st.floats(-2.0, 2.0))
forces = st.tuples(st.floats(-2000.0, 2000.0), st.floats(-500.0, 500.0))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(vessels, states, forces), min_size=2, max_size=6), st.floats(1e-3, 0.2))
def test_vectorised_step_keeps_the_boats_apart(boats, dt):
    """Each row of the fleet step is that boat stepped alone with its own parameters and forces, bit for
    bit: nothing of one boat (its mass, its force, its state) leaks into another's row."""
    params = [b[0] for b in boats]
    state = np.array([b[1] for b in boats], dtype=float)
    F = np.array([b[2][0] for b in boats])
    T = np.array([b[2][1] for b in boats])
    out = rk4_step(state, F, T, FleetParams(params), dt)
    assert out.shape == state.shape
    for k, (p, s, (f, t)) in enumerate(boats):
        alone = rk4_step(np.array([s], dtype=float), np.array([f]), np.array([t]), FleetParams([p]), dt)[0]
        np.testing.assert_array_equal(out[k], alone)


def _exact_surge_and_yaw(t: float, theta0: float, u0: float, r0: float, F: float, T: float):
    """Eq. 1 solved in closed form for two motions that do not couple: straight surge (v = r = 0: u' =
    (F - d11 u) / m11) and turning on the spot (u = v = 0: r' = (T - d33 r) / m33)."""
    a, b = P.d11 / P.m11, P.d33 / P.m33
    u_inf, r_inf = F / P.d11, T / P.d33
    u = u_inf + (u0 - u_inf) * math.exp(-a * t)
    s = u_inf * t + (u0 - u_inf) * (1 - math.exp(-a * t)) / a          # distance run
    r = r_inf + (r0 - r_inf) * math.exp(-b * t)
    theta = theta0 + r_inf * t + (r0 - r_inf) * (1 - math.exp(-b * t)) / b
    return (s * math.cos(theta0), s * math.sin(theta0), theta0, u, 0.0, 0.0), (0.0, 0.0, theta, 0.0, 0.0, r)


@pytest.mark.parametrize("motion", [0, 1], ids=["surge", "yaw"])
def test_rk4_converges_at_fourth_order_to_the_exact_solution(motion):
    """Against the closed-form solution, halving the step divides the error at t = 4 s by 2^4 = 16 (to 10 %:
    the next term of the error expansion is O(h) smaller; measured 16.5 and 16.9 at these steps). A wrong stage or weight makes the
    scheme first or second order (ratio 2 or 4) or leaves an O(1) error."""
    theta0, u0, r0, F, T = 0.7, 0.5, -0.3, 300.0, 60.0
    start = [[0.0, 0.0, theta0, u0, 0.0, 0.0], [0.0, 0.0, theta0, 0.0, 0.0, r0]][motion]
    forces = [(F, 0.0), (0.0, T)][motion]
    exact = np.array(_exact_surge_and_yaw(4.0, theta0, u0, r0, F, T)[motion])
    errors = []
    for h in (0.2, 0.1):
        x = np.array([start])
        for _ in range(int(round(4.0 / h))):
            x = rk4_step(x, np.array([forces[0]]), np.array([forces[1]]), FP, h)
        errors.append(np.linalg.norm(x[0] - exact))
    assert errors[1] < 1e-5
    assert 16 * 0.9 < errors[0] / errors[1] < 16 * 1.1, errors


def test_vectorised_step_does_not_modify_its_input():
    state = np.array([[1.0, 2.0, 0.3, 1.0, 0.1, 0.05]])
    before = state.copy()
    rk4_step(state, np.array([10.0]), np.array([1.0]), FP, 0.05)
    np.testing.assert_array_equal(state, before)
