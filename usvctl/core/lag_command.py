"""The thruster-lag-aware command (issue 7 item 3): the law's actuator commands sent so that the thrusters,
which follow what they are sent with a first-order lag tau (``actuators.lag_s``: c_a' = (c_sent - c_a) / tau,
as ``usvctl.core.plant`` moves them), reach them one horizon H later instead of only asymptotically.

The laws (seed Eq. 13 / 19 and the tracking law) assume that the force they ask acts at once. Sent as they
are, the thrusters' state c_a approaches the law's command c_law with time constant tau, so the force lags the
law by tau and the error dynamics take that phase lag. Sent instead

    c_sent = c_a + g (c_law - c_a),   g = 1 / (1 - exp(-H / tau)),

the thrusters, held at c_sent over H, would be exactly at c_law after H. Evaluated every tick h with c_a
carried by the same first-order lag (exactly, over the real time between ticks), the thruster error e = c_law -
c_a of a constant c_law falls each tick by the factor 1 - (1 - exp(-h / tau)) g: H = h is dead-beat (the
command in force after one tick, at a gain of about tau / h), H -> infinity the plain command; in between the
thrusters follow c_law with the time constant tau_H = -h / ln(1 - (1 - exp(-h / tau)) g) ~ tau (1 - exp(-H /
tau)) for h << tau. The default (``config.deploy.lag_command``), H = tau / 2, cuts the lag to 0.39 tau at
a gain of 2.54. A sent command beyond the actuators' range [-1, 1] is clipped (the lag then carries the
clipped one), so saturation never winds c_a up. With no lag (tau = 0) or ``compensation: off`` the law's commands go out untouched: the seed's laws and
their proofs are unchanged.

c_a is carried from what this object sent, not measured: on a boat, ArduPilot's rounding and throttle slew
make the ESCs get slightly other values (``usvctl.core.ardupilot_rc``), which the estimator, told what acts,
takes into account; the gain only sets how hard the thrusters are pushed toward the law's command.
"""

from __future__ import annotations

import math

MAX_GAP_TICKS = 5.0   # ticks without a command after which c_a is taken as unknown again (a restart)


class LagCommand:
    """Per boat: ``command(now, c_law) -> c_sent`` for its actuator commands (a tuple in [-1, 1] each)."""

    def __init__(self, tau_s: float, horizon_s: float, period_s: float):
        if not (tau_s > 0.0 and horizon_s > 0.0 and period_s > 0.0):
            raise ValueError(f"lag command: tau {tau_s}, horizon {horizon_s} and period {period_s} must be > 0")
        self.tau = tau_s
        self.horizon = horizon_s
        self.gain = 1.0 / -math.expm1(-horizon_s / tau_s)
        self.max_gap = MAX_GAP_TICKS * period_s
        self.acting: tuple[float, ...] | None = None   # c_a: the thrusters' state as this object carries it
        self._sent: tuple[float, ...] | None = None
        self._at = math.nan

    def command(self, now: float, law: tuple[float, ...]) -> tuple[float, ...]:
        """The commands to send at ``now`` for the law's ``law``; the first call (or one after a gap of more than
        ``MAX_GAP_TICKS`` periods, back in time, or after a non-finite command) sends the law's and starts c_a
        there: the conservative guess (the thrusters taken as already there are not pushed harder)."""
        if not all(map(math.isfinite, law)):   # passed on as it is (the mixer's to judge); c_a unknown after it
            self.neutral()
            return tuple(law)
        gap = now - self._at
        if not 0.0 <= gap <= self.max_gap:   # (the first command: _at is NaN, and so is the gap)
            self.acting = tuple(law)
            self._sent, self._at = tuple(law), now
            return self._sent
        keep = math.exp(-gap / self.tau)
        self.acting = tuple(a + (1.0 - keep) * (s - a) for a, s in zip(self.acting, self._sent))
        g = self.gain
        sent = tuple(min(1.0, max(-1.0, a + g * (c - a))) for a, c in zip(self.acting, law))
        self._sent, self._at = sent, now
        return sent

    def neutral(self) -> None:
        """Forget c_a (the boat was set neutral or released): the next command starts afresh."""
        self._sent, self.acting, self._at = None, None, math.nan
