"""The mirror side (usvctl.core.controller, with re-attachment): an l-l boat whose point p sits on the other
solution of its two distances (Eq. 30), the wrong side of the line from its first neighbour to its second,
flies l-psi to the first at its slot (mode ``recovering_side``) until it is back on its side, then l-l again.

- at the controller: the mirror image of its slot is recovered, its slot and a point inside the hysteresis
  band are not, and the desired values are those of the slot (``Formation.desired_between``);
- in ``usvctl sim``: seed-6 with boat 6 started on the mirror image of its slot ends on its configured side,
  converged; the plain failsafe (``daemon: {reattach: false}``) leaves it mirrored (so the test can fail).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml

from usvctl.config import load_scenario, scenario_from_dict
from usvctl.core.controller import MIRROR_BAND, RECOVERING_SIDE, BoatController, Measurement
from usvctl.core.laws import Neighbour
from usvctl.offline.metrics import compute
from usvctl.offline.sim import simulate

ROOT = Path(__file__).resolve().parents[1]
SEED6 = ROOT / "config" / "fleets" / "seed-6.yaml"


def _neighbour(x: float, y: float) -> Neighbour:
    return Neighbour(x, y, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _reflect(p, a, c):
    """p reflected across the line through a and c."""
    dx, dy = c[0] - a[0], c[1] - a[1]
    n2 = dx * dx + dy * dy
    k = ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / n2
    fx, fy = a[0] + k * dx, a[1] + k * dy
    return 2 * fx - p[0], 2 * fy - p[1]


def _slot_and_mirror(sc, boat: int, shape: str):
    """The formation-frame centre of ``boat``'s slot and of its mirror image (p reflected, headings 0)."""
    places = sc.formation.slots(shape)
    b = sc.boat(boat)
    n1, n2 = b.neighbours
    p = (places[boat][0] + b.d, places[boat][1])
    q = _reflect(p, places[n1], places[n2])
    return places, places[boat], (q[0] - b.d, q[1])


@pytest.fixture(scope="module")
def seed6():
    return load_scenario(SEED6)


def test_the_mirror_image_of_a_slot_flies_lpsi_to_the_first_neighbour_at_the_slot(seed6):
    places, slot, mirror = _slot_and_mirror(seed6, 6, "rectangle")
    views = {j: (_neighbour(*places[j]), "fresh") for j in (1, 2, 3, 4, 5)}
    ctrl = BoatController(seed6.boat(6), seed6.formation, 0.0, 1.0, reattach=True)
    out = ctrl.step(5.0, Measurement(*mirror, 0.0, 1.0, 0.0, 0.0), views)
    assert out.mode == RECOVERING_SIDE and "mirror side of the line 3 -> 5" in out.reason
    assert ctrl.attachment.law == "lpsi" and ctrl.attachment.neighbours == (3,)
    # the blend starts where the boat is (also at a start: the mirror image is far from the slot, and a
    # step there turned the boat over) and ends on the slot's values
    px, py = mirror[0] + 1.0, mirror[1]
    here = (math.hypot(px - places[3][0], py - places[3][1]), math.atan2(py - places[3][1], px - places[3][0]))
    assert out.desired == pytest.approx(here, abs=1e-12)
    a = ctrl.attachment
    want = seed6.formation.desired_between(6, "lpsi", (3,), a.since + a.over)
    done = a.blend(a.since + a.over, want)
    assert (done[0].value, done[1].value) == (want[0].value, want[1].value)
    # the slot's l-psi to 3, measured from the slot itself, is the slot: the recovery aims at the right place
    l3 = math.hypot(slot[0] + 1.0 - places[3][0], slot[1] - places[3][1])
    assert seed6.formation.desired_between(6, "lpsi", (3,), 5.0)[0].value == pytest.approx(l3, abs=1e-9)


def test_a_boat_on_its_slot_or_inside_the_band_is_not_recovered(seed6):
    places, slot, mirror = _slot_and_mirror(seed6, 6, "rectangle")
    views = {j: (_neighbour(*places[j]), "fresh") for j in (1, 2, 3, 4, 5)}
    on_slot = BoatController(seed6.boat(6), seed6.formation, 0.0, 1.0, reattach=True)
    assert on_slot.step(5.0, Measurement(*slot, 0.0, 1.0, 0.0, 0.0), views).mode == "none"
    # a point just across the line (a fifth of the band beyond it): not recovered; the hysteresis holds a
    # recovering boat there until it is the band's width on its own side
    inside = tuple(s + (m - s) * (0.5 + 0.1 * MIRROR_BAND) for s, m in zip(slot, mirror))
    ctrl = BoatController(seed6.boat(6), seed6.formation, 0.0, 1.0, reattach=True)
    assert ctrl.step(5.0, Measurement(*inside, 0.0, 1.0, 0.0, 0.0), views).mode == "none"
    assert ctrl.step(5.05, Measurement(*mirror, 0.0, 1.0, 0.0, 0.0), views).mode == RECOVERING_SIDE
    assert ctrl.step(5.10, Measurement(*inside, 0.0, 1.0, 0.0, 0.0), views).mode == RECOVERING_SIDE
    back = tuple(s + (m - s) * (0.5 - 0.6 * MIRROR_BAND) for s, m in zip(slot, mirror))   # beyond the band
    assert ctrl.step(5.15, Measurement(*back, 0.0, 1.0, 0.0, 0.0), views).mode == "rejoining"


def _mirrored_start(reattach: bool):
    """seed-6 with boat 6 started on the mirror image of its rectangle slot, at the leader's speed."""
    data = yaml.safe_load(SEED6.read_text())
    sc = scenario_from_dict(copy.deepcopy(data), "seed-6")
    root = next(b for b in sc.boats if b.trajectory is not None)
    q0 = root.trajectory.at(0.0)
    th0 = q0.heading()[0]
    places, _, mirror = _slot_and_mirror(sc, 6, "rectangle")
    fx, fy = mirror[0] - places[1][0], mirror[1] - places[1][1]
    c, s = math.cos(th0), math.sin(th0)
    boats = copy.deepcopy(data["boats"])
    six = next(b for b in boats if b["id"] == 6)
    six["initial"] = {"x": q0.x + c * fx - s * fy, "y": q0.y + s * fx + c * fy, "heading_deg": math.degrees(th0)}
    data["boats"] = boats
    data["daemon"] = dict(data.get("daemon", {}), reattach=reattach)
    return scenario_from_dict(data, "seed-6, boat 6 mirrored")


@pytest.mark.parametrize("reattach", [True, False])
def test_seed6_with_boat_6_started_mirrored(reattach):
    sc = _mirrored_start(reattach)
    res = simulate(sc)
    six = compute(res)["boats"]["6"]
    kinds = {p["kind"] for p in six["problems"]}
    if reattach:
        assert "mirror_side" not in kinds and "not_converged" not in kinds and not six["diverged"], six["problems"]
        assert RECOVERING_SIDE in six["failsafe"] and res.boats[6].modes[-1] == "none"
    else:
        assert "mirror_side" in kinds, six["problems"]      # the seed's law holds the mirror solution
