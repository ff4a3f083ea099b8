"""``usvctl formation plan``: a fleet file's tree planned for its shapes, checked, written for people.

``plan_file(FLEET.yaml)`` reads the file's shapes as places (slots, templates, or the numbers under the
file's own tree), plans every follower's law and neighbours with ``usvctl.core.plan.plan_tree`` for the
shapes and the schedule's changes, writes the shapes back as slots (numbers are the tree's business:
usvctl derives them), runs ``usvctl check`` on the planned maneuver (every scheduled change) and returns
the fleet file's text with a comment on every choice. Followers without a ``law`` are welcome: a file
for planning needs only ids, the leaders and slot or template shapes. ``new_fleet(N, kinds, spacing)``
makes such a file from nothing: a virtual leader on a straight line, N - 1 followers, one template
shape per kind, flown in turn with ``over: auto`` and time to settle between changes.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import yaml

from usvctl.config import ConfigError, Scenario, scenario_from_dict
from usvctl.core.formation import LAWS_ROOT, auto_over
from usvctl.core.plan import Plan, PlanError, plan_tree
from usvctl.core.templates import KINDS

SETTLE_S = 40.0      # after the last change (the check judges convergence over the end of the run)
LEAD_S = 20.0        # steady flight in the first shape before the first change


@dataclass
class Planned:
    plan: Plan
    doc: dict            # the planned fleet document (shapes as slots)
    text: str            # the same, as the commented YAML written
    scenario: Scenario
    ok: bool | None      # the check's verdict (None: not run)
    check_lines: list[str]


def _provisional(doc: dict, source: str) -> tuple[dict, Scenario]:
    """The document with a provisional tree for followers that have no law (l-psi to the first leader),
    resolved: the places of every shape come from it."""
    pro = copy.deepcopy(doc)
    boats = pro.get("boats") if isinstance(pro, dict) else None
    if not isinstance(boats, list):
        raise ConfigError(source, "boats", "is missing")
    first = next((b["id"] for b in boats if isinstance(b, dict) and b.get("law") in LAWS_ROOT), None)
    if first is None:
        raise ConfigError(source, "boats", "no boat has law virtual or track: someone must lead")
    for b in boats:
        if isinstance(b, dict) and "law" not in b:
            b.update(law="lpsi", neighbours=[first])
            b.pop("side", None)
    return pro, scenario_from_dict(pro, source)


def plan_doc(doc: dict, source: str = "<fleet>", max_depth: int = 2, run_check: bool = True) -> Planned:
    from usvctl.offline.check import check

    doc = copy.deepcopy(doc)
    _, sc = _provisional(doc, source)
    f = sc.formation
    roots = {i: f.roots[i] for i in f.members if f.members[i].law in LAWS_ROOT}
    followers = [b.id for b in sc.boats if b.law not in LAWS_ROOT]
    places = {name: f.slot_places(name) for name in f.shapes}
    sched = f.schedule
    changes = [(sched[k - 1].shape, sched[k].shape) for k in range(1, len(sched))]
    try:
        plan = plan_tree(roots, followers, {n: {i: p[i] for i in followers} for n, p in places.items()},
                         {i: f.members[i].d for i in followers}, changes, max_depth=max_depth)
    except PlanError as exc:
        raise ConfigError(source, "boats", str(exc)) from None
    first = next(iter(roots))
    origin = roots[first]
    old = {b["id"]: b for b in copy.deepcopy(doc["boats"])}
    listen = {b["id"]: (b.get("zenoh") or {}).get("listen", []) for b in doc["boats"]}
    for b in doc["boats"]:
        c = plan.choices.get(b["id"])
        if c is None:
            continue
        before = old[b["id"]]
        b["law"], b["neighbours"] = c.law, list(c.neighbours)
        b.pop("side", None)
        if c.side:
            b["side"] = c.side
        z = b.get("zenoh")
        if z and "connect" in z:
            was = [ep for j in before.get("neighbours", []) for ep in listen.get(j, [])]
            if z["connect"] == was:    # the file connected each boat to its neighbours: keep doing so
                z["connect"] = [ep for j in c.neighbours for ep in listen.get(j, [])]
        # the law and neighbours are planned: keep the order of keys readable
        order = ["id", "law", "neighbours", "side"]
        items = {k: b[k] for k in order if k in b}
        items.update({k: v for k, v in b.items() if k not in order})
        b.clear()
        b.update(items)
    shapes = {}
    for name, raw in (doc.get("shapes") or {}).items():
        out = {}
        if isinstance(raw, dict) and "template" in raw:
            out["template"] = raw["template"]
            explicit = {int(k) for k in raw if k != "template"}
        else:
            explicit = set(followers)
        for i in followers:
            if i in explicit:
                x, y = places[name][i][0] - origin[0], places[name][i][1] - origin[1]
                out[i] = {"slot": [_num(x), _num(y)]}
        shapes[name] = out
    doc["shapes"] = shapes
    text = render(doc, plan, source)
    planned_sc = scenario_from_dict(yaml.safe_load(text), source)
    ok, lines = (None, [])
    if run_check:
        ok, lines = check(planned_sc)
    verdict = ("# usvctl check on the planned maneuver: " + (lines[-1] if lines else "not run") + "\n")
    text = text.replace("# usvctl check: PENDING\n", verdict, 1)
    return Planned(plan, doc, text, planned_sc, ok, lines)


def _num(x: float) -> float:
    v = round(float(x), 3)   # millimetres: what a person reads and edits
    return 0.0 if v == 0 else (int(v) if v == int(v) else v)


def _flow(value) -> str:
    """One value as flow YAML on one line (a scalar without the document end marker)."""
    text = yaml.safe_dump(value, default_flow_style=True, sort_keys=False, width=10_000)
    return text[:-5].strip() if text.endswith("\n...\n") else text.strip()


def render(doc: dict, plan: Plan, source: str) -> str:
    """The planned fleet document as YAML, a comment on every choice."""
    lines = [f"# Planned by `usvctl formation plan` from {source}: every follower within {plan.max_depth} links of a",
             "# leader, l-l pairs well conditioned in every shape and change, l-psi only to a leader (see",
             "# usvctl/core/plan.py). Edit freely: slots are places (x forward, y left [m], the first leader's",
             "# centre at [0, 0]); usvctl derives each law's numbers and sides from them.",
             "# usvctl check: PENDING"]
    rest = {k: v for k, v in doc.items() if k not in ("boats", "shapes", "schedule")}
    for k, v in rest.items():   # one key at a time: PyYAML writes a mapping of scalars in flow style
        if isinstance(v, dict) and v:
            lines.append(yaml.safe_dump({k: v}, sort_keys=False, default_flow_style=None, width=110).rstrip())
        else:
            lines.append(f"{k}: {_flow(v)}")
    lines.append("boats:")
    for b in doc["boats"]:
        c = plan.choices.get(b["id"])
        why = c.reason if c else f"leader ({b['law']}): from the file"
        lines.append(f"  # boat {b['id']}: {why}")
        simple = {k: v for k, v in b.items() if k not in ("trajectory", "initial", "vessel", "actuators", "zenoh",
                                                          "truth", "autopilot", "mavlink", "reattach")}
        nested = {k: v for k, v in b.items() if k not in simple}
        head = "  - " + "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in simple.items()) + "}"
        if not nested:
            lines.append(head)
            continue
        lines.append(f"  - id: {b['id']}")
        for k, v in list(simple.items())[1:] + list(nested.items()):
            lines.append(f"    {k}: {_flow(v)}")
    lines.append("shapes:")
    for name, raw in doc["shapes"].items():
        lines.append(f"  {name}:")
        if "template" in raw:
            lines.append(f"    template: {_flow(raw['template'])}   # the followers' slots in file order")
        for i, v in raw.items():
            if i == "template":
                continue
            lines.append(f"    {i}: {_flow(v)}")
    if "schedule" in doc:
        lines.append("schedule:")
        for entry in doc["schedule"]:
            lines.append(f"  - {_flow(entry)}")
    return "\n".join(lines) + "\n"


def plan_file(path, max_depth: int = 2, run_check: bool = True) -> Planned:
    from usvctl.config.scenario import _UniqueKeyLoader, load_scenario

    load_scenario(path) if _all_have_laws(path) else None   # the file's own errors first, as usvctl check says them
    with open(path, encoding="utf-8") as fh:
        doc = yaml.load(fh, Loader=_UniqueKeyLoader)
    return plan_doc(doc, str(path), max_depth, run_check)


def _all_have_laws(path) -> bool:
    try:
        with open(path, encoding="utf-8") as fh:
            doc = yaml.safe_load(fh)
        return all("law" in b for b in doc["boats"])
    except Exception:   # noqa: BLE001 -- load_scenario says what is wrong with it
        return True


def new_fleet(n: int, kinds: list[str], spacing: float, speed: float = 1.0, d: float = 1.0) -> dict:
    """A fleet document for planning: boat 1 a virtual leader East at ``speed``, boats 2..n followers without
    laws, one template shape per kind (named after it) flown in turn."""
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"unknown template kind {k!r} (kinds are {', '.join(KINDS)})")
    if len(set(kinds)) != len(kinds):
        raise ValueError("each shape once: the shapes are named after their kinds")
    doc = templates_fleet(n, [(k, {"kind": k, "spacing": spacing}) for k in kinds], speed, d)
    doc["description"] = f"{n} boats, {', '.join(kinds)} at {spacing:g} m (usvctl formation plan)"
    return doc


def templates_fleet(n: int, shapes: list[tuple[str, dict]], speed: float = 1.0, d: float = 1.0) -> dict:
    """``new_fleet`` for any named templates: the shapes flown in turn, each change ``over: auto`` after
    LEAD_S of steady flight (the first) or SETTLE_S of settling (the others), and SETTLE_S after the last."""
    if n < 2:
        raise ValueError(f"--boats must be at least 2 (a leader and a follower), got {n}")
    if not shapes:
        raise ValueError("no shape to plan")
    names = [name for name, _ in shapes]
    doc = {"name": f"plan-{n}-{'-'.join(names)}", "duration": 100.0, "fleet": f"plan{n}",
           "defaults": {"d": d, "lambda": [0.4, 0.4]},
           "boats": [{"id": 1, "law": "virtual",
                      "trajectory": {"kind": "line", "start": [0, 0], "heading_deg": 0, "speed": speed}}]
           + [{"id": k} for k in range(2, n + 1)],
           "shapes": {name: {"template": dict(t)} for name, t in shapes},
           "schedule": [{"at": 0, "shape": names[0]}]}
    _, sc = _provisional(doc, "<new fleet>")
    at = LEAD_S
    for k in range(1, len(names)):
        over = auto_over(sc.formation, names[k - 1], names[k], sc.boats[0].trajectory, at)
        doc["schedule"].append({"at": round(at, 1), "shape": names[k], "over": "auto"})
        at += over + SETTLE_S
    doc["duration"] = float(math.ceil(at if len(names) > 1 else SETTLE_S))
    return doc
