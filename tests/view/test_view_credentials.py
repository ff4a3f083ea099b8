"""``usvctl view`` on a fleet whose bus has identities (issue 9: the server joins Zenoh with the fleet's
credentials like any other member): a client-mode fleet on one router that enforces the access control
generated from the fleet file (usvctl.config.bus_acl), every member with its own user and password.

The view, a process with the ground's credentials, shows boat 3's state as boat 3 published it, and its HOLD
ALL reaches boat 3's subscription through the router; with another member's password it never joins.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from usvctl.adapters.zenoh_bus import Bus, open_router
from usvctl.config.bus import BusConfig
from usvctl.config.bus_acl import fleet_acl
from usvctl.config.bus_credentials import user_name, write_secret
from usvctl.core.bus_messages import state_key

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "links"))
from bus_helpers import free_port, make_credentials, wait_routed  # noqa: E402
from view_feed import show_then_hold  # noqa: E402

HERE = Path(__file__).resolve().parent
FLEET = "view3"
BOATS = (1, 2, 3)


@pytest.fixture
def creds(tmp_path):
    return make_credentials(tmp_path / "bus", (*BOATS, None), "v7")


def fleet_file(tmp_path: Path, creds: Path, port: int) -> Path:
    doc = yaml.safe_load((HERE / "fleet-3.yaml").read_text())
    doc["zenoh"] = {"mode": "client", "connect": [f"tcp/127.0.0.1:{port}"], "lease_s": 2.0,
                    "auth": {"credentials_dir": os.path.relpath(creds, tmp_path)}}
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def member(creds: Path, port: int, boat: int | None) -> BusConfig:
    return BusConfig.from_mapping({"mode": "client", "connect": [f"tcp/127.0.0.1:{port}"],
                                   "auth": {"credentials_dir": str(creds)}}, "test", fleet=FLEET, member=boat)


def test_the_view_joins_a_bus_with_identities_and_holds_through_the_router(tmp_path, creds, view_process):
    port = free_port()
    router = open_router(BusConfig.from_mapping({"mode": "router", "listen": [f"tcp/127.0.0.1:{port}"],
                                                 "auth": {"dictionary_file": str(creds / "bus-users.txt")}},
                                                "test", fleet=FLEET), fleet_acl(FLEET, BOATS))
    try:
        with Bus(member(creds, port, 3), 3, []) as b3:
            view = view_process("--fleet", str(fleet_file(tmp_path, creds, port)))
            wait_routed(b3.session, state_key(FLEET, 3), "boat 3 -> the router -> the view")
            show_then_hold(view.url, b3, 12.5, -3.0, 0.3, "through the router")
    finally:
        router.close()


def test_with_another_members_password_the_view_never_joins(tmp_path, creds):
    """The ground's file holding boat 3's password: the router refuses the view, which says so and exits
    (status 1, no traceback: "cannot open a Zenoh session") instead of serving a page of a fleet it cannot hear."""
    (creds / f"{user_name(None)}.cred").unlink()
    write_secret(creds / f"{user_name(None)}.cred", f"{user_name(None)}:pw-{user_name(3)}-v7\n")
    port = free_port()
    router = open_router(BusConfig.from_mapping({"mode": "router", "listen": [f"tcp/127.0.0.1:{port}"],
                                                 "auth": {"dictionary_file": str(creds / "bus-users.txt")}},
                                                "test", fleet=FLEET), fleet_acl(FLEET, BOATS))
    try:
        p = subprocess.run([sys.executable, "-m", "usvctl", "view", "--fleet", str(fleet_file(tmp_path, creds, port)),
                            "--listen", "127.0.0.1:0"], capture_output=True, text=True, timeout=120)
    finally:
        router.close()
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "cannot open a Zenoh session" in p.stderr and "serving" not in p.stdout, (p.stdout, p.stderr)
