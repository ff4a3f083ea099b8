"""usv-sitl --underway-until-armed (Options.underway_until_armed): a boat keeps its initial heading and body
velocity until its autopilot is first armed, carried over the ground by that velocity plus the current;
once armed it is the physics' for good. Without the option a disarmed boat coasts down (linear drag,
u' = -d11 / m11 u with thrusters at trim: the default hull's m11 / d11 = 200 / 70 s)."""

from __future__ import annotations

import math

import pytest

from sitl.fleet_file import fleet_from_dict
from sitl.sim import Options, Simulator
from sitl_helpers import free_base_port

U0, HEADING_DEG, CURRENT = 1.2, 30.0, (0.3, -0.2)


def simulator(underway: bool) -> Simulator:
    doc = {"environment": {"current": {"east": CURRENT[0], "north": CURRENT[1]}},
           "boats": [{"id": 2, "initial": {"x": 10.0, "y": -4.0, "heading_deg": HEADING_DEG, "u": U0, "v": 0.1}}]}
    sim = Simulator(fleet_from_dict(doc, "underway.yaml"),
                    Options(base_port=free_base_port(1), underway_until_armed=underway))
    sim.open()
    return sim


def ticks(sim: Simulator, seconds: float) -> None:
    for _ in range(int(round(seconds / sim.dt))):
        sim.tick()


def test_a_disarmed_boat_keeps_its_initial_motion_and_the_current_carries_it():
    sim = simulator(underway=True)
    try:
        ticks(sim, 5.0)
        x, y, th, u, v, r = sim.plant.state[0]
    finally:
        sim.close()
    c, s = math.cos(math.radians(HEADING_DEG)), math.sin(math.radians(HEADING_DEG))
    ve, vn = U0 * c - 0.1 * s + CURRENT[0], U0 * s + 0.1 * c + CURRENT[1]
    assert (x, y) == pytest.approx((10.0 + 5.0 * ve, -4.0 + 5.0 * vn), abs=1e-9)   # exact: constant velocity
    assert (th, u, v, r) == pytest.approx((math.radians(HEADING_DEG), U0, 0.1, 0.0), abs=1e-12)


def test_the_first_arm_releases_the_boat_to_the_physics_for_good():
    sim = simulator(underway=True)
    try:
        ticks(sim, 1.0)
        sim.boats[0].ap.arm(True)          # neutral sticks: thrusters at trim, so the hull coasts down
        ticks(sim, 2.0)
        sim.boats[0].ap.arm(False)
        ticks(sim, 2.0)                    # disarmed again: still the physics', not carried
        u = sim.plant.state[0, 3]
    finally:
        sim.close()
    decay = math.exp(-70.0 / 200.0 * 4.0)   # 4 s of drag since the arm (the sway coupling is second order)
    assert u == pytest.approx(U0 * decay, rel=0.05)
    assert not sim.underway.any()


def test_without_the_option_a_disarmed_boat_coasts_down():
    sim = simulator(underway=False)
    try:
        ticks(sim, 5.0)
        u = sim.plant.state[0, 3]
    finally:
        sim.close()
    assert u == pytest.approx(U0 * math.exp(-70.0 / 200.0 * 5.0), rel=0.05)


def test_the_flag_reaches_the_simulator_s_options():
    from sitl.cli import build_parser, configure
    for argv, want in ((["--vessels", "1", "--underway-until-armed"], True), (["--vessels", "1"], False)):
        _, opts = configure(build_parser().parse_args(argv))
        assert opts.underway_until_armed is want
