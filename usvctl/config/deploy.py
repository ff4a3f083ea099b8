"""The deployment sections of a fleet file: fleet name, start time, Zenoh, daemon policy, per-boat links.

A fleet file is a scenario file (``usvctl.config``) with these extra keys, so ``usvctl sim`` and
``usvctl check`` run the very maneuver the daemons will fly:

    fleet: seed6                      # Zenoh key chunk: usv/<fleet>/...
    start: 1767225600.0               # fleet (Unix) time of the schedule's t = 0 (or --start)
    zenoh: {listen: [...], connect: [...], lease_s: 2, tls: {...}, auth: {...}}   # usvctl.adapters.zenoh_bus
    daemon: {rate_hz: 20, take_manual: true, arm: true, disarm_on_exit: true,
             neighbour_timeout_s: 1.0, heartbeat_timeout_s: 2.0, command: rc_override}
    boats:
      - id: 2
        mavlink: tcp:127.0.0.1:5770   # the boat's autopilot (pymavlink URL); --mavlink overrides
        zenoh: {listen: [tcp/127.0.0.1:7452], connect: [tcp/127.0.0.1:7451]}   # merged over zenoh:
        mavlink_signing: {key_file: keys/boat2.key}   # MAVLink 2 signing (or in defaults:); usvctl.config.signing
"""

from __future__ import annotations

from dataclasses import dataclass

from pathlib import Path

from usvctl.config import ConfigError, Scenario
from usvctl.config import signing
from usvctl.config.bus import BusConfig
from usvctl.core.lag_command import LagCommand
from usvctl.core.mixer import mixer_from_config
from usvctl.core.safety import SafetyFilter

DEFAULT_FLEET = "fleet"


@dataclass(frozen=True)
class DaemonPolicy:
    rate_hz: float = 20.0
    take_manual: bool = True
    arm: bool = True
    disarm_on_exit: bool = True
    neighbour_timeout_s: float = 1.0   # a neighbour stale for longer: fallback
    heartbeat_timeout_s: float = 2.0   # no autopilot heartbeat for longer: link lost
    command: str = "rc_override"
    reattach: bool = True              # a lost neighbour: fly to its neighbours at the slot (else frozen fallback)
    leader_from_file: bool = True      # a silent virtual leader (heard once): fly its path from the fleet file
    wait_for_neighbours_s: float = 30.0   # before arming: wait this long (fleet time) for every own neighbour


def fleet_name(sc: Scenario) -> str:
    return sc.raw.get("fleet", DEFAULT_FLEET)


def daemon_policy(sc: Scenario) -> DaemonPolicy:
    return DaemonPolicy(**sc.raw.get("daemon", {}))


def start_time(sc: Scenario, override: float | None) -> float:
    """Fleet time of the schedule's t = 0: --start, else the fleet file's ``start``."""
    if override is not None:
        return override
    if "start" in sc.raw:
        return float(sc.raw["start"])
    raise ConfigError(sc.source, "start", "no start time: give `start:` (fleet Unix time of t = 0) or --start")


def freshness_thresholds(sc: Scenario) -> tuple[float, float]:
    """(stale_after_s, lost_after_s) of the fleet's ``zenoh:`` section (BusConfig's defaults otherwise)."""
    z = sc.raw.get("zenoh") or {}
    return (float(z.get("stale_after_s", BusConfig.stale_after_s)), float(z.get("lost_after_s", BusConfig.lost_after_s)))


def safety_filter(sc: Scenario, boat_id: int) -> SafetyFilter | None:
    """The safety layer of a real boat (``safety:``; None when disabled or for a virtual vehicle): its own
    model and mixer, the other members' models, the bus's stale threshold, and the boats that give way to
    it (those after it in the formation's order)."""
    b = sc.boat(boat_id)
    if not sc.safety.enabled or b.law == "virtual":
        return None
    members = {m.id: m.vessel for m in sc.boats if m.law != "virtual"}
    order = sc.formation.order
    later = frozenset(order[order.index(boat_id) + 1:])
    return SafetyFilter(sc.safety, b.vessel, b.d, mixer_from_config(b.actuators), members,
                        freshness_thresholds(sc)[0], later)


def lag_command(sc: Scenario, boat_id: int, period_s: float) -> LagCommand | None:
    """The lag-aware command of a boat whose thrusters lag (``actuators.lag_s`` > 0, ``compensation`` on), over
    ``compensation.lag_horizon_s`` (default half the lag); None sends the law's commands as they are."""
    b = sc.boat(boat_id)
    if not sc.compensation.on or b.law == "virtual" or b.lag_s <= 0.0:
        return None
    horizon = sc.compensation.lag_horizon_s
    return LagCommand(b.lag_s, 0.5 * b.lag_s if horizon is None else horizon, period_s)


def boat_raw(sc: Scenario, boat_id: int) -> dict:
    return next(b for b in sc.raw["boats"] if b["id"] == boat_id)


def bus_config(sc: Scenario, boat_id: int | None) -> BusConfig:
    """The Zenoh settings of one boat (the fleet's ``zenoh:`` with the boat's own ``zenoh:`` over it)."""
    merged = dict(sc.raw.get("zenoh", {}))
    where = "zenoh"
    if boat_id is not None:
        merged.update(boat_raw(sc, boat_id).get("zenoh", {}))
        where = f"boats[id={boat_id}].zenoh"
    try:
        return BusConfig.from_mapping(merged, where=f"{sc.source}: {where}", fleet=fleet_name(sc), member=boat_id)
    except ValueError as exc:
        raise ConfigError(sc.source, where, str(exc).split(": ", 2)[-1]) from None


def mavlink_url(sc: Scenario, boat_id: int, override: str | None) -> str:
    url = override or boat_raw(sc, boat_id).get("mavlink")
    if not url:
        raise ConfigError(sc.source, f"boats[id={boat_id}].mavlink", "no autopilot link: give `mavlink:` or --mavlink")
    return url


def signing_key_file(sc: Scenario, boat_id: int) -> Path | None:
    """The boat's MAVLink signing key file (its ``mavlink_signing.key_file``, else the defaults'; relative to
    the fleet file's folder), or None: the link is not signed."""
    return signing.key_file_path(boat_raw(sc, boat_id), sc.raw.get("defaults"), sc.source)


def signing_key(sc: Scenario, boat_id: int) -> bytes | None:
    """The boat's 32-byte signing key, or None when the fleet file names no key file for it. ConfigError naming
    the field and the file if the key file cannot be used (missing, readable by others, not 64 hex characters)."""
    path = signing_key_file(sc, boat_id)
    if path is None:
        return None
    try:
        return signing.read_key(path)
    except signing.KeyFileError as exc:
        raise ConfigError(sc.source, f"boats[id={boat_id}].mavlink_signing.key_file", str(exc)) from None
