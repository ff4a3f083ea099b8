"""usvctl identify: seed Eq. 1's parameters back from runs of the core plant with a known hull.

The truth differs from the seed defaults in every parameter; the input is a smoothed square wave of surge
force (speed steps) and a zig-zag of yaw moment, integrated by the plant at 100 Hz and sampled at the
traces' 10 Hz.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from usvctl import cli
from usvctl.core.identification import PARAM_NAMES, identify
from usvctl.core.model import VesselParams
from usvctl.core.plant import Plant
from usvctl.offline.trace import write_trace
from waiting import remaining

ROOT = Path(__file__).resolve().parents[1]
TRUTH = VesselParams(m11=230.0, m22=280.0, m33=95.0, d11=85.0, d22=120.0, d33=60.0)
SEED = VesselParams()
INNER_DT = 0.01      # the plant's RK4 step [s]; its error (~dt^4) is far below anything checked here
DURATION = 180.0


def exciting_F(t):
    """Speed steps: a square wave of period 40 s smoothed to ~2 s ramps, plus a sine (all of it > 0)."""
    return 100.0 + 40.0 * np.tanh(3.0 * np.sin(2 * math.pi * t / 40.0)) + 20.0 * np.sin(0.53 * t + 1.0)


def exciting_T(t):
    """A zig-zag: a square wave of period 25 s smoothed the same way, plus a sine."""
    return 12.0 * np.tanh(2.0 * np.sin(2 * math.pi * t / 25.0)) + 5.0 * np.sin(0.6 * t + 0.5)


def simulate(vessel: VesselParams, F, T, every_s: float, duration: float = DURATION, u0: float = 0.5):
    """(t, states (K, 6), F (K,), T (K,)) of one hull of the core plant under F(t), T(t) evaluated at every
    RK4 stage, sampled every every_s."""
    plant = Plant([vessel], [None], [0.0, 0.0, 0.0, u0, 0.0, 0.0])
    sub = round(every_s / INNER_DT)
    n = round(duration / every_s)
    t, states = [], []
    for k in range(n + 1):
        t0 = k * every_s
        t.append(t0)
        states.append(plant.state[0].copy())
        for j in range(sub if k < n else 0):
            ts = t0 + j * INNER_DT
            plant.advance(INNER_DT, forces=lambda tau, x, ts=ts: (np.array([F(ts + tau)]), np.array([T(ts + tau)])))
    t = np.array(t)
    return t, np.array(states), F(t), T(t)


@pytest.fixture(scope="module")
def run20():
    """The exciting run sampled at 20 Hz (every other sample is the 10 Hz trace: the same trajectory)."""
    return simulate(TRUTH, exciting_F, exciting_T, every_s=0.05)


def _fit(t, states, F, T):
    return identify(t, states[:, 3], states[:, 4], states[:, 5], F, T)


def _rel_errors(res) -> dict[str, float]:
    return {p: res.estimate[p] / getattr(TRUTH, p) - 1.0 for p in PARAM_NAMES}


def _noisy(states, rng):
    out = states.copy()
    n = len(out)
    out[:, 3] += rng.normal(0.0, 0.01, n)                 # u: 0.01 m/s
    out[:, 4] += rng.normal(0.0, 0.01, n)                 # v: 0.01 m/s
    out[:, 5] += rng.normal(0.0, math.radians(0.2), n)    # r: 0.2 deg/s
    return out


def test_noise_free_run_gives_every_parameter_to_a_thousandth(run20):
    # The only error left is the trapezoid rule's: over a window it is -(h^2/12) [f']_a^b + O(h^4)
    # (Euler-Maclaurin; the interior terms telescope), so each integrated equation is off by a relative
    # (h w)^2 / 12 for content at w rad/s. The forcing's fastest part is 0.6 rad/s and the hull's fastest
    # pole d33/m33 = 0.63 rad/s, so w <= 1 rad/s and at h = 0.1 s the bound is 0.01 / 12 = 8e-4 < 1e-3.
    t, states, F, T = (x[::2] for x in run20)
    res = _fit(t, states, F, T)
    errors = _rel_errors(res)
    assert res.problems == [], res.problems
    assert max(abs(e) for e in errors.values()) < 1e-3, errors
    # and it is that error: halving h (20 Hz) must cut it by the h^2 law's 4, checked as at least 2 (the
    # windows fall on other samples)
    errors20 = _rel_errors(_fit(*run20))
    assert max(abs(e) for e in errors20.values()) < 0.5 * max(abs(e) for e in errors.values()), (errors, errors20)


def test_noisy_run_within_5_percent_and_truth_inside_the_intervals(run20):
    t, states, F, T = (x[::2] for x in run20)
    res = _fit(t, _noisy(states, np.random.default_rng(7)), F, T)
    errors = _rel_errors(res)
    assert max(abs(e) for e in errors.values()) < 0.05, errors
    inside = [p for p in PARAM_NAMES if res.interval95[p][0] <= getattr(TRUTH, p) <= res.interval95[p][1]]
    assert len(inside) >= 5, (inside, res.interval95)
    assert res.problems == [], res.problems
    # the intervals are not absurdly wide either: each below 10 % of the estimate at this noise
    assert all(res.relative_half_interval(p) < 0.1 for p in PARAM_NAMES), res.interval95


def test_intervals_cover_the_truth_about_95_percent_of_the_time(run20):
    # 20 noise draws x 6 parameters; with honest 95 % intervals about 114 of 120 hold the truth. The windows
    # are independent but the errors-in-variables bias (noisy velocity changes in the regressor) and the
    # three equations sharing a window's noise make them somewhat optimistic: at least 80 % must.
    t, states, F, T = (x[::2] for x in run20)
    hits = 0
    for seed in range(20):
        res = _fit(t, _noisy(states, np.random.default_rng(100 + seed)), F, T)
        hits += sum(res.interval95[p][0] <= getattr(TRUTH, p) <= res.interval95[p][1] for p in PARAM_NAMES)
    assert hits >= 96, f"{hits} of 120 intervals hold the truth"


def test_a_straight_line_at_constant_thrust_is_reported_not_fitted():
    t, states, F, T = simulate(TRUTH, lambda t: 100.0 + 0.0 * t, lambda t: 0.0 * t, every_s=0.1, duration=120.0)
    assert np.all(states[:, 4:6] == 0.0)     # no sway, no yaw: nothing to fit m22, m33, d22, d33 to
    res = _fit(t, states, F, T)
    text = " ".join(res.problems)
    assert "poor excitation" in text
    for p in ("m22", "m33", "d22", "d33"):
        assert p in text and math.isnan(res.estimate[p])
    assert math.isinf(res.condition)
    # what the run does excite, the surge equation on its transient, is still fitted
    for p in ("m11", "d11"):
        assert res.estimate[p] == pytest.approx(getattr(TRUTH, p), rel=1e-3)


def test_a_steady_turn_is_reported_not_fitted():
    # constant F and T: after the transient (time constants m/d <= 2.7 s, so e^(-30 / 2.7) ~ 1e-5 is left at
    # 30 s) u, v, r are constant, the velocity changes vanish and only one combination per equation is seen
    t, states, F, T = simulate(TRUTH, lambda t: 100.0 + 0.0 * t, lambda t: 10.0 + 0.0 * t, every_s=0.1,
                               duration=200.0)
    k = t >= 30.0
    res = _fit(t[k], states[k], F[k], T[k])
    assert any("condition number" in p for p in res.problems), res.problems
    # with sensor noise the small singular values are noise and the condition number looks better; the
    # estimates are then nonsense, and the intervals and signs say so
    res = _fit(t[k], _noisy(states, np.random.default_rng(1))[k], F[k], T[k])
    assert any(p.startswith("poorly determined") or "not physical" in p for p in res.problems), res.problems


def test_too_few_samples_is_a_problem():
    t, states, F, T = simulate(TRUTH, exciting_F, exciting_T, every_s=0.1, duration=30.0)
    res = _fit(t, states, F, T)
    assert any("too few samples" in p for p in res.problems), res.problems


def _two_boat_trace(path: Path, noisy: bool = True) -> None:
    """A trace.csv by the project's writer: boat 7 the exciting run of TRUTH, boat 4 a seed hull going straight."""
    t, s7, F7, T7 = simulate(TRUTH, exciting_F, exciting_T, every_s=0.1)
    if noisy:
        s7 = _noisy(s7, np.random.default_rng(3))
    _, s4, F4, T4 = simulate(SEED, lambda t: 80.0 + 0.0 * t, lambda t: 0.0 * t, every_s=0.1)
    write_trace(path, [4, 7], t, np.stack([s4, s7], axis=1), np.stack([F4, F7], axis=1),
                np.stack([T4, T7], axis=1))


@pytest.fixture(scope="module")
def trace(tmp_path_factory):
    path = tmp_path_factory.mktemp("identify") / "trace.csv"
    _two_boat_trace(path)
    return path


def test_cli_round_trip_through_a_trace(trace, tmp_path):
    out = tmp_path / "vessel.yaml"
    p = subprocess.run([sys.executable, "-m", "usvctl", "identify", str(trace), "--boat", "7", "--from", "5",
                        "--out", str(out)], check=False, cwd=ROOT, capture_output=True, text=True, timeout=remaining())
    assert p.returncode == 0, p.stdout + p.stderr
    assert "95 % interval" in p.stdout and "no problem found" in p.stdout
    vessel = VesselParams(**yaml.safe_load(out.read_text())["vessel"])
    for name in PARAM_NAMES:
        assert getattr(vessel, name) == pytest.approx(getattr(TRUTH, name), rel=0.05), name


def test_cli_reports_a_poorly_excited_boat_with_status_1(trace, capsys):
    assert cli.main(["identify", str(trace), "--boat", "4"]) == 1
    out = capsys.readouterr().out
    assert "problem: poor excitation" in out
    assert "# problem: poor excitation" in out   # the YAML says so too, and holds only what was excited
    doc = yaml.safe_load(out[out.index("# problem:"):])
    assert set(doc["vessel"]) == {"m11", "d11"}


@pytest.mark.parametrize("argv, message", [
    (["missing.csv", "--boat", "7"], "no such trace file"),
    (["{trace}", "--boat", "5"], "no boat 5 in the trace (boats: 4, 7)"),
    (["{trace}", "--boat", "7", "--from", "10", "--to", "40"], "too few rows: 301 in [10, 40] s"),
    (["{trace}", "--boat", "7", "--from", "50", "--to", "20"], "bad window: --from 50 s must be before --to 20 s"),
    (["{trace}", "--boat", "7", "--from", "500", "--to", "600"], "holds no row of the trace"),
    (["{header_only}", "--boat", "7"], "too few rows: the trace holds none"),
])
def test_cli_errors_exit_2_naming_the_problem(trace, tmp_path, capsys, argv, message):
    header_only = tmp_path / "header.csv"
    header_only.write_text(trace.read_text().splitlines()[0] + "\n")
    argv = [a.replace("{trace}", str(trace)).replace("{header_only}", str(header_only)) if a != "missing.csv"
            else str(tmp_path / a) for a in argv]
    assert cli.main(["identify", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err, err


def test_cli_help_says_what_it_assumes(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["identify", "--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for phrase in ("seed Eq. 1", "integrated over 4 s windows", "through the water", "common factor",
                   "white residuals"):
        assert phrase in text, phrase
