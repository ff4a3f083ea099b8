"""``usv-sitl --inject``: a GPS glitch and a GPS clock step on one boat, in its window only, and the errors."""

from __future__ import annotations

import numpy as np
import pytest

from sitl import injections, telemetry
from sitl.cli import build_parser, configure
from sitl.fleet_file import FleetError
from sitl.mav import new_encoder


def test_offsets_only_inside_the_window_and_only_for_that_boat():
    inj = injections.Injections([injections.parse("gps-glitch:2@10+1:20,-5"),
                                 injections.parse("clock-step:3@4+2:2")], [1, 2, 3])
    assert inj.position(9.99) is None and inj.position(11.0) is None
    assert inj.position(10.0).tolist() == [[0, 0], [20, -5], [0, 0]]
    assert inj.clock_us(3.99) is None and inj.clock_us(6.0) is None
    assert inj.clock_us(5.0).tolist() == [0, 0, 2_000_000]


def test_a_stepped_clock_shows_in_system_time_of_that_boat():
    snap = telemetry.Snapshot(1_000_000, 1_767_225_600_000_000, np.zeros((2, 2)), np.zeros((2, 2)), np.zeros(2),
                              np.zeros(2), np.zeros((2, 2)), None, np.array([0, 2_000_000]))
    assert snap.gps_unix_us(0) == 1_767_225_601_000_000 and snap.gps_unix_us(1) == 1_767_225_603_000_000
    msg = telemetry.build("SYSTEM_TIME", new_encoder(1)[0], snap, 1, None, 0.0, (0, 0))
    assert msg.time_unix_usec == 1_767_225_603_000_000 and msg.time_boot_ms == 1000


@pytest.mark.parametrize("spec, words", [
    ("gps-glitch:2@1+1:20", "takes 2 value"), ("clock-step:2@1+0:2", "duration > 0"), ("gps-glitch:7@1+1:1,1", "boat 7"),
    ("wind:2@1+1:1", "unknown fault"), ("gps-glitch:2@nan+1:1,1", "not finite"), ("clock-step:x@1+1:2", "not a boat id")])
def test_bad_specs_are_refused_with_the_reason(spec, words):
    args = build_parser().parse_args(["--vessels", "2", "--inject", spec])
    with pytest.raises(FleetError, match=words):
        configure(args)
