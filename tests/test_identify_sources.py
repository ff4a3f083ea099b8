"""``usvctl identify``'s sources beyond a trace.csv: the command line's errors (no SITL needed), the thruster-lag
search and the heading filter on synthetic Eq. 1 data (tests/sitl/test_sitl_identify_drive.py flies the real one)."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from usvctl.core.identification import identify_with_lag, lagged, smoothed_heading

ROOT = Path(__file__).resolve().parents[1]
SEED6 = ROOT / "config" / "fleets" / "seed-6.yaml"


def usvctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", "identify", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


def closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize("args, words", [
    (["--boat", "2"], "exactly one of"),
    (["x.csv", "--tlog", "a.tlog", "--boat", "2"], "exactly one of"),
    (["--tlog", "a.tlog", "--boat", "2"], "--fleet is required"),
    (["--drive", "--fleet", str(SEED6), "--boat", "2"], "--out DIR is required"),
    (["x.csv", "--boat", "2", "--box", "10"], "apply to --drive only"),
    (["--tlog", "nope.tlog", "--fleet", str(SEED6), "--boat", "2"], "no such tlog file"),
    (["--tlog", "nope.tlog", "--fleet", str(SEED6), "--boat", "9"], "no boat 9"),
    (["--drive", "--fleet", str(SEED6), "--boat", "1", "--out", "/tmp/x"], "virtual leader"),
])
def test_bad_input_exits_2_with_a_message(args, words):
    p = usvctl(*args)
    assert p.returncode == 2, p.stdout + p.stderr
    assert words in p.stderr, p.stderr


def test_drive_without_an_autopilot_fails_cleanly(tmp_path):
    p = usvctl("--drive", "--fleet", str(SEED6), "--boat", "2", "--mavlink", f"tcp:127.0.0.1:{closed_port()}",
               "--out", str(tmp_path / "d"))
    assert p.returncode == 2 and "cannot open the autopilot link" in p.stderr, p.stdout + p.stderr


def test_a_box_too_small_is_refused_before_connecting(tmp_path):
    p = usvctl("--drive", "--fleet", str(SEED6), "--boat", "2", "--box", "10", "--mavlink",
               f"tcp:127.0.0.1:{closed_port()}", "--out", str(tmp_path / "d"))
    assert p.returncode == 2 and "too small for the maneuver" in p.stderr, p.stdout + p.stderr


def test_not_a_tlog(tmp_path):
    bad = tmp_path / "x.tlog"
    bad.write_bytes(b"\x00" * 1000)
    p = usvctl("--tlog", str(bad), "--fleet", str(SEED6), "--boat", "2")
    assert p.returncode == 2 and "holds no" in p.stderr, p.stderr


def test_help_says_what_the_drive_does_to_the_boat():
    p = usvctl("--help")
    assert p.returncode == 0
    text = " ".join(p.stdout.split())
    for words in ("MOVES THE REAL BOAT", "ARMS it", "DISARMED", "--box", "leaves the box"):
        assert words in text, words


def simulate(tau: float, n_s: float = 300.0, h: float = 0.02, seed: int = 1):
    """Eq. 1 (m11 230, m22 280, m33 95, d11 85, d22 120, d33 60) driven by piecewise-constant F, T through a
    first-order lag tau, sampled every h (the integration at h / 10)."""
    m11, m22, m33, d11, d22, d33 = 230.0, 280.0, 95.0, 85.0, 120.0, 60.0
    rng = np.random.default_rng(seed)
    k = int(n_s / h)
    t = np.arange(k) * h
    F = np.repeat(rng.uniform(50, 200, k // 250 + 1), 250)[:k]
    T = np.repeat(rng.choice([-20.0, 20.0, -10.0, 10.0], k // 150 + 1), 150)[:k]
    u = v = r = Fa = Ta = 0.0
    out = np.zeros((k, 3))
    sub = 10
    for i in range(k):
        out[i] = u, v, r
        for _ in range(sub):
            dt = h / sub
            if tau > 0:
                Fa += (F[i] - Fa) * dt / tau
                Ta += (T[i] - Ta) * dt / tau
            else:
                Fa, Ta = F[i], T[i]
            du = (Fa + m22 * v * r - d11 * u) / m11
            dv = (-m11 * u * r - d22 * v) / m22
            dr = (Ta - (m22 - m11) * u * v - d33 * r) / m33
            u, v, r = u + du * dt, v + dv * dt, r + dr * dt
    return t, out[:, 0], out[:, 1], out[:, 2], F, T


def test_the_lag_search_finds_a_thruster_lag_and_the_hull_behind_it():
    t, u, v, r, F, T = simulate(0.3)
    lf = identify_with_lag(t, u, v, r, F, T)
    assert abs(lf.tau - 0.3) < 0.03, lf.tau
    truth = dict(m11=230.0, m22=280.0, m33=95.0, d11=85.0, d22=120.0, d33=60.0)
    assert all(abs(lf.fit.estimate[p] / x - 1) < 0.03 for p, x in truth.items()), lf.fit.estimate
    # without the lag in the fit the masses are off (so this test can fail)
    t0 = identify_with_lag(t, u, v, r, F, T, max_lag_s=0.0)
    assert max(abs(t0.fit.estimate[p] / x - 1) for p, x in truth.items()) > 0.05


def test_no_lag_is_found_where_there_is_none():
    t, u, v, r, F, T = simulate(0.0)
    assert identify_with_lag(t, u, v, r, F, T).tau < 0.03


def test_lagged_is_a_first_order_lag():
    t = np.arange(0, 5, 0.01)
    y = lagged(t, np.ones_like(t) * (t > 0), 0.5)
    assert abs(y[np.searchsorted(t, 0.51)] - (1 - np.exp(-1))) < 0.02


def test_heading_filter_removes_compass_noise_but_follows_turns():
    t = np.arange(0, 200, 0.02)
    r = 0.3 * np.sin(0.2 * t)
    theta = np.cumsum(r) * 0.02
    noisy = theta + np.radians(1.0) * np.random.default_rng(3).standard_normal(len(t))
    est = smoothed_heading(t, noisy, r)
    err = np.angle(np.exp(1j * (est - theta)))
    assert np.sqrt(np.mean(err ** 2)) < np.radians(0.1)
