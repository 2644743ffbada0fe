"""SecOC-style authentication of the HIL CAN frames: freshness value and truncated HMAC-SHA256 in the CAN FD payload.

In the style of AUTOSAR SecOC (Secure Onboard Communication), for the frame set ``secoc`` of ``auv_hil.dbc``
(``--can-auth KEYFILE``: HIL_SYNC_A, SENS_MOTION_A, SENS_POSE_A, ACT_ALL_A, FW_STATE_A, THETA_*_A). Every such
frame ends with

=============  =======  ====================================================================
signal         bytes    meaning
=============  =======  ====================================================================
``secoc_fv``   L-12..   freshness counter, 32 bits: +1 per transmitted frame of the ID (first 1)
``secoc_mac``  L-8..L   first 8 bytes of HMAC-SHA256(key, data ID | S | N | frame bytes 1..L-9)
=============  =======  ====================================================================

so the MAC covers the 16-bit E2E data ID (low byte first), the 32-bit session id S of the plant and the 32-bit
boot nonce N of the firmware (both little-endian, never sent in the MAC'd frames themselves), and every frame byte
except the CRC byte and the MAC (E2E header, signals, padding, freshness counter). The E2E CRC-8 is computed
last, over the whole frame (MAC included), and checked first: it still catches transmission errors cheaply.

Freshness value = (S, N, counter). The firmware draws N at start and announces it in its FW_STATE_A hello
frames (signal ``fw_nonce``, MAC'd with S = 0 before it knows a session); the plant draws S, binds N from the
first authentic hello, and carries S in HIL_SYNC_A; the firmware binds S from the first authentic HIL_SYNC_A
start (reset = 1), whose MAC covers its own N. So a frame recorded in another run (other S or N) never
verifies, and within a run the counter of each ID must increase (a replay is rejected). A 64-bit MAC leaves a
forger one chance in 2^64 per frame; every failed frame is counted (reason ``auth``).

The key is shared by the two nodes: a key file of exactly 32 bytes, or 64 hex digits (whitespace ignored), as
the MAVLink signing key. Key distribution, rotation and storage are outside the bench.
"""
from __future__ import annotations

import hmac
import os
import string
import struct

__all__ = ["KEY_BYTES", "MAC_BYTES", "FV_BYTES", "FV_MAX", "load_key", "random_id", "SecocContext"]

KEY_BYTES = 32
MAC_BYTES = 8
FV_BYTES = 4
FV_MAX = (1 << 32) - 1
_PREFIX = struct.Struct("<HII")
_HEX = frozenset(string.hexdigits.encode())


def load_key(path) -> bytes:
    """The shared key of ``--can-auth``: a file of exactly 32 bytes, or 64 hex digits.

    Parameters
    ----------
    path : str or os.PathLike
        Key file.

    Returns
    -------
    bytes
        32-byte key.

    Raises
    ------
    ValueError
        One line: missing/unreadable file, wrong length, not hex.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(4097)
    except OSError as exc:
        raise ValueError(f"--can-auth {path}: {exc.strerror or exc}") from None
    text = bytes(b for b in raw if b not in b" \t\r\n")
    if len(text) == 2 * KEY_BYTES and all(b in _HEX for b in text):
        return bytes.fromhex(text.decode("ascii"))
    if len(raw) == KEY_BYTES:
        return bytes(raw)
    raise ValueError(f"--can-auth {path}: a key file holds exactly {KEY_BYTES} bytes or {2 * KEY_BYTES} hex digits "
                     f"(got {len(raw)} bytes)")


def random_id(bits: int = 32) -> int:
    """A non-zero random ``bits``-bit integer from ``os.urandom`` (session ids and boot nonces)."""
    mask = (1 << bits) - 1
    while True:
        v = int.from_bytes(os.urandom(8), "little") & mask
        if v:
            return v


class SecocContext:
    """Key, session id S, boot nonce N and freshness counters of one node.

    Parameters
    ----------
    key : bytes
        Shared key (:func:`load_key`).
    role : {"plant", "firmware"}
        The plant draws S (N unknown until bound); the firmware draws N (S unknown until bound).

    Attributes
    ----------
    session, nonce : int or None
        S and N; the receiver binds the unknown one (see the module notes).
    tx_fv, rx_fv : dict[int, int]
        Last freshness counter sent / accepted per frame ID.
    """

    def __init__(self, key: bytes, role: str):
        if role not in ("plant", "firmware"):
            raise ValueError(f"SecOC role must be plant or firmware, not {role!r}")
        key = bytes(key)
        if len(key) != KEY_BYTES:
            raise ValueError(f"SecOC key must be {KEY_BYTES} bytes, got {len(key)}")
        self.key = key
        self.role = role
        self.session = random_id() if role == "plant" else None
        self.nonce = random_id() if role == "firmware" else None
        self.tx_fv = {}
        self.rx_fv = {}

    def next_fv(self, frame_id: int) -> int:
        """Freshness counter of the next frame of ``frame_id`` (1, 2, ...; saturates at 2^32 - 1, which the
        receiver then rejects as not fresh: the link stops rather than repeat a counter)."""
        v = min(self.tx_fv.get(frame_id, 0) + 1, FV_MAX)
        self.tx_fv[frame_id] = v
        return v

    def mac(self, data_id: int, session: int, nonce: int, covered) -> bytes:
        """The 8-byte truncated HMAC-SHA256 over data ID, S, N and the covered frame bytes."""
        return hmac.digest(self.key, _PREFIX.pack(data_id & 0xFFFF, session & 0xFFFFFFFF, nonce & 0xFFFFFFFF)
                           + bytes(covered), "sha256")[:MAC_BYTES]
