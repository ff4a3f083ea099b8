"""Symbolic proof that the implemented input-output relations are the second derivatives of the outputs.

Everything is derived here from seed Eq. 1 alone (not from the printed Eq. 2-7, 26-29, which carry
typos): the controlled vessel's state (x2, y2, th2, u2, v2, r2) obeys

    u' = (F + m22 v r - d11 u) / m11,  v' = (-m11 u r - d22 v) / m22,  r' = (T - (m22 - m11) u v - d33 r) / m33
    x' = u cos th - v sin th,          y' = u sin th + v cos th,        th' = r

and a neighbour j is a free body with xj' = vxj, vxj' = axj, thj' = wj, wj' = alj (same for y). A total
time-derivative operator ``D`` built from these rules differentiates the outputs

    l = |p - qj|,   psi = atan2(p - qj) - thj,   p = (x2 + d cos th2, y2 + d sin th2)

twice; the results are lambdified once per module and compared with ``usvctl.core.laws`` at a few hundred
random numeric points. Because y'' is affine in (F, T) -- F and T enter Eq. 1 linearly and only in
u', r' -- we can also read off f = y''(F = T = 0) and G = d y'' / d(F, T) exactly.

Tolerances. Both sides are double-precision evaluations of the same exact function by different
sequences of a few hundred operations; each rounding is relative 1.1e-16 of an intermediate term, so
the difference is bounded by (number of operations) * eps * (magnitude of the largest term that enters
the sum), i.e. ~1e-13 of that magnitude. We compare with ``REL = 1e-9`` of a scale that is the sum of
the absolute values of the terms being added (never of the possibly cancelled result), which leaves
four orders of margin for rounding and still catches any wrong coefficient, sign or missing term: a
term missing or wrong by a factor changes the result by O(1) of its own size, and random draws make
each term an O(1) fraction of the scale at most points.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from usvctl.core import laws

from usvctl.core import model
from usvctl.core.frames import wrap_pi
from usvctl.core.laws import Desired, Neighbour, Own
from usvctl.core.model import VesselParams

REL = 1e-9
N_POINTS = 300

# ---------------------------------------------------------------- the symbolic model (seed Eq. 1) --------

m11, m22, m33, d11, d22, d33, d = sp.symbols("m11 m22 m33 d11 d22 d33 d", positive=True)
x2, y2, th2, u2, v2, r2, F, T = sp.symbols("x2 y2 th2 u2 v2 r2 F T", real=True)
PARAMS = (m11, m22, m33, d11, d22, d33)
OWN = (x2, y2, th2, u2, v2, r2)


def neighbour_symbols(tag: str):
    return sp.symbols(f"x{tag} y{tag} vx{tag} vy{tag} ax{tag} ay{tag} th{tag} w{tag} al{tag}", real=True)


NB1 = neighbour_symbols("j")
NB2 = neighbour_symbols("k")

RATES = {
    x2: u2 * sp.cos(th2) - v2 * sp.sin(th2),
    y2: u2 * sp.sin(th2) + v2 * sp.cos(th2),
    th2: r2,
    u2: (F + m22 * v2 * r2 - d11 * u2) / m11,
    v2: (-m11 * u2 * r2 - d22 * v2) / m22,
    r2: (T - (m22 - m11) * u2 * v2 - d33 * r2) / m33,
}
for nb in (NB1, NB2):
    xj, yj, vxj, vyj, axj, ayj, thj, wj, alj = nb
    # the neighbour's accelerations and yaw acceleration are held: only their first appearance (in the
    # second derivative) matters, a third derivative is never taken
    RATES.update({xj: vxj, yj: vyj, vxj: axj, vyj: ayj, thj: wj, wj: alj, axj: 0, ayj: 0, alj: 0})


def D(expr):
    """Total time derivative along Eq. 1 (own vessel) and the neighbours' free-body kinematics."""
    return sum((sp.diff(expr, s) * rate for s, rate in RATES.items()), sp.Integer(0))


px = x2 + d * sp.cos(th2)
py = y2 + d * sp.sin(th2)


def relative(nb):
    xj, yj, *_rest = nb
    rx, ry = px - xj, py - yj
    return rx, ry, sp.sqrt(rx ** 2 + ry ** 2)


# l-psi to NB1
rx1, ry1, l1 = relative(NB1)
rx2, ry2, l2 = relative(NB2)
psi = sp.atan2(ry1, rx1) - NB1[6]
l1_d, psi_d = D(l1), D(psi)
l1_dd, psi_dd = D(l1_d), D(psi_d)
l2_d = D(l2)
l2_dd = D(l2_d)
# sin(alpha2 - alpha1) from the geometry: cross product of the two unit directions qk -> p
sin21 = (rx1 * ry2 - ry1 * rx2) / (l1 * l2)
# the centre of mass accelerations (corrected seed Eq. 2) and the point p
x_dd, y_dd, th_dd = D(D(x2)), D(D(y2)), D(D(th2))
px_d, py_d = D(px), D(py)
px_dd, py_dd = D(px_d), D(py_d)


def jac(exprs):
    return [[sp.diff(e, F), sp.diff(e, T)] for e in exprs]


ARGS = PARAMS + (d,) + OWN + (F, T) + NB1 + NB2
_lam = lambda exprs: sp.lambdify(ARGS, exprs, modules="math", cse=True)  # noqa: E731

SYM_LPSI = _lam([l1, psi, l1_d, psi_d, l1_dd, psi_dd, jac([l1_dd, psi_dd])])
SYM_LL = _lam([l1, l2, l1_d, l2_d, l1_dd, l2_dd, jac([l1_dd, l2_dd]), sin21])
SYM_WORLD = _lam([x_dd, y_dd, th_dd])
SYM_POINT = _lam([px, py, px_d, py_d, px_dd, py_dd, jac([px_dd, py_dd])])

# ---------------------------------------------------------------- random numeric points -------------------


def _points(seed: int, need_ll: bool = False):
    """Random (vessel, d, own, F, T, nb1, nb2) with p away from both neighbours (and l-l non-singular)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < N_POINTS:
        vp = VesselParams(*rng.uniform(20.0, 500.0, 3), *rng.uniform(5.0, 200.0, 3))
        dd = float(rng.uniform(0.1, 3.0))
        own = Own(*rng.uniform(-20, 20, 2), rng.uniform(-math.pi, math.pi), rng.uniform(-3.0, 10.0),
                  rng.uniform(-3.0, 3.0), rng.uniform(-1.5, 1.5))
        FT = (float(rng.uniform(-2000, 2000)), float(rng.uniform(-500, 500)))

        def nb():
            return Neighbour(*rng.uniform(-20, 20, 2), *rng.uniform(-10, 10, 2), *rng.uniform(-3, 3, 2),
                             rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-1.0, 1.0))
        n1, n2 = nb(), nb()
        pxn, pyn = own.x + dd * math.cos(own.theta), own.y + dd * math.sin(own.theta)
        la = math.hypot(pxn - n1.x, pyn - n1.y)
        lb = math.hypot(pxn - n2.x, pyn - n2.y)
        if min(la, lb) < 1.0:  # keep 1/l factors O(1): the laws' guard is L_MIN = 0.2
            continue
        s = ((pxn - n1.x) * (pyn - n2.y) - (pyn - n1.y) * (pxn - n2.x)) / (la * lb)
        if need_ll and abs(s) < 2 * laws.SIN_MIN:
            continue
        out.append((vp, dd, own, FT, n1, n2))
    return out


def _args(vp, dd, own, FT, n1, n2):
    return (vp.m11, vp.m22, vp.m33, vp.d11, vp.d22, vp.d33, dd, *own, *FT, *n1, *n2)


def close(a, b, scale, what):
    assert math.isfinite(a) and math.isfinite(b), what
    assert abs(a - b) <= REL * (abs(scale) + abs(a) + abs(b)), f"{what}: {a!r} vs {b!r} (scale {scale})"


def close_angle(a, b, what):
    # angles: compared modulo 2 pi, scale pi
    assert abs(wrap_pi(a - b)) <= REL * math.pi, f"{what}: {a!r} vs {b!r}"


def _affine_scale(f, G, FT):
    return abs(f) + abs(G[0] * FT[0]) + abs(G[1] * FT[1])


# ---------------------------------------------------------------- l-psi (Eq. 4-7) ------------------------


@pytest.mark.parametrize("seed", [1, 2])
def test_lpsi_io_is_second_derivative_of_outputs(seed):
    for vp, dd, own, FT, n1, n2 in _points(seed):
        sl, spsi, sl_d, spsi_d, sl_dd, spsi_dd, sG = SYM_LPSI(*_args(vp, dd, own, FT, n1, n2))
        l, ps, l_d, ps_d, f_l, f_psi, G = laws.lpsi_io(own, n1, vp, dd)
        close(l, sl, 0.0, "l")
        close_angle(ps, spsi, "psi")
        close(l_d, sl_d, 0.0, "l'")
        close(ps_d, spsi_d, 0.0, "psi'")
        # G is the Jacobian of the symbolic y'' with respect to (F, T)
        for i in range(2):
            for k in range(2):
                close(G[i][k], sG[i][k], 0.0, f"G[{i}][{k}]")
        # y'' = f + G [F, T] at the drawn inputs
        for name, f, row, sym in (("l''", f_l, G[0], sl_dd), ("psi''", f_psi, G[1], spsi_dd)):
            got = f + row[0] * FT[0] + row[1] * FT[1]
            close(got, sym, _affine_scale(f, row, FT), name)
        # and f alone is the input-free part y''(F = T = 0)
        s0 = SYM_LPSI(*_args(vp, dd, own, (0.0, 0.0), n1, n2))
        close(f_l, s0[4], abs(f_l), "f_l")
        close(f_psi, s0[5], abs(f_psi), "f_psi")


def test_outputs_are_affine_in_inputs():
    """The second derivatives are exactly affine in (F, T): their Hessians in (F, T) vanish identically."""
    for e in (l1_dd, psi_dd, l2_dd, px_dd, py_dd, x_dd, y_dd, th_dd):
        for a, b in ((F, F), (F, T), (T, T)):
            assert sp.simplify(sp.diff(e, a, b)) == 0


def test_lpsi_gain_matrix_symbolic():
    """G of Eq. 6-7 in closed form: rows (cos g/m11, d sin g/m33), (-sin g/(l m11), d cos g/(l m33)).

    g = alpha0 - th2 with alpha0 the direction from the neighbour to p; checked as exact identities
    with cos(alpha0) = rx/l, sin(alpha0) = ry/l.
    """
    ca, sa = rx1 / l1, ry1 / l1
    cg = ca * sp.cos(th2) + sa * sp.sin(th2)
    sg = sa * sp.cos(th2) - ca * sp.sin(th2)
    want = [[cg / m11, d * sg / m33], [-sg / (l1 * m11), d * cg / (l1 * m33)]]
    got = jac([l1_dd, psi_dd])
    for i in range(2):
        for k in range(2):
            assert sp.simplify(got[i][k] - want[i][k]) == 0, (i, k)


# ---------------------------------------------------------------- l-l (Eq. 26-29) ------------------------


@pytest.mark.parametrize("seed", [3, 4])
def test_ll_io_is_second_derivative_of_outputs(seed):
    for vp, dd, own, FT, n1, n2 in _points(seed):
        sl1, sl2, sl1_d, sl2_d, sl1_dd, sl2_dd, sG, ssin = SYM_LL(*_args(vp, dd, own, FT, n1, n2))
        a1, a2, a1_d, a2_d, f1, f2, G, S = laws.ll_io(own, n1, n2, vp, dd)
        close(a1, sl1, 0.0, "l1")
        close(a2, sl2, 0.0, "l2")
        close(a1_d, sl1_d, 0.0, "l1'")
        close(a2_d, sl2_d, 0.0, "l2'")
        close(S, ssin, 1.0, "sin(alpha2 - alpha1)")
        for i in range(2):
            for k in range(2):
                close(G[i][k], sG[i][k], 0.0, f"G[{i}][{k}]")
        for name, f, row, sym in (("l1''", f1, G[0], sl1_dd), ("l2''", f2, G[1], sl2_dd)):
            close(f + row[0] * FT[0] + row[1] * FT[1], sym, _affine_scale(f, row, FT), name)
        s0 = SYM_LL(*_args(vp, dd, own, (0.0, 0.0), n1, n2))
        close(f1, s0[4], abs(f1), "f1")
        close(f2, s0[5], abs(f2), "f2")
        # det G = d sin(alpha2 - alpha1) / (m11 m33), for the implemented G and the symbolic Jacobian
        want_det = dd * ssin / (vp.m11 * vp.m33)
        det_scale = abs(G[0][0] * G[1][1]) + abs(G[0][1] * G[1][0])
        close(G[0][0] * G[1][1] - G[0][1] * G[1][0], want_det, det_scale, "det G")
        close(sG[0][0] * sG[1][1] - sG[0][1] * sG[1][0], want_det, det_scale, "det dy''/d(F,T)")


def test_ll_determinant_symbolic():
    """det d(l1'', l2'')/d(F, T) = d sin(alpha2 - alpha1) / (m11 m33) as an exact identity."""
    G = jac([l1_dd, l2_dd])
    det = G[0][0] * G[1][1] - G[0][1] * G[1][0]
    assert sp.simplify(sp.expand_trig(det - d * sin21 / (m11 * m33))) == 0


# ---------------------------------------------------------------- the laws' defining property -----------


def _desired(rng, angle=False):
    value = float(rng.uniform(-math.pi, math.pi)) if angle else float(rng.uniform(0.5, 10.0))
    return Desired(value, float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-1.0, 1.0)))


def _cmd(y, y_dot, want, lam, angle=False):
    """y_d'' - 2 lam e' - lam^2 e (Eq. 8 / Eq. 31), errors computed here from the symbolic outputs."""
    e = wrap_pi(y - want.value) if angle else y - want.value
    e_dot = y_dot - want.rate
    terms = (want.accel, 2 * lam * e_dot, lam * lam * e)
    return want.accel - 2 * lam * e_dot - lam * lam * e, sum(map(abs, terms))


def test_lpsi_law_imposes_error_dynamics():
    """Plugging F, T of laws.lpsi into the symbolic (l'', psi'') gives y_d'' - 2 lam e' - lam^2 e (Eq. 8)."""
    rng = np.random.default_rng(11)
    for vp, dd, own, _FT, n1, _n2 in _points(5):
        lam = (float(rng.uniform(0.1, 2.0)), float(rng.uniform(0.1, 2.0)))
        wl, wpsi = _desired(rng), _desired(rng, angle=True)
        res = laws.lpsi(own, n1, wl, wpsi, vp, dd, lam)
        assert res.guard is None
        sl, spsi, sl_d, spsi_d, sl_dd, spsi_dd, sG = SYM_LPSI(*_args(vp, dd, own, (res.F, res.T), n1, n1))
        for y, y_d, y_dd, want, lm, ang, row in ((sl, sl_d, sl_dd, wl, lam[0], False, sG[0]),
                                                  (spsi, spsi_d, spsi_dd, wpsi, lam[1], True, sG[1])):
            cmd, scale = _cmd(y, y_d, want, lm, ang)
            # y_dd is f + G [F, T]; F, T are large when f is: the scale counts the inputs' terms too
            scale += abs(row[0] * res.F) + abs(row[1] * res.T)
            close(y_dd, cmd, scale, "lpsi error dynamics")


def test_ll_law_imposes_error_dynamics():
    """Plugging F, T of laws.ll into the symbolic (l1'', l2'') gives y_d'' - 2 lam e' - lam^2 e (Eq. 31)."""
    rng = np.random.default_rng(12)
    for vp, dd, own, _FT, n1, n2 in _points(6, need_ll=True):
        lam = (float(rng.uniform(0.1, 2.0)), float(rng.uniform(0.1, 2.0)))
        w1, w2 = _desired(rng), _desired(rng)
        res = laws.ll(own, n1, n2, w1, w2, vp, dd, lam)
        assert res.guard is None
        sl1, sl2, sl1_d, sl2_d, sl1_dd, sl2_dd, sG, _s = SYM_LL(*_args(vp, dd, own, (res.F, res.T), n1, n2))
        for y, y_d, y_dd, want, lm, row in ((sl1, sl1_d, sl1_dd, w1, lam[0], sG[0]),
                                             (sl2, sl2_d, sl2_dd, w2, lam[1], sG[1])):
            cmd, scale = _cmd(y, y_d, want, lm)
            scale += abs(row[0] * res.F) + abs(row[1] * res.T)
            close(y_dd, cmd, scale, "ll error dynamics")


def test_track_point_imposes_error_dynamics():
    """track_point: the symbolic p'' under its F, T is P'' - 2 lam (p' - P') - lam^2 (p - P) per axis."""
    rng = np.random.default_rng(13)
    for vp, dd, own, _FT, n1, n2 in _points(7):
        lam = (float(rng.uniform(0.1, 2.0)), float(rng.uniform(0.1, 2.0)))
        pos, vel, acc = tuple(rng.uniform(-20, 20, 2)), tuple(rng.uniform(-5, 5, 2)), tuple(rng.uniform(-2, 2, 2))
        res = laws.track_point(own, vp, dd, pos, vel, acc, lam)
        assert res.guard is None
        spx, spy, spx_d, spy_d, spx_dd, spy_dd, sG = SYM_POINT(*_args(vp, dd, own, (res.F, res.T), n1, n2))
        close(res.outputs[0], spx, 0.0, "p_x")
        close(res.outputs[1], spy, 0.0, "p_y")
        for k, (p_, p_d, p_dd, row) in enumerate(((spx, spx_d, spx_dd, sG[0]), (spy, spy_d, spy_dd, sG[1]))):
            e, e_d = p_ - pos[k], p_d - vel[k]
            cmd = acc[k] - 2 * lam[k] * e_d - lam[k] ** 2 * e
            scale = abs(acc[k]) + abs(2 * lam[k] * e_d) + abs(lam[k] ** 2 * e)
            scale += abs(row[0] * res.F) + abs(row[1] * res.T)
            close(p_dd, cmd, scale, f"track axis {k}")
            close(res.errors[k], e, abs(p_) + abs(pos[k]), f"track error {k}")
            close(res.error_rates[k], e_d, abs(p_d) + abs(vel[k]), f"track error rate {k}")


def test_lpsi_law_errors_reported():
    """LawResult of lpsi reports e = y - y_d (psi wrapped) and e' = y' - y_d' of the symbolic outputs."""
    rng = np.random.default_rng(14)
    for vp, dd, own, _FT, n1, _n2 in _points(8)[:100]:
        wl, wpsi = _desired(rng), _desired(rng, angle=True)
        res = laws.lpsi(own, n1, wl, wpsi, vp, dd, (0.4, 0.7))
        sl, spsi, sl_d, spsi_d, *_ = SYM_LPSI(*_args(vp, dd, own, (0.0, 0.0), n1, n1))
        close(res.errors[0], sl - wl.value, abs(sl) + abs(wl.value), "e_l")
        close_angle(res.errors[1], spsi - wpsi.value, "e_psi")
        assert -math.pi <= res.errors[1] < math.pi
        close(res.error_rates[0], sl_d - wl.rate, abs(sl_d) + abs(wl.rate), "e_l'")
        close(res.error_rates[1], spsi_d - wpsi.rate, abs(spsi_d) + abs(wpsi.rate), "e_psi'")


# ---------------------------------------------------------------- corrected seed Eq. 2 -------------------


def test_world_accelerations_are_second_derivatives_of_position():
    for vp, dd, own, FT, n1, n2 in _points(9):
        sx, sy, sth = SYM_WORLD(*_args(vp, dd, own, FT, n1, n2))
        ax, ay, al = model.world_accelerations(vp, own.theta, own.u, own.v, own.r, *FT)
        # scale: the largest single contributions, F/m11, T/m33 and the Coriolis/damping terms
        u, v, r = own.u, own.v, own.r
        scale = (abs(FT[0]) / vp.m11 + abs(vp.m22 * v * r + vp.d11 * u) / vp.m11
                 + abs(vp.m11 * u * r + vp.d22 * v) / vp.m22 + abs(u * r) + abs(v * r))
        close(ax, sx, scale, "x''")
        close(ay, sy, scale, "y''")
        close(al, sth, abs(FT[1]) / vp.m33 + abs((vp.m22 - vp.m11) * u * v + vp.d33 * r) / vp.m33, "th''")
