"""Helpers of the SITL tests: free ports, the simulator as a real subprocess, a pymavlink GCS client."""

from __future__ import annotations

import os
import random
import selectors
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from waiting import remaining  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
PY = sys.executable


def _free(port: int, kind=socket.SOCK_STREAM) -> bool:
    s = socket.socket(socket.AF_INET, kind)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def _ephemeral_low() -> int:
    try:
        return int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_base_port(n_vessels: int = 1) -> int:
    """A base port p with p + 10 k (k < n) and p + 9 free, below the ephemeral range (so that no outgoing
    connection takes one of them meanwhile), and never ArduPilot's 5760 default."""
    rng = random.Random(os.getpid() ^ time.monotonic_ns())
    top = _ephemeral_low() - 10 * n_vessels - 10
    for _ in range(500):
        base = rng.randrange(10000, max(top, 10001))
        if all(_free(base + 10 * k) for k in range(n_vessels)) and _free(base + 9):
            return base
    raise RuntimeError("no free port block found")


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def tcp_connect(port: int) -> socket.socket:
    """A raw client socket as lockstep clients should open it: TCP_NODELAY, so that a small frame is
    never held back by Nagle's algorithm past the next ``step`` (mavutil does the same)."""
    s = socket.create_connection(("127.0.0.1", port))
    s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return s


def sitl_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env["MAVLINK20"] = "1"
    return env


def run_sitl(*args: str, timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run the simulator to completion (for the bad-flag tests); bounded by the test's deadline."""
    return subprocess.run([PY, "-m", "sitl", *args], cwd=REPO, env=sitl_env(), capture_output=True, text=True,
                          timeout=timeout if timeout is not None else remaining())


class Sitl:
    """``python -m sitl ... --lockstep`` as a subprocess, with its control socket."""

    def __init__(self, *args: str, n_vessels: int = 1, lockstep: bool = True, base_port: int | None = None,
                 stderr_path: str | None = None):
        # the tests count 100 ticks per simulated second unless they ask for another --rate
        rate = [] if any(a.startswith("--rate") for a in args) else ["--rate", "100"]
        self.ctl = None
        for attempt in range(3):   # a port taken between the check and the bind: try another block
            self.base = base_port or free_base_port(n_vessels)
            self.ports = [self.base + 10 * k for k in range(n_vessels)]
            cmd = [PY, "-m", "sitl", "--base-port", str(self.base), "--status-interval", "1", *rate, *args]
            if lockstep:
                cmd.append("--lockstep")
            if stderr_path is None:
                fd, self._err_path = tempfile.mkstemp(prefix="usv-sitl-", suffix=".err")
                os.close(fd)
            else:
                self._err_path = stderr_path
            self._own_err = stderr_path is None
            self._err = open(self._err_path, "w+")
            self.proc = subprocess.Popen(cmd, cwd=REPO, env=sitl_env(), stdout=subprocess.PIPE, stderr=self._err,
                                         text=True)
            try:
                self.ready = self._read_ready()
                break
            except RuntimeError as err:
                text = Path(self._err_path).read_text()
                self._cleanup_err()
                if "cannot open the sockets" not in text or base_port or attempt == 2:
                    raise RuntimeError(f"{err}: {text[-2000:]}") from None
        if lockstep:
            port = int(self.ready.split("control=")[1].split()[0])
            self.ctl = socket.create_connection(("127.0.0.1", port), timeout=remaining())   # the deadline
            self.ctl.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.ctl_file = self.ctl.makefile("rw", encoding="ascii", newline="\n")

    def _read_ready(self) -> str:
        """The simulator's readiness line, waited for until the test's deadline (tests/waiting.py)."""
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        if not sel.select(remaining()):
            self.proc.kill()
            self.proc.wait(10)
            raise RuntimeError("simulator did not become ready")
        line = self.proc.stdout.readline()
        if not line.startswith("usv-sitl ready"):
            self.proc.wait(10)
            raise RuntimeError(f"simulator failed to start: {line!r}")
        return line.strip()

    def _cleanup_err(self) -> None:
        if not self._err.closed:
            self._err.close()
        if self._own_err:
            try:
                os.unlink(self._err_path)
            except OSError:
                pass

    def command(self, text: str) -> str:
        self.ctl_file.write(text + "\n")
        self.ctl_file.flush()
        reply = self.ctl_file.readline().strip()
        if not reply.startswith("ok"):
            raise RuntimeError(f"control: {text!r} -> {reply!r}")
        return reply

    def step(self, n: int = 1) -> float:
        """Advance n ticks; the simulated time in seconds afterwards."""
        return float(self.command(f"step {n}").split()[2])

    def stats(self) -> dict:
        import json
        return json.loads(self.command("stats")[3:])

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> int:
        if self.ctl is not None and self.alive():
            try:
                self.command("quit")
            except (OSError, RuntimeError):
                pass
        elif self.alive():
            self.proc.terminate()      # real-time mode: SIGTERM closes the logs and exits 0
        try:
            rc = self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            rc = self.proc.wait(10)
        if self.proc.stdout:
            self.proc.stdout.close()
        self._cleanup_err()
        return rc

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


class Gcs:
    """A pymavlink client on one boat's TCP port, sysid 255 by default (SYSID_MYGCS)."""

    def __init__(self, port: int, sysid: int = 255, target: int = 1):
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=sysid, source_component=190,
                                               autoreconnect=False, retries=20)
        self.target = target
        self.mav = self.conn.mav
        self.log: list = []

    def drain(self) -> list:
        """Every message already received (call after a lockstep step)."""
        out = []
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                # one more read: a frame may have been split across recv() calls
                msg = self.conn.recv_match(blocking=False)
                if msg is None:
                    break
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
        self.log.extend(out)
        return out

    def of(self, msgs: list, kind: str) -> list:
        return [m for m in msgs if m.get_type() == kind]

    def last(self, msgs: list, kind: str):
        found = self.of(msgs, kind)
        assert found, f"no {kind} among {sorted({m.get_type() for m in msgs})}"
        return found[-1]

    # commands
    def arm(self, on: bool = True) -> None:
        self.mav.command_long_send(self.target, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                   1 if on else 0, 0, 0, 0, 0, 0, 0)

    def set_mode(self, mode: int) -> None:
        self.mav.command_long_send(self.target, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                                   mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, 0, 0, 0, 0, 0)

    def override(self, ch1: int = 65535, ch3: int = 65535, target: int | None = None) -> None:
        t = self.target if target is None else target
        self.mav.rc_channels_override_send(t, 1, ch1, 65535, ch3, 65535, 65535, 65535, 65535, 65535)

    def param_set(self, name: str, value: float) -> None:
        self.mav.param_set_send(self.target, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)

    def set_interval(self, msg_id: int, hz: float) -> None:
        self.mav.command_long_send(self.target, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id,
                                   int(1e6 / hz) if hz > 0 else -1, 0, 0, 0, 0, 0)

    def request(self, msg_id: int) -> None:
        self.mav.command_long_send(self.target, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id,
                                   0, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self.conn.close()
