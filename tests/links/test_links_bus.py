"""The neighbour bus over real Zenoh sessions on 127.0.0.1 (explicit tcp/tls endpoints, multicast
scouting off). Waits are bounded; nothing asserts on speed."""

from __future__ import annotations

import json
import math
import random
import signal
import struct
import time

import numpy as np
import pytest
import zenoh

from bus_helpers import free_port, polling, read_line, spawn_peer, wait_until
from usvctl.adapters.zenoh_bus import Bus, FleetLink, open_router, zenoh_config
from usvctl.config.bus import BusConfig
from usvctl.core.bus_messages import alive_key, formation_command_key, state_key, status_key
from usvctl.core.neighbours import FRESH, LOST, STALE
from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

FLEET = "alpha"
TAG = fleet_tag(FLEET)
DROPS = ("dropped_malformed", "dropped_version", "dropped_foreign", "dropped_old")


def st(boat: int, t: float, **kw) -> NeighbourState:
    base = dict(boat=boat, epoch=1, seq=0, stamp=t, x=10.0 + t, y=-5.0, theta=0.3, vx=1.0, vy=0.5,
                omega=0.05, ax=0.0, ay=0.0, alpha=0.0, accel_valid=False)
    base.update(kw)
    return NeighbourState(**base)


def listen_cfg(port: int, **kw) -> BusConfig:
    return BusConfig(fleet=FLEET, listen=(f"tcp/127.0.0.1:{port}",), **kw)


def connect_cfg(port: int, **kw) -> BusConfig:
    return BusConfig(fleet=FLEET, connect=(f"tcp/127.0.0.1:{port}",), **kw)


def raw_session(port: int) -> zenoh.Session:
    """A bare Zenoh session (an impostor or a test probe) connected to 127.0.0.1:port."""
    return zenoh.open(zenoh_config(connect_cfg(port)))


@pytest.fixture
def pair():
    """Boats 1 and 2, neighbours of each other, token seen both ways. Both listen (peers route only
    their own traffic: a third session that connects to boat 1 reaches boat 2 by gossip, which
    needs boat 2's listen endpoint); boat 2 connects to boat 1."""
    p, p2 = free_port(), free_port()
    a = Bus(listen_cfg(p), 1, [2])
    b = Bus(BusConfig(fleet=FLEET, listen=(f"tcp/127.0.0.1:{p2}",), connect=(f"tcp/127.0.0.1:{p}",)),
            2, [1])
    try:
        assert wait_until(lambda: a.alive(2) and b.alive(1)), "tokens not seen"
        yield a, b, p
    finally:
        b.close()
        a.close()


# ---- pub/sub ---------------------------------------------------------------------------------------

def test_peers_exchange_states_and_each_gets_exactly_its_neighbours():
    # boats 1 - 2 - 3 in a chain of neighbours, full mesh of links: every state is on the network,
    # each bus receives only its neighbours'
    ports = [free_port() for _ in range(3)]
    buses = []
    try:
        for i, nbs in ((1, [2]), (2, [1, 3]), (3, [2])):
            cfg = BusConfig(fleet=FLEET, listen=(f"tcp/127.0.0.1:{ports[i - 1]}",),
                            connect=tuple(f"tcp/127.0.0.1:{ports[j]}" for j in range(i - 1)))
            buses.append(Bus(cfg, i, nbs))
        b1, b2, b3 = buses
        assert wait_until(lambda: b1.alive(2) and b2.alive(1) and b2.alive(3) and b3.alive(2))
        spy_got = []
        spy = zenoh.open(zenoh_config(connect_cfg(ports[0])))
        spy_sub = spy.declare_subscriber(f"usv/{FLEET}/*/state", lambda s: spy_got.append(str(s.key_expr)))
        time.sleep(0.3)
        for k in range(20):
            for bus in buses:
                bus.publish_state(st(bus.boat, 100.0 + 0.02 * k))
        assert wait_until(lambda: b2.counters["received"] == 40 and b1.counters["received"] == 20
                          and b3.counters["received"] == 20)
        assert wait_until(lambda: len(spy_got) == 60)  # boat 3's states were on the network
        time.sleep(0.2)
        assert b1.counters["received"] == 20 and b3.counters["received"] == 20
        assert b2.counters["received"] == 40
        for bus in buses:
            c = bus.counters
            assert all(c[k] == 0 for k in DROPS + ("seq_gaps",)), c
        assert b1.last_state(2).seq == 19 and b3.last_state(2).seq == 19
        assert b2.last_state(1).seq == 19 and b2.last_state(3).seq == 19
        with pytest.raises(KeyError):
            b1.neighbour(3, 100.0)
        s, status = b1.neighbour(2, 100.38)
        assert status == FRESH and s.boat == 2 and math.isclose(s.x, 110.38, abs_tol=1e-4)
        spy_sub.undeclare()
        spy.close()
    finally:
        for bus in buses:
            bus.close()


def test_malformed_and_foreign_payloads_are_dropped_and_counted():
    p = free_port()
    with Bus(listen_cfg(p), 1, [2]) as a:
        imp = raw_session(p)
        try:
            tok = imp.liveliness().declare_token(alive_key(FLEET, 2))
            assert wait_until(lambda: a.alive(2))
            pub = imp.declare_publisher(state_key(FLEET, 2))
            time.sleep(0.2)
            good = encode(st(2, 50.0), TAG)
            nan = bytearray(good)
            nan[19:23] = struct.pack("<f", math.nan)
            inf_stamp = bytearray(good)
            inf_stamp[11:19] = struct.pack("<d", math.inf)
            v2 = bytearray(good)
            v2[0] = 2
            flags = bytearray(good)
            flags[1] = 0x40
            rng = random.Random(7)
            junk = [bytes([rng.choice([0, 3, 9])]) + rng.randbytes(n) for n in (0, 10, 54, 55, 120)]
            bad = {
                "dropped_malformed": [good[:20], good[:54], good + b"\0", bytes(nan), bytes(inf_stamp),
                                      bytes(flags), b""],
                "dropped_version": [bytes(v2), *junk],
                "dropped_foreign": [encode(st(2, 51.0), fleet_tag("bravo")),   # other fleet
                                    encode(st(5, 52.0), TAG)],                 # boat 5 on boat 2's key
            }
            for payloads in bad.values():
                for b in payloads:
                    pub.put(b)
            pub.put(good)
            assert wait_until(lambda: a.counters["received"] == 1)
            c = a.counters
            for k, payloads in bad.items():
                assert c[k] == len(payloads), (k, c)
            assert a.last_drop
            s, status = a.neighbour(2, 50.1)
            assert status == FRESH and s.stamp == 50.1
            pub.put(encode(st(2, 50.5, seq=1), TAG))    # the subscriber still works
            assert wait_until(lambda: a.counters["received"] == 2)
            pub.undeclare()
            tok.undeclare()
        finally:
            imp.close()


def test_old_states_dropped_and_sequence_gaps_counted(pair):
    a, b, p = pair
    imp = raw_session(p)      # publishes on boat 2's key alongside the real boat 2 (which is silent)
    try:
        time.sleep(0.2)
        for seq, t in ((0, 1.0), (1, 1.0), (5, 2.0), (6, 1.5), (7, 2.5)):
            imp.put(state_key(FLEET, 2), encode(st(2, t, seq=seq), TAG))
        assert wait_until(lambda: a.counters["received"] == 3)
        time.sleep(0.1)
        c = a.counters
        assert (c["received"], c["dropped_old"], c["seq_gaps"]) == (3, 2, 3), c
        assert a.last_state(2).seq == 7
    finally:
        imp.close()


def test_acceleration_estimated_when_not_sent_and_passed_through_when_sent(pair):
    a, b, _ = pair
    time.sleep(0.2)
    for k in range(10):                      # vx = 1 + 0.5 t, vy = -0.2 t, omega = 0.3 t
        t = 0.05 * k
        b.publish_state(st(2, 10.0 + t, vx=1 + 0.5 * t, vy=-0.2 * t, omega=0.3 * t))
    assert wait_until(lambda: a.counters["received"] == 10)
    s = a.last_state(2)
    assert not s.accel_valid
    assert (s.ax, s.ay, s.alpha) == pytest.approx((0.5, -0.2, 0.3), abs=1e-4)
    assert a.neighbour_report(10.45)["2"]["accel"] == "estimated"
    e, _ = a.neighbour(2, 10.65)            # extrapolated with the estimate
    assert e.vx == pytest.approx(1 + 0.5 * 0.65, abs=1e-4)
    # a gap longer than stale_after_s restarts the estimate
    b.publish_state(st(2, 20.0, vx=9.0))
    assert wait_until(lambda: a.counters["received"] == 11)
    assert (a.last_state(2).ax, a.last_state(2).alpha) == (0.0, 0.0)
    b.publish_state(st(2, 20.05, ax=-1.0, ay=0.25, alpha=0.125, accel_valid=True))
    assert wait_until(lambda: a.counters["received"] == 12)
    s = a.last_state(2)
    assert s.accel_valid and (s.ax, s.ay, s.alpha) == (-1.0, 0.25, 0.125)
    assert a.neighbour_report(20.1)["2"]["accel"] == "sent"


# ---- freshness -------------------------------------------------------------------------------------

def test_fresh_then_stale_by_timestamps_then_lost_when_the_peer_closes(pair):
    a, b, p = pair
    assert a.neighbour(2, 100.0) == (None, LOST)          # never heard
    assert a.neighbour_report(100.0)["2"]["status"] == LOST
    time.sleep(0.2)
    b.publish_state(st(2, 100.0))
    assert wait_until(lambda: a.last_state(2) is not None)
    assert a.neighbour(2, 100.2)[1] == FRESH
    assert a.neighbour(2, 100.5)[1] == FRESH              # stale_after_s inclusive
    assert a.neighbour(2, 99.8)[1] == FRESH               # sender's clock slightly ahead
    s, status = a.neighbour(2, 101.0)
    assert status == STALE and s is not None and s.stamp == 101.0
    assert a.neighbour(2, 103.0)[1] == STALE
    assert a.neighbour(2, 103.01) == (None, LOST)         # older than lost_after_s
    rep = a.neighbour_report(101.0)["2"]
    assert rep["status"] == STALE and rep["token"] is True and rep["age"] == pytest.approx(1.0)
    json.dumps(rep)
    b.close()                                             # token withdrawn with the session
    assert wait_until(lambda: not a.alive(2), timeout=5.0)
    assert a.neighbour(2, 100.1) == (None, LOST)          # lost although its last state is recent
    assert a.last_state(2).stamp == 100.0
    assert a.counters["liveliness_events"] >= 2
    # boat 2 restarts with its clock behind: a new life, not a stale duplicate
    with Bus(connect_cfg(p), 2, [1]) as b2:
        assert wait_until(lambda: a.alive(2))
        time.sleep(0.2)
        b2.publish_state(st(2, 50.0))
        assert wait_until(lambda: a.counters["received"] == 2)
        assert a.neighbour(2, 50.1)[1] == FRESH and a.last_state(2).seq == 0
        assert a.counters["dropped_old"] == 0


def test_frozen_peer_is_stale_by_timestamps_and_lost_when_its_lease_ends():
    # a frozen process keeps its TCP link open: only timestamps tell, until the Zenoh lease
    # (transport/link/tx/lease, here 2 s instead of the default 10 s) ends and its token goes
    p = free_port()
    with Bus(listen_cfg(p, lease_s=2.0), 1, [7]) as a:
        child = spawn_peer("publish", FLEET, "7", f"tcp/127.0.0.1:{p}", "2.0")
        try:
            read_line(child, "ready")
            assert wait_until(lambda: a.neighbour(7, time.time())[1] == FRESH, timeout=10.0)
            child.send_signal(signal.SIGSTOP)
            seen_stale_alive = wait_until(
                lambda: a.alive(7) and a.neighbour(7, time.time())[1] == STALE, timeout=5.0)
            lost = wait_until(lambda: not a.alive(7), timeout=8.0)   # well under the default 10 s
            assert seen_stale_alive, "never stale while the token was still alive"
            assert lost, "token of the frozen peer still alive after 8 s with a 2 s lease"
            assert a.neighbour(7, a.last_state(7).stamp)[1] == LOST
        finally:
            child.kill()
            child.wait(timeout=10)


# ---- statuses, formation commands and queries ------------------------------------------------------

def test_status_documents_and_the_fleet_status_helper(pair):
    a, b, p = pair
    got = []
    ground_cfg = BusConfig(fleet=FLEET, listen=(f"tcp/127.0.0.1:{free_port()}",),
                           connect=(f"tcp/127.0.0.1:{p}",))     # listens: reachable by the probe
    with FleetLink(ground_cfg) as ground:
        ground.watch_statuses()
        imp = raw_session(p)
        try:
            time.sleep(0.3)
            b.publish_status({"mode": "formation", "law": "lpsi", "errors": [0.1, math.nan],
                              "saturation": np.float64(0.25), "forces": np.array([1.0, 2.0]),
                              "neighbours": b.neighbour_report(0.0), "failsafe": None})
            imp.put(status_key(FLEET, 9), b"not json")
            imp.put(status_key(FLEET, 9), b"[1, 2]")
            imp.put(status_key(FLEET, 9), b"\xff\xfe")
            a.publish_status({"mode": "hold"})
            assert wait_until(lambda: got.extend(ground.statuses()) or (len(got) == 2
                                                                        and ground.counters["status_dropped"] == 3))
        finally:
            imp.close()
    docs = dict(got)
    assert docs[2] == {"mode": "formation", "law": "lpsi", "errors": [0.1, None], "saturation": 0.25,
                       "forces": [1.0, 2.0], "failsafe": None,
                       "neighbours": {"1": {"status": "lost", "age": None, "token": True, "seq": None,
                                            "epoch": None, "accel": None}}}
    assert docs[1] == {"mode": "hold"}


def test_formation_commands_validated_dropped_and_counted(pair):
    a, b, p = pair
    got_a, got_b = [], []
    with FleetLink(connect_cfg(p)) as ground:
        imp = raw_session(p)
        try:
            time.sleep(0.3)
            with pytest.raises(ValueError, match="profile"):
                ground.publish_formation({"shape": "tri", "at": 1.0, "epoch": 1, "profile": "jump"})
            for junk in (b"{", b"[1]", json.dumps({"shape": "tri", "at": 1.0}).encode(),
                         json.dumps({"shape": "tri", "at": "noon", "epoch": 1}).encode(), b"\xff"):
                imp.put(formation_command_key(FLEET), junk)
            sent = ground.publish_formation({"shape": "triangle", "at": 120, "over": 30,
                                             "profile": "values", "epoch": 4})
            second = ground.publish_formation({"shape": "line", "at": 130, "epoch": 5})
            assert wait_until(lambda: got_a.extend(a.take_formation_commands()) or got_b.extend(
                b.take_formation_commands()) or (len(got_a) == 2 and len(got_b) == 2))
        finally:
            imp.close()
    assert sent == {"shape": "triangle", "at": 120.0, "over": 30.0, "profile": "values", "epoch": 4}
    assert got_a == [sent, second] and got_b == [sent, second]    # every boat, each once, in order
    assert a.take_formation_commands() == []                      # taken means gone
    for bus in (a, b):
        assert bus.counters["formation_dropped"] == 5 and bus.counters["formation_received"] == 2


def test_formation_queryable(pair):
    """Queries are answered from the owner's loop (``poll``), here a thread that polls both buses."""
    a, b, p = pair
    a.serve_formation(lambda: {"shape": "rectangle", "epoch": 2, "at": 0.0})

    def broken():
        raise RuntimeError("no formation yet")

    b.serve_formation(broken)
    with FleetLink(connect_cfg(p)) as ground, polling(a, b):
        time.sleep(0.3)
        assert ground.query_formation(timeout=2.0) == {1: {"shape": "rectangle", "epoch": 2, "at": 0.0}}
        assert ground.counters["query_errors"] == 1
        b.serve_formation(lambda: {"shape": "line", "epoch": 3})   # replaces the provider
        assert ground.query_formation(boat=2, timeout=2.0) == {2: {"shape": "line", "epoch": 3}}
        assert ground.query_formation(timeout=2.0).keys() == {1, 2}
    assert a.counters["queries_served"] == 2 and b.counters["query_errors"] == 1


# ---- client mode, TLS, authentication --------------------------------------------------------------

def test_client_mode_through_a_router_session():
    p = free_port()
    with open_router(BusConfig(fleet=FLEET, mode="router", listen=(f"tcp/127.0.0.1:{p}",))):
        cfg = BusConfig(fleet=FLEET, mode="client", connect=(f"tcp/127.0.0.1:{p}",))
        with Bus(cfg, 1, [2]) as a, Bus(cfg, 2, [1]) as b:
            assert wait_until(lambda: a.alive(2) and b.alive(1))
            # routes through the router are declared asynchronously: warm up until each side hears the other
            warm = iter(range(10**6))

            def heard_each_other():
                k = next(warm)
                b.publish_state(st(2, 1.0 + 0.001 * k))
                a.publish_state(st(1, 1.0 + 0.001 * k))
                return a.counters["received"] >= 1 and b.counters["received"] >= 1

            assert wait_until(heard_each_other, period=0.05)
            time.sleep(0.1)
            base_a, base_b = a.counters["received"], b.counters["received"]
            for k in range(5):
                b.publish_state(st(2, 5.0 + 0.02 * k))
                a.publish_state(st(1, 5.0 + 0.02 * k))
            assert wait_until(lambda: a.counters["received"] == base_a + 5 and b.counters["received"] == base_b + 5)
            assert a.neighbour(2, 5.1)[1] == FRESH
            b.close()
            assert wait_until(lambda: not a.alive(2))
            assert a.neighbour(2, 5.1) == (None, LOST)


def test_router_command_line_serves_clients_and_stops_on_sigterm():
    import subprocess
    import sys
    p = free_port()
    router = subprocess.Popen([sys.executable, "-m", "usvctl", "router", "--name", FLEET,
                               "--listen", f"tcp/127.0.0.1:{p}"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        read_line(router, "router for fleet alpha")
        cfg = BusConfig(fleet=FLEET, mode="client", connect=(f"tcp/127.0.0.1:{p}",))
        with Bus(cfg, 1, [2]) as a, Bus(cfg, 2, [1]) as b:
            assert wait_until(lambda: a.alive(2) and b.alive(1))
            time.sleep(0.2)
            b.publish_state(st(2, 1.0))
            assert wait_until(lambda: a.counters["received"] == 1)
        router.send_signal(signal.SIGTERM)
        router.communicate(timeout=30)
        assert router.returncode == 0
    finally:
        if router.poll() is None:
            router.kill()
            router.communicate(timeout=10)


def tls_cfg(pki, cert: str | None, user: str | None, password: str | None, *, port: int,
            listen: bool, root_ca: str = "fleet-ca.pem") -> BusConfig:
    m = {"tls": {"root_ca": root_ca, "mutual": cert is not None, "verify_name": True}}
    if cert:
        m["tls"].update(certificate=f"{cert}.pem", private_key=f"{cert}.key")
    if user:
        m["auth"] = {"user": user, "password": password}
    if listen:
        m["listen"] = [f"tls/127.0.0.1:{port}"]
        m["auth"]["dictionary_file"] = "users.txt"
    else:
        m["connect"] = [f"tls/127.0.0.1:{port}"]
    return BusConfig.from_mapping(m, "test", fleet=FLEET, base_dir=pki)


INTRUDERS = {
    "wrong password": ("boat2", "boat2", "guess"),
    "unknown user": ("boat2", "mallory", "s3cret-2"),
    "certificate of another CA": ("rogue", "boat2", "s3cret-2"),
    "no credentials": (None, None, None),
}


def test_tls_and_user_password_authorised_peer_delivers_unauthorised_cannot(pki):
    p = free_port()
    with Bus(tls_cfg(pki, "boat1", "boat1", "s3cret-1", port=p, listen=True), 1, [2]) as a:
        for name, (cert, user, pw) in INTRUDERS.items():
            with Bus(tls_cfg(pki, cert, user, pw, port=p, listen=False), 2, []) as intruder:
                for k in range(50):                      # 1 s of states at 50 Hz, as boat 2
                    intruder.publish_state(st(2, 1.0 + 0.02 * k))
                    time.sleep(0.02)
                time.sleep(0.3)
                assert intruder.session.info.peers_zid() == [], name
            c = a.counters
            assert c["received"] == 0 and all(c[k] == 0 for k in DROPS), (name, c)
            assert a.last_state(2) is None and not a.alive(2), name
            assert a.neighbour(2, 1.5) == (None, LOST), name
        with Bus(tls_cfg(pki, "boat2", "boat2", "s3cret-2", port=p, listen=False), 2, [1]) as b:
            assert wait_until(lambda: a.alive(2) and b.alive(1), timeout=10.0)
            time.sleep(0.2)
            b.publish_state(st(2, 3.0))
            assert wait_until(lambda: a.counters["received"] == 1)
            assert a.neighbour(2, 3.1)[1] == FRESH
            assert [str(link.dst).split("/")[0] for link in b.session.info.links()] == ["tls"]


# ---- lifecycle -------------------------------------------------------------------------------------

def test_no_router_or_busy_port_is_a_connection_error():
    with pytest.raises(ConnectionError, match="client mode"):
        Bus(BusConfig(fleet=FLEET, mode="client", connect=(f"tcp/127.0.0.1:{free_port()}",)), 1, [2])
    p = free_port()
    with Bus(listen_cfg(p), 1, [2]):
        with pytest.raises(ConnectionError, match="listen"):
            Bus(listen_cfg(p), 2, [1])


def test_close_is_idempotent_and_the_bus_refuses_use_after_close():
    p = free_port()
    bus = Bus(listen_cfg(p), 1, [2])
    bus.close()
    bus.close()
    assert bus.closed and bus.session.is_closed()
    with pytest.raises(RuntimeError):
        bus.publish_state(st(1, 0.0))
    with pytest.raises(RuntimeError):
        bus.serve_formation(dict)


def test_bad_boat_ids_refused_before_opening_a_session():
    cfg = listen_cfg(free_port())
    for boat, nbs in ((256, []), (-1, []), (1, [1]), (1, [300]), (True, [])):
        with pytest.raises(ValueError):
            Bus(cfg, boat, nbs)


@pytest.mark.parametrize("mode, marker", [("exit-close", "closed"), ("exit-forgot", "done")])
def test_a_process_using_the_bus_exits_promptly(mode, marker):
    # exit-close: closes its buses; exit-forgot: never closes them (the bus declares no Python callback,
    # so no Zenoh thread holds the interpreter; a callback subscriber would make it wait forever)
    child = spawn_peer(mode, str(free_port()))
    try:
        out, err = child.communicate(timeout=30)
    except Exception:
        child.kill()
        child.communicate(timeout=10)
        raise AssertionError(f"{mode}: the process did not exit within 30 s")
    assert child.returncode == 0, err[-2000:]
    assert marker in out


def test_a_process_using_the_bus_exits_promptly_on_sigterm():
    child = spawn_peer("exit-sigterm", str(free_port()))
    try:
        read_line(child, "ready")
        child.send_signal(signal.SIGTERM)
        out, err = child.communicate(timeout=30)
    except Exception:
        child.kill()
        child.communicate(timeout=10)
        raise
    assert child.returncode == 0, err[-2000:]
