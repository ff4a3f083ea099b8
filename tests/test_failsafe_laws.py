"""The failsafe laws and the per-boat failsafe state machine, at the level of the function.

Proves: hold_heading turns Eq. 1's yaw equation into the designed error dynamics of Eq. 8 (identically, and
in closed loop under a zero-order hold, to a derived bound); the non-finite guards not covered by
test_guards.py; the l-psi short-range guard tracks the exact derivatives of q1 + l^d e(theta1 + psi^d) of
a turning neighbour; l-l's damped least squares (Eq. 32-33 near sin(alpha2 - alpha1) = 0) is the DLS map of
gain <= 1 / (2 sin_min); the ``Failsafe`` transitions of ``BoatController.step``. Each check is shown to
catch a deliberately wrong copy of the function it tests (the mutant tests).
"""

from __future__ import annotations

import __future__
import copy
import inspect
import math
import textwrap

import numpy as np
import pytest
import sympy as sp
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from usvctl.config import scenario_from_dict
from usvctl.core import laws
from usvctl.core.controller import (FALLBACK_LPSI, HOLD_HEADING, NEUTRAL, NONE, STOPPED_SPEED, BoatController,
                                    Measurement)
from usvctl.core.frames import body_velocity, wrap_pi
from usvctl.core.laws import Desired, Neighbour, Own
from usvctl.core.model import FleetParams, VesselParams, body_accelerations, rk4_step
from usvctl.core.state_codec import NeighbourState

P = VesselParams()
FP = FleetParams([P])
EPS = 2.0 ** -52
LAM = (0.4, 0.4)
weird = st.sampled_from([math.nan, math.inf, -math.inf])


def mutant(module, name: str, *edits: tuple[str, str]):
    """A copy of ``module.name`` with its source text edited (the product file is not touched); run in a copy
    of the module's globals, so it calls whatever those globals held when the copy was made."""
    src = textwrap.dedent(inspect.getsource(getattr(module, name)))
    for old, new in edits:
        assert src.count(old) == 1, f"mutation site {old!r} is not in {module.__name__}.{name} once: update the test"
        src = src.replace(old, new)
    ns = dict(vars(module))
    exec(compile(src, f"<mutant of {name}>", "exec", flags=__future__.annotations.compiler_flag,
                 dont_inherit=True), ns)
    return ns[name]


# ==== hold_heading: e'' = -2 lam e' - lam^2 e through Eq. 1's yaw equation ====================================

vessels = st.builds(VesselParams, *(st.floats(10.0, 1000.0) for _ in range(3)),
                    *(st.floats(1.0, 300.0) for _ in range(3)))


@settings(max_examples=300)
@given(vessels, st.floats(-20.0, 20.0), st.floats(-5.0, 5.0), st.floats(-3.0, 3.0), st.floats(-2.0, 2.0),
       st.floats(-20.0, 20.0), st.floats(0.01, 5.0), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_hold_heading_makes_the_yaw_error_follow_eq_8(p, theta, u, v, r, theta_hold, lam, x, y):
    check_hold_heading_identity(p, theta, u, v, r, theta_hold, lam, x, y)


def check_hold_heading_identity(p, theta, u, v, r, theta_hold, lam, x=0.0, y=0.0) -> None:
    """theta_hold is constant, so e' = r and e'' = r', with r' from Eq. 1's yaw equation at the law's T.

    Rounding: T and then r' = (T - (m22 - m11) u v - d33 r) / m33 are a dozen operations on terms bounded by
    S = m33 (2 lam |r| + lam^2 |e|) + |m22 - m11| |u v| + d33 |r|; each rounds by eps of a partial sum <= S, so
    |r' - (-2 lam r - lam^2 e)| <= 16 eps (S / m33 + 2 lam |r| + lam^2 |e|) (the last terms: the check's own sum).
    """
    res = laws.hold_heading(Own(x, y, theta, u, v, r), p, theta_hold, lam)
    assert res.F == 0.0 and res.guard == "hold_heading"
    e = wrap_pi(theta - theta_hold)
    assert res.errors[0] == e and res.error_rates[0] == r
    _, _, r_dot = body_accelerations(p, u, v, r, res.F, res.T)
    residual = r_dot + 2.0 * lam * r + lam * lam * e
    S = p.m33 * (2 * lam * abs(r) + lam * lam * abs(e)) + abs(p.m22 - p.m11) * abs(u * v) + p.d33 * abs(r)
    assert abs(residual) <= 16 * EPS * (S / p.m33 + 2 * lam * abs(r) + lam * lam * abs(e)), (residual, res)


H, T_END, THETA_HOLD, E0 = 0.05, 20.0, 2.5, 1.0
SLACK = 1e-6   # RK4: every rate of this loop is below 1 /s (lam 0.4, d33/m33 0.63, d11/m11 0.35, d22/m22 0.4), so
#                its local error is ~ h^5 / 120 = 2.6e-9 of the state per step; 400 steps stay far below 1e-6


def run_hold_heading(u0: float, lam: float = LAM[1]):
    """One seed boat (Sec. 4 parameters) holding THETA_HOLD from a heading error E0, r = v = 0, surge u0: T from
    hold_heading at every 0.05 s step, held over the step (ZOH), Eq. 1 integrated by rk4_step."""
    x = np.array([[3.0, -2.0, THETA_HOLD + E0, u0, 0.0, 0.0]])
    rows, torques = [x[0].copy()], []
    for _ in range(round(T_END / H)):
        res = laws.hold_heading(Own(*x[0]), P, THETA_HOLD, lam)
        assert res.F == 0.0
        torques.append(res.T)
        x = rk4_step(x, np.array([0.0]), np.array([res.T]), FP, H)
        rows.append(x[0].copy())
    return np.array(rows), np.array(torques)


def zoh_closed_loop(p: VesselParams, lam: float, h: float) -> np.ndarray:
    """The exact one-step matrix of (e, r) under the held law when u v = 0: between samples e' = r and
    r' = -b r + (-lam^2 e_k + (b - 2 lam) r_k), b = d33 / m33 (T_k / m33 cancels the damping at the sample
    only). With A = [[0, 1], [0, -b]]: Phi = exp(A h) = [[1, g], [0, beta]], beta = exp(-b h), g = (1 - beta)/b;
    Gamma = int_0^h exp(A s) ds [0, 1] = [(h - g) / b, g]; z_{k+1} = (Phi + Gamma K) z_k, K = [-lam^2, b - 2 lam]."""
    b = p.d33 / p.m33
    beta = math.exp(-b * h)
    g = (1.0 - beta) / b
    return np.array([[1.0, g], [0.0, beta]]) + np.outer([(h - g) / b, g], [-lam * lam, b - 2.0 * lam])


def check_hold_heading_closed_loop(u0: float, lam: float = LAM[1]) -> float:
    """|e(20 s)| against the designed envelope plus the ZOH perturbation; returns e(20 s).

    Designed (Eq. 8, continuous): e_d(t) = (e0 + (e0' + lam e0) t) exp(-lam t) = 3.0e-3 rad at 20 s.
    ZOH, linear part: z_N = M^N z_0 exactly (zoh_closed_loop), e_lin(20) - e_d(20) = -2.1e-4 rad.
    ZOH, coupling: q = (m22 - m11) u v / m33 varies inside a step while the law cancelled its sampled value:
    r' gains delta(t) = q_k - q(t), |delta| <= s Q'_k at s into step k, so z_{k+1} = M z_k + w_k with
    |w_k| <= (h^3 / 6, h^2 / 2) Q'_k (the columns of exp(A s) [0, 1] are <= (s, 1)), and
    |e_N - e_lin,N| <= sum_k |c M^(N-1-k)| . (h^3/6, h^2/2) Q'_k,   c = [1, 0].
    Q'_k from Eq. 1 with F = 0: |q'| <= |m22 - m11| / m33 S^2 ((m22 R + d11) / m11 + (m11 R + d22) / m22) with
    |u|, |v| <= S, |r| <= R over the step: S^2 = 2 K_k / m11 (K = (m11 u^2 + m22 v^2) / 2, m22 >= m11, is
    non-increasing while |r| < 2 min(d11, d22) / |m22 - m11|: K' = (m22 - m11) u v r - d11 u^2 - d22 v^2),
    R = (|r_k| + h (|T_k| / m33 + |m22 - m11| S^2 / (2 m33))) / (1 - h b) (|r'| <= |T_k|/m33 + |q| + b R).
    """
    rows, torques = run_hold_heading(u0, lam)
    N = len(torques)
    md, b = P.m22 - P.m11, P.d33 / P.m33
    assert P.m22 >= P.m11
    M = zoh_closed_loop(P, lam, H)
    cM = [np.array([1.0, 0.0])]
    for _ in range(N):
        cM.append(cM[-1] @ M)
    e_lin = float(cM[N] @ np.array([E0, 0.0]))
    dq = 0.0
    for k in range(N):
        u, v, r = rows[k, 3:]
        S2 = (P.m11 * u * u + P.m22 * v * v) / P.m11
        R = (abs(r) + H * (abs(torques[k]) / P.m33 + abs(md) * S2 / (2 * P.m33))) / (1.0 - H * b)
        assert R < 2.0 * min(P.d11, P.d22) / abs(md), (k, R)    # the energy argument holds on this step
        Qp = abs(md) / P.m33 * S2 * ((P.m22 * R + P.d11) / P.m11 + (P.m11 * R + P.d22) / P.m22)
        w = cM[N - 1 - k]
        dq += (abs(w[0]) * H ** 3 / 6 + abs(w[1]) * H ** 2 / 2) * Qp
    e_end = wrap_pi(rows[-1, 2] - THETA_HOLD)
    e_design = (E0 + lam * E0 * T_END) * math.exp(-lam * T_END)
    assert abs(e_end) <= abs(e_design) + abs(e_lin - e_design) + dq + SLACK, (e_end, e_design, e_lin, dq)
    assert abs(e_end - e_lin) <= dq + SLACK, (e_end, e_lin, dq)       # and not smaller than designed either
    return e_end


@pytest.mark.parametrize("u0", [0.0, 1.0, 2.0])
def test_hold_heading_closed_loop_follows_the_designed_decay(u0):
    """u0 = 0: Eq. 1 stays linear (u = v = 0 for ever), the bound is the exact ZOH solution; u0 > 0: the boat
    slows down on its drag while it turns, and the u v coupling perturbs the ZOH loop within the derived bound."""
    rows, _ = run_hold_heading(u0)
    check_hold_heading_closed_loop(u0)
    # F = 0: it slows down. K' = (m22 - m11) u v r - d11 u^2 - d22 v^2 <= -(min(d11, d22) - |m22 - m11| R / 2)
    # (u^2 + v^2) <= -c K with c = 2 (min(d11, d22) - |m22 - m11| R / 2) / m22, R = max |r|; and
    # u^2 + v^2 <= 2 K / m11: speed(t) <= u0 sqrt(m22 / m11 exp(-c t)) (R from the samples: |r| is smooth).
    R = np.abs(rows[:, 5]).max() * 1.01
    c = 2.0 * (min(P.d11, P.d22) - abs(P.m22 - P.m11) * R / 2.0) / P.m22
    assert math.hypot(rows[-1, 3], rows[-1, 4]) <= u0 * math.sqrt(P.m22 / P.m11 * math.exp(-c * T_END))


def test_a_flipped_hold_heading_torque_ends_far_away(monkeypatch):
    """The issue's probe: T -> -T. e = 0 becomes unstable and the heading settles near the opposite one."""
    monkeypatch.setattr(laws, "hold_heading", mutant(laws, "hold_heading",
                                                     ("    if not _finite(T):", "    T = -T\n    if not _finite(T):")))
    rows, _ = run_hold_heading(1.0)
    assert abs(wrap_pi(rows[-1, 2] - THETA_HOLD)) > 3.0     # measured 3.12 rad (the issue: 3.09)
    with pytest.raises(AssertionError):
        check_hold_heading_closed_loop(1.0)
    with pytest.raises(AssertionError):
        check_hold_heading_identity(P, 1.0, 0.5, 0.1, 0.2, 0.0, 0.4)


# ==== non-finite inputs: neutral (what test_guards.py does not cover) =========================================

def _nb(x=0.0, y=0.0, vx=1.0, vy=0.0, ax=0.0, ay=0.0, theta=0.0, omega=0.0, alpha=0.0):
    return Neighbour(x, y, vx, vy, ax, ay, theta, omega, alpha)


NEUTRAL_RESULT = (0.0, 0.0, "non_finite")


@given(st.sampled_from(["theta", "u", "v", "r", "theta_hold", "lam"]), weird)
def test_hold_heading_non_finite_gives_neutral(field, bad):
    """(x, y do not enter hold_heading's torque.)"""
    args = {"theta": 0.3, "u": 1.0, "v": 0.1, "r": 0.05, "theta_hold": 0.0, "lam": 0.4, field: bad}
    own = Own(1.0, 2.0, args["theta"], args["u"], args["v"], args["r"])
    res = laws.hold_heading(own, P, args["theta_hold"], args["lam"])
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


@given(st.sampled_from(Neighbour._fields), weird)
def test_lpsi_non_finite_neighbour_gives_neutral(field, bad):
    nb = _nb(**{field: bad})
    res = laws.lpsi(Own(-3.0, 1.0, 0.2, 1.0, 0.0, 0.0), nb, Desired(3.0), Desired(1.0), P, 1.0, LAM)
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


SHORT_RANGE_OWN = Own(-1.05, 0.0, 0.0, 0.5, 0.0, 0.0)   # p at (-0.05, 0): within l_min of a neighbour at 0
INFINITE_BETA = [("theta", math.inf), ("theta", -math.inf), ("psi.value", math.inf), ("psi.value", -math.inf)]


def short_range_with(field: str, bad: float):
    nb, want_psi = _nb(), Desired(2.0)
    if field.startswith("psi."):
        want_psi = want_psi._replace(**{field[4:]: bad})
    else:
        nb = nb._replace(**{field: bad})
    return laws.lpsi(SHORT_RANGE_OWN, nb, Desired(3.0), want_psi, P, 1.0, LAM)


@given(st.sampled_from(Neighbour._fields + ("psi.value", "psi.rate", "psi.accel")), weird)
def test_lpsi_short_range_non_finite_gives_neutral(field, bad):
    """p within l_min of the neighbour: the guard's tracking law must be neutral too, not 'lpsi_short_range'
    (an infinite theta1 + psi^d: the case below)."""
    assume((field, bad) not in INFINITE_BETA)
    res = short_range_with(field, bad)
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


@pytest.mark.parametrize("field, bad", INFINITE_BETA)
def test_lpsi_short_range_infinite_heading_gives_neutral(field, bad):
    """An infinite neighbour heading or desired psi: math.cos(theta1 + psi^d) would raise ('math domain error',
    found by this test); the guard checks the angle first and goes neutral."""
    res = short_range_with(field, bad)
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


@given(st.integers(0, 1), st.sampled_from(["x", "y", "vx", "vy", "ax", "ay"]), weird, st.booleans())
def test_ll_non_finite_neighbour_gives_neutral(which, field, bad, singular):
    """Both branches (exact and damped); ll reads only the neighbours' positions, velocities, accelerations."""
    nbs = [_nb(0.0, 0.0), _nb(-4.0, 0.0) if singular else _nb(0.0, -4.0)]
    nbs[which] = nbs[which]._replace(**{field: bad})
    own = Own(3.0, 0.01, 0.0, 1.0, 0.0, 0.0) if singular else Own(-4.0, -3.0, 0.0, 1.0, 0.0, 0.0)
    res = laws.ll(own, *nbs, Desired(4.0), Desired(8.0 if singular else 4.0), P, 1.0, LAM)
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


@given(st.integers(0, 1), st.sampled_from(Desired._fields), weird, st.booleans())
def test_ll_non_finite_desired_gives_neutral(which, field, bad, singular):
    wants = [Desired(4.0), Desired(8.0 if singular else 4.0)]
    wants[which] = wants[which]._replace(**{field: bad})
    nb2 = _nb(-4.0, 0.0) if singular else _nb(0.0, -4.0)
    own = Own(3.0, 0.01, 0.0, 1.0, 0.0, 0.0) if singular else Own(-4.0, -3.0, 0.0, 1.0, 0.0, 0.0)
    res = laws.ll(own, _nb(), nb2, *wants, P, 1.0, LAM)
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


@given(st.integers(0, 5), weird)
def test_track_point_non_finite_target_gives_neutral(k, bad):
    target = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
    target[k] = bad
    res = laws.track_point(Own(-1.0, 0.5, 0.1, 1.0, 0.0, 0.0), P, 1.0, target[0:2], target[2:4], target[4:6], LAM)
    assert (res.F, res.T, res.guard) == NEUTRAL_RESULT


# ==== l-psi short range with a turning neighbour ===============================================================
# The neighbour is a rigid body turning about a fixed pivot c at angle theta1(t) = th0 + w t + al t^2 / 2; its
# centre of mass sits at arm a, angle phi off its heading: q1(t) = c + a e(theta1 + phi). The desired point
# of the guard is D(t) = q1(t) + L(t) e(theta1(t) + psi(t)) with L, psi quadratic in t (feed-forward rates and
# accelerations). sympy differentiates D exactly; the guard must track (D, D', D'') at t.

_t = sp.Symbol("t", real=True)
_par = sp.symbols("cx cy a phi th0 w al L0 L1 L2 s0 s1 s2", real=True)
cx, cy, a, phi, th0, w, al, L0, L1, L2, s0, s1, s2 = _par
_theta1 = th0 + w * _t + al * _t ** 2 / 2
_q1 = sp.Matrix([cx + a * sp.cos(_theta1 + phi), cy + a * sp.sin(_theta1 + phi)])
_L = L0 + L1 * _t + L2 * _t ** 2 / 2
_psi = s0 + s1 * _t + s2 * _t ** 2 / 2
_D = _q1 + _L * sp.Matrix([sp.cos(_theta1 + _psi), sp.sin(_theta1 + _psi)])
_exprs = [*_q1, *_q1.diff(_t), *_q1.diff(_t, 2), _theta1, _theta1.diff(_t), _theta1.diff(_t, 2),
          _L, _L.diff(_t), _L.diff(_t, 2), _psi, _psi.diff(_t), _psi.diff(_t, 2),
          *_D, *_D.diff(_t), *_D.diff(_t, 2)]
MOTION = sp.lambdify((_t,) + _par, _exprs, modules="math")


def motion(t, params):
    """(neighbour, want_l, want_psi, D, D', D'') at time t, all numbers."""
    v = [float(z) for z in MOTION(t, *params)]
    nb = Neighbour(*v[0:9])
    return nb, Desired(*v[9:12]), Desired(*v[12:15]), (v[15], v[16]), (v[17], v[18]), (v[19], v[20])


def tracked(monkeypatch, t, params, near, heading, body):
    """Own point p placed within l_min of q1(t): the guard's (pos, vel, acc) handed to the tracking law (a spy in
    the globals of whatever ``laws._lpsi_short_range`` is now), the exact (D, D', D''), the result and the
    rounding tolerance. Rounding: both sides are ~20 operations on terms of magnitude at most
    X = |q1| + |q1'| + |q1''| + (|L| + |L'| + |L''|) (1 + |beta| + |beta'| + |beta''|)^2: <= 64 eps X each."""
    nb, want_l, want_psi, D, Dd, Ddd = motion(t, params)
    d = 1.0
    px, py = nb.x + near[0], nb.y + near[1]
    own = Own(px - d * math.cos(heading), py - d * math.sin(heading), heading, *body)
    seen = []
    real_track = laws.track_point

    def spy(own_, p_, d_, pos, vel, acc, *rest, **kw):
        seen.append((pos, vel, acc))
        return real_track(own_, p_, d_, pos, vel, acc, *rest, **kw)

    with monkeypatch.context() as mp:
        mp.setitem(laws._lpsi_short_range.__globals__, "track_point", spy)
        res = laws.lpsi(own, nb, want_l, want_psi, P, d, LAM)
    beta = abs(nb.theta + want_psi.value), abs(nb.omega + want_psi.rate), abs(nb.alpha + want_psi.accel)
    X = (math.hypot(nb.x, nb.y) + math.hypot(nb.vx, nb.vy) + math.hypot(nb.ax, nb.ay)
         + (abs(want_l.value) + abs(want_l.rate) + abs(want_l.accel)) * (1.0 + sum(beta)) ** 2)
    ref = real_track(own, P, d, D, Dd, Ddd, LAM)
    return seen, (D, Dd, Ddd), res, ref, 64 * EPS * X


def mismatch(seen, exact, tol) -> bool:
    return any(abs(g - w) > tol for got, want in zip(seen[0], exact) for g, w in zip(got, want))


def check_short_range_tracks_the_desired_point(monkeypatch, t, params, near, heading, body) -> None:
    seen, exact, res, ref, tol = tracked(monkeypatch, t, params, near, heading, body)
    assert res.guard == "lpsi_short_range" and len(seen) == 1, res
    assert not mismatch(seen, exact, tol), (seen[0], exact, tol)
    # and the forces are the tracking law's at the exact desired point
    assert (res.F, res.T) == pytest.approx((ref.F, ref.T), rel=1e-9, abs=1e-9)


nonzero = st.one_of(st.floats(-1.5, -0.05), st.floats(0.05, 1.5))
turning_params = st.tuples(st.floats(-30, 30), st.floats(-30, 30), st.floats(0.0, 5.0), st.floats(-3.2, 3.2),
                           st.floats(-3.2, 3.2), nonzero, nonzero, st.floats(0.5, 8.0), st.floats(-1.0, 1.0),
                           st.floats(-0.5, 0.5), st.floats(-3.2, 3.2), st.floats(-0.5, 0.5), st.floats(-0.3, 0.3))
near = st.tuples(st.floats(-0.14, 0.14), st.floats(-0.14, 0.14))   # |near| < 0.2 = L_MIN
body = st.tuples(st.floats(-3.0, 3.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))


@settings(max_examples=300)
@given(st.floats(-10.0, 10.0), turning_params, near, st.floats(-3.2, 3.2), body)
def test_short_range_guard_tracks_the_turning_neighbours_desired_point(t, params, near_, heading, body_):
    with pytest.MonkeyPatch.context() as mp:
        check_short_range_tracks_the_desired_point(mp, t, params, near_, heading, body_)
    assert math.hypot(*near_) < laws.L_MIN


TURNING_CASE = (1.7, (2.0, -3.0, 2.5, 0.4, 0.3, 0.6, -0.4, 3.0, 0.5, 0.2, 1.2, 0.3, -0.2), (0.05, -0.08), 0.9,
                (1.2, 0.1, 0.2))
SHORT_RANGE_MUTANTS = {
    "velocity rotation term flipped": [("- L * beta_dot * sb, nb.vy", "+ L * beta_dot * sb, nb.vy"),
                                       ("+ L * beta_dot * cb)", "- L * beta_dot * cb)")],
    "centripetal term flipped": [("radial = Ldd - L * beta_dot", "radial = Ldd + L * beta_dot")],
    "Coriolis term flipped": [("+ 2.0 * Ld * beta_dot", "- 2.0 * Ld * beta_dot")],
    "tangential direction flipped": [("- tangential * sb", "+ tangential * sb"),
                                     ("+ tangential * cb", "- tangential * cb")],
    "neighbour's omega ignored": [("beta_dot = nb.omega + ", "beta_dot = 0.0 * nb.omega + ")],
    "neighbour's omega sign flipped": [("beta_dot = nb.omega + ", "beta_dot = -nb.omega + ")],
    "neighbour's alpha ignored": [("beta_dd = nb.alpha + ", "beta_dd = 0.0 * nb.alpha + ")],
}


def test_short_range_check_passes_on_its_fixed_case(monkeypatch):
    check_short_range_tracks_the_desired_point(monkeypatch, *TURNING_CASE)


@pytest.mark.parametrize("name", sorted(SHORT_RANGE_MUTANTS))
def test_short_range_check_catches_wrong_rotating_frame_terms(monkeypatch, name):
    monkeypatch.setattr(laws, "_lpsi_short_range", mutant(laws, "_lpsi_short_range", *SHORT_RANGE_MUTANTS[name]))
    seen, exact, res, _, tol = tracked(monkeypatch, *TURNING_CASE)
    assert res.guard == "lpsi_short_range" and len(seen) == 1   # the mutant ran, through the spy
    assert mismatch(seen, exact, tol)                           # and the check sees its error
    with pytest.raises(AssertionError):
        check_short_range_tracks_the_desired_point(monkeypatch, *TURNING_CASE)


# ==== l-l damped least squares ===================================================================================
# The singular branch solves the unit-scaled system M x = w, M = [[cos g1, sin g1], [cos g2, sin g2]] (g_k =
# alpha_k - theta3), x = (a, b) = (F / m11, T d / m33), w = (l1_cmd'' - f1, l2_cmd'' - f2), by damped least
# squares x = M^T (M M^T + mu I)^-1 w, mu = sin_min^2. With M = U diag(s) V^T, x = V diag(s / (s^2 + mu)) U^T w,
# and s / (s^2 + mu) <= 1 / (2 sqrt(mu)) (equality at s = sqrt(mu)): the map w -> x has 2-norm
# <= 1 / (2 sin_min) = 5 for every M, whereas the exact inverse has gain 1 / s_min = sigma_max / |S| -> infinity.
# w_k = want_k.accel + (terms independent of the desired accelerations), so the map is probed exactly by
# unit steps of want_k.accel.

def ll_map(own, nb1, nb2, want1, want2, d=1.0, lam=LAM):
    """(res, J) with J the matrix of w -> (F / m11, T d / m33) at this geometry, probed by unit steps of w_k."""
    def x_of(w1, w2):
        r = laws.ll(own, nb1, nb2, w1, w2, P, d, lam)
        return np.array([r.F / P.m11, r.T * d / P.m33]), r
    x0, res = x_of(want1, want2)
    x1, _ = x_of(want1._replace(accel=want1.accel + 1.0), want2)
    x2, _ = x_of(want1, want2._replace(accel=want2.accel + 1.0))
    return res, np.column_stack([x1 - x0, x2 - x0])


def unit_system(own, nb1, nb2, d=1.0):
    *_, G, S = laws.ll_io(own, nb1, nb2, P, d)
    return np.array([[G[0][0] * P.m11, G[0][1] * P.m33 / d], [G[1][0] * P.m11, G[1][1] * P.m33 / d]]), S


@st.composite
def near_collinear(draw):
    """p close to the line through both neighbours (on either side or between them), all moving."""
    x1, y1 = draw(st.floats(-20, 20)), draw(st.floats(-20, 20))
    phi_ = draw(st.floats(-math.pi, math.pi))
    spacing = draw(st.floats(1.0, 10.0))
    s = draw(st.floats(-3.0, 4.0).filter(lambda s: abs(s) > 0.1 and abs(s - 1.0) > 0.1)) * spacing
    off = draw(st.sampled_from([-1.0, 1.0])) * 10.0 ** draw(st.floats(-6.0, -0.3))
    e, n = (math.cos(phi_), math.sin(phi_)), (-math.sin(phi_), math.cos(phi_))
    px, py = x1 + s * e[0] + off * n[0], y1 + s * e[1] + off * n[1]
    heading = draw(st.floats(-math.pi, math.pi))
    u, v, r = draw(st.floats(-3, 3)), draw(st.floats(-1, 1)), draw(st.floats(-1, 1))
    own = Own(px - math.cos(heading), py - math.sin(heading), heading, u, v, r)
    moves = [draw(st.floats(-2, 2)) for _ in range(8)]
    nb1 = Neighbour(x1, y1, *moves[0:4])
    nb2 = Neighbour(x1 + spacing * e[0], y1 + spacing * e[1], *moves[4:8])
    wants = Desired(draw(st.floats(1, 10)), draw(st.floats(-1, 1)), draw(st.floats(-1, 1))), \
        Desired(draw(st.floats(1, 10)), draw(st.floats(-1, 1)), draw(st.floats(-1, 1)))
    return own, nb1, nb2, *wants


def check_dls_map(own, nb1, nb2, want1, want2) -> None:
    """The singular branch's map w -> (a, b) is the DLS map of M with mu = sin_min^2 - S^2 (to rounding: entries
    <= 15, the probes differ from the base solve by O(eps |x|), |x| <= 15 |w| < 1e5), so its 2-norm is at most
    sqrt(2) / sin_min (laws.ll: the weak singular value's gain grows up to that at the switch)."""
    Mu, S = unit_system(own, nb1, nb2)
    assert abs(S) < laws.SIN_MIN
    res, J = ll_map(own, nb1, nb2, want1, want2)
    assert res.guard == "ll_singular"
    U, s, Vt = np.linalg.svd(Mu)
    mu = laws.SIN_MIN ** 2 - S * S
    expected = Vt.T @ np.diag(s / (s * s + mu)) @ U.T
    assert np.abs(J - expected).max() <= 1e-8, (J, expected)
    assert np.linalg.norm(J, 2) <= math.sqrt(2.0) / laws.SIN_MIN * (1 + 1e-9), (np.linalg.norm(J, 2), S)


@settings(max_examples=300, deadline=None)
@given(near_collinear())
def test_ll_damped_gain_is_bounded_by_sqrt2_over_sin_min(case):
    own, nb1, nb2, want1, want2 = case
    assume(abs(unit_system(own, nb1, nb2)[1]) < laws.SIN_MIN)
    check_dls_map(*case)


DLS_CASE = (Own(4.0 - math.cos(0.3), 0.2 - math.sin(0.3), 0.3, 1.0, 0.1, 0.05), _nb(0.0, 0.0), _nb(-4.0, 0.0),
            Desired(4.0, 0.1, 0.2), Desired(8.0, -0.1, 0.1))


def test_dls_check_passes_on_its_fixed_case():
    assert 0.01 < abs(unit_system(*DLS_CASE[:3])[1]) < laws.SIN_MIN
    check_dls_map(*DLS_CASE)


def test_dls_check_catches_3000_times_weaker_damping(monkeypatch):
    monkeypatch.setattr(laws, "ll", mutant(laws, "ll", ("mu = sin_min * sin_min - S * S",
                                                        "mu = (sin_min * sin_min - S * S) / 3000.0")))
    res, J = ll_map(*DLS_CASE)
    assert res.guard == "ll_singular" and np.linalg.norm(J, 2) > math.sqrt(2.0) / laws.SIN_MIN   # the bound broken
    with pytest.raises(AssertionError):
        check_dls_map(*DLS_CASE)


def test_exact_branch_solves_the_unit_system():
    """Away from the singularity (x = M^-1 w): the probed map is M^-1, to rounding of a well-conditioned solve."""
    own, nb1, nb2 = Own(-4.0, -3.0, 0.2, 1.0, 0.0, 0.1), _nb(0.0, 0.0), _nb(0.0, -4.0, 0.5, 0.2, 0.1, 0.0)
    Mu, S = unit_system(own, nb1, nb2)
    assert abs(S) > laws.SIN_MIN
    res, J = ll_map(own, nb1, nb2, Desired(4.0), Desired(4.0))
    assert res.guard is None
    assert np.abs(J - np.linalg.inv(Mu)).max() <= 1e-12 * np.abs(np.linalg.inv(Mu)).max() * 100


def _switch_geometry():
    """Offsets of p just inside and just outside |S| = sin_min (bisection), p near the line of (0, 0), (-4, 0)."""
    def case(off):
        heading = 0.3
        own = Own(4.0 - math.cos(heading), off - math.sin(heading), heading, 1.0, 0.0, 0.0)
        return own, _nb(0.0, 0.0), _nb(-4.0, 0.0), Desired(4.0), Desired(8.0)
    lo, hi = 0.0, 4.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if abs(unit_system(*case(mid)[:3])[1]) < laws.SIN_MIN:
            lo = mid
        else:
            hi = mid
    return case(lo), case(hi)


def test_ll_damped_solution_meets_the_exact_one_at_the_switch():
    """Continuity at |sin(alpha2 - alpha1)| = sin_min: the damped x tends to M^-1 w as |S| -> sin_min from below
    (mu = sin_min^2 - S^2 vanishes there). With the constant mu = sin_min^2 of an earlier version the weak singular
    component was scaled by s^2 / (s^2 + mu) = 1/3 at the switch: F 59.27 vs 52.51 N, T -13.27 vs -32.31 N m
    across a 1e-16 m change of p. Tolerance: mu ~ 2 S dS ~ 1e-16 at the bisected switch, the rest rounding."""
    inside, outside = _switch_geometry()
    r_in, r_out = laws.ll(*inside, P, 1.0, LAM), laws.ll(*outside, P, 1.0, LAM)
    assert r_in.guard == "ll_singular" and r_out.guard is None
    scale = abs(r_out.F) + abs(r_out.T)
    assert abs(r_in.F - r_out.F) <= 1e-6 * scale and abs(r_in.T - r_out.T) <= 1e-6 * scale, (r_in, r_out)


# ==== the failsafe state machine of BoatController.step ==========================================================

BASE = {   # tests/test_config_errors.py BASE: virtual leader 1, l-psi 2 to 1, l-l 3 to 1 and 2
    "name": "failsafes",
    "duration": 10.0,
    "defaults": {"d": 1.0, "lambda": [0.4, 0.4],
                 "vessel": {"m11": 200.0, "m22": 250.0, "m33": 80.0, "d11": 70.0, "d22": 100.0, "d33": 50.0}},
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "lpsi", "neighbours": [1]},
        {"id": 3, "law": "ll", "neighbours": [1, 2], "side": "left"},
    ],
    "shapes": {"start": {2: {"l": 4.0, "psi_deg": -90.0}, 3: {"l": [4.0, 4.0]}}},
    "schedule": [{"at": 0, "shape": "start"}],
}
TIMEOUT = 1.0


@pytest.fixture
def fleet():
    sc = scenario_from_dict(copy.deepcopy(BASE))
    return sc, {b.id: BoatController(b, sc.formation, 0.0, TIMEOUT) for b in sc.boats if b.law != "virtual"}


def own_of(m: Measurement) -> Own:
    return Own(m.x, m.y, m.theta, *body_velocity(m.theta, m.vx, m.vy), m.r)


def n1_at(t):
    return Neighbour(t, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # the leader: East at 1 m/s


def n2_state(stamp):
    return NeighbourState(2, 0, 1, stamp, stamp, -4.0, 0.1, 1.0, 0.05, 0.02, 0.1, 0.0, 0.01, True)


def expect_ll(sc, m, t, nb1, nb2):
    b = sc.boat(3)
    return laws.ll(own_of(m), nb1, nb2, *sc.formation.desired(3, t), b.vessel, b.d, b.lam)


def geometry(m: Measurement, nb, d=1.0):
    px, py = m.x + d * math.cos(m.theta), m.y + d * math.sin(m.theta)
    return math.hypot(px - nb.x, py - nb.y), wrap_pi(math.atan2(py - nb.y, px - nb.x) - nb.theta)


def assert_mode(out, mode):
    assert out.mode == mode, (out.mode, out.reason)
    assert (out.reason == "") == (mode == NONE), out.reason


def test_ll_boat_failsafe_transitions(fleet):
    """One l-l boat through every transition (times are binary fractions, so the timeout comparisons are exact)."""
    sc, ctrls = fleet
    c, b = ctrls[3], sc.boat(3)
    fs = c.failsafe
    m = Measurement(-3.0, -2.0, 0.1, 1.0, 0.05, 0.02)

    # fresh: the l-l law on both neighbours
    out = c.step(0.0, m, {1: (n1_at(0.0), "fresh"), 2: (n2_state(0.0), "fresh")})
    assert_mode(out, NONE)
    assert (out.F_law, out.T_law) == expect_ll(sc, m, 0.0, n1_at(0.0), n2_state(0.0))[:2]

    # neighbour 2 stale from t = 0.5, for up to the timeout: still l-l, on its extrapolated state
    for t in (0.5, 1.0, 0.5 + TIMEOUT):
        n2x = n2_state(0.0).extrapolate(t)
        out = c.step(t, m, {1: (n1_at(t), "fresh"), 2: (n2x, "stale")})
        assert_mode(out, NONE)
        assert (out.F_law, out.T_law) == expect_ll(sc, m, t, n1_at(t), n2x)[:2]
        assert (out.F_law, out.T_law) != expect_ll(sc, m, t, n1_at(t), n2_state(0.0))[:2]   # the age matters
        assert fs.stale_since == {2: 0.5}

    # beyond the timeout: l-psi to neighbour 1 at the geometry p has at that instant
    t = 1.625
    m = Measurement(-2.5, -2.1, 0.15, 1.0, 0.0, 0.01)
    out = c.step(t, m, {1: (n1_at(t), "fresh"), 2: (n2_state(0.0).extrapolate(t), "stale")})
    assert_mode(out, FALLBACK_LPSI)
    assert "neighbour 2 unusable" in out.reason and "l-psi to 1" in out.reason
    l0, psi0 = geometry(m, n1_at(t))
    assert fs.fallback.to == 1
    assert fs.fallback.l == pytest.approx(l0, abs=1e-12) and fs.fallback.psi == pytest.approx(psi0, abs=1e-12)
    assert out.desired == (fs.fallback.l, fs.fallback.psi)
    assert out.result.errors == pytest.approx((0.0, 0.0), abs=1e-12)     # it holds where it was
    ref = laws.lpsi(own_of(m), n1_at(t), Desired(fs.fallback.l), Desired(fs.fallback.psi), b.vessel, b.d, b.lam)
    assert (out.F_law, out.T_law) == ref[:2]

    # later: the geometry stays frozen while the boats move, neighbour 2 now lost
    t = 2.0
    m2 = Measurement(-1.0, -3.0, 0.4, 1.0, 0.0, 0.0)
    out = c.step(t, m2, {1: (n1_at(t), "fresh"), 2: (None, "lost")})
    assert_mode(out, FALLBACK_LPSI)
    assert (fs.fallback.l, fs.fallback.psi) == pytest.approx((l0, psi0), abs=1e-12)
    l2, psi2 = geometry(m2, n1_at(t))
    assert abs(l2 - l0) > 0.1 and abs(psi2 - psi0) > 0.1       # (the real geometry did change)

    # both gone: hold the heading of that instant, F = 0
    t = 2.25
    m3 = Measurement(-2.0, -2.0, 0.25, 1.0, 0.0, 0.03)
    out = c.step(t, m3, {1: (None, "lost"), 2: (None, "lost")})
    assert_mode(out, HOLD_HEADING)
    assert fs.theta_hold == m3.theta
    assert out.result.guard == "hold_heading" and out.F_law == 0.0
    assert out.T_law == laws.hold_heading(own_of(m3), b.vessel, m3.theta, b.lam[1]).T
    t = 2.5
    m4 = Measurement(-1.9, -2.0, 0.5, 0.8, 0.1, 0.0)
    out = c.step(t, m4, {})
    assert_mode(out, HOLD_HEADING)
    assert fs.theta_hold == m3.theta and out.desired == (m3.theta, 0.0)         # frozen
    assert out.T_law == laws.hold_heading(own_of(m4), b.vessel, m3.theta, b.lam[1]).T
    assert out.T_law != laws.hold_heading(own_of(m4), b.vessel, m4.theta, b.lam[1]).T

    # slower than STOPPED_SPEED: neutral, guard "stopped"
    t = 2.75
    m5 = Measurement(-1.9, -2.0, 0.5, 0.9 * STOPPED_SPEED * math.cos(0.5), 0.9 * STOPPED_SPEED * math.sin(0.5), 0.1)
    out = c.step(t, m5, {})
    assert_mode(out, HOLD_HEADING)
    assert out.result.guard == "stopped"
    assert (out.F_law, out.T_law, out.F, out.T) == (0.0, 0.0, 0.0, 0.0) and out.commands == (0.0, 0.0)

    # everyone fresh again: back to the l-l law, nothing remembered
    t = 3.0
    out = c.step(t, m, {1: (n1_at(t), "fresh"), 2: (n2_state(t), "fresh")})
    assert_mode(out, NONE)
    assert fs.fallback is None and fs.theta_hold is None and fs.stale_since == {}
    assert (out.F_law, out.T_law) == expect_ll(sc, m, t, n1_at(t), n2_state(t))[:2]

    # a new outage starts a new timer; this time neighbour 1 goes: l-psi to 2, frozen at ITS geometry
    for t in (3.5, 3.5 + TIMEOUT):
        out = c.step(t, m, {1: (n1_at(t), "stale"), 2: (n2_state(t), "fresh")})
        assert_mode(out, NONE)
        assert fs.stale_since == {1: 3.5}
    t = 4.625
    out = c.step(t, m, {1: (n1_at(t), "stale"), 2: (n2_state(t), "fresh")})
    assert_mode(out, FALLBACK_LPSI)
    assert "neighbour 1 unusable" in out.reason and "l-psi to 2" in out.reason
    assert fs.fallback.to == 2
    assert (fs.fallback.l, fs.fallback.psi) == pytest.approx(geometry(m, n2_state(t)), abs=1e-12)
    # and straight back from fallback to none
    t = 5.0
    assert_mode(c.step(t, m, {1: (n1_at(t), "fresh"), 2: (n2_state(t), "fresh")}), NONE)
    assert fs.fallback is None and fs.stale_since == {}


def test_lpsi_boat_without_its_neighbour_holds_heading(fleet):
    """One neighbour only: no fallback, straight to hold_heading after the timeout."""
    sc, ctrls = fleet
    c = ctrls[2]
    m = Measurement(0.0, -5.0, 0.0, 1.0, 0.0, 0.0)
    assert_mode(c.step(0.0, m, {1: (n1_at(0.0), "stale")}), NONE)
    assert_mode(c.step(TIMEOUT, m, {1: (n1_at(0.0), "stale")}), NONE)
    out = c.step(TIMEOUT + 0.01, m, {1: (n1_at(0.0), "stale")})
    assert_mode(out, HOLD_HEADING)
    assert c.failsafe.fallback is None and out.result.guard == "hold_heading"


def test_non_finite_neighbour_gives_zero_commands(fleet):
    sc, ctrls = fleet
    c = ctrls[3]
    m = Measurement(-3.0, -2.0, 0.1, 1.0, 0.05, 0.02)
    out = c.step(0.0, m, {1: (n1_at(0.0)._replace(x=math.nan), "fresh"), 2: (n2_state(0.0), "fresh")})
    assert out.result.guard == "non_finite"
    assert (out.F_law, out.T_law, out.F, out.T) == (0.0, 0.0, 0.0, 0.0) and out.commands == (0.0, 0.0)


def test_non_finite_law_output_reports_neutral(fleet):
    """The laws map a non-finite output to F = T = 0 with guard non_finite; the controller reports mode
    "neutral" for it (it did not, found by this test: it looked only at math.isfinite(F, T))."""
    sc, ctrls = fleet
    c = ctrls[3]
    m = Measurement(-3.0, -2.0, 0.1, 1.0, 0.05, 0.02)
    out = c.step(0.0, m, {1: (n1_at(0.0)._replace(x=math.nan), "fresh"), 2: (n2_state(0.0), "fresh")})
    assert out.mode == NEUTRAL and out.reason, (out.mode, out.reason)
