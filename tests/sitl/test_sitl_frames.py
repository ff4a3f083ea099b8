"""Frames on the wire: north is yaw 0 and +x of LOCAL_POSITION_NED, a right turn is a positive yawspeed,
lat/lon are pymap3d's conversion of the local position about the reported origin."""

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings, strategies as st

from usvctl.core import frames

from sitl.geo import Geodetic
from sitl_helpers import Gcs, Sitl, mavutil

ML = mavutil.mavlink
HOME = "-35.363262,149.165237,584,0"     # heading 0 = North, as ArduPilot's --home


@pytest.fixture()
def rig():
    with Sitl("--vessels", "1", f"--home={HOME}") as sim:
        gcs = Gcs(sim.ports[0])
        gcs.param_set("MOT_SLEWRATE", 0)
        for mid in (ML.MAVLINK_MSG_ID_ATTITUDE, ML.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                    ML.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
            gcs.set_interval(mid, 25)
        gcs.arm(True)
        sim.step(1)
        gcs.drain()
        yield sim, gcs
        gcs.close()


def drive(sim, gcs, ch1, ch3, seconds):
    msgs = []
    for _ in range(seconds):
        gcs.override(ch1, ch3)
        sim.step(100)
        msgs += gcs.drain()
    return msgs


def test_north_is_yaw_zero_and_positive_vx(rig):
    sim, gcs = rig
    msgs = drive(sim, gcs, 1500, 1800, 3)
    att = gcs.last(msgs, "ATTITUDE")
    lpn = gcs.last(msgs, "LOCAL_POSITION_NED")
    gpi = gcs.last(msgs, "GLOBAL_POSITION_INT")
    assert abs(att.yaw) < 1e-6 and att.yawspeed == 0.0
    assert lpn.vx > 0.5 and abs(lpn.vy) < 1e-6 and lpn.x > 1.0 and abs(lpn.y) < 1e-6 and lpn.z == 0
    assert gpi.vx > 50 and gpi.vy == 0 and gpi.hdg == 0
    assert gcs.last(msgs, "VFR_HUD").heading == 0


def test_right_turn_is_positive_yawspeed(rig):
    sim, gcs = rig
    msgs = drive(sim, gcs, 1700, 1700, 1)          # steering right, some throttle, for 1 s
    atts = gcs.of(msgs, "ATTITUDE")
    assert atts[-1].yawspeed > 0.1
    assert 0.1 < atts[-1].yaw < math.pi            # clockwise from North: toward East
    yaws = [a.yaw for a in atts]
    assert all(frames.wrap_pi(b - a) >= 0 for a, b in zip(yaws, yaws[1:]))
    lpn = gcs.last(msgs, "LOCAL_POSITION_NED")
    assert lpn.y > 0.1 and lpn.vy > 0               # it went East, to the right of North
    assert 0 < gcs.last(msgs, "GLOBAL_POSITION_INT").hdg < 18000
    msgs = drive(sim, gcs, 1200, 1700, 4)           # left turn: negative
    assert gcs.last(msgs, "ATTITUDE").yawspeed < -0.1


def test_latlon_is_pymap3d_of_local_position(rig):
    sim, gcs = rig
    gcs.request(ML.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    gcs.request(ML.MAVLINK_MSG_ID_HOME_POSITION)
    msgs = drive(sim, gcs, 1650, 1900, 6)
    org = gcs.last(msgs, "GPS_GLOBAL_ORIGIN")
    home = gcs.last(msgs, "HOME_POSITION")
    assert (org.latitude, org.longitude) == (home.latitude, home.longitude) == (-353632620, 1491652370)
    lpns = {m.time_boot_ms: m for m in gcs.of(msgs, "LOCAL_POSITION_NED")}
    # The boat starts at --home, a whole number of 1e-7 deg: its EKF origin (LOCAL_POSITION_NED's zero) is
    # exactly the GPS_GLOBAL_ORIGIN above. The SITL rounds the exact lat/lon to the nearest 1e-7 deg (0.5);
    # LOCAL_POSITION_NED is float32, |x| < 2^4 m here: half an ulp, 2^-21 m = 0.48 um, is < 6e-5 of 1e-7 deg
    # (1.11 cm of latitude, 0.91 cm of longitude); the SITL's pymap3d call on arrays equals the scalar one
    # (the next test). So 0.5 of rounding, and 1e-3 for the rest.
    checked = 0
    for g in gcs.of(msgs, "GLOBAL_POSITION_INT"):
        lp = lpns[g.time_boot_ms]
        assert abs(lp.x) < 16 and abs(lp.y) < 16
        lat, lon, _ = pymap3d.ned2geodetic(lp.x, lp.y, lp.z, org.latitude * 1e-7, org.longitude * 1e-7,
                                           org.altitude * 1e-3)
        assert abs(g.lat - lat * 1e7) <= 0.501 and abs(g.lon - lon * 1e7) <= 0.501
        checked += 1
    assert checked >= 100 and math.hypot(lp.x, lp.y) > 5.0


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3)), min_size=1, max_size=20),
       st.floats(-80, 80), st.floats(-179, 179))
def test_vectorised_geodetic_equals_frames(points, lat0, lon0):
    """sitl.geo calls pymap3d on arrays; it must agree with the scalar usvctl.core.frames reference. They are
    the same double-precision operations (equal on this machine); numpy's vector sin/cos/arctan2 may use SIMD
    code a few ulps from the scalar libm, 1e-15 deg each, and 1e-10 deg (11 um on the ground) bounds that
    through enu2geodetic's iteration with room to spare."""
    origin = (lat0, lon0, 10.0)
    e = np.array([p[0] for p in points])
    n = np.array([p[1] for p in points])
    lat, lon = Geodetic(origin)(e, n)
    for i, (pe, pn) in enumerate(points):
        rlat, rlon, _ = frames.geodetic_from_local(pe, pn, 0.0, origin)
        assert lat[i] == pytest.approx(rlat, abs=1e-10) and lon[i] == pytest.approx(rlon, abs=1e-10)
