"""``usvctl fleet up --fault``: the specs, their checks against the fleet, the plan on fleet time, the exit codes
fleet.json records, and the command line's errors (exit status 2, naming the bad value, before anything starts)."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from usvctl.service.faults import Fault, FaultPlan, check_faults, parse_fault
from usvctl.service.fleet_record import exit_of, exit_text, read_contacts
from waiting import remaining

ROOT = Path(__file__).resolve().parents[1]
SEED6 = ROOT / "config" / "fleets" / "seed-6.yaml"
LAWS = {1: "virtual", 2: "lpsi", 3: "ll", 4: "lpsi", 5: "ll", 6: "ll"}


def test_specs():
    assert parse_fault("3:kill@20") == Fault(3, "kill", 20.0, None, "3:kill@20")
    assert parse_fault("4:freeze@30.5+5") == Fault(4, "freeze", 30.5, 5.0, "4:freeze@30.5+5")
    assert parse_fault("4:freeze@0") == Fault(4, "freeze", 0.0, None, "4:freeze@0")


@pytest.mark.parametrize("text, needle", [
    ("3:kill", "expected BOAT:kill@T"), ("kill@20", "expected BOAT:kill@T"), ("x:kill@20", "boat 'x'"),
    ("3:explode@20", "unknown fault 'explode'"), ("3:kill@soon", "time 'soon'"), ("3:kill@-1", "negative"),
    ("3:freeze@10+-2", "duration -2 is negative"), ("3:freeze@10+0", "> 0"), ("3:kill@10+5", "no duration"),
    ("3:kill@inf", "finite"),
])
def test_malformed_specs_name_the_value(text, needle):
    with pytest.raises(ValueError, match=needle) as err:
        parse_fault(text)
    assert repr(text) in str(err.value)


def test_checks_against_the_fleet():
    check_faults([parse_fault("3:kill@20"), parse_fault("6:freeze@1+2")], LAWS, 40.0)
    for text, needle in (("9:kill@20", "boat 9 is not in the fleet"), ("1:kill@20", "virtual leader"),
                         ("3:kill@40", "not within the run")):
        with pytest.raises(ValueError, match=needle):
            check_faults([parse_fault(text)], LAWS, 40.0)


def test_plan_hands_out_signals_in_fleet_time_order():
    faults = [parse_fault("4:freeze@10+5"), parse_fault("3:kill@12"), parse_fault("5:freeze@12")]
    plan = FaultPlan(faults)
    assert plan.due(9.99) == []
    assert plan.due(10.0) == [("freeze", 0, faults[0])]
    assert plan.due(14.0) == [("kill", 1, faults[1]), ("freeze", 2, faults[2])]   # the command line's order
    assert plan.due(15.0) == [("thaw", 0, faults[0])]
    assert plan.due(1e9) == []


def test_exit_codes_as_recorded():
    assert exit_of(0) == {"status": 0} and exit_of(2) == {"status": 2}
    assert exit_of(-signal.SIGKILL) == {"signal": "SIGKILL"}
    assert exit_text(-signal.SIGTERM) == "killed by SIGTERM" and exit_text(1) == "exited with status 1"


def test_contacts_move_onto_schedule_time(tmp_path):
    csv = tmp_path / "contacts.csv"
    csv.write_text("start_s,boat_a,boat_b,min_distance_m,min_at_s,end_s\n32.720,3,6,0.3734,34.180,35.860\n"
                   "50.000,2,4,1.2,50.5,\n")
    assert read_contacts(csv, -12.0) == [
        {"start": 20.72, "boats": [3, 6], "min_distance_m": 0.3734, "min_at": 22.18, "end": 23.86},
        {"start": 38.0, "boats": [2, 4], "min_distance_m": 1.2, "min_at": 38.5, "end": None}]
    assert read_contacts(tmp_path / "none.csv", 0.0) == []


def fleet_up(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=remaining())


@pytest.mark.parametrize("spec, needle", [
    ("3:kill", "expected BOAT:kill@T"),
    ("3:kill@-5", "time -5 is negative"),
    ("9:kill@5", "boat 9 is not in the fleet"),
    ("1:freeze@5", "boat 1 is a virtual leader, not a daemon"),
    ("3:kill@50", "time 50 s is not within the run (duration 40 s)"),
])
def test_command_line_errors_exit_2_before_anything_starts(tmp_path, spec, needle):
    out = tmp_path / "run"
    p = fleet_up(str(SEED6), "--out", str(out), "--duration", "40", "--fault", "2:kill@10", "--fault", spec)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "usvctl fleet up: error: argument --fault:" in p.stderr and needle in p.stderr, p.stderr
    assert repr(spec) in p.stderr and p.stderr.startswith("usage:"), p.stderr
    assert not out.exists()


def test_help_explains_faults():
    p = fleet_up("--help")
    assert p.returncode == 0
    text = " ".join(p.stdout.split())
    for needle in ("--fault BOAT:kill@T|BOAT:freeze@T[+D]", "SIGKILL", "SIGSTOP", "SIGCONT", "--speedup",
                   "3:kill@20", "4:freeze@30+5", "fleet.json", "repeatable", "virtual leader"):
        assert needle in text, needle
