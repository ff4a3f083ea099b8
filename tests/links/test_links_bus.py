"""The neighbour bus over real Zenoh sessions on 127.0.0.1 (explicit tcp/tls endpoints, multicast
scouting off). Nothing asserts on speed and nothing sleeps to synchronise: a test publishes once the route
exists (bus_helpers.wait_routed, settle), waits for the event it needs, and checks that something did not
arrive only after a probe sent later on the same path did (delivery is in order on a link). The only
bound on wall time is the test's overall timeout (tests/waiting.py)."""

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

from bus_helpers import free_port, polling, read_line, remaining, settle, spawn_peer, wait_for, wait_routed
from usvctl.adapters.zenoh_bus import Bus, FleetLink, open_router, zenoh_config
from usvctl.config.bus import BusConfig
from usvctl.core.bus_messages import alive_key, formation_command_key, formation_query_key, state_key, status_key
from usvctl.core.neighbours import FRESH, LOST, STALE
from usvctl.core.state_codec import NeighbourState, decode, encode, fleet_tag

FLEET = "alpha"
TAG = fleet_tag(FLEET)
# A bus's states go out express, at REAL_TIME priority, with CongestionControl.DROP (freshness before
# completeness): in a burst, a state finds the priority's transmission queue (one batch) still full and is
# dropped, the more so on a loaded machine. So a test that counts states publishes the next one once the
# previous one has arrived, and the test's own sessions put with BLOCK.
BLOCK = zenoh.CongestionControl.BLOCK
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


def answered_over(asker: Bus, server: Bus, what: str) -> None:
    """A formation query from ``asker``'s session answered by ``server`` (polled meanwhile), repeated until a
    reply comes. The reply travels the server -> asker link, in order after everything the server's session
    sent on it before (states at a higher priority, drained first): once it is here, so is any state the
    server published earlier that was routed to the asker. And a reply means the server's declarations reached
    the asker over their link (its queryable is declared after its subscribers, on the same link)."""
    def answered():
        with polling(server):
            replies = list(asker.session.get(formation_query_key(FLEET, server.boat), timeout=remaining(),
                                             priority=zenoh.Priority.REAL_TIME, express=True))
        return any(r.ok is not None for r in replies)
    wait_for(answered, what)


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
        wait_for(lambda: a.alive(2) and b.alive(1), "the tokens of boats 1 and 2 seen both ways")
        wait_routed(b.session, state_key(FLEET, 2), "boat 2 -> boat 1")     # each the other's only subscriber
        wait_routed(a.session, state_key(FLEET, 1), "boat 1 -> boat 2")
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
        for bus in buses:
            bus.serve_formation(lambda: {"shape": "line"})      # answers the fence queries
        wait_for(lambda: b1.alive(2) and b2.alive(1) and b2.alive(3) and b3.alive(2), "the neighbours' tokens")
        spy = zenoh.open(zenoh_config(connect_cfg(ports[0])))
        spy_sub = spy.declare_subscriber(f"usv/{FLEET}/*/state", zenoh.handlers.RingChannel(1 << 16))
        spy_got: list[tuple[int, int]] = []      # (boat, seq) of every state the spy saw

        def spy_poll():
            while (sample := spy_sub.try_recv()) is not None:
                s = decode(sample.payload.to_bytes(), TAG)
                spy_got.append((s.boat, s.seq))
            return spy_got

        links = {1: [2], 2: [1, 3], 3: [2]}       # receiver -> the neighbours it subscribes to

        def publish_round():
            return {bus.boat: bus.publish_state(st(bus.boat, 1.0 + 1e-4 * bus.counters["published_states"]))
                    for bus in buses}

        def round_arrived(seqs):
            spy_poll()
            return (all(buses[r - 1].last_state(n) is not None and buses[r - 1].last_state(n).seq == seqs[n]
                        for r, ns in links.items() for n in ns)
                    and all((boat, seq) in spy_got for boat, seq in seqs.items()))

        # warm-up: until the newest round has reached every neighbour and the spy; and b1, b3 know each
        # other's declarations (a wrongly wide subscription of either would be served from here on)
        warm = settle(publish_round, round_arrived, "a round of states at every neighbour and at the spy")
        answered_over(b1, b3, "boat 3 answering boat 1")
        answered_over(b3, b1, "boat 1 answering boat 3")
        base = {bus.boat: bus.counters["received"] for bus in buses}
        for k in range(20):
            seqs = {bus.boat: bus.publish_state(st(bus.boat, 100.0 + 0.02 * k)) for bus in buses}
            assert seqs == {n: warm[n] + 1 + k for n in (1, 2, 3)}
            wait_for(lambda: round_arrived(seqs), f"round {k} of the states at every neighbour and the spy")
        assert all((3, warm[3] + 1 + k) in spy_got for k in range(20))   # boat 3's states were on the network
        # boat 3's states would reach boat 1 (and boat 1's boat 3) on their direct link: the replies of a
        # query sent after them on it are here, so is whatever they published before
        answered_over(b1, b3, "boat 3 answering boat 1 after its states")
        answered_over(b3, b1, "boat 1 answering boat 3 after its states")
        assert b1.counters["received"] - base[1] == 20 and b3.counters["received"] - base[3] == 20
        assert b2.counters["received"] - base[2] == 40
        for bus in buses:
            c = bus.counters
            assert all(c[k] == 0 for k in DROPS + ("seq_gaps",)), c
        assert b1.last_state(2).seq == b3.last_state(2).seq == warm[2] + 20
        assert b2.last_state(1).seq == warm[1] + 20 and b2.last_state(3).seq == warm[3] + 20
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
            wait_for(lambda: a.alive(2), "the impostor's token")
            pub = imp.declare_publisher(state_key(FLEET, 2), congestion_control=BLOCK)
            wait_for(lambda: pub.matching_status.matching, "boat 1's subscription known to the impostor")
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
            pub.put(good)                                 # last: once it is in, every drop before it is counted
            wait_for(lambda: a.counters["received"] == 1, "the good state after the bad ones")
            c = a.counters
            for k, payloads in bad.items():
                assert c[k] == len(payloads), (k, c)
            assert a.last_drop
            s, status = a.neighbour(2, 50.1)
            assert status == FRESH and s.stamp == 50.1
            pub.put(encode(st(2, 50.5, seq=1), TAG))    # the subscriber still works
            wait_for(lambda: a.counters["received"] == 2, "a good state after the drops")
            pub.undeclare()
            tok.undeclare()
        finally:
            imp.close()


def test_old_states_dropped_and_sequence_gaps_counted(pair):
    a, b, p = pair
    imp = raw_session(p)      # publishes on boat 2's key alongside the real boat 2 (which is silent)
    try:
        wait_routed(imp, state_key(FLEET, 2), "the impostor -> boat 1")
        for seq, t in ((0, 1.0), (1, 1.0), (5, 2.0), (6, 1.5), (7, 2.5)):
            imp.put(state_key(FLEET, 2), encode(st(2, t, seq=seq), TAG), congestion_control=BLOCK)
        # the third accepted state is the last one put: when it is in, so are the two dropped before it
        wait_for(lambda: a.counters["received"] == 3, "the last state put (the third accepted)")
        c = a.counters
        assert (c["received"], c["dropped_old"], c["seq_gaps"]) == (3, 2, 3), c
        assert a.last_state(2).seq == 7
    finally:
        imp.close()


def test_acceleration_estimated_when_not_sent_and_passed_through_when_sent(pair):
    a, b, _ = pair
    for k in range(10):                      # vx = 1 + 0.5 t, vy = -0.2 t, omega = 0.3 t
        t = 0.05 * k
        b.publish_state(st(2, 10.0 + t, vx=1 + 0.5 * t, vy=-0.2 * t, omega=0.3 * t))
        wait_for(lambda: a.counters["received"] == k + 1, f"state {k}")
    s = a.last_state(2)
    assert not s.accel_valid
    assert (s.ax, s.ay, s.alpha) == pytest.approx((0.5, -0.2, 0.3), abs=1e-4)
    assert a.neighbour_report(10.45)["2"]["accel"] == "estimated"
    e, _ = a.neighbour(2, 10.65)            # extrapolated with the estimate
    assert e.vx == pytest.approx(1 + 0.5 * 0.65, abs=1e-4)
    # a gap longer than stale_after_s restarts the estimate
    b.publish_state(st(2, 20.0, vx=9.0))
    wait_for(lambda: a.counters["received"] == 11, "the state after the gap")
    assert (a.last_state(2).ax, a.last_state(2).alpha) == (0.0, 0.0)
    b.publish_state(st(2, 20.05, ax=-1.0, ay=0.25, alpha=0.125, accel_valid=True))
    wait_for(lambda: a.counters["received"] == 12, "the state with its acceleration")
    s = a.last_state(2)
    assert s.accel_valid and (s.ax, s.ay, s.alpha) == (-1.0, 0.25, 0.125)
    assert a.neighbour_report(20.1)["2"]["accel"] == "sent"


# ---- freshness -------------------------------------------------------------------------------------

def test_fresh_then_stale_by_timestamps_then_lost_when_the_peer_closes(pair):
    a, b, p = pair
    assert a.neighbour(2, 100.0) == (None, LOST)          # never heard
    assert a.neighbour_report(100.0)["2"]["status"] == LOST
    b.publish_state(st(2, 100.0))
    wait_for(lambda: a.last_state(2) is not None, "boat 2's state")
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
    wait_for(lambda: not a.alive(2), "boat 2's token withdrawn")
    assert a.neighbour(2, 100.1) == (None, LOST)          # lost although its last state is recent
    assert a.last_state(2).stamp == 100.0
    assert a.counters["liveliness_events"] >= 2
    # boat 2 restarts with its clock behind: a new life, not a stale duplicate
    with Bus(connect_cfg(p), 2, [1]) as b2:
        wait_for(lambda: a.alive(2), "the restarted boat 2's token")
        wait_routed(b2.session, state_key(FLEET, 2), "the restarted boat 2 -> boat 1")
        b2.publish_state(st(2, 50.0))
        wait_for(lambda: a.counters["received"] == 2, "the restarted boat 2's state")
        assert a.neighbour(2, 50.1)[1] == FRESH and a.last_state(2).seq == 0
        assert a.counters["dropped_old"] == 0


def test_frozen_peer_is_stale_by_timestamps_and_lost_when_its_lease_ends():
    # a frozen process keeps its TCP link open: only timestamps tell, until the Zenoh lease it announced
    # (transport/link/tx/lease) ends and its token goes. Two peers are frozen together: boat 7 announced
    # 2 s (instead of the default 10 s), boat 8 60 s, longer than this test. 7's token goes and 8's stays:
    # the loss is 7's own lease, not a closed link nor the listener's lease. The order of the two events is
    # the check, not a wall-clock bound.
    p = free_port()
    with Bus(listen_cfg(p, lease_s=2.0), 1, [7, 8]) as a:
        short = spawn_peer("publish", FLEET, "7", f"tcp/127.0.0.1:{p}", "2.0")
        long_ = spawn_peer("publish", FLEET, "8", f"tcp/127.0.0.1:{p}", "60.0")
        try:
            read_line(short, "ready")
            read_line(long_, "ready")
            wait_for(lambda: all(a.neighbour(b, time.time())[1] == FRESH for b in (7, 8)), "boats 7 and 8 fresh")
            short.send_signal(signal.SIGSTOP)
            long_.send_signal(signal.SIGSTOP)
            wait_for(lambda: a.neighbour(8, time.time())[1] == STALE, "the frozen boat 8 stale by its timestamps")
            assert a.alive(8), "boat 8's token gone while its 60 s lease runs"     # only the timestamps tell
            wait_for(lambda: not a.alive(7), "the token of the frozen boat 7 gone with its 2 s lease")
            assert a.alive(8), "boat 8's token went with boat 7's"
            assert a.neighbour(7, a.last_state(7).stamp)[1] == LOST
            long_.kill()                  # and boat 8's token can go too: its link closes with the process
            wait_for(lambda: not a.alive(8), "the token of boat 8 gone with its process")
        finally:
            for child in (short, long_):
                child.kill()
                child.wait(timeout=30)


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
            for session, boat in ((a.session, 1), (b.session, 2), (imp, 9)):    # the ground link: their only subscriber
                wait_routed(session, status_key(FLEET, boat), f"statuses of {boat} -> the ground link")
            b.publish_status({"mode": "formation", "law": "lpsi", "errors": [0.1, math.nan],
                              "saturation": np.float64(0.25), "forces": np.array([1.0, 2.0]),
                              "neighbours": b.neighbour_report(0.0), "failsafe": None})
            for junk in (b"not json", b"[1, 2]", b"\xff\xfe"):
                imp.put(status_key(FLEET, 9), junk, congestion_control=BLOCK)
            a.publish_status({"mode": "hold"})
            wait_for(lambda: got.extend(ground.statuses())
                     or (len(got) == 2 and ground.counters["status_dropped"] == 3),
                     "two statuses and three drops at the ground link")
        finally:
            imp.close()
    docs = dict(got)
    assert docs[2] == {"mode": "formation", "law": "lpsi", "errors": [0.1, None], "saturation": 0.25,
                       "forces": [1.0, 2.0], "failsafe": None,
                       "neighbours": {"1": {"status": "lost", "age": None, "token": True, "seq": None,
                                            "epoch": None, "accel": None}}}
    assert docs[1] == {"mode": "hold"}


def _probe(source: str, k: int) -> dict:
    return {"shape": f"probe-{source}", "at": 0.0, "over": "auto", "profile": "slots", "epoch": k}


def test_formation_commands_validated_dropped_and_counted(pair):
    a, b, p = pair
    got = {1: [], 2: []}
    with FleetLink(connect_cfg(p)) as ground:
        imp = raw_session(p)
        try:
            def take():
                for bus in (a, b):
                    got[bus.boat].extend(bus.take_formation_commands())
                return got

            rounds = iter(range(1, 0xFFFF))

            def put_probes(k=None):
                k = next(rounds) if k is None else k
                ground.publish_formation(_probe("ground", k))
                imp.put(formation_command_key(FLEET), json.dumps(_probe("imp", k)).encode(), congestion_control=BLOCK)
                return k

            def probes_in(k):
                take()
                return all(_probe(src, k) in got[boat] for src in ("ground", "imp") for boat in (1, 2))

            # two subscribers (boats 1 and 2) of one key: matching cannot tell that both are known, so both
            # publishers warm up until their newest probe has reached both
            settle(put_probes, probes_in, "the ground link's and the impostor's probes at both boats")
            with pytest.raises(ValueError, match="profile"):
                ground.publish_formation({"shape": "tri", "at": 1.0, "epoch": 1, "profile": "jump"})
            for junk in (b"{", b"[1]", json.dumps({"shape": "tri", "at": 1.0}).encode(),
                         json.dumps({"shape": "tri", "at": "noon", "epoch": 1}).encode(), b"\xff"):
                imp.put(formation_command_key(FLEET), junk, congestion_control=BLOCK)
            sent = ground.publish_formation({"shape": "triangle", "at": 120, "over": 30,
                                             "profile": "values", "epoch": 4})
            second = ground.publish_formation({"shape": "line", "at": 130, "epoch": 5})
            put_probes(0xFFFF)              # after the junk on the impostor's path, after `second` on the ground's
            wait_for(lambda: probes_in(0xFFFF), "the last probes at both boats")
        finally:
            imp.close()
    assert sent == {"shape": "triangle", "at": 120.0, "over": 30.0, "profile": "values", "epoch": 4}
    for boat, bus in ((1, a), (2, b)):
        commands = [c for c in got[boat] if not c["shape"].startswith("probe-")]
        assert commands == [sent, second], boat                       # every boat, each once, in order
        c = bus.counters
        assert c["formation_dropped"] == 5 and c["formation_received"] == len(got[boat]), (boat, c)
    assert a.take_formation_commands() == []                          # taken means gone


def test_formation_queryable(pair):
    """Queries are answered from the owner's loop (``poll``), here a thread that polls both buses."""
    a, b, p = pair
    a.serve_formation(lambda: {"shape": "rectangle", "epoch": 2, "at": 0.0})

    def broken():
        raise RuntimeError("no formation yet")

    b.serve_formation(broken)
    with FleetLink(connect_cfg(p)) as ground, polling(a, b):
        # a query ends when every queryable the ground link knows has answered (no wall-clock bound on the
        # answers: remaining() is the test's deadline); until it knows both, some queries reach one boat
        asked = []

        def ask(boat=None):
            errors = ground.counters["query_errors"]
            got = ground.query_formation(boat=boat, timeout=remaining())
            asked.append((got, ground.counters["query_errors"] - errors))
            return asked[-1]

        first = wait_for(lambda: (r := ask())[1] == 1 and 1 in r[0] and r, "boat 1's formation and boat 2's error")
        assert first == ({1: {"shape": "rectangle", "epoch": 2, "at": 0.0}}, 1)
        b.serve_formation(lambda: {"shape": "line", "epoch": 3})   # replaces the provider
        assert ask(boat=2) == ({2: {"shape": "line", "epoch": 3}}, 0)
        assert ask()[0].keys() == {1, 2}
    assert a.counters["queries_served"] == sum(1 in got for got, _ in asked)
    assert b.counters["query_errors"] == sum(errors for _, errors in asked) and b.counters["queries_served"] == 2


# ---- client mode, TLS, authentication --------------------------------------------------------------

def test_client_mode_through_a_router_session():
    p = free_port()
    with open_router(BusConfig(fleet=FLEET, mode="router", listen=(f"tcp/127.0.0.1:{p}",))):
        cfg = BusConfig(fleet=FLEET, mode="client", connect=(f"tcp/127.0.0.1:{p}",))
        with Bus(cfg, 1, [2]) as a, Bus(cfg, 2, [1]) as b:
            wait_for(lambda: a.alive(2) and b.alive(1), "the tokens through the router")
            # routes through the router are declared asynchronously: warm up until the newest state of each
            # side has reached the other; then no warm-up state is still in flight
            def publish_round():
                return a.publish_state(st(1, 1.0 + 1e-4 * a.counters["published_states"])), \
                    b.publish_state(st(2, 1.0 + 1e-4 * b.counters["published_states"]))

            def round_arrived(seqs):
                sa, sb = b.last_state(1), a.last_state(2)
                return sa is not None and sb is not None and (sa.seq, sb.seq) == seqs

            warm = settle(publish_round, round_arrived, "each side's newest state at the other")
            base_a, base_b = a.counters["received"], b.counters["received"]
            for k in range(5):
                seqs = a.publish_state(st(1, 5.0 + 0.02 * k)), b.publish_state(st(2, 5.0 + 0.02 * k))
                assert seqs == (warm[0] + 1 + k, warm[1] + 1 + k)
                wait_for(lambda: round_arrived(seqs), f"state {k} each way")
            assert a.counters["received"] == base_a + 5 and b.counters["received"] == base_b + 5
            assert a.neighbour(2, 5.1)[1] == FRESH
            b.close()
            wait_for(lambda: not a.alive(2), "boat 2's token withdrawn through the router")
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
            wait_for(lambda: a.alive(2) and b.alive(1), "the tokens through the router")
            wait_routed(b.session, state_key(FLEET, 2), "boat 2 -> the router -> boat 1")
            b.publish_state(st(2, 1.0))
            wait_for(lambda: a.counters["received"] == 1, "boat 2's state through the router")
        router.send_signal(signal.SIGTERM)
        router.communicate(timeout=remaining())     # it exits (the deadline only guards a hang)
        assert router.returncode == 0
    finally:
        if router.poll() is None:
            router.kill()
            router.communicate(timeout=30)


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


def open_once(cfg: BusConfig) -> zenoh.Session:
    """A session with ``cfg``'s Zenoh settings that tries its connect endpoints once and fails (ZError) if
    none accepts it: the end of the handshake, accepted or refused, is then an event (a peer-mode Bus keeps
    retrying in the background, and when a refusal has happened cannot be observed)."""
    c = zenoh_config(cfg)
    c.insert_json5("connect/timeout_ms", "0")
    c.insert_json5("connect/exit_on_failure", "true")
    return zenoh.open(c)


def test_tls_and_user_password_authorised_peer_delivers_unauthorised_cannot(pki):
    p = free_port()
    with Bus(tls_cfg(pki, "boat1", "boat1", "s3cret-1", port=p, listen=True), 1, [2]) as a:
        for name, (cert, user, pw) in INTRUDERS.items():
            with pytest.raises(zenoh.ZError):              # the listener refused the handshake
                open_once(tls_cfg(pki, cert, user, pw, port=p, listen=False)).close()
            c = a.counters
            assert c["received"] == 0 and all(c[k] == 0 for k in DROPS), (name, c)
            assert a.last_state(2) is None and not a.alive(2), name
            assert a.neighbour(2, 1.5) == (None, LOST), name
        # the same single attempt with boat 2's credentials is accepted (the refusals above are the
        # credentials', not the way of connecting) and delivers
        with open_once(tls_cfg(pki, "boat2", "boat2", "s3cret-2", port=p, listen=False)) as s:
            assert [str(z) for z in s.info.peers_zid()] == [str(a.session.zid())]
            wait_routed(s, state_key(FLEET, 2), "the authorised session -> boat 1")
            s.put(state_key(FLEET, 2), encode(st(2, 2.0), TAG), congestion_control=BLOCK)
            wait_for(lambda: a.counters["received"] == 1, "the authorised session's state")
        with Bus(tls_cfg(pki, "boat2", "boat2", "s3cret-2", port=p, listen=False), 2, [1]) as b:
            wait_for(lambda: a.alive(2) and b.alive(1), "the tokens over TLS")
            wait_routed(b.session, state_key(FLEET, 2), "boat 2 -> boat 1 over TLS")
            b.publish_state(st(2, 3.0))
            wait_for(lambda: a.counters["received"] == 2, "boat 2's state over TLS")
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


# A process that hangs at exit is the failure these look for; the test's timeout is the guard, 120 s: a hundred
# times the second such a process takes to exit on an idle machine.
@pytest.mark.timeout(120)
@pytest.mark.parametrize("mode, marker", [("exit-close", "closed"), ("exit-forgot", "done")])
def test_a_process_using_the_bus_exits_promptly(mode, marker):
    # exit-close: closes its buses; exit-forgot: never closes them (the bus declares no Python callback,
    # so no Zenoh thread holds the interpreter; a callback subscriber would make it wait forever)
    child = spawn_peer(mode, str(free_port()))
    try:
        out, err = child.communicate(timeout=remaining())
    except Exception:
        child.kill()
        child.communicate(timeout=30)
        raise AssertionError(f"{mode}: the process did not exit (it hangs at exit)")
    assert child.returncode == 0, err[-2000:]
    assert marker in out


@pytest.mark.timeout(120)
def test_a_process_using_the_bus_exits_promptly_on_sigterm():
    child = spawn_peer("exit-sigterm", str(free_port()))
    try:
        read_line(child, "ready")
        child.send_signal(signal.SIGTERM)
        out, err = child.communicate(timeout=remaining())
    except Exception:
        child.kill()
        child.communicate(timeout=30)
        raise
    assert child.returncode == 0, err[-2000:]
