"""Three-degree-of-freedom surface-vessel model of the seed report (Fahimi 2005, Eq. 1).

Body frame (core convention): u surge forward, v sway to the LEFT, r yaw rate counter-clockwise.
World frame: a local East-North plane, heading theta counter-clockwise from East.

    m11 u' - m22 v r + d11 u = F                                   (Eq. 1, surge)
    m22 v' + m11 u r + d22 v = 0                                   (Eq. 1, sway)
    m33 r' + (m22 - m11) u v + d33 r = T                           (Eq. 1, yaw)
    x' = u cos(theta) - v sin(theta),  y' = u sin(theta) + v cos(theta),  theta' = r

A state is the row ``[x, y, theta, u, v, r]``; a fleet is an array of shape (N, 6). ``u`` and ``v`` are
velocities through the water: a uniform current (world frame) only adds to the kinematics, which is
Fossen's relative-velocity form of Eq. 1 for an irrotational current. External forces (wind) are
body-frame ``[Fx, Fy, Mz]`` added to the right-hand sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

X, Y, THETA, U, V, R = range(6)
STATE_NAMES = ("x", "y", "theta", "u", "v", "r")


@dataclass(frozen=True)
class VesselParams:
    """Inertia (with added mass) and linear damping of Eq. 1; defaults are the seed's Sec. 4 values."""

    m11: float = 200.0
    m22: float = 250.0
    m33: float = 80.0
    d11: float = 70.0
    d22: float = 100.0
    d33: float = 50.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"vessel parameter {f.name} must be a finite number > 0, got {value!r}")


class FleetParams:
    """Per-boat parameters of N vessels as arrays of shape (N,), with the reciprocals the step needs."""

    def __init__(self, params: list[VesselParams] | tuple[VesselParams, ...]):
        if not params:
            raise ValueError("a fleet needs at least one vessel")
        as_array = lambda name: np.array([getattr(p, name) for p in params], dtype=float)  # noqa: E731
        self.n = len(params)
        self.m11, self.m22, self.m33 = as_array("m11"), as_array("m22"), as_array("m33")
        self.d11, self.d22, self.d33 = as_array("d11"), as_array("d22"), as_array("d33")
        self.inv_m11, self.inv_m22, self.inv_m33 = 1 / self.m11, 1 / self.m22, 1 / self.m33


def body_accelerations(p: VesselParams, u: float, v: float, r: float, F: float, T: float) -> tuple[float, float, float]:
    """Eq. 1 solved for (u', v', r') for one vessel (scalar path)."""
    du = (F + p.m22 * v * r - p.d11 * u) / p.m11
    dv = (-p.m11 * u * r - p.d22 * v) / p.m22
    dr = (T - (p.m22 - p.m11) * u * v - p.d33 * r) / p.m33
    return du, dv, dr


def world_accelerations(p: VesselParams, theta: float, u: float, v: float, r: float, F: float, T: float
                        ) -> tuple[float, float, float]:
    """(x'', y'', theta'') of the centre of mass for inputs F, T: the corrected seed Eq. 2-3.

    The printed Eq. 2 divides the y equation by m22; differentiating the kinematics of Eq. 1 gives
    a = R(theta) [u' - v r, v' + u r] with F entering only the forward component, through 1/m11.
    """
    du, dv, dr = body_accelerations(p, u, v, r, F, T)
    a_fwd = du - v * r
    a_left = dv + u * r
    c, s = math.cos(theta), math.sin(theta)
    return c * a_fwd - s * a_left, s * a_fwd + c * a_left, dr


def derivatives(state: np.ndarray, F: np.ndarray, T: np.ndarray, fp: FleetParams,
                current: np.ndarray | None = None, external: np.ndarray | None = None) -> np.ndarray:
    """Time derivative of a fleet state (N, 6) under Eq. 1, vectorised over the N boats.

    ``current`` is a world-frame (2,) or (N, 2) water velocity; ``external`` a body-frame (N, 3) force.
    """
    x_t = state.T
    theta, u, v, r = x_t[THETA], x_t[U], x_t[V], x_t[R]
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty_like(state)
    o = out.T
    o[X] = u * c - v * s
    o[Y] = u * s + v * c
    o[THETA] = r
    fx, fy, mz = (F, 0.0, T) if external is None else (F + external[:, 0], external[:, 1], T + external[:, 2])
    o[U] = (fx + fp.m22 * v * r - fp.d11 * u) * fp.inv_m11
    o[V] = (fy - fp.m11 * u * r - fp.d22 * v) * fp.inv_m22
    o[R] = (mz - (fp.m22 - fp.m11) * u * v - fp.d33 * r) * fp.inv_m33
    if current is not None:
        cur = np.asarray(current, dtype=float).reshape(-1, 2)
        o[X] += cur[:, 0]
        o[Y] += cur[:, 1]
    return out


def rk4_step(state: np.ndarray, F: np.ndarray, T: np.ndarray, fp: FleetParams, dt: float,
             current: np.ndarray | None = None, external: np.ndarray | None = None) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of length dt with F, T held (zero-order hold)."""
    k1 = derivatives(state, F, T, fp, current, external)
    k2 = derivatives(state + (0.5 * dt) * k1, F, T, fp, current, external)
    k3 = derivatives(state + (0.5 * dt) * k2, F, T, fp, current, external)
    k4 = derivatives(state + dt * k3, F, T, fp, current, external)
    return state + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def rk4_step_scalar(p: VesselParams, state, F: float, T: float, dt: float) -> tuple[float, ...]:
    """``rk4_step`` for one vessel on plain floats (F, T held): the fast path of small fleets.

    The same Eq. 1 as ``derivatives``, unrolled, because for a handful of boats numpy's per-call overhead
    costs more than the arithmetic (tests check that both agree).
    """
    x, y, th, u, v, r = state
    m11, m22, m33, d11, d22, d33 = p.m11, p.m22, p.m33, p.d11, p.d22, p.d33
    md = m22 - m11

    def f(th, u, v, r):
        c, s = math.cos(th), math.sin(th)
        return (u * c - v * s, u * s + v * c, r, (F + m22 * v * r - d11 * u) / m11,
                (-m11 * u * r - d22 * v) / m22, (T - md * u * v - d33 * r) / m33)

    h = 0.5 * dt
    a = f(th, u, v, r)
    b = f(th + h * a[2], u + h * a[3], v + h * a[4], r + h * a[5])
    c = f(th + h * b[2], u + h * b[3], v + h * b[4], r + h * b[5])
    d = f(th + dt * c[2], u + dt * c[3], v + dt * c[4], r + dt * c[5])
    w = dt / 6.0
    return (x + w * (a[0] + 2.0 * (b[0] + c[0]) + d[0]), y + w * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
            th + w * (a[2] + 2.0 * (b[2] + c[2]) + d[2]), u + w * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
            v + w * (a[4] + 2.0 * (b[4] + c[4]) + d[4]), r + w * (a[5] + 2.0 * (b[5] + c[5]) + d[5]))
