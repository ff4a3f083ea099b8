"""Truth physics of the simulated fleet: ``usvctl.core.model`` (seed Eq. 1, RK4) driven through ``usvctl.core.mixer``.

Per tick, for all N boats at once (only the mixer call is per boat, its API is scalar):

1. ESC / servo: the PWM an autopilot outputs becomes a normalised command in [-1, 1]
   ((pwm - trim)/(max - trim) above trim, (pwm - trim)/(trim - min) below) -- ``esc_command``;
2. first-order actuator lag, exact discretisation c += (1 - exp(-dt/tau)) (c_cmd - c);
3. mixer: skid ``TwinThrusters.to_forces(left, right)``, rudder boat
   ``PropellerRudder.to_forces(throttle, rudder, u)`` (thrust limits are the mixer's curves);
4. environment: uniform current (world) and a wind force rotated into the body frame;
5. ``usvctl.core.model.rk4_step`` with F, T held over the step.
"""

from __future__ import annotations

import numpy as np

from usvctl.core.mixer import TwinThrusters
from usvctl.core.model import FleetParams, rk4_step

from sitl.environment import SimSettings
from sitl.fleet_file import BoatSpec


class Fleet:
    """State (N, 6) rows [x, y, theta, u, v, r] (core frame) and what drives it."""

    def __init__(self, boats: list[BoatSpec], settings: SimSettings):
        self.n = len(boats)
        self.state = np.array([b.initial for b in boats], dtype=float)
        self.fp = FleetParams([b.vessel for b in boats])
        self.mixers = [b.mixer for b in boats]
        self.is_skid = [isinstance(m, TwinThrusters) for m in self.mixers]
        self.cmd = np.zeros((self.n, 2))       # lagged actuator commands
        self.F = np.zeros(self.n)
        self.T = np.zeros(self.n)
        self._last_cmd: list = [None] * self.n   # per boat: the commands F, T were computed for
        self.tau = np.full(self.n, settings.thruster_tau_s)  # per boat (parameter SIM_THR_TC)
        self.current = np.tile(np.array(settings.current_en, dtype=float), (self.n, 1))
        self.has_current = bool(np.any(self.current != 0.0))
        self.wind_en = np.array(settings.wind_force_en(), dtype=float)
        self.has_wind = bool(np.any(self.wind_en != 0.0))

    def set_mixer(self, k: int, mixer) -> None:
        self.mixers[k] = mixer
        self.is_skid[k] = isinstance(mixer, TwinThrusters)
        self._last_cmd[k] = None

    def _external(self) -> np.ndarray | None:
        if not self.has_wind:
            return None
        th = self.state[:, 2]
        c, s = np.cos(th), np.sin(th)
        fe, fn = self.wind_en
        ext = np.zeros((self.n, 3))
        ext[:, 0] = fe * c + fn * s
        ext[:, 1] = -fe * s + fn * c
        return ext

    def step(self, target: np.ndarray, dt: float) -> None:
        """Advance dt seconds with actuator command targets (N, 2) in [-1, 1]."""
        if np.any(self.tau > 0.0):
            with np.errstate(divide="ignore"):
                alpha = np.where(self.tau > 0.0, 1.0 - np.exp(-dt / np.where(self.tau > 0, self.tau, 1.0)), 1.0)
            self.cmd += alpha[:, None] * (target - self.cmd)
        else:
            self.cmd[:] = target
        u = self.state[:, 3]
        last = self._last_cmd
        for k in range(self.n):
            a, b = float(self.cmd[k, 0]), float(self.cmd[k, 1])
            if self.is_skid[k]:
                if last[k] != (a, b):   # skid F, T depend on the commands only
                    self.F[k], self.T[k] = self.mixers[k].to_forces(a, b)
                    last[k] = (a, b)
            else:
                self.F[k], self.T[k] = self.mixers[k].to_forces(a, b, float(u[k]))
        self.state = rk4_step(self.state, self.F, self.T, self.fp, dt,
                              self.current if self.has_current else None, self._external())

    def ground_velocity(self) -> np.ndarray:
        """(N, 2) world (east, north) velocity over ground: R(theta) [u, v] + current."""
        th, u, v = self.state[:, 2], self.state[:, 3], self.state[:, 4]
        c, s = np.cos(th), np.sin(th)
        out = np.stack([u * c - v * s, u * s + v * c], axis=1)
        return out + self.current if self.has_current else out
