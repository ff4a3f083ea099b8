"""The laws' guards: what happens near their singularities and with numbers that are not numbers."""

from __future__ import annotations

import math

import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from pathlib import Path

from usvctl.core import laws

from usvctl.offline import metrics
from usvctl.config import scenario_from_dict
from usvctl.core.laws import Desired, Neighbour, Own
from usvctl.core.model import VesselParams
from usvctl.offline.sim import simulate

P = VesselParams()
LAM = (0.4, 0.4)
finite = st.floats(-50, 50, allow_nan=False)
weird = st.sampled_from([math.nan, math.inf, -math.inf])
SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"


def _neighbour_at(x, y):
    return Neighbour(x, y, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@given(st.tuples(*[finite] * 6), st.integers(0, 5), weird)
@settings(max_examples=200)
def test_non_finite_input_gives_neutral_and_says_so(state, k, bad):
    own = list(state)
    own[k] = bad
    for res in (laws.lpsi(Own(*own), _neighbour_at(0, 0), Desired(3.0), Desired(1.0), P, 1.0, LAM),
                laws.ll(Own(*own), _neighbour_at(0, 0), _neighbour_at(0, -4), Desired(4.0), Desired(4.0), P, 1.0, LAM),
                laws.track_point(Own(*own), P, 1.0, (0, 0), (1, 0), (0, 0), LAM)):
        assert (res.F, res.T, res.guard) == (0.0, 0.0, "non_finite")


@given(st.sampled_from(["value", "rate", "accel"]), weird)
def test_non_finite_desired_value_gives_neutral(field, bad):
    want = Desired(**{"value": 3.0, "rate": 0.0, "accel": 0.0, field: bad})
    res = laws.lpsi(Own(2, 1, 0.2, 1, 0, 0), _neighbour_at(0, 0), want, Desired(1.0), P, 1.0, LAM)
    assert (res.F, res.T, res.guard) == (0.0, 0.0, "non_finite")


@given(st.floats(0.0, laws.L_MIN * 0.999), st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi))
def test_lpsi_short_range_is_finite_and_flagged(l, direction, heading):
    """Point p within l_min of the neighbour (psi undefined): finite forces, guard reported."""
    d = 1.0
    px, py = l * math.cos(direction), l * math.sin(direction)
    own = Own(px - d * math.cos(heading), py - d * math.sin(heading), heading, 0.5, 0.0, 0.0)
    res = laws.lpsi(own, _neighbour_at(0, 0), Desired(3.0), Desired(math.pi / 2), P, d, LAM)
    assert res.guard == "lpsi_short_range"
    assert math.isfinite(res.F) and math.isfinite(res.T)


def test_lpsi_short_range_matches_tracking_the_desired_point():
    """The fallback drives p toward q1 + l^d e(theta1 + psi^d): the same F, T as the tracking law there."""
    own = Own(-1.05, 0.0, 0.0, 0.5, 0.0, 0.0)  # p at (-0.05, 0)
    nb = Neighbour(0, 0, 1, 0, 0, 0, 0.3, 0, 0)
    res = laws.lpsi(own, nb, Desired(3.0), Desired(2.0), P, 1.0, LAM)
    target = (3.0 * math.cos(2.3), 3.0 * math.sin(2.3))
    ref = laws.track_point(own, P, 1.0, target, (1.0, 0.0), (0.0, 0.0), LAM)
    assert (res.F, res.T) == (ref.F, ref.T)


@given(st.floats(-0.099, 0.099), st.floats(1.0, 8.0), st.floats(-math.pi, math.pi))
def test_ll_near_collinear_is_bounded_and_flagged(offset, spacing, heading):
    """p nearly on the line through both neighbours: damped least squares keeps F, T bounded."""
    d = 1.0
    px, py = spacing, offset  # neighbours at (0, 0) and (-spacing, 0): nearly collinear
    own = Own(px - d * math.cos(heading), py - d * math.sin(heading), heading, 1.0, 0.0, 0.0)
    nb1, nb2, wants = _neighbour_at(0, 0), _neighbour_at(-spacing, 0), (Desired(spacing), Desired(2 * spacing))
    res = laws.ll(own, nb1, nb2, *wants, P, d, LAM)
    s = abs(math.sin(math.atan2(py, px) - math.atan2(py, px + spacing)))
    if s < laws.SIN_MIN:
        assert res.guard == "ll_singular"
    # bounded: the law solves the unit-scaled system [cos g_k, sin g_k] . (a, b) = w_k for a = F / m11,
    # b = T d / m33, w_k = l_k''(commanded, Eq. 31) - f_k. Damped least squares (a, b) = M^T (M M^T + mu I)^-1 w,
    # mu = sin_min^2 - S^2: M's singular values obey s1^2 + s2^2 = 2, s1 s2 = |S|, so the weak one s2 lies in
    # [|S| / sqrt(2), |S|] and its gain s2 / (s2^2 + mu) <= sqrt(2) / sin_min (increasing in s2 up to the switch);
    # the strong one's is <= 1 / s1 <= 1. So |(a, b)| <= sqrt(2) |w| / sin_min. Rounding: relative ~1e-13, inside
    # the 1e-9 margin (a 3000x weaker mu lets the gain far above the bound near S = 0).
    l1, l2, l1_dot, l2_dot, f1, f2, G, S = laws.ll_io(own, nb1, nb2, P, d)
    w = [want.accel - 2.0 * LAM[k] * (ld - want.rate) - LAM[k] ** 2 * (lk - want.value) - fk
         for k, (want, lk, ld, fk) in enumerate(zip(wants, (l1, l2), (l1_dot, l2_dot), (f1, f2)))]
    a, b = res.F / P.m11, res.T * d / P.m33
    if abs(S) < laws.SIN_MIN:
        assert math.hypot(a, b) <= math.sqrt(2.0) * math.hypot(*w) / laws.SIN_MIN * (1.0 + 1e-9), (a, b, w, S)
    else:  # exact: (a, b) solves the system (condition <= 2 / sin_min = 20)
        for k in range(2):
            ck, sk = G[k][0] * P.m11, G[k][1] * P.m33 / d
            assert abs(ck * a + sk * b - w[k]) <= 1e-12 * (abs(a) + abs(b) + abs(w[k])) * 20, (k, a, b, w)


def test_ll_exact_solution_away_from_the_singularity_is_not_damped():
    own = Own(-4.0, -3.0, 0.0, 1.0, 0.0, 0.0)
    res = laws.ll(own, _neighbour_at(0, 0), _neighbour_at(0, -4), Desired(4.0), Desired(4.0), P, 1.0, LAM)
    assert res.guard is None


def test_saturating_actuators_are_reported_and_checked():
    """Twin thrusters too weak for the seed 4.2 start: the saturated fraction is measured, check says so."""
    data = yaml.safe_load((SCENARIOS / "seed-4.2-ll-line.yaml").read_text())
    data["defaults"]["actuators"] = {"frame": "skid", "separation": 1.0,
                                     "thruster": {"max_forward": 40.0, "max_reverse": 20.0}}
    data["check"] = {"max_saturated_fraction": 0.05}
    result = simulate(scenario_from_dict(data))
    k = result.column(3)
    assert abs(result.F[:, k]).max() <= 80.0 + 1e-9  # two thrusters of 40 N
    assert abs(result.F_law[:, k]).max() > 80.0       # the law asked for more
    kinds = [p[1] for p in metrics.judge(result, 3)]
    assert "saturated" in kinds


def _ll_boat_started_ahead(reattach: bool):
    """Seed 4.2 with boat 3 started ahead of the leaders, on the mirror side of its slot."""
    data = yaml.safe_load((SCENARIOS / "seed-4.2-ll-line.yaml").read_text())
    data["boats"][2]["initial"] = {"x": 6.0, "y": -2.0, "heading_deg": 0.0, "u": 1.4}
    data["daemon"] = dict(data.get("daemon") or {}, reattach=reattach)
    return [p[1] for p in metrics.judge(simulate(scenario_from_dict(data)), 3)]


def test_check_flags_an_ll_boat_that_settles_on_the_mirror_side():
    """The seed's plain law (no re-attachment, so no side recovery): it holds 4 m and 4 m on the wrong side."""
    kinds = _ll_boat_started_ahead(reattach=False)
    assert "mirror_side" in kinds
    assert "not_converged" not in kinds  # both distances are held: only the side is wrong


def test_the_side_recovery_brings_that_boat_to_its_own_side():
    """With re-attachment (the default) the same start recovers its side (usvctl.core.controller)."""
    kinds = _ll_boat_started_ahead(reattach=True)
    assert not {"mirror_side", "not_converged", "turned_over", "astern", "spinning"} & set(kinds), kinds


def test_a_boat_that_blows_up_under_continuous_evaluation_is_reported_not_fatal():
    """With gains far beyond reason and thrusters that deliver whatever is asked, the boats diverge; inside
    RK4 a stage state can be infinite (math.cos raises on it). The run must end with both boats flagged as
    diverged."""
    from usvctl.offline.sim import simulate

    sc = scenario_from_dict(yaml.safe_load("""
name: blow-up
duration: 10
defaults: {d: 1.0, lambda: [40.0, 40.0],
           actuators: {frame: skid, separation: 1.0, thruster: {max_forward: 1.0e+12, max_reverse: 1.0e+12}}}
boats:
  - {id: 1, law: virtual, trajectory: {kind: line, start: [0, 0], heading_deg: 0, speed: 1.0}}
  - {id: 2, law: lpsi, neighbours: [1], initial: {x: -5, y: -20, heading_deg: 180, u: 0}}
  - {id: 3, law: lpsi, neighbours: [2], initial: {x: -8, y: -20, heading_deg: 0, u: 0}}
shapes:
  s: {2: {l: 2.0, psi_deg: 90}, 3: {l: 2.0, psi_deg: 90}}
schedule: [{at: 0, shape: s}]
"""))
    doc = metrics.compute(simulate(sc, evaluation="continuous"))
    assert doc["boats"]["2"]["diverged"] and doc["boats"]["3"]["diverged"]
