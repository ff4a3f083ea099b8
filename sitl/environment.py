"""Simulator-only settings: the ``sitl:`` block of a fleet YAML (rate, sysids), the fleet's ``environment:``
(``usvctl.core.environment``, the same block ``usvctl sim`` and ``check`` read), and the link faults.

    sitl:
      rate_hz: 50               # autopilot loop and physics rate (telemetry up to min(50, rate) Hz);
                                # 50 Hz is ArduPilot Rover's SCHED_LOOP_RATE default
                                # (libraries/AP_Scheduler/AP_Scheduler.cpp, SCHEDULER_DEFAULT_LOOP_RATE)
      sysids: {1: 1, 2: 2}      # boat id -> MAVLink system id (default: 1..N in file order)

The water (current, wind) and the thruster lag go to the core plant, the sensor noise to the core's
``Sensors``; the telemetry latency and loss act on the MAVLink frames (``LinkFaults``): every outgoing frame
is delivered ``latency_s`` of simulated time later, and dropped with probability ``loss`` (per frame, per
link). Every random draw comes from numpy Generators seeded with the environment's ``seed``, in a fixed
order, so that a lockstep run is bit-for-bit repeatable. Flags (``--current``, ``--noise-pos``, ...)
override the file.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from usvctl.core.environment import Environment


@dataclass
class SimSettings:
    rate_hz: float = 50.0
    sysids: dict[int, int] = field(default_factory=dict)
    env: Environment = field(default_factory=Environment)

    @property
    def dt_us(self) -> int:
        return int(round(1e6 / self.rate_hz))


class LinkFaults:
    """Seeded frame loss and latency for the outgoing side of every link."""

    def __init__(self, env: Environment):
        self.loss = env.loss
        self.latency_us = int(round(env.latency_s * 1e6))
        self.rng = np.random.default_rng([env.seed, 2])

    def dropped(self) -> bool:
        return self.loss > 0.0 and self.rng.random() < self.loss
