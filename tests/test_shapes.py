"""Shapes from places (issue 12): slots, templates, and their errors.

A slot is a boat's centre in the formation frame (x forward, y left, the first leader's centre at the
origin); usvctl.config turns it into its law's numbers with ``formation.values_from_place``, the inverse
of ``Formation.slot_places``.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl import config
from usvctl.core import formation, templates
from usvctl.core.formation import Formation, Member, ShapeChange
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SEED_43A = ROOT / "config" / "scenarios" / "seed-4.3a-rect-to-triangle.yaml"

# seed Sec. 4.3 with spacing 5 m, x forward and y left (the file's drawing):
#   rectangle: 4 1 3 / 2 5 6          triangle: 1 / 2 3 / 4 5 6
SEED_SLOTS = {
    "rectangle": {2: [-5, 5], 3: [0, -5], 4: [0, 5], 5: [-5, 0], 6: [-5, -5]},
    "triangle": {2: [-5, 5], 3: [-5, -5], 4: [-10, 10], 5: [-10, 0], 6: [-10, -10]},
}


def seed_doc() -> dict:
    return yaml.safe_load(SEED_43A.read_text())


def seed_as_slots(drop_sides: bool = True) -> dict:
    doc = seed_doc()
    doc["shapes"] = {name: {i: {"slot": xy} for i, xy in places.items()} for name, places in SEED_SLOTS.items()}
    if drop_sides:
        for b in doc["boats"]:
            b.pop("side", None)
    return doc


def expect(doc, field, *fragments, source="shapes.yaml") -> config.ConfigError:
    with pytest.raises(config.ConfigError) as info:
        config.scenario_from_dict(doc, source)
    err = info.value
    assert err.file == source and err.field == field, (err.field, err.message)
    for f in fragments:
        assert f.lower() in err.message.lower(), (f, err.message)
    return err


# ---- the seed's Table 1 from slots ---------------------------------------------------------------------

def test_seed_table1_values_come_back_from_slots():
    numbers = config.load_scenario(SEED_43A)
    slots = config.scenario_from_dict(seed_as_slots())
    for name in SEED_SLOTS:
        for i, want in numbers.formation.shapes[name].items():
            got = slots.formation.shapes[name][i]
            if "psi" in want:
                assert got["l"] == pytest.approx(want["l"], abs=1e-4)
                assert abs(formation.wrap_pi(got["psi"] - want["psi"])) < 1e-6
            else:
                assert got["l"] == pytest.approx(want["l"], abs=1e-4)
    for i, m in numbers.formation.members.items():
        assert slots.formation.members[i].side == m.side


def test_seed_slots_fly_the_same_trace():
    numbers = config.load_scenario(SEED_43A)
    slots = config.scenario_from_dict(seed_as_slots())
    a, b = simulate(numbers), simulate(slots)
    assert a.ids == b.ids and np.array_equal(a.t, b.t)
    # the file's numbers are rounded to 1e-4 m and 1e-4 degree: the two runs differ by that much, no more
    assert np.max(np.abs(a.states[..., :2] - b.states[..., :2])) < 2e-3
    assert np.max(np.abs(a.states[..., 2] - b.states[..., 2])) < 1e-3
    assert np.max(np.abs(a.states[..., 3:] - b.states[..., 3:])) < 2e-3


def test_resolved_file_keeps_both_forms_and_loads_again():
    sc = config.scenario_from_dict(seed_as_slots())
    entry = sc.raw["shapes"]["rectangle"]["2"]
    assert entry["slot"] == [-5.0, 5.0] and entry["l"] == pytest.approx(6.4031, abs=1e-4)
    assert entry["psi_deg"] == pytest.approx(128.6598, abs=1e-4)
    assert sc.raw["boats"][2]["side"] == "left"
    again = config.scenario_from_dict(yaml.safe_load(yaml.safe_dump(sc.raw)))
    assert again.formation.shapes == sc.formation.shapes
    # and a numeric file's resolution gains the slots
    numbers = config.load_scenario(SEED_43A)
    assert numbers.raw["shapes"]["triangle"]["6"]["slot"] == pytest.approx([-10, -10], abs=1e-3)


def test_numbers_and_slots_mix_in_one_shape():
    doc = seed_doc()
    doc["shapes"]["rectangle"][4] = {"slot": [0, 5]}
    doc["shapes"]["rectangle"][5] = {"slot": [-5, 0], "l": [6.4031, 6.4031]}
    sc = config.scenario_from_dict(doc)
    v = sc.formation.shapes["rectangle"][4]   # boat 2's place from the file's rounded numbers
    assert v["l"] == pytest.approx(6.0, abs=1e-4) and v["psi"] == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize("seed", range(20))
def test_places_to_values_round_trip(seed):
    """values -> places (Formation.slot_places) -> values (values_from_place) for random trees and values."""
    rng = np.random.default_rng(seed)
    members = {1: Member(1, "virtual", (), 0.0), 2: Member(2, "virtual", (), 0.0)}
    shape: dict[int, dict] = {}
    for i in range(3, 9):
        d = float(rng.uniform(0.3, 2.0))
        if rng.random() < 0.5:
            j = int(rng.integers(1, i))
            members[i] = Member(i, "lpsi", (j,), d)
            shape[i] = {"l": float(rng.uniform(2, 12)), "psi": float(rng.uniform(-math.pi, math.pi))}
        else:
            a, b = (int(x) for x in rng.choice(np.arange(1, i), 2, replace=False))
            members[i] = Member(i, "ll", (a, b), d, str(rng.choice(["left", "right"])))
            shape[i] = None
    roots = {1: (0.0, 0.0), 2: (0.0, -6.0)}
    # l-l values that exist: from a random place, then through slot_places and back
    com = dict(roots)
    for i in range(3, 9):
        m = members[i]
        if m.law == "ll":
            while True:
                place = (float(rng.uniform(-30, 5)), float(rng.uniform(-20, 20)))
                p = (place[0] + m.d, place[1])
                if abs(formation.ll_sin(p, com[m.neighbours[0]], com[m.neighbours[1]])) > 0.3:
                    break
            side = formation.side_of(p, com[m.neighbours[0]], com[m.neighbours[1]])
            members[i] = Member(i, "ll", m.neighbours, m.d, side)
            shape[i] = {"l": (math.dist(p, com[m.neighbours[0]]), math.dist(p, com[m.neighbours[1]]))}
            com[i] = place
        else:
            q = com[m.neighbours[0]]
            com[i] = (q[0] + shape[i]["l"] * math.cos(shape[i]["psi"]) - m.d,
                      q[1] + shape[i]["l"] * math.sin(shape[i]["psi"]))
    f = Formation(members, {"s": shape}, [ShapeChange(0.0, "s")], roots)
    places = f.slot_places("s")
    for i in range(3, 9):
        assert places[i] == pytest.approx(com[i], abs=1e-9)
        values, side = formation.values_from_place(members[i], places[i], places, f"shapes.s.{i}")
        if members[i].law == "lpsi":
            assert values["l"] == pytest.approx(shape[i]["l"], abs=1e-9)
            assert abs(formation.wrap_pi(values["psi"] - shape[i]["psi"])) < 1e-9
            assert side is None
        else:
            assert values["l"] == pytest.approx(shape[i]["l"], abs=1e-9)
            assert side == members[i].side


def test_slots_of_a_track_leader_fleet_are_relative_to_its_centre():
    """seed-4.3a's leader tracks its point p (d = 1 m ahead): the frame's origin is its centre, not p."""
    sc = config.scenario_from_dict(seed_as_slots())
    places = sc.formation.slot_places("rectangle")
    assert places[4][0] - places[1][0] == pytest.approx(0.0, abs=1e-9)
    assert places[4][1] - places[1][1] == pytest.approx(5.0, abs=1e-9)


# ---- bad shapes: clear errors naming the shape and the boat ---------------------------------------------

def test_duplicate_place_is_refused():
    doc = seed_as_slots()
    doc["shapes"]["triangle"][6] = {"slot": [-10, 0]}
    err = expect(doc, "shapes.triangle.6", "shape 'triangle'", "boat 6", "boat 5", "duplicate")
    assert "1.5" in err.message


def test_slot_on_the_leader_is_refused():
    doc = seed_as_slots()
    doc["shapes"]["rectangle"][4] = {"slot": [0.3, 0.2]}
    expect(doc, "shapes.rectangle.4", "shape 'rectangle'", "boat 4", "on the leader 1")


def test_slot_given_to_the_leader_is_refused():
    doc = seed_as_slots()
    doc["shapes"]["rectangle"][1] = {"slot": [0, 0]}
    expect(doc, "shapes.rectangle.1", "leader", "slot")


def test_singular_ll_place_is_refused():
    doc = seed_as_slots()
    # boat 3 follows 1 (centre [0, 0]) and 2 ([-5, 5]); p = slot + (1, 0) on the line through them
    doc["shapes"]["triangle"][3] = {"slot": [4, -5]}
    expect(doc, "shapes.triangle.3", "shape 'triangle'", "boat 3", "collinear", "singular", "neighbours 1 and 2")


def test_a_boat_keeps_its_side_in_every_shape():
    doc = seed_as_slots()
    doc["shapes"]["triangle"][6] = {"slot": [-5, 0]}   # p right of the line from 3 to 5
    expect(doc, "shapes.triangle.6", "shape 'triangle'", "boat 6", "right of the line from 3 to 5",
           "shape 'rectangle' puts it left")
    doc = seed_as_slots(drop_sides=False)
    doc["shapes"]["rectangle"][6] = {"slot": [-2, 3]}
    expect(doc, "shapes.rectangle.6", "boat 6", "the boat's side is left")


def test_slot_and_numbers_that_disagree_are_refused():
    doc = seed_as_slots()
    doc["shapes"]["rectangle"][2] = {"slot": [-5, 5], "l": 7.0, "psi_deg": 128.66}
    expect(doc, "shapes.rectangle.2", "boat 2", "m apart")


def test_ll_without_side_and_without_slots_still_needs_the_side():
    doc = seed_doc()
    del doc["boats"][2]["side"]
    expect(doc, "boats[2].side", "mirror side")


def test_entry_with_neither_numbers_nor_slot():
    doc = seed_as_slots()
    doc["shapes"]["rectangle"][2] = {}
    with pytest.raises(config.ConfigError) as info:
        config.scenario_from_dict(doc, "x.yaml")
    assert info.value.field.startswith("shapes.rectangle.2")


def test_slot_schema_errors():
    doc = seed_as_slots()
    doc["shapes"]["rectangle"][2] = {"slot": [1, 2, 3]}
    with pytest.raises(config.ConfigError) as info:
        config.scenario_from_dict(doc, "x.yaml")
    assert info.value.field.startswith("shapes.rectangle.2.slot")


# ---- templates ----------------------------------------------------------------------------------------

def fleet_doc(n_followers: int, template: dict) -> dict:
    return {
        "name": "t", "duration": 10,
        "boats": [{"id": 1, "law": "virtual",
                   "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}}]
                 + [{"id": k, "law": "lpsi", "neighbours": [1]} for k in range(2, n_followers + 2)],
        "shapes": {"s": {"template": template}},
        "schedule": [{"at": 0, "shape": "s"}],
    }


@pytest.mark.parametrize("kind", templates.KINDS)
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 13, 29])
def test_template_places_are_distinct_and_off_the_leader(kind, n):
    if n < templates.MIN_FOLLOWERS[kind]:
        with pytest.raises(templates.TemplateError, match="at least"):
            templates.template_slots({"kind": kind, "spacing": 5.0}, n)
        return
    slots = templates.template_slots({"kind": kind, "spacing": 5.0}, n)
    assert len(slots) == n
    everyone = [(0.0, 0.0)] + slots
    gaps = [math.dist(a, b) for k, a in enumerate(everyone) for b in everyone[k + 1:]]
    assert min(gaps) >= 5.0 - 1e-9 or kind == "circle" and min(gaps) >= 5.0 * 0.99
    # every place has a neighbour S away (the spacing is the distance between neighbouring places)
    for a in slots:
        assert min(math.dist(a, b) for b in everyone if b is not a) == pytest.approx(5.0, rel=1e-9)


def test_template_shapes():
    S = 5.0
    assert templates.template_slots({"kind": "line_abreast", "spacing": S}, 3) == [(0, 5), (0, -5), (0, 10)]
    assert templates.template_slots({"kind": "column", "spacing": S}, 2) == [(-5, 0), (-10, 0)]
    v = templates.template_slots({"kind": "vee", "spacing": S, "angle_deg": 30}, 3)
    assert v[0] == pytest.approx((-S * math.cos(math.pi / 6), S / 2)) and v[1] == pytest.approx((v[0][0], -S / 2))
    assert v[2] == pytest.approx((2 * v[0][0], S))
    e = templates.template_slots({"kind": "echelon", "spacing": S, "side": "left", "angle_deg": 90}, 2)
    assert np.allclose(e, [(0, 5), (0, 10)])
    h = S / math.sqrt(2)
    assert np.allclose(templates.template_slots({"kind": "diamond", "spacing": S}, 3), [(-h, h), (-h, -h), (-2 * h, 0)])
    assert np.allclose(templates.template_slots({"kind": "grid", "spacing": S, "columns": 3}, 4),
                       [(-5, 0), (-5, 5), (-5, -5), (-10, 0)])
    c = templates.template_slots({"kind": "circle", "radius": 10.0}, 3)   # a square with the leader in front
    assert np.allclose(c, [(-10, 10), (-10, -10), (-20, 0)], atol=1e-9)


def test_template_gives_the_followers_slots_in_file_order_and_slots_override():
    doc = fleet_doc(3, {"kind": "vee", "spacing": 5.0})
    doc["shapes"]["s"][4] = {"slot": [-12, 0]}
    sc = config.scenario_from_dict(doc)
    places = sc.formation.slot_places("s")
    h = 5 / math.sqrt(2)
    assert places[2] == pytest.approx((-h, h)) and places[3] == pytest.approx((-h, -h))
    assert places[4] == pytest.approx((-12, 0))
    assert sc.raw["shapes"]["s"]["template"] == {"kind": "vee", "spacing": 5.0}
    assert sc.raw["shapes"]["s"]["4"]["slot"] == [-12.0, 0.0]


def test_template_with_too_few_boats():
    expect(fleet_doc(1, {"kind": "vee", "spacing": 5.0}), "shapes.s.template", "shape 's'", "vee", "at least 2")
    expect(fleet_doc(2, {"kind": "diamond", "spacing": 5.0}), "shapes.s.template", "diamond", "at least 3")


def test_template_errors_name_the_parameter():
    for template, field in [({"kind": "hexagon", "spacing": 5.0}, "shapes.s.template.kind"),
                            ({"kind": "vee"}, "shapes.s.template.spacing"),
                            ({"kind": "vee", "spacing": 5.0, "columns": 2}, "shapes.s.template.columns"),
                            ({"kind": "grid", "spacing": 5.0, "columns": 0}, "shapes.s.template.columns"),
                            ({"kind": "vee", "spacing": -1}, "shapes.s.template.spacing"),
                            ({"kind": "circle"}, "shapes.s.template.spacing")]:
        with pytest.raises(config.ConfigError) as info:
            config.scenario_from_dict(fleet_doc(4, template), "x.yaml")
        assert info.value.field == field, (template, info.value)


def test_template_place_on_a_second_leader_names_the_template():
    doc = fleet_doc(2, {"kind": "line_abreast", "spacing": 5.0})
    doc["boats"].insert(1, {"id": 9, "law": "virtual",
                            "trajectory": {"kind": "line", "start": [0, 5], "heading_deg": 0, "speed": 1.0}})
    expect(doc, "shapes.s.2", "template", "on the leader 9")


def test_template_with_ll_boats_derives_their_sides():
    doc = fleet_doc(3, {"kind": "diamond", "spacing": 5.0})
    doc["boats"][3] = {"id": 4, "law": "ll", "neighbours": [2, 3]}
    sc = config.scenario_from_dict(doc)
    assert sc.formation.members[4].side == "right"    # p behind: right of the line from 2 (left) to 3 (right)
    doc2 = copy.deepcopy(doc)
    doc2["boats"][3]["neighbours"] = [3, 2]
    assert config.scenario_from_dict(doc2).formation.members[4].side == "left"
