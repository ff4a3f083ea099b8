"""run.mcap, read back with mcap's own reader: every run folder (`usvctl sim`, `usvctl evaluate`, `usvctl fleet up`)
has one, with a topic per boat per kind (pose, desired, errors, failsafe), each channel JSON with its jsonschema
schema (every message valid against it), one message per trace row, the poses equal to trace.csv's (bit for
bit: both are written with the shortest exact decimal), log times the fleet's start plus the row's time, the
desired slot where the law's desired values put the boat (its point p, d ahead of the slot along the boat's
heading, at l and psi from its neighbour, or at l1 and l2 on its side of its two), and the lat / lon
``core.frames``' own.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from usvctl.config import load_scenario
from usvctl.core.frames import geodetic_from_local
from usvctl.offline import report
from usvctl.offline.sim import simulate
from usvctl.offline.trace import read_trace
from usvctl.core.laws import ll_side

from waiting import remaining

ROOT = Path(__file__).resolve().parents[1]
FLEET3 = ROOT / "tests" / "view" / "fleet-3.yaml"
KINDS = {"virtual": ["pose"], "lpsi": ["pose", "desired", "errors", "failsafe"],
         "ll": ["pose", "desired", "errors", "failsafe"], "track": ["pose", "desired", "errors", "failsafe"]}


def read_mcap(path: Path) -> tuple[dict, dict]:
    """({topic: (schema name, schema encoding, schema dict, message encoding)}, {topic: [(log, publish, doc)]})."""
    channels, messages = {}, {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        for ch in summary.channels.values():
            sch = summary.schemas[ch.schema_id]
            channels[ch.topic] = (sch.name, sch.encoding, json.loads(sch.data), ch.message_encoding)
            messages[ch.topic] = []
        for _sch, ch, msg in reader.iter_messages(log_time_order=False):
            messages[ch.topic].append((msg.log_time, msg.publish_time, json.loads(msg.data)))
        assert summary.statistics.message_count == sum(len(v) for v in messages.values())
    return channels, messages


def check_run_folder(out: Path) -> tuple[dict, dict]:
    """The run.mcap of a run folder against its trace.csv and resolved file; returns (channels, messages)."""
    sc = load_scenario(out / "scenario.resolved.yaml")
    header, table = read_trace(out / "trace.csv")
    col = {n: i for i, n in enumerate(header)}
    channels, messages = read_mcap(out / "run.mcap")
    want = {f"/boat/{b.id}/{k}" for b in sc.boats for k in KINDS[b.law]}
    assert set(channels) == want
    base = float(sc.raw["start"]) if "start" in sc.raw else 0.0
    for name, (sname, senc, schema, menc) in channels.items():
        assert senc == "jsonschema" and menc == "json" and sname.startswith("usvctl.")
        jsonschema.Draft7Validator.check_schema(schema)
        validator = jsonschema.Draft7Validator(schema)
        rows = messages[name]
        assert len(rows) == len(table), (name, len(rows), len(table))
        for k, (log, pub, doc) in enumerate(rows):
            validator.validate(doc)
            assert log == pub == int(round(base * 1e9)) + int(round(table[k, col["t"]] * 1e9))
            assert doc["t"] == table[k, col["t"]]
    for b in sc.boats:
        poses = messages[f"/boat/{b.id}/pose"]
        for k, (_, _, doc) in enumerate(poses):
            assert (doc["x"], doc["y"], doc["heading"]) == (table[k, col[f"x_{b.id}"]], table[k, col[f"y_{b.id}"]],
                                                            table[k, col[f"theta_{b.id}"]])
        for k in (0, len(poses) // 2, len(poses) - 1):
            doc = poses[k][2]
            lat, lon, _ = geodetic_from_local(doc["x"], doc["y"], 0.0, tuple(sc.origin))
            assert doc["latitude"] == pytest.approx(lat, abs=1e-9) and doc["longitude"] == pytest.approx(lon, abs=1e-9)
    members = sc.formation.members
    for b in sc.boats:
        if b.law not in ("lpsi", "ll"):
            continue
        slots = messages[f"/boat/{b.id}/desired"]
        m = members[b.id]
        for k, (_, _, doc) in enumerate(slots):
            assert doc["x"] is not None and doc["y"] is not None    # these fleets' geometries always have a slot
            want1, want2 = sc.formation.desired(b.id, float(table[k, col["t"]]))
            assert (doc["want1"], doc["want2"]) == pytest.approx((want1.value, want2.value), abs=1e-12)
            th = table[k, col[f"theta_{b.id}"]]
            px, py = doc["x"] + m.d * math.cos(th), doc["y"] + m.d * math.sin(th)     # the slot's point p
            nb = [(table[k, col[f"x_{j}"]], table[k, col[f"y_{j}"]], table[k, col[f"theta_{j}"]]) for j in m.neighbours]
            if m.law == "lpsi":
                (jx, jy, jth), = nb
                assert math.hypot(px - jx, py - jy) == pytest.approx(want1.value, abs=1e-9)
                assert math.remainder(math.atan2(py - jy, px - jx) - jth - want2.value, math.tau) == \
                    pytest.approx(0.0, abs=1e-9)
            else:
                (ax, ay, _), (cx, cy, _) = nb
                assert math.hypot(px - ax, py - ay) == pytest.approx(want1.value, abs=1e-9)
                assert math.hypot(px - cx, py - cy) == pytest.approx(want2.value, abs=1e-9)
                assert ll_side(px, py, ax, ay, cx, cy) == m.side
    return channels, messages


def test_sim_run_folder_has_run_mcap(tmp_path):
    out = tmp_path / "sim"
    p = subprocess.run([sys.executable, "-m", "usvctl", "sim", str(FLEET3), "--duration", "20", "--out", str(out),
                        "--no-figures", "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=remaining())
    assert p.returncode == 0, p.stderr
    channels, messages = check_run_folder(out)
    sc = load_scenario(out / "scenario.resolved.yaml")
    first = messages["/boat/2/pose"][0][0]
    assert first == int(round(float(sc.raw["start"]) * 1e9))          # the fleet's start: t = 0
    # the followers' errors are the run's (metrics.json's final errors), no failsafe throughout
    metrics = json.loads((out / "metrics.json").read_text())["boats"]
    for b in (2, 3):
        last = messages[f"/boat/{b}/errors"][-1][2]
        assert [last["e1"], last["e2"]] == pytest.approx(metrics[str(b)]["final_errors"], abs=1e-12)
        assert {d["mode"] for _, _, d in messages[f"/boat/{b}/failsafe"]} == {"none"}
        want = [d for _, _, d in messages[f"/boat/{b}/desired"]][-1]
        assert want["want1"] == pytest.approx(6.4031 if b == 2 else 5.0990)
        last = messages[f"/boat/{b}/pose"][-1][2]   # converged: the boat sits near its slot
        assert math.hypot(last["x"] - want["x"], last["y"] - want["y"]) < 0.5


def test_evaluate_run_folder_has_run_mcap(tmp_path):
    sim = tmp_path / "sim"
    subprocess.run([sys.executable, "-m", "usvctl", "sim", str(FLEET3), "--duration", "15", "--out", str(sim),
                    "--no-figures", "--quiet"], cwd=ROOT, check=True, capture_output=True, timeout=remaining())
    start = float(load_scenario(FLEET3).raw["start"])
    out = tmp_path / "evaluated"
    p = subprocess.run([sys.executable, "-m", "usvctl", "evaluate", str(FLEET3), "--trace", str(sim / "trace.csv"),
                        "--epoch", repr(start), "--out", str(out), "--no-figures"], cwd=ROOT, capture_output=True,
                       text=True, timeout=remaining())
    assert p.returncode in (0, 1), p.stderr      # 1: not converged in 15 s, still a run folder
    check_run_folder(out)


def test_a_run_without_a_start_is_timed_from_zero(tmp_path):
    sc = load_scenario(ROOT / "config" / "scenarios" / "seed-4.2-ll-line.yaml")
    assert "start" not in sc.raw
    sc.duration = 3.0
    report.write_run(simulate(sc), tmp_path, figures=False)
    _, messages = check_run_folder(tmp_path)
    header, table = read_trace(tmp_path / "trace.csv")
    for rows in messages.values():
        assert [log for log, _, _ in rows] == [int(round(t * 1e9)) for t in table[:, 0]]


@pytest.mark.timeout(300)
def test_fleet_up_run_folder_has_run_mcap(tmp_path):
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "usvctl", "fleet", "up", str(FLEET3), "--out", str(out),
                        "--duration", "8", "--speedup", "2", "--no-figures"], cwd=ROOT, capture_output=True,
                       text=True, timeout=remaining())
    assert (out / "run.mcap").is_file(), p.stdout + p.stderr[-3000:]
    channels, messages = check_run_folder(out)
    assert len(messages["/boat/3/pose"]) > 10
