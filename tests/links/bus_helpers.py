"""Helpers for the Zenoh bus tests: free loopback ports, bounded waits, certificates, child processes.

Every session here is on 127.0.0.1 with explicit endpoints and multicast scouting off (BusConfig
always sets it off).
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
PEER_PROC = HERE / "peer_proc.py"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(pred, timeout: float = 5.0, period: float = 0.01) -> bool:
    """Poll ``pred`` until it is true or ``timeout`` s have passed; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v or time.monotonic() > deadline:
            return v
        time.sleep(period)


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


def read_line(proc: subprocess.Popen, expect: str, timeout: float = 20.0) -> str:
    """The child's next stdout line, which must start with ``expect`` (bounded wait)."""
    import selectors
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if sel.select(timeout=max(0.0, deadline - time.monotonic())):
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith(expect):
                return line.strip()
    proc.kill()
    out, err = proc.communicate(timeout=5)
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
    return d
