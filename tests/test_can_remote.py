"""The lean python-can-remote client (hil_bridge.can.remote) against the stock client and the real hub.

Independent paths: frames built by :func:`ws_client_frame` are read back by ``can_remote``'s own
``WebSocket.read_frame``; frames sent by :class:`FastRemoteBus` (one ``sendall`` per group) are received by
the stock :class:`can_remote.client.RemoteBus` through the hub process, and the other way round.
"""
import random
import socket

import can
import pytest
from can_remote.client import RemoteBus
from can_remote.protocol import RemoteError
from can_remote.websocket import BINARY, TEXT, WebSocket

from hil_bridge.can.bus import BusConfig
from hil_bridge.can.hub import RemoteHub
from hil_bridge.can.remote import FastRemoteBus, ws_client_frame


@pytest.mark.parametrize("n", [0, 1, 5, 23, 36, 125, 126, 1000, 65535, 65536])
def test_ws_client_frame_is_read_back_by_can_remote_websocket(n):
    rnd = random.Random(n)
    payload = bytes(rnd.getrandbits(8) for _ in range(n))
    key = bytes(rnd.getrandbits(8) for _ in range(4))
    a, b = socket.socketpair()
    try:
        server = WebSocket(None, "can.binary+json.v1", sock=b)   # what the hub uses to read a client
        a.sendall(ws_client_frame(BINARY, payload, key))
        opcode, data = server.read_frame()
        assert opcode == BINARY and bytes(data) == payload
    finally:
        a.close()
        b.close()


def _parser_with(raw):
    """A FastRemoteBus parser state (no connection) holding ``raw`` server bytes."""
    bus = FastRemoteBus.__new__(FastRemoteBus)
    bus._rbuf = bytearray(raw)
    bus._rpos = 0
    return bus


def _server_frame(opcode, payload):
    n = len(payload)
    head = bytes((0x80 | opcode, n)) if n <= 125 else bytes((0x80 | opcode, 126)) + n.to_bytes(2, "big")
    return head + payload


def _binary_msg(ts, arb, data, flags):
    import struct
    return bytes((1,)) + struct.pack(">dIBB", ts, arb, len(data), flags) + bytes(data)


def test_parser_reads_frames_split_at_any_byte_and_raises_on_error_event():
    frames = [_binary_msg(1.5, 0x100 + i, bytes(range(i, i + 8)), 0) for i in range(5)]
    frames.append(_binary_msg(2.0, 0x210, bytes(range(20)), 0x8))          # CAN FD, 20 bytes
    frames.append(_binary_msg(2.5, 0x1ABCDE, b"\x01\x02", 0x1))            # extended ID
    raw = b"".join(_server_frame(BINARY, f) for f in frames)
    for cut in range(len(raw) + 1):
        bus = _parser_with(raw[:cut])
        got = []
        while True:
            done, msg = bus._parse_one()
            if not done:
                break
            got.append(msg)
        bus._rbuf += raw[cut:]
        while True:
            done, msg = bus._parse_one()
            if not done:
                break
            got.append(msg)
        assert [m.arbitration_id for m in got] == [0x100, 0x101, 0x102, 0x103, 0x104, 0x210, 0x1ABCDE]
        assert bytes(got[0].data) == bytes(range(8)) and got[0].timestamp == 1.5
        assert got[5].is_fd and bytes(got[5].data) == bytes(range(20)) and len(got[5].data) == 20
        assert got[6].is_extended_id and not got[6].is_fd
    bus = _parser_with(_server_frame(TEXT, b'{"type": "error", "payload": "bus gone"}'))
    with pytest.raises(RemoteError):
        bus._parse_one()


def _msgs(n, seed):
    rnd = random.Random(seed)
    out = []
    for i in range(n):
        fd = i % 7 == 3
        length = 20 if fd else rnd.randint(0, 8)
        out.append(can.Message(arbitration_id=rnd.randrange(0x800), is_extended_id=False, is_fd=fd,
                               data=bytes(rnd.getrandbits(8) for _ in range(length))))
    return out


def _same(a, b):
    return (a.arbitration_id == b.arbitration_id and bytes(a.data) == bytes(b.data) and a.is_fd == b.is_fd
            and a.is_extended_id == b.is_extended_id)


@pytest.mark.process
def test_fast_client_and_stock_client_exchange_through_the_hub_in_order():
    with RemoteHub(max_lifetime_s=60.0) as hub:
        cfg = hub.bus_config()
        fast = cfg.open()
        assert isinstance(fast, FastRemoteBus)
        stock = RemoteBus(hub.url)
        try:
            # fast -> stock: groups in one write each, every frame arrives once, in order
            sent = _msgs(300, 1)
            writes0 = fast.writes
            for i in range(0, 300, 9):
                fast.send_many(sent[i:i + 9])
            assert fast.writes - writes0 == 34 and fast.frames_sent == 300
            for m in sent:
                r = stock.recv(5.0)
                assert r is not None and _same(r, m)
            assert stock.recv(0.1) is None
            # stock -> fast: one frame per websocket message, read many per recv() system call
            back = _msgs(300, 2)
            for m in back:
                stock.send(m)
            for m in back:
                r = fast.recv(5.0)
                assert r is not None and _same(r, m)
            assert fast.recv(0.05) is None          # nothing of its own comes back
            fast.send(back[0])                      # single send
            r = stock.recv(5.0)
            assert r is not None and _same(r, back[0])
        finally:
            stock.shutdown()
            fast.shutdown()
        # the factory opens the stock-compatible class for the hub's URL, can.Bus for the rest
        virt = BusConfig("virtual", "t-remote").open()
        try:
            assert not isinstance(virt, FastRemoteBus)
        finally:
            virt.shutdown()
