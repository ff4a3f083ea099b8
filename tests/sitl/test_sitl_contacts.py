"""Hull contacts in usv-sitl (sitl.contacts): one event per contact, the right pair and depth, none for a
near miss, hysteresis; announced by STATUSTEXT from both boats, counted, logged, written next to the trace.

Two disarmed boats coast (linear drag, m11 / d11 = 2.9 s) from 8 m apart at 2 m/s toward each other: each
would coast 5.7 m, so they cross and part again, beyond the release distance; on parallel tracks 2 r + 0.2 m
apart they never touch."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import yaml
from pymavlink import mavutil

from sitl.contacts import HYSTERESIS, ContactDetector, contacts_path
from sitl.fleet_file import FleetError, fleet_from_dict
from sitl.mav import mavlink as m
from sitl.sim import Options, Simulator
from sitl_helpers import REPO, Gcs, Sitl, free_base_port, run_sitl
from waiting import wait_for

R = 0.75


def head_on(lateral: float, hull_radius: float | None = R) -> dict:
    doc = {"boats": [{"id": 2, "initial": {"x": 0.0, "y": 0.0, "heading_deg": 0.0, "u": 2.0}},
                     {"id": 5, "initial": {"x": 8.0, "y": lateral, "heading_deg": 180.0, "u": 2.0}},
                     {"id": 7, "initial": {"x": 0.0, "y": 40.0, "heading_deg": 90.0}}]}   # far away, still
    if hull_radius is not None:
        doc["safety"] = {"hull_radius": hull_radius}
    return doc


def fly(tmp_path, doc: dict, seconds: float = 12.0, **opts) -> Simulator:
    """The simulator object on real loopback sockets (no client), ticked for ``seconds`` of simulated time."""
    sim = Simulator(fleet_from_dict(doc, "head-on.yaml"), Options(base_port=free_base_port(3),
                                                                 tlog_dir=str(tmp_path / "tlog"),
                                                                 trace_path=str(tmp_path / "trace.csv"), **opts))
    sim.open()
    try:
        for _ in range(int(round(seconds / sim.dt))):
            sim.tick()
    finally:
        sim.close()
    return sim


def statustexts(path) -> list[tuple[int, str]]:
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (msg := log.recv_match(type="STATUSTEXT")) is not None:
        out.append((msg.severity, msg.text))
    return out


def test_two_boats_driven_into_each_other_make_exactly_one_contact(tmp_path):
    sim = fly(tmp_path, head_on(0.0))
    assert sim.contacts.count == 1 and sim.counters["contacts"] == 1 and not sim.contacts.open
    rows = list(csv.DictReader(contacts_path(tmp_path / "trace.csv").open()))
    assert len(rows) == 1, rows
    c = rows[0]
    assert (int(c["boat_a"]), int(c["boat_b"])) == (2, 5)
    assert float(c["min_distance_m"]) < 0.1 < 2 * R        # a head-on crossing: the centres nearly meet
    start, t_min, end = float(c["start_s"]), float(c["min_at_s"]), float(c["end_s"])
    assert 0 < start < t_min < end
    # against the truth trace: the contact spans exactly the rows closer than 2 r (entry) ... 2.2 r (exit)
    table = np.loadtxt(tmp_path / "trace.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "trace.csv").read_text().splitlines()[0].split(",")
    col = {n: k for k, n in enumerate(header)}
    d = np.hypot(table[:, col["x_2"]] - table[:, col["x_5"]], table[:, col["y_2"]] - table[:, col["y_5"]])
    t = table[:, 0]
    assert t[np.argmax(d < 2 * R)] == pytest.approx(start, abs=1e-6)
    assert d.min() == pytest.approx(float(c["min_distance_m"]), abs=1e-4)
    after = (t > t_min) & (d > 2 * R * (1 + HYSTERESIS))
    assert t[np.argmax(after)] == pytest.approx(end, abs=1e-6)
    # both vehicles said it, as a WARNING, and said when it was over
    for me, other in (("vessel1", 5), ("vessel2", 2)):
        texts = statustexts(tmp_path / "tlog" / f"{me}.tlog")
        assert [s for s, _ in texts] == [m.MAV_SEVERITY_WARNING, m.MAV_SEVERITY_INFO], texts
        assert texts[0][1].startswith(f"Hull contact with boat {other}"), texts
    assert statustexts(tmp_path / "tlog" / "vessel3.tlog") == []


def test_boats_that_pass_at_two_radii_and_a_margin_make_none(tmp_path):
    sim = fly(tmp_path, head_on(2 * R + 0.2))
    assert sim.contacts.count == 0 and sim.counters["contacts"] == 0
    assert list(csv.DictReader(contacts_path(tmp_path / "trace.csv").open())) == []
    # ... and the same pass is a contact for a fatter hull: the radius is the fleet file's, or the flag's
    assert fly(tmp_path, head_on(2 * R + 0.2, hull_radius=R + 0.2)).contacts.count == 1
    assert fly(tmp_path, head_on(2 * R + 0.2), hull_radius=R + 0.2).contacts.count == 1


def test_default_hull_radius_and_its_checks():
    assert fleet_from_dict(head_on(0.0, hull_radius=None)).hull_radius == R
    assert fleet_from_dict(head_on(0.0, hull_radius=1.5)).hull_radius == 1.5
    with pytest.raises(FleetError, match="safety.hull_radius"):
        fleet_from_dict(head_on(0.0, hull_radius=-1.0))
    # a usvctl fleet file (the scenario path of sitl.fleet_file) gives its safety section too
    seed6 = yaml.safe_load((REPO / "config" / "fleets" / "seed-6.yaml").read_text())
    assert fleet_from_dict(seed6).hull_radius == R
    assert fleet_from_dict({**seed6, "safety": {"hull_radius": 1.1}}).hull_radius == 1.1
    p = run_sitl("--vessels", "2", "--hull-radius", "0")
    assert p.returncode == 2 and "--hull-radius" in p.stderr, p.stderr


def test_hysteresis_one_scrape_is_one_event():
    det = ContactDetector([1, 2, 3], R)
    far = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 50.0]])
    touch, release = 2 * R, 2 * R * (1 + HYSTERESIS)
    events = []
    # boat 2 scrapes along boat 1 between just inside 2 r and just short of the release distance
    for k, gap in enumerate([3.0, touch - 0.01, touch + 0.05, touch - 0.02, release - 0.01, touch - 0.3, touch + 0.1]):
        pos = far.copy()
        pos[1] = [gap, 0.0]
        events.append(det.update(0.1 * k, pos))
    started = [c for s, _ in events for c in s]
    ended = [c for _, e in events for c in e]
    assert len(started) == 1 and ended == [] and det.count == 1
    c = started[0]
    assert (c.a, c.b, c.start_s) == (1, 2, pytest.approx(0.1))
    assert c.min_distance_m == pytest.approx(touch - 0.3) and c.min_at_s == pytest.approx(0.5)
    # beyond the release distance it ends; coming back is a second contact
    pos = far.copy()
    pos[1] = [release + 0.01, 0.0]
    _, ended = det.update(1.0, pos)
    assert ended == [c] and c.end_s == 1.0
    pos[1] = [touch - 0.01, 0.0]
    started, _ = det.update(1.1, pos)
    assert len(started) == 1 and det.count == 2


def test_pairwise_distances_match_a_loop():
    rng = np.random.default_rng(3)
    ids = list(range(1, 31))
    pos = rng.uniform(-20, 20, (30, 2))
    det = ContactDetector(ids, R)
    d = det.distances(pos)
    k = 0
    for i in range(30):
        for j in range(i + 1, 30):
            assert d[k] == pytest.approx(np.hypot(*(pos[i] - pos[j])))
            assert det._pair_index((i, j)) == k
            k += 1
    started, _ = det.update(0.0, pos)
    assert {(c.a, c.b) for c in started} == {(ids[i], ids[j]) for i in range(30) for j in range(i + 1, 30)
                                             if np.hypot(*(pos[i] - pos[j])) < 2 * R}


def test_statustext_reaches_a_ground_station_over_tcp(tmp_path):
    """usv-sitl as a process, lockstep: a pymavlink client on boat 5 gets the WARNING, the counters count it, and
``--contacts`` gets the contact still in progress at exit."""
    fleet = tmp_path / "head-on.yaml"
    fleet.write_text(yaml.safe_dump(head_on(0.0)))
    with Sitl("--fleet", str(fleet), "--contacts", str(tmp_path / "c.csv"), n_vessels=3) as sim:
        gcs = Gcs(sim.ports[1], target=2)
        try:
            wait_for(lambda: sim.stats().get("clients_now", 0) >= 1, "the SITL to accept the client")
            texts = []

            def warned():
                sim.step(10)
                texts.extend(msg for msg in gcs.drain() if msg.get_type() == "STATUSTEXT")
                return texts
            wait_for(warned, "a STATUSTEXT from boat 5", 0.0)
            assert texts[0].severity == m.MAV_SEVERITY_WARNING and texts[0].get_srcSystem() == 2
            assert texts[0].text.startswith("Hull contact with boat 2"), texts[0].text
            assert sim.stats()["contacts"] == 1
        finally:
            gcs.close()
    # quit while the hulls still touch: the contact is written at exit, open (no end)
    rows = list(csv.DictReader((tmp_path / "c.csv").open()))
    assert [(r["boat_a"], r["boat_b"], r["end_s"]) for r in rows] == [("2", "5", "")], rows
