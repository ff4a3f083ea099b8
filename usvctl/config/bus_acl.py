"""The fleet bus's access control: a Zenoh ``access_control`` section generated from the fleet's members (pure).

Enforced by the router(s) the members connect to in client mode (``usvctl router``), on the usernames they
authenticated with (``usvctl.config.bus_credentials``). Everything not allowed is denied
(``default_permission: deny``), and there is one policy per member, joining its subject (its username) to::

    boat K   ingress   put, delete, reply, declare_queryable, liveliness_token   usv/<fleet>/<K>/**
                       (its state, status, hull relay key, alive token, formation query answers)
             ingress   declare_subscriber, declare_liveliness_subscriber,        usv/<fleet>/*/state, */alive,
                       liveliness_query                                          */hull, usv/<fleet>/formation, .../hold
    ground   ingress   put, delete                                               usv/<fleet>/formation, .../hold
             ingress   declare_subscriber, liveliness subscriber and query,      usv/<fleet>/**
                       query (formation queries)
    every    egress    everything (what the router delivers to a member)         usv/<fleet>/**

So a boat can publish only under its own id, nobody but the ground changes the formation or
holds the fleet (HOLD ALL), and a member's declarations outside the fleet's keys are refused. A router keeps its access
control for its lifetime: a new member means new credentials and a router restart.
"""

from __future__ import annotations

from typing import Iterable

from usvctl.config.bus_credentials import GROUND, user_name
from usvctl.core.bus_messages import formation_command_key, hold_all_key

INGRESS, EGRESS = "ingress", "egress"
EVERY_MESSAGE = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable", "liveliness_token",
                 "declare_liveliness_subscriber", "liveliness_query")
PUBLISH = ("put", "delete", "reply", "declare_queryable", "liveliness_token")
WATCH = ("declare_subscriber", "declare_liveliness_subscriber", "liveliness_query")


def _rule(rid: str, flows: tuple[str, ...], messages: tuple[str, ...], keys: list[str]) -> dict:
    return {"id": rid, "permission": "allow", "flows": list(flows), "messages": list(messages), "key_exprs": keys}


def fleet_acl(fleet: str, boats: Iterable[int], users: Iterable[str] | None = None) -> dict:
    """The ``access_control`` section for fleet ``fleet`` with the members ``boats`` and the ground station.
    ``users`` (a router's dictionary) restricts it to the members that have credentials; a username of the
    dictionary that is no member of the fleet gets no policy (denied everything)."""
    boats = list(dict.fromkeys(int(b) for b in boats))
    known = None if users is None else set(users)
    root = f"usv/{fleet}"
    rules = [
        _rule("deliver", (EGRESS,), EVERY_MESSAGE, [f"{root}/**"]),
        _rule("boat-watch", (INGRESS,), WATCH, [f"{root}/*/state", f"{root}/*/alive", f"{root}/*/hull",
                                                formation_command_key(fleet), hold_all_key(fleet)]),
        _rule("ground-command", (INGRESS,), ("put", "delete"), [formation_command_key(fleet), hold_all_key(fleet)]),
        _rule("ground-watch", (INGRESS,), WATCH + ("query",), [f"{root}/**"]),
    ]
    subjects, policies = [], []
    for b in boats:
        u = user_name(b)
        if known is not None and u not in known:
            continue
        rules.append(_rule(f"{u}-own", (INGRESS,), PUBLISH, [f"{root}/{b}/**"]))
        subjects.append({"id": u, "usernames": [u]})
        policies.append({"id": u, "subjects": [u], "rules": ["deliver", "boat-watch", f"{u}-own"]})
    if known is None or GROUND in known:
        subjects.append({"id": GROUND, "usernames": [GROUND]})
        policies.append({"id": GROUND, "subjects": [GROUND], "rules": ["deliver", "ground-watch", "ground-command"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def members(boats: Iterable[int]) -> list[str]:
    """The usernames of a fleet's members: each boat's, then the ground's."""
    return [user_name(b) for b in dict.fromkeys(boats)] + [GROUND]
