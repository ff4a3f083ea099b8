"""A running daemon under 1e6 mutated MAVLink frames and 1e5 mutated Zenoh payloads (issue 10, item 5). Prints,
asserts nothing of its own (the fuzzer's counting checks fail loudly).

    python benchmarks/fuzz_daemon.py                              # 1e6 frames, 1e5 payloads, about 9 minutes
    python benchmarks/fuzz_daemon.py --frames 100000 --payloads 10000

The fuzzer is tests/e2e/daemon_fuzzer.py (its docstring: the mutant classes, the reference counts, the end), the
same as tests/e2e/test_daemon_fuzz.py runs with 3000 frames and 1000 payloads. ``--per-tick`` MAVLink mutants
go out between two ticks of the boat's 20 Hz telemetry (default 100: 2000 a second), the payloads spread over the
same ticks.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "e2e"))
sys.path.insert(0, str(ROOT))

import daemon_fuzzer  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--payloads", type=int, default=100_000)
    ap.add_argument("--per-tick", type=int, default=100, help="MAVLink mutants between two telemetry ticks")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    t0 = time.monotonic()

    shown = [0]

    def progress(frames, payloads, status):   # called every 100 ticks (5 s): a line every 100 s
        shown[0] += 1
        if shown[0] % 20 == 1:
            print(f"  {time.monotonic() - t0:6.0f} s: {frames} frames, {payloads} payloads; daemon "
                  f"{status.get('mode')}, {status.get('ticks')} ticks, failsafe {status.get('failsafe')}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        res = daemon_fuzzer.run(Path(tmp), args.frames, args.payloads, seed=args.seed, frames_per_tick=args.per_tick,
                                deadline_s=60.0, progress=progress)
    st = res.status
    print(f"{sum(res.frames.values())} MAVLink mutants ({res.bytes_sent / 1e6:.1f} MB) and "
          f"{sum(res.payloads.values())} Zenoh mutants in {res.wall_s:.0f} s; the daemon alive throughout, "
          f"{res.statuses} statuses heard")
    print("| stream | counter | reference | daemon |")
    print("|---|---|---|---|")
    for k in daemon_fuzzer.MAV_COUNTERS:
        print(f"| MAVLink | {k} | {res.ref[k]} | {st['autopilot'][k]} |")
    print(f"| MAVLink | (of messages) implausible / other component | - | {st['autopilot']['implausible']} / "
          f"{st['autopilot']['other_component']} |")
    print(f"| Zenoh | every payload (valid ones too) | {res.bus_expected} | "
          f"{sum(st['bus'][k] for k in daemon_fuzzer.BUS_COUNTED)} |")
    for k in daemon_fuzzer.BUS_COUNTED:
        print(f"| Zenoh | {k} | - | {st['bus'][k]} |")
    water = res.after.get("water") or {}
    print(f"sound data again: the daemon on its own law after {res.recovered_s:.1f} s (failsafe "
          f"{res.after.get('failsafe')}); its estimator was started again {water.get('restarts', 0)} times")


if __name__ == "__main__":
    main()
