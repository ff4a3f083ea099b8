"""Tests of usvctl.core.mixer: round trips, the saturation policies, signs and the config errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvctl.core.mixer import MixResult, PropellerRudder, ThrustCurve, TwinThrusters, mixer_from_config

REL = 1e-9

maxima = st.floats(1.0, 1000.0)
curves = st.builds(ThrustCurve, maxima, maxima, st.sampled_from(["linear", "quadratic"]))
unit = st.floats(-1.0, 1.0)
twins = st.builds(TwinThrusters, st.floats(0.2, 5.0), curves, st.sampled_from(["torque", "force", "scale"]))
rudders = st.builds(PropellerRudder, curves, st.floats(1.0, 200.0),
                    st.one_of(st.just(0.0), st.floats(1e-4, 0.2)), st.sampled_from(["force", "torque"]))


# ---- independent descriptions of the feasible sets, in thrust units --------------------------------

def _limits(c: ThrustCurve) -> tuple[float, float]:
    return -c.max_reverse, c.max_forward


def twin_F_interval(m: TwinThrusters, T: float) -> tuple[float, float]:
    """Feasible F for a given T, from the left thrust: t_l in [lo, hi] and t_r = t_l + D in [lo, hi]."""
    lo, hi = _limits(m.thruster)
    D = 2.0 * T / m.separation
    tl_min, tl_max = max(lo, lo - D), min(hi, hi - D)
    return 2.0 * tl_min + D, 2.0 * tl_max + D


def twin_D_interval(m: TwinThrusters, F: float) -> tuple[float, float]:
    """Feasible thrust difference D = 2T/b for a given F: t_l in [lo, hi] and t_r = F - t_l in [lo, hi]."""
    lo, hi = _limits(m.thruster)
    tl_min, tl_max = max(lo, F - hi), min(hi, F - lo)
    return F - 2.0 * tl_max, F - 2.0 * tl_min


def twin_margin(m: TwinThrusters, F: float, T: float) -> float:
    """> 0 strictly inside the parallelogram, < 0 outside (thrust units)."""
    f_lo, f_hi = twin_F_interval(m, T)
    return min(F - f_lo, f_hi - F)


def twin_scale(m: TwinThrusters) -> float:
    lo, hi = _limits(m.thruster)
    return hi - lo


def rudder_margin(m: PropellerRudder, F: float, T: float, u: float) -> float:
    lo, hi = _limits(m.propeller)
    cap = m.rudder_gain * (max(u, 0.0) ** 2 + m.wash_gain * max(F, 0.0))
    return min(F - lo, hi - F, (cap - abs(T)) / m.rudder_gain)


def close(a: float, b: float, scale: float) -> bool:
    return abs(a - b) <= REL * scale


def hand_thrust(c: ThrustCurve, cmd: float) -> float:
    """The thrust of one actuator at a command in [-1, 1], from the curve's definition (not ThrustCurve.thrust):
    max_forward or max_reverse times cmd (linear) or cmd |cmd| (quadratic)."""
    full = c.max_forward if cmd >= 0.0 else c.max_reverse
    return full * (cmd if c.kind == "linear" else cmd * abs(cmd))


def hand_forces(m, commands, u: float | None) -> tuple[float, float]:
    """(F, T) the commands really make, by hand from the geometry (not the mixer's to_forces): twin thrusters at
    y = +b/2 (left) and -b/2 (right): F = t_l + t_r, T = (b/2)(t_r - t_l); a rudder: F = thrust,
    T = k_r (max(u, 0)^2 + wash max(thrust, 0)) rudder."""
    if isinstance(m, TwinThrusters):
        tl, tr = (hand_thrust(m.thruster, c) for c in commands)
        return tl + tr, 0.5 * m.separation * (tr - tl)
    t = hand_thrust(m.propeller, commands[0])
    return t, m.rudder_gain * (max(u, 0.0) ** 2 + m.wash_gain * max(t, 0.0)) * commands[1]


def check_common(m, res: MixResult, F: float, T: float, u: float | None = None) -> None:
    """The commands are in range and MixResult.F, T are what the actuators make of them (computed here by hand,
    independently of the mixer: the same few products in another order, so equal to 1e-12 relative)."""
    assert all(math.isfinite(c) and -1.0 <= c <= 1.0 for c in res.commands)
    assert hand_forces(m, res.commands, u) == pytest.approx((res.F, res.T), rel=1e-12, abs=1e-9)


# ---- round trips inside the feasible set ------------------------------------------------------------

@given(twins, st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_twin_round_trip_inside(m: TwinThrusters, a: float, c: float):
    lo, hi = _limits(m.thruster)
    tl, tr = lo + a * (hi - lo), lo + c * (hi - lo)
    F, T = tl + tr, 0.5 * m.separation * (tr - tl)
    res = m.to_commands(F, T)
    check_common(m, res, F, T)
    s = twin_scale(m)
    assert close(res.F, F, s) and close(res.T, T, 0.5 * m.separation * s)
    if 1e-6 < a < 1 - 1e-6 and 1e-6 < c < 1 - 1e-6:
        assert not res.saturated


@given(rudders, st.floats(0.0, 1.0), unit, st.floats(-2.0, 6.0))
def test_rudder_round_trip_inside(m: PropellerRudder, a: float, frac: float, u: float):
    lo, hi = _limits(m.propeller)
    F = lo + a * (hi - lo)
    q = max(u, 0.0) ** 2 + m.wash_gain * max(F, 0.0)
    T = m.rudder_gain * q * frac
    res = m.to_commands(F, T, u)
    check_common(m, res, F, T, u)
    assert close(res.F, F, hi - lo)
    assert close(res.T, T, m.rudder_gain * (36.0 + m.wash_gain * hi))
    if 1e-6 < a < 1 - 1e-6 and abs(frac) < 1 - 1e-6 and q > 1e-6:
        assert not res.saturated


# ---- twin saturation policy -------------------------------------------------------------------------

@settings(max_examples=400)
@given(twins, st.floats(-2.5, 2.5), st.floats(-2.5, 2.5))
def test_twin_policy(m: TwinThrusters, fF: float, fT: float):
    lo, hi = _limits(m.thruster)
    s, half_b = twin_scale(m), 0.5 * m.separation
    F, T = fF * 2 * max(hi, -lo), fT * half_b * s
    res = m.to_commands(F, T)
    check_common(m, res, F, T)
    tol = REL * s
    assert twin_margin(m, res.F, res.T) >= -tol  # the result is producible
    Dn, Dn_res = T / half_b, res.T / half_b  # torques in thrust units
    margin = twin_margin(m, F, T)
    same = abs(res.F - F) <= tol and abs(Dn_res - Dn) <= tol
    if margin > tol:
        assert not res.saturated and same
    elif margin < -3 * tol:  # outside by more than rounding: some component moves by > tol
        assert res.saturated and not same

    if m.priority == "torque":
        if abs(Dn) <= s * (1 - 1e-9):
            assert abs(Dn_res - Dn) <= tol  # torque kept
            f_lo, f_hi = twin_F_interval(m, T)
            assert abs(res.F - min(max(F, f_lo), f_hi)) <= tol
            # brute force: no feasible F on a grid of left thrusts is closer to the asked F
            tl = np.linspace(lo, hi, 2001)
            ok = (tl + Dn >= lo) & (tl + Dn <= hi)
            assert abs(res.F - F) <= np.min(np.abs(2 * tl[ok] + Dn - F)) + tol
        else:
            assert abs(Dn_res - math.copysign(s, Dn)) <= tol and abs(res.F - (lo + hi)) <= tol
    elif m.priority == "force":
        if 2 * lo * (1 - 1e-9) <= F <= 2 * hi * (1 - 1e-9):
            assert abs(res.F - F) <= tol  # force kept
            d_lo, d_hi = twin_D_interval(m, F)
            assert abs(Dn_res - min(max(Dn, d_lo), d_hi)) <= tol
            tl = np.linspace(lo, hi, 2001)
            ok = (F - tl >= lo) & (F - tl <= hi)
            assert abs(Dn_res - Dn) <= np.min(np.abs(F - 2 * tl[ok] - Dn)) + tol
        else:
            assert abs(res.F - min(max(F, 2 * lo), 2 * hi)) <= tol and abs(Dn_res) <= tol
    else:
        norm = math.hypot(F, Dn)
        assert abs(res.F * Dn - Dn_res * F) <= tol * norm  # same direction
        assert res.F * F + Dn_res * Dn >= -tol * norm
        assert math.hypot(res.F, Dn_res) <= norm + tol
        if res.saturated:
            assert abs(twin_margin(m, res.F, res.T)) <= tol  # largest feasible factor: on the boundary


def test_twin_policy_examples():
    c = ThrustCurve(300.0, 150.0, "quadratic")
    # asked F = 600, T = 100 N m with b = 1: t_r - t_l = 200 needs t_l <= 100 -> F = 400 at most
    r = TwinThrusters(1.0, c, "torque").to_commands(600.0, 100.0)
    assert r.saturated and r.T == pytest.approx(100.0) and r.F == pytest.approx(400.0)
    r = TwinThrusters(1.0, c, "force").to_commands(600.0, 100.0)
    assert r.saturated and r.F == pytest.approx(600.0) and r.T == pytest.approx(0.0, abs=1e-9)
    r = TwinThrusters(1.0, c, "scale").to_commands(600.0, 100.0)  # s (600 + 200) = 600 -> s = 0.75
    assert r.saturated and r.F == pytest.approx(450.0) and r.T == pytest.approx(75.0)
    # torque beyond reach: |t_r - t_l| <= 450 -> |T| <= 225, at F = 150
    r = TwinThrusters(1.0, c, "torque").to_commands(0.0, -1000.0)
    assert r.saturated and r.T == pytest.approx(-225.0) and r.F == pytest.approx(150.0)
    assert r.commands == pytest.approx((1.0, -1.0))


# ---- propeller-rudder saturation policy -------------------------------------------------------------

@settings(max_examples=400)
@given(rudders, st.floats(-2.0, 2.0), st.floats(-3.0, 3.0), st.floats(-2.0, 6.0))
def test_rudder_policy(m: PropellerRudder, fF: float, fT: float, u: float):
    lo, hi = _limits(m.propeller)
    k, c = m.rudder_gain, m.wash_gain
    T_scale = k * (max(u, 0.0) ** 2 + c * hi) + 1.0
    F, T = fF * hi, fT * T_scale
    res = m.to_commands(F, T, u)
    check_common(m, res, F, T, u)
    tol_F, tol_T = REL * (hi - lo), REL * T_scale
    q_of = lambda t: max(u, 0.0) ** 2 + c * max(t, 0.0)  # noqa: E731
    t_exp = min(max(F, lo), hi)
    if m.priority == "torque" and c > 0 and abs(T) > k * q_of(t_exp):
        t_exp = max(t_exp, min((abs(T) / k - max(u, 0.0) ** 2) / c, hi))
    q = q_of(t_exp)
    T_exp = min(max(T, -k * q), k * q) if q > 1e-9 else 0.0
    assert abs(res.F - t_exp) <= tol_F and abs(res.T - T_exp) <= tol_T
    if q <= 1e-9:
        assert res.commands[1] == 0.0 and res.saturated == (T != 0.0 or not lo <= F <= hi)
    margin = rudder_margin(m, F, T, u)
    same = abs(res.F - F) <= tol_F and abs(res.T - T) <= tol_T
    if margin > max(tol_F, tol_T / k):
        assert not res.saturated and same
    elif margin < -3 * max(tol_F, tol_T / k):
        assert res.saturated and not same
    if m.priority == "force" and lo <= F <= hi:
        assert res.F == pytest.approx(F, rel=1e-12, abs=tol_F)


def test_rudder_torque_raises_thrust_for_wash():
    c = ThrustCurve(200.0, 100.0)
    force = PropellerRudder(c, rudder_gain=40.0, wash_gain=0.05, priority="force")
    torque = PropellerRudder(c, rudder_gain=40.0, wash_gain=0.05, priority="torque")
    # at rest with F = 0 the rudder has no authority; 100 N m needs q = 2.5 -> thrust 50 N
    r = force.to_commands(0.0, 100.0, 0.0)
    assert r.commands == (0.0, 0.0) and r.T == 0.0 and r.saturated
    r = torque.to_commands(0.0, 100.0, 0.0)
    assert r.saturated and r.F == pytest.approx(50.0) and r.T == pytest.approx(100.0)
    assert r.commands == pytest.approx((0.25, 1.0))
    r = torque.to_commands(0.0, 1e6, 1.0)  # beyond reach: full throttle, full rudder
    assert r.commands == pytest.approx((1.0, 1.0)) and r.T == pytest.approx(40.0 * (1.0 + 10.0))
    r = torque.to_commands(-50.0, 10.0, 1.0)  # rudder alone suffices: the force is kept
    assert not r.saturated and r.F == pytest.approx(-50.0) and r.T == pytest.approx(10.0)


@pytest.mark.parametrize("F, T", [(math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0), (math.nan, math.nan)])
def test_non_finite_gives_neutral(F, T):
    twin = TwinThrusters(1.0, ThrustCurve(100.0, 50.0))
    rud = PropellerRudder(ThrustCurve(100.0, 50.0), 10.0, 0.1, "torque")
    for res in (twin.to_commands(F, T), rud.to_commands(F, T, 1.0)):
        assert res.commands == (0.0, 0.0) and res.saturated and (res.F, res.T) == (0.0, 0.0)
    assert rud.to_commands(1.0, 1.0, math.nan).commands == (0.0, 0.0)


# ---- signs and curves -------------------------------------------------------------------------------

@given(twins, st.floats(1e-3, 1.0), st.floats(-1.0, 1.0))
def test_twin_signs(m: TwinThrusters, fT: float, fF: float):
    lo, hi = _limits(m.thruster)
    T = fT * 0.25 * m.separation * (hi - lo)
    F = (lo + hi) + fF * 0.25 * (hi - lo)
    left, right = m.to_commands(F, T).commands
    assert right > left
    left, right = m.to_commands(F, -T).commands
    assert left > right
    left, right = m.to_commands(fT * hi, 0.0).commands
    assert left == right > 0.0


def test_rudder_sign():
    m = PropellerRudder(ThrustCurve(100.0, 50.0), rudder_gain=20.0)
    assert m.to_commands(50.0, 5.0, 2.0).commands[1] > 0.0
    assert m.to_commands(50.0, -5.0, 2.0).commands[1] < 0.0


@given(maxima, maxima, st.floats(-1.0, 1.0))
def test_quadratic_command(fwd: float, rev: float, frac: float):
    c = ThrustCurve(fwd, rev, "quadratic")
    thrust = frac * (fwd if frac >= 0 else rev)
    cmd, sat = c.command(thrust)
    assert not sat
    assert cmd == pytest.approx(math.copysign(math.sqrt(abs(thrust) / (fwd if thrust >= 0 else rev)), thrust),
                                rel=1e-12, abs=1e-15)
    assert c.thrust(cmd) == pytest.approx(thrust, rel=1e-12, abs=1e-12)
    lin = ThrustCurve(fwd, rev)
    assert lin.command(thrust)[0] == pytest.approx(frac, rel=1e-12, abs=1e-15)


def test_curve_saturation_and_asymmetry():
    c = ThrustCurve(300.0, 150.0, "quadratic")
    assert c.thrust(-1.0) == -150.0 and c.thrust(1.0) == 300.0 and c.thrust(-0.5) == -37.5
    assert c.thrust(5.0) == 300.0 and c.thrust(-math.inf) == -150.0
    assert c.command(400.0) == (1.0, True) and c.command(-200.0) == (-1.0, True)
    assert c.command(math.nan) == (0.0, True)


# ---- configuration ----------------------------------------------------------------------------------

SKID = {"frame": "skid", "separation": 1.2,
        "thruster": {"max_forward": 300, "max_reverse": 150, "curve": "quadratic"}, "priority": "torque"}
RUDDER = {"frame": "rudder", "propeller": {"max_forward": 200, "max_reverse": 80},
          "rudder_gain": 40.0, "wash_gain": 0.05, "priority": "force"}


def test_config_builds():
    m = mixer_from_config(SKID)
    assert m == TwinThrusters(1.2, ThrustCurve(300, 150, "quadratic"), "torque")
    r = mixer_from_config(RUDDER)
    assert r == PropellerRudder(ThrustCurve(200, 80), 40.0, 0.05, "force")
    assert mixer_from_config({"frame": "skid", "separation": 1, "thruster": {"max_forward": 1, "max_reverse": 1}}
                             ).priority == "torque"


def _with(base: dict, path: str, value):
    spec = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    *head, last = path.split(".")
    target = spec[head[0]] if head else spec
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return spec


@pytest.mark.parametrize("base, path, value, field", [
    (SKID, "frame", "hovercraft", "frame"),
    (SKID, "frame", KeyError, "frame"),
    (SKID, "separation", -1.0, "separation"),
    (SKID, "separation", KeyError, "separation"),
    (SKID, "separation", "wide", "separation"),
    (SKID, "thruster.max_forward", 0, "thruster.max_forward"),
    (SKID, "thruster.max_reverse", -150, "thruster.max_reverse"),
    (SKID, "thruster.max_reverse", math.inf, "thruster.max_reverse"),
    (SKID, "thruster.max_forward", KeyError, "thruster.max_forward"),
    (SKID, "thruster.curve", "cubic", "thruster.curve"),
    (SKID, "thruster.gain", 2.0, "thruster.gain"),
    (SKID, "thruster", 300, "thruster"),
    (SKID, "priority", "speed", "priority"),
    (SKID, "rudder_gain", 1.0, "rudder_gain"),
    (RUDDER, "rudder_gain", 0.0, "rudder_gain"),
    (RUDDER, "wash_gain", -0.1, "wash_gain"),
    (RUDDER, "priority", "scale", "priority"),
    (RUDDER, "propeller", KeyError, "propeller"),
    (RUDDER, "propeller.max_forward", True, "propeller.max_forward"),
    (RUDDER, "separation", 1.0, "separation"),
])
def test_config_errors_name_field(base, path, value, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        mixer_from_config(_with(base, path, value))


def test_config_not_a_mapping():
    with pytest.raises(ValueError, match="mapping"):
        mixer_from_config(["skid"])


# ---- the feasible sets the safety layer works in (halfplanes), and the survivors of a mutation run ------------

def _inside(rows, F, T, tol):
    return all(a * F + b * T <= e + tol for a, b, e in rows)


@pytest.mark.parametrize("curve", [ThrustCurve(400.0, 200.0), ThrustCurve(300.0, 250.0, "quadratic")])
def test_twin_halfplanes_are_the_set_of_forces_the_two_thrusters_make(curve):
    """TwinThrusters.halfplanes: {a F + b T <= e} is the image of the thrust box [-rev, fwd]^2 under F = t_l + t_r,
    T = (b/2)(t_r - t_l) (a parallelogram): every pair of thrusts in the box gives a point inside (to rounding),
    and a thrust 1 N beyond either end of its range puts the point outside (1 N beyond at least one row: the
    rows have |a| = 1). The separation 0.8 makes 2 / b differ from 2 b; u does not matter (fixed thrusters)."""
    m = TwinThrusters(0.8, curve)
    rows = m.halfplanes()
    assert m.halfplanes(1.7) == rows
    lo, hi = -curve.max_reverse, curve.max_forward
    grid = np.linspace(lo, hi, 9)
    for tl in grid:
        for tr in grid:
            F, T = tl + tr, 0.4 * (tr - tl)
            assert _inside(rows, F, T, 1e-9)
    for tl in grid:
        for beyond in (lo - 1.0, hi + 1.0):
            for a, b in ((tl, beyond), (beyond, tl)):
                F, T = a + b, 0.4 * (b - a)
                assert not _inside(rows, F, T, 0.5), (a, b)


@pytest.mark.parametrize("u", [1.5, 0.5, -0.5, math.inf, math.nan])
def test_rudder_halfplanes_are_the_propeller_range_and_the_rudder_s_torque_at_u(u):
    """PropellerRudder.halfplanes: F in [-rev, fwd] and |T| <= k_r max(u, 0)^2 (0 astern and for a non-finite u):
    the corners of that box are inside, each side moved out by 1 (N or N m) is outside. u = 1.5 and 0.5 tell
    u^2 from 2 u, u^3 and max(u, 1)^2."""
    m = PropellerRudder(ThrustCurve(400.0, 200.0), rudder_gain=60.0, wash_gain=0.3)
    rows = m.halfplanes(u)
    t_max = 60.0 * max(u, 0.0) ** 2 if math.isfinite(u) else 0.0
    for F in (-200.0, 0.0, 400.0):
        for T in (-t_max, 0.0, t_max):
            assert _inside(rows, F, T, 1e-9), (F, T)
    for F, T in ((-201.0, 0.0), (401.0, 0.0), (0.0, t_max + 1.0), (0.0, -t_max - 1.0), (400.0, t_max + 1.0),
                 (-200.0, -t_max - 1.0)):
        assert not _inside(rows, F, T, 0.5), (F, T)


def test_scale_priority_keeps_the_direction_with_thrusters_weaker_than_a_newton():
    """TwinThrusters.to_commands, priority scale, ``abs(D) - F > 0.0`` -> ``> 1.0``: the reverse bound s (|D| - F)
    <= -2 lo applies however small |D| - F is. Thrusters of 0.3 N forward and 0.2 N astern, b = 1: F = 0, T = 0.4
    asks D = 0.8, 0.4 beyond what reverse allows; s = 0.4 / 0.8 = 1/2 gives t_l = -0.2, t_r = 0.2: F = 0, T = 0.2
    (the request scaled, its direction kept), not a lopsided F = 0.1."""
    m = TwinThrusters(1.0, ThrustCurve(0.3, 0.2), "scale")
    out = m.to_commands(0.0, 0.4)
    assert out.saturated and out.F == pytest.approx(0.0, abs=1e-15) and out.T == pytest.approx(0.2, abs=1e-15)


def test_force_priority_beyond_full_forward_is_saturated():
    """TwinThrusters.to_commands, priority force, ``_clip(F, 2 lo, 2 hi)`` -> ``3.0 * hi``: 1.5 times what both
    thrusters give together, no torque: both at full (F = 2 hi = 800 N) and saturated, the request not made (with
    the mutant the commands are the same, but f = F and d = D = 0 say unsaturated)."""
    m = TwinThrusters(1.0, ThrustCurve(400.0, 200.0), "force")
    out = m.to_commands(1200.0, 0.0)
    assert out.commands == (1.0, 1.0) and out.F == 800.0 and out.T == 0.0 and out.saturated


def test_thrust_clips_its_command_to_plus_minus_one():
    """ThrustCurve.thrust, the clip's bounds 1 -> 2 and -1 -> -2: a command of 1.5 is full forward, -1.5 full
    astern (the docstring: "clipped to [-1, 1]"), for both shapes."""
    for kind in ("linear", "quadratic"):
        c = ThrustCurve(400.0, 250.0, kind)
        assert c.thrust(1.5) == 400.0 and c.thrust(-1.5) == -250.0
        assert c.thrust(2.5) == 400.0 and c.thrust(-2.5) == -250.0


def test_no_thrust_is_a_positive_zero_command():
    """ThrustCurve.command, ``c if thrust >= 0 else -c`` -> ``thrust > 0``: no thrust (+0 or -0) is the command
    +0.0, not -0.0 (which prints as "-0.00" in a status line or a log); unsaturated."""
    c = ThrustCurve(400.0, 250.0)
    for zero in (0.0, -0.0):
        cmd, sat = c.command(zero)
        assert cmd == 0.0 and math.copysign(1.0, cmd) == 1.0 and not sat


def test_twin_thrusters_refusals_name_the_field():
    """TwinThrusters.__post_init__: the error names what is wrong (separation, thruster, priority)."""
    curve = ThrustCurve(400.0, 200.0)
    with pytest.raises(ValueError, match=r"^separation must be a finite number > 0, got 0\.0$"):
        TwinThrusters(0.0, curve)
    with pytest.raises(ValueError, match=r"^thruster must be a ThrustCurve, got 'x'$"):
        TwinThrusters(1.0, "x")
    with pytest.raises(ValueError, match=r"^priority must be one of torque, force, scale, got 'both'$"):
        TwinThrusters(1.0, curve, "both")


def test_scale_priority_keeps_the_direction_forward_with_thrusters_weaker_than_a_newton():
    """TwinThrusters.to_commands, priority scale, ``abs(D) + F > 0.0`` -> ``> 1.0``: the forward bound s (|D| + F)
    <= 2 hi applies however small the request. Thrusters of 0.3 N: F = 0.8 N straight ahead is scaled by 0.6 / 0.8
    to both at full (F = 0.6 N) and reported saturated."""
    m = TwinThrusters(1.0, ThrustCurve(0.3, 0.2), "scale")
    out = m.to_commands(0.8, 0.0)
    assert out.saturated and out.commands == (1.0, 1.0) and out.F == pytest.approx(0.6, abs=1e-15) and out.T == 0.0
