"""The figures of issue "Hold the formation on real water": seed-6 through the SITL in rough water.

    python benchmarks/bench_water.py [--rows still,cur0.5E,...] [--columns on,off,follow] [--speedup 2]
                                     [--duration S] [--out /tmp/bench_water] [--timeout S] [--list]

Every row flies config/fleets/seed-6.yaml (the six boats of seed Table 1, rectangle to triangle behind a
virtual leader on a parabola) with an ``environment:`` (and ``truth:``) block, in up to three columns:

- ``on``: ``usvctl fleet up`` with ``compensation`` on (each daemon's Kalman filter of its boat with the
  water current and a lumped force; the row says what the estimator is told: sensor noise, latency,
  ``actuators.lag_s``);
- ``off``: ``usvctl fleet up`` with ``compensation: off`` (the seed's plain laws);
- ``follow``: an ArduPilot-Follow-style controller (benchmarks/follow_baseline.py, one process per boat in
  place of ``usvctl run``) with its gains tuned in still water (``follow_baseline.DEFAULT_GAINS``), through the
  same SITL, the same virtual leader and the same judgement (``follow_baseline.py fleet-up``, built from
  usvctl.service.fleet_up's own pieces);
- ``follow-robust`` (not in the default --columns): the same with the gains tuned in noise and lag
  (``follow_baseline.ROBUST_GAINS``).

Each run is bounded (``--timeout``; a hung fleet is killed, process by process, and reported). Per run:
the worst final error over the followers (distance outputs l, l1, l2 in metres; the l-psi boats' view
angle psi in radians), the RMS error after settling (metrics.json ``rms_errors_after_settling``, worst boat;
"n/s k" when k boats never settled inside the fleet's tolerance, 5 cm / 10 mrad), the RMS error over
t >= --rms-from s (default 20 s: the initial 1 m offsets gone; the same window for every column, so the
columns compare even where a boat never settles), whether any boat diverged, whether real time held
(``realtime.held``). The table (markdown) is printed at the end and written to DIR/table.md, with the
issue's targets met or not. Every run's folder (fleet file, logs, metrics.json, trace.csv) stays in DIR.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.config import load_scenario  # noqa: E402
from usvctl.core.model import VesselParams  # noqa: E402
from usvctl.offline.evaluate import evaluate_trace  # noqa: E402

FLEET = ROOT / "config" / "fleets" / "seed-6.yaml"
FOLLOW = ROOT / "benchmarks" / "follow_baseline.py"
COLUMNS = ("on", "off", "follow", "follow-robust")
NOISE = {"position_m": 0.3, "heading_deg": 1.0}
TARGET_FINAL = (0.05, 0.01)      # m, rad: rows without noise, compensation on
TARGET_NOISE_RMS = 0.15          # m: 0.3 m GPS noise, compensation on
TARGET_ALL_RMS = 0.20            # m: all at once, compensation on
TARGET_RATIO = 5.0               # usvctl at least this many times more accurate than the Follow-style baseline


def _model(k11, k22, k33, e11, e22, e33) -> dict:
    """truth.vessel: the seed's model (the controllers' vessel) with each parameter scaled."""
    v = VesselParams()
    return {"vessel": {"m11": v.m11 * k11, "m22": v.m22 * k22, "m33": v.m33 * k33,
                       "d11": v.d11 * e11, "d22": v.d22 * e22, "d33": v.d33 * e33}}


def _current(speed: float, to_deg: float) -> dict:
    """A current of ``speed`` flowing to the compass bearing ``to_deg`` (0 north, 90 east)."""
    a = math.radians(to_deg)
    return {"east": round(speed * math.sin(a), 6), "north": round(speed * math.cos(a), 6)}


@dataclass(frozen=True)
class Row:
    name: str
    what: str
    environment: dict = field(default_factory=dict)
    truth: dict | None = None
    compensation: object = "on"          # what the ``on`` column tells the estimator
    lag_s: float | None = None           # actuators.lag_s of the ``on`` column

    @property
    def noisy(self) -> bool:
        return bool(self.environment.get("noise"))


ROWS = [
    Row("still", "still water"),
    Row("cur0.3E", "current 0.3 m/s flowing east", {"current": _current(0.3, 90)}),
    Row("model+12-20", "truth m11, d11 +20 %, m22, d22 +15 %, m33, d33 +12 %", truth=_model(1.2, 1.15, 1.12, 1.2, 1.15, 1.12)),
    Row("noise", "GPS noise 0.3 m + heading 1 deg", {"noise": NOISE}, compensation={"noise": NOISE}),
    Row("lag-lat-loss5", "thruster lag 0.3 s + latency 0.1 s + loss 5 %",
        {"thruster_tau_s": 0.3, "latency_s": 0.1, "loss": 0.05}, compensation={"latency_s": 0.1}, lag_s=0.3),
    Row("mixed", "current 0.22 m/s (0.2 E, 0.1 S) + wind 6 m/s from W (coeff 1.5) + noise 0.3 m / 1 deg + "
                 "latency 50 ms + loss 2 % + lag 0.2 s (config/sitl/fleet-2-mismatch-env.yaml's water)",
        {"seed": 42, "current": {"east": 0.2, "north": -0.1}, "wind": {"speed": 6, "from_deg": 270, "coeff": 1.5},
         "noise": NOISE, "latency_s": 0.05, "loss": 0.02, "thruster_tau_s": 0.2},
        compensation={"latency_s": 0.05, "noise": NOISE}, lag_s=0.2),
    Row("cur0.5E", "current 0.5 m/s flowing east (0 deg: with the fleet)", {"current": _current(0.5, 90)}),
    Row("cur0.5N", "current 0.5 m/s flowing north (90 deg)", {"current": _current(0.5, 0)}),
    Row("cur0.5W", "current 0.5 m/s flowing west (180 deg: against the fleet)", {"current": _current(0.5, 270)}),
    Row("cur0.5S", "current 0.5 m/s flowing south (270 deg)", {"current": _current(0.5, 180)}),
    Row("wind10W", "wind 10 m/s from the west (tailwind, 100 N)", {"wind": {"speed": 10, "from_deg": 270}}),
    Row("wind10N", "wind 10 m/s from the north (crosswind, 100 N)", {"wind": {"speed": 10, "from_deg": 0}}),
    Row("model+20", "truth m and d all +20 %", truth=_model(1.2, 1.2, 1.2, 1.2, 1.2, 1.2)),
    Row("model-20", "truth m and d all -20 %", truth=_model(0.8, 0.8, 0.8, 0.8, 0.8, 0.8)),
    Row("lag-lat-loss10", "thruster lag 0.3 s + latency 0.1 s + loss 10 %",
        {"thruster_tau_s": 0.3, "latency_s": 0.1, "loss": 0.10}, compensation={"latency_s": 0.1}, lag_s=0.3),
    Row("all", "current 0.5 m/s flowing NE + wind 8 m/s from N + m, d +15 % + noise 0.3 m / 1 deg + latency 0.1 s "
               "+ loss 5 % + lag 0.2 s",
        {"current": _current(0.5, 45), "wind": {"speed": 8, "from_deg": 0}, "noise": NOISE, "latency_s": 0.1,
         "loss": 0.05, "thruster_tau_s": 0.2},
        truth=_model(1.15, 1.15, 1.15, 1.15, 1.15, 1.15), compensation={"latency_s": 0.1, "noise": NOISE}, lag_s=0.2),
]
BY_NAME = {r.name: r for r in ROWS}


def fleet_doc(base: dict, row: Row, column: str) -> dict:
    """seed-6 with the row's water, for one column."""
    doc = copy.deepcopy(base)
    doc["name"] = f"seed-6 {row.name} {column}"
    if row.environment:
        doc["environment"] = copy.deepcopy(row.environment)
    if row.truth:
        doc["truth"] = copy.deepcopy(row.truth)
    if column == "on":
        doc["compensation"] = copy.deepcopy(row.compensation)
        if row.lag_s is not None:
            doc.setdefault("defaults", {}).setdefault("actuators", {})["lag_s"] = row.lag_s
    else:
        doc["compensation"] = "off"    # the follow column ignores it; off keeps the daemons' file honest
    return doc


# ---- running one fleet, bounded ---------------------------------------------------------------------------
def _children(pid: int) -> list[int]:
    """Every descendant of pid (from /proc), deepest last."""
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        kids.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for c in kids.get(p, []):
            out.append(c)
            todo.append(c)
    return out


def _kill_tree(p: subprocess.Popen, grace: float = 20.0) -> None:
    """SIGTERM the launcher (it stops its own children), then SIGKILL whatever of its tree is left, by pid."""
    tree = _children(p.pid)
    try:
        p.send_signal(signal.SIGTERM)
        p.wait(grace)
    except subprocess.TimeoutExpired:
        pass
    for pid in [p.pid] + tree:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    try:
        p.wait(5)
    except subprocess.TimeoutExpired:
        pass


def run_fleet(fleet: Path, out: Path, column: str, speedup: float, duration: float | None, timeout: float,
              gains: str | None) -> tuple[str, float]:
    """Fly one run; (status, wall seconds). status: ok | timeout | failed (rc N)."""
    py = sys.executable
    if column.startswith("follow"):
        argv = [py, str(FOLLOW), "fleet-up", str(fleet), "--out", str(out), "--speedup", str(speedup)]
        if gains:
            argv += ["--gains", gains]
    else:
        argv = [py, "-m", "usvctl", "fleet", "up", str(fleet), "--out", str(out), "--speedup", str(speedup),
                "--no-figures"]
    if duration:
        argv += ["--duration", str(duration)]
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with open(out.parent / f"{out.name}.log", "w") as log:
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=ROOT)
        try:
            rc = p.wait(timeout)
        except subprocess.TimeoutExpired:
            _kill_tree(p)
            return "timeout", time.monotonic() - t0
        except KeyboardInterrupt:
            _kill_tree(p)
            raise
    wall = time.monotonic() - t0
    if (out / "metrics.json").exists() and rc in (0, 1):   # fleet up says 1 when a boat did not converge
        return "ok", wall
    return f"failed (rc {rc})", wall


# ---- judging ------------------------------------------------------------------------------------------------
@dataclass
class Figures:
    status: str
    wall_s: float
    final_l: float = math.nan       # worst |final error| of the distance outputs [m]
    final_psi: float = math.nan     # worst |final error| of the l-psi view angles [rad]
    rms_l: float = math.nan         # worst RMS after settling (metrics.json), distance outputs [m]
    rms_psi: float = math.nan
    unsettled: int = 0              # followers that never settled (no rms_errors_after_settling)
    win_l: float = math.nan         # worst RMS over t >= rms_from [m]
    win_psi: float = math.nan
    win_first: float = math.nan     # worst RMS over the window of the distance to the first neighbour only [m]
    diverged: list = field(default_factory=list)
    held: bool | None = None
    lag_s: float | None = None
    tick_min: float | None = None


def judge(out: Path, status: str, wall: float, rms_from: float) -> Figures:
    fig = Figures(status, wall)
    if status != "ok":
        return fig
    m = json.loads((out / "metrics.json").read_text())
    fl, fp, rl, rp, = [], [], [], []
    for bid, b in m["boats"].items():
        if b["law"] not in ("lpsi", "ll"):
            continue
        e = [abs(v) for v in b["final_errors"]]
        fl.append(e[0])
        (fp if b["law"] == "lpsi" else fl).append(e[1])
        rms = b["rms_errors_after_settling"]
        if rms is None:
            fig.unsettled += 1
        else:
            rl.append(rms[0])
            (rp if b["law"] == "lpsi" else rl).append(rms[1])
        if b["diverged"]:
            fig.diverged.append(int(bid))
    fig.final_l, fig.final_psi = max(fl, default=math.nan), max(fp, default=math.nan)
    fig.rms_l, fig.rms_psi = max(rl, default=math.nan), max(rp, default=math.nan)
    rt = m.get("realtime", {})
    fig.held, fig.lag_s, fig.tick_min = rt.get("held"), rt.get("sitl_max_lag_s"), rt.get("daemon_tick_ratio_min")
    # the same window for every column: the judged trace (schedule time) again, errors from the positions
    sc = load_scenario(out / "fleet.resolved.yaml")
    res = evaluate_trace(sc, out / "trace.csv")
    keep = res.t >= rms_from
    wl, wp, w1 = [], [], []
    for b in sc.boats:
        if b.law not in ("lpsi", "ll"):
            continue
        e = np.asarray(res.boats[b.id].errors, dtype=float)[keep]
        r = np.sqrt(np.mean(e ** 2, axis=0))
        wl.append(r[0])
        w1.append(r[0])
        (wp if b.law == "lpsi" else wl).append(r[1])
    fig.win_l, fig.win_psi = float(np.max(wl)), float(np.max(wp)) if wp else math.nan
    fig.win_first = float(np.max(w1))
    return fig


def _f(v: float, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "-"
    if abs(v) >= 1000:
        return f"{v:.3g}"
    return f"{v:.{digits}f}"


def _rms_cell(fig: Figures) -> tuple[str, str]:
    if fig.status != "ok":
        return "-", "-"
    note = f" (n/s {fig.unsettled})" if fig.unsettled else ""
    return _f(fig.rms_l) + note, _f(fig.rms_psi)


def table(results: dict, rows: list[Row], columns: list[str], rms_from: float) -> str:
    lines = [f"| row | column | final l (m) | final psi (rad) | RMS settled l (m) | RMS settled psi (rad) | "
             f"RMS t>={rms_from:g}s l (m) | RMS t>={rms_from:g}s psi (rad) | diverged | real time | wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        for c in columns:
            fig = results.get((row.name, c))
            if fig is None:
                continue
            rl, rp = _rms_cell(fig)
            if fig.status != "ok":
                lines.append(f"| {row.name} | {c} | {fig.status} | | | | | | | | {fig.wall_s:.0f} |")
                continue
            div = "boats " + ",".join(map(str, fig.diverged)) if fig.diverged else "no"
            rt = ("held" if fig.held else "NOT held") + f" ({_f(fig.lag_s, 2)} s, {_f(fig.tick_min, 3)})"
            lines.append(f"| {row.name} | {c} | {_f(fig.final_l)} | {_f(fig.final_psi, 4)} | {rl} | {rp} | "
                         f"{_f(fig.win_l)} | {_f(fig.win_psi, 4)} | {div} | {rt} | {fig.wall_s:.0f} |")
    return "\n".join(lines)


def ratio_table(results: dict, rows: list[Row], rms_from: float) -> str:
    lines = [f"| row | follow / on, RMS t>={rms_from:g}s l | follow / on, RMS psi | follow / on, final l | "
             "follow / on, RMS of the distance to the first neighbour only (on's, m) | follow-robust / on, RMS l | "
             "off / on, RMS l |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        on, off, fo, fr = (results.get((row.name, c)) for c in ("on", "off", "follow", "follow-robust"))
        if on is None or on.status != "ok":
            continue
        cell = lambda a, b: _f(a / b, 1) if a is not None and b and math.isfinite(a) and math.isfinite(b) else "-"  # noqa: E731
        ok = lambda f: f is not None and f.status == "ok"  # noqa: E731
        lines.append(f"| {row.name} | {cell(fo.win_l, on.win_l) if ok(fo) else '-'} | "
                     f"{cell(fo.win_psi, on.win_psi) if ok(fo) else '-'} | {cell(fo.final_l, on.final_l) if ok(fo) else '-'} | "
                     f"{cell(fo.win_first, on.win_first) if ok(fo) else '-'} ({_f(on.win_first)}) | "
                     f"{cell(fr.win_l, on.win_l) if ok(fr) else '-'} | {cell(off.win_l, on.win_l) if ok(off) else '-'} |")
    return "\n".join(lines)


def targets(results: dict, rows: list[Row]) -> list[str]:
    """The issue's targets, met / not met / not measured, on what ran."""
    out = []

    def on(name):
        f = results.get((name, "on"))
        return f if f is not None and f.status == "ok" else None

    ran = [r for r in rows if (r.name, "on") in results]
    bad = [r.name for r in ran if results[(r.name, "on")].status != "ok" or results[(r.name, "on")].diverged]
    out.append("- no boat diverges in any row with compensation: "
               + ("not measured" if not ran else f"NOT met ({', '.join(bad)})" if bad else f"met ({len(ran)} rows)"))
    quiet = [r for r in ran if not r.noisy and on(r.name)]
    worse = [f"{r.name} ({_f(on(r.name).final_l)} m, {_f(on(r.name).final_psi, 4)} rad)" for r in quiet
             if not (on(r.name).final_l <= TARGET_FINAL[0] and (math.isnan(on(r.name).final_psi)
                                                                or on(r.name).final_psi <= TARGET_FINAL[1]))]
    out.append("- final errors <= 5 cm / 10 mrad in the rows without noise: "
               + ("not measured" if not quiet else "met" if not worse else "NOT met: " + "; ".join(worse))
               + (f" ({len(quiet)} rows)" if quiet and not worse else ""))

    def rms(f: Figures) -> float:   # after settling where every boat settled, else the fixed window
        return f.rms_l if f.unsettled == 0 else f.win_l

    for name, limit, what in (("noise", TARGET_NOISE_RMS, "RMS error after settling <= 0.15 m with 0.3 m GPS noise"),
                              ("all", TARGET_ALL_RMS, "all at once <= 0.2 m RMS")):
        f = on(name)
        if f is None:
            out.append(f"- {what}: not measured")
        else:
            src = "after settling" if f.unsettled == 0 else f"over the window (n/s {f.unsettled})"
            out.append(f"- {what}: {'met' if rms(f) <= limit else 'NOT met'} ({_f(rms(f))} m {src})")
    for col in ("follow", "follow-robust"):
        pairs = [(r.name, results[(r.name, col)].win_l / on(r.name).win_l) for r in ran
                 if on(r.name) and results.get((r.name, col)) and results[(r.name, col)].status == "ok"]
        what = f"usvctl at least 5 x more accurate than the Follow-style baseline ({col}; RMS window, distance outputs)"
        if not pairs:
            if col == "follow":
                out.append(f"- {what}: not measured")
            continue
        low = [f"{n} ({q:.1f} x)" for n, q in pairs if not q >= TARGET_RATIO]
        out.append(f"- {what}: " + ("met" if not low else "NOT met: " + "; ".join(low))
                   + f" (min {min(q for _, q in pairs):.1f} x over {len(pairs)} rows)")
    return out


def source_version() -> str:
    """Which product code flew: the git commit of ROOT (and whether usvctl/ or sitl/ differ from it), or the
    commit named in ROOT/SNAPSHOT for a tree exported with ``git archive`` (runs isolated from a tree that others
    are editing: ``git archive HEAD | tar -x -C DIR; git rev-parse HEAD > DIR/SNAPSHOT``)."""
    snap = ROOT / "SNAPSHOT"
    if snap.exists():
        return f"snapshot of commit {snap.read_text().strip()[:12]} in {ROOT}"
    try:
        rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--", "usvctl", "sitl"],
                               capture_output=True, text=True, check=True).stdout.split("\n")
        dirty = [d for d in dirty if d.strip()]
        return f"commit {rev[:12]}" + (f" with {len(dirty)} changed files under usvctl/, sitl/" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return f"{ROOT} (version unknown)"


def saved_status(run_dir: Path) -> tuple[str, float]:
    """(status, wall seconds) of a run already flown into run_dir (``--judge-only``): its status.json, else
    judged from its files (wall time from the modification times of fleet.yaml and run.log)."""
    if (run_dir / "status.json").exists():
        doc = json.loads((run_dir / "status.json").read_text())
        return doc["status"], float(doc["wall_s"])
    if not (run_dir / "fleet.yaml").exists():
        return "not run", math.nan
    log = run_dir / "run.log"
    wall = log.stat().st_mtime - (run_dir / "fleet.yaml").stat().st_mtime if log.exists() else math.nan
    return ("ok" if (run_dir / "run" / "metrics.json").exists() else "failed (no metrics.json)"), wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", help="comma-separated row names (default: all; --list shows them)")
    ap.add_argument("--columns", default="on,off,follow",
                    help="comma-separated subset of on,off,follow,follow-robust (default on,off,follow)")
    ap.add_argument("--speedup", type=float, default=2.0)
    ap.add_argument("--duration", type=float, help="simulated seconds (default: the fleet file's, 100 s)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_water"))
    ap.add_argument("--timeout", type=float, help="wall seconds per run before it is killed "
                                                  "(default 3 x its expected wall time + 60 s)")
    ap.add_argument("--rms-from", type=float, default=20.0, help="start of the fixed RMS window [s of schedule]")
    ap.add_argument("--gains", help="JSON overriding the `follow` column's gains (follow_baseline.FollowGains fields)")
    ap.add_argument("--fleet", type=Path, default=FLEET)
    ap.add_argument("--list", action="store_true", help="list the rows and exit")
    ap.add_argument("--judge-only", action="store_true",
                    help="fly nothing: judge the runs already in --out again and write the table")
    args = ap.parse_args()
    if args.list:
        for r in ROWS:
            print(f"{r.name:<16} {r.what}")
        return 0
    rows = ROWS if not args.rows else [BY_NAME[n] if n in BY_NAME else ap.error(f"unknown row {n!r} (--list)")
                                       for n in args.rows.split(",")]
    columns = [c for c in args.columns.split(",") if c]
    for c in columns:
        if c not in COLUMNS:
            ap.error(f"unknown column {c!r} ({', '.join(COLUMNS)})")
    base = yaml.safe_load(args.fleet.read_text())
    duration = args.duration or float(base["duration"])
    timeout = args.timeout or 3.0 * (duration + 10.0) / args.speedup + 60.0
    args.out.mkdir(parents=True, exist_ok=True)
    version = source_version()
    sys.path.insert(0, str(FOLLOW.parent))
    from follow_baseline import ROBUST_GAINS
    robust = json.dumps(asdict(ROBUST_GAINS))
    results: dict = {}
    n, k = len(rows) * len(columns), 0
    t_start = time.monotonic()
    print(f"bench_water: {len(rows)} rows x {len(columns)} columns = {n} runs of {duration:g} s at x{args.speedup:g}, "
          f"each bounded to {timeout:.0f} s of wall time; out {args.out}; code: {version}", flush=True)
    try:
        for row in rows:
            for c in columns:
                k += 1
                run_dir = args.out / row.name / c
                run_dir.mkdir(parents=True, exist_ok=True)
                fleet = run_dir / "fleet.yaml"
                if not args.judge_only:
                    fleet.write_text(f"# bench_water row {row.name} ({row.what}), column {c}\n"
                                     + yaml.safe_dump(fleet_doc(base, row, c), sort_keys=False))
                elapsed = time.monotonic() - t_start
                print(f"[{k}/{n}] {row.name} / {c}: {row.what} ... (elapsed {elapsed / 60:.1f} min)", flush=True)
                gains = args.gains if c == "follow" else robust if c == "follow-robust" else None
                if args.judge_only:
                    status, wall = saved_status(run_dir)
                else:
                    status, wall = run_fleet(fleet, run_dir / "run", c, args.speedup, args.duration, timeout, gains)
                    (run_dir / "status.json").write_text(json.dumps({"status": status, "wall_s": wall}) + "\n")
                try:
                    fig = judge(run_dir / "run", status, wall, args.rms_from)
                except Exception as exc:  # noqa: BLE001 - a run that cannot be judged is reported, not fatal
                    fig = Figures(f"unjudged ({type(exc).__name__}: {exc})", wall)
                results[(row.name, c)] = fig
                if fig.status == "ok":
                    print(f"    {wall:.0f} s: final {_f(fig.final_l)} m / {_f(fig.final_psi, 4)} rad, RMS settled "
                          f"{_rms_cell(fig)[0]} m, RMS t>={args.rms_from:g}s {_f(fig.win_l)} m / {_f(fig.win_psi, 4)} rad, "
                          f"diverged {fig.diverged or 'none'}, real time {'held' if fig.held else 'NOT held'}", flush=True)
                else:
                    print(f"    {wall:.0f} s: {fig.status} (see {run_dir}/run.log)", flush=True)
    except KeyboardInterrupt:
        print("bench_water: interrupted; the table of what ran:", flush=True)
    total = (sum(f.wall_s for f in results.values() if math.isfinite(f.wall_s)) if args.judge_only
             else time.monotonic() - t_start)
    text = ["# bench_water: seed-6 on real water", "",
            f"`python benchmarks/bench_water.py` — {k} runs, {duration:g} s each at x{args.speedup:g}; whole benchmark "
            f"{total / 60:.1f} min of wall time{' (sum of the runs, judged again)' if args.judge_only else ''}. "
            f"Code: {version}.", "",
            "Rows:", ""] + [f"- `{r.name}`: {r.what}" for r in rows] + [
            "", "Columns: `on` usvctl with compensation (estimator told the row's sensors), `off` usvctl "
            "`compensation: off`, `follow` the ArduPilot-Follow-style baseline (benchmarks/follow_baseline.py) with "
            "its still-water gains, `follow-robust` the same with gains tuned in noise and lag.",
            "Errors: worst follower; l = distance outputs (m), psi = the l-psi boats' view angle (rad). "
            "'RMS settled' is metrics.json's rms_errors_after_settling (n/s k: k boats never settled inside 5 cm / "
            f"10 mrad); 'RMS t>={args.rms_from:g}s' is over the same fixed window for every column. Real time: "
            "held or not (SITL lag s, slowest daemon's tick ratio).", "",
            table(results, rows, columns, args.rms_from), "", "Follow-style baseline and plain laws against usvctl "
            "(ratios > 1: usvctl more accurate):", "", ratio_table(results, rows, args.rms_from), "", "Targets:", ""] \
        + targets(results, rows)
    doc = "\n".join(text) + "\n"
    (args.out / "table.md").write_text(doc)
    print()
    print(doc)
    print(f"wrote {args.out / 'table.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
