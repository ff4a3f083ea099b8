"""End-to-end failsafes of ``usvctl run``: real SITL, leader and daemons as processes, real TCP/UDP and Zenoh
on 127.0.0.1, the SITL in real time at x3 (see fleet_harness.py).

seed-6 (config/fleets/seed-6.yaml): boat 1 virtual; 2 lpsi->1; 3 ll->1,2; 4 lpsi->2; 5 ll->3,4; 6 ll->3,5.
Real boats in file order 2, 3, 4, 5, 6 get SITL sysids 1..5 and ports base + 10 k (sitl.fleet_file).

No wall-clock bound anywhere: the tests wait for events (statuses, counters, samples) or for simulated time,
and every time compared with a bound is simulated (the SITL's own stamps, the daemons' fleet times), with the
bound derived from the mechanism in a comment. A daemon that runs late on a loaded machine makes its
reactions late in simulated time too; the bounds below are drawn so that this cannot fail them: they compare
the SITL's or the daemon's own event times (its ticks, the SITL's ticks), not the test's observation times.
"""

from __future__ import annotations

import math
import os
import random
import signal
import struct
import time

import pytest
import zenoh

from fleet_harness import (MAV, LocalFleet, first_change, garbage, get_param, set_message_interval, set_param,
                           sim_time_after, wait_for)
from usvctl.core.state_codec import NeighbourState, encode, fleet_tag
from waiting import remaining

SPEEDUP = 3.0
TRIM = 1500
RC_OVERRIDE_TIME = 3.0      # the SITL's (ArduPilot's) default, simulated seconds
TICK_HZ = 50.0              # SERVO_OUTPUT_RAW and RC_CHANNELS asked for at the SITL's physics rate: one sample a tick
SERVO_WINDOW_S = 2.5        # simulated seconds at TICK_HZ before the checks, which look back 2 s (>= 5 samples)


@pytest.fixture
def fleet(tmp_path):
    """A LocalFleet factory; every fleet made is stopped at teardown, whatever happened."""
    made = []

    def make(**kw) -> LocalFleet:
        f = LocalFleet(tmp_path / f"fleet{len(made)}", speedup=kw.pop("speedup", SPEEDUP), **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.stop()
    for f in made:   # nothing left behind
        assert not [n for n, p in f.procs.procs.items() if p.poll() is None]


def _at_trim(sample) -> bool:
    return sample[1] == TRIM and sample[2] == TRIM


def _statuses_after(f: LocalFleet, boat: int, fleet_t: float) -> list[dict]:
    return [d for d in f.status.history(boat) if d.get("time") is not None and d["time"] > fleet_t]


def _slew_s(f: LocalFleet, boat: int) -> float:
    """The longest the throttle can take to slew to 0 once the RC input is neutral: MOT_THR_MAX % at
    MOT_SLEWRATE %/s (sitl.autopilot, AP_MotorsUGV; 0 = no slew limit); steering follows at once."""
    port, sysid = f.sitl_port(boat), f.sysid(boat)
    rate = get_param(port, sysid, "MOT_SLEWRATE")
    return get_param(port, sysid, "MOT_THR_MAX") / rate if rate > 0 else 0.0


# --------------------------------------------------------------------------------------------------------
def test_killed_follower_dependents_fall_back_and_orphan_goes_neutral(fleet):
    f = fleet()
    policy, z = f.daemon_policy(), f.zenoh_thresholds()
    nb_timeout = policy.get("neighbour_timeout_s", 1.0)
    # seed-6: neighbour_timeout_s 1.0 + lost_after_s 3.0 = 4.0 s: a dead neighbour is unusable once its
    # token is gone (at once for a killed peer) or its newest state is older than stale_after_s (0.5 s) and
    # has been so for neighbour_timeout_s; lost_after_s bounds it even with a lingering token. All in fleet
    # time, judged at each control tick against the newest state's stamp.
    bound = nb_timeout + z["lost_after_s"]
    assert bound == pytest.approx(4.0)
    f.start()
    orphan = f.sysid(3)
    assert orphan == 2
    for msg_id in (MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, MAV.MAVLINK_MSG_ID_RC_CHANNELS):
        set_message_interval(f.sitl_port(3), orphan, msg_id, TICK_HZ)
    dt, slew = f.sitl_dt(), _slew_s(f, 3)

    # settled (errors ~1 cm at t = 20 s), and TICK_HZ samples for a while whenever the acks came; then every
    # boat flying its own law (the precondition of the kill: a loaded host can make a state stale for a moment,
    # and the boats behind re-attach and rejoin, so it is waited for, not sampled once)
    f.wait_sim(max(f.warmup + 25.0, f.monitor.sim_time() + SERVO_WINDOW_S))
    def own_laws():
        f.assert_alive()
        latest = {b: f.status.latest(b) for b in f.real}
        if all(d["failsafe"] == "none" for d in latest.values()):
            return True
        assert f.sched_time() < 40.0, latest   # a blink rejoins within seconds; stuck in a failsafe is a failure
        return False
    wait_for(own_laws, "every boat on its own law (failsafe none)", 0.1)
    t_pre = f.monitor.sim_time()
    before = f.monitor.servo_samples(orphan, after=t_pre - 2.0)
    assert len(before) >= 5 and not all(_at_trim(s) for s in before), before   # boat 3 is being driven

    daemon3 = f.proc("boat3")
    t_kill = f.monitor.sim_time()          # at or before the SITL's time of the kill (the monitor lags)
    fleet_kill = f.epoch + t_kill
    os.kill(daemon3.pid, signal.SIGKILL)
    assert daemon3.wait(remaining()) == -signal.SIGKILL
    t_dead = sim_time_after(f.sitl_port(3))   # after every override boat 3's daemon sent had been applied
    fleet_dead = f.epoch + t_dead              # and after the fleet time of its last tick (its last state)

    # dependents 5 (-> 3, 4) and 6 (-> 3, 5) re-attach to boat 3's neighbours (daemon.reattach, the default)
    def fell_back(b):
        return next((d for d in _statuses_after(f, b, fleet_kill) if d["failsafe"] == "reattached"), None)

    first = {}
    for b in (5, 6):
        first[b] = wait_for(lambda: f.assert_alive(("boat3",)) or fell_back(b), f"boat {b} failsafe reattached",
                            0.1)
        assert first[b]["neighbours"]["3"]["status"] != "fresh", first[b]
        others = [j for j in first[b]["neighbours"] if j != "3"]   # the one kept and the stand-in
        assert len(others) == 2 and {first[b]["neighbours"][j]["status"] for j in others} == {"fresh"}, first[b]
        # On time: the last status still flying on boat 3 reports `ticks` n, so tick n - 1 (the state with seq
        # n - 1, stamped with the tick's fleet time) still used it; by the mechanism that tick is at most
        # `bound` after boat 3's last state, itself before fleet_dead. The tick's own time is compared, not the
        # status's: a daemon running late ticks late, and its late ticks fall back all the same.
        history = f.status.history(b)
        k = next(i for i, d in enumerate(history) if d is first[b])
        still = [d for d in history[:k] if d["failsafe"] == "none"][-1]
        last_tick = f.status.tick_stamp(b, still["ticks"] - 1)
        assert last_tick is not None, f"no state of boat {b} seen"
        print(f"boat {b}: last tick on boat 3 {last_tick - fleet_kill:.2f} s (sim) after the kill, "
              f"fallback reported at {first[b]['time'] - fleet_kill:.2f} s (bound {bound:g} s)")
        assert last_tick <= fleet_dead + bound, (last_tick - fleet_dead, still, first[b])

    # The orphan's overrides lapse RC_OVERRIDE_TIME after the last one the SITL applied (sitl.autopilot: an
    # override is in force while now - its time < RC_OVERRIDE_TIME, simulated; RC_CHANNELS shows it).
    # - the last one applied: at or after the last change of the RC input before the lapse (applied between
    #   the two samples bracketing the change), and before t_dead;
    # - the lapse shows in the first RC_CHANNELS sample at trim (bracket lapse_prev < lapse <= lapse_at);
    # - the thrusters follow on the next tick (the motors are updated before t advances, the samples after),
    #   the throttle then slews to 0 within `slew`, and SERVO_OUTPUT_RAW comes every tick.
    f.wait_sim(t_dead + RC_OVERRIDE_TIME + 2 * dt + slew + 2.0, allowed_dead=("boat3",))   # + 2 s at trim
    rc = f.monitor.rc_samples(orphan, after=t_pre - 2.0)
    lapse = first_change([s for s in rc if s[0] > t_kill], _at_trim)
    assert lapse is not None, f"boat 3's RC input never back to trim: {rc[-5:]}"
    lapse_prev, lapse_at = lapse
    driven = [s for s in rc if s[0] < lapse_at]
    changes = [(a[0], b[0]) for a, b in zip(driven, driven[1:]) if a[1:] != b[1:]]
    assert changes, driven[-5:]                     # the daemon's commands vary while it flies
    applied_after = changes[-1][0]                  # the last override came after this sample
    print(f"orphan sysid {orphan}: RC input at trim {lapse_at - t_kill:.2f} s (sim) after the kill, "
          f"{lapse_at - applied_after:.2f} s after its last change of command")
    # not before its time (both stamps are whole milliseconds; 1 us absorbs their float rounding)
    assert lapse_at >= applied_after + RC_OVERRIDE_TIME - 1e-6, (applied_after, lapse)
    assert lapse_prev < t_dead + RC_OVERRIDE_TIME + dt, (t_dead, lapse)           # nor later
    after = f.monitor.servo_samples(orphan, after=t_kill)
    trim = first_change(after, _at_trim)
    assert trim is not None, f"boat 3's SERVO_OUTPUT_RAW never back to trim: {after[-5:]}"
    trim_prev, trim_at = trim
    print(f"orphan sysid {orphan}: servos at trim {trim_at - t_kill:.2f} s (sim) after the kill")
    assert trim_at > lapse_prev and trim_prev < lapse_at + dt + slew + dt, (lapse, trim, slew)
    assert all(_at_trim(s) for s in after if s[0] >= trim_at), after

    # nothing else crashed; 2 and 4 never left "none"; 5 and 6 keep flying re-attached (three more statuses
    # each, and ticks after the lapse)
    def three_more(b, since):
        return len(_statuses_after(f, b, since)) >= 3

    for b in (2, 4, 5, 6):
        wait_for(lambda: f.assert_alive(("boat3",)) or three_more(b, f.epoch + lapse_at), f"three statuses of boat {b}")
    for b in (2, 4):
        docs = _statuses_after(f, b, fleet_kill)
        assert {d["failsafe"] for d in docs} == {"none"}, [d["failsafe"] for d in docs]
    for b in (5, 6):
        docs = _statuses_after(f, b, first[b]["time"] - 1e-6)
        assert {d["failsafe"] for d in docs} == {"reattached"}, [d["failsafe"] for d in docs]
        assert docs[-1]["ticks"] > first[b]["ticks"], docs[-1]


# --------------------------------------------------------------------------------------------------------
def test_autopilot_link_cut_and_restored_without_restart(fleet):
    f = fleet()
    boat = 4
    relay = f.relay_boat(boat)
    f.start()
    f.wait_sim(f.warmup + 8.0)
    proc = f.proc(f.daemon_name(boat))
    pid = proc.pid
    assert relay.connections() == 1 and relay.accepted == 1
    before = f.status.latest(boat)
    assert before["failsafe"] == "none" and before["mode"] == "running"

    # the link stays cut until the daemon reports link_lost (no heartbeat for heartbeat_timeout_s, wall
    # seconds by design: AutopilotLink.alive), so the report is seen while the link is down
    wall_cut = time.monotonic()        # orders the statuses after the cut (arrival), measures nothing
    relay.cut()

    def lost():
        f.assert_alive()
        return next((d for d in f.status.history(boat, wall_cut) if d["failsafe"] == "link_lost"), None)
    wait_for(lost, f"boat {boat} reporting link_lost while its autopilot link is cut", 0.05)
    assert relay.connections() == 0
    wall_restore = time.monotonic()
    relay.restore()

    def back():
        f.assert_alive()
        docs = f.status.history(boat, wall_restore)
        return next((d for d in docs if d["failsafe"] == "none" and d["mode"] == "running"
                     and d["ticks"] > before["ticks"] and d["time"] is not None), None)
    again = wait_for(back, f"boat {boat} running again after the restore", 0.1)
    assert proc.poll() is None and proc.pid == pid             # not restarted
    assert relay.accepted >= 2 and relay.connections() >= 1    # it reconnected through the relay
    # ticks keep increasing after the reconnection, and it flies its own law on its own neighbour. Not "every
    # status none": on a loaded host the first ticks after the reconnection can find neighbour 2 older than
    # the timeout (the daemon's fleet clock restarts from the autopilot's telemetry), and boat 4 then
    # re-attaches to 2's neighbour for a tick and rejoins 2 through a blend of at least AUTO_OVER_MIN seconds
    t1 = again["ticks"]
    later = wait_for(lambda: next((d for d in f.status.history(boat, wall_restore) if d["ticks"] > t1 + 10
                                   and d["failsafe"] == "none"), None), "ticks increasing, failsafe none", 0.1)
    assert later["mode"] == "running"
    f.assert_alive()


# --------------------------------------------------------------------------------------------------------
def _zenoh_session(endpoint: str) -> zenoh.Session:
    """A peer session linked to ``endpoint`` only (gossip off: it learns no other peer), so that the one
    subscriber its publishers can match is that daemon's."""
    c = zenoh.Config()
    for k, v in (("mode", '"peer"'), ("connect/endpoints", f'["{endpoint}"]'), ("listen/endpoints", "[]"),
                 ("scouting/multicast/enabled", "false"), ("scouting/gossip/enabled", "false")):
        c.insert_json5(k, v)
    return zenoh.open(c)


def _bad_states(rng: random.Random, fleet: str, n: int) -> tuple[list[bytes], int, int]:
    """n payloads for usv/<fleet>/1/state: (payloads, how many are malformed, how many of unknown version)."""
    tag = fleet_tag(fleet)
    good = encode(NeighbourState(1, 0, 0, 1.0, 1, 2, 0.1, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, True), tag)
    out, malformed, version = [], 0, 0
    for i in range(n):
        kind = i % 5
        if kind == 0:                                      # truncated valid state
            p = good[:rng.randrange(1, len(good))]
        elif kind == 1:                                    # random bytes, version 1 first, wrong size
            p = bytes([1]) + rng.randbytes(rng.choice([rng.randrange(0, 54), rng.randrange(55, 200)]))
        elif kind == 2:                                    # right size, NaN position
            p = bytearray(good)
            p[19:23] = struct.pack("<f", math.nan)
            p = bytes(p)
        elif kind == 3:                                    # reserved flag bits
            p = bytes([good[0], 0xFE]) + good[2:]
        else:                                              # unknown schema version
            p = bytes([7]) + rng.randbytes(54)
            version += 1
            out.append(p)
            continue
        malformed += 1
        out.append(p)
    out.append(b"")
    return out, malformed + 1, version


def test_malformed_zenoh_and_mavlink_garbage_are_counted_and_ignored(fleet):
    f = fleet()
    boat = 2
    relay = f.relay_boat(boat)
    f.start()
    f.wait_sim(f.warmup + 15.0)

    # converged: within the fleet's networked acceptance tolerance (seed-6 `tolerance`: l 0.05 m, angle
    # 0.01 rad, what a follower holds over real links with 1 % throttle steps and bus latency, issue 4);
    # boat 2 (l-psi on the virtual leader, errors [l, psi]) is there from t ~ 10 s
    tol = (f.sc.tolerance_l, f.sc.tolerance_angle)

    def within(doc) -> bool:
        return all(e is not None and abs(e) < t for e, t in zip(doc["errors"], tol))

    def settled():
        f.assert_alive()
        d = f.status.latest(boat)
        return d if d["failsafe"] == "none" and within(d) else None
    s0 = wait_for(settled, f"boat {boat} converged (errors within {tol})", 0.2)
    rng = random.Random(4)
    payloads, n_malformed, n_version = _bad_states(rng, f.fleet, 100)
    # the fence: a well-formed state of another fleet on the same key, counted dropped_foreign (nothing else
    # sends one); put after the bad payloads on the same session and key, it arrives after all of them
    fence = encode(NeighbourState(1, 0, 0, 1.0, 1, 2, 0.1, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, True), fleet_tag("other"))
    wall0 = time.monotonic()              # orders the statuses after the garbage (arrival), measures nothing
    sess = _zenoh_session(f.zenoh_listen(boat))
    try:
        pub = sess.declare_publisher(f"usv/{f.fleet}/1/state", congestion_control=zenoh.CongestionControl.BLOCK)
        wait_for(lambda: pub.matching_status.matching, f"boat {boat}'s subscription known to the session")
        junk = 0
        for i, p in enumerate(payloads):
            pub.put(p)
            if i % 5 == 0:
                junk += relay.inject(garbage(rng, 200))
        pub.put(fence)
        assert junk >= 10

        def counted():
            f.assert_alive()
            d = f.status.latest(boat)
            return d if (d["bus"]["dropped_foreign"] > s0["bus"]["dropped_foreign"]
                         and d["autopilot"]["bad_data"] > s0["autopilot"]["bad_data"]) else None
        d = wait_for(counted, "the fence and the MAVLink garbage counted in the status", 0.2)
    finally:
        sess.close()
    print("bus", {k: d["bus"][k] - s0["bus"][k] for k in d["bus"]}, "autopilot",
          {k: d["autopilot"][k] - s0["autopilot"][k] for k in d["autopilot"]})
    # every payload reached the daemon's subscription (the fence came after them) and each is counted
    # once, by its kind; up to STATE_QUEUE (256) of them wait between two polls of the daemon's loop
    assert d["bus"]["dropped_foreign"] - s0["bus"]["dropped_foreign"] == 1, (s0["bus"], d["bus"])
    assert d["bus"]["dropped_malformed"] - s0["bus"]["dropped_malformed"] == n_malformed, (s0["bus"], d["bus"])
    assert d["bus"]["dropped_version"] - s0["bus"]["dropped_version"] == n_version, (s0["bus"], d["bus"])

    # and nothing changed for the controller: three more statuses, all flying, still converged
    wait_for(lambda: f.assert_alive() or sum(x["ticks"] > d["ticks"] for x in f.status.history(boat, wall0)) >= 3,
             "three statuses after the drops were counted", 0.2)
    docs = f.status.history(boat, wall0)
    assert {x["failsafe"] for x in docs} == {"none"} and {x["mode"] for x in docs} == {"running"}
    assert docs[-1]["ticks"] > d["ticks"]
    # never thrown off: the drops never reach the controller, whose errors stay within the tolerance
    assert all(within(x) for x in docs), [x["errors"] for x in docs]
    assert docs[-1]["neighbours"]["1"]["status"] == "fresh"
    f.assert_alive()


# --------------------------------------------------------------------------------------------------------
def test_sigterm_neutral_released_disarmed_exit_zero(fleet):
    f = fleet()
    assert f.daemon_policy()["disarm_on_exit"] is True
    f.start(daemon_overrides={4: {"disarm_on_exit": False}})
    # overrides that would never lapse within the test: trim can only come from the daemon's own exit
    for b in (4, 6):
        set_param(f.sitl_port(b), f.sysid(b), "RC_OVERRIDE_TIME", 30.0)
        set_message_interval(f.sitl_port(b), f.sysid(b), MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, TICK_HZ)
    dt = f.sitl_dt()
    slew = {b: _slew_s(f, b) for b in (4, 6)}
    # under load the requests can take several simulated seconds: the TICK_HZ window counts from the last ack
    f.wait_sim(max(f.warmup + 12.0, f.monitor.sim_time() + SERVO_WINDOW_S))

    stopped: tuple[str, ...] = ()
    for b, disarms in ((6, True), (4, False)):
        sysid = f.sysid(b)
        t_pre = f.monitor.sim_time()
        before = f.monitor.servo_samples(sysid, after=t_pre - 2.0)
        assert len(before) >= 5 and not all(_at_trim(s) for s in before), before
        assert f.monitor.armed(sysid) is True
        proc = f.proc(f.daemon_name(b))
        t_term = f.monitor.sim_time()       # at or before the SITL's time of the signal (the monitor lags)
        os.kill(proc.pid, signal.SIGTERM)
        stopped += (f.daemon_name(b),)
        try:
            rc = proc.wait(remaining())
        except Exception:
            raise AssertionError(f"boat {b}'s daemon did not exit after SIGTERM\n{f.logs_tail([f.daemon_name(b)])}")
        assert rc == 0, f.logs_tail([f.daemon_name(b)])
        # the daemon sent neutral, released the overrides (and disarmed) before it exited, and closed the
        # link gracefully (adapters.mavlink.AutopilotLink.close): the SITL applied all of it before t_exit
        t_exit = sim_time_after(f.sitl_port(b))
        # trim on the daemon's exit, not RC_OVERRIDE_TIME (30 s) later: the motors take the neutral input on
        # the next tick, the throttle slews to 0 within `slew`, and SERVO_OUTPUT_RAW comes every tick
        f.wait_sim(t_exit + dt + slew[b] + dt + 2.0, allowed_dead=stopped)      # + 2 s at trim
        after = f.monitor.servo_samples(sysid, after=t_term)
        trim = first_change(after, _at_trim)
        assert trim is not None, f"boat {b}: servos never at trim after SIGTERM: {after[-5:]}"
        trim_prev, trim_at = trim
        print(f"boat {b}: servos at trim {trim_at - t_term:.2f} s (sim) after SIGTERM, the exit seen at "
              f"{t_exit - t_term:.2f} s")
        assert trim_prev < t_exit + dt + slew[b] + dt, (t_term, t_exit, trim, slew[b])
        assert all(_at_trim(s) for s in after if s[0] >= trim_at), after
        # the heartbeats built after t_exit show the arming state the exit left
        hb = wait_for(lambda: f.monitor.heartbeat_samples(sysid, after=t_exit), f"a heartbeat of sysid {sysid}")
        armed = {bool(h[1] & MAV.MAV_MODE_FLAG_SAFETY_ARMED) for h in hb}
        assert armed == {not disarms}, (b, disarms, hb)
        assert "stopped (neutral, overrides released" in (f.tmp / "logs" / f"{f.daemon_name(b)}.log").read_text()
    f.assert_alive(stopped)
