"""The fleet a simulator run starts with: from a fleet or scenario YAML, or from ``--vessels/--home``.

Keys read (all others are ignored, so scenario files of ``usvctl`` can be given as they are):

    origin: {lat, lon, alt}            # geodetic origin of the local ENU plane (default: ArduPilot's
                                       # SITL home CMAC, -35.363262, 149.165237, 584)
    vessel: {m11, m22, m33, d11, d22, d33}      # defaults for every boat (seed Sec. 4 values if absent)
    actuators: {...}                   # usvctl.core.mixer.mixer_from_config spec; default skid, 1.0 m,
                                       # linear thrusters 400 N forward / 200 N reverse
    autopilot: {RC1_TRIM: 1520, ...}   # every boat's autopilot parameters at start (sitl.params)
    boats:
      - id: 1                          # int, unique
        initial: {x, y, heading_deg, u?, v?, r?}   # core frame: East, North, CCW from East
        vessel: {...}                  # optional per-boat override (whole or partial)
        actuators: {...}               # optional per-boat mixer spec
        autopilot: {...}               # optional per-boat parameters, over the fleet's (name by name)
        mavlink_signing: {key_file: F} # optional: the boat boots with this MAVLink 2 signing key (sitl.signing)
    mavlink_signing: {key_file: F}     # every boat's key (per boat over it); relative to the file's folder
    environment: {...}                 # the water and the sensors: usvctl.core.environment
    sitl: {rate_hz, sysids}            # see sitl.environment
    safety: {hull_radius: 0.75}        # m; two centres closer than 2 hull_radius are a hull contact
                                       # (sitl.contacts); the other safety keys are the daemons'

A usvctl scenario or fleet file (one with ``name`` and ``duration``) is resolved by ``usvctl.config``
instead: its ``defaults``, per-boat ``vessel`` / ``actuators`` and ``initial`` (absolute or
``slot_offset``) give the same start as ``usvctl sim``; its ``defaults.autopilot`` and per-boat ``autopilot``
the parameters as above, its ``defaults.mavlink_signing`` and per-boat ``mavlink_signing`` the keys (the daemons'
key files: usvctl.config.signing). Parameter names and ranges are checked by the schema
(``usvctl.config.schema.AUTOPILOT``). Boats with ``law: virtual`` (a virtual leader,
not a hull) are skipped. Every error is a ``FleetError`` that names the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import yaml

from usvctl.core.mixer import DEFAULT_ACTUATORS, PropellerRudder, TwinThrusters, mixer_from_config
from usvctl.config import DEFAULT_ORIGIN, schema, signing
from usvctl.core.environment import Environment
from usvctl.core.model import VesselParams
from usvctl.core.trajectory import Trajectory

from sitl.contacts import DEFAULT_HULL_RADIUS_M
from sitl.environment import SimSettings

CMAC_HOME = DEFAULT_ORIGIN   # ArduPilot SITL's home, the origin of a file that names none


class FleetError(ValueError):
    """A bad fleet file or flag; str() is the message the CLI prints before exiting with status 2."""


@dataclass
class BoatSpec:
    id: int
    sysid: int
    initial: tuple[float, float, float, float, float, float]  # x, y, theta, u, v, r (core frame)
    vessel: VesselParams
    actuators: dict
    mixer: TwinThrusters | PropellerRudder
    autopilot: dict = field(default_factory=dict)   # parameter name -> start value (the file's autopilot:)
    signing_key: bytes | None = None                # MAVLink 2 signing key installed at boot (None: unsigned)

    @property
    def frame(self) -> str:
        return "skid" if isinstance(self.mixer, TwinThrusters) else "rudder"

    @property
    def thrust_limits(self) -> tuple[float, float]:
        curve = self.mixer.thruster if isinstance(self.mixer, TwinThrusters) else self.mixer.propeller
        return curve.max_forward, curve.max_reverse


@dataclass
class FleetSpec:
    origin: tuple[float, float, float]
    boats: list[BoatSpec]
    settings: SimSettings = field(default_factory=SimSettings)
    source: str = "<flags>"
    hull_radius: float = DEFAULT_HULL_RADIUS_M   # safety.hull_radius: hull contacts (sitl.contacts)
    # a fleet file's formation root path and the fleet time of its t = 0 (``start``): what a boat not yet armed
    # moves with (``Options.underway_until_armed``); None for a fleet without them (straight on instead)
    path: Trajectory | None = None
    start_s: float | None = None


def _mixer(raw, where: str, fail):
    try:
        return mixer_from_config(raw)
    except (ValueError, TypeError, KeyError) as err:
        raise fail(where, str(err)) from None


def _settings(sitl: dict | None, environment: dict | None) -> SimSettings:
    """SimSettings of the ``sitl:`` and ``environment:`` blocks that ``usvctl.config.schema`` has validated."""
    sitl = sitl or {}
    return SimSettings(rate_hz=float(sitl.get("rate_hz", SimSettings.rate_hz)),
                       sysids={int(k): int(v) for k, v in sitl.get("sysids", {}).items()},
                       env=Environment.from_config(environment))


def _validated(data: dict, which: dict, fail) -> dict:
    """``data`` checked against the project's one schema (boat ids as text keys, as JSON wants them)."""
    data = dict(data)
    sitl = data.get("sitl")
    if isinstance(sitl, dict) and isinstance(sitl.get("sysids"), dict):
        data["sitl"] = dict(sitl, sysids={str(k): v for k, v in sitl["sysids"].items()})
    try:
        schema.validate(data, which)
    except schema.SchemaViolation as err:
        raise fail(err.field or "(top)", err.message) from None
    return data


def _hull_radius(safety: dict | None) -> float:
    """``safety.hull_radius`` of a validated file, or the default."""
    return float((safety or {}).get("hull_radius", DEFAULT_HULL_RADIUS_M))


def _signing_key(raw_boat: dict, defaults: dict | None, source: str, where: str, fail) -> bytes | None:
    """The key of a boat's ``mavlink_signing.key_file`` (or the defaults'), None if neither names one."""
    path = signing.key_file_path(raw_boat, defaults, source)
    if path is None:
        return None
    try:
        return signing.read_key(path)
    except signing.KeyFileError as err:
        raise fail(f"{where}.mavlink_signing.key_file", str(err)) from None


def _assign_sysids(boats: list[BoatSpec], settings: SimSettings, fail) -> None:
    ids = {b.id for b in boats}
    for k in settings.sysids:
        if k not in ids:
            raise fail(f"sitl.sysids.{k}", "no boat has this id")
    for k, b in enumerate(boats):
        b.sysid = settings.sysids.get(b.id, k + 1)
    seen: dict[int, int] = {}
    for b in boats:
        if b.sysid in seen:
            raise fail("sitl.sysids", f"boats {seen[b.sysid]} and {b.id} share sysid {b.sysid}")
        seen[b.sysid] = b.id


def fleet_from_dict(data, source: str = "<fleet>") -> FleetSpec:
    def fail(where: str, message: str) -> FleetError:
        return FleetError(f"{source}: {where}: {message}")

    if not isinstance(data, dict):
        raise fail("(top)", f"a fleet file must be a mapping, got {type(data).__name__}")
    if "name" in data and "duration" in data:
        return _from_scenario(data, source, fail)
    data = _validated(data, schema.SITL_FLEET, fail)
    org = data.get("origin")
    origin = (org["lat"], org["lon"], org.get("alt", 0.0)) if org else DEFAULT_ORIGIN
    vessel_base = data.get("vessel") or {}
    act_base = data.get("actuators") or DEFAULT_ACTUATORS
    _mixer(act_base, "actuators", fail)
    ap_base = data.get("autopilot") or {}
    boats: list[BoatSpec] = []
    seen = set()
    for i, raw in enumerate(data["boats"]):
        where = f"boats[{i}]"
        if raw.get("law") == "virtual":
            continue
        if raw["id"] in seen:
            raise fail(f"{where}.id", f"duplicate boat id {raw['id']}")
        seen.add(raw["id"])
        init = raw["initial"]
        state = (float(init["x"]), float(init["y"]), math.radians(init["heading_deg"]), float(init.get("u", 0.0)),
                 float(init.get("v", 0.0)), float(init.get("r", 0.0)))
        vessel = VesselParams(**{**vessel_base, **(raw.get("vessel") or {})})
        act = raw.get("actuators") or act_base
        boats.append(BoatSpec(raw["id"], 0, state, vessel, act, _mixer(act, f"{where}.actuators", fail),
                              {**ap_base, **(raw.get("autopilot") or {})},
                              _signing_key(raw, data, source, where, fail)))
    if not boats:
        raise fail("boats", "no boat to simulate (only virtual ones)")
    settings = _settings(data.get("sitl"), data.get("environment"))
    _assign_sysids(boats, settings, fail)
    return FleetSpec(origin, boats, settings, source, _hull_radius(data.get("safety")))


def _from_scenario(data: dict, source: str, fail) -> FleetSpec:
    """A usvctl scenario or fleet file: resolved by ``usvctl.config`` (defaults, slot offsets, validation),
    so the simulator starts the boats exactly where ``usvctl sim`` does."""
    from usvctl.config import ConfigError, scenario_from_dict

    try:
        sc = scenario_from_dict({k: v for k, v in data.items()}, source)
    except ConfigError as err:
        raise FleetError(str(err)) from None
    boats = []
    ap_base = (sc.raw.get("defaults") or {}).get("autopilot") or {}
    for k, b in enumerate(sc.boats):
        if b.law == "virtual":
            continue
        act = b.truth_actuators or DEFAULT_ACTUATORS     # the SITL is the water: it flies the real hull
        autopilot = {**ap_base, **(sc.raw["boats"][k].get("autopilot") or {})}
        key = _signing_key(sc.raw["boats"][k], sc.raw.get("defaults"), source, f"boats[{k}]", fail)
        boats.append(BoatSpec(b.id, 0, tuple(b.initial), b.truth_vessel, act,
                              _mixer(act, f"boats[{k}].actuators", fail), autopilot, key))
    if not boats:
        raise fail("boats", "no boat to simulate (only virtual ones)")
    settings = _settings(sc.raw.get("sitl"), sc.raw.get("environment"))
    _assign_sysids(boats, settings, fail)
    root = next((b.trajectory for b in sc.boats if b.trajectory is not None), None)
    start = float(sc.raw["start"]) if "start" in sc.raw else None
    return FleetSpec(sc.origin, boats, settings, source, _hull_radius(sc.raw.get("safety")), root, start)


def load_fleet(path: str) -> FleetSpec:
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except OSError as err:
        raise FleetError(f"{path}: cannot read: {err.strerror or err}") from None
    except yaml.YAMLError as err:
        raise FleetError(f"{path}: not valid YAML: {err}") from None
    return fleet_from_dict(data, path)


def parse_home(text: str) -> tuple[float, float, float, float]:
    """``LAT,LON,ALT,HDG`` as ArduPilot's sim_vehicle.py --home (HDG clockwise from North, degrees)."""
    parts = text.split(",")
    if len(parts) != 4:
        raise FleetError(f"--home: expected LAT,LON,ALT,HDG, got {text!r}")
    try:
        lat, lon, alt, hdg = (float(p) for p in parts)
    except ValueError:
        raise FleetError(f"--home: not numbers: {text!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt, hdg)) or not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise FleetError(f"--home: out of range: {text!r}")
    return lat, lon, alt, hdg


def fleet_from_flags(n: int, home: tuple[float, float, float, float], spacing: float,
                     settings: SimSettings | None = None) -> FleetSpec:
    """N boats at the home heading, vessel k at k*spacing metres abeam to starboard of vessel 0 (at home)."""
    if not 1 <= n <= 250:
        raise FleetError(f"--vessels: must be in 1..250, got {n}")
    if not (math.isfinite(spacing) and spacing >= 0):
        raise FleetError(f"--spacing: must be a finite number >= 0, got {spacing}")
    lat, lon, alt, hdg = home
    theta = math.pi / 2 - math.radians(hdg)
    sx, sy = math.sin(theta), -math.cos(theta)  # starboard unit vector in ENU
    mixer = mixer_from_config(DEFAULT_ACTUATORS)
    boats = [BoatSpec(k + 1, k + 1, (k * spacing * sx, k * spacing * sy, theta, 0.0, 0.0, 0.0), VesselParams(),
                      DEFAULT_ACTUATORS, mixer) for k in range(n)]
    settings = settings or SimSettings()
    _assign_sysids(boats, settings, lambda w, m: FleetError(f"<flags>: {w}: {m}"))
    return FleetSpec((lat, lon, alt), boats, settings)
