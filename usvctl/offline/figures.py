"""PNG figures of a simulated scenario, like those of the seed report's Section 4.

``write_figures(result, out_dir)`` writes these files and returns their paths (the last three only
when some boat is controlled):

- ``paths.png``   -- paths of all boats (x East, y North) with heading ticks and the formation drawn at
  the start, at the start and end of every shape change and at the end: seed Fig. 4 (l-psi, circle),
  Fig. 7 (l-l, line) and Fig. 10-13 (six boats, formation changes);
- ``outputs.png`` -- each follower's two controlled outputs (l, psi or l1, l2) against time, the
  desired values dashed: seed Fig. 5 (l-psi) and Fig. 8 (l-l);
- ``forces.png``  -- driving force F and steering torque T of every controlled boat (no seed figure);
- ``delta.png``   -- heading difference delta = wrap(theta_neighbour1 - theta_boat) of every follower:
  seed Fig. 6 (l-psi) and Fig. 9 (l-l).

matplotlib is imported only inside ``write_figures`` (Agg backend), so importing this module is cheap.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from usvctl.core.frames import offset_point

DPI = 120
FOLLOWER_LAWS = ("lpsi", "ll")


def _wrap_deg(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _unwrap(a: np.ndarray) -> np.ndarray:
    """np.unwrap over the finite samples (a law's guard may report NaN outputs)."""
    out, ok = a.copy(), np.isfinite(a)
    out[ok] = np.unwrap(a[ok])
    return out


def _nice(x: float) -> float:
    """The largest of 1, 2, 5 x 10^k not above x."""
    k = 10.0 ** math.floor(math.log10(x))
    return max(m * k for m in (1, 2, 5) if m * k <= x)


def _changes(result) -> list[tuple[float, float]]:
    """(start, end) of every shape change; a ``step`` change ends where it starts."""
    schedule = result.scenario.formation.schedule[1:]
    return [(c.at, c.at + (0.0 if c.profile == "step" else c.over)) for c in schedule]


def _instants(result) -> list[float]:
    """Start, start and end of every shape change, end (within the recorded time)."""
    t0, t1 = float(result.t[0]), float(result.t[-1])
    times = [t0]
    for start, end in _changes(result):
        times += [start, end]
    times.append(t1)
    out: list[float] = []
    for t in times:
        if t0 <= t <= t1 and all(abs(t - s) > 1e-6 for s in out):
            out.append(t)
    return out


def _shade_changes(ax, result) -> None:
    for start, end in _changes(result):
        ax.axvspan(start, max(end, start + 0.2), color="0.88", zorder=0, lw=0)


def _label(boat) -> str:
    law = {"virtual": "virtual leader", "track": "tracks path", "lpsi": "l-psi", "ll": "l-l"}[boat.law]
    to = f" to {' & '.join(map(str, boat.neighbours))}" if boat.neighbours else ""
    return f"boat {boat.id} ({law}{to})"


def _paths(plt, result, path: Path) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.colors import to_rgb

    sc, t, X = result.scenario, result.t, result.states
    span = lambda a: max(float(np.nanmax(a) - np.nanmin(a)), 1.0)  # noqa: E731  (a diverged run ends in NaN)
    wx, wy = span(X[:, :, 0]), span(X[:, :, 1])
    h = float(np.clip(8.0 * wy / wx, 3.5, 8.0))           # axes about as long as the data in each direction
    fig, ax = plt.subplots(figsize=(1.5 + float(np.clip(h * wx / wy, 6.0, 8.0)), 1.5 + h))
    tick_len = 0.02 * max(wx, wy)
    tick_dt = _nice(max(t[-1] - t[0], 1e-3) / 60.0)
    step = max(1, int(round(tick_dt / max(np.median(np.diff(t)), 1e-9)))) if len(t) > 1 else 1
    for k, b in enumerate(sc.boats):
        col = f"C{k % 10}"  # the same colour per boat in every figure
        x, y, th = X[:, k, 0], X[:, k, 1], X[:, k, 2]
        ax.plot(x, y, "--" if b.law == "virtual" else "-", color=col, lw=1.2, label=_label(b))
        ends = (0, -1) if math.hypot(x[-1] - x[0], y[-1] - y[0]) > 0.03 * max(wx, wy) else (0,)
        for i in ends:
            ax.annotate(str(b.id), (x[i], y[i]), xytext=(4, 4), textcoords="offset points", color=col,
                        fontsize=9, fontweight="bold")
        if b.law != "virtual":  # a virtual leader's heading is tangent to its path (seed Eq. 15)
            s = slice(None, None, step)
            dx, dy = 0.5 * tick_len * np.cos(th[s]), 0.5 * tick_len * np.sin(th[s])
            segs = np.stack([np.stack([x[s] - dx, y[s] - dy], -1), np.stack([x[s] + dx, y[s] + dy], -1)], 1)
            dark = tuple(0.55 * c for c in to_rgb(col))  # darker than the path, so visible along it
            ax.add_collection(LineCollection(segs, colors=[dark], lw=1.3, zorder=2))
    for ti in _instants(result):
        i = int(np.argmin(np.abs(t - ti)))
        P = X[i]
        for k, b in enumerate(sc.boats):
            if b.law not in FOLLOWER_LAWS:
                continue
            # the law measures from each neighbour's centre of mass to the follower's point p
            px, py = offset_point(P[k, 0], P[k, 1], P[k, 2], b.d)
            for j in b.neighbours:
                q = P[result.column(j)]
                ax.plot([q[0], px], [q[1], py], color="0.35", lw=0.8, zorder=1)
        ax.plot(P[:, 0], P[:, 1], "o", ms=3.5, color="k", zorder=3)
        top = int(np.argmax(P[:, 1]))
        ax.annotate(f"t = {t[i]:.0f} s", (P[top, 0], P[top, 1]), xytext=(0, 8), textcoords="offset points",
                    ha="center", fontsize=8, color="0.3")
    ax.plot([], [], color="0.35", lw=0.8, label="formation (neighbour to point p)")
    ax.set_aspect("equal", adjustable="datalim")
    _finish(plt, fig, ax, path, "x East [m]", "y North [m]",
            f"{sc.name}: paths, headings every {tick_dt:g} s, formation at marked instants", "best")


def _finish(plt, fig, ax, path: Path, xlabel: str, ylabel: str, title: str, legend_at: str) -> None:
    """Labels, grid and legend of a one-axes figure, then the PNG."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc=legend_at)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _outputs(plt, result, followers, path: Path) -> None:
    t = result.t
    fig, axes = plt.subplots(len(followers), 2, figsize=(10, 1.0 + 2.0 * len(followers)), sharex=True,
                             squeeze=False)
    for row, b in zip(axes, followers):
        y = np.array(result.boats[b.id].outputs, dtype=float)
        yd = np.array(result.boats[b.id].desired, dtype=float)
        if b.law == "lpsi":
            psi, psid = _unwrap(y[:, 1]), _unwrap(yd[:, 1])
            both = np.flatnonzero(np.isfinite(psi) & np.isfinite(psid))
            if both.size:  # put the output on the desired value's branch where they last both exist
                psi -= 2 * np.pi * np.round((psi[both[-1]] - psid[both[-1]]) / (2 * np.pi))
            y, yd = np.column_stack([y[:, 0], np.degrees(psi)]), np.column_stack([yd[:, 0], np.degrees(psid)])
            names = [(f"l{b.neighbours[0]}{b.id}", "m"), (f"psi{b.neighbours[0]}{b.id}", "deg")]
        else:
            names = [(f"l{j}{b.id}", "m") for j in b.neighbours]
        for c, ax in enumerate(row):
            _shade_changes(ax, result)
            ax.plot(t, y[:, c], color="C0", lw=1.3, label=names[c][0])
            ax.plot(t, yd[:, c], "--", color="C3", lw=1.1, label=f"{names[c][0]} desired")
            ax.set_ylabel(f"{names[c][0]} [{names[c][1]}]")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        row[0].set_title(_label(b), fontsize=9, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(f"{result.scenario.name}: controlled outputs (shaded: shape change)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _forces(plt, result, path: Path) -> None:
    t, sc = result.t, result.scenario
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    for k, b in enumerate(sc.boats):
        if b.law == "virtual":
            continue
        for ax, applied, asked in ((a1, result.F, result.F_law), (a2, result.T, result.T_law)):
            line, = ax.plot(t, applied[:, k], lw=1.1, color=f"C{k % 10}", label=f"boat {b.id}")
            if not np.allclose(applied[:, k], asked[:, k], equal_nan=True):  # the mixer saturated
                ax.plot(t, asked[:, k], ":", lw=1.0, color=line.get_color(), label=f"boat {b.id} law asked")
    for ax, name in ((a1, "driving force F [N]"), (a2, "steering torque T [N m]")):
        _shade_changes(ax, result)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right", ncol=2)
    a2.set_xlabel("time [s]")
    a1.set_title(f"{sc.name}: applied force and torque (shaded: shape change)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _delta(plt, result, followers, path: Path) -> None:
    t, X = result.t, result.states
    fig, ax = plt.subplots(figsize=(10, 4.5))
    _shade_changes(ax, result)
    for b in followers:
        j = b.neighbours[0]
        d = _wrap_deg(np.degrees(X[:, result.column(j), 2] - X[:, result.column(b.id), 2]))
        ax.plot(t, d, lw=1.2, color=f"C{result.column(b.id) % 10}",
                label=f"delta{j}{b.id} = theta{j} - theta{b.id}")
    ax.axhline(0.0, color="0.5", lw=0.8)
    _finish(plt, fig, ax, path, "time [s]", "heading difference delta [deg]",
            f"{result.scenario.name}: heading difference to the first neighbour (shaded: shape change)", "upper right")


def write_figures(result, out_dir) -> list[Path]:
    """Write paths.png, forces.png (if a boat is controlled), outputs.png and delta.png (if a boat
    follows neighbours) into out_dir (created if needed); return the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    followers = [b for b in result.scenario.boats if b.law in FOLLOWER_LAWS]
    written = [out / "paths.png"]
    _paths(plt, result, written[0])
    if followers:
        written.append(out / "outputs.png")
        _outputs(plt, result, followers, written[-1])
    if any(b.law != "virtual" for b in result.scenario.boats):
        written.append(out / "forces.png")
        _forces(plt, result, written[-1])
    if followers:
        written.append(out / "delta.png")
        _delta(plt, result, followers, written[-1])
    return written
