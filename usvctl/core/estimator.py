"""What each boat knows of itself: an extended Kalman filter on seed Eq. 1 with the water current and a
lumped disturbance as states, for every boat of a fleet at once (numpy, like the plant; a daemon runs it
for its one boat, ``usvctl sim`` for all of them, the same code).

State (10 per boat): x, y, theta, u, v, r (Eq. 1; u and v through the water), cx, cy (the current, world,
m/s, where the water flows to) and Wx, Wy (a world-frame force [N] lumping what Eq. 1 with the boat's model
does not explain: wind, waves, a wrong mass or damping, a weak thruster).

Why this design. The laws' input-output linearisation (usvctl.core.laws, Eq. A) needs the velocity
through the water in its damping terms and the ground velocity of the point p; a current is exactly the
difference (p' = R(theta) [u, v + d r] + c, constant c adds no acceleration), so with the current known a
constant current leaves no error at all. A force the model does not have enters the point's acceleration
additively (its body components X, Y: b += [X / m11, Y / m22]); subtracting its estimate makes the
linearisation exact again, so the outputs follow Eq. 8 with zero steady error: the estimator is the laws'
integral action. Current and force are random walks (slowly varying), both in the world frame, where wind
and current are constant. No yaw moment is estimated: without one, a steady torque the boat needs to hold
its heading tells a sway force (it makes a Munk moment (m22 - m11) u v) from a cross current (it makes
none), so the current is found within seconds of a turn. Along a straight line a current along the
heading and a force along it are the same to any measurement (m11 u' = F + X - d11 (u_ground - c): only
X + d11 c appears); the filter's split may then be off, but the laws need only that sum, which the ground
velocity pins down, so the steady error is zero all the same; turning separates them.

The mean is predicted with the core plant itself (``usvctl.core.plant``: the same RK4 and mixers as the
water, the thruster lag the controllers model, the estimated current and force), driven by the commands
really sent: what the actuators made of them after saturation and the lag, so saturation never winds the
disturbance up (anti-windup). With the model right and nothing in the water, the prediction equals the
water's next state to rounding, the innovations vanish, and the laws are the seed's. The covariance is
propagated with the Jacobian of Eq. 1 (Phi = I + J dt + J^2 dt^2 / 2).

Measurements: GPS position x, y, ground velocity vx, vy, heading theta, yaw rate r (GLOBAL_POSITION_INT and
ATTITUDE of an autopilot), 1-sigma from the fleet file's ``compensation.noise``.

A boat whose estimate diverges (its state or covariance not finite, or a current faster than CURRENT_MAX: telemetry
that jumps by hundreds of metres from one sample to the next, as a spoofed or broken autopilot link can send,
is "explained" by the filter as an absurd current) is started again from that measurement and counted
(``restarts``): the filter never stays lost, and in a sound run it never happens.

A GPS fix far from where the filter expects the boat (a glitch: multipath, a receiver jump) is not taken: when
the position's normalised innovation squared, innov^T S^-1 innov over x, y (chi-square with 2 degrees of
freedom), exceeds POSITION_GATE (5 sigma, as ArduPilot's EKF3 gates its GPS position by default,
EK3_POS_I_GATE = 500), that update uses the other measurements only (the position's rows of H are zeroed: no
information, the covariance not reduced) and is counted (``gated``). Otherwise the filter would read the jump as
a current and a force, and the boat and the boats following it would chase them long after the glitch. A fix
rejected for longer than GATE_RESET_S on end is a real jump (the filter is the one that is wrong): the position
is re-anchored on it (x, y and their covariance from the measurement, the water states kept) and counted
(``reanchored``).
"""

from __future__ import annotations

import bisect
import math

import numpy as np

from usvctl.core.environment import Water
from usvctl.core.laws import Drift, Own
from usvctl.core.plant import Plant

NX = 10
X_, Y_, TH, U_, V_, R_, CX, CY, WX, WY = range(NX)
# process noise, per second (random walks and model error), and the first uncertainty of the water states:
# (0.5 m/s)^2 of current and (50 N)^2 of force, growing by (0.01 m/s)^2 and (10 N)^2 a second. The force walks
# fast because a wrong mass or damping makes a force that changes with the motion (measured on seed-6 with
# +-20 % model error: 1e2 N^2/s leaves 0.8 mrad of psi at the end, 4 N^2/s 2.6 mrad)
Q_RATE = np.array([1e-4, 1e-4, 1e-6, 4e-4, 4e-4, 2.5e-5, 1e-4, 1e-4, 100.0, 100.0])
P0_WATER = np.array([0.25, 0.25, 2500.0, 2500.0])
# Up to this many boats the Jacobians are computed on Python floats (``_transition_scalar``,
# ``_measurement_scalar``): a daemon's one boat, ``usvctl sim`` of a few. Beyond it numpy's vectorised
# path wins (measured: break-even between 10 and 16 boats)
SCALAR_MAX_N = 8
CURRENT_MAX = 10.0   # m/s: no water a surface vessel works in flows faster; an estimate beyond it has diverged
POSITION_GATE = 25.0  # normalised innovation squared of the GPS position beyond which a fix is not taken (5 sigma)
GATE_RESET_S = 3.0    # a fix rejected for this long (telemetry time) is a real jump: the position re-anchored on it


class FleetEstimator:
    """The filter of N boats. Each tick: ``observe(stamp, z)`` (predict from the last stamp with the commands
    that were acting, then correct), ``forecast(to)`` (the estimate carried over the telemetry's latency with
    the commands already sent), ``sent(stamp, commands)``. ``own(k)`` and ``drift(k)`` are what the laws take.

    Time is the telemetry's (a measurement's stamp is the time it describes). A command sent at stamp s
    reaches the water ``latency_s`` later, at s + latency (the controller only learns at s + latency
    what happened at s), so it acts on what will be measured from stamp s + latency on; one the autopilot
    says arrived later still is moved there with ``late`` (``core.override_timing``)."""

    def __init__(self, vessels, mixers, lag_s, position_m: float = 0.3, heading_deg: float = 1.0,
                 velocity_mps: float = 0.1, yaw_rate_dps: float = 1.0, latency_s: float = 0.0):
        self.n = n = len(vessels)
        self.latency_s = latency_s
        self.stamp = math.nan                       # time of the estimate
        self._mean_only = False                     # a forecast carries the mean, not the covariance
        self._since: list[float] = []               # when each command sent starts to act (ascending)
        self._commands: list[np.ndarray] = []       # the commands (N, 2)
        self._trimmed = False                       # older commands were dropped from the timeline
        self.model = Plant(vessels, mixers, np.zeros((n, 6)), Water())
        self.model.tau[:] = lag_s
        self.model.current = np.zeros((n, 2))
        self.model.has_current = True
        self.model.wind_en = np.zeros((n, 2))
        self.model.has_wind = True
        self.x = np.zeros((n, NX))
        self.P = np.zeros((n, NX, NX))
        self.started = np.zeros(n, dtype=bool)
        self.restarts = np.zeros(n, dtype=int)       # per boat: estimates that diverged and were started again
        self.gated = np.zeros(n, dtype=int)          # per boat: GPS fixes not taken (``POSITION_GATE``)
        self.reanchored = np.zeros(n, dtype=int)     # per boat: positions re-anchored after GATE_RESET_S of them
        self._gated_since = np.full(n, math.nan)     # telemetry time of the first fix of a run of rejected ones
        self._gating = False                         # some boat is in such a run
        self.R = np.diag([position_m ** 2, position_m ** 2, math.radians(heading_deg) ** 2, velocity_mps ** 2,
                          velocity_mps ** 2, math.radians(yaw_rate_dps) ** 2])
        fp = self.model.fp
        self._m = (fp.m11, fp.m22, fp.m33, fp.d11, fp.d22, fp.d33)
        self._m_rows = list(zip(*(a.tolist() for a in self._m)))   # the same per boat, as Python floats
        self._scalar = n <= SCALAR_MAX_N     # the Jacobians on Python floats (see _transition_scalar)
        self._eye = np.eye(NX)
        self._H0 = np.zeros((1, 6, NX))       # the measurement's Jacobian where it does not depend on the state
        self._H0[0, 0, X_] = self._H0[0, 1, Y_] = self._H0[0, 2, TH] = self._H0[0, 5, R_] = 1.0
        self._H0[0, 3, CX] = self._H0[0, 4, CY] = 1.0
        self._Q = np.diag(Q_RATE)
        self._q_key, self._q_val = None, None   # Q dt for the last dt (``_Q_dt``)

    # ---- life ------------------------------------------------------------------------------------------
    def start(self, k: int, z) -> None:
        """Boat k from its first measurement (x, y, theta, vx, vy, r): still water assumed, no force."""
        x, y, th, vx, vy, r = z
        c, s = math.cos(th), math.sin(th)
        self.x[k] = (x, y, th, c * vx + s * vy, -s * vx + c * vy, r, 0.0, 0.0, 0.0, 0.0)
        self.P[k] = np.diag(np.concatenate([np.diag(self.R)[[0, 1, 2]], [self.R[3, 3], self.R[4, 4], self.R[5, 5]],
                                            P0_WATER]))
        self.started[k] = True
        self._to_model()

    @property
    def _all_started(self) -> bool:
        return bool(self.started.all())

    def _to_model(self) -> None:
        m = self.model
        m.state = self.x[:, :6].copy()
        m.current[:] = self.x[:, CX:CY + 1]
        m.wind_en[:] = self.x[:, WX:WY + 1]

    # ---- the filter ------------------------------------------------------------------------------------
    def predict(self, commands: np.ndarray, dt: float) -> None:
        """Advance every started boat by dt with the actuator commands (N, 2) sent for that time."""
        if dt <= 0.0:
            return
        Phi = None if self._mean_only else self._transition(dt)
        m = self.model
        self._to_model()
        m.step(commands, dt)
        on = self.started
        if on.all():      # the usual case: no boolean indexing (each one copies)
            self.x[:, :6] = m.state
            if Phi is not None:
                self.P = Phi @ self.P @ np.swapaxes(Phi, 1, 2) + self._Q_dt(dt)
            return
        self.x[on, :6] = m.state[on]
        if Phi is not None:
            self.P[on] = Phi[on] @ self.P[on] @ np.swapaxes(Phi[on], 1, 2) + self._Q_dt(dt)

    def _Q_dt(self, dt: float) -> np.ndarray:
        """The process noise over dt, Q dt (the same product every tick at a fixed rate: kept for the last dt)."""
        if dt != self._q_key:
            self._q_key, self._q_val = dt, self._Q * dt
        return self._q_val

    # the entries of the Jacobian J that are not zero, in the order _transition fills them
    _J_ROWS = np.array([X_, X_, X_, X_, Y_, Y_, Y_, Y_, TH, U_, U_, U_, U_, U_, U_, V_, V_, V_, V_, V_, V_, R_, R_, R_])
    _J_COLS = np.array([TH, U_, V_, CX, TH, U_, V_, CY, R_, TH, WX, WY, U_, V_, R_, TH, WX, WY, U_, V_, R_, U_, V_, R_])
    _J_FLAT = _J_ROWS * NX + _J_COLS   # the same entries in a boat's flattened (NX * NX) Jacobian

    def _transition(self, dt: float) -> np.ndarray:
        """Phi = I + J dt + J^2 dt^2 / 2 of Eq. 1 with the current and the world force, at the estimate."""
        if self._scalar:
            return self._transition_scalar(dt)
        return self._transition_vectorised(dt)

    def _transition_vectorised(self, dt: float) -> np.ndarray:
        """``_transition`` in numpy over the N boats (the general path)."""
        m11, m22, m33, d11, d22, d33 = self._m
        th, u, v, r = self.x[:, TH], self.x[:, U_], self.x[:, V_], self.x[:, R_]
        wx, wy = self.x[:, WX], self.x[:, WY]
        c, s = np.cos(th), np.sin(th)
        one = np.ones_like(th)
        md = m22 - m11
        # the force's body components X = wx c + wy s, Y = -wx s + wy c
        entries = np.stack([
            -u * s - v * c, c, -s, one,                      # x' = u c - v s + cx
            u * c - v * s, s, c, one,                        # y' = u s + v c + cy
            one,                                             # theta' = r
            (-wx * s + wy * c) / m11, c / m11, s / m11,      # u' = (F + X + m22 v r - d11 u) / m11
            -d11 / m11 * one, m22 * r / m11, m22 * v / m11,
            (-wx * c - wy * s) / m22, -s / m22, c / m22,     # v' = (Y - m11 u r - d22 v) / m22
            -m11 * r / m22, -d22 / m22 * one, -m11 * u / m22,
            -md * v / m33, -md * u / m33, -d33 / m33 * one,  # r' = (T - (m22 - m11) u v - d33 r) / m33
        ], axis=1)
        Jdt = np.zeros((self.n, NX, NX))
        Jdt[:, self._J_ROWS, self._J_COLS] = entries * dt
        return self._eye + Jdt + 0.5 * (Jdt @ Jdt)

    def _transition_scalar(self, dt: float) -> np.ndarray:
        """``_transition`` with the Jacobian's 24 entries computed on Python floats, boat by boat: on a few
        boats the vectorised path's ~40 numpy calls on arrays of N cost far more than the arithmetic. The
        same operations in the same order as ``_transition_vectorised`` (so the same values; the entries'
        products with dt are taken by numpy on the whole (N, 24) block, the same IEEE products), and the same
        numpy products after them (Phi's matrix product stays numpy's)."""
        cos, sin = math.cos, math.sin
        values = []
        for (_, _, th, u, v, r, _, _, wx, wy), (m11, m22, m33, d11, d22, d33) in zip(self.x.tolist(), self._m_rows):
            c, s = cos(th), sin(th)
            md = m22 - m11
            values += (
                -u * s - v * c, c, -s, 1.0,
                u * c - v * s, s, c, 1.0,
                1.0,
                (-wx * s + wy * c) / m11, c / m11, s / m11,
                -d11 / m11 * 1.0, m22 * r / m11, m22 * v / m11,
                (-wx * c - wy * s) / m22, -s / m22, c / m22,
                -m11 * r / m22, -d22 / m22 * 1.0, -m11 * u / m22,
                -md * v / m33, -md * u / m33, -d33 / m33 * 1.0)
        Jdt = np.zeros((self.n, NX * NX))
        Jdt[:, self._J_FLAT] = np.array(values).reshape(self.n, len(self._J_FLAT)) * dt
        Jdt = Jdt.reshape(self.n, NX, NX)
        return self._eye + Jdt + 0.5 * (Jdt @ Jdt)

    def update(self, z: np.ndarray, received: np.ndarray | None = None) -> None:
        """Correct with measurements z (N, 6) = x, y, theta, vx, vy, r; boats not started are started,
        boats whose ``received`` is False are left as predicted."""
        if received is None and self._all_started:   # the usual tick: no masks to build
            on, every = None, True
        else:
            received = np.ones(self.n, dtype=bool) if received is None else np.asarray(received, dtype=bool)
            for k in np.flatnonzero(received & ~self.started):
                self.start(int(k), z[k])
            on = received & self.started
            every = bool(on.all())
            if not every and not on.any():
                return
        x, P = (self.x, self.P) if every else (self.x[on], self.P[on])
        zs = np.asarray(z, dtype=float) if every else z[on]
        if self._scalar:
            innov, H = self._innovation_scalar(x, zs)
        else:
            h, H = self._measurement_vectorised(x)
            innov = zs - h
            innov[:, 2] = (innov[:, 2] + math.pi) % (2 * math.pi) - math.pi
        H = self._gate(x, P, innov, H, on)
        Ht = np.swapaxes(H, 1, 2)
        PHt = P @ Ht
        HPt = np.swapaxes(PHt, 1, 2)
        S = H @ PHt + self.R
        K = np.swapaxes(np.linalg.solve(S, HPt), 1, 2)     # P H^T S^-1
        x = x + (K @ innov[:, :, None])[:, :, 0]
        P = P - K @ HPt                                      # (I - K H) P
        P = 0.5 * (P + np.swapaxes(P, 1, 2))                                     # kept symmetric
        if every:
            self.x, self.P = x, P
        else:
            self.x[on], self.P[on] = x, P
        self._restart_diverged(z, on)

    def _gate(self, x: np.ndarray, P: np.ndarray, innov: np.ndarray, H: np.ndarray, on: np.ndarray | None
              ) -> np.ndarray:
        """H with the position's rows zeroed for the boats whose GPS fix is gated (module docstring); a boat
        gated for longer than GATE_RESET_S is re-anchored on its fix instead (``x``, ``P`` and ``innov`` are
        changed in place: the updated boats' copies or the filter's own arrays)."""
        a = P[:, X_, X_] + self.R[0, 0]
        b = P[:, X_, Y_]
        d = P[:, Y_, Y_] + self.R[1, 1]
        ix, iy = innov[:, 0], innov[:, 1]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            nis = (d * ix * ix - 2.0 * b * ix * iy + a * iy * iy) / (a * d - b * b)
        far = nis > POSITION_GATE
        if not far.any():
            if self._gating:   # a run of rejected fixes ends (the usual tick skips this: one flag)
                self._gated_since[np.arange(self.n) if on is None else on] = math.nan
                self._gating = bool(np.isfinite(self._gated_since).any())
            return H
        idx = np.arange(self.n) if on is None else np.flatnonzero(on)
        now = self.stamp
        H = H.copy()
        for j in range(len(idx)):
            k = int(idx[j])
            if not far[j]:
                self._gated_since[k] = math.nan
                continue
            since = self._gated_since[k]
            if math.isnan(since) or not math.isfinite(now):
                self._gated_since[k] = now if math.isfinite(now) else -math.inf
            elif now - since > GATE_RESET_S:   # the filter is the one that is wrong: take the fix as it is
                x[j, X_] += innov[j, 0]
                x[j, Y_] += innov[j, 1]
                P[j, (X_, Y_), :] = 0.0
                P[j, :, (X_, Y_)] = 0.0
                P[j, X_, X_], P[j, Y_, Y_] = self.R[0, 0], self.R[1, 1]
                innov[j, :2] = 0.0
                self.reanchored[k] += 1
                self._gated_since[k] = math.nan
                continue
            H[j, :2, :] = 0.0
            self.gated[k] += 1
        self._gating = bool(np.isfinite(self._gated_since).any())
        return H

    def _restart_diverged(self, z: np.ndarray, on: np.ndarray | None) -> None:
        """Start again, from its measurement, every updated boat whose estimate diverged (module docstring)."""
        x, P = self.x, self.P
        with np.errstate(invalid="ignore", over="ignore"):
            current2 = x[:, CX] ** 2 + x[:, CY] ** 2
            if math.isfinite(float(x.sum() + P.sum())) and float(current2.max()) <= CURRENT_MAX ** 2:
                return   # the usual tick: three numpy calls
            bad = ~(np.isfinite(x).all(axis=1) & np.isfinite(P).all(axis=(1, 2)) & (current2 <= CURRENT_MAX ** 2))
        if on is not None:
            bad &= on
        if not bad.any():
            return
        for k in np.flatnonzero(bad):
            if np.isfinite(np.asarray(z[k], dtype=float)).all():
                self.start(int(k), z[k])
                self.restarts[k] += 1

    def _measurement_vectorised(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The predicted measurement h (M, 6) of states x (M, NX) and its Jacobian H (M, 6, NX)."""
        th, u, v = x[:, TH], x[:, U_], x[:, V_]
        c, s = np.cos(th), np.sin(th)
        h = np.stack([x[:, X_], x[:, Y_], th, u * c - v * s + x[:, CX], u * s + v * c + x[:, CY], x[:, R_]], axis=1)
        H = np.repeat(self._H0, len(x), axis=0)
        H[:, 3, TH], H[:, 3, U_], H[:, 3, V_] = -u * s - v * c, c, -s
        H[:, 4, TH], H[:, 4, U_], H[:, 4, V_] = u * c - v * s, s, c
        return h, H

    def _measurement_scalar(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``_measurement_vectorised`` on Python floats, boat by boat (same operations, same values): for a
        few boats a dozen numpy calls cost more than the arithmetic. H's state-dependent entries are rows
        3, 4 (vx, vy) and the adjacent columns TH, U_, V_, filled as one block."""
        cos, sin = math.cos, math.sin
        hs, Hs = [], []
        for px, py, th, u, v, r, cx, cy, _, _ in x.tolist():
            c, s = cos(th), sin(th)
            hs.append((px, py, th, u * c - v * s + cx, u * s + v * c + cy, r))
            Hs.append(((-u * s - v * c, c, -s), (u * c - v * s, s, c)))
        m = len(hs)
        H = np.repeat(self._H0, m, axis=0)
        H[:, 3:5, TH:V_ + 1] = Hs
        return np.array(hs, dtype=float).reshape(m, 6), H

    def _innovation_scalar(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """z - h with the heading's innovation wrapped to [-pi, pi), and H, on Python floats boat by boat:
        ``_measurement_scalar`` with the subtraction and the wrap in the same operations as numpy's (IEEE
        differences; Python's float % and numpy's remainder are both fmod with the sign of the divisor)."""
        cos, sin = math.cos, math.sin
        pi, two_pi = math.pi, 2 * math.pi
        innov, Hs = [], []
        for (px, py, th, u, v, r, cx, cy, _, _), (zx, zy, zth, zvx, zvy, zr) in zip(x.tolist(), z.tolist()):
            c, s = cos(th), sin(th)
            innov.append((zx - px, zy - py, (zth - th + pi) % two_pi - pi, zvx - (u * c - v * s + cx),
                          zvy - (u * s + v * c + cy), zr - r))
            Hs.append(((-u * s - v * c, c, -s), (u * c - v * s, s, c)))
        m = len(innov)
        H = np.repeat(self._H0, m, axis=0)
        H[:, 3:5, TH:V_ + 1] = Hs
        return np.array(innov, dtype=float).reshape(m, 6), H

    # ---- the timeline ----------------------------------------------------------------------------------
    def _acting(self, t: float) -> np.ndarray:
        """The commands acting on the water at stamp t (the last sent that has arrived by then)."""
        i = bisect.bisect_right(self._since, t + 1e-9) - 1
        return self._commands[i] if i >= 0 else np.zeros((self.n, 2))

    def sent(self, stamp: float, commands: np.ndarray) -> None:
        """Commands (N, 2) sent at stamp: they act from stamp + latency_s."""
        self._since.append(stamp + self.latency_s)
        self._commands.append(np.array(commands, dtype=float))
        # the filter and its forecasts only move forward from self.stamp: drop what stopped acting before it, but
        # the one before (``late`` may yet move the one acting at the stamp after it: its predecessor acts again)
        keep = bisect.bisect_right(self._since, self.stamp + 1e-9) - 2 if math.isfinite(self.stamp) else 0
        if keep > 0:
            del self._since[:keep], self._commands[:keep]
            self._trimmed = True

    def late(self, since: float, by: float) -> int:
        """The commands assumed to act from ``since`` on had not reached the water by ``by`` (the autopilot says
        so: ``core.override_timing``): each one that was to act before ``by`` acts from ``by``, the one before it
        until then (what the filter has already predicted through stays as it was). Returns how many moved."""
        first = bisect.bisect_left(self._since, since - 1e-9)
        if first == 0 and self._trimmed:   # the oldest kept stays: what acted before it is no longer known
            first = 1
        moved = 0
        for i in range(first, len(self._since)):
            if self._since[i] >= by:
                break
            self._since[i] = by
            moved += 1
        return moved

    def observe(self, stamp: float, z: np.ndarray, received: np.ndarray | None = None) -> None:
        """Predict to ``stamp`` with the commands that were acting, then correct with z (N, 6)."""
        if math.isfinite(self.stamp):
            self._advance(self.stamp, stamp)
        self.stamp = stamp
        self.update(z, received)

    def _advance(self, t0: float, t1: float) -> None:
        """Predict from t0 to t1, switching commands where one that was sent arrives."""
        t = t0
        first = bisect.bisect_right(self._since, t0 + 1e-9)
        for since in self._since[first:bisect.bisect_left(self._since, t1 - 1e-9)] + [t1]:
            if since > t + 1e-9:
                self.predict(self._acting(t), since - t)
                t = since
    def forecast(self, to: float) -> FleetEstimator:
        """A copy of this estimator carried from its stamp to ``to`` with the commands already sent (the
        latency's worth that has not reached the water in what was measured); the filter itself is not moved."""
        f = FleetEstimator.__new__(FleetEstimator)
        f.__dict__ = dict(self.__dict__)
        f.x, f._mean_only = self.x.copy(), True
        f.model = Plant.__new__(Plant)
        f.model.__dict__ = dict(self.model.__dict__)
        for name in ("state", "cmd", "F", "T", "current", "tau"):
            setattr(f.model, name, np.array(getattr(self.model, name)))
        f.model.wind_en = np.array(self.model.wind_en)
        f.model._last_cmd = list(self.model._last_cmd)
        if to > self.stamp + 1e-9:
            f._advance(self.stamp, to)
            f.stamp = to
        return f

    # ---- what the laws take ----------------------------------------------------------------------------
    def own(self, k: int) -> Own:
        x = self.x[k]
        return Own(float(x[X_]), float(x[Y_]), float(x[TH]), float(x[U_]), float(x[V_]), float(x[R_]))

    def estimates(self) -> list[tuple[Own, Drift]]:
        """``(own(k), drift(k))`` of every boat, from one conversion of the state to Python floats (the same
        values: ``float`` of each element, and the same drift arithmetic)."""
        cos, sin = math.cos, math.sin
        out = []
        for x, y, th, u, v, r, cx, cy, wx, wy in self.x.tolist():
            c, s = cos(th), sin(th)
            out.append((Own(x, y, th, u, v, r), Drift(cx, cy, wx * c + wy * s, -wx * s + wy * c, 0.0)))
        return out

    def drift(self, k: int) -> Drift:
        """Current and force, the force in the body frame at the estimated heading."""
        x = self.x[k]
        c, s = math.cos(x[TH]), math.sin(x[TH])
        wx, wy = float(x[WX]), float(x[WY])
        return Drift(float(x[CX]), float(x[CY]), wx * c + wy * s, -wx * s + wy * c, 0.0)

    def current(self, k: int) -> tuple[float, float]:
        return float(self.x[k, CX]), float(self.x[k, CY])
