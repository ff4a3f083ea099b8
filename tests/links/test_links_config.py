"""BusConfig: the fleet YAML ``zenoh:`` section, its errors, and the Zenoh 1.x keys it sets."""

from __future__ import annotations

import json

import pytest
import zenoh

from usvctl.adapters.zenoh_bus import zenoh_config
from usvctl.config.bus import BusConfig
from usvctl.config.formation_command import parse_formation_command


def test_defaults():
    c = BusConfig.from_mapping({}, "fleet.yaml: zenoh", fleet="alpha")
    assert (c.mode, c.listen, c.connect, c.lease_s, c.stale_after_s, c.lost_after_s) == \
        ("peer", (), (), 10.0, 0.5, 3.0)
    s = c.zenoh_settings()
    assert s["scouting/multicast/enabled"] is False
    assert s["transport/link/tx/lease"] == 10000
    assert s["mode"] == "peer"


def test_every_key_is_a_zenoh_1x_key_and_reads_back(pki):
    m = {"mode": "peer", "listen": ["tls/127.0.0.1:7448"], "connect": ["tls/127.0.0.1:7449"],
         "lease_s": 1.5, "keep_alive": 3,
         "tls": {"root_ca": "fleet-ca.pem", "certificate": "boat1.pem", "private_key": "boat1.key",
                 "mutual": True, "verify_name": True},
         "auth": {"user": "boat1", "password": "s3cret-1", "dictionary_file": "users.txt"}}
    c = BusConfig.from_mapping(m, "fleet.yaml: zenoh", fleet="alpha", base_dir=pki)
    settings = c.zenoh_settings()
    assert settings["transport/link/tx/lease"] == 1500
    assert settings["transport/link/tls/root_ca_certificate"] == str(pki / "fleet-ca.pem")
    zc = zenoh_config(c)       # zenoh.Config.insert_json5 raises on an unknown key
    for key, value in settings.items():
        assert json.loads(zc.get_json(key)) == value, key
    # the keys of zenoh 0.x that 1.x renamed are refused, so the test above means something
    for old in ("transport/link/tls/server_certificate", "transport/link/tls/client_auth"):
        with pytest.raises(zenoh.ZError):
            zenoh.Config().insert_json5(old, json.dumps("x"))


def test_password_not_in_repr(pki):
    c = BusConfig.from_mapping({"auth": {"user": "u", "password": "hunter2"}}, "z", fleet="alpha")
    assert "hunter2" not in repr(c)


def test_single_endpoint_string_accepted():
    c = BusConfig.from_mapping({"connect": "tcp/127.0.0.1:7447"}, "z", fleet="alpha")
    assert c.connect == ("tcp/127.0.0.1:7447",)


@pytest.mark.parametrize("m, field", [
    ({"mode": "brokered"}, "mode"),
    ({"listen": ["127.0.0.1:7447"]}, "listen[0]"),
    ({"connect": [7447]}, "connect[0]"),
    ({"connect": {"a": 1}}, "connect"),
    ({"lease_s": 0}, "lease_s"),
    ({"lease_s": "10"}, "lease_s"),
    ({"stale_after_s": -1}, "stale_after_s"),
    ({"lost_after_s": 0.4}, "lost_after_s"),
    ({"lost_after_s": float("nan")}, "lost_after_s"),
    ({"keep_alive": 0}, "keep_alive"),
    ({"accel_filter_s": -0.1}, "accel_filter_s"),
    ({"mode": "client"}, "connect"),
    ({"mode": "client", "connect": ["tcp/127.0.0.1:1"], "listen": ["tcp/127.0.0.1:2"]}, "listen"),
    ({"mode": "router"}, "listen"),
    ({"listen": ["tls/127.0.0.1:7448"]}, "listen[0]"),
    ({"tls": {"certificate": "a.pem"}}, "tls.root_ca"),
    ({"tls": {"root_ca": "missing.pem"}}, "tls.root_ca"),
    ({"tls": "yes"}, "tls"),
    ({"tls": {"root_ca": "fleet-ca.pem", "certificate": "boat1.pem"}}, "tls.private_key"),
    ({"tls": {"root_ca": "fleet-ca.pem", "mutual": True}}, "tls.certificate"),
    ({"tls": {"root_ca": "fleet-ca.pem", "mutual": "yes"}}, "tls.mutual"),
    ({"tls": {"root_ca": "fleet-ca.pem", "cert": "boat1.pem"}}, "tls.cert"),
    ({"tls": {"root_ca": "fleet-ca.pem"}, "listen": ["tls/127.0.0.1:1"]}, "tls.certificate"),
    ({"auth": {"user": "u"}}, "auth.password"),
    ({"auth": {"password": "p"}}, "auth.user"),
    ({"auth": {}}, "auth"),
    ({"auth": {"user": "u", "password": "p", "dictionary_file": "nope.txt"}}, "auth.dictionary_file"),
    ({"auth": {"user": 3, "password": "p"}}, "auth.user"),
    ({"multicast": True}, "multicast"),
])
def test_bad_input_names_the_field(pki, m, field):
    with pytest.raises(ValueError) as ei:
        BusConfig.from_mapping(m, "fleets/alpha.yaml: zenoh", fleet="alpha", base_dir=pki)
    msg = str(ei.value)
    assert msg.startswith(f"fleets/alpha.yaml: zenoh: {field}:"), msg


@pytest.mark.parametrize("fleet", ["", "a/b", "a*", "$x", "a b", None, "**"])
def test_bad_fleet_name(fleet):
    with pytest.raises(ValueError, match="fleet"):
        BusConfig.from_mapping({"fleet": fleet}, "z")


def test_fleet_required():
    with pytest.raises(ValueError, match="z: fleet: required"):
        BusConfig.from_mapping({}, "z")


def test_not_a_mapping():
    with pytest.raises(ValueError, match="z: must be a mapping"):
        BusConfig.from_mapping(["peer"], "z", fleet="a")


def test_formation_command_validation():
    ok = parse_formation_command({"shape": "tri", "at": 12, "epoch": 3})
    assert ok == {"shape": "tri", "at": 12.0, "over": "auto", "profile": "slots", "epoch": 3}
    assert parse_formation_command({"shape": "s", "at": 0.0, "over": 5, "profile": "step",
                                    "epoch": 0})["over"] == 5.0
    for bad, field in [({"at": 1, "epoch": 1}, "shape"), ({"shape": "", "at": 1, "epoch": 1}, "shape"),
                       ({"shape": "s", "epoch": 1}, "at"), ({"shape": "s", "at": -1, "epoch": 1}, "at"),
                       ({"shape": "s", "at": True, "epoch": 1}, "at"),
                       ({"shape": "s", "at": 1, "epoch": 1, "over": "soon"}, "over"),
                       ({"shape": "s", "at": 1, "epoch": 1, "profile": "jump"}, "profile"),
                       ({"shape": "s", "at": 1, "epoch": 70000}, "epoch"),
                       ({"shape": "s", "at": 1, "epoch": 1.5}, "epoch"),
                       ({"shape": "s", "at": 1, "epoch": 1, "when": 2}, "when")]:
        with pytest.raises(ValueError, match=f"^{field}:"):
            parse_formation_command(bad)
    with pytest.raises(ValueError):
        parse_formation_command(["tri"])
