"""End-to-end failsafes of ``usvctl run``: real SITL, leader and daemons as processes, real TCP/UDP and Zenoh
on 127.0.0.1, the SITL in real time at x3 (see fleet_harness.py).

seed-6 (config/fleets/seed-6.yaml): boat 1 virtual; 2 lpsi->1; 3 ll->1,2; 4 lpsi->2; 5 ll->3,4; 6 ll->3,5.
Real boats in file order 2, 3, 4, 5, 6 get SITL sysids 1..5 and ports base + 10 k (sitl.fleet_file).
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

from fleet_harness import MAV, LocalFleet, garbage, set_message_interval, set_param, wait_for
from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

SPEEDUP = 3.0
TRIM = 1500
RC_OVERRIDE_TIME = 3.0      # the SITL's (ArduPilot's) default, simulated seconds
SERVO_HZ = 10.0             # SERVO_OUTPUT_RAW rate asked for with MAV_CMD_SET_MESSAGE_INTERVAL
SERVO_WINDOW_S = 2.5        # simulated seconds at SERVO_HZ before the checks, which look back 2 s (>= 5 samples)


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


# --------------------------------------------------------------------------------------------------------
def test_killed_follower_dependents_fall_back_and_orphan_goes_neutral(fleet):
    f = fleet()
    policy, z = f.daemon_policy(), f.zenoh_thresholds()
    nb_timeout = policy.get("neighbour_timeout_s", 1.0)
    # seed-6: neighbour_timeout_s 1.0 + lost_after_s 3.0 = 4.0 s: a dead neighbour is unusable once its
    # token is gone (at once for a killed peer) or its newest state is older than stale_after_s (0.5 s) and
    # has been so for neighbour_timeout_s; lost_after_s bounds it even with a lingering token. The status
    # comes once a wall second, i.e. up to SPEEDUP simulated seconds later; 1 s for the ticks' jitter.
    bound = nb_timeout + z["lost_after_s"]
    assert bound == pytest.approx(4.0)
    status_slack = SPEEDUP * 1.0 + 1.0
    f.start()
    orphan = f.sysid(3)
    assert orphan == 2
    set_message_interval(f.sitl_port(3), orphan, MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, SERVO_HZ)

    # settled (errors ~1 cm at t = 20 s), and SERVO_HZ samples for a while whenever the ack came
    f.wait_sim(max(f.warmup + 25.0, f.monitor.sim_time() + SERVO_WINDOW_S))
    for b in f.real:
        assert f.status.latest(b)["failsafe"] == "none", f.status.latest(b)
    t_pre = f.monitor.sim_time()
    before = f.monitor.servo_samples(orphan, after=t_pre - 2.0)
    assert len(before) >= 5 and not all(_at_trim(s) for s in before), before   # boat 3 is being driven

    daemon3 = f.proc("boat3")
    t_kill = f.monitor.sim_time()
    fleet_kill = f.epoch + t_kill
    os.kill(daemon3.pid, signal.SIGKILL)
    assert daemon3.wait(5.0) == -signal.SIGKILL

    # dependents 5 (-> 4) and 6 (-> 5) fall back to l-psi
    def fell_back(b):
        return next((d for d in _statuses_after(f, b, fleet_kill) if d["failsafe"] == "fallback_lpsi"), None)

    first = {}
    for b in (5, 6):
        first[b] = wait_for(lambda: f.assert_alive(("boat3",)) or fell_back(b), 20.0, 0.1,
                            f"boat {b} failsafe fallback_lpsi")
        delay = first[b]["time"] - fleet_kill
        print(f"boat {b}: fallback_lpsi reported {delay:.2f} s (sim) after the kill (bound {bound + status_slack:g} s)")
        assert delay <= bound + status_slack, f"boat {b}: fallback reported {delay:.2f} s (sim) after the kill"
        assert first[b]["neighbours"]["3"]["status"] != "fresh", first[b]
        others = [j for j in first[b]["neighbours"] if j != "3"]
        assert [first[b]["neighbours"][j]["status"] for j in others] == ["fresh"], first[b]

    # the orphan's overrides lapse after RC_OVERRIDE_TIME: its thrusters at trim, and they stay there
    f.wait_sim(t_kill + RC_OVERRIDE_TIME + 4.0, allowed_dead=("boat3",))
    after = f.monitor.servo_samples(orphan, after=t_kill)
    trim_at = next((s[0] for s in after if _at_trim(s)), None)
    assert trim_at is not None, f"boat 3's SERVO_OUTPUT_RAW never back to trim: {after[-5:]}"
    print(f"orphan sysid {orphan}: servos at trim {trim_at - t_kill:.2f} s (sim) after the kill")
    assert t_kill + RC_OVERRIDE_TIME - 1.0 <= trim_at <= t_kill + RC_OVERRIDE_TIME + 1.5, (t_kill, trim_at, after)
    assert all(_at_trim(s) for s in after if s[0] >= trim_at), after

    # nothing else crashed; 2 and 4 never left "none"; 5 and 6 keep flying in fallback
    f.wait_sim(t_kill + 12.0, allowed_dead=("boat3",))
    t_end = f.epoch + f.monitor.sim_time()
    for b in (2, 4):
        docs = _statuses_after(f, b, fleet_kill)
        assert len(docs) >= 3 and {d["failsafe"] for d in docs} == {"none"}, [d["failsafe"] for d in docs]
    for b in (5, 6):
        docs = _statuses_after(f, b, first[b]["time"] - 1e-6)
        assert {d["failsafe"] for d in docs} == {"fallback_lpsi"}, [d["failsafe"] for d in docs]
        assert docs[-1]["ticks"] > first[b]["ticks"] and docs[-1]["time"] > t_end - 2 * SPEEDUP, docs[-1]


# --------------------------------------------------------------------------------------------------------
def test_autopilot_link_cut_and_restored_without_restart(fleet):
    f = fleet()
    boat = 4
    relay = f.relay_boat(boat)
    hb_timeout = f.daemon_policy().get("heartbeat_timeout_s", 2.0)   # wall seconds (AutopilotLink.alive)
    f.start()
    f.wait_sim(f.warmup + 8.0)
    proc = f.proc(f.daemon_name(boat))
    pid = proc.pid
    assert relay.connections() == 1 and relay.accepted == 1
    before = f.status.latest(boat)
    assert before["failsafe"] == "none" and before["mode"] == "running"

    wall_cut = time.monotonic()
    relay.cut()
    # link_lost while the link is down: within heartbeat_timeout_s + a status period (+1 s)
    lost = None
    deadline = wall_cut + 4.0
    while time.monotonic() < deadline:
        lost = lost or next((d for d in f.status.history(boat, wall_cut) if d["failsafe"] == "link_lost"), None)
        f.assert_alive()
        time.sleep(0.05)
    lost_during_cut = lost is not None
    during = len(f.status.history(boat, wall_cut))
    print(f"link_lost reported during the 4 s cut: {lost_during_cut}")
    wall_restore = time.monotonic()
    relay.restore()

    def back():
        f.assert_alive()
        docs = f.status.history(boat, wall_restore)
        return next((d for d in docs if d["failsafe"] == "none" and d["mode"] == "running"
                     and d["ticks"] > before["ticks"] and d["time"] is not None), None)
    again = wait_for(back, 20.0, 0.1, f"boat {boat} running again after the restore")
    lost = lost or next((d for d in f.status.history(boat, wall_cut) if d["failsafe"] == "link_lost"), None)
    assert lost is not None, "no status with failsafe link_lost"
    assert proc.poll() is None and proc.pid == pid             # not restarted
    assert relay.accepted >= 2 and relay.connections() >= 1    # it reconnected through the relay
    # ticks keep increasing after the reconnection
    t1 = again["ticks"]
    later = wait_for(lambda: next((d for d in f.status.history(boat, wall_restore) if d["ticks"] > t1 + 10), None),
                     10.0, 0.1, "ticks increasing")
    assert later["failsafe"] == "none"
    f.assert_alive()
    assert lost_during_cut, (f"link_lost was only reported after the link came back (heartbeat_timeout_s "
                             f"{hb_timeout} s, link cut for 4 s; {during} statuses of boat {boat} during the cut)")


# --------------------------------------------------------------------------------------------------------
def _zenoh_session(endpoint: str) -> zenoh.Session:
    c = zenoh.Config()
    for k, v in (("mode", '"peer"'), ("connect/endpoints", f'["{endpoint}"]'), ("listen/endpoints", "[]"),
                 ("scouting/multicast/enabled", "false")):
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

    def settled():
        f.assert_alive()
        d = f.status.latest(boat)
        return d if d["failsafe"] == "none" and max(abs(e) for e in d["errors"]) < 0.1 else None
    s0 = wait_for(settled, 30.0, 0.2, f"boat {boat} converged (errors < 0.1)")
    rng = random.Random(4)
    payloads, n_malformed, n_version = _bad_states(rng, f.fleet, 100)
    wall0 = time.monotonic()
    sess = _zenoh_session(f.zenoh_listen(boat))
    try:
        pub = sess.declare_publisher(f"usv/{f.fleet}/1/state")
        time.sleep(1.0)                    # the daemon's subscription reaches the new session
        junk = 0
        for i, p in enumerate(payloads):
            pub.put(p)
            if i % 5 == 0:
                junk += relay.inject(garbage(rng, 200))
            time.sleep(0.02)
        assert junk >= 10
        time.sleep(1.0)
    finally:
        sess.close()

    def counted():
        f.assert_alive()
        d = f.status.latest(boat)
        return d if (d["bus"]["dropped_malformed"] - s0["bus"]["dropped_malformed"] >= n_malformed // 2
                     and d["bus"]["dropped_version"] > s0["bus"]["dropped_version"]
                     and d["autopilot"]["bad_data"] > s0["autopilot"]["bad_data"]) else None
    try:
        d = wait_for(counted, 10.0, 0.2, "the drops counted in the status")
    except AssertionError:
        raise AssertionError(f"counters before {s0['bus']} {s0['autopilot']}, now "
                             f"{f.status.latest(boat)['bus']} {f.status.latest(boat)['autopilot']}") from None
    assert d["bus"]["dropped_malformed"] - s0["bus"]["dropped_malformed"] <= n_malformed
    print("bus", {k: d["bus"][k] - s0["bus"][k] for k in d["bus"]}, "autopilot",
          {k: d["autopilot"][k] - s0["autopilot"][k] for k in d["autopilot"]})

    f.wait_sim(f.monitor.sim_time() + 3 * SPEEDUP)
    docs = f.status.history(boat, wall0)
    assert len(docs) >= 4
    assert {d["failsafe"] for d in docs} == {"none"} and {d["mode"] for d in docs} == {"running"}
    assert docs[-1]["ticks"] > s0["ticks"] + 50
    worst = max(abs(e) for d in docs for e in d["errors"] if e is not None)
    assert worst < 0.25, [d["errors"] for d in docs]                 # never thrown off
    assert max(abs(e) for e in docs[-1]["errors"]) < 0.1, docs[-1]   # still converged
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
        set_message_interval(f.sitl_port(b), f.sysid(b), MAV.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, SERVO_HZ)
    # under load the four requests can take several simulated seconds: the SERVO_HZ window counts from the last ack
    f.wait_sim(max(f.warmup + 12.0, f.monitor.sim_time() + SERVO_WINDOW_S))

    stopped: tuple[str, ...] = ()
    for b, disarms in ((6, True), (4, False)):
        sysid = f.sysid(b)
        t_pre = f.monitor.sim_time()
        before = f.monitor.servo_samples(sysid, after=t_pre - 2.0)
        assert len(before) >= 5 and not all(_at_trim(s) for s in before), before
        assert f.monitor.armed(sysid) is True
        proc = f.proc(f.daemon_name(b))
        t_term = f.monitor.sim_time()
        w = time.monotonic()
        os.kill(proc.pid, signal.SIGTERM)
        stopped += (f.daemon_name(b),)
        try:
            rc = proc.wait(5.0)
        except Exception:
            raise AssertionError(f"boat {b}'s daemon still running 5 s after SIGTERM\n{f.logs_tail([f.daemon_name(b)])}")
        exit_wall = time.monotonic() - w
        print(f"boat {b}: exit status {rc} {exit_wall:.2f} s (wall) after SIGTERM")
        assert rc == 0, f.logs_tail([f.daemon_name(b)])
        f.wait_sim(t_term + 4.0, allowed_dead=stopped)
        after = f.monitor.servo_samples(sysid, after=t_term)
        trim_at = next((s[0] for s in after if _at_trim(s)), None)
        assert trim_at is not None, f"boat {b}: servos never at trim after SIGTERM: {after[-5:]}"
        # right away: on the daemon's exit, not RC_OVERRIDE_TIME (set to 30 s) later
        assert trim_at - t_term <= SPEEDUP * exit_wall + 1.5, (t_term, trim_at, exit_wall)
        print(f"boat {b}: servos at trim {trim_at - t_term:.2f} s (sim) after SIGTERM")
        assert all(_at_trim(s) for s in after if s[0] >= trim_at), after
        hb = f.monitor.heartbeat_samples(sysid, after=trim_at + 0.5)
        assert hb, "no heartbeat after the exit"
        armed = {bool(h[1] & MAV.MAV_MODE_FLAG_SAFETY_ARMED) for h in hb}
        assert armed == {not disarms}, (b, disarms, hb)
        assert "stopped (neutral, overrides released" in (f.tmp / "logs" / f"{f.daemon_name(b)}.log").read_text()
    f.assert_alive(stopped)
