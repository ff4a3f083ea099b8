"""`usvctl fleet up --fault` end to end: a daemon killed or frozen at a fleet time while the fleet flies on.

Real processes on loopback, as tests/e2e/test_fleet_up.py. What is proved: a killed daemon is reported (stderr,
fleet.json: boat, fleet time, signal) and the run goes on to its end and is judged; the boat's autopilot,
without its daemon, goes neutral and stops while the others fly on; a frozen daemon is continued at its time
and, frozen to the end, still leaves through SIGTERM when the fleet stops; the leader dying stops the run.
No process is left behind in any case. Times asserted are fleet (simulated) times, never wall-clock ones.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys

import numpy as np

from test_fleet_up import FLEET, ROOT, SCENARIOS, processes_mentioning, wait_fleet_running
from usvctl.offline.trace import read_trace
from waiting import remaining, wait_for


def fleet_up(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", *args], capture_output=True, text=True,
                          timeout=remaining(), cwd=ROOT)


def applied_at(stderr: str, spec: str, sig: str) -> float:
    m = re.search(rf"fault {re.escape(spec)}: {sig} to boat \d+'s daemon at t = ([0-9.]+) s\n", stderr)
    assert m, stderr
    return float(m.group(1))


def test_a_killed_daemon_is_reported_and_the_fleet_flies_on_to_its_judgement(tmp_path):
    """Issue 11's case: seed-6, boat 3's daemon killed (SIGKILL) at t = 40 s, during the shape change."""
    out = tmp_path / "kill3"
    p = fleet_up(str(FLEET), "--out", str(out), "--speedup", "2", "--no-figures", "--fault", "3:kill@40")
    doc = json.loads((out / "fleet.json").read_text())
    # judged as any run: exit status 0 or 1 by the followers' convergence, the summary printed
    assert doc["outcome"] == "judged", (doc, p.stderr)
    assert p.returncode == doc["judgement"]["status"] in (0, 1), p.stdout + p.stderr
    assert "final errors" in p.stdout and "hull contacts:" in p.stdout, p.stdout
    assert re.search(r"boat +3 daemon killed by SIGKILL at t = 4\d\.\d\d s", p.stdout), p.stdout
    # the fault is applied at its fleet time (the launcher's clock is the SITL's telemetry: one loop later at most)
    t_kill = applied_at(p.stderr, "3:kill@40", "SIGKILL")
    assert 40.0 <= t_kill < 42.0, t_kill
    m = re.search(r"boat 3's daemon killed by SIGKILL at t = ([0-9.]+) s \(fleet time ([0-9.]+)\); the fleet "
                  r"flies on", p.stderr)
    assert m, p.stderr
    assert float(m.group(2)) == round(doc["start"] + float(m.group(1)), 2)
    # fleet.json: boat 3 killed at ~20 s, everyone else flew to the end and was stopped by fleet up
    boat3 = doc["processes"]["boat3"]
    assert boat3["exit"] == {"signal": "SIGKILL"} and not boat3["stopped_by_fleet_up"], boat3
    assert t_kill <= boat3["died_at"] < t_kill + 2.0, boat3
    assert doc["faults"][0]["applied"] == [{"action": "kill", "signal": "SIGKILL", "t": t_kill, "applied": True}]
    assert [(e["kind"], e.get("boat")) for e in doc["events"]] == [("fault", None), ("died", 3)], doc["events"]
    for name in ("sitl", "leader", "boat2", "boat4", "boat5", "boat6"):
        assert doc["processes"][name]["died_at"] is None and doc["processes"][name]["stopped_by_fleet_up"], name
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["boats"]) == {"1", "2", "3", "4", "5", "6"}
    assert metrics["realtime"]["daemons_excused"] == [3]
    # every boat but the dead one is judged, and all converge: 2 and 4 do not depend on boat 3 (l-psi to 1 and
    # to 2); 5 and 6 re-attach to boat 3's neighbours and converge there (errors of the law they fly, from
    # the replay of their controllers on the trace, within the fleet's tolerance); nobody diverges
    assert p.returncode == 0 and doc["judgement"]["not_converged_or_diverged"] == [], (doc["judgement"], p.stdout)
    for b in ("5", "6"):
        e = metrics["boats"][b]
        assert "reattached" in e["failsafe"] and not e["diverged"], e
        assert max(abs(v) for v in e["final_errors"]) < 0.05, e["final_errors"]
    assert not any(metrics["boats"][b]["diverged"] for b in ("2", "4", "5", "6"))
    # no two hulls closer than 1.5 m (the SITL's contacts at 2 x 0.75 m, and the trace's closest approach; the
    # safety layer keeps 2 m, less the hold's centimetre)
    assert doc["contacts"] == [] and metrics["separation"]["contacts"] == [], doc["contacts"]
    assert metrics["separation"]["min_m"] >= 1.5, metrics["separation"]
    # the water saw it: without its daemon boat 3's autopilot went neutral and the boat stopped; boat 2 did not
    header, table = read_trace(out / "trace.csv")
    col = {n: k for k, n in enumerate(header)}
    last = table[:, 0] >= 58.0    # 3 s of held override, then neutral: 15 s of surge drag leave u ~ 0.005 m/s
    assert np.all(np.abs(table[last, col["u_3"]]) < 0.2), table[last, col["u_3"]]
    assert np.all(table[last, col["u_2"]] > 0.5), table[last, col["u_2"]]
    assert isinstance(doc["contacts"], list)
    assert processes_mentioning(str(out)) == []


def test_a_frozen_daemon_is_continued_and_one_frozen_to_the_end_still_stops(tmp_path):
    out = tmp_path / "freeze"
    p = fleet_up(str(SCENARIOS / "seed-4.2-ll-line.yaml"), "--out", str(out), "--duration", "30", "--speedup", "4",
                 "--no-figures", "--fault", "3:freeze@10+5", "--fault", "3:freeze@25")
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["outcome"] == "judged" and p.returncode == doc["judgement"]["status"], p.stdout + p.stderr
    t_stop = applied_at(p.stderr, "3:freeze@10+5", "SIGSTOP")
    t_cont = applied_at(p.stderr, "3:freeze@10+5", "SIGCONT")
    t_stop2 = applied_at(p.stderr, "3:freeze@25", "SIGSTOP")
    assert 10.0 <= t_stop < t_cont and 15.0 <= t_cont < t_stop2 and t_stop2 >= 25.0, (t_stop, t_cont, t_stop2)
    assert [a["action"] for f in doc["faults"] for a in f["applied"]] == ["freeze", "thaw", "freeze"], doc["faults"]
    # frozen at the end: fleet up continued it with its SIGTERM, so it left cleanly (status 0), not by SIGKILL
    boat3 = doc["processes"]["boat3"]
    assert boat3["died_at"] is None and boat3["stopped_by_fleet_up"] and boat3["exit"] == {"status": 0}, boat3
    assert [e["kind"] for e in doc["events"]] == ["fault"] * 3, doc["events"]
    assert processes_mentioning(str(out)) == []


def test_the_leader_dying_stops_the_run(tmp_path):
    out = tmp_path / "no-leader"
    runner = subprocess.Popen([sys.executable, "-m", "usvctl", "fleet", "up", str(SCENARIOS / "seed-4.2-ll-line.yaml"),
                               "--out", str(out), "--speedup", "2", "--no-figures"], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_fleet_running(runner, out)
        leader = wait_for(lambda: json.loads((out / "fleet.json").read_text())["processes"].get("leader"),
                          "the leader in fleet.json")
        os.kill(leader["pid"], signal.SIGKILL)
        stdout, stderr = runner.communicate(timeout=remaining())
    finally:
        if runner.poll() is None:
            runner.send_signal(signal.SIGINT)
            runner.wait(60)
    assert runner.returncode == 1, stdout + stderr
    assert re.search(r"usvctl fleet up: error: leader killed by SIGKILL at t = -?[0-9.]+ s; stopping the fleet", stderr), stderr
    doc = json.loads((out / "fleet.json").read_text())
    assert doc["outcome"] == "aborted" and doc["processes"]["leader"]["exit"] == {"signal": "SIGKILL"}, doc
    assert doc["processes"]["boat3"]["stopped_by_fleet_up"], doc
    assert not (out / "metrics.json").exists()
    assert processes_mentioning(str(out)) == []
