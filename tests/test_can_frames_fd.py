"""The CAN FD frame set (``--can-frames fd``): same signals and scaling as classic, fewer frames, same run.

Independent paths: cantools packs/unpacks every FD frame (bit-exact with the codec), ``quantize`` of both sets
agree value for value, the in-process CAN link over python-can virtual buses on the fd set reproduces the
quantised in-process run bit for bit, and each set's receiver counts the other set's frames as unknown IDs.
"""
import random

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_bridge.can.codec import (FRAME_SETS, GROUP_FIELDS, Reason, Receiver, Transmitter, check_frames,
                                  group_layouts, load_database, quantize)
from hil_bridge.links import CanLink, QuantizedInprocLink
from hil_bridge.links.can_link import cycle_ticks
from hil_bridge.scenarios.missions import run_mission


def _signals(group, frames):
    return {s.name: (s.length, s.signed, s.scale, s.offset, s.minimum, s.maximum, s.unit, s.field_index)
            for lay in group_layouts(group, frames=frames) for s in lay.signals}


def test_fd_set_carries_the_classic_signals_in_one_fd_frame_per_group():
    assert FRAME_SETS == ("classic", "fd")
    for group in GROUP_FIELDS:
        fd, classic = group_layouts(group, frames="fd"), group_layouts(group, frames="classic")
        # the same signals, scaling, limits, units and vector positions
        assert _signals(group, "fd") == _signals(group, "classic"), group
        if group in ("sensor", "actuator", "status"):
            assert len(fd) == (2 if group == "sensor" else 1) and all(lay.is_fd for lay in fd), group
            assert {lay.frame_id for lay in fd}.isdisjoint({lay.frame_id for lay in classic})
        else:  # HIL_SYNC and THETA_* are common to both sets
            assert [lay.frame_id for lay in fd] == [lay.frame_id for lay in classic]
    names = {m.name: m for m in load_database().messages}
    assert [names[n].length for n in ("SENS_MOTION", "SENS_POSE", "ACT_ALL", "FW_STATE")] == [24, 24, 16, 16]
    assert names["SENS_MOTION"].cycle_time == names["SENS_POSE"].cycle_time == names["ACT_ALL"].cycle_time == 20
    assert names["FW_STATE"].cycle_time == 100
    assert [cycle_ticks(g, 0.1, "fd") for g in ("sensor", "actuator", "status", "theta")] == [1, 1, 1, 10]
    with pytest.raises(ValueError, match="frame set"):
        check_frames("flexray")
    with pytest.raises(ValueError, match="frame set"):
        Transmitter("sensor", frames="FD")


@pytest.mark.parametrize("group", ["sensor", "actuator", "status"])
def test_fd_packing_bit_exact_with_cantools(group):
    db = load_database()
    rng = random.Random(7 + len(group))
    tx = Transmitter(group, frames="fd")
    rx = Receiver([group], frames="fd")
    for _ in range(300):
        tick = rng.randrange(0, 1 << 32)
        values = [0.0] * len(GROUP_FIELDS[group])
        for lay in tx.layouts:
            for s in lay.signals:
                raw = rng.randint(s.raw_min, s.raw_max)
                values[s.field_index] = min(max(raw * s.scale + s.offset, s.minimum), s.maximum)
        alive = list(tx.alive)
        msgs = tx.encode(values, tick)
        rx.reset()
        for lay, m, a in zip(tx.layouts, msgs, alive):
            cm = db.get_message_by_frame_id(lay.frame_id)
            d = {"crc8": m.data[0], "alive": a, "tick12": tick % 4096}
            for s in lay.signals:
                d[s.name] = tick >> 12 if s.name == "fw_tick_hi" else values[s.field_index]
            assert m.is_fd and len(m.data) == cm.length
            assert bytes(cm.encode(d, strict=True)) == bytes(m.data)
            dec = cm.decode(bytes(m.data), decode_choices=False)
            assert rx.feed(m) == Reason.ACCEPTED
            for s in lay.signals:
                got = rx.values[group][s.field_index]
                assert got == (tick if s.name == "fw_tick_hi" else dec[s.name]), s.name


_special = st.sampled_from([float("nan"), float("inf"), -float("inf")])
sensor_vec = st.lists(st.floats(-2e5, 2e5) | _special, min_size=14, max_size=14)
act_vec = st.lists(st.floats(-1e3, 1e3) | _special, min_size=5, max_size=5)


@settings(max_examples=200, deadline=None)
@given(y=sensor_vec, u=act_vec, tick=st.integers(0, 2**32 - 1))
def test_both_sets_decode_to_the_same_values(y, u, tick):
    for group, v in (("sensor", y), ("actuator", u)):
        q_classic, q_fd = quantize(group, v, frames="classic"), quantize(group, v, frames="fd")
        np.testing.assert_array_equal(q_fd, q_classic)
        # and what the fd receiver decodes is the quantised value (frames with NaN are rejected)
        rx = Receiver([group], frames="fd")
        tx = Transmitter(group, frames="fd")
        for lay, m in zip(tx.layouts, tx.encode(v, tick)):
            finite = all(np.isfinite(q_fd[s.field_index]) for s in lay.signals)
            assert rx.feed(m) == (Reason.ACCEPTED if finite else Reason.OUT_OF_RANGE)
            for s in lay.signals:
                if finite:
                    assert rx.values[group][s.field_index] == q_fd[s.field_index]


def test_each_set_counts_the_other_sets_frames_as_unknown_ids():
    y = np.linspace(-1.0, 1.0, 14)
    y[8] = 50.0
    for tx_set, rx_set in (("classic", "fd"), ("fd", "classic")):
        rx = Receiver(["sync", "sensor"], frames=rx_set)
        msgs = Transmitter("sensor", frames=tx_set).encode(y, 3)
        for m in msgs:
            assert rx.feed(m) == Reason.UNKNOWN_ID
        assert rx.count("unknown_id") == len(msgs) and rx.accepted == 0
    # the common HIL_SYNC is accepted by either
    for rx_set in FRAME_SETS:
        rx = Receiver(["sync", "sensor"], frames=rx_set)
        (m,) = Transmitter("sync", frames="fd").encode([3, 1, 1], 3)
        assert rx.feed(m) == Reason.ACCEPTED


def test_fd_can_link_over_virtual_bus_equals_quantized_inproc_bit_for_bit():
    _, ref = run_mission("waypoints", duration=20.0, link_obj=QuantizedInprocLink())
    lk = CanLink.virtual(frames="fd")
    try:
        _, fd_run = run_mission("waypoints", duration=20.0, link_obj=lk)
    finally:
        lk.close()
    assert fd_run.ticks == ref.ticks == 201
    for name in ("actuators", "state", "applied", "telemetry"):
        assert np.array_equal(getattr(fd_run, name), getattr(ref, name)), name
    assert fd_run.fresh.all()
    assert lk.firmware.rx.rejected == 0 and lk.plant.rx.rejected == 0
    assert lk.firmware.rx.accepted == 201 * 3        # HIL_SYNC + SENS_MOTION + SENS_POSE per tick
    assert lk.plant.rx.accepted == 201               # ACT_ALL per tick


def test_crc8_detects_every_2_bit_error_on_every_frame():
    """CRC-8 J1850 (0x1D, primitive, period 255) detects all 2-bit errors only up to 255 codeword bits: every DBC
    frame stays within it (16-bit data ID + bytes 1..n-1 + the CRC: n <= 29), and on the longest frames an
    exhaustive check of every 2-bit error finds none undetected; the same check on a 48-byte frame finds some."""
    from hil_bridge.can.e2e import e2e_crc

    msgs = load_database().messages
    lengths = {m.name: m.length for m in msgs if "secoc_mac" not in [s.name for s in m.signals]}
    assert max(lengths.values()) == 24 and all(16 + 8 * (n - 1) + 8 <= 255 for n in lengths.values())
    # the longer frames (32, 48 bytes: the secoc set) carry a 64-bit MAC over every byte: integrity is the MAC's
    secoc = {m.name: m.length for m in msgs if m.name not in lengths}
    assert secoc and all(n > 24 or name == "HIL_SYNC_A" for name, n in secoc.items())
    rng = np.random.default_rng(5)

    def undetected(n, data_id=23312):
        d = bytearray(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
        good = e2e_crc(data_id, d)
        miss = 0
        for b1 in range(8, 8 * n):          # byte 0 is the CRC itself
            for b2 in range(b1 + 1, 8 * n):
                e = bytearray(d)
                e[b1 // 8] ^= 1 << (b1 % 8)
                e[b2 // 8] ^= 1 << (b2 % 8)
                miss += e2e_crc(data_id, e) == good
        return miss

    assert undetected(24) == 0
    assert undetected(48) > 0       # why no fd frame is longer than 24 bytes
