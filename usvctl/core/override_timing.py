"""When an RC override really took effect, from the autopilot's own RC_CHANNELS.

A daemon tells its estimator that each override acts from its tick's telemetry stamp (``FleetEstimator.sent``,
plus the fleet file's ``compensation.latency_s``). That holds when the override reaches the autopilot before its
next loop, as it does on a quiet host. On a starved one (a CPU hog beside a fleet at x3, a loaded companion
computer) it arrives a loop or more later, the previous override stays in force meanwhile, and the filter,
told otherwise, reads the difference as water: a start with the torque saturated put 1.6 m/s of current and
190 N of force into one boat's estimate within a second, in still water.

ArduPilot reports the override in force: RC_CHANNELS carries each channel's input, the override's pulse while
one is active (``RC_Channel::get_radio_in``), stamped with the autopilot's boot time. Its stamp t and its
channels 1 and 3 say which override had acted up to t (over the loop that ended at t; one taken at t acts from
t on, so it shows only in the next report). When that is an earlier one than the daemon assumed,
every override sent after it that was to act before t had not acted by t, and is re-timed to t
(``FleetEstimator.late``). A value the daemon never sent (a pilot's radio, an expired override: trim) says
nothing and changes nothing. A report whose pulses are the newest assumed override's is taken as that one: if an
earlier override with the same pulses is in fact still in force, the ones between it and the newest are late
and not seen. Such a report under-corrects; no report moves an override the wrong way (one whose pulses differ
from the report's has not acted by then).
"""

from __future__ import annotations

from collections import deque

KEEP = 16    # overrides remembered: a second of them at 20 Hz, far beyond any late arrival that can be re-timed
SAME_S = 1e-6   # stamps this close are one instant (an override assumed from the report's own stamp)


class OverrideTiming:
    """The overrides sent, each with the time it is assumed to act from, and what RC_CHANNELS said of them."""

    def __init__(self, keep: int = KEEP):
        self._sent: deque[list] = deque(maxlen=keep)   # [since, ch1, ch3], in the order sent
        self.retimed = 0                                # reports that moved some override later

    def sent(self, since: float, ch1: int, ch3: int) -> None:
        """An override (ch1, ch3) assumed to act from ``since`` (fleet time)."""
        self._sent.append([since, int(ch1), int(ch3)])

    def reported(self, t: float, ch1: int, ch3: int) -> tuple[float, float] | None:
        """RC_CHANNELS stamped ``t`` showed (ch1, ch3) in force. Returns ``(since, t)`` when the overrides assumed
        to act from ``since`` to t had not acted by t (they are then remembered as acting from t), else None."""
        assumed = [e for e in self._sent if e[0] < t - SAME_S]   # one from t on acts after the report: not shown
        if not assumed or (assumed[-1][1], assumed[-1][2]) == (ch1, ch3):
            return None
        for i in range(len(assumed) - 2, -1, -1):
            if (assumed[i][1], assumed[i][2]) == (ch1, ch3):
                since = assumed[i + 1][0]
                for e in assumed[i + 1:]:
                    e[0] = t
                self.retimed += 1
                return since, t
        return None
