"""``usvctl check``: fly the maneuver of a scenario or fleet file offline and judge every boat before the
boats move (``usvctl.offline.metrics.judge``: zero dynamics, convergence, actuators, close quarters)."""

from __future__ import annotations

from usvctl.config import Scenario
from usvctl.offline import metrics
from usvctl.offline.sim import SimResult, simulate


def check(scenario: Scenario) -> tuple[bool, list[str]]:
    """(sound, one line per boat or problem, and the verdict last)."""
    return verdict(simulate(scenario))


def verdict(result: SimResult) -> tuple[bool, list[str]]:
    """``check``'s judgement of a run already flown."""
    scenario = result.scenario
    lines, failed = [], False
    for b in scenario.boats:
        if b.law == "virtual":
            continue
        problems = metrics.judge(result, b.id)
        m = scenario.formation.member(b.id, scenario.duration)   # its role at the end (assign: auto changes it)
        law = b.law if (m.law, tuple(m.neighbours)) == (b.law, tuple(b.neighbours)) else \
            f"{b.law}, then {m.law} to {', '.join(map(str, m.neighbours))}"
        if not problems:
            lines.append(f"boat {b.id} ({law}): ok")
            continue
        failed = True
        lines += [f"boat {b.id} ({law}): FAIL at t = {t:.1f} s: {kind}: {why}" for t, kind, why in problems]
    lines.append("predicted failure" if failed else "maneuver looks sound")
    return not failed, lines
