"""A planned tree: each follower's law and neighbours for a fleet's shapes (issue 12, item 3).

Input: the leaders' places and, per shape, every follower's place (centre of mass, formation frame,
every heading 0), each follower's offset d, and the planned shape changes (pairs of shapes). Output:
for each follower a law (l-psi or l-l), its neighbours, the l-l side, its depth (links to a leader)
and the reason, the same tree for every shape (a fleet file gives a boat one law).

Rules, and why:

- Depth is bounded (``max_depth``, default 2): long chains and l-l ladders amplify transients (a
  ladder of l-l boats adds position errors rung by rung, a chain of l-psi boats passes heading wobble
  down the line; ``benchmarks/bench_daemon.py`` ``grid``). A boat at depth k takes neighbours of
  depth < k only.
- l-l is the default: it holds p from two neighbours' positions alone, so a neighbour's heading
  wobble does not swing it. Its pair must be well conditioned in every shape (|sin(alpha2 - alpha1)|
  >= ``sin_shape``, default 0.5, i.e. the two links meet at 30 to 150 degrees) and stay clear of the
  singularity during every planned change (>= ``sin_change``, default 0.3, sampled along the change,
  with the same sign throughout: a boat keeps its mirror side). Among the feasible pairs of the
  ``candidates`` nearest shallow boats the planner takes the one with the shortest links for its
  conditioning (mean link length / smallest |sin|).
- l-psi only where a single neighbour suffices: to a leader (whose heading is its path's, smooth), when
  no well-conditioned pair is near (the first boats beside a lone leader, a column, a line abreast).
  l-psi never hangs on a follower, whose heading wobbles at the lever arm l.
- Boats are planned nearest to a leader first, so that the anchors (l-psi boats) grow outward and
  every boat finds shallow neighbours close by.

The changes are sampled as ``Formation`` flies them with the default ``slots`` profile: an l-psi boat's
p swings on an arc about its (fixed) leader, an l-l boat's p slides on a straight line; the quintic
smoothstep only reparametrises the path, so uniform samples of s cover it. A change with ``assign: auto``
(``moves``) starts from the centres the boats hold when it begins and moves every place on a straight line;
``Formation`` plans the tree of the roles after it with this same function. Pure: numbers in, a plan out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usvctl.core.laws import SIN_MIN_GEOMETRY

SIN_SHAPE = 0.5       # smallest |sin(alpha2 - alpha1)| a planned l-l boat may have in any shape
SIN_CHANGE = 0.3      # ... at any instant of a planned change (> laws.SIN_MIN_GEOMETRY, the refusal)
CANDIDATES = 10       # the nearest shallow boats considered as an l-l boat's neighbours
SAMPLES = 24          # samples of each change


class PlanError(ValueError):
    pass


@dataclass(frozen=True)
class Choice:
    boat: int
    law: str                      # lpsi | ll
    neighbours: tuple[int, ...]
    side: str | None
    depth: int
    sin_shapes: dict[str, float] = field(default_factory=dict)   # ll: |sin| in each shape
    sin_change: float | None = None                              # ll: smallest |sin| during the changes
    reason: str = ""


@dataclass
class Plan:
    choices: dict[int, Choice]    # followers, in planning order
    max_depth: int
    shapes: list[str]
    changes: list[tuple[str, str]]

    def depth(self) -> int:
        return max((c.depth for c in self.choices.values()), default=0)


def _sin(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sin(alpha2 - alpha1) of points p (..., 2) to neighbours a, b (same shape), as formation.ll_sin."""
    ra, rb = p - a, p - b
    cross = ra[..., 0] * rb[..., 1] - ra[..., 1] * rb[..., 0]
    return cross / np.maximum(np.hypot(ra[..., 0], ra[..., 1]) * np.hypot(rb[..., 0], rb[..., 1]), 1e-12)


def plan_tree(roots: dict[int, tuple[float, float]], followers: list[int],
              places: dict[str, dict[int, tuple[float, float]]], d: dict[int, float],
              changes: list[tuple[str, str]] = (), max_depth: int = 2, sin_shape: float = SIN_SHAPE,
              sin_change: float = SIN_CHANGE, candidates: int = CANDIDATES, samples: int = SAMPLES,
              moves: list[tuple[dict[int, tuple[float, float]], str]] = ()) -> Plan:
    """Plan every follower's law and neighbours (see the module's rules). ``places[shape][boat]`` are the
    followers' centres; ``roots`` the leaders' (fixed in the formation frame). ``moves``: changes that start
    from given centres (``{boat: (x, y)}``, not a shape) and fly every boat's place on a straight line to a
    shape, as an assigned change does (``Formation``'s eras); they are held to ``sin_change`` from their
    first instant on, and their start to no shape's ``sin_shape``."""
    if max_depth < 1:
        raise PlanError("max_depth must be at least 1")
    if not roots:
        raise PlanError("no leader: someone must lead")
    if sin_change < SIN_MIN_GEOMETRY:
        raise PlanError(f"sin_change must be at least laws.SIN_MIN_GEOMETRY ({SIN_MIN_GEOMETRY})")
    shapes = list(places)
    changes = [tuple(c) for c in changes if c[0] != c[1]]
    inner = np.linspace(0.0, 1.0, samples + 1)[1:-1]
    # centres: per shape (F, 2) and per change (samples, 2) of every planned boat
    com = {i: {name: np.asarray(places[name][i], float) for name in shapes} for i in followers}
    for i, q in roots.items():
        com[i] = {name: np.asarray(q, float) for name in shapes}
    straight = set()
    for k, (start, to) in enumerate(moves):   # a move's start is a pseudo-shape only its change sees
        if to not in places:
            raise PlanError(f"move {k}: no shape {to!r}")
        name = f"<move {k}>"
        for i in com:
            com[i][name] = np.asarray(start[i] if i in start else com[i][to], float)
        changes.append((name, to))
        straight.add((name, to))
    svals = {c: np.linspace(0.0, 1.0, samples + 1)[:-1] if c in straight else inner for c in changes}
    moving: dict[int, dict[tuple[str, str], np.ndarray]] = {
        i: {c: np.repeat(np.asarray(q, float)[None, :], len(svals[c]), axis=0) for c in changes}
        for i, q in roots.items()}
    depth = {i: 0 for i in roots}

    def mean_dist(i: int, j: int) -> float:
        return float(np.mean([np.hypot(*(com[i][n] - com[j][n])) for n in shapes]))

    order = sorted(followers, key=lambda i: (min(mean_dist(i, r) for r in roots), followers.index(i)))
    choices: dict[int, Choice] = {}
    for i in order:
        p = {n: com[i][n] + (d[i], 0.0) for n in shapes}
        shallow = [j for j in depth if depth[j] < max_depth]
        near = sorted(shallow, key=lambda j: mean_dist(i, j))[:candidates]
        best = None
        p_moving = {c: com[i][c[0]] + (d[i], 0.0) + svals[c][:, None] * (com[i][c[1]] - com[i][c[0]])
                    for c in changes}
        for ka, a in enumerate(near):
            for b in near[ka + 1:]:
                sins = {n: float(_sin(p[n], com[a][n], com[b][n])) for n in shapes}
                signs = {math.copysign(1.0, v) for v in sins.values()}
                if len(signs) > 1 or min(abs(v) for v in sins.values()) < sin_shape:
                    continue
                worst = min(abs(v) for v in sins.values())
                during = math.inf
                ok = True
                for c in changes:
                    v = _sin(p_moving[c], moving[a][c], moving[b][c])
                    if np.any(np.sign(v) != next(iter(signs))) or np.min(np.abs(v)) < sin_change:
                        ok = False
                        break
                    during = min(during, float(np.min(np.abs(v))))
                if not ok:
                    continue
                links = float(np.mean([np.hypot(*(p[n] - com[a][n])) + np.hypot(*(p[n] - com[b][n]))
                                       for n in shapes])) / 2
                cost = links / worst
                if best is None or cost < best[0]:
                    first, second = (a, b) if next(iter(signs)) > 0 else (b, a)   # left of first -> second
                    best = (cost, first, second, {n: abs(v) for n, v in sins.items()}, during, links)
        if best is not None:
            _, a, b, sins, during, links = best
            k = 1 + max(depth[a], depth[b])
            sin_c = None if during == math.inf else during
            why = (f"l-l to {a} and {b}: the two links meet well away from collinear in every shape "
                   f"(|sin| {', '.join(f'{n} {v:.2f}' for n, v in sins.items())}"
                   + (f"; >= {sin_c:.2f} during the changes" if sin_c is not None else "")
                   + f"), links {links:.1f} m on average; depth {k}")
            choices[i] = Choice(i, "ll", (a, b), "left", k, sins, sin_c, why)
            for c in changes:
                moving.setdefault(i, {})[c] = p_moving[c] - (d[i], 0.0)
        else:
            r = min(roots, key=lambda j: mean_dist(i, j))
            why = (f"l-psi to leader {r}: no pair of shallow neighbours within reach meets p at |sin| >= "
                   f"{sin_shape:g} in every shape" + (f" and >= {sin_change:g} during the changes" if changes else "")
                   + "; one neighbour suffices when it is a leader; depth 1")
            choices[i] = Choice(i, "lpsi", (r,), None, 1, reason=why)
            q = com[r][shapes[0]]
            for c in changes:   # an arc about the leader: distance and bearing of p blended
                s = svals[c]
                if c in straight:
                    moving.setdefault(i, {})[c] = p_moving[c] - (d[i], 0.0)
                    continue
                pa, pb = com[i][c[0]] + (d[i], 0.0) - q, com[i][c[1]] + (d[i], 0.0) - q
                la, lb = math.hypot(*pa), math.hypot(*pb)
                ta = math.atan2(pa[1], pa[0])
                dt = math.remainder(math.atan2(pb[1], pb[0]) - ta, 2 * math.pi)
                L, T = la + s * (lb - la), ta + s * dt
                moving.setdefault(i, {})[c] = np.stack([q[0] + L * np.cos(T) - d[i], q[1] + L * np.sin(T)], axis=1)
        depth[i] = choices[i].depth
    return Plan(choices, max_depth, shapes, [c for c in changes if c not in straight])
