"""Signing key files and ``usvctl keys`` (issue 10, item 1): 0600 files of 64 hex characters, refused when others
can read them, never printed; the fleet file's ``mavlink_signing``; errors exit 2; ``keys install`` against a
real-time SITL over TCP on 127.0.0.1."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from usvctl.cli import main
from usvctl.config import ConfigError, load_scenario, scenario_from_dict
from usvctl.config import deploy
from usvctl.config.signing import KeyFileError, new_key, read_key, write_key
from waiting import remaining

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "sitl"))
from sitl_helpers import Gcs, Sitl, mavutil  # noqa: E402

ML = mavutil.mavlink


def fleet_doc(**boat2) -> dict:
    return {"name": "signed", "duration": 20, "fleet": "signed", "start": 0,
            "boats": [{"id": 1, "law": "virtual", "trajectory": {"kind": "line", "start": [0, 0], "speed": 1}},
                      {"id": 2, "law": "lpsi", "neighbours": [1], "initial": {"x": -5, "y": 0, "heading_deg": 0},
                       "mavlink": "tcp:127.0.0.1:1", **boat2}],
            "shapes": {"s": {2: {"l": 5, "psi_deg": 180}}}, "schedule": [{"at": 0, "shape": "s"}]}


def write_fleet(tmp_path: Path, doc: dict) -> Path:
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump(doc, sort_keys=False))
    return p


def test_key_files_are_0600_even_under_a_permissive_umask(tmp_path):
    old = os.umask(0)
    try:
        p = write_key(tmp_path / "k", new_key())
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600
    text = p.read_text()
    assert len(text.strip()) == 64 and all(c in "0123456789abcdef" for c in text.strip())
    assert read_key(p) == bytes.fromhex(text)
    with pytest.raises(FileExistsError):
        write_key(p, new_key())
    os.chmod(p, 0o644)
    write_key(p, new_key(), replace=True)                  # a replaced file goes back to 0600
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o600


@pytest.mark.parametrize("mode", [0o644, 0o640, 0o604, 0o660, 0o602])
def test_a_key_file_the_group_or_others_can_reach_is_refused(tmp_path, mode):
    p = write_key(tmp_path / "k", new_key())
    os.chmod(p, mode)
    with pytest.raises(KeyFileError, match=rf"accessible by its group or others \(mode {mode:04o}\)") as e:
        read_key(p)
    assert p.read_text().strip() not in str(e.value)


def test_fleet_file_names_key_files_relative_to_its_folder(tmp_path):
    (tmp_path / "keys").mkdir()
    kd = write_key(tmp_path / "keys" / "fleet.key", new_key())
    k2 = write_key(tmp_path / "keys" / "two.key", new_key())
    doc = fleet_doc()
    doc["defaults"] = {"mavlink_signing": {"key_file": "keys/fleet.key"}}
    sc = load_scenario(write_fleet(tmp_path, doc))
    assert deploy.signing_key_file(sc, 2) == kd and deploy.signing_key(sc, 2) == read_key(kd)
    doc["boats"][1]["mavlink_signing"] = {"key_file": str(k2)}
    sc = load_scenario(write_fleet(tmp_path, doc))
    assert deploy.signing_key(sc, 2) == read_key(k2)
    assert deploy.signing_key(load_scenario(write_fleet(tmp_path, fleet_doc())), 2) is None
    os.chmod(k2, 0o644)
    with pytest.raises(ConfigError, match=r"boats\[id=2\]\.mavlink_signing\.key_file: .*two.key: the signing key "
                                          r"file is accessible by its group or others"):
        deploy.signing_key(sc, 2)


def test_a_copy_of_the_fleet_document_written_elsewhere_names_the_same_key_files(tmp_path):
    """fleet up writes the fleet's raw document into its run folder: relative key files are made absolute at load."""
    (tmp_path / "fleet" / "keys").mkdir(parents=True)
    k = write_key(tmp_path / "fleet" / "keys" / "two.key", new_key())
    path = tmp_path / "fleet" / "fleet.yaml"
    path.write_text(yaml.safe_dump(fleet_doc(mavlink_signing={"key_file": "keys/two.key"})))
    sc = load_scenario(path)
    assert sc.raw["boats"][1]["mavlink_signing"]["key_file"] == str(k.resolve())
    (tmp_path / "run").mkdir()
    copy = tmp_path / "run" / "fleet.resolved.yaml"
    copy.write_text(yaml.safe_dump(sc.raw))
    assert deploy.signing_key(load_scenario(copy), 2) == read_key(k)


@pytest.mark.parametrize("block, field", [({"key_file": ""}, "key_file"), ({}, "key_file"),
                                          ({"key_file": "k", "key": "00"}, "key")])
def test_schema_of_the_signing_block(block, field):
    with pytest.raises(ConfigError, match=rf"boats\[1\]\.mavlink_signing\.{field}"):
        scenario_from_dict(fleet_doc(mavlink_signing=block))


def test_keys_signing_writes_one_private_file_per_real_boat_and_prints_no_key(tmp_path, capsys):
    fleet = REPO / "config" / "fleets" / "seed-6.yaml"
    assert main(["keys", "signing", "--fleet", str(fleet), "--out", str(tmp_path / "k")]) == 0
    out = capsys.readouterr().out
    files = sorted((tmp_path / "k").iterdir())
    assert [f.name for f in files] == [f"boat{i}.key" for i in (2, 3, 4, 5, 6)]      # boat 1 is virtual
    assert stat.S_IMODE(os.stat(tmp_path / "k").st_mode) == 0o700
    for f in files:
        assert stat.S_IMODE(os.stat(f).st_mode) == 0o600
        assert f.read_text().strip() not in out
        assert f"mavlink_signing: {{key_file: {f.resolve()}}}" in out
    assert len({f.read_text() for f in files}) == 5
    assert main(["keys", "signing", "--boats", "3,9", "--out", str(tmp_path / "b")]) == 0
    assert sorted(f.name for f in (tmp_path / "b").iterdir()) == ["boat3.key", "boat9.key"]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "usvctl", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=remaining())


def test_keys_errors_exit_2_with_the_reason(tmp_path):
    fleet = REPO / "config" / "fleets" / "seed-6.yaml"
    out = tmp_path / "k"
    assert run_cli("keys", "signing", "--fleet", str(fleet), "--out", str(out), "--boats", "2").returncode == 0
    before = (out / "boat2.key").read_text()
    cases = [
        (("keys", "signing", "--fleet", str(fleet), "--out", str(out), "--boats", "2"), "key file exists"),
        (("keys", "signing", "--fleet", str(fleet), "--out", str(out), "--boats", "1"), "boat 1 is a virtual leader"),
        (("keys", "signing", "--fleet", str(fleet), "--out", str(out), "--boats", "8"), "boat 8 is not in the fleet"),
        (("keys", "signing", "--out", str(out)), "give --fleet FLEET.yaml or --boats"),
        (("keys", "signing", "--boats", "x", "--out", str(out)), "not a comma-separated list of boat ids"),
        (("keys", "signing", "--boats", "2"), "--out"),
        (("keys", "signing", "--boats", "2", "--out", str(fleet)), "cannot make the key folder"),
        (("keys", "install", "--fleet", str(fleet), "--boat", "2"), "no key file for this boat"),
        (("keys", "install", "--fleet", str(fleet), "--boat", "9"), "no boat 9"),
        (("keys", "install", "--fleet", str(fleet), "--boat", "1"), "virtual leader"),
    ]
    for args, why in cases:
        r = run_cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert why in r.stderr, (args, r.stderr)
    assert (out / "boat2.key").read_text() == before                # never replaced without --force
    assert run_cli("keys", "signing", "--boats", "2", "--out", str(out), "--force").returncode == 0
    assert (out / "boat2.key").read_text() != before


def test_install_and_run_refuse_a_world_readable_key_file(tmp_path):
    key = write_key(tmp_path / "boat2.key", new_key())
    os.chmod(key, 0o644)
    path = write_fleet(tmp_path, fleet_doc(mavlink_signing={"key_file": "boat2.key"}))
    for args in (("keys", "install", "--fleet", str(path), "--boat", "2"), ("run", "--fleet", str(path), "--boat", "2")):
        r = run_cli(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "boats[id=2].mavlink_signing.key_file" in r.stderr and "accessible by its group or others (mode 0644)" \
            in r.stderr, r.stderr
        assert key.read_text().strip() not in r.stderr + r.stdout


def test_keys_install_over_an_unsigned_link_then_the_boat_refuses_unsigned(tmp_path):
    """``keys install`` to an unkeyed real-time SITL: SETUP_SIGNING taken, the boat signs with the key, an unsigned
    override is refused from then on; installing again is a no-op; another key without --current-key is refused
    (exit 1) and with it goes through."""
    key = write_key(tmp_path / "boat2.key", new_key())
    with Sitl("--vessels", "1", "--speedup", "1", lockstep=False) as sim:
        path = write_fleet(tmp_path, fleet_doc(mavlink_signing={"key_file": "boat2.key"},
                                               mavlink=f"tcp:127.0.0.1:{sim.ports[0]}"))
        r = run_cli("keys", "install", "--fleet", str(path), "--boat", "2")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "installed" in r.stdout and key.read_text().strip() not in r.stdout + r.stderr
        r = run_cli("keys", "install", "--fleet", str(path), "--boat", "2")
        assert r.returncode == 0 and "already signs with this key" in r.stdout, r.stdout + r.stderr

        write_key(tmp_path / "new.key", new_key())
        doc = fleet_doc(mavlink_signing={"key_file": "new.key"}, mavlink=f"tcp:127.0.0.1:{sim.ports[0]}")
        path2 = tmp_path / "fleet2.yaml"
        path2.write_text(yaml.safe_dump(doc))
        r = run_cli("keys", "install", "--fleet", str(path2), "--boat", "2")
        assert r.returncode == 1 and "already has a signing key" in r.stdout, r.stdout + r.stderr
        r = run_cli("keys", "install", "--fleet", str(path2), "--boat", "2", "--current-key", str(key))
        assert r.returncode == 0 and "installed" in r.stdout, r.stdout + r.stderr

        gcs = Gcs(sim.ports[0])                       # unsigned: its frames are refused, it still hears the boat
        from waiting import wait_for
        wait_for(lambda: gcs.of(gcs.drain(), "HEARTBEAT"), "a heartbeat of the boat")
        gcs.override(1500, 1900)
        gcs.set_interval(ML.MAVLINK_MSG_ID_RC_CHANNELS, 10)
        sim_err = Path(sim._err_path)
        wait_for(lambda: "unsigned_refused=2" in sim_err.read_text(), "the SITL's status line counting the refusals")
        seen: list = []
        wait_for(lambda: len([m for m in (seen.extend(gcs.drain()) or seen) if m.get_type() == "RC_CHANNELS"]) >= 2,
                 "two RC_CHANNELS (1 Hz: the refused interval did not change it)")
        assert {m.chan3_raw for m in seen if m.get_type() == "RC_CHANNELS"} == {1500}   # the override refused
        gcs.close()
