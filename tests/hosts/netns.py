"""Network namespaces as hosts: a hub bridge, one veth per host on it, point-to-point links, iptables faults.

``Hosts`` creates namespaces named ``<prefix>-<host>`` (prefix ``usvh<pid>``, so that a second run never
collides and a dead run's leftovers can be found), joins each host to a bridge in ``<prefix>-hub`` with one
address of 10.77.0.0/24, adds point-to-point veths between two hosts (10.77.<n>.0/30), runs argv inside a host
(``nsenter --net``), and adds or removes iptables rules there. ``close()`` deletes every namespace it made (their
veths go with them); ``sweep_dead()`` deletes those of runs whose process is gone. Root only: ``unavailable()``
says why this machine cannot (None when it can).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess

HUB = "hub"
NET = "10.77.0"


def _run(*argv: str, check: bool = True) -> subprocess.CompletedProcess:
    p = subprocess.run(list(argv), capture_output=True, text=True)
    if check and p.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: {p.stderr.strip() or p.stdout.strip()}")
    return p


def unavailable() -> str | None:
    """Why network namespaces cannot be used here (None: they can)."""
    if os.geteuid() != 0:
        return "needs root (network namespaces, veths, iptables)"
    for tool in ("ip", "nsenter", "iptables"):
        if shutil.which(tool) is None:
            return f"{tool} is not installed"
    probe = f"usvh{os.getpid()}-probe"
    p = _run("ip", "netns", "add", probe, check=False)
    if p.returncode != 0:
        return f"`ip netns add` fails here: {p.stderr.strip()}"
    _run("ip", "netns", "del", probe, check=False)
    return None


def _delete(name: str) -> None:
    """SIGKILL whatever still runs in namespace ``name`` (only our own runs' processes), then delete it."""
    for pid in _run("ip", "netns", "pids", name, check=False).stdout.split():
        try:
            os.kill(int(pid), 9)
        except (ProcessLookupError, ValueError):
            pass
    _run("ip", "netns", "del", name, check=False)


def sweep_dead() -> list[str]:
    """Delete the namespaces of hosts runs whose process no longer exists; returns their names."""
    gone = []
    for line in _run("ip", "netns", "list", check=False).stdout.splitlines():
        m = re.match(r"^(usvh(\d+)-\S+)", line)
        if m and not os.path.exists(f"/proc/{m[2]}"):
            _delete(m[1])
            gone.append(m[1])
    return gone


class Hosts:
    def __init__(self, prefix: str | None = None):
        self.prefix = prefix or f"usvh{os.getpid()}"
        self.made: list[str] = []
        self.address: dict[str, str] = {}    # host -> its address on the hub
        self._next_link = 100

    def ns(self, host: str) -> str:
        return f"{self.prefix}-{host}"

    def _add_ns(self, host: str) -> None:
        name = self.ns(host)
        _run("ip", "netns", "add", name)
        self.made.append(name)
        _run("ip", "-n", name, "link", "set", "lo", "up")

    def start_hub(self) -> None:
        self._add_ns(HUB)
        _run("ip", "-n", self.ns(HUB), "link", "add", "br0", "type", "bridge")
        _run("ip", "-n", self.ns(HUB), "link", "set", "br0", "up")

    def add_host(self, host: str, octet: int) -> str:
        """A namespace with eth0 = NET.octet/24 on the hub's bridge; returns the address."""
        self._add_ns(host)
        port = f"v-{host}"[:15]
        _run("ip", "link", "add", "eth0", "netns", self.ns(host), "type", "veth", "peer", "name", port,
             "netns", self.ns(HUB))
        _run("ip", "-n", self.ns(HUB), "link", "set", port, "master", "br0")
        _run("ip", "-n", self.ns(HUB), "link", "set", port, "up")
        addr = f"{NET}.{octet}"
        _run("ip", "-n", self.ns(host), "addr", "add", f"{addr}/24", "dev", "eth0")
        _run("ip", "-n", self.ns(host), "link", "set", "eth0", "up")
        self.address[host] = addr
        return addr

    def link(self, a: str, a_dev: str, b: str, b_dev: str) -> tuple[str, str]:
        """A point-to-point veth a_dev (in a) <-> b_dev (in b) on its own /30; returns (a's, b's) address."""
        n = self._next_link
        self._next_link += 1
        _run("ip", "link", "add", a_dev, "netns", self.ns(a), "type", "veth", "peer", "name", b_dev, "netns", self.ns(b))
        addrs = (f"10.77.{n}.1", f"10.77.{n}.2")
        for host, dev, ad in ((a, a_dev, addrs[0]), (b, b_dev, addrs[1])):
            _run("ip", "-n", self.ns(host), "addr", "add", f"{ad}/30", "dev", dev)
            _run("ip", "-n", self.ns(host), "link", "set", dev, "up")
        return addrs

    def argv(self, host: str, argv: list[str]) -> list[str]:
        """argv run inside host's network namespace (nsenter execs it: the pid is the program's)."""
        return ["nsenter", f"--net=/run/netns/{self.ns(host)}", "--", *argv]

    def iptables(self, host: str, *rule: str, check: bool = True) -> None:
        _run("ip", "netns", "exec", self.ns(host), "iptables", "-w", *rule, check=check)

    def close(self) -> None:
        """Delete every namespace made, killing what still runs in one (stop the processes first: gracefully)."""
        for name in reversed(self.made):
            _delete(name)
        self.made.clear()
