"""The formation-control laws of the seed report: l-psi (Sec. 3.1), l-l (Sec. 3.3) and point tracking.

All laws act on the point p of the controlled vessel at offset d > 0 ahead of its centre of mass, and
all share one structure (input-output linearisation of seed Eq. 1). Differentiating the kinematics of
Eq. 1 twice gives the acceleration of p in the vessel's body frame as

    a_p = b(u, v, r) + diag(1/m11, d/m33) [F, T]                                              (A)
    b_fwd  = ((m22 - m11) v r - d11 u) / m11 - d r^2
    b_left = ((m22 - m11) u r - d22 v) / m22 - d ((m22 - m11) u v + d33 r) / m33

so each output y (a distance or a view angle to a neighbour) obeys y'' = f(x) + G(x) [F, T] with G
invertible away from the singularities below. The laws pick [F, T] so that every output error follows
Eq. 8 / Eq. 31: e'' + 2 lambda e' + lambda^2 e = 0, using the feed-forward y_d'' of time-varying
desired values. This module derives them from Eq. 1 and does not copy the printed Eq. 2, 10, 11 and
f_2, which contain typos (see ``docs`` of each function). Pure functions: numbers in, numbers out.

Guards (reported in ``LawResult.guard``, never silent):
- ``lpsi_short_range``: l < l_min, where the view angle psi is undefined; the law then tracks the
  desired point of p by Cartesian feedback (the tracking law), which is smooth through l = 0;
- ``ll_singular``: |sin(alpha2 - alpha1)| < sin_min (p collinear with both neighbours); the 2x2 system
  is solved by damped least squares, bounded (gain sqrt(2) / sin_min) and continuous;
- ``non_finite``: any non-finite input or result; the output is F = T = 0 (neutral).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from usvctl.core.frames import wrap_pi
from usvctl.core.model import VesselParams


class Own(NamedTuple):
    """The controlled vessel: core-frame state [x, y, theta, u, v, r]."""

    x: float
    y: float
    theta: float
    u: float
    v: float
    r: float


class Neighbour(NamedTuple):
    """A reference body's centre of mass: position, velocity and acceleration (world), heading and its rates.

    The laws read these by name, so a bus ``NeighbourState`` (same field names) serves as well."""

    x: float
    y: float
    vx: float
    vy: float
    ax: float
    ay: float
    theta: float = 0.0
    omega: float = 0.0
    alpha: float = 0.0


class Drift(NamedTuple):
    """What the water does that Eq. 1 with the boat's model does not say, as the estimator sees it
    (usvctl.core.estimator): the current (world, m/s; u, v of ``Own`` are then through the water) and a
    lumped body-frame force and moment [N, N, N m] (wind, waves, model error). Zero: the seed's laws."""

    cx: float = 0.0
    cy: float = 0.0
    X: float = 0.0
    Y: float = 0.0
    N: float = 0.0


NO_DRIFT = Drift()


class Desired(NamedTuple):
    """A desired output value with its first and second time derivatives (feed-forward)."""

    value: float
    rate: float = 0.0
    accel: float = 0.0


class LawResult(NamedTuple):
    """Forces and what the law saw: outputs y, their errors e and error rates e'."""

    F: float
    T: float
    outputs: tuple[float, float]
    errors: tuple[float, float]
    error_rates: tuple[float, float]
    guard: str | None = None


class PointKinematics(NamedTuple):
    """Point p of the own vessel: position and velocity (world), the input-free acceleration R(theta) b
    of (A) in world axes, and cos/sin of the heading."""

    px: float
    py: float
    pvx: float
    pvy: float
    bx: float
    by: float
    c: float
    s: float


L_MIN = 0.2          # [m] below this the view angle of l-psi is not used (guard lpsi_short_range)
SIN_MIN = 0.1        # below this |sin(alpha2 - alpha1)| l-l is solved by damped least squares
SIN_MIN_GEOMETRY = 0.2   # a formation asking an l-l boat for a place nearer collinear than this is refused
_NAN2 = (math.nan, math.nan)


def point_kinematics(own: Own, p: VesselParams, d: float, drift: Drift = NO_DRIFT) -> PointKinematics:
    """Position, velocity and input-free acceleration (Eq. A above, in world axes) of p at offset d.

    With a drift (Eq. 1 with the body force [X, Y, N] added, u, v through the water): the current adds to
    the ground velocity only, p' = R(theta) [u, v + d r] + c (constant c: no acceleration), and the force
    adds to (A): b_fwd += X / m11, b_left += Y / m22 + d N / m33."""
    x, y, theta, u, v, r = own
    c, s = math.cos(theta), math.sin(theta)
    m11, m22, m33 = p.m11, p.m22, p.m33
    md = m22 - m11
    b_fwd = (md * v * r - p.d11 * u) / m11 - d * r * r
    b_left = (md * u * r - p.d22 * v) / m22 - d * (md * u * v + p.d33 * r) / m33
    if drift is not NO_DRIFT:
        b_fwd += drift.X / m11
        b_left += drift.Y / m22 + d * drift.N / m33
    return PointKinematics(x + d * c, y + d * s, u * c - v * s - d * r * s + drift.cx,
                           u * s + v * c + d * r * c + drift.cy, c * b_fwd - s * b_left, s * b_fwd + c * b_left, c, s)


def _forces_for_point_acceleration(k: PointKinematics, ax: float, ay: float, p: VesselParams, d: float
                                   ) -> tuple[float, float]:
    """Invert (A): the F, T that give point p the world acceleration (ax, ay)."""
    ax, ay = ax - k.bx, ay - k.by
    return p.m11 * (k.c * ax + k.s * ay), p.m33 / d * (-k.s * ax + k.c * ay)


def _relative(k: PointKinematics, nb: Neighbour):
    """p seen from a neighbour's centre of mass (Eq. 12-13, 34): distance l, unit direction (ca, sa), l',
    alpha', the input-free relative acceleration (dax, day), and cos, sin of gamma = alpha - theta."""
    px, py, pvx, pvy, bx, by, c, s = k
    nx, ny, nvx, nvy, nax, nay = nb.x, nb.y, nb.vx, nb.vy, nb.ax, nb.ay
    rx, ry = px - nx, py - ny
    wx, wy = pvx - nvx, pvy - nvy
    l = math.hypot(rx, ry)
    if l > 0.0:
        ca, sa = rx / l, ry / l
        alpha_dot = (-wx * sa + wy * ca) / l
    else:
        ca, sa, alpha_dot = 1.0, 0.0, 0.0
    return l, ca, sa, wx * ca + wy * sa, alpha_dot, bx - nax, by - nay, c * ca + s * sa, c * sa - s * ca


def _finite(*values: float) -> bool:
    """True if every value is finite (a NaN or an infinity makes the sum non-finite)."""
    return math.isfinite(sum(values))


def _neutral(guard: str = "non_finite") -> LawResult:
    return LawResult(0.0, 0.0, _NAN2, _NAN2, _NAN2, guard)


def lpsi_io(own: Own, nb: Neighbour, p: VesselParams, d: float, drift: Drift = NO_DRIFT):
    """Input-output relation of l-psi (seed Eq. 4-7, derived anew): [l'', psi''] = f + G [F, T].

    With gamma = alpha0 - theta2 (alpha0 = theta1 + psi12, the direction from vehicle 1 to p):
      l''   = f_l   + cos(gamma) F / m11 + d sin(gamma) T / m33                      (Eq. 6)
      psi'' = f_psi + (-sin(gamma) F / m11 + d cos(gamma) T / m33) / l                (Eq. 7)
      f_l   = (R(theta2) b - a1) . e(alpha0) + l alpha0'^2
      f_psi = ((R(theta2) b - a1) . n(alpha0) - 2 l' alpha0') / l - theta1''
    with e(alpha0) the unit vector from vehicle 1 to p and n(alpha0) its left normal (the printed f_psi
    carries l theta1'' inside the bracket, the same after the 1/l).
    Returns (l, psi, l', psi', f_l, f_psi, G) with G a 2x2 tuple of rows.
    """
    k = point_kinematics(own, p, d, drift)
    l, ca, sa, l_dot, a_dot, dax, day, cg, sg = _relative(k, nb)
    inv_l = 1.0 / l if l > 0.0 else math.nan  # psi is undefined at l = 0 (the law's guard acts first)
    f_l = dax * ca + day * sa + l * a_dot * a_dot
    f_psi = (-dax * sa + day * ca - 2.0 * l_dot * a_dot) * inv_l - nb.alpha
    G = ((cg / p.m11, d * sg / p.m33), (-sg * inv_l / p.m11, d * cg * inv_l / p.m33))
    return l, wrap_pi(math.atan2(sa, ca) - nb.theta), l_dot, a_dot - nb.omega, f_l, f_psi, G


def ll_io(own: Own, nb1: Neighbour, nb2: Neighbour, p: VesselParams, d: float, drift: Drift = NO_DRIFT):
    """Input-output relation of l-l (seed Eq. 26-29, derived anew): [l13'', l23''] = f + G [F, T].

      l_k'' = f_k + cos(gamma_k) F / m11 + d sin(gamma_k) T / m33,   gamma_k = alpha_k - theta3
      f_k   = (R(theta3) b - a_k) . e(alpha_k) + l_k alpha_k'^2
    (the printed f_2 lacks the parentheses around f_x c(alpha2) + f_y s(alpha2)). det G is
    d sin(alpha2 - alpha1) / (m11 m33). Returns (l1, l2, l1', l2', f1, f2, G, sin(alpha2 - alpha1)).
    """
    k = point_kinematics(own, p, d, drift)
    l1, c1, s1, l1_dot, a1_dot, dax1, day1, cg1, sg1 = _relative(k, nb1)
    l2, c2, s2, l2_dot, a2_dot, dax2, day2, cg2, sg2 = _relative(k, nb2)
    f1 = dax1 * c1 + day1 * s1 + l1 * a1_dot * a1_dot
    f2 = dax2 * c2 + day2 * s2 + l2 * a2_dot * a2_dot
    G = ((cg1 / p.m11, d * sg1 / p.m33), (cg2 / p.m11, d * sg2 / p.m33))
    return l1, l2, l1_dot, l2_dot, f1, f2, G, s2 * c1 - c2 * s1


def _error_accel(y: float, y_dot: float, want: Desired, lam: float, angle: bool = False
                 ) -> tuple[float, float, float]:
    """(e, e', y''_cmd) with y''_cmd = y_d'' - 2 lambda e' - lambda^2 e (Eq. 8 / Eq. 31)."""
    e = wrap_pi(y - want.value) if angle else y - want.value
    e_dot = y_dot - want.rate
    return e, e_dot, want.accel - 2.0 * lam * e_dot - lam * lam * e


def track_point(own: Own, p: VesselParams, d: float, pos: tuple[float, float], vel: tuple[float, float],
                acc: tuple[float, float], lam: tuple[float, float], drift: Drift = NO_DRIFT) -> LawResult:
    """The leader's law: point p tracks a path point P(t) with Eq. 8 error dynamics on each axis.

    Same linearisation (A) with outputs the world coordinates of p: p'' = P'' - 2 lambda (p' - P')
    - lambda^2 (p - P). The heading is then zero dynamics, stable for d > 0 while moving forward.
    Outputs are (x_p, y_p); errors (x_p - P_x, y_p - P_y).
    """
    try:
        k = point_kinematics(own, p, d, drift)
    except (ValueError, OverflowError):  # math.cos of an infinity
        return _neutral()
    ex, ey = k.px - pos[0], k.py - pos[1]
    evx, evy = k.pvx - vel[0], k.pvy - vel[1]
    ax = acc[0] - 2.0 * lam[0] * evx - lam[0] ** 2 * ex
    ay = acc[1] - 2.0 * lam[1] * evy - lam[1] ** 2 * ey
    F, T = _forces_for_point_acceleration(k, ax, ay, p, d)
    if not _finite(F, T):
        return _neutral()
    return LawResult(F, T, (k.px, k.py), (ex, ey), (evx, evy))


def lpsi(own: Own, nb: Neighbour, want_l: Desired, want_psi: Desired, p: VesselParams, d: float,
         lam: tuple[float, float], l_min: float = L_MIN, drift: Drift = NO_DRIFT) -> LawResult:
    """l-psi law (seed Sec. 3.1, Eq. 10-11 corrected): hold distance l12 and view angle psi12 to a neighbour.

    With w1 = l_cmd'' - f_l and w2 = l (psi_cmd'' - f_psi), inverting Eq. 6-7 gives
      F = m11 (w1 cos(gamma) - w2 sin(gamma)),   T = m33 / d (w1 sin(gamma) + w2 cos(gamma)).
    The printed Eq. 10 has l12^d' for l12^d'', and Eq. 11 a wrong sign on its second term.
    """
    try:
        l, psi, l_dot, psi_dot, f_l, f_psi, G = lpsi_io(own, nb, p, d, drift)
    except (ValueError, OverflowError):  # math.cos of an infinity; NaNs propagate to F, T and are caught there
        return _neutral()
    e1, e1_dot, l_cmd = _error_accel(l, l_dot, want_l, lam[0])
    e2, e2_dot, psi_cmd = _error_accel(psi, psi_dot, want_psi, lam[1], angle=True)
    if l < l_min:
        return _lpsi_short_range(own, nb, want_l, want_psi, p, d, lam, (l, psi), (e1, e2), (e1_dot, e2_dot), drift)
    w1 = l_cmd - f_l
    w2 = l * (psi_cmd - f_psi)
    # G = [[c/m11, d s/m33], [-s/(l m11), d c/(l m33)]]; its inverse written out:
    cg, sg = G[0][0] * p.m11, G[0][1] * p.m33 / d
    F = p.m11 * (w1 * cg - w2 * sg)
    T = p.m33 / d * (w1 * sg + w2 * cg)
    if not _finite(F, T):
        return _neutral()
    return LawResult(F, T, (l, psi), (e1, e2), (e1_dot, e2_dot))


def _lpsi_short_range(own, nb, want_l, want_psi, p, d, lam, outputs, errors, error_rates, drift=NO_DRIFT) -> LawResult:
    """Guard of l-psi at l < l_min: track the desired point q1 + l^d e(theta1 + psi^d) and its derivatives."""
    beta = nb.theta + want_psi.value
    beta_dot = nb.omega + want_psi.rate
    beta_dd = nb.alpha + want_psi.accel
    if not _finite(beta, beta_dot, beta_dd):   # math.cos of an infinity raises
        return _neutral()
    cb, sb = math.cos(beta), math.sin(beta)
    L, Ld, Ldd = want_l
    pos = (nb.x + L * cb, nb.y + L * sb)
    vel = (nb.vx + Ld * cb - L * beta_dot * sb, nb.vy + Ld * sb + L * beta_dot * cb)
    radial = Ldd - L * beta_dot * beta_dot
    tangential = L * beta_dd + 2.0 * Ld * beta_dot
    acc = (nb.ax + radial * cb - tangential * sb, nb.ay + radial * sb + tangential * cb)
    res = track_point(own, p, d, pos, vel, acc, lam, drift)
    if res.guard:
        return res
    return LawResult(res.F, res.T, outputs, errors, error_rates, "lpsi_short_range")


def ll(own: Own, nb1: Neighbour, nb2: Neighbour, want1: Desired, want2: Desired, p: VesselParams, d: float,
       lam: tuple[float, float], sin_min: float = SIN_MIN, drift: Drift = NO_DRIFT) -> LawResult:
    """l-l law (seed Sec. 3.3, Eq. 32-33): hold distances l13 and l23 of p to two neighbours.

    With w_k = l_k,cmd'' - f_k and S = sin(alpha2 - alpha1), inverting Eq. 28-29 gives
      F = m11 (w1 sin(gamma2) - w2 sin(gamma1)) / S,   T = m33 / d (-w1 cos(gamma2) + w2 cos(gamma1)) / S
    which is the printed Eq. 32-33 (the seed names gamma1, gamma2 here gamma2, gamma3). Where |S| <
    sin_min the system is solved by damped least squares (guard ``ll_singular``), continuous at the switch
    and with the gain from w to (F / m11, T d / m33) bounded by sqrt(2) / sin_min.
    """
    try:
        l1, l2, l1_dot, l2_dot, f1, f2, G, S = ll_io(own, nb1, nb2, p, d, drift)
    except (ValueError, OverflowError):
        return _neutral()
    e1, e1_dot, cmd1 = _error_accel(l1, l1_dot, want1, lam[0])
    e2, e2_dot, cmd2 = _error_accel(l2, l2_dot, want2, lam[1])
    w1, w2 = cmd1 - f1, cmd2 - f2
    c1, s1 = G[0][0] * p.m11, G[0][1] * p.m33 / d
    c2, s2 = G[1][0] * p.m11, G[1][1] * p.m33 / d
    guard = None
    if abs(S) >= sin_min:
        a = (w1 * s2 - w2 * s1) / S
        b = (-w1 * c2 + w2 * c1) / S
    else:
        # Damped least squares on the unit-scaled system M [a, b] = w (rows [c_k, s_k], unit vectors):
        # [a, b] = M^T (M M^T + mu I)^-1 w with mu = sin_min^2 - S^2, which vanishes at |S| = sin_min (the
        # solution meets the exact one there: continuous) and is sin_min^2 at S = 0. M's singular values
        # obey s1^2 + s2^2 = 2 and s1 s2 = |S|, so the weak one is s2 = |S| / s1 in [|S| / sqrt(2), |S|]; the
        # gain s2 / (s2^2 + mu) then grows with |S| up to sqrt(2) / sin_min at the switch, the gain 1 / s2 of
        # the exact branch there: the law's unit gain is bounded by sqrt(2) / sin_min everywhere.
        guard = "ll_singular"
        mu = sin_min * sin_min - S * S
        g11, g12, g22 = 1.0 + mu, c1 * c2 + s1 * s2, 1.0 + mu
        det = g11 * g22 - g12 * g12
        z1 = (g22 * w1 - g12 * w2) / det
        z2 = (-g12 * w1 + g11 * w2) / det
        a = c1 * z1 + c2 * z2
        b = s1 * z1 + s2 * z2
    F, T = p.m11 * a, p.m33 / d * b
    if not _finite(F, T):
        return _neutral()
    return LawResult(F, T, (l1, l2), (e1, e2), (e1_dot, e2_dot), guard)


def ll_side(px: float, py: float, x1: float, y1: float, x2: float, y2: float) -> str:
    """Which of l-l's two mirror solutions p sits on: "left" or "right" of the directed line 1 -> 2."""
    return "left" if (x2 - x1) * (py - y1) - (y2 - y1) * (px - x1) > 0 else "right"


def hold_heading(own: Own, p: VesselParams, theta_hold: float, lam: float, drift: Drift = NO_DRIFT) -> LawResult:
    """Failsafe: keep heading theta_hold and let the boat slow down (F = 0, drag d11 stops it).

    Heading feedback linearised through Eq. 1's yaw equation: T = m33 (-2 lambda r - lambda^2 e) +
    (m22 - m11) u v + d33 r - N with e = wrap(theta - theta_hold), so e follows Eq. 8 (N: the drift's
    yaw moment). Outputs (theta, u).
    """
    e = wrap_pi(own.theta - theta_hold)
    T = p.m33 * (-2.0 * lam * own.r - lam * lam * e) + (p.m22 - p.m11) * own.u * own.v + p.d33 * own.r - drift.N
    if not _finite(T):
        return _neutral()
    return LawResult(0.0, T, (own.theta, own.u), (e, own.u), (own.r, 0.0), "hold_heading")
