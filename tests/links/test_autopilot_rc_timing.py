"""When an override really acted, read from the SITL's RC_CHANNELS over a real TCP link (``usv-sitl --lockstep``,
``AutopilotLink``, ``core.override_timing``): the chain the daemon uses to re-time its estimator's commands.

The SITL runs ArduPilot's 50 Hz loop (``--rate 50``), and the link asks RC_CHANNELS at that rate
(``request_streams``). An override is taken at the start of the loop after it arrives and shows in the report
that ends that loop. Sent two loops after the time the daemon assumed for it, it must come out re-timed to the
loop that took it, exactly (boot time in whole milliseconds); one sent in time must not move.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sitl"))
from sitl_helpers import Sitl  # noqa: E402

from usvctl.adapters.mavlink import AutopilotLink  # noqa: E402
from usvctl.core.override_timing import OverrideTiming  # noqa: E402
from waiting import wait_for  # noqa: E402

LOOP = 0.02
A, B, C = (1400, 1700), (1600, 1650), (1450, 1550)


def stepped_until(sim: Sitl, link: AutopilotLink, what: str, cond) -> None:
    """Step the SITL a loop at a time, reading the link, until ``cond()`` (the test's deadline bounds it)."""
    def once():
        sim.step(1)
        link.wait_readable(0.05)
        link.poll()
        return cond()
    wait_for(once, what, 0.0)


def reports_after(sim: Sitl, link: AutopilotLink, loops: int) -> list[tuple[float, int, int]]:
    """Step ``loops`` loops; the RC_CHANNELS of exactly those loops (boot time, ch1, ch3)."""
    link.tm.rc_reports.clear()
    end = sim.step(loops)

    def arrived():
        link.wait_readable(0.05)
        link.poll()
        return bool(link.tm.rc_reports) and link.tm.rc_reports[-1][0] >= end - 1e-6
    wait_for(arrived, f"RC_CHANNELS up to {end:.2f} s", 0.0)
    return list(link.tm.rc_reports)


@pytest.fixture
def sitl_link(tmp_path):
    fleet = tmp_path / "fleet.yaml"
    fleet.write_text(yaml.safe_dump({"boats": [{"id": 1, "initial": {"x": 0, "y": 0, "heading_deg": 90}}]}))
    with Sitl("--fleet", str(fleet), "--rate", "50") as sim:
        link = AutopilotLink(f"tcp:127.0.0.1:{sim.ports[0]}")
        try:
            stepped_until(sim, link, "the autopilot's heartbeat", lambda: link.target_system is not None)
            link.request_streams(20.0)
            link.set_mode("MANUAL")
            link.arm(True)
            link.send_rc_override(*A)
            stepped_until(sim, link, "armed, A in RC_CHANNELS",
                          lambda: link.tm.armed and link.tm.rc_reports and link.tm.rc_reports[-1][1:] == A)
            yield sim, link
        finally:
            link.close()


def test_a_late_override_is_retimed_to_the_loop_that_took_it(sitl_link):
    sim, link = sitl_link
    timing = OverrideTiming()
    t_k = reports_after(sim, link, 1)[-1][0]            # the telemetry stamp of this tick
    timing.sent(t_k - 0.05, *A)
    timing.sent(t_k, *B)                                # assumed to act from t_k ...
    late = reports_after(sim, link, 2)                  # ... but it reaches the autopilot two loops later
    link.send_rc_override(*B)
    after = reports_after(sim, link, 2)
    reports = late + after
    assert [r[0] for r in reports] == pytest.approx([t_k + LOOP * i for i in (1, 2, 3, 4)], abs=1e-6)
    assert [r[1:] for r in reports] == [A, A, B, B]     # taken at t_k + 2 loops, shown from the loop after
    moves = [timing.reported(*r) for r in reports]
    assert moves[0] == pytest.approx((t_k, t_k + LOOP)) and moves[1] == pytest.approx((t_k + LOOP, t_k + 2 * LOOP))
    assert moves[2:] == [None, None] and timing.retimed == 2
    # in the end B acts from the loop that took it: a report of that loop's end still shows A, the next one B
    assert timing.reported(t_k + 2 * LOOP, *A) is None


def test_an_override_in_time_is_not_moved(sitl_link):
    sim, link = sitl_link
    timing = OverrideTiming()
    t_k = reports_after(sim, link, 1)[-1][0]
    timing.sent(t_k - 0.05, *A)
    timing.sent(t_k, *C)
    link.send_rc_override(*C)                           # before the next loop: as on a quiet host
    reports = reports_after(sim, link, 3)
    assert [r[1:] for r in reports] == [C, C, C]
    assert [timing.reported(*r) for r in reports] == [None, None, None] and timing.retimed == 0
