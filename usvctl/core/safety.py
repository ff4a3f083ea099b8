"""The safety layer: keep every hull ``min_separation`` from every other, whatever the law asks (pure).

The laws make the point p of a boat (offset d ahead of its centre of mass) a double integrator: its world
acceleration is affine in the inputs (``laws`` Eq. A), z = a_p = b + R(theta) diag(1/m11, d/m33) [F, T].
The filter works on z. For each other hull j (centre c_j, velocity v_j, acceleration a_j) let
rho = |p - c_j|, n = (p - c_j) / rho, w = p' - v_j, rho' = n . w, and R_j = D + d + sigma_j (D the
separation between centres, sigma_j the uncertainty of where j is). The braking barrier

    h_j = sqrt(2 a_b (rho - R_j)) + rho'                                                    (B)

is >= 0 when p, braking along n at a_b, stops closing before rho = R_j (Wang, Ames, Egerstedt, "Safety
barrier certificates for collisions-free multirobot systems", IEEE T-RO 2017, for double integrators with
bounded acceleration). The filter asks h_j' >= -gamma h_j, which is affine in z:

    n . z >= beta_j = -gamma h_j - a_b rho' / sqrt(2 a_b (rho - R_j)) - (|w|^2 - rho'^2) / rho + n . a_j   (C)

and solves the quadratic program min |z - z_law|^2 over (C) for every j and the actuators' feasible set
(each mixer's ``halfplanes``), a 2-D projection onto a convex polygon solved exactly (the optimum lies
inside, on one edge or at a vertex). When the law's output satisfies every (C) it passes unchanged, bit
for bit: the seed's proofs hold whenever no constraint is active.

Why it is safe. Where h_j >= 0, rho' >= -sqrt(2 a_b (rho - R_j)), so beta_j <= a_b + n . a_j - gamma h_j:
(C) asks no more than braking at a_b against what j itself does. If the actuators can give p that much
along n (``brake_accel`` below what the weakest direction of the mixer's set gives, the default keeps a
factor of about 4 for the damping and Coriolis terms b of Eq. A), the program is feasible, h_j stays >= 0
(Nagumo), rho' >= 0 whenever rho = R_j, so rho >= R_j for all time and the centres stay
|c_i - c_j| >= rho - d >= D. With several active constraints whose normals point against each other (a
boat boxed in) the set can be empty: the filter then keeps the actuator limits and relaxes every (C) by
the least common slack (reported ``infeasible``).

What the proof does not cover, and the margins for it: the zero-order hold of a tick (the relative speed
changes by at most a_rel / rate within it) and the bus latency (a neighbour's state is extrapolated over
its age by the neighbour table; the error is a_j's change times age^2 / 2), both covered by the distance
between ``min_separation`` and contact (2 hull_radius); the growth of sigma_j (taken as quasi-static).

Who gives way. Each pair of hulls has one boat responsible for it: the one later in the formation's order
(followers give way to the boats they follow, and to those before them), while the other stands on,
as in the rules of the road. A member that is quiet (below) cannot give way, so every boat keeps clear of
every quiet hull. Two boats that both avoided each other would each assume the other holds its
acceleration, and a leader chased by its followers' transients ran away from them (measured: seed 4.3a
at 7.8 m/s, the leader pushed to 18 m/s and spun); one responsible boat per pair has neither problem.

A member that goes quiet (stale beyond the table's ``stale_after_s``, or its token gone) stays an obstacle
at its newest state, extrapolated as an ArduPilot boat whose companion died: it holds its last velocity
for ``AUTOPILOT_HOLD_S`` (RC_OVERRIDE_TIME), then goes neutral and its velocity through the water decays
on its surge drag (Eq. 1: u' = -d11 / m11 u) while the current carries it; sigma grows at
``lost_growth_mps`` up to ``max_uncertainty_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, NamedTuple

from usvctl.core.laws import NO_DRIFT, Drift, Own, point_kinematics
from usvctl.core.model import VesselParams

AUTOPILOT_HOLD_S = 3.0          # ArduPilot's RC_OVERRIDE_TIME default: the last override held by a dead daemon
DEFAULT_HULL_RADIUS = 0.75      # m: a 1.5 m boat (the default twin thrusters sit 1 m apart)
SEPARATION_MARGIN = 0.5         # m between the default min_separation and contact (2 hull radii)
CONTACT_HYSTERESIS = 0.1        # a hull contact ends when the centres are beyond 2 r (1 + this): a scrape is one
_TOL = 1e-9


@dataclass(frozen=True)
class SafetyConfig:
    """The fleet file's ``safety:`` section (``usvctl.config.schema.SAFETY``)."""

    enabled: bool = True
    hull_radius: float = DEFAULT_HULL_RADIUS
    min_separation: float = 2 * DEFAULT_HULL_RADIUS + SEPARATION_MARGIN   # between centres [m]
    brake_accel: float = 0.5          # a_b of (B) [m/s^2]; the default twin boat gives p 2 m/s^2 astern
    gamma: float = 2.0                # [1/s] of (C); gamma / rate stays well below 1 (h falls by at most that share in a tick)
    lost_growth_mps: float = 0.1      # growth of a quiet member's uncertainty [m/s]
    max_uncertainty_m: float = 2.0

    @classmethod
    def from_config(cls, spec: dict | None) -> SafetyConfig:
        """From a validated ``safety:`` mapping; min_separation defaults to 2 hull_radius + 0.5 m."""
        spec = dict(spec or {})
        radius = float(spec.get("hull_radius", DEFAULT_HULL_RADIUS))
        spec.setdefault("min_separation", 2 * radius + SEPARATION_MARGIN)
        return cls(**{k: (bool(v) if k == "enabled" else float(v)) for k, v in spec.items()})

    @property
    def contact_distance(self) -> float:
        """Centres closer than this: the hulls touch."""
        return 2.0 * self.hull_radius


class Obstacle(NamedTuple):
    """Where another hull is at the tick: centre position, velocity and acceleration (world), and how
    uncertain its position is (sigma, m)."""

    x: float
    y: float
    vx: float
    vy: float
    ax: float
    ay: float
    sigma: float = 0.0


class Constraint(NamedTuple):
    """One barrier (C) that changed the law's output: the other hull, the distance between p and its
    centre, the closing speed, and h of (B)."""

    boat: int
    distance: float
    closing: float
    h: float


class SafetyResult(NamedTuple):
    F: float
    T: float
    active: tuple[Constraint, ...] = ()   # empty: the law's output passed unchanged
    infeasible: bool = False              # the constraints and the actuators conflicted: least slack taken

    def reason(self, separation: float) -> str:
        """The status line's words ("" when nothing was active)."""
        if not self.active:
            return ""
        parts = ", ".join(f"boat {c.boat} at {c.distance:.1f} m closing {max(-c.closing, 0.0):.2f} m/s"
                          for c in self.active)
        head = "boxed in, braking as hard as allowed" if self.infeasible else f"keeping {separation:g} m"
        return f"{head}: {parts}"


def quiet_obstacle(last, age: float, stale_after_s: float, vessel: VesselParams, current: tuple[float, float],
                   cfg: SafetyConfig) -> Obstacle:
    """A member's hull ``age`` seconds after its newest state ``last`` (x, y, vx, vy, ax, ay over the
    ground). Up to ``stale_after_s``: constant acceleration, as the neighbour table extrapolates. Beyond:
    its last velocity held for ``AUTOPILOT_HOLD_S``, then neutral, the velocity through the water decaying
    at k = d11 / m11 (Eq. 1 with F = 0, sway and yaw coupling neglected), carried by the current."""
    if age <= stale_after_s:
        tau = max(age, 0.0)
        return Obstacle(last.x + last.vx * tau + 0.5 * last.ax * tau * tau,
                        last.y + last.vy * tau + 0.5 * last.ay * tau * tau,
                        last.vx + last.ax * tau, last.vy + last.ay * tau, last.ax, last.ay)
    hold = min(age, AUTOPILOT_HOLD_S)
    x, y = last.x + last.vx * hold, last.y + last.vy * hold
    drift_t = age - hold
    k = vessel.d11 / vessel.m11
    wx, wy = last.vx - current[0], last.vy - current[1]   # velocity through the water when it went neutral
    decay = math.exp(-k * drift_t)
    gone = (1.0 - decay) / k
    sigma = min(cfg.lost_growth_mps * (age - stale_after_s), cfg.max_uncertainty_m)
    return Obstacle(x + current[0] * drift_t + wx * gone, y + current[1] * drift_t + wy * gone,
                    current[0] + wx * decay, current[1] + wy * decay,
                    -k * wx * decay if drift_t > 0 else 0.0, -k * wy * decay if drift_t > 0 else 0.0, sigma)


def barrier(px: float, py: float, pvx: float, pvy: float, ob: Obstacle, radius: float, cfg: SafetyConfig
            ) -> tuple[float, float, float, float, float, float]:
    """(n_x, n_y, beta, rho, rho', h) of constraint (C) n . z >= beta for one obstacle, with R = radius.
    Inside R (or with no room to brake, h < 0) beta asks for the full braking budget plus what is missing."""
    rx, ry = px - ob.x, py - ob.y
    rho = math.hypot(rx, ry)
    if rho < 1e-9:
        return 1.0, 0.0, math.inf, rho, 0.0, -math.inf
    nx, ny = rx / rho, ry / rho
    wx, wy = pvx - ob.vx, pvy - ob.vy
    rdot = nx * wx + ny * wy
    a_b = cfg.brake_accel
    room = math.sqrt(2.0 * a_b * max(rho - radius, 0.0))
    h = room + rdot
    tangential = (wx * wx + wy * wy - rdot * rdot) / rho
    if room > 1e-6:
        beta = -cfg.gamma * h - a_b * rdot / room - tangential + nx * ob.ax + ny * ob.ay
    else:   # on the boundary: stop closing as fast as the budget allows
        beta = (a_b if rdot < 0 else 0.0) - cfg.gamma * min(h, 0.0) + nx * ob.ax + ny * ob.ay
    return nx, ny, beta, rho, rdot, h


class SafetyFilter:
    """The filter of one boat: its model (``vessel``, offset ``d``), its mixer (feasible set), and the
    other members' models (how a quiet one drifts)."""

    def __init__(self, cfg: SafetyConfig, vessel: VesselParams, d: float, mixer,
                 members: Mapping[int, VesselParams] | None = None, stale_after_s: float = 0.5,
                 stands_on: frozenset[int] = frozenset()):
        self.cfg = cfg
        self.stands_on = stands_on   # members that give way to this boat (later in the formation's order)
        self.vessel = vessel
        self.d = d
        self.mixer = mixer
        self.members = dict(members or {})
        self.stale_after_s = stale_after_s
        self.radius = cfg.min_separation + d

    def obstacles(self, others: Mapping[int, tuple], current: tuple[float, float]) -> dict[int, Obstacle]:
        """``others``: {id: (newest state, age)} of every other member heard of (any object with x, y, vx,
        vy, ax, ay; non-finite ones are skipped). A member that gives way to this boat is left out while it
        is fresh."""
        out = {}
        for j, (last, age) in others.items():
            if j in self.stands_on and age <= self.stale_after_s:
                continue
            if last is None or not math.isfinite(last.x + last.y + last.vx + last.vy + age):
                continue
            if not math.isfinite(last.ax + last.ay):   # an acceleration it could not say: none
                last = Obstacle(last.x, last.y, last.vx, last.vy, 0.0, 0.0)
            out[j] = quiet_obstacle(last, age, self.stale_after_s, self.members.get(j, self.vessel), current, self.cfg)
        return out

    def apply(self, own: Own, F: float, T: float, others: Mapping[int, tuple], current: tuple[float, float],
              drift: Drift = NO_DRIFT) -> SafetyResult:
        """``filter`` against ``obstacles(others, current)``, with a screen first: the usual tick has every hull
        far enough for its barrier to hold whatever the law asks, and then costs no obstacle at all.

        A fresh hull at distance rho from p, closing at most W = |p' - v_j|, pushing at most A = |a_j|, cannot
        bind when rho - R >= (W + (a_b + A + Z) / gamma)^2 / (2 a_b), Z = |z_law|: with rho' >= -W and the
        tangential term >= 0, (C)'s beta <= -gamma room + gamma W + a_b W / room + A, and room >= W + (a_b + A
        + Z) / gamma makes that <= -Z <= n . z_law. If every hull passes (and none is quiet) the output is the
        law's; otherwise the full filter runs on every hull, so the result is exactly ``filter``'s."""
        if not others or not (math.isfinite(F) and math.isfinite(T)):
            return SafetyResult(F, T)
        p, cfg = self.vessel, self.cfg
        k = point_kinematics(own, p, self.d, drift)
        g1, g2 = 1.0 / p.m11, self.d / p.m33
        zx = k.bx + k.c * g1 * F - k.s * g2 * T
        zy = k.by + k.s * g1 * F + k.c * g2 * T
        slack = (cfg.brake_accel + math.hypot(zx, zy)) / cfg.gamma
        stale, radius, two_ab, gamma = self.stale_after_s, self.radius, 2.0 * cfg.brake_accel, cfg.gamma
        stands_on, hypot = self.stands_on, math.hypot
        px, py, pvx, pvy = k.px, k.py, k.pvx, k.pvy
        for j, (last, age) in others.items():
            if last is None or j in stands_on and age <= stale:
                continue
            if not 0.0 <= age <= stale:
                break
            lvx, lvy, lax, lay = last.vx, last.vy, last.ax, last.ay
            ox, oy = last.x + lvx * age, last.y + lvy * age     # the drift of a fresh state's age is
            vx, vy = lvx + lax * age, lvy + lay * age           # quiet_obstacle's, to second order
            room = hypot(pvx - vx, pvy - vy) + hypot(lax, lay) / gamma + slack
            reach = radius + 0.5 * abs(lax * age * age) + 0.5 * abs(lay * age * age) + room * room / two_ab
            if not (hypot(px - ox, py - oy) >= reach):     # NaN fails too: the full filter decides
                break
        else:
            return SafetyResult(F, T)
        return self.filter(own, F, T, self.obstacles(others, current), drift)

    def filter(self, own: Own, F: float, T: float, obstacles: Mapping[int, Obstacle],
               drift: Drift = NO_DRIFT) -> SafetyResult:
        """The law's (F, T) made safe against ``obstacles`` (module docstring); unchanged when no (C) binds."""
        if not obstacles or not (math.isfinite(F) and math.isfinite(T)):
            return SafetyResult(F, T)
        p = self.vessel
        k = point_kinematics(own, p, self.d, drift)
        if not math.isfinite(k.px + k.py + k.pvx + k.pvy + k.bx + k.by):   # a diverged boat: the law's neutral
            return SafetyResult(F, T)
        c, s = k.c, k.s
        g1, g2 = 1.0 / p.m11, self.d / p.m33
        # z = b + M u with M = R(theta) diag(g1, g2)
        zx = k.bx + c * g1 * F - s * g2 * T
        zy = k.by + s * g1 * F + c * g2 * T
        px, py, pvx, pvy, radius, cfg = k.px, k.py, k.pvx, k.pvy, self.radius, self.cfg
        found = [(j, barrier(px, py, pvx, pvy, ob, radius + ob.sigma, cfg)) for j, ob in obstacles.items()]
        broken = [b[0] * zx + b[1] * zy < b[2] - _TOL * (1.0 + abs(b[2])) for _, b in found]
        if not any(broken):
            return SafetyResult(F, T)
        rows = [b[:3] for _, b in found]
        seen = [(j, b[3], b[4], b[5], hit) for (j, b), hit in zip(found, broken)]
        # the actuators' set a F + b T <= e, in z: u = M^-1 (z - b), M^-1 = diag(1/g1, 1/g2) R^T
        box = []
        for a, bb, e in self.mixer.halfplanes(own.u):
            qa, qb = a / g1, bb / g2
            gx, gy = qa * c - qb * s, qa * s + qb * c
            box.append((gx, gy, e + gx * k.bx + gy * k.by))
        cbf = [(-nx, -ny, -beta) for nx, ny, beta in rows]
        active = [i for i in range(len(cbf)) if _binds(cbf[i], box)]
        z = _project((zx, zy), box + [cbf[i] for i in active])
        infeasible = z is None
        if infeasible:
            z = _least_slack((zx, zy), box, [cbf[i] for i in active])
        ux, uy = z[0] - k.bx, z[1] - k.by
        F_safe, T_safe = (c * ux + s * uy) / g1, (-s * ux + c * uy) / g2
        hits = tuple(Constraint(seen[i][0], seen[i][1], seen[i][2], seen[i][3]) for i in active
                     if seen[i][4] or _on(cbf[i], z))
        return SafetyResult(F_safe, T_safe, hits, infeasible)


def _on(row, z) -> bool:
    gx, gy, e = row
    return gx * z[0] + gy * z[1] >= e - 1e-7 * (1.0 + abs(e))


def _ok(rows, z) -> bool:
    x, y = z
    return all(gx * x + gy * y <= e + _TOL * (1.0 + abs(e)) for gx, gy, e in rows)


def _vertices(rows):
    """Pairwise intersections of the rows' lines that satisfy every row."""
    out = []
    for i in range(len(rows)):
        ax, ay, ae = rows[i]
        for j in range(i + 1, len(rows)):
            bx, by, be = rows[j]
            det = ax * by - ay * bx
            if abs(det) < 1e-12 * (abs(ax) + abs(ay)) * (abs(bx) + abs(by)) + 1e-300:
                continue
            z = ((ae * by - ay * be) / det, (ax * be - ae * bx) / det)
            if _ok(rows, z):
                out.append(z)
    return out


def _binds(row, box) -> bool:
    """False when every point of the actuators' set satisfies the row: it cannot constrain the program."""
    corners = _vertices(box)
    return not corners or not all(_ok([row], z) for z in corners)


def _project(z0, rows):
    """The point of {z: g . z <= e for every row} nearest to z0, or None if that set is empty."""
    if _ok(rows, z0):
        return z0
    best, best_d = None, math.inf
    for gx, gy, e in rows:
        viol = gx * z0[0] + gy * z0[1] - e
        nn = gx * gx + gy * gy
        if viol > 0 and nn > 0:
            z = (z0[0] - viol / nn * gx, z0[1] - viol / nn * gy)
            dist = math.dist(z, z0)
            if dist < best_d and _ok(rows, z):
                best, best_d = z, dist
    for z in _vertices(rows):
        dist = math.dist(z, z0)
        if dist < best_d:
            best, best_d = z, dist
    return best


def _least_slack(z0, box, cbf, iterations: int = 40):
    """When the barriers and the actuators conflict: the actuators kept, every barrier relaxed by the least
    common slack t (bisection; feasibility is monotone in t), then the nearest point as usual."""
    corners = _vertices(box)
    if not corners:   # no actuator set (cannot happen with a mixer): brake along the mean normal
        return z0
    hi = max(max(gx * z[0] + gy * z[1] - e for gx, gy, e in cbf) for z in corners[:1]) + 1e-9
    lo = 0.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if _project(z0, box + [(gx, gy, e + mid) for gx, gy, e in cbf]) is None:
            lo = mid
        else:
            hi = mid
    z = _project(z0, box + [(gx, gy, e + hi) for gx, gy, e in cbf])
    return z if z is not None else corners[0]
