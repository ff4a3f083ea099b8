"""The fleet file's ``autopilot:`` block: the simulated autopilots' parameters at start, checked by the one schema
(names of the SITL's ArduPilot parameters, values in their ranges; errors name the file and the field), merged
name by name (boat over fleet), applied before the autopilot boots (read-only ones included), and carried
through ``usvctl fleet up``'s resolved fleet file."""

from __future__ import annotations

import math

import pytest
import yaml

from sitl.fleet_file import FleetError, fleet_from_dict
from sitl.params import Params
from sitl.sim import Options, Simulator
from sitl_helpers import REPO
from usvctl.config import ConfigError, load_scenario, scenario_from_dict
from usvctl.service.fleet_up import local_fleet

BOAT = "{id: 1, initial: {x: 0, y: 0, heading_deg: 0}"


def _sitl_fleet(extra: str = "", boat_extra: str = "") -> dict:
    return yaml.safe_load(f"{extra}\nboats: [{BOAT}{', ' + boat_extra if boat_extra else ''}}}]")


BAD = [
    ("autopilot: {RC1_TRIMM: 1500}", "", "autopilot.RC1_TRIMM", "unknown key"),
    ("", "autopilot: {RC1_TRIM: 2300}", "boats[0].autopilot.RC1_TRIM", "greater than the maximum of 2200"),
    ("", "autopilot: {RC1_DZ: -1}", "boats[0].autopilot.RC1_DZ", "less than the minimum of 0"),
    ("", "autopilot: {RC3_TRIM: 1480.5}", "boats[0].autopilot.RC3_TRIM", "not of type 'integer'"),
    ("", "autopilot: {MOT_THST_ASYM: 0.5}", "boats[0].autopilot.MOT_THST_ASYM", "less than the minimum of 1"),
    ("", "autopilot: {MOT_THST_EXPO: .nan}", "boats[0].autopilot.MOT_THST_EXPO", "finite"),
    ("", "autopilot: {MOT_THR_MAX: yes}", "boats[0].autopilot.MOT_THR_MAX", "not of type"),
    ("autopilot: {SYSID_THISMAV: 3}", "", "autopilot.SYSID_THISMAV", "unknown key"),      # sitl.sysids sets it
    ("autopilot: {SIM_THRUST_FWD: 3}", "", "autopilot.SIM_THRUST_FWD", "unknown key"),    # the actuators do
    ("autopilot: [RC1_TRIM]", "", "autopilot", "not of type 'object'"),
]


@pytest.mark.parametrize("extra, boat_extra, field, needle", BAD)
def test_bad_autopilot_block_of_a_sitl_fleet_names_the_file_and_field(extra, boat_extra, field, needle):
    with pytest.raises(FleetError) as err:
        fleet_from_dict(_sitl_fleet(extra, boat_extra), "f.yaml")
    assert str(err.value).startswith(f"f.yaml: {field}: ") and needle in str(err.value), str(err.value)


SCENARIO = yaml.safe_load((REPO / "config" / "fleets" / "seed-6.yaml").read_text())


@pytest.mark.parametrize("where, block, field", [
    ("defaults", {"RC1_MAX": 2500}, "defaults.autopilot.RC1_MAX"),
    ("boat", {"FRAME_CLASS": 11}, "boats[2].autopilot.FRAME_CLASS"),
    ("boat", {"NOT_A_PARAM": 1}, "boats[2].autopilot.NOT_A_PARAM"),
])
def test_bad_autopilot_block_of_a_scenario_names_the_file_and_field(where, block, field):
    doc = yaml.safe_load(yaml.safe_dump(SCENARIO))
    (doc["defaults"] if where == "defaults" else doc["boats"][2])["autopilot"] = block
    with pytest.raises(ConfigError) as err:
        scenario_from_dict(doc, "s.yaml")
    assert str(err.value).startswith(f"s.yaml: {field}: "), str(err.value)
    with pytest.raises(FleetError) as err:          # the SITL reads scenario files through the same schema
        fleet_from_dict(doc, "s.yaml")
    assert str(err.value).startswith(f"s.yaml: {field}: "), str(err.value)


def test_the_block_is_merged_and_applied_before_the_autopilot_boots():
    fleet = _sitl_fleet("autopilot: {RC1_TRIM: 1520, MOT_THST_ASYM: 1.5, INITIAL_MODE: 4}",
                        "autopilot: {RC1_TRIM: 1530, FRAME_CLASS: 1, SERVO1_FUNCTION: 26, MOT_THST_EXPO: 0.25}")
    fleet["boats"].append({"id": 2, "initial": {"x": 5, "y": 0, "heading_deg": 0}})
    spec = fleet_from_dict(fleet, "f.yaml")
    assert spec.boats[0].autopilot == {"RC1_TRIM": 1530, "MOT_THST_ASYM": 1.5, "INITIAL_MODE": 4, "FRAME_CLASS": 1,
                                       "SERVO1_FUNCTION": 26, "MOT_THST_EXPO": 0.25}
    assert spec.boats[1].autopilot == {"RC1_TRIM": 1520, "MOT_THST_ASYM": 1.5, "INITIAL_MODE": 4}
    sim = Simulator(spec, Options())
    b1, b2 = sim.boats
    assert (b1.params["RC1_TRIM"], b1.params["FRAME_CLASS"], b1.params["SERVO1_FUNCTION"]) == (1530, 1, 26)
    assert (b2.params["RC1_TRIM"], b2.params["FRAME_CLASS"], b2.params["SERVO1_FUNCTION"]) == (1520, 2, 73)
    assert b1.ap.mode == b2.ap.mode == 4                         # INITIAL_MODE took effect at boot (HOLD)
    assert b1.ap._rc[1] == (1000, 2000, 1530, 30) and b1.ap._asym == 1.5 and b1.ap._expo == 0.25
    # and a read-only one stays read-only over MAVLink
    assert b1.params.set("FRAME_CLASS", 2) == "refused" and b1.params["FRAME_CLASS"] == 1


def test_configure_checks_what_it_sets():
    from sitl.params import param_table
    p = Params(param_table(1, "skid", 400, 200, 0.0))
    p.configure("RC3_TRIM", 1480.4)
    assert p["RC3_TRIM"] == 1480.0 and p.version == 1
    for name, value in (("NOPE", 1), ("RC3_TRIM", 5000), ("MOT_THST_EXPO", math.nan)):
        with pytest.raises(ValueError, match=name):
            p.configure(name, value)


def test_fleet_up_carries_the_block_to_the_sitl():
    """``usvctl fleet up`` starts the SITL on its resolved fleet file (fleet_up.local_fleet): the block is in it,
    and the SITL reads it from there for the real boats."""
    doc = yaml.safe_load(yaml.safe_dump(SCENARIO))
    doc["defaults"]["autopilot"] = {"MOT_THR_MIN": 5}
    doc["boats"][1]["autopilot"] = {"RC1_TRIM": 1530, "MOT_THR_MIN": 3}
    path = REPO / "config" / "fleets" / "seed-6.yaml"
    sc = scenario_from_dict(doc, str(path))
    resolved, _, _ = local_fleet(sc, 0.0, 5.0, 10.0)
    spec = fleet_from_dict(yaml.safe_load(yaml.safe_dump(resolved)), "fleet.resolved.yaml")
    assert [b.id for b in spec.boats] == [2, 3, 4, 5, 6]
    assert spec.boats[0].autopilot == {"MOT_THR_MIN": 3, "RC1_TRIM": 1530}
    assert all(b.autopilot == {"MOT_THR_MIN": 5} for b in spec.boats[1:])
    assert load_scenario(path).raw.get("defaults", {}).get("autopilot") is None   # the project's file has none
