"""The daemon's wiring of the override re-timing (``BoatDaemon._retime``), without a link or a bus.

What the pure parts do is proven elsewhere (tests/test_override_timing.py: ``OverrideTiming`` and
``FleetEstimator.late``; tests/links/test_autopilot_rc_timing.py: the SITL's RC_CHANNELS). Here, the glue in the
daemon: an RC_CHANNELS report's autopilot boot time turned into fleet time with the link's clock, reports newer
than the tick's position left for a later tick, reports older than one already taken (reordered) skipped, and
what ``OverrideTiming`` finds late handed to the estimator as it is. The daemon is a namespace with the
attributes ``_retime`` reads, the estimator a recorder of its ``late`` calls.
"""

from __future__ import annotations

import math
from collections import deque
from types import SimpleNamespace

from usvctl.core.override_timing import OverrideTiming
from usvctl.service.daemon import BoatDaemon

BOOT = 1000.0          # Unix time of the autopilot's boot (the link's clock)
A, B, C = (1500, 1600), (1550, 1650), (1450, 1700)   # three overrides' (ch1, ch3)


class LateRecorder:
    def __init__(self):
        self.calls: list[tuple[float, float]] = []

    def late(self, since: float, by: float) -> int:
        self.calls.append((since, by))
        return 1


def daemon(unix_at_boot_s: float = BOOT) -> SimpleNamespace:
    tm = SimpleNamespace(rc_reports=deque(), unix_at_boot_s=unix_at_boot_s)
    return SimpleNamespace(link=SimpleNamespace(tm=tm), timing=OverrideTiming(), _rc_seen=-math.inf)


def report(d: SimpleNamespace, boot_s: float, pulses: tuple[int, int]) -> None:
    d.link.tm.rc_reports.append((boot_s, *pulses))


def test_a_report_of_an_earlier_override_re_times_the_later_ones_at_its_fleet_time():
    d, est = daemon(), LateRecorder()
    d.timing.sent(BOOT + 0.10, *A)
    d.timing.sent(BOOT + 0.12, *B)
    d.timing.sent(BOOT + 0.14, *C)
    report(d, 0.16, A)                     # at boot + 0.16 s, A still in force: B and C had not acted
    BoatDaemon._retime(d, est, BOOT + 0.20)
    assert est.calls == [(BOOT + 0.12, BOOT + 0.16)]
    assert d._rc_seen == BOOT + 0.16 and not d.link.tm.rc_reports
    assert d.timing.retimed == 1


def test_a_report_of_the_newest_override_moves_nothing():
    d, est = daemon(), LateRecorder()
    d.timing.sent(BOOT + 0.10, *A)
    d.timing.sent(BOOT + 0.12, *B)
    report(d, 0.13, B)
    BoatDaemon._retime(d, est, BOOT + 0.20)
    assert est.calls == [] and d._rc_seen == BOOT + 0.13


def test_a_report_newer_than_the_ticks_position_waits_for_a_later_tick():
    d, est = daemon(), LateRecorder()
    d.timing.sent(BOOT + 0.10, *A)
    d.timing.sent(BOOT + 0.12, *B)
    report(d, 0.16, A)
    BoatDaemon._retime(d, est, BOOT + 0.15)          # the position is older than the report: not yet
    assert est.calls == [] and len(d.link.tm.rc_reports) == 1 and d._rc_seen == -math.inf
    BoatDaemon._retime(d, est, BOOT + 0.16)          # at the report's own stamp: taken
    assert est.calls == [(BOOT + 0.12, BOOT + 0.16)] and not d.link.tm.rc_reports


def test_reports_are_taken_in_order_and_a_reordered_older_one_is_skipped():
    d, est = daemon(), LateRecorder()
    d.timing.sent(BOOT + 0.10, *A)
    d.timing.sent(BOOT + 0.12, *B)
    d.timing.sent(BOOT + 0.14, *C)
    report(d, 0.15, B)                     # B in force at 0.15: C late
    report(d, 0.13, A)                     # an older frame arriving after it: says nothing new
    BoatDaemon._retime(d, est, BOOT + 0.30)
    assert est.calls == [(BOOT + 0.14, BOOT + 0.15)]
    assert d._rc_seen == BOOT + 0.15 and not d.link.tm.rc_reports


def test_without_the_autopilots_clock_reports_are_dropped_and_nothing_moves():
    d, est = daemon(unix_at_boot_s=math.nan), LateRecorder()
    d.timing.sent(BOOT + 0.10, *A)
    d.timing.sent(BOOT + 0.12, *B)
    report(d, 0.16, A)
    BoatDaemon._retime(d, est, BOOT + 0.20)
    assert est.calls == [] and not d.link.tm.rc_reports and d._rc_seen == -math.inf
