"""What N hulls' sensors report: the exact measurement with seeded noise, late, sometimes lost.

The plant's exact measurement (``Plant.measure``: x, y, theta, ground velocity, r) gets Gaussian noise of
the environment's 1-sigma ``noise.position_m`` on x, y and ``noise.heading_deg`` on theta, drawn from a
numpy Generator seeded with the environment's seed, one (N, 3) draw per sample in a fixed order (so a run
repeats bit for bit). ``usvctl sim`` also delays each sample by ``latency_s`` and loses it with
probability ``loss`` per hull (``deliver``); ``usv-sitl`` applies only the noise here, and its latency and
loss to the MAVLink frames themselves (its link faults).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from usvctl.core.environment import Environment


class Sensors:
    def __init__(self, n: int, env: Environment):
        self.n = n
        self.sigma = np.array([env.noise_position_m, env.noise_position_m, math.radians(env.noise_heading_deg)])
        self.noisy = bool(np.any(self.sigma > 0))
        self.rng = np.random.default_rng([env.seed, 1])
        self.loss_rng = np.random.default_rng([env.seed, 3])
        self.latency_s, self.loss = env.latency_s, env.loss
        self.current = np.zeros((n, 3))
        self._queue: deque = deque()

    def draw(self) -> np.ndarray:
        """The next (N, 3) noise draw [d_east, d_north, d_theta] (zeros when there is no noise)."""
        if self.noisy:
            self.current = self.rng.standard_normal(self.current.shape) * self.sigma
        return self.current

    def observe(self, exact: np.ndarray) -> np.ndarray:
        """(N, 6) measurement: the exact one with this sample's noise on x, y and theta."""
        out = exact.copy()
        if self.noisy:
            out[:, :3] += self.draw()
        return out

    def deliver(self, t: float, exact: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
        """Sample at time t; returns the sample that arrives now, ``(stamp, measurement (N, 6), received (N,))``,
        or None while the first one is still on its way. ``received`` is False for a hull whose sample was lost."""
        received = np.ones(self.n, dtype=bool) if self.loss <= 0 else self.loss_rng.random(self.n) >= self.loss
        self._queue.append((t, self.observe(exact), received))
        due = None
        while self._queue and self._queue[0][0] <= t - self.latency_s + 1e-9:
            due = self._queue.popleft()
        return due
