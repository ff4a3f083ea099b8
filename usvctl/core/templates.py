"""Formation templates: the slots of n followers from a kind and a spacing (issue 12, item 2).

A shape may say ``template: {kind: KIND, spacing: S, ...}`` instead of a slot per boat. The template
gives the followers of the fleet, in file order, their slots: formation-frame places of their centres
(x forward along the leader's heading, y to its left, metres, the first leader's centre at (0, 0)).
Places are numbered from the leader outward, nearest first and left before right, in every kind, so
that the k-th follower sits in a similar part of every shape (a change between two templates moves
boats across the formation as little as the kinds allow).

Kinds and their parameters (``spacing`` S > 0 is the distance between neighbouring places):

==============  =========================================================================================
``line_abreast`` beside the leader: (0, +S), (0, -S), (0, +2S), (0, -2S), ...
``column``       behind the leader: (-S, 0), (-2S, 0), ...
``vee``          two arms back from the leader at ``angle_deg`` (default 45) each side of its track, S
                 apart along an arm: r-th place of an arm (-r S cos a, +-r S sin a), left arm first;
                 needs 2 followers (one per arm)
``echelon``      one arm: (-k S cos a, -k S sin a) on ``side: right`` (default) or + on ``left``,
                 ``angle_deg`` a (default 45)
``diamond``      a square lattice turned 45 degrees with the leader at its front corner, rows of
                 1, 2, ..., m, ..., 2, 1 (m x m places, m the smallest that holds the fleet), filled row by
                 row from the front, each row from its centre outward; neighbours S apart (rows
                 S / sqrt 2 apart); needs 3 followers (a leader and three boats make the smallest diamond)
``grid``         rows behind the leader, ``columns`` abreast (default ceil(sqrt n)), S apart both ways,
                 centred on the leader's track, each row filled from its centre outward
``circle``       the leader and its followers evenly spaced on a circle, the leader at its front point
                 (the centre R behind it); R = ``radius``, or by default the R that puts neighbours on the
                 circle S apart (chord); followers alternate left and right from the leader back;
                 needs 2 followers
==============  =========================================================================================

Every boat heads like the leader. Pure: numbers in, places out; ``TemplateError`` names the parameter.
"""

from __future__ import annotations

import math

KINDS = ("line_abreast", "column", "vee", "echelon", "diamond", "grid", "circle")
MIN_FOLLOWERS = {"line_abreast": 1, "column": 1, "vee": 2, "echelon": 1, "diamond": 3, "grid": 1, "circle": 2}
PARAMETERS = {"line_abreast": (), "column": (), "vee": ("angle_deg",), "echelon": ("angle_deg", "side"),
              "diamond": (), "grid": ("columns",), "circle": ("radius",)}
DEFAULT_ANGLE_DEG = 45.0


class TemplateError(ValueError):
    """A template that gives no shape; ``field`` is the template's key at fault ("" for the whole)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field, self.message = field, message


def _outward(k: int) -> tuple[int, float]:
    """(rank, sign) of the k-th place (1-based) numbered outward, left (+1) before right (-1)."""
    return (k + 1) // 2, (1.0 if k % 2 else -1.0)


def _row_outward(width: int) -> list[float]:
    """Lateral offsets (in spacings) of a row of ``width`` places, from its centre outward, left first."""
    offsets = [c - (width - 1) / 2 for c in range(width)]
    return sorted(offsets, key=lambda y: (abs(y), -y))


def template_slots(spec: dict, n: int) -> list[tuple[float, float]]:
    """The slots of ``n`` followers for a template ``spec`` ({kind, spacing, ...}), in the followers' order."""
    kind = spec.get("kind")
    if kind not in KINDS:
        raise TemplateError("kind", f"unknown template kind {kind!r} (kinds are {', '.join(KINDS)})")
    unknown = sorted(set(spec) - {"kind", "spacing", *PARAMETERS[kind]})
    if unknown:
        raise TemplateError(unknown[0], f"a {kind} template takes no {unknown[0]!r} "
                                        f"(it takes spacing{''.join(', ' + p for p in PARAMETERS[kind])})")
    if n < MIN_FOLLOWERS[kind]:
        raise TemplateError("", f"a {kind} needs at least {MIN_FOLLOWERS[kind]} followers, the fleet has {n}")
    S = spec.get("spacing")
    if S is None and not (kind == "circle" and "radius" in spec):
        raise TemplateError("spacing", "is missing")
    if S is not None and not (isinstance(S, (int, float)) and math.isfinite(S) and S > 0):
        raise TemplateError("spacing", f"must be a number > 0, got {S!r}")
    angle = math.radians(spec.get("angle_deg", DEFAULT_ANGLE_DEG))
    if kind in ("vee", "echelon") and not 0.0 < angle <= math.pi / 2:
        raise TemplateError("angle_deg", f"must be in (0, 90] degrees, got {spec['angle_deg']!r}")
    ca, sa = math.cos(angle), math.sin(angle)
    if kind == "line_abreast":
        return [(0.0, sign * rank * S) for rank, sign in map(_outward, range(1, n + 1))]
    if kind == "column":
        return [(-k * S, 0.0) for k in range(1, n + 1)]
    if kind == "vee":
        return [(-rank * S * ca, sign * rank * S * sa) for rank, sign in map(_outward, range(1, n + 1))]
    if kind == "echelon":
        side = spec.get("side", "right")
        if side not in ("left", "right"):
            raise TemplateError("side", f"must be left or right, got {side!r}")
        sign = 1.0 if side == "left" else -1.0
        return [(-k * S * ca, sign * k * S * sa) for k in range(1, n + 1)]
    if kind == "diamond":
        m = math.isqrt(n)            # the smallest m with m * m >= n + 1 (the leader takes one corner)
        while m * m < n + 1:
            m += 1
        h = S / math.sqrt(2.0)
        out = []
        for r in range(1, 2 * m - 1):
            cells = [(i, r - i) for i in range(max(0, r - m + 1), min(r, m - 1) + 1)]
            cells.sort(key=lambda c: (abs(c[0] - c[1]), c[1] - c[0]))
            out += [(-r * h, (i - j) * h) for i, j in cells]
        return out[:n]
    if kind == "grid":
        columns = spec.get("columns", math.ceil(math.sqrt(n)))
        if not (isinstance(columns, int) and columns >= 1):
            raise TemplateError("columns", f"must be a whole number >= 1, got {columns!r}")
        out, row = [], 0
        while len(out) < n:
            row += 1
            out += [(-row * S, y * S) for y in _row_outward(columns)]
        return out[:n]
    # circle
    R = spec.get("radius")
    if R is None:
        R = S / (2.0 * math.sin(math.pi / (n + 1)))
    elif not (isinstance(R, (int, float)) and math.isfinite(R) and R > 0):
        raise TemplateError("radius", f"must be a number > 0, got {R!r}")
    step = 2.0 * math.pi / (n + 1)
    out = []
    for rank, sign in map(_outward, range(1, n + 1)):
        phi = sign * rank * step
        out.append((-R + R * math.cos(phi), R * math.sin(phi)))
    return out
