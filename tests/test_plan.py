"""The planned tree (issue 12, item 3): core.plan.plan_tree, offline.planner and `usvctl formation plan`.

Every template kind for N = 2..30 boats is planned here (geometry, depth, conditioning, the file loads);
``usvctl check`` flies a subset (N = 4 of every kind, and the CLI's vee -> diamond); the full sweep with
the check is ``benchmarks/bench_plan.py --sweep``.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from usvctl import config
from usvctl.core import formation, plan, templates
from usvctl.offline.planner import plan_doc, plan_file, templates_fleet
from waiting import remaining

ROOT = Path(__file__).resolve().parents[1]


def open_close(kind: str, n: int) -> dict:
    """n boats opening from 8 m to 5 m spacing in one template kind."""
    return templates_fleet(n, [("open", {"kind": kind, "spacing": 8.0}), ("close", {"kind": kind, "spacing": 5.0})])


def assert_sound(planned) -> None:
    sc = planned.scenario
    f = sc.formation
    roots = {i for i, m in f.members.items() if m.law in formation.LAWS_ROOT}
    depth = {i: 0 for i in roots}
    for i in f.order:
        m = f.members[i]
        if i in roots:
            continue
        depth[i] = 1 + max(depth[j] for j in m.neighbours)
        assert depth[i] <= planned.plan.max_depth
        if m.law == "lpsi":
            assert m.neighbours[0] in roots            # l-psi only to a leader
        else:
            for name in f.shapes:                      # well conditioned, on the planned side, in every shape
                places = f.slot_places(name)
                p = (places[i][0] + m.d, places[i][1])
                s = formation.ll_sin(p, places[m.neighbours[0]], places[m.neighbours[1]])
                assert abs(s) >= plan.SIN_SHAPE - 1e-6
                assert formation.side_of(p, places[m.neighbours[0]], places[m.neighbours[1]]) == m.side
    # the places are the template's: planning changed the tree, not the shapes
    first = next(iter(roots))
    for name, raw in sc.raw["shapes"].items():
        followers = [b.id for b in sc.boats if b.law not in formation.LAWS_ROOT]
        want = templates.template_slots(raw["template"], len(followers))
        places = f.slot_places(name)
        for i, xy in zip(followers, want):
            got = (places[i][0] - places[first][0], places[i][1] - places[first][1])
            assert math.dist(got, xy) < 1e-6


@pytest.mark.parametrize("kind", templates.KINDS)
def test_every_template_for_2_to_30_boats_gives_a_valid_plan(kind):
    for n in range(2, 31):
        if n - 1 < templates.MIN_FOLLOWERS[kind]:
            with pytest.raises(config.ConfigError, match="at least"):
                plan_doc(open_close(kind, n), "t.yaml", run_check=False)
            continue
        assert_sound(plan_doc(open_close(kind, n), "t.yaml", run_check=False))


# check simulates the whole maneuver (a few seconds per boat at N = 9): the tests fly the smallest fleet each kind
# allows, 4 and 9 boats; ``benchmarks/bench_plan.py --sweep`` flies every N = 2..30 (README, "Formations")
CHECKED_SIZES = sorted({(kind, n) for kind in templates.KINDS for n in (templates.MIN_FOLLOWERS[kind] + 1, 4, 9)})


@pytest.mark.parametrize("kind, n", CHECKED_SIZES)
def test_planned_shape_changes_pass_check(kind, n):
    planned = plan_doc(open_close(kind, n), "t.yaml")
    assert planned.ok, "\n".join(planned.check_lines)
    assert "maneuver looks sound" in planned.text


def test_planned_file_reads_back_with_a_comment_on_every_choice():
    planned = plan_doc(templates_fleet(7, [("vee", {"kind": "vee", "spacing": 5.0}),
                                           ("diamond", {"kind": "diamond", "spacing": 5.0})]), "t.yaml",
                       run_check=False)
    doc = yaml.safe_load(planned.text)
    assert doc == yaml.safe_load(yaml.safe_dump(doc))
    lines = planned.text.splitlines()
    for k, line in enumerate(lines):
        if line.lstrip().startswith("- ") and line.startswith("  - ") and "id:" in line:
            assert lines[k - 1].lstrip().startswith("# boat"), line
    for b in doc["boats"][1:]:
        c = planned.plan.choices[b["id"]]
        assert b["law"] == c.law and b["neighbours"] == list(c.neighbours)
        assert f"# boat {b['id']}: " + c.reason in planned.text
    assert config.scenario_from_dict(doc).formation.shapes == planned.scenario.formation.shapes


def test_planning_the_seed_fleet_keeps_its_places_and_rewires_zenoh():
    before = config.load_scenario(ROOT / "config" / "fleets" / "seed-6.yaml")
    planned = plan_file(ROOT / "config" / "fleets" / "seed-6.yaml", run_check=False)
    after = planned.scenario
    for name in before.formation.shapes:
        a, b = before.formation.slot_places(name), after.formation.slot_places(name)
        for i in a:
            assert math.dist(a[i], b[i]) < 2e-3          # the file's numbers are rounded to 1e-4
    raw = {b["id"]: b for b in yaml.safe_load(planned.text)["boats"]}
    listen = {i: b["zenoh"]["listen"] for i, b in raw.items()}
    for i, b in raw.items():
        if b["law"] in ("lpsi", "ll"):
            assert b["zenoh"]["connect"] == [ep for j in b["neighbours"] for ep in listen[j]]
            assert b["mavlink"] and b["initial"]       # the rest of the boat is the file's
    assert planned.plan.depth() <= 2


def test_a_file_without_laws_can_be_planned(tmp_path):
    doc = {"name": "bare", "duration": 60,
           "boats": [{"id": 1, "law": "virtual",
                      "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": 1.0}},
                     {"id": 2}, {"id": 3}, {"id": 4}],
           "shapes": {"box": {2: {"slot": [0, 5]}, 3: {"slot": [0, -5]}, 4: {"slot": [-5, 0]}}},
           "schedule": [{"at": 0, "shape": "box"}]}
    path = tmp_path / "bare.yaml"
    path.write_text(yaml.safe_dump(doc))
    planned = plan_file(path, run_check=False)
    assert planned.plan.choices[4].law == "ll" and set(planned.plan.choices[4].neighbours) <= {1, 2, 3}


def test_depth_one_plans_every_boat_on_the_leader():
    planned = plan_doc(open_close("grid", 10), "t.yaml", max_depth=1, run_check=False)
    assert all(c.law == "lpsi" and c.neighbours == (1,) for c in planned.plan.choices.values())


def test_plan_tree_refuses_nonsense():
    with pytest.raises(plan.PlanError):
        plan.plan_tree({1: (0.0, 0.0)}, [2], {"s": {2: (-5.0, 0.0)}}, {2: 1.0}, max_depth=0)
    with pytest.raises(plan.PlanError):
        plan.plan_tree({}, [2], {"s": {2: (-5.0, 0.0)}}, {2: 1.0})


# ---- the command line ----------------------------------------------------------------------------------

def usvctl(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=remaining())


def test_cli_plans_from_nothing_and_checks(tmp_path):
    out = tmp_path / "vd.yaml"
    p = usvctl("formation", "plan", "--boats", 5, "--shapes", "vee,diamond", "--spacing", 5, "--out", out)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "maneuver looks sound" in p.stdout and f"wrote {out}" in p.stdout
    sc = config.load_scenario(out)
    assert sorted(sc.formation.shapes) == ["diamond", "vee"] and len(sc.boats) == 5
    shown = usvctl("formation", "--fleet", out, "show", "--local")
    assert shown.returncode == 0, shown.stderr
    assert "shape vee" in shown.stdout and "slot [" in shown.stdout and "side" in shown.stdout


def test_cli_plan_to_stdout_without_check():
    p = usvctl("formation", "plan", "config/fleets/seed-6.yaml", "--no-check")
    assert p.returncode == 0, p.stderr
    assert yaml.safe_load(p.stdout)["fleet"] == "seed6" and "planned 5 followers" in p.stderr


@pytest.mark.parametrize("args, fragment", [
    (["formation", "plan"], "needs a FLEET.yaml"),
    (["formation", "plan", "config/fleets/seed-6.yaml", "--boats", "4", "--shapes", "vee"], "not both"),
    (["formation", "plan", "--boats", "4", "--shapes", "vee,hexagon"], "hexagon"),
    (["formation", "plan", "--boats", "1", "--shapes", "vee"], "at least 2"),
    (["formation", "plan", "--boats", "2", "--shapes", "vee"], "at least 2 followers"),
    (["formation", "plan", "--boats", "4", "--shapes", "vee", "--max-depth", "0"], "--max-depth"),
    (["formation", "show"], "needs --fleet"),
])
def test_cli_plan_errors(args, fragment):
    p = usvctl(*args)
    assert p.returncode == 2, p.stdout + p.stderr
    assert fragment in p.stderr
