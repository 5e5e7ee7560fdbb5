"""MAVLink 2 message signing: the settings of a link, its timestamps, and the one check of
incoming signatures that the codec (ground station side) and the simulated vehicles both use.

No pymavlink here: a signature is ``sha256(key + frame[:-6])[:6]`` over the frame's bytes, and
the frame layout (magic, incompatibility flags, the 13-byte signature block: link id, 48-bit
timestamp, signature) is all it needs.

Checked *before* any state is recorded. pymavlink's ``MAVLink.check_signature`` stores a stream's
timestamp before it compares the signature, so one forged packet (any signature, a far-future
timestamp, the link id and source of a real peer) makes every later genuine packet of that stream
look like a replay: the stream is blocked. :class:`SignatureGuard` verifies the SHA-256 signature
first and only then updates the per-stream timestamp, so forgeries change nothing. Its users decode
with a pymavlink parser that has no key and so never runs pymavlink's check.

Rules (MAVLink signing spec): a signed frame is accepted when its 48-bit signature is
``sha256(key + frame[:-6])[:6]`` and its timestamp is newer than the last accepted one of its stream
``(link_id, sysid, compid)``; a new stream may start at most one minute behind the newest timestamp
seen. Unsigned or wrongly signed frames are accepted only for message ids in the allow-list
(pymavlink's ``allow_unsigned_callback`` semantics).

Far-future timestamps: the spec bounds how far a new stream may lag, not how far a timestamp may
lead. A timestamp once accepted is a floor for its stream (and, persisted, across restarts), so one
correctly signed frame from a peer with a wrong clock could lock that stream out for as long as its
clock was ahead, and would push the "newest seen" mark so far that every new stream looks stale. We
therefore reject signed frames more than :data:`FUTURE_SLACK_TICKS` (one minute, the same window as
the new-stream rule) ahead of our own clock (verdict FUTURE) and record nothing for them. Frames with
a wrong signature never change any state, whatever their timestamp.

Outgoing timestamps (:func:`gcqap_mission.mavlink.codec.pack_frame`): pymavlink only adds 1 per
signed frame, so a timestamp set once at start falls behind the clock by the sender's uptime, and a
peer that checks new streams against its own clock rejects the stream after a minute. Before each
frame the timestamp is raised to the clock (never lowered: it stays strictly increasing).

Persistence: :meth:`SignatureGuard.export_streams` / :meth:`SignatureGuard.restore_streams` carry
the per-stream timestamps across a restart (the spec asks for it), so a frame captured before a
restart is still a replay afterwards.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from gcqap_mission.errors import ConfigError

SIGNING_EPOCH_UNIX_S = 1_420_070_400  # signing timestamps count from 2015-01-01 00:00 UTC
TICKS_PER_S = 100_000  # signing timestamps count 10 microseconds
NEW_STREAM_SLACK_TICKS = 60 * TICKS_PER_S  # a new stream may start this far behind the newest
FUTURE_SLACK_TICKS = 60 * TICKS_PER_S  # signed frames further ahead of our clock are dropped

MAGIC_V2 = 0xFD  # first byte of a MAVLink 2 frame
IFLAG_SIGNED = 0x01  # incompatibility flag (frame byte 2): the frame carries a signature
SIGNATURE_LEN = 6  # the signature proper, the frame's last bytes
SIGNATURE_BLOCK_LEN = 13  # link id (1) + timestamp (6) + signature (6)


@dataclass(frozen=True, slots=True, kw_only=True)
class Signing:
    """MAVLink 2 signing settings of one link.

    Attributes:
        key: The 32-byte secret key.
        link_id: Our link id in outgoing signatures (0..255).
        initial_timestamp: Floor of the outgoing timestamps (10 us units since 2015), e.g. the
            last one used before a restart; None = the clock alone. Each frame carries
            ``max(clock, previous + 1)``.
        allow_unsigned: Message names accepted unsigned (e.g. ``{"HEARTBEAT"}``); none by default.
    """

    key: bytes
    link_id: int = 0
    initial_timestamp: int | None = None
    allow_unsigned: frozenset[str] = field(default_factory=frozenset)

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise ConfigError("signing key must be 32 bytes (64 hex digits)", field="signing_key")
        if not 0 <= self.link_id <= 255:
            raise ConfigError("link id must be 0..255", field="link_id")

    @classmethod
    def from_hex(cls, text: str, **kwargs: object) -> Signing:
        """A key given as 64 hex digits (ConfigError otherwise)."""
        try:
            key = bytes.fromhex(text)
        except ValueError as exc:
            raise ConfigError("signing key is not hex", field="--signing-key") from exc
        if len(key) != 32:
            raise ConfigError("signing key must be 64 hex digits", field="--signing-key")
        return cls(key=key, **kwargs)  # type: ignore[arg-type]


def signing_timestamp_at(unix_s: float) -> int:
    """The MAVLink signing timestamp (10 us units since 2015-01-01 UTC) of a Unix time."""
    return max(1, int((unix_s - SIGNING_EPOCH_UNIX_S) * TICKS_PER_S))


def signing_timestamp_now() -> int:
    """The current MAVLink signing timestamp (10 us units since 2015-01-01 UTC)."""
    return signing_timestamp_at(time.time())


class Verdict(enum.Enum):
    """What :meth:`SignatureGuard.check` made of a frame."""

    SIGNED = "signed"  # good signature, fresh timestamp
    ALLOWED = "allowed"  # unsigned or badly signed, but on the allow-list
    UNSIGNED = "unsigned"  # rejected: no signature
    BAD_SIGNATURE = "bad_signature"  # rejected: signature does not match
    REPLAY = "replay"  # rejected: timestamp not newer than the stream's last
    STALE = "stale"  # rejected: a new stream more than a minute in the past
    FUTURE = "future"  # rejected: more than a minute ahead of our clock
    MAVLINK1 = "mavlink1"  # rejected: MAVLink 1 frames cannot be signed

    @property
    def accepted(self) -> bool:
        return self in (Verdict.SIGNED, Verdict.ALLOWED)


class SignatureGuard:
    """Checks incoming frames against one secret key; keeps per-stream timestamps.

    Args:
        key: The 32-byte secret key.
        allow_ids: Message ids accepted unsigned (e.g. HEARTBEAT).
        wall_clock: Unix time source for the "new stream not too old" rule.
    """

    def __init__(
        self,
        key: bytes,
        *,
        allow_ids: frozenset[int],
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self._key = bytes(key)
        self._allow_ids = allow_ids
        self._wall_clock = wall_clock
        self._streams: dict[tuple[int, int, int], int] = {}
        self._newest = signing_timestamp_at(wall_clock())
        self.counts: Counter[Verdict] = Counter()
        self.version = 0  # bumped whenever a stream timestamp moves (for persistence)

    def check(self, frame: bytes) -> Verdict:
        """Judge one whole frame; only an accepted signed frame changes the guard's state."""
        verdict = self._judge(frame)
        self.counts[verdict] += 1
        return verdict

    def _judge(self, frame: bytes) -> Verdict:
        if frame[0] != MAGIC_V2:
            msgid = frame[5] if len(frame) > 5 else -1
            return Verdict.ALLOWED if msgid in self._allow_ids else Verdict.MAVLINK1
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16
        allowed = msgid in self._allow_ids
        if not frame[2] & IFLAG_SIGNED:
            return Verdict.ALLOWED if allowed else Verdict.UNSIGNED
        expected = hashlib.sha256(self._key + frame[:-SIGNATURE_LEN]).digest()[:SIGNATURE_LEN]
        if not hmac.compare_digest(expected, frame[-SIGNATURE_LEN:]):
            return Verdict.ALLOWED if allowed else Verdict.BAD_SIGNATURE
        link_id = frame[-SIGNATURE_BLOCK_LEN]
        timestamp = int.from_bytes(frame[-SIGNATURE_BLOCK_LEN + 1 : -SIGNATURE_LEN], "little")
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if last is not None and timestamp <= last:
            return Verdict.REPLAY
        now = signing_timestamp_at(self._wall_clock())
        if timestamp > now + FUTURE_SLACK_TICKS:
            return Verdict.FUTURE
        if last is None:
            self._newest = max(self._newest, now)
            if timestamp + NEW_STREAM_SLACK_TICKS < self._newest:
                return Verdict.STALE
        self._streams[stream] = timestamp
        self._newest = max(self._newest, timestamp)
        self.version += 1
        return Verdict.SIGNED

    def export_streams(self) -> dict[str, int]:
        """The last accepted timestamp of each stream, keyed ``"link_id/sysid/compid"``."""
        return {f"{k[0]}/{k[1]}/{k[2]}": t for k, t in sorted(self._streams.items())}

    def restore_streams(self, streams: dict[str, int]) -> None:
        """Take back :meth:`export_streams` output (after a restart); keeps the larger values."""
        for key, value in streams.items():
            parts = tuple(int(p) for p in key.split("/"))
            if len(parts) != 3 or not all(0 <= p <= 255 for p in parts):
                raise ValueError(f"bad signing stream key {key!r}")
            stream = (parts[0], parts[1], parts[2])
            self._streams[stream] = max(int(value), self._streams.get(stream, 0))
            self._newest = max(self._newest, int(value))


__all__ = [
    "FUTURE_SLACK_TICKS",
    "NEW_STREAM_SLACK_TICKS",
    "SIGNING_EPOCH_UNIX_S",
    "SignatureGuard",
    "Signing",
    "TICKS_PER_S",
    "Verdict",
    "signing_timestamp_at",
    "signing_timestamp_now",
]
