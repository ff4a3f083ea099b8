"""usv-sitl --underway-until-armed (Options.underway_until_armed): until its autopilot is first armed, a boat of
a fleet file with a formation path and a start keeps its initial state relative to the path (it moves and turns
with the path's point and tangent, heading offset and all); a boat of a SITL-only fleet keeps its initial
heading and body velocity, carried over the ground by that velocity plus the current. Once armed it is the
physics' for good. Without the option a disarmed boat coasts down (linear drag, u' = -d11 / m11 u with
thrusters at trim: the default hull's m11 / d11 = 200 / 70 s)."""

from __future__ import annotations

import math

import pytest

from sitl.fleet_file import fleet_from_dict
from sitl.sim import Options, Simulator
from sitl_helpers import free_base_port
from usvctl.core.trajectory import from_config as path_from_config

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


# a fleet file: a virtual leader on a parabola (it turns and changes speed), one boat 10 deg off its heading
START = 1767225605.0
LEAD = 5.0                      # the SITL's epoch is 5 s before the schedule's t = 0
PATH = {"kind": "parabola", "vertex": [40, -16], "axis_deg": 0, "curvature": 0.01, "speed": 1.0, "t_vertex": 40}


def formation_simulator() -> Simulator:
    doc = {"name": "carry", "duration": 60, "start": START,
           "environment": {"current": {"east": CURRENT[0], "north": CURRENT[1]}},
           "boats": [{"id": 1, "law": "virtual", "trajectory": PATH},
                     {"id": 2, "law": "lpsi", "neighbours": [1], "initial": {"slot_offset": [-1.0, 0.5],
                                                                           "heading_offset_deg": 10}}],
           "shapes": {"one": {2: {"l": 6.0, "psi_deg": 150.0}}}, "schedule": [{"at": 0, "shape": "one"}]}
    sim = Simulator(fleet_from_dict(doc, "carry.yaml"),
                    Options(base_port=free_base_port(1), underway_until_armed=True, epoch_s=START - LEAD))
    sim.open()
    return sim


def _in_path_frame(path, t: float, x: float, y: float, theta: float, ve: float, vn: float):
    """(along, across, heading less the path's, ground speed / the path's speed) of a boat at schedule time t."""
    q = path.at(t)
    th = q.heading()[0]
    c, s = math.cos(th), math.sin(th)
    dx, dy = x - q.x, y - q.y
    return c * dx + s * dy, -s * dx + c * dy, theta - th, math.hypot(ve, vn) / math.hypot(q.vx, q.vy)


def test_a_disarmed_boat_of_a_formation_keeps_its_place_relative_to_the_path():
    """Its offset from the path's point in the path's frame, its heading less the path's and its ground speed
    in proportion to the path's stay what they were at the SITL's t = 0 (the path turns by about 8 deg and
    slows in these 20 s; straight on, the 10 deg heading offset alone would take the boat 20 x 1.3 x sin 10 deg
    = 4.5 m across)."""
    sim = formation_simulator()
    path = path_from_config(PATH)
    try:
        seen = []
        for t in (0.0, 8.0, 20.0):
            ticks(sim, t - sim.t_us / 1e6)
            x, y, th, u, v, _ = sim.plant.state[0]
            ve = u * math.cos(th) - v * math.sin(th) + CURRENT[0]
            vn = u * math.sin(th) + v * math.cos(th) + CURRENT[1]
            seen.append(_in_path_frame(path, sim.t_us / 1e6 - LEAD, x, y, th, ve, vn))
    finally:
        sim.close()
    turned = path.at(20.0 - LEAD).heading()[0] - path.at(-LEAD).heading()[0]
    assert abs(math.degrees(turned)) > 5.0, turned       # the path does turn here
    for later in seen[1:]:
        assert later == pytest.approx(seen[0], abs=1e-9)
    # the fleet file's initial state (of its t = 0, 10 deg off the path there) is where the SITL starts, at -LEAD
    off = path.at(0.0).heading()[0] + math.radians(10.0) - path.at(-LEAD).heading()[0]
    assert abs(seen[0][1]) > 1.0 and seen[0][2] == pytest.approx(off, abs=1e-9)
