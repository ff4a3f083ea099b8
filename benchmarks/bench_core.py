"""Speed of the core (issue 2 targets): prints figures, asserts nothing. Run: python benchmarks/bench_core.py

- one law evaluation for one boat, scalar path (target <= 10 us);
- vectorised fleet RK4 step at N = 1000 (target >= 1e6 boat-steps per second);
- seed-4.3a end to end through `usvctl sim --no-figures` (target < 0.5 s of compute), in-process and as a
  whole process (interpreter start and imports included).
"""

from __future__ import annotations

import subprocess
import sys
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.core import laws  # noqa: E402
from usvctl.config import load_scenario  # noqa: E402
from usvctl.core.model import FleetParams, VesselParams, rk4_step  # noqa: E402
from usvctl.offline.sim import simulate  # noqa: E402


def best_of(fn, number: int, repeat: int = 5) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


def main() -> None:
    p = VesselParams()
    own = laws.Own(1.0, 2.0, 0.3, 1.0, 0.1, 0.05)
    nb1 = laws.Neighbour(0.0, 0.0, 1.0, 0.0, 0.01, 0.02, 0.1, 0.01, 0.0)
    nb2 = laws.Neighbour(0.0, -4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    want = laws.Desired(5.0, 0.1, 0.01)
    lam = (0.4, 0.4)
    t_lpsi = best_of(lambda: laws.lpsi(own, nb1, want, want, p, 1.0, lam), 20000)
    t_ll = best_of(lambda: laws.ll(own, nb1, nb2, want, want, p, 1.0, lam), 20000)
    t_track = best_of(lambda: laws.track_point(own, p, 1.0, (1, 1), (1, 0), (0, 0), lam), 20000)
    print(f"law, scalar path: l-psi {t_lpsi * 1e6:.2f} us, l-l {t_ll * 1e6:.2f} us, track {t_track * 1e6:.2f} us "
          "(target <= 10 us)")

    for n in (100, 1000, 10000):
        rng = np.random.default_rng(1)
        x = rng.normal(size=(n, 6))
        F, T = rng.normal(size=n) * 100, rng.normal(size=n) * 10
        fp = FleetParams([p] * n)
        per_step = best_of(lambda: rk4_step(x, F, T, fp, 0.05), max(10, 20000 // n))
        print(f"vectorised RK4, N = {n:5d}: {n / per_step:.3g} boat-steps/s ({per_step * 1e3:.3f} ms per step)"
              + ("  (target >= 1e6 at N = 1000)" if n == 1000 else ""))

    path = ROOT / "config" / "scenarios" / "seed-4.3a-rect-to-triangle.yaml"
    sc = load_scenario(path)
    runs = []
    for _ in range(5):
        start = time.perf_counter()
        simulate(sc)
        runs.append(time.perf_counter() - start)
    print(f"seed-4.3a simulate(): best {min(runs):.3f} s, median {sorted(runs)[2]:.3f} s for {sc.duration:g} s "
          "simulated (6 boats, 20 Hz controller)")
    walls = []
    for _ in range(3):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "usvctl", "sim", str(path), "--out", "/tmp/usvctl-bench-4.3a",
                        "--no-figures", "--quiet"], check=True, cwd=ROOT)
        walls.append(time.perf_counter() - start)
    print(f"seed-4.3a `usvctl sim --no-figures` whole process (incl. interpreter + imports + writing trace and "
          f"metrics): best {min(walls):.3f} s  (target < 0.5 s of compute)")


if __name__ == "__main__":
    main()
