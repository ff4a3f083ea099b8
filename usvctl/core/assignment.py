"""Which boat takes which place at a shape change (``assign: auto``, issue 12 item 4). Pure: places in, a
permutation and its figures out; every daemon computes the same from the same fleet file and command.

Input: the followers' centres now (``old``, boat -> (x, y) in the formation frame, every heading 0) and the
new shape's places (``new``, role -> (x, y): the place of the boat that has that role in the file), and the
leaders' places (never reassigned: a leader's path is its own). Output: boat -> role, the optimum of

    min over permutations pi of  sum_i c(|old_i - new_pi(i)|)

solved exactly by ``scipy.optimize.linear_sum_assignment`` (the shortest augmenting path method of Crouse,
"On implementing 2D rectangular assignment algorithms", IEEE T-AES 52(4), 2016). Two costs are tried, in
this order:

- ``travel``: c(r) = r, the least total travel. Its straight paths never cross: if boat i's path
  a_i -> b_i crossed boat k's a_k -> b_k at X, then by the triangle inequality |a_i b_k| + |a_k b_i| <
  |a_i X| + |X b_k| + |a_k X| + |X b_i| = |a_i b_i| + |a_k b_k| (strict unless the four points are
  collinear), so swapping the two goals would shorten the sum: a minimum-weight Euclidean bipartite matching
  has no two crossing segments (the classical uncrossing argument: it solves the 1979 Putnam problem A4, and
  it is why an optimal travelling salesman's tour in the plane never crosses itself).
- ``squared``: c(r) = r^2, only when no assignment of the first keeps the separation without a crossing
  (a vee's arm folding into a diamond: boats of one arm pass each other too close). With every boat moving
  on its straight line under one common profile s(t) (as ``Formation`` flies an assigned change),
  swap-optimality gives (a_i - a_k) . (b_i - b_k) >= 0 for every pair, so the gap
  |(1 - s)(a_i - a_k) + s (b_i - b_k)|^2 >= (1 - s)^2 |a_i - a_k|^2 + s^2 |b_i - b_k|^2
  >= min(|a_i - a_k|, |b_i - b_k|)^2 / 2 at every s: no pair
  ever closer than 1/sqrt(2) of its smaller gap at the two ends (Turpin, Michael, Kumar, "CAPT: Concurrent
  assignment and planning of trajectories for multiple robots", IJRR 33(1), 2014). Its paths may cross, at
  different times: what is checked for it is the closest pass alone, and the crossings are reported
  (``Assignment.crossings``).

The first candidate with no two crossing paths and no pair (leaders included) closer than ``separation``
along the simultaneous straight motion is taken: the optimum of total travel when it has no such conflict,
else the least total travel among the assignments without one (``_search``: best-first branching on the
conflicts, exact, up to ``MAX_SEARCH`` nodes), else the least squared cost without a close pass; none:
``AssignmentError`` naming the conflict of each optimum.

Determinism: the costs are made integers (micrometres of the cost, times n + 1, plus 1 for a boat that
changes role), so that among assignments equally good to the micrometre the one that keeps the most roles
wins, and the solver sees the same exact matrix (rows and columns in id order, whatever the order of the
dicts) on every host: the same permutation everywhere, no negotiation.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

COSTS = ("travel", "squared")
MAX_SEARCH = 64      # assignments the search may look at per cost (``_search``) before it gives up
_QUANTUM = 1e-6     # m (m^2 for squared): the integer unit of the costs


class AssignmentError(ValueError):
    """No assignment meets the separation (or the input is unusable); the message says which pair, where."""


@dataclass(frozen=True)
class Assignment:
    """The permutation ``takes`` (boat -> role) and what it costs: the total and the longest straight travel,
    the closest pass (centres, m) between which boats and at which s of the change, and the cost used."""

    takes: dict[int, int]
    total: float
    longest: float
    closest: float
    closest_pair: tuple[int, int] | None
    closest_s: float
    cost: str
    searched: int = 0    # 0: the optimum of its cost; k: k cheaper ones had a conflict (``_search``)
    crossings: int = 0   # pairs of straight paths that cross (squared only: passed at different times)


def _places(d: Mapping[int, tuple[float, float]], where: str) -> tuple[list[int], np.ndarray]:
    ids = sorted(d)
    xy = np.array([[float(d[i][0]), float(d[i][1])] for i in ids], float).reshape(len(ids), 2)
    if not np.all(np.isfinite(xy)):
        raise AssignmentError(f"{where}: every place must be finite")
    return ids, xy


def closest_pass(a: np.ndarray, b: np.ndarray) -> tuple[float, int, int, float]:
    """(gap, i, k, s): the smallest distance between two points moving at once on straight lines a -> b
    (rows; s from 0 to 1 for all), the pair's rows and the s where it happens. The gap of a pair is
    |da + s (db - da)|, closest at s* = clamp(-da . w / |w|^2, 0, 1) with w = db - da."""
    n = len(a)
    if n < 2:
        return math.inf, -1, -1, 0.0
    da = a[:, None, :] - a[None, :, :]
    w = (b[:, None, :] - b[None, :, :]) - da
    ww = np.einsum("ijk,ijk->ij", w, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(ww > 0.0, np.clip(-np.einsum("ijk,ijk->ij", da, w) / np.where(ww > 0, ww, 1.0), 0.0, 1.0), 0.0)
    gap = np.hypot(*(da + s[..., None] * w).transpose(2, 0, 1))
    gap[np.diag_indices(n)] = np.inf
    flat = int(np.argmin(gap))
    i, k = divmod(flat, n)
    return float(gap[i, k]), min(i, k), max(i, k), float(s[i, k])


def crossing_pairs(a: np.ndarray, b: np.ndarray) -> list[tuple[int, int]]:
    """Rows (i, k), i < k, whose segments a_i -> b_i and a_k -> b_k properly cross (each one's ends strictly on
    the two sides of the other's line); a boat that does not move has no segment."""
    def orient(p, q, r):   # sign of the cross product (q - p) x (r - p), pairwise (n, n)
        return np.sign((q[:, None, 0] - p[:, None, 0]) * (r[None, :, 1] - p[:, None, 1])
                       - (q[:, None, 1] - p[:, None, 1]) * (r[None, :, 0] - p[:, None, 0]))
    moving = np.hypot(*(b - a).T) > 1e-9
    d1, d2 = orient(a, b, a), orient(a, b, b)    # [i, k]: the sides of k's start and end from i's line
    cross = (d1 * d2 < 0) & (d1.T * d2.T < 0) & moving[:, None] & moving[None, :]
    i, k = np.nonzero(np.triu(cross, 1))
    return list(zip(i.tolist(), k.tolist()))


def _conflict(a: np.ndarray, goal: np.ndarray, r: np.ndarray, separation: float, names: list[int],
              crossing: bool) -> tuple[tuple[int, ...], str, tuple] | None:
    """Why the moves a -> goal (with the leaders r fixed) cannot be flown: (the followers' rows at fault, the
    words, (gap, pair, s) of the closest pass), or None. A crossing (when ``crossing`` counts) or a close pass
    is a matter of two boats' moves only, a close pass with a leader of one."""
    n = len(a)
    gap, i, k, s = closest_pass(np.vstack([a, r]), np.vstack([goal, r]))
    pair = (names[i], names[k]) if i >= 0 else None
    crossed = crossing_pairs(a, goal) if crossing else []
    if crossed:
        x, y = crossed[0]
        return (x, y), f"the paths of boats {names[x]} and {names[y]} cross", (gap, pair, s)
    if gap < separation:
        return tuple(q for q in (i, k) if q < n), f"boats {pair[0]} and {pair[1]} pass {gap:.2f} m apart at " \
                                                  f"s = {s:.2f}", (gap, pair, s)
    return None


def _search(ints: np.ndarray, conflict, limit: int) -> tuple[np.ndarray | None, int, str]:
    """The least-cost assignment (column of each row) with no conflict, by best-first branching on conflicts:
    a node is a set of banned (row, column) pairs, its bound the optimum of ``linear_sum_assignment`` with
    them at infinity; a popped optimum whose moves conflict (rows i, k) splits into "i not to its column" and
    "k not to its column", which between them hold every assignment without that conflict (it depends on
    those two moves only), so the first conflict-free one popped is the optimum of all that have none.
    Returns (columns or None, nodes popped, the first refusal's words); at most ``limit`` nodes. Ties go to
    the node made first: the same search on every host."""
    from scipy.optimize import linear_sum_assignment   # here: scipy costs a daemon 40 MB, needed only to assign
    base = np.asarray(ints, float)

    def solve(banned: frozenset):
        c = base.copy()
        for i, j in banned:
            c[i, j] = np.inf
        try:
            rows, cols = linear_sum_assignment(c)
        except ValueError:    # every assignment uses a banned pair
            return None
        total = float(c[rows, cols].sum())
        return None if not math.isfinite(total) else (total, cols[np.argsort(rows)])

    first = solve(frozenset())
    heap, seq, seen, why = [(first[0], 0, frozenset(), first[1])], 0, {frozenset()}, ""
    popped = 0
    while heap and popped < limit:
        _, _, banned, cols = heapq.heappop(heap)
        popped += 1
        found = conflict(cols)
        if found is None:
            return cols, popped, why
        why = why or found[1]
        for q in found[0]:
            child = banned | {(q, int(cols[q]))}
            if child in seen:
                continue
            seen.add(child)
            sub = solve(child)
            if sub is not None:
                seq += 1
                heapq.heappush(heap, (sub[0], seq, child, sub[1]))
    return None, popped, why


def optimal_assignment(old: Mapping[int, tuple[float, float]], new: Mapping[int, tuple[float, float]],
                       roots: Mapping[int, tuple[float, float]] = None, separation: float = 0.0) -> Assignment:
    """The assignment boat -> role (module docstring): ``old`` the followers' centres now (keyed by boat),
    ``new`` the new shape's places of the followers' roles (keyed by role; the same ids: a boat's role is
    the id of the file's boat whose slot it takes), ``roots`` the leaders' places (fixed; they count for the
    closest pass), ``separation`` the smallest gap allowed between centres (the safety layer's
    ``min_separation``). ``AssignmentError`` when the ids differ or no candidate keeps the separation."""
    if set(old) != set(new):
        raise AssignmentError(f"the boats {sorted(old)} and the new shape's roles {sorted(new)} differ")
    boats, a = _places(old, "old places")
    roles, b = _places(new, "new places")
    root_ids, r = _places(dict(roots or {}), "leaders' places")
    n = len(boats)
    if n == 0:
        return Assignment({}, 0.0, 0.0, math.inf, None, 0.0, "travel")
    dist = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    keep = np.array(boats)[:, None] != np.array(roles)[None, :]
    names = boats + root_ids
    refusals = []
    for cost in COSTS:
        c = dist if cost == "travel" else dist * dist
        ints = np.rint(c / _QUANTUM) * (n + 1) + keep
        if float(ints.max()) * n >= 2.0 ** 52:
            raise AssignmentError(f"places too far apart for exact costs ({float(dist.max()):.3g} m)")
        crossing = cost == "travel"
        cols, popped, why = _search(ints, lambda cols: _conflict(a, b[cols], r, separation, names, crossing),
                                    MAX_SEARCH)
        if cols is not None:
            goal = b[cols]
            gap, i, k, s = closest_pass(np.vstack([a, r]), np.vstack([goal, r]))
            lengths = np.hypot(*(goal - a).T)
            takes = {boats[q]: roles[int(cols[q])] for q in range(n)}
            return Assignment(takes, float(lengths.sum()), float(lengths.max()), gap,
                              (names[i], names[k]) if i >= 0 else None, s, cost, popped - 1,
                              len(crossing_pairs(a, goal)))
        refusals.append(f"{cost}: {why} in the optimum" + (f", and {popped - 1} more assignments searched"
                                                           if popped > 1 else ""))
    raise AssignmentError(f"no assignment keeps the separation {separation:g} m between centres "
                          f"({'; '.join(refusals)})")
