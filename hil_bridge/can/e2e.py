"""End-to-end protection of HIL CAN frames (AUTOSAR E2E profile 1 style).

Every frame of ``auv_hil.dbc`` starts with a 24-bit header (Intel bit numbering):

======  =======  ==========================================================
field   bits     meaning
======  =======  ==========================================================
crc8    0-7      CRC-8 SAE J1850 over data-ID bytes + payload bytes 1..n-1
alive   8-11     alive counter, +1 mod 16 per transmitted frame of the ID
tick12  12-23    low 12 bits of the tick the frame belongs to
======  =======  ==========================================================

CRC-8 SAE J1850: polynomial 0x1D (x^8 + x^4 + x^3 + x^2 + 1, primitive), initial value 0xFF, final
XOR 0xFF, no reflection; check value 0x4B for ``b"123456789"``. As in AUTOSAR profile 1 (data-ID mode
"both"), the CRC runs first over the 16-bit data ID (low byte, then high byte), then over every frame byte
except the CRC byte itself, in one pass. The data ID is never sent; it is the message attribute
``E2EDataID`` in the DBC, so a payload that is valid for one frame ID does not verify under another.

Because the polynomial is primitive (period 255) and a protected message is at most 2 data-ID bytes + 24
frame bytes = 208 bits here, every 1-bit and every 2-bit error anywhere in the frame (CRC byte included)
is detected, and so is any error confined to one byte (a burst of at most 8 bits in CRC bit order).
Other error patterns pass with probability about 1/256. The authenticated frames of the ``secoc`` set (32
and 48 bytes, :mod:`hil_bridge.can.secoc`) are longer than that guarantee; their integrity is the MAC's.
E2E is integrity, not authentication: anyone on the bus can compute these CRCs.
"""

__all__ = [
    "ALIVE_MOD",
    "TICK_BITS",
    "TICK_MOD",
    "crc8_j1850",
    "e2e_crc",
    "tick_delta",
    "counter_delta",
]

ALIVE_MOD = 16
TICK_BITS = 12
TICK_MOD = 1 << TICK_BITS
_TICK_HALF = TICK_MOD // 2

_POLY = 0x1D


def _make_table():
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ _POLY) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_TABLE = _make_table()


def crc8_j1850(data, init=0xFF, xor_out=0xFF):
    """CRC-8 SAE J1850 of a byte sequence.

    Parameters
    ----------
    data : bytes-like or iterable of int
        Bytes to protect.
    init : int, optional
        Initial register value (0xFF for J1850).
    xor_out : int, optional
        Value XORed into the final register (0xFF for J1850).

    Returns
    -------
    int
        CRC in 0..255. ``crc8_j1850(b"123456789") == 0x4B``.
    """
    crc = init
    table = _TABLE
    for b in data:
        crc = table[crc ^ b]
    return crc ^ xor_out


def e2e_crc(data_id, frame):
    """E2E CRC of a frame: J1850 over data ID (low, high byte) then ``frame[1:]``.

    Parameters
    ----------
    data_id : int
        16-bit data ID of the message (DBC attribute ``E2EDataID``).
    frame : bytes-like
        The whole frame payload; byte 0 (the CRC byte) is skipped.

    Returns
    -------
    int
        CRC value to store in (or compare with) ``frame[0]``.
    """
    table = _TABLE
    crc = table[0xFF ^ (data_id & 0xFF)]
    crc = table[crc ^ ((data_id >> 8) & 0xFF)]
    for i in range(1, len(frame)):
        crc = table[crc ^ frame[i]]
    return crc ^ 0xFF


def tick_delta(tick12, reference_tick):
    """Signed difference between a 12-bit wire tick and a full reference tick.

    Parameters
    ----------
    tick12 : int
        Tick field of a frame (0..4095).
    reference_tick : int
        Full tick the receiver expects.

    Returns
    -------
    int
        ``d`` in [-2048, 2047] with ``(reference_tick + d) % 4096 == tick12``; the frame's full tick is
        ``reference_tick + d``.
    """
    return ((tick12 - reference_tick + _TICK_HALF) & (TICK_MOD - 1)) - _TICK_HALF


def counter_delta(alive, last_alive):
    """Alive-counter step from the last accepted value, in 0..15 (1 = in sequence, 0 = repeated)."""
    return (alive - last_alive) & (ALIVE_MOD - 1)
