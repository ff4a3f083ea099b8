"""Helpers for the Zenoh bus tests: free loopback ports, waits for events, certificates, child processes.

Every session here is on 127.0.0.1 with explicit endpoints and multicast scouting off (BusConfig
always sets it off).

Nothing here waits for a length of time (tests/waiting.py): a test waits for the event it needs, bounded
by the test's overall deadline. What a Zenoh test needs to know before it publishes is that the route
exists: a sample put before the publishing session knows of a matching subscriber is not sent at all.
``wait_routed`` waits for that (the publisher's matching status) where one subscriber can match;
``settle`` sends probes until the newest one has arrived where several can. Both rest on Zenoh's
delivery being in order on a link (reliable, one queue per priority): once a later sample has arrived,
every earlier one on the same path that will ever arrive has.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import threading
from pathlib import Path

import zenoh

from waiting import remaining, wait_for

HERE = Path(__file__).resolve().parent
PEER_PROC = HERE / "peer_proc.py"

__all__ = ["free_port", "wait_for", "remaining", "wait_routed", "settle", "polling", "spawn_peer", "read_line",
           "make_pki"]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_routed(session: zenoh.Session, key: str, what: str) -> None:
    """Wait until ``session`` knows a subscriber of ``key`` elsewhere (a publisher's matching status), i.e.
    until what it puts on ``key`` is sent. Only meaningful where that subscriber is the only one ``session``
    can match (no local one, one remote)."""
    pub = session.declare_publisher(key)
    try:
        wait_for(lambda: pub.matching_status.matching, f"{what}: a subscriber of {key} known to the publisher")
    finally:
        pub.undeclare()


def settle(publish, arrived, what: str, period: float = 0.02, patience_max: float = 2.0):
    """Send probe rounds until the newest one has arrived: ``publish()`` sends a round and returns what
    identifies it, ``arrived(that)`` tells whether it got everywhere (checked every ``period`` s). The first
    rounds may be sent before the routes exist, and are lost: a round not arrived after its patience is
    followed by another, with twice the patience (up to ``patience_max`` s), so that it ends whatever the
    machine's latency. Returns the identity of the round that arrived: from then on every probe that will
    ever arrive has (delivery in order), so counters read now no longer move because of the probes."""
    cap = max(1, int(patience_max / period))
    st = {"round": publish(), "checks": 0, "patience": 1}

    def newest_arrived():
        if arrived(st["round"]):
            return True
        st["checks"] += 1
        if st["checks"] >= st["patience"]:
            st["round"], st["checks"], st["patience"] = publish(), 0, min(cap, 2 * st["patience"])
        return False

    wait_for(newest_arrived, what, period)
    return st["round"]


@contextlib.contextmanager
def polling(*buses, period: float = 0.01):
    """Poll ``buses`` from a thread for the duration of the block (a daemon's loop does it on a boat):
    formation queries are answered only while their bus is polled."""
    stop = threading.Event()

    def run():
        while not stop.wait(period):
            for bus in buses:
                bus.poll()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=5)


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def _make_ca(d: Path, name: str) -> None:
    _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", f"{name}.key", "-out", f"{name}.pem", "-days", "2", "-subj", f"/CN={name}",
             "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign", cwd=d)


def _make_node(d: Path, name: str, ca: str) -> None:
    (d / f"{name}.ext").write_text(
        "subjectAltName=IP:127.0.0.1,DNS:localhost\nbasicConstraints=CA:FALSE\n"
        "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\n")
    _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes",
             "-keyout", f"{name}.key", "-out", f"{name}.csr", "-subj", f"/CN={name}", cwd=d)
    _openssl("x509", "-req", "-in", f"{name}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}.key",
             "-CAcreateserial", "-out", f"{name}.pem", "-days", "2", "-extfile", f"{name}.ext", cwd=d)


def spawn_peer(*args: str) -> subprocess.Popen:
    """``tests/links/peer_proc.py`` in a child interpreter (text pipes)."""
    return subprocess.Popen([sys.executable, str(PEER_PROC), *args], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=str(HERE.parent.parent))


def read_line(proc: subprocess.Popen, expect: str) -> str:
    """The child's next stdout line that starts with ``expect`` (its readiness line), waited for until the
    test's deadline; AssertionError with the child's stderr if it exits or the deadline passes first."""
    import selectors
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        while True:
            left = remaining()
            if sel.select(timeout=left):
                line = proc.stdout.readline()
                if not line:
                    break
                if line.startswith(expect):
                    return line.strip()
    except AssertionError:
        pass
    proc.kill()
    out, err = proc.communicate(timeout=30)
    raise AssertionError(f"child did not print {expect!r}; stderr:\n{err[-2000:]}")


def make_pki(d: Path) -> Path:
    """A fleet CA with two boat certificates (SAN IP:127.0.0.1), a rogue CA with one, and the
    fleet's user/password dictionary, made with the openssl CLI in ``d``."""
    _make_ca(d, "fleet-ca")
    _make_node(d, "boat1", "fleet-ca")
    _make_node(d, "boat2", "fleet-ca")
    _make_ca(d, "rogue-ca")
    _make_node(d, "rogue", "rogue-ca")
    (d / "users.txt").write_text("boat1:s3cret-1\nboat2:s3cret-2\n")
    (d / "users.txt").chmod(0o600)          # a dictionary the group or others can read is refused
    return d


def make_credentials(folder: Path, members, secret: str) -> Path:
    """A credential file per member (``user_name(id)``, None: the ground) and the routers' dictionary, all
    0600, in a new folder ``folder`` (0700); member K's password is ``pw-<user>-<secret>``."""
    from usvctl.config.bus_credentials import user_name, write_secret
    folder.mkdir(mode=0o700)
    lines = []
    for b in members:
        line = f"{user_name(b)}:pw-{user_name(b)}-{secret}\n"
        write_secret(folder / f"{user_name(b)}.cred", line)
        lines.append(line)
    write_secret(folder / "bus-users.txt", "".join(lines))
    return folder
