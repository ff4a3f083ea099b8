"""The scalar fast paths of the core for small fleets give what the general vectorised paths give.

``model.rk4_step`` takes ``rk4_step_scalar`` (Python floats) for a few boats and ``rk4_step_vectorised``
(numpy) for many; both must agree to 1e-12 relative (they are the same operations in the same order, so
in practice bit for bit) on random states, with and without current, wind, a sway force, for N = 1, 2, 6
and 50 (50 is beyond the scalar threshold in ``rk4_step``, the functions are called directly here).
"""

from __future__ import annotations

import numpy as np
import pytest

from usvctl.core import model
from usvctl.core.model import FleetParams, VesselParams

SIZES = (1, 2, 6, 50)


def close(a, b, rel=1e-12):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    scale = np.maximum(np.abs(a), np.abs(b))
    assert np.all(np.abs(a - b) <= rel * scale + 1e-300), np.max(np.abs(a - b) / np.maximum(scale, 1e-300))


def fleet(rng, n):
    vessels = [VesselParams(*rng.uniform(20.0, 400.0, 6)) for _ in range(n)]
    state = np.column_stack([rng.normal(0, 50, n), rng.normal(0, 50, n), rng.uniform(-7, 7, n),
                             rng.normal(0, 2, n), rng.normal(0, 1, n), rng.normal(0, 0.5, n)])
    return vessels, state


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("water", ["none", "current", "wind", "all", "shared"])
def test_rk4_step_scalar_equals_vectorised(n, water):
    rng = np.random.default_rng([n, len(water)])
    for _ in range(20):
        vessels, state = fleet(rng, n)
        fp = FleetParams(vessels)
        F, T = rng.normal(0, 200, n), rng.normal(0, 50, n)
        cur = rng.normal(0, 0.5, (n, 2)) if water in ("current", "all") else None
        wind = rng.normal(0, 60, (n, 2)) if water in ("wind", "all") else None
        sway = rng.normal(0, 30, n) if water == "all" else None
        if water == "shared":    # one (2,) current and wind for every hull
            cur, wind = rng.normal(0, 0.5, 2), rng.normal(0, 60, 2)
        dt = float(rng.uniform(0.001, 0.2))
        fast = model.rk4_step_scalar(state, F, T, fp, dt, cur, wind, sway)
        ref = model.rk4_step_vectorised(state, F, T, fp, dt, cur, wind, sway)
        close(fast, ref)
        close(model.rk4_step(state, F, T, fp, dt, cur, wind, sway), ref)


def test_rk4_step_small_fleet_takes_the_scalar_path_and_a_diverged_hull_still_becomes_nan(monkeypatch):
    fp = FleetParams([VesselParams()] * 2)
    state = np.array([[0.0, 0.0, np.inf, 1.0, 0.0, 0.1], [0.0, 0.0, 0.3, 1.0, 0.0, 0.1]])
    F, T = np.zeros(2), np.zeros(2)
    with np.errstate(all="ignore"):
        got = model.rk4_step(state, F, T, fp, 0.05)
        ref = model.rk4_step_vectorised(state, F, T, fp, 0.05)
    np.testing.assert_array_equal(got, ref)
    assert np.isnan(got[0, 0]) and np.isfinite(got[1]).all()
    called = []
    monkeypatch.setattr(model, "rk4_step_scalar", lambda *a: called.append(1) or model.rk4_step_vectorised(*a))
    model.rk4_step(state[1:], F[1:], T[1:], FleetParams([VesselParams()]), 0.05)
    assert called


# ---- the estimator -------------------------------------------------------------------------------------

def estimators(rng, n, lag):
    """Two estimators of the same n boats, one on the scalar paths and one on the vectorised ones."""
    from usvctl.core.estimator import FleetEstimator
    from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config

    vessels = [VesselParams(*rng.uniform(50.0, 300.0, 6)) for _ in range(n)]
    mixers = [mixer_from_config(DEFAULT_ACTUATORS) for _ in range(n)]
    pair = [FleetEstimator(vessels, mixers, np.full(n, lag), latency_s=0.1) for _ in range(2)]
    pair[0]._scalar, pair[1]._scalar = True, False
    return pair


@pytest.mark.parametrize("n", SIZES)
def test_estimator_jacobians_scalar_equal_vectorised(n):
    rng = np.random.default_rng([7, n])
    est, _ = estimators(rng, n, 0.0)
    for _ in range(20):
        est.x = np.column_stack([rng.normal(0, 50, (n, 2)), rng.uniform(-7, 7, n), rng.normal(0, 2, n),
                                 rng.normal(0, 1, n), rng.normal(0, 0.5, n), rng.normal(0, 0.5, (n, 2)),
                                 rng.normal(0, 80, (n, 2))])
        dt = float(rng.uniform(0.001, 0.2))
        close(est._transition_scalar(dt), est._transition_vectorised(dt))
        for a, b in zip(est._measurement_scalar(est.x), est._measurement_vectorised(est.x)):
            close(a, b)
        # the innovation of the scalar path (subtraction and heading wrap on floats) is the vectorised path's
        z = est._measurement_vectorised(est.x)[0] + rng.normal(0, [1, 1, 4, 1, 1, 1], (n, 6))
        h, H = est._measurement_vectorised(est.x)
        innov = z - h
        innov[:, 2] = (innov[:, 2] + np.pi) % (2 * np.pi) - np.pi
        got, got_H = est._innovation_scalar(est.x, z)
        close(got, innov)
        close(got_H, H)


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("water", ["still", "current", "wind", "all"])
@pytest.mark.parametrize("lag", [0.0, 0.2])
def test_estimator_scalar_run_equals_vectorised_run(n, water, lag):
    """A run of observe / forecast / sent (a daemon's tick, with lost samples) on both paths: the filter's
    mean and covariance and the forecast agree at every tick."""
    from usvctl.core.environment import Water
    from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config
    from usvctl.core.plant import Plant

    rng = np.random.default_rng([11, n, len(water), int(lag * 10)])
    fast, ref = estimators(rng, n, lag)
    cur = (0.3, -0.2) if water in ("current", "all") else (0.0, 0.0)
    wind = 8.0 if water in ("wind", "all") else 0.0
    sea = Plant([VesselParams()] * n, [mixer_from_config(DEFAULT_ACTUATORS)] * n,
                np.column_stack([rng.normal(0, 20, (n, 2)), rng.uniform(-3, 3, n), np.ones(n), np.zeros((n, 2))]),
                Water(cur, wind_speed=wind, wind_from_deg=250.0), lag)
    for i in range(40):
        t = 0.05 * i
        z = sea.measure() + rng.normal(0, 0.05, (n, 6))
        received = rng.random(n) > 0.1 if i % 3 else None
        cmd = np.clip(rng.normal(0.4, 0.3, (n, 2)), -1, 1)
        got = []
        for est in (fast, ref):
            est.observe(t, z, received)
            ahead = est.forecast(t + 0.1)
            est.sent(t, cmd)
            got.append((est.x, est.P, ahead.x, [ahead.drift(k) for k in range(n)]))
        for a, b in zip(*got):
            close(a, b)
        sea.step(cmd, 0.05)


def test_plant_lag_factors_follow_tau_and_dt():
    """The cached lag factors are those of the plant's current tau and dt (tau may be rewritten)."""
    from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config
    from usvctl.core.plant import Plant

    plant = Plant([VesselParams()] * 3, [mixer_from_config(DEFAULT_ACTUATORS)] * 3, np.zeros((3, 6)))
    target = np.array([[1.0, -1.0], [0.5, 0.5], [-0.3, 0.9]])
    for tau, dt in [((0.0, 0.0, 0.0), 0.05), ((0.2, 0.0, 0.5), 0.05), ((0.2, 0.0, 0.5), 0.02), ((0.3, 0.3, 0.3), 0.02)]:
        plant.tau[:] = tau
        before = plant.cmd.copy()
        plant.actuate(target, dt)
        t = np.array(tau)
        alpha = np.where(t > 0, 1.0 - np.exp(-dt / np.where(t > 0, t, 1.0)), 1.0)
        want = before + alpha[:, None] * (target - before) if np.any(t > 0) else target
        np.testing.assert_array_equal(plant.cmd, want)


@pytest.mark.parametrize("n", SIZES)
@pytest.mark.parametrize("current", ["none", "shared", "per hull"])
def test_plant_measure_scalar_equals_vectorised(n, current):
    from usvctl.core.environment import Water
    from usvctl.core.mixer import DEFAULT_ACTUATORS, mixer_from_config
    from usvctl.core.plant import Plant

    rng = np.random.default_rng([5, n, len(current)])
    _, state = fleet(rng, n)
    plant = Plant([VesselParams()] * n, [mixer_from_config(DEFAULT_ACTUATORS)] * n, state,
                  Water((0.3, -0.2)) if current == "shared" else Water())
    if current == "per hull":
        plant.current, plant.has_current = rng.normal(0, 0.5, (n, 2)), True
    close(plant._measure_scalar(), plant._measure_vectorised())
    close(plant.measure(), plant._measure_vectorised())
