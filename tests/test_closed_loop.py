"""Closed-loop proof of the error dynamics: with the laws evaluated continuously (at every RK4 stage) and
actuators that never saturate, every output error follows the exact solution of Eq. 8 / Eq. 31,

    e'' + 2 lambda e' + lambda^2 e = 0   =>   e(t) = (e0 + (e0' + lambda e0) t) exp(-lambda t).

Seed Sec. 4.1 (l-psi behind a virtual leader on a circle R = 15 m at 9.42 m/s) and Sec. 4.2 (l-l behind
two virtual leaders on parallel lines at 1.4 m/s, l = 4 m), run through ``usvctl.offline.sim.simulate`` with
``evaluation="continuous"`` and dt = 0.005 s for 30 s. The gains are distinct (lambda1 != lambda2) so
that a law applying lambda1 to the second output, or lambda2 to the first, fails: the two exponentials
differ by a factor exp(-|lambda1 - lambda2| t) ~ e^-3 within 10 s, many orders above the tolerance.

e0 is the first recorded error (the law's own report at t = 0); e0' is computed here from the initial
state and the leaders' path data with plain kinematics (p' = R(theta) [u, v + d r]), independent of
``usvctl.core.laws``.

Tolerance 1e-6 |e0|: with continuous evaluation the closed loop is a smooth ODE whose output errors obey
the linear ODE above exactly, so the only deviation is the integrator's. Classical RK4 has global error
O(dt^4): the state's rates here are of order 1 1/s (lambda <= 0.7, the hull's d_ii/m_ii <= 0.63, the
leader's turn rate 0.63 rad/s), so the error is ~ C (1 1/s * dt)^4 * |e0| * (30 s * 1 1/s) with C of
order 1, i.e. ~ 6e-10 * 30 ~ 2e-8 |e0|; rounding adds ~ 6000 steps * 1e-16 * 20 m ~ 1e-11 m. 1e-6 leaves
well over an order of magnitude for the constant C and still fails for any wrong gain, sign or missing
feed-forward term, which change e(t) by O(|e0|) within a few seconds.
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

SCENARIOS = Path(__file__).resolve().parent.parent / "config" / "scenarios"
DT = 0.005
DURATION = 30.0
TOL = 1e-6
# Linear thrusters far beyond anything asked here (the seed's idealisation): the mixer is then exact (F, T
# to commands and back is the identity to rounding, ~1e-16 relative), and _check asserts that they never
# saturated, which is the premise of the proof.
PROOF_ACTUATORS = {"frame": "skid", "separation": 2.0, "thruster": {"max_forward": 1e6, "max_reverse": 1e6}}


def _scenario(name: str, lam, **initial):
    data = yaml.safe_load((SCENARIOS / name).read_text())
    data["duration"] = DURATION
    data["sim"] = {"dt": DT, "evaluation": "continuous", "record_every": 1}
    data["defaults"]["lambda"] = list(lam)
    data["defaults"]["actuators"] = PROOF_ACTUATORS
    for b in data["boats"]:
        b.pop("actuators", None)
        if initial and b["law"] != "virtual":
            b["initial"] = dict(initial)
    sc = config.scenario_from_dict(data, name)
    assert all(b.actuators == PROOF_ACTUATORS for b in sc.boats if b.law != "virtual")
    return sc


def _point(state, d):
    """Point p and its world velocity from a centre-of-mass state [x, y, th, u, v, r] (Eq. 1 kinematics)."""
    x, y, th, u, v, r = state
    c, s = math.cos(th), math.sin(th)
    return (x + d * c, y + d * s), (u * c - v * s - d * r * s, u * s + v * c + d * r * c)


def _range_rates(p, pv, q):
    """l, l' and alpha' of p seen from a path point q (position q.x, q.y, velocity q.vx, q.vy)."""
    rx, ry = p[0] - q.x, p[1] - q.y
    wx, wy = pv[0] - q.vx, pv[1] - q.vy
    l = math.hypot(rx, ry)
    return l, (rx * wx + ry * wy) / l, (rx * wy - ry * wx) / (l * l)


def _closed_form(t, e0, e0_dot, lam):
    return (e0 + (e0_dot + lam * e0) * t) * np.exp(-lam * t)


def _check(res, boat_id, e0_dot, lam, angle=(False, False)):
    tr = res.boats[boat_id]
    assert all(g is None for g in tr.guards), f"a guard acted: {set(tr.guards)}"
    assert len(tr.saturated) == len(res.t) and not any(tr.saturated), "the actuators saturated: no proof"
    t = res.t
    assert len(t) == round(DURATION / DT) + 1 and abs(t[-1] - DURATION) < 1e-9
    errors = np.array(tr.errors)
    assert np.all(np.isfinite(errors))
    for k in range(2):
        e0 = errors[0, k]
        assert abs(e0) > 0.1, "pick an initial state with a visible error"
        want = _closed_form(t, e0, e0_dot[k], lam[k])
        got = errors[:, k]
        dev = np.array([wrap_pi(a - b) for a, b in zip(got, want)]) if angle[k] else got - want
        worst = int(np.argmax(np.abs(dev)))
        assert abs(dev[worst]) <= TOL * abs(e0), (
            f"output {k}: e(t) departs from the Eq. 8 solution by {dev[worst]:.3e} at t = {t[worst]:.3f} s "
            f"(e0 = {e0:.4f}, e0' = {e0_dot[k]:.4f}, lambda = {lam[k]})")
    return errors


@pytest.mark.parametrize("lam", [(0.4, 0.7), (0.9, 0.3)])
def test_lpsi_circle_errors_follow_eq8(lam):
    sc = _scenario("seed-4.1-lpsi-circle.yaml", lam)
    leader, follower = sc.boat(1), sc.boat(2)
    assert follower.law == "lpsi" and follower.lam == tuple(lam)
    res = sim.simulate(sc, evaluation="continuous")
    q = leader.trajectory.at(0.0)
    theta1, omega1, _ = q.heading()
    assert abs(math.hypot(q.vx, q.vy) - 9.42) < 1e-12 and abs(omega1 - 9.42 / 15) < 1e-12
    p, pv = _point(res.states[0, res.column(2)], follower.d)
    l, l_dot, alpha_dot = _range_rates(p, pv, q)
    want_l, want_psi = sc.formation.desired(2, 0.0)
    assert (want_l.value, want_psi.value) == (2.0, math.pi / 2) and want_l.rate == want_psi.rate == 0.0
    errors = _check(res, 2, (l_dot - want_l.rate, alpha_dot - omega1 - want_psi.rate), lam, angle=(False, True))
    # the initial errors are the geometry's, not a trivial start
    psi0 = wrap_pi(math.atan2(p[1] - q.y, p[0] - q.x) - theta1)
    assert abs(errors[0, 0] - (l - 2.0)) < 1e-12 and abs(wrap_pi(errors[0, 1] - (psi0 - math.pi / 2))) < 1e-12


@pytest.mark.parametrize("lam", [(0.5, 0.3), (0.4, 0.4)])
def test_ll_lines_errors_follow_eq31(lam):
    sc = _scenario("seed-4.2-ll-line.yaml", lam)
    follower = sc.boat(3)
    assert follower.law == "ll" and follower.lam == tuple(lam)
    res = sim.simulate(sc, evaluation="continuous")
    p, pv = _point(res.states[0, res.column(3)], follower.d)
    rates = []
    for k, nb in enumerate(follower.neighbours):
        q = sc.boat(nb).trajectory.at(0.0)
        assert abs(math.hypot(q.vx, q.vy) - 1.4) < 1e-12 and q.ax == q.ay == 0.0
        l, l_dot, _ = _range_rates(p, pv, q)
        want = sc.formation.desired(3, 0.0)[k]
        assert want.value == 4.0 and want.rate == 0.0
        rates.append(l_dot - want.rate)
    _check(res, 3, tuple(rates), lam)


def test_ll_errors_from_a_moving_start():
    """A start with sway and yaw rate (e0' far from zero) exercises the (e0' + lambda e0) t term."""
    lam = (0.6, 0.35)
    sc = _scenario("seed-4.2-ll-line.yaml", lam, x=-9.0, y=-3.0, heading_deg=-15.0, u=2.5, v=0.4, r=0.3)
    follower = sc.boat(3)
    res = sim.simulate(sc, evaluation="continuous")
    p, pv = _point(res.states[0, res.column(3)], follower.d)
    rates = [_range_rates(p, pv, sc.boat(nb).trajectory.at(0.0))[1] for nb in follower.neighbours]
    assert max(abs(r) for r in rates) > 0.5
    _check(res, 3, tuple(rates), lam)
