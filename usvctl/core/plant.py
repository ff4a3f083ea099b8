"""The plant: N hulls of seed Eq. 1 in the water, driven by actuator commands. One for every simulator
(``usvctl sim``, ``usvctl check``, ``usv-sitl``), so no physics is written twice.

Per step of dt, for all N hulls at once (only the mixer call is per hull, its API is scalar):

1. thruster lag: first order, exact discretisation c += (1 - exp(-dt / tau)) (c_target - c) per hull
   (tau = 0: the commands act at once);
2. mixer: commands to (F, T), skid ``TwinThrusters.to_forces(left, right)``, rudder
   ``PropellerRudder.to_forces(throttle, rudder, u)`` (u through the water, at the start of the step);
3. water (``usvctl.core.environment.Water``): a uniform current (world, where the water flows to; when it
   varies, taken at the start of each step) in the kinematics, a constant wind force (world,
   ``coeff * speed^2`` blowing from ``from_deg``, clockwise from North) on every hull, and any body-frame
   force ``body_force`` (N, 3) [X, Y, N] (none in the water: the estimator's model uses it for the
   disturbance it estimates);
4. ``usvctl.core.model.rk4_step`` with the forces held over the step.

``advance(dt, forces)`` integrates with a force function evaluated at every RK4 stage instead (the
idealised continuous evaluation of ``usvctl sim --evaluation continuous``).
"""

from __future__ import annotations

import math

import numpy as np

from usvctl.core.environment import Water
from usvctl.core.mixer import TwinThrusters
from usvctl.core.model import (SCALAR_MAX_N, FleetParams, VesselParams, derivatives, rk4, rk4_step,
                               rk4_step_scalar)


class Plant:
    """State (N, 6) rows [x, y, theta, u, v, r] (core frame, u, v through the water) and what drives it."""

    def __init__(self, vessels: list[VesselParams], mixers: list, initial, water: Water = Water(),
                 thruster_tau_s: float = 0.0):
        self.n = len(vessels)
        self.state = np.array(initial, dtype=float).reshape(self.n, 6)
        self.fp = FleetParams(vessels)
        self.mixers = list(mixers)
        self.is_skid = [isinstance(m, TwinThrusters) for m in self.mixers]
        self.cmd = np.zeros((self.n, 2))       # lagged actuator commands
        self.F = np.zeros(self.n)
        self.T = np.zeros(self.n)
        self._last_cmd: list = [None] * self.n   # per hull: the commands F, T were computed for (skid only)
        self.tau = np.full(self.n, float(thruster_tau_s))
        self._lag_key: tuple | None = None      # (dt, tau) of the cached lag factors (see _lag)
        self._lag_alpha: np.ndarray | None = None
        self.water = water
        self.t = 0.0                           # the plant's clock (for a varying current)
        self.current = np.array(water.current_en, dtype=float)
        self.has_current = bool(np.any(self.current != 0.0)) or water.varying
        self.wind_en = np.array(water.wind_force_en(), dtype=float)
        self.has_wind = bool(np.any(self.wind_en != 0.0))
        self.body_force: np.ndarray | None = None   # (N, 3) [X, Y, N], None when there is none

    def set_mixer(self, k: int, mixer) -> None:
        self.mixers[k] = mixer
        self.is_skid[k] = isinstance(mixer, TwinThrusters)
        self._last_cmd[k] = None

    def _lag(self, dt: float) -> np.ndarray | None:
        """Per hull the lag's factor 1 - exp(-dt / tau) (1 where tau = 0), None when no hull lags. Cached for
        the last dt and tau: it is the same every step, and its numpy calls cost more than the step's
        arithmetic on a small fleet (``tau`` is public and may be rewritten, so it is part of the key)."""
        key = (dt, self.tau.tobytes())
        if key != self._lag_key:
            if np.any(self.tau > 0.0):
                tau = np.where(self.tau > 0.0, self.tau, 1.0)
                self._lag_alpha = np.where(self.tau > 0.0, 1.0 - np.exp(-dt / tau), 1.0)[:, None]
            else:
                self._lag_alpha = None
            self._lag_key = key
        return self._lag_alpha

    def actuate(self, target: np.ndarray, dt: float) -> None:
        """Commands (N, 2) in [-1, 1] through the thruster lag (over dt) and the mixers into F, T."""
        alpha = self._lag(dt)
        if alpha is not None:
            self.cmd += alpha * (target - self.cmd)
        else:
            self.cmd[:] = target
        last = self._last_cmd
        cmd = self.cmd.tolist()      # Python floats: indexing numpy element by element costs more
        u = None
        Fs, Ts = self.F.tolist(), self.T.tolist()   # written back at once (one numpy call, not one per hull)
        changed = False
        for k in range(self.n):
            a, b = cmd[k]
            if self.is_skid[k]:
                if last[k] != (a, b):   # skid F, T depend on the commands only
                    Fs[k], Ts[k] = self.mixers[k].to_forces(a, b)
                    last[k] = (a, b)
                    changed = True
            else:
                if u is None:
                    u = self.state[:, 3].tolist()
                Fs[k], Ts[k] = self.mixers[k].to_forces(a, b, u[k])
                changed = True
        if changed:
            self.F[:] = Fs
            self.T[:] = Ts

    def advance(self, dt: float, forces=None) -> None:
        """Integrate dt: with F, T held, or with ``forces(t_offset, state) -> (F, T)`` at every RK4 stage."""
        if self.water.varying:
            self.current = np.array(self.water.current_at(self.t), dtype=float)
        current = self.current if self.has_current else None
        wind = self.wind_en if self.has_wind else None
        bf = self.body_force
        F, T, sway = (self.F, self.T, None) if bf is None else (self.F + bf[:, 0], self.T + bf[:, 2], bf[:, 1])
        if forces is None and self.n <= SCALAR_MAX_N:
            try:   # Python floats raise no numpy warnings: no errstate to enter (it costs ~4 us a step)
                self.state = rk4_step_scalar(self.state, F, T, self.fp, dt, current, wind, sway)
                self.t += dt
                return
            except ValueError:   # a diverged hull (see rk4_step_scalar): numpy's path below makes it NaN
                pass
        with np.errstate(all="ignore"):   # a diverged hull becomes NaN; the caller looks at it
            if forces is None:
                self.state = rk4_step(self.state, F, T, self.fp, dt, current, wind, sway)
            else:
                def f(t, x):
                    Fs, Ts = forces(t, x)
                    return derivatives(x, np.asarray(Fs, dtype=float), np.asarray(Ts, dtype=float), self.fp,
                                       current, wind, sway)
                self.state = rk4(f, 0.0, self.state, dt)
        self.t += dt

    def step(self, target: np.ndarray, dt: float) -> None:
        """``actuate`` then ``advance``: one step of dt with actuator command targets (N, 2)."""
        self.actuate(target, dt)
        self.advance(dt)

    def ground_velocity(self) -> np.ndarray:
        """(N, 2) world (east, north) velocity over ground: R(theta) [u, v] + current."""
        th, u, v = self.state[:, 2], self.state[:, 3], self.state[:, 4]
        c, s = np.cos(th), np.sin(th)
        out = np.stack([u * c - v * s, u * s + v * c], axis=1)
        return out + self.current if self.has_current else out

    def measure(self) -> np.ndarray:
        """(N, 6) what each hull's sensors see, exact: x, y, theta, ground velocity (east, north), r."""
        if self.n <= SCALAR_MAX_N:
            try:
                return self._measure_scalar()
            except ValueError:   # math.cos of an infinity: numpy's path gives NaN
                pass
        return self._measure_vectorised()

    def _measure_vectorised(self) -> np.ndarray:
        st = self.state
        out = np.empty_like(st)
        out[:, :3] = st[:, :3]
        out[:, 3:5] = self.ground_velocity()
        out[:, 5] = st[:, 5]
        return out

    def _measure_scalar(self) -> np.ndarray:
        """``measure`` on Python floats for a few hulls (numpy's dozen calls cost more than the arithmetic):
        the same operations as ``ground_velocity``, so the same values."""
        cur = np.asarray(self.current, dtype=float).reshape(-1, 2).tolist() if self.has_current else None
        if cur is not None and len(cur) == 1:
            cur = cur * self.n
        out = []
        for k, (x, y, th, u, v, r) in enumerate(self.state.tolist()):
            c, s = math.cos(th), math.sin(th)
            ve, vn = u * c - v * s, u * s + v * c
            if cur is not None:
                ve, vn = ve + cur[k][0], vn + cur[k][1]
            out.append((x, y, th, ve, vn, r))
        return np.array(out, dtype=float).reshape(self.n, 6)
