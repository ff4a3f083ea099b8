"""Figures of merit of a run (``metrics.json``) and the verdict on its internal dynamics (``usvctl check``).

The laws make the outputs converge by construction (Eq. 8, 31); what they do not control is the zero
dynamics, heading and sway (seed Sec. 3.2, 3.4), which are only locally stable. A boat is judged:
- ``non_finite``: its state stopped being a number;
- ``turned_over``: its heading left the neighbour's by more than 90 degrees more than it started with
  (the heading difference delta of Eq. 18 / 23 escaped its equilibrium, the boat is turning round);
- ``astern``: it moved backwards (u < -0.1 m/s) for more than 1 s: with d > 0 the zero dynamics are
  unstable in backward motion (the seed's stability argument assumes forward motion), so this is
  where divergence begins;
- ``spinning`` / ``sway``: |r| or |v| beyond the limits of the scenario's ``check`` section;
- ``not_settled``: the heading still moving about the zero dynamics' equilibrium of the moment (range of
  theta - theta_e > 0.05 rad over the last 10 % of the run; ``zero_dynamics.steady_heading``), so a
  fleet that ends in a turn of changing curvature is judged against where its headings should be;
- ``not_converged``: output errors over the last 2 s (RMS) beyond the scenario tolerance;
- ``saturated``: the actuators saturated more than ``max_saturated_fraction`` of the time;
- ``close_quarters``: its centre came within ``min_separation`` (the ``check`` section's, else the
  ``safety`` section's: 2 m by default) of another hull's centre (a virtual vehicle is no hull);
- ``mirror_side``: an l-l boat ended on the other mirror solution than its configured ``side`` (the
  law holds both distances on either side; only the start decides which one it reaches).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from usvctl.core import laws, zero_dynamics
from usvctl.core.frames import offset_point
from usvctl.core.safety import CONTACT_HYSTERESIS
from usvctl.offline.sim import SimResult

ASTERN_SPEED = -0.1      # m/s
ASTERN_TIME = 1.0        # s
TURN_OVER = math.pi / 2  # rad beyond the starting heading difference
SETTLE_RANGE = 0.05      # rad over the last 10 % of the run
DEFAULT_MAX_R = 3.0      # rad/s
DEFAULT_MAX_SATURATED = 0.2
CONVERGENCE_WINDOW_S = 2.0    # "converged" is judged on the RMS error over the run's last seconds


def _flown(result: SimResult, boat_id: int):
    """The boat as it flies at the end of the run: its role's law, neighbours and side after an ``assign: auto``
    change (``Formation.member``), the file's otherwise."""
    b = result.scenario.boat(boat_id)
    if not len(result.t):
        return b
    m = result.scenario.formation.member(boat_id, float(result.t[-1]))
    if (m.law, tuple(m.neighbours), m.side) == (b.law, tuple(b.neighbours), b.side):
        return b
    return replace(b, law=m.law, neighbours=tuple(m.neighbours), side=m.side)


def _delta(result: SimResult, boat_id: int) -> np.ndarray | None:
    """Unwrapped heading difference wrap(theta_neighbour - theta_boat) against time, or None for leaders."""
    b = _flown(result, boat_id)
    if not b.neighbours:
        return None
    k, j = result.column(boat_id), result.column(b.neighbours[0])
    raw = result.states[:, j, 2] - result.states[:, k, 2]
    return np.unwrap((raw + math.pi) % (2 * math.pi) - math.pi)


def _off_equilibrium(result: SimResult, boat_id: int) -> np.ndarray:
    """Unwrapped theta - theta_e against time: the boat's heading from the zero dynamics' equilibrium of
    the moment (``zero_dynamics.steady_heading``: the velocity of its point p through the water, the
    formation turning at its first neighbour's rate). Where no equilibrium exists (p at rest, a turn too
    tight for d) the heading difference to that neighbour stands in, as the seed's Eq. 24 / 39 would."""
    b = _flown(result, boat_id)
    x = result.states[:, result.column(boat_id), :]
    th, u, v, r = x[:, 2], x[:, 3], x[:, 4], x[:, 5]
    c, s = np.cos(th), np.sin(th)
    vpx = u * c - v * s - b.d * r * s            # d/dt of p = (x, y) + d (cos, sin) theta, through the water
    vpy = u * s + v * c + b.d * r * c
    omega = result.states[:, result.column(b.neighbours[0]), 5]
    theta_e = zero_dynamics.steady_heading(b.vessel, b.d, vpx, vpy, omega)
    raw = np.where(np.isfinite(theta_e), th - theta_e, -_delta(result, boat_id))
    return np.unwrap((raw + math.pi) % (2 * math.pi) - math.pi)


def _tolerances(result: SimResult, law: str) -> tuple[float, float]:
    sc = result.scenario
    return (sc.tolerance_l, sc.tolerance_angle if law == "lpsi" else sc.tolerance_l)


def settling_time(t: np.ndarray, errors: np.ndarray, tol: tuple[float, float]) -> float | None:
    """Earliest time after which both |e_i| <= tol_i until the end; None if the end is outside."""
    inside = (np.abs(errors[:, 0]) <= tol[0]) & (np.abs(errors[:, 1]) <= tol[1])
    if not inside.size or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(t[0] if not outside.size else t[min(outside[-1] + 1, len(t) - 1)])


def judge(result: SimResult, boat_id: int) -> list[tuple[float, str, str]]:
    """Problems of one boat as (time, kind, explanation), earliest first; empty when it is sound (judged in
    the role it flies at the end, ``_flown``)."""
    sc = result.scenario
    b = _flown(result, boat_id)
    if b.law == "virtual":
        return []
    k = result.column(boat_id)
    t, x = result.t, result.states[:, k, :]
    limits = sc.check_limits
    found: list[tuple[float, str, str]] = []
    bad = ~np.all(np.isfinite(x), axis=1)
    if bad.any():
        return [(float(t[np.argmax(bad)]), "non_finite", "the state stopped being finite")]
    delta = _delta(result, boat_id)
    if delta is not None:
        off = np.abs(delta - delta[0]) > abs(delta[0]) + TURN_OVER
        if off.any():
            i = int(np.argmax(off))
            found.append((float(t[i]), "turned_over", f"heading {math.degrees(delta[i]):.0f} deg off its neighbour's "
                                                      "(zero dynamics left their equilibrium)"))
        tail = slice(int(0.9 * len(delta)), None)
        off_eq = _off_equilibrium(result, boat_id)[tail]
        if off_eq.size and np.ptp(off_eq) > SETTLE_RANGE:
            found.append((float(t[-1]), "not_settled", f"heading still moving about its equilibrium over the "
                                                       f"last 10 % ({math.degrees(np.ptp(off_eq)):.1f} deg)"))
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    astern = x[:, 3] < ASTERN_SPEED
    run = _longest_run(astern)
    if run[1] * dt > ASTERN_TIME:
        found.append((float(t[run[0]]), "astern", f"moves astern for {run[1] * dt:.1f} s (min u "
                                                  f"{x[:, 3].min():.2f} m/s): unstable zero dynamics"))
    max_r = limits.get("max_abs_r", DEFAULT_MAX_R)
    if np.abs(x[:, 5]).max() > max_r:
        i = int(np.argmax(np.abs(x[:, 5]) > max_r))
        found.append((float(t[i]), "spinning", f"|r| = {abs(x[i, 5]):.2f} rad/s > {max_r} rad/s"))
    if "max_sway" in limits and np.abs(x[:, 4]).max() > limits["max_sway"]:
        i = int(np.argmax(np.abs(x[:, 4]) > limits["max_sway"]))
        found.append((float(t[i]), "sway", f"|v| = {abs(x[i, 4]):.2f} m/s > {limits['max_sway']} m/s"))
    if b.law in ("lpsi", "ll"):
        errors = np.asarray(result.boats[boat_id].errors)
        last = errors[t >= t[-1] - CONVERGENCE_WINDOW_S]
        e = np.sqrt(np.nanmean(last ** 2, axis=0)) if np.isfinite(last).any() else np.full(2, math.nan)
        tol = _tolerances(result, b.law)
        if not (e[0] <= tol[0] and e[1] <= tol[1]):
            found.append((float(t[-1]), "not_converged", f"errors over the last {CONVERGENCE_WINDOW_S:g} s (RMS) "
                                                         f"{e[0]:.3g}, {e[1]:.3g} beyond tolerance {tol[0]:g}, {tol[1]:g}"))
    modes = result.boats[boat_id].modes
    if b.law == "ll" and (not modes or modes[-1] == "none"):   # a re-attached boat flies to other neighbours
        a, c = result.column(b.neighbours[0]), result.column(b.neighbours[1])
        xa, xc = result.states[-1, a], result.states[-1, c]
        px, py = offset_point(x[-1, 0], x[-1, 1], x[-1, 2], b.d)
        side = laws.ll_side(px, py, xa[0], xa[1], xc[0], xc[1])
        if side != b.side:
            found.append((float(t[-1]), "mirror_side", f"ended {side} of the line {b.neighbours[0]} -> "
                                                       f"{b.neighbours[1]}, configured {b.side}"))
    sat = float(np.mean(result.boats[boat_id].saturated))
    max_sat = limits.get("max_saturated_fraction", DEFAULT_MAX_SATURATED)
    if sat > max_sat:
        i = int(np.argmax(result.boats[boat_id].saturated))
        found.append((float(t[i]), "saturated", f"actuators saturated {100 * sat:.0f} % of the time "
                                                f"(limit {100 * max_sat:.0f} %)"))
    min_sep = limits.get("min_separation", result.scenario.safety.min_separation)
    others = [j for j in _hulls(result) if j != k]
    if others:
        gaps = np.hypot(*(result.states[:, others, :2] - x[:, None, :2]).transpose(2, 0, 1))
        close = np.nanmin(gaps, axis=1) < min_sep
        if close.any():
            i = int(np.argmax(close))
            j = others[int(np.nanargmin(gaps[i]))]
            found.append((float(t[i]), "close_quarters", f"{gaps[i].min():.2f} m from boat {result.ids[j]} "
                                                         f"(< {min_sep:g} m)"))
    return sorted(found)


def _hulls(result: SimResult) -> list[int]:
    """Columns of the real boats (a virtual vehicle is no hull)."""
    return [result.column(b.id) for b in result.scenario.boats if b.law != "virtual"]


def separations(result: SimResult) -> dict:
    """The fleet's closest approach and its hull contacts (centres closer than 2 ``safety.hull_radius``).

    A contact is an event from the instant a pair comes closer than contact distance until it is again
    beyond it by ``CONTACT_HYSTERESIS`` (the SITL's rule, so a scrape is one event): {t_start, t_end (None:
    still in contact at the end), pair, min_m, min_at}. ``min_m`` is the smallest distance between any two
    centres over the run (a diverged hull, NaN, is left out)."""
    cols = _hulls(result)
    touch = result.scenario.safety.contact_distance
    out = {"min_m": None, "pair": None, "t": None, "contact_m": touch, "contacts": []}
    if len(cols) < 2 or not len(result.t):
        return out
    xy = result.states[:, cols, :2]
    i, j = np.triu_indices(len(cols), 1)
    gaps = np.hypot(xy[:, i, 0] - xy[:, j, 0], xy[:, i, 1] - xy[:, j, 1])     # (K, pairs)
    if np.isfinite(gaps).any():
        k, q = np.unravel_index(np.nanargmin(gaps), gaps.shape)
        out.update(min_m=float(gaps[k, q]), pair=[result.ids[cols[i[q]]], result.ids[cols[j[q]]]], t=float(result.t[k]))
    release = touch * (1.0 + CONTACT_HYSTERESIS)
    t = result.t
    gaps = np.nan_to_num(gaps, nan=np.inf)
    for q in np.flatnonzero((gaps < touch).any(axis=0)):
        pair = sorted((result.ids[cols[i[q]]], result.ids[cols[j[q]]]))
        event = None
        for k, g in enumerate(gaps[:, q]):
            if event is None and g < touch:
                event = {"t_start": float(t[k]), "t_end": None, "pair": pair, "min_m": float(g), "min_at": float(t[k])}
            elif event is not None:
                if g < event["min_m"]:
                    event["min_m"], event["min_at"] = float(g), float(t[k])
                if g > release:
                    event["t_end"] = float(t[k])
                    out["contacts"].append(event)
                    event = None
        if event is not None:
            out["contacts"].append(event)
    out["contacts"].sort(key=lambda c: c["t_start"])
    return out


def _safety_share(t: np.ndarray, active: list) -> dict:
    """How long this boat's safety layer changed its law's output, from when, and against whom."""
    hit = np.array([bool(a) for a in active])
    if not hit.any():
        return {"active_fraction": 0.0, "active_s": 0.0, "first_t": None, "against": []}
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return {"active_fraction": float(np.mean(hit)), "active_s": float(hit.sum() * dt),
            "first_t": float(t[np.argmax(hit)]), "against": sorted({j for a in active for j in a})}


def _longest_run(mask: np.ndarray) -> tuple[int, int]:
    """(start index, length) of the longest run of True."""
    best, start, cur = (0, 0), 0, 0
    for i, m in enumerate(mask):
        if m:
            if cur == 0:
                start = i
            cur += 1
            if cur > best[1]:
                best = (start, cur)
        else:
            cur = 0
    return best


def _first_and_share(t: np.ndarray, modes: list, mode: str) -> dict:
    """When a failsafe mode was first seen and the share of the recorded instants it was in."""
    hit = np.array([m == mode for m in modes])
    return {"first_t": float(t[np.argmax(hit)]), "fraction": float(np.mean(hit))}


def compute(result: SimResult) -> dict:
    """The metrics.json document of a run."""
    sc = result.scenario
    boats = {}
    for b in sc.boats:
        k = result.column(b.id)
        tr = result.boats[b.id]
        entry = {"law": b.law, "neighbours": list(b.neighbours), "d": b.d, "lambda": list(b.lam)}
        if b.law == "virtual":
            entry.update(final_errors=[], rms_errors_after_settling=[], settling_time_s=None, max_abs_F=0.0,
                         max_abs_T=0.0, saturated_fraction=0.0, diverged=False)
        else:
            e = np.asarray(tr.errors, dtype=float)
            tol = _tolerances(result, b.law) if b.law != "track" else (sc.tolerance_l, sc.tolerance_l)
            ts = settling_time(result.t, e, tol)
            rms = (np.sqrt(np.mean(e[result.t >= ts] ** 2, axis=0)).tolist() if ts is not None else None)
            problems = judge(result, b.id)
            entry.update(
                final_errors=[float(v) for v in e[-1]], rms_errors_after_settling=rms, settling_time_s=ts,
                max_abs_F=float(np.nanmax(np.abs(result.F[:, k]))), max_abs_T=float(np.nanmax(np.abs(result.T[:, k]))),
                saturated_fraction=float(np.mean(tr.saturated)),
                guards={g: int(sum(1 for x in tr.guards if x == g)) for g in set(tr.guards) if g},
                failsafe={m: _first_and_share(result.t, tr.modes, m) for m in sorted(set(tr.modes)) if m != "none"},
                safety=_safety_share(result.t, tr.safety),
                diverged=any(p[1] in ("non_finite", "turned_over", "astern", "spinning", "sway") for p in problems),
                problems=[{"t": p[0], "kind": p[1], "why": p[2]} for p in problems],
            )
        boats[str(b.id)] = entry
    return {"scenario": sc.name, "duration_s": float(result.t[-1]) if len(result.t) else 0.0, "boats": boats,
            "separation": separations(result)}
