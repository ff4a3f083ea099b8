"""The thruster-lag-aware command (``usvctl.core.lag_command``, issue 7 item 3): its per-tick contraction of the
thruster error through the real plant's lag, dead-beat at a one-tick horizon, clipping, restarts, the neutral
failsafe, its configuration, and a fleet that a thruster lag turns over with the plain command and that holds
with it."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl.config import ConfigError, scenario_from_dict
from usvctl.config.deploy import lag_command
from usvctl.core.controller import NEUTRAL, BoatController, Measurement
from usvctl.core.lag_command import MAX_GAP_TICKS, LagCommand
from usvctl.core.mixer import mixer_from_config
from usvctl.core.model import VesselParams
from usvctl.core.plant import Plant
from usvctl.offline import metrics
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
FLEET = yaml.safe_load((ROOT / "config" / "fleets" / "seed-6.yaml").read_text())
H_TICK = 0.05
SKID = {"frame": "skid", "separation": 1.0, "thruster": {"max_forward": 400, "max_reverse": 200, "curve": "linear"}}


def _flown(tau: float, horizon: float, law: tuple, ticks: int):
    """The plant's thruster state (its own exact first-order lag) tick by tick under the lag command, from
    neutral, with ``law`` asked from the second tick on; and the command's own c_a at each tick."""
    plant = Plant([VesselParams()], [mixer_from_config(SKID)], [(0.0,) * 6], thruster_tau_s=tau)
    lag = LagCommand(tau, horizon, H_TICK)
    acting, carried = [], []
    for k in range(ticks):
        sent = lag.command(k * H_TICK, (0.0, 0.0) if k == 0 else law)
        carried.append(lag.acting)
        plant.actuate(np.array([sent]), H_TICK)
        acting.append(tuple(plant.cmd[0].tolist()))
    return acting, carried


@pytest.mark.parametrize("tau, horizon", [(0.3, 0.15), (0.3, 0.3), (0.5, 0.25), (0.8, 2.0)])
def test_the_thruster_error_shrinks_each_tick_by_the_derived_factor(tau, horizon):
    law = (0.12, -0.05)
    acting, carried = _flown(tau, horizon, law, 12)
    factor = 1.0 - (1.0 - math.exp(-H_TICK / tau)) / (1.0 - math.exp(-horizon / tau))
    for k in range(1, 11):
        for i in range(2):
            e0, e1 = law[i] - acting[k - 1][i], law[i] - acting[k][i]
            assert e1 == pytest.approx(factor * e0, rel=1e-9, abs=1e-15)
        # what the command carries as c_a is the plant's thruster state one tick later, to rounding
        assert carried[k + 1] == pytest.approx(acting[k], abs=1e-15)
    plain = math.exp(-H_TICK / tau)        # the plain command's factor: slower for every finite horizon
    assert 0.0 <= factor < plain


def test_a_one_tick_horizon_is_dead_beat():
    law = (0.1, 0.08)      # sent at a gain of ~6.5: still inside [-1, 1]
    acting, _ = _flown(0.3, H_TICK, law, 4)
    for k in (1, 2, 3):
        assert acting[k] == pytest.approx(law, abs=1e-15)


def test_a_command_beyond_the_range_is_clipped_and_the_lag_carries_the_clipped_one():
    tau = 0.3
    lag = LagCommand(tau, H_TICK, H_TICK)
    lag.command(0.0, (0.0, 0.0))
    sent = lag.command(H_TICK, (0.8, -0.9))
    assert sent == (1.0, -1.0)
    sent2 = lag.command(2 * H_TICK, (0.8, -0.9))
    keep = math.exp(-H_TICK / tau)
    assert lag.acting == pytest.approx(((1 - keep) * 1.0, -(1 - keep) * 1.0), abs=1e-15)
    assert all(-1.0 <= s <= 1.0 for s in sent2)


def test_before_the_first_command_nothing_is_carried_and_a_second_one_at_the_same_instant_replaces_it():
    lag = LagCommand(0.3, 0.15, H_TICK)
    assert lag.acting is None
    lag.command(0.0, (0.0, 0.0))
    lag.command(H_TICK, (0.2, 0.2))
    acting = lag.acting
    again = lag.command(H_TICK, (0.1, 0.1))     # the thrusters have not moved since: the same c_a, boosted
    assert lag.acting == acting and again == pytest.approx(tuple(a + lag.gain * (0.1 - a) for a in acting),
                                                           abs=1e-15)


@pytest.mark.parametrize("second_at", [-H_TICK, (MAX_GAP_TICKS + 1) * H_TICK])
def test_after_a_gap_or_a_clock_back_it_starts_again_from_the_law(second_at):
    lag = LagCommand(0.3, 0.15, H_TICK)
    lag.command(0.0, (0.0, 0.0))
    assert lag.command(second_at, (0.4, 0.2)) == (0.4, 0.2)
    assert lag.acting == (0.4, 0.2)
    assert lag.command(second_at + H_TICK, (0.4, 0.2)) == pytest.approx((0.4, 0.2), abs=1e-15)  # at rest there


def test_a_non_finite_law_command_is_passed_on_and_restarts_it():
    lag = LagCommand(0.3, 0.15, H_TICK)
    lag.command(0.0, (0.0, 0.0))
    out = lag.command(H_TICK, (math.nan, 0.0))
    assert math.isnan(out[0]) and out[1] == 0.0
    assert lag.command(2 * H_TICK, (0.3, 0.0)) == (0.3, 0.0)


@pytest.mark.parametrize("args", [(0.0, 0.1, 0.05), (0.3, 0.0, 0.05), (0.3, 0.1, 0.0), (-1.0, 0.1, 0.05)])
def test_non_positive_parameters_are_refused(args):
    with pytest.raises(ValueError, match="must be > 0"):
        LagCommand(*args)


# ---- configuration
def _fleet(lag_s=None, compensation="on", **env) -> dict:
    d = copy.deepcopy(FLEET)
    if lag_s is not None:
        d["defaults"]["actuators"] = dict(d["defaults"]["actuators"], lag_s=lag_s)
    d["compensation"] = compensation
    if env:
        d["environment"] = env
    return d


def test_who_gets_a_lag_command():
    assert lag_command(scenario_from_dict(_fleet(), "x"), 2, H_TICK) is None                   # no lag told
    assert lag_command(scenario_from_dict(_fleet(0.4, "off"), "x"), 2, H_TICK) is None         # the seed's laws
    sc = scenario_from_dict(_fleet(0.4), "x")
    assert lag_command(sc, 1, H_TICK) is None                                                  # the virtual leader
    lc = lag_command(sc, 2, H_TICK)
    assert (lc.tau, lc.horizon) == (0.4, 0.2)                                                  # default: half the lag
    lc = lag_command(scenario_from_dict(_fleet(0.4, {"lag_horizon_s": 0.1}), "x"), 3, H_TICK)
    assert lc.horizon == 0.1 and lc.gain == pytest.approx(1.0 / (1.0 - math.exp(-0.25)), rel=1e-15)


@pytest.mark.parametrize("value", [0, -0.1, "short"])
def test_a_bad_horizon_names_the_field(value):
    with pytest.raises(ConfigError, match="compensation"):
        scenario_from_dict(_fleet(0.4, {"lag_horizon_s": value}), "x")


def test_neutral_is_sent_as_neutral():
    """A boat whose law goes non-finite flies NEUTRAL: its commands are the mixer's zeros, not the reverse
    pulse that would pull lagging thrusters down faster, and the command forgets its thruster state."""
    sc = scenario_from_dict(_fleet(0.4), "x")
    b = sc.boat(2)
    ctrl = BoatController(b, sc.formation, 0.0, lag=lag_command(sc, 2, H_TICK))
    leader = BoatController(sc.boat(1), sc.formation, 0.0)
    own = Measurement(*sc.boat(2).initial[:3], 1.0, 0.0, 0.0)
    views = {1: (leader.step(0.0, None, {}).published, "fresh")}
    first = ctrl.step(0.0, own, views)
    assert first.mode != NEUTRAL and any(c != 0.0 for c in first.commands)
    bad = ctrl.step(H_TICK, Measurement(math.nan, *own[1:]), views)
    assert bad.mode == NEUTRAL and bad.commands == (0.0, 0.0) and ctrl.lag.acting is None


# ---- a fleet whose thrusters lag
def _change_errors(data: dict):
    """(largest |distance error| of any follower over the shape change, t = 28..70 s; final; diverged)."""
    res = simulate(scenario_from_dict(data, "lag"))
    window = (res.t >= 28.0) & (res.t <= 70.0)
    errs = [np.array(res.boats[b.id].errors)[:, 0] for b in res.scenario.boats if b.law in ("lpsi", "ll")]
    diverged = [k for k, m in metrics.compute(res)["boats"].items() if m.get("diverged")]
    return max(np.nanmax(np.abs(e[window])) for e in errs), max(abs(e[-1]) for e in errs), diverged


def test_seed6_with_half_a_second_of_thruster_lag_holds_with_the_lag_command_and_not_without():
    """seed-6, thrusters lagging 0.5 s (told as actuators.lag_s) and 0.1 s of telemetry latency, the estimator
    told both. Sent as the laws ask (a horizon so long that the gain is 1), boats 5 and 6 turn over during
    the change (measured: 0.29 m). Sent lag-aware (default horizon 0.25 s: the lag cut to 0.43 of itself),
    every follower stays inside the file's acceptance, 5 cm (measured: 8 mm over the change, 2 mm at the
    end)."""
    data = _fleet(0.5, {"latency_s": 0.1}, thruster_tau_s=0.5, latency_s=0.1)
    data.setdefault("sim", {})["warmup_s"] = 10.0
    worst, final, diverged = _change_errors(data)
    assert diverged == [] and worst < 0.05 and final < 0.05, (worst, final, diverged)
    plain = copy.deepcopy(data)
    plain["compensation"]["lag_horizon_s"] = 1e9
    worst_p, _, diverged_p = _change_errors(plain)
    assert diverged_p and worst_p > 0.05, (worst_p, diverged_p)
