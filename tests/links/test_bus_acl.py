"""Identities on the bus (issue 10, item 2) over real Zenoh sessions on 127.0.0.1 (explicit tcp endpoints,
multicast scouting off): a router (``usvctl router`` as a process, or a router-mode session) authenticates every
member with its own user and enforces the fleet's generated access control. Each denial is shown where it
matters, at a subscriber: the positive path first (the same route delivers the member's own message), then the
denied message, then a probe from the same member on the same link and priority; once the probe has arrived,
the denied message, had the router forwarded it, would have too (delivery is in order on a link)."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
import zenoh

from bus_helpers import free_port, make_credentials, read_line, remaining, wait_for, wait_routed
from usvctl.adapters.zenoh_bus import Bus, FleetLink, open_router, zenoh_config
from usvctl.config import load_scenario
from usvctl.config.bus import BusConfig
from usvctl.config.bus_acl import fleet_acl
from usvctl.core.bus_messages import dumps, formation_command_key, hold_all_key, state_key
from usvctl.core.state_codec import NeighbourState, encode, fleet_tag

REPO = Path(__file__).resolve().parents[2]
FLEET = "alpha"
TAG = fleet_tag(FLEET)
BLOCK = zenoh.CongestionControl.BLOCK
RT = zenoh.Priority.REAL_TIME
CMD = zenoh.Priority.INTERACTIVE_HIGH       # the priority of formation commands (FleetLink.publish_formation)
BOATS = (1, 2, 3, 4)


def st(boat: int, t: float) -> NeighbourState:
    return NeighbourState(boat=boat, epoch=1, seq=0, stamp=t, x=1.0, y=2.0, theta=0.3, vx=1.0, vy=0.0, omega=0.0,
                          ax=0.0, ay=0.0, alpha=0.0, accel_valid=True)


@pytest.fixture
def creds(tmp_path):
    """A credential file per member (boats 1-4 and the ground) and the router's dictionary, all 0600."""
    return make_credentials(tmp_path / "bus", (*BOATS, None), "x9")


def member(creds: Path, port: int, boat: int | None) -> BusConfig:
    """A client-mode config of member ``boat`` (None: the ground) with its own credentials."""
    return BusConfig.from_mapping({"mode": "client", "connect": [f"tcp/127.0.0.1:{port}"],
                                   "auth": {"credentials_dir": str(creds)}}, "test", fleet=FLEET, member=boat)


def router_session(creds: Path, port: int) -> zenoh.Session:
    cfg = BusConfig.from_mapping({"mode": "router", "listen": [f"tcp/127.0.0.1:{port}"],
                                  "auth": {"dictionary_file": str(creds / "bus-users.txt")}}, "test", fleet=FLEET)
    return open_router(cfg, fleet_acl(FLEET, BOATS))


def open_once(cfg: BusConfig) -> zenoh.Session:
    """One connection attempt that fails (ZError) if the router refuses it (see test_links_bus.open_once)."""
    c = zenoh_config(cfg)
    c.insert_json5("connect/timeout_ms", "0")
    c.insert_json5("connect/exit_on_failure", "true")
    return zenoh.open(c)


def fleet_file(tmp_path: Path, creds: Path, port: int) -> Path:
    """seed-6 as a client-mode fleet on one router, each member's credentials from ``creds`` (relative path)."""
    doc = yaml.safe_load((REPO / "config/fleets/seed-6.yaml").read_text())
    doc["fleet"] = FLEET
    doc["zenoh"] = {"mode": "client", "connect": [f"tcp/127.0.0.1:{port}"], "lease_s": 2.0,
                    "auth": {"credentials_dir": os.path.relpath(creds, tmp_path)}}
    for b in doc["boats"]:
        b.pop("zenoh", None)
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def test_a_state_published_with_another_boats_credentials_never_reaches_a_subscriber(tmp_path, creds):
    """Through ``usvctl router`` as a process, with the access control it generates from the fleet file."""
    p = free_port()
    router = subprocess.Popen([sys.executable, "-m", "usvctl", "router", "--fleet", str(fleet_file(tmp_path, creds, p)),
                               "--listen", f"tcp/127.0.0.1:{p}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, cwd=str(REPO))
    try:
        line = read_line(router, "router for fleet alpha")
        assert "access control for 5 members" in line       # boats 1-6 of seed-6 without credentials here: 4 + ground
        with Bus(member(creds, p, 1), 1, [3, 4]) as sub, Bus(member(creds, p, 3), 3, []) as b3, \
                Bus(member(creds, p, 4), 4, []) as b4:
            wait_for(lambda: sub.alive(3) and sub.alive(4), "the tokens of boats 3 and 4 through the router")
            # positive paths: boat 3's own state, and boat 4's from boat 4, arrive
            wait_routed(b3.session, state_key(FLEET, 3), "boat 3 -> the router -> boat 1")
            b3.publish_state(st(3, 1.0))
            wait_for(lambda: sub.last_state(3) is not None, "boat 3's own state")
            wait_routed(b4.session, state_key(FLEET, 4), "boat 4 -> the router -> boat 1")
            b4.publish_state(st(4, 1.0))
            wait_for(lambda: sub.last_state(4) is not None, "boat 4's own state")
            before = sub.counters
            # boat 3's session knows boat 1's subscription of boat 4's key (it would send), but the router drops it
            wait_routed(b3.session, state_key(FLEET, 4), "boat 3's session sees a subscriber of boat 4's key")
            for k in range(5):
                spoof = NeighbourState(**{**st(4, 2.0 + k).__dict__, "x": 999.0})
                b3.session.put(state_key(FLEET, 4), encode(spoof, TAG), priority=RT, express=True,
                               congestion_control=BLOCK)
            b3.publish_state(st(3, 3.0))                       # the probe, same link, same priority
            wait_for(lambda: sub.last_state(3).stamp == 3.0, "boat 3's probe after the spoofed states")
            after = sub.counters
            assert sub.last_state(4).x == 1.0 and sub.last_state(4).stamp == 1.0
            assert after["received"] == before["received"] + 1   # the probe only; nothing dropped either
            assert all(after[k] == before[k] for k in ("dropped_malformed", "dropped_foreign", "dropped_old"))
        router.send_signal(signal.SIGTERM)
        router.communicate(timeout=remaining())
        assert router.returncode == 0
    finally:
        if router.poll() is None:
            router.kill()
            router.communicate(timeout=30)


def test_only_the_ground_changes_the_formation(creds):
    p = free_port()
    with router_session(creds, p):
        with Bus(member(creds, p, 1), 1, [3]) as daemon, Bus(member(creds, p, 3), 3, []) as b3, \
                FleetLink(member(creds, p, None)) as ground:
            wait_for(lambda: daemon.alive(3), "boat 3's token at boat 1")
            wait_routed(b3.session, state_key(FLEET, 3), "boat 3 -> boat 1")
            wait_routed(b3.session, formation_command_key(FLEET), "boat 3's session sees the daemon's subscription")
            cmd = dumps({"shape": "vee", "at": 100.0, "over": 10.0, "epoch": 7})
            for _ in range(3):
                b3.session.put(formation_command_key(FLEET), cmd, priority=CMD, congestion_control=BLOCK)
            b3.session.put(state_key(FLEET, 3), encode(st(3, 1.0), TAG), priority=CMD, congestion_control=BLOCK)
            wait_for(lambda: daemon.last_state(3) is not None, "boat 3's probe after its formation commands")
            assert daemon.take_formation_commands() == []
            c = daemon.counters
            assert c["formation_received"] == 0 and c["formation_dropped"] == 0
            # the ground's command on the same key reaches the daemon
            wait_routed(ground.session, formation_command_key(FLEET), "ground -> boat 1")
            sent = ground.publish_formation({"shape": "vee", "at": 100.0, "over": 10.0, "epoch": 8})
            got = wait_for(daemon.take_formation_commands, "the ground's formation command")
            assert got == [sent] and daemon.counters["formation_received"] == 1


def test_only_the_ground_holds_the_fleet(creds):
    """HOLD ALL (``usv/<fleet>/hold``) from a boat never reaches a daemon; the ground's does (a boat's policy
    lets it subscribe to the key: without that, default deny keeps HOLD ALL from every daemon)."""
    p = free_port()
    with router_session(creds, p):
        with Bus(member(creds, p, 1), 1, [3]) as daemon, Bus(member(creds, p, 3), 3, []) as b3, \
                FleetLink(member(creds, p, None)) as ground:
            wait_for(lambda: daemon.alive(3), "boat 3's token at boat 1")
            wait_routed(b3.session, state_key(FLEET, 3), "boat 3 -> boat 1")
            wait_routed(b3.session, hold_all_key(FLEET), "boat 3's session sees the daemon's subscription")
            for _ in range(3):
                b3.session.put(hold_all_key(FLEET), dumps({"id": 9, "origin": "boat 3"}), priority=CMD,
                               congestion_control=BLOCK)
            b3.session.put(state_key(FLEET, 3), encode(st(3, 2.0), TAG), priority=CMD, congestion_control=BLOCK)
            wait_for(lambda: daemon.last_state(3) is not None and daemon.last_state(3).stamp == 2.0,
                     "boat 3's probe after its HOLD ALL")
            assert daemon.take_hold_commands() == [] and daemon.counters["hold_received"] == 0
            wait_routed(ground.session, hold_all_key(FLEET), "ground -> boat 1")
            sent = ground.publish_hold_all(10, "the test's ground")
            got = wait_for(daemon.take_hold_commands, "the ground's HOLD ALL")
            assert got == [sent] and daemon.counters["hold_received"] == 1


def test_a_wrong_password_or_an_unknown_user_cannot_connect(creds, tmp_path):
    p = free_port()
    with router_session(creds, p):
        good = member(creds, p, 3)
        with open_once(good):
            pass                                               # the same single attempt with boat 3's own
        for user, pw in (("boat3", "guess"), ("boat3", "pw-boat4-x9"), ("mallory", "pw-boat3-x9")):
            bad = BusConfig.from_mapping({"mode": "client", "connect": [f"tcp/127.0.0.1:{p}"],
                                          "auth": {"user": user, "password": pw}}, "test", fleet=FLEET)
            with pytest.raises(zenoh.ZError):
                open_once(bad).close()
            with pytest.raises(ConnectionError):
                Bus(bad, 3, [])


def test_the_generated_acl_of_seed6_has_one_policy_per_member():
    sc = load_scenario(REPO / "config/fleets/seed-6.yaml")
    acl = fleet_acl("seed6", [b.id for b in sc.boats])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    users = [f"boat{b}" for b in range(1, 7)] + ["ground"]
    assert [p["subjects"] for p in acl["policies"]] == [[u] for u in users]
    assert [s["usernames"] for s in acl["subjects"]] == [[u] for u in users]
    rules = {r["id"]: r for r in acl["rules"]}
    for b in range(1, 7):
        policy = next(p for p in acl["policies"] if p["id"] == f"boat{b}")
        published = [k for rid in policy["rules"] for k in rules[rid]["key_exprs"]
                     if "put" in rules[rid]["messages"] and "ingress" in rules[rid]["flows"]]
        assert published == [f"usv/seed6/{b}/**"]
    ground = next(p for p in acl["policies"] if p["id"] == "ground")
    puts = [k for rid in ground["rules"] for k in rules[rid]["key_exprs"]
            if "put" in rules[rid]["messages"] and "ingress" in rules[rid]["flows"]]
    assert puts == ["usv/seed6/formation", "usv/seed6/hold"]
    # a dictionary without some members: no policy for them (denied everything)
    assert len(fleet_acl("seed6", range(1, 7), ["boat2", "ground", "stranger"])["policies"]) == 2


def test_keys_bus_files_are_0600_and_never_printed(tmp_path, capsys):
    from usvctl.cli import main
    old = os.umask(0)
    try:
        assert main(["keys", "bus", "--fleet", str(REPO / "config/fleets/seed-6.yaml"), "--out",
                     str(tmp_path / "k")]) == 0
    finally:
        os.umask(old)
    out = capsys.readouterr().out
    k = tmp_path / "k"
    assert stat.S_IMODE(k.stat().st_mode) == 0o700
    secrets_ = sorted(p.name for p in k.iterdir() if p.name != "acl.json5")
    assert secrets_ == sorted([f"boat{b}.cred" for b in range(1, 7)] + ["ground.cred", "bus-users.txt"])
    for name in secrets_:
        assert stat.S_IMODE((k / name).stat().st_mode) == 0o600, name
    lines = (k / "bus-users.txt").read_text().splitlines()
    assert len(lines) == 7 and len({ln.split(":")[1] for ln in lines}) == 7
    for ln in lines:
        assert ln.split(":")[1] not in out
    assert (k / "ground.cred").read_text().strip() == lines[-1]
    assert main(["keys", "bus", "--fleet", str(REPO / "config/fleets/seed-6.yaml"), "--out", str(k)]) == 2
    assert "refusing to replace" in capsys.readouterr().err
    assert (k / "bus-users.txt").read_text().splitlines() == lines


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o660])
def test_credential_and_dictionary_files_others_can_reach_are_refused(creds, mode):
    os.chmod(creds / "boat3.cred", mode)
    with pytest.raises(ValueError, match=f"boat3.cred: .*group or others .*mode {mode:04o}") as e:
        member(creds, 1, 3)
    assert "pw-boat3" not in str(e.value)
    member(creds, 1, 2)                                       # the other members' files are fine
    os.chmod(creds / "bus-users.txt", mode)
    with pytest.raises(ValueError, match="bus-users.txt: .*group or others") as e:
        router_session(creds, free_port())
    assert "pw-" not in str(e.value)
