"""MAVLink 2 signing of one simulated boat, as ArduPilot does it once a key is set up.

ArduPilot (libraries/GCS_MAVLink/GCS_Signing.cpp, and the MAVLink C library's ``mavlink_signature_check`` in
mavlink_helpers.h that it runs on every frame):

- SETUP_SIGNING stores the key and its ``initial_timestamp`` and activates them at once on every link
  (``load_signing_key``: the timestamp starts a minute past the stored one); an all-zero key with a zero timestamp
  turns signing off. ArduPilot has no separate rule for SETUP_SIGNING: it is checked like any other frame, so
  it is taken while the boat has no key (every link is unsigned at the time), or signed with the key it has, or
  on channel 0 (USB). The simulator's TCP and UDP links are telemetry ports, not USB: none is trusted.
- With a key, every incoming frame must carry a signature of that key (SHA-256 of the key and the frame,
  first 6 bytes) whose 48-bit timestamp is later than the last one of its stream (link id, sysid, component;
  equal is a replay); a stream not seen before is taken if its timestamp is at most a minute behind the
  boat's. The signature is checked before the timestamp, so a forged frame moves no stream on.
- What fails is refused unless ``accept_unsigned_callback`` takes it: only RADIO_STATUS and RADIO (a radio
  modem's own frames, which it cannot sign). MAVLink 1 frames cannot be signed: unsigned.
- Everything the boat sends is signed (link id = the channel; the simulator's boat signs once for all its links,
  link id 0), its timestamp moved up to the GPS time (``update_signing_timestamp``; here the simulated Unix time,
  every tick) and to every accepted frame's, and by one for each frame sent.

Refused frames are not handled at all, and counted by class: ``unsigned_refused``, ``bad_signature``,
``replay_refused`` (timestamp not after the stream's last), ``old_timestamp`` (a new stream more than a minute
behind); ``signed_ok`` counts the frames taken, ``unsigned_allowed`` the RADIO_STATUS / RADIO taken unsigned.
"""

from __future__ import annotations

import hashlib

from usvctl.config.signing import KEY_BYTES, signing_timestamp

from sitl.mav import mavlink as m

ACCEPT_UNSIGNED = frozenset({m.MAVLINK_MSG_ID_RADIO_STATUS, m.MAVLINK_MSG_ID_RADIO})
NEW_STREAM_MAX_BEHIND = 60 * 100_000        # 10 us units: a minute
LOAD_AHEAD = 60 * 100_000                   # load_signing_key: a minute past the stored timestamp
SIGNATURE_LEN = 13                          # link id, 6-byte timestamp, 6-byte signature


class BoatSigning:
    """The signing state of one boat around its encoder (``mav``, whose ``signing`` holds key and timestamp)."""

    def __init__(self, mav: m.MAVLink, key: bytes | None = None, unix_s: float | None = None):
        self.mav = mav
        self.streams: dict[tuple[int, int, int], int] = {}
        if key is not None:
            self.install(key, signing_timestamp(unix_s) if unix_s is not None else 0, ahead=False)

    @property
    def active(self) -> bool:
        return self.mav.signing.secret_key is not None

    def install(self, key: bytes, initial_timestamp: int, ahead: bool = True) -> None:
        """A key (SETUP_SIGNING or the command line); all zero with timestamp 0 turns signing off."""
        sg = self.mav.signing
        if not any(key) and initial_timestamp == 0:
            sg.secret_key, sg.sign_outgoing, sg.timestamp = None, False, 0
            self.streams.clear()
            return
        if len(key) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes")
        sg.secret_key = bytes(key)
        sg.sign_outgoing = True
        sg.link_id = 0
        sg.timestamp = max(sg.timestamp, initial_timestamp + (LOAD_AHEAD if ahead else 0))

    def clock(self, unix_s: float) -> None:
        """The GPS time (update_signing_timestamp): the timestamp never falls behind it."""
        if self.active:
            ts = signing_timestamp(unix_s)
            if ts > self.mav.signing.timestamp:
                self.mav.signing.timestamp = ts

    def check(self, msg) -> str:
        """The class of one parsed frame: "signed_ok", "unsigned_allowed", or why it is refused
        ("unsigned_refused", "bad_signature", "replay_refused", "old_timestamp"). Only for an active key."""
        buf = bytes(msg.get_msgbuf())
        # the header's flag, not msg.get_signed(): pymavlink sets that only when its own parser checked the key
        signed = len(buf) > 10 + 2 + SIGNATURE_LEN and buf[0] == m.PROTOCOL_MARKER_V2 and buf[2] & m.MAVLINK_IFLAG_SIGNED
        verdict = self._verify(buf) if signed else "unsigned_refused"
        if verdict != "signed_ok" and msg.get_msgId() in ACCEPT_UNSIGNED:
            return "unsigned_allowed"
        return verdict

    def _verify(self, buf: bytes) -> str:
        sg = self.mav.signing
        if hashlib.sha256(sg.secret_key + buf[:-6]).digest()[:6] != buf[-6:]:
            return "bad_signature"
        stamp = int.from_bytes(buf[-12:-6], "little")
        sysid, compid = buf[5], buf[6]
        stream = (buf[-13], sysid, compid)
        last = self.streams.get(stream)
        if last is None:
            if stamp + NEW_STREAM_MAX_BEHIND < sg.timestamp:
                return "old_timestamp"
        elif stamp <= last:
            return "replay_refused"
        self.streams[stream] = stamp
        if stamp > sg.timestamp:
            sg.timestamp = stamp
        return "signed_ok"
