"""``usvctl view`` on a fleet whose bus runs over mutual TLS (issue 9: the server joins Zenoh with the fleet's
TLS like any other member): a router that listens only on ``tls/127.0.0.1`` and takes only certificates of the
fleet's CA, a boat publishing through it with its own certificate, and the view, a process, with the ground's.

The view shows boat 3's state as boat 3 published it (the router has no other endpoint, so that state crossed
two TLS links), and its HOLD ALL reaches boat 3's subscription; with a certificate of another CA the router
refuses its handshake and the view says so and exits instead of serving a page of a fleet it cannot hear.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from usvctl.adapters.zenoh_bus import Bus, open_router
from usvctl.config.bus import BusConfig
from usvctl.core.bus_messages import state_key

HERE = Path(__file__).resolve().parent
FLEET = "view3"      # fleet-3.yaml's
sys.path.insert(0, str(HERE.parent / "links"))
from bus_helpers import _make_node, free_port, make_pki, wait_routed  # noqa: E402
from view_feed import show_then_hold  # noqa: E402


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    """The fleet CA with a certificate each for the router, boat 3 and the ground (SAN IP:127.0.0.1), and a
    rogue CA's certificate (``bus_helpers.make_pki``, openssl)."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl CLI not available to make test certificates")
    d = make_pki(tmp_path_factory.mktemp("pki"))
    for name in ("router", "boat3", "ground"):
        _make_node(d, name, "fleet-ca")
    return d


def _tls(pki: Path, cert: str, ca: str = "fleet-ca") -> dict:
    return {"root_ca": str(pki / f"{ca}.pem"), "certificate": str(pki / f"{cert}.pem"),
            "private_key": str(pki / f"{cert}.key"), "mutual": True, "verify_name": True}


def _fleet_file(tmp_path: Path, pki: Path, port: int, cert: str) -> Path:
    doc = yaml.safe_load((HERE / "fleet-3.yaml").read_text())
    doc["zenoh"] = {"mode": "client", "connect": [f"tls/127.0.0.1:{port}"], "lease_s": 2.0, "tls": _tls(pki, cert)}
    p = tmp_path / f"fleet-{cert}.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def _router(pki: Path, port: int):
    return open_router(BusConfig.from_mapping({"mode": "router", "listen": [f"tls/127.0.0.1:{port}"],
                                               "tls": _tls(pki, "router")}, "test", fleet=FLEET))


def test_the_view_joins_a_tls_bus_and_holds_through_the_router(tmp_path, pki, view_process):
    port = free_port()
    router = _router(pki, port)
    try:
        boat3 = BusConfig.from_mapping({"mode": "client", "connect": [f"tls/127.0.0.1:{port}"],
                                        "tls": _tls(pki, "boat3")}, "test", fleet=FLEET, member=3)
        with Bus(boat3, 3, []) as b3:
            assert [str(link.dst).split("/")[0] for link in b3.session.info.links()] == ["tls"]
            view = view_process("--fleet", str(_fleet_file(tmp_path, pki, port, "ground")))
            wait_routed(b3.session, state_key(FLEET, 3), "boat 3 -> the router -> the view, over TLS")
            show_then_hold(view.url, b3, 7.25, 4.5, -0.4, "through the TLS router")
    finally:
        router.close()


def test_with_a_certificate_of_another_ca_the_view_never_joins(tmp_path, pki):
    """The ground's file naming the rogue CA's certificate: the router refuses the handshake; the view exits 1
    with "cannot open a Zenoh session" and no traceback, and serves nothing. (The same file with the ground's
    own certificate joins: the test above.)"""
    port = free_port()
    router = _router(pki, port)
    try:
        doc = yaml.safe_load(_fleet_file(tmp_path, pki, port, "ground").read_text())
        doc["zenoh"]["tls"].update(certificate=str(pki / "rogue.pem"), private_key=str(pki / "rogue.key"))
        bad = tmp_path / "fleet-rogue.yaml"
        bad.write_text(yaml.safe_dump(doc, sort_keys=False))
        p = subprocess.run([sys.executable, "-m", "usvctl", "view", "--fleet", str(bad), "--listen", "127.0.0.1:0"],
                           capture_output=True, text=True, timeout=120, env={**os.environ})
    finally:
        router.close()
    assert p.returncode == 1 and "Traceback" not in p.stderr, p.stderr
    assert "cannot open a Zenoh session" in p.stderr and "serving" not in p.stdout, (p.stdout, p.stderr)
