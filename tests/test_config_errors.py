"""Every scenario validation error of usvctl.config: one test each.

Each test writes a YAML file into tmp_path (or passes a mapping to ``scenario_from_dict``) and checks
that ``config.ConfigError`` is raised with ``.file`` the file, ``.field`` the dotted field and a message
that says what is wrong. The base scenarios below are valid (checked first), and every case changes one
thing in them, so each test sees exactly one error.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml

from usvctl import config

from usvctl.core import formation

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "config" / "scenarios"
SCENARIO_FILES = sorted(SCENARIO_DIR.glob("*.yaml")) + sorted(SCENARIO_DIR.glob("*.yml"))

# ---- base scenarios ------------------------------------------------------------------------------------

# boats[0] = virtual leader 1, boats[1] = l-psi 2 following 1, boats[2] = l-l 3 following 1 and 2.
BASE = {
    "name": "base",
    "description": "a valid scenario every case changes in one place",
    "duration": 10.0,
    "defaults": {
        "d": 1.0,
        "lambda": [0.4, 0.4],
        "vessel": {"m11": 200.0, "m22": 250.0, "m33": 80.0, "d11": 70.0, "d22": 100.0, "d33": 50.0},
    },
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "lpsi", "neighbours": [1]},
        {"id": 3, "law": "ll", "neighbours": [1, 2], "side": "left"},
    ],
    "shapes": {
        "start": {2: {"l": 4.0, "psi_deg": -90.0}, 3: {"l": [4.0, 4.0]}},
        "triangle": {2: {"l": 5.0, "psi_deg": -120.0}, 3: {"l": [5.0, 5.0]}},
    },
    "schedule": [{"at": 0, "shape": "start"}, {"at": 5, "shape": "triangle", "over": 2.0}],
}

# Two virtual leaders exactly 4 m apart (formation frame: 1 at (0, 0), 2 at (0, -4)) and one l-l boat:
# the l-l geometry does not depend on any offset d.
LL_GAP = 4.0
BASE_LL = {
    "name": "two-leaders",
    "duration": 10.0,
    "boats": [
        {"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
        {"id": 2, "law": "virtual",
         "trajectory": {"kind": "line", "start": [0, -LL_GAP], "heading_deg": 0, "speed": 1.0}},
        {"id": 3, "law": "ll", "neighbours": [1, 2], "side": "right"},
    ],
    "shapes": {"wedge": {3: {"l": [4.0, 4.0]}}},
    "schedule": [{"at": 0, "shape": "wedge"}],
}

TRAJECTORIES = {  # a valid trajectory of every kind, and its required keys (schema.TRAJECTORY)
    "line": ({"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}, ("start", "speed")),
    "circle": ({"kind": "circle", "center": [0, 0], "radius": 15.0, "speed": 1.0, "phase_deg": -90},
               ("center", "radius", "speed")),
    "parabola": ({"kind": "parabola", "vertex": [0, 0], "axis_deg": 0, "curvature": 0.01, "speed": 1.0},
                 ("vertex", "curvature", "speed")),
    "half_sine": ({"kind": "half_sine", "start": [0, 0], "axis_deg": 0, "amplitude": 5.0, "length": 40.0,
                   "speed": 1.0}, ("start", "amplitude", "length", "speed")),
    "polyline": ({"kind": "polyline", "waypoints": [[0, 0], [10, 0], [20, 5]], "speed": 1.0},
                 ("waypoints", "speed")),
}


def base(which: dict = BASE) -> dict:
    return copy.deepcopy(which)


def write(tmp_path: Path, data, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False))
    return path


def _contains(message: str, fragment) -> bool:
    """fragment: a string (case-insensitive substring) or a tuple of alternatives."""
    if isinstance(fragment, tuple):
        return any(_contains(message, f) for f in fragment)
    return fragment.lower() in message.lower()


def check(err: config.ConfigError, file: str, field, *fragments) -> None:
    """err names ``file``, the field (a string, or a tuple of acceptable spellings) and says ``fragments``."""
    assert err.file == file, f"file {err.file!r} != {file!r}"
    fields = field if isinstance(field, tuple) else (field,)
    assert err.field in fields, f"field {err.field!r} not in {fields!r} (message {err.message!r})"
    for fragment in fragments:
        assert _contains(err.message, fragment), f"{fragment!r} not in message {err.message!r}"
    # the str() a user sees names the file and the field too
    assert file in str(err) and err.message in str(err)
    if err.field:
        assert err.field in str(err)


def expect(tmp_path: Path, data, field, *fragments) -> config.ConfigError:
    """Write ``data`` as YAML, load it, and check the ConfigError."""
    path = write(tmp_path, data)
    with pytest.raises(config.ConfigError) as info:
        config.load_scenario(path)
    check(info.value, str(path), field, *fragments)
    return info.value


def expect_dict(data, field, *fragments, source: str = "in-memory.yaml") -> config.ConfigError:
    with pytest.raises(config.ConfigError) as info:
        config.scenario_from_dict(data, source)
    check(info.value, source, field, *fragments)
    return info.value


def _isoceles_l(gap: float, sin_apex: float) -> float:
    """Equal distances l of a point from two neighbours ``gap`` apart where |sin(alpha2 - alpha1)| = sin_apex
    (the flat solution: p near the segment between them)."""
    b = gap / 2.0
    h = b * (1.0 - math.sqrt(1.0 - sin_apex * sin_apex)) / sin_apex
    return math.hypot(b, h)


# ---- the bases are valid, and so is every scenario shipped -----------------------------------------------

@pytest.mark.parametrize("which", [BASE, BASE_LL], ids=["base", "base_ll"])
def test_base_scenarios_are_valid(tmp_path, which):
    s = config.load_scenario(write(tmp_path, base(which)))
    assert isinstance(s, config.Scenario)
    assert s.source == str(tmp_path / "scenario.yaml")


@pytest.mark.parametrize("kind", sorted(TRAJECTORIES))
def test_base_with_every_trajectory_kind_is_valid(kind):
    d = base()
    d["boats"][0]["trajectory"] = copy.deepcopy(TRAJECTORIES[kind][0])
    config.scenario_from_dict(d, "kinds.yaml")


def test_scenario_directory_is_not_empty():
    assert SCENARIO_FILES, f"no YAML files in {SCENARIO_DIR}"


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=[p.name for p in SCENARIO_FILES])
def test_shipped_scenarios_load(path):
    s = config.load_scenario(path)
    assert isinstance(s, config.Scenario)
    assert s.source == str(path)
    assert s.duration > 0 and s.boats


# ---- the file itself ---------------------------------------------------------------------------------

def test_missing_file(tmp_path):
    path = tmp_path / "does-not-exist.yaml"
    with pytest.raises(config.ConfigError) as info:
        config.load_scenario(path)
    check(info.value, str(path), "", "cannot read", "no such file")


def test_directory_instead_of_file(tmp_path):
    path = tmp_path / "a-directory.yaml"
    path.mkdir()
    with pytest.raises(config.ConfigError) as info:
        config.load_scenario(path)
    check(info.value, str(path), "", "cannot read", "directory")


def test_file_not_utf8(tmp_path):
    """Bytes that are not UTF-8 are a configuration error naming the file, not a bare UnicodeDecodeError."""
    path = tmp_path / "latin1.yaml"
    path.write_bytes("name: caf\u00e9\nduration: 10\n".encode("latin-1"))
    with pytest.raises(config.ConfigError) as info:
        config.load_scenario(path)
    assert info.value.file == str(path)


@pytest.mark.parametrize("text, line", [
    ("name: x\nboats: [1, 2\nduration: 3\n", 3),        # unclosed flow sequence
    ("name: x\nduration: 10\n  bad: indent\n", 3),      # mapping value where none is allowed
    ("name: x\n\tduration: 10\n", 2),                   # a tab cannot start a token
], ids=["unclosed-bracket", "bad-indent", "tab"])
def test_invalid_yaml_names_the_line(tmp_path, text, line):
    path = write(tmp_path, text)
    with pytest.raises(config.ConfigError) as info:
        config.load_scenario(path)
    err = info.value
    assert err.file == str(path)
    assert "yaml" in err.message.lower()
    assert f"line {line}" in str(err), str(err)


@pytest.mark.parametrize("text", ["- 1\n- 2\n", "just a string\n", "42\n", ""],
                         ids=["list", "string", "number", "empty"])
def test_top_level_not_a_mapping(tmp_path, text):
    expect(tmp_path, text, "", "mapping")


@pytest.mark.parametrize("data", [[1, 2], None, "name: x", 3.0], ids=["list", "none", "str", "float"])
def test_top_level_not_a_mapping_from_dict(data):
    expect_dict(data, "", "mapping")


def test_duplicate_yaml_key_is_rejected(tmp_path):
    """Two values for one boat in a shape: YAML keeps the last one silently; the file should be refused."""
    text = yaml.safe_dump(base(), sort_keys=False)
    text = text.replace("  start:\n    2:\n", "  start:\n    2:\n      l: 9.0\n      psi_deg: 45.0\n    2:\n", 1)
    assert text.count("    2:\n") == 3  # two in 'start', one in 'triangle'
    path = write(tmp_path, text)
    with pytest.raises(config.ConfigError) as info:
        config.load_scenario(path)
    assert info.value.file == str(path)


# ---- unknown keys ------------------------------------------------------------------------------------

def test_unknown_top_level_key(tmp_path):
    d = base()
    d["formation_speed"] = 3
    expect(tmp_path, d, ("", "formation_speed"), "unknown", "'formation_speed'")


def test_unknown_key_in_boat(tmp_path):
    d = base()
    d["boats"][2]["colour"] = "red"
    expect(tmp_path, d, ("boats[2]", "boats[2].colour"), "unknown", "'colour'")


def test_unknown_key_in_shape_entry(tmp_path):
    d = base()
    d["shapes"]["triangle"][3]["psi2_deg"] = 10
    expect(tmp_path, d, ("shapes.triangle.3", "shapes.triangle.3.psi2_deg"), "unknown", "'psi2_deg'")


def test_non_numeric_boat_key_in_shape(tmp_path):
    """The message names only the bad key, not the valid boat ids beside it."""
    d = base()
    d["shapes"]["triangle"]["two"] = {"l": 5.0, "psi_deg": 0.0}
    err = expect(tmp_path, d, ("shapes.triangle", "shapes.triangle.two"), "'two'")
    assert "'2'" not in err.message and "'3'" not in err.message, err.message


def test_unknown_key_in_trajectory(tmp_path):
    d = base()
    d["boats"][0]["trajectory"]["accel"] = 0.1
    expect(tmp_path, d, ("boats[0].trajectory", "boats[0].trajectory.accel"), "unknown", "'accel'")


def test_unknown_key_of_another_kind_in_trajectory(tmp_path):
    d = base()
    d["boats"][0]["trajectory"]["radius"] = 10.0  # a circle's key on a line
    expect(tmp_path, d, ("boats[0].trajectory", "boats[0].trajectory.radius"), "unknown", "'radius'")


def test_unknown_key_in_defaults_vessel(tmp_path):
    d = base()
    d["defaults"]["vessel"]["mass"] = 200.0
    expect(tmp_path, d, ("defaults.vessel", "defaults.vessel.mass"), "unknown", "'mass'")


def test_unknown_key_in_boat_vessel(tmp_path):
    d = base()
    d["boats"][1]["vessel"] = {"m11": 100.0, "inertia": 3.0}
    expect(tmp_path, d, ("boats[1].vessel", "boats[1].vessel.inertia"), "unknown", "'inertia'")


def test_unknown_key_in_schedule_entry(tmp_path):
    d = base()
    d["schedule"][1]["duration"] = 3
    expect(tmp_path, d, ("schedule[1]", "schedule[1].duration"), "unknown", "'duration'")


def test_unknown_key_in_initial(tmp_path):
    d = base()
    d["boats"][1]["initial"] = {"x": 0, "y": 0, "heading_deg": 0, "z": 1}
    expect(tmp_path, d, ("boats[1].initial", "boats[1].initial.z"), "unknown", "'z'")


# ---- missing required keys ----------------------------------------------------------------------------

@pytest.mark.parametrize("key", ["name", "duration", "boats"])
def test_missing_top_level_key(tmp_path, key):
    d = base()
    del d[key]
    expect(tmp_path, d, ("", key), f"'{key}'", "missing")


def test_missing_boat_law(tmp_path):
    d = base()
    del d["boats"][1]["law"]
    expect(tmp_path, d, ("boats[1]", "boats[1].law"), "'law'", "missing")


def test_missing_boat_id(tmp_path):
    d = base()
    del d["boats"][1]["id"]
    expect(tmp_path, d, ("boats[1]", "boats[1].id"), "'id'", "missing")


def test_missing_trajectory_kind(tmp_path):
    """A trajectory without kind must say that kind is missing (not name a key of some other kind)."""
    d = base()
    d["boats"][0]["trajectory"] = {"center": [0, 0], "radius": 15.0, "speed": 1.0}
    expect(tmp_path, d, ("boats[0].trajectory", "boats[0].trajectory.kind"), "'kind'", "missing")


@pytest.mark.parametrize("kind, key", [(k, key) for k, (_, req) in sorted(TRAJECTORIES.items()) for key in req])
def test_missing_trajectory_field(tmp_path, kind, key):
    d = base()
    traj = copy.deepcopy(TRAJECTORIES[kind][0])
    del traj[key]
    d["boats"][0]["trajectory"] = traj
    expect(tmp_path, d, ("boats[0].trajectory", f"boats[0].trajectory.{key}"), f"'{key}'", "missing")


def test_missing_shape_distance(tmp_path):
    d = base()
    del d["shapes"]["triangle"][2]["l"]
    expect(tmp_path, d, ("shapes.triangle.2", "shapes.triangle.2.l"), ("missing", "'l'"))


@pytest.mark.parametrize("key", ["at", "shape"])
def test_missing_schedule_key(tmp_path, key):
    d = base()
    del d["schedule"][1][key]
    expect(tmp_path, d, ("schedule[1]", f"schedule[1].{key}"), f"'{key}'", "missing")


def test_followers_without_shapes(tmp_path):
    d = base()
    del d["shapes"]
    del d["schedule"]
    expect(tmp_path, d, "shapes", "shape")


def test_followers_without_schedule(tmp_path):
    d = base()
    del d["schedule"]
    expect(tmp_path, d, "schedule", "entry")


# ---- wrong types -------------------------------------------------------------------------------------

def _set(d: dict, path: tuple, value) -> dict:
    target = d
    for part in path[:-1]:
        target = target[part]
    target[path[-1]] = value
    return d


@pytest.mark.parametrize("path, value, field, fragment", [
    (("name",), 3, "name", "string"),
    (("name",), "", "name", ("short", "empty")),
    (("duration",), "ten", "duration", "number"),
    (("duration",), True, "duration", "number"),
    (("boats",), {"id": 1}, "boats", "array"),
    (("boats",), [], "boats", ("empty", "short")),
    (("boats", 2, "id"), "3", "boats[2].id", "integer"),
    (("boats", 2, "id"), 2.5, "boats[2].id", "integer"),
    (("boats", 2, "neighbours"), "1, 2", "boats[2].neighbours", "array"),
    (("boats", 2, "neighbours"), [1, "two"], "boats[2].neighbours[1]", "integer"),
    (("boats", 1, "d"), "one", "boats[1].d", "number"),
    (("boats", 1, "lambda"), 0.4, "boats[1].lambda", "array"),
    (("boats", 1, "lambda"), [0.4], "boats[1].lambda", "short"),
    (("boats", 0, "trajectory"), "line", "boats[0].trajectory", "object"),
    (("boats", 0, "trajectory", "start"), "origin", "boats[0].trajectory.start", "array"),
    (("boats", 0, "trajectory", "start"), [0], "boats[0].trajectory.start", "short"),
    (("boats", 0, "trajectory", "speed"), "fast", "boats[0].trajectory.speed", "number"),
    (("boats", 1, "initial"), [0, 0, 0], "boats[1].initial", "object"),
    (("shapes",), [], "shapes", "object"),
    (("shapes", "triangle"), [1, 2], "shapes.triangle", "object"),
    (("shapes", "triangle", 2), 5.0, "shapes.triangle.2", "object"),
    (("shapes", "triangle", 2, "l"), "five", "shapes.triangle.2.l", ("number", "array")),
    (("shapes", "triangle", 2, "psi_deg"), "ninety", "shapes.triangle.2.psi_deg", "number"),
    (("shapes", "triangle", 3, "l"), [5.0, 5.0, 5.0], "shapes.triangle.3.l", ("long", "two", "2")),
    (("schedule",), {"at": 0, "shape": "start"}, "schedule", "array"),
    (("schedule", 1, "at"), "5", "schedule[1].at", "number"),
    (("schedule", 1, "shape"), 7, "schedule[1].shape", "string"),
    (("schedule", 1, "over"), "soon", "schedule[1].over", ("number", "auto")),
    (("defaults",), [], "defaults", "object"),
    (("defaults", "vessel", "m11"), "heavy", "defaults.vessel.m11", "number"),
])
def test_wrong_type(tmp_path, path, value, field, fragment):
    expect(tmp_path, _set(base(), path, value), field, fragment)


# ---- values out of range -------------------------------------------------------------------------------

@pytest.mark.parametrize("value", [0, -5.0])
def test_non_positive_duration(tmp_path, value):
    expect(tmp_path, _set(base(), ("duration",), value), "duration", "> 0")


@pytest.mark.parametrize("value", [0, -1.0])
def test_non_positive_shape_distance(tmp_path, value):
    expect(tmp_path, _set(base(), ("shapes", "triangle", 2, "l"), value), "shapes.triangle.2.l", "> 0")


@pytest.mark.parametrize("pair, index", [([0.0, 5.0], 0), ([5.0, -2.0], 1)])
def test_non_positive_pair_distance(tmp_path, pair, index):
    expect(tmp_path, _set(base(), ("shapes", "triangle", 3, "l"), pair),
           (f"shapes.triangle.3.l[{index}]", "shapes.triangle.3.l"), "> 0")


@pytest.mark.parametrize("path, field", [
    (("boats", 1, "d"), "boats[1].d"),
    (("defaults", "d"), "defaults.d"),
    (("boats", 0, "trajectory"), "boats[0].trajectory.radius"),
])
@pytest.mark.parametrize("value", [0, -1.0])
def test_non_positive_offset_and_radius(tmp_path, path, field, value):
    if path[-1] == "trajectory":
        value = {"kind": "circle", "center": [0, 0], "radius": value, "speed": 1.0}
    expect(tmp_path, _set(base(), path, value), field, "> 0")


@pytest.mark.parametrize("where", ["defaults", "boat"])
@pytest.mark.parametrize("key", ["m11", "m22", "m33", "d11", "d22", "d33"])
@pytest.mark.parametrize("value", [0, -10.0])
def test_non_positive_vessel_parameter(tmp_path, where, key, value):
    d = base()
    if where == "defaults":
        d["defaults"]["vessel"][key] = value
        field = f"defaults.vessel.{key}"
    else:
        d["boats"][2]["vessel"] = {key: value}
        field = f"boats[2].vessel.{key}"
    expect(tmp_path, d, field, "> 0")


@pytest.mark.parametrize("index", [0, 1])
def test_non_positive_lambda(tmp_path, index):
    d = base()
    lam = [0.4, 0.4]
    lam[index] = 0.0
    d["boats"][1]["lambda"] = lam
    expect(tmp_path, d, (f"boats[1].lambda[{index}]", "boats[1].lambda"), "> 0")


def test_negative_schedule_time(tmp_path):
    d = base()
    d["schedule"][0]["at"] = -1.0
    expect(tmp_path, d, "schedule[0].at", ("minimum", ">= 0", "negative"))


def test_negative_schedule_over(tmp_path):
    d = base()
    d["schedule"][1]["over"] = -2.0
    expect(tmp_path, d, "schedule[1].over", ("minimum", ">= 0", "negative"))


@pytest.mark.parametrize("path, value, field", [
    (("duration",), math.nan, "duration"),
    (("shapes", "triangle", 3, "l"), [math.nan, 5.0], ("shapes.triangle.3.l[0]", "shapes.triangle.3.l",
                                                       "shapes.triangle.3")),
    (("shapes", "triangle", 2, "psi_deg"), math.inf, ("shapes.triangle.2.psi_deg", "shapes.triangle.2")),
    (("defaults", "vessel", "m11"), math.inf, "defaults.vessel.m11"),
], ids=["duration-nan", "ll-distance-nan", "psi-inf", "mass-inf"])
def test_non_finite_number(tmp_path, path, value, field):
    """.nan passes "> 0" checks (every comparison with nan is false) and .inf is > 0: both must be refused
    as a ConfigError naming the field, not accepted or raised as a bare ValueError deeper down."""
    expect(tmp_path, _set(base(), path, value), field, ("finite", "nan", "inf"))


# ---- boats and their neighbours -------------------------------------------------------------------------

def test_duplicate_boat_id(tmp_path):
    d = base()
    d["boats"][2]["id"] = 2
    d["boats"][2]["neighbours"] = [1, 3]  # keeps ll valid apart from the id (3 no longer exists: checked later)
    err = expect(tmp_path, d, ("boats[1].id", "boats[2].id"), "2", ("more than once", "duplicate"))
    assert "neighbour" not in err.message


@pytest.mark.parametrize("index, law, neighbours, want", [
    (1, "lpsi", [], 1),
    (1, "lpsi", [1, 3], 1),
    (2, "ll", [1], 2),
    (2, "ll", [], 2),
])
def test_wrong_number_of_neighbours(tmp_path, index, law, neighbours, want):
    d = base()
    d["boats"][index]["neighbours"] = neighbours
    expect(tmp_path, d, f"boats[{index}].neighbours", f"needs {want}", str(len(neighbours)))


def test_lpsi_without_neighbours_key(tmp_path):
    d = base()
    del d["boats"][1]["neighbours"]
    expect(tmp_path, d, "boats[1].neighbours", "needs 1")


def test_three_neighbours(tmp_path):
    d = base()
    d["boats"][2]["neighbours"] = [1, 2, 1]
    expect(tmp_path, d, "boats[2].neighbours", ("too long", "needs 2", "at most 2"))


@pytest.mark.parametrize("law", ["virtual", "track"])
def test_leader_with_neighbours(tmp_path, law):
    d = base()
    d["boats"][0]["law"] = law
    d["boats"][0]["neighbours"] = [2]
    expect(tmp_path, d, "boats[0].neighbours", "needs 0")


@pytest.mark.parametrize("index, neighbours, me", [(1, [2], 2), (2, [3, 1], 3), (2, [1, 3], 3)])
def test_self_neighbour(tmp_path, index, neighbours, me):
    d = base()
    d["boats"][index]["neighbours"] = neighbours
    expect(tmp_path, d, f"boats[{index}].neighbours", str(me), "itself")


@pytest.mark.parametrize("index, neighbours", [(1, [7]), (2, [1, 9])])
def test_unknown_neighbour(tmp_path, index, neighbours):
    d = base()
    d["boats"][index]["neighbours"] = neighbours
    expect(tmp_path, d, f"boats[{index}].neighbours", "unknown", str(neighbours[-1]))


def test_two_equal_neighbours_for_ll(tmp_path):
    d = base()
    d["boats"][2]["neighbours"] = [2, 2]
    expect(tmp_path, d, "boats[2].neighbours", ("differ", "distinct", "same", "twice"))


def test_cycle_of_two(tmp_path):
    d = base()
    d["boats"] = [d["boats"][0],
                  {"id": 2, "law": "lpsi", "neighbours": [3]},
                  {"id": 3, "law": "lpsi", "neighbours": [2]}]
    d["shapes"] = {"start": {2: {"l": 4.0, "psi_deg": 90.0}, 3: {"l": 4.0, "psi_deg": -90.0}}}
    d["schedule"] = [{"at": 0, "shape": "start"}]
    expect(tmp_path, d, ("boats", "boats[1].neighbours", "boats[2].neighbours"), "cycle",
           ("2 -> 3 -> 2", "3 -> 2 -> 3"))


def test_cycle_of_three_through_ll(tmp_path):
    d = base()
    d["boats"] = [d["boats"][0],
                  {"id": 2, "law": "lpsi", "neighbours": [4]},
                  {"id": 3, "law": "ll", "neighbours": [1, 2], "side": "left"},
                  {"id": 4, "law": "lpsi", "neighbours": [3]}]
    d["shapes"] = {"start": {2: {"l": 4.0, "psi_deg": -90.0}, 3: {"l": [4.0, 4.0]}, 4: {"l": 4.0, "psi_deg": 180}}}
    d["schedule"] = [{"at": 0, "shape": "start"}]
    expect(tmp_path, d, ("boats",) + tuple(f"boats[{k}].neighbours" for k in (1, 2, 3)), "cycle",
           ("2 -> 4 -> 3 -> 2", "4 -> 3 -> 2 -> 4", "3 -> 2 -> 4 -> 3"))


def test_no_leader(tmp_path):
    d = base()
    d["boats"] = [{"id": 1, "law": "lpsi", "neighbours": [2]}, {"id": 2, "law": "lpsi", "neighbours": [1]}]
    d["shapes"] = {"start": {1: {"l": 4.0, "psi_deg": 90.0}, 2: {"l": 4.0, "psi_deg": -90.0}}}
    d["schedule"] = [{"at": 0, "shape": "start"}]
    expect(tmp_path, d, "boats", ("lead", "virtual or track"))


@pytest.mark.parametrize("law", ["virtual", "track"])
def test_leader_without_trajectory(tmp_path, law):
    d = base()
    d["boats"][0]["law"] = law
    del d["boats"][0]["trajectory"]
    expect(tmp_path, d, "boats[0].trajectory", law, "trajectory")


@pytest.mark.parametrize("index", [1, 2])
def test_follower_with_trajectory(tmp_path, index):
    d = base()
    d["boats"][index]["trajectory"] = copy.deepcopy(TRAJECTORIES["line"][0])
    expect(tmp_path, d, f"boats[{index}].trajectory", d["boats"][index]["law"], "trajectory")


def test_ll_without_side(tmp_path):
    d = base()
    del d["boats"][2]["side"]
    expect(tmp_path, d, "boats[2].side", "side", ("left", "right"))


@pytest.mark.parametrize("index", [0, 1])
def test_side_on_non_ll_boat(tmp_path, index):
    d = base()
    d["boats"][index]["side"] = "left"
    expect(tmp_path, d, f"boats[{index}].side", "ll", d["boats"][index]["law"])


# ---- shapes and schedule ---------------------------------------------------------------------------------

@pytest.mark.parametrize("missing", [2, 3])
def test_follower_missing_from_shape(tmp_path, missing):
    d = base()
    del d["shapes"]["triangle"][missing]
    expect(tmp_path, d, ("shapes.triangle", f"shapes.triangle.{missing}"), f"boat {missing}", "no desired values")


def test_unknown_boat_in_shape(tmp_path):
    d = base()
    d["shapes"]["triangle"][5] = {"l": 5.0, "psi_deg": 0.0}
    expect(tmp_path, d, "shapes.triangle.5", "unknown", "5")


def test_desired_values_for_leader(tmp_path):
    d = base()
    d["shapes"]["triangle"][1] = {"l": 5.0, "psi_deg": 0.0}
    expect(tmp_path, d, "shapes.triangle.1", "leader", "no desired values")


def test_desired_values_for_track_leader(tmp_path):
    d = base()
    d["boats"][0]["law"] = "track"
    d["shapes"]["start"][1] = {"l": 5.0, "psi_deg": 0.0}
    expect(tmp_path, d, "shapes.start.1", "track", "no desired values")


def test_lpsi_given_a_pair(tmp_path):
    d = base()
    d["shapes"]["triangle"][2] = {"l": [5.0, 5.0]}
    expect(tmp_path, d, ("shapes.triangle.2", "shapes.triangle.2.l"), "l-psi", "psi_deg")


def test_lpsi_without_psi(tmp_path):
    d = base()
    del d["shapes"]["triangle"][2]["psi_deg"]
    expect(tmp_path, d, ("shapes.triangle.2", "shapes.triangle.2.psi_deg"), "psi_deg")


def test_ll_given_psi(tmp_path):
    d = base()
    d["shapes"]["triangle"][3] = {"l": [5.0, 5.0], "psi_deg": 30.0}
    expect(tmp_path, d, ("shapes.triangle.3", "shapes.triangle.3.psi_deg"), "l-l", "psi_deg")


def test_ll_given_single_distance(tmp_path):
    d = base()
    d["shapes"]["triangle"][3] = {"l": 5.0}
    expect(tmp_path, d, ("shapes.triangle.3", "shapes.triangle.3.l"), "l-l", "[")


@pytest.mark.parametrize("index", [0, 1])
def test_schedule_names_unknown_shape(tmp_path, index):
    d = base()
    d["schedule"][index]["shape"] = "square"
    expect(tmp_path, d, f"schedule[{index}].shape", "unknown", "'square'")


def test_first_schedule_entry_not_at_zero(tmp_path):
    d = base()
    d["schedule"][0]["at"] = 1.0
    expect(tmp_path, d, "schedule[0].at", "first", "0")


@pytest.mark.parametrize("at", [5.0, 3.0])
def test_schedule_times_not_increasing(tmp_path, at):
    d = base()
    d["schedule"].append({"at": at, "shape": "start"})  # after the change at 5
    expect(tmp_path, d, "schedule[2].at", "increasing")


def test_unsorted_schedule(tmp_path):
    d = base()
    d["schedule"] = [d["schedule"][1], d["schedule"][0]]
    expect(tmp_path, d, ("schedule[0].at", "schedule[1].at"), ("first", "increasing"))


# ---- l-l geometry ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("l", [[1.0, 1.0], [1.0, 10.0], [LL_GAP / 2, LL_GAP / 2]],
                         ids=["too-short", "too-long", "exactly-collinear"])
def test_ll_place_does_not_exist(tmp_path, l):
    """The triangle inequality fails (or holds with equality: a degenerate, collinear 'triangle')."""
    d = base(BASE_LL)
    d["shapes"]["wedge"][3]["l"] = l
    expect(tmp_path, d, ("shapes.wedge.3", "shapes.wedge.3.l"), ("no point", "collinear", "singular"))


def test_ll_place_singular(tmp_path):
    """p exists but is nearly collinear with both neighbours: |sin(alpha2 - alpha1)| < SIN_MIN_GEOMETRY."""
    s = 0.7 * formation.SIN_MIN_GEOMETRY
    l = _isoceles_l(LL_GAP, s)
    d = base(BASE_LL)
    d["shapes"]["wedge"][3]["l"] = [l, l]
    expect(tmp_path, d, ("shapes.wedge.3", "shapes.wedge.3.l"), ("collinear", "singular"), f"{s:.3f}")


def test_ll_place_singular_beyond_a_neighbour(tmp_path):
    """Nearly collinear with p outside the segment: 8 m from 1, just over 4 m from 2 (4 m apart)."""
    d = base(BASE_LL)
    d["shapes"]["wedge"][3]["l"] = [8.0, 4.02]
    expect(tmp_path, d, ("shapes.wedge.3", "shapes.wedge.3.l"), ("collinear", "singular"))


def test_ll_place_just_regular_is_accepted(tmp_path):
    """The other side of the threshold: |sin| a little above SIN_MIN_GEOMETRY loads."""
    l = _isoceles_l(LL_GAP, 1.3 * formation.SIN_MIN_GEOMETRY)
    d = base(BASE_LL)
    d["shapes"]["wedge"][3]["l"] = [l, l]
    config.load_scenario(write(tmp_path, d))


def test_ll_singular_in_a_later_shape(tmp_path):
    d = base()
    d["shapes"]["triangle"][3]["l"] = [0.5, 0.5]
    expect(tmp_path, d, ("shapes.triangle.3", "shapes.triangle.3.l"), ("no point", "collinear", "singular"))


# ---- initial states -----------------------------------------------------------------------------------------

def test_virtual_leader_with_initial_state(tmp_path):
    d = base()
    d["boats"][0]["initial"] = {"x": 0.0, "y": 0.0, "heading_deg": 0.0}
    expect(tmp_path, d, "boats[0].initial", "virtual", "initial")


@pytest.mark.parametrize("index, law", [(0, "track"), (1, "lpsi"), (2, "ll")])
def test_initial_with_both_absolute_and_slot_offset(tmp_path, index, law):
    d = base()
    d["boats"][index]["law"] = law
    d["boats"][index]["initial"] = {"x": 1.0, "y": 2.0, "heading_deg": 0.0, "slot_offset": [0.5, 0.0]}
    expect(tmp_path, d, f"boats[{index}].initial", "slot_offset", "not both")


def test_initial_with_partial_absolute_state(tmp_path):
    d = base()
    d["boats"][1]["initial"] = {"x": 1.0, "y": 2.0}
    expect(tmp_path, d, "boats[1].initial", "heading_deg")


# ---- enumerations ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("path, value, field", [
    (("boats", 2, "law"), "leader_follower", "boats[2].law"),
    (("boats", 2, "side"), "up", "boats[2].side"),
    (("boats", 0, "trajectory", "kind"), "spiral", "boats[0].trajectory.kind"),
    (("schedule", 1, "profile"), "jump", "schedule[1].profile"),
    (("schedule", 1, "over"), "later", "schedule[1].over"),
], ids=["law", "side", "trajectory-kind", "profile", "over"])
def test_bad_enum_value(tmp_path, path, value, field):
    err = expect(tmp_path, _set(base(), path, value), field, repr(value))
    if path[-1] != "over":
        assert "one of" in err.message  # and lists the allowed values


@pytest.mark.parametrize("path, value, field", [
    (("boats", 2, "law"), "LL", "boats[2].law"),
    (("boats", 2, "side"), "Left", "boats[2].side"),
], ids=["law-case", "side-case"])
def test_enum_values_are_case_sensitive(tmp_path, path, value, field):
    expect(tmp_path, _set(base(), path, value), field, repr(value))


# ---- errors found while building objects are ConfigErrors too ---------------------------------------------------

def test_polyline_with_repeated_waypoint(tmp_path):
    """A repeated waypoint makes the spline undefined: refuse it as a ConfigError naming the trajectory."""
    d = base()
    d["boats"][0]["trajectory"] = {"kind": "polyline", "waypoints": [[0, 0], [0, 0], [10, 0]], "speed": 1.0}
    expect(tmp_path, d, ("boats[0].trajectory", "boats[0].trajectory.waypoints"), "waypoint")


def test_polyline_with_one_waypoint(tmp_path):
    d = base()
    d["boats"][0]["trajectory"] = {"kind": "polyline", "waypoints": [[0, 0]], "speed": 1.0}
    expect(tmp_path, d, "boats[0].trajectory.waypoints", "short")


def test_scenario_from_dict_names_its_source():
    d = base()
    d["boats"][2]["neighbours"] = [1, 8]
    expect_dict(d, "boats[2].neighbours", "unknown", "8", source="fleet/alpha.yaml")


def test_scenario_from_dict_does_not_modify_its_input():
    d = base()
    d["schedule"][1]["over"] = "auto"
    before = copy.deepcopy(d)
    config.scenario_from_dict(d, "x.yaml")
    assert d == before


@pytest.mark.parametrize("value, fragment", [(-1.0, "minimum"), ("soon", "number")], ids=["negative", "text"])
def test_daemon_wait_for_neighbours_must_be_a_non_negative_number(value, fragment):
    d = copy.deepcopy(BASE)
    d["daemon"] = {"wait_for_neighbours_s": value}
    expect_dict(d, "daemon.wait_for_neighbours_s", fragment)


def test_daemon_wait_for_neighbours_defaults_to_30_s_and_zero_is_no_wait():
    from usvctl.config import deploy
    assert deploy.daemon_policy(config.scenario_from_dict(copy.deepcopy(BASE), "x.yaml")).wait_for_neighbours_s == 30.0
    d = copy.deepcopy(BASE)
    d["daemon"] = {"wait_for_neighbours_s": 0}
    assert deploy.daemon_policy(config.scenario_from_dict(d, "x.yaml")).wait_for_neighbours_s == 0.0
