"""A TCP autopilot link whose connect gets no answer fails at once instead of blocking the daemon.

A cut link (a cable out, a radio down) drops the SYN silently; a blocking connect would then hang for the
kernel's two minutes of SYN retries with the daemon's bus and status stalled, and the daemon would come back
long after the link did (measured on the hosts fleet, tests/hosts). A listener whose accept queue is full drops
new SYNs the same way, on 127.0.0.1.
"""

from __future__ import annotations

import socket

import pytest

from usvctl.adapters.mavlink import AutopilotLink


def test_a_connect_without_answer_raises_oserror():
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(0)
    port = srv.getsockname()[1]
    filling = []
    try:
        for _ in range(3):      # the accept queue of listen(0) holds one: the next SYNs are dropped
            s = socket.socket()
            s.setblocking(False)
            s.connect_ex(("127.0.0.1", port))
            filling.append(s)
        with pytest.raises(OSError):
            AutopilotLink(f"tcp:127.0.0.1:{port}")
        assert socket.getdefaulttimeout() is None     # the process's default is left as it was
    finally:
        for s in filling:
            s.close()
        srv.close()
