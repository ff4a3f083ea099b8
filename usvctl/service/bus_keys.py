"""``usvctl keys bus``: a username and password for every member of the fleet's bus, and the routers' dictionary.

``make_bus_credentials`` writes, in ``DIR`` (created 0700), ``boat<ID>.cred`` for each boat of the fleet file
(virtual leaders included: ``usvctl leader`` publishes each as its own member), ``ground.cred`` and the routers'
dictionary ``bus-users.txt``, all mode 0600 (``usvctl.config.bus_credentials``), and ``acl.json5``, the Zenoh
access control a router enforces (``usvctl.config.bus_acl``; for zenohd, ``usvctl router`` generates its own).
Existing files are refused before anything is written (``--force`` replaces them). It prints where each file is
and the fleet file's line, never a password.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from usvctl.config import Scenario, deploy
from usvctl.config.bus_acl import fleet_acl
from usvctl.config.secret_files import private_folder
from usvctl.config.bus_credentials import (
    DICTIONARY_NAME, credential_name, new_password, user_name, write_secret,
)
from usvctl.service.keys import KeysError

ACL_NAME = "acl.json5"


def make_bus_credentials(sc: Scenario, out: Path, *, replace: bool = False) -> dict:
    """The files of every member in ``out``; returns {"members": [(user, path)], "dictionary": path,
    "acl": path}. KeysError before writing any if one exists (and not ``replace``) or ``out`` cannot be made."""
    out = private_folder(out, "credentials folder", KeysError)
    boats = [b.id for b in sc.boats]
    members = [(user_name(b), out / credential_name(b)) for b in boats] + [(user_name(None), out / credential_name(None))]
    dictionary, acl = out / DICTIONARY_NAME, out / ACL_NAME
    taken = [str(p) for p in [p for _, p in members] + [dictionary, acl] if os.path.lexists(p)]
    if taken and not replace:
        raise KeysError(f"{', '.join(taken)}: exists; refusing to replace the fleet's bus credentials (every member "
                        f"and router would need the new ones): --force replaces")
    lines = []
    try:
        for user, path in members:
            line = f"{user}:{new_password()}\n"
            write_secret(path, line, replace=replace)
            lines.append(line)
        write_secret(dictionary, "".join(lines), replace=replace)
        doc = fleet_acl(deploy.fleet_name(sc), boats)
        acl.write_text("// the fleet's Zenoh access control (usvctl keys bus); in a router's config as\n"
                       "// access_control: <this>, with transport.auth.usrpwd.dictionary_file: bus-users.txt\n"
                       + json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    except OSError as err:
        raise KeysError(f"{out}: cannot write the bus credentials: {err.strerror or err}") from None
    return {"members": members, "dictionary": dictionary, "acl": acl}


def bus_report(made: dict, fleet: Path | None) -> str:
    """What ``keys bus`` prints: the files and the fleet file's line (never a password)."""
    m = made["members"]
    folder = made["dictionary"].parent.resolve()
    lines = [f"wrote bus credentials for {len(m)} members (one user:password each, mode 0600):"]
    lines += [f"  {user}: {path}" for user, path in m]
    lines.append(f"  routers' dictionary: {made['dictionary']}")
    lines.append(f"  access control (one policy per member, everything else denied): {made['acl']}")
    lines.append("in the fleet file (each member reads its own file, a router the dictionary; install on each host "
                 "only the files it needs):")
    lines.append(f"  zenoh: {{mode: client, connect: [...], auth: {{credentials_dir: {folder}}}}}")
    f = str(fleet) if fleet is not None else "FLEET.yaml"
    lines.append(f"then run the router(s): usvctl router --fleet {f} --listen tcp/0.0.0.0:7447")
    return "\n".join(lines)
