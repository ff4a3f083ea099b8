"""Simulator-only settings (the ``sitl:`` block of a fleet YAML, or flags): environment and link faults.

All off by default. Every random draw comes from numpy Generators seeded with ``seed``, in a fixed
order, so that a lockstep run is bit-for-bit repeatable:

    sitl:
      rate_hz: 50               # autopilot loop and physics rate (telemetry up to min(50, rate) Hz);
                                # 50 Hz is ArduPilot Rover's SCHED_LOOP_RATE default
                                # (libraries/AP_Scheduler/AP_Scheduler.cpp, SCHEDULER_DEFAULT_LOOP_RATE)
      seed: 1
      current: {east: 0.0, north: 0.0}        # uniform water current, world frame [m/s]
      wind: {speed: 0.0, from_deg: 0.0, coeff: 1.0}
            # a constant force coeff * speed^2 [N] on every hull, blowing FROM from_deg (clockwise
            # from North, meteorological), on every hull (usvctl.core.plant.Water)
      noise: {position_m: 0.0, heading_deg: 0.0}  # 1-sigma Gaussian on reported position / heading
      latency_s: 0.0            # every outgoing frame is delivered this much simulated time later
      loss: 0.0                 # probability that an outgoing frame is dropped (per frame, per link)
      thruster_tau_s: 0.0       # first-order lag of every actuator command (0 = none)
      sysids: {1: 1, 2: 2}      # boat id -> MAVLink system id (default: 1..N in file order)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usvctl.core.plant import Water



@dataclass
class SimSettings:
    rate_hz: float = 50.0
    seed: int = 1
    current_en: tuple[float, float] = (0.0, 0.0)
    wind_speed: float = 0.0
    wind_from_deg: float = 0.0
    wind_coeff: float = 1.0
    noise_position_m: float = 0.0
    noise_heading_deg: float = 0.0
    latency_s: float = 0.0
    loss: float = 0.0
    thruster_tau_s: float = 0.0
    sysids: dict[int, int] = field(default_factory=dict)

    def water(self) -> Water:
        """The current and wind of these settings, as the core plant takes them."""
        return Water(tuple(self.current_en), self.wind_speed, self.wind_from_deg, self.wind_coeff)

    @property
    def dt_us(self) -> int:
        return int(round(1e6 / self.rate_hz))


class Noise:
    """Seeded sensor noise: one (N, 3) draw [d_east, d_north, d_heading] per tick when enabled."""

    def __init__(self, settings: SimSettings, n: int):
        self.sigma = np.array([settings.noise_position_m, settings.noise_position_m,
                               math.radians(settings.noise_heading_deg)])
        self.enabled = bool(np.any(self.sigma > 0))
        self.rng = np.random.default_rng([settings.seed, 1])
        self.current = np.zeros((n, 3))

    def draw(self) -> np.ndarray:
        if self.enabled:
            self.current = self.rng.standard_normal(self.current.shape) * self.sigma
        return self.current


class LinkFaults:
    """Seeded frame loss and latency for the outgoing side of every link."""

    def __init__(self, settings: SimSettings):
        self.loss = settings.loss
        self.latency_us = int(round(settings.latency_s * 1e6))
        self.rng = np.random.default_rng([settings.seed, 2])

    def dropped(self) -> bool:
        return self.loss > 0.0 and self.rng.random() < self.loss
