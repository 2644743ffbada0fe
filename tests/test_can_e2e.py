"""CRC-8 SAE J1850 and E2E helpers against the check value and an independent implementation."""
import random

import pytest
from crccheck.crc import Crc8SaeJ1850

from hil_bridge.can.e2e import counter_delta, crc8_j1850, e2e_crc, tick_delta


def _bitwise_crc8(data):
    # independent, bit-serial reference (no table)
    crc = 0xFF
    for b in data:
        for i in range(7, -1, -1):
            bit = ((crc >> 7) ^ (b >> i)) & 1
            crc = ((crc << 1) & 0xFF) ^ (0x1D if bit else 0)
    return crc ^ 0xFF


def test_check_value():
    assert crc8_j1850(b"123456789") == 0x4B
    assert Crc8SaeJ1850.calc(b"123456789") == 0x4B
    assert _bitwise_crc8(b"123456789") == 0x4B


def test_against_crccheck_random():
    rng = random.Random(1)
    for _ in range(2000):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 70)))
        expected = Crc8SaeJ1850.calc(data)
        assert crc8_j1850(data) == expected
        assert _bitwise_crc8(data) == expected


def test_e2e_crc_is_crc_over_data_id_then_payload_without_crc_byte():
    rng = random.Random(2)
    for _ in range(500):
        data_id = rng.randrange(1 << 16)
        frame = bytearray(rng.randrange(256) for _ in range(rng.choice((8, 20))))
        stream = bytes([data_id & 0xFF, data_id >> 8]) + bytes(frame[1:])
        assert e2e_crc(data_id, frame) == Crc8SaeJ1850.calc(stream)
        frame[0] ^= 0xA5  # the CRC byte itself is not covered
        assert e2e_crc(data_id, frame) == Crc8SaeJ1850.calc(stream)


def test_data_id_matters():
    frame = bytes(8)
    assert e2e_crc(0x5B00, frame) != e2e_crc(0x5B01, frame)


@pytest.mark.parametrize("length", [8, 20])
def test_all_one_and_two_bit_errors_detected(length):
    # the J1850 polynomial is primitive (period 255 > 176 covered bits): exhaustive check
    rng = random.Random(length)
    data_id = 0x5B03
    frame = bytearray(rng.randrange(256) for _ in range(length))
    frame[0] = e2e_crc(data_id, frame)
    nbits = 8 * length
    for i in range(nbits):
        for j in range(i, nbits):
            bad = bytearray(frame)
            bad[i // 8] ^= 1 << (i % 8)
            if j != i:
                bad[j // 8] ^= 1 << (j % 8)
            assert bad[0] != e2e_crc(data_id, bad), (i, j)


def test_tick_and_counter_delta():
    assert tick_delta(5, 5) == 0
    assert tick_delta(4095, 4096) == -1
    assert tick_delta(0, 4095) == 1
    assert tick_delta((10_000 + 2047) % 4096, 10_000) == 2047
    assert tick_delta((10_000 - 2048) % 4096, 10_000) == -2048
    for ref in (0, 4095, 123456):
        for d in range(-2048, 2048, 97):
            assert tick_delta((ref + d) % 4096, ref) == d
    assert counter_delta(0, 15) == 1
    assert counter_delta(3, 3) == 0
    assert counter_delta(2, 15) == 3
