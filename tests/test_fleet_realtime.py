"""fleet up's real-time judgement (RealTimeWatch): the SITL's lag behind the wall clock, the daemons' tick ratios."""

import pytest

from usvctl.service.fleet_up import REALTIME_SLACK_S, TICK_RATIO_HELD, RealTimeWatch, warmup_wall_s

START = 1_765_630_010.0   # fleet time of the schedule's t = 0
WARMUP = 10.0             # SITL time of the schedule's t = 0


def _status(t: float, ticks: int, mode: str = "running") -> dict:
    return {"time": t, "ticks": ticks, "mode": mode}


def test_a_sitl_on_time_and_daemons_on_every_tick_hold_real_time():
    w = RealTimeWatch(speedup=2.0, from_sim_s=WARMUP, from_fleet_s=START, rate_hz=20.0)
    for k in range(200):                       # the SITL at exactly twice the wall clock
        w.sample(WARMUP + 0.1 * k, 100.0 + 0.05 * k)
    for boat in (2, 3):
        for s in range(11):                    # a status every 2 fleet seconds, 40 ticks in between
            w.status(boat, _status(START + 2.0 * s, 1000 + 40 * s))
    summary = w.summary([2, 3])
    assert summary["sitl_max_lag_s"] == pytest.approx(0.0, abs=1e-9)
    assert summary["daemon_tick_ratio"] == {"2": 1.0, "3": 1.0}
    assert summary["held"] is True


def test_a_slow_sitl_is_measured_in_wall_seconds_and_fails_beyond_the_slack():
    w = RealTimeWatch(speedup=1.0, from_sim_s=WARMUP, from_fleet_s=START, rate_hz=20.0)
    w.sample(WARMUP - 5.0, 0.0)                # before the schedule: not counted
    w.sample(WARMUP, 10.0)
    w.sample(WARMUP + 10.0, 20.0 + 2 * REALTIME_SLACK_S)   # 10 simulated seconds took 10.5 wall seconds
    w.sample(WARMUP + 20.0, 30.0)                            # and then it caught up
    for s in range(3):
        w.status(2, _status(START + 5.0 * s, 100 * s))
    summary = w.summary([2])
    assert summary["sitl_max_lag_s"] == pytest.approx(2 * REALTIME_SLACK_S)
    assert summary["held"] is False


def test_a_daemon_that_skips_ticks_or_never_reports_fails():
    w = RealTimeWatch(speedup=1.0, from_sim_s=WARMUP, from_fleet_s=START, rate_hz=20.0)
    w.sample(WARMUP, 0.0)
    w.sample(WARMUP + 20.0, 20.0)
    w.status(2, _status(START - 1.0, 0))                 # before t = 0: ignored
    w.status(2, _status(START + 1.0, 500, mode="waiting"))  # not running: ignored
    w.status(2, _status(START + 2.0, 0))
    w.status(2, _status(START + 12.0, 160))              # 160 ticks in 10 s at 20 Hz: 80 %
    w.status(3, _status(START + 2.0, 0))
    w.status(3, _status(START + 12.0, 200))
    assert w.tick_ratios() == {2: pytest.approx(0.8), 3: pytest.approx(1.0)}
    assert 0.8 < TICK_RATIO_HELD
    assert w.summary([2, 3])["held"] is False
    w3 = RealTimeWatch(speedup=1.0, from_sim_s=WARMUP, from_fleet_s=START, rate_hz=20.0)
    w3.sample(WARMUP, 0.0)
    w3.status(3, _status(START + 2.0, 0))
    w3.status(3, _status(START + 12.0, 200))
    assert w3.summary([2, 3])["held"] is False           # boat 2 never reported
    assert w3.summary([3])["held"] is True


def test_malformed_statuses_are_ignored():
    w = RealTimeWatch(speedup=1.0, from_sim_s=WARMUP, from_fleet_s=START, rate_hz=20.0)
    for doc in ({}, {"time": None, "ticks": 3, "mode": "running"}, {"time": "x", "ticks": 1, "mode": "running"},
                {"time": START + 1, "ticks": 2.5, "mode": "running"}, {"time": float("nan"), "ticks": 1, "mode": "running"}):
        w.status(2, doc)
    assert w.tick_ratios() == {}


def test_warmup_grows_with_the_number_of_daemons():
    assert warmup_wall_s(5) == 4.0
    assert warmup_wall_s(29) > warmup_wall_s(10) >= 4.0
