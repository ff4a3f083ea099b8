"""Re-attachment (usvctl.core.controller, ``reattach=True``): a follower whose neighbour is lost flies to
the lost boat's neighbours (or its ``reattach:`` list) at the place the shape gives it, through a smooth
blend, and rejoins its own neighbours when the lost boat is back.

- ``Formation.desired_between`` for a boat's own neighbours is ``Formation.desired`` (slots profile): one
  geometry, whoever it is measured from; for others its rates are those of the values (finite differences);
- the blend starts at the outputs the boat had (no jump in the desired values) and its rate and
  acceleration are the derivatives of its value (finite differences, O(h^2));
- in ``usvctl sim`` (seed-6, boat 3 silent from t = 40 s for 40 s): 5 and 6 re-attach, converge on the
  replacement's geometry, rejoin when 3 is back and end in mode none, converged;
- the fleet file's ``reattach:`` list is obeyed and checked (unknown boats, a boat after this one).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import ConfigError, load_scenario, scenario_from_dict
from usvctl.core.controller import REATTACHED, REJOINING, Attachment, BoatController, Measurement
from usvctl.core.laws import Desired, Neighbour
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SEED6 = ROOT / "config" / "fleets" / "seed-6.yaml"


@pytest.fixture(scope="module")
def seed6():
    return load_scenario(SEED6)


@pytest.mark.parametrize("t", [0.0, 10.0, 31.0, 37.3, 44.9, 80.0])
def test_desired_between_own_neighbours_is_the_formations_desired(seed6, t):
    f = seed6.formation
    for boat in f.followers:
        m = f.members[boat]
        got = f.desired_between(boat, m.law, m.neighbours, t)
        want = f.desired(boat, t)
        for g, w in zip(got, want):
            assert (g.value, g.rate, g.accel) == pytest.approx((w.value, w.rate, w.accel), abs=1e-9)


@pytest.mark.parametrize("boat,law,nbs", [(5, "ll", (1, 4)), (6, "ll", (2, 5)), (6, "lpsi", (5,)), (4, "lpsi", (1,))])
def test_desired_between_other_neighbours_has_consistent_rates(seed6, boat, law, nbs):
    f, h = seed6.formation, 1e-4
    for t in np.linspace(31.0, 45.0, 6):   # inside the rectangle-to-triangle change
        mid, lo, hi = (f.desired_between(boat, law, nbs, s) for s in (t, t - h, t + h))
        for k in range(2):
            assert (hi[k].value - lo[k].value) / (2 * h) == pytest.approx(mid[k].rate, abs=1e-6)
            assert (hi[k].rate - lo[k].rate) / (2 * h) == pytest.approx(mid[k].accel, abs=1e-6)


@pytest.mark.parametrize("law", ["lpsi", "ll"])
def test_the_blend_starts_where_the_boat_is_and_its_rates_are_its_derivatives(law):
    a = Attachment(law, (1,) if law == "lpsi" else (1, 2), None, 10.0, (4.0, 3.0), 8.0)

    def target(t):
        return Desired(6.0 + 0.1 * t, 0.1, 0.0), Desired(-3.0 + 0.02 * t * t, 0.04 * t, 0.04)

    start = a.blend(10.0, target(10.0))
    assert (start[0].value, start[1].value) == pytest.approx((4.0, 3.0), abs=1e-12)
    h = 1e-4
    for t in (11.0, 13.7, 17.5):
        mid, lo, hi = a.blend(t, target(t)), a.blend(t - h, target(t - h)), a.blend(t + h, target(t + h))
        for k in range(2):
            lo_v, hi_v = lo[k].value, hi[k].value
            if law == "lpsi" and k == 1:   # an angle: compare the wrapped difference
                hi_v = lo_v + math.remainder(hi_v - lo_v, 2 * math.pi)
            assert (hi_v - lo_v) / (2 * h) == pytest.approx(mid[k].rate, abs=1e-6)
            assert (hi[k].rate - lo[k].rate) / (2 * h) == pytest.approx(mid[k].accel, abs=1e-6)
    assert a.blend(18.0, target(18.0)) == target(18.0)


def test_an_angle_blends_the_short_way_round():
    a = Attachment("lpsi", (1,), None, 0.0, (5.0, math.radians(170)), 10.0)
    half = a.blend(5.0, (Desired(5.0), Desired(math.radians(-170))))
    assert math.degrees(half[1].value) == pytest.approx(180.0, abs=1e-9)


def _neighbour(x, y, theta=0.0, v=1.0):
    return Neighbour(x, y, v * math.cos(theta), v * math.sin(theta), 0.0, 0.0, theta, 0.0, 0.0)


def test_an_ll_boat_reattaches_to_the_lost_boats_neighbours_with_the_best_geometry(seed6):
    """Boat 5 (l-l to 3 and 4) with 3 lost: 3's neighbours are 1 and 2; of (1, 4) and (2, 4) it takes the
    pair whose directions from its slot are furthest from collinear."""
    f = seed6.formation
    ctrl = BoatController(seed6.boat(5), f, 0.0, 1.0, reattach=True)
    places = f.slots("rectangle")
    views = {j: (_neighbour(*places[j]), "fresh") for j in (1, 2, 3, 4)}
    px, py = places[5][0] + 1.0, places[5][1]
    m = Measurement(places[5][0], places[5][1], 0.0, 1.0, 0.0, 0.0)
    assert ctrl.step(4.95, m, views).mode == "none"      # flying its own law: what follows is a loss
    views[3] = (None, "lost")
    out = ctrl.step(5.0, m, views)
    assert out.mode == REATTACHED and "l-l to" in out.reason
    sines = {}
    for k in (1, 2):
        ua = (places[k][0] - px, places[k][1] - py)
        ub = (places[4][0] - px, places[4][1] - py)
        sines[k] = abs(ua[0] * ub[1] - ua[1] * ub[0]) / (math.hypot(*ua) * math.hypot(*ub))
    best = max(sines, key=sines.get)
    assert ctrl.attachment.neighbours == (best, 4)
    # the boat sits on its slot, so the replacement's desired values are its outputs: a blend of nothing
    assert ctrl.attachment.start == pytest.approx([v.value for v in f.desired_between(5, "ll", (best, 4), 5.0)],
                                                  abs=1e-9)


def test_an_lpsi_boat_with_nobody_left_holds_its_heading(seed6):
    ctrl = BoatController(seed6.boat(2), seed6.formation, 0.0, 1.0, reattach=True)
    out = ctrl.step(3.0, Measurement(0.0, 0.0, 0.3, 1.0, 0.0, 0.0), {1: (None, "lost")})
    assert out.mode == "hold_heading" and ctrl.attachment is None
    # the leader heard again: holding the heading kept no geometry to blend from, so the law flies at once
    # (as at a start before any neighbour is heard), with the formation's own desired values
    out = ctrl.step(3.05, Measurement(0.0, 0.0, 0.3, 1.0, 0.0, 0.0), {1: (_neighbour(3.0, 0.0), "fresh")})
    assert out.mode == "none" and ctrl.attachment is None
    want = seed6.formation.desired(2, 3.05)
    assert out.desired == (want[0].value, want[1].value)


def _silent_3(reattach_list=None):
    data = yaml.safe_load(SEED6.read_text())
    data["faults"] = [{"boat": 3, "at": 40, "kind": "silent", "duration": 40}]
    data["duration"] = 130
    if reattach_list is not None:
        next(b for b in data["boats"] if b["id"] == 6)["reattach"] = reattach_list
    return scenario_from_dict(data, "seed-6, boat 3 silent 40-80 s")


@pytest.fixture(scope="module")
def silent_run():
    sc = _silent_3()
    return sc, simulate(sc)


def test_followers_reattach_rejoin_and_converge(silent_run):
    sc, res = silent_run
    t = res.t
    for b in (5, 6):
        modes = np.array(res.boats[b].modes)
        assert set(modes[(t > 42.0) & (t < 80.0)]) == {REATTACHED}, set(modes[(t > 42.0) & (t < 80.0)])
        back = modes[t >= 80.0]
        assert REJOINING in set(back) and back[-1] == "none"
        e = np.asarray(res.boats[b].errors)[-1]
        assert np.all(np.abs(e) < sc.tolerance_l), e
    # while re-attached their errors (to the replacement's geometry) settle too, before 3 is back: the blends
    # end by ~55 s, and 25 s of Eq. 8 at lambda = 0.6 leave (1 + 15) e^-15 ~ 5e-6 of what they were
    for b in (5, 6):
        e = np.asarray(res.boats[b].errors)[np.argmin(np.abs(t - 79.9))]
        assert np.all(np.abs(e) < sc.tolerance_l), (b, e)


def test_a_reattach_list_is_obeyed():
    """Boat 6 (l-l to 3 and 5) told to re-attach to 4 and 5: with 3 lost it flies l-l to (4, 5), 4 standing
    in the place 3 had in its pair; by default it would have taken one of 3's neighbours (1 or 2)."""
    sc = _silent_3(reattach_list=[4, 5])
    places = sc.formation.slots("rectangle")
    views = {j: (_neighbour(*places[j]), "fresh") for j in (1, 2, 3, 4, 5)}
    m = Measurement(places[6][0], places[6][1], 0.0, 1.0, 0.0, 0.0)
    listed = BoatController(sc.boat(6), sc.formation, 0.0, 1.0, reattach=True)
    default = BoatController(_silent_3().boat(6), sc.formation, 0.0, 1.0, reattach=True)
    for c in (listed, default):     # flying their own law first: what follows is a loss
        assert c.step(4.95, m, views).mode == "none"
    views[3] = (None, "lost")
    listed.step(5.0, m, views)
    assert listed.attachment.neighbours == (4, 5)
    default.step(5.0, m, views)
    assert default.attachment.neighbours[0] in (1, 2) and default.attachment.neighbours[1] == 5


@pytest.mark.parametrize("bad,why", [([9], "unknown boat 9"), ([6], "a cycle"), ([5, 6], "a cycle")])
def test_a_bad_reattach_list_is_a_named_error(bad, why):
    data = yaml.safe_load(SEED6.read_text())
    boats = copy.deepcopy(data["boats"])
    boats[4]["reattach"] = bad     # boat 5
    data["boats"] = boats
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(data, "fleet.yaml")
    assert "boats[4].reattach" in str(err.value) and why in str(err.value)


def test_a_boat_that_starts_before_its_neighbours_are_heard_flies_the_plain_failsafe(seed6):
    """Daemons start one by one: boat 3 (l-l to 1 and 2) ticking before boat 2 is heard is not re-attached (a
    stand-in's slot would place it against boats not yet where the shape puts them): it flies the plain
    fallback, takes its own law at once when 2 appears, and only a loss after that re-attaches with a blend."""
    f = seed6.formation
    places = f.slots("rectangle")
    ctrl = BoatController(seed6.boat(3), f, 0.0, 1.0, reattach=True)
    m = Measurement(places[3][0], places[3][1], 0.0, 1.0, 0.0, 0.0)
    out = ctrl.step(1.0, m, {1: (_neighbour(*places[1]), "fresh"), 2: (None, "lost")})
    assert out.mode == "fallback_lpsi" and ctrl.attachment is None
    both = {1: (_neighbour(*places[1]), "fresh"), 2: (_neighbour(*places[2]), "fresh")}
    out = ctrl.step(1.05, m, both)
    assert out.mode == "none" and ctrl.attachment is None
    # boat 2 lost now (a loss, not a start): the stand-in is blended to
    out = ctrl.step(1.10, m, {1: both[1], 2: (None, "lost")})
    assert out.mode == REATTACHED and ctrl.attachment.over >= 5.0
