"""Faults in ``usvctl sim`` (the scenario's ``faults:``): a boat taken off the bus, and the followers'
failsafes (``usvctl.core.controller.Failsafe``) doing in the simulator what they do on the water.

The timings follow from the fleet's thresholds, on the 20 Hz tick grid (0.05 s): seed-6 has
stale_after_s = 0.5, lost_after_s = 3 and neighbour_timeout_s = 1. A boat silent from t0 (its last state
at t0 - 0.05) is fresh while its age is <= 0.5 s, i.e. up to the tick t0 + 0.45; stale from t0 + 0.5,
which starts the timeout; usable while now - (t0 + 0.5) <= 1, i.e. up to t0 + 1.5; so its l-l followers
fall back from the tick t0 + 1.55, and are back to "none" at the first tick it publishes again. A killed
daemon's token goes at once: lost at t0, fallback from t0.

These runs fly the frozen-geometry fallback (``daemon: {reattach: false}``); re-attachment, the daemons'
default, is tested in tests/test_reattach.py and tests/test_safety_scenarios.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import scenario_from_dict
from usvctl.offline.sim import RC_OVERRIDE_TIME_S, simulate

FLEET = Path(__file__).resolve().parents[1] / "config" / "fleets" / "seed-6.yaml"
T0, DURATION = 40.0, 5.0


def _run(faults, duration: float = 60.0):
    data = yaml.safe_load(FLEET.read_text())
    data["duration"] = duration
    data["daemon"]["reattach"] = False
    if faults:
        data["faults"] = faults
    return simulate(scenario_from_dict(data, "seed-6 with faults"))


@pytest.fixture(scope="module")
def clean():
    return _run([])


def _modes(res, boat: int) -> np.ndarray:
    return np.array(res.boats[boat].modes)


def _first(res, boat: int, mode: str, after: float = 0.0) -> float:
    t, m = res.t, _modes(res, boat)
    return float(t[np.argmax((m == mode) & (t >= after - 1e-9))])


def test_a_silent_boat_sends_its_l_l_followers_to_fallback_and_back(clean):
    res = _run([{"boat": 3, "at": T0, "kind": "silent", "duration": DURATION}])
    t = res.t
    for boat in (5, 6):        # l-l on boats 3 and 4 / 3 and 5
        m = _modes(res, boat)
        assert set(m[t < T0 + 1.55 - 1e-9]) == {"none"}, boat
        assert _first(res, boat, "fallback_lpsi") == pytest.approx(T0 + 1.55)
        during = m[(t >= T0 + 1.55 - 1e-9) & (t < T0 + DURATION - 1e-9)]
        assert set(during) == {"fallback_lpsi"}, (boat, set(during))
        assert set(m[t >= T0 + DURATION - 1e-9]) == {"none"}, boat
    for boat in (2, 3, 4):     # the silent boat flies on; the others never needed boat 3
        assert set(_modes(res, boat)) == {"none"}, boat
    # before the fault the run is the clean one, bit for bit (same code path, same arithmetic)
    before = t < T0 - 1e-9
    np.testing.assert_array_equal(res.states[before], clean.states[before])
    # and the fallback really changed what the followers did
    k = res.column(6)
    assert np.max(np.abs(res.states[:, k, :2] - clean.states[:, k, :2])) > 1e-3


def test_a_killed_daemon_is_lost_at_once_and_its_boat_goes_neutral(clean):
    res = _run([{"boat": 3, "at": T0, "kind": "killed"}])
    t = res.t
    for boat in (5, 6):
        assert _first(res, boat, "fallback_lpsi") == pytest.approx(T0)
    k = res.column(3)
    assert set(_modes(res, 3)[t >= T0 - 1e-9]) == {"killed"}
    # the autopilot holds the last override for RC_OVERRIDE_TIME_S, then the thrusters are neutral: F = T = 0
    hold = (t > T0 + 0.05) & (t < T0 + RC_OVERRIDE_TIME_S - 0.05)
    assert np.all(res.F[hold, k] == res.F[np.argmax(t >= T0 - 1e-9), k])
    after = t > T0 + RC_OVERRIDE_TIME_S + 0.05
    assert np.all(res.F[after, k] == 0.0) and np.all(res.T[after, k] == 0.0)
    # with no thrust, surge decays as u' = -(d11/m11) u + (m22/m11) v r (seed Eq. 1): well below its speed
    u = res.states[:, k, 3]
    i0, i1 = np.argmax(after), len(t) - 1
    assert u[i1] < 0.1 * u[i0], (u[i0], u[i1])


def test_faults_are_validated_and_need_zoh():
    data = yaml.safe_load(FLEET.read_text())
    data["faults"] = [{"boat": 9, "at": 1.0, "kind": "silent"}]
    with pytest.raises(ValueError, match=r"faults\[0\].boat"):
        scenario_from_dict(data, "f")
    data["faults"] = [{"boat": 3, "at": 1.0, "kind": "unplugged"}]
    with pytest.raises(ValueError, match=r"faults\[0\].kind"):
        scenario_from_dict(data, "f")
    data["faults"] = [{"boat": 3, "at": 1.0, "kind": "silent"}]
    sc = scenario_from_dict(data, "f")
    with pytest.raises(ValueError, match="zoh"):
        simulate(sc, evaluation="continuous")
