"""A running daemon under both floods at once (issue 10, item 5; the long run is benchmarks/fuzz_daemon.py): real
``usvctl run`` process, MAVLink over TCP and Zenoh on 127.0.0.1, driven by daemon_fuzzer.py (its docstring says
how, and what the reference counts are). Every MAVLink item and every Zenoh payload is counted exactly once, the
daemon keeps publishing its status throughout, and with sound data again it flies its own law with no operator
action. No wall-clock bound: the waits are for events, under the test's overall timeout.
"""

from __future__ import annotations

import math
import random

import pytest

import daemon_fuzzer as fuzzer
from usvctl.core.state_codec import NeighbourState, encode

N_FRAMES, N_PAYLOADS = 3000, 1000


@pytest.mark.timeout(300)
def test_every_mutant_is_counted_once_and_the_daemon_flies_on(tmp_path):
    res = fuzzer.run(tmp_path, N_FRAMES, N_PAYLOADS, seed=3)   # the exact counts are asserted inside
    assert sum(res.frames.values()) == N_FRAMES and sum(res.payloads.values()) == N_PAYLOADS
    assert set(res.frames) == set(fuzzer.mavfuzz.CLASSES) - {"burst"}
    state = encode(NeighbourState(1, 0, 5, 100.0, 1.0, 2.0, 0.1, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, True),
                   fuzzer.codecfuzz.TAG)
    classes = {c for c, _, _ in fuzzer.codecfuzz.mutants(state, fuzzer.codecfuzz.decode(state, fuzzer.codecfuzz.TAG),
                                                         random.Random(0))}
    assert set(res.payloads) == classes
    # the mutants reached every way of being counted
    assert all(res.ref[k] > 0 for k in fuzzer.MAV_COUNTERS), res.ref
    bus = res.status["bus"]
    assert all(bus[k] > 0 for k in fuzzer.BUS_COUNTERS), bus
    assert res.status["autopilot"]["implausible"] > 0 and res.status["autopilot"]["other_component"] > 0
    # it never went quiet: statuses all along the flood (one a second), and it flew
    assert res.statuses >= res.wall_s - 2 and res.before["mode"] == "running"
    # and after it: its own law, a finite estimate of the water
    after = res.after
    assert after["mode"] == "running" and after["failsafe"] == "none", after
    assert all(math.isfinite(v) for v in after["water"]["current"] + after["water"]["force"]), after["water"]
