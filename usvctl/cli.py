"""The ``usvctl`` command line (argparse): ``sim`` and ``check`` on scenario files.

Exit status: 0 success, 1 ``check`` predicts a failure, 2 bad command line or configuration.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .config import ConfigError, load_scenario

EPILOG = """examples:
  usvctl sim config/scenarios/seed-4.3a-rect-to-triangle.yaml --out runs/4.3a
  usvctl check config/scenarios/seed-4.3b-triangle-to-rect.yaml
"""


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="usvctl", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Formation control for fleets of unmanned surface vessels: the l-psi and l-l laws of "
                    "Fahimi (2005) on seed Eq. 1 boats.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("sim", help="simulate a scenario offline (whole fleet in one process, deterministic)",
                         description="Simulate a scenario offline and write trace.csv, metrics.json, the "
                                     "resolved configuration and seed-style PNG figures into --out.")
    sim.add_argument("scenario", type=Path, help="scenario YAML (see config/scenarios/)")
    sim.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument("--evaluation", choices=("zoh", "continuous"),
                     help="controller at its own rate with zero-order hold (default, as on a boat) or "
                          "evaluated continuously inside the integrator (for proofs)")
    sim.add_argument("--duration", type=_positive, help="override the scenario's duration [s]")
    sim.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    check = sub.add_parser("check", help="predict whether a planned maneuver keeps every boat's heading, sway "
                                         "and actuators sound",
                           description="Run the maneuver offline and judge each boat's zero dynamics (heading, "
                                       "sway), convergence and actuator use. Exit status 1 on a predicted "
                                       "failure, naming the boat, the time and the reason.")
    check.add_argument("scenario", type=Path, help="scenario YAML")
    check.add_argument("--duration", type=_positive, help="override the scenario's duration [s]")
    return ap


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _progress(total: float, enabled: bool):
    """A tqdm bar in simulated seconds on a terminal; nothing otherwise."""
    if not enabled or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm
    bar = tqdm(total=round(total, 2), unit="sim s", file=sys.stderr, leave=False)

    def update(t: float) -> None:
        bar.update(round(t, 2) - bar.n)

    return update, bar.close


def _load(path: Path, duration: float | None):
    scenario = load_scenario(path)
    if duration:
        scenario.duration = duration
        scenario.raw["duration"] = duration
    return scenario


def cmd_sim(args) -> int:
    from . import report
    from .sim import simulate

    scenario = _load(args.scenario, args.duration)
    update, close = _progress(scenario.duration, not args.quiet)
    start = time.perf_counter()
    result = simulate(scenario, evaluation=args.evaluation, progress=update)
    compute_s = time.perf_counter() - start
    close()
    doc = report.write_run(result, args.out, figures=not args.no_figures)
    if not args.quiet:
        print(f"{scenario.name}: {scenario.duration:g} s simulated in {compute_s:.2f} s; wrote {args.out}/")
        _summary(doc)
    return 0


def _summary(doc: dict) -> None:
    for bid, m in doc["boats"].items():
        if m["law"] == "virtual":
            continue
        errs = ", ".join(f"{e:+.2e}" for e in m["final_errors"])
        settle = f"{m['settling_time_s']:.1f} s" if m["settling_time_s"] is not None else "never"
        flag = "DIVERGED" if m["diverged"] else "ok"
        print(f"  boat {bid:>3} {m['law']:<5} final errors [{errs}]  settled {settle}  "
              f"|F|max {m['max_abs_F']:.0f} N  |T|max {m['max_abs_T']:.0f} N m  {flag}")


def cmd_check(args) -> int:
    from . import metrics
    from .sim import simulate

    scenario = _load(args.scenario, args.duration)
    result = simulate(scenario)
    failed = False
    for b in scenario.boats:
        if b.law == "virtual":
            continue
        problems = metrics.judge(result, b.id)
        if not problems:
            print(f"boat {b.id} ({b.law}): ok")
            continue
        failed = True
        for t, kind, why in problems:
            print(f"boat {b.id} ({b.law}): FAIL at t = {t:.1f} s: {kind}: {why}")
    print("predicted failure" if failed else "maneuver looks sound")
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"sim": cmd_sim, "check": cmd_check}[args.command](args)
    except ConfigError as exc:
        print(f"usvctl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("usvctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
