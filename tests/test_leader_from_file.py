"""A silent virtual leader flown from the fleet file (``BoatController(leaders_from_file=True)``, the daemons'
default ``daemon: {leader_from_file: true}``).

The virtual leader is the fleet file's path at fleet time (``core.controller.virtual_vehicle``: what ``usvctl
leader`` publishes), so a follower that has heard it once flies the very same state without it:

- the controller: a leader not fresh is replaced by ``virtual_vehicle(path, now - start)`` in the law, bit for
  bit (the l-psi and l-l results are those of the law on that state), mode ``leader_from_file`` with its reason;
  back to ``none`` on the first fresh state; a leader never heard is not replaced (the failsafes as before);
  without the option, the failsafes as before (hold_heading);
- in ``usvctl sim`` (seed-6, boat 1 silent from t0 = 40 s for 20 s; stale_after_s = 0.5): boats 2 and 3 are in
  ``leader_from_file`` from the tick t0 + 0.5 (its last state, at t0 - 0.05, is older than 0.5 s there) to the
  first tick it publishes again, the others never leave ``none``; every follower stays within the file's
  tolerance all along, while without the option boat 2 holds its heading, 3 re-attaches to 2, and the formation does not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import load_scenario, scenario_from_dict
from usvctl.core import laws
from usvctl.core.controller import (HOLD_HEADING, LEADER_FROM_FILE, NONE, REATTACHED, BoatController, Measurement,
                                    virtual_vehicle)
from usvctl.core.frames import body_velocity
from usvctl.core.laws import Own
from usvctl.offline.sim import simulate

SEED6 = Path(__file__).resolve().parents[1] / "config" / "fleets" / "seed-6.yaml"
START = 1000.0          # fleet time of the schedule's t = 0
T0, SILENT_S = 40.0, 20.0


@pytest.fixture(scope="module")
def seed6():
    return load_scenario(SEED6)


def _leader(sc, t):
    """The virtual leader's neighbour data at schedule time t, as ``usvctl leader`` publishes it."""
    return virtual_vehicle(sc.boat(1).trajectory, t)[1]


def _own(m: Measurement) -> Own:
    return Own(m.x, m.y, m.theta, *body_velocity(m.theta, m.vx, m.vy), m.r)


def _near_slot(sc, boat: int, t: float) -> Measurement:
    """A measurement a little off the boat's slot behind the leader at schedule time t (heading 0.1 rad)."""
    q = _leader(sc, t)
    return Measurement(q.x - 3.0 * boat, q.y - 1.5, 0.1, 1.0, 0.05, 0.02)


def test_an_lpsi_boat_flies_the_files_leader_bit_for_bit_and_back(seed6):
    c = BoatController(seed6.boat(2), seed6.formation, START, 1.0, reattach=True, leaders_from_file=True)
    t = 10.0
    m = _near_slot(seed6, 2, t)
    out = c.step(START + t, m, {1: (_leader(seed6, t), "fresh")})
    assert out.mode == NONE
    for t, status in ((10.05, "stale"), (10.1, "lost"), (13.0, "lost")):   # heard once, then not fresh
        out = c.step(START + t, m, {1: (None if status == "lost" else _leader(seed6, 10.0), status)})
        assert out.mode == LEADER_FROM_FILE and out.reason == "virtual leader 1 not heard: flying it from the fleet file"
        b, ts = seed6.boat(2), (START + t) - START    # the schedule time the controller works out
        want = seed6.formation.desired(2, ts)
        expect = laws.lpsi(_own(m), _leader(seed6, ts), want[0], want[1], b.vessel, b.d, b.lam)
        assert (out.F_law, out.T_law) == expect[:2], t
    out = c.step(START + 13.05, m, {1: (_leader(seed6, 13.05), "fresh")})   # heard again: the law on it, none
    assert out.mode == NONE and out.reason == ""


def test_an_ll_boat_flies_the_files_leader_with_its_other_neighbour(seed6):
    c = BoatController(seed6.boat(3), seed6.formation, START, 1.0, reattach=True, leaders_from_file=True)
    t = 20.0
    m = _near_slot(seed6, 3, t)
    q2 = _leader(seed6, t)._replace(x=_leader(seed6, t).x - 4.0, y=_leader(seed6, t).y + 2.0)   # boat 2 somewhere
    c.step(START + t, m, {1: (_leader(seed6, t), "fresh"), 2: (q2, "fresh")})
    t = 21.0
    out = c.step(START + t, m, {1: (None, "lost"), 2: (q2, "fresh")})
    b, ts = seed6.boat(3), (START + t) - START
    want = seed6.formation.desired(3, ts)
    expect = laws.ll(_own(m), _leader(seed6, ts), q2, want[0], want[1], b.vessel, b.d, b.lam)
    assert out.mode == LEADER_FROM_FILE and (out.F_law, out.T_law) == expect[:2]


@pytest.mark.parametrize("heard_first, option", [(False, True), (True, False)])
def test_a_leader_never_heard_or_the_option_off_leaves_the_failsafes_as_they_were(seed6, heard_first, option):
    c = BoatController(seed6.boat(2), seed6.formation, START, 1.0, reattach=True, leaders_from_file=option)
    m = _near_slot(seed6, 2, 5.0)
    if heard_first:
        c.step(START + 5.0, m, {1: (_leader(seed6, 5.0), "fresh")})
    out = c.step(START + 8.0, m, {1: (None, "lost")})
    assert out.mode == HOLD_HEADING, out.mode


def _run(leader_from_file: bool):
    data = yaml.safe_load(SEED6.read_text())
    data["duration"] = T0 + SILENT_S + 20.0
    data["daemon"]["leader_from_file"] = leader_from_file
    data["faults"] = [{"boat": 1, "at": T0, "kind": "silent", "duration": SILENT_S}]
    return simulate(scenario_from_dict(data, "seed-6, the virtual leader silent"))


@pytest.fixture(scope="module")
def runs():
    return {flag: _run(flag) for flag in (True, False)}


def test_the_fleet_holds_its_formation_through_a_silent_leader(runs, seed6):
    res = runs[True]
    t = res.t
    stale_from = T0 + 0.5                      # the tick its last state (t0 - 0.05) is older than 0.5 s
    window = (t >= stale_from - 1e-9) & (t < T0 + SILENT_S - 1e-9)
    for boat in (2, 3):
        m = np.array(res.boats[boat].modes)
        assert set(m[window]) == {LEADER_FROM_FILE}, boat
        assert set(m[~window]) == {NONE}, (boat, set(m[~window]))
    for boat in (4, 5, 6):
        assert set(res.boats[boat].modes) == {NONE}, boat
    tol = {"lpsi": (seed6.tolerance_l, seed6.tolerance_angle), "ll": (seed6.tolerance_l, seed6.tolerance_l)}
    after = t >= T0 - 5.0                      # converged on the triangle before the fault, and through it
    for boat in (2, 3, 4, 5, 6):
        e = np.abs(np.array(res.boats[boat].errors, dtype=float))[after]
        lim = tol[seed6.boat(boat).law]
        assert e[:, 0].max() <= lim[0] and e[:, 1].max() <= lim[1], (boat, e.max(axis=0), lim)


def test_without_it_the_leaders_followers_hold_their_heading_and_leave_the_formation(runs, seed6):
    res = runs[False]
    t = res.t
    during = (t >= T0) & (t < T0 + SILENT_S)
    assert HOLD_HEADING in set(np.array(res.boats[2].modes)[during])      # l-psi to 1: nobody left
    assert REATTACHED in set(np.array(res.boats[3].modes)[during])        # l-l to 1, 2: l-psi to 2
    # the contrast that makes the test above mean something: boat 5 (l-l to 3 and 4) leaves its tolerance
    e = np.abs(np.array(res.boats[5].errors, dtype=float))[(t >= T0) & (t < T0 + SILENT_S + 10.0)]
    assert np.nanmax(e[:, 0]) > seed6.tolerance_l
