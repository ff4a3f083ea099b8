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
