"""A python-can bus over a serial byte stream: the DBC frames framed for the firmware's UART (processor in the loop).

One frame on the stream (both directions, written by :func:`pack_frame`, read by :class:`Deframer`)::

    0xA5 0x5A LEN ID_LO ID_HI DATA[LEN] CRC_LO CRC_HI

LEN = data bytes 0..64; ID = the 11-bit CAN ID, bit 15 set for a CAN FD frame; CRC-16/CCITT-FALSE (poly 0x1021,
init 0xFFFF, no reflection, no final xor; check value 0x29B1 for ``b"123456789"``) over LEN, ID_LO, ID_HI and DATA.
A receiver scans for the sync bytes, counts and drops a frame with a bad CRC or length and resynchronizes at the
next sync. The payloads are the DBC's unchanged (E2E CRC-8, alive counter, tick), so the plant's CAN endpoint
(:class:`~hil_bridge.links.can_link.PlantCanEndpoint`) runs over :class:`SerialFrameBus` as over any python-can bus.
The C end is :file:`firmware_py/c/fw_node.c`.

The stream is a TCP connection to 127.0.0.1:PORT: the host build of the firmware listens there, and so does QEMU
for the board's UART (``-chardev socket,server=on``). :class:`SerialFrameBus` connects with a bounded retry.
"""
from __future__ import annotations

import select
import socket
import time

import can

__all__ = ["SYNC", "FD_FLAG", "MAX_DATA", "crc16_ccitt", "pack_frame", "Deframer", "SerialFrameBus", "connect"]

SYNC = b"\xa5\x5a"
FD_FLAG = 0x8000
MAX_DATA = 64
_OVERHEAD = 7


def _table():
    t = []
    for b in range(256):
        c = b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
        t.append(c)
    return tuple(t)


_T = _table()


def crc16_ccitt(data, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``crc16_ccitt(b"123456789") == 0x29B1``)."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _T[((crc >> 8) ^ b) & 0xFF]
    return crc


def pack_frame(arbitration_id: int, data, is_fd: bool = False) -> bytes:
    """The bytes of one frame on the serial line.

    Parameters
    ----------
    arbitration_id : int
        11-bit CAN ID.
    data : bytes-like
        0..64 payload bytes.
    is_fd : bool
        CAN FD frame (bit 15 of the ID field).

    Returns
    -------
    bytes
    """
    n = len(data)
    if not 0 <= n <= MAX_DATA or not 0 <= arbitration_id <= 0x7FF:
        raise ValueError(f"serial frame: ID 0x{arbitration_id:X} with {n} bytes cannot be framed")
    wid = arbitration_id | (FD_FLAG if is_fd else 0)
    body = bytes((n, wid & 0xFF, wid >> 8)) + bytes(data)
    crc = crc16_ccitt(body)
    return SYNC + body + bytes((crc & 0xFF, crc >> 8))


class Deframer:
    """Byte stream -> frames, with the counters of what it dropped.

    Attributes
    ----------
    frames, bad_crc, bad_length, skipped_bytes : int
        Good frames, frames dropped for their CRC or length, bytes outside any frame (garbage, lost sync).
    """

    def __init__(self):
        self.buf = bytearray()
        self.frames = self.bad_crc = self.bad_length = self.skipped_bytes = 0

    def counts(self) -> dict:
        return {"frames": self.frames, "bad_crc": self.bad_crc, "bad_length": self.bad_length,
                "skipped_bytes": self.skipped_bytes}

    def feed(self, chunk) -> list:
        """Add bytes; returns the frames completed, ``[(id, is_fd, bytes)]``."""
        buf = self.buf
        buf += chunk
        out = []
        while True:
            i = buf.find(SYNC)
            if i < 0:
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                self.skipped_bytes += len(buf) - keep
                del buf[:len(buf) - keep]
                return out
            if i:
                self.skipped_bytes += i
                del buf[:i]
            if len(buf) < 3:
                return out
            n = buf[2]
            if n > MAX_DATA:
                self.bad_length += 1
                del buf[:3]          # rescan after the bad length byte
                continue
            if len(buf) < n + _OVERHEAD:
                return out
            body = bytes(buf[2:5 + n])
            crc = buf[5 + n] | (buf[6 + n] << 8)
            if crc16_ccitt(body) != crc:
                self.bad_crc += 1
                del buf[:n + _OVERHEAD]   # drop the frame, scan on after it (as fw_node.c)
                continue
            wid = body[1] | (body[2] << 8)
            out.append((wid & 0x7FF, bool(wid & FD_FLAG), body[3:]))
            self.frames += 1
            del buf[:n + _OVERHEAD]


def connect(port: int, timeout_s: float = 10.0, host: str = "127.0.0.1") -> socket.socket:
    """A TCP connection to ``host:port`` (loopback only), retried every 50 ms for ``timeout_s``.

    Raises
    ------
    ConnectionError
        Nobody accepted within the bound (one line).
    """
    if host not in ("127.0.0.1", "localhost"):
        raise ValueError(f"the serial line is loopback only, not {host!r}")
    t_end = time.monotonic() + timeout_s
    last = None
    while True:
        try:
            s = socket.create_connection(("127.0.0.1", int(port)), timeout=min(1.0, max(0.05, timeout_s)))
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            s.setblocking(False)
            return s
        except OSError as exc:
            last = exc
        if time.monotonic() >= t_end:
            raise ConnectionError(f"no firmware serial line on 127.0.0.1:{port} within {timeout_s:g} s "
                                  f"({type(last).__name__}: {last})")
        time.sleep(0.05)


class SerialFrameBus(can.BusABC):
    """python-can bus (python-can < 5) whose wire is the framed byte stream of a firmware's serial line.

    Parameters
    ----------
    channel : int or str
        TCP port on 127.0.0.1 (``"127.0.0.1:PORT"`` or ``PORT``).
    connect_timeout_s : float, optional
        Bound on the connection retries.

    Attributes
    ----------
    deframer : Deframer
        Its counters are the line's bad frames (``bad_crc``, ``bad_length``, ``skipped_bytes``).
    """

    def __init__(self, channel, connect_timeout_s: float = 10.0, **kwargs):
        port = int(str(channel).rsplit(":", 1)[-1])
        self.channel_info = f"serial-frames 127.0.0.1:{port}"
        self._sock = connect(port, connect_timeout_s)
        self.deframer = Deframer()
        self._queue = []
        self._closed = False
        super().__init__(channel=channel, **kwargs)

    def send(self, msg, timeout=None):
        self.send_many([msg], timeout)

    def send_many(self, msgs, timeout=None):
        """All messages in one write (a group of frames per tick)."""
        data = b"".join(pack_frame(m.arbitration_id, m.data, m.is_fd) for m in msgs)
        t_end = time.monotonic() + (5.0 if timeout is None else max(float(timeout), 0.5))
        view = memoryview(data)
        while view:
            try:
                n = self._sock.send(view)
                view = view[n:]
            except BlockingIOError:
                if time.monotonic() > t_end:
                    raise can.CanOperationError("serial line send timed out") from None
                select.select([], [self._sock], [], 0.05)
            except OSError as exc:
                raise can.CanOperationError(f"the firmware closed the serial line ({type(exc).__name__})") from None

    def _fill(self, timeout):
        r, _, _ = select.select([self._sock], [], [], max(0.0, timeout))
        if not r:
            return False
        try:
            chunk = self._sock.recv(65536)
        except BlockingIOError:
            return False
        except OSError as exc:        # reset: the firmware process died with bytes unread
            raise can.CanOperationError(f"the firmware closed the serial line ({type(exc).__name__})") from None
        if not chunk:
            raise can.CanOperationError("the firmware closed the serial line")
        for fid, fd, payload in self.deframer.feed(chunk):
            self._queue.append(can.Message(arbitration_id=fid, is_extended_id=False, is_fd=fd, data=payload,
                                           dlc=len(payload), timestamp=time.time(), check=False))
        return True

    def _recv_internal(self, timeout):
        t_end = None if timeout is None else time.monotonic() + timeout
        while not self._queue:
            rem = 0.5 if t_end is None else t_end - time.monotonic()
            if rem < 0:
                return None, False
            self._fill(rem)
            if t_end is not None and not self._queue and time.monotonic() >= t_end:
                return None, False
        return self._queue.pop(0), False

    def shutdown(self):
        if not self._closed:
            self._closed = True
            try:
                self._sock.close()
            except OSError:
                pass
        super().shutdown()
