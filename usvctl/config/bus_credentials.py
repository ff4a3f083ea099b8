"""Identities on the fleet's Zenoh bus: one username and password per member, in files only its owner can read.

Members and their usernames: every boat of the fleet file (virtual leaders too: ``usvctl leader`` publishes
each as its own member) is ``boat<ID>``, the ground station (``usvctl formation``, ``fleet up``'s ground link)
is ``ground``. ``usvctl keys bus`` (``usvctl.service.bus_keys``) writes, mode 0600:

    DIR/boat<ID>.cred, DIR/ground.cred   one line ``user:password``: a member's own credentials
    DIR/bus-users.txt                    every member's line: the routers' dictionary (Zenoh's usrpwd format)

A member names its credentials in the fleet file's ``zenoh: auth:`` (``usvctl.config.bus``), either its own file
(``credentials_file``) or the folder (``credentials_dir``: boat K then reads ``boat<K>.cred`` and a ground tool
``ground.cred``). A file the group or others can reach is refused (``CredentialFileError`` naming the file and
its mode), like ssh's private keys and the MAVLink signing keys (``usvctl.config.signing``). Nothing here puts a
password into a message, a log line or an exception.
"""

from __future__ import annotations

import os
import re
import secrets
from pathlib import Path

from usvctl.config.secret_files import read_private, write_private

GROUND = "ground"
DICTIONARY_NAME = "bus-users.txt"
PASSWORD_BYTES = 24                      # secrets.token_urlsafe: 32 characters of [A-Za-z0-9_-]
_USER = re.compile(r"^[A-Za-z0-9_.-]+$")
MAX_FILE_BYTES = 1 << 20


class CredentialFileError(ValueError):
    """A credential or dictionary file that cannot be used: missing, reachable by the group or others, or not
    ``user:password`` lines. The message names the file (never its content)."""


def user_name(boat: int | None) -> str:
    """The bus username of boat ``boat``, or the ground station's (None)."""
    return GROUND if boat is None else f"boat{int(boat)}"


def credential_name(boat: int | None) -> str:
    """The file name of a member's credentials in ``usvctl keys bus``'s folder."""
    return f"{user_name(boat)}.cred"


def new_password() -> str:
    """A password from the operating system's cryptographic random source (no ``:``, no whitespace)."""
    return secrets.token_urlsafe(PASSWORD_BYTES)


def write_secret(path: str | os.PathLike, text: str, *, replace: bool = False) -> Path:
    """Write ``text`` to ``path``, mode 0600 from the moment it exists (whatever the umask); an existing file is
    refused (``FileExistsError``) unless ``replace``."""
    return write_private(path, text.encode("utf-8"), replace=replace)


def read_secret(path: str | os.PathLike, what: str = "credential file") -> str:
    """The text of a secret file; ``CredentialFileError`` if it cannot be read, is not a regular file, or any of
    the mode bits 077 is set."""
    p = Path(path)
    raw = read_private(p, f"bus {what}", CredentialFileError, MAX_FILE_BYTES,
                       "and make new passwords if others may have read it")
    if len(raw) > MAX_FILE_BYTES:
        raise CredentialFileError(f"{p}: the bus {what} is larger than {MAX_FILE_BYTES} bytes")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CredentialFileError(f"{p}: the bus {what} is not UTF-8 text") from None


def parse_lines(text: str, where: str) -> list[tuple[str, str]]:
    """``user:password`` lines (blank lines skipped) as pairs; ``CredentialFileError`` naming the line number."""
    out = []
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        user, sep, password = line.strip().partition(":")
        if not sep or not _USER.match(user) or not password or any(c.isspace() for c in password):
            raise CredentialFileError(f"{where}: line {i} is not user:password")
        out.append((user, password))
    return out


def read_credentials(path: str | os.PathLike) -> tuple[str, str]:
    """(user, password) of a member's credential file: exactly one ``user:password`` line, mode 0600."""
    pairs = parse_lines(read_secret(path), str(path))
    if len(pairs) != 1:
        raise CredentialFileError(f"{path}: a bus credential file holds one user:password line, this one "
                                  f"{len(pairs)}")
    return pairs[0]


def read_dictionary(path: str | os.PathLike) -> list[str]:
    """The usernames of a router's dictionary file (checked like a credential file, at least one line)."""
    pairs = parse_lines(read_secret(path, "dictionary file"), str(path))
    if not pairs:
        raise CredentialFileError(f"{path}: the bus dictionary file holds no user:password line")
    return [u for u, _ in pairs]
