"""Zero dynamics (heading and sway) of l-psi and l-l, seed Sec. 3.2 and 3.4, against the simulation.

With the outputs held, the heading difference delta = wrap(theta_leader - theta_follower) is not
controlled; the seed shows it settles to an equilibrium: on a circle to delta_e of (corrected) Eq. 19,
which ``usvctl.core.zero_dynamics.lpsi_circle_equilibrium`` computes with the steady surge u2 and sway v2,
and on a straight line to 0 (Eq. 24 for l-psi, Eq. 39 for l-l).

Settling tolerance 1e-4 rad (the brief's): the zero dynamics are a stable system driven by the output
errors, which decay like t exp(-lambda t) with lambda = 0.4 under continuous evaluation. Under the
product's default zero-order hold at 20 Hz the critically damped double pole at -lambda is perturbed by
O(dt) and, being double, splits by O(sqrt(dt)): the slowest mode is then about 0.27 1/s at d = 2 (it
approaches 0.4 as sqrt(dt) when the controller rate rises: 0.27, 0.30, 0.32, 0.34 1/s at 20, 40, 80,
160 Hz), so the circle runs last 60 s, not the seed's 40 s: after 55 s at >= 0.25 1/s an O(1) initial
deviation is down by exp(-13.75) ~ 1e-6, two orders below 1e-4. RK4 (dt = 0.05 s with inputs held, or
0.01 s continuous) does not move the equilibrium: at it the body velocities and F, T are constant, so
every RK4 stage of Eq. 1's dynamics vanishes; only the kinematics' O((omega dt)^5) ~ 3e-8 per step local
error remains, corrected by the output feedback. We require |delta - delta_e| <= 1e-4 over the whole
last 5 s, i.e. settled, not passing through.
The steady u2, v2 then lie within |d(u2, v2)/d delta| * 1e-4 of the equilibrium: from Eq. 16,
|du2/d delta| <= s1 + l |omega| = 10.7 m/s per rad and |dv2/d delta| = m11 |omega| / d22 |du2/d delta|
<= 13.5 m/s per rad, so 2e-3 m/s bounds both with margin.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl import config

from usvctl.offline import sim
from usvctl.core.frames import wrap_pi
from usvctl.core.model import VesselParams
from usvctl.core.zero_dynamics import lpsi_circle_equilibrium

SCENARIOS = Path(__file__).resolve().parent.parent / "config" / "scenarios"
CIRCLE = SCENARIOS / "seed-4.1-lpsi-circle.yaml"
LINES = SCENARIOS / "seed-4.2-ll-line.yaml"
SETTLE_RAD = 1e-4
SETTLE_VEL = 2e-3    # m/s, see the module docstring
LAST = 5.0           # s: the window that must stay settled
CIRCLE_DURATION = 60.0   # s, see the module docstring (slowest mode under 20 Hz zero-order hold)
MODES = [("zoh", 0.05), ("continuous", 0.01)]


def _circle_scenario(d: float, mode: str, dt: float):
    data = yaml.safe_load(CIRCLE.read_text())
    data["defaults"]["d"] = d
    data["sim"] = {"evaluation": mode, "dt": dt}
    data["duration"] = CIRCLE_DURATION
    sc = config.scenario_from_dict(data, str(CIRCLE))
    assert sc.boat(2).d == d and sc.formation.members[2].d == d
    return sc


def _delta(res, leader: int, follower: int) -> np.ndarray:
    th1 = res.states[:, res.column(leader), 2]
    th2 = res.states[:, res.column(follower), 2]
    return np.array([wrap_pi(a - b) for a, b in zip(th1, th2)])


def _window(res) -> np.ndarray:
    return res.t >= res.t[-1] - LAST


def test_seed_circle_file_is_the_seed_geometry():
    sc = config.load_scenario(CIRCLE)
    q = sc.boat(1).trajectory.at(0.0)
    assert math.hypot(q.vx, q.vy) == pytest.approx(9.42, abs=1e-12)
    assert q.heading()[1] == pytest.approx(9.42 / 15.0, abs=1e-12)
    want_l, want_psi = sc.formation.desired(2, 0.0)
    assert (want_l.value, want_psi.value) == (2.0, math.pi / 2)
    assert sc.duration >= 40.0


@pytest.mark.parametrize("mode,dt", MODES)
@pytest.mark.parametrize("d", [0.5, 1.0, 2.0])
def test_lpsi_circle_heading_settles_to_eq19(d, mode, dt):
    sc = _circle_scenario(d, mode, dt)
    follower = sc.boat(2)
    q = sc.boat(1).trajectory.at(0.0)
    s1, omega = math.hypot(q.vx, q.vy), q.heading()[1]
    want_l, want_psi = sc.formation.desired(2, 0.0)
    delta_e, u2_e, v2_e = lpsi_circle_equilibrium(follower.vessel, d, s1, omega, want_l.value, want_psi.value)
    res = sim.simulate(sc)
    assert all(g is None for g in res.boats[2].guards)
    w = _window(res)
    dev = np.array([wrap_pi(x - delta_e) for x in _delta(res, 1, 2)[w]])
    assert np.max(np.abs(dev)) <= SETTLE_RAD, f"d = {d}: delta - delta_e up to {np.max(np.abs(dev)):.2e} rad"
    st = res.states[w, res.column(2)]
    assert np.max(np.abs(st[:, 3] - u2_e)) <= SETTLE_VEL, "steady surge u2"
    assert np.max(np.abs(st[:, 4] - v2_e)) <= SETTLE_VEL, "steady sway v2"
    # turning with the leader: r2 = omega (the premise of Eq. 16-18); 1e-4 rad/s ~ the settled delta's rate
    assert np.max(np.abs(st[:, 5] - omega)) <= SETTLE_RAD


@pytest.mark.parametrize("mode,dt", MODES)
def test_ll_lines_heading_settles_to_eq39(mode, dt):
    data = yaml.safe_load(LINES.read_text())
    data["sim"] = {"evaluation": mode, "dt": dt}
    sc = config.scenario_from_dict(data, str(LINES))
    headings = {sc.boat(i).trajectory.at(0.0).heading()[0] for i in (1, 2)}
    assert headings == {0.0}  # the two leaders on parallel lines, theta10 = theta20
    res = sim.simulate(sc)
    w = _window(res)
    delta = _delta(res, 1, 3)[w]
    assert np.max(np.abs(delta)) <= SETTLE_RAD, f"delta13 up to {np.max(np.abs(delta)):.2e} rad"
    assert np.max(np.abs(_delta(res, 2, 3)[w])) <= SETTLE_RAD
    st = res.states[w, res.column(3)]
    # on a line v3 = 0, r3 = 0 and u3 = the leaders' speed (Sec. 3.2.2); delta <= 1e-4 bounds them by
    # u1 * 1e-4 = 1.4e-4 m/s: use SETTLE_VEL
    assert np.max(np.abs(st[:, 4])) <= SETTLE_VEL and np.max(np.abs(st[:, 3] - 1.4)) <= SETTLE_VEL
    assert np.max(np.abs(st[:, 5])) <= SETTLE_RAD


def _lpsi_line(mode: str, dt: float, d: float, heading_deg: float) -> dict:
    return {
        "name": "lpsi-line", "duration": 60,
        "sim": {"evaluation": mode, "dt": dt},
        "defaults": {"d": d, "lambda": [0.4, 0.6]},
        "boats": [
            {"id": 1, "law": "virtual",
             "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": heading_deg, "speed": 2.0}},
            {"id": 2, "law": "lpsi", "neighbours": [1], "initial": {"x": -6, "y": -1, "heading_deg": 0, "u": 1.0}},
        ],
        "shapes": {"follow": {2: {"l": 3.0, "psi_deg": 135}}},
        "schedule": [{"at": 0, "shape": "follow"}],
    }


@pytest.mark.parametrize("mode,dt", MODES)
@pytest.mark.parametrize("d,heading_deg", [(1.0, 30.0), (0.5, -120.0)])
def test_lpsi_line_heading_settles_to_eq24(mode, dt, d, heading_deg):
    sc = config.scenario_from_dict(_lpsi_line(mode, dt, d, heading_deg))
    res = sim.simulate(sc)
    assert all(g is None for g in res.boats[2].guards)
    w = _window(res)
    th10 = math.radians(heading_deg)
    assert np.max(np.abs([wrap_pi(a - th10) for a in res.states[w, 0, 2]])) < 1e-12
    delta = _delta(res, 1, 2)[w]
    assert np.max(np.abs(delta)) <= SETTLE_RAD, f"delta12 up to {np.max(np.abs(delta)):.2e} rad"
    st = res.states[w, res.column(2)]
    assert np.max(np.abs(st[:, 4])) <= SETTLE_VEL and np.max(np.abs(st[:, 3] - 2.0)) <= SETTLE_VEL
    assert np.max(np.abs(st[:, 5])) <= SETTLE_RAD


# ---------------------------------------------------------------- the equilibrium itself -----------------


def _check_equilibrium(vp: VesselParams, d, s1, omega, l, psi, theta1=0.3):
    """Independent check of (delta, u2, v2) from Eq. 1 and the velocity of p, no formula of the module.

    1. Eq. 1 sway with v2' = 0 and r2 = omega: m11 u2 omega + d22 v2 = 0.
    2. p = q1 + l e(theta1 + psi) moves with s1 e(theta1) + l omega n(theta1 + psi) (leader on its circle,
       outputs held); seen in the follower's body frame (theta2 = theta1 - delta) that is the velocity of a
       point d ahead of the centre of mass: (u2, v2 + d omega).
    Rounding: each side is a handful of operations on numbers of size <= s1 + l|omega| + d|omega| and
    m11 |u2 omega|, so 1e-12 of those scales is far above double rounding (~1e-15) and far below any error.
    """
    delta, u2, v2 = lpsi_circle_equilibrium(vp, d, s1, omega, l, psi)
    assert -math.pi <= delta < math.pi
    sway_scale = vp.m11 * abs(u2 * omega) + vp.d22 * abs(v2)
    assert abs(vp.m11 * u2 * omega + vp.d22 * v2) <= 1e-12 * max(sway_scale, 1.0)
    beta = theta1 + psi
    vx = s1 * math.cos(theta1) - l * omega * math.sin(beta)
    vy = s1 * math.sin(theta1) + l * omega * math.cos(beta)
    theta2 = theta1 - delta
    c, s = math.cos(theta2), math.sin(theta2)
    body = (c * vx + s * vy, -s * vx + c * vy)
    scale = abs(s1) + abs(l * omega) + abs(d * omega) + 1.0
    assert abs(body[0] - u2) <= 1e-12 * scale
    assert abs(body[1] - (v2 + d * omega)) <= 1e-12 * scale
    return delta, u2, v2


@pytest.mark.parametrize("d", [0.5, 1.0, 2.0])
def test_circle_equilibrium_balances_eq1_seed_numbers(d):
    vp = VesselParams()
    for theta1 in (0.0, 0.3, -2.5):  # the relative equilibrium does not depend on where the leader is
        _check_equilibrium(vp, d, 9.42, 9.42 / 15.0, 2.0, math.pi / 2, theta1)


def test_circle_equilibrium_balances_eq1_random():
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(400):
        vp = VesselParams(*rng.uniform(20, 500, 3), *rng.uniform(5, 200, 3))
        args = (float(rng.uniform(0.1, 3.0)), float(rng.uniform(0.5, 12.0)), float(rng.uniform(-1.0, 1.0)),
                float(rng.uniform(0.5, 10.0)), float(rng.uniform(-math.pi, math.pi)))
        try:
            _check_equilibrium(vp, *args, theta1=float(rng.uniform(-math.pi, math.pi)))
        except ValueError:
            continue  # no (stable) steady state for these numbers: documented behaviour
        checked += 1
    assert checked > 200
