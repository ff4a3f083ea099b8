"""The neighbour state message: a versioned, compact, little-endian binary schema.

One message per boat per control tick (20-50 Hz) on ``usv/<fleet>/<boat>/state``. Fleets share
telemetry radios of a few tens of kbit/s, so the payload is kept to 55 bytes (budget: 64).

Byte layout, schema version 1 (``struct`` format ``<BBBHHIdfffffffff``, no padding)::

    offset size type  field    meaning
    ------ ---- ----  -------  ---------------------------------------------------------------
     0     1    u8    version  schema version, 1; first so that any later schema is told apart
     1     1    u8    flags    bit 0: acceleration valid (ax, ay, alpha are the sender's commanded
                               accelerations, seed Eq. 2); bits 1-7 reserved, must be 0
     2     1    u8    boat     sender's boat id (0-255); must equal the <boat> of the key
     3     2    u16   fleet    fleet tag: BLAKE2s-16 of the fleet name (UTF-8), little-endian;
                               rejects a payload from another fleet sharing the network or radio
     5     2    u16   epoch    formation epoch the sender is flying (the "epoch" of the last
                               formation command it accepted)
     7     4    u32   seq      sequence number, +1 per message, wraps at 2^32
    11     8    f64   stamp    fleet time in seconds (the sender's autopilot clock)
    19     4    f32   x        position East in the fleet's local ENU plane, m
    23     4    f32   y        position North, m
    27     4    f32   theta    heading, rad, counter-clockwise from East
    31     4    f32   vx       world-frame velocity East, m/s
    35     4    f32   vy       world-frame velocity North, m/s
    39     4    f32   omega    yaw rate, rad/s, counter-clockwise
    43     4    f32   ax       world-frame acceleration East, m/s^2   (0 when flag bit 0 is clear)
    47     4    f32   ay       world-frame acceleration North, m/s^2  (0 when flag bit 0 is clear)
    51     4    f32   alpha    yaw acceleration, rad/s^2              (0 when flag bit 0 is clear)
    55                         end (STATE_SIZE)

f32 keeps positions to better than 1 cm within 65 km of the fleet origin (0.5 mm at 8 km); the
timestamp stays f64 because fleet time may be a Unix epoch time.

``decode`` checks, in this order, and raises a subclass of ``ValueError`` naming the reason:
empty payload, version byte, size, reserved flag bits, fleet tag, non-finite numbers. The class
tells the receiver which counter to bump: ``MalformedPayload`` (size, flags, non-finite numbers),
``UnsupportedVersion`` and ``ForeignPayload`` (another fleet; the bus also raises it when the boat id
in the payload is not the one in the key).

Pure module: no I/O, no clock, no zenoh.
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass, replace

from usvctl.core.frames import wrap_pi

SCHEMA_VERSION = 1
FLAG_ACCEL_VALID = 0x01
_RESERVED_FLAGS = 0xFF & ~FLAG_ACCEL_VALID

_STRUCT = struct.Struct("<BBBHHIdfffffffff")
STATE_SIZE = _STRUCT.size  # 55
assert STATE_SIZE == 55

_FLOAT_FIELDS = ("stamp", "x", "y", "theta", "vx", "vy", "omega", "ax", "ay", "alpha")


class MalformedPayload(ValueError):
    """Wrong size, reserved flag bits set, or a non-finite number."""

    counter = "dropped_malformed"


class UnsupportedVersion(ValueError):
    """The version byte is not one this code reads."""

    counter = "dropped_version"


class ForeignPayload(ValueError):
    """A well-formed payload that is not ours: another fleet, or another boat than the key names."""

    counter = "dropped_foreign"


def fleet_tag(fleet: str) -> int:
    """The u16 tag of a fleet name: the first two bytes (little-endian) of its BLAKE2s-16 digest.

    Stable across processes and Python versions (unlike ``hash``)."""
    return int.from_bytes(hashlib.blake2s(fleet.encode("utf-8"), digest_size=2).digest(), "little")


@dataclass(frozen=True)
class NeighbourState:
    """A boat's state as the neighbour bus carries it (core frame: ENU plane, theta CCW from East, SI).

    ``stamp`` is fleet time (s). ``ax, ay, alpha`` are the sender's commanded accelerations when
    ``accel_valid``; in a state the bus hands out with ``accel_valid`` False they are the receiver's
    estimate from successive states (0 until two states have arrived).
    """

    boat: int
    epoch: int
    seq: int
    stamp: float
    x: float
    y: float
    theta: float
    vx: float
    vy: float
    omega: float
    ax: float = 0.0
    ay: float = 0.0
    alpha: float = 0.0
    accel_valid: bool = False

    def extrapolate(self, now: float) -> NeighbourState:
        """The state at fleet time ``now`` under constant acceleration over the age ``now - stamp``.

        p(now) = p + v dt + a dt^2 / 2, v(now) = v + a dt, theta(now) = theta + omega dt + alpha dt^2 / 2
        (wrapped to [-pi, pi)), omega(now) = omega + alpha dt; accelerations unchanged. A negative age
        (the neighbour's clock slightly ahead) extrapolates backwards with the same formulas.
        """
        dt = now - self.stamp
        if dt == 0.0:
            return self
        h = 0.5 * dt * dt
        return replace(
            self,
            stamp=now,
            x=self.x + self.vx * dt + self.ax * h,
            y=self.y + self.vy * dt + self.ay * h,
            theta=wrap_pi(self.theta + self.omega * dt + self.alpha * h),
            vx=self.vx + self.ax * dt,
            vy=self.vy + self.ay * dt,
            omega=self.omega + self.alpha * dt,
        )


def encode(s: NeighbourState, fleet_tag: int) -> bytes:
    """The 55-byte version-1 payload of ``s``. ``ValueError`` if a field is out of its range or a
    number is not finite (or does not fit an f32): the sender never puts garbage on the air."""
    if not 0 <= s.boat <= 0xFF:
        raise ValueError(f"boat id {s.boat} out of range 0..255")
    if not 0 <= s.epoch <= 0xFFFF:
        raise ValueError(f"formation epoch {s.epoch} out of range 0..65535")
    if not 0 <= s.seq <= 0xFFFFFFFF:
        raise ValueError(f"seq {s.seq} out of range 0..2^32-1")
    if not 0 <= fleet_tag <= 0xFFFF:
        raise ValueError(f"fleet tag {fleet_tag} out of range 0..65535")
    valid = bool(s.accel_valid)
    values = [float(getattr(s, name)) for name in _FLOAT_FIELDS]
    for name, v in zip(_FLOAT_FIELDS, values):
        if not math.isfinite(v):
            raise ValueError(f"{name} is not finite ({v})")
    if not valid:
        values[7:10] = [0.0, 0.0, 0.0]
    try:
        return _STRUCT.pack(SCHEMA_VERSION, FLAG_ACCEL_VALID if valid else 0, s.boat, fleet_tag,
                            s.epoch, s.seq, *values)
    except (struct.error, OverflowError) as e:  # |value| beyond f32
        raise ValueError(f"state does not fit the schema: {e}") from None


def decode(data: bytes, fleet_tag: int) -> NeighbourState:
    """The state in a version-1 payload; a ``ValueError`` subclass naming the reason otherwise."""
    data = bytes(data)
    if not data:
        raise MalformedPayload("empty payload")
    if data[0] != SCHEMA_VERSION:
        raise UnsupportedVersion(f"schema version {data[0]}, expected {SCHEMA_VERSION}")
    if len(data) != STATE_SIZE:
        raise MalformedPayload(f"size {len(data)} bytes, expected {STATE_SIZE}")
    (_, flags, boat, tag, epoch, seq, stamp, x, y, theta, vx, vy, omega, ax, ay,
     alpha) = _STRUCT.unpack(data)
    if flags & _RESERVED_FLAGS:
        raise MalformedPayload(f"reserved flag bits set (flags 0x{flags:02x})")
    if tag != fleet_tag:
        raise ForeignPayload(f"fleet tag 0x{tag:04x}, expected 0x{fleet_tag:04x}")
    values = (stamp, x, y, theta, vx, vy, omega, ax, ay, alpha)
    for name, v in zip(_FLOAT_FIELDS, values):
        if not math.isfinite(v):
            raise MalformedPayload(f"{name} is not finite ({v})")
    return NeighbourState(boat, epoch, seq, stamp, x, y, theta, vx, vy, omega, ax, ay, alpha,
                          bool(flags & FLAG_ACCEL_VALID))
