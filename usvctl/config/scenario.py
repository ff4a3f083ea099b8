"""Scenario / fleet YAML -> validated objects. Every error names the file and the field.

Structure is checked against ``usvctl.config.schema`` with jsonschema; then what needs the whole file:
unique ids, each law's neighbours and values, unknown or missing neighbours, cycles, shapes and the
schedule, l-l places that do not exist or are singular. Angles are degrees in YAML, radians inside.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from usvctl.config import bus, schema, signing
from usvctl.core.formation import (LAWS_ROOT, Formation, FormationError, Member, ShapeChange, _circle_intersection,
                                   auto_over, topological_order, values_from_place)
from usvctl.core.environment import Environment
from usvctl.core.mixer import DEFAULT_ACTUATORS
from usvctl.core.model import VesselParams
from usvctl.core.safety import SafetyConfig
from usvctl.core.templates import TemplateError, template_slots
from usvctl.core.trajectory import Trajectory, carried_along, from_config as trajectory_from_config

DEFAULT_D = 1.0
DEFAULT_LAMBDA = (0.4, 0.4)
DEFAULT_ORIGIN = (-35.363262, 149.165237, 584.0)  # ArduPilot SITL's home (CMAC), when a file names none
SLOT_AGREEMENT_M = 0.01   # a shape entry with both slot and numbers: the two places must agree this closely


class ConfigError(ValueError):
    """A configuration problem: ``file``, ``field`` (dotted path) and what is wrong."""

    def __init__(self, file: str, field: str, message: str):
        where = f"{file}: {field}" if field else file
        super().__init__(f"{where}: {message}")
        self.file, self.field, self.message = file, field, message


@dataclass
class BoatConfig:
    id: int
    law: str
    neighbours: tuple[int, ...]
    d: float
    lam: tuple[float, float]
    vessel: VesselParams
    actuators: dict | None
    side: str | None = None
    trajectory: Trajectory | None = None
    initial: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    truth_vessel: VesselParams | None = None   # the real hull (the file's truth:, else the model)
    truth_actuators: dict | None = None
    reattach: tuple[int, ...] = ()             # who stands in for a lost neighbour (default: its neighbours)

    @property
    def lag_s(self) -> float:
        """The thrusters' first-order lag as the controllers model it (``actuators.lag_s``)."""
        return float((self.actuators or {}).get("lag_s", 0.0))


@dataclass(frozen=True)
class Compensation:
    """What the controllers do about the water (``compensation:``): ``on`` estimates the current and a
    lumped disturbance and feeds them to the laws (usvctl.core.estimator); ``off`` flies the seed's plain
    laws. The estimator's assumptions: the telemetry's latency and the sensors' 1-sigma noise. With a thruster
    lag (``actuators.lag_s``) the commands are sent lag-aware (``usvctl.core.lag_command``) over
    ``lag_horizon_s`` (default: half the lag)."""

    on: bool = True
    latency_s: float = 0.0
    lag_horizon_s: float | None = None
    position_m: float = 0.05      # an autopilot's EKF output, smoother than raw GNSS: say 0.3 for raw fixes
    heading_deg: float = 0.5
    velocity_mps: float = 0.05
    yaw_rate_dps: float = 0.5

    @classmethod
    def from_config(cls, raw) -> Compensation:
        if raw in ("off", False):
            return cls(on=False)
        if raw in (None, "on", True):
            return cls()
        noise = raw.get("noise", {})
        horizon = raw.get("lag_horizon_s")
        return cls(True, float(raw.get("latency_s", 0.0)), None if horizon is None else float(horizon),
                   **{k: float(noise[k]) for k in ("position_m", "heading_deg", "velocity_mps", "yaw_rate_dps")
                      if k in noise})


@dataclass(frozen=True)
class Fault:
    """A boat taken off the bus in ``usvctl sim`` / ``check`` (see ``usvctl.offline.sim``): ``silent`` (its
    states stop reaching the others) or ``killed`` (its daemon dies), from ``at`` for ``duration`` s."""

    boat: int
    at: float
    kind: str
    duration: float = math.inf


@dataclass
class Scenario:
    name: str
    source: str
    duration: float
    boats: list[BoatConfig]
    formation: Formation
    raw: dict                                       # the resolved configuration (defaults filled in)
    dt: float = 0.05
    controller_rate_hz: float = 20.0
    evaluation: str = "zoh"
    record_every: int = 1
    tolerance_l: float = 0.01
    tolerance_angle: float = 0.001
    origin: tuple[float, float, float] = DEFAULT_ORIGIN
    check_limits: dict = field(default_factory=dict)
    faults: list[Fault] = field(default_factory=list)
    environment: Environment = field(default_factory=Environment)
    compensation: Compensation = field(default_factory=Compensation)
    warmup_s: float = 0.0
    safety: SafetyConfig = field(default_factory=SafetyConfig)

    def boat(self, boat_id: int) -> BoatConfig:
        return next(b for b in self.boats if b.id == boat_id)


class _DuplicateKey(yaml.YAMLError):
    def __init__(self, where: str, message: str):
        super().__init__(message)
        self.where, self.message = where, message


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (YAML 1.2 forbids it; PyYAML
    would silently keep the last, so a boat's second entry in a shape would replace the first)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                mark = key_node.start_mark
                raise _DuplicateKey(f"line {mark.line + 1}, column {mark.column + 1}", f"key {key!r} given twice")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and resolve a scenario file; raises ConfigError naming file and field."""
    return scenario_from_dict(read_scenario_data(path), str(path))


def read_scenario_data(path: str | Path) -> dict:
    """A scenario file parsed but not yet validated (``scenario_from_dict`` does that), its key and credential
    files made absolute; raises ConfigError for a file that cannot be read or is not YAML."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(str(path), "", f"not UTF-8 text (byte {exc.start})") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except _DuplicateKey as exc:
        raise ConfigError(str(path), exc.where, exc.message) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(str(path), where, f"not valid YAML: {getattr(exc, 'problem', exc)}") from None
    signing.absolute_key_files(data, path.parent)   # key files relative to this file, wherever raw is copied to
    bus.absolute_auth_files(data, path.parent)      # the same for the bus's credential files
    return data


def scenario_from_dict(data, source: str = "<scenario>") -> Scenario:
    """Validate and resolve an already parsed scenario mapping."""
    if not isinstance(data, dict):
        raise ConfigError(source, "", "must be a mapping (key: value) at the top level")
    data = copy.deepcopy(data)
    if isinstance(data.get("shapes"), dict):  # YAML reads `2: {...}` with an integer key; JSON Schema wants text
        data["shapes"] = {name: {str(k): v for k, v in entries.items()} if isinstance(entries, dict) else entries
                          for name, entries in data["shapes"].items()}
    if isinstance((data.get("sitl") or {}).get("sysids"), dict):  # boat ids as keys, like the shapes
        data["sitl"]["sysids"] = {str(k): v for k, v in data["sitl"]["sysids"].items()}
    try:
        schema.validate(data, schema.SCENARIO)
    except schema.SchemaViolation as exc:
        raise ConfigError(source, exc.field, exc.message) from None
    try:
        return _resolve(data, source)
    except FormationError as exc:
        raise ConfigError(source, exc.field, exc.message) from None


def _resolve(data: dict, source: str) -> Scenario:
    fail = lambda where, msg: ConfigError(source, where, msg)  # noqa: E731
    defaults = data.get("defaults", {})
    base_vessel = defaults.get("vessel", {})
    boats_raw = data["boats"]
    ids = [b["id"] for b in boats_raw]
    for k, b in enumerate(boats_raw):
        if ids.count(b["id"]) > 1:
            raise fail(f"boats[{k}].id", f"boat id {b['id']} appears more than once")

    members: dict[int, Member] = {}
    for k, b in enumerate(boats_raw):
        where = f"boats[{k}]"
        law, nbs = b["law"], tuple(b.get("neighbours", ()))
        want = {"virtual": 0, "track": 0, "lpsi": 1, "ll": 2}[law]
        if len(nbs) != want:
            raise fail(f"{where}.neighbours", f"law {law} needs {want} neighbour(s), got {len(nbs)}")
        for j in nbs:
            if j == b["id"]:
                raise fail(f"{where}.neighbours", f"boat {j} cannot follow itself")
            if j not in ids:
                raise fail(f"{where}.neighbours", f"unknown neighbour {j} (boats are {sorted(ids)})")
        if len(set(nbs)) != len(nbs):
            raise fail(f"{where}.neighbours", "the two neighbours of l-l must differ")
        if law in LAWS_ROOT and "trajectory" not in b:
            raise fail(f"{where}.trajectory", f"law {law} needs a trajectory")
        if law not in LAWS_ROOT and "trajectory" in b:
            raise fail(f"{where}.trajectory", f"law {law} follows neighbours and takes no trajectory")
        if law != "ll" and "side" in b:
            raise fail(f"{where}.side", f"side is for law ll only, not {law}")
        d = 0.0 if law == "virtual" else float(b.get("d", defaults.get("d", DEFAULT_D)))
        members[b["id"]] = Member(b["id"], law, nbs, d, b.get("side"))

    followers = [i for i, m in members.items() if m.law not in LAWS_ROOT]
    if not any(m.law in LAWS_ROOT for m in members.values()):
        raise fail("boats", "no boat has law virtual or track: someone must lead")
    shapes_raw = data.get("shapes", {})
    schedule_raw = data.get("schedule", [])
    if followers and not shapes_raw:
        raise fail("shapes", "followers need at least one shape with their desired values")
    if followers and not schedule_raw:
        raise fail("schedule", "needs at least one entry naming the starting shape (at: 0)")
    trajectories = {}
    for k, b in enumerate(boats_raw):
        if "trajectory" in b:
            try:
                trajectories[b["id"]] = trajectory_from_config(b["trajectory"])
            except ValueError as exc:
                raise fail(f"boats[{k}].trajectory", str(exc)) from None
    roots = _root_places(members, trajectories)
    contact = SafetyConfig.from_config(data.get("safety")).contact_distance
    shapes, members = _resolve_shapes(shapes_raw, members, followers, roots, contact, fail)
    for k, b in enumerate(boats_raw):
        m = members[b["id"]]
        if m.law == "ll" and m.side is None:
            raise fail(f"boats[{k}].side", "law ll needs the mirror side: left or right of the line from its "
                                           "first to its second neighbour (or slots, from which it follows)")
        if m.law == "ll" and "side" not in b:
            b["side"] = m.side     # the resolved file names the side its slots gave

    schedule = []
    for k, entry in enumerate(schedule_raw):
        if entry["shape"] not in shapes:
            raise fail(f"schedule[{k}].shape", f"unknown shape {entry['shape']!r} (shapes are {sorted(shapes)})")
        schedule.append(ShapeChange(float(entry["at"]), entry["shape"], entry.get("over", 0.0),
                                    entry.get("profile", "slots"), entry.get("assign", "keep")))
    if schedule and schedule[0].at != 0.0:
        raise fail("schedule[0].at", "the first entry must be at: 0 (the starting shape)")
    for k in range(1, len(schedule)):
        if schedule[k].at <= schedule[k - 1].at:
            raise fail(f"schedule[{k}].at", "entries must be in strictly increasing time")
    if not schedule:  # leaders only
        shapes, schedule = {"none": {}}, [ShapeChange(0.0, "none")]

    provisional = [ShapeChange(c.at, c.shape, 0.0 if c.over == "auto" else float(c.over), c.profile, c.assign)
                   for c in schedule]
    formation = Formation(members, shapes, provisional, roots, {i: trajectories[i] for i in roots},
                          _water_drift(data, base_vessel), SafetyConfig.from_config(data.get("safety")).min_separation)
    formation.eras()   # assign: auto entries: the assignments (FormationError naming the entry)
    formation.schedule = _resolve_auto_over(formation, schedule, trajectories)
    for k, c in enumerate(data.get("schedule", [])):
        c["over"] = formation.schedule[k].over if "over" in c else 0.0
        c.setdefault("profile", formation.schedule[k].profile)

    boats = []
    for k, b in enumerate(boats_raw):
        m = members[b["id"]]
        vessel = VesselParams(**{**base_vessel, **b.get("vessel", {})})
        lam = tuple(b.get("lambda", defaults.get("lambda", DEFAULT_LAMBDA)))
        actuators = None if m.law == "virtual" else (b.get("actuators") or defaults.get("actuators")
                                                     or DEFAULT_ACTUATORS)
        truth = {**data.get("truth", {}), **b.get("truth", {})}   # the fleet's, then the boat's own
        truth_vessel = VesselParams(**{**vessel.__dict__, **truth.get("vessel", {})})
        truth_actuators = None if actuators is None else (truth.get("actuators") or actuators)
        reattach = tuple(b.get("reattach", ()))
        rank = formation.order.index(m.id)
        for j in reattach:   # a stand-in must fly before this boat in the order: no cycle can form
            if j not in members or formation.order.index(j) >= rank or m.law not in ("lpsi", "ll"):
                why = (f"unknown boat {j}" if j not in members else f"{m.law} boat {m.id} has no neighbours to stand in for"
                       if m.law not in ("lpsi", "ll") else f"boat {j} follows boat {m.id} (directly or not): a cycle")
                raise fail(f"boats[{k}].reattach", why)
        boats.append(BoatConfig(m.id, m.law, m.neighbours, m.d, lam, vessel, actuators, m.side,
                                trajectories.get(m.id), truth_vessel=truth_vessel, truth_actuators=truth_actuators,
                                reattach=reattach))
        b.update({"lambda": list(lam), "vessel": vessel.__dict__.copy()})
        if actuators is not None:
            b["actuators"] = actuators
        if m.law != "virtual":  # a virtual vehicle has no offset point: d stays out of the resolved file
            b["d"] = m.d
    _place_initial(boats, boats_raw, formation, trajectories, fail,
                   Environment.from_config(data.get("environment")).water.current_at(0.0))

    faults = []
    for k, f in enumerate(data.get("faults", [])):
        if f["boat"] not in members:
            raise fail(f"faults[{k}].boat", f"unknown boat {f['boat']} (boats are {sorted(members)})")
        faults.append(Fault(f["boat"], float(f["at"]), f["kind"], float(f.get("duration", math.inf))))
    sim = data.get("sim", {})
    tol = data.get("tolerance", {})
    origin = data.get("origin")
    return Scenario(
        name=data["name"], source=source, duration=float(data["duration"]), boats=boats, formation=formation,
        raw=data, dt=float(sim.get("dt", 0.05)), controller_rate_hz=float(sim.get("controller_rate_hz", 20.0)),
        evaluation=sim.get("evaluation", "zoh"), record_every=int(sim.get("record_every", 1)),
        tolerance_l=float(tol.get("l", 0.01)), tolerance_angle=float(tol.get("angle", 0.001)),
        origin=(origin["lat"], origin["lon"], origin.get("alt", 0.0)) if origin else DEFAULT_ORIGIN,
        check_limits=data.get("check", {}), faults=faults, environment=Environment.from_config(data.get("environment")),
        compensation=Compensation.from_config(data.get("compensation")), warmup_s=float(sim.get("warmup_s", 0.0)),
        safety=SafetyConfig.from_config(data.get("safety")),
    )


class _NeedSide(Exception):
    """A numeric l-l entry of a boat whose side the file does not give (yet: a slot may give it)."""

    def __init__(self, boat: int):
        self.boat = boat


def _resolve_shapes(shapes_raw: dict, members: dict[int, Member], followers: list[int], roots: dict,
                    contact: float, fail) -> tuple[dict[str, dict[int, dict]], dict[int, Member]]:
    """Every shape's desired values {name: {boat: values}} from its numbers, slots or template, and the members
    with the l-l sides the slots give. Slots are places of the centres in the formation frame with the first
    leader's centre at (0, 0) (``roots`` holds the leaders' places, the first one's centre at (-d, 0) for a
    tracking leader); each is turned into its law's numbers by ``formation.values_from_place``, the inverse of
    ``Formation.slot_places``. The raw shapes are completed in place: every entry gets both forms."""
    order = topological_order(members)
    first = next(i for i in members if members[i].law in LAWS_ROOT)
    origin = roots[first]
    sides = {i: m.side for i, m in members.items()}
    side_from: dict[int, str] = {}
    entries: dict[str, dict[int, dict]] = {}
    for name, raw in shapes_raw.items():
        per: dict[int, dict] = {}
        if "template" in raw:
            try:
                slots = template_slots(raw["template"], len(followers))
            except TemplateError as exc:
                field = f"shapes.{name}.template" + (f".{exc.field}" if exc.field else "")
                raise fail(field, f"shape {name!r}: {exc.message}") from None
            per.update({i: {"slot": list(xy), "template": True} for i, xy in zip(followers, slots)})
        for key, v in raw.items():
            if key == "template":
                continue
            i, where = int(key), f"shapes.{name}.{key}"
            if i not in members:
                raise fail(where, f"unknown boat {i}")
            law = members[i].law
            if law in LAWS_ROOT:
                raise fail(where, f"boat {i} is a {law} leader and has no desired values" +
                           (f" (a slot on the leader: shape {name!r} puts it at [0, 0])" if "slot" in v else ""))
            if "slot" not in v and "l" not in v:
                raise fail(f"{where}.l", "is missing (give l and psi_deg, or slot: [x, y])")
            per[i] = dict(v)
        for i in followers:
            if i not in per:
                raise fail(f"shapes.{name}", f"boat {i} ({members[i].law}) has no desired values")
        entries[name] = per

    resolved: dict[str, dict[int, dict]] = {}
    pending = list(shapes_raw)
    while pending:
        waiting = None
        for name in list(pending):
            try:
                resolved[name] = _resolve_shape(name, entries[name], members, order, roots, origin, sides,
                                                side_from, contact, fail)
            except _NeedSide as exc:
                waiting = exc.boat
                continue
            pending.remove(name)
            break   # a side found in this shape may unblock an earlier one: start over
        else:
            if waiting is not None:
                k = list(members).index(waiting)
                raise fail(f"boats[{k}].side", "law ll needs the mirror side: left or right of the line from its "
                                               "first to its second neighbour (or a slot in some shape, from which "
                                               "it follows)")
    for name, raw in shapes_raw.items():   # the resolved file keeps both forms
        for i, (values, slot) in resolved[name].items():
            entry = raw.setdefault(str(i), {})
            entry["slot"] = [slot[0], slot[1]]
            if "psi" in values:
                entry.update(l=values["l"], psi_deg=math.degrees(values["psi"]))
            else:
                entry["l"] = list(values["l"])
    out_members = {i: Member(m.id, m.law, m.neighbours, m.d, sides[i]) for i, m in members.items()}
    return {name: {i: vs for i, (vs, _) in resolved[name].items()} for name in shapes_raw}, out_members


def _resolve_shape(name, per, members, order, roots, origin, sides, side_from, contact, fail) -> dict:
    """One shape: {boat: (values, slot)} in the boats' order (neighbours first)."""
    com = dict(roots)
    out: dict[int, tuple[dict, tuple[float, float]]] = {}
    from_slot: list[int] = []
    slots = {i: (origin[0] + float(v["slot"][0]), origin[1] + float(v["slot"][1])) for i, v in per.items()
             if "slot" in v}
    _check_apart(name, per, members, order, {**roots, **slots}, [i for i in order if i in slots], contact, fail)
    for i in order:
        m = members[i]
        if m.law in LAWS_ROOT:
            continue
        v, where = per[i], f"shapes.{name}.{i}"
        numbers = None
        if "l" in v:
            numbers = _numbers(v, m, where, fail)
            if m.law == "ll" and sides[i] is None and "slot" not in v:
                raise _NeedSide(i)
        if "slot" in v:
            place = (origin[0] + float(v["slot"][0]), origin[1] + float(v["slot"][1]))
            try:
                values, side = values_from_place(Member(m.id, m.law, m.neighbours, m.d, sides[i]), place, com, where)
            except FormationError as exc:
                how = " (its slot from the template)" if v.get("template") else ""
                raise fail(exc.field, f"shape {name!r}{how}: {exc.message}") from None
            if side is not None:
                if sides[i] is None:
                    sides[i], side_from[i] = side, name
                elif side != sides[i]:
                    given = (f"shape {side_from[i]!r} puts it {sides[i]}" if i in side_from
                             else f"the boat's side is {sides[i]}")
                    raise fail(where, f"shape {name!r}: boat {i}'s slot puts p {side} of the line from "
                                      f"{m.neighbours[0]} to {m.neighbours[1]}, but {given}: a boat keeps its "
                                      f"mirror side in every shape (swap its neighbours or move the slot)")
            if numbers is not None:
                there = _place_of(numbers, m, sides[i], com, where)
                gap = math.dist(there, place)
                if gap > SLOT_AGREEMENT_M:
                    raise fail(where, f"shape {name!r}: boat {i}'s slot and its numbers (l, psi_deg) give places "
                                      f"{gap:.3f} m apart (give one of them, or both agreeing)")
            from_slot.append(i)
        else:
            values = numbers
            place = _place_of(numbers, m, sides[i], com, where)
        com[i] = place
        out[i] = (values, (place[0] - origin[0], place[1] - origin[1]))
    _check_apart(name, per, members, order, com, [i for i in order if i in from_slot], contact, fail)
    return out


def _check_apart(name, per, members, order, places, written, contact, fail) -> None:
    """Slots a person wrote (or a template gave): none on a leader, none on another boat's place."""
    for i in written:
        for j, q in places.items():
            if j == i or (j in written and order.index(j) > order.index(i)):
                continue
            gap = math.dist(places[i], q)
            if gap < contact:
                what = (f"on the leader {j}" if members[j].law in LAWS_ROOT
                        else f"on boat {j}'s place (a duplicate place)")
                how = " (from the template)" if per[i].get("template") else ""
                raise fail(f"shapes.{name}.{i}", f"shape {name!r}: boat {i}'s slot{how} is {what}: centres "
                                                 f"{gap:.2f} m apart, closer than the hulls' contact distance "
                                                 f"{contact:g} m")


def _numbers(v: dict, m: Member, where: str, fail) -> dict:
    """A shape entry's numbers as the formation takes them (radians)."""
    if m.law == "lpsi":
        if isinstance(v["l"], list) or "psi_deg" not in v:
            raise fail(where, "an l-psi boat takes l: DISTANCE and psi_deg: ANGLE")
        return {"l": float(v["l"]), "psi": math.radians(v["psi_deg"])}
    if not isinstance(v["l"], list) or "psi_deg" in v:
        raise fail(where, "an l-l boat takes l: [DISTANCE_TO_FIRST, DISTANCE_TO_SECOND] and no psi_deg")
    return {"l": (float(v["l"][0]), float(v["l"][1]))}


def _place_of(values: dict, m: Member, side, com: dict, where: str) -> tuple[float, float]:
    """The centre's place that the numbers give (``Formation.slot_places`` for one boat)."""
    if m.law == "lpsi":
        q = com[m.neighbours[0]]
        px, py = q[0] + values["l"] * math.cos(values["psi"]), q[1] + values["l"] * math.sin(values["psi"])
    else:
        a, b = m.neighbours
        px, py = _circle_intersection(com[a], values["l"][0], com[b], values["l"][1], side, where)
    return px - m.d, py


def _root_places(members, trajectories) -> dict[int, tuple[float, float]]:
    """Formation-frame places of the leaders at t = 0: the first at the origin, frame along its heading."""
    roots = [i for i, m in members.items() if m.law in LAWS_ROOT]
    first = trajectories[roots[0]].at(0.0)
    theta, _, _ = first.heading()
    c, s = math.cos(theta), math.sin(theta)
    places = {}
    for i in roots:
        q = trajectories[i].at(0.0)
        dx, dy = q.x - first.x, q.y - first.y
        # a tracking leader's path is that of its point p; its centre of mass sits d behind
        off = members[i].d
        places[i] = (c * dx + s * dy - off, -s * dx + c * dy)
    return places


def _water_drift(data: dict, base_vessel: dict) -> tuple[float, float]:
    """The environment's free ride along the path for ``over: auto`` (core.formation.effective_speed): the
    current plus the wind force over the smallest sway damping of the fleet."""
    water = Environment.from_config(data.get("environment")).water
    d22 = min([VesselParams(**{**base_vessel, **b.get("vessel", {})}).d22 for b in data["boats"]] or [1.0])
    fx, fy = water.wind_force_en()
    return water.current_en[0] + fx / d22, water.current_en[1] + fy / d22


def _resolve_auto_over(formation: Formation, schedule: list[ShapeChange], trajectories) -> list[ShapeChange]:
    """The schedule with every ``over: auto`` turned into seconds (``auto_over``; an assigned change's longest
    path is its assignment's)."""
    root = next(i for i in formation.order if formation.members[i].law in LAWS_ROOT)
    eras = {era.index: era for era in formation.eras()}
    out = []
    for k, c in enumerate(schedule):
        over = c.over
        if over == "auto":
            move = eras[k].assignment.longest if k in eras else None
            tree = formation.tree(c.at)   # the roles flown during the change
            over = 0.0 if k == 0 else auto_over(tree, schedule[k - 1].shape, c.shape, trajectories[root], c.at, move)
        out.append(ShapeChange(c.at, c.shape, float(over), c.profile, c.assign))
    return out


def _place_initial(boats, boats_raw, formation, trajectories, fail, current=(0.0, 0.0)) -> None:
    """Initial states: absolute (x, y, heading_deg, u, v, r), or slot_offset from the first shape's place.
    Without u, v a boat starts at the leader's speed over the ground: (u, v) = (speed, 0) - R(theta)^T c
    through the water in a current c."""
    root = next(i for i in formation.order if formation.members[i].law in LAWS_ROOT)
    q0 = trajectories[root].at(0.0)
    th0, _, _ = q0.heading()
    c, s = math.cos(th0), math.sin(th0)
    speed0 = math.hypot(q0.vx, q0.vy)
    places = formation.slot_places(formation.schedule[0].shape)
    root_com = places[root]
    for b, raw in zip(boats, boats_raw):
        init = raw.get("initial", {})
        where = f"boats[{boats_raw.index(raw)}].initial"
        if b.law == "virtual":
            if init:
                raise fail(where, "a virtual leader starts on its trajectory; it takes no initial state")
            continue
        absolute = {"x", "y", "heading_deg"} & set(init)
        if absolute and "slot_offset" in init:
            raise fail(where, "give either x, y, heading_deg or slot_offset, not both")
        if absolute:
            if absolute != {"x", "y", "heading_deg"}:
                raise fail(where, "an absolute initial state needs x, y and heading_deg")
            x, y, th = init["x"], init["y"], math.radians(init["heading_deg"])
        else:
            fx, fy = places[b.id][0] - root_com[0], places[b.id][1] - root_com[1]
            off = init.get("slot_offset", (0.0, 0.0))
            fx, fy = fx + off[0], fy + off[1]
            base_x, base_y = (q0.x - b.d * c, q0.y - b.d * s) if formation.members[root].law == "track" else (q0.x, q0.y)
            x, y = base_x + c * fx - s * fy, base_y + s * fx + c * fy
            th = th0 + math.radians(init.get("heading_offset_deg", 0.0))
        cu = math.cos(th) * current[0] + math.sin(th) * current[1]
        cv = -math.sin(th) * current[0] + math.cos(th) * current[1]
        b.initial = (float(x), float(y), float(th), float(init.get("u", speed0 - cu)), float(init.get("v", 0.0 - cv)),
                     float(init.get("r", 0.0)))
        raw["initial"] = {"x": b.initial[0], "y": b.initial[1], "heading_deg": math.degrees(b.initial[2]),
                          "u": b.initial[3], "v": b.initial[4], "r": b.initial[5]}


def states_earlier(sc: Scenario, lead: float) -> dict[int, tuple]:
    """Every real boat's initial state moved back along with the leader by ``lead`` seconds: the
    leader's displacement and turn from t = -lead to t = 0 undone on the t = 0 places, so that a run
    started ``lead`` earlier (``fleet up``'s warm-up, ``sim.warmup_s``) keeps the geometry of the start and
    no boat has to cross its neighbours to find its place. The velocity over the ground turns with the rest
    and scales with the leader's speed (a parabola's leader is faster away from its vertex), and in a current
    the velocity through the water (u, v) is solved again for the turned heading (``core.trajectory.
    carried_along``; ``usv-sitl --underway-until-armed`` carries a boat whose daemon starts late the same way)."""
    root = next(b for b in sc.boats if b.trajectory is not None)
    water = sc.environment.water
    return {b.id: carried_along(root.trajectory, b.initial, 0.0, -lead, water.current_at(0.0), water.current_at(-lead))
            for b in sc.boats if b.law != "virtual"}


def start_earlier(sc: Scenario, doc: dict, lead: float) -> None:
    """``states_earlier`` written into a fleet document's ``initial`` entries (``fleet up``, the compose
    fleet's file)."""
    moved = states_earlier(sc, lead)
    for raw in doc["boats"]:
        if raw["id"] in moved:
            x, y, th, u, v, r = moved[raw["id"]]
            raw["initial"] = {"x": x, "y": y, "heading_deg": math.degrees(th), "u": u, "v": v, "r": r}
