"""``usv-sitl``: command line of the simulator. Every flag and the fleet file are checked before any
socket opens; a bad one prints ``usv-sitl: error: ...`` and exits with status 2.

    usv-sitl --fleet config/sitl/fleet-3-skid.yaml --lockstep --base-port 15760
    usv-sitl --vessels 3 --home -35.363262,149.165237,584,0 --spacing 5 --out 127.0.0.1:14550
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace

from usvctl.config import signing

from sitl import injections, link
from sitl.fleet_file import CMAC_HOME, FleetError, fleet_from_flags, load_fleet, parse_home
from sitl.sim import Options, Simulator


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse already exits 2; keep one message format
        self.print_usage(sys.stderr)
        self.exit(2, f"usv-sitl: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="usv-sitl", description="MAVLink 2 simulator of N boats that behave like ArduPilot Rover.")
    src = p.add_argument_group("fleet")
    src.add_argument("--fleet", "-f", metavar="YAML", help="fleet or scenario YAML (origin, vessel, actuators, "
                                                           "boats, sitl)")
    src.add_argument("--vessels", "-n", type=int, metavar="N", help="N default boats instead of a file")
    src.add_argument("--home", metavar="LAT,LON,ALT,HDG", help="home of boat 0 and origin of the local plane; "
                     "HDG clockwise from North (default CMAC, heading 0)")
    src.add_argument("--spacing", type=float, default=5.0, metavar="M", help="metres between boats, abeam to "
                     "starboard (default 5)")
    src.add_argument("--signing-key", metavar="FILE", help="every boat boots with this MAVLink 2 signing key (64 hex "
                     "characters, mode 0600; over the fleet file's mavlink_signing key files) and then, like "
                     "ArduPilot, refuses unsigned, wrongly signed and replayed frames and signs what it sends")
    net = p.add_argument_group("network")
    net.add_argument("--bind", default="127.0.0.1", metavar="ADDR", help="address of the boats' TCP servers and "
                     "UDP --out sockets (default 127.0.0.1; 0.0.0.0 in a container)")
    net.add_argument("--base-port", type=int, default=5760, help="boat k serves TCP base+10k (default 5760)")
    net.add_argument("--out", action="append", default=[], metavar="HOST:PORT",
                     help="also send every boat's telemetry by UDP to HOST:PORT (repeatable; udp: prefix ok)")
    net.add_argument("--out-stride", type=int, default=0, metavar="S", help="boat k sends to PORT + S k")
    net.add_argument("--out-boats", metavar="K[,K...]", help="only these boats (0-based k, as in the port "
                     "scheme) send to the --out addresses (default every boat); e.g. 0 for a clock")
    tm = p.add_argument_group("time")
    tm.add_argument("--lockstep", action="store_true", help="advance only on 'step N' from the control socket")
    tm.add_argument("--control-port", type=int, metavar="PORT", help="lockstep control port (default base+9; "
                                                                     "0 = any free port)")
    tm.add_argument("--speedup", type=float, default=1.0, help="real-time factor (default 1)")
    tm.add_argument("--rate", type=float, metavar="HZ", help="autopilot and physics rate (default sitl.rate_hz or 50, "
                    "ArduPilot Rover's loop rate)")
    tm.add_argument("--duration", type=float, metavar="S", help="real time: stop after S simulated seconds")
    tm.add_argument("--underway-until-armed", action="store_true",
                    help="until its autopilot is first armed each boat keeps its initial state relative to the "
                         "fleet file's leader path (it moves and turns with it, as if towed in its slot; a fleet "
                         "without a path or a start: its initial heading and speed through the water, the current "
                         "carrying it): a fleet whose daemons start one by one starts in its shape (usvctl "
                         "fleet up uses it)")
    tm.add_argument("--epoch", type=float, metavar="UNIX_S", help="Unix time at t = 0 (default: now, or "
                                                                  "2026-01-01 in lockstep)")
    env = p.add_argument_group("environment and faults (override the file's environment: block)")
    env.add_argument("--seed", type=int)
    env.add_argument("--current", metavar="E,N", help="uniform current, m/s east and north")
    env.add_argument("--wind", metavar="SPEED,FROM_DEG[,COEFF]", help="wind force COEFF*SPEED^2 N from FROM_DEG")
    env.add_argument("--noise-pos", type=float, metavar="M", help="position noise, 1 sigma [m]")
    env.add_argument("--noise-heading", type=float, metavar="DEG", help="heading noise, 1 sigma [deg]")
    env.add_argument("--latency", type=float, metavar="S", help="telemetry latency [s]")
    env.add_argument("--loss", type=float, metavar="P", help="probability of losing an outgoing frame")
    env.add_argument("--thruster-tau", type=float, metavar="S", help="first-order thruster lag [s]")
    env.add_argument("--hull-radius", type=float, metavar="M", help="hull contact when two boats' centres are "
                     "closer than 2 M (default: the file's safety.hull_radius, else 0.75); counted, announced "
                     "by STATUSTEXT from both boats, logged, and written to the contacts CSV (--contacts)")
    env.add_argument("--inject", action="append", default=[], metavar="KIND:BOAT@T+D:VALUES",
                     help="a sensor fault of boat BOAT (fleet file id) from simulated time T s for D s "
                          "(repeatable): gps-glitch:BOAT@T+D:E,N reports the position E, N metres off; "
                          "clock-step:BOAT@T+D:S reports GPS time S seconds off (sitl/injections.py)")
    rec = p.add_argument_group("recording")
    rec.add_argument("--tlog", metavar="DIR", help="write DIR/vessel<sysid>.tlog per boat: the frames it sent and those it took")
    rec.add_argument("--trace", metavar="CSV", help="write the truth trace (usvctl sim format)")
    rec.add_argument("--contacts", metavar="CSV", help="write the hull contacts (start_s, boat_a, boat_b, "
                     "min_distance_m, min_at_s, end_s) here; default with --trace: <trace>.contacts.csv")
    rec.add_argument("--trace-every", type=int, default=1, metavar="K", help="one trace row every K ticks")
    rec.add_argument("--trace-hz", type=float, metavar="HZ", help="trace rows per simulated second instead "
                     "(rounded to whole ticks of the physics rate)")
    rec.add_argument("--status-interval", type=float, default=5.0, metavar="S",
                     help="status line on stderr every S wall seconds (0 = only at exit)")
    return p


def _floats(text: str, n_min: int, n_max: int, flag: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise FleetError(f"{flag}: not numbers: {text!r}") from None
    if not n_min <= len(vals) <= n_max or not all(math.isfinite(v) for v in vals):
        raise FleetError(f"{flag}: expected {n_min}..{n_max} finite comma-separated numbers, got {text!r}")
    return vals


def _hostport(text: str) -> tuple[str, int]:
    t = text[4:] if text.startswith("udp:") else text
    host, sep, port = t.rpartition(":")
    if not sep or not host:
        raise FleetError(f"--out: expected HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise FleetError(f"--out: bad port in {text!r}") from None
    if not 1 <= p <= 65535:
        raise FleetError(f"--out: port out of range in {text!r}")
    return host, p


def _check_range(value, lo, hi, flag):
    if value is not None and not (math.isfinite(value) and lo <= value <= hi):
        raise FleetError(f"{flag}: must be in [{lo:g}, {hi:g}], got {value!r}")


def configure(args: argparse.Namespace) -> tuple:
    """(FleetSpec, Options) from parsed flags; FleetError for anything wrong."""
    if args.fleet and (args.vessels is not None or args.home):
        raise FleetError("give either --fleet or --vessels/--home, not both")
    if args.fleet:
        fleet = load_fleet(args.fleet)
    else:
        home = parse_home(args.home) if args.home else (*CMAC_HOME, 0.0)
        fleet = fleet_from_flags(1 if args.vessels is None else args.vessels, home, args.spacing)
    if args.signing_key:
        try:
            key = signing.read_key(args.signing_key)
        except signing.KeyFileError as err:
            raise FleetError(f"--signing-key: {err}") from None
        for b in fleet.boats:
            b.signing_key = key
    s = fleet.settings
    _check_range(args.rate, 1.0, 2000.0, "--rate")
    _check_range(args.speedup, 1e-3, 1e4, "--speedup")
    _check_range(args.noise_pos, 0.0, 1000.0, "--noise-pos")
    _check_range(args.noise_heading, 0.0, 180.0, "--noise-heading")
    _check_range(args.latency, 0.0, 10.0, "--latency")
    _check_range(args.loss, 0.0, 1.0, "--loss")
    _check_range(args.thruster_tau, 0.0, 10.0, "--thruster-tau")
    _check_range(args.hull_radius, 0.05, 100.0, "--hull-radius")
    _check_range(args.duration, 0.0, 1e9, "--duration")
    _check_range(args.status_interval, 0.0, 1e6, "--status-interval")
    if args.trace_every < 1:
        raise FleetError(f"--trace-every: must be >= 1, got {args.trace_every}")
    _check_range(args.trace_hz, 1e-3, 1e6, "--trace-hz")
    env, water = s.env, s.env.water
    if args.seed is not None:
        if args.seed < 0:
            raise FleetError("--seed: must be >= 0")
        env = replace(env, seed=args.seed)
    if args.rate is not None:
        s.rate_hz = args.rate
    if args.current:
        water = replace(water, current_en=tuple(_floats(args.current, 2, 2, "--current")))
    if args.wind:
        w = _floats(args.wind, 2, 3, "--wind")
        if w[0] < 0 or (len(w) == 3 and w[2] < 0):
            raise FleetError("--wind: speed and coeff must be >= 0")
        water = replace(water, wind_speed=w[0], wind_from_deg=w[1], wind_coeff=w[2] if len(w) == 3 else water.wind_coeff)
    overrides = {field: getattr(args, attr) for attr, field in (
        ("noise_pos", "noise_position_m"), ("noise_heading", "noise_heading_deg"), ("latency", "latency_s"),
        ("loss", "loss"), ("thruster_tau", "thruster_tau_s")) if getattr(args, attr) is not None}
    s.env = replace(env, water=water, **overrides)
    n = len(fleet.boats)
    if not 1 <= args.base_port or args.base_port + 10 * (n - 1) + 9 > 65535:
        raise FleetError(f"--base-port: {args.base_port} + 10 x {n - 1} boats does not fit below 65536")
    if args.control_port is not None and not 0 <= args.control_port <= 65535:
        raise FleetError(f"--control-port: out of range: {args.control_port}")
    if args.control_port is not None and not args.lockstep:
        raise FleetError("--control-port needs --lockstep")
    outs = [_hostport(o) for o in args.out]
    if args.out_stride < 0 or any(p + args.out_stride * (n - 1) > 65535 for _, p in outs):
        raise FleetError("--out-stride: the ports of the last boat do not fit below 65536")
    out_boats = None
    if args.out_boats is not None:
        try:
            out_boats = tuple(sorted({int(k) for k in args.out_boats.split(",")}))
        except ValueError:
            raise FleetError(f"--out-boats: not a comma-separated list of boat numbers: {args.out_boats!r}") from None
        bad = [k for k in out_boats if not 0 <= k < n]
        if bad:
            raise FleetError(f"--out-boats: boat {bad[0]} does not exist (boats are 0..{n - 1})")
    try:
        injected = [injections.parse(spec) for spec in args.inject]
        injections.Injections(injected, [b.id for b in fleet.boats])
    except ValueError as err:
        raise FleetError(str(err)) from None
    trace_every = args.trace_every if args.trace_hz is None else max(1, round(s.rate_hz / args.trace_hz))
    opts = Options(base_port=args.base_port, outs=outs, out_stride=args.out_stride, out_boats=out_boats,
                   lockstep=args.lockstep,
                   control_port=args.control_port, speedup=args.speedup, epoch_s=args.epoch, tlog_dir=args.tlog,
                   trace_path=args.trace, trace_every=trace_every, status_interval=args.status_interval,
                   duration=args.duration, hull_radius=args.hull_radius, contacts_path=args.contacts,
                   underway_until_armed=args.underway_until_armed, injections=injected)
    return fleet, opts


_NEGATIVE_VALUE_FLAGS = ("--home", "--current", "--wind")


def _join_negative_values(argv: list[str]) -> list[str]:
    """``--home -35.36,149.16,584,0`` as ``--home=-35.36,...``: argparse would take the value for a flag."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in _NEGATIVE_VALUE_FLAGS and i + 1 < len(argv) and len(argv[i + 1]) > 1 \
                and argv[i + 1][0] == "-" and (argv[i + 1][1].isdigit() or argv[i + 1][1] == "."):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_values(sys.argv[1:] if argv is None else list(argv)))
    try:
        fleet, opts = configure(args)
        link.BIND = args.bind
        sim = Simulator(fleet, opts)
    except FleetError as err:
        print(f"usv-sitl: error: {err}", file=sys.stderr)
        return 2
    # a recording that cannot be written is the caller's mistake (2); ports taken are the machine's state (1)
    for step, what, status in ((sim.open_records, "cannot write the recording", 2),
                               (sim.open_sockets, "cannot open the sockets", 1)):
        try:
            step()
        except OSError as err:
            sim.close()
            print(f"usv-sitl: error: {what}: {err}", file=sys.stderr)
            return status
    print(sim.ready_line(), flush=True)
    return sim.run()
