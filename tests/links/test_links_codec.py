"""The state codec (byte layout, round trip, rejection of bad payloads), the extrapolation math, and a structured
mutation fuzz of the codec and the neighbour table."""

from __future__ import annotations

import math
import os
import random
import struct
from collections import Counter
from dataclasses import replace as _replace

import pytest
from hypothesis import given, settings, strategies as st

from usvctl.core import neighbours as nb, state_codec as sc
from usvctl.core.neighbours import TABLE_COUNTERS, NeighbourTable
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


# ---- structured mutation fuzz: valid payloads, mutated by class, through decode and the neighbour table ----
#
# Every example is a valid state (hypothesis), encoded, and every mutant class below is applied to it once
# (positions and values from a Random seeded by the example). Each mutant goes through ``decode`` and through a
# fresh ``NeighbourTable`` that has already accepted the state's predecessor (same boat, stamp 50 ms earlier,
# seq - 1), so a well-formed mutant reaches the table's ordering, sequence and estimate logic. The oracle is
# independent of the product: a per-field reference reading of the bytes (LAYOUT, not ``state_codec._STRUCT``)
# and the documented check order. Per class the test counts how many mutants ran and how far into ``decode``
# they got, and asserts both at the end: a class that stops reaching its code fails the test.

# hypothesis examples; every class runs once per example (more, or fewer: USVCTL_FUZZ_SCALE=10)
FUZZ_EXAMPLES = max(4, round(300 * float(os.environ.get("USVCTL_FUZZ_SCALE", "1"))))
LAYOUT = (("version", 0, "B"), ("flags", 1, "B"), ("boat", 2, "B"), ("fleet", 3, "H"), ("epoch", 5, "H"),
          ("seq", 7, "I"), ("stamp", 11, "d")) + tuple((n, 19 + 4 * i, "f") for i, n in enumerate(FLOATS))
FIELD = {name: (off, fmt) for name, off, fmt in LAYOUT}
assert LAYOUT[-1][1] + 4 == sc.STATE_SIZE
FLOAT_FIELDS = ("stamp",) + FLOATS
STATE_FIELDS = ("boat", "epoch", "seq") + FLOAT_FIELDS      # the fields of a NeighbourState read from bytes
OTHER_BOAT, UNTRACKED = 200, 201        # a tracked neighbour that is not the sender; a boat not tracked
FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
HUGE = {"f": (FLT_MAX, -FLT_MAX, 1e38, -1e38, 1.1754943508222875e-38, 1.401298464324817e-45, -1.4e-45, -0.0),
        "d": (1.7976931348623157e308, -1.7976931348623157e308, 1e300, -1e300, 5e-324, -0.0)}
NON_FINITE = {"f": (b"\x00\x00\xc0\x7f", b"\x00\x00\x80\x7f", b"\x00\x00\x80\xff", b"\x01\x00\x80\x7f",
                    b"\xff\xff\xff\xff"),                     # qNaN, +inf, -inf, sNaN, negative NaN, all bits
              "d": (struct.pack("<d", math.nan), struct.pack("<d", math.inf), struct.pack("<d", -math.inf),
                    b"\x01\x00\x00\x00\x00\x00\xf0\x7f", b"\xff" * 8)}
SWAP_GROUPS = {"swap:u8": ("version", "flags", "boat"), "swap:u16": ("fleet", "epoch"),
               "swap:32bit": ("seq",) + FLOATS}            # same-size fields: seq <-> an f32 reinterprets bits
# classes whose mutants must all get past the version and size checks, into the flags / tag / number checks
LOGIC_CLASSES_EXCLUDED = {"bit:version", "byte:version", "truncate", "extend", "swap:u8"}

fuzz_counts: Counter = Counter()        # class -> mutants run
fuzz_stage: Counter = Counter()         # (class, stage) -> mutants; stage: version | size | logic
fuzz_outcome: Counter = Counter()       # (class, table counter that went up) -> mutants


def ref_read(b: bytes, name: str):
    off, fmt = FIELD[name]
    return struct.unpack_from("<" + fmt, b, off)[0]


def ref_bits(fmt: str, v) -> bytes:
    return struct.pack("<" + fmt, v)


def ref_expect(b: bytes):
    """What ``decode(b, TAG)`` must do, from the docstring's check order: an exception class (and the field
    it names, for a non-finite number), or the dict of state fields as raw values."""
    if not b:
        return sc.MalformedPayload, "empty"
    if b[0] != 1:
        return sc.UnsupportedVersion, "version"
    if len(b) != sc.STATE_SIZE:
        return sc.MalformedPayload, "size"
    if ref_read(b, "flags") & 0xFE:
        return sc.MalformedPayload, "reserved"
    if ref_read(b, "fleet") != TAG:
        return sc.ForeignPayload, "fleet tag"
    for n in FLOAT_FIELDS:
        if not math.isfinite(ref_read(b, n)):
            return sc.MalformedPayload, n
    fields = {n: ref_read(b, n) for n in STATE_FIELDS}
    fields["accel_valid"] = bool(ref_read(b, "flags") & 1)
    return fields, None


def state_bits(s: NeighbourState) -> dict:
    """A state's fields as bytes (so that -0.0 != 0.0 and NaN payloads are told apart)."""
    out = {n: ref_bits(FIELD[n][1], getattr(s, n)) for n in STATE_FIELDS}
    out["accel_valid"] = s.accel_valid
    return out


def changed_regions(a: bytes, b: bytes) -> set:
    """Names of the layout fields whose bytes differ (payloads of equal length)."""
    return {n for n, off, fmt in LAYOUT if a[off:off + struct.calcsize(fmt)] != b[off:off + struct.calcsize(fmt)]}


def put(b: bytes, name: str, raw: bytes) -> bytes:
    off, _ = FIELD[name]
    return b[:off] + raw + b[off + len(raw):]


def put_value(b: bytes, name: str, v) -> bytes:
    return put(b, name, ref_bits(FIELD[name][1], v))


def stage_of(err) -> str:
    """How far into ``decode`` the product got, from what it raised."""
    if isinstance(err, sc.UnsupportedVersion):
        return "version"
    if isinstance(err, sc.MalformedPayload) and ("size" in str(err) or "empty" in str(err)):
        return "size"
    return "logic"


def mutants(valid: bytes, prev: NeighbourState, rng):
    """(class, payload, key) for one valid payload: every class once."""
    size = lambda n: struct.calcsize(FIELD[n][1])
    boat = valid[2]
    for name, off, fmt in LAYOUT:
        i = off + rng.randrange(size(name))
        bit = 1 << rng.randrange(8)
        yield f"bit:{name}", valid[:i] + bytes([valid[i] ^ bit]) + valid[i + 1:], boat
        new = rng.choice([v for v in range(256) if v != valid[i]])
        yield f"byte:{name}", valid[:i] + bytes([new]) + valid[i + 1:], boat
    for name in FLOAT_FIELDS:
        fmt = FIELD[name][1]
        yield f"nonfinite:{name}", put(valid, name, rng.choice(NON_FINITE[fmt])), boat
        yield f"huge:{name}", put_value(valid, name, rng.choice(HUGE[fmt])), boat
    yield "truncate", valid[:rng.randrange(sc.STATE_SIZE)], boat
    yield "extend", valid + bytes(rng.randrange(256) for _ in range(rng.randint(1, 64))), boat
    for cls, group in SWAP_GROUPS.items():
        a, c = rng.sample(group, 2)
        ra, rc = (valid[FIELD[n][0]:FIELD[n][0] + size(n)] for n in (a, c))
        yield cls, put(put(valid, a, rc), c, ra), boat
    # out-of-range but well-formed: what the table (not the codec) must sort out
    yield "stamp_not_newer", put_value(valid, "stamp", prev.stamp - rng.choice([0.0, 1e-3, 1.0, 1e6])), boat
    yield "stamp_negative", put_value(valid, "stamp", -rng.uniform(0.0, 2e12)), boat
    yield "seq_backwards", put_value(valid, "seq", (prev.seq - rng.randint(0, 2 ** 31)) & 0xFFFFFFFF), boat
    yield "seq_gap", put_value(valid, "seq", (prev.seq + rng.randint(2, 2 ** 31 - 1)) & 0xFFFFFFFF), boat
    yield "boat_not_key", put_value(valid, "boat", rng.choice([OTHER_BOAT, UNTRACKED, (boat + 1) % 256])), boat
    yield "key_not_neighbour", put_value(valid, "boat", UNTRACKED), UNTRACKED
    yield "foreign_fleet", put_value(valid, "fleet", rng.choice([t for t in (0, 0xFFFF, TAG ^ 1, fleet_tag("bravo"))
                                                                 if t != TAG])), boat
    yield "reserved_flags", put_value(valid, "flags", (valid[1] & 1) | (rng.randrange(1, 128) << 1)), boat
    yield "valid", valid, boat


def check_class(cls: str, m: bytes, valid: bytes, err, got: NeighbourState | None, base: NeighbourState):
    """What each class must do, stated a priori (beyond agreeing with the reference reading)."""
    kind, _, field = cls.partition(":")
    if field == "version" or cls == "foreign_fleet" or field == "fleet":
        assert isinstance(err, sc.ForeignPayload if "fleet" in cls else sc.UnsupportedVersion), err
    elif field == "flags" and kind in ("bit", "byte"):
        if m[1] & 0xFE:
            assert isinstance(err, sc.MalformedPayload) and "reserved" in str(err), err
        else:
            assert err is None and got.accel_valid == bool(m[1] & 1)
    elif kind in ("bit", "byte") and field in ("boat", "epoch", "seq"):
        assert err is None and getattr(got, field) != getattr(base, field)
    elif kind in ("bit", "byte"):                  # a float: a different finite number, or rejected by name
        if err is None:
            assert ref_bits(FIELD[field][1], getattr(got, field)) != ref_bits(FIELD[field][1], getattr(base, field))
        else:
            assert isinstance(err, sc.MalformedPayload) and field in str(err), err
    elif kind == "nonfinite":
        assert isinstance(err, sc.MalformedPayload) and f"{field} is not finite" in str(err), err
    elif kind == "huge":
        assert err is None and ref_bits(FIELD[field][1], getattr(got, field)) == m[FIELD[field][0]:][
            :struct.calcsize(FIELD[field][1])]
    elif cls in ("truncate", "extend"):
        assert isinstance(err, sc.MalformedPayload) and stage_of(err) == "size", err
    elif cls == "reserved_flags":
        assert isinstance(err, sc.MalformedPayload) and "reserved" in str(err), err
    elif cls in ("stamp_not_newer", "stamp_negative", "seq_backwards", "seq_gap", "boat_not_key",
                 "key_not_neighbour", "valid"):
        assert err is None, err


def table_expect(expect, key: int, prev: NeighbourState) -> dict:
    """The counter deltas ``on_payload(key, m)`` must cause, given the reference reading of m."""
    fields, _ = expect
    if isinstance(fields, type):
        return {fields.counter: 1}
    if fields["boat"] != key or key not in (prev.boat, OTHER_BOAT):
        return {"dropped_foreign": 1}
    out = {}
    if key == prev.boat:
        gap = (fields["seq"] - prev.seq) & 0xFFFFFFFF
        if 1 < gap < 0x80000000:
            out["seq_gaps"] = gap - 1
        if fields["stamp"] <= prev.stamp:
            out["dropped_old"] = 1
            return out
    if (not math.hypot(fields["vx"], fields["vy"]) <= nb.MAX_SPEED_MPS or not abs(fields["omega"]) <= nb.MAX_YAW_RATE_RPS
            or fields["accel_valid"] and (not math.hypot(fields["ax"], fields["ay"]) <= nb.MAX_ACCEL_MPS2
                                          or not abs(fields["alpha"]) <= nb.MAX_ANGULAR_ACCEL_RPS2)):
        out["dropped_implausible"] = 1      # no boat is in such a state (core.neighbours, "Plausibility")
        return out
    out["received"] = 1
    return out


def run_mutant(cls: str, m: bytes, key: int, valid: bytes, prev_payload: bytes, prev: NeighbourState,
               base: NeighbourState) -> None:
    fuzz_counts[cls] += 1
    expect = ref_expect(m)
    err = got = None
    try:
        got = decode(m, TAG)
    except ValueError as e:
        err = e
    fuzz_stage[cls, "logic" if err is None else stage_of(err)] += 1
    # 1. decode agrees with the reference reading of the bytes
    if isinstance(expect[0], type):
        assert type(err) is expect[0], (cls, m.hex(), err)
        assert expect[1] in str(err), (cls, m.hex(), err)
    else:
        assert err is None, (cls, m.hex(), err)
        want = {n: ref_bits(FIELD[n][1], v) for n, v in expect[0].items() if n != "accel_valid"}
        want["accel_valid"] = expect[0]["accel_valid"]
        assert state_bits(got) == want, (cls, m.hex())
        assert all(math.isfinite(getattr(got, n)) for n in FLOAT_FIELDS), (cls, m.hex())
        # ... and differs from the valid state exactly in the fields whose bytes were mutated
        regions = changed_regions(valid, m) if len(m) == len(valid) else set(STATE_FIELDS)
        mutated = {"accel_valid" if n == "flags" else n for n in regions}
        old, new = state_bits(base), state_bits(got)
        assert {n for n in new if new[n] != old[n]} == mutated, (cls, m.hex(), mutated)
    check_class(cls, m, valid, err, got, base)
    # 2. the table: exactly the right counter moves, by one; an accepted state is finite
    table = NeighbourTable([prev.boat, OTHER_BOAT], TAG)
    table.on_alive(prev.boat, True)
    assert table.on_payload(prev.boat, prev_payload)
    before = dict(table.counters)
    accepted = table.on_payload(key, m)
    delta = {k: table.counters[k] - before[k] for k in TABLE_COUNTERS if table.counters[k] != before[k]}
    assert delta == table_expect(expect, key, prev), (cls, m.hex(), delta)
    assert accepted == ("received" in delta)
    fuzz_outcome[cls, next(k for k in ("received", "dropped_malformed", "dropped_version", "dropped_foreign",
                                       "dropped_old", "dropped_implausible") if k in delta)] += 1
    if accepted:
        s = table.last_state(key)
        assert all(math.isfinite(getattr(s, n)) for n in FLOAT_FIELDS), (cls, m.hex(), s)
        if key == prev.boat:                               # and so is what the controller gets of it
            for now in (s.stamp, s.stamp + 0.4):
                view, _ = table.neighbour(key, now)
                assert view is not None and all(math.isfinite(getattr(view, n)) for n in FLOAT_FIELDS), (cls, m.hex())
    else:
        assert table.last_drop is not None
        assert table.last_state(prev.boat).seq == prev.seq


@settings(max_examples=FUZZ_EXAMPLES, deadline=None, database=None)
@given(states.filter(lambda s: s.boat not in (OTHER_BOAT, UNTRACKED) and not nb.implausible(s)),   # a boat's own
       st.integers(0, 2 ** 32 - 1))
def _fuzz_one_state(s, seed):
    rng = random.Random(seed)       # mutation choices: hypothesis reports the seed of a failing example
    valid = encode(s, TAG)
    base = decode(valid, TAG)
    prev = decode(encode(_replace(s, seq=(s.seq - 1) & 0xFFFFFFFF, stamp=s.stamp - 0.05), TAG), TAG)
    assert prev.stamp < base.stamp
    prev_payload = encode(prev, TAG)
    for cls, m, key in mutants(valid, prev, rng):
        run_mutant(cls, m, key, valid, prev_payload, prev, base)


def test_structured_mutation_fuzz_reaches_the_logic():
    fuzz_counts.clear(), fuzz_stage.clear(), fuzz_outcome.clear()
    _fuzz_one_state()
    classes = sorted(fuzz_counts)
    report = {c: (fuzz_counts[c], {st_: fuzz_stage[c, st_] for st_ in ("version", "size", "logic")
                                   if fuzz_stage[c, st_]},
                  {o: n for (c2, o), n in fuzz_outcome.items() if c2 == c}) for c in classes}
    print("\nstate codec mutants per class:", report)
    assert len(classes) == 2 * len(LAYOUT) + 2 * len(FLOAT_FIELDS) + len(SWAP_GROUPS) + 11
    for c in classes:                                      # every class exercised, many times
        assert fuzz_counts[c] >= FUZZ_EXAMPLES * 3 // 4, (c, report[c])
        if c not in LOGIC_CLASSES_EXCLUDED:                # ... and reaching the code it is meant for
            assert fuzz_stage[c, "logic"] == fuzz_counts[c], (c, report[c])
    total = sum(fuzz_counts.values())
    logic = sum(n for (c, st_), n in fuzz_stage.items() if st_ == "logic")
    assert logic >= 0.9 * total, (logic, total)            # the random-bytes fuzz got 0 of 500 past the size
    # and the classes that exist for a table reason reached it
    for c, outcome in (("valid", "received"), ("stamp_not_newer", "dropped_old"), ("seq_backwards", "received"),
                       ("seq_gap", "received"), ("boat_not_key", "dropped_foreign"),
                       ("key_not_neighbour", "dropped_foreign"), ("foreign_fleet", "dropped_foreign"),
                       ("reserved_flags", "dropped_malformed"), ("truncate", "dropped_malformed"),
                       ("bit:version", "dropped_version"), ("nonfinite:x", "dropped_malformed")):
        assert fuzz_outcome[c, outcome] == fuzz_counts[c], (c, report[c])
    for c in ("bit:stamp", "huge:stamp", "stamp_negative"):   # both sides of the ordering check were taken
        assert fuzz_outcome[c, "received"] > 0 and fuzz_outcome[c, "dropped_old"] > 0, (c, report[c])


def test_estimated_acceleration_stays_finite_for_a_tiny_stamp_step():
    """Found by the fuzz: the estimate divided a velocity step by a stamp step that may be subnormal; it
    overflowed to inf in an accepted state and extrapolation made inf / NaN. Below 1 ms there is no estimate."""
    # two well-formed payloads (hex): stamp 0.0 then 5e-324 (the smallest subnormal), vx 0 then 1 m/s
    first = encode(NeighbourState(3, 0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), TAG)
    second = encode(NeighbourState(3, 0, 1, 5e-324, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0), TAG)
    assert second.hex() == ("010003" + TAG.to_bytes(2, "little").hex() + "0000" + "01000000" + "0100000000000000"
                            + "00000000" * 3 + "0000803f" + "00000000" * 5)
    table = NeighbourTable([3], TAG)
    table.on_alive(3, True)
    assert table.on_payload(3, first) and table.on_payload(3, second)
    s = table.last_state(3)
    assert all(math.isfinite(getattr(s, n)) for n in FLOAT_FIELDS), s          # was ax = inf
    view, _ = table.neighbour(3, 0.1)
    assert all(math.isfinite(getattr(view, n)) for n in FLOAT_FIELDS), view    # was x = vx = inf
