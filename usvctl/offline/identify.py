"""``usvctl identify``: seed Eq. 1 parameters of one boat of a trace.csv (``core.identification`` on its columns).

The trace (``usvctl sim``'s or ``usv-sitl --trace``'s, read by ``offline.trace.read_trace``) holds per boat the
body velocities u, v through the water, r, and the applied F and T: everything the integrated Eq. 1 needs.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import yaml

from usvctl.core.identification import DEFAULT_WINDOW_S, MIN_DOF, PARAM_NAMES, Identification, identify
from usvctl.offline.trace import read_trace


def min_rows(window_s: float, dt: float) -> int:
    """Rows that make enough windows for MIN_DOF residual degrees of freedom (3 equations per window)."""
    per_window = max(1, round(window_s / dt)) + 1
    return ((MIN_DOF + len(PARAM_NAMES) + 2) // 3) * per_window + 1


def identify_trace(path: Path, boat: int, t_from: float | None = None, t_to: float | None = None,
                   window_s: float = DEFAULT_WINDOW_S) -> Identification:
    """Identify boat ``boat`` of trace ``path`` over t_from <= t <= t_to; ValueError names what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such trace file" + (" (a folder)" if path.is_dir() else ""))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)   # loadtxt's "no data": answered below
            header, table = read_trace(path)
    except ValueError as exc:
        raise ValueError(f"{path}: not a trace.csv ({exc})") from None
    col = {name: k for k, name in enumerate(header)}
    if "t" not in col:
        raise ValueError(f"{path}: not a trace.csv (no t column)")
    if table.size == 0:
        raise ValueError(f"{path}: too few rows: the trace holds none")
    if table.shape[1] != len(header):
        raise ValueError(f"{path}: not a trace.csv ({table.shape[1]} values a row for {len(header)} columns)")
    ids = sorted({int(n.split("_", 1)[1]) for n in header if n.startswith("u_") and n[2:].lstrip("-").isdigit()})
    names = [f"{f}_{boat}" for f in ("u", "v", "r", "F", "T")]
    if any(n not in col for n in names):
        raise ValueError(f"{path}: no boat {boat} in the trace (boats: {', '.join(map(str, ids)) or 'none'})")
    t = table[:, col["t"]]
    lo = t[0] if t_from is None else t_from
    hi = t[-1] if t_to is None else t_to
    if not lo < hi:
        raise ValueError(f"bad window: --from {lo:g} s must be before --to {hi:g} s")
    keep = (t >= lo) & (t <= hi)
    if not keep.any():
        raise ValueError(f"bad window: [{lo:g}, {hi:g}] s holds no row of the trace (it spans "
                         f"{t[0]:g} to {t[-1]:g} s)")
    rows = table[keep]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    need = min_rows(window_s, dt) if dt > 0 else 3
    if len(rows) < need:
        span = f" ({need * dt:.0f} s at this trace's {1 / dt:.3g} Hz)" if dt > 0 else ""
        raise ValueError(f"too few rows: {len(rows)} in [{lo:g}, {hi:g}] s; identification needs at least "
                         f"{need}{span}")
    u, v, r, F, T = (rows[:, col[n]] for n in names)
    return identify(rows[:, col["t"]], u, v, r, F, T, window_s=window_s)


def table_lines(res: Identification) -> list[str]:
    """The parameter table and the problems, as the CLI prints them."""
    lines = [f"{'parameter':<10} {'estimate':>11} {'95 % interval':>25} {'relative':>9}"]
    for p in PARAM_NAMES:
        lo, hi = res.interval95[p]
        rel = res.relative_half_interval(p)
        if not np.isfinite(res.estimate[p]):
            lines.append(f"{p:<10} {'not excited':>11}")
            continue
        lines.append(f"{p:<10} {res.estimate[p]:>11.5g} {f'[{lo:.5g}, {hi:.5g}]':>25} {f'±{rel:.1%}':>9}")
    s, w, y = res.residual_rms
    lines.append(f"{res.n_samples} samples in {res.n_windows} windows; condition number {res.condition:.3g}; "
                 f"residual RMS surge {s:.3g} N s, sway {w:.3g} N s, yaw {y:.3g} N m s")
    lines += [f"problem: {p}" for p in res.problems] or ["no problem found"]
    return lines


def vessel_yaml(res: Identification) -> str:
    """A fleet file's ``vessel:`` block of the estimates (a parameter not excited is left out, so the fleet
    file's default stands), the problems as comments above it."""
    block = {p: float(f"{res.estimate[p]:.6g}") for p in PARAM_NAMES if np.isfinite(res.estimate[p])}
    notes = "".join(f"# problem: {p}\n" for p in res.problems)
    return notes + yaml.safe_dump({"vessel": block}, sort_keys=False, default_flow_style=None)


def identify_recorded(t, theta, r, vx, vy, F, T, current=(0.0, 0.0), lag: bool = True,
                      window_s: float = DEFAULT_WINDOW_S):
    """Identify from recorded telemetry (ground velocity, heading, yaw rate) and forces: u, v through the water
    by ``body_velocities``, then ``identify_with_lag`` (or ``identify`` with ``lag`` False). Returns (fit, tau, u, v)."""
    from usvctl.core.identification import body_velocities, identify_with_lag

    u, v, _ = body_velocities(t, theta, r, vx, vy, current)
    if lag:
        lf = identify_with_lag(t, u, v, r, F, T, window_s)
        return lf.fit, lf.tau, u, v
    return identify(t, u, v, r, F, T, window_s=window_s), None, u, v


def fleet_yaml(res: Identification, lag_s: float | None = None) -> str:
    """``vessel_yaml`` plus, when a thruster lag was fitted, an ``actuators: {lag_s: ...}`` block (merge it into
    the boat's actuators). The thrust gain is not written: with F, T known only from the thrust curve, Eq. 1 is
    homogeneous in (m, d, F, T) and the gain is one with the masses (module docstring of core.identification)."""
    text = vessel_yaml(res)
    if lag_s is not None:
        text += yaml.safe_dump({"actuators": {"lag_s": float(f"{lag_s:.3g}")}}, sort_keys=False,
                               default_flow_style=None)
    return text
