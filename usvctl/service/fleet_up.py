"""``usvctl fleet up``: a whole fleet as local processes, the way it runs on the water.

One ``usv-sitl`` for the fleet's real boats, one ``usvctl run`` daemon per boat, one ``usvctl leader`` for the
virtual leaders, Zenoh peers on 127.0.0.1 (multicast scouting off, explicit endpoints), all on the SITL's
clock. It rewrites the fleet's endpoints onto free loopback ports (so that it never collides with a
SITL or fleet already running), runs the schedule for the fleet's duration, shows progress, stops every
process (SIGTERM, then SIGKILL after a grace period; also on Ctrl-C), and judges the run from the SITL's
trace: the same trace.csv, metrics.json and figures as ``usvctl sim``.

A daemon that dies is a boat whose companion computer died: the fleet flies on (as on the water), fleet up
says so on stderr (boat, fleet time, exit status or signal) and in the run's ``fleet.json``
(``usvctl.service.fleet_record``), and the run is judged as any other. The SITL (the water) or the virtual
leader dying ends the run, and so does a daemon that exits before the schedule's t = 0 (it could not start:
a refused fleet file, a port): everything is stopped, with an error, status 1. ``faults`` (``--fault``,
``usvctl.service.faults``) kill or freeze chosen daemons at chosen fleet times; frozen ones are thawed
(SIGCONT) when the fleet is stopped, so that they too leave through SIGTERM.

CPU: on the water every daemon has a computer of its own and the physics never waits. Here they share
the machine, so the daemons run at nice DAEMON_NICE: the SITL (the water and the autopilots) and the
virtual leader are served first, and a daemon that gets too little CPU shows it in its own tick count,
which ``fleet up`` reports with the SITL's lag behind the wall clock (``realtime`` in metrics.json).

Time: the SITL's t = 0 is fleet time ``epoch``; the schedule's t = 0 (``start``) is ``warmup`` simulated
seconds later, time for the daemons to connect, or the file's ``sim.warmup_s`` if that is longer (as
``usvctl sim`` flies it: in a current the daemons' estimators need it to find the water before the
formation is judged). Before it the boats already fly the starting shape.
"""

from __future__ import annotations

import copy
import math
import os
import random
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import yaml

from usvctl.config import Scenario, load_scenario
from usvctl.config.scenario import start_earlier
from usvctl.service.faults import SIGNALS, Fault, FaultPlan, check_faults
from usvctl.service.fleet_record import FleetRecord, exit_text, read_contacts
from usvctl.service.fleet_secure import secure_fleet, wait_for_router
from usvctl.service.signals import stop_on_signals

GRACE_S = 5.0
WARMUP_WALL_S = 4.0          # wall seconds for the daemons to connect before the schedule's t = 0, at least
START_WALL_S_PER_DAEMON = 0.6  # a daemon needs about a CPU second to start (imports); n of them on 2 cores
REALTIME_SLACK_S = 0.25      # "real time held": the SITL's clock never fell further behind the wall clock
TICK_RATIO_HELD = 0.95       # ... and every daemon ran at least this share of its control ticks
DAEMON_NICE = 5              # the daemons yield the CPU to the SITL (see fleet_up's docstring)
TRACE_HZ = 10.0              # rows of the SITL's trace per simulated second (the judge needs no more)
VIEW_START_S = 15.0          # wall seconds for `fleet up --view`'s live view to say where it serves


def warmup_wall_s(n_daemons: int) -> float:
    """Wall seconds between the SITL's start and the schedule's t = 0: time for every daemon to start."""
    return max(WARMUP_WALL_S, START_WALL_S_PER_DAEMON * n_daemons)


class RealTimeWatch:
    """Did the fleet run in real time once the schedule began? Two views of it.

    - The simulator: lag(t) = (wall - wall0) - (sim - sim0) / speedup from the first SITL sample at or after
      the schedule's t = 0; ``max_lag_s`` > 0 means the SITL (starved of CPU) ran slow, ``max_lead_s``
      that it caught up. Held if ``max_lag_s`` <= REALTIME_SLACK_S.
    - The daemons: ticks run / ticks due between a boat's first status after t = 0 and its last (status
      documents carry ``ticks`` and fleet ``time``). A daemon that cannot keep up ticks on the newest
      telemetry and skips the rest. Held if every ratio >= TICK_RATIO_HELD.
    """

    def __init__(self, speedup: float, from_sim_s: float, from_fleet_s: float, rate_hz: float):
        self.speedup, self.from_sim_s, self.from_fleet_s, self.rate_hz = speedup, from_sim_s, from_fleet_s, rate_hz
        self.ref: tuple[float, float] | None = None
        self.max_lag_s = self.max_lead_s = 0.0
        self._ticks: dict[int, list[tuple[float, int]]] = {}   # boat -> [first, last] (fleet time, ticks)

    def sample(self, sim_s: float, wall_s: float) -> None:
        if sim_s < self.from_sim_s:
            return
        if self.ref is None:
            self.ref = (wall_s, sim_s)
            return
        lag = (wall_s - self.ref[0]) - (sim_s - self.ref[1]) / self.speedup
        self.max_lag_s = max(self.max_lag_s, lag)
        self.max_lead_s = max(self.max_lead_s, -lag)

    def status(self, boat: int, doc: dict) -> None:
        t, ticks = doc.get("time"), doc.get("ticks")
        if not isinstance(t, (int, float)) or not isinstance(ticks, int) or not math.isfinite(t) \
                or t < self.from_fleet_s or doc.get("mode") != "running":
            return
        seen = self._ticks.setdefault(boat, [(t, ticks)])
        seen[1:] = [(t, ticks)]

    def tick_ratios(self) -> dict[int, float]:
        spans = {b: (v[0], v[-1]) for b, v in self._ticks.items()}
        return {b: (t1[1] - t0[1]) / ((t1[0] - t0[0]) * self.rate_hz)
                for b, (t0, t1) in spans.items() if t1[0] - t0[0] >= 5.0}

    def summary(self, daemons: list[int], excused: set[int] = frozenset()) -> dict:
        """``excused``: daemons killed, frozen or dead during the run, reported but not held to the tick ratio."""
        ratios = self.tick_ratios()
        judged = {b: r for b, r in ratios.items() if b not in excused}
        worst = min(judged.values()) if judged else None
        held = (self.ref is not None and self.max_lag_s <= REALTIME_SLACK_S
                and set(ratios) | set(excused) >= set(daemons) and (worst is None or worst >= TICK_RATIO_HELD))
        return {"speedup": self.speedup, "sitl_max_lag_s": round(self.max_lag_s, 3),
                "sitl_max_lead_s": round(self.max_lead_s, 3), "sitl_slack_s": REALTIME_SLACK_S,
                "daemon_tick_ratio": {str(b): round(r, 4) for b, r in sorted(ratios.items())},
                "daemon_tick_ratio_min": None if worst is None else round(worst, 4),
                "daemon_tick_ratio_held": TICK_RATIO_HELD, "held": bool(held),
                **({"daemons_excused": sorted(excused)} if excused else {})}


def free_ports(n: int) -> list[int]:
    """n distinct free TCP/UDP ports on 127.0.0.1 (bound then released)."""
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


def free_sitl_base(n_boats: int) -> int:
    """A base port with base + 10 k (k < n_boats) and base + 9 (lockstep control) free."""
    stride = 10 * max(n_boats, 1) + 10
    first = random.randrange(20000, 50000, 10)  # a random range: concurrent runs rarely try the same ports
    for base in list(range(first, 60000, stride)) + list(range(20000, first, stride)):
        try:
            held = []
            for p in [base + 10 * k for k in range(n_boats)] + [base + 9]:
                s = socket.socket()
                s.bind(("127.0.0.1", p))
                held.append(s)
            for s in held:
                s.close()
            return base
        except OSError:
            for s in held:
                s.close()
    raise RuntimeError("no free port range for the SITL")


def local_fleet(sc: Scenario, epoch: float, start: float, duration: float) -> tuple[dict, int, int]:
    """The fleet file rewritten for loopback: (document, SITL base port, (clock, monitor) UDP ports)."""
    doc = copy.deepcopy(sc.raw)
    start_earlier(sc, doc, start - epoch)
    real = [b for b in doc["boats"] if b["law"] != "virtual"]
    base = free_sitl_base(len(real))
    zports = free_ports(len(doc["boats"]) + 2)
    clock_port, monitor_port = zports[-2:]
    endpoint = {b["id"]: f"tcp/127.0.0.1:{p}" for b, p in zip(doc["boats"], zports)}
    k = 0
    for b in doc["boats"]:
        b["zenoh"] = {"listen": [endpoint[b["id"]]], "connect": [endpoint[j] for j in b.get("neighbours", [])]}
        if b["law"] != "virtual":
            b["mavlink"] = f"tcp:127.0.0.1:{base + 10 * k}"
            k += 1
    doc.setdefault("zenoh", {})["mode"] = "peer"
    doc["start"], doc["duration"] = start, duration
    doc.setdefault("fleet", doc["name"].replace(" ", "_"))
    return doc, base, (clock_port, monitor_port)


class Processes:
    """The fleet's child processes, each in its own session so a signal reaches its children too."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, name: str, argv: list[str], nice: int = 0) -> subprocess.Popen:
        """Start argv with its output in ``<log_dir>/<name>.log``; ``nice`` > 0 lowers its CPU priority."""
        log = open(self.log_dir / f"{name}.log", "w")
        p = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True, preexec_fn=(lambda: os.nice(nice)) if nice else None)
        log.close()
        self.procs[name] = p
        return p

    def died(self) -> list[tuple[str, int]]:
        return [(n, p.returncode) for n, p in self.procs.items() if p.poll() is not None]

    def signal(self, name: str, sig: int) -> bool:
        """Send ``sig`` to process ``name``'s group; False if it has already exited."""
        p = self.procs[name]
        if p.poll() is not None:
            return False
        _signal_group(p, sig)
        return True

    def stop(self, names: list[str] | None = None) -> None:
        """SIGTERM (and SIGCONT, for a frozen one), wait up to GRACE_S, then SIGKILL: no process is left behind."""
        chosen = [(n, p) for n, p in self.procs.items() if names is None or n in names]
        for _, p in chosen:
            if p.poll() is None:
                _signal_group(p, signal.SIGTERM)
                _signal_group(p, signal.SIGCONT)   # a stopped process handles its SIGTERM once continued
        deadline = time.monotonic() + GRACE_S
        for _, p in chosen:
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(p, signal.SIGKILL)
                p.wait()


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)
    except ProcessLookupError:
        pass


def _start_view(procs: Processes, record: FleetRecord, py: str, fleet_file: Path, view: tuple[str, Path | None],
                logs: Path) -> None:
    """Start ``usvctl view`` on the laid-out fleet file and print its address from its readiness line (waiting
    at most VIEW_START_S; a view that does not come up is reported, and the fleet flies on)."""
    listen, token_file = view
    argv = [py, "-m", "usvctl", "view", "--fleet", str(fleet_file), "--listen", listen]
    if token_file is not None:
        argv += ["--token-file", str(token_file)]
    p = procs.start("view", argv, nice=DAEMON_NICE)      # a ground tool: the water and the boats come first
    record.started("view", p.pid, "view")
    log = logs / "view.log"
    deadline = time.monotonic() + VIEW_START_S
    while time.monotonic() < deadline and p.poll() is None:
        for line in log.read_text(errors="replace").splitlines():
            if line.startswith("usvctl view: serving") and " at http" in line:
                print(f"usvctl fleet up: live view at {line.split(' at ', 1)[1]}", flush=True)
                return
        time.sleep(0.1)
    print(f"usvctl fleet up: the live view did not come up (see {log}); the fleet flies on", file=sys.stderr)


def fleet_up(path: Path, out: Path, duration: float | None, speedup: float, figures: bool = True,
             progress: bool = True, boat_argv=None, extra: dict | None = None, faults: list[Fault] = (),
             view: tuple[str, Path | None] | None = None, secure: bool = False) -> int:
    """Run the fleet; returns 0 if every follower converged and none diverged, 1 otherwise (also when the
    SITL or the leader died: the run is not judged).

    ``boat_argv(fleet_file, boat_id)`` is the command line of the process that flies a boat (default
    ``usvctl run``; a benchmark flies another controller through the same SITL, leader and judgement),
    ``extra`` goes into metrics.json beside the run's figures, and ``faults`` are applied on fleet time
    (ValueError if one names no daemon of the fleet or falls after the run). ``view``: (listen address, token
    file or None) of a live view (``usvctl view``) served during the run; its address is printed when it is
    up, and its exit is reported without stopping the fleet (a ground tool, not a boat). ``secure``: MAVLink 2
    signing and bus identities through a router with the fleet's access control (``fleet_secure``)."""
    from usvctl.offline import report
    from usvctl.offline.evaluate import evaluate_trace
    from usvctl.config.deploy import daemon_policy
    from usvctl.service.formation_cmd import ground_config
    from usvctl.adapters.mavlink import AutopilotLink
    from usvctl.adapters.zenoh_bus import FleetLink

    sc = load_scenario(path)
    duration = duration or sc.duration
    check_faults(list(faults), {b.id: b.law for b in sc.boats}, duration)
    out.mkdir(parents=True, exist_ok=True)
    logs = out / "logs"
    logs.mkdir(exist_ok=True)
    epoch = math.floor(time.time())
    # time for the daemons to start, or the file's sim.warmup_s if longer (the estimators find the water)
    warmup = max(warmup_wall_s(sum(b.law != "virtual" for b in sc.boats)) * speedup, sc.warmup_s)
    start = epoch + warmup
    doc, base, (clock_port, monitor_port) = local_fleet(sc, epoch, start, duration)
    fleet_file = out / "fleet.resolved.yaml"
    router_argv = secure_fleet(sc, doc, out, free_ports(1)[0], fleet_file) if secure else None
    fleet_file.write_text("# written by usvctl fleet up: endpoints on free loopback ports\n"
                          + yaml.safe_dump(doc, sort_keys=False))
    procs = Processes(logs)
    record = FleetRecord(out / "fleet.json", {"fleet": doc["fleet"], "epoch": epoch, "start": start,
                                              "warmup_s": warmup, "duration_s": duration, "speedup": speedup})
    record.planned([f.as_dict() for f in faults])
    plan = FaultPlan(list(faults))
    py = sys.executable
    sitl_trace = out / "sitl-trace.csv"
    contacts_csv = out / "contacts.csv"
    end_sim = warmup + duration
    monitor = ground = None
    status = 1
    interrupted = False
    previous = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    stop_on_signals(interrupt=True)
    try:
        if router_argv is not None:   # the bus first: every member connects to it
            record.started("router", procs.start("router", router_argv).pid, "router")
            try:
                ready = wait_for_router(procs.procs["router"], logs / "router.log")
            except RuntimeError as exc:
                print(f"usvctl fleet up: error: {exc}; nothing else started", file=sys.stderr)
                record.finish("aborted", str(exc))
                return 1
            print(f"usvctl fleet up: {ready}; MAVLink signed with a key per boat ({out / 'keys'})", flush=True)
        procs.start("sitl", [py, "-m", "sitl", "--fleet", str(fleet_file), "--base-port", str(base),
                             "--epoch", str(epoch), "--speedup", str(speedup), "--trace", str(sitl_trace),
                             "--out", f"127.0.0.1:{clock_port}", "--out", f"127.0.0.1:{monitor_port}",
                             "--out-boats", "0",    # one boat's telemetry is a clock; all of them cost CPU
                             "--trace-hz", str(TRACE_HZ), "--contacts", str(contacts_csv),
                             "--underway-until-armed"])   # a daemon that starts late finds its boat in its slot
        record.started("sitl", procs.procs["sitl"].pid, "sitl")
        monitor = AutopilotLink(f"udpin:127.0.0.1:{monitor_port}")
        if any(b.law == "virtual" for b in sc.boats):
            procs.start("leader", [py, "-m", "usvctl", "leader", "--fleet", str(fleet_file), "--clock",
                                   f"mavlink:udpin:127.0.0.1:{clock_port}"])
            record.started("leader", procs.procs["leader"].pid, "leader")
        daemons = []
        boat_of = {}
        for b in sc.boats:
            if b.law != "virtual":
                name = f"boat{b.id}"
                argv = (boat_argv(fleet_file, b.id) if boat_argv is not None else
                        [py, "-m", "usvctl", "run", "--fleet", str(fleet_file), "--boat", str(b.id)])
                procs.start(name, argv, nice=DAEMON_NICE)
                record.started(name, procs.procs[name].pid, "daemon", b.id)
                daemons.append(name)
                boat_of[name] = b.id
        ground = FleetLink(ground_config(load_scenario(fleet_file)))  # asks the boats what they flew
        if view is not None:
            _start_view(procs, record, py, fleet_file, view, logs)
        bar = _bar(duration, progress)
        watch = RealTimeWatch(speedup, warmup, start, daemon_policy(sc).rate_hz)
        ground.watch_statuses()
        sim_t = 0.0
        estimates: dict[str, list] = {}    # each daemon's water estimate from its 1 Hz status (schedule time)
        dead: set[str] = set()             # daemons that died (the fleet flies on)
        while sim_t < end_sim:
            for name, rc in procs.died():
                if name in dead:
                    continue
                dead.add(name)
                record.died(name, sim_t - warmup, rc)
                if name == "view":
                    print(f"usvctl fleet up: the live view {exit_text(rc)} at t = {sim_t - warmup:.2f} s; the fleet "
                          f"flies on (see {logs / 'view.log'})", file=sys.stderr)
                    continue
                starting = sim_t < warmup and not any(f.boat == boat_of.get(name) for f in faults)
                if name not in boat_of or starting:    # the water, the leader, a daemon that could not start
                    reason = (f"{name} {exit_text(rc)} at t = {sim_t - warmup:.2f} s"
                              + (" (before the schedule began: it could not start)" if name in boat_of else ""))
                    print(f"usvctl fleet up: error: {reason}; stopping the fleet (see {logs / (name + '.log')})",
                          file=sys.stderr)
                    record.finish("aborted", reason)
                    return 1
                print(f"usvctl fleet up: boat {boat_of[name]}'s daemon {exit_text(rc)} at t = {sim_t - warmup:.2f} s "
                      f"(fleet time {start + sim_t - warmup:.2f}); the fleet flies on (see {logs / (name + '.log')})",
                      file=sys.stderr)
            for action, k, fault in plan.due(sim_t - warmup):
                _apply_fault(procs, record, k, action, fault, sim_t - warmup)
            monitor.wait_readable(0.2)
            monitor.poll()
            for boat, doc in ground.statuses():
                watch.status(boat, doc)
                if isinstance(doc.get("water"), dict) and isinstance(doc.get("time"), (int, float)):
                    estimates.setdefault(str(boat), []).append([doc["time"] - start, *doc["water"]["current"],
                                                                *doc["water"]["force"]])
            tm = monitor.tm
            if math.isfinite(tm.boot_s):
                sim_t = tm.boot_s
                watch.sample(sim_t, time.monotonic())
                bar(max(0.0, sim_t - warmup))
        flown = load_scenario(fleet_file)
        _take_flown_schedule(flown, ground.query_formation(timeout=2.0), start)
        procs.stop(daemons + ["leader"])   # daemons first: they go neutral and release their overrides
        procs.stop(["sitl", "router"])
        for name, p in procs.procs.items():
            record.stopped(name, p.returncode)
        contacts = read_contacts(contacts_csv, -warmup)
        ground.close()
        ground = None
        lost = {boat_of[n]: record.doc["processes"][n]["died_at"] for n in dead if n in boat_of}
        result = evaluate_trace(flown, sitl_trace, t_offset=-warmup, t_start=0.0, t_end=duration, lost=lost)
        excused = {f.boat for f in faults} | {boat_of[n] for n in dead}
        realtime = watch.summary([b.id for b in sc.boats if b.law != "virtual"], excused)
        doc_metrics = report.write_run(result, out, figures=figures, contacts=False, extra={
            **(extra or {}), "realtime": realtime,
            "estimates": {"columns": ["t", "current_east", "current_north", "force_east", "force_north"],
                          "boats": estimates}})
        bad = [bid for bid, m in doc_metrics["boats"].items() if int(bid) not in lost   # a dead boat is not judged
               and (m.get("diverged") or any(p["kind"] == "not_converged" for p in m.get("problems", [])))]
        print(f"{sc.name}: {duration:g} s on the SITL at x{speedup:g}; wrote {out}/")
        for bid, m in doc_metrics["boats"].items():
            if m["law"] in ("lpsi", "ll"):
                errs = ", ".join(f"{e:+.3g}" for e in m["final_errors"])
                how = "DIVERGED" if m["diverged"] else "lost" if "killed" in m.get("failsafe", {}) else "ok"
                fs = ", ".join(k for k in m.get("failsafe", {}) if k != "killed")
                print(f"  boat {bid:>3} {m['law']:<5} final errors [{errs}]  {how}{f' ({fs})' if fs else ''}")
        for name in sorted(dead, key=lambda n: boat_of[n]):
            p = record.doc["processes"][name]
            print(f"  boat {boat_of[name]:>3} daemon {exit_text(procs.procs[name].returncode)} at t = {p['died_at']:.2f} s")
        touching = ", ".join(f"boats {c['boats'][0]}-{c['boats'][1]} at t = {c['start']:.1f} s (closest "
                             f"{c['min_distance_m']:.2f} m)" for c in contacts[:5])
        print(f"  hull contacts: {len(contacts) or 'none'}{': ' + touching if contacts else ''}"
              f"{' ...' if len(contacts) > 5 else ''} (fleet.json)")
        worst = realtime["daemon_tick_ratio_min"]
        print(f"  real time {'held' if realtime['held'] else 'NOT held (the machine is overloaded)'}: the SITL's "
              f"clock fell at most {realtime['sitl_max_lag_s']:.2f} s behind the wall clock (slack "
              f"{REALTIME_SLACK_S:g} s); the slowest daemon ran "
              f"{'?' if worst is None else f'{100 * worst:.1f}'} % of its ticks (>= {100 * TICK_RATIO_HELD:g} %)")
        status = 1 if bad else 0
        record.doc["judgement"] = {"status": status, "not_converged_or_diverged": sorted(map(int, bad))}
        record.finish("judged", contacts=contacts)
    except KeyboardInterrupt:
        interrupted = True
        print("usvctl fleet up: interrupted; stopping the fleet", file=sys.stderr)
        record.finish("interrupted")
        status = 130
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])
        if monitor is not None:
            monitor.close()
        if ground is not None:
            ground.close()
        procs.stop()
        for name, p in procs.procs.items():
            record.stopped(name, p.returncode)
        record.write()
    return 130 if interrupted else status


def _apply_fault(procs: Processes, record: FleetRecord, index: int, action: str, fault: Fault, t: float) -> None:
    """Signal the boat's daemon for one action of a fault (kill, freeze, thaw); say it and record it."""
    name, sig = f"boat{fault.boat}", SIGNALS[action]
    applied = procs.signal(name, sig)
    note = "" if applied else "the daemon had already exited"
    print(f"usvctl fleet up: fault {fault.text}: {sig.name} to boat {fault.boat}'s daemon at t = {t:.2f} s"
          + ("" if applied else f" not sent: {note}"), file=sys.stderr)
    record.fault(t, index, action, sig.name, applied, note)


def _take_flown_schedule(sc: Scenario, answers: dict, start: float) -> None:
    """The schedule the daemons report (it includes `usvctl formation set` changes) replaces the file's."""
    from usvctl.config.formation_command import schedule_of

    for doc in answers.values():
        sc.formation.schedule = schedule_of(doc, start)
        sc.raw["schedule"] = [{"at": c.at, "shape": c.shape, "over": c.over, "profile": c.profile,
                               **({"assign": "auto"} if c.assign == "auto" else {})} for c in sc.formation.schedule]
        return


def _bar(total: float, enabled: bool):
    if not enabled or not sys.stderr.isatty():
        return lambda t: None
    from tqdm import tqdm
    bar = tqdm(total=round(total, 1), unit="sim s", file=sys.stderr, leave=False)

    def update(t: float) -> None:
        bar.update(max(0.0, round(min(t, total), 1) - bar.n))

    return update
