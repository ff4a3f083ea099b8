"""The daemon's tick schedule: one control tick per period of the autopilot's clock, none skipped or doubled."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from usvctl.service.daemon import TickClock

EPOCH = 1_765_630_000.0   # a Unix time of these days: fleet time = epoch + boot time, in floating point


def _stamps_20hz_of_a_50hz_autopilot(seconds: float) -> list[float]:
    """A 50 ms stream scheduled on 20 ms autopilot ticks (ArduPilot / the SITL): 0, 60, 100, 160, 200 ms."""
    out, due, t_ms = [], 0, 0
    while t_ms <= seconds * 1000:
        if t_ms >= due:
            out.append(t_ms)
            due += 50
        t_ms += 20
    return out


@pytest.mark.parametrize("epoch", [EPOCH, EPOCH + 0.5, 1_700_000_123.0, 0.0])
def test_every_period_ticks_once_when_stamps_fall_on_its_boundaries(epoch):
    stamps = _stamps_20hz_of_a_50hz_autopilot(100.0)
    clock = TickClock(0.05)
    # time_boot_ms -> fleet time as the daemon computes it: boot seconds plus the Unix time at boot
    ticks = [ms for ms in stamps if clock.due(ms * 1e-3 + epoch)]
    assert len(ticks) == len(stamps) == 2001     # 100 s at 20 Hz, t = 0 included
    assert len({ms // 50 for ms in ticks}) == len(ticks)


def test_a_repeated_or_older_sample_does_not_tick_again_and_a_gap_ticks_once():
    clock = TickClock(0.05)
    assert clock.due(EPOCH + 1.000)
    assert not clock.due(EPOCH + 1.000)
    assert not clock.due(EPOCH + 1.020)          # same period
    assert not clock.due(EPOCH + 0.990)          # older
    assert clock.due(EPOCH + 1.700)              # telemetry came back after a gap: one tick, not fourteen
    assert not clock.due(EPOCH + 1.720)
    assert clock.due(EPOCH + 1.750)


@settings(max_examples=200, deadline=None)
@given(period_ms=st.sampled_from([20, 25, 40, 50, 100]), offset_ms=st.integers(0, 10_000),
       jitter=st.lists(st.integers(0, 3), min_size=50, max_size=50))
def test_at_most_one_tick_per_period_and_one_in_each_period_with_a_sample(period_ms, offset_ms, jitter):
    """Whatever the stamps (whole ms, up to 3 ms late), a period with samples ticks exactly once."""
    clock = TickClock(period_ms * 1e-3)
    stamps = [offset_ms + k * period_ms + j for k, j in enumerate(jitter)]
    ticked = [ms for ms in stamps if clock.due(ms * 1e-3 + EPOCH)]
    periods_with_samples = {math.floor(ms / period_ms) for ms in stamps}
    assert len(ticked) == len(periods_with_samples)
