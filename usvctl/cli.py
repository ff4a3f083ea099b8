"""The ``usvctl`` command line (argparse): ``sim`` and ``check`` on scenario files, the services, ``identify``.

Exit status: 0 success, 1 ``check`` predicts a failure, 2 bad command line or configuration.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from usvctl.config import ConfigError, load_scenario

EPILOG = """examples:
  usvctl sim config/scenarios/seed-4.3a-rect-to-triangle.yaml --out runs/4.3a
  usvctl check config/scenarios/seed-4.3b-triangle-to-rect.yaml
  usvctl check config/fleets/seed-6.yaml --sweep current=0:0.6,wind=0:10:3 --out runs/envelope
  usvctl identify runs/4.3a/trace.csv --boat 3 --from 10 --out boat3.yaml
  usvctl identify --drive --fleet config/fleets/seed-6.yaml --boat 2 --box 40 --out runs/ident2
  usvctl keys signing --fleet config/fleets/seed-6.yaml --out /etc/usvctl/keys
  usvctl view --fleet config/fleets/seed-6.yaml
"""


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="usvctl", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
        description="Formation control for fleets of unmanned surface vessels: the l-psi and l-l laws of "
                    "Fahimi (2005) on seed Eq. 1 boats.")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("sim", help="simulate a scenario offline (whole fleet in one process, deterministic)",
                         description="Simulate a scenario offline and write trace.csv, metrics.json, the "
                                     "resolved configuration and seed-style PNG figures into --out.")
    sim.add_argument("scenario", type=Path, help="scenario YAML (see config/scenarios/)")
    sim.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    sim.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sim.add_argument("--evaluation", choices=("zoh", "continuous"),
                     help="controller at its own rate with zero-order hold (default, as on a boat) or "
                          "evaluated continuously inside the integrator (for proofs)")
    sim.add_argument("--duration", type=_positive, help="override the scenario's duration [s]")
    sim.add_argument("--quiet", action="store_true", help="no progress bar and no summary")

    check = sub.add_parser("check", help="predict whether a planned maneuver keeps every boat's heading, sway "
                                         "and actuators sound",
                           description="Run the maneuver offline and judge each boat's zero dynamics (heading, "
                                       "sway), convergence and actuator use. Exit status 1 on a predicted "
                                       "failure, naming the boat, the time and the reason.")
    check.add_argument("scenario", type=Path, help="scenario YAML")
    check.add_argument("--duration", type=_positive, help="override the scenario's duration [s]")
    check.add_argument("--sweep", metavar="AXES",
                       help="fly the maneuver on a grid and print its envelope: comma-separated NAME=LO:HI[:N] "
                            "or NAME=VALUE, NAME one of current (m/s), current_to (deg, compass, where it flows), "
                            "wind (m/s), wind_from (deg, compass), speed (m/s, the leaders' paths), offset (m, "
                            "each follower's start from its slot); e.g. current=0:0.6,wind=0:10,speed=0.5:3. "
                            "Every combination is one check; exit status 1 if any point predicts a failure")
    check.add_argument("--steps", type=int, help="values per LO:HI axis without its own :N (default 4)")
    check.add_argument("--jobs", type=int, help="processes for --sweep (default: one per core)")
    check.add_argument("--out", type=Path, help="with --sweep: write sweep.csv and envelope.png into this folder")
    check.set_defaults(parser=check)

    run = sub.add_parser("run", help="the per-boat daemon: autopilot over MAVLink, neighbours over Zenoh",
                         description="Fly one boat of a fleet: read its state from its autopilot (pymavlink), "
                                     "its neighbours' from Zenoh, run the law the formation assigns to it and "
                                     "command the thrusters by RC override. A follower waits (status: waiting) "
                                     "until its neighbours are heard before it takes and arms its boat "
                                     "(daemon: wait_for_neighbours_s, default 30 s). Stops cleanly on SIGTERM / Ctrl-C "
                                     "(neutral, overrides released, disarmed if the fleet says so).")
    run.add_argument("--fleet", type=Path, required=True, help="fleet YAML (a scenario with fleet, start, zenoh, "
                                                                "daemon and per-boat mavlink sections)")
    run.add_argument("--boat", type=int, required=True, help="this boat's id in the fleet file")
    run.add_argument("--mavlink", help="autopilot URL (tcp:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT, "
                                       "/dev/ttyACM0); default: the boat's `mavlink:`")
    _service_flags(run)

    leader = sub.add_parser("leader", help="publish the fleet's virtual leaders on the bus",
                            description="Run the fleet file's virtual leaders: each on its path, heading tangent, "
                                        "published on the bus like a boat at the daemon rate.")
    leader.add_argument("--fleet", type=Path, required=True, help="fleet YAML")
    leader.add_argument("--boat", type=int, action="append", help="only this virtual boat (repeatable)")
    leader.add_argument("--clock", default="system",
                        help="fleet time source: 'system' (Unix time) or 'mavlink:URL' (an autopilot's SYSTEM_TIME, "
                             "e.g. a SITL's --out stream: mavlink:udpin:127.0.0.1:14550)")
    _service_flags(leader)

    relay = sub.add_parser("relay", help="put a MAVLink vehicle that is not ours on the bus as a neighbour, or a lost "
                                         "boat's hull as an obstacle",
                           description="Publish any GLOBAL_POSITION_INT source (a crewed boat with an autopilot, "
                                       "a buoy, a vehicle of another fleet) as the fleet file's virtual boat BOAT, "
                                       "so the formation can follow it (as ArduPilot's Follow mode does). With --hull, "
                                       "publish a real boat of the fleet whose daemon is lost, from its autopilot's "
                                       "telemetry wherever it still arrives (a ground station, another radio), as an "
                                       "obstacle only: every safety layer keeps clear of where the hull really is, "
                                       "and no follower takes the drifting boat back as a neighbour.")
    relay.add_argument("--fleet", type=Path, required=True, help="fleet YAML")
    relay.add_argument("--boat", type=int, required=True, help="the fleet file's virtual boat it stands for")
    relay.add_argument("--mavlink", required=True, help="where the vehicle's MAVLink arrives (udpin:0.0.0.0:14560, "
                                                        "tcp:HOST:PORT, a serial device)")
    relay.add_argument("--sysid", type=int, help="the vehicle's MAVLink sysid (default: the first reporting a position)")
    relay.add_argument("--hull", action="store_true",
                       help="BOAT is a real boat whose daemon is lost: publish its hull for the safety layers only")
    relay.add_argument("--connect", action="append", metavar="EP",
                       help="Zenoh endpoint(s) to reach the fleet from here (e.g. tcp/10.0.0.2:7447; repeatable), "
                            "instead of the boat's own zenoh: section (which suits a relay on the boat's host)")
    _log_flag(relay)

    form = sub.add_parser("formation", help="change the fleet's shape at a common time, or show what the boats fly",
                          description="Publish a shape change that every daemon applies with the same smooth "
                                      "transition at the same fleet time (`set`), or query the daemons' current "
                                      "formation (`show`).")
    form.add_argument("--fleet", type=Path, help="fleet YAML (its zenoh endpoints are used); needed by set and show")
    form.add_argument("--start", type=float, help="fleet time of the schedule's t = 0 (default: the file's start)")
    form_sub = form.add_subparsers(dest="formation_command", required=True, metavar="ACTION")
    fset = form_sub.add_parser("set", help="change to SHAPE")
    fset.add_argument("shape", help="a shape named in the fleet file")
    fset.add_argument("--at", type=float, help="schedule time [s after start] of the change; default: in 3 s")
    fset.add_argument("--over", default="auto", type=_over,
                      help="transition time [s] or 'auto' (default: from the leader's speed)")
    fset.add_argument("--profile", default="slots", choices=("slots", "values", "step"), help="transition profile")
    fset.add_argument("--assign", default="keep", choices=("keep", "auto"),
                      help="keep: every boat keeps its role (default); auto: usvctl chooses which boat takes which "
                           "place (least total travel, no crossing, the fleet's separation kept; refused otherwise)")
    fshow = form_sub.add_parser("show", help="print the fleet file's shapes (slots and numbers) and each daemon's "
                                             "formation schedule")
    fshow.add_argument("--local", action="store_true", help="only the fleet file's shapes: ask no daemon")
    fshow.add_argument("--shape", help="only this shape")
    fplan = form_sub.add_parser(
        "plan", help="choose each boat's law and neighbours for the file's shapes, check the maneuver, write the file",
        description="Plan the fleet's tree for its shapes (slots, templates, or the numbers under the file's tree): "
                    "every follower within --max-depth links of a leader, l-l pairs well away from collinear in "
                    "every shape and during every scheduled change, l-psi only to a leader; run usvctl check on "
                    "the planned maneuver and write the fleet file with a comment on each choice, its shapes as "
                    "slots. From nothing: --boats N --shapes vee,diamond --spacing S (a virtual leader East at "
                    "1 m/s, one template shape per kind, flown in turn). Exit status 1 if the check predicts a "
                    "failure (the file is written all the same).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  usvctl formation plan config/fleets/seed-6.yaml --out seed-6.planned.yaml\n"
               "  usvctl formation plan --boats 10 --shapes vee,diamond --spacing 5 --out vee-diamond-10.yaml\n"
               "template kinds: line_abreast, column, vee, echelon, diamond, grid, circle (usvctl/core/templates.py)")
    fplan.add_argument("plan_fleet", nargs="?", type=Path, metavar="FLEET.yaml",
                       help="the fleet or scenario file to plan (followers may omit law and neighbours)")
    fplan.add_argument("--out", type=Path, help="write the planned file here (default: to stdout)")
    fplan.add_argument("--boats", type=int, metavar="N", help="from nothing: N boats, boat 1 the virtual leader")
    fplan.add_argument("--shapes", metavar="KIND,KIND", help="from nothing: template kinds, flown in this order")
    fplan.add_argument("--spacing", type=_positive, default=5.0, help="from nothing: the templates' spacing [m] (5)")
    fplan.add_argument("--max-depth", type=int, default=2, help="links from any follower to a leader (default 2)")
    fplan.add_argument("--no-check", action="store_true", help="plan and write without running usvctl check")
    form.set_defaults(parser=form)

    router = sub.add_parser("router", help="a Zenoh router for fleets whose members run in client mode",
                            description="Run a Zenoh router (instead of zenohd) for a fleet whose boats and ground "
                                        "tools connect in client mode: the fleet file's TLS, user/password and lease, "
                                        "the listen endpoints given. Stops on SIGTERM / Ctrl-C.")
    router.add_argument("--fleet", type=Path, help="fleet YAML whose `zenoh:` section (tls, auth, lease) is used")
    router.add_argument("--name", help="fleet name (default: the fleet file's `fleet:`)")
    router.add_argument("--listen", action="append", default=[], required=True,
                        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    router.add_argument("--credentials", type=Path, metavar="DIR",
                        help="the folder of `usvctl keys bus` (default: the fleet file's zenoh.auth.credentials_dir): "
                             "authenticate the members with its bus-users.txt and enforce the fleet's access control")
    router.add_argument("--no-acl", action="store_true",
                        help="authenticate but do not enforce the fleet's access control (any member may publish "
                             "anything)")

    ev = sub.add_parser("evaluate", help="judge a networked run from a SITL or field trace.csv",
                        description="Compute metrics.json, trace.csv and figures from the trace of a real run "
                                    "(the SITL's --trace) as `usvctl sim` would for the same fleet file, over the "
                                    "maneuver's span. Exit status 1 if a follower did not converge within the "
                                    "fleet's tolerance or diverged.")
    ev.add_argument("fleet", type=Path, help="the fleet YAML the run used")
    ev.add_argument("--trace", type=Path, required=True, help="trace.csv of the run (time: SITL seconds)")
    ev.add_argument("--epoch", type=float, required=True, help="fleet (Unix) time of the trace's t = 0 (the SITL's --epoch)")
    ev.add_argument("--start", type=float, help="fleet time of the schedule's t = 0 (default: the file's start)")
    ev.add_argument("--out", type=Path, required=True, help="output folder")
    ev.add_argument("--no-figures", action="store_true", help="skip the PNG figures")

    ident = sub.add_parser(
        "identify", help="estimate one boat's seed Eq. 1 parameters (m11 .. d33) from a trace.csv, an ArduPilot "
                         "tlog, or a maneuver it flies itself (--drive)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fit seed Eq. 1 (m11 u' = F + m22 v r - d11 u, m22 v' = -m11 u r - d22 v, "
                    "m33 r' = T - (m22 - m11) u v - d33 r) to one boat by linear least squares on the equations\n"
                    "integrated over 4 s windows (no differentiated velocities), print each parameter with its 95 %\n"
                    "interval and the problems found, and write the estimates as a fleet file's vessel: block.\n\n"
                    "Three sources:\n"
                    "  TRACE.csv --boat K              a trace.csv (usvctl sim's, usv-sitl --trace's, identify's own)\n"
                    "  --tlog FILE --fleet F --boat K  an ArduPilot tlog: GLOBAL_POSITION_INT, ATTITUDE and\n"
                    "                                  SERVO_OUTPUT_RAW; the PWM becomes F, T through the fleet file's\n"
                    "                                  mixer and thrust curve (servo ranges from the log's PARAM_VALUE)\n"
                    "  --drive --fleet F --boat K      FLY THE BOAT: see below\n\n"
                    "--drive MOVES THE REAL BOAT. It connects to boat K's autopilot (the fleet file's mavlink URL\n"
                    "and signing key), reads its output settings (refusing one the daemon would refuse), puts it in\n"
                    "MANUAL, ARMS it and drives it with RC overrides for --duration seconds: speed steps (surge\n"
                    "force for 0.5-2 m/s on the file's d11) and a zig-zag (yaw torque reversed at +-25 deg of the\n"
                    "course), turning back towards the start before the edge of the --box around the start\n"
                    "position. If the boat ever leaves the box it stops at once. At the end, on an error or Ctrl-C:\n"
                    "neutral, overrides released, DISARMED. It records trace.csv into --out and identifies from it,\n"
                    "the thruster lag too (actuators: lag_s). Run no daemon for that boat at the same time, and\n"
                    "clear the box of water first. SIGTERM acts as Ctrl-C (exit status 130).",
        epilog="assumptions: u, v are velocities through the water (ground velocity less the fleet file's "
               "environment.current; in still water ground = water; a trace.csv must already hold them), F and "
               "T are the forces really applied (they fix the scale: from PWM and a thrust curve, the masses and "
               "the thrust gain are known only up to a common factor, so the gain is not identified), the hull follows "
               "Eq. 1 (linear damping, no wind), and the run excites it (a straight line at constant thrust is "
               "reported as a problem). The intervals assume white residuals and are optimistic otherwise. "
               "Exit status: 0 no problem, 1 estimates written with problems, 2 bad input or the drive failed.")
    ident.add_argument("trace", type=Path, nargs="?", metavar="TRACE.csv",
                       help="trace.csv (columns t, then x_K .. T_K per boat K)")
    ident.add_argument("--boat", type=int, required=True, metavar="K", help="the boat id K")
    ident.add_argument("--fleet", type=Path, metavar="F", help="fleet YAML (with --tlog and --drive)")
    ident.add_argument("--tlog", type=Path, metavar="FILE", help="identify from this ArduPilot tlog")
    ident.add_argument("--drive", action="store_true", help="fly the excitation maneuver on the boat (see above)")
    ident.add_argument("--box", type=_positive, metavar="M", help="--drive: half-size of the square of water "
                                                                 "around the start it stays in [m] (default 60, at least 38)")
    ident.add_argument("--duration", type=_positive, metavar="S", help="--drive: seconds of maneuver (default "
                                                                      "300, autopilot time)")
    ident.add_argument("--rate", type=_positive, metavar="HZ", help="--drive: telemetry and command rate "
                                                                   "(default 50)")
    ident.add_argument("--mavlink", metavar="URL", help="--drive: the autopilot's URL instead of the fleet file's")
    ident.add_argument("--no-lag", action="store_true", help="--drive, --tlog: do not search a thruster lag")
    ident.add_argument("--from", dest="t_from", type=float, metavar="S", help="TRACE.csv: start of the span used [s]")
    ident.add_argument("--to", dest="t_to", type=float, metavar="S", help="TRACE.csv: end of the span used [s]")
    ident.add_argument("--out", type=Path, metavar="PATH", help="TRACE.csv: the vessel: YAML file (default: stdout); "
                                                                "--drive, --tlog: a folder for trace.csv and "
                                                                "vessel.yaml (--drive: required)")
    ident.set_defaults(parser=ident)

    keys = sub.add_parser("keys", help="the fleet's MAVLink 2 signing keys (make, install) and bus credentials",
                          description="MAVLink 2 signing between each daemon and its autopilot, as ArduPilot does it. "
                                      "Key files hold 32 bytes as 64 hex characters, mode 0600; one readable by "
                                      "the group or others is refused. No key is ever printed or logged.")
    keys_sub = keys.add_subparsers(dest="keys_command", required=True, metavar="ACTION")
    ksig = keys_sub.add_parser("signing", help="make a new signing key per boat, each in DIR/boat<ID>.key")
    ksig.add_argument("--fleet", type=Path, help="fleet YAML: a key for each real boat (or those of --boats)")
    ksig.add_argument("--boats", type=_boat_list, metavar="ID[,ID...]", help="only these boats (without --fleet: "
                                                                            "these boat ids)")
    ksig.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder of the key files (made 0700)")
    ksig.add_argument("--force", action="store_true", help="replace existing key files (the boats keyed with them "
                                                            "refuse their daemons until the new keys are installed)")
    kbus = keys_sub.add_parser("bus", help="a username and password per member of the Zenoh bus (each boat, the "
                                           "ground), the routers' dictionary and the fleet's access control",
                               description="Write DIR/boat<ID>.cred for every boat of the fleet (virtual leaders "
                                           "too), DIR/ground.cred and the routers' dictionary DIR/bus-users.txt, "
                                           "each mode 0600, and DIR/acl.json5. No password is ever printed.")
    kbus.add_argument("--fleet", type=Path, required=True, help="fleet YAML")
    kbus.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder of the files (made 0700)")
    kbus.add_argument("--force", action="store_true", help="replace existing files (every member and router then "
                                                            "needs the new ones)")
    kins = keys_sub.add_parser("install", help="send a boat's key to its autopilot (SETUP_SIGNING) and check it "
                                               "signs with it",
                               description="Send the boat's key (its fleet-file mavlink_signing key file) to its "
                                           "autopilot in SETUP_SIGNING over a link it trusts, then wait until the "
                                           "autopilot signs with it. ArduPilot takes SETUP_SIGNING unsigned only "
                                           "while it has no key (or on its USB port); to change a key, sign with the "
                                           "old one (--current-key). Exit status 1 if the autopilot does not answer "
                                           "or does not take the key.")
    kins.add_argument("--fleet", type=Path, required=True, help="fleet YAML")
    kins.add_argument("--boat", type=int, required=True, help="the boat's id")
    kins.add_argument("--mavlink", help="autopilot URL (default: the boat's `mavlink:`), e.g. /dev/ttyACM0 (USB)")
    kins.add_argument("--current-key", type=Path, metavar="FILE", help="the key the autopilot has now (rekeying)")
    kins.add_argument("--timeout", type=_positive, default=10.0, help="seconds to wait for the autopilot (default 10)")
    _log_flag(kins)

    view = sub.add_parser(
        "view", help="the operator's view in a browser: a live fleet on its bus, or a finished run",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Serve one web page (aiohttp, no external request) that shows the fleet in its local frame "
                    "(East/North metres): each boat's hull, heading, trail and id, virtual leaders dashed, each "
                    "follower's desired slot as a ghost, the neighbour links coloured fresh / stale / lost, a panel "
                    "per boat (law, errors, failsafe and reason, link ages, saturation, F and T against their "
                    "limits), the schedule on a timeline and alerts. Live (--fleet): the server joins the fleet's "
                    "Zenoh bus as a ground member, like `usvctl formation`, and the page can change the shape "
                    "(confirmed first) and send HOLD ALL (every daemon: neutral, overrides released, autopilot to "
                    "HOLD; the page says when every boat has acknowledged). Replay (--run): a folder written by "
                    "`usvctl sim` or `usvctl fleet up`, with a time slider and play / pause.",
        epilog=VIEW_EPILOG)
    src = view.add_mutually_exclusive_group(required=True)
    src.add_argument("--fleet", type=Path, help="fleet YAML of a live fleet (its zenoh endpoints are joined)")
    src.add_argument("--run", type=Path, metavar="DIR", help="a finished run's folder (trace.csv, metrics.json, "
                                                             "scenario.resolved.yaml)")
    view.add_argument("--listen", default="127.0.0.1:8080", metavar="HOST:PORT",
                      help="where the page is served (default 127.0.0.1:8080; port 0: any free port)")
    view.add_argument("--token-file", type=Path, metavar="FILE",
                      help="a file (mode 600) holding the token that commands need; required beyond loopback")
    view.add_argument("--start", type=float, help="fleet (Unix) time of the schedule's t = 0; default: `start:`")
    _log_flag(view)
    view.set_defaults(parser=view)

    fleet = sub.add_parser("fleet", help="run a whole fleet locally: SITL + one daemon per boat + virtual leader")
    fleet_sub = fleet.add_subparsers(dest="fleet_command", required=True, metavar="ACTION")
    up = fleet_sub.add_parser("up", help="start the fleet, fly its schedule, stop it, judge the run",
                              description="Start usv-sitl for the real boats, one `usvctl run` per boat and "
                                          "`usvctl leader` for the virtual leaders as local processes (Zenoh peers "
                                          "and MAVLink on free 127.0.0.1 ports), fly the fleet's schedule, stop "
                                          "everything (also on Ctrl-C), and write trace.csv, metrics.json and "
                                          "figures judged from the SITL's trace, and fleet.json (what happened to "
                                          "the processes: deaths, faults, the SITL's hull contacts). A daemon that "
                                          "dies is reported (stderr, fleet.json) and the fleet flies on; the SITL or "
                                          "the leader dying stops the run. Exit status 1 if a follower did not "
                                          "converge or diverged, or the run was stopped.",
                              formatter_class=argparse.RawDescriptionHelpFormatter, epilog=FAULT_EPILOG)
    up.add_argument("fleet", type=Path, nargs="?", default=Path(__file__).resolve().parent.parent / "config" /
                    "fleets" / "seed-6.yaml", help="fleet or scenario YAML (default: config/fleets/seed-6.yaml)")
    up.add_argument("--out", type=Path, default=Path("runs/fleet"), help="output folder (default runs/fleet)")
    up.add_argument("--duration", type=_positive, help="override the fleet's duration [s of simulated time]")
    up.add_argument("--speedup", type=_positive, default=1.0, help="SITL real-time factor (default 1)")
    up.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    up.add_argument("--fault", action="append", default=[], type=_fault, metavar="BOAT:kill@T|BOAT:freeze@T[+D]",
                    help="inject a fault into boat BOAT's daemon at T s of the run's schedule (simulated seconds "
                         "from t = 0, the same at any --speedup): kill = SIGKILL (a crash); freeze = SIGSTOP, "
                         "then SIGCONT after D s if given, else frozen to the end; repeatable (see below)")
    up.add_argument("--view", nargs="?", const="127.0.0.1:0", metavar="HOST:PORT",
                    help="also serve the live view (`usvctl view`) of the fleet during the run and print its address "
                         "(default 127.0.0.1 on a free port); it stops with the fleet")
    up.add_argument("--view-token-file", type=Path, metavar="FILE",
                    help="the view's --token-file (needed when --view listens beyond loopback)")
    up.add_argument("--secure", action="store_true",
                    help="fly as a deployed fleet is secured: a new MAVLink 2 signing key per boat (OUT/keys; the "
                         "SITL refuses unsigned commands) and a user and password per member (OUT/bus), every member "
                         "joining through one `usvctl router` that enforces the fleet's access control (a boat "
                         "publishes only its own keys, only the ground changes the formation)")
    up.set_defaults(parser=up)
    return ap


VIEW_EPILOG = """security:
  It listens on 127.0.0.1 unless --listen says otherwise; any other address needs --token-file. With a
  token, only a page opened as http://HOST:PORT/?token=TOKEN may command; others are read-only. Without
  one (loopback only), any page of this machine may. Every command, sent or refused, is logged on stderr
  with its origin.

examples:
  usvctl view --fleet config/fleets/seed-6.yaml
  usvctl view --run runs/4.3a --listen 127.0.0.1:8090
  usvctl view --fleet fleet.yaml --listen 0.0.0.0:8080 --token-file ~/.usvctl/view.token
"""

FAULT_EPILOG = """faults (--fault, repeatable):
  3:kill@20        SIGKILL to boat 3's daemon at t = 20 s: its autopilot holds the last override for
                   RC_OVERRIDE_TIME, then goes neutral; its Zenoh token goes at once
  4:freeze@30+5    SIGSTOP to boat 4's daemon at t = 30 s, SIGCONT at t = 35 s (a hung computer: its
                   token stays until the lease ends, its states stop)
  4:freeze@30      frozen from t = 30 s to the end (continued and stopped with the fleet)
  Each fault is printed when applied and recorded in <out>/fleet.json with every daemon death (boat, fleet
  time, exit status or signal). BOAT must be a boat with a daemon (not a virtual leader), T >= 0 and within
  the run.

example:
  usvctl fleet up config/fleets/seed-6.yaml --out runs/kill3 --speedup 2 --fault 3:kill@40
"""


def _log_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def _service_flags(p: argparse.ArgumentParser) -> None:
    """--start and --log-level of the services that fly a fleet file's schedule."""
    p.add_argument("--start", type=float, help="fleet (Unix) time of the schedule's t = 0; default: `start:`")
    _log_flag(p)


def _fault(text: str):
    """``--fault``: BOAT:kill@T or BOAT:freeze@T[+D] (checked against the fleet in cmd_fleet)."""
    from usvctl.service.faults import parse_fault
    try:
        return parse_fault(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _over(text: str):
    """``--over``: 'auto' or a number of seconds >= 0."""
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds or 'auto': {text!r}") from None
    if not (value >= 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be >= 0 seconds, got {text}")
    return value


def _boat_list(text: str) -> list[int]:
    try:
        ids = [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma-separated list of boat ids: {text!r}") from None
    if not ids or any(not 1 <= i <= 250 for i in ids):
        raise argparse.ArgumentTypeError(f"boat ids are 1..250: {text!r}")
    return ids


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _progress(total: float, enabled: bool):
    """A tqdm bar in simulated seconds on a terminal; nothing otherwise."""
    if not enabled or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm
    bar = tqdm(total=round(total, 2), unit="sim s", file=sys.stderr, leave=False)

    def update(t: float) -> None:
        bar.update(round(t, 2) - bar.n)

    return update, bar.close


def _load(path: Path, duration: float | None):
    scenario = load_scenario(path)
    if duration:
        scenario.duration = duration
        scenario.raw["duration"] = duration
    return scenario


def cmd_sim(args) -> int:
    from usvctl.offline import report
    from usvctl.offline.sim import simulate

    scenario = _load(args.scenario, args.duration)
    update, close = _progress(scenario.duration, not args.quiet)
    start = time.perf_counter()
    result = simulate(scenario, evaluation=args.evaluation, progress=update)
    compute_s = time.perf_counter() - start
    close()
    doc = report.write_run(result, args.out, figures=not args.no_figures)
    if not args.quiet:
        print(f"{scenario.name}: {scenario.duration:g} s simulated in {compute_s:.2f} s; wrote {args.out}/")
        _summary(doc)
    return 0


def _summary(doc: dict) -> None:
    for bid, m in doc["boats"].items():
        if m["law"] == "virtual":
            continue
        errs = ", ".join(f"{e:+.2e}" for e in m["final_errors"])
        settle = f"{m['settling_time_s']:.1f} s" if m["settling_time_s"] is not None else "never"
        flag = "DIVERGED" if m["diverged"] else "ok"
        print(f"  boat {bid:>3} {m['law']:<5} final errors [{errs}]  settled {settle}  "
              f"|F|max {m['max_abs_F']:.0f} N  |T|max {m['max_abs_T']:.0f} N m  {flag}")


def cmd_check(args) -> int:
    from usvctl.offline.check import check

    if args.sweep is not None:
        return _check_sweep(args)
    if args.out is not None or args.jobs is not None or args.steps is not None:
        args.parser.error("--out, --jobs and --steps apply to --sweep only")
    ok, lines = check(_load(args.scenario, args.duration))
    for line in lines:
        print(line)
    return 0 if ok else 1


def _check_sweep(args) -> int:
    """``check --sweep``: every point of the grid checked, a line each as it ends (stderr), the table sorted
    by point and the envelope (stdout, and ``--out``'s files)."""
    from usvctl.config import read_scenario_data
    from usvctl.offline import sweep

    if args.jobs is not None and args.jobs < 1:
        args.parser.error(f"--jobs must be at least 1, got {args.jobs}")
    try:
        axes = sweep.parse_sweep(args.sweep, 4 if args.steps is None else args.steps)
    except sweep.SweepError as exc:
        args.parser.error(f"argument --sweep: {exc}")
    base = _load(args.scenario, args.duration)   # the file itself first: its own errors, before any point
    data = read_scenario_data(args.scenario)
    if args.duration:
        data["duration"] = args.duration
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
    todo = sweep.points(axes)
    jobs = sweep.jobs_for(args.jobs, len(todo))
    print(f"{base.name}: {len(todo)} points on {jobs} process{'es' if jobs > 1 else ''}", file=sys.stderr)

    def progress(done: int, total: int, r) -> None:
        print(f"[{done}/{total}] {sweep.describe(r.point)}: {r.verdict}", file=sys.stderr, flush=True)

    timer = sweep.Timer()
    results = sweep.sweep(data, str(args.scenario), axes, jobs, progress)
    for line in sweep.table(results):
        print(line)
    print(timer.summary(results, jobs))
    if args.out is not None:
        from usvctl.offline import sweep_report
        sweep_report.write_csv(results, axes, args.out / "sweep.csv")
        why = sweep_report.write_envelope(results, axes, base.tolerance_l, args.out / "envelope.png")
        print(f"wrote {args.out / 'sweep.csv'}" + (f" (no envelope.png: {why})" if why else
                                                   f" and {args.out / 'envelope.png'}"))
    return 0 if all(r.verdict == "sound" for r in results) else 1


def _logging(level: str) -> None:
    import logging
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stderr)


def cmd_run(args) -> int:
    from usvctl.service.daemon import BoatDaemon

    _logging(args.log_level)
    scenario = load_scenario(args.fleet)
    if args.boat not in [b.id for b in scenario.boats]:
        raise ConfigError(str(args.fleet), "boats", f"no boat {args.boat} in the fleet")
    return BoatDaemon(scenario, args.boat, args.mavlink, args.start).run()


def cmd_leader(args) -> int:
    from usvctl.service.leader import run_leader

    _logging(args.log_level)
    return run_leader(load_scenario(args.fleet), args.boat, args.clock, args.start)


def cmd_evaluate(args) -> int:
    from usvctl.config import deploy
    from usvctl.offline import report
    from usvctl.offline.evaluate import evaluate_trace

    scenario = load_scenario(args.fleet)
    start = deploy.start_time(scenario, args.start)
    result = evaluate_trace(scenario, args.trace, t_offset=args.epoch - start, t_start=0.0, t_end=scenario.duration)
    doc = report.write_run(result, args.out, figures=not args.no_figures)
    _summary(doc)
    bad = [b for b, m in doc["boats"].items()
           if m.get("diverged") or any(p["kind"] == "not_converged" for p in m.get("problems", []))]
    print("every follower converged" if not bad else f"not converged or diverged: boats {', '.join(bad)}")
    return 1 if bad else 0


def cmd_relay(args) -> int:
    from usvctl.service.relay import run_relay

    _logging(args.log_level)
    return run_relay(load_scenario(args.fleet), args.boat, args.mavlink, args.sysid, hull=args.hull,
                     connect=args.connect)


def cmd_formation(args) -> int:
    from usvctl.service import formation_cmd

    if args.formation_command == "plan":
        return cmd_formation_plan(args)
    if args.fleet is None:
        args.parser.error(f"formation {args.formation_command} needs --fleet FLEET.yaml")
    scenario = load_scenario(args.fleet)
    if args.formation_command == "show":
        return formation_cmd.show(scenario, args.local, args.shape)
    return formation_cmd.set_shape(scenario, args.shape, args.at, args.over, args.profile, args.start, args.assign)


def cmd_formation_plan(args) -> int:
    from usvctl.offline.planner import new_fleet, plan_doc, plan_file

    source = args.plan_fleet or args.fleet
    if source is not None and (args.boats is not None or args.shapes):
        args.parser.error("formation plan takes a FLEET.yaml or --boats N --shapes KINDS, not both")
    if args.max_depth < 1:
        args.parser.error(f"--max-depth must be at least 1, got {args.max_depth}")
    if source is not None:
        planned = plan_file(source, args.max_depth, not args.no_check)
    else:
        if args.boats is None or not args.shapes:
            args.parser.error("formation plan needs a FLEET.yaml, or --boats N and --shapes KIND[,KIND...]")
        doc = new_fleet(args.boats, [k.strip() for k in args.shapes.split(",") if k.strip()], args.spacing)
        planned = plan_doc(doc, f"--boats {args.boats} --shapes {args.shapes} --spacing {args.spacing:g}",
                           args.max_depth, not args.no_check)
    out = sys.stderr if args.out is None else sys.stdout
    lpsi = sum(c.law == "lpsi" for c in planned.plan.choices.values())
    print(f"planned {len(planned.plan.choices)} followers: {lpsi} l-psi, {len(planned.plan.choices) - lpsi} l-l, "
          f"depth {planned.plan.depth()} (at most {planned.plan.max_depth})", file=out)
    for line in planned.check_lines:
        print(line, file=out)
    if args.out is None:
        sys.stdout.write(planned.text)
    else:
        args.out.write_text(planned.text, encoding="utf-8")
        print(f"wrote {args.out}", file=out)
    return 1 if planned.ok is False else 0


def cmd_router(args) -> int:
    from usvctl.config import deploy
    from usvctl.config.bus import BusConfig, router_auth
    from usvctl.config.bus_acl import fleet_acl
    from usvctl.config.bus_credentials import read_dictionary
    from usvctl.service.router import run_router

    section, base, name = {}, None, args.name
    if args.fleet:
        sc = load_scenario(args.fleet)
        section = {k: v for k, v in (sc.raw.get("zenoh") or {}).items() if k != "connect"}
        base = args.fleet.parent
        name = name or deploy.fleet_name(sc)
    section.update(mode="router", listen=args.listen)
    if args.credentials is not None:
        section["auth"] = {"credentials_dir": str(args.credentials.resolve())}
    section["auth"] = router_auth(section.get("auth"))
    if section["auth"] is None:
        section.pop("auth")
    cfg = BusConfig.from_mapping(section, str(args.fleet or "command line") + ": zenoh", fleet=name or "fleet",
                                 base_dir=base)
    acl = None
    if cfg.auth is not None and cfg.auth["dictionary_file"] is not None and not args.no_acl:
        if not args.fleet:
            raise ValueError("--credentials: the access control is generated from the fleet file: give --fleet "
                             "(or --no-acl)")
        acl = fleet_acl(cfg.fleet, [b.id for b in sc.boats], read_dictionary(cfg.auth["dictionary_file"]))
    return run_router(cfg, access_control=acl)


def cmd_identify(args) -> int:
    from usvctl.offline.identify import fleet_yaml, identify_trace, table_lines, vessel_yaml

    sources = [n for n, on in (("TRACE.csv", args.trace is not None), ("--tlog", args.tlog is not None),
                               ("--drive", args.drive)) if on]
    if len(sources) != 1:
        args.parser.error("identify: give exactly one of TRACE.csv, --tlog FILE or --drive"
                          + (f" (got {', '.join(sources)})" if sources else ""))
    if sources[0] != "TRACE.csv":
        if args.fleet is None:
            args.parser.error(f"identify {sources[0]}: --fleet is required (the boat's mixer and thrust curve"
                              + (", its autopilot link" if args.drive else "") + ")")
        if args.t_from is not None or args.t_to is not None:
            args.parser.error("identify: --from / --to apply to a TRACE.csv only")
    if not args.drive and any(x is not None for x in (args.box, args.duration, args.rate, args.mavlink)):
        args.parser.error("identify: --box, --duration, --rate and --mavlink apply to --drive only")
    if sources[0] == "TRACE.csv":
        res = identify_trace(args.trace, args.boat, args.t_from, args.t_to)
        for line in table_lines(res):
            print(line)
        text = vessel_yaml(res)
        if args.out:
            args.out.write_text(text)
            print(f"wrote {args.out}")
        else:
            print(text, end="")
        return 1 if res.problems else 0
    sc = load_scenario(args.fleet)
    if args.boat not in {b.id for b in sc.boats}:
        raise ConfigError(str(args.fleet), "boats", f"no boat {args.boat} in the fleet")
    if args.drive:
        if args.out is None:
            args.parser.error("identify --drive: --out DIR is required (the record of what it flew)")
        from usvctl.offline.identify import identify_recorded
        from usvctl.service.identify_drive import (DEFAULT_BOX_M, DEFAULT_DURATION_S, DEFAULT_RATE_HZ, DriveError,
                                                   drive)
        import signal

        def _interrupt(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGTERM, _interrupt)   # SIGTERM too goes through the drive's neutral / release / disarm
        try:
            rec = drive(sc, args.boat, args.out, box_m=args.box or DEFAULT_BOX_M,
                        duration_s=args.duration or DEFAULT_DURATION_S, rate_hz=args.rate or DEFAULT_RATE_HZ,
                        mavlink=args.mavlink)
        except DriveError as exc:
            print(f"usvctl identify --drive: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("usvctl identify --drive: interrupted: neutral, overrides released, disarmed; nothing identified",
                  file=sys.stderr)
            return 130
        print(f"flew {rec.duration_s:.1f} s, {rec.samples} samples ({rec.servo_rows} with the servo outputs), at "
              f"most {rec.max_excursion_m:.1f} m from the start (box {args.box or DEFAULT_BOX_M:g} m); wrote {rec.trace}")
        w = rec.raw
        res, tau, _, _ = identify_recorded(w["t"], w["theta"], w["r"], w["vx"], w["vy"], w["F"], w["T"],
                                           w["current"], lag=not args.no_lag)
    else:
        from usvctl.service.identify_drive import identify_tlog
        res, tau, s = identify_tlog(args.tlog, sc, args.boat, args.out, lag=not args.no_lag)
        print(f"{args.tlog}: vehicle {s.sysid}, {len(s.t)} samples over {s.t[-1] - s.t[0]:.1f} s, "
              f"{s.params_read} servo settings from the log")
    for line in table_lines(res):
        print(line)
    if tau is not None:
        print(f"thruster lag {tau:.3f} s (1-D search, least squares inside)")
    text = fleet_yaml(res, tau)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "vessel.yaml").write_text(text)
        print(f"wrote {args.out / 'vessel.yaml'}")
    else:
        print(text, end="")
    return 1 if res.problems else 0


def cmd_fleet(args) -> int:
    from usvctl.service.faults import check_faults
    from usvctl.service.fleet_up import fleet_up

    if args.fault:
        sc = load_scenario(args.fleet)
        try:
            check_faults(args.fault, {b.id: b.law for b in sc.boats}, args.duration or sc.duration)
        except ValueError as exc:
            args.parser.error(f"argument --fault: {exc}")    # exit status 2, with the usage
    if args.view is not None or args.view_token_file is not None:
        from usvctl.service.view.app import check_listen
        try:
            check_listen(args.view or "127.0.0.1:0", args.view_token_file)
        except ValueError as exc:
            args.parser.error(f"argument --view: {exc}")
    return fleet_up(args.fleet, args.out, args.duration, args.speedup, figures=not args.no_figures,
                    faults=args.fault, view=None if args.view is None and args.view_token_file is None else
                    (args.view or "127.0.0.1:0", args.view_token_file), secure=args.secure)


def cmd_view(args) -> int:
    from usvctl.service.view.app import check_listen, run_view

    _logging(args.log_level)
    try:
        check_listen(args.listen, args.token_file)
    except ValueError as exc:
        args.parser.error(str(exc))          # exit status 2, with the usage
    if args.run is not None:
        return run_view(args.listen, args.token_file, run_dir=args.run)
    return run_view(args.listen, args.token_file, load_scenario(args.fleet), start=args.start)


def cmd_keys(args) -> int:
    from usvctl.service import keys

    if args.keys_command == "bus":
        from usvctl.service.bus_keys import bus_report, make_bus_credentials
        print(bus_report(make_bus_credentials(load_scenario(args.fleet), args.out, replace=args.force), args.fleet))
        return 0
    if args.keys_command == "signing":
        sc = load_scenario(args.fleet) if args.fleet else None
        made = keys.make_signing_keys(args.out, keys.boats_of(sc, args.boats), replace=args.force)
        print(keys.signing_report(made, args.fleet))
        return 0
    _logging(args.log_level)
    return keys.install_signing_key(load_scenario(args.fleet), args.boat, args.mavlink, args.current_key,
                                    args.timeout)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"sim": cmd_sim, "check": cmd_check, "run": cmd_run, "leader": cmd_leader,
                "fleet": cmd_fleet, "evaluate": cmd_evaluate, "identify": cmd_identify,
                "formation": cmd_formation, "relay": cmd_relay, "router": cmd_router,
                "keys": cmd_keys, "view": cmd_view}[args.command](args)
    except ValueError as exc:  # ConfigError and the daemon's own refusals
        print(f"usvctl: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:     # a port taken, no router, a file that cannot be written
        print(f"usvctl: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("usvctl: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
