"""run.mcap: a run folder's boats as timestamped topics with JSON schemas, for Foxglove (and any MCAP reader).

Written by ``report.write_run`` beside trace.csv, from the same ``SimResult``, one message per recorded row on
each topic (JSON encoding, each channel with its ``jsonschema`` schema):

- ``/boat/<id>/pose``: x, y [m, East / North of the fleet's origin], heading [rad, counter-clockwise from
  East], latitude, longitude [deg, WGS84, from the origin by ``usvctl.core.frames``]; every boat, virtual
  leaders too. x, y, heading are the trace.csv row's values.
- ``/boat/<id>/desired``: where the formation wants the boat: its desired slot (the centre it would have with
  both output errors zero and its present heading, as the live view's ghost: ``core.formation.desired_centre``), and the law's
  desired outputs want1, want2 (l-psi: l [m], psi [rad]; l-l: l1, l2 [m]; track: the point p's East, North
  [m]). Followers (lpsi, ll) and tracking boats only; a slot with no solution is null.
- ``/boat/<id>/errors``: the output errors e1, e2 (units of want1, want2). Same boats as ``desired``.
- ``/boat/<id>/failsafe``: the failsafe mode (``none``, a failsafe's name, ``killed`` for a dead daemon)
  and whether the actuators saturated. Every boat with a law (not virtual leaders).

Times: log_time = publish_time = the fleet's Unix time of the row in ns when the run's file gives ``start``
(the fleet time of schedule t = 0), else the run's seconds from 0; every message also carries the schedule
time ``t`` [s]. Non-finite numbers are written as null (JSON has no NaN).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from usvctl.core.formation import desired_centre

FOLLOWERS = ("lpsi", "ll")
KINDS = ("pose", "desired", "errors", "failsafe")
_NUM = {"type": ["number", "null"]}
_T = {"type": "number", "description": "schedule time of the run [s]"}


def _schema(title: str, props: dict, required: list[str]) -> dict:
    return {"$schema": "http://json-schema.org/draft-07/schema#", "title": title, "type": "object",
            "properties": props, "required": required}


SCHEMAS = {
    "pose": _schema("usvctl.Pose", {
        "t": _T,
        "x": {"type": "number", "description": "East of the fleet's origin [m]"},
        "y": {"type": "number", "description": "North of the fleet's origin [m]"},
        "heading": {"type": "number", "description": "heading [rad], counter-clockwise from East"},
        "latitude": {**_NUM, "description": "WGS84 latitude [deg]"},
        "longitude": {**_NUM, "description": "WGS84 longitude [deg]"}},
        ["t", "x", "y", "heading", "latitude", "longitude"]),
    "desired": _schema("usvctl.DesiredSlot", {
        "t": _T, "law": {"type": "string"},
        "x": {**_NUM, "description": "desired slot's centre, East [m] (null: no solution)"},
        "y": {**_NUM, "description": "desired slot's centre, North [m]"},
        "heading": {**_NUM, "description": "the boat's present heading [rad]"},
        "latitude": _NUM, "longitude": _NUM,
        "want1": {**_NUM, "description": "desired first output (lpsi, ll: l or l1 [m]; track: p East [m])"},
        "want2": {**_NUM, "description": "desired second output (lpsi: psi [rad]; ll: l2 [m]; track: p North [m])"}},
        ["t", "law", "x", "y", "heading", "latitude", "longitude", "want1", "want2"]),
    "errors": _schema("usvctl.OutputErrors", {
        "t": _T, "law": {"type": "string"},
        "e1": {**_NUM, "description": "first output error (units of want1)"},
        "e2": {**_NUM, "description": "second output error (units of want2)"}},
        ["t", "law", "e1", "e2"]),
    "failsafe": _schema("usvctl.Failsafe", {
        "t": _T, "mode": {"type": "string", "description": "none, a failsafe's name, or killed"},
        "saturated": {"type": "boolean"}},
        ["t", "mode", "saturated"]),
}


def topic(boat: int, kind: str) -> str:
    return f"/boat/{boat}/{kind}"


def _num(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def geodetic(x, y, origin) -> tuple[np.ndarray, np.ndarray]:
    """(lat, lon) arrays [deg] of local East, North arrays [m]: ``usvctl.core.frames.geodetic_from_local``'s
    pymap3d conversion on whole arrays at once (that function takes one point, ~0.5 ms each: a run has
    rows x boats of them). tests/test_mcap_export.py checks the two agree."""
    import pymap3d

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    lat, lon, _ = pymap3d.enu2geodetic(x, y, np.zeros_like(x), *origin)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


def time_base_ns(result) -> int:
    """ns of schedule t = 0: the fleet's start (Unix time) when the run's file gives it, else 0."""
    start = (result.scenario.raw or {}).get("start")
    try:
        start = float(start)
    except (TypeError, ValueError):
        return 0
    return int(round(start * 1e9)) if math.isfinite(start) and start > 0 else 0


def _slots(result, laws: dict, members: dict) -> np.ndarray:
    """(K, N, 2) desired slot centres (NaN where none) of every row and boat."""
    sc, ids = result.scenario, list(result.ids)
    K = len(result.t)
    out = np.full((K, len(ids), 2), np.nan)
    states = result.states[:, :, :3].tolist()
    for n, b in enumerate(ids):
        if laws[b] in FOLLOWERS:
            for i in range(K):
                m = sc.formation.member(b, float(result.t[i]))   # the role flown then (assign: auto changes it)
                poses = {j: tuple(states[i][ids.index(j)]) for j in m.neighbours if j in ids}
                th = states[i][n][2]
                slot = desired_centre(m, sc.formation, float(result.t[i]), th, poses) \
                    if math.isfinite(th) else None
                if slot is not None:
                    out[i, n] = slot
        elif laws[b] == "track" and b in result.boats:
            want = np.asarray(result.boats[b].desired, dtype=float).reshape(K, 2)
            th = result.states[:, n, 2]
            d = members[b].d if b in members else 0.0
            out[:, n, 0], out[:, n, 1] = want[:, 0] - d * np.cos(th), want[:, 1] - d * np.sin(th)
    return out


def write_mcap(result, path: Path) -> dict:
    """Write ``path`` (run.mcap) from a ``SimResult``; returns {topic: message count}."""
    sc = result.scenario
    ids = list(result.ids)
    members = sc.formation.members
    laws = {b.id: b.law for b in sc.boats}
    origin = tuple(float(v) for v in sc.origin)
    base = time_base_ns(result)
    t = [float(v) for v in result.t]
    if t and base == 0 and t[0] < 0:     # no start and rows before 0 (none today): keep log times unsigned
        base = int(math.ceil(-t[0] * 1e9))
    slots = _slots(result, laws, members)
    lat, lon = geodetic(result.states[:, :, 0], result.states[:, :, 1], origin)
    slat, slon = geodetic(slots[:, :, 0], slots[:, :, 1], origin)
    P, S = result.states[:, :, :3].tolist(), slots.tolist()
    lat, lon, slat, slon = lat.tolist(), lon.tolist(), slat.tolist(), slon.tolist()
    counts: dict[str, int] = {}
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library="usvctl")
        schema_ids = {k: w.register_schema(SCHEMAS[k]["title"], "jsonschema", json.dumps(SCHEMAS[k]).encode())
                      for k in KINDS}
        channels: dict[tuple[int, str], int] = {}
        for b in ids:
            kinds = ["pose"]
            if laws[b] in (*FOLLOWERS, "track"):
                kinds += ["desired", "errors"]
            if laws[b] != "virtual":
                kinds.append("failsafe")
            for k in kinds:
                channels[(b, k)] = w.register_channel(topic(b, k), "json", schema_ids[k],
                                                      {"boat": str(b), "law": laws[b]})
                counts[topic(b, k)] = 0
        nan2 = (math.nan, math.nan)
        for i, ti in enumerate(t):
            ns = base + int(round(ti * 1e9))
            for n, b in enumerate(ids):
                x, y, th = P[i][n]
                docs = {}
                if math.isfinite(x) and math.isfinite(y) and math.isfinite(th):   # else no state at this row
                    docs["pose"] = {"t": ti, "x": x, "y": y, "heading": th, "latitude": lat[i][n],
                                    "longitude": lon[i][n]}
                trace = result.boats.get(b)
                if (b, "desired") in channels:
                    want = trace.desired[i] if trace is not None else nan2
                    sx, sy = S[i][n]
                    ok = math.isfinite(sx) and math.isfinite(sy)
                    docs["desired"] = {"t": ti, "law": laws[b], "x": sx if ok else None, "y": sy if ok else None,
                                       "heading": _num(th) if ok else None,
                                       "latitude": slat[i][n] if ok else None, "longitude": slon[i][n] if ok else None,
                                       "want1": _num(want[0]), "want2": _num(want[1])}
                    e = trace.errors[i] if trace is not None else nan2
                    docs["errors"] = {"t": ti, "law": laws[b], "e1": _num(e[0]), "e2": _num(e[1])}
                if (b, "failsafe") in channels:
                    docs["failsafe"] = {"t": ti, "mode": str(trace.modes[i]) if trace is not None else "none",
                                        "saturated": bool(trace.saturated[i]) if trace is not None else False}
                for k, doc in docs.items():
                    w.add_message(channels[(b, k)], log_time=ns, publish_time=ns, sequence=i,
                                  data=json.dumps(doc, allow_nan=False).encode())
                    counts[topic(b, k)] += 1
        w.finish()
    return counts
