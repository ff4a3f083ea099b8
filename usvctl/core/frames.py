"""Frames and angles: the core's ENU plane and body FLU against MAVLink's NED and body FRD.

Core: x East, y North, heading theta counter-clockwise from East; body u forward, v left, r CCW.
MAVLink / ArduPilot: x North, y East, z Down, yaw clockwise from North; body forward, right, down.
Geodetic <-> local plane goes through pymap3d (WGS84), never by hand.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """The angle in [-pi, pi); the one helper every heading difference goes through."""
    r = (angle + math.pi) % TWO_PI
    return (0.0 if r >= TWO_PI else r) - math.pi  # r can round up to 2 pi for inputs just below -pi


def wrap_2pi(angle: float) -> float:
    """The angle in [0, 2 pi)."""
    r = angle % TWO_PI
    return 0.0 if r >= TWO_PI else r


def offset_point(x: float, y: float, theta: float, d: float) -> tuple[float, float]:
    """The point p at offset d ahead of the centre of mass (x, y) along the heading theta: the point every
    law of the seed controls (p = c + d e(theta))."""
    return x + d * math.cos(theta), y + d * math.sin(theta)


def yaw_from_theta(theta: float) -> float:
    """NED yaw (clockwise from North, wrapped to [-pi, pi)) of a core heading theta (CCW from East)."""
    return wrap_pi(math.pi / 2.0 - theta)


def theta_from_yaw(yaw: float) -> float:
    """Core heading theta (CCW from East, wrapped to [-pi, pi)) of a NED yaw (clockwise from North)."""
    return wrap_pi(math.pi / 2.0 - yaw)


def ned_from_enu(east: float, north: float, up: float = 0.0) -> tuple[float, float, float]:
    """(north, east, down) of an ENU vector."""
    return north, east, -up


def enu_from_ned(north: float, east: float, down: float = 0.0) -> tuple[float, float, float]:
    """(east, north, up) of a NED vector."""
    return east, north, -down


def frd_from_flu(forward: float, left: float, up: float = 0.0) -> tuple[float, float, float]:
    """(forward, right, down) of a body FLU vector; also maps yaw rates: r_FRD = -r_FLU."""
    return forward, -left, -up


def flu_from_frd(forward: float, right: float, down: float = 0.0) -> tuple[float, float, float]:
    """(forward, left, up) of a body FRD vector."""
    return forward, -right, -down


def body_velocity(theta: float, vx: float, vy: float) -> tuple[float, float]:
    """(u forward, v left) in the body frame at heading theta of a world (east, north) velocity."""
    c, s = math.cos(theta), math.sin(theta)
    return c * vx + s * vy, -s * vx + c * vy


def core_from_nav(yaw: float, vn: float, ve: float, yawspeed: float) -> tuple[float, float, float, float]:
    """(theta, vx, vy, r) of the core from what an ArduPilot autopilot reports (ATTITUDE yaw and yawspeed,
    GLOBAL_POSITION_INT velocity): heading CCW from East, ground velocity (east, north), yaw rate CCW.
    The one MAVLink-to-core conversion: the daemon, the relay and (inverted) the SITL use it."""
    east, north, _ = enu_from_ned(vn, ve, 0.0)
    _, _, r = flu_from_frd(0.0, 0.0, yawspeed)   # a rate about the down axis is minus the rate about up
    return theta_from_yaw(yaw), east, north, r


def nav_from_core(theta: float, vx: float, vy: float, r: float) -> tuple[float, float, float, float]:
    """(yaw, vn, ve, yawspeed) as an autopilot reports them, of a core heading, ground velocity and yaw rate:
    the inverse of ``core_from_nav``."""
    vn, ve, _ = ned_from_enu(vx, vy, 0.0)
    _, _, yawspeed = frd_from_flu(0.0, 0.0, r)
    return yaw_from_theta(theta), vn, ve, yawspeed


def local_from_geodetic(lat_deg: float, lon_deg: float, alt_m: float,
                        origin: tuple[float, float, float]) -> tuple[float, float, float]:
    """ENU (east, north, up) in metres of a WGS84 point relative to origin (lat, lon, alt), by pymap3d."""
    import pymap3d  # imported on first use: the core's hot paths need only the plane

    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, *origin)
    return float(e), float(n), float(u)


def geodetic_from_local(east: float, north: float, up: float,
                        origin: tuple[float, float, float]) -> tuple[float, float, float]:
    """WGS84 (lat deg, lon deg, alt m) of a local ENU point relative to origin (lat, lon, alt), by pymap3d."""
    import pymap3d

    lat, lon, alt = pymap3d.enu2geodetic(east, north, up, *origin)
    return float(lat), float(lon), float(alt)
