"""Files only their owner may read: the MAVLink signing keys (``config.signing``) and the bus credentials
(``config.bus_credentials``), written and read one way.

Written mode 0600 from the moment they exist, whatever the umask (an existing file is refused unless replaced),
in folders made 0700; read only when none of the mode bits 077 is set, like ssh's private keys. Errors name the
file and what it is, never its content.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def write_private(path: str | os.PathLike, data: bytes, *, replace: bool = False) -> Path:
    """Write ``data`` to ``path`` mode 0600; ``FileExistsError`` for an existing file unless ``replace``."""
    p = Path(path)
    fd = os.open(p, os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if replace else os.O_EXCL) | _NOFOLLOW, 0o600)
    try:
        os.fchmod(fd, 0o600)           # an existing file replaced keeps its old mode otherwise; the umask too
        os.write(fd, data)
    finally:
        os.close(fd)
    return p


def read_private(path: str | os.PathLike, what: str, error: type[ValueError], limit: int, advice: str) -> bytes:
    """At most ``limit`` + 1 bytes of a private file. ``error`` (naming the file and ``what`` it is) if it cannot
    be read, is not a regular file, or the group or others may reach it (``advice`` says what else to do then)."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | _NOFOLLOW)
    except OSError as err:
        raise error(f"{p}: cannot read the {what}: {err.strerror or err}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{p}: the {what} is not a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise error(f"{p}: the {what} is accessible by its group or others (mode {mode:04o}); refusing to use "
                        f"it: chmod 600 {p} ({advice})")
        return os.read(fd, limit + 1)
    finally:
        os.close(fd)


def private_folder(path: str | os.PathLike, what: str, error: type[ValueError]) -> Path:
    """``path`` made a folder (0700 when it is new); ``error`` naming it if that cannot be."""
    out = Path(path)
    try:
        out.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as err:
        raise error(f"{out}: cannot make the {what}: {err.strerror or err}") from None
    if not out.is_dir():
        raise error(f"{out}: not a folder")
    return out
