"""Least-squares identification of one boat's seed Eq. 1 parameters from a sampled run (Fahimi 2005, Eq. 1).

    m11 u' = F + m22 v r - d11 u
    m22 v' =   - m11 u r - d22 v
    m33 r' = T - (m22 - m11) u v - d33 r

Velocities are never differentiated. Each equation is integrated over windows [t_a, t_b] of the samples
(trapezoid rule), which keeps it linear in theta = (m11, m22, m33, d11, d22, d33):

    m11 (u_b - u_a) - m22 ∫v r + d11 ∫u                     = ∫F
    m11 ∫u r        + m22 (v_b - v_a) + d22 ∫v              = 0
    -m11 ∫u v       + m22 ∫u v + m33 (r_b - r_a) + d33 ∫r   = ∫T

and the three are solved jointly as one linear least squares. The sway equation alone is homogeneous (it
fixes only the ratios m11 : m22 : d22); the known F and T fix the scale. From an autopilot log that holds
only PWM commands the thrust gain and the masses are identifiable only up to a common factor (Eq. 1 is
homogeneous in (m, d, F, T)): one anchor, a known mass or a known thrust curve, is needed.

F and T are integrated by the same rule, as samples of continuous signals: a zero-order hold's step
between two samples costs h/2 times the step in the window holding it (``usvctl sim``'s traces show it as a
larger surge residual). The windows are disjoint (they share no sample), so white measurement noise gives
independent windows. The equations are weighted by the inverse of their residual standard deviation (a
first unweighted solve gives it), since the three differ in units and noise. The standard errors and
95 % intervals come from the residual variance and (A^T W A)^-1: they assume white, independent residuals
and are optimistic otherwise (unmodelled dynamics, thruster lag, wind, coloured noise).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

PARAM_NAMES = ("m11", "m22", "m33", "d11", "d22", "d33")

# 95 % two-sided normal quantile. The residual variance has at least MIN_DOF degrees of freedom when no
# problem is reported; Student's t_0.975 at 30 is 2.042, 4 % above 1.96, so the interval is at most 4 % short.
Z95 = 1.96
MIN_DOF = 30
# A window of 4 s holds 40 samples at the traces' 10 Hz. The velocity changes across a window (the columns
# of m11, m22, m33) carry the sensor noise of its two ends, an errors-in-variables bias of the order of
# noise^2 / change^2 that shortens with longer windows; 4 s (2 to 3 of the hull's time constants m/d) keeps
# the changes well above the noise and still gives 40 windows in 3 minutes (1 s windows showed the bias).
DEFAULT_WINDOW_S = 4.0
# The 6 columns of the regressor are scaled to unit norm before its condition number is taken, so the number
# measures excitation and not units. A relative error e of the data (trapezoid error ~1e-4, sensor noise
# ~1e-3 of the integrals in a well-driven 10 Hz trace) reaches the estimate multiplied by up to cond: above
# 1e3 the worst-determined direction of theta can be off by order one. Sensor noise lifts the small singular
# values of a poorly excited run (a steady turn: ~3e4 noise-free, ~600 with the tests' noise), so the
# interval check below is the one that catches it then.
MAX_CONDITION = 1e3
# A parameter whose 95 % half-interval exceeds half its estimate is not determined by the run.
MAX_RELATIVE_HALF_INTERVAL = 0.5
# A column whose norm is below this fraction of the largest is taken as not excited at all (zero up to
# rounding: e.g. no sway and no yaw on a straight line), and its parameter is reported unidentifiable.
ZERO_COLUMN = 1e-9


@dataclass(frozen=True)
class Identification:
    """Estimates of theta in PARAM_NAMES order, their standard errors and 95 % intervals, and what is wrong."""

    estimate: dict[str, float]                 # NaN for a parameter the run does not excite at all
    std_error: dict[str, float]
    interval95: dict[str, tuple[float, float]]
    residual_rms: tuple[float, float, float]   # per equation (surge N s, sway N s, yaw N m s), unweighted
    n_samples: int
    n_windows: int
    condition: float
    problems: list[str] = field(default_factory=list)

    def relative_half_interval(self, name: str) -> float:
        lo, hi = self.interval95[name]
        est = self.estimate[name]
        return (hi - lo) / 2 / abs(est) if est != 0 and np.isfinite(est) else float("inf")


def _cumtrapz(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Running trapezoid integral of samples f(t), 0 at t[0]."""
    out = np.zeros_like(f)
    out[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))
    return out


def window_bounds(t: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (a, b) of disjoint windows of about window_s (a sample belongs to one window only)."""
    h = float(np.median(np.diff(t)))
    L = max(1, round(window_s / h))
    a = np.arange(0, len(t) - L, L + 1)
    return a, a + L


def regressor(t, u, v, r, F, T, window_s: float = DEFAULT_WINDOW_S) -> tuple[np.ndarray, np.ndarray, int]:
    """(A (3 W, 6), b (3 W,), W): the integrated Eq. 1 of W windows, rows surge, sway, yaw per window."""
    I = lambda f: _cumtrapz(t, f)
    Iu, Iv, Ir, Ivr, Iur, Iuv, IF, IT = map(I, (u, v, r, v * r, u * r, u * v, F, T))
    a, b = window_bounds(t, window_s)
    d = lambda x: x[b] - x[a]
    W = len(a)
    zero = np.zeros(W)
    surge = np.stack([d(u), -d(Ivr), zero, d(Iu), zero, zero], axis=1)
    sway = np.stack([d(Iur), d(v), zero, zero, d(Iv), zero], axis=1)
    yaw = np.stack([-d(Iuv), d(Iuv), d(r), zero, zero, d(Ir)], axis=1)
    A = np.stack([surge, sway, yaw], axis=1).reshape(3 * W, 6)
    rhs = np.stack([d(IF), zero, d(IT)], axis=1).reshape(3 * W)
    return A, rhs, W


def identify(t, u, v, r, F, T, window_s: float = DEFAULT_WINDOW_S) -> Identification:
    """Fit seed Eq. 1 to samples t [s], u, v [m/s], r [rad/s], F [N], T [N m] of one boat (body frame, u and
    v through the water). Raises ValueError when no fit can be formed; otherwise reports in ``problems``."""
    t, u, v, r, F, T = (np.asarray(x, dtype=float).ravel() for x in (t, u, v, r, F, T))
    n = len(t)
    if any(len(x) != n for x in (u, v, r, F, T)):
        raise ValueError("t, u, v, r, F and T must have the same length")
    if not all(np.all(np.isfinite(x)) for x in (t, u, v, r, F, T)):
        raise ValueError("the samples hold NaN or infinite values")
    if n < 3 or np.any(np.diff(t) <= 0):
        raise ValueError("need at least 3 samples at strictly increasing times")
    A, rhs, W = regressor(t, u, v, r, F, T, window_s)
    if 3 * W < len(PARAM_NAMES) + 1:
        raise ValueError(f"{n} samples make {W} windows of {window_s:g} s: too few for 6 parameters")
    problems: list[str] = []
    dof_needed = (MIN_DOF + len(PARAM_NAMES) + 2) // 3
    if 3 * W - len(PARAM_NAMES) < MIN_DOF:
        problems.append(f"too few samples: {n} samples make {W} windows of {window_s:g} s; at least "
                        f"{dof_needed} windows are needed for a residual variance worth an interval")

    norms = np.linalg.norm(A, axis=0)
    dead = norms < ZERO_COLUMN * norms.max() if norms.max() > 0 else np.ones(6, bool)
    if dead.any():
        names = ", ".join(p for p, x in zip(PARAM_NAMES, dead) if x)
        problems.append(f"poor excitation: {names} not excited at all (no change of speed, sway or yaw to "
                        "fit them to); drive a zig-zag in T with steps in F")
    live = ~dead

    def solve(weights):
        Aw = A[:, live] * weights[:, None]
        scale = np.linalg.norm(Aw, axis=0)
        As = Aw / scale
        x, *_ = np.linalg.lstsq(As, rhs * weights, rcond=None)
        return x / scale, As, scale

    theta = np.zeros(6)
    weights = np.ones(3 * W)
    x, As, scale = solve(weights)
    theta[live] = x
    # second pass: weight each equation (surge, sway, yaw) by 1 / its residual RMS
    res = (rhs - A @ theta).reshape(W, 3)
    rms = np.sqrt(np.mean(res ** 2, axis=0))
    if np.all(rms > 0):
        weights = np.tile(1.0 / rms, W)
        x, As, scale = solve(weights)
        theta[live] = x
    res = (rhs - A @ theta).reshape(W, 3)
    rms_final = tuple(float(x) for x in np.sqrt(np.mean(res ** 2, axis=0)))

    # the excited parameters' own sub-problem: on a straight line m11 and d11 still get an interval
    sv = np.linalg.svd(As, compute_uv=False)
    cond_live = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
    condition = float("inf") if dead.any() else cond_live
    if np.isfinite(condition) and condition > MAX_CONDITION:
        problems.append(f"poor excitation: condition number of the scaled regressor {condition:.3g} > "
                        f"{MAX_CONDITION:g}; the parameters cannot be told apart by this run")

    wres = (rhs - A @ theta) * weights
    dof = max(1, 3 * W - int(live.sum()))
    s2 = float(wres @ wres) / dof
    se = np.full(6, np.inf)
    if np.isfinite(cond_live):
        cov_s = np.linalg.inv(As.T @ As) * s2
        se[live] = np.sqrt(np.diag(cov_s)) / scale
    theta = np.where(live, theta, np.nan)   # a parameter the run did not excite has no estimate
    est = {p: float(x) for p, x in zip(PARAM_NAMES, theta)}
    for p, x in zip(PARAM_NAMES, theta):
        if np.isfinite(se[PARAM_NAMES.index(p)]) and x <= 0:
            problems.append(f"{p} = {x:.4g} <= 0: not physical (a mass or damping is positive)")
    out = Identification(
        estimate=est,
        std_error={p: float(s) for p, s in zip(PARAM_NAMES, se)},
        interval95={p: (float(x - Z95 * s), float(x + Z95 * s)) for p, x, s in zip(PARAM_NAMES, theta, se)},
        residual_rms=rms_final, n_samples=n, n_windows=W, condition=condition, problems=problems)
    loose = [p for p in PARAM_NAMES if live[PARAM_NAMES.index(p)]
             and out.relative_half_interval(p) > MAX_RELATIVE_HALF_INTERVAL]
    if loose:
        problems.append(f"poorly determined: {', '.join(loose)} (95 % half-interval above "
                        f"{MAX_RELATIVE_HALF_INTERVAL:.0%} of the estimate)")
    return out


# ---- helpers for recorded runs (``identify --drive``, ``identify --tlog``) ---------------------------------
HEADING_WINDOW_S = 20.0   # the heading's offset from the integrated yaw rate is averaged over this window


def smoothed_heading(t, theta, r, window_s: float = HEADING_WINDOW_S) -> np.ndarray:
    """Heading = the integrated yaw rate (trapezoid) plus its offset from the measured heading ``theta``, that
    offset averaged over a centred window of ``window_s``: the integration's slow drift is followed and the
    compass / GNSS heading noise averaged out (1 deg of heading noise at 1.5 m/s is 2.6 cm/s of false sway)."""
    t, theta, r = (np.asarray(x, dtype=float) for x in (t, theta, r))
    integ = np.zeros_like(t)
    integ[1:] = np.cumsum(0.5 * (r[1:] + r[:-1]) * np.diff(t))
    off = np.angle(np.exp(1j * (theta - integ)))
    ref = float(np.angle(np.mean(np.exp(1j * off))))
    off = ref + np.angle(np.exp(1j * (off - ref)))      # unwrapped about its mean
    h = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    k = max(1, int(round(window_s / h)))
    c = np.concatenate([[0.0], np.cumsum(off)])
    n = len(t)
    lo = np.clip(np.arange(n) - k // 2, 0, n)
    hi = np.clip(np.arange(n) + k // 2 + 1, 0, n)
    return integ + (c[hi] - c[lo]) / (hi - lo)


def body_velocities(t, theta, r, vx, vy, current=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v through the water, the heading used) of ground velocities vx, vy (east, north) less a uniform
    ``current`` (east, north), rotated by ``smoothed_heading``."""
    th = smoothed_heading(t, theta, r)
    we, wn = np.asarray(vx, float) - current[0], np.asarray(vy, float) - current[1]
    return np.cos(th) * we + np.sin(th) * wn, -np.sin(th) * we + np.cos(th) * wn, th


def lagged(t, x, tau: float) -> np.ndarray:
    """x (held between samples) through a first-order lag of time constant tau [s], starting at x[0]."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    if tau <= 0:
        return x.copy()
    out = np.empty_like(x)
    out[0] = x[0]
    a = np.exp(-np.diff(t) / tau)
    for k in range(1, len(x)):
        out[k] = a[k - 1] * out[k - 1] + (1.0 - a[k - 1]) * x[k - 1]
    return out


MAX_LAG_S = 1.0


@dataclass(frozen=True)
class LagFit:
    tau: float                 # the thruster lag [s] that fits best (0: none found)
    fit: Identification        # the identification at that lag
    cost: dict                 # tau -> the cost on the grid (the sum of the squared relative residual RMS)


def identify_with_lag(t, u, v, r, F, T, window_s: float = DEFAULT_WINDOW_S, max_lag_s: float = MAX_LAG_S,
                      step_s: float = 0.02) -> LagFit:
    """The thruster lag by a 1-D search over tau (a grid of ``step_s``, refined to a parabola through the best three),
    the least squares of ``identify`` inside on F and T lagged by tau. The cost is the sum over the three
    equations of (residual RMS / its RMS at tau = 0)^2, so that no equation's units weigh more."""
    base = identify(t, u, v, r, F, T, window_s)
    ref = np.maximum(np.array(base.residual_rms), 1e-12)
    taus = np.arange(0.0, max_lag_s + 1e-9, step_s)
    fits, costs = [], []
    for tau in taus:
        f = base if tau == 0 else identify(t, u, v, r, lagged(t, F, tau), lagged(t, T, tau), window_s)
        fits.append(f)
        costs.append(float(np.sum((np.array(f.residual_rms) / ref) ** 2)))
    k = int(np.argmin(costs))
    tau = float(taus[k])
    if 0 < k < len(taus) - 1:
        c0, c1, c2 = costs[k - 1], costs[k], costs[k + 1]
        den = c0 - 2 * c1 + c2
        if den > 0:
            tau = float(taus[k] + 0.5 * step_s * (c0 - c2) / den)
    fit = identify(t, u, v, r, lagged(t, F, tau), lagged(t, T, tau), window_s) if tau > 0 else base
    if k == len(taus) - 1:
        fit.problems.append(f"thruster lag: the best fit is at the search's end ({max_lag_s:g} s): the lag is "
                            "larger or the model does not fit")
    return LagFit(tau, fit, dict(zip(map(float, taus), costs)))
