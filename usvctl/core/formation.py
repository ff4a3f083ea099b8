"""The formation: who follows whom with which law, the named shapes, and the schedule of shape changes.

A shape gives each follower its desired values (seed Table 1 structure, Sec. 4.3):
- l-psi: distance l and view angle psi of point p seen from its neighbour (Eq. 9);
- l-l: distances l1, l2 of point p from its two neighbours (Eq. 30), and the mirror side.

A shape change at time ``at`` over ``over`` seconds is one of three profiles:
- ``step``: the desired values jump at ``at`` (for comparison; harsh on the actuators);
- ``values``: each desired value moves from old to new along the quintic smoothstep
  s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (zero rate and acceleration at both ends);
- ``slots`` (default): the places of the points p in the formation frame (heading 0, all boats
  parallel, as in steady straight motion where the zero dynamics settle to delta = 0, Eq. 24, 39)
  move with the same smoothstep: an l-psi boat's on an arc about its neighbour's moving place
  (distance and bearing blended, so it swings round its neighbour instead of cutting past it), an
  l-l boat's on a straight line; the l-l distances with their first and second derivatives are
  computed from those moving places. Deriving the distances from places, not blending the numbers,
  keeps the desired values of all boats consistent with one geometry at every instant: an l-l boat
  is never asked for two distances that no point satisfies. How long ``over`` must be is a
  zero-dynamics question: see ``usvctl check``.

A change with ``assign: auto`` also chooses which boat takes which place (``usvctl.core.assignment``: least
total travel, no crossing, the separation kept) and from its ``at`` on every boat flies the tree planned again
for the places taken (``core.plan``; ``Era``, ``Formation.tree`` / ``member``); its places move on straight
lines with the same smoothstep, the desired values computed from them relative to the new neighbours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Mapping

from usvctl.core.assignment import Assignment, AssignmentError, optimal_assignment
from usvctl.core.frames import wrap_pi
from usvctl.core.laws import SIN_MIN_GEOMETRY, Desired
from usvctl.core.plan import Plan, PlanError, plan_tree

LAWS_FOLLOWER = ("lpsi", "ll")
LAWS_ROOT = ("virtual", "track")
PROFILES = ("step", "values", "slots")
AUTO_OVER_FACTOR = 4.0   # over = factor * longest slot path / leader speed: peak slot speed (1.875 x mean
#                          for the quintic smoothstep) stays below half the leader's, so no boat backs up
AUTO_OVER_MIN = 5.0
ASSIGNS = ("keep", "auto")


class FormationError(ValueError):
    """A formation that cannot be flown; ``field`` names where in the config."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


@dataclass(frozen=True)
class Member:
    id: int
    law: str                     # virtual | track | lpsi | ll
    neighbours: tuple[int, ...]  # () for roots, (j,) for lpsi, (a, b) for ll
    d: float                     # offset of p ahead of the centre of mass (0 for a virtual vehicle)
    side: str | None = None      # ll only: "left" | "right" of the directed line a -> b


@dataclass(frozen=True)
class ShapeChange:
    at: float
    shape: str
    over: float = 0.0
    profile: str = "slots"
    assign: str = "keep"         # keep: every boat keeps its role; auto: ``Formation`` assigns the places (Era)


def smoothstep5(tau: float) -> tuple[float, float, float]:
    """Quintic smoothstep s(tau) and its derivatives ds/dtau, d2s/dtau2, clamped outside [0, 1]."""
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    t2 = tau * tau
    return t2 * tau * (10 - 15 * tau + 6 * t2), 30 * t2 * (1 - tau) ** 2, 60 * tau * (1 - tau) * (1 - 2 * tau)


def topological_order(members: dict[int, Member]) -> list[int]:
    """Boats ordered so that every neighbour comes before its followers; raises on unknown ids or cycles."""
    order: list[int] = []
    state: dict[int, int] = {}

    def visit(i: int, path: tuple[int, ...]) -> None:
        if state.get(i) == 2:
            return
        if state.get(i) == 1:
            cycle = " -> ".join(str(k) for k in path[path.index(i):] + (i,))
            raise FormationError("boats", f"the neighbour graph has a cycle: {cycle}")
        state[i] = 1
        for j in members[i].neighbours:
            if j not in members:
                raise FormationError(f"boats[id={i}].neighbours", f"unknown neighbour {j}")
            visit(j, path + (i,))
        state[i] = 2
        order.append(i)

    for i in members:
        visit(i, ())
    return order


def ll_point(ca: tuple[float, float], la: float, cb: tuple[float, float], lb: float,
             side: str) -> tuple[float, float] | None:
    """The point at distance la from ca and lb from cb, left or right of the directed line ca -> cb (one of the
    two solutions of l-l's distances, Eq. 30); None when the neighbours coincide or the circles do not cross."""
    dx, dy = cb[0] - ca[0], cb[1] - ca[1]
    D = math.hypot(dx, dy)
    if D < 1e-9:
        return None
    a = (la * la - lb * lb + D * D) / (2 * D)
    h2 = la * la - a * a
    if not h2 > 0:
        return None
    h = math.sqrt(h2)
    sign = 1.0 if side == "left" else -1.0
    return ca[0] + a * dx / D - sign * h * dy / D, ca[1] + a * dy / D + sign * h * dx / D


def desired_centre(member: Member, formation: Formation, t: float, own_theta: float,
                   poses: Mapping[int, tuple[float, float, float]]) -> tuple[float, float] | None:
    """Where a follower's centre should be now (the live view's ghost, run.mcap's slot): its point p at the
    formation's desired values at schedule time ``t`` from its neighbours' centres and headings ``poses``
    ({id: (x, y, theta)}; l-psi: distance l and view angle psi from the neighbour's heading, Eq. 9; l-l: the
    two distances on its side, Eq. 30), less d along its own heading ``own_theta``. None for a leader, a
    neighbour missing or not finite, or a geometry with no solution."""
    if member.law not in ("lpsi", "ll") or any(j not in poses or not all(map(math.isfinite, poses[j]))
                                               for j in member.neighbours):
        return None
    want1, want2 = formation.desired(member.id, t)
    if member.law == "lpsi":
        jx, jy, jtheta = poses[member.neighbours[0]]
        p = (jx + want1.value * math.cos(jtheta + want2.value), jy + want1.value * math.sin(jtheta + want2.value))
    else:
        a, b = (poses[j] for j in member.neighbours)
        p = ll_point(a[:2], want1.value, b[:2], want2.value, member.side or "left")
        if p is None:
            return None
    return p[0] - member.d * math.cos(own_theta), p[1] - member.d * math.sin(own_theta)


def _circle_intersection(ca: tuple[float, float], la: float, cb: tuple[float, float], lb: float, side: str,
                         where: str) -> tuple[float, float]:
    """``ll_point``, or a FormationError naming why there is none or why it is singular for the l-l law."""
    D = math.hypot(cb[0] - ca[0], cb[1] - ca[1])
    if D < 1e-9:
        raise FormationError(where, "both neighbours sit at the same place: l-l is undefined")
    point = ll_point(ca, la, cb, lb, side)
    if point is None:
        raise FormationError(where, f"no point is {la:g} m from one neighbour and {lb:g} m from the other "
                                    f"({D:g} m apart)")
    px, py = point
    # sin(alpha2 - alpha1) of the law (Eq. 32-33) at this place
    a1 = math.atan2(py - ca[1], px - ca[0])
    a2 = math.atan2(py - cb[1], px - cb[0])
    if abs(math.sin(a2 - a1)) < SIN_MIN_GEOMETRY:
        raise FormationError(where, f"p would be nearly collinear with its neighbours "
                                    f"(|sin(alpha2 - alpha1)| = {abs(math.sin(a2 - a1)):.3f} < "
                                    f"{SIN_MIN_GEOMETRY}): the l-l law is singular there")
    return px, py


@dataclass
class Era:
    """The roles in force from an ``assign: auto`` change on (until the next one): ``takes`` boat -> the file's
    boat whose places it now holds, ``tree`` a Formation of the boats in those places with the tree planned for
    them (``plan``, ``core.plan.plan_tree``: each boat's law, neighbours and side, with the planner's reasons;
    its own d; its shapes the places it took), and the centres of every boat when the change begins (``old``)
    and ends (``new``), and the ``assignment``."""

    index: int
    at: float
    takes: dict[int, int]
    tree: Formation
    old: dict[int, tuple[float, float]]
    new: dict[int, tuple[float, float]]
    assignment: Assignment
    plan: Plan


@dataclass
class Formation:
    """Members, shapes {name: {boat id: values}} and the schedule; answers the desired values at time t.

    Shape values: ``{"l": L, "psi": PSI_rad}`` for l-psi, ``{"l": (L1, L2)}`` for l-l.
    ``roots`` gives the formation-frame place (x, y) of each root's reference point; the first root
    is at the origin.
    """

    members: dict[int, Member]
    shapes: dict[str, dict[int, dict]]
    schedule: list[ShapeChange]
    roots: dict[int, tuple[float, float]] = field(default_factory=dict)
    trajectories: dict = field(default_factory=dict)   # the leaders' paths (for ``over: auto``)
    drift: tuple[float, float] = (0.0, 0.0)              # the water's free ride along the path (auto over)
    separation: float = 0.0                              # assign: auto keeps centres this far apart (safety's)

    def __post_init__(self) -> None:
        self.order = topological_order(self.members)
        self.followers = [i for i in self.order if self.members[i].law in LAWS_FOLLOWER]
        self.schedule = sorted(self.schedule, key=lambda c: c.at)
        if not self.schedule:
            raise FormationError("schedule", "needs at least one entry (the starting shape)")
        self._slots = {name: self.slot_places(name) for name in self.shapes}
        self._cache_key, self._cache = None, {}
        self._eras_for, self._eras_key, self._eras = None, None, []

    # ---- geometry -----------------------------------------------------------------------------------------
    def slot_places(self, shape: str) -> dict[int, tuple[float, float]]:
        """Formation-frame places of every boat's centre of mass for a shape (all headings 0)."""
        values = self.shapes[shape]
        com: dict[int, tuple[float, float]] = {}
        for i in self.order:
            m = self.members[i]
            where = f"shapes.{shape}.{i}"
            if m.law in LAWS_ROOT:
                com[i] = self.roots.get(i, (0.0, 0.0))
                continue
            if i not in values:
                raise FormationError(where, f"boat {i} ({m.law}) has no desired values in shape {shape!r}")
            v = values[i]
            if m.law == "lpsi":
                j = m.neighbours[0]
                px = com[j][0] + v["l"] * math.cos(v["psi"])
                py = com[j][1] + v["l"] * math.sin(v["psi"])
            else:
                a, b = m.neighbours
                px, py = _circle_intersection(com[a], v["l"][0], com[b], v["l"][1], m.side, where)
            com[i] = (px - m.d, py)
        return com

    def slots(self, shape: str) -> dict[int, tuple[float, float]]:
        """``slot_places`` of a shape, computed once."""
        return self._slots[shape]

    def transition_path_length(self, a: str, b: str, samples: int = 64) -> float:
        """Longest path, in the formation frame, that any boat's place travels in a slot change a -> b."""
        longest = 0.0
        prev = None
        lengths: dict[int, float] = {}
        for k in range(samples + 1):
            places = self._moving_places(a, b, k / samples, 0.0, 0.0)
            if prev is not None:
                for i, (p, _, _) in places.items():
                    lengths[i] = lengths.get(i, 0.0) + math.dist(p[0], prev[i][0][0])
            prev = places
        longest = max(lengths.values(), default=0.0)
        return longest

    def command(self, shape: str, at: float, over, profile: str, leader, assign: str = "keep") -> ShapeChange:
        """Change to ``shape`` at schedule time ``at`` over ``over`` seconds (or "auto", from the ``leader``
        path's speed then); later entries of the schedule are replaced by it (a new command overrides what
        was planned after it); ``assign: auto`` assigns the places (``eras``). ``ValueError`` for an unknown
        shape, or an assignment that cannot be flown (the schedule is then left as it was)."""
        if shape not in self.shapes:
            raise ValueError(f"unknown shape {shape!r} (shapes are {sorted(self.shapes)})")
        earlier = [c for c in self.schedule if c.at < at]
        change = ShapeChange(at, shape, 0.0 if over == "auto" else float(over), profile, assign)
        schedule = sorted(earlier + [change], key=lambda c: c.at)
        eras = self._assigned_eras(schedule)   # raises before anything changes
        if over == "auto":
            era = eras[-1] if eras and eras[-1].at == at else None
            move = era.assignment.longest if era is not None else None
            change = replace(change, over=auto_over(self.tree(at), self.active(at)[1].shape, shape, leader, at, move))
            schedule = sorted(earlier + [change], key=lambda c: c.at)
        self.schedule = schedule
        # the eras depend on the entries' times, shapes and assignments, not on over: no need to compute them again
        self._eras, self._eras_key, self._eras_for = eras, tuple((c.at, c.shape, c.assign) for c in schedule), None
        return change

    # ---- assigning the places at a change (``assign: auto``) -----------------------------------------------
    def eras(self) -> list[Era]:
        """The ``Era`` of every ``assign: auto`` entry of the schedule, in time order (computed again when the
        schedule's shapes or assignments change; each era's tree follows the schedule's timing)."""
        if self._eras_for is not self.schedule:
            key = tuple((c.at, c.shape, c.assign) for c in self.schedule)
            if key != self._eras_key:
                self._eras, self._eras_key = self._assigned_eras(self.schedule), key
            kept = [replace(c, assign="keep") for c in self.schedule]
            for era in self._eras:
                era.tree.schedule = kept
            self._eras_for = self.schedule
        return self._eras

    def tree(self, t: float) -> Formation:
        """The formation of the roles in force at schedule time t: this one, or the tree of the latest
        ``assign: auto`` change begun by t (from its ``at`` on the boats fly their new roles)."""
        era = self.era(t)
        return self if era is None else era.tree

    def era(self, t: float) -> Era | None:
        out = None
        for era in self.eras():
            if era.at <= t:
                out = era
        return out

    def member(self, boat: int, t: float) -> Member:
        """The law, neighbours and side ``boat`` flies at schedule time t (its own, or its assigned role's)."""
        return self.tree(t).members[boat]

    def _assigned_eras(self, schedule: list[ShapeChange]) -> list[Era]:
        """The eras of a schedule (``FormationError`` naming the entry when an assignment cannot be flown).

        At each ``assign: auto`` entry k the followers' centres in the shape of entry k - 1 (under the roles
        then in force; where they are once that change is over: a command given during a change starts from
        there, as a kept change starts from the previous shape) are assigned to the places of the new shape's
        roles (``assignment.optimal_assignment``: least total travel, no crossing, no pair closer than
        ``separation``). The tree is then planned again for the places the boats took (``_replan``): each boat
        flies the law, neighbours and side the planner gives it there, valid in every shape, its l-l pairs kept
        clear of collinear (``plan.SIN_CHANGE``) and on one side along the straight moves of the change."""
        eras: list[Era] = []
        tree = self
        followers = [i for i in self.order if self.members[i].law in LAWS_FOLLOWER]
        roots = [i for i in self.order if self.members[i].law in LAWS_ROOT]
        for k, c in enumerate(schedule):
            if c.assign == "keep":
                continue
            where = f"schedule[{k}]"
            if c.assign not in ASSIGNS:
                raise FormationError(f"{where}.assign", f"must be keep or auto, got {c.assign!r}")
            if k == 0:
                raise FormationError(f"{where}.assign", "the starting shape has no shape before it to assign from")
            if c.profile == "values":
                raise FormationError(f"{where}.profile", "assign: auto moves the boats' places (profile slots or "
                                                         "step): blending a role's numbers means nothing to a boat "
                                                         "that changes role")
            before = schedule[k - 1].shape
            old = tree.slots(before)
            try:
                result = optimal_assignment({i: old[i] for i in followers},
                                            {r: self._slots[c.shape][r] for r in followers},
                                            {i: old[i] for i in roots}, self.separation)
            except AssignmentError as exc:
                raise FormationError(f"{where}.assign", f"shape {before} -> {c.shape}: {exc}") from None
            plan = self._replan(k, schedule, result.takes, old, followers, roots)
            members = {i: self.members[i] for i in roots}
            for boat, choice in plan.choices.items():
                members[boat] = Member(boat, choice.law, choice.neighbours, self.members[boat].d, choice.side)
            new = {i: self._slots[c.shape][result.takes.get(i, i)] for i in self.order}
            order = topological_order(members)
            shapes = {}
            for name in self.shapes:
                com = {i: self._slots[name][i] for i in roots}
                values = {}
                for i in order:
                    if members[i].law in LAWS_FOLLOWER:
                        com[i] = self._slots[name][result.takes[i]]
                        try:
                            values[i], side = values_from_place(members[i], com[i], com, f"{where}.assign")
                        except FormationError as exc:
                            raise FormationError(exc.field, f"shape {name}, boat {i} in boat {result.takes[i]}'s "
                                                            f"place: {exc.message}") from None
                        if side is not None and side != members[i].side:   # the planner keeps one side: a bug
                            raise FormationError(f"{where}.assign", f"shape {name}: boat {i} in boat "
                                                                    f"{result.takes[i]}'s place would sit on the mirror "
                                                                    f"side of its neighbours")
                shapes[name] = values
            tree = Formation(members, shapes, [replace(e, assign="keep") for e in schedule], self.roots,
                             self.trajectories, self.drift, self.separation)
            eras.append(Era(k, c.at, dict(result.takes), tree, dict(old), new, result, plan))
        return eras

    def _replan(self, k: int, schedule: list[ShapeChange], takes: dict[int, int], old: dict, followers: list[int],
                roots: list[int]) -> Plan:
        """The tree after the assigned change ``schedule[k]``, planned (``core.plan.plan_tree``) for the places the
        boats took: in every shape each follower holds the place of the boat it took over (``takes``); the
        assigned change itself is a straight move from ``old``, and the kept changes after it, up to the next
        assigned one, are planned as the file's are. Each boat keeps its own d. Pure and deterministic (the
        followers in the formation's order), so every daemon plans the same tree."""
        later = []
        for j in range(k + 1, len(schedule)):
            if schedule[j].assign != "keep":
                break
            later.append((schedule[j - 1].shape, schedule[j].shape))
        places = {name: {b: self._slots[name][takes[b]] for b in followers} for name in self.shapes}
        try:
            return plan_tree({r: self.roots.get(r, (0.0, 0.0)) for r in roots}, followers, places,
                             {b: self.members[b].d for b in followers}, later,
                             moves=[({b: old[b] for b in followers}, schedule[k].shape)])
        except PlanError as exc:
            raise FormationError(f"schedule[{k}].assign", f"the tree after the change: {exc}") from None

    def _assigned_places(self, era: Era, s: float, ds: float, dds: float) -> dict:
        """``_moving_places`` of an assigned change: every boat's centre on the straight line from its place
        when the change began to its new one, all with the one smoothstep s (so the closest pass is the one
        ``assignment.closest_pass`` found); leaders stay."""
        key = (era.at, s, ds, dds)
        if self._cache_key == key:
            return self._cache
        out: dict[int, tuple] = {}
        for i, m in era.tree.members.items():
            a, b = era.old[i], era.new[i]
            d0 = (b[0] - a[0], b[1] - a[1])
            com = ((a[0] + s * d0[0], a[1] + s * d0[1]), (ds * d0[0], ds * d0[1]), (dds * d0[0], dds * d0[1]))
            out[i] = (((com[0][0] + m.d, com[0][1]), com[1], com[2]), com, None)
        self._cache_key, self._cache = key, out
        return out

    def _assigned_change(self, era: Era, t: float) -> dict | None:
        """The moving places at t while the assigned change of ``era`` is under way (None before or after it,
        or for a step)."""
        _, cur = self.active(t)
        if cur.at != era.at or cur.profile == "step" or cur.over <= 0.0 or t >= cur.at + cur.over:
            return None
        s, ds, dds = smoothstep5((t - cur.at) / cur.over)
        return self._assigned_places(era, s, ds / cur.over, dds / cur.over ** 2)

    # ---- desired values in time ---------------------------------------------------------------------------
    def active(self, t: float) -> tuple[ShapeChange | None, ShapeChange]:
        """(previous change, current change) at time t."""
        prev, cur = None, self.schedule[0]
        for change in self.schedule[1:]:
            if change.at <= t:
                prev, cur = cur, change
        return prev, cur

    def desired(self, boat: int, t: float) -> tuple[Desired, Desired]:
        """The desired values of a follower's two outputs at time t, with their rates and accelerations."""
        if self._eras or self._eras_for is not self.schedule:
            era = self.era(t)
            if era is not None:
                places = self._assigned_change(era, t)
                if places is None:
                    return era.tree.desired(boat, t)
                m = era.tree.members[boat]
                return _from_places(places, boat, m.law, m.neighbours)
        prev, cur = self.active(t)
        m = self.members[boat]
        if prev is None or cur.profile == "step" or cur.over <= 0.0 or t >= cur.at + cur.over:
            return self._static(m, cur.shape)
        s, ds, dds = smoothstep5((t - cur.at) / cur.over)
        ds, dds = ds / cur.over, dds / cur.over ** 2
        if cur.profile == "values":
            return self._blend_values(m, prev.shape, cur.shape, s, ds, dds)
        return self._blend_slots(m, prev.shape, cur.shape, s, ds, dds)

    def desired_between(self, boat: int, law: str, neighbours: tuple[int, ...], t: float) -> tuple[Desired, Desired]:
        """Desired values of ``boat`` flying ``law`` to other ``neighbours`` than its own, from the places
        the shape (or the transition) gives the boats at t: l-psi (distance and bearing of p from the
        neighbour's centre, the formation frame's headings being 0), l-l (the two distances). This is how
        a boat re-attaches to the formation when a neighbour is lost (``usvctl.core.controller``)."""
        era = self.era(t)
        if era is not None:
            places = self._assigned_change(era, t)
            if places is None:
                return era.tree.desired_between(boat, law, neighbours, t)
            return _from_places(places, boat, law, neighbours)
        prev, cur = self.active(t)
        if prev is None or cur.profile == "step" or cur.over <= 0.0 or t >= cur.at + cur.over:
            places = self._moving_places(cur.shape, cur.shape, 0.0, 0.0, 0.0)
        else:
            s, ds, dds = smoothstep5((t - cur.at) / cur.over)
            places = self._moving_places(prev.shape, cur.shape, s, ds / cur.over, dds / cur.over ** 2)
        p = places[boat][0]
        if law == "lpsi":
            return _distance_and_angle(p, places[neighbours[0]][1])
        return _distance_and_angle(p, places[neighbours[0]][1])[0], _distance_and_angle(p, places[neighbours[1]][1])[0]

    def _static(self, m: Member, shape: str) -> tuple[Desired, Desired]:
        v = self.shapes[shape][m.id]
        if m.law == "lpsi":
            return Desired(v["l"]), Desired(v["psi"])
        return Desired(v["l"][0]), Desired(v["l"][1])

    def _blend_values(self, m, a, b, s, ds, dds) -> tuple[Desired, Desired]:
        va, vb = self.shapes[a][m.id], self.shapes[b][m.id]
        if m.law == "lpsi":
            pairs = [(va["l"], vb["l"]), (va["psi"], va["psi"] + wrap_pi(vb["psi"] - va["psi"]))]
        else:
            pairs = list(zip(va["l"], vb["l"]))
        out = [Desired(x0 + s * (x1 - x0), ds * (x1 - x0), dds * (x1 - x0)) for x0, x1 in pairs]
        return out[0], out[1]

    def _blend_slots(self, m, a, b, s, ds, dds) -> tuple[Desired, Desired]:
        places = self._moving_places(a, b, s, ds, dds)
        if m.law == "lpsi":
            return places[m.id][2]
        p = places[m.id][0]
        l1, _ = _distance_and_angle(p, places[m.neighbours[0]][1])
        l2, _ = _distance_and_angle(p, places[m.neighbours[1]][1])
        return l1, l2

    def _moving_places(self, a: str, b: str, s: float, ds: float, dds: float) -> dict:
        """Every boat's moving place between shapes a and b at smoothstep value s (with s', s'').

        Per boat: (p motion, centre-of-mass motion, None or the l-psi desired pair), each motion a
        (position, velocity, acceleration) triple in the formation frame. Leaders stay; an l-psi boat
        swings on an arc about its neighbour (distance and bearing blended, so it never cuts through
        it); an l-l boat slides on a straight line. One call per instant serves every boat (cached).
        """
        key = (a, b, s, ds, dds)
        if self._cache_key == key:
            return self._cache
        sa, sb = self._slots[a], self._slots[b]
        out: dict[int, tuple] = {}
        for i in self.order:
            m = self.members[i]
            if m.law in LAWS_ROOT:
                still = (sa[i], (0.0, 0.0), (0.0, 0.0))
                out[i] = (still, still, None)
                continue
            if m.law == "lpsi":
                va, vb = self.shapes[a][i], self.shapes[b][i]
                dl, dpsi = vb["l"] - va["l"], wrap_pi(vb["psi"] - va["psi"])
                want_l = Desired(va["l"] + s * dl, ds * dl, dds * dl)
                want_psi = Desired(va["psi"] + s * dpsi, ds * dpsi, dds * dpsi)
                q, qv, qa = out[m.neighbours[0]][1]
                c, sn = math.cos(want_psi.value), math.sin(want_psi.value)
                L, Ld, Ldd = want_l
                W, Wd = want_psi.rate, want_psi.accel
                radial, tangential = Ldd - L * W * W, L * Wd + 2.0 * Ld * W
                p = ((q[0] + L * c, q[1] + L * sn), (qv[0] + Ld * c - L * W * sn, qv[1] + Ld * sn + L * W * c),
                     (qa[0] + radial * c - tangential * sn, qa[1] + radial * sn + tangential * c))
                pair = (want_l, want_psi)
            else:
                d0 = (sb[i][0] - sa[i][0], sb[i][1] - sa[i][1])
                p = ((sa[i][0] + m.d + s * d0[0], sa[i][1] + s * d0[1]), (ds * d0[0], ds * d0[1]),
                     (dds * d0[0], dds * d0[1]))
                pair = None
            com = ((p[0][0] - m.d, p[0][1]), p[1], p[2])
            out[i] = (p, com, pair)
        self._cache_key, self._cache = key, out
        return out


def _from_places(places: dict, boat: int, law: str, neighbours: tuple[int, ...]) -> tuple[Desired, Desired]:
    """A follower's desired values from moving places: l-psi distance and bearing of its p from its neighbour's
    centre (headings 0 in the formation frame), l-l the two distances."""
    p = places[boat][0]
    if law == "lpsi":
        return _distance_and_angle(p, places[neighbours[0]][1])
    return _distance_and_angle(p, places[neighbours[0]][1])[0], _distance_and_angle(p, places[neighbours[1]][1])[0]


def _distance_and_angle(p, q) -> tuple[Desired, Desired]:
    """Distance and direction of p seen from q with their first and second derivatives (p, q moving)."""
    rx, ry = p[0][0] - q[0][0], p[0][1] - q[0][1]
    vx, vy = p[1][0] - q[1][0], p[1][1] - q[1][1]
    ax, ay = p[2][0] - q[2][0], p[2][1] - q[2][1]
    l = math.hypot(rx, ry)
    l_dot = (rx * vx + ry * vy) / l
    l_dd = (vx * vx + vy * vy + rx * ax + ry * ay - l_dot * l_dot) / l
    ang_dot = (rx * vy - ry * vx) / (l * l)
    ang_dd = (rx * ay - ry * ax) / (l * l) - 2.0 * l_dot * ang_dot / l
    return Desired(l, l_dot, l_dd), Desired(math.atan2(ry, rx), ang_dot, ang_dd)


def auto_over(formation: Formation, from_shape: str, to_shape: str, leader, at: float,
              move: float | None = None) -> float:
    """``over: auto`` in seconds: AUTO_OVER_FACTOR * longest slot path / the leader's effective speed at the
    change (``effective_speed``); ``move`` the longest path when it is known (an assigned change's)."""
    if move is None:
        move = formation.transition_path_length(from_shape, to_shape)
    return max(AUTO_OVER_MIN, AUTO_OVER_FACTOR * move / effective_speed(leader.at(at), formation.drift))


def effective_speed(q, drift: tuple[float, float] = (0.0, 0.0)) -> float:
    """The leader's speed over the ground less what the water gives a boat for free along its path.

    A slot that falls back in the formation frame at speed s asks its boat for V - s through the water,
    and the zero dynamics of Eq. 1 need forward speed through the water (the seed's stability argument):
    a current c along the path leaves V - c, and a push W along it (wind) takes the sway damping's margin
    d22 u - W (linearised heading dynamics m22 d theta'' + ... + (d22 u - W) theta = 0), as if the boat
    went W / d22 slower. ``drift`` is that along-track (east, north) velocity, c + W / d22, from the fleet
    file's environment (usvctl.config); the rule keeps the slots below half of what is left."""
    speed = math.hypot(q.vx, q.vy)
    if speed <= 0.0:
        return 1e-3
    along = (drift[0] * q.vx + drift[1] * q.vy) / speed
    return max(speed - along, 0.25 * speed, 1e-3)


# ---- places -> values: the inverse of ``Formation.slot_places`` ----------------------------------------------
def ll_sin(p: tuple[float, float], ca: tuple[float, float], cb: tuple[float, float]) -> float:
    """sin(alpha2 - alpha1) of the l-l law (Eq. 32-33) for point p and neighbours' centres ca, cb: the sign
    says the side (> 0: left of the directed line ca -> cb), its size how far from singular (0) p is."""
    a1 = math.atan2(p[1] - ca[1], p[0] - ca[0])
    a2 = math.atan2(p[1] - cb[1], p[0] - cb[0])
    return math.sin(a2 - a1)


def side_of(p: tuple[float, float], ca: tuple[float, float], cb: tuple[float, float]) -> str:
    """"left" or "right" of the directed line ca -> cb (as ``_circle_intersection`` takes it)."""
    cross = (cb[0] - ca[0]) * (p[1] - ca[1]) - (cb[1] - ca[1]) * (p[0] - ca[0])
    return "left" if cross > 0 else "right"


def values_from_place(m: Member, place: tuple[float, float], com: dict[int, tuple[float, float]],
                      where: str) -> tuple[dict, str | None]:
    """The desired values that put follower ``m``'s centre of mass at ``place`` (formation frame, every
    heading 0) given its neighbours' centres ``com``: the inverse of ``Formation.slot_places``.

    Returns ``({"l": L, "psi": PSI_rad}, None)`` for l-psi (p = place + (d, 0) seen from the neighbour's
    centre) or ``({"l": (L1, L2)}, side)`` for l-l with the mirror side p is on. ``FormationError`` at
    ``where`` when p sits on a neighbour's centre or (l-l) is nearly collinear with both
    (|sin(alpha2 - alpha1)| < SIN_MIN_GEOMETRY, the test ``_circle_intersection`` applies)."""
    p = (place[0] + m.d, place[1])
    if m.law == "lpsi":
        q = com[m.neighbours[0]]
        l = math.hypot(p[0] - q[0], p[1] - q[1])
        if l < 1e-6:
            raise FormationError(where, f"boat {m.id}'s point p (d = {m.d:g} m ahead of its centre) would sit on "
                                        f"its neighbour {m.neighbours[0]}'s centre: l-psi needs l > 0")
        return {"l": l, "psi": math.atan2(p[1] - q[1], p[0] - q[0])}, None
    a, b = m.neighbours
    ca, cb = com[a], com[b]
    ls = []
    for j, q in ((a, ca), (b, cb)):
        l = math.hypot(p[0] - q[0], p[1] - q[1])
        if l < 1e-6:
            raise FormationError(where, f"boat {m.id}'s point p would sit on its neighbour {j}'s centre")
        ls.append(l)
    if math.hypot(cb[0] - ca[0], cb[1] - ca[1]) < 1e-9:
        raise FormationError(where, f"boat {m.id}'s neighbours {a} and {b} sit at the same place: l-l is undefined")
    sin = ll_sin(p, ca, cb)
    if abs(sin) < SIN_MIN_GEOMETRY:
        raise FormationError(where, f"boat {m.id}'s point p would be nearly collinear with its neighbours {a} and "
                                    f"{b} (|sin(alpha2 - alpha1)| = {abs(sin):.3f} < {SIN_MIN_GEOMETRY}): the l-l "
                                    f"law is singular there")
    return {"l": (ls[0], ls[1])}, side_of(p, ca, cb)
