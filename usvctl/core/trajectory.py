"""Leader paths P(t) in the core's ENU plane with analytic first, second and third time derivatives.

The third derivative gives the heading acceleration of a virtual leader whose heading is tangent to its
path (theta = atan2(P'), as seed Eq. 15 assumes), which the l-psi law of its followers feeds forward.

Kinds (``kind`` in YAML):
- ``line``: start (x, y), heading_deg, speed;
- ``circle``: center, radius, speed (> 0 counter-clockwise, < 0 clockwise), phase_deg (where it starts);
- ``parabola``: vertex, axis_deg (direction of travel at the vertex), curvature c, speed along the axis,
  t_vertex (when it passes the vertex): along-axis s = speed (t - t_vertex), across = c s^2;
- ``half_sine``: start, axis_deg, amplitude, length, speed along the axis; a straight tangent line
  after the arch (curvature is zero at both ends, so the join is C2);
- ``polyline``: waypoints, speed: a natural cubic spline through the waypoints, parametrised by chord
  length and traversed at that nominal speed (C2, with a piecewise constant third derivative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class PathPoint(NamedTuple):
    """P(t) and its derivatives; heading data for a vehicle whose heading is tangent to the path."""

    x: float
    y: float
    vx: float
    vy: float
    ax: float
    ay: float
    jx: float
    jy: float

    def heading(self) -> tuple[float, float, float]:
        """(theta, theta', theta'') of the path tangent, from P', P'', P'''."""
        s2 = self.vx * self.vx + self.vy * self.vy
        theta = math.atan2(self.vy, self.vx)
        if s2 == 0.0:
            return theta, 0.0, 0.0
        cross_va = self.vx * self.ay - self.vy * self.ax
        cross_vj = self.vx * self.jy - self.vy * self.jx
        dot_va = self.vx * self.ax + self.vy * self.ay
        omega = cross_va / s2
        return theta, omega, cross_vj / s2 - 2.0 * cross_va * dot_va / (s2 * s2)


class Trajectory:
    """A path with ``at(t) -> PathPoint``."""

    def at(self, t: float) -> PathPoint:  # pragma: no cover - interface
        raise NotImplementedError


def _rotate(ax_c: float, ax_s: float, a: float, b: float) -> tuple[float, float]:
    """World vector of (along, across) components in a frame rotated by the axis angle."""
    return ax_c * a - ax_s * b, ax_s * a + ax_c * b


def _axis(deg: float) -> tuple[float, float]:
    """cos and sin of an axis given in degrees."""
    return math.cos(math.radians(deg)), math.sin(math.radians(deg))


@dataclass(frozen=True)
class Line(Trajectory):
    start: tuple[float, float]
    heading_deg: float
    speed: float

    def at(self, t: float) -> PathPoint:
        c, s = _axis(self.heading_deg)
        return PathPoint(self.start[0] + self.speed * t * c, self.start[1] + self.speed * t * s,
                         self.speed * c, self.speed * s, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Circle(Trajectory):
    center: tuple[float, float]
    radius: float
    speed: float
    phase_deg: float = 0.0

    def at(self, t: float) -> PathPoint:
        w = self.speed / self.radius
        ph = math.radians(self.phase_deg) + w * t
        c, s = math.cos(ph), math.sin(ph)
        R = self.radius
        return PathPoint(self.center[0] + R * c, self.center[1] + R * s,
                         -R * w * s, R * w * c, -R * w * w * c, -R * w * w * s,
                         R * w ** 3 * s, -R * w ** 3 * c)


@dataclass(frozen=True)
class Parabola(Trajectory):
    vertex: tuple[float, float]
    axis_deg: float
    curvature: float
    speed: float
    t_vertex: float = 0.0

    def at(self, t: float) -> PathPoint:
        c, s = _axis(self.axis_deg)
        v, k = self.speed, self.curvature
        a = v * (t - self.t_vertex)
        pos = _rotate(c, s, a, k * a * a)
        vel = _rotate(c, s, v, 2.0 * k * a * v)
        acc = _rotate(c, s, 0.0, 2.0 * k * v * v)
        return PathPoint(self.vertex[0] + pos[0], self.vertex[1] + pos[1], *vel, *acc, 0.0, 0.0)


@dataclass(frozen=True)
class HalfSine(Trajectory):
    start: tuple[float, float]
    axis_deg: float
    amplitude: float
    length: float
    speed: float

    def at(self, t: float) -> PathPoint:
        c, s = _axis(self.axis_deg)
        v, A, k = self.speed, self.amplitude, math.pi / self.length
        a = v * t
        if 0.0 <= a <= self.length:
            across = (A * math.sin(k * a), A * k * v * math.cos(k * a),
                      -A * k * k * v * v * math.sin(k * a), -A * k ** 3 * v ** 3 * math.cos(k * a))
        else:  # tangent line beyond either end (zero curvature at the ends: a C2 join)
            end = 0.0 if a < 0.0 else self.length
            slope = A * k * math.cos(k * end)
            across = (slope * (a - end), slope * v, 0.0, 0.0)
        pos = _rotate(c, s, a, across[0])
        vel = _rotate(c, s, v, across[1])
        acc = _rotate(c, s, 0.0, across[2])
        jerk = _rotate(c, s, 0.0, across[3])
        return PathPoint(self.start[0] + pos[0], self.start[1] + pos[1], *vel, *acc, *jerk)


class Polyline(Trajectory):
    """Natural cubic spline through waypoints, chord-length parametrised, at nominal speed."""

    def __init__(self, waypoints: list[tuple[float, float]], speed: float):
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError("a polyline needs at least two (x, y) waypoints")
        chords = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(chords <= 0):
            raise ValueError("polyline waypoints must be distinct in sequence")
        self.speed = float(speed)
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])
        self.coef = [self._natural_spline(self.knots, pts[:, i]) for i in range(2)]

    @staticmethod
    def _natural_spline(s: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Coefficients (n-1, 4) of y = a + b h + c h^2 + e h^3 on each interval (natural end conditions)."""
        n = len(s)
        h = np.diff(s)
        A = np.zeros((n, n))
        rhs = np.zeros(n)
        A[0, 0] = A[-1, -1] = 1.0
        for i in range(1, n - 1):
            A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            rhs[i] = 3 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
        c = np.linalg.solve(A, rhs)
        b = (y[1:] - y[:-1]) / h - h * (2 * c[:-1] + c[1:]) / 3
        e = (c[1:] - c[:-1]) / (3 * h)
        return np.column_stack([y[:-1], b, c[:-1], e])

    def at(self, t: float) -> PathPoint:
        sigma = self.speed * t
        i = int(np.clip(np.searchsorted(self.knots, sigma, side="right") - 1, 0, len(self.knots) - 2))
        h = sigma - self.knots[i]
        out = []
        v = self.speed
        for co in self.coef:
            a, b, c, e = co[i]
            if sigma > self.knots[-1]:  # continue straight along the end tangent
                hl = self.knots[-1] - self.knots[i]
                end_val = a + b * hl + c * hl * hl + e * hl ** 3
                end_slope = b + 2 * c * hl + 3 * e * hl * hl
                out.append((end_val + end_slope * (sigma - self.knots[-1]), end_slope * v, 0.0, 0.0))
            elif sigma < 0.0:
                out.append((a + b * h, b * v, 0.0, 0.0))
            else:
                out.append((a + b * h + c * h * h + e * h ** 3, (b + 2 * c * h + 3 * e * h * h) * v,
                            (2 * c + 6 * e * h) * v * v, 6 * e * v ** 3))
        (x, vx, ax, jx), (y, vy, ay, jy) = out
        return PathPoint(x, y, vx, vy, ax, ay, jx, jy)


def carried_along(path: Trajectory, state: tuple, t_from: float, t_to: float,
                  current_from: tuple[float, float] = (0.0, 0.0),
                  current_to: tuple[float, float] = (0.0, 0.0)) -> tuple[float, float, float, float, float, float]:
    """A boat's state (x, y, theta, u, v, r; u, v through the water) at ``t_from`` moved rigidly with the
    path's frame to ``t_to``: its place relative to P turned with the path's heading, its heading turned as
    much, its velocity over the ground turned and scaled with the path's speed, and its velocity through the
    water solved again for the turned heading in the current of ``t_to`` (``current_*``: east, north, m/s).
    A boat so carried keeps the geometry it had with the path's point and tangent; r is kept."""
    q0, q1 = path.at(t_from), path.at(t_to)
    turn = q1.heading()[0] - q0.heading()[0]
    c, s = math.cos(turn), math.sin(turn)
    speed0 = math.hypot(q0.vx, q0.vy)
    scale = math.hypot(q1.vx, q1.vy) / speed0 if speed0 > 0.0 else 1.0
    x, y, th, u, v, r = state
    dx, dy = x - q0.x, y - q0.y
    ge = u * math.cos(th) - v * math.sin(th) + current_from[0]
    gn = u * math.sin(th) + v * math.cos(th) + current_from[1]
    we = scale * (c * ge - s * gn) - current_to[0]      # the turned, scaled ground velocity, less the current
    wn = scale * (s * ge + c * gn) - current_to[1]
    th2 = th + turn
    return (q1.x + c * dx - s * dy, q1.y + s * dx + c * dy, th2,
            math.cos(th2) * we + math.sin(th2) * wn, -math.sin(th2) * we + math.cos(th2) * wn, r)


def from_config(spec: dict) -> Trajectory:
    """A trajectory from its validated YAML mapping (see the module docstring for the kinds)."""
    kind = spec["kind"]
    if kind == "line":
        return Line(tuple(spec["start"]), spec.get("heading_deg", 0.0), spec["speed"])
    if kind == "circle":
        return Circle(tuple(spec["center"]), spec["radius"], spec["speed"], spec.get("phase_deg", 0.0))
    if kind == "parabola":
        return Parabola(tuple(spec["vertex"]), spec.get("axis_deg", 0.0), spec["curvature"], spec["speed"],
                        spec.get("t_vertex", 0.0))
    if kind == "half_sine":
        return HalfSine(tuple(spec["start"]), spec.get("axis_deg", 0.0), spec["amplitude"], spec["length"],
                        spec["speed"])
    if kind == "polyline":
        return Polyline([tuple(w) for w in spec["waypoints"]], spec["speed"])
    raise ValueError(f"unknown trajectory kind {kind!r}")
