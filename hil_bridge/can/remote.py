"""A leaner client of the python-can-remote hub: the same websocket protocol, less work per frame.

:class:`FastRemoteBus` is ``can_remote``'s :class:`~can_remote.client.RemoteBus` (same handshake, same
``can.binary+json.v1`` messages, the hub unchanged) with its own send and receive path:

- **send**: the websocket frame (masked, as a client must: a fresh random 4-byte key per frame) is
  built with one integer XOR instead of a Python loop over the payload bytes; :meth:`FastRemoteBus.send_many`
  writes the frames of several CAN messages with **one** ``sendall`` (one system call and one wake-up
  of the hub's reader for a whole tick's group instead of one per frame). The hub still relays them
  one websocket message (one CAN frame) at a time, in order.
- **receive**: one ``recv`` of up to 64 KiB takes every frame that has arrived; they are parsed from the
  buffer without a ``select`` each (the stock client does a ``select`` and three ``recv`` calls per
  frame). ``select`` is called only when the buffer holds no complete frame.

Measured (2-core VM, lockstep waypoint mission over the hub, 5 alternating pairs of runs): 623-692 ticks/s
(median 652) against 509-673 (median 554) with the stock client and every frame sent every tick; the hub's
own CPU per frame (about 35-40 us to read a frame, as much to relay it, one GIL) is what remains.

Control frames are answered as the stock client does (PING -> PONG, CLOSE -> ``WebsocketClosed``), a
JSON ``error`` event raises :class:`~can_remote.protocol.RemoteError`, a JSON ``message`` event becomes a
``can.Message``; anything else is ignored. With the JSON-only sub-protocol (an old hub) the stock
methods are used.
"""
from __future__ import annotations

import json
import random
import select
import struct
import time

import can
from can_remote.client import RemoteBus
from can_remote.protocol import (BINARY_MESSAGE_TYPE, IS_BRS, IS_ERROR_FRAME, IS_ESI,
                                 IS_EXTENDED_ID, IS_FD, IS_REMOTE_FRAME, RemoteError)
from can_remote.websocket import BINARY, CLOSE, PING, PONG, TEXT, WebsocketClosed

__all__ = ["FastRemoteBus", "ws_client_frame"]

_U16 = struct.Struct(">H")
_U64 = struct.Struct(">Q")
_HEAD = struct.Struct(">BdIBB")  # message type, timestamp, arbitration ID, DLC, flags
_RECV_CHUNK = 1 << 16


def ws_client_frame(opcode: int, payload: bytes, key: bytes) -> bytes:
    """One masked websocket frame (FIN set) as a client sends it (RFC 6455 5.2, 5.3).

    Parameters
    ----------
    opcode : int
        Frame opcode (2: binary).
    payload : bytes
        Unmasked payload.
    key : bytes
        4-byte masking key.

    Returns
    -------
    bytes
    """
    n = len(payload)
    if n <= 125:
        head = bytes((0x80 | opcode, 0x80 | n))
    elif n <= 0xFFFF:
        head = bytes((0x80 | opcode, 0x80 | 126)) + _U16.pack(n)
    else:
        head = bytes((0x80 | opcode, 0x80 | 127)) + _U64.pack(n)
    if n:
        mask = (key * ((n + 3) >> 2))[:n]
        payload = (int.from_bytes(payload, "big") ^ int.from_bytes(mask, "big")).to_bytes(n, "big")
    return head + key + payload


class FastRemoteBus(RemoteBus):
    """python-can-remote client bus with a batched send and a buffered receive (see the module notes).

    Parameters
    ----------
    channel : str
        Hub address ``ws://host:port/``.
    **config
        Bus request options passed to the hub (as :class:`~can_remote.client.RemoteBus`).
    """

    def __init__(self, channel, **config):
        super().__init__(channel, **config)
        ws = self.remote_protocol._ws
        self._ws = ws
        self._sock = ws.socket
        self._binary = bool(self.remote_protocol._use_binary)
        self._rbuf = bytearray()
        self._rpos = 0
        self._rand = random.Random()
        self.frames_sent = 0
        self.writes = 0

    # -- send -----------------------------------------------------------------------------------
    def _frame(self, msg) -> bytes:
        fd = msg.is_fd
        flags = ((IS_EXTENDED_ID if msg.is_extended_id else 0) | (IS_REMOTE_FRAME if msg.is_remote_frame else 0)
                 | (IS_ERROR_FRAME if msg.is_error_frame else 0) | (IS_FD if fd else 0)
                 | (IS_BRS if fd and msg.bitrate_switch else 0) | (IS_ESI if fd and msg.error_state_indicator else 0))
        payload = _HEAD.pack(BINARY_MESSAGE_TYPE, msg.timestamp, msg.arbitration_id, msg.dlc, flags) + bytes(msg.data)
        return ws_client_frame(BINARY, payload, self._rand.getrandbits(32).to_bytes(4, "little"))

    def _write(self, data: bytes) -> None:
        ws = self._ws
        with ws._send_lock:
            if ws.closed:
                raise WebsocketClosed(1006, "websocket closed")
            self._sock.sendall(data)
        self.writes += 1

    def send(self, msg, timeout=None):
        """Transmit one message (one websocket frame, one ``sendall``)."""
        if not self._binary:
            return super().send(msg, timeout)
        self._write(self._frame(msg))
        self.frames_sent += 1

    def send_many(self, msgs, timeout=None):
        """Transmit several messages in order with one ``sendall`` (one websocket frame each).

        Parameters
        ----------
        msgs : iterable of can.Message
        timeout : float, optional
            Ignored (as the stock client's ``send``).
        """
        if not self._binary:
            for m in msgs:
                super().send(m, timeout)
            return
        frames = [self._frame(m) for m in msgs]
        if frames:
            self._write(b"".join(frames))
            self.frames_sent += len(frames)

    # -- receive --------------------------------------------------------------------------------
    def _parse_one(self):
        """(complete, message or None) for the next buffered websocket frame."""
        buf = self._rbuf
        pos = self._rpos
        avail = len(buf) - pos
        if avail < 2:
            return False, None
        b1 = buf[pos]
        b2 = buf[pos + 1]
        n = b2 & 0x7F
        hdr = 2
        if n == 126:
            if avail < 4:
                return False, None
            n = _U16.unpack_from(buf, pos + 2)[0]
            hdr = 4
        elif n == 127:
            if avail < 10:
                return False, None
            n = _U64.unpack_from(buf, pos + 2)[0]
            hdr = 10
        masked = b2 & 0x80
        if masked:
            hdr += 4
        if avail < hdr + n:
            return False, None
        start = pos + hdr
        data = buf[start:start + n]
        if masked:  # servers do not mask; handled anyway
            key = bytes(buf[start - 4:start])
            mask = (key * ((n + 3) >> 2))[:n]
            data = bytearray((int.from_bytes(data, "big") ^ int.from_bytes(mask, "big")).to_bytes(n, "big"))
        pos = start + n
        if pos > 4096 and pos * 2 > len(buf):
            del buf[:pos]
            pos = 0
        self._rpos = pos
        opcode = b1 & 0x0F
        if opcode == BINARY:
            if n >= 15 and data[0] == BINARY_MESSAGE_TYPE:
                _, ts, arb_id, dlc, flags = _HEAD.unpack_from(data, 0)
                return True, can.Message(timestamp=ts, arbitration_id=arb_id, dlc=dlc,
                                         is_extended_id=bool(flags & IS_EXTENDED_ID),
                                         is_remote_frame=bool(flags & IS_REMOTE_FRAME),
                                         is_error_frame=bool(flags & IS_ERROR_FRAME), is_fd=bool(flags & IS_FD),
                                         bitrate_switch=bool(flags & IS_BRS),
                                         error_state_indicator=bool(flags & IS_ESI), data=data[15:])
            return True, None
        if opcode == TEXT:
            event = json.loads(data.decode("utf-8"))
            if isinstance(event, dict):
                if event.get("type") == "error":
                    raise RemoteError(event.get("payload"))
                if event.get("type") == "message":
                    return True, can.Message(**event["payload"])
            return True, None
        if opcode == PING:
            self._ws.send_frame(PONG, data)
            return True, None
        if opcode == CLOSE:
            status, reason = (_U16.unpack_from(data)[0], data[2:].decode("utf-8")) if len(data) >= 2 else (1000, "")
            try:
                self._ws.close(status, reason)
            finally:
                self._sock.close()
            raise WebsocketClosed(status, reason)
        return True, None

    def _fill(self, timeout) -> bool:
        """Wait up to ``timeout`` (None: forever) for bytes and append what is there; False on timeout."""
        sock = self._sock
        if timeout is None or timeout > 0:
            if not select.select((sock,), (), (), timeout)[0]:
                return False
        else:
            if not select.select((sock,), (), (), 0.0)[0]:
                return False
        chunk = sock.recv(_RECV_CHUNK)
        if not chunk:
            raise WebsocketClosed(1006, "Socket closed unexpectedly")
        self._rbuf += chunk
        return True

    def _recv_internal(self, timeout):
        t_end = None if timeout is None else time.perf_counter() + timeout
        while True:
            done, msg = self._parse_one()
            if done:
                if msg is not None:
                    return msg, False
                continue
            rem = None if t_end is None else t_end - time.perf_counter()
            if rem is not None and rem < 0:
                rem = 0.0
            if not self._fill(rem):
                return None, False

    def recv(self, timeout=None):
        """Next message (from the buffer when one is there), or None after ``timeout`` seconds."""
        if not self._binary:
            return super().recv(timeout)
        msg, _ = self._recv_internal(timeout)
        return msg
