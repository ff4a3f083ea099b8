"""An ArduPilot-Follow-style formation keeper: the baseline of ``benchmarks/bench_water.py``.

One small process per boat, in place of ``usvctl run``, flying the same fleet file through the same
autopilot link (``usvctl.adapters.mavlink.AutopilotLink``), the same neighbour bus
(``usvctl.adapters.zenoh_bus.Bus``) and the same output chain (``usvctl.core.mixer`` for the thrust
allocation, ``usvctl.core.ardupilot_rc.OutputShaper`` for ArduPilot's RC chain):

    python benchmarks/follow_baseline.py boat --fleet FLEET.yaml --boat ID [--gains JSON]
    python benchmarks/follow_baseline.py fleet-up FLEET.yaml --out DIR [--speedup K] [--duration S]

(``fleet-up``: ``usvctl fleet up`` with this baseline in place of every ``usvctl run`` daemon: the same SITL,
virtual leader, ports, warm-up, real-time watch and judgement.)

What it flies (ArduPilot Rover's Follow mode, ``Rover/mode_follow.cpp`` with ``AP_Follow`` and
``AR_AttitudeControl``, with the offset relative to the lead's heading, ``FOLL_OFS_TYPE 1``):

- target: the boat's slot, i.e. its first neighbour's position plus the formation's offset from that
  neighbour turned by the neighbour's heading. The offset is what the formation file's shape gives in the
  formation frame (``Formation.slot_places``: an l-psi boat's place at distance l and view angle psi, an l-l
  boat's intersection point; during a slot transition the moving places of the same schedule). Target
  velocity: the neighbour's velocity, plus its turn rate times the offset and the offset's own rate
  (velocity feed-forward);
- position loop (``FOLL_POS_P``, split along and across the target's track): desired speed = target speed
  + along_p x along-track error (limited), desired heading = the target's course + atan(xtrack_p x
  cross-track error / target speed): a heading to a point ahead of the target (the velocity vector
  ``v_target + K r`` of mode_follow for along_p = xtrack_p);
  a cross-track integrator (as ArduPilot's L1 controller has, ``NAVL1_XTRACK_I``, and like it only near the
  track) learns the crab angle that sway in turns, a cross current or a cross wind need. The point it
  steers is the formation's point p, the boat's ``d`` ahead of its centre (as if the GPS antenna sat there:
  the boats are judged on p, usvctl's laws control p, and tracking the centre instead left 0.1-0.3 m of
  heading-induced error in still water);
- attitude control (``AR_AttitudeControl``): desired turn rate = heading_p x heading error (yaw, not course,
  as ArduPilot) + the neighbour's turn rate (feed-forward), limited to rate_max; a PI with feed-forward on
  the turn rate gives the steering (``ATC_STR_RAT_FF/P/I/IMAX``), a PI with feed-forward on the forward
  ground speed gives the throttle (``CRUISE_THROTTLE / CRUISE_SPEED``, ``ATC_SPEED_P/I/IMAX``); integrators
  clamped and frozen while the output saturates;
- throttle and steering in [-1, 1] are surge force F = throttle x 2 max_forward and yaw torque
  T = steering x (b / 2)(max_forward + max_reverse), mixed by the fleet's mixer (torque first) and sent as
  RC overrides through the OutputShaper, exactly as the daemon sends its own.

It uses no model of the boat beyond the two still-water feed-forward slopes a user calibrates on ArduPilot
(CRUISE_THROTTLE per CRUISE_SPEED and the steering per turn rate), and nothing of the water. It publishes
its own state (position, heading, ground velocity, yaw rate; accelerations left to the receivers to
estimate) on the bus for the boats that follow it, and a status with its tick count (``fleet up``'s real-time
watch reads it). It ticks on every new GLOBAL_POSITION_INT (the streams are asked at the fleet's control
rate), at most one tick per 0.6 control period. SIGTERM / SIGINT: neutral, overrides released, disarmed, bus closed.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from usvctl.core.formation import LAWS_ROOT, Formation, smoothstep5  # noqa: E402
from usvctl.core.frames import wrap_pi  # noqa: E402
from usvctl.core.mixer import TwinThrusters, mixer_from_config  # noqa: E402

log = logging.getLogger("follow_baseline")
MIN_TICK_SPACING = 0.6   # a new position is a tick if it comes at least this many control periods after the last


@dataclass(frozen=True)
class FollowGains:
    """The baseline's parameters, named after the ArduPilot parameters they stand for.

    The defaults are tuned in still water on seed-6 (benchmarks/follow_tune.py: coordinate descent on the worst
    follower's RMS error after t = 20 s, offline on the core plant, then checked through the SITL), with a
    gain margin of about 2 kept on the cross-track loop (xtrack_i = 0.4 scored 1 % better, 0.8 diverged;
    xtrack_p = 3.5 was worse than 1.6). The two feed-forward slopes are the still-water calibration a user
    makes (d11 / (2 max_forward) and d33 / ((b / 2)(max_forward + max_reverse)) of the nominal hull)."""

    along_p: float = 0.3      # FOLL_POS_P along the track [1/s]: speed per metre of along-track error
    xtrack_p: float = 1.6     # FOLL_POS_P across the track [1/s]
    xtrack_i: float = 0.2     # NAVL1_XTRACK_I-like: heading [rad] per m s of integrated cross-track error
    xtrack_iband: float = 0.5  # ... integrating only while |cross-track error| < this [m] (no windup on the
    #                            start's transient; L1 has the same idea as |Nu1| < 5 deg)
    xtrack_imax: float = 0.6  # its clamp [rad] (ArduPilot's L1 clamps at 0.1 rad; wider here so that a crab
    #                           angle into a cross current can be learnt)
    pos_speed_max: float = 1.0  # limit of the position loop's speed correction [m/s]
    speed_max: float = 2.5    # WP_SPEED-like ceiling of the desired speed [m/s]
    speed_ff: float = 0.0875  # CRUISE_THROTTLE / CRUISE_SPEED: throttle per m/s in still water
    speed_p: float = 0.2      # ATC_SPEED_P: throttle per m/s of speed error
    speed_i: float = 0.1      # ATC_SPEED_I: throttle per m of integrated speed error
    speed_imax: float = 0.3   # ATC_SPEED_IMAX (throttle)
    heading_p: float = 1.0    # ATC_STR_ANG_P [1/s]: turn rate per radian of heading error
    rate_max: float = 0.5     # ATC_STR_RAT_MAX [rad/s]
    rate_ff: float = 0.1667   # ATC_STR_RAT_FF: steering per rad/s (still water)
    rate_p: float = 0.8       # ATC_STR_RAT_P: steering per rad/s of rate error
    rate_i: float = 0.1       # ATC_STR_RAT_I
    rate_imax: float = 0.3    # ATC_STR_RAT_IMAX (steering)
    turn_ff: bool = True      # feed the neighbour's turn rate forward into the desired turn rate
    point_ahead: bool = True  # the tracked point is the formation's point p, the boat's d ahead of its centre
    #                           (where the GPS antenna would sit): the boat is judged on p, as usvctl is

    @classmethod
    def from_json(cls, text: str | None) -> FollowGains:
        return cls(**json.loads(text)) if text else cls()


DEFAULT_GAINS = FollowGains()
# the same coordinate descent in noise 0.3 m / 1 deg + latency 0.1 s + loss 5 % + thruster lag 0.3 s, where the
# still-water gains diverge; xtrack_i 0.05 kept (0 scored 10 % better there but leaves 5 cm in still water)
ROBUST_GAINS = replace(DEFAULT_GAINS, along_p=0.5, xtrack_p=0.3, xtrack_i=0.05, heading_p=0.7, rate_max=1.2)


class SlotOffset:
    """A follower's desired offset from its first neighbour in the formation frame (heading 0), with its
    rate: centre of mass minus centre of mass, from the schedule's static or moving slot places."""

    def __init__(self, formation: Formation, boat: int):
        self.f = formation
        self.boat = boat
        self.ref = formation.members[boat].neighbours[0]
        self._static: dict[str, tuple[float, float]] = {}

    def _static_offset(self, shape: str) -> tuple[float, float]:
        if shape not in self._static:
            places = self.f.slot_places(shape)
            (xi, yi), (xj, yj) = places[self.boat], places[self.ref]
            self._static[shape] = (xi - xj, yi - yj)
        return self._static[shape]

    def at(self, t: float) -> tuple[float, float, float, float]:
        """(ox, oy, ox', oy') at schedule time t."""
        prev, cur = self.f.active(t)
        if prev is None or cur.profile == "step" or cur.over <= 0.0 or t >= cur.at + cur.over:
            return (*self._static_offset(cur.shape), 0.0, 0.0)
        s, ds, dds = smoothstep5((t - cur.at) / cur.over)
        ds, dds = ds / cur.over, dds / cur.over ** 2
        if cur.profile == "slots":
            places = self.f._moving_places(prev.shape, cur.shape, s, ds, dds)   # the schedule's own moving slots
            (pi, vi, _), (pj, vj, _) = places[self.boat][1], places[self.ref][1]
            return pi[0] - pj[0], pi[1] - pj[1], vi[0] - vj[0], vi[1] - vj[1]
        a, b = self._static_offset(prev.shape), self._static_offset(cur.shape)   # "values": blend the offsets
        return (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), ds * (b[0] - a[0]), ds * (b[1] - a[1]))


class _PI:
    """A PI with feed-forward, integrator clamped to +-imax and frozen while the output saturates."""

    def __init__(self, ff: float, p: float, i: float, imax: float):
        self.ff, self.p, self.i, self.imax = ff, p, i, imax
        self.integ = 0.0

    def step(self, want: float, got: float, dt: float, limit: float = 1.0) -> float:
        err = want - got
        out = self.ff * want + self.p * err + self.integ
        if abs(out) < limit or (out > 0) != (err > 0):
            self.integ = max(-self.imax, min(self.imax, self.integ + self.i * err * dt))
        return max(-limit, min(limit, self.ff * want + self.p * err + self.integ))

    def reset(self) -> None:
        self.integ = 0.0


@dataclass
class FollowOutput:
    F: float
    T: float
    commands: tuple[float, float]
    saturated: bool
    target: tuple[float, float]
    errors: tuple[float, float]          # (along-track, cross-track) position error [m]
    speed_want: float
    rate_want: float


class FollowController:
    """One boat's Follow-style controller, pure: ``step(now, own, neighbour)`` -> F, T and the commands.

    ``own``: the boat's measurement in the core frame (x, y, theta, ground vx, vy, r); ``neighbour``: its
    first neighbour's state (x, y, theta, vx, vy, omega), None if unknown (then neutral)."""

    def __init__(self, boat, formation: Formation, start: float, gains: FollowGains = DEFAULT_GAINS,
                 period: float = 0.05):
        if boat.law in LAWS_ROOT:
            raise ValueError(f"boat {boat.id} is a leader ({boat.law}): nothing to follow")
        self.boat, self.start, self.g, self.period = boat, start, gains, period
        self.slot = SlotOffset(formation, boat.id)
        self.mixer = mixer_from_config(boat.actuators)
        if isinstance(self.mixer, TwinThrusters):
            th = self.mixer.thruster
            self.F_full = 2.0 * th.max_forward
            self.T_full = 0.5 * self.mixer.separation * (th.max_forward + th.max_reverse)
        else:
            self.F_full = self.mixer.propeller.max_forward
            self.T_full = self.mixer.rudder_gain * 1.0   # at 1 m/s through the water
        g = gains
        self.speed = _PI(g.speed_ff, g.speed_p, g.speed_i, g.speed_imax)
        self.rate = _PI(g.rate_ff, g.rate_p, g.rate_i, g.rate_imax)
        self.last_now: float | None = None
        self.xtrack_integ = 0.0

    def step(self, now: float, own, nb) -> FollowOutput:
        g = self.g
        x, y, th, vx, vy, r = own
        if nb is None:
            self.speed.reset()
            self.rate.reset()
            self.xtrack_integ = 0.0
            mix = self.mixer.to_commands(0.0, 0.0) if isinstance(self.mixer, TwinThrusters) else \
                self.mixer.to_commands(0.0, 0.0, 0.0)
            return FollowOutput(0.0, 0.0, mix.commands, False, (math.nan, math.nan), (math.nan, math.nan), 0.0, 0.0)
        dt = self.period if self.last_now is None else min(max(now - self.last_now, 1e-3), 0.5)
        self.last_now = now
        ox, oy, oxd, oyd = self.slot.at(now - self.start)
        if g.point_ahead:      # track p = c + d e(theta): its slot is the centre's slot + (d, 0), heading 0
            d = self.boat.d
            ox += d
            x, y = x + d * math.cos(th), y + d * math.sin(th)
            vx, vy = vx - d * r * math.sin(th), vy + d * r * math.cos(th)
        c, s = math.cos(nb.theta), math.sin(nb.theta)
        rx, ry = c * ox - s * oy, s * ox + c * oy                    # the offset in the world
        tx, ty = nb.x + rx, nb.y + ry                                # the target (the boat's slot)
        tvx = nb.vx - nb.omega * ry + c * oxd - s * oyd              # its velocity: v_j + omega_j x r + R o'
        tvy = nb.vy + nb.omega * rx + s * oxd + c * oyd
        tspeed = math.hypot(tvx, tvy)
        course = math.atan2(tvy, tvx) if tspeed > 0.2 else nb.theta
        ex, ey = tx - x, ty - y
        ca, sa = math.cos(course), math.sin(course)
        e_along, e_cross = ca * ex + sa * ey, -sa * ex + ca * ey
        lim = g.pos_speed_max
        speed_want = tspeed + max(-lim, min(lim, g.along_p * e_along))
        speed_want = max(0.0, min(g.speed_max, speed_want))
        correction = math.atan2(g.xtrack_p * e_cross, max(tspeed, 0.5))
        if abs(e_cross) < g.xtrack_iband:   # integrate only near the track (no windup on a transient)
            self.xtrack_integ = max(-g.xtrack_imax, min(g.xtrack_imax, self.xtrack_integ + g.xtrack_i * e_cross * dt))
        heading_want = course + correction + self.xtrack_integ
        rate_want = g.heading_p * wrap_pi(heading_want - th) + (nb.omega if g.turn_ff else 0.0)
        rate_want = max(-g.rate_max, min(g.rate_max, rate_want))
        ground_speed = vx * math.cos(th) + vy * math.sin(th)         # ArduPilot's forward ground speed
        throttle = self.speed.step(speed_want, ground_speed, dt)
        steering = self.rate.step(rate_want, r, dt)                  # core sign: > 0 turns counter-clockwise
        F, T = throttle * self.F_full, steering * self.T_full
        if isinstance(self.mixer, TwinThrusters):
            mix = self.mixer.to_commands(F, T)
        else:
            mix = self.mixer.to_commands(F, T, ground_speed)
        return FollowOutput(mix.F, mix.T, mix.commands, mix.saturated, (tx, ty), (e_along, e_cross),
                            speed_want, rate_want)


# ---- the process ---------------------------------------------------------------------------------------
def run(fleet: Path, boat_id: int, gains: FollowGains) -> int:
    """Fly one boat until SIGTERM / SIGINT; returns the exit status."""
    from usvctl.adapters.mavlink import AutopilotLink
    from usvctl.adapters.zenoh_bus import Bus
    from usvctl.config import deploy, load_scenario
    from usvctl.core.ardupilot_rc import OutputShaper
    from usvctl.core.state_codec import NeighbourState
    from usvctl.service.signals import stop_on_signals

    sc = load_scenario(fleet)
    boat = sc.boat(boat_id)
    policy = deploy.daemon_policy(sc)
    start = deploy.start_time(sc, None)
    url = deploy.mavlink_url(sc, boat_id, None)
    period = 1.0 / policy.rate_hz
    ctrl = FollowController(boat, sc.formation, start, gains, period)
    shaper = OutputShaper("skid" if isinstance(ctrl.mixer, TwinThrusters) else "rudder")
    stop = stop_on_signals()
    ref = boat.neighbours[0]
    ticks = 0
    link = None
    log.info("boat %d: follow-style baseline to boat %d, gains %s", boat_id, ref, asdict(gains))

    def send(c0: float, c1: float) -> None:
        ch1, ch3 = shaper.override(c0, c1)
        link.send_rc_override(ch1, ch3)

    with Bus(deploy.bus_config(sc, boat_id), boat_id, [ref]) as bus:
        try:
            while not stop.is_set():
                try:
                    link = AutopilotLink(url)
                except OSError:
                    link = None
                    stop.wait(0.5)
                    continue
                while not stop.is_set() and not link.wait_heartbeat(1.0):
                    bus.poll()
                if stop.is_set():
                    break
                link.request_streams(policy.rate_hz)
                link.set_mode("MANUAL")
                link.arm(True)
                last_pos_s = last_tick = -math.inf
                next_beat = next_status = 0.0
                out = None
                while not stop.is_set() and link.alive(policy.heartbeat_timeout_s):
                    link.wait_readable(0.02)
                    link.poll()
                    bus.poll()
                    wall = time.monotonic()
                    if wall >= next_beat:
                        link.send_heartbeat()
                        next_beat = wall + 1.0
                    tm = link.tm
                    now = tm.fleet_time()
                    if not tm.complete() or not math.isfinite(now):   # a position, an attitude and the clock
                        continue
                    # tick on every new position (at its own time) at most once per 0.6 period. Not the daemon's
                    # test (a fixed grid of periods and "the position is the newest sample"): a 20 Hz stream of a
                    # 50 Hz autopilot comes 40 and 60 ms apart, and when its phase puts two positions in one
                    # period the grid drops every other one (half the ticks; see bench_water's report)
                    t_pos = now - (tm.boot_s - tm.pos_boot_s)
                    if tm.pos_boot_s > last_pos_s and t_pos - last_tick >= MIN_TICK_SPACING * period:
                        last_pos_s, last_tick, now = tm.pos_boot_s, t_pos, t_pos
                        z = tm.measurement(sc.origin)
                        nb, _ = bus.table.neighbour(ref, now)
                        out = ctrl.step(now, z, nb)
                        send(*out.commands)
                        bus.publish_state(NeighbourState(boat_id, 0, 0, now, z.x, z.y, z.theta, z.vx, z.vy, z.r))
                        ticks += 1
                    if wall >= next_status:
                        next_status = wall + 1.0
                        errs = [None, None] if out is None else [e if math.isfinite(e) else None for e in out.errors]
                        bus.publish_status({"boat": boat_id, "mode": "running", "law": "follow", "ticks": ticks,
                                            "time": now, "errors": errs, "failsafe": "none"})
                        if out is not None:
                            log.info("boat %d t=%7.1fs e_along=%+.3f e_cross=%+.3f F=%6.0f T=%6.0f", boat_id,
                                     now - start, out.errors[0], out.errors[1], out.F, out.T)
                if not stop.is_set():
                    log.warning("boat %d: autopilot link lost; reconnecting", boat_id)
                    link.close()
                    link = None
        finally:
            if link is not None:
                try:
                    shaper.reset()
                    send(0.0, 0.0)
                    link.release_overrides()
                    link.arm(False)
                except OSError:
                    pass
                link.close()
    return 0


def fleet_up(path: Path, out: Path, duration: float | None, speedup: float, gains: FollowGains) -> int:
    """``usvctl fleet up`` with this baseline in place of ``usvctl run`` (the same SITL, leader, ports, warm-up,
    real-time watch and judgement); writes DIR/metrics.json and DIR/trace.csv. Returns fleet up's status."""
    from usvctl.service.fleet_up import fleet_up as usvctl_fleet_up

    def boat_argv(fleet_file: Path, boat_id: int) -> list[str]:
        return [sys.executable, str(Path(__file__).resolve()), "boat", "--fleet", str(fleet_file),
                "--boat", str(boat_id), "--gains", json.dumps(asdict(gains))]

    return usvctl_fleet_up(path, out, duration, speedup, figures=False, progress=False, boat_argv=boat_argv,
                           extra={"controller": "follow", "gains": asdict(gains)})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    one = sub.add_parser("boat", help="fly one boat of a fleet file (in place of `usvctl run`)")
    one.add_argument("--fleet", type=Path, required=True)
    one.add_argument("--boat", type=int, required=True)
    one.add_argument("--gains", help="JSON object overriding FollowGains fields")
    up = sub.add_parser("fleet-up", help="`usvctl fleet up` with the baseline flying every boat")
    up.add_argument("fleet", type=Path)
    up.add_argument("--out", type=Path, required=True)
    up.add_argument("--duration", type=float)
    up.add_argument("--speedup", type=float, default=1.0)
    up.add_argument("--gains", help="JSON object overriding FollowGains fields")
    args = ap.parse_args(argv)
    gains = replace(DEFAULT_GAINS, **json.loads(args.gains)) if args.gains else DEFAULT_GAINS
    if args.cmd == "boat":
        logging.basicConfig(level="INFO", format="%(asctime)s %(name)s %(levelname)s %(message)s", stream=sys.stderr)
        return run(args.fleet, args.boat, gains)
    return fleet_up(args.fleet, args.out, args.duration, args.speedup, gains)


if __name__ == "__main__":
    sys.exit(main())
