"""``usvctl check --sweep`` (issue 7 item 6): the grid, each point's file, each point judged as ``check`` judges
that file, the same results in parallel as in series, and the command line's output and errors."""

from __future__ import annotations

import copy
import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from usvctl.config import scenario_from_dict
from usvctl.offline.check import check
from usvctl.offline.sweep import SweepError, apply_point, fly_point, parse_sweep, points, sweep

ROOT = Path(__file__).resolve().parents[1]

# One l-psi boat 5 m astern of a leader on a straight line, the seed's plain law: a current across its path
# leaves a steady error (the damping acts on the velocity through the water), over the 5 cm tolerance from
# about 0.1 m/s on (measured: RMS 0.04, 0.14, 0.27 m at 0.1, 0.2, 0.3 m/s north); still water is sound.
ONE = {"name": "one follower", "duration": 40.0, "compensation": "off", "tolerance": {"l": 0.05, "angle": 0.01},
       "boats": [{"id": 1, "law": "virtual",
                  "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
                 {"id": 2, "law": "lpsi", "neighbours": [1]}],
       "shapes": {"follow": {2: {"l": 5.0, "psi_deg": 180.0}}}, "schedule": [{"at": 0, "shape": "follow"}]}


# ---- the grid
def test_axes_and_their_values():
    axes = parse_sweep("current=0:0.6,wind=0:10:3,speed=1.5", steps=4)
    assert [a.name for a in axes] == ["current", "wind", "speed"]
    assert axes[0].values == (0.0, 0.2, 0.4, 0.6)          # as written, not 0.19999999999999998
    assert axes[1].values == (0.0, 5.0, 10.0)
    assert axes[2].values == (1.5,)
    grid = points(axes)
    assert len(grid) == 12 and grid[0] == {"current": 0.0, "wind": 0.0, "speed": 1.5}
    assert grid[1] == {"current": 0.0, "wind": 5.0, "speed": 1.5}          # the last axis varies fastest
    assert {tuple(p.values()) for p in grid} == {(c, w, 1.5) for c in axes[0].values for w in axes[1].values}


@pytest.mark.parametrize("spec, needle", [
    ("currents=0:1", "unknown axis 'currents'; the axes are current, current_to"),
    ("current=0:1,current=0:2", "axis 'current' given twice"),
    ("current=-0.1:0.5", "not negative"),
    ("current=0.5:0.1", "hi 0.1 is below lo 0.5"),
    ("current=0.3:0.3", "lo and hi are equal"),
    ("current=fast", "'fast' is not a number"),
    ("current=0:1:x", "the count 'x' is not a whole number"),
    ("current=0:1:1", "the count must be 2..101"),
    ("current=0:1:2:3", "at most lo:hi:n"),
    ("current", "an axis is name=lo:hi[:n]"),
    ("current=0:1,,wind=2", "empty axis"),
    ("current=nan", "finite"),
    ("current=0:1:101,wind=0:1:101", "10201 points"),
])
def test_a_bad_sweep_names_what_is_wrong(spec, needle):
    with pytest.raises(SweepError) as exc:
        parse_sweep(spec)
    assert needle in str(exc.value), str(exc.value)


def test_steps_out_of_range_is_refused():
    with pytest.raises(SweepError, match="--steps must be 2..101"):
        parse_sweep("current=0:1", steps=1)


# ---- each point's file
def test_current_speed_and_direction():
    d = apply_point(ONE, {"current": 0.5, "current_to": 180.0})   # flowing south
    cur = d["environment"]["current"]
    assert cur["east"] == pytest.approx(0.0, abs=1e-15) and cur["north"] == pytest.approx(-0.5, abs=1e-15)
    d = apply_point(ONE, {"current": 0.4})                          # the file has none: flowing east
    assert d["environment"]["current"]["east"] == pytest.approx(0.4, abs=1e-15)
    assert d["environment"]["current"]["north"] == pytest.approx(0.0, abs=1e-15)
    west = copy.deepcopy(ONE)
    west["environment"] = {"current": {"east": -0.3, "vary": {"amplitude": 0.1, "period_s": 600}}}
    d = apply_point(west, {"current": 0.5})                         # the file's direction, its variation kept
    assert d["environment"]["current"]["east"] == pytest.approx(-0.5, abs=1e-15)
    assert abs(d["environment"]["current"]["north"]) < 1e-15
    assert d["environment"]["current"]["vary"] == {"amplitude": 0.1, "period_s": 600}
    d = apply_point(west, {"current_to": 0.0})                      # the file's speed turned to the north
    assert d["environment"]["current"]["north"] == pytest.approx(0.3, abs=1e-15)
    assert "environment" not in ONE                                 # the file's own mapping untouched


def test_wind_speed_and_direction():
    d = apply_point(ONE, {"wind": 8.0})
    assert d["environment"]["wind"] == {"speed": 8.0}
    windy = copy.deepcopy(ONE)
    windy["environment"] = {"wind": {"speed": 3.0, "from_deg": 270.0, "coeff": 2.0}}
    d = apply_point(windy, {"wind": 10.0, "wind_from": 450.0})
    assert d["environment"]["wind"] == {"speed": 10.0, "from_deg": 90.0, "coeff": 2.0}


def test_path_speed_keeps_a_circle_s_sense():
    d = copy.deepcopy(ONE)
    d["boats"][0]["trajectory"] = {"kind": "circle", "center": [0, 0], "radius": 20.0, "speed": -1.0}
    assert apply_point(d, {"speed": 2.5})["boats"][0]["trajectory"]["speed"] == -2.5
    assert apply_point(ONE, {"speed": 2.5})["boats"][0]["trajectory"]["speed"] == 2.5


def test_offset_scales_each_follower_s_start_along_the_file_s_offset():
    d = copy.deepcopy(ONE)
    d["boats"].append({"id": 3, "law": "lpsi", "neighbours": [1], "initial": {"slot_offset": [3.0, -4.0]}})
    d["boats"].append({"id": 4, "law": "lpsi", "neighbours": [1],
                       "initial": {"x": -9.0, "y": 0.0, "heading_deg": 0.0}})
    out = apply_point(d, {"offset": 2.0})
    assert out["boats"][1]["initial"]["slot_offset"] == [-2.0, 0.0]            # on its slot in the file: astern
    assert out["boats"][2]["initial"]["slot_offset"] == pytest.approx([1.2, -1.6], abs=1e-15)
    assert out["boats"][3]["initial"] == {"x": -9.0, "y": 0.0, "heading_deg": 0.0}   # an absolute start
    assert "initial" not in out["boats"][0]                                  # the leader starts on its path


# ---- each point judged as check judges its file
def test_a_point_is_the_check_of_its_file():
    for cur in (0.0, 0.2):
        got = fly_point(ONE, "one", {"current": cur, "current_to": 0.0})
        d = copy.deepcopy(ONE)
        d["environment"] = {"current": {"east": 0.0, "north": cur}}
        sound, lines = check(scenario_from_dict(d, "one"))
        assert got.verdict == ("sound" if sound else "fail")
        assert got.problem == ("" if sound else lines[0]), (got, lines)
    assert fly_point(ONE, "one", {"current": 0.0}).verdict == "sound"
    assert fly_point(ONE, "one", {"current": 0.2, "current_to": 0.0}).verdict == "fail"


def test_boat_steps_are_the_plant_s():
    """One hull, 40 s at the file's 0.05 s physics step (20 Hz controller: one step a tick)."""
    assert fly_point(ONE, "one", {"speed": 1.0}).boat_steps == round(40.0 / 0.05)
    two = copy.deepcopy(ONE)
    two["boats"].append({"id": 3, "law": "lpsi", "neighbours": [2]})
    two["shapes"]["follow"][3] = {"l": 5.0, "psi_deg": 180.0}
    assert fly_point(two, "two", {"speed": 1.0}).boat_steps == 2 * round(40.0 / 0.05)


def test_a_point_the_configuration_refuses_is_invalid_with_the_reason():
    bad = copy.deepcopy(ONE)
    bad["environment"] = {"current": {"east": "fast"}}
    got = fly_point(bad, "bad.yaml", {"current": 0.3})
    assert got.verdict == "invalid" and "environment.current.east" in got.problem and "bad.yaml at current=0.3" \
        in got.problem, got
    assert math.isnan(got.worst_error_m) and got.boat_steps == 0


def test_in_parallel_as_in_series():
    axes = parse_sweep("current=0:0.2:3,current_to=0:90:2")
    serial = sweep(ONE, "one", axes, jobs=1)
    parallel = sweep(ONE, "one", axes, jobs=2)
    assert parallel == serial
    assert [r.point for r in serial] == points(axes)
    verdicts = {(r.point["current"], r.point["current_to"]): r.verdict for r in serial}
    assert verdicts[(0.0, 0.0)] == verdicts[(0.0, 90.0)] == "sound"
    assert verdicts[(0.2, 0.0)] == verdicts[(0.2, 90.0)] == "fail"   # across the path, and against it


# ---- the command line
def _usvctl(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "usvctl", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


def test_the_command_prints_the_table_writes_the_envelope_and_fails_on_a_failing_point(tmp_path):
    f = tmp_path / "one.yaml"
    f.write_text(yaml.safe_dump(ONE))
    out = tmp_path / "env"
    p = _usvctl("check", str(f), "--sweep", "current=0:0.2:2,current_to=0", "--jobs", "2", "--out", str(out))
    assert p.returncode == 1, p.stderr
    table = [ln for ln in p.stdout.splitlines() if ln.startswith("current=")]
    assert table[0].startswith("current=0 current_to=0: sound")
    assert table[1].startswith("current=0.2 current_to=0: fail") and "not_converged" in table[1]
    assert "1 of 2 points sound" in p.stdout and "boat-steps" in p.stdout
    assert "[2/2]" in p.stderr and "Traceback" not in p.stderr
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert [(float(r["current"]), r["verdict"]) for r in rows] == [(0.0, "sound"), (0.2, "fail")]
    assert float(rows[1]["worst_final_error_m"]) > 0.05     # the fail is the steady error beyond 5 cm
    import matplotlib.image as mpimg
    img = mpimg.imread(out / "envelope.png")
    assert img.shape[0] > 200 and img.shape[1] > 300
    red = (img[..., 0] > 0.7) & (img[..., 1] < 0.3) & (img[..., 2] < 0.3)    # the failing point's marker
    green = (img[..., 1] > 0.5) & (img[..., 0] < 0.3) & (img[..., 2] < 0.3)  # the sound one's
    assert red.sum() > 20 and green.sum() > 20


def test_all_sound_exits_0(tmp_path):
    f = tmp_path / "one.yaml"
    f.write_text(yaml.safe_dump(ONE))
    p = _usvctl("check", str(f), "--sweep", "speed=0.5:1.5:2", "--jobs", "1")
    assert p.returncode == 0, (p.stdout, p.stderr)
    assert "2 of 2 points sound" in p.stdout


@pytest.mark.parametrize("extra, needle", [
    (["--sweep", "gust=0:3"], "argument --sweep: unknown axis 'gust'"),
    (["--sweep", "current=0:1", "--jobs", "0"], "--jobs must be at least 1"),
    (["--out", "x"], "--out, --jobs and --steps apply to --sweep only"),
    (["--sweep", "current=0:1", "--steps", "0"], "--steps must be 2..101"),
])
def test_bad_flags_exit_2_naming_them(tmp_path, extra, needle):
    f = tmp_path / "one.yaml"
    f.write_text(yaml.safe_dump(ONE))
    p = _usvctl("check", str(f), *extra, cwd=tmp_path)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert not (tmp_path / "x").exists()


def test_a_bad_file_is_named_before_any_point_flies(tmp_path):
    f = tmp_path / "bad.yaml"
    bad = copy.deepcopy(ONE)
    bad["environment"] = {"wind": {"speed": -1}}
    f.write_text(yaml.safe_dump(bad))
    p = _usvctl("check", str(f), "--sweep", "current=0:0.2")
    assert p.returncode == 2 and "environment.wind.speed" in p.stderr and "[1/" not in p.stderr, p.stderr

