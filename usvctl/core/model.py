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
world-frame forces turned into the body frame and added to the right-hand sides.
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
        # Eq. 1 divided through by the inertias, the coefficients the vectorised step uses
        self.a_u, self.b_u = self.m22 / self.m11, self.d11 / self.m11      # u' = F/m11 + a_u v r - b_u u
        self.a_v, self.b_v = self.m11 / self.m22, self.d22 / self.m22      # v' = Fy/m22 - a_v u r - b_v v
        self.a_r, self.b_r = (self.m22 - self.m11) / self.m33, self.d33 / self.m33   # r' = T/m33 - a_r u v - b_r r
        # the same coefficients per boat as Python floats (the very values of the arrays above), for the
        # scalar path of ``rk4_step``
        self.rows = list(zip(*(a.tolist() for a in (self.inv_m11, self.inv_m22, self.inv_m33, self.a_u, self.b_u,
                                                   self.a_v, self.b_v, self.a_r, self.b_r))))


def body_accelerations(p: VesselParams, u: float, v: float, r: float, F: float, T: float, Y: float = 0.0
                       ) -> tuple[float, float, float]:
    """Eq. 1 solved for (u', v', r') for one vessel (scalar path); Y: a sway force besides."""
    du = (F + p.m22 * v * r - p.d11 * u) / p.m11
    dv = (Y - p.m11 * u * r - p.d22 * v) / p.m22
    dr = (T - (p.m22 - p.m11) * u * v - p.d33 * r) / p.m33
    return du, dv, dr


def world_accelerations(p: VesselParams, theta: float, u: float, v: float, r: float, F: float, T: float,
                        Y: float = 0.0) -> tuple[float, float, float]:
    """(x'', y'', theta'') of the centre of mass for inputs F, T: the corrected seed Eq. 2-3.

    The printed Eq. 2 divides the y equation by m22; differentiating the kinematics of Eq. 1 gives
    a = R(theta) [u' - v r, v' + u r] with F entering only the forward component, through 1/m11.
    """
    du, dv, dr = body_accelerations(p, u, v, r, F, T, Y)
    a_fwd = du - v * r
    a_left = dv + u * r
    c, s = math.cos(theta), math.sin(theta)
    return c * a_fwd - s * a_left, s * a_fwd + c * a_left, dr


def derivatives(state: np.ndarray, F: np.ndarray, T: np.ndarray, fp: FleetParams,
                current: np.ndarray | None = None, wind_en: np.ndarray | None = None,
                sway: np.ndarray | None = None) -> np.ndarray:
    """Time derivative of a fleet state (N, 6) under Eq. 1, vectorised over the N boats.

    ``current`` is a world-frame (2,) or (N, 2) water velocity (it adds to the kinematics only: u, v are
    through the water); ``wind_en`` a world-frame (2,) or (N, 2) force [N] on each hull, turned into the body
    frame at the state's heading (it adds to the surge and sway equations); ``sway`` an (N,) body-frame
    sway force [N] (F and T carry the surge force and the yaw moment).
    """
    x_t = state.T
    theta, u, v, r = x_t[THETA], x_t[U], x_t[V], x_t[R]
    c, s = np.cos(theta), np.sin(theta)
    out = np.empty_like(state)
    o = out.T
    o[X] = u * c - v * s
    o[Y] = u * s + v * c
    o[THETA] = r
    fx = F * fp.inv_m11
    if wind_en is not None:
        w = np.asarray(wind_en, dtype=float).reshape(-1, 2)
        fx = fx + (w[:, 0] * c + w[:, 1] * s) * fp.inv_m11
        o[V] = (-w[:, 0] * s + w[:, 1] * c) * fp.inv_m22 - fp.a_v * u * r - fp.b_v * v
    else:
        o[V] = -(fp.a_v * u * r + fp.b_v * v)
    if sway is not None:
        o[V] += sway * fp.inv_m22
    o[U] = fx + fp.a_u * v * r - fp.b_u * u
    o[R] = T * fp.inv_m33 - fp.a_r * u * v - fp.b_r * r
    if current is not None:
        cur = np.asarray(current, dtype=float).reshape(-1, 2)
        o[X] += cur[:, 0]
        o[Y] += cur[:, 1]
    return out


def rk4(f, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of x' = f(t, x): the one integrator of the project
    (the plant with forces held, and the closed loop with the controllers evaluated at every stage)."""
    h = 0.5 * dt
    k = f(t, x)
    acc = k.copy()
    k = f(t + h, x + h * k)
    acc += 2.0 * k
    k = f(t + h, x + h * k)
    acc += 2.0 * k
    k = f(t + dt, x + dt * k)
    acc += k
    return x + (dt / 6.0) * acc


# Up to this many boats ``rk4_step`` takes the scalar path: numpy's cost per call (about 1 us a ufunc,
# some 50 of them per derivative) dwarfs the arithmetic of a few boats, while pure-Python floats cost per
# boat (measured on a loaded 2-core host: scalar 18 us for 1 boat, 34 us for 6, 98 us for 16; vectorised
# 140-200 us flat up to some 30 boats)
SCALAR_MAX_N = 16


def rk4_step(state: np.ndarray, F: np.ndarray, T: np.ndarray, fp: FleetParams, dt: float,
             current: np.ndarray | None = None, wind_en: np.ndarray | None = None,
             sway: np.ndarray | None = None) -> np.ndarray:
    """``rk4`` of Eq. 1 over dt with F, T (and the other forces) held (zero-order hold).

    A fleet of at most ``SCALAR_MAX_N`` boats (a daemon's one boat, its estimator, ``usvctl sim`` of a
    few) goes through ``rk4_step_scalar``, the same arithmetic on Python floats; larger fleets through the
    vectorised ``derivatives``."""
    if fp.n <= SCALAR_MAX_N:
        try:
            return rk4_step_scalar(state, F, T, fp, dt, current, wind_en, sway)
        except ValueError:   # math.cos of an infinity (a diverged hull): numpy makes it NaN, as before
            pass
    return rk4_step_vectorised(state, F, T, fp, dt, current, wind_en, sway)


def rk4_step_vectorised(state: np.ndarray, F: np.ndarray, T: np.ndarray, fp: FleetParams, dt: float,
                        current: np.ndarray | None = None, wind_en: np.ndarray | None = None,
                        sway: np.ndarray | None = None) -> np.ndarray:
    """``rk4`` of the vectorised ``derivatives`` (the general path of ``rk4_step``)."""
    return rk4(lambda _t, x: derivatives(x, F, T, fp, current, wind_en, sway), 0.0, state, dt)


def _per_boat(value, n: int) -> list:
    """A world (2,) or (N, 2) vector as N (east, north) float pairs; None stays None."""
    if value is None:
        return None
    a = np.asarray(value, dtype=float).reshape(-1, 2)
    pairs = a.tolist()
    return pairs * n if len(pairs) == 1 else pairs


def rk4_step_scalar(state: np.ndarray, F: np.ndarray, T: np.ndarray, fp: FleetParams, dt: float,
                    current: np.ndarray | None = None, wind_en: np.ndarray | None = None,
                    sway: np.ndarray | None = None) -> np.ndarray:
    """``rk4_step`` boat by boat on Python floats: why it exists is numpy's call overhead on small fleets
    (``derivatives`` costs ~24 us for one boat, almost all of it per-call overhead).

    It is the vectorised path's arithmetic operation for operation (seed Eq. 1 divided through by the
    inertias, ``FleetParams``' coefficients, the same association order, RK4's stages summed in the same
    order), so on IEEE doubles it gives the same bits wherever math.cos / math.sin agree with numpy's
    (they do on this project's hosts; tests/test_model_fast_path.py checks 1e-12 relative everywhere). x
    and y are not needed by the derivative, so the stages skip them. Raises ValueError (math.cos of an
    infinity) for a diverged hull: the caller then takes the vectorised path, which makes it NaN."""
    cos, sin = math.cos, math.sin
    n = fp.n
    rows = np.asarray(state, dtype=float).reshape(n, 6).tolist()
    Fs = np.asarray(F, dtype=float).reshape(n).tolist()
    Ts = np.asarray(T, dtype=float).reshape(n).tolist()
    curs = _per_boat(current, n)
    winds = _per_boat(wind_en, n)
    sways = None if sway is None else np.asarray(sway, dtype=float).reshape(n).tolist()
    h = 0.5 * dt
    d6 = dt / 6.0
    out = []
    for k in range(n):
        x, y, th, u, v, r = rows[k]
        f, t = Fs[k], Ts[k]
        inv_m11, inv_m22, inv_m33, a_u, b_u, a_v, b_v, a_r, b_r = fp.rows[k]
        cx, cy = curs[k] if curs is not None else (0.0, 0.0)
        wx, wy = winds[k] if winds is not None else (0.0, 0.0)
        sw = sways[k] * inv_m22 if sways is not None else 0.0
        sth, su, sv, sr = th, u, v, r        # the stage's state
        for stage in range(4):
            # seed Eq. 1 (see ``derivatives``, same operations in the same order)
            c, s = cos(sth), sin(sth)
            dx = su * c - sv * s
            dy = su * s + sv * c
            fx = f * inv_m11
            if winds is not None:
                fx = fx + (wx * c + wy * s) * inv_m11
                dv = (-wx * s + wy * c) * inv_m22 - a_v * su * sr - b_v * sv
            else:
                dv = -(a_v * su * sr + b_v * sv)
            if sways is not None:
                dv += sw
            du = fx + a_u * sv * sr - b_u * su
            dr = t * inv_m33 - a_r * su * sv - b_r * sr
            if curs is not None:
                dx += cx
                dy += cy
            dth = sr
            if stage == 0:
                ax, ay, ath, au, av, ar = dx, dy, dth, du, dv, dr
            elif stage == 3:
                ax += dx
                ay += dy
                ath += dth
                au += du
                av += dv
                ar += dr
                break
            else:
                ax += 2.0 * dx
                ay += 2.0 * dy
                ath += 2.0 * dth
                au += 2.0 * du
                av += 2.0 * dv
                ar += 2.0 * dr
            g = dt if stage == 2 else h
            sth, su, sv, sr = th + g * dth, u + g * du, v + g * dv, r + g * dr
        out.append((x + d6 * ax, y + d6 * ay, th + d6 * ath, u + d6 * au, v + d6 * av, r + d6 * ar))
    return np.array(out, dtype=float).reshape(n, 6)
