"""A long run of a fleet through `usvctl fleet up` (issue 10, item 5: the soak). Prints, asserts nothing.

    python benchmarks/soak.py                      # seed-6, 30 minutes of real time
    python benchmarks/soak.py --minutes 5 --fleet config/fleets/seed-6.yaml

The virtual leaders fly a circle (--radius, default 100 m, 1 m/s, through their place and heading at t = 0) instead of
their own path: seed-6's parabola is for 100 s, and its speed across the axis grows without bound (35 m/s after
30 minutes, which no boat follows). ``--own-path`` keeps the file's.

Every --every seconds it reads the resident memory (VmRSS, /proc) of each process of the run: every daemon, the
leader and the SITL (found by the run's laid-out fleet file on their command lines). Per process: the RSS once the
schedule has run --settle-s seconds (the imports, Zenoh's buffers and the first shape change are behind it), the
largest after that and the last; growth = last / settled - 1 (target < 5 %). With fleet up's own figures: each
daemon's share of its control ticks over the whole run (target >= 99 %), the SITL's lag behind the wall clock,
and the judgement (every follower converged, none diverged).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from circle_leader import leader_on_a_circle  # noqa: E402
from usvctl.service.fleet_up import fleet_up  # noqa: E402


def processes_of(fleet_file: str) -> dict[str, int]:
    """{name: pid} of the processes whose command line names ``fleet_file``: boat<K>, leader, sitl."""
    out = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            argv = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        args = [a.decode(errors="replace") for a in argv]
        if fleet_file not in args or not args or "python" not in Path(args[0]).name:
            continue
        if "sitl" in args and "-m" in args:
            out["sitl"] = int(entry)
        elif "leader" in args:
            out["leader"] = int(entry)
        elif "--boat" in args:
            out[f"boat{args[args.index('--boat') + 1]}"] = int(entry)
    return out


def rss_mb(pid: int) -> float | None:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    m = re.search(r"^VmRSS:\s+(\d+) kB", text, re.M)
    return int(m.group(1)) / 1024.0 if m else None


class Sampler(threading.Thread):
    """RSS of the run's processes every ``every`` s (wall), with the wall time of each sample."""

    def __init__(self, fleet_file: Path, every: float):
        super().__init__(daemon=True)
        self.fleet_file, self.every = str(fleet_file), every
        self.samples: dict[str, list[tuple[float, float]]] = {}
        self.stop = threading.Event()
        self.t0 = time.monotonic()

    def run(self) -> None:
        while not self.stop.wait(self.every):
            now = time.monotonic() - self.t0
            for name, pid in processes_of(self.fleet_file).items():
                mb = rss_mb(pid)
                if mb is not None:
                    self.samples.setdefault(name, []).append((now, mb))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fleet", type=Path, default=ROOT / "config" / "fleets" / "seed-6.yaml")
    ap.add_argument("--minutes", type=float, default=30.0, help="length of the schedule, real time (default 30)")
    ap.add_argument("--every", type=float, default=10.0, help="RSS sampling period, wall s (default 10)")
    ap.add_argument("--settle-s", type=float, default=120.0, help="RSS growth counted from this far into the run")
    ap.add_argument("--out", type=Path, help="keep the run folder here (default: a temporary one)")
    ap.add_argument("--radius", type=float, default=100.0, help="the leaders' circle [m] (default 100)")
    ap.add_argument("--own-path", action="store_true", help="keep the file's leader paths")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = (args.out or Path(scratch) / "soak").resolve()
        sampler = Sampler(out / "fleet.resolved.yaml", args.every)
        sampler.start()
        t0 = time.monotonic()
        fleet = args.fleet if args.own_path else leader_on_a_circle(args.fleet, Path(scratch) / "soak.yaml", args.radius)
        rc = fleet_up(fleet, out, args.minutes * 60.0, 1.0, figures=False, progress=False)
        wall = time.monotonic() - t0
        sampler.stop.set()
        sampler.join()
        metrics = json.loads((out / "metrics.json").read_text())
        warmup = json.loads((out / "fleet.json").read_text())["warmup_s"]
    rt = metrics["realtime"]
    print(f"{args.fleet.name}: {args.minutes:g} min schedule + {warmup:.0f} s warm-up in {wall / 60:.1f} min; "
          f"fleet up exit {rc}; SITL at most {rt['sitl_max_lag_s']:.2f} s behind the wall clock")
    print("| process | RSS settled (MB) | largest after (MB) | last (MB) | growth (< 5 %) | tick ratio (>= 99 %) |")
    print("|---|---|---|---|---|---|")
    settle = warmup + args.settle_s
    for name in sorted(sampler.samples, key=lambda n: (not n.startswith("boat"), n)):
        s = [(t, mb) for t, mb in sampler.samples[name] if t >= settle]
        if not s:
            print(f"| {name} | - | - | - | (no sample after {settle:.0f} s) | - |")
            continue
        first, last, peak = s[0][1], s[-1][1], max(mb for _, mb in s)
        ratio = rt["daemon_tick_ratio"].get(name.removeprefix("boat")) if name.startswith("boat") else None
        print(f"| {name} | {first:.1f} | {peak:.1f} | {last:.1f} | {100 * (last / first - 1):+.2f} % | "
              f"{'-' if ratio is None else f'{100 * ratio:.2f} %'} |")


if __name__ == "__main__":
    main()
