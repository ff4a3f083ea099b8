"""The pure neighbour table (usvctl.core.neighbours) at function level, with no bus and no clock.

Everything is driven by the ``now`` the test passes, so the boundaries of fresh / stale / lost, the sequence
gap count, the ordering by stamp, the fresh start after a token goes and the acceleration estimate are
checked exactly, against formulas written here from the module's documented contract.
"""

from __future__ import annotations

import math

import pytest

from usvctl.core.neighbours import FRESH, LOST, MIN_ESTIMATE_DT_S, STALE, NeighbourTable, freshness
from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

TAG = fleet_tag("test")
STALE_S, LOST_S, TAU = 0.5, 3.0, 0.1


def state(boat=2, seq=0, stamp=100.0, *, x=0.0, y=0.0, theta=0.0, vx=1.0, vy=0.0, omega=0.0,
          ax=0.0, ay=0.0, alpha=0.0, accel=True) -> NeighbourState:
    return NeighbourState(boat, 0, seq, stamp, x, y, theta, vx, vy, omega, ax, ay, alpha, accel)


def table(ids=(2, 3), tau=TAU) -> NeighbourTable:
    t = NeighbourTable(ids, TAG, stale_after_s=STALE_S, lost_after_s=LOST_S, accel_filter_s=tau)
    for n in ids:
        t.on_alive(n, True)
    return t


# ---- freshness ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("age, alive, want", [
    (None, True, LOST), (0.0, False, LOST), (0.0, True, FRESH),
    (STALE_S, True, FRESH), (math.nextafter(STALE_S, 1.0), True, STALE),
    (LOST_S, True, STALE), (math.nextafter(LOST_S, 4.0), True, LOST),
    (-STALE_S, True, FRESH), (-1.0, True, STALE), (-4.0, True, LOST),     # a clock ahead: |age|
    (math.nan, True, LOST), (math.inf, True, LOST),
])
def test_freshness_boundaries(age, alive, want):
    assert freshness(age, alive, STALE_S, LOST_S) == want


def test_a_neighbour_is_fresh_then_stale_then_lost_as_now_advances():
    t = table()
    assert t.neighbour(2, 100.0) == (None, LOST)                 # never heard
    assert t.on_state(state(stamp=100.0))
    assert t.neighbour(2, 100.0 + STALE_S)[1] == FRESH
    assert t.neighbour(2, 100.0 + 1.0)[1] == STALE
    assert t.neighbour(2, 100.0 + LOST_S + 0.01) == (None, LOST)
    assert t.last_state(2).stamp == 100.0                         # kept, even when lost


def test_status_is_the_freshness_and_the_age_of_the_newest_state_without_extrapolating():
    t = table()
    assert t.status(2, 100.0) == (LOST, None)                           # never heard
    assert t.on_state(state(stamp=100.0, vx=3.0, ax=2.0))
    for now, want in ((100.0, FRESH), (100.0 + STALE_S, FRESH), (101.0, STALE), (100.0 + LOST_S + 0.01, LOST)):
        assert t.status(2, now) == (want, now - 100.0)
        assert t.status(2, now)[0] == t.neighbour(2, now)[1]
    t.on_alive(2, False)
    assert t.status(2, 100.0) == (LOST, 0.0)                            # heard, token gone
    assert t.last_state(2).stamp == 100.0 and t.last_state(2).x == 0.0  # the newest state left as it came
    with pytest.raises(KeyError):
        t.status(9, 100.0)


def test_a_state_without_its_token_is_lost():
    t = table()
    assert t.on_state(state(stamp=100.0))
    t.on_alive(2, False)
    assert t.neighbour(2, 100.0) == (None, LOST)
    assert t.counters["liveliness_events"] == 3                   # two tokens in table(), one withdrawn


def test_the_view_is_the_state_extrapolated_under_constant_acceleration():
    t = table()
    s = state(stamp=100.0, x=1.0, y=2.0, theta=3.1, vx=0.5, vy=-0.25, omega=0.2, ax=0.1, ay=0.2, alpha=0.3)
    assert t.on_state(s)
    dt = 0.4
    view, status = t.neighbour(2, 100.0 + dt)
    assert status == FRESH and view.stamp == 100.0 + dt
    assert view.x == pytest.approx(1.0 + 0.5 * dt + 0.1 * dt * dt / 2, abs=1e-12)
    assert view.y == pytest.approx(2.0 - 0.25 * dt + 0.2 * dt * dt / 2, abs=1e-12)
    theta = 3.1 + 0.2 * dt + 0.3 * dt * dt / 2                   # 3.204 > pi: wrapped
    assert view.theta == pytest.approx(theta - 2 * math.pi, abs=1e-12)
    assert (view.vx, view.vy, view.omega) == pytest.approx((0.5 + 0.1 * dt, -0.25 + 0.2 * dt, 0.2 + 0.3 * dt))
    assert t.views(100.0 + dt) == {2: (view, FRESH), 3: (None, LOST)}


def test_an_untracked_boat_is_a_key_error_and_its_states_are_dropped_as_foreign():
    t = table()
    with pytest.raises(KeyError):
        t.neighbour(9, 0.0)
    assert not t.on_state(state(boat=9))
    assert t.counters["dropped_foreign"] == 1 and "not a neighbour" in t.last_drop
    t.on_alive(9, True)                                           # a token of a stranger changes nothing
    assert t.counters["liveliness_events"] == 2


# ---- ordering and sequence -----------------------------------------------------------------------------
def test_older_and_repeated_stamps_are_dropped_and_leave_the_newest():
    t = table()
    assert t.on_state(state(seq=0, stamp=100.0, x=1.0))
    assert not t.on_state(state(seq=1, stamp=100.0, x=2.0))       # repeated
    assert not t.on_state(state(seq=2, stamp=99.0, x=3.0))        # reordered, older
    assert t.counters["dropped_old"] == 2 and t.counters["received"] == 1
    assert "not newer" in t.last_drop and t.last_state(2).x == 1.0


@pytest.mark.parametrize("seqs, gaps", [
    ((1, 2, 3), 0), ((1, 2, 5), 2), ((1, 10), 8),
    ((10, 3, 4), 0),                                  # backward: a restart or a reorder, not a loss
    ((0xFFFFFFFF, 0), 0), ((0xFFFFFFFE, 1), 2),       # wrap-around of the u32
])
def test_sequence_gaps_count_the_states_missed(seqs, gaps):
    t = table()
    for i, seq in enumerate(seqs):
        t.on_state(state(seq=seq, stamp=100.0 + 0.1 * i))
    assert t.counters["seq_gaps"] == gaps


def test_after_its_token_goes_a_neighbour_starts_afresh():
    """A restarted daemon may restart its sequence and its clock: the next state is taken whatever its stamp
    and seq, and no gap is counted across the restart."""
    t = table()
    assert t.on_state(state(seq=500, stamp=100.0))
    t.on_alive(2, False)
    t.on_alive(2, True)
    assert t.on_state(state(seq=0, stamp=50.0, x=7.0))
    assert t.last_state(2).x == 7.0 and t.counters["seq_gaps"] == 0
    assert not t.on_state(state(seq=1, stamp=49.0))               # ordered again from there
    assert t.on_state(state(seq=3, stamp=50.1))
    assert t.counters["seq_gaps"] == 1


# ---- acceleration estimate -------------------------------------------------------------------------------
def test_an_estimated_acceleration_is_the_low_passed_difference_of_velocities():
    t = table()
    dt = 0.05
    vxs = (1.0, 1.1, 1.3)                                         # raw differences 2 and 4 m/s^2
    for i, vx in enumerate(vxs):
        assert t.on_state(state(seq=i, stamp=100.0 + dt * i, vx=vx, vy=-vx, omega=0.5 * vx, accel=False))
        if i == 0:
            assert (t.last_state(2).ax, t.last_state(2).ay, t.last_state(2).alpha) == (0.0, 0.0, 0.0)
    raw1, raw2 = 0.1 / dt, 0.2 / dt
    k = dt / (TAU + dt)
    want = raw1 + k * (raw2 - raw1)                               # the first difference seeds the filter
    s = t.last_state(2)
    assert s.ax == pytest.approx(want, rel=1e-6)
    assert s.ay == pytest.approx(-want, rel=1e-6)
    assert s.alpha == pytest.approx(0.5 * want, rel=1e-6)
    assert t.report(s.stamp)["2"]["accel"] == "estimated"


def test_without_a_filter_the_estimate_is_the_raw_difference():
    t = table(tau=0.0)
    for i, vx in enumerate((1.0, 1.1, 1.3)):
        t.on_state(state(seq=i, stamp=100.0 + 0.05 * i, vx=vx, accel=False))
    assert t.last_state(2).ax == pytest.approx(0.2 / 0.05, rel=1e-6)


@pytest.mark.parametrize("dt", [STALE_S + 0.01, MIN_ESTIMATE_DT_S / 2])
def test_a_gap_too_long_or_too_short_gives_no_estimate(dt):
    t = table()
    t.on_state(state(seq=0, stamp=100.0, vx=1.0, accel=False))
    t.on_state(state(seq=1, stamp=100.0 + 0.05, vx=1.1, accel=False))
    assert t.last_state(2).ax != 0.0
    t.on_state(state(seq=2, stamp=100.05 + dt, vx=5.0, accel=False))
    assert t.last_state(2).ax == 0.0


def test_a_sent_acceleration_is_kept_as_sent():
    t = table()
    t.on_state(state(seq=0, stamp=100.0, vx=1.0, ax=0.3))
    t.on_state(state(seq=1, stamp=100.05, vx=2.0, ax=0.3))
    assert t.last_state(2).ax == pytest.approx(0.3)
    assert t.report(100.05)["2"]["accel"] == "sent"


# ---- payloads and the report ----------------------------------------------------------------------------
def test_payloads_decode_or_are_dropped_with_the_reason():
    t = table()
    assert t.on_payload(2, encode(state(stamp=100.0), TAG))
    assert not t.on_payload(3, encode(state(boat=2, stamp=101.0), TAG))     # on another boat's key
    assert t.counters["dropped_foreign"] == 1 and "key of boat 3" in t.last_drop
    assert not t.on_payload(2, b"\x01\x02")
    assert t.counters["dropped_malformed"] == 1
    assert not t.on_payload(2, encode(state(stamp=102.0), fleet_tag("another fleet")))
    assert t.counters["dropped_foreign"] == 2
    assert not t.on_payload(2, b"\x09" + encode(state(stamp=103.0), TAG)[1:])
    assert t.counters["dropped_version"] == 1
    assert t.counters["received"] == 1


def test_the_report_names_status_age_token_seq_and_epoch():
    t = table()
    t.on_state(state(seq=42, stamp=100.0))
    r = t.report(101.0)
    assert r["2"] == {"status": STALE, "age": pytest.approx(1.0), "token": True, "seq": 42, "epoch": 0,
                      "accel": "sent"}
    assert r["3"] == {"status": LOST, "age": None, "token": True, "seq": None, "epoch": None, "accel": None}
    assert t.report(math.nan)["2"]["status"] == LOST                        # no clock yet: nothing usable


# ---- clock window (zenoh.max_clock_skew_s) ----------------------------------------------------------------
def skewed(window=5.0, ids=(2, 3)) -> NeighbourTable:
    t = NeighbourTable(ids, TAG, stale_after_s=STALE_S, lost_after_s=LOST_S, accel_filter_s=TAU,
                       max_clock_skew_s=window)
    for n in ids:
        t.on_alive(n, True)
    return t


@pytest.mark.parametrize("offset, taken", [
    (0.0, True), (5.0, True), (-5.0, True),            # the window's edges are inside
    (5.001, False), (-5.001, False), (3600.0, False), (-86400.0, False), (math.inf, False),
])
def test_a_state_stamped_outside_the_window_of_the_receivers_clock_is_dropped_and_counted(offset, taken):
    t = skewed()
    assert t.on_state(state(seq=0, stamp=1000.0 + offset), now=1000.0) is taken
    assert t.counters["dropped_skew"] == (0 if taken else 1)
    assert t.counters["received"] == (1 if taken else 0)
    assert t.counters["dropped_old"] == 0 and t.counters["seq_gaps"] == 0
    if not taken:
        assert "beyond the window of 5 s" in t.last_drop and t.last_state(2) is None
        assert t.neighbour(2, 1000.0) == (None, LOST)


def test_a_skewed_state_leaves_the_newest_and_its_sequence_alone():
    t = skewed()
    assert t.on_state(state(seq=10, stamp=100.0, x=1.0), now=100.0)
    assert not t.on_state(state(seq=11, stamp=200.0, x=2.0), now=100.1)   # a clock far ahead
    assert t.on_state(state(seq=11, stamp=100.1, x=3.0), now=100.1)
    assert t.last_state(2).x == 3.0 and t.counters["seq_gaps"] == 0       # the skewed one was not a loss
    assert t.counters == {**t.counters, "received": 2, "dropped_skew": 1, "dropped_old": 0}


def test_a_recording_replayed_after_a_fresh_start_is_dropped_by_the_window():
    """After its token goes the next state is taken whatever its stamp (a restart), but not a recorded one from
    further back than the window; the ordering by stamp keeps out a replay while the neighbour lives."""
    t = skewed()
    recorded = [state(seq=i, stamp=100.0 + 0.05 * i, x=float(i)) for i in range(5)]
    for s in recorded:
        assert t.on_state(s, now=s.stamp)
    assert all(not t.on_state(s, now=101.0) for s in recorded)            # replayed while it lives: old stamps
    assert t.counters["dropped_old"] == 5 and t.counters["dropped_skew"] == 0
    t.on_alive(2, False)
    t.on_alive(2, True)
    assert not t.on_state(recorded[0], now=160.0)                         # a minute later: outside the window
    assert t.counters["dropped_skew"] == 1
    assert t.on_state(state(seq=0, stamp=159.9, x=9.0), now=160.0)        # the restarted daemon's own
    assert t.last_state(2).x == 9.0


def test_without_a_clock_or_a_window_nothing_is_dropped_for_skew():
    for t, now in ((skewed(), None), (skewed(), math.nan), (table(), 0.0)):
        assert t.on_state(state(seq=0, stamp=1e6), now=now)
        assert t.counters["dropped_skew"] == 0


def test_on_payload_checks_the_window_too():
    t = skewed(window=1.0)
    assert not t.on_payload(2, encode(state(seq=0, stamp=50.0), TAG), now=100.0)
    assert t.on_payload(2, encode(state(seq=1, stamp=99.5), TAG), now=100.0)
    assert t.counters["dropped_skew"] == 1 and t.counters["received"] == 1


@pytest.mark.parametrize("change, taken", [
    ({"vx": 30.0, "vy": 40.0}, True), ({"vx": 30.0, "vy": 40.1}, False), ({"vx": 400.0, "vy": -400.0}, False),
    ({"omega": -10.0}, True), ({"omega": 10.5}, False),
    ({"ax": 100.0, "accel_valid": True}, True), ({"ax": 1e4, "accel_valid": True}, False),
    ({"ax": 1e4, "accel_valid": False}, True),          # not sent as valid: estimated here, never used
    ({"alpha": -1e3, "accel_valid": True}, False), ({"x": 5e4, "y": -5e4}, True)])   # far, but not impossible
def test_a_state_no_boat_can_be_in_is_dropped_and_counted(change, taken):
    from dataclasses import replace as _replace

    from usvctl.core.state_codec import NeighbourState

    t = NeighbourTable([3], 7)
    t.on_alive(3, True)
    s = _replace(NeighbourState(3, 0, 1, 10.0, 1.0, 2.0, 0.0, 1.0, 0.0, 0.0), **change)
    assert t.on_state(s) is taken
    assert t.counters["dropped_implausible"] == (0 if taken else 1) and t.counters["received"] == (1 if taken else 0)
    if not taken:
        assert "boat 3" in t.last_drop and t.neighbour(3, 10.0) == (None, LOST)
