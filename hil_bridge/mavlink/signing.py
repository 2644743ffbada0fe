"""MAVLink 2 message signing, checked in the right order and persisted across restarts.

pymavlink's own check stores a stream's timestamp *before* it compares the signature, so one frame with a
bad signature and timestamp 2**48 - 1 (anyone can send it) shuts the real ground station out; and its
stream table lives in memory only, so a captured signed frame replays after a vehicle restart.
:class:`Signing` replaces that check on a pymavlink ``MAVLink`` object (:meth:`Signing.install`):

1. the signature is verified first: the first 48 bits of SHA-256(secret_key + header + payload + CRC +
   link_id + timestamp) must equal the frame's last 6 bytes (constant-time compare); a frame that fails
   changes nothing;
2. a timestamp more than :data:`MAX_FUTURE_SKEW_S` ahead of the vehicle's signing clock is refused (a
   valid key with a broken clock must not push the stream, and our own clock, toward 2**48);
3. per stream (link id, sysid, compid) the timestamp must grow; a stream not seen before is accepted when
   it is at most :data:`NEW_STREAM_MAX_AGE_S` behind our own timestamp (the MAVLink rule);
4. only then the stream's timestamp and our own (max of both) move.

Timestamps are MAVLink's: 10 us units since 2015-01-01 00:00 UTC, 48 bits. Our outgoing timestamp is
max(wall clock, what was persisted, the newest timestamp accepted) and grows by one per signed frame; the
future bound is measured from max(wall clock, our outgoing timestamp).

**Persistence** (``state_path``, e.g. ``KEYFILE.timestamps``, JSON, written atomically via a temporary file,
fsync and ``os.replace``, by a writer thread so the tick loop never waits on the disk): the stream table,
written at most every ``save_interval_s`` while it changes and at :meth:`Signing.close`, and a *lease* on
our outgoing timestamp: the file holds a value
:data:`LEASE_S` ahead of what was sent, renewed before the outgoing timestamp reaches it, and a restart
starts at the lease, so outgoing timestamps grow across restarts even after a crash (a clean close
writes the exact value, so restarts do not push the vehicle ahead of the wall clock). Incoming frames
accepted in the last ``save_interval_s`` before a crash (not a clean close) are the only ones that could
replay after it. A state file that exists but does not parse is an error (ValueError), never a silent
fresh start: that would reopen every replay.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import struct
import tempfile
import threading
import time

__all__ = ["Signing", "signature", "wall_timestamp", "frame_timestamp", "TS_UNITS_PER_S", "TS_MAX",
           "MAX_FUTURE_SKEW_S", "NEW_STREAM_MAX_AGE_S", "LEASE_S", "REJECT_REASONS"]

EPOCH_2015_S = 1420070400          # 2015-01-01 00:00 UTC, MAVLink's signing epoch (Unix s)
TS_UNITS_PER_S = 100_000           # the timestamp counts 10 us units
TS_MAX = (1 << 48) - 1
MAX_FUTURE_SKEW_S = 60.0           # incoming timestamp at most this far ahead of our signing clock
NEW_STREAM_MAX_AGE_S = 60.0        # a new stream at most this far behind our own timestamp (MAVLink rule)
LEASE_S = 20.0                     # persisted outgoing-timestamp lease (well inside a peer's 60 s skew)
MAX_STREAMS = 256                  # stream table bound (only key holders can add entries)
_LEASE_UNITS = int(LEASE_S * TS_UNITS_PER_S)
_SIG_BLOCK = 13                    # link id (1) + timestamp (6) + signature (6)
_IFLAG_SIGNED = 0x01

#: rejection reasons counted by :class:`Signing` (``counts[reason]``)
REJECT_REASONS = ("bad_signature", "future_timestamp", "replayed", "stale_stream", "malformed")


def wall_timestamp(unix_s: float | None = None) -> int:
    """MAVLink signing timestamp of ``unix_s`` (default now): 10 us units since 2015-01-01, 48 bits."""
    t = time.time() if unix_s is None else unix_s
    return min(TS_MAX, max(0, int((t - EPOCH_2015_S) * TS_UNITS_PER_S)))


def signature(secret_key: bytes, signed_part) -> bytes:
    """First 6 bytes of SHA-256(secret_key + ``signed_part``).

    ``signed_part`` is the frame up to and including link id and timestamp: header, payload, CRC,
    link id, 6-byte timestamp (everything but the last 6 bytes of a signed frame).
    """
    h = hashlib.sha256()
    h.update(secret_key)
    h.update(signed_part)
    return h.digest()[:6]


def frame_timestamp(msgbuf) -> tuple | None:
    """(link_id, timestamp) of a signed MAVLink 2 frame, or None when the frame carries no signature."""
    if len(msgbuf) < 10 + 2 + _SIG_BLOCK or msgbuf[0] != 0xFD or not (msgbuf[2] & _IFLAG_SIGNED):
        return None
    lo, hi = struct.unpack_from("<IH", msgbuf, len(msgbuf) - 12)
    return int(msgbuf[-13]), lo | (hi << 32)


class Signing:
    """Signing state of one MAVLink endpoint (see the module docstring).

    Parameters
    ----------
    secret_key : bytes
        32 bytes.
    state_path : str, optional
        JSON file for the stream table and the outgoing-timestamp lease (restored here when it exists).
    allow_unsigned : collection of int, optional
        Message ids accepted unsigned (or with a failing signature, which is then counted as
        ``bad_signature`` but the message is handed on as unsigned, as pymavlink does).
    link_id : int
        Our link id in outgoing signatures.
    save_interval_s : float
        Least time between two writes of a changed stream table.
    max_future_skew_s : float
        Largest accepted lead of an incoming timestamp over max(wall clock, our timestamp).
    wall_clock, monotonic : callables, optional
        Time sources (tests); default ``time.time`` / ``time.monotonic`` (the latter paces the writes).
    """

    def __init__(self, secret_key: bytes, state_path=None, allow_unsigned=(), link_id: int = 0,
                 save_interval_s: float = 1.0, max_future_skew_s: float = MAX_FUTURE_SKEW_S,
                 wall_clock=None, monotonic=None):
        key = bytes(secret_key)
        if len(key) != 32:
            raise ValueError(f"signing key must be 32 bytes, got {len(key)}")
        if not 0 <= int(link_id) <= 255:
            raise ValueError(f"signing link id must be 0..255, got {link_id}")
        self.key = key
        self.state_path = None if state_path is None else os.fspath(state_path)
        self.allow_unsigned = frozenset(int(i) for i in allow_unsigned)
        self.link_id = int(link_id)
        self.save_interval_s = float(save_interval_s)
        self.skew_units = int(float(max_future_skew_s) * TS_UNITS_PER_S)
        self._wall = wall_clock or time.time
        self._mono = monotonic or time.monotonic
        self.streams: dict = {}
        self.counts = {"accepted": 0, "save_errors": 0, **{r: 0 for r in REJECT_REASONS}}
        self.mav = None
        self._own = 0                  # outgoing timestamp before install (then mav.signing.timestamp)
        self._lease = 0                # the last "start at least here" value asked to be written
        self._durable = 0              # ... and the last one known to be on disk
        self._cv = threading.Condition()
        self._pending = None
        self._busy = False
        self._writer = None
        self._stop = False
        self._dirty = False
        self._last_save = -math.inf
        if self.state_path is not None:
            self._restore()
        self._own = max(self._own, self.clock())

    # ------------------------------------------------------------------ clock and state
    def clock(self) -> int:
        """The wall clock as a signing timestamp."""
        return wall_timestamp(self._wall())

    @property
    def timestamp(self) -> int:
        """Our outgoing timestamp (the next frame we sign carries it)."""
        return int(self.mav.signing.timestamp) if self.mav is not None else self._own

    def _set_own(self, ts: int) -> None:
        if self.mav is not None:
            self.mav.signing.timestamp = ts
        else:
            self._own = ts

    def _restore(self) -> None:
        path = self.state_path
        try:
            with open(path, "r", encoding="utf-8") as fh:
                data = json.load(fh)
        except FileNotFoundError:
            return
        except (OSError, ValueError) as exc:
            raise ValueError(f"signing timestamps {path}: unreadable ({exc}); refusing a fresh start "
                             "(it would let captured frames replay): fix or remove the file") from None
        try:
            own = data["timestamp"]
            rows = data["streams"]
            if not (isinstance(own, int) and 0 <= own <= TS_MAX and isinstance(rows, list)
                    and len(rows) <= MAX_STREAMS):
                raise ValueError
            streams = {}
            for row in rows:
                link, sysid, compid, ts = row
                if not all(isinstance(v, int) and 0 <= v <= 255 for v in (link, sysid, compid)):
                    raise ValueError
                if not (isinstance(ts, int) and 0 <= ts <= TS_MAX):
                    raise ValueError
                streams[(link, sysid, compid)] = ts
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"signing timestamps {path}: not a timestamps file (expected "
                             '{"timestamp": int, "streams": [[link, sysid, compid, ts], ...]})') from None
        self.streams = streams
        # start at the lease (every frame sent before was below it) and above every timestamp accepted
        self._own = min(TS_MAX, max([own] + [ts + 1 for ts in streams.values()]))
        self._lease = self._durable = own

    def _snapshot(self, lease: bool) -> tuple:
        # a lease counts from the wall clock too: after a slow or failed write the timestamp catches up at once
        base = max(self.timestamp, self.clock()) if lease else self.timestamp
        value = min(TS_MAX, base + (_LEASE_UNITS if lease else 0))
        return value, {"timestamp": value,
                       "streams": [[k[0], k[1], k[2], ts] for k, ts in sorted(self.streams.items())]}

    def _write(self, data) -> None:
        d = os.path.dirname(os.path.abspath(self.state_path))
        fd, tmp = tempfile.mkstemp(prefix=".signing-", suffix=".tmp", dir=d)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(data, fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.state_path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise

    def save(self, lease: bool = True) -> None:
        """Write the state file now, in this thread (atomically, fsync'd).

        With ``lease`` the file says "start at least :data:`LEASE_S` above our timestamp" (crash-safe while
        running); without, it holds our exact next timestamp (a clean close: nothing more is sent).
        """
        if self.state_path is None:
            return
        value, data = self._snapshot(lease)
        self._write(data)
        self._lease = self._durable = value
        self._dirty = False
        self._last_save = self._mono()

    def _save_async(self) -> None:
        # a write with fsync takes ~10 ms on a loaded machine: too long for the tick loop, so a writer
        # thread does it; the outgoing timestamp is held below the lease that is known to be on disk
        value, data = self._snapshot(True)
        self._lease = value
        self._dirty = False
        self._last_save = self._mono()
        with self._cv:
            self._pending = (value, data)
            self._cv.notify_all()
        if self._writer is None:
            self._writer = threading.Thread(target=self._writer_loop, name="signing-timestamps", daemon=True)
            self._writer.start()

    def _writer_loop(self) -> None:
        while True:
            with self._cv:
                while self._pending is None and not self._stop:
                    self._cv.wait()
                if self._pending is None:
                    return
                value, data = self._pending
                self._pending = None
                self._busy = True
            try:
                self._write(data)
            except OSError:
                with self._cv:
                    self.counts["save_errors"] += 1
                    self._dirty = True          # retried after save_interval_s (service)
                    self._lease = self._durable
            else:
                with self._cv:
                    self._durable = max(self._durable, value)
            with self._cv:
                self._busy = False
                self._cv.notify_all()

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until the writer thread has written what was asked; False on timeout."""
        t_end = time.monotonic() + timeout_s
        with self._cv:
            while self._pending is not None or self._busy:
                left = t_end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
        return True

    def service(self) -> None:
        """Between polls: outgoing timestamp up to the wall clock; the file written when due (writer thread).

        Due, at most every ``save_interval_s``: the stream table changed, or the outgoing timestamp is within
        half a lease of the last lease asked for. With a state file the outgoing timestamp follows the wall
        clock only up to 1 s below the lease known to be on disk, so no frame is ever signed above what a
        restart starts from, even when a write is slow or fails.
        """
        target = self.clock()
        if self.state_path is not None:
            target = min(target, self._durable - TS_UNITS_PER_S)
        if target > self.timestamp:
            self._set_own(target)
        if self.state_path is None:
            return
        due = self._dirty or self.timestamp + _LEASE_UNITS // 2 >= self._lease
        if due and self._mono() - self._last_save >= self.save_interval_s:
            self._save_async()

    def close(self) -> None:
        """Stop the writer and persist the exact state (when there is a state file); sign nothing after."""
        if self._writer is not None:
            with self._cv:
                self._stop = True
                self._cv.notify_all()
            self._writer.join(5.0)
            self._writer = None
        if self.state_path is not None:
            self.save(lease=False)

    # ------------------------------------------------------------------ pymavlink hook
    def install(self, mav, sign_outgoing: bool = True) -> None:
        """Make pymavlink ``mav`` (a ``MAVLink`` object) sign with this state and check with :meth:`check`."""
        s = mav.signing
        s.secret_key = self.key
        s.sign_outgoing = bool(sign_outgoing)
        s.link_id = self.link_id
        s.timestamp = max(self._own, self.clock())
        allow = self.allow_unsigned
        s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allow
        # pymavlink's decode calls self.check_signature(msgbuf, srcSystem, srcComponent) for signed frames;
        # an instance attribute takes the place of its method
        mav.check_signature = self.check
        self.mav = mav
        if self.state_path is not None and self._lease <= s.timestamp:
            try:
                self.save()           # take the first lease before anything is signed
            except OSError as exc:
                raise ValueError(f"signing timestamps {self.state_path}: cannot write ({exc})") from None

    def check(self, msgbuf, src_system: int, src_component: int) -> bool:
        """True when the signed frame ``msgbuf`` is authentic and fresh; only then do timestamps move.

        The one function the parse path calls for a signed frame (pymavlink's ``check_signature`` slot).
        Every refusal is counted in ``counts`` under its reason.
        """
        lt = frame_timestamp(msgbuf)
        if lt is None:
            self.counts["malformed"] += 1
            return False
        link_id, ts = lt
        if not hmac.compare_digest(signature(self.key, bytes(msgbuf[:-6])), bytes(msgbuf[-6:])):
            self.counts["bad_signature"] += 1
            return False
        if ts > max(self.clock(), self.timestamp) + self.skew_units:
            self.counts["future_timestamp"] += 1
            return False
        key = (link_id, int(src_system), int(src_component))
        last = self.streams.get(key)
        own = self.timestamp
        if last is not None:
            if ts <= last:
                self.counts["replayed"] += 1
                return False
        elif ts + int(NEW_STREAM_MAX_AGE_S * TS_UNITS_PER_S) < own:
            self.counts["stale_stream"] += 1
            return False
        if last is None and len(self.streams) >= MAX_STREAMS:
            del self.streams[min(self.streams, key=self.streams.get)]   # drop the stalest stream
        self.streams[key] = ts
        if ts > own:
            self._set_own(ts)
        self._dirty = True
        self.counts["accepted"] += 1
        return True

    def rejects(self) -> int:
        """Signed frames refused, all reasons."""
        return sum(self.counts[r] for r in REJECT_REASONS)
