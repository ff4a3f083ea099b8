"""The per-boat controller: what one boat does at each control tick, pure (no I/O, no clock).

Inputs: the fleet time ``now``; the boat's own measurement (core frame: position, heading, velocity over
the ground, yaw rate: what GPS and the attitude estimate give); its neighbours as the bus sees them,
``{id: (state or None, "fresh" | "stale" | "lost")}`` (any object with x, y, vx, vy, ax, ay, theta,
omega, alpha: a ``laws.Neighbour`` or a bus ``NeighbourState`` extrapolated to ``now``).

Outputs (``ControlOutput``): the law's F and T, the actuator commands and the F, T they really make
(``usvctl.core.mixer``), saturation, what the law saw (outputs, errors, guard), the desired values, the
failsafe mode and its reason, and the state to publish with the acceleration it now commands (seed Eq. 2).

The same object flies the boat in ``usvctl run``, ``usvctl sim`` and ``usvctl check``, and a virtual leader
in ``usvctl leader``: what ``check`` predicts is what the boat does.

Failsafes (``Failsafe``, the ``failsafe`` field of a boat's status):
- ``fallback_lpsi``: an l-l boat whose neighbour has been stale or lost for longer than
  ``neighbour_timeout_s`` holds l-psi to the other one, at the distance and view angle it had then;
- ``hold_heading``: no usable neighbour: hold the heading, F = 0, the boat slows down on its own drag
  (``laws.hold_heading``); below ``STOPPED_SPEED``, neutral (guard ``stopped``);
- ``neutral``: the law's output was not finite: neutral thrust for this tick;
- back to ``none`` as soon as every neighbour is usable again (a stale one is used, extrapolated, until
  the timeout).

A virtual leader is a path of the fleet file at fleet time (``virtual_vehicle``, what ``usvctl leader``
publishes), so a follower can fly it without its publisher: with ``leaders_from_file=True`` (the daemons'
default, ``daemon: {leader_from_file: ...}``) a virtual neighbour the boat has heard once and whose state is
not fresh is replaced by the file's own, computed at ``now``: mode ``leader_from_file``, and back to
``none`` on its first fresh state (the same path at the same time: nothing to blend). A boat that never heard
its leader (a start before it, or a restart while it is down) flies the failsafes above instead.

Re-attachment (``reattach=True``, the daemons' default, ``daemon: {reattach: ...}``) replaces
``fallback_lpsi``: a boat whose neighbour is unusable flies to the lost boat's own neighbours instead (or the
boat's ``reattach:`` list), with desired values from the places the shape gives the boats
(``Formation.desired_between``), so its slot stays where the shape puts it relative to the boats that are
left; an l-l boat keeps l-l with the replacement whose geometry is best conditioned, or l-psi to the
neighbour it kept when none is. The switch blends from the outputs the boat had to the new desired values
with the quintic smoothstep of a shape change, over ``AUTO_OVER_FACTOR`` times the largest change divided
by the leader's speed (at least ``AUTO_OVER_MIN``): mode ``reattached``. When the lost boat is back the
boat rejoins its own neighbours through the same blend (mode ``rejoining``), then ``none``. A boat that was
holding its heading (nobody to fly to) holds no geometry to blend from: it flies its law at once, as the
plain failsafe does. Until a boat has heard all its own neighbours once it is not re-attached at all but
flies the plain failsafe (the daemons start one by one: at a start a stand-in's slot says where the boat
should be relative to boats that are not yet where the shape puts them, and flying there drove a compose
fleet's boat astern during its warm-up).

The mirror side (with re-attachment): the two distances of l-l (Eq. 30) have two solutions, one on each side
of the line from the first neighbour to the second, and the seed's law holds whichever the boat is nearer;
a transient (a late start, a boat pushed across the line) can leave it on the mirror one, a shape the file
did not ask for, and a later shape change then drives it across its neighbours. An l-l boat whose point p is
on the wrong side of that line by more than ``MIRROR_BAND`` times its slot's own distance from it flies l-psi
to its first neighbour at its slot (``Formation.desired_between``, blended as a re-attachment): mode
``recovering_side``; once it is on its side by that margin it rejoins l-l through the same blend. In flight
on its slot the boat is that whole distance on its side, so the recovery never acts on a converged fleet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Mapping, NamedTuple

from usvctl.core import laws
from usvctl.core.formation import (AUTO_OVER_FACTOR, AUTO_OVER_MIN, LAWS_ROOT, SIN_MIN_GEOMETRY, Formation,
                                   ShapeChange, effective_speed, smoothstep5)
from usvctl.core.frames import body_velocity, offset_point, wrap_pi
from usvctl.core.laws import NO_DRIFT, Desired, Drift, LawResult, Neighbour, Own
from usvctl.core.lag_command import LagCommand
from usvctl.core.mixer import PropellerRudder, mixer_from_config
from usvctl.core.model import world_accelerations
from usvctl.core.neighbours import FRESH, LOST
from usvctl.core.safety import SafetyFilter, SafetyResult

STOPPED_SPEED = 0.2          # m/s: in hold_heading below this, neutral
DEFAULT_NEIGHBOUR_TIMEOUT_S = 1.0
NONE, FALLBACK_LPSI, HOLD_HEADING, NEUTRAL = "none", "fallback_lpsi", "hold_heading", "neutral"
REATTACHED, REJOINING, RECOVERING_SIDE = "reattached", "rejoining", "recovering_side"
LEADER_FROM_FILE = "leader_from_file"
MIRROR_BAND = 0.5            # the mirror side's hysteresis, a share of the slot's distance from its neighbours' line


class Measurement(NamedTuple):
    """What a boat senses of itself, in the core frame: position (ENU plane), heading theta (CCW from
    East), velocity over the ground (world east, north) and yaw rate (CCW)."""

    x: float
    y: float
    theta: float
    vx: float
    vy: float
    r: float

    @classmethod
    def of_state(cls, state, current: tuple[float, float] = (0.0, 0.0)) -> Measurement:
        """The measurement of a hull in state [x, y, theta, u, v, r] (velocities through the water) in a
        uniform current: ground velocity = R(theta) [u, v] + current."""
        x, y, th, u, v, r = state
        c, s = math.cos(th), math.sin(th)
        return cls(x, y, th, u * c - v * s + current[0], u * s + v * c + current[1], r)  # R(theta) [u, v] + current


class Estimate(NamedTuple):
    """What the estimator knows of a boat (usvctl.core.estimator): the state with u, v through the water,
    and the drift (current and lumped force) that the compensated laws take."""

    own: Own
    drift: Drift


class ControlOutput(NamedTuple):
    F: float                                # what the actuators make of the commands [N]
    T: float                                # [N m]
    F_law: float                            # what the law asked
    T_law: float
    commands: tuple[float, float] | None    # normalised actuator commands; None for a virtual vehicle
    saturated: bool
    result: LawResult | None                # what the law saw; None for a virtual vehicle
    desired: tuple | None                   # the desired output values (for traces and statuses)
    mode: str                               # failsafe mode
    reason: str                             # why, in words ("" when none)
    published: Neighbour                    # own state and commanded accelerations (world frame)
    drift: Drift = NO_DRIFT                 # the water the laws compensated (the estimate's), for the record
    safety: SafetyResult | None = None      # what the safety layer did (None: no layer, or nothing around)


@dataclass
class Fallback:
    """The l-psi an l-l boat flies to its remaining neighbour: distance and view angle frozen."""

    to: int
    l: float
    psi: float


class Failsafe:
    """The failsafe state machine of one boat (see the module docstring): which neighbours are usable,
    and what the boat flies when some are not."""

    def __init__(self, neighbours: tuple[int, ...], timeout_s: float = DEFAULT_NEIGHBOUR_TIMEOUT_S):
        self.neighbours = neighbours
        self.timeout_s = timeout_s
        self.mode = NONE
        self.reason = ""
        self.stale_since: dict[int, float] = {}   # fleet time each unfresh neighbour stopped being fresh
        self.fallback: Fallback | None = None
        self.theta_hold: float | None = None

    def usable(self, now: float, views: Mapping) -> dict[int, object]:
        """The neighbours the law may use at ``now``: present, and fresh or not fresh for at most the timeout."""
        out = {}
        stale = self.stale_since
        for j in self.neighbours:
            s, status = views.get(j, (None, "lost"))
            if status == FRESH and not stale:   # the usual tick: nothing to remember
                out[j] = s
                continue
            if status == FRESH:
                self.stale_since.pop(j, None)
            else:
                self.stale_since.setdefault(j, now)
            if s is not None and now - self.stale_since.get(j, now) <= self.timeout_s:
                out[j] = s
        return out

    def all_well(self) -> None:
        if self.mode != NONE or self.fallback is not None or self.theta_hold is not None:
            self.mode, self.reason, self.fallback, self.theta_hold = NONE, "", None, None

    def fall_back(self, own: Own, d: float, j: int, nb) -> Fallback:
        """Enter (or stay in) fallback_lpsi to neighbour j, freezing the geometry when it is entered."""
        if self.fallback is None or self.fallback.to != j:
            px, py = offset_point(own.x, own.y, own.theta, d)
            self.fallback = Fallback(j, math.hypot(px - nb.x, py - nb.y),
                                     wrap_pi(math.atan2(py - nb.y, px - nb.x) - nb.theta))
        lost = [k for k in self.neighbours if k != j]
        self.mode = FALLBACK_LPSI
        self.reason = (f"neighbour {', '.join(map(str, lost))} unusable: l-psi to {j} at l = "
                       f"{self.fallback.l:.2f} m, psi = {math.degrees(self.fallback.psi):.1f} deg")
        return self.fallback

    def hold(self, own: Own) -> float:
        """Enter (or stay in) hold_heading; the heading held."""
        if self.theta_hold is None:
            self.theta_hold = own.theta
        self.mode = HOLD_HEADING
        self.reason = f"no usable neighbour: holding heading {math.degrees(self.theta_hold):.0f} deg, slowing down"
        return self.theta_hold


@dataclass(frozen=True)
class Attachment:
    """What a follower flies while re-attached or rejoining: its law, to which neighbours (l-l: on which
    side), and the blend from the outputs it had at schedule time ``since`` over ``over`` seconds."""

    law: str
    neighbours: tuple[int, ...]
    side: str | None
    since: float
    start: tuple[float, float]
    over: float

    def blend(self, t: float, want: tuple[Desired, Desired]) -> tuple[Desired, Desired]:
        """The desired values at t: y0 + s (Y - y0) with the smoothstep s of the shape changes, and its
        first and second derivatives (Y's own rates carried through); Y once the blend is over."""
        if self.over <= 0.0 or t >= self.since + self.over:   # no blend (after holding the heading), or done
            return want
        tau = (t - self.since) / self.over
        s, ds, dds = smoothstep5(tau)
        ds, dds = ds / self.over, dds / self.over ** 2
        out = []
        for k, (y0, y) in enumerate(zip(self.start, want)):
            gap = wrap_pi(y.value - y0) if (self.law == "lpsi" and k == 1) else y.value - y0
            out.append(Desired(y0 + s * gap, ds * gap + s * y.rate, dds * gap + 2.0 * ds * y.rate + s * y.accel))
        return out[0], out[1]


def _signed_distance(px: float, py: float, ax: float, ay: float, cx: float, cy: float) -> float:
    """Distance of (px, py) from the line a -> c, positive to its left (``laws.ll_side``'s convention)."""
    dx, dy = cx - ax, cy - ay
    n = math.hypot(dx, dy)
    return (dx * (py - ay) - dy * (px - ax)) / n if n > 0.0 else 0.0


def measured_outputs(own: Own, d: float, law: str, nbs: tuple) -> tuple[float, float]:
    """The two outputs of ``law`` to neighbour states ``nbs`` now: l-psi (l, psi), l-l (l1, l2)."""
    px, py = offset_point(own.x, own.y, own.theta, d)
    if law == "lpsi":
        nb = nbs[0]
        return math.hypot(px - nb.x, py - nb.y), wrap_pi(math.atan2(py - nb.y, px - nb.x) - nb.theta)
    return tuple(math.hypot(px - nb.x, py - nb.y) for nb in nbs)


def virtual_vehicle(trajectory, t: float) -> tuple[tuple, Neighbour]:
    """State [x, y, theta, u, v, r] and neighbour data of a virtual vehicle on its path at schedule time t,
    heading tangent to the path (seed Eq. 15)."""
    q = trajectory.at(t)
    th, om, al = q.heading()
    return (q.x, q.y, th, math.hypot(q.vx, q.vy), 0.0, om), Neighbour(q.x, q.y, q.vx, q.vy, q.ax, q.ay, th, om, al)


_NAN9 = Neighbour(*(math.nan,) * 9)


class BoatController:
    """One boat's law, failsafes and mixing. ``boat`` is a resolved ``usvctl.config.BoatConfig`` (id, law,
    neighbours, d, lambda, vessel, actuators, trajectory); ``formation`` the fleet's formation (the
    controller applies formation commands to it, so each daemon owns its copy); ``start`` the fleet time
    of the schedule's t = 0; ``lag`` the lag-aware command of thrusters that lag (None: the mixer's commands
    go out as they are)."""

    def __init__(self, boat, formation: Formation, start: float = 0.0,
                 neighbour_timeout_s: float = DEFAULT_NEIGHBOUR_TIMEOUT_S, safety: SafetyFilter | None = None,
                 reattach: bool = False, leaders_from_file: bool = False, lag: LagCommand | None = None):
        self.boat = boat
        self.lag = lag
        self._config = boat      # the file's boat; ``boat`` is it in the role flown now (``_take_role``)
        self._tree = None        # the formation of the roles flown now (``Formation.tree``)
        self.formation = formation
        self.start = start
        self.virtual = boat.law == "virtual"
        self.mixer = None if self.virtual else mixer_from_config(boat.actuators)
        self._rudder = isinstance(self.mixer, PropellerRudder)
        self.failsafe = Failsafe(tuple(boat.neighbours), neighbour_timeout_s)
        self.safety = None if self.virtual else safety
        self._stands_on = safety.stands_on if safety is not None else frozenset()   # the file's roles' (deploy)
        self.reattach = reattach and boat.law in ("lpsi", "ll")
        self.attachment: Attachment | None = None
        self._flown_own = False   # re-attachment: have all its own neighbours been usable once (no blend before)
        self._mirrored = False    # an l-l boat recovering from the mirror side (module docstring)
        self._slot_side: dict[str, float] = {}   # per shape: the slot's distance from its neighbours' line
        self.epoch = 0
        # the virtual leaders it may fly from the file (module docstring), and those it has heard once
        self._file_leaders = {} if self.virtual or not leaders_from_file else \
            {m: formation.trajectories[m] for m, mem in formation.members.items()
             if mem.law == "virtual" and m in formation.trajectories}
        self._heard_leaders: set[int] = set()

    # ---- one tick ------------------------------------------------------------------------------------
    def step(self, now: float, own: Measurement | Estimate | None, views: Mapping,
             others: Mapping | None = None) -> ControlOutput:
        """What the boat does at fleet time ``now``: ``own`` is the boat's estimate (compensated laws), or a
        plain measurement (the seed's laws: no current, no disturbance); ignored for a virtual vehicle.
        ``others``: {id: (newest state, age in s)} of every other hull of the fleet, for the safety layer."""
        b = self.boat
        t = now - self.start
        if self.virtual:
            _, nb = virtual_vehicle(b.trajectory, t)
            return ControlOutput(0.0, 0.0, 0.0, 0.0, None, False, None, None, NONE, "", nb)
        if isinstance(own, Estimate):
            body, drift = own
            x, y, th, u, v, r = body
            c, s = math.cos(th), math.sin(th)
            vx, vy = u * c - v * s + drift.cx, u * s + v * c + drift.cy
        else:
            x, y, th, vx, vy, r = own
            body, drift = Own(x, y, th, *body_velocity(th, vx, vy), r), NO_DRIFT
        res, desired = self._law(t, now, body, views, drift)
        if res.guard == "non_finite" or not (math.isfinite(res.F) and math.isfinite(res.T)):
            # the laws turn a non-finite input or result into neutral thrust and say so (guard non_finite)
            self.failsafe.mode, self.failsafe.reason = NEUTRAL, "law output not finite: neutral thrust"
        F, T, safe = res.F, res.T, None
        if self.safety is not None and others:
            safe = self.safety.apply(body, F, T, others, (drift.cx, drift.cy), drift)
            F, T = safe.F, safe.T
        mix = self.mixer.to_commands(F, T, body.u) if self._rudder else self.mixer.to_commands(F, T)
        commands = mix.commands
        if self.lag is not None:   # neutral is neutral: the thrusters are not pushed there through reverse
            if self.failsafe.mode == NEUTRAL:
                self.lag.neutral()
            else:
                commands = self.lag.command(now, commands)
        if not math.isfinite(th + vx + vy + r):   # a diverged boat: NaN to its followers (they go neutral)
            return ControlOutput(mix.F, mix.T, res.F, res.T, commands, mix.saturated, res, desired,
                                 self.failsafe.mode, self.failsafe.reason, _NAN9, drift, safe)
        ax, ay, alpha = world_accelerations(b.vessel, th, body.u, body.v, r, mix.F + drift.X, mix.T + drift.N, drift.Y)
        return ControlOutput(mix.F, mix.T, res.F, res.T, commands, mix.saturated, res, desired,
                             self.failsafe.mode, self.failsafe.reason, Neighbour(x, y, vx, vy, ax, ay, th, r, alpha), drift,
                             safe)

    def _take_role(self, t: float) -> None:
        """The role the formation gives the boat at schedule time t (``Formation.member``: from an ``assign:
        auto`` change on, its assigned role's law, neighbours and side). On a new role the failsafe watches the
        new neighbours (how long one has been silent carried over), and what belonged to the old ones (a
        re-attachment, the mirror side's memory) is dropped; on new roles the safety layer's pairs are given way
        by the later boat in their order (``usvctl.core.safety``: followers give way to whom they follow), which
        every boat works out alike."""
        tree = self.formation.tree(t)
        if tree is self._tree:
            return
        self._tree, self._slot_side = tree, {}
        if self.safety is not None:   # who gives way: the later of each pair in the order of the roles flown
            order = tree.order
            self.safety.stands_on = self._stands_on if tree is self.formation else \
                frozenset(order[order.index(self._config.id) + 1:])
        m, b = tree.members[self._config.id], self.boat
        # the file's roles are the boat's own configuration; an assigned era's are its role's
        role = self._config if tree is self.formation else \
            replace(self._config, law=m.law, neighbours=tuple(m.neighbours), side=m.side)
        if (role.law, tuple(role.neighbours), role.side) == (b.law, tuple(b.neighbours), b.side):
            return
        self.boat = role
        old = self.failsafe
        self.failsafe = Failsafe(tuple(role.neighbours), old.timeout_s)
        self.failsafe.stale_since = {j: since for j, since in old.stale_since.items() if j in role.neighbours}
        self.attachment, self._mirrored = None, False

    def _law(self, t: float, now: float, own: Own, views: Mapping, drift: Drift) -> tuple[LawResult, tuple]:
        self._take_role(t)
        b, fs = self.boat, self.failsafe
        if b.law == "track":
            fs.all_well()
            q = b.trajectory.at(t)
            res = laws.track_point(own, b.vessel, b.d, (q.x, q.y), (q.vx, q.vy), (q.ax, q.ay), b.lam, drift)
            return res, (q.x, q.y)
        views, computed = self._with_leaders_from_file(t, views) if self._file_leaders else (views, ())
        out = self._law_on(t, own, fs.usable(now, views), views, drift)
        if computed and fs.mode == NONE:   # (a re-attachment or a fallback for another neighbour says more)
            fs.mode = LEADER_FROM_FILE
            fs.reason = (f"virtual leader {', '.join(map(str, computed))} not heard: flying "
                         f"{'it' if len(computed) == 1 else 'them'} from the fleet file")
        return out

    def _with_leaders_from_file(self, t: float, views: Mapping) -> tuple[Mapping, tuple[int, ...]]:
        """``views`` with each virtual neighbour heard once and not fresh now replaced by the fleet file's path
        at schedule time t (module docstring), and which ones were; the usual tick returns ``views`` itself."""
        computed = []
        for j in self.failsafe.neighbours:
            path = self._file_leaders.get(j)
            if path is None:
                continue
            status = views.get(j, (None, LOST))[1]
            if status == FRESH:
                self._heard_leaders.add(j)
            elif j in self._heard_leaders:
                computed.append(j)
        if not computed:
            return views, ()
        views = dict(views)
        for j in computed:
            views[j] = (virtual_vehicle(self._file_leaders[j], t)[1], FRESH)
        return views, tuple(computed)

    def _law_on(self, t: float, own: Own, usable: dict, views: Mapping, drift: Drift) -> tuple[LawResult, tuple]:
        """The law on the neighbours that are usable, or the failsafe's when some are not (module docstring)."""
        b, fs = self.boat, self.failsafe
        if self.reattach and (self._flown_own or len(usable) == len(b.neighbours)):
            return self._attached(t, own, usable, views, drift)
        # (a start before every own neighbour is heard: the daemons start one by one, and a stand-in's slot
        # then says where the boat should be relative to boats that are not where the shape puts them yet)
        if len(usable) == len(b.neighbours):
            fs.all_well()
            want = self.formation.desired(b.id, t)
            desired = (want[0].value, want[1].value)
            if b.law == "lpsi":
                nb = usable[b.neighbours[0]]
                return laws.lpsi(own, nb, want[0], want[1], b.vessel, b.d, b.lam, drift=drift), desired
            nb1, nb2 = usable[b.neighbours[0]], usable[b.neighbours[1]]
            return laws.ll(own, nb1, nb2, want[0], want[1], b.vessel, b.d, b.lam, drift=drift), desired
        if usable:  # an l-l boat with one neighbour left
            (j, nb), = usable.items()
            fb = fs.fall_back(own, b.d, j, nb)
            return laws.lpsi(own, nb, Desired(fb.l), Desired(fb.psi), b.vessel, b.d, b.lam, drift=drift), (fb.l, fb.psi)
        theta_hold = fs.hold(own)
        if abs(own.u) < STOPPED_SPEED:
            return LawResult(0.0, 0.0, (own.theta, own.u), (0.0, 0.0), (0.0, 0.0), "stopped"), (theta_hold, 0.0)
        return laws.hold_heading(own, b.vessel, theta_hold, b.lam[1], drift), (theta_hold, 0.0)

    # ---- re-attachment -------------------------------------------------------------------------------
    def _attached(self, t: float, own: Own, usable: dict, views: Mapping, drift: Drift
                  ) -> tuple[LawResult, tuple]:
        """The law of a re-attaching follower (module docstring)."""
        b, fs = self.boat, self.failsafe
        pick = self._attachment_for(t, usable, views, own)
        if pick is None:
            self.attachment = None
            theta_hold = fs.hold(own)
            if abs(own.u) < STOPPED_SPEED:
                return LawResult(0.0, 0.0, (own.theta, own.u), (0.0, 0.0), (0.0, 0.0), "stopped"), (theta_hold, 0.0)
            return laws.hold_heading(own, b.vessel, theta_hold, b.lam[1], drift), (theta_hold, 0.0)
        law, nbs, side = pick
        states = tuple([usable[j] if j in usable else views[j][0] for j in nbs])
        original = nbs == fs.neighbours
        want = self.formation.desired(b.id, t) if original else self.formation.desired_between(b.id, law, nbs, t)
        a = self.attachment
        flying = (a.law, a.neighbours) if a is not None else ((b.law, fs.neighbours) if fs.mode != HOLD_HEADING
                                                                else None)
        fresh_start = not self._flown_own      # the first tick with its own neighbours all heard
        self._flown_own = True
        if self._mirrored and (a is None or (a.law, a.neighbours) != (law, nbs)):
            a = self.attachment = self._blend_from_here(t, own, law, nbs, side, states, want)   # also at a start
        elif flying is None or fresh_start:   # from holding the heading, or a start: the law at once
            a = self.attachment = None if original else Attachment(law, nbs, side, t, (0.0, 0.0), 0.0)
        elif flying != (law, nbs):   # from one set of neighbours to another: blend from where the boat is
            a = self.attachment = self._blend_from_here(t, own, law, nbs, side, states, want)
        if a is not None and original and t >= a.since + a.over:
            a = self.attachment = None
        if a is None:
            fs.all_well()
        else:
            fs.theta_hold = None
            want = a.blend(t, want)
            lost = [j for j in b.neighbours if j not in nbs]
            if self._mirrored:
                n1, n2 = b.neighbours
                fs.mode = RECOVERING_SIDE
                fs.reason = f"on the mirror side of the line {n1} -> {n2} (configured {b.side}): l-psi to {n1} at its slot"
            else:
                fs.mode = REJOINING if original else REATTACHED
                fs.reason = (f"rejoining {', '.join(map(str, nbs))}" if original else
                             f"neighbour {', '.join(map(str, lost))} unusable: {'l-psi' if law == 'lpsi' else 'l-l'} "
                             f"to {', '.join(map(str, nbs))} at its slot")
        desired = (want[0].value, want[1].value)
        if law == "lpsi":
            return laws.lpsi(own, states[0], want[0], want[1], b.vessel, b.d, b.lam, drift=drift), desired
        return laws.ll(own, states[0], states[1], want[0], want[1], b.vessel, b.d, b.lam, drift=drift), desired

    def _blend_from_here(self, t: float, own: Own, law: str, nbs: tuple, side, states: tuple,
                         want: tuple[Desired, Desired]) -> Attachment:
        """An attachment that blends from the outputs the boat has now to ``want`` over AUTO_OVER_FACTOR times
        the largest change divided by the leader's speed (at least AUTO_OVER_MIN)."""
        y0 = measured_outputs(own, self.boat.d, law, states)
        if law == "ll":
            gap = max(abs(want[0].value - y0[0]), abs(want[1].value - y0[1]))
        else:
            gap = max(abs(want[0].value - y0[0]), want[0].value * abs(wrap_pi(want[1].value - y0[1])))
        leader = next(m for m in self.formation.order if self.formation.members[m].law in LAWS_ROOT)
        speed = effective_speed(self.formation.trajectories[leader].at(t), self.formation.drift)
        return Attachment(law, nbs, side, t, y0, max(AUTO_OVER_MIN, AUTO_OVER_FACTOR * gap / speed))

    def _attachment_for(self, t: float, usable: dict, views: Mapping, me: Own
                        ) -> tuple[str, tuple[int, ...], str | None] | None:
        """(law, neighbours, side) to fly with the neighbours that are usable: the boat's own when all are
        (an l-l boat on the mirror side: l-psi to its first, ``_on_mirror_side``), else replacements for the
        lost ones (``_replacements``); None: nobody to fly to (hold heading)."""
        b, f = self.boat, self.formation
        own = self.failsafe.neighbours   # tuple(b.neighbours)
        if len(usable) == len(own):
            self._mirrored = b.law == "ll" and self._on_mirror_side(t, me, usable[own[0]], usable[own[1]])
            return ("lpsi", own[:1], None) if self._mirrored else (b.law, own, b.side)
        self._mirrored = False

        def alive(j: int) -> bool:
            return j in usable or (j in views and views[j][0] is not None and views[j][1] != LOST)

        kept = [j for j in own if j in usable]
        spare = [k for j in own if j not in usable for k in self._replacements(j, alive) if k not in kept]
        spare = list(dict.fromkeys(spare))
        if b.law == "lpsi":
            return ("lpsi", (spare[0],), None) if spare else None
        places = self._tree.slots(f.active(t)[1].shape)   # the geometry is judged on the shape flown now (or flown to)
        me = (places[b.id][0] + b.d, places[b.id][1])
        pairs = []
        for k, m in ([(kept[0], s) for s in spare] if kept else
                     [(spare[i], spare[j]) for i in range(len(spare)) for j in range(i + 1, len(spare))]):
            pair = (m, k) if kept and own.index(kept[0]) == 1 else (k, m)
            (ax, ay), (bx, by) = places[pair[0]], places[pair[1]]
            ua, ub = (ax - me[0], ay - me[1]), (bx - me[0], by - me[1])
            sin = abs(ua[0] * ub[1] - ua[1] * ub[0]) / (math.hypot(*ua) * math.hypot(*ub))
            if sin >= SIN_MIN_GEOMETRY:
                pairs.append((sin, pair, laws.ll_side(me[0], me[1], ax, ay, bx, by)))
        if pairs:
            _, pair, side = max(pairs)
            return "ll", pair, side
        if kept:
            return "lpsi", (kept[0],), None
        return ("lpsi", (spare[0],), None) if spare else None

    def _on_mirror_side(self, t: float, me: Own, n1, n2) -> bool:
        """Is the boat's point p on the wrong side of the line n1 -> n2 (module docstring)? With hysteresis:
        entered beyond ``MIRROR_BAND`` times the slot's distance from its neighbours' line on the wrong side,
        left at as much on the right side."""
        b, f = self.boat, self.formation
        if b.side not in ("left", "right"):
            return False
        shape = f.active(t)[1].shape
        slot = self._slot_side.get(shape)
        if slot is None:   # once per shape (its slots are fixed: ``Formation.slots``)
            places = self._tree.slots(shape)
            (ax, ay), (cx, cy), (mx, my) = places[b.neighbours[0]], places[b.neighbours[1]], places[b.id]
            slot = self._slot_side[shape] = abs(_signed_distance(mx + b.d, my, ax, ay, cx, cy))   # headings 0
        px, py = offset_point(me.x, me.y, me.theta, b.d)
        on_side = _signed_distance(px, py, n1.x, n1.y, n2.x, n2.y) * (1.0 if b.side == "left" else -1.0)
        band = MIRROR_BAND * slot
        return on_side < band if self._mirrored else on_side < -band

    def _replacements(self, lost: int, alive) -> list[int]:
        """Who stands in for a lost neighbour: the boat's ``reattach`` list, else the lost boat's own
        neighbours, and theirs in turn when they are lost too (all come before this boat in the
        formation's order, so no cycle can form). In assigned roles (``assign: auto``) the list, written for
        the file's roles, is not used: a listed boat may now follow this one."""
        listed = tuple(getattr(self.boat, "reattach", ()) or ()) if self._tree is self.formation else ()
        if listed:
            return [k for k in listed if alive(k)]
        out, todo = [], list(self._tree.members[lost].neighbours)
        while todo:
            k = todo.pop(0)
            if alive(k):
                out.append(k)
            else:
                todo.extend(self._tree.members[k].neighbours)
        return out

    # ---- formation commands --------------------------------------------------------------------------
    def command(self, cmd: dict) -> ShapeChange:
        """Apply a validated formation command (``config.formation_command``; ``at`` in fleet time):
        later entries of the schedule are replaced by it. ``ValueError`` for an unknown shape."""
        leader = next(m for m in self.formation.order if self.formation.members[m].law in LAWS_ROOT)
        change = self.formation.command(cmd["shape"], float(cmd["at"]) - self.start, cmd.get("over", "auto"),
                                        cmd.get("profile", "slots"), self.formation.trajectories[leader],
                                        cmd.get("assign", "keep"))
        self.epoch = int(cmd.get("epoch", self.epoch + 1))
        return change

    def formation_doc(self) -> dict:
        """The formation this boat flies (answer to a formation query): epoch, start and schedule in fleet time;
        an ``assign: auto`` entry carries its assignment, ``takes`` {boat: the file's boat whose role it takes}."""
        eras = {era.index: era for era in self.formation.eras()}
        return {"epoch": self.epoch, "start": self.start,
                "schedule": [{"at": c.at + self.start, "shape": c.shape, "over": c.over, "profile": c.profile,
                              **({"assign": "auto", "takes": {str(b): r for b, r in eras[k].takes.items()}}
                                 if k in eras else {})}
                             for k, c in enumerate(self.formation.schedule)]}
