"""The state codec (byte layout, round trip, rejection of bad payloads) and the extrapolation math."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings, strategies as st

from usvctl.core import state_codec as sc
from usvctl.core.state_codec import NeighbourState, decode, encode, fleet_tag

TAG = fleet_tag("alpha")
F32_MAX = 3.0e38
FLOATS = ("x", "y", "theta", "vx", "vy", "omega", "ax", "ay", "alpha")


def sample(**kw) -> NeighbourState:
    base = dict(boat=7, epoch=513, seq=123456789, stamp=1765620000.125, x=-1234.5, y=678.25,
                theta=1.25, vx=2.5, vy=-0.75, omega=0.125, ax=0.5, ay=-0.25, alpha=0.0625,
                accel_valid=True)
    base.update(kw)
    return NeighbourState(**base)


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


f32s = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
states = st.builds(
    NeighbourState, boat=st.integers(0, 255), epoch=st.integers(0, 0xFFFF),
    seq=st.integers(0, 0xFFFFFFFF),
    stamp=st.floats(min_value=-1e12, max_value=1e12, allow_nan=False, allow_infinity=False),
    x=f32s, y=f32s, theta=f32s, vx=f32s, vy=f32s, omega=f32s, ax=f32s, ay=f32s, alpha=f32s,
    accel_valid=st.booleans())


def test_size_within_radio_budget():
    assert sc.STATE_SIZE == 55 <= 64
    assert len(encode(sample(), TAG)) == sc.STATE_SIZE


def test_byte_layout_matches_the_docstring():
    b = encode(sample(), TAG)
    assert b[0] == 1                                   # version first
    assert b[1] == 0x01                                # flags: accel valid
    assert b[2] == 7                                   # boat
    assert int.from_bytes(b[3:5], "little") == TAG     # fleet tag
    assert int.from_bytes(b[5:7], "little") == 513     # epoch
    assert int.from_bytes(b[7:11], "little") == 123456789
    assert struct.unpack("<d", b[11:19])[0] == 1765620000.125
    got = struct.unpack("<9f", b[19:55])
    assert got == tuple(f32(getattr(sample(), n)) for n in FLOATS)
    assert encode(sample(accel_valid=False), TAG)[1] == 0


def test_fleet_tag_is_stable_and_distinguishes_fleets():
    # BLAKE2s-16 of the UTF-8 name, little-endian: the same in every process and Python version
    import hashlib
    assert TAG == int.from_bytes(hashlib.blake2s(b"alpha", digest_size=2).digest(), "little")
    assert fleet_tag("alpha") != fleet_tag("bravo")
    assert 0 <= fleet_tag("x" * 100) <= 0xFFFF


@settings(max_examples=300, deadline=None)
@given(states, st.integers(0, 0xFFFF))
def test_round_trip(s, tag):
    b = encode(s, tag)
    assert len(b) == sc.STATE_SIZE <= 64
    d = decode(b, tag)
    assert (d.boat, d.epoch, d.seq, d.stamp, d.accel_valid) == (s.boat, s.epoch, s.seq, s.stamp,
                                                                 s.accel_valid)
    for n in FLOATS:
        want = getattr(s, n) if (s.accel_valid or n not in ("ax", "ay", "alpha")) else 0.0
        assert getattr(d, n) == f32(want)
    assert encode(d, tag) == encode(s, tag)


def test_accelerations_not_sent_when_not_valid():
    d = decode(encode(sample(accel_valid=False), TAG), TAG)
    assert (d.ax, d.ay, d.alpha, d.accel_valid) == (0.0, 0.0, 0.0, False)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_value_error(data):
    try:
        decode(data, TAG)
    except ValueError as e:
        assert getattr(e, "counter", None) in ("dropped_malformed", "dropped_version", "dropped_foreign")


@pytest.mark.parametrize("n", range(0, sc.STATE_SIZE))
def test_truncated_is_malformed(n):
    b = encode(sample(), TAG)[:n]
    with pytest.raises(ValueError) as ei:
        decode(b, TAG)
    assert ei.value.counter == "dropped_malformed"


def test_too_long_is_malformed():
    with pytest.raises(sc.MalformedPayload, match="size 56"):
        decode(encode(sample(), TAG) + b"\0", TAG)


@pytest.mark.parametrize("version", [0, 2, 255])
def test_wrong_version(version):
    b = bytearray(encode(sample(), TAG))
    b[0] = version
    with pytest.raises(sc.UnsupportedVersion, match="version"):
        decode(bytes(b), TAG)


def test_reserved_flags():
    b = bytearray(encode(sample(), TAG))
    b[1] |= 0x80
    with pytest.raises(sc.MalformedPayload, match="reserved"):
        decode(bytes(b), TAG)


def test_foreign_fleet_tag():
    with pytest.raises(sc.ForeignPayload, match="fleet tag"):
        decode(encode(sample(), fleet_tag("bravo")), TAG)


@pytest.mark.parametrize("field", ("stamp",) + FLOATS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_fields_rejected_both_ways(field, bad):
    with pytest.raises(ValueError, match=field):
        encode(sample(**{field: bad}), TAG)
    # forge the payload behind the encoder's back
    b = bytearray(encode(sample(), TAG))
    if field == "stamp":
        b[11:19] = struct.pack("<d", bad)
    else:
        off = 19 + 4 * FLOATS.index(field)
        b[off:off + 4] = struct.pack("<f", bad)
    with pytest.raises(sc.MalformedPayload, match=field):
        decode(bytes(b), TAG)


@pytest.mark.parametrize("kw", [dict(boat=256), dict(boat=-1), dict(epoch=65536), dict(seq=2 ** 32),
                                dict(seq=-1), dict(x=1e39)])
def test_encode_rejects_out_of_range(kw):
    with pytest.raises(ValueError):
        encode(sample(**kw), TAG)


# ---- extrapolation -------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(st.floats(-2.0, 2.0), f32s, f32s, st.floats(-3, 3), st.floats(-5, 5), st.floats(-5, 5),
       st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
def test_extrapolation_is_constant_acceleration(dt, x, y, theta, vx, vy, omega, ax, ay, alpha):
    s = NeighbourState(1, 0, 0, 100.0, x, y, theta, vx, vy, omega, ax, ay, alpha, True)
    e = s.extrapolate(100.0 + dt)
    tol = 1e-9 * (1 + abs(x) + abs(y))
    assert e.stamp == 100.0 + dt
    assert math.isclose(e.x, x + vx * dt + 0.5 * ax * dt * dt, abs_tol=tol)
    assert math.isclose(e.y, y + vy * dt + 0.5 * ay * dt * dt, abs_tol=tol)
    assert math.isclose(e.vx, vx + ax * dt, abs_tol=1e-12)
    assert math.isclose(e.vy, vy + ay * dt, abs_tol=1e-12)
    assert math.isclose(e.omega, omega + alpha * dt, abs_tol=1e-12)
    dth = (e.theta - (theta + omega * dt + 0.5 * alpha * dt * dt)) % (2 * math.pi)
    assert min(dth, 2 * math.pi - dth) < 1e-9
    assert -math.pi <= e.theta < math.pi
    assert (e.ax, e.ay, e.alpha, e.boat, e.seq, e.accel_valid) == (ax, ay, alpha, 1, 0, True)


def test_extrapolation_matches_exact_motion_under_constant_acceleration():
    # a body with constant acceleration from rest: x(t) = a t^2 / 2, exact for any horizon
    s0 = NeighbourState(1, 0, 0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.4, -0.2, 0.1, True)
    s1 = s0.extrapolate(11.0)
    s2 = s1.extrapolate(12.5)
    assert math.isclose(s2.x, 0.5 * 0.4 * 2.5 ** 2) and math.isclose(s2.y, -0.5 * 0.2 * 2.5 ** 2)
    assert math.isclose(s2.theta, 0.5 * 0.1 * 2.5 ** 2)
    assert math.isclose(s2.vx, 0.4 * 2.5) and math.isclose(s2.omega, 0.1 * 2.5)
    assert s0.extrapolate(10.0) == s0


def test_extrapolated_heading_wraps():
    s = NeighbourState(1, 0, 0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 1.0)
    assert math.isclose(s.extrapolate(1.0).theta, 4.0 - 2 * math.pi)
