"""The daemon's tick schedule: one control tick per period of the autopilot's clock, on the telemetry's own
samples, whatever the phase of the stream; never faster than the period on average, no burst after a gap."""

import pytest
from hypothesis import given, settings, strategies as st

from usvctl.service.daemon import TickClock

EPOCH = 1_765_630_000.0   # a Unix time of these days: fleet time = epoch + boot time, in floating point


def _stream_of_a_50hz_autopilot(seconds: float, interval_ms: int, started_ms: int = 0) -> list[int]:
    """A stream of ``interval_ms`` scheduled on 20 ms autopilot ticks (ArduPilot / the SITL, ``Streams.due``),
    started (requested) at ``started_ms``: at 50 ms from 0 it comes at 0, 60, 100, 160, 200 ms; from 40 ms at
    40, 100, 140, 200, 240 ms."""
    out, due, t_ms = [], started_ms, started_ms
    while t_ms <= started_ms + seconds * 1000:
        if t_ms >= due:
            out.append(t_ms)
            due = due + interval_ms if due + interval_ms > t_ms else t_ms + interval_ms
        t_ms += 20
    return out


def _ticks(period_s: float, stamps_ms: list[int], epoch: float = EPOCH) -> list[int]:
    clock = TickClock(period_s)
    # time_boot_ms -> fleet time as the daemon computes it: boot seconds plus the Unix time at boot
    return [ms for ms in stamps_ms if clock.due(ms * 1e-3 + epoch)]


@pytest.mark.parametrize("started_ms", [0, 20, 40, 60, 80])     # every phase a 50 Hz autopilot can give
@pytest.mark.parametrize("epoch", [EPOCH, EPOCH + 0.5, 1_700_000_123.0, 0.0])
def test_a_stream_at_the_control_rate_ticks_on_every_sample_whatever_its_phase(started_ms, epoch):
    stamps = _stream_of_a_50hz_autopilot(100.0, 50, started_ms)
    assert len(stamps) == 2001                                   # 100 s at 20 Hz, both ends included
    assert _ticks(0.05, stamps, epoch) == stamps


def test_the_phase_that_buckets_of_one_period_tick_at_half_the_rate():
    """The case the schedule is for: from 40 ms the stream puts two samples in [100, 150) and none in [50, 100),
    so one tick per bucket [k T, (k + 1) T) would make a 10 Hz controller (half the ticks: the daemons of a
    fleet run measured 50.0 %)."""
    stamps = _stream_of_a_50hz_autopilot(10.0, 50, 40)
    buckets = {ms // 50 for ms in stamps}
    assert len(buckets) == (len(stamps) + 1) // 2
    assert len(_ticks(0.05, stamps)) == len(stamps)


def test_a_faster_stream_ticks_at_the_control_rate_not_at_the_stream_s():
    stamps = _stream_of_a_50hz_autopilot(100.0, 20)              # 50 Hz samples, a 20 Hz controller
    ticks = _ticks(0.05, stamps)
    assert len(ticks) == 2001                                    # 100 s at 20 Hz: the bound below, reached
    assert min(b - a for a, b in zip(ticks, ticks[1:])) >= 40    # 20 ms samples: 40 or 60 ms apart


def test_a_repeated_or_older_sample_does_not_tick_again_and_a_gap_ticks_once():
    clock = TickClock(0.05)
    assert clock.due(EPOCH + 1.000)
    assert not clock.due(EPOCH + 1.000)
    assert not clock.due(EPOCH + 1.020)          # too soon
    assert not clock.due(EPOCH + 0.990)          # older
    assert clock.due(EPOCH + 1.700)              # telemetry came back after a gap: one tick, not fourteen
    assert not clock.due(EPOCH + 1.720)          # and no credit for the gap
    assert clock.due(EPOCH + 1.750)


@settings(max_examples=300, deadline=None)
@given(period_ms=st.sampled_from([20, 25, 40, 50, 100]), offset_ms=st.integers(0, 10_000),
       steps=st.lists(st.integers(1, 120), min_size=2, max_size=200))
def test_ticks_are_never_closer_than_three_quarters_of_a_period_nor_more_than_one_per_period(period_ms, offset_ms,
                                                                                             steps):
    """Any increasing stamps: consecutive ticks at least T - EARLY apart (each tick sets the next allowed time to
    at least its own time + T - EARLY), and the k-th tick after the first no earlier than k T - EARLY after it
    (allowed grows by T a tick), so n ticks over a span D satisfy n <= (D + EARLY) / T + 1."""
    stamps, t = [], offset_ms
    for dt in steps:
        t += dt
        stamps.append(t)
    ticks = _ticks(period_ms * 1e-3, stamps)
    early = TickClock.EARLY * period_ms
    assert ticks[0] == stamps[0]
    assert all(b - a >= period_ms - early - 1e-6 for a, b in zip(ticks, ticks[1:]))
    assert all(tk - ticks[0] >= k * period_ms - early - 1e-6 for k, tk in enumerate(ticks))


@settings(max_examples=200, deadline=None)
@given(period_ms=st.sampled_from([20, 25, 40, 50, 100]), offset_ms=st.integers(0, 10_000),
       late=st.lists(st.integers(0, 3), min_size=50, max_size=50))
def test_a_stream_at_the_rate_late_by_less_than_early_ticks_on_every_sample(period_ms, offset_ms, late):
    """Samples k T + (0..3 ms) late: each is at least T - 3 ms after the one before, and allowed stays at the
    grid's k T + T - EARLY (EARLY >= 5 ms here), so none is refused."""
    stamps = [offset_ms + k * period_ms + j for k, j in enumerate(late)]
    assert _ticks(period_ms * 1e-3, stamps) == stamps

