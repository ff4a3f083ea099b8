"""``usvctl check --sweep``: the maneuver of a file flown on a grid of waters, speeds and starts, one ``check``
per point, on every core: which of them it survives (its envelope).

A sweep is axes with values, ``current=0:0.6,wind=0:10:3,speed=0.5:3`` (``lo:hi`` with ``steps`` values, or
``lo:hi:n``, or one value), and every combination of them is one point. A point is the file with only the
swept quantities replaced:

- ``current`` [m/s]: the speed of the uniform current, flowing to ``current_to`` [deg, compass: 90 = flowing
  east]; without that axis, in the direction of the file's current, or east when the file has none (its
  slow variation, ``vary``, is kept);
- ``wind`` [m/s]: the wind speed, blowing from ``wind_from`` [deg, compass]; without that axis, from the file's
  ``from_deg`` (its ``coeff`` is kept);
- ``speed`` [m/s]: the speed of every leader's path (``trajectory.speed``; a circle keeps its sense);
- ``offset`` [m]: how far each follower that starts at ``initial.slot_offset`` starts from its slot, along the
  file's offset (straight astern where the file starts it on the slot).

Each point is judged exactly as ``usvctl check`` judges the file (``check.verdict``): the same plant, laws,
estimator and safety layer (``usvctl.offline.sim``). A point whose file the configuration refuses (a path
at speed 0, boats started on each other) is reported invalid with the reason.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

from usvctl.config import ConfigError, scenario_from_dict

AXES = {   # name: (unit, what it sets), in the order a table lists them
    "current": ("m/s", "current speed"),
    "current_to": ("deg", "direction the current flows to (compass)"),
    "wind": ("m/s", "wind speed"),
    "wind_from": ("deg", "direction the wind blows from (compass)"),
    "speed": ("m/s", "leaders' path speed"),
    "offset": ("m", "followers' start distance from their slots"),
}
NON_NEGATIVE = ("current", "wind", "speed", "offset")
MAX_POINTS = 10000
MAX_STEPS = 101


class SweepError(ValueError):
    """A ``--sweep`` that cannot be flown; the message names the axis and what is wrong."""


@dataclass(frozen=True)
class Axis:
    name: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class PointResult:
    """One point of a sweep: its values, the verdict (``sound``, ``fail`` or ``invalid``), the first problem
    check found (or why the file was refused), the worst follower's final distance error [m], and the plant's
    boat-steps."""

    point: dict
    verdict: str
    problem: str
    worst_error_m: float
    boat_steps: int


def parse_sweep(spec: str, steps: int = 4) -> list[Axis]:
    """``name=lo:hi[:n],name=value,...`` as axes (``steps`` values where ``n`` is not given)."""
    if not 2 <= steps <= MAX_STEPS:
        raise SweepError(f"--steps must be 2..{MAX_STEPS}, not {steps}")
    axes: list[Axis] = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            raise SweepError(f"empty axis in {spec!r} (axes are separated by single commas)")
        name, eq, values = item.partition("=")
        name = name.strip()
        if not eq:
            raise SweepError(f"{item!r}: an axis is name=lo:hi[:n] or name=value")
        if name not in AXES:
            raise SweepError(f"unknown axis {name!r}; the axes are {', '.join(AXES)}")
        if any(a.name == name for a in axes):
            raise SweepError(f"axis {name!r} given twice")
        parts = values.split(":")
        if len(parts) > 3:
            raise SweepError(f"{item!r}: at most lo:hi:n")
        try:
            nums = [float(p) for p in parts[:2]]
        except ValueError:
            raise SweepError(f"{item!r}: {values!r} is not a number or lo:hi[:n]") from None
        if not all(math.isfinite(x) for x in nums):
            raise SweepError(f"{item!r}: values must be finite")
        if name in NON_NEGATIVE and min(nums) < 0:
            raise SweepError(f"{item!r}: a {AXES[name][1]} is not negative")
        if len(parts) == 1:
            axes.append(Axis(name, (nums[0],)))
            continue
        lo, hi = nums
        if hi < lo:
            raise SweepError(f"{item!r}: hi {hi:g} is below lo {lo:g}")
        if len(parts) == 3:
            try:
                n = int(parts[2])
            except ValueError:
                raise SweepError(f"{item!r}: the count {parts[2]!r} is not a whole number") from None
            if not 2 <= n <= MAX_STEPS:
                raise SweepError(f"{item!r}: the count must be 2..{MAX_STEPS}")
        else:
            n = steps
        if hi == lo:
            raise SweepError(f"{item!r}: lo and hi are equal; give one value ({name}={lo:g})")
        axes.append(Axis(name, tuple(float(f"{lo + (hi - lo) * i / (n - 1):.12g}") for i in range(n))))  # 0.2,
        # not 0.19999999999999998, in the table and the csv
    total = math.prod(len(a.values) for a in axes)
    if total > MAX_POINTS:
        raise SweepError(f"{total} points (the product of the axes' counts) is more than {MAX_POINTS}")
    return axes


def points(axes: list[Axis]) -> list[dict]:
    """Every combination of the axes' values, the last axis varying fastest."""
    return [dict(zip([a.name for a in axes], combo)) for combo in itertools.product(*[a.values for a in axes])]


def _number(v, default: float = 0.0) -> float | None:
    """A file's number as a float (missing: ``default``), or None for anything else (validation names it)."""
    if v is None:
        return default
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _compass(east: float, north: float) -> float:
    return math.degrees(math.atan2(east, north)) % 360.0


def apply_point(data: dict, point: dict) -> dict:
    """The file's mapping (parsed, not yet validated) with the point's values in it (module docstring)."""
    d = copy.deepcopy(data)
    if not isinstance(d, dict):
        return d   # scenario_from_dict says what is wrong with it
    if "current" in point or "current_to" in point:
        env = d.setdefault("environment", {}) if isinstance(d.get("environment", {}), dict) else {}
        cur = env.setdefault("current", {}) if isinstance(env.get("current", {}), dict) else {}
        east, north = _number(cur.get("east")), _number(cur.get("north"))
        if east is None or north is None:
            return d   # not numbers: the file's own error, named by scenario_from_dict
        speed = point.get("current", math.hypot(east, north))
        to = point.get("current_to", _compass(east, north) if (east or north) else 90.0)
        cur["east"], cur["north"] = speed * math.sin(math.radians(to)), speed * math.cos(math.radians(to))
    if "wind" in point or "wind_from" in point:
        env = d.setdefault("environment", {}) if isinstance(d.get("environment", {}), dict) else {}
        wind = env.setdefault("wind", {}) if isinstance(env.get("wind", {}), dict) else {}
        if "wind" in point:
            wind["speed"] = point["wind"]
        if "wind_from" in point:
            wind["from_deg"] = point["wind_from"] % 360.0
    for b in d.get("boats") or []:
        if not isinstance(b, dict):
            continue
        path = b.get("trajectory")
        if "speed" in point and isinstance(path, dict) and "speed" in path:
            sense = -1.0 if (_number(path["speed"]) or 0.0) < 0 else 1.0
            path["speed"] = sense * point["speed"]
        if "offset" in point and b.get("law") in ("lpsi", "ll"):
            init = b.setdefault("initial", {}) if isinstance(b.get("initial", {}), dict) else {}
            if {"x", "y", "heading_deg"} & set(init):
                continue   # an absolute start: not a slot's offset
            off = init.get("slot_offset", (0.0, 0.0))
            if not (isinstance(off, (list, tuple)) and len(off) == 2 and None not in map(_number, off)):
                continue   # the file's own error, named by scenario_from_dict
            ox, oy = map(float, off)
            norm = math.hypot(ox, oy)
            ux, uy = (ox / norm, oy / norm) if norm > 0 else (-1.0, 0.0)
            init["slot_offset"] = [point["offset"] * ux, point["offset"] * uy]
    return d


def describe(point: dict) -> str:
    return " ".join(f"{k}={v:g}" for k, v in point.items())


def fly_point(data: dict, source: str, point: dict) -> PointResult:
    """One point: the file with the point's values, flown and judged as ``usvctl check`` does."""
    from usvctl.offline import metrics
    from usvctl.offline.check import verdict
    from usvctl.offline.sim import simulate

    try:
        sc = scenario_from_dict(apply_point(data, point), f"{source} at {describe(point)}")
    except ConfigError as exc:
        return PointResult(point, "invalid", str(exc), math.nan, 0)
    result = simulate(sc)
    sound, lines = verdict(result)
    problem = "" if sound else next((ln for ln in lines if "FAIL" in ln), lines[-1])
    followers = [m for m in metrics.compute(result)["boats"].values() if m["law"] in ("lpsi", "ll")]
    worst = max((abs(m["final_errors"][0]) for m in followers), default=math.nan)
    hulls = sum(1 for b in sc.boats if b.law != "virtual")
    return PointResult(point, "sound" if sound else "fail", problem, worst, hulls * result.plant_steps)


def jobs_for(jobs: int | None, n_points: int) -> int:
    """The processes a sweep of n points runs: ``jobs``, by default one per core, never more than the points."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(jobs or cores, n_points))


def sweep(data: dict, source: str, axes: list[Axis], jobs: int | None = None, progress=None) -> list[PointResult]:
    """Every point of the axes, ``jobs`` processes at a time (default: every core), in ``points`` order;
    ``progress(done, total, result)`` as each point ends."""
    todo = points(axes)
    jobs = jobs_for(jobs, len(todo))
    results: list[PointResult | None] = [None] * len(todo)
    if jobs == 1:
        for i, p in enumerate(todo):
            results[i] = fly_point(data, source, p)
            if progress is not None:
                progress(i + 1, len(todo), results[i])
        return results
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(fly_point, data, source, p): i for i, p in enumerate(todo)}
        try:
            for done, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                if progress is not None:
                    progress(done, len(todo), results[futures[fut]])
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return results


def table(results: list[PointResult]) -> list[str]:
    """One line per point: the values, the verdict, the worst final error and the first problem."""
    lines = []
    for r in results:
        worst = f"{r.worst_error_m:.3f} m" if math.isfinite(r.worst_error_m) else "-"
        line = f"{describe(r.point)}: {r.verdict}, worst final error {worst}"
        lines.append(line + (f"; {r.problem}" if r.problem else ""))
    return lines


class Timer:
    """Wall time of a sweep and its throughput: boat-steps per second per process."""

    def __init__(self):
        self.start = time.perf_counter()

    def summary(self, results: list[PointResult], jobs: int) -> str:
        wall = time.perf_counter() - self.start
        steps = sum(r.boat_steps for r in results)
        sound = sum(r.verdict == "sound" for r in results)
        invalid = sum(r.verdict == "invalid" for r in results)
        per_core = steps / wall / jobs if wall > 0 else math.nan
        return (f"{sound} of {len(results)} points sound" + (f", {invalid} invalid" if invalid else "")
                + f"; {steps:.3g} boat-steps in {wall:.1f} s on {jobs} process{'es' if jobs > 1 else ''}"
                  f" ({per_core:.3g} boat-steps/s per process)")
