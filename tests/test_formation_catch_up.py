"""A daemon that starts late catches up with the live formation commands it missed
(``config.formation_catch_up``, ``BoatDaemon._ask_the_fleet`` / ``_catch_up``).

The rule on answers (pure), then two real daemons' controllers over a real Zenoh bus on 127.0.0.1: boat 2's
daemon took a live ``assign: auto`` command, boat 3's daemon starts afterwards from the fleet file and ends
with the same formation (schedule, epoch, assignment) as boat 2's. No autopilot: neither daemon is run, only
their bus and controller, as their loops drive them.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from usvctl.adapters.zenoh_bus import Bus
from usvctl.config import load_scenario
from usvctl.config.formation_catch_up import catch_up_commands, fleet_formation
from usvctl.core.formation import ShapeChange
from usvctl.service.daemon import BoatDaemon
from loopback_fleet import loopback_fleet
from waiting import remaining

from test_plan import ROOT

SEED6 = ROOT / "config" / "fleets" / "seed-6.yaml"
START = 1000.0
FILE = [ShapeChange(0.0, "rectangle", 0.0, "slots"), ShapeChange(30.0, "triangle", 40.0, "slots")]


def answer(epoch: int, *entries) -> dict:
    """A daemon's formation answer (fleet times) with the file's two entries, then ``entries``."""
    sched = [{"at": START + c.at, "shape": c.shape, "over": c.over, "profile": c.profile} for c in FILE]
    return {"epoch": epoch, "start": START, "schedule": sched + [dict(e) for e in entries]}


LIVE = {"at": START + 50.0, "shape": "rectangle", "over": 25.0, "profile": "slots"}


def test_the_commands_missed_are_replayed_in_order():
    assign = {"at": START + 20.0, "shape": "triangle", "over": 33.0, "profile": "slots", "assign": "auto",
              "takes": {"3": 6, "6": 3}}
    doc = answer(2)
    doc["schedule"] = doc["schedule"][:1] + [assign, LIVE]   # the file's triangle at 30 replaced by the command at 20
    cmds, boats = catch_up_commands({2: doc, 4: doc}, 0, FILE, START)
    assert boats == [2, 4]
    assert cmds == [{"shape": "triangle", "at": START + 20.0, "over": 33.0, "profile": "slots", "epoch": 2,
                     "assign": "auto"},
                    {"shape": "rectangle", "at": START + 50.0, "over": 25.0, "profile": "slots", "epoch": 2}]


def test_nothing_to_do_when_the_fleet_is_not_newer():
    assert catch_up_commands({2: answer(0), 3: answer(0)}, 0, FILE, START) == ([], [])
    assert catch_up_commands({2: answer(3, LIVE)}, 3, FILE, START) == ([], [])
    assert catch_up_commands({}, 0, FILE, START) == ([], [])


def test_most_boats_win_then_the_newer_epoch_then_the_lowest_id():
    other = dict(LIVE, shape="triangle")
    # two boats against one that claims a newer epoch: the two win
    epoch, entries, boats = fleet_formation({2: answer(4, LIVE), 3: answer(9, other), 5: answer(4, LIVE)})
    assert (epoch, boats, entries[-1][1]) == (4, [2, 5], "rectangle")
    # one against one: the newer epoch
    assert fleet_formation({2: answer(4, LIVE), 3: answer(9, other)})[:1] == (9,)
    # same epoch, one each: the lowest boat id's
    assert fleet_formation({5: answer(4, LIVE), 3: answer(4, other)})[2] == [3]


@pytest.mark.parametrize("bad", [
    None, [], "rectangle", {"epoch": 1}, {"epoch": "x", "schedule": []}, {"epoch": 1, "schedule": []},
    {"epoch": 1, "schedule": [{"at": START, "shape": "rectangle", "over": "auto", "profile": "slots"}]},
    {"epoch": 1, "schedule": [{"at": -5.0, "shape": "rectangle", "over": 0.0, "profile": "slots"}]},
    {"epoch": 1, "schedule": [{"at": START, "shape": "", "over": 0.0, "profile": "slots"}]},
    {"epoch": 1, "schedule": [{"at": START, "shape": "rectangle", "over": math.nan, "profile": "slots"}]},
    {"epoch": 1, "schedule": [{"at": START, "shape": "rectangle", "over": 0.0, "profile": "sideways"}]},
    {"epoch": 1, "schedule": ["rectangle"]},
])
def test_answers_that_are_not_a_formation_are_left_out(bad):
    assert fleet_formation({2: bad}) is None
    epoch, _, boats = fleet_formation({2: bad, 3: answer(1, LIVE)})
    assert (epoch, boats) == (1, [3])


@pytest.fixture
def fleet(tmp_path):
    return loopback_fleet(SEED6, tmp_path)


def _bus(daemon: BoatDaemon) -> Bus:
    return Bus(daemon.bus_cfg, daemon.boat.id, daemon.members, daemon.hulls)


def test_a_restarted_daemon_flies_the_live_formation_it_missed(fleet):
    running = BoatDaemon(load_scenario(fleet), 2)
    t0 = running.start
    running.controller.command({"shape": "triangle", "at": t0 + 20.0, "over": 30.0, "profile": "slots",
                                "assign": "auto", "epoch": 1})
    want = running.controller.formation_doc()
    assert want["epoch"] == 1 and want["schedule"][1]["takes"] == {"2": 2, "3": 6, "4": 4, "5": 5, "6": 3}
    late = BoatDaemon(load_scenario(fleet), 3)
    assert late.controller.formation_doc() != want
    stop = threading.Event()
    with _bus(running) as a, _bus(late) as b:
        running.bus, late.bus = a, b
        a.serve_formation(running.controller.formation_doc)
        b.serve_formation(late.controller.formation_doc)

        def answer_queries():        # boat 2's control loop, as far as the bus is concerned
            while not stop.wait(0.01):
                a.poll()

        thread = threading.Thread(target=answer_queries, daemon=True)
        thread.start()
        try:
            deadline = time.monotonic() + min(30.0, remaining())
            while late._caught_up.empty() and time.monotonic() < deadline:
                late._ask_the_fleet()
            late._bus_io()
        finally:
            stop.set()
            thread.join(timeout=5)
    got = late.controller.formation_doc()
    assert got == want
    m = late.controller.formation.member(3, 25.0)
    assert (m.law, m.neighbours) == ("lpsi", (1,))   # boat 3 in boat 6's place, l-psi to the leader
    # a command the fleet refuses to this daemon (a shape its file does not have) changes nothing
    late.controller.epoch = 0
    bad = dict(want, epoch=7)
    bad["schedule"] = want["schedule"] + [{"at": t0 + 80.0, "shape": "hexagon", "over": 5.0, "profile": "slots"}]
    before = list(late.controller.formation.schedule)
    late._catch_up({2: bad, 4: bad})
    assert late.controller.formation.schedule == before and late.controller.epoch == 0

