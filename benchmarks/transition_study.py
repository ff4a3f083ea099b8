"""Which formation-change designs survive the zero dynamics? The study behind the default transition.

For the two seed Sec. 4.3 maneuvers, every combination of leader speed, transition profile and duration
is run with every follower 1 m and 10 degrees off its place (3 random offsets each), and judged by
`usvctl.offline.metrics.judge` (the verdict of `usvctl check`). Prints one line per combination. Takes ~2 min.
Run: python benchmarks/transition_study.py
"""

from __future__ import annotations

import copy
import math
import random
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.offline import metrics  # noqa: E402
from usvctl.config import scenario_from_dict  # noqa: E402
from usvctl.offline.sim import simulate  # noqa: E402

MANEUVERS = {"4.3a": "seed-4.3a-rect-to-triangle", "4.3b": "seed-4.3b-triangle-to-rect"}
DESIGNS = [("slots", "auto"), ("values", "auto"), ("slots", 30.0), ("values", 30.0), ("slots", 5.0),
           ("values", 5.0), ("step", 0.0)]


def variant(base: dict, speed: float, profile: str, over, seed: int) -> dict:
    data = copy.deepcopy(base)
    data["boats"][0]["trajectory"]["speed"] = speed
    rng = random.Random(seed)
    for b in data["boats"][1:]:
        ang = rng.uniform(0.0, 2.0 * math.pi)
        b["initial"] = {"slot_offset": [math.cos(ang), math.sin(ang)], "heading_offset_deg": rng.choice([-10, 10])}
    data["schedule"][1].update(profile=profile, over=over)
    return data


def main() -> None:
    for label, stem in MANEUVERS.items():
        base = yaml.safe_load((ROOT / "config" / "scenarios" / f"{stem}.yaml").read_text())
        for speed in (1.0, 1.5, 2.0, 3.0):
            for profile, over in DESIGNS:
                failures = []
                for seed in range(3):
                    result = simulate(scenario_from_dict(variant(base, speed, profile, over, seed)))
                    for b in result.scenario.boats:
                        problems = metrics.judge(result, b.id)
                        if problems:
                            failures.append(f"seed {seed} boat {b.id} {problems[0][1]} at {problems[0][0]:.1f} s")
                verdict = "ok (3/3)" if not failures else f"FAIL: {'; '.join(failures[:3])}"
                print(f"{label} leader {speed:.1f} m/s  {profile:<6} over {over!s:<5}  {verdict}", flush=True)


if __name__ == "__main__":
    main()
