"""``usvctl view``: build the view of a live fleet (``--fleet``) or a finished run (``--run``) and serve it."""

from __future__ import annotations

import asyncio
import logging
import sys
from pathlib import Path

from usvctl.config import Scenario, deploy
from usvctl.config.secret_files import read_private
from usvctl.service.view.picture import FleetPicture, fleet_info
from usvctl.service.view.server import ViewServer, is_loopback, parse_listen, serve

log = logging.getLogger("usvctl.view")
MIN_TOKEN_CHARS = 16


def read_token(path: Path) -> str:
    """The token of ``--token-file``: one line of at least MIN_TOKEN_CHARS characters, in a file only its
    owner may read (like an ssh key). ``ValueError`` naming the file (never its content)."""
    raw = read_private(path, "view token", ValueError, 4096, f"chmod 600 {path}")
    try:
        token = raw.decode("utf-8").strip()
    except UnicodeDecodeError:
        raise ValueError(f"--token-file {path}: not UTF-8 text") from None
    if len(token) < MIN_TOKEN_CHARS or any(c.isspace() for c in token):
        raise ValueError(f"--token-file {path}: the token must be one word of at least {MIN_TOKEN_CHARS} characters "
                         f"(e.g. `python3 -c 'import secrets; print(secrets.token_urlsafe(24))' > {path}`)")
    return token


def check_listen(listen: str, token_file: Path | None) -> tuple[str, int, str | None]:
    """(host, port, token) of the flags; ``ValueError`` for an address beyond loopback without a token."""
    host, port = parse_listen(listen)
    if not is_loopback(host) and token_file is None:
        raise ValueError(f"--listen {listen}: listening beyond this machine (127.0.0.1, ::1) needs --token-file: "
                         "without it anyone who reaches the port could command the fleet")
    return host, port, read_token(token_file) if token_file is not None else None


def run_view(listen: str, token_file: Path | None, sc: Scenario | None = None, run_dir: Path | None = None,
             start: float | None = None) -> int:
    host, port, token = check_listen(listen, token_file)
    feed = None
    if run_dir is not None:
        from usvctl.service.view.replay import load_run
        hello = load_run(run_dir)
    else:
        from usvctl.adapters.zenoh_bus import use_ground_runtime
        from usvctl.service.view.live import LiveFeed
        use_ground_runtime()      # this process's own sessions (the view is a process of its own)
        hello = fleet_info(sc, "live")
        hello["start"] = deploy.start_time(sc, start)
        feed = LiveFeed(sc, FleetPicture(sc, hello["start"]))
    server = ViewServer(hello, feed, token, loopback_only=is_loopback(host))

    def ready(url: str) -> None:
        hint = "" if token is None else " (commands need ?token=<the token file's token>; without it read-only)"
        print(f"usvctl view: serving {hello['mode']} view of {hello['name']} at {url}{hint}", flush=True)

    try:
        asyncio.run(serve(server, host, port, ready))
    except KeyboardInterrupt:
        print("usvctl view: stopped", file=sys.stderr)
    finally:
        if feed is not None:
            feed.close()
    return 0
