"""``usvctl keys``: the fleet's MAVLink 2 signing keys, made and installed.

- ``make_signing_keys``: one new 32-byte key per boat (``secrets``), each in ``DIR/boat<ID>.key`` as 64 hex
  characters, mode 0600 (``usvctl.config.signing.write_key``); ``DIR`` is created 0700. Existing key files are
  refused before anything is written (``--force`` replaces them). It prints where each key is and the fleet
  file's ``mavlink_signing`` lines, never a key.
- ``install_signing_key``: sends the boat's key to its autopilot in SETUP_SIGNING and checks that the autopilot
  then signs with it. ArduPilot takes SETUP_SIGNING like any other message: unsigned while it has no key (or on
  its USB port), else only signed with the key it has (``--current-key``).

Problems of the command line, the fleet file or the key files are ``KeysError`` (exit status 2); an autopilot
that does not answer, or does not take the key, is exit status 1.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

from usvctl.adapters.mavlink import AutopilotLink, signed_with
from usvctl.config import ConfigError, Scenario, deploy, signing
from usvctl.config.secret_files import private_folder

log = logging.getLogger("usvctl.keys")


class KeysError(ValueError):
    """A bad request of ``usvctl keys`` (exit status 2); the message names the file or the boat."""


def key_name(boat: int) -> str:
    return f"boat{boat}.key"


def boats_of(sc: Scenario | None, boats: list[int] | None) -> list[int]:
    """The boats to make keys for: ``boats`` (each must be a real boat of the fleet, if a fleet is given), else
    every real boat of the fleet (virtual leaders have no autopilot)."""
    if sc is None and not boats:
        raise KeysError("give --fleet FLEET.yaml or --boats ID[,ID...]")
    real = [b.id for b in sc.boats if b.law != "virtual"] if sc is not None else None
    if not boats:
        return real
    if real is not None:
        for b in boats:
            if b not in real:
                why = "a virtual leader (no autopilot)" if any(x.id == b for x in sc.boats) else "not in the fleet"
                raise KeysError(f"--boats: boat {b} is {why} ({sc.source})")
    return list(dict.fromkeys(boats))


def make_signing_keys(out: Path, boats: list[int], *, replace: bool = False) -> list[tuple[int, Path]]:
    """A new key file per boat in ``out`` (created 0700 if missing); KeysError before writing any if one exists
    (and not ``replace``) or the folder cannot be made."""
    out = private_folder(out, "key folder", KeysError)
    paths = [(b, out / key_name(b)) for b in boats]
    taken = [str(p) for _, p in paths if os.path.lexists(p)]
    if taken and not replace:
        raise KeysError(f"{', '.join(taken)}: key file exists; refusing to replace it (a boat keyed with it would "
                        f"refuse its daemon until the new key is installed): --force replaces")
    made = []
    for b, p in paths:
        try:
            signing.write_key(p, signing.new_key(), replace=replace)
        except OSError as err:
            raise KeysError(f"{p}: cannot write the key file: {err.strerror or err}") from None
        made.append((b, p))
    return made


def signing_report(made: list[tuple[int, Path]], fleet: Path | None) -> str:
    """What ``keys signing`` prints: the files and the fleet file's lines (never a key)."""
    lines = [f"wrote {len(made)} MAVLink signing key{'s' if len(made) != 1 else ''} (32 bytes each, mode 0600):"]
    lines += [f"  boat {b}: {p}" for b, p in made]
    lines.append("in the fleet file, per boat (a relative path is relative to the fleet file's folder):")
    for b, p in made:
        lines.append(f"  - id: {b}")
        lines.append(f"    mavlink_signing: {{key_file: {p.resolve()}}}")
    f = str(fleet) if fleet is not None else "FLEET.yaml"
    lines.append(f"then install each on its autopilot: usvctl keys install --fleet {f} --boat ID")
    return "\n".join(lines)


def install_signing_key(sc: Scenario, boat: int, url: str | None, current_key_file: Path | None,
                        timeout_s: float = 10.0) -> int:
    """SETUP_SIGNING with the boat's key over ``url`` (default: the boat's ``mavlink:``), then wait for a
    heartbeat of the autopilot signed with it. 0 installed (or already so), 1 the autopilot did not answer or
    did not take it; ConfigError / KeysError (exit 2) for a boat, a key file or a link the fleet does not give."""
    if boat not in [b.id for b in sc.boats]:
        raise KeysError(f"--boat: no boat {boat} in {sc.source}")
    if sc.boat(boat).law == "virtual":
        raise KeysError(f"--boat: boat {boat} is a virtual leader (no autopilot)")
    key = deploy.signing_key(sc, boat)
    if key is None:
        raise ConfigError(sc.source, f"boats[id={boat}].mavlink_signing", "no key file for this boat: make one with "
                          "`usvctl keys signing` and name it in `mavlink_signing: {key_file: ...}`")
    current = None
    if current_key_file is not None:
        try:
            current = signing.read_key(current_key_file)
        except signing.KeyFileError as err:
            raise KeysError(f"--current-key: {err}") from None
    url = deploy.mavlink_url(sc, boat, url)
    link = AutopilotLink(url, signing_key=current)
    try:
        if not link.wait_heartbeat(timeout_s):
            print(f"usvctl: error: boat {boat}: no heartbeat from an autopilot at {url} within {timeout_s:g} s")
            return 1
        beat = link.last_heartbeat_frame
        if beat is not None and signed_with(beat, key):
            print(f"boat {boat}: the autopilot at {url} already signs with this key: nothing to do")
            return 0
        if beat is not None and signed_with(beat) and current is None:
            print(f"usvctl: error: boat {boat}: the autopilot at {url} already has a signing key: SETUP_SIGNING must "
                  f"be signed with it (--current-key FILE) or sent over its USB port")
            return 1
        link.install_signing_key(key)
        link.counters["heartbeats"] = 0
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if link.wait_heartbeat(min(1.0, max(0.05, deadline - time.monotonic()))):
                print(f"boat {boat}: signing key {deploy.signing_key_file(sc, boat)} installed on the autopilot at "
                      f"{url} (it now signs with it)")
                return 0
        refused = ", ".join(f"{k} {v}" for k, v in link.signing_refusals().items()) or "no frame"
        print(f"usvctl: error: boat {boat}: the autopilot at {url} did not start signing with the key within "
              f"{timeout_s:g} s ({refused}): it refused SETUP_SIGNING (a key already set: --current-key)")
        return 1
    finally:
        link.close(drain_s=0.1)
