"""Where each follower should be now: its desired slot (the view's ghost), in the fleet's local plane.

A follower's law holds its point p (d ahead of its centre) at desired values from its neighbours' centres:
l-psi at distance l and view angle psi from its neighbour's heading (seed Eq. 9), l-l at distances l1, l2 from
its two neighbours on its side of the line between them (Eq. 30). The ghost is the centre the boat would have
with p at that place and its present heading: where the hull would sit with both output errors zero.
"""

from __future__ import annotations

import math
from typing import Mapping

from usvctl.core.formation import Formation, Member


def ll_place(a: tuple[float, float], la: float, b: tuple[float, float], lb: float, side: str) -> tuple[float, float] | None:
    """The point la from a and lb from b, left or right of the directed line a -> b (None if none exists)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return None
    along = (la * la - lb * lb + dist * dist) / (2.0 * dist)
    h2 = la * la - along * along
    if h2 < 0.0:
        return None
    h = math.sqrt(h2)
    sign = 1.0 if side == "left" else -1.0
    return (a[0] + along * dx / dist - sign * h * dy / dist, a[1] + along * dy / dist + sign * h * dx / dist)


def ghost(member: Member, formation: Formation, t: float, own_theta: float,
          neighbours: Mapping[int, tuple[float, float, float]]) -> tuple[float, float, float] | None:
    """(x, y, theta) of ``member``'s desired centre at schedule time ``t`` given its neighbours' centres and
    headings ``{id: (x, y, theta)}``; None for a leader, a neighbour missing or a geometry with no solution."""
    if member.law not in ("lpsi", "ll") or any(j not in neighbours for j in member.neighbours):
        return None
    want1, want2 = formation.desired(member.id, t)
    if member.law == "lpsi":
        jx, jy, jtheta = neighbours[member.neighbours[0]]
        p = (jx + want1.value * math.cos(jtheta + want2.value), jy + want1.value * math.sin(jtheta + want2.value))
    else:
        a, b = (neighbours[j] for j in member.neighbours)
        p = ll_place(a[:2], want1.value, b[:2], want2.value, member.side or "left")
        if p is None:
            return None
    return p[0] - member.d * math.cos(own_theta), p[1] - member.d * math.sin(own_theta), own_theta
