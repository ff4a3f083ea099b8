"""A fleet as separate hosts: every boat's daemon, the water (SITL) and the ground station in network namespaces.

    hub     a bridge (10.77.0.0/24): the radio network
    ground  10.77.0.3: the shore station: ``usvctl router`` (the fleet's access control), the virtual leader,
            the status recorder (ground credentials)
    water   10.77.0.2: ``usv-sitl --bind 0.0.0.0``, every simulated boat's autopilot; boat K's port only
            through its own point-to-point link apK (iptables drops it on any other interface), its clock
            stream to the leader over the hub; the RC recorder (on 127.0.0.1)
    bK      10.77.0.(10 + K): boat K's ``usvctl run``, its autopilot at the far end of ap0 (10.77.n.1), the bus
            through the router (client mode, its own username, MAVLink signed with its own key)

seed-6's leader flies a circle (``leader_on_a_circle``) and a lost neighbour is detected in 0.75 s (below). The
fleet file is laid out as ``usvctl fleet up --secure`` lays it (``fleet_up.local_fleet``, ``secure_fleet``)
and then pointed at these addresses. Faults act on these hosts: signals to a process, iptables rules on the
receiving side (a partition, random loss), a point-to-point link cut, and the SITL's ``--inject``. Everything is
torn down by ``stop()`` (processes first, then the namespaces), also through atexit, on SIGTERM and Ctrl-C.

    python tests/hosts/netns_fleet.py [--out DIR] [--speedup X] [--seconds S]

runs seed-6 so for S simulated seconds after its start and prints each boat's last status.
"""

from __future__ import annotations

import argparse
import atexit
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import yaml  # noqa: E402

import netns  # noqa: E402
from circle_leader import leader_on_a_circle  # noqa: E402
from usvctl.config import load_scenario  # noqa: E402
from usvctl.service.fleet_secure import secure_fleet, wait_for_router  # noqa: E402
from usvctl.service.fleet_up import DAEMON_NICE, Processes, local_fleet, warmup_wall_s  # noqa: E402

SEED6 = ROOT / "config" / "fleets" / "seed-6.yaml"
PY = sys.executable
ROUTER_PORT = 7447
CLOCK_PORT = 14550
WATER, GROUND = "water", "ground"
# Failure detection fast enough for issue 10's "dependents at their fallback within 1 s": a neighbour is unusable
# stale_after_s + neighbour_timeout_s after its last state (core.neighbours, core.controller), 0.75 s here, and
# the fallback comes at the next tick. seed-6's own 0.5 + 1.0 s gives 1.6 s (measured, benchmarks/fault_matrix.py).
STALE_AFTER_S = 0.25
NEIGHBOUR_TIMEOUT_S = 0.5
# The virtual leader flies a circle (1 m/s, through its place and heading at t = 0) instead of seed-6's parabola,
# as benchmarks/soak.py does: the parabola is for 100 s, its speed grows with |t - t_vertex| (4.4 m/s at t = 260 s,
# near the boats' top speed), and a boat that lost seconds could not catch up with it at all.
CIRCLE_RADIUS_M = 100.0


class HostsFleet:
    """seed-6 (or ``path``) on namespaces; ``start()``, the fault primitives, the recordings, ``stop()``."""

    def __init__(self, out: Path, path: Path = SEED6, speedup: float = 2.0, duration: float = 3600.0,
                 inject: list[str] = (), edit=None):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        self.speedup = speedup
        self.sc = load_scenario(leader_on_a_circle(path, self.out / "fleet.circle.yaml", CIRCLE_RADIUS_M,
                                                   "written by tests/hosts/netns_fleet.py: the fleet file, its "
                                                   "leader on a circle"))
        self.real = [b.id for b in self.sc.boats if b.law != "virtual"]
        self.epoch = math.floor(time.time())
        self.warmup = max(warmup_wall_s(len(self.real)) * speedup, self.sc.warmup_s, 8.0)
        self.start_time = self.epoch + self.warmup
        self.doc, self.base, _ = local_fleet(self.sc, self.epoch, self.start_time, duration)
        self.fleet_file = self.out / "fleet.resolved.yaml"
        self.hosts = netns.Hosts()
        self.procs = Processes(self.out / "logs")
        self.inject = list(inject)
        self.edit = edit
        self.argv: dict[str, list[str]] = {}
        self.mav_log, self.bus_log = self.out / "rc.jsonl", self.out / "status.jsonl"
        self._mav_pos = self._bus_pos = 0
        self.clock: list[tuple[float, float]] = []          # (wall, sim t)
        self.rc: dict[int, list[dict]] = {}
        self.status: dict[int, list[dict]] = {}
        self.stamps: dict[int, list[float]] = {}           # boat -> the stamps of its states (fleet time)
        self._rules: dict[str, list[tuple[str, tuple[str, ...]]]] = {}
        self._stopped = False
        atexit.register(self.stop)

    # ---- layout ---------------------------------------------------------------------------------------
    def _lay_out(self) -> None:
        h = self.hosts
        netns.sweep_dead()
        h.start_hub()
        water, ground = h.add_host(WATER, 2), h.add_host(GROUND, 3)
        router_argv = secure_fleet(self.sc, self.doc, self.out, ROUTER_PORT, self.fleet_file, router_host=ground)
        k = 0
        self.link_of: dict[int, str] = {}
        for b in self.doc["boats"]:
            if b["law"] == "virtual":
                continue
            bid = b["id"]
            h.add_host(f"b{bid}", 10 + bid)
            ap_water, _ = h.link(WATER, f"ap{bid}", f"b{bid}", "ap0")
            b["mavlink"] = f"tcp:{ap_water}:{self.base + 10 * k}"
            self.link_of[bid] = f"ap{bid}"
            h.iptables(WATER, "-A", "INPUT", "-p", "tcp", "--dport", str(self.base + 10 * k), "!", "-i", f"ap{bid}",
                       "!", "-s", "127.0.0.1", "-j", "DROP")
            k += 1
        self.doc.setdefault("zenoh", {})["stale_after_s"] = STALE_AFTER_S
        self.doc.setdefault("daemon", {})["neighbour_timeout_s"] = NEIGHBOUR_TIMEOUT_S
        if self.edit is not None:
            self.edit(self.doc)
        self.fleet_file.write_text("# written by tests/hosts/netns_fleet.py: a fleet on network namespaces\n"
                                   + yaml.safe_dump(self.doc, sort_keys=False))
        f = str(self.fleet_file)
        self.argv["router"] = h.argv(GROUND, router_argv)
        self.argv["sitl"] = h.argv(WATER, [
            PY, "-m", "sitl", "--fleet", f, "--bind", "0.0.0.0", "--base-port", str(self.base), "--epoch",
            str(self.epoch), "--speedup", str(self.speedup), "--trace", str(self.out / "sitl-trace.csv"),
            "--contacts", str(self.out / "contacts.csv"), "--trace-hz", "10", "--tlog", str(self.out / "tlog"),
            "--out", f"{ground}:{CLOCK_PORT}",
            "--out-boats", "0", "--underway-until-armed", *[a for spec in self.inject for a in ("--inject", spec)]])
        self.argv["rc-recorder"] = h.argv(WATER, [PY, str(HERE / "recorder.py"), "mav", f, str(self.mav_log),
                                                  str(self.base)])
        self.argv["leader"] = h.argv(GROUND, [PY, "-m", "usvctl", "leader", "--fleet", f, "--clock",
                                              f"mavlink:udpin:0.0.0.0:{CLOCK_PORT}"])
        self.argv["status-recorder"] = h.argv(GROUND, [PY, str(HERE / "recorder.py"), "bus", f, str(self.bus_log)])
        for bid in self.real:
            self.argv[f"boat{bid}"] = h.argv(f"b{bid}", [PY, "-m", "usvctl", "run", "--fleet", f, "--boat", str(bid)])
        _ = water

    def start(self, timeout_s: float = 180.0) -> None:
        """Lay out the hosts, start everything, wait (wall time, only as a guard) until every daemon runs."""
        self._lay_out()
        self.start_process("router")
        wait_for_router(self.procs.procs["router"], self.out / "logs" / "router.log")
        for name in ("sitl", "rc-recorder", "leader", "status-recorder"):
            self.start_process(name)
        for bid in self.real:
            self.start_process(f"boat{bid}")
        deadline = time.monotonic() + timeout_s
        while True:
            self.read()
            self.assert_alive()
            if all((d := self.latest(b)) is not None and d.get("mode") == "running" and d.get("ticks", 0) > 0
                   for b in self.real):
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"the daemons did not all run within {timeout_s:g} s:\n{self.logs_tail()}")
            time.sleep(0.2)

    def start_process(self, name: str) -> None:
        nice = DAEMON_NICE if name.startswith("boat") else 0
        self.procs.start(name, self.argv[name], nice=nice)

    # ---- readings -------------------------------------------------------------------------------------
    def read(self) -> None:
        """Take in the recorders' new lines."""
        for attr, path in (("_mav_pos", self.mav_log), ("_bus_pos", self.bus_log)):
            if not path.exists():
                continue
            with open(path) as fh:
                fh.seek(getattr(self, attr))
                data = fh.read()
            cut = data.rfind("\n") + 1
            setattr(self, attr, getattr(self, attr) + cut)
            for line in data[:cut].splitlines():
                doc = json.loads(line)
                if "rc" in doc:
                    self.rc.setdefault(doc["boat"], []).append(doc)
                elif "doc" in doc:
                    self.status.setdefault(doc["boat"], []).append(doc["doc"])
                elif "s" in doc:
                    self.stamps.setdefault(doc["s"], []).append(doc["t"])
                else:
                    self.clock.append((doc["wall"], doc["t"]))

    def sim_time(self) -> float:
        """The newest SITL time recorded (at or before the SITL's now)."""
        self.read()
        return self.clock[-1][1] if self.clock else math.nan

    def sim_time_after(self, wall: float) -> float:
        """The first SITL time recorded after wall time ``wall`` (after an action taken then)."""
        while True:
            self.read()
            later = [t for w, t in self.clock if w > wall]
            if later:
                return later[0]
            self.assert_alive()
            time.sleep(0.01)

    def wait_sim(self, t: float, allowed_dead: tuple[str, ...] = ()) -> None:
        while not self.sim_time() >= t:
            self.assert_alive(allowed_dead)
            time.sleep(0.02)

    def first_stamp_after(self, boat: int, t: float) -> float:
        """The fleet time of boat's first state stamped after SITL time t (waits for it)."""
        while True:
            self.read()
            later = [s for s in self.stamps.get(boat, []) if s > self.epoch + t]
            if later:
                return min(later)
            self.assert_alive()
            time.sleep(0.02)

    def overrides_taken(self, boat: int) -> list[float]:
        """The SITL times (s) at which boat's autopilot took an RC override from its daemon (SYSID_MYGCS): from its
        tlog, which holds the frames each simulated boat took at the simulated time it took them."""
        from pymavlink import mavutil

        from sitl.fleet_file import load_fleet

        spec = next(b for b in load_fleet(str(self.fleet_file)).boats if b.id == boat)
        log = mavutil.mavlink_connection(str(self.out / "tlog" / f"vessel{spec.sysid}.tlog"), dialect="ardupilotmega")
        out = []
        while (msg := log.recv_match(type="RC_CHANNELS_OVERRIDE")) is not None:
            if msg.get_srcSystem() == int(spec.autopilot.get("SYSID_MYGCS", 255)):
                out.append(msg._timestamp - self.epoch)
        return out

    def law(self, boat: int) -> str:
        return self.sc.boat(boat).law

    def latest(self, boat: int) -> dict | None:
        h = self.status.get(boat)
        return h[-1] if h else None

    def assert_alive(self, allowed_dead: tuple[str, ...] = ()) -> None:
        dead = [(n, rc) for n, rc in self.procs.died() if n not in allowed_dead]
        if dead:
            raise RuntimeError(f"processes died: {dead}\n{self.logs_tail([n for n, _ in dead])}")

    def logs_tail(self, names: list[str] | None = None, n: int = 20) -> str:
        out = []
        for name in names or list(self.procs.procs):
            p = self.out / "logs" / f"{name}.log"
            if p.exists():
                out.append(f"--- {name}.log ---\n" + "\n".join(p.read_text(errors="replace").splitlines()[-n:]))
        return "\n".join(out)

    def reachable(self, host: str, addr: str, port: int) -> bool:
        """Can a TCP connection be opened from host to addr:port (within a second)?"""
        code = (f"import socket; s = socket.socket(); s.settimeout(1.0); "
                f"raise SystemExit(s.connect_ex(({addr!r}, {port})))")
        return subprocess.run(self.hosts.argv(host, [PY, "-c", code]), capture_output=True).returncode == 0

    def autopilot_address(self, boat: int) -> tuple[str, int]:
        url = next(b["mavlink"] for b in self.doc["boats"] if b["id"] == boat)
        _, addr, port = url.split(":")
        return addr, int(port)

    # ---- faults ---------------------------------------------------------------------------------------
    def signal(self, name: str, sig: int) -> None:
        self.procs.signal(name, sig)

    def rule(self, key: str, host: str, *rule: str) -> None:
        """Insert an iptables rule in host (remembered under ``key`` for ``clear``)."""
        self.hosts.iptables(host, "-I", *rule)
        self._rules.setdefault(key, []).append((host, rule))

    def clear(self, key: str) -> None:
        for host, rule in self._rules.pop(key, []):
            self.hosts.iptables(host, "-D", *rule, check=False)

    def partition(self, boat: int) -> str:
        """Boat cut off the bus: what reaches it on eth0 dropped, and what reaches the router from it."""
        key = f"partition{boat}"
        self.rule(key, f"b{boat}", "INPUT", "-i", "eth0", "-j", "DROP")
        self.rule(key, GROUND, "INPUT", "-s", self.hosts.address[f"b{boat}"], "-j", "DROP")
        return key

    def loss(self, boat: int, p: float) -> str:
        """Random loss p of the boat's bus traffic, both ways, dropped on each receiving side."""
        key = f"loss{boat}"
        stat = ("-m", "statistic", "--mode", "random", "--probability", f"{p:g}", "-j", "DROP")
        self.rule(key, f"b{boat}", "INPUT", "-i", "eth0", *stat)
        self.rule(key, GROUND, "INPUT", "-s", self.hosts.address[f"b{boat}"], *stat)
        return key

    def cut_autopilot(self, boat: int) -> str:
        """The boat's autopilot link cut: everything on its point-to-point link dropped at both ends."""
        key = f"cut{boat}"
        self.rule(key, f"b{boat}", "INPUT", "-i", "ap0", "-j", "DROP")
        self.rule(key, WATER, "INPUT", "-i", self.link_of[boat], "-j", "DROP")
        return key

    def start_rogue(self, boat: int, seconds: float) -> None:
        """Boat's own credentials publishing NaN and absurd states for ``seconds`` of fleet time (``rogue.py``)."""
        self.procs.start(f"rogue{boat}", self.hosts.argv(f"b{boat}", [PY, str(HERE / "rogue.py"), str(self.fleet_file),
                                                                      str(boat), f"{seconds:g}"]))

    def end_rogue(self, boat: int) -> None:
        """Wait for the rogue publisher to finish (it stops on fleet time) and forget it; RuntimeError if it failed."""
        p = self.procs.procs.pop(f"rogue{boat}")
        if p.wait(60) != 0:
            raise RuntimeError(f"the rogue publisher failed:\n{self.logs_tail([f'rogue{boat}'])}")

    # ---- teardown -------------------------------------------------------------------------------------
    def stop(self) -> None:
        """Every process (daemons first: they go neutral), then every namespace; safe to call twice."""
        if self._stopped:
            return
        self._stopped = True
        try:
            daemons = [f"boat{b}" for b in self.real]
            self.procs.stop([n for n in daemons + ["leader"] if n in self.procs.procs])
            self.procs.stop()
        finally:
            self.hosts.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tests/hosts/netns_fleet.py",
                                 description="Run seed-6 with every boat, the water and the ground in its own network "
                                             "namespace (root), print the boats' statuses, tear everything down.")
    ap.add_argument("--out", type=Path, default=Path("hosts-run"), help="run folder (default hosts-run)")
    ap.add_argument("--speedup", type=float, default=2.0, help="the SITL's real-time factor (default 2)")
    ap.add_argument("--seconds", type=float, default=40.0, help="simulated seconds after the start (default 40)")
    args = ap.parse_args(argv)
    if not (0.1 <= args.speedup <= 10 and math.isfinite(args.speedup)):
        ap.error(f"--speedup must be in [0.1, 10], got {args.speedup:g}")
    if not (0 < args.seconds <= 3600):
        ap.error(f"--seconds must be in (0, 3600], got {args.seconds:g}")
    why = netns.unavailable()
    if why:
        print(f"netns_fleet: cannot run here: {why}", file=sys.stderr)
        return 2
    fleet = HostsFleet(args.out, speedup=args.speedup)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        fleet.start()
        print(f"netns_fleet: every daemon running on its host (namespaces {fleet.hosts.prefix}-*)", flush=True)
        fleet.wait_sim(fleet.warmup + args.seconds)
        for b in fleet.real:
            d = fleet.latest(b)
            errs = ", ".join("nan" if e is None else f"{e:+.3f}" for e in d["errors"])
            print(f"  boat {b}: {d['mode']} failsafe {d['failsafe']} errors [{errs}] ticks {d['ticks']}")
        return 0
    except KeyboardInterrupt:
        print("netns_fleet: interrupted", file=sys.stderr)
        return 130
    finally:
        fleet.stop()
        print(f"netns_fleet: stopped; logs in {args.out}/logs", flush=True)


if __name__ == "__main__":
    sys.exit(main())
