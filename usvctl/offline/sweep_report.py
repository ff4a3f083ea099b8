"""What ``usvctl check --sweep --out DIR`` writes: ``sweep.csv`` (one row per point) and ``envelope.png`` (the
points over the swept axes, sound or not; matplotlib, Agg backend, imported only here)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from usvctl.offline.sweep import AXES, Axis, PointResult

MAX_PANELS = 16
FLOOR_M = 1e-6   # the log axis's floor for an error of exactly 0
_LOOK = {"sound": ("o", "tab:green"), "fail": ("X", "tab:red"), "invalid": ("s", "tab:gray")}


def write_csv(results: list[PointResult], axes: list[Axis], path: Path) -> None:
    names = [a.name for a in axes]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(names + ["verdict", "worst_final_error_m", "problem"])
        for r in results:
            w.writerow([repr(r.point[n]) for n in names] + [r.verdict, repr(r.worst_error_m), r.problem])


def _label(name: str) -> str:
    return f"{name} [{AXES[name][0]}]"


def write_envelope(results: list[PointResult], axes: list[Axis], tolerance_l: float, path: Path) -> str | None:
    """The envelope figure; returns why it was not drawn (no axis varies, or too many panels), else None.

    One varying axis: the worst final error against it (log scale), the file's tolerance as a line. Two or
    more: the first two varying axes as a grid of points, one panel per combination of the others."""
    varying = [a for a in axes if len(a.values) > 1]
    if not varying:
        return "a single point: no envelope to draw"
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if len(varying) == 1:
        (a,) = varying
        fig, ax = plt.subplots(figsize=(7, 4))
        for verdict, (marker, colour) in _LOOK.items():
            pts = [(r.point[a.name], r.worst_error_m) for r in results if r.verdict == verdict]
            # on the log axis: an exact 0 at the floor, an invalid point (no error) on the tolerance line
            pts = [(x, max(y, FLOOR_M) if math.isfinite(y) else tolerance_l) for x, y in pts]
            if pts:
                ax.scatter(*zip(*pts), marker=marker, color=colour, label=verdict, s=50, zorder=3)
        ax.axhline(tolerance_l, color="k", ls="--", lw=1, label=f"tolerance {tolerance_l:g} m")
        ax.set_yscale("log")
        ax.set_xlabel(_label(a.name))
        ax.set_ylabel("worst follower's final distance error [m]")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    else:
        xa, ya, rest = varying[0], varying[1], varying[2:]
        combos = [{}]
        for a in rest:
            combos = [{**c, a.name: v} for c in combos for v in a.values]
        if len(combos) > MAX_PANELS:
            return f"{len(combos)} panels (the axes after {xa.name} and {ya.name}): more than {MAX_PANELS}; see sweep.csv"
        cols = min(4, len(combos))
        rows = math.ceil(len(combos) / cols)
        fig, grid = plt.subplots(rows, cols, figsize=(3.6 * cols + 1, 3.2 * rows + 0.6), squeeze=False)
        for ax, combo in zip(grid.flat, combos):
            chosen = [r for r in results if all(math.isclose(r.point[k], v) for k, v in combo.items())]
            for verdict, (marker, colour) in _LOOK.items():
                pts = [(r.point[xa.name], r.point[ya.name]) for r in chosen if r.verdict == verdict]
                if pts:
                    ax.scatter(*zip(*pts), marker=marker, color=colour, label=verdict, s=60)
            ax.set_xlabel(_label(xa.name))
            ax.set_ylabel(_label(ya.name))
            ax.set_title(", ".join(f"{k}={v:g}" for k, v in combo.items()) or "every point", fontsize=9)
            ax.grid(True, alpha=0.3)
        for ax in list(grid.flat)[len(combos):]:
            ax.set_visible(False)
        handles = {h.get_label(): h for ax in grid.flat for h in ax.collections}
        fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=len(handles), fontsize=8)
    fig.suptitle("check --sweep: where the maneuver is sound")
    fig.tight_layout(rect=(0, 0.06 if len(varying) > 1 else 0, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None
