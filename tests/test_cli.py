"""usvctl sim and usvctl check as a user runs them: real processes, real files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.offline.trace import TRACE_FIELDS, read_trace
from waiting import remaining

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"


def usvctl(*args, cwd=ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=remaining())


def test_sim_writes_trace_metrics_and_resolved_config(tmp_path):
    out = tmp_path / "run"
    p = usvctl("sim", SCENARIOS / "seed-4.2-ll-line.yaml", "--out", out, "--no-figures", "--duration", "20")
    assert p.returncode == 0, p.stderr
    header, table = read_trace(out / "trace.csv")
    assert header == ["t"] + [f"{f}_{i}" for i in (1, 2, 3) for f in TRACE_FIELDS]
    assert table.shape[1] == len(header)
    assert table[-1, 0] == 20.0
    # virtual leaders move East at 1.4 m/s on y = 0 and y = -4 (the trace is in the core ENU frame)
    col = {name: k for k, name in enumerate(header)}
    assert np.allclose(table[:, col["x_1"]], 1.4 * table[:, 0])
    assert np.allclose(table[:, col["y_2"]], -4.0)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["scenario"] == "seed-4.2-ll-line" and doc["duration_s"] == 20.0
    boat3 = doc["boats"]["3"]
    assert boat3["law"] == "ll" and boat3["neighbours"] == [1, 2] and boat3["d"] == 1.0
    assert set(boat3) >= {"lambda", "final_errors", "rms_errors_after_settling", "settling_time_s", "max_abs_F",
                          "max_abs_T", "saturated_fraction", "diverged"}
    assert doc["boats"]["1"]["law"] == "virtual"
    resolved = yaml.safe_load((out / "scenario.resolved.yaml").read_text())
    assert resolved["duration"] == 20.0
    assert not list(out.glob("*.png"))


def test_sim_is_deterministic(tmp_path):
    for k in (1, 2):
        assert usvctl("sim", SCENARIOS / "seed-4.1-lpsi-circle.yaml", "--out", tmp_path / str(k), "--no-figures",
                      "--quiet", "--duration", "5").returncode == 0
    assert (tmp_path / "1" / "trace.csv").read_bytes() == (tmp_path / "2" / "trace.csv").read_bytes()


def test_check_passes_the_shipped_maneuver():
    p = usvctl("check", SCENARIOS / "seed-4.3b-triangle-to-rect.yaml")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "maneuver looks sound" in p.stdout


def test_check_flags_a_maneuver_that_diverges(tmp_path):
    """The triangle -> rectangle change over 30 s with the desired *values* ramped instead of the slots moved:
    boat 6's heading turns over during the change although its distances look smooth. check must say so,
    and must pass the same change over the same 30 s with the slot profile."""
    data = yaml.safe_load((SCENARIOS / "seed-4.3b-triangle-to-rect.yaml").read_text())
    verdicts = {}
    for profile in ("values", "slots"):
        data["schedule"][1].update(profile=profile, over=30.0)
        path = tmp_path / f"{profile}.yaml"
        path.write_text(yaml.safe_dump(data))
        verdicts[profile] = usvctl("check", path)
    p = verdicts["values"]
    assert p.returncode == 1, p.stdout
    lines = [ln for ln in p.stdout.splitlines() if "FAIL" in ln]
    assert any(ln.startswith("boat 6 (ll): FAIL at t = ") and "turned_over" in ln for ln in lines), p.stdout
    t_fail = float(lines[0].split("t = ")[1].split(" s")[0])
    assert 30.0 <= t_fail <= 60.0  # during the change, which runs from 30 s to 60 s
    assert "predicted failure" in p.stdout
    assert verdicts["slots"].returncode == 0, verdicts["slots"].stdout


def test_bad_config_exits_2_naming_file_and_field(tmp_path):
    data = yaml.safe_load((SCENARIOS / "seed-4.2-ll-line.yaml").read_text())
    data["boats"][2]["neighbours"] = [1, 7]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    for cmd in ("sim", "check"):
        extra = ["--out", tmp_path / "o"] if cmd == "sim" else []
        p = usvctl(cmd, bad, *extra)
        assert p.returncode == 2
        assert f"{bad}: boats[2].neighbours: unknown neighbour 7" in p.stderr
        assert "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


def test_bad_flags_exit_2():
    assert usvctl("sim", SCENARIOS / "seed-4.2-ll-line.yaml").returncode == 2  # --out missing
    p = usvctl("sim", SCENARIOS / "seed-4.2-ll-line.yaml", "--out", "x", "--duration", "-3")
    assert p.returncode == 2 and "must be > 0" in p.stderr
    assert usvctl("fly").returncode == 2


def test_help_explains_commands():
    p = usvctl("--help")
    assert p.returncode == 0
    for word in ("sim", "check", "l-psi"):
        assert word in p.stdout
    p = usvctl("check", "--help")
    assert "Exit status 1" in p.stdout


@pytest.mark.parametrize("argv, needle", [
    (["formation", "--fleet", "config/fleets/seed-6.yaml", "set", "triangle", "--over", "x"], "--over"),
    (["formation", "--fleet", "config/fleets/seed-6.yaml", "set", "triangle", "--over", "-1"], "--over"),
    (["formation", "--fleet", "config/fleets/seed-6.yaml", "set", "triangle", "--at", "soon"], "--at"),
    (["formation", "--fleet", "no/such/fleet.yaml", "show"], "cannot read"),
    (["run", "--fleet", "config/fleets/seed-6.yaml", "--boat", "1"], "virtual leader"),
    (["run", "--fleet", "config/fleets/seed-6.yaml", "--boat", "9"], "no boat 9"),
    (["router", "--listen", "127.0.0.1:7447"], "listen[0]"),
    (["leader", "--fleet", "config/fleets/seed-6.yaml", "--clock", "gps"], "--clock"),
    (["relay", "--fleet", "config/fleets/seed-6.yaml", "--boat", "1", "--mavlink", "udpin:127.0.0.1:9", "--hull"],
     "--hull relays a real boat"),
    (["relay", "--fleet", "config/fleets/seed-6.yaml", "--boat", "3", "--mavlink", "udpin:127.0.0.1:9"],
     "(a real boat whose daemon is lost: --hull)"),
])
def test_every_cli_error_is_a_message_and_status_2(argv, needle):
    """Bad flags and bad input never end in a traceback (before, `--over x` did): one line naming the flag
    or the field, exit status 2, before anything is opened."""
    p = usvctl(*argv)
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert needle in p.stderr and "Traceback" not in p.stderr, p.stderr
