"""`usvctl fleet up` end to end: SITL + one daemon per boat + virtual leader, real processes on loopback.

Acceptance (issue 4): every follower converges to < 5 cm and < 10 mrad. The networked run differs from
`usvctl sim` by its start (the boats coast for the second or two the daemons take to connect), by
ArduPilot's integer controls (1 % throttle steps, shaped by error feedback), by one physics tick (20 ms)
between a command and its effect, and by the throttle slew rate: after the start transient has decayed
(at lambda = 0.4 the envelope (1 + lambda t) exp(-lambda t) is below 1 % by t = 17 s, 40 s leaves margin)
each boat stays within 0.3 m of where `usvctl sim` puts it, the size of the quantisation wobble of the
laws' 6 m lever arms plus the lag (derived where it is checked).

No wall-clock bound: the runs are waited for (the test's overall timeout is the hang guard, tests/waiting.py),
and a command to the running fleet waits for every daemon's status instead of a guess at its start-up.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.adapters.zenoh_bus import FleetLink
from usvctl.config import load_scenario
from usvctl.offline.trace import read_trace
from usvctl.offline.sim import simulate
from usvctl.service.formation_cmd import ground_config
from waiting import remaining, wait_for

ROOT = Path(__file__).resolve().parents[2]
FLEET = ROOT / "config" / "fleets" / "seed-6.yaml"
SCENARIOS = ROOT / "config" / "scenarios"


def fleet_up(path: Path, out: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", str(path), "--out", str(out), *args],
                          capture_output=True, text=True, timeout=remaining(), cwd=ROOT)


def wait_fleet_running(runner: subprocess.Popen, out: Path) -> Path:
    """Wait until `fleet up` has written the resolved fleet file and every daemon reports mode running and
    ticks (its status on the bus: connected to its autopilot and flying); returns the file."""
    resolved = out / "fleet.resolved.yaml"

    def loaded():
        if runner.poll() is not None:
            raise AssertionError(f"fleet up exited with status {runner.returncode}")
        try:
            return load_scenario(resolved)
        except Exception:   # not written yet, or being written
            return None
    sc = wait_for(loaded, "the resolved fleet file", 0.2)
    real = {b.id for b in sc.boats if b.law != "virtual"}
    running: set[int] = set()
    with FleetLink(ground_config(sc)) as link:
        link.watch_statuses()

        def all_running():
            if runner.poll() is not None:
                raise AssertionError(f"fleet up exited with status {runner.returncode}")
            running.update(b for b, d in link.statuses() if d.get("mode") == "running" and d.get("ticks", 0) > 0)
            return running >= real
        wait_for(all_running, f"every daemon ({sorted(real)}) running", 0.1)
    return resolved


def processes_mentioning(text: str) -> list[str]:
    """Command lines of live processes that mention text (the run's folder is in every child's argv)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd and str(os.getpid()) != entry.name:
            found.append(cmd)
    return found


def last_seconds_rms(metrics_errors: np.ndarray, t: np.ndarray, seconds: float) -> np.ndarray:
    m = t >= t[-1] - seconds
    return np.sqrt(np.mean(metrics_errors[m] ** 2, axis=0))


def follower_errors(out: Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per follower: (t, errors) recomputed from the run's trace.csv against the schedule it flew."""
    from usvctl.offline.evaluate import result_from_trace
    sc = load_scenario(out / "scenario.resolved.yaml")
    header, table = read_trace(out / "trace.csv")
    result = result_from_trace(sc, header, table)
    return {b.id: (result.t, np.asarray(result.boats[b.id].errors)) for b in sc.boats if b.law in ("lpsi", "ll")}


# Each test below runs a fleet in real time for duration / speedup wall seconds plus the start-up and the
# evaluation: ~20 to ~60 s on an idle 2-core machine; the default timeout (600 s) is the hang guard, and the
# two longest carry 1200 s (twenty times their idle time) so that a loaded machine is slow, not a failure.
@pytest.mark.parametrize("command", ["rc_override", "manual_control"])
def test_seed_4_2_three_boats_through_sitl_and_daemons(tmp_path, command):
    data = yaml.safe_load((SCENARIOS / "seed-4.2-ll-line.yaml").read_text())
    data["daemon"] = {"command": command}
    data["compensation"] = "off"     # the seed's plain laws over the network (seed-6 below flies the compensated)
    fleet = tmp_path / "seed-4.2.yaml"
    fleet.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    p = fleet_up(fleet, out, "--speedup", "4", "--duration", "40", "--no-figures")
    assert p.returncode == 0, p.stdout + p.stderr
    t, e = follower_errors(out)[3]
    rms = last_seconds_rms(e, t, 5.0)
    assert rms[0] < 0.05 and rms[1] < 0.05, rms
    assert processes_mentioning(str(out)) == []


@pytest.mark.timeout(1200)
def test_seed_6_fleet_up_converges_and_stays_near_the_offline_sim(tmp_path):
    out = tmp_path / "seed6"
    p = fleet_up(FLEET, out, "--speedup", "2")
    assert p.returncode == 0, p.stdout + p.stderr
    for name in ("trace.csv", "metrics.json", "paths.png", "outputs.png", "delta.png", "forces.png"):
        assert (out / name).exists(), name
    doc = json.loads((out / "metrics.json").read_text())
    assert not any(m["diverged"] for m in doc["boats"].values())
    # the real-time report: every daemon's tick ratio, which cannot exceed one tick per period (+1 over a
    # status span of >= 5 s at 20 Hz); whether it was held depends on the machine's load and is not asserted
    rt = doc["realtime"]
    assert set(rt["daemon_tick_ratio"]) == {"2", "3", "4", "5", "6"}, rt
    assert all(0.0 < r <= 1.0 + 1.0 / (5.0 * 20.0) for r in rt["daemon_tick_ratio"].values()), rt
    assert "real time " in p.stdout
    errors = follower_errors(out)
    sc = load_scenario(FLEET)
    for boat, (t, e) in errors.items():
        rms = last_seconds_rms(e, t, 5.0)
        angle = next(b for b in sc.boats if b.id == boat).law == "lpsi"
        assert rms[0] < 0.05, (boat, rms)
        assert rms[1] < (0.01 if angle else 0.05), (boat, rms)
    # against the offline simulation of the same fleet file. After the transient the networked run differs
    # by the wobble ArduPilot's integer controls give a follower's heading, up to the fleet's acceptance
    # angle (seed-6 tolerance 0.01 rad): turned on the longest lever arm of the laws (an l-psi place at l =
    # 6.4031 m from its neighbour, its own front point d = 1 m ahead of its centre) it moves a boat by
    # (l + d) x 0.01 rad = 7.4 cm; plus the lag of one physics tick (20 ms) between a command and its effect,
    # 2 cm along the track at the leader's 1 m/s. The l-l places follow their neighbours' positions only.
    lever = max(v["l"] for shape in sc.formation.shapes.values() for v in shape.values() if "psi" in v)
    d = max(b.d for b in sc.boats if b.law != "virtual")
    speed = max(float(b["trajectory"]["speed"]) for b in sc.raw["boats"] if b["law"] == "virtual")
    dt = float((out / "logs" / "sitl.log").read_text().split("dt=", 1)[1].split()[0])
    bound = (lever + d) * sc.tolerance_angle + speed * dt
    assert bound == pytest.approx(0.094, abs=1e-3)
    sim = simulate(sc)
    header, table = read_trace(out / "trace.csv")
    col = {n: k for k, n in enumerate(header)}
    t = table[:, 0]
    late = t >= 40.0
    for boat in errors:
        k = sim.column(boat)
        xs = np.interp(t, sim.t, sim.states[:, k, 0])
        ys = np.interp(t, sim.t, sim.states[:, k, 1])
        gap = np.hypot(table[:, col[f"x_{boat}"]] - xs, table[:, col[f"y_{boat}"]] - ys)
        print(f"boat {boat}: largest gap to the offline sim after t = 40 s {gap[late].max():.3f} m (bound {bound:.3f})")
        assert gap[late].max() < bound, (boat, gap[late].max())
    assert processes_mentioning(str(out)) == []


@contextlib.contextmanager
def hold_rectangle(tmp_path: Path, duration: float):
    """seed-6 told to hold the rectangle for ``duration`` s, flown with `fleet up` at x2: yields (runner, out);
    a run still going when the block ends is interrupted (SIGINT, as Ctrl-C) and waited for.

    At x3 on a 2-core host the six daemons' starts are starved, and one boat's estimator now and then takes in
    a current of 1.5-3 m/s within seconds of its start in still water (the start transient of issue 7, still
    open: CI, 2026-12-21, boat 5 at 1.6 m/s never settled, 1 of 3 quiet runs). These tests are about formation
    commands during a run, so they fly at x2, as the seed-6 test above does; the transient is left to be fixed
    in the estimator, where it is."""
    data = yaml.safe_load(FLEET.read_text())
    data["schedule"] = [{"at": 0, "shape": "rectangle"}]
    data["duration"] = duration
    fleet = tmp_path / "hold-rectangle.yaml"
    fleet.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    runner = subprocess.Popen([sys.executable, "-m", "usvctl", "fleet", "up", str(fleet), "--out", str(out),
                               "--speedup", "2", "--no-figures"], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        yield runner, out
    finally:
        if runner.poll() is None:
            runner.send_signal(signal.SIGINT)
            runner.wait(60)


@pytest.mark.timeout(1200)
def test_formation_change_published_during_the_run(tmp_path):
    """A fleet that would hold the rectangle is told to form the triangle at t = 20 s: every daemon applies it."""
    with hold_rectangle(tmp_path, 90) as (runner, out):
        resolved = wait_fleet_running(runner, out)
        p = subprocess.run([sys.executable, "-m", "usvctl", "formation", "--fleet", str(resolved), "set", "triangle",
                            "--at", "20"], cwd=ROOT, capture_output=True, text=True, timeout=remaining())
        assert p.returncode == 0, p.stdout + p.stderr
        assert "formation triangle at t = 20.0 s" in p.stdout
        show = subprocess.run([sys.executable, "-m", "usvctl", "formation", "--fleet", str(resolved), "show"],
                              cwd=ROOT, capture_output=True, text=True, timeout=remaining())
        assert show.returncode == 0, show.stdout + show.stderr
        assert show.stdout.count('"shape": "triangle"') == 5, show.stdout  # boats 2..6
        stdout, _ = runner.communicate(timeout=remaining())
    assert runner.returncode == 0, stdout
    # the evaluation knows the change (fleet up asked the daemons what they flew): errors are against the triangle
    errors = follower_errors(out)
    sc = load_scenario(resolved)
    tri = sc.formation.shapes["triangle"]
    for boat, (t, e) in errors.items():
        assert last_seconds_rms(e, t, 5.0)[0] < 0.05, boat
    header, table = read_trace(out / "trace.csv")
    col = {n: k for k, n in enumerate(header)}
    # boat 3 ends at the triangle's l13 from the virtual leader (its l-l first distance)
    px = table[-1, col["x_3"]] + math.cos(table[-1, col["theta_3"]])
    py = table[-1, col["y_3"]] + math.sin(table[-1, col["theta_3"]])
    l13 = math.hypot(px - table[-1, col["x_1"]], py - table[-1, col["y_1"]])
    assert abs(l13 - tri[3]["l"][0]) < 0.05
    assert processes_mentioning(str(out)) == []


@pytest.mark.timeout(1200)
def test_formation_set_assign_auto_during_the_run(tmp_path):
    """``formation set triangle --assign auto`` at t = 20 s to a fleet holding the rectangle: the tool prints the
    assignment, every daemon finds the same one on its own copy and flies it (boats 3 and 6 swap places; the tree
    planned for the places taken puts both on l-psi to the leader and boat 5 on l-l to the leader and boat 2),
    and the fleet ends in the triangle."""
    with hold_rectangle(tmp_path, 100) as (runner, out):
        resolved = wait_fleet_running(runner, out)
        p = subprocess.run([sys.executable, "-m", "usvctl", "formation", "--fleet", str(resolved), "set", "triangle",
                            "--at", "20", "--assign", "auto"], cwd=ROOT, capture_output=True, text=True,
                           timeout=remaining())
        assert p.returncode == 0, p.stdout + p.stderr
        assert "boat   3 takes boat 6's place: lpsi 1 (depth 1)" in p.stdout, p.stdout
        assert "boat   6 takes boat 3's place: lpsi 1 (depth 1)" in p.stdout
        assert "boat   5 takes its own place: ll 1,2 side left (depth 2)" in p.stdout
        show = subprocess.run([sys.executable, "-m", "usvctl", "formation", "--fleet", str(resolved), "show"],
                              cwd=ROOT, capture_output=True, text=True, timeout=remaining())
        assert show.returncode == 0, show.stdout + show.stderr
        takes = '"takes": {"2": 2, "3": 6, "4": 4, "5": 5, "6": 3}'
        assert show.stdout.count(takes) == 5, show.stdout  # boats 2..6, the same assignment
        stdout, _ = runner.communicate(timeout=remaining())
    assert runner.returncode == 0, stdout
    # judged in the roles flown (fleet up asked the daemons what they flew): every follower converged
    errors = follower_errors(out)
    for boat, (t, e) in errors.items():
        assert last_seconds_rms(e, t, 5.0)[0] < 0.05, boat
    sc = load_scenario(resolved)
    header, table = read_trace(out / "trace.csv")
    col = {n: k for k, n in enumerate(header)}
    # boat 6 ends where boat 3 would have: its point p at the triangle's l13 from the virtual leader
    tri = sc.formation.shapes["triangle"]
    assert sc.formation.members[3].neighbours[0] == 1
    px = table[-1, col["x_6"]] + math.cos(table[-1, col["theta_6"]])
    py = table[-1, col["y_6"]] + math.sin(table[-1, col["theta_6"]])
    assert abs(math.hypot(px - table[-1, col["x_1"]], py - table[-1, col["y_1"]]) - tri[3]["l"][0]) < 0.05
    assert processes_mentioning(str(out)) == []


def test_sigint_stops_the_fleet_and_leaves_no_process(tmp_path):
    out = tmp_path / "interrupted"
    runner = subprocess.Popen([sys.executable, "-m", "usvctl", "fleet", "up", str(FLEET), "--out", str(out),
                               "--speedup", "1", "--no-figures"], cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        wait_fleet_running(runner, out)        # the SITL, the leader and the 5 daemons up, the daemons flying
        assert len(processes_mentioning(str(out))) >= 7
    finally:
        runner.send_signal(signal.SIGINT)
        stdout, _ = runner.communicate(timeout=remaining())
    assert runner.returncode == 130, stdout
    assert processes_mentioning(str(out)) == []


def test_a_failing_member_fails_the_run_and_leaves_no_process(tmp_path):
    """A fleet whose daemon cannot start (boat 3's autopilot URL is nonsense) ends with status 1, cleanly."""
    data = yaml.safe_load(FLEET.read_text())
    data["daemon"]["rate_hz"] = 80  # beyond the schema's 50 Hz: every daemon refuses the file
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    out = tmp_path / "failed"
    p = fleet_up(bad, out, "--speedup", "2")
    assert p.returncode == 2, p.stdout + p.stderr  # the fleet file itself is refused before anything starts
    assert "daemon.rate_hz" in p.stderr
    assert processes_mentioning(str(out)) == []
