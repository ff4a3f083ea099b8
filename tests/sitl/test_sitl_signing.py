"""MAVLink 2 signing in the SITL, as ArduPilot once a key is set up (issue 10, item 1): the simulator in lockstep,
real TCP sockets, frames made by pymavlink's own signing code.

A boat booted with ``--signing-key`` (or its fleet file's key file) takes only frames signed with its key whose
timestamp moves their stream on: an unsigned RC override, one signed with another key and a signed one sent a
second time (the same bytes: a replay) leave its RC input at trim and are counted by class; the correctly signed
one is applied. RADIO_STATUS is taken unsigned (GCS_Signing.cpp's accept list); SETUP_SIGNING follows the same
rule; everything the boat sends is signed with its key.
"""

from __future__ import annotations

import os

import pytest
import yaml

from sitl_helpers import Gcs, Sitl, mavutil, run_sitl, tcp_connect

from sitl.mav import Sink
from sitl.sim import LOCKSTEP_EPOCH_S
from usvctl.adapters.mavlink import signed_with
from usvctl.config.signing import new_key, signing_timestamp, write_key

ML = mavutil.mavlink
MAVLINK = mavutil.mavlink.MAVLink
T0 = signing_timestamp(LOCKSTEP_EPOCH_S)      # the lockstep boat's signing clock at t = 0


class Station:
    """A ground station's encoder (sysid 255, SYSID_MYGCS) writing raw frames on its own TCP connection, signing
    with ``key`` from ``stamp`` on (pymavlink's own signing code), or unsigned."""

    def __init__(self, port: int, key: bytes | None, stamp: int = T0 + 1000, link_id: int = 1):
        self.sock = tcp_connect(port)
        self.sink = Sink()
        self.mav = MAVLINK(self.sink, srcSystem=255, srcComponent=190)
        if key is not None:
            sg = self.mav.signing
            sg.secret_key, sg.sign_outgoing, sg.timestamp, sg.link_id = key, True, stamp, link_id
        self.sent: list[bytes] = []

    def send(self, msg) -> bytes:
        self.mav.send(msg)
        frame = b"".join(self.sink.take())
        self.sock.sendall(frame)
        self.sent.append(frame)
        return frame

    def raw(self, frame: bytes) -> None:
        self.sock.sendall(frame)

    def override(self, ch1: int, ch3: int) -> bytes:
        return self.send(self.mav.rc_channels_override_encode(1, 1, ch1, 65535, ch3, 65535, 65535, 65535, 65535,
                                                              65535))

    def command(self, cmd: int, *p: float) -> bytes:
        p = list(p) + [0.0] * (7 - len(p))
        return self.send(self.mav.command_long_encode(1, 1, cmd, 0, *p))

    def close(self) -> None:
        self.sock.close()


@pytest.fixture()
def key_file(tmp_path):
    return write_key(tmp_path / "boat.key", new_key())


def _key(path) -> bytes:
    return bytes.fromhex(open(path).read().strip())


@pytest.fixture()
def rig(key_file):
    """A keyed boat armed by a signed station, RC_CHANNELS at 50 Hz; a reader (unsigned: it only listens)."""
    key = _key(key_file)
    with Sitl("--vessels", "1", "--signing-key", str(key_file)) as sim:
        assert sim.ready.endswith("signed=1")
        good = Station(sim.ports[0], key)
        reader = Gcs(sim.ports[0], sysid=250)
        good.command(ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAVLINK_MSG_ID_RC_CHANNELS, 20000)
        good.send(good.mav.param_set_encode(1, 1, b"MOT_SLEWRATE", 0, ML.MAV_PARAM_TYPE_REAL32))
        good.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        sim.step(2)
        reader.drain()
        yield sim, key, good, reader
        good.close()
        reader.close()


def rc3(reader, sim, n: int = 5) -> int:
    sim.step(n)
    return reader.last(reader.drain(), "RC_CHANNELS").chan3_raw


def test_unsigned_wrongly_signed_and_replayed_overrides_are_refused_signed_one_applied(rig):
    sim, key, good, reader = rig
    base = sim.stats()
    assert base["signed_ok"] == 3 and not base.get("unsigned_refused")

    unsigned = Station(sim.ports[0], None)
    unsigned.override(1500, 1900)
    assert rc3(reader, sim) == 1500                            # RC input at trim
    assert sim.stats()["unsigned_refused"] == 1

    forged = Station(sim.ports[0], new_key(), stamp=T0 + 10**9)  # another key, a timestamp far ahead
    forged.override(1500, 1900)
    assert rc3(reader, sim) == 1500
    st = sim.stats()
    assert st["bad_signature"] == 1 and st["unsigned_refused"] == 1

    frame = good.override(1500, 1800)                          # signed with the boat's key: applied
    assert rc3(reader, sim) == 1800
    assert sim.stats()["signed_ok"] == 4
    good.override(0, 0)                                        # released (a newer timestamp: taken)
    assert rc3(reader, sim) == 1500
    good.raw(frame)                                            # the same bytes again: a replay
    assert rc3(reader, sim) == 1500
    st = sim.stats()
    assert st["replay_refused"] == 1 and st["signed_ok"] == 5
    # the forged frame moved no stream on (the signature is checked first): its station's stream is new
    assert st["bad_signature"] == 1
    for s in (unsigned, forged):
        s.close()


def test_older_timestamp_and_old_new_stream_are_refused(rig):
    sim, key, good, reader = rig
    late = good.mav.signing.timestamp
    back = Station(sim.ports[0], key, stamp=late - 5, link_id=good.mav.signing.link_id)   # same stream, going back
    back.override(1500, 1900)
    assert rc3(reader, sim) == 1500
    assert sim.stats()["replay_refused"] == 1
    stale = Station(sim.ports[0], key, stamp=T0 - 61 * 100_000, link_id=7)   # a new stream over a minute behind
    stale.override(1500, 1900)
    assert rc3(reader, sim) == 1500
    assert sim.stats()["old_timestamp"] == 1
    fresh = Station(sim.ports[0], key, stamp=T0 - 30 * 100_000, link_id=8)   # a new stream within the minute
    fresh.override(1500, 1700)
    assert rc3(reader, sim) == 1700
    for s in (back, stale, fresh):
        s.close()


def test_every_command_class_is_refused_unsigned_radio_status_is_taken(rig):
    sim, key, good, reader = rig
    bad = Station(sim.ports[0], None)
    bad.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    bad.send(bad.mav.set_mode_encode(1, ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4))
    bad.send(bad.mav.param_set_encode(1, 1, b"RC_OVERRIDE_TIME", 0.5, ML.MAV_PARAM_TYPE_REAL32))
    bad.send(bad.mav.manual_control_encode(1, 0, 1000, 1000, 0, 0))
    bad.send(bad.mav.heartbeat_encode(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    bad.send(bad.mav.radio_status_encode(200, 180, 90, 80, 70, 0, 0))
    sim.step(100)                                                      # a heartbeat (1 Hz)
    msgs = reader.drain()
    hb = reader.last(msgs, "HEARTBEAT")
    assert hb.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == 0      # still armed, in MANUAL
    assert reader.last(msgs, "RC_CHANNELS").chan3_raw == 1500 and not reader.of(msgs, "PARAM_VALUE")
    st = sim.stats()
    assert st["unsigned_refused"] == 5 and st["unsigned_allowed"] == 1
    bad.close()


def test_the_boat_signs_what_it_sends(rig):
    sim, key, good, reader = rig
    sim.step(100)
    frames = [bytes(m.get_msgbuf()) for m in reader.drain()]
    assert len(frames) > 50
    assert all(signed_with(f, key) for f in frames)
    assert not any(signed_with(f, new_key()) for f in frames)
    # a ground station with the key (pymavlink's own check) takes them once the boat has heard it
    gcs = Gcs(sim.ports[0])
    gcs.conn.setup_signing(key, sign_outgoing=True)
    gcs.set_interval(ML.MAVLINK_MSG_ID_SYSTEM_TIME, 10)
    sim.step(100)
    got = gcs.drain()
    assert gcs.of(got, "SYSTEM_TIME") and gcs.conn.mav.signing.goodsig_count >= len(got) > 0
    gcs.close()


def test_setup_signing_installs_a_key_only_over_an_unsigned_link(tmp_path):
    """An unkeyed boat takes SETUP_SIGNING (unsigned: it has nothing to check against) and from then on refuses
    unsigned frames, another SETUP_SIGNING among them; signed with its key, an all-zero one turns signing off."""
    key, other = new_key(), new_key()
    with Sitl("--vessels", "1") as sim:
        assert "signed=" not in sim.ready
        plain = Station(sim.ports[0], None)
        reader = Gcs(sim.ports[0], sysid=250)
        plain.command(ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAVLINK_MSG_ID_RC_CHANNELS, 20000)
        plain.command(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        plain.send(plain.mav.setup_signing_encode(1, 1, list(key), T0))
        sim.step(2)
        assert sim.stats()["signing_setup"] == 1
        reader.drain()
        sim.step(20)
        assert all(signed_with(bytes(m.get_msgbuf()), key) for m in reader.drain())
        plain.send(plain.mav.setup_signing_encode(1, 1, list(other), T0))   # unsigned now: refused
        plain.override(1500, 1900)
        assert rc3(reader, sim) == 1500
        st = sim.stats()
        assert st["signing_setup"] == 1 and st["unsigned_refused"] == 2
        sim.step(5)
        assert all(signed_with(bytes(m.get_msgbuf()), key) for m in reader.drain())   # still the first key
        keyed = Station(sim.ports[0], key, stamp=T0 + 200 * 100_000)
        keyed.override(1500, 1900)
        assert rc3(reader, sim) == 1900
        keyed.send(keyed.mav.setup_signing_encode(1, 1, [0] * 32, 0))      # signed with the key: signing off
        sim.step(1)                # (input is applied in connection order: plain's would come first)
        plain.override(1500, 1600)
        assert rc3(reader, sim) == 1600
        assert not any(signed_with(bytes(m.get_msgbuf())) for m in reader.drain()[-3:])
        for s in (plain, keyed, reader):
            s.close()


def test_fleet_file_key_files_per_boat_and_defaults(tmp_path):
    """A usvctl fleet file's defaults.mavlink_signing and a boat's own (relative to the file's folder)."""
    (tmp_path / "keys").mkdir()
    k_default = write_key(tmp_path / "keys" / "fleet.key", new_key())
    k3 = write_key(tmp_path / "keys" / "boat3.key", new_key())
    doc = {"name": "signed", "duration": 10, "defaults": {"mavlink_signing": {"key_file": "keys/fleet.key"}},
           "boats": [{"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "speed": 1}},
                     {"id": 2, "law": "lpsi", "neighbours": [1], "initial": {"x": -5, "y": 0, "heading_deg": 0}},
                     {"id": 3, "law": "lpsi", "neighbours": [1], "initial": {"x": -5, "y": 5, "heading_deg": 0},
                      "mavlink_signing": {"key_file": "keys/boat3.key"}}],
           "shapes": {"s": {2: {"l": 5, "psi_deg": 180}, 3: {"l": 5, "psi_deg": 150}}},
           "schedule": [{"at": 0, "shape": "s"}]}
    path = tmp_path / "fleet.yaml"
    path.write_text(yaml.safe_dump(doc))
    with Sitl("--fleet", str(path), n_vessels=2) as sim:
        assert sim.ready.endswith("signed=1,2")
        readers = [Gcs(p, sysid=250) for p in sim.ports]
        sim.step(200)
        for reader, key in zip(readers, (_key(k_default), _key(k3))):
            frames = [bytes(m.get_msgbuf()) for m in reader.drain()]
            assert frames and all(signed_with(f, key) for f in frames)
            reader.close()


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604])
def test_a_key_file_others_can_read_is_refused_before_any_socket(key_file, mode):
    os.chmod(key_file, mode)
    r = run_sitl("--vessels", "1", "--signing-key", str(key_file))
    assert r.returncode == 2 and r.stdout == ""
    assert f"usv-sitl: error: --signing-key: {key_file}: the signing key file is accessible by its group or others " \
           f"(mode {mode:04o})" in r.stderr
    assert _key_hex(key_file) not in r.stderr


def test_bad_key_files_are_named_errors(tmp_path):
    bad = tmp_path / "short.key"
    fd = os.open(bad, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, b"abcd\n")
    os.close(fd)
    r = run_sitl("--vessels", "1", "--signing-key", str(bad))
    assert r.returncode == 2 and "short.key: a signing key file holds 64 hex characters" in r.stderr
    r = run_sitl("--vessels", "1", "--signing-key", str(tmp_path / "missing.key"))
    assert r.returncode == 2 and "missing.key: cannot read the signing key file" in r.stderr
    doc = {"boats": [{"id": 1, "initial": {"x": 0, "y": 0, "heading_deg": 0},
                      "mavlink_signing": {"key_file": "nope.key"}}]}
    (tmp_path / "f.yaml").write_text(yaml.safe_dump(doc))
    r = run_sitl("--fleet", str(tmp_path / "f.yaml"))
    assert r.returncode == 2 and "boats[0].mavlink_signing.key_file" in r.stderr and "nope.key" in r.stderr


def _key_hex(path) -> str:
    return open(path).read().strip()
