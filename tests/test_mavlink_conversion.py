"""The MAVLink-to-core conversion (usvctl.core.frames core_from_nav / nav_from_core / body_velocity, positions
by pymap3d) and the path the daemon and the relay really use: SITL encoder -> bytes -> pymavlink parser ->
``AutopilotLink._take`` -> ``Telemetry.measurement`` / ``relayed_state``.

Proves: a starboard turn (yawspeed > 0, NED) is r < 0 in the core; port is +v; the body velocity of any
(yaw, forward, right) comes back as (u, v) = (forward, -right); the round trips are identities; and the
measurement equals the state the SITL encoded to the wire's quanta. Each property is shown to catch a
flipped r, a flipped v and a swapped (vn, ve), in either direction (the MUTANTS at the end).
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import usvctl.adapters.mavlink as mavlink_adapter
import usvctl.core.controller as controller
import usvctl.service.relay as relay
from sitl import telemetry
from sitl.geo import Geodetic
from sitl.mav import new_encoder
from usvctl.adapters.mavlink import AutopilotLink, Telemetry
from usvctl.core import frames
from usvctl.core.frames import TWO_PI

PI = math.pi
EPS = 2.0 ** -52
F32_REL = 2.0 ** -24          # round-to-nearest float32: |x32 - x| <= |x| 2^-24
SYSID = 7

angles = st.floats(-50.0, 50.0, allow_nan=False)
yaws = st.floats(-PI, PI, exclude_max=True)
speeds = st.floats(-8.0, 8.0, allow_nan=False)
rates = st.floats(-3.0, 3.0, allow_nan=False)
positive = st.floats(1e-3, 8.0)


def angle_distance(a: float, b: float) -> float:
    return abs(math.remainder(a - b, TWO_PI))


def angle_tol(*values: float) -> float:
    """Rounding of wrap_pi(pi/2 - x): a few ulps of the largest magnitude involved."""
    return 8 * EPS * max([PI] + [abs(v) for v in values])


# ---- properties of the conversion (each looks the functions up at call time, so a mutant is seen) ----------

def check_starboard_turn_is_negative_r(yaw: float, yawspeed: float) -> None:
    """yawspeed > 0 about NED down is a clockwise (starboard) turn seen from above: r < 0 in the core."""
    assert yawspeed > 0.0
    *_, r = frames.core_from_nav(yaw, 0.0, 0.0, yawspeed)
    assert r < 0.0 and r == -yawspeed, (yaw, yawspeed, r)


def check_ccw_turn_is_negative_yawspeed(theta: float, r: float) -> None:
    """The inverse direction: r > 0 (counter-clockwise) is reported as yawspeed < 0."""
    assert r > 0.0
    *_, yawspeed = frames.nav_from_core(theta, 0.0, 0.0, r)
    assert yawspeed < 0.0 and yawspeed == -r, (theta, r, yawspeed)


def check_north_moving_west_is_port_sway(speed: float) -> None:
    """Heading North (yaw 0) and moving West over the ground: the boat slides to its left, v = +speed, u = 0."""
    theta, vx, vy, _ = frames.core_from_nav(0.0, 0.0, -speed, 0.0)
    u, v = frames.body_velocity(theta, vx, vy)
    assert v == pytest.approx(speed, rel=4 * EPS), (speed, u, v)
    assert abs(u) <= 4 * EPS * speed, (speed, u, v)   # cos(pi/2) is 6e-17, not 0


def check_east_moving_east_is_surge(speed: float) -> None:
    """Heading East (yaw pi/2) and moving East: u = +speed, v = 0 exactly (theta is exactly 0)."""
    theta, vx, vy, _ = frames.core_from_nav(PI / 2, 0.0, speed, 0.0)
    assert theta == 0.0 and (vx, vy) == (speed, 0.0)
    assert frames.body_velocity(theta, vx, vy) == (speed, 0.0)
    yaw, vn, ve, _ = frames.nav_from_core(0.0, speed, 0.0, 0.0)
    assert yaw == pytest.approx(PI / 2, abs=4 * EPS) and (vn, ve) == (0.0, speed)


def check_body_velocity_of_any_heading(yaw: float, fwd: float, right: float) -> None:
    """A boat at yaw (NED) with body FRD velocity (fwd, right) moves over the ground at
    vn = fwd cos(yaw) - right sin(yaw), ve = fwd sin(yaw) + right cos(yaw) (the FRD -> NED rotation, written
    here from its definition); in the core that is u = fwd, v = -right (left = -right). Rounding: theta is
    pi/2 - yaw to a few ulps of pi, which turns the velocity by that angle: 16 eps (1 + |fwd| + |right|)."""
    c, s = math.cos(yaw), math.sin(yaw)
    vn, ve = fwd * c - right * s, fwd * s + right * c
    theta, vx, vy, _ = frames.core_from_nav(yaw, vn, ve, 0.0)
    u, v = frames.body_velocity(theta, vx, vy)
    tol = 16 * EPS * (1.0 + abs(fwd) + abs(right))
    assert abs(u - fwd) <= tol and abs(v + right) <= tol, (yaw, fwd, right, u, v)
    # and the heading: the unit vector e(theta) in (east, north) is (sin yaw, cos yaw)
    assert abs(math.cos(theta) - s) <= tol and abs(math.sin(theta) - c) <= tol, (yaw, theta)


def check_core_nav_core(theta: float, vx: float, vy: float, r: float) -> None:
    back = frames.core_from_nav(*frames.nav_from_core(theta, vx, vy, r))
    assert angle_distance(back[0], theta) <= angle_tol(theta), (theta, back)
    assert -PI <= back[0] < PI
    assert back[1:] == (vx, vy, r), ((vx, vy, r), back)


def check_nav_core_nav(yaw: float, vn: float, ve: float, yawspeed: float) -> None:
    back = frames.nav_from_core(*frames.core_from_nav(yaw, vn, ve, yawspeed))
    assert angle_distance(back[0], yaw) <= angle_tol(yaw), (yaw, back)
    assert back[1:] == (vn, ve, yawspeed), ((vn, ve, yawspeed), back)


@given(yaws, positive)
def test_starboard_turn_in_ned_is_negative_r(yaw, yawspeed):
    check_starboard_turn_is_negative_r(yaw, yawspeed)


@given(angles, positive)
def test_ccw_turn_in_core_is_negative_yawspeed(theta, r):
    check_ccw_turn_is_negative_yawspeed(theta, r)


@given(positive)
def test_heading_north_moving_west_has_positive_sway(speed):
    check_north_moving_west_is_port_sway(speed)


@given(positive)
def test_heading_east_moving_east_is_pure_surge(speed):
    check_east_moving_east_is_surge(speed)


@given(yaws, speeds, speeds)
def test_body_velocity_of_any_heading(yaw, fwd, right):
    check_body_velocity_of_any_heading(yaw, fwd, right)


@given(angles, speeds, speeds, rates)
def test_core_nav_core_is_identity(theta, vx, vy, r):
    check_core_nav_core(theta, vx, vy, r)


@given(angles, speeds, speeds, rates)
def test_nav_core_nav_is_identity(yaw, vn, ve, yawspeed):
    check_nav_core_nav(yaw, vn, ve, yawspeed)


# ---- the wire: SITL encoder -> bytes -> parser -> AutopilotLink._take -> Measurement ----------------------

@pytest.fixture(scope="module")
def links():
    """Two links as the daemon and the relay open them (udpin on a free loopback port: a local socket only;
    nothing is sent or received on it, the frames are handed to the link's own parser and ``_take``)."""
    own = AutopilotLink("udpin:127.0.0.1:0", target_system=SYSID)
    other = AutopilotLink("udpin:127.0.0.1:0", adopt="position")
    yield own, other
    own.close()
    other.close()


def encode(origin, pos_en, theta, u, v, r, names=("GLOBAL_POSITION_INT", "ATTITUDE"), now_us=2_345_000):
    """The frames the SITL sends for one boat at this state (sitl.telemetry.build, as sitl.sim.Simulator.tick
    builds them); the ground velocity is R(theta) [u, v] (no current)."""
    c, s = math.cos(theta), math.sin(theta)
    vel = np.array([[u * c - v * s, u * s + v * c]])
    snap = telemetry.Snapshot(now_us, 1_767_225_600_000_000, np.array([pos_en], dtype=float), vel,
                              np.array([theta]), np.array([r]), np.array([pos_en], dtype=float), Geodetic(origin))
    mav, sink = new_encoder(SYSID, 1)
    for name in names:   # ap (the autopilot) is used only by HEARTBEAT, VFR_HUD, RC_CHANNELS...: not these two
        mav.send(telemetry.build(name, mav, snap, 0, None, origin[2], (0, 0)))
    return b"".join(sink.take()), (float(vel[0, 0]), float(vel[0, 1]))


def take(link: AutopilotLink, data: bytes) -> int:
    link.tm = Telemetry()
    link.target_system = SYSID if link.adopt == "boat" else None
    msgs = link.conn.mav.parse_buffer(data)
    return sum(link._take(m) for m in msgs)


def position_tolerance(lat_deg: float, alt: float, dist: float) -> tuple[float, float]:
    """(east, north) error bound [m] of a position sent as lat/lon in 1e-7 deg (rounded: <= 0.5e-7 deg each):
    q_n = 0.5e-7 deg (M + h) north, q_e = 0.5e-7 deg (N + h) cos(lat) east (pymap3d's radii of curvature), each
    also leaking into the other axis by the angle between the point's and the origin's ENU axes (<= dist / R,
    R >= 6.3e6 m, the least radius of curvature of WGS84); plus the SITL's altitude: it simulates the tangent
    plane (up = 0) but reports the origin's altitude, d^2 / (2 R) below the plane's point, whose vertical is
    tilted by d / R: the receiver sees the point d^3 / (2 R^2) closer to the origin (1.5 mm at 5 km); plus
    1e-6 m for pymap3d's round trip and the mm altitude quantum (0.5 mm x dist / R < 1e-6 m)."""
    q = math.radians(0.5e-7)
    q_n = q * (pymap3d.meridian(lat_deg, deg=True) + alt)
    q_e = q * (pymap3d.parallel(lat_deg, deg=True) + alt * math.cos(math.radians(lat_deg)))
    R = 6.3e6
    tilt = dist / R
    drop = dist ** 3 / (2.0 * R * R)
    return q_e + q_n * tilt + drop + 1e-6, q_n + q_e * tilt + drop + 1e-6


VEL_TOL = 0.005 + 1e-12       # cm/s on the wire, rounded: <= 0.5 cm/s per axis (+ the double product's rounding)


def check_wire(links, origin, pos_en, theta, u, v, r) -> None:
    """The Measurement of the real daemon path equals the encoded state to the wire's quanta, and so does the
    relay's bus state; the body velocity (u, v) comes back through frames.body_velocity."""
    own, other = links
    data, (ve, vn) = encode(origin, pos_en, theta, u, v, r)
    assert take(own, data) == 2                      # one position and one attitude sample
    tm = own.tm
    m = tm.measurement(origin)
    dist = math.hypot(*pos_en)
    lat, _, _ = frames.geodetic_from_local(pos_en[0], pos_en[1], 0.0, origin)
    tol_e, tol_n = position_tolerance(lat, origin[2], dist)
    assert abs(m.x - pos_en[0]) <= tol_e and abs(m.y - pos_en[1]) <= tol_n, (m, pos_en, tol_e, tol_n)
    assert abs(m.vx - ve) <= VEL_TOL and abs(m.vy - vn) <= VEL_TOL, (m, ve, vn)
    # ATTITUDE carries float32: yaw and yawspeed are exactly the float32 of what the SITL computed
    yaw = frames.yaw_from_theta(theta)
    assert tm.yaw == float(np.float32(yaw)) and tm.yawspeed == float(np.float32(-r)), (tm, yaw, r)
    assert m.theta == frames.theta_from_yaw(float(np.float32(yaw)))
    assert angle_distance(m.theta, theta) <= PI * F32_REL + angle_tol(theta), (m.theta, theta)
    assert abs(m.r - r) <= abs(r) * F32_REL + 2.0 ** -150, (m.r, r)   # + half the least float32 subnormal
    # body velocity: the velocity error (<= VEL_TOL per axis, a rotation keeps its norm) plus the heading's
    # float32 error times the speed
    bu, bv = frames.body_velocity(m.theta, m.vx, m.vy)
    tol_b = math.sqrt(2.0) * VEL_TOL + (PI * F32_REL + angle_tol(theta)) * math.hypot(u, v)
    assert abs(bu - u) <= tol_b and abs(bv - v) <= tol_b, ((bu, bv), (u, v), tol_b)
    # the relay: the same frames to a link that adopts whoever sends a position, then its bus state
    assert take(other, data) == 2 and other.target_system == SYSID
    ns = relay.relayed_state(9, other.tm, origin, 1.0)
    assert (ns.x, ns.y, ns.theta, ns.vx, ns.vy, ns.omega) == tuple(m) and not ns.accel_valid


origins = st.tuples(st.floats(-80.0, 80.0), st.floats(-179.0, 179.0), st.floats(-50.0, 3000.0))
local = st.tuples(st.floats(-5000.0, 5000.0), st.floats(-5000.0, 5000.0))


@settings(max_examples=150, deadline=None)
@given(origins, local, angles, speeds, speeds, rates)
def test_sitl_wire_to_measurement_round_trip(links, origin, pos_en, theta, u, v, r):
    check_wire(links, origin, pos_en, theta, u, v, r)


def test_relay_heading_falls_back_to_hdg_then_to_the_course(links):
    """A vehicle that sends no ATTITUDE: the relay takes GLOBAL_POSITION_INT's hdg (centidegrees, rounded:
    <= 0.005 deg = 8.7e-5 rad off); with hdg unknown (65535) the direction of the ground velocity
    (atan2(ve, vn) is a yaw, clockwise from North)."""
    _, other = links
    origin, theta, u, v = (47.0, 8.0, 300.0), 2.2, 1.5, 0.3
    data, _ = encode(origin, (10.0, -20.0), theta, u, v, 0.1, names=("GLOBAL_POSITION_INT",))
    assert take(other, data) == 1
    ns = relay.relayed_state(9, other.tm, origin, 1.0)
    assert angle_distance(ns.theta, theta) <= math.radians(0.005) + angle_tol(theta), ns
    assert ns.omega == 0.0
    mav, sink = new_encoder(SYSID, 1)
    mav.send(mav.global_position_int_encode(1000, 470000000, 80000000, 300000, 0, -150, 200, 0, 65535))
    assert take(other, b"".join(sink.take())) == 1
    ns = relay.relayed_state(9, other.tm, origin, 1.0)
    assert (ns.vx, ns.vy) == pytest.approx((2.0, -1.5), abs=1e-12)          # East 2 m/s, North -1.5 m/s
    assert angle_distance(ns.theta, math.atan2(-1.5, 2.0)) <= angle_tol(), ns   # course CCW from East


# ---- the properties can fail: deliberately wrong conversions ---------------------------------------------

def _core_r_flipped(yaw, vn, ve, yawspeed):
    return frames.theta_from_yaw(yaw), ve, vn, yawspeed


def _core_swapped(yaw, vn, ve, yawspeed):
    return frames.theta_from_yaw(yaw), vn, ve, -yawspeed


def _core_east_mirrored(yaw, vn, ve, yawspeed):   # one axis sign wrong: flips the sway of a boat heading North
    return frames.theta_from_yaw(yaw), -ve, vn, -yawspeed


def _nav_r_flipped(theta, vx, vy, r):
    return frames.yaw_from_theta(theta), vy, vx, r


def _nav_swapped(theta, vx, vy, r):
    return frames.yaw_from_theta(theta), vx, vy, -r


def _body_v_flipped(theta, vx, vy):
    c, s = math.cos(theta), math.sin(theta)
    return c * vx + s * vy, s * vx - c * vy


CORE_BINDINGS = [(frames, "core_from_nav"), (mavlink_adapter, "core_from_nav"), (relay, "core_from_nav")]
BODY_BINDINGS = [(frames, "body_velocity"), (controller, "body_velocity")]
MUTANTS = {
    "core r flipped": (CORE_BINDINGS, _core_r_flipped),
    "core vn/ve swapped": (CORE_BINDINGS, _core_swapped),
    "core east mirrored": (CORE_BINDINGS, _core_east_mirrored),
    "nav r flipped": ([(frames, "nav_from_core")], _nav_r_flipped),
    "nav vn/ve swapped": ([(frames, "nav_from_core")], _nav_swapped),
    "body v flipped": (BODY_BINDINGS, _body_v_flipped),
}
WIRE_CASE = ((47.3977, 8.5456, 488.0), (120.0, -340.0), 0.7, 1.2, 0.4, 0.25)
CHECKS = {   # deterministic inputs of each property
    "starboard": lambda links: check_starboard_turn_is_negative_r(0.3, 0.2),
    "ccw": lambda links: check_ccw_turn_is_negative_yawspeed(0.3, 0.2),
    "port": lambda links: check_north_moving_west_is_port_sway(1.3),
    "east": lambda links: check_east_moving_east_is_surge(1.3),
    "body": lambda links: check_body_velocity_of_any_heading(0.4, 1.5, -0.4),
    "core_nav_core": lambda links: check_core_nav_core(0.4, 1.5, -0.4, 0.2),
    "nav_core_nav": lambda links: check_nav_core_nav(0.4, 1.5, -0.4, 0.2),
    "wire": lambda links: check_wire(links, *WIRE_CASE),
}
CAUGHT_BY = [   # (mutant, property that must fail on it)
    ("core r flipped", "starboard"), ("core r flipped", "core_nav_core"), ("core r flipped", "wire"),
    ("core vn/ve swapped", "east"), ("core vn/ve swapped", "body"), ("core vn/ve swapped", "core_nav_core"),
    ("core vn/ve swapped", "wire"),
    ("core east mirrored", "port"), ("core east mirrored", "body"), ("core east mirrored", "wire"),
    ("nav r flipped", "ccw"), ("nav r flipped", "core_nav_core"), ("nav r flipped", "nav_core_nav"),
    ("nav vn/ve swapped", "east"), ("nav vn/ve swapped", "core_nav_core"), ("nav vn/ve swapped", "nav_core_nav"),
    ("body v flipped", "port"), ("body v flipped", "body"), ("body v flipped", "wire"),
]


@pytest.mark.parametrize("check", sorted(CHECKS))
def test_properties_pass_on_their_deterministic_inputs(links, check):
    CHECKS[check](links)


@pytest.mark.parametrize("mutant, check", CAUGHT_BY, ids=[f"{m}-{c}" for m, c in CAUGHT_BY])
def test_property_catches_a_wrong_conversion(links, monkeypatch, mutant, check):
    bindings, wrong = MUTANTS[mutant]
    for module, name in bindings:
        monkeypatch.setattr(module, name, wrong)
    with pytest.raises(AssertionError):
        CHECKS[check](links)
