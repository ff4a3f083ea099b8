"""MAVLink 2 signing keys: one 32-byte secret per boat, in its own file as 64 hex characters.

A key file is created with mode 0600 (``write_key``, whatever the umask) and refused when it can be read by
anyone but its owner (``read_key``: ``KeyFileError`` naming the file and its mode), like ssh's private keys.
Nothing here puts a key into a message, a log line or an exception: errors name the file, never its content.

The fleet file names each boat's key file, per boat or for every boat in ``defaults``:

    defaults: {mavlink_signing: {key_file: keys/fleet.key}}
    boats:
      - id: 2
        mavlink_signing: {key_file: /etc/usvctl/keys/boat2.key}   # over the default

A relative path is relative to the fleet file's folder. The SITL's own fleet files take the same block at the
top and per boat.

The signing timestamp of MAVLink 2 counts 10 microseconds since 2015-01-01 00:00 UTC (``signing_timestamp``).
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

from usvctl.config.secret_files import read_private, write_private

KEY_BYTES = 32
KEY_HEX_CHARS = 2 * KEY_BYTES
SIGNING_EPOCH_S = 1420070400          # 2015-01-01T00:00:00Z, MAVLink 2's signing epoch
TIMESTAMP_UNITS_PER_S = 100_000       # the signing timestamp counts 10 us


class KeyFileError(ValueError):
    """A key file that cannot be used: missing, readable by others, or not 64 hex characters. The message names
    the file (never its content)."""


def new_key() -> bytes:
    """32 bytes from the operating system's cryptographic random source."""
    return secrets.token_bytes(KEY_BYTES)


def signing_timestamp(unix_s: float) -> int:
    """MAVLink 2's signing timestamp (10 us since 2015-01-01) of a Unix time (0 before 2015)."""
    return max(0, int((unix_s - SIGNING_EPOCH_S) * TIMESTAMP_UNITS_PER_S))


def write_key(path: str | os.PathLike, key: bytes, *, replace: bool = False) -> Path:
    """Write ``key`` to ``path`` as 64 hex characters and a newline, mode 0600 from the moment it exists.

    An existing file is refused (``FileExistsError``) unless ``replace``: a new key in place of an installed one
    locks the boat's daemon out until the new key is installed too."""
    if len(key) != KEY_BYTES:
        raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(key)}")
    return write_private(path, key.hex().encode("ascii") + b"\n", replace=replace)


def read_key(path: str | os.PathLike) -> bytes:
    """The 32-byte key of a key file. ``KeyFileError`` if it cannot be read, is readable or writable by the
    group or others (any of the mode bits 077), or does not hold exactly 64 hex characters (surrounding
    whitespace allowed)."""
    p = Path(path)
    raw = read_private(p, "signing key file", KeyFileError, 4 * KEY_HEX_CHARS,
                       "and make a new key if others may have read it")
    text = raw.strip()
    if len(text) != KEY_HEX_CHARS:
        raise KeyFileError(f"{p}: a signing key file holds {KEY_HEX_CHARS} hex characters, this one "
                           f"{len(text)} characters")
    try:
        return bytes.fromhex(text.decode("ascii"))
    except (UnicodeDecodeError, ValueError):
        raise KeyFileError(f"{p}: a signing key file holds {KEY_HEX_CHARS} hex characters (0-9, a-f); this one "
                           f"has others") from None


def key_file_path(raw_boat: dict, raw_defaults: dict | None, fleet_file: str | os.PathLike | None) -> Path | None:
    """The key file a boat's fleet-file entry names (its own ``mavlink_signing``, else the defaults'), a relative
    path taken relative to the fleet file's folder; None when neither names one."""
    block = raw_boat.get("mavlink_signing") or (raw_defaults or {}).get("mavlink_signing")
    if not block or not block.get("key_file"):
        return None
    p = Path(os.path.expanduser(str(block["key_file"])))
    if not p.is_absolute() and fleet_file is not None and not str(fleet_file).startswith("<"):
        p = Path(fleet_file).resolve().parent / p
    return p


def absolute_key_files(data, folder: str | os.PathLike) -> None:
    """Make every ``mavlink_signing.key_file`` of a parsed fleet file (per boat, defaults, top) absolute, relative
    ones taken from ``folder`` (the file's), in place: a copy of the document written elsewhere (``fleet up``'s
    resolved fleet file) then names the same key files."""
    if not isinstance(data, dict):
        return
    blocks = [data.get("mavlink_signing"), (data.get("defaults") or {}).get("mavlink_signing")
              if isinstance(data.get("defaults"), dict) else None]
    blocks += [b.get("mavlink_signing") for b in data.get("boats") or [] if isinstance(b, dict)]
    for block in blocks:
        if isinstance(block, dict) and isinstance(block.get("key_file"), str) and block["key_file"]:
            p = Path(os.path.expanduser(block["key_file"]))
            if not p.is_absolute():
                block["key_file"] = str(Path(folder).resolve() / p)
