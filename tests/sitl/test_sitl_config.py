"""Fleet files and flags: what is read, and clear errors with exit status 2 before any port opens."""

import math
import socket
import textwrap

import pytest

from sitl import cli
from sitl.fleet_file import FleetError, fleet_from_dict, load_fleet
from sitl_helpers import REPO, free_base_port, run_sitl

GOOD = """
origin: {lat: 47.5, lon: 8.5, alt: 400}
vessel: {m11: 150, m22: 200}
actuators: {frame: skid, separation: 1.2, thruster: {max_forward: 300, max_reverse: 100}}
unrelated_key: {anything: [1, 2]}
boats:
  - id: 4
    law: lpsi
    initial: {x: 1, y: 2, heading_deg: 90, u: 0.5}
  - id: 7
    initial: {x: -3, y: 0, heading_deg: 0}
    vessel: {d11: 90}
    actuators: {frame: rudder, propeller: {max_forward: 500, max_reverse: 100}, rudder_gain: 20, wash_gain: 0.1}
  - id: 1
    law: virtual
environment:
  seed: 3
  current: {east: 0.1}
  noise: {position_m: 0.5}
sitl:
  sysids: {7: 12}
"""


def test_fleet_file_keys(tmp_path):
    p = tmp_path / "fleet.yaml"
    p.write_text(GOOD)
    f = load_fleet(str(p))
    assert f.origin == (47.5, 8.5, 400.0)
    assert [b.id for b in f.boats] == [4, 7]                 # the virtual leader is no hull
    assert [b.sysid for b in f.boats] == [1, 12]
    b4, b7 = f.boats
    assert b4.initial == (1.0, 2.0, math.pi / 2, 0.5, 0.0, 0.0)
    assert (b4.vessel.m11, b4.vessel.m22, b4.vessel.m33) == (150.0, 200.0, 80.0)
    assert (b7.vessel.m11, b7.vessel.d11) == (150.0, 90.0)
    assert b4.frame == "skid" and b4.thrust_limits == (300, 100) and b4.mixer.separation == 1.2
    assert b7.frame == "rudder" and b7.thrust_limits == (500, 100)
    env = f.settings.env
    assert env.seed == 3 and env.water.current_en == (0.1, 0.0) and env.noise_position_m == 0.5


def test_scenario_file_of_the_project_loads():
    f = load_fleet(str(REPO / "config" / "scenarios" / "seed-4.1-lpsi-circle.yaml"))
    assert [b.id for b in f.boats] == [2]


def test_example_fleet_files_load():
    files = sorted((REPO / "config" / "sitl").glob("*.yaml"))
    assert files
    for p in files:
        load_fleet(str(p))


BAD = [
    ("boats: []", "boats"),
    ("boats: [{id: 1}]", "boats[0].initial"),
    ("boats: [{id: 1, initial: {x: 0, y: 0}}]", "heading_deg"),
    ("boats: [{id: 1, initial: {x: 0, y: 0, heading_deg: a}}]", "boats[0].initial.heading_deg"),
    ("boats: [{id: x, initial: {x: 0, y: 0, heading_deg: 0}}]", "boats[0].id"),
    ("boats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}, {id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]",
     "duplicate"),
    ("vessel: {m11: -1}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "vessel.m11"),
    ("vessel: {mass: 3}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "vessel.mass"),
    ("actuators: {frame: hover}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "actuators"),
    ("boats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}, actuators: {frame: skid, separation: -1, "
     "thruster: {max_forward: 1, max_reverse: 1}}}]", "boats[0].actuators"),
    ("origin: {lat: 95, lon: 0}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "origin.lat"),
    ("sitl: {los: 0.1}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "sitl.los"),
    ("environment: {loss: 2}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "environment.loss"),
    ("sitl: {loss: 0.1}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "sitl.loss"),  # moved
    ("sitl: {sysids: {1: 255}}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "sitl.sysids"),
    ("sitl: {sysids: {9: 3}}\nboats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}}]", "sitl.sysids.9"),
    ("- just\n- a list", "mapping"),
]


@pytest.mark.parametrize("text,field", BAD)
def test_bad_fleet_file_names_the_field(tmp_path, text, field):
    with pytest.raises(FleetError) as err:
        fleet_from_dict(__import__("yaml").safe_load(text), "f.yaml")
    assert field in str(err.value) and "f.yaml" in str(err.value)


@pytest.mark.parametrize("argv,needle", [
    (["--vessels", "0"], "--vessels"),
    (["--home", "1,2,3"], "--home"),
    (["--home", "100,0,0,0"], "--home"),
    (["--fleet", "/nonexistent/fleet.yaml"], "cannot read"),
    (["--loss", "1.5"], "--loss"),
    (["--rate", "0"], "--rate"),
    (["--speedup", "-1"], "--speedup"),
    (["--base-port", "65530", "--vessels", "3"], "--base-port"),
    (["--out", "nohostport"], "--out"),
    (["--out", "127.0.0.1:99999"], "--out"),
    (["--vessels", "2", "--out-boats", "2"], "--out-boats: boat 2 does not exist"),
    (["--vessels", "2", "--out-boats", "0,x"], "--out-boats"),
    (["--current", "1"], "--current"),
    (["--wind=-1,0"], "--wind"),
    (["--control-port", "5"], "--lockstep"),
    (["--fleet", "x.yaml", "--vessels", "2"], "either"),
    (["--trace-every", "0"], "--trace-every"),
])
def test_bad_flags_exit_2(argv, needle, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("usv-sitl: error:") and needle in err


def test_bad_yaml_exit_2(tmp_path, capsys):
    p = tmp_path / "broken.yaml"
    p.write_text("boats: [ {id: 1, initial: {x: 0\n")
    assert cli.main(["--fleet", str(p)]) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_real_process_fails_before_opening_ports(tmp_path):
    """A bad config exits 2 even though the base port is taken: it never tried to bind it."""
    base = free_base_port(1)
    held = socket.socket()
    held.bind(("127.0.0.1", base))
    held.listen(1)
    try:
        bad = tmp_path / "bad.yaml"
        bad.write_text(textwrap.dedent("""
            boats: [{id: 1, initial: {x: 0, y: 0, heading_deg: 0}, vessel: {m33: 0}}]
        """))
        r = run_sitl("--fleet", str(bad), "--base-port", str(base))
        assert r.returncode == 2, r.stderr
        assert "boats[0].vessel.m33" in r.stderr and "ready" not in r.stdout
        r = run_sitl("--vessels", "2", "--bogus-flag")
        assert r.returncode == 2 and "usage" in r.stderr
        # with a good config the taken port is reported as such (status 1), proving the order
        r = run_sitl("--vessels", "1", "--base-port", str(base), "--lockstep")
        assert r.returncode == 1 and "cannot open the sockets" in r.stderr
    finally:
        held.close()


def test_negative_home_without_equals_sign(monkeypatch):
    seen = {}

    class Stop(Exception):
        pass

    def fake_open(self):
        seen["origin"] = self.spec.origin
        seen["theta"] = self.plant.state[0, 2]
        raise Stop

    monkeypatch.setattr(cli.Simulator, "open_records", fake_open)
    with pytest.raises(Stop):
        cli.main(["--vessels", "1", "--home", "-35.5,149.25,10,90", "--current", "-0.5,0.25"])
    assert seen["origin"] == (-35.5, 149.25, 10.0) and seen["theta"] == pytest.approx(0.0)
