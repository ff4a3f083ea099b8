"""The water a fleet sails in and what its sensors and links do: the ``environment:`` block of a scenario or
fleet file, the same in ``usvctl sim``, ``usvctl check`` and ``usv-sitl``.

    environment:
      current: {east: 0.3, north: 0.0,       # m/s, where the water flows to (world frame)
                vary: {amplitude: 0.05, period_s: 600}}   # optional: a component of this size turning
                                                         # once per period (a slowly varying current)
      wind: {speed: 6, from_deg: 270, coeff: 1.5}   # force coeff * speed^2 [N] on every hull, blowing FROM
                                                    # from_deg (clockwise from North, meteorological)
      noise: {position_m: 0.3, heading_deg: 1.0}   # 1-sigma Gaussian on the reported position and heading
      latency_s: 0.1            # telemetry reaches the controller this much later
      loss: 0.02                # probability that a telemetry sample is lost
      thruster_tau_s: 0.2       # first-order lag of every actuator command (the real thrusters)
      seed: 1                   # every random draw, so that a run repeats

All zero (still water, exact sensors) when absent. The hull itself is the boat's ``vessel:`` and
``actuators:`` (the controllers' model) unless a ``truth:`` block says otherwise (see usvctl.config).
Pure module: numbers in, numbers out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Water:
    """What the water and the air do to every hull: a uniform current (optionally slowly turning) and a
    constant wind."""

    current_en: tuple[float, float] = (0.0, 0.0)    # m/s, east and north, where the water flows to
    vary_amplitude: float = 0.0                     # m/s of a component that turns once per vary_period_s
    vary_period_s: float = 0.0
    wind_speed: float = 0.0                         # m/s
    wind_from_deg: float = 0.0                      # bearing it blows from, clockwise from North
    wind_coeff: float = 1.0                         # N / (m/s)^2: force = coeff * speed^2

    @property
    def varying(self) -> bool:
        return self.vary_amplitude > 0.0 and self.vary_period_s > 0.0

    def current_at(self, t: float) -> tuple[float, float]:
        """The current at time t: the mean plus the turning component (east, north)."""
        if not self.varying:
            return self.current_en
        w = 2.0 * math.pi * t / self.vary_period_s
        return (self.current_en[0] + self.vary_amplitude * math.cos(w),
                self.current_en[1] + self.vary_amplitude * math.sin(w))

    def wind_force_en(self) -> tuple[float, float]:
        """World (east, north) wind force [N]: it pushes toward from_deg + 180."""
        f = self.wind_coeff * self.wind_speed ** 2
        to = math.radians(self.wind_from_deg + 180.0)  # compass bearing the force points to
        return f * math.sin(to), f * math.cos(to)

    @property
    def still(self) -> bool:
        return self.current_en == (0.0, 0.0) and not self.varying and self.wind_speed == 0.0


@dataclass(frozen=True)
class Environment:
    """The whole ``environment:`` block: the water, the sensors' faults, the thrusters' lag, the seed."""

    water: Water = Water()
    noise_position_m: float = 0.0
    noise_heading_deg: float = 0.0
    latency_s: float = 0.0
    loss: float = 0.0
    thruster_tau_s: float = 0.0
    seed: int = 1

    @classmethod
    def from_config(cls, raw: dict | None) -> Environment:
        """From a schema-validated ``environment:`` mapping (absent keys: still water, exact sensors)."""
        raw = raw or {}
        cur, wind, noise = raw.get("current", {}), raw.get("wind", {}), raw.get("noise", {})
        vary = cur.get("vary", {})
        water = Water((float(cur.get("east", 0.0)), float(cur.get("north", 0.0))),
                      float(vary.get("amplitude", 0.0)), float(vary.get("period_s", 0.0)),
                      float(wind.get("speed", 0.0)), float(wind.get("from_deg", 0.0)), float(wind.get("coeff", 1.0)))
        return cls(water, float(noise.get("position_m", 0.0)), float(noise.get("heading_deg", 0.0)),
                   float(raw.get("latency_s", 0.0)), float(raw.get("loss", 0.0)),
                   float(raw.get("thruster_tau_s", 0.0)), int(raw.get("seed", 1)))
