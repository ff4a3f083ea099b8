"""The fleet a simulator run starts with: from a fleet or scenario YAML, or from ``--vessels/--home``.

Keys read (all others are ignored, so scenario files of ``usvctl`` can be given as they are):

    origin: {lat, lon, alt}            # geodetic origin of the local ENU plane (default: ArduPilot's
                                       # SITL home CMAC, -35.363262, 149.165237, 584)
    vessel: {m11, m22, m33, d11, d22, d33}      # defaults for every boat (seed Sec. 4 values if absent)
    actuators: {...}                   # usvctl.core.mixer.mixer_from_config spec; default skid, 1.0 m,
                                       # linear thrusters 400 N forward / 200 N reverse
    boats:
      - id: 1                          # int, unique
        initial: {x, y, heading_deg, u?, v?, r?}   # core frame: East, North, CCW from East
        vessel: {...}                  # optional per-boat override (whole or partial)
        actuators: {...}               # optional per-boat mixer spec
    sitl: {...}                        # see sitl.environment

A usvctl scenario or fleet file (one with ``name`` and ``duration``) is resolved by ``usvctl.config``
instead: its ``defaults``, per-boat ``vessel`` / ``actuators`` and ``initial`` (absolute or
``slot_offset``) give the same start as ``usvctl sim``. Boats with ``law: virtual`` (a virtual leader,
not a hull) are skipped. Every error is a ``FleetError`` that names the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import yaml

from usvctl.core.mixer import DEFAULT_ACTUATORS, PropellerRudder, TwinThrusters, mixer_from_config
from usvctl.core.model import VesselParams

from sitl.environment import SITL_KEYS, SimSettings

CMAC_HOME = (-35.363262, 149.165237, 584.0)
VESSEL_KEYS = tuple(f.name for f in fields(VesselParams))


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


def _num(value, where: str, fail, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(where, f"must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise fail(where, f"must be in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def _mapping(value, where: str, fail, allowed: tuple[str, ...] | None = None) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise fail(where, f"must be a mapping, got {value!r}")
    if allowed is not None:
        for key in value:
            if key not in allowed:
                raise fail(f"{where}.{key}", f"unknown key (allowed: {', '.join(allowed)})")
    return value


def _vessel(raw, base: dict, where: str, fail) -> tuple[VesselParams, dict]:
    raw = _mapping(raw, where, fail, VESSEL_KEYS)
    merged = dict(base)
    for key, value in raw.items():
        merged[key] = _num(value, f"{where}.{key}", fail, lo=1e-12)
    try:
        return VesselParams(**merged), merged
    except ValueError as err:
        raise fail(where, str(err)) from None


def _mixer(raw, where: str, fail):
    try:
        return mixer_from_config(raw)
    except (ValueError, TypeError, KeyError) as err:
        raise fail(where, str(err)) from None


def _settings(raw, fail) -> SimSettings:
    raw = _mapping(raw, "sitl", fail, SITL_KEYS)
    s = SimSettings()
    if "rate_hz" in raw:
        s.rate_hz = _num(raw["rate_hz"], "sitl.rate_hz", fail, 1.0, 2000.0)
    if "seed" in raw:
        if isinstance(raw["seed"], bool) or not isinstance(raw["seed"], int) or raw["seed"] < 0:
            raise fail("sitl.seed", f"must be an integer >= 0, got {raw['seed']!r}")
        s.seed = raw["seed"]
    cur = _mapping(raw.get("current"), "sitl.current", fail, ("east", "north"))
    s.current_en = (_num(cur.get("east", 0.0), "sitl.current.east", fail),
                    _num(cur.get("north", 0.0), "sitl.current.north", fail))
    wind = _mapping(raw.get("wind"), "sitl.wind", fail, ("speed", "from_deg", "coeff"))
    s.wind_speed = _num(wind.get("speed", 0.0), "sitl.wind.speed", fail, 0.0, 100.0)
    s.wind_from_deg = _num(wind.get("from_deg", 0.0), "sitl.wind.from_deg", fail)
    s.wind_coeff = _num(wind.get("coeff", 1.0), "sitl.wind.coeff", fail, 0.0)
    noise = _mapping(raw.get("noise"), "sitl.noise", fail, ("position_m", "heading_deg"))
    s.noise_position_m = _num(noise.get("position_m", 0.0), "sitl.noise.position_m", fail, 0.0, 1000.0)
    s.noise_heading_deg = _num(noise.get("heading_deg", 0.0), "sitl.noise.heading_deg", fail, 0.0, 180.0)
    s.latency_s = _num(raw.get("latency_s", 0.0), "sitl.latency_s", fail, 0.0, 10.0)
    s.loss = _num(raw.get("loss", 0.0), "sitl.loss", fail, 0.0, 1.0)
    s.thruster_tau_s = _num(raw.get("thruster_tau_s", 0.0), "sitl.thruster_tau_s", fail, 0.0, 10.0)
    sysids = _mapping(raw.get("sysids"), "sitl.sysids", fail)
    for k, v in sysids.items():
        if isinstance(k, bool) or not isinstance(k, int) or isinstance(v, bool) or not isinstance(v, int):
            raise fail(f"sitl.sysids.{k}", f"boat id and sysid must be integers, got {k!r}: {v!r}")
        if not 1 <= v <= 254:
            raise fail(f"sitl.sysids.{k}", f"sysid must be in 1..254 (255 is the GCS), got {v}")
    s.sysids = dict(sysids)
    return s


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
    org = _mapping(data.get("origin"), "origin", fail)
    origin = CMAC_HOME
    if org:
        for key in org:
            if key not in ("lat", "lon", "alt"):
                raise fail(f"origin.{key}", "unknown key (allowed: lat, lon, alt)")
        if "lat" not in org or "lon" not in org:
            raise fail("origin", "needs lat and lon")
        origin = (_num(org["lat"], "origin.lat", fail, -90, 90), _num(org["lon"], "origin.lon", fail, -180, 180),
                  _num(org.get("alt", 0.0), "origin.alt", fail, -1e4, 1e5))
    _, vessel_base = _vessel(data.get("vessel"), {}, "vessel", fail)
    act_base = data.get("actuators") or DEFAULT_ACTUATORS
    _mixer(act_base, "actuators", fail)
    boats_raw = data.get("boats")
    if not isinstance(boats_raw, list) or not boats_raw:
        raise fail("boats", "must be a non-empty list")
    boats: list[BoatSpec] = []
    seen = set()
    for i, raw in enumerate(boats_raw):
        where = f"boats[{i}]"
        if not isinstance(raw, dict):
            raise fail(where, f"must be a mapping, got {raw!r}")
        if raw.get("law") == "virtual":
            continue
        bid = raw.get("id")
        if isinstance(bid, bool) or not isinstance(bid, int):
            raise fail(f"{where}.id", f"must be an integer, got {bid!r}")
        if bid in seen:
            raise fail(f"{where}.id", f"duplicate boat id {bid}")
        seen.add(bid)
        init = _mapping(raw.get("initial"), f"{where}.initial", fail)
        missing = [k for k in ("x", "y", "heading_deg") if k not in init]
        if missing:
            raise fail(f"{where}.initial", f"the simulator needs an absolute x, y, heading_deg (missing "
                                           f"{', '.join(missing)})")
        state = tuple(_num(init.get(k, 0.0), f"{where}.initial.{k}", fail)
                      for k in ("x", "y", "heading_deg", "u", "v", "r"))
        state = (state[0], state[1], math.radians(state[2]), state[3], state[4], state[5])
        vessel, _ = _vessel(raw.get("vessel"), vessel_base, f"{where}.vessel", fail)
        act = raw.get("actuators") or act_base
        mixer = _mixer(act, f"{where}.actuators", fail)
        boats.append(BoatSpec(bid, 0, state, vessel, act, mixer))
    if not boats:
        raise fail("boats", "no boat to simulate (only virtual ones)")
    settings = _settings(data.get("sitl"), fail)
    _assign_sysids(boats, settings, fail)
    return FleetSpec(origin, boats, settings, source)


def _from_scenario(data: dict, source: str, fail) -> FleetSpec:
    """A usvctl scenario or fleet file: resolved by ``usvctl.config`` (defaults, slot offsets, validation),
    so the simulator starts the boats exactly where ``usvctl sim`` does."""
    from usvctl.config import ConfigError, scenario_from_dict

    try:
        sc = scenario_from_dict({k: v for k, v in data.items()}, source)
    except ConfigError as err:
        raise FleetError(str(err)) from None
    boats = []
    for k, b in enumerate(sc.boats):
        if b.law == "virtual":
            continue
        act = b.actuators or DEFAULT_ACTUATORS
        boats.append(BoatSpec(b.id, 0, tuple(b.initial), b.vessel, act, _mixer(act, f"boats[{k}].actuators", fail)))
    if not boats:
        raise fail("boats", "no boat to simulate (only virtual ones)")
    settings = _settings(data.get("sitl"), fail)
    _assign_sysids(boats, settings, fail)
    return FleetSpec(sc.origin, boats, settings, source)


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
