"""``--bind ADDR``: the boats' TCP servers listen on ADDR (default 127.0.0.1; 0.0.0.0 in a container).

Every 127.x.y.z address is local on Linux, so 127.0.0.2 tells a server bound to it from one bound to
127.0.0.1 without any other network interface.
"""

from __future__ import annotations

import socket
import sys

import pytest

from sitl_helpers import Sitl

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="127.0.0.2 is local only on Linux")


def _accepts(host: str, port: int) -> bool:
    try:
        socket.create_connection((host, port), timeout=5).close()
        return True
    except OSError:
        return False


@pytest.mark.parametrize("bind, served, refused", [(None, "127.0.0.1", "127.0.0.2"),
                                                    ("127.0.0.2", "127.0.0.2", "127.0.0.1"),
                                                    ("0.0.0.0", "127.0.0.2", None)])
def test_tcp_servers_listen_on_the_bind_address(bind, served, refused):
    args = ["--vessels", "2"] + ([] if bind is None else ["--bind", bind])
    with Sitl(*args, n_vessels=2) as sim:
        for port in sim.ports:
            assert _accepts(served, port)
            if refused is not None:
                assert not _accepts(refused, port)
        assert sim.alive()
