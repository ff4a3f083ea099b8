"""Thrust allocation: surge force F [N] and yaw torque T [N m] to normalised actuator commands and back.

Core body frame: x forward, y to the LEFT, yaw counter-clockwise positive. Commands are in [-1, 1].

Frames
- ``TwinThrusters`` (skid steering): two fixed thrusters at y = +b/2 (left) and y = -b/2 (right), both
  pushing forward. F = t_l + t_r, T = (b/2) (t_r - t_l): the right thruster pushing forward turns the
  boat counter-clockwise. Each thrust lies in [-max_reverse, max_forward], so the feasible (F, T) set
  is the image of that box under the linear map, a parallelogram. With D = t_r - t_l = 2 T / b and
  lo = -max_reverse, hi = max_forward it is exactly |D| <= hi - lo and 2 lo + |D| <= F <= 2 hi - |D|.
- ``PropellerRudder``: one propeller on the centreline gives F alone (rudder drag is neglected); the
  rudder gives T = k_r q rudder with dynamic pressure q = max(u, 0)^2 + wash_gain max(thrust, 0)
  (flow from the surge speed through the water plus the propeller slipstream).

Saturation policy (requests outside the feasible set; all solved in closed form, no iteration)
- Twin "torque" (default): keep T, clipped to the largest |T| the pair can make (which is at the best
  F = hi + lo); then F takes the value of the remaining feasible interval closest to the asked F.
  Reason: these boats are underactuated and the heading/yaw is the zero dynamics of the formation
  laws, which can diverge if the torque is not delivered; a lost surge force only delays the
  convergence of the distances.
- Twin "force": the mirror image, keep F (clipped to [2 lo, 2 hi]), then the closest feasible T.
- Twin "scale": (F, T) times the largest common factor s in [0, 1] that is feasible (direction kept).
- Rudder "force" (default): F clipped to the propeller's range, then rudder = T / (k_r q) clipped to
  [-1, 1]. With q ~ 0 there is no yaw authority: rudder 0, saturated if T != 0.
- Rudder "torque": as "force", but if the rudder cannot make T at that thrust and wash_gain > 0, the
  thrust is raised (never above max_forward) to the least value whose slipstream gives |T|, for the
  same reason as the twin "torque" policy.
- Non-finite F, T (or u): commands (0, 0), saturated True.

``MixResult.F`` and ``T`` are what the returned commands really produce (``to_forces`` of them);
``saturated`` is True exactly when the policy had to change the request.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

KINDS = ("linear", "quadratic")
TWIN_PRIORITIES = ("torque", "force", "scale")
RUDDER_PRIORITIES = ("force", "torque")
Q_MIN = 1e-9  # [(m/s)^2] below this dynamic pressure the rudder has no yaw authority


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _check(name: str, value, allow_zero: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if not (ok and (value > 0 or (allow_zero and value == 0))):
        raise ValueError(f"{name} must be a finite number {'>= 0' if allow_zero else '> 0'}, got {value!r}")


def _choice(name: str, value, options: tuple[str, ...]) -> None:
    if value not in options:
        raise ValueError(f"{name} must be one of {', '.join(options)}, got {value!r}")


@dataclass(frozen=True)
class ThrustCurve:
    """Thrust of one actuator against its command; reverse thrust may be weaker (asymmetry).

    "linear": thrust = cmd max; "quadratic": thrust = cmd |cmd| max (propeller k n|n|), where max is
    max_forward for cmd >= 0 and max_reverse for cmd < 0.
    """

    max_forward: float
    max_reverse: float
    kind: str = "linear"

    def __post_init__(self) -> None:
        _check("max_forward", self.max_forward)
        _check("max_reverse", self.max_reverse)
        _choice("kind", self.kind, KINDS)

    def thrust(self, cmd: float) -> float:
        """Thrust [N] for a command, clipped to [-1, 1] (NaN gives NaN)."""
        if cmd != cmd:
            return math.nan
        c = -1.0 if cmd < -1.0 else 1.0 if cmd > 1.0 else cmd
        shape = c if self.kind == "linear" else c * abs(c)
        return shape * (self.max_forward if c >= 0 else self.max_reverse)

    def command(self, thrust: float) -> tuple[float, bool]:
        """Inverse of ``thrust``: (command in [-1, 1], True if the thrust was out of range or NaN)."""
        if math.isnan(thrust):
            return 0.0, True
        x = abs(thrust) / (self.max_forward if thrust >= 0 else self.max_reverse)
        saturated = x > 1.0
        x = min(x, 1.0)
        c = x if self.kind == "linear" else math.sqrt(x)
        return (c if thrust >= 0 else -c), saturated


class MixResult(NamedTuple):
    """Commands (twin: (left, right); rudder: (throttle, rudder)) and the F, T they really produce."""

    commands: tuple[float, float]
    F: float
    T: float
    saturated: bool


_NEUTRAL = MixResult((0.0, 0.0), 0.0, 0.0, True)


@dataclass(frozen=True)
class TwinThrusters:
    """Two identical forward-pushing thrusters at y = +b/2 (left) and -b/2 (right), b = separation [m]."""

    separation: float
    thruster: ThrustCurve
    priority: str = "torque"

    def __post_init__(self) -> None:
        _check("separation", self.separation)
        if not isinstance(self.thruster, ThrustCurve):
            raise ValueError(f"thruster must be a ThrustCurve, got {self.thruster!r}")
        _choice("priority", self.priority, TWIN_PRIORITIES)

    def to_forces(self, left: float, right: float) -> tuple[float, float]:
        """(F, T) of the two commands: F = t_l + t_r, T = (b/2)(t_r - t_l)."""
        tl, tr = self.thruster.thrust(left), self.thruster.thrust(right)
        return tl + tr, 0.5 * self.separation * (tr - tl)

    def halfplanes(self, u: float = 0.0) -> tuple[tuple[float, float, float], ...]:
        """The feasible (F, T) set as rows (a, b, e) of a F + b T <= e: the parallelogram of the module
        docstring, 2 lo <= F -/+ D <= 2 hi with D = 2 T / b (``u`` is not needed: fixed thrusters)."""
        lo, hi, k = -self.thruster.max_reverse, self.thruster.max_forward, 2.0 / self.separation
        return ((-1.0, k, -2.0 * lo), (-1.0, -k, -2.0 * lo), (1.0, k, 2.0 * hi), (1.0, -k, 2.0 * hi))

    def to_commands(self, F: float, T: float) -> MixResult:
        """Commands (left, right) for (F, T), with the saturation policy of ``priority``."""
        if not (math.isfinite(F) and math.isfinite(T)):
            return _NEUTRAL
        lo, hi = -self.thruster.max_reverse, self.thruster.max_forward
        D = 2.0 * T / self.separation  # asked thrust difference t_r - t_l
        if self.priority == "torque":
            d = _clip(D, lo - hi, hi - lo)
            f = _clip(F, 2.0 * lo + abs(d), 2.0 * hi - abs(d))
        elif self.priority == "force":
            f = _clip(F, 2.0 * lo, 2.0 * hi)
            w = max(min(f - 2.0 * lo, 2.0 * hi - f), 0.0)
            d = _clip(D, -w, w)
        else:  # scale: s (|D| - F) <= -2 lo and s (|D| + F) <= 2 hi
            s = 1.0
            if abs(D) - F > 0.0:
                s = min(s, -2.0 * lo / (abs(D) - F))
            if abs(D) + F > 0.0:
                s = min(s, 2.0 * hi / (abs(D) + F))
            f, d = (F, D) if s >= 1.0 else (s * F, s * D)
        left, _ = self.thruster.command(0.5 * (f - d))
        right, _ = self.thruster.command(0.5 * (f + d))
        return MixResult((left, right), *self.to_forces(left, right), f != F or d != D)


@dataclass(frozen=True)
class PropellerRudder:
    """Centreline propeller plus an aft rudder: T = k_r q rudder, q = max(u,0)^2 + wash_gain max(thrust,0)."""

    propeller: ThrustCurve
    rudder_gain: float
    wash_gain: float = 0.0
    priority: str = "force"

    def __post_init__(self) -> None:
        if not isinstance(self.propeller, ThrustCurve):
            raise ValueError(f"propeller must be a ThrustCurve, got {self.propeller!r}")
        _check("rudder_gain", self.rudder_gain)
        _check("wash_gain", self.wash_gain, allow_zero=True)
        _choice("priority", self.priority, RUDDER_PRIORITIES)

    def _q(self, thrust: float, u: float) -> float:
        return max(u, 0.0) ** 2 + self.wash_gain * max(thrust, 0.0)

    def to_forces(self, throttle: float, rudder: float, u: float) -> tuple[float, float]:
        """(F, T) of throttle and rudder commands at surge speed u [m/s] through the water."""
        t = self.propeller.thrust(throttle)
        return t, self.rudder_gain * self._q(t, u) * _clip(rudder, -1.0, 1.0)

    def halfplanes(self, u: float) -> tuple[tuple[float, float, float], ...]:
        """A convex inner part of the feasible (F, T) set at surge speed u, as rows (a, b, e) of
        a F + b T <= e: the propeller's range and |T| <= k_r max(u, 0)^2 (the slipstream only adds yaw
        authority, and the true set, bounded by a convex function of F, is not convex)."""
        t_max = self.rudder_gain * max(u, 0.0) ** 2 if math.isfinite(u) else 0.0
        return ((1.0, 0.0, self.propeller.max_forward), (-1.0, 0.0, self.propeller.max_reverse),
                (0.0, 1.0, t_max), (0.0, -1.0, t_max))

    def to_commands(self, F: float, T: float, u: float) -> MixResult:
        """Commands (throttle, rudder) for (F, T) at surge speed u, with the policy of ``priority``."""
        if not (math.isfinite(F) and math.isfinite(T) and math.isfinite(u)):
            return _NEUTRAL
        t = _clip(F, -self.propeller.max_reverse, self.propeller.max_forward)
        if (self.priority == "torque" and self.wash_gain > 0.0
                and abs(T) > self.rudder_gain * self._q(t, u)):
            need = (abs(T) / self.rudder_gain - max(u, 0.0) ** 2) / self.wash_gain
            t = max(t, min(need, self.propeller.max_forward))
        throttle, _ = self.propeller.command(t)
        q = self._q(self.propeller.thrust(throttle), u)
        if q > Q_MIN:
            raw = T / (self.rudder_gain * q)
            rudder, rudder_sat = _clip(raw, -1.0, 1.0), abs(raw) > 1.0
        else:
            rudder, rudder_sat = 0.0, T != 0.0
        return MixResult((throttle, rudder), *self.to_forces(throttle, rudder, u), t != F or rudder_sat)


_CURVE_KEYS = ("max_forward", "max_reverse", "curve")
_FRAME_KEYS = {"skid": ("frame", "separation", "thruster", "priority", "lag_s"),   # lag_s: the thrusters' lag,
               "rudder": ("frame", "propeller", "rudder_gain", "wash_gain", "priority", "lag_s")}  # not the mixer's


def _keys(spec, allowed: tuple[str, ...], required: tuple[str, ...], where: str) -> None:
    if not isinstance(spec, dict):
        raise ValueError(f"{where.rstrip('.') or 'mixer spec'} must be a mapping, got {spec!r}")
    for key in spec:
        if key not in allowed:
            raise ValueError(f"{where}{key}: unknown key (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in spec:
            raise ValueError(f"{where}{key} is required")


def _curve_from_config(spec, name: str) -> ThrustCurve:
    _keys(spec, _CURVE_KEYS, ("max_forward", "max_reverse"), name + ".")
    _choice(f"{name}.curve", spec.get("curve", "linear"), KINDS)
    try:
        return ThrustCurve(spec["max_forward"], spec["max_reverse"], spec.get("curve", "linear"))
    except ValueError as err:
        raise ValueError(f"{name}.{err}") from None


# The actuator profile of a boat whose file names none: the daemon mixes for it and the SITL simulates it,
# so both must read it from here (two 400 N / 200 N thrusters 1 m apart, linear thrust curve).
DEFAULT_ACTUATORS = {"frame": "skid", "separation": 1.0,
                     "thruster": {"max_forward": 400.0, "max_reverse": 200.0, "curve": "linear"}}


def mixer_from_config(spec: dict) -> TwinThrusters | PropellerRudder:
    """Build a mixer from a config mapping; ValueError naming the field for anything wrong.

    {"frame": "skid", "separation": b, "thruster": {"max_forward", "max_reverse", "curve"}, "priority"}
    {"frame": "rudder", "propeller": {...}, "rudder_gain": k_r, "wash_gain": c, "priority"}
    """
    if not isinstance(spec, dict):
        raise ValueError(f"mixer spec must be a mapping, got {spec!r}")
    _choice("frame", spec.get("frame"), tuple(_FRAME_KEYS))
    if spec["frame"] == "skid":
        _keys(spec, _FRAME_KEYS["skid"], ("separation", "thruster"), "")
        curve = _curve_from_config(spec["thruster"], "thruster")
        return TwinThrusters(spec["separation"], curve, spec.get("priority", "torque"))
    _keys(spec, _FRAME_KEYS["rudder"], ("propeller", "rudder_gain"), "")
    curve = _curve_from_config(spec["propeller"], "propeller")
    return PropellerRudder(curve, spec["rudder_gain"], spec.get("wash_gain", 0.0), spec.get("priority", "force"))
