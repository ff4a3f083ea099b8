"""A fleet file whose virtual leaders fly a circle, for runs longer than their own paths (the soak, the hosts fleet).

seed-6's parabola is for 100 s and speeds up with time (4.4 m/s by t = 260 s); on a counter-clockwise circle at
1 m/s through each leader's place and heading at t = 0 of its own path, a run can last as long as it likes.
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml

from usvctl.config import load_scenario


def leader_on_a_circle(path: Path, out: Path, radius: float = 100.0, note: str = "") -> Path:
    """The fleet file ``path`` with each virtual leader on that circle of ``radius``, written to ``out`` (with
    ``note`` as a comment line first, when given)."""
    sc = load_scenario(path)
    doc = yaml.safe_load(Path(path).read_text())
    for raw in doc["boats"]:
        if raw["law"] != "virtual":
            continue
        q = sc.boat(raw["id"]).trajectory.at(0.0)
        heading = math.atan2(q.vy, q.vx)
        cx, cy = q.x - radius * math.sin(heading), q.y + radius * math.cos(heading)   # the centre on its left
        raw["trajectory"] = {"kind": "circle", "center": [cx, cy], "radius": radius, "speed": 1.0,
                             "phase_deg": math.degrees(math.atan2(q.y - cy, q.x - cx))}
    out.write_text((f"# {note}\n" if note else "") + yaml.safe_dump(doc, sort_keys=False))
    return out
