"""Slot assignment at a shape change (issue 12 item 4): ``assign: auto`` and ``formation set --assign auto``.

The assignment (``usvctl.core.assignment``) is checked against brute force over every permutation; the
formation's tree after it (``Formation.eras``), the simulator (``usvctl sim`` / ``check``) and the live
command (``BoatController.command``) on a line abreast whose two wing boats swap sides (keeping the roles
makes them meet right behind the leader), and on a column whose boats swap roles (the neighbour order turns
round). No processes, no wall clock.
"""

from __future__ import annotations

import copy
import itertools
import math
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl import config
from usvctl.config.formation_command import parse_formation_command
from usvctl.config.schema import SchemaViolation
from usvctl.core.assignment import AssignmentError, closest_pass, crossing_pairs, optimal_assignment
from usvctl.core.controller import BoatController
from usvctl.core.formation import (AUTO_OVER_FACTOR, AUTO_OVER_MIN, LAWS_ROOT, SIN_MIN_GEOMETRY, effective_speed,
                                   ll_sin, side_of, topological_order)
from usvctl.core.plan import SIN_CHANGE, SAMPLES, SIN_SHAPE, plan_tree
from usvctl.offline.check import check
from usvctl.offline.planner import plan_doc, templates_fleet
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SEED_43A = ROOT / "config" / "scenarios" / "seed-4.3a-rect-to-triangle.yaml"
LINE_EAST = {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}
S = 5.0            # spacing of the test shapes [m]
QUANTUM_SUM = 1e-5  # the assignment's integer costs are micrometres: n boats lose at most n micrometres


def brute_force(old: dict, new: dict) -> tuple[float, list[dict]]:
    """(least total travel, every permutation boat -> role within 1e-9 m of it) over all n! permutations."""
    boats, roles = sorted(old), sorted(new)
    best, arg = math.inf, []
    for perm in itertools.permutations(roles):
        total = sum(math.dist(old[i], new[j]) for i, j in zip(boats, perm))
        if total < best - 1e-9:
            best, arg = total, [dict(zip(boats, perm))]
        elif total <= best + 1e-9:
            arg.append(dict(zip(boats, perm)))
    return best, arg


def wing_swap(assign: str = "auto", safety: bool = False, separation: float | None = None) -> dict:
    """A virtual leader with two wing boats abreast (l-psi to it, 5 m to either side) that change to a vee
    5 m behind with the wings swapped: boat 2 (left) is given the right-hand place and boat 3 the left-hand
    one (roles 2 and 3 swap sides). Keeping the roles, both swing behind the leader on their arcs and meet there
    at the same instant; assigned, each boat stays on its side and moves 5 m back."""
    doc = {
        "name": "wing-swap", "duration": 70,
        "defaults": {"d": 1.0, "lambda": [0.6, 0.6]},
        "boats": [
            {"id": 1, "law": "virtual", "trajectory": LINE_EAST},
            {"id": 2, "law": "lpsi", "neighbours": [1]},
            {"id": 3, "law": "lpsi", "neighbours": [1]},
        ],
        "shapes": {
            "abreast": {2: {"slot": [0, S]}, 3: {"slot": [0, -S]}},
            "swapped": {2: {"slot": [-S, -S]}, 3: {"slot": [-S, S]}},
        },
        "schedule": [{"at": 0, "shape": "abreast"}, {"at": 10, "shape": "swapped", "over": 30, "assign": assign}],
        "safety": {"enabled": safety},
    }
    if separation is not None:
        doc["safety"]["min_separation"] = separation
    return doc


def column_swap() -> dict:
    """A column 1 <- 2 <- 3 (l-psi each to the one ahead) whose new shape puts the places of roles 2 and 3 where
    boats 3 and 2 are: with assign auto nobody moves, boat 3 takes role 2 (l-psi to the leader) and boat 2 role
    3 (l-psi to boat 3, ahead of it, as seed Table 1's boat 4 is of boat 2): the neighbour order turns round."""
    return {
        "name": "column-swap", "duration": 40,
        "defaults": {"d": 1.0, "lambda": [0.6, 0.6]},
        "boats": [
            {"id": 1, "law": "virtual", "trajectory": LINE_EAST},
            {"id": 2, "law": "lpsi", "neighbours": [1]},
            {"id": 3, "law": "lpsi", "neighbours": [2]},
        ],
        "shapes": {
            "column": {2: {"slot": [-S, 0]}, 3: {"slot": [-2 * S, 0]}},
            "turned": {2: {"slot": [-2 * S, 0]}, 3: {"slot": [-S, 0]}},
        },
        "schedule": [{"at": 0, "shape": "column"}, {"at": 10, "shape": "turned", "over": 20, "assign": "auto"}],
        "safety": {"enabled": False},
    }


def seed_auto() -> dict:
    """The seed's Sec. 4.3 rectangle -> triangle (Table 1's tree, depth 4) with ``assign: auto`` at t = 30 s:
    boats 3 and 6 swap places, the others keep theirs (``test_every_copy_of_the_file_finds_the_same_assignment``)."""
    doc = yaml.safe_load(SEED_43A.read_text())
    doc["schedule"][1]["assign"] = "auto"
    return doc


def depths(members) -> dict[int, int]:
    out = {}
    for i in topological_order(members):
        out[i] = 1 + max((out[j] for j in members[i].neighbours), default=-1)
    return out


def min_gap(result, a: int, b: int) -> float:
    x = result.states
    return float(np.min(np.hypot(*(x[:, result.column(a), :2] - x[:, result.column(b), :2]).T)))


def keep_profile_closest(f, a: str, b: str, samples: int = 2000) -> float:
    """The closest pass of the followers' desired centres along a kept-roles change (``Formation``'s own
    slot profile: arcs about the leader), sampled finely."""
    best = math.inf
    for k in range(samples + 1):
        places = f._moving_places(a, b, k / samples, 0.0, 0.0)
        for i, j in itertools.combinations(sorted(places), 2):
            best = min(best, math.dist(places[i][1][0], places[j][1][0]))
    return best


# ---- the assignment itself -----------------------------------------------------------------------------

def test_assignment_is_the_brute_force_optimum_and_never_crosses():
    rng = random.Random(12)
    for n in range(1, 7):
        for _ in range(30):
            old = {10 + k: (rng.uniform(-20, 20), rng.uniform(-20, 20)) for k in range(n)}
            new = {10 + k: (rng.uniform(-20, 20), rng.uniform(-20, 20)) for k in range(n)}
            a = optimal_assignment(old, new)
            best, optima = brute_force(old, new)
            assert a.cost == "travel"
            assert a.total == pytest.approx(sum(math.dist(old[i], new[r]) for i, r in a.takes.items()), abs=1e-9)
            assert a.total <= best + n * 1e-6, (n, a.total, best)
            if len(optima) == 1 and a.total < best + 1e-7:
                assert a.takes == optima[0]
            start = np.array([old[i] for i in sorted(old)])
            end = np.array([new[a.takes[i]] for i in sorted(old)])
            assert crossing_pairs(start, end) == []


def feasible_brute_force(old: dict, new: dict, roots: dict, sep: float) -> float:
    """The least total travel over the permutations whose simultaneous straight moves neither cross nor bring
    two centres (leaders included) closer than ``sep``; inf if none."""
    boats = sorted(old)
    a, r = np.array([old[i] for i in boats]), np.array([roots[i] for i in sorted(roots)]).reshape(-1, 2)
    best = math.inf
    for perm in itertools.permutations(sorted(new)):
        goal = np.array([new[j] for j in perm])
        total = float(np.hypot(*(goal - a).T).sum())
        if total >= best or crossing_pairs(a, goal):
            continue
        if closest_pass(np.vstack([a, r]), np.vstack([goal, r]))[0] >= sep:
            best = total
    return best


def test_search_finds_the_least_travel_that_keeps_the_separation():
    """When the least-travel assignment passes too close, the search returns the least total travel among the
    assignments with no crossing and no close pass: brute force over all permutations agrees (n = 5)."""
    rng = random.Random(7)
    searched = 0
    for _ in range(60):
        old = {k: (rng.uniform(-12, 12), rng.uniform(-12, 12)) for k in range(2, 7)}
        new = {k: (rng.uniform(-12, 12), rng.uniform(-12, 12)) for k in range(2, 7)}
        roots = {1: (0.0, 0.0)}
        sep = 1.5
        best = feasible_brute_force(old, new, roots, sep)
        try:
            a = optimal_assignment(old, new, roots, sep)
        except AssignmentError:
            a = None
        if a is None or a.cost != "travel":   # the search gave up or found none: brute force finds none either
            assert best == math.inf or a is not None, (old, new)
            continue
        assert a.total == pytest.approx(best, abs=QUANTUM_SUM), (old, new)
        assert a.closest >= sep and a.crossings == 0
        searched += a.searched > 0
    assert searched >= 5   # the cases where the optimum itself was refused are the point of this test


def test_squared_cost_keeps_followers_apart_by_the_capt_bound():
    """The squared cost's optimum (CAPT): no two followers moving at once on straight lines come closer than
    1/sqrt(2) of the smaller of their gaps at the two ends, whatever the places (Turpin et al. 2014)."""
    rng = random.Random(5)
    for _ in range(200):
        n = rng.randint(2, 9)
        old = {k: (rng.uniform(-15, 15), rng.uniform(-15, 15)) for k in range(n)}
        new = {k: (rng.uniform(-15, 15), rng.uniform(-15, 15)) for k in range(n)}
        a = np.array([old[k] for k in range(n)])
        b = np.array([new[k] for k in range(n)])
        cost = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]) ** 2
        from scipy.optimize import linear_sum_assignment
        rows, cols = linear_sum_assignment(cost)
        goal = b[cols[np.argsort(rows)]]
        for i, k in itertools.combinations(range(n), 2):
            gap = closest_pass(a[[i, k]], goal[[i, k]])[0]
            bound = min(math.dist(a[i], a[k]), math.dist(goal[i], goal[k])) / math.sqrt(2)
            assert gap >= bound - 1e-9, (gap, bound)


def test_vee_folding_into_a_diamond_takes_the_squared_cost():
    """19 followers from a vee into a diamond at 5 m: boats of one arm pass each other too close on their
    least-travel moves, and no assignment within the search avoids it without a crossing; the squared cost's
    (CAPT) keeps every pair at least 5 / sqrt 2 m apart, above the 2 m separation, its crossings reported."""
    from usvctl.core.templates import template_slots
    vee = template_slots({"kind": "vee", "spacing": S}, 19)
    diamond = template_slots({"kind": "diamond", "spacing": S}, 19)
    old = {k + 2: p for k, p in enumerate(vee)}
    new = {k + 2: p for k, p in enumerate(diamond)}
    a = optimal_assignment(old, new, {1: (0.0, 0.0)}, 2.0)
    assert a.cost == "squared" and a.crossings > 0
    assert a.closest >= S / math.sqrt(2) - 1e-9


def test_crossing_and_closest_pass_of_hand_made_moves():
    # two boats swapping through the middle: the paths cross, and they meet at s = 1/2
    a, b = np.array([[0.0, 5.0], [0.0, -5.0]]), np.array([[-5.0, -5.0], [-5.0, 5.0]])
    assert crossing_pairs(a, b) == [(0, 1)]
    gap, i, k, s = closest_pass(a, b)
    assert (gap, i, k) == (pytest.approx(0.0, abs=1e-12), 0, 1) and s == pytest.approx(0.5)
    # side by side in step: never crossing, 3 m apart all along
    a, b = np.array([[0.0, 0.0], [0.0, 3.0]]), np.array([[10.0, 0.0], [10.0, 3.0]])
    assert crossing_pairs(a, b) == [] and closest_pass(a, b)[0] == pytest.approx(3.0)
    # passing each other on parallel lanes 1 m apart, head-on: closest 1 m at s = 1/2, no crossing
    a, b = np.array([[0.0, 0.0], [10.0, 1.0]]), np.array([[10.0, 0.0], [0.0, 1.0]])
    gap, _, _, s = closest_pass(a, b)
    assert crossing_pairs(a, b) == [] and gap == pytest.approx(1.0) and s == pytest.approx(0.5)


def test_assignment_is_deterministic_and_keeps_roles_among_equals():
    # two optimal permutations (both cost 2 sqrt 2): the one keeping the roles wins, whatever the dict order
    old = {2: (1.0, 0.0), 3: (-1.0, 0.0)}
    new = {2: (0.0, 1.0), 3: (0.0, -1.0)}
    assert optimal_assignment(old, new).takes == {2: 2, 3: 3}
    assert optimal_assignment(dict(reversed(old.items())), dict(reversed(new.items()))).takes == {2: 2, 3: 3}
    # on one line: boat 3 already in its place, boat 2 moving 2 m past it; handing boat 3's place to boat 2 and
    # boat 3 on is as short (1 + 1 m): the roles are kept (the solver alone would swap them)
    assert optimal_assignment({2: (-1.0, -1.0), 3: (-1.0, 0.0)}, {2: (-1.0, 1.0), 3: (-1.0, 0.0)}).takes == {2: 2, 3: 3}
    rng = random.Random(3)
    old = {k: (rng.uniform(-30, 30), rng.uniform(-30, 30)) for k in range(2, 32)}
    new = {k: (rng.uniform(-30, 30), rng.uniform(-30, 30)) for k in range(2, 32)}
    first = optimal_assignment(old, new)
    keys = list(old)
    rng.shuffle(keys)
    again = optimal_assignment({k: old[k] for k in keys}, {k: new[k] for k in reversed(keys)})
    assert again == first


def test_every_copy_of_the_file_finds_the_same_assignment():
    """The seed's assigned change from the file as written, with the followers listed in reverse and with the
    shapes' entries in reverse: the same permutation and the same tree (every daemon reads its own copy)."""
    doc = yaml.safe_load(SEED_43A.read_text())
    doc["schedule"][1]["assign"] = "auto"
    first = config.scenario_from_dict(doc).formation.eras()[0]
    shuffled = copy.deepcopy(doc)
    shuffled["boats"] = shuffled["boats"][:1] + shuffled["boats"][:0:-1]
    shuffled["shapes"] = {name: dict(reversed(list(v.items()))) for name, v in reversed(list(doc["shapes"].items()))}
    again = config.scenario_from_dict(shuffled).formation.eras()[0]
    assert again.takes == first.takes
    assert {i: (m.law, m.neighbours, m.side) for i, m in again.tree.members.items()} == \
        {i: (m.law, m.neighbours, m.side) for i, m in first.tree.members.items()}


def test_assignment_refuses_what_it_cannot_do():
    with pytest.raises(AssignmentError, match="differ"):
        optimal_assignment({2: (0, 0)}, {3: (1, 1)})
    with pytest.raises(AssignmentError, match="finite"):
        optimal_assignment({2: (math.nan, 0)}, {2: (1, 1)})
    # 5 m apart at the start: no assignment keeps 6 m, and the message names the pair
    with pytest.raises(AssignmentError, match=r"separation 6 m.*boats 2 and 3"):
        optimal_assignment({2: (0, 5), 3: (0, 0)}, {2: (-5, 5), 3: (-5, 0)}, {1: (20, 0)}, separation=6.0)


# ---- the wing swap: keep crosses, auto does not ----------------------------------------------------------

def test_wing_swap_auto_takes_the_uncrossed_places():
    sc = config.scenario_from_dict(wing_swap("auto"))
    f = sc.formation
    (era,) = f.eras()
    old = {i: era.old[i] for i in (2, 3)}
    new_roles = {r: f.slots("swapped")[r] for r in (2, 3)}
    best, optima = brute_force(old, new_roles)
    assert era.takes == {2: 3, 3: 2} and [era.takes] == optima
    assert era.assignment.total == pytest.approx(best, abs=QUANTUM_SUM) and best == pytest.approx(2 * S)
    # keeping the roles, the straight paths cross and the slot profile brings the two centres together
    keep_old, keep_new = np.array([old[2], old[3]]), np.array([new_roles[2], new_roles[3]])
    assert crossing_pairs(keep_old, keep_new) == [(0, 1)]
    assert keep_profile_closest(f, "abreast", "swapped") < sc.safety.min_separation
    # the assigned paths: no crossing, never closer than the separation (leader included)
    assert crossing_pairs(np.array([era.old[2], era.old[3]]), np.array([era.new[2], era.new[3]])) == []
    assert era.assignment.closest >= sc.safety.min_separation
    # the roles: boat 2 flies role 3 (l-psi to the leader) from t = 10 on, to the left-hand place
    assert f.member(2, 9.9).neighbours == (1,) and f.member(2, 10.0).neighbours == (1,)
    assert era.new[2] == pytest.approx(f.slots("swapped")[3]) and era.new[3] == pytest.approx(f.slots("swapped")[2])


def test_wing_swap_in_sim_keep_meets_auto_keeps_clear():
    """``usvctl sim`` with the safety layer off (so that only the assignment keeps the hulls apart): keeping the
    roles the two hulls come within the separation; assign auto keeps them and the leader apart by more than it
    all along, and every boat converges to the new shape (``usvctl check``: sound)."""
    keep = config.scenario_from_dict(wing_swap("keep"))
    auto = config.scenario_from_dict(wing_swap("auto"))
    sep = auto.safety.min_separation
    r_keep, r_auto = simulate(keep), simulate(auto)
    assert min_gap(r_keep, 2, 3) < sep
    for a, b in ((2, 3), (1, 2), (1, 3)):
        assert min_gap(r_auto, a, b) >= sep, (a, b, min_gap(r_auto, a, b))
    ok, lines = check(auto)
    assert ok, lines
    ok_keep, lines_keep = check(keep)
    assert not ok_keep and any("close_quarters" in line for line in lines_keep), lines_keep
    # converged where the new shape puts each boat: boat 2 (on the left) in role 3's left-hand place, boat 3 in
    # role 2's right-hand one (the leader heads east on a straight line: the leader's frame is the world's), to
    # the outputs' tolerances: l within tolerance_l, psi within tolerance_angle at l = |(-S + d, S)| < 7 m
    lead = r_auto.states[-1, r_auto.column(1)]
    tol = auto.tolerance_l + 7.0 * auto.tolerance_angle
    for boat, slot in ((2, (-S, S)), (3, (-S, -S))):
        x = r_auto.states[-1, r_auto.column(boat)]
        assert math.dist((x[0] - lead[0], x[1] - lead[1]), slot) < tol, (boat, x[:2] - lead[:2])


def test_wing_swap_live_command_equals_the_file():
    """``formation set swapped --assign auto``: every boat's controller applies the same command to its own copy
    of the formation and finds the same assignment as the file's schedule entry; the status document shows it."""
    doc = wing_swap("keep")
    doc["schedule"] = doc["schedule"][:1]
    filed = config.scenario_from_dict(wing_swap("auto")).formation.eras()[0]
    cmd = parse_formation_command({"shape": "swapped", "at": 10.0, "over": 30, "assign": "auto", "epoch": 1})
    takes = []
    for boat in (2, 3):
        sc = config.scenario_from_dict(doc)
        ctrl = BoatController(sc.boat(boat), sc.formation, 0.0)
        change = ctrl.command(cmd)
        assert change.assign == "auto"
        era = sc.formation.eras()[0]
        takes.append(era.takes)
        entry = ctrl.formation_doc()["schedule"][1]
        assert entry["assign"] == "auto" and entry["takes"] == {"2": 3, "3": 2}
    assert takes[0] == takes[1] == filed.takes


def test_live_command_refused_leaves_the_schedule():
    doc = wing_swap("keep", separation=6.0)
    doc["schedule"] = doc["schedule"][:1]
    doc["shapes"]["near"] = {2: {"slot": [-S, 2.5]}, 3: {"slot": [-S, -2.5]}}
    sc = config.scenario_from_dict(doc)
    ctrl = BoatController(sc.boat(2), sc.formation, 0.0)
    before = list(sc.formation.schedule)
    with pytest.raises(ValueError, match=r"schedule\[1\]\.assign.*separation 6 m"):
        ctrl.command({"shape": "near", "at": 5.0, "over": 20.0, "assign": "auto", "epoch": 1})
    assert sc.formation.schedule == before and sc.formation.eras() == []
    with pytest.raises(SchemaViolation) as info:
        parse_formation_command({"shape": "near", "at": 5.0, "assign": "sometimes", "epoch": 1})
    assert info.value.field == "assign"


# ---- the tree after the change ---------------------------------------------------------------------------

def test_column_swap_plans_the_tree_again_for_the_places_taken():
    """Nobody moves; boat 3 takes role 2's place (5 m behind the leader) and boat 2 role 3's (10 m behind). The tree
    is planned again for those places, not relabelled: relabelled, boat 2 would fly role 3's l-psi to the holder
    of role 2 (boat 3), but the planner hangs l-psi only on a leader (a follower's heading wobbles at the lever
    arm l) and a column has no well-conditioned l-l pair, so both fly l-psi to the leader from t = 10 on. The
    failsafe watches the new neighbour, and the simulator flies it with no failsafe and converges."""
    sc = config.scenario_from_dict(column_swap())
    f = sc.formation
    (era,) = f.eras()
    assert era.takes == {2: 3, 3: 2} and era.assignment.total == pytest.approx(0.0, abs=QUANTUM_SUM)
    assert f.member(3, 9.99).neighbours == (2,) and f.member(2, 9.99).neighbours == (1,)
    for boat in (2, 3):
        m = f.member(boat, 10.0)
        assert (m.law, m.neighbours) == ("lpsi", (1,)), (boat, m)
        assert era.plan.choices[boat].depth == 1 and "l-psi to leader 1" in era.plan.choices[boat].reason
    ctrl = BoatController(sc.boat(3), f, 0.0)
    assert ctrl.failsafe.neighbours == (2,)
    ctrl._take_role(10.0)
    assert ctrl.failsafe.neighbours == (1,) and ctrl.boat.neighbours == (1,) and ctrl.boat.id == 3
    result = simulate(sc)
    assert set(result.boats[2].modes) == {"none"} and set(result.boats[3].modes) == {"none"}
    ok, lines = check(sc)
    assert ok, lines


def test_safety_layer_gives_way_in_the_order_of_the_planned_tree():
    """Each pair of hulls has one boat that gives way, the later in the order of the roles flown (followers give
    way to whom they follow): in the seed's file boat 6 follows boat 3 and gives way to it; after the assigned
    change the planned tree puts boat 6 (in boat 3's old place, l-psi to the leader) before boat 3, and boat 3
    gives way to it. Every boat works the same order out."""
    from usvctl.config.deploy import safety_filter
    doc = seed_auto()
    doc["safety"] = {"enabled": True}
    sc = config.scenario_from_dict(doc)
    f = sc.formation
    ids = (2, 3, 4, 5, 6)
    ctrls = {i: BoatController(sc.boat(i), f, 0.0, safety=safety_filter(sc, i)) for i in ids}
    for c in ctrls.values():
        c._take_role(5.0)
    assert 6 in ctrls[3].safety.stands_on and 3 not in ctrls[6].safety.stands_on
    for c in ctrls.values():
        c._take_role(30.0)
    order = f.tree(30.0).order
    assert order.index(6) < order.index(3)
    for i in ids:
        assert ctrls[i].safety.stands_on == frozenset(order[order.index(i) + 1:]), (i, order)
    assert 3 in ctrls[6].safety.stands_on and 6 not in ctrls[3].safety.stands_on


def test_seed_assigned_tree_is_the_planners_for_the_places_taken():
    """The seed's Sec. 4.3 change with assign auto. The tree after it is ``core.plan``'s for the places the boats
    took (planned here again from those places alone): depth 2 where the file's is 4, l-psi only to the leader,
    every l-l boat at |sin(alpha2 - alpha1)| >= SIN_SHAPE and on its side in every shape, and along the
    straight moves of the change >= SIN_CHANGE at the planner's samples and, between them, never as near
    collinear as the refusal (SIN_MIN_GEOMETRY). check finds the change sound; over: auto is the assignment's
    longest path's; at the end each boat is asked for its new neighbours' distances (and bearing) of the
    triangle place it took."""
    sc = config.scenario_from_dict(seed_auto())
    f = sc.formation
    (era,) = f.eras()
    members = era.tree.members
    roots = [i for i in f.order if f.members[i].law in LAWS_ROOT]
    followers = [i for i in f.order if i not in roots]
    places = {name: {b: f.slots(name)[era.takes[b]] for b in followers} for name in f.shapes}
    again = plan_tree({r: f.slots("triangle")[r] for r in roots}, followers, places,
                      {b: f.members[b].d for b in followers}, moves=[(era.old, "triangle")])
    assert {b: (c.law, c.neighbours, c.side) for b, c in again.choices.items()} == \
        {b: (m.law, m.neighbours, m.side) for b, m in members.items() if b in followers}
    assert max(depths(f.members).values()) == 4 and max(depths(members).values()) == 2
    for i in followers:
        m = members[i]
        if m.law == "lpsi":
            assert m.neighbours[0] in roots, (i, m)
            continue
        want = 1 if m.side == "left" else -1
        for name in f.shapes:
            p = (places[name][i][0] + m.d, places[name][i][1])
            com = {j: places[name][j] if j in places[name] else f.slots(name)[j] for j in m.neighbours}
            assert ll_sin(p, com[m.neighbours[0]], com[m.neighbours[1]]) * want >= SIN_SHAPE, (i, name)
            assert side_of(p, com[m.neighbours[0]], com[m.neighbours[1]]) == m.side

        def at(j, s, d=0.0):
            return (era.old[j][0] + s * (era.new[j][0] - era.old[j][0]) + d,
                    era.old[j][1] + s * (era.new[j][1] - era.old[j][1]))

        for s in np.linspace(0.0, 1.0, SAMPLES + 1)[:-1]:     # the planner's samples of a move
            assert ll_sin(at(i, s, m.d), at(m.neighbours[0], s), at(m.neighbours[1], s)) * want >= SIN_CHANGE
        for s in np.linspace(0.0, 1.0, 1001):
            assert ll_sin(at(i, s, m.d), at(m.neighbours[0], s), at(m.neighbours[1], s)) * want > SIN_MIN_GEOMETRY
    ok, lines = check(sc)
    assert ok, lines
    # over: auto from the assignment's longest straight path (not the kept arcs'), at the leader's speed then
    c = f.schedule[1]
    speed = effective_speed(f.trajectories[1].at(c.at), f.drift)
    assert c.over == pytest.approx(max(AUTO_OVER_MIN, AUTO_OVER_FACTOR * era.assignment.longest / speed), rel=1e-12)
    assert c.over != pytest.approx(max(AUTO_OVER_MIN, AUTO_OVER_FACTOR * f.transition_path_length(
        "rectangle", "triangle") / speed), rel=1e-3)
    # after the change: the geometry of the triangle places taken, relative to the new neighbours' places
    tri = f.slots("triangle")
    for i in followers:
        m = members[i]
        got = f.desired(i, c.at + c.over + 1.0)
        place = tri[era.takes[i]]
        p = (place[0] + m.d, place[1])
        nb = [tri[era.takes.get(j, j)] for j in m.neighbours]
        if m.law == "lpsi":
            want = (math.dist(p, nb[0]), math.atan2(p[1] - nb[0][1], p[0] - nb[0][0]))
        else:
            want = (math.dist(p, nb[0]), math.dist(p, nb[1]))
        assert (got[0].value, got[1].value) == pytest.approx(want, abs=1e-9), (i, got, want)


def test_grid_to_circle_is_flown_only_with_the_places_assigned():
    """Ten boats at 5 m, the tree ``formation plan`` gives grid and circle: keeping the roles, the change makes
    places cross and check finds boats turning over or going astern; with assign auto (the places assigned,
    the tree planned again for them) check finds the same change sound, and no two desired centres come closer
    than the separation."""
    doc = plan_doc(templates_fleet(10, [("grid", {"kind": "grid", "spacing": S}),
                                        ("circle", {"kind": "circle", "spacing": S})]), "t.yaml", run_check=False).doc
    verdicts = {}
    for assign in ("keep", "auto"):
        d = copy.deepcopy(doc)
        d["schedule"][1]["assign"] = assign
        sc = config.scenario_from_dict(d, "t.yaml")
        verdicts[assign] = check(sc)
    ok, lines = verdicts["keep"]
    assert not ok and any("turned_over" in line or "astern" in line for line in lines), lines
    ok, lines = verdicts["auto"]
    assert ok, lines
    (era,) = sc.formation.eras()
    assert era.assignment.closest >= sc.safety.min_separation and era.assignment.crossings == 0


# ---- the fleet file's errors ---------------------------------------------------------------------------

def expect(doc, field, *fragments):
    with pytest.raises(config.ConfigError) as info:
        config.scenario_from_dict(doc, "assign.yaml")
    err = info.value
    assert err.field == field, (err.field, err.message)
    for fragment in fragments:
        assert fragment in err.message, (fragment, err.message)


def test_fleet_file_errors_name_the_field():
    doc = wing_swap()
    doc["schedule"][1]["assign"] = "sometimes"
    expect(doc, "schedule[1].assign")
    doc = wing_swap()
    doc["schedule"][0]["assign"] = "auto"
    expect(doc, "schedule[0].assign", "starting shape")
    doc = wing_swap()
    doc["schedule"][1]["profile"] = "values"
    expect(doc, "schedule[1].profile", "assign: auto")
    doc = wing_swap(separation=6.0)
    doc["shapes"]["abreast"] = {2: {"slot": [0, 2.5]}, 3: {"slot": [0, -2.5]}}
    expect(doc, "schedule[1].assign", "separation 6 m")


# ---- the command line --------------------------------------------------------------------------------

def usvctl(*argv, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", *map(str, argv)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)


def test_formation_show_prints_the_assignment(tmp_path):
    fleet = tmp_path / "wing-swap.yaml"
    fleet.write_text(yaml.safe_dump(wing_swap("auto")))
    p = usvctl("formation", "--fleet", fleet, "show", "--local")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "assign auto at t = 10.0 s: total travel 10.00 m" in p.stdout, p.stdout
    assert "boat   2 takes boat 3's place: lpsi 1" in p.stdout and "boat   3 takes boat 2's place: lpsi 1" in p.stdout


def test_formation_set_assign_auto_refused_sends_nothing(tmp_path):
    """``formation set near --assign auto`` on a fleet whose separation (6 m) no assignment keeps: the tool works
    the assignment out as the daemons would (here from the file's schedule: no daemon answers on this isolated
    bus), says why and exits 1, publishing nothing; a bad --assign is a usage error."""
    doc = wing_swap("keep", separation=6.0)
    doc["schedule"] = doc["schedule"][:1]
    doc["shapes"]["near"] = {2: {"slot": [-S, 2.5]}, 3: {"slot": [-S, -2.5]}}
    fleet = tmp_path / "wide-separation.yaml"
    fleet.write_text(yaml.safe_dump(doc))
    p = usvctl("formation", "--fleet", fleet, "--start", "1000", "set", "near", "--at", "5", "--assign", "auto")
    assert p.returncode == 1, p.stdout + p.stderr
    assert "refused, nothing sent" in p.stdout and "separation 6 m" in p.stdout, p.stdout
    assert "Traceback" not in p.stderr and "formation near at" not in p.stdout
    p = usvctl("formation", "--fleet", fleet, "set", "near", "--assign", "sideways")
    assert p.returncode == 2 and "--assign" in p.stderr


def test_lost_neighbour_reattaches_in_the_planned_tree():
    """Boat 2 dies at t = 80 s, after the seed's assigned change (30 s + 43.9 s). In the planned tree only boat 5
    follows it (l-l to the leader and boat 2); in the file's, boats 3 (l-l to 1, 2) and 4 (l-psi to 2) did. So
    boat 5 re-attaches (the lost boat's neighbour is the leader, already its own: l-psi to the leader) and holds
    its triangle place relative to the leader, to the file's tolerances (what check calls converged), while
    boats 3 and 4 fly on untouched."""
    doc = seed_auto()
    doc["duration"] = 140
    doc["faults"] = [{"boat": 2, "at": 80.0, "kind": "killed"}]
    sc = config.scenario_from_dict(doc)
    f = sc.formation
    assert f.member(5, 80.0).neighbours == (1, 2) and f.members[5].neighbours == (3, 4)
    assert 2 in f.members[3].neighbours + f.members[4].neighbours
    result = simulate(sc)
    late = result.t >= 81.0
    assert {m for m, keep in zip(result.boats[5].modes, late) if keep} == {"reattached"}
    for boat in (3, 4, 6):
        assert set(result.boats[boat].modes) == {"none"}, boat
    # boat 5's triangle place relative to the leader's centre, p d = 1 m ahead of its own centre
    tri = f.slots("triangle")
    place, lead_place = tri[f.eras()[0].takes[5]], tri[1]
    l_want = math.dist((place[0] + 1.0, place[1]), lead_place)
    psi_want = math.atan2(place[1] - lead_place[1], place[0] + 1.0 - lead_place[0])
    lead, me = result.states[-1, result.column(1)], result.states[-1, result.column(5)]
    px, py = me[0] + math.cos(me[2]), me[1] + math.sin(me[2])
    l = math.hypot(px - lead[0], py - lead[1])
    psi = math.remainder(math.atan2(py - lead[1], px - lead[0]) - lead[2] - psi_want, 2 * math.pi)
    assert abs(l - l_want) < sc.tolerance_l, (l, l_want)
    assert abs(psi) < sc.tolerance_angle, math.degrees(psi)


def test_a_trace_is_judged_in_the_roles_flown(tmp_path):
    """``fleet up``'s evaluation (``offline.evaluate``: errors recomputed from a trace of positions) measures each
    follower's outputs to the neighbours of its role at each instant: the column swap's own sim, written as a
    trace and read back, has every follower's errors within the file's tolerances at the end."""
    from usvctl.offline.evaluate import evaluate_trace
    from usvctl.offline.trace import write_trace
    sc = config.scenario_from_dict(column_swap())
    r = simulate(sc)
    path = tmp_path / "trace.csv"
    write_trace(path, r.ids, r.t, r.states, r.F, r.T)
    again = evaluate_trace(sc, path)
    for boat in (2, 3):
        e = np.asarray(again.boats[boat].errors)[-1]
        assert abs(e[0]) < sc.tolerance_l and abs(e[1]) < sc.tolerance_angle, (boat, e)
